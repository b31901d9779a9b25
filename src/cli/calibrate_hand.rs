//! `glovetrack calibrate-hand RECORDING.json -o HAND.json`: the user's hand
//! model from a calibration recording of 3D joints in several poses.

use std::path::PathBuf;

use glovetrack_core::HandGeometry;
use glovetrack_core::sequence::HandSpec;
use glovetrack_core::synth::JointRecording;

use super::CliError;

#[derive(clap::Args, Debug)]
pub struct CalibrateHandArgs {
    /// A joint recording (as `project-joints` reads): `{camera, handedness?, fps, frames}`.
    pub recording: PathBuf,
    /// Use frames from this index on.
    #[arg(long, default_value_t = 0)]
    pub first: usize,
    /// Use at most this many frames.
    #[arg(long)]
    pub count: Option<usize>,
    /// Where to write the hand: a sequence's `hand` object, `{handedness, calibrated}`.
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
}

pub fn run(args: CalibrateHandArgs) -> Result<(), CliError> {
    let recording: JointRecording = super::read_json(&args.recording)?;
    let end = args.count.map_or(recording.frames.len(), |n| {
        (args.first + n).min(recording.frames.len())
    });
    let frames = recording.frames.get(args.first..end).unwrap_or_default();
    if frames.is_empty() {
        return Err(CliError::Input(format!(
            "{}: no frames from {} on",
            args.recording.display(),
            args.first
        )));
    }
    let hand = HandGeometry::calibrate(frames, recording.handedness)
        .map_err(|e| CliError::Input(format!("{}: {e}", args.recording.display())))?;
    let spec = HandSpec {
        handedness: recording.handedness,
        calibrated: Some(hand),
        ..HandSpec::default()
    };
    let text = serde_json::to_string_pretty(&spec).map_err(|e| CliError::Other(e.to_string()))?;
    std::fs::write(&args.output, text + "\n")
        .map_err(|e| CliError::Other(format!("{}: {e}", args.output.display())))?;
    Ok(())
}
