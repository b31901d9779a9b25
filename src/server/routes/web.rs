//! The web page at `/` (a live 3D view, overlay, panel and stream client) and
//! the demo sequence it plays.
//!
//! The page's files live in `web/` and are embedded at build time, so the
//! binary serves them with no network and nothing from another host.

use axum::Json;
use axum::http::header;
use axum::response::IntoResponse;
use glovetrack_core::Sequence;

use crate::server::demo::demo_sequence;
use crate::server::error::{ApiError, Problem};
use crate::server::schemas::SequenceDoc;

const INDEX_HTML: &str = include_str!("../../../web/index.html");
const APP_JS: &str = include_str!("../../../web/app.js");
const STYLE_CSS: &str = include_str!("../../../web/style.css");

/// The page may load only from this service: scripts, styles, images (frames
/// come as data and blob URLs), WebSocket and fetches included.
const PAGE_POLICY: &str = "default-src 'self'; img-src 'self' data: blob:; media-src 'self' blob:; \
    connect-src 'self'; object-src 'none'; base-uri 'none'; frame-ancestors 'none'";

/// An embedded file with its media type; revalidated on each load so a new
/// binary's page is seen at once.
fn asset(media_type: &'static str, body: &'static str) -> impl IntoResponse {
    (
        [
            (header::CONTENT_TYPE, media_type),
            (header::CACHE_CONTROL, "no-cache"),
            (header::X_CONTENT_TYPE_OPTIONS, "nosniff"),
        ],
        body,
    )
}

/// `GET /`: the page.
pub async fn get_index() -> impl IntoResponse {
    (
        [(header::CONTENT_SECURITY_POLICY, PAGE_POLICY)],
        asset("text/html; charset=utf-8", INDEX_HTML),
    )
}

/// `GET /web/app.js`: the page's script.
pub async fn get_app_js() -> impl IntoResponse {
    asset("text/javascript; charset=utf-8", APP_JS)
}

/// `GET /web/style.css`: the page's style sheet.
pub async fn get_style_css() -> impl IntoResponse {
    asset("text/css; charset=utf-8", STYLE_CSS)
}

/// A built-in synthetic sequence (300 frames at 30 fps, markers with noise and
/// self-occlusion, truth on every frame) to stream into a session or upload as a job.
#[utoipa::path(get, path = "/v1/demo/sequence", tag = "demo",
    responses(
        (status = 200, description = "A sequence file with truth", body = SequenceDoc),
        (status = 500, description = "The generator failed", body = Problem, content_type = "application/problem+json")))]
pub async fn get_demo_sequence() -> Result<Json<Sequence>, ApiError> {
    // A few milliseconds of generation: kept off the async threads all the same.
    tokio::task::spawn_blocking(demo_sequence)
        .await
        .map_err(|e| ApiError::Internal(format!("demo sequence: {e}")))?
        .map(Json)
        .map_err(|e| ApiError::Internal(format!("demo sequence: {e}")))
}
