//! SIMD dispatch and the register-tile core: [`launch`] runs a [`Kernel`]
//! compiled for the CPU's widest instructions (pulp: AVX2+FMA or AVX-512 on
//! x86-64; elsewhere, as in the browser's wasm32 build, the target's own),
//! with a tile of `Q` output pixels × `CB` output channels ([`block`]) of
//! accumulators meant to stay in registers; [`rows_madd`] is the
//! multiply–add loop that every convolution (direct and Winograd) runs on
//! those tiles, and [`vectorized`] dispatches the passes that have no tile.

use crate::conv::ConvShape;

/// Output channels handled together: the widest block that divides `cout`,
/// up to 32 with AVX-512 and 16 otherwise. With [`launch`]'s 8 pixels, 32
/// channels are 16 AVX-512 registers of accumulators: measured best (1.1–1.5×
/// the throughput of 16 channels on 32- to 256-channel 3×3 layers, where
/// 64 channels × 4 pixels and 32 × 12 were no better and 16 × 16 worse).
pub(crate) fn block(s: &ConvShape) -> usize {
    let widest = if has_avx512() { 32 } else { 16 };
    [32, 16, 8, 4, 2].into_iter().find(|&b| b <= widest && s.cout.is_multiple_of(b)).unwrap_or(1)
}

#[inline(always)]
pub(crate) fn madd<const FMA: bool>(a: f32, b: f32, acc: f32) -> f32 {
    if FMA {
        a.mul_add(b, acc)
    } else {
        acc + a * b
    }
}

/// `acc[q] += Σ_i xs[q][i] · w[i]` over the `n` inputs, `w` holding a
/// `CB`-wide row per input.
#[inline(always)]
pub(crate) fn rows_madd<const CB: usize, const Q: usize, const FMA: bool>(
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

/// A kernel generic over its block of output channels (`CB`), the output
/// pixels it computes together (`Q`), and whether it may fuse
/// multiply–adds.
pub(crate) trait Kernel {
    fn run<const CB: usize, const Q: usize, const FMA: bool>(self);
}

/// Runs `kernel` for `cout` output channels, compiled for the widest SIMD
/// instructions this CPU has: pulp calls [`pulp::WithSimd::with_simd`]
/// inside a function with those target features, and everything below it
/// is `#[inline(always)]` so the compiler vectorises it for them. The
/// `CB × Q` accumulators are meant to stay in registers.
#[inline(always)]
pub(crate) fn launch(kernel: impl Kernel, s: &ConvShape) {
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

/// A pass over data that [`vectorized`] compiles for the CPU's widest
/// SIMD instructions (see [`launch`]).
pub(crate) trait Pass {
    fn run(self);
}

pub(crate) fn vectorized(pass: impl Pass) {
    pulp::Arch::new().dispatch(Vectorized(pass));
}

struct Vectorized<P>(P);

impl<P: Pass> pulp::WithSimd for Vectorized<P> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        self.0.run()
    }
}
