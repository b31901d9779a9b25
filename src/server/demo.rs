//! The demo sequence the web page streams (`GET /v1/demo/sequence`).

use glovetrack_core::Sequence;
use glovetrack_core::synth::{self, SynthConfig, SynthError};

/// Length of the demo sequence, frames (10 s at 30 fps; the page loops it).
pub const DEMO_FRAMES: usize = 300;

/// Seed of the demo sequence: a tour that shows several shapes and a palm turn.
const DEMO_SEED: u64 = 7;

/// A synthetic tour of hand shapes as a VGA camera sees the standard glove
/// at arm's length, with marker noise, self-occlusion and truth.
pub fn demo_sequence() -> Result<Sequence, SynthError> {
    synth::generate(&SynthConfig {
        frames: DEMO_FRAMES,
        noise_px: 0.5,
        occlusion: true,
        depth_range: Some([0.32, 0.5]),
        seed: DEMO_SEED,
        ..SynthConfig::default()
    })
}
