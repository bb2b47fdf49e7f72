//! Demonstrations: the list, and uploads. An upload is replayed in the
//! world from its seed (`dqrm_shared::demo::record`) and, if it reaches the
//! goal, stored as `<demos>/<id>.jsonl` under its content-addressed id:
//! written to a unique temporary file, fsynced, and linked into place
//! without ever replacing a file, so concurrent uploads cannot overwrite
//! each other and the same upload twice stores one file. Replays are
//! bounded: one per core, a short queue, then `503` with `Retry-After`.

use std::sync::Arc;

use axum::extract::State;
use axum::http::{HeaderMap, StatusCode};
use axum::routing::get;
use axum::{Json, Router};
use dqrm_shared::api::{DemoCreated, DemoUpload, EpisodeFileList, ErrorCode};
use dqrm_shared::demo::{demo_id, record};
use dqrm_shared::episode::to_jsonl;
use dqrm_shared::world::PhysicsConfig;

use super::error::{ApiResult, Failure};
use super::extract::{json_body, TimelyBody};
use super::{blocking, episodes, Lab};
use crate::files::write_new;

pub fn routes() -> Router<Arc<Lab>> {
    Router::new().route("/api/demos", get(list).post(upload))
}

async fn list(State(lab): State<Arc<Lab>>) -> ApiResult<Json<EpisodeFileList>> {
    blocking(move || episodes::list(&lab.demos_dir, Some(&lab.demo_index)).map(Json)).await
}

async fn upload(
    State(lab): State<Arc<Lab>>,
    headers: HeaderMap,
    body: TimelyBody,
) -> ApiResult<(StatusCode, Json<DemoCreated>)> {
    let upload: DemoUpload = json_body(&headers, body)?;
    // Admitted, or refused at once when the queue is full. Once running,
    // the admission and the core are held by the replay itself, so a client
    // that hangs up frees neither before the replay ends (bounded work: at
    // most MAX_DEMO_HORIZON primitives, no frames rendered); one that hangs
    // up while queued frees its place.
    let admitted = Arc::clone(&lab.replays_admitted).try_acquire_owned().map_err(|_| {
        Failure::busy("every core is replaying demonstrations and the queue is full; try again in a moment")
    })?;
    let core = Arc::clone(&lab.replays).acquire_owned().await.map_err(Failure::internal)?;
    blocking(move || {
        let _held = (admitted, core);
        store(&lab, &upload)
    })
    .await
}

fn store(lab: &Lab, upload: &DemoUpload) -> ApiResult<(StatusCode, Json<DemoCreated>)> {
    let episode = record(upload, PhysicsConfig::default())
        .map_err(|e| Failure::new(StatusCode::UNPROCESSABLE_ENTITY, ErrorCode::InvalidDemo, e.to_string()))?;
    let text = to_jsonl([&episode]);
    let id = demo_id(&episode, text.as_bytes());
    let path = lab.demos_dir.join(format!("{id}.jsonl"));
    let created = write_new(&path, text.as_bytes())?;
    if !created && std::fs::read(&path).ok().as_deref() != Some(text.as_bytes()) {
        let detail = format!("a different demonstration is already stored as {id}; it was kept");
        return Err(Failure::new(StatusCode::CONFLICT, ErrorCode::Conflict, detail));
    }
    let status = if created { StatusCode::CREATED } else { StatusCode::OK };
    Ok((status, Json(DemoCreated { id, created, steps: episode.steps.len() })))
}
