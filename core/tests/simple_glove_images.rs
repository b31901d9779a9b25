//! The simple glove through rendered images: the detector's recall of the
//! markers a frame shows, and a short rendered sequence tracked from the
//! detector's finger-labelled candidates.

use glovetrack_core::detect::evaluate::{DetectionScore, score_frame};
use glovetrack_core::detect::{Detector, DetectorConfig, Glove};
use glovetrack_core::render::{RenderConfig, Renderer, random_scene};
use glovetrack_core::sequence::GloveName;
use glovetrack_core::synth::{self, SynthConfig};
use glovetrack_core::track::Smoothing;
use glovetrack_core::{Camera, HandGeometry, TrackerConfig};

mod common;
use common::track_rendered;

/// Pixels a marker must show to count as visible (as `synth --images`).
const MIN_VISIBLE_AREA: u32 = 20;

/// Detection scores over rendered random scenes: all markers, fingertips.
fn scores(config: DetectorConfig, seed: u64, frames: u64) -> (DetectionScore, DetectionScore) {
    let (glove, camera, hand) = (Glove::simple(), Camera::vga(), HandGeometry::default());
    let mut renderer = Renderer::default();
    let mut detector = Detector::new(&glove, config).unwrap();
    let (mut all, mut tips) = (DetectionScore::default(), DetectionScore::default());
    for i in 0..frames {
        let scene = random_scene(&hand, &camera, seed, i, 4.0 / 255.0, 0.5);
        let out = scene.render(&mut renderer, &camera, &hand, &glove).unwrap();
        let found = detector.detect(&out.image.view());
        all.add(&score_frame(found, &out.markers, MIN_VISIBLE_AREA));
        let tip_truth: Vec<_> = out
            .markers
            .iter()
            .filter(|m| m.joint.segment() == Some(3))
            .cloned()
            .collect();
        tips.add(&score_frame(found, &tip_truth, MIN_VISIBLE_AREA));
    }
    (all, tips)
}

#[test]
fn the_detector_finds_nearly_every_visible_simple_glove_marker_with_few_wrong_labels() {
    let (all, tips) = scores(DetectorConfig::default(), 3, 40);
    assert!(all.recall() > 0.95, "{all:?}");
    assert!(all.wrong_per_frame() < 0.5, "{all:?}");
    // A fingertip cap has the glove on one side only.
    assert!(tips.recall() > 0.9, "{tips:?}");
}

#[test]
fn the_simple_glove_thresholds_find_more_markers_than_the_wrist_and_unique_glove_ones() {
    let d = DetectorConfig::default();
    let shared = DetectorConfig {
        min_finger_glove_share: d.min_glove_share,
        simple_wrist_context: d.wrist_context,
        simple_wrist_min_area_ratio: d.wrist_min_area_ratio,
        ..d.clone()
    };
    let (own, _) = scores(d, 4, 20);
    let (borrowed, _) = scores(shared, 4, 20);
    assert!(
        own.recall() > borrowed.recall() + 0.05,
        "{own:?} vs {borrowed:?}"
    );
}

#[test]
fn a_short_rendered_simple_glove_sequence_is_tracked_from_its_detections_within_twelve_millimetres()
{
    let config = SynthConfig {
        glove: GloveName::Simple,
        frames: 24,
        seed: 5,
        ..SynthConfig::default()
    };
    for smoothing in [Smoothing::Steadied, Smoothing::Causal] {
        let r = track_rendered(&config, |i| i as u64, smoothing, TrackerConfig::default());
        // 7.8 mm steadied and 8.5 mm causal (10.0 and 10.2 before the
        // ring rules and the angles steadied); the glove and wrist
        // thresholds shared with the unique glove gave 12.4 and 13.2.
        assert!(r.mpjpe_mm < 11.5, "{smoothing:?}: {r:?}");
        assert!(r.lost_share == 0.0, "{smoothing:?}: {r:?}");
    }
}

/// The simple-glove sequence of `seed` as `synth --frames 60
/// --proportion-jitter 0.05 --glove simple --images` renders it, tracked
/// with the default tuning as `tune` changes it.
fn track_as_synth_renders(
    seed: u64,
    smoothing: Smoothing,
    tune: impl FnOnce(&mut TrackerConfig),
) -> glovetrack_core::eval::EvalReport {
    let mut tracker = TrackerConfig::default();
    tune(&mut tracker);
    let config = SynthConfig {
        glove: GloveName::Simple,
        frames: 60,
        seed,
        proportion_jitter: 0.05,
        ..SynthConfig::default()
    };
    track_rendered(&config, |i| seed ^ ((i as u64) << 20), smoothing, tracker)
}

/// Mean MPJPE over the renders of `seeds` (each as [`track_as_synth_renders`]).
fn mean_mpjpe_over(
    seeds: std::ops::RangeInclusive<u64>,
    smoothing: Smoothing,
    tune: impl Fn(&mut TrackerConfig),
) -> f64 {
    let n = seeds.clone().count() as f64;
    seeds
        .map(|seed| track_as_synth_renders(seed, smoothing, &tune).mpjpe_mm)
        .sum::<f64>()
        / n
}

#[test]
fn fingers_reappearing_from_a_fist_do_not_throw_the_hand_along_the_view_ray() {
    // In these renders fingers the fist had hidden reappear, the fit from
    // the curled prediction misses their markers, and a search without the
    // two refit rules (start also at the predicted placement; take no pose
    // that leaves the markers unexplained) jumped the hand centimetres
    // along the view ray, where it then stayed. With the palm's discs
    // weighed as rings the fit is at its loosest in depth.
    let mpjpe = mean_mpjpe_over(1233..=1242, Smoothing::Steadied, |t| {
        t.correspondence.image_disc_weight = 1.0;
    });
    assert!(mpjpe < 10.0, "{mpjpe:.2} mm");
}

#[test]
fn with_a_cost_for_skipped_points_a_lone_mcp_disc_is_not_taken_for_the_pip() {
    // A finger showing only its MCP disc: without the cost the start takes
    // the disc for the PIP ring and bends the finger back on itself.
    let track = |cost| {
        mean_mpjpe_over(1161..=1170, Smoothing::Steadied, move |t| {
            t.correspondence.skipped_point_cost = cost;
        })
    };
    let (weighed, free) = (track(12.0), track(0.0));
    assert!(
        weighed < 0.95 * free,
        "{weighed:.2} mm weighed against {free:.2} mm free"
    );
}

#[test]
fn a_search_does_not_move_a_hand_seen_without_its_palm_far_along_the_view_ray() {
    // When a frame shows finger markers and no palm point, a search finds
    // fits of them to a fraction of a pixel far nearer the camera; the
    // veto keeps the hand near its predicted depth (live, as sessions run).
    let track = |jump| {
        mean_mpjpe_over(1141..=1150, Smoothing::Causal, move |t| {
            t.status.unanchored_depth_jump = jump;
        })
    };
    let (held, free) = (
        track(TrackerConfig::default().status.unanchored_depth_jump),
        track(0.0),
    );
    assert!(held < 10.0, "{held:.2} mm");
    assert!(held < free, "{held:.2} mm held against {free:.2} mm free");
}

#[test]
fn the_cap_of_a_straight_finger_is_found_though_only_its_pip_ring_is_near() {
    // Seed 955, frame 3, as `synth --images` renders it: the index finger
    // points away from the others, and its cap's only neighbour within
    // `company_reach` of its length is its PIP ring. Judged by its own
    // company alone, the cap was dropped.
    let seq = synth::generate(&SynthConfig {
        glove: GloveName::Simple,
        frames: 4,
        seed: 955,
        proportion_jitter: 0.05,
        ..SynthConfig::default()
    })
    .unwrap();
    let hand = seq.hand.geometry().unwrap();
    let glove = Glove::simple();
    let pose = seq.frames[3]
        .truth
        .as_ref()
        .unwrap()
        .params
        .unwrap()
        .to_pose();
    let out = Renderer::default()
        .render(
            &seq.camera,
            &hand,
            &pose,
            &glove,
            &RenderConfig::default(),
            955 ^ (3 << 20),
        )
        .unwrap();
    let tip = out
        .markers
        .iter()
        .find(|m| m.joint == glovetrack_core::Joint::IndexTip && m.area >= MIN_VISIBLE_AREA)
        .and_then(|m| m.centroid)
        .expect("the index tip's cap is in view");
    let mut detector = Detector::new(&glove, DetectorConfig::default()).unwrap();
    let found = detector.detect(&out.image.view());
    assert!(
        found
            .iter()
            .any(|c| c.marker.finger == Some(glovetrack_core::Finger::Index)
                && (c.marker.x - tip[0]).hypot(c.marker.y - tip[1]) < 3.0),
        "no index candidate near the cap at {tip:?}: {found:?}"
    );
}
