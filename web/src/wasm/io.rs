//! Talking to the lab server (`trainer serve`): JSON, bytes and text over
//! `fetch`, the metrics stream over Server-Sent Events. Every failure
//! becomes a sentence a person can act on.

use dqrm_shared::api::{ApiError, ACCESS_TOKEN_PARAM};
use serde::de::DeserializeOwned;
use serde::Serialize;
use wasm_bindgen::{JsCast, JsValue};
use wasm_bindgen_futures::JsFuture;
use web_sys::{Request, RequestInit, Response};

use super::dom::{js_error, window};

/// Why a request failed.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    #[error("the lab server does not answer ({0}); is `trainer serve` (scripts/lab.sh) running?")]
    Down(String),
    #[error("{path}: {status} {detail}")]
    Http { path: String, status: u16, detail: String },
    #[error("{path}: the answer is not what this build expects ({message}); server and page versions may differ")]
    Parse { path: String, message: String },
}

/// Where this tab keeps the server's token (`?token=` of the address).
const TOKEN_KEY: &str = "dqrm-lab-token";

/// Takes `?token=` off the page's address, so it stays out of the history
/// and of share links, and keeps it for this tab: every request then sends
/// it (a server reachable beyond loopback wants it on reads too).
pub fn adopt_token() {
    let window = window();
    let location = window.location();
    let Ok(params) = web_sys::UrlSearchParams::new_with_str(&location.search().unwrap_or_default()) else { return };
    let Some(token) = params.get("token") else { return };
    if let Ok(Some(storage)) = window.session_storage() {
        let _ = storage.set_item(TOKEN_KEY, &token);
    }
    params.delete("token");
    let rest = String::from(params.to_string());
    let query = if rest.is_empty() { String::new() } else { format!("?{rest}") };
    let url = format!("{}{query}{}", location.pathname().unwrap_or_default(), location.hash().unwrap_or_default());
    if let Ok(history) = window.history() {
        let _ = history.replace_state_with_url(&JsValue::NULL, "", Some(&url));
    }
}

/// The token this tab was opened with, if any.
pub fn token() -> Option<String> {
    window().session_storage().ok()??.get_item(TOKEN_KEY).ok()?
}

/// `url` with the token as `access_token`, for what cannot send headers.
pub fn with_token(url: &str) -> String {
    match token() {
        Some(t) => {
            let sep = if url.contains('?') { '&' } else { '?' };
            format!("{url}{sep}{ACCESS_TOKEN_PARAM}={}", seg(&t))
        }
        None => url.to_string(),
    }
}

async fn send(path: &str, init: &RequestInit) -> Result<Response, IoError> {
    let request = Request::new_with_str_and_init(path, init).map_err(|e| IoError::Down(js_error(&e)))?;
    if let Some(token) = token() {
        let _ = request.headers().set("Authorization", &format!("Bearer {token}"));
    }
    let response =
        JsFuture::from(window().fetch_with_request(&request)).await.map_err(|e| IoError::Down(js_error(&e)))?;
    let response: Response = response.dyn_into().map_err(|e| IoError::Down(js_error(&e)))?;
    if response.ok() {
        return Ok(response);
    }
    let status = response.status();
    let body = text_of(path, &response).await.unwrap_or_default();
    let detail = serde_json::from_str::<ApiError>(&body).map(|e| e.detail).unwrap_or(body);
    Err(IoError::Http { path: path.to_string(), status, detail })
}

async fn text_of(path: &str, response: &Response) -> Result<String, IoError> {
    let parse = |e: JsValue| IoError::Parse { path: path.to_string(), message: js_error(&e) };
    let promise = response.text().map_err(parse)?;
    let text = JsFuture::from(promise).await.map_err(parse)?;
    text.as_string().ok_or_else(|| IoError::Parse { path: path.to_string(), message: "not text".into() })
}

fn get_init() -> RequestInit {
    let init = RequestInit::new();
    init.set_method("GET");
    init
}

pub async fn get_text(path: &str) -> Result<String, IoError> {
    let response = send(path, &get_init()).await?;
    text_of(path, &response).await
}

pub async fn get_json<T: DeserializeOwned>(path: &str) -> Result<T, IoError> {
    let text = get_text(path).await?;
    serde_json::from_str(&text).map_err(|e| IoError::Parse { path: path.to_string(), message: e.to_string() })
}

pub async fn get_bytes(path: &str) -> Result<Vec<u8>, IoError> {
    let response = send(path, &get_init()).await?;
    let parse = |e: JsValue| IoError::Parse { path: path.to_string(), message: js_error(&e) };
    let buffer = JsFuture::from(response.array_buffer().map_err(parse)?).await.map_err(parse)?;
    Ok(js_sys::Uint8Array::new(&buffer).to_vec())
}

pub async fn post_json<B: Serialize, T: DeserializeOwned>(path: &str, body: &B) -> Result<T, IoError> {
    let init = RequestInit::new();
    init.set_method("POST");
    let json = serde_json::to_string(body).expect("request bodies always serialise");
    init.set_body(&JsValue::from_str(&json));
    let headers = web_sys::Headers::new().map_err(|e| IoError::Down(js_error(&e)))?;
    let _ = headers.set("Content-Type", "application/json");
    init.set_headers(&headers);
    let response = send(path, &init).await?;
    let text = text_of(path, &response).await?;
    serde_json::from_str(&text).map_err(|e| IoError::Parse { path: path.to_string(), message: e.to_string() })
}

/// URL-encodes one path segment (names pass `check_name`, so this is a
/// guard, not a need).
pub fn seg(s: &str) -> String {
    String::from(js_sys::encode_uri_component(s))
}
