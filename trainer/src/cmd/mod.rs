//! The trainer's commands, one module each.

pub mod bench;
pub mod bench_net;
pub mod classify;
pub mod compare;
pub mod demos;
pub mod dormant;
pub mod figure;
pub mod grasps;
pub mod heatmap;
pub mod index;
pub mod recipes;
pub mod reeval;
pub mod render;
pub mod replay;
pub mod rm;
pub mod serve;
pub mod sweep;
pub mod train;
