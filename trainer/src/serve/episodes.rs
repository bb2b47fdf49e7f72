//! Episode files: a run's saved evaluation episodes (`episodes/*.jsonl`)
//! and the demonstrations folder, listed and fetched by file stem.

use std::fs;
use std::path::Path;
use std::sync::Arc;

use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::get;
use axum::{Json, Router};
use dqrm_shared::api::{check_name, EpisodeFile, EpisodeFileList, EpisodeFileSummary, ErrorCode};

use super::cache::{FileCache, FileStamp};
use super::error::{ApiResult, Failure};
use super::extract::ApiPath;
use super::runs::open_run;
use super::{blocking, Lab};
use crate::files::{no_links_below, read_episodes};

pub fn routes() -> Router<Arc<Lab>> {
    Router::new()
        .route("/api/runs/{run}/episodes", get(list_run))
        .route("/api/runs/{run}/episodes/{name}", get(get_run))
        .route("/api/demos/{name}", get(get_demo))
}

async fn list_run(State(lab): State<Arc<Lab>>, ApiPath(run): ApiPath<String>) -> ApiResult<Json<EpisodeFileList>> {
    blocking(move || {
        let run = open_run(&lab, &run)?;
        linkless(&run.root, &run.episodes_dir())?;
        list(&run.episodes_dir(), None).map(Json)
    })
    .await
}

async fn get_run(
    State(lab): State<Arc<Lab>>,
    ApiPath((run, name)): ApiPath<(String, String)>,
) -> ApiResult<Json<EpisodeFile>> {
    check_name(&name)?;
    blocking(move || {
        let run = open_run(&lab, &run)?;
        linkless(&run.root, &run.episodes_dir())?;
        read(&run.episodes_dir(), &name).map(Json)
    })
    .await
}

async fn get_demo(State(lab): State<Arc<Lab>>, ApiPath(name): ApiPath<String>) -> ApiResult<Json<EpisodeFile>> {
    blocking(move || read(&lab.demos_dir, &name).map(Json)).await
}

/// `path` under `root`, if no link is on the way (a 404 otherwise).
pub fn linkless(root: &Path, path: &Path) -> ApiResult<()> {
    no_links_below(root, path).map_err(|e| Failure::not_found(e.to_string()))
}

/// The `*.jsonl` files of `dir` that parse, by name, each summarised once
/// per version of the file when a `cache` is given; a missing folder is an
/// empty list, and links are skipped.
pub fn list(dir: &Path, cache: Option<&FileCache<Option<EpisodeFileSummary>>>) -> ApiResult<EpisodeFileList> {
    let entries = match fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(EpisodeFileList { files: vec![] }),
        Err(e) => return Err(Failure::internal(format!("reading {}: {e}", dir.display()))),
    };
    let mut files = vec![];
    for entry in entries.flatten() {
        let file_name = entry.file_name().to_string_lossy().into_owned();
        let Some(name) = file_name.strip_suffix(".jsonl").filter(|n| check_name(n).is_ok()) else { continue };
        let Some(meta) = entry.metadata().ok().filter(|m| m.is_file()) else { continue };
        let path = entry.path();
        let summarise = || -> Result<_, std::convert::Infallible> { Ok(summary(&path, name)) };
        let summary = match cache {
            Some(cache) => cache.get(&path, FileStamp::of(&meta), summarise),
            None => summarise(),
        };
        files.extend(summary.unwrap_or_else(|never| match never {}));
    }
    if let Some(cache) = cache {
        cache.retain(|path| path.is_file());
    }
    files.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(EpisodeFileList { files })
}

/// An episode file's summary, or `None` when it does not parse.
fn summary(path: &Path, name: &str) -> Option<EpisodeFileSummary> {
    let episodes = read_episodes(path).ok()?;
    Some(EpisodeFileSummary {
        name: name.to_string(),
        episodes: episodes.len(),
        successes: episodes.iter().filter(|e| e.success).count(),
        task: episodes.first().map(|e| e.task),
    })
}

/// `dir/<name>.jsonl`, parsed.
pub fn read(dir: &Path, name: &str) -> ApiResult<EpisodeFile> {
    let path = dir.join(format!("{}.jsonl", check_name(name)?));
    linkless(dir, &path)?;
    if !path.is_file() {
        return Err(Failure::not_found(format!("no episode file named {name:?}")));
    }
    let episodes = read_episodes(&path)
        .map_err(|e| Failure::new(StatusCode::INTERNAL_SERVER_ERROR, ErrorCode::Corrupt, format!("{e:#}")))?;
    Ok(EpisodeFile { name: name.to_string(), episodes })
}
