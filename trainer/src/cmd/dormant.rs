//! `trainer dormant`: how much of a checkpoint's pick and place networks
//! still reacts to the image, state by state of the oracle's episode on a
//! test seed ([`dqrm_shared::net::activity`], ReDo's measure). A network
//! whose first layer is dead in some RM state draws the same heatmap there
//! whatever the camera sees. With leaky ReLUs a unit is scored by its
//! positive part: dead means negative at every pixel (it still learns
//! through the slope).

use std::path::PathBuf;

use anyhow::Result;
use burn::prelude::*;
use dqrm_shared::net::activity::{activity, LayerActivity};
use dqrm_shared::net::fcn::Fcn;

use super::figure::oracle_episode;
use crate::rundir::CheckpointDir;
use crate::train::agent::Agent;
use crate::train::step::input_tensor;

#[derive(clap::Args)]
pub struct Args {
    /// A checkpoint folder or a run folder (its latest checkpoint).
    #[arg(long)]
    checkpoint: PathBuf,
    /// Test seed index of the episode's scene.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Dormancy threshold: a unit whose mean output is at most this share
    /// of its layer's mean is dormant (ReDo: 0.1 and below). Dead units
    /// (output 0 everywhere) are counted apart.
    #[arg(long, default_value_t = 0.1)]
    tau: f32,
}

/// Units of a network in one state: of the first layer, and of all layers.
struct Count {
    stem_dead: usize,
    stem: usize,
    dead: usize,
    dormant: usize,
    units: usize,
}

impl Count {
    fn of(layers: &[LayerActivity], tau: f32) -> Self {
        let stem = &layers[0];
        Self {
            stem_dead: stem.dormant(0.0),
            stem: stem.unit_means.len(),
            dead: layers.iter().map(|a| a.dormant(0.0)).sum(),
            dormant: layers.iter().map(|a| a.dormant(tau)).sum(),
            units: layers.iter().map(|a| a.unit_means.len()).sum(),
        }
    }

    fn cells(&self) -> String {
        format!("{} of {} | {} | {} of {}", self.stem_dead, self.stem, self.dead, self.dormant, self.units)
    }
}

pub fn run(args: Args) -> Result<()> {
    let checkpoint = CheckpointDir::resolve(&args.checkpoint)?;
    let agent = Agent::load(&checkpoint, Device::flex())?;
    let (task, res) = (agent.spec.task, agent.spec.input.resolution);
    let shape = [agent.spec.input.channels(), res.height as usize, res.width as usize];
    println!("{}: {task} at {res}, test seed {}, τ = {}", checkpoint.dir.display(), args.seed, args.tau);
    println!("| state | RM state | held | pick: first layer dead | pick: dead | pick: dormant | place: first layer dead | place: dead | place: dormant |");
    println!("|---|---|---|---|---|---|---|---|---|");
    let mut state = 0;
    oracle_episode(agent.spec.env_config(), args.seed, |env| {
        let u = agent.rm_state(env);
        let input = agent.spec.input(&env.frame().rgb, env.held_colour(), u);
        let x = input_tensor(input, 1, shape, &agent.device);
        let count = |fcn: &Fcn| Count::of(&activity(fcn, x.clone()), args.tau);
        let rm = u.index().map_or("unseen".to_string(), |i| i.to_string());
        let held = env.held_colour().map_or("-".to_string(), |c| format!("{c:?}"));
        println!(
            "| {state} | {rm} | {held} | {} | {} |",
            count(&agent.net.pick).cells(),
            count(&agent.net.place).cells()
        );
        state += 1;
    })?;
    Ok(())
}
