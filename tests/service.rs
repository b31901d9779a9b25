//! The service over real sockets: reqwest and tokio-tungstenite clients
//! against `glovetrack::server::serve` on a loopback port.

use std::net::SocketAddr;
use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use glovetrack::cli::loadtest::synthetic_frame;
use glovetrack::core::{Camera, Tracker, TrackerConfig};
use glovetrack::server::{App, ServerConfig, serve};
use serde_json::{Value, json};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio::sync::oneshot;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::protocol::CloseFrame;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

const PROBLEM_JSON: &str = "application/problem+json";

struct TestApp {
    addr: SocketAddr,
    http: reqwest::Client,
    stop: Option<oneshot::Sender<()>>,
    done: tokio::task::JoinHandle<()>,
}

async fn spawn_app() -> TestApp {
    spawn_app_with(|_| {}).await
}

async fn spawn_app_with(tweak: impl FnOnce(&mut ServerConfig)) -> TestApp {
    let mut config = ServerConfig {
        workers: 2,
        ..ServerConfig::default()
    };
    tweak(&mut config);
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (stop, stopped) = oneshot::channel::<()>();
    let done = tokio::spawn(serve(listener, App::new(config).unwrap(), async {
        let _ = stopped.await;
    }));
    TestApp {
        addr,
        http: reqwest::Client::new(),
        stop: Some(stop),
        done,
    }
}

impl TestApp {
    fn url(&self, path: &str) -> String {
        format!("http://{}{path}", self.addr)
    }

    async fn create_session(&self) -> String {
        self.create_session_with(&json!({"camera": Camera::vga()}))
            .await
    }

    /// Creates a session with these settings, which must be accepted; its id.
    async fn create_session_with(&self, settings: &Value) -> String {
        let r = self
            .http
            .post(self.url("/v1/sessions"))
            .json(settings)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 201, "{settings}");
        r.json::<Value>().await.unwrap()["id"]
            .as_str()
            .unwrap()
            .to_string()
    }

    async fn post_frame(&self, id: &str, body: &Value) -> reqwest::Response {
        self.http
            .post(self.url(&format!("/v1/sessions/{id}/frames")))
            .json(body)
            .send()
            .await
            .unwrap()
    }

    /// Uploads a sequence (JSON text) as a job with `query`; its id.
    async fn start_job(&self, sequence: &str, query: &str) -> String {
        let r = self
            .http
            .post(self.url(&format!("/v1/sequences{query}")))
            .header("content-type", "application/json")
            .body(sequence.to_string())
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 202);
        r.json::<Value>().await.unwrap()["job"]
            .as_str()
            .unwrap()
            .to_string()
    }

    async fn session(&self, id: &str) -> Value {
        self.http
            .get(self.url(&format!("/v1/sessions/{id}")))
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap()
    }

    async fn connect(&self, id: &str) -> Ws {
        let url = format!("ws://{}/v1/sessions/{id}/stream", self.addr);
        tokio_tungstenite::connect_async(url.as_str())
            .await
            .unwrap()
            .0
    }

    /// Stops the server and waits for it to finish.
    async fn shutdown(mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        tokio::time::timeout(Duration::from_secs(15), self.done)
            .await
            .unwrap()
            .unwrap();
    }
}

fn frame(t: f64) -> Value {
    serde_json::to_value(synthetic_frame(t)).unwrap()
}

/// A sequence of `n` of the demo's frames at 30 Hz, for a VGA camera.
fn sequence_of(n: usize) -> Value {
    let frames: Vec<Value> = (0..n).map(|i| frame(i as f64 / 30.0)).collect();
    json!({"camera": Camera::vga(), "frames": frames})
}

/// The next text message as JSON (pings are skipped); panics on anything else.
async fn next_json(ws: &mut Ws) -> Value {
    loop {
        let m = tokio::time::timeout(Duration::from_secs(10), ws.next())
            .await
            .expect("a message within 10 s");
        match m {
            Some(Ok(Message::Text(t))) => return serde_json::from_str(t.as_str()).unwrap(),
            Some(Ok(Message::Ping(_) | Message::Pong(_))) => continue,
            other => panic!("expected a text message, got {other:?}"),
        }
    }
}

/// Reads until the server's close frame and returns its code (None when the
/// connection ends without one).
async fn close_code(ws: &mut Ws) -> Option<u16> {
    loop {
        match tokio::time::timeout(Duration::from_secs(10), ws.next())
            .await
            .expect("a close within 10 s")
        {
            Some(Ok(Message::Close(frame))) => return frame.map(|f| u16::from(f.code)),
            Some(Ok(_)) => continue,
            Some(Err(_)) | None => return None,
        }
    }
}

async fn assert_problem(r: reqwest::Response, status: u16, detail_has: &str) -> Value {
    let got = r.status().as_u16();
    let media = r
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_string())
        .unwrap_or_default();
    let body: Value = r.json().await.unwrap_or_default();
    assert_eq!(got, status, "{body}");
    assert!(media.starts_with(PROBLEM_JSON), "{media}");
    assert_eq!(body["status"], status);
    let detail = body["detail"].as_str().unwrap();
    assert!(
        detail.to_lowercase().contains(&detail_has.to_lowercase()),
        "{detail:?} lacks {detail_has:?}"
    );
    body
}

fn assert_descriptor(d: &Value) {
    assert!(
        ["tracking", "uncertain", "lost"].contains(&d["status"].as_str().unwrap()),
        "{d}"
    );
    assert_eq!(d["joints"].as_array().unwrap().len(), 21);
    assert_eq!(d["projected"].as_array().unwrap().len(), 21);
    assert_eq!(d["params"]["orientation"].as_array().unwrap().len(), 4);
    assert!(d["quality"]["rms_px"].is_number());
}

/// A raw HTTP exchange: writes `request`, returns what arrives before the
/// server closes (and whether it closed) within `wait`.
async fn raw_exchange(addr: SocketAddr, request: &[u8], wait: Duration) -> (String, bool) {
    let mut tcp = TcpStream::connect(addr).await.unwrap();
    tcp.write_all(request).await.unwrap();
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    let closed = tokio::time::timeout(wait, async {
        loop {
            match tcp.read(&mut buf).await {
                Ok(0) | Err(_) => return,
                Ok(n) => got.extend_from_slice(&buf[..n]),
            }
        }
    })
    .await
    .is_ok();
    (String::from_utf8_lossy(&got).to_string(), closed)
}

#[tokio::test]
async fn health_metrics_openapi_and_docs_are_served() {
    let app = spawn_app().await;
    let r = app.http.get(app.url("/healthz")).send().await.unwrap();
    assert_eq!(r.status(), 200);
    let spec: Value = app
        .http
        .get(app.url("/openapi.json"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(spec["openapi"], "3.1.0");
    assert_eq!(
        spec,
        serde_json::to_value(glovetrack::server::openapi::document()).unwrap()
    );
    let docs = app.http.get(app.url("/docs/")).send().await.unwrap();
    assert_eq!(docs.status(), 200);
    assert!(
        docs.text()
            .await
            .unwrap()
            .to_lowercase()
            .contains("swagger"),
        "the docs page is Swagger UI"
    );
    let ui = app
        .http
        .get(app.url("/docs/swagger-ui-bundle.js"))
        .send()
        .await
        .unwrap();
    assert_eq!(
        ui.status(),
        200,
        "the UI's script is served from the binary"
    );
    let id = app.create_session().await;
    assert_eq!(app.post_frame(&id, &frame(0.0)).await.status(), 200);
    let metrics = app
        .http
        .get(app.url("/metrics"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    for name in [
        "glovetrack_frames_total",
        "glovetrack_fit_seconds_bucket",
        "glovetrack_queue_depth",
        "glovetrack_sessions",
    ] {
        assert!(metrics.contains(name), "/metrics lacks {name}");
    }
    app.shutdown().await;
}

#[test]
fn the_checked_in_openapi_document_is_what_the_code_generates() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("openapi/openapi.json");
    let generated = glovetrack::server::openapi::document_json();
    if std::env::var_os("GLOVETRACK_WRITE_OPENAPI").is_some() {
        std::fs::write(&path, &generated).unwrap();
    }
    let checked_in = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        checked_in == generated,
        "openapi/openapi.json is stale: run `GLOVETRACK_WRITE_OPENAPI=1 cargo test --test service openapi` and commit it"
    );
}

#[tokio::test]
async fn the_page_is_served_with_its_hooks_and_its_assets_with_their_media_types() {
    let app = spawn_app().await;
    let page = app.http.get(app.url("/")).send().await.unwrap();
    assert_eq!(page.status(), 200);
    assert_eq!(page.headers()["content-type"], "text/html; charset=utf-8");
    let policy = page.headers()["content-security-policy"].to_str().unwrap();
    assert!(
        policy.contains("default-src 'self'"),
        "the page may load nothing from another host: {policy}"
    );
    let html = page.text().await.unwrap();
    for hook in [r#"id="status""#, r#"id="frames""#] {
        assert!(html.contains(hook), "the page lacks {hook}");
    }
    for (path, media_type, sample) in [
        (
            "/web/app.js",
            "text/javascript; charset=utf-8",
            "from '/client/glovetrack.js'",
        ),
        ("/web/style.css", "text/css; charset=utf-8", "#status"),
    ] {
        assert!(html.contains(path), "the page does not load {path}");
        let asset = app.http.get(app.url(path)).send().await.unwrap();
        assert_eq!(asset.status(), 200, "{path}");
        assert_eq!(asset.headers()["content-type"], media_type, "{path}");
        assert!(asset.text().await.unwrap().contains(sample), "{path}");
    }
    // The client module and its typings: importable from pages of any origin.
    for (path, media_type, sample) in [
        (
            "/client/glovetrack.js",
            "text/javascript; charset=utf-8",
            "new WebSocketImpl(",
        ),
        (
            "/client/glovetrack.d.ts",
            "application/typescript; charset=utf-8",
            "export class GlovetrackClient",
        ),
    ] {
        let asset = app
            .http
            .get(app.url(path))
            .header("origin", "https://elsewhere.example")
            .send()
            .await
            .unwrap();
        assert_eq!(asset.status(), 200, "{path}");
        let headers = asset.headers();
        assert_eq!(headers["content-type"], media_type, "{path}");
        assert_eq!(headers["access-control-allow-origin"], "*", "{path}");
        assert_eq!(headers["cache-control"], "no-cache", "{path}");
        assert!(asset.text().await.unwrap().contains(sample), "{path}");
    }
    let missing = app
        .http
        .get(app.url("/web/nothing.js"))
        .send()
        .await
        .unwrap();
    assert_eq!(missing.status(), 404);
    app.shutdown().await;
}

#[tokio::test]
async fn the_demo_sequence_is_a_valid_sequence_the_tracker_follows() {
    let app = spawn_app().await;
    let r = app
        .http
        .get(app.url("/v1/demo/sequence"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let sequence: glovetrack::core::Sequence = r.json().await.unwrap();
    sequence.validate().unwrap();
    assert_eq!(sequence.frames.len(), glovetrack::server::demo::DEMO_FRAMES);
    let r = app
        .http
        .post(app.url("/v1/sequences"))
        .json(&sequence)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let job = r.json::<Value>().await.unwrap()["job"]
        .as_str()
        .unwrap()
        .to_string();
    assert_eq!(wait_for_job(&app, &job).await["state"], "done");
    let lines = app
        .http
        .get(app.url(&format!("/v1/jobs/{job}/descriptors")))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let tracking = lines
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .filter(|d| d["status"] == "tracking")
        .count();
    assert!(
        tracking * 10 >= sequence.frames.len() * 9,
        "the demo should show tracking: {tracking} of {} frames",
        sequence.frames.len()
    );
    app.shutdown().await;
}

#[tokio::test]
async fn a_session_is_created_fed_over_rest_shown_and_deleted() {
    let app = spawn_app().await;
    let settings = json!({"camera": Camera::vga(), "hand": {"hand_length": 0.19}});
    let r = app
        .http
        .post(app.url("/v1/sessions"))
        .json(&settings)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let location = r
        .headers()
        .get("location")
        .unwrap()
        .to_str()
        .unwrap()
        .to_string();
    let id = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    assert_eq!(location, format!("/v1/sessions/{id}"));
    for (i, t) in [0.0, 0.033, 0.066].into_iter().enumerate() {
        let r = app.post_frame(&id, &frame(t)).await;
        assert_eq!(r.status(), 200);
        let d: Value = r.json().await.unwrap();
        assert_descriptor(&d);
        assert_eq!(d["frame"], i);
        assert_eq!(d["t"], t);
    }
    let view = app.session(&id).await;
    assert_eq!(view["frames"], 3);
    assert_eq!(view["last_descriptor"]["frame"], 2);
    assert_eq!(view["settings"]["hand"]["hand_length"], 0.19);
    let r = app
        .http
        .delete(app.url(&format!("/v1/sessions/{id}")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    assert_problem(
        app.http
            .get(app.url(&format!("/v1/sessions/{id}")))
            .send()
            .await
            .unwrap(),
        404,
        "no session",
    )
    .await;
    assert_problem(app.post_frame(&id, &frame(1.0)).await, 404, "no session").await;
    app.shutdown().await;
}

#[tokio::test]
async fn bad_session_settings_get_problem_documents() {
    let app = spawn_app_with(|c| c.json_body_limit = 4096).await;
    let post = |body: String, media: &'static str| {
        app.http
            .post(app.url("/v1/sessions"))
            .header("content-type", media)
            .body(body)
            .send()
    };
    assert_problem(
        post("{\"camera\": ".into(), "application/json")
            .await
            .unwrap(),
        400,
        "EOF",
    )
    .await;
    let mut camera = json!(Camera::vga());
    camera["fx"] = json!(0.0);
    assert_problem(
        post(json!({"camera": camera}).to_string(), "application/json")
            .await
            .unwrap(),
        422,
        "fx",
    )
    .await;
    // Cameras no lens can be: they would give joints that are no numbers.
    for (field, value, says) in [
        ("fx", json!(5e-324), "fx"),
        ("distortion", json!([10.0, 10.0, 10.0, 10.0]), "distortion"),
    ] {
        let mut camera = json!(Camera::vga());
        camera[field] = value;
        let body = json!({"camera": camera}).to_string();
        assert_problem(post(body, "application/json").await.unwrap(), 422, says).await;
    }
    let hand = json!({"camera": Camera::vga(), "hand": {"hand_length": 3.0}});
    assert_problem(
        post(hand.to_string(), "application/json").await.unwrap(),
        422,
        "hand_length",
    )
    .await;
    // Reference joints in millimetres where metres are meant.
    let millimetres = glovetrack::core::HandGeometry::default()
        .flat_joints()
        .map(|p| p.map(|c| c * 1e3));
    let hand = json!({"camera": Camera::vga(), "hand": {"reference_joints": millimetres}});
    assert_problem(
        post(hand.to_string(), "application/json").await.unwrap(),
        422,
        "longer than 20 cm",
    )
    .await;
    // Arrays where objects belong (serde would take them as the fields in order).
    for body in [
        json!({"camera": Camera::vga(), "hand": []}),
        json!({"camera": [640.0, 480.0, 500.0, 500.0, 320.0, 240.0]}),
        json!([Camera::vga()]),
        json!({"camera": Camera::vga(), "glove": []}),
    ] {
        assert_problem(
            post(body.to_string(), "application/json").await.unwrap(),
            422,
            "expected a JSON object",
        )
        .await;
    }
    let glove = json!({"camera": Camera::vga(), "glove": 7});
    assert_problem(
        post(glove.to_string(), "application/json").await.unwrap(),
        422,
        "glove",
    )
    .await;
    assert_problem(
        post(json!({"hand": {}}).to_string(), "application/json")
            .await
            .unwrap(),
        422,
        "camera",
    )
    .await;
    let plain = post(json!({"camera": Camera::vga()}).to_string(), "text/plain")
        .await
        .unwrap();
    assert_problem(plain, 415, "application/json").await;
    let huge = json!({"camera": Camera::vga(), "pad": "x".repeat(10_000)});
    assert_problem(
        post(huge.to_string(), "application/json").await.unwrap(),
        413,
        "bigger",
    )
    .await;
    app.shutdown().await;
}

#[tokio::test]
async fn bad_frames_get_problem_documents_and_the_session_goes_on() {
    let app = spawn_app().await;
    let id = app.create_session().await;
    let url = app.url(&format!("/v1/sessions/{id}/frames"));
    let raw = |body: &'static str, media: &'static str| {
        app.http
            .post(&url)
            .header("content-type", media)
            .body(body)
            .send()
    };
    assert_problem(
        raw("{oops", "application/json").await.unwrap(),
        400,
        "line 1",
    )
    .await;
    assert_problem(
        raw("t=1", "text/plain").await.unwrap(),
        415,
        "application/json",
    )
    .await;
    let far = json!({"t": 0.0, "markers": [{"joint": "wrist", "x": 1e6, "y": 3.0}]});
    assert_problem(app.post_frame(&id, &far).await, 422, "outside").await;
    let elbow = json!({"t": 0.0, "markers": [{"joint": "elbow", "x": 1.0, "y": 3.0}]});
    assert_problem(app.post_frame(&id, &elbow).await, 422, "elbow").await;
    assert_problem(
        app.post_frame(&id, &json!({"t": 0.0})).await,
        422,
        "markers",
    )
    .await;
    // Arrays where objects belong (serde would take them as the fields in order).
    assert_problem(
        app.post_frame(&id, &json!([0.0, []])).await,
        422,
        "expected a JSON object",
    )
    .await;
    assert_problem(
        app.post_frame(&id, &json!({"t": 0.0, "markers": [["wrist", 1.0, 3.0]]}))
            .await,
        422,
        "markers[0]: invalid type: sequence, expected a JSON object",
    )
    .await;
    assert_eq!(app.post_frame(&id, &frame(1.0)).await.status(), 200);
    assert_problem(app.post_frame(&id, &frame(0.5)).await, 422, "increase").await;
    // Image frames: checked, decoded and detected.
    let png = |body: Vec<u8>, query: &str| {
        app.http
            .post(format!("{url}{query}"))
            .header("content-type", "image/png")
            .body(body)
            .send()
    };
    // The glove appears: the search for it may take a few frames of the budget.
    let (mut used, mut glove_frames) = (Vec::new(), 0);
    for k in 0..10 {
        glove_frames += 1;
        let r = png(rendered_png(3), &format!("?t={}", 1.5 + 0.01 * k as f64))
            .await
            .unwrap();
        assert_eq!(r.status(), 200);
        let d: Value = r.json().await.unwrap();
        used = d["used"].as_array().unwrap().clone();
        if used.len() >= 5 {
            break;
        }
    }
    assert!(
        used.len() >= 5,
        "markers found in a rendered glove: {used:?}"
    );
    let r = png(png_bytes(640, 480), "?t=1.7").await.unwrap();
    assert_eq!(r.status(), 200, "a frame without a glove is still a frame");
    assert_problem(
        png(b"\x89PNG\r\n\x1a\n broken".to_vec(), "?t=1.8")
            .await
            .unwrap(),
        400,
        "image",
    )
    .await;
    // A frame refused once fitting has begun (its header was good, its data
    // is cut off) does not move the session's clock.
    let cut_off = png_bytes(640, 480)[..64].to_vec();
    let r = png(cut_off, "?t=1e300").await.unwrap();
    assert!(r.status().is_client_error(), "{}", r.status());
    assert_problem(
        png(png_claiming(100_000, 100_000), "?t=2").await.unwrap(),
        413,
        "pixels",
    )
    .await;
    assert_problem(png(png_bytes(640, 480), "").await.unwrap(), 400, "?t=").await;
    assert_problem(png(png_bytes(32, 32), "?t=2").await.unwrap(), 422, "camera").await;
    let rgba = app
        .http
        .post(&url)
        .header("content-type", "application/octet-stream")
        .body(vec![1u8; 30]);
    assert_problem(rgba.send().await.unwrap(), 400, "GTRGBA01").await;
    // After all that the session still tracks (the image frames were tracked too).
    let r = app.post_frame(&id, &frame(3.0)).await;
    assert_eq!(r.status(), 200);
    assert_eq!(r.json::<Value>().await.unwrap()["frame"], 2 + glove_frames);
    app.shutdown().await;
}

#[tokio::test]
async fn an_unknown_key_in_session_settings_is_a_422_naming_it() {
    let app = spawn_app().await;
    let post = |body: Value| app.http.post(app.url("/v1/sessions")).json(&body).send();
    let typo = json!({"camera": Camera::vga(), "hnad": {"hand_length": 0.18}});
    assert_problem(post(typo).await.unwrap(), 422, "unknown field `hnad`").await;
    let mut camera = json!(Camera::vga());
    camera["k1"] = json!(0.1);
    assert_problem(
        post(json!({"camera": camera})).await.unwrap(),
        422,
        "camera.k1: unknown field `k1`",
    )
    .await;
    let hand = json!({"camera": Camera::vga(), "hand": {"length": 0.18}});
    assert_problem(
        post(hand).await.unwrap(),
        422,
        "hand.length: unknown field `length`",
    )
    .await;
    let mut glove: Value = serde_json::from_str(include_str!("../gloves/unique.json")).unwrap();
    glove["colour"] = json!("red");
    assert_problem(
        post(json!({"camera": Camera::vga(), "glove": glove}))
            .await
            .unwrap(),
        422,
        "unknown field `colour`",
    )
    .await;
    // Malformed JSON stays 400, and the settings our own page sends still pass.
    let r = app
        .http
        .post(app.url("/v1/sessions"))
        .header("content-type", "application/json")
        .body(r#"{"camera": {"fx": 1,}}"#)
        .send()
        .await
        .unwrap();
    assert_problem(r, 400, "line 1").await;
    let ok = json!({"camera": Camera::vga(), "hand": {"handedness": "left"}, "glove": "unique"});
    assert_eq!(post(ok).await.unwrap().status(), 201);
    app.shutdown().await;
}

#[tokio::test]
async fn an_unknown_key_in_a_frame_or_an_upload_is_a_422_naming_it() {
    let app = spawn_app().await;
    let id = app.create_session().await;
    let mut typo = frame(0.0);
    typo["marker"] = json!([]);
    assert_problem(
        app.post_frame(&id, &typo).await,
        422,
        "unknown field `marker`",
    )
    .await;
    let mut marker = frame(0.0);
    marker["markers"][0]["z"] = json!(1.0);
    assert_problem(
        app.post_frame(&id, &marker).await,
        422,
        "markers[0].z: unknown field `z`",
    )
    .await;
    let mut ws = app.connect(&id).await;
    next_json(&mut ws).await;
    ws.send(Message::text(typo.to_string())).await.unwrap();
    let e = next_json(&mut ws).await;
    assert_eq!(
        (e["type"].as_str(), e["status"].as_u64()),
        (Some("error"), Some(422))
    );
    assert!(
        e["detail"]
            .as_str()
            .unwrap()
            .contains("unknown field `marker`"),
        "{e}"
    );
    let frames: Vec<Value> = (0..3).map(|i| frame(i as f64 / 30.0)).collect();
    let upload = json!({"camera": Camera::vga(), "frames": frames, "fps": 30});
    let r = app
        .http
        .post(app.url("/v1/sequences"))
        .json(&upload)
        .send()
        .await
        .unwrap();
    assert_problem(r, 422, "unknown field `fps`").await;
    app.shutdown().await;
}

#[tokio::test]
async fn unknown_routes_and_wrong_methods_answer_problem_documents() {
    let app = spawn_app().await;
    assert_problem(
        app.http.get(app.url("/v2/nothing")).send().await.unwrap(),
        404,
        "no route",
    )
    .await;
    let r = app.http.put(app.url("/v1/sessions")).send().await.unwrap();
    assert!(
        r.headers()
            .get("allow")
            .unwrap()
            .to_str()
            .unwrap()
            .contains("POST")
    );
    assert_problem(r, 405, "method").await;
    assert_problem(
        app.http.get(app.url("/v1/jobs/nope")).send().await.unwrap(),
        404,
        "no job",
    )
    .await;
    let id = app.create_session().await;
    let r = app
        .http
        .get(app.url(&format!("/v1/sessions/{id}/stream")))
        .send()
        .await
        .unwrap();
    assert!(
        r.status().is_client_error(),
        "a plain GET of the stream is refused: {}",
        r.status()
    );
    assert!(
        r.headers()
            .get("content-type")
            .unwrap()
            .to_str()
            .unwrap()
            .starts_with(PROBLEM_JSON)
    );
    app.shutdown().await;
}

#[tokio::test]
async fn too_many_request_headers_get_431() {
    let app = spawn_app().await;
    let mut request = String::from("GET /healthz HTTP/1.1\r\nHost: x\r\n");
    for i in 0..150 {
        request.push_str(&format!("X-Filler-{i}: {i}\r\n"));
    }
    request.push_str("\r\n");
    let (answer, _) = raw_exchange(app.addr, request.as_bytes(), Duration::from_secs(5)).await;
    assert!(answer.starts_with("HTTP/1.1 431"), "{answer}");
    app.shutdown().await;
}

#[tokio::test]
async fn slow_request_headers_and_idle_connections_are_cut_off() {
    let app = spawn_app_with(|c| c.header_timeout_ms = 300).await;
    let start = std::time::Instant::now();
    let (_, closed) = raw_exchange(
        app.addr,
        b"GET /healthz HTTP/1.1\r\nHost: x\r\n",
        Duration::from_secs(5),
    )
    .await;
    assert!(
        closed,
        "the server closes a connection whose headers never end"
    );
    assert!(start.elapsed() < Duration::from_secs(4));
    // So is a kept-alive connection that sends nothing after its answer.
    let start = std::time::Instant::now();
    let (answer, closed) = raw_exchange(
        app.addr,
        b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n",
        Duration::from_secs(5),
    )
    .await;
    assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
    assert!(closed, "an idle kept-alive connection is closed");
    assert!(start.elapsed() < Duration::from_secs(4));
    app.shutdown().await;
}

#[tokio::test]
async fn a_slow_request_body_gets_408() {
    let app = spawn_app_with(|c| c.body_idle_timeout_ms = 300).await;
    let request = b"POST /v1/sessions HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 200\r\n\r\n{\"camera\"";
    let (answer, _) = raw_exchange(app.addr, request, Duration::from_secs(5)).await;
    assert!(answer.starts_with("HTTP/1.1 408"), "{answer}");
    assert!(answer.contains(PROBLEM_JSON), "{answer}");
    app.shutdown().await;
}

#[tokio::test]
async fn a_stream_says_hello_then_answers_each_frame_in_order() {
    let app = spawn_app_with(|c| c.session_queue_depth = 16).await;
    let id = app.create_session().await;
    let mut ws = app.connect(&id).await;
    let hello = next_json(&mut ws).await;
    assert_eq!(hello["type"], "hello");
    assert_eq!(hello["protocol"], "glovetrack.stream");
    assert_eq!(hello["version"], 1);
    assert_eq!(hello["session"], id.as_str());
    assert_eq!(hello["frames"], 0);
    for i in 0..10u64 {
        ws.send(Message::text(frame(i as f64 / 30.0).to_string()))
            .await
            .unwrap();
    }
    for i in 0..10u64 {
        let d = next_json(&mut ws).await;
        assert_eq!(d["type"], "descriptor");
        assert_eq!(d["seq"], i);
        assert_eq!(d["frame"], i);
        assert_eq!(d["dropped"], 0);
        assert!(d["sent_at"].as_f64().unwrap() >= d["received_at"].as_f64().unwrap());
        assert_descriptor(&d);
    }
    let bye = CloseFrame {
        code: CloseCode::Normal,
        reason: "bye".into(),
    };
    ws.send(Message::Close(Some(bye))).await.unwrap();
    assert_eq!(
        close_code(&mut ws).await,
        Some(1000),
        "the server completes the close handshake"
    );
    app.shutdown().await;
}

#[tokio::test]
async fn a_bad_stream_message_gets_an_error_message_and_the_stream_goes_on() {
    let app = spawn_app().await;
    let id = app.create_session().await;
    let mut ws = app.connect(&id).await;
    next_json(&mut ws).await;
    ws.send(Message::text("{not json")).await.unwrap();
    let e = next_json(&mut ws).await;
    assert_eq!(
        (e["type"].as_str(), e["seq"].as_u64(), e["status"].as_u64()),
        (Some("error"), Some(0), Some(400))
    );
    let far = json!({"t": 0.0, "markers": [{"joint": "wrist", "x": -1e7, "y": 0.0}]});
    ws.send(Message::text(far.to_string())).await.unwrap();
    let e = next_json(&mut ws).await;
    assert_eq!(
        (e["seq"].as_u64(), e["status"].as_u64()),
        (Some(1), Some(422))
    );
    ws.send(Message::binary(b"\x89PNG\r\n\x1a\n broken".to_vec()))
        .await
        .unwrap();
    let e = next_json(&mut ws).await;
    assert_eq!(
        (e["seq"].as_u64(), e["status"].as_u64()),
        (Some(2), Some(400))
    );
    ws.send(Message::text(frame(0.0).to_string()))
        .await
        .unwrap();
    let d = next_json(&mut ws).await;
    assert_eq!(
        (d["type"].as_str(), d["seq"].as_u64(), d["frame"].as_u64()),
        (Some("descriptor"), Some(3), Some(0))
    );
    app.shutdown().await;
}

#[tokio::test]
async fn an_oversized_stream_message_closes_the_stream_with_1009() {
    let app = spawn_app_with(|c| c.ws_message_limit = 16 * 1024).await;
    let id = app.create_session().await;
    let mut ws = app.connect(&id).await;
    next_json(&mut ws).await;
    ws.send(Message::text("x".repeat(64 * 1024))).await.unwrap();
    assert_eq!(close_code(&mut ws).await, Some(1009));
    app.shutdown().await;
}

#[tokio::test]
async fn a_stream_from_a_foreign_origin_is_refused_with_403() {
    let app = spawn_app_with(|c| c.allowed_origins = vec!["https://glove.example".into()]).await;
    let id = app.create_session().await;
    let url = format!("ws://{}/v1/sessions/{id}/stream", app.addr);
    let with_origin = |origin: &str| {
        let mut request = url.as_str().into_client_request().unwrap();
        request
            .headers_mut()
            .insert("origin", origin.parse().unwrap());
        request
    };
    match tokio_tungstenite::connect_async(with_origin("https://evil.example")).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(response)) => {
            assert_eq!(response.status(), 403)
        }
        other => panic!("expected 403, got {other:?}"),
    }
    let (mut ws, _) = tokio_tungstenite::connect_async(with_origin("https://glove.example"))
        .await
        .unwrap();
    assert_eq!(next_json(&mut ws).await["type"], "hello");
    let own = format!("http://{}", app.addr);
    let (mut ws, _) = tokio_tungstenite::connect_async(with_origin(&own))
        .await
        .unwrap();
    assert_eq!(
        next_json(&mut ws).await["type"],
        "hello",
        "a same-origin page is allowed"
    );
    app.shutdown().await;
}

const GLOVE_ORIGIN: &str = "https://glove.example";

/// A header of a response as text ("" when absent).
fn header_text(r: &reqwest::Response, name: &str) -> String {
    r.headers()
        .get(name)
        .map(|v| v.to_str().unwrap().to_lowercase())
        .unwrap_or_default()
}

#[tokio::test]
async fn a_listed_origin_gets_a_204_preflight_and_cors_headers() {
    let app = spawn_app_with(|c| c.allowed_origins = vec![GLOVE_ORIGIN.into()]).await;
    let preflight = |origin: &'static str, path: &str| {
        app.http
            .request(reqwest::Method::OPTIONS, app.url(path))
            .header("origin", origin)
            .header("access-control-request-method", "POST")
            .header(
                "access-control-request-headers",
                "content-type, authorization",
            )
            .send()
    };
    for path in ["/v1/sessions", "/v1/sessions/abc/frames", "/v1/sequences"] {
        let r = preflight(GLOVE_ORIGIN, path).await.unwrap();
        assert_eq!(r.status(), 204, "{path}");
        assert_eq!(header_text(&r, "access-control-allow-origin"), GLOVE_ORIGIN);
        assert!(header_text(&r, "vary").contains("origin"), "{path}");
        let methods = header_text(&r, "access-control-allow-methods");
        for m in ["get", "post", "delete"] {
            assert!(methods.contains(m), "{methods}");
        }
        let headers = header_text(&r, "access-control-allow-headers");
        for h in ["content-type", "authorization"] {
            assert!(headers.contains(h), "{headers}");
        }
        assert!(!header_text(&r, "access-control-max-age").is_empty());
        let exposed = header_text(&r, "access-control-expose-headers");
        for h in ["location", "retry-after", "x-request-id"] {
            assert!(exposed.contains(h), "{exposed}");
        }
    }
    // The request itself: the origin echoed, the headers a page needs exposed.
    let r = app
        .http
        .post(app.url("/v1/sessions"))
        .header("origin", GLOVE_ORIGIN)
        .json(&json!({"camera": Camera::vga()}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    assert_eq!(header_text(&r, "access-control-allow-origin"), GLOVE_ORIGIN);
    let exposed = header_text(&r, "access-control-expose-headers");
    for h in ["location", "retry-after", "x-request-id"] {
        assert!(exposed.contains(h), "{exposed}");
    }
    // An unlisted origin's preflight is refused and allows nothing.
    let r = preflight("https://evil.example", "/v1/sessions")
        .await
        .unwrap();
    assert!(header_text(&r, "access-control-allow-origin").is_empty());
    assert!(header_text(&r, "access-control-allow-methods").is_empty());
    assert_problem(r, 403, "origin").await;
    // A GET is not refused, but gets no CORS headers, so the page cannot read it.
    let r = app
        .http
        .get(app.url("/healthz"))
        .header("origin", "https://evil.example")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert!(header_text(&r, "access-control-allow-origin").is_empty());
    app.shutdown().await;
}

#[tokio::test]
async fn a_post_from_an_unlisted_origin_is_refused_with_403() {
    let app = spawn_app_with(|c| c.allowed_origins = vec![GLOVE_ORIGIN.into()]).await;
    let settings = json!({"camera": Camera::vga()});
    let post = |origin: Option<&str>, path: &str, body: &Value| {
        let mut request = app.http.post(app.url(path)).json(body);
        if let Some(origin) = origin {
            request = request.header("origin", origin);
        }
        request.send()
    };
    let evil = Some("https://evil.example");
    let r = post(evil, "/v1/sessions", &settings).await.unwrap();
    assert_problem(r, 403, "--allowed-origins").await;
    let upload = json!({"camera": Camera::vga(), "frames": [frame(0.0)]});
    let r = post(evil, "/v1/sequences", &upload).await.unwrap();
    assert_problem(r, 403, "https://evil.example").await;
    // Scripts (no Origin), the service's own page and listed pages may.
    let id = app.create_session().await;
    let own = format!("http://{}", app.addr);
    for origin in [Some(own.as_str()), Some(GLOVE_ORIGIN)] {
        let r = post(origin, "/v1/sessions", &settings).await.unwrap();
        assert_eq!(r.status(), 201, "{origin:?}");
    }
    let r = post(evil, &format!("/v1/sessions/{id}/frames"), &frame(0.0))
        .await
        .unwrap();
    assert_problem(r, 403, "origin").await;
    let delete = app
        .http
        .delete(app.url(&format!("/v1/sessions/{id}")))
        .header("origin", "https://evil.example")
        .send()
        .await
        .unwrap();
    assert_problem(delete, 403, "origin").await;
    assert_eq!(
        app.session(&id).await["frames"],
        0,
        "the refused requests did nothing"
    );
    app.shutdown().await;
}

const TOKEN: &str = "s3cret-Token_1";

/// An app that needs one of the tokens of a token file.
async fn spawn_app_with_tokens(tweak: impl FnOnce(&mut ServerConfig)) -> TestApp {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tokens");
    std::fs::write(
        &path,
        format!("# who may use it\n\n{TOKEN}\nanother.token\n"),
    )
    .unwrap();
    spawn_app_with(|c| {
        c.token_file = Some(path.clone());
        tweak(c);
    })
    .await
}

#[tokio::test]
async fn without_a_token_the_api_answers_401_and_health_stays_open() {
    let app = spawn_app_with_tokens(|c| c.allowed_origins = vec![GLOVE_ORIGIN.into()]).await;
    let settings = json!({"camera": Camera::vga()});
    let create = |auth: Option<&str>| {
        let mut request = app.http.post(app.url("/v1/sessions")).json(&settings);
        if let Some(auth) = auth {
            request = request.header("authorization", auth);
        }
        request.send()
    };
    let r = create(None).await.unwrap();
    assert_eq!(header_text(&r, "www-authenticate"), "bearer");
    assert_problem(r, 401, "Authorization: Bearer").await;
    let r = create(Some("Bearer not-the-token")).await.unwrap();
    assert_eq!(header_text(&r, "www-authenticate"), "bearer");
    assert_problem(r, 401, "not one this service accepts").await;
    assert_problem(create(Some(TOKEN)).await.unwrap(), 401, "Bearer").await;
    let r = create(Some(&format!("Bearer {TOKEN}"))).await.unwrap();
    assert_eq!(r.status(), 201);
    let id = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let r = app
        .http
        .get(app.url(&format!("/v1/sessions/{id}")))
        .bearer_auth("another.token")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200, "every token of the file is accepted");
    for path in [
        format!("/v1/sessions/{id}"),
        "/v1/demo/sequence".into(),
        "/v1/jobs/nope".into(),
        "/v1/no-such-route".into(),
    ] {
        let r = app.http.get(app.url(&path)).send().await.unwrap();
        assert_problem(r, 401, "token").await;
    }
    for path in [
        "/healthz",
        "/readyz",
        "/metrics",
        "/",
        "/web/app.js",
        "/openapi.json",
        "/docs/",
    ] {
        let r = app.http.get(app.url(path)).send().await.unwrap();
        assert_eq!(r.status(), 200, "{path} needs no token");
    }
    // A preflight needs none, and a listed page can read a 401.
    let r = app
        .http
        .request(reqwest::Method::OPTIONS, app.url("/v1/sessions"))
        .header("origin", GLOVE_ORIGIN)
        .header("access-control-request-method", "POST")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    let r = app
        .http
        .get(app.url(&format!("/v1/sessions/{id}")))
        .header("origin", GLOVE_ORIGIN)
        .send()
        .await
        .unwrap();
    assert_eq!(header_text(&r, "access-control-allow-origin"), GLOVE_ORIGIN);
    assert_problem(r, 401, "token").await;
    app.shutdown().await;
}

/// Opens a stream offering `protocols` (and `authorization`, if given).
async fn connect_offering(
    app: &TestApp,
    id: &str,
    protocols: &str,
    authorization: Option<&str>,
) -> Result<(Ws, String), u16> {
    let url = format!("ws://{}/v1/sessions/{id}/stream", app.addr);
    let mut request = url.as_str().into_client_request().unwrap();
    let headers = request.headers_mut();
    if !protocols.is_empty() {
        headers.insert("sec-websocket-protocol", protocols.parse().unwrap());
    }
    if let Some(auth) = authorization {
        headers.insert("authorization", auth.parse().unwrap());
    }
    match tokio_tungstenite::connect_async(request).await {
        Ok((ws, response)) => {
            let selected = response
                .headers()
                .get("sec-websocket-protocol")
                .map(|v| v.to_str().unwrap().to_string())
                .unwrap_or_default();
            Ok((ws, selected))
        }
        Err(tokio_tungstenite::tungstenite::Error::Http(response)) => {
            Err(response.status().as_u16())
        }
        Err(e) => panic!("{e}"),
    }
}

#[tokio::test]
async fn a_stream_accepts_the_token_as_a_websocket_subprotocol() {
    let app = spawn_app_with_tokens(|_| {}).await;
    let r = app
        .http
        .post(app.url("/v1/sessions"))
        .bearer_auth(TOKEN)
        .json(&json!({"camera": Camera::vga()}))
        .send()
        .await
        .unwrap();
    let id = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let offer = format!("glovetrack, bearer.{TOKEN}");
    let (mut ws, selected) = connect_offering(&app, &id, &offer, None).await.unwrap();
    assert_eq!(selected, "glovetrack", "the token entry is never echoed");
    assert_eq!(next_json(&mut ws).await["type"], "hello");
    ws.send(Message::text(frame(0.0).to_string()))
        .await
        .unwrap();
    assert_eq!(next_json(&mut ws).await["type"], "descriptor");
    // A client that can set headers may send the token as usual.
    let auth = format!("Bearer {TOKEN}");
    let (mut ws, selected) = connect_offering(&app, &id, "", Some(&auth)).await.unwrap();
    assert_eq!(selected, "");
    assert_eq!(next_json(&mut ws).await["type"], "hello");
    for offer in [
        "glovetrack",
        "glovetrack, bearer.wrong",
        "glovetrack, s3cret-Token_1",
    ] {
        assert_eq!(
            connect_offering(&app, &id, offer, None).await.err(),
            Some(401),
            "{offer}"
        );
    }
    app.shutdown().await;
}

#[tokio::test]
async fn the_stream_selects_the_glovetrack_subprotocol_when_offered() {
    let app = spawn_app().await;
    let id = app.create_session().await;
    let (mut ws, selected) = connect_offering(&app, &id, "glovetrack", None)
        .await
        .unwrap();
    assert_eq!(selected, "glovetrack");
    assert_eq!(next_json(&mut ws).await["type"], "hello");
    // Without tokens a bearer entry is ignored, and still not echoed.
    let (mut ws, selected) = connect_offering(&app, &id, "bearer.x, glovetrack", None)
        .await
        .unwrap();
    assert_eq!(selected, "glovetrack");
    assert_eq!(next_json(&mut ws).await["type"], "hello");
    app.shutdown().await;
}

#[tokio::test]
async fn readyz_is_ready_while_serving_and_503_once_shutdown_has_begun() {
    use tower::ServiceExt;
    let app = spawn_app().await;
    let r = app.http.get(app.url("/readyz")).send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.json::<Value>().await.unwrap(), json!({"status": "ready"}));
    app.shutdown().await;
    // Once shutdown begins the listener closes, so the draining state is
    // seen by requests already on their way: asked of the router directly.
    let state = App::new(ServerConfig {
        workers: 1,
        ..ServerConfig::default()
    })
    .unwrap();
    state.shutdown.cancel();
    let request = axum::http::Request::get("/readyz")
        .body(axum::body::Body::empty())
        .unwrap();
    let response = glovetrack::server::app(state.clone())
        .oneshot(request)
        .await
        .unwrap();
    assert_eq!(response.status(), 503);
    assert_eq!(response.headers()["content-type"], PROBLEM_JSON);
    state.pool.shutdown();
}

#[tokio::test]
async fn a_client_that_reconnects_resumes_its_session() {
    let app = spawn_app().await;
    let id = app.create_session().await;
    let mut ws = app.connect(&id).await;
    next_json(&mut ws).await;
    for i in 0..3 {
        ws.send(Message::text(frame(i as f64 * 0.1).to_string()))
            .await
            .unwrap();
        next_json(&mut ws).await;
    }
    drop(ws); // The connection drops without a close handshake.
    let mut ws = app.connect(&id).await;
    let hello = next_json(&mut ws).await;
    assert_eq!(hello["frames"], 3);
    assert_eq!(hello["last_frame"], 2);
    ws.send(Message::text(frame(1.0).to_string()))
        .await
        .unwrap();
    let d = next_json(&mut ws).await;
    assert_eq!((d["seq"].as_u64(), d["frame"].as_u64()), (Some(0), Some(3)));
    app.shutdown().await;
}

#[tokio::test]
async fn the_stream_cap_answers_503() {
    let app = spawn_app_with(|c| c.max_streams = 1).await;
    let id = app.create_session().await;
    let mut first = app.connect(&id).await;
    next_json(&mut first).await;
    let url = format!("ws://{}/v1/sessions/{id}/stream", app.addr);
    match tokio_tungstenite::connect_async(url.as_str()).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(response)) => {
            assert_eq!(response.status(), 503)
        }
        other => panic!("expected 503, got {other:?}"),
    }
    drop(first);
    // The place frees once the first stream has ended.
    let mut reopened = false;
    for _ in 0..50 {
        if let Ok((mut ws, _)) = tokio_tungstenite::connect_async(url.as_str()).await {
            assert_eq!(next_json(&mut ws).await["type"], "hello");
            reopened = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert!(reopened);
    app.shutdown().await;
}

#[tokio::test]
async fn deleting_a_session_closes_its_streams_with_4404() {
    let app = spawn_app().await;
    let id = app.create_session().await;
    let mut ws = app.connect(&id).await;
    next_json(&mut ws).await;
    let r = app
        .http
        .delete(app.url(&format!("/v1/sessions/{id}")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    assert_eq!(close_code(&mut ws).await, Some(4404));
    app.shutdown().await;
}

#[tokio::test]
async fn a_silent_peer_is_disconnected_after_missed_pings() {
    let app = spawn_app_with(|c| {
        c.ping_interval_ms = 100;
        c.missed_pings = 3;
    })
    .await;
    let id = app.create_session().await;
    let mut ws = app.connect(&id).await;
    assert_eq!(next_json(&mut ws).await["type"], "hello");
    assert_eq!(app.session(&id).await["streams"], 1);
    // Not reading means not answering pings: a half-open peer.
    let mut gone = false;
    for _ in 0..50 {
        tokio::time::sleep(Duration::from_millis(100)).await;
        if app.session(&id).await["streams"] == 0 {
            gone = true;
            break;
        }
    }
    assert!(gone, "the server drops a peer that answers no pings");
    // The client sees the close frame, or a reset if it tries to answer the
    // queued pings after the server left; either way the stream ends.
    let code = close_code(&mut ws).await;
    assert!(matches!(code, Some(1008) | None), "{code:?}");
    app.shutdown().await;
}

#[tokio::test]
async fn a_stream_outlives_a_stall_of_the_server_longer_than_its_ping_deadline() {
    let app = spawn_app_with(|c| {
        c.ping_interval_ms = 100;
        c.missed_pings = 3;
    })
    .await;
    let id = app.create_session().await;
    let mut ws = app.connect(&id).await;
    assert_eq!(next_json(&mut ws).await["type"], "hello");
    ws.send(Message::Text(frame(0.0).to_string().into()))
        .await
        .unwrap();
    assert_eq!(next_json(&mut ws).await["type"], "descriptor");
    // The test's runtime runs the server too: blocking it stalls the server
    // for ten times its ping deadline, as a SIGSTOP or a paused VM does.
    std::thread::sleep(Duration::from_secs(3));
    // The server wakes to its overdue ping tick before it reads anything.
    tokio::time::sleep(Duration::from_millis(50)).await;
    ws.send(Message::Text(frame(0.1).to_string().into()))
        .await
        .unwrap();
    let m = next_json(&mut ws).await;
    assert_eq!(m["type"], "descriptor", "{m}");
    assert_eq!(app.session(&id).await["streams"], 1);
    app.shutdown().await;
}

#[tokio::test]
async fn a_flooding_stream_drops_its_oldest_frames_and_says_how_many() {
    let app = spawn_app_with(|c| {
        c.workers = 1;
        c.session_queue_depth = 2;
        c.stream_outbox_depth = 4;
    })
    .await;
    let id = app.create_session().await;
    let mut ws = app.connect(&id).await;
    next_json(&mut ws).await;
    let sent = 400u64;
    for i in 0..sent {
        ws.feed(Message::text(frame(i as f64 * 0.01).to_string()))
            .await
            .unwrap();
    }
    ws.flush().await.unwrap();
    let (mut descriptors, mut dropped, mut last_seq) = (0u64, 0u64, None);
    loop {
        let d = next_json(&mut ws).await;
        assert_eq!(d["type"], "descriptor", "{d}");
        let seq = d["seq"].as_u64().unwrap();
        assert!(
            last_seq.is_none_or(|l| seq > l),
            "descriptors stay in order"
        );
        last_seq = Some(seq);
        descriptors += 1;
        dropped += d["dropped"].as_u64().unwrap();
        if seq == sent - 1 {
            break;
        }
    }
    assert_eq!(
        descriptors + dropped,
        sent,
        "every frame is answered or counted as dropped"
    );
    assert!(
        dropped > 0,
        "a flood of {sent} frames on one worker drops some"
    );
    assert!(app.session(&id).await["queued"].as_u64().unwrap() <= 2);
    app.shutdown().await;
}

#[tokio::test]
async fn rest_overload_answers_429_with_retry_after() {
    let app = spawn_app_with(|c| {
        c.workers = 1;
        c.session_queue_depth = 1;
    })
    .await;
    // A long job keeps the only worker busy between the session's frames.
    let sequence = sequence_of(3000);
    let r = app
        .http
        .post(app.url("/v1/sequences"))
        .json(&sequence)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let id = app.create_session().await;
    let posts = (0..40).map(|i| {
        let (app, id) = (&app, &id);
        async move { app.post_frame(id, &frame(i as f64 * 0.01)).await }
    });
    let answers = futures_util::future::join_all(posts).await;
    let mut too_many = 0;
    for r in answers {
        match r.status().as_u16() {
            429 => {
                assert_eq!(r.headers().get("retry-after").unwrap(), "1");
                too_many += 1;
            }
            // Concurrent posts may also arrive out of timestamp order.
            200 | 422 => {}
            s => panic!("unexpected status {s}"),
        }
    }
    assert!(
        too_many > 0,
        "a session with one queue place refuses concurrent frames"
    );
    app.shutdown().await;
}

#[tokio::test]
async fn the_session_cap_answers_503_with_retry_after() {
    let app = spawn_app_with(|c| c.max_sessions = 2).await;
    app.create_session().await;
    let second = app.create_session().await;
    let r = app
        .http
        .post(app.url("/v1/sessions"))
        .json(&json!({"camera": Camera::vga()}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.headers().get("retry-after").unwrap(), "1");
    assert_problem(r, 503, "maximum").await;
    app.http
        .delete(app.url(&format!("/v1/sessions/{second}")))
        .send()
        .await
        .unwrap();
    app.create_session().await;
    app.shutdown().await;
}

#[tokio::test]
async fn idle_sessions_expire_and_streamed_ones_do_not() {
    let app = spawn_app_with(|c| c.session_idle_secs = 1).await;
    let idle = app.create_session().await;
    let streamed = app.create_session().await;
    let _ws = app.connect(&streamed).await;
    let mut expired = false;
    for _ in 0..50 {
        tokio::time::sleep(Duration::from_millis(100)).await;
        // Looking at a session does not keep it alive.
        if app
            .http
            .get(app.url(&format!("/v1/sessions/{idle}")))
            .send()
            .await
            .unwrap()
            .status()
            == 404
        {
            expired = true;
            break;
        }
    }
    assert!(expired, "an idle session is removed after its idle time");
    assert_eq!(
        app.session(&streamed).await["streams"],
        1,
        "a session with a stream attached stays"
    );
    app.shutdown().await;
}

async fn wait_for_job(app: &TestApp, job: &str) -> Value {
    for _ in 0..300 {
        let status: Value = app
            .http
            .get(app.url(&format!("/v1/jobs/{job}")))
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        if status["state"] == "done" || status["state"] == "failed" {
            return status;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    panic!("job {job} did not finish");
}

#[tokio::test]
async fn a_job_a_stream_the_command_line_and_direct_tracking_give_identical_joints() {
    let app = spawn_app().await;
    let sequence = sequence_of(30);
    let r = app
        .http
        .post(app.url("/v1/sequences?causal=true"))
        .json(&sequence)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let job = r.json::<Value>().await.unwrap()["job"]
        .as_str()
        .unwrap()
        .to_string();
    let status = wait_for_job(&app, &job).await;
    assert_eq!(
        (status["state"].as_str(), status["progress"].as_f64()),
        (Some("done"), Some(1.0))
    );
    let r = app
        .http
        .get(app.url(&format!("/v1/jobs/{job}/descriptors")))
        .send()
        .await
        .unwrap();
    assert_eq!(
        r.headers().get("content-type").unwrap(),
        "application/jsonl"
    );
    let from_job: Vec<Value> = r
        .text()
        .await
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(from_job.len(), 30);

    let (seq, hand) = glovetrack::core::Sequence::from_json(&sequence.to_string()).unwrap();
    // A job tracks with the default tuning, a live session within the frame budget.
    let mut batch = Tracker::new(seq.camera.clone(), hand.clone(), TrackerConfig::default());
    let live_config = ServerConfig::default().session_tracker();
    let budget = live_config.budget.iterations_per_frame.unwrap();
    let mut live = Tracker::new(seq.camera.clone(), hand, live_config);
    let id = app.create_session().await;
    let mut ws = app.connect(&id).await;
    next_json(&mut ws).await;
    for (i, f) in seq.frames.iter().enumerate() {
        ws.send(Message::text(serde_json::to_string(f).unwrap()))
            .await
            .unwrap();
        let streamed = next_json(&mut ws).await;
        let direct = serde_json::to_value(live.track(f.t, &f.observations())).unwrap();
        assert_eq!(
            streamed["joints"], direct["joints"],
            "frame {i}: stream and direct tracking agree"
        );
        assert!(streamed["quality"]["iterations"].as_u64().unwrap() <= u64::from(budget));
        let direct = serde_json::to_value(batch.track(f.t, &f.observations())).unwrap();
        assert_eq!(
            from_job[i]["joints"], direct["joints"],
            "frame {i}: job and direct tracking agree"
        );
    }
    assert!(
        from_job[0]["quality"]["iterations"].as_u64().unwrap() > u64::from(budget),
        "the first frame's search is dearer than a live frame may be"
    );
    // And the command line, on the same input.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sequence.json");
    std::fs::write(&path, sequence.to_string()).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_glovetrack"))
        .args(["track", "--causal"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let from_cli: Vec<Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(from_cli.len(), 30);
    for (i, (cli, job)) in from_cli.iter().zip(&from_job).enumerate() {
        assert_eq!(
            cli["joints"], job["joints"],
            "frame {i}: glovetrack track and the job agree"
        );
    }
    let r = app
        .http
        .delete(app.url(&format!("/v1/jobs/{job}")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    assert_problem(
        app.http
            .get(app.url(&format!("/v1/jobs/{job}")))
            .send()
            .await
            .unwrap(),
        404,
        "no job",
    )
    .await;
    app.shutdown().await;
}

/// Uploads a sequence as a job (with `query`), waits, and returns its descriptors.
async fn job_descriptors(app: &TestApp, sequence: &str, query: &str) -> Vec<Value> {
    let job = app.start_job(sequence, query).await;
    let status = wait_for_job(app, &job).await;
    assert_eq!(status["state"], "done", "{status}");
    assert_eq!(status["frames_done"], status["frames"], "{status}");
    app.http
        .get(app.url(&format!("/v1/jobs/{job}/descriptors")))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[tokio::test]
async fn each_job_mode_gives_the_joints_of_the_same_track_mode() {
    let app = spawn_app().await;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("noisy.json");
    let run = run_glovetrack;
    let p = path.to_str().unwrap();
    run(&[
        "synth", "--frames", "40", "--noise", "2", "--seed", "5", "-o", p,
    ]);
    let sequence = std::fs::read_to_string(&path).unwrap();
    let mut joints_by_mode = Vec::new();
    for (query, flag) in [
        ("?smooth=true", "--smooth"),
        ("", ""),
        ("?causal=true", "--causal"),
    ] {
        let from_job = job_descriptors(&app, &sequence, query).await;
        let args: Vec<&str> = ["track", flag, p]
            .into_iter()
            .filter(|a| !a.is_empty())
            .collect();
        let from_cli: Vec<Value> = String::from_utf8(run(&args))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!((from_job.len(), from_cli.len()), (40, 40), "{query}");
        for (i, (job, cli)) in from_job.iter().zip(&from_cli).enumerate() {
            assert_eq!(job["frame"], i);
            assert_eq!(job["joints"], cli["joints"], "{query}: frame {i}");
        }
        joints_by_mode.push(
            from_job
                .iter()
                .map(|d| d["joints"].clone())
                .collect::<Vec<_>>(),
        );
    }
    for (a, b) in [(0, 1), (1, 2), (0, 2)] {
        assert_ne!(
            joints_by_mode[a], joints_by_mode[b],
            "modes {a} and {b} agree"
        );
    }
    for (query, detail) in [
        ("?smooth=maybe", "smooth"),
        ("?causal=true&smooth=true", "exclude each other"),
    ] {
        assert_problem(
            app.http
                .post(app.url(&format!("/v1/sequences{query}")))
                .header("content-type", "application/json")
                .body(sequence.clone())
                .send()
                .await
                .unwrap(),
            400,
            detail,
        )
        .await;
    }
    app.shutdown().await;
}

#[tokio::test]
async fn a_multipart_upload_runs_with_marker_and_image_frames() {
    let app = spawn_app().await;
    let sequence = sequence_of(5);
    let form = reqwest::multipart::Form::new().text("sequence", sequence.to_string());
    let r = app
        .http
        .post(app.url("/v1/sequences"))
        .multipart(form)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let job = r.json::<Value>().await.unwrap()["job"]
        .as_str()
        .unwrap()
        .to_string();
    assert_eq!(wait_for_job(&app, &job).await["state"], "done");

    let with_image =
        json!({"camera": Camera::vga(), "frames": [{"t": 0.0, "image": "frames/0.png"}]});
    let image = reqwest::multipart::Part::bytes(rendered_png(4))
        .mime_str("image/png")
        .unwrap();
    // No percent-encoding: reqwest would send `name*=` (RFC 7578 forbids it).
    let form = reqwest::multipart::Form::new()
        .percent_encode_noop()
        .text("sequence", with_image.to_string())
        .part("frames/0.png", image);
    let r = app
        .http
        .post(app.url("/v1/sequences"))
        .multipart(form)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let job = r.json::<Value>().await.unwrap()["job"]
        .as_str()
        .unwrap()
        .to_string();
    assert_eq!(wait_for_job(&app, &job).await["state"], "done");
    let lines = app
        .http
        .get(app.url(&format!("/v1/jobs/{job}/descriptors")))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let d: Value = serde_json::from_str(lines.lines().next().unwrap()).unwrap();
    assert!(
        d["used"].as_array().unwrap().len() >= 5,
        "the uploaded image was detected: {}",
        d["used"]
    );
    let r = app
        .http
        .post(app.url("/v1/sequences"))
        .json(&with_image)
        .send()
        .await
        .unwrap();
    assert_problem(r, 422, "multipart").await;
    let form = reqwest::multipart::Form::new().text("other", "x");
    let r = app
        .http
        .post(app.url("/v1/sequences"))
        .multipart(form)
        .send()
        .await
        .unwrap();
    assert_problem(r, 422, "sequence").await;
    app.shutdown().await;
}

/// Runs the binary; its stdout, after asserting it succeeded.
fn run_glovetrack(args: &[&str]) -> Vec<u8> {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_glovetrack"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

fn joints_of(descriptors: &[u8]) -> Vec<Value> {
    String::from_utf8_lossy(descriptors)
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap()["joints"].clone())
        .collect()
}

#[tokio::test]
async fn a_steadied_image_job_measures_the_glove_first_as_track_does() {
    use base64::Engine;
    let app = spawn_app().await;
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    // Discs 0.02 hand lengths proud, the tracker told the flat file.
    let mut sewn: Value = serde_json::from_str(include_str!("../gloves/unique.json")).unwrap();
    sewn["surface"]["disc_height"] = json!(0.02);
    std::fs::write(path("sewn.json"), sewn.to_string()).unwrap();
    run_glovetrack(&[
        "synth",
        "--frames",
        "120",
        "--seed",
        "1103",
        "--images",
        &path("frames"),
        "--glove-file",
        &path("sewn.json"),
        "-o",
        &path("recording.json"),
    ]);
    let mut recording: Value =
        serde_json::from_str(&std::fs::read_to_string(path("recording.json")).unwrap()).unwrap();
    recording["glove"] = json!("unique");
    std::fs::write(path("nominal.json"), recording.to_string()).unwrap();
    let from_track = joints_of(&run_glovetrack(&["track", &path("nominal.json")]));
    std::fs::write(path("flat.json"), r#"{"glove":{"learn":false}}"#).unwrap();
    let unmeasured = joints_of(&run_glovetrack(&[
        "track",
        "--config",
        &path("flat.json"),
        &path("nominal.json"),
    ]));
    assert_ne!(
        from_track, unmeasured,
        "measuring the glove changed nothing"
    );

    // The same frames uploaded inline.
    for frame in recording["frames"].as_array_mut().unwrap() {
        let file = frame.as_object_mut().unwrap().remove("image").unwrap();
        let bytes = std::fs::read(dir.path().join(file.as_str().unwrap())).unwrap();
        frame["image_base64"] = json!(base64::engine::general_purpose::STANDARD.encode(bytes));
    }
    let from_job: Vec<Value> = job_descriptors(&app, &recording.to_string(), "")
        .await
        .into_iter()
        .map(|d| d["joints"].clone())
        .collect();
    assert_eq!(from_job.len(), 120);
    assert!(
        from_job == from_track,
        "the job's joints differ from track's"
    );
    app.shutdown().await;
}

#[tokio::test]
async fn a_full_job_table_makes_room_by_forgetting_the_oldest_finished_job() {
    let app = spawn_app_with(|c| c.max_jobs = 1).await;
    let sequence = json!({"camera": Camera::vga(), "frames": [frame(0.0), frame(0.1)]});
    let post = || {
        app.http
            .post(app.url("/v1/sequences"))
            .json(&sequence)
            .send()
    };
    let first = post().await.unwrap().json::<Value>().await.unwrap()["job"]
        .as_str()
        .unwrap()
        .to_string();
    assert_eq!(wait_for_job(&app, &first).await["state"], "done");
    let second = post().await.unwrap();
    assert_eq!(second.status(), 202);
    let first_now = app
        .http
        .get(app.url(&format!("/v1/jobs/{first}")))
        .send()
        .await
        .unwrap();
    assert_problem(first_now, 404, "no job").await;
    app.shutdown().await;
}

#[tokio::test]
async fn shutdown_answers_in_flight_frames_then_closes_streams_with_1001() {
    let app = spawn_app().await;
    let id = app.create_session().await;
    let mut ws = app.connect(&id).await;
    next_json(&mut ws).await;
    for i in 0..3 {
        ws.send(Message::text(frame(i as f64 * 0.1).to_string()))
            .await
            .unwrap();
    }
    // Let the frames arrive, then stop the service.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let TestApp { stop, done, .. } = app;
    stop.unwrap().send(()).unwrap();
    for i in 0..3u64 {
        assert_eq!(next_json(&mut ws).await["seq"], i);
    }
    assert_eq!(close_code(&mut ws).await, Some(1001));
    tokio::time::timeout(Duration::from_secs(15), done)
        .await
        .unwrap()
        .unwrap();
}

#[tokio::test]
async fn the_echo_mode_sends_every_message_back() {
    let app = spawn_app().await;
    let id = app.create_session().await;
    let url = format!("ws://{}/v1/sessions/{id}/stream?echo=true", app.addr);
    let (mut ws, _) = tokio_tungstenite::connect_async(url.as_str())
        .await
        .unwrap();
    ws.send(Message::text("hello")).await.unwrap();
    ws.send(Message::binary(vec![1u8, 2, 3])).await.unwrap();
    assert_eq!(ws.next().await.unwrap().unwrap(), Message::text("hello"));
    assert_eq!(
        ws.next().await.unwrap().unwrap(),
        Message::binary(vec![1u8, 2, 3])
    );
    app.shutdown().await;
}

/// A rendered 640×480 frame of the standard glove, as PNG.
fn rendered_png(seed: u64) -> Vec<u8> {
    use glovetrack::core::detect::Glove;
    use glovetrack::core::render::{Renderer, random_scene};
    let hand = glovetrack::core::HandGeometry::default();
    let camera = Camera::vga();
    let scene = random_scene(&hand, &camera, seed, 0, 0.0, 0.0);
    let out = Renderer::default()
        .render(
            &camera,
            &hand,
            &scene.pose,
            &Glove::unique(),
            &scene.config,
            scene.seed,
        )
        .unwrap();
    glovetrack::io::image::encode_png(&out.image).unwrap()
}

fn png_bytes(width: u32, height: u32) -> Vec<u8> {
    let image = image::RgbaImage::new(width, height);
    let mut out = std::io::Cursor::new(Vec::new());
    image.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

/// A 1×1 PNG whose header claims `width × height` (a decompression bomb's
/// header), with a correct header checksum.
fn png_claiming(width: u32, height: u32) -> Vec<u8> {
    let mut png = png_bytes(1, 1);
    png[16..20].copy_from_slice(&width.to_be_bytes());
    png[20..24].copy_from_slice(&height.to_be_bytes());
    let crc = crc32(&png[12..29]);
    png[29..33].copy_from_slice(&crc.to_be_bytes());
    png
}

/// CRC-32 as PNG uses it (a test needs one checksum; no crate for that).
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

#[tokio::test]
async fn a_session_learns_a_hand_given_by_length_and_shows_it_for_reuse() {
    use glovetrack::core::synth::{self, SynthConfig};
    let seq = synth::generate(&SynthConfig {
        frames: 150,
        seed: 71,
        proportion_jitter: 0.06,
        ..SynthConfig::default()
    })
    .unwrap();
    let truth = seq.hand.geometry().unwrap();
    let app = spawn_app().await;
    let create = |hand: Value| {
        let settings = json!({"camera": seq.camera, "hand": hand});
        let request = app.http.post(app.url("/v1/sessions")).json(&settings);
        async move {
            let r = request.send().await.unwrap();
            assert_eq!(r.status(), 201);
            r.json::<Value>().await.unwrap()["id"]
                .as_str()
                .unwrap()
                .to_string()
        }
    };
    let id = create(json!({"hand_length": truth.hand_length()})).await;
    assert_eq!(app.session(&id).await["hand"]["proportions"], "assumed");
    for f in &seq.frames {
        let mut body = serde_json::to_value(f).unwrap();
        body.as_object_mut().unwrap().remove("truth");
        assert_eq!(app.post_frame(&id, &body).await.status(), 200);
    }
    let hand = app.session(&id).await["hand"].clone();
    assert_eq!(hand["proportions"], "learned");
    assert!((hand["hand_length"].as_f64().unwrap() - truth.hand_length()).abs() < 1e-9);
    let learned: Vec<[f64; 3]> = serde_json::from_value(hand["reference_joints"].clone()).unwrap();
    let learned = glovetrack::core::HandGeometry::from_reference_joints(
        &learned,
        glovetrack::core::Handedness::Right,
    )
    .unwrap();
    let assumed = glovetrack::core::HandGeometry::from_hand_length(
        truth.hand_length(),
        glovetrack::core::Handedness::Right,
    )
    .unwrap();
    assert!(
        learned.largest_bone_difference(&truth) < assumed.largest_bone_difference(&truth),
        "learned {} m, assumed {} m",
        learned.largest_bone_difference(&truth),
        assumed.largest_bone_difference(&truth)
    );
    // The learned hand, given back, is a measured one.
    let again = create(json!({"reference_joints": hand["reference_joints"]})).await;
    let view = app.session(&again).await["hand"].clone();
    assert_eq!(view["proportions"], "measured");
    assert_eq!(view["reference_joints"].as_array().unwrap().len(), 21);
    app.shutdown().await;
}

#[tokio::test]
async fn loadtest_streams_a_recorded_sequence_from_each_sessions_own_place() {
    let dir = tempfile::tempdir().unwrap();
    let tokens = dir.path().join("tokens");
    std::fs::write(&tokens, "load-3f9a\n").unwrap();
    let app = spawn_app_with(|c| c.token_file = Some(tokens)).await;
    let seq = dir.path().join("seq.json");
    let bin = env!("CARGO_BIN_EXE_glovetrack");
    let synth = std::process::Command::new(bin)
        .args([
            "synth",
            "--frames",
            "30",
            "--seed",
            "3",
            "--occlusion",
            "-o",
        ])
        .arg(&seq)
        .output()
        .unwrap();
    assert!(synth.status.success());
    // A real client process, off the runtime that serves it.
    let loadtest = |args: Vec<String>| {
        tokio::task::spawn_blocking(move || {
            std::process::Command::new(bin).args(args).output().unwrap()
        })
    };
    let addr = app.addr.to_string();
    let args = [
        "loadtest",
        "--addr",
        &addr,
        "--sessions",
        "3",
        "--rate",
        "20",
    ];
    let mut with = args.map(String::from).to_vec();
    with.extend(
        [
            "--seconds",
            "1",
            "--json",
            "--token",
            "load-3f9a",
            "--sequence",
        ]
        .map(String::from),
    );
    with.push(seq.to_string_lossy().into_owned());
    let out = loadtest(with).await.unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["errors"], 0, "{summary}");
    assert!(summary["descriptors"].as_u64().unwrap() >= 40, "{summary}");
    // A file without marker frames is a one-line input error.
    let empty = dir.path().join("empty.json");
    std::fs::write(&empty, r#"{"camera": {"fx": 500, "fy": 500, "cx": 320, "cy": 240, "width": 640, "height": 480}, "frames": []}"#).unwrap();
    let mut without = args.map(String::from).to_vec();
    without.extend(["--sequence".into(), empty.to_string_lossy().into_owned()]);
    let out = loadtest(without).await.unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no marker frames"));
    app.shutdown().await;
}

#[tokio::test]
async fn a_session_answers_in_its_layout_and_a_request_may_ask_for_another() {
    let app = spawn_app().await;
    let r = app
        .http
        .post(app.url("/v1/sessions"))
        .json(&json!({"camera": Camera::vga(), "layout": "webxr"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let id = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let d: Value = app.post_frame(&id, &frame(0.0)).await.json().await.unwrap();
    assert_eq!(d["layout"], "webxr");
    assert_eq!(d["joints"].as_array().unwrap().len(), 25);
    assert_eq!(d["joints"][24]["name"], "pinky-finger-tip");
    assert_eq!(d["frame"], 0);
    let asked = |layout: &str, t: f64| {
        let url = app.url(&format!("/v1/sessions/{id}/frames?layout={layout}"));
        let request = app.http.post(url).json(&frame(t));
        async move { request.send().await.unwrap() }
    };
    let d: Value = asked("openxr", 0.033).await.json().await.unwrap();
    assert_eq!(
        (d["layout"].clone(), d["joints"][0]["name"].clone()),
        (json!("openxr"), json!("palm"))
    );
    assert!(d["joints"][1]["linear_velocity"].is_array());
    let d: Value = asked("native", 0.066).await.json().await.unwrap();
    assert_descriptor(&d);
    assert_eq!(d["orientations"].as_array().unwrap().len(), 21);
    assert_problem(asked("bvh", 0.1).await, 422, "whole recording").await;
    assert_eq!(asked("fbx", 0.1).await.status(), 400);
    // The stream takes its layout from the URL too.
    let url = format!("ws://{}/v1/sessions/{id}/stream?layout=mediapipe", app.addr);
    let mut ws = tokio_tungstenite::connect_async(url.as_str())
        .await
        .unwrap()
        .0;
    assert_eq!(next_json(&mut ws).await["layout"], "mediapipe");
    ws.send(Message::Text(frame(0.2).to_string().into()))
        .await
        .unwrap();
    let m = next_json(&mut ws).await;
    assert_eq!(m["type"], "descriptor");
    assert_eq!(m["layout"], "mediapipe");
    assert_eq!(m["landmarks"].as_array().unwrap().len(), 21);
    assert_eq!(m["handedness"][0]["categoryName"], "Right");
    assert!(m["seq"].is_u64());
    let r = app
        .http
        .post(app.url("/v1/sessions"))
        .json(&json!({"camera": Camera::vga(), "layout": "csv"}))
        .send()
        .await
        .unwrap();
    assert_problem(r, 422, "whole recording").await;
    app.shutdown().await;
}

#[tokio::test]
async fn a_finished_job_downloads_in_every_layout() {
    let app = spawn_app().await;
    let sequence = sequence_of(12).to_string();
    let native = job_descriptors(&app, &sequence, "?causal=true").await;
    assert_eq!(native.len(), 12);
    let job = app.start_job(&sequence, "?causal=true").await;
    wait_for_job(&app, &job).await;
    let download = |layout: &str| {
        let url = app.url(&format!("/v1/jobs/{job}/descriptors?layout={layout}"));
        let request = app.http.get(url);
        async move {
            let r = request.send().await.unwrap();
            assert_eq!(r.status(), 200);
            let media = r.headers()["content-type"].to_str().unwrap().to_string();
            (media, r.text().await.unwrap())
        }
    };
    for (layout, joints) in [("webxr", 25), ("openxr", 26)] {
        let (media, text) = download(layout).await;
        assert_eq!(media, "application/jsonl");
        let lines: Vec<Value> = text
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines.len(), 12);
        for (line, d) in lines.iter().zip(&native) {
            assert_eq!(
                (&line["frame"], &line["layout"]),
                (&d["frame"], &json!(layout))
            );
            assert_eq!(line["joints"].as_array().unwrap().len(), joints);
            // The wrist, in the camera's XR frame.
            let wrist = &line["joints"][joints - 25]["position"];
            for (k, sign) in [1.0, -1.0, -1.0].into_iter().enumerate() {
                let want = sign * d["joints"][0][k].as_f64().unwrap();
                assert!((wrist[k].as_f64().unwrap() - want).abs() < 1e-9);
            }
        }
    }
    let (media, bvh) = download("bvh").await;
    assert_eq!(media, "application/x-bvh");
    assert!(bvh.starts_with("HIERARCHY\nROOT wrist"), "{bvh}");
    assert!(bvh.contains("Frames: 12\n"));
    assert_eq!(bvh.matches("End Site").count(), 5);
    let (media, csv) = download("csv").await;
    assert!(media.starts_with("text/csv"));
    assert_eq!(csv.lines().count(), 13);
    assert!(csv.starts_with("frame,t,status,handedness,wrist_x"));
    app.shutdown().await;
}

/// `frame(t)`'s markers as a HandLandmarker result: the hand and, beside
/// it, another labelled as MediaPipe labels an unmirrored left hand.
fn mediapipe_frame(t: f64, mirrored: bool) -> Value {
    let markers = synthetic_frame(t).markers.unwrap();
    let hand = |shift: f64| -> Vec<Value> {
        markers
            .iter()
            .map(|m| {
                let x = (m.x + shift) / 640.0;
                json!({"x": if mirrored { 1.0 - x } else { x }, "y": m.y / 480.0, "z": 0.0, "visibility": 0.0})
            })
            .collect()
    };
    // MediaPipe assumes a mirrored view: unmirrored, a right hand reads "Left".
    let (ours, other) = if mirrored {
        ("Right", "Left")
    } else {
        ("Left", "Right")
    };
    json!({"t": t, "mediapipe": {
        "landmarks": [hand(150.0), hand(0.0)],
        "worldLandmarks": [],
        "handedness": [[{"categoryName": other, "score": 0.9, "index": 0, "displayName": other}],
                       [{"categoryName": ours, "score": 0.8, "index": 1, "displayName": ours}]]}})
}

#[tokio::test]
async fn mediapipe_landmarks_are_tracked_like_the_markers_they_stand_for() {
    let app = spawn_app().await;
    let markers = app.create_session().await;
    let (mut joints, mut last) = (Vec::new(), Value::Null);
    for mirrored in [false, true] {
        let r = app
            .http
            .post(app.url("/v1/sessions"))
            .json(&json!({"camera": Camera::vga(), "mediapipe_mirrored": mirrored}))
            .send()
            .await
            .unwrap();
        let id = r.json::<Value>().await.unwrap()["id"]
            .as_str()
            .unwrap()
            .to_string();
        for i in 0..8 {
            let t = i as f64 / 30.0;
            let d: Value = app
                .post_frame(&id, &mediapipe_frame(t, mirrored))
                .await
                .json()
                .await
                .unwrap();
            joints.push((mirrored, d["joints"].clone()));
            last = d;
        }
        // The live search takes a few frames to find the hand.
        assert_eq!(last["used"].as_array().unwrap().len(), 21, "{last}");
    }
    for i in 0..8 {
        let d: Value = app
            .post_frame(&markers, &frame(i as f64 / 30.0))
            .await
            .json()
            .await
            .unwrap();
        for (mirrored, landmarks) in [&joints[i], &joints[8 + i]] {
            for j in 0..21 {
                for k in 0..3 {
                    let (a, b) = (
                        landmarks[j][k].as_f64().unwrap(),
                        d["joints"][j][k].as_f64().unwrap(),
                    );
                    assert!(
                        (a - b).abs() < 1e-6,
                        "mirrored {mirrored}, frame {i}, point {j}"
                    );
                }
            }
        }
    }
    let mut short = mediapipe_frame(1.0, false);
    short["mediapipe"]["landmarks"][1]
        .as_array_mut()
        .unwrap()
        .pop();
    assert_problem(
        app.post_frame(&markers, &short).await,
        422,
        "mediapipe.landmarks[1]",
    )
    .await;
    app.shutdown().await;
}

#[tokio::test]
#[cfg(target_os = "linux")]
async fn a_job_past_its_limits_is_refused_or_failed_and_its_file_goes_with_it() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().to_path_buf();
    let app = spawn_app_with(move |c| {
        c.max_job_frames = 20;
        c.max_job_result_bytes = 50_000;
        c.job_dir = Some(folder);
    })
    .await;
    let upload = |frames: usize| {
        let body = sequence_of(frames).to_string();
        let request = app
            .http
            .post(app.url("/v1/sequences?causal=true"))
            .header("content-type", "application/json")
            .body(body);
        async move { request.send().await.unwrap() }
    };
    assert_problem(upload(21).await, 413, "at most 20 frames").await;
    // Three frames fit the result limit, twenty do not.
    let small = upload(3).await.json::<Value>().await.unwrap()["job"]
        .as_str()
        .unwrap()
        .to_string();
    assert_eq!(wait_for_job(&app, &small).await["state"], "done");
    let files = || open_files_in(dir.path());
    assert_eq!(files(), 1, "the job's descriptors are in its own file");
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "a job's files have no names: a killed server leaves none behind"
    );
    let big = upload(20).await.json::<Value>().await.unwrap()["job"]
        .as_str()
        .unwrap()
        .to_string();
    let status = wait_for_job(&app, &big).await;
    assert_eq!(status["state"], "failed");
    assert!(
        status["error"].as_str().unwrap().contains("result limit"),
        "{status}"
    );
    for job in [&small, &big] {
        let url = app.url(&format!("/v1/jobs/{job}"));
        assert_eq!(app.http.delete(url).send().await.unwrap().status(), 204);
    }
    // The last worker step may still hold a job for a moment.
    for _ in 0..100 {
        if files() == 0 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert_eq!(files(), 0, "a deleted job's file is removed");
    app.shutdown().await;
}

#[tokio::test]
#[cfg(target_os = "linux")]
async fn a_smoothed_job_leaves_only_its_results_when_it_is_done() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().to_path_buf();
    let app = spawn_app_with(move |c| c.job_dir = Some(folder)).await;
    let body = sequence_of(60).to_string();
    let descriptors = job_descriptors(&app, &body, "?smooth=true").await;
    assert_eq!(descriptors.len(), 60);
    // The files of its frames, passes and combined frames went with it.
    assert_eq!(open_files_in(dir.path()), 1);
    app.shutdown().await;
}

/// Files in `dir` this process holds open, named or not.
#[cfg(target_os = "linux")]
fn open_files_in(dir: &std::path::Path) -> usize {
    std::fs::read_dir("/proc/self/fd")
        .unwrap()
        .filter_map(|fd| std::fs::read_link(fd.ok()?.path()).ok())
        .filter(|target| target.starts_with(dir))
        .count()
}

#[tokio::test]
async fn an_upload_past_the_concurrent_limit_waits_its_turn_then_is_told_to_retry() {
    let app = spawn_app_with(|c| {
        c.max_concurrent_uploads = 1;
        c.upload_wait_ms = 300;
    })
    .await;
    let body = sequence_of(20).to_string();
    let (first_half, second_half) = body.split_at(body.len() / 2);
    let (first_half, second_half) = (first_half.to_string(), second_half.to_string());
    // An upload whose body stops halfway until told to go on.
    let (go_on, wait) = oneshot::channel::<()>();
    let chunks = futures_util::stream::once(async move { Ok::<_, std::io::Error>(first_half) })
        .chain(futures_util::stream::once(async move {
            let _ = wait.await;
            Ok(second_half)
        }));
    let slow = app
        .http
        .post(app.url("/v1/sequences?causal=true"))
        .header("content-type", "application/json")
        .body(reqwest::Body::wrap_stream(chunks))
        .send();
    let slow = tokio::spawn(slow);
    tokio::time::sleep(Duration::from_millis(200)).await;
    let busy = app
        .http
        .post(app.url("/v1/sequences?causal=true"))
        .header("content-type", "application/json")
        .body(body.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(busy.headers().get("retry-after").unwrap(), "1");
    assert_problem(busy, 503, "uploads are being read").await;
    // One that comes while the place is taken gets it once it is free.
    let waiting = app.start_job(&body, "?causal=true");
    let go_on = async move {
        tokio::time::sleep(Duration::from_millis(100)).await;
        go_on.send(()).unwrap();
    };
    let (_, job) = tokio::join!(go_on, waiting);
    assert!(!job.is_empty());
    assert_eq!(slow.await.unwrap().unwrap().status(), 202);
    app.shutdown().await;
}

#[tokio::test]
async fn no_client_takes_more_than_its_share_of_sessions_streams_and_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let tokens = dir.path().join("tokens");
    std::fs::write(&tokens, "alice-7c1\nbob-93e\n").unwrap();
    let app = spawn_app_with(|c| {
        c.token_file = Some(tokens);
        c.max_sessions_per_client = 2;
        c.max_streams_per_client = 1;
        c.max_jobs_per_client = 1;
    })
    .await;
    let create = |token: &'static str| {
        let request = app
            .http
            .post(app.url("/v1/sessions"))
            .bearer_auth(token)
            .json(&json!({"camera": Camera::vga()}));
        async move { request.send().await.unwrap() }
    };
    let first = create("alice-7c1").await.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    assert_eq!(create("alice-7c1").await.status(), 201);
    let r = create("alice-7c1").await;
    assert_eq!(r.headers()["retry-after"], "1");
    assert_problem(r, 429, "share of 2 sessions").await;
    // Another client, from the same address, has its own share.
    assert_eq!(create("bob-93e").await.status(), 201);
    // Deleting a session gives its place back.
    let url = app.url(&format!("/v1/sessions/{first}"));
    let r = app
        .http
        .delete(url)
        .bearer_auth("alice-7c1")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    let second = create("alice-7c1").await.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    // Streams: one each.
    let stream = |token: &str| {
        let url = format!("ws://{}/v1/sessions/{second}/stream", app.addr);
        let mut request = url.as_str().into_client_request().unwrap();
        let value = format!("Bearer {token}").parse().unwrap();
        request.headers_mut().insert("authorization", value);
        tokio_tungstenite::connect_async(request)
    };
    let (mut ws, _) = stream("alice-7c1").await.unwrap();
    assert_eq!(next_json(&mut ws).await["type"], "hello");
    match stream("alice-7c1").await {
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) => assert_eq!(r.status(), 429),
        other => panic!("expected 429, got {other:?}"),
    }
    assert!(stream("bob-93e").await.is_ok());
    // Jobs: one each.
    let sequence = json!({"camera": Camera::vga(), "frames": [frame(0.0)]}).to_string();
    let upload = |token: &'static str| {
        let request = app
            .http
            .post(app.url("/v1/sequences"))
            .bearer_auth(token)
            .header("content-type", "application/json")
            .body(sequence.clone());
        async move { request.send().await.unwrap() }
    };
    assert_eq!(upload("alice-7c1").await.status(), 202);
    assert_problem(upload("alice-7c1").await, 429, "share of 1 jobs").await;
    assert_eq!(upload("bob-93e").await.status(), 202);
    app.shutdown().await;
}

#[tokio::test]
async fn one_address_cannot_hold_every_connection() {
    let app = spawn_app_with(|c| c.max_connections_per_client = 3).await;
    let mut idle = Vec::new();
    for _ in 0..3 {
        idle.push(TcpStream::connect(app.addr).await.unwrap());
    }
    // A fourth from the same address is closed at once, unanswered.
    let (answer, closed) = raw_exchange(
        app.addr,
        b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n",
        Duration::from_secs(2),
    )
    .await;
    assert!(closed && answer.is_empty(), "{answer:?}");
    // An idle one leaving makes room.
    idle.pop();
    tokio::time::sleep(Duration::from_millis(100)).await;
    let (answer, _) = raw_exchange(
        app.addr,
        b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n",
        Duration::from_secs(2),
    )
    .await;
    assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
    app.shutdown().await;
}

#[tokio::test]
async fn a_causal_jobs_descriptors_can_be_read_while_it_runs_from_a_cursor() {
    let app = spawn_app().await;
    let body = sequence_of(400).to_string();
    let job = app.start_job(&body, "?causal=true").await;
    let get = |query: String| {
        let request = app
            .http
            .get(app.url(&format!("/v1/jobs/{job}/descriptors{query}")));
        async move { request.send().await.unwrap() }
    };
    let state = |app: &TestApp| {
        let request = app.http.get(app.url(&format!("/v1/jobs/{job}")));
        async move { request.send().await.unwrap().json::<Value>().await.unwrap()["state"].clone() }
    };
    let (mut got, mut reads) = (Vec::<Value>::new(), 0);
    loop {
        let done = state(&app).await == "done";
        if !done {
            // Without a cursor a running job is 409, as before.
            let r = get(String::new()).await;
            if state(&app).await != "done" {
                assert_problem(r, 409, "not done").await;
            }
        }
        let r = get(format!("?from={}", got.len())).await;
        assert_eq!(r.status(), 200);
        let text = r.text().await.unwrap();
        got.extend(
            text.lines()
                .map(|l| serde_json::from_str::<Value>(l).unwrap()),
        );
        reads += 1;
        if done {
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!(reads >= 1);
    assert_eq!(got.len(), 400);
    for (i, d) in got.iter().enumerate() {
        assert_eq!(d["frame"], i, "whole lines, in order, none twice");
    }
    // A cursor works in any per-frame layout.
    let text = get("?from=395&layout=openxr".into())
        .await
        .text()
        .await
        .unwrap();
    let tail: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(tail.len(), 5);
    assert_eq!(
        (tail[0]["frame"].clone(), tail[0]["layout"].clone()),
        (json!(395), json!("openxr"))
    );
    app.shutdown().await;
}

#[tokio::test]
async fn behind_a_trusted_proxy_each_forwarded_address_has_its_own_share() {
    let create = |app: &TestApp, forwarded: &'static str| {
        let request = app
            .http
            .post(app.url("/v1/sessions"))
            .header("x-forwarded-for", forwarded)
            .json(&json!({"camera": Camera::vga()}));
        async move { request.send().await.unwrap().status() }
    };
    let proxied = spawn_app_with(|c| {
        c.max_sessions_per_client = 1;
        c.trusted_proxies = vec!["127.0.0.1".parse().unwrap()];
    })
    .await;
    // The last entry is the one the proxy appended; earlier ones are the client's say.
    assert_eq!(create(&proxied, "198.51.100.7").await, 201);
    assert_eq!(create(&proxied, "203.0.113.9, 198.51.100.8").await, 201);
    assert_eq!(create(&proxied, "198.51.100.8").await, 429);
    assert_eq!(create(&proxied, "198.51.100.8, 198.51.100.7").await, 429);
    proxied.shutdown().await;
    // From an address not trusted, the header is ignored: one client.
    let direct = spawn_app_with(|c| c.max_sessions_per_client = 1).await;
    assert_eq!(create(&direct, "198.51.100.7").await, 201);
    assert_eq!(create(&direct, "198.51.100.8").await, 429);
    direct.shutdown().await;
}

#[tokio::test]
async fn a_session_measures_its_glove_from_image_frames_and_shows_it_as_a_glove_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str| dir.path().join(name);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_glovetrack"))
        .args(["synth", "--frames", "120", "--seed", "1104", "--images"])
        .arg(path("frames"))
        .arg("-o")
        .arg(path("recording.json"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    let recording: Value =
        serde_json::from_str(&std::fs::read_to_string(path("recording.json")).unwrap()).unwrap();
    let app = spawn_app().await;
    let settings = json!({"camera": recording["camera"], "hand": recording["hand"]});
    let id = app.create_session_with(&settings).await;
    let glove_url = app.url(&format!("/v1/sessions/{id}/glove"));
    let glove_view = || async {
        let r = app.http.get(&glove_url).send().await.unwrap();
        assert_eq!(r.status(), 200);
        r.json::<Value>().await.unwrap()
    };
    let view = glove_view().await;
    assert_eq!(
        view["measured"],
        Value::Null,
        "nothing measured before any frame"
    );
    assert_eq!(view["glove"]["name"], "unique");
    for frame in recording["frames"].as_array().unwrap() {
        let png = std::fs::read(
            path("frames").join(
                std::path::Path::new(frame["image"].as_str().unwrap())
                    .file_name()
                    .unwrap(),
            ),
        )
        .unwrap();
        let r = app
            .http
            .post(app.url(&format!("/v1/sessions/{id}/frames?t={}", frame["t"])))
            .header("content-type", "image/png")
            .body(png)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200);
    }
    let view = glove_view().await;
    let measured = &view["measured"];
    assert!(measured["keyframes"].as_u64().unwrap() >= 8, "{view}");
    // The glove drawn is the file's: what is measured stays near it.
    let change = measured["palm_half_thickness_change"].as_f64().unwrap();
    let radius = measured["tube_radius_factor"].as_f64().unwrap();
    assert!(
        change.abs() < 0.015 && (0.85..1.15).contains(&radius),
        "{measured}"
    );
    // Measured from the live fits' depths; shown, not used.
    let areas = measured["ring_area_scale"].as_f64().unwrap();
    assert!((0.5..2.0).contains(&areas), "{measured}");
    // The glove shown is a glove definition a new session takes.
    let again = json!({"camera": recording["camera"], "glove": view["glove"]});
    app.create_session_with(&again).await;
    assert_problem(
        app.http
            .get(app.url("/v1/sessions/nosuch/glove"))
            .send()
            .await
            .unwrap(),
        404,
        "nosuch",
    )
    .await;
    app.shutdown().await;
}

#[tokio::test]
async fn an_upload_is_read_in_any_key_order_and_its_images_are_checked_at_once_and_detected_in_the_job()
 {
    let app = spawn_app().await;
    // The camera after the frames it is needed to check.
    let sequence = sequence_of(6);
    let camera_last = format!(
        r#"{{"frames": {}, "hand": {{"handedness": "left"}}, "camera": {}}}"#,
        sequence["frames"], sequence["camera"]
    );
    let mut camera_first = sequence.clone();
    camera_first["hand"] = json!({"handedness": "left"});
    let joints = |descriptors: Vec<Value>| -> Vec<Value> {
        descriptors.iter().map(|d| d["joints"].clone()).collect()
    };
    let read_late = joints(job_descriptors(&app, &camera_last, "").await);
    let read_early = joints(job_descriptors(&app, &camera_first.to_string(), "").await);
    assert_eq!(read_late.len(), 6);
    assert_eq!(read_late, read_early);

    use base64::Engine;
    let with_second_image = |second: Vec<u8>| {
        let encode = |bytes: Vec<u8>| base64::engine::general_purpose::STANDARD.encode(bytes);
        json!({"camera": Camera::vga(), "frames": [
            {"t": 0.0, "image_base64": encode(rendered_png(4))},
            {"t": 0.1, "image_base64": encode(second)}]})
    };
    let upload = |sequence: Value| {
        app.http
            .post(app.url("/v1/sequences"))
            .json(&sequence)
            .send()
    };
    // What an image's header says is checked at upload.
    let r = upload(with_second_image(png_bytes(32, 32))).await.unwrap();
    assert_problem(r, 422, "frame 1").await;
    let r = upload(with_second_image(png_claiming(100_000, 100_000)))
        .await
        .unwrap();
    assert_problem(r, 413, "frame 1").await;
    // What only decoding finds fails the job, naming the frame.
    let cut_off = png_bytes(640, 480)[..64].to_vec();
    let r = upload(with_second_image(cut_off)).await.unwrap();
    assert_eq!(r.status(), 202);
    let job = r.json::<Value>().await.unwrap()["job"]
        .as_str()
        .unwrap()
        .to_string();
    let status = wait_for_job(&app, &job).await;
    assert_eq!(status["state"], "failed", "{status}");
    assert!(
        status["error"].as_str().unwrap().contains("frame 1"),
        "{status}"
    );
    app.shutdown().await;
}
