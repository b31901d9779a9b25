//! The OpenAPI 3.1 document, generated from the routes, and the docs page.

use utoipa::OpenApi;
use utoipa::openapi::OpenApi as Document;
use utoipa::openapi::RefOr;
use utoipa::openapi::schema::Schema;

use super::error::Problem;

#[derive(OpenApi)]
#[openapi(
    info(title = "glovetrack", description = "Hand tracking from colour-glove markers: sessions over HTTP and WebSocket, \
        sequence jobs. Errors are application/problem+json (RFC 9457).", license(name = "MIT OR Apache-2.0")),
    components(schemas(Problem)),
    tags(
        (name = "sessions", description = "Live tracking: one session per camera and hand"),
        (name = "jobs", description = "Whole sequences fitted in the background"),
        (name = "operations", description = "Health and metrics"),
        (name = "demo", description = "A built-in synthetic sequence, as the web page at `/` plays it")))]
struct ApiDoc;

/// The base document the routes add their paths to.
pub fn base() -> Document {
    let mut doc = ApiDoc::openapi();
    doc.info.version = env!("CARGO_PKG_VERSION").to_string();
    doc
}

/// The document as served at `/openapi.json` and checked in as `openapi/openapi.json`.
pub fn document() -> Document {
    let mut doc = super::routes::router(&super::ServerConfig::default())
        .split_for_parts()
        .1;
    if let Some(components) = doc.components.as_mut()
        && let Some(RefOr::T(Schema::Object(descriptor))) = components.schemas.get_mut("Descriptor")
    {
        descriptor.example = Some(descriptor_example());
    }
    doc
}

/// A descriptor as the service sends it, with round numbers (the derive's
/// `example` cannot build 21-point arrays).
fn descriptor_example() -> serde_json::Value {
    use glovetrack_core::model::ANGLE_NAMES;
    use std::f64::consts::FRAC_PI_2;
    let joints: Vec<[f64; 3]> = (0..21)
        .map(|i| [0.01 * i as f64, -0.004 * i as f64, 0.5])
        .collect();
    let projected: Vec<[f64; 2]> = (0..21)
        .map(|i| [319.5 + 10.5 * i as f64, 239.5 - 4.2 * i as f64])
        .collect();
    let mut params = serde_json::json!({"position": [0.0, 0.08, 0.5], "orientation": [0.5, -0.5, 0.5, -0.5],
        "orientation_rpy": [-FRAC_PI_2, 0.0, -FRAC_PI_2]});
    let mut angle_sd = serde_json::json!({});
    for name in ANGLE_NAMES {
        params[name] = serde_json::json!(if name.ends_with("flexion") { 0.3 } else { 0.0 });
        angle_sd[name] = serde_json::json!(0.05);
    }
    serde_json::json!({
        "frame": 12, "t": 0.4, "status": "tracking", "handedness": "right",
        "joints": joints, "projected": projected,
        "orientations": vec![[0.5, -0.5, 0.5, -0.5]; 21],
        "velocities": {"linear": vec![[0.0; 3]; 21], "angular": vec![[0.0; 3]; 21]},
        "params": params,
        "used": ["wrist", "index_mcp", "index_tip"], "missing": ["ring_dip"],
        "quality": {"rms_px": 0.4, "iterations": 5, "cost": 1.2, "strain": 0.01, "deviation": 0.002,
            "confidence": vec![0.95; 21], "refits": 0, "angle_sd": angle_sd}
    })
}

/// The document as pretty JSON with a final newline (the checked-in form).
pub fn document_json() -> String {
    let mut text = document().to_pretty_json().unwrap_or_default();
    text.push('\n');
    text
}
