//! The server's one error type: a status and an [`ApiError`] body, so every
//! failure, axum's own rejections included, answers `{error, detail}`.

use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use dqrm_shared::api::{ApiError, ErrorCode, NameError};

#[derive(Debug)]
pub struct Failure {
    pub status: StatusCode,
    pub body: ApiError,
    /// Seconds for a `Retry-After` header (busy answers).
    pub retry_after: Option<u32>,
}

pub type ApiResult<T> = Result<T, Failure>;

impl Failure {
    pub fn new(status: StatusCode, error: ErrorCode, detail: impl Into<String>) -> Self {
        Self { status, body: ApiError { error, detail: detail.into() }, retry_after: None }
    }

    /// `503` with `Retry-After`: the server is at a limit of
    /// [`super::limits`] for this kind of work.
    pub fn busy(detail: impl Into<String>) -> Self {
        let retry_after = Some(super::limits::RETRY_AFTER_SECS);
        Self { retry_after, ..Self::new(StatusCode::SERVICE_UNAVAILABLE, ErrorCode::Busy, detail) }
    }

    pub fn bad_request(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, ErrorCode::BadRequest, detail)
    }

    pub fn not_found(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::NOT_FOUND, ErrorCode::NotFound, detail)
    }

    pub fn internal(detail: impl std::fmt::Display) -> Self {
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, ErrorCode::Internal, detail.to_string())
    }

    /// A stored file that does not read or does not match its description.
    pub fn corrupt(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, ErrorCode::Corrupt, detail)
    }

    pub fn too_large() -> Self {
        let detail = format!("the body is larger than {} bytes", dqrm_shared::api::MAX_BODY_BYTES);
        Self::new(StatusCode::PAYLOAD_TOO_LARGE, ErrorCode::TooLarge, detail)
    }
}

impl From<NameError> for Failure {
    fn from(e: NameError) -> Self {
        Self::new(StatusCode::BAD_REQUEST, ErrorCode::BadName, e.to_string())
    }
}

/// IO errors other than "not found" are the server's fault; the chain says
/// which file.
impl From<anyhow::Error> for Failure {
    fn from(e: anyhow::Error) -> Self {
        Self::internal(format!("{e:#}"))
    }
}

impl IntoResponse for Failure {
    fn into_response(self) -> Response {
        let mut response = (self.status, Json(self.body)).into_response();
        if let Some(seconds) = self.retry_after {
            response.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from(seconds));
        }
        response
    }
}
