//! Runs: the list, one run's config and RM, and its plots (metrics are
//! `metrics.rs`).

use std::fs;
use std::sync::Arc;

use axum::extract::State;
use axum::http::header;
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use dqrm_shared::api::{check_name, PlotList, RunDetail, RunList, RunSummary, UnreadableRun};

use super::episodes::linkless;
use super::error::{ApiResult, Failure};
use super::extract::ApiPath;
use super::{blocking, Lab};
use crate::config::TrainConfig;
use crate::rundir::{self, Listed, RunDir, CONFIG_FILE, RM_FILE};

pub fn routes() -> Router<Arc<Lab>> {
    Router::new()
        .route("/api/runs", get(list))
        .route("/api/runs/{run}", get(detail))
        .route("/api/runs/{run}/rm", get(rm))
        .route("/api/runs/{run}/plots", get(plots))
        .route("/api/runs/{run}/plots/{name}", get(plot))
}

/// The run folder `name` under the runs folder, or a 400/404 (a link in
/// place of a run is not followed).
pub fn open_run(lab: &Lab, name: &str) -> ApiResult<RunDir> {
    let root = lab.runs_dir.join(check_name(name)?);
    linkless(&lab.runs_dir, &root)?;
    linkless(&root, &root.join(CONFIG_FILE))?;
    RunDir::open(&root).map_err(|_| Failure::not_found(format!("no run named {name:?}")))
}

async fn list(State(lab): State<Arc<Lab>>) -> ApiResult<Json<RunList>> {
    blocking(move || {
        let listed = rundir::list(&lab.runs_dir).map_err(|e| Failure::internal(format!("listing the runs: {e}")))?;
        let (mut runs, mut unreadable) = (vec![], vec![]);
        for Listed { name, run } in listed {
            if check_name(&name).is_err() {
                continue; // a folder no URL can name
            }
            match run.and_then(|(run, config)| summary(&run, &name, &config).map_err(|e| format!("{e:#}"))) {
                Ok(summary) => runs.push(summary),
                Err(error) => unreadable.push(UnreadableRun { name, error }),
            }
        }
        Ok(Json(RunList { runs, unreadable }))
    })
    .await
}

fn summary(run: &RunDir, name: &str, config: &TrainConfig) -> anyhow::Result<RunSummary> {
    let checkpoints = run.list_checkpoints()?;
    let latest = run.latest_name().ok().flatten();
    let latest_batch_steps =
        latest.as_ref().and_then(|l| checkpoints.iter().find(|c| &c.name == l)).map(|c| c.meta.batch_steps);
    Ok(RunSummary {
        name: name.to_string(),
        task: config.setup.task,
        variant: config.setup.variant,
        seed: config.setup.seed,
        resolution: config.resolution(),
        batch_steps_budget: config.optim.batch_steps,
        checkpoints: checkpoints.len(),
        latest_checkpoint: latest,
        latest_batch_steps,
        recipe: config.recipe.as_ref().map(|r| r.to_string()),
    })
}

async fn detail(State(lab): State<Arc<Lab>>, ApiPath(name): ApiPath<String>) -> ApiResult<Json<RunDetail>> {
    blocking(move || {
        let run = open_run(&lab, &name)?;
        detail_of(&run, &name).map(Json)
    })
    .await
}

/// `GET /api/runs/{run}`'s answer for an opened run.
pub fn detail_of(run: &RunDir, name: &str) -> ApiResult<RunDetail> {
    let config = run.read_config().map_err(|e| Failure::corrupt(format!("{CONFIG_FILE}: {}", e.root_cause())))?;
    let summary = summary(run, name, &config)?;
    let config = serde_json::to_value(&config).map_err(Failure::internal)?;
    Ok(RunDetail { summary, config })
}

/// `rm.json` as the trainer wrote it (its format is `dqrm_shared::rm`'s).
async fn rm(State(lab): State<Arc<Lab>>, ApiPath(name): ApiPath<String>) -> ApiResult<Response> {
    let bytes = blocking(move || read_file(&open_run(&lab, &name)?, RM_FILE)).await?;
    Ok(([(header::CONTENT_TYPE, "application/json")], bytes).into_response())
}

/// The file `name` of a run, or a 404 naming it.
fn read_file(run: &RunDir, name: &str) -> ApiResult<Vec<u8>> {
    let path = run.root.join(name);
    linkless(&run.root, &path)?;
    fs::read(&path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => Failure::not_found(format!("the run has no {name} (yet)")),
        _ => Failure::internal(format!("reading {}: {e}", path.display())),
    })
}

async fn plots(State(lab): State<Arc<Lab>>, ApiPath(name): ApiPath<String>) -> ApiResult<Json<PlotList>> {
    blocking(move || {
        let run = open_run(&lab, &name)?;
        let entries = fs::read_dir(&run.root).map_err(|e| Failure::internal(format!("reading the run: {e}")))?;
        let mut plots: Vec<String> = entries
            .flatten()
            .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".svg") && check_name(n).is_ok())
            .collect();
        plots.sort();
        Ok(Json(PlotList { plots }))
    })
    .await
}

async fn plot(State(lab): State<Arc<Lab>>, ApiPath((run, name)): ApiPath<(String, String)>) -> ApiResult<Response> {
    check_name(&name)?;
    if !name.ends_with(".svg") {
        return Err(Failure::not_found(format!(
            "{name:?} is not a plot; plots are .svg files (GET …/plots lists them)"
        )));
    }
    let bytes = blocking(move || read_file(&open_run(&lab, &run)?, &name)).await?;
    // A plot opened on its own runs no script and loads nothing.
    let headers = [
        (header::CONTENT_TYPE, "image/svg+xml"),
        (header::CONTENT_SECURITY_POLICY, "default-src 'none'; style-src 'unsafe-inline'"),
    ];
    Ok((headers, bytes).into_response())
}
