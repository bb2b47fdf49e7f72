//! `trainer serve`: the lab server. An axum app over the runs and
//! demonstrations folders (the API of `dqrm_shared::api` under `/api`) that
//! also serves the built web app at `/`. `trainer train --serve` runs the
//! same server on a background thread while it trains.

mod cache;
mod checkpoints;
mod demos;
mod episodes;
mod error;
mod extract;
mod guard;
mod limits;
mod metrics;
mod runs;
mod scrub;
pub mod shipped;
mod stall;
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
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use tokio::sync::Semaphore;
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
    /// Secret that requests must send as `Authorization: Bearer <token>`:
    /// writes (uploads) always, and reads too on an address beyond
    /// loopback (open the lab once as `http://HOST:PORT/?token=<token>`).
    #[arg(long)]
    pub token: Option<String>,
    /// Beyond loopback, let anyone read runs, checkpoints, metrics and
    /// demonstrations without the token (writes still need it).
    #[arg(long)]
    pub public_read: bool,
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
    /// Reads need the token too (beyond loopback, without --public-read).
    pub reads_need_token: bool,
    /// Demonstration replays are physics on the CPU: at most one runs per
    /// core, and at most [`limits::REPLAY_QUEUE`] more wait.
    pub replays: Arc<Semaphore>,
    pub replays_admitted: Arc<Semaphore>,
    /// Open metric streams, at most [`limits::MAX_STREAMS`].
    pub streams: Arc<Semaphore>,
    /// Checkpoint weights already checked against their description.
    pub verified: cache::FileCache<()>,
    /// The data folders as error answers must not show them ([`scrub`]).
    pub hidden_paths: Vec<(String, String)>,
    /// The summaries of stored demonstrations, by file.
    pub demo_index: cache::FileCache<Option<dqrm_shared::api::EpisodeFileSummary>>,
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
            Some(t) if !t.bytes().all(|b| b.is_ascii_graphic()) => {
                bail!("--token must be visible ASCII without spaces (it travels in an HTTP header)")
            }
            _ => {}
        }
        if options.public_read && options.token.is_none() {
            bail!("--public-read opens reads that a token would protect: it needs --token, which writes keep needing");
        }
        let listener = std::net::TcpListener::bind(addr).with_context(|| format!("binding {addr}"))?;
        listener.set_nonblocking(true)?;
        let addr = listener.local_addr()?;
        let cores = std::thread::available_parallelism().map_or(1, usize::from);
        let hidden_paths = scrub::replacements(&[
            (&runs_dir, "", "the runs folder"),
            (&options.demos_dir, "demos/", "the demonstrations folder"),
            (&options.web_dir, "web/", "the web app folder"),
        ]);
        let lab = Arc::new(Lab {
            runs_dir,
            demos_dir: options.demos_dir.clone(),
            web_dir: options.web_dir.clone(),
            token: options.token.clone(),
            loopback_only: loopback,
            reads_need_token: options.token.is_some() && !loopback && !options.public_read,
            replays: Arc::new(Semaphore::new(cores)),
            replays_admitted: Arc::new(Semaphore::new(cores + limits::REPLAY_QUEUE)),
            streams: Arc::new(Semaphore::new(limits::MAX_STREAMS)),
            hidden_paths,
            verified: cache::FileCache::default(),
            demo_index: cache::FileCache::default(),
        });
        announce(&lab, addr);
        Ok(Self { listener, app: router(lab) })
    }

    /// Serves until the process ends.
    pub fn serve(self) -> Result<()> {
        let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
        runtime.block_on(accept(self.listener, self.app))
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

/// The accept loop: at most [`limits::MAX_CONNECTIONS`] connections, each
/// given [`limits::CLIENT_TIMEOUT`] for its headers (and between requests)
/// and [`limits::WRITE_STALL`] for a write that cannot go on; a body has
/// `CLIENT_TIMEOUT` again (`extract::TimelyBody`).
async fn accept(listener: std::net::TcpListener, app: Router) -> Result<()> {
    let listener = tokio::net::TcpListener::from_std(listener)?;
    let connections = Arc::new(Semaphore::new(limits::MAX_CONNECTIONS));
    loop {
        let permit = Arc::clone(&connections).acquire_owned().await?;
        let stream = match listener.accept().await {
            Ok((stream, _)) => stream,
            Err(e) => {
                // Out of file descriptors and the like: wait, then go on.
                eprintln!("lab server: accepting a connection failed ({e}); retrying");
                tokio::time::sleep(std::time::Duration::from_millis(100)).await;
                continue;
            }
        };
        let service = app.clone();
        tokio::spawn(async move {
            let _permit = permit;
            let connection = hyper::server::conn::http1::Builder::new()
                .timer(TokioTimer::new())
                .header_read_timeout(limits::CLIENT_TIMEOUT)
                .serve_connection(
                    TokioIo::new(stall::StallLimit::new(stream, limits::WRITE_STALL)),
                    TowerToHyperService::new(service),
                );
            // A client that hangs up or times out is no error of the server's.
            let _ = connection.await;
        });
    }
}

fn announce(lab: &Lab, addr: SocketAddr) {
    // Tests and scripts read the real port from this line.
    println!("listening on http://{addr}");
    if lab.reads_need_token {
        eprintln!("lab server: every request needs the token; open the lab as http://{addr}/?token=<token>");
    }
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
        .layer(axum::middleware::from_fn_with_state(lab.clone(), scrub::scrub))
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
        reads_need_token: lab.reads_need_token,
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
