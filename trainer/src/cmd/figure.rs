//! `trainer figure`: the paper's figures from checkpoints. `heatmaps` is
//! its heatmap figure: for the states of one oracle episode (the same
//! states for every policy), a row of the observation and then each
//! checkpoint's pick and place Q heatmaps, as one PNG.

use std::path::PathBuf;

use anyhow::{bail, Result};
use dqrm_shared::env::{Env, EnvConfig};
use dqrm_shared::seeds::test_seed;
use dqrm_shared::task::OracleOrder;

use crate::image::{encode_rgb, grid, heat_rgb, range};
use crate::rundir::CheckpointDir;
use crate::train::agent::Agent;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    figure: Figure,
}

#[derive(clap::Subcommand)]
enum Figure {
    /// The observation and the pick and place Q heatmaps of checkpoints
    /// (e.g. a DQRM and a DQN(RS) of one task) side by side, one row per
    /// state of the oracle's episode on a test seed.
    Heatmaps(HeatmapArgs),
}

#[derive(clap::Args)]
struct HeatmapArgs {
    /// Checkpoint folders or run folders (their latest checkpoint), one
    /// pair of columns each, in this order; same task, resolution and place primitive.
    #[arg(long, required = true, num_args = 1..)]
    checkpoints: Vec<PathBuf>,
    /// Test seed index of the episode's scene.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output PNG.
    #[arg(long)]
    out: PathBuf,
    /// Enlarge each pixel to a square of this side.
    #[arg(long, default_value_t = 4)]
    scale: usize,
}

pub fn run(args: Args) -> Result<()> {
    match args.figure {
        Figure::Heatmaps(args) => heatmaps(args),
    }
}

/// Calls `visit` at every state of the oracle's episode in `config`'s
/// scenes on test seed `seed` (index), from the first to the last before
/// the goal.
pub fn oracle_episode(config: EnvConfig, seed: u64, mut visit: impl FnMut(&Env)) -> Result<()> {
    let test = test_seed(seed);
    let mut env = Env::new(config, test);
    let mut oracle = dqrm_shared::oracle::oracle(config.task, OracleOrder::Fixed, test);
    while !env.is_done() {
        visit(&env);
        env.step(oracle.act(&env))?;
    }
    if !env.is_goal() {
        bail!("the oracle did not solve test seed {seed}; choose another --seed");
    }
    Ok(())
}

fn heatmaps(args: HeatmapArgs) -> Result<()> {
    let mut agents = vec![];
    for path in &args.checkpoints {
        agents.push(Agent::load(&CheckpointDir::resolve(path)?, burn::prelude::Device::flex())?);
    }
    let config = agents[0].spec.env_config();
    for (a, path) in agents.iter().zip(&args.checkpoints) {
        if let Some(why) = a.spec.mismatch(&config) {
            bail!("{} cannot share the first checkpoint's scenes: {why}", path.display());
        }
    }
    let mut rows = vec![];
    oracle_episode(config, args.seed, |env| {
        let mut row = vec![env.frame().rgb.clone()];
        let mut line = format!("state {}:", rows.len());
        for (agent, path) in agents.iter().zip(&args.checkpoints) {
            let h = agent.heatmaps(env);
            let ((pl, ph), (ql, qh)) = (range(&h.pick), range(&h.place));
            let (best, q) = agent.spec.greedy(&h, env);
            line += &format!(
                " {} greedy {best:?} (Q {q:.3}), pick [{pl:.3}, {ph:.3}], place [{ql:.3}, {qh:.3}];",
                path.display()
            );
            row.extend([heat_rgb(&h.pick, pl, ph), heat_rgb(&h.place, ql, qh)]);
        }
        println!("{line}");
        rows.push(row);
    })?;
    let (w, h, img) = grid(&rows, (config.resolution.width as usize, config.resolution.height as usize), 4, args.scale);
    crate::files::write_atomic(&args.out, &encode_rgb(w, h, &img)?)?;
    eprintln!(
        "wrote {} ({w}×{h}): {} states × (observation + pick and place of {} checkpoints)",
        args.out.display(),
        rows.len(),
        agents.len()
    );
    Ok(())
}
