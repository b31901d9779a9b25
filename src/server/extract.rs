//! Request extractors that answer every rejection as a problem document:
//! missing or wrong media type 415, oversized 413, slow 408, bad JSON 400,
//! wrong values 422 (with the JSON path of the field).

use axum::body::Bytes;
use axum::extract::{FromRequest, Request};
use axum::http::{HeaderMap, header};
use glovetrack_core::json::MapOnly;
use serde::de::DeserializeOwned;

use super::error::ApiError;

/// A JSON body parsed with serde; the rejection is an [`ApiError`].
pub struct ApiJson<T>(pub T);

impl<T: DeserializeOwned, S: Send + Sync> FromRequest<S> for ApiJson<T> {
    type Rejection = ApiError;

    async fn from_request(request: Request, state: &S) -> Result<Self, ApiError> {
        if !is_json(request.headers()) {
            return Err(ApiError::UnsupportedMedia(
                "expected a body of type application/json".into(),
            ));
        }
        let bytes = read_body(request, state).await?;
        parse_json(&bytes).map(ApiJson)
    }
}

/// The request's media type without parameters, lower-cased (`""` when absent).
pub fn media_type(headers: &HeaderMap) -> String {
    headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split(';').next())
        .map(|v| v.trim().to_ascii_lowercase())
        .unwrap_or_default()
}

/// Whether the body is declared as JSON (`application/json` or `*/*+json`).
pub fn is_json(headers: &HeaderMap) -> bool {
    let media = media_type(headers);
    media == "application/json" || (media.starts_with("application/") && media.ends_with("+json"))
}

/// Reads the whole body within the route's limit and timeouts.
pub async fn read_body<S: Send + Sync>(request: Request, state: &S) -> Result<Bytes, ApiError> {
    Bytes::from_request(request, state)
        .await
        .map_err(|rejection| {
            if rejection.status() == axum::http::StatusCode::PAYLOAD_TOO_LARGE {
                return too_large();
            }
            if is_timeout(&rejection) {
                return too_slow();
            }
            ApiError::Malformed(format!(
                "could not read the body: {}",
                rejection.body_text()
            ))
        })
}

/// What a body that failed while streamed in answers, as [`read_body`] would.
pub fn body_error(error: axum::Error) -> ApiError {
    let mut cause: Option<&(dyn std::error::Error + 'static)> = Some(&error);
    while let Some(e) = cause {
        if e.is::<http_body_util::LengthLimitError>() {
            return too_large();
        }
        cause = e.source();
    }
    if is_timeout(&error) {
        return too_slow();
    }
    ApiError::Malformed(format!("could not read the body: {error}"))
}

fn too_large() -> ApiError {
    ApiError::TooLarge("the body is bigger than this route allows".into())
}

fn too_slow() -> ApiError {
    ApiError::Timeout("the body arrived too slowly".into())
}

fn is_timeout(error: &(dyn std::error::Error + 'static)) -> bool {
    let mut cause = Some(error);
    while let Some(e) = cause {
        if e.is::<tower_http::timeout::TimeoutError>() {
            return true;
        }
        cause = e.source();
    }
    false
}

/// Parses JSON; syntax errors are 400, well-formed JSON with wrong values 422.
/// The detail names the path of the offending field.
pub fn parse_json<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let value = serde_path_to_error::deserialize(MapOnly(&mut de)).map_err(json_error)?;
    de.end().map_err(|e| ApiError::Malformed(e.to_string()))?;
    Ok(value)
}

/// A JSON error with the path of the field it is in: syntax 400, values 422.
pub fn json_error(error: serde_path_to_error::Error<serde_json::Error>) -> ApiError {
    let path = error.path().to_string();
    let inner = error.into_inner();
    let detail = match path.as_str() {
        "." | "" | "?" => inner.to_string(),
        p => format!("{p}: {inner}"),
    };
    match inner.classify() {
        serde_json::error::Category::Data => ApiError::Invalid(detail),
        _ => ApiError::Malformed(detail),
    }
}
