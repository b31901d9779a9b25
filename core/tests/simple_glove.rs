//! The simple glove end to end: sequences whose markers name only their
//! finger are tracked by sorting each finger's candidates onto its marked
//! points (SPEC §6), through fist-like shapes, occlusion and spurious
//! candidates.

use glovetrack_core::detect::Glove;
use glovetrack_core::eval::{EvalReport, Evaluation};
use glovetrack_core::sequence::GloveName;
use glovetrack_core::synth::{self, SynthConfig};
use glovetrack_core::{Descriptor, Finger, Joint, Sequence, Tracker, TrackerConfig};

fn simple(seed: u64, shapes: &[&str]) -> SynthConfig {
    SynthConfig {
        glove: GloveName::Simple,
        shapes: shapes.iter().map(|s| s.to_string()).collect(),
        frames: 150,
        seed,
        ..SynthConfig::default()
    }
}

fn tracker_for(seq: &Sequence) -> Tracker {
    let hand = seq.hand.geometry().unwrap();
    let glove = Glove::from_spec(&seq.glove).unwrap();
    Tracker::new(seq.camera.clone(), hand, TrackerConfig::default()).with_markers(&glove.markers)
}

fn track(seq: &Sequence) -> Vec<Descriptor> {
    let mut tracker = tracker_for(seq);
    seq.frames.iter().map(|f| tracker.track_frame(f)).collect()
}

fn report(seq: &Sequence, descriptors: &[Descriptor]) -> EvalReport {
    let mut e = Evaluation::default();
    for (d, f) in descriptors.iter().zip(&seq.frames) {
        e.add(d, f.truth.as_ref().unwrap());
    }
    e.report()
}

fn tracked(config: &SynthConfig) -> (Sequence, Vec<Descriptor>, EvalReport) {
    let seq = synth::generate(config).unwrap();
    let d = track(&seq);
    let r = report(&seq, &d);
    (seq, d, r)
}

#[test]
fn exact_simple_glove_markers_through_fists_are_tracked_to_a_few_millimetres() {
    let (_, d, r) = tracked(&simple(11, &["open", "fist", "a", "s", "e"]));
    assert!(r.mpjpe_mm < 3.0, "{r:?}");
    assert!(r.lost_share == 0.0, "{r:?}");
    let c = &d[d.len() / 2].correspondence;
    assert_eq!(c.len(), 5, "every finger reports its correspondence");
}

#[test]
fn hidden_fingers_of_simple_glove_marker_lists_are_left_to_the_correspondence_not_curled() {
    let seq = synth::generate(&SynthConfig {
        glove: GloveName::Simple,
        frames: 300,
        occlusion: true,
        proportion_jitter: 0.05,
        seed: 916,
        ..SynthConfig::default()
    })
    .unwrap();
    let joints = |hidden_curl: f64| {
        let mut config = TrackerConfig::default();
        config.fit.stabilisers.hidden_curl = hidden_curl;
        let glove = Glove::from_spec(&seq.glove).unwrap();
        let mut tracker = Tracker::new(seq.camera.clone(), seq.hand.geometry().unwrap(), config)
            .with_markers(&glove.markers);
        seq.frames
            .iter()
            .map(|f| tracker.track_frame(f).joints)
            .collect::<Vec<_>>()
    };
    // Pulled into a curl this sequence ran away: 41.7 mm against 7.4 mm.
    let (curled, held) = (
        joints(TrackerConfig::default().fit.stabilisers.hidden_curl),
        joints(0.0),
    );
    let differing = curled.iter().zip(&held).filter(|(a, b)| a != b).count();
    assert_eq!(differing, 0, "{differing} of {} frames differ", held.len());
}

/// Which point each assigned candidate truly marks: the nearest true
/// projection among its finger's points (exact markers sit on them).
fn wrong_assignments(seq: &Sequence, i: usize, d: &Descriptor) -> Vec<(Joint, Joint)> {
    let frame = &seq.frames[i];
    let truth = frame.truth.as_ref().unwrap();
    let markers = frame.markers.as_ref().unwrap();
    let mut wrong = Vec::new();
    for c in &d.correspondence {
        for a in &c.assigned {
            let Some(m) = a.marker else { continue };
            let (x, y) = (markers[m].x, markers[m].y);
            let truly = c
                .finger
                .joints()
                .into_iter()
                .min_by(|p, q| {
                    let dist = |j: &Joint| {
                        let uv = seq
                            .camera
                            .project(&nalgebra::Vector3::from(truth.joints[j.index()]));
                        (uv.x - x).hypot(uv.y - y)
                    };
                    dist(p).total_cmp(&dist(q))
                })
                .unwrap();
            if truly != a.joint {
                wrong.push((a.joint, truly));
            }
        }
    }
    wrong
}

#[test]
fn every_candidate_of_an_exact_fist_tour_goes_to_its_own_point() {
    let config = simple(12, &["fist", "open", "s", "e", "a"]);
    let (seq, d, _) = tracked(&config);
    for (i, desc) in d.iter().enumerate() {
        assert_eq!(wrong_assignments(&seq, i, desc), [], "frame {i}");
    }
}

#[test]
fn occluded_markers_with_spurious_candidates_are_tracked_within_fifteen_millimetres() {
    let config = SynthConfig {
        occlusion: true,
        spurious_probability: 0.5,
        frames: 240,
        ..simple(13, &[])
    };
    let (_, d, r) = tracked(&config);
    // Spurious candidates on a finger with hidden points take a point's
    // place: worse than exact markers with occlusion alone.
    assert!(r.mpjpe_mm < 15.0, "{r:?}");
    let spurious: usize = d
        .iter()
        .flat_map(|d| &d.correspondence)
        .map(|c| c.spurious.len())
        .sum();
    assert!(
        spurious > 0,
        "some spurious candidates are reported as such"
    );
}

#[test]
fn a_far_spurious_candidate_is_reported_and_does_not_move_the_fit() {
    let seq = synth::generate(&simple(14, &["open", "l"])).unwrap();
    let mut clean = tracker_for(&seq);
    let mut dirty = tracker_for(&seq);
    let mut last = (None, None);
    for f in &seq.frames[..40] {
        let mut observations = f.observations();
        let index = observations
            .iter()
            .position(|o| o.label == glovetrack_core::Label::Finger(glovetrack_core::Finger::Ring))
            .unwrap();
        let mut stray = observations[index];
        stray.u = (stray.u + 150.0).min(600.0);
        stray.v = 20.0;
        observations.push(stray);
        last = (
            Some(clean.track_frame(f)),
            Some(dirty.track(f.t, &observations)),
        );
    }
    let (clean, dirty) = (last.0.unwrap(), last.1.unwrap());
    let ring = dirty
        .correspondence
        .iter()
        .find(|c| c.finger == glovetrack_core::Finger::Ring)
        .unwrap();
    let stray_index = seq.frames[39].markers.as_ref().unwrap().len();
    assert_eq!(ring.spurious, [stray_index]);
    for j in 0..21 {
        let moved = (0..3)
            .map(|k| (clean.joints[j][k] - dirty.joints[j][k]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(moved < 1e-3, "point {j} moved {moved} m");
    }
}

#[test]
fn a_wrong_finger_in_one_frame_is_recovered_within_three_frames() {
    let seq = synth::generate(&simple(15, &["open", "point", "l"])).unwrap();
    let curled = synth::generate(&simple(15, &["fist"])).unwrap();
    let mut tracker = tracker_for(&seq);
    let bad = 60;
    for (i, f) in seq.frames.iter().enumerate().take(bad + 4) {
        let d = if i == bad {
            // The index finger's candidates come from a fist: the frame's
            // fit takes them on and the next prediction is wrong.
            let fist = curled.frames[i].markers.as_ref().unwrap();
            let observations: Vec<_> = f
                .markers
                .as_ref()
                .unwrap()
                .iter()
                .filter(|m| m.finger != Some(glovetrack_core::Finger::Index))
                .chain(
                    fist.iter()
                        .filter(|m| m.finger == Some(glovetrack_core::Finger::Index)),
                )
                .map(|m| m.observation())
                .collect();
            tracker.track(f.t, &observations)
        } else {
            tracker.track_frame(f)
        };
        if i == bad + 3 {
            assert_eq!(wrong_assignments(&seq, i, &d), [], "frame {i}");
            let truth = &f.truth.as_ref().unwrap().joints;
            for j in Finger::Index.joints() {
                let e = (0..3)
                    .map(|k| (truth[j.index()][k] - d.joints[j.index()][k]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                assert!(e < 0.005, "{} off by {e} m three frames on", j.name());
            }
        }
    }
}

#[test]
fn a_glove_with_dip_markers_sorts_four_candidates_per_finger() {
    let config = SynthConfig {
        markers: Some(synth::parse_marker_list("mcp,pip,dip,tip").unwrap()),
        occlusion: true,
        ..simple(16, &["open", "fist", "y"])
    };
    let (seq, d, r) = tracked(&config);
    assert!(matches!(
        seq.glove,
        glovetrack_core::sequence::GloveSpec::Inline(_)
    ));
    assert!(r.mpjpe_mm < 6.0, "{r:?}");
    let most = d
        .iter()
        .flat_map(|d| &d.correspondence)
        .map(|c| c.assigned.len())
        .max();
    assert_eq!(most, Some(4));
}

#[test]
fn a_marker_with_no_label_both_labels_or_an_unknown_finger_is_a_one_line_error() {
    let with = |marker: &str| {
        format!(
            r#"{{"camera": {{"fx": 525, "fy": 525, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480}},
               "glove": "simple", "frames": [{{"t": 0, "markers": [{marker}]}}]}}"#
        )
    };
    for (marker, says) in [
        (r#"{"x": 1, "y": 2}"#, "needs a joint or a finger"),
        (
            r#"{"joint": "index_tip", "finger": "ring", "x": 1, "y": 2}"#,
            "does not match",
        ),
        (r#"{"finger": "toe", "x": 1, "y": 2}"#, "toe"),
    ] {
        let e = Sequence::from_json(&with(marker)).unwrap_err().to_string();
        assert!(e.contains("markers[0]") && e.contains(says), "{e}");
        assert!(!e.contains('\n'), "{e}");
    }
    let fine = Sequence::from_json(&with(r#"{"finger": "ring", "x": 1, "y": 2}"#));
    assert!(fine.is_ok());
}
