//! The weight gradient of [`super::conv3x3`] by the same transforms: with
//! `Z = U ⊙ V` a tile's products and `Y = Aᵀ Z A` its output, the output
//! gradient `dY` gives `dZ = A dY Aᵀ`, then `dU = Σ_tiles dZ ⊙ V` (36
//! products of `cin × tiles` by `tiles × cout`) and `dg = Gᵀ dU G`.

use super::{transform_rows, E, GROUP_BYTES, L, M, T};
use crate::conv::{unpack_blocks, ConvShape};
use crate::simd::{block, launch, madd, vectorized, Kernel, Pass};
use crate::threads::{for_each_chunk, zeroed};

/// The gradient of the convolution `s` (see [`super::applies`]) with
/// respect to its weights (`[cout, cin, 3, 3]`), given its input `x` and its
/// output's gradient `grad`.
pub(crate) fn grad_weight3x3(x: &[f32], grad: &[f32], s: ConvShape) -> Vec<f32> {
    grad_weight_in_groups(x, grad, s, GROUP_BYTES)
}

/// Input and output channels from which the weight gradient goes through
/// Winograd, and the largest transformed gradient it makes. Each product
/// task walks its tiles with a stride of 36 × the channel count, which
/// narrow layers pay for in cache misses: at 16 and 32 channels it ran
/// 1.4–10× slower than the direct kernel. At 64 channels it ranged from
/// 1.2× slower (full resolution, batch 1) to 2–3.5× faster (8×4, batch 64),
/// at 128 and 256 channels it ran 1.3–1.9× faster, and at 512 channels
/// (38 MB of transformed gradient) 1.2–1.4× slower (scratch harness,
/// interleaved runs, min of 5).
const GRAD_MIN_CHANNELS: usize = 64;
const MAX_BYTES: usize = 10 << 20;

/// Whether [`grad_weight3x3`] computes the weight gradient of `s`.
pub(crate) fn applies(s: &ConvShape) -> bool {
    let bytes = E * s.cin * s.cout * std::mem::size_of::<f32>();
    super::applies(s) && s.cin >= GRAD_MIN_CHANNELS && s.cout >= GRAD_MIN_CHANNELS && bytes <= MAX_BYTES
}

fn grad_weight_in_groups(x: &[f32], grad: &[f32], s: ConvShape, group_bytes: usize) -> Vec<f32> {
    assert!(s.k == 3 && s.stride == 1, "not a 3×3 stride-1 convolution: {s:?}");
    let cb = block(&s);
    let tw = s.w.div_ceil(M);
    let rows = s.batch * s.h.div_ceil(M);
    let row_bytes = E * tw * (s.cin + s.cout) * std::mem::size_of::<f32>();
    let group = (group_bytes / row_bytes).clamp(1, rows);
    // `dU` as `[36, cout / CB, cin, CB]`: one task's sum each, the tasks of
    // one `e` next to each other so that `V[·][e]` stays in cache.
    let mut du = zeroed(E * s.cin * s.cout);
    let (mut v, mut dz) = (zeroed(group * tw * E * s.cin), zeroed(group * tw * E * s.cout));
    // Groups in order, and within a group the tiles in order: the same sums
    // whatever the thread count.
    for first in (0..rows).step_by(group) {
        let rows = first..(first + group).min(rows);
        let n = rows.len() * tw;
        let v = &mut v[..n * E * s.cin];
        let dz = &mut dz[..n * E * s.cout];
        transform_rows(x, &s, rows.start, v);
        for_each_chunk(dz, tw * E * s.cout, |r, dz| {
            for (tx, dz) in dz.chunks_exact_mut(E * s.cout).enumerate() {
                vectorized(GradTile { grad, s: &s, row: rows.start + r, tx, dz });
            }
        });
        let (v, dz) = (&*v, &*dz);
        for_each_chunk(&mut du, s.cin * cb, |i, acc| {
            let blocks = s.cout / cb;
            launch(WeightProducts { v, dz, s: &s, j: i % blocks, e: i / blocks, acc }, &s);
        });
    }
    let mut packed = zeroed(9 * s.cin * s.cout);
    for_each_chunk(&mut packed, 9 * s.cin * cb, |j, g| {
        launch(FilterGrad { du: &du, j, cin: s.cin, blocks: s.cout / cb, g }, &s);
    });
    unpack_blocks(&packed, &s)
}

/// `dZ = A dY Aᵀ` of tile `tx` of tile row `row`: `dz` is `[36, cout]`.
struct GradTile<'a> {
    grad: &'a [f32],
    s: &'a ConvShape,
    row: usize,
    tx: usize,
    dz: &'a mut [f32],
}

impl Pass for GradTile<'_> {
    #[inline(always)]
    fn run(self) {
        let s = self.s;
        let th = s.h.div_ceil(M);
        let len = s.h * s.w * s.cout;
        let image = &self.grad[(self.row / th) * len..][..len];
        let (ty, tx) = (self.row % th, self.tx);
        // The tile's output pixels; `None` past the image's edges, where the
        // forward pass dropped its values.
        let mut pixels = [[None; M]; M];
        for (i, row) in pixels.iter_mut().enumerate() {
            let oy = ty * M + i;
            for (j, px) in row.iter_mut().enumerate() {
                let ox = tx * M + j;
                *px = (oy < s.h && ox < s.w).then_some((oy * s.w + ox) * s.cout);
            }
        }
        let mut c = 0;
        while c + L <= s.cout {
            grad_lanes::<L>(image, &pixels, s.cout, c, self.dz);
            c += L;
        }
        for c in c..s.cout {
            grad_lanes::<1>(image, &pixels, s.cout, c, self.dz);
        }
    }
}

/// `A y`: one column (or row) of an output tile's gradient.
#[inline(always)]
fn a(y: [f32; M]) -> [f32; T] {
    let (even, odd) = (y[0] + y[2], y[1] + y[3]);
    let (even4, odd2) = (y[0] + y[2] * 4.0, y[1] * 2.0 + y[3] * 8.0);
    [y[0], even + odd, even - odd, even4 + odd2, even4 - odd2, y[3]]
}

/// `Gᵀ d`: one column (or row) of a filter's transformed gradient.
#[inline(always)]
fn gt(d: [f32; T]) -> [f32; 3] {
    let (sum, diff) = (d[1] + d[2], d[2] - d[1]);
    let (sum2, diff2) = (d[3] + d[4], d[3] - d[4]);
    [
        d[0] * 0.25 - sum * (1.0 / 6.0) + sum2 * (1.0 / 24.0),
        diff * (1.0 / 6.0) + diff2 * (1.0 / 12.0),
        (sum2 - sum) * (1.0 / 6.0) + d[5],
    ]
}

/// Channels `c..c + N` of the output tile at `pixels` of `image`, into
/// `dz` (`[36, cout]`), lane by lane (see [`super::input_lanes`]).
#[inline(always)]
fn grad_lanes<const N: usize>(image: &[f32], pixels: &[[Option<usize>; M]; M], cout: usize, c: usize, dz: &mut [f32]) {
    let mut y = [[[0.0f32; N]; M]; M];
    for (row, at) in y.iter_mut().zip(pixels) {
        for (px, at) in row.iter_mut().zip(at) {
            if let Some(at) = at {
                px.copy_from_slice(&image[at + c..][..N]);
            }
        }
    }
    let mut cols = [[[0.0f32; N]; M]; T];
    for j in 0..M {
        for l in 0..N {
            let r = a([y[0][j][l], y[1][j][l], y[2][j][l], y[3][j][l]]);
            for i in 0..T {
                cols[i][j][l] = r[i];
            }
        }
    }
    for (i, row) in cols.iter().enumerate() {
        let mut out = [[0.0f32; N]; T];
        for l in 0..N {
            let r = a([row[0][l], row[1][l], row[2][l], row[3][l]]);
            for j in 0..T {
                out[j][l] = r[j];
            }
        }
        for (j, o) in out.iter().enumerate() {
            dz[(i * T + j) * cout + c..][..N].copy_from_slice(o);
        }
    }
}

/// `acc += Σ_t V[t][e]ᵀ dZ[t][e]` for output channels `j·CB..(j + 1)·CB`:
/// `acc` is `[cin, CB]`, `v` `[tiles, 36, cin]`, `dz` `[tiles, 36, cout]`.
struct WeightProducts<'a> {
    v: &'a [f32],
    dz: &'a [f32],
    s: &'a ConvShape,
    j: usize,
    e: usize,
    acc: &'a mut [f32],
}

impl Kernel for WeightProducts<'_> {
    /// `Q` input channels' `CB`-wide rows of `acc` stay in registers while
    /// every tile's products are added to them, tile by tile in order.
    #[inline(always)]
    fn run<const CB: usize, const Q: usize, const FMA: bool>(mut self) {
        let cin = self.s.cin;
        let mut ci = 0;
        while ci + Q <= cin {
            self.rows::<CB, Q, FMA>(ci);
            ci += Q;
        }
        for ci in ci..cin {
            self.rows::<CB, 1, FMA>(ci);
        }
    }
}

impl WeightProducts<'_> {
    /// Rows `ci..ci + Q` of `acc`.
    #[inline(always)]
    fn rows<const CB: usize, const Q: usize, const FMA: bool>(&mut self, ci: usize) {
        let (cin, cout, e) = (self.s.cin, self.s.cout, self.e);
        let tiles = self.v.len() / (E * cin);
        let mut acc = [[0.0f32; CB]; Q];
        for (q, a) in acc.iter_mut().enumerate() {
            a.copy_from_slice(&self.acc[(ci + q) * CB..][..CB]);
        }
        for t in 0..tiles {
            let mut g = [0.0f32; CB];
            g.copy_from_slice(&self.dz[(t * E + e) * cout + self.j * CB..][..CB]);
            let x = &self.v[(t * E + e) * cin + ci..][..Q];
            for q in 0..Q {
                let xv = x[q];
                for c in 0..CB {
                    acc[q][c] = madd::<FMA>(xv, g[c], acc[q][c]);
                }
            }
        }
        for (q, a) in acc.iter().enumerate() {
            self.acc[(ci + q) * CB..][..CB].copy_from_slice(a);
        }
    }
}

/// `dg = Gᵀ dU G` of block `j` of output channels: `du` is `[36, blocks,
/// cin, CB]`, `g` [`crate::conv::pack_blocks`]' `[3, 3, cin, CB]` of the
/// block.
struct FilterGrad<'a> {
    du: &'a [f32],
    j: usize,
    cin: usize,
    blocks: usize,
    g: &'a mut [f32],
}

impl Kernel for FilterGrad<'_> {
    #[inline(always)]
    fn run<const CB: usize, const Q: usize, const FMA: bool>(self) {
        let Self { du, j, cin, blocks, g } = self;
        for ci in 0..cin {
            let mut d = [[[0.0f32; CB]; T]; T];
            for (e, v) in d.as_flattened_mut().iter_mut().enumerate() {
                v.copy_from_slice(&du[((e * blocks + j) * cin + ci) * CB..][..CB]);
            }
            let mut cols = [[[0.0f32; CB]; T]; 3];
            for x in 0..T {
                for l in 0..CB {
                    let r = gt([d[0][x][l], d[1][x][l], d[2][x][l], d[3][x][l], d[4][x][l], d[5][x][l]]);
                    for y in 0..3 {
                        cols[y][x][l] = r[y];
                    }
                }
            }
            for (ky, c) in cols.iter().enumerate() {
                let mut out = [[0.0f32; CB]; 3];
                for l in 0..CB {
                    let r = gt([c[0][l], c[1][l], c[2][l], c[3][l], c[4][l], c[5][l]]);
                    for kx in 0..3 {
                        out[kx][l] = r[kx];
                    }
                }
                for (kx, o) in out.iter().enumerate() {
                    g[((ky * 3 + kx) * cin + ci) * CB..][..CB].copy_from_slice(o);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{assert_close, naive_grads, noise};

    #[test]
    fn weight_gradient_matches_the_definition() {
        let shapes = [
            ConvShape { batch: 2, h: 8, w: 12, cin: 16, cout: 32, k: 3, stride: 1 },
            ConvShape { batch: 3, h: 7, w: 5, cin: 20, cout: 24, k: 3, stride: 1 },
            ConvShape { batch: 1, h: 9, w: 17, cin: 17, cout: 18, k: 3, stride: 1 },
        ];
        for s in shapes {
            let x = noise(s.input_len(), 1);
            let w = noise(9 * s.cin * s.cout, 2);
            let g = noise(s.output_len(), 3);
            let (_, want) = naive_grads(&x, &w, &g, s);
            let whole = grad_weight_in_groups(&x, &g, s, GROUP_BYTES);
            assert_close(&whole, &want, &format!("{s:?}"));
            // The tiles are summed in the same order however they are
            // grouped: the same bits.
            for group_bytes in [1, 100_000] {
                assert_eq!(
                    grad_weight_in_groups(&x, &g, s, group_bytes),
                    whole,
                    "{s:?}, groups of {group_bytes} bytes"
                );
            }
        }
    }
}
