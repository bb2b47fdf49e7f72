//! Error details never say where the data folders are on this machine: an
//! absolute path under the runs folder is named from inside it
//! (`run/config.json`), one under the demonstrations or web folder as
//! `demos/…` or `web/…`. Only the `detail` of a JSON error is rewritten.

use std::path::Path;
use std::sync::Arc;

use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::header;
use axum::middleware::Next;
use axum::response::Response;

use super::Lab;
use dqrm_shared::api::ApiError;

/// An error body is small; a larger one is passed on as it is.
const MAX_SCRUBBED: usize = 64 * 1024;

/// The `(path, replacement)` pairs, longest first, for each folder given
/// as `(folder, what a path under it starts with instead, the folder's
/// name)`: its absolute form and its canonical one (a relative folder is
/// taken from the current folder), so only absolute paths ever match.
pub fn replacements(folders: &[(&Path, &str, &str)]) -> Vec<(String, String)> {
    let mut pairs = vec![];
    for (dir, inside, name) in folders {
        let forms = [std::path::absolute(dir).ok(), dir.canonicalize().ok()];
        for form in forms.into_iter().flatten() {
            let text = form.display().to_string();
            let text = text.trim_end_matches('/');
            if text.is_empty() {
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

/// Replaces each absolute folder path in `text` in one pass, longest
/// first; a path without its trailing `/` only where it ends (so
/// `/srv/runs2` is not `/srv/runs`). Replacements never start with `/`,
/// so nothing written is matched again.
pub fn scrub_text(text: &str, pairs: &[(String, String)]) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    'scan: while let Some(at) = rest.find('/') {
        out.push_str(&rest[..at]);
        rest = &rest[at..];
        for (from, to) in pairs {
            let ends = |r: &str| {
                let mut chars = r.chars();
                match chars.next() {
                    None => true,
                    // A full stop ends a path unless a name goes on after it.
                    Some('.') => !chars.next().is_some_and(|c| c.is_alphanumeric()),
                    Some(c) => !(c.is_alphanumeric() || "_-~".contains(c)),
                }
            };
            if rest.starts_with(from.as_str()) && (from.ends_with('/') || ends(&rest[from.len()..])) {
                out.push_str(to);
                rest = &rest[from.len()..];
                continue 'scan;
            }
        }
        out.push('/');
        rest = &rest[1..];
    }
    out.push_str(rest);
    out
}

/// Scrubs the `detail` of a JSON error answer; anything else passes as it is.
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
    let Ok(mut error) = serde_json::from_slice::<ApiError>(&bytes) else {
        return Response::from_parts(parts, Body::from(bytes));
    };
    error.detail = scrub_text(&error.detail, &lab.hidden_paths);
    parts.headers.remove(header::CONTENT_LENGTH);
    Response::from_parts(parts, Body::from(serde_json::to_vec(&error).unwrap_or_default()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folders_are_named_from_inside_and_only_absolute_paths_match() {
        let runs = Path::new("/srv/lab/runs");
        let demos = Path::new("/srv/lab/runs/demos");
        let pairs = replacements(&[(runs, "", "the runs folder"), (demos, "demos/", "the demonstrations folder")]);
        let text = "reading /srv/lab/runs/a/config.json and /srv/lab/runs/demos/x.jsonl in /srv/lab/runs.";
        assert_eq!(scrub_text(text, &pairs), "reading a/config.json and demos/x.jsonl in the runs folder.");
        // Regression: relative names replaced words: "/api/runs" became
        // "/api/the runs folder", and "timeout" lost its "out".
        let relative = replacements(&[(Path::new("runs"), "", "the runs folder"), (Path::new("out"), "", "x")]);
        for text in ["no API route /api/runs/a/zzz", "PUT is not allowed on /api/demos", "timeout", "/srv/lab/runs2/a"]
        {
            assert_eq!(scrub_text(text, &relative), text);
            assert_eq!(scrub_text(text, &pairs), text);
        }
    }
}
