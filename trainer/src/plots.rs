//! Plots of a run, from its `metrics.jsonl`: success rate against episodes
//! and against batch steps, and the TD loss. SVG (plotters), so no fonts are
//! needed.

use anyhow::Result;
use plotters::prelude::*;

use dqrm_shared::metrics::{success_by_episode, success_curve};

use crate::rundir::RunDir;
use crate::summary::{Axis, Band, Summary};

/// A run's plots, from its metrics: success against episodes and against
/// batch steps, and the TD loss.
pub fn write_plots(run: &RunDir) -> Result<()> {
    let records = run.read_metrics()?;
    let float = |curve: Vec<(u64, f64)>| -> Vec<(f64, f64)> { curve.into_iter().map(|(x, y)| (x as f64, y)).collect() };
    let (success_ep, success_bs) = (float(success_by_episode(&records)), float(success_curve(&records)));
    let loss: Vec<(f64, f64)> =
        records.iter().filter_map(|r| Some((r.at.batch_step as f64, f64::from(r.train()?.td_loss)))).collect();
    let plot = |name: &str, svg: Result<String>| run.write_file(name, svg?.as_bytes());
    plot(
        "success_vs_episodes.svg",
        line_svg("greedy success on test seeds", "episodes", "success rate", &success_ep, Some((0.0, 1.0))),
    )?;
    plot(
        "success_vs_batch_steps.svg",
        line_svg("greedy success on test seeds", "batch steps", "success rate", &success_bs, Some((0.0, 1.0))),
    )?;
    plot("td_loss.svg", line_svg("TD loss (Huber)", "batch steps", "loss", &loss, None))?;
    Ok(())
}

/// One line chart as SVG text.
pub fn line_svg(
    title: &str,
    x_label: &str,
    y_label: &str,
    points: &[(f64, f64)],
    y_range: Option<(f64, f64)>,
) -> Result<String> {
    let mut svg = String::new();
    let root = SVGBackend::with_string(&mut svg, (720, 420)).into_drawing_area();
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
    drop(chart);
    drop(root);
    Ok(svg)
}

/// Mean greedy success over seeds against `axis`, one line per group with
/// its 95% band, as SVG.
pub fn band_svg(summary: &Summary, axis: Axis) -> Result<String> {
    let err = |e: &dyn std::fmt::Display| anyhow::anyhow!("plotting: {e}");
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (760, 440)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let curves: Vec<Vec<Band>> = summary.groups.iter().map(|g| g.curve_along(axis)).collect();
        let x_max = curves.iter().flatten().map(|p| p.x as f64).fold(1.0, f64::max);
        let mut chart = ChartBuilder::on(&root)
            .caption("greedy success on held-out test seeds (mean, 95% band)", ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(0.0..x_max, 0.0..1.0)
            .map_err(|e| err(&e))?;
        chart.configure_mesh().x_desc(axis.label()).y_desc("success rate").draw().map_err(|e| err(&e))?;
        for (i, (g, curve)) in summary.groups.iter().zip(&curves).enumerate() {
            if curve.is_empty() {
                continue; // a group of a version 1 summary, against episodes
            }
            let colour = Palette99::pick(i).to_rgba();
            let x = |p: &Band| p.x as f64;
            let band: Vec<(f64, f64)> =
                curve.iter().map(|p| (x(p), p.hi)).chain(curve.iter().rev().map(|p| (x(p), p.lo))).collect();
            chart.draw_series(std::iter::once(Polygon::new(band, colour.mix(0.15).filled()))).map_err(|e| err(&e))?;
            let label = format!("{} ({} seeds)", g.label, g.seeds.len());
            chart
                .draw_series(LineSeries::new(curve.iter().map(|p| (x(p), p.mean)), colour.stroke_width(2)))
                .map_err(|e| err(&e))?
                .label(label)
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], colour.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| err(&e))?;
        root.present().map_err(|e| err(&e))?;
    }
    Ok(svg)
}
