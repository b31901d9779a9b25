//! Sequence jobs: a whole uploaded sequence fitted on the worker pool in
//! steps of a few frames, so jobs and live sessions share the workers fairly.
//! Finished jobs are kept for the configured retention time. A job's
//! descriptors go to a file of its own as they are fitted, so a long
//! recording never sits in memory; downloads stream from that file.

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use axum::body::Body;
use glovetrack_core::detect::Detector;
use glovetrack_core::layout::{Layout, RecordingWriter};
use glovetrack_core::sequence::GloveSpec;
use glovetrack_core::track::{
    PassFrame, Smoothing, SteadyFrame, combine_frame, reversed_time, steady_frame, steady_poses,
};
use glovetrack_core::{Camera, Descriptor, HandGeometry, Observation, Tracker};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::error::ApiError;
use super::images::{self, ImageFrame};
use super::sessions::{FrameSource, fit_frame};
use super::shares::Share;
use super::spool::{ReadAt, Spool, spool_error};
use super::workers::{Lane, Overflow, SubmitError, WorkerPool};

/// Frames fitted per work item before the job yields its worker.
const FRAMES_PER_STEP: usize = 8;

/// Where a job stands.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum JobState {
    Queued,
    Running,
    Done,
    Failed,
}

/// What `GET /v1/jobs/{id}` answers.
#[derive(Clone, Debug, Serialize, ToSchema)]
#[schema(example = json!({"id": "5f0c9a3e2b7d4e1f8a6b3c2d1e0f9a8b", "state": "running", "progress": 0.4,
    "frames": 40, "frames_done": 16}))]
pub struct JobStatus {
    pub id: String,
    pub state: JobState,
    /// Share of frames fitted, 0 to 1.
    pub progress: f64,
    /// Frames in the sequence.
    pub frames: usize,
    pub frames_done: usize,
    /// Why the job failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// The frames of a job, ready for the tracker.
pub struct JobInput {
    /// A tracker set up for the sequence: camera, hand, glove.
    pub tracker: Tracker,
    /// Each frame's time and what it holds, in order.
    pub frames: Spool<(f64, FrameInput)>,
    /// The frames' timestamps.
    pub times: Vec<f64>,
    /// The glove the image frames show; `None` when there are none.
    pub images: Option<GloveSpec>,
    /// How much of the recording each frame draws on.
    pub smoothing: Smoothing,
}

/// What a frame of a job holds until it is fitted.
#[derive(Debug, Serialize, Deserialize)]
pub enum FrameInput {
    /// Points, as the tracker takes them.
    Observed(Vec<Observation>),
    /// An encoded image, detected on the job's lane before the fits.
    Image(bytes::Bytes),
}

impl JobInput {
    /// Steps of work the job takes: detecting its images, measuring the
    /// glove (steadied jobs that learn it), then one fit per frame and pass.
    pub fn work(&self) -> usize {
        let n = self.frames.len();
        let detecting = if self.images.is_some() { n } else { 0 };
        detecting
            + self.measuring()
            + n * if self.smoothing == Smoothing::Passes {
                2
            } else {
                1
            }
    }

    fn measuring(&self) -> usize {
        if self.smoothing == Smoothing::Steadied && self.tracker.learns_glove() {
            self.frames.len()
        } else {
            0
        }
    }
}

/// One uploaded sequence being fitted.
pub struct Job {
    pub id: String,
    /// The sequence's camera, for the layouts that need it.
    camera: Camera,
    /// The frames' timestamps (a BVH download's frame time).
    times: Vec<f64>,
    /// The file the descriptors are written to, one JSON document a line
    /// (a handle for readers); `None` when they go to the shared store.
    results_file: Option<File>,
    frames: usize,
    /// Frame fits the job needs: one per frame, two when smoothed.
    work: usize,
    cancelled: AtomicBool,
    progress: Mutex<Progress>,
    /// The uploader's place among its share of jobs, while the job is kept
    /// (a job taken from the shared queue has none here).
    _share: Option<Share>,
}

/// Where a job's descriptors go.
pub enum Results {
    /// A file of this replica's.
    File(BufWriter<File>),
    /// The shared store, in chunks of whole lines.
    Store(Box<super::queue::StoredResults>),
}

impl Results {
    fn write_line(&mut self, line: &[u8]) -> Result<(), ApiError> {
        match self {
            Results::File(f) => f
                .write_all(line)
                .map_err(|e| ApiError::Internal(format!("job results: {e}"))),
            Results::Store(r) => r.write_line(line),
        }
    }

    /// Makes what is written readable.
    fn flush(&mut self) -> Result<(), ApiError> {
        match self {
            Results::File(f) => f
                .flush()
                .map_err(|e| ApiError::Internal(format!("job results: {e}"))),
            // Only whole chunks are readable while the job runs.
            Results::Store(_) => Ok(()),
        }
    }
}

struct Progress {
    state: JobState,
    /// Frame fits done, of [`Job::work`].
    done: usize,
    /// Where results go while the job runs.
    results: Option<Results>,
    /// Bytes written to it, and the most it may take.
    result_bytes: u64,
    max_result_bytes: u64,
    /// The hand as the tracker ended with it, once done (for BVH).
    hand: Option<HandGeometry>,
    error: Option<String>,
    finished: Option<Instant>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl JobStatus {
    /// The status of a job of `frames` frames that needs `work` fits and
    /// has `done` of them.
    pub fn of(
        id: &str,
        state: JobState,
        frames: usize,
        work: usize,
        done: usize,
        error: Option<String>,
    ) -> JobStatus {
        JobStatus {
            id: id.to_string(),
            state,
            progress: if work == 0 {
                1.0
            } else {
                done as f64 / work as f64
            },
            frames,
            frames_done: done * frames / work.max(1),
            error,
        }
    }
}

impl Job {
    pub fn status(&self) -> JobStatus {
        let p = lock(&self.progress);
        JobStatus::of(
            &self.id,
            p.state,
            self.frames,
            self.work,
            p.done,
            p.error.clone(),
        )
    }

    /// The descriptors in `layout` from frame `from` on, with their media
    /// type, streamed from the job's file: JSON Lines, or once done one BVH
    /// or CSV document. While the job runs, and only if `from` is given, the
    /// JSON layouts give the frames written so far (a causal job writes each
    /// as it is fitted; a steadied or smoothed one writes all at the end);
    /// otherwise a job not done, and a failed one, is 409.
    pub fn download(
        &self,
        layout: Layout,
        from: Option<usize>,
    ) -> Result<(&'static str, Body), ApiError> {
        let mut p = lock(&self.progress);
        let hand = match p.state {
            JobState::Done => Some(p.hand.clone().ok_or_else(|| {
                ApiError::Internal(format!("job {} is done without a hand", self.id))
            })?),
            JobState::Failed => {
                return Err(ApiError::Conflict(format!(
                    "job {} failed: {}",
                    self.id,
                    p.error.as_deref().unwrap_or("unknown cause")
                )));
            }
            _ if layout.is_recording() || from.is_none() => {
                return Err(ApiError::Conflict(format!(
                    "job {} is not done yet; poll GET /v1/jobs/{} (or read a causal job's \
                     frames so far with ?from=N)",
                    self.id, self.id
                )));
            }
            _ => None,
        };
        // Only whole lines: what is flushed so far.
        if let Some(results) = p.results.as_mut() {
            results.flush()?;
        }
        let written = p.result_bytes;
        drop(p);
        let file = self.results_file.as_ref().ok_or_else(|| {
            ApiError::Internal(format!("job {} keeps its results in the store", self.id))
        })?;
        // An open file stays readable if the job is removed meanwhile.
        let file = file
            .try_clone()
            .map_err(|e| ApiError::Internal(format!("job {} results: {e}", self.id)))?;
        let writer = download_writer(layout, &self.camera, hand, &self.times);
        let file = std::io::Read::take(ReadAt::new(file, 0), written);
        Ok((
            layout.media_type(),
            convert_streaming(file, from.unwrap_or(0), writer),
        ))
    }

    fn finish(&self, state: JobState, error: Option<String>) {
        let mut p = lock(&self.progress);
        let hand = p.hand.clone();
        let flushed = match p.results.take() {
            None => Ok(()),
            Some(Results::File(mut f)) => f.flush().map_err(|e| e.to_string()),
            Some(Results::Store(r)) => r.finish(state, error.as_deref(), hand.as_ref(), p.done),
        };
        let (state, error) = match flushed {
            Err(e) if state == JobState::Done => (JobState::Failed, Some(e)),
            _ => (state, error),
        };
        p.state = state;
        p.error = error;
        p.finished = Some(Instant::now());
        let outcome = if state == JobState::Done {
            "done"
        } else {
            "failed"
        };
        metrics::counter!("glovetrack_jobs_total", "outcome" => outcome).increment(1);
    }

    fn expired(&self, retention: Duration) -> bool {
        lock(&self.progress)
            .finished
            .is_some_and(|f| f.elapsed() >= retention)
    }
}

/// The state a job carries from one step to the next.
struct Run {
    tracker: Tracker,
    /// The frames, in a file of the job's own while it waits and runs.
    frames: Spool<(f64, FrameInput)>,
    /// The last frame's time.
    last_t: f64,
    /// Steps done so far: detecting the images, the pass that measures the
    /// glove (steadied image jobs), the forward pass, then (smoothed) the
    /// backward one.
    next: usize,
    /// While the images are detected: the detector and the frames so far.
    detecting: Option<Detecting>,
    /// Frames detected (0: none had to be).
    detected: usize,
    /// Frames of the pass that measures the glove (0: none).
    measuring: usize,
    /// When smoothed, the passes so far; `None` for a causal job.
    passes: Option<Passes>,
    /// The descriptors held back to be steadied; `None` when
    /// each is written as it is fitted.
    held: Option<Held>,
}

/// A smoothed job's two passes while it runs, each in a file beside the
/// results: a long recording's passes are not held in memory.
struct Passes {
    ahead: Spool<PassFrame>,
    /// In the order fitted: the last frame first.
    behind: Spool<PassFrame>,
}

/// A job's images being detected, each frame on the job's lane.
struct Detecting {
    detector: Detector,
    max_pixels: u64,
    /// The frames so far with their images detected.
    frames: Spool<(f64, FrameInput)>,
}

impl Detecting {
    /// Detects frame `k`'s image, if it is one, and keeps its points.
    fn observe(
        &mut self,
        camera: &Camera,
        k: usize,
        (t, frame): (f64, FrameInput),
    ) -> Result<(), ApiError> {
        let observations = match frame {
            FrameInput::Observed(o) => o,
            FrameInput::Image(bytes) => images::detect_markers(
                camera,
                &mut self.detector,
                &ImageFrame::Encoded(&bytes),
                self.max_pixels,
            )
            .map_err(|e| e.context(format!("frame {k}")))?,
        };
        self.frames.push(&(t, FrameInput::Observed(observations)))
    }
}

impl Run {
    fn work(&self) -> usize {
        self.detected
            + self.measuring
            + self.frames.len() * if self.passes.is_some() { 2 } else { 1 }
    }

    /// Frame `k`'s time and points.
    fn observed(&mut self, k: usize) -> Result<(f64, Vec<Observation>), ApiError> {
        match self.frames.read_at(k)? {
            (t, FrameInput::Observed(observations)) => Ok((t, observations)),
            (_, FrameInput::Image(_)) => Err(spool_error(format!("frame {k} is not detected"))),
        }
    }

    /// Takes the next step: detects a frame's image, or fits the next frame
    /// of the current pass; a causal job's descriptor is ready at once and
    /// returned.
    fn fit_next(&mut self) -> Result<Option<Descriptor>, ApiError> {
        let n = self.frames.len();
        let k = self.next;
        self.next += 1;
        if let Some(detecting) = &mut self.detecting {
            detecting.observe(self.tracker.camera(), k, self.frames.read_at(k)?)?;
            if k + 1 == n {
                let detected = self.detecting.take().unwrap_or_else(|| unreachable!());
                self.frames = detected.frames;
            }
            return Ok(None);
        }
        let k = k - self.detected;
        if k < self.measuring {
            // As `track_recording`: the glove measured first, then tracked with.
            let (t, observations) = self.observed(k)?;
            fit_frame(&mut self.tracker, t, &observations, FrameSource::Job)?;
            if k + 1 == self.measuring {
                self.tracker = self.tracker.fresh();
            }
            return Ok(None);
        }
        let k = k - self.measuring;
        if self.passes.is_none() {
            let (t, observations) = self.observed(k)?;
            let d = fit_frame(&mut self.tracker, t, &observations, FrameSource::Job)?;
            return Ok(match &mut self.held {
                Some(held) => {
                    held.push(&d)?;
                    None
                }
                None => Some(d),
            });
        }
        if k == n {
            // The backward pass starts with no motion known, and with what the
            // forward pass learned of the hand (as `track_smoothed`).
            self.tracker = self.tracker.fresh();
        }
        let (t, observations) = self.observed(if k < n { k } else { 2 * n - 1 - k })?;
        let t = if k < n {
            t
        } else {
            reversed_time(self.last_t, t)
        };
        let d = fit_frame(&mut self.tracker, t, &observations, FrameSource::Job)?;
        let passes = self.passes.as_mut().unwrap_or_else(|| unreachable!());
        let pass = if k < n {
            &mut passes.ahead
        } else {
            &mut passes.behind
        };
        pass.push(&PassFrame::after(&self.tracker, d))?;
        Ok(None)
    }

    /// Once every fit is done, the descriptors held back, steadied or
    /// smoothed (as `track_recording`), each given to `emit` in order.
    fn finish(
        &mut self,
        mut emit: impl FnMut(&Descriptor) -> Result<(), ApiError>,
    ) -> Result<(), ApiError> {
        if let Some(Passes {
            mut ahead,
            mut behind,
        }) = self.passes.take()
        {
            // Combined frame by frame, then steadied as a steadied job is.
            let n = self.frames.len();
            let mut ahead = ahead.read_all()?;
            for k in 0..n {
                let a = ahead
                    .next()
                    .ok_or_else(|| spool_error("a frame is missing"))??;
                let (_, observations) = self.observed(k)?;
                let b = behind.read_at(n - 1 - k)?;
                let combined = combine_frame(&self.tracker, a, b, &observations);
                let held = self
                    .held
                    .as_mut()
                    .ok_or_else(|| spool_error("no place for the combined passes"))?;
                held.push(&combined)?;
            }
        }
        let Some(mut held) = self.held.take() else {
            return Ok(());
        };
        // The poses from what steadying needs of each frame; each
        // descriptor is then read back, finished and written in turn.
        let poses = steady_poses(&self.tracker, &held.steady);
        for (line, pose) in held.read_back()?.zip(&poses) {
            let mut d = line?;
            let observations = match d.frame {
                k if (k as usize) < self.frames.len() => Some(self.observed(k as usize)?.1),
                _ => None,
            };
            steady_frame(
                &self.tracker,
                &mut d,
                pose.as_ref(),
                observations.as_deref(),
            );
            emit(&d)?;
        }
        Ok(())
    }
}

/// A steadied job's descriptors while it runs: what steadying needs of
/// each in memory (a tenth of a descriptor), the descriptors themselves in
/// a file beside the results, so a long recording is not held in memory.
struct Held {
    steady: Vec<SteadyFrame>,
    spool: Spool<Descriptor>,
}

impl Held {
    fn new(dir: &Path) -> Result<Held, ApiError> {
        Ok(Held {
            spool: Spool::new(dir)?,
            steady: Vec::new(),
        })
    }

    fn push(&mut self, d: &Descriptor) -> Result<(), ApiError> {
        self.steady.push(SteadyFrame::of(d));
        self.spool.push(d)
    }

    /// The descriptors in order; the file goes when `self` does.
    fn read_back(
        &mut self,
    ) -> Result<impl Iterator<Item = Result<Descriptor, ApiError>> + use<>, ApiError> {
        self.spool.read_all()
    }
}

/// The writer of a download in `layout` (`None`: native lines as they
/// are). Only BVH uses the hand, and it is there: BVH waits for the end.
pub fn download_writer(
    layout: Layout,
    camera: &Camera,
    hand: Option<HandGeometry>,
    times: &[f64],
) -> Option<RecordingWriter> {
    (layout != Layout::Native)
        .then(|| RecordingWriter::new(layout, camera, &hand.unwrap_or_default(), times))
}

/// Chunks of a converted download, sent as they fill.
const DOWNLOAD_CHUNK: usize = 64 * 1024;

/// A job's result file read line by line on a blocking thread from frame
/// `from` on, and written in another layout (`None`: as it is), a few
/// chunks ahead of the reader.
pub fn convert_streaming(
    file: impl std::io::Read + Send + 'static,
    from: usize,
    writer: Option<RecordingWriter>,
) -> Body {
    let (tx, rx) = tokio::sync::mpsc::channel::<std::io::Result<bytes::Bytes>>(4);
    tokio::task::spawn_blocking(move || {
        if writer.is_none() && from == 0 {
            return copy_chunks(file, &tx);
        }
        let mut chunk = writer
            .as_ref()
            .map(RecordingWriter::header)
            .unwrap_or_default();
        for line in BufReader::new(file).lines().skip(from) {
            let written = line.and_then(|line| match &writer {
                None => {
                    chunk.push_str(&line);
                    chunk.push('\n');
                    Ok(())
                }
                Some(writer) => serde_json::from_str::<Descriptor>(&line)
                    .map(|d| writer.frame(&d, &mut chunk))
                    .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, e)),
            });
            if let Err(e) = written {
                let _ = tx.blocking_send(Err(e));
                return;
            }
            if chunk.len() >= DOWNLOAD_CHUNK {
                // The reader hung up: stop.
                if tx
                    .blocking_send(Ok(std::mem::take(&mut chunk).into()))
                    .is_err()
                {
                    return;
                }
            }
        }
        let _ = tx.blocking_send(Ok(chunk.into()));
    });
    // A receiver may be polled again after its end (the body layers do).
    let mut rx = rx;
    Body::from_stream(futures_util::stream::poll_fn(move |cx| rx.poll_recv(cx)))
}

/// Sends the file as it is, a chunk at a time.
fn copy_chunks(
    mut file: impl std::io::Read,
    tx: &tokio::sync::mpsc::Sender<std::io::Result<bytes::Bytes>>,
) {
    loop {
        let mut chunk = vec![0; DOWNLOAD_CHUNK];
        let sent = match file.read(&mut chunk) {
            Ok(0) => return,
            Ok(n) => {
                chunk.truncate(n);
                tx.blocking_send(Ok(chunk.into()))
            }
            Err(e) => tx.blocking_send(Err(e)),
        };
        if sent.is_err() {
            // The reader hung up.
            return;
        }
    }
}

fn append_line(job: &Job, descriptor: &Descriptor) -> Result<(), ApiError> {
    let mut line = serde_json::to_vec(descriptor).map_err(|e| ApiError::Internal(e.to_string()))?;
    line.push(b'\n');
    let mut p = lock(&job.progress);
    let total = p.result_bytes + line.len() as u64;
    if total > p.max_result_bytes {
        return Err(ApiError::TooLarge(format!(
            "the descriptors pass the job result limit of {} bytes (--max-job-result-bytes)",
            p.max_result_bytes
        )));
    }
    let results = p
        .results
        .as_mut()
        .ok_or_else(|| ApiError::Internal(format!("job {} has no open results", job.id)))?;
    results.write_line(&line)?;
    p.result_bytes = total;
    Ok(())
}

fn step(job: Arc<Job>, mut run: Run, lane: Arc<Lane>) {
    if job.cancelled.load(Ordering::Relaxed) {
        return;
    }
    lock(&job.progress).state = JobState::Running;
    let work = run.work();
    for _ in 0..FRAMES_PER_STEP {
        if run.next == work {
            break;
        }
        let written = run
            .fit_next()
            .and_then(|d| d.map_or(Ok(()), |d| append_line(&job, &d)));
        if let Err(e) = written {
            return job.finish(JobState::Failed, Some(e.to_string()));
        }
        lock(&job.progress).done += 1;
    }
    if let Err(e) = report_progress(&job) {
        return job.finish(JobState::Failed, Some(e.to_string()));
    }
    if job.cancelled.load(Ordering::Relaxed) {
        return;
    }
    if run.next == work {
        if let Err(e) = run.finish(|d| append_line(&job, d)) {
            return job.finish(JobState::Failed, Some(e.to_string()));
        }
        lock(&job.progress).hand = Some(run.tracker.hand().clone());
        return job.finish(JobState::Done, None);
    }
    let next_job = job.clone();
    let next_lane = lane.clone();
    if let Err(e) = lane.submit(
        Box::new(move || step(next_job, run, next_lane)),
        Overflow::Continue,
    ) {
        job.finish(JobState::Failed, Some(e.to_string()));
    }
}

/// Tells the store how far a job taken from the shared queue is; a job
/// whose lease was lost (deleted, or taken again elsewhere) is cancelled.
fn report_progress(job: &Job) -> Result<(), ApiError> {
    let mut p = lock(&job.progress);
    let done = p.done;
    if let Some(Results::Store(r)) = p.results.as_mut()
        && !r.report(done)?
    {
        job.cancelled.store(true, Ordering::Relaxed);
    }
    Ok(())
}

/// A new result file, readable by this user only, and a handle to read it.
fn create_results(dir: &Path) -> Result<(BufWriter<File>, File), ApiError> {
    let unavailable =
        |e: std::io::Error| ApiError::Unavailable(format!("cannot store a job's results: {e}"));
    let file = tempfile::tempfile_in(dir).map_err(unavailable)?;
    let reader = file.try_clone().map_err(unavailable)?;
    Ok((BufWriter::new(file), reader))
}

/// All jobs, at most `max_jobs` at once.
pub struct JobRegistry {
    jobs: Mutex<HashMap<String, Arc<Job>>>,
    limits: JobLimits,
}

/// What one job may take.
#[derive(Clone, Debug)]
pub struct JobLimits {
    /// Most jobs kept at once.
    pub max_jobs: usize,
    /// Most frames in one job's sequence.
    pub max_frames: usize,
    /// Most bytes of one job's descriptors (JSON Lines).
    pub max_result_bytes: u64,
    /// Where result files go.
    pub dir: PathBuf,
    /// Most pixels an image frame may claim.
    pub max_image_pixels: u64,
}

impl JobRegistry {
    pub fn new(limits: JobLimits) -> JobRegistry {
        JobRegistry {
            jobs: Mutex::new(HashMap::new()),
            limits,
        }
    }

    /// Where jobs keep their files.
    pub fn dir(&self) -> &Path {
        &self.limits.dir
    }

    /// Refuses a sequence longer than a job may be (413).
    pub fn check_frames(&self, frames: usize) -> Result<(), ApiError> {
        if frames > self.limits.max_frames {
            return Err(ApiError::TooLarge(format!(
                "a job may have at most {} frames (--max-job-frames); this one has {frames}",
                self.limits.max_frames
            )));
        }
        Ok(())
    }

    /// Queues a job; at the cap the oldest finished job makes room, and when
    /// none has finished (or the worker queue is full) the answer is 503.
    pub fn start(
        &self,
        input: JobInput,
        pool: &WorkerPool,
        share: Share,
    ) -> Result<Arc<Job>, ApiError> {
        let id = uuid::Uuid::new_v4().simple().to_string();
        self.run(id, input, pool, Some(share), || {
            create_results(&self.limits.dir).map(|(f, reader)| (Results::File(f), Some(reader)))
        })
    }

    /// Runs a job taken from the shared queue, its results going to the store.
    pub fn run_taken(
        &self,
        id: String,
        input: JobInput,
        pool: &WorkerPool,
        results: super::queue::StoredResults,
    ) -> Result<Arc<Job>, ApiError> {
        self.run(id, input, pool, None, || {
            Ok((Results::Store(Box::new(results)), None))
        })
    }

    fn run(
        &self,
        id: String,
        input: JobInput,
        pool: &WorkerPool,
        share: Option<Share>,
        results: impl FnOnce() -> Result<(Results, Option<File>), ApiError>,
    ) -> Result<Arc<Job>, ApiError> {
        self.check_frames(input.frames.len())?;
        let detecting = match &input.images {
            Some(glove) => Some(Detecting {
                detector: images::detector_for(glove)?,
                max_pixels: self.limits.max_image_pixels,
                frames: Spool::new(&self.limits.dir)?,
            }),
            None => None,
        };
        let mut jobs = lock(&self.jobs);
        if jobs.len() >= self.limits.max_jobs {
            let oldest_finished = jobs
                .iter()
                .filter_map(|(id, j)| lock(&j.progress).finished.map(|f| (f, id.clone())))
                .min()
                .map(|(_, id)| id);
            match oldest_finished {
                Some(id) => {
                    jobs.remove(&id);
                }
                None => {
                    return Err(ApiError::Unavailable(format!(
                        "all {} job places hold unfinished jobs; try again shortly",
                        self.limits.max_jobs
                    )));
                }
            }
        }
        let (results, results_file) = results()?;
        let dir = &self.limits.dir;
        let work = input.work();
        let run = Run {
            measuring: input.measuring(),
            detected: if detecting.is_some() {
                input.frames.len()
            } else {
                0
            },
            detecting,
            passes: (input.smoothing == Smoothing::Passes)
                .then(|| -> Result<Passes, ApiError> {
                    Ok(Passes {
                        ahead: Spool::new(dir)?,
                        behind: Spool::new(dir)?,
                    })
                })
                .transpose()?,
            held: (input.smoothing != Smoothing::Causal)
                .then(|| Held::new(dir))
                .transpose()?,
            last_t: input.times.last().copied().unwrap_or(0.0),
            tracker: input.tracker,
            frames: input.frames,
            next: 0,
        };
        debug_assert_eq!(run.work(), work);
        let job = Arc::new(Job {
            id: id.clone(),
            camera: run.tracker.camera().clone(),
            times: input.times,
            results_file,
            frames: run.frames.len(),
            work,
            cancelled: AtomicBool::new(false),
            _share: share,
            progress: Mutex::new(Progress {
                state: JobState::Queued,
                done: 0,
                results: Some(results),
                result_bytes: 0,
                max_result_bytes: self.limits.max_result_bytes,
                hand: None,
                error: None,
                finished: None,
            }),
        });
        let lane = pool.background_lane(1);
        let (first_job, first_lane) = (job.clone(), lane.clone());
        lane.submit(
            Box::new(move || step(first_job, run, first_lane)),
            Overflow::Reject,
        )
        .map_err(|e| match e {
            SubmitError::LaneFull(_) | SubmitError::PoolFull(_) | SubmitError::Stopping => {
                ApiError::Unavailable(e.to_string())
            }
        })?;
        jobs.insert(id, job.clone());
        metrics::gauge!("glovetrack_jobs").set(jobs.len() as f64);
        Ok(job)
    }

    /// Ids of the jobs taken from the shared queue that still run here.
    pub fn running_taken(&self) -> Vec<String> {
        lock(&self.jobs)
            .values()
            .filter(|j| j.results_file.is_none() && lock(&j.progress).finished.is_none())
            .map(|j| j.id.clone())
            .collect()
    }

    /// Stops jobs another replica took again (this one's lease ran out).
    pub fn cancel(&self, ids: &[String]) {
        let mut jobs = lock(&self.jobs);
        for id in ids {
            if let Some(job) = jobs.remove(id) {
                job.cancelled.store(true, Ordering::Relaxed);
            }
        }
    }

    pub fn get(&self, id: &str) -> Result<Arc<Job>, ApiError> {
        lock(&self.jobs)
            .get(id)
            .cloned()
            .ok_or_else(|| ApiError::NotFound(format!("no job {id:?}")))
    }

    /// Cancels and forgets a job, or 404.
    pub fn remove(&self, id: &str) -> Result<(), ApiError> {
        let mut jobs = lock(&self.jobs);
        let job = jobs
            .remove(id)
            .ok_or_else(|| ApiError::NotFound(format!("no job {id:?}")))?;
        job.cancelled.store(true, Ordering::Relaxed);
        metrics::gauge!("glovetrack_jobs").set(jobs.len() as f64);
        Ok(())
    }

    /// Forgets finished jobs older than `retention`.
    pub fn expire(&self, retention: Duration) -> usize {
        let mut jobs = lock(&self.jobs);
        let before = jobs.len();
        jobs.retain(|_, j| !j.expired(retention));
        metrics::gauge!("glovetrack_jobs").set(jobs.len() as f64);
        before - jobs.len()
    }
}

#[cfg(test)]
mod tests {
    use futures_util::StreamExt;
    use glovetrack_core::layout::{Layout, RecordingWriter};
    use glovetrack_core::{Camera, HandGeometry};

    #[tokio::test]
    async fn a_converted_download_may_be_polled_after_its_end() {
        let file = tempfile::tempfile().unwrap();
        let camera: Camera = serde_json::from_str(
            r#"{"fx": 525, "fy": 525, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480}"#,
        )
        .unwrap();
        let writer = RecordingWriter::new(Layout::Csv, &camera, &HandGeometry::default(), &[]);
        let mut body = super::convert_streaming(file, 0, Some(writer)).into_data_stream();
        let header = body.next().await.unwrap().unwrap();
        assert!(header.starts_with(b"frame,t,status"));
        assert!(body.next().await.is_none());
        assert!(body.next().await.is_none(), "polled again after its end");
    }
}
