//! Sequences from recorded 3D joints (motion capture, annotated data sets):
//! each frame's joints projected through the recording's camera, hidden
//! where the hand hides them, with the joints themselves as truth. This is
//! how real hands enter the evaluation (`glovetrack project-joints`).

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::SynthError;
use super::observe::Observer;
use crate::camera::Camera;
use crate::json::from_object;
use crate::model::{HandGeometry, Handedness, Joint, NUM_JOINTS, visible_points};
use crate::sequence::{Frame, GloveName, GloveSpec, HandSpec, Sequence, Truth};

/// A recording of the 21 joints (INTERFACES order), camera frame, metres.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointRecording {
    #[serde(deserialize_with = "from_object")]
    pub camera: Camera,
    #[serde(default)]
    pub handedness: Handedness,
    /// Frames per second of the recording.
    pub fps: f64,
    /// Each frame's 21 points.
    pub frames: Vec<Vec<[f64; 3]>>,
}

/// What the tracker is told of the user's hand.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HandGiven {
    /// That frame's joints as `reference_joints`.
    Reference(usize),
    /// Only the hand length measured in that frame (wrist to middle MCP,
    /// plus the middle finger's bones).
    Length(usize),
}

/// How to turn a [`JointRecording`] into a sequence.
#[derive(Clone, Debug, PartialEq)]
pub struct ProjectionOptions {
    /// Hide points behind the hand's fingers and palm. Default on.
    pub occlusion: bool,
    /// Gaussian marker noise per axis, pixels. Default 0.
    pub noise_px: f64,
    /// What the sequence says of the hand. Default: frame 0 as reference.
    pub hand: HandGiven,
    /// Seed of the noise. Default 0.
    pub seed: u64,
}

impl Default for ProjectionOptions {
    fn default() -> Self {
        ProjectionOptions {
            occlusion: true,
            noise_px: 0.0,
            hand: HandGiven::Reference(0),
            seed: 0,
        }
    }
}

/// The sequence a detector would report for `recording`: labelled markers
/// at the projections of the visible joints, the joints as truth.
pub fn project_recording(
    recording: &JointRecording,
    options: &ProjectionOptions,
) -> Result<Sequence, SynthError> {
    let invalid = |field, message: String| SynthError::Invalid { field, message };
    recording.camera.validate()?;
    if !(recording.fps.is_finite() && (1.0..=10_000.0).contains(&recording.fps)) {
        return Err(invalid(
            "fps",
            format!("must be between 1 and 10000, got {}", recording.fps),
        ));
    }
    if !(options.noise_px.is_finite() && (0.0..=100.0).contains(&options.noise_px)) {
        return Err(invalid(
            "noise_px",
            format!("must be between 0 and 100, got {}", options.noise_px),
        ));
    }
    if recording.frames.is_empty() {
        return Err(invalid("frames", "must hold at least one frame".into()));
    }
    for (i, f) in recording.frames.iter().enumerate() {
        if f.len() != NUM_JOINTS || f.iter().flatten().any(|c| !c.is_finite()) {
            return Err(invalid(
                "frames",
                format!("frame {i} must hold 21 finite points"),
            ));
        }
    }
    let given = match options.hand {
        HandGiven::Reference(i) | HandGiven::Length(i) => i,
    };
    let reference = recording.frames.get(given).ok_or_else(|| {
        invalid(
            "hand",
            format!(
                "frame {given} is past the recording's {} frames",
                recording.frames.len()
            ),
        )
    })?;
    // The occluders' sizes come from the given frame's hand.
    let hand = HandGeometry::from_reference_joints(reference, recording.handedness)?;
    let hand_spec = match options.hand {
        HandGiven::Reference(_) => HandSpec {
            handedness: recording.handedness,
            reference_joints: Some(reference.clone()),
            ..HandSpec::default()
        },
        HandGiven::Length(_) => HandSpec {
            handedness: recording.handedness,
            hand_length: Some(hand.hand_length()),
            ..HandSpec::default()
        },
    };
    let observer = Observer {
        camera: &recording.camera,
        noise_px: options.noise_px,
        drop_probability: 0.0,
        spurious_probability: 0.0,
        glove: GloveName::Unique,
        marked: [true; NUM_JOINTS],
    };
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let frames = recording
        .frames
        .iter()
        .enumerate()
        .map(|(i, joints)| {
            let points: [Vector3<f64>; NUM_JOINTS] =
                std::array::from_fn(|j| Vector3::from(joints[j]));
            let unoccluded = if options.occlusion {
                visible_points(&hand, &points)
            } else {
                [true; NUM_JOINTS]
            };
            let observed = observer.observe(&points, &unoccluded, &mut rng);
            Frame {
                t: i as f64 / recording.fps,
                markers: Some(observed.markers),
                truth: Some(Truth {
                    joints: joints.clone(),
                    params: None,
                    visible: Some(
                        Joint::ALL
                            .into_iter()
                            .filter(|j| observed.visible[j.index()])
                            .collect(),
                    ),
                }),
                ..Frame::default()
            }
        })
        .collect();
    Ok(Sequence {
        camera: recording.camera.clone(),
        hand: hand_spec,
        glove: GloveSpec::Named(GloveName::Unique),
        mediapipe_mirrored: false,
        frames,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Pose, forward_kinematics};
    use nalgebra::UnitQuaternion;

    fn recording(frames: usize) -> JointRecording {
        let hand = HandGeometry::from_hand_length(0.18, Handedness::Left).unwrap();
        let frames = (0..frames)
            .map(|i| {
                let mut angles = [0.2; 20];
                angles[6] = 0.1 * i as f64;
                let pose = Pose::new(
                    Vector3::new(0.0, 0.0, 0.5),
                    UnitQuaternion::from_euler_angles(0.3, 0.2, 0.1 * i as f64),
                    angles,
                );
                forward_kinematics(&hand, &pose)
                    .iter()
                    .map(|p| [p.x, p.y, p.z])
                    .collect()
            })
            .collect();
        JointRecording {
            camera: Camera::vga(),
            handedness: Handedness::Left,
            fps: 30.0,
            frames,
        }
    }

    #[test]
    fn a_recording_becomes_labelled_projections_with_its_joints_as_truth() {
        let rec = recording(3);
        let options = ProjectionOptions {
            occlusion: false,
            hand: HandGiven::Reference(1),
            ..ProjectionOptions::default()
        };
        let seq = project_recording(&rec, &options).unwrap();
        assert_eq!(seq.frames.len(), 3);
        assert_eq!(seq.hand.reference_joints.as_ref(), Some(&rec.frames[1]));
        let f = &seq.frames[2];
        assert!((f.t - 2.0 / 30.0).abs() < 1e-12);
        let markers = f.markers.as_ref().unwrap();
        assert_eq!(markers.len(), NUM_JOINTS);
        let tip = Joint::IndexTip.index();
        let m = markers
            .iter()
            .find(|m| m.joint == Some(Joint::IndexTip))
            .unwrap();
        let uv = rec.camera.project(&Vector3::from(rec.frames[2][tip]));
        assert!((m.x - uv.x).abs() < 1e-9 && (m.y - uv.y).abs() < 1e-9);
        assert_eq!(f.truth.as_ref().unwrap().joints, rec.frames[2]);
    }

    #[test]
    fn occlusion_hides_points_and_a_length_only_hand_keeps_the_measured_length() {
        let rec = recording(2);
        let seq = project_recording(
            &rec,
            &ProjectionOptions {
                hand: HandGiven::Length(0),
                ..ProjectionOptions::default()
            },
        )
        .unwrap();
        let length = seq.hand.hand_length.unwrap();
        assert!((length - 0.18).abs() < 1e-9, "{length}");
        assert!(seq.hand.reference_joints.is_none());
        let all = project_recording(
            &rec,
            &ProjectionOptions {
                occlusion: false,
                ..ProjectionOptions::default()
            },
        )
        .unwrap();
        let count = |s: &Sequence| s.frames[0].markers.as_ref().unwrap().len();
        assert!(count(&seq) <= count(&all));
    }

    #[test]
    fn a_frame_of_twenty_points_a_missing_reference_frame_or_nan_noise_is_refused() {
        let mut rec = recording(2);
        let err = project_recording(
            &rec,
            &ProjectionOptions {
                hand: HandGiven::Reference(5),
                ..ProjectionOptions::default()
            },
        )
        .unwrap_err();
        assert!(err.to_string().contains("frame 5"), "{err}");
        let noisy = ProjectionOptions {
            noise_px: f64::NAN,
            ..ProjectionOptions::default()
        };
        let err = project_recording(&rec, &noisy).unwrap_err();
        assert!(err.to_string().contains("noise_px"), "{err}");
        rec.frames[1].pop();
        let err = project_recording(&rec, &ProjectionOptions::default()).unwrap_err();
        assert!(err.to_string().contains("frame 1"), "{err}");
    }
}
