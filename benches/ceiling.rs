//! The ceiling of the service's stack: what axum 0.8, hyper and serde_json on this machine
//! give a request that does the least the service's must. `POST /v1/allocate` reads the same
//! typed body (`dcmrta_api::AllocateBody`) and answers the queued task whose pickup is nearest
//! the free robot by straight-line distance; `GET /v1/ws` (and `/v1/ws/scene`) echoes every
//! text message. No
//! layout, no distance fields, no policy registry, no decision log, no middleware.
//!
//! It is the anchor of `benches/service_load.sh` (`DCMRTA_CEILING=1`, which runs it and the
//! service alternately) and of `benches/ws_roundtrip.rs` (`DCMRTA_WS_URL` pointed at it with
//! `DCMRTA_WS_ECHO=1`):
//!
//!   cargo bench --bench ceiling [-- LISTEN]      (default 127.0.0.1:0; prints its address)
//!
//! A bench binary that serves until it is killed, rather than a criterion bench: the load
//! generators measure it from another process, as they measure the service.

use axum::Json;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::http::StatusCode;
use axum::response::Response;
use axum::routing::{get, post};
use dcmrta_api::AllocateBody;
use serde::Serialize;

/// The answer: the chosen task and the robot it is for.
#[derive(Serialize)]
struct Answer {
    robot_id: u64,
    task_id: u64,
}

async fn allocate(Json(body): Json<AllocateBody>) -> Result<Json<Answer>, StatusCode> {
    let free = body
        .robots
        .iter()
        .find(|r| r.id == body.free_robot)
        .ok_or(StatusCode::UNPROCESSABLE_ENTITY)?;
    let (fx, fy) = (f64::from(free.position.x), f64::from(free.position.y));
    let nearest = body
        .queue
        .iter()
        .map(|t| (t.id, (f64::from(t.origin.x) - fx).hypot(f64::from(t.origin.y) - fy)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .ok_or(StatusCode::UNPROCESSABLE_ENTITY)?;
    Ok(Json(Answer { robot_id: free.id, task_id: nearest.0 }))
}

async fn ws(upgrade: WebSocketUpgrade) -> Response {
    upgrade.on_upgrade(echo)
}

async fn echo(mut socket: WebSocket) {
    while let Some(Ok(message)) = socket.recv().await {
        let reply = match message {
            Message::Text(text) => Message::Text(text),
            Message::Close(_) => return,
            _ => continue,
        };
        if socket.send(reply).await.is_err() {
            return;
        }
    }
}

fn main() {
    let listen = std::env::args()
        .skip(1)
        .find(|a| !a.starts_with("--"))
        .unwrap_or_else(|| "127.0.0.1:0".to_owned());
    // The service's runtime: tokio's multi-threaded scheduler, one worker per core.
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build();
    let runtime = runtime.unwrap_or_else(|e| {
        eprintln!("ceiling: cannot start the runtime: {e}");
        std::process::exit(1)
    });
    runtime.block_on(async {
        let listener = match tokio::net::TcpListener::bind(&listen).await {
            Ok(l) => l,
            Err(e) => {
                eprintln!("ceiling: cannot listen on {listen}: {e}");
                std::process::exit(1)
            }
        };
        let addr = listener.local_addr().map_or_else(|_| listen.clone(), |a| a.to_string());
        println!("ceiling listening on http://{addr}");
        let app = axum::Router::new()
            .route("/v1/allocate", post(allocate))
            .route("/v1/ws", get(ws))
            .route("/v1/ws/scene", get(ws));
        if let Err(e) = axum::serve(listener, app).await {
            eprintln!("ceiling: {e}");
        }
    });
}
