//! The OpenAPI 3.1 document, generated from the routes, and the docs page.

use utoipa::OpenApi;
use utoipa::openapi::content::ContentBuilder;
use utoipa::openapi::header::HeaderBuilder;
use utoipa::openapi::response::{Response, ResponseBuilder};
use utoipa::openapi::schema::{Schema, Type};
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityRequirement, SecurityScheme};
use utoipa::openapi::{ObjectBuilder, OpenApi as Document, Ref, RefOr};

use super::error::{PROBLEM_JSON, Problem};

#[derive(OpenApi)]
#[openapi(
    info(title = "glovetrack", description = "Hand tracking from colour-glove markers: sessions over HTTP and WebSocket, \
        sequence jobs. Errors are application/problem+json (RFC 9457).", license(name = "MIT OR Apache-2.0")),
    components(schemas(Problem)),
    tags(
        (name = "sessions", description = "Live tracking: one session per camera and hand"),
        (name = "jobs", description = "Whole sequences fitted in the background"),
        (name = "operations", description = "Health, readiness and metrics"),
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
    describe_access(&mut doc);
    doc
}

/// What the access layers add to every `/v1/...` operation: the bearer
/// token (optional: needed only with `--token-file`), its 401, and the 403
/// of a state-changing request from an origin that is not allowed. Added
/// here so that no route has to repeat them.
fn describe_access(doc: &mut Document) {
    doc.components
        .get_or_insert_with(Default::default)
        .add_security_scheme(
            "bearer",
            SecurityScheme::Http(
                HttpBuilder::new()
                    .scheme(HttpAuthScheme::Bearer)
                    .description(Some(
                        "Needed when the service runs with --token-file. A WebSocket may offer the \
                         subprotocol bearer.TOKEN (beside glovetrack) instead.",
                    ))
                    .build(),
            ),
        );
    let security = vec![
        SecurityRequirement::default(),
        SecurityRequirement::new("bearer", Vec::<String>::new()),
    ];
    for (path, item) in doc.paths.paths.iter_mut() {
        if !path.starts_with("/v1/") {
            continue;
        }
        for (changes_state, operation) in [
            (false, &mut item.get),
            (true, &mut item.post),
            (true, &mut item.delete),
        ] {
            let Some(operation) = operation else { continue };
            operation.security = Some(security.clone());
            let responses = &mut operation.responses.responses;
            responses.entry("401".into()).or_insert_with(|| {
                let challenge = HeaderBuilder::new()
                    .schema(Some(ObjectBuilder::new().schema_type(Type::String)))
                    .description(Some("Bearer"))
                    .build();
                problem_response("No valid bearer token (only with --token-file)")
                    .header("WWW-Authenticate", challenge)
                    .build()
                    .into()
            });
            if changes_state {
                responses
                    .entry("403".into())
                    .or_insert_with(|| problem_response("Origin not allowed").build().into());
            }
        }
    }
}

fn problem_response(description: &str) -> ResponseBuilder {
    let content = ContentBuilder::new()
        .schema(Some(Ref::from_schema_name("Problem")))
        .build();
    Response::builder()
        .description(description)
        .content(PROBLEM_JSON, content)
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
