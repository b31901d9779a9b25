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
use super::store::{Encoded, Snapshot, SnapshotOf, Store, StoreError};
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

/// The tracker a session with `settings` starts with; camera, hand, layout
/// and glove errors are 422.
pub fn tracker_for(settings: &SessionSettings, config: TrackerConfig) -> Result<Tracker, ApiError> {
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
    Ok(Tracker::new(settings.camera.clone(), hand, config).with_markers(&glove.markers))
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
    /// Where the session's snapshots go, when the service has a shared store.
    store: Option<Arc<Store>>,
    /// A snapshot is staged after every this many frames.
    snapshot_every: u64,
    /// Set when this replica carried the session on from a snapshot.
    pub resumed: Option<Resumed>,
    /// Set when another replica took the session over: its streams close
    /// with 1012 so that their clients reconnect to the new owner.
    pub moved: std::sync::atomic::AtomicBool,
}

/// Where a session taken over from a snapshot was left.
#[derive(Clone, Debug, Serialize, utoipa::ToSchema)]
pub struct Resumed {
    /// The replica that wrote the snapshot.
    pub replica: String,
    /// When the snapshot was written, Unix seconds.
    pub saved_at: f64,
    /// How old the snapshot was when this replica took the session, ms.
    pub age_ms: f64,
    /// Frames the snapshot includes; frames sent after them are the gap.
    pub frames: u64,
    /// Timestamp of the last frame the snapshot includes.
    pub last_t: Option<f64>,
}

#[derive(Default)]
struct Progress {
    /// Timestamp of the last frame accepted, to keep them increasing.
    last_t: Option<f64>,
    last_descriptor: Option<Descriptor>,
    /// The model revision of the tracker last staged in a snapshot.
    model_staged: Option<u64>,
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
        store: Option<(Arc<Store>, u64)>,
    ) -> Result<Session, ApiError> {
        let tracker = tracker_for(&settings, tracker)?;
        let handedness = tracker.hand().handedness;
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
            snapshot_every: store.as_ref().map_or(1, |(_, every)| (*every).max(1)),
            store: store.map(|(store, _)| store),
            resumed: None,
            moved: std::sync::atomic::AtomicBool::new(false),
        })
    }

    /// The session's state as a snapshot for the store; its model part too
    /// when it changed since last staged, or when `whole`.
    fn snapshot(&self, tracker: &Tracker, progress: &mut Progress, whole: bool) -> Option<Encoded> {
        let store = self.store.as_ref()?;
        let revision = tracker.model_revision();
        let encoded = SnapshotOf {
            settings: &self.settings,
            tracker,
            // Frames queued but not yet fitted are not in it.
            last_t: progress.last_descriptor.as_ref().map(|d| d.t),
            last_descriptor: progress.last_descriptor.as_ref(),
            replica: &store.config.replica,
            with_model: whole || progress.model_staged != Some(revision),
        }
        .encode();
        match encoded {
            Ok(encoded) => {
                progress.model_staged = Some(revision);
                Some(encoded)
            }
            Err(e) => {
                tracing::warn!(session = %self.id, error = %e, "the session cannot be snapshotted");
                None
            }
        }
    }

    /// Stages a snapshot every `snapshot_every` frames.
    fn stage_snapshot(&self, tracker: &Tracker, progress: &mut Progress) {
        // A session that left this replica writes nothing more.
        if let Some(store) = &self.store
            && tracker.frames() % self.snapshot_every == 0
            && !self.removed.is_cancelled()
        {
            let start = Instant::now();
            if let Some(encoded) = self.snapshot(tracker, progress, false) {
                metrics::histogram!("glovetrack_snapshot_encode_seconds")
                    .record(start.elapsed().as_secs_f64());
                store.stage(&self.id, encoded);
            }
        }
    }

    /// Carries a session on from its snapshot.
    fn restore(&mut self, snapshot: Snapshot) {
        let now = super::store::unix_now();
        self.resumed = Some(Resumed {
            replica: snapshot.replica,
            saved_at: snapshot.saved_at,
            age_ms: ((now - snapshot.saved_at) * 1e3).max(0.0),
            frames: snapshot.tracker.frames(),
            last_t: snapshot.last_t,
        });
        *self.tracker.get_mut().unwrap_or_else(|e| e.into_inner()) = snapshot.tracker;
        let progress = self.progress.get_mut().unwrap_or_else(|e| e.into_inner());
        progress.last_t = snapshot.last_t;
        progress.last_descriptor = snapshot.last_descriptor;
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
            let tracker = lock(&session.tracker);
            let mut progress = lock(&session.progress);
            match &result {
                Ok(d) => {
                    progress.last_descriptor = Some(d.clone());
                    // Staged before the answer goes out.
                    session.stage_snapshot(&tracker, &mut progress);
                }
                // A frame that came to nothing does not move the clock,
                // unless a later one has already been taken.
                Err(_) if progress.last_t == Some(t) => progress.last_t = before,
                Err(_) => {}
            }
            drop((progress, tracker));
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

    /// What the tracker has measured of the glove (image frames only).
    pub fn glove_measurement(&self) -> Option<glovetrack_core::track::GloveMeasurement> {
        lock(&self.tracker).glove_measurement()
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
    /// The shared store and how many frames go between snapshots.
    store: Option<(Arc<Store>, u64)>,
    /// One lock per session being taken over, so that two requests for it
    /// do not restore it twice.
    restoring: Mutex<HashMap<String, Arc<tokio::sync::Mutex<()>>>>,
}

/// Why a session left this replica.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Departure {
    /// Deleted, or expired.
    Removed,
    /// Another replica holds it now.
    Moved,
}

impl SessionRegistry {
    pub fn new(
        max: usize,
        queue_depth: usize,
        tracker: TrackerConfig,
        store: Option<(Arc<Store>, u64)>,
    ) -> SessionRegistry {
        SessionRegistry {
            sessions: Mutex::new(HashMap::new()),
            max,
            queue_depth,
            tracker,
            store,
            restoring: Mutex::new(HashMap::new()),
        }
    }

    pub fn store(&self) -> Option<&Arc<Store>> {
        self.store.as_ref().map(|(store, _)| store)
    }

    fn insert(&self, session: Arc<Session>) -> Result<Arc<Session>, ApiError> {
        let mut sessions = lock(&self.sessions);
        if sessions.len() >= self.max {
            return Err(ApiError::Unavailable(format!(
                "the service holds its maximum of {} sessions; delete one or try again later",
                self.max
            )));
        }
        sessions.insert(session.id.clone(), session.clone());
        metrics::gauge!("glovetrack_sessions").set(sessions.len() as f64);
        Ok(session)
    }

    /// Creates a session; 422 for bad settings, 503 at the cap. With a
    /// store, its first snapshot (and so its lease) is written before the
    /// answer, so any replica can find it.
    pub async fn create(
        &self,
        settings: SessionSettings,
        pool: &WorkerPool,
        share: Share,
    ) -> Result<Arc<Session>, ApiError> {
        let id = uuid::Uuid::new_v4().simple().to_string();
        let session = self.insert(Arc::new(Session::new(
            id.clone(),
            settings,
            self.tracker.clone(),
            pool.lane(self.queue_depth),
            share,
            self.store.clone(),
        )?))?;
        if let Some(store) = self.store() {
            let first =
                session.snapshot(&lock(&session.tracker), &mut lock(&session.progress), true);
            if let Some(first) = first
                && let Err(e) = store.save(&id, &first).await
            {
                // The session works here; it cannot move until a save succeeds.
                tracing::warn!(session = %id, error = %e, "the new session's snapshot was not written");
                store.stage(&id, first);
            }
        }
        Ok(session)
    }

    /// The session with this id, or 404. Looking does not count as use.
    pub fn get(&self, id: &str) -> Result<Arc<Session>, ApiError> {
        let session = lock(&self.sessions).get(id).cloned();
        session.ok_or_else(|| ApiError::NotFound(format!("no session {id:?}")))
    }

    /// The session with this id: held here, or taken over from the store
    /// (waiting out a dead owner's lease). 404 if neither has it.
    pub async fn find(
        &self,
        id: &str,
        pool: &WorkerPool,
        share: impl FnOnce() -> Result<Share, ApiError>,
    ) -> Result<Arc<Session>, ApiError> {
        if let Ok(session) = self.get(id) {
            return Ok(session);
        }
        let Some(store) = self.store() else {
            return self.get(id);
        };
        let gate = lock(&self.restoring)
            .entry(id.to_string())
            .or_default()
            .clone();
        let _restoring = gate.lock().await;
        let found = async {
            // Another request may have taken it over while this one waited.
            if let Ok(session) = self.get(id) {
                return Ok(session);
            }
            let snapshot = match store.take_over(id).await {
                Ok(Some(snapshot)) => snapshot,
                Ok(None) => return Err(ApiError::NotFound(format!("no session {id:?}"))),
                Err(e @ StoreError::Held(..)) => {
                    return Err(ApiError::Unavailable(format!("{e}; try again later")));
                }
                Err(e) => return Err(ApiError::Unavailable(e.to_string())),
            };
            let restored = self.restored(id, snapshot, pool, share()?);
            if restored.is_err() {
                let _ = store.release(id).await;
            }
            restored
        }
        .await;
        lock(&self.restoring).remove(id);
        found
    }

    /// A session carried on from its snapshot, added here. Not async: the
    /// session is large and is built in place on the heap.
    fn restored(
        &self,
        id: &str,
        snapshot: Box<Snapshot>,
        pool: &WorkerPool,
        share: Share,
    ) -> Result<Arc<Session>, ApiError> {
        let mut session = Box::new(Session::new(
            id.to_string(),
            snapshot.settings.clone(),
            self.tracker.clone(),
            pool.lane(self.queue_depth),
            share,
            self.store.clone(),
        )?);
        session.restore(*snapshot);
        tracing::info!(session = %id, from = ?session.resumed.as_ref().map(|r| &r.replica), "took the session over");
        self.insert(Arc::from(session))
    }

    /// Takes a session off this replica (its pending frames dropped, its
    /// streams closed); `None` if it is not here.
    fn depart(&self, id: &str, why: Departure) -> Option<Arc<Session>> {
        let mut sessions = lock(&self.sessions);
        let session = sessions.remove(id)?;
        metrics::gauge!("glovetrack_sessions").set(sessions.len() as f64);
        drop(sessions);
        session.lane.clear();
        if why == Departure::Moved {
            session.moved.store(true, Ordering::Relaxed);
        }
        session.removed.cancel();
        Some(session)
    }

    /// Deletes a session, here and in the store; 404 if neither has it.
    pub async fn remove(&self, id: &str) -> Result<(), ApiError> {
        let here = self.depart(id, Departure::Removed).is_some();
        let Some(store) = self.store() else {
            return if here {
                Ok(())
            } else {
                Err(ApiError::NotFound(format!("no session {id:?}")))
            };
        };
        let stored = store.exists(id).await.unwrap_or(false);
        if !here && !stored {
            return Err(ApiError::NotFound(format!("no session {id:?}")));
        }
        store
            .delete(id)
            .await
            .map_err(|e| ApiError::Unavailable(e.to_string()))
    }

    /// Drops sessions another replica now holds.
    pub fn moved(&self, ids: &[String]) {
        for id in ids {
            if self.depart(id, Departure::Moved).is_some() {
                tracing::info!(session = %id, "another replica holds the session now");
            }
        }
    }

    /// Stages a snapshot of each of these sessions now (the store lost them).
    pub fn snapshot_again(&self, ids: &[String]) {
        for id in ids {
            if let Ok(session) = self.get(id)
                && let Some(store) = &session.store
                && let Some(whole) =
                    session.snapshot(&lock(&session.tracker), &mut lock(&session.progress), true)
            {
                store.stage(id, whole);
            }
        }
    }

    /// Ids of the sessions held here.
    pub fn ids(&self) -> Vec<String> {
        lock(&self.sessions).keys().cloned().collect()
    }

    /// Removes sessions idle for longer than `idle` with no stream
    /// attached; returns their ids (for the store to forget).
    pub fn expire(&self, idle: Duration) -> Vec<String> {
        let mut sessions = lock(&self.sessions);
        let mut gone = Vec::new();
        sessions.retain(|id, s| {
            let keep = s.streams() > 0 || s.idle_for() < idle;
            if !keep {
                gone.push(id.clone());
            }
            keep
        });
        metrics::gauge!("glovetrack_sessions").set(sessions.len() as f64);
        gone
    }

    pub fn len(&self) -> usize {
        lock(&self.sessions).len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}
