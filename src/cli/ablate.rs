//! `glovetrack ablate SEQUENCE...`: what each switchable mechanism of the
//! tracker is worth on sequences with truth — each switched off in turn
//! (or, for the frame budget, on), tracked live and scored.

use std::path::PathBuf;

use glovetrack_core::TrackerConfig;
use glovetrack_core::eval::{EvalReport, Evaluation};
use serde_json::{Value, json};

use super::CliError;

#[derive(clap::Args, Debug)]
pub struct AblateArgs {
    /// Sequence files with `truth` on every frame (tune on some, report others).
    #[arg(required = true)]
    pub sequences: Vec<PathBuf>,
    /// Tracker tuning as JSON, the base every row changes one thing of.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print the rows as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Each mechanism, and the tuning change that switches it.
fn mechanisms() -> [(&'static str, Value); 12] {
    [
        ("everything as configured", json!({})),
        (
            "tentative fits of ambiguous markers off",
            json!({"correspondence": {"max_tentative_fits": 0}}),
        ),
        (
            "outlier rejection off",
            json!({"correspondence": {"outlier_mm": 1e9}}),
        ),
        (
            "curls tried for hidden fingers off",
            json!({"correspondence": {"hidden_weight": 0.0}}),
        ),
        (
            "hidden-curl pull in the fit off",
            json!({"fit": {"stabilisers": {"hidden_curl": 0.0}}}),
        ),
        (
            "ring-size depth check off",
            json!({"status": {"ring_size_tolerance": 0.0}}),
        ),
        (
            "search back-off off",
            json!({"status": {"max_search_wait": 0}}),
        ),
        (
            "depth-jump veto without palm points off",
            json!({"status": {"unanchored_depth_jump": 0.0}}),
        ),
        (
            "adaptive marker sigma off",
            json!({"status": {"adaptive_sigma": null}}),
        ),
        (
            "velocity damping after uncertain frames off",
            json!({"prediction": {"uncertain_velocity_keep": 1.0}}),
        ),
        (
            "proportion learning off",
            json!({"proportions": {"learn": false}}),
        ),
        (
            "frame budget of 150 iterations on",
            json!({"budget": {"iterations_per_frame": 150}}),
        ),
    ]
}

/// Overwrites `base` with every field `change` sets, recursing into
/// objects (JSON merge patch, RFC 7396, without deletion: a `null` is set).
/// A dozen lines: not worth a dependency.
fn merge(base: &mut Value, change: &Value) {
    match (base, change) {
        (Value::Object(b), Value::Object(c)) => {
            for (k, v) in c {
                merge(b.entry(k.clone()).or_insert(Value::Null), v);
            }
        }
        (b, c) => *b = c.clone(),
    }
}

pub fn run(args: AblateArgs) -> Result<(), CliError> {
    let base = crate::io::read_tracker_config(args.config.as_deref())?;
    let base = serde_json::to_value(&base).map_err(|e| CliError::Other(e.to_string()))?;
    let mut inputs = Vec::new();
    for path in &args.sequences {
        let (seq, hand) = crate::io::read_sequence(path)?;
        if let Some(i) = seq.frames.iter().position(|f| f.truth.is_none()) {
            return Err(CliError::Input(format!(
                "{}: frame {i} has no truth",
                path.display()
            )));
        }
        let frames = crate::io::frame_sources(&seq, path)?;
        inputs.push((seq, hand, frames));
    }
    let mut rows: Vec<(&str, EvalReport)> = Vec::new();
    for (name, change) in mechanisms() {
        let mut value = base.clone();
        merge(&mut value, &change);
        let config: TrackerConfig =
            serde_json::from_value(value).map_err(|e| CliError::Other(e.to_string()))?;
        let mut total = Evaluation::default();
        for (seq, hand, frames) in &inputs {
            let descriptors = super::track::track_all(
                seq,
                frames,
                hand.clone(),
                config.clone(),
                super::track::smoothing(true, false),
            )?
            .0;
            for (d, f) in descriptors.iter().zip(&seq.frames) {
                if let Some(truth) = &f.truth {
                    total.add(d, truth);
                }
            }
        }
        rows.push((name, total.report()));
    }
    let reference = rows[0].1.mpjpe_mm;
    if args.json {
        let out: Vec<Value> = rows
            .iter()
            .map(|(name, r)| json!({"mechanism": name, "report": r}))
            .collect();
        say!(
            "{}",
            serde_json::to_string_pretty(&out).map_err(|e| CliError::Other(e.to_string()))?
        )?;
        return Ok(());
    }
    say!(
        "{:<46} {:>8} {:>8} {:>10} {:>8} {:>8} {:>10}",
        "live, over all sequences",
        "MPJPE",
        "change",
        "it/frame",
        "it p99",
        "it max",
        "uncertain"
    )?;
    for (name, r) in &rows {
        say!(
            "{:<46} {:>8.2} {:>+8.2} {:>10.1} {:>8} {:>8} {:>9.1}%",
            name,
            r.mpjpe_mm,
            r.mpjpe_mm - reference,
            r.iterations_per_frame,
            r.iterations_p99,
            r.iterations_max,
            100.0 * r.uncertain_share
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_mechanism_switch_names_a_field_the_tuning_has() {
        let base = serde_json::to_value(TrackerConfig::default()).unwrap();
        for (name, change) in mechanisms() {
            let mut value = base.clone();
            merge(&mut value, &change);
            // The tuning refuses a misspelt field; the round trip shows
            // that every value set took.
            let config: TrackerConfig =
                serde_json::from_value(value.clone()).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(serde_json::to_value(config).unwrap(), value, "{name}");
        }
    }
}
