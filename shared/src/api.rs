//! The lab server's HTTP API, owned here: every request and response body,
//! the error shape and the name rule, shared by `trainer serve` and the
//! browser so the two cannot drift. Plain serde types; each documents its
//! route. Responses are JSON, except checkpoint weights (`model.bpk`),
//! plots (SVG) and the RM (`rm.json`, the format of [`crate::rm`]).

use serde::{Deserialize, Serialize};

use crate::action::Action;
use crate::camera::Resolution;
use crate::env::{PlaceAnchor, PAPER_HORIZON};
use crate::episode::Episode;
use crate::metrics::MetricRecord;
use crate::rm::RewardScheme;
use crate::task::TaskKind;

/// Bumped when a route or body changes incompatibly. 2: reads beyond
/// loopback need the token, `Health.reads_need_token`, the `busy` and
/// `timeout` error codes (a client of version 1 refuses the new health
/// body, whose fields it denies).
pub const API_VERSION: u32 = 2;
/// The largest request body the server reads (a demonstration is a few
/// hundred bytes; this leaves room and bounds memory).
pub const MAX_BODY_BYTES: usize = 1 << 20;
/// The longest run, checkpoint, episode or demonstration name.
pub const MAX_NAME_LEN: usize = 128;
/// The most metric records one `GET …/metrics` answer holds; `more` says
/// whether to ask again from `next`.
pub const MAX_METRICS_PAGE: usize = 10_000;

/// `GET /api/health`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Health {
    /// Always `"ok"`.
    pub status: String,
    /// The trainer's version.
    pub version: String,
    pub api_version: u32,
    /// Whether the built web app is being served at `/`.
    pub web_app: bool,
    /// Whether `POST` requests need `Authorization: Bearer <token>`.
    pub writes_need_token: bool,
    /// Whether every `/api` request but this one needs the token too (a
    /// server reachable beyond loopback, without `--public-read`). A page
    /// sends it as that header, or as `?access_token=` where it cannot set
    /// headers (an `EventSource`).
    #[serde(default)]
    pub reads_need_token: bool,
}

/// What went wrong, machine-readably; `detail` says it to a person.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    /// A run, checkpoint, episode or demonstration name breaks [`check_name`].
    BadName,
    /// A path or query parameter of the wrong type.
    BadRequest,
    /// The body is not JSON (malformed or truncated).
    BadJson,
    /// The body is JSON but not the expected shape (types, unknown fields,
    /// unknown task).
    InvalidRequest,
    /// The body is not sent as `application/json`.
    UnsupportedMediaType,
    /// The body exceeds [`MAX_BODY_BYTES`].
    TooLarge,
    /// A request without the server's token where it needs one.
    Unauthorized,
    /// A `Host` the server does not answer to (DNS rebinding guard).
    ForbiddenHost,
    NotFound,
    MethodNotAllowed,
    /// A demonstration that does not replay to the goal.
    InvalidDemo,
    /// A stored file does not match its description (a checkpoint's hash).
    Corrupt,
    /// A name collision between different contents.
    Conflict,
    /// The client took longer than the server waits to send its request.
    Timeout,
    /// The server is at its limit for this kind of work (replays, event
    /// streams): try again after the `Retry-After` seconds.
    Busy,
    Internal,
}

/// The query parameter that carries the token where a page cannot send an
/// `Authorization` header (an `EventSource`).
pub const ACCESS_TOKEN_PARAM: &str = "access_token";

/// Every error response: `{ "error": code, "detail": text }`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ApiError {
    pub error: ErrorCode,
    pub detail: String,
}

/// One run, as listed by `GET /api/runs`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSummary {
    /// The run's folder name, `<task>__<variant>__s<seed>__<UTC time>` (a
    /// sweep's cell: `c<index>__<task>__<variant>__s<seed>…`).
    pub name: String,
    pub task: TaskKind,
    pub variant: RewardScheme,
    pub seed: u64,
    pub resolution: Resolution,
    /// The training budget in batch updates.
    pub batch_steps_budget: u64,
    pub checkpoints: usize,
    /// The checkpoint `latest` names, and its batch steps.
    pub latest_checkpoint: Option<String>,
    pub latest_batch_steps: Option<u64>,
    /// The recipe the run started from, `NAME vVERSION` (absent for runs
    /// from before recipes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recipe: Option<String>,
}

/// `GET /api/runs`, by name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunList {
    pub runs: Vec<RunSummary>,
    /// Run folders the server found but cannot read (a config of a newer
    /// trainer, a corrupt file), each with the reason.
    #[serde(default)]
    pub unreadable: Vec<UnreadableRun>,
}

/// A run folder that is listed but cannot be opened.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnreadableRun {
    pub name: String,
    pub error: String,
}

/// `GET /api/runs/{run}`: the summary and the run's `config.json` as
/// written by the trainer (every hyper-parameter).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunDetail {
    pub summary: RunSummary,
    pub config: serde_json::Value,
}

/// The query of `GET /api/runs/{run}/metrics` and `…/metrics/stream`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricsQuery {
    /// Skip the first `since` records (a previous answer's `next`).
    #[serde(default)]
    pub since: u64,
}

/// `GET /api/runs/{run}/metrics?since=N`: the records after the first `N`
/// lines of `metrics.jsonl` (the format of [`crate::metrics`]). The stream
/// sends the same records one per Server-Sent Event, with the cursor after
/// it as its id.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricsPage {
    pub records: Vec<MetricRecord>,
    /// The cursor to ask from next time.
    pub next: u64,
    /// More records are already there (the page was full).
    pub more: bool,
}

/// `GET /api/runs/{run}/plots`: file names of the run's SVG plots.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlotList {
    pub plots: Vec<String>,
}

/// One checkpoint of a run; its files are at
/// `GET /api/runs/{run}/checkpoints/{name}/checkpoint.json` and `…/model.bpk`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointSummary {
    /// `step-<batch steps>`.
    pub name: String,
    pub batch_steps: u64,
    pub episodes: u64,
    pub env_steps: u64,
    pub weights_len: u64,
    /// Also the weights' `ETag`.
    pub weights_hash: String,
}

/// `GET /api/runs/{run}/checkpoints`, by batch steps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointList {
    pub checkpoints: Vec<CheckpointSummary>,
    pub latest: Option<String>,
}

/// An episode file (a run's evaluation episodes, or a demonstration file).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeFileSummary {
    /// The file name without `.jsonl`; the id in URLs.
    pub name: String,
    pub episodes: usize,
    pub successes: usize,
    /// The task of the first episode (empty files have none).
    pub task: Option<TaskKind>,
}

/// `GET /api/runs/{run}/episodes` and `GET /api/demos`, by name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeFileList {
    pub files: Vec<EpisodeFileSummary>,
}

/// `GET /api/runs/{run}/episodes/{name}` and `GET /api/demos/{name}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeFile {
    pub name: String,
    pub episodes: Vec<Episode>,
}

/// The names in a run folder ([`crate::run_files`], their one owner).
pub use crate::run_files;

/// The folder of the web app (`dist/`) that holds the shipped runs, copied
/// there by trunk from `static/runs/`, so the page explores them with no
/// lab server behind it.
pub const SHIPPED_DIR: &str = "shipped";
/// The shipped runs' index in that folder (and in `static/runs/`).
pub const SHIPPED_INDEX: &str = "index.json";
/// The `format` field of [`ShippedRuns`].
pub const SHIPPED_FORMAT: &str = "dqrm-shipped-runs";
pub const SHIPPED_VERSION: u32 = 1;

/// `static/runs/index.json`: what the lab server would answer about the
/// shipped runs (`trainer index` writes it from the same code), for a page
/// with no server. Every other answer is a file of the run folders.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShippedRuns {
    pub format: String,
    pub version: u32,
    /// Per run, by name.
    pub runs: Vec<ShippedRun>,
}

/// One shipped run's answers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShippedRun {
    /// `GET /api/runs/{run}`.
    pub detail: RunDetail,
    /// `GET /api/runs/{run}/checkpoints`.
    pub checkpoints: CheckpointList,
    /// `GET /api/runs/{run}/episodes`.
    pub episodes: EpisodeFileList,
}

impl ShippedRuns {
    /// The index as the page reads it: the format and a version it knows.
    pub fn from_json(text: &str) -> Result<Self, String> {
        let index: Self = serde_json::from_str(text).map_err(|e| format!("the shipped runs' index: {e}"))?;
        if index.format != SHIPPED_FORMAT || index.version > SHIPPED_VERSION {
            return Err(format!("the shipped runs' index is {} version {}", index.format, index.version));
        }
        Ok(index)
    }

    /// `GET /api/runs`: every shipped run reads (the index refuses others).
    pub fn list(&self) -> RunList {
        RunList { runs: self.runs.iter().map(|r| r.detail.summary.clone()).collect(), unreadable: vec![] }
    }

    pub fn run(&self, name: &str) -> Option<&ShippedRun> {
        self.runs.iter().find(|r| r.detail.summary.name == name)
    }

    /// The path of a run's file under the page's folder, e.g.
    /// `shipped/<run>/metrics.jsonl` (relative, so it works wherever the
    /// page is served).
    pub fn path(run: &str, file: &str) -> String {
        format!("{SHIPPED_DIR}/{run}/{file}")
    }
}

/// `POST /api/demos`: a demonstration authored by a person, as the actions
/// taken from a seed's scene. The server replays it, records the features
/// itself and stores it if it reaches the goal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemoUpload {
    pub task: TaskKind,
    /// A training seed (test seeds stay held out).
    pub seed: u64,
    /// The camera resolution the actions' pixels refer to; a run trains on
    /// demonstrations at its own resolution only.
    pub resolution: Resolution,
    #[serde(default = "paper_horizon")]
    pub horizon: u32,
    /// The place primitive of the scene (absent: the paper's cup).
    #[serde(default, skip_serializing_if = "PlaceAnchor::is_cup")]
    pub place: PlaceAnchor,
    pub actions: Vec<Action>,
}

fn paper_horizon() -> u32 {
    PAPER_HORIZON
}

/// The answer to `POST /api/demos`: 201 when stored, 200 when the same
/// demonstration was already there (uploads are idempotent).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemoCreated {
    /// The id under `GET /api/demos/{id}`; the file is `<id>.jsonl` in the
    /// server's demonstrations folder.
    pub id: String,
    pub created: bool,
    pub steps: usize,
}

/// Why a name cannot be used in a URL or as a file name.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum NameError {
    #[error("the name is empty")]
    Empty,
    #[error("the name is {0} bytes long; at most {MAX_NAME_LEN} are allowed")]
    TooLong(usize),
    #[error("the name {0:?} starts with '.'; hidden and relative names are not allowed")]
    LeadingDot(String),
    #[error("the name {name:?} contains {found:?}; only letters, digits, '.', '_' and '-' are allowed")]
    BadChar { name: String, found: char },
}

/// The one rule for names of runs, checkpoints, episode files and
/// demonstrations: `[A-Za-z0-9._-]`, not starting with `.`, at most
/// [`MAX_NAME_LEN`] bytes. Such a name cannot leave a folder it is joined to
/// (no separators, no `..`, not absolute).
pub fn check_name(name: &str) -> Result<&str, NameError> {
    if name.is_empty() {
        return Err(NameError::Empty);
    }
    if name.len() > MAX_NAME_LEN {
        return Err(NameError::TooLong(name.len()));
    }
    if let Some(found) = name.chars().find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))) {
        return Err(NameError::BadChar { name: name.to_string(), found });
    }
    if name.starts_with('.') {
        return Err(NameError::LeadingDot(name.to_string()));
    }
    Ok(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_that_could_leave_a_folder_are_rejected() {
        for ok in ["stack__dqrm__0__20250101-000000", "step-12", "eval-step-3", "kitting-7-00ff00ff00ff00ff", "a.b"] {
            assert_eq!(check_name(ok), Ok(ok));
        }
        assert_eq!(check_name(""), Err(NameError::Empty));
        assert!(matches!(check_name(".."), Err(NameError::LeadingDot(_))));
        assert!(matches!(check_name(".hidden"), Err(NameError::LeadingDot(_))));
        for (bad, c) in [("../etc", '/'), ("/etc", '/'), ("a\\b", '\\'), ("a b", ' '), ("é", 'é'), ("a\0", '\0')] {
            assert_eq!(check_name(bad), Err(NameError::BadChar { name: bad.to_string(), found: c }));
        }
        assert_eq!(check_name(&"a".repeat(MAX_NAME_LEN + 1)), Err(NameError::TooLong(MAX_NAME_LEN + 1)));
    }

    #[test]
    fn upload_rejects_unknown_fields_and_defaults_the_horizon() {
        let json = r#"{"task":"stack","seed":3,"resolution":{"width":64,"height":32},"actions":[]}"#;
        let upload: DemoUpload = serde_json::from_str(json).expect("a valid upload");
        assert_eq!(upload.horizon, PAPER_HORIZON);
        let extra = json.replace("\"seed\"", "\"colour\":1,\"seed\"");
        let err = serde_json::from_str::<DemoUpload>(&extra).expect_err("unknown field");
        assert!(err.to_string().contains("unknown field `colour`"), "{err}");
    }

    #[test]
    fn error_codes_are_snake_case_in_json() {
        let e = ApiError { error: ErrorCode::InvalidDemo, detail: "x".into() };
        assert_eq!(serde_json::to_string(&e).expect("serialises"), r#"{"error":"invalid_demo","detail":"x"}"#);
    }
}
