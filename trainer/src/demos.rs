//! Oracle demonstrations: the task's oracle run on consecutive training
//! seeds, kept when they reach the goal. Used by `trainer demos` and by a
//! training run that generates its own.

use anyhow::{bail, Result};
use dqrm_shared::env::{Env, EnvConfig};
use dqrm_shared::episode::{rollout, Episode, Source};
use dqrm_shared::seeds::{is_test_seed, train_seed};
use dqrm_shared::task::OracleOrder;

use crate::progress::bar;

/// Runs the oracle on consecutive training seeds until `n` succeed; failed
/// episodes are dropped (and counted). Gives up past `2n + 10` attempts.
pub fn generate(config: EnvConfig, order: OracleOrder, n: u64, seed_start: u64) -> Result<Vec<Episode>> {
    let max_attempts = 2 * n + 10;
    if is_test_seed(seed_start + max_attempts) {
        bail!("seeds {seed_start}.. would reach the test seeds; use a smaller --seed-start");
    }
    let progress = bar(n, "demos");
    let mut env = Env::new(config, train_seed(seed_start));
    let mut episodes = Vec::with_capacity(n as usize);
    let mut failed = 0;
    for i in 0..max_attempts {
        if episodes.len() as u64 == n {
            break;
        }
        let seed = train_seed(seed_start + i);
        let mut oracle = dqrm_shared::oracle::oracle(config.task, order, seed);
        let episode = rollout(&mut env, oracle.as_mut(), seed, Source::Oracle { order });
        if episode.success {
            episodes.push(episode);
            progress.inc(1);
        } else {
            failed += 1;
            progress.set_message(format!("{failed} failed"));
        }
    }
    progress.finish_and_clear();
    if (episodes.len() as u64) < n {
        bail!("only {} of {n} demonstrations succeeded in {max_attempts} attempts", episodes.len());
    }
    if failed > 0 {
        eprintln!("dropped {failed} oracle episodes that did not reach the goal");
    }
    Ok(episodes)
}
