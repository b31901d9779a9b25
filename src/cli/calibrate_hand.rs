//! `glovetrack calibrate-hand RECORDING.json -o HAND.json`: the user's hand
//! model from a calibration recording of 3D joints in several poses.

use std::path::PathBuf;

use glovetrack_core::HandGeometry;
use glovetrack_core::sequence::HandSpec;
use glovetrack_core::synth::JointRecording;

use super::{CliError, FrameRange};

#[derive(clap::Args, Debug)]
pub struct CalibrateHandArgs {
    /// A joint recording (as `project-joints` reads): `{camera, handedness?, fps, frames}`.
    pub recording: PathBuf,
    #[command(flatten)]
    frames: FrameRange,
    /// Where to write the hand: a sequence's `hand` object, `{handedness, calibrated}`.
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
}

pub fn run(args: CalibrateHandArgs) -> Result<(), CliError> {
    let recording: JointRecording = super::read_json(&args.recording)?;
    let keep = args.frames.of(recording.frames.len())?;
    let hand = HandGeometry::calibrate(&recording.frames[keep], recording.handedness)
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
