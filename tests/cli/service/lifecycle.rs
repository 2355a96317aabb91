//! The server process: its configuration from the environment, a start that fails, what it
//! serves without a network (`--print-openapi`, the API page), and shutdown by SIGTERM under
//! load and with WebSockets open.

use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use dcmrta_api::{ClientMessage, Decision, OutcomeBody, ServerMessage, Unit};
use futures_util::{SinkExt, StreamExt};

use super::support::*;

/// Limits come from `DCMRTA_*` variables when no flag is given.
#[test]
fn serve_takes_limits_from_the_environment() {
    let dir = temp_dir("env");
    let mut command = Command::new(env!("CARGO_BIN_EXE_dcmrta"));
    command
        .args(["serve", "--database-url", &sqlite_url(&dir)])
        .env("DCMRTA_LISTEN", "127.0.0.1:0")
        .env("DCMRTA_MAX_ROBOTS", "1")
        .env_remove("DCMRTA_ADMIN_TOKEN");
    let server = Server::spawn(command);
    let r = server.post("/v1/allocate", &allocate_body("direct"));
    assert_eq!(r.status, 413, "{r}");
    assert_eq!(r.problem().detail, "2 robots, more than the limit of 1");
    let r = server.http("PUT", "/v1/layouts/x", true, SMALL_MAP);
    assert_eq!(r.status, 401, "no admin token configured: {r}");
    assert!(server.stop().success());
}

#[test]
fn serve_reports_an_unusable_database_and_exits_2() {
    let o = Command::new(env!("CARGO_BIN_EXE_dcmrta"))
        .args([
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--database-url",
            "sqlite:///nonexistent-dir/x/db.sqlite",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("error: database sqlite:///nonexistent-dir/x/db.sqlite:"), "{err}");
}

#[test]
fn serve_print_openapi_is_the_committed_file() {
    let o = Command::new(env!("CARGO_BIN_EXE_dcmrta"))
        .args(["serve", "--print-openapi"])
        .output()
        .unwrap();
    assert!(o.status.success());
    let committed =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/openapi/openapi.json"))
            .unwrap();
    assert_eq!(
        String::from_utf8(o.stdout).unwrap(),
        committed,
        "regenerate: cargo run -p dcmrta -- serve --print-openapi > openapi/openapi.json"
    );
}

/// The API page renders in a browser that can reach nothing but the service: the operations
/// of the description appear.
#[test]
fn api_page_renders_offline_in_chromium() {
    let Some(dom) = crate::replay::with_chromium(|bin, work| {
        let dir = temp_dir("docs");
        let server = Server::start(&sqlite_url(&dir), &[]);
        let url = format!("http://{}/docs/", server.addr);
        let dom = crate::replay::run_chromium(
            bin,
            work,
            &[
                "--virtual-time-budget=10000".into(),
                // Every host name but the service's fails to resolve: no CDN can be used.
                "--host-resolver-rules=MAP * ~NOTFOUND , EXCLUDE 127.0.0.1".into(),
                "--dump-dom".into(),
                url,
            ],
        );
        assert!(server.stop().success());
        dom
    }) else {
        return;
    };
    for path in ["/v1/allocate", "/v1/ws", "/v1/experiments/{name}/report", "/healthz"] {
        assert!(dom.contains(&format!("data-path=\"{path}\"")), "{path} not on the page");
    }
    assert!(dom.contains("dcmrta allocation service"), "no title on the page");
}

/// SIGTERM while clients allocate and report outcomes: every acknowledged outcome is in the
/// database, and so is every decision that was answered.
#[test]
fn sigterm_under_load_loses_no_acknowledged_outcome() {
    let dir = temp_dir("sigterm-load");
    let url = sqlite_url(&dir);
    let server = Server::start(&url, &[]);
    create_experiment(&server, "load", Unit::Request, 30);
    let addr = server.addr.clone();
    let stop = Arc::new(AtomicBool::new(false));
    let workers: Vec<_> = (0..4)
        .map(|w| {
            let (addr, stop) = (addr.clone(), stop.clone());
            std::thread::spawn(move || {
                let (mut decided, mut acknowledged) = (Vec::new(), Vec::new());
                let mut i = 0u64;
                while !stop.load(Ordering::Relaxed) {
                    let body = experiment_request("load", 1 + (i + w) % 2);
                    let body = serde_json::to_string(&body).unwrap();
                    let id = match try_request(&addr, "POST", "/v1/allocate", "", &body) {
                        Some(r) if r.status == 200 => r.json::<Decision>().decision_id,
                        _ => break,
                    };
                    decided.push(id.clone());
                    let path = format!("/v1/decisions/{id}/outcome");
                    let outcome = OutcomeBody { ttd: i as f64, completion_s: None };
                    let outcome = serde_json::to_string(&outcome).unwrap();
                    match try_request(&addr, "POST", &path, "", &outcome) {
                        Some(r) if r.status == 201 => acknowledged.push(id),
                        Some(r) => panic!("outcome refused: {r}"),
                        None => break,
                    }
                    i += 1;
                }
                (decided, acknowledged)
            })
        })
        .collect();
    std::thread::sleep(Duration::from_millis(700));
    assert!(server.stop().success());
    stop.store(true, Ordering::Relaxed);
    let (mut decided, mut acknowledged) = (Vec::new(), Vec::new());
    for w in workers {
        let (d, a) = w.join().unwrap();
        decided.extend(d);
        acknowledged.extend(a);
    }
    assert!(acknowledged.len() >= 10, "the load ran: {}", acknowledged.len());
    let mut logged = logged_ids(&url);
    logged.sort();
    decided.sort();
    let missing: Vec<&String> =
        decided.iter().filter(|d| logged.binary_search(d).is_err()).collect();
    assert!(missing.is_empty(), "answered decisions not logged: {missing:?}");
    let outcomes: Vec<String> = runtime().block_on(async {
        let pool = sqlx::AnyPool::connect(&url).await.unwrap();
        let rows = sqlx::query("SELECT decision_id FROM outcomes").fetch_all(&pool).await.unwrap();
        rows.iter().map(|r| sqlx::Row::get::<String, _>(r, 0)).collect()
    });
    let missing: Vec<&String> = acknowledged.iter().filter(|a| !outcomes.contains(a)).collect();
    assert!(missing.is_empty(), "acknowledged outcomes lost: {missing:?}");
}

/// SIGTERM with a WebSocket open — the client's answers all arrive, then a close frame with
/// 1001 (going away), and the server exits well before `--drain-secs`, with every answered
/// decision in the database.
#[test]
fn sigterm_drains_open_websockets() {
    use tokio_tungstenite::tungstenite::Message;
    use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
    let dir = temp_dir("ws-drain");
    let url = sqlite_url(&dir);
    let server = Server::start(&url, &["--drain-secs", "30"]);
    let (decided, close) = runtime().block_on(async {
        let (mut socket, _) = tokio_tungstenite::connect_async(server.ws_url()).await.unwrap();
        let mut decided = Vec::new();
        for seq in 0..5u64 {
            let message = ClientMessage::Allocate { seq, body: Box::new(allocate_body("direct")) };
            socket.send(Message::text(serde_json::to_string(&message).unwrap())).await.unwrap();
            if let Message::Text(t) = socket.next().await.unwrap().unwrap() {
                let reply: ServerMessage = serde_json::from_str(&t).unwrap();
                let dcmrta_api::Reply::Decision(d) = reply.reply else { panic!("{t}") };
                decided.push(d.decision_id);
            }
        }
        server.signal("TERM");
        let close = loop {
            match tokio::time::timeout(Duration::from_secs(10), socket.next()).await {
                Ok(Some(Ok(Message::Close(frame)))) => break frame,
                Ok(Some(Ok(_))) => {}
                other => panic!("no close frame: {other:?}"),
            }
        };
        (decided, close)
    });
    let close = close.expect("a close frame with a code");
    assert_eq!(close.code, CloseCode::Away, "{close:?}");
    let started = Instant::now();
    let status = server.wait();
    assert!(status.success(), "{status}");
    assert!(started.elapsed() < Duration::from_secs(10), "exit took {:?}", started.elapsed());
    let mut logged = logged_ids(&url);
    logged.sort();
    let mut decided = decided;
    decided.sort();
    assert_eq!(logged, decided);
}

/// A SIGTERM that arrives as soon as the port is announced stops the service gracefully (exit
/// 0): the handler is registered before the announcement, not when the server first waits for
/// it, where such a signal killed the process by the default action. That window is short, so
/// this catches a regression only now and then (a loaded CI machine met it once); ten rounds
/// widen the net.
#[test]
fn sigterm_right_after_the_port_is_announced_stops_gracefully() {
    let dir = temp_dir("early-sigterm");
    for round in 0..10 {
        let server = Server::start(&sqlite_url(&dir), &[]);
        let status = server.stop();
        assert!(status.success(), "round {round}: {status:?}");
    }
}
