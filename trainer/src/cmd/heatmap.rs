//! `trainer heatmap`: the observation and both Q heatmaps of a checkpoint
//! for one scene, side by side as a PNG (the paper's Figure 2 panels).

use std::path::PathBuf;

use anyhow::Result;
use dqrm_shared::action::Action;
use dqrm_shared::env::Env;
use dqrm_shared::seeds::test_seed;

use crate::image::{encode_rgb, grid, heat_rgb, range};
use crate::rundir::CheckpointDir;
use crate::train::agent::Agent;

#[derive(clap::Args)]
pub struct Args {
    /// A checkpoint folder or a run folder (its latest checkpoint).
    #[arg(long)]
    checkpoint: PathBuf,
    /// Test seed index of the scene.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Greedy steps to take before drawing.
    #[arg(long, default_value_t = 0)]
    steps: u32,
    /// Output PNG.
    #[arg(long)]
    out: PathBuf,
    /// Enlarge each pixel to a square of this side.
    #[arg(long, default_value_t = 4)]
    scale: usize,
}

pub fn run(args: Args) -> Result<()> {
    let checkpoint = CheckpointDir::resolve(&args.checkpoint)?;
    let agent = Agent::load(&checkpoint, burn::prelude::Device::flex())?;
    let env_config = agent.spec.env_config();
    let mut env = Env::new(env_config, test_seed(args.seed));
    for _ in 0..args.steps {
        if env.is_done() {
            break;
        }
        let (a, _): (Action, f32) = agent.greedy(&env);
        env.step(a)?;
    }
    let h = agent.heatmaps(&env);
    let (best, q) = h.greedy();
    let res = h.resolution;
    // Each map on its own range, so that its structure shows; the printed
    // ranges say how they compare.
    let ((pl, ph), (ql, qh)) = (range(&h.pick), range(&h.place));
    let (lo, hi) = (pl.min(ql), ph.max(qh));
    let panels = vec![env.frame().rgb.clone(), heat_rgb(&h.pick, pl, ph), heat_rgb(&h.place, ql, qh)];
    let (w, ht, img) = grid(&[panels], (res.width as usize, res.height as usize), 4, args.scale);
    crate::files::write_atomic(&args.out, &encode_rgb(w, ht, &img)?)?;
    println!(
        "greedy {best:?} q {q:.4}; pick Q [{pl:.4}, {ph:.4}], place Q [{ql:.4}, {qh:.4}] (overall [{lo:.4}, {hi:.4}]); wrote {}",
        args.out.display()
    );
    Ok(())
}
