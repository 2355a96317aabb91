//! One mock vehicle's protocol state: its order (nodes and edges still ahead), the actions it
//! runs, its errors, loads and battery, and the `State` message made of them. Motion is the
//! fleet's ([`crate::fleet`]); this module only hears where the vehicle is.

use std::collections::VecDeque;

use dcmrta_orca::Vector;
use dcmrta_vda5050::order::{DROP, DURATION_KEY, PICK};
use dcmrta_vda5050::{
    Action, ActionState, ActionStatus, Edge, EdgeState, ErrorLevel, ErrorReference, HeaderCounter,
    Load, Node, NodeState, ParameterValue, VehicleError, VehicleId,
};

use crate::fleet::EventKind;

/// The error type of an order refused as a whole (off the map, not where the vehicle is, the
/// vehicle still busy): the spec's `orderError`.
pub const ORDER_ERROR: &str = "orderError";
/// The error type of an order update refused (an older update, or one that does not continue
/// the current base): the spec's `orderUpdateError`.
pub const ORDER_UPDATE_ERROR: &str = "orderUpdateError";
/// The error type of a `cancelOrder` with no order to cancel: the spec's `noOrderToCancel`.
pub const NO_ORDER_TO_CANCEL: &str = "noOrderToCancel";
/// The error type of a message on `order` or `instantActions` that could not be read.
pub const VALIDATION_ERROR: &str = "validationError";
/// The error type of an instant action the mock does not know.
pub const UNKNOWN_ACTION: &str = "unknownActionType";
/// The error type of the FATAL error an `error` fault injects.
pub const INJECTED_FAULT: &str = "injectedFault";

/// The errors an accepted order clears: they were about refused messages.
const ORDER_WARNINGS: [&str; 3] = [ORDER_ERROR, ORDER_UPDATE_ERROR, VALIDATION_ERROR];

/// A node still ahead, with where it is in grid coordinates and how close counts as passing.
#[derive(Debug, Clone)]
pub(crate) struct Target {
    /// The node as the order has it.
    pub node: Node,
    /// Its position in grid coordinates (cells, y down).
    pub at: Vector,
    /// How close, in cells, counts as passing it (stops are reached closer, see the fleet).
    pub tolerance: f64,
}

/// An action being carried out and the simulated seconds it still needs.
#[derive(Debug, Clone)]
pub(crate) struct Running {
    pub action: Action,
    pub remaining_s: f64,
}

/// A refused message: the error type, why, and what it refers to.
pub(crate) struct Refusal {
    pub error_type: &'static str,
    pub reason: String,
    pub references: Vec<ErrorReference>,
}

/// One vehicle's protocol state.
#[derive(Debug, Clone)]
pub(crate) struct Vehicle {
    pub id: VehicleId,
    /// Header ids of its `state` messages.
    pub headers: HeaderCounter,
    /// Centre, in grid coordinates (cells, y down).
    pub pos: Vector,
    /// Velocity in cells per second, grid coordinates.
    pub velocity: Vector,
    /// Heading on the map, radians counter-clockwise from x.
    pub heading: f64,
    /// Turning rate in rad/s over the last step.
    pub omega: f64,
    /// The current or last order, empty before the first.
    pub order_id: String,
    pub order_update_id: u32,
    /// Whether the order still has nodes or actions to do (or is being cancelled).
    pub order_active: bool,
    pub last_node_id: String,
    pub last_node_sequence_id: u32,
    /// Nodes not reached yet, in order.
    pub nodes: VecDeque<Target>,
    /// Edges not finished yet, in order.
    pub edges: VecDeque<Edge>,
    /// Actions of the node last reached, not started yet.
    pub pending: VecDeque<Action>,
    pub running: Option<Running>,
    /// The order's actions and the instant actions received since it came.
    pub action_states: Vec<ActionState>,
    pub paused: bool,
    /// The id of a `cancelOrder` waiting for the vehicle to reach its next node.
    pub cancelling: Option<String>,
    pub errors: Vec<VehicleError>,
    pub loads: Vec<Load>,
    /// State of charge, percent.
    pub battery: f64,
    /// Cells driven since the last node.
    pub distance_since_last_node: f64,
    pub online: bool,
    /// An `error` fault is on: it stands still, its actions do not count down.
    pub fatal: bool,
    /// A `stall` fault is on: it does not move but says it drives.
    pub stalled: bool,
}

impl Vehicle {
    /// A vehicle at `pos` with no order, a full battery, online.
    pub fn new(id: VehicleId, pos: Vector) -> Self {
        Self {
            id,
            headers: HeaderCounter::new(),
            pos,
            velocity: Vector::zeros(),
            heading: 0.0,
            omega: 0.0,
            order_id: String::new(),
            order_update_id: 0,
            order_active: false,
            last_node_id: String::new(),
            last_node_sequence_id: 0,
            nodes: VecDeque::new(),
            edges: VecDeque::new(),
            pending: VecDeque::new(),
            running: None,
            action_states: Vec::new(),
            paused: false,
            cancelling: None,
            errors: Vec::new(),
            loads: Vec::new(),
            battery: 100.0,
            distance_since_last_node: 0.0,
            online: true,
            fatal: false,
            stalled: false,
        }
    }

    /// Whether a new order may come: no nodes left, nothing running or waiting, no cancel under
    /// way (the spec's condition for accepting a new `orderId`).
    pub fn is_free(&self) -> bool {
        self.nodes.is_empty()
            && self.pending.is_empty()
            && self.running.is_none()
            && self.cancelling.is_none()
            && !self.action_states.iter().any(|a| a.action_status.is_active())
    }

    /// Whether it would drive this step if nothing held it: a released node is ahead and no
    /// action holds it on the node it is at.
    pub fn has_way(&self) -> bool {
        self.pending.is_empty()
            && self.running.is_none()
            && self.nodes.front().is_some_and(|t| t.node.released)
    }

    /// Whether it may move at all: not paused, no fatal error, not stalled.
    pub fn may_move(&self) -> bool {
        !self.paused && !self.fatal && !self.stalled
    }

    /// Whether node `k` ahead is a stop: it has actions, it ends the base, or a cancel ends the
    /// order there.
    pub fn is_stop(&self, k: usize) -> bool {
        let Some(t) = self.nodes.get(k) else { return true };
        !t.node.actions.is_empty()
            || self.cancelling.is_some()
            || self.nodes.get(k + 1).is_none_or(|n| !n.node.released)
    }

    /// The way to the next stop: the positions of the nodes ahead up to and including it.
    pub fn course(&self) -> Vec<Vector> {
        let mut course = Vec::new();
        for k in 0..self.nodes.len() {
            course.push(self.nodes[k].at);
            if self.is_stop(k) {
                break;
            }
        }
        course
    }

    /// Adds or replaces a WARNING (one per error type: the latest says what happened last).
    pub fn warn(&mut self, refusal: &Refusal) {
        self.errors.retain(|e| e.error_type != refusal.error_type);
        self.errors.push(VehicleError {
            error_type: refusal.error_type.to_owned(),
            error_level: ErrorLevel::Warning,
            error_references: refusal.references.clone(),
            error_description: Some(refusal.reason.clone()),
        });
    }

    /// Takes an order that passed the checks: its nodes and edges, all its actions WAITING.
    pub fn start_order(
        &mut self,
        order_id: &str,
        order_update_id: u32,
        targets: Vec<Target>,
        edges: &[Edge],
    ) {
        self.errors.retain(|e| !ORDER_WARNINGS.contains(&e.error_type.as_str()));
        self.order_id = order_id.to_owned();
        self.order_update_id = order_update_id;
        self.order_active = true;
        self.action_states.clear();
        self.extend_order(targets, edges);
    }

    /// Appends nodes and edges to the order, their actions WAITING.
    pub fn extend_order(&mut self, targets: Vec<Target>, edges: &[Edge]) {
        let node_actions = targets.iter().flat_map(|t| t.node.actions.iter());
        let edge_actions = edges.iter().flat_map(|e| e.actions.iter());
        for action in node_actions.chain(edge_actions) {
            self.set_action(action, ActionStatus::Waiting, None);
        }
        self.nodes.extend(targets);
        self.edges.extend(edges.iter().cloned());
    }

    /// Sets the state of `action`, adding it if new.
    pub fn set_action(&mut self, action: &Action, status: ActionStatus, result: Option<&str>) {
        let state = ActionState {
            action_id: action.action_id.clone(),
            action_type: Some(action.action_type.clone()),
            action_status: status,
            result_description: result.map(str::to_owned),
        };
        match self.action_states.iter_mut().find(|a| a.action_id == action.action_id) {
            Some(existing) => *existing = state,
            None => self.action_states.push(state),
        }
    }

    /// Sets the state of the action with `id`, if listed.
    pub fn set_status(&mut self, id: &str, status: ActionStatus, result: Option<&str>) {
        if let Some(a) = self.action_states.iter_mut().find(|a| a.action_id == id) {
            a.action_status = status;
            a.result_description = result.map(str::to_owned);
        }
    }

    /// Fails every action of the order that has not finished: running, pending and waiting.
    pub fn fail_open_actions(&mut self, why: &str, events: &mut Vec<EventKind>) {
        self.running = None;
        self.pending.clear();
        for a in &mut self.action_states {
            if a.action_status.is_active() && Some(&a.action_id) != self.cancelling.as_ref() {
                a.action_status = ActionStatus::Failed;
                a.result_description = Some(why.to_owned());
                events.push(EventKind::ActionChanged {
                    action_id: a.action_id.clone(),
                    status: ActionStatus::Failed,
                });
            }
        }
    }

    /// Notes that the node ahead was reached: it and the edge leading to it are done, its
    /// actions are next.
    pub fn reach_front(&mut self, events: &mut Vec<EventKind>) {
        let Some(target) = self.nodes.pop_front() else { return };
        let sequence_id = target.node.sequence_id;
        while self.edges.front().is_some_and(|e| e.sequence_id < sequence_id) {
            let Some(edge) = self.edges.pop_front() else { break };
            // The mock runs no actions while driving: an edge's actions fail once it is done,
            // so that none waits for ever and keeps the vehicle busy.
            for action in &edge.actions {
                let why = "the mock vehicle runs no edge actions";
                self.set_action(action, ActionStatus::Failed, Some(why));
                events.push(EventKind::ActionChanged {
                    action_id: action.action_id.clone(),
                    status: ActionStatus::Failed,
                });
            }
        }
        self.last_node_id = target.node.node_id.clone();
        self.last_node_sequence_id = sequence_id;
        self.distance_since_last_node = 0.0;
        self.pending.extend(target.node.actions);
        events.push(EventKind::NodeReached { node_id: target.node.node_id, sequence_id });
    }

    /// Counts the running action down by `dt`, finishing it when its time is up, then starts
    /// the next pending one. Nothing counts while paused or in a fatal error.
    pub fn run_actions(&mut self, dt: f64, default_duration_s: f64, events: &mut Vec<EventKind>) {
        if self.paused || self.fatal {
            return;
        }
        if let Some(running) = &mut self.running {
            running.remaining_s -= dt;
            if running.remaining_s <= 1e-9 {
                let action = running.action.clone();
                self.running = None;
                self.finish_action(&action, events);
            }
        }
        while self.running.is_none() {
            let Some(action) = self.pending.pop_front() else { break };
            match action.action_type.as_str() {
                PICK | DROP => {
                    let remaining_s = duration(&action).unwrap_or(default_duration_s);
                    self.set_action(&action, ActionStatus::Running, None);
                    events.push(EventKind::ActionChanged {
                        action_id: action.action_id.clone(),
                        status: ActionStatus::Running,
                    });
                    self.running = Some(Running { action, remaining_s });
                }
                other => {
                    let why = format!("the mock vehicle cannot {other:?}");
                    self.set_action(&action, ActionStatus::Failed, Some(&why));
                    events.push(EventKind::ActionChanged {
                        action_id: action.action_id.clone(),
                        status: ActionStatus::Failed,
                    });
                }
            }
        }
    }

    fn finish_action(&mut self, action: &Action, events: &mut Vec<EventKind>) {
        match action.action_type.as_str() {
            // One load place: a pick puts the load on it, a drop takes whatever is there off.
            PICK => {
                self.loads = vec![Load {
                    load_id: string_parameter(action, "loadId"),
                    load_type: string_parameter(action, "loadType"),
                    load_position: None,
                }];
            }
            DROP => self.loads.clear(),
            _ => {}
        }
        self.set_action(action, ActionStatus::Finished, None);
        events.push(EventKind::ActionChanged {
            action_id: action.action_id.clone(),
            status: ActionStatus::Finished,
        });
    }

    /// Ends a cancel once the vehicle stands on a node, and the order once nothing is left.
    pub fn settle_order(&mut self, events: &mut Vec<EventKind>) {
        if !self.nodes.is_empty() || !self.pending.is_empty() || self.running.is_some() {
            return;
        }
        if let Some(cancel) = self.cancelling.take() {
            self.edges.clear();
            self.set_status(&cancel, ActionStatus::Finished, None);
            events.push(EventKind::ActionChanged {
                action_id: cancel,
                status: ActionStatus::Finished,
            });
        }
        if self.order_active {
            self.order_active = false;
            self.edges.clear();
            events.push(EventKind::OrderFinished { order_id: self.order_id.clone() });
        }
    }

    /// The nodes ahead as the state lists them.
    pub fn node_states(&self) -> Vec<NodeState> {
        self.nodes
            .iter()
            .map(|t| NodeState {
                node_id: t.node.node_id.clone(),
                sequence_id: t.node.sequence_id,
                released: t.node.released,
                node_position: t.node.node_position.clone(),
            })
            .collect()
    }

    /// The edges ahead as the state lists them.
    pub fn edge_states(&self) -> Vec<EdgeState> {
        self.edges
            .iter()
            .map(|e| EdgeState {
                edge_id: e.edge_id.clone(),
                sequence_id: e.sequence_id,
                released: e.released,
            })
            .collect()
    }
}

/// An action's `duration` parameter in seconds, if it has a usable one.
fn duration(action: &Action) -> Option<f64> {
    action.action_parameters.iter().find(|p| p.key == DURATION_KEY).and_then(|p| match p.value {
        ParameterValue::Number(s) if s.is_finite() && s >= 0.0 => Some(s),
        _ => None,
    })
}

fn string_parameter(action: &Action, key: &str) -> Option<String> {
    action.action_parameters.iter().find(|p| p.key == key).and_then(|p| match &p.value {
        ParameterValue::String(s) => Some(s.clone()),
        _ => None,
    })
}
