//! The descriptor in the layouts other software reads (INTERFACES §5):
//! WebXR and OpenXR hand joints, MediaPipe landmarks, and for recordings
//! BVH and CSV. Every per-frame layout keeps `frame`, `t`, `status` and
//! `handedness` and names itself in `layout`.
//!
//! XR positions and orientations are in the camera's XR frame: the camera
//! frame with y and z negated (x right, y up, z toward the viewer), as an
//! XR app that holds the camera's pose expects. XR joint axes are the
//! specifications': −Z along the bone toward the tip, +Y out of the back of
//! the hand (−Y out of the palm).

use std::fmt::Write as _;

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::Camera;
use crate::descriptor::{Descriptor, Status};
use crate::model::kinematics::frame_from;
use crate::model::occlusion::{joint_radius, palm_half_thickness};
use crate::model::{
    ANGLE_NAMES, Finger, HandGeometry, Handedness, Joint, Kinematics, NUM_JOINTS, Pose,
};

/// How a descriptor is written out.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Layout {
    /// Our descriptor (INTERFACES §2).
    #[default]
    Native,
    /// The 25 joints of WebXR Hand Input.
    Webxr,
    /// The 26 joints of OpenXR's `XR_EXT_hand_tracking`.
    Openxr,
    /// MediaPipe Hand Landmarker's result.
    Mediapipe,
    /// A whole recording as Biovision hierarchy motion.
    Bvh,
    /// A whole recording, one row per frame.
    Csv,
}

impl Layout {
    /// Every layout, in the contract's order.
    pub const ALL: [Layout; 6] = [
        Layout::Native,
        Layout::Webxr,
        Layout::Openxr,
        Layout::Mediapipe,
        Layout::Bvh,
        Layout::Csv,
    ];

    /// The contract's name.
    pub fn name(self) -> &'static str {
        ["native", "webxr", "openxr", "mediapipe", "bvh", "csv"][self as usize]
    }

    /// Parses a contract name.
    pub fn from_name(name: &str) -> Option<Layout> {
        Layout::ALL.into_iter().find(|l| l.name() == name)
    }

    /// Whether the layout describes a whole recording rather than one frame.
    pub fn is_recording(self) -> bool {
        matches!(self, Layout::Bvh | Layout::Csv)
    }

    /// The media type of a recording written in this layout.
    pub fn media_type(self) -> &'static str {
        match self {
            Layout::Bvh => "application/x-bvh",
            Layout::Csv => "text/csv; charset=utf-8",
            _ => "application/jsonl",
        }
    }
}

/// Where a WebXR or OpenXR finger metacarpal joint (the base of the
/// metacarpal bone, which our model does not have) lies between the wrist
/// and the finger's MCP: the carpometacarpal joints sit about this far along.
pub const METACARPAL_BASE: f64 = 0.3;

/// Camera frame to XR frame (and back): y and z negated.
const XR: Matrix3<f64> = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);

/// The thumb's and fingers' XR names, in the contract's order.
const WEBXR_CHAINS: [&str; 5] = [
    "thumb",
    "index-finger",
    "middle-finger",
    "ring-finger",
    "pinky-finger",
];
const OPENXR_CHAINS: [&str; 5] = ["thumb", "index", "middle", "ring", "little"];
const WEBXR_SEGMENTS: [&str; 5] = [
    "metacarpal",
    "phalanx-proximal",
    "phalanx-intermediate",
    "phalanx-distal",
    "tip",
];
const OPENXR_SEGMENTS: [&str; 5] = ["metacarpal", "proximal", "intermediate", "distal", "tip"];

/// What an XR joint stands on in our model.
#[derive(Copy, Clone, Debug, PartialEq)]
enum XrSource {
    /// One of our 21 points.
    Point(usize),
    /// The base of a finger's metacarpal (index to little).
    Metacarpal(usize),
    /// OpenXR's palm: the middle of the middle finger's metacarpal.
    Palm,
}

/// The XR joints in OpenXR's order (palm first; WebXR has no palm).
fn xr_sources() -> [(XrSource, usize, usize); 26] {
    // (source, chain, segment); chain 5 stands for palm and wrist.
    let mut out = [(XrSource::Palm, 5, 0); 26];
    out[1] = (XrSource::Point(0), 5, 1);
    let mut k = 2;
    for c in 0..5 {
        let base = 1 + 4 * c;
        if c > 0 {
            out[k] = (XrSource::Metacarpal(c), c, 0);
            k += 1;
        }
        for seg in 0..4 {
            // The thumb's CMC is its metacarpal joint and it has no
            // intermediate phalanx; a finger's MCP is its proximal joint.
            let named = if c == 0 { [0, 1, 3, 4][seg] } else { seg + 1 };
            out[k] = (XrSource::Point(base + seg), c, named);
            k += 1;
        }
    }
    out
}

/// One XR joint, camera frame, before it is written in a layout.
struct XrJoint {
    source: XrSource,
    chain: usize,
    segment: usize,
    position: Vector3<f64>,
    /// Our joint frame (x along the bone, y out of the back), camera frame.
    frame: Rotation3<f64>,
    radius: f64,
    linear: Vector3<f64>,
    angular: Vector3<f64>,
    position_tracked: bool,
    orientation_tracked: bool,
}

impl XrJoint {
    fn xr_position(&self) -> [f64; 3] {
        (XR * self.position).into()
    }

    /// The joint's pose in the XR frame with the XR axes: X = our z,
    /// Y = our y (back), Z = −(our x) (toward the wrist).
    fn xr_rotation(&self) -> Rotation3<f64> {
        let m = self.frame.matrix();
        let axes = Matrix3::from_columns(&[
            m.column(2).into_owned(),
            m.column(1).into_owned(),
            -m.column(0),
        ]);
        Rotation3::from_matrix_unchecked(XR * axes)
    }

    fn xr_orientation(&self) -> [f64; 4] {
        let q = UnitQuaternion::from_rotation_matrix(&self.xr_rotation());
        [q.i, q.j, q.k, q.w]
    }

    fn openxr_name(&self) -> String {
        match self.chain {
            5 => ["palm", "wrist"][self.segment].to_string(),
            c => format!("{}_{}", OPENXR_CHAINS[c], OPENXR_SEGMENTS[self.segment]),
        }
    }

    fn webxr_name(&self) -> String {
        match self.chain {
            5 => "wrist".to_string(),
            c => format!("{}-{}", WEBXR_CHAINS[c], WEBXR_SEGMENTS[self.segment]),
        }
    }
}

/// A descriptor's frame rotations, camera frame.
fn rotations(d: &Descriptor) -> [Rotation3<f64>; NUM_JOINTS] {
    d.orientations.map(|[w, x, y, z]| {
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)).to_rotation_matrix()
    })
}

/// Wrist to middle fingertip of the posed hand, metres.
fn hand_length(points: &[Vector3<f64>; NUM_JOINTS]) -> f64 {
    let m = Finger::Middle.joints().map(Joint::index);
    (points[m[0]] - points[0]).norm()
        + (1..4)
            .map(|k| (points[m[k]] - points[m[k - 1]]).norm())
            .sum::<f64>()
}

/// The 26 XR joints of a descriptor, camera frame.
fn xr_joints(d: &Descriptor) -> Vec<XrJoint> {
    let points = d.joints.map(Vector3::from);
    let frames = rotations(d);
    let length = hand_length(&points);
    let linear = d.velocities.linear.map(Vector3::from);
    let angular = d.velocities.angular.map(Vector3::from);
    let valid = d.status != Status::Lost;
    let tracked = |j: usize| d.status == Status::Tracking && d.used.contains(&Joint::ALL[j]);
    let wrist_back = frames[0].matrix().column(1).into_owned();
    // A point carried rigidly by the palm, as the wrist moves.
    let on_palm = |position: Vector3<f64>, along: Vector3<f64>, mcp: usize| {
        let frame = frame_from(&along, &wrist_back);
        let seen = tracked(0) && tracked(mcp);
        (
            position,
            frame,
            linear[0] + angular[0].cross(&(position - points[0])),
            angular[0],
            seen,
            seen,
        )
    };
    xr_sources()
        .into_iter()
        .map(|(source, chain, segment)| {
            let (position, frame, v, w, position_tracked, orientation_tracked) = match source {
                XrSource::Point(j) => {
                    // A frame is seen when both ends of its bone are.
                    let other = match j {
                        0 => Finger::Middle.joints()[0].index(),
                        j if j % 4 == 0 => j - 1,
                        j => j + 1,
                    };
                    let (seen, ends) = (tracked(j), tracked(j) && tracked(other));
                    (points[j], frames[j], linear[j], angular[j], seen, ends)
                }
                XrSource::Metacarpal(_) | XrSource::Palm => {
                    let c = match source {
                        XrSource::Metacarpal(c) => c,
                        _ => Finger::Middle.index(),
                    };
                    let mcp = 1 + 4 * c;
                    let base = points[0] + (points[mcp] - points[0]) * METACARPAL_BASE;
                    let position = match source {
                        XrSource::Palm => (base + points[mcp]) / 2.0,
                        _ => base,
                    };
                    on_palm(position, points[mcp] - base, mcp)
                }
            };
            let radius = match source {
                XrSource::Point(j) => joint_radius(j, length),
                _ => palm_half_thickness(length),
            };
            XrJoint {
                source,
                chain,
                segment,
                position,
                frame,
                radius,
                linear: v,
                angular: w,
                position_tracked: valid && position_tracked,
                orientation_tracked: valid && orientation_tracked,
            }
        })
        .collect()
}

/// A WebXR joint (`XRJointPose` with its joint name).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WebXrJoint {
    pub name: String,
    /// Metres, camera XR frame.
    pub position: [f64; 3],
    /// `[x, y, z, w]`.
    pub orientation: [f64; 4],
    /// The joint's pose as a 4×4 matrix, column-major (`XRRigidTransform.matrix`).
    pub matrix: [f64; 16],
    /// Distance from the joint to the skin, metres.
    pub radius: f64,
}

/// An OpenXR joint (`XrHandJointLocationEXT` and `XrHandJointVelocityEXT`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OpenXrJoint {
    pub name: String,
    pub position: [f64; 3],
    /// `[x, y, z, w]`.
    pub orientation: [f64; 4],
    pub radius: f64,
    pub position_valid: bool,
    pub orientation_valid: bool,
    /// The point's marker took part in a `tracking` fit (else it is inferred).
    pub position_tracked: bool,
    /// Both ends of the joint's bone are tracked.
    pub orientation_tracked: bool,
    /// m/s, camera XR frame, from the tracker's motion state.
    pub linear_velocity: [f64; 3],
    /// rad/s, camera XR frame.
    pub angular_velocity: [f64; 3],
}

/// A MediaPipe `NormalizedLandmark`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NormalizedLandmark {
    /// Pixels over the image width.
    pub x: f64,
    /// Pixels over the image height.
    pub y: f64,
    /// Depth relative to the wrist, smaller nearer the camera, on the scale of `x`.
    pub z: f64,
    /// Our confidence in the point, 0 to 1.
    pub visibility: f64,
}

/// A MediaPipe `Landmark` (world landmark), metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Landmark {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// A MediaPipe `Category`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Category {
    pub category_name: String,
    pub score: f64,
    pub index: u32,
    pub display_name: String,
}

/// One frame in an XR layout.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct XrHand<J> {
    pub frame: u64,
    pub t: f64,
    pub status: Status,
    pub handedness: Handedness,
    pub layout: Layout,
    pub joints: Vec<J>,
}

/// One frame in the MediaPipe layout. `handedness` is MediaPipe's list of
/// categories, naming the hand's true side.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MediaPipeHand {
    pub frame: u64,
    pub t: f64,
    pub status: Status,
    pub handedness: Vec<Category>,
    pub layout: Layout,
    pub landmarks: Vec<NormalizedLandmark>,
    pub world_landmarks: Vec<Landmark>,
}

/// A descriptor written in a per-frame layout.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Shaped<'a> {
    Native(&'a Descriptor),
    Webxr(XrHand<WebXrJoint>),
    Openxr(XrHand<OpenXrJoint>),
    Mediapipe(MediaPipeHand),
}

/// `d` in `layout` (a recording layout gives the native descriptor: see
/// [`write_recording`]).
pub fn shape<'a>(d: &'a Descriptor, layout: Layout, camera: &Camera) -> Shaped<'a> {
    match layout {
        Layout::Webxr => Shaped::Webxr(webxr(d)),
        Layout::Openxr => Shaped::Openxr(openxr(d)),
        Layout::Mediapipe => Shaped::Mediapipe(mediapipe(d, camera)),
        Layout::Native | Layout::Bvh | Layout::Csv => Shaped::Native(d),
    }
}

fn xr_hand<J>(d: &Descriptor, layout: Layout, joints: Vec<J>) -> XrHand<J> {
    XrHand {
        frame: d.frame,
        t: d.t,
        status: d.status,
        handedness: d.handedness,
        layout,
        joints,
    }
}

/// The WebXR layout of a descriptor.
pub fn webxr(d: &Descriptor) -> XrHand<WebXrJoint> {
    let joints = xr_joints(d)
        .into_iter()
        .filter(|j| j.source != XrSource::Palm)
        .map(|j| {
            let r = j.xr_rotation();
            let p = j.xr_position();
            let mut matrix = [0.0; 16];
            for col in 0..3 {
                for row in 0..3 {
                    matrix[4 * col + row] = r[(row, col)];
                }
            }
            matrix[12..15].copy_from_slice(&p);
            matrix[15] = 1.0;
            WebXrJoint {
                name: j.webxr_name(),
                position: p,
                orientation: j.xr_orientation(),
                matrix,
                radius: j.radius,
            }
        })
        .collect();
    xr_hand(d, Layout::Webxr, joints)
}

/// The OpenXR layout of a descriptor.
pub fn openxr(d: &Descriptor) -> XrHand<OpenXrJoint> {
    let valid = d.status != Status::Lost;
    let joints = xr_joints(d)
        .into_iter()
        .map(|j| OpenXrJoint {
            name: j.openxr_name(),
            position: j.xr_position(),
            orientation: j.xr_orientation(),
            radius: j.radius,
            position_valid: valid,
            orientation_valid: valid,
            position_tracked: j.position_tracked,
            orientation_tracked: j.orientation_tracked,
            linear_velocity: (XR * j.linear).into(),
            angular_velocity: (XR * j.angular).into(),
        })
        .collect();
    xr_hand(d, Layout::Openxr, joints)
}

/// MediaPipe's name of a hand.
fn mediapipe_side(handedness: Handedness) -> &'static str {
    match handedness {
        Handedness::Right => "Right",
        Handedness::Left => "Left",
    }
}

/// The MediaPipe layout of a descriptor: landmarks normalised to `camera`'s
/// image, world landmarks about the points' centroid (camera axes).
pub fn mediapipe(d: &Descriptor, camera: &Camera) -> MediaPipeHand {
    let (w, h) = (f64::from(camera.width), f64::from(camera.height));
    let wrist_depth = d.joints[0][2].max(1e-6);
    // A depth step at the wrist's distance, in units of the image width.
    let depth_scale = camera.fx / (wrist_depth * w);
    let landmarks = (0..NUM_JOINTS)
        .map(|j| NormalizedLandmark {
            x: d.projected[j][0] / w,
            y: d.projected[j][1] / h,
            z: (d.joints[j][2] - d.joints[0][2]) * depth_scale,
            visibility: d.quality.confidence[j],
        })
        .collect();
    let centre = d
        .joints
        .iter()
        .map(|p| Vector3::from(*p))
        .sum::<Vector3<f64>>()
        / 21.0;
    let world_landmarks = d
        .joints
        .iter()
        .map(|p| {
            let q = Vector3::from(*p) - centre;
            Landmark {
                x: q.x,
                y: q.y,
                z: q.z,
            }
        })
        .collect();
    let side = mediapipe_side(d.handedness);
    MediaPipeHand {
        frame: d.frame,
        t: d.t,
        status: d.status,
        handedness: vec![Category {
            category_name: side.to_string(),
            score: 1.0,
            index: (d.handedness == Handedness::Left).into(),
            display_name: side.to_string(),
        }],
        layout: Layout::Mediapipe,
        landmarks,
        world_landmarks,
    }
}

/// The BVH skeleton's parent of each point (the wrist is the root).
fn parent(j: usize) -> usize {
    if (j - 1) % 4 == 0 { 0 } else { j - 1 }
}

/// Writes a recording frame by frame in one layout, so a long one never
/// has to be held whole: [`RecordingWriter::header`] first, then
/// [`RecordingWriter::frame`] per descriptor.
pub struct RecordingWriter {
    layout: Layout,
    camera: Camera,
    /// BVH: the flat hand's points and frames, the rest pose.
    rest: Option<(Kinematics, [Rotation3<f64>; NUM_JOINTS])>,
    frames: usize,
    frame_time: f64,
}

impl RecordingWriter {
    /// A writer for `frames` descriptors at timestamps `times` (for the BVH
    /// frame time) of a recording by `camera` of `hand` (as the tracker
    /// ended with it).
    pub fn new(
        layout: Layout,
        camera: &Camera,
        hand: &HandGeometry,
        times: &[f64],
    ) -> RecordingWriter {
        let rest = (layout == Layout::Bvh).then(|| {
            let mut rest = Kinematics::default();
            let flat = Pose::new(
                Vector3::zeros(),
                UnitQuaternion::identity(),
                [0.0; crate::model::NUM_ANGLES],
            );
            rest.update(hand, &flat);
            let frames = rest.joint_rotations();
            (rest, frames)
        });
        RecordingWriter {
            layout,
            camera: camera.clone(),
            rest,
            frames: times.len(),
            frame_time: frame_time(times),
        }
    }

    /// What comes before the first frame: the BVH hierarchy and motion
    /// header, the CSV header row; nothing for JSON Lines.
    pub fn header(&self) -> String {
        match (&self.rest, self.layout) {
            (Some((rest, _)), _) => self.bvh_header(rest),
            (None, Layout::Csv) => csv_header() + "\n",
            _ => String::new(),
        }
    }

    /// Appends one frame to `out`.
    pub fn frame(&self, d: &Descriptor, out: &mut String) {
        match (&self.rest, self.layout) {
            (Some((_, rest_frames)), _) => bvh_frame(rest_frames, d, out),
            (None, Layout::Csv) => csv_row(d, out),
            _ => {
                // Our own types always serialise.
                let line = serde_json::to_string(&shape(d, self.layout, &self.camera));
                out.push_str(&line.unwrap_or_default());
                out.push('\n');
            }
        }
    }

    fn bvh_header(&self, rest: &Kinematics) -> String {
        let offset = |j: usize, from: usize| {
            let o = rest.points[j] - rest.points[from];
            format!("{:.6} {:.6} {:.6}", o.x, o.y, o.z)
        };
        let mut out =
            String::from("HIERARCHY\nROOT wrist\n{\n  OFFSET 0.000000 0.000000 0.000000\n");
        out.push_str("  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n");
        for f in Finger::ALL {
            let chain = f.joints().map(Joint::index);
            let mut depth = 1;
            for &j in &chain[..3] {
                let pad = "  ".repeat(depth);
                let _ = writeln!(out, "{pad}JOINT {}", Joint::ALL[j].name());
                let _ = writeln!(out, "{pad}{{");
                let _ = writeln!(out, "{pad}  OFFSET {}", offset(j, parent(j)));
                let _ = writeln!(out, "{pad}  CHANNELS 3 Zrotation Yrotation Xrotation");
                depth += 1;
            }
            let pad = "  ".repeat(depth);
            let _ = writeln!(out, "{pad}End Site");
            let _ = writeln!(out, "{pad}{{");
            let _ = writeln!(out, "{pad}  OFFSET {}", offset(chain[3], chain[2]));
            let _ = writeln!(out, "{pad}}}");
            for d in (1..depth).rev() {
                let _ = writeln!(out, "{}}}", "  ".repeat(d));
            }
        }
        out.push_str("}\nMOTION\n");
        let _ = writeln!(out, "Frames: {}", self.frames);
        let _ = writeln!(out, "Frame Time: {:.6}", self.frame_time);
        out
    }
}

/// One BVH motion line: the wrist's position and each joint's rotation
/// from the flat hand relative to its parent, XR frame.
fn bvh_frame(rest_frames: &[Rotation3<f64>; NUM_JOINTS], d: &Descriptor, out: &mut String) {
    let now = rotations(d);
    let turned: [Rotation3<f64>; NUM_JOINTS] = std::array::from_fn(|j| {
        Rotation3::from_matrix_unchecked(XR * now[j].matrix() * rest_frames[j].matrix().transpose())
    });
    let p = XR * Vector3::from(d.joints[0]);
    let _ = write!(out, "{:.6} {:.6} {:.6}", p.x, p.y, p.z);
    let mut put = |r: &Rotation3<f64>| {
        let (x, y, z) = r.euler_angles();
        let _ = write!(
            out,
            " {:.4} {:.4} {:.4}",
            z.to_degrees(),
            y.to_degrees(),
            x.to_degrees()
        );
    };
    put(&turned[0]);
    for f in Finger::ALL {
        for j in f.joints().map(Joint::index).into_iter().take(3) {
            put(&(turned[parent(j)].inverse() * turned[j]));
        }
    }
    out.push('\n');
}

/// A recording's descriptors in `layout`: JSON Lines (one descriptor a
/// line), or one BVH or CSV document (see [`RecordingWriter`]). `camera` and
/// `hand` are the recording's (the hand as the tracker ended with it).
pub fn write_recording(
    descriptors: &[Descriptor],
    layout: Layout,
    camera: &Camera,
    hand: &HandGeometry,
) -> Vec<u8> {
    let times: Vec<f64> = descriptors.iter().map(|d| d.t).collect();
    let writer = RecordingWriter::new(layout, camera, hand, &times);
    let mut out = writer.header();
    for d in descriptors {
        writer.frame(d, &mut out);
    }
    out.into_bytes()
}

/// The median step between timestamps (1/30 s for fewer than two).
fn frame_time(times: &[f64]) -> f64 {
    let mut steps: Vec<f64> = times
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|s| *s > 0.0)
        .collect();
    if steps.is_empty() {
        return 1.0 / 30.0;
    }
    steps.sort_by(f64::total_cmp);
    steps[steps.len() / 2]
}

/// The CSV header: `frame,t,status,handedness`, each point's camera-frame
/// position (`wrist_x`, `wrist_y`, `wrist_z`, …, metres), the pose
/// (`position_x`…, `orientation_w`, `_x`, `_y`, `_z`), the 20 angles by
/// name (radians) and `rms_px`.
pub fn csv_header() -> String {
    let mut columns: Vec<String> = ["frame", "t", "status", "handedness"]
        .map(String::from)
        .to_vec();
    for joint in Joint::ALL {
        for axis in ["x", "y", "z"] {
            columns.push(format!("{}_{axis}", joint.name()));
        }
    }
    for axis in ["x", "y", "z"] {
        columns.push(format!("position_{axis}"));
    }
    for axis in ["w", "x", "y", "z"] {
        columns.push(format!("orientation_{axis}"));
    }
    columns.extend(ANGLE_NAMES.iter().map(|n| n.to_string()));
    columns.push("rms_px".into());
    columns.join(",")
}

/// One CSV row.
fn csv_row(d: &Descriptor, out: &mut String) {
    let _ = write!(
        out,
        "{},{},{},{}",
        d.frame,
        d.t,
        d.status.name(),
        d.handedness.name()
    );
    let numbers = d
        .joints
        .iter()
        .flatten()
        .chain(&d.params.position)
        .chain(&d.params.orientation)
        .chain(&d.params.angles)
        .chain(std::iter::once(&d.quality.rms_px));
    for x in numbers {
        let _ = write!(out, ",{x}");
    }
    out.push('\n');
}

#[cfg(test)]
mod tests;
