//! Logs (tracing, text or JSON lines) and the Prometheus recorder.

use std::sync::OnceLock;

use metrics_exporter_prometheus::{Matcher, PrometheusBuilder, PrometheusHandle};
use tracing_subscriber::EnvFilter;

/// Starts logging to stderr; `RUST_LOG` filters (default `info`).
pub fn init_logging(json: bool) {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let _ = if json {
        builder.json().try_init()
    } else {
        builder.try_init()
    };
}

/// Latency buckets, seconds: 0.1 ms to 1 s.
const LATENCY_BUCKETS: &[f64] = &[
    0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 1.0,
];

/// The process-wide Prometheus recorder (the `metrics` macros have one
/// global recorder, so every app in the process shares it).
pub fn metrics_handle() -> PrometheusHandle {
    static HANDLE: OnceLock<PrometheusHandle> = OnceLock::new();
    HANDLE
        .get_or_init(|| {
            let builder = PrometheusBuilder::new()
                .set_buckets_for_metric(Matcher::Suffix("_seconds".into()), LATENCY_BUCKETS)
                .unwrap_or_else(|_| PrometheusBuilder::new());
            let recorder = builder.build_recorder();
            let handle = recorder.handle();
            if metrics::set_global_recorder(recorder).is_err() {
                tracing::warn!("another metrics recorder is installed; /metrics will be empty");
            }
            describe();
            handle
        })
        .clone()
}

fn describe() {
    use metrics::{Unit, describe_counter, describe_gauge, describe_histogram};
    describe_counter!(
        "glovetrack_frames_total",
        "Frames by source (rest, stream, job) and outcome (fitted, dropped, failed)"
    );
    describe_histogram!(
        "glovetrack_fit_seconds",
        Unit::Seconds,
        "Time to fit one frame"
    );
    describe_histogram!(
        "glovetrack_detect_seconds",
        Unit::Seconds,
        "Time to detect markers in one image"
    );
    describe_gauge!(
        "glovetrack_queue_depth",
        "Frames and job steps waiting for a fitting thread"
    );
    describe_gauge!("glovetrack_sessions", "Live sessions");
    describe_gauge!("glovetrack_stream_connections", "Open WebSocket streams");
    describe_gauge!("glovetrack_jobs", "Jobs held (queued, running or finished)");
    describe_counter!("glovetrack_jobs_total", "Finished jobs by outcome");
    describe_counter!("glovetrack_errors_total", "Error answers by kind");
    describe_gauge!(
        "glovetrack_store_reachable",
        "1 while the shared store answers, 0 while it does not (with --store)"
    );
    describe_counter!(
        "glovetrack_store_errors_total",
        "Calls to the shared store that failed"
    );
    describe_histogram!(
        "glovetrack_snapshot_encode_seconds",
        Unit::Seconds,
        "Time to encode one session snapshot (on the fitting thread)"
    );
    describe_histogram!(
        "glovetrack_snapshot_write_seconds",
        Unit::Seconds,
        "Time to write one session snapshot to the store"
    );
    describe_counter!(
        "glovetrack_snapshot_bytes_total",
        Unit::Bytes,
        "Bytes of session snapshots written"
    );
    describe_counter!(
        "glovetrack_sessions_taken_over_total",
        "Sessions this replica carried on from another's snapshot"
    );
    describe_counter!(
        "glovetrack_jobs_requeued_total",
        "Jobs queued again because their worker stopped"
    );
}
