//! The routes of INTERFACES §4, collected with their OpenAPI descriptions.

use axum::extract::DefaultBodyLimit;
use axum::routing::get;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::{AppState, ServerConfig};
use crate::server::openapi;

mod frames;
mod health;
mod jobs;
mod sessions;
mod web;

/// Every route with its per-route body limit.
pub fn router(config: &ServerConfig) -> OpenApiRouter<AppState> {
    let small = OpenApiRouter::new()
        .routes(routes!(sessions::create_session))
        .routes(routes!(sessions::get_session, sessions::delete_session))
        .routes(routes!(sessions::stream_session))
        .routes(routes!(sessions::get_session_glove))
        .routes(routes!(jobs::get_job, jobs::delete_job))
        .routes(routes!(jobs::get_job_descriptors))
        .layer(DefaultBodyLimit::max(config.json_body_limit));
    let uploads = OpenApiRouter::new()
        .routes(routes!(frames::post_frame))
        .routes(routes!(jobs::create_sequence_job))
        .layer(DefaultBodyLimit::max(config.upload_body_limit));
    let operations = OpenApiRouter::new()
        .routes(routes!(health::get_healthz))
        .routes(routes!(health::get_readyz))
        .routes(routes!(health::get_metrics));
    let page = OpenApiRouter::new()
        .route("/", get(web::get_index))
        .route("/web/app.js", get(web::get_app_js))
        .route("/web/style.css", get(web::get_style_css))
        .route("/client/glovetrack.js", get(web::get_client_js))
        .route("/client/glovetrack.d.ts", get(web::get_client_types))
        .routes(routes!(web::get_demo_sequence));
    OpenApiRouter::with_openapi(openapi::base())
        .merge(small)
        .merge(uploads)
        .merge(operations)
        .merge(page)
}
