//! `trainer reeval`: every checkpoint of some runs evaluated again,
//! greedily, on many held-out test seeds that the runs never evaluated on
//! (`crate::rundir::reeval`). A run's in-run evaluations use its first few
//! test seeds, the same ones each time, and 20 scenes say little: a policy
//! that solves 90% of all scenes solves 15 or fewer of 20 drawn at random
//! with probability 4.3% (binomial): were each of a 2,000-batch-step run's
//! 84 evaluations a fresh draw, a policy steady at 90% would read below 80%
//! at least once with probability 97.5%. With 200 scenes one reading below
//! 80% has probability 1 in 100,000.
//! `trainer compare --reeval` then draws the re-evaluated curves.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};
use burn::prelude::Device;
use dqrm_shared::metrics::{At, EvalMetrics, Event, MetricRecord};

use crate::rundir::checkpoints::Listed;
use crate::rundir::reeval::TestSeeds;
use crate::rundir::{self, RunDir};
use crate::summary::lowest_after;
use crate::train::agent::{Agent, LearnedLabels};
use crate::train::eval::evaluate;
use crate::train::labels::load_labels;

#[derive(clap::Args)]
pub struct Args {
    /// Run folders, sweep folders or folders of run folders.
    #[arg(required = true, num_args = 1..)]
    runs: Vec<PathBuf>,
    /// The held-out test seeds, FIRST-LAST (in-run evaluations use 0, 1, …,
    /// so keep these clear of them).
    #[arg(long, default_value = "1000-1199")]
    test_seeds: TestSeeds,
    /// Device: flex or wgpu.
    #[arg(long, value_enum, default_value_t)]
    device: crate::config::DeviceKind,
}

pub fn run(args: Args) -> Result<()> {
    let runs = rundir::runs_in(&args.runs)?;
    let device = crate::device::select(args.device)?;
    let seeds = args.test_seeds;
    let mut todo = vec![];
    for run in &runs {
        let done: Vec<u64> = run.read_reeval(seeds)?.iter().map(|r| r.at.batch_step).collect();
        let mut listed = run.list_checkpoints()?;
        listed.retain(|c| !done.contains(&c.meta.batch_steps));
        todo.push((run, listed));
    }
    let total: usize = todo.iter().map(|(_, listed)| listed.len()).sum();
    eprintln!(
        "reeval: {} runs, {total} checkpoints to evaluate on test seeds {seeds} ({} episodes each)",
        runs.len(),
        seeds.count()
    );
    let bar = crate::progress::bar(total as u64, "checkpoints");
    for (run, listed) in todo.into_iter().filter(|(_, listed)| !listed.is_empty()) {
        // Learned labels are the run's classifier, as in its own evaluations.
        let labels = load_labels(&run.read_config()?, &device)?;
        for checkpoint in listed {
            reevaluate(run, &checkpoint, seeds, &device, labels.clone())?;
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    for run in &runs {
        println!("{}", line(run, seeds)?);
    }
    Ok(())
}

/// Evaluates one checkpoint of `run` on `seeds` and records it.
fn reevaluate(
    run: &RunDir,
    listed: &Listed,
    seeds: TestSeeds,
    device: &Device,
    labels: Option<Arc<LearnedLabels>>,
) -> Result<()> {
    let checkpoint = run.checkpoint(&listed.name);
    let agent = Agent { labels, ..Agent::load(&checkpoint, device.clone())? };
    let env_config = agent.spec.env_config();
    let (result, _) = evaluate(&agent, env_config, seeds.range(), &listed.name);
    let m = &listed.meta;
    let at = At { batch_step: m.batch_steps, episode: m.episodes, env_steps: m.env_steps, wall_s: 0.0 };
    let event = Event::Eval(EvalMetrics {
        success_rate: result.success_rate,
        mean_return: result.mean_return,
        steps_to_goal: result.steps_to_goal,
    });
    run.append_reeval(seeds, &MetricRecord { at, event })
        .with_context(|| format!("recording {}", checkpoint.dir.display()))
}

/// What a run's re-evaluation says: how many checkpoints, the first at
/// ≥90%, the lowest after it, the last.
fn line(run: &RunDir, seeds: TestSeeds) -> Result<String> {
    let curve = dqrm_shared::metrics::success_curve(&run.read_reeval(seeds)?);
    let name = run.root.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let pct = |v: f64| format!("{:.1}%", 100.0 * v);
    let first = curve.iter().find(|p| p.1 >= 0.9).map_or("never".into(), |p| p.0.to_string());
    let low = lowest_after(&curve, 0.9).map_or("-".into(), pct);
    let last = curve.last().map_or("-".into(), |p| format!("{} at batch step {}", pct(p.1), p.0));
    Ok(format!("{name}: {} checkpoints; first ≥90% at {first}, lowest after it {low}; last {last}", curve.len()))
}
