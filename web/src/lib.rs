//! DQRM Lab in the browser. The page runs the same world, reward machine
//! and networks as the trainer (`dqrm-shared`), compiled to wasm.
//!
//! Layers, as in the project's style guide: the app state and everything
//! drawn from it are plain Rust ([`app`] with [`demos`] and [`catalog`],
//! [`dirty`], [`timeline`], [`scene`], [`view`], [`heat`], [`chart`],
//! [`rmview`], [`share`], [`strip`]), tested natively; [`wasm`] holds
//! start-up, the DOM handlers, the frame loop, the wgpu renderer, server IO
//! and the inference worker, and builds for wasm32 only.

pub mod app;
pub mod catalog;
pub mod chart;
pub mod demos;
pub mod dirty;
pub mod heat;
pub mod rmview;
pub mod scene;
pub mod share;
pub mod strip;
pub mod timeline;
pub mod view;
#[cfg(target_arch = "wasm32")]
pub mod wasm;
