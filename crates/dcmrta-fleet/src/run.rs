//! `dcmrta fleet` put together: the store, the manager on its own thread, the MQTT link, the
//! database writer and the REST API.
//!
//! The manager runs on one plain thread that owns it and the policy: every event (a vehicle's
//! `state` or `connection`, a new transport order, a question from the API) reaches it through
//! one channel, in arrival order, so the fleet's state has one writer and needs no lock. A
//! policy answered over the network blocks that thread, not the async runtime. After each
//! burst of events it gives every free vehicle a task; every 250 ms it runs its timers.
//!
//! What it stores and what it publishes go, in the order it decided them, to one writer task
//! (write-ahead): a message is handed to the MQTT link only once every status decided before it
//! is committed. So a vehicle never holds an order the database does not know it was given,
//! and an adapter killed at any moment resumes each order with the vehicle that has it instead
//! of sending it to a second one.

use std::collections::HashSet;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use dcmrta_alloc::Policy;
use dcmrta_api::{TransportOrder, VehicleView};
use dcmrta_layout::Layout;
use dcmrta_nav::GridNav;
use dcmrta_vda5050::{ConnectionState, MapFrame, State};
use rand::SeedableRng;
use tokio::sync::{mpsc as tokio_mpsc, oneshot};

use crate::manager::{Clock, Effect, Fleet, Notice, Outgoing, Settings, Stored};
use crate::metrics::Metrics;
use crate::mqtt;
use crate::rest;
use crate::store::Store;

/// How `dcmrta fleet` runs.
#[derive(Debug, Clone)]
pub struct Config {
    /// Address of the REST API (port 0: any free port).
    pub listen: String,
    /// The transport orders' database.
    pub database_url: String,
    /// The MQTT broker, `mqtt://HOST:PORT`.
    pub mqtt_url: String,
    /// The vehicles' manufacturer (the topics' third level).
    pub manufacturer: String,
    /// The manager's settings (interface, timers, limits).
    pub settings: Settings,
    /// Largest REST body, bytes.
    pub max_body_bytes: usize,
    /// Most transport orders not final at once; beyond it posts are refused with 503.
    pub max_active_orders: usize,
    /// Seed of the policy's randomness.
    pub seed: u64,
}

/// Why the adapter could not start.
#[derive(Debug, thiserror::Error)]
pub enum FleetError {
    /// The database could not be opened, migrated or read (the caller knows the URL, which
    /// may hold a password, and names it as it sees fit).
    #[error("{0}")]
    Database(sqlx::Error),
    /// The MQTT broker URL does not parse (the reason; the caller names the URL).
    #[error("{0}")]
    MqttUrl(String),
    /// The REST address cannot be bound.
    #[error("cannot listen on {0}: {1}")]
    Listen(String, std::io::Error),
    /// A setting is out of range.
    #[error("{0}")]
    Setting(String),
}

/// What reaches the manager.
pub(crate) enum Event {
    State(String, Box<State>, Instant),
    Connection(String, ConnectionState, Instant),
    Submit(Box<TransportOrder>, u64),
    Order(String, oneshot::Sender<Option<TransportOrder>>),
    Vehicles(oneshot::Sender<Vec<VehicleView>>),
    Stop,
}

/// What the REST handlers share.
pub(crate) struct Shared {
    pub events: mpsc::Sender<Event>,
    pub store: Store,
    pub layout: Arc<Layout>,
    pub frame: MapFrame,
    pub metrics: Arc<Metrics>,
    pub mqtt_up: Arc<AtomicBool>,
    pub next_seq: AtomicU64,
    pub active: Arc<AtomicUsize>,
    pub max_active: usize,
    pub max_body_bytes: usize,
}

/// Wall Unix milliseconds now.
pub(crate) fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_millis()).unwrap_or(i64::MAX))
}

/// Runs the adapter until `shutdown` completes. `ready` gets the REST address once it listens.
#[allow(clippy::too_many_arguments)]
pub async fn run(
    config: Config,
    layout: Arc<Layout>,
    nav: Arc<GridNav>,
    frame: MapFrame,
    policy: Box<dyn Policy>,
    ready: impl FnOnce(std::net::SocketAddr),
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> Result<(), FleetError> {
    if !(config.settings.time_scale.is_finite() && config.settings.time_scale > 0.0) {
        return Err(FleetError::Setting(format!(
            "the time scale must be positive, not {}",
            config.settings.time_scale
        )));
    }
    let store = Store::connect(&config.database_url, 4).await.map_err(FleetError::Database)?;
    let restored = store.active().await.map_err(FleetError::Database)?;
    let max_seq = store.max_seq().await.map_err(FleetError::Database)?;
    let mqtt_options = mqtt::options(&config.mqtt_url, &config.manufacturer)?;
    let listener = tokio::net::TcpListener::bind(&config.listen)
        .await
        .map_err(|e| FleetError::Listen(config.listen.clone(), e))?;
    let address =
        listener.local_addr().map_err(|e| FleetError::Listen(config.listen.clone(), e))?;

    let metrics = Arc::new(Metrics::default());
    let mqtt_up = Arc::new(AtomicBool::new(false));
    let active = Arc::new(AtomicUsize::new(0));
    let (events_tx, events_rx) = mpsc::channel::<Event>();
    let (publish_tx, publish_rx) = tokio_mpsc::unbounded_channel::<Outgoing>();
    let (handoff_tx, handoff_rx) = tokio_mpsc::unbounded_channel::<Handoff>();

    let started = now_ms();
    let mut fleet = Fleet::new(
        layout.clone(),
        nav.clone(),
        frame.clone(),
        &config.manufacturer,
        config.settings.clone(),
        started,
    );
    let resumed = restored.len();
    fleet.restore(restored);
    if resumed > 0 {
        tracing::info!(
            orders = resumed,
            "resumed the transport orders not finished before the restart"
        );
    }
    let manager = {
        let metrics = metrics.clone();
        let active = active.clone();
        let seed = config.seed;
        std::thread::Builder::new()
            .name("fleet-manager".into())
            .spawn(move || manage(fleet, policy, seed, events_rx, handoff_tx, &metrics, &active))
            .map_err(|e| FleetError::Setting(format!("cannot start the manager thread: {e}")))?
    };

    let writer = tokio::spawn(write_ahead(store.clone(), handoff_rx, publish_tx));
    let link = mqtt::Link::start(
        mqtt_options,
        mqtt::Topics::new(
            &config.settings.interface,
            &config.settings.major_version,
            &config.manufacturer,
        ),
        events_tx.clone(),
        publish_rx,
        metrics.clone(),
        mqtt_up.clone(),
    );

    let shared = Arc::new(Shared {
        events: events_tx.clone(),
        store: store.clone(),
        layout,
        frame,
        metrics,
        mqtt_up,
        next_seq: AtomicU64::new(max_seq + 1),
        active,
        max_active: config.max_active_orders,
        max_body_bytes: config.max_body_bytes,
    });
    ready(address);
    let served = axum::serve(listener, rest::router(shared)).with_graceful_shutdown(shutdown).await;
    if let Err(e) = served {
        tracing::error!(error = %e, "the REST server failed");
    }
    // Stop the manager first, so everything it decided is handed to the writer and the link.
    let _ = events_tx.send(Event::Stop);
    let _ = tokio::task::spawn_blocking(move || manager.join()).await;
    let _ = writer.await;
    link.stop().await;
    store.close().await;
    Ok(())
}

/// What the manager hands to the writer, in the order it decided it.
pub(crate) enum Handoff {
    /// An order's new status, to commit.
    Save(Stored),
    /// A message, to publish once everything handed before it is committed.
    Publish(Outgoing),
}

/// Most hand-offs taken at once: their statuses are committed in one transaction, then their
/// messages published.
const WRITE_BATCH: usize = 256;

/// The writer task: commits each batch of statuses, in order, in one transaction, then hands
/// the batch's messages to the MQTT link, until the manager has stopped and everything is
/// written. A failed commit is retried five times (0.1 s, doubling); a batch that still cannot
/// be committed is dropped with an error, messages included: the manager's state stays right,
/// it sends an order the vehicle does not show again, and a row that lags is brought up to date
/// by its next change.
pub(crate) async fn write_ahead(
    store: Store,
    mut handoffs: tokio_mpsc::UnboundedReceiver<Handoff>,
    publish: tokio_mpsc::UnboundedSender<Outgoing>,
) {
    let mut batch = Vec::with_capacity(WRITE_BATCH);
    while handoffs.recv_many(&mut batch, WRITE_BATCH).await > 0 {
        let mut saves = Vec::new();
        let mut messages = Vec::new();
        for handoff in batch.drain(..) {
            match handoff {
                Handoff::Save(stored) => saves.push(stored),
                Handoff::Publish(out) => messages.push(out),
            }
        }
        if !saves.is_empty() && !commit(&store, &saves).await {
            tracing::error!(
                statuses = saves.len(),
                messages = messages.len(),
                "cannot store the orders' statuses; their messages are not published"
            );
            continue;
        }
        for out in messages {
            let _ = publish.send(out);
        }
    }
}

/// Commits `saves`, retrying; whether it succeeded.
async fn commit(store: &Store, saves: &[Stored]) -> bool {
    let mut delay = Duration::from_millis(100);
    for attempt in 1..=5 {
        match store.save_all(saves).await {
            Ok(()) => return true,
            Err(e) => {
                tracing::warn!(first = %saves[0].order.id, statuses = saves.len(), attempt, error = %e, "cannot store the orders' statuses; retrying");
                tokio::time::sleep(delay).await;
                delay *= 2;
            }
        }
    }
    false
}

/// The manager's thread: events in, effects out, until [`Event::Stop`] or every sender is gone.
#[allow(clippy::too_many_arguments)]
fn manage(
    mut fleet: Fleet,
    policy: Box<dyn Policy>,
    seed: u64,
    events: mpsc::Receiver<Event>,
    handoff: tokio_mpsc::UnboundedSender<Handoff>,
    metrics: &Metrics,
    active: &AtomicUsize,
) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let tick = Duration::from_millis(250);
    let mut next_tick = Instant::now() + tick;
    let carry = |effects: Vec<Effect>| {
        for effect in effects {
            match effect {
                Effect::Publish(out) => {
                    metrics.published(out.subtopic.as_str());
                    let _ = handoff.send(Handoff::Publish(out));
                }
                Effect::Save(stored) => {
                    let _ = handoff.send(Handoff::Save(stored));
                }
                Effect::Notice(notice) => log(&notice, metrics),
            }
        }
    };
    // Decisions left over when a round ran out of its time (below): the next round goes on
    // with them after reading what arrived meanwhile.
    let mut pending = false;
    loop {
        let wait = if pending {
            Duration::ZERO
        } else {
            next_tick.saturating_duration_since(Instant::now())
        };
        let mut changed = std::mem::take(&mut pending);
        match events.recv_timeout(wait) {
            Ok(Event::Stop) | Err(mpsc::RecvTimeoutError::Disconnected) => break,
            Ok(event) => {
                changed |= apply(&mut fleet, event, &carry, metrics);
                // Take the whole burst before deciding: with many vehicles, states arrive
                // faster than one decision per state is worth.
                while let Ok(event) = events.try_recv() {
                    if matches!(event, Event::Stop) {
                        return;
                    }
                    changed |= apply(&mut fleet, event, &carry, metrics);
                }
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
        }
        if Instant::now() >= next_tick {
            next_tick = Instant::now() + tick;
            carry(fleet.tick(&Clock::at(now_ms())));
            metrics.set_vehicles(&fleet.vehicles_by_condition());
            metrics.set_orders(&fleet.orders_by_status());
            changed = true;
        }
        if changed {
            let mut skip = HashSet::new();
            // A round of decisions stops after 20 ms, so that states keep being read (and the
            // vehicles' cells stay fresh) while a thousand vehicles wait for tasks.
            let round = Instant::now() + Duration::from_millis(20);
            loop {
                if Instant::now() >= round {
                    pending = true;
                    break;
                }
                let started = Instant::now();
                let Some((serial, effects)) =
                    fleet.dispatch_one(&*policy, &mut rng, &skip, &Clock::at(now_ms()))
                else {
                    break;
                };
                metrics.decision(started.elapsed());
                if effects.iter().any(|e| matches!(e, Effect::Notice(Notice::NoDecision { .. }))) {
                    skip.insert(serial);
                }
                carry(effects);
            }
        }
        active.store(fleet.active_orders(), Ordering::Relaxed);
    }
}

/// Applies one event; whether the fleet changed (so decisions may be due).
fn apply(fleet: &mut Fleet, event: Event, carry: &impl Fn(Vec<Effect>), metrics: &Metrics) -> bool {
    match event {
        Event::State(serial, state, arrived) => {
            metrics.state(arrived.elapsed());
            carry(fleet.on_state(&serial, *state, &Clock::at(now_ms())));
            true
        }
        Event::Connection(serial, connection, arrived) => {
            metrics.waited(arrived.elapsed());
            carry(fleet.on_connection(&serial, connection, &Clock::at(now_ms())));
            true
        }
        Event::Submit(order, seq) => {
            fleet.submit(*order, seq);
            true
        }
        Event::Order(id, reply) => {
            let _ = reply.send(fleet.order(&id));
            false
        }
        Event::Vehicles(reply) => {
            let _ = reply.send(fleet.vehicles());
            false
        }
        Event::Stop => false,
    }
}

/// Logs a notice and counts it.
fn log(notice: &Notice, metrics: &Metrics) {
    metrics.event(notice.name());
    match notice {
        Notice::Assigned { transport, vehicle, k } => {
            tracing::info!(order = %transport, vehicle = %vehicle, k, "assigned");
        }
        Notice::Picked { transport, vehicle, ttd_s } => {
            tracing::info!(order = %transport, vehicle = %vehicle, ttd_s, "picked");
        }
        Notice::Delivered { transport, vehicle } => {
            tracing::info!(order = %transport, vehicle = %vehicle, "delivered");
        }
        Notice::TakenBack { transport, vehicle, reason, failed } => {
            tracing::warn!(order = %transport, vehicle = %vehicle, failed, "taken back: {reason}");
        }
        Notice::Resent { transport, vehicle } => {
            tracing::info!(order = %transport, vehicle = %vehicle, "order sent again: the vehicle has not shown it");
        }
        Notice::CancelSent { vehicle, order_id } => {
            tracing::info!(vehicle = %vehicle, vda_order = %order_id, "cancelOrder sent");
        }
        Notice::UnknownOrder { vehicle, reported } => {
            tracing::warn!(vehicle = %vehicle, reported = %reported, "the vehicle reports an order the adapter did not give it; not trusted");
        }
        Notice::Ignored { vehicle, reason } => {
            tracing::warn!(vehicle = %vehicle, "state ignored: {reason}");
        }
        Notice::NoDecision { vehicle, reason } => {
            tracing::warn!(vehicle = %vehicle, "no task for the free vehicle: {reason}");
        }
    }
}

#[cfg(test)]
mod tests {
    use dcmrta_api::{Point, TransportStatus};
    use dcmrta_vda5050::Subtopic;

    use super::*;

    fn queued(id: &str) -> TransportOrder {
        TransportOrder {
            id: id.to_owned(),
            pickup: Point { x: 1, y: 1 },
            drop: Point { x: 2, y: 2 },
            status: TransportStatus::Queued,
            vehicle: None,
            vda_order_id: None,
            attempts: 0,
            failure: None,
            submitted_at_ms: 0,
            assigned_at_ms: None,
            picked_at_ms: None,
            delivered_at_ms: None,
            ttd_s: None,
        }
    }

    fn assigned(id: &str, seq: u64) -> Handoff {
        let mut order = queued(id);
        order.status = TransportStatus::Assigned;
        order.vehicle = Some("agv-1".to_owned());
        order.vda_order_id = Some(format!("{id}-1"));
        order.attempts = 1;
        order.assigned_at_ms = Some(5);
        Handoff::Save(Stored { order, seq, vda_order: Some("{}".to_owned()) })
    }

    fn message(id: &str) -> Handoff {
        Handoff::Publish(Outgoing {
            topic: format!("uagv/v2/m/agv-1/order#{id}"),
            payload: "{}".to_owned(),
            subtopic: Subtopic::Order,
        })
    }

    /// The failure it prevents: an adapter killed after publishing an order but before storing
    /// the assignment restored the order as queued and sent it to a second vehicle.
    #[tokio::test]
    async fn a_message_is_published_only_once_the_statuses_decided_before_it_are_committed() {
        let store = Store::connect("sqlite::memory:", 1).await.unwrap();
        for (seq, id) in ["t1", "t2", "t3"].into_iter().enumerate() {
            store.insert(&queued(id), seq as u64 + 1, id).await.unwrap();
        }
        let (handoff, handoffs) = tokio_mpsc::unbounded_channel();
        let (publish, mut published) = tokio_mpsc::unbounded_channel();
        let writer = tokio::spawn(write_ahead(store.clone(), handoffs, publish));
        let status = |id: &'static str| {
            let store = store.clone();
            async move { store.get(id).await.unwrap().unwrap().status }
        };

        handoff.send(assigned("t1", 1)).ok().unwrap();
        handoff.send(message("t1")).ok().unwrap();
        let out = published.recv().await.unwrap();
        assert!(out.topic.ends_with("#t1"));
        assert_eq!(status("t1").await, TransportStatus::Assigned);
        assert_eq!(status("t2").await, TransportStatus::Queued);

        // Several at once, one batch: the messages keep their order, after every status.
        handoff.send(assigned("t2", 2)).ok().unwrap();
        handoff.send(message("t2")).ok().unwrap();
        handoff.send(assigned("t3", 3)).ok().unwrap();
        handoff.send(message("t3")).ok().unwrap();
        assert!(published.recv().await.unwrap().topic.ends_with("#t2"));
        assert_eq!(status("t2").await, TransportStatus::Assigned);
        assert_eq!(status("t3").await, TransportStatus::Assigned);
        assert!(published.recv().await.unwrap().topic.ends_with("#t3"));

        // The manager gone: the writer ends once everything is handed on.
        drop(handoff);
        writer.await.unwrap();
        assert!(published.recv().await.is_none());
        let row = store.active().await.unwrap().into_iter().find(|s| s.order.id == "t3").unwrap();
        assert_eq!(row.vda_order.as_deref(), Some("{}"));
    }
}
