//! `GET /v1/ws` over a real socket: pipelined messages, garbage and oversize frames, and
//! `dcmrta sim --server` driving the service (with and without a client token) to the same
//! report as the in-process run.

use std::process::Command;

use dcmrta_api::{ClientMessage, Reply, ServerMessage};
use futures_util::{SinkExt, StreamExt};
use serde_json::Value;
use tokio_tungstenite::tungstenite::Message;

use super::support::*;

/// `dcmrta sim --json`'s report without its wall time, which differs between runs.
fn report(o: &std::process::Output) -> Value {
    let mut v: Value = serde_json::from_slice(&o.stdout).unwrap();
    v.as_object_mut().unwrap().remove("wall_time_s");
    v
}

#[test]
fn websocket_pipelines_and_survives_bad_messages() {
    let dir = temp_dir("ws");
    let server = Server::start(&sqlite_url(&dir), &["--ws-window", "4"]);
    let replies = runtime().block_on(async {
        let (mut socket, _) = tokio_tungstenite::connect_async(server.ws_url()).await.unwrap();
        for seq in 0..10u64 {
            let text = if seq == 3 {
                "not json".to_owned()
            } else {
                let message =
                    ClientMessage::Allocate { seq, body: Box::new(allocate_body("direct")) };
                serde_json::to_string(&message).unwrap()
            };
            socket.send(Message::text(text)).await.unwrap();
        }
        let mut replies = Vec::new();
        while replies.len() < 10 {
            if let Message::Text(t) = socket.next().await.unwrap().unwrap() {
                replies.push(serde_json::from_str::<ServerMessage>(&t).unwrap());
            }
        }
        socket.close(None).await.unwrap();
        replies
    });
    let mut decided: Vec<u64> = replies
        .iter()
        .filter(|r| matches!(r.reply, Reply::Decision(_)))
        .map(|r| r.seq.unwrap())
        .collect();
    decided.sort_unstable();
    assert_eq!(decided, vec![0, 1, 2, 4, 5, 6, 7, 8, 9]);
    let error = replies
        .iter()
        .find_map(|r| match &r.reply {
            Reply::Error { problem } => Some(problem),
            _ => None,
        })
        .unwrap();
    assert_eq!(error.status, 400);
    assert!(server.stop().success());
}

/// `dcmrta sim --server` drives the service over WebSocket, and for the same seed the report
/// equals the in-process run exactly (every deterministic policy and a learned one, grid
/// layouts with A* — a generated one too —, a direct layout, and continuous ORCA motion).
#[test]
fn sim_over_websocket_equals_in_process() {
    let dir = temp_dir("sim-parity");
    let server = Server::start(&sqlite_url(&dir), &[]);
    let url = server.ws_url();
    let run = |args: &[&str]| -> (Value, String) {
        let o = Command::new(env!("CARGO_BIN_EXE_dcmrta")).args(args).output().unwrap();
        assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        (report(&o), String::from_utf8_lossy(&o.stderr).into_owned())
    };
    let cases: [&[&str]; 7] = [
        &["--layout", "A", "--nav", "astar", "--policy", "mpdm"],
        &["--layout", "gen:48x40", "--nav", "astar", "--policy", "rbts"],
        &["--layout", "E", "--nav", "astar", "--policy", "dcmrta/E"],
        &["--layout", "D", "--nav", "astar", "--policy", "rbts"],
        &["--layout", "B", "--nav", "astar", "--policy", "lookahead"],
        &["--layout", "direct:40x30", "--nav", "direct", "--policy", "rbts"],
        &["--layout", "C", "--nav", "orca", "--policy", "rbts"],
    ];
    for case in cases {
        let mut local = vec!["sim", "--json", "--robots", "12", "--tasks", "80", "--seed", "5"];
        local.extend_from_slice(case);
        let mut remote = local.clone();
        remote.extend(["--server", url.as_str()]);
        let ((a, _), (b, said)) = (run(&local), run(&remote));
        assert_eq!(a, b, "{case:?}");
        assert_eq!(a["decisions"], 80);
        // On a grid with A* or the direct metric the simulator follows the scene's plan, so
        // only the first decision sends the whole scene; ORCA's robots free at other times
        // than planned are sent as they are.
        let whole = if case.contains(&"orca") { "" } else { "80 decisions, 1 of them" };
        assert!(said.contains(whole) && said.contains("decisions,"), "{case:?}: {said}");
    }
    // Combinations the service cannot answer are refused before the run.
    let o = Command::new(env!("CARGO_BIN_EXE_dcmrta"))
        .args(["sim", "--layout", "A", "--nav", "astar8", "--server", &url])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot be served"));
    server.stop();
}

/// Over a real socket, binary and garbage frames get error answers, an oversize message ends
/// only its own connection, and the server keeps serving.
#[test]
fn websocket_garbage_and_oversize_frames_do_not_hurt_the_server() {
    let dir = temp_dir("ws-garbage");
    let server = Server::start(&sqlite_url(&dir), &["--max-body-bytes", "65536"]);
    runtime().block_on(async {
        let (mut socket, _) = tokio_tungstenite::connect_async(server.ws_url()).await.unwrap();
        socket.send(Message::binary(vec![0xff, 0, 1])).await.unwrap();
        socket.send(Message::text("\u{0}{{{{ ✗")).await.unwrap();
        let mut errors = 0;
        while errors < 2 {
            if let Message::Text(t) = socket.next().await.unwrap().unwrap() {
                let m: ServerMessage = serde_json::from_str(&t).unwrap();
                let Reply::Error { problem } = m.reply else { panic!("not an error: {t}") };
                assert!(problem.status < 500, "{t}");
                errors += 1;
            }
        }
        // Over the 64 KiB limit: the server ends this connection (no answer, no crash).
        let _ = socket.send(Message::text("x".repeat(200_000))).await;
        let ended = loop {
            match socket.next().await {
                None | Some(Err(_)) | Some(Ok(Message::Close(_))) => break true,
                Some(Ok(_)) => {}
            }
        };
        assert!(ended);
    });
    let r = server.post("/v1/allocate", &allocate_body("direct"));
    assert_eq!(r.status, 200, "{r}");
    assert!(server.stop().success());
}

/// With `--client-token`, `dcmrta sim --server` needs `--token`; with it the run equals the
/// in-process one.
#[test]
fn client_token_is_required_and_accepted_end_to_end() {
    let dir = temp_dir("client-token");
    let server = Server::start(&sqlite_url(&dir), &["--client-token", "fleet-secret"]);
    let r = server.post("/v1/allocate", &allocate_body("direct"));
    assert_eq!(r.status, 401, "{r}");
    let ws = server.ws_url();
    let run = ["sim", "--layout", "A", "--robots", "4", "--tasks", "30", "--json", "--seed", "3"];
    let refused = Command::new(env!("CARGO_BIN_EXE_dcmrta"))
        .args(run)
        .args(["--server", &ws])
        .env_remove("DCMRTA_TOKEN")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{err}");
    assert!(err.contains("requires the client token") && err.contains("--token"), "{err}");
    let remote = Command::new(env!("CARGO_BIN_EXE_dcmrta"))
        .args(run)
        .args(["--server", &ws, "--token", "fleet-secret"])
        .output()
        .unwrap();
    assert!(remote.status.success(), "{}", String::from_utf8_lossy(&remote.stderr));
    let local = Command::new(env!("CARGO_BIN_EXE_dcmrta")).args(run).output().unwrap();
    assert_eq!(report(&remote)["ttd"], report(&local)["ttd"]);
    assert!(server.stop().success());
}
