//! `trainer train` and `trainer eval`.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::{bail, Result};

use crate::config::TrainConfig;
use crate::rundir::{CheckpointDir, RunDir};
use crate::serve::Server;
use crate::train::agent::Agent;
use crate::train::eval::evaluate;
use crate::train::run::train;

/// What `--resume` refuses beside it: every training setting (clap's
/// group of each part of the config) and the options of a new run.
const TRAINING_GROUPS: [&str; 11] = [
    "TrainConfig",
    "SetupConfig",
    "NetConfig",
    "ExploreConfig",
    "OptimConfig",
    "LossConfig",
    "EvalConfig",
    "runs_dir",
    "recipe",
    "set",
    "dry_run",
];

#[derive(clap::Args)]
#[command(after_help = "Every setting starts at the recipe's: with --recipe that one, else the recipe that holds for \
--task at --resolution (or at the camera of --demos-from). A flag overrides one setting of it, --set KEY=VALUE any. \
`trainer recipes` lists the recipes and the results behind them.")]
pub struct Args {
    /// Continue the run in this folder from its latest checkpoint (its
    /// config.json gives every setting, so no training option comes with it).
    #[arg(long, conflicts_with_all = TRAINING_GROUPS)]
    resume: Option<PathBuf>,
    /// The recipe to start from: a name (`trainer recipes`) or a recipe
    /// file (default: the one that holds for the task and resolution).
    #[arg(long, value_name = "NAME|FILE")]
    recipe: Option<String>,
    /// Override any setting of the recipe by its field name, e.g.
    /// `--set lr=5e-4` (repeatable).
    #[arg(long, value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Print the resolved config (and what differs from the recipe) and
    /// exit without training.
    #[arg(long, conflicts_with = "resume")]
    dry_run: bool,
    /// Folder under which new runs are created.
    #[arg(long, default_value = "runs")]
    runs_dir: PathBuf,
    /// Also run the lab server (as `trainer serve`) over the runs folder
    /// while training, and after it until interrupted.
    #[arg(long)]
    serve: bool,
    #[command(flatten, next_help_heading = "Lab server (with --serve)")]
    server: crate::serve::Options,
    #[command(flatten)]
    config: TrainConfig,
}

/// The training settings given on the command line (not at clap's default).
pub fn given_settings(matches: &clap::ArgMatches) -> BTreeSet<String> {
    let fields = crate::recipe::defaults_json(dqrm_shared::task::TaskKind::Stack);
    let explicit = |id: &&String| {
        matches.try_contains_id(id).unwrap_or(false)
            && matches.value_source(id) == Some(clap::parser::ValueSource::CommandLine)
    };
    fields.keys().filter(explicit).cloned().collect()
}

pub fn run(args: Args, matches: &clap::ArgMatches) -> Result<()> {
    let given = given_settings(matches);
    let (config, run_dir, resume) = match &args.resume {
        Some(path) => {
            let run = RunDir::open(path)?;
            (run.read_config()?, run, true)
        }
        None => {
            let config = new_config(&args, &given)?;
            if args.dry_run {
                println!("{}", crate::rundir::config_file::to_json(&config));
                return Ok(());
            }
            let run = RunDir::create(&args.runs_dir, &config)?;
            (config, run, false)
        }
    };
    eprintln!("run: {}", run_dir.root.display());
    eprintln!("config: {}", serde_json::to_string_pretty(&config)?);
    let server = match args.serve {
        true => {
            let runs = run_dir.root.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
            Some(Server::bind(runs.to_path_buf(), &args.server)?.spawn()?)
        }
        false => None,
    };
    let summary = match train(&config, &run_dir, resume) {
        // A new run that failed before its first record (its demonstrations,
        // its classifier, its device) holds nothing to keep: a lab would list it.
        Err(e) if !resume && run_dir.never_recorded() => {
            let folder = run_dir.root.display();
            let what = match std::fs::remove_dir_all(&run_dir.root) {
                Ok(()) => format!("nothing was trained: removed the new run folder {folder}"),
                Err(why) => {
                    format!("nothing was trained, and the new run folder {folder} could not be removed ({why})")
                }
            };
            return Err(e.context(what));
        }
        other => other?,
    };
    let e = &summary.final_eval;
    println!(
        "{} {}: greedy success {:.0}% on {} test seeds (mean return {:.3}) after {} batch steps, {} episodes, {:.0} s -> {}",
        config.setup.task,
        config.setup.variant.label(),
        100.0 * e.success_rate,
        e.episodes,
        e.mean_return,
        summary.progress.batch_steps,
        summary.progress.episodes,
        summary.wall_s,
        run_dir.root.display()
    );
    if let Some(server) = server {
        eprintln!("training finished; still serving the lab until interrupted (Ctrl-C)");
        let _ = server.join();
    }
    Ok(())
}

#[derive(clap::Args)]
pub struct EvalArgs {
    /// A checkpoint folder (runs/<run>/checkpoints/step-<n>) or a run folder
    /// (its latest checkpoint).
    #[arg(long)]
    checkpoint: PathBuf,
    /// Greedy episodes on held-out test seeds.
    #[arg(long, default_value_t = 20)]
    episodes: u64,
    /// Index of the first test seed (training runs evaluate on 0, 1, …; a
    /// checkpoint chosen by those evaluations is fairly measured on later
    /// ones).
    #[arg(long, default_value_t = 0)]
    first_seed: u64,
    /// With a run folder: its checkpoint with the best in-run evaluation
    /// (the latest among ties) instead of its latest.
    #[arg(long)]
    best: bool,
    /// Write the episodes here (JSON Lines).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Device: flex or wgpu.
    #[arg(long, value_enum, default_value_t)]
    device: crate::config::DeviceKind,
}

pub fn eval(args: EvalArgs) -> Result<()> {
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let checkpoint = match args.best {
        true => RunDir::open(&args.checkpoint)?.best_checkpoint()?,
        false => CheckpointDir::resolve(&args.checkpoint)?,
    };
    let agent = Agent::load(&checkpoint, crate::device::select(args.device)?)?;
    let env_config = agent.spec.env_config();
    let seeds = args.first_seed..args.first_seed + args.episodes;
    let (result, episodes) = evaluate(&agent, env_config, seeds, &checkpoint.name());
    if let Some(out) = &args.out {
        crate::files::write_atomic(out, dqrm_shared::episode::to_jsonl(&episodes).as_bytes())?;
    }
    let mut json = serde_json::to_value(&result)?;
    json["checkpoint"] = checkpoint.dir.display().to_string().into();
    json["first_seed"] = args.first_seed.into();
    println!("{json}");
    Ok(())
}

/// A new run's config: its recipe, then the flags and `--set`s given,
/// printed with what differs from the recipe.
fn new_config(args: &Args, given: &BTreeSet<String>) -> Result<TrainConfig> {
    // Folders become their files, so the run's config names exactly the
    // demonstrations it was trained on.
    let demos_from = crate::files::episode_files(&args.config.setup.demos_from)?;
    let demos_resolution = match demos_from.first() {
        Some(path) => crate::files::read_episodes(path)?.first().map(|e| e.resolution),
        None => None,
    };
    let overrides = crate::recipe::Overrides {
        parsed: &args.config,
        given,
        recipe: args.recipe.as_deref(),
        sets: &args.set,
        demos_resolution,
    };
    let resolved = crate::recipe::resolve_train(&overrides)?;
    let mut config = resolved.config;
    config.setup.demos_from = demos_from;
    // Refused settings leave no run folder behind.
    config.validate().map_err(anyhow::Error::msg)?;
    eprintln!("recipe: {} ({})", resolved.recipe.id(), resolved.recipe.about);
    for note in &resolved.notes {
        eprintln!("note: {note}");
    }
    for (field, recipe, run) in resolved.changed.iter().filter(|c| c.0 != "demos_from") {
        eprintln!("  {field} = {run} (the recipe's: {recipe})");
    }
    Ok(config)
}
