//! `trainer`: DQRM Lab's command-line tool. `main` only parses and
//! dispatches; each command lives in `cmd/`.

mod classify;
mod cmd;
mod config;
mod demos;
mod device;
mod files;
mod image;
mod plots;
mod progress;
mod recipe;
mod rundir;
mod serve;
mod summary;
mod sweep;
mod train;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

/// DQRM Lab: reward machines for vision-based pick-and-place (Camacho et al.).
#[derive(Parser)]
#[command(version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Generate oracle demonstrations (JSON Lines episodes).
    Demos(cmd::demos::Args),
    /// Render a task's initial scene (RGB and depth) to PNG.
    Render(cmd::render::Args),
    /// Replay an episode file and check it reproduces every step exactly.
    Replay(cmd::replay::Args),
    /// Train a DQN / DQN(AS) / DQN(RS) / DQRM agent headless, from a recipe.
    Train(Box<cmd::train::Args>),
    /// The recipes: named training settings and the results behind them.
    Recipes(cmd::recipes::Args),
    /// Evaluate a checkpoint greedily on held-out test seeds.
    Eval(cmd::train::EvalArgs),
    /// Compare runs: success against batch steps per variant (SVG) and a table.
    Compare(cmd::compare::Args),
    /// Evaluate every checkpoint of runs again on many more held-out test
    /// seeds (for `compare --reeval`).
    Reeval(cmd::reeval::Args),
    /// Draw a checkpoint's pick and place Q heatmaps for a scene (PNG).
    Heatmap(cmd::heatmap::Args),
    /// The paper's figures from checkpoints (`figure heatmaps`).
    Figure(cmd::figure::Args),
    /// Dead and dormant units of a checkpoint's networks, state by state of
    /// an oracle episode (ReDo's measure).
    Dormant(cmd::dormant::Args),
    /// How far from its block's centre each pick of some episodes took
    /// hold, and how often the block then landed where no proposition sees
    /// it.
    Grasps(cmd::grasps::Args),
    /// Train the abstract-state classifier (a learned labelling function)
    /// and report its accuracy on held-out seeds.
    Classify(cmd::classify::Args),
    /// Build and inspect reward machines.
    Rm(cmd::rm::Args),
    /// Benchmark the world (physics, rendering, episodes).
    Bench(cmd::bench::Args),
    /// Sweeps: many runs planned as one folder, run locally or on Slurm.
    Sweep(cmd::sweep::Args),
    /// Serve the lab: runs, checkpoints, episodes and demonstrations over
    /// HTTP, and the built web app.
    Serve(cmd::serve::Args),
    /// Index a runs folder for the web app to bundle (static/runs/index.json).
    Index(cmd::index::Args),
}

/// The command line, `train`'s settings shown without clap's defaults
/// (a run takes them from its recipe).
fn cli() -> clap::Command {
    let fields = recipe::defaults_json(dqrm_shared::task::TaskKind::Stack);
    Cli::command().mut_subcommand("train", |mut train| {
        // In their declared order, which `mut_arg` keeps only that way.
        // Every setting, flags too (clap asserts a flag has no default to
        // hide), so that their headings keep their order.
        let setting = |a: &&clap::Arg| fields.contains_key(a.get_id().as_str());
        let ids: Vec<clap::Id> = train.get_arguments().filter(setting).map(|a| a.get_id().clone()).collect();
        for id in ids {
            train = train.mut_arg(id, |a| {
                let takes_values = a.get_action().takes_values();
                a.hide_default_value(takes_values)
            });
        }
        train
    })
}

fn main() -> anyhow::Result<()> {
    let matches = cli().get_matches();
    let command = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit()).command;
    // Run the command on a rayon worker thread: the network's parallel
    // kernels then share out each layer by work stealing, instead of waking
    // the pool from outside (and parking this thread) at every layer.
    rayon::ThreadPoolBuilder::new().build()?.install(|| run(command, &matches))
}

fn run(command: Command, matches: &clap::ArgMatches) -> anyhow::Result<()> {
    match command {
        Command::Demos(args) => cmd::demos::run(args),
        Command::Render(args) => cmd::render::run(args),
        Command::Replay(args) => cmd::replay::run(args),
        Command::Train(args) => {
            cmd::train::run(*args, matches.subcommand_matches("train").expect("the train subcommand"))
        }
        Command::Recipes(args) => cmd::recipes::run(args),
        Command::Eval(args) => cmd::train::eval(args),
        Command::Compare(args) => cmd::compare::run(args),
        Command::Reeval(args) => cmd::reeval::run(args),
        Command::Heatmap(args) => cmd::heatmap::run(args),
        Command::Figure(args) => cmd::figure::run(args),
        Command::Dormant(args) => cmd::dormant::run(args),
        Command::Grasps(args) => cmd::grasps::run(args),
        Command::Classify(args) => cmd::classify::run(args),
        Command::Rm(args) => cmd::rm::run(args),
        Command::Bench(args) => cmd::bench::run(args),
        Command::Serve(args) => cmd::serve::run(args),
        Command::Sweep(args) => cmd::sweep::run(args),
        Command::Index(args) => cmd::index::run(args),
    }
}
