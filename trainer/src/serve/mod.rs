//! `trainer serve`: the lab server. An axum app over the runs and
//! demonstrations folders (the API of `dqrm_shared::api` under `/api`) that
//! also serves the built web app at `/`. `trainer train --serve` runs the
//! same server on a background thread while it trains.

mod checkpoints;
mod demos;
mod episodes;
mod error;
mod extract;
mod guard;
mod metrics;
mod runs;
mod web;

use std::net::{SocketAddr, ToSocketAddrs};
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use axum::extract::{DefaultBodyLimit, State};
use axum::http::{header, HeaderValue, StatusCode, Uri};
use axum::response::{IntoResponse, Response};
use axum::routing::{any, get};
use axum::{Json, Router};
use dqrm_shared::api::{ErrorCode, Health, API_VERSION, MAX_BODY_BYTES};
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::set_header::SetResponseHeaderLayer;

use error::Failure;

/// Where the server listens and what it serves besides the runs.
#[derive(clap::Args, Clone, Debug)]
pub struct Options {
    /// Address to listen on (port 0: any free port). Beyond loopback, e.g.
    /// 0.0.0.0:8080, --token is required.
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub bind: String,
    /// Secret that write requests (uploads) must send as
    /// `Authorization: Bearer <token>`.
    #[arg(long)]
    pub token: Option<String>,
    /// The built web app, served at `/` (trunk builds it into web/dist).
    #[arg(long, default_value = "web/dist")]
    pub web_dir: PathBuf,
    /// Demonstrations folder: uploads are stored here, one .jsonl file
    /// each, for `trainer train --demos-from <folder>`.
    #[arg(long, default_value = "demos")]
    pub demos_dir: PathBuf,
}

/// What every handler reads.
pub struct Lab {
    pub runs_dir: PathBuf,
    pub demos_dir: PathBuf,
    pub web_dir: PathBuf,
    pub token: Option<String>,
    /// Answer only to loopback `Host` names (bound to loopback).
    pub loopback_only: bool,
    /// Demonstration replays are physics on the CPU: at most one per core.
    pub replays: tokio::sync::Semaphore,
}

/// A bound, not yet serving, server.
pub struct Server {
    listener: std::net::TcpListener,
    app: Router,
}

impl Server {
    /// Binds `options.bind`, refusing an address beyond loopback without a
    /// token, and prints `listening on http://<address>` (the real port).
    pub fn bind(runs_dir: PathBuf, options: &Options) -> Result<Self> {
        let addr = options
            .bind
            .to_socket_addrs()
            .with_context(|| format!("--bind {:?} is not an address (use e.g. 127.0.0.1:8080)", options.bind))?
            .next()
            .with_context(|| format!("--bind {:?} resolves to no address", options.bind))?;
        let loopback = addr.ip().is_loopback();
        match options.token.as_deref() {
            None if !loopback => bail!(
                "--bind {addr} is reachable beyond this machine: add --token <secret> so that only holders of the \
                 token can upload, or bind 127.0.0.1"
            ),
            Some("") => bail!("--token must not be empty"),
            _ => {}
        }
        let listener = std::net::TcpListener::bind(addr).with_context(|| format!("binding {addr}"))?;
        listener.set_nonblocking(true)?;
        let addr = listener.local_addr()?;
        let cores = std::thread::available_parallelism().map_or(1, usize::from);
        let lab = Arc::new(Lab {
            runs_dir,
            demos_dir: options.demos_dir.clone(),
            web_dir: options.web_dir.clone(),
            token: options.token.clone(),
            loopback_only: loopback,
            replays: tokio::sync::Semaphore::new(cores),
        });
        announce(&lab, addr);
        Ok(Self { listener, app: router(lab) })
    }

    /// Serves until the process ends.
    pub fn serve(self) -> Result<()> {
        let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
        runtime.block_on(async {
            let listener = tokio::net::TcpListener::from_std(self.listener)?;
            axum::serve(listener, self.app).await
        })?;
        Ok(())
    }

    /// Serves on a thread of its own (for `trainer train --serve`).
    pub fn spawn(self) -> Result<std::thread::JoinHandle<()>> {
        let handle = std::thread::Builder::new().name("lab-server".into()).spawn(move || {
            if let Err(e) = self.serve() {
                eprintln!("the lab server stopped: {e:#}");
            }
        })?;
        Ok(handle)
    }
}

fn announce(lab: &Lab, addr: SocketAddr) {
    // Tests and scripts read the real port from this line.
    println!("listening on http://{addr}");
    eprintln!("lab server: runs from {}, demonstrations in {}", lab.runs_dir.display(), lab.demos_dir.display());
    if !web::built(lab) {
        eprintln!("lab server: no web app in {} yet, so / explains how to build it", lab.web_dir.display());
    }
}

fn router(lab: Arc<Lab>) -> Router {
    Router::new()
        .route("/api/health", get(health))
        .merge(runs::routes())
        .merge(metrics::routes())
        .merge(checkpoints::routes())
        .merge(episodes::routes())
        .merge(demos::routes())
        .route("/api", any(api_not_found))
        .route("/api/{*rest}", any(api_not_found))
        .method_not_allowed_fallback(method_not_allowed)
        .fallback_service(web::service(lab.clone()))
        .layer(DefaultBodyLimit::max(MAX_BODY_BYTES))
        .layer(axum::middleware::from_fn_with_state(lab.clone(), guard::guard))
        .layer(SetResponseHeaderLayer::if_not_present(
            header::X_CONTENT_TYPE_OPTIONS,
            HeaderValue::from_static("nosniff"),
        ))
        .layer(CatchPanicLayer::custom(|_| Failure::internal("the server hit a bug on this request").into_response()))
        .with_state(lab)
}

async fn health(State(lab): State<Arc<Lab>>) -> Json<Health> {
    Json(Health {
        status: "ok".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        api_version: API_VERSION,
        web_app: web::built(&lab),
        writes_need_token: lab.token.is_some(),
    })
}

async fn api_not_found(uri: Uri) -> Failure {
    Failure::not_found(format!("no API route {}; GET /api/health answers when the server is up", uri.path()))
}

async fn method_not_allowed(uri: Uri, method: axum::http::Method) -> Response {
    let detail = format!("{method} is not allowed on {}", uri.path());
    Failure::new(StatusCode::METHOD_NOT_ALLOWED, ErrorCode::MethodNotAllowed, detail).into_response()
}

/// Runs blocking work (files, physics) off the async threads.
async fn blocking<T: Send + 'static>(
    work: impl FnOnce() -> error::ApiResult<T> + Send + 'static,
) -> error::ApiResult<T> {
    tokio::task::spawn_blocking(work).await.map_err(|e| Failure::internal(format!("a worker failed: {e}")))?
}
