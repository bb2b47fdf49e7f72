//! Checks every request passes before any handler runs: the `Host` (a
//! loopback server answers only to loopback names, so a web page that
//! rebinds its DNS name to 127.0.0.1 cannot read or write the lab; a
//! request without a `Host` is refused too), the declared body size, and
//! the token: on writes always, and on every `/api` read but the health
//! check when the server is reachable beyond loopback without
//! `--public-read`. A page that cannot set headers (an `EventSource`) may
//! send the token as `?access_token=`, which is taken off the query here.

use std::sync::Arc;

use axum::extract::{Request, State};
use axum::http::{header, HeaderMap, Method, StatusCode, Uri};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use dqrm_shared::api::{ErrorCode, ACCESS_TOKEN_PARAM, MAX_BODY_BYTES};

use super::error::Failure;
use super::Lab;

pub async fn guard(State(lab): State<Arc<Lab>>, mut request: Request, next: Next) -> Response {
    let query_token = take_query_token(request.uri_mut());
    match check(&lab, request.method(), request.uri(), request.headers(), query_token.as_deref()) {
        Ok(()) => next.run(request).await,
        Err(failure) => failure.into_response(),
    }
}

fn check(lab: &Lab, method: &Method, uri: &Uri, headers: &HeaderMap, query_token: Option<&str>) -> Result<(), Failure> {
    if lab.loopback_only {
        let host = headers.get(header::HOST).map(|h| h.to_str().unwrap_or("(not text)"));
        match host {
            None => {
                let detail = "a request needs a Host header (HTTP/1.1)";
                return Err(Failure::new(StatusCode::BAD_REQUEST, ErrorCode::ForbiddenHost, detail));
            }
            Some(host) if !is_loopback_host(host) => {
                let detail = format!("this server answers to localhost only, not to Host {host:?}");
                return Err(Failure::new(StatusCode::FORBIDDEN, ErrorCode::ForbiddenHost, detail));
            }
            Some(_) => {}
        }
    }
    // Refuse a declared oversize body before reading it; a chunked one is
    // cut off by the body limit as it is read.
    let declared = headers.get(header::CONTENT_LENGTH).and_then(|v| v.to_str().ok()?.parse::<u64>().ok());
    if declared.is_some_and(|n| n > MAX_BODY_BYTES as u64) {
        return Err(Failure::too_large());
    }
    let Some(token) = &lab.token else { return Ok(()) };
    let writes = !matches!(*method, Method::GET | Method::HEAD | Method::OPTIONS);
    let api = uri.path() == "/api" || uri.path().starts_with("/api/");
    let protected = writes || (lab.reads_need_token && api && uri.path() != "/api/health");
    if !protected {
        return Ok(());
    }
    let bearer = headers.get(header::AUTHORIZATION).and_then(|v| {
        let value = v.to_str().ok()?;
        // The scheme's name is case-insensitive (RFC 9110).
        value.get(..7).filter(|s| s.eq_ignore_ascii_case("bearer ")).map(|_| &value[7..])
    });
    // The query form is for reads only: a write always sends the header.
    let sent = bearer.map(str::trim).or(query_token.filter(|_| !writes));
    if !sent.is_some_and(|s| same_secret(s.as_bytes(), token.as_bytes())) {
        let detail = if writes {
            "writes need the server's token: send Authorization: Bearer <token> (see --token)"
        } else {
            "this server is reachable beyond loopback, so reads need its token too: open the lab as \
             /?token=<token>, or send Authorization: Bearer <token> (see --token and --public-read)"
        };
        return Err(Failure::new(StatusCode::UNAUTHORIZED, ErrorCode::Unauthorized, detail));
    }
    Ok(())
}

/// Removes `access_token=…` from the query (so no handler sees it and no
/// log keeps it) and returns its value, percent-decoded.
fn take_query_token(uri: &mut Uri) -> Option<String> {
    let query = uri.query()?;
    let prefix = format!("{ACCESS_TOKEN_PARAM}=");
    let (mut token, mut kept) = (None, vec![]);
    for pair in query.split('&') {
        match pair.strip_prefix(&prefix) {
            Some(value) => token = Some(percent_decode(value)),
            None => kept.push(pair),
        }
    }
    token.as_ref()?;
    let path = uri.path();
    let rebuilt = if kept.is_empty() { path.to_string() } else { format!("{path}?{}", kept.join("&")) };
    let mut parts = uri.clone().into_parts();
    parts.path_and_query = rebuilt.parse().ok();
    if let Ok(new) = Uri::from_parts(parts) {
        *uri = new;
    }
    token
}

fn percent_decode(s: &str) -> String {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = |b: u8| (b as char).to_digit(16);
        match (bytes[i], bytes.get(i + 1).copied().and_then(hex), bytes.get(i + 2).copied().and_then(hex)) {
            (b'%', Some(hi), Some(lo)) => {
                out.push((hi * 16 + lo) as u8);
                i += 3;
            }
            (b'+', ..) => {
                out.push(b' ');
                i += 1;
            }
            (b, ..) => {
                out.push(b);
                i += 1;
            }
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// `localhost`, `127.x.y.z` or `[::1]`, with or without a port.
fn is_loopback_host(host: &str) -> bool {
    let name = match host.strip_prefix('[') {
        Some(rest) => rest.split(']').next().unwrap_or(""),
        None => host.rsplit_once(':').map_or(host, |(name, _)| name),
    };
    name.eq_ignore_ascii_case("localhost") || name.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

/// Compares in a time that depends only on the length of the secret `b`:
/// neither where a guess first differs nor its length shows.
fn same_secret(a: &[u8], b: &[u8]) -> bool {
    let lengths = (a.len() ^ b.len()) as u64;
    let bytes = b.iter().enumerate().fold(0u8, |acc, (i, y)| acc | (a.get(i).copied().unwrap_or(!*y) ^ y));
    lengths == 0 && bytes == 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_hosts_with_and_without_ports() {
        for ok in ["localhost", "LOCALHOST:8080", "127.0.0.1", "127.0.0.1:80", "127.1.2.3:9", "[::1]", "[::1]:8080"] {
            assert!(is_loopback_host(ok), "{ok}");
        }
        for bad in ["evil.example", "evil.example:8080", "10.0.0.1:80", "[::2]:80", "localhost.evil.example", ""] {
            assert!(!is_loopback_host(bad), "{bad}");
        }
    }

    #[test]
    fn secrets_compare_whole() {
        assert!(same_secret(b"abc", b"abc"));
        assert!(!same_secret(b"abc", b"abd"));
        assert!(!same_secret(b"ab", b"abc"));
        assert!(!same_secret(b"abcd", b"abc"));
        assert!(!same_secret(b"", b"abc"));
    }

    #[test]
    fn the_query_token_is_taken_off_and_the_rest_kept() {
        let mut uri: Uri = "/api/runs/a/metrics/stream?since=3&access_token=s%2Fe+cret".parse().expect("uri");
        assert_eq!(take_query_token(&mut uri).as_deref(), Some("s/e cret"));
        assert_eq!(uri.to_string(), "/api/runs/a/metrics/stream?since=3");
        let mut uri: Uri = "/api/runs?access_token=t".parse().expect("uri");
        assert_eq!(take_query_token(&mut uri).as_deref(), Some("t"));
        assert_eq!(uri.to_string(), "/api/runs");
        let mut uri: Uri = "/api/runs?since=1".parse().expect("uri");
        assert_eq!(take_query_token(&mut uri), None);
        assert_eq!(uri.to_string(), "/api/runs?since=1");
    }
}
