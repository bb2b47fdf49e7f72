//! Checkpoints: the list of a run's, and downloads of a checkpoint's
//! description and weights (the burnpack record the browser loads). A
//! checkpoint folder never changes once published, so both are served with
//! a strong `ETag`, `Cache-Control: immutable` and `304` on `If-None-Match`;
//! weights are checked against the description's length and hash once per
//! version of the file (length, mtime, inode), and never sent if the file
//! changed while it was read.

use std::fs;
use std::io::Read;
use std::sync::Arc;

use axum::extract::State;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use dqrm_shared::api::{check_name, CheckpointList, CheckpointSummary};
use dqrm_shared::net::checkpoint::{weights_hash, CheckpointMeta, META_FILE, WEIGHTS_FILE};

use super::cache::FileStamp;
use super::episodes::linkless;
use super::error::{ApiResult, Failure};
use super::extract::ApiPath;
use super::runs::open_run;
use super::{blocking, Lab};
use crate::rundir::{self, is_checkpoint_name, RunDir};

const IMMUTABLE: &str = "public, max-age=31536000, immutable";
const PRIVATE_IMMUTABLE: &str = "private, max-age=31536000, immutable";

pub fn routes() -> Router<Arc<Lab>> {
    Router::new()
        .route("/api/runs/{run}/checkpoints", get(list))
        .route("/api/runs/{run}/checkpoints/{name}/{file}", get(download))
}

/// The published checkpoints of `run`, by batch steps.
pub fn list_in(run: &RunDir) -> anyhow::Result<Vec<CheckpointSummary>> {
    let summary = |c: rundir::checkpoints::Listed| CheckpointSummary {
        name: c.name,
        batch_steps: c.meta.batch_steps,
        episodes: c.meta.episodes,
        env_steps: c.meta.env_steps,
        weights_len: c.meta.weights_len,
        weights_hash: c.meta.weights_hash,
    };
    Ok(run.list_checkpoints()?.into_iter().map(summary).collect())
}

async fn list(State(lab): State<Arc<Lab>>, ApiPath(name): ApiPath<String>) -> ApiResult<Json<CheckpointList>> {
    blocking(move || {
        let run = open_run(&lab, &name)?;
        Ok(Json(checkpoint_list(&run)?))
    })
    .await
}

/// `GET /api/runs/{run}/checkpoints`' answer for an opened run.
pub fn checkpoint_list(run: &RunDir) -> anyhow::Result<CheckpointList> {
    let checkpoints = list_in(run)?;
    let latest = run.latest_name().ok().flatten();
    Ok(CheckpointList { checkpoints, latest })
}

async fn download(
    State(lab): State<Arc<Lab>>,
    ApiPath((run, name, file)): ApiPath<(String, String, String)>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    check_name(&name)?;
    if !is_checkpoint_name(&name) {
        return Err(Failure::not_found(format!("{name:?} is not a checkpoint name (step-<batch steps>)")));
    }
    if file != META_FILE && file != WEIGHTS_FILE {
        return Err(Failure::not_found(format!("a checkpoint serves {META_FILE} and {WEIGHTS_FILE}, not {file:?}")));
    }
    let if_none_match = headers.get(header::IF_NONE_MATCH).and_then(|v| v.to_str().ok()).map(str::to_string);
    blocking(move || {
        let run_dir = open_run(&lab, &run)?;
        let dir = run_dir.checkpoint(&name).dir;
        linkless(&run_dir.root, &dir.join(META_FILE))?;
        linkless(&run_dir.root, &dir.join(&file))?;
        let meta_bytes = fs::read(dir.join(META_FILE))
            .map_err(|_| Failure::not_found(format!("run {run:?} has no checkpoint {name:?}")))?;
        let meta = std::str::from_utf8(&meta_bytes)
            .ok()
            .and_then(|text| CheckpointMeta::from_json(text).ok())
            .ok_or_else(|| Failure::corrupt(format!("{name}/{META_FILE} is not a valid checkpoint description")))?;
        // The description's tag is the same FNV-1a over its own bytes.
        let (etag, content_type) = match file.as_str() {
            META_FILE => (format!("\"{}\"", weights_hash(&meta_bytes)), "application/json"),
            _ => (format!("\"{}\"", meta.weights_hash), "application/octet-stream"),
        };
        let etag = HeaderValue::from_str(&etag).map_err(Failure::internal)?;
        // Behind the token, no shared cache may keep a copy.
        let cache_control = if lab.reads_need_token { PRIVATE_IMMUTABLE } else { IMMUTABLE };
        let cache = [(header::ETAG, etag.clone()), (header::CACHE_CONTROL, HeaderValue::from_static(cache_control))];
        if if_none_match.as_deref().is_some_and(|v| matches_etag(v, &etag)) {
            return Ok((StatusCode::NOT_MODIFIED, cache).into_response());
        }
        let body = match file.as_str() {
            META_FILE => meta_bytes,
            _ => verified_weights(&lab, &dir, &meta, &name)?,
        };
        Ok((cache, [(header::CONTENT_TYPE, content_type)], body).into_response())
    })
    .await
}

/// The weights, if their length and hash are the description's: hashed
/// once per version of the file, not on every download.
fn verified_weights(lab: &Lab, dir: &std::path::Path, meta: &CheckpointMeta, name: &str) -> ApiResult<Vec<u8>> {
    let path = dir.join(WEIGHTS_FILE);
    let unreadable = |e: std::io::Error| Failure::corrupt(format!("{name}/{WEIGHTS_FILE}: {e}"));
    let mut file = fs::File::open(&path).map_err(unreadable)?;
    let stamp = FileStamp::of(&file.metadata().map_err(unreadable)?);
    let mut bytes = Vec::with_capacity(meta.weights_len.min(1 << 30) as usize);
    file.read_to_end(&mut bytes).map_err(unreadable)?;
    // Changed while it was read: no cached check stands for these bytes.
    if FileStamp::of(&file.metadata().map_err(unreadable)?) != stamp {
        return Err(Failure::corrupt(format!("{name}/{WEIGHTS_FILE} changed while it was read; ask again")));
    }
    // The hash checked is of these very bytes, read from the stamped file.
    let matches = bytes.len() as u64 == meta.weights_len;
    let key = path.join(&meta.weights_hash);
    lab.verified.get(&key, stamp, || {
        if matches && weights_hash(&bytes) == meta.weights_hash {
            Ok(())
        } else {
            Err(Failure::corrupt(format!("{name}/{WEIGHTS_FILE} does not match its description's length and hash")))
        }
    })?;
    if !matches {
        return Err(Failure::corrupt(format!("{name}/{WEIGHTS_FILE} does not have its description's length")));
    }
    Ok(bytes)
}

/// `If-None-Match`: `*` or a list of tags, weak ones compared weakly.
fn matches_etag(header: &str, etag: &HeaderValue) -> bool {
    let ours = etag.to_str().unwrap_or("");
    header.split(',').map(str::trim).any(|tag| tag == "*" || tag.trim_start_matches("W/") == ours)
}
