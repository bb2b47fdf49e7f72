//! Extractors whose rejections are JSON [`Failure`]s (axum's own answer in
//! plain text), a body read within a deadline, and the one JSON body
//! parser.

use std::convert::Infallible;

use axum::body::Bytes;
use axum::extract::{FromRequest, FromRequestParts, Path, Query, Request};
use axum::http::request::Parts;
use axum::http::{header, HeaderMap, StatusCode};
use dqrm_shared::api::ErrorCode;
use serde::de::DeserializeOwned;

use super::error::Failure;
use super::limits;

/// Path parameters; a value of the wrong type is a 400.
pub struct ApiPath<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned + Send> FromRequestParts<S> for ApiPath<T> {
    type Rejection = Failure;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Failure> {
        match Path::<T>::from_request_parts(parts, state).await {
            Ok(Path(value)) => Ok(Self(value)),
            Err(e) => Err(Failure::bad_request(e.body_text())),
        }
    }
}

/// Query parameters; unknown or mistyped ones are a 400.
pub struct ApiQuery<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned + Send> FromRequestParts<S> for ApiQuery<T> {
    type Rejection = Failure;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Failure> {
        match Query::<T>::from_request_parts(parts, state).await {
            Ok(Query(value)) => Ok(Self(value)),
            Err(e) => Err(Failure::bad_request(e.body_text())),
        }
    }
}

/// The whole body, read under the body limit and within
/// [`limits::CLIENT_TIMEOUT`] in all (a client that sends a byte now and
/// then does not hold the connection for longer).
pub struct TimelyBody(pub Result<Bytes, Failure>);

impl<S: Send + Sync> FromRequest<S> for TimelyBody {
    type Rejection = Infallible;

    async fn from_request(request: Request, state: &S) -> Result<Self, Infallible> {
        let read = tokio::time::timeout(limits::CLIENT_TIMEOUT, Bytes::from_request(request, state)).await;
        Ok(Self(match read {
            Err(_) => {
                let detail = format!("the body took longer than {:?} to arrive", limits::CLIENT_TIMEOUT);
                Err(Failure::new(StatusCode::REQUEST_TIMEOUT, ErrorCode::Timeout, detail))
            }
            Ok(Err(e)) if e.status() == StatusCode::PAYLOAD_TOO_LARGE => Err(Failure::too_large()),
            Ok(Err(e)) => Err(Failure::bad_request(e.body_text())),
            Ok(Ok(bytes)) => Ok(bytes),
        }))
    }
}

/// Parses a JSON body. Requires `Content-Type: application/json`, which a
/// cross-site form cannot send without the browser asking first (CORS,
/// which this server never grants).
pub fn json_body<T: DeserializeOwned>(headers: &HeaderMap, body: TimelyBody) -> Result<T, Failure> {
    let content_type = headers.get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).unwrap_or("");
    let essence = content_type.split(';').next().unwrap_or("").trim();
    if !essence.eq_ignore_ascii_case("application/json") {
        let detail = format!("send JSON with Content-Type: application/json (got {content_type:?})");
        return Err(Failure::new(StatusCode::UNSUPPORTED_MEDIA_TYPE, ErrorCode::UnsupportedMediaType, detail));
    }
    let bytes = body.0?;
    serde_json::from_slice(&bytes).map_err(|e| {
        use serde_json::error::Category;
        match e.classify() {
            Category::Eof => Failure::new(StatusCode::BAD_REQUEST, ErrorCode::BadJson, format!("truncated JSON: {e}")),
            Category::Syntax | Category::Io => {
                Failure::new(StatusCode::BAD_REQUEST, ErrorCode::BadJson, format!("malformed JSON: {e}"))
            }
            Category::Data => Failure::new(StatusCode::UNPROCESSABLE_ENTITY, ErrorCode::InvalidRequest, e.to_string()),
        }
    })
}
