//! `trainer train` and `trainer eval`.

use std::path::{Path, PathBuf};

use anyhow::{bail, Result};

use crate::config::TrainConfig;
use crate::rundir::{CheckpointDir, RunDir};
use crate::serve::Server;
use crate::train::agent::Agent;
use crate::train::eval::evaluate;
use crate::train::run::{select_device, train};

#[derive(clap::Args)]
pub struct Args {
    /// Continue the run in this folder from its latest checkpoint (its
    /// config.json gives every setting, so no training option comes with it).
    #[arg(long, conflicts_with_all = ["TrainConfig", "runs_dir"])]
    resume: Option<PathBuf>,
    /// Folder under which new runs are created.
    #[arg(long, default_value = "runs")]
    runs_dir: PathBuf,
    /// Also run the lab server (as `trainer serve`) over the runs folder
    /// while training, and after it until interrupted.
    #[arg(long)]
    serve: bool,
    #[command(flatten)]
    server: crate::serve::Options,
    #[command(flatten)]
    config: Option<TrainConfig>,
}

pub fn run(args: Args) -> Result<()> {
    let (config, run_dir, resume) = match (&args.resume, args.config) {
        (Some(path), _) => {
            let run = RunDir::open(path)?;
            (run.read_config()?, run, true)
        }
        (None, Some(mut config)) => {
            // Folders become their files, so the run's config names exactly
            // the demonstrations it was trained on.
            config.demos_from = crate::files::episode_files(&config.demos_from)?;
            // Refused settings leave no run folder behind.
            config.validate().map_err(anyhow::Error::msg)?;
            let run = RunDir::create(&args.runs_dir, &config)?;
            (config, run, false)
        }
        (None, None) => bail!("give --task (and other options) for a new run, or --resume RUN"),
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
        config.task,
        config.variant.label(),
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
    #[arg(long, default_value = "flex")]
    device: String,
}

pub fn eval(args: EvalArgs) -> Result<()> {
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let checkpoint = match args.best {
        true => RunDir::open(&args.checkpoint)?.best_checkpoint()?,
        false => CheckpointDir::resolve(&args.checkpoint)?,
    };
    let agent = Agent::load(&checkpoint, select_device(&args.device)?)?;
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
