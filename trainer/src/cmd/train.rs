//! `trainer train` and `trainer eval`.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use dqrm_shared::env::EnvConfig;
use dqrm_shared::rm::RewardMachine;

use crate::serve::Server;
use crate::train::agent::Agent;
use crate::train::config::TrainConfig;
use crate::train::eval::evaluate;
use crate::train::run::{select_device, train};
use crate::train::rundir::{checkpoint_name, read_checkpoint, RunDir, CONFIG_FILE, LATEST_FILE, RM_FILE};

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
    let summary = train(&config, &run_dir, resume)?;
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

/// The checkpoint folder and its run folder, from either.
pub fn checkpoint_dirs(path: &std::path::Path) -> Result<(PathBuf, PathBuf)> {
    if path.join(LATEST_FILE).is_file() {
        let run = RunDir::open(path)?;
        let dir = run.latest()?.context("the run has no checkpoint yet")?;
        Ok((dir, path.to_path_buf()))
    } else {
        let root = path.parent().and_then(|p| p.parent()).map(PathBuf::from).unwrap_or_default();
        Ok((path.to_path_buf(), root))
    }
}

pub fn eval(args: EvalArgs) -> Result<()> {
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let (dir, run_root) = match args.best {
        true => (best_checkpoint(&args.checkpoint)?, args.checkpoint.clone()),
        false => checkpoint_dirs(&args.checkpoint)?,
    };
    let agent = load_agent(&dir, &run_root, &args.device)?;
    let env_config = EnvConfig::paper(agent.rm.task).with_resolution(agent.spec.resolution);
    let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let (result, episodes) = evaluate(&agent, env_config, args.first_seed..args.first_seed + args.episodes, &name);
    if let Some(out) = &args.out {
        crate::files::write_atomic(out, dqrm_shared::episode::to_jsonl(&episodes).as_bytes())?;
    }
    let mut json = serde_json::to_value(&result)?;
    json["checkpoint"] = dir.display().to_string().into();
    json["first_seed"] = args.first_seed.into();
    println!("{json}");
    Ok(())
}

/// The checkpoint of `run` saved at the batch step of its best evaluation.
fn best_checkpoint(run: &std::path::Path) -> Result<PathBuf> {
    let run = RunDir::open(run)?;
    let evals = crate::train::plots::series(&run, "batch_step", "charts/success_rate")?;
    let best = evals.iter().fold(None, |b: Option<(f64, f64)>, &(step, s)| match b {
        Some((_, bs)) if bs > s => b,
        _ => Some((step, s)),
    });
    let (step, success) = best.context("the run has no evaluation yet")?;
    let dir = run.checkpoints().join(checkpoint_name(step as u64));
    if !dir.is_dir() {
        bail!(
            "the best evaluation ({:.0}% at batch step {step}) has no checkpoint; train with --checkpoint-every equal to --eval-every",
            100.0 * success
        );
    }
    Ok(dir)
}

/// An agent from a checkpoint folder and the RM of its run (or of the
/// checkpoint folder itself, as in `static/`).
pub fn load_agent(dir: &std::path::Path, run_root: &std::path::Path, device: &str) -> Result<Agent> {
    let (meta, weights) = read_checkpoint(dir)?;
    let device = select_device(device)?;
    let net = meta.load(&weights, &device).with_context(|| format!("loading {}", dir.display()))?;
    let rm_path = [dir.join(RM_FILE), run_root.join(RM_FILE)]
        .into_iter()
        .find(|p| p.is_file())
        .with_context(|| format!("no {RM_FILE} beside {} or in its run", dir.display()))?;
    let rm_text = std::fs::read_to_string(&rm_path)?;
    let rm = RewardMachine::from_json(&rm_text).with_context(|| format!("{} is not a valid RM", rm_path.display()))?;
    if meta.input.rm_states != 0 && meta.input.rm_states != rm.len() {
        bail!("the checkpoint expects {} RM states but {} has {}", meta.input.rm_states, rm_path.display(), rm.len());
    }
    // The run's config beside the checkpoint says whether it was trained
    // (and so is evaluated) with invalid primitives masked.
    let config_path = dir.join(CONFIG_FILE);
    let mask_invalid = match std::fs::read_to_string(&config_path) {
        Ok(text) => {
            serde_json::from_str::<TrainConfig>(&text)
                .with_context(|| format!("{} is not a valid run config", config_path.display()))?
                .mask_invalid
        }
        Err(_) => false,
    };
    Ok(Agent { net, spec: meta.input, rm, scheme: meta.scheme, mask_invalid, device })
}
