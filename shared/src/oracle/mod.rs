//! The oracle demonstrators, one a task: they read the world (not the
//! camera) and act through the same [`Policy`] interface as learned agents.

mod kitting;
mod stack;

use crate::env::Env;
use crate::policy::Policy;
use crate::task::{OracleOrder, TaskKind};

/// An oracle demonstrator of `task` for the episode of `seed`.
pub fn oracle(task: TaskKind, order: OracleOrder, seed: u64) -> Box<dyn Policy> {
    match task {
        TaskKind::Stack => stack::oracle(order, seed),
        TaskKind::Kitting => kitting::oracle(order, seed),
    }
}

/// The pixel over world `(x, y)`, for oracles.
fn pixel_over(env: &Env, x: f32, y: f32) -> (u32, u32) {
    env.config().resolution.pixel_from_world(x, y).expect("oracle targets should lie in the workspace")
}
