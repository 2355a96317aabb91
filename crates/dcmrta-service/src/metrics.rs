//! The service's counters and their Prometheus text exposition (format 0.0.4), which
//! [`telemetry`](crate::telemetry) fills per request and serves at `GET /metrics`.
//!
//! The exposition is written here rather than with `prometheus-client` or `metrics`: the
//! service has six metric families with fixed label sets, which is some eighty lines of text
//! formatting, while either crate adds a registry, atomics wrappers and (for `metrics`) an
//! exporter with its own HTTP stack to a build that already takes minutes on two cores.
//!
//! Metrics:
//! - `dcmrta_http_requests_total{route, status}` — answered requests by matched route pattern
//!   (`unmatched` for unknown paths) and status code;
//! - `dcmrta_decision_seconds{policy}` — histogram of the time to decide;
//! - `dcmrta_ws_sessions` (open now) and `dcmrta_ws_sessions_total` (opened);
//! - `dcmrta_decision_log_pending`, `_written_total`, `_refused_total`, `_lost_total` — the
//!   decision log's buffer depth and counters;
//! - `dcmrta_db_errors_total` — failed database operations (requests answered 503 and failed
//!   decision-log writes).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};
use std::sync::{Mutex, PoisonError};
use std::time::Duration;

/// Upper bounds of the decision-time histogram, seconds.
const BUCKETS: [f64; 12] =
    [25e-6, 50e-6, 100e-6, 250e-6, 500e-6, 1e-3, 2.5e-3, 5e-3, 10e-3, 25e-3, 100e-3, 1.0];

#[derive(Debug, Default, Clone)]
struct Histogram {
    /// Non-cumulative counts per bucket; the last slot is `+Inf`.
    counts: [u64; BUCKETS.len() + 1],
    sum: f64,
}

/// The service's counters; one per process, shared by every handler.
#[derive(Debug, Default)]
pub struct Metrics {
    requests: Mutex<BTreeMap<(&'static str, u16), u64>>,
    routes: Mutex<Vec<&'static str>>,
    decisions: Mutex<BTreeMap<String, Histogram>>,
    ws_open: AtomicI64,
    ws_total: AtomicU64,
}

impl Metrics {
    /// Records one decision of `policy` that took `took`.
    pub fn decision(&self, policy: &str, took: Duration) {
        let s = took.as_secs_f64();
        let slot = BUCKETS.iter().position(|&b| s <= b).unwrap_or(BUCKETS.len());
        let mut map = self.decisions.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(h) = map.get_mut(policy) {
            h.counts[slot] += 1;
            h.sum += s;
        } else {
            let mut h = Histogram::default();
            h.counts[slot] = 1;
            h.sum = s;
            map.insert(policy.to_owned(), h);
        }
    }

    /// A WebSocket session opened; the guard counts it closed when dropped.
    pub fn ws_session(&self) -> WsGuard<'_> {
        self.ws_open.fetch_add(1, Ordering::Relaxed);
        self.ws_total.fetch_add(1, Ordering::Relaxed);
        WsGuard(self)
    }

    /// Interns a route pattern (there are a dozen; they live as long as the process).
    pub(crate) fn route(&self, path: &str) -> &'static str {
        let mut routes = self.routes.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(r) = routes.iter().find(|r| **r == path) {
            return r;
        }
        let leaked: &'static str = Box::leak(path.to_owned().into_boxed_str());
        routes.push(leaked);
        leaked
    }

    pub(crate) fn request(&self, route: &'static str, status: u16) {
        let mut map = self.requests.lock().unwrap_or_else(PoisonError::into_inner);
        *map.entry((route, status)).or_insert(0) += 1;
    }

    /// The exposition text.
    /// The exposition, with the decision log's counters `log` and the database's failed
    /// operations `db_errors`.
    pub fn render(&self, log: &dcmrta_api::LogStats, db_errors: u64) -> String {
        let mut out = String::with_capacity(4096);
        out.push_str("# HELP dcmrta_http_requests_total Answered HTTP requests.\n");
        out.push_str("# TYPE dcmrta_http_requests_total counter\n");
        for ((route, status), n) in
            self.requests.lock().unwrap_or_else(PoisonError::into_inner).iter()
        {
            let _ = writeln!(
                out,
                "dcmrta_http_requests_total{{route=\"{}\",status=\"{status}\"}} {n}",
                escape(route)
            );
        }
        out.push_str("# HELP dcmrta_decision_seconds Time to make one decision.\n");
        out.push_str("# TYPE dcmrta_decision_seconds histogram\n");
        for (policy, h) in self.decisions.lock().unwrap_or_else(PoisonError::into_inner).iter() {
            let policy = escape(policy);
            let mut cumulative = 0;
            for (i, b) in BUCKETS.iter().enumerate() {
                cumulative += h.counts[i];
                let _ = writeln!(
                    out,
                    "dcmrta_decision_seconds_bucket{{policy=\"{policy}\",le=\"{b}\"}} {cumulative}"
                );
            }
            cumulative += h.counts[BUCKETS.len()];
            let _ = writeln!(
                out,
                "dcmrta_decision_seconds_bucket{{policy=\"{policy}\",le=\"+Inf\"}} {cumulative}"
            );
            let _ = writeln!(out, "dcmrta_decision_seconds_sum{{policy=\"{policy}\"}} {}", h.sum);
            let _ =
                writeln!(out, "dcmrta_decision_seconds_count{{policy=\"{policy}\"}} {cumulative}");
        }
        let gauges: [(&str, &str, &str, String); 8] = [
            ("dcmrta_ws_sessions", "gauge", "Open WebSocket sessions.", {
                self.ws_open.load(Ordering::Relaxed).to_string()
            }),
            ("dcmrta_ws_sessions_total", "counter", "WebSocket sessions opened.", {
                self.ws_total.load(Ordering::Relaxed).to_string()
            }),
            (
                "dcmrta_decision_log_pending",
                "gauge",
                "Decisions in the log buffer, not yet written.",
                log.pending.to_string(),
            ),
            (
                "dcmrta_decision_log_written_total",
                "counter",
                "Decisions written to the database.",
                log.written.to_string(),
            ),
            (
                "dcmrta_decision_log_refused_total",
                "counter",
                "Decisions refused with 503 because the log could not take them in time.",
                log.refused.to_string(),
            ),
            (
                "dcmrta_decision_log_lost_total",
                "counter",
                "Decisions given up at shutdown with the database unavailable.",
                log.lost.to_string(),
            ),
            (
                "dcmrta_decision_log_failed_writes_total",
                "counter",
                "Failed decision-log insert attempts (each retried).",
                log.failed_attempts.to_string(),
            ),
            (
                "dcmrta_db_errors_total",
                "counter",
                "Failed database operations.",
                (db_errors + log.failed_attempts).to_string(),
            ),
        ];
        for (name, kind, help, value) in gauges {
            let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} {kind}\n{name} {value}");
        }
        out
    }
}

/// Counts a WebSocket session closed when dropped.
pub struct WsGuard<'a>(&'a Metrics);

impl Drop for WsGuard<'_> {
    fn drop(&mut self) {
        self.0.ws_open.fetch_sub(1, Ordering::Relaxed);
    }
}

fn escape(label: &str) -> String {
    label.replace('\\', "\\\\").replace('"', "\\\"").replace('\n', "\\n")
}
