//! Prometheus metrics in the text exposition format, kept by hand (a handful of series do not
//! need a metrics crate): request counts by route and status, request durations by route and
//! the duration of each pipeline stage as histograms, in-flight requests, rejections, and the
//! number of loaded models.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::Mutex;
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};

/// Histogram bucket upper bounds, seconds: 0.25 ms .. 60 s.
const BUCKETS: [f64; 16] = [
    0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 10.0, 30.0,
    60.0,
];

#[derive(Default, Clone)]
struct Histogram {
    counts: [u64; BUCKETS.len()],
    count: u64,
    sum: f64,
}

impl Histogram {
    fn observe(&mut self, seconds: f64) {
        for (c, &b) in self.counts.iter_mut().zip(&BUCKETS) {
            if seconds <= b {
                *c += 1;
            }
        }
        self.count += 1;
        self.sum += seconds;
    }

    fn write(&self, out: &mut String, name: &str, label: &str, value: &str) {
        for (c, b) in self.counts.iter().zip(&BUCKETS) {
            let _ = writeln!(out, "{name}_bucket{{{label}=\"{value}\",le=\"{b}\"}} {c}");
        }
        let _ = writeln!(
            out,
            "{name}_bucket{{{label}=\"{value}\",le=\"+Inf\"}} {}",
            self.count
        );
        let _ = writeln!(out, "{name}_sum{{{label}=\"{value}\"}} {}", self.sum);
        let _ = writeln!(out, "{name}_count{{{label}=\"{value}\"}} {}", self.count);
    }
}

/// The server's metrics.
#[derive(Default)]
pub struct Metrics {
    requests: Mutex<BTreeMap<(String, u16), u64>>,
    durations: Mutex<BTreeMap<String, Histogram>>,
    stages: Mutex<BTreeMap<String, Histogram>>,
    pub in_flight: AtomicI64,
    pub rejected: AtomicU64,
    pub timeouts: AtomicU64,
    pub models_loaded: AtomicI64,
    pub models_broken: AtomicI64,
    pub reloads_ok: AtomicU64,
    pub reloads_failed: AtomicU64,
}

impl Metrics {
    /// One finished request.
    pub fn request(&self, route: &str, status: u16, seconds: f64) {
        if let Ok(mut r) = self.requests.lock() {
            *r.entry((route.to_string(), status)).or_default() += 1;
        }
        if let Ok(mut d) = self.durations.lock() {
            d.entry(route.to_string()).or_default().observe(seconds);
        }
    }

    /// One pipeline stage's duration.
    pub fn stage(&self, stage: &str, seconds: f64) {
        if let Ok(mut s) = self.stages.lock() {
            s.entry(stage.to_string()).or_default().observe(seconds);
        }
    }

    /// The exposition text.
    pub fn render(&self) -> String {
        let mut out = String::new();
        out.push_str("# HELP pargcn_http_requests_total Requests answered, by route and status.\n");
        out.push_str("# TYPE pargcn_http_requests_total counter\n");
        if let Ok(r) = self.requests.lock() {
            for ((route, status), n) in r.iter() {
                let _ = writeln!(
                    out,
                    "pargcn_http_requests_total{{route=\"{route}\",status=\"{status}\"}} {n}"
                );
            }
        }
        out.push_str("# HELP pargcn_http_request_duration_seconds Request duration, by route.\n");
        out.push_str("# TYPE pargcn_http_request_duration_seconds histogram\n");
        if let Ok(d) = self.durations.lock() {
            for (route, h) in d.iter() {
                h.write(
                    &mut out,
                    "pargcn_http_request_duration_seconds",
                    "route",
                    route,
                );
            }
        }
        out.push_str(
            "# HELP pargcn_stage_duration_seconds Pipeline stage duration of successful parameterizations.\n",
        );
        out.push_str("# TYPE pargcn_stage_duration_seconds histogram\n");
        if let Ok(s) = self.stages.lock() {
            for (stage, h) in s.iter() {
                h.write(&mut out, "pargcn_stage_duration_seconds", "stage", stage);
            }
        }
        let gauges = [
            (
                "pargcn_in_flight_requests",
                "gauge",
                "Parameterizations admitted and not yet answered.",
                self.in_flight.load(Ordering::Relaxed).to_string(),
            ),
            (
                "pargcn_rejected_requests_total",
                "counter",
                "Requests refused with 503 because the queue was full.",
                self.rejected.load(Ordering::Relaxed).to_string(),
            ),
            (
                "pargcn_timed_out_requests_total",
                "counter",
                "Requests answered 504 after the time limit.",
                self.timeouts.load(Ordering::Relaxed).to_string(),
            ),
            (
                "pargcn_models_loaded",
                "gauge",
                "Models loaded and serving.",
                self.models_loaded.load(Ordering::Relaxed).to_string(),
            ),
            (
                "pargcn_models_broken",
                "gauge",
                "Checkpoint directories that failed to load at the last reload.",
                self.models_broken.load(Ordering::Relaxed).to_string(),
            ),
        ];
        for (name, kind, help, value) in gauges {
            let _ = writeln!(
                out,
                "# HELP {name} {help}\n# TYPE {name} {kind}\n{name} {value}"
            );
        }
        out.push_str("# HELP pargcn_model_reloads_total Registry reloads, by result.\n");
        out.push_str("# TYPE pargcn_model_reloads_total counter\n");
        let _ = writeln!(
            out,
            "pargcn_model_reloads_total{{result=\"ok\"}} {}",
            self.reloads_ok.load(Ordering::Relaxed)
        );
        let _ = writeln!(
            out,
            "pargcn_model_reloads_total{{result=\"broken\"}} {}",
            self.reloads_failed.load(Ordering::Relaxed)
        );
        out
    }
}
