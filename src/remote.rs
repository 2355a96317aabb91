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
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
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
    /// With `dcmrta ab`: the experiment every request names instead of a policy.
    experiment: Option<String>,
    /// With `dcmrta ab`: the fleet id every request carries (the unit of `fleet` experiments).
    fleet: Option<String>,
    /// Every decision so far: (decision id, arm or policy, chosen task id).
    decisions: Mutex<Vec<RemoteDecision>>,
}

/// One decision the service made, as `dcmrta ab` needs it to report the outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct RemoteDecision {
    /// The service's decision id.
    pub id: String,
    /// The arm (with an experiment) or the policy that chose.
    pub arm: String,
    /// The chosen task.
    pub task_id: u64,
}

impl RemotePolicy {
    /// Connects to `url` (e.g. `ws://127.0.0.1:8080/v1/ws`) for policy `name` on `layout`.
    /// `nav` must be what the service uses for that layout; `token` is sent as
    /// `Authorization: Bearer <token>` (for a service with a client token).
    pub fn connect(
        url: &str,
        token: Option<&str>,
        name: &str,
        layout: &Layout,
        nav: &str,
    ) -> Result<Self, CliError> {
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
        let mut request = url
            .into_client_request()
            .map_err(|e| CliError::Usage(format!("--server {url}: {e}")))?;
        if let Some(token) = token {
            let value = format!("Bearer {token}")
                .parse()
                .map_err(|_| CliError::Usage("--token: not usable in an HTTP header".to_owned()))?;
            request.headers_mut().insert("authorization", value);
        }
        let (socket, _) = runtime.block_on(connect_async(request)).map_err(|e| match e {
            tokio_tungstenite::tungstenite::Error::Http(r) if r.status().as_u16() == 401 => {
                let detail = r
                    .body()
                    .as_deref()
                    .and_then(|b| serde_json::from_slice::<serde_json::Value>(b).ok())
                    .and_then(|v| v["detail"].as_str().map(str::to_owned))
                    .unwrap_or_else(|| "unauthorized".to_owned());
                CliError::Usage(format!(
                    "cannot connect to {url}: {detail}; give the service's client token with --token or DCMRTA_TOKEN"
                ))
            }
            e => CliError::Usage(format!("cannot connect to {url}: {e}")),
        })?;
        Ok(Self {
            name: name.to_string(),
            layout: layout_field,
            runtime,
            socket: Mutex::new((socket, 1)),
            experiment: None,
            fleet: None,
            decisions: Mutex::new(Vec::new()),
        })
    }

    /// Connects for `dcmrta ab`: every request names `experiment`, and the service picks the
    /// arm. Requests always carry a seed from the run's policy stream, so `random` arms are
    /// reproducible.
    pub fn connect_experiment(
        url: &str,
        token: Option<&str>,
        experiment: &str,
        fleet: Option<&str>,
        layout: &Layout,
        nav: &str,
    ) -> Result<Self, CliError> {
        let mut policy =
            Self::connect(url, token, &format!("experiment:{experiment}"), layout, nav)?;
        policy.experiment = Some(experiment.to_owned());
        policy.fleet = fleet.map(str::to_owned);
        Ok(policy)
    }

    /// The decisions made so far, in order.
    pub fn decisions(&self) -> Vec<RemoteDecision> {
        self.decisions.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }

    /// Reports `(decision id, ttd)` outcomes over the WebSocket, pipelined up to `window`
    /// messages ahead. Returns how many were new and how many repeated an earlier report;
    /// any refused outcome is an error.
    pub fn report_outcomes(
        &self,
        outcomes: &[(String, f64)],
        window: usize,
    ) -> Result<(usize, usize), String> {
        let mut guard = self.socket.lock().unwrap_or_else(|p| p.into_inner());
        let (socket, next_seq) = &mut *guard;
        let first_seq = *next_seq;
        *next_seq += outcomes.len() as u64;
        self.runtime.block_on(async {
            let (mut created, mut repeated, mut sent, mut answered) = (0, 0, 0, 0);
            while answered < outcomes.len() {
                if sent < outcomes.len() && sent - answered < window.max(1) {
                    let (id, ttd) = &outcomes[sent];
                    let message = json!({"seq": first_seq + sent as u64, "type": "outcome",
                                         "decision_id": id, "ttd": ttd});
                    socket
                        .send(Message::text(message.to_string()))
                        .await
                        .map_err(|e| format!("send failed: {e}"))?;
                    sent += 1;
                    continue;
                }
                let frame = socket.next().await.ok_or("the service closed the connection")?;
                let Message::Text(text) = frame.map_err(|e| format!("receive failed: {e}"))? else {
                    continue;
                };
                let reply: Value = serde_json::from_str(text.as_str())
                    .map_err(|e| format!("the service sent invalid JSON: {e}"))?;
                match reply["type"].as_str() {
                    Some("outcome") if reply["created"] == true => created += 1,
                    Some("outcome") => repeated += 1,
                    _ => {
                        let detail = reply["problem"]["detail"].as_str().unwrap_or("unknown");
                        return Err(format!("the service refused an outcome: {detail}"));
                    }
                }
                answered += 1;
            }
            Ok((created, repeated))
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
            "free_robot": free.id,
            "robots": robots,
            "queue": queue,
        });
        match &self.experiment {
            Some(e) => message["experiment"] = json!(e),
            None => message["policy"] = json!(self.name),
        }
        if let Some(f) = &self.fleet {
            message["fleet"] = json!(f);
        }
        for (k, v) in self.layout.as_object().expect("layout fields are an object") {
            message[k] = v.clone();
        }
        if self.name == "random" || self.experiment.is_some() {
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
        if let Some(id) = reply["decision_id"].as_str() {
            let arm = reply["arm"].as_str().or(reply["policy"].as_str()).unwrap_or("").to_owned();
            self.decisions.lock().unwrap_or_else(|p| p.into_inner()).push(RemoteDecision {
                id: id.to_owned(),
                arm,
                task_id,
            });
        }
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
