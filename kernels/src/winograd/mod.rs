//! Winograd's minimal filtering F(4×4, 3×3) (Lavin & Gray, "Fast
//! Algorithms for Convolutional Neural Networks", 2016) for the 3×3,
//! stride-1 convolutions of channels-last data: each 4×4 block of output
//! pixels is computed from its 6×6 input tile with 36 products per channel
//! pair instead of 144. The convolution becomes
//!
//! - an input transform `V = Bᵀ d B` of every tile, channel by channel;
//! - 36 independent products `M[e] = V[e] · U[e]` (`tiles × cin` by
//!   `cin × cout`), `U = G g Gᵀ` the transformed weights, run by the direct
//!   kernels' multiply–add core;
//! - an output transform `Y = Aᵀ M A`, with the bias and [`Epilogue`].
//!
//! Tiles reach past the image's edges into zero padding; the output keeps
//! only the pixels inside. The result equals the direct convolution up to
//! rounding (the transforms' sums are exact in real numbers), and every sum
//! has a fixed order, so it does not depend on the thread count.

mod grad;

pub(crate) use grad::{applies as grad_applies, grad_weight3x3};

use crate::conv::{ConvShape, Epilogue};
use crate::simd::{block, launch, rows_madd, vectorized, Kernel, Pass};
use crate::threads::{for_each_chunk, for_each_chunk_with, zeroed};

/// Output pixels per tile side, and the input tile's side.
const M: usize = 4;
const T: usize = M + 2;
/// Entries of a transformed tile.
const E: usize = T * T;
/// Channels a transform handles at once (one AVX-512 register).
const L: usize = 16;
/// Input and output channels from which a 3×3 convolution goes through
/// Winograd; narrower layers have too little work per transform.
const FORWARD_MIN_CHANNELS: usize = 16;
/// Tiles (over the batch) from which it does: below, the weights'
/// transform on every call outweighs the products saved (with every layer
/// of 16 channels or more on Winograd, the CPU preset's batch-1 forward took
/// 1.07 ms against 0.87–0.91 ms direct).
const MIN_TILES: usize = 32;
/// Transformed weights up to this size are made once and read by every
/// core; wider layers' are made block by block, each by the core that uses
/// it (see [`conv3x3`]).
const SHARED_WEIGHT_BYTES: usize = 4 << 20;
/// Tiles transformed at once by one core in a narrow layer.
const BLOCK_TILES: usize = 32;
/// Bytes of transformed tiles (`V` and `M`) a wide layer holds at once.
const GROUP_BYTES: usize = 16 << 20;

/// Whether [`conv3x3`] computes `s`.
pub(crate) fn applies(s: &ConvShape) -> bool {
    let tiles = s.batch * s.h.div_ceil(M) * s.w.div_ceil(M);
    s.k == 3 && s.stride == 1 && s.cin >= FORWARD_MIN_CHANNELS && s.cout >= FORWARD_MIN_CHANNELS && tiles >= MIN_TILES
}

/// The convolution `s` (see [`applies`]) of `x` by `packed`, the weights in
/// [`crate::conv::pack_blocks`]' layout, plus `bias`, then the `epilogue`.
///
/// A narrow layer (transformed weights of at most
/// [`SHARED_WEIGHT_BYTES`]) runs each tile row on one core from start to
/// end, [`BLOCK_TILES`] tiles at a time, so that its transformed tiles stay
/// in that core's cache. A wide layer has few pixels and many weights: its
/// tiles are transformed once for all, and the cores share out the blocks
/// of output channels, each transforming just its block's weights.
pub(crate) fn conv3x3(x: &[f32], packed: &[f32], bias: &[f32], s: ConvShape, epilogue: Epilogue) -> Vec<f32> {
    assert!(s.k == 3 && s.stride == 1, "not a 3×3 stride-1 convolution: {s:?}");
    if E * s.cin * s.cout * std::mem::size_of::<f32>() <= SHARED_WEIGHT_BYTES {
        narrow(x, packed, bias, s, epilogue)
    } else {
        wide(x, packed, bias, s, epilogue, GROUP_BYTES)
    }
}

fn narrow(x: &[f32], packed: &[f32], bias: &[f32], s: ConvShape, epilogue: Epilogue) -> Vec<f32> {
    let cb = block(&s);
    let blocks = s.cout / cb;
    let mut u = zeroed(E * s.cin * s.cout);
    for_each_chunk(&mut u, E * s.cin * cb, |j, u| transform_block(packed, &s, j, u));
    let mut out = zeroed(s.output_len());
    let unit = unit_rows(&s);
    let tw = s.w.div_ceil(M);
    let residual = epilogue.residual;
    let n_max = BLOCK_TILES.min(unit * tw);
    // Each task's transformed tiles, made once per thread's run of tasks.
    let scratch = || (vec![0.0; n_max * E * s.cin], vec![0.0; E * n_max * s.cout]);
    for_each_chunk_with(&mut out, unit_len(&s), scratch, |(v, m), i, out| {
        let (first, tiles) = (i * unit, unit * tw);
        let base = out_rows(&s, first).start * s.w * s.cout;
        let residual = residual.map(|r| &r[base..][..out.len()]);
        for start in (0..tiles).step_by(n_max) {
            let block = start..(start + n_max).min(tiles);
            let n = block.len();
            let (v, m) = (&mut v[..n * E * s.cin], &mut m[..E * n * s.cout]);
            for (t, v) in block.clone().zip(v.chunks_exact_mut(E * s.cin)) {
                vectorized(InputTile { x, s: &s, row: first + t / tw, tx: t % tw, v });
            }
            launch(TileProducts { v, u: &u, s: &s, blocks, m: &mut *m }, &s);
            let at = Products { m, n };
            let epilogue = Epilogue { residual, ..epilogue };
            vectorized(OutputTiles {
                at,
                bias,
                s: &s,
                first,
                out_first: first,
                tiles: block,
                epilogue,
                out: &mut *out,
            });
        }
    });
    out
}

fn wide(x: &[f32], packed: &[f32], bias: &[f32], s: ConvShape, epilogue: Epilogue, group_bytes: usize) -> Vec<f32> {
    let cb = block(&s);
    let tw = s.w.div_ceil(M);
    let rows = s.batch * s.h.div_ceil(M);
    // Tile rows go in groups whose transformed tiles fit `group_bytes`,
    // whole output units at a time (see `unit_rows`).
    let unit = unit_rows(&s);
    let row_bytes = E * tw * (s.cin + s.cout) * std::mem::size_of::<f32>();
    let group = (((group_bytes / row_bytes) / unit).max(1) * unit).min(rows);
    let mut out = zeroed(s.output_len());
    let (mut v, mut m) = (zeroed(group * tw * E * s.cin), zeroed(E * group * tw * s.cout));
    for first in (0..rows).step_by(group) {
        let rows = first..(first + group).min(rows);
        let n = rows.len() * tw;
        let v = &mut v[..n * E * s.cin];
        transform_rows(x, &s, rows.start, v);
        let v = &*v;
        let m = &mut m[..E * n * s.cout];
        // Each task's block of transformed weights, in a buffer made once
        // per thread's run of tasks.
        let scratch = || vec![0.0; E * s.cin * cb];
        for_each_chunk_with(m, E * n * cb, scratch, |u, j, m| {
            transform_block(packed, &s, j, u);
            launch(TileProducts { v, u, s: &s, blocks: 1, m }, &s);
        });
        let at = Products { m, n };
        let unit_len = unit_len(&s);
        let base = out_rows(&s, rows.start).start * s.w * s.cout;
        let end = out_rows(&s, rows.end - 1).end * s.w * s.cout;
        for_each_chunk(&mut out[base..end], unit_len, |i, out| {
            let residual = epilogue.residual.map(|r| &r[base + i * unit_len..][..out.len()]);
            let (first, out_first) = (rows.start, rows.start + i * unit);
            let tiles = i * unit * tw..(i + 1) * unit * tw;
            let at = Products { m: &at.m[tiles.start * cb..], ..at };
            let epilogue = Epilogue { residual, ..epilogue };
            vectorized(OutputTiles { at, bias, s: &s, first, out_first, tiles, epilogue, out });
        });
    }
    out
}

/// Tile rows that fill a whole number of output rows on their own: one
/// (4 output rows), or an image's where `h` is not a multiple of 4 (its
/// last tile row is cut short).
fn unit_rows(s: &ConvShape) -> usize {
    if s.h.is_multiple_of(M) {
        1
    } else {
        s.h.div_ceil(M)
    }
}

/// The output values of [`unit_rows`] tile rows.
fn unit_len(s: &ConvShape) -> usize {
    let rows = if s.h.is_multiple_of(M) { M } else { s.h };
    rows * s.w * s.cout
}

/// The output rows (counted over the whole batch) that tile row `r` writes.
fn out_rows(s: &ConvShape, r: usize) -> std::ops::Range<usize> {
    let th = s.h.div_ceil(M);
    let (b, ty) = (r / th, r % th);
    b * s.h + ty * M..b * s.h + (ty * M + M).min(s.h)
}

/// `Bᵀ d`: one column (or row) of an input tile.
#[inline(always)]
fn bt(d: [f32; T]) -> [f32; T] {
    [
        d[0] * 4.0 - d[2] * 5.0 + d[4],
        d[3] + d[4] - (d[1] + d[2]) * 4.0,
        (d[1] - d[2]) * 4.0 - d[3] + d[4],
        (d[3] - d[1]) * 2.0 - d[2] + d[4],
        (d[1] - d[3]) * 2.0 - d[2] + d[4],
        d[1] * 4.0 - d[3] * 5.0 + d[5],
    ]
}

/// `G g`: one column (or row) of a 3×3 filter.
#[inline(always)]
fn g(g: [f32; 3]) -> [f32; T] {
    let ends = g[0] + g[2];
    let quarter = g[0] * (1.0 / 24.0) + g[2] * (1.0 / 6.0);
    [
        g[0] * 0.25,
        (ends + g[1]) * (-1.0 / 6.0),
        (ends - g[1]) * (-1.0 / 6.0),
        quarter + g[1] * (1.0 / 12.0),
        quarter - g[1] * (1.0 / 12.0),
        g[2],
    ]
}

/// `Aᵀ m`: one column (or row) of a tile's products.
#[inline(always)]
fn at(m: [f32; T]) -> [f32; M] {
    let (sum, diff) = (m[1] + m[2], m[1] - m[2]);
    let (sum2, diff2) = (m[3] + m[4], m[3] - m[4]);
    [m[0] + sum + sum2, diff + diff2 * 2.0, sum + sum2 * 4.0, diff + diff2 * 8.0 + m[5]]
}

/// `U = G g Gᵀ` of block `j` of output channels, from
/// [`crate::conv::pack_blocks`]' `[cout / CB, 3, 3, cin, CB]` to `u`, `[36, cin,
/// CB]`, as [`TileProducts`] reads it.
fn transform_block(packed: &[f32], s: &ConvShape, j: usize, u: &mut [f32]) {
    let cb = block(s);
    launch(WeightTransform { g: &packed[j * 9 * s.cin * cb..][..9 * s.cin * cb], cin: s.cin, u }, s);
}

struct WeightTransform<'a> {
    /// One block's `[3, 3, cin, CB]`.
    g: &'a [f32],
    cin: usize,
    /// That block's `[36, cin, CB]`.
    u: &'a mut [f32],
}

impl Kernel for WeightTransform<'_> {
    #[inline(always)]
    fn run<const CB: usize, const Q: usize, const FMA: bool>(self) {
        let Self { g: w, cin, u } = self;
        // Columns, then rows, lane by lane over the block's channels (see
        // `input_lanes`).
        for ci in 0..cin {
            let mut f = [[[0.0f32; CB]; 3]; 3];
            for (t, tap) in f.as_flattened_mut().iter_mut().enumerate() {
                tap.copy_from_slice(&w[(t * cin + ci) * CB..][..CB]);
            }
            let mut cols = [[[0.0f32; CB]; 3]; T];
            for x in 0..3 {
                for l in 0..CB {
                    let r = g([f[0][x][l], f[1][x][l], f[2][x][l]]);
                    for y in 0..T {
                        cols[y][x][l] = r[y];
                    }
                }
            }
            for (y, c) in cols.iter().enumerate() {
                let mut out = [[0.0f32; CB]; T];
                for l in 0..CB {
                    let r = g([c[0][l], c[1][l], c[2][l]]);
                    for x in 0..T {
                        out[x][l] = r[x];
                    }
                }
                for (x, o) in out.iter().enumerate() {
                    u[((y * T + x) * cin + ci) * CB..][..CB].copy_from_slice(o);
                }
            }
        }
    }
}

/// `V = Bᵀ d B` of every tile of the tile rows from `first` on that `v`
/// (`[tiles, 36, cin]`) holds, a tile row per task.
fn transform_rows(x: &[f32], s: &ConvShape, first: usize, v: &mut [f32]) {
    let tw = s.w.div_ceil(M);
    for_each_chunk(v, tw * E * s.cin, |r, v| {
        for (tx, v) in v.chunks_exact_mut(E * s.cin).enumerate() {
            vectorized(InputTile { x, s, row: first + r, tx, v });
        }
    });
}

/// `V = Bᵀ d B` of tile `tx` of tile row `row` (counted over the batch):
/// `v` is `[36, cin]`.
struct InputTile<'a> {
    x: &'a [f32],
    s: &'a ConvShape,
    row: usize,
    tx: usize,
    v: &'a mut [f32],
}

impl Pass for InputTile<'_> {
    #[inline(always)]
    fn run(self) {
        let th = self.s.h.div_ceil(M);
        let len = self.s.h * self.s.w * self.s.cin;
        let (s, ty, tx) = (self.s, self.row % th, self.tx);
        let image = &self.x[(self.row / th) * len..][..len];
        let mut pixels = [[None; T]; T];
        for (i, row) in pixels.iter_mut().enumerate() {
            let Some(iy) = (ty * M + i).checked_sub(1).filter(|&iy| iy < s.h) else { continue };
            for (j, px) in row.iter_mut().enumerate() {
                *px = (tx * M + j).checked_sub(1).filter(|&ix| ix < s.w).map(|ix| (iy * s.w + ix) * s.cin);
            }
        }
        let mut c = 0;
        while c + L <= s.cin {
            input_lanes::<L>(image, &pixels, s.cin, c, self.v);
            c += L;
        }
        for c in c..s.cin {
            input_lanes::<1>(image, &pixels, s.cin, c, self.v);
        }
    }
}

/// Channels `c..c + N` of the tile whose pixels start at `pixels` in
/// `image` (`None`: padding), into `v` (`[36, cin]`). Each 1-D transform
/// runs lane by lane over the `N` channels: the loop the compiler
/// vectorises.
#[inline(always)]
fn input_lanes<const N: usize>(image: &[f32], pixels: &[[Option<usize>; T]; T], cin: usize, c: usize, v: &mut [f32]) {
    let mut d = [[[0.0f32; N]; T]; T];
    for (row, at) in d.iter_mut().zip(pixels) {
        for (px, at) in row.iter_mut().zip(at) {
            if let Some(at) = at {
                px.copy_from_slice(&image[at + c..][..N]);
            }
        }
    }
    let mut cols = [[[0.0f32; N]; T]; T];
    for j in 0..T {
        for l in 0..N {
            let r = bt([d[0][j][l], d[1][j][l], d[2][j][l], d[3][j][l], d[4][j][l], d[5][j][l]]);
            for i in 0..T {
                cols[i][j][l] = r[i];
            }
        }
    }
    for (i, row) in cols.iter().enumerate() {
        let mut out = [[0.0f32; N]; T];
        for l in 0..N {
            let r = bt([row[0][l], row[1][l], row[2][l], row[3][l], row[4][l], row[5][l]]);
            for j in 0..T {
                out[j][l] = r[j];
            }
        }
        for (j, o) in out.iter().enumerate() {
            v[(i * T + j) * cin + c..][..N].copy_from_slice(o);
        }
    }
}

/// `M[e] = V[e] · U[e]` for every `e` and `blocks` blocks of output
/// channels: `v` is `[tiles, 36, cin]`, `u` those blocks' `[36, cin, CB]`
/// each, and `m` their `[36, tiles, CB]` each.
struct TileProducts<'a> {
    v: &'a [f32],
    u: &'a [f32],
    s: &'a ConvShape,
    blocks: usize,
    m: &'a mut [f32],
}

impl Kernel for TileProducts<'_> {
    #[inline(always)]
    fn run<const CB: usize, const Q: usize, const FMA: bool>(mut self) {
        let tiles = self.v.len() / (E * self.s.cin);
        for j in 0..self.blocks {
            for e in 0..E {
                let mut t = 0;
                while t + Q <= tiles {
                    self.tiles::<CB, Q, FMA>([j, e], t, tiles);
                    t += Q;
                }
                for t in t..tiles {
                    self.tiles::<CB, 1, FMA>([j, e], t, tiles);
                }
            }
        }
    }
}

impl TileProducts<'_> {
    /// Entry `e` of block `j` of tiles `t..t + Q`.
    #[inline(always)]
    fn tiles<const CB: usize, const Q: usize, const FMA: bool>(&mut self, [j, e]: [usize; 2], t: usize, n: usize) {
        let cin = self.s.cin;
        let w = &self.u[(j * E + e) * cin * CB..][..cin * CB];
        let mut xs = [&self.v[..0]; Q];
        for (q, x) in xs.iter_mut().enumerate() {
            *x = &self.v[((t + q) * E + e) * cin..][..cin];
        }
        let mut acc = [[0.0f32; CB]; Q];
        rows_madd::<CB, Q, FMA>(&mut acc, w, xs, cin);
        for (q, a) in acc.iter().enumerate() {
            self.m[((j * E + e) * n + t + q) * CB..][..CB].copy_from_slice(a);
        }
    }
}

/// The products of `n` tiles in [`TileProducts`]' layout.
#[derive(Clone, Copy)]
struct Products<'a> {
    m: &'a [f32],
    n: usize,
}

impl Products<'_> {
    /// Output channels `co..co + N` of entry `e` of tile `t`, all in one
    /// block of `cb`.
    #[inline(always)]
    fn load<const N: usize>(self, e: usize, t: usize, co: usize, cb: usize) -> [f32; N] {
        let (j, c) = (co / cb, co % cb);
        let mut v = [0.0; N];
        v.copy_from_slice(&self.m[((j * E + e) * self.n + t) * cb + c..][..N]);
        v
    }
}

/// `Y = Aᵀ M A` of `tiles`, counted from tile row `first` (their products
/// `at` from tile `tiles.start`), plus the bias, then the epilogue: `out`
/// (and the epilogue's residual) are the output rows of tile rows
/// `out_first..`.
struct OutputTiles<'a> {
    at: Products<'a>,
    bias: &'a [f32],
    s: &'a ConvShape,
    first: usize,
    out_first: usize,
    tiles: std::ops::Range<usize>,
    epilogue: Epilogue<'a>,
    out: &'a mut [f32],
}

impl Pass for OutputTiles<'_> {
    #[inline(always)]
    fn run(mut self) {
        let (cb, tw) = (block(self.s), self.s.w.div_ceil(M));
        let lanes = if cb.is_multiple_of(L) { L } else { 1 };
        for (i, t) in self.tiles.clone().enumerate() {
            let (row, tx) = (self.first + t / tw, t % tw);
            for co in (0..self.s.cout).step_by(lanes) {
                match lanes {
                    L => self.tile::<L>(i, [row, tx], co, cb),
                    _ => self.tile::<1>(i, [row, tx], co, cb),
                }
            }
        }
    }
}

impl OutputTiles<'_> {
    #[inline(always)]
    fn tile<const N: usize>(&mut self, i: usize, [row, tx]: [usize; 2], co: usize, cb: usize) {
        let (s, cout) = (self.s, self.s.cout);
        // Columns, then rows, lane by lane (see `input_lanes`).
        let mut m = [[[0.0f32; N]; T]; T];
        for (e, v) in m.as_flattened_mut().iter_mut().enumerate() {
            *v = self.at.load::<N>(e, i, co, cb);
        }
        let mut cols = [[[0.0f32; N]; T]; M];
        for x in 0..T {
            for l in 0..N {
                let r = at([m[0][x][l], m[1][x][l], m[2][x][l], m[3][x][l], m[4][x][l], m[5][x][l]]);
                for y in 0..M {
                    cols[y][x][l] = r[y];
                }
            }
        }
        let bias = &self.bias[co..][..N];
        let rows = out_rows(s, row);
        let origin = (rows.start - out_rows(s, self.out_first).start) * s.w;
        for (dy, c) in cols.iter().enumerate().take(rows.len()) {
            let mut y = [[0.0f32; N]; M];
            for l in 0..N {
                let r = at([c[0][l], c[1][l], c[2][l], c[3][l], c[4][l], c[5][l]]);
                for dx in 0..M {
                    y[dx][l] = r[dx] + bias[l];
                }
            }
            for (dx, y) in y.iter_mut().enumerate() {
                let ox = tx * M + dx;
                if ox >= s.w {
                    break;
                }
                let at = (origin + dy * s.w + ox) * cout + co;
                if let Some(r) = self.epilogue.residual {
                    for (v, r) in y.iter_mut().zip(&r[at..][..N]) {
                        *v += r;
                    }
                }
                self.epilogue.activation.apply(y);
                self.out[at..][..N].copy_from_slice(y);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conv::pack_blocks;
    use crate::testutil::{assert_close, naive_conv, noise};

    #[test]
    fn matches_the_definition_at_every_edge_and_group_size() {
        // Sizes that are not multiples of 4 (cut tiles), channel counts
        // that are not multiples of 16 (the lanes' leftovers), and groups
        // of one tile row up to the whole batch.
        let shapes = [
            ConvShape { batch: 2, h: 8, w: 12, cin: 16, cout: 16, k: 3, stride: 1 },
            ConvShape { batch: 3, h: 7, w: 5, cin: 20, cout: 24, k: 3, stride: 1 },
            ConvShape { batch: 1, h: 3, w: 9, cin: 64, cout: 32, k: 3, stride: 1 },
            ConvShape { batch: 2, h: 5, w: 4, cin: 17, cout: 18, k: 3, stride: 1 },
        ];
        for s in shapes {
            let x = noise(s.input_len(), 1);
            let w = noise(9 * s.cin * s.cout, 2);
            let bias = noise(s.cout, 3);
            let residual = noise(s.output_len(), 4);
            let want: Vec<f32> =
                naive_conv(&x, &w, &bias, s).iter().zip(&residual).map(|(v, r)| (v + r).max(0.0)).collect();
            let packed = pack_blocks(&s, |co, ci, t| w[(co * s.cin + ci) * 9 + t]);
            let epilogue = Epilogue { residual: Some(&residual), activation: crate::Activation::Relu };
            let got = narrow(&x, &packed, &bias, s, epilogue);
            assert_close(&got, &want, &format!("narrow {s:?}"));
            // The two schedules compute each value the same way: the same
            // bits, however the tile rows are grouped.
            for group_bytes in [1, 100_000, GROUP_BYTES] {
                assert_eq!(
                    wide(&x, &packed, &bias, s, epilogue, group_bytes),
                    got,
                    "wide {s:?}, groups of {group_bytes}"
                );
            }
        }
    }
}
