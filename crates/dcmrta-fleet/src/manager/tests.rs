//! The manager's behaviour, driven by hand-made vehicle states.

use std::collections::HashSet;
use std::sync::Arc;

use dcmrta_alloc::Mpdm;
use dcmrta_api::{Point, TransportOrder, TransportStatus};
use dcmrta_layout::{Cell, Layout};
use dcmrta_nav::{Connectivity, GridNav};
use dcmrta_vda5050::{
    ActionState, ActionStatus, AgvPosition, BatteryState, ConnectionState, EStop, ErrorLevel,
    Header, MapFrame, OperatingMode, Order, SafetyState, State, VehicleError,
};
use rand::SeedableRng;

use super::*;

const MANUFACTURER: &str = "acme";

fn layout() -> Arc<Layout> {
    Arc::new(dcmrta_layout::builtin("A").unwrap())
}

fn fleet(settings: Settings) -> Fleet {
    fleet_started(settings, 0)
}

/// A fleet on layout A whose adapter started at Unix millisecond `started_ms`.
fn fleet_started(settings: Settings, started_ms: i64) -> Fleet {
    let layout = layout();
    let nav = Arc::new(GridNav::new(layout.clone(), Connectivity::Four));
    let frame = MapFrame::for_layout("A", &layout, 0.0, 0.0, layout.cell_size_m()).unwrap();
    Fleet::new(layout, nav, frame, MANUFACTURER, settings, started_ms)
}

/// Two free cells of the main area, far apart.
fn cells() -> (Cell, Cell, Cell) {
    let area = layout().main_area();
    (area[0], area[area.len() / 2], area[area.len() - 1])
}

fn state(serial: &str, header: u32, cell: Cell, order: Option<&Order>) -> State {
    let layout = layout();
    let frame = MapFrame::for_layout("A", &layout, 0.0, 0.0, layout.cell_size_m()).unwrap();
    let (x, y) = frame.centre(cell).unwrap();
    State {
        header: Header {
            header_id: header,
            timestamp: "2026-12-19T00:00:00.000Z".to_owned(),
            version: "2.1.0".to_owned(),
            manufacturer: MANUFACTURER.to_owned(),
            serial_number: serial.to_owned(),
        },
        order_id: order.map(|o| o.order_id.clone()).unwrap_or_default(),
        order_update_id: 0,
        zone_set_id: None,
        last_node_id: String::new(),
        last_node_sequence_id: 0,
        node_states: Vec::new(),
        edge_states: Vec::new(),
        driving: false,
        paused: Some(false),
        new_base_request: Some(false),
        distance_since_last_node: None,
        velocity: None,
        loads: None,
        agv_position: Some(AgvPosition {
            x,
            y,
            theta: 0.0,
            map_id: "A".to_owned(),
            position_initialized: true,
        }),
        action_states: order
            .map(|o| {
                o.actions()
                    .map(|a| ActionState {
                        action_id: a.action_id.clone(),
                        action_type: Some(a.action_type.clone()),
                        action_status: ActionStatus::Waiting,
                        result_description: None,
                    })
                    .collect()
            })
            .unwrap_or_default(),
        battery_state: BatteryState { battery_charge: 90.0, charging: false },
        operating_mode: OperatingMode::Automatic,
        errors: Vec::new(),
        safety_state: SafetyState { e_stop: EStop::None, field_violation: false },
    }
}

/// The state of a vehicle driving `order` with its pick and drop actions in `pick`/`drop`.
fn driving(
    serial: &str,
    header: u32,
    cell: Cell,
    order: &Order,
    pick: ActionStatus,
    drop: ActionStatus,
) -> State {
    let mut s = state(serial, header, cell, Some(order));
    s.node_states = order
        .nodes
        .iter()
        .skip(1)
        .map(|n| dcmrta_vda5050::NodeState {
            node_id: n.node_id.clone(),
            sequence_id: n.sequence_id,
            released: true,
            node_position: None,
        })
        .collect();
    s.driving = true;
    for a in &mut s.action_states {
        a.action_status = if a.action_type.as_deref() == Some("pick") { pick } else { drop };
    }
    if drop == ActionStatus::Finished {
        s.node_states.clear();
        s.driving = false;
    }
    s
}

pub(super) fn transport(id: &str, pickup: Cell, drop: Cell) -> TransportOrder {
    TransportOrder::queued(
        id,
        Point { x: pickup.x, y: pickup.y },
        Point { x: drop.x, y: drop.y },
        0,
    )
}

fn published(effects: &[Effect]) -> Vec<&Outgoing> {
    effects
        .iter()
        .filter_map(|e| match e {
            Effect::Publish(o) => Some(o),
            _ => None,
        })
        .collect()
}

fn notices(effects: &[Effect]) -> Vec<&'static str> {
    effects
        .iter()
        .filter_map(|e| match e {
            Effect::Notice(n) => Some(n.name()),
            _ => None,
        })
        .collect()
}

fn dispatch(fleet: &mut Fleet, at_ms: i64) -> Vec<Effect> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut all = Vec::new();
    let mut skip = HashSet::new();
    while let Some((serial, effects)) =
        fleet.dispatch_one(&Mpdm, &mut rng, &skip, &Clock::at(at_ms))
    {
        if notices(&effects).contains(&"no_decision") {
            skip.insert(serial);
        }
        all.extend(effects);
    }
    all
}

fn sent_order(effects: &[Effect]) -> Order {
    let out = published(effects);
    let order = out.iter().find(|o| o.subtopic == Subtopic::Order).expect("an order was published");
    Order::from_json(&order.payload).unwrap()
}

#[test]
fn a_free_vehicle_gets_the_nearest_order_along_its_a_star_path() {
    let (start, pickup, drop) = cells();
    let mut f = fleet(Settings::default());
    f.on_state("agv-1", state("agv-1", 1, start, None), &Clock::at(1_000));
    f.submit(transport("far", drop, pickup), 1);
    f.submit(transport("near", pickup, drop), 2);
    let effects = dispatch(&mut f, 2_000);
    let order = sent_order(&effects);
    let out = published(&effects);
    assert_eq!(out[0].topic, "uagv/v2/acme/agv-1/order");
    // MPDM takes the pickup nearest to the vehicle (the area's first cell is start).
    let chosen = f.order("near").filter(|o| o.status == TransportStatus::Assigned);
    let other = f.order("far").filter(|o| o.status == TransportStatus::Assigned);
    assert_eq!(chosen.is_some() as u8 + other.is_some() as u8, 1, "exactly one assigned");
    let assigned = chosen.or(other).unwrap();
    assert_eq!(assigned.vehicle.as_deref(), Some("agv-1"));
    assert_eq!(assigned.attempts, 1);
    assert_eq!(order.order_id, format!("{}-1", assigned.id));
    // The nodes walk the A* path: the first is the vehicle's cell, each next one a neighbour.
    assert_eq!(order.nodes[0].node_id, dcmrta_vda5050::order::node_id(start));
    assert!(order.nodes.len() > 2);
    assert_eq!(order.edges.len(), order.nodes.len() - 1);
    assert!(order.nodes.iter().all(|n| n.released));
    let kinds: Vec<&str> = order.actions().map(|a| a.action_type.as_str()).collect();
    assert_eq!(kinds, ["pick", "drop"]);
    // The vehicle is busy now: no second order for it.
    assert!(dispatch(&mut f, 2_100).is_empty());
}

#[test]
fn pick_and_drop_states_mark_the_order_picked_then_delivered_with_its_ttd() {
    let (start, pickup, drop) = cells();
    let mut f = fleet(Settings { time_scale: 10.0, ..Settings::default() });
    f.on_state("agv-1", state("agv-1", 1, start, None), &Clock::at(1_000));
    f.submit(transport("t1", pickup, drop), 1);
    let order = sent_order(&dispatch(&mut f, 2_000));
    let e = f.on_state(
        "agv-1",
        driving("agv-1", 2, start, &order, ActionStatus::Waiting, ActionStatus::Waiting),
        &Clock::at(2_100),
    );
    assert!(notices(&e).is_empty(), "{e:?}");
    let e = f.on_state(
        "agv-1",
        driving("agv-1", 3, pickup, &order, ActionStatus::Finished, ActionStatus::Waiting),
        &Clock::at(4_500),
    );
    assert_eq!(notices(&e), ["picked"]);
    let picked = f.order("t1").unwrap();
    assert_eq!(picked.status, TransportStatus::Picked);
    // 2.5 wall seconds at time scale 10.
    assert_eq!(picked.ttd_s, Some(25.0));
    let e = f.on_state(
        "agv-1",
        driving("agv-1", 4, drop, &order, ActionStatus::Finished, ActionStatus::Finished),
        &Clock::at(6_000),
    );
    assert_eq!(notices(&e), ["delivered"]);
    let saved = e.iter().find_map(|e| match e {
        Effect::Save(s) => Some(s.order.clone()),
        _ => None,
    });
    let delivered = saved.unwrap();
    assert_eq!(delivered.status, TransportStatus::Delivered);
    assert_eq!(delivered.delivered_at_ms, Some(6_000));
    assert_eq!(delivered.ttd_s, Some(25.0));
    // Final orders leave the manager (the store has them); the vehicle is free again.
    assert!(f.order("t1").is_none());
    assert_eq!(f.vehicles_by_condition().get("free"), Some(&1));
}

#[test]
fn a_broken_connection_takes_the_order_back_and_cancels_it_when_the_vehicle_returns() {
    let (start, pickup, drop) = cells();
    let mut f = fleet(Settings::default());
    f.on_state("agv-1", state("agv-1", 1, start, None), &Clock::at(1_000));
    f.on_state("agv-2", state("agv-2", 1, drop, None), &Clock::at(1_000));
    f.submit(transport("t1", pickup, drop), 1);
    let first = sent_order(&dispatch(&mut f, 2_000));
    let serial = first.header.serial_number.clone();
    let other = if serial == "agv-1" { "agv-2" } else { "agv-1" };
    let cell = if serial == "agv-1" { start } else { drop };
    f.on_state(
        &serial,
        driving(&serial, 2, cell, &first, ActionStatus::Waiting, ActionStatus::Waiting),
        &Clock::at(2_100),
    );

    let e = f.on_connection(&serial, ConnectionState::ConnectionBroken, &Clock::at(3_000));
    assert_eq!(notices(&e), ["taken_back"]);
    assert!(published(&e).is_empty(), "nothing is sent to an offline vehicle");
    let queued = f.order("t1").unwrap();
    assert_eq!(queued.status, TransportStatus::Queued);
    assert!(queued.failure.unwrap().contains("CONNECTIONBROKEN"));

    // The other vehicle takes it, as attempt 2.
    let second = sent_order(&dispatch(&mut f, 3_100));
    assert_eq!(second.header.serial_number, other);
    assert_eq!(second.order_id, "t1-2");

    // The first vehicle comes back: it is told to cancel what it was driving.
    let e = f.on_connection(&serial, ConnectionState::Online, &Clock::at(4_000));
    let out = published(&e);
    assert_eq!(out.len(), 1);
    assert_eq!(out[0].topic, format!("uagv/v2/acme/{serial}/instantActions"));
    assert!(out[0].payload.contains("cancelOrder"));
    // What it reports about the old order later is not trusted: still attempt 2's.
    f.on_state(
        &serial,
        driving(&serial, 3, drop, &first, ActionStatus::Finished, ActionStatus::Finished),
        &Clock::at(5_000),
    );
    let now = f.order("t1").unwrap();
    assert_eq!((now.status, now.vehicle.as_deref()), (TransportStatus::Assigned, Some(other)));
}

#[test]
fn a_fatal_error_or_a_failed_pick_takes_the_order_back_and_attempts_run_out() {
    let (start, pickup, drop) = cells();
    let mut f = fleet(Settings { max_attempts: 2, ..Settings::default() });
    f.on_state("agv-1", state("agv-1", 1, start, None), &Clock::at(1_000));
    f.submit(transport("t1", pickup, drop), 1);
    let order = sent_order(&dispatch(&mut f, 2_000));
    let mut s = driving("agv-1", 2, start, &order, ActionStatus::Waiting, ActionStatus::Waiting);
    s.errors.push(VehicleError {
        error_type: "motorFault".to_owned(),
        error_level: ErrorLevel::Fatal,
        error_references: Vec::new(),
        error_description: None,
    });
    let e = f.on_state("agv-1", s, &Clock::at(2_500));
    assert_eq!(notices(&e), ["taken_back", "cancel_sent"]);
    assert!(f.order("t1").unwrap().failure.unwrap().contains("motorFault"));
    // In error the vehicle is not free.
    assert!(dispatch(&mut f, 2_600).is_empty());

    // Healthy again (it cancelled): attempt 2, whose pick fails: no attempts left.
    f.on_state("agv-1", state("agv-1", 3, start, None), &Clock::at(3_000));
    let order = sent_order(&dispatch(&mut f, 3_100));
    assert_eq!(order.order_id, "t1-2");
    let e = f.on_state(
        "agv-1",
        driving("agv-1", 4, pickup, &order, ActionStatus::Failed, ActionStatus::Waiting),
        &Clock::at(4_000),
    );
    assert_eq!(notices(&e), ["failed", "cancel_sent"]);
    let failed = e
        .iter()
        .find_map(|e| match e {
            Effect::Save(s) => Some(s.order.clone()),
            _ => None,
        })
        .unwrap();
    assert_eq!(failed.status, TransportStatus::Failed);
    assert!(failed.failure.unwrap().contains("pick failed"));
    assert!(f.order("t1").is_none());
}

#[test]
fn an_order_the_vehicle_never_shows_is_sent_again_then_taken_back() {
    let (start, pickup, drop) = cells();
    let mut f = fleet(Settings { resend_after_ms: 1_000, max_resends: 2, ..Settings::default() });
    f.on_state("agv-1", state("agv-1", 1, start, None), &Clock::at(0));
    f.submit(transport("t1", pickup, drop), 1);
    let order = sent_order(&dispatch(&mut f, 0));
    assert!(f.tick(&Clock::at(500)).is_empty());
    let e = f.tick(&Clock::at(1_000));
    assert_eq!(notices(&e), ["resent"]);
    let again = Order::from_json(&published(&e)[0].payload).unwrap();
    assert_eq!(again.order_id, order.order_id);
    assert_eq!(again.header.header_id, order.header.header_id + 1, "a new header id per message");
    assert_eq!(notices(&f.tick(&Clock::at(2_000))), ["resent"]);
    let e = f.tick(&Clock::at(3_000));
    assert_eq!(notices(&e), ["taken_back", "cancel_sent"]);
    assert_eq!(f.order("t1").unwrap().status, TransportStatus::Queued);
}

#[test]
fn a_rejected_order_or_another_order_is_not_trusted() {
    let (start, pickup, drop) = cells();
    let mut f = fleet(Settings::default());
    f.on_state("agv-1", state("agv-1", 1, start, None), &Clock::at(0));
    f.submit(transport("t1", pickup, drop), 1);
    sent_order(&dispatch(&mut f, 0));
    let mut rejected = state("agv-1", 2, start, None);
    rejected.errors.push(VehicleError {
        error_type: "orderError".to_owned(),
        error_level: ErrorLevel::Warning,
        error_references: Vec::new(),
        error_description: Some("first node is not where I am".to_owned()),
    });
    let e = f.on_state("agv-1", rejected, &Clock::at(100));
    assert_eq!(notices(&e), ["taken_back"]);
    assert!(f.order("t1").unwrap().failure.unwrap().contains("rejected the order: orderError"));

    // Sent again (attempt 2); the vehicle shows it, then reports someone else's order.
    f.on_state("agv-1", state("agv-1", 3, start, None), &Clock::at(200));
    let order = sent_order(&dispatch(&mut f, 200));
    f.on_state(
        "agv-1",
        driving("agv-1", 4, start, &order, ActionStatus::Waiting, ActionStatus::Waiting),
        &Clock::at(300),
    );
    let mut foreign = state("agv-1", 5, start, None);
    foreign.order_id = "someone-else".to_owned();
    let e = f.on_state("agv-1", foreign, &Clock::at(400));
    assert_eq!(notices(&e), ["unknown_order", "taken_back"]);
    assert_eq!(f.order("t1").unwrap().status, TransportStatus::Queued);
}

#[test]
fn states_that_do_not_belong_are_ignored() {
    let (start, _, _) = cells();
    let known: std::collections::BTreeSet<String> = ["agv-1".to_owned()].into();
    let mut f = fleet(Settings { vehicles: Some(known), ..Settings::default() });
    // The header names another vehicle than the topic.
    let e = f.on_state("agv-1", state("agv-9", 1, start, None), &Clock::at(0));
    assert_eq!(notices(&e), ["ignored_state"]);
    // Not one of the configured vehicles.
    let e = f.on_state("agv-2", state("agv-2", 1, start, None), &Clock::at(0));
    assert_eq!(notices(&e), ["ignored_state"]);
    // Off the map: tracked, but without a cell, so never free.
    let mut off = state("agv-1", 2, start, None);
    off.agv_position.as_mut().unwrap().x = -100.0;
    let e = f.on_state("agv-1", off, &Clock::at(0));
    assert_eq!(notices(&e), ["ignored_state"]);
    assert_eq!(f.vehicles().len(), 1);
    assert_eq!(f.vehicles()[0].condition, "busy");
    assert!(f.vehicles()[0].cell.is_none());
    // Another map.
    let mut other_map = state("agv-1", 3, start, None);
    other_map.agv_position.as_mut().unwrap().map_id = "B".to_owned();
    assert_eq!(notices(&f.on_state("agv-1", other_map, &Clock::at(0))), ["ignored_state"]);
}

#[test]
fn a_restarted_manager_follows_running_attempts_and_requeues_unclaimed_ones() {
    let (start, pickup, drop) = cells();
    let mut before = fleet(Settings::default());
    before.on_state("agv-1", state("agv-1", 1, start, None), &Clock::at(0));
    before.on_state("agv-2", state("agv-2", 1, drop, None), &Clock::at(0));
    before.submit(transport("t1", pickup, drop), 1);
    before.submit(transport("t2", drop, pickup), 2);
    before.submit(transport("t3", pickup, pickup), 3);
    let effects = dispatch(&mut before, 0);
    // What the store would hold: the last save of each order.
    let mut rows: std::collections::BTreeMap<String, Stored> = Default::default();
    for id in ["t1", "t2", "t3"] {
        let order = before.order(id).unwrap();
        rows.insert(id.to_owned(), Stored { seq: 0, order, vda_order: None });
    }
    for e in &effects {
        if let Effect::Save(s) = e {
            rows.insert(s.order.id.clone(), s.clone());
        }
    }
    let orders: Vec<Order> =
        published(&effects).iter().map(|o| Order::from_json(&o.payload).unwrap()).collect();
    assert_eq!(orders.len(), 2);

    let mut after = fleet(Settings { restore_grace_ms: 5_000, ..Settings::default() });
    after.restore(rows.into_values().collect());
    assert_eq!(after.orders_by_status().get(&TransportStatus::Assigned), Some(&2));
    // agv-1 reports its order after the restart and goes on with it; agv-2 never comes back.
    let mine = orders.iter().find(|o| o.header.serial_number == "agv-1").unwrap();
    let transport_id = mine.order_id.trim_end_matches("-1").to_owned();
    after.on_state(
        "agv-1",
        driving("agv-1", 9, pickup, mine, ActionStatus::Finished, ActionStatus::Waiting),
        &Clock::at(1_000),
    );
    assert_eq!(after.order(&transport_id).unwrap().status, TransportStatus::Picked);
    let e = after.tick(&Clock::at(5_000));
    assert_eq!(notices(&e), ["taken_back"]);
    assert_eq!(after.orders_by_status().get(&TransportStatus::Queued), Some(&2));
}

#[test]
fn every_published_message_validates_against_the_vda5050_schemas() {
    let (start, pickup, drop) = cells();
    let mut f = fleet(Settings {
        pick_duration_s: Some(2.0),
        drop_duration_s: Some(1.5),
        ..Settings::default()
    });
    f.on_state("agv-1", state("agv-1", 1, start, None), &Clock::at(1_000));
    f.submit(transport("t1", pickup, drop), 1);
    let mut all = dispatch(&mut f, 2_000);
    all.extend(f.on_connection("agv-1", ConnectionState::ConnectionBroken, &Clock::at(3_000)));
    all.extend(f.on_connection("agv-1", ConnectionState::Online, &Clock::at(4_000)));
    let out = published(&all);
    assert_eq!(out.len(), 2, "an order and a cancelOrder");
    for message in out {
        let schema = match message.subtopic {
            Subtopic::Order => "order",
            _ => "instantActions",
        };
        crate::schema::check(schema, &message.payload);
    }
}

#[test]
fn vehicles_are_served_in_natural_serial_order() {
    let mut serials = ["agv-10", "agv-2", "agv-1", "b", "agv-02x", "agv-99999999999999999999"];
    serials.sort_by(|a, b| natural(a).cmp(&natural(b)));
    assert_eq!(serials, ["agv-1", "agv-02x", "agv-2", "agv-10", "agv-99999999999999999999", "b"]);
    let area = layout().main_area();
    let mut f = fleet(Settings::default());
    for (i, serial) in ["agv-10", "agv-2", "agv-1"].into_iter().enumerate() {
        f.on_state(serial, state(serial, 1, area[i * 7], None), &Clock::at(0));
    }
    let names: Vec<String> = f.vehicles().into_iter().map(|v| v.serial_number).collect();
    assert_eq!(names, ["agv-1", "agv-2", "agv-10"]);
}

#[test]
fn a_vehicle_that_makes_no_progress_has_its_order_taken_back() {
    let (start, pickup, drop) = cells();
    let settings = Settings { stall_after_s: 60.0, time_scale: 10.0, ..Settings::default() };
    let mut f = fleet(settings);
    f.on_state("agv-1", state("agv-1", 1, start, None), &Clock::at(0));
    f.submit(transport("t1", pickup, drop), 1);
    let order = sent_order(&dispatch(&mut f, 0));
    let mut s = driving("agv-1", 2, start, &order, ActionStatus::Waiting, ActionStatus::Waiting);
    f.on_state("agv-1", s.clone(), &Clock::at(100));
    // A new node at 3 s (30 fleet seconds) resets the clock; states without progress do not.
    s.last_node_sequence_id = 2;
    f.on_state("agv-1", s.clone(), &Clock::at(3_000));
    f.on_state("agv-1", s.clone(), &Clock::at(8_000));
    assert!(f.tick(&Clock::at(8_999)).is_empty());
    let e = f.tick(&Clock::at(9_000));
    assert_eq!(notices(&e), ["taken_back", "cancel_sent"]);
    assert!(f.order("t1").unwrap().failure.unwrap().contains("no new node"));
}

#[test]
fn with_more_free_vehicles_than_orders_the_nearest_one_takes_the_oldest() {
    let (start, pickup, drop) = cells();
    let mut f = fleet(Settings::default());
    f.on_state("agv-1", state("agv-1", 1, start, None), &Clock::at(0));
    f.on_state("agv-2", state("agv-2", 1, drop, None), &Clock::at(0));
    // The order's pickup is the other vehicle's cell: agv-2 is 0 cells from it.
    f.submit(transport("t1", drop, pickup), 1);
    let order = sent_order(&dispatch(&mut f, 100));
    assert_eq!(order.header.serial_number, "agv-2");
    // With as many orders as free vehicles, serial order: agv-1 decides first.
    let mut g = fleet(Settings::default());
    g.on_state("agv-1", state("agv-1", 1, start, None), &Clock::at(0));
    g.on_state("agv-2", state("agv-2", 1, drop, None), &Clock::at(0));
    g.submit(transport("t1", drop, pickup), 1);
    g.submit(transport("t2", pickup, drop), 2);
    let effects = dispatch(&mut g, 100);
    let first = published(&effects).into_iter().find(|o| o.subtopic == Subtopic::Order).unwrap();
    assert_eq!(first.topic, "uagv/v2/acme/agv-1/order");
}

/// MPDM that notes each request's clock.
#[derive(Default)]
struct ClockSpy(std::sync::Mutex<Vec<f64>>);

impl Policy for ClockSpy {
    fn name(&self) -> &str {
        "clock-spy"
    }

    fn choose(
        &self,
        request: &AllocationRequest<'_>,
        rng: &mut dyn RngCore,
    ) -> Result<dcmrta_alloc::Choice, PolicyError> {
        self.0.lock().unwrap().push(request.time);
        Mpdm.choose(request, rng)
    }
}

#[test]
fn the_request_clock_is_unix_time_at_start_plus_fleet_seconds_within_the_clock_limit() {
    let (start, pickup, drop) = cells();
    let started_ms = 1_797_712_820_049;
    for (scale, expected) in [(1.0, 1_797_712_830.049), (1000.0, 1_797_712_820.049 + 10_000.0)] {
        let mut f =
            fleet_started(Settings { time_scale: scale, ..Settings::default() }, started_ms);
        let now = Clock::at(started_ms + 10_000);
        f.on_state("agv-1", state("agv-1", 1, start, None), &now);
        f.submit(transport("o", pickup, drop), 1);
        let spy = ClockSpy::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let (serial, _) = f.dispatch_one(&spy, &mut rng, &HashSet::new(), &now).unwrap();
        assert_eq!(serial, "agv-1");
        let times = spy.0.into_inner().unwrap();
        assert_eq!(times.len(), 1);
        assert!((times[0] - expected).abs() < 1e-3, "scale {scale}: clock {}", times[0]);
        // The whole Unix time times the scale would be 1.8e12 s, past the service's limit.
        assert!(times[0] <= dcmrta_api::MAX_CLOCK_S, "scale {scale}: clock {}", times[0]);
    }
}
