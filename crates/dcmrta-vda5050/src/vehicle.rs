//! The adapter's view of a vehicle from its `state` (and `connection`): is it free for a new
//! task, and how far has it got with the order it was sent.

use crate::message::{
    ActionStatus, AgvPosition, ConnectionState, ErrorLevel, OperatingMode, Order, State,
};
use crate::order::{DROP, PICK};

/// Why a vehicle cannot take a new task.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BusyReason {
    /// Nodes of its order are still ahead of it.
    NodesLeft(usize),
    /// Actions are waiting, initialising, running or paused.
    ActionsActive(usize),
    /// It is not in automatic mode, so master control may not send it orders.
    Mode(OperatingMode),
    /// It reports a fatal error (its type).
    FatalError(String),
    /// Its connection is not online.
    Connection(ConnectionState),
}

/// What the adapter needs to know of a vehicle, read from one `state`.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleStatus {
    /// Its current or last order id (empty if none).
    pub order_id: String,
    /// The node it last reached.
    pub last_node_id: String,
    /// Whether it is moving.
    pub driving: bool,
    /// State of charge in percent.
    pub battery_charge: f64,
    /// Where it is, if it knows.
    pub position: Option<AgvPosition>,
    /// Why it cannot take a task; empty when it is free.
    pub busy: Vec<BusyReason>,
}

impl VehicleStatus {
    /// The status from a state and, if known, the vehicle's last `connection` message.
    pub fn from_state(state: &State, connection: Option<ConnectionState>) -> Self {
        let mut busy = Vec::new();
        if !state.node_states.is_empty() {
            busy.push(BusyReason::NodesLeft(state.node_states.len()));
        }
        let active = state.action_states.iter().filter(|a| a.action_status.is_active()).count();
        if active > 0 {
            busy.push(BusyReason::ActionsActive(active));
        }
        if state.operating_mode != OperatingMode::Automatic {
            busy.push(BusyReason::Mode(state.operating_mode));
        }
        busy.extend(
            state
                .errors
                .iter()
                .filter(|e| e.error_level == ErrorLevel::Fatal)
                .map(|e| BusyReason::FatalError(e.error_type.clone())),
        );
        if let Some(connection) = connection.filter(|c| *c != ConnectionState::Online) {
            busy.push(BusyReason::Connection(connection));
        }
        Self {
            order_id: state.order_id.clone(),
            last_node_id: state.last_node_id.clone(),
            driving: state.driving,
            battery_charge: state.battery_state.battery_charge,
            position: state.agv_position.clone(),
            busy,
        }
    }

    /// Free for a new task: no order nodes left, no action active, automatic mode, no fatal
    /// error and, if the connection is known, online.
    pub fn is_free(&self) -> bool {
        self.busy.is_empty()
    }
}

/// [`VehicleStatus::is_free`] of a state, with the connection unknown.
pub fn is_free(state: &State) -> bool {
    VehicleStatus::from_state(state, None).is_free()
}

/// Which handling step of a transport.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Step {
    /// The `pick` at the pickup.
    Pick,
    /// The `drop` at the end.
    Drop,
}

/// How far a vehicle has got with an order it was sent, by the state of the order's `pick`
/// and `drop` actions.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Progress {
    /// The state is about another order: the vehicle has not taken ours yet, has dropped it, or
    /// was given another one by someone else.
    UnknownOrder {
        /// The order id the state reports (empty if none).
        reported: String,
    },
    /// On the way to the pickup, or picking.
    ToPickup,
    /// Picked (the pick finished), on the way to the drop or dropping.
    Picked,
    /// Dropped (the drop finished): the task is done.
    Delivered,
    /// The pick or the drop failed (or was cancelled).
    Failed {
        /// Which.
        step: Step,
        /// What the vehicle said about it, if anything.
        description: Option<String>,
    },
}

/// How far the vehicle reporting `state` has got with `order`.
///
/// An action the state does not list yet counts as not finished; a pick or drop action the
/// order does not have counts as finished. A failure of either wins over everything else.
pub fn progress(state: &State, order: &Order) -> Progress {
    if state.order_id != order.order_id {
        return Progress::UnknownOrder { reported: state.order_id.clone() };
    }
    let reported = |action_type: &str| -> Reported<'_> {
        let Some(action) = order.actions().find(|a| a.action_type == action_type) else {
            return Reported::Finished;
        };
        match state.action_states.iter().find(|s| s.action_id == action.action_id) {
            Some(s) if s.action_status == ActionStatus::Finished => Reported::Finished,
            Some(s) if s.action_status == ActionStatus::Failed => {
                Reported::Failed(s.result_description.as_deref())
            }
            _ => Reported::NotYet,
        }
    };
    match (reported(PICK), reported(DROP)) {
        (Reported::Failed(description), _) => failed(Step::Pick, description),
        (_, Reported::Failed(description)) => failed(Step::Drop, description),
        (_, Reported::Finished) => Progress::Delivered,
        (Reported::Finished, Reported::NotYet) => Progress::Picked,
        (Reported::NotYet, Reported::NotYet) => Progress::ToPickup,
    }
}

/// An action's outcome so far, as far as progress is concerned.
enum Reported<'a> {
    NotYet,
    Finished,
    Failed(Option<&'a str>),
}

fn failed(step: Step, description: Option<&str>) -> Progress {
    Progress::Failed { step, description: description.map(str::to_owned) }
}

#[cfg(test)]
mod tests {
    use dcmrta_layout::Cell;

    use super::*;
    use crate::message::{
        ActionState, BatteryState, EStop, Header, NodeState, SafetyState, VehicleError,
    };
    use crate::order::{Transport, build_order, drop_action_id, pick_action_id};
    use crate::{MapFrame, Timestamp, VehicleId};

    /// An idle vehicle: no order left, nothing running, automatic, no errors.
    fn idle() -> State {
        State {
            header: Header {
                header_id: 1,
                timestamp: "2026-01-01T00:00:00Z".into(),
                version: "2.1.0".into(),
                manufacturer: "acme".into(),
                serial_number: "agv-007".into(),
            },
            order_id: String::new(),
            order_update_id: 0,
            zone_set_id: None,
            last_node_id: String::new(),
            last_node_sequence_id: 0,
            node_states: Vec::new(),
            edge_states: Vec::new(),
            driving: false,
            paused: None,
            new_base_request: None,
            distance_since_last_node: None,
            agv_position: None,
            velocity: None,
            loads: None,
            action_states: Vec::new(),
            battery_state: BatteryState { battery_charge: 90.0, charging: false },
            operating_mode: OperatingMode::Automatic,
            errors: Vec::new(),
            safety_state: SafetyState { e_stop: EStop::None, field_violation: false },
        }
    }

    fn action(id: &str, status: ActionStatus) -> ActionState {
        ActionState {
            action_id: id.into(),
            action_type: None,
            action_status: status,
            result_description: None,
        }
    }

    fn error(level: ErrorLevel) -> VehicleError {
        VehicleError {
            error_type: "bumper".into(),
            error_level: level,
            error_references: Vec::new(),
            error_description: None,
        }
    }

    #[test]
    fn is_free_truth_table() {
        let node = NodeState {
            node_id: "c1_1".into(),
            sequence_id: 2,
            released: true,
            node_position: None,
        };
        let check = |change: &dyn Fn(&mut State),
                     connection: Option<ConnectionState>,
                     busy: &[BusyReason]| {
            let mut state = idle();
            change(&mut state);
            let status = VehicleStatus::from_state(&state, connection);
            assert_eq!(status.busy, busy);
            assert_eq!(status.is_free(), busy.is_empty());
            if connection.is_none() {
                assert_eq!(is_free(&state), busy.is_empty());
            }
        };
        use ActionStatus::*;
        use BusyReason::*;
        let online = Some(ConnectionState::Online);
        check(&|_| {}, None, &[]);
        check(&|_| {}, online, &[]);
        check(&|s| s.node_states.push(node.clone()), None, &[NodesLeft(1)]);
        for status in [Waiting, Initializing, Running, Paused] {
            check(&|s| s.action_states.push(action("a", status)), None, &[ActionsActive(1)]);
        }
        // Finished and failed actions of the last order do not keep a vehicle busy.
        check(&|s| s.action_states.extend([action("a", Finished), action("b", Failed)]), None, &[]);
        for mode in [
            OperatingMode::SemiAutomatic,
            OperatingMode::Manual,
            OperatingMode::Service,
            OperatingMode::TeachIn,
        ] {
            check(&|s| s.operating_mode = mode, None, &[Mode(mode)]);
        }
        check(&|s| s.errors.push(error(ErrorLevel::Warning)), None, &[]);
        check(&|s| s.errors.push(error(ErrorLevel::Fatal)), None, &[FatalError("bumper".into())]);
        for connection in [ConnectionState::Offline, ConnectionState::ConnectionBroken] {
            check(&|_| {}, Some(connection), &[Connection(connection)]);
        }
        // Driving alone (e.g. pushed by hand in automatic mode) is not a reason.
        check(&|s| s.driving = true, None, &[]);
        check(
            &|s| {
                s.node_states.push(node.clone());
                s.action_states.push(action("a", Running));
                s.operating_mode = OperatingMode::Manual;
                s.errors.push(error(ErrorLevel::Fatal));
            },
            Some(ConnectionState::Offline),
            &[
                NodesLeft(1),
                ActionsActive(1),
                Mode(OperatingMode::Manual),
                FatalError("bumper".into()),
                Connection(ConnectionState::Offline),
            ],
        );
    }

    fn order() -> Order {
        let path = [Cell::new(0, 0), Cell::new(1, 0)];
        let transport = Transport {
            order_id: "task-17",
            path_to_pickup: &path[..1],
            path_to_drop: &path,
            pick_duration_s: None,
            drop_duration_s: None,
        };
        let vehicle = VehicleId::new("acme", "agv-007").unwrap();
        let frame = MapFrame::new("floor1", 0.0, 0.0, 1.0, 2, 1).unwrap();
        build_order(&vehicle, &transport, &frame, 0, &Timestamp::from_unix_millis(0)).unwrap()
    }

    #[test]
    fn progress_follows_the_pick_and_drop_actions() {
        use ActionStatus::*;
        let order = order();
        let (pick, drop) = (pick_action_id("task-17"), drop_action_id("task-17"));
        let check = |reported: &[(&str, ActionStatus)], expected: Progress| {
            let mut state = idle();
            state.order_id = "task-17".into();
            state.action_states = reported.iter().map(|&(id, status)| action(id, status)).collect();
            assert_eq!(progress(&state, &order), expected, "{reported:?}");
        };
        check(&[], Progress::ToPickup);
        check(&[(&pick, Waiting), (&drop, Waiting)], Progress::ToPickup);
        check(&[(&pick, Running), (&drop, Waiting)], Progress::ToPickup);
        check(&[(&pick, Paused), (&drop, Waiting)], Progress::ToPickup);
        check(&[(&pick, Finished), (&drop, Waiting)], Progress::Picked);
        check(&[(&pick, Finished), (&drop, Running)], Progress::Picked);
        check(&[(&pick, Finished), (&drop, Finished)], Progress::Delivered);
        check(
            &[(&pick, Failed), (&drop, Waiting)],
            Progress::Failed { step: Step::Pick, description: None },
        );
        check(
            &[(&pick, Finished), (&drop, Failed)],
            Progress::Failed { step: Step::Drop, description: None },
        );
        // Other actions' states (an instant action, say) do not count.
        check(&[("cancel-1", Finished), (&pick, Finished)], Progress::Picked);
    }

    #[test]
    fn progress_reports_failures_with_the_vehicles_words() {
        let order = order();
        let mut state = idle();
        state.order_id = "task-17".into();
        let mut failed = action(&pick_action_id("task-17"), ActionStatus::Failed);
        failed.result_description = Some("no load".into());
        state.action_states.push(failed);
        assert_eq!(
            progress(&state, &order),
            Progress::Failed { step: Step::Pick, description: Some("no load".into()) }
        );
    }

    #[test]
    fn a_state_about_another_order_is_unknown() {
        let order = order();
        let mut state = idle();
        assert_eq!(progress(&state, &order), Progress::UnknownOrder { reported: String::new() });
        state.order_id = "task-16".into();
        state.action_states.push(action(&pick_action_id("task-17"), ActionStatus::Finished));
        assert_eq!(progress(&state, &order), Progress::UnknownOrder { reported: "task-16".into() });
    }

    #[test]
    fn the_status_carries_what_the_adapter_shows() {
        let mut state = idle();
        state.order_id = "task-17".into();
        state.last_node_id = "c1_0".into();
        state.driving = true;
        let status = VehicleStatus::from_state(&state, None);
        assert_eq!((status.order_id.as_str(), status.last_node_id.as_str()), ("task-17", "c1_0"));
        assert!(status.driving);
        assert_eq!(status.battery_charge, 90.0);
        assert_eq!(status.position, None);
    }
}
