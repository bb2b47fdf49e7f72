//! Extractors whose rejections are JSON [`Failure`]s (axum's own answer in
//! plain text), and the one JSON body parser.

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{FromRequestParts, Path, Query};
use axum::http::request::Parts;
use axum::http::{header, HeaderMap, StatusCode};
use dqrm_shared::api::ErrorCode;
use serde::de::DeserializeOwned;

use super::error::Failure;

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

/// Parses a JSON body read under the body limit. Requires
/// `Content-Type: application/json`, which a cross-site form cannot send
/// without the browser asking first (CORS, which this server never grants).
pub fn json_body<T: DeserializeOwned>(headers: &HeaderMap, body: Result<Bytes, BytesRejection>) -> Result<T, Failure> {
    let content_type = headers.get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).unwrap_or("");
    let essence = content_type.split(';').next().unwrap_or("").trim();
    if !essence.eq_ignore_ascii_case("application/json") {
        let detail = format!("send JSON with Content-Type: application/json (got {content_type:?})");
        return Err(Failure::new(StatusCode::UNSUPPORTED_MEDIA_TYPE, ErrorCode::UnsupportedMediaType, detail));
    }
    let bytes = match body {
        Ok(bytes) => bytes,
        Err(e) if e.status() == StatusCode::PAYLOAD_TOO_LARGE => return Err(Failure::too_large()),
        Err(e) => return Err(Failure::bad_request(e.body_text())),
    };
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
