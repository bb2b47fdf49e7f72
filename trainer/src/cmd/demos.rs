//! `trainer demos`: oracle demonstrations to a JSON Lines file.

use std::path::PathBuf;

use anyhow::{bail, Result};
use dqrm_shared::camera::Resolution;
use dqrm_shared::env::{Env, EnvConfig, PAPER_HORIZON};
use dqrm_shared::episode::{rollout, to_jsonl, Episode, Source};
use dqrm_shared::seeds::{is_test_seed, train_seed};
use dqrm_shared::task::{OracleOrder, TaskKind};

use crate::files::write_atomic;
use crate::progress::bar;

#[derive(clap::Args)]
pub struct Args {
    /// Task: stack or kitting.
    #[arg(long)]
    task: TaskKind,
    /// Number of successful demonstrations to keep.
    #[arg(long, default_value_t = 100)]
    n: u64,
    /// Block order of the oracle: fixed (kitting: red, green, blue) or arbitrary.
    #[arg(long, default_value = "fixed", value_parser = super::parse_order)]
    order: OracleOrder,
    /// Output file (JSON Lines, one episode per line).
    #[arg(long)]
    out: PathBuf,
    /// Camera resolution: WxH (2:1) or paper (320x160), half (160x80), small (64x32).
    #[arg(long, default_value = "paper")]
    res: Resolution,
    /// Episode horizon.
    #[arg(long, default_value_t = PAPER_HORIZON)]
    horizon: u32,
    /// First training seed; demonstrations never use test seeds.
    #[arg(long, default_value_t = 0)]
    seed_start: u64,
}

pub fn run(args: Args) -> Result<()> {
    let config = EnvConfig { horizon: args.horizon, ..EnvConfig::paper(args.task).with_resolution(args.res) };
    eprintln!(
        "demos: task={} n={} order={:?} res={} horizon={} seeds from {} -> {}",
        args.task,
        args.n,
        args.order,
        args.res,
        args.horizon,
        args.seed_start,
        args.out.display()
    );
    let episodes = generate(config, args.order, args.n, args.seed_start)?;
    write_atomic(&args.out, to_jsonl(&episodes).as_bytes())?;
    eprintln!("wrote {} demonstrations to {}", episodes.len(), args.out.display());
    Ok(())
}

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
        let mut oracle = (config.task.spec().oracle)(order, seed);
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
