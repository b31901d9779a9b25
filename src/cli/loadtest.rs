//! `glovetrack loadtest`: drives N WebSocket sessions at F Hz against a
//! running service and reports round-trip latency (frame sent to its
//! descriptor received) and descriptors per second.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use glovetrack_core::model::{ANGLE_NAMES, forward_kinematics};
use glovetrack_core::{Camera, Frame, HandGeometry, Handedness, Joint, Marker, Params};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio_tungstenite::tungstenite::Message;

use super::CliError;

#[derive(clap::Args, Debug)]
pub struct LoadtestArgs {
    /// Address of the running service.
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub addr: String,
    /// Concurrent WebSocket sessions.
    #[arg(long, default_value_t = 20)]
    pub sessions: usize,
    /// Frames per second sent by each session.
    #[arg(long, default_value_t = 30.0)]
    pub rate: f64,
    /// Length of the measurement, seconds.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Stream this marker sequence instead of a synthetic open hand: its
    /// camera, hand and glove are the sessions' settings, and each session
    /// starts at its own place in it (session k of n at frame k/n of the
    /// way), looping.
    #[arg(long)]
    pub sequence: Option<std::path::PathBuf>,
    /// Bearer token, for a service started with `--token-file`.
    #[arg(long, env = "GLOVETRACK_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Where the sessions go.
#[derive(Clone, Debug)]
struct Target {
    addr: String,
    token: Option<String>,
}

impl Target {
    /// The `Authorization` header line, if a token is set.
    fn authorization(&self) -> Option<String> {
        self.token.as_ref().map(|t| format!("Bearer {t}"))
    }
}

/// What the sessions stream.
enum Source {
    /// [`synthetic_frame`], the same for every session.
    Synthetic,
    /// A recorded sequence: session settings and its frames' JSON.
    Sequence {
        settings: String,
        frames: Vec<serde_json::Value>,
    },
}

impl Source {
    fn read(path: Option<&std::path::Path>) -> Result<Source, CliError> {
        let Some(path) = path else {
            return Ok(Source::Synthetic);
        };
        let text = std::fs::read_to_string(path)
            .map_err(|e| CliError::Other(format!("{}: {e}", path.display())))?;
        let value: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| CliError::Input(format!("{}: {e}", path.display())))?;
        let mut settings = serde_json::Map::new();
        for key in ["camera", "hand", "glove"] {
            if let Some(v) = value.get(key) {
                settings.insert(key.into(), v.clone());
            }
        }
        let frames: Vec<serde_json::Value> = value["frames"]
            .as_array()
            .cloned()
            .unwrap_or_default()
            .into_iter()
            .filter(|f| f.get("markers").is_some())
            .collect();
        if frames.is_empty() {
            return Err(CliError::Input(format!(
                "{}: no marker frames to stream",
                path.display()
            )));
        }
        Ok(Source::Sequence {
            settings: serde_json::Value::Object(settings).to_string(),
            frames,
        })
    }

    fn settings(&self) -> String {
        match self {
            Source::Synthetic => synthetic_session_json(),
            Source::Sequence { settings, .. } => settings.clone(),
        }
    }

    /// The `k`-th frame a session starting at `offset` sends, at time `t`.
    fn frame(&self, offset: usize, k: u64, t: f64) -> Result<String, String> {
        match self {
            Source::Synthetic => {
                serde_json::to_string(&synthetic_frame(t)).map_err(|e| e.to_string())
            }
            Source::Sequence { frames, .. } => {
                let i = (offset + k as usize) % frames.len();
                let mut frame = serde_json::Map::new();
                frame.insert("t".into(), t.into());
                frame.insert("markers".into(), frames[i]["markers"].clone());
                Ok(serde_json::Value::Object(frame).to_string())
            }
        }
    }

    fn offset(&self, session: usize, sessions: usize) -> usize {
        match self {
            Source::Synthetic => 0,
            Source::Sequence { frames, .. } => session * frames.len() / sessions.max(1),
        }
    }
}

/// A synthetic marker frame of an open right hand, 0.5 m in front of a
/// [`Camera::vga`] camera, back of the hand to the camera, fingers up and
/// slowly flexing: a plausible stream for load tests and service tests.
pub fn synthetic_frame(t: f64) -> Frame {
    let camera = Camera::vga();
    let hand = HandGeometry::from_hand_length(0.185, Handedness::Right)
        .unwrap_or_else(|e| unreachable!("the default hand length is valid: {e}"));
    let mut angles = [0.0; ANGLE_NAMES.len()];
    for (a, name) in angles.iter_mut().zip(ANGLE_NAMES) {
        if name.ends_with("flexion") {
            *a = 0.3 + 0.2 * (2.0 * t).sin();
        }
    }
    let params = Params {
        position: [0.02 * t.sin(), 0.08, 0.5],
        orientation: [0.5, -0.5, 0.5, -0.5],
        angles,
    };
    let points = forward_kinematics(&hand, &params.to_pose());
    let markers = Joint::ALL
        .iter()
        .zip(points.iter())
        .map(|(joint, p)| {
            let uv = camera.project(p);
            Marker::at(*joint, uv.x, uv.y)
        })
        .collect();
    Frame {
        t,
        markers: Some(markers),
        ..Frame::default()
    }
}

/// The camera [`synthetic_frame`] is seen by, as session settings JSON.
pub fn synthetic_session_json() -> String {
    serde_json::json!({ "camera": Camera::vga() }).to_string()
}

/// Creates a session over plain HTTP/1.1. Written by hand because the
/// service's HTTP client crates are test-only dependencies and one POST
/// per session is all the tool needs.
async fn create_session(target: &Target, body: &str) -> Result<String, String> {
    let addr = &target.addr;
    let mut tcp = tokio::net::TcpStream::connect(addr)
        .await
        .map_err(|e| format!("connect {addr}: {e}"))?;
    let authorization = target
        .authorization()
        .map(|a| format!("Authorization: {a}\r\n"))
        .unwrap_or_default();
    let request = format!(
        "POST /v1/sessions HTTP/1.1\r\nHost: {addr}\r\n{authorization}Content-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    tcp.write_all(request.as_bytes())
        .await
        .map_err(|e| e.to_string())?;
    let mut answer = String::new();
    tcp.read_to_string(&mut answer)
        .await
        .map_err(|e| e.to_string())?;
    let json = answer.split("\r\n\r\n").nth(1).unwrap_or_default();
    let value: serde_json::Value =
        serde_json::from_str(json).map_err(|_| format!("unexpected answer: {answer}"))?;
    value["id"]
        .as_str()
        .map(str::to_string)
        .ok_or_else(|| format!("no session id in {json}"))
}

#[derive(Default)]
struct SessionResult {
    latencies: Vec<Duration>,
    dropped: u64,
    errors: u64,
    sent: u64,
}

async fn drive_session(
    target: Target,
    source: std::sync::Arc<Source>,
    offset: usize,
    rate: f64,
    length: Duration,
) -> Result<SessionResult, String> {
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    let id = create_session(&target, &source.settings()).await?;
    let url = format!("ws://{}/v1/sessions/{id}/stream", target.addr);
    let mut request = url
        .as_str()
        .into_client_request()
        .map_err(|e| format!("{url}: {e}"))?;
    if let Some(a) = target.authorization() {
        let value = a
            .parse()
            .map_err(|_| "the token is not a header value".to_string())?;
        request.headers_mut().insert("authorization", value);
    }
    let (socket, _) = tokio_tungstenite::connect_async(request)
        .await
        .map_err(|e| format!("{url}: {e}"))?;
    let (mut tx, mut rx) = socket.split();
    let mut result = SessionResult::default();
    let mut in_flight: VecDeque<(u64, Instant)> = VecDeque::new();
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / rate));
    let start = Instant::now();
    let end = tokio::time::Instant::now() + length;
    let mut seq = 0u64;
    let mut sending = true;
    loop {
        tokio::select! {
            _ = tick.tick(), if sending => {
                if tokio::time::Instant::now() >= end {
                    sending = false;
                    continue;
                }
                let text = source.frame(offset, seq, start.elapsed().as_secs_f64())?;
                in_flight.push_back((seq, Instant::now()));
                seq += 1;
                result.sent += 1;
                tx.send(Message::text(text)).await.map_err(|e| e.to_string())?;
            }
            message = rx.next() => {
                let Some(Ok(Message::Text(text))) = message else {
                    if matches!(message, None | Some(Ok(Message::Close(_)))) { break; }
                    continue;
                };
                let value: serde_json::Value = serde_json::from_str(text.as_str()).unwrap_or_default();
                let Some(got) = value["seq"].as_u64() else { continue };
                result.dropped += value["dropped"].as_u64().unwrap_or(0);
                if value["type"] == "error" {
                    result.errors += 1;
                }
                while let Some((s, sent)) = in_flight.front().copied() {
                    if s > got { break; }
                    in_flight.pop_front();
                    if s == got && value["type"] == "descriptor" {
                        result.latencies.push(sent.elapsed());
                    }
                }
                if !sending && in_flight.is_empty() { break; }
            }
            _ = tokio::time::sleep_until(end + Duration::from_secs(5)), if !sending => break,
        }
    }
    let _ = tx.send(Message::Close(None)).await;
    Ok(result)
}

fn percentile(sorted: &[Duration], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[i].as_secs_f64() * 1e3
}

pub fn run(args: LoadtestArgs) -> Result<(), CliError> {
    if !(args.rate > 0.0 && args.seconds > 0.0 && args.sessions > 0) {
        return Err(CliError::Input(
            "--sessions, --rate and --seconds must be positive".into(),
        ));
    }
    let source = std::sync::Arc::new(Source::read(args.sequence.as_deref())?);
    let runtime = tokio::runtime::Runtime::new().map_err(|e| CliError::Other(e.to_string()))?;
    let length = Duration::from_secs_f64(args.seconds);
    let results = runtime.block_on(async {
        let tasks: Vec<_> = (0..args.sessions)
            .map(|k| {
                let offset = source.offset(k, args.sessions);
                let target = Target {
                    addr: args.addr.clone(),
                    token: args.token.clone(),
                };
                tokio::spawn(drive_session(
                    target,
                    source.clone(),
                    offset,
                    args.rate,
                    length,
                ))
            })
            .collect();
        let mut results = Vec::new();
        for t in tasks {
            results.push(t.await.map_err(|e| e.to_string()).and_then(|r| r));
        }
        results
    });
    let mut total = SessionResult::default();
    for r in results {
        let r = r.map_err(CliError::Other)?;
        total.latencies.extend(r.latencies);
        total.dropped += r.dropped;
        total.errors += r.errors;
        total.sent += r.sent;
    }
    total.latencies.sort();
    let fps = total.latencies.len() as f64 / args.seconds;
    let (p50, p99, max) = (
        percentile(&total.latencies, 0.5),
        percentile(&total.latencies, 0.99),
        percentile(&total.latencies, 1.0),
    );
    if args.json {
        let summary = serde_json::json!({
            "sessions": args.sessions, "rate_hz": args.rate, "seconds": args.seconds,
            "sent": total.sent, "descriptors": total.latencies.len(), "fps": fps,
            "p50_ms": p50, "p99_ms": p99, "max_ms": max, "dropped": total.dropped, "errors": total.errors,
        });
        say!("{summary}")?;
    } else {
        say!(
            "{} sessions x {} Hz for {} s: sent {}, {} descriptors ({fps:.1} fps), round trip p50 {p50:.2} ms, p99 {p99:.2} ms, max {max:.2} ms; dropped {}, errors {}",
            args.sessions,
            args.rate,
            args.seconds,
            total.sent,
            total.latencies.len(),
            total.dropped,
            total.errors
        )?;
    }
    Ok(())
}
