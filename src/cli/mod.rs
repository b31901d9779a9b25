//! The `glovetrack` command line: thin shells over the core and the service.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// `println!` for a command's report that returns an error instead of
/// panicking when stdout is gone (`glovetrack eval … | head`).
macro_rules! say {
    ($($arg:tt)*) => {
        $crate::cli::print_line(format_args!($($arg)*))
    };
}

mod ablate;
mod bench;
mod calibrate;
mod calibrate_hand;
mod detect;
mod eval;
pub mod loadtest;
mod project;
mod serve;
mod synth;
mod track;

/// Hand tracking from colour-glove frames or 2D hand points.
#[derive(Parser, Debug)]
#[command(name = "glovetrack", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the HTTP and WebSocket service.
    Serve(serve::ServeArgs),
    /// Track a sequence file; one descriptor per frame as JSON Lines on stdout.
    Track(track::TrackArgs),
    /// Write a synthetic sequence with ground truth.
    Synth(synth::SynthArgs),
    /// A sequence with truth from recorded 3D joints (real hands).
    ProjectJoints(project::ProjectArgs),
    /// Score a sequence's descriptors against its ground truth.
    Eval(eval::EvalArgs),
    /// What each switchable mechanism of the tracker is worth on sequences with truth.
    Ablate(ablate::AblateArgs),
    /// Measure fitting and end-to-end tracking speed.
    Bench(bench::BenchArgs),
    /// Drive N WebSocket sessions at F Hz against a running service; report latency and fps.
    Loadtest(loadtest::LoadtestArgs),
    /// Detect the glove's markers in one frame; candidates as JSON.
    Detect(detect::DetectArgs),
    /// The user's hand model from a calibration recording of 3D joints in several poses.
    CalibrateHand(calibrate_hand::CalibrateHandArgs),
    /// Fit a glove's palette to frames of the real glove under this camera and light.
    CalibrateGlove(calibrate::CalibrateArgs),
}

/// A failure the user can act on: printed as one line, non-zero exit.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// The input was read but is not valid (exit 2).
    #[error("{0}")]
    Input(String),
    /// Anything else: I/O, the service (exit 1).
    #[error("{0}")]
    Other(String),
}

impl From<std::io::Error> for CliError {
    fn from(e: std::io::Error) -> Self {
        CliError::Other(e.to_string())
    }
}

impl From<crate::io::ReadError> for CliError {
    fn from(e: crate::io::ReadError) -> Self {
        match e {
            crate::io::ReadError::Io { .. } => CliError::Other(e.to_string()),
            _ => CliError::Input(e.to_string()),
        }
    }
}

/// Reads a JSON file of `T` (objects only), naming the file in errors.
fn read_json<T: serde::de::DeserializeOwned>(path: &std::path::Path) -> Result<T, CliError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CliError::Other(format!("{}: {e}", path.display())))?;
    glovetrack_core::sequence::parse_json(&text)
        .map_err(|e| CliError::Input(format!("{}: {e}", path.display())))
}

/// Which frames of a recording a command takes: `--first N --count M`.
#[derive(clap::Args, Debug)]
struct FrameRange {
    /// Take frames from this index on.
    #[arg(long, default_value_t = 0)]
    first: usize,
    /// Take at most this many frames.
    #[arg(long)]
    count: Option<usize>,
}

impl FrameRange {
    /// The indices kept of `len` frames; an input error when none is.
    fn of(&self, len: usize) -> Result<std::ops::Range<usize>, CliError> {
        let end = self
            .count
            .map_or(len, |n| self.first.saturating_add(n).min(len));
        if self.first >= end {
            return Err(CliError::Input(format!(
                "--first {} leaves no frame of {len}",
                self.first
            )));
        }
        Ok(self.first..end)
    }
}

/// Writes one line to stdout (see `say!`).
fn print_line(line: std::fmt::Arguments) -> Result<(), CliError> {
    use std::io::Write;
    writeln!(std::io::stdout().lock(), "{line}")?;
    Ok(())
}

/// Parses the command line, runs it and maps failures to exit codes.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Serve(a) => serve::run(a),
        Command::Track(a) => track::run(a),
        Command::Synth(a) => synth::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Ablate(a) => ablate::run(a),
        Command::ProjectJoints(a) => project::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Loadtest(a) => loadtest::run(a),
        Command::Detect(a) => detect::run(a),
        Command::CalibrateGlove(a) => calibrate::run(a),
        Command::CalibrateHand(a) => calibrate_hand::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let line = e.to_string().replace('\n', " ");
            eprintln!("glovetrack: {line}");
            match e {
                CliError::Input(_) => ExitCode::from(2),
                CliError::Other(_) => ExitCode::from(1),
            }
        }
    }
}
