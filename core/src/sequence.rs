//! The sequence file and its frames (INTERFACES §1): the one input format of
//! the CLI, the uploads and the synthetic generator. Parsing is serde's; the
//! checks here turn well-formed JSON with bad values into errors that name
//! the frame and the field. Unknown keys are errors too, so that a misspelt
//! field is never silently ignored.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::camera::{Camera, CameraError};
use crate::descriptor::Params;
use crate::json::{MapOnly, from_object, objects, optional_objects};
use crate::model::{Finger, GeometryError, HandGeometry, Handedness, Joint, NUM_JOINTS};

/// How far outside the image a marker may lie, in image sizes, before it is
/// taken for a wrong coordinate system rather than a point near the border.
pub const MARKER_MARGIN: f64 = 1.0;

/// A recorded or synthetic sequence.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sequence {
    #[serde(deserialize_with = "from_object")]
    pub camera: Camera,
    #[serde(default, deserialize_with = "from_object")]
    pub hand: HandSpec,
    #[serde(default)]
    pub glove: GloveSpec,
    /// MediaPipe saw the camera image mirrored left–right (a selfie view):
    /// its landmarks are mirrored back before fitting and its hand labels
    /// taken as they are. Otherwise its labels are swapped (MediaPipe
    /// assumes a mirrored image).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mediapipe_mirrored: bool,
    #[serde(deserialize_with = "objects")]
    pub frames: Vec<Frame>,
}

/// The user's hand: the default adult hand unless one of `hand_length`,
/// `dimensions` (bone lengths by name, over the default or scaled hand) or
/// `reference_joints` is given.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandSpec {
    #[serde(default)]
    pub handedness: Handedness,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hand_length: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dimensions: Option<BTreeMap<String, f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_joints: Option<Vec<[f64; 3]>>,
    /// A whole hand model, as `glovetrack calibrate-hand` writes it; the
    /// other fields except `handedness` must then be absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibrated: Option<HandGeometry>,
}

impl HandSpec {
    /// The geometry this description stands for.
    pub fn geometry(&self) -> Result<HandGeometry, GeometryError> {
        if let Some(hand) = &self.calibrated {
            if self.hand_length.is_some()
                || self.dimensions.is_some()
                || self.reference_joints.is_some()
            {
                return Err(GeometryError::Degenerate(
                    "a calibrated hand takes no hand_length, dimensions or reference_joints",
                ));
            }
            hand.validate()?;
            return Ok(HandGeometry {
                handedness: self.handedness,
                ..hand.clone()
            });
        }
        let base = match (&self.reference_joints, self.hand_length) {
            (Some(points), _) => HandGeometry::from_reference_joints(points, self.handedness)?,
            (None, Some(length)) => HandGeometry::from_hand_length(length, self.handedness)?,
            (None, None) => {
                HandGeometry::from_hand_length(crate::model::DEFAULT_HAND_LENGTH, self.handedness)?
            }
        };
        match &self.dimensions {
            Some(dims) => base.with_dimensions(dims.iter().map(|(k, v)| (k.as_str(), *v))),
            None => Ok(base),
        }
    }
}

/// Which glove made the markers: a standard one by name, or a definition inline.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum GloveSpec {
    Named(GloveName),
    Inline(serde_json::Value),
}

impl Default for GloveSpec {
    fn default() -> Self {
        GloveSpec::Named(GloveName::Unique)
    }
}

/// The standard gloves.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GloveName {
    /// Three-ring markers that name their point.
    Unique,
    /// One colour per finger: markers name only their finger.
    Simple,
}

/// One frame: marker candidates, or an image to detect them in.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Frame {
    /// Timestamp, seconds.
    pub t: f64,
    #[serde(
        default,
        deserialize_with = "optional_objects",
        skip_serializing_if = "Option::is_none"
    )]
    pub markers: Option<Vec<Marker>>,
    /// Path of a PNG or JPEG, relative to the sequence file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image_base64: Option<String>,
    /// A MediaPipe HandLandmarker result: its landmarks become the frame's
    /// markers (see [`Frame::resolve_landmarks`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mediapipe: Option<MediaPipeResult>,
    /// Ground truth, written by the generator and ignored by the tracker.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<Truth>,
}

/// A candidate marker in pixels.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Marker {
    /// The point it marks (unique glove).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint: Option<Joint>,
    /// The finger it is on (simple glove).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub finger: Option<Finger>,
    pub x: f64,
    pub y: f64,
    /// Detector confidence in [0, 1].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub score: Option<f64>,
}

/// A HandLandmarker result as MediaPipe's Tasks API serialises it (the
/// JavaScript names; Python's `hand_landmarks`, `hand_world_landmarks` and
/// `category_name` are taken too). Fields MediaPipe writes that we do not
/// use (`visibility`, `presence`, `index`, `displayName`) are allowed.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct MediaPipeResult {
    /// Per hand, 21 landmarks: x and y over the image's width and height.
    #[serde(alias = "hand_landmarks")]
    pub landmarks: Vec<Vec<NormalizedLandmark>>,
    /// Per hand, 21 points in metres about the hand's centre (not used: the
    /// fit places the hand from the image and the hand's size).
    #[serde(
        default,
        alias = "hand_world_landmarks",
        skip_serializing_if = "Vec::is_empty"
    )]
    pub world_landmarks: Vec<Vec<NormalizedLandmark>>,
    /// Per hand, its categories (`Left`, `Right`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub handedness: Vec<Vec<MediaPipeCategory>>,
    /// The older name of `handedness`, which MediaPipe's JavaScript results
    /// still carry beside it; read when `handedness` is absent.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub handednesses: Vec<Vec<MediaPipeCategory>>,
}

/// One MediaPipe landmark.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NormalizedLandmark {
    pub x: f64,
    pub y: f64,
    #[serde(default)]
    pub z: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub visibility: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub presence: Option<f64>,
}

/// One MediaPipe category.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct MediaPipeCategory {
    #[serde(alias = "category_name")]
    pub category_name: String,
    #[serde(default)]
    pub score: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub index: Option<i64>,
    #[serde(
        default,
        alias = "display_name",
        skip_serializing_if = "Option::is_none"
    )]
    pub display_name: Option<String>,
}

impl MediaPipeResult {
    /// Which of the result's hands is `hand`: the one labelled as it (its
    /// label swapped unless `mirrored`, since MediaPipe assumes a mirrored
    /// image), the first when no label says.
    pub fn hand_index(&self, hand: Handedness, mirrored: bool) -> Option<usize> {
        if self.landmarks.is_empty() {
            return None;
        }
        let wanted = match (hand, mirrored) {
            (Handedness::Right, true) | (Handedness::Left, false) => "right",
            _ => "left",
        };
        let labels = if self.handedness.is_empty() {
            &self.handednesses
        } else {
            &self.handedness
        };
        let labelled = labels
            .iter()
            .enumerate()
            .filter_map(|(i, categories)| {
                let best = categories
                    .iter()
                    .max_by(|a, b| a.score.total_cmp(&b.score))?;
                best.category_name
                    .eq_ignore_ascii_case(wanted)
                    .then_some((i, best.score))
            })
            .filter(|(i, _)| *i < self.landmarks.len())
            .max_by(|a, b| a.1.total_cmp(&b.1));
        Some(labelled.map_or(0, |(i, _)| i))
    }
}

/// Ground truth of a frame: synthetic, or a recording's measured joints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Truth {
    /// The 21 points in the camera frame, metres.
    pub joints: Vec<[f64; 3]>,
    /// The model parameters that made the joints (synthetic frames only: a
    /// real hand's joints have no exact parameters in our model).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub params: Option<Params>,
    /// Points whose marker the camera can see.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub visible: Option<Vec<Joint>>,
}

/// What a candidate marker says about which point it is.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Label {
    Joint(Joint),
    Finger(Finger),
}

/// A candidate as the tracker sees it.
#[derive(Copy, Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    pub label: Label,
    pub u: f64,
    pub v: f64,
    /// Detector confidence in (0, 1].
    pub score: f64,
    /// Pixels of the marker's paint, where a detector measured them; 0 for
    /// listed markers.
    pub area: f64,
}

/// A bad value in a sequence: which frame, which field, what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}{field}: {message}", frame.map(|f| format!("frame {f}, ")).unwrap_or_default())]
pub struct InputError {
    /// Index of the offending frame, when the error is in one.
    pub frame: Option<usize>,
    /// Path of the field within the frame or sequence, e.g. `markers[2].x`.
    pub field: String,
    pub message: String,
}

impl InputError {
    pub fn new(
        frame: Option<usize>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> InputError {
        InputError {
            frame,
            field: field.into(),
            message: message.into(),
        }
    }
}

impl From<CameraError> for InputError {
    fn from(e: CameraError) -> Self {
        InputError::new(None, "camera", e.to_string())
    }
}

impl Frame {
    /// Checks the frame's values against the camera; `index` names it in errors.
    pub fn validate(&self, camera: &Camera, index: Option<usize>) -> Result<(), InputError> {
        let err = |field: String, message: &str| InputError::new(index, field, message);
        if !self.t.is_finite() {
            return Err(err("t".into(), "must be a finite number of seconds"));
        }
        let sources = [
            self.markers.is_some(),
            self.image.is_some(),
            self.image_base64.is_some(),
            self.mediapipe.is_some(),
        ];
        match sources.iter().filter(|s| **s).count() {
            0 => {
                return Err(err(
                    "markers".into(),
                    "a frame needs markers, image, image_base64 or mediapipe",
                ));
            }
            1 => {}
            _ => {
                return Err(err(
                    "markers".into(),
                    "give only one of markers, image, image_base64 and mediapipe",
                ));
            }
        }
        if let Some(result) = &self.mediapipe {
            validate_landmarks(result).map_err(|(field, message)| err(field, &message))?;
        }
        for (i, m) in self.markers.iter().flatten().enumerate() {
            match (m.joint, m.finger) {
                (None, None) => {
                    return Err(err(format!("markers[{i}]"), "needs a joint or a finger"));
                }
                (Some(j), Some(f)) if j.finger() != Some(f) => {
                    return Err(err(
                        format!("markers[{i}].finger"),
                        "does not match the joint",
                    ));
                }
                _ => {}
            }
            for (name, v) in [("x", m.x), ("y", m.y)] {
                if !v.is_finite() {
                    return Err(err(
                        format!("markers[{i}].{name}"),
                        "must be a finite number",
                    ));
                }
            }
            if !camera.is_near_image(m.x, m.y, MARKER_MARGIN) {
                return Err(err(
                    format!("markers[{i}]"),
                    &format!(
                        "({}, {}) is far outside the {}x{} image",
                        m.x, m.y, camera.width, camera.height
                    ),
                ));
            }
            if let Some(s) = m.score
                && !(0.0..=1.0).contains(&s)
            {
                return Err(err(format!("markers[{i}].score"), "must be in [0, 1]"));
            }
        }
        if let Some(truth) = &self.truth
            && truth.joints.len() != NUM_JOINTS
        {
            return Err(err("truth.joints".into(), "must hold 21 points"));
        }
        Ok(())
    }

    /// Turns a `mediapipe` result into the frame's markers: the landmarks
    /// of the hand that is `hand` (see [`MediaPipeResult::hand_index`]) in
    /// `camera`'s pixels, mirrored back if `mirrored`. A result without
    /// hands gives no markers. Other frames are left as they are.
    pub fn resolve_landmarks(&mut self, camera: &Camera, hand: Handedness, mirrored: bool) {
        let Some(result) = self.mediapipe.take() else {
            return;
        };
        let (w, h) = (f64::from(camera.width), f64::from(camera.height));
        let markers = result
            .hand_index(hand, mirrored)
            .map(|i| &result.landmarks[i])
            .into_iter()
            .flatten()
            .zip(Joint::ALL)
            .map(|(l, joint)| {
                let x = if mirrored { 1.0 - l.x } else { l.x };
                Marker::at(joint, x * w, l.y * h)
            })
            .collect();
        self.markers = Some(markers);
    }

    /// The frame's markers as tracker observations (empty for image frames).
    pub fn observations(&self) -> Vec<Observation> {
        self.markers
            .iter()
            .flatten()
            .map(Marker::observation)
            .collect()
    }
}

/// Checks a MediaPipe result's shape; the error names the field.
fn validate_landmarks(result: &MediaPipeResult) -> Result<(), (String, String)> {
    for (i, hand) in result.landmarks.iter().enumerate() {
        if hand.len() != NUM_JOINTS {
            return Err((
                format!("mediapipe.landmarks[{i}]"),
                format!("holds {} landmarks; a hand has 21", hand.len()),
            ));
        }
        for (k, l) in hand.iter().enumerate() {
            if !(l.x.is_finite() && l.y.is_finite() && l.z.is_finite()) {
                return Err((
                    format!("mediapipe.landmarks[{i}][{k}]"),
                    "must hold finite numbers".into(),
                ));
            }
            // Normalised coordinates; MediaPipe puts points a little
            // outside the image when the hand leaves it.
            if l.x.abs() > 1.0 + MARKER_MARGIN || l.y.abs() > 1.0 + MARKER_MARGIN {
                return Err((
                    format!("mediapipe.landmarks[{i}][{k}]"),
                    format!("({}, {}) is not normalised to the image (0 to 1)", l.x, l.y),
                ));
            }
        }
    }
    Ok(())
}

impl Marker {
    /// A marker on a named point.
    pub fn at(joint: Joint, x: f64, y: f64) -> Marker {
        Marker {
            joint: Some(joint),
            finger: None,
            x,
            y,
            score: None,
        }
    }

    /// This marker as a tracker observation (a joint label wins over a finger).
    pub fn observation(&self) -> Observation {
        let label = match (self.joint, self.finger) {
            (Some(j), _) => Label::Joint(j),
            (None, Some(f)) => Label::Finger(f),
            (None, None) => Label::Joint(Joint::Wrist),
        };
        Observation {
            label,
            u: self.x,
            v: self.y,
            score: self.score.unwrap_or(1.0).max(1e-3),
            area: 0.0,
        }
    }
}

impl Sequence {
    /// Checks everything that serde cannot: camera, hand, timestamps, values.
    pub fn validate(&self) -> Result<HandGeometry, InputError> {
        let hand = validate_head(&self.camera, &self.hand, &self.glove)?;
        let mut frames = FrameChecker::default();
        for frame in &self.frames {
            frames.check(frame, &self.camera)?;
        }
        frames.finish()?;
        Ok(hand)
    }

    /// Validates the sequence and turns its MediaPipe frames into marker
    /// frames ([`Frame::resolve_landmarks`]); gives the hand.
    pub fn prepare(&mut self) -> Result<HandGeometry, InputError> {
        let hand = self.validate()?;
        let mirrored = self.mediapipe_mirrored;
        for frame in &mut self.frames {
            frame.resolve_landmarks(&self.camera, hand.handedness, mirrored);
        }
        Ok(hand)
    }

    /// Parses and prepares a sequence; the error names the JSON path.
    pub fn from_json(text: &str) -> Result<(Sequence, HandGeometry), InputError> {
        let mut seq = parse_json::<Sequence>(text)?;
        let hand = seq.prepare()?;
        Ok((seq, hand))
    }
}

/// Checks a sequence's camera, hand and glove; gives the hand.
fn validate_head(
    camera: &Camera,
    hand: &HandSpec,
    glove: &GloveSpec,
) -> Result<HandGeometry, InputError> {
    camera.validate()?;
    let hand = hand
        .geometry()
        .map_err(|e| InputError::new(None, "hand", e.to_string()))?;
    if let GloveSpec::Inline(v) = glove
        && !v.is_object()
    {
        return Err(InputError::new(
            None,
            "glove",
            "must be \"unique\", \"simple\" or a glove object",
        ));
    }
    Ok(hand)
}

/// Checks a sequence's frames one by one, in order: each frame's values,
/// and that the timestamps increase.
#[derive(Debug)]
pub struct FrameChecker {
    checked: usize,
    last: f64,
}

impl Default for FrameChecker {
    fn default() -> Self {
        FrameChecker {
            checked: 0,
            last: f64::NEG_INFINITY,
        }
    }
}

impl FrameChecker {
    /// Checks the next frame.
    pub fn check(&mut self, frame: &Frame, camera: &Camera) -> Result<(), InputError> {
        let index = self.checked;
        frame.validate(camera, Some(index))?;
        if frame.t <= self.last {
            return Err(InputError::new(
                Some(index),
                "t",
                format!(
                    "timestamps must increase ({} follows {})",
                    frame.t, self.last
                ),
            ));
        }
        self.last = frame.t;
        self.checked += 1;
        Ok(())
    }

    /// Checks that there was a frame at all.
    pub fn finish(&self) -> Result<(), InputError> {
        if self.checked == 0 {
            return Err(InputError::new(
                None,
                "frames",
                "is empty: a sequence needs at least one frame",
            ));
        }
        Ok(())
    }
}

/// Everything of a sequence but its frames, as [`SequenceHead::read`]
/// gives it.
#[derive(Clone, Debug)]
pub struct SequenceHead {
    pub camera: Camera,
    pub hand: HandSpec,
    pub glove: GloveSpec,
    pub mediapipe_mirrored: bool,
}

/// Why [`SequenceHead::read`] stopped.
#[derive(Debug)]
pub enum StreamError<D, E> {
    /// The document is not a sequence.
    Format(D),
    /// The callback refused a frame.
    Frame(E),
}

impl SequenceHead {
    /// Reads a sequence document as `Sequence`'s `Deserialize` does (the same
    /// fields, defaults and errors) but hands each frame to `each` as soon
    /// as it is read instead of keeping it: a long upload need not be held.
    /// The camera and hand may follow the frames in the document, so the
    /// frames come unchecked and unresolved; see [`SequenceHead::prepare`].
    pub fn read<'de, D, E>(
        deserializer: D,
        mut each: impl FnMut(Frame) -> Result<(), E>,
    ) -> Result<SequenceHead, StreamError<D::Error, E>>
    where
        D: serde::Deserializer<'de>,
    {
        let mut refused = None;
        let visitor = HeadVisitor {
            each: &mut each,
            refused: &mut refused,
        };
        let read = deserializer.deserialize_struct("Sequence", HEAD_FIELDS, visitor);
        match (read, refused) {
            (_, Some(e)) => Err(StreamError::Frame(e)),
            (read, None) => read.map_err(StreamError::Format),
        }
    }

    /// Checks the camera, hand and glove; gives the hand.
    pub fn validate(&self) -> Result<HandGeometry, InputError> {
        validate_head(&self.camera, &self.hand, &self.glove)
    }

    /// Readies a frame read with this head as [`Sequence::prepare`] does:
    /// its MediaPipe result becomes markers.
    pub fn prepare(&self, frame: &mut Frame, hand: Handedness) {
        frame.resolve_landmarks(&self.camera, hand, self.mediapipe_mirrored);
    }
}

const HEAD_FIELDS: &[&str] = &["camera", "hand", "glove", "mediapipe_mirrored", "frames"];

/// The keys of a sequence; an unknown one is an error, as `Sequence`'s.
#[derive(Deserialize)]
#[serde(field_identifier, rename_all = "snake_case")]
enum HeadField {
    Camera,
    Hand,
    Glove,
    MediapipeMirrored,
    Frames,
}

/// Hand-written because a derived `Deserialize` cannot pass frames on as
/// they are read; its fields must stay those of [`Sequence`] (a test
/// checks both read a full document alike).
struct HeadVisitor<'a, F, E> {
    each: &'a mut F,
    refused: &'a mut Option<E>,
}

fn set_once<T, E: serde::de::Error>(
    slot: &mut Option<T>,
    value: T,
    name: &'static str,
) -> Result<(), E> {
    if slot.replace(value).is_some() {
        return Err(E::duplicate_field(name));
    }
    Ok(())
}

impl<'de, F, E> serde::de::Visitor<'de> for HeadVisitor<'_, F, E>
where
    F: FnMut(Frame) -> Result<(), E>,
{
    type Value = SequenceHead;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a JSON object")
    }

    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<SequenceHead, A::Error> {
        use crate::json::Object;
        let (mut camera, mut hand, mut glove, mut mirrored, mut frames) =
            (None, None, None, None, None);
        while let Some(key) = map.next_key::<HeadField>()? {
            match key {
                HeadField::Camera => {
                    set_once(&mut camera, map.next_value::<Object<Camera>>()?.0, "camera")?
                }
                HeadField::Hand => {
                    set_once(&mut hand, map.next_value::<Object<HandSpec>>()?.0, "hand")?
                }
                HeadField::Glove => set_once(&mut glove, map.next_value::<GloveSpec>()?, "glove")?,
                HeadField::MediapipeMirrored => set_once(
                    &mut mirrored,
                    map.next_value::<bool>()?,
                    "mediapipe_mirrored",
                )?,
                HeadField::Frames => {
                    if frames.is_some() {
                        return Err(serde::de::Error::duplicate_field("frames"));
                    }
                    frames = Some(map.next_value_seed(FramesSeed {
                        each: &mut *self.each,
                        refused: &mut *self.refused,
                    })?);
                }
            }
        }
        frames.ok_or_else(|| serde::de::Error::missing_field("frames"))?;
        Ok(SequenceHead {
            camera: camera.ok_or_else(|| serde::de::Error::missing_field("camera"))?,
            hand: hand.unwrap_or_default(),
            glove: glove.unwrap_or_default(),
            mediapipe_mirrored: mirrored.unwrap_or(false),
        })
    }
}

/// The `frames` list, each frame handed on as read.
struct FramesSeed<'a, F, E> {
    each: &'a mut F,
    refused: &'a mut Option<E>,
}

impl<'de, F, E> serde::de::DeserializeSeed<'de> for FramesSeed<'_, F, E>
where
    F: FnMut(Frame) -> Result<(), E>,
{
    type Value = ();

    fn deserialize<D: serde::Deserializer<'de>>(self, deserializer: D) -> Result<(), D::Error> {
        deserializer.deserialize_seq(self)
    }
}

impl<'de, F, E> serde::de::Visitor<'de> for FramesSeed<'_, F, E>
where
    F: FnMut(Frame) -> Result<(), E>,
{
    type Value = ();

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a sequence")
    }

    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        while let Some(crate::json::Object(frame)) = seq.next_element()? {
            if let Err(e) = (self.each)(frame) {
                *self.refused = Some(e);
                return Err(serde::de::Error::custom("a frame was refused"));
            }
        }
        Ok(())
    }
}

/// Parses JSON and reports a failure with the path of the offending field
/// (`frames[3].markers[0].joint: unknown variant ...`).
pub fn parse_json<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, InputError> {
    // Tracking the path costs about a third of the parse, so it is paid only
    // to explain a failure.
    let mut de = serde_json::Deserializer::from_str(text);
    if let Ok(value) = T::deserialize(MapOnly(&mut de))
        && de.end().is_ok()
    {
        return Ok(value);
    }
    let mut de = serde_json::Deserializer::from_str(text);
    let value = serde_path_to_error::deserialize(MapOnly(&mut de)).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        let frame = frame_of_path(&path);
        let field = match path.as_str() {
            "." | "" => "sequence".to_string(),
            p => p.to_string(),
        };
        InputError::new(frame, field, inner.to_string())
    })?;
    de.end()
        .map_err(|e| InputError::new(None, "sequence", e.to_string()))?;
    Ok(value)
}

fn frame_of_path(path: &str) -> Option<usize> {
    let rest = path.strip_prefix("frames[")?;
    rest[..rest.find(']')?].parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"{"camera": {"fx": 525.0, "fy": 525.0, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480},
        "hand": {"handedness": "right", "hand_length": 0.185}, "glove": "unique",
        "frames": [{"t": 0.0, "markers": [{"joint": "wrist", "x": 301.2, "y": 388.0}]},
                   {"t": 0.033, "markers": [{"joint": "index_tip", "x": 280.4, "y": 121.9}]}]}"#;

    fn fails_with(text: &str, expect: &[&str]) {
        let e = Sequence::from_json(text).unwrap_err().to_string();
        for part in expect {
            assert!(e.contains(part), "{e:?} lacks {part:?}");
        }
        assert!(!e.contains('\n'), "one line: {e:?}");
    }

    /// A HandLandmarker result (JavaScript names) with a hand per label.
    fn mediapipe_frame(labels: &[&str]) -> String {
        let hand = |offset: f64| {
            let points: Vec<String> = (0..21)
                .map(|j| {
                    format!(
                        r#"{{"x": {}, "y": 0.5, "z": -0.01, "visibility": 0}}"#,
                        offset + 0.01 * j as f64
                    )
                })
                .collect();
            format!("[{}]", points.join(","))
        };
        let hands: Vec<String> = (0..labels.len())
            .map(|i| hand(0.1 + 0.5 * i as f64))
            .collect();
        let categories: Vec<String> = labels
            .iter()
            .enumerate()
            .map(|(i, l)| format!(r#"[{{"categoryName": "{l}", "score": 0.9, "index": {i}, "displayName": "{l}"}}]"#))
            .collect();
        format!(
            r#"{{"t": 0.0, "mediapipe": {{"landmarks": [{}], "worldLandmarks": [], "handednesses": [{}]}}}}"#,
            hands.join(","),
            categories.join(",")
        )
    }

    fn resolved(text: &str, hand: Handedness, mirrored: bool) -> Result<Vec<Marker>, InputError> {
        let mut frame: Frame = parse_json(text)?;
        let camera = Camera::vga();
        frame.validate(&camera, None)?;
        frame.resolve_landmarks(&camera, hand, mirrored);
        Ok(frame.markers.unwrap())
    }

    #[test]
    fn a_mediapipe_frame_gives_the_landmarks_of_the_sessions_hand_in_pixels() {
        // MediaPipe labels an unmirrored right hand "Left".
        let two = mediapipe_frame(&["Right", "Left"]);
        let right = resolved(&two, Handedness::Right, false).unwrap();
        assert_eq!(right.len(), 21);
        assert_eq!(right[0].joint, Some(Joint::Wrist));
        assert!((right[0].x - 0.6 * 640.0).abs() < 1e-9 && (right[0].y - 240.0).abs() < 1e-9);
        assert_eq!(right[20].joint, Some(Joint::LittleTip));
        let left = resolved(&two, Handedness::Left, false).unwrap();
        assert!((left[0].x - 0.1 * 640.0).abs() < 1e-9);
        // A mirrored view: labels as they are, x mirrored back.
        let mirrored = resolved(&two, Handedness::Right, true).unwrap();
        assert!((mirrored[0].x - 0.9 * 640.0).abs() < 1e-9);
        // One hand is taken whatever its label says: the session's hand wins.
        let one = resolved(&mediapipe_frame(&["Right"]), Handedness::Right, false).unwrap();
        assert!((one[0].x - 0.1 * 640.0).abs() < 1e-9);
        assert!(
            resolved(&mediapipe_frame(&[]), Handedness::Right, false)
                .unwrap()
                .is_empty()
        );
        // Current JavaScript results carry the labels under both names.
        let both = two.replace(
            r#""handednesses": ["#,
            r#""handedness": [[{"categoryName": "Right", "score": 0.9}], [{"categoryName": "Left", "score": 0.9}]], "handednesses": ["#,
        );
        assert_eq!(resolved(&both, Handedness::Right, false).unwrap(), right);
        // Python's names.
        let python = two
            .replace("\"landmarks\"", "\"hand_landmarks\"")
            .replace("categoryName", "category_name");
        assert_eq!(resolved(&python, Handedness::Right, false).unwrap(), right);
    }

    #[test]
    fn a_bad_mediapipe_result_names_its_field() {
        let frame = mediapipe_frame(&["Left"]);
        let short = frame.replacen(
            r#"{"x": 0.1, "y": 0.5, "z": -0.01, "visibility": 0},"#,
            "",
            1,
        );
        let e = resolved(&short, Handedness::Right, false)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("mediapipe.landmarks[0]") && e.contains("21"),
            "{e}"
        );
        let far = frame.replacen(r#""x": 0.1,"#, r#""x": 140.0,"#, 1);
        let e = resolved(&far, Handedness::Right, false)
            .unwrap_err()
            .to_string();
        assert!(e.contains("normalised"), "{e}");
        let both = frame.replacen(r#""t": 0.0,"#, r#""t": 0.0, "markers": [],"#, 1);
        let e = resolved(&both, Handedness::Right, false)
            .unwrap_err()
            .to_string();
        assert!(e.contains("only one"), "{e}");
    }

    #[test]
    fn the_contract_example_parses() {
        let (seq, hand) = Sequence::from_json(GOOD).unwrap();
        assert_eq!(seq.frames.len(), 2);
        assert_eq!(
            seq.frames[1].observations()[0].label,
            Label::Joint(Joint::IndexTip)
        );
        assert!((hand.hand_length() - 0.185).abs() < 1e-9);
    }

    #[test]
    fn bad_values_name_the_frame_and_field() {
        fails_with(
            &GOOD.replace("\"index_tip\"", "\"elbow\""),
            &["frame 1", "markers[0].joint", "elbow"],
        );
        fails_with(
            &GOOD.replace("\"fx\": 525.0", "\"fx\": -1"),
            &["camera", "fx"],
        );
        fails_with(
            &GOOD.replace("\"width\": 640", "\"width\": 0"),
            &["camera", "width"],
        );
        fails_with(&GOOD.replace("0.033", "0.0"), &["frame 1", "t", "increase"]);
        fails_with(
            &GOOD.replace("280.4", "28000.4"),
            &["frame 1", "markers[0]", "outside"],
        );
        fails_with(
            &GOOD
                .replace("\"finger\"", "x")
                .replace("\"joint\": \"wrist\", ", ""),
            &["frame 0", "markers[0]"],
        );
        fails_with(&GOOD.replace("\"x\": 301.2", "\"x\": NaN"), &["frame 0"]);
        fails_with(&GOOD.replace("\"x\": 301.2", "\"x\": 1e999"), &["frame 0"]);
        fails_with(
            &GOOD.replace("\"hand_length\": 0.185", "\"hand_length\": 3"),
            &["hand", "hand_length"],
        );
        fails_with(
            &GOOD
                .replace("\"finger\"", "")
                .replace("\"index_tip\", ", "\"index_tip\", \"finger\": \"ring\", "),
            &["frame 1", "finger"],
        );
        fails_with(
            r#"{"camera": {"fx": 5, "fy": 5, "cx": 1, "cy": 1, "width": 4, "height": 4}, "frames": []}"#,
            &["frames", "empty"],
        );
        fails_with(r#"{"frames": []}"#, &["camera"]);
        fails_with(r#"{"camera": "#, &["line 1"]);
    }

    #[test]
    fn an_unknown_key_is_an_error_naming_it_and_where_it_is() {
        fails_with(
            &GOOD.replace("\"t\": 0.033", "\"t\": 0.033, \"tt\": 1"),
            &["frame 1", "frames[1]", "unknown field `tt`"],
        );
        fails_with(
            &GOOD.replace("\"x\": 301.2", "\"x\": 301.2, \"z\": 1"),
            &["frame 0", "markers[0]", "unknown field `z`"],
        );
        fails_with(
            &GOOD.replace("\"width\": 640", "\"width\": 640, \"k1\": 0.1"),
            &["camera", "unknown field `k1`"],
        );
        fails_with(
            &GOOD.replace(
                "\"glove\": \"unique\"",
                "\"glove\": \"unique\", \"gloves\": 2",
            ),
            &["unknown field `gloves`"],
        );
        fails_with(
            &GOOD.replace("\"frames\": [", "\"frames\": [{\"t\": -1, \"markers\": [], \"truth\": {\"joints\": [], \"pose\": 1}},"),
            &["truth", "unknown field `pose`"],
        );
    }

    #[test]
    fn what_the_generator_writes_reads_back() {
        let seq = crate::synth::generate(&crate::synth::SynthConfig {
            frames: 3,
            ..Default::default()
        })
        .unwrap();
        let text = serde_json::to_string(&seq).unwrap();
        let (back, _) = Sequence::from_json(&text).unwrap();
        assert_eq!(back.frames.len(), 3);
        assert!(back.frames.iter().all(|f| f.truth.is_some()));
    }

    /// `SequenceHead::read` over `text`: the head and the frames handed on.
    fn read_streamed(text: &str) -> Result<(SequenceHead, Vec<Frame>), String> {
        let mut frames = Vec::new();
        let mut de = serde_json::Deserializer::from_str(text);
        let head = SequenceHead::read(&mut de, |f| {
            frames.push(f);
            Ok::<(), ()>(())
        })
        .map_err(|e| match e {
            StreamError::Format(e) => e.to_string(),
            StreamError::Frame(()) => "refused".into(),
        })?;
        de.end().map_err(|e| e.to_string())?;
        Ok((head, frames))
    }

    #[test]
    fn a_sequence_read_frame_by_frame_is_the_sequence_parsed_whole() {
        // Keys sorted, as many JSON writers do: the frames before the hand.
        let text = r#"{"camera": {"fx": 500, "fy": 500, "cx": 320, "cy": 240, "width": 640, "height": 480},
            "frames": [{"t": 0.0, "markers": [{"joint": "wrist", "x": 301.2, "y": 388.0, "score": 0.5}]},
                       {"t": 0.5, "image": "a.png"}],
            "glove": "simple", "hand": {"handedness": "left", "hand_length": 0.2},
            "mediapipe_mirrored": true}"#;
        let whole: Sequence = parse_json(text).unwrap();
        let (head, frames) = read_streamed(text).unwrap();
        assert_eq!(
            serde_json::to_value(&head.camera).unwrap(),
            serde_json::to_value(&whole.camera).unwrap()
        );
        assert_eq!(head.hand, whole.hand);
        assert_eq!(head.glove, whole.glove);
        assert!(head.mediapipe_mirrored && whole.mediapipe_mirrored);
        assert_eq!(
            serde_json::to_value(&frames).unwrap(),
            serde_json::to_value(&whole.frames).unwrap()
        );
        let (defaults, _) = read_streamed(GOOD).unwrap();
        let whole: Sequence = parse_json(GOOD).unwrap();
        assert_eq!(defaults.glove, whole.glove);
        assert!(!defaults.mediapipe_mirrored);
    }

    #[test]
    fn a_sequence_read_frame_by_frame_refuses_what_the_whole_parse_refuses() {
        let camera = r#""camera": {"fx": 500, "fy": 500, "cx": 320, "cy": 240, "width": 640, "height": 480}"#;
        let frames = r#""frames": [{"t": 0}]"#;
        for (text, expect) in [
            (
                format!("{{{camera}, {frames}, \"colour\": 1}}"),
                "unknown field `colour`",
            ),
            (format!("{{{frames}}}"), "missing field `camera`"),
            (format!("{{{camera}}}"), "missing field `frames`"),
            (
                format!("{{{camera}, {frames}, {frames}}}"),
                "duplicate field `frames`",
            ),
            (
                format!("{{{camera}, {camera}, {frames}}}"),
                "duplicate field `camera`",
            ),
            (format!("[{{{camera}}}, []]"), "expected a JSON object"),
            (
                format!("{{{camera}, \"frames\": [[0.5, []]]}}"),
                "expected a JSON object",
            ),
        ] {
            let streamed = read_streamed(&text).unwrap_err();
            assert!(streamed.contains(expect), "{text}: {streamed}");
            assert!(parse_json::<Sequence>(&text).is_err(), "{text}");
        }
        let refused = SequenceHead::read(&mut serde_json::Deserializer::from_str(GOOD), |f| {
            if f.t > 0.0 { Err(f.t) } else { Ok(()) }
        });
        assert!(matches!(refused, Err(StreamError::Frame(t)) if t == 0.033));
    }

    #[test]
    fn frames_checked_one_by_one_must_exist_and_move_forward_in_time() {
        let (head, frames) = read_streamed(GOOD).unwrap();
        let mut checker = FrameChecker::default();
        assert!(checker.finish().is_err(), "no frame yet");
        for f in &frames {
            checker.check(f, &head.camera).unwrap();
        }
        checker.finish().unwrap();
        let e = checker.check(&frames[0], &head.camera).unwrap_err();
        assert_eq!((e.frame, e.field.as_str()), (Some(2), "t"));
    }
}
