//! Exports the state hash of oracle episodes from a wasm module with no
//! imports, so Node can run the very same simulation as the native build
//! and the two can be compared bit for bit (`tests/tests/wasm_hash.rs`).
// `no_mangle` exports are what a plain wasm module needs; nothing else here
// is unsafe, so the workspace's `unsafe_code` lint is relaxed for them only.
#![allow(unsafe_code)]

use dqrm_shared::env::{Env, EnvConfig};
use dqrm_shared::episode::{rollout, Source};
use dqrm_shared::task::{OracleOrder, TaskKind};

/// Final state hash of the arbitrary-order oracle episode from `seed` at the
/// paper's resolution; `task` is the index in [`TaskKind::ALL`].
pub fn episode_hash(task: TaskKind, seed: u64) -> u64 {
    let mut env = Env::new(EnvConfig::paper(task), seed);
    let order = OracleOrder::Arbitrary;
    let mut oracle = dqrm_shared::oracle::oracle(task, order, seed);
    rollout(&mut env, oracle.as_mut(), seed, Source::Oracle { order });
    env.state_hash()
}

/// [`episode_hash`] for the wasm host; `u64::MAX` for an unknown task index.
#[no_mangle]
pub extern "C" fn dqrm_episode_hash(task: u32, seed: u64) -> u64 {
    match TaskKind::ALL.get(task as usize) {
        Some(&t) => episode_hash(t, seed),
        None => u64::MAX,
    }
}
