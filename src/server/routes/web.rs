//! The web page at `/` (a live 3D view, overlay, panel and stream client) and
//! the demo sequence it plays.
//!
//! The page's files live in `web/` and are embedded at build time, so the
//! binary serves them with no network and nothing from another host. So is
//! the client module in `web/client/`, which pages of any origin may import.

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
const CLIENT_JS: &str = include_str!("../../../web/client/glovetrack.js");
const CLIENT_TYPES: &str = include_str!("../../../web/client/glovetrack.d.ts");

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

/// A public file of the client module: any page may import it, and a module
/// script from another origin is fetched in CORS mode, so it carries
/// `Access-Control-Allow-Origin: *` (it holds no secret and sets no cookie).
fn client_asset(media_type: &'static str, body: &'static str) -> impl IntoResponse {
    (
        [(header::ACCESS_CONTROL_ALLOW_ORIGIN, "*")],
        asset(media_type, body),
    )
}

/// `GET /client/glovetrack.js`: the client module (an ES module, no dependencies).
pub async fn get_client_js() -> impl IntoResponse {
    (
        // Deno and other TypeScript tools find a module URL's typings here.
        [(
            header::HeaderName::from_static("x-typescript-types"),
            "/client/glovetrack.d.ts",
        )],
        client_asset("text/javascript; charset=utf-8", CLIENT_JS),
    )
}

/// `GET /client/glovetrack.d.ts`: the client module's TypeScript typings.
pub async fn get_client_types() -> impl IntoResponse {
    client_asset("application/typescript; charset=utf-8", CLIENT_TYPES)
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
