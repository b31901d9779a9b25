//! Per-user hand geometry (SPEC §3.3, §3.4): palm points, chain rest frames,
//! bone lengths and range limits, from the default adult hand, a hand length,
//! named dimensions or 21 measured reference joints.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::joints::{Finger, Handedness, Joint, NUM_ANGLES, NUM_JOINTS};
use super::pose::Pose;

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

/// A later joint's hinge is taken from the plane of its two bones in a
/// reference pose in full once they bend by this much, degrees, and not at
/// all below [`TWIST_FROM_DEG`]: a straighter joint's plane is mostly the
/// noise of the measured points.
const TWIST_FULL_DEG: f64 = 35.0;
const TWIST_FROM_DEG: f64 = 15.0;
/// How far past a reference pose's angles a hand's ranges reach, degrees.
const REFERENCE_RANGE_MARGIN_DEG: f64 = 5.0;
/// Largest twist of a hinge along its bone taken from a reference pose, degrees.
const MAX_TWIST_DEG: f64 = 60.0;

/// How much of the hinge a bend of `bend` radians shows (0 to 1, smooth).
fn twist_weight(bend: f64) -> f64 {
    let t =
        ((bend.to_degrees() - TWIST_FROM_DEG) / (TWIST_FULL_DEG - TWIST_FROM_DEG)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// An angle moved by half turns into (−π/2, π/2]: a hinge and its reverse
/// are one axis, the flexion's sign chooses.
fn wrap_half_turn(a: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    if a > FRAC_PI_2 {
        a - PI
    } else if a <= -FRAC_PI_2 {
        a + PI
    } else {
        a
    }
}

/// The turn about y, then the bend about the turned z (toward −y), that
/// bring x onto the unit vector `l`: `l = R_y(a)·R_z(−θ)·x`. Of the two
/// solutions the one turned less than a quarter sideways, so that a joint
/// bent past 90° reads as bent, not as turned backward.
fn sideways_then_bend(l: &Vector3<f64>) -> (f64, f64) {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (a, theta) = ((-l.z).atan2(l.x), (-l.y).clamp(-1.0, 1.0).asin());
    if a > FRAC_PI_2 {
        (a - PI, PI.copysign(theta) - theta)
    } else if a <= -FRAC_PI_2 {
        (a + PI, PI.copysign(theta) - theta)
    } else {
        (a, theta)
    }
}

/// The weighted chordal mean of rotations: the rotation nearest (in the
/// Frobenius norm) to their weighted sum; `fallback` when the weights are nil.
fn mean_rotation(
    rotations: impl Iterator<Item = (Matrix3<f64>, f64)>,
    fallback: &Matrix3<f64>,
) -> Matrix3<f64> {
    let (sum, total) = rotations.fold((Matrix3::zeros(), 0.0), |(s, t), (r, w)| (s + r * w, t + w));
    if total <= 0.0 {
        return *fallback;
    }
    let svd = (sum / total).svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return *fallback;
    };
    let d = (u * v_t).determinant().signum();
    u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * v_t
}

fn rot_x(a: f64) -> Matrix3<f64> {
    *Rotation3::from_axis_angle(&Vector3::x_axis(), a).matrix()
}

fn rot_y(a: f64) -> Matrix3<f64> {
    *Rotation3::from_axis_angle(&Vector3::y_axis(), a).matrix()
}

fn rot_z(a: f64) -> Matrix3<f64> {
    *Rotation3::from_axis_angle(&Vector3::z_axis(), a).matrix()
}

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
#[serde(deny_unknown_fields)]
pub struct HandGeometry {
    /// Which hand; a left hand is the mirror image of the right.
    pub handedness: Handedness,
    /// Base point of each chain (thumb CMC, index..little MCP), metres.
    pub palm: [Vector3<f64>; 5],
    /// Rest frame of each chain's first bone: columns are the bone axis, the
    /// abduction axis and the flexion axis.
    pub chain_frames: [Matrix3<f64>; 5],
    /// Per chain, the second and third flexion joints (PIP and DIP; the
    /// thumb's MCP and IP) as fixed rotations of the bone before them: the
    /// columns are, in that bone's frame, the next bone's rest axis, its back
    /// and its hinge. The identity bends the joint about the same axis as the
    /// one before with the bones in line when straight; a real finger's
    /// hinges twist a little along it, and its bones deviate sideways.
    #[serde(default = "straight_joints")]
    pub joint_frames: [[Matrix3<f64>; 2]; 5],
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

/// Every joint bending about its chain's first hinge, bones in line.
fn straight_joints() -> [[Matrix3<f64>; 2]; 5] {
    [[Matrix3::identity(); 2]; 5]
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

    /// Derives the hand from 21 measured points of the user's hand in any
    /// pose (camera or world frame, metres): palm, bones, and the hinges and
    /// rest deviations that pose shows, so that the hand in the pose of
    /// [`HandGeometry::reference_pose`] is exactly these points.
    pub fn from_reference_joints(
        points: &[[f64; 3]],
        handedness: Handedness,
    ) -> Result<HandGeometry, GeometryError> {
        HandGeometry::reference_pose(points, handedness).map(|(hand, _)| hand)
    }

    /// [`HandGeometry::from_reference_joints`] and the pose in which the
    /// derived hand reproduces the points.
    pub fn reference_pose(
        points: &[[f64; 3]],
        handedness: Handedness,
    ) -> Result<(HandGeometry, Pose), GeometryError> {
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
        let local: Vec<Vector3<f64>> = p.iter().map(|q| to_hand * (q - wrist)).collect();
        let palm = Finger::ALL.map(|f| local[f.joints()[0].index()]);
        let bones = Finger::ALL.map(|f| {
            let j = f.joints().map(|j| local[j.index()]);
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
        let mut hand = HandGeometry::assemble(handedness, palm, bones);
        if hand.chain_frames.iter().flatten().any(|c| !c.is_finite()) {
            return Err(GeometryError::Degenerate(
                "a knuckle lies behind the wrist, along the palm",
            ));
        }
        let mut angles = [0.0; NUM_ANGLES];
        for f in Finger::ALL {
            let j = f.joints().map(|j| local[j.index()]);
            let dirs = [0, 1, 2].map(|k| (j[k + 1] - j[k]).normalize());
            let chain = hand.fit_chain(f, &dirs);
            angles[4 * f.index()..4 * f.index() + 4].copy_from_slice(&chain);
        }
        // The measured pose is one this hand takes: its ranges hold it.
        let margin = REFERENCE_RANGE_MARGIN_DEG.to_radians();
        for (l, a) in hand.limits.iter_mut().zip(angles.iter()) {
            l[0] = l[0].min(a - margin);
            l[1] = l[1].max(a + margin);
        }
        hand.proportions = Proportions::Measured;
        // Camera = wrist + R·S·hand with S the mirror of a left hand, and the
        // hand frame's axes (rows of to_hand) measured in mirrored camera x.
        let flip = Matrix3::from_diagonal(&Vector3::new(mirror, 1.0, 1.0));
        let flip_hand = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, mirror));
        let rotation = flip * to_hand.transpose() * flip_hand;
        let pose = Pose::new(
            Vector3::from(points[Joint::Wrist.index()]),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rotation)),
            angles,
        );
        Ok((hand, pose))
    }

    /// Sets chain `f`'s frames so that its bones point along `dirs` (hand
    /// frame, palm outward) and returns the four angles that do it. The
    /// first joint's two axes reach any direction; a later joint bends in the
    /// plane of its two bones once that plane is well measured (the bend
    /// passes [`TWIST_FULL_DEG`]), its hinge twisting along the bone as far
    /// as [`MAX_TWIST_DEG`], and a straighter joint keeps its rest hinge
    /// with the small rest deviation that makes the pose exact. The finger's
    /// own plane tilts the first hinge the same way (the MCP axes of a real
    /// hand converge toward the thumb).
    fn fit_chain(&mut self, f: Finger, dirs: &[Vector3<f64>; 3]) -> [f64; 4] {
        let c = f.index();
        let sign = HandGeometry::abduction_sign(f);
        // How far each later joint is bent, and the hinge its bend shows.
        let mut tilt = Vector3::zeros();
        for k in 1..3 {
            let normal = dirs[k].cross(&dirs[k - 1]);
            let bend = normal.norm().asin().max(0.0);
            if bend > 1e-6 {
                let mut n = normal / normal.norm();
                if n.dot(&self.chain_frames[c].column(2)) < 0.0 {
                    n = -n;
                }
                tilt += n * twist_weight(bend);
            }
        }
        if tilt.norm() > 1e-9 {
            let n = self.chain_frames[c].transpose() * tilt.normalize();
            let roll = wrap_half_turn((-n.y).atan2(n.z)) * tilt.norm().min(1.0);
            let roll = roll.clamp(-MAX_TWIST_DEG.to_radians(), MAX_TWIST_DEG.to_radians());
            self.chain_frames[c] *= Rotation3::from_axis_angle(&Vector3::x_axis(), roll).matrix();
        }
        let frame = self.chain_frames[c];
        let (abd, flex) = sideways_then_bend(&(frame.transpose() * dirs[0]));
        let mut angles = [sign * abd, flex, 0.0, 0.0];
        let mut r = frame * rot_y(abd) * rot_z(-flex);
        for k in 1..3 {
            let l = r.transpose() * dirs[k];
            let bend = l.x.clamp(-1.0, 1.0).acos();
            let twist = if l.y.hypot(l.z) > 1e-9 {
                wrap_half_turn((-l.z).atan2(-l.y)) * twist_weight(bend)
            } else {
                0.0
            };
            let twist = twist.clamp(-MAX_TWIST_DEG.to_radians(), MAX_TWIST_DEG.to_radians());
            let l = rot_x(-twist) * l;
            let (deviation, flex) = sideways_then_bend(&l);
            // Below a microradian a straight reference joint is straight.
            let q = if twist.abs().max(deviation.abs()) < 1e-6 {
                Matrix3::identity()
            } else {
                rot_x(twist) * rot_y(deviation)
            };
            self.joint_frames[c][k - 1] = q;
            r = r * q * rot_z(-flex);
            angles[k + 1] = flex;
        }
        angles
    }

    /// The hand that a calibration recording of the user's joints in
    /// several poses shows (camera frame, metres, 21 points a frame): the
    /// palm and bones as the median over the frames; each chain's rest
    /// frame and joint frames as the mean rotation over the frames, each
    /// weighted by how far its joints bend there (a straight joint shows no
    /// hinge); ranges widened to hold the poses seen. Frames that are not a
    /// hand are skipped; `Degenerate` when none is.
    pub fn calibrate(
        frames: &[Vec<[f64; 3]>],
        handedness: Handedness,
    ) -> Result<HandGeometry, GeometryError> {
        let read: Vec<(HandGeometry, Pose, [f64; 15])> = frames
            .iter()
            .filter_map(|f| HandGeometry::reference_pose(f, handedness).ok())
            .map(|(hand, pose)| {
                // How well each chain's frames are measured in this pose.
                let w: [f64; 15] = std::array::from_fn(|i| {
                    let (c, k) = (i / 3, i % 3);
                    let bend = |k: usize| twist_weight(pose.angles[4 * c + 1 + k].abs());
                    match k {
                        0 => bend(1).max(bend(2)),
                        _ => bend(k),
                    }
                });
                (hand, pose, w)
            })
            .collect();
        let Some((first, _, _)) = read.first() else {
            return Err(GeometryError::Degenerate(
                "no frame of the recording is a hand",
            ));
        };
        let median = |values: &mut Vec<f64>| {
            values.sort_by(f64::total_cmp);
            values[values.len() / 2]
        };
        let palm = std::array::from_fn(|c| {
            Vector3::from_fn(|a, _| {
                median(&mut read.iter().map(|(h, _, _)| h.palm[c][a]).collect())
            })
        });
        let bones = std::array::from_fn(|c| {
            std::array::from_fn(|k| {
                median(&mut read.iter().map(|(h, _, _)| h.bones[c][k]).collect())
            })
        });
        let mut hand = HandGeometry::assemble(handedness, palm, bones);
        // A rest deviation shows in every frame, a hinge only in bent ones.
        const EVERY_FRAME: f64 = 0.05;
        for c in 0..5 {
            hand.chain_frames[c] = mean_rotation(
                read.iter().map(|(h, _, w)| (h.chain_frames[c], w[3 * c])),
                &first.chain_frames[c],
            );
            for k in 0..2 {
                hand.joint_frames[c][k] = mean_rotation(
                    read.iter()
                        .map(|(h, _, w)| (h.joint_frames[c][k], EVERY_FRAME + w[3 * c + 1 + k])),
                    &Matrix3::identity(),
                );
            }
        }
        let margin = REFERENCE_RANGE_MARGIN_DEG.to_radians();
        for (a, l) in hand.limits.iter_mut().enumerate() {
            let mut seen: Vec<f64> = read.iter().map(|(_, p, _)| p.angles[a]).collect();
            seen.sort_by(f64::total_cmp);
            let (lo, hi) = (seen[seen.len() / 20], seen[(seen.len() * 19) / 20]);
            l[0] = l[0].min(lo - margin);
            l[1] = l[1].max(hi + margin);
        }
        hand.proportions = Proportions::Measured;
        Ok(hand)
    }

    /// Checks a hand read from JSON: finite, bones of 2 mm to 20 cm, knuckles
    /// within 30 cm of the wrist, rotations that are rotations, ranges in order.
    pub fn validate(&self) -> Result<(), GeometryError> {
        let finite = |m: &Matrix3<f64>| m.iter().all(|c| c.is_finite());
        let rotation = |m: &Matrix3<f64>| {
            finite(m)
                && (m.transpose() * m - Matrix3::identity()).amax() < 1e-6
                && m.determinant() > 0.0
        };
        if self
            .palm
            .iter()
            .any(|p| !p.iter().all(|c| c.is_finite()) || p.norm() > 0.3)
        {
            return Err(GeometryError::Degenerate(
                "a knuckle is not a point within 30 cm of the wrist",
            ));
        }
        if self
            .bones
            .iter()
            .flatten()
            .any(|b| !(0.002..=0.2).contains(b))
        {
            return Err(GeometryError::Degenerate(
                "a bone is not between 2 mm and 20 cm",
            ));
        }
        if !self
            .chain_frames
            .iter()
            .chain(self.joint_frames.iter().flatten())
            .all(rotation)
        {
            return Err(GeometryError::Degenerate(
                "a chain or joint frame is not a rotation",
            ));
        }
        if self
            .limits
            .iter()
            .any(|l| !(l[0].is_finite() && l[1].is_finite() && l[0] <= l[1]))
        {
            return Err(GeometryError::Degenerate(
                "a range is not [lo, hi] with lo <= hi",
            ));
        }
        Ok(())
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
            joint_frames: straight_joints(),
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

/// A hand whose MCP hinges tilt, whose later hinges twist and whose bones
/// deviate and bend a little at rest, as real ones do (for tests).
#[cfg(test)]
pub(crate) fn crooked_hand(rng: &mut impl rand::Rng, handedness: Handedness) -> HandGeometry {
    let mut hand =
        HandGeometry::from_hand_length(rng.random_range(0.15..0.21), handedness).unwrap();
    for c in 0..5 {
        let tilt = Rotation3::from_euler_angles(rng.random_range(-0.4..0.4), 0.0, 0.0);
        hand.chain_frames[c] *= tilt.matrix();
        for q in hand.joint_frames[c].iter_mut() {
            *q = *Rotation3::from_euler_angles(
                rng.random_range(-0.5..0.5),
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.1..0.1),
            )
            .matrix();
        }
    }
    hand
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
    fn a_reference_pose_is_reproduced_exactly_by_the_hand_it_gives() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut worst = 0.0f64;
        for trial in 0..200 {
            let handedness = if trial % 2 == 0 {
                Handedness::Right
            } else {
                Handedness::Left
            };
            let hand = if trial % 4 < 2 {
                HandGeometry::from_hand_length(0.18, handedness).unwrap()
            } else {
                crooked_hand(&mut rng, handedness)
            };
            let mut angles = [0.0; NUM_ANGLES];
            for (a, l) in angles.iter_mut().zip(hand.limits.iter()) {
                *a = rng.random_range(l[0]..l[1]);
            }
            let pose = Pose::new(
                Vector3::new(0.05, -0.02, 0.5),
                UnitQuaternion::from_euler_angles(
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-1.5..1.5),
                    rng.random_range(-3.0..3.0),
                ),
                angles,
            );
            let pts = forward_kinematics(&hand, &pose).map(|p| [p.x, p.y, p.z]);
            let (derived, again) = HandGeometry::reference_pose(&pts, handedness).unwrap();
            let back = forward_kinematics(&derived, &again);
            for (b, p) in back.iter().zip(pts.iter()) {
                worst = worst.max((b - Vector3::from(*p)).norm());
            }
        }
        assert!(worst < 1e-9, "worst point {worst} m off");
    }

    #[test]
    fn a_bent_finger_in_the_reference_sets_its_hinges_and_a_straight_one_keeps_the_rest_axes() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let hand = crooked_hand(&mut rng, Handedness::Right);
        // Index bent well past the twist threshold at PIP and DIP; little straight.
        let mut angles = [0.0; NUM_ANGLES];
        angles[4 + 1] = 0.5;
        angles[4 + 2] = 1.2;
        angles[4 + 3] = 0.9;
        let pose = Pose::new(
            Vector3::new(0.0, 0.0, 0.5),
            UnitQuaternion::identity(),
            angles,
        );
        let pts = forward_kinematics(&hand, &pose).map(|p| [p.x, p.y, p.z]);
        let derived = HandGeometry::from_reference_joints(&pts, Handedness::Right).unwrap();
        // The index's hinges are the crooked hand's; the little finger's stay straight.
        let mut probe = [0.0; NUM_ANGLES];
        probe[4 + 2] = 1.0;
        probe[16 + 2] = 1.0;
        let flat = Pose::new(Vector3::zeros(), UnitQuaternion::identity(), probe);
        let tip = Joint::IndexTip.index();
        let true_tip = forward_kinematics(&hand, &flat)[tip];
        let off = |h: &HandGeometry| (forward_kinematics(h, &flat)[tip] - true_tip).norm();
        let plain = HandGeometry {
            chain_frames: HandGeometry::from_hand_length(0.18, Handedness::Right)
                .unwrap()
                .chain_frames,
            joint_frames: [[Matrix3::identity(); 2]; 5],
            ..derived.clone()
        };
        // Where a twist lives (the MCP's roll or the PIP's hinge) one pose
        // cannot tell, so the bent tip lands near the truth, not on it.
        assert!(
            off(&derived) < 0.3 * off(&plain),
            "{} vs {}",
            off(&derived),
            off(&plain)
        );
        // The little finger's joints deviate sideways as the crooked hand's
        // do, but about their rest back: no twist is read into a straight joint.
        for q in &derived.joint_frames[4] {
            assert_relative_eq!(q.column(1).into_owned(), Vector3::y(), epsilon = 1e-12);
        }
        // A flat reference gives back the rest frames of its hand.
        let default = HandGeometry::default();
        let flat_again =
            HandGeometry::from_reference_joints(&default.flat_joints(), Handedness::Right).unwrap();
        for c in 0..5 {
            assert_relative_eq!(
                flat_again.chain_frames[c],
                default.chain_frames[c],
                epsilon = 1e-9
            );
            for k in 0..2 {
                assert_relative_eq!(
                    flat_again.joint_frames[c][k],
                    Matrix3::identity(),
                    epsilon = 1e-9
                );
            }
        }
    }

    #[test]
    fn a_calibration_recording_measures_the_bones_better_than_any_one_noisy_frame() {
        use rand::{Rng, SeedableRng};
        use rand_distr::StandardNormal;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let hand = crooked_hand(&mut rng, Handedness::Left);
        let frames: Vec<Vec<[f64; 3]>> = (0..41)
            .map(|_| {
                let mut angles = [0.0; NUM_ANGLES];
                for (a, l) in angles.iter_mut().zip(hand.limits.iter()) {
                    *a = rng.random_range(l[0]..l[1]) * 0.8;
                }
                let pose = Pose::new(
                    Vector3::new(0.0, 0.0, 0.45),
                    UnitQuaternion::from_euler_angles(rng.random_range(-1.0..1.0), 0.3, 0.2),
                    angles,
                );
                forward_kinematics(&hand, &pose)
                    .iter()
                    .map(|p| {
                        // 1.5 mm of measurement noise per axis.
                        let noise =
                            Vector3::from_fn(|_, _| 0.0015 * rng.sample::<f64, _>(StandardNormal));
                        let q = p + noise;
                        [q.x, q.y, q.z]
                    })
                    .collect()
            })
            .collect();
        let calibrated = HandGeometry::calibrate(&frames, Handedness::Left).unwrap();
        assert_eq!(calibrated.proportions, Proportions::Measured);
        let single = HandGeometry::from_reference_joints(&frames[0], Handedness::Left).unwrap();
        let (all, one) = (
            calibrated.largest_bone_difference(&hand),
            single.largest_bone_difference(&hand),
        );
        assert!(
            all < 0.5 * one && all < 1.5e-3,
            "calibrated {all} m, one frame {one} m"
        );
        // Frames that are not hands are skipped; none at all is an error.
        let mut with_bad = frames.clone();
        with_bad.push(vec![[0.0; 3]; 21]);
        assert!(HandGeometry::calibrate(&with_bad, Handedness::Left).is_ok());
        assert!(matches!(
            HandGeometry::calibrate(&[vec![[0.0; 3]; 21]], Handedness::Left),
            Err(GeometryError::Degenerate(_))
        ));
    }

    #[test]
    fn a_calibrated_hand_is_taken_whole_and_a_broken_or_mixed_one_is_refused() {
        use crate::sequence::HandSpec;
        let hand = HandGeometry::default();
        let spec = HandSpec {
            handedness: Handedness::Left,
            calibrated: Some(hand.clone()),
            ..HandSpec::default()
        };
        let taken = spec.geometry().unwrap();
        assert_eq!(taken.handedness, Handedness::Left);
        assert_eq!(taken.joint_frames, hand.joint_frames);
        let mixed = HandSpec {
            hand_length: Some(0.2),
            ..spec.clone()
        };
        assert!(matches!(
            mixed.geometry(),
            Err(GeometryError::Degenerate(_))
        ));
        let mut stretched = hand.clone();
        stretched.joint_frames[2][1] *= 1.1;
        assert!(matches!(
            stretched.validate(),
            Err(GeometryError::Degenerate(_))
        ));
        let mut reversed = hand;
        reversed.limits[3] = [1.0, 0.0];
        assert!(matches!(
            reversed.validate(),
            Err(GeometryError::Degenerate(_))
        ));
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
