//! Behaviour of the mock fleet through its public API: orders driven to the end, the refusal
//! rules, instant actions, faults, determinism, and every state against the 2.1.0 schema.

use std::sync::Arc;

use dcmrta_layout::{Cell, CellKind, Layout, builtin};
use dcmrta_nav::{Connectivity, DistanceOracle, GridNav};
use dcmrta_sim::{TaskMode, generate_tasks};
use dcmrta_vda5050::order::{drop_action_id, pick_action_id};
use dcmrta_vda5050::{
    Action, ActionParameter, ActionStatus, BlockingType, ErrorLevel, ErrorReference,
    InstantActions, MapFrame, Order, State, Subtopic, Timestamp, Transport, build_order, is_free,
};

use crate::schema;
use crate::{
    AgvsError, Event, EventKind, Fault, FaultKind, FleetConfig, INJECTED_FAULT, MockFleet,
    NO_ORDER_TO_CANCEL, ORDER_ERROR, ORDER_UPDATE_ERROR, UNKNOWN_ACTION, VALIDATION_ERROR,
};

fn now() -> Timestamp {
    Timestamp::from_unix_millis(1_797_375_046_123)
}

struct World {
    layout: Layout,
    nav: GridNav,
    fleet: MockFleet,
}

fn world(count: usize, seed: u64) -> World {
    let layout = builtin("A").unwrap();
    let frame = MapFrame::for_layout("A", &layout, 0.0, 0.0, layout.cell_size_m()).unwrap();
    let nav = GridNav::new(Arc::new(layout.clone()), Connectivity::Four);
    let fleet =
        MockFleet::new(layout.clone(), frame, FleetConfig::new("acme", count, seed)).unwrap();
    World { layout, nav, fleet }
}

impl World {
    /// A main-area cell `steps` A* steps from `from` (the first in the layout's order).
    fn cell_away(&self, from: Cell, steps: f64) -> Cell {
        let area = self.layout.main_area();
        let mut out = Vec::new();
        self.nav.distances_to(from, &area, &mut out);
        let k = out.iter().position(|d| *d == Some(steps)).expect("a cell that far");
        area[k]
    }

    /// A transport order for vehicle `i`: from where it is to a pickup `a` steps away, then to
    /// a drop `b` steps from the pickup, with the given durations.
    fn order(&self, i: usize, id: &str, a: f64, b: f64, durations: Option<f64>) -> Order {
        let start = self.fleet.cell(i);
        let pickup = self.cell_away(start, a);
        let drop = self.cell_away(pickup, b);
        let to_pickup = self.nav.path(start, pickup).unwrap();
        let to_drop = self.nav.path(pickup, drop).unwrap();
        let transport = Transport {
            order_id: id,
            path_to_pickup: &to_pickup,
            path_to_drop: &to_drop,
            pick_duration_s: durations,
            drop_duration_s: durations,
        };
        let vehicle = self.fleet.vehicle_id(i).clone();
        build_order(&vehicle, &transport, self.fleet.frame(), 0, &now()).unwrap()
    }

    fn state(&mut self, i: usize) -> State {
        self.fleet.state(i, &now())
    }

    /// Steps until `done` holds of an event or `max` steps have passed; every event, in order.
    fn run(&mut self, max: usize, done: impl Fn(&Event) -> bool) -> Vec<Event> {
        let mut all = Vec::new();
        for _ in 0..max {
            let events = self.fleet.step();
            let stop = events.iter().any(&done);
            all.extend(events);
            if stop {
                return all;
            }
        }
        panic!("not done after {max} steps: {all:?}");
    }

    fn steps(&mut self, n: usize) -> Vec<Event> {
        (0..n).flat_map(|_| self.fleet.step()).collect()
    }
}

fn finished(i: usize) -> impl Fn(&Event) -> bool {
    move |e| e.vehicle == i && matches!(e.kind, EventKind::OrderFinished { .. })
}

fn status(state: &State, action_id: &str) -> Option<ActionStatus> {
    state.action_states.iter().find(|a| a.action_id == action_id).map(|a| a.action_status)
}

fn error_types(state: &State) -> Vec<(&str, ErrorLevel)> {
    state.errors.iter().map(|e| (e.error_type.as_str(), e.error_level)).collect()
}

fn instant(vehicle: &MockFleet, i: usize, action_type: &str, id: &str) -> InstantActions {
    let action = Action {
        action_type: action_type.into(),
        action_id: id.into(),
        blocking_type: BlockingType::Hard,
        action_parameters: Vec::new(),
    };
    InstantActions::new(vehicle.vehicle_id(i), 0, &now(), vec![action])
}

#[test]
fn vehicles_start_where_the_simulator_starts_its_robots() {
    let w = world(10, 7);
    let starts = dcmrta_sim::config::start_cells(&w.layout, 10, 7).unwrap();
    let cells: Vec<Cell> = (0..10).map(|i| w.fleet.cell(i)).collect();
    assert_eq!(cells, starts);
    let serials: Vec<&str> = (0..10).map(|i| w.fleet.vehicle_id(i).serial_number()).collect();
    assert_eq!(serials[0], "agv-1");
    assert_eq!(serials[9], "agv-10");
    assert_eq!(w.fleet.index_of("agv-3"), Some(2));
    assert_eq!(w.fleet.index_of("agv-11"), None);
}

#[test]
fn an_order_is_driven_to_the_end_and_the_vehicle_is_free_again() {
    let mut w = world(3, 1);
    let order = w.order(0, "t1", 6.0, 5.0, Some(2.0));
    let drop_cell = w.fleet.frame().cell_at(
        order.nodes.last().unwrap().node_position.as_ref().unwrap().x,
        order.nodes.last().unwrap().node_position.as_ref().unwrap().y,
    );
    let events = w.fleet.receive_order(0, &order);
    assert_eq!(
        events,
        [Event { vehicle: 0, kind: EventKind::OrderAccepted { order_id: "t1".into() } }]
    );
    let accepted = w.state(0);
    assert_eq!(accepted.order_id, "t1");
    assert_eq!(accepted.node_states.len(), order.nodes.len());
    assert_eq!(accepted.edge_states.len(), order.edges.len());
    assert_eq!(status(&accepted, &pick_action_id("t1")), Some(ActionStatus::Waiting));
    assert!(!is_free(&accepted));
    schema::check("state", &accepted.to_json());

    let mut seen_running_pick = false;
    let mut loaded_while_driving = false;
    let mut reached = Vec::new();
    for _ in 0..400 {
        let events = w.fleet.step();
        for e in &events {
            if let EventKind::NodeReached { node_id, .. } = &e.kind {
                reached.push(node_id.clone());
            }
        }
        if !events.is_empty() {
            let state = w.state(0);
            schema::check("state", &state.to_json());
            seen_running_pick |=
                status(&state, &pick_action_id("t1")) == Some(ActionStatus::Running);
            loaded_while_driving |= state.driving && state.loads.as_ref().unwrap().len() == 1;
            // The node reached and the edge to it have left the lists.
            assert_eq!(state.node_states.len(), order.nodes.len() - reached.len());
            assert_eq!(
                state.edge_states.len(),
                order.edges.len() - reached.len().saturating_sub(1)
            );
        }
        if events.iter().any(finished(0)) {
            break;
        }
    }
    let state = w.state(0);
    let ids: Vec<String> = order.nodes.iter().map(|n| n.node_id.clone()).collect();
    assert_eq!(reached, ids, "every node in order");
    assert!(seen_running_pick && loaded_while_driving);
    assert_eq!(status(&state, &pick_action_id("t1")), Some(ActionStatus::Finished));
    assert_eq!(status(&state, &drop_action_id("t1")), Some(ActionStatus::Finished));
    assert_eq!(state.loads, Some(Vec::new()));
    assert_eq!(state.last_node_id, *ids.last().unwrap());
    assert_eq!(state.last_node_sequence_id, order.nodes.last().unwrap().sequence_id);
    assert!(state.node_states.is_empty() && state.edge_states.is_empty());
    assert!(!state.driving);
    assert!(is_free(&state), "{state:?}");
    let position = state.agv_position.as_ref().unwrap();
    assert_eq!(w.fleet.frame().vehicle_cell(position), drop_cell);
    assert!(
        state.battery_state.battery_charge < 100.0 && state.battery_state.battery_charge > 99.0
    );
    schema::check("state", &state.to_json());

    // A second order from where it stands is taken.
    let next = w.order(0, "t2", 3.0, 3.0, None);
    assert!(matches!(w.fleet.receive_order(0, &next)[0].kind, EventKind::OrderAccepted { .. }));
    w.run(400, finished(0));
    assert_eq!(status(&w.state(0), &drop_action_id("t2")), Some(ActionStatus::Finished));
}

#[test]
fn actions_take_their_duration_or_the_default() {
    let mut w = world(1, 3);
    // A one-node order on the vehicle's own cell: pick and drop there.
    let order = w.order(0, "here", 0.0, 0.0, Some(3.0));
    assert_eq!(order.nodes.len(), 1);
    w.fleet.receive_order(0, &order);
    let events = w.run(100, finished(0));
    // The order in which the actions changed: events come in step order.
    let at = |id: &str, status: ActionStatus| {
        let changed =
            |e: &Event| e.kind == EventKind::ActionChanged { action_id: id.to_owned(), status };
        events.iter().position(changed).unwrap_or_else(|| panic!("{id} never {status:?}"))
    };
    assert!(at("here-pick", ActionStatus::Running) < at("here-pick", ActionStatus::Finished));
    assert!(at("here-pick", ActionStatus::Finished) < at("here-drop", ActionStatus::Running));
    assert!(at("here-drop", ActionStatus::Running) < at("here-drop", ActionStatus::Finished));
    let time_3s = w.fleet.now();
    assert!((6.0..=7.0).contains(&time_3s), "two 3 s actions: {time_3s}");

    let mut w = world(1, 3);
    let order = w.order(0, "quick", 0.0, 0.0, None);
    w.fleet.receive_order(0, &order);
    w.run(100, finished(0));
    let time_1s = w.fleet.now();
    assert!((2.0..=3.0).contains(&time_1s), "two actions of the 1 s default: {time_1s}");
}

#[test]
fn orders_that_cannot_be_driven_are_refused_with_a_warning() {
    let mut w = world(2, 1);
    let good = w.order(0, "good", 4.0, 4.0, None);
    let check = |w: &mut World, order: &Order, error_type: &str, reason: &str| {
        let events = w.fleet.receive_order(0, order);
        match &events[0].kind {
            EventKind::OrderRejected { order_id, error_type: t, reason: r } => {
                assert_eq!((order_id.as_str(), *t), (order.order_id.as_str(), error_type));
                assert!(r.contains(reason), "{r}");
            }
            other => panic!("{} was not refused: {other:?}", order.order_id),
        }
        let state = w.state(0);
        let error = state.errors.iter().find(|e| e.error_type == error_type).unwrap();
        assert_eq!(error.error_level, ErrorLevel::Warning);
        assert!(error.error_references.contains(&ErrorReference::new("orderId", &order.order_id)));
        assert_ne!(state.order_id, order.order_id, "a refused order is not taken");
        schema::check("state", &state.to_json());
    };
    let mut other_map = good.clone();
    other_map.order_id = "map".into();
    for n in &mut other_map.nodes {
        n.node_position.as_mut().unwrap().map_id = "B".into();
    }
    check(&mut w, &other_map, ORDER_ERROR, "on map \"B\"");
    let mut off_map = good.clone();
    off_map.order_id = "off".into();
    off_map.nodes[1].node_position.as_mut().unwrap().x = -3.0;
    check(&mut w, &off_map, ORDER_ERROR, "outside map");
    let mut no_position = good.clone();
    no_position.order_id = "nopos".into();
    no_position.nodes[2].node_position = None;
    check(&mut w, &no_position, ORDER_ERROR, "has no position");
    // An order of vehicle 2's, from its own start.
    let mut elsewhere = w.order(1, "elsewhere", 2.0, 2.0, None);
    elsewhere.header = good.header.clone();
    check(&mut w, &elsewhere, ORDER_ERROR, "cells from the vehicle");
    let mut broken = good.clone();
    broken.order_id = "edges".into();
    broken.edges.pop();
    check(&mut w, &broken, ORDER_ERROR, "edges");

    // The good one is taken and clears the warnings; a new id while it runs is refused.
    assert!(matches!(w.fleet.receive_order(0, &good)[0].kind, EventKind::OrderAccepted { .. }));
    assert!(w.state(0).errors.is_empty());
    w.steps(2);
    let mut another = good.clone();
    another.order_id = "another".into();
    check(&mut w, &another, ORDER_ERROR, "still busy with order \"good\"");
    assert_eq!(w.state(0).order_id, "good");
}

#[test]
fn order_updates_go_on_from_the_base_and_older_ones_are_refused() {
    let mut w = world(1, 1);
    let full = w.order(0, "u", 4.0, 4.0, None);
    // The first three nodes released, the rest horizon.
    let mut base = full.clone();
    for n in base.nodes.iter_mut().skip(3) {
        n.released = false;
    }
    for e in base.edges.iter_mut().skip(2) {
        e.released = false;
    }
    w.fleet.receive_order(0, &base);
    w.steps(40);
    let waiting = w.state(0);
    assert_eq!(waiting.last_node_id, full.nodes[2].node_id, "stops at the end of the base");
    assert!(!waiting.driving);
    assert!(waiting.node_states.iter().all(|n| !n.released));

    let mut update = full.clone();
    update.order_update_id = 1;
    update.nodes.drain(..2);
    update.edges.drain(..2);
    let kinds = |events: Vec<Event>| events.into_iter().map(|e| e.kind).collect::<Vec<_>>();
    assert_eq!(
        kinds(w.fleet.receive_order(0, &update)),
        [EventKind::OrderUpdated { order_id: "u".into(), order_update_id: 1 }]
    );
    assert_eq!(
        kinds(w.fleet.receive_order(0, &update)),
        [EventKind::OrderDuplicate { order_id: "u".into(), order_update_id: 1 }]
    );
    let older = base.clone();
    assert!(matches!(
        &kinds(w.fleet.receive_order(0, &older))[0],
        EventKind::OrderRejected { error_type, .. } if *error_type == ORDER_UPDATE_ERROR
    ));
    // An update that does not start at the base's end is refused too.
    let mut unstitched = update.clone();
    unstitched.order_update_id = 2;
    unstitched.nodes.remove(0);
    unstitched.edges.remove(0);
    assert!(matches!(
        &kinds(w.fleet.receive_order(0, &unstitched))[0],
        EventKind::OrderRejected { error_type, .. } if *error_type == ORDER_UPDATE_ERROR
    ));
    w.run(400, finished(0));
    let state = w.state(0);
    assert_eq!((state.order_id.as_str(), state.order_update_id), ("u", 1));
    assert_eq!(state.last_node_id, full.nodes.last().unwrap().node_id);
    assert_eq!(status(&state, &drop_action_id("u")), Some(ActionStatus::Finished));
}

#[test]
fn cancel_order_stops_at_the_next_node_and_fails_what_is_left() {
    let mut w = world(1, 1);
    let order = w.order(0, "c", 8.0, 4.0, None);
    w.fleet.receive_order(0, &order);
    w.steps(10);
    let cancel = instant(&w.fleet, 0, "cancelOrder", "cancel-1");
    let events = w.fleet.receive_instant_actions(0, &cancel);
    assert!(events.iter().any(|e| e.kind
        == EventKind::ActionChanged {
            action_id: "cancel-1".into(),
            status: ActionStatus::Running
        }));
    let state = w.state(0);
    assert_eq!(status(&state, "c-pick"), Some(ActionStatus::Failed));
    assert_eq!(status(&state, "c-drop"), Some(ActionStatus::Failed));
    assert!(state.node_states.len() <= 1, "only the next node is left");
    let events = w.run(20, |e| {
        e.kind
            == EventKind::ActionChanged {
                action_id: "cancel-1".into(),
                status: ActionStatus::Finished,
            }
    });
    assert!(events.iter().any(|e| matches!(e.kind, EventKind::NodeReached { .. })));
    let state = w.state(0);
    assert!(state.node_states.is_empty() && state.edge_states.is_empty());
    assert!(order.nodes.iter().take(12).any(|n| n.node_id == state.last_node_id));
    assert!(is_free(&state), "{state:?}");
    schema::check("state", &state.to_json());

    // Nothing left to cancel: the cancel fails with the spec's error.
    let again = instant(&w.fleet, 0, "cancelOrder", "cancel-2");
    w.fleet.receive_instant_actions(0, &again);
    let state = w.state(0);
    assert_eq!(status(&state, "cancel-2"), Some(ActionStatus::Failed));
    assert_eq!(error_types(&state), [(NO_ORDER_TO_CANCEL, ErrorLevel::Warning)]);
    // And a new order is taken at once.
    let next = w.order(0, "after", 2.0, 2.0, None);
    assert!(matches!(w.fleet.receive_order(0, &next)[0].kind, EventKind::OrderAccepted { .. }));
}

#[test]
fn a_paused_vehicle_stands_still_until_resumed() {
    let mut w = world(1, 1);
    let order = w.order(0, "p", 8.0, 2.0, None);
    w.fleet.receive_order(0, &order);
    w.steps(6);
    w.fleet.receive_instant_actions(0, &instant(&w.fleet, 0, "startPause", "pause"));
    w.steps(1);
    let before = w.state(0);
    w.steps(20);
    let paused = w.state(0);
    assert_eq!(paused.paused, Some(true));
    assert!(!paused.driving);
    assert_eq!(paused.agv_position, before.agv_position);
    assert_eq!(status(&paused, "pause"), Some(ActionStatus::Finished));
    w.fleet.receive_instant_actions(0, &instant(&w.fleet, 0, "stopPause", "resume"));
    w.steps(2);
    let resumed = w.state(0);
    assert_eq!(resumed.paused, Some(false));
    assert!(resumed.driving);
    w.run(400, finished(0));
}

#[test]
fn state_requests_are_answered_and_unknown_instant_actions_fail() {
    let mut w = world(1, 1);
    let events = w.fleet.receive_instant_actions(0, &instant(&w.fleet, 0, "stateRequest", "s1"));
    assert!(events.iter().any(|e| e.kind == EventKind::StateRequested));
    let events = w.fleet.receive_instant_actions(0, &instant(&w.fleet, 0, "dance", "d1"));
    assert!(events.iter().any(|e| e.kind
        == EventKind::ActionChanged { action_id: "d1".into(), status: ActionStatus::Failed }));
    let state = w.state(0);
    assert_eq!(status(&state, "s1"), Some(ActionStatus::Finished));
    assert_eq!(error_types(&state), [(UNKNOWN_ACTION, ErrorLevel::Warning)]);
    schema::check("state", &state.to_json());
    w.fleet.reject_message(0, Subtopic::Order, "expected value at line 1 column 1");
    let state = w.state(0);
    assert!(error_types(&state).contains(&(VALIDATION_ERROR, ErrorLevel::Warning)));
    assert!(is_free(&state), "warnings do not keep a vehicle from work");
}

#[test]
fn a_disconnect_fault_takes_the_vehicle_off_and_brings_it_back() {
    let mut w = world(2, 1);
    w.fleet.schedule("disconnect:agv-2@1+2".parse().unwrap()).unwrap();
    assert!(w.fleet.is_online(1));
    let events = w.run(10, |e| e.kind == EventKind::FaultStarted(FaultKind::Disconnect));
    assert!(events.iter().all(|e| e.vehicle == 1));
    assert!((1.0..=1.25).contains(&w.fleet.now()));
    assert!(!w.fleet.is_online(1) && w.fleet.is_online(0));
    w.run(20, |e| e.kind == EventKind::FaultEnded(FaultKind::Disconnect));
    assert!((3.0..=3.25).contains(&w.fleet.now()));
    assert!(w.fleet.is_online(1));
}

#[test]
fn an_error_fault_stops_the_vehicle_with_a_fatal_error_until_it_clears() {
    let mut w = world(1, 1);
    let order = w.order(0, "e", 8.0, 2.0, None);
    w.fleet.receive_order(0, &order);
    w.fleet.schedule("error:agv-1@2+5".parse().unwrap()).unwrap();
    w.run(20, |e| e.kind == EventKind::FaultStarted(FaultKind::Error));
    w.steps(1);
    let before = w.state(0);
    assert_eq!(error_types(&before), [(INJECTED_FAULT, ErrorLevel::Fatal)]);
    assert!(!before.driving);
    schema::check("state", &before.to_json());
    w.steps(8);
    assert_eq!(w.state(0).agv_position, before.agv_position);
    w.run(20, |e| e.kind == EventKind::FaultEnded(FaultKind::Error));
    assert!(w.state(0).errors.is_empty());
    w.run(400, finished(0));
}

#[test]
fn a_stall_fault_stops_the_vehicle_while_it_reports_driving() {
    let mut w = world(1, 1);
    let order = w.order(0, "s", 8.0, 2.0, None);
    w.fleet.receive_order(0, &order);
    w.fleet.schedule("stall:agv-1@2".parse().unwrap()).unwrap();
    w.run(20, |e| e.kind == EventKind::FaultStarted(FaultKind::Stall));
    w.steps(1);
    let before = w.state(0);
    w.steps(40);
    let stalled = w.state(0);
    assert!(stalled.driving, "a stall reports driving");
    assert!(stalled.errors.is_empty(), "and no error");
    assert_eq!(stalled.agv_position, before.agv_position);
    assert_eq!(stalled.last_node_id, before.last_node_id);
}

#[test]
fn the_same_seed_and_messages_give_the_same_states() {
    let play = || {
        let mut w = world(4, 9);
        let orders: Vec<Order> =
            (0..4).map(|i| w.order(i, &format!("o{i}"), 6.0, 6.0, Some(0.5))).collect();
        for (i, order) in orders.iter().enumerate() {
            w.fleet.receive_order(i, order);
        }
        w.fleet.schedule("stall:agv-3@3+2".parse().unwrap()).unwrap();
        let mut states = Vec::new();
        for _ in 0..120 {
            w.fleet.step();
            states.extend((0..4).map(|i| w.state(i).to_json()));
        }
        states
    };
    let a = play();
    assert_eq!(a, play());
    let last: Vec<State> = a[a.len() - 4..].iter().map(|s| State::from_json(s).unwrap()).collect();
    assert!(last.iter().all(is_free), "every vehicle delivered within 30 s");
    assert_eq!(last[0].header.header_id, 119);
}

#[test]
fn faults_read_from_text_and_name_a_vehicle_of_the_fleet() {
    let check = |text: &str, kind, serial: &str, at_s, for_s| {
        let fault: Fault = text.parse().unwrap();
        assert_eq!(fault, Fault { kind, serial_number: serial.into(), at_s, for_s });
        assert_eq!(fault.to_string().parse::<Fault>().unwrap(), fault);
    };
    check("disconnect:agv-3@30", FaultKind::Disconnect, "agv-3", 30.0, None);
    check("error:agv-2@20.5+10", FaultKind::Error, "agv-2", 20.5, Some(10.0));
    check("stall:agv-1@0+0.25", FaultKind::Stall, "agv-1", 0.0, Some(0.25));
    for (bad, reason) in [
        ("crash:agv-1@3", "unknown kind"),
        ("stall@3", "no `:`"),
        ("stall:agv-1", "no `@`"),
        ("stall:@3", "serial number is empty"),
        ("stall:agv-1@-1", "start time"),
        ("stall:agv-1@soon", "start time"),
        ("stall:agv-1@1+inf", "duration"),
    ] {
        let err = bad.parse::<Fault>().unwrap_err();
        assert!(err.to_string().contains(reason), "{bad}: {err}");
    }
    let mut w = world(2, 1);
    let err = w.fleet.schedule("stall:agv-3@1".parse().unwrap()).unwrap_err();
    assert!(matches!(err, AgvsError::UnknownVehicle { count: 2, .. }), "{err}");
}

#[test]
fn bad_fleets_are_refused() {
    let layout = builtin("A").unwrap();
    let frame = MapFrame::for_layout("A", &layout, 0.0, 0.0, 1.0).unwrap();
    let make = |config: FleetConfig| MockFleet::new(layout.clone(), frame.clone(), config).err();
    assert!(matches!(make(FleetConfig::new("acme", 0, 1)), Some(AgvsError::Config(_))));
    assert!(matches!(make(FleetConfig::new("ac/me", 1, 1)), Some(AgvsError::Topic(_))));
    assert!(matches!(make(FleetConfig::new("acme", 100_000, 1)), Some(AgvsError::Sim(_))));
    let negative = FleetConfig { action_duration_s: -1.0, ..FleetConfig::new("acme", 1, 1) };
    assert!(matches!(make(negative), Some(AgvsError::Config(_))));
    let small = MapFrame::new("A", 0.0, 0.0, 1.0, 3, 3).unwrap();
    let err = MockFleet::new(layout.clone(), small, FleetConfig::new("acme", 1, 1)).err();
    assert!(matches!(err, Some(AgvsError::Config(_))));
}

#[test]
fn pick_parameters_describe_the_load() {
    let mut w = world(1, 1);
    let mut order = w.order(0, "l", 0.0, 3.0, Some(0.25));
    order.nodes[0].actions[0].action_parameters.push(ActionParameter::string("loadId", "pallet-7"));
    w.fleet.receive_order(0, &order);
    w.run(40, |e| {
        e.kind
            == EventKind::ActionChanged {
                action_id: "l-pick".into(),
                status: ActionStatus::Finished,
            }
    });
    let state = w.state(0);
    let loads = state.loads.as_ref().unwrap();
    assert_eq!(loads.len(), 1);
    assert_eq!(loads[0].load_id.as_deref(), Some("pallet-7"));
    schema::check("state", &state.to_json());
}

#[test]
fn edge_actions_fail_once_the_edge_is_done() {
    let mut w = world(1, 1);
    let mut order = w.order(0, "edge", 3.0, 0.0, None);
    order.edges[0].actions.push(Action {
        action_type: "beep".into(),
        action_id: "beep-1".into(),
        blocking_type: BlockingType::None,
        action_parameters: Vec::new(),
    });
    w.fleet.receive_order(0, &order);
    assert_eq!(status(&w.state(0), "beep-1"), Some(ActionStatus::Waiting));
    w.run(100, finished(0));
    let state = w.state(0);
    assert_eq!(status(&state, "beep-1"), Some(ActionStatus::Failed));
    assert!(is_free(&state), "{state:?}");
}

/// A layout drawn as rows of `.` (free) and `#` (blocked).
fn grid(rows: &[&str]) -> Layout {
    let cells = rows
        .iter()
        .flat_map(|r| r.chars())
        .map(|c| if c == '#' { CellKind::Blocked } else { CellKind::Free })
        .collect();
    Layout::new("test", rows[0].len() as u32, rows.len() as u32, cells).unwrap()
}

/// A fleet of `count` vehicles from `seed` on `layout`, with `stuck_after` seconds before a
/// vehicle counts as stuck, and A* on the same layout.
fn world_on(layout: Layout, count: usize, seed: u64, stuck_after: f64) -> World {
    let frame = MapFrame::for_layout("test", &layout, 0.0, 0.0, 1.0).unwrap();
    let nav = GridNav::new(Arc::new(layout.clone()), Connectivity::Four);
    let mut config = FleetConfig::new("acme", count, seed);
    config.motion.stuck_after = stuck_after;
    let fleet = MockFleet::new(layout.clone(), frame, config).unwrap();
    World { layout, nav, fleet }
}

impl World {
    /// A transport order for vehicle `i` from where it is to `pickup`, then on to `drop`,
    /// actions of no time.
    fn order_to(&self, i: usize, id: &str, pickup: Cell, drop: Cell) -> Order {
        let to_pickup = self.nav.path(self.fleet.cell(i), pickup).unwrap();
        let to_drop = self.nav.path(pickup, drop).unwrap();
        let transport = Transport {
            order_id: id,
            path_to_pickup: &to_pickup,
            path_to_drop: &to_drop,
            pick_duration_s: Some(0.0),
            drop_duration_s: Some(0.0),
        };
        let vehicle = self.fleet.vehicle_id(i).clone();
        build_order(&vehicle, &transport, self.fleet.frame(), 0, &now()).unwrap()
    }
}

/// Steps until every vehicle has finished an order, or `max` steps have passed; the steps
/// taken, if all finished.
fn until_all_finished(w: &mut World, max: usize) -> Option<usize> {
    let mut done = vec![false; w.fleet.len()];
    for k in 1..=max {
        for e in w.fleet.step() {
            if matches!(e.kind, EventKind::OrderFinished { .. }) {
                done[e.vehicle] = true;
            }
        }
        if done.iter().all(|d| *d) {
            return Some(k);
        }
    }
    None
}

/// Two vehicles swap ends of a one-cell-wide corridor with a passing bay in the middle: head
/// on, ORCA stops them nose to nose for good. A stuck vehicle wanders off (into the bay) and
/// both orders finish; with recovery put off for ever they do not.
fn corridor_swap(stuck_after: f64) -> (World, Option<usize>) {
    let layout = grid(&["#####.#####", "...........", "#####.#####"]);
    // Seed 4 starts the vehicles on (2, 1) and (8, 1), in the corridor on either side of the bay.
    let mut w = world_on(layout, 2, 4, stuck_after);
    let (a, b) = (w.fleet.cell(0), w.fleet.cell(1));
    assert_eq!((a, b), (Cell::new(2, 1), Cell::new(8, 1)));
    let there = w.order_to(0, "there", b, b);
    let back = w.order_to(1, "back", a, a);
    w.fleet.receive_order(0, &there);
    w.fleet.receive_order(1, &back);
    let steps = until_all_finished(&mut w, 1000);
    (w, steps)
}

#[test]
fn vehicles_deadlocked_head_on_recover_and_finish() {
    let (mut w, steps) = corridor_swap(30.0);
    let steps = steps.expect("both orders finish within 250 s");
    // Not without being stuck: 30 s without progress come first.
    assert!(steps as f64 * w.fleet.time_step() > 30.0, "{steps}");
    let (a, b) = (w.state(0), w.state(1));
    assert!(is_free(&a) && is_free(&b));
    assert_eq!(w.fleet.cell(0), Cell::new(8, 1));
    assert_eq!(w.fleet.cell(1), Cell::new(2, 1));

    let (_, never) = corridor_swap(1e9);
    assert_eq!(never, None, "without recovery the vehicles stay deadlocked");
}

#[test]
fn recovery_is_deterministic() {
    let (mut first, steps) = corridor_swap(30.0);
    let (mut again, steps_again) = corridor_swap(30.0);
    assert_eq!(steps, steps_again);
    for i in 0..2 {
        assert_eq!(first.state(i).to_json(), again.state(i).to_json());
    }
}

#[test]
fn a_stalled_vehicle_does_not_wander() {
    // Stuck after 1 s without progress: a stall of 20 s would count many times over.
    let mut w = world_on(builtin("A").unwrap(), 1, 1, 1.0);
    let order = w.order(0, "s", 8.0, 2.0, None);
    w.fleet.receive_order(0, &order);
    w.fleet.schedule("stall:agv-1@2+20".parse().unwrap()).unwrap();
    w.run(20, |e| e.kind == EventKind::FaultStarted(FaultKind::Stall));
    w.steps(1);
    let before = w.state(0);
    w.steps(70);
    let stalled = w.state(0);
    assert!(stalled.driving);
    assert_eq!(stalled.agv_position, before.agv_position);
    w.run(20, |e| e.kind == EventKind::FaultEnded(FaultKind::Stall));
    w.run(400, finished(0));
}

/// Ten vehicles on layout A work off 100 seeded tasks as a fleet manager would give them:
/// every free vehicle gets the oldest task waiting, as an order along its A* path. This once
/// left a vehicle short of its pickup for good (an ORCA deadlock with another vehicle).
#[test]
fn a_fleet_works_off_100_tasks_on_layout_a() {
    let mut w = world(10, 1);
    let tasks = generate_tasks(&w.layout, TaskMode::Gaussian, 100, 1).unwrap();
    let mut queue = tasks.iter();
    let mut busy = [false; 10];
    let mut finished = 0;
    let max_steps = (3000.0 / w.fleet.time_step()) as usize;
    for _ in 0..max_steps {
        for (i, busy) in busy.iter_mut().enumerate() {
            if *busy {
                continue;
            }
            let Some(task) = queue.next() else { break };
            let order = w.order_to(i, &format!("t{}", task.id), task.origin, task.destination);
            let accepted = w.fleet.receive_order(i, &order);
            assert!(matches!(accepted[0].kind, EventKind::OrderAccepted { .. }), "{accepted:?}");
            *busy = true;
        }
        for e in w.fleet.step() {
            if matches!(e.kind, EventKind::OrderFinished { .. }) {
                busy[e.vehicle] = false;
                finished += 1;
            }
        }
        if finished == tasks.len() {
            return;
        }
    }
    panic!("{finished} of 100 tasks done in 3000 s");
}
