//! Liveness, readiness and metrics.

use axum::Json;
use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;
use serde::Serialize;
use utoipa::ToSchema;

use crate::server::AppState;
use crate::server::error::{ApiError, Problem};

/// Liveness: 200 while the service runs.
#[utoipa::path(get, path = "/healthz", tag = "operations",
    responses((status = 200, description = "The service is up", body = String, content_type = "text/plain", example = "ok")))]
pub async fn get_healthz() -> &'static str {
    "ok"
}

/// The answer of `/readyz` while the service takes work.
#[derive(Serialize, ToSchema)]
#[schema(example = json!({"status": "ready"}))]
pub struct Readiness {
    /// Always `ready`.
    pub status: &'static str,
}

/// Readiness: 200 while the service takes work; 503 once it has begun to
/// shut down (a balancer should send new work elsewhere), or while its
/// shared store does not answer.
#[utoipa::path(get, path = "/readyz", tag = "operations",
    responses(
        (status = 200, description = "The service takes work", body = Readiness),
        (status = 503, description = "The service is shutting down, or its store is unreachable", body = Problem, content_type = "application/problem+json",
            headers(("Retry-After" = u32, description = "Seconds to wait")))))]
pub async fn get_readyz(State(app): State<AppState>) -> Result<Json<Readiness>, ApiError> {
    if app.shutdown.is_cancelled() {
        return Err(ApiError::Unavailable(
            "the service is shutting down and hands its sessions over".into(),
        ));
    }
    if let Some(store) = app.sessions.store()
        && !store.ping().await
    {
        // Tracking goes on here, but sessions cannot move and jobs cannot be queued.
        return Err(ApiError::Unavailable(
            "the shared store is unreachable".into(),
        ));
    }
    Ok(Json(Readiness { status: "ready" }))
}

/// Prometheus metrics: frames, fit latency, queue depth, sessions, jobs, errors by kind.
#[utoipa::path(get, path = "/metrics", tag = "operations",
    responses((status = 200, description = "Prometheus text exposition format", body = String,
        content_type = "text/plain; version=0.0.4")))]
pub async fn get_metrics(State(app): State<AppState>) -> impl IntoResponse {
    app.refresh_gauges();
    (
        [(header::CONTENT_TYPE, "text/plain; version=0.0.4")],
        app.metrics.render(),
    )
}
