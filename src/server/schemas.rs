//! OpenAPI schemas of the core's JSON types (INTERFACES §1–2). The core
//! stays free of web crates, so these doc-only types describe the same
//! serde shapes; a test feeds every example below through the core types.

use std::collections::BTreeMap;

use glovetrack_core::{Finger, Joint};
use serde_json::Value;
use utoipa::ToSchema;

/// Pinhole camera intrinsics, pixels.
#[derive(ToSchema)]
#[schema(as = Camera, example = json!({"fx": 525.0, "fy": 525.0, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480}))]
#[allow(dead_code)]
#[serde(deny_unknown_fields)]
pub struct CameraDoc {
    /// Focal length along u (> 0).
    #[schema(exclusive_minimum = 0.0)]
    fx: f64,
    /// Focal length along v (> 0).
    #[schema(exclusive_minimum = 0.0)]
    fy: f64,
    /// Principal point u.
    cx: f64,
    /// Principal point v.
    cy: f64,
    /// Image width, pixels.
    #[schema(value_type = i64, minimum = 1, maximum = 4294967295_i64)]
    width: u32,
    /// Image height, pixels.
    #[schema(value_type = i64, minimum = 1, maximum = 4294967295_i64)]
    height: u32,
    /// OpenCV distortion `[k1, k2, p1, p2]`.
    #[schema(min_items = 4, max_items = 4)]
    distortion: Option<[f64; 4]>,
}

/// Left or right hand.
#[derive(ToSchema)]
#[schema(as = Handedness)]
#[allow(dead_code)]
#[serde(rename_all = "snake_case")]
pub enum HandednessDoc {
    Right,
    Left,
}

/// The user's hand: the default adult right hand unless one of
/// `hand_length`, `dimensions` or `reference_joints` is given.
#[derive(ToSchema)]
#[schema(as = HandSpec, example = json!({"handedness": "right", "hand_length": 0.185}))]
#[allow(dead_code)]
#[serde(deny_unknown_fields)]
pub struct HandSpecDoc {
    #[serde(default)]
    handedness: HandednessDoc,
    /// Wrist to middle fingertip, metres.
    #[schema(minimum = 0.05, maximum = 0.4)]
    hand_length: Option<f64>,
    /// Bone lengths by name, metres (0.002 to 0.2).
    dimensions: Option<BTreeMap<String, f64>>,
    /// 21 measured `[x, y, z]` points of this hand in any pose, metres.
    #[schema(min_items = 21, max_items = 21)]
    reference_joints: Option<Vec<Point3Doc>>,
}

/// A point `[x, y, z]`, metres (written by hand: the derive cannot bound
/// the length of a tuple struct's array).
pub struct Point3Doc;

impl utoipa::PartialSchema for Point3Doc {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Type};
        ArrayBuilder::new()
            .items(ObjectBuilder::new().schema_type(Type::Number))
            .min_items(Some(3))
            .max_items(Some(3))
            .description(Some("A point [x, y, z], metres"))
            .into()
    }
}

impl ToSchema for Point3Doc {
    fn name() -> std::borrow::Cow<'static, str> {
        "Point3".into()
    }
}

/// A string schema that takes one of `names` (written by hand: the names
/// are the core's, which knows no web crates).
fn names_schema<'a>(
    names: impl IntoIterator<Item = &'a str>,
    description: &str,
) -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
    use utoipa::openapi::schema::{ObjectBuilder, Type};
    ObjectBuilder::new()
        .schema_type(Type::String)
        .enum_values(Some(names))
        .description(Some(description))
        .into()
}

/// One of the 21 point names of SPEC §2.
pub struct JointNameDoc;

impl utoipa::PartialSchema for JointNameDoc {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        names_schema(
            Joint::ALL.iter().map(|j| j.name()),
            "A point name (SPEC §2), e.g. `wrist`, `index_tip`",
        )
    }
}

impl ToSchema for JointNameDoc {
    fn name() -> std::borrow::Cow<'static, str> {
        "JointName".into()
    }
}

/// One of the five finger names.
pub struct FingerNameDoc;

impl utoipa::PartialSchema for FingerNameDoc {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        names_schema(Finger::ALL.iter().map(|f| f.name()), "A finger")
    }
}

impl ToSchema for FingerNameDoc {
    fn name() -> std::borrow::Cow<'static, str> {
        "FingerName".into()
    }
}

/// `unique` (default), `simple`, or an inline glove definition (an object).
#[derive(ToSchema)]
#[schema(as = Glove, example = json!("unique"))]
#[allow(dead_code)]
#[serde(untagged)]
pub enum GloveDoc {
    Named(GloveNameDoc),
    Inline(BTreeMap<String, Value>),
}

/// The standard gloves.
#[derive(ToSchema)]
#[schema(as = GloveName)]
#[allow(dead_code)]
#[serde(rename_all = "snake_case")]
pub enum GloveNameDoc {
    Unique,
    Simple,
}

/// One marker candidate, pixels. Names its `joint` (unique glove) or only its
/// `finger` (simple glove).
#[derive(ToSchema)]
#[schema(as = Marker, example = json!({"joint": "index_tip", "x": 280.4, "y": 121.9}))]
#[allow(dead_code)]
#[serde(deny_unknown_fields)]
pub struct MarkerDoc {
    joint: Option<JointNameDoc>,
    finger: Option<FingerNameDoc>,
    x: f64,
    y: f64,
    /// Detector confidence.
    #[schema(minimum = 0.0, maximum = 1.0)]
    score: Option<f64>,
}

/// One frame: `t` and exactly one of `markers`, `image` (a path; in
/// uploads, the multipart part's name) or `image_base64`.
#[derive(ToSchema)]
#[schema(as = Frame, example = json!({"t": 0.033, "markers": [{"joint": "wrist", "x": 301.2, "y": 388.0},
    {"joint": "index_tip", "x": 280.4, "y": 121.9}]}))]
#[allow(dead_code)]
#[serde(untagged)]
pub enum FrameDoc {
    Markers(MarkerFrameDoc),
    Image(ImageFrameDoc),
    ImageBase64(ImageBase64FrameDoc),
    MediaPipe(MediaPipeFrameDoc),
}

/// A frame given as a MediaPipe HandLandmarker result (as its Tasks API
/// serialises it): the landmarks of the session's hand become its markers,
/// in the camera's pixels. The session's hand wins over the labels, which
/// only pick the hand among several (see `mediapipe_mirrored`).
#[derive(ToSchema)]
#[schema(as = MediaPipeFrame, example = json!({"t": 0.033, "mediapipe": {
    "landmarks": [[{"x": 0.47, "y": 0.81, "z": 0.0}]],
    "handedness": [[{"categoryName": "Left", "score": 0.97, "index": 1, "displayName": "Left"}]]}}))]
#[allow(dead_code)]
pub struct MediaPipeFrameDoc {
    /// Timestamp, seconds; increasing within a session.
    t: f64,
    mediapipe: MediaPipeResultDoc,
}

/// A HandLandmarker result.
#[derive(ToSchema)]
#[schema(as = MediaPipeResult)]
#[allow(dead_code)]
#[serde(rename_all = "camelCase")]
pub struct MediaPipeResultDoc {
    /// Per hand, 21 `{x, y, z}`: x, y over the image's width and height
    /// (`visibility` and `presence` allowed, not used).
    landmarks: Vec<Vec<BTreeMap<String, f64>>>,
    /// Per hand, 21 `{x, y, z}` in metres (not used).
    world_landmarks: Option<Vec<Vec<BTreeMap<String, f64>>>>,
    /// Per hand, its categories `{categoryName, score, index?, displayName?}`.
    handedness: Option<Vec<Vec<BTreeMap<String, Value>>>>,
    /// The older name of `handedness`, read when that is absent.
    handednesses: Option<Vec<Vec<BTreeMap<String, Value>>>>,
}

/// A frame of marker candidates.
#[derive(ToSchema)]
#[schema(as = MarkerFrame)]
#[allow(dead_code)]
pub struct MarkerFrameDoc {
    /// Timestamp, seconds; increasing within a session.
    t: f64,
    markers: Vec<MarkerDoc>,
}

/// A frame given as a PNG or JPEG file.
#[derive(ToSchema)]
#[schema(as = ImageFrame)]
#[allow(dead_code)]
pub struct ImageFrameDoc {
    /// Timestamp, seconds; increasing within a session.
    t: f64,
    /// Path of the PNG or JPEG (multipart uploads: the part's name).
    image: String,
}

/// A frame given as a PNG or JPEG inline.
#[derive(ToSchema)]
#[schema(as = ImageBase64Frame)]
#[allow(dead_code)]
pub struct ImageBase64FrameDoc {
    /// Timestamp, seconds; increasing within a session.
    t: f64,
    /// The PNG or JPEG, base64.
    image_base64: String,
}

/// A sequence file (INTERFACES §1).
#[derive(ToSchema)]
#[schema(as = Sequence, example = json!({"camera": {"fx": 525.0, "fy": 525.0, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480},
    "hand": {"handedness": "right", "hand_length": 0.185}, "glove": "unique",
    "frames": [{"t": 0.0, "markers": [{"joint": "wrist", "x": 301.2, "y": 388.0}]},
               {"t": 0.033, "markers": [{"joint": "index_tip", "x": 280.4, "y": 121.9}]}]}))]
#[allow(dead_code)]
#[serde(deny_unknown_fields)]
pub struct SequenceDoc {
    camera: CameraDoc,
    #[serde(default)]
    hand: HandSpecDoc,
    #[serde(default)]
    glove: GloveDoc,
    /// The images MediaPipe saw were mirrored left–right (a selfie view):
    /// landmarks are mirrored back and MediaPipe's hand labels taken as
    /// they are; otherwise the labels are swapped. Default false.
    #[serde(default)]
    mediapipe_mirrored: bool,
    #[schema(min_items = 1)]
    frames: Vec<FrameDoc>,
}

/// What a session is created from.
#[derive(ToSchema)]
#[schema(as = SessionSettings, example = json!({"camera": {"fx": 525.0, "fy": 525.0, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480},
    "hand": {"handedness": "right", "hand_length": 0.185}, "glove": "unique"}))]
#[allow(dead_code)]
#[serde(deny_unknown_fields)]
pub struct SessionSettingsDoc {
    camera: CameraDoc,
    #[serde(default)]
    hand: HandSpecDoc,
    #[serde(default)]
    glove: GloveDoc,
    /// How the session's descriptors are written unless a request asks
    /// otherwise: `native` (default), `webxr`, `openxr` or `mediapipe`.
    #[serde(default)]
    layout: LayoutDoc,
    /// As a sequence's `mediapipe_mirrored`.
    #[serde(default)]
    mediapipe_mirrored: bool,
}

/// How descriptors are written: `native` (INTERFACES §2), `webxr`,
/// `openxr`, `mediapipe`; for a whole recording also `bvh` and `csv`.
#[derive(ToSchema)]
#[schema(as = Layout)]
#[allow(dead_code)]
#[serde(rename_all = "snake_case")]
pub enum LayoutDoc {
    Native,
    Webxr,
    Openxr,
    Mediapipe,
    Bvh,
    Csv,
}

/// A descriptor in the layout asked for.
#[derive(ToSchema)]
#[schema(as = ShapedDescriptor)]
#[allow(dead_code)]
#[serde(untagged)]
pub enum ShapedDoc {
    Native(DescriptorDoc),
    Webxr(WebXrHandDoc),
    Openxr(OpenXrHandDoc),
    Mediapipe(MediaPipeHandDoc),
}

/// The `webxr` layout: the 25 joints of WebXR Hand Input in its order,
/// metres in the camera's XR frame (the camera frame with y and z negated:
/// x right, y up, z toward the viewer); joint axes as WebXR defines them
/// (−Z along the bone toward the tip, −Y out of the palm). The four
/// `*-finger-metacarpal` joints lie 0.3 of the way from the wrist to the
/// finger's MCP.
#[derive(ToSchema)]
#[schema(as = WebXrHand)]
#[allow(dead_code)]
pub struct WebXrHandDoc {
    frame: u64,
    t: f64,
    status: String,
    handedness: HandednessDoc,
    /// Always `webxr`.
    layout: String,
    #[schema(min_items = 25, max_items = 25)]
    joints: Vec<WebXrJointDoc>,
}

/// One WebXR joint.
#[derive(ToSchema)]
#[schema(as = WebXrJoint)]
#[allow(dead_code)]
pub struct WebXrJointDoc {
    /// `wrist`, `thumb-metacarpal`, …, `pinky-finger-tip`.
    name: String,
    position: Point3Doc,
    /// Unit quaternion `[x, y, z, w]`.
    #[schema(min_items = 4, max_items = 4)]
    orientation: Vec<f64>,
    /// The joint's pose as a 4×4 matrix, column-major.
    #[schema(min_items = 16, max_items = 16)]
    matrix: Vec<f64>,
    /// Distance from the joint to the skin, metres.
    radius: f64,
}

/// The `openxr` layout: the 26 joints of `XR_EXT_hand_tracking` (palm
/// first), in the camera's XR frame and with the same axes as `webxr`.
#[derive(ToSchema)]
#[schema(as = OpenXrHand)]
#[allow(dead_code)]
pub struct OpenXrHandDoc {
    frame: u64,
    t: f64,
    status: String,
    handedness: HandednessDoc,
    /// Always `openxr`.
    layout: String,
    #[schema(min_items = 26, max_items = 26)]
    joints: Vec<OpenXrJointDoc>,
}

/// One OpenXR joint location with its velocity.
#[derive(ToSchema)]
#[schema(as = OpenXrJoint)]
#[allow(dead_code)]
pub struct OpenXrJointDoc {
    /// `palm`, `wrist`, `thumb_metacarpal`, …, `little_tip`.
    name: String,
    position: Point3Doc,
    /// Unit quaternion `[x, y, z, w]`.
    #[schema(min_items = 4, max_items = 4)]
    orientation: Vec<f64>,
    radius: f64,
    /// False while the hand is lost.
    position_valid: bool,
    orientation_valid: bool,
    /// The point's marker took part in a `tracking` fit (else inferred).
    position_tracked: bool,
    /// Both ends of the joint's bone are tracked.
    orientation_tracked: bool,
    /// m/s, from the tracker's motion state.
    linear_velocity: Point3Doc,
    /// rad/s, from the tracker's motion state.
    angular_velocity: Point3Doc,
}

/// The `mediapipe` layout: a HandLandmarker result for one hand.
#[derive(ToSchema)]
#[schema(as = MediaPipeHand)]
#[allow(dead_code)]
pub struct MediaPipeHandDoc {
    frame: u64,
    t: f64,
    status: String,
    /// MediaPipe's categories, naming the hand's true side (`Left` or `Right`).
    handedness: Vec<BTreeMap<String, Value>>,
    /// Always `mediapipe`.
    layout: String,
    /// 21 `{x, y, z, visibility}`: x, y normalised to the image; z the depth
    /// from the wrist on the scale of x, negative nearer the camera.
    #[schema(min_items = 21, max_items = 21)]
    landmarks: Vec<BTreeMap<String, f64>>,
    /// 21 `{x, y, z}`, metres about the points' centroid, camera axes.
    #[schema(min_items = 21, max_items = 21)]
    world_landmarks: Vec<BTreeMap<String, f64>>,
}

/// One frame's result (INTERFACES §2).
#[derive(ToSchema)]
#[schema(as = Descriptor)]
#[allow(dead_code)]
pub struct DescriptorDoc {
    /// Frame index within the session or sequence, from 0.
    frame: u64,
    t: f64,
    /// `tracking`, `uncertain` or `lost`.
    status: String,
    handedness: HandednessDoc,
    /// 21 points `[x, y, z]` in the camera frame, metres. A coordinate is
    /// null when it is not a finite number (possible with extreme intrinsics).
    #[schema(min_items = 21, max_items = 21)]
    joints: Vec<Vec<Option<f64>>>,
    /// Their projections `[u, v]`, pixels; null where not finite.
    #[schema(min_items = 21, max_items = 21)]
    projected: Vec<Vec<Option<f64>>>,
    /// Per point, the frame of the bone leaving it toward the tip (at a tip
    /// the last bone's; at the wrist the hand's) as `[w, x, y, z]` in the
    /// camera frame: x along the bone, y out of the back of the hand (the
    /// thumb's nail side), z = x × y.
    #[schema(min_items = 21, max_items = 21)]
    orientations: Vec<Vec<f64>>,
    /// `linear` (m/s) and `angular` (rad/s): per point, the velocity of the
    /// point and of its frame as the tracker's motion state has it.
    velocities: BTreeMap<String, Value>,
    /// `position` (m), `orientation` `[qw, qx, qy, qz]`, `orientation_rpy`
    /// and the 20 named angles (radians).
    params: BTreeMap<String, Value>,
    used: Vec<JointNameDoc>,
    missing: Vec<JointNameDoc>,
    rejected: Option<Vec<JointNameDoc>>,
    /// `rms_px`, `iterations`, `cost`, `strain`, `deviation`, `confidence` (21), `refits`;
    /// unless the frame is lost, `angle_sd`: per named angle, its standard
    /// deviation (radians) from the frame's markers alone.
    quality: BTreeMap<String, Value>,
    /// Markers that name only their finger (the simple glove): how each
    /// finger's candidates were sorted onto the points the glove marks on it.
    /// Absent when every marker names its point.
    correspondence: Option<Vec<FingerCorrespondenceDoc>>,
}

/// How one finger's candidates were sorted onto its marked points.
/// Candidates are numbered by their position among the frame's markers
/// (for an image frame, among the detector's candidates).
#[derive(ToSchema)]
#[schema(as = FingerCorrespondence)]
#[allow(dead_code)]
pub struct FingerCorrespondenceDoc {
    finger: FingerNameDoc,
    /// The finger's marked points, palm outward, each with the candidate
    /// chosen for it (null: none left for it).
    assigned: Vec<AssignedMarkerDoc>,
    /// Candidates on this finger that no point took.
    spurious: Vec<usize>,
    /// How much farther (root of the summed squared distances to the
    /// predicted projections, pixels) the runner-up assignment lies than
    /// the chosen one; null when there was no other.
    margin_px: Option<f64>,
    /// Tentative fits of this finger alone run to decide (0: the distances decided).
    tentative_fits: u32,
    /// When tentative fits decided: how much higher the runner-up's fit cost
    /// was than the chosen one's (units of `quality.cost`).
    fit_margin: Option<f64>,
}

/// One marked point and the candidate chosen for it.
#[derive(ToSchema)]
#[schema(as = AssignedMarker)]
#[allow(dead_code)]
pub struct AssignedMarkerDoc {
    joint: JointNameDoc,
    /// Position of the candidate among the frame's markers; null when none.
    marker: Option<usize>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use glovetrack_core::sequence::{GloveSpec, HandSpec};
    use glovetrack_core::{Camera, Frame, Marker, Sequence};
    use utoipa::PartialSchema;

    fn example_of<T: PartialSchema>() -> Value {
        let schema = serde_json::to_value(T::schema()).unwrap();
        schema["example"].clone()
    }

    #[test]
    fn every_schema_example_parses_as_the_core_type() {
        serde_json::from_value::<Camera>(example_of::<CameraDoc>()).unwrap();
        serde_json::from_value::<HandSpec>(example_of::<HandSpecDoc>()).unwrap();
        serde_json::from_value::<GloveSpec>(example_of::<GloveDoc>()).unwrap();
        serde_json::from_value::<Marker>(example_of::<MarkerDoc>()).unwrap();
        serde_json::from_value::<Frame>(example_of::<FrameDoc>()).unwrap();
        serde_json::from_value::<Frame>(example_of::<MediaPipeFrameDoc>()).unwrap();
        let sequence = serde_json::from_value::<Sequence>(example_of::<SequenceDoc>()).unwrap();
        sequence.validate().unwrap();
        serde_json::from_value::<crate::server::sessions::SessionSettings>(example_of::<
            SessionSettingsDoc,
        >())
        .unwrap();
        let document = serde_json::to_value(crate::server::openapi::document()).unwrap();
        let descriptor = &document["components"]["schemas"]["Descriptor"]["example"];
        serde_json::from_value::<glovetrack_core::Descriptor>(descriptor.clone()).unwrap();
    }
}
