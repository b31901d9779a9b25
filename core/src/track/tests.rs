use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::model::{Handedness, MarkerKind, NUM_ANGLES};

/// A smooth path: the hand turns and travels while it closes and opens.
fn path(i: usize, fps: f64) -> Pose {
    let t = i as f64 / fps;
    let base = UnitQuaternion::from_basis_unchecked(&[-Vector3::y(), -Vector3::z(), Vector3::x()]);
    let turn = UnitQuaternion::from_euler_angles(
        0.5 * (1.1 * t).sin(),
        0.6 * (0.7 * t).sin(),
        0.4 * (0.9 * t).cos(),
    );
    let blend = 0.5 - 0.5 * (1.3 * t).cos();
    let mut angles = [0.0; NUM_ANGLES];
    for (k, a) in angles.iter_mut().enumerate() {
        *a = START_SHAPES[0][k] * (1.0 - blend) + START_SHAPES[2][k] * blend * 0.8;
    }
    Pose::new(
        Vector3::new(
            0.05 * (0.8 * t).sin(),
            0.03 * (1.2 * t).cos(),
            0.55 + 0.05 * (0.5 * t).sin(),
        ),
        turn * base,
        angles,
    )
}

fn markers(
    hand: &HandGeometry,
    camera: &Camera,
    pose: &Pose,
    noise: f64,
    rng: &mut impl Rng,
) -> Vec<Observation> {
    forward_kinematics(hand, pose)
        .iter()
        .enumerate()
        .map(|(j, p)| {
            let uv = camera.project(p);
            Observation {
                label: Label::Joint(Joint::ALL[j]),
                u: uv.x + noise * rng.random_range(-1.0..1.0),
                v: uv.y + noise * rng.random_range(-1.0..1.0),
                score: 1.0,
                area: 0.0,
            }
        })
        .collect()
}

fn mpjpe(d: &Descriptor, hand: &HandGeometry, truth: &Pose) -> f64 {
    let want = forward_kinematics(hand, truth);
    (0..NUM_JOINTS)
        .map(|j| (Vector3::from(d.joints[j]) - want[j]).norm())
        .sum::<f64>()
        / NUM_JOINTS as f64
}

#[test]
fn exact_markers_are_tracked_to_sub_millimetre_error_for_both_hands() {
    for handedness in [Handedness::Right, Handedness::Left] {
        let hand = HandGeometry::from_hand_length(0.18, handedness).unwrap();
        let camera = Camera::vga();
        let mut tracker = Tracker::new(camera.clone(), hand.clone(), TrackerConfig::default());
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut total = 0.0;
        for i in 0..90 {
            let truth = path(i, 30.0);
            let d = tracker.track(
                i as f64 / 30.0,
                &markers(&hand, &camera, &truth, 0.0, &mut rng),
            );
            assert_eq!(d.frame, i as u64);
            assert_eq!(d.status, Status::Tracking, "frame {i}: {:?}", d.quality);
            total += mpjpe(&d, &hand, &truth);
        }
        assert!(
            total / 90.0 < 1e-3,
            "{handedness:?}: mean MPJPE {} m",
            total / 90.0
        );
    }
}

#[test]
fn a_spurious_candidate_far_from_the_hand_is_not_chosen() {
    let hand = HandGeometry::default();
    let camera = Camera::vga();
    let mut tracker = Tracker::new(camera.clone(), hand.clone(), TrackerConfig::default());
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for i in 0..30 {
        let truth = path(i, 30.0);
        let mut obs = markers(&hand, &camera, &truth, 0.5, &mut rng);
        let real = obs[8];
        obs.push(Observation {
            u: real.u + 60.0,
            v: real.v - 40.0,
            ..real
        });
        let d = tracker.track(i as f64 / 30.0, &obs);
        // The real marker is the one fitted (in 3D a first frame may still
        // take the mirror-image tilt of a flat hand: that is not the point here).
        let [u, v] = d.projected[8];
        assert!(
            (u - real.u).hypot(v - real.v) < 4.0,
            "frame {i}: index tip at ({u}, {v}), real ({}, {})",
            real.u,
            real.v
        );
        assert!(d.used.contains(&Joint::IndexTip));
    }
}

#[test]
fn a_frame_without_markers_still_yields_a_flagged_prediction() {
    let hand = HandGeometry::default();
    let camera = Camera::vga();
    let mut tracker = Tracker::new(camera.clone(), hand.clone(), TrackerConfig::default());
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for i in 0..10 {
        tracker.track(
            i as f64 / 30.0,
            &markers(&hand, &camera, &path(i, 30.0), 0.0, &mut rng),
        );
    }
    let d = tracker.track(10.0 / 30.0, &[]);
    assert_eq!(d.status, Status::Uncertain);
    assert!(d.used.is_empty() && d.missing.len() == NUM_JOINTS);
    assert!(mpjpe(&d, &hand, &path(10, 30.0)) < 0.01);
    // After a long silence the track is lost and restarts cleanly.
    let d = tracker.track(5.0, &[]);
    assert_eq!(d.status, Status::Lost);
    let d = tracker.track(
        5.1,
        &markers(&hand, &camera, &path(20, 30.0), 0.0, &mut rng),
    );
    assert_eq!(d.status, Status::Tracking);
    assert!(mpjpe(&d, &hand, &path(20, 30.0)) < 0.005);
    // A fresh tracker with nothing at all reports lost.
    let mut fresh = Tracker::new(camera, hand, TrackerConfig::default());
    assert_eq!(fresh.track(0.0, &[]).status, Status::Lost);
}

#[test]
fn the_tracker_survives_a_round_trip_through_json() {
    let hand = HandGeometry::default();
    let camera = Camera::vga();
    let mut tracker = Tracker::new(camera.clone(), hand.clone(), TrackerConfig::default());
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for i in 0..5 {
        tracker.track(
            i as f64 / 30.0,
            &markers(&hand, &camera, &path(i, 30.0), 0.0, &mut rng),
        );
    }
    let mut copy: Tracker =
        serde_json::from_str(&serde_json::to_string(&tracker).unwrap()).unwrap();
    let obs = markers(&hand, &camera, &path(5, 30.0), 0.0, &mut rng);
    let a = tracker.track(5.0 / 30.0, &obs);
    let b = copy.track(5.0 / 30.0, &obs);
    assert_eq!(a.joints, b.joints);
}

#[test]
fn a_forced_failure_is_recovered_within_a_few_frames() {
    let hand = HandGeometry::default();
    let camera = Camera::vga();
    let mut tracker = Tracker::new(camera.clone(), hand.clone(), TrackerConfig::default());
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for i in 0..20 {
        tracker.track(
            i as f64 / 30.0,
            &markers(&hand, &camera, &path(i, 30.0), 0.0, &mut rng),
        );
    }
    // Three frames of scrambled labels drag the fit somewhere wrong.
    for i in 20..23 {
        let mut obs = markers(&hand, &camera, &path(i, 30.0), 0.0, &mut rng);
        let uv: Vec<(f64, f64)> = obs.iter().map(|o| (o.u, o.v)).collect();
        for (k, o) in obs.iter_mut().enumerate() {
            (o.u, o.v) = uv[(k * 7 + 3) % uv.len()];
        }
        let d = tracker.track(i as f64 / 30.0, &obs);
        assert_ne!(
            d.status,
            Status::Tracking,
            "frame {i}: scrambled markers cannot be tracked"
        );
    }
    let recovered = (23..33).find(|&i| {
        let truth = path(i, 30.0);
        let d = tracker.track(
            i as f64 / 30.0,
            &markers(&hand, &camera, &truth, 0.0, &mut rng),
        );
        d.status == Status::Tracking && mpjpe(&d, &hand, &truth) < 0.002
    });
    assert!(
        matches!(recovered, Some(i) if i <= 25),
        "recovered at {recovered:?}"
    );
}

#[test]
fn the_first_frame_is_placed_from_scratch_in_any_orientation() {
    let hand = HandGeometry::default();
    let camera = Camera::vga();
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let mut good = 0;
    for trial in 0..12 {
        let mut truth = path(trial * 7, 30.0);
        // Turn the hand well away from the usual back-to-camera view.
        truth.orientation = UnitQuaternion::from_euler_angles(
            rng.random_range(-1.2..1.2),
            rng.random_range(-1.2..1.2),
            rng.random_range(-3.1..3.1),
        ) * truth.orientation;
        let mut tracker = Tracker::new(camera.clone(), hand.clone(), TrackerConfig::default());
        let d = tracker.track(0.0, &markers(&hand, &camera, &truth, 0.0, &mut rng));
        assert!(
            d.quality.rms_px < 1.0,
            "trial {trial}: rms {}",
            d.quality.rms_px
        );
        good += usize::from(mpjpe(&d, &hand, &truth) < 0.005);
    }
    // A single view can leave a flat hand's tilt ambiguous; most are exact.
    assert!(good >= 9, "{good}/12 placed within 5 mm");
}

/// Mean MPJPE of descriptors against their truth poses, metres.
fn mean_mpjpe(descriptors: &[Descriptor], hand: &HandGeometry, truth: &[Pose]) -> f64 {
    descriptors
        .iter()
        .zip(truth)
        .map(|(d, p)| mpjpe(d, hand, p))
        .sum::<f64>()
        / descriptors.len() as f64
}

#[test]
fn smoothing_a_noisy_recording_beats_the_causal_track() {
    let hand = HandGeometry::from_hand_length(0.18, Handedness::Right).unwrap();
    let camera = Camera::vga();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let truth: Vec<Pose> = (0..120).map(|i| path(i, 30.0)).collect();
    let frames: Vec<(f64, Vec<Observation>)> = truth
        .iter()
        .enumerate()
        .map(|(i, p)| (i as f64 / 30.0, markers(&hand, &camera, p, 3.0, &mut rng)))
        .collect();
    let config = TrackerConfig::default();
    let mut tracker = Tracker::new(camera.clone(), hand.clone(), config.clone());
    let smoothed = track_smoothed(&tracker, &frames);
    let causal: Vec<Descriptor> = frames.iter().map(|(t, o)| tracker.track(*t, o)).collect();
    assert_eq!(smoothed.len(), frames.len());
    for (i, d) in smoothed.iter().enumerate() {
        assert_eq!((d.frame, d.t), (i as u64, frames[i].0));
        assert!(
            d.quality.rms_px > 0.0 && d.quality.rms_px < 10.0,
            "{:?}",
            d.quality
        );
    }
    let (c, s) = (
        mean_mpjpe(&causal, &hand, &truth),
        mean_mpjpe(&smoothed, &hand, &truth),
    );
    assert!(s < 0.95 * c, "smoothed {s} m vs causal {c} m");
}

#[test]
fn smoothing_keeps_the_pass_that_holds_the_hand_when_the_other_loses_it() {
    let hand = HandGeometry::from_hand_length(0.18, Handedness::Right).unwrap();
    let camera = Camera::vga();
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let truth: Vec<Pose> = (0..40).map(|i| path(i, 30.0)).collect();
    let mut frames: Vec<(f64, Vec<Observation>)> = truth
        .iter()
        .enumerate()
        .map(|(i, p)| (i as f64 / 30.0, markers(&hand, &camera, p, 0.0, &mut rng)))
        .collect();
    // The last frames have no markers: the backward pass starts blind there.
    for f in frames.iter_mut().skip(36) {
        f.1.clear();
    }
    let setup = Tracker::new(camera, hand.clone(), TrackerConfig::default());
    let smoothed = track_smoothed(&setup, &frames);
    for (i, d) in smoothed.iter().enumerate().take(30) {
        assert_eq!(d.status, Status::Tracking, "frame {i}");
        assert!(mpjpe(d, &hand, &truth[i]) < 2e-3, "frame {i}");
    }
    assert_ne!(smoothed[39].status, Status::Tracking);
}

/// Tracks `frames` frames of [`path`] seen with `noise` px of noise on the
/// markers of `truth`, by a tracker that knows `known`; returns the tracker
/// and the mean MPJPE against `truth`, metres.
fn track_path(
    truth: &HandGeometry,
    known: HandGeometry,
    config: TrackerConfig,
    noise: f64,
    frames: usize,
) -> (Tracker, f64) {
    let camera = Camera::vga();
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let mut tracker = Tracker::new(camera.clone(), known, config);
    let total: f64 = (0..frames)
        .map(|i| {
            let pose = path(i, 30.0);
            let d = tracker.track(
                i as f64 / 30.0,
                &markers(truth, &camera, &pose, noise, &mut rng),
            );
            mpjpe(&d, truth, &pose)
        })
        .sum();
    (tracker, total / frames as f64)
}

/// Another person's hand: the default one with its palm and bones stretched
/// by up to 7 %, at the same length.
fn another_hand() -> HandGeometry {
    let mut rng = ChaCha8Rng::seed_from_u64(32);
    let factors = std::array::from_fn(|_| 1.0 + rng.random_range(-0.07..0.07));
    HandGeometry {
        proportions: crate::model::Proportions::Measured,
        ..HandGeometry::from_hand_length(0.18, Handedness::Right)
            .unwrap()
            .with_proportions(&factors)
    }
}

#[test]
fn an_assumed_hand_learns_its_proportions_from_exact_markers() {
    let truth = another_hand();
    let assumed = HandGeometry::from_hand_length(truth.hand_length(), Handedness::Right).unwrap();
    let mut fixed = TrackerConfig::default();
    fixed.proportions.learn = false;
    let (_, kept) = track_path(&truth, assumed.clone(), fixed, 0.0, 240);
    let (tracker, learned) =
        track_path(&truth, assumed.clone(), TrackerConfig::default(), 0.0, 240);
    assert_eq!(
        tracker.hand().proportions,
        crate::model::Proportions::Learned
    );
    assert!(
        tracker.hand().largest_bone_difference(&truth)
            < 0.5 * assumed.largest_bone_difference(&truth),
        "bones off by {} m, assumed {} m",
        tracker.hand().largest_bone_difference(&truth),
        assumed.largest_bone_difference(&truth)
    );
    assert!((tracker.hand().hand_length() - truth.hand_length()).abs() < 1e-9);
    assert!(
        learned < 0.7 * kept,
        "MPJPE learned {learned} m, assumed {kept} m"
    );
}

#[test]
fn measured_hands_and_noisy_markers_leave_the_proportions_as_they_are() {
    let truth = another_hand();
    let (tracker, _) = track_path(&truth, truth.clone(), TrackerConfig::default(), 0.0, 120);
    assert_eq!(tracker.hand(), &truth);
    let assumed = HandGeometry::from_hand_length(truth.hand_length(), Handedness::Right).unwrap();
    let (tracker, _) = track_path(&truth, assumed.clone(), TrackerConfig::default(), 2.0, 120);
    assert_eq!(tracker.hand(), &assumed);
}

/// The recording of `truth` at 30 frames per second, its markers with
/// `noise` pixels of Gaussian noise.
fn recorded(
    hand: &HandGeometry,
    camera: &Camera,
    truth: &[Pose],
    noise: f64,
    seed: u64,
) -> Vec<(f64, Vec<Observation>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    truth
        .iter()
        .enumerate()
        .map(|(i, p)| (i as f64 / 30.0, markers(hand, camera, p, noise, &mut rng)))
        .collect()
}

/// The default tuning with the angles left as tracked.
fn without_angle_smoothing() -> TrackerConfig {
    let mut config = TrackerConfig::default();
    config.angles.enabled = false;
    config
}

#[test]
fn steadying_the_depth_helps_a_noisy_recording_and_leaves_an_exact_one_be() {
    let hand = HandGeometry::from_hand_length(0.18, Handedness::Right).unwrap();
    let camera = Camera::vga();
    let truth: Vec<Pose> = (0..150).map(|i| path(i, 30.0)).collect();
    // Only the depth moves, so the image must stay.
    let setup = Tracker::new(camera.clone(), hand.clone(), without_angle_smoothing());
    for (noise, seed) in [(2.0, 41), (0.0, 42)] {
        let frames = recorded(&hand, &camera, &truth, noise, seed);
        let causal = track_recording(&setup, &frames, Smoothing::Causal);
        let steadied = track_recording(&setup, &frames, Smoothing::Steadied);
        let (c, s) = (
            mean_mpjpe(&causal, &hand, &truth),
            mean_mpjpe(&steadied, &hand, &truth),
        );
        for (a, b) in causal.iter().zip(&steadied) {
            // The hand moves along its view ray: its image barely changes.
            let moved = a
                .projected
                .iter()
                .zip(&b.projected)
                .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]));
            assert!(moved.fold(0.0, f64::max) < 3.0, "frame {}", a.frame);
            assert!(
                b.quality.rms_px < a.quality.rms_px + 1.0,
                "frame {}",
                a.frame
            );
        }
        if noise > 0.0 {
            assert!(s < 0.9 * c, "steadied {s} m vs causal {c} m");
        } else {
            assert!(
                (s - c).abs() < 2e-4,
                "steadied {s} m vs causal {c} m on exact markers"
            );
        }
    }
}

#[test]
fn steadying_the_angles_helps_a_recording_with_hidden_markers_and_leaves_an_exact_one_be() {
    // A synthetic tour of shapes, 90 frames (seed 1301: not a measured set).
    let recording = |occlusion: bool| {
        let seq = crate::synth::generate(&crate::synth::SynthConfig {
            frames: 90,
            seed: 1301,
            occlusion,
            ..Default::default()
        })
        .unwrap();
        let hand = seq.hand.geometry().unwrap();
        let frames: Vec<(f64, Vec<Observation>)> =
            seq.frames.iter().map(|f| (f.t, f.observations())).collect();
        let truth: Vec<Pose> = seq
            .frames
            .iter()
            .map(|f| f.truth.as_ref().unwrap().params.unwrap().to_pose())
            .collect();
        (seq.camera, hand, frames, truth)
    };
    for occlusion in [true, false] {
        let (camera, hand, frames, truth) = recording(occlusion);
        let setup = Tracker::new(camera.clone(), hand.clone(), TrackerConfig::default());
        let held = Tracker::new(camera, hand.clone(), without_angle_smoothing());
        let steadied = track_recording(&setup, &frames, Smoothing::Steadied);
        assert!(steadied.iter().all(|d| d.quality.angle_sd.is_some()));
        let (s, h) = (
            mean_mpjpe(&steadied, &hand, &truth),
            mean_mpjpe(
                &track_recording(&held, &frames, Smoothing::Steadied),
                &hand,
                &truth,
            ),
        );
        if occlusion {
            // Hidden points are carried across from the frames that saw them.
            assert!(s < 0.9 * h, "angles steadied {s} m vs held {h} m");
        } else {
            assert!(
                (s - h).abs() < 2e-4,
                "angles steadied {s} m vs held {h} m on exact markers"
            );
        }
    }
}

#[test]
fn a_fit_left_far_above_the_frames_noise_is_flagged_uncertain() {
    let hand = HandGeometry::default();
    let camera = Camera::vga();
    // Markers 0.2 px from their joints teach the noise estimate; then one
    // frame's markers are each thrown up to 4 px off, which no pose
    // explains. Its RMS stays below `uncertain_rms_mm` (about 1 mm per
    // pixel here), so only the noise ratio can tell.
    let status_of_the_thrown_frame = |uncertain_noise_ratio: f64| {
        let config = TrackerConfig {
            status: StatusConfig {
                uncertain_noise_ratio,
                ..StatusConfig::default()
            },
            ..TrackerConfig::default()
        };
        let mut tracker = Tracker::new(camera.clone(), hand.clone(), config);
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        for i in 0..30 {
            let d = tracker.track(
                i as f64 / 30.0,
                &markers(&hand, &camera, &path(i, 30.0), 0.2, &mut rng),
            );
            assert_eq!(d.status, Status::Tracking, "frame {i}");
        }
        let d = tracker.track(
            30.0 / 30.0,
            &markers(&hand, &camera, &path(30, 30.0), 4.0, &mut rng),
        );
        let rms_mm = d.quality.rms_px * 1e3 * d.params.position[2] / camera.fx;
        assert!(
            rms_mm < StatusConfig::default().uncertain_rms_mm,
            "RMS {rms_mm:.1} mm"
        );
        d.status
    };
    assert_eq!(status_of_the_thrown_frame(4.0), Status::Uncertain);
    assert_eq!(status_of_the_thrown_frame(f64::INFINITY), Status::Tracking);
}

#[test]
fn a_hand_seen_by_too_few_markers_does_not_run_on_at_its_last_speed() {
    let hand = HandGeometry::default();
    let camera = Camera::vga();
    // The hand comes toward the camera at 0.6 m/s, then stops where only
    // four markers show.
    let at = |i: usize| {
        let mut pose = path(0, 30.0);
        pose.position.z -= 0.02 * i.min(15) as f64;
        pose
    };
    let few = [
        Joint::ThumbCmc,
        Joint::ThumbMcp,
        Joint::IndexPip,
        Joint::IndexDip,
    ];
    let depth_error = |uncertain_velocity_keep: f64| {
        let mut config = TrackerConfig {
            prediction: PredictionConfig {
                uncertain_velocity_keep,
                ..PredictionConfig::default()
            },
            ..TrackerConfig::default()
        };
        // The hidden fingers stay open here: curled, they would move the
        // depth that four markers give, whatever the speed.
        config.fit.stabilisers.hidden_curl = 0.0;
        let mut tracker = Tracker::new(camera.clone(), hand.clone(), config);
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut d = None;
        for i in 0..30 {
            let mut seen = markers(&hand, &camera, &at(i), 0.0, &mut rng);
            if i > 15 {
                seen.retain(|o| matches!(o.label, Label::Joint(j) if few.contains(&j)));
            }
            d = Some(tracker.track(i as f64 / 30.0, &seen));
        }
        let d = d.unwrap();
        assert_eq!(d.status, Status::Uncertain);
        (d.params.position[2] - at(29).position.z).abs()
    };
    let (carried, stopped) = (depth_error(1.0), depth_error(0.0));
    assert!(
        stopped < 0.5 * carried && stopped < 0.02,
        "depth {:.1} mm off when the speed is dropped, {:.1} mm when carried on",
        1e3 * stopped,
        1e3 * carried
    );
}

/// MPJPE over a short path of surface markers at their true places, each
/// moved `shift(j)` px along u, tracked under `config`.
fn error_with_markers_shifted(config: TrackerConfig, shift: impl Fn(usize) -> f64) -> f64 {
    let (camera, hand) = (Camera::vga(), HandGeometry::default());
    let model = crate::detect::Glove::unique().marker_model(&hand, true);
    let mut tracker = Tracker::new(camera.clone(), hand.clone(), config);
    tracker.set_marker_model(model.clone());
    let mut total = 0.0;
    for i in 0..30 {
        let pose = path(i, 30.0);
        let mut kin = Kinematics::default();
        kin.update(&hand, &pose);
        model.place(&mut kin);
        let observations: Vec<Observation> = (0..NUM_JOINTS)
            .map(|j| {
                let uv = camera.project(&kin.markers[j]);
                Observation {
                    label: Label::Joint(Joint::ALL[j]),
                    u: uv.x + shift(j),
                    v: uv.y,
                    score: 1.0,
                    area: 0.0,
                }
            })
            .collect();
        let d = tracker.track(i as f64 / 30.0, &observations);
        total += mpjpe(&d, &hand, &pose);
    }
    total / 30.0
}

/// [`error_with_markers_shifted`] with the `weight` a tracker setting names
/// at 1 and at its default: (at 1, at the default).
fn errors_at_weight_one_and_default(
    weight: fn(&mut TrackerConfig) -> &mut f64,
    shift: impl Fn(usize) -> f64 + Copy,
) -> (f64, f64) {
    let error = |value: f64| {
        let mut config = TrackerConfig::default();
        *weight(&mut config) = value;
        error_with_markers_shifted(config, shift)
    };
    (error(1.0), error(*weight(&mut TrackerConfig::default())))
}

#[test]
fn a_wrist_band_pulled_by_the_light_moves_the_hand_less_than_its_rings_would() {
    // The band's centroid 3 px off across the forearm (toward the light).
    let (full, weighed) = errors_at_weight_one_and_default(
        |c| &mut c.correspondence.image_wrist_weight,
        |j| if j == 0 { 3.0 } else { 0.0 },
    );
    // Measured: 1.16 mm weighed, 1.91 mm at full weight.
    assert!(
        weighed < 0.8 * full,
        "{:.2} mm weighed, {:.2} mm at full weight",
        1e3 * weighed,
        1e3 * full
    );
}

#[test]
fn rings_that_stray_from_their_paint_move_the_palm_less_when_its_discs_weigh_more() {
    // Every PIP, DIP and thumb MCP/IP ring 3 px off, as bent rings' are.
    let ring = |j: usize| matches!(Joint::ALL[j].segment(), Some(1 | 2));
    let (even, weighed) = errors_at_weight_one_and_default(
        |c| &mut c.correspondence.image_disc_weight,
        |j| if ring(j) { 3.0 } else { 0.0 },
    );
    // Measured: 5.16 mm weighed, 10.14 mm weighed as rings.
    assert!(
        weighed < 0.8 * even,
        "{:.2} mm with the discs weighed, {:.2} mm weighed as rings",
        1e3 * weighed,
        1e3 * even
    );
}

/// Mean error of the points the tracker had no marker for, tracking every
/// frame's detections with `config`, metres.
fn hidden_point_error(
    glove: &crate::detect::Glove,
    seq: &crate::render::RenderedSequence,
    detections: &[Vec<Observation>],
    config: TrackerConfig,
) -> f64 {
    let mut tracker = Tracker::new(seq.camera.clone(), seq.hand.clone(), config);
    tracker.set_marker_model(glove.marker_model(&seq.hand, true));
    let (mut sum, mut count) = (0.0, 0);
    for (i, ((pose, _), seen)) in seq.frames.iter().zip(detections).enumerate() {
        let d = tracker.track(i as f64 / 30.0, seen);
        let want = forward_kinematics(&seq.hand, pose);
        for j in Joint::ALL.into_iter().filter(|j| !d.used.contains(j)) {
            sum += (Vector3::from(d.joints[j.index()]) - want[j.index()]).norm();
            count += 1;
        }
    }
    sum / count.max(1) as f64
}

/// Mean error of the points without a marker over `seeds` renders of
/// `frames` frames in `glove`, tracked from their detections with the
/// hidden-finger pull at its default and off: (curled, held as last seen).
fn hidden_point_errors(glove: &crate::detect::Glove, seeds: u64, frames: usize) -> (f64, f64) {
    let mut detector =
        crate::detect::Detector::new(glove, crate::detect::DetectorConfig::default()).unwrap();
    let (mut curled, mut held) = (0.0, 0.0);
    for seed in 1..=seeds {
        let seq = crate::render::render_sequence(glove, frames, seed, 1);
        let detections: Vec<Vec<Observation>> = seq
            .frames
            .iter()
            .map(|(_, out)| {
                detector
                    .detect(&out.image.view())
                    .iter()
                    .map(|c| c.observation())
                    .collect()
            })
            .collect();
        let error = |hidden_curl: f64| {
            let mut config = TrackerConfig::default();
            config.fit.stabilisers.hidden_curl = hidden_curl;
            hidden_point_error(glove, &seq, &detections, config)
        };
        curled += error(TrackerConfig::default().fit.stabilisers.hidden_curl) / seeds as f64;
        held += error(0.0) / seeds as f64;
    }
    (curled, held)
}

/// Asserts that curling the hidden fingers puts the points without a
/// marker at least 15 % nearer than holding them as last seen.
fn assert_curling_finds_hidden_points(glove: &crate::detect::Glove, seeds: u64, frames: usize) {
    let (curled, held) = hidden_point_errors(glove, seeds, frames);
    assert!(
        curled < 0.85 * held,
        "points without a marker {:.1} mm off curled, {:.1} mm held",
        1e3 * curled,
        1e3 * held
    );
}

#[test]
fn fingers_a_render_hides_are_found_curled_rather_than_as_last_seen() {
    // Measured: 13.7 mm curled, 21.2 mm held as last seen.
    assert_curling_finds_hidden_points(&crate::detect::Glove::unique(), 4, 150);
}

#[test]
fn fingers_a_simple_glove_render_hides_are_found_curled_too() {
    // Its markers name only their finger, yet in an image a finger that
    // shows no ring beyond its MCP is as likely curled as on the unique
    // glove. Measured: 12.7 mm curled, 21.7 mm held as last seen.
    assert_curling_finds_hidden_points(&crate::detect::Glove::simple(), 4, 60);
}

#[test]
fn a_hand_in_lasting_trouble_is_not_searched_for_from_scratch_on_every_frame() {
    // Markers 12 px off at random keep every frame's RMS above the trouble line.
    let hand = HandGeometry::default();
    let camera = Camera::vga();
    let run = |max_search_wait: u32| {
        let mut config = TrackerConfig::default();
        config.status.max_search_wait = max_search_wait;
        let mut tracker = Tracker::new(camera.clone(), hand.clone(), config);
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let (mut iterations, mut error) = (0, 0.0);
        for i in 0..60 {
            let pose = path(i, 30.0);
            let seen = markers(&hand, &camera, &pose, 12.0, &mut rng);
            let d = tracker.track(i as f64 / 30.0, &seen);
            iterations += d.quality.iterations;
            error += mpjpe(&d, &hand, &pose) / 60.0;
        }
        (iterations, error)
    };
    let (waiting, searching) = (run(StatusConfig::default().max_search_wait), run(0));
    // Measured: 33 735 iterations against 94 026, 70.3 mm against 70.8 mm.
    assert!(
        waiting.0 < searching.0 / 2 && waiting.1 < 1.1 * searching.1,
        "{} iterations and {:.1} mm waiting, {} and {:.1} mm searching every frame",
        waiting.0,
        1e3 * waiting.1,
        searching.0,
        1e3 * searching.1
    );
}

#[test]
fn a_ring_the_prediction_shows_mostly_hidden_weighs_less_in_the_fit() {
    let glove = crate::detect::Glove::unique();
    let seq = crate::render::render_sequence(&glove, 240, 4, 2);
    let mut tracker = Tracker::new(
        seq.camera.clone(),
        seq.hand.clone(),
        TrackerConfig::default(),
    );
    tracker.set_marker_model(glove.marker_model(&seq.hand, true));
    let c = TrackerConfig::default().correspondence;
    let mut flagged = 0;
    for (pose, _) in &seq.frames {
        tracker.see_occluders(pose);
        let projected = tracker.project_all(pose);
        let observations: Vec<Observation> = Joint::ALL
            .iter()
            .map(|&j| Observation {
                label: Label::Joint(j),
                u: projected[j.index()].x,
                v: projected[j.index()].y,
                score: 0.8,
                area: 0.0,
            })
            .collect();
        tracker.gather(&observations);
        let targets = tracker.choose(Some(&projected));
        for j in 0..NUM_JOINTS {
            let hidden = tracker.marker_model.ring_mostly_hidden(j);
            flagged += usize::from(hidden);
            // An image's wrist band and palm discs weigh by their own account.
            let score = if j == 0 {
                0.8 * c.image_wrist_weight
            } else if tracker.marker_model.is_disc(j) {
                0.8 * c.image_disc_weight
            } else {
                0.8
            };
            let want = if hidden {
                score * c.mostly_hidden_ring_weight
            } else {
                score
            };
            assert!((targets.weight[j] - want).abs() < 1e-12, "point {j}");
        }
    }
    assert!(flagged >= 20, "{flagged} rings flagged");
}

#[test]
fn an_angle_whose_markers_a_frame_lacks_is_reported_as_far_less_certain() {
    // All 21 markers but the little finger's PIP, DIP and tip: its MCP's
    // abduction is then free (measured: 1.0 rad, the weak prior's) and its
    // flexions up to the constraints (0.44 rad against 0.11 for the
    // index finger's PIP).
    let (camera, hand) = (Camera::vga(), HandGeometry::default());
    let mut tracker = Tracker::new(camera.clone(), hand.clone(), TrackerConfig::default());
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let little = [Joint::LittlePip, Joint::LittleDip, Joint::LittleTip];
    let mut last = None;
    for i in 0..10 {
        let mut seen = markers(&hand, &camera, &path(i, 30.0), 0.3, &mut rng);
        seen.retain(|o| !matches!(o.label, Label::Joint(j) if little.contains(&j)));
        last = Some(tracker.track(i as f64 / 30.0, &seen));
    }
    let d = last.unwrap();
    let sd = d
        .quality
        .angle_sd
        .expect("a tracked frame reports its angles' spread");
    let of = |name: &str| sd.0[crate::model::angle_index(name).unwrap()];
    let unmeasured = TrackerConfig::default().angles.unmeasured_sigma;
    assert!(
        of("little_pip_flexion") > 3.0 * of("index_pip_flexion"),
        "{sd:?}"
    );
    assert!(of("little_mcp_abduction") > 0.99 * unmeasured, "{sd:?}");
    assert!(of("index_mcp_abduction") < 0.05 * unmeasured, "{sd:?}");
    let json = serde_json::to_value(&d).unwrap();
    assert_eq!(
        json["quality"]["angle_sd"]["index_pip_flexion"],
        of("index_pip_flexion")
    );
    let back: Descriptor = serde_json::from_value(json).unwrap();
    assert_eq!(back.quality.angle_sd, Some(sd));
}

/// Tracks `frames` frames of [`path`] with 0.5 px noise: the descriptors
/// and each frame's MPJPE, metres.
fn track_noisy_path(config: TrackerConfig, frames: usize) -> (Vec<Descriptor>, Vec<f64>) {
    let hand = HandGeometry::from_hand_length(0.18, Handedness::Right).unwrap();
    let camera = Camera::vga();
    let mut tracker = Tracker::new(camera.clone(), hand.clone(), config);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut errors = Vec::new();
    let descriptors = (0..frames)
        .map(|i| {
            let truth = path(i, 30.0);
            let observed = markers(&hand, &camera, &truth, 0.5, &mut rng);
            let d = tracker.track(i as f64 / 30.0, &observed);
            errors.push(mpjpe(&d, &hand, &truth));
            d
        })
        .collect();
    (descriptors, errors)
}

#[test]
fn a_frame_budget_bounds_every_frame_and_the_search_it_cuts_short_goes_on_over_later_frames() {
    let unbounded = track_noisy_path(TrackerConfig::default(), 60);
    // Without a budget the search for the hand costs the first frame dearly.
    assert!(unbounded.0[0].quality.iterations > 300);
    let mut config = TrackerConfig::default();
    config.budget.iterations_per_frame = Some(60);
    let (descriptors, errors) = track_noisy_path(config, 60);
    for d in &descriptors {
        assert!(
            d.quality.iterations <= 60,
            "frame {}: {:?}",
            d.frame,
            d.quality
        );
    }
    // The search is spread: the first frames report the hand lost, and it
    // is found within a few frames, not never.
    assert_eq!(descriptors[0].status, Status::Lost);
    let found = descriptors
        .iter()
        .position(|d| d.status == Status::Tracking)
        .expect("the hand is found");
    assert!(found <= 12, "found at frame {found}");
    let late = |e: &[f64]| e[30..].iter().sum::<f64>() / 30.0;
    assert!(
        late(&errors) < late(&unbounded.1) + 0.002,
        "bounded {:.2} mm against {:.2} mm",
        1000.0 * late(&errors),
        1000.0 * late(&unbounded.1)
    );
}

#[test]
fn numbers_no_camera_makes_never_give_a_tracking_frame_or_a_non_finite_joint() {
    let hand = HandGeometry::from_hand_length(0.18, Handedness::Right).unwrap();
    let camera = Camera::vga();
    let mut tracker = Tracker::new(camera.clone(), hand.clone(), TrackerConfig::default());
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for i in 0..20 {
        let mut observations = markers(&hand, &camera, &path(i, 30.0), 0.0, &mut rng);
        // Some numbers broken, then all.
        let broken = match i {
            0..10 => 0,
            10..15 => 3,
            _ => 1,
        };
        if broken > 0 {
            for o in observations.iter_mut().step_by(broken) {
                o.u = if i % 2 == 0 { f64::NAN } else { 1e300 };
            }
        }
        let d = tracker.track(i as f64 / 30.0, &observations);
        assert!(
            d.joints.iter().flatten().all(|x| x.is_finite()),
            "frame {i}"
        );
        assert!(d.params.position.iter().all(|x| x.is_finite()), "frame {i}");
        if broken == 1 {
            assert_ne!(
                d.status,
                Status::Tracking,
                "frame {i}: {:?} {:?}",
                d.used,
                d.quality
            );
        }
    }
}

/// Surface markers along [`path`] with Gaussian noise per coordinate of
/// `sigma_px(kind)` pixels: `frames` frames of (true pose, observations).
fn noisy_surface_markers(
    tracker: &Tracker,
    frames: usize,
    sigma_px: impl Fn(MarkerKind) -> f64,
) -> Vec<(Pose, Vec<Observation>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let normal = rand_distr::Normal::new(0.0, 1.0).unwrap();
    let model = tracker.marker_model();
    (0..frames)
        .map(|i| {
            let pose = path(i, 30.0);
            let mut kin = Kinematics::default();
            kin.update(tracker.hand(), &pose);
            model.place(&mut kin);
            let observations = (0..NUM_JOINTS)
                .map(|j| {
                    let uv = tracker.camera().project(&kin.markers[j]);
                    let s = sigma_px(model.kind(j));
                    Observation {
                        label: Label::Joint(Joint::ALL[j]),
                        u: uv.x + s * rng.sample(normal),
                        v: uv.y + s * rng.sample(normal),
                        score: 1.0,
                        area: 0.0,
                    }
                })
                .collect();
            (pose, observations)
        })
        .collect()
}

/// Centroid noise per kind as the tests draw it: discs five times steadier
/// than rings, the wrist band four times less.
fn drawn_sigma_px(kind: MarkerKind) -> f64 {
    match kind {
        MarkerKind::Disc => 0.1,
        MarkerKind::WristBand => 2.0,
        _ => 0.5,
    }
}

fn surface_tracker(config: TrackerConfig) -> Tracker {
    let hand = HandGeometry::default();
    let mut tracker = Tracker::new(Camera::vga(), hand.clone(), config);
    tracker.set_marker_model(crate::detect::Glove::unique().marker_model(&hand, true));
    tracker
}

#[test]
fn marker_errors_at_the_true_poses_measure_each_kinds_noise() {
    let mut tracker = surface_tracker(TrackerConfig::default());
    let mut errors = MarkerErrors::default();
    for (pose, observations) in noisy_surface_markers(&tracker, 60, drawn_sigma_px) {
        tracker.add_marker_errors(&pose, &observations, &mut errors);
    }
    let sigma = errors.sigma_px();
    for (kind, sigma) in MarkerErrors::kinds().into_iter().zip(sigma) {
        if matches!(
            kind,
            MarkerKind::Ring | MarkerKind::Disc | MarkerKind::WristBand
        ) {
            let sigma = sigma.unwrap_or_else(|| panic!("{kind:?} not measured"));
            let drawn = drawn_sigma_px(kind);
            assert!(
                (sigma / drawn - 1.0).abs() < 0.15,
                "{kind:?}: {sigma:.3} px measured, {drawn} px drawn"
            );
        }
    }
    let weights = errors.weights(&MarkerWeights::EVEN).unwrap();
    assert!(
        (weights.disc / 25.0 - 1.0).abs() < 0.3 && (weights.wrist_band / 0.0625 - 1.0).abs() < 0.3,
        "{weights:?}"
    );
}

#[test]
fn tracking_moves_even_marker_weights_toward_each_kinds_noise() {
    let mut config = TrackerConfig::default();
    config.correspondence.image_disc_weight = 1.0;
    config.correspondence.image_wrist_weight = 1.0;
    config.glove.learn_marker_weights = true;
    let mut tracker = surface_tracker(config);
    for (i, (_, observations)) in noisy_surface_markers(&tracker, 200, drawn_sigma_px)
        .into_iter()
        .enumerate()
    {
        tracker.track(i as f64 / 30.0, &observations);
    }
    let weights = tracker.marker_weights();
    // Drawn: 25 and 0.0625 times a ring's.
    assert!(
        weights.disc > 5.0 && weights.wrist_band < 0.3,
        "measured {weights:?}"
    );
}
