//! `dcmrta agvs` as a fleet adapter sees it: mock vehicles on the real Mosquitto broker at
//! 127.0.0.1:1883, an order sent over MQTT and delivered, and the last will when the process
//! dies. Without a broker the MQTT test prints `SKIPPED:` and passes, unless
//! `DCMRTA_REQUIRE_MQTT=1`.

use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::Duration;

use dcmrta_layout::builtin;
use dcmrta_nav::{Connectivity, DistanceOracle, GridNav};
use dcmrta_vda5050::order::drop_action_id;
use dcmrta_vda5050::{
    ActionStatus, Connection, ConnectionState, MapFrame, State, Timestamp, Transport, VehicleId,
    build_order,
};
use rumqttc::{AsyncClient, Event, MqttOptions, Packet, Publish, QoS};
use tokio::sync::mpsc;

use super::check_error;

const BROKER: &str = "127.0.0.1:1883";

fn broker_up() -> bool {
    let addr = BROKER.parse().unwrap();
    TcpStream::connect_timeout(&addr, Duration::from_secs(1)).is_ok()
}

/// Kills the process when the test ends, passing or failing.
struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The first message within `timeout` for which `pick` gives something.
async fn until<T>(
    rx: &mut mpsc::UnboundedReceiver<Publish>,
    timeout: Duration,
    what: &str,
    mut pick: impl FnMut(&Publish) -> Option<T>,
) -> T {
    let deadline = tokio::time::Instant::now() + timeout;
    loop {
        match tokio::time::timeout_at(deadline, rx.recv()).await {
            Ok(Some(p)) => {
                if let Some(found) = pick(&p) {
                    return found;
                }
            }
            Ok(None) => panic!("the observer's connection ended while waiting for {what}"),
            Err(_) => panic!("no {what} within {timeout:?}"),
        }
    }
}

/// Picks the states of vehicle `serial`.
fn state_of(serial: &'static str) -> impl Fn(&Publish) -> Option<State> {
    move |p| {
        let s = State::from_json(std::str::from_utf8(&p.payload).ok()?).ok()?;
        (s.header.serial_number == serial).then_some(s)
    }
}

#[test]
fn mock_vehicles_take_an_order_over_mqtt_and_leave_a_last_will() {
    if !broker_up() {
        let required = std::env::var("DCMRTA_REQUIRE_MQTT").is_ok_and(|v| v == "1");
        assert!(!required, "DCMRTA_REQUIRE_MQTT=1 but no MQTT broker on {BROKER}");
        println!("SKIPPED: no MQTT broker on 127.0.0.1:1883");
        return;
    }
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap();
    // Unique per run, so that parallel runs (and retained messages of old ones) do not mix.
    let manufacturer = format!("agvs-test-{}-{}", std::process::id(), nanos.as_nanos());
    let log = super::temp("agvs.log");
    let mut child = Killed(
        Command::new(env!("CARGO_BIN_EXE_dcmrta"))
            .args(["agvs", "--count", "3", "--speed", "10", "--layout", "A", "--seed", "4"])
            .args(["--manufacturer", &manufacturer, "--mqtt", "mqtt://127.0.0.1:1883"])
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .expect("the binary runs"),
    );
    let (line_tx, line_rx) = std::sync::mpsc::channel();
    let stdout = child.0.stdout.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = line_tx.send(line);
        }
    });
    let online = line_rx.recv_timeout(Duration::from_secs(10)).unwrap_or_else(|_| {
        panic!("no online line: {}", std::fs::read_to_string(&log).unwrap_or_default())
    });
    let prefix = format!("uagv/v2/{manufacturer}");
    assert_eq!(online, format!("3 vehicles online on mqtt://127.0.0.1:1883 ({prefix}/…)"));

    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    runtime.block_on(async {
        let mut options = MqttOptions::new(format!("{manufacturer}-observer"), "127.0.0.1", 1883);
        options.set_max_packet_size(1 << 20, 1 << 20);
        let (client, mut events) = AsyncClient::new(options, 64);
        let (tx, mut rx) = mpsc::unbounded_channel();
        tokio::spawn(async move {
            while let Ok(event) = events.poll().await {
                if let Event::Incoming(Packet::Publish(p)) = event {
                    let _ = tx.send(p);
                }
            }
        });
        client.subscribe(format!("{prefix}/+/connection"), QoS::AtLeastOnce).await.unwrap();
        client.subscribe(format!("{prefix}/+/state"), QoS::AtLeastOnce).await.unwrap();

        // Subscribed after the vehicles came online, so ONLINE can only come retained.
        let mut online = std::collections::BTreeSet::new();
        while online.len() < 3 {
            let serial = until(&mut rx, Duration::from_secs(5), "retained ONLINE", |p| {
                let c = Connection::from_json(std::str::from_utf8(&p.payload).ok()?).ok()?;
                (p.retain && c.connection_state == ConnectionState::Online)
                    .then_some(c.header.serial_number)
            })
            .await;
            online.insert(serial);
        }
        assert_eq!(online.into_iter().collect::<Vec<_>>(), ["agv-1", "agv-2", "agv-3"]);

        let first =
            until(&mut rx, Duration::from_secs(5), "a state of agv-1", state_of("agv-1")).await;
        assert_eq!(first.header.manufacturer, manufacturer);
        assert_eq!(first.header.version, "2.1.0");
        let layout = builtin("A").unwrap();
        let frame = MapFrame::for_layout("A", &layout, 0.0, 0.0, layout.cell_size_m()).unwrap();
        let start = frame.vehicle_cell(first.agv_position.as_ref().unwrap()).unwrap();

        // A transport of a few cells each way, planned as the fleet adapter plans it.
        let nav = GridNav::new(Arc::new(layout.clone()), Connectivity::Four);
        let area = layout.main_area();
        let mut distances = Vec::new();
        nav.distances_to(start, &area, &mut distances);
        let pickup = area[distances.iter().position(|d| *d == Some(4.0)).unwrap()];
        nav.distances_to(pickup, &area, &mut distances);
        let drop = area[distances.iter().position(|d| *d == Some(4.0)).unwrap()];
        let (to_pickup, to_drop) =
            (nav.path(start, pickup).unwrap(), nav.path(pickup, drop).unwrap());
        let transport = Transport {
            order_id: "mqtt-1",
            path_to_pickup: &to_pickup,
            path_to_drop: &to_drop,
            pick_duration_s: Some(1.0),
            drop_duration_s: Some(1.0),
        };
        let vehicle = VehicleId::new(&manufacturer, "agv-1").unwrap();
        let order =
            build_order(&vehicle, &transport, &frame, 0, &Timestamp::from_unix_millis(0)).unwrap();
        client
            .publish(format!("{prefix}/agv-1/order"), QoS::AtLeastOnce, false, order.to_json())
            .await
            .unwrap();
        let delivered = until(&mut rx, Duration::from_secs(15), "the drop FINISHED", |p| {
            let s = state_of("agv-1")(p)?;
            let done = s.order_id == "mqtt-1"
                && s.action_states.iter().any(|a| {
                    a.action_id == drop_action_id("mqtt-1")
                        && a.action_status == ActionStatus::Finished
                });
            done.then_some(s)
        })
        .await;
        assert!(delivered.node_states.is_empty(), "{delivered:?}");
        assert_eq!(frame.vehicle_cell(delivered.agv_position.as_ref().unwrap()), Ok(drop));

        // Killed without a goodbye: the broker publishes agv-1's last will.
        let _ = child.0.kill();
        let _ = child.0.wait();
        until(&mut rx, Duration::from_secs(10), "CONNECTIONBROKEN of agv-1", |p| {
            let c = Connection::from_json(std::str::from_utf8(&p.payload).ok()?).ok()?;
            (c.header.serial_number == "agv-1"
                && c.connection_state == ConnectionState::ConnectionBroken)
                .then_some(())
        })
        .await;
        // Leave no retained messages of this run on the broker.
        for serial in ["agv-1", "agv-2", "agv-3"] {
            let topic = format!("{prefix}/{serial}/connection");
            client.publish(topic, QoS::AtLeastOnce, true, Vec::new()).await.unwrap();
        }
        client.disconnect().await.unwrap();
    });
}

#[test]
fn agvs_flags_are_checked() {
    check_error(&["agvs", "--speed", "0"], "--speed must be above 0");
    check_error(&["agvs", "--speed", "5000"], "at most 1000");
    check_error(&["agvs", "--state-interval-ms", "5000"], "--state-interval-ms");
    check_error(&["agvs", "--count", "0"], "--count");
    check_error(&["agvs", "--action-duration-s=-1"], "--action-duration-s");
    check_error(&["agvs", "--duration-s", "0"], "--duration-s");
    check_error(&["agvs", "--fault", "crash:agv-1@3"], "unknown kind");
    check_error(&["agvs", "--count", "2", "--fault", "stall:agv-3@1"], "no vehicle \"agv-3\"");
    check_error(&["agvs", "--mqtt", "http://127.0.0.1:1883"], "mqtt://HOST:PORT");
    check_error(&["agvs", "--manufacturer", "a/b"], "manufacturer");
    check_error(&["agvs", "--layout", "nosuch"], "nosuch");
    check_error(&["agvs", "--map-id", ""], "map id");
    check_error(&["agvs", "--log-format", "xml"], "--log-format must be text or json");
}
