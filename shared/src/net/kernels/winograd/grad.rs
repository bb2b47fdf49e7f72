//! The weight gradient of [`super::conv3x3`] by the same transforms: with
//! `Z = U ⊙ V` a tile's products and `Y = Aᵀ Z A` its output, the output
//! gradient `dY` gives `dZ = A dY Aᵀ`, then `dU = Σ_tiles dZ ⊙ V` (36
//! products of `cin × tiles` by `tiles × cout`) and `dg = Gᵀ dU G`.

use super::super::{block, for_each_chunk, launch, unpack_blocks, ConvShape, Kernel};
use super::{vectorized, InputTile, Pass, E, GROUP_BYTES, L, M, T};

/// The gradient of the convolution `s` (see [`super::applies`]) with
/// respect to its weights (`[cout, cin, 3, 3]`), given its input `x` and its
/// output's gradient `grad`.
pub(in super::super) fn grad_weight3x3(x: &[f32], grad: &[f32], s: ConvShape) -> Vec<f32> {
    grad_weight_in_groups(x, grad, s, GROUP_BYTES)
}

/// Transformed weight gradients up to this size go through Winograd. The
/// paper preset's 512-channel layer (38 MB of them) ran 6× slower than the
/// direct kernel, for a reason not yet found, and stays direct; its
/// 64- to 256-channel layers ran 1.2–2× faster.
const MAX_WEIGHT_BYTES: usize = 10 << 20;

/// Whether [`grad_weight3x3`] computes the weight gradient of `s`.
pub(in super::super) fn applies(s: &ConvShape) -> bool {
    super::applies(s) && E * s.cin * s.cout * std::mem::size_of::<f32>() <= MAX_WEIGHT_BYTES
}

fn grad_weight_in_groups(x: &[f32], grad: &[f32], s: ConvShape, group_bytes: usize) -> Vec<f32> {
    assert!(s.k == 3 && s.stride == 1, "not a 3×3 stride-1 convolution: {s:?}");
    let cb = block(&s);
    let tw = s.w.div_ceil(M);
    let rows = s.batch * s.h.div_ceil(M);
    let row_bytes = E * tw * (s.cin + s.cout) * std::mem::size_of::<f32>();
    let group = (group_bytes / row_bytes).clamp(1, rows);
    // `dU` as `[cout / CB, 36, cin, CB]`: one task's sum each.
    let mut du = vec![0.0; E * s.cin * s.cout];
    let (mut v, mut dz) = (vec![0.0; group * tw * E * s.cin], vec![0.0; group * tw * E * s.cout]);
    // Groups in order, and within a group the tiles in order: the same sums
    // whatever the thread count.
    for first in (0..rows).step_by(group) {
        let rows = first..(first + group).min(rows);
        let n = rows.len() * tw;
        let v = &mut v[..n * E * s.cin];
        let dz = &mut dz[..n * E * s.cout];
        for_each_chunk(v, tw * E * s.cin, |r, v| {
            for (tx, v) in v.chunks_exact_mut(E * s.cin).enumerate() {
                vectorized(InputTile { x, s: &s, row: rows.start + r, tx, v });
            }
        });
        for_each_chunk(dz, tw * E * s.cout, |r, dz| {
            for (tx, dz) in dz.chunks_exact_mut(E * s.cout).enumerate() {
                vectorized(GradTile { grad, s: &s, row: rows.start + r, tx, dz });
            }
        });
        let (v, dz) = (&*v, &*dz);
        for_each_chunk(&mut du, s.cin * cb, |i, acc| {
            launch(WeightProducts { v, dz, s: &s, j: i / E, e: i % E, acc }, &s);
        });
    }
    let mut packed = vec![0.0; 9 * s.cin * s.cout];
    for_each_chunk(&mut packed, 9 * s.cin * cb, |j, g| {
        launch(FilterGrad { du: &du[j * E * s.cin * cb..][..E * s.cin * cb], cin: s.cin, g }, &s);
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
    #[inline(always)]
    fn run<const CB: usize, const Q: usize, const FMA: bool>(mut self) {
        let tiles = self.v.len() / (E * self.s.cin);
        let mut t = 0;
        while t + Q <= tiles {
            self.tiles::<CB, Q, FMA>(t);
            t += Q;
        }
        for t in t..tiles {
            self.tiles::<CB, 1, FMA>(t);
        }
    }
}

impl WeightProducts<'_> {
    /// Tiles `t..t + Q`: each row of `acc` loaded once takes `Q` tiles'
    /// products.
    #[inline(always)]
    fn tiles<const CB: usize, const Q: usize, const FMA: bool>(&mut self, t: usize) {
        let (cin, cout, e) = (self.s.cin, self.s.cout, self.e);
        let mut gv = [[0.0f32; CB]; Q];
        let mut xs = [&self.v[..0]; Q];
        for q in 0..Q {
            gv[q].copy_from_slice(&self.dz[((t + q) * E + e) * cout + self.j * CB..][..CB]);
            xs[q] = &self.v[((t + q) * E + e) * cin..][..cin];
        }
        for (ci, row) in self.acc.chunks_exact_mut(CB).enumerate().take(cin) {
            let mut r = [0.0f32; CB];
            r.copy_from_slice(row);
            for q in 0..Q {
                let xv = xs[q][ci];
                for c in 0..CB {
                    r[c] = super::super::madd::<FMA>(xv, gv[q][c], r[c]);
                }
            }
            row.copy_from_slice(&r);
        }
    }
}

/// `dg = Gᵀ dU G` of one block of output channels: `du` is `[36, cin, CB]`,
/// `g` [`super::super::pack_blocks`]' `[3, 3, cin, CB]`.
struct FilterGrad<'a> {
    du: &'a [f32],
    cin: usize,
    g: &'a mut [f32],
}

impl Kernel for FilterGrad<'_> {
    #[inline(always)]
    fn run<const CB: usize, const Q: usize, const FMA: bool>(self) {
        let Self { du, cin, g } = self;
        for ci in 0..cin {
            let mut d = [[[0.0f32; CB]; T]; T];
            for (e, v) in d.as_flattened_mut().iter_mut().enumerate() {
                v.copy_from_slice(&du[(e * cin + ci) * CB..][..CB]);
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
    use super::super::super::tests::{assert_close, naive_grads, noise};
    use super::*;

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
