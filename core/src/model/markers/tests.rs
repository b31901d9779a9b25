use approx::assert_relative_eq;
use nalgebra::{Matrix3, UnitQuaternion};
use rand::{Rng, SeedableRng};

use super::*;
use crate::camera::Camera;
use crate::detect::Glove;
use crate::model::{Handedness, NUM_ANGLES, NUM_PARAMS, Pose, PoseDelta};
use crate::render::{Renderer, random_scene};

fn posed(model: &MarkerModel, hand: &HandGeometry, pose: &Pose) -> Kinematics {
    let mut kin = Kinematics::default();
    kin.update(hand, pose);
    model.place(&mut kin);
    kin
}

/// The frame of the link that carries joint j: the hand's axes for the wrist
/// and the palm points, else its bone, the chain's flexion axis and their cross product.
fn link_frame(kin: &Kinematics, j: usize) -> Matrix3<f64> {
    let joint = Joint::ALL[j];
    match (joint.finger(), joint.segment()) {
        (Some(f), Some(s)) if s > 0 => {
            let bone = (kin.points[j] - kin.points[j - 1]).normalize();
            let flex = kin.chain_axis(f.index(), 1).normalize();
            Matrix3::from_columns(&[bone, flex, bone.cross(&flex)])
        }
        _ => *kin.hand_axes(),
    }
}

#[test]
fn marker_jacobian_matches_central_differences_for_offsets_fixed_on_their_links() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let camera = Camera::vga();
    let mut worst = 0.0f64;
    for trial in 0..60 {
        let handedness = [Handedness::Right, Handedness::Left][trial % 2];
        let hand =
            HandGeometry::from_hand_length(rng.random_range(0.15..0.21), handedness).unwrap();
        let model = Glove::unique().marker_model(&hand, true);
        let mut angles = [0.0; NUM_ANGLES];
        for (a, l) in angles.iter_mut().zip(hand.limits.iter()) {
            *a = rng.random_range(l[0]..l[1]);
        }
        let pose = Pose::new(
            Vector3::new(rng.random_range(-0.1..0.1), 0.0, rng.random_range(0.4..0.8)),
            UnitQuaternion::from_euler_angles(
                rng.random_range(-3.0..3.0),
                rng.random_range(-1.4..1.4),
                rng.random_range(-3.0..3.0),
            ),
            angles,
        );
        let kin = posed(&model, &hand, &pose);
        for j in 0..NUM_JOINTS {
            // The offset as this pose places it, frozen in its link's frame.
            let local = link_frame(&kin, j).transpose() * (kin.markers[j] - kin.points[j]);
            let at = |p: &Pose| {
                let k = posed(&model, &hand, p);
                k.points[j] + link_frame(&k, j) * local
            };
            let analytic = kin.dense_marker_jacobian(j);
            let (_, projection) = camera.project_with_jacobian(&kin.markers[j]);
            let analytic_px = projection * analytic;
            let h = 1e-6;
            for p in 0..NUM_PARAMS {
                let mut step = PoseDelta::zeros();
                step[p] = h;
                let (plus, minus) = (at(&pose.retract(&step)), at(&pose.retract(&(-step))));
                let numeric = (plus - minus) / (2.0 * h);
                assert_relative_eq!(analytic.column(p).into_owned(), numeric, epsilon = 1e-7);
                let numeric_px = (camera.project(&plus) - camera.project(&minus)) / (2.0 * h);
                let err = (analytic_px.column(p) - numeric_px).norm();
                worst = worst.max(err / (1.0 + numeric_px.norm()));
            }
        }
    }
    assert!(worst < 1e-5, "worst relative error {worst}");
}

#[test]
fn markers_on_the_joints_are_the_joints() {
    let hand = HandGeometry::default();
    let pose = random_scene(&hand, &Camera::vga(), 5, 0, 0.0, 0.0).pose;
    let kin = posed(&MarkerModel::on_joints(), &hand, &pose);
    assert_eq!(kin.markers, kin.points);
    assert!(MarkerModel::on_joints().is_on_joints());
    assert!(!Glove::unique().marker_model(&hand, true).is_on_joints());
    assert!(Glove::unique().marker_model(&hand, false).is_on_joints());
}

#[test]
fn the_surface_model_finds_the_rendered_marker_centres_where_the_joints_miss_them() {
    // Clean renders of random poses: the model's points against the
    // centroids of each marker's visible centre paint.
    let (camera, hand) = (Camera::vga(), HandGeometry::default());
    let mut renderer = Renderer::default();
    // The simple glove's wide rings bend with their joint, which the model ignores.
    for (glove, bound_px) in [(Glove::unique(), 0.6), (Glove::simple(), 1.5)] {
        let model = glove.marker_model(&hand, true);
        let (mut model_px, mut joint_px, mut n) = (0.0, 0.0, 0.0);
        for index in 0..12 {
            let scene = random_scene(&hand, &camera, 77, index, 0.0, 0.0);
            let out = renderer
                .render(&camera, &hand, &scene.pose, &glove, &scene.config, 1)
                .unwrap();
            let kin = posed(&model, &hand, &scene.pose);
            // Markers cut by another part of the hand move their centroid.
            for m in out.markers.iter().filter(|m| m.area >= 20) {
                let Some(c) = m.centroid else { continue };
                let c = nalgebra::Vector2::from(c);
                let j = m.joint.index();
                model_px += (camera.project(&kin.markers[j]) - c).norm();
                joint_px += (camera.project(&kin.points[j]) - c).norm();
                n += 1.0;
            }
        }
        let (model_px, joint_px) = (model_px / n, joint_px / n);
        eprintln!(
            "{}: model {model_px:.2} px, joints {joint_px:.2} px",
            glove.name
        );
        assert!(n > 60.0, "{n} markers");
        assert!(model_px < 0.35 * joint_px, "{model_px} vs {joint_px}");
        assert!(model_px < bound_px, "{model_px} px");
    }
}

#[test]
fn a_cap_seen_from_the_side_leans_toward_the_camera_and_sits_behind_the_tip() {
    let radius = 0.007;
    let side = lookup(&cap_table(radius, 0.004), 0.0);
    assert!(side[0] < -0.001 && side[0] > -0.004, "{side:?}");
    assert!(side[1] > 0.3 * radius && side[1] < radius, "{side:?}");
    // Seen end on, the cap is a disc round the tip: no lean.
    let end_on = lookup(&cap_table(radius, 0.004), 1.0);
    assert!(end_on[1].abs() < 1e-9 && end_on[0] < 0.0, "{end_on:?}");
    // A longer cap runs onto the tube and its centre moves back.
    assert!(lookup(&cap_table(radius, 0.012), 0.0)[0] < side[0]);
}
