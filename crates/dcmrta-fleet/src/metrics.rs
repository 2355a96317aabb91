//! The adapter's metrics, kept with `prometheus-client` and served at `GET /metrics` in the
//! OpenMetrics text format.
//!
//! - `dcmrta_fleet_vehicles{condition}` — vehicles by condition (`free`, `busy`, `offline`,
//!   `error`), as of the manager's last tick;
//! - `dcmrta_fleet_transport_orders{status}` — orders not final, by status (`queued`,
//!   `assigned`, `picked`);
//! - `dcmrta_fleet_events_total{event}` — what happened to orders and vehicles: `assigned`,
//!   `picked`, `delivered`, `taken_back`, `failed`, `resent`, `cancel_sent`, `unknown_order`,
//!   `ignored_state`, `no_decision`;
//! - `dcmrta_fleet_bad_messages_total{reason}` — MQTT messages refused: `invalid_topic`,
//!   `invalid_json`, `invalid_state`, `invalid_connection`;
//! - `dcmrta_fleet_rejected_requests_total{problem}` — REST requests answered with a problem,
//!   by its slug;
//! - `dcmrta_fleet_published_total{subtopic}` — messages published (`order`,
//!   `instantActions`);
//! - `dcmrta_fleet_decision_seconds` — histogram of the time to make one decision;
//! - `dcmrta_fleet_states_total` — vehicle states taken in;
//! - `dcmrta_fleet_event_wait_seconds` — histogram of how long a vehicle's message waited
//!   between its arrival from the broker and the manager reading it (the adapter keeps up
//!   while this stays small);
//! - `dcmrta_fleet_mqtt_connected` — 1 while connected and subscribed.

use std::time::Duration;

use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::Histogram;
use prometheus_client::registry::Registry;

/// Upper bounds of the decision-time histogram, seconds.
const BUCKETS: [f64; 12] =
    [25e-6, 50e-6, 100e-6, 250e-6, 500e-6, 1e-3, 2.5e-3, 5e-3, 10e-3, 25e-3, 100e-3, 1.0];

#[derive(Debug, Clone, PartialEq, Eq, Hash, EncodeLabelSet)]
struct Condition {
    condition: &'static str,
}

#[derive(Debug, Clone, PartialEq, Eq, Hash, EncodeLabelSet)]
struct Status {
    status: &'static str,
}

#[derive(Debug, Clone, PartialEq, Eq, Hash, EncodeLabelSet)]
struct Event {
    event: &'static str,
}

#[derive(Debug, Clone, PartialEq, Eq, Hash, EncodeLabelSet)]
struct Reason {
    reason: &'static str,
}

#[derive(Debug, Clone, PartialEq, Eq, Hash, EncodeLabelSet)]
struct ProblemLabel {
    problem: &'static str,
}

#[derive(Debug, Clone, PartialEq, Eq, Hash, EncodeLabelSet)]
struct SubtopicLabel {
    subtopic: &'static str,
}

/// The adapter's metrics; one set per process, shared by its tasks.
#[derive(Debug)]
pub struct Metrics {
    vehicles: Family<Condition, Gauge>,
    orders: Family<Status, Gauge>,
    events: Family<Event, Counter>,
    bad_messages: Family<Reason, Counter>,
    rejected: Family<ProblemLabel, Counter>,
    published: Family<SubtopicLabel, Counter>,
    decisions: Histogram,
    states: Counter,
    event_wait: Histogram,
    mqtt_connected: Gauge,
}

impl Default for Metrics {
    fn default() -> Self {
        Metrics {
            vehicles: Family::default(),
            orders: Family::default(),
            events: Family::default(),
            bad_messages: Family::default(),
            rejected: Family::default(),
            published: Family::default(),
            decisions: Histogram::new(BUCKETS),
            states: Counter::default(),
            event_wait: Histogram::new(BUCKETS),
            mqtt_connected: Gauge::default(),
        }
    }
}

/// The conditions a vehicle can be in, for the gauges.
const CONDITIONS: [&str; 4] = ["free", "busy", "offline", "error"];

impl Metrics {
    /// Sets the vehicle gauges from counts by condition.
    pub fn set_vehicles(&self, counts: &std::collections::BTreeMap<&'static str, usize>) {
        for condition in CONDITIONS {
            let n = counts.get(condition).copied().unwrap_or(0);
            self.vehicles.get_or_create(&Condition { condition }).set(n as i64);
        }
    }

    /// Sets the order gauges from counts by status.
    pub fn set_orders(
        &self,
        counts: &std::collections::BTreeMap<dcmrta_api::TransportStatus, usize>,
    ) {
        for status in dcmrta_api::TransportStatus::ALL.into_iter().filter(|s| !s.is_final()) {
            let n = counts.get(&status).copied().unwrap_or(0);
            self.orders.get_or_create(&Status { status: status.as_str() }).set(n as i64);
        }
    }

    /// Counts one event.
    pub fn event(&self, event: &'static str) {
        self.events.get_or_create(&Event { event }).inc();
    }

    /// Counts one refused MQTT message.
    pub fn bad_message(&self, reason: &'static str) {
        self.bad_messages.get_or_create(&Reason { reason }).inc();
    }

    /// Counts one REST request answered with the problem `slug`.
    pub fn rejected(&self, problem: &'static str) {
        self.rejected.get_or_create(&ProblemLabel { problem }).inc();
    }

    /// Counts one published message.
    pub fn published(&self, subtopic: &'static str) {
        self.published.get_or_create(&SubtopicLabel { subtopic }).inc();
    }

    /// Records one decision that took `took`.
    pub fn decision(&self, took: Duration) {
        self.decisions.observe(took.as_secs_f64());
    }

    /// One vehicle state taken in, after waiting `waited` for the manager.
    pub fn state(&self, waited: Duration) {
        self.states.inc();
        self.event_wait.observe(waited.as_secs_f64());
    }

    /// A connection message taken in, after waiting `waited` for the manager.
    pub fn waited(&self, waited: Duration) {
        self.event_wait.observe(waited.as_secs_f64());
    }

    /// Whether the MQTT connection is up.
    pub fn set_mqtt_connected(&self, up: bool) {
        self.mqtt_connected.set(i64::from(up));
    }

    /// The OpenMetrics exposition.
    pub fn render(&self) -> String {
        let mut registry = Registry::default();
        registry.register("dcmrta_fleet_vehicles", "Vehicles by condition", self.vehicles.clone());
        registry.register(
            "dcmrta_fleet_transport_orders",
            "Transport orders not final, by status",
            self.orders.clone(),
        );
        registry.register("dcmrta_fleet_events", "Order and vehicle events", self.events.clone());
        registry.register(
            "dcmrta_fleet_bad_messages",
            "MQTT messages refused",
            self.bad_messages.clone(),
        );
        registry.register(
            "dcmrta_fleet_rejected_requests",
            "REST requests answered with a problem",
            self.rejected.clone(),
        );
        registry.register("dcmrta_fleet_published", "Messages published", self.published.clone());
        registry.register(
            "dcmrta_fleet_decision_seconds",
            "Time to make one decision",
            self.decisions.clone(),
        );
        registry.register("dcmrta_fleet_states", "Vehicle states taken in", self.states.clone());
        registry.register(
            "dcmrta_fleet_event_wait_seconds",
            "Time a vehicle's message waited for the manager",
            self.event_wait.clone(),
        );
        registry.register(
            "dcmrta_fleet_mqtt_connected",
            "Whether the adapter is connected to the broker and subscribed",
            self.mqtt_connected.clone(),
        );
        let mut out = String::with_capacity(4096);
        // Writing into a String cannot fail.
        let _ = prometheus_client::encoding::text::encode(&mut out, &registry);
        out
    }
}
