//! The mock fleet: N vehicles on one layout, sharing one ORCA world, taking orders and instant
//! actions by VDA 5050 2.1.0 rules and reporting `State`s.
//!
//! Motion is the simulator's A*+ORCA (`dcmrta_sim::motion`): cells and seconds, radius
//! 0.4 cells, top speed 1 cell/s, steps of 0.25 s. The order's nodes are the waypoints: a
//! vehicle heads for the next node at top speed, passes a node when within its tolerance (the
//! node's `allowedDeviationXY`, else half a cell) and the way on is clear, and slows to stop on a
//! node with actions or at the end of the base. Idle vehicles make way for busy ones, as the
//! simulator's robots do, so that a parked vehicle cannot block an aisle for good.
//!
//! Stuck recovery is the simulator's too ([`Progress`]): a driving vehicle whose distance to
//! its next node has not shrunk by half a cell for the motion's `stuck_after` seconds is stuck.
//! Inside the node's cell it counts as there (another vehicle keeps it from the centre);
//! otherwise it wanders for [`WANDER_FOR`](dcmrta_sim::motion::WANDER_FOR) seconds in a
//! direction drawn from the fleet's seed, then heads for the node again. Unlike the
//! simulator's robots it cannot re-plan: its nodes are the order's. A vehicle that does not
//! drive (paused, in an error, stalled, running actions) is never stuck, and its wait for
//! progress starts afresh when it drives again.
//!
//! Everything follows from the layout, the seed (the simulator's start cells and the wander
//! directions) and the messages given: no clock, so the same calls give the same states.

use dcmrta_layout::{Cell, Layout};
use dcmrta_orca::{Simulator, Vector};
use dcmrta_sim::config::start_cells;
use dcmrta_sim::motion::{Progress, follow_course, make_way, orca_simulator, segment_clear};
use dcmrta_sim::rng::{Stream, StreamRng, stream};
use dcmrta_sim::{MotionConfig, MotionMode, SimError};
use dcmrta_vda5050::{
    ActionStatus, AgvPosition, BatteryState, EStop, ErrorLevel, ErrorReference, Header,
    InstantActions, MapFrame, Node, OperatingMode, Order, PROTOCOL_VERSION, SafetyState, State,
    Subtopic, Timestamp, TopicError, VehicleError, VehicleId, Velocity,
};

use crate::fault::{Fault, FaultKind};
use crate::vehicle::{
    INJECTED_FAULT, NO_ORDER_TO_CANCEL, ORDER_ERROR, ORDER_UPDATE_ERROR, Refusal, Target,
    UNKNOWN_ACTION, VALIDATION_ERROR, Vehicle,
};

/// A stop is reached this close to its node, in cells: the vehicle slows onto the node, so it
/// gets there unless something stands in the way.
const STOP_TOLERANCE: f64 = 0.05;
/// Slower than this (cells/s) the vehicle stands: within the goal tolerance of a stop that
/// something keeps it from, it counts as there, as the simulator's stuck robots do.
const STANDSTILL: f64 = 0.01;
/// How far, in cells, the first node of a new order may be from the vehicle.
const FIRST_NODE_REACH: f64 = 1.0;
/// Battery drain in percent per simulated second while driving and while standing: a full
/// charge lasts about 5.5 h of driving.
const DRAIN_DRIVING: f64 = 0.005;
const DRAIN_STANDING: f64 = 0.001;

/// What a mock fleet is made of.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetConfig {
    /// The vehicles' manufacturer (topics and headers).
    pub manufacturer: String,
    /// How many vehicles: serial numbers `agv-1` … `agv-N`.
    pub count: usize,
    /// The seed of the start cells (the simulator's `start_cells`).
    pub seed: u64,
    /// Seconds a `pick` or `drop` takes when it has no `duration` parameter.
    pub action_duration_s: f64,
    /// Radius, speed, time step and tolerances: the simulator's A*+ORCA defaults.
    pub motion: MotionConfig,
}

impl FleetConfig {
    /// `count` vehicles of `manufacturer` started from `seed`, actions of 1 s, the simulator's
    /// ORCA motion.
    pub fn new(manufacturer: &str, count: usize, seed: u64) -> Self {
        Self {
            manufacturer: manufacturer.to_owned(),
            count,
            seed,
            action_duration_s: 1.0,
            motion: MotionConfig::new(MotionMode::Orca),
        }
    }
}

/// A fleet that cannot be built, or a fault that names no vehicle of it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AgvsError {
    /// A parameter is out of range.
    #[error("invalid mock fleet: {0}")]
    Config(String),
    /// The layout cannot hold the vehicles, or ORCA refused a parameter.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The manufacturer cannot stand in a topic.
    #[error(transparent)]
    Topic(#[from] TopicError),
    /// A fault names a vehicle the fleet does not have.
    #[error("fault {fault}: the fleet has no vehicle {serial:?} (it has agv-1 … agv-{count})")]
    UnknownVehicle {
        /// The fault, as text.
        fault: String,
        /// The serial number it names.
        serial: String,
        /// The fleet's size.
        count: usize,
    },
}

/// Something a vehicle did or had happen to it that its `state` should tell at once.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// The vehicle's index (serial number `agv-{vehicle + 1}`).
    pub vehicle: usize,
    /// What happened.
    pub kind: EventKind,
}

/// What happened to a vehicle.
#[derive(Debug, Clone, PartialEq)]
pub enum EventKind {
    /// A new order was taken.
    OrderAccepted {
        /// Its id.
        order_id: String,
    },
    /// An update of the current order was taken.
    OrderUpdated {
        /// The order's id.
        order_id: String,
        /// The update's id.
        order_update_id: u32,
    },
    /// An order update already known came again and was ignored, as the spec says.
    OrderDuplicate {
        /// The order's id.
        order_id: String,
        /// The update's id.
        order_update_id: u32,
    },
    /// An order was refused; the state's `errors` say why.
    OrderRejected {
        /// Its id.
        order_id: String,
        /// The error type reported.
        error_type: &'static str,
        /// Why.
        reason: String,
    },
    /// A node was reached.
    NodeReached {
        /// Its id.
        node_id: String,
        /// Its sequence id.
        sequence_id: u32,
    },
    /// An action changed state.
    ActionChanged {
        /// Its id.
        action_id: String,
        /// Its new state.
        status: ActionStatus,
    },
    /// The order has no nodes and no actions left.
    OrderFinished {
        /// Its id.
        order_id: String,
    },
    /// A `stateRequest` asked for a state now.
    StateRequested,
    /// A message could not be read; the state's `errors` say which.
    MessageRejected {
        /// Why.
        reason: String,
    },
    /// A fault started.
    FaultStarted(FaultKind),
    /// A fault ended.
    FaultEnded(FaultKind),
}

/// A fault on the fleet's schedule.
#[derive(Debug, Clone)]
struct Scheduled {
    vehicle: usize,
    fault: Fault,
    started: bool,
    ended: bool,
}

/// A vehicle's progress towards the node it drives to, for stuck recovery.
#[derive(Debug, Clone)]
struct Recovery {
    /// The sequence id of the node progress is counted towards; `None` when the vehicle did not
    /// drive in the last step or has just reached a node, so that the count starts afresh.
    towards: Option<u32>,
    progress: Progress,
}

/// N mock VDA 5050 vehicles on one layout (see the [module doc](self)).
pub struct MockFleet {
    layout: Layout,
    frame: MapFrame,
    config: FleetConfig,
    orca: Simulator,
    vehicles: Vec<Vehicle>,
    /// By vehicle index, as `vehicles`.
    recovery: Vec<Recovery>,
    /// Draws the directions stuck vehicles wander in: the simulator's stream for it, so that
    /// the fleet's seed fixes them.
    wander_rng: StreamRng,
    faults: Vec<Scheduled>,
    steps: u64,
}

impl MockFleet {
    /// `config.count` vehicles at the simulator's seeded start cells on `layout`, reporting
    /// positions through `frame` (which must be the layout's grid).
    pub fn new(layout: Layout, frame: MapFrame, config: FleetConfig) -> Result<Self, AgvsError> {
        if config.count == 0 {
            return Err(AgvsError::Config("at least one vehicle is needed".into()));
        }
        if frame.size() != (layout.width(), layout.height()) {
            return Err(AgvsError::Config(format!(
                "the map frame is {:?} cells, the layout {}x{}",
                frame.size(),
                layout.width(),
                layout.height()
            )));
        }
        if !(config.action_duration_s.is_finite() && config.action_duration_s >= 0.0) {
            return Err(AgvsError::Config(format!(
                "the action duration must be a non-negative number of seconds, not {}",
                config.action_duration_s
            )));
        }
        let starts = start_cells(&layout, config.count, config.seed)?;
        let orca = orca_simulator(&layout, &starts, &config.motion)?;
        let vehicles = starts
            .iter()
            .enumerate()
            .map(|(i, &cell)| {
                let id = VehicleId::new(&config.manufacturer, &format!("agv-{}", i + 1))?;
                Ok(Vehicle::new(id, dcmrta_sim::motion::centre(cell)))
            })
            .collect::<Result<Vec<_>, TopicError>>()?;
        let recovery = vec![Recovery { towards: None, progress: Progress::new() }; vehicles.len()];
        let wander_rng = stream(config.seed, Stream::Noise);
        Ok(Self {
            layout,
            frame,
            config,
            orca,
            vehicles,
            recovery,
            wander_rng,
            faults: Vec::new(),
            steps: 0,
        })
    }

    /// How many vehicles.
    pub fn len(&self) -> usize {
        self.vehicles.len()
    }

    /// Whether the fleet has no vehicles (never: a fleet has at least one).
    pub fn is_empty(&self) -> bool {
        self.vehicles.is_empty()
    }

    /// Vehicle `i`'s identity.
    pub fn vehicle_id(&self, i: usize) -> &VehicleId {
        &self.vehicles[i].id
    }

    /// The index of the vehicle with `serial_number`.
    pub fn index_of(&self, serial_number: &str) -> Option<usize> {
        self.vehicles.iter().position(|v| v.id.serial_number() == serial_number)
    }

    /// The map frame positions are reported in.
    pub fn frame(&self) -> &MapFrame {
        &self.frame
    }

    /// Simulated seconds since the start.
    pub fn now(&self) -> f64 {
        self.steps as f64 * self.config.motion.time_step
    }

    /// The simulated seconds one [`step`](Self::step) advances.
    pub fn time_step(&self) -> f64 {
        self.config.motion.time_step
    }

    /// Whether vehicle `i` is connected (not in a `disconnect` fault).
    pub fn is_online(&self, i: usize) -> bool {
        self.vehicles[i].online
    }

    /// The grid cell vehicle `i`'s centre is in.
    pub fn cell(&self, i: usize) -> Cell {
        cell_of(self.vehicles[i].pos)
    }

    /// Puts `fault` on the schedule; it starts at the first step at or after its time.
    pub fn schedule(&mut self, fault: Fault) -> Result<(), AgvsError> {
        let vehicle =
            self.index_of(&fault.serial_number).ok_or_else(|| AgvsError::UnknownVehicle {
                fault: fault.to_string(),
                serial: fault.serial_number.clone(),
                count: self.vehicles.len(),
            })?;
        self.faults.push(Scheduled { vehicle, fault, started: false, ended: false });
        Ok(())
    }

    /// Vehicle `i` receives `order` (see the crate doc for the rules it is taken by).
    pub fn receive_order(&mut self, i: usize, order: &Order) -> Vec<Event> {
        let kind = match self.take_order(i, order) {
            Ok(kind) => kind,
            Err(refusal) => {
                self.vehicles[i].warn(&refusal);
                EventKind::OrderRejected {
                    order_id: order.order_id.clone(),
                    error_type: refusal.error_type,
                    reason: refusal.reason,
                }
            }
        };
        vec![Event { vehicle: i, kind }]
    }

    fn take_order(&mut self, i: usize, order: &Order) -> Result<EventKind, Refusal> {
        let v = &self.vehicles[i];
        let references = vec![
            ErrorReference::new("orderId", &order.order_id),
            ErrorReference::new("orderUpdateId", &order.order_update_id.to_string()),
        ];
        let refuse = |error_type, reason: String| Refusal {
            error_type,
            reason,
            references: references.clone(),
        };
        let order_id = order.order_id.clone();
        if !v.order_id.is_empty() && order.order_id == v.order_id {
            if order.order_update_id < v.order_update_id {
                return Err(refuse(
                    ORDER_UPDATE_ERROR,
                    format!(
                        "update {} of order {:?} is older than update {} the vehicle has",
                        order.order_update_id, order.order_id, v.order_update_id
                    ),
                ));
            }
            if order.order_update_id == v.order_update_id {
                let order_update_id = order.order_update_id;
                return Ok(EventKind::OrderDuplicate { order_id, order_update_id });
            }
            let targets = self.targets(order).map_err(|r| refuse(ORDER_UPDATE_ERROR, r))?;
            // The update must go on from the current base's last node (the decision point):
            // the last released node ahead, or the node last reached.
            let v = &mut self.vehicles[i];
            let decision = v
                .nodes
                .iter()
                .rev()
                .find(|t| t.node.released)
                .map(|t| (t.node.node_id.clone(), t.node.sequence_id))
                .unwrap_or_else(|| (v.last_node_id.clone(), v.last_node_sequence_id));
            let first = &order.nodes[0];
            if (first.node_id.clone(), first.sequence_id) != decision {
                return Err(refuse(
                    ORDER_UPDATE_ERROR,
                    format!(
                        "the update starts at node {:?} (sequence {}), not at the base's end {:?} (sequence {})",
                        first.node_id, first.sequence_id, decision.0, decision.1
                    ),
                ));
            }
            v.nodes.retain(|t| t.node.released);
            v.edges.retain(|e| e.released);
            v.order_update_id = order.order_update_id;
            v.order_active = true;
            v.extend_order(targets.into_iter().skip(1).collect(), &order.edges);
            let order_update_id = order.order_update_id;
            return Ok(EventKind::OrderUpdated { order_id, order_update_id });
        }
        if !v.is_free() {
            return Err(refuse(
                ORDER_ERROR,
                format!(
                    "the vehicle is still busy with order {:?} ({} nodes left)",
                    v.order_id,
                    v.nodes.len()
                ),
            ));
        }
        let targets = self.targets(order).map_err(|r| refuse(ORDER_ERROR, r))?;
        let v = &mut self.vehicles[i];
        let away = (targets[0].at - v.pos).norm();
        if away > FIRST_NODE_REACH {
            return Err(refuse(
                ORDER_ERROR,
                format!(
                    "the first node {:?} is {away:.2} cells from the vehicle, more than {FIRST_NODE_REACH}",
                    order.nodes[0].node_id
                ),
            ));
        }
        v.start_order(&order.order_id, order.order_update_id, targets, &order.edges);
        Ok(EventKind::OrderAccepted { order_id })
    }

    /// The order's nodes as targets on this layout, or why they cannot be driven.
    fn targets(&self, order: &Order) -> Result<Vec<Target>, String> {
        let nodes = &order.nodes;
        let Some(first) = nodes.first() else { return Err("the order has no nodes".into()) };
        if !first.released {
            return Err("the first node is not released".into());
        }
        if nodes.windows(2).any(|w| w[0].sequence_id >= w[1].sequence_id) {
            return Err("the nodes are not in sequence order".into());
        }
        if nodes.windows(2).any(|w| !w[0].released && w[1].released) {
            return Err("a released node follows an unreleased one".into());
        }
        if order.edges.len() + 1 != nodes.len() {
            return Err(format!(
                "{} nodes need {} edges, not {}",
                nodes.len(),
                nodes.len() - 1,
                order.edges.len()
            ));
        }
        for (k, edge) in order.edges.iter().enumerate() {
            let (from, to) = (&nodes[k], &nodes[k + 1]);
            if edge.start_node_id != from.node_id || edge.end_node_id != to.node_id {
                return Err(format!(
                    "edge {:?} joins {:?} to {:?}, not {:?} to {:?}",
                    edge.edge_id, edge.start_node_id, edge.end_node_id, from.node_id, to.node_id
                ));
            }
        }
        let targets = nodes.iter().map(|n| self.target(n)).collect::<Result<Vec<_>, _>>()?;
        let r = self.config.motion.agent.radius;
        for w in targets.windows(2) {
            if !segment_clear(&self.layout, w[0].at, w[1].at, r) {
                return Err(format!(
                    "no straight way clear of walls from node {:?} to node {:?}",
                    w[0].node.node_id, w[1].node.node_id
                ));
            }
        }
        Ok(targets)
    }

    fn target(&self, node: &Node) -> Result<Target, String> {
        let Some(p) = &node.node_position else {
            return Err(format!("node {:?} has no position", node.node_id));
        };
        if p.map_id != self.frame.map_id() {
            return Err(format!(
                "node {:?} is on map {:?}, the vehicle on map {:?}",
                node.node_id,
                p.map_id,
                self.frame.map_id()
            ));
        }
        let cell =
            self.frame.cell_at(p.x, p.y).map_err(|e| format!("node {:?}: {e}", node.node_id))?;
        if !self.layout.in_main_area(cell) {
            return Err(format!("node {:?} is on {cell}, not a free reachable cell", node.node_id));
        }
        let (x, y) = self.frame.map_to_grid(p.x, p.y);
        let tolerance = p
            .allowed_deviation_xy
            .filter(|d| d.is_finite() && *d > 0.0)
            .map_or(self.config.motion.waypoint_tolerance, |d| d / self.frame.cell_size_m());
        Ok(Target { node: node.clone(), at: Vector::new(x, y), tolerance })
    }

    /// Vehicle `i` receives instant actions: `cancelOrder`, `startPause`, `stopPause` and
    /// `stateRequest` are carried out; any other fails, with a WARNING.
    pub fn receive_instant_actions(&mut self, i: usize, message: &InstantActions) -> Vec<Event> {
        let mut kinds = Vec::new();
        let v = &mut self.vehicles[i];
        for action in &message.actions {
            let done = |v: &mut Vehicle, kinds: &mut Vec<EventKind>, status, why: Option<&str>| {
                v.set_action(action, status, why);
                kinds
                    .push(EventKind::ActionChanged { action_id: action.action_id.clone(), status });
            };
            match action.action_type.as_str() {
                "cancelOrder" => cancel(v, action, &mut kinds),
                "startPause" => {
                    v.paused = true;
                    done(v, &mut kinds, ActionStatus::Finished, None);
                }
                "stopPause" => {
                    v.paused = false;
                    done(v, &mut kinds, ActionStatus::Finished, None);
                }
                "stateRequest" => {
                    done(v, &mut kinds, ActionStatus::Finished, None);
                    kinds.push(EventKind::StateRequested);
                }
                other => {
                    let why =
                        format!("the mock vehicle does not know the instant action {other:?}");
                    v.warn(&Refusal {
                        error_type: UNKNOWN_ACTION,
                        reason: why.clone(),
                        references: vec![
                            ErrorReference::new("actionId", &action.action_id),
                            ErrorReference::new("actionType", other),
                        ],
                    });
                    done(v, &mut kinds, ActionStatus::Failed, Some(&why));
                }
            }
        }
        kinds.into_iter().map(|kind| Event { vehicle: i, kind }).collect()
    }

    /// Vehicle `i` got a message on `subtopic` it could not read: a WARNING in its state.
    pub fn reject_message(&mut self, i: usize, subtopic: Subtopic, reason: &str) -> Vec<Event> {
        let reason = format!("unreadable {subtopic} message: {reason}");
        self.vehicles[i].warn(&Refusal {
            error_type: VALIDATION_ERROR,
            reason: reason.clone(),
            references: vec![ErrorReference::new("topic", subtopic.as_str())],
        });
        vec![Event { vehicle: i, kind: EventKind::MessageRejected { reason } }]
    }

    /// Advances the fleet by one time step: faults start and end, vehicles move (ORCA among
    /// them and the walls), reach nodes, run actions and finish orders. Returns what happened,
    /// by vehicle index.
    pub fn step(&mut self) -> Vec<Event> {
        let now = self.now();
        let mut events = Vec::new();
        self.apply_faults(now, &mut events);
        let dt = self.config.motion.time_step;
        let motion = &self.config.motion;
        let courses: Vec<Option<Vec<Vector>>> = self
            .vehicles
            .iter()
            .map(|v| (v.has_way() && v.may_move()).then(|| v.course()))
            .collect();
        let busy: Vec<Vector> = self
            .vehicles
            .iter()
            .zip(&courses)
            .filter(|(_, c)| c.is_some())
            .map(|(v, _)| v.pos)
            .collect();
        for (i, (v, course)) in self.vehicles.iter().zip(&courses).enumerate() {
            let r = &mut self.recovery[i];
            // Progress is counted per node and only while driving: a vehicle held by an action,
            // a pause or a fault was not stuck, and must not count as stuck once it drives on.
            let towards = course.as_ref().and_then(|_| v.nodes.front()).map(|t| t.node.sequence_id);
            if towards.is_some() && r.towards != towards {
                r.progress.restart(now);
            }
            r.towards = towards;
            let pref = match course {
                Some(course) => r.progress.steer(
                    follow_course(&self.layout, motion, v.pos, course, &mut 0),
                    now,
                    motion.agent.max_speed,
                ),
                None if v.is_free() && v.may_move() => make_way(
                    v.pos,
                    busy.iter().copied(),
                    motion.agent.radius,
                    motion.agent.max_speed,
                ),
                None => Vector::zeros(),
            };
            // Indices match (one agent per vehicle) and the velocity is finite.
            self.orca.set_pref_velocity(i, pref).expect("one ORCA agent per vehicle");
        }
        self.orca.step();
        self.steps += 1;
        let default_duration_s = self.config.action_duration_s;
        for (i, v) in self.vehicles.iter_mut().enumerate() {
            let pos = self.orca.position(i);
            let velocity = self.orca.velocity(i);
            let moved = (pos - v.pos).norm();
            v.pos = pos;
            v.velocity = velocity;
            v.distance_since_last_node += moved;
            v.omega = 0.0;
            if velocity.norm() > STANDSTILL {
                let heading = MapFrame::heading(velocity.x, velocity.y);
                let turn = (heading - v.heading + std::f64::consts::PI)
                    .rem_euclid(std::f64::consts::TAU)
                    - std::f64::consts::PI;
                v.omega = turn / dt;
                v.heading = heading;
            }
            let drain = if moved > 0.0 { DRAIN_DRIVING } else { DRAIN_STANDING };
            v.battery = (v.battery - drain * dt).max(0.0);
            let mut kinds = Vec::new();
            v.run_actions(dt, default_duration_s, &mut kinds);
            let r = &mut self.recovery[i];
            let stuck = r.towards.is_some() && {
                let next = v.nodes.front().map_or(v.pos, |t| t.at);
                r.progress.note((next - v.pos).norm(), now, motion.stuck_after)
            };
            reach_nodes(v, &self.layout, motion, stuck, &mut kinds);
            if kinds.iter().any(|k| matches!(k, EventKind::NodeReached { .. })) {
                r.towards = None;
            } else if stuck {
                r.progress.wander(now, &mut self.wander_rng);
            }
            v.run_actions(0.0, default_duration_s, &mut kinds);
            v.settle_order(&mut kinds);
            events.extend(kinds.into_iter().map(|kind| Event { vehicle: i, kind }));
        }
        events
    }

    fn apply_faults(&mut self, now: f64, events: &mut Vec<Event>) {
        for s in &mut self.faults {
            let v = &mut self.vehicles[s.vehicle];
            let kind = s.fault.kind;
            if !s.started && now >= s.fault.at_s {
                s.started = true;
                set_fault(v, kind, true);
                events.push(Event { vehicle: s.vehicle, kind: EventKind::FaultStarted(kind) });
            }
            let over = s.fault.for_s.is_some_and(|d| now >= s.fault.at_s + d);
            if s.started && !s.ended && over {
                s.ended = true;
                set_fault(v, kind, false);
                events.push(Event { vehicle: s.vehicle, kind: EventKind::FaultEnded(kind) });
            }
        }
    }

    /// Vehicle `i`'s `state`, with the next header id of its state topic and `timestamp`
    /// (the caller's clock).
    pub fn state(&mut self, i: usize, timestamp: &Timestamp) -> State {
        let size = self.frame.cell_size_m();
        let v = &mut self.vehicles[i];
        let header_id = v.headers.next_id();
        let (x, y) = self.frame.grid_to_map(v.pos.x, v.pos.y);
        let speed = v.velocity.norm();
        State {
            header: Header {
                header_id,
                timestamp: timestamp.as_str().to_owned(),
                version: PROTOCOL_VERSION.to_owned(),
                manufacturer: v.id.manufacturer().to_owned(),
                serial_number: v.id.serial_number().to_owned(),
            },
            order_id: v.order_id.clone(),
            order_update_id: v.order_update_id,
            zone_set_id: None,
            last_node_id: v.last_node_id.clone(),
            last_node_sequence_id: v.last_node_sequence_id,
            node_states: v.node_states(),
            edge_states: v.edge_states(),
            // A stalled vehicle claims to drive: that is the fault.
            driving: speed > STANDSTILL || (v.stalled && v.has_way()),
            paused: Some(v.paused),
            new_base_request: Some(false),
            distance_since_last_node: Some(v.distance_since_last_node * size),
            agv_position: Some(AgvPosition {
                x,
                y,
                theta: v.heading,
                map_id: self.frame.map_id().to_owned(),
                position_initialized: true,
            }),
            velocity: Some(Velocity {
                vx: Some(speed * size),
                vy: Some(0.0),
                omega: Some(v.omega),
            }),
            loads: Some(v.loads.clone()),
            action_states: v.action_states.clone(),
            battery_state: BatteryState { battery_charge: v.battery, charging: false },
            operating_mode: OperatingMode::Automatic,
            errors: v.errors.clone(),
            safety_state: SafetyState { e_stop: EStop::None, field_violation: false },
        }
    }
}

/// Passes the nodes the vehicle is at: pass-through nodes within their tolerance once the way
/// on is clear (the rule by which `follow_course` moves on), stops when on them. A `stuck`
/// vehicle inside the cell of the node it drives to counts as there, as the simulator's stuck
/// robots do in their goal cell.
fn reach_nodes(
    v: &mut Vehicle,
    layout: &Layout,
    motion: &MotionConfig,
    stuck: bool,
    kinds: &mut Vec<EventKind>,
) {
    let mut first = true;
    while v.has_way() {
        let Some(t) = v.nodes.front() else { break };
        let d = (t.at - v.pos).norm();
        let stop = v.is_stop(0);
        let reached = if first && stuck && cell_of(t.at) == cell_of(v.pos) {
            true
        } else if stop {
            d <= STOP_TOLERANCE || (d <= motion.goal_tolerance && v.velocity.norm() < STANDSTILL)
        } else {
            d < t.tolerance
                && v.nodes
                    .get(1)
                    .is_none_or(|n| segment_clear(layout, v.pos, n.at, motion.agent.radius))
        };
        if !reached {
            break;
        }
        first = false;
        v.reach_front(kinds);
        if stop {
            break;
        }
    }
}

/// The grid cell of a point of the main area (grid coordinates, cells, y down).
fn cell_of(p: Vector) -> Cell {
    // Centres and nodes stay on the grid (walls enclose the main area), so the floors are in
    // range.
    Cell::new(p.x.max(0.0).floor() as u32, p.y.max(0.0).floor() as u32)
}

/// `cancelOrder`: stop at the next node (at once if standing on one), fail what is left of the
/// order, and finish the cancel once stopped.
fn cancel(v: &mut Vehicle, action: &dcmrta_vda5050::Action, kinds: &mut Vec<EventKind>) {
    if !v.order_active {
        let why = "there is no order to cancel";
        v.warn(&Refusal {
            error_type: NO_ORDER_TO_CANCEL,
            reason: why.into(),
            references: vec![ErrorReference::new("actionId", &action.action_id)],
        });
        v.set_action(action, ActionStatus::Failed, Some(why));
        kinds.push(EventKind::ActionChanged {
            action_id: action.action_id.clone(),
            status: ActionStatus::Failed,
        });
        return;
    }
    v.set_action(action, ActionStatus::Running, None);
    kinds.push(EventKind::ActionChanged {
        action_id: action.action_id.clone(),
        status: ActionStatus::Running,
    });
    let on_node = !v.has_way();
    v.cancelling = Some(action.action_id.clone());
    v.fail_open_actions("cancelled", kinds);
    if on_node {
        v.nodes.clear();
    } else {
        // Drive on to the next node only, doing nothing there.
        v.nodes.truncate(1);
        if let Some(next) = v.nodes.front_mut() {
            next.node.actions.clear();
        }
        let keep = v.nodes.front().map_or(0, |t| t.node.sequence_id);
        v.edges.retain(|e| e.sequence_id < keep);
    }
    v.settle_order(kinds);
}

fn set_fault(v: &mut Vehicle, kind: FaultKind, on: bool) {
    match kind {
        FaultKind::Disconnect => v.online = !on,
        FaultKind::Stall => v.stalled = on,
        FaultKind::Error => {
            v.fatal = on;
            v.errors.retain(|e| e.error_type != INJECTED_FAULT);
            if on {
                v.errors.push(VehicleError {
                    error_type: INJECTED_FAULT.to_owned(),
                    error_level: ErrorLevel::Fatal,
                    error_references: Vec::new(),
                    error_description: Some(
                        "a fault injected into the mock vehicle: it stands still until cleared"
                            .into(),
                    ),
                });
            }
        }
    }
}
