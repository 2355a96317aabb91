//! The adapter's MQTT link (rumqttc): subscribes to every vehicle's `state` and `connection`
//! under the manufacturer, hands what arrives to the manager, and publishes what the manager
//! sends.
//!
//! The session is clean, so after a reconnect (a broker restart, a network failure) the
//! subscriptions are made again on every `ConnAck`, and messages that were not acknowledged
//! before the break may be gone; the manager sends an order again when the vehicle's state
//! does not show it. Incoming messages that do not parse are counted and logged, never
//! trusted.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use dcmrta_vda5050::{Connection, State, Subtopic, Topic};
use rumqttc::{AsyncClient, Event as MqttEvent, MqttOptions, Packet, QoS};
use tokio::sync::mpsc as tokio_mpsc;
use tokio::task::JoinHandle;

use crate::manager::Outgoing;
use crate::metrics::Metrics;
use crate::run::{Event, FleetError};

/// The adapter's client options for `url` (`mqtt://HOST:PORT`).
pub fn options(url: &str, manufacturer: &str) -> Result<MqttOptions, FleetError> {
    if !url.starts_with("mqtt://") {
        return Err(FleetError::MqttUrl("only mqtt:// is supported".to_owned()));
    }
    // The client id must be unique on the broker: two adapters of one manufacturer would
    // otherwise throw each other off. The process id tells them apart.
    let client_id = format!("dcmrta-fleet-{manufacturer}-{}", std::process::id());
    let separator = if url.contains('?') { '&' } else { '?' };
    let mut options = MqttOptions::parse_url(format!("{url}{separator}client_id={client_id}"))
        .map_err(|e| FleetError::MqttUrl(e.to_string()))?;
    options.set_keep_alive(Duration::from_secs(5));
    options.set_clean_session(true);
    // A state of a vehicle with a long order is a few tens of kilobytes.
    options.set_max_packet_size(1 << 20, 1 << 20);
    Ok(options)
}

/// The topics the adapter reads.
#[derive(Debug, Clone)]
pub struct Topics {
    interface: String,
    major_version: String,
    manufacturer: String,
}

impl Topics {
    /// The topics of `manufacturer`'s vehicles under `interface`/`major_version`.
    pub fn new(interface: &str, major_version: &str, manufacturer: &str) -> Self {
        Self {
            interface: interface.to_owned(),
            major_version: major_version.to_owned(),
            manufacturer: manufacturer.to_owned(),
        }
    }

    fn filter(&self, subtopic: Subtopic) -> String {
        format!("{}/{}/{}/+/{subtopic}", self.interface, self.major_version, self.manufacturer)
    }
}

/// The running link.
pub struct Link {
    client: AsyncClient,
    pump: JoinHandle<()>,
    publisher: JoinHandle<()>,
    stopping: Arc<AtomicBool>,
}

impl Link {
    /// Connects (in the background, retrying) and starts reading and publishing.
    pub(crate) fn start(
        options: MqttOptions,
        topics: Topics,
        events: mpsc::Sender<Event>,
        mut outgoing: tokio_mpsc::UnboundedReceiver<Outgoing>,
        metrics: Arc<Metrics>,
        up: Arc<AtomicBool>,
    ) -> Link {
        let (client, mut eventloop) = AsyncClient::new(options, 4096);
        let subscriber = client.clone();
        let stopping = Arc::new(AtomicBool::new(false));
        let stopped = stopping.clone();
        let pump = tokio::spawn(async move {
            let mut backoff = Duration::from_millis(100);
            loop {
                match eventloop.poll().await {
                    Ok(MqttEvent::Incoming(Packet::ConnAck(_))) => {
                        backoff = Duration::from_millis(100);
                        // try_subscribe: awaiting the request channel here would wait on the
                        // very loop that drains it.
                        let ok = [Subtopic::State, Subtopic::Connection].into_iter().all(|s| {
                            subscriber.try_subscribe(topics.filter(s), QoS::AtLeastOnce).is_ok()
                        });
                        up.store(ok, Ordering::Relaxed);
                        metrics.set_mqtt_connected(ok);
                        tracing::info!(subscribed = ok, "connected to the MQTT broker");
                    }
                    Ok(MqttEvent::Incoming(Packet::Publish(p))) => {
                        if let Some(event) = read(&topics, &p.topic, &p.payload, &metrics)
                            && events.send(event).is_err()
                        {
                            return;
                        }
                    }
                    Ok(MqttEvent::Outgoing(rumqttc::Outgoing::Disconnect)) => return,
                    Ok(_) => {}
                    Err(_) if stopped.load(Ordering::Relaxed) => return,
                    Err(e) => {
                        if up.swap(false, Ordering::Relaxed) {
                            tracing::warn!(error = %e, "lost the MQTT broker; reconnecting");
                        } else {
                            tracing::debug!(error = %e, "MQTT broker unreachable; retrying");
                        }
                        metrics.set_mqtt_connected(false);
                        tokio::time::sleep(backoff).await;
                        backoff = (backoff * 2).min(Duration::from_secs(2));
                    }
                }
            }
        });
        let publisher_client = client.clone();
        let publisher = tokio::spawn(async move {
            while let Some(out) = outgoing.recv().await {
                if let Err(e) = publisher_client
                    .publish(out.topic.clone(), QoS::AtLeastOnce, false, out.payload)
                    .await
                {
                    tracing::warn!(topic = %out.topic, error = %e, "cannot publish");
                }
            }
        });
        Link { client, pump, publisher, stopping }
    }

    /// Publishes what is queued, disconnects and stops.
    pub async fn stop(self) {
        // The manager has stopped, so the publisher ends once its queue is drained.
        let _ = tokio::time::timeout(Duration::from_secs(2), self.publisher).await;
        self.stopping.store(true, Ordering::Relaxed);
        let _ = self.client.disconnect().await;
        // The pump ends once the DISCONNECT is written (or at once if the broker is gone).
        let abort = self.pump.abort_handle();
        if tokio::time::timeout(Duration::from_secs(1), self.pump).await.is_err() {
            abort.abort();
        }
    }
}

/// The manager's event of one incoming message, or `None` (counted and logged) if it is not
/// one the adapter can use.
fn read(topics: &Topics, topic: &str, payload: &[u8], metrics: &Metrics) -> Option<Event> {
    let bad = |reason: &'static str, detail: &str| {
        metrics.bad_message(reason);
        tracing::warn!(topic, reason, "message refused: {detail}");
        None
    };
    let parsed: Topic = match topic.parse() {
        Ok(t) => t,
        Err(e) => return bad("invalid_topic", &e.to_string()),
    };
    if parsed.interface() != topics.interface
        || parsed.major_version() != topics.major_version
        || parsed.vehicle().manufacturer() != topics.manufacturer
    {
        return bad("invalid_topic", "not a topic the adapter subscribed to");
    }
    let serial = parsed.vehicle().serial_number().to_owned();
    let Ok(text) = std::str::from_utf8(payload) else {
        return bad("invalid_json", "the payload is not UTF-8");
    };
    if let Err(e) = serde_json::from_str::<serde::de::IgnoredAny>(text) {
        return bad("invalid_json", &e.to_string());
    }
    match parsed.subtopic() {
        Subtopic::State => match State::from_json(text) {
            Ok(state) => Some(Event::State(serial, Box::new(state), Instant::now())),
            Err(e) => bad("invalid_state", &e.to_string()),
        },
        Subtopic::Connection => match Connection::from_json(text) {
            Ok(c) => Some(Event::Connection(serial, c.connection_state, Instant::now())),
            Err(e) => bad("invalid_connection", &e.to_string()),
        },
        _ => bad("invalid_topic", "the adapter reads only state and connection"),
    }
}
