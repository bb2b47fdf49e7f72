//! Runs: the list, one run's config and RM, its metrics (paged by a line
//! cursor, or streamed as Server-Sent Events) and its plots.

use std::collections::VecDeque;
use std::convert::Infallible;
use std::fs;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use axum::extract::State;
use axum::http::{header, HeaderMap};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use dqrm_shared::api::{
    check_name, MetricsPage, MetricsQuery, PlotList, RunDetail, RunList, RunSummary, MAX_METRICS_PAGE,
};
use futures_util::stream::{self, Stream};

use super::error::{ApiResult, Failure};
use super::extract::{ApiPath, ApiQuery};
use super::{blocking, checkpoints, Lab};
use crate::train::rundir::{RunDir, CONFIG_FILE, METRICS_FILE, RM_FILE};

/// How often a metrics stream looks for new lines.
const STREAM_POLL: Duration = Duration::from_millis(250);

pub fn routes() -> Router<Arc<Lab>> {
    Router::new()
        .route("/api/runs", get(list))
        .route("/api/runs/{run}", get(detail))
        .route("/api/runs/{run}/rm", get(rm))
        .route("/api/runs/{run}/metrics", get(metrics))
        .route("/api/runs/{run}/metrics/stream", get(metrics_stream))
        .route("/api/runs/{run}/plots", get(plots))
        .route("/api/runs/{run}/plots/{name}", get(plot))
}

/// The run folder `name` under the runs folder, or a 400/404.
pub fn open_run(lab: &Lab, name: &str) -> ApiResult<RunDir> {
    let root = lab.runs_dir.join(check_name(name)?);
    RunDir::open(&root).map_err(|_| Failure::not_found(format!("no run named {name:?}")))
}

async fn list(State(lab): State<Arc<Lab>>) -> ApiResult<Json<RunList>> {
    blocking(move || {
        let mut runs = vec![];
        let entries = match fs::read_dir(&lab.runs_dir) {
            Ok(entries) => entries,
            // No runs folder yet: nothing has been trained.
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Json(RunList { runs })),
            Err(e) => return Err(Failure::internal(format!("reading {}: {e}", lab.runs_dir.display()))),
        };
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            // Folders that are not runs (no readable config) are not listed.
            if let Ok(run) = open_run(&lab, &name) {
                if let Ok(summary) = summary(&run, &name) {
                    runs.push(summary);
                }
            }
        }
        runs.sort_by(|a, b| a.name.cmp(&b.name));
        Ok(Json(RunList { runs }))
    })
    .await
}

fn summary(run: &RunDir, name: &str) -> anyhow::Result<RunSummary> {
    let config = run.read_config()?;
    let checkpoints = checkpoints::list_in(run)?;
    let latest = run.latest().ok().flatten().and_then(|p| Some(p.file_name()?.to_string_lossy().into_owned()));
    let latest_batch_steps =
        latest.as_ref().and_then(|l| checkpoints.iter().find(|c| &c.name == l)).map(|c| c.batch_steps);
    Ok(RunSummary {
        name: name.to_string(),
        task: config.task,
        variant: config.variant,
        seed: config.seed,
        resolution: config.resolution(),
        batch_steps_budget: config.batch_steps,
        checkpoints: checkpoints.len(),
        latest_checkpoint: latest,
        latest_batch_steps,
    })
}

async fn detail(State(lab): State<Arc<Lab>>, ApiPath(name): ApiPath<String>) -> ApiResult<Json<RunDetail>> {
    blocking(move || {
        let run = open_run(&lab, &name)?;
        let summary = summary(&run, &name)?;
        let text = read_file(&run.root.join(CONFIG_FILE))?;
        let config = serde_json::from_slice(&text).map_err(|e| Failure::internal(format!("{CONFIG_FILE}: {e}")))?;
        Ok(Json(RunDetail { summary, config }))
    })
    .await
}

/// `rm.json` as the trainer wrote it (its format is `dqrm_shared::rm`'s).
async fn rm(State(lab): State<Arc<Lab>>, ApiPath(name): ApiPath<String>) -> ApiResult<Response> {
    let bytes = blocking(move || read_file(&open_run(&lab, &name)?.root.join(RM_FILE))).await?;
    Ok(([(header::CONTENT_TYPE, "application/json")], bytes).into_response())
}

/// A file of a run, or a 404 naming it.
fn read_file(path: &Path) -> ApiResult<Vec<u8>> {
    fs::read(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => {
            let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            Failure::not_found(format!("the run has no {name} (yet)"))
        }
        _ => Failure::internal(format!("reading {}: {e}", path.display())),
    })
}

async fn metrics(
    State(lab): State<Arc<Lab>>,
    ApiPath(name): ApiPath<String>,
    ApiQuery(query): ApiQuery<MetricsQuery>,
) -> ApiResult<Json<MetricsPage>> {
    blocking(move || {
        let run = open_run(&lab, &name)?;
        let mut tail = MetricsTail::new(run.root.join(METRICS_FILE), query.since);
        let (records, more) = tail.read(MAX_METRICS_PAGE).map_err(|e| Failure::internal(format!("metrics: {e}")))?;
        let records = records.into_iter().map(|(_, r)| r).collect();
        Ok(Json(MetricsPage { records, next: tail.lines.max(query.since), more }))
    })
    .await
}

/// New metric records as they are appended, one event each, with the
/// cursor after it as the event id (a reconnecting `EventSource` sends it
/// back as `Last-Event-ID`, so nothing is missed or repeated).
async fn metrics_stream(
    State(lab): State<Arc<Lab>>,
    ApiPath(name): ApiPath<String>,
    ApiQuery(query): ApiQuery<MetricsQuery>,
    headers: HeaderMap,
) -> ApiResult<Sse<impl Stream<Item = Result<Event, Infallible>>>> {
    let run = open_run(&lab, &name)?;
    let resume = headers.get("last-event-id").and_then(|v| v.to_str().ok()?.parse::<u64>().ok());
    let tail = MetricsTail::new(run.root.join(METRICS_FILE), resume.unwrap_or(query.since));
    let events =
        stream::unfold((tail, VecDeque::<(u64, serde_json::Value)>::new()), |(mut tail, mut pending)| async move {
            loop {
                if let Some((cursor, record)) = pending.pop_front() {
                    let event = Event::default().id(cursor.to_string()).data(record.to_string());
                    return Some((Ok(event), (tail, pending)));
                }
                tokio::time::sleep(STREAM_POLL).await;
                let (back, read) = tokio::task::spawn_blocking(move || {
                    let read = tail.read(MAX_METRICS_PAGE);
                    (tail, read)
                })
                .await
                .ok()?;
                tail = back;
                // A file that cannot be read ends the stream; the client reconnects.
                pending.extend(read.ok()?.0);
            }
        });
    Ok(Sse::new(events).keep_alive(KeepAlive::default()))
}

/// Reads `metrics.jsonl` incrementally: complete lines only (the trainer
/// may be halfway through appending the last one), each counted once.
pub struct MetricsTail {
    path: PathBuf,
    /// Bytes and lines consumed so far.
    offset: u64,
    lines: u64,
    /// Lines up to this cursor are skipped.
    since: u64,
}

impl MetricsTail {
    pub fn new(path: PathBuf, since: u64) -> Self {
        Self { path, offset: 0, lines: 0, since }
    }

    /// Up to `limit` new records, each with the cursor after it, and
    /// whether complete lines were left unread.
    pub fn read(&mut self, limit: usize) -> std::io::Result<(Vec<(u64, serde_json::Value)>, bool)> {
        let mut file = match fs::File::open(&self.path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((vec![], false)),
            Err(e) => return Err(e),
        };
        file.seek(SeekFrom::Start(self.offset))?;
        let mut bytes = vec![];
        file.read_to_end(&mut bytes)?;
        let mut records = vec![];
        for line in bytes.split_inclusive(|b| *b == b'\n').filter(|l| l.ends_with(b"\n")) {
            if records.len() == limit {
                return Ok((records, true));
            }
            self.offset += line.len() as u64;
            self.lines += 1;
            // A complete line that does not parse is skipped, not fatal.
            if let (true, Ok(record)) = (self.lines > self.since, serde_json::from_slice(line)) {
                records.push((self.lines, record));
            }
        }
        Ok((records, false))
    }
}

async fn plots(State(lab): State<Arc<Lab>>, ApiPath(name): ApiPath<String>) -> ApiResult<Json<PlotList>> {
    blocking(move || {
        let run = open_run(&lab, &name)?;
        let entries = fs::read_dir(&run.root).map_err(|e| Failure::internal(format!("reading the run: {e}")))?;
        let mut plots: Vec<String> = entries
            .flatten()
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
    let bytes = blocking(move || read_file(&open_run(&lab, &run)?.root.join(name))).await?;
    // A plot opened on its own runs no script and loads nothing.
    let headers = [
        (header::CONTENT_TYPE, "image/svg+xml"),
        (header::CONTENT_SECURITY_POLICY, "default-src 'none'; style-src 'unsafe-inline'"),
    ];
    Ok((headers, bytes).into_response())
}
