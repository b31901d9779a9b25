//! `glovetrack project-joints RECORDING.json -o SEQ.json`: a sequence with
//! truth from recorded 3D joints (see `scripts/real-hands.sh`).

use std::path::PathBuf;

use glovetrack_core::synth::{self, HandGiven, JointRecording, ProjectionOptions};

use super::{CliError, FrameRange};

#[derive(clap::Args, Debug)]
pub struct ProjectArgs {
    /// `{camera, handedness?, fps, frames: [[[x, y, z] × 21], ...]}`, camera frame, metres.
    pub recording: PathBuf,
    /// Every point seen (default: hidden where the hand hides it).
    #[arg(long)]
    pub all_visible: bool,
    /// Gaussian marker noise per axis, pixels.
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// The frame whose joints are the sequence's `reference_joints`.
    #[arg(long, default_value_t = 0)]
    pub reference_frame: usize,
    /// Give the tracker only the hand length measured in the reference frame.
    #[arg(long)]
    pub length_only: bool,
    /// The sequence's hand from this file instead (as `calibrate-hand` writes it).
    #[arg(long, conflicts_with = "length_only")]
    pub hand: Option<PathBuf>,
    #[command(flatten)]
    frames: FrameRange,
    /// Seed of the noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Where to write the sequence.
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
}

pub fn run(args: ProjectArgs) -> Result<(), CliError> {
    let recording: JointRecording = super::read_json(&args.recording)?;
    let options = ProjectionOptions {
        occlusion: !args.all_visible,
        noise_px: args.noise,
        hand: if args.length_only {
            HandGiven::Length(args.reference_frame)
        } else {
            HandGiven::Reference(args.reference_frame)
        },
        seed: args.seed,
    };
    let mut seq = synth::project_recording(&recording, &options)
        .map_err(|e| CliError::Input(format!("{}: {e}", args.recording.display())))?;
    let keep = args.frames.of(seq.frames.len())?;
    if let Some(path) = &args.hand {
        let hand: glovetrack_core::sequence::HandSpec = super::read_json(path)?;
        hand.geometry()
            .map_err(|e| CliError::Input(format!("{}: {e}", path.display())))?;
        seq.hand = hand;
    }
    seq.frames.truncate(keep.end);
    seq.frames.drain(..keep.start);
    crate::io::write_sequence(&args.output, &seq)?;
    Ok(())
}
