//! WebSocket round trip of `dcmrta serve` (target: p50 ≤ 150 µs).
//!
//! Starts the release service on a free port with a fresh SQLite file, opens one WebSocket
//! and sends the decision of `benches/service_load.sh` (layout A, a 10-task queue, 100
//! robots): first one message at a time (each round trip timed from send to answer), then
//! with 16 in flight (answers per second). Every answer must be a decision.
//!
//!   cargo bench --bench ws_roundtrip [-- POLICY [ROUND_TRIPS [MESSAGES]]]
//!
//! (default: mpdm 20000 full). MESSAGES `full` sends the whole scene in every `allocate`
//! message on `/v1/ws`; `scene` opens the same scene once on `/v1/ws/scene` and then sends
//! `update` messages as a simulator would: the clock one second on, the free robot (the next
//! of the 100 in turn) at its cell, and one new task (the queue stays at 10 tasks).
//!
//! With `DCMRTA_WS_URL=ws://HOST:PORT/v1/ws` it measures that running service instead; with
//! `DCMRTA_WS_ECHO=1` as well, any text answer counts (the ceiling's echo, benches/ceiling.rs).
//!
//! A bench binary rather than criterion: the quantity is a latency distribution over a live
//! connection to another process, which criterion's sampling does not model.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use dcmrta_api::ClientMessage;
use futures_util::{SinkExt, StreamExt};
use tokio_tungstenite::tungstenite::Message;

// Starting the server process, as the CLI tests do.
#[path = "../tests/support/serve.rs"]
mod serve;

// The request, as the message bench of dcmrta-api reads it.
#[path = "../crates/dcmrta-api/benches/support/scene.rs"]
mod scene;

/// The allocate message without its `seq`: `{"seq":N,` is prepended (the message is written
/// once, so the client's own serialisation stays out of the timed round trips).
fn message_tail(policy: &str, fleet: u32) -> String {
    let body = scene::allocate_body(policy, fleet);
    let text = serde_json::to_string(&ClientMessage::Allocate { seq: 0, body: Box::new(body) })
        .expect("a message serialises");
    text.strip_prefix(r#"{"seq":0,"#).expect("seq comes first").to_owned()
}

type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// Whether an answer is what the server should give: a decision, or with `DCMRTA_WS_ECHO=1`
/// (the ceiling's echo) any text.
fn is_answer(text: &str) -> bool {
    text.contains("\"type\":\"decision\"") || std::env::var_os("DCMRTA_WS_ECHO").is_some()
}

/// The `update` message numbered `seq` of the scene stream (see the module documentation),
/// as the client writes it before sending: `{"seq":…}` and a few numbers into a template.
fn scene_update(seq: u64, body: &dcmrta_api::AllocateBody) -> String {
    let robot = &body.robots[(seq % body.robots.len() as u64) as usize];
    let task = &body.queue[(seq % body.queue.len() as u64) as usize];
    format!(
        r#"{{"seq":{seq},"type":"update","time_s":{seq}.0,"robots":[{{"id":{},"position":{{"x":{},"y":{}}},"remaining_time":0.0}}],"queue":[{{"id":{},"origin":{{"x":{},"y":{}}},"destination":{{"x":{},"y":{}}}}}],"free_robot":{}}}"#,
        robot.id,
        robot.position.x,
        robot.position.y,
        1000 + seq,
        task.origin.x,
        task.origin.y,
        task.destination.x,
        task.destination.y,
        robot.id
    )
}

/// The update that opens the scene of `body` at time 0.
fn scene_opening(seq: u64, body: dcmrta_api::AllocateBody) -> String {
    let update = dcmrta_api::UpdateBody::opening(body, 0.0);
    serde_json::to_string(&ClientMessage::Update { seq, body: Box::new(update) })
        .expect("a message serialises")
}

/// Sends `text` and waits for its answer, which must be a decision.
async fn round_trip(socket: &mut Socket, text: String) -> Duration {
    let started = Instant::now();
    socket.send(Message::text(text)).await.unwrap();
    loop {
        match socket.next().await.unwrap().unwrap() {
            Message::Text(t) => {
                assert!(is_answer(&t), "not a decision: {t}");
                return started.elapsed();
            }
            Message::Ping(_) | Message::Pong(_) => {}
            other => panic!("unexpected {other:?}"),
        }
    }
}

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    let rank = ((p / 100.0) * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

fn micros(d: Duration) -> f64 {
    d.as_secs_f64() * 1e6
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    let policy = args.first().cloned().unwrap_or_else(|| "mpdm".to_owned());
    let rounds: usize = args.get(1).map_or(20_000, |r| r.parse().expect("ROUND_TRIPS is a number"));
    let scene = match args.get(2).map_or("full", String::as_str) {
        "full" => false,
        "scene" => true,
        other => panic!("MESSAGES is `full` or `scene`, not `{other}`"),
    };
    // DCMRTA_WS_URL=ws://host:port/v1/ws measures a service that is already running.
    let external = std::env::var("DCMRTA_WS_URL").ok().filter(|u| !u.is_empty());
    let work = std::env::temp_dir().join(format!("dcmrta-ws-bench-{}", std::process::id()));
    let mut server = None;
    let url = match external {
        Some(url) => url,
        None => {
            std::fs::create_dir_all(&work).unwrap();
            let database = format!("sqlite://{}?mode=rwc", work.join("ws.db").display());
            let mut command = Command::new(env!("CARGO_BIN_EXE_dcmrta"));
            command
                .args(["serve", "--listen", "127.0.0.1:0", "--database-url", &database])
                .current_dir(env!("CARGO_MANIFEST_DIR"))
                .stderr(Stdio::null());
            let (child, addr) = serve::spawn(command);
            server = Some(child);
            format!("ws://{addr}/v1/ws")
        }
    };
    let url = if scene { format!("{url}/scene") } else { url };
    let tail = message_tail(&policy, 100);
    let body = scene::allocate_body(&policy, 100);
    // The next message to send: the whole scene, or what changed in it.
    let next = |seq: u64| {
        if scene { scene_update(seq, &body) } else { format!("{{\"seq\":{seq},{tail}") }
    };
    let what = if scene { "scene updates" } else { "whole scenes" };
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    runtime.block_on(async {
        let (mut socket, _) =
            tokio_tungstenite::connect_async(url).await.unwrap();
        let mut seq = 0u64;
        if scene {
            seq += 1;
            round_trip(&mut socket, scene_opening(seq, body.clone())).await;
        }
        for _ in 0..500 {
            seq += 1;
            round_trip(&mut socket, next(seq)).await;
        }
        let mut times = Vec::with_capacity(rounds);
        let started = Instant::now();
        for _ in 0..rounds {
            seq += 1;
            times.push(round_trip(&mut socket, next(seq)).await);
        }
        let wall = started.elapsed();
        times.sort_unstable();
        println!(
            "ws round trip, {policy}, layout A, 100 robots, 10 tasks, {what}, one at a time, {rounds} round trips: \
             p50 {:.0} µs, p90 {:.0} µs, p99 {:.0} µs, max {:.0} µs, {:.0} round trips/s",
            micros(percentile(&times, 50.0)),
            micros(percentile(&times, 90.0)),
            micros(percentile(&times, 99.0)),
            micros(*times.last().unwrap()),
            rounds as f64 / wall.as_secs_f64()
        );
        // Pipelined: keep 16 messages in flight (the server's default window) for 5 s.
        let (mut sink, mut stream) = socket.split();
        let window = 16;
        let deadline = Instant::now() + Duration::from_secs(5);
        let started = Instant::now();
        let (mut sent, mut answered) = (0u64, 0u64);
        while sent < window {
            seq += 1;
            sink.send(Message::text(next(seq))).await.unwrap();
            sent += 1;
        }
        while answered < sent {
            let Message::Text(t) = stream.next().await.unwrap().unwrap() else { continue };
            assert!(is_answer(&t), "not a decision: {t}");
            answered += 1;
            if Instant::now() < deadline {
                seq += 1;
                sink.send(Message::text(next(seq))).await.unwrap();
                sent += 1;
            }
        }
        println!(
            "ws pipelined, {policy}, {what}, {window} in flight: {answered} answers in {:.1} s, {:.0} answers/s",
            started.elapsed().as_secs_f64(),
            answered as f64 / started.elapsed().as_secs_f64()
        );
        let _ = sink.send(Message::Close(None)).await;
    });
    if let Some(mut server) = server {
        let _ = Command::new("kill").args(["-TERM", &server.id().to_string()]).status();
        let _ = server.wait();
        let _ = std::fs::remove_dir_all(&work);
    }
}
