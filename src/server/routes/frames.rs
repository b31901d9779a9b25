//! `POST /v1/sessions/{id}/frames`: one frame, fitted in the session's order.

use axum::Json;
use axum::extract::{Path, Query, Request, State};
use axum::response::{IntoResponse, Response};
use glovetrack_core::Frame;
use glovetrack_core::layout::{Layout, shape};
use serde::Deserialize;
use tokio::sync::oneshot;
use utoipa::IntoParams;

use crate::server::AppState;
use crate::server::error::{ApiError, Problem};
use crate::server::extract::{is_json, media_type, parse_json, read_body};
use crate::server::images::OwnedImage;
use crate::server::schemas::{FrameDoc, LayoutDoc, ShapedDoc};
use crate::server::sessions::FrameSource;
use crate::server::shares::Client;
use crate::server::workers::Overflow;

/// Query of an image frame.
#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct FrameQuery {
    /// Timestamp of a PNG or JPEG frame, seconds (raw RGBA carries its own).
    pub t: Option<f64>,
    /// Layout of the answer (default: the session's): `native`, `webxr`,
    /// `openxr` or `mediapipe`.
    #[param(value_type = Option<LayoutDoc>)]
    pub layout: Option<Layout>,
}

/// Fit one frame: JSON markers, or an image (PNG, JPEG, raw RGBA).
#[utoipa::path(post, path = "/v1/sessions/{id}/frames", tag = "sessions",
    params(("id" = String, Path, description = "Session id"), FrameQuery),
    request_body(description = "A frame as JSON, or an image. Raw RGBA (`application/octet-stream`) starts with a \
        24-byte little-endian header: `GTRGBA01`, width u32, height u32, t f64.",
        content((FrameDoc = "application/json"), ("image/png"), ("image/jpeg"), ("application/octet-stream"))),
    responses(
        (status = 200, description = "The frame's descriptor in the layout asked for", body = ShapedDoc),
        (status = 400, description = "Malformed JSON or image", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
        (status = 408, description = "The body arrived too slowly", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body or image too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Unsupported media type (image frames need the marker detector)", body = Problem,
            content_type = "application/problem+json"),
        (status = 422, description = "Invalid values (non-increasing t, markers far outside the image)", body = Problem,
            content_type = "application/problem+json"),
        (status = 429, description = "This session has too many frames waiting", body = Problem,
            content_type = "application/problem+json", headers(("Retry-After" = u32, description = "Seconds to wait"))),
        (status = 503, description = "The fitting queue is full", body = Problem, content_type = "application/problem+json",
            headers(("Retry-After" = u32, description = "Seconds to wait")))))]
pub async fn post_frame(
    State(app): State<AppState>,
    client: Client,
    Path(id): Path<String>,
    Query(query): Query<FrameQuery>,
    request: Request,
) -> Result<Response, ApiError> {
    let session = app.find_session(&id, &client).await?;
    let layout = session.layout(query.layout)?;
    let json = is_json(request.headers());
    let media = media_type(request.headers());
    if !json
        && !matches!(
            media.as_str(),
            "image/png" | "image/jpeg" | "application/octet-stream"
        )
    {
        return Err(ApiError::UnsupportedMedia(format!(
            "a frame is application/json, image/png, image/jpeg or application/octet-stream (raw RGBA), not {media:?}"
        )));
    }
    let body = read_body(request, &()).await?;
    let max_pixels = app.config.max_image_pixels;
    let (t, input) = if json {
        if body.len() > app.config.json_body_limit {
            return Err(ApiError::TooLarge(format!(
                "a JSON frame may be at most {} bytes",
                app.config.json_body_limit
            )));
        }
        let frame: Frame = parse_json(&body)?;
        session.frame_input(
            frame,
            max_pixels,
            "post the image itself as image/png or image/jpeg",
        )?
    } else {
        let (own_t, image) = if media == "application/octet-stream" {
            let (t, image) = OwnedImage::rgba(body)?;
            (Some(t), image)
        } else {
            (None, OwnedImage::Encoded(body))
        };
        let t = own_t.or(query.t).ok_or_else(|| {
            ApiError::Malformed("an image frame needs its timestamp as ?t=SECONDS".into())
        })?;
        session.image_input(t, image, max_pixels)?
    };
    let (tx, rx) = oneshot::channel();
    session.submit(
        t,
        input,
        Overflow::Reject,
        FrameSource::Rest,
        move |result| {
            let _ = tx.send(result);
        },
    )?;
    let result = rx.await.map_err(|_| {
        ApiError::Unavailable("the session was removed before its frame was fitted".into())
    })?;
    let descriptor = result?;
    Ok(Json(shape(&descriptor, layout, session.camera())).into_response())
}
