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
    /// Reconnect a session whose stream is lost (a replica died, the
    /// service restarted), trying for at most this many seconds; reports
    /// reconnection times and the frames lost.
    #[arg(long, value_name = "SECONDS")]
    pub reconnect: Option<f64>,
    /// After the run, track each session's frames here without interruption
    /// and report how far the descriptors received after a reconnection are
    /// from that run's (needs `--reconnect`).
    #[arg(long, requires = "reconnect")]
    pub compare: bool,
    /// The service's `--frame-iteration-budget`, for `--compare`.
    #[arg(long, default_value_t = 150)]
    pub budget: u32,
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

    /// The true joints of the `k`-th frame of a session starting at `offset`, if known.
    fn truth(&self, offset: usize, k: u64) -> Option<Joints> {
        match self {
            Source::Synthetic => None,
            Source::Sequence { frames, .. } => {
                let i = (offset + k as usize) % frames.len();
                serde_json::from_value(frames[i]["truth"]["joints"].clone()).ok()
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
    /// Time from losing a stream to the `hello` of the next one.
    reconnects: Vec<Duration>,
    /// Frames sent that the resumed session had not taken in.
    lost: u64,
    /// Frames not sent while no stream was open.
    skipped: u64,
}

/// The session's stream, as the two halves of its socket.
type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// Opens the session's stream, its first message `seq`; returns the
/// socket and its `hello`.
async fn open_stream(
    target: &Target,
    id: &str,
    seq: u64,
) -> Result<(Socket, serde_json::Value), String> {
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    let url = format!("ws://{}/v1/sessions/{id}/stream?seq={seq}", target.addr);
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
    let (mut socket, _) = tokio_tungstenite::connect_async(request)
        .await
        .map_err(|e| format!("{url}: {e}"))?;
    loop {
        match socket.next().await {
            Some(Ok(Message::Text(text))) => {
                let hello: serde_json::Value =
                    serde_json::from_str(text.as_str()).map_err(|e| e.to_string())?;
                if hello["type"] == "hello" {
                    return Ok((socket, hello));
                }
            }
            Some(Ok(_)) => {}
            Some(Err(e)) => return Err(format!("{url}: {e}")),
            None => return Err(format!("{url}: closed before hello")),
        }
    }
}

/// How one session is driven.
#[derive(Clone)]
struct Drive {
    target: Target,
    source: std::sync::Arc<Source>,
    offset: usize,
    rate: f64,
    length: Duration,
    /// Reconnect when the stream is lost, for this long at most.
    reconnect: Option<Duration>,
}

impl Drive {
    /// The timestamp of frame `k`.
    fn t(&self, k: u64) -> f64 {
        k as f64 / self.rate
    }
}

/// What became of one session's frames.
struct Outcome {
    result: SessionResult,
    /// Indices of the frames sent that the session took in (not those a
    /// failover lost).
    sent: Vec<u64>,
    /// Joints received after a reconnection, by frame index.
    resumed: Vec<(u64, Joints)>,
}

/// Streams frames at the rate for the length, reconnecting if asked.
async fn drive_session(drive: Drive) -> Result<Outcome, String> {
    let id = create_session(&drive.target, &drive.source.settings()).await?;
    let (socket, _) = open_stream(&drive.target, &id, 0).await?;
    let mut socket = Some(socket);
    let mut result = SessionResult::default();
    let mut resumed_joints = Vec::new();
    // The frames sent that the session took in (as far as is known).
    let mut sent_frames = Vec::new();
    // (seq, frame index, sent at) of the frames not yet answered.
    let mut in_flight: VecDeque<(u64, u64, Instant)> = VecDeque::new();
    let period = Duration::from_secs_f64(1.0 / drive.rate);
    let mut tick = tokio::time::interval(period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let start = tokio::time::Instant::now();
    let frames_in_run = (drive.length.as_secs_f64() * drive.rate).floor() as u64;
    // The next frame index, and the next message's seq (which goes on
    // counting across connections).
    let mut next = 0u64;
    let mut seq = 0u64;
    let mut reconnected = false;
    loop {
        let Some(live) = socket.as_mut() else {
            // The stream is lost: reconnect to whichever replica answers.
            let lost_at = Instant::now();
            let give_up = lost_at + drive.reconnect.unwrap_or_default();
            let (fresh, hello) = loop {
                match open_stream(&drive.target, &id, seq).await {
                    Ok(opened) => break opened,
                    Err(e) if Instant::now() >= give_up => {
                        return Err(format!("session {id}: no stream again: {e}"));
                    }
                    Err(_) => tokio::time::sleep(Duration::from_millis(50)).await,
                }
            };
            result.reconnects.push(lost_at.elapsed());
            // Every frame sent and not dropped was tracked before, or lost:
            // the session holds the first `held` of them.
            let held = hello["frames"].as_u64().unwrap_or(0);
            result.lost = result.sent.saturating_sub(held + result.dropped);
            let kept = (held + result.dropped) as usize;
            sent_frames.truncate(kept);
            // The frames still in flight will never be answered.
            in_flight.clear();
            reconnected = true;
            socket = Some(fresh);
            continue;
        };
        tokio::select! {
            _ = tick.tick(), if next < frames_in_run => {
                // Frames fall due in real time; those due while no stream
                // was open are not sent.
                let due = ((start.elapsed().as_secs_f64() * drive.rate) as u64).max(next);
                if due >= frames_in_run {
                    result.skipped += frames_in_run - next;
                    next = frames_in_run;
                    continue;
                }
                result.skipped += due - next;
                next = due;
                let text = drive.source.frame(drive.offset, next, drive.t(next))?;
                in_flight.push_back((seq, next, Instant::now()));
                sent_frames.push(next);
                next += 1;
                seq += 1;
                result.sent += 1;
                if live.send(Message::text(text)).await.is_err() && drive.reconnect.is_some() {
                    socket = None;
                }
            }
            message = live.next() => {
                let text = match message {
                    Some(Ok(Message::Text(text))) => text,
                    Some(Ok(Message::Close(_))) | None | Some(Err(_)) => {
                        if drive.reconnect.is_some() && next < frames_in_run {
                            socket = None;
                            continue;
                        }
                        break;
                    }
                    Some(Ok(_)) => continue,
                };
                let value: serde_json::Value = serde_json::from_str(text.as_str()).unwrap_or_default();
                let Some(got) = value["seq"].as_u64() else { continue };
                result.dropped += value["dropped"].as_u64().unwrap_or(0);
                if value["type"] == "error" {
                    result.errors += 1;
                }
                while let Some((s, k, sent)) = in_flight.front().copied() {
                    if s > got { break; }
                    in_flight.pop_front();
                    if s == got && value["type"] == "descriptor" {
                        result.latencies.push(sent.elapsed());
                        if reconnected
                            && let Ok(joints) = serde_json::from_value::<Joints>(value["joints"].clone())
                        {
                            resumed_joints.push((k, joints));
                        }
                    }
                }
                if next >= frames_in_run && in_flight.is_empty() { break; }
            }
            _ = tokio::time::sleep_until(start + drive.length + Duration::from_secs(5)), if next >= frames_in_run => break,
        }
    }
    if let Some(mut live) = socket {
        let _ = live.send(Message::Close(None)).await;
    }
    Ok(Outcome {
        result,
        sent: sent_frames,
        resumed: resumed_joints,
    })
}

type Joints = [[f64; 3]; 21];

/// How the descriptors received after reconnections compare, frame by
/// frame (mean joint distance, mm).
#[derive(Default)]
struct Comparison {
    /// From a run here on the very frames the session took in, without
    /// the failover: what the failover itself cost.
    failover: Vec<f64>,
    /// From a run here on every frame, none skipped while reconnecting:
    /// what the failover and the gap cost together.
    uninterrupted: Vec<f64>,
    /// The uninterrupted run's own error from the truth, on the same frames.
    own_error: Vec<f64>,
    /// The resumed session's error from the truth.
    resumed_error: Vec<f64>,
}

fn mean_distance_mm(a: &Joints, b: &Joints) -> f64 {
    a.iter()
        .zip(b.iter())
        .map(|(a, b)| {
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
        })
        .sum::<f64>()
        / a.len() as f64
        * 1e3
}

/// Tracks a session's frames here, once as sent and once without the
/// frames skipped while reconnecting, and compares them with what the
/// session answered after each reconnection.
fn compare(
    drive: &Drive,
    outcome: &Outcome,
    budget: u32,
    into: &mut Comparison,
) -> Result<(), String> {
    let Some(last) = outcome.resumed.iter().map(|(k, _)| *k).max() else {
        return Ok(());
    };
    let settings: crate::server::sessions::SessionSettings =
        serde_json::from_str(&drive.source.settings()).map_err(|e| e.to_string())?;
    let mut config = glovetrack_core::TrackerConfig::default();
    config.budget.iterations_per_frame = (budget > 0).then_some(budget);
    let tracker = || {
        crate::server::sessions::tracker_for(&settings, config.clone()).map_err(|e| e.to_string())
    };
    let run = |frames: &mut dyn Iterator<Item = u64>| -> Result<std::collections::HashMap<u64, Joints>, String> {
        let mut tracker = tracker()?;
        let mut joints = std::collections::HashMap::new();
        for k in frames {
            let text = drive.source.frame(drive.offset, k, drive.t(k))?;
            let frame: Frame = serde_json::from_str(&text).map_err(|e| e.to_string())?;
            joints.insert(k, tracker.track(frame.t, &frame.observations()).joints);
        }
        Ok(joints)
    };
    let as_sent = run(&mut outcome.sent.iter().copied().filter(|k| *k <= last))?;
    let every = run(&mut (0..=last))?;
    for (k, joints) in &outcome.resumed {
        into.failover.push(mean_distance_mm(joints, &as_sent[k]));
        into.uninterrupted.push(mean_distance_mm(joints, &every[k]));
        if let Some(truth) = drive.source.truth(drive.offset, *k) {
            into.own_error.push(mean_distance_mm(&every[k], &truth));
            into.resumed_error.push(mean_distance_mm(joints, &truth));
        }
    }
    Ok(())
}

fn percentile(sorted: &[Duration], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[i].as_secs_f64() * 1e3
}

fn percentile_of(sorted: &[f64], q: f64) -> f64 {
    glovetrack_core::eval::percentile(sorted, q).unwrap_or(f64::NAN)
}

pub fn run(args: LoadtestArgs) -> Result<(), CliError> {
    if !(args.rate > 0.0 && args.seconds > 0.0 && args.sessions > 0)
        || args.reconnect.is_some_and(|r| !(r >= 0.0 && r.is_finite()))
    {
        return Err(CliError::Input(
            "--sessions, --rate and --seconds must be positive, --reconnect a number of seconds"
                .into(),
        ));
    }
    let source = std::sync::Arc::new(Source::read(args.sequence.as_deref())?);
    let runtime = tokio::runtime::Runtime::new().map_err(|e| CliError::Other(e.to_string()))?;
    let drives: Vec<Drive> = (0..args.sessions)
        .map(|k| Drive {
            target: Target {
                addr: args.addr.clone(),
                token: args.token.clone(),
            },
            source: source.clone(),
            offset: source.offset(k, args.sessions),
            rate: args.rate,
            length: Duration::from_secs_f64(args.seconds),
            reconnect: args.reconnect.map(Duration::from_secs_f64),
        })
        .collect();
    let results = runtime.block_on(async {
        let tasks: Vec<_> = drives
            .iter()
            .map(|d| tokio::spawn(drive_session(d.clone())))
            .collect();
        let mut results = Vec::new();
        for t in tasks {
            results.push(t.await.map_err(|e| e.to_string()).and_then(|r| r));
        }
        results
    });
    let mut total = SessionResult::default();
    let mut comparison = Comparison::default();
    for (drive, r) in drives.iter().zip(results) {
        let outcome = r.map_err(CliError::Other)?;
        if args.compare {
            compare(drive, &outcome, args.budget, &mut comparison).map_err(CliError::Other)?;
        }
        let r = outcome.result;
        total.latencies.extend(r.latencies);
        total.dropped += r.dropped;
        total.errors += r.errors;
        total.sent += r.sent;
        total.reconnects.extend(r.reconnects);
        total.lost += r.lost;
        total.skipped += r.skipped;
    }
    total.latencies.sort();
    total.reconnects.sort();
    for v in [
        &mut comparison.failover,
        &mut comparison.uninterrupted,
        &mut comparison.own_error,
        &mut comparison.resumed_error,
    ] {
        v.sort_by(f64::total_cmp);
    }
    let fps = total.latencies.len() as f64 / args.seconds;
    let (p50, p99, max) = (
        percentile(&total.latencies, 0.5),
        percentile(&total.latencies, 0.99),
        percentile(&total.latencies, 1.0),
    );
    let (reconnect_p50, reconnect_p99) = (
        percentile(&total.reconnects, 0.5),
        percentile(&total.reconnects, 0.99),
    );
    let summarise = |v: &[f64]| serde_json::json!({"p50": percentile_of(v, 0.5), "p95": percentile_of(v, 0.95), "max": percentile_of(v, 1.0)});
    if args.json {
        let mut summary = serde_json::json!({
            "sessions": args.sessions, "rate_hz": args.rate, "seconds": args.seconds,
            "sent": total.sent, "descriptors": total.latencies.len(), "fps": fps,
            "p50_ms": p50, "p99_ms": p99, "max_ms": max, "dropped": total.dropped, "errors": total.errors,
        });
        if args.reconnect.is_some() {
            summary["reconnects"] = total.reconnects.len().into();
            summary["reconnect_p50_ms"] = reconnect_p50.into();
            summary["reconnect_p99_ms"] = reconnect_p99.into();
            summary["lost"] = total.lost.into();
            summary["skipped"] = total.skipped.into();
        }
        if args.compare {
            summary["after_reconnecting"] = serde_json::json!({
                "frames": comparison.failover.len(),
                "from_same_frames_mm": summarise(&comparison.failover),
                "from_uninterrupted_mm": summarise(&comparison.uninterrupted),
                "uninterrupted_error_mm": summarise(&comparison.own_error),
                "resumed_error_mm": summarise(&comparison.resumed_error),
            });
        }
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
        if args.reconnect.is_some() {
            say!(
                "reconnections {}: p50 {reconnect_p50:.0} ms, p99 {reconnect_p99:.0} ms; frames lost {}, not sent while reconnecting {}",
                total.reconnects.len(),
                total.lost,
                total.skipped
            )?;
        }
        if args.compare {
            let line = |v: &[f64]| {
                format!(
                    "p50 {:.2}, p95 {:.2}, max {:.2} mm",
                    percentile_of(v, 0.5),
                    percentile_of(v, 0.95),
                    percentile_of(v, 1.0)
                )
            };
            say!(
                "after reconnecting, {} frames: from a run on the same frames {}; from an uninterrupted run {}",
                comparison.failover.len(),
                line(&comparison.failover),
                line(&comparison.uninterrupted)
            )?;
            if !comparison.own_error.is_empty() {
                say!(
                    "  error from the truth: resumed {}; uninterrupted {}",
                    line(&comparison.resumed_error),
                    line(&comparison.own_error)
                )?;
            }
        }
    }
    Ok(())
}
