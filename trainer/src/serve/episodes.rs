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

use super::error::{ApiResult, Failure};
use super::extract::ApiPath;
use super::runs::open_run;
use super::{blocking, Lab};
use crate::files::read_episodes;

pub fn routes() -> Router<Arc<Lab>> {
    Router::new()
        .route("/api/runs/{run}/episodes", get(list_run))
        .route("/api/runs/{run}/episodes/{name}", get(get_run))
        .route("/api/demos/{name}", get(get_demo))
}

async fn list_run(State(lab): State<Arc<Lab>>, ApiPath(run): ApiPath<String>) -> ApiResult<Json<EpisodeFileList>> {
    blocking(move || list(&open_run(&lab, &run)?.episodes_dir()).map(Json)).await
}

async fn get_run(
    State(lab): State<Arc<Lab>>,
    ApiPath((run, name)): ApiPath<(String, String)>,
) -> ApiResult<Json<EpisodeFile>> {
    check_name(&name)?;
    blocking(move || read(&open_run(&lab, &run)?.episodes_dir(), &name).map(Json)).await
}

async fn get_demo(State(lab): State<Arc<Lab>>, ApiPath(name): ApiPath<String>) -> ApiResult<Json<EpisodeFile>> {
    blocking(move || read(&lab.demos_dir, &name).map(Json)).await
}

/// The `*.jsonl` files of `dir` that parse, by name; a missing folder is
/// an empty list.
pub fn list(dir: &Path) -> ApiResult<EpisodeFileList> {
    let entries = match fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(EpisodeFileList { files: vec![] }),
        Err(e) => return Err(Failure::internal(format!("reading {}: {e}", dir.display()))),
    };
    let mut files = vec![];
    for entry in entries.flatten() {
        let file_name = entry.file_name().to_string_lossy().into_owned();
        let Some(name) = file_name.strip_suffix(".jsonl").filter(|n| check_name(n).is_ok()) else { continue };
        if let Ok(episodes) = read_episodes(&entry.path()) {
            files.push(EpisodeFileSummary {
                name: name.to_string(),
                episodes: episodes.len(),
                successes: episodes.iter().filter(|e| e.success).count(),
                task: episodes.first().map(|e| e.task),
            });
        }
    }
    files.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(EpisodeFileList { files })
}

/// `dir/<name>.jsonl`, parsed.
pub fn read(dir: &Path, name: &str) -> ApiResult<EpisodeFile> {
    let path = dir.join(format!("{}.jsonl", check_name(name)?));
    if !path.is_file() {
        return Err(Failure::not_found(format!("no episode file named {name:?}")));
    }
    let episodes = read_episodes(&path)
        .map_err(|e| Failure::new(StatusCode::INTERNAL_SERVER_ERROR, ErrorCode::Corrupt, format!("{e:#}")))?;
    Ok(EpisodeFile { name: name.to_string(), episodes })
}
