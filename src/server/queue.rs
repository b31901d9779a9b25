//! The shared job queue (with `--store`): an upload is checked and turned
//! into tracker input by the replica that receives it, then queued in the
//! store; every replica's workers take jobs from the queue; results are
//! kept in the store in chunks of whole lines, so any replica answers for
//! any job, and a download streams them chunk by chunk. A job whose worker
//! died (its lease ran out, or its replica's heartbeat stopped) is queued
//! again and run from the start, at most [`MAX_ATTEMPTS`] times.
//!
//! Keys, under `glovetrack:`: `job:{id}` (a hash: state, progress, the
//! camera and timestamps a download needs, the final hand), `job:{id}:input`,
//! `job:{id}:results` (a list of chunks of [`LINES_PER_CHUNK`] lines),
//! `job:{id}:lease` (the worker), `jobs:queue` (ids waiting) and
//! `jobs:taken` (id → worker).

use std::io::Read;
use std::sync::Arc;
use std::time::Duration;

use axum::body::Body;
use glovetrack_core::layout::Layout;
use glovetrack_core::sequence::GloveSpec;
use glovetrack_core::track::Smoothing;
use glovetrack_core::{Camera, HandGeometry, Tracker};
use serde::{Deserialize, Serialize};

use super::error::ApiError;
use super::jobs::{FrameInput, JobInput, JobState, JobStatus, convert_streaming, download_writer};
use super::shares::Client;
use super::spool::Spool;
use super::store::{PREFIX, Store, decode_off_runtime};

/// Lines of one results chunk: a causal job's results become readable
/// this many frames at a time.
pub const LINES_PER_CHUNK: usize = 64;

/// Runs of one job before it counts as failed (its workers kept dying).
pub const MAX_ATTEMPTS: u32 = 3;

/// A job's input as queued: what [`JobInput`] holds.
#[derive(Deserialize)]
struct StoredInput {
    tracker: Tracker,
    frames: Vec<(f64, FrameInput)>,
    images: Option<GloveSpec>,
    smoothing: Smoothing,
}

/// A job's input encoded for the queue, with what the job's record says
/// of it.
pub struct EncodedInput {
    bytes: Vec<u8>,
    frames: usize,
    work: usize,
    camera: String,
    times: String,
}

impl EncodedInput {
    /// Encodes `input`; blocking work (it reads the frames back from
    /// their spool).
    pub fn of(mut input: JobInput) -> Result<EncodedInput, ApiError> {
        #[derive(Serialize)]
        struct StoredInputRef<'a, F> {
            tracker: &'a Tracker,
            frames: F,
            images: &'a Option<GloveSpec>,
            smoothing: Smoothing,
        }
        let work = input.work();
        let bytes = rmp_serde::to_vec_named(&StoredInputRef {
            tracker: &input.tracker,
            frames: input.frames.as_seq(),
            images: &input.images,
            smoothing: input.smoothing,
        })
        .map_err(|e| ApiError::Internal(format!("a job's input: {e}")))?;
        Ok(EncodedInput {
            bytes,
            frames: input.frames.len(),
            work,
            camera: serde_json::to_string(input.tracker.camera()).unwrap_or_default(),
            times: serde_json::to_string(&input.times).unwrap_or_default(),
        })
    }
}

fn meta_key(id: &str) -> String {
    format!("{PREFIX}job:{id}")
}
fn input_key(id: &str) -> String {
    format!("{PREFIX}job:{id}:input")
}
fn results_key(id: &str) -> String {
    format!("{PREFIX}job:{id}:results")
}
fn lease_key(id: &str) -> String {
    format!("{PREFIX}job:{id}:lease")
}
fn queue_key() -> String {
    format!("{PREFIX}jobs:queue")
}
fn taken_key() -> String {
    format!("{PREFIX}jobs:taken")
}

/// Queues a job unless the queue or the client's share is full; the
/// client's set forgets the jobs that are gone.
const SUBMIT: &str = r"
if redis.call('LLEN', KEYS[1]) >= tonumber(ARGV[7]) then return 0 end
local held = 0
for _, job in ipairs(redis.call('SMEMBERS', KEYS[4])) do
  if redis.call('EXISTS', ARGV[9] .. 'job:' .. job) == 1 then
    held = held + 1
  else
    redis.call('SREM', KEYS[4], job)
  end
end
if held >= tonumber(ARGV[8]) then return -1 end
redis.call('SADD', KEYS[4], ARGV[1])
redis.call('SET', KEYS[3], ARGV[2])
redis.call('HSET', KEYS[2], 'state', 'queued', 'frames', ARGV[3], 'work', ARGV[4], 'done', 0,
  'lines', 0, 'chunks', 0, 'camera', ARGV[5], 'times', ARGV[6], 'attempts', 0)
redis.call('LPUSH', KEYS[1], ARGV[1])
return 1";

const TAKE: &str = r"
local id = redis.call('RPOP', KEYS[1])
if not id then return false end
local meta = ARGV[3] .. 'job:' .. id
if redis.call('EXISTS', meta) == 0 then return false end
redis.call('HSET', KEYS[2], id, ARGV[1])
redis.call('SET', meta .. ':lease', ARGV[1], 'PX', ARGV[2])
redis.call('HSET', meta, 'state', 'running', 'worker', ARGV[1])
redis.call('HINCRBY', meta, 'attempts', 1)
return id";

/// Appends a chunk (if any) and records progress, while the lease is ours.
const PUSH: &str = r"
if redis.call('GET', KEYS[1]) ~= ARGV[1] then return 0 end
if ARGV[2] ~= '' then redis.call('RPUSH', KEYS[2], ARGV[2]) end
redis.call('HSET', KEYS[3], 'lines', ARGV[3], 'done', ARGV[4], 'chunks', redis.call('LLEN', KEYS[2]))
return 1";

const FINISH: &str = r"
if redis.call('GET', KEYS[1]) ~= ARGV[1] then return 0 end
if ARGV[2] ~= '' then redis.call('RPUSH', KEYS[2], ARGV[2]) end
redis.call('HSET', KEYS[3], 'lines', ARGV[3], 'done', ARGV[4], 'state', ARGV[5], 'error', ARGV[6],
  'hand', ARGV[7], 'chunks', redis.call('LLEN', KEYS[2]))
redis.call('PEXPIRE', KEYS[3], ARGV[8])
redis.call('PEXPIRE', KEYS[2], ARGV[8])
redis.call('DEL', KEYS[4], KEYS[1])
redis.call('HDEL', KEYS[5], ARGV[9])
return 1";

/// Queues again the jobs whose worker is gone.
const REQUEUE: &str = r"
local taken = redis.call('HGETALL', KEYS[1])
local n = 0
for i = 1, #taken, 2 do
  local id, worker = taken[i], taken[i + 1]
  local meta = ARGV[1] .. 'job:' .. id
  if redis.call('EXISTS', meta .. ':lease') == 0 or redis.call('EXISTS', ARGV[1] .. 'alive:' .. worker) == 0 then
    redis.call('HDEL', KEYS[1], id)
    redis.call('DEL', meta .. ':results', meta .. ':lease')
    if redis.call('EXISTS', meta) == 1 then
      if tonumber(redis.call('HGET', meta, 'attempts') or '0') >= tonumber(ARGV[2]) then
        redis.call('HSET', meta, 'state', 'failed', 'error', 'its worker stopped ' .. ARGV[2] .. ' times')
        redis.call('DEL', meta .. ':input')
        redis.call('PEXPIRE', meta, ARGV[3])
      else
        redis.call('HSET', meta, 'state', 'queued', 'done', 0, 'lines', 0, 'chunks', 0, 'worker', '')
        redis.call('RPUSH', KEYS[2], id)
      end
      n = n + 1
    end
  end
end
return n";

const RENEW: &str = r"
local lost = {}
for i = 1, #KEYS do
  if redis.call('GET', KEYS[i]) == ARGV[1] then
    redis.call('PEXPIRE', KEYS[i], ARGV[2])
  else
    lost[#lost + 1] = i
  end
end
return lost";

const DELETE: &str = r"
local existed = redis.call('EXISTS', KEYS[1])
redis.call('DEL', KEYS[1], KEYS[2], KEYS[3], KEYS[4])
redis.call('HDEL', KEYS[5], ARGV[1])
redis.call('LREM', KEYS[6], 0, ARGV[1])
return existed";

struct Scripts {
    submit: redis::Script,
    take: redis::Script,
    push: redis::Script,
    finish: redis::Script,
    requeue: redis::Script,
    renew: redis::Script,
    delete: redis::Script,
}

/// The shared queue, and what a replica needs to work from it.
pub struct JobQueue {
    store: Arc<Store>,
    scripts: Arc<Scripts>,
    /// How long finished jobs are kept.
    retention: Duration,
    /// Most jobs waiting in the queue.
    max_queued: usize,
    /// Most jobs one client may hold.
    max_per_client: usize,
    /// Where a taken job's frames are spooled.
    dir: std::path::PathBuf,
}

fn unreachable(e: redis::RedisError) -> ApiError {
    ApiError::Unavailable(format!("the store is unreachable: {e}"))
}

fn unavailable(e: super::store::StoreError) -> ApiError {
    ApiError::Unavailable(e.to_string())
}

impl JobQueue {
    pub fn new(
        store: Arc<Store>,
        retention: Duration,
        max_queued: usize,
        max_per_client: usize,
        dir: std::path::PathBuf,
    ) -> JobQueue {
        JobQueue {
            store,
            scripts: Arc::new(Scripts {
                submit: redis::Script::new(SUBMIT),
                take: redis::Script::new(TAKE),
                push: redis::Script::new(PUSH),
                finish: redis::Script::new(FINISH),
                requeue: redis::Script::new(REQUEUE),
                renew: redis::Script::new(RENEW),
                delete: redis::Script::new(DELETE),
            }),
            retention,
            max_queued: max_queued.max(1),
            max_per_client: max_per_client.max(1),
            dir,
        }
    }

    /// Queues a job for `client`; 503 when the queue holds its maximum, 429
    /// when the client holds its share of jobs (queued, running or kept) on
    /// any replica.
    pub async fn submit(&self, input: EncodedInput, client: &Client) -> Result<String, ApiError> {
        let id = uuid::Uuid::new_v4().simple().to_string();
        let queued: i64 = self
            .store
            .call(
                self.scripts
                    .submit
                    .key(queue_key())
                    .key(meta_key(&id))
                    .key(input_key(&id))
                    .key(format!("{PREFIX}client-jobs:{}", client.key()))
                    .arg(&id)
                    .arg(input.bytes)
                    .arg(input.frames)
                    .arg(input.work)
                    .arg(input.camera)
                    .arg(input.times)
                    .arg(self.max_queued)
                    .arg(self.max_per_client)
                    .arg(PREFIX)
                    .invoke_async(&mut self.store.connection()),
            )
            .await
            .map_err(unavailable)?;
        match queued {
            0 => {
                return Err(ApiError::Unavailable(format!(
                    "the shared queue holds its maximum of {} jobs; try again shortly",
                    self.max_queued
                )));
            }
            -1 => {
                return Err(ApiError::TooManyRequests(format!(
                    "this client holds its share of {} jobs (--max-jobs-per-client); delete one or wait until one is forgotten",
                    self.max_per_client
                )));
            }
            _ => {}
        }
        metrics::counter!("glovetrack_jobs_queued_total").increment(1);
        Ok(id)
    }

    /// Takes the next queued job for this replica, with its input.
    pub async fn take(&self) -> Result<Option<(String, JobInput)>, ApiError> {
        let id: Option<String> = self
            .store
            .call(
                self.scripts
                    .take
                    .key(queue_key())
                    .key(taken_key())
                    .arg(&self.store.config.replica)
                    .arg(self.store.config.lease.as_millis() as u64)
                    .arg(PREFIX)
                    .invoke_async(&mut self.store.connection()),
            )
            .await
            .map_err(unavailable)?;
        let Some(id) = id else { return Ok(None) };
        let bytes: Option<Vec<u8>> = self
            .store
            .call(
                redis::cmd("GET")
                    .arg(input_key(&id))
                    .query_async(&mut self.store.connection()),
            )
            .await
            .map_err(unavailable)?;
        let dir = self.dir.clone();
        let decoded = match bytes {
            Some(bytes) => {
                decode_off_runtime(move || {
                    let s =
                        rmp_serde::from_slice::<StoredInput>(&bytes).map_err(|e| e.to_string())?;
                    drop(bytes);
                    let mut frames = Spool::new(&dir).map_err(|e| e.to_string())?;
                    for frame in &s.frames {
                        frames.push(frame).map_err(|e| e.to_string())?;
                    }
                    Ok(Box::new(JobInput {
                        tracker: s.tracker,
                        times: s.frames.iter().map(|(t, _)| *t).collect(),
                        frames,
                        images: s.images,
                        smoothing: s.smoothing,
                    }))
                })
                .await
            }
            None => Err("its input is gone".into()),
        };
        match decoded {
            Ok(input) => Ok(Some((id, *input))),
            Err(e) => {
                let results = self.results(&id);
                tokio::task::spawn_blocking(move || {
                    results.finish(JobState::Failed, Some(&format!("its input: {e}")), None, 0)
                })
                .await
                .ok();
                Ok(None)
            }
        }
    }

    /// Where the worker of job `id` writes its descriptors.
    pub fn results(&self, id: &str) -> StoredResults {
        StoredResults {
            client: self.store.client().clone(),
            connection: None,
            timeout: self.store.config.timeout,
            scripts: self.scripts.clone(),
            id: id.to_string(),
            replica: self.store.config.replica.clone(),
            retention_ms: self.retention.as_millis().max(1) as u64,
            chunk: Vec::new(),
            in_chunk: 0,
            lines: 0,
            done: 0,
        }
    }

    /// Renews the leases of the jobs running here; returns those lost.
    pub async fn renew(&self, ids: &[String]) -> Result<Vec<String>, ApiError> {
        if ids.is_empty() {
            return Ok(Vec::new());
        }
        let mut call = self.scripts.renew.prepare_invoke();
        for id in ids {
            call.key(lease_key(id));
        }
        call.arg(&self.store.config.replica)
            .arg(self.store.config.lease.as_millis() as u64);
        let lost: Vec<usize> = self
            .store
            .call(call.invoke_async(&mut self.store.connection()))
            .await
            .map_err(unavailable)?;
        Ok(lost
            .into_iter()
            .filter_map(|i| ids.get(i.wrapping_sub(1)).cloned())
            .collect())
    }

    /// Queues again every job whose worker is gone; returns how many.
    pub async fn requeue_orphans(&self) -> Result<usize, ApiError> {
        let n: usize = self
            .store
            .call(
                self.scripts
                    .requeue
                    .key(taken_key())
                    .key(queue_key())
                    .arg(PREFIX)
                    .arg(MAX_ATTEMPTS)
                    .arg(self.retention.as_millis().max(1) as u64)
                    .invoke_async(&mut self.store.connection()),
            )
            .await
            .map_err(unavailable)?;
        if n > 0 {
            tracing::info!(jobs = n, "queued again the jobs of a worker that stopped");
            metrics::counter!("glovetrack_jobs_requeued_total").increment(n as u64);
        }
        Ok(n)
    }

    async fn meta(&self, id: &str) -> Result<Meta, ApiError> {
        let fields: Vec<Option<String>> = self
            .store
            .call(
                redis::cmd("HMGET")
                    .arg(meta_key(id))
                    .arg(&[
                        "state", "frames", "work", "done", "error", "chunks", "camera", "times",
                        "hand",
                    ])
                    .query_async(&mut self.store.connection()),
            )
            .await
            .map_err(unavailable)?;
        let field = |i: usize| fields.get(i).cloned().flatten();
        let number = |i: usize| field(i).and_then(|v| v.parse::<usize>().ok()).unwrap_or(0);
        let state = match field(0).as_deref() {
            Some("queued") => JobState::Queued,
            Some("running") => JobState::Running,
            Some("done") => JobState::Done,
            Some("failed") => JobState::Failed,
            _ => return Err(ApiError::NotFound(format!("no job {id:?}"))),
        };
        Ok(Meta {
            state,
            frames: number(1),
            work: number(2),
            done: number(3),
            error: field(4).filter(|e| !e.is_empty()),
            chunks: number(5),
            camera: field(6),
            times: field(7),
            hand: field(8).filter(|h| !h.is_empty()),
        })
    }

    pub async fn status(&self, id: &str) -> Result<JobStatus, ApiError> {
        let m = self.meta(id).await?;
        Ok(JobStatus::of(
            id, m.state, m.frames, m.work, m.done, m.error,
        ))
    }

    /// A job's descriptors, as [`super::jobs::Job::download`] gives them,
    /// streamed from the store's chunks.
    pub async fn download(
        &self,
        id: &str,
        layout: Layout,
        from: Option<usize>,
    ) -> Result<(&'static str, Body), ApiError> {
        let m = self.meta(id).await?;
        let hand = match m.state {
            JobState::Done => Some(
                m.hand
                    .as_deref()
                    .and_then(|h| serde_json::from_str::<HandGeometry>(h).ok())
                    .ok_or_else(|| {
                        ApiError::Internal(format!("job {id} is done without a hand"))
                    })?,
            ),
            JobState::Failed => {
                return Err(ApiError::Conflict(format!(
                    "job {id} failed: {}",
                    m.error.as_deref().unwrap_or("unknown cause")
                )));
            }
            _ if layout.is_recording() || from.is_none() => {
                return Err(ApiError::Conflict(format!(
                    "job {id} is not done yet; poll GET /v1/jobs/{id} (or read a causal job's \
                     frames so far with ?from=N)"
                )));
            }
            _ => None,
        };
        let camera: Camera = m
            .camera
            .as_deref()
            .and_then(|c| serde_json::from_str(c).ok())
            .ok_or_else(|| ApiError::Internal(format!("job {id} has no camera")))?;
        let times: Vec<f64> = if layout == Layout::Bvh {
            m.times
                .as_deref()
                .and_then(|t| serde_json::from_str(t).ok())
                .unwrap_or_default()
        } else {
            Vec::new()
        };
        let from = from.unwrap_or(0);
        let reader = ChunkReader {
            client: self.store.client().clone(),
            timeout: self.store.config.timeout,
            connection: None,
            key: results_key(id),
            next: from / LINES_PER_CHUNK,
            end: m.chunks,
            chunk: Vec::new(),
            at: 0,
        };
        let writer = download_writer(layout, &camera, hand, &times);
        Ok((
            layout.media_type(),
            convert_streaming(reader, from % LINES_PER_CHUNK, writer),
        ))
    }

    /// Deletes a job wherever it is (a worker running it stops at its next
    /// write); 404 if there is none.
    pub async fn delete(&self, id: &str) -> Result<(), ApiError> {
        let existed: i64 = self
            .store
            .call(
                self.scripts
                    .delete
                    .key(meta_key(id))
                    .key(input_key(id))
                    .key(results_key(id))
                    .key(lease_key(id))
                    .key(taken_key())
                    .key(queue_key())
                    .arg(id)
                    .invoke_async(&mut self.store.connection()),
            )
            .await
            .map_err(unavailable)?;
        if existed == 0 {
            return Err(ApiError::NotFound(format!("no job {id:?}")));
        }
        Ok(())
    }
}

struct Meta {
    state: JobState,
    frames: usize,
    work: usize,
    done: usize,
    error: Option<String>,
    chunks: usize,
    camera: Option<String>,
    times: Option<String>,
    hand: Option<String>,
}

/// A job's results on their way to the store, written from a fitting
/// thread over a connection of its own.
pub struct StoredResults {
    client: redis::Client,
    connection: Option<redis::Connection>,
    timeout: Duration,
    scripts: Arc<Scripts>,
    id: String,
    replica: String,
    retention_ms: u64,
    chunk: Vec<u8>,
    in_chunk: usize,
    lines: u64,
    /// Frame fits done, as last reported.
    done: usize,
}

impl StoredResults {
    fn connection(&mut self) -> Result<&mut redis::Connection, ApiError> {
        if self.connection.is_none() {
            let c = self
                .client
                .get_connection_with_timeout(self.timeout)
                .map_err(unreachable)?;
            c.set_read_timeout(Some(self.timeout))
                .map_err(unreachable)?;
            c.set_write_timeout(Some(self.timeout))
                .map_err(unreachable)?;
            self.connection = Some(c);
        }
        self.connection
            .as_mut()
            .ok_or_else(|| ApiError::Internal("no store connection".into()))
    }

    /// Sends the chunk so far (if `whole` or it is full) with the progress;
    /// false when the lease is no longer ours.
    fn push(&mut self, force: bool) -> Result<bool, ApiError> {
        let chunk = if force || self.in_chunk >= LINES_PER_CHUNK {
            self.in_chunk = 0;
            std::mem::take(&mut self.chunk)
        } else {
            Vec::new()
        };
        let (lease, results, meta) = (
            lease_key(&self.id),
            results_key(&self.id),
            meta_key(&self.id),
        );
        let (replica, lines, done) = (self.replica.clone(), self.lines, self.done);
        let scripts = self.scripts.clone();
        let kept: i64 = scripts
            .push
            .key(lease)
            .key(results)
            .key(meta)
            .arg(replica)
            .arg(chunk)
            .arg(lines)
            .arg(done)
            .invoke(self.connection()?)
            .map_err(|e| {
                self.connection = None;
                unreachable(e)
            })?;
        Ok(kept == 1)
    }

    /// Adds one line (a descriptor and its newline).
    pub fn write_line(&mut self, line: &[u8]) -> Result<(), ApiError> {
        self.chunk.extend_from_slice(line);
        self.in_chunk += 1;
        self.lines += 1;
        if self.in_chunk >= LINES_PER_CHUNK && !self.push(false)? {
            return Err(ApiError::Conflict(format!(
                "job {} was deleted or taken by another worker",
                self.id
            )));
        }
        Ok(())
    }

    /// Records progress; false when the lease is no longer ours.
    pub fn report(&mut self, done: usize) -> Result<bool, ApiError> {
        self.done = done;
        self.push(false)
    }

    /// Writes the last chunk and the outcome, and lets go of the job.
    pub fn finish(
        mut self,
        state: JobState,
        error: Option<&str>,
        hand: Option<&HandGeometry>,
        done: usize,
    ) -> Result<(), String> {
        let state_name = match state {
            JobState::Done => "done",
            JobState::Failed => "failed",
            JobState::Queued => "queued",
            JobState::Running => "running",
        };
        let chunk = std::mem::take(&mut self.chunk);
        let hand = hand
            .and_then(|h| serde_json::to_string(h).ok())
            .unwrap_or_default();
        let scripts = self.scripts.clone();
        let (id, replica, lines, retention) = (
            self.id.clone(),
            self.replica.clone(),
            self.lines,
            self.retention_ms,
        );
        let connection = self.connection().map_err(|e| e.to_string())?;
        let _: i64 = scripts
            .finish
            .key(lease_key(&id))
            .key(results_key(&id))
            .key(meta_key(&id))
            .key(input_key(&id))
            .key(taken_key())
            .arg(replica)
            .arg(chunk)
            .arg(lines)
            .arg(done)
            .arg(state_name)
            .arg(error.unwrap_or_default())
            .arg(hand)
            .arg(retention)
            .arg(&id)
            .invoke(connection)
            .map_err(|e| e.to_string())?;
        Ok(())
    }
}

/// Reads a job's result chunks in order, one store call per chunk, on the
/// blocking thread of a download.
struct ChunkReader {
    client: redis::Client,
    timeout: Duration,
    connection: Option<redis::Connection>,
    key: String,
    next: usize,
    end: usize,
    chunk: Vec<u8>,
    at: usize,
}

impl Read for ChunkReader {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        while self.at >= self.chunk.len() {
            if self.next >= self.end {
                return Ok(0);
            }
            if self.connection.is_none() {
                let c = self
                    .client
                    .get_connection_with_timeout(self.timeout)
                    .map_err(std::io::Error::other)?;
                c.set_read_timeout(Some(self.timeout))
                    .map_err(std::io::Error::other)?;
                self.connection = Some(c);
            }
            let connection = self
                .connection
                .as_mut()
                .ok_or_else(|| std::io::Error::other("no store connection"))?;
            let chunk: Option<Vec<u8>> = redis::cmd("LINDEX")
                .arg(&self.key)
                .arg(self.next)
                .query(connection)
                .map_err(std::io::Error::other)?;
            self.chunk = chunk.ok_or_else(|| {
                std::io::Error::new(std::io::ErrorKind::NotFound, "the job's results are gone")
            })?;
            self.at = 0;
            self.next += 1;
        }
        let n = buf.len().min(self.chunk.len() - self.at);
        buf[..n].copy_from_slice(&self.chunk[self.at..self.at + n]);
        self.at += n;
        Ok(n)
    }
}
