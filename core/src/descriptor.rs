//! The per-frame output (INTERFACES §2, SPEC §7).

use std::collections::BTreeMap;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::camera::Camera;
use crate::model::{
    ANGLE_NAMES, Finger, HandGeometry, Handedness, Joint, Kinematics, NUM_ANGLES, NUM_JOINTS, Pose,
    PoseDelta, angle_index,
};

/// How far a frame's fit can be trusted.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// The fit explains the markers and agrees with the motion so far.
    Tracking,
    /// A fit exists but is weakly supported (few markers, high residual, a jump).
    Uncertain,
    /// No trustworthy fit; the next frame starts afresh.
    Lost,
}

impl Status {
    /// The contract's name.
    pub fn name(self) -> &'static str {
        match self {
            Status::Tracking => "tracking",
            Status::Uncertain => "uncertain",
            Status::Lost => "lost",
        }
    }
}

/// The 26 parameters in API units: position (m), orientation as a unit
/// quaternion `[qw, qx, qy, qz]`, and the 20 named angles (radians). Also
/// serialised: `orientation_rpy`, roll/pitch/yaw (radians) of the same rotation
/// with `R = Rz(yaw)·Ry(pitch)·Rx(roll)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Params {
    pub position: [f64; 3],
    pub orientation: [f64; 4],
    pub angles: [f64; NUM_ANGLES],
}

impl Params {
    /// The API view of a pose.
    pub fn from_pose(pose: &Pose) -> Params {
        let q = pose.orientation.quaternion();
        Params {
            position: pose.position.into(),
            orientation: [q.w, q.i, q.j, q.k],
            angles: pose.angles,
        }
    }

    /// The pose these parameters describe (the quaternion is normalised).
    pub fn to_pose(&self) -> Pose {
        let [w, x, y, z] = self.orientation;
        Pose::new(
            Vector3::from(self.position),
            UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
            self.angles,
        )
    }
}

impl Serialize for Params {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(3 + NUM_ANGLES))?;
        m.serialize_entry("position", &self.position)?;
        m.serialize_entry("orientation", &self.orientation)?;
        let (roll, pitch, yaw) = self.to_pose().orientation.euler_angles();
        m.serialize_entry("orientation_rpy", &[roll, pitch, yaw])?;
        for (name, value) in ANGLE_NAMES.iter().zip(self.angles.iter()) {
            m.serialize_entry(name, value)?;
        }
        m.end()
    }
}

impl<'de> Deserialize<'de> for Params {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        struct Repr {
            position: [f64; 3],
            orientation: [f64; 4],
            /// Written for readers; the quaternion says the same.
            #[serde(default, rename = "orientation_rpy")]
            _rpy: Option<serde::de::IgnoredAny>,
            /// The angles. `deny_unknown_fields` does not work beside
            /// `flatten`, so [`named_angles`] refuses every other key.
            #[serde(flatten)]
            rest: BTreeMap<String, serde_json::Value>,
        }
        let r = Repr::deserialize(d)?;
        Ok(Params {
            position: r.position,
            orientation: r.orientation,
            angles: named_angles(&r.rest)?,
        })
    }
}

/// The 20 angles named in `entries`: each must be there and a number, and
/// every key must be one of them.
fn named_angles<E: serde::de::Error>(
    entries: &BTreeMap<String, serde_json::Value>,
) -> Result<[f64; NUM_ANGLES], E> {
    let mut angles = [f64::NAN; NUM_ANGLES];
    for (name, value) in entries {
        let i = angle_index(name).ok_or_else(|| {
            E::custom(format!(
                "unknown field `{name}`, expected a joint angle such as `index_pip_flexion`"
            ))
        })?;
        angles[i] = value
            .as_f64()
            .ok_or_else(|| E::custom(format!("{name} must be a number")))?;
    }
    match angles.iter().position(|a| a.is_nan()) {
        Some(i) => Err(E::custom(format!("missing angle {}", ANGLE_NAMES[i]))),
        None => Ok(angles),
    }
}

/// One number per joint angle, serialised as an object keyed by the angle
/// names (as in [`Params`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PerAngle(pub [f64; NUM_ANGLES]);

impl Serialize for PerAngle {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(NUM_ANGLES))?;
        for (name, value) in ANGLE_NAMES.iter().zip(self.0.iter()) {
            m.serialize_entry(name, value)?;
        }
        m.end()
    }
}

impl<'de> Deserialize<'de> for PerAngle {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let entries = BTreeMap::<String, serde_json::Value>::deserialize(d)?;
        named_angles(&entries).map(PerAngle)
    }
}

/// Fit quality of one frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quality {
    /// Root-mean-square marker residual of the used markers, pixels.
    pub rms_px: f64,
    /// Levenberg–Marquardt iterations spent on this frame (all starts).
    pub iterations: u32,
    /// Final cost of the chosen fit (markers, constraints and motion term).
    pub cost: f64,
    /// The constraint part of the cost (limits, couplings, stabilisers).
    pub strain: f64,
    /// Mean distance of the fitted points from the predicted ones, metres.
    pub deviation: f64,
    /// Per-point confidence in [0, 1], in point order.
    pub confidence: [f64; NUM_JOINTS],
    /// Extra fits run on this frame (multi-start refits and tentative fits).
    pub refits: u32,
    /// Each joint angle's standard deviation (radians) as this frame's
    /// markers and constraints alone determine it, without the motion
    /// term: about `angles.unmeasured_sigma` for an angle they leave free.
    /// What [`crate::track::steady_poses`] weighs the frame by; absent for
    /// a lost frame or with the steadying off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle_sd: Option<PerAngle>,
}

/// One frame's result.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Descriptor {
    /// Frame index within the sequence or session, from 0.
    pub frame: u64,
    /// The frame's timestamp, seconds.
    pub t: f64,
    pub status: Status,
    pub handedness: Handedness,
    /// The 21 points in the camera frame, metres.
    pub joints: [[f64; 3]; NUM_JOINTS],
    /// Their projections, pixels.
    pub projected: [[f64; 2]; NUM_JOINTS],
    /// Per point, the frame of the bone that leaves it toward the tip (at a
    /// tip the last bone's, at the wrist the hand's, `params.orientation`)
    /// as a unit quaternion `[w, x, y, z]` in the camera frame: x along the
    /// bone, y out of the back of the hand (the thumb's nail side), z = x × y.
    #[serde(default)]
    pub orientations: [[f64; 4]; NUM_JOINTS],
    /// Per point, how fast it and its frame move as the tracker's motion
    /// state has it (zero when the hand is lost).
    #[serde(default)]
    pub velocities: Velocities,
    pub params: Params,
    /// Points whose marker took part in the fit.
    pub used: Vec<Joint>,
    /// Points with no marker in this frame.
    pub missing: Vec<Joint>,
    /// Points whose marker was set aside as an outlier.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub rejected: Vec<Joint>,
    pub quality: Quality,
    /// For markers that name only their finger (the simple glove): how each
    /// finger's candidates were sorted onto its marked points. Empty when
    /// every marker names its point.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub correspondence: Vec<FingerCorrespondence>,
}

/// Velocities of the 21 points and their frames, camera frame.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Velocities {
    /// m/s per point.
    pub linear: [[f64; 3]; NUM_JOINTS],
    /// rad/s per point's frame (see [`Descriptor::orientations`]).
    pub angular: [[f64; 3]; NUM_JOINTS],
}

impl Velocities {
    /// The velocities of `kinematics`' points as the parameters move at `rate`.
    pub fn of(kinematics: &Kinematics, rate: &PoseDelta) -> Velocities {
        let both = kinematics.joint_velocities(rate);
        Velocities {
            linear: both.map(|(v, _)| v.into()),
            angular: both.map(|(_, w)| w.into()),
        }
    }

    /// The same motion with time running the other way.
    pub fn reversed(&self) -> Velocities {
        let flip = |a: [[f64; 3]; NUM_JOINTS]| a.map(|v| v.map(|x| -x));
        Velocities {
            linear: flip(self.linear),
            angular: flip(self.angular),
        }
    }
}

impl Descriptor {
    /// Puts the descriptor's hand in `pose`: parameters, points, projections
    /// and frames. The velocities are the caller's (see [`Velocities::of`]).
    pub fn set_pose(&mut self, hand: &HandGeometry, camera: &Camera, pose: &Pose) -> Kinematics {
        let mut kinematics = Kinematics::default();
        kinematics.update(hand, pose);
        (self.params, self.joints, self.projected) = placed(&kinematics, camera, pose);
        self.orientations = kinematics.joint_rotations().map(|r| {
            let q = UnitQuaternion::from_rotation_matrix(&r);
            [q.w, q.i, q.j, q.k]
        });
        kinematics
    }
}

/// The params of `pose`, and its joints and their image points, from its
/// `kinematics` (what [`Descriptor::set_pose`] writes besides orientations).
pub(crate) fn placed(
    kinematics: &Kinematics,
    camera: &Camera,
    pose: &Pose,
) -> (Params, [[f64; 3]; NUM_JOINTS], [[f64; 2]; NUM_JOINTS]) {
    let points = &kinematics.points;
    let projected = points.map(|p| {
        let uv = camera.project(&p);
        [uv.x, uv.y]
    });
    (
        Params::from_pose(pose),
        points.map(|p| [p.x, p.y, p.z]),
        projected,
    )
}

/// How one finger's candidates were sorted onto the points the glove marks
/// on it (SPEC §6). Candidates are numbered by their position among the
/// frame's markers (for an image frame, among the detector's candidates).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FingerCorrespondence {
    pub finger: Finger,
    /// The marked points of the finger, palm outward, each with the
    /// candidate chosen for it (`None`: no candidate left for it).
    pub assigned: Vec<AssignedMarker>,
    /// Candidates on this finger that no point took.
    pub spurious: Vec<usize>,
    /// How much farther (root of the summed squared distances to the
    /// predicted projections, pixels) the runner-up assignment lies than the
    /// chosen one; `None` when there was no other assignment.
    pub margin_px: Option<f64>,
    /// Tentative fits of this finger alone run to decide (0: the distances
    /// decided).
    pub tentative_fits: u32,
    /// When tentative fits decided: how much higher the runner-up's fit
    /// cost was than the chosen one's (cost units of `quality.cost`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit_margin: Option<f64>,
}

/// One marked point and the candidate chosen for it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct AssignedMarker {
    pub joint: Joint,
    /// Position of the candidate among the frame's markers.
    pub marker: Option<usize>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_round_trip_through_json_with_named_angles_and_refuse_other_keys() {
        let mut angles = [0.0; NUM_ANGLES];
        for (i, a) in angles.iter_mut().enumerate() {
            *a = i as f64 * 0.01;
        }
        let pose = Pose::new(
            Vector3::new(0.1, 0.0, 0.5),
            UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
            angles,
        );
        let p = Params::from_pose(&pose);
        let json = serde_json::to_value(p).unwrap();
        assert_eq!(json["ring_pip_flexion"], serde_json::json!(0.14));
        let rpy = json["orientation_rpy"].as_array().unwrap();
        assert!((rpy[2].as_f64().unwrap() - 0.3).abs() < 1e-12);
        let back: Params = serde_json::from_value(json).unwrap();
        assert_eq!(back.angles, p.angles);
        let mut missing = serde_json::to_value(p).unwrap();
        missing.as_object_mut().unwrap().remove("index_dip_flexion");
        let err = serde_json::from_value::<Params>(missing)
            .unwrap_err()
            .to_string();
        assert!(err.contains("index_dip_flexion"), "{err}");
        let mut typo = serde_json::to_value(p).unwrap();
        typo["index_dip_flexon"] = serde_json::json!(0.1);
        let err = serde_json::from_value::<Params>(typo)
            .unwrap_err()
            .to_string();
        assert!(err.contains("unknown field `index_dip_flexon`"), "{err}");
    }

    #[test]
    fn a_per_angle_map_names_every_angle_and_refuses_one_missing_or_unknown() {
        let sd = PerAngle(std::array::from_fn(|i| 0.01 * (i + 1) as f64));
        let mut json = serde_json::to_value(sd).unwrap();
        assert_eq!(json.as_object().unwrap().len(), NUM_ANGLES);
        assert_eq!(json["thumb_cmc_abduction"], serde_json::json!(0.01));
        assert_eq!(
            serde_json::from_value::<PerAngle>(json.clone()).unwrap(),
            sd
        );
        json.as_object_mut().unwrap().remove("little_dip_flexion");
        let err = serde_json::from_value::<PerAngle>(json)
            .unwrap_err()
            .to_string();
        assert!(err.contains("little_dip_flexion"), "{err}");
        let mut extra = serde_json::to_value(sd).unwrap();
        extra["wrist_flexion"] = serde_json::json!(0.1);
        let err = serde_json::from_value::<PerAngle>(extra)
            .unwrap_err()
            .to_string();
        assert!(err.contains("unknown field `wrist_flexion`"), "{err}");
    }
}
