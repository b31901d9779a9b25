//! Sequence upload jobs.

use axum::Json;
use axum::extract::{Path, Query, Request, State};
use axum::http::{StatusCode, header};
use axum::response::IntoResponse;
use glovetrack_core::layout::Layout;
use glovetrack_core::track::Smoothing;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

use crate::server::AppState;
use crate::server::error::{ApiError, Problem};
use crate::server::intake;
use crate::server::jobs::{JobInput, JobStatus};
use crate::server::queue::EncodedInput;
use crate::server::schemas::{LayoutDoc, SequenceDoc, ShapedDoc};
use crate::server::shares::Client;

/// The answer to `POST /v1/sequences`.
#[derive(Serialize, Deserialize, ToSchema)]
#[schema(example = json!({"job": "5f0c9a3e2b7d4e1f8a6b3c2d1e0f9a8b"}))]
pub struct JobCreated {
    pub job: String,
}

/// The multipart form of an upload (documentation only).
#[derive(ToSchema)]
#[allow(dead_code)]
pub struct SequenceUpload {
    /// The sequence file as JSON.
    #[schema(value_type = SequenceDoc)]
    sequence: String,
}

/// Options of an upload.
#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct SequenceOptions {
    /// Track forward and backward in time and combine the passes: more
    /// accurate for recordings, at twice the fitting time. Default false.
    #[serde(default)]
    pub smooth: bool,
    /// Track each frame from the frames before it only, as a live session
    /// does. By default the joint angles and the hand's depth are steadied
    /// over the whole recording once every frame is fitted. Default false.
    #[serde(default)]
    pub causal: bool,
}

impl SequenceOptions {
    fn smoothing(&self) -> Result<Smoothing, ApiError> {
        Smoothing::from_flags(self.causal, self.smooth)
            .ok_or_else(|| ApiError::Malformed("causal and smooth exclude each other".into()))
    }
}

/// Upload a sequence (JSON, or multipart with a `sequence` part and image parts) to be fitted as a job.
#[utoipa::path(post, path = "/v1/sequences", tag = "jobs", params(SequenceOptions),
    request_body(description = "A sequence file as JSON, or `multipart/form-data` with a `sequence` part and one part \
        per image, named as the sequence's `image` fields refer to them.",
        content((SequenceDoc = "application/json"), (SequenceUpload = "multipart/form-data"))),
    responses(
        (status = 202, description = "Accepted: poll the job", body = JobCreated),
        (status = 400, description = "Malformed JSON or form", body = Problem, content_type = "application/problem+json"),
        (status = 408, description = "The body arrived too slowly", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Upload too large, or more frames than a job may have", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Unsupported media type (image frames need the marker detector)", body = Problem,
            content_type = "application/problem+json"),
        (status = 422, description = "Invalid values", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "This client holds its share of jobs", body = Problem, content_type = "application/problem+json",
            headers(("Retry-After" = u32, description = "Seconds to wait"))),
        (status = 503, description = "Job table, fitting queue or upload places full", body = Problem, content_type = "application/problem+json",
            headers(("Retry-After" = u32, description = "Seconds to wait")))))]
pub async fn create_sequence_job(
    State(app): State<AppState>,
    client: Client,
    Query(options): Query<SequenceOptions>,
    request: Request,
) -> Result<impl IntoResponse, ApiError> {
    // Held until the frames are spooled: reading an upload back costs a
    // core's time and a file. A body waiting its turn stays unread.
    let wait = std::time::Duration::from_millis(app.config.upload_wait_ms);
    let busy = || {
        ApiError::Unavailable(format!(
            "{} uploads are being read; try again shortly (--max-concurrent-uploads)",
            app.config.max_concurrent_uploads
        ))
    };
    let _upload = tokio::time::timeout(wait, app.upload_slots.acquire())
        .await
        .map_err(|_| busy())?
        .map_err(|_| busy())?;
    let smoothing = options.smoothing()?;
    let upload = intake::receive(request, app.jobs.dir()).await?;
    // Reading the sequence back, checking and spooling its frames would
    // stall the runtime's threads and every stream on them.
    let prepared = app.clone();
    let input = tokio::task::spawn_blocking(move || {
        let input = intake::job_input(upload, &prepared, smoothing)?;
        Ok::<_, ApiError>(match &prepared.queue {
            Some(_) => Prepared::Queued(EncodedInput::of(input)?),
            None => Prepared::Here(Box::new(input)),
        })
    })
    .await
    .map_err(intake_failed)??;
    let id = match input {
        // Any replica's workers may take it.
        Prepared::Queued(input) => match &app.queue {
            Some(queue) => queue.submit(input, &client).await?,
            None => return Err(ApiError::Internal("a job queued without a queue".into())),
        },
        Prepared::Here(input) => {
            let share = app.shares.jobs.take(&client)?;
            let started = app.clone();
            tokio::task::spawn_blocking(move || {
                started
                    .jobs
                    .start(*input, &started.pool, share)
                    .map(|job| job.id.clone())
            })
            .await
            .map_err(intake_failed)??
        }
    };
    let location = format!("/v1/jobs/{id}");
    Ok((
        StatusCode::ACCEPTED,
        [(header::LOCATION, location)],
        Json(JobCreated { job: id }),
    ))
}

/// A job's input, ready to run here or to be queued for any replica.
enum Prepared {
    Here(Box<JobInput>),
    Queued(EncodedInput),
}

fn intake_failed(e: tokio::task::JoinError) -> ApiError {
    ApiError::Internal(format!("job intake: {e}"))
}

/// Show a job's state and progress.
#[utoipa::path(get, path = "/v1/jobs/{id}", tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 200, description = "The job", body = JobStatus),
        (status = 404, description = "No such job", body = Problem, content_type = "application/problem+json")))]
pub async fn get_job(
    State(app): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<JobStatus>, ApiError> {
    match &app.queue {
        Some(queue) => Ok(Json(queue.status(&id).await?)),
        None => Ok(Json(app.jobs.get(&id)?.status())),
    }
}

/// Cancel a job and forget it.
#[utoipa::path(delete, path = "/v1/jobs/{id}", tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 204, description = "Cancelled"),
        (status = 404, description = "No such job", body = Problem, content_type = "application/problem+json")))]
pub async fn delete_job(
    State(app): State<AppState>,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    match &app.queue {
        Some(queue) => {
            queue.delete(&id).await?;
            // Stopped here at once if it runs here; elsewhere at its next write.
            app.jobs.cancel(std::slice::from_ref(&id));
        }
        None => app.jobs.remove(&id)?,
    }
    Ok(StatusCode::NO_CONTENT)
}

/// Layout of a job download.
#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct DownloadOptions {
    /// `native` (default), `webxr`, `openxr` or `mediapipe`: one descriptor
    /// per line; `bvh`: the recording as BVH motion; `csv`: one row per
    /// frame.
    #[param(value_type = Option<LayoutDoc>)]
    pub layout: Option<Layout>,
    /// Start at this frame. With it a client may read a causal job's
    /// descriptors while it runs: each call gives the frames written since,
    /// and `GET /v1/jobs/{id}` says when all are. Without it, a job not
    /// done is 409.
    #[param(value_type = Option<i64>, minimum = 0, maximum = 4294967295_i64)]
    pub from: Option<u32>,
}

/// Download a finished job's descriptors: JSON Lines, one per frame, or a
/// BVH or CSV document.
#[utoipa::path(get, path = "/v1/jobs/{id}/descriptors", tag = "jobs",
    params(("id" = String, Path, description = "Job id"), DownloadOptions),
    responses(
        (status = 200, description = "One descriptor per line in frame order (JSON Lines), or the recording as BVH \
            (`?layout=bvh`) or CSV (`?layout=csv`)",
            content((ShapedDoc = "application/jsonl"), (String = "application/x-bvh"), (String = "text/csv"))),
        (status = 400, description = "A malformed query (an unknown layout)", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such job", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The job failed, or is not done (without `from`, or in a recording layout)", body = Problem,
            content_type = "application/problem+json")))]
pub async fn get_job_descriptors(
    State(app): State<AppState>,
    Path(id): Path<String>,
    Query(options): Query<DownloadOptions>,
) -> Result<impl IntoResponse, ApiError> {
    let from = options.from.map(|f| f as usize);
    let layout = options.layout.unwrap_or_default();
    let (media_type, body) = match &app.queue {
        Some(queue) => queue.download(&id, layout, from).await?,
        None => app.jobs.get(&id)?.download(layout, from)?,
    };
    Ok(([(header::CONTENT_TYPE, media_type)], body))
}
