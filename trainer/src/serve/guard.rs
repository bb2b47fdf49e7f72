//! Checks every request passes before any handler runs: the `Host` (a
//! loopback server answers only to loopback names, so a web page that
//! rebinds its DNS name to 127.0.0.1 cannot read or write the lab), the
//! declared body size, and the token on writes.

use std::sync::Arc;

use axum::extract::{Request, State};
use axum::http::{header, HeaderMap, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use dqrm_shared::api::{ErrorCode, MAX_BODY_BYTES};

use super::error::Failure;
use super::Lab;

pub async fn guard(State(lab): State<Arc<Lab>>, request: Request, next: Next) -> Response {
    match check(&lab, request.method(), request.headers()) {
        Ok(()) => next.run(request).await,
        Err(failure) => failure.into_response(),
    }
}

fn check(lab: &Lab, method: &Method, headers: &HeaderMap) -> Result<(), Failure> {
    if lab.loopback_only {
        let host = headers.get(header::HOST).and_then(|h| h.to_str().ok());
        if let Some(host) = host.filter(|h| !is_loopback_host(h)) {
            let detail = format!("this server answers to localhost only, not to Host {host:?}");
            return Err(Failure::new(StatusCode::FORBIDDEN, ErrorCode::ForbiddenHost, detail));
        }
    }
    // Refuse a declared oversize body before reading it; a chunked one is
    // cut off by the body limit as it is read.
    let declared = headers.get(header::CONTENT_LENGTH).and_then(|v| v.to_str().ok()?.parse::<u64>().ok());
    if declared.is_some_and(|n| n > MAX_BODY_BYTES as u64) {
        return Err(Failure::too_large());
    }
    let writes = !matches!(*method, Method::GET | Method::HEAD | Method::OPTIONS);
    if let (true, Some(token)) = (writes, &lab.token) {
        let sent = headers.get(header::AUTHORIZATION).and_then(|v| v.to_str().ok()?.strip_prefix("Bearer "));
        if !sent.is_some_and(|s| same_secret(s.trim().as_bytes(), token.as_bytes())) {
            let detail = "writes need the server's token: send Authorization: Bearer <token> (see --token)";
            return Err(Failure::new(StatusCode::UNAUTHORIZED, ErrorCode::Unauthorized, detail));
        }
    }
    Ok(())
}

/// `localhost`, `127.x.y.z` or `[::1]`, with or without a port.
fn is_loopback_host(host: &str) -> bool {
    let name = match host.strip_prefix('[') {
        Some(rest) => rest.split(']').next().unwrap_or(""),
        None => host.rsplit_once(':').map_or(host, |(name, _)| name),
    };
    name.eq_ignore_ascii_case("localhost") || name.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

/// Compares without stopping at the first difference, so the time taken
/// does not tell how much of a guess was right.
fn same_secret(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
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
    }
}
