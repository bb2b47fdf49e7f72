//! Direct convolution and ×2 bilinear upsampling on channels-last (NHWC)
//! `f32` slices, with their gradients: the CPU kernels behind
//! [`super::nhwc`].
//!
//! The network's layers have few channels (8 to 64 at the CPU preset), where
//! an im2col + GEMM convolution spends most of its time building and copying
//! the column matrix. Here each output pixel keeps its output channels in
//! registers and walks the taps and input channels directly. The weights
//! come in burn's layout, `[cout, cin, k, k]`, and are repacked per call so
//! that each block of output channels reads its own contiguously.
//! The hot loops are plain Rust that the compiler vectorises; [`pulp`] runs
//! them with the CPU's widest instructions (AVX2+FMA or AVX-512 on x86-64),
//! and with rayon (feature `parallel`) rows and images run on every core.
//! Every sum has a fixed order, so results do not depend on the thread count.
//! The 3×3 stride-1 layers with enough channels and pixels go through
//! Winograd's F(4×4, 3×3) instead (`kernels/winograd.rs`), which reuses the same
//! multiply–add core.

mod winograd;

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

    fn input_len(&self) -> usize {
        self.batch * self.h * self.w * self.cin
    }

    fn output_len(&self) -> usize {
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
/// (a tensor of the output's shape), then a ReLU.
#[derive(Clone, Copy, Debug)]
pub struct Epilogue<'a> {
    pub residual: Option<&'a [f32]>,
    pub relu: bool,
}

impl Epilogue<'_> {
    /// Store the convolution as it is.
    pub const NONE: Self = Self { residual: None, relu: false };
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
        if epilogue.relu {
            for v in out.iter_mut() {
                *v = v.max(0.0);
            }
        }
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
fn pack_blocks(s: &ConvShape, w: impl Fn(usize, usize, usize) -> f32 + Sync + Send) -> Vec<f32> {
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
fn unpack_blocks(packed: &[f32], s: &ConvShape) -> Vec<f32> {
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

/// The gradient through a ReLU, given its output: `grad` where the output
/// was positive, zero elsewhere (burn's rule too).
pub fn relu_grad(grad: &[f32], out: &[f32]) -> Vec<f32> {
    assert_eq!(grad.len(), out.len(), "relu_grad");
    let mask = |(g, o): (&f32, &f32)| if *o > 0.0 { *g } else { 0.0 };
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        grad.par_iter().zip(out).map(mask).collect()
    }
    #[cfg(not(feature = "parallel"))]
    grad.iter().zip(out).map(mask).collect()
}

/// Bilinear ×2 upsampling with half-pixel centres (PyTorch's
/// `align_corners=False`, burn's `interpolate`): `[b, h, w, c]` →
/// `[b, 2h, 2w, c]`.
pub fn upsample2(x: &[f32], [b, h, w, c]: [usize; 4]) -> Vec<f32> {
    assert_eq!(x.len(), b * h * w * c, "input of upsample2");
    let wide = upsample_axis(x, b * h, w, c);
    upsample_axis(&wide, b, h, 2 * w * c)
}

/// The gradient of [`upsample2`] with respect to its input, given the
/// output's gradient (`[b, 2h, 2w, c]`) and the input's shape.
pub fn upsample2_grad(grad: &[f32], [b, h, w, c]: [usize; 4]) -> Vec<f32> {
    assert_eq!(grad.len(), b * 4 * h * w * c, "output gradient of upsample2");
    let tall = upsample_axis_grad(grad, b, h, 2 * w * c);
    upsample_axis_grad(&tall, b * h, w, c)
}

/// Input channels up to which [`ConvRow`] takes a row of taps at once
/// (applied to every width, 6–8% off the CPU preset's train step in three
/// alternating pairs of runs, but no gain, at times a loss, on wide layers;
/// with this cutoff the gain is within the machine's noise).
const FEW_CHANNELS: usize = 16;

/// Images' weight gradients are summed in this many groups.
const WEIGHT_CHUNKS: usize = 8;

/// Output channels handled together: the widest block that divides `cout`,
/// up to 32 with AVX-512 and 16 otherwise. With [`launch`]'s 8 pixels, 32
/// channels are 16 AVX-512 registers of accumulators: measured best (1.1–1.5×
/// the throughput of 16 channels on 32- to 256-channel 3×3 layers, where
/// 64 channels × 4 pixels and 32 × 12 were no better and 16 × 16 worse).
fn block(s: &ConvShape) -> usize {
    let widest = if has_avx512() { 32 } else { 16 };
    [32, 16, 8, 4, 2].into_iter().find(|&b| b <= widest && s.cout.is_multiple_of(b)).unwrap_or(1)
}

#[inline(always)]
fn madd<const FMA: bool>(a: f32, b: f32, acc: f32) -> f32 {
    if FMA {
        a.mul_add(b, acc)
    } else {
        acc + a * b
    }
}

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

/// `acc[q] += Σ_i xs[q][i] · w[i]` over the `n` inputs, `w` holding a
/// `CB`-wide row per input.
#[inline(always)]
fn rows_madd<const CB: usize, const Q: usize, const FMA: bool>(
    acc: &mut [[f32; CB]; Q],
    w: &[f32],
    xs: [&[f32]; Q],
    n: usize,
) {
    for i in 0..n {
        let mut wv = [0.0f32; CB];
        wv.copy_from_slice(&w[i * CB..][..CB]);
        for q in 0..Q {
            let xv = xs[q][i];
            for c in 0..CB {
                acc[q][c] = madd::<FMA>(xv, wv[c], acc[q][c]);
            }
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

/// Bilinear ×2 along the middle axis of `[outer, n, inner]`.
fn upsample_axis(x: &[f32], outer: usize, n: usize, inner: usize) -> Vec<f32> {
    assert_eq!(x.len(), outer * n * inner, "upsample_axis");
    let mut out = zeroed(2 * x.len());
    if out.is_empty() {
        return out;
    }
    for_each_chunk(&mut out, 2 * n * inner, |o, dst| {
        let src = &x[o * n * inner..][..n * inner];
        for i in 0..n {
            let (prev, next) = (i.saturating_sub(1), (i + 1).min(n - 1));
            let (at, before, after) =
                (&src[i * inner..][..inner], &src[prev * inner..][..inner], &src[next * inner..][..inner]);
            let (even, odd) = dst[2 * i * inner..][..2 * inner].split_at_mut(inner);
            for e in 0..inner {
                even[e] = 0.75 * at[e] + 0.25 * before[e];
                odd[e] = 0.75 * at[e] + 0.25 * after[e];
            }
        }
    });
    out
}

/// The adjoint of [`upsample_axis`]: `[outer, 2n, inner]` → `[outer, n, inner]`.
fn upsample_axis_grad(g: &[f32], outer: usize, n: usize, inner: usize) -> Vec<f32> {
    assert_eq!(g.len(), outer * 2 * n * inner, "upsample_axis_grad");
    let mut out = zeroed(g.len() / 2);
    if out.is_empty() {
        return out;
    }
    for_each_chunk(&mut out, n * inner, |o, dst| {
        let src = &g[o * 2 * n * inner..][..2 * n * inner];
        for i in 0..n {
            let (prev, next) = (i.saturating_sub(1), (i + 1).min(n - 1));
            let (even, odd) = src[2 * i * inner..][..2 * inner].split_at(inner);
            for e in 0..inner {
                dst[i * inner + e] += 0.75 * (even[e] + odd[e]);
                dst[prev * inner + e] += 0.25 * even[e];
                dst[next * inner + e] += 0.25 * odd[e];
            }
        }
    });
    out
}

/// A kernel generic over its block of output channels (`CB`), the output
/// pixels it computes together (`Q`), and whether it may fuse
/// multiply–adds.
trait Kernel {
    fn run<const CB: usize, const Q: usize, const FMA: bool>(self);
}

/// Runs `kernel` for `cout` output channels, compiled for the widest SIMD
/// instructions this CPU has: pulp calls [`pulp::WithSimd::with_simd`]
/// inside a function with those target features, and everything below it
/// is `#[inline(always)]` so the compiler vectorises it for them. The
/// `CB × Q` accumulators are meant to stay in registers.
#[inline(always)]
fn launch(kernel: impl Kernel, s: &ConvShape) {
    let arch = pulp::Arch::new();
    match (block(s), has_fma()) {
        (32, true) => arch.dispatch(Simd::<_, 32, 8, true>(kernel)),
        (32, false) => arch.dispatch(Simd::<_, 32, 8, false>(kernel)),
        (16, true) => arch.dispatch(Simd::<_, 16, 8, true>(kernel)),
        (16, false) => arch.dispatch(Simd::<_, 16, 8, false>(kernel)),
        (8, true) => arch.dispatch(Simd::<_, 8, 8, true>(kernel)),
        (8, false) => arch.dispatch(Simd::<_, 8, 8, false>(kernel)),
        (4, true) => arch.dispatch(Simd::<_, 4, 8, true>(kernel)),
        (4, false) => arch.dispatch(Simd::<_, 4, 8, false>(kernel)),
        (2, true) => arch.dispatch(Simd::<_, 2, 8, true>(kernel)),
        (2, false) => arch.dispatch(Simd::<_, 2, 8, false>(kernel)),
        (_, true) => arch.dispatch(Simd::<_, 1, 8, true>(kernel)),
        (_, false) => arch.dispatch(Simd::<_, 1, 8, false>(kernel)),
    }
}

struct Simd<K, const CB: usize, const Q: usize, const FMA: bool>(K);

impl<K: Kernel, const CB: usize, const Q: usize, const FMA: bool> pulp::WithSimd for Simd<K, CB, Q, FMA> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        self.0.run::<CB, Q, FMA>()
    }
}

#[cfg(target_arch = "x86_64")]
fn has_fma() -> bool {
    // pulp dispatches to AVX2+FMA (x86-64-v3) or wider when the CPU has it.
    pulp::x86::V3::try_new().is_some()
}

#[cfg(not(target_arch = "x86_64"))]
fn has_fma() -> bool {
    cfg!(target_arch = "aarch64")
}

#[cfg(target_arch = "x86_64")]
fn has_avx512() -> bool {
    pulp::x86::V4::try_new().is_some()
}

#[cfg(not(target_arch = "x86_64"))]
fn has_avx512() -> bool {
    false
}

/// `n` zeros, written on every core with the `parallel` feature: a fresh
/// output buffer is otherwise one core's memset while the others wait.
fn zeroed(n: usize) -> Vec<f32> {
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        let mut v = Vec::with_capacity(n);
        v.par_extend(rayon::iter::repeat_n(0.0, n).with_min_len(1 << 14));
        v
    }
    #[cfg(not(feature = "parallel"))]
    vec![0.0; n]
}

/// `f(i, chunk)` for each `len`-long chunk of `out`, on every core with
/// the `parallel` feature.
fn for_each_chunk(out: &mut [f32], len: usize, f: impl Fn(usize, &mut [f32]) + Sync + Send) {
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        out.par_chunks_mut(len).enumerate().for_each(|(i, c)| f(i, c));
    }
    #[cfg(not(feature = "parallel"))]
    out.chunks_mut(len).enumerate().for_each(|(i, c)| f(i, c));
}

/// [`for_each_chunk`] with state that `init` makes (scratch buffers): the
/// chunks go in a few runs per core, one state for each run, passed to `f`
/// by reference. Which chunks share a state does not change the result.
fn for_each_chunk_with<S>(
    out: &mut [f32],
    len: usize,
    init: impl Fn() -> S + Sync + Send,
    f: impl Fn(&mut S, usize, &mut [f32]) + Sync + Send,
) {
    #[cfg(feature = "parallel")]
    let runs = 4 * rayon::current_num_threads();
    #[cfg(not(feature = "parallel"))]
    let runs = 1;
    let per_run = out.len().div_ceil(len).div_ceil(runs).max(1);
    for_each_chunk(out, per_run * len, |run, chunks| {
        let mut state = init();
        for (i, c) in chunks.chunks_mut(len).enumerate() {
            f(&mut state, run * per_run + i, c);
        }
    });
}

/// `(0..n).map(f)`, in order, on every core with the `parallel` feature.
fn map_indices<T: Send>(n: usize, f: impl Fn(usize) -> T + Sync + Send) -> Vec<T> {
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        (0..n).into_par_iter().map(f).collect()
    }
    #[cfg(not(feature = "parallel"))]
    (0..n).map(f).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(super) fn noise(n: usize, seed: usize) -> Vec<f32> {
        (0..n).map(|i| (((i + seed) * 2654435761) % 1997) as f32 / 1997.0 - 0.5).collect()
    }

    /// The definition, one multiply–add at a time.
    pub(super) fn naive_conv(x: &[f32], w: &[f32], bias: &[f32], s: ConvShape) -> Vec<f32> {
        let (oh, ow) = s.out_hw();
        let mut out = vec![0.0; s.output_len()];
        for b in 0..s.batch {
            for oy in 0..oh {
                for ox in 0..ow {
                    for co in 0..s.cout {
                        let mut acc = bias[co] as f64;
                        for ky in 0..s.k {
                            for kx in 0..s.k {
                                let iy = (oy * s.stride + ky) as isize - s.pad() as isize;
                                let ix = (ox * s.stride + kx) as isize - s.pad() as isize;
                                if iy < 0 || ix < 0 || iy >= s.h as isize || ix >= s.w as isize {
                                    continue;
                                }
                                for ci in 0..s.cin {
                                    let xi = ((b * s.h + iy as usize) * s.w + ix as usize) * s.cin + ci;
                                    let wi = ((co * s.cin + ci) * s.k + ky) * s.k + kx;
                                    acc += x[xi] as f64 * w[wi] as f64;
                                }
                            }
                        }
                        out[((b * oh + oy) * ow + ox) * s.cout + co] = acc as f32;
                    }
                }
            }
        }
        out
    }

    /// The gradients by their definition: every multiply–add of the
    /// convolution sends `g · w` back to its input and `g · x` to its weight.
    pub(super) fn naive_grads(x: &[f32], w: &[f32], g: &[f32], s: ConvShape) -> (Vec<f32>, Vec<f32>) {
        let (oh, ow) = s.out_hw();
        let (mut gx, mut gw) = (vec![0.0f64; x.len()], vec![0.0f64; w.len()]);
        for b in 0..s.batch {
            for oy in 0..oh {
                for ox in 0..ow {
                    for (ky, kx) in (0..s.k).flat_map(|ky| (0..s.k).map(move |kx| (ky, kx))) {
                        let iy = (oy * s.stride + ky) as isize - s.pad() as isize;
                        let ix = (ox * s.stride + kx) as isize - s.pad() as isize;
                        if iy < 0 || ix < 0 || iy >= s.h as isize || ix >= s.w as isize {
                            continue;
                        }
                        for ci in 0..s.cin {
                            for co in 0..s.cout {
                                let xi = ((b * s.h + iy as usize) * s.w + ix as usize) * s.cin + ci;
                                let wi = ((co * s.cin + ci) * s.k + ky) * s.k + kx;
                                let gv = g[((b * oh + oy) * ow + ox) * s.cout + co] as f64;
                                gx[xi] += gv * w[wi] as f64;
                                gw[wi] += gv * x[xi] as f64;
                            }
                        }
                    }
                }
            }
        }
        (gx.into_iter().map(|v| v as f32).collect(), gw.into_iter().map(|v| v as f32).collect())
    }

    fn dot(a: &[f32], b: &[f32]) -> f64 {
        a.iter().zip(b).map(|(x, y)| *x as f64 * *y as f64).sum()
    }

    pub(super) fn assert_close(got: &[f32], want: &[f32], what: &str) {
        assert_eq!(got.len(), want.len(), "{what}: length");
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            assert!((g - w).abs() <= 1e-4 * (1.0 + w.abs()), "{what}[{i}]: {g} vs {w}");
        }
    }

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
            let epilogue = Epilogue { residual: Some(&residual), relu: true };
            assert_close(&conv2d(&x, &w, &bias, s, epilogue), &fused, &format!("residual + relu {s:?}"));
        }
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
    fn upsample_doubles_with_half_pixel_centres() {
        // One row 0, 4, 8 → 0, 1, 3, 5, 7, 8 (ends clamp), two rows alike.
        let x = [0.0, 4.0, 8.0, 0.0, 4.0, 8.0];
        let up = upsample2(&x, [1, 2, 3, 1]);
        let row = [0.0, 1.0, 3.0, 5.0, 7.0, 8.0];
        assert_eq!(up, [row, row, row, row].concat());
    }

    #[test]
    fn upsample_gradient_is_the_adjoint() {
        let shape = [2, 3, 4, 5];
        let n: usize = shape.iter().product();
        let g = noise(4 * n, 7);
        let gx = upsample2_grad(&g, shape);
        for i in 0..n {
            let mut e = vec![0.0; n];
            e[i] = 1.0;
            let want = dot(&upsample2(&e, shape), &g) as f32;
            assert!((gx[i] - want).abs() < 1e-5, "[{i}]: {} vs {want}", gx[i]);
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
