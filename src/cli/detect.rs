//! `glovetrack detect IMAGE [--glove G] [--overlay OUT.png]`: the marker
//! candidates of one frame as JSON; `--bench` measures the detector on
//! rendered frames instead.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use glovetrack_core::detect::evaluate::{DetectionScore, score_frame};
use glovetrack_core::detect::{Candidate, Detector, DetectorConfig, Glove, RgbImage};
use glovetrack_core::render::{Renderer, random_scene};
use glovetrack_core::{Camera, HandGeometry};
use serde::Serialize;

use super::CliError;
use crate::io::image::{self as frames, SizeLimit};

#[derive(clap::Args, Debug)]
pub struct DetectArgs {
    /// The frame (PNG or JPEG). Not needed with --bench.
    #[arg(required_unless_present = "bench")]
    pub image: Option<PathBuf>,
    /// `unique` (default), `simple`, or a glove JSON file.
    #[arg(long, default_value = "unique")]
    pub glove: String,
    /// Detector thresholds as JSON (any subset of its fields).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Also write the frame with the detections drawn.
    #[arg(long)]
    pub overlay: Option<PathBuf>,
    /// Largest accepted frame side, pixels.
    #[arg(long, default_value_t = 4096)]
    pub max_side: u32,
    /// Measure recall, wrong labels and speed on rendered 640×480 frames.
    #[arg(long)]
    pub bench: bool,
    /// Frames rendered for --bench.
    #[arg(long, default_value_t = 200)]
    pub frames: usize,
    /// Seed of the rendered frames for --bench.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Largest sensor noise for --bench, in 1/255 units (each frame draws up to it).
    #[arg(long, default_value_t = 4.0)]
    pub noise: f64,
    /// Largest blur for --bench (Gaussian σ, pixels): 0.5 is a sharp
    /// camera's lens and demosaicing.
    #[arg(long, default_value_t = 0.5)]
    pub blur: f64,
    /// Render settings for --bench as JSON (any subset: `light`, `ambient`,
    /// `specular`, `gain`, `colour_cast`, `sleeve`, ...), over each frame's
    /// own noise, blur and gain.
    #[arg(long, requires = "bench")]
    pub render_config: Option<PathBuf>,
    /// Timing repetitions over all frames for --bench (the fastest counts).
    #[arg(long, default_value_t = 5)]
    pub repeat: usize,
}

/// Reads `unique`, `simple` or a glove file.
pub fn load_glove(spec: &str) -> Result<Glove, CliError> {
    match spec {
        "unique" => Ok(Glove::unique()),
        "simple" => Ok(Glove::simple()),
        path => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| CliError::Other(format!("{path}: {e}")))?;
            Glove::from_json(&text).map_err(|e| CliError::Input(format!("{path}: {e}")))
        }
    }
}

fn load_config(path: Option<&Path>) -> Result<DetectorConfig, CliError> {
    let Some(path) = path else {
        return Ok(DetectorConfig::default());
    };
    let text = std::fs::read_to_string(path)
        .map_err(|e| CliError::Other(format!("{}: {e}", path.display())))?;
    let config: DetectorConfig = glovetrack_core::sequence::parse_json(&text)
        .map_err(|e| CliError::Input(format!("{}: {e}", path.display())))?;
    config
        .validate()
        .map_err(|e| CliError::Input(format!("{}: {e}", path.display())))?;
    Ok(config)
}

fn frame_error(path: &Path, e: frames::FrameError) -> CliError {
    match e {
        frames::FrameError::Io { .. } => CliError::Other(e.to_string()),
        e => CliError::Input(format!("{}: {e}", path.display())),
    }
}

#[derive(Serialize)]
struct Detections<'a> {
    width: u32,
    height: u32,
    candidates: &'a [Candidate],
}

pub fn run(args: DetectArgs) -> Result<(), CliError> {
    let glove = load_glove(&args.glove)?;
    let config = load_config(args.config.as_deref())?;
    if args.bench {
        return bench(&args, &glove, &config);
    }
    let path = args
        .image
        .as_deref()
        .ok_or_else(|| CliError::Input("IMAGE is required".into()))?;
    let limit = SizeLimit {
        max_width: args.max_side,
        max_height: args.max_side,
    };
    let frame = frames::read(path, limit).map_err(|e| frame_error(path, e))?;
    let mut detector = Detector::new(&glove, config).map_err(|e| CliError::Input(e.to_string()))?;
    let candidates = detector.detect(&frame.view()).to_vec();
    let out = Detections {
        width: frame.width,
        height: frame.height,
        candidates: &candidates,
    };
    say!(
        "{}",
        serde_json::to_string_pretty(&out).map_err(|e| CliError::Other(e.to_string()))?
    )?;
    if let Some(overlay) = &args.overlay {
        let mut image = RgbImage {
            width: frame.width,
            height: frame.height,
            data: to_rgb(&frame),
        };
        draw_overlay(&mut image, &candidates);
        frames::write_png(overlay, &image).map_err(|e| frame_error(overlay, e))?;
    }
    Ok(())
}

fn to_rgb(frame: &frames::Frame) -> Vec<u8> {
    let c = frame.format.channels();
    frame
        .data
        .chunks_exact(c)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect()
}

/// A white cross with a black outline at each candidate and a circle of its
/// size, green when the score is high, red when low.
pub fn draw_overlay(image: &mut RgbImage, candidates: &[Candidate]) {
    for c in candidates {
        let (x, y) = (c.marker.x.round() as i64, c.marker.y.round() as i64);
        let r = (c.area as f64).sqrt().max(4.0);
        let score = c.marker.score.unwrap_or(1.0);
        let ring = [(255.0 * (1.0 - score)) as u8, (255.0 * score) as u8, 0];
        for k in 0..64 {
            let a = std::f64::consts::TAU * k as f64 / 64.0;
            image.put(
                x + (r * a.cos()).round() as i64,
                y + (r * a.sin()).round() as i64,
                ring,
            );
        }
        for d in -4i64..=4 {
            for (o, colour) in [(1, [0, 0, 0]), (-1, [0, 0, 0]), (0, [255, 255, 255])] {
                image.put(x + d, y + o, colour);
                image.put(x + o, y + d, colour);
            }
        }
    }
}

#[derive(Serialize, Default)]
struct BenchReport {
    glove: String,
    frames: usize,
    width: u32,
    height: u32,
    max_noise_255: f64,
    max_blur_px: f64,
    score: DetectionScore,
    recall: f64,
    wrong_per_frame: f64,
    /// Milliseconds per frame, fastest of the repetitions.
    memory_floor_ms: f64,
    classify_and_label_ms: f64,
    ring_decoding_ms: f64,
    detection_ms: f64,
    detection_over_floor: f64,
    classify_lookup_ms: f64,
    classify_direct_ms: f64,
    classify_cube_ms: f64,
    png_decode_ms: f64,
    jpeg_decode_ms: f64,
    render_ms: f64,
}

fn per_frame_ms(d: Duration, frames: usize) -> f64 {
    d.as_secs_f64() * 1e3 / frames.max(1) as f64
}

/// Fastest of `repeat` runs of `f` over all frames.
fn fastest(repeat: usize, mut f: impl FnMut() -> Duration) -> Duration {
    (0..repeat.max(1)).map(|_| f()).min().unwrap_or_default()
}

fn bench(args: &DetectArgs, glove: &Glove, config: &DetectorConfig) -> Result<(), CliError> {
    let camera = Camera::vga();
    let hand = HandGeometry::default();
    let mut renderer = Renderer::default();
    let overrides = match &args.render_config {
        None => serde_json::Map::new(),
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| CliError::Other(format!("{}: {e}", path.display())))?;
            serde_json::from_str(&text)
                .map_err(|e| CliError::Input(format!("{}: {e}", path.display())))?
        }
    };
    let mut rendered = Vec::with_capacity(args.frames);
    eprintln!("rendering {} frames...", args.frames);
    let render_start = Instant::now();
    for i in 0..args.frames {
        let mut scene = random_scene(
            &hand,
            &camera,
            args.seed,
            i as u64,
            args.noise / 255.0,
            args.blur,
        );
        if !overrides.is_empty() {
            let mut config =
                serde_json::to_value(&scene.config).map_err(|e| CliError::Other(e.to_string()))?;
            if let Some(fields) = config.as_object_mut() {
                fields.extend(overrides.clone());
            }
            scene.config = serde_json::from_value(config).map_err(|e| {
                let path = args
                    .render_config
                    .as_deref()
                    .unwrap_or(std::path::Path::new(""));
                CliError::Input(format!("{}: {e}", path.display()))
            })?;
        }
        let frame = scene
            .render(&mut renderer, &camera, &hand, glove)
            .map_err(|e| CliError::Input(e.to_string()))?;
        rendered.push(frame);
    }
    let render_time = render_start.elapsed();
    let mut detector =
        Detector::new(glove, config.clone()).map_err(|e| CliError::Input(e.to_string()))?;
    let mut score = DetectionScore::default();
    for frame in &rendered {
        let found = detector.detect(&frame.image.view());
        score.add(&score_frame(found, &frame.markers, 20));
    }
    let n = rendered.len();
    let floor = fastest(args.repeat, || {
        let t = Instant::now();
        for f in &rendered {
            black_box(f.image.data.iter().map(|&b| b as u64).sum::<u64>());
        }
        t.elapsed()
    });
    let (mut label, mut decode) = (Duration::MAX, Duration::MAX);
    for _ in 0..args.repeat.max(1) {
        let (mut l, mut d) = (Duration::ZERO, Duration::ZERO);
        for f in &rendered {
            let view = f.image.view();
            let t = Instant::now();
            detector.label(&view);
            let t1 = Instant::now();
            black_box(
                detector
                    .decode(view.width() as usize, view.height() as usize)
                    .len(),
            );
            d += t1.elapsed();
            l += t1 - t;
        }
        label = label.min(l);
        decode = decode.min(d);
    }
    let classifier = detector.classifier().clone();
    let mut classes = vec![0u8; (camera.width * camera.height) as usize];
    let mut classify_all = |mode: u8| {
        fastest(args.repeat, || {
            let t = Instant::now();
            for f in &rendered {
                for (px, out) in f.image.data.chunks_exact(3).zip(classes.iter_mut()) {
                    *out = match mode {
                        0 => classifier.classify(px[0], px[1], px[2]),
                        1 => classifier.classify_direct(px[0], px[1], px[2]),
                        _ => classifier.classify_cube(px[0], px[1], px[2]),
                    };
                }
                black_box(&classes);
            }
            t.elapsed()
        })
    };
    let lookup = classify_all(0);
    let direct = classify_all(1);
    let cube = classify_all(2);
    let sample = &rendered[..n.min(20)];
    let pngs: Vec<Vec<u8>> = sample
        .iter()
        .map(|f| frames::encode_png(&f.image))
        .collect::<Result<_, _>>()
        .map_err(|e| CliError::Other(e.to_string()))?;
    let jpegs: Vec<Vec<u8>> = sample
        .iter()
        .map(|f| encode_jpeg(&f.image))
        .collect::<Result<_, _>>()?;
    let decode_all = |files: &[Vec<u8>]| -> Result<Duration, CliError> {
        let t = Instant::now();
        for bytes in files {
            black_box(
                frames::decode(bytes, SizeLimit::default())
                    .map_err(|e| CliError::Other(e.to_string()))?,
            );
        }
        Ok(t.elapsed())
    };
    let png_time = decode_all(&pngs)?;
    let jpeg_time = decode_all(&jpegs)?;
    let detection = label + decode;
    let report = BenchReport {
        glove: glove.name.clone(),
        frames: n,
        width: camera.width,
        height: camera.height,
        max_noise_255: args.noise,
        max_blur_px: args.blur,
        score,
        recall: score.recall(),
        wrong_per_frame: score.wrong_per_frame(),
        memory_floor_ms: per_frame_ms(floor, n),
        classify_and_label_ms: per_frame_ms(label, n),
        ring_decoding_ms: per_frame_ms(decode, n),
        detection_ms: per_frame_ms(detection, n),
        detection_over_floor: detection.as_secs_f64() / floor.as_secs_f64().max(1e-12),
        classify_lookup_ms: per_frame_ms(lookup, n),
        classify_direct_ms: per_frame_ms(direct, n),
        classify_cube_ms: per_frame_ms(cube, n),
        png_decode_ms: per_frame_ms(png_time, sample.len()),
        jpeg_decode_ms: per_frame_ms(jpeg_time, sample.len()),
        render_ms: per_frame_ms(render_time, n),
    };
    say!(
        "{}",
        serde_json::to_string_pretty(&report).map_err(|e| CliError::Other(e.to_string()))?
    )?;
    Ok(())
}

fn encode_jpeg(image: &RgbImage) -> Result<Vec<u8>, CliError> {
    let mut out = std::io::Cursor::new(Vec::new());
    image::write_buffer_with_format(
        &mut out,
        &image.data,
        image.width,
        image.height,
        image::ExtendedColorType::Rgb8,
        image::ImageFormat::Jpeg,
    )
    .map_err(|e| CliError::Other(e.to_string()))?;
    Ok(out.into_inner())
}
