//! `glovetrack eval SEQUENCE.json`: scores descriptors against the sequence's truth.

use std::io::BufRead;
use std::path::PathBuf;

use glovetrack_core::Descriptor;
use glovetrack_core::eval::{EvalReport, Evaluation};

use super::CliError;

#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// Sequence files with `truth` on every frame.
    #[arg(required = true)]
    pub sequences: Vec<PathBuf>,
    /// Descriptors to score (JSON Lines, as `track` writes them); without
    /// it each sequence is tracked here.
    #[arg(long)]
    pub descriptors: Option<PathBuf>,
    /// Tracker tuning as JSON.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Track forward and backward and combine the passes (as `track --smooth`).
    #[arg(long, conflicts_with_all = ["descriptors", "causal"])]
    pub smooth: bool,
    /// Track causally, as a live session (as `track --causal`).
    #[arg(long, conflicts_with = "descriptors")]
    pub causal: bool,
}

pub fn run(args: EvalArgs) -> Result<(), CliError> {
    if args.descriptors.is_some() && args.sequences.len() != 1 {
        return Err(CliError::Input(
            "--descriptors goes with exactly one sequence".into(),
        ));
    }
    let config = crate::io::read_tracker_config(args.config.as_deref())?;
    let mut total = Evaluation::default();
    for path in &args.sequences {
        let (seq, hand) = crate::io::read_sequence(path)?;
        let descriptors: Vec<Descriptor> = match &args.descriptors {
            Some(d) => read_descriptors(d)?,
            None => {
                let frames = crate::io::frame_sources(&seq, path)?;
                super::track::track_all(
                    &seq,
                    &frames,
                    hand,
                    config.clone(),
                    super::track::smoothing(args.causal, args.smooth),
                )?
                .0
            }
        };
        if descriptors.len() != seq.frames.len() {
            return Err(CliError::Input(format!(
                "{}: {} descriptors for {} frames",
                path.display(),
                descriptors.len(),
                seq.frames.len()
            )));
        }
        let mut one = Evaluation::default();
        for (i, (d, f)) in descriptors.iter().zip(seq.frames.iter()).enumerate() {
            let truth = f.truth.as_ref().ok_or_else(|| {
                CliError::Input(format!("{}: frame {i} has no truth", path.display()))
            })?;
            one.add(d, truth);
        }
        if args.sequences.len() > 1 && !args.json {
            say!("{}: {}", path.display(), summary(&one.report()))?;
        }
        total.merge(&one);
    }
    let report = total.report();
    if args.json {
        say!(
            "{}",
            serde_json::to_string_pretty(&report).map_err(|e| CliError::Other(e.to_string()))?
        )?;
    } else {
        say!("{}", summary(&report))?;
    }
    Ok(())
}

fn summary(r: &EvalReport) -> String {
    format!(
        "frames {}  MPJPE {:.2} mm (p95 {:.2})  wrist-relative {:.2} mm  position {:.2} cm  orientation {:.2}°  angles {:.2}°  lost {:.2} %  uncertain {:.2} %  iterations/frame {:.1} (p50 {}, p99 {}, max {})",
        r.frames,
        r.mpjpe_mm,
        r.mpjpe_p95_mm,
        r.mpjpe_wrist_relative_mm,
        r.position_error_cm,
        r.orientation_error_deg,
        r.mean_angle_error_deg,
        100.0 * r.lost_share,
        100.0 * r.uncertain_share,
        r.iterations_per_frame,
        r.iterations_p50,
        r.iterations_p99,
        r.iterations_max
    )
}

fn read_descriptors(path: &std::path::Path) -> Result<Vec<Descriptor>, CliError> {
    let file = std::fs::File::open(path)
        .map_err(|e| CliError::Other(format!("{}: {e}", path.display())))?;
    let mut out = Vec::new();
    for (i, line) in std::io::BufReader::new(file).lines().enumerate() {
        let line = line?;
        if line.trim().is_empty() {
            continue;
        }
        let d = serde_json::from_str(&line)
            .map_err(|e| CliError::Input(format!("{}: line {}: {e}", path.display(), i + 1)))?;
        out.push(d);
    }
    Ok(out)
}
