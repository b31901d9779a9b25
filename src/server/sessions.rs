//! Tracking sessions: each holds one tracker (camera, hand, glove and the
//! prediction history) and one worker lane, so its frames are fitted in order.

use std::collections::HashMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use base64::Engine;
use glovetrack_core::json::from_object;
use glovetrack_core::layout::Layout;
use glovetrack_core::sequence::{GloveSpec, HandSpec};
use glovetrack_core::{Camera, Descriptor, Frame, Handedness, Observation, Tracker, TrackerConfig};
use serde::{Deserialize, Serialize};

use super::error::ApiError;
use super::images::{self, ImageFrame, OwnedImage};
use super::shares::Share;
use super::workers::{Lane, Overflow, SubmitError, WorkerPool};

/// What a session is created from: `{camera, hand?, glove?}`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SessionSettings {
    #[serde(deserialize_with = "from_object")]
    pub camera: Camera,
    #[serde(default, deserialize_with = "from_object")]
    pub hand: HandSpec,
    #[serde(default)]
    pub glove: GloveSpec,
    /// How descriptors are written unless a request asks otherwise.
    #[serde(default)]
    pub layout: Layout,
    /// MediaPipe saw the camera image mirrored (as a sequence's `mediapipe_mirrored`).
    #[serde(default)]
    pub mediapipe_mirrored: bool,
}

/// `layout` if it describes single frames; a recording layout is 422.
pub fn frame_layout(layout: Layout) -> Result<Layout, ApiError> {
    if layout.is_recording() {
        return Err(ApiError::Invalid(format!(
            "layout: {} describes a whole recording; a frame is native, webxr, openxr or mediapipe",
            layout.name()
        )));
    }
    Ok(layout)
}

/// Where a frame came from, for the metrics.
#[derive(Copy, Clone, Debug)]
pub enum FrameSource {
    Rest,
    Stream,
    Job,
}

impl FrameSource {
    fn name(self) -> &'static str {
        match self {
            FrameSource::Rest => "rest",
            FrameSource::Stream => "stream",
            FrameSource::Job => "job",
        }
    }
}

/// One live session.
pub struct Session {
    pub id: String,
    /// The hand's side, which picks a MediaPipe result's hand.
    handedness: Handedness,
    pub settings: SessionSettings,
    tracker: Mutex<Tracker>,
    /// Built on the first image frame: its colour lookup is larger than a
    /// whole idle session.
    detector: Mutex<Option<glovetrack_core::detect::Detector>>,
    progress: Mutex<Progress>,
    lane: Arc<Lane>,
    touched: Mutex<Instant>,
    streams: AtomicUsize,
    /// Cancelled when the session is deleted, so its streams close.
    pub removed: tokio_util::sync::CancellationToken,
    /// The creator's place among its share of sessions, while the session lives.
    _share: Share,
}

#[derive(Default)]
struct Progress {
    /// Timestamp of the last frame accepted, to keep them increasing.
    last_t: Option<f64>,
    last_descriptor: Option<Descriptor>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // Fits run under catch_unwind, so a poisoned lock holds consistent data.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// What a queued frame brings to its worker.
pub enum FrameInput {
    /// Marker candidates, ready to fit.
    Markers(Vec<Observation>),
    /// An image whose markers the worker detects first.
    Image(OwnedImage),
}

/// Runs one fit, turning a panic in the tracker into an error and resetting
/// the tracker (its state may be half-updated) so the session goes on.
pub fn fit_frame(
    tracker: &mut Tracker,
    t: f64,
    observations: &[Observation],
    source: FrameSource,
) -> Result<Descriptor, ApiError> {
    let start = Instant::now();
    let result = catch_unwind(AssertUnwindSafe(|| tracker.track(t, observations)));
    metrics::histogram!("glovetrack_fit_seconds").record(start.elapsed().as_secs_f64());
    match result {
        Ok(descriptor) => {
            metrics::counter!("glovetrack_frames_total", "source" => source.name(), "outcome" => "fitted").increment(1);
            Ok(descriptor)
        }
        Err(panic) => {
            metrics::counter!("glovetrack_frames_total", "source" => source.name(), "outcome" => "failed").increment(1);
            *tracker = tracker.fresh();
            let why = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown cause".into());
            Err(ApiError::Internal(format!(
                "the fit of the frame at t={t} failed: {why}"
            )))
        }
    }
}

impl Session {
    /// Settings are checked here: camera and hand errors are 422.
    fn new(
        id: String,
        settings: SessionSettings,
        tracker: TrackerConfig,
        lane: Arc<Lane>,
        share: Share,
    ) -> Result<Session, ApiError> {
        settings
            .camera
            .validate()
            .map_err(|e| ApiError::Invalid(format!("camera: {e}")))?;
        let hand = settings
            .hand
            .geometry()
            .map_err(|e| ApiError::Invalid(format!("hand: {e}")))?;
        frame_layout(settings.layout)?;
        // The glove is checked now, its detector built when an image comes.
        let glove = glovetrack_core::detect::Glove::from_spec(&settings.glove)
            .map_err(|e| ApiError::Invalid(e.to_string()))?;
        let handedness = hand.handedness;
        let tracker =
            Tracker::new(settings.camera.clone(), hand, tracker).with_markers(&glove.markers);
        Ok(Session {
            id,
            handedness,
            settings,
            tracker: Mutex::new(tracker),
            detector: Mutex::new(None),
            progress: Mutex::new(Progress::default()),
            lane,
            touched: Mutex::new(Instant::now()),
            streams: AtomicUsize::new(0),
            removed: tokio_util::sync::CancellationToken::new(),
            _share: share,
        })
    }

    /// Queues the fit of one frame (and the detection of its markers when it
    /// is an image). `deliver` gets the result on a worker thread, in frame
    /// order. Returns how many older pending frames were dropped to make room
    /// (only with [`Overflow::DropOldest`]).
    pub fn submit(
        self: &Arc<Self>,
        t: f64,
        input: FrameInput,
        overflow: Overflow,
        source: FrameSource,
        deliver: impl FnOnce(Result<Descriptor, ApiError>) + Send + 'static,
    ) -> Result<usize, ApiError> {
        self.touch();
        let mut progress = lock(&self.progress);
        if let Some(last) = progress.last_t
            && t <= last
        {
            return Err(ApiError::Invalid(format!(
                "t: timestamps must increase ({t} follows {last})"
            )));
        }
        let session = self.clone();
        let before = progress.last_t;
        let work = Box::new(move || {
            let result = match input {
                FrameInput::Markers(observations) => Ok(observations),
                FrameInput::Image(image) => session.detect(&image.view()),
            }
            .and_then(|observations| {
                fit_frame(&mut lock(&session.tracker), t, &observations, source)
            });
            let mut progress = lock(&session.progress);
            match &result {
                Ok(d) => progress.last_descriptor = Some(d.clone()),
                // A frame that came to nothing does not move the clock,
                // unless a later one has already been taken.
                Err(_) if progress.last_t == Some(t) => progress.last_t = before,
                Err(_) => {}
            }
            drop(progress);
            deliver(result);
        });
        let dropped = self.lane.submit(work, overflow).map_err(|e| match e {
            SubmitError::LaneFull(_) => ApiError::TooManyRequests(e.to_string()),
            SubmitError::PoolFull(_) | SubmitError::Stopping => {
                ApiError::Unavailable(e.to_string())
            }
        })?;
        if dropped > 0 {
            metrics::counter!("glovetrack_frames_total", "source" => source.name(), "outcome" => "dropped")
                .increment(dropped as u64);
        }
        progress.last_t = Some(t);
        Ok(dropped)
    }

    /// The camera frames of this session are checked against.
    pub fn camera(&self) -> &Camera {
        &self.settings.camera
    }

    /// The layout a request asks for, else the session's.
    pub fn layout(&self, asked: Option<Layout>) -> Result<Layout, ApiError> {
        frame_layout(asked.unwrap_or(self.settings.layout))
    }

    /// The marker candidates of an image frame (its size already checked),
    /// with this session's glove.
    fn detect(&self, image: &ImageFrame<'_>) -> Result<Vec<Observation>, ApiError> {
        let start = Instant::now();
        let mut slot = lock(&self.detector);
        let detector = match &mut *slot {
            Some(d) => d,
            empty => {
                let detector = images::detector_for(&self.settings.glove)?;
                // From the first image on, markers are the detector's centroids of surface paint.
                let mut tracker = lock(&self.tracker);
                let markers = detector.glove().marker_model(tracker.hand(), true);
                tracker.set_marker_model(markers);
                empty.insert(detector)
            }
        };
        let found = images::decode_and_detect(detector, image);
        metrics::histogram!("glovetrack_detect_seconds").record(start.elapsed().as_secs_f64());
        found
    }

    /// What a JSON frame brings: its markers, or a base64 image checked
    /// against the limits and left for the worker to detect in. `hint` ends
    /// the error of a frame that has neither.
    pub fn frame_input(
        &self,
        mut frame: Frame,
        max_pixels: u64,
        hint: &str,
    ) -> Result<(f64, FrameInput), ApiError> {
        frame.validate(self.camera(), None)?;
        frame.resolve_landmarks(
            self.camera(),
            self.handedness,
            self.settings.mediapipe_mirrored,
        );
        if frame.markers.is_some() {
            return Ok((frame.t, FrameInput::Markers(frame.observations())));
        }
        let Some(encoded) = &frame.image_base64 else {
            return Err(ApiError::Invalid(format!(
                "image: a live frame carries markers or image_base64; {hint}"
            )));
        };
        let bytes = base64::engine::general_purpose::STANDARD
            .decode(encoded)
            .map_err(|e| ApiError::Malformed(format!("image_base64: {e}")))?;
        self.image_input(frame.t, OwnedImage::Encoded(bytes.into()), max_pixels)
    }

    /// An image frame at `t`, checked against the limits, for the worker.
    pub fn image_input(
        &self,
        t: f64,
        image: OwnedImage,
        max_pixels: u64,
    ) -> Result<(f64, FrameInput), ApiError> {
        if !t.is_finite() {
            return Err(ApiError::Invalid(
                "t: must be a finite number of seconds".into(),
            ));
        }
        images::check_size(self.camera(), &image.view(), max_pixels)?;
        Ok((t, FrameInput::Image(image)))
    }

    /// Frames tracked so far.
    pub fn frames(&self) -> u64 {
        lock(&self.tracker).frames()
    }

    /// The hand as the tracker models it now (its proportions may be learned).
    pub fn hand(&self) -> glovetrack_core::HandGeometry {
        lock(&self.tracker).hand().clone()
    }

    pub fn last_descriptor(&self) -> Option<Descriptor> {
        lock(&self.progress).last_descriptor.clone()
    }

    /// Frames waiting for a worker.
    pub fn queued(&self) -> usize {
        self.lane.pending()
    }

    /// WebSocket streams attached now.
    pub fn streams(&self) -> usize {
        self.streams.load(Ordering::Relaxed)
    }

    fn touch(&self) {
        *lock(&self.touched) = Instant::now();
    }

    fn idle_for(&self) -> Duration {
        lock(&self.touched).elapsed()
    }

    /// Marks a stream as attached until the guard is dropped; an attached
    /// session never expires.
    pub fn attach(self: &Arc<Self>) -> StreamGuard {
        self.streams.fetch_add(1, Ordering::Relaxed);
        metrics::gauge!("glovetrack_stream_connections").increment(1.0);
        self.touch();
        StreamGuard(self.clone())
    }
}

/// Keeps a session marked as streamed (see [`Session::attach`]).
pub struct StreamGuard(Arc<Session>);

impl Drop for StreamGuard {
    fn drop(&mut self) {
        self.0.streams.fetch_sub(1, Ordering::Relaxed);
        metrics::gauge!("glovetrack_stream_connections").decrement(1.0);
        self.0.touch();
    }
}

/// All live sessions, at most `max`.
pub struct SessionRegistry {
    sessions: Mutex<HashMap<String, Arc<Session>>>,
    max: usize,
    queue_depth: usize,
    /// Tuning of every session's tracker.
    tracker: TrackerConfig,
}

impl SessionRegistry {
    pub fn new(max: usize, queue_depth: usize, tracker: TrackerConfig) -> SessionRegistry {
        SessionRegistry {
            sessions: Mutex::new(HashMap::new()),
            max,
            queue_depth,
            tracker,
        }
    }

    /// Creates a session; 422 for bad settings, 503 at the cap.
    pub fn create(
        &self,
        settings: SessionSettings,
        pool: &WorkerPool,
        share: Share,
    ) -> Result<Arc<Session>, ApiError> {
        let id = uuid::Uuid::new_v4().simple().to_string();
        let session = Arc::new(Session::new(
            id.clone(),
            settings,
            self.tracker.clone(),
            pool.lane(self.queue_depth),
            share,
        )?);
        let mut sessions = lock(&self.sessions);
        if sessions.len() >= self.max {
            return Err(ApiError::Unavailable(format!(
                "the service holds its maximum of {} sessions; delete one or try again later",
                self.max
            )));
        }
        sessions.insert(id, session.clone());
        metrics::gauge!("glovetrack_sessions").set(sessions.len() as f64);
        Ok(session)
    }

    /// The session with this id, or 404. Looking does not count as use.
    pub fn get(&self, id: &str) -> Result<Arc<Session>, ApiError> {
        let session = lock(&self.sessions).get(id).cloned();
        session.ok_or_else(|| ApiError::NotFound(format!("no session {id:?}")))
    }

    /// Removes a session and its pending frames, or 404.
    pub fn remove(&self, id: &str) -> Result<(), ApiError> {
        let mut sessions = lock(&self.sessions);
        let session = sessions
            .remove(id)
            .ok_or_else(|| ApiError::NotFound(format!("no session {id:?}")))?;
        metrics::gauge!("glovetrack_sessions").set(sessions.len() as f64);
        drop(sessions);
        session.lane.clear();
        session.removed.cancel();
        Ok(())
    }

    /// Removes sessions idle for longer than `idle` with no stream attached.
    pub fn expire(&self, idle: Duration) -> usize {
        let mut sessions = lock(&self.sessions);
        let before = sessions.len();
        sessions.retain(|_, s| s.streams() > 0 || s.idle_for() < idle);
        metrics::gauge!("glovetrack_sessions").set(sessions.len() as f64);
        before - sessions.len()
    }

    pub fn len(&self) -> usize {
        lock(&self.sessions).len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}
