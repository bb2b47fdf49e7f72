//! DQRM Lab's library: the simulated world, the tasks, reward machines and
//! networks, and every type that crosses a process or the network. Pure: no
//! files, clock, network or global RNG; builds for `wasm32-unknown-unknown`.

pub mod action;
pub mod api;
pub mod arm;
pub mod camera;
pub mod colormap;
pub mod convert;
pub mod demo;
pub mod env;
pub mod episode;
pub mod features;
pub mod grasp;
pub mod hash;
pub mod metrics;
pub mod net;
pub mod oracle;
pub mod policy;
pub mod render;
pub mod rm;
pub mod run_files;
pub mod scene;
pub mod seeds;
pub mod task;
pub mod world;
