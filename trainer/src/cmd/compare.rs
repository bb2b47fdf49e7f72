//! `trainer compare`: the paper's learning-curve figure from run folders —
//! greedy success against batch steps, one curve per variant (the mean over
//! its seeds), and a table of when each first reached a success level.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use plotters::prelude::*;

use crate::train::plots::series;
use crate::train::rundir::RunDir;

#[derive(clap::Args)]
pub struct Args {
    /// Run folders (or folders holding run folders) to compare.
    #[arg(required = true, num_args = 1..)]
    runs: Vec<PathBuf>,
    /// Output SVG.
    #[arg(long, default_value = "compare.svg")]
    out: PathBuf,
    /// Success level of the table's "first reached" column.
    #[arg(long, default_value_t = 0.9)]
    level: f64,
}

/// One run's success curve and what it was.
struct Curve {
    variant: String,
    task: String,
    points: Vec<(f64, f64)>,
}

pub fn run(args: Args) -> Result<()> {
    let curves = load(&args.runs)?;
    let mut by_variant: BTreeMap<String, Vec<&Curve>> = BTreeMap::new();
    for c in &curves {
        by_variant.entry(format!("{} {}", c.task, c.variant)).or_default().push(c);
    }
    println!(
        "| task and variant | seeds | final success (mean) | first batch step at ≥{:.0}% (per seed) |",
        100.0 * args.level
    );
    println!("|---|---|---|---|");
    let mut lines = vec![];
    for (name, runs) in &by_variant {
        let grid = grid(runs);
        let mean: Vec<(f64, f64)> = grid
            .iter()
            .map(|&x| (x, runs.iter().map(|r| value_at(&r.points, x)).sum::<f64>() / runs.len() as f64))
            .collect();
        let final_mean = runs.iter().map(|r| r.points.last().map_or(0.0, |p| p.1)).sum::<f64>() / runs.len() as f64;
        let firsts: Vec<String> = runs
            .iter()
            .map(|r| r.points.iter().find(|p| p.1 >= args.level).map_or("never".into(), |p| format!("{}", p.0)))
            .collect();
        println!("| {name} | {} | {:.0}% | {} |", runs.len(), 100.0 * final_mean, firsts.join(", "));
        lines.push((name.clone(), mean));
    }
    plot(&args.out, &lines)?;
    eprintln!("wrote {}", args.out.display());
    Ok(())
}

/// The runs under `paths`: each path is a run folder or holds run folders.
fn load(paths: &[PathBuf]) -> Result<Vec<Curve>> {
    let mut out = vec![];
    for path in paths {
        if path.join(crate::train::rundir::CONFIG_FILE).is_file() {
            out.push(curve(path)?);
            continue;
        }
        let entries = std::fs::read_dir(path).with_context(|| format!("reading {}", path.display()))?;
        let mut dirs: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
        dirs.sort();
        for dir in dirs.iter().filter(|d| d.join(crate::train::rundir::CONFIG_FILE).is_file()) {
            out.push(curve(dir)?);
        }
    }
    if out.is_empty() {
        bail!("no run folders (with config.json) in {paths:?}");
    }
    Ok(out)
}

fn curve(dir: &Path) -> Result<Curve> {
    let run = RunDir::open(dir)?;
    let config = run.read_config()?;
    let points = series(&run, "batch_step", "charts/success_rate")?;
    Ok(Curve { variant: config.variant.label().to_string(), task: config.task.to_string(), points })
}

/// Every batch step at which some run was evaluated.
fn grid(runs: &[&Curve]) -> Vec<f64> {
    let mut xs: Vec<f64> = runs.iter().flat_map(|r| r.points.iter().map(|p| p.0)).collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    xs
}

/// A run's success at batch step `x`: its latest evaluation at or before
/// `x` (0 before the first), the value a reader of the run would have seen.
fn value_at(points: &[(f64, f64)], x: f64) -> f64 {
    points.iter().take_while(|p| p.0 <= x).last().map_or(0.0, |p| p.1)
}

fn plot(path: &Path, lines: &[(String, Vec<(f64, f64)>)]) -> Result<()> {
    let err = |e: &dyn std::fmt::Display| anyhow::anyhow!("plotting {}: {e}", path.display());
    let root = SVGBackend::new(path, (760, 440)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let x_max = lines.iter().flat_map(|l| l.1.iter().map(|p| p.0)).fold(1.0, f64::max);
    let mut chart = ChartBuilder::on(&root)
        .caption("greedy success on held-out test seeds", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..x_max, 0.0..1.0)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc("batch steps")
        .y_desc("success rate (mean over seeds)")
        .draw()
        .map_err(|e| err(&e))?;
    for (i, (name, points)) in lines.iter().enumerate() {
        let colour = Palette99::pick(i).to_rgba();
        chart
            .draw_series(LineSeries::new(points.iter().copied(), colour.stroke_width(2)))
            .map_err(|e| err(&e))?
            .label(name)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], colour.stroke_width(2)));
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_reads_as_its_latest_evaluation_so_far() {
        let points = [(10.0, 0.2), (20.0, 0.6), (30.0, 1.0)];
        assert_eq!(value_at(&points, 5.0), 0.0);
        assert_eq!(value_at(&points, 10.0), 0.2);
        assert_eq!(value_at(&points, 25.0), 0.6);
        assert_eq!(value_at(&points, 99.0), 1.0);
    }
}
