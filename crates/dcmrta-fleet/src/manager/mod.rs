//! The fleet manager: the vehicles, the transport orders, and what to publish when something
//! happens. Pure: every call gets the time from its caller and answers with [`Effect`]s — the
//! messages to publish, the orders to store, the events to log — which the edge carries out.
//!
//! Lifecycle of a transport order: `queued` → (a vehicle is free and the policy picks it)
//! `assigned`, a VDA 5050 order is published → the vehicle's `pick` finishes: `picked` → its
//! `drop` finishes: `delivered`. An attempt is *taken back* — the order queued again, or
//! `failed` after [`Settings::max_attempts`] — when the vehicle goes offline
//! (`CONNECTIONBROKEN`/`OFFLINE`), reports a fatal error, fails the pick or drop, rejects the
//! order, never takes it, or drops it for another. A vehicle whose order was taken back while
//! it was offline is sent `cancelOrder` when it is online again; what it reports later about
//! that order is logged and ignored, so no order is delivered twice in the records.
//!
//! A vehicle is *free* when its last state has no nodes left, no action active, automatic
//! mode, no fatal error, its connection (if known) is online, the adapter has no attempt on it
//! and no `cancelOrder` pending. Free vehicles are served one decision each by
//! [`Fleet::dispatch_one`]: in serial-number order while at least as many orders are queued as
//! vehicles are free (the simulator's rule), else first the free vehicle nearest the oldest
//! order's pickup.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::sync::Arc;

use dcmrta_alloc::{AllocationRequest, Policy, PolicyError, RobotState, Task};
use dcmrta_api::{Point, TransportOrder, TransportStatus, VehiclePosition, VehicleView};
use dcmrta_layout::{Cell, Layout};
use dcmrta_nav::{DistanceOracle, GridNav};
use dcmrta_sim::motion::{centre, smooth};
use dcmrta_vda5050::vehicle::{BusyReason, Progress, Step};
use dcmrta_vda5050::{
    ConnectionState, ErrorLevel, HeaderCounter, InstantActions, MapFrame, Order, State, Subtopic,
    Timestamp, Topic, Transport, VehicleError, VehicleId, VehicleStatus, build_order, progress,
};
use rand::RngCore;

/// How the manager behaves; the defaults are `dcmrta fleet`'s.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// The topics' interface name and major version (`uagv`, `v2`).
    pub interface: String,
    /// The major version level of the topics.
    pub major_version: String,
    /// Fleet seconds per wall second: 1 for real vehicles; the `--speed` of simulated ones.
    pub time_scale: f64,
    /// The vehicles' top speed in cells per fleet second: remaining times are distances over it.
    pub speed_cells_per_s: f64,
    /// The pick's planned duration sent in orders (fleet seconds), if any.
    pub pick_duration_s: Option<f64>,
    /// The drop's planned duration sent in orders (fleet seconds), if any.
    pub drop_duration_s: Option<f64>,
    /// Tasks the policy sees at once: the oldest queued orders.
    pub visible_queue: usize,
    /// Radius (cells) of the vehicles for which order paths are smoothed: nodes only where a
    /// vehicle this wide cannot go straight on ([`dcmrta_sim::motion::smooth`], the
    /// simulator's rule); 0 sends a node for every cell of the A* path.
    pub smooth_radius_cells: f64,
    /// Attempts before a transport order fails.
    pub max_attempts: u32,
    /// Wall milliseconds after which an order the vehicle has not taken is sent again.
    pub resend_after_ms: i64,
    /// How many times an order is sent again before the attempt is taken back.
    pub max_resends: u32,
    /// Fleet seconds without a new node or finished action after which a vehicle's attempt
    /// is taken back (and cancelled): it is stuck or stalled.
    pub stall_after_s: f64,
    /// Wall milliseconds after start within which a vehicle must report an attempt that was
    /// running before a restart, else it is taken back; and, with [`Settings::vehicles`], the
    /// longest the first decision waits for every configured vehicle to report.
    pub restore_grace_ms: i64,
    /// Most vehicles tracked; states of further serial numbers are ignored.
    pub max_vehicles: usize,
    /// The serial numbers of the fleet, if configured: messages of others are ignored.
    pub vehicles: Option<std::collections::BTreeSet<String>>,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            interface: "uagv".to_owned(),
            major_version: "v2".to_owned(),
            time_scale: 1.0,
            speed_cells_per_s: 1.0,
            pick_duration_s: None,
            drop_duration_s: None,
            visible_queue: 100,
            smooth_radius_cells: 0.4,
            max_attempts: 3,
            resend_after_ms: 5_000,
            max_resends: 3,
            stall_after_s: 300.0,
            restore_grace_ms: 10_000,
            max_vehicles: 2_000,
            vehicles: None,
        }
    }
}

/// A message to publish.
#[derive(Debug, Clone, PartialEq)]
pub struct Outgoing {
    /// The MQTT topic.
    pub topic: String,
    /// The JSON payload.
    pub payload: String,
    /// What it is.
    pub subtopic: Subtopic,
}

/// A transport order as stored: what the API shows, its queue position and the VDA 5050 order
/// of its current attempt (JSON), so a restarted adapter can follow it.
#[derive(Debug, Clone, PartialEq)]
pub struct Stored {
    /// The order as the API shows it.
    pub order: TransportOrder,
    /// Queue position: older orders have smaller numbers.
    pub seq: u64,
    /// The VDA 5050 order sent for the current attempt.
    pub vda_order: Option<String>,
}

/// Something the edge logs and counts.
#[derive(Debug, Clone, PartialEq)]
pub enum Notice {
    /// A transport order was sent to a vehicle.
    Assigned {
        /// Transport order id.
        transport: String,
        /// Serial number.
        vehicle: String,
        /// The travel distance to the pickup, cells.
        k: f64,
    },
    /// The vehicle finished the pick.
    Picked {
        /// Transport order id.
        transport: String,
        /// Serial number.
        vehicle: String,
        /// Fleet seconds from sending to the finished pick.
        ttd_s: f64,
    },
    /// The vehicle finished the drop.
    Delivered {
        /// Transport order id.
        transport: String,
        /// Serial number.
        vehicle: String,
    },
    /// An attempt was taken back: queued again, or failed for good.
    TakenBack {
        /// Transport order id.
        transport: String,
        /// Serial number.
        vehicle: String,
        /// Why.
        reason: String,
        /// Whether the order failed for good (its attempts are used up).
        failed: bool,
    },
    /// An order was sent again because the vehicle did not show it.
    Resent {
        /// Transport order id.
        transport: String,
        /// Serial number.
        vehicle: String,
    },
    /// `cancelOrder` was sent for an order taken back from a vehicle.
    CancelSent {
        /// Serial number.
        vehicle: String,
        /// The VDA 5050 order cancelled.
        order_id: String,
    },
    /// A vehicle reported an order the adapter did not give it (or took back); it was not
    /// trusted: nothing was marked from it.
    UnknownOrder {
        /// Serial number.
        vehicle: String,
        /// The order id it reported.
        reported: String,
    },
    /// A state was ignored: about another vehicle than its topic, from a vehicle over the
    /// limit, or with a position off the map.
    Ignored {
        /// Serial number of the topic.
        vehicle: String,
        /// Why.
        reason: String,
    },
    /// The policy could not choose for a free vehicle.
    NoDecision {
        /// Serial number.
        vehicle: String,
        /// Why.
        reason: String,
    },
}

impl Notice {
    /// A short name for counting (`dcmrta_fleet_events_total{event}`).
    pub fn name(&self) -> &'static str {
        match self {
            Notice::Assigned { .. } => "assigned",
            Notice::Picked { .. } => "picked",
            Notice::Delivered { .. } => "delivered",
            Notice::TakenBack { failed: false, .. } => "taken_back",
            Notice::TakenBack { failed: true, .. } => "failed",
            Notice::Resent { .. } => "resent",
            Notice::CancelSent { .. } => "cancel_sent",
            Notice::UnknownOrder { .. } => "unknown_order",
            Notice::Ignored { .. } => "ignored_state",
            Notice::NoDecision { .. } => "no_decision",
        }
    }
}

/// What the edge must do after a call.
#[derive(Debug, Clone, PartialEq)]
pub enum Effect {
    /// Publish a message.
    Publish(Outgoing),
    /// Store the order's new record.
    Save(Stored),
    /// Log (and count) an event.
    Notice(Notice),
}

/// The time of a call: wall Unix milliseconds and the header timestamp of what it publishes.
#[derive(Debug, Clone, PartialEq)]
pub struct Clock {
    /// Unix milliseconds.
    pub unix_ms: i64,
    /// The same instant for message headers.
    pub stamp: Timestamp,
}

impl Clock {
    /// The clock at `unix_ms`.
    pub fn at(unix_ms: i64) -> Self {
        Self { unix_ms, stamp: Timestamp::from_unix_millis(u64::try_from(unix_ms).unwrap_or(0)) }
    }
}

/// A transport order the manager holds (not final).
#[derive(Debug, Clone)]
struct Entry {
    order: TransportOrder,
    seq: u64,
    task: Task,
}

/// The attempt a vehicle is executing for the adapter.
#[derive(Debug, Clone)]
struct Job {
    transport: String,
    order: Order,
    /// The vehicle's state has shown the order.
    seen: bool,
    last_sent_ms: i64,
    resends: u32,
    /// The last node and the finished actions the vehicle reported, and when they changed.
    progress: (u32, usize),
    progress_ms: i64,
    /// The order's nodes in cells, for the remaining time.
    course: Course,
}

/// An order's nodes as cells, and the length of the course from each to the last.
#[derive(Debug, Clone)]
struct Course {
    cells: Vec<Cell>,
    tail: Vec<f64>,
}

impl Course {
    fn of(order: &Order, frame: &MapFrame) -> Course {
        let cells: Vec<Cell> = order
            .nodes
            .iter()
            .filter_map(|n| n.node_position.as_ref())
            .filter_map(|p| frame.cell_at(p.x, p.y).ok())
            .collect();
        let mut tail = vec![0.0; cells.len()];
        for i in (0..cells.len().saturating_sub(1)).rev() {
            tail[i] = tail[i + 1] + (centre(cells[i]) - centre(cells[i + 1])).norm();
        }
        Course { cells, tail }
    }

    /// Cells still to drive from `cell`: to the next node (by the state's last node, if the
    /// state is about this order; else the first after the start), then along the rest.
    fn remaining(&self, cell: Cell, state: Option<&State>, order_id: &str) -> f64 {
        let last = state.filter(|s| s.order_id == order_id).map_or(0, |s| s.last_node_sequence_id);
        let next = (last / 2 + 1) as usize;
        match (self.cells.get(next), self.tail.get(next)) {
            (Some(&node), Some(&t)) => (centre(cell) - centre(node)).norm() + t,
            _ => 0.0,
        }
    }
}

#[derive(Debug)]
struct Vehicle {
    id: VehicleId,
    connection: Option<ConnectionState>,
    state: Option<State>,
    last_state_ms: Option<i64>,
    cell: Option<Cell>,
    job: Option<Job>,
    /// VDA 5050 orders taken back from it: never trusted again.
    taken_back: HashSet<String>,
    /// A taken-back order to cancel once it is online.
    cancel_pending: Option<String>,
    order_headers: HeaderCounter,
    instant_headers: HeaderCounter,
    cancels: u64,
    last_cancel_ms: i64,
}

impl Vehicle {
    fn new(id: VehicleId) -> Self {
        Self {
            id,
            connection: None,
            state: None,
            last_state_ms: None,
            cell: None,
            job: None,
            taken_back: HashSet::new(),
            cancel_pending: None,
            order_headers: HeaderCounter::default(),
            instant_headers: HeaderCounter::default(),
            cancels: 0,
            last_cancel_ms: i64::MIN,
        }
    }

    fn online(&self) -> bool {
        self.connection.is_none_or(|c| c == ConnectionState::Online)
    }

    fn status(&self) -> Option<VehicleStatus> {
        self.state.as_ref().map(|s| VehicleStatus::from_state(s, self.connection))
    }

    fn condition(&self) -> &'static str {
        let Some(status) = self.status() else { return "offline" };
        if !self.online() {
            return "offline";
        }
        let error = status
            .busy
            .iter()
            .any(|b| matches!(b, BusyReason::FatalError(_) | BusyReason::Mode(_)));
        if error {
            "error"
        } else if status.is_free()
            && self.job.is_none()
            && self.cancel_pending.is_none()
            && self.cell.is_some()
        {
            "free"
        } else {
            "busy"
        }
    }
}

/// What a state means for the vehicle's job.
enum Next {
    Nothing,
    TakeBack { reason: String, cancel: bool, unknown: Option<String> },
    Picked { transport: String, fatal: Option<String> },
    Delivered { transport: String },
}

/// The vehicles and transport orders of one fleet on one layout.
pub struct Fleet {
    layout: Arc<Layout>,
    nav: Arc<GridNav>,
    frame: MapFrame,
    manufacturer: String,
    settings: Settings,
    vehicles: HashMap<String, Vehicle>,
    /// Serial numbers in natural order (`agv-2` before `agv-10`): the order in which free
    /// vehicles are served and robots are numbered in allocation requests.
    roster: Vec<String>,
    /// Orders not final yet, by id.
    orders: HashMap<String, Entry>,
    /// Queued orders by queue position.
    queue: BTreeMap<u64, String>,
    /// Attempts running before a restart, by vehicle: (transport id, order).
    restored: HashMap<String, (String, Order)>,
    started_ms: i64,
}

impl Fleet {
    /// A fleet of `manufacturer`'s vehicles on `layout` (with `nav` on it and its map frame).
    pub fn new(
        layout: Arc<Layout>,
        nav: Arc<GridNav>,
        frame: MapFrame,
        manufacturer: &str,
        settings: Settings,
        started_ms: i64,
    ) -> Self {
        Self {
            layout,
            nav,
            frame,
            manufacturer: manufacturer.to_owned(),
            settings,
            vehicles: HashMap::new(),
            roster: Vec::new(),
            orders: HashMap::new(),
            queue: BTreeMap::new(),
            restored: HashMap::new(),
            started_ms,
        }
    }

    /// Takes up the stored orders that were not final when the adapter stopped: queued ones
    /// are queued again; an attempt that was running waits for its vehicle to report it.
    pub fn restore(&mut self, stored: Vec<Stored>) {
        for s in stored.into_iter().filter(|s| !s.order.status.is_final()) {
            let mut order = s.order;
            let running =
                matches!(order.status, TransportStatus::Assigned | TransportStatus::Picked);
            let sent = s.vda_order.as_deref().and_then(|json| Order::from_json(json).ok());
            match (running, order.vehicle.clone(), sent) {
                (true, Some(vehicle), Some(sent)) => {
                    self.restored.insert(vehicle, (order.id.clone(), sent));
                }
                // Queued, or an attempt that cannot be followed (no vehicle, unreadable order).
                _ => {
                    order.status = TransportStatus::Queued;
                    order.vehicle = None;
                    self.queue.insert(s.seq, order.id.clone());
                }
            }
            let task = task_of(&order, s.seq);
            self.orders.insert(order.id.clone(), Entry { order, seq: s.seq, task });
        }
    }

    /// Accepts a new transport order (already validated and stored by the edge).
    pub fn submit(&mut self, order: TransportOrder, seq: u64) {
        if self.orders.contains_key(&order.id) {
            return;
        }
        let task = task_of(&order, seq);
        self.queue.insert(seq, order.id.clone());
        self.orders.insert(order.id.clone(), Entry { order, seq, task });
    }

    /// The order `id`, if it is not final (final ones are in the store only).
    pub fn order(&self, id: &str) -> Option<TransportOrder> {
        self.orders.get(id).map(|e| e.order.clone())
    }

    /// How many orders are not final.
    pub fn active_orders(&self) -> usize {
        self.orders.len()
    }

    /// Counts of active orders by status.
    pub fn orders_by_status(&self) -> BTreeMap<TransportStatus, usize> {
        let mut counts = BTreeMap::new();
        for e in self.orders.values() {
            *counts.entry(e.order.status).or_insert(0) += 1;
        }
        counts
    }

    /// Every vehicle seen, by serial number.
    pub fn vehicles(&self) -> Vec<VehicleView> {
        self.roster.iter().filter_map(|s| self.vehicles.get(s)).map(|v| self.view(v)).collect()
    }

    /// Counts of vehicles by condition (`free`, `busy`, `offline`, `error`).
    pub fn vehicles_by_condition(&self) -> BTreeMap<&'static str, usize> {
        let mut counts = BTreeMap::new();
        for v in self.vehicles.values() {
            *counts.entry(v.condition()).or_insert(0) += 1;
        }
        counts
    }

    fn view(&self, v: &Vehicle) -> VehicleView {
        let state = v.state.as_ref();
        VehicleView {
            serial_number: v.id.serial_number().to_owned(),
            condition: v.condition().to_owned(),
            connection: v.connection.map(|c| c.as_str().to_owned()),
            cell: v.cell.map(|c| Point { x: c.x, y: c.y }),
            position: state.and_then(|s| s.agv_position.as_ref()).map(|p| VehiclePosition {
                map_id: p.map_id.clone(),
                x: p.x,
                y: p.y,
                theta: p.theta,
            }),
            order_id: state.map(|s| s.order_id.clone()).unwrap_or_default(),
            transport_order: v.job.as_ref().map(|j| j.transport.clone()),
            battery_charge: state.map(|s| s.battery_state.battery_charge),
            errors: state
                .map(|s| s.errors.iter().map(|e| e.error_type.clone()).collect())
                .unwrap_or_default(),
            last_state_ms: v.last_state_ms,
        }
    }

    fn vehicle_entry(&mut self, serial: &str, effects: &mut Vec<Effect>) -> Option<&mut Vehicle> {
        if !self.vehicles.contains_key(serial) {
            if self.settings.vehicles.as_ref().is_some_and(|known| !known.contains(serial)) {
                effects.push(Effect::Notice(Notice::Ignored {
                    vehicle: serial.to_owned(),
                    reason: "not one of the configured vehicles (--vehicles)".to_owned(),
                }));
                return None;
            }
            if self.vehicles.len() >= self.settings.max_vehicles {
                effects.push(Effect::Notice(Notice::Ignored {
                    vehicle: serial.to_owned(),
                    reason: format!(
                        "the adapter already tracks {} vehicles (--max-vehicles)",
                        self.settings.max_vehicles
                    ),
                }));
                return None;
            }
            let id = VehicleId::new(&self.manufacturer, serial).ok()?;
            self.vehicles.insert(serial.to_owned(), Vehicle::new(id));
            let at = self.roster.partition_point(|s| natural(s) < natural(serial));
            self.roster.insert(at, serial.to_owned());
        }
        self.vehicles.get_mut(serial)
    }

    /// A `connection` message from vehicle `serial`.
    pub fn on_connection(
        &mut self,
        serial: &str,
        connection: ConnectionState,
        clock: &Clock,
    ) -> Vec<Effect> {
        let mut effects = Vec::new();
        let Some(v) = self.vehicle_entry(serial, &mut effects) else { return effects };
        v.connection = Some(connection);
        if connection != ConnectionState::Online {
            let reason = format!("the vehicle's connection is {}", connection.as_str());
            self.take_back(serial, &reason, true, clock, &mut effects);
        } else {
            self.send_pending_cancel(serial, clock, &mut effects);
        }
        effects
    }

    /// A `state` message from vehicle `serial` (the topic's serial number).
    pub fn on_state(&mut self, serial: &str, state: State, clock: &Clock) -> Vec<Effect> {
        let mut effects = Vec::new();
        if state.header.serial_number != serial || state.header.manufacturer != self.manufacturer {
            effects.push(Effect::Notice(Notice::Ignored {
                vehicle: serial.to_owned(),
                reason: format!(
                    "the state names vehicle {}/{}, not its topic's {}/{serial}",
                    state.header.manufacturer, state.header.serial_number, self.manufacturer
                ),
            }));
            return effects;
        }
        let cell = match state.agv_position.as_ref().map(|p| self.frame.vehicle_cell(p)) {
            None => None,
            Some(Ok(cell)) if self.layout.is_passable(cell) => Some(cell),
            Some(Ok(cell)) => {
                effects.push(Effect::Notice(Notice::Ignored {
                    vehicle: serial.to_owned(),
                    reason: format!("its position is in blocked cell {cell}; not used"),
                }));
                None
            }
            Some(Err(e)) => {
                effects.push(Effect::Notice(Notice::Ignored {
                    vehicle: serial.to_owned(),
                    reason: format!("its position is not usable: {e}"),
                }));
                None
            }
        };
        let restored = self.restored.remove(serial).map(|(transport, order)| {
            let course = Course::of(&order, &self.frame);
            (transport, order, course)
        });
        let Some(v) = self.vehicle_entry(serial, &mut effects) else { return effects };
        v.cell = cell;
        v.last_state_ms = Some(clock.unix_ms);
        // Until a vehicle says otherwise, a vehicle that sends states is online.
        if v.connection.is_none() {
            v.connection = Some(ConnectionState::Online);
        }
        if let Some((transport, order, course)) = restored {
            let seen = state.order_id == order.order_id;
            v.job = Some(Job {
                transport,
                order,
                seen,
                last_sent_ms: clock.unix_ms,
                resends: 0,
                progress: (u32::MAX, 0),
                progress_ms: clock.unix_ms,
                course,
            });
        }
        v.state = Some(state);
        self.follow(serial, clock, &mut effects);
        self.send_pending_cancel(serial, clock, &mut effects);
        effects
    }

    /// Reads the vehicle's last state against its job.
    fn follow(&mut self, serial: &str, clock: &Clock, effects: &mut Vec<Effect>) {
        let resend_after_ms = self.settings.resend_after_ms;
        match self.judge(serial, clock.unix_ms, resend_after_ms) {
            Next::Nothing => {}
            Next::TakeBack { reason, cancel, unknown } => {
                if let Some(reported) = unknown {
                    effects.push(Effect::Notice(Notice::UnknownOrder {
                        vehicle: serial.to_owned(),
                        reported,
                    }));
                }
                self.take_back(serial, &reason, cancel, clock, effects);
            }
            Next::Picked { transport, fatal } => {
                self.mark_picked(&transport, serial, clock, effects);
                if let Some(reason) = fatal {
                    self.take_back(serial, &reason, true, clock, effects);
                }
            }
            Next::Delivered { transport } => {
                if let Some(v) = self.vehicles.get_mut(serial) {
                    v.job = None;
                }
                self.mark_picked(&transport, serial, clock, effects);
                if let Some(e) = self.orders.remove(&transport) {
                    let mut order = e.order;
                    order.status = TransportStatus::Delivered;
                    order.delivered_at_ms = Some(clock.unix_ms);
                    effects.push(Effect::Save(Stored { order, seq: e.seq, vda_order: None }));
                    effects.push(Effect::Notice(Notice::Delivered {
                        transport,
                        vehicle: serial.to_owned(),
                    }));
                }
            }
        }
    }

    /// What the vehicle's last state means for its job (and marks the job seen).
    fn judge(&mut self, serial: &str, now_ms: i64, resend_after_ms: i64) -> Next {
        let Some(v) = self.vehicles.get_mut(serial) else { return Next::Nothing };
        let Some(state) = v.state.as_ref() else { return Next::Nothing };
        let fatal = state
            .errors
            .iter()
            .find(|e| e.error_level == ErrorLevel::Fatal)
            .map(|e| format!("the vehicle reports a fatal error: {}", e.error_type));
        let Some(job) = v.job.as_mut() else {
            // A vehicle without an attempt of ours that still drives an order taken back from
            // it is asked to cancel it (again, if a cancel went unanswered); nothing is marked
            // from what it reports.
            if !state.order_id.is_empty()
                && v.taken_back.contains(&state.order_id)
                && !state.node_states.is_empty()
                && v.cancel_pending.is_none()
                && now_ms.saturating_sub(v.last_cancel_ms) >= resend_after_ms
            {
                v.cancel_pending = Some(state.order_id.clone());
            }
            return Next::Nothing;
        };
        if state.order_id == job.order.order_id {
            let finished =
                state.action_states.iter().filter(|a| !a.action_status.is_active()).count();
            let now = (state.last_node_sequence_id, finished);
            if now != job.progress {
                job.progress = now;
                job.progress_ms = now_ms;
            }
        }
        match progress(state, &job.order) {
            Progress::UnknownOrder { reported } if job.seen => Next::TakeBack {
                reason: format!(
                    "the vehicle reports order '{reported}' instead of '{}'",
                    job.order.order_id
                ),
                cancel: false,
                unknown: Some(reported),
            },
            Progress::UnknownOrder { .. } => {
                // An error that names our order rejects it; one that names another order
                // does not; one that names none counts if its type is an order error.
                let ours = |e: &&VehicleError| {
                    let named = e.error_references.iter().find(|r| r.reference_key == "orderId");
                    match named {
                        Some(r) => r.reference_value == job.order.order_id,
                        None => is_order_error(&e.error_type),
                    }
                };
                match state.errors.iter().find(ours) {
                    Some(error) => Next::TakeBack {
                        reason: format!(
                            "the vehicle rejected the order: {}{}",
                            error.error_type,
                            error
                                .error_description
                                .as_deref()
                                .map(|d| format!(" ({d})"))
                                .unwrap_or_default()
                        ),
                        cancel: false,
                        unknown: None,
                    },
                    None => Next::Nothing,
                }
            }
            Progress::ToPickup => {
                job.seen = true;
                match fatal {
                    Some(reason) => Next::TakeBack { reason, cancel: true, unknown: None },
                    None => Next::Nothing,
                }
            }
            Progress::Picked => {
                job.seen = true;
                Next::Picked { transport: job.transport.clone(), fatal }
            }
            Progress::Delivered => Next::Delivered { transport: job.transport.clone() },
            Progress::Failed { step, description } => Next::TakeBack {
                reason: format!(
                    "the vehicle's {} failed{}",
                    match step {
                        Step::Pick => "pick",
                        Step::Drop => "drop",
                    },
                    description.map(|d| format!(": {d}")).unwrap_or_default()
                ),
                cancel: true,
                unknown: None,
            },
        }
    }

    fn mark_picked(
        &mut self,
        transport: &str,
        serial: &str,
        clock: &Clock,
        effects: &mut Vec<Effect>,
    ) {
        let scale = self.settings.time_scale;
        let Some(e) = self.orders.get_mut(transport) else { return };
        if e.order.status != TransportStatus::Assigned {
            return;
        }
        e.order.status = TransportStatus::Picked;
        e.order.picked_at_ms = Some(clock.unix_ms);
        let sent = e.order.assigned_at_ms.unwrap_or(clock.unix_ms);
        let ttd_s = (clock.unix_ms - sent).max(0) as f64 / 1000.0 * scale;
        e.order.ttd_s = Some(ttd_s);
        effects.push(Effect::Save(stored(e, None)));
        effects.push(Effect::Notice(Notice::Picked {
            transport: transport.to_owned(),
            vehicle: serial.to_owned(),
            ttd_s,
        }));
    }

    /// Takes the vehicle's attempt back: the order is queued again (or fails). With
    /// `cancel`, the vehicle is sent `cancelOrder` (now if online, else when it returns).
    fn take_back(
        &mut self,
        serial: &str,
        reason: &str,
        cancel: bool,
        clock: &Clock,
        effects: &mut Vec<Effect>,
    ) {
        let Some(v) = self.vehicles.get_mut(serial) else { return };
        let Some(job) = v.job.take() else { return };
        v.taken_back.insert(job.order.order_id.clone());
        if cancel {
            v.cancel_pending = Some(job.order.order_id.clone());
        }
        let max_attempts = self.settings.max_attempts;
        let Some(e) = self.orders.get_mut(&job.transport) else { return };
        let failed = e.order.attempts >= max_attempts;
        e.order.failure = Some(reason.to_owned());
        if failed {
            e.order.status = TransportStatus::Failed;
        } else {
            e.order.status = TransportStatus::Queued;
            e.order.vehicle = None;
            e.order.assigned_at_ms = None;
            e.order.picked_at_ms = None;
            e.order.ttd_s = None;
        }
        effects.push(Effect::Save(stored(e, None)));
        effects.push(Effect::Notice(Notice::TakenBack {
            transport: job.transport.clone(),
            vehicle: serial.to_owned(),
            reason: reason.to_owned(),
            failed,
        }));
        if failed {
            self.orders.remove(&job.transport);
        } else {
            let seq = e.seq;
            self.queue.insert(seq, job.transport);
        }
        self.send_pending_cancel(serial, clock, effects);
    }

    fn send_pending_cancel(&mut self, serial: &str, clock: &Clock, effects: &mut Vec<Effect>) {
        let interface = self.settings.interface.clone();
        let major = self.settings.major_version.clone();
        let Some(v) = self.vehicles.get_mut(serial) else { return };
        if !v.online() || v.state.is_none() {
            return;
        }
        let Some(order_id) = v.cancel_pending.take() else { return };
        v.cancels += 1;
        v.last_cancel_ms = clock.unix_ms;
        let header = v.instant_headers.next_id();
        let action_id = format!("cancel-{order_id}-{}", v.cancels);
        let message = InstantActions::cancel_order(&v.id, header, &clock.stamp, &action_id);
        if let Ok(topic) =
            Topic::with_interface(&interface, &major, &v.id, Subtopic::InstantActions)
        {
            effects.push(Effect::Publish(Outgoing {
                topic: topic.to_string(),
                payload: message.to_json(),
                subtopic: Subtopic::InstantActions,
            }));
            effects
                .push(Effect::Notice(Notice::CancelSent { vehicle: serial.to_owned(), order_id }));
        }
    }

    /// Timers: orders not taken are sent again (then taken back), and attempts from before a
    /// restart whose vehicle never reported are queued again after the grace period.
    pub fn tick(&mut self, clock: &Clock) -> Vec<Effect> {
        let mut effects = Vec::new();
        let stall_after_ms =
            (self.settings.stall_after_s / self.settings.time_scale * 1000.0) as i64;
        let serials = self.roster.clone();
        for serial in serials {
            let Some(v) = self.vehicles.get_mut(&serial) else { continue };
            let online = v.online();
            let Some(job) = v.job.as_mut() else { continue };
            if job.seen && clock.unix_ms - job.progress_ms >= stall_after_ms {
                let reason = format!(
                    "the vehicle reported no new node or finished action for {:.0} s",
                    self.settings.stall_after_s
                );
                self.take_back(&serial, &reason, true, clock, &mut effects);
                continue;
            }
            if job.seen || clock.unix_ms - job.last_sent_ms < self.settings.resend_after_ms {
                continue;
            }
            if job.resends >= self.settings.max_resends || !online {
                let reason =
                    format!("the vehicle did not take the order within {} sends", job.resends + 1);
                self.take_back(&serial, &reason, true, clock, &mut effects);
                continue;
            }
            job.resends += 1;
            job.last_sent_ms = clock.unix_ms;
            job.order.header.header_id = v.order_headers.next_id();
            job.order.header.timestamp = clock.stamp.as_str().to_owned();
            let transport = job.transport.clone();
            if let Ok(topic) = Topic::with_interface(
                &self.settings.interface,
                &self.settings.major_version,
                &v.id,
                Subtopic::Order,
            ) {
                effects.push(Effect::Publish(Outgoing {
                    topic: topic.to_string(),
                    payload: job.order.to_json(),
                    subtopic: Subtopic::Order,
                }));
                effects.push(Effect::Notice(Notice::Resent { transport, vehicle: serial }));
            }
        }
        if clock.unix_ms - self.started_ms >= self.settings.restore_grace_ms
            && !self.restored.is_empty()
        {
            for (serial, (transport, _)) in std::mem::take(&mut self.restored) {
                let Some(e) = self.orders.get_mut(&transport) else { continue };
                e.order.status = TransportStatus::Queued;
                e.order.vehicle = None;
                e.order.assigned_at_ms = None;
                e.order.failure = Some(format!(
                    "vehicle {serial} did not report the order within {} ms of the restart",
                    self.settings.restore_grace_ms
                ));
                effects.push(Effect::Save(stored(e, None)));
                self.queue.insert(e.seq, transport.clone());
                effects.push(Effect::Notice(Notice::TakenBack {
                    transport,
                    vehicle: serial,
                    reason: "not reported after the restart".to_owned(),
                    failed: false,
                }));
            }
        }
        effects
    }

    /// The first free vehicle, if any, and whether a task is queued for it.
    fn next_free(&self, skip: &HashSet<String>, now_ms: i64) -> Option<String> {
        if self.queue.is_empty() {
            return None;
        }
        // A configured fleet is awaited (for the grace period) before the first decision, so
        // that the first decisions see every vehicle, as later ones do.
        let waiting = self.settings.vehicles.as_ref().is_some_and(|known| {
            now_ms - self.started_ms < self.settings.restore_grace_ms
                && known.iter().any(|s| self.vehicles.get(s).is_none_or(|v| v.state.is_none()))
        });
        if waiting {
            return None;
        }
        let free: Vec<(&String, Cell)> = self
            .roster
            .iter()
            .filter(|serial| !skip.contains(*serial) && !self.restored.contains_key(*serial))
            .filter_map(|serial| {
                let v = self.vehicles.get(serial)?;
                (v.condition() == "free").then_some((serial, v.cell?))
            })
            .collect();
        if free.len() <= self.queue.len() {
            return free.first().map(|(serial, _)| (*serial).clone());
        }
        // More vehicles wait than orders: the oldest order goes to the free vehicle nearest
        // its pickup (the policy still decides, for that vehicle), not to whichever serial
        // number comes first. With at least as many orders as free vehicles every free
        // vehicle is served in turn, as the simulator serves its robots.
        let oldest = self.queue.values().next().and_then(|id| self.orders.get(id))?.task.origin;
        let field = self.nav.field(oldest);
        free.iter()
            .min_by(|a, b| {
                let d = |c: Cell| field.as_ref().and_then(|f| f.get(c)).unwrap_or(f64::INFINITY);
                d(a.1).total_cmp(&d(b.1))
            })
            .map(|(serial, _)| (*serial).clone())
    }

    /// Gives the first free vehicle (not in `skip`) a task, if one is queued: builds the
    /// allocation request, asks `policy`, and publishes the order. `None` when no vehicle is
    /// free or nothing is queued; else the vehicle served and the effects (a vehicle the
    /// policy could not serve gets a [`Notice::NoDecision`]; put it in `skip` for this round).
    pub fn dispatch_one(
        &mut self,
        policy: &dyn Policy,
        rng: &mut dyn RngCore,
        skip: &HashSet<String>,
        clock: &Clock,
    ) -> Option<(String, Vec<Effect>)> {
        let serial = self.next_free(skip, clock.unix_ms)?;
        let mut effects = Vec::new();
        let (robots, free_index) = self.robot_states(&serial);
        let queue: Vec<Task> = self
            .queue
            .values()
            .take(self.settings.visible_queue.max(1))
            .filter_map(|id| self.orders.get(id).map(|e| e.task))
            .collect();
        let request = AllocationRequest {
            time: self.fleet_time_s(clock),
            free_robot: free_index,
            robots: &robots,
            queue: &queue,
            nav: &*self.nav,
            extent: (self.layout.width(), self.layout.height()),
        };
        let choice = match policy.choose(&request, rng) {
            Ok(c) if c.index < queue.len() => c,
            Ok(c) => {
                effects.push(no_decision(
                    &serial,
                    &format!("the policy chose task index {} of {}", c.index, queue.len()),
                ));
                return Some((serial, effects));
            }
            Err(PolicyError::NoReachableTask { .. }) => {
                effects.push(no_decision(&serial, "no queued pickup is reachable from its cell"));
                return Some((serial, effects));
            }
            Err(e) => {
                effects.push(no_decision(&serial, &e.to_string()));
                return Some((serial, effects));
            }
        };
        let task = queue[choice.index];
        let from = robots[free_index].position;
        match self.assign(&serial, task, from, clock) {
            Ok(mut assigned) => effects.append(&mut assigned),
            Err(reason) => effects.push(no_decision(&serial, &reason)),
        }
        Some((serial, effects))
    }

    fn assign(
        &mut self,
        serial: &str,
        task: Task,
        from: Cell,
        clock: &Clock,
    ) -> Result<Vec<Effect>, String> {
        let transport = self
            .queue
            .iter()
            .find(|(_, id)| self.orders.get(*id).is_some_and(|e| e.task.id == task.id))
            .map(|(seq, id)| (*seq, id.clone()))
            .ok_or("the chosen task is not queued")?;
        let to_pickup = self
            .nav
            .field(task.origin)
            .and_then(|f| f.path_from(from))
            .ok_or_else(|| format!("no path from {from} to the pickup {}", task.origin))?;
        let to_drop = self
            .nav
            .field(task.destination)
            .and_then(|f| f.path_from(task.origin))
            .ok_or_else(|| {
                format!("no path from the pickup {} to the drop {}", task.origin, task.destination)
            })?;
        // Nodes where the course turns, as the simulator's robots steer (a node per cell with
        // radius 0): fewer, straighter legs than the grid's staircase.
        let r = self.settings.smooth_radius_cells;
        let (to_pickup, to_drop) = if r > 0.0 {
            (smooth(&self.layout, &to_pickup, r), smooth(&self.layout, &to_drop, r))
        } else {
            (to_pickup, to_drop)
        };
        let k = self.nav.distance(from, task.origin).unwrap_or(0.0);
        let entry = self.orders.get_mut(&transport.1).ok_or("the chosen order is gone")?;
        let attempt = entry.order.attempts + 1;
        let order_id = format!("{}-{attempt}", entry.order.id);
        let v = self.vehicles.get_mut(serial).ok_or("the vehicle is gone")?;
        let header = v.order_headers.next_id();
        let order = build_order(
            &v.id,
            &Transport {
                order_id: &order_id,
                path_to_pickup: &to_pickup,
                path_to_drop: &to_drop,
                pick_duration_s: self.settings.pick_duration_s,
                drop_duration_s: self.settings.drop_duration_s,
            },
            &self.frame,
            header,
            &clock.stamp,
        )
        .map_err(|e| format!("the order cannot be built: {e}"))?;
        let topic = Topic::with_interface(
            &self.settings.interface,
            &self.settings.major_version,
            &v.id,
            Subtopic::Order,
        )
        .map_err(|e| e.to_string())?;
        let json = order.to_json();
        let course = Course::of(&order, &self.frame);
        v.job = Some(Job {
            transport: transport.1.clone(),
            order,
            seen: false,
            last_sent_ms: clock.unix_ms,
            resends: 0,
            progress: (u32::MAX, 0),
            progress_ms: clock.unix_ms,
            course,
        });
        self.queue.remove(&transport.0);
        entry.order.status = TransportStatus::Assigned;
        entry.order.vehicle = Some(serial.to_owned());
        entry.order.vda_order_id = Some(order_id);
        entry.order.attempts = attempt;
        entry.order.assigned_at_ms = Some(clock.unix_ms);
        entry.order.picked_at_ms = None;
        entry.order.ttd_s = None;
        Ok(vec![
            Effect::Save(stored(entry, Some(json.clone()))),
            Effect::Publish(Outgoing {
                topic: topic.to_string(),
                payload: json,
                subtopic: Subtopic::Order,
            }),
            Effect::Notice(Notice::Assigned {
                transport: transport.1,
                vehicle: serial.to_owned(),
                k,
            }),
        ])
    }

    /// The allocation request's clock, fleet seconds: the Unix time at which the adapter
    /// started plus the fleet seconds since (`time_scale` per wall second). At time scale 1
    /// it is the Unix time; faster fleets stay near it instead of multiplying the whole Unix
    /// time, which past a time scale of about 58 exceeds every service's clock limit
    /// ([`dcmrta_api::MAX_CLOCK_S`]).
    fn fleet_time_s(&self, clock: &Clock) -> f64 {
        let elapsed_ms = (clock.unix_ms - self.started_ms).max(0);
        (self.started_ms as f64 + elapsed_ms as f64 * self.settings.time_scale) / 1000.0
    }

    /// What the policy sees of every vehicle with a known cell, as the simulator's continuous
    /// modes report robots: its cell, its remaining time (the length of its order's course
    /// still ahead — to the pickup and on to the drop, or to the drop — over the top speed)
    /// and its drop cell. Vehicles busy with orders of others count by their remaining nodes.
    /// No distance field is computed here: with a thousand vehicles a field per goal would cost
    /// a second per decision. Returns the states and the index of `free`.
    fn robot_states(&self, free: &str) -> (Vec<RobotState>, usize) {
        let speed = self.settings.speed_cells_per_s.max(f64::MIN_POSITIVE);
        let mut robots = Vec::new();
        let mut free_index = 0;
        let vehicles = self.roster.iter().filter_map(|s| self.vehicles.get(s).map(|v| (s, v)));
        for (i, (serial, v)) in vehicles.enumerate() {
            let Some(cell) = v.cell else { continue };
            if serial == free {
                free_index = robots.len();
            }
            let destination = v
                .job
                .as_ref()
                .and_then(|j| self.orders.get(&j.transport))
                .map(|e| e.task.destination);
            let remaining = match (&v.job, v.state.as_ref()) {
                (Some(job), state) => job.course.remaining(cell, state, &job.order.order_id),
                (None, _) if serial == free => 0.0,
                (None, state) => state.map_or(0, |s| s.node_states.len()) as f64,
            };
            robots.push(RobotState {
                id: u32::try_from(i).unwrap_or(u32::MAX),
                position: cell,
                remaining_time: (remaining / speed).min(dcmrta_api::MAX_REMAINING_TIME),
                destination,
            });
        }
        (robots, free_index)
    }
}

/// The natural-order key of a serial number: digit runs compare as numbers.
fn natural(serial: &str) -> Vec<(bool, u64, &str)> {
    let mut key = Vec::new();
    let mut rest = serial;
    while !rest.is_empty() {
        let digits = rest.bytes().take_while(u8::is_ascii_digit).count();
        let len = if digits > 0 {
            digits
        } else {
            rest.bytes().take_while(|b| !b.is_ascii_digit()).count()
        };
        let (run, tail) = rest.split_at(len);
        // Digit runs too long for u64 compare by text after the saturated value.
        key.push((digits > 0, if digits > 0 { run.parse().unwrap_or(u64::MAX) } else { 0 }, run));
        rest = tail;
    }
    key
}

fn no_decision(serial: &str, reason: &str) -> Effect {
    Effect::Notice(Notice::NoDecision { vehicle: serial.to_owned(), reason: reason.to_owned() })
}

fn stored(e: &Entry, vda_order: Option<String>) -> Stored {
    Stored { order: e.order.clone(), seq: e.seq, vda_order }
}

fn task_of(order: &TransportOrder, seq: u64) -> Task {
    Task {
        id: seq,
        origin: Cell::new(order.pickup.x, order.pickup.y),
        destination: Cell::new(order.drop.x, order.drop.y),
    }
}

/// Errors by which a vehicle refuses an order (the spec's `orderError`, `orderUpdateError`,
/// `noRouteError`, `validationError`).
fn is_order_error(error_type: &str) -> bool {
    matches!(error_type, "orderError" | "orderUpdateError" | "noRouteError" | "validationError")
}

#[cfg(test)]
mod tests;

#[cfg(test)]
mod loop_tests;
