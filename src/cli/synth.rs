//! `glovetrack synth`: a synthetic sequence with ground truth on every frame.

use std::path::{Path, PathBuf};

use glovetrack_core::detect::Glove;
use glovetrack_core::render::{RenderConfig, Renderer};
use glovetrack_core::sequence::GloveName;
use glovetrack_core::synth::{self, MotionSpeed, SynthConfig};
use glovetrack_core::{Handedness, Joint, Sequence};

use super::CliError;

#[derive(clap::Args, Debug)]
pub struct SynthArgs {
    /// Shapes to visit in order, comma-separated (default: a random tour of the library).
    #[arg(long)]
    pub shapes: Option<String>,
    /// Number of frames.
    #[arg(long)]
    pub frames: Option<usize>,
    /// Frames per second.
    #[arg(long)]
    pub fps: Option<f64>,
    /// Gaussian marker noise per axis, pixels.
    #[arg(long)]
    pub noise: Option<f64>,
    /// Hide markers behind fingers and palm.
    #[arg(long)]
    pub occlusion: bool,
    /// Seed of every random choice.
    #[arg(long)]
    pub seed: Option<u64>,
    /// `right` or `left`.
    #[arg(long, value_parser = parse_handedness)]
    pub hand: Option<Handedness>,
    /// Wrist to middle fingertip, metres.
    #[arg(long)]
    pub hand_length: Option<f64>,
    /// Relative per-seed change of bone lengths and palm (another person's
    /// hand); the sequence then carries it as `reference_joints`.
    #[arg(long)]
    pub proportion_jitter: Option<f64>,
    /// Camera preset: `vga` (640×480), `hd720` (1280×720) or `hd1080` (1920×1080).
    #[arg(long)]
    pub camera: Option<String>,
    /// `still`, `slow`, `normal` or `fast`.
    #[arg(long, value_parser = parse_motion)]
    pub motion: Option<MotionSpeed>,
    /// Chance that a visible marker is missing.
    #[arg(long)]
    pub drop: Option<f64>,
    /// Chance per frame of one spurious candidate.
    #[arg(long)]
    pub spurious: Option<f64>,
    /// `unique` (markers name their point) or `simple` (only their finger).
    #[arg(long, value_parser = parse_glove)]
    pub glove: Option<GloveName>,
    /// Which points of each finger carry a marker (the glove's `markers`):
    /// joint types from mcp, pip, dip, tip, e.g. `mcp,pip,dip,tip`; the
    /// wrist always does. Default: the glove's own (simple: mcp,pip,tip).
    #[arg(long)]
    pub markers: Option<String>,
    /// Random shift of timestamps, as a share of the frame interval.
    #[arg(long)]
    pub timestamp_jitter: Option<f64>,
    /// A full generator configuration as JSON; the flags above override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Draw (and write into the sequence) this glove file instead of the
    /// standard glove of its kind: another glove's palette or dimensions.
    #[arg(long, value_name = "GLOVE.json")]
    pub glove_file: Option<PathBuf>,
    /// Render glove frames into this folder and write `image` frames.
    #[arg(long)]
    pub images: Option<PathBuf>,
    /// Render settings for --images as JSON (any subset: `blur_sigma`,
    /// `noise_sigma`, `light`, `ambient`, `specular`, `gain`,
    /// `colour_cast`, `sleeve`, `clutter`).
    #[arg(long, requires = "images", value_name = "RENDER.json")]
    pub render_config: Option<PathBuf>,
    /// Where to write the sequence.
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
}

fn parse_handedness(s: &str) -> Result<Handedness, String> {
    match s {
        "right" => Ok(Handedness::Right),
        "left" => Ok(Handedness::Left),
        _ => Err(format!("{s:?} is not right or left")),
    }
}

fn parse_motion(s: &str) -> Result<MotionSpeed, String> {
    MotionSpeed::from_name(s).ok_or_else(|| format!("{s:?} is not still, slow, normal or fast"))
}

fn parse_glove(s: &str) -> Result<GloveName, String> {
    match s {
        "unique" => Ok(GloveName::Unique),
        "simple" => Ok(GloveName::Simple),
        _ => Err(format!("{s:?} is not unique or simple")),
    }
}

/// The generator configuration these arguments describe.
pub fn config_of(args: &SynthArgs) -> Result<SynthConfig, CliError> {
    let mut c = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| CliError::Other(format!("{}: {e}", path.display())))?;
            glovetrack_core::sequence::parse_json::<SynthConfig>(&text)
                .map_err(|e| CliError::Input(format!("{}: {e}", path.display())))?
        }
        None => SynthConfig::default(),
    };
    if let Some(s) = &args.shapes {
        c.shapes = synth::parse_shape_list(s).map_err(|e| CliError::Input(e.to_string()))?;
    }
    if let Some(name) = &args.camera {
        c.camera = synth::camera_preset(name).ok_or_else(|| {
            CliError::Input(format!(
                "unknown camera {name:?}; presets: {}",
                synth::CAMERA_PRESETS.join(", ")
            ))
        })?;
    }
    macro_rules! set {
        ($($field:ident <- $arg:expr),* $(,)?) => { $(if let Some(v) = $arg { c.$field = v; })* };
    }
    set!(frames <- args.frames, fps <- args.fps, noise_px <- args.noise, seed <- args.seed,
         handedness <- args.hand, hand_length <- args.hand_length, proportion_jitter <- args.proportion_jitter,
         motion <- args.motion, drop_probability <- args.drop, spurious_probability <- args.spurious,
         glove <- args.glove, timestamp_jitter <- args.timestamp_jitter);
    if let Some(list) = &args.markers {
        c.markers =
            Some(synth::parse_marker_list(list).map_err(|e| CliError::Input(e.to_string()))?);
    }
    c.occlusion |= args.occlusion;
    Ok(c)
}

pub fn run(args: SynthArgs) -> Result<(), CliError> {
    let config = config_of(&args)?;
    let mut seq = synth::generate(&config).map_err(|e| CliError::Input(e.to_string()))?;
    if let Some(path) = &args.glove_file {
        let text = std::fs::read_to_string(path)
            .map_err(|e| CliError::Other(format!("{}: {e}", path.display())))?;
        let glove: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| CliError::Input(format!("{}: {e}", path.display())))?;
        let spec = glovetrack_core::sequence::GloveSpec::Inline(glove);
        Glove::from_spec(&spec).map_err(|e| CliError::Input(format!("{}: {e}", path.display())))?;
        seq.glove = spec;
    }
    if let Some(dir) = &args.images {
        let render = match &args.render_config {
            None => RenderConfig::default(),
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .map_err(|e| CliError::Other(format!("{}: {e}", path.display())))?;
                glovetrack_core::sequence::parse_json(&text)
                    .map_err(|e| CliError::Input(format!("{}: {e}", path.display())))?
            }
        };
        render_frames(&mut seq, dir, &args.output, config.seed, &render)?;
    }
    crate::io::write_sequence(&args.output, &seq)?;
    Ok(())
}

/// Renders every frame of `seq` as a glove image into `dir` and turns the
/// frames into `image` frames; `truth.visible` becomes the markers the
/// image shows (at least [`MIN_VISIBLE_AREA`] pixels).
fn render_frames(
    seq: &mut Sequence,
    dir: &Path,
    output: &Path,
    seed: u64,
    config: &RenderConfig,
) -> Result<(), CliError> {
    std::fs::create_dir_all(dir).map_err(|e| CliError::Other(format!("{}: {e}", dir.display())))?;
    let hand = seq
        .hand
        .geometry()
        .map_err(|e| CliError::Input(e.to_string()))?;
    let glove = Glove::from_spec(&seq.glove).map_err(|e| CliError::Input(e.to_string()))?;
    let base = output.parent().unwrap_or(Path::new(""));
    let mut renderer = Renderer::default();
    for (i, frame) in seq.frames.iter_mut().enumerate() {
        let Some(truth) = frame.truth.as_mut() else {
            continue;
        };
        let Some(params) = truth.params else {
            continue;
        };
        let frame_seed = seed ^ ((i as u64) << 20);
        let rendered = renderer
            .render(
                &seq.camera,
                &hand,
                &params.to_pose(),
                &glove,
                config,
                frame_seed,
            )
            .map_err(|e| CliError::Input(e.to_string()))?;
        let path = dir.join(format!("{i:06}.png"));
        crate::io::image::write_png(&path, &rendered.image)
            .map_err(|e| CliError::Other(e.to_string()))?;
        let mut visible: Vec<Joint> = rendered
            .markers
            .iter()
            .filter(|m| m.area >= MIN_VISIBLE_AREA)
            .map(|m| m.joint)
            .collect();
        visible.sort();
        visible.dedup();
        truth.visible = Some(visible);
        // Image paths are relative to the sequence file where they can be.
        let relative = path.strip_prefix(base).unwrap_or(&path);
        frame.image = Some(relative.to_string_lossy().into_owned());
        frame.markers = None;
    }
    Ok(())
}

/// Pixels a marker must show to count as visible in the truth.
const MIN_VISIBLE_AREA: u32 = 20;
