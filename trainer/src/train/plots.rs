//! Plots of a run, from its `metrics.jsonl`: success rate against episodes
//! and against batch steps, and the TD loss. SVG (plotters), so no fonts are
//! needed.

use std::path::Path;

use anyhow::{Context, Result};
use plotters::prelude::*;

use super::rundir::{RunDir, METRICS_FILE};

/// `(x, y)` series of `key` against `x_key`, from complete metric lines.
pub fn series(run: &RunDir, x_key: &str, key: &str) -> Result<Vec<(f64, f64)>> {
    let text = std::fs::read_to_string(run.root.join(METRICS_FILE)).context("reading metrics")?;
    Ok(text
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| Some((v.get(x_key)?.as_f64()?, v.get(key)?.as_f64()?)))
        .collect())
}

pub fn write_plots(run: &RunDir) -> Result<()> {
    let success_ep = series(run, "episode", "charts/success_rate")?;
    let success_bs = series(run, "batch_step", "charts/success_rate")?;
    let loss = series(run, "batch_step", "losses/td")?;
    line_plot(
        &run.root.join("success_vs_episodes.svg"),
        "greedy success on test seeds",
        "episodes",
        "success rate",
        &success_ep,
        Some((0.0, 1.0)),
    )?;
    line_plot(
        &run.root.join("success_vs_batch_steps.svg"),
        "greedy success on test seeds",
        "batch steps",
        "success rate",
        &success_bs,
        Some((0.0, 1.0)),
    )?;
    line_plot(&run.root.join("td_loss.svg"), "TD loss (Huber)", "batch steps", "loss", &loss, None)?;
    Ok(())
}

fn line_plot(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    points: &[(f64, f64)],
    y_range: Option<(f64, f64)>,
) -> Result<()> {
    let root = SVGBackend::new(path, (720, 420)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
    let x_max = points.iter().map(|p| p.0).fold(1.0, f64::max);
    let (y_lo, y_hi) = y_range.unwrap_or_else(|| {
        let hi = points.iter().map(|p| p.1).fold(f64::MIN, f64::max).max(1e-6);
        (0.0, hi * 1.05)
    });
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..x_max, y_lo..y_hi)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    chart.configure_mesh().x_desc(x_label).y_desc(y_label).draw().map_err(|e| anyhow::anyhow!("{e}"))?;
    chart.draw_series(LineSeries::new(points.iter().copied(), &BLUE)).map_err(|e| anyhow::anyhow!("{e}"))?;
    root.present().map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}
