//! `glovetrack track SEQUENCE.json`: one descriptor per frame as JSON Lines.

use std::io::{BufWriter, IsTerminal, Write};
use std::path::PathBuf;

use super::CliError;

#[derive(clap::Args, Debug)]
pub struct TrackArgs {
    /// The sequence file (INTERFACES §1).
    pub sequence: PathBuf,
    /// Tracker tuning as JSON (any subset of the tracker's configuration).
    #[arg(long)]
    pub config: Option<PathBuf>,
}

pub fn run(args: TrackArgs) -> Result<(), CliError> {
    let (seq, hand) = crate::io::read_sequence(&args.sequence)?;
    let config = crate::io::read_tracker_config(args.config.as_deref())?;
    let frames = crate::io::frame_sources(&seq, &args.sequence)?;
    let mut tracker = frames.tracker(&seq, hand, config);
    let mut out = BufWriter::new(std::io::stdout().lock());
    let progress = std::io::stderr().is_terminal();
    let total = seq.frames.len();
    for (i, frame) in seq.frames.iter().enumerate() {
        let observations = frames.observations(i, frame)?;
        let descriptor = tracker.track(frame.t, &observations);
        serde_json::to_writer(&mut out, &descriptor).map_err(|e| CliError::Other(e.to_string()))?;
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
