//! Forward kinematics of the 21 points and their analytic derivatives (SPEC §5.2).
//!
//! Every angle turns the rest of its chain about one axis through one pivot
//! (each flexion joint its own hinge, see [`HandGeometry::joint_frames`]),
//! so d(point)/d(angle) is `axis × (point − pivot)`. The axes and pivots fall
//! out of the forward pass from the wrist outward, so the whole Jacobian costs
//! one cross product per non-zero column.

use nalgebra::{Matrix3, Rotation3, SMatrix, Vector3};

use super::geometry::HandGeometry;
use super::joints::{Finger, NUM_JOINTS, NUM_PARAMS};
use super::pose::{ANGLES, ORIENTATION, Pose, PoseDelta};

/// Columns of a point's sparse Jacobian: 3 position, 3 orientation, then the
/// 4 angles of its own chain.
pub const SPARSE_COLUMNS: usize = 10;

/// The 21 points of a posed hand in the camera frame, with the axes and
/// pivots that their derivatives need.
#[derive(Clone, Debug)]
pub struct Kinematics {
    /// The 21 points in the camera frame, metres.
    pub points: [Vector3<f64>; NUM_JOINTS],
    /// The points the markers' centroids measure; [`Kinematics::update`] puts
    /// them on the joints and a [`MarkerModel`](super::MarkerModel) moves them.
    pub markers: [Vector3<f64>; NUM_JOINTS],
    /// Hand frame to camera frame (rotation, times the mirror of a left hand).
    hand_axes: Matrix3<f64>,
    /// Per chain and angle, the camera-frame axis (signs folded in) about
    /// which that angle turns the rest of the chain.
    axes: [[Vector3<f64>; 4]; 5],
}

impl Default for Kinematics {
    fn default() -> Self {
        Kinematics {
            points: [Vector3::zeros(); NUM_JOINTS],
            markers: [Vector3::zeros(); NUM_JOINTS],
            hand_axes: Matrix3::identity(),
            axes: [[Vector3::zeros(); 4]; 5],
        }
    }
}

/// The 21 points of `pose` in the camera frame.
pub fn forward_kinematics(hand: &HandGeometry, pose: &Pose) -> [Vector3<f64>; NUM_JOINTS] {
    let mut k = Kinematics::default();
    k.update(hand, pose);
    k.points
}

impl Kinematics {
    /// Recomputes points and axes for `pose`, in place.
    pub fn update(&mut self, hand: &HandGeometry, pose: &Pose) {
        let mirror = hand.mirror_sign();
        let mut m: Matrix3<f64> = *pose.orientation.to_rotation_matrix().matrix();
        // Hand → camera is R·S with S = diag(1, 1, mirror). For a mirror,
        // M(a × b) = −(Ma) × (Mb), hence the extra sign on the axes.
        m.column_mut(2).scale_mut(mirror);
        let t = pose.position;
        self.points[0] = t;
        for f in Finger::ALL {
            let c = f.index();
            let a = &pose.angles[4 * c..4 * c + 4];
            let frame = &hand.chain_frames[c];
            let abd = HandGeometry::abduction_sign(f) * a[0];
            let (sa, ca) = abd.sin_cos();
            // frame · R_y(abd): the first bone's frame after abduction
            // (columns: bone axis, back, hinge). Flexions about one hinge
            // add up; a joint frame other than the identity turns the frame
            // reached so far, and the next flexions add up from there.
            let (bx, by, bz) = (frame.column(0), frame.column(1), frame.column(2));
            let (mut axis, mut back, mut hinge) =
                (bx * ca - bz * sa, by.into_owned(), bx * sa + bz * ca);
            let mut p = hand.palm[c];
            let base = 1 + 4 * c;
            self.points[base] = m * p + t;
            self.axes[c][0] = m * by * (mirror * HandGeometry::abduction_sign(f));
            let mut s = 0.0f64;
            for k in 0..3 {
                if k > 0 && hand.joint_frames[c][k - 1] != Matrix3::identity() {
                    let (ss, cs) = s.sin_cos();
                    let turned = Matrix3::from_columns(&[
                        axis * cs - back * ss,
                        axis * ss + back * cs,
                        hinge,
                    ]) * hand.joint_frames[c][k - 1];
                    (axis, back, hinge) = (
                        turned.column(0).into_owned(),
                        turned.column(1).into_owned(),
                        turned.column(2).into_owned(),
                    );
                    s = 0.0;
                }
                self.axes[c][k + 1] = m * hinge * (-mirror);
                s += a[k + 1];
                let (ss, cs) = s.sin_cos();
                // R_z(−s) · x: flexion bends toward −y, the palm side.
                let dir = axis * cs - back * ss;
                p += dir * hand.bones[c][k];
                self.points[base + k + 1] = m * p + t;
            }
        }
        self.hand_axes = m;
        self.markers = self.points;
    }

    /// Hand frame to camera frame: the columns are the hand's x, y and z axes.
    pub fn hand_axes(&self) -> &Matrix3<f64> {
        &self.hand_axes
    }

    /// Camera-frame axis about which angle `slot` (abduction, then the three
    /// flexions) of chain `chain` turns the rest of it.
    pub fn chain_axis(&self, chain: usize, slot: usize) -> &Vector3<f64> {
        &self.axes[chain][slot]
    }

    /// d(point j)/d(parameters) restricted to its non-zero columns
    /// ([`SPARSE_COLUMNS`]); the last four belong to the chain returned.
    pub fn point_jacobian(&self, j: usize) -> (SMatrix<f64, 3, SPARSE_COLUMNS>, Option<usize>) {
        self.rigid_jacobian(j, &self.points[j])
    }

    /// The sparse Jacobian of a point `x` fixed on the link that carries
    /// joint j (exact for a disc on the palm; see
    /// [`MarkerModel::jacobian`](super::MarkerModel::jacobian) for the rest).
    pub fn rigid_jacobian(
        &self,
        j: usize,
        x: &Vector3<f64>,
    ) -> (SMatrix<f64, 3, SPARSE_COLUMNS>, Option<usize>) {
        let x = *x;
        let r = x - self.points[0];
        let mut jac = SMatrix::<f64, 3, SPARSE_COLUMNS>::zeros();
        jac[(0, 0)] = 1.0;
        jac[(1, 1)] = 1.0;
        jac[(2, 2)] = 1.0;
        // Columns e_m × r of the global rotation increment.
        jac[(1, 3)] = -r.z;
        jac[(2, 3)] = r.y;
        jac[(0, 4)] = r.z;
        jac[(2, 4)] = -r.x;
        jac[(0, 5)] = -r.y;
        jac[(1, 5)] = r.x;
        if j == 0 {
            return (jac, None);
        }
        let c = (j - 1) / 4;
        let seg = (j - 1) % 4;
        let base = 1 + 4 * c;
        // Angle m turns every point beyond its pivot: the chain base for
        // abduction and first flexion, then each further joint.
        let pivots = [base, base, base + 1, base + 2];
        for m in 0..4 {
            if seg >= m.max(1) {
                let col = self.axes[c][m].cross(&(x - self.points[pivots[m]]));
                jac.fixed_view_mut::<3, 1>(0, 6 + m).copy_from(&col);
            }
        }
        (jac, Some(c))
    }

    /// Per point, the frame of the bone that leaves it toward the tip (at a
    /// tip the last bone's, at the wrist the hand's): x along the bone, y out
    /// of the back of the hand, z = x × y. Always a proper rotation, for a
    /// left hand too; at the wrist it is the pose's orientation.
    pub fn joint_rotations(&self) -> [Rotation3<f64>; NUM_JOINTS] {
        let m = &self.hand_axes;
        let mut out = [Rotation3::identity(); NUM_JOINTS];
        out[0] = frame_from(&m.column(0).into_owned(), &m.column(1).into_owned());
        for c in 0..5 {
            let base = 1 + 4 * c;
            for seg in 0..4 {
                let k = seg.min(2);
                let along = self.points[base + k + 1] - self.points[base + k];
                // The hinge is square to the bone; the back is square to both.
                let back = along.cross(&self.axes[c][k + 1]);
                out[base + seg] = frame_from(&along, &back);
            }
        }
        out
    }

    /// Per point, the linear (m/s) and angular (rad/s) velocity, camera
    /// frame, of the point and of its [`Kinematics::joint_rotations`] frame
    /// when the parameters move at `rate` (a tangent vector per second).
    pub fn joint_velocities(&self, rate: &PoseDelta) -> [(Vector3<f64>, Vector3<f64>); NUM_JOINTS] {
        let spin = rate.fixed_rows::<3>(ORIENTATION).into_owned();
        std::array::from_fn(|j| {
            let (jac, chain) = self.point_jacobian(j);
            let mut sparse = nalgebra::SVector::<f64, SPARSE_COLUMNS>::zeros();
            sparse
                .fixed_rows_mut::<6>(0)
                .copy_from(&rate.fixed_rows::<6>(0));
            let mut angular = spin;
            if let Some(c) = chain {
                let angles = rate.fixed_rows::<4>(ANGLES + 4 * c);
                sparse.fixed_rows_mut::<4>(6).copy_from(&angles);
                // The frame turns with every angle up to its bone's hinge.
                let bone = ((j - 1) % 4).min(2);
                for m in 0..=bone + 1 {
                    angular += self.axes[c][m] * angles[m];
                }
            }
            (jac * sparse, angular)
        })
    }

    /// The dense 3×26 Jacobian of point j (for tests and tools).
    pub fn dense_point_jacobian(&self, j: usize) -> SMatrix<f64, 3, NUM_PARAMS> {
        densify(self.point_jacobian(j))
    }
}

/// The rotation whose x axis is `along` and whose y axis is `up` made square to it.
pub(crate) fn frame_from(along: &Vector3<f64>, up: &Vector3<f64>) -> Rotation3<f64> {
    let x = along.normalize();
    let y = (up - x * x.dot(up)).normalize();
    Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, x.cross(&y)]))
}

/// A sparse point Jacobian spread over all 26 columns.
pub(super) fn densify(
    (sparse, chain): (SMatrix<f64, 3, SPARSE_COLUMNS>, Option<usize>),
) -> SMatrix<f64, 3, NUM_PARAMS> {
    let mut dense = SMatrix::<f64, 3, NUM_PARAMS>::zeros();
    dense
        .fixed_view_mut::<3, 6>(0, 0)
        .copy_from(&sparse.fixed_view::<3, 6>(0, 0));
    if let Some(c) = chain {
        dense
            .fixed_view_mut::<3, 4>(0, ANGLES + 4 * c)
            .copy_from(&sparse.fixed_view::<3, 4>(0, 6));
    }
    dense
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Camera;
    use crate::model::joints::{Handedness, NUM_ANGLES};
    use crate::model::pose::PoseDelta;
    use approx::assert_relative_eq;
    use nalgebra::UnitQuaternion;
    use rand::{Rng, SeedableRng};

    fn random_pose(rng: &mut impl Rng, hand: &HandGeometry) -> Pose {
        let mut angles = [0.0; NUM_ANGLES];
        for (a, l) in angles.iter_mut().zip(hand.limits.iter()) {
            *a = rng.random_range(l[0] - 0.2..l[1] + 0.2);
        }
        Pose::new(
            Vector3::new(
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
                rng.random_range(0.4..1.2),
            ),
            UnitQuaternion::from_euler_angles(
                rng.random_range(-3.1..3.1),
                rng.random_range(-1.5..1.5),
                rng.random_range(-3.1..3.1),
            ),
            angles,
        )
    }

    #[test]
    fn joint_frames_run_along_the_bones_with_y_out_of_the_back_for_either_hand() {
        for handedness in [Handedness::Right, Handedness::Left] {
            let hand = HandGeometry::from_hand_length(0.185, handedness).unwrap();
            let orientation = UnitQuaternion::from_euler_angles(0.4, -0.3, 1.1);
            let pose = Pose::new(Vector3::new(0.0, 0.0, 0.5), orientation, [0.0; NUM_ANGLES]);
            let mut kin = Kinematics::default();
            kin.update(&hand, &pose);
            let frames = kin.joint_rotations();
            assert_relative_eq!(
                frames[0].matrix(),
                orientation.to_rotation_matrix().matrix(),
                epsilon = 1e-12
            );
            let back = kin.hand_axes().column(1).into_owned();
            // The thumb's back is its nail side, turned from the hand's.
            for j in 5..NUM_JOINTS {
                let r = frames[j].matrix();
                assert_relative_eq!(r.determinant(), 1.0, epsilon = 1e-9);
                assert_relative_eq!(r.transpose() * r, Matrix3::identity(), epsilon = 1e-9);
                let (from, to) = if j % 4 == 0 { (j - 1, j) } else { (j, j + 1) };
                let along = (kin.points[to] - kin.points[from]).normalize();
                assert_relative_eq!(r.column(0).into_owned(), along, epsilon = 1e-9);
                // A flat hand's bones all have their backs on its back.
                assert!(r.column(1).dot(&back) > 0.9, "{handedness:?} point {j}");
            }
        }
    }

    #[test]
    fn joint_velocities_match_finite_differences_of_points_and_frames() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        // Frames built from differences of points lose digits below this.
        let h = 1e-5;
        for trial in 0..40 {
            let handedness = [Handedness::Right, Handedness::Left][trial % 2];
            let hand = super::super::geometry::crooked_hand(&mut rng, handedness);
            let pose = random_pose(&mut rng, &hand);
            let rate = PoseDelta::from_fn(|_, _| rng.random_range(-2.0..2.0));
            let (mut now, mut next) = (Kinematics::default(), Kinematics::default());
            now.update(&hand, &pose);
            next.update(&hand, &pose.retract(&(rate * h)));
            let (frames, later) = (now.joint_rotations(), next.joint_rotations());
            for (j, (linear, angular)) in now.joint_velocities(&rate).iter().enumerate() {
                let moved = (next.points[j] - now.points[j]) / h;
                assert_relative_eq!(*linear, moved, epsilon = 1e-4, max_relative = 1e-4);
                let turned = (later[j] * frames[j].inverse()).scaled_axis() / h;
                assert!(
                    (angular - turned).norm() < 1e-4 * (1.0 + turned.norm()),
                    "point {j}: {angular} against {turned}"
                );
            }
        }
    }

    #[test]
    fn analytic_jacobian_matches_central_differences_at_random_poses() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let cam = Camera {
            distortion: Some([-0.1, 0.02, 0.001, 0.0005]),
            ..Camera::vga()
        };
        let mut kin = Kinematics::default();
        let mut worst = 0.0f64;
        for trial in 0..300 {
            let handedness = if trial % 2 == 0 {
                Handedness::Right
            } else {
                Handedness::Left
            };
            // Two trials in three with a real hand's crooked hinges.
            let hand = if trial % 3 > 0 {
                super::super::geometry::crooked_hand(&mut rng, handedness)
            } else {
                HandGeometry::from_hand_length(rng.random_range(0.14..0.22), handedness).unwrap()
            };
            let pose = random_pose(&mut rng, &hand);
            kin.update(&hand, &pose);
            for j in 0..NUM_JOINTS {
                let dense = kin.dense_point_jacobian(j);
                let (_, pj) = cam.project_with_jacobian(&kin.points[j]);
                let analytic = pj * dense;
                let h = 1e-6;
                for p in 0..NUM_PARAMS {
                    let mut step = PoseDelta::zeros();
                    step[p] = h;
                    let plus = forward_kinematics(&hand, &pose.retract(&step))[j];
                    let minus = forward_kinematics(&hand, &pose.retract(&(-step)))[j];
                    let numeric3 = (plus - minus) / (2.0 * h);
                    assert_relative_eq!(dense.column(p).into_owned(), numeric3, epsilon = 1e-7);
                    let numeric2 = (cam.project(&plus) - cam.project(&minus)) / (2.0 * h);
                    let err = (analytic.column(p) - numeric2).norm();
                    worst = worst.max(err / (1.0 + numeric2.norm()));
                }
            }
        }
        assert!(worst < 1e-5, "worst relative error {worst}");
    }

    #[test]
    fn flexion_bends_toward_the_palm_and_abduction_toward_the_thumb() {
        let hand = HandGeometry::default();
        let open = Pose::new(
            Vector3::zeros(),
            UnitQuaternion::identity(),
            [0.0; NUM_ANGLES],
        );
        let p0 = forward_kinematics(&hand, &open);
        let mut bent = open;
        bent.angles[6] = 0.5; // index PIP
        bent.angles[4] = 0.2; // index abduction
        let p1 = forward_kinematics(&hand, &bent);
        let tip = crate::Joint::IndexTip.index();
        // Palm side is −y in the hand frame; the thumb is on the −z side.
        assert!(p1[tip].y < p0[tip].y - 0.01);
        assert!(p1[tip].z < p0[tip].z - 0.005);
        // A left hand is the mirror image of the right.
        let left = HandGeometry {
            handedness: Handedness::Left,
            ..hand.clone()
        };
        let pl = forward_kinematics(&left, &bent);
        for j in 0..NUM_JOINTS {
            assert_relative_eq!(
                pl[j],
                Vector3::new(p1[j].x, p1[j].y, -p1[j].z),
                epsilon = 1e-12
            );
        }
    }
}
