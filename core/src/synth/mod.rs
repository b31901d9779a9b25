//! Synthetic input (SPEC §8): a library of hand shapes, sequences that move
//! between them with known truth, and occlusion from the hand's geometry.
//!
//! [`generate`] turns a [`SynthConfig`] into a [`Sequence`] whose frames carry
//! the markers a detector would report and the truth behind them. It is
//! deterministic for a seed: each concern (hand proportions, trajectory,
//! shape tour, marker errors, timestamps) draws from its own ChaCha8 stream,
//! and every frame draws the same number of values, so a longer sequence
//! begins exactly like a shorter one with the same settings.

mod motion;
mod observe;
mod recording;

mod schedule;
pub mod shapes;

pub use crate::model::occlusion::{self, visible_points};
pub use motion::MotionSpeed;
pub use recording::{HandGiven, JointRecording, ProjectionOptions, project_recording};
pub use shapes::{SHAPE_NAMES, shape};

use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::camera::{Camera, CameraError};
use crate::descriptor::Params;
use crate::detect::Glove;
use crate::model::{
    DEFAULT_HAND_LENGTH, Finger, GeometryError, HandGeometry, Handedness, Joint, NUM_ANGLES,
    NUM_JOINTS, Pose, forward_kinematics,
};
use crate::sequence::{Frame, GloveName, GloveSpec, HandSpec, Sequence, Truth};
use motion::{Trajectory, TrajectorySpec, mirror_placement};
use observe::Observer;
use schedule::{Keys, Schedule};

/// Most frames one call generates (about 55 minutes at 30 fps).
pub const MAX_FRAMES: usize = 100_000;

/// Names of the camera presets of [`camera_preset`].
pub const CAMERA_PRESETS: &[&str] = &["vga", "hd720", "hd1080"];

/// A standard camera by name: `vga` (640×480, 525 px focal length, as
/// [`Camera::vga`]), `hd720` (1280×720) or `hd1080` (1920×1080), the HD
/// ones with the same horizontal field of view.
pub fn camera_preset(name: &str) -> Option<Camera> {
    match name {
        "vga" => Some(Camera::vga()),
        "hd720" => Some(Camera {
            fx: 1050.0,
            fy: 1050.0,
            cx: 639.5,
            cy: 359.5,
            width: 1280,
            height: 720,
            distortion: None,
        }),
        "hd1080" => Some(Camera {
            fx: 1575.0,
            fy: 1575.0,
            cx: 959.5,
            cy: 539.5,
            width: 1920,
            height: 1080,
            distortion: None,
        }),
        _ => None,
    }
}

/// Everything [`generate`] needs. Loadable from JSON; absent fields take their defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SynthConfig {
    /// Shapes to visit, in order and then over again ([`SHAPE_NAMES`]); empty
    /// means a random tour of the whole library. Default: empty.
    pub shapes: Vec<String>,
    /// Number of frames, 1 to [`MAX_FRAMES`]. Default 300.
    pub frames: usize,
    /// Frame rate, 1 to 10000 frames per second. Default 30.
    pub fps: f64,
    /// Seconds each key shape is held. Default 0.6.
    pub hold: f64,
    /// Seconds of each eased transition from one key shape to the next. Default 0.8.
    pub transition: f64,
    /// Random shift of each timestamp after the first, as a share of the
    /// frame interval, 0 to 0.45 (timestamps still increase). Default 0.
    pub timestamp_jitter: f64,
    /// The camera; see [`camera_preset`] for 1280×720. Default [`Camera::vga`].
    pub camera: Camera,
    /// Nearest and furthest depth of the hand's centre, metres. Default: a
    /// range in which the hand fills as much of the image as a default hand
    /// at 0.4–0.8 m does in VGA.
    pub depth_range: Option<[f64; 2]>,
    /// Which hand; a left hand's sequence is the mirror image of the right's. Default right.
    pub handedness: Handedness,
    /// Wrist to middle fingertip, metres, 0.05 to 0.4. Default 0.185.
    pub hand_length: f64,
    /// Relative spread of per-seed changes to bone lengths and palm points,
    /// 0 to 0.2 (0.05 is about the spread between adults of one hand length).
    /// With any jitter the sequence's `hand` carries the true geometry as
    /// `reference_joints`. Default 0.
    pub proportion_jitter: f64,
    /// Speed of the hand's travel and turns. Default normal.
    pub motion: MotionSpeed,
    /// Largest turn away from the starting view about each camera axis,
    /// degrees, 0 to 90. Default 60.
    pub max_rotation_deg: f64,
    /// Chance that the palm turns toward the camera and back within each few
    /// seconds of motion (a stretch of 5 s at normal speed), 0 to 1. Default 0.3.
    pub palm_turn_probability: f64,
    /// Standard deviation of the Gaussian marker noise per axis, pixels, 0 to 100. Default 0.
    pub noise_px: f64,
    /// Chance that a seen marker is missing, 0 to 1. Default 0.
    pub drop_probability: f64,
    /// Chance per frame of one spurious candidate: half of them a random
    /// label near the hand, half a second candidate 8–30 px from a seen
    /// point's true one, 0 to 1. Default 0.
    pub spurious_probability: f64,
    /// Hide markers behind fingers and palm ([`visible_points`]). Default off.
    pub occlusion: bool,
    /// `unique` markers name their point; `simple` ones only their finger
    /// (the wrist keeps its label). Default unique.
    pub glove: GloveName,
    /// The points that carry a marker (the glove's `markers`). Default: the
    /// glove's own — every point on the unique glove; the wrist and MCP,
    /// PIP and tip of each finger (thumb CMC, MCP, tip) on the simple one.
    /// A list other than the glove's own is written as an inline glove.
    pub markers: Option<Vec<Joint>>,
    /// Seed of every random choice. Default 0.
    pub seed: u64,
}

impl Default for SynthConfig {
    fn default() -> Self {
        SynthConfig {
            shapes: Vec::new(),
            frames: 300,
            fps: 30.0,
            hold: 0.6,
            transition: 0.8,
            timestamp_jitter: 0.0,
            camera: Camera::vga(),
            depth_range: None,
            handedness: Handedness::Right,
            hand_length: DEFAULT_HAND_LENGTH,
            proportion_jitter: 0.0,
            motion: MotionSpeed::Normal,
            max_rotation_deg: 60.0,
            palm_turn_probability: 0.3,
            noise_px: 0.0,
            drop_probability: 0.0,
            spurious_probability: 0.0,
            occlusion: false,
            glove: GloveName::Unique,
            markers: None,
            seed: 0,
        }
    }
}

/// Why a configuration cannot be generated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SynthError {
    #[error("unknown shape {name:?}; known shapes: {}", SHAPE_NAMES.join(", "))]
    UnknownShape { name: String },
    #[error("{field} {message}")]
    Invalid {
        field: &'static str,
        message: String,
    },
    #[error("camera: {0}")]
    Camera(#[from] CameraError),
    #[error("hand: {0}")]
    Hand(#[from] GeometryError),
}

/// The independent random streams of one seed.
#[derive(Copy, Clone)]
enum Stream {
    Proportions = 1,
    Trajectory = 2,
    Tour = 3,
    Markers = 4,
    Timestamps = 5,
}

fn stream(seed: u64, which: Stream) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(which as u64);
    rng
}

impl SynthConfig {
    /// Checks every value; the error names the field.
    pub fn validate(&self) -> Result<(), SynthError> {
        let invalid = |field, message: &str| {
            Err(SynthError::Invalid {
                field,
                message: message.to_string(),
            })
        };
        let within = |v: f64, lo: f64, hi: f64| v.is_finite() && (lo..=hi).contains(&v);
        if !(1..=MAX_FRAMES).contains(&self.frames) {
            return invalid(
                "frames",
                &format!("must be between 1 and {MAX_FRAMES}, got {}", self.frames),
            );
        }
        for (field, value, lo, hi) in [
            ("fps", self.fps, 1.0, 10_000.0),
            ("hold", self.hold, 0.0, 3600.0),
            ("transition", self.transition, 0.0, 3600.0),
            ("timestamp_jitter", self.timestamp_jitter, 0.0, 0.45),
            ("proportion_jitter", self.proportion_jitter, 0.0, 0.2),
            ("max_rotation_deg", self.max_rotation_deg, 0.0, 90.0),
            (
                "palm_turn_probability",
                self.palm_turn_probability,
                0.0,
                1.0,
            ),
            ("noise_px", self.noise_px, 0.0, 100.0),
            ("drop_probability", self.drop_probability, 0.0, 1.0),
            ("spurious_probability", self.spurious_probability, 0.0, 1.0),
        ] {
            if !within(value, lo, hi) {
                return invalid(
                    field,
                    &format!("must be between {lo} and {hi}, got {value}"),
                );
            }
        }
        if self.hold + self.transition < 0.01 {
            return invalid("hold", "plus transition must be at least 0.01 s");
        }
        if let Some([near, far]) = self.depth_range
            && !(within(near, 0.05, 100.0) && within(far, near, 100.0))
        {
            return invalid(
                "depth_range",
                &format!(
                    "must be [near, far] with 0.05 <= near <= far <= 100 m, got [{near}, {far}]"
                ),
            );
        }
        self.camera.validate()?;
        HandGeometry::from_hand_length(self.hand_length, self.handedness)?;
        for name in &self.shapes {
            if shape(name).is_none() {
                return Err(SynthError::UnknownShape { name: name.clone() });
            }
        }
        self.glove_definition()
            .validate()
            .map_err(|e| SynthError::Invalid {
                field: "markers",
                message: e.to_string(),
            })?;
        Ok(())
    }

    /// The glove the markers are made with: the named one, with
    /// [`Self::markers`] when given.
    pub fn glove_definition(&self) -> Glove {
        let mut glove = match self.glove {
            GloveName::Unique => Glove::unique(),
            GloveName::Simple => Glove::simple(),
        };
        if let Some(markers) = &self.markers {
            glove.markers.clone_from(markers);
        }
        glove
    }

    /// The sequence's `glove`: the name, or the definition when the markers
    /// differ from the named glove's.
    fn glove_spec(&self) -> GloveSpec {
        let glove = self.glove_definition();
        let named = GloveSpec::Named(self.glove);
        match Glove::from_spec(&named) {
            Ok(standard) if standard == glove => named,
            _ => GloveSpec::Inline(serde_json::to_value(&glove).unwrap_or_default()),
        }
    }
}

/// Parses a list of shape names separated by commas or spaces (as given on a
/// command line, e.g. `"open, fist,l"`); unknown names are an error.
pub fn parse_shape_list(text: &str) -> Result<Vec<String>, SynthError> {
    text.split(|c: char| c == ',' || c.is_whitespace())
        .filter(|name| !name.is_empty())
        .map(|name| match shape(name) {
            Some(_) => Ok(name.to_string()),
            None => Err(SynthError::UnknownShape {
                name: name.to_string(),
            }),
        })
        .collect()
}

/// Joint-type names of [`parse_marker_list`], palm outward.
pub const MARKER_TYPES: [&str; 4] = ["mcp", "pip", "dip", "tip"];

/// Parses which points of every finger carry a marker, as joint types
/// separated by commas or spaces (`"mcp,pip,dip,tip"`; for the thumb `mcp`
/// is its CMC, `pip` its MCP and `dip` its IP), into a glove's `markers`:
/// the wrist and those points of each finger.
pub fn parse_marker_list(text: &str) -> Result<Vec<Joint>, SynthError> {
    let mut types = [false; 4];
    for name in text
        .split(|c: char| c == ',' || c.is_whitespace())
        .filter(|n| !n.is_empty())
    {
        let k = MARKER_TYPES
            .iter()
            .position(|t| *t == name)
            .ok_or_else(|| SynthError::Invalid {
                field: "markers",
                message: format!("{name:?} is not one of {}", MARKER_TYPES.join(", ")),
            })?;
        types[k] = true;
    }
    if !types.iter().any(|t| *t) {
        return Err(SynthError::Invalid {
            field: "markers",
            message: "names no joint type".into(),
        });
    }
    let mut markers = vec![Joint::Wrist];
    for f in Finger::ALL {
        let joints = f.joints();
        markers.extend((0..4).filter(|k| types[*k]).map(|k| joints[k]));
    }
    Ok(markers)
}

/// A synthetic sequence: markers and truth on every frame.
pub fn generate(config: &SynthConfig) -> Result<Sequence, SynthError> {
    config.validate()?;
    let hand_spec = hand_spec(config, &mut stream(config.seed, Stream::Proportions))?;
    let hand = hand_spec.geometry()?;
    let times = timestamps(config, &mut stream(config.seed, Stream::Timestamps));
    let duration = times.last().copied().unwrap_or(0.0);
    let trajectory = Trajectory::new(
        &TrajectorySpec {
            camera: &config.camera,
            hand_length: hand.hand_length(),
            depth: config.depth_range,
            motion: config.motion,
            max_rotation: config.max_rotation_deg.to_radians(),
            palm_turn_probability: config.palm_turn_probability,
            duration,
        },
        &mut stream(config.seed, Stream::Trajectory),
    );
    let keys = if config.shapes.is_empty() {
        let library = SHAPE_NAMES.iter().filter_map(|n| shape(n)).collect();
        Keys::tour(library, stream(config.seed, Stream::Tour))
    } else {
        Keys::Cycle(config.shapes.iter().filter_map(|n| shape(n)).collect())
    };
    let mut schedule = Schedule {
        keys,
        hold: config.hold,
        transition: config.transition,
    };
    let observer = Observer {
        camera: &config.camera,
        noise_px: config.noise_px,
        drop_probability: config.drop_probability,
        spurious_probability: config.spurious_probability,
        glove: config.glove,
        marked: {
            let glove = config.glove_definition();
            std::array::from_fn(|j| glove.has_marker(Joint::ALL[j]))
        },
    };
    let mut marker_rng = stream(config.seed, Stream::Markers);
    let frames = times
        .iter()
        .map(|&t| {
            let (mut wrist, mut rotation) = trajectory.placement(t);
            if config.handedness == Handedness::Left {
                (wrist, rotation) = mirror_placement(wrist, &rotation);
            }
            let pose = Pose::new(
                wrist,
                UnitQuaternion::from_rotation_matrix(&rotation),
                schedule.angles(t),
            );
            let points = forward_kinematics(&hand, &pose);
            let unoccluded = if config.occlusion {
                visible_points(&hand, &points)
            } else {
                [true; NUM_JOINTS]
            };
            let observed = observer.observe(&points, &unoccluded, &mut marker_rng);
            let visible = Joint::ALL
                .into_iter()
                .filter(|j| observed.visible[j.index()])
                .collect();
            Frame {
                t,
                markers: Some(observed.markers),
                truth: Some(Truth {
                    joints: points.iter().map(|p| [p.x, p.y, p.z]).collect(),
                    params: Some(Params::from_pose(&pose)),
                    visible: Some(visible),
                }),
                ..Frame::default()
            }
        })
        .collect();
    Ok(Sequence {
        camera: config.camera.clone(),
        hand: hand_spec,
        glove: config.glove_spec(),
        mediapipe_mirrored: false,
        frames,
    })
}

/// Frame times: `i / fps`, each after the first shifted by up to the configured jitter.
fn timestamps(config: &SynthConfig, rng: &mut ChaCha8Rng) -> Vec<f64> {
    (0..config.frames)
        .map(|i| {
            let shift = rng.random_range(-1.0..=1.0) * config.timestamp_jitter;
            if i == 0 {
                0.0
            } else {
                (i as f64 + shift) / config.fps
            }
        })
        .collect()
}

/// The sequence's hand: the scaled default hand, or, with proportion
/// jitter, reference joints of a perturbed hand in its neutral pose (hand
/// frame, fingers straight) so that a tracker reading the file gets the
/// very geometry the truth was made with.
fn hand_spec(config: &SynthConfig, rng: &mut ChaCha8Rng) -> Result<HandSpec, SynthError> {
    let length = config.hand_length;
    let plain = HandSpec {
        handedness: config.handedness,
        hand_length: Some(length),
        ..HandSpec::default()
    };
    if config.proportion_jitter == 0.0 {
        return Ok(plain);
    }
    let sigma = config.proportion_jitter;
    let mut factor =
        || 1.0 + (sigma * rng.sample::<f64, _>(StandardNormal)).clamp(-3.0 * sigma, 3.0 * sigma);
    let base = HandGeometry::from_hand_length(length, Handedness::Right)?;
    let neutral = forward_kinematics(
        &base,
        &Pose::new(
            Vector3::zeros(),
            UnitQuaternion::identity(),
            [0.0; NUM_ANGLES],
        ),
    );
    let (palm_length, palm_width) = (factor(), factor());
    let mut points = neutral;
    for f in Finger::ALL {
        let j = f.joints().map(Joint::index);
        let shift = Vector3::new(factor() - 1.0, factor() - 1.0, factor() - 1.0) * 0.1 * length;
        let mut palm = neutral[j[0]];
        palm.x *= palm_length;
        palm.z *= palm_width;
        // The middle MCP stays on the hand's x axis and the index and little
        // MCPs at one height, so the hand frame derived from these points is
        // the frame they are written in.
        palm += match f {
            Finger::Middle => Vector3::zeros(),
            Finger::Index | Finger::Little => Vector3::new(shift.x, 0.0, shift.z),
            Finger::Thumb | Finger::Ring => shift,
        };
        points[j[0]] = palm;
        for k in 0..3 {
            let bone = neutral[j[k + 1]] - neutral[j[k]];
            points[j[k + 1]] = points[j[k]] + bone * factor();
        }
    }
    // A left hand's reference joints are those of the mirrored hand.
    let mirror = if config.handedness == Handedness::Left {
        -1.0
    } else {
        1.0
    };
    let reference = points.iter().map(|p| [mirror * p.x, p.y, p.z]).collect();
    Ok(HandSpec {
        handedness: config.handedness,
        reference_joints: Some(reference),
        ..HandSpec::default()
    })
}

#[cfg(test)]
mod tests;
