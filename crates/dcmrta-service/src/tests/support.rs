//! What the service's unit tests share: a state over an in-memory database, requests through
//! the router (`oneshot`, no socket) with typed bodies and answers, the problem assertion,
//! the request bodies every resource starts from, and a WebSocket session over channels.

use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use axum::body::{Body, Bytes};
use axum::http::{HeaderMap, Request, StatusCode, header};
use dcmrta_alloc::{AllocationRequest, Choice, Policy, RobotState, Task};
use dcmrta_api::{
    AllocateBody, Arm, BatchBody, Decision, NewExperiment, PROBLEM_JSON, Point, Problem,
    ProblemKind, Reply, RobotBody, ServerMessage, TaskBody, Unit,
};
use dcmrta_nav::{Connectivity, GridNav};
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Value;
use tower::ServiceExt;

use crate::db::Db;
use crate::decision_log::{DecisionLog, LogConfig, LogWriter};
use crate::registry::Registry;
use crate::ws::{Frame, session};
use crate::{AppState, Limits};

/// The admin token of every test state.
pub const TOKEN: &str = "s3cret-token";

/// `Authorization` with the admin token.
pub fn bearer() -> String {
    format!("Bearer {TOKEN}")
}

/// A layout with a passable cell outside the main area: (4, 0)–(4, 2) is a 3-cell strip cut
/// off by the wall in column 3 from the 9-cell main area.
pub const ISLAND_MAP: &str = "type octile\nheight 3\nwidth 5\nmap\n...@.\n...@.\n...@.\n";

/// A state over a fresh in-memory SQLite database with the admin token [`TOKEN`].
pub async fn state(limits: Limits) -> (AppState, LogWriter) {
    let db = Db::connect("sqlite::memory:", 1).await.unwrap();
    let (log, writer) = DecisionLog::start(db.clone(), LogConfig::default());
    let state = AppState::new(
        Arc::new(Registry::new(db, Duration::from_secs(5), 8 << 20)),
        log,
        Some(Arc::from(TOKEN)),
        limits,
    );
    (state, writer)
}

/// A router over [`state`] with the default limits, and its log's writer (the log stops when
/// the writer is dropped).
pub async fn default_app() -> (Router, LogWriter) {
    let (state, writer) = state(Limits::default()).await;
    (crate::app(state), writer)
}

/// An answer of the router: status, content type, headers and the body's bytes, read into an
/// API type with [`Answer::json`] or [`Answer::problem`].
pub struct Answer {
    pub status: StatusCode,
    pub content_type: String,
    pub headers: HeaderMap,
    pub bytes: Bytes,
}

impl Answer {
    /// The body as `T`; panics with the status and the body when it is not one.
    pub fn json<T: DeserializeOwned>(&self) -> T {
        serde_json::from_slice(&self.bytes)
            .unwrap_or_else(|e| panic!("{self}: not a {}: {e}", std::any::type_name::<T>()))
    }

    /// The body as problem details.
    pub fn problem(&self) -> Problem {
        self.json()
    }

    /// The body as text.
    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.bytes).into_owned()
    }
}

impl std::fmt::Display for Answer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} {}", self.status, self.text())
    }
}

/// Sends `request` through the router.
pub async fn send(app: &Router, request: Request<Body>) -> Answer {
    let response = app.clone().oneshot(request).await.unwrap();
    let status = response.status();
    let headers = response.headers().clone();
    let content_type = headers
        .get(header::CONTENT_TYPE)
        .map(|v| v.to_str().unwrap().to_owned())
        .unwrap_or_default();
    let bytes = axum::body::to_bytes(response.into_body(), usize::MAX).await.unwrap();
    Answer { status, content_type, headers, bytes }
}

/// `method uri` with `Authorization: auth` if given; a `POST` is sent as JSON.
pub async fn call(app: &Router, method: &str, uri: &str, auth: Option<&str>, body: Body) -> Answer {
    let mut request = Request::builder().method(method).uri(uri);
    if method == "POST" {
        request = request.header(header::CONTENT_TYPE, "application/json");
    }
    if let Some(a) = auth {
        request = request.header(header::AUTHORIZATION, a);
    }
    send(app, request.body(body).unwrap()).await
}

/// `body` as a JSON request body.
pub fn json_body(body: &impl Serialize) -> Body {
    Body::from(serde_json::to_string(body).unwrap())
}

/// `GET uri` without a token.
pub async fn get(app: &Router, uri: &str) -> Answer {
    call(app, "GET", uri, None, Body::empty()).await
}

/// `POST uri` with `body` as JSON (an API type, or a JSON tree for a malformed body), without
/// a token.
pub async fn post(app: &Router, uri: &str, body: &impl Serialize) -> Answer {
    call(app, "POST", uri, None, json_body(body)).await
}

/// `POST uri` with `body` as JSON and the admin token.
pub async fn post_admin(app: &Router, uri: &str, body: &impl Serialize) -> Answer {
    call(app, "POST", uri, Some(&bearer()), json_body(body)).await
}

/// `DELETE uri` with the admin token.
pub async fn delete(app: &Router, uri: &str) -> Answer {
    call(app, "DELETE", uri, Some(&bearer()), Body::empty()).await
}

/// Asserts a problem-details answer with `status`, the type of `kind`, a title and a detail
/// containing `detail`.
pub fn assert_problem(answer: &Answer, status: u16, kind: ProblemKind, detail: &str, case: &str) {
    assert_eq!(answer.status.as_u16(), status, "{case}: {answer}");
    assert_eq!(answer.content_type, PROBLEM_JSON, "{case}");
    let p = answer.problem();
    assert_eq!(p.status, status, "{case}");
    assert_eq!(p.problem_kind(), Some(kind), "{case}: {p:?}");
    assert!(!p.title.is_empty(), "{case}");
    assert!(p.detail.contains(detail), "{case}: expected '{detail}' in '{}'", p.detail);
}

pub fn point(x: u32, y: u32) -> Point {
    Point { x, y }
}

pub fn robot(id: u64, x: u32, y: u32, remaining_time: f64) -> RobotBody {
    RobotBody { id, position: point(x, y), remaining_time, destination: None }
}

pub fn task(id: u64, o: (u32, u32), d: (u32, u32)) -> TaskBody {
    TaskBody { id, origin: point(o.0, o.1), destination: point(d.0, d.1) }
}

/// A valid `direct` request: robot 1 at (0, 0) is free; task 7's pickup is 5 away, task 8's 1.
pub fn direct_body() -> AllocateBody {
    AllocateBody {
        layout: "direct".to_owned(),
        width: Some(10),
        height: Some(10),
        robots: vec![robot(1, 0, 0, 0.0), robot(2, 9, 9, 4.5)],
        queue: vec![task(7, (3, 4), (3, 0)), task(8, (1, 0), (1, 3))],
        free_robot: 1,
        policy: Some("mpdm".to_owned()),
        experiment: None,
        fleet: None,
        time_s: None,
        seed: None,
    }
}

/// What `policy` chooses in process for the first of `robots` on the built-in `layout` with
/// 4-connected A* distances: the service must answer [`scene_body`] the same.
pub fn choose_in_process(
    policy: &dyn Policy,
    layout: &str,
    robots: &[RobotState],
    queue: &[Task],
) -> Choice {
    let layout = Arc::new(dcmrta_layout::builtin(layout).unwrap());
    let nav = GridNav::new(Arc::clone(&layout), Connectivity::Four);
    let request = AllocationRequest {
        time: 0.0,
        free_robot: 0,
        robots,
        queue,
        nav: &nav,
        extent: (layout.width(), layout.height()),
    };
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    policy.choose(&request, &mut rng).unwrap()
}

/// A request on `layout` for a simulator's robots and queue, robot 1 free, decided by `policy`.
pub fn scene_body(
    layout: &str,
    robots: &[RobotState],
    queue: &[Task],
    policy: &str,
) -> AllocateBody {
    AllocateBody {
        layout: layout.to_owned(),
        width: None,
        height: None,
        robots: robots
            .iter()
            .map(|r| robot(r.id.into(), r.position.x, r.position.y, r.remaining_time))
            .collect(),
        queue: queue
            .iter()
            .map(|t| task(t.id, (t.origin.x, t.origin.y), (t.destination.x, t.destination.y)))
            .collect(),
        free_robot: 1,
        policy: Some(policy.to_owned()),
        experiment: None,
        fleet: None,
        time_s: None,
        seed: None,
    }
}

/// `body` as a batch for `free_robots`.
pub fn batch_of(body: AllocateBody, free_robots: Vec<u64>) -> BatchBody {
    BatchBody {
        layout: body.layout,
        width: body.width,
        height: body.height,
        robots: body.robots,
        queue: body.queue,
        free_robots,
        policy: body.policy,
        experiment: body.experiment,
        fleet: body.fleet,
        time_s: body.time_s,
        seed: body.seed,
    }
}

/// `body` as a JSON tree, to be made malformed.
pub fn tree(body: impl Serialize) -> Value {
    serde_json::to_value(body).unwrap()
}

/// `body` as a JSON tree with `key` set to `value`: a good body made bad.
pub fn with(body: impl Serialize, key: &str, value: Value) -> Value {
    let mut body = tree(body);
    body[key] = value;
    body
}

/// An experiment `name` with the arms mpdm and rbts, weight 1 each.
pub fn two_arms(name: &str, unit: Unit) -> NewExperiment {
    NewExperiment {
        name: name.to_owned(),
        arms: vec![
            Arm { policy: "mpdm".to_owned(), weight: 1 },
            Arm { policy: "rbts".to_owned(), weight: 1 },
        ],
        unit,
        window_s: (unit == Unit::Switchback).then_some(600.0),
        burn_in_s: None,
        planned_units: None,
        allow_interference: unit.interferes(),
        starts_at_ms: None,
        stops_at_ms: None,
        min_outcomes: None,
    }
}

/// An experiment request for robot `free` among ten free-to-busy robots on `direct`.
pub fn experiment_body(experiment: &str, free: u64) -> AllocateBody {
    AllocateBody {
        robots: (1..=10).map(|i| robot(i, (i as u32) % 10, 0, 0.0)).collect(),
        free_robot: free,
        policy: None,
        experiment: Some(experiment.to_owned()),
        ..direct_body()
    }
}

/// The text of a client message.
pub fn text_frame(message: &impl Serialize) -> Frame {
    Frame::Text(serde_json::to_string(message).unwrap())
}

/// The text frames of `frames`, read as server messages.
pub fn server_messages(frames: &[Frame]) -> Vec<ServerMessage> {
    frames
        .iter()
        .filter_map(|f| match f {
            Frame::Text(t) => Some(serde_json::from_str(t).unwrap_or_else(|e| panic!("{t}: {e}"))),
            _ => None,
        })
        .collect()
}

/// The decision a server message carries; panics on any other answer.
pub fn decision_of(message: &ServerMessage) -> &Decision {
    match &message.reply {
        Reply::Decision(d) => d,
        other => panic!("not a decision: {other:?}"),
    }
}

/// The problem a server message carries; panics on any other answer.
pub fn problem_of(message: &ServerMessage) -> &Problem {
    match &message.reply {
        Reply::Error { problem } => problem,
        other => panic!("not an error: {other:?}"),
    }
}

/// A WebSocket session over channels on its own task: frames in, frames out.
pub fn spawn_session(
    state: AppState,
    window: usize,
    ping: Duration,
) -> (
    tokio::sync::mpsc::Sender<Result<Frame, ()>>,
    tokio::sync::mpsc::Receiver<Frame>,
    tokio::task::JoinHandle<()>,
) {
    spawn_session_in(state, crate::ws::Mode::Stateless, window, ping)
}

/// [`spawn_session`] in `mode`.
pub fn spawn_session_in(
    state: AppState,
    mode: crate::ws::Mode,
    window: usize,
    ping: Duration,
) -> (
    tokio::sync::mpsc::Sender<Result<Frame, ()>>,
    tokio::sync::mpsc::Receiver<Frame>,
    tokio::task::JoinHandle<()>,
) {
    let (in_tx, in_rx) = tokio::sync::mpsc::channel::<Result<Frame, ()>>(16);
    let (out_tx, out_rx) = tokio::sync::mpsc::channel::<Frame>(64);
    let stream =
        futures_util::stream::unfold(in_rx, |mut rx| async { rx.recv().await.map(|f| (f, rx)) });
    let sink = futures_util::sink::unfold(out_tx, |tx, frame: Frame| async move {
        tx.send(frame).await.map_err(|_| ())?;
        Ok::<_, ()>(tx)
    });
    let task = tokio::spawn(session(state, Box::pin(sink), Box::pin(stream), mode, window, ping));
    (in_tx, out_rx, task)
}

/// Drives a WebSocket session over channels: sends `messages` and a close, returns every
/// frame the session sent.
pub async fn ws_run(state: AppState, messages: Vec<Frame>, window: usize) -> Vec<Frame> {
    ws_run_in(state, crate::ws::Mode::Stateless, messages, window).await
}

/// [`ws_run`] in `mode`.
pub async fn ws_run_in(
    state: AppState,
    mode: crate::ws::Mode,
    messages: Vec<Frame>,
    window: usize,
) -> Vec<Frame> {
    let (in_tx, mut out_rx, task) = spawn_session_in(state, mode, window, Duration::from_secs(60));
    for m in messages {
        in_tx.send(Ok(m)).await.unwrap();
    }
    in_tx.send(Ok(Frame::Close)).await.unwrap();
    task.await.unwrap();
    let mut out = Vec::new();
    while let Ok(f) = out_rx.try_recv() {
        out.push(f);
    }
    out
}
