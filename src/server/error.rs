//! One error type for every route, answered as `application/problem+json`
//! (RFC 9457), and a middleware that gives the same shape to the errors the
//! stack produces by itself (405, 408, 413, ...).

use axum::extract::Request;
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

/// The media type of every error body.
pub const PROBLEM_JSON: &str = "application/problem+json";

/// Seconds a client is asked to wait after 429 or 503.
const RETRY_AFTER_SECS: u64 = 1;

/// Everything a route can answer besides success.
#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// The body or a parameter is not well-formed (400).
    #[error("{0}")]
    Malformed(String),
    /// No such session, job or route (404).
    #[error("{0}")]
    NotFound(String),
    /// The request needs a bearer token and has no valid one (401).
    #[error("{0}")]
    Unauthorized(String),
    /// The request's `Origin` may not do this (403).
    #[error("{0}")]
    Forbidden(String),
    /// The resource is not in a state that allows this (409).
    #[error("{0}")]
    Conflict(String),
    /// The body is bigger than the route allows (413).
    #[error("{0}")]
    TooLarge(String),
    /// The body's media type is not one the route takes (415).
    #[error("{0}")]
    UnsupportedMedia(String),
    /// Well-formed but invalid values (422).
    #[error("{0}")]
    Invalid(String),
    /// This client sends faster than it is served (429).
    #[error("{0}")]
    TooManyRequests(String),
    /// The request or its body took too long (408).
    #[error("{0}")]
    Timeout(String),
    /// The service is at capacity (503).
    #[error("{0}")]
    Unavailable(String),
    /// A bug: the fit failed unexpectedly (500).
    #[error("{0}")]
    Internal(String),
}

/// An RFC 9457 problem document.
#[derive(Debug, Serialize, serde::Deserialize, ToSchema)]
#[schema(example = json!({"type": "about:blank", "title": "Unprocessable Entity", "status": 422,
    "detail": "camera: fx must be a finite number greater than 0", "kind": "invalid"}))]
pub struct Problem {
    /// Always `about:blank`: the status code says what kind of problem it is.
    #[serde(rename = "type")]
    pub problem_type: String,
    /// The status code's reason phrase.
    pub title: String,
    pub status: u16,
    /// What was wrong, in one line.
    pub detail: String,
    /// A short machine-readable name of the error, as counted in `/metrics`.
    pub kind: String,
}

impl ApiError {
    /// The same error with `context` (what it is about) before its detail.
    pub fn context(self, context: impl std::fmt::Display) -> ApiError {
        use ApiError::*;
        let with = |detail: String| format!("{context}: {detail}");
        match self {
            Malformed(d) => Malformed(with(d)),
            NotFound(d) => NotFound(with(d)),
            Unauthorized(d) => Unauthorized(with(d)),
            Forbidden(d) => Forbidden(with(d)),
            Conflict(d) => Conflict(with(d)),
            TooLarge(d) => TooLarge(with(d)),
            UnsupportedMedia(d) => UnsupportedMedia(with(d)),
            Invalid(d) => Invalid(with(d)),
            TooManyRequests(d) => TooManyRequests(with(d)),
            Timeout(d) => Timeout(with(d)),
            Unavailable(d) => Unavailable(with(d)),
            Internal(d) => Internal(with(d)),
        }
    }

    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::Malformed(_) => StatusCode::BAD_REQUEST,
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::Unauthorized(_) => StatusCode::UNAUTHORIZED,
            ApiError::Forbidden(_) => StatusCode::FORBIDDEN,
            ApiError::Conflict(_) => StatusCode::CONFLICT,
            ApiError::TooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::UnsupportedMedia(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::Invalid(_) => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::TooManyRequests(_) => StatusCode::TOO_MANY_REQUESTS,
            ApiError::Timeout(_) => StatusCode::REQUEST_TIMEOUT,
            ApiError::Unavailable(_) => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    /// The name this error is counted under in `/metrics`.
    pub fn kind(&self) -> &'static str {
        kind_of(self.status())
    }

    /// The problem document of this error.
    pub fn problem(&self) -> Problem {
        problem(self.status(), self.to_string())
    }
}

fn kind_of(status: StatusCode) -> &'static str {
    match status.as_u16() {
        400 => "malformed",
        401 => "unauthorized",
        403 => "forbidden",
        404 => "not_found",
        405 => "method_not_allowed",
        408 => "timeout",
        409 => "conflict",
        413 => "too_large",
        415 => "unsupported_media",
        422 => "invalid",
        429 => "too_many_requests",
        431 => "headers_too_large",
        503 => "unavailable",
        s if s >= 500 => "internal",
        _ => "other",
    }
}

fn problem(status: StatusCode, detail: String) -> Problem {
    Problem {
        problem_type: "about:blank".into(),
        title: status.canonical_reason().unwrap_or("Error").into(),
        status: status.as_u16(),
        detail,
        kind: kind_of(status).into(),
    }
}

fn problem_response(status: StatusCode, detail: String) -> Response {
    metrics::counter!("glovetrack_errors_total", "kind" => kind_of(status)).increment(1);
    let body = serde_json::to_vec(&problem(status, detail)).unwrap_or_default();
    let mut response = (status, body).into_response();
    let headers = response.headers_mut();
    headers.insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
    if matches!(
        status,
        StatusCode::TOO_MANY_REQUESTS | StatusCode::SERVICE_UNAVAILABLE
    ) {
        headers.insert(header::RETRY_AFTER, HeaderValue::from(RETRY_AFTER_SECS));
    }
    if status == StatusCode::UNAUTHORIZED {
        headers.insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
    }
    response
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        if let ApiError::Internal(detail) = &self {
            tracing::error!(%detail, "internal error");
        }
        problem_response(self.status(), self.to_string())
    }
}

impl From<glovetrack_core::InputError> for ApiError {
    fn from(e: glovetrack_core::InputError) -> Self {
        ApiError::Invalid(e.to_string())
    }
}

/// Turns every error answer that is not yet a problem document (axum's 405,
/// tower-http's 408 and 413, hyper-free rejections) into one, keeping its
/// status and headers (`Allow`, `Retry-After`).
pub async fn problem_for_bare_errors(request: Request, next: Next) -> Response {
    let response = next.run(request).await;
    let status = response.status();
    let is_problem = response
        .headers()
        .get(header::CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes().starts_with(PROBLEM_JSON.as_bytes()));
    if !(status.is_client_error() || status.is_server_error()) || is_problem {
        return response;
    }
    let (mut parts, body) = response.into_parts();
    let text = axum::body::to_bytes(body, 4096).await.unwrap_or_default();
    let text = String::from_utf8_lossy(&text).trim().to_string();
    if status == StatusCode::INTERNAL_SERVER_ERROR {
        tracing::error!(body = %text, "internal error");
    }
    let detail = match (status, text.is_empty()) {
        (StatusCode::INTERNAL_SERVER_ERROR, _) => {
            "an internal error occurred; it has been logged".to_string()
        }
        (StatusCode::METHOD_NOT_ALLOWED, _) => "this route does not take that method".to_string(),
        (StatusCode::REQUEST_TIMEOUT, _) => "the request took too long".to_string(),
        (StatusCode::PAYLOAD_TOO_LARGE, true) => {
            "the body is bigger than this route allows".to_string()
        }
        (_, true) => status.canonical_reason().unwrap_or("error").to_string(),
        (_, false) => text,
    };
    let fresh = problem_response(status, detail);
    parts.headers.remove(header::CONTENT_LENGTH);
    for (name, value) in fresh.headers() {
        parts.headers.insert(name, value.clone());
    }
    Response::from_parts(parts, fresh.into_body())
}

/// The answer for a path no route matches.
pub async fn route_not_found(request: Request) -> ApiError {
    ApiError::NotFound(format!("no route {}", request.uri().path()))
}
