//! `dcmrta sim --server ws://…`: a [`Policy`] that asks a running `dcmrta serve` over its
//! WebSocket instead of deciding in-process.
//!
//! Each decision is one `allocate` message with the free robot, every robot's position,
//! remaining time and destination, and the queue; the service computes the same distances the
//! simulator would (Euclidean on `direct`, 4-connected A* on a grid layout) and answers with
//! the chosen task. So for the deterministic policies (`mpdm`, `rbts`, `lookahead`) a run over
//! the network gives exactly the in-process report. `random` draws its seed for each decision
//! from the run's policy stream and sends it, so remote runs are reproducible too, but they are
//! a different random sequence than in-process ones.

use std::sync::Mutex;

use dcmrta_alloc::{AllocationRequest, Choice, Policy, PolicyError};
use dcmrta_layout::{Cell, Layout};
use futures_util::{SinkExt, StreamExt};
use rand::RngCore;
use serde_json::{Value, json};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream, connect_async};

use crate::error::CliError;

type Socket = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// A policy answered by a remote service.
pub struct RemotePolicy {
    name: String,
    /// The `layout` (and, for `direct`, `width`/`height`) fields of every request.
    layout: Value,
    runtime: tokio::runtime::Runtime,
    /// The connection and the next sequence number. Decisions are sequential; the lock only
    /// satisfies `Policy: Sync`.
    socket: Mutex<(Socket, u64)>,
}

impl RemotePolicy {
    /// Connects to `url` (e.g. `ws://127.0.0.1:8080/v1/ws`) for policy `name` on `layout`.
    /// `nav` must be what the service uses for that layout.
    pub fn connect(url: &str, name: &str, layout: &Layout, nav: &str) -> Result<Self, CliError> {
        let direct = layout.name() == "direct" || layout.name().starts_with("direct:");
        let compatible = if direct {
            nav == "direct"
        } else {
            matches!(nav, "astar" | "orca" | "astar-continuous")
        };
        if !compatible {
            return Err(CliError::Usage(format!(
                "with --server the service measures direct layouts with the direct metric and grid layouts with \
                 4-connected A*; --layout {} --nav {nav} cannot be served",
                layout.name()
            )));
        }
        let layout_field = if direct {
            json!({"layout": "direct", "width": layout.width(), "height": layout.height()})
        } else {
            json!({"layout": layout.name()})
        };
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| CliError::Usage(format!("cannot start the network runtime: {e}")))?;
        let (socket, _) = runtime
            .block_on(connect_async(url))
            .map_err(|e| CliError::Usage(format!("cannot connect to {url}: {e}")))?;
        Ok(Self {
            name: name.to_string(),
            layout: layout_field,
            runtime,
            socket: Mutex::new((socket, 1)),
        })
    }

    fn ask(&self, message: Value, seq: u64, socket: &mut Socket) -> Result<Value, String> {
        self.runtime.block_on(async {
            socket
                .send(Message::text(message.to_string()))
                .await
                .map_err(|e| format!("send failed: {e}"))?;
            loop {
                let frame = socket.next().await.ok_or("the service closed the connection")?;
                let text = match frame.map_err(|e| format!("receive failed: {e}"))? {
                    Message::Text(t) => t,
                    Message::Close(c) => {
                        return Err(format!("the service closed the connection: {c:?}"));
                    }
                    _ => continue,
                };
                let reply: Value = serde_json::from_str(text.as_str())
                    .map_err(|e| format!("the service sent invalid JSON: {e}"))?;
                if reply["seq"].as_u64() == Some(seq) {
                    return Ok(reply);
                }
            }
        })
    }
}

fn point(c: Cell) -> Value {
    json!({"x": c.x, "y": c.y})
}

impl Policy for RemotePolicy {
    fn name(&self) -> &str {
        &self.name
    }

    fn choose(
        &self,
        request: &AllocationRequest<'_>,
        rng: &mut dyn RngCore,
    ) -> Result<Choice, PolicyError> {
        if request.queue.is_empty() {
            return Err(PolicyError::EmptyQueue);
        }
        let free = request.free()?;
        let robots: Vec<Value> = request
            .robots
            .iter()
            .map(|r| {
                let mut v = json!({"id": r.id, "position": point(r.position), "remaining_time": r.remaining_time});
                if let Some(d) = r.destination {
                    v["destination"] = point(d);
                }
                v
            })
            .collect();
        let queue: Vec<Value> = request
            .queue
            .iter()
            .map(|t| json!({"id": t.id, "origin": point(t.origin), "destination": point(t.destination)}))
            .collect();
        let mut guard = self.socket.lock().unwrap_or_else(|p| p.into_inner());
        let (socket, next_seq) = &mut *guard;
        let seq = *next_seq;
        *next_seq += 1;
        let mut message = json!({
            "seq": seq,
            "type": "allocate",
            "policy": self.name,
            "free_robot": free.id,
            "robots": robots,
            "queue": queue,
        });
        for (k, v) in self.layout.as_object().expect("layout fields are an object") {
            message[k] = v.clone();
        }
        if self.name == "random" {
            // JSON numbers above 2^53 lose precision; keep the seed exact.
            message["seed"] = json!(rng.next_u64() >> 11);
        }
        let reply = self.ask(message, seq, socket).map_err(PolicyError::Failed)?;
        if reply["type"] == "error" {
            let detail = reply["problem"]["detail"].as_str().unwrap_or("unknown error");
            return Err(PolicyError::Failed(format!("the service refused the decision: {detail}")));
        }
        let task_id = reply["task_id"]
            .as_u64()
            .ok_or_else(|| PolicyError::Failed(format!("unexpected reply {reply}")))?;
        let index = request.queue.iter().position(|t| t.id == task_id).ok_or_else(|| {
            PolicyError::Failed(format!("the service chose task {task_id}, which is not queued"))
        })?;
        let scores = request
            .queue
            .iter()
            .map(|t| {
                reply["scores"]
                    .as_array()
                    .and_then(|s| s.iter().find(|s| s["task_id"].as_u64() == Some(t.id)))
                    .and_then(|s| s["score"].as_f64())
                    .unwrap_or(f64::NEG_INFINITY)
            })
            .collect();
        Ok(Choice { index, scores })
    }
}
