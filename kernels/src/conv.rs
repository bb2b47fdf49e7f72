//! Direct convolution on channels-last (NHWC) `f32` slices, with its input
//! and weight gradients and the ReLU's: each output pixel keeps its output
//! channels in registers (a tile of [`crate::simd::launch`]) and walks the
//! taps and input channels directly, the weights repacked per call from
//! burn's `[cout, cin, k, k]` so that each block of output channels reads
//! its own contiguously. The 3×3 stride-1 layers with enough channels and
//! pixels go through the Winograd form instead (`winograd/mod.rs`).

use crate::simd::{block, launch, madd, rows_madd, Kernel};
use crate::threads::{for_each_chunk, map_indices, map_pairs, zeroed};
use crate::winograd;

/// One square convolution over NHWC data: kernel `k` with padding `k / 2`
/// and stride `stride`; `h × w` is the input size.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvShape {
    pub batch: usize,
    pub h: usize,
    pub w: usize,
    pub cin: usize,
    pub cout: usize,
    pub k: usize,
    pub stride: usize,
}

impl ConvShape {
    pub fn pad(&self) -> usize {
        self.k / 2
    }

    /// Output height and width.
    pub fn out_hw(&self) -> (usize, usize) {
        let p = self.pad();
        ((self.h + 2 * p - self.k) / self.stride + 1, (self.w + 2 * p - self.k) / self.stride + 1)
    }

    /// Odd kernels at stride 1, and 1×1 kernels at any stride: what
    /// [`conv2d_grad_input`] handles (the network has nothing else).
    pub fn supported(&self) -> bool {
        self.k % 2 == 1 && (self.stride == 1 || self.k == 1) && self.stride >= 1
    }

    pub(crate) fn input_len(&self) -> usize {
        self.batch * self.h * self.w * self.cin
    }

    pub(crate) fn output_len(&self) -> usize {
        let (oh, ow) = self.out_hw();
        self.batch * oh * ow * self.cout
    }

    /// The input pixels (their `cin` values) under tap `(ky, kx)` of output
    /// pixels `(oy, ox..ox + Q)` of `image`; `zeros` where that is padding.
    #[inline(always)]
    fn input_rows<'a, const Q: usize>(
        &self,
        image: &'a [f32],
        zeros: &'a [f32],
        [oy, ox]: [usize; 2],
        [ky, kx]: [usize; 2],
    ) -> [&'a [f32]; Q] {
        let mut rows = [&zeros[..self.cin]; Q];
        for (q, row) in rows.iter_mut().enumerate() {
            if let Some(i) = self.input_pixel(oy, ox + q, ky, kx) {
                *row = &image[i * self.cin..][..self.cin];
            }
        }
        rows
    }

    /// Row `ky` of the taps of output pixels `(oy, ox..ox + Q)`: for each
    /// pixel its `k · cin` inputs under taps `(ky, 0..k)`, which are
    /// contiguous; `zeros` where that input row is padding. `None` where a
    /// pixel's taps reach past the left or right edge (a row's ends).
    #[inline(always)]
    fn tap_rows<'a, const Q: usize>(
        &self,
        image: &'a [f32],
        zeros: &'a [f32],
        [oy, ox]: [usize; 2],
        ky: usize,
    ) -> Option<[&'a [f32]; Q]> {
        let len = self.k * self.cin;
        let left = (ox * self.stride).checked_sub(self.pad())?;
        if (ox + Q - 1) * self.stride + self.k - self.pad() > self.w {
            return None;
        }
        let mut rows = [&zeros[..len]; Q];
        let Some(iy) = (oy * self.stride + ky).checked_sub(self.pad()).filter(|&iy| iy < self.h) else {
            return Some(rows);
        };
        for (q, row) in rows.iter_mut().enumerate() {
            *row = &image[(iy * self.w + left + q * self.stride) * self.cin..][..len];
        }
        Some(rows)
    }

    /// The input pixel under tap `(ky, kx)` of output pixel `(oy, ox)`, if
    /// it is not padding.
    #[inline(always)]
    fn input_pixel(&self, oy: usize, ox: usize, ky: usize, kx: usize) -> Option<usize> {
        let iy = (oy * self.stride + ky).checked_sub(self.pad())?;
        let ix = (ox * self.stride + kx).checked_sub(self.pad())?;
        (iy < self.h && ix < self.w).then_some(iy * self.w + ix)
    }
}

/// What [`conv2d`] does to its output before storing it: add a residual
/// (a tensor of the output's shape), then the activation.
#[derive(Clone, Copy, Debug)]
pub struct Epilogue<'a> {
    pub residual: Option<&'a [f32]>,
    pub activation: Activation,
}

impl Epilogue<'_> {
    /// Store the convolution as it is.
    pub const NONE: Self = Self { residual: None, activation: Activation::Linear };
}

/// The nonlinearity after a convolution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Activation {
    /// None: the output as it is.
    Linear,
    /// `max(x, 0)`.
    Relu,
    /// `x` where positive, `slope · x` elsewhere (`0 < slope < 1`): a unit
    /// negative at every pixel still passes a gradient, so it cannot die.
    Leaky(f32),
}

impl Activation {
    /// A ReLU with `slope` below zero: [`Self::Relu`] at 0 (bit for bit).
    pub fn relu_with_slope(slope: f32) -> Self {
        if slope == 0.0 {
            Self::Relu
        } else {
            Self::Leaky(slope)
        }
    }

    /// Applies the activation to `out` in place.
    pub fn apply(self, out: &mut [f32]) {
        match self {
            Self::Linear => {}
            Self::Relu => out.iter_mut().for_each(|v| *v = v.max(0.0)),
            Self::Leaky(slope) => out.iter_mut().for_each(|v| {
                if *v < 0.0 {
                    *v *= slope;
                }
            }),
        }
    }

    /// The gradient through the activation, given its output's gradient
    /// and its output (whose sign is its input's: ReLU's rule, burn's too,
    /// passes nothing where the output is 0).
    pub fn grad(self, grad: &[f32], out: &[f32]) -> Vec<f32> {
        assert_eq!(grad.len(), out.len(), "activation gradient");
        match self {
            Self::Linear => grad.to_vec(),
            Self::Relu => map_pairs(grad, out, |(g, o)| if *o > 0.0 { *g } else { 0.0 }),
            Self::Leaky(slope) => map_pairs(grad, out, move |(g, o)| if *o > 0.0 { *g } else { *g * slope }),
        }
    }
}

/// `y[b, oy, ox, co] = bias[co] + Σ x[b, iy, ix, ci] · weight[co, ci, ky, kx]`,
/// then the `epilogue`. `x`: `[batch, h, w, cin]`, `weight`: `[cout, cin,
/// k, k]`, `bias`: `[cout]` → `[batch, oh, ow, cout]`.
pub fn conv2d(x: &[f32], weight: &[f32], bias: &[f32], s: ConvShape, epilogue: Epilogue) -> Vec<f32> {
    assert_eq!(weight.len(), s.k * s.k * s.cin * s.cout, "weight of {s:?}");
    let taps = s.k * s.k;
    let packed = pack_blocks(&s, |co, ci, t| weight[(co * s.cin + ci) * taps + t]);
    conv2d_packed(x, &packed, bias, s, epilogue)
}

/// [`conv2d`] with the weights already in [`pack_blocks`]'s layout.
fn conv2d_packed(x: &[f32], weight: &[f32], bias: &[f32], s: ConvShape, epilogue: Epilogue) -> Vec<f32> {
    assert!(s.supported(), "unsupported convolution {s:?}");
    assert_eq!(x.len(), s.input_len(), "input of {s:?}");
    assert_eq!(bias.len(), s.cout, "bias of {s:?}");
    if let Some(r) = epilogue.residual {
        assert_eq!(r.len(), s.output_len(), "residual of {s:?}");
    }
    if winograd::applies(&s) {
        return winograd::conv3x3(x, weight, bias, s, epilogue);
    }
    let (oh, ow) = s.out_hw();
    let mut out = zeroed(s.output_len());
    if out.is_empty() {
        return out;
    }
    let zeros = vec![0.0; s.k * s.cin];
    let row = |r: usize, out: &mut [f32]| {
        let (b, oy) = (r / oh, r % oh);
        let image = &x[b * s.h * s.w * s.cin..][..s.h * s.w * s.cin];
        launch(ConvRow { image, zeros: &zeros, weight, bias, s: &s, oy, out: &mut *out }, &s);
        // The row is still in cache: the epilogue costs one pass over it.
        if let Some(res) = epilogue.residual {
            let len = out.len();
            for (v, r) in out.iter_mut().zip(&res[r * len..][..len]) {
                *v += r;
            }
        }
        epilogue.activation.apply(out);
    };
    for_each_chunk(&mut out, ow * s.cout, row);
    out
}

/// The gradient of [`conv2d`] with respect to `x`, given the output's
/// gradient `grad` (`[batch, oh, ow, cout]`).
pub fn conv2d_grad_input(grad: &[f32], weight: &[f32], s: ConvShape) -> Vec<f32> {
    assert!(s.supported(), "unsupported convolution {s:?}");
    assert_eq!(grad.len(), s.output_len(), "output gradient of {s:?}");
    let (oh, ow) = s.out_hw();
    let (k, cin, cout) = (s.k, s.cin, s.cout);
    assert_eq!(weight.len(), k * k * cin * cout, "weight of {s:?}");
    // A stride-1 convolution's input gradient is the convolution of the
    // output gradient with the kernel flipped and its channels swapped,
    // packed straight from `weight`.
    let back = ConvShape { batch: s.batch, h: oh, w: ow, cin: cout, cout: cin, k, stride: 1 };
    let taps = k * k;
    let flipped = pack_blocks(&back, |ci, co, t| weight[(co * cin + ci) * taps + taps - 1 - t]);
    let dense = conv2d_packed(grad, &flipped, &vec![0.0; cin], back, Epilogue::NONE);
    if s.stride == 1 {
        return dense;
    }
    // A strided 1×1 convolution reads every `stride`-th pixel: the gradient
    // goes back to those and the rest get none.
    let mut out = zeroed(s.input_len());
    for b in 0..s.batch {
        for oy in 0..oh {
            for ox in 0..ow {
                let to = ((b * s.h + oy * s.stride) * s.w + ox * s.stride) * cin;
                let from = ((b * oh + oy) * ow + ox) * cin;
                out[to..to + cin].copy_from_slice(&dense[from..from + cin]);
            }
        }
    }
    out
}

/// The gradients of [`conv2d`] with respect to `weight` (`[cout, cin, k,
/// k]`) and `bias` (`[cout]`).
pub fn conv2d_grad_weight(x: &[f32], grad: &[f32], s: ConvShape) -> (Vec<f32>, Vec<f32>) {
    assert!(s.supported(), "unsupported convolution {s:?}");
    assert_eq!(x.len(), s.input_len(), "input of {s:?}");
    assert_eq!(grad.len(), s.output_len(), "output gradient of {s:?}");
    if winograd::grad_applies(&s) {
        return (winograd::grad_weight3x3(x, grad, s), bias_grad(grad, s));
    }
    let (oh, ow) = s.out_hw();
    let wlen = s.k * s.k * s.cin * s.cout;
    let per_chunk = images_per_chunk(&s);
    let zeros = vec![0.0; s.cin];
    let image = |b: usize| &x[b * s.h * s.w * s.cin..][..s.h * s.w * s.cin];
    let grad_of = |b: usize| &grad[b * oh * ow * s.cout..][..oh * ow * s.cout];
    let chunk = |c: usize| {
        let images = c * per_chunk..((c + 1) * per_chunk).min(s.batch);
        // Within a chunk, the blocks of output channels run in parallel too
        // (a batch of one still uses every core): each owns its packed rows.
        let mut gw = zeroed(wlen);
        for_each_chunk(&mut gw, s.k * s.k * s.cin * block(&s), |j, acc| {
            for b in images.clone() {
                launch(
                    WeightGradBlock { image: image(b), zeros: &zeros, grad: grad_of(b), s: &s, j, acc: &mut *acc },
                    &s,
                );
            }
        });
        gw
    };
    let total = sum_in_order(map_indices(s.batch.div_ceil(per_chunk), chunk), wlen);
    (unpack_blocks(&total, &s), bias_grad(grad, s))
}

/// Images are summed in groups of this many ([`WEIGHT_CHUNKS`] groups),
/// each group on its own, then the groups in order: the same sums whatever
/// the thread count.
fn images_per_chunk(s: &ConvShape) -> usize {
    s.batch.div_ceil(WEIGHT_CHUNKS).max(1)
}

/// The gradient of [`conv2d`]'s bias, `Σ grad` over every output pixel, in
/// the weight gradient's groups of images ([`images_per_chunk`]).
fn bias_grad(grad: &[f32], s: ConvShape) -> Vec<f32> {
    let (oh, ow) = s.out_hw();
    let (per_chunk, image_len) = (images_per_chunk(&s), oh * ow * s.cout);
    let chunk = |c: usize| {
        let images = c * per_chunk..((c + 1) * per_chunk).min(s.batch);
        let mut sum = vec![0.0; s.cout];
        for g_px in grad[images.start * image_len..images.end * image_len].chunks_exact(s.cout) {
            for (a, g) in sum.iter_mut().zip(g_px) {
                *a += g;
            }
        }
        sum
    };
    sum_in_order(map_indices(s.batch.div_ceil(per_chunk), chunk), s.cout)
}

/// The element-wise sum of `parts` (each `len` long), in their order.
fn sum_in_order(parts: Vec<Vec<f32>>, len: usize) -> Vec<f32> {
    let mut parts = parts.into_iter();
    let mut total = parts.next().unwrap_or_else(|| vec![0.0; len]);
    for p in parts {
        for (t, v) in total.iter_mut().zip(&p) {
            *t += v;
        }
    }
    total
}

/// The weights `w(co, ci, tap)` of convolution `s` as `[cout / CB, k, k,
/// cin, CB]` (`CB` = [`block`]): each block of output channels' weights
/// contiguous, in the order the kernels read them.
pub(crate) fn pack_blocks(s: &ConvShape, w: impl Fn(usize, usize, usize) -> f32 + Sync + Send) -> Vec<f32> {
    let (cb, taps) = (block(s), s.k * s.k);
    let mut out = zeroed(taps * s.cin * s.cout);
    for_each_chunk(&mut out, taps * s.cin * cb, |j, block| {
        for (t, tap) in block.chunks_exact_mut(s.cin * cb).enumerate() {
            for (ci, row) in tap.chunks_exact_mut(cb).enumerate() {
                for (c, v) in row.iter_mut().enumerate() {
                    *v = w(j * cb + c, ci, t);
                }
            }
        }
    });
    out
}

/// The inverse of [`pack_blocks`].
pub(crate) fn unpack_blocks(packed: &[f32], s: &ConvShape) -> Vec<f32> {
    let (cb, taps) = (block(s), s.k * s.k);
    let mut out = zeroed(packed.len());
    for_each_chunk(&mut out, s.cin * taps, |co, filter| {
        let (j, c) = (co / cb, co % cb);
        let block = &packed[j * taps * s.cin * cb..][..taps * s.cin * cb];
        for (ci, taps_of) in filter.chunks_exact_mut(taps).enumerate() {
            for (t, v) in taps_of.iter_mut().enumerate() {
                *v = block[(t * s.cin + ci) * cb + c];
            }
        }
    });
    out
}

/// Input channels up to which [`ConvRow`] takes a row of taps at once
/// (applied to every width, 6–8% off the CPU preset's train step in three
/// alternating pairs of runs, but no gain, at times a loss, on wide layers;
/// with this cutoff the gain is within the machine's noise).
const FEW_CHANNELS: usize = 16;

/// Images' weight gradients are summed in this many groups.
const WEIGHT_CHUNKS: usize = 8;

/// One output row of [`conv2d`], `CB` output channels at a time.
struct ConvRow<'a> {
    image: &'a [f32],
    /// `k · cin` zeros: what a row of taps on padding reads.
    zeros: &'a [f32],
    weight: &'a [f32],
    bias: &'a [f32],
    s: &'a ConvShape,
    oy: usize,
    out: &'a mut [f32],
}

impl Kernel for ConvRow<'_> {
    #[inline(always)]
    fn run<const CB: usize, const Q: usize, const FMA: bool>(mut self) {
        // A block's weights serve the whole row before the next block's
        // are read: wide layers' weights do not fit the L2 cache whole.
        let (_, ow) = self.s.out_hw();
        for j in 0..self.s.cout / CB {
            let mut ox = 0;
            while ox + Q <= ow {
                self.pixels::<CB, Q, FMA>(j, ox);
                ox += Q;
            }
            for ox in ox..ow {
                self.pixels::<CB, 1, FMA>(j, ox);
            }
        }
    }
}

impl ConvRow<'_> {
    /// Output channels `j·CB..(j + 1)·CB` of pixels `ox..ox + Q`: each
    /// weight row loaded once serves `Q` pixels.
    #[inline(always)]
    fn pixels<const CB: usize, const Q: usize, const FMA: bool>(&mut self, j: usize, ox: usize) {
        let (image, weight, bias, s, oy) = (self.image, self.weight, self.bias, self.s, self.oy);
        let (cin, cout) = (s.cin, s.cout);
        let weight = &weight[j * s.k * s.k * cin * CB..][..s.k * s.k * cin * CB];
        let mut acc = [[0.0f32; CB]; Q];
        for a in &mut acc {
            a.copy_from_slice(&bias[j * CB..][..CB]);
        }
        // With few input channels, where loop overhead dominates, a row of
        // taps as one run of `k · cin` inputs where it lies inside the image
        // (the same sums in the same order as tap by tap).
        for ky in 0..s.k {
            let row_of_taps = &weight[ky * s.k * cin * CB..][..s.k * cin * CB];
            let whole_row = (cin <= FEW_CHANNELS).then(|| s.tap_rows::<Q>(image, self.zeros, [oy, ox], ky)).flatten();
            match whole_row {
                Some(xs) => rows_madd::<CB, Q, FMA>(&mut acc, row_of_taps, xs, s.k * cin),
                None => {
                    for kx in 0..s.k {
                        let xs = s.input_rows::<Q>(image, self.zeros, [oy, ox], [ky, kx]);
                        rows_madd::<CB, Q, FMA>(&mut acc, &row_of_taps[kx * cin * CB..][..cin * CB], xs, cin);
                    }
                }
            }
        }
        for (q, a) in acc.iter().enumerate() {
            self.out[(ox + q) * cout + j * CB..][..CB].copy_from_slice(a);
        }
    }
}

/// One image's contribution to the gradient of output channels
/// `j·CB..(j + 1)·CB` of [`conv2d_grad_weight`]: `acc` is that block's
/// packed rows.
struct WeightGradBlock<'a> {
    image: &'a [f32],
    zeros: &'a [f32],
    grad: &'a [f32],
    s: &'a ConvShape,
    j: usize,
    acc: &'a mut [f32],
}

impl Kernel for WeightGradBlock<'_> {
    #[inline(always)]
    fn run<const CB: usize, const Q: usize, const FMA: bool>(self) {
        let Self { image, zeros, grad, s, j, acc } = self;
        let (oh, ow) = s.out_hw();
        for oy in 0..oh {
            let mut ox = 0;
            while ox + Q <= ow {
                weight_grad_pixels::<CB, Q, FMA>(image, zeros, grad, s, acc, [j, oy, ox]);
                ox += Q;
            }
            for ox in ox..ow {
                weight_grad_pixels::<CB, 1, FMA>(image, zeros, grad, s, acc, [j, oy, ox]);
            }
        }
    }
}

/// Output channels `j·CB..(j + 1)·CB` of pixels `ox..ox + Q` of row `oy`:
/// each row of the block's weight gradient (`acc_w`) loaded once takes `Q`
/// pixels' products.
#[inline(always)]
fn weight_grad_pixels<const CB: usize, const Q: usize, const FMA: bool>(
    image: &[f32],
    zeros: &[f32],
    grad: &[f32],
    s: &ConvShape,
    acc_w: &mut [f32],
    [j, oy, ox]: [usize; 3],
) {
    let (cin, cout) = (s.cin, s.cout);
    let (_, ow) = s.out_hw();
    let mut gv = [[0.0f32; CB]; Q];
    for (q, g) in gv.iter_mut().enumerate() {
        g.copy_from_slice(&grad[(oy * ow + ox + q) * cout + j * CB..][..CB]);
    }
    for ky in 0..s.k {
        for kx in 0..s.k {
            let xs = s.input_rows::<Q>(image, zeros, [oy, ox], [ky, kx]);
            let tap = &mut acc_w[(ky * s.k + kx) * cin * CB..][..cin * CB];
            for ci in 0..cin {
                let row = &mut tap[ci * CB..][..CB];
                let mut r = [0.0f32; CB];
                r.copy_from_slice(row);
                for q in 0..Q {
                    let xv = xs[q][ci];
                    for c in 0..CB {
                        r[c] = madd::<FMA>(xv, gv[q][c], r[c]);
                    }
                }
                row.copy_from_slice(&r);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{assert_close, naive_conv, naive_grads, noise};

    /// Every channel block (32 … 1), both strides, borders everywhere, and
    /// rows of taps taken whole (`w: 20`: pixels 8..16 of a row).
    const SHAPES: [ConvShape; 9] = [
        ConvShape { batch: 2, h: 4, w: 20, cin: 8, cout: 8, k: 3, stride: 1 },
        ConvShape { batch: 2, h: 3, w: 5, cin: 8, cout: 64, k: 1, stride: 1 },
        ConvShape { batch: 2, h: 5, w: 9, cin: 8, cout: 6, k: 3, stride: 1 },
        ConvShape { batch: 2, h: 6, w: 5, cin: 3, cout: 8, k: 3, stride: 1 },
        ConvShape { batch: 3, h: 4, w: 8, cin: 8, cout: 16, k: 1, stride: 2 },
        ConvShape { batch: 1, h: 5, w: 7, cin: 5, cout: 4, k: 3, stride: 1 },
        ConvShape { batch: 2, h: 4, w: 4, cin: 4, cout: 1, k: 1, stride: 1 },
        ConvShape { batch: 2, h: 3, w: 4, cin: 64, cout: 64, k: 3, stride: 1 },
        ConvShape { batch: 9, h: 2, w: 2, cin: 2, cout: 96, k: 1, stride: 1 },
    ];

    #[test]
    fn conv_matches_the_definition() {
        for s in SHAPES {
            let x = noise(s.input_len(), 1);
            let w = noise(s.k * s.k * s.cin * s.cout, 2);
            let bias = noise(s.cout, 3);
            let want = naive_conv(&x, &w, &bias, s);
            assert_close(&conv2d(&x, &w, &bias, s, Epilogue::NONE), &want, &format!("{s:?}"));
            let residual = noise(want.len(), 10);
            let fused: Vec<f32> = want.iter().zip(&residual).map(|(v, r)| (v + r).max(0.0)).collect();
            let epilogue = Epilogue { residual: Some(&residual), activation: Activation::Relu };
            assert_close(&conv2d(&x, &w, &bias, s, epilogue), &fused, &format!("residual + relu {s:?}"));
            let leaky: Vec<f32> = want.iter().map(|&v| if v < 0.0 { 0.1 * v } else { v }).collect();
            let epilogue = Epilogue { residual: None, activation: Activation::Leaky(0.1) };
            assert_close(&conv2d(&x, &w, &bias, s, epilogue), &leaky, &format!("leaky {s:?}"));
        }
    }

    #[test]
    fn activations_and_their_gradients_take_their_values() {
        let out = |a: Activation| {
            let mut v = [-2.0, -0.5, 0.0, 3.0];
            a.apply(&mut v);
            v
        };
        assert_eq!(out(Activation::Linear), [-2.0, -0.5, 0.0, 3.0]);
        assert_eq!(out(Activation::Relu), [0.0, 0.0, 0.0, 3.0]);
        assert_eq!(out(Activation::Leaky(0.25)), [-0.5, -0.125, 0.0, 3.0]);
        let g = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(Activation::Relu.grad(&g, &out(Activation::Relu)), [0.0, 0.0, 0.0, 4.0]);
        assert_eq!(Activation::Leaky(0.25).grad(&g, &out(Activation::Leaky(0.25))), [0.25, 0.5, 0.75, 4.0]);
        assert_eq!(Activation::Linear.grad(&g, &out(Activation::Linear)), g);
        // Slope 0 is the ReLU itself, so a network without the setting is unchanged.
        assert_eq!(
            (Activation::relu_with_slope(0.0), Activation::relu_with_slope(0.1)),
            (Activation::Relu, Activation::Leaky(0.1))
        );
    }

    #[test]
    fn gradients_match_the_definition() {
        for s in SHAPES {
            let x = noise(s.input_len(), 4);
            let w = noise(s.k * s.k * s.cin * s.cout, 5);
            let g = noise(s.output_len(), 6);
            let (want_gx, want_gw) = naive_grads(&x, &w, &g, s);
            let (oh, ow) = s.out_hw();
            let want_gb: Vec<f32> =
                (0..s.cout).map(|co| (0..s.batch * oh * ow).map(|p| g[p * s.cout + co]).sum()).collect();
            let (gw, gb) = conv2d_grad_weight(&x, &g, s);
            assert_close(&conv2d_grad_input(&g, &w, s), &want_gx, &format!("grad x {s:?}"));
            assert_close(&gw, &want_gw, &format!("grad w {s:?}"));
            assert_close(&gb, &want_gb, &format!("grad b {s:?}"));
        }
    }
    #[test]
    fn weight_gradient_sums_do_not_depend_on_the_batch_split() {
        // 17 images: uneven chunks; the result must equal the sum of the
        // images' gradients taken one at a time, to rounding.
        let s = ConvShape { batch: 17, h: 4, w: 4, cin: 8, cout: 8, k: 3, stride: 1 };
        let x = noise(s.input_len(), 8);
        let g = noise(s.output_len(), 9);
        let (gw, _) = conv2d_grad_weight(&x, &g, s);
        let one = ConvShape { batch: 1, ..s };
        let mut sum = vec![0.0f32; gw.len()];
        for b in 0..s.batch {
            let (w1, _) = conv2d_grad_weight(
                &x[b * one.input_len()..][..one.input_len()],
                &g[b * one.output_len()..][..one.output_len()],
                one,
            );
            for (a, v) in sum.iter_mut().zip(w1) {
                *a += v;
            }
        }
        assert_close(&gw, &sum, "chunked vs per image");
        assert_eq!(gw, conv2d_grad_weight(&x, &g, s).0, "bit-equal on a second run");
    }
}
