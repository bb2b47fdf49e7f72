//! `trainer rm build` and `trainer rm show`: reward machines from
//! demonstration files.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use dqrm_shared::rm::{RewardMachine, RmState, PAPER_GAMMA};

use crate::files::{episode_files, read_episodes, write_atomic};

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Subcommand)]
enum Command {
    /// Build a reward machine from demonstrations.
    Build {
        /// Demonstration files (JSON Lines) or folders of them; only successful episodes are used.
        #[arg(long, required = true, num_args = 1..)]
        demos: Vec<PathBuf>,
        /// Output RM file (JSON).
        #[arg(long)]
        out: PathBuf,
        /// Discount factor of the potentials γ^dist.
        #[arg(long, default_value_t = PAPER_GAMMA)]
        gamma: f32,
    },
    /// Print a reward machine: states, features, dist, Pot.
    Show {
        /// RM file (JSON).
        file: PathBuf,
        /// Print Graphviz DOT instead of the table.
        #[arg(long, conflicts_with = "reference")]
        dot: bool,
        /// Print the text format of the reference reward_machines code.
        #[arg(long)]
        reference: bool,
    },
}

pub fn run(args: Args) -> Result<()> {
    match args.command {
        Command::Build { demos, out, gamma } => build(&demos, &out, gamma),
        Command::Show { file, dot, reference } => show(&file, dot, reference),
    }
}

fn build(files: &[PathBuf], out: &std::path::Path, gamma: f32) -> Result<()> {
    if !(gamma > 0.0 && gamma <= 1.0) {
        bail!("--gamma must be in (0, 1], got {gamma}");
    }
    let mut episodes = vec![];
    for f in episode_files(files)? {
        episodes.extend(read_episodes(&f)?);
    }
    let Some(task) = episodes.first().map(|e| e.task) else { bail!("no demonstrations in {files:?}") };
    if let Some(other) = episodes.iter().find(|e| e.task != task) {
        bail!("demonstrations mix tasks {task} and {}; build one RM per task", other.task);
    }
    let used: Vec<_> = episodes.iter().filter(|e| e.success).map(|e| e.abstract_demo()).collect();
    if used.is_empty() {
        bail!("none of the {} episodes reached the goal; an RM needs successful demonstrations", episodes.len());
    }
    let rm = RewardMachine::from_demonstrations(task, gamma, &used);
    write_atomic(out, rm.to_json().as_bytes())?;
    eprintln!(
        "{task}: {} states, {} edges, makespan {:?}, from {} demonstrations ({} skipped) -> {}",
        rm.len(),
        rm.graph.edges.len(),
        rm.makespan(),
        used.len(),
        episodes.len() - used.len(),
        out.display()
    );
    Ok(())
}

fn show(file: &std::path::Path, dot: bool, reference: bool) -> Result<()> {
    let text = std::fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?;
    let rm = RewardMachine::from_json(&text).with_context(|| format!("{} is not a valid RM file", file.display()))?;
    if dot {
        print!("{}", rm.to_dot(None));
    } else if reference {
        print!("{}", rm.to_reference_text());
    } else {
        print!("{}", table(&rm));
    }
    Ok(())
}

/// The human-readable table of states.
fn table(rm: &RewardMachine) -> String {
    let props = rm.task.spec().propositions;
    let mut out = format!(
        "reward machine for {}: {} states, {} edges, γ = {}, c = {:.4}, makespan {:?}, {} demonstrations\n",
        rm.task,
        rm.len(),
        rm.graph.edges.len(),
        rm.gamma,
        rm.goal_constant(),
        rm.makespan(),
        rm.demonstrations
    );
    out.push_str(&format!("{:>4} {:>5} {:>9}  {:<5} features\n", "u", "dist", "Pot", "flags"));
    for (i, s) in rm.states.iter().enumerate() {
        let dist = s.dist.map_or("-".into(), |d| d.to_string());
        let flags = format!("{}{}", if s.initial { "I" } else { "" }, if s.goal { "G" } else { "" });
        out.push_str(&format!(
            "{:>4} {:>5} {:>9.5}  {:<5} {}\n",
            format!("u{i}"),
            dist,
            s.potential,
            flags,
            s.features.describe(props)
        ));
    }
    out.push_str("edges (shaped reward ρ'):\n");
    for &(a, b) in &rm.graph.edges {
        let r = rm.shaped_reward(RmState::Known(a as u32), RmState::Known(b as u32));
        out.push_str(&format!("  u{a} -> u{b}  {r:+.4}\n"));
    }
    out
}
