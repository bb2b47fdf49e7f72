//! Error answers never say where the data folders are on this machine: a
//! path under the runs folder is named from inside it (`run/config.json`),
//! one under the demonstrations or web folder as `demos/…` or `web/…`.

use std::path::Path;
use std::sync::Arc;

use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::header;
use axum::middleware::Next;
use axum::response::Response;

use super::Lab;

/// An error body is small; a larger one is passed on as it is.
const MAX_SCRUBBED: usize = 64 * 1024;

/// The `(text, replacement)` pairs, longest first, for each folder given
/// as `(folder, what a path under it starts with instead, the folder's
/// name)`, both as written and as its canonical path.
pub fn replacements(folders: &[(&Path, &str, &str)]) -> Vec<(String, String)> {
    let mut pairs = vec![];
    for (dir, inside, name) in folders {
        let canonical = dir.canonicalize().ok();
        for form in [Some(dir.to_path_buf()), canonical].into_iter().flatten() {
            let text = form.display().to_string();
            let text = text.trim_end_matches('/');
            if text.is_empty() || text == "." {
                continue;
            }
            pairs.push((format!("{text}/"), inside.to_string()));
            pairs.push((text.to_string(), name.to_string()));
        }
    }
    pairs.sort_by_key(|(from, _)| std::cmp::Reverse(from.len()));
    pairs.dedup();
    pairs
}

pub fn scrub_text(text: &str, pairs: &[(String, String)]) -> String {
    pairs.iter().fold(text.to_string(), |text, (from, to)| text.replace(from.as_str(), to))
}

pub async fn scrub(State(lab): State<Arc<Lab>>, request: Request, next: Next) -> Response {
    let response = next.run(request).await;
    let json =
        response.headers().get(header::CONTENT_TYPE).is_some_and(|v| v.as_bytes().starts_with(b"application/json"));
    if response.status().as_u16() < 400 || !json {
        return response;
    }
    let (mut parts, body) = response.into_parts();
    let Ok(bytes) = axum::body::to_bytes(body, MAX_SCRUBBED).await else {
        return Response::from_parts(
            parts,
            Body::from("{\"error\":\"internal\",\"detail\":\"an error too long to send\"}"),
        );
    };
    let text = scrub_text(&String::from_utf8_lossy(&bytes), &lab.hidden_paths);
    parts.headers.remove(header::CONTENT_LENGTH);
    Response::from_parts(parts, Body::from(text))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folders_are_named_from_inside_and_longer_ones_first() {
        let runs = Path::new("/srv/lab/runs");
        let demos = Path::new("/srv/lab/runs/demos");
        let pairs = replacements(&[(runs, "", "the runs folder"), (demos, "demos/", "the demonstrations folder")]);
        let text = "reading /srv/lab/runs/a/config.json and /srv/lab/runs/demos/x.jsonl in /srv/lab/runs";
        assert_eq!(scrub_text(text, &pairs), "reading a/config.json and demos/x.jsonl in the runs folder");
    }
}
