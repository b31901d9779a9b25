//! Helpers shared by the integration tests.

use glovetrack_core::detect::{Detector, DetectorConfig};
use glovetrack_core::eval::{EvalReport, Evaluation};
use glovetrack_core::render::{RenderConfig, Renderer};
use glovetrack_core::synth::{self, SynthConfig};
use glovetrack_core::track::{Smoothing, track_recording};
use glovetrack_core::{Observation, Tracker, TrackerConfig};

/// Renders `config`'s sequence in its glove (each frame's noise drawn from
/// `frame_seed(i)`; `synth --images` draws `seed ^ (i << 20)`) and tracks
/// the detector's candidates with `smoothing` and `tracker`: the
/// evaluation against the truth.
pub fn track_rendered(
    config: &SynthConfig,
    frame_seed: impl Fn(usize) -> u64,
    smoothing: Smoothing,
    tracker: TrackerConfig,
) -> EvalReport {
    let seq = synth::generate(config).unwrap();
    let hand = seq.hand.geometry().unwrap();
    let glove = config.glove_definition();
    let mut renderer = Renderer::default();
    let mut detector = Detector::new(&glove, DetectorConfig::default()).unwrap();
    let frames: Vec<(f64, Vec<Observation>)> = seq
        .frames
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let pose = f.truth.as_ref().unwrap().params.unwrap().to_pose();
            let render = RenderConfig::default();
            let out = renderer
                .render(&seq.camera, &hand, &pose, &glove, &render, frame_seed(i))
                .unwrap();
            let found = detector.detect(&out.image.view());
            (f.t, found.iter().map(|c| c.observation()).collect())
        })
        .collect();
    let mut setup =
        Tracker::new(seq.camera.clone(), hand.clone(), tracker).with_markers(&glove.markers);
    setup.set_marker_model(glove.marker_model(&hand, true));
    let descriptors = track_recording(&setup, &frames, smoothing);
    let mut e = Evaluation::default();
    for (d, f) in descriptors.iter().zip(&seq.frames) {
        e.add(d, f.truth.as_ref().unwrap());
    }
    e.report()
}
