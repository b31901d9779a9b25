use approx::assert_relative_eq;
use nalgebra::UnitQuaternion;
use rand::{Rng, SeedableRng};

use super::*;
use crate::camera::Camera;
use crate::detect::Glove;
use crate::model::{Handedness, NUM_ANGLES, NUM_PARAMS, Pose, PoseDelta};
use crate::render::{Renderer, random_scene, render_sequence};

fn posed(model: &MarkerModel, hand: &HandGeometry, pose: &Pose) -> Kinematics {
    let mut kin = Kinematics::default();
    kin.update(hand, pose);
    model.place(&mut kin);
    kin
}

#[test]
fn marker_jacobian_matches_central_differences_with_the_offsets_toward_the_camera_turning() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let camera = Camera::vga();
    let (mut worst, mut partly_hidden, mut off_axis) = (0.0f64, 0, 0);
    for trial in 0..60 {
        let handedness = [Handedness::Right, Handedness::Left][trial % 2];
        let hand =
            HandGeometry::from_hand_length(rng.random_range(0.15..0.21), handedness).unwrap();
        let mut model = Glove::unique().marker_model(&hand, true);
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
        // Which part of each ring shows is held while the pose moves.
        model.see_occluders(&hand, &posed(&model, &hand, &pose));
        partly_hidden += model.band_views.iter().filter(|v| (*v)[1] != 0.0).count();
        // Bent rings' paint also lies along their axis.
        off_axis += model.band_views.iter().filter(|v| (*v)[2] != 0.0).count();
        let kin = posed(&model, &hand, &pose);
        for j in 0..NUM_JOINTS {
            let at = |p: &Pose| posed(&model, &hand, p).markers[j];
            let analytic = model.dense_jacobian(&kin, j);
            let h = 1e-6;
            for p in 0..NUM_PARAMS {
                let mut step = PoseDelta::zeros();
                step[p] = h;
                let (plus, minus) = (at(&pose.retract(&step)), at(&pose.retract(&(-step))));
                let numeric = (plus - minus) / (2.0 * h);
                assert_relative_eq!(analytic.column(p).into_owned(), numeric, epsilon = 1e-6);
                let (_, projection) = camera.project_with_jacobian(&kin.markers[j]);
                let numeric_px = (camera.project(&plus) - camera.project(&minus)) / (2.0 * h);
                let err = (projection * analytic.column(p) - numeric_px).norm();
                worst = worst.max(err / (1.0 + numeric_px.norm()));
            }
        }
    }
    assert!(
        partly_hidden > 20,
        "only {partly_hidden} rings partly hidden"
    );
    assert!(
        off_axis > 20,
        "only {off_axis} rings off their joint along the axis"
    );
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
    let (side, _) = lookup(&cap_table(radius, 0.004), 0.0);
    assert!(side[0] < -0.001 && side[0] > -0.004, "{side:?}");
    assert!(side[1] > 0.3 * radius && side[1] < radius, "{side:?}");
    // Seen end on, the cap is a disc round the tip: no lean.
    let (end_on, _) = lookup(&cap_table(radius, 0.004), 1.0);
    assert!(end_on[1].abs() < 1e-9 && end_on[0] < 0.0, "{end_on:?}");
    // A longer cap runs onto the tube and its centre moves back.
    assert!(lookup(&cap_table(radius, 0.012), 0.0).0[0] < side[0]);
}

/// A rendered marker of at least 20 px, for the ring tests.
struct SeenMarker<'a> {
    camera: &'a Camera,
    /// The frame's true pose with every ring taken whole, and with what
    /// hides the rings there found by `seeing`.
    whole: &'a Kinematics,
    seen: &'a Kinematics,
    seeing: &'a MarkerModel,
    joint: usize,
    /// How far its joint is bent, radians (0 for markers not on a ring).
    bend: f64,
    /// The centroid of its paint in the render, pixels.
    centroid: nalgebra::Vector2<f64>,
}

impl SeenMarker<'_> {
    /// Pixels from the paint's centroid to where the model puts the marker.
    fn miss(&self, kin: &Kinematics) -> f64 {
        (self.camera.project(&kin.markers[self.joint]) - self.centroid).norm()
    }
}

/// Calls `visit` with each marker of the glove's test renders, and returns
/// the seeing model as the last frame left it.
fn visit_seen_markers(glove: &Glove, mut visit: impl FnMut(&SeenMarker)) -> MarkerModel {
    let seq = render_sequence(glove, 240, 4, 2);
    let hand = &seq.hand;
    let whole = glove.marker_model(hand, true);
    let mut seeing = whole.clone();
    for (pose, out) in &seq.frames {
        seeing.see_occluders(hand, &posed(&whole, hand, pose));
        let (a, b) = (posed(&whole, hand, pose), posed(&seeing, hand, pose));
        for m in out.markers.iter().filter(|m| m.area >= 20) {
            let j = m.joint.index();
            let bend = match seeing.offsets[j] {
                Offset::Ring { .. } => {
                    let p = &a.points;
                    (p[j] - p[j - 1]).angle(&(p[j + 1] - p[j]))
                }
                _ => 0.0,
            };
            visit(&SeenMarker {
                camera: &seq.camera,
                whole: &a,
                seen: &b,
                seeing: &seeing,
                joint: j,
                bend,
                centroid: nalgebra::Vector2::from(m.centroid.unwrap()),
            });
        }
    }
    seeing
}

#[test]
fn a_ring_cut_by_another_part_of_the_hand_is_placed_at_the_part_still_seen() {
    let (mut whole_px, mut seen_px, mut cut) = (0.0, 0.0, 0);
    visit_seen_markers(&Glove::unique(), |m| {
        let j = m.joint;
        let shown = m.seeing.band_samples_seen[j] as usize;
        let whole = shown == BAND_SAMPLES;
        if (whole && m.bend < MIN_BENT_RING) || shown < MIN_BAND_SAMPLES_SEEN {
            assert_eq!(m.whole.markers[j], m.seen.markers[j]);
            return;
        }
        if whole {
            return; // bent, not cut
        }
        cut += 1;
        whole_px += m.miss(m.whole);
        seen_px += m.miss(m.seen);
    });
    let (whole_px, seen_px) = (whole_px / cut as f64, seen_px / cut as f64);
    eprintln!("{cut} rings cut: {whole_px:.2} px whole, {seen_px:.2} px seen");
    assert!(cut >= 30, "{cut} rings cut");
    assert!(
        seen_px < 0.7 * whole_px,
        "{seen_px:.2} px vs {whole_px:.2} px"
    );
}

#[test]
fn a_bent_ring_is_placed_where_the_paint_on_both_its_bones_shows() {
    // Whole rings at joints bent past 1.2 rad: the straight band's point
    // against the one sampled from the paint on the bent joint. Measured:
    // unique 1.10 → 0.79 px, simple (three bands wide) 2.91 → 1.02 px.
    for (glove, share) in [(Glove::unique(), 0.85), (Glove::simple(), 0.5)] {
        let (mut straight_px, mut bent_px, mut n) = (0.0, 0.0, 0);
        visit_seen_markers(&glove, |m| {
            let j = m.joint;
            if m.bend > 1.2 && m.seeing.band_samples_seen[j] as usize == BAND_SAMPLES {
                straight_px += m.miss(m.whole);
                bent_px += m.miss(m.seen);
                n += 1;
            }
        });
        let (straight_px, bent_px) = (straight_px / n as f64, bent_px / n as f64);
        eprintln!(
            "{}: {n} bent rings, {straight_px:.2} px straight, {bent_px:.2} px bent",
            glove.name
        );
        assert!(n >= 40, "{n} bent rings");
        assert!(
            bent_px < share * straight_px,
            "{bent_px:.2} px vs {straight_px:.2} px"
        );
    }
}

#[test]
fn a_ring_found_mostly_hidden_is_flagged_for_its_centroid_lies_far_from_the_model() {
    let mut px = [(0.0, 0); 2];
    let mut seeing = visit_seen_markers(&Glove::unique(), |m| {
        let flagged = m.seeing.ring_mostly_hidden(m.joint);
        if flagged {
            assert!(matches!(m.seeing.offsets[m.joint], Offset::Ring { .. }));
        }
        let e = &mut px[usize::from(flagged)];
        e.0 += m.miss(m.seen);
        e.1 += 1;
    });
    let [(rest, n_rest), (hidden, n_hidden)] = px;
    let (rest, hidden) = (rest / n_rest as f64, hidden / n_hidden as f64);
    eprintln!("{n_hidden} mostly hidden rings {hidden:.2} px, {n_rest} others {rest:.2} px");
    assert!(n_hidden >= 20, "{n_hidden} rings flagged");
    assert!(hidden > 3.0 * rest, "{hidden:.2} px vs {rest:.2} px");
    seeing.see_whole();
    assert!((0..NUM_JOINTS).all(|j| !seeing.ring_mostly_hidden(j)));
}

#[test]
fn a_ring_seen_whole_from_the_side_shows_the_area_the_model_gives() {
    for glove in [Glove::unique(), Glove::simple()] {
        let seq = render_sequence(&glove, 120, 5, 2);
        let hand = &seq.hand;
        let mut model = glove.marker_model(hand, true);
        let f2 = seq.camera.fx * seq.camera.fy;
        let mut ratios = Vec::new();
        for (pose, out) in &seq.frames {
            let kin = posed(&model, hand, pose);
            model.see_occluders(hand, &kin);
            for m in out.markers.iter().filter(|m| m.area >= 20) {
                if let Some(area) = model.ring_area(m.joint.index(), &kin, 0.6) {
                    ratios.push(f64::from(m.area) / (area * f2));
                }
            }
        }
        ratios.sort_by(f64::total_cmp);
        let median = ratios[ratios.len() / 2];
        eprintln!(
            "{}: {} rings, area over the model's: median {median:.2}",
            glove.name,
            ratios.len()
        );
        assert!(ratios.len() >= 100, "{} rings", ratios.len());
        assert!((0.85..1.2).contains(&median), "{median:.2}");
    }
}
