//! The shared store (`--store redis://…`): session snapshots under leases,
//! so a session lives on whichever replica holds its lease and any replica
//! can take it over from the last snapshot when its owner dies.
//!
//! Keys, all under `glovetrack:`:
//! * `lease:{id}`: the owning replica's id, with a TTL of `--lease-ms`. It
//!   is taken with `SET NX PX` semantics and renewed by every save and by
//!   [`Store::renew`]; a dead owner's lease runs out.
//! * `session:{id}`: the state part of the latest [`Snapshot`] (written
//!   after every frame), and `model:{id}` its model part (written when it
//!   changes: settings, hand as learned, markers), with the idle time as
//!   their Redis TTL, refreshed while their owner keeps them.
//! * `gone:{id}`: a deleted session, so that its owner's late save does
//!   not bring it back.
//! * `alive:{replica}`: a replica's heartbeat, a third of the lease long.
//!   A lease whose owner has no heartbeat may be taken at once, so a dead
//!   replica's sessions move in about a heartbeat, not a whole lease.
//!
//! Every write is a Lua script that checks the lease first, so a replica
//! that lost a session can never overwrite its new owner's state.

use std::collections::HashMap;
use std::future::Future;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use futures_util::StreamExt;
use std::borrow::Cow;

use glovetrack_core::track::{TrackerModel, TrackerState};
use glovetrack_core::{Descriptor, Tracker};
use redis::aio::ConnectionManager;
use serde::{Deserialize, Serialize};
use tokio::sync::Notify;

use super::sessions::SessionSettings;

/// Version of the snapshot format; a snapshot of another version is not restored.
pub const SNAPSHOT_VERSION: u32 = 1;

/// The prefix of every key.
pub const PREFIX: &str = "glovetrack:";

/// How to reach the store and how long its promises last.
#[derive(Clone, Debug)]
pub struct StoreConfig {
    /// `redis://host:port/db`.
    pub url: String,
    /// This replica's name in leases (unique among the replicas).
    pub replica: String,
    /// Lifetime of a lease: how long a dead owner keeps its sessions.
    pub lease: Duration,
    /// Lifetime of a snapshot nobody renews (the sessions' idle time).
    pub idle: Duration,
    /// Longest wait for one answer from the store.
    pub timeout: Duration,
}

/// Everything a replica needs to carry a session on from where its last
/// owner left it.
#[derive(Debug)]
pub struct Snapshot {
    pub settings: SessionSettings,
    pub tracker: Tracker,
    /// Timestamp of the last frame the snapshot includes.
    pub last_t: Option<f64>,
    pub last_descriptor: Option<Descriptor>,
    /// The replica that wrote it.
    pub replica: String,
    /// When it was written, Unix seconds.
    pub saved_at: f64,
}

/// The part of a snapshot written after every frame: the tracker's state.
#[derive(Serialize, Deserialize)]
struct StatePart<'a> {
    version: u32,
    tracker: TrackerState<'a>,
    last_t: Option<f64>,
    last_descriptor: Option<Cow<'a, Descriptor>>,
    replica: Cow<'a, str>,
    saved_at: f64,
}

/// The part written only when it changed: the settings and the tracker's
/// model (camera, hand as learned, markers, tuning).
#[derive(Serialize, Deserialize)]
struct ModelPart<'a> {
    version: u32,
    settings: Cow<'a, SessionSettings>,
    tracker: TrackerModel<'a>,
}

/// A snapshot ready to write: the state, and the model when it changed.
#[derive(Clone, Debug)]
pub struct Encoded {
    pub state: Vec<u8>,
    pub model: Option<Vec<u8>>,
}

impl Encoded {
    /// Bytes to write.
    pub fn bytes(&self) -> usize {
        self.state.len() + self.model.as_ref().map_or(0, Vec::len)
    }

    /// This newer snapshot, with the model of an older one not yet written
    /// if it has none of its own.
    fn over(self, older: Option<Encoded>) -> Encoded {
        Encoded {
            model: self.model.or(older.and_then(|o| o.model)),
            state: self.state,
        }
    }
}

/// A [`Snapshot`] of a live session, written without copying its state.
pub struct SnapshotOf<'a> {
    pub settings: &'a SessionSettings,
    pub tracker: &'a Tracker,
    pub last_t: Option<f64>,
    pub last_descriptor: Option<&'a Descriptor>,
    pub replica: &'a str,
    /// Whether the model part goes too (it changed since it was last staged).
    pub with_model: bool,
}

/// Snapshots are MessagePack with field names: a third of the JSON's size
/// and several times faster to write, and as tolerant of added fields.
impl SnapshotOf<'_> {
    pub fn encode(&self) -> Result<Encoded, rmp_serde::encode::Error> {
        let state = rmp_serde::to_vec_named(&StatePart {
            version: SNAPSHOT_VERSION,
            tracker: self.tracker.state_part(),
            last_t: self.last_t,
            last_descriptor: self.last_descriptor.map(Cow::Borrowed),
            replica: Cow::Borrowed(self.replica),
            saved_at: unix_now(),
        })?;
        let model = self
            .with_model
            .then(|| {
                rmp_serde::to_vec_named(&ModelPart {
                    version: SNAPSHOT_VERSION,
                    settings: Cow::Borrowed(self.settings),
                    tracker: self.tracker.model_part(),
                })
            })
            .transpose()?;
        Ok(Encoded { state, model })
    }
}

/// Reads one part, refusing another version than this replica writes.
fn decode_part<'de, T: Deserialize<'de>>(bytes: &'de [u8]) -> Result<T, String> {
    #[derive(Deserialize)]
    struct Version {
        version: u32,
    }
    let v: Version = rmp_serde::from_slice(bytes).map_err(|e| e.to_string())?;
    if v.version != SNAPSHOT_VERSION {
        return Err(format!(
            "snapshot version {} (this replica reads {SNAPSHOT_VERSION})",
            v.version
        ));
    }
    rmp_serde::from_slice(bytes).map_err(|e| e.to_string())
}

impl Snapshot {
    pub fn decode(state: &[u8], model: &[u8]) -> Result<Snapshot, String> {
        let state: StatePart = decode_part(state)?;
        let model: ModelPart = decode_part(model)?;
        Ok(Snapshot {
            settings: model.settings.into_owned(),
            tracker: Tracker::from_parts(model.tracker, state.tracker),
            last_t: state.last_t,
            last_descriptor: state.last_descriptor.map(Cow::into_owned),
            replica: state.replica.into_owned(),
            saved_at: state.saved_at,
        })
    }
}

/// Decodes on a thread of its own, boxed: the tracker is large, and its
/// derived deserializers, unoptimised in debug builds, need more stack than
/// a runtime thread has.
pub async fn decode_off_runtime<T: Send + 'static>(
    decode: impl FnOnce() -> Result<Box<T>, String> + Send + 'static,
) -> Result<Box<T>, String> {
    let (done, result) = tokio::sync::oneshot::channel();
    std::thread::Builder::new()
        .name("glovetrack-restore".into())
        .stack_size(DECODE_STACK)
        .spawn(move || {
            let _ = done.send(decode());
        })
        .map_err(|e| format!("cannot start a thread to read it: {e}"))?;
    result.await.map_err(|_| "reading it failed".to_string())?
}

const DECODE_STACK: usize = 16 << 20;

pub fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// Why the store could not do what was asked.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("the store is unreachable: {0}")]
    Unreachable(#[from] redis::RedisError),
    #[error("the store did not answer within {0:?}")]
    Timeout(Duration),
    #[error("session {0:?} was deleted")]
    Deleted(String),
    #[error("session {0:?} is held by replica {1:?}")]
    Held(String, String),
    #[error("the snapshot of session {0:?} cannot be read: {1}")]
    Corrupt(String, String),
}

/// What a renewal or a flush found.
#[derive(Debug, Default)]
pub struct Renewed {
    /// Sessions another replica holds now, or deleted.
    pub lost: Vec<String>,
    /// Sessions whose lease was gone and is ours again: the store lost its
    /// state, so their snapshots must be written again.
    pub taken_back: Vec<String>,
}

/// What became of a save.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Saved {
    Kept,
    /// Written, but the store lost the model part: write it again.
    WithoutModel,
    /// Another replica holds the lease, or the session was deleted.
    Lost,
}

/// Takes the lease if it is free, already ours, or held by a replica whose
/// heartbeat has stopped.
const CLAIM: &str = r"
if redis.call('EXISTS', KEYS[2]) == 1 then return -1 end
local owner = redis.call('GET', KEYS[1])
if owner and owner ~= ARGV[1] and redis.call('EXISTS', ARGV[3] .. owner) == 1 then return owner end
redis.call('SET', KEYS[1], ARGV[1], 'PX', ARGV[2])
return 1";

/// Writes a snapshot (its model part if given) if we own the lease, taking
/// it back if it is free (after the store itself restarted), renewing the
/// TTLs; 2 when the store has no model part to go with it (it restarted).
const SAVE: &str = r"
if redis.call('EXISTS', KEYS[3]) == 1 then return 0 end
local owner = redis.call('GET', KEYS[1])
if owner and owner ~= ARGV[1] then return 0 end
redis.call('SET', KEYS[1], ARGV[1], 'PX', ARGV[4])
redis.call('SET', KEYS[2], ARGV[2], 'PX', ARGV[3])
if ARGV[5] ~= '' then
  redis.call('SET', KEYS[4], ARGV[5], 'PX', ARGV[3])
elseif redis.call('PEXPIRE', KEYS[4], ARGV[3]) == 0 then
  return 2
end
return 1";

/// Renews the leases (and snapshot TTLs) we own, and takes back leases
/// that are gone (the store restarted empty): 1 kept, 2 taken back (its
/// snapshot must be written again), 0 lost, per session.
const RENEW: &str = r"
local kept = {}
for i = 1, #KEYS, 4 do
  local owner = redis.call('GET', KEYS[i])
  if owner == ARGV[1] then
    redis.call('PEXPIRE', KEYS[i], ARGV[2])
    redis.call('PEXPIRE', KEYS[i + 1], ARGV[3])
    redis.call('PEXPIRE', KEYS[i + 3], ARGV[3])
    kept[#kept + 1] = 1
  elseif not owner and redis.call('EXISTS', KEYS[i + 2]) == 0 then
    redis.call('SET', KEYS[i], ARGV[1], 'PX', ARGV[2])
    kept[#kept + 1] = 2
  else
    kept[#kept + 1] = 0
  end
end
return kept";

/// Lets go of a lease we own.
const RELEASE: &str = r"
if redis.call('GET', KEYS[1]) == ARGV[1] then redis.call('DEL', KEYS[1]) end
return 1";

/// Deletes a session for good.
const DELETE: &str = r"
redis.call('DEL', KEYS[1], KEYS[2], KEYS[4])
redis.call('SET', KEYS[3], '1', 'PX', ARGV[1])
return 1";

fn lease_key(id: &str) -> String {
    format!("{PREFIX}lease:{id}")
}
fn session_key(id: &str) -> String {
    format!("{PREFIX}session:{id}")
}
fn model_key(id: &str) -> String {
    format!("{PREFIX}model:{id}")
}
fn alive_key(replica: &str) -> String {
    format!("{PREFIX}alive:{replica}")
}
fn handover_channel(replica: &str) -> String {
    format!("{PREFIX}handover:{replica}")
}
/// How often a replica waiting for a session asks its owner again.
const HANDOVER_REPEAT: Duration = Duration::from_millis(500);

fn gone_key(id: &str) -> String {
    format!("{PREFIX}gone:{id}")
}

/// A connection to the shared store, and the snapshots waiting to be written.
pub struct Store {
    client: redis::Client,
    conn: ConnectionManager,
    pub config: StoreConfig,
    scripts: Scripts,
    reachable: AtomicBool,
    /// The newest snapshot of each session not yet written: at most one per
    /// session however fast frames come, so memory stays bounded.
    pending: Mutex<HashMap<String, Encoded>>,
    wake: Notify,
}

struct Scripts {
    claim: redis::Script,
    save: redis::Script,
    renew: redis::Script,
    release: redis::Script,
    delete: redis::Script,
}

impl Store {
    /// Connects; fails if the store does not answer.
    pub async fn connect(config: StoreConfig) -> Result<Arc<Store>, StoreError> {
        let client = redis::Client::open(config.url.as_str())?;
        // Calls fail fast while the store is away (each is also bounded by
        // the timeout); the manager keeps reconnecting in the background.
        let manager = redis::aio::ConnectionManagerConfig::new()
            .set_connection_timeout(Some(config.timeout))
            .set_response_timeout(Some(config.timeout))
            .set_number_of_retries(1)
            .set_max_delay(Duration::from_millis(500));
        let mut conn = ConnectionManager::new_with_config(client.clone(), manager).await?;
        let _: String = redis::cmd("PING").query_async(&mut conn).await?;
        metrics::gauge!("glovetrack_store_reachable").set(1.0);
        Ok(Arc::new(Store {
            client,
            conn,
            config,
            scripts: Scripts {
                claim: redis::Script::new(CLAIM),
                save: redis::Script::new(SAVE),
                renew: redis::Script::new(RENEW),
                release: redis::Script::new(RELEASE),
                delete: redis::Script::new(DELETE),
            },
            reachable: AtomicBool::new(true),
            pending: Mutex::new(HashMap::new()),
            wake: Notify::new(),
        }))
    }

    /// A handle on the shared connection.
    pub fn connection(&self) -> ConnectionManager {
        self.conn.clone()
    }

    /// The client, for connections of their own (pub/sub, fitting threads).
    pub fn client(&self) -> &redis::Client {
        &self.client
    }

    /// Runs one call within the store timeout, noting whether the store answered.
    pub async fn call<T>(
        &self,
        call: impl Future<Output = redis::RedisResult<T>>,
    ) -> Result<T, StoreError> {
        let result = match tokio::time::timeout(self.config.timeout, call).await {
            Ok(result) => result.map_err(StoreError::from),
            Err(_) => Err(StoreError::Timeout(self.config.timeout)),
        };
        self.note(result)
    }

    fn note<T>(&self, result: Result<T, StoreError>) -> Result<T, StoreError> {
        let ok = result.is_ok();
        if self.reachable.swap(ok, Ordering::Relaxed) != ok {
            if ok {
                tracing::info!("the store is reachable again");
            } else {
                tracing::warn!("the store is unreachable");
            }
            metrics::gauge!("glovetrack_store_reachable").set(if ok { 1.0 } else { 0.0 });
        }
        if !ok {
            metrics::counter!("glovetrack_store_errors_total").increment(1);
        }
        result
    }

    /// Lifetime of the heartbeat: a replica silent this long counts as dead
    /// and its sessions may be taken before their leases run out.
    pub fn heartbeat(&self) -> Duration {
        self.config.lease / 3
    }

    /// How often leases and the heartbeat are renewed.
    pub fn renewal_interval(&self) -> Duration {
        self.heartbeat() / 2
    }

    /// Stops the heartbeat at once (on shutdown, after the handover).
    pub async fn stop_heartbeat(&self) {
        let _: redis::RedisResult<i64> = redis::cmd("DEL")
            .arg(alive_key(&self.config.replica))
            .query_async(&mut self.conn.clone())
            .await;
    }

    fn ms(d: Duration) -> u64 {
        d.as_millis().max(1) as u64
    }

    /// Takes the lease of a new or orphaned session.
    pub async fn claim(&self, id: &str) -> Result<(), StoreError> {
        let answer: redis::Value = self
            .call(
                self.scripts
                    .claim
                    .key(lease_key(id))
                    .key(gone_key(id))
                    .arg(&self.config.replica)
                    .arg(Self::ms(self.config.lease))
                    .arg(format!("{PREFIX}alive:"))
                    .invoke_async(&mut self.conn.clone()),
            )
            .await?;
        match answer {
            redis::Value::Int(1) => Ok(()),
            redis::Value::Int(_) => Err(StoreError::Deleted(id.into())),
            other => {
                let owner: String = redis::from_redis_value(other).unwrap_or_default();
                Err(StoreError::Held(id.into(), owner))
            }
        }
    }

    /// Waits up to one lease time for the lease (a live owner hands it over
    /// when asked; a dead one's heartbeat or lease runs out), then reads the
    /// snapshot. `Ok(None)`: no such session.
    pub async fn take_over(&self, id: &str) -> Result<Option<Box<Snapshot>>, StoreError> {
        if !self.exists(id).await? {
            return Ok(None);
        }
        let deadline = Instant::now() + self.config.lease + Duration::from_millis(100);
        let mut asked = None;
        loop {
            match self.claim(id).await {
                Ok(()) => break,
                Err(StoreError::Deleted(_)) => return Ok(None),
                Err(StoreError::Held(_, owner)) if Instant::now() < deadline => {
                    // A live owner hands the session over when asked; a dead
                    // one's heartbeat or lease runs out.
                    if asked.is_none_or(|at: Instant| at.elapsed() > HANDOVER_REPEAT) {
                        self.ask_handover(&owner, id).await?;
                        asked = Some(Instant::now());
                    }
                    tokio::time::sleep(Duration::from_millis(20)).await;
                }
                Err(e) => return Err(e),
            }
        }
        // Read once the lease is ours: the old owner may have saved until then.
        let mut conn = self.conn.clone();
        let (state, model): (Option<Vec<u8>>, Option<Vec<u8>>) = self
            .call(
                redis::cmd("MGET")
                    .arg(session_key(id))
                    .arg(model_key(id))
                    .query_async(&mut conn),
            )
            .await?;
        let (Some(state), Some(model)) = (state, model) else {
            let _ = self.release(id).await;
            return Ok(None);
        };
        let snapshot = decode_off_runtime(move || Snapshot::decode(&state, &model).map(Box::new))
            .await
            .map_err(|e| StoreError::Corrupt(id.into(), e))?;
        metrics::counter!("glovetrack_sessions_taken_over_total").increment(1);
        Ok(Some(snapshot))
    }

    async fn ask_handover(&self, owner: &str, id: &str) -> Result<(), StoreError> {
        let _: i64 = self
            .call(
                redis::cmd("PUBLISH")
                    .arg(handover_channel(owner))
                    .arg(id)
                    .query_async(&mut self.conn.clone()),
            )
            .await?;
        Ok(())
    }

    /// Calls `hand_over` with each session another replica asks this one
    /// for, resubscribing whenever the store's connection is lost.
    pub async fn serve_handovers<F: Future<Output = ()>>(&self, hand_over: impl Fn(String) -> F) {
        loop {
            match self.client.get_async_pubsub().await {
                Ok(mut pubsub) => {
                    if pubsub
                        .subscribe(handover_channel(&self.config.replica))
                        .await
                        .is_ok()
                    {
                        let mut messages = pubsub.on_message();
                        while let Some(message) = messages.next().await {
                            if let Ok(id) = message.get_payload::<String>() {
                                hand_over(id).await;
                            }
                        }
                    }
                }
                Err(e) => tracing::debug!(error = %e, "no handover subscription"),
            }
            tokio::time::sleep(Duration::from_millis(500)).await;
        }
    }

    /// Writes the staged snapshot of one session, if any, and lets go of its lease.
    pub async fn hand_over(&self, id: &str) {
        let staged = self
            .pending
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(id);
        if let Some(snapshot) = staged {
            let _ = self.save(id, &snapshot).await;
        }
        let _ = self.release(id).await;
    }

    /// Whether the store has a snapshot of the session.
    pub async fn exists(&self, id: &str) -> Result<bool, StoreError> {
        self.call(
            redis::cmd("EXISTS")
                .arg(session_key(id))
                .query_async(&mut self.conn.clone()),
        )
        .await
    }

    /// Writes a snapshot now (a new session's first).
    pub async fn save(&self, id: &str, snapshot: &Encoded) -> Result<Saved, StoreError> {
        let start = Instant::now();
        let mut conn = self.conn.clone();
        let kept: i64 = self
            .call(
                self.scripts
                    .save
                    .key(lease_key(id))
                    .key(session_key(id))
                    .key(gone_key(id))
                    .key(model_key(id))
                    .arg(&self.config.replica)
                    .arg(&snapshot.state)
                    .arg(Self::ms(self.config.idle))
                    .arg(Self::ms(self.config.lease))
                    .arg(snapshot.model.as_deref().unwrap_or_default())
                    .invoke_async(&mut conn),
            )
            .await?;
        metrics::histogram!("glovetrack_snapshot_write_seconds")
            .record(start.elapsed().as_secs_f64());
        metrics::counter!("glovetrack_snapshot_bytes_total").increment(snapshot.bytes() as u64);
        Ok(match kept {
            1 => Saved::Kept,
            2 => Saved::WithoutModel,
            _ => Saved::Lost,
        })
    }

    /// Queues a snapshot to be written by [`Store::write_pending`],
    /// replacing any older one of the same session not yet written.
    pub fn stage(&self, id: &str, snapshot: Encoded) {
        let mut pending = self.pending.lock().unwrap_or_else(|e| e.into_inner());
        let older = pending.remove(id);
        pending.insert(id.to_string(), snapshot.over(older));
        drop(pending);
        self.wake.notify_one();
    }

    /// Drops a staged snapshot (the session was deleted).
    pub fn unstage(&self, id: &str) {
        let mut pending = self.pending.lock().unwrap_or_else(|e| e.into_inner());
        pending.remove(id);
    }

    /// Waits for staged snapshots and writes them all.
    pub async fn write_pending(&self) -> Renewed {
        self.wake.notified().await;
        self.flush().await
    }

    /// Writes every staged snapshot now; says which sessions were lost
    /// (this replica must drop them) and which must be written whole again.
    pub async fn flush(&self) -> Renewed {
        let batch: Vec<(String, Encoded)> = {
            let mut pending = self.pending.lock().unwrap_or_else(|e| e.into_inner());
            pending.drain().collect()
        };
        let writes = batch
            .iter()
            .map(|(id, snapshot)| async move { (id, self.save(id, snapshot).await) });
        let mut outcome = Renewed::default();
        let mut failed = Vec::new();
        for (id, result) in futures_util::future::join_all(writes).await {
            match result {
                Ok(Saved::Kept) => {}
                Ok(Saved::WithoutModel) => outcome.taken_back.push(id.clone()),
                Ok(Saved::Lost) => outcome.lost.push(id.clone()),
                Err(_) => failed.push(id.clone()),
            }
        }
        if !failed.is_empty() {
            // Keep the newest state to write when the store answers again,
            // unless a newer one was staged meanwhile.
            let mut pending = self.pending.lock().unwrap_or_else(|e| e.into_inner());
            for (id, snapshot) in batch {
                if failed.contains(&id) {
                    let newer = pending.remove(&id);
                    let kept = match newer {
                        Some(newer) => newer.over(Some(snapshot)),
                        None => snapshot,
                    };
                    pending.insert(id, kept);
                }
            }
        }
        outcome
    }

    /// Renews this replica's heartbeat and the leases of `ids`.
    pub async fn renew(&self, ids: &[String]) -> Result<Renewed, StoreError> {
        let _: () = self
            .call(
                redis::cmd("SET")
                    .arg(alive_key(&self.config.replica))
                    .arg(1)
                    .arg("PX")
                    .arg(Self::ms(self.heartbeat()))
                    .query_async(&mut self.conn.clone()),
            )
            .await?;
        let mut renewed = Renewed::default();
        for chunk in ids.chunks(256) {
            let mut call = self.scripts.renew.prepare_invoke();
            for id in chunk {
                call.key(lease_key(id))
                    .key(session_key(id))
                    .key(gone_key(id))
                    .key(model_key(id));
            }
            call.arg(&self.config.replica)
                .arg(Self::ms(self.config.lease))
                .arg(Self::ms(self.config.idle));
            let kept: Vec<i64> = self.call(call.invoke_async(&mut self.conn.clone())).await?;
            for (id, k) in chunk.iter().zip(kept) {
                match k {
                    0 => renewed.lost.push(id.clone()),
                    2 => renewed.taken_back.push(id.clone()),
                    _ => {}
                }
            }
        }
        Ok(renewed)
    }

    /// Lets go of a session's lease (its snapshot stays for the next owner).
    pub async fn release(&self, id: &str) -> Result<(), StoreError> {
        let _: i64 = self
            .call(
                self.scripts
                    .release
                    .key(lease_key(id))
                    .arg(&self.config.replica)
                    .invoke_async(&mut self.conn.clone()),
            )
            .await?;
        Ok(())
    }

    /// Deletes a session's snapshot and lease for good.
    pub async fn delete(&self, id: &str) -> Result<(), StoreError> {
        self.unstage(id);
        let _: i64 = self
            .call(
                self.scripts
                    .delete
                    .key(lease_key(id))
                    .key(session_key(id))
                    .key(gone_key(id))
                    .key(model_key(id))
                    .arg(Self::ms(self.config.idle))
                    .invoke_async(&mut self.conn.clone()),
            )
            .await?;
        Ok(())
    }

    /// Checks the store answers (for `/readyz`).
    pub async fn ping(&self) -> bool {
        let mut conn = self.conn.clone();
        let answer: Result<String, _> = self.call(redis::cmd("PING").query_async(&mut conn)).await;
        answer.is_ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::loadtest::synthetic_frame;
    use glovetrack_core::{Camera, HandGeometry, Handedness, TrackerConfig};

    fn settings() -> SessionSettings {
        serde_json::from_str(&crate::cli::loadtest::synthetic_session_json()).unwrap()
    }

    fn frame(k: u32) -> (f64, Vec<glovetrack_core::Observation>) {
        let f = synthetic_frame(f64::from(k) / 30.0);
        (f.t, f.observations())
    }

    fn snapshot_of(tracker: &Tracker, last: Option<&Descriptor>, with_model: bool) -> Encoded {
        SnapshotOf {
            settings: &settings(),
            tracker,
            last_t: last.map(|d| d.t),
            last_descriptor: last,
            replica: "a",
            with_model,
        }
        .encode()
        .unwrap()
    }

    #[test]
    fn a_session_restored_from_its_snapshot_tracks_exactly_as_if_never_interrupted() {
        // A hand given by its length: the tracker learns its proportions,
        // so the model part changes while it tracks.
        let hand = HandGeometry::from_hand_length(0.185, Handedness::Right).unwrap();
        let mut config = TrackerConfig::default();
        config.budget.iterations_per_frame = Some(150);
        let mut uninterrupted = Tracker::new(Camera::vga(), hand, config);
        let first_model = snapshot_of(&uninterrupted, None, true).model.unwrap();
        let mut last = None;
        for k in 0..60 {
            let (t, obs) = frame(k);
            last = Some(uninterrupted.track(t, &obs));
        }
        let last = last.unwrap();
        assert!(
            uninterrupted.model_revision() > 0,
            "the proportions were not learned: the test would not see a stale model"
        );
        let now = snapshot_of(&uninterrupted, Some(&last), true);
        let state_only = snapshot_of(&uninterrupted, Some(&last), false);
        assert!(state_only.model.is_none());
        assert!(
            state_only.bytes() < now.bytes() / 2,
            "{} of {}",
            state_only.bytes(),
            now.bytes()
        );
        let restored = Snapshot::decode(&state_only.state, now.model.as_ref().unwrap()).unwrap();
        assert_eq!(restored.replica, "a");
        assert_eq!(restored.last_t, Some(last.t));
        assert_eq!(
            restored.last_descriptor.as_ref().map(|d| d.frame),
            Some(last.frame)
        );
        let mut resumed = restored.tracker;
        assert_eq!(resumed.frames(), uninterrupted.frames());
        assert_eq!(
            resumed.hand().flat_joints(),
            uninterrupted.hand().flat_joints()
        );
        // What the tracker learned since the first snapshot is in its model part.
        assert_ne!(Some(&first_model), now.model.as_ref());
        for k in 60..90 {
            let (t, obs) = frame(k);
            let a = uninterrupted.track(t, &obs);
            let b = resumed.track(t, &obs);
            assert_eq!(a.frame, b.frame);
            assert_eq!(a.status, b.status);
            assert_eq!(a.joints, b.joints, "frame {k}");
            assert_eq!(a.params.angles, b.params.angles, "frame {k}");
        }
    }

    #[test]
    fn a_staged_snapshot_without_a_model_keeps_the_model_of_the_one_it_replaces() {
        let part = |state: u8, model: Option<u8>| Encoded {
            state: vec![state],
            model: model.map(|m| vec![m]),
        };
        let merged = part(3, None).over(Some(part(1, Some(2))));
        assert_eq!((merged.state, merged.model), (vec![3], Some(vec![2])));
        let newest = part(4, Some(5)).over(Some(part(3, Some(2))));
        assert_eq!((newest.state, newest.model), (vec![4], Some(vec![5])));
        assert_eq!(part(6, None).over(None).model, None);
    }

    #[test]
    fn a_snapshot_of_another_version_is_refused_with_its_version() {
        let hand = HandGeometry::from_hand_length(0.185, Handedness::Right).unwrap();
        let tracker = Tracker::new(Camera::vga(), hand, TrackerConfig::default());
        let encoded = snapshot_of(&tracker, None, true);
        let model = encoded.model.unwrap();
        assert!(Snapshot::decode(&encoded.state, &model).is_ok());
        #[derive(Serialize)]
        struct Newer {
            version: u32,
        }
        let newer = rmp_serde::to_vec_named(&Newer {
            version: SNAPSHOT_VERSION + 1,
        })
        .unwrap();
        for error in [
            Snapshot::decode(&newer, &model).unwrap_err(),
            Snapshot::decode(&encoded.state, &newer).unwrap_err(),
        ] {
            assert!(
                error.contains(&format!("version {}", SNAPSHOT_VERSION + 1)),
                "{error}"
            );
        }
        assert!(Snapshot::decode(b"{}", &model).is_err());
        assert!(Snapshot::decode(&encoded.state[..encoded.state.len() / 2], &model).is_err());
        // The parts are not interchangeable.
        assert!(Snapshot::decode(&model, &encoded.state).is_err());
    }
}
