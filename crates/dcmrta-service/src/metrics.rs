//! The service's metrics, kept with `prometheus-client` and served at `GET /metrics` in the
//! OpenMetrics text format (which Prometheus scrapes); [`telemetry`](crate::telemetry) counts
//! every request here.
//!
//! Metrics:
//! - `dcmrta_http_requests_total{route, status}` — answered requests by matched route pattern
//!   (`unmatched` for unknown paths) and status code;
//! - `dcmrta_decision_seconds{policy}` — histogram of the time to decide;
//! - `dcmrta_ws_sessions` (open now) and `dcmrta_ws_sessions_opened_total`;
//! - `dcmrta_decision_log_pending`, `_written_total`, `_refused_total`, `_lost_total`,
//!   `_failed_writes_total` — the decision log's buffer depth and counters, read at each scrape;
//! - `dcmrta_db_errors_total` — failed database operations (requests answered 503, failed
//!   health pings and failed decision-log writes).

use prometheus_client::collector::Collector;
use prometheus_client::encoding::{DescriptorEncoder, EncodeLabelSet, EncodeMetric};
use prometheus_client::metrics::counter::{ConstCounter, Counter};
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::{ConstGauge, Gauge};
use prometheus_client::metrics::histogram::Histogram;
use prometheus_client::registry::Registry;
use std::sync::{Mutex, PoisonError};
use std::time::Duration;

/// Upper bounds of the decision-time histogram, seconds.
const BUCKETS: [f64; 12] =
    [25e-6, 50e-6, 100e-6, 250e-6, 500e-6, 1e-3, 2.5e-3, 5e-3, 10e-3, 25e-3, 100e-3, 1.0];

/// The labels of `dcmrta_http_requests_total`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, EncodeLabelSet)]
struct RequestLabels {
    route: &'static str,
    status: u16,
}

/// The label of `dcmrta_decision_seconds`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, EncodeLabelSet)]
struct PolicyLabel {
    policy: String,
}

/// The service's metrics; one set per process, held in the state and shared by every handler.
#[derive(Debug)]
pub struct Metrics {
    requests: Family<RequestLabels, Counter>,
    decisions: Family<PolicyLabel, Histogram>,
    ws_open: Gauge,
    ws_opened: Counter,
    /// Interned route patterns (a dozen, living as long as the process).
    routes: Mutex<Vec<&'static str>>,
}

impl Default for Metrics {
    fn default() -> Self {
        Metrics {
            requests: Family::default(),
            decisions: Family::new_with_constructor(|| Histogram::new(BUCKETS)),
            ws_open: Gauge::default(),
            ws_opened: Counter::default(),
            routes: Mutex::default(),
        }
    }
}

impl Metrics {
    /// Records one decision of `policy` that took `took`.
    pub fn decision(&self, policy: &str, took: Duration) {
        let label = PolicyLabel { policy: policy.to_owned() };
        self.decisions.get_or_create(&label).observe(took.as_secs_f64());
    }

    /// A WebSocket session opened; the guard counts it closed when dropped.
    pub fn ws_session(&self) -> WsGuard<'_> {
        self.ws_open.inc();
        self.ws_opened.inc();
        WsGuard(self)
    }

    /// Interns a route pattern, so the request counter's labels borrow no request.
    pub(crate) fn route(&self, path: &str) -> &'static str {
        let mut routes = self.routes.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(r) = routes.iter().find(|r| **r == path) {
            return r;
        }
        let leaked: &'static str = Box::leak(path.to_owned().into_boxed_str());
        routes.push(leaked);
        leaked
    }

    /// Counts one answered request.
    pub(crate) fn request(&self, route: &'static str, status: u16) {
        self.requests.get_or_create(&RequestLabels { route, status }).inc();
    }

    /// The OpenMetrics exposition, with the decision log's counters `log` and the database's
    /// failed operations `db_errors` as they are now.
    pub fn render(&self, log: &dcmrta_api::LogStats, db_errors: u64) -> String {
        // A registry per scrape: the families are shared handles (cloning one clones an `Arc`),
        // and the scrape-time values come in as a collector. The registry ends each help text
        // with a full stop; the collector's have their own.
        let mut registry = Registry::default();
        registry.register("dcmrta_http_requests", "Answered HTTP requests", self.requests.clone());
        registry.register(
            "dcmrta_decision_seconds",
            "Time to make one decision",
            self.decisions.clone(),
        );
        registry.register("dcmrta_ws_sessions", "Open WebSocket sessions", self.ws_open.clone());
        registry.register(
            "dcmrta_ws_sessions_opened",
            "WebSocket sessions opened",
            self.ws_opened.clone(),
        );
        registry.register_collector(Box::new(Scraped { log: *log, db_errors }));
        let mut out = String::with_capacity(4096);
        // Writing into a String cannot fail.
        let _ = prometheus_client::encoding::text::encode(&mut out, &registry);
        out
    }
}

/// The values read at scrape time: the decision log's and the database's counters.
#[derive(Debug)]
struct Scraped {
    log: dcmrta_api::LogStats,
    db_errors: u64,
}

impl Collector for Scraped {
    fn encode(&self, mut encoder: DescriptorEncoder) -> Result<(), std::fmt::Error> {
        let log = &self.log;
        let pending = ConstGauge::new(i64::try_from(log.pending).unwrap_or(i64::MAX));
        pending.encode(encoder.encode_descriptor(
            "dcmrta_decision_log_pending",
            "Decisions in the log buffer, not yet written.",
            None,
            pending.metric_type(),
        )?)?;
        let counters = [
            ("dcmrta_decision_log_written", "Decisions written to the database.", log.written),
            (
                "dcmrta_decision_log_refused",
                "Decisions refused with 503 because the log could not take them in time.",
                log.refused,
            ),
            (
                "dcmrta_decision_log_lost",
                "Decisions given up at shutdown with the database unavailable.",
                log.lost,
            ),
            (
                "dcmrta_decision_log_failed_writes",
                "Failed decision-log insert attempts (each retried).",
                log.failed_attempts,
            ),
            (
                "dcmrta_db_errors",
                "Failed database operations.",
                self.db_errors + log.failed_attempts,
            ),
        ];
        for (name, help, value) in counters {
            let counter = ConstCounter::new(value);
            counter.encode(encoder.encode_descriptor(
                name,
                help,
                None,
                counter.metric_type(),
            )?)?;
        }
        Ok(())
    }
}

/// Counts a WebSocket session closed when dropped.
pub struct WsGuard<'a>(&'a Metrics);

impl Drop for WsGuard<'_> {
    fn drop(&mut self) {
        self.0.ws_open.dec();
    }
}
