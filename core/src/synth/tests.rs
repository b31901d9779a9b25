//! Properties of generated sequences.

use super::*;
use crate::sequence::Marker;
use nalgebra::Vector2;

fn config(seed: u64) -> SynthConfig {
    SynthConfig {
        frames: 120,
        seed,
        ..SynthConfig::default()
    }
}

fn noisy(seed: u64) -> SynthConfig {
    SynthConfig {
        noise_px: 1.5,
        drop_probability: 0.1,
        spurious_probability: 0.3,
        occlusion: true,
        proportion_jitter: 0.05,
        timestamp_jitter: 0.2,
        ..config(seed)
    }
}

fn run(config: &SynthConfig) -> Sequence {
    generate(config).unwrap_or_else(|e| panic!("generates: {e}"))
}

fn truth(frame: &Frame) -> &Truth {
    frame.truth.as_ref().expect("every frame has truth")
}

fn markers(frame: &Frame) -> &[Marker] {
    frame.markers.as_deref().expect("every frame has markers")
}

fn joints(frame: &Frame) -> Vec<Vector3<f64>> {
    truth(frame)
        .joints
        .iter()
        .map(|p| Vector3::from(*p))
        .collect()
}

fn projection(camera: &Camera, frame: &Frame, joint: Joint) -> Vector2<f64> {
    camera.project(&joints(frame)[joint.index()])
}

fn json(seq: &Sequence) -> String {
    serde_json::to_string(seq).expect("serialises")
}

#[test]
fn a_seed_always_gives_the_same_sequence() {
    assert_eq!(json(&run(&noisy(7))), json(&run(&noisy(7))));
}

#[test]
fn different_seeds_give_different_sequences() {
    let (a, b) = (run(&noisy(1)), run(&noisy(2)));
    assert_ne!(json(&a), json(&b));
    assert_ne!(truth(&a.frames[0]).joints, truth(&b.frames[0]).joints);
}

#[test]
fn a_longer_sequence_begins_like_a_shorter_one() {
    let short = run(&SynthConfig {
        frames: 40,
        ..noisy(5)
    });
    let long = run(&SynthConfig {
        frames: 200,
        ..noisy(5)
    });
    assert_eq!(
        json(&Sequence {
            frames: long.frames[..40].to_vec(),
            ..long.clone()
        }),
        json(&short)
    );
}

#[test]
fn the_generated_sequence_passes_validation_and_round_trips_through_json() {
    for glove in [GloveName::Unique, GloveName::Simple] {
        let seq = run(&SynthConfig { glove, ..noisy(3) });
        let (parsed, hand) =
            Sequence::from_json(&json(&seq)).unwrap_or_else(|e| panic!("valid: {e}"));
        assert_eq!(parsed.frames.len(), 120);
        // serde_json's default float parser may be off in the last digit.
        let written = seq.hand.geometry().unwrap();
        for c in 0..5 {
            assert!((hand.palm[c] - written.palm[c]).norm() < 1e-12);
            for k in 0..3 {
                assert!((hand.bones[c][k] - written.bones[c][k]).abs() < 1e-12);
            }
        }
        for (a, b) in parsed.frames.iter().zip(seq.frames.iter()) {
            assert_eq!(markers(a).len(), markers(b).len());
            assert_eq!(truth(a).visible, truth(b).visible);
            for (p, q) in truth(a).joints.iter().zip(truth(b).joints.iter()) {
                assert!((Vector3::from(*p) - Vector3::from(*q)).norm() < 1e-12);
            }
        }
    }
}

#[test]
fn every_emitted_marker_lies_inside_the_image() {
    for (camera, motion) in [
        (Camera::vga(), MotionSpeed::Fast),
        (camera_preset("hd720").unwrap(), MotionSpeed::Normal),
    ] {
        for seed in 0..4 {
            let cfg = SynthConfig {
                camera: camera.clone(),
                motion,
                noise_px: 4.0,
                spurious_probability: 1.0,
                ..config(seed)
            };
            for frame in run(&cfg).frames {
                for m in markers(&frame) {
                    assert!(
                        (0.0..=camera.width as f64 - 1.0).contains(&m.x)
                            && (0.0..=camera.height as f64 - 1.0).contains(&m.y),
                        "{m:?} outside {}x{}",
                        camera.width,
                        camera.height
                    );
                }
            }
        }
    }
}

#[test]
fn the_whole_hand_stays_in_view_at_every_speed() {
    for camera in [Camera::vga(), camera_preset("hd720").unwrap()] {
        for motion in MotionSpeed::ALL {
            for seed in 0..3 {
                let cfg = SynthConfig {
                    camera: camera.clone(),
                    motion,
                    frames: 150,
                    proportion_jitter: 0.08,
                    ..config(seed)
                };
                let seq = run(&cfg);
                for (i, frame) in seq.frames.iter().enumerate() {
                    assert_eq!(
                        truth(frame).visible.as_ref().map(Vec::len),
                        Some(NUM_JOINTS),
                        "{motion:?} seed {seed} frame {i}"
                    );
                    assert_eq!(markers(frame).len(), NUM_JOINTS);
                }
            }
        }
    }
}

#[test]
fn marker_noise_has_the_configured_spread() {
    let sigma = 2.0;
    let cfg = SynthConfig {
        noise_px: sigma,
        frames: 300,
        ..config(11)
    };
    let seq = run(&cfg);
    let (mut sum, mut sum_abs, mut sum_sq, mut n) = (0.0, 0.0, 0.0, 0.0);
    for frame in &seq.frames {
        for m in markers(frame) {
            let joint = m.joint.expect("unique glove labels every marker");
            let error = Vector2::new(m.x, m.y) - projection(&seq.camera, frame, joint);
            for e in [error.x, error.y] {
                sum += e;
                sum_abs += e.abs();
                sum_sq += e * e;
                n += 1.0;
            }
        }
    }
    assert!(n > 10_000.0);
    let rms = (sum_sq / n).sqrt();
    assert!((rms - sigma).abs() < 0.05 * sigma, "per-axis rms {rms}");
    let mean_abs = sum_abs / n;
    let expected = sigma * (2.0 / std::f64::consts::PI).sqrt();
    assert!(
        (mean_abs - expected).abs() < 0.05 * expected,
        "mean |error| {mean_abs}, expected {expected}"
    );
    assert!((sum / n).abs() < 0.05, "bias {}", sum / n);
}

#[test]
fn noise_free_markers_sit_on_the_true_projections() {
    let seq = run(&config(4));
    for frame in &seq.frames {
        for m in markers(frame) {
            let joint = m.joint.expect("labelled");
            assert!((Vector2::new(m.x, m.y) - projection(&seq.camera, frame, joint)).norm() < 1e-9);
        }
    }
}

#[test]
fn markers_drop_out_at_the_configured_rate() {
    let cfg = SynthConfig {
        drop_probability: 0.2,
        frames: 300,
        ..config(12)
    };
    let seq = run(&cfg);
    let (mut seen, mut emitted) = (0usize, 0usize);
    for frame in &seq.frames {
        seen += truth(frame).visible.as_ref().map_or(0, Vec::len);
        emitted += markers(frame).len();
    }
    let rate = 1.0 - emitted as f64 / seen as f64;
    assert!((rate - 0.2).abs() < 0.02, "drop rate {rate}");
}

#[test]
fn spurious_candidates_come_at_the_configured_rate_near_the_hand() {
    let cfg = SynthConfig {
        spurious_probability: 0.4,
        frames: 400,
        ..config(13)
    };
    let seq = run(&cfg);
    let (mut frames_with, mut duplicates) = (0, 0);
    for frame in &seq.frames {
        let ms = markers(frame);
        let extra = ms.len() - NUM_JOINTS;
        assert!(extra <= 1);
        if extra == 0 {
            continue;
        }
        frames_with += 1;
        // The spurious candidate is the one off its joint's true projection.
        let spurious = ms
            .iter()
            .find(|m| {
                (Vector2::new(m.x, m.y)
                    - projection(&seq.camera, frame, m.joint.expect("labelled")))
                .norm()
                    > 1e-9
            })
            .expect("one candidate is off its point");
        let offset = (Vector2::new(spurious.x, spurious.y)
            - projection(&seq.camera, frame, spurious.joint.expect("labelled")))
        .norm();
        if (8.0 - 1e-9..=30.0 + 1e-9).contains(&offset) {
            duplicates += 1;
        }
        // Within the hand's box grown by its margin.
        let uv: Vec<Vector2<f64>> = Joint::ALL
            .iter()
            .map(|j| projection(&seq.camera, frame, *j))
            .collect();
        let lo = uv
            .iter()
            .fold(Vector2::repeat(f64::INFINITY), |a, b| a.inf(b));
        let hi = uv
            .iter()
            .fold(Vector2::repeat(f64::NEG_INFINITY), |a, b| a.sup(b));
        let margin = ((hi - lo) * 0.15).map(|m| m.max(20.0)) + Vector2::repeat(30.0);
        assert!(spurious.x >= lo.x - margin.x && spurious.x <= hi.x + margin.x);
        assert!(spurious.y >= lo.y - margin.y && spurious.y <= hi.y + margin.y);
    }
    let rate = frames_with as f64 / seq.frames.len() as f64;
    assert!((rate - 0.4).abs() < 0.07, "spurious rate {rate}");
    assert!(
        duplicates > frames_with / 4,
        "{duplicates} of {frames_with} are near duplicates"
    );
}

#[test]
fn truth_joints_are_the_forward_kinematics_of_the_truth_params() {
    for handedness in [Handedness::Right, Handedness::Left] {
        let seq = run(&SynthConfig {
            handedness,
            ..noisy(21)
        });
        let hand = seq.hand.geometry().expect("the written hand is valid");
        assert_eq!(hand.handedness, handedness);
        for frame in &seq.frames {
            let t = truth(frame);
            let fk = forward_kinematics(&hand, &t.params.unwrap().to_pose());
            for (p, q) in fk.iter().zip(t.joints.iter()) {
                assert!((p - Vector3::from(*q)).norm() < 1e-9);
            }
        }
    }
}

#[test]
fn truth_angles_stay_within_the_range_limits() {
    let seq = run(&SynthConfig {
        frames: 600,
        ..config(22)
    });
    let limits = HandGeometry::default().limits;
    for frame in &seq.frames {
        for (a, l) in truth(frame)
            .params
            .unwrap()
            .angles
            .iter()
            .zip(limits.iter())
        {
            assert!(l[0] - 1e-12 <= *a && *a <= l[1] + 1e-12);
        }
    }
}

#[test]
fn the_listed_shapes_are_visited_in_order() {
    let cfg = SynthConfig {
        shapes: vec!["fist".into(), "l".into()],
        hold: 1.0,
        transition: 1.0,
        fps: 10.0,
        frames: 45,
        ..config(0)
    };
    let seq = run(&cfg);
    let (fist, l) = (shape("fist").unwrap(), shape("l").unwrap());
    let angles = |i: usize| truth(&seq.frames[i]).params.unwrap().angles;
    assert_eq!(angles(5), fist);
    assert_eq!(angles(25), l);
    assert_eq!(angles(44), fist);
    // Halfway through a transition the angles are halfway between.
    for k in 0..NUM_ANGLES {
        assert!((angles(15)[k] - 0.5 * (fist[k] + l[k])).abs() < 1e-9);
    }
}

#[test]
fn the_random_tour_moves_through_many_shapes() {
    let seq = run(&SynthConfig {
        frames: 900,
        ..config(8)
    });
    let mut visited: Vec<&str> = Vec::new();
    for frame in &seq.frames {
        let angles = truth(frame).params.unwrap().angles;
        if let Some(name) = SHAPE_NAMES.iter().find(|n| shape(n) == Some(angles))
            && visited.last() != Some(name)
        {
            visited.push(name);
        }
    }
    assert!(visited.len() >= 15, "visited {visited:?}");
}

#[test]
fn a_left_hand_is_the_mirror_image_of_the_right_one() {
    let right = run(&SynthConfig {
        occlusion: true,
        ..config(9)
    });
    let left = run(&SynthConfig {
        handedness: Handedness::Left,
        occlusion: true,
        ..config(9)
    });
    assert_eq!(left.hand.handedness, Handedness::Left);
    for (r, l) in right.frames.iter().zip(left.frames.iter()) {
        assert_eq!(
            truth(r).params.unwrap().angles,
            truth(l).params.unwrap().angles
        );
        assert_eq!(truth(r).visible, truth(l).visible);
        for (p, q) in truth(r).joints.iter().zip(truth(l).joints.iter()) {
            assert!((Vector3::new(-p[0], p[1], p[2]) - Vector3::from(*q)).norm() < 1e-12);
        }
    }
}

#[test]
fn timestamps_follow_the_frame_rate_and_always_increase() {
    let plain = run(&SynthConfig {
        fps: 60.0,
        ..config(0)
    });
    for (i, f) in plain.frames.iter().enumerate() {
        assert_eq!(f.t, i as f64 / 60.0);
    }
    let jittered = run(&SynthConfig {
        fps: 60.0,
        timestamp_jitter: 0.45,
        ..config(0)
    });
    let mut moved = 0;
    for (i, pair) in jittered.frames.windows(2).enumerate() {
        assert!(pair[1].t > pair[0].t);
        let off = (pair[1].t - (i + 1) as f64 / 60.0).abs() * 60.0;
        assert!(off <= 0.45 + 1e-9);
        moved += (off > 0.01) as usize;
    }
    assert!(moved > 50);
}

#[test]
fn occlusion_hides_the_fingertips_of_a_fist_seen_from_the_back() {
    let still_fist = SynthConfig {
        shapes: vec!["fist".into()],
        motion: MotionSpeed::Still,
        frames: 5,
        ..config(0)
    };
    let open = run(&still_fist);
    let hidden = run(&SynthConfig {
        occlusion: true,
        ..still_fist
    });
    for (a, b) in open.frames.iter().zip(hidden.frames.iter()) {
        assert_eq!(markers(a).len(), NUM_JOINTS);
        let visible = truth(b).visible.as_ref().expect("visible is written");
        for tip in [
            Joint::IndexTip,
            Joint::MiddleTip,
            Joint::RingTip,
            Joint::LittleTip,
        ] {
            assert!(!visible.contains(&tip));
            assert!(markers(b).iter().all(|m| m.joint != Some(tip)));
        }
        assert!(visible.contains(&Joint::Wrist) && visible.contains(&Joint::MiddleMcp));
        assert_eq!(markers(b).len(), visible.len());
    }
}

#[test]
fn hidden_points_never_get_a_marker_of_their_own() {
    let seq = run(&SynthConfig {
        occlusion: true,
        noise_px: 1.0,
        frames: 300,
        ..config(17)
    });
    let mut hidden = 0;
    for frame in &seq.frames {
        let visible = truth(frame).visible.as_ref().expect("visible is written");
        hidden += NUM_JOINTS - visible.len();
        for m in markers(frame) {
            assert!(visible.contains(&m.joint.expect("labelled")));
        }
    }
    assert!(
        hidden > 300,
        "occlusion hides something in a moving sequence ({hidden})"
    );
}

#[test]
fn a_simple_glove_names_only_the_finger() {
    let seq = run(&SynthConfig {
        glove: GloveName::Simple,
        ..config(0)
    });
    assert_eq!(seq.glove, GloveSpec::Named(GloveName::Simple));
    for frame in &seq.frames {
        for m in markers(frame) {
            match m.joint {
                Some(j) => assert_eq!(j, Joint::Wrist),
                None => assert!(m.finger.is_some()),
            }
        }
    }
}

#[test]
fn proportion_jitter_gives_each_seed_its_own_hand_and_writes_it_down() {
    let plain = run(&config(0));
    assert_eq!(plain.hand.hand_length, Some(DEFAULT_HAND_LENGTH));
    assert!(plain.hand.reference_joints.is_none());
    let default = HandGeometry::default();
    let hands: Vec<HandGeometry> = (0..4)
        .map(|seed| {
            run(&SynthConfig {
                proportion_jitter: 0.05,
                frames: 1,
                ..config(seed)
            })
            .hand
            .geometry()
            .unwrap()
        })
        .collect();
    for (i, hand) in hands.iter().enumerate() {
        assert_ne!(hand.bones, default.bones);
        for c in 0..5 {
            for k in 0..3 {
                let ratio = hand.bones[c][k] / default.bones[c][k];
                assert!(
                    (0.85 - 1e-9..=1.15 + 1e-9).contains(&ratio),
                    "bone ratio {ratio}"
                );
            }
            assert!(
                (hand.palm[c] - default.palm[c]).norm() < 0.25 * DEFAULT_HAND_LENGTH * 0.15 + 0.01
            );
        }
        for other in &hands[i + 1..] {
            assert_ne!(hand.bones, other.bones);
        }
    }
}

/// Peak travel speed of the hand's centre (hand lengths per second) and peak
/// turning rate (degrees per second) over a sequence.
fn peaks(seq: &Sequence) -> (f64, f64) {
    let hand_length = seq.hand.geometry().unwrap().hand_length();
    let (mut travel, mut turn) = (0.0f64, 0.0f64);
    for pair in seq.frames.windows(2) {
        let dt = pair[1].t - pair[0].t;
        let centre = |f: &Frame| {
            let j = joints(f);
            (j[0] + j[Joint::MiddleMcp.index()]) / 2.0
        };
        travel = travel.max((centre(&pair[1]) - centre(&pair[0])).norm() / dt / hand_length);
        let q = |f: &Frame| truth(f).params.unwrap().to_pose().orientation;
        turn = turn.max((q(&pair[1]) * q(&pair[0]).inverse()).angle().to_degrees() / dt);
    }
    (travel, turn)
}

#[test]
fn fast_motion_travels_hand_lengths_per_second_and_turns_faster_than_180_degrees_per_second() {
    for seed in 0..3 {
        let (travel, turn) = peaks(&run(&SynthConfig {
            motion: MotionSpeed::Fast,
            frames: 300,
            fps: 60.0,
            ..config(seed)
        }));
        assert!(travel > 2.0, "fast travel {travel} hand lengths/s");
        assert!(turn > 180.0, "fast turn {turn} deg/s");
        let (travel, turn) = peaks(&run(&SynthConfig {
            motion: MotionSpeed::Slow,
            palm_turn_probability: 0.0,
            frames: 300,
            fps: 60.0,
            ..config(seed)
        }));
        assert!(travel < 1.2, "slow travel {travel} hand lengths/s");
        assert!(turn < 90.0, "slow turn {turn} deg/s");
    }
}

#[test]
fn a_still_hand_keeps_its_place_and_shows_its_back() {
    let seq = run(&SynthConfig {
        motion: MotionSpeed::Still,
        ..config(3)
    });
    let first = truth(&seq.frames[0]).params.unwrap();
    for frame in &seq.frames {
        assert_eq!(truth(frame).params.unwrap().position, first.position);
        assert_eq!(truth(frame).params.unwrap().orientation, first.orientation);
    }
    // Fingers up in the image, back toward the camera.
    let rotation = first.to_pose().orientation;
    assert!((rotation * Vector3::x() - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-9);
    assert!((rotation * Vector3::y() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9);
    // The hand's centre sits on the optical axis, halfway through the depth range.
    let centre = first.to_pose().position + rotation * Vector3::x() * 0.45 * DEFAULT_HAND_LENGTH;
    assert!(
        (centre - Vector3::new(0.0, 0.0, 0.6)).norm() < 1e-9,
        "centre {centre:?}"
    );
}

#[test]
fn a_moving_hand_starts_with_its_back_to_the_camera() {
    for seed in 0..5 {
        let seq = run(&SynthConfig {
            motion: MotionSpeed::Fast,
            ..config(seed)
        });
        let rotation = truth(&seq.frames[0]).params.unwrap().to_pose().orientation;
        assert!((rotation * Vector3::y() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9);
    }
}

#[test]
fn the_palm_sometimes_turns_toward_the_camera() {
    let seq = run(&SynthConfig {
        palm_turn_probability: 1.0,
        frames: 600,
        ..config(6)
    });
    let palm_facing = seq
        .frames
        .iter()
        .filter(|f| {
            let pose = truth(f).params.unwrap().to_pose();
            // The back's normal points away from the camera.
            (pose.orientation * Vector3::y()).dot(&(-pose.position)) < 0.0
        })
        .count();
    assert!(palm_facing > 20, "{palm_facing} frames show the palm");
}

#[test]
fn bad_settings_are_rejected_with_the_field_named() {
    let fails = |cfg: SynthConfig, part: &str| {
        let e = generate(&cfg).expect_err("rejected").to_string();
        assert!(e.contains(part), "{e:?} lacks {part:?}");
        assert!(!e.contains('\n'));
    };
    fails(
        SynthConfig {
            shapes: vec!["j".into()],
            ..config(0)
        },
        "unknown shape \"j\"",
    );
    fails(
        SynthConfig {
            frames: 0,
            ..config(0)
        },
        "frames",
    );
    fails(
        SynthConfig {
            frames: MAX_FRAMES + 1,
            ..config(0)
        },
        "frames",
    );
    fails(
        SynthConfig {
            fps: f64::NAN,
            ..config(0)
        },
        "fps",
    );
    fails(
        SynthConfig {
            drop_probability: 1.5,
            ..config(0)
        },
        "drop_probability",
    );
    fails(
        SynthConfig {
            noise_px: -1.0,
            ..config(0)
        },
        "noise_px",
    );
    fails(
        SynthConfig {
            hold: 0.0,
            transition: 0.0,
            ..config(0)
        },
        "hold",
    );
    fails(
        SynthConfig {
            depth_range: Some([0.9, 0.4]),
            ..config(0)
        },
        "depth_range",
    );
    fails(
        SynthConfig {
            hand_length: 3.0,
            ..config(0)
        },
        "hand_length",
    );
    fails(
        SynthConfig {
            camera: Camera {
                fx: 0.0,
                ..Camera::vga()
            },
            ..config(0)
        },
        "fx",
    );
}

#[test]
fn a_config_loads_from_json_with_defaults_for_absent_fields() {
    let cfg: SynthConfig = serde_json::from_str(
        r#"{"shapes": ["a", "b"], "frames": 10, "motion": "fast", "glove": "simple"}"#,
    )
    .expect("parses");
    assert_eq!(cfg.shapes, vec!["a", "b"]);
    assert_eq!(
        (cfg.frames, cfg.motion, cfg.glove),
        (10, MotionSpeed::Fast, GloveName::Simple)
    );
    assert_eq!(cfg.fps, SynthConfig::default().fps);
    assert!(
        serde_json::from_str::<SynthConfig>(r#"{"frame": 10}"#).is_err(),
        "unknown fields are refused"
    );
    assert_eq!(run(&cfg).frames.len(), 10);
}

#[test]
fn a_shape_list_parses_from_commas_and_spaces() {
    assert_eq!(
        parse_shape_list(" open, fist,l  v").unwrap(),
        vec!["open", "fist", "l", "v"]
    );
    assert_eq!(parse_shape_list("").unwrap(), Vec::<String>::new());
    let e = parse_shape_list("open,zz").unwrap_err().to_string();
    assert!(e.contains("\"zz\"") && e.contains("fist"), "{e}");
}
