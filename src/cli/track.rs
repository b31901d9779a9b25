//! `glovetrack track SEQUENCE.json`: one descriptor per frame as JSON Lines.

use std::io::{BufWriter, IsTerminal, Write};
use std::path::PathBuf;

use glovetrack_core::layout::{Layout, shape, write_recording};
use glovetrack_core::track::{Smoothing, track_recording_and_hand};
use glovetrack_core::{Descriptor, HandGeometry, Sequence, TrackerConfig};

use crate::io::FrameSources;

use super::CliError;

#[derive(clap::Args, Debug)]
pub struct TrackArgs {
    /// The sequence file (INTERFACES §1).
    pub sequence: PathBuf,
    /// Tracker tuning as JSON (any subset of the tracker's configuration).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Track forward and backward in time and combine the passes: more
    /// accurate for recorded sequences, at twice the CPU.
    #[arg(long, conflicts_with = "causal")]
    pub smooth: bool,
    /// Track each frame from the frames before it only, as a live session
    /// does, and print each descriptor as soon as it is fitted. By default
    /// the joint angles and the hand's depth are then steadied over the
    /// whole recording, so output starts once every frame is tracked.
    #[arg(long)]
    pub causal: bool,
    /// Output layout: `native` descriptors, `webxr`, `openxr` or
    /// `mediapipe` (one JSON document a line), or the whole recording as
    /// `bvh` or `csv`.
    #[arg(long, default_value = "native", value_parser = parse_layout)]
    pub layout: Layout,
}

fn parse_layout(name: &str) -> Result<Layout, String> {
    Layout::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = Layout::ALL.iter().map(|l| l.name()).collect();
        format!("one of {}", names.join(", "))
    })
}

impl TrackArgs {
    pub fn smoothing(&self) -> Smoothing {
        smoothing(self.causal, self.smooth)
    }
}

/// The smoothing the `--causal` and `--smooth` flags ask for (clap keeps
/// them apart; were both set, causal would win).
pub fn smoothing(causal: bool, smooth: bool) -> Smoothing {
    Smoothing::from_flags(causal, smooth).unwrap_or(Smoothing::Causal)
}

pub fn run(args: TrackArgs) -> Result<(), CliError> {
    let (seq, hand) = crate::io::read_sequence(&args.sequence)?;
    let config = crate::io::read_tracker_config(args.config.as_deref())?;
    let frames = crate::io::frame_sources(&seq, &args.sequence)?;
    let mut out = BufWriter::new(std::io::stdout().lock());
    let layout = args.layout;
    if args.smoothing() != Smoothing::Causal || layout.is_recording() {
        let (descriptors, hand) = track_all(&seq, &frames, hand, config, args.smoothing())?;
        out.write_all(&write_recording(&descriptors, layout, &seq.camera, &hand))?;
        out.flush()?;
        return Ok(());
    }
    let mut tracker = frames.tracker(&seq, hand, config);
    let progress = std::io::stderr().is_terminal();
    let total = seq.frames.len();
    for (i, frame) in seq.frames.iter().enumerate() {
        let observations = frames.observations(i, frame)?;
        let descriptor = tracker.track(frame.t, &observations);
        serde_json::to_writer(&mut out, &shape(&descriptor, layout, &seq.camera))
            .map_err(|e| CliError::Other(e.to_string()))?;
        out.write_all(b"\n")?;
        if progress && (i % 100 == 99 || i + 1 == total) {
            eprint!("\rframe {}/{total}", i + 1);
        }
    }
    if progress {
        eprintln!();
    }
    out.flush()?;
    Ok(())
}

/// Tracks every frame of a sequence in memory; also gives the hand as the
/// tracker ended with it.
pub fn track_all(
    seq: &Sequence,
    frames: &FrameSources,
    hand: HandGeometry,
    config: TrackerConfig,
    smoothing: Smoothing,
) -> Result<(Vec<Descriptor>, HandGeometry), CliError> {
    let observed = seq
        .frames
        .iter()
        .enumerate()
        .map(|(i, frame)| Ok((frame.t, frames.observations(i, frame)?)))
        .collect::<Result<Vec<_>, CliError>>()?;
    let tracker = frames.tracker(seq, hand, config);
    Ok(track_recording_and_hand(&tracker, &observed, smoothing))
}
