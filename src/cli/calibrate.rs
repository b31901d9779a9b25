//! `glovetrack calibrate-glove FRAMES... -o GLOVE.json`: a glove whose
//! palette matches this camera and light, from frames of the real glove;
//! with `--recording`, its dimensions measured from a tracked recording.

use std::path::PathBuf;

use glovetrack_core::TrackerConfig;
use glovetrack_core::detect::Glove;
use glovetrack_core::detect::calibrate::{CalibrationConfig, calibrate_palette};
use glovetrack_core::sequence::GloveSpec;
use glovetrack_core::track::MarkerErrors;

use super::CliError;
use super::detect::load_glove;
use crate::io::image::{self as frames, SizeLimit};

#[derive(clap::Args, Debug)]
pub struct CalibrateArgs {
    /// Frames (PNG or JPEG) showing the glove under the light to calibrate for.
    #[arg(required_unless_present = "recording")]
    pub frames: Vec<PathBuf>,
    /// The glove whose palette to start from: `unique`, `simple` or a file.
    #[arg(long, default_value = "unique")]
    pub glove: String,
    /// A sequence of image frames of the glove moving (INTERFACES §1): it is
    /// tracked with the glove and the glove's dimensions (disc height, tube
    /// radius, cap length) measured from it.
    #[arg(long)]
    pub recording: Option<PathBuf>,
    /// Tracker tuning for the recording as JSON (its `glove` part says how
    /// the glove is measured).
    #[arg(long, requires = "recording")]
    pub config: Option<PathBuf>,
    /// Also write `marker_weights`, each kind of marker weighed by the
    /// inverse of its centroid's error variance at the recording's true
    /// poses (its frames' `truth.params`), or else by its residuals'
    /// (the config's `glove.learn_marker_weights`). The errors are printed
    /// either way. Off by default: on our renders such weights tracked
    /// worse than the default ones (docs/gloves.md).
    #[arg(long, requires = "recording")]
    pub marker_weights: bool,
    /// Where to write the calibrated glove JSON.
    #[arg(short = 'o', long)]
    pub output: PathBuf,
}

pub fn run(args: CalibrateArgs) -> Result<(), CliError> {
    let mut glove = load_glove(&args.glove)?;
    if !args.frames.is_empty() {
        glove = calibrate_colours(&glove, &args.frames)?;
    }
    if let Some(recording) = &args.recording {
        let config = crate::io::read_tracker_config(args.config.as_deref())?;
        glove = measure(&glove, recording, config, args.marker_weights)?;
    }
    let text = serde_json::to_string_pretty(&glove).map_err(|e| CliError::Other(e.to_string()))?;
    std::fs::write(&args.output, text + "\n")
        .map_err(|e| CliError::Other(format!("{}: {e}", args.output.display())))?;
    Ok(())
}

fn calibrate_colours(glove: &Glove, paths: &[PathBuf]) -> Result<Glove, CliError> {
    let mut decoded = Vec::with_capacity(paths.len());
    for path in paths {
        let frame = frames::read(path, SizeLimit::default()).map_err(|e| match e {
            frames::FrameError::Io { .. } => CliError::Other(e.to_string()),
            e => CliError::Input(format!("{}: {e}", path.display())),
        })?;
        decoded.push(frame);
    }
    let views: Vec<_> = decoded.iter().map(|f| f.view()).collect();
    let (calibrated, fits) = calibrate_palette(glove, &views, &CalibrationConfig::default())
        .map_err(|e| CliError::Input(e.to_string()))?;
    for fit in &fits {
        let seen = if fit.pixels == 0 {
            " (not seen, kept)".to_string()
        } else {
            format!(" ({} px)", fit.pixels)
        };
        eprintln!("{:>8}: {:?} -> {:?}{seen}", fit.name, fit.before, fit.after);
    }
    Ok(calibrated)
}

/// Tracks `recording` wearing `glove` and returns the glove as measured.
fn measure(
    glove: &Glove,
    recording: &std::path::Path,
    config: TrackerConfig,
    write_weights: bool,
) -> Result<Glove, CliError> {
    let (mut seq, hand) = crate::io::read_sequence(recording)?;
    if seq.frames.iter().all(|f| f.markers.is_some()) {
        return Err(CliError::Input(format!(
            "{}: the recording has no image frames; a glove is measured from images",
            recording.display()
        )));
    }
    let spec = serde_json::to_value(glove).map_err(|e| CliError::Other(e.to_string()))?;
    seq.glove = GloveSpec::Inline(spec);
    let frames = crate::io::frame_sources(&seq, recording)?;
    let mut tracker = frames.tracker(&seq, hand, config);
    let mut known_poses = Vec::new();
    for (i, frame) in seq.frames.iter().enumerate() {
        let observations = frames.observations(i, frame)?;
        tracker.track(frame.t, &observations);
        if let Some(params) = frame.truth.as_ref().and_then(|t| t.params.as_ref()) {
            known_poses.push((params.to_pose(), observations));
        }
    }
    // Where the recording knows its poses, each marker's error there, on
    // the glove as measured (an error the dimensions explain is not noise).
    let mut at_truth = tracker.fresh();
    let mut errors = MarkerErrors::default();
    for (pose, observations) in &known_poses {
        at_truth.add_marker_errors(pose, observations, &mut errors);
    }
    let measured = tracker.glove_measurement().ok_or_else(|| {
        CliError::Input(format!(
            "{}: too few well-fitted frames of varied pose to measure the glove from \
             ({} needed); record the hand turning and bending its fingers",
            recording.display(),
            tracker.config().glove.first_fit_keyframes
        ))
    })?;
    let [thickness, radius, cap] = measured.factors;
    let areas = measured
        .ring_area_scale
        .map_or("not measured".to_string(), |s| format!("{s:.3}"));
    let marker_weights = errors
        .weights(&tracker.marker_weights())
        .or(measured.marker_weights);
    if errors.counts()[0] > 0 {
        let sigmas: Vec<String> = MarkerErrors::kinds()
            .iter()
            .zip(errors.sigma_px())
            .zip(errors.counts())
            .map(|((kind, sigma), n)| match sigma {
                Some(s) => format!("{kind:?} {s:.3} px ({n})"),
                None => format!("{kind:?} too few ({n})"),
            })
            .collect();
        eprintln!("marker errors at the true poses: {}", sigmas.join(", "));
    }
    let weights = marker_weights.map_or("not measured".to_string(), |w| {
        format!(
            "disc {:.3}, mostly hidden ring {:.3}, cap {:.3}, wrist band {:.3}",
            w.disc, w.mostly_hidden_ring, w.cap, w.wrist_band
        )
    });
    eprintln!(
        "measured from {} keyframes: palm half thickness {:+.4} of hand length, \
         tube radii x{:.3}, caps x{:.3}, ring area scale {areas}; marker weights {weights}",
        measured.keyframes,
        thickness,
        radius.exp(),
        cap.exp()
    );
    Ok(glove.with_measured(
        &measured.surface,
        &measured.sizes,
        marker_weights.as_ref().filter(|_| write_weights),
    ))
}
