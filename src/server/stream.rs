//! The WebSocket stream of a session (`GET /v1/sessions/{id}/stream`).
//!
//! Protocol (version [`PROTOCOL_VERSION`]):
//! * On connect the server sends a `hello` message: protocol name and
//!   version, the session id, frames tracked so far (a client that
//!   reconnects resumes where it was) and the stream's limits.
//! * Each text message is one frame as JSON (`{t, markers}`); each binary
//!   message one image (PNG, JPEG or raw RGBA, see [`super::images`]). Every
//!   message gets a sequence number `seq`, counted from `?seq=` (default
//!   0) on each connection, so a client that reconnects may go on counting.
//! * For each frame the server sends one `descriptor` message, in order: the
//!   descriptor's fields plus `type`, `seq`, `received_at` and `sent_at`
//!   (Unix seconds) and `dropped`, the number of frames dropped since the
//!   previous descriptor.
//! * A bad message gets an `error` message (a problem document with `seq`);
//!   the stream goes on.
//! * Overload: at most `session_queue_depth` frames wait per session; a new
//!   frame then pushes out the oldest waiting one. At most
//!   `stream_outbox_depth` messages wait to be written; past it the oldest is
//!   dropped. Both count in `dropped`, so memory stays bounded however fast
//!   a client sends or however slowly it reads.
//! * The server pings every `ping_interval_ms`; a peer silent for
//!   `missed_pings` intervals, or a write stuck past `ws_write_timeout_ms`,
//!   is disconnected. Close codes: 1000 normal, 1001 server shutting down
//!   (after in-flight frames are answered), 1002 protocol error, 1007
//!   invalid UTF-8, 1008 dead peer, 1009 message too big, 1012 the
//!   session moved to another replica (reconnect), 4404 session deleted.
//! * A client may offer the subprotocol `glovetrack`, which the server then
//!   selects. With `--token-file`, a browser (which cannot set headers on a
//!   WebSocket) offers `bearer.TOKEN` beside it ([`super::access`]).
//! * `?echo=true` echoes every message back unchanged instead of tracking:
//!   the same socket handling, for conformance tests and network checks.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use axum::extract::ws::{CloseFrame, Message, Utf8Bytes, WebSocket, WebSocketUpgrade, close_code};
use futures_util::stream::SplitSink;
use futures_util::{SinkExt, StreamExt};
use glovetrack_core::layout::{Layout, Shaped, shape};
use glovetrack_core::{Camera, Descriptor, Frame};
use serde::Serialize;
use tokio::sync::{Notify, mpsc};
use tokio_util::sync::CancellationToken;
use utoipa::ToSchema;

use super::AppState;
use super::access::SUBPROTOCOL;
use super::error::{ApiError, Problem};
use super::extract::parse_json;
use super::images::OwnedImage;
use super::schemas::LayoutDoc;
use super::sessions::{FrameInput, FrameSource, Resumed, Session};
use super::workers::Overflow;

/// Name of the stream protocol, sent in `hello`.
pub const PROTOCOL: &str = "glovetrack.stream";
/// Version of the stream protocol, sent in `hello`.
pub const PROTOCOL_VERSION: u32 = 1;

/// Close code of a stream whose session was deleted.
pub const SESSION_DELETED: u16 = 4404;

/// How long a close handshake may take before the socket is dropped.
const CLOSE_TIMEOUT: Duration = Duration::from_secs(5);

/// The first message of every stream.
#[derive(Debug, Serialize, ToSchema)]
#[schema(example = json!({"type": "hello", "protocol": "glovetrack.stream", "version": 1,
    "session": "5f0c9a3e2b7d4e1f8a6b3c2d1e0f9a8b", "frames": 0, "first_seq": 0, "layout": "native",
    "limits": {"max_message_bytes": 4194304, "queue_depth": 8, "outbox_depth": 16, "ping_interval_ms": 10000}}))]
pub struct Hello {
    /// Always `hello`.
    #[serde(rename = "type")]
    pub kind: &'static str,
    pub protocol: &'static str,
    pub version: u32,
    pub session: String,
    /// Frames the session has tracked so far.
    pub frames: u64,
    /// Frame index of the session's last descriptor, if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub last_frame: Option<u64>,
    /// The `seq` of this connection's first message (`?seq=`, default 0).
    pub first_seq: u64,
    /// The replica serving the stream, when the service has a shared store.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replica: Option<String>,
    /// Set when this replica carried the session on from another's
    /// snapshot: frames sent after `resumed.frames` were lost.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub resumed: Option<Resumed>,
    /// The layout of this stream's descriptor messages.
    #[schema(value_type = LayoutDoc)]
    pub layout: Layout,
    pub limits: StreamLimits,
}

/// The limits a stream client should respect.
#[derive(Debug, Serialize, ToSchema)]
pub struct StreamLimits {
    pub max_message_bytes: usize,
    pub queue_depth: usize,
    pub outbox_depth: usize,
    pub ping_interval_ms: u64,
}

/// A message waiting to be written.
enum Outgoing {
    Descriptor {
        seq: u64,
        received_at: f64,
        descriptor: Box<Descriptor>,
    },
    Error {
        seq: u64,
        problem: Problem,
    },
}

#[derive(Serialize)]
struct DescriptorMessage<'a> {
    #[serde(rename = "type")]
    kind: &'static str,
    seq: u64,
    dropped: u64,
    received_at: f64,
    sent_at: f64,
    #[serde(flatten)]
    descriptor: Shaped<'a>,
}

/// An `error` message: the problem document's fields with `type: "error"`.
#[derive(Serialize)]
struct ErrorMessage<'a> {
    #[serde(rename = "type")]
    kind: &'static str,
    seq: u64,
    title: &'a str,
    status: u16,
    detail: &'a str,
    #[serde(rename = "kind")]
    problem_kind: &'a str,
}

fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// State shared by a connection's reader, writer and in-flight fits.
struct Connection {
    outbox: Mutex<VecDeque<Outgoing>>,
    outbox_depth: usize,
    wake_writer: Notify,
    /// Frames dropped since the last descriptor was written.
    dropped: AtomicU64,
    /// Frames queued or being fitted.
    in_flight: AtomicUsize,
    /// Set by either side to end the connection.
    done: CancellationToken,
    started: Instant,
    /// Milliseconds since `started` when the peer was last heard from.
    last_heard_ms: AtomicU64,
    /// How descriptors are written, with the camera the layout may need.
    layout: Layout,
    camera: Camera,
}

impl Connection {
    fn push(&self, item: Outgoing) {
        let mut outbox = lock(&self.outbox);
        if outbox.len() >= self.outbox_depth {
            outbox.pop_front();
            self.dropped.fetch_add(1, Ordering::Relaxed);
            metrics::counter!("glovetrack_frames_total", "source" => "stream", "outcome" => "dropped").increment(1);
        }
        outbox.push_back(item);
        drop(outbox);
        self.wake_writer.notify_one();
    }

    fn pop(&self) -> Option<Outgoing> {
        lock(&self.outbox).pop_front()
    }

    fn heard(&self) {
        self.last_heard_ms
            .store(self.started.elapsed().as_millis() as u64, Ordering::Relaxed);
    }

    fn silent_for(&self) -> Duration {
        self.started.elapsed().saturating_sub(Duration::from_millis(
            self.last_heard_ms.load(Ordering::Relaxed),
        ))
    }

    fn is_drained(&self) -> bool {
        self.in_flight.load(Ordering::Relaxed) == 0 && lock(&self.outbox).is_empty()
    }
}

/// Counts a frame as in flight until its fit is delivered or dropped.
struct InFlight(Arc<Connection>);

impl InFlight {
    fn new(conn: &Arc<Connection>) -> InFlight {
        conn.in_flight.fetch_add(1, Ordering::Relaxed);
        InFlight(conn.clone())
    }
}

impl Drop for InFlight {
    fn drop(&mut self) {
        self.0.in_flight.fetch_sub(1, Ordering::Relaxed);
        self.0.wake_writer.notify_one();
    }
}

/// Read chunk of a stream socket (tungstenite's default is 128 KiB; frames are small).
const READ_BUFFER: usize = 16 * 1024;

/// Applies the stream's size limits and subprotocol to an upgrade: the
/// server selects [`SUBPROTOCOL`] when the client offers it (never a
/// `bearer.` entry, which only carries a token). Descriptors are small, so
/// a tracking stream's write buffer stays at `ws_write_buffer_limit`; echo
/// mode writes whole messages back and needs room for the largest.
pub fn configure(ws: WebSocketUpgrade, app: &AppState, echo: bool) -> WebSocketUpgrade {
    let c = &app.config;
    let write_limit = if echo {
        c.ws_message_limit + 64 * 1024
    } else {
        c.ws_write_buffer_limit
    };
    ws.protocols([SUBPROTOCOL])
        .max_message_size(c.ws_message_limit)
        .max_frame_size(c.ws_message_limit)
        .read_buffer_size(READ_BUFFER)
        .write_buffer_size(0)
        .max_write_buffer_size(write_limit.max(1))
}

/// The close code and reason for a failed read.
fn close_for(error: &axum::Error) -> (u16, &'static str) {
    use tokio_tungstenite::tungstenite::Error as WsError;
    let inner = std::error::Error::source(error).and_then(|e| e.downcast_ref::<WsError>());
    match inner {
        Some(WsError::Capacity(_)) => (close_code::SIZE, "message too big"),
        Some(WsError::Utf8(_)) => (close_code::INVALID, "invalid UTF-8"),
        Some(WsError::Protocol(_)) => (close_code::PROTOCOL, "protocol error"),
        _ => (close_code::ERROR, "read error"),
    }
}

fn close_message(code: u16, reason: &'static str) -> Message {
    Message::Close(Some(CloseFrame {
        code,
        reason: Utf8Bytes::from_static(reason),
    }))
}

/// Runs an upgraded stream until the peer leaves, is found dead, or the service stops.
pub async fn serve_stream(
    socket: WebSocket,
    session: Arc<Session>,
    layout: Layout,
    first_seq: u64,
    app: AppState,
) {
    let _attached = session.attach();
    let conn = Arc::new(Connection {
        outbox: Mutex::new(VecDeque::new()),
        outbox_depth: app.config.stream_outbox_depth.max(1),
        wake_writer: Notify::new(),
        dropped: AtomicU64::new(0),
        in_flight: AtomicUsize::new(0),
        done: CancellationToken::new(),
        started: Instant::now(),
        last_heard_ms: AtomicU64::new(0),
        layout,
        camera: session.camera().clone(),
    });
    let (sink, mut stream) = socket.split();
    let (control, control_rx) = mpsc::channel::<Message>(4);
    let hello = Hello {
        kind: "hello",
        protocol: PROTOCOL,
        version: PROTOCOL_VERSION,
        session: session.id.clone(),
        frames: session.frames(),
        last_frame: session.last_descriptor().map(|d| d.frame),
        first_seq,
        replica: app.sessions.store().map(|s| s.config.replica.clone()),
        resumed: session.resumed.clone(),
        layout,
        limits: StreamLimits {
            max_message_bytes: app.config.ws_message_limit,
            queue_depth: app.config.session_queue_depth,
            outbox_depth: app.config.stream_outbox_depth,
            ping_interval_ms: app.config.ping_interval_ms,
        },
    };
    let hello = Message::Text(serde_json::to_string(&hello).unwrap_or_default().into());
    let writer = tokio::spawn(write_loop(
        sink,
        conn.clone(),
        control_rx,
        hello,
        app.clone(),
    ));
    let mut seq = first_seq;
    let mut closing = false;
    loop {
        let next = tokio::select! {
            next = stream.next() => next,
            _ = conn.done.cancelled() => break,
            _ = app.shutdown.cancelled(), if !closing => { closing = true; continue }
            _ = session.removed.cancelled(), if !closing => {
                closing = true;
                let close = if session.moved.load(Ordering::Relaxed) {
                    close_message(close_code::RESTART, "the session moved to another replica; reconnect")
                } else {
                    close_message(SESSION_DELETED, "session deleted")
                };
                let _ = control.try_send(close);
                continue
            }
        };
        let message = match next {
            None => break,
            Some(Err(e)) => {
                let (code, reason) = close_for(&e);
                tracing::debug!(error = %e, code, "stream read failed");
                let _ = control.try_send(close_message(code, reason));
                break;
            }
            Some(Ok(m)) => m,
        };
        conn.heard();
        let received_at = unix_now();
        match message {
            // Frames arriving after shutdown began are not fitted.
            Message::Text(_) | Message::Binary(_) if closing => {}
            Message::Text(text) => {
                let frame = parse_json::<Frame>(text.as_bytes());
                accept(
                    &session,
                    &conn,
                    seq,
                    received_at,
                    frame.and_then(|f| {
                        session.frame_input(f, app.config.max_image_pixels, "not a file path")
                    }),
                );
                seq += 1;
            }
            Message::Binary(bytes) => {
                accept(
                    &session,
                    &conn,
                    seq,
                    received_at,
                    image_input(&session, &app, bytes),
                );
                seq += 1;
            }
            // tungstenite answers pings and close frames itself; reading goes
            // on until the stream ends so that closes are clean.
            Message::Ping(_) | Message::Pong(_) | Message::Close(_) => {}
        }
    }
    drop(control);
    conn.done.cancel();
    let _ = tokio::time::timeout(CLOSE_TIMEOUT, writer).await;
}

/// The timestamp and image of a binary message.
fn image_input(
    session: &Session,
    app: &AppState,
    bytes: axum::body::Bytes,
) -> Result<(f64, FrameInput), ApiError> {
    let (t, image) = OwnedImage::from_message(bytes)?;
    // PNG and JPEG carry no timestamp: they are stamped on arrival.
    session.image_input(
        t.unwrap_or_else(unix_now),
        image,
        app.config.max_image_pixels,
    )
}

/// Queues a parsed frame, or answers why it could not be.
fn accept(
    session: &Arc<Session>,
    conn: &Arc<Connection>,
    seq: u64,
    received_at: f64,
    frame: Result<(f64, FrameInput), ApiError>,
) {
    let (t, input) = match frame {
        Ok(f) => f,
        Err(e) => {
            return conn.push(Outgoing::Error {
                seq,
                problem: e.problem(),
            });
        }
    };
    let guard = InFlight::new(conn);
    let target = conn.clone();
    let deliver = move |result: Result<Descriptor, ApiError>| {
        let item = match result {
            Ok(descriptor) => Outgoing::Descriptor {
                seq,
                received_at,
                descriptor: Box::new(descriptor),
            },
            Err(e) => Outgoing::Error {
                seq,
                problem: e.problem(),
            },
        };
        target.push(item);
        drop(guard);
    };
    match session.submit(t, input, Overflow::DropOldest, FrameSource::Stream, deliver) {
        Ok(dropped) => {
            conn.dropped.fetch_add(dropped as u64, Ordering::Relaxed);
        }
        // The whole pool is full and this session has nothing to push out:
        // the new frame is the one dropped.
        Err(ApiError::Unavailable(_)) => {
            conn.dropped.fetch_add(1, Ordering::Relaxed);
            metrics::counter!("glovetrack_frames_total", "source" => "stream", "outcome" => "dropped").increment(1);
        }
        Err(e) => conn.push(Outgoing::Error {
            seq,
            problem: e.problem(),
        }),
    }
}

fn render(conn: &Connection, item: Outgoing) -> Message {
    let text = match &item {
        Outgoing::Descriptor {
            seq,
            received_at,
            descriptor,
        } => serde_json::to_string(&DescriptorMessage {
            kind: "descriptor",
            seq: *seq,
            dropped: conn.dropped.swap(0, Ordering::Relaxed),
            received_at: *received_at,
            sent_at: unix_now(),
            descriptor: shape(descriptor, conn.layout, &conn.camera),
        }),
        Outgoing::Error { seq, problem } => serde_json::to_string(&ErrorMessage {
            kind: "error",
            seq: *seq,
            title: &problem.title,
            status: problem.status,
            detail: &problem.detail,
            problem_kind: &problem.kind,
        }),
    };
    Message::Text(text.unwrap_or_default().into())
}

async fn write_loop(
    mut sink: SplitSink<WebSocket, Message>,
    conn: Arc<Connection>,
    mut control: mpsc::Receiver<Message>,
    hello: Message,
    app: AppState,
) {
    let write_timeout = app.config.ws_write_timeout();
    let ping_every = app.config.ping_interval();
    let dead_after = ping_every * app.config.missed_pings.max(1);
    let send = async |sink: &mut SplitSink<WebSocket, Message>, m: Message| -> bool {
        matches!(
            tokio::time::timeout(write_timeout, sink.send(m)).await,
            Ok(Ok(()))
        )
    };
    if !send(&mut sink, hello).await {
        return conn.done.cancel();
    }
    let mut ping = tokio::time::interval_at(tokio::time::Instant::now() + ping_every, ping_every);
    ping.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut last_tick = tokio::time::Instant::now();
    let mut draining_until: Option<tokio::time::Instant> = None;
    let mut closed_at: Option<tokio::time::Instant> = None;
    loop {
        if closed_at.is_none()
            && let Some(until) = draining_until
            && (conn.is_drained() || tokio::time::Instant::now() >= until)
        {
            let _ = send(
                &mut sink,
                close_message(close_code::AWAY, "server shutting down"),
            )
            .await;
            closed_at = Some(tokio::time::Instant::now());
        }
        let close_deadline = closed_at.map(|t| t + CLOSE_TIMEOUT);
        let ok = tokio::select! {
            biased;
            message = control.recv() => match message {
                Some(m) => {
                    let is_close = matches!(m, Message::Close(_));
                    let ok = closed_at.is_none() && send(&mut sink, m).await;
                    if is_close { closed_at.get_or_insert_with(tokio::time::Instant::now); }
                    ok || is_close
                }
                None => break,
            },
            _ = conn.done.cancelled() => break,
            _ = conn.wake_writer.notified(), if closed_at.is_none() => {
                let mut ok = true;
                while let Some(item) = conn.pop() {
                    ok = send(&mut sink, render(&conn, item)).await;
                    if !ok { break; }
                }
                ok
            }
            _ = ping.tick(), if closed_at.is_none() => {
                // A tick far later than due means this process stalled, not
                // the peer: what it sent meanwhile is still unread, so its
                // silence starts over.
                let now = tokio::time::Instant::now();
                if now - last_tick > 2 * ping_every {
                    conn.heard();
                }
                last_tick = now;
                if conn.silent_for() > dead_after {
                    tracing::info!("stream peer silent for {:?}; closing", conn.silent_for());
                    let _ = tokio::time::timeout(Duration::from_millis(200),
                        sink.send(close_message(close_code::POLICY, "no answer to pings"))).await;
                    false
                } else {
                    send(&mut sink, Message::Ping(Default::default())).await
                }
            }
            _ = app.shutdown.cancelled(), if draining_until.is_none() => {
                draining_until = Some(tokio::time::Instant::now() + app.config.shutdown_grace());
                true
            }
            _ = tokio::time::sleep_until(draining_until.unwrap_or_else(tokio::time::Instant::now)), if draining_until.is_some() && closed_at.is_none() => true,
            _ = tokio::time::sleep_until(close_deadline.unwrap_or_else(tokio::time::Instant::now)), if close_deadline.is_some() => false,
        };
        if !ok {
            break;
        }
    }
    conn.done.cancel();
    let _ = tokio::time::timeout(Duration::from_millis(200), sink.close()).await;
}

/// Echoes every message back: the stream's socket handling without tracking.
pub async fn serve_echo(mut socket: WebSocket, app: AppState) {
    let write_timeout = app.config.ws_write_timeout();
    loop {
        let next = tokio::select! {
            next = socket.recv() => next,
            _ = app.shutdown.cancelled() => {
                let _ = socket.send(close_message(close_code::AWAY, "server shutting down")).await;
                // Wait briefly for the peer's close reply.
                let _ = tokio::time::timeout(CLOSE_TIMEOUT, async { while socket.recv().await.is_some() {} }).await;
                return;
            }
        };
        match next {
            None => return,
            Some(Err(e)) => {
                let (code, reason) = close_for(&e);
                let _ =
                    tokio::time::timeout(write_timeout, socket.send(close_message(code, reason)))
                        .await;
                return;
            }
            Some(Ok(m @ (Message::Text(_) | Message::Binary(_)))) => {
                if !matches!(
                    tokio::time::timeout(write_timeout, socket.send(m)).await,
                    Ok(Ok(()))
                ) {
                    return;
                }
            }
            Some(Ok(_)) => {}
        }
    }
}
