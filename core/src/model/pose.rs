//! The 26 parameters of a hand pose and their local parametrisation.

use nalgebra::{SVector, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::joints::{NUM_ANGLES, NUM_PARAMS};

/// A vector in the pose's tangent space: `[position (3), rotation vector (3), angles (20)]`.
pub type PoseDelta = SVector<f64, NUM_PARAMS>;

/// Index of the first orientation component in a [`PoseDelta`].
pub const ORIENTATION: usize = 3;
/// Index of the first angle in a [`PoseDelta`].
pub const ANGLES: usize = 6;

/// Position and orientation of the hand frame in the camera frame, and the 20
/// joint angles (radians, flexion positive toward the palm).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Wrist centre in the camera frame, metres.
    pub position: Vector3<f64>,
    /// Rotation from the hand frame to the camera frame.
    pub orientation: UnitQuaternion<f64>,
    /// Joint angles in parameter order ([`crate::model::ANGLE_NAMES`]).
    pub angles: [f64; NUM_ANGLES],
}

impl Pose {
    /// Whether every number of the pose is finite.
    pub fn is_finite(&self) -> bool {
        self.position.iter().all(|x| x.is_finite())
            && self.orientation.coords.iter().all(|x| x.is_finite())
            && self.angles.iter().all(|x| x.is_finite())
    }

    /// A pose with the given placement and angles.
    pub fn new(
        position: Vector3<f64>,
        orientation: UnitQuaternion<f64>,
        angles: [f64; NUM_ANGLES],
    ) -> Pose {
        Pose {
            position,
            orientation,
            angles,
        }
    }

    /// Moves the pose by a tangent-space step. The rotation part is a global
    /// (left) increment, `R ← exp(δ)·R`, so no Euler angles are involved.
    pub fn retract(&self, delta: &PoseDelta) -> Pose {
        let mut out = *self;
        out.position += delta.fixed_rows::<3>(0);
        let dr = Vector3::new(
            delta[ORIENTATION],
            delta[ORIENTATION + 1],
            delta[ORIENTATION + 2],
        );
        out.orientation = UnitQuaternion::from_scaled_axis(dr) * self.orientation;
        for (a, d) in out.angles.iter_mut().zip(delta.iter().skip(ANGLES)) {
            *a += d;
        }
        out
    }

    /// `self ⊖ base`: the step that [`Pose::retract`] would take from `base` to `self`.
    pub fn minus(&self, base: &Pose) -> PoseDelta {
        let mut d = PoseDelta::zeros();
        d.fixed_rows_mut::<3>(0)
            .copy_from(&(self.position - base.position));
        let r = (self.orientation * base.orientation.inverse()).scaled_axis();
        d.fixed_rows_mut::<3>(ORIENTATION).copy_from(&r);
        for i in 0..NUM_ANGLES {
            d[ANGLES + i] = self.angles[i] - base.angles[i];
        }
        d
    }

    /// The same shape at another placement.
    pub fn with_shape(&self, angles: &[f64; NUM_ANGLES]) -> Pose {
        Pose {
            angles: *angles,
            ..*self
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn retract_then_minus_recovers_the_step() {
        let base = Pose::new(
            Vector3::new(0.01, -0.02, 0.5),
            UnitQuaternion::from_euler_angles(0.3, -1.2, 2.0),
            [0.1; NUM_ANGLES],
        );
        let mut step = PoseDelta::zeros();
        for i in 0..NUM_PARAMS {
            step[i] = 0.01 * (i as f64 - 10.0);
        }
        let moved = base.retract(&step);
        assert_relative_eq!(moved.minus(&base), step, epsilon = 1e-12);
    }
}
