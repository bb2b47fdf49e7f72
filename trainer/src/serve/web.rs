//! The built web app at `/` (static files from `--web-dir`), and a page
//! that says how to build it while it is missing.

use std::sync::Arc;

use axum::extract::State;
use axum::http::{StatusCode, Uri};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{any, MethodRouter};
use tower_http::services::ServeDir;

use super::error::Failure;
use super::Lab;

pub fn built(lab: &Lab) -> bool {
    lab.web_dir.join("index.html").is_file()
}

/// Files under the web folder; anything else falls to [`missing`].
pub fn service(lab: Arc<Lab>) -> ServeDir<MethodRouter> {
    ServeDir::new(&lab.web_dir).fallback(any(missing).with_state(lab))
}

async fn missing(State(lab): State<Arc<Lab>>, uri: Uri) -> Response {
    if built(&lab) {
        return Failure::not_found(format!("no file {} in the web app", uri.path())).into_response();
    }
    let page = format!(
        "<!doctype html><meta charset=utf-8><title>DQRM Lab</title>\
         <h1>DQRM Lab: the web app is not built</h1>\
         <p>The server is up (<a href=/api/health>/api/health</a>), but {} has no index.html. \
         Build the app with <code>trunk build --release</code> in <code>web/</code> (it writes \
         <code>web/dist</code>), or point <code>--web-dir</code> at a built copy.</p>",
        html_escape(&lab.web_dir.display().to_string())
    );
    (StatusCode::NOT_FOUND, Html(page)).into_response()
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}
