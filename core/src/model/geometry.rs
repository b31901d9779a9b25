//! Per-user hand geometry (SPEC §3.3, §3.4): palm points, chain rest frames,
//! bone lengths and range limits, from the default adult hand, a hand length,
//! named dimensions or 21 measured reference joints.

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use super::joints::{Finger, Handedness, Joint, NUM_ANGLES, NUM_JOINTS};

/// Wrist to middle fingertip of the default hand, metres.
pub const DEFAULT_HAND_LENGTH: f64 = 0.185;

/// Fixed rotation that brings the thumb into opposition before its own angles
/// apply (thesis, after Buchholz & Armstrong 1992), degrees: yaw toward the
/// thumb side, flexion toward the palm, then roll about the bone.
const THUMB_YAW_DEG: f64 = 38.0;
const THUMB_FLEX_DEG: f64 = 48.0;
const THUMB_ROLL_DEG: f64 = -80.0;

/// Bone lengths of the default hand as fractions of hand length, palm
/// outward (Buchholz, Armstrong & Goldstein 1992; metacarpals are in the palm).
const BONE_FRACTIONS: [[f64; 3]; 5] = [
    [0.251, 0.196, 0.158],
    [0.265, 0.143, 0.097],
    [0.277, 0.170, 0.108],
    [0.259, 0.165, 0.107],
    [0.206, 0.117, 0.093],
];

/// Thumb CMC and the four MCPs of the default right hand, hand frame, as
/// fractions of hand length. The middle MCP sits at 1 − (its finger's bones);
/// the knuckles arch toward the back, index and little at the same height so
/// that [`HandGeometry::from_reference_joints`] finds this very frame.
const PALM_FRACTIONS: [[f64; 3]; 5] = [
    [0.130, -0.030, -0.120],
    [0.430, -0.010, -0.110],
    [0.445, 0.000, 0.000],
    [0.420, -0.004, 0.095],
    [0.375, -0.010, 0.180],
];

/// Names of the 15 bones for named dimensions, in [`HandGeometry::bones`] order.
pub const BONE_NAMES: [[&str; 3]; 5] = [
    ["thumb_metacarpal", "thumb_proximal", "thumb_distal"],
    ["index_proximal", "index_middle", "index_distal"],
    ["middle_proximal", "middle_middle", "middle_distal"],
    ["ring_proximal", "ring_middle", "ring_distal"],
    ["little_proximal", "little_middle", "little_distal"],
];

/// Range limits per angle, degrees `[lo, hi]`, flexion positive (SPEC §3.4).
const LIMITS_DEG: [[f64; 2]; NUM_ANGLES] = [
    [-10.0, 70.0],
    [-20.0, 60.0],
    [-10.0, 70.0],
    [-15.0, 85.0],
    [-25.0, 25.0],
    [-30.0, 90.0],
    [-5.0, 110.0],
    [-10.0, 90.0],
    [-20.0, 20.0],
    [-30.0, 90.0],
    [-5.0, 110.0],
    [-10.0, 90.0],
    [-20.0, 20.0],
    [-30.0, 90.0],
    [-5.0, 110.0],
    [-10.0, 90.0],
    [-25.0, 25.0],
    [-30.0, 90.0],
    [-5.0, 110.0],
    [-10.0, 90.0],
];

/// The shape of one user's hand. Coordinates are in the hand frame of a right
/// hand (x wrist → middle finger, y out of the back, z away from the thumb);
/// a left hand mirrors them in z when posed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HandGeometry {
    /// Which hand; a left hand is the mirror image of the right.
    pub handedness: Handedness,
    /// Base point of each chain (thumb CMC, index..little MCP), metres.
    pub palm: [Vector3<f64>; 5],
    /// Rest frame of each chain's first bone: columns are the bone axis, the
    /// abduction axis and the flexion axis.
    pub chain_frames: [Matrix3<f64>; 5],
    /// Bone lengths per chain, palm outward, metres.
    pub bones: [[f64; 3]; 5],
    /// Range limits per angle `[lo, hi]`, radians.
    pub limits: [[f64; 2]; NUM_ANGLES],
    /// Where the proportions come from: the tracker learns assumed ones.
    #[serde(default)]
    pub proportions: Proportions,
}

/// Where a hand's proportions come from.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Proportions {
    /// The default hand's, scaled to a length.
    #[default]
    Assumed,
    /// Measured: reference joints or named bone lengths.
    Measured,
    /// Estimated from tracked frames (see [`HandGeometry::with_proportions`]).
    Learned,
}

/// Number of proportion factors: palm length, palm width and the 15 bones.
pub const NUM_PROPORTIONS: usize = 17;

/// Why a hand description cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeometryError {
    #[error("hand_length must be between 0.05 and 0.4 m, got {0}")]
    HandLength(f64),
    #[error("reference_joints must hold 21 points, got {0}")]
    JointCount(usize),
    #[error("reference_joints[{0}] is not a finite point")]
    NotFinite(usize),
    #[error("reference_joints are degenerate: {0}")]
    Degenerate(&'static str),
    #[error("unknown dimension {0:?}")]
    UnknownDimension(String),
    #[error("dimension {0} must be between 0.002 and 0.2 m")]
    Dimension(String),
}

impl Default for HandGeometry {
    fn default() -> Self {
        HandGeometry::from_hand_length(DEFAULT_HAND_LENGTH, Handedness::Right)
            .expect("default length is valid")
    }
}

impl HandGeometry {
    /// The default hand scaled to `hand_length` (wrist to middle tip, metres).
    pub fn from_hand_length(
        hand_length: f64,
        handedness: Handedness,
    ) -> Result<HandGeometry, GeometryError> {
        if !(0.05..=0.4).contains(&hand_length) {
            return Err(GeometryError::HandLength(hand_length));
        }
        let palm = PALM_FRACTIONS.map(|p| Vector3::from(p) * hand_length);
        let bones = BONE_FRACTIONS.map(|b| b.map(|f| f * hand_length));
        Ok(HandGeometry::assemble(handedness, palm, bones))
    }

    /// Derives the palm and bone lengths from 21 measured points of the
    /// user's hand in any pose (camera or world frame, metres).
    pub fn from_reference_joints(
        points: &[[f64; 3]],
        handedness: Handedness,
    ) -> Result<HandGeometry, GeometryError> {
        if points.len() != NUM_JOINTS {
            return Err(GeometryError::JointCount(points.len()));
        }
        if let Some(i) = points.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
            return Err(GeometryError::NotFinite(i));
        }
        // A left hand is mirrored into a right one, whose geometry the model mirrors back.
        let mirror = if handedness == Handedness::Left {
            -1.0
        } else {
            1.0
        };
        let p: Vec<Vector3<f64>> = points
            .iter()
            .map(|q| Vector3::new(mirror * q[0], q[1], q[2]))
            .collect();
        let wrist = p[Joint::Wrist.index()];
        let middle = p[Joint::MiddleMcp.index()] - wrist;
        let across = p[Joint::LittleMcp.index()] - p[Joint::IndexMcp.index()];
        if middle.norm() < 0.02 || across.norm() < 0.01 {
            return Err(GeometryError::Degenerate(
                "palm too small (wrist to middle MCP, index to little MCP)",
            ));
        }
        let x = middle.normalize();
        // y out of the back: across (index → little) × x for a right hand.
        let y = across.cross(&x);
        if y.norm() < 1e-3 {
            return Err(GeometryError::Degenerate(
                "the MCPs are collinear with the wrist",
            ));
        }
        let y = (y - x * x.dot(&y)).normalize();
        let z = x.cross(&y);
        let to_hand = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
        let palm = Finger::ALL.map(|f| to_hand * (p[f.joints()[0].index()] - wrist));
        let bones = Finger::ALL.map(|f| {
            let j = f.joints().map(|j| p[j.index()]);
            [
                (j[1] - j[0]).norm(),
                (j[2] - j[1]).norm(),
                (j[3] - j[2]).norm(),
            ]
        });
        if bones.iter().flatten().any(|&b| b < 0.002) {
            return Err(GeometryError::Degenerate("a bone is shorter than 2 mm"));
        }
        if bones.iter().flatten().any(|&b| b > 0.2) {
            return Err(GeometryError::Degenerate("a bone is longer than 20 cm"));
        }
        if palm.iter().any(|p| p.norm() > 0.3) {
            return Err(GeometryError::Degenerate(
                "a knuckle is more than 30 cm from the wrist",
            ));
        }
        let hand = HandGeometry::assemble(handedness, palm, bones);
        if hand.chain_frames.iter().flatten().any(|c| !c.is_finite()) {
            return Err(GeometryError::Degenerate(
                "a knuckle lies behind the wrist, along the palm",
            ));
        }
        Ok(HandGeometry {
            proportions: Proportions::Measured,
            ..hand
        })
    }

    /// This hand with its palm stretched by `factors[0]` along the hand
    /// (wrist to knuckles) and `factors[1]` across, and bone `c·3 + k` by
    /// `factors[2 + c·3 + k]`, then scaled back to this hand's length: the
    /// length is what the user gave, the proportions are what tracking learns.
    pub fn with_proportions(&self, factors: &[f64; NUM_PROPORTIONS]) -> HandGeometry {
        let palm = self
            .palm
            .map(|p| Vector3::new(p.x * factors[0], p.y, p.z * factors[1]));
        let mut bones = self.bones;
        for (c, chain) in bones.iter_mut().enumerate() {
            for (k, bone) in chain.iter_mut().enumerate() {
                *bone *= factors[2 + 3 * c + k];
            }
        }
        let stretched =
            palm[Finger::Middle.index()].norm() + bones[Finger::Middle.index()].iter().sum::<f64>();
        let scale = self.hand_length() / stretched;
        HandGeometry {
            limits: self.limits,
            proportions: Proportions::Learned,
            ..HandGeometry::assemble(
                self.handedness,
                palm.map(|p| p * scale),
                bones.map(|b| b.map(|l| l * scale)),
            )
        }
    }

    /// Overrides bone lengths by name (`index_proximal`, ..., see [`BONE_NAMES`]).
    pub fn with_dimensions<'a>(
        mut self,
        dims: impl IntoIterator<Item = (&'a str, f64)>,
    ) -> Result<HandGeometry, GeometryError> {
        for (name, value) in dims {
            let slot = BONE_NAMES
                .iter()
                .enumerate()
                .find_map(|(c, names)| names.iter().position(|n| *n == name).map(|k| (c, k)))
                .ok_or_else(|| GeometryError::UnknownDimension(name.to_string()))?;
            if !(0.002..=0.2).contains(&value) {
                return Err(GeometryError::Dimension(name.to_string()));
            }
            self.bones[slot.0][slot.1] = value;
            self.proportions = Proportions::Measured;
        }
        Ok(self)
    }

    fn assemble(
        handedness: Handedness,
        palm: [Vector3<f64>; 5],
        bones: [[f64; 3]; 5],
    ) -> HandGeometry {
        let palm_length = palm[Finger::Middle.index()].norm();
        let y = Vector3::y();
        let mut chain_frames = [Matrix3::identity(); 5];
        for f in &Finger::ALL[1..] {
            // Fingers rest fanned out, as if radiating from a point one palm
            // length behind the wrist; abduction is measured from there.
            let mut dir = palm[f.index()] + Vector3::x() * palm_length;
            dir.y = 0.0;
            let bone = dir.normalize();
            chain_frames[f.index()] = Matrix3::from_columns(&[bone, y, bone.cross(&y)]);
        }
        let thumb = Rotation3::from_axis_angle(&Vector3::y_axis(), THUMB_YAW_DEG.to_radians())
            * Rotation3::from_axis_angle(&Vector3::z_axis(), -THUMB_FLEX_DEG.to_radians())
            * Rotation3::from_axis_angle(&Vector3::x_axis(), THUMB_ROLL_DEG.to_radians());
        chain_frames[Finger::Thumb.index()] = *thumb.matrix();
        HandGeometry {
            handedness,
            palm,
            chain_frames,
            bones,
            limits: LIMITS_DEG.map(|l| l.map(f64::to_radians)),
            proportions: Proportions::Assumed,
        }
    }

    /// The 21 points of this hand held flat at the origin (hand frame):
    /// reference joints that [`HandGeometry::from_reference_joints`] turns
    /// back into this very hand.
    pub fn flat_joints(&self) -> [[f64; 3]; NUM_JOINTS] {
        let flat = crate::model::Pose::new(
            Vector3::zeros(),
            nalgebra::UnitQuaternion::identity(),
            [0.0; NUM_ANGLES],
        );
        crate::model::forward_kinematics(self, &flat).map(|p| [p.x, p.y, p.z])
    }

    /// The largest difference between a bone of this hand and the same
    /// bone of `other`, metres (how far two hands' proportions are apart).
    pub fn largest_bone_difference(&self, other: &HandGeometry) -> f64 {
        self.bones
            .iter()
            .flatten()
            .zip(other.bones.iter().flatten())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    }

    /// Wrist to middle fingertip with the hand flat, metres.
    pub fn hand_length(&self) -> f64 {
        self.palm[Finger::Middle.index()].norm()
            + self.bones[Finger::Middle.index()].iter().sum::<f64>()
    }

    /// Sign applied to a chain's abduction angle: the thumb's CMC abduction is
    /// positive away from the palm (toward an "L"), the fingers' toward the thumb.
    pub fn abduction_sign(finger: Finger) -> f64 {
        if finger == Finger::Thumb { -1.0 } else { 1.0 }
    }

    /// +1 for a right hand, −1 for a left (mirrored) one.
    pub fn mirror_sign(&self) -> f64 {
        match self.handedness {
            Handedness::Right => 1.0,
            Handedness::Left => -1.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Pose, forward_kinematics};
    use approx::assert_relative_eq;
    use nalgebra::UnitQuaternion;

    #[test]
    fn the_default_hand_is_185_mm_long() {
        assert_relative_eq!(HandGeometry::default().hand_length(), 0.185, epsilon = 1e-9);
    }

    #[test]
    fn reference_joints_in_any_pose_give_back_the_geometry() {
        for handedness in [Handedness::Right, Handedness::Left] {
            let hand = HandGeometry::from_hand_length(0.17, handedness).unwrap();
            let mut angles = [0.3; NUM_ANGLES];
            angles[4] = 0.1;
            let pose = Pose::new(
                Vector3::new(0.1, 0.2, 0.7),
                UnitQuaternion::from_euler_angles(1.0, 0.4, -2.0),
                angles,
            );
            let pts = forward_kinematics(&hand, &pose).map(|p| [p.x, p.y, p.z]);
            let derived = HandGeometry::from_reference_joints(&pts, handedness).unwrap();
            let again =
                HandGeometry::from_reference_joints(&derived.flat_joints(), handedness).unwrap();
            for c in 0..5 {
                assert_relative_eq!(again.palm[c], hand.palm[c], epsilon = 1e-9);
                assert_relative_eq!(derived.palm[c], hand.palm[c], epsilon = 1e-9);
                for k in 0..3 {
                    assert_relative_eq!(derived.bones[c][k], hand.bones[c][k], epsilon = 1e-9);
                }
            }
        }
    }

    #[test]
    fn bad_reference_joints_are_rejected() {
        assert_eq!(
            HandGeometry::from_reference_joints(&[[0.0; 3]; 20], Handedness::Right),
            Err(GeometryError::JointCount(20))
        );
        let mut pts = [[0.0; 3]; 21];
        pts[3][1] = f64::NAN;
        assert_eq!(
            HandGeometry::from_reference_joints(&pts, Handedness::Right),
            Err(GeometryError::NotFinite(3))
        );
        assert!(matches!(
            HandGeometry::from_reference_joints(&[[0.0; 3]; 21], Handedness::Right),
            Err(GeometryError::Degenerate(_))
        ));
        // A hand metres across is a unit mistake, not a hand.
        let huge = HandGeometry::default()
            .flat_joints()
            .map(|p| p.map(|c| c * 1e3));
        assert!(matches!(
            HandGeometry::from_reference_joints(&huge, Handedness::Right),
            Err(GeometryError::Degenerate(_))
        ));
    }

    #[test]
    fn named_dimensions_override_bones_and_reject_unknown_names() {
        let g = HandGeometry::default()
            .with_dimensions([("ring_distal", 0.021)])
            .unwrap();
        assert_eq!(g.bones[3][2], 0.021);
        assert!(matches!(
            HandGeometry::default().with_dimensions([("elbow", 0.1)]),
            Err(GeometryError::UnknownDimension(_))
        ));
    }
}
