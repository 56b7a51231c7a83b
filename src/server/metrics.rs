//! The server's counters, and their Prometheus text format (version 0.0.4) that
//! `GET /metrics` (`metrics_page.rs`) answers with.
//!
//! Plain atomics, no registry crate: the handful of series below is all the server has, and
//! the text format is a few lines to write.

use std::fmt::Write as _;
use std::sync::atomic::{AtomicU64, Ordering};

/// Upper bounds of the step-time histogram buckets, milliseconds.
pub const STEP_MS_BUCKETS: [f64; 12] = [
    1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0, 5000.0,
];

/// The server's counters, shared by the runners and the streams.
#[derive(Default)]
pub struct Metrics {
    /// Steps taken by all sessions, ever.
    pub steps: AtomicU64,
    /// Step-time histogram: cumulative counts per bucket of [`STEP_MS_BUCKETS`].
    step_buckets: [AtomicU64; STEP_MS_BUCKETS.len()],
    /// Sum of step times, microseconds.
    step_micros: AtomicU64,
    /// Binary frames sent to viewers.
    pub frames_sent: AtomicU64,
    /// Published frames a viewer never got because a newer one replaced it first.
    pub frames_skipped: AtomicU64,
    /// Bytes of binary frames sent.
    pub bytes_sent: AtomicU64,
    /// Steps undone part-way to serve a command at once (each taken again afterwards).
    pub steps_undone: AtomicU64,
}

impl Metrics {
    /// Records one step of `ms` milliseconds.
    pub fn observe_step(&self, ms: f64) {
        self.steps.fetch_add(1, Ordering::Relaxed);
        self.step_micros
            .fetch_add((ms * 1e3).max(0.0) as u64, Ordering::Relaxed);
        for (bucket, bound) in self.step_buckets.iter().zip(STEP_MS_BUCKETS) {
            if ms <= bound {
                bucket.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Records a frame sent to a viewer, `skipped` newer-than-seen frames after the last one.
    pub fn observe_frame(&self, bytes: usize, skipped: u64) {
        self.frames_sent.fetch_add(1, Ordering::Relaxed);
        self.bytes_sent.fetch_add(bytes as u64, Ordering::Relaxed);
        self.frames_skipped.fetch_add(skipped, Ordering::Relaxed);
    }

    /// The counters in the Prometheus text format, with the gauges of the moment: `sessions`
    /// (live and replays) and `viewers` (streams open).
    pub fn prometheus_text(&self, sessions: u64, viewers: u64) -> String {
        let mut out = String::new();
        let mut series = |name: &str, kind: &str, help: &str, value: u64| {
            let _ = writeln!(
                out,
                "# HELP {name} {help}\n# TYPE {name} {kind}\n{name} {value}"
            );
        };
        series("pbf_sessions", "gauge", "Sessions now.", sessions);
        series("pbf_viewers", "gauge", "Stream viewers now.", viewers);
        series(
            "pbf_steps_total",
            "counter",
            "Steps taken by all sessions.",
            self.steps.load(Ordering::Relaxed),
        );
        series(
            "pbf_steps_undone_total",
            "counter",
            "Steps undone part-way to serve a command at once, then taken again.",
            self.steps_undone.load(Ordering::Relaxed),
        );
        series(
            "pbf_frames_sent_total",
            "counter",
            "Binary frames sent to viewers.",
            self.frames_sent.load(Ordering::Relaxed),
        );
        series(
            "pbf_frames_skipped_total",
            "counter",
            "Published frames a slow viewer skipped.",
            self.frames_skipped.load(Ordering::Relaxed),
        );
        series(
            "pbf_bytes_sent_total",
            "counter",
            "Bytes of binary frames sent.",
            self.bytes_sent.load(Ordering::Relaxed),
        );
        let _ = writeln!(
            out,
            "# HELP pbf_step_seconds Wall time of one step.\n# TYPE pbf_step_seconds histogram"
        );
        for (bucket, bound) in self.step_buckets.iter().zip(STEP_MS_BUCKETS) {
            let _ = writeln!(
                out,
                "pbf_step_seconds_bucket{{le=\"{}\"}} {}",
                bound / 1e3,
                bucket.load(Ordering::Relaxed)
            );
        }
        let count = self.steps.load(Ordering::Relaxed);
        let _ = writeln!(out, "pbf_step_seconds_bucket{{le=\"+Inf\"}} {count}");
        let _ = writeln!(
            out,
            "pbf_step_seconds_sum {}",
            self.step_micros.load(Ordering::Relaxed) as f64 / 1e6
        );
        let _ = writeln!(out, "pbf_step_seconds_count {count}");
        out
    }
}
