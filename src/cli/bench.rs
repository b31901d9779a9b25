//! `glovetrack bench`: speed of the fit alone and of `track` end to end,
//! on synthetic sequences generated in the same run, with an I/O-only
//! baseline measured alongside so the figures read as ratios too.

use std::hint::black_box;
use std::io::Write;
use std::time::Instant;

use glovetrack_core::detect::Glove;
use glovetrack_core::eval::percentile;
use glovetrack_core::fit::{ALL_ACTIVE, FitConfig, Fitter, Problem, Targets};
use glovetrack_core::model::MarkerModel;
use glovetrack_core::synth::{self, SynthConfig};
use glovetrack_core::track::{Motion, Smoothing, track_recording};
use glovetrack_core::{Descriptor, Sequence, Tracker, TrackerConfig};
use nalgebra::Vector2;

use super::CliError;
use super::synth::SynthArgs;

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Frames per sequence.
    #[arg(long, default_value_t = 3000)]
    pub frames: usize,
    /// Repetitions of each measurement (the best is reported).
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    /// Print the results as JSON.
    #[arg(long)]
    pub json: bool,
}

/// One measured case.
#[derive(serde::Serialize)]
struct Case {
    name: &'static str,
    frames: usize,
    /// Best of the repetitions, microseconds per frame.
    fit_us: f64,
    fit_iterations: f64,
    track_us: f64,
    track_iterations: f64,
    /// Median, 99th percentile and largest cost of one frame of `track_us`.
    track_p50_us: f64,
    track_p99_us: f64,
    track_max_us: f64,
    /// The same for a live session's tracker (within the service's frame budget).
    live_us: f64,
    live_p99_us: f64,
    live_max_us: f64,
    /// Parse + track + write, microseconds per frame.
    end_to_end_us: f64,
    /// Parse + write only (the same descriptors), microseconds per frame.
    io_baseline_us: f64,
}

pub fn run(args: BenchArgs) -> Result<(), CliError> {
    let cases: [(&'static str, &str); 4] = [
        ("exact, occlusion", "--occlusion"),
        // The same frames with markers that name only their finger.
        (
            "simple glove, exact, occlusion",
            "--occlusion --glove simple",
        ),
        (
            "noise 2 px, spurious, fast",
            "--noise 2 --spurious 0.5 --motion fast",
        ),
        (
            "exact, occlusion, 1280x720, left",
            "--occlusion --camera hd720 --hand left",
        ),
    ];
    let mut results = Vec::new();
    for (name, flags) in cases {
        let config = case_config(flags, args.frames)?;
        let seq = synth::generate(&config).map_err(|e| CliError::Input(e.to_string()))?;
        results.push(measure(name, &seq, args.repeat.max(1))?);
    }
    let peak = peak_memory_kib();
    if args.json {
        let report = serde_json::json!({"cases": results, "peak_memory_kib": peak, "threads": 1});
        say!(
            "{}",
            serde_json::to_string_pretty(&report).map_err(|e| CliError::Other(e.to_string()))?
        )?;
        return Ok(());
    }
    say!(
        "{:<36} {:>9} {:>8} {:>9} {:>8} {:>11} {:>10} {:>7}",
        "case (one core)",
        "fit µs",
        "fit it",
        "track µs",
        "trk it",
        "end2end µs",
        "io-only µs",
        "ratio"
    )?;
    for r in &results {
        say!(
            "{:<36} {:>9.1} {:>8.1} {:>9.1} {:>8.1} {:>11.1} {:>10.1} {:>7.1}",
            r.name,
            r.fit_us,
            r.fit_iterations,
            r.track_us,
            r.track_iterations,
            r.end_to_end_us,
            r.io_baseline_us,
            r.end_to_end_us / r.io_baseline_us
        )?;
    }
    say!(
        "\n{:<36} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "per-frame track cost, µs",
        "p50",
        "p99",
        "max",
        "live mean",
        "live p99",
        "live max"
    )?;
    for r in &results {
        say!(
            "{:<36} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}",
            r.name,
            r.track_p50_us,
            r.track_p99_us,
            r.track_max_us,
            r.live_us,
            r.live_p99_us,
            r.live_max_us
        )?;
    }
    if let Some(kib) = peak {
        say!("peak memory (whole run): {:.1} MiB", kib as f64 / 1024.0)?;
    }
    Ok(())
}

fn case_config(flags: &str, frames: usize) -> Result<SynthConfig, CliError> {
    use clap::Parser;
    #[derive(clap::Parser)]
    struct Wrapper {
        #[command(flatten)]
        synth: SynthArgs,
    }
    let argv = ["synth", "-o", "-", "--seed", "4242"]
        .into_iter()
        .chain(flags.split_whitespace());
    let parsed = Wrapper::try_parse_from(argv).map_err(|e| CliError::Other(e.to_string()))?;
    let mut config = super::synth::config_of(&parsed.synth)?;
    config.frames = frames;
    Ok(config)
}

fn measure(name: &'static str, seq: &Sequence, repeat: usize) -> Result<Case, CliError> {
    let text = serde_json::to_string(seq).map_err(|e| CliError::Other(e.to_string()))?;
    let frames = seq.frames.len();
    let hand = seq
        .hand
        .geometry()
        .map_err(|e| CliError::Input(e.to_string()))?;
    let markers = Glove::from_spec(&seq.glove)
        .map_err(|e| CliError::Input(e.to_string()))?
        .markers;
    let tracker_for = |camera: &glovetrack_core::Camera, hand| {
        Tracker::new(camera.clone(), hand, TrackerConfig::default()).with_markers(&markers)
    };
    let live_config = crate::server::ServerConfig::default().session_tracker();
    let observations: Vec<_> = seq.frames.iter().map(|f| f.observations()).collect();
    let per_frame = |start: Instant| start.elapsed().as_secs_f64() * 1e6 / frames as f64;
    let best = |a: f64, b: f64| a.min(b);
    let (mut fit_us, mut track_us, mut e2e_us, mut io_us) =
        (f64::MAX, f64::MAX, f64::MAX, f64::MAX);
    let (mut fit_it, mut track_it) = (0.0, 0.0);
    let (mut track_tail, mut live_tail) = (Tail::worst(), Tail::worst());
    for _ in 0..repeat {
        // The fit alone: one Levenberg–Marquardt solve per frame from the
        // previous frame's result, markers taken as labelled.
        let fit_config = FitConfig::default();
        let prediction = TrackerConfig::default().prediction;
        let mut fitter = Fitter::default();
        let mut pose = seq.frames[0]
            .truth
            .as_ref()
            .and_then(|t| t.params)
            .map(|p| p.to_pose())
            .ok_or_else(|| CliError::Other("no truth".into()))?;
        let mut iterations = 0u64;
        let start = Instant::now();
        for obs in &observations {
            let mut targets = Targets::default();
            for o in obs {
                if let glovetrack_core::Label::Joint(j) = o.label {
                    targets.set(j.index(), Vector2::new(o.u, o.v), 1.0);
                }
            }
            let prior = Motion::base_prior(&prediction, pose);
            let problem = Problem {
                hand: &hand,
                markers: &MarkerModel::on_joints(),
                camera: &seq.camera,
                targets: &targets,
                prior: Some(&prior),
                active: &ALL_ACTIVE,
            };
            let fit = fitter.fit(&fit_config, &problem, &pose);
            iterations += u64::from(fit.iterations);
            pose = fit.pose;
        }
        fit_us = best(fit_us, per_frame(start));
        fit_it = iterations as f64 / frames as f64;

        // The tracker on parsed observations, each frame timed.
        let mut tracker = tracker_for(&seq.camera, hand.clone());
        let mut costs = Vec::with_capacity(frames);
        let start = Instant::now();
        let descriptors: Vec<Descriptor> = seq
            .frames
            .iter()
            .zip(&observations)
            .map(|(f, o)| {
                let frame = Instant::now();
                let d = tracker.track(f.t, o);
                costs.push(frame.elapsed().as_secs_f64() * 1e6);
                d
            })
            .collect();
        track_us = best(track_us, per_frame(start));
        track_tail = track_tail.best(Tail::of(&mut costs));
        let mut live = Tracker::new(seq.camera.clone(), hand.clone(), live_config.clone())
            .with_markers(&markers);
        costs.clear();
        for (f, o) in seq.frames.iter().zip(&observations) {
            let frame = Instant::now();
            black_box(live.track(f.t, o));
            costs.push(frame.elapsed().as_secs_f64() * 1e6);
        }
        live_tail = live_tail.best(Tail::of(&mut costs));
        track_it = descriptors
            .iter()
            .map(|d| f64::from(d.quality.iterations))
            .sum::<f64>()
            / frames as f64;

        // End to end as `glovetrack track` does it by default: parse, track,
        // steady the depth, write.
        let start = Instant::now();
        let (parsed, hand2) =
            Sequence::from_json(&text).map_err(|e| CliError::Input(e.to_string()))?;
        let tracker = tracker_for(&parsed.camera, hand2);
        let observed: Vec<_> = parsed
            .frames
            .iter()
            .map(|f| (f.t, f.observations()))
            .collect();
        let mut out = Vec::with_capacity(text.len());
        for d in track_recording(&tracker, &observed, Smoothing::Steadied) {
            serde_json::to_writer(&mut out, &d).map_err(|e| CliError::Other(e.to_string()))?;
            out.write_all(b"\n")?;
        }
        black_box(&out);
        e2e_us = best(e2e_us, per_frame(start));

        // The floor: the same parse and the same writes, no tracking.
        let start = Instant::now();
        let (parsed, _) = Sequence::from_json(&text).map_err(|e| CliError::Input(e.to_string()))?;
        let mut out = Vec::with_capacity(text.len());
        for (f, d) in parsed.frames.iter().zip(&descriptors) {
            black_box(f);
            serde_json::to_writer(&mut out, d).map_err(|e| CliError::Other(e.to_string()))?;
            out.write_all(b"\n")?;
        }
        black_box(&out);
        io_us = best(io_us, per_frame(start));
    }
    Ok(Case {
        name,
        frames,
        fit_us,
        fit_iterations: fit_it,
        track_us,
        track_iterations: track_it,
        track_p50_us: track_tail.p50,
        track_p99_us: track_tail.p99,
        track_max_us: track_tail.max,
        live_us: live_tail.mean,
        live_p99_us: live_tail.p99,
        live_max_us: live_tail.max,
        end_to_end_us: e2e_us,
        io_baseline_us: io_us,
    })
}

/// Per-frame costs of one run, microseconds.
#[derive(Clone, Copy)]
struct Tail {
    mean: f64,
    p50: f64,
    p99: f64,
    max: f64,
}

impl Tail {
    fn worst() -> Tail {
        Tail {
            mean: f64::MAX,
            p50: f64::MAX,
            p99: f64::MAX,
            max: f64::MAX,
        }
    }

    fn of(costs: &mut [f64]) -> Tail {
        costs.sort_by(f64::total_cmp);
        let at = |q| percentile(costs, q).unwrap_or(0.0);
        Tail {
            mean: costs.iter().sum::<f64>() / costs.len().max(1) as f64,
            p50: at(0.5),
            p99: at(0.99),
            max: at(1.0),
        }
    }

    /// Each figure's best over repetitions (noise only ever adds).
    fn best(self, other: Tail) -> Tail {
        Tail {
            mean: self.mean.min(other.mean),
            p50: self.p50.min(other.p50),
            p99: self.p99.min(other.p99),
            max: self.max.min(other.max),
        }
    }
}

/// Peak resident memory of this process (Linux `VmHWM`), KiB.
fn peak_memory_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}
