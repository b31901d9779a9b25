//! A sequence upload read as it arrives. The body goes to a file chunk by
//! chunk (a form's image parts to another); the sequence is then read from
//! its file twice, frame by frame: once for its camera, hand and glove,
//! which may follow the frames, and once to turn each frame into a job's
//! input in its spool. No upload is ever in memory whole, and its images
//! are detected later, on the job's own lane.

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom, Write};
use std::path::Path;

use axum::extract::{FromRequest, Multipart, Request};
use axum::http::StatusCode;
use futures_util::StreamExt;
use glovetrack_core::detect::Glove;
use glovetrack_core::sequence::{FrameChecker, StreamError};
use glovetrack_core::track::Smoothing;
use glovetrack_core::{Frame, SequenceHead, Tracker, TrackerConfig};

use super::AppState;
use super::error::ApiError;
use super::extract::{body_error, is_json, json_error, media_type};
use super::images::{self, ImageFrame};
use super::jobs::{FrameInput, JobInput};
use super::spool::{ReadAt, Spool};

/// An upload received: its sequence document, and a form's other parts.
pub struct Upload {
    sequence: File,
    parts: Parts,
}

/// A form's parts other than the sequence, one after another in one file,
/// found by part name or file name.
#[derive(Default)]
struct Parts {
    file: Option<File>,
    /// Where each begins, and its length.
    at: HashMap<String, (u64, usize)>,
    end: u64,
}

impl Parts {
    fn get(&self, name: &str) -> Option<Result<Vec<u8>, ApiError>> {
        let (offset, len) = *self.at.get(name)?;
        let mut bytes = vec![0; len];
        let read = self
            .file
            .as_ref()?
            .try_clone()
            .and_then(|file| ReadAt::new(file, offset).read_exact(&mut bytes));
        Some(read.map(|()| bytes).map_err(|e| upload_error(&e)))
    }
}

fn upload_error(e: &dyn std::fmt::Display) -> ApiError {
    ApiError::Unavailable(format!("cannot hold the upload: {e}"))
}

fn new_file(dir: &Path) -> Result<File, ApiError> {
    tempfile::tempfile_in(dir).map_err(|e| upload_error(&e))
}

/// Receives an upload, JSON or a multipart form, into files of `dir`.
pub async fn receive(request: Request, dir: &Path) -> Result<Upload, ApiError> {
    let media = media_type(request.headers());
    if is_json(request.headers()) {
        let mut sequence = new_file(dir)?;
        let mut body = request.into_body().into_data_stream();
        while let Some(chunk) = body.next().await {
            // A chunk to the page cache costs about what copying it does.
            sequence
                .write_all(&chunk.map_err(body_error)?)
                .map_err(|e| upload_error(&e))?;
        }
        Ok(Upload {
            sequence,
            parts: Parts::default(),
        })
    } else if media == "multipart/form-data" {
        receive_form(request, dir).await
    } else {
        Err(ApiError::UnsupportedMedia(format!(
            "a sequence is application/json or multipart/form-data, not {media:?}"
        )))
    }
}

async fn receive_form(request: Request, dir: &Path) -> Result<Upload, ApiError> {
    let mut form = Multipart::from_request(request, &())
        .await
        .map_err(|e| ApiError::Malformed(format!("multipart form: {}", e.body_text())))?;
    let mut sequence = None;
    let mut parts = Parts::default();
    while let Some(mut field) = form.next_field().await.map_err(multipart_error)? {
        let name = field.name().unwrap_or_default().to_string();
        let file_name = field.file_name().map(str::to_string);
        let is_sequence = name == "sequence";
        let file = match (is_sequence, &mut parts.file) {
            (true, _) => sequence.insert(new_file(dir)?),
            (false, Some(file)) => file,
            (false, empty) => empty.insert(new_file(dir)?),
        };
        let mut len = 0;
        while let Some(chunk) = field.chunk().await.map_err(multipart_error)? {
            file.write_all(&chunk).map_err(|e| upload_error(&e))?;
            len += chunk.len();
        }
        if !is_sequence {
            let place = (parts.end, len);
            parts.end += len as u64;
            // An image is found by its part name, or else by its file name.
            if let Some(file_name) = file_name {
                parts.at.entry(file_name).or_insert(place);
            }
            parts.at.insert(name, place);
        }
    }
    let sequence =
        sequence.ok_or_else(|| ApiError::Invalid("the form has no `sequence` part".into()))?;
    Ok(Upload { sequence, parts })
}

fn multipart_error(e: axum::extract::multipart::MultipartError) -> ApiError {
    if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
        ApiError::TooLarge("the upload is bigger than allowed".into())
    } else {
        ApiError::Malformed(format!("multipart form: {}", e.body_text()))
    }
}

/// Reads the sequence from the start, each frame to `each`.
fn read_sequence(
    file: &File,
    each: impl FnMut(Frame) -> Result<(), ApiError>,
) -> Result<SequenceHead, ApiError> {
    let mut file = file;
    file.seek(SeekFrom::Start(0))
        .map_err(|e| upload_error(&e))?;
    let mut de = serde_json::Deserializer::from_reader(BufReader::with_capacity(1 << 16, file));
    let head = match SequenceHead::read(&mut de, each) {
        Ok(head) => head,
        Err(StreamError::Frame(e)) => return Err(e),
        Err(StreamError::Format(_)) => return Err(explain_format(file)),
    };
    de.end().map_err(|e| ApiError::Malformed(e.to_string()))?;
    Ok(head)
}

/// Why the sequence does not parse, with the path of the field: read once
/// more, since tracking the path costs a third of the parse.
fn explain_format(mut file: &File) -> ApiError {
    if let Err(e) = file.seek(SeekFrom::Start(0)) {
        return upload_error(&e);
    }
    let mut de = serde_json::Deserializer::from_reader(BufReader::with_capacity(1 << 16, file));
    let mut track = serde_path_to_error::Track::new();
    let tracked = serde_path_to_error::Deserializer::new(&mut de, &mut track);
    match SequenceHead::read(tracked, |_| Ok::<(), ()>(())) {
        Err(StreamError::Format(e)) => json_error(serde_path_to_error::Error::new(track.path(), e)),
        _ => ApiError::Malformed("the sequence does not parse".into()),
    }
}

/// Turns an upload into a job's input: checks every frame and spools it,
/// an image frame as its encoded bytes (only its header read here).
/// Blocking work.
pub fn job_input(
    upload: Upload,
    app: &AppState,
    smoothing: Smoothing,
) -> Result<JobInput, ApiError> {
    // First the head, and how many frames there are.
    let (mut frames, mut images) = (0, 0);
    let head = read_sequence(&upload.sequence, |frame| {
        frames += 1;
        app.jobs.check_frames(frames)?;
        images += usize::from(frame.image.is_some() || frame.image_base64.is_some());
        Ok(())
    })?;
    let hand = head.validate()?;
    let glove = Glove::from_spec(&head.glove).map_err(|e| ApiError::Invalid(e.to_string()))?;
    if images > 0 {
        images::detector_for(&head.glove)?;
    }
    // Then each frame, ready for the tracker.
    let mut spool = Spool::new(app.jobs.dir())?;
    let mut times = Vec::with_capacity(frames);
    let mut checker = FrameChecker::default();
    let camera = &head.camera;
    read_sequence(&upload.sequence, |mut frame| {
        let i = times.len();
        head.prepare(&mut frame, hand.handedness);
        checker.check(&frame, camera)?;
        let input = if frame.markers.is_some() {
            FrameInput::Observed(frame.observations())
        } else {
            let bytes =
                image_bytes(&frame, &upload.parts).map_err(|e| e.context(format!("frame {i}")))?;
            images::check_size(
                camera,
                &ImageFrame::Encoded(&bytes),
                app.config.max_image_pixels,
            )
            .map_err(|e| e.context(format!("frame {i}")))?;
            FrameInput::Image(bytes.into())
        };
        times.push(frame.t);
        spool.push(&(frame.t, input))
    })?;
    checker.finish()?;
    let marker_model = glove.marker_model(&hand, images > 0);
    let mut tracker = Tracker::new(head.camera.clone(), hand, TrackerConfig::default())
        .with_markers(&glove.markers);
    tracker.set_marker_model(marker_model);
    Ok(JobInput {
        tracker,
        frames: spool,
        times,
        images: (images > 0).then_some(head.glove),
        smoothing,
    })
}

/// An image frame's encoded bytes: inline, or a part of the form.
fn image_bytes(frame: &Frame, parts: &Parts) -> Result<Vec<u8>, ApiError> {
    use base64::Engine;
    match (&frame.image, &frame.image_base64) {
        (_, Some(encoded)) => base64::engine::general_purpose::STANDARD
            .decode(encoded)
            .map_err(|e| ApiError::Malformed(format!("image_base64: {e}"))),
        (Some(path), None) => parts.get(path).unwrap_or_else(|| {
            Err(ApiError::Invalid(format!(
                "image: no form part named {path:?}; upload it as multipart"
            )))
        }),
        (None, None) => Ok(Vec::new()),
    }
}
