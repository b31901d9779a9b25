//! A round trip through rendered glove frames: render a short motion, detect
//! the markers, track them with the glove's surface marker model and with
//! markers taken to lie on the joints, and score both against the truth.

use glovetrack_core::detect::{Detector, DetectorConfig, Glove};
use glovetrack_core::model::{MarkerModel, forward_kinematics};
use glovetrack_core::render::{RenderConfig, Renderer};
use glovetrack_core::synth::SynthConfig;
use glovetrack_core::track::{START_SHAPES, Smoothing, track_smoothed};
use glovetrack_core::{Camera, HandGeometry, Label, Observation, Pose, Tracker, TrackerConfig};
use nalgebra::{UnitQuaternion, Vector3};

mod common;
use common::track_rendered;

/// A frame's pose, its detections and the exact projections of the joints
/// whose markers it shows.
type RenderedFrame = (Pose, Vec<Observation>, Vec<Observation>);

/// Frames of the back of the hand turning by `turn` (roll, pitch, yaw)
/// while it closes from open toward relaxed.
fn rendered_frames(turn: [f64; 3], frames: usize) -> Vec<RenderedFrame> {
    let (camera, hand, glove) = (Camera::vga(), HandGeometry::default(), Glove::unique());
    let back = UnitQuaternion::from_basis_unchecked(&[-Vector3::y(), -Vector3::z(), Vector3::x()]);
    let config = RenderConfig {
        noise_sigma: 2.0 / 255.0,
        blur_sigma: 0.5,
        ..RenderConfig::default()
    };
    let mut renderer = Renderer::default();
    let mut detector = Detector::new(&glove, DetectorConfig::default()).unwrap();
    (0..frames)
        .map(|i| {
            let s = i as f64 / frames as f64;
            let orientation =
                UnitQuaternion::from_euler_angles(turn[0] * s, turn[1] * s, turn[2] * s) * back;
            let angles =
                std::array::from_fn(|k| START_SHAPES[0][k] * (1.0 - s) + START_SHAPES[1][k] * s);
            let pose = Pose::new(Vector3::new(0.01, 0.07, 0.55), orientation, angles);
            let out = renderer
                .render(&camera, &hand, &pose, &glove, &config, i as u64)
                .unwrap();
            let found = detector.detect(&out.image.view());
            let exact = out
                .markers
                .iter()
                .filter(|m| m.area >= 20)
                .map(|m| Observation {
                    label: Label::Joint(m.joint),
                    u: m.projected[0],
                    v: m.projected[1],
                    score: 1.0,
                    area: 0.0,
                })
                .collect();
            let detected = found.iter().map(|c| c.observation()).collect();
            (pose, detected, exact)
        })
        .collect()
}

/// Mean per-joint error of tracking the detections (or the exact points)
/// of `frames` with markers at `markers`, metres.
fn mpjpe(frames: &[RenderedFrame], markers: MarkerModel, exact: bool) -> f64 {
    let hand = HandGeometry::default();
    let mut tracker = Tracker::new(Camera::vga(), hand.clone(), TrackerConfig::default());
    tracker.set_marker_model(markers);
    let mut total = 0.0;
    for (i, (pose, detected, exact_points)) in frames.iter().enumerate() {
        let observations = if exact { exact_points } else { detected };
        let d = tracker.track(i as f64 / 30.0, observations);
        let truth = forward_kinematics(&hand, pose);
        total += truth
            .iter()
            .zip(d.joints)
            .map(|(t, p)| (t - Vector3::from(p)).norm())
            .sum::<f64>();
    }
    total / (21 * frames.len()) as f64
}

#[test]
fn surface_markers_track_rendered_frames_far_better_than_markers_on_the_joints() {
    let hand = HandGeometry::default();
    for turn in [[0.3, 0.0, 0.2], [-0.2, 0.4, 0.0]] {
        let frames = rendered_frames(turn, 8);
        let surface = mpjpe(&frames, Glove::unique().marker_model(&hand, true), false);
        let joints = mpjpe(&frames, MarkerModel::on_joints(), false);
        let exact = mpjpe(&frames, MarkerModel::on_joints(), true);
        eprintln!(
            "turn {turn:?}: surface markers {:.1} mm, markers on the joints {:.1} mm, exact {:.1} mm",
            1e3 * surface,
            1e3 * joints,
            1e3 * exact
        );
        assert!(surface < 0.3 * joints, "{surface} vs {joints}");
        // What is left is detection and the model's approximations: millimetres.
        assert!(surface < exact + 0.004, "{surface} vs exact {exact}");
    }
}

#[test]
fn a_smoothed_track_of_surface_markers_reports_its_residual_against_the_surface_points() {
    let hand = HandGeometry::default();
    let frames = rendered_frames([0.3, 0.0, 0.2], 8);
    let mut setup = Tracker::new(Camera::vga(), hand.clone(), TrackerConfig::default());
    setup.set_marker_model(Glove::unique().marker_model(&hand, true));
    let observed: Vec<(f64, Vec<Observation>)> = frames
        .iter()
        .enumerate()
        .map(|(i, (_, detected, _))| (i as f64 / 30.0, detected.clone()))
        .collect();
    let mut causal = setup.fresh();
    let causal_rms: Vec<f64> = observed
        .iter()
        .map(|(t, o)| causal.track(*t, o).quality.rms_px)
        .collect();
    let smoothed = track_smoothed(&setup, &observed);
    let mean = |v: &mut dyn Iterator<Item = f64>| v.sum::<f64>() / frames.len() as f64;
    let (c, s) = (
        mean(&mut causal_rms.iter().copied()),
        mean(&mut smoothed.iter().map(|d| d.quality.rms_px)),
    );
    // Measured against the joints instead, the surface offsets (3-6 px) would dominate.
    assert!(s < c + 1.0, "smoothed RMS {s} px vs causal {c} px");
}

#[test]
fn a_hand_riding_its_own_velocity_away_is_brought_back_to_the_depth_its_rings_give() {
    // Seed 1002 as `synth --images` renders it, 640×480: from frame 118
    // eight markers explain a pose that drifts away along the view ray, up
    // to 18 % too far at a fraction of a pixel RMS. The rings' areas say
    // how far the hand is. Measured over the 140 frames: 11.9 mm with the
    // check, 15.0 mm without.
    let config = SynthConfig {
        frames: 140,
        seed: 1002,
        ..SynthConfig::default()
    };
    let error = |change: fn(&mut TrackerConfig)| {
        let mut tracker = TrackerConfig::default();
        change(&mut tracker);
        let frame_seed = |i: usize| 1002 ^ ((i as u64) << 20);
        track_rendered(&config, frame_seed, Smoothing::Steadied, tracker).mpjpe_mm
    };
    let checked = error(|_| {});
    let unchecked = error(|c| c.status.ring_size_tolerance = 0.0);
    // An area scale that means nothing turns the check off too.
    assert_eq!(error(|c| c.status.ring_area_scale = 0.0), unchecked);
    eprintln!("{checked:.1} mm with the size check, {unchecked:.1} mm without");
    assert!(
        checked < 0.8 * unchecked,
        "{checked:.1} mm with the size check, {unchecked:.1} mm without"
    );
}
