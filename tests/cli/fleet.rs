//! `dcmrta fleet` against a real MQTT broker: transport orders over REST, the adapter's
//! refusals, and bad messages on the vehicles' topics. The broker is Mosquitto on
//! 127.0.0.1:1883 (`.ci/run` makes sure one runs); without one these tests print `SKIPPED:`
//! and pass, unless `DCMRTA_REQUIRE_MQTT=1`. Every test uses its own manufacturer, so tests
//! running at once never see each other's vehicles.

use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use dcmrta_api::{ProblemKind, TransportOrder, TransportStatus, VehicleList};

use crate::service::support::{
    Response, Server, logged_decisions, sqlite_url, temp_dir, try_request,
};

const BROKER: &str = "127.0.0.1:1883";

/// Whether the broker is there; else prints why the test did not run (or fails, when
/// `DCMRTA_REQUIRE_MQTT=1`).
pub fn broker_or_skip(test: &str) -> bool {
    let up = TcpStream::connect_timeout(&BROKER.parse().unwrap(), Duration::from_secs(1)).is_ok();
    if !up {
        let required = std::env::var("DCMRTA_REQUIRE_MQTT").is_ok_and(|v| v == "1");
        assert!(!required, "DCMRTA_REQUIRE_MQTT=1 but no MQTT broker answers on {BROKER}");
        println!("SKIPPED: {test}: no MQTT broker on {BROKER}");
    }
    up
}

/// A manufacturer name no other test run uses.
pub fn manufacturer(test: &str) -> String {
    format!("t{}-{test}", std::process::id())
}

/// A child process killed when dropped.
pub struct Running {
    pub child: Child,
    /// Standard output lines after the first.
    _lines: mpsc::Receiver<String>,
}

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Running {
    /// Starts `args` and waits (at most 60 s) for a standard-output line containing `ready`,
    /// which it returns.
    pub fn start(args: &[&str], ready: &str) -> (Running, String) {
        let mut child = Command::new(env!("CARGO_BIN_EXE_dcmrta"))
            .args(args)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .spawn()
            .expect("the binary runs");
        let stdout = child.stdout.take().expect("piped");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match rx.recv_timeout(left) {
                Ok(line) if line.contains(ready) => {
                    return (Running { child, _lines: rx }, line);
                }
                Ok(_) => {}
                Err(_) => panic!("{args:?} did not print a line with {ready:?} within 60 s"),
            }
        }
    }
}

/// A running adapter and its REST address.
pub struct Fleet {
    pub process: Running,
    pub addr: String,
}

impl Fleet {
    /// Starts `dcmrta fleet` for `manufacturer` on layout A with database `db` and `extra`
    /// flags.
    pub fn start(manufacturer: &str, db: &str, extra: &[&str]) -> Fleet {
        let mut args = vec![
            "fleet",
            "--layout",
            "A",
            "--manufacturer",
            manufacturer,
            "--listen",
            "127.0.0.1:0",
            "--database-url",
            db,
        ];
        args.extend_from_slice(extra);
        let (process, line) = Running::start(&args, "dcmrta fleet listening on http://");
        let addr = line
            .split("http://")
            .nth(1)
            .and_then(|rest| rest.split_whitespace().next())
            .expect("an address")
            .to_owned();
        Fleet { process, addr }
    }

    pub fn post(&self, body: &str) -> Response {
        try_request(&self.addr, "POST", "/v1/transport-orders", "", body).expect("an answer")
    }

    pub fn get(&self, path: &str) -> Response {
        try_request(&self.addr, "GET", path, "", "").expect("an answer")
    }

    pub fn order(&self, id: &str) -> TransportOrder {
        let r = self.get(&format!("/v1/transport-orders/{id}"));
        assert_eq!(r.status, 200, "{r}");
        r.json()
    }

    /// The value of the metric line starting with `prefix` (e.g. a family with its labels).
    pub fn metric(&self, prefix: &str) -> f64 {
        let text = self.get("/metrics").body;
        text.lines()
            .find(|l| l.starts_with(prefix))
            .and_then(|l| l.rsplit(' ').next())
            .and_then(|v| v.parse().ok())
            .unwrap_or(0.0)
    }

    /// Waits until every order in `ids` is delivered (or failed), at most `timeout`.
    pub fn wait_final(&self, ids: &[String], timeout: Duration) -> Vec<TransportOrder> {
        let deadline = Instant::now() + timeout;
        loop {
            let orders: Vec<TransportOrder> = ids.iter().map(|id| self.order(id)).collect();
            let open = orders.iter().filter(|o| !o.status.is_final()).count();
            if open == 0 {
                return orders;
            }
            assert!(
                Instant::now() < deadline,
                "{open} of {} orders not final after {timeout:?}: {:?}",
                ids.len(),
                orders.iter().filter(|o| !o.status.is_final()).take(3).collect::<Vec<_>>()
            );
            std::thread::sleep(Duration::from_millis(250));
        }
    }
}

/// A SQLite database in a fresh directory for `test`.
pub fn sqlite(test: &str) -> String {
    let dir = temp_dir(&format!("fleet-{test}"));
    format!("sqlite://{}?mode=rwc", dir.join("fleet.db").display())
}

/// A raw MQTT client for the tests: publishes what a broken vehicle might.
pub fn publisher(id: &str) -> rumqttc::Client {
    let options = rumqttc::MqttOptions::new(id, "127.0.0.1", 1883);
    let (client, mut connection) = rumqttc::Client::new(options, 64);
    std::thread::spawn(move || for _ in connection.iter() {});
    client
}

#[test]
fn transport_orders_are_refused_with_precise_problems_and_accepted_once() {
    if !broker_or_skip("fleet refusals") {
        return;
    }
    let m = manufacturer("refusals");
    let fleet = Fleet::start(&m, &sqlite("refusals"), &["--policy", "mpdm"]);
    let layout = dcmrta_layout::builtin("A").unwrap();
    let area = layout.main_area();
    let (p, d) = (area[0], area[area.len() - 1]);
    let body = format!(
        r#"{{"id":"o-1","pickup":{{"x":{},"y":{}}},"drop":{{"x":{},"y":{}}}}}"#,
        p.x, p.y, d.x, d.y
    );
    let created = fleet.post(&body);
    assert_eq!(created.status, 201, "{created}");
    assert_eq!(created.header("location"), Some("/v1/transport-orders/o-1"));
    let order: TransportOrder = created.json();
    assert_eq!(order.status, TransportStatus::Queued);
    // The same body again (other spacing): the stored order, not a second one.
    let again = fleet.post(&body.replace(',', ", "));
    assert_eq!(again.status, 200, "{again}");
    // The same id with another drop: a conflict.
    let other = body.replace(&format!(r#""x":{}"#, d.x), &format!(r#""x":{}"#, p.x));
    let conflict = fleet.post(&other);
    assert_eq!(
        (conflict.status, conflict.problem().problem_kind()),
        (409, Some(ProblemKind::Conflict))
    );

    let blocked = (0..layout.height())
        .flat_map(|y| (0..layout.width()).map(move |x| dcmrta_layout::Cell::new(x, y)))
        .find(|c| !layout.is_passable(*c))
        .expect("layout A has shelves");
    let cases = [
        ("{", 400, ProblemKind::MalformedJson, "EOF"),
        (r#"{"id":"x","pickup":{"x":1,"y":1}}"#, 422, ProblemKind::InvalidBody, "drop"),
        (
            r#"{"id":"a b","pickup":{"x":1,"y":1},"drop":{"x":1,"y":1}}"#,
            422,
            ProblemKind::InvalidBody,
            "1 to 64 characters",
        ),
        (
            r#"{"id":"x","pickup":{"x":5000,"y":1},"drop":{"x":1,"y":1}}"#,
            422,
            ProblemKind::OffGrid,
            "pickup cell (5000, 1) is outside",
        ),
        (
            r#"{"id":"x","pickup":{"x_m":-3.0,"y_m":1.0},"drop":{"x":1,"y":1}}"#,
            422,
            ProblemKind::OffGrid,
            "pickup at (-3, 1) m",
        ),
        (
            &format!(
                r#"{{"id":"x","pickup":{{"x":{},"y":{}}},"drop":{{"x":1,"y":1}}}}"#,
                blocked.x, blocked.y
            ),
            422,
            ProblemKind::BlockedCell,
            "is blocked",
        ),
    ];
    for (body, status, kind, detail) in cases {
        let r = fleet.post(body);
        assert_eq!(r.status, status, "{body}: {r}");
        assert_eq!(r.content_type(), "application/problem+json");
        let problem = r.problem();
        assert_eq!(problem.problem_kind(), Some(kind), "{body}: {r}");
        assert!(problem.detail.contains(detail), "{body}: {}", problem.detail);
    }
    let missing = fleet.get("/v1/transport-orders/nope");
    assert_eq!(missing.problem().problem_kind(), Some(ProblemKind::NotFound));
    assert_eq!(fleet.metric("dcmrta_fleet_rejected_requests_total{problem=\"off-grid\"}"), 2.0);
    // Ready: connected to the broker, the database answers.
    let ready = fleet.get("/readyz");
    assert_eq!(ready.status, 200, "{ready}");
}

#[test]
fn bad_messages_on_the_vehicle_topics_are_counted_and_never_crash_the_adapter() {
    if !broker_or_skip("fleet bad messages") {
        return;
    }
    let m = manufacturer("badmsg");
    let fleet = Fleet::start(&m, &sqlite("badmsg"), &["--policy", "mpdm", "--vehicles", "agv-1"]);
    wait_for(|| fleet.get("/readyz").status == 200, "the adapter to subscribe");
    let client = publisher(&format!("{m}-bad"));
    let topic = |serial: &str, sub: &str| format!("uagv/v2/{m}/{serial}/{sub}");
    let publish = |t: String, payload: &str| {
        client.publish(t, rumqttc::QoS::AtLeastOnce, false, payload.as_bytes().to_vec()).unwrap();
    };
    publish(topic("agv-1", "state"), "{not json");
    publish(topic("agv-1", "state"), r#"{"headerId": 1, "orderId": 7}"#);
    publish(topic("agv-1", "connection"), r#"{"connectionState": "SOMETIMES"}"#);
    let state = |serial: &str| {
        format!(
            r#"{{"headerId":1,"timestamp":"2026-12-19T00:00:00Z","version":"2.1.0","manufacturer":"{m}",
            "serialNumber":"{serial}","orderId":"","orderUpdateId":0,"lastNodeId":"","lastNodeSequenceId":0,
            "nodeStates":[],"edgeStates":[],"driving":false,"actionStates":[],
            "batteryState":{{"batteryCharge":80,"charging":false}},"operatingMode":"AUTOMATIC","errors":[],
            "safetyState":{{"eStop":"NONE","fieldViolation":false}},
            "agvPosition":{{"x":-50.0,"y":2.0,"theta":0,"mapId":"A","positionInitialized":true}}}}"#
        )
    };
    // Not one of the configured vehicles; and a known one whose position is off the map.
    publish(topic("agv-9", "state"), &state("agv-9"));
    publish(topic("agv-1", "state"), &state("agv-1"));
    wait_for(
        || fleet.metric("dcmrta_fleet_events_total{event=\"ignored_state\"}") >= 2.0,
        "the ignored states to be counted",
    );
    assert_eq!(fleet.metric("dcmrta_fleet_bad_messages_total{reason=\"invalid_json\"}"), 1.0);
    assert_eq!(fleet.metric("dcmrta_fleet_bad_messages_total{reason=\"invalid_state\"}"), 1.0);
    assert_eq!(fleet.metric("dcmrta_fleet_bad_messages_total{reason=\"invalid_connection\"}"), 1.0);
    let vehicles: VehicleList = fleet.get("/v1/vehicles").json();
    assert_eq!(vehicles.vehicles.len(), 1, "{vehicles:?}");
    assert_eq!(vehicles.vehicles[0].serial_number, "agv-1");
    assert_eq!(vehicles.vehicles[0].cell, None);
    assert_eq!(fleet.get("/healthz").status, 200);
}

/// Waits (at most 20 s) for `condition`.
pub fn wait_for(condition: impl Fn() -> bool, what: &str) {
    let deadline = Instant::now() + Duration::from_secs(20);
    while !condition() {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Every message published under `uagv/v2/{manufacturer}/…`, collected by a subscriber of its
/// own (started before the vehicles and the adapter, so it sees everything).
pub struct Watcher {
    messages: std::sync::Arc<std::sync::Mutex<Vec<(String, String)>>>,
    _client: rumqttc::Client,
}

impl Watcher {
    pub fn start(manufacturer: &str) -> Watcher {
        let mut options =
            rumqttc::MqttOptions::new(format!("{manufacturer}-watch"), "127.0.0.1", 1883);
        // States of vehicles with long orders are larger than rumqttc's 10 KiB default.
        options.set_max_packet_size(1 << 20, 1 << 20);
        let (client, mut connection) = rumqttc::Client::new(options, 64);
        let messages = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let seen = messages.clone();
        let (subscribed, wait) = mpsc::channel();
        let subscriber = client.clone();
        let filter = format!("uagv/v2/{manufacturer}/#");
        std::thread::spawn(move || {
            for event in connection.iter() {
                match event {
                    Ok(rumqttc::Event::Incoming(rumqttc::Packet::ConnAck(_))) => {
                        let _ = subscriber.try_subscribe(filter.clone(), rumqttc::QoS::AtLeastOnce);
                    }
                    Ok(rumqttc::Event::Incoming(rumqttc::Packet::SubAck(_))) => {
                        let _ = subscribed.send(());
                    }
                    Ok(rumqttc::Event::Incoming(rumqttc::Packet::Publish(p))) => {
                        let text = String::from_utf8_lossy(&p.payload).into_owned();
                        seen.lock().unwrap().push((p.topic.clone(), text));
                    }
                    Ok(_) => {}
                    Err(_) => std::thread::sleep(Duration::from_millis(100)),
                }
            }
        });
        wait.recv_timeout(Duration::from_secs(10)).expect("the watcher subscribed");
        Watcher { messages, _client: client }
    }

    pub fn messages(&self) -> Vec<(String, String)> {
        self.messages.lock().unwrap().clone()
    }
}

/// The violations of `message` against the VDA 5050 2.1.0 schema `name` in `shared/schemas`
/// (beside the repository); `None` (after saying so) when the schemas are not there and
/// `DCMRTA_REQUIRE_SCHEMAS` is not 1.
fn schema_violations(name: &str, message: &str) -> Option<Vec<String>> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(format!("../shared/schemas/vda5050_release_2.1.0_{name}.schema.json"));
    let Ok(text) = std::fs::read_to_string(&path) else {
        let required = std::env::var("DCMRTA_REQUIRE_SCHEMAS").is_ok_and(|v| v == "1");
        assert!(!required, "DCMRTA_REQUIRE_SCHEMAS=1 but {} cannot be read", path.display());
        println!("SKIPPED: {} not found, {name} messages were not checked", path.display());
        return None;
    };
    let schema: serde_json::Value = serde_json::from_str(&text).unwrap();
    let validator = jsonschema::options()
        .should_validate_formats(true)
        .build(&schema)
        .expect("the schema compiles");
    let instance: serde_json::Value = serde_json::from_str(message).expect("the message is JSON");
    Some(
        validator.iter_errors(&instance).map(|e| format!("{e} at {}", e.instance_path())).collect(),
    )
}

/// Checks every watched message against its schema (connection messages, which the 2.1.0
/// schema set lacks, by their fields); returns how many of each subtopic there were.
fn check_messages(messages: &[(String, String)]) -> std::collections::BTreeMap<String, usize> {
    let mut counts = std::collections::BTreeMap::new();
    for (topic, payload) in messages {
        let subtopic = topic.rsplit('/').next().unwrap().to_owned();
        match subtopic.as_str() {
            "order" | "instantActions" | "state" => {
                if let Some(errors) = schema_violations(&subtopic, payload) {
                    assert!(errors.is_empty(), "{topic}: {errors:#?}\n{payload}");
                }
            }
            "connection" => {
                let c: serde_json::Value = serde_json::from_str(payload).unwrap();
                for field in ["headerId", "timestamp", "version", "manufacturer", "serialNumber"] {
                    assert!(c.get(field).is_some(), "{topic}: no {field}: {payload}");
                }
                let state = c["connectionState"].as_str().unwrap();
                assert!(["ONLINE", "OFFLINE", "CONNECTIONBROKEN"].contains(&state), "{payload}");
            }
            other => panic!("unexpected subtopic {other} on {topic}"),
        }
        *counts.entry(subtopic).or_insert(0) += 1;
    }
    counts
}

/// `dcmrta agvs` for `manufacturer` on layout A, waiting until its vehicles are online.
pub fn agvs(manufacturer: &str, count: usize, speed: f64, extra: &[&str]) -> Running {
    let (count, speed) = (count.to_string(), speed.to_string());
    let mut args = vec![
        "agvs",
        "--layout",
        "A",
        "--manufacturer",
        manufacturer,
        "--count",
        &count,
        "--speed",
        &speed,
        "--seed",
        "1",
        "--action-duration-s",
        "0",
    ];
    args.extend_from_slice(extra);
    Running::start(&args, "vehicles online").0
}

/// The simulator's first `n` tasks of seed 1 on layout A, posted as orders `t0`, `t1`, …
fn post_tasks(fleet: &Fleet, n: usize) -> Vec<String> {
    let layout = dcmrta_layout::builtin("A").unwrap();
    let tasks = dcmrta_sim::generate_tasks(&layout, dcmrta_sim::TaskMode::Gaussian, n, 1).unwrap();
    tasks
        .iter()
        .enumerate()
        .map(|(i, t)| {
            let id = format!("t{i}");
            let body = format!(
                r#"{{"id":"{id}","pickup":{{"x":{},"y":{}}},"drop":{{"x":{},"y":{}}}}}"#,
                t.origin.x, t.origin.y, t.destination.x, t.destination.y
            );
            let r = fleet.post(&body);
            assert_eq!(r.status, 201, "{r}");
            id
        })
        .collect()
}

/// The in-process simulator's total TTD for the same run (A*+ORCA, 10 robots, queue 10).
fn simulated_ttd(policy: &str, tasks: usize) -> f64 {
    let tasks = tasks.to_string();
    let report = crate::sim_json(&[
        "--layout", "A", "--nav", "orca", "--robots", "10", "--tasks", &tasks, "--queue", "10",
        "--seed", "1", "--policy", policy,
    ]);
    report["ttd"].as_f64().unwrap()
}

const SPEED: f64 = 25.0;

/// 10 mock vehicles, 100 orders through the MQTT loop with `policy`: all delivered, once each;
/// returns the total TTD and checks every message either side published.
fn deliver_hundred(test: &str, policy: &str) -> f64 {
    let m = manufacturer(test);
    let watcher = Watcher::start(&m);
    let speed = SPEED.to_string();
    let serials: Vec<String> = (1..=10).map(|i| format!("agv-{i}")).collect();
    let serials = serials.join(",");
    // As in the simulator, the queue is full and every vehicle known at the first decision:
    // the orders are posted first, and the adapter waits for its ten vehicles.
    let fleet = Fleet::start(
        &m,
        &sqlite(test),
        &[
            "--policy",
            policy,
            "--time-scale",
            &speed,
            "--visible-queue",
            "10",
            "--vehicles",
            &serials,
            "--stall-after-s",
            "60",
        ],
    );
    let ids = post_tasks(&fleet, 100);
    let _vehicles = agvs(&m, 10, SPEED, &[]);
    let orders = fleet.wait_final(&ids, Duration::from_secs(240));
    let delivered = orders.iter().filter(|o| o.status == TransportStatus::Delivered).count();
    assert_eq!(
        delivered,
        100,
        "{:?}",
        orders.iter().find(|o| o.status != TransportStatus::Delivered)
    );
    assert_eq!(fleet.metric("dcmrta_fleet_events_total{event=\"delivered\"}"), 100.0);
    let counts = check_messages(&watcher.messages());
    assert!(counts.get("order").is_some_and(|&n| n >= 100), "{counts:?}");
    assert!(counts["state"] > 100, "{counts:?}");
    assert!(counts["connection"] >= 10, "{counts:?}");
    orders.iter().map(|o| o.ttd_s.unwrap()).sum()
}

#[test]
fn a_hundred_orders_through_mqtt_are_delivered_with_travel_delays_near_the_simulators() {
    if !broker_or_skip("fleet end to end") {
        return;
    }
    let mpdm = deliver_hundred("e2e-mpdm", "mpdm");
    let learned = deliver_hundred("e2e-learned", "dcmrta/A");
    let (sim_mpdm, sim_learned) = (simulated_ttd("mpdm", 100), simulated_ttd("dcmrta/A", 100));
    println!(
        "total TTD, MQTT loop vs in-process A*+ORCA: mpdm {mpdm:.1} vs {sim_mpdm:.1} s, \
         dcmrta/A {learned:.1} vs {sim_learned:.1} s"
    );
    // The loop adds what the simulator does not have: vehicles stop on their pickup and drop
    // nodes, and a state's trip to the adapter and the order's back take a tick of the mock
    // vehicles each (0.25 simulated seconds at --speed 25). Measured: +3% and +4% for MPDM,
    // +14% and +19% for the learned policy, which stayed ahead of MPDM by 8% and 4% (see the
    // README). Over the network the ranking's margin is within the run-to-run spread, and this
    // test shares the machine with others, so the ranking is asserted where it is exact: the
    // manager and the mock vehicles in one loop without a broker, over five seeds
    // (crates/dcmrta-fleet/src/manager/loop_tests.rs).
    for (loop_ttd, sim_ttd) in [(mpdm, sim_mpdm), (learned, sim_learned)] {
        let ratio = loop_ttd / sim_ttd;
        assert!((0.9..=1.4).contains(&ratio), "loop {loop_ttd} vs simulator {sim_ttd}");
    }
}

/// `--server`: the adapter asks a running `dcmrta serve` for every decision over its
/// WebSocket. At `--time-scale 100` a clock of Unix seconds times the scale would pass the
/// service's clock limit and have every decision refused; the adapter's clock (Unix time at
/// its start plus fleet seconds since) stays within it, so every order is delivered and every
/// decision is in the service's log.
#[test]
fn orders_are_delivered_with_every_decision_made_by_a_running_service() {
    if !broker_or_skip("fleet --server") {
        return;
    }
    let m = manufacturer("server");
    let service_db = sqlite_url(&temp_dir("fleet-server-service"));
    let server = Server::start(&service_db, &[]);
    let (speed, ws) = ("100", server.ws_url());
    let fleet = Fleet::start(
        &m,
        &sqlite("server"),
        &[
            "--server",
            &ws,
            "--policy",
            "mpdm",
            "--time-scale",
            speed,
            "--visible-queue",
            "10",
            "--vehicles",
            "agv-1,agv-2,agv-3",
            "--stall-after-s",
            "60",
        ],
    );
    let ids = post_tasks(&fleet, 12);
    let _vehicles = agvs(&m, 3, 100.0, &[]);
    let orders = fleet.wait_final(&ids, Duration::from_secs(120));
    let undelivered: Vec<_> =
        orders.iter().filter(|o| o.status != TransportStatus::Delivered).collect();
    assert!(undelivered.is_empty(), "{undelivered:?}");
    drop(fleet);
    assert!(server.stop().success());
    // Every order was assigned by at least one of the service's decisions, on layout A.
    let decisions = logged_decisions(&service_db);
    assert!(decisions.len() >= ids.len(), "{} decisions for {} orders", decisions.len(), ids.len());
    assert!(decisions.iter().all(|(_, layout, _)| layout == "A"), "{decisions:?}");
}

/// How many distinct VDA 5050 orders of each transport order the vehicles reported with their
/// drop finished, from the watched states (order ids are `{transport}-{attempt}`).
fn drops_by_transport(messages: &[(String, String)]) -> std::collections::BTreeMap<String, usize> {
    let mut orders: std::collections::BTreeSet<String> = Default::default();
    for (topic, payload) in messages.iter().filter(|(t, _)| t.ends_with("/state")) {
        let state: serde_json::Value = serde_json::from_str(payload).unwrap();
        let order = state["orderId"].as_str().unwrap_or("");
        let dropped = state["actionStates"].as_array().into_iter().flatten().any(|a| {
            a["actionId"].as_str() == Some(&format!("{order}-drop"))
                && a["actionStatus"] == "FINISHED"
        });
        if dropped && !order.is_empty() {
            orders.insert(format!("{topic} {order}"));
        }
    }
    let mut by_transport = std::collections::BTreeMap::new();
    for entry in orders {
        let order = entry.split(' ').nth(1).unwrap();
        let transport = order.rsplit_once('-').map_or(order, |(t, _)| t).to_owned();
        *by_transport.entry(transport).or_insert(0) += 1;
    }
    by_transport
}

#[test]
fn an_adapter_killed_mid_run_resumes_from_its_database_and_delivers_every_order_once() {
    if !broker_or_skip("fleet kill and restart") {
        return;
    }
    let m = manufacturer("kill");
    let watcher = Watcher::start(&m);
    let _vehicles = agvs(&m, 10, SPEED, &[]);
    let db = sqlite("kill");
    let speed = SPEED.to_string();
    let flags = ["--policy", "mpdm", "--time-scale", speed.as_str(), "--visible-queue", "10"];
    let first = Fleet::start(&m, &db, &flags);
    let ids = post_tasks(&first, 40);
    wait_for(
        || first.metric("dcmrta_fleet_events_total{event=\"delivered\"}") >= 5.0,
        "the first deliveries",
    );
    // SIGKILL: no shutdown, no last write.
    let mut process = first.process;
    process.child.kill().unwrap();
    process.child.wait().unwrap();
    let second = Fleet::start(&m, &db, &flags);
    let orders = second.wait_final(&ids, Duration::from_secs(180));
    assert!(orders.iter().all(|o| o.status == TransportStatus::Delivered), "{orders:?}");
    let drops = drops_by_transport(&watcher.messages());
    assert_eq!(drops.len(), 40, "every order dropped: {drops:?}");
    assert!(drops.values().all(|&n| n == 1), "an order dropped twice: {drops:?}");
    check_messages(&watcher.messages());
}

#[test]
fn a_vehicle_that_drops_off_mid_order_has_its_order_taken_back_and_delivered_by_another() {
    if !broker_or_skip("fleet vehicle disconnect") {
        return;
    }
    let m = manufacturer("drop");
    let watcher = Watcher::start(&m);
    let speed = SPEED.to_string();
    let fleet = Fleet::start(
        &m,
        &sqlite("drop"),
        &["--policy", "mpdm", "--time-scale", &speed, "--visible-queue", "10"],
    );
    // The orders first, so every vehicle has one from its start: agv-3 is mid-order when it
    // leaves the broker uncleanly 10 simulated seconds in; it returns 60 s later.
    let ids = post_tasks(&fleet, 40);
    let _vehicles = agvs(&m, 10, SPEED, &["--fault", "disconnect:agv-3@10+60"]);
    let orders = fleet.wait_final(&ids, Duration::from_secs(180));
    assert!(orders.iter().all(|o| o.status == TransportStatus::Delivered), "{orders:?}");
    let taken: Vec<&TransportOrder> = orders
        .iter()
        .filter(|o| o.failure.as_deref().is_some_and(|f| f.contains("CONNECTIONBROKEN")))
        .collect();
    assert_eq!(taken.len(), 1, "agv-3's order was taken back once: {orders:?}");
    assert_eq!(taken[0].attempts, 2);
    assert_ne!(taken[0].vehicle.as_deref(), Some("agv-3"), "another vehicle delivered it");
    let messages = watcher.messages();
    let cancels = messages
        .iter()
        .filter(|(t, p)| t.ends_with("/agv-3/instantActions") && p.contains("cancelOrder"))
        .count();
    assert!(cancels >= 1, "agv-3 was told to cancel when it came back");
    check_messages(&messages);
}

/// A Mosquitto of the test's own on a free port, to restart at will; `None` (after saying
/// so) where the binary is missing and `DCMRTA_REQUIRE_MQTT` is not 1.
struct OwnBroker {
    port: u16,
    child: Child,
}

impl OwnBroker {
    fn binary() -> Option<&'static str> {
        ["/usr/sbin/mosquitto", "/usr/bin/mosquitto", "/usr/local/sbin/mosquitto"]
            .into_iter()
            .find(|p| std::path::Path::new(p).exists())
    }

    fn start(port: u16) -> OwnBroker {
        let binary = Self::binary().expect("mosquitto is installed");
        let child = Command::new(binary)
            .args(["-p", &port.to_string()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("mosquitto starts");
        wait_for(
            || TcpStream::connect(("127.0.0.1", port)).is_ok(),
            "the test's own broker to listen",
        );
        OwnBroker { port, child }
    }

    fn stop(mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for OwnBroker {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[test]
fn a_broker_restart_mid_run_loses_no_order_and_delivers_none_twice() {
    if !broker_or_skip("fleet broker restart") {
        return;
    }
    if OwnBroker::binary().is_none() {
        let required = std::env::var("DCMRTA_REQUIRE_MQTT").is_ok_and(|v| v == "1");
        assert!(!required, "DCMRTA_REQUIRE_MQTT=1 but no mosquitto binary to restart");
        println!("SKIPPED: fleet broker restart: no mosquitto binary");
        return;
    }
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let broker = OwnBroker::start(port);
    let url = format!("mqtt://127.0.0.1:{}", broker.port);
    let m = manufacturer("restart");
    let _vehicles = agvs(&m, 10, SPEED, &["--mqtt", &url]);
    let speed = SPEED.to_string();
    let fleet = Fleet::start(
        &m,
        &sqlite("restart"),
        &["--policy", "mpdm", "--time-scale", &speed, "--visible-queue", "10", "--mqtt", &url],
    );
    let ids = post_tasks(&fleet, 40);
    wait_for(
        || fleet.metric("dcmrta_fleet_events_total{event=\"delivered\"}") >= 5.0,
        "the first deliveries",
    );
    broker.stop();
    std::thread::sleep(Duration::from_secs(2));
    assert_eq!(fleet.get("/readyz").status, 503, "not ready without the broker");
    let _broker = OwnBroker::start(port);
    let orders = fleet.wait_final(&ids, Duration::from_secs(180));
    assert!(orders.iter().all(|o| o.status == TransportStatus::Delivered), "{orders:?}");
    // Delivered once each: the adapter counted 40 deliveries, not more.
    assert_eq!(fleet.metric("dcmrta_fleet_events_total{event=\"delivered\"}"), 40.0);
    assert_eq!(fleet.get("/readyz").status, 200);
}

#[test]
fn orders_survive_a_restart_on_postgresql_in_a_database_shared_with_the_service() {
    if !broker_or_skip("fleet on PostgreSQL") {
        return;
    }
    let Some(db) = crate::service::support::TestDatabase::create() else { return };
    // The service migrates the database first: the adapter's migrations live beside its own.
    let server = crate::service::support::Server::start(db.url(), &[]);
    assert!(server.stop().success());
    let m = manufacturer("postgres");
    let first = Fleet::start(&m, db.url(), &["--policy", "mpdm"]);
    let body = r#"{"id":"pg-1","pickup":{"x":5,"y":1},"drop":{"x":20,"y":1}}"#;
    assert_eq!(first.post(body).status, 201);
    drop(first);
    let second = Fleet::start(&m, db.url(), &["--policy", "mpdm"]);
    let order = second.order("pg-1");
    assert_eq!((order.status, order.pickup.x, order.drop.x), (TransportStatus::Queued, 5, 20));
    assert_eq!(second.post(body).status, 200, "the same order again is not a new one");
    let server = crate::service::support::Server::start(db.url(), &[]);
    assert!(server.stop().success(), "the service still starts on the shared database");
}
