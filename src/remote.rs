//! `dcmrta sim --server ws://…`: a [`Policy`] that asks a running `dcmrta serve` over its
//! WebSocket instead of deciding in-process.
//!
//! It talks to the service's scene socket (`/v1/ws/scene`, next to the `/v1/ws` URL it is
//! given): the first decision sends the free robot, every robot's position, remaining time and
//! destination, and the queue; each later one only what the scene's rules
//! ([`dcmrta_api::SceneState`], which the client runs too) do not predict bit for bit — the
//! robot now free, the new tasks — and the whole scene again whenever no delta reproduces the
//! request exactly. The service computes the same distances the simulator would (Euclidean on
//! `direct`, 4-connected A* on a grid layout) and answers with the chosen task. So for the
//! deterministic policies (`mpdm`, `rbts`, `lookahead`) a run over the network gives exactly
//! the in-process report. `random` draws its seed for each decision from the run's policy
//! stream and sends it (with the whole scene, which a seed opens), so remote runs are
//! reproducible too, but they are a different random sequence than in-process ones.

use std::sync::Mutex;

use dcmrta_alloc::{AllocationRequest, Choice, Policy, PolicyError};
use dcmrta_api::{
    AllocateBody, ClientMessage, Decision, OutcomeBody, Point, Reply, RobotBody, SceneState,
    ServerMessage, TaskBody, UpdateBody,
};
use dcmrta_layout::{Cell, Layout};
use futures_util::{SinkExt, StreamExt};
use rand::RngCore;
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream, connect_async};

use crate::error::CliError;

type Socket = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// A policy answered by a remote service.
pub struct RemotePolicy {
    name: String,
    /// The `layout` field of every request, and for `direct` its width and height.
    layout: (String, Option<u32>, Option<u32>),
    runtime: tokio::runtime::Runtime,
    /// The connection. Decisions are sequential; the lock only satisfies `Policy: Sync`.
    connection: Mutex<Connection>,
    /// With `dcmrta ab`: the experiment every request names instead of a policy.
    experiment: Option<String>,
    /// With `dcmrta ab`: the fleet id every request carries (the unit of `fleet` experiments).
    fleet: Option<String>,
    /// Every decision so far: (decision id, arm or policy, chosen task id).
    decisions: Mutex<Vec<RemoteDecision>>,
    /// Whether every request carries a seed from the run's policy stream: for a policy that
    /// draws randomness, and for every experiment (whose arms may).
    sends_seed: bool,
}

/// The socket, the next sequence number, and the scene the service holds as of the last
/// decision (`None` before the first, or after an error).
struct Connection {
    socket: Socket,
    next_seq: u64,
    scene: Option<SceneState>,
    /// Decisions asked for, and how many sent the whole scene.
    asked: u64,
    whole: u64,
}

/// The scene socket next to a `/v1/ws` URL; any other URL as given.
fn scene_url(url: &str) -> String {
    match url.strip_suffix('/').unwrap_or(url) {
        u if u.ends_with("/v1/ws") => format!("{u}/scene"),
        _ => url.to_owned(),
    }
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
    /// Connects to the scene socket of `url` (e.g. `ws://127.0.0.1:8080/v1/ws`, which means
    /// `…/v1/ws/scene`) for policy `name` on `layout`.
    /// `nav` must be what the service uses for that layout; `token` is sent as
    /// `Authorization: Bearer <token>` (for a service with a client token).
    pub fn connect(
        url: &str,
        token: Option<&str>,
        name: &str,
        layout: &Layout,
        nav: &str,
    ) -> Result<Self, CliError> {
        let direct = matches!(
            dcmrta_layout::BuiltinSpec::parse(layout.name()),
            Ok(dcmrta_layout::BuiltinSpec::Fixed("direct")
                | dcmrta_layout::BuiltinSpec::Direct { .. })
        );
        let kind = nav.parse::<dcmrta_sim::NavKind>().map_err(CliError::Usage)?;
        let compatible = if direct {
            kind == dcmrta_sim::NavKind::Direct
        } else {
            kind.is_four_connected_grid()
        };
        if !compatible {
            return Err(CliError::Usage(format!(
                "with --server the service measures direct layouts with the direct metric and grid layouts with \
                 4-connected A*; --layout {} --nav {nav} cannot be served",
                layout.name()
            )));
        }
        let layout_field = if direct {
            ("direct".to_owned(), Some(layout.width()), Some(layout.height()))
        } else {
            (layout.name().to_owned(), None, None)
        };
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| CliError::Usage(format!("cannot start the network runtime: {e}")))?;
        let mut request = scene_url(url)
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
                    .and_then(|b| serde_json::from_slice::<dcmrta_api::Problem>(b).ok())
                    .map(|p| p.detail)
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
            connection: Mutex::new(Connection {
                socket,
                next_seq: 1,
                scene: None,
                asked: 0,
                whole: 0,
            }),
            experiment: None,
            fleet: None,
            decisions: Mutex::new(Vec::new()),
            sends_seed: dcmrta_alloc::baseline(name).is_some_and(|p| p.draws_randomness()),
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
        policy.sends_seed = true;
        Ok(policy)
    }

    /// How many decisions were asked for, and how many of them sent the whole scene (the
    /// others only what changed).
    pub fn messages(&self) -> (u64, u64) {
        let c = self.connection.lock().unwrap_or_else(|p| p.into_inner());
        (c.asked, c.whole)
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
        let mut guard = self.connection.lock().unwrap_or_else(|p| p.into_inner());
        let Connection { socket, next_seq, .. } = &mut *guard;
        let first_seq = *next_seq;
        *next_seq += outcomes.len() as u64;
        self.runtime.block_on(async {
            let (mut created, mut repeated, mut sent, mut answered) = (0, 0, 0, 0);
            while answered < outcomes.len() {
                if sent < outcomes.len() && sent - answered < window.max(1) {
                    let (id, ttd) = &outcomes[sent];
                    let message = ClientMessage::Outcome {
                        seq: first_seq + sent as u64,
                        decision_id: id.clone(),
                        body: OutcomeBody { ttd: *ttd, completion_s: None },
                    };
                    socket
                        .send(Message::text(to_text(&message)?))
                        .await
                        .map_err(|e| format!("send failed: {e}"))?;
                    sent += 1;
                    continue;
                }
                let frame = socket.next().await.ok_or("the service closed the connection")?;
                let Message::Text(text) = frame.map_err(|e| format!("receive failed: {e}"))? else {
                    continue;
                };
                match read_reply(text.as_str())?.reply {
                    Reply::Outcome(o) if o.created => created += 1,
                    Reply::Outcome(_) => repeated += 1,
                    Reply::Error { problem } => {
                        return Err(format!("the service refused an outcome: {}", problem.detail));
                    }
                    Reply::Decision(_) => {
                        return Err("the service answered an outcome with a decision".to_owned());
                    }
                }
                answered += 1;
            }
            Ok((created, repeated))
        })
    }

    fn ask(&self, message: &ClientMessage, socket: &mut Socket) -> Result<Reply, String> {
        let seq = message.seq();
        let text = to_text(message)?;
        self.runtime.block_on(async {
            socket.send(Message::text(text)).await.map_err(|e| format!("send failed: {e}"))?;
            loop {
                let frame = socket.next().await.ok_or("the service closed the connection")?;
                let text = match frame.map_err(|e| format!("receive failed: {e}"))? {
                    Message::Text(t) => t,
                    Message::Close(c) => {
                        return Err(format!("the service closed the connection: {c:?}"));
                    }
                    _ => continue,
                };
                let reply = read_reply(text.as_str())?;
                if reply.seq == Some(seq) {
                    return Ok(reply.reply);
                }
            }
        })
    }
}

fn point(c: Cell) -> Point {
    Point { x: c.x, y: c.y }
}

fn to_text(message: &ClientMessage) -> Result<String, String> {
    serde_json::to_string(message).map_err(|e| format!("cannot write a message: {e}"))
}

fn read_reply(text: &str) -> Result<ServerMessage, String> {
    serde_json::from_str(text).map_err(|e| format!("the service sent an unreadable answer: {e}"))
}

/// The service's scores in queue order (−∞ for a task it scored `null` or not at all).
fn scores(request: &AllocationRequest<'_>, decision: &Decision) -> Vec<f64> {
    request
        .queue
        .iter()
        .map(|t| {
            decision
                .scores
                .iter()
                .find(|s| s.task_id == t.id)
                .and_then(|s| s.score)
                .unwrap_or(f64::NEG_INFINITY)
        })
        .collect()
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
        let robots: Vec<RobotBody> = request
            .robots
            .iter()
            .map(|r| RobotBody {
                id: r.id.into(),
                position: point(r.position),
                remaining_time: r.remaining_time,
                destination: r.destination.map(point),
            })
            .collect();
        let queue: Vec<TaskBody> = request
            .queue
            .iter()
            .map(|t| TaskBody {
                id: t.id,
                origin: point(t.origin),
                destination: point(t.destination),
            })
            .collect();
        let mut guard = self.connection.lock().unwrap_or_else(|p| p.into_inner());
        let connection = &mut *guard;
        let seq = connection.next_seq;
        connection.next_seq += 1;
        let time_s = request.time;
        // JSON numbers above 2^53 lose precision; keep the seed exact.
        let seed = self.sends_seed.then(|| rng.next_u64() >> 11);
        // What changed, when the scene's rules reproduce the rest; else the whole scene (a
        // seed always opens one: the scene's first decision draws from it).
        let delta = match (&connection.scene, seed) {
            (Some(scene), None) => scene.delta(time_s, &robots, &queue),
            _ => None,
        };
        let (body, before) = match delta {
            Some((d, next)) => (
                UpdateBody {
                    robots: d.robots,
                    queue: d.queue,
                    removed_robots: d.removed_robots,
                    removed_tasks: d.removed_tasks,
                    ..UpdateBody::at(time_s, free.id.into())
                },
                next,
            ),
            None => {
                connection.whole += 1;
                let (layout, width, height) = self.layout.clone();
                let before = SceneState::open(time_s, &robots, &queue);
                let body = AllocateBody {
                    layout,
                    width,
                    height,
                    robots,
                    queue,
                    free_robot: free.id.into(),
                    policy: self.experiment.is_none().then(|| self.name.clone()),
                    experiment: self.experiment.clone(),
                    fleet: self.fleet.clone(),
                    time_s: None,
                    seed,
                };
                // The simulator's clock: switchback experiments cut their windows from it.
                (UpdateBody::opening(body, time_s), before)
            }
        };
        connection.scene = None;
        connection.asked += 1;
        let message = ClientMessage::Update { seq, body: Box::new(body) };
        let decision =
            match self.ask(&message, &mut connection.socket).map_err(PolicyError::Failed)? {
                Reply::Decision(d) => d,
                Reply::Error { problem } => {
                    return Err(PolicyError::Failed(format!(
                        "the service refused the decision: {}",
                        problem.detail
                    )));
                }
                Reply::Outcome(_) => {
                    return Err(PolicyError::Failed(
                        "the service answered a decision with an outcome".to_owned(),
                    ));
                }
            };
        let task_id = decision.task_id;
        let index = request.queue.iter().position(|t| t.id == task_id).ok_or_else(|| {
            PolicyError::Failed(format!("the service chose task {task_id}, which is not queued"))
        })?;
        let scores = scores(request, &decision);
        // The scene the service now holds: the decision's robot busy at the drop for k + l.
        if let Some(d) = decision.distances.iter().find(|d| d.task_id == task_id) {
            let mut after = before;
            after.decided(
                request.free_robot,
                task_id,
                point(request.queue[index].destination),
                d.k + d.l,
            );
            connection.scene = Some(after);
        }
        let arm = decision.arm.unwrap_or(decision.policy);
        self.decisions.lock().unwrap_or_else(|p| p.into_inner()).push(RemoteDecision {
            id: decision.decision_id,
            arm,
            task_id,
        });
        Ok(Choice { index, scores })
    }
}
