//! `dcmrta agvs`: mock VDA 5050 2.1.0 vehicles on an MQTT broker. The vehicles are the pure
//! [`MockFleet`] of `dcmrta-agvs`; this module is their edge: one MQTT connection per vehicle
//! (last will, `connection`, subscriptions, reconnects), the wall clock that paces simulated
//! time, header timestamps, and signals.
//!
//! One task per vehicle owns its connection; the fleet's loop owns the [`MockFleet`], reads
//! what the vehicle tasks received and hands them the states to publish. `state` goes out with
//! QoS 0, as the spec recommends: a newer state replaces a lost one within a second, and a
//! vehicle must not queue stale states while its link is down. `connection` goes out retained
//! with QoS 1, so that whoever subscribes later learns whether the vehicle is there.

use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use dcmrta_agvs::{EventKind, FaultKind, FleetConfig, MockFleet};
use dcmrta_vda5050::{
    Connection, ConnectionState, HeaderCounter, InstantActions, Order, Subtopic, Timestamp, Topic,
    VehicleId,
};
use rumqttc::{AsyncClient, Event, EventLoop, LastWill, MqttOptions, Outgoing, Packet, QoS};
use tokio::sync::mpsc;

use crate::args::AgvsArgs;
use crate::error::CliError;
use crate::resolve;
use crate::serve_cmd::{init_logging, redact, stop_signal};

/// The highest `--speed`: beyond it a step of 0.25 simulated seconds is shorter than the
/// loop's own overhead, and simulated time would fall behind anyway.
const MAX_SPEED: f64 = 1000.0;
/// How often the fleet's loop wakes to step time and publish.
const TICK: Duration = Duration::from_millis(10);
/// Orders of long paths are large; rumqttc's default limit (10 KiB) would refuse them.
const MAX_PACKET_BYTES: usize = 1 << 20;
/// The first wait before reconnecting, doubled after each failure up to the second.
const BACKOFF: (Duration, Duration) = (Duration::from_millis(100), Duration::from_secs(5));

/// Runs the mock fleet until Ctrl-C, SIGTERM or `--duration-s`.
pub fn run(args: &AgvsArgs) -> Result<(), CliError> {
    let usage = |m: String| CliError::Usage(m);
    if !(args.speed.is_finite() && args.speed > 0.0 && args.speed <= MAX_SPEED) {
        return Err(usage(format!(
            "--speed must be above 0 and at most {MAX_SPEED}, not {}",
            args.speed
        )));
    }
    if !(args.action_duration_s.is_finite() && args.action_duration_s >= 0.0) {
        return Err(usage(format!(
            "--action-duration-s must be a non-negative number of seconds, not {}",
            args.action_duration_s
        )));
    }
    if !(10..=1000).contains(&args.state_interval_ms) {
        return Err(usage(format!(
            "--state-interval-ms must be 10 to 1000 (a state at least every second), not {}",
            args.state_interval_ms
        )));
    }
    if let Some(d) = args.duration_s.filter(|d| !(d.is_finite() && *d > 0.0)) {
        return Err(usage(format!("--duration-s must be a positive number of seconds, not {d}")));
    }
    if !matches!(args.log_format.as_str(), "text" | "json") {
        return Err(usage(format!("--log-format must be text or json, not {:?}", args.log_format)));
    }
    if args.count == 0 || args.count > 10_000 {
        return Err(usage(format!("--count must be 1 to 10000, not {}", args.count)));
    }
    let layout = resolve::layout(&args.map.layout)?;
    let frame = resolve::map_frame(&layout, &args.map)?;
    let config = FleetConfig {
        action_duration_s: args.action_duration_s,
        ..FleetConfig::new(&args.mqtt.manufacturer, args.count, args.seed)
    };
    let mut fleet = MockFleet::new(layout, frame, config).map_err(|e| usage(e.to_string()))?;
    for fault in &args.faults {
        fleet.schedule(fault.clone()).map_err(|e| usage(e.to_string()))?;
    }
    let topics = (0..fleet.len())
        .map(|i| Topics::new(&args.mqtt.interface, fleet.vehicle_id(i)))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| usage(format!("--interface: {e}")))?;
    // Checked once here, so that every connection's options can be built later.
    options(&args.mqtt.mqtt, "check", None).map_err(usage)?;
    init_logging(&args.log_format);
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| usage(format!("cannot start the async runtime: {e}")))?;
    runtime.block_on(drive(args, fleet, topics))
}

/// The four topics of one vehicle.
#[derive(Debug, Clone)]
struct Topics {
    vehicle: VehicleId,
    state: String,
    connection: String,
    order: String,
    instant_actions: String,
}

impl Topics {
    fn new(interface: &str, vehicle: &VehicleId) -> Result<Self, dcmrta_vda5050::TopicError> {
        let topic = |subtopic| Topic::with_interface(interface, "v2", vehicle, subtopic);
        Ok(Self {
            vehicle: vehicle.clone(),
            state: topic(Subtopic::State)?.to_string(),
            connection: topic(Subtopic::Connection)?.to_string(),
            order: topic(Subtopic::Order)?.to_string(),
            instant_actions: topic(Subtopic::InstantActions)?.to_string(),
        })
    }
}

/// The connection options of one vehicle: the broker URL with its client id, large packets,
/// and `will` as the last will.
fn options(url: &str, client_id: &str, will: Option<LastWill>) -> Result<MqttOptions, String> {
    if !(url.starts_with("mqtt://") || url.starts_with("tcp://")) {
        return Err(format!("--mqtt must be mqtt://HOST:PORT, not {:?}", redact(url)));
    }
    let separator = if url.contains('?') { '&' } else { '?' };
    let mut options = MqttOptions::parse_url(format!("{url}{separator}client_id={client_id}"))
        .map_err(|e| format!("--mqtt {:?}: {e}", redact(url)))?;
    options.set_max_packet_size(MAX_PACKET_BYTES, MAX_PACKET_BYTES);
    if let Some(will) = will {
        options.set_last_will(will);
    }
    Ok(options)
}

/// The wall clock as a header timestamp.
fn wall_clock() -> Timestamp {
    let millis = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_millis());
    Timestamp::from_unix_millis(u64::try_from(millis).unwrap_or(u64::MAX))
}

/// What the fleet's loop tells a vehicle's task.
enum ToLink {
    /// Publish this state, if connected.
    State(String),
    /// Drop the connection without a DISCONNECT (a `disconnect` fault).
    Drop,
    /// Connect again after a `Drop`.
    Restore,
    /// Publish OFFLINE and disconnect cleanly.
    Shutdown,
}

/// What a vehicle's task tells the fleet's loop.
enum FromLink {
    /// Connected (again): ONLINE published, subscribed.
    Online(usize),
    /// A message on the vehicle's `order` or `instantActions` topic.
    Message { vehicle: usize, subtopic: Subtopic, payload: Vec<u8> },
}

async fn drive(args: &AgvsArgs, mut fleet: MockFleet, topics: Vec<Topics>) -> Result<(), CliError> {
    let n = fleet.len();
    let (from_tx, mut from_rx) = mpsc::unbounded_channel();
    let mut links = Vec::with_capacity(n);
    let mut tasks = Vec::with_capacity(n);
    for (i, t) in topics.iter().enumerate() {
        let (tx, rx) = mpsc::channel(64);
        links.push(tx);
        tasks.push(tokio::spawn(link(i, t.clone(), args.mqtt.mqtt.clone(), rx, from_tx.clone())));
    }
    drop(from_tx);
    tracing::info!(
        vehicles = n,
        broker = %redact(&args.mqtt.mqtt),
        layout = %args.map.layout,
        seed = args.seed,
        speed = args.speed,
        "starting the mock fleet"
    );

    let dt = fleet.time_step();
    let interval = Duration::from_millis(args.state_interval_ms);
    let mut ticker = tokio::time::interval(TICK);
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let stop = stop_signal();
    tokio::pin!(stop);
    let start = Instant::now();
    let mut steps: u64 = 0;
    let mut seen_online = vec![false; n];
    let mut announced = false;
    let mut last_state = vec![start; n];
    let mut invalid: u64 = 0;
    loop {
        let mut due = vec![false; n];
        tokio::select! {
            () = &mut stop => {
                tracing::info!("stop signal: going offline");
                break;
            }
            received = from_rx.recv() => match received {
                None => break,
                Some(FromLink::Online(i)) => {
                    tracing::info!(vehicle = %topics[i].vehicle, "online");
                    seen_online[i] = true;
                    due[i] = true;
                    if !announced && seen_online.iter().all(|&s| s) {
                        announced = true;
                        let prefix = format!("{}/v2/{}", args.mqtt.interface, args.mqtt.manufacturer);
                        crate::output::print(&format!(
                            "{n} vehicles online on {} ({prefix}/…)\n",
                            redact(&args.mqtt.mqtt)
                        ))?;
                    }
                }
                Some(FromLink::Message { vehicle, subtopic, payload }) => {
                    let events = receive(&mut fleet, vehicle, subtopic, &payload, &mut invalid);
                    for e in &events {
                        log_event(&topics[e.vehicle].vehicle, &e.kind);
                    }
                    due[vehicle] = true;
                }
            },
            _ = ticker.tick() => {
                // Simulated time follows the wall clock at `speed`, one fixed step at a time.
                let target = (start.elapsed().as_secs_f64() * args.speed / dt).floor() as u64;
                while steps < target {
                    steps += 1;
                    for e in fleet.step() {
                        log_event(&topics[e.vehicle].vehicle, &e.kind);
                        match e.kind {
                            EventKind::FaultStarted(FaultKind::Disconnect) => {
                                let _ = links[e.vehicle].send(ToLink::Drop).await;
                            }
                            EventKind::FaultEnded(FaultKind::Disconnect) => {
                                let _ = links[e.vehicle].send(ToLink::Restore).await;
                            }
                            _ => {}
                        }
                        due[e.vehicle] = true;
                    }
                }
                if args.duration_s.is_some_and(|d| fleet.now() >= d) {
                    tracing::info!(simulated_s = fleet.now(), "the run's duration is over");
                    break;
                }
            }
        }
        let now = Instant::now();
        for i in 0..n {
            if due[i] || now.duration_since(last_state[i]) >= interval {
                last_state[i] = now;
                let json = fleet.state(i, &wall_clock()).to_json();
                // A full queue means the link is down or slow: this state is stale by the time
                // it could go, and the next one will be sent.
                let _ = links[i].try_send(ToLink::State(json));
            }
        }
    }
    for link in &links {
        let _ = link.send(ToLink::Shutdown).await;
    }
    for task in tasks {
        let _ = tokio::time::timeout(Duration::from_secs(5), task).await;
    }
    if invalid > 0 {
        tracing::warn!(invalid, "messages that could not be read");
    }
    tracing::info!(simulated_s = fleet.now(), "the mock fleet is offline");
    Ok(())
}

/// Hands a received message to the fleet; one that does not read is logged, counted and
/// reported in the vehicle's state.
fn receive(
    fleet: &mut MockFleet,
    i: usize,
    subtopic: Subtopic,
    payload: &[u8],
    invalid: &mut u64,
) -> Vec<dcmrta_agvs::Event> {
    let text = String::from_utf8_lossy(payload);
    let parsed = match subtopic {
        Subtopic::Order => Order::from_json(&text).map(|o| fleet.receive_order(i, &o)),
        _ => InstantActions::from_json(&text).map(|a| fleet.receive_instant_actions(i, &a)),
    };
    parsed.unwrap_or_else(|e| {
        *invalid += 1;
        tracing::warn!(vehicle = %fleet.vehicle_id(i), %subtopic, error = %e, invalid = *invalid, "unreadable message");
        fleet.reject_message(i, subtopic, &e.source.to_string())
    })
}

fn log_event(vehicle: &VehicleId, kind: &EventKind) {
    match kind {
        EventKind::NodeReached { .. } | EventKind::StateRequested => {
            tracing::debug!(vehicle = %vehicle, event = ?kind);
        }
        EventKind::OrderRejected { .. } | EventKind::MessageRejected { .. } => {
            tracing::warn!(vehicle = %vehicle, event = ?kind);
        }
        _ => tracing::info!(vehicle = %vehicle, event = ?kind),
    }
}

fn connection_json(
    vehicle: &VehicleId,
    headers: &mut HeaderCounter,
    state: ConnectionState,
) -> String {
    Connection::new(vehicle, headers.next_id(), &wall_clock(), state).to_json()
}

/// One vehicle's MQTT connection, from connect to shutdown: ONLINE and the subscriptions on
/// every ConnAck (a clean session loses subscriptions), reconnects with back-off after errors,
/// and drops or restores the connection as the fleet's faults say.
async fn link(
    i: usize,
    topics: Topics,
    url: String,
    mut rx: mpsc::Receiver<ToLink>,
    tx: mpsc::UnboundedSender<FromLink>,
) {
    let vehicle = topics.vehicle.clone();
    let client_id = format!("{}-{}", vehicle.manufacturer(), vehicle.serial_number());
    let mut headers = HeaderCounter::new();
    'connection: loop {
        let broken = connection_json(&vehicle, &mut headers, ConnectionState::ConnectionBroken);
        let will = LastWill::new(&topics.connection, broken, QoS::AtLeastOnce, true);
        let options = match options(&url, &client_id, Some(will)) {
            Ok(o) => o,
            Err(e) => {
                tracing::error!(vehicle = %vehicle, error = %e, "cannot connect");
                return;
            }
        };
        let (client, mut events) = AsyncClient::new(options, 64);
        let mut online = false;
        let mut backoff = BACKOFF.0;
        loop {
            tokio::select! {
                polled = events.poll() => match polled {
                    Ok(Event::Incoming(Packet::ConnAck(_))) => {
                        backoff = BACKOFF.0;
                        online = true;
                        let json = connection_json(&vehicle, &mut headers, ConnectionState::Online);
                        let sent = client
                            .try_publish(&topics.connection, QoS::AtLeastOnce, true, json)
                            .and_then(|()| client.try_subscribe(&topics.order, QoS::AtLeastOnce))
                            .and_then(|()| client.try_subscribe(&topics.instant_actions, QoS::AtLeastOnce));
                        if let Err(e) = sent {
                            tracing::warn!(vehicle = %vehicle, error = %e, "cannot announce the connection");
                        }
                        let _ = tx.send(FromLink::Online(i));
                    }
                    Ok(Event::Incoming(Packet::Publish(p))) => {
                        let subtopic = if p.topic == topics.order {
                            Subtopic::Order
                        } else if p.topic == topics.instant_actions {
                            Subtopic::InstantActions
                        } else {
                            continue;
                        };
                        let payload = p.payload.to_vec();
                        let _ = tx.send(FromLink::Message { vehicle: i, subtopic, payload });
                    }
                    Ok(_) => {}
                    Err(e) => {
                        if online {
                            tracing::warn!(vehicle = %vehicle, error = %e, "connection lost, reconnecting");
                        } else {
                            tracing::debug!(vehicle = %vehicle, error = %e, ?backoff, "cannot connect, retrying");
                        }
                        online = false;
                        // The next poll reconnects; waiting first keeps a dead broker from
                        // being hammered.
                        tokio::time::sleep(backoff).await;
                        backoff = (backoff * 2).min(BACKOFF.1);
                    }
                },
                command = rx.recv() => match command {
                    Some(ToLink::State(json)) => {
                        if online {
                            let _ = client.try_publish(&topics.state, QoS::AtMostOnce, false, json);
                        }
                    }
                    Some(ToLink::Drop) => {
                        // Dropping the event loop closes the socket without a DISCONNECT: the
                        // broker publishes the last will.
                        drop(events);
                        drop(client);
                        tracing::info!(vehicle = %vehicle, "dropped off the broker (fault)");
                        loop {
                            match rx.recv().await {
                                Some(ToLink::Restore) => continue 'connection,
                                Some(ToLink::Shutdown) | None => return,
                                Some(_) => {}
                            }
                        }
                    }
                    Some(ToLink::Restore) => {}
                    Some(ToLink::Shutdown) | None => {
                        if online {
                            go_offline(&client, &mut events, &vehicle, &topics, &mut headers).await;
                        }
                        return;
                    }
                }
            }
        }
    }
}

/// Publishes OFFLINE (retained) and disconnects, polling until the DISCONNECT has gone out
/// (a few seconds at most).
async fn go_offline(
    client: &AsyncClient,
    events: &mut EventLoop,
    vehicle: &VehicleId,
    topics: &Topics,
    headers: &mut HeaderCounter,
) {
    let json = connection_json(vehicle, headers, ConnectionState::Offline);
    let sent = client
        .try_publish(&topics.connection, QoS::AtLeastOnce, true, json)
        .and_then(|()| client.try_disconnect());
    if let Err(e) = sent {
        tracing::warn!(vehicle = %vehicle, error = %e, "cannot go offline cleanly");
        return;
    }
    let flushed = tokio::time::timeout(Duration::from_secs(3), async {
        loop {
            match events.poll().await {
                Ok(Event::Outgoing(Outgoing::Disconnect)) | Err(_) => break,
                Ok(_) => {}
            }
        }
    });
    if flushed.await.is_err() {
        tracing::warn!(vehicle = %vehicle, "the broker did not take the disconnect in time");
    }
}
