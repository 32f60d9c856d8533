//! The server's Prometheus metrics, kept with `prometheus-client` and written in the text
//! exposition format 0.0.4 (label values escaped by the crate): request counts by route and
//! status, request durations by route and the duration of each pipeline stage as histograms,
//! in-flight requests, rejections, time-outs, the loaded and broken models, reloads, and the
//! memory the process holds: its resident set, and what the allocator has allocated, in use,
//! resident and retained (read when /metrics is scraped), so an operator sees memory return
//! after a large request.

use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::Histogram;
use prometheus_client::registry::Registry;

/// Histogram bucket upper bounds, seconds: 0.25 ms .. 60 s.
const BUCKETS: [f64; 16] = [
    0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 10.0, 30.0,
    60.0,
];

fn histogram() -> Histogram {
    Histogram::new(BUCKETS)
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct RouteStatus {
    route: String,
    status: u16,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct Route {
    route: String,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct Stage {
    stage: String,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct Held {
    kind: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct Outcome {
    result: String,
}

type Histograms<L> = Family<L, Histogram, fn() -> Histogram>;

/// The server's metrics. The handles are shared with the registry that renders them, so an
/// update is one atomic operation (a read lock and an atomic for a labelled series).
pub struct Metrics {
    registry: Registry,
    requests: Family<RouteStatus, Counter>,
    durations: Histograms<Route>,
    stages: Histograms<Stage>,
    reloads: Family<Outcome, Counter>,
    /// Parameterizations admitted and not yet answered.
    pub in_flight: Gauge,
    /// Requests refused with 503 because the queue was full.
    pub rejected: Counter,
    /// Requests answered 504 after the time limit.
    pub timeouts: Counter,
    /// Answers made and not yet written to their client whole, and the bytes they hold.
    pub unsent_answers: Gauge,
    pub unsent_answer_bytes: Gauge,
    /// Connections refused because their client held `--max-connections-per-client`.
    pub refused_connections: Counter,
    /// Connections dropped because their client read nothing for `--write-timeout`.
    pub write_timeouts: Counter,
    /// Models loaded and serving.
    pub models_loaded: Gauge,
    /// Checkpoint directories that failed to load at the last reload.
    pub models_broken: Gauge,
    /// The process's resident set and the allocator's figures, set at each render.
    resident: Gauge,
    allocator: Family<Held, Gauge>,
}

impl Default for Metrics {
    fn default() -> Metrics {
        let mut registry = Registry::default();
        let requests = Family::<RouteStatus, Counter>::default();
        let durations = Histograms::<Route>::new_with_constructor(histogram as fn() -> Histogram);
        let stages = Histograms::<Stage>::new_with_constructor(histogram as fn() -> Histogram);
        let reloads = Family::<Outcome, Counter>::default();
        let (in_flight, rejected, timeouts) =
            (Gauge::default(), Counter::default(), Counter::default());
        let (models_loaded, models_broken) = (Gauge::default(), Gauge::default());
        let (unsent_answers, unsent_answer_bytes) = (Gauge::default(), Gauge::default());
        let (refused_connections, write_timeouts) = (Counter::default(), Counter::default());
        registry.register(
            "pargcn_unsent_answers",
            "Answers made and not yet written whole to their client.",
            unsent_answers.clone(),
        );
        registry.register(
            "pargcn_unsent_answer_bytes",
            "Bytes held by answers not yet written whole to their client.",
            unsent_answer_bytes.clone(),
        );
        registry.register(
            "pargcn_refused_connections",
            "Connections refused because their client held --max-connections-per-client.",
            refused_connections.clone(),
        );
        registry.register(
            "pargcn_write_timeouts",
            "Connections dropped because their client read nothing for --write-timeout.",
            write_timeouts.clone(),
        );
        let (resident, allocator) = (Gauge::default(), Family::<Held, Gauge>::default());
        // Counters are registered without `_total`: the encoder appends it.
        registry.register(
            "pargcn_http_requests",
            "Requests answered, by route and status.",
            requests.clone(),
        );
        registry.register(
            "pargcn_http_request_duration_seconds",
            "Request duration, by route.",
            durations.clone(),
        );
        registry.register(
            "pargcn_stage_duration_seconds",
            "Pipeline stage duration of successful parameterizations.",
            stages.clone(),
        );
        registry.register(
            "pargcn_in_flight_requests",
            "Parameterizations admitted and not yet answered.",
            in_flight.clone(),
        );
        registry.register(
            "pargcn_rejected_requests",
            "Requests refused with 503 because the queue was full.",
            rejected.clone(),
        );
        registry.register(
            "pargcn_timed_out_requests",
            "Requests answered 504 after the time limit.",
            timeouts.clone(),
        );
        registry.register(
            "pargcn_models_loaded",
            "Models loaded and serving.",
            models_loaded.clone(),
        );
        registry.register(
            "pargcn_models_broken",
            "Checkpoint directories that failed to load at the last reload.",
            models_broken.clone(),
        );
        registry.register(
            "pargcn_model_reloads",
            "Registry reloads, by result.",
            reloads.clone(),
        );
        registry.register(
            "pargcn_process_resident_bytes",
            "Resident set size of the server process.",
            resident.clone(),
        );
        registry.register(
            "pargcn_allocator_bytes",
            "What the global allocator holds: allocated (by the program), active (its pages in use), resident (in memory, freed pages not yet returned included), retained (mapped, not resident).",
            allocator.clone(),
        );
        Metrics {
            registry,
            requests,
            durations,
            stages,
            reloads,
            in_flight,
            rejected,
            timeouts,
            unsent_answers,
            unsent_answer_bytes,
            refused_connections,
            write_timeouts,
            models_loaded,
            models_broken,
            resident,
            allocator,
        }
    }
}

impl Metrics {
    /// One finished request.
    pub fn request(&self, route: &str, status: u16, seconds: f64) {
        let route = route.to_string();
        self.requests
            .get_or_create(&RouteStatus {
                route: route.clone(),
                status,
            })
            .inc();
        self.durations
            .get_or_create(&Route { route })
            .observe(seconds);
    }

    /// One pipeline stage's duration.
    pub fn stage(&self, stage: &str, seconds: f64) {
        self.stages
            .get_or_create(&Stage {
                stage: stage.to_string(),
            })
            .observe(seconds);
    }

    /// One registry reload: `ok` when every checkpoint directory loaded.
    pub fn reload(&self, ok: bool) {
        let result = if ok { "ok" } else { "broken" };
        self.reloads
            .get_or_create(&Outcome {
                result: result.to_string(),
            })
            .inc();
    }

    /// The exposition text (Prometheus text format 0.0.4).
    pub fn render(&self) -> String {
        if let Some(bytes) = resident_bytes() {
            self.resident.set(bytes);
        }
        #[cfg(feature = "allocator")]
        if let Some(held) = crate::allocator::held() {
            for (kind, bytes) in [
                ("allocated", held.allocated),
                ("active", held.active),
                ("resident", held.resident),
                ("retained", held.retained),
            ] {
                self.allocator
                    .get_or_create(&Held { kind })
                    .set(i64::try_from(bytes).unwrap_or(i64::MAX));
            }
        }
        let mut out = String::new();
        // Writing into a String cannot fail.
        let _ = prometheus_client::encoding::prometheus_text::encode(&mut out, &self.registry);
        out
    }
}

/// The resident set, VmRSS of /proc/self/status (Linux; elsewhere `None`, and the gauge
/// stays 0).
fn resident_bytes() -> Option<i64> {
    proc_status_kib("self", "VmRSS").map(|kib| kib as i64 * 1024)
}

/// A KiB field (`VmRSS`, `VmHWM`, ...) of /proc/`process`/status, `process` a pid or "self";
/// `None` where there is no such file (not Linux) or field.
pub(crate) fn proc_status_kib(process: &str, field: &str) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{process}/status")).ok()?;
    let line = status.lines().find(|l| {
        l.strip_prefix(field)
            .is_some_and(|rest| rest.starts_with(':'))
    })?;
    line.split_whitespace().nth(1)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::Metrics;

    #[test]
    fn series_are_named_counted_and_escaped() {
        let m = Metrics::default();
        m.request("/v1/parameterize", 200, 0.003);
        m.request("/v1/parameterize", 200, 0.2);
        m.request("/odd\"route\\", 404, 0.001);
        m.stage("weights", 0.002);
        m.rejected.inc();
        m.in_flight.inc();
        m.reload(true);
        let text = m.render();
        assert!(
            text.contains(
                "pargcn_http_requests_total{route=\"/v1/parameterize\",status=\"200\"} 2"
            ),
            "{text}"
        );
        assert!(text.contains(r#"route="/odd\"route\\""#), "{text}");
        assert!(text.contains(
            "pargcn_http_request_duration_seconds_bucket{route=\"/v1/parameterize\",le=\"0.005\"} 1"
        ));
        assert!(text.contains("pargcn_stage_duration_seconds_count{stage=\"weights\"} 1"));
        assert!(text.contains("pargcn_rejected_requests_total 1"));
        assert!(text.contains("pargcn_in_flight_requests 1"));
        assert!(text.contains("pargcn_model_reloads_total{result=\"ok\"} 1"));
        assert!(text.contains("# TYPE pargcn_stage_duration_seconds histogram"));
    }
}
