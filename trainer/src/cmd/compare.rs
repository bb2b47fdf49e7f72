//! `trainer compare`: the paper's learning-curve figure from run folders, a
//! folder of runs or a sweep folder — per variant (and per value of a
//! sweep's other axes) the mean greedy success over seeds against batch
//! steps and against episodes with a 95% confidence band, a table of when
//! each seed first reached a success level, and `summary.json`
//! (`crate::summary`).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use dqrm_shared::metrics::{success_by_episode, success_curve};

use crate::files::write_atomic;
use crate::rundir::reeval::TestSeeds;
use crate::rundir::{self, RunDir};
use crate::summary::{summarise, Axis, RunCurve, Summary, SUMMARY_FORMAT, SUMMARY_VERSION};
use crate::sweep::spec::axis_text;
use crate::sweep::SweepDir;

#[derive(clap::Args)]
pub struct Args {
    /// Run folders, folders holding run folders, sweep folders, or
    /// `summary.json` files (a committed summary's groups are drawn as they
    /// are, so a figure redraws from the repository alone).
    #[arg(required = true, num_args = 1..)]
    runs: Vec<PathBuf>,
    /// Output SVG against batch steps (default: compare.svg, or
    /// success_vs_batch_steps.svg in a single sweep folder); the one
    /// against episodes (the same name with `-episodes`, or
    /// success_vs_episodes.svg) and summary.json are written beside it.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Where summary.json goes (default: beside the SVG).
    #[arg(long)]
    summary: Option<PathBuf>,
    /// Success level of the table's "first reached" column.
    #[arg(long, default_value_t = 0.9)]
    level: f64,
    /// The table counts the runs whose every evaluation after first
    /// reaching `--level` stayed at or above this.
    #[arg(long, default_value_t = crate::summary::HOLD_FLOOR)]
    hold: f64,
    /// Draw each run's re-evaluation on these test seeds (`trainer reeval`,
    /// e.g. `1000-1199`) instead of its in-run evaluations.
    #[arg(long)]
    reeval: Option<TestSeeds>,
}

pub fn run(args: Args) -> Result<()> {
    let summary = gather(&args.runs, args.level, args.reeval)?;
    if let Some(seeds) = args.reeval {
        println!("Re-evaluated on test seeds {seeds} (`trainer reeval`), a point per checkpoint:\n");
    }
    print!("{}", table(&summary, args.hold));
    let sweep = (args.runs.len() == 1).then(|| SweepDir::open(&args.runs[0]).ok()).flatten();
    let out = match (&args.out, &sweep) {
        (Some(out), _) => out.clone(),
        (None, Some(s)) => s.root.join("success_vs_batch_steps.svg"),
        (None, None) => PathBuf::from("compare.svg"),
    };
    let summary_path = args.summary.clone().unwrap_or_else(|| out.with_file_name("summary.json"));
    let same = |p: &PathBuf| p.canonicalize().ok() == summary_path.canonicalize().ok();
    if summary_path.exists() && args.runs.iter().any(same) {
        bail!("{} is an input: pass --summary (or --out) elsewhere", summary_path.display());
    }
    let by_episode = episodes_path(&out);
    write_atomic(&out, crate::plots::band_svg(&summary, Axis::BatchSteps)?.as_bytes())?;
    write_atomic(&by_episode, crate::plots::band_svg(&summary, Axis::Episodes)?.as_bytes())?;
    write_atomic(&summary_path, (serde_json::to_string_pretty(&summary)? + "\n").as_bytes())?;
    eprintln!("wrote {}, {} and {}", out.display(), by_episode.display(), summary_path.display());
    Ok(())
}

/// The summary of the runs under `paths` and the groups of the
/// `summary.json` files among them, each group once.
fn gather(paths: &[PathBuf], level: f64, reeval: Option<TestSeeds>) -> Result<Summary> {
    let (files, runs): (Vec<PathBuf>, Vec<PathBuf>) = paths.iter().cloned().partition(|p| p.is_file());
    let mut summary = summarise(&if runs.is_empty() { vec![] } else { load(&runs, reeval)? }, level);
    summary.test_seeds = reeval.map(|s| s.to_string());
    for file in &files {
        let committed = read_summary(file)?;
        if committed.level != level {
            let at = committed.level;
            bail!("{} was summarised at --level {at}: pass --level {at} to draw it", file.display());
        }
        if committed.test_seeds != summary.test_seeds {
            let on = committed.test_seeds.as_ref().map_or("without --reeval".into(), |s| format!("with --reeval {s}"));
            bail!("{} holds other evaluations: draw it {on}", file.display());
        }
        summary.groups.extend(committed.groups);
    }
    let mut labels: Vec<&str> = summary.groups.iter().map(|g| g.label.as_str()).collect();
    labels.sort_unstable();
    if let Some(twice) = labels.windows(2).find(|w| w[0] == w[1]) {
        bail!("the group {:?} comes from two of the inputs: compare each once", twice[0]);
    }
    Ok(summary)
}

/// A `summary.json` of any version up to today's.
fn read_summary(path: &Path) -> Result<Summary> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let summary: Summary = serde_json::from_str(&text)
        .with_context(|| format!("{} is neither a run folder nor a summary.json", path.display()))?;
    if summary.format != SUMMARY_FORMAT {
        bail!("{}: format {:?} is not {SUMMARY_FORMAT:?}", path.display(), summary.format);
    }
    if summary.version > SUMMARY_VERSION {
        bail!(
            "{}: summary version {} is newer than this trainer reads ({SUMMARY_VERSION}); update DQRM Lab",
            path.display(),
            summary.version
        );
    }
    Ok(summary)
}

/// The figure against episodes beside `out`, the one against batch steps:
/// `success_vs_batch_steps.svg` → `success_vs_episodes.svg`, `x.svg` →
/// `x-episodes.svg`.
fn episodes_path(out: &Path) -> PathBuf {
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let name = match stem.strip_suffix("batch_steps") {
        Some(head) => format!("{head}episodes.svg"),
        None => format!("{stem}-episodes.svg"),
    };
    out.with_file_name(name)
}

/// The markdown table of a summary.
fn table(summary: &Summary, hold: f64) -> String {
    let (level, hold_pct) = (100.0 * summary.level, 100.0 * hold);
    let mut out = format!(
        "| runs | seeds | final success (mean) | first batch step at ≥{level:.0}% (per seed) | lowest after it (per seed) | held ≥{hold_pct:.0}% |\n|---|---|---|---|---|---|\n"
    );
    for g in &summary.groups {
        let firsts: Vec<String> =
            g.first_at_level.iter().map(|f| f.map_or("never".to_string(), |s| s.to_string())).collect();
        let reached = g.first_at_level.iter().filter(|f| f.is_some()).count();
        let lowest: Vec<String> =
            g.lowest_after_level.iter().map(|l| l.map_or("-".to_string(), |v| format!("{:.0}%", 100.0 * v))).collect();
        // A version 1 summary has no lowest evaluations to count.
        let held = g.held(hold).map_or("-".to_string(), |held| format!("{held} of {reached}"));
        out.push_str(&format!(
            "| {} | {} | {:.0}% | {} | {} | {held} |\n",
            g.label,
            g.seeds.len(),
            100.0 * g.final_mean,
            firsts.join(", "),
            lowest.join(", ")
        ));
    }
    out
}

/// The curves of the runs under `paths` (run folders, sweep folders or
/// folders of run folders): their in-run evaluations, or their
/// re-evaluations on `reeval`'s test seeds.
fn load(paths: &[PathBuf], reeval: Option<TestSeeds>) -> Result<Vec<RunCurve>> {
    let mut out = vec![];
    for run in rundir::runs_in(paths)? {
        // A sweep's cell groups by its sweep's axes.
        let sweep = run.root.parent().and_then(|p| SweepDir::open(p).ok());
        out.push(curve(&run, &axes_label(sweep.as_ref(), &run), reeval)?);
    }
    Ok(out)
}

/// A sweep cell's axes other than task, variant and seed (`demos=10`), or
/// nothing for a run outside a sweep.
fn axes_label(sweep: Option<&SweepDir>, run: &RunDir) -> String {
    let name = run.root.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let Some(cell) = sweep.and_then(|s| s.sweep.cells.iter().find(|c| c.name == name)) else { return String::new() };
    let other = cell.axes.iter().filter(|(k, _)| !matches!(k.as_str(), "task" | "variant" | "seed"));
    let parts: Vec<String> = other.map(|(k, v)| format!("{k}={}", axis_text(k, v))).collect();
    parts.join(" ")
}

/// A run's curve, grouped by task, variant and `extra`.
fn curve(run: &RunDir, extra: &str, reeval: Option<TestSeeds>) -> Result<RunCurve> {
    let config = run.read_config()?;
    let name = run.root.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let group = format!("{} {} {extra}", config.setup.task, config.setup.variant.label()).trim_end().to_string();
    let metrics = match reeval {
        None => run.read_metrics()?,
        Some(seeds) => {
            let records = run.read_reeval(seeds)?;
            if records.is_empty() {
                let root = run.root.display();
                bail!("{root} has no re-evaluation on test seeds {seeds}: run `trainer reeval {root} --test-seeds {seeds}` first");
            }
            records
        }
    };
    Ok(RunCurve {
        name,
        group,
        seed: config.setup.seed,
        points: success_curve(&metrics),
        by_episode: success_by_episode(&metrics),
    })
}
