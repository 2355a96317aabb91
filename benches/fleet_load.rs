//! How many vehicles one `dcmrta fleet` keeps up with: every vehicle sends its state at least
//! once a second (and on every node it reaches), and decisions should stay under 10 ms p99.
//!
//! Starts `dcmrta agvs` (the mock vehicles, one MQTT connection each, real time) and
//! `dcmrta fleet` (release builds) against the MQTT broker on 127.0.0.1:1883, keeps the
//! adapter's queue full of transport orders over REST, and after a warm-up reads the adapter's
//! `/metrics` twice, `SECONDS` apart: states taken in per second, the time a vehicle's message
//! waited for the manager (p50/p99 from the histogram's buckets, so given as the bucket bound),
//! the decision time, and the CPU each process used in the window — the broker's is the anchor
//! (it carries every message once in and once out).
//!
//!   cargo bench --bench fleet_load [-- VEHICLES [SECONDS [POLICY [LAYOUT]]]]
//!   (default: 1000 60 mpdm C-256)
//!
//! A bench binary rather than criterion: the quantities are rates and waits of three live
//! processes.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Spawns `dcmrta args` and returns it once a line of its standard output contains `ready`.
fn start(args: &[&str], ready: &str, wait: Duration) -> (Killed, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_dcmrta"))
        .args(args)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .spawn()
        .expect("the binary runs");
    let stdout = child.stdout.take().expect("piped");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let deadline = Instant::now() + wait;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok(line) if line.contains(ready) => {
                // Keep draining, or the child blocks on a full pipe.
                std::thread::spawn(move || for _ in rx {});
                return (Killed(child), line);
            }
            Ok(_) => {}
            Err(_) => panic!("{args:?} did not print {ready:?} in {wait:?}"),
        }
    }
}

/// One HTTP/1.1 request on its own connection; the body of the answer.
fn http(addr: &str, method: &str, path: &str, body: &str) -> (u16, String) {
    let mut s = TcpStream::connect(addr).expect("the adapter answers");
    let request = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\
         Content-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    );
    s.write_all(request.as_bytes()).unwrap();
    let mut raw = String::new();
    s.read_to_string(&mut raw).unwrap();
    let status = raw.get(9..12).and_then(|c| c.parse().ok()).unwrap_or(0);
    let body = raw.split_once("\r\n\r\n").map(|(_, b)| b.to_owned()).unwrap_or_default();
    (status, body)
}

/// A metric's value (first line starting with `name`).
fn value(metrics: &str, name: &str) -> f64 {
    metrics
        .lines()
        .find(|l| l.starts_with(name))
        .and_then(|l| l.rsplit(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.0)
}

/// A histogram's cumulative bucket counts by upper bound.
fn buckets(metrics: &str, family: &str) -> Vec<(f64, f64)> {
    let prefix = format!("{family}_bucket{{le=\"");
    metrics
        .lines()
        .filter_map(|l| l.strip_prefix(&prefix))
        .filter_map(|rest| {
            let (bound, count) = rest.split_once("\"} ")?;
            let bound = if bound == "+Inf" { f64::INFINITY } else { bound.parse().ok()? };
            Some((bound, count.trim().parse().ok()?))
        })
        .collect()
}

/// The bucket bound at quantile `q` of the observations between two scrapes.
fn quantile(before: &[(f64, f64)], after: &[(f64, f64)], q: f64) -> f64 {
    let deltas: Vec<(f64, f64)> =
        after.iter().zip(before).map(|(&(b, a), &(_, c))| (b, a - c)).collect();
    let total = deltas.last().map_or(0.0, |d| d.1);
    deltas.iter().find(|d| d.1 >= q * total).map_or(f64::NAN, |d| d.0)
}

/// CPU seconds (user + system) the process `pid` has used.
fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let fields: Vec<&str> =
        stat.rsplit_once(')').map(|(_, r)| r).unwrap_or("").split_whitespace().collect();
    let ticks: f64 = [11, 12].iter().filter_map(|&i| fields.get(i)?.parse::<f64>().ok()).sum();
    ticks / 100.0
}

fn broker_pid() -> Option<u32> {
    let out = Command::new("pgrep").args(["-o", "mosquitto"]).output().ok()?;
    String::from_utf8(out.stdout).ok()?.trim().parse().ok()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    let vehicles: usize = args.first().map_or(1000, |v| v.parse().expect("VEHICLES"));
    let seconds: u64 = args.get(1).map_or(60, |v| v.parse().expect("SECONDS"));
    let policy = args.get(2).map_or("mpdm", String::as_str).to_owned();
    let layout_name = args.get(3).map_or("C-256", String::as_str).to_owned();
    if TcpStream::connect("127.0.0.1:1883").is_err() {
        eprintln!("no MQTT broker on 127.0.0.1:1883; start one (e.g. mosquitto -d -p 1883)");
        std::process::exit(2);
    }
    let manufacturer = format!("bench{}", std::process::id());
    let dir = std::env::temp_dir().join(format!("dcmrta-fleet-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let db = format!("sqlite://{}?mode=rwc", dir.join("fleet.db").display());
    let count = vehicles.to_string();
    let serials: Vec<String> = (1..=vehicles).map(|i| format!("agv-{i}")).collect();
    let serials = serials.join(",");

    let (fleet, line) = start(
        &[
            "fleet",
            "--layout",
            &layout_name,
            "--manufacturer",
            &manufacturer,
            "--policy",
            &policy,
            "--listen",
            "127.0.0.1:0",
            "--database-url",
            &db,
            "--vehicles",
            &serials,
            "--max-vehicles",
            &count,
        ],
        "listening on http://",
        Duration::from_secs(60),
    );
    let addr =
        line.split("http://").nth(1).and_then(|r| r.split_whitespace().next()).unwrap().to_owned();
    let layout = dcmrta_layout::builtin(&layout_name).expect("a built-in layout");
    let tasks =
        dcmrta_sim::generate_tasks(&layout, dcmrta_sim::TaskMode::Gaussian, 200_000, 7).unwrap();
    let mut posted = 0usize;
    let mut post = |n: usize| {
        for t in tasks.iter().skip(posted).take(n) {
            let body = format!(
                r#"{{"id":"b{posted}","pickup":{{"x":{},"y":{}}},"drop":{{"x":{},"y":{}}}}}"#,
                t.origin.x, t.origin.y, t.destination.x, t.destination.y
            );
            let (status, answer) = http(&addr, "POST", "/v1/transport-orders", &body);
            assert_eq!(status, 201, "{answer}");
            posted += 1;
        }
    };
    post(2 * vehicles);
    let idle = http(&addr, "GET", "/metrics", "").1;
    let started = Instant::now();
    let (agvs, _) = start(
        &[
            "agvs",
            "--layout",
            &layout_name,
            "--manufacturer",
            &manufacturer,
            "--count",
            &count,
            "--speed",
            "1",
        ],
        "vehicles online",
        Duration::from_secs(300),
    );
    println!(
        "{vehicles} mock vehicles online on {layout_name} in {:.1} s; warming up 10 s",
        started.elapsed().as_secs_f64()
    );
    let keep_full = |post: &mut dyn FnMut(usize)| {
        let metrics = http(&addr, "GET", "/metrics", "").1;
        let queued = value(&metrics, "dcmrta_fleet_transport_orders{status=\"queued\"}") as usize;
        if queued < vehicles {
            post(vehicles);
        }
    };
    for _ in 0..10 {
        std::thread::sleep(Duration::from_secs(1));
        keep_full(&mut post);
    }
    // The first decisions: every vehicle free at once, each decision waiting for the others.
    let warm = http(&addr, "GET", "/metrics", "").1;
    let first = (
        buckets(&idle, "dcmrta_fleet_decision_seconds"),
        buckets(&warm, "dcmrta_fleet_decision_seconds"),
    );
    println!(
        "first decisions (all {vehicles} vehicles free at once): {:.0} made, p50 ≤ {} ms, p99 ≤ {} ms",
        value(&warm, "dcmrta_fleet_decision_seconds_count"),
        quantile(&first.0, &first.1, 0.5) * 1e3,
        quantile(&first.0, &first.1, 0.99) * 1e3
    );
    let pids = [("adapter", fleet.0.id()), ("mock vehicles", agvs.0.id())];
    let broker = broker_pid();
    let cpu_before: Vec<f64> = pids.iter().map(|p| cpu_seconds(p.1)).collect();
    let broker_before = broker.map(cpu_seconds);
    let before = http(&addr, "GET", "/metrics", "").1;
    let window = Instant::now();
    for _ in 0..seconds {
        std::thread::sleep(Duration::from_secs(1));
        keep_full(&mut post);
    }
    let after = http(&addr, "GET", "/metrics", "").1;
    let elapsed = window.elapsed().as_secs_f64();
    let states =
        value(&after, "dcmrta_fleet_states_total") - value(&before, "dcmrta_fleet_states_total");
    let decisions = value(&after, "dcmrta_fleet_decision_seconds_count")
        - value(&before, "dcmrta_fleet_decision_seconds_count");
    let delivered = value(&after, "dcmrta_fleet_events_total{event=\"delivered\"}")
        - value(&before, "dcmrta_fleet_events_total{event=\"delivered\"}");
    let wait = (
        buckets(&before, "dcmrta_fleet_event_wait_seconds"),
        buckets(&after, "dcmrta_fleet_event_wait_seconds"),
    );
    let decide = (
        buckets(&before, "dcmrta_fleet_decision_seconds"),
        buckets(&after, "dcmrta_fleet_decision_seconds"),
    );
    let online = value(&after, "dcmrta_fleet_vehicles{condition=\"busy\"}")
        + value(&after, "dcmrta_fleet_vehicles{condition=\"free\"}");
    println!(
        "window {elapsed:.1} s, {vehicles} vehicles ({online} online), policy {policy}, layout {layout_name}"
    );
    println!(
        "states taken in: {:.0}/s ({:.2} per vehicle per second)",
        states / elapsed,
        states / elapsed / vehicles as f64
    );
    println!(
        "message wait for the manager: p50 ≤ {} ms, p99 ≤ {} ms (histogram bucket bounds)",
        quantile(&wait.0, &wait.1, 0.5) * 1e3,
        quantile(&wait.0, &wait.1, 0.99) * 1e3
    );
    println!(
        "decisions: {:.1}/s, p50 ≤ {} ms, p99 ≤ {} ms; deliveries {:.1}/s",
        decisions / elapsed,
        quantile(&decide.0, &decide.1, 0.5) * 1e3,
        quantile(&decide.0, &decide.1, 0.99) * 1e3,
        delivered / elapsed
    );
    for ((name, pid), cpu) in pids.iter().zip(cpu_before) {
        println!("CPU {name}: {:.0}% of one core", (cpu_seconds(*pid) - cpu) / elapsed * 100.0);
    }
    if let (Some(pid), Some(cpu)) = (broker, broker_before) {
        println!(
            "CPU broker (the anchor): {:.0}% of one core",
            (cpu_seconds(pid) - cpu) / elapsed * 100.0
        );
    }
    drop(agvs);
    drop(fleet);
    let _ = std::fs::remove_dir_all(&dir);
}
