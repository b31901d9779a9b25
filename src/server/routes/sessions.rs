//! Session routes: create, inspect, delete, stream.

use axum::Json;
use axum::extract::ws::rejection::WebSocketUpgradeRejection;
use axum::extract::{Path, Query, State, WebSocketUpgrade};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use glovetrack_core::detect::Glove;
use glovetrack_core::layout::Layout;
use glovetrack_core::model::{MarkerWeights, Proportions};
use glovetrack_core::{Descriptor, HandGeometry};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

use crate::server::error::{ApiError, Problem};
use crate::server::extract::ApiJson;
use crate::server::schemas::{DescriptorDoc, LayoutDoc, SessionSettingsDoc};
use crate::server::sessions::{Resumed, SessionSettings};
use crate::server::shares::Client;
use crate::server::stream::{self, Hello};
use crate::server::{AppState, access};

/// The answer to `POST /v1/sessions`.
#[derive(Serialize, Deserialize, ToSchema)]
#[schema(example = json!({"id": "5f0c9a3e2b7d4e1f8a6b3c2d1e0f9a8b"}))]
pub struct SessionCreated {
    pub id: String,
}

/// A session's settings and last descriptor.
#[derive(Serialize, ToSchema)]
pub struct SessionView {
    pub id: String,
    #[schema(value_type = SessionSettingsDoc)]
    pub settings: SessionSettings,
    /// Frames tracked so far.
    pub frames: u64,
    /// Frames waiting to be fitted.
    pub queued: usize,
    /// WebSocket streams attached now.
    pub streams: usize,
    #[schema(value_type = Option<DescriptorDoc>)]
    pub last_descriptor: Option<Descriptor>,
    pub hand: HandView,
    /// Set when this replica carried the session on from another's snapshot.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub resumed: Option<Resumed>,
}

/// The hand as the session's tracker models it now. A hand given by length
/// alone has its proportions learned from well-fitted frames; pass
/// `reference_joints` as a new session's `hand` to start from them.
#[derive(Serialize, ToSchema)]
pub struct HandView {
    /// `assumed` (the default hand at the given length), `measured` (from
    /// reference joints or dimensions) or `learned` (from tracked frames).
    #[schema(value_type = String, example = "learned")]
    pub proportions: Proportions,
    /// Wrist to middle fingertip, metres.
    pub hand_length: f64,
    /// The 21 points of the hand held flat, metres (hand frame).
    pub reference_joints: Vec<[f64; 3]>,
}

impl HandView {
    fn of(hand: &HandGeometry) -> HandView {
        HandView {
            proportions: hand.proportions,
            hand_length: hand.hand_length(),
            reference_joints: hand.flat_joints().to_vec(),
        }
    }
}

/// Create a tracking session for one camera and hand.
#[utoipa::path(post, path = "/v1/sessions", tag = "sessions",
    request_body(content = SessionSettingsDoc, content_type = "application/json"),
    responses(
        (status = 201, description = "Created", body = SessionCreated),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid camera or hand", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "This client holds its share of sessions", body = Problem, content_type = "application/problem+json",
            headers(("Retry-After" = u32, description = "Seconds to wait"))),
        (status = 503, description = "Session limit reached", body = Problem, content_type = "application/problem+json",
            headers(("Retry-After" = u32, description = "Seconds to wait")))))]
pub async fn create_session(
    State(app): State<AppState>,
    client: Client,
    ApiJson(settings): ApiJson<SessionSettings>,
) -> Result<
    (
        StatusCode,
        [(header::HeaderName, String); 1],
        Json<SessionCreated>,
    ),
    ApiError,
> {
    let share = app.shares.sessions.take(&client)?;
    let session = app.sessions.create(settings, &app.pool, share).await?;
    let location = format!("/v1/sessions/{}", session.id);
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        Json(SessionCreated {
            id: session.id.clone(),
        }),
    ))
}

/// Show a session's settings and last descriptor.
#[utoipa::path(get, path = "/v1/sessions/{id}", tag = "sessions",
    params(("id" = String, Path, description = "Session id")),
    responses(
        (status = 200, description = "The session", body = SessionView),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json")))]
pub async fn get_session(
    State(app): State<AppState>,
    client: Client,
    Path(id): Path<String>,
) -> Result<Json<SessionView>, ApiError> {
    let s = app.find_session(&id, &client).await?;
    Ok(Json(SessionView {
        id: s.id.clone(),
        settings: s.settings.clone(),
        frames: s.frames(),
        queued: s.queued(),
        streams: s.streams(),
        last_descriptor: s.last_descriptor(),
        hand: HandView::of(&s.hand()),
        resumed: s.resumed.clone(),
    }))
}

/// The glove a session tracks with, its dimensions as its image frames
/// measured them: a glove file for `calibrate`d use elsewhere.
#[derive(Serialize, ToSchema)]
pub struct GloveView {
    /// The glove definition (as in a sequence's `glove`), its `surface`
    /// and `cap_length` as measured once `measured` is set.
    #[schema(value_type = Object)]
    pub glove: Glove,
    /// What the frames measured; `null` until enough well-fitted image
    /// frames of varied pose have come in.
    pub measured: Option<GloveMeasuredView>,
}

/// The factors tracking found on the glove file's dimensions.
#[derive(Serialize, ToSchema)]
pub struct GloveMeasuredView {
    /// Well-fitted frames of varied pose they were measured from.
    pub keyframes: usize,
    /// Added to the palm's half thickness (where the discs lie), share of hand length.
    pub palm_half_thickness_change: f64,
    /// Factor on every tube's radius.
    pub tube_radius_factor: f64,
    /// Factor on the fingertip caps' length.
    pub cap_length_factor: f64,
    /// A whole ring's detected area over what its paint width and radius
    /// give (the glove's `ring_area_scale`); `null` with too few rings seen.
    pub ring_area_scale: Option<f64>,
    /// How much each kind of marker weighs in the fit against a ring seen
    /// whole, measured from the frames' residuals (the glove's
    /// `marker_weights`); `null` when the tracker does not measure them.
    pub marker_weights: Option<MarkerWeightsView>,
}

/// Each kind of marker's weight against a ring seen whole: 1/σ², with σ
/// its centroid's noise over a whole ring's.
#[derive(Serialize, ToSchema)]
pub struct MarkerWeightsView {
    pub disc: f64,
    pub mostly_hidden_ring: f64,
    pub cap: f64,
    pub wrist_band: f64,
}

impl From<MarkerWeights> for MarkerWeightsView {
    fn from(w: MarkerWeights) -> Self {
        MarkerWeightsView {
            disc: w.disc,
            mostly_hidden_ring: w.mostly_hidden_ring,
            cap: w.cap,
            wrist_band: w.wrist_band,
        }
    }
}

/// Show the session's glove with its dimensions as measured.
#[utoipa::path(get, path = "/v1/sessions/{id}/glove", tag = "sessions",
    params(("id" = String, Path, description = "Session id")),
    responses(
        (status = 200, description = "The glove", body = GloveView),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json")))]
pub async fn get_session_glove(
    State(app): State<AppState>,
    client: Client,
    Path(id): Path<String>,
) -> Result<Json<GloveView>, ApiError> {
    let s = app.find_session(&id, &client).await?;
    let glove =
        Glove::from_spec(&s.settings.glove).map_err(|e| ApiError::Internal(e.to_string()))?;
    Ok(Json(match s.glove_measurement() {
        Some(m) => GloveView {
            glove: glove.with_measured(&m.surface, &m.sizes, m.marker_weights.as_ref()),
            measured: Some(GloveMeasuredView {
                keyframes: m.keyframes,
                palm_half_thickness_change: m.factors[0],
                tube_radius_factor: m.factors[1].exp(),
                cap_length_factor: m.factors[2].exp(),
                ring_area_scale: m.ring_area_scale,
                marker_weights: m.marker_weights.map(MarkerWeightsView::from),
            }),
        },
        None => GloveView {
            glove,
            measured: None,
        },
    }))
}

/// Delete a session and its pending frames.
#[utoipa::path(delete, path = "/v1/sessions/{id}", tag = "sessions",
    params(("id" = String, Path, description = "Session id")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json")))]
pub async fn delete_session(
    State(app): State<AppState>,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    app.sessions.remove(&id).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// Options of the stream route.
#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct StreamOptions {
    /// Echo every message back unchanged instead of tracking (conformance tests).
    #[serde(default)]
    pub echo: bool,
    /// Layout of the descriptor messages (default: the session's):
    /// `native`, `webxr`, `openxr` or `mediapipe`.
    #[param(value_type = Option<LayoutDoc>)]
    pub layout: Option<Layout>,
    /// The `seq` of this connection's first message (default 0): a client
    /// that reconnects goes on counting where it was.
    #[serde(default)]
    pub seq: u64,
}

/// Stream frames over a WebSocket: one descriptor message per frame, in order.
///
/// See the module docs of `server::stream` (and the README) for the
/// protocol: `hello` first, `descriptor` and `error` messages with `seq`,
/// `dropped` counts under overload, pings, close codes.
#[utoipa::path(get, path = "/v1/sessions/{id}/stream", tag = "sessions",
    params(("id" = String, Path, description = "Session id"), StreamOptions),
    responses(
        (status = 101, description = "Switching to the WebSocket protocol; the first message is `hello`", body = Hello),
        (status = 400, description = "Not a WebSocket upgrade request", body = Problem, content_type = "application/problem+json"),
        (status = 403, description = "Origin not allowed", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session", body = Problem, content_type = "application/problem+json"),
        (status = 426, description = "Upgrade required", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "This client holds its share of streams", body = Problem, content_type = "application/problem+json",
            headers(("Retry-After" = u32, description = "Seconds to wait"))),
        (status = 503, description = "Stream limit reached", body = Problem, content_type = "application/problem+json",
            headers(("Retry-After" = u32, description = "Seconds to wait")))))]
pub async fn stream_session(
    State(app): State<AppState>,
    client: Client,
    Path(id): Path<String>,
    Query(options): Query<StreamOptions>,
    headers: HeaderMap,
    upgrade: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Result<Response, ApiError> {
    let session = app.find_session(&id, &client).await?;
    let layout = session.layout(options.layout)?;
    // Browsers apply no CORS to WebSockets: the origin rule is checked here.
    access::check_origin(&headers, &app.config.allowed_origins, "open a stream")?;
    let upgrade = match upgrade {
        Ok(u) => u,
        Err(rejection) => return Ok(rejection.into_response()),
    };
    let slot = app.stream_slots.clone().try_acquire_owned().map_err(|_| {
        ApiError::Unavailable(format!(
            "all {} stream places are taken; try again later",
            app.config.max_streams
        ))
    })?;
    let share = app.shares.streams.take(&client)?;
    let tasks = app.tasks.clone();
    let upgrade = stream::configure(upgrade, &app, options.echo);
    Ok(upgrade.on_upgrade(move |socket| {
        tasks.track_future(async move {
            let _places = (slot, share);
            if options.echo {
                stream::serve_echo(socket, app).await
            } else {
                stream::serve_stream(socket, session, layout, options.seq, app).await
            }
        })
    }))
}
