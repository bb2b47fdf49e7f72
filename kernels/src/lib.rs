//! The channels-last (NHWC) CPU kernels of DQRM Lab's networks: direct
//! convolution and ×2 bilinear upsampling on `f32` slices with their
//! gradients, Winograd's F(4×4, 3×3) for the wider 3×3 layers, and the
//! fused Adam update; with the `burn` feature, the burn backend extension
//! (module `burn`) that runs them on burn's Flex backend.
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
//! Winograd's F(4×4, 3×3) instead (`winograd/mod.rs`), which reuses the same
//! multiply–add core.
//!
//! The files, by job: `conv.rs` the direct convolution and its input and
//! weight gradients, `winograd/` its Winograd form, `upsample.rs` the
//! upsampling, `simd.rs` the SIMD dispatch and the register-tile core,
//! `threads.rs` the rayon helpers (single-threaded without `parallel`, as in
//! the browser), `adam.rs` Adam's arithmetic, `burn.rs` the burn extension.
//!
//! Pure: no IO, no clock, no environment, no global RNG; it builds for
//! wasm32 too.

mod conv;
mod simd;
mod threads;
mod upsample;
mod winograd;

pub mod adam;
#[cfg(feature = "burn")]
pub mod burn;

#[cfg(test)]
mod testutil;

pub use conv::{conv2d, conv2d_grad_input, conv2d_grad_weight, Activation, ConvShape, Epilogue};
pub use threads::warm;
pub use upsample::{upsample2, upsample2_grad};
