//! Everything that touches the browser: start-up and the DOM handlers, the
//! frame loop and what it draws, the wgpu view, the server and the
//! inference worker. Builds for wasm32 only.
//!
//! Imports run one way (no cycles):
//!
//! ```text
//! start ─┬─> controls ──────────────┐
//!        ├─> server ──> io ─────────┤
//!        ├─> export ─┬─> draw ──────┼─> state ──> gpu, infer ──> worker
//!        └─> frame ──┘              │
//!                                   └─> dom (every module's helpers)
//! ```

mod controls;
pub mod dom;
mod draw;
mod export;
mod frame;
pub mod gpu;
mod infer;
mod io;
mod server;
mod start;
mod state;
pub mod worker;

pub use start::start_app;
