//! `GET /v1/ws`: the WebSocket session over channels — messages answered in any window, errors
//! under the message's `seq`, outcomes, pings, and the drain at shutdown.

use std::sync::Arc;
use std::time::Duration;

use axum::body::Body;
use dcmrta_api::{
    AllocateBody, ClientMessage, Decision, OutcomeBody, ProblemKind, Reply, RobotBody,
    ServerMessage,
};
use serde_json::json;

use super::support::*;
use crate::Limits;
use crate::ws::Frame;

/// An allocation message for [`direct_body`].
fn allocate(seq: u64) -> ClientMessage {
    ClientMessage::Allocate { seq, body: Box::new(direct_body()) }
}

#[tokio::test]
async fn websocket_session_answers_every_message_and_survives_errors() {
    let (state, _writer) = state(Limits::default()).await;
    let unknown_policy = ClientMessage::Allocate {
        seq: 3,
        body: Box::new(AllocateBody { policy: Some("nope".to_owned()), ..direct_body() }),
    };
    let messages = vec![
        text_frame(&allocate(1)),
        Frame::Text("{not json".into()),
        text_frame(&unknown_policy),
        Frame::Text(json!({"seq": 4, "type": "subscribe"}).to_string()),
        Frame::Binary(vec![1, 2]),
        text_frame(&allocate(6)),
    ];
    for window in [1, 4] {
        let out = ws_run(state.clone(), messages.clone(), window).await;
        assert_eq!(out.last(), Some(&Frame::Close), "window {window}");
        let mut replies = server_messages(&out);
        assert_eq!(replies.len(), 6, "window {window}: {replies:?}");
        // Answers may come in any order (a message answered on its own task can overtake the
        // ones before it); the two without a `seq` are told apart by their status.
        let status = |r: &ServerMessage| match &r.reply {
            Reply::Error { problem } => u64::from(problem.status),
            _ => 0,
        };
        replies.sort_by_key(|r| (r.seq.unwrap_or(0), status(r)));
        let summary: Vec<(Option<u64>, &str, u64)> = replies
            .iter()
            .map(|r| match &r.reply {
                Reply::Decision(d) => (r.seq, "decision", d.task_id),
                Reply::Error { problem } => (r.seq, "error", problem.status.into()),
                Reply::Outcome(o) => panic!("an outcome: {o:?}"),
            })
            .collect();
        assert_eq!(
            summary,
            vec![
                (None, "error", 400),
                (None, "error", 422),
                (Some(1), "decision", 8),
                (Some(3), "error", 422),
                (Some(4), "error", 422),
                (Some(6), "decision", 8),
            ],
            "window {window}"
        );
        assert_eq!(problem_of(&replies[3]).problem_kind(), Some(ProblemKind::UnknownPolicy));
        // The type is read by `ClientMessage::parse`: serde's words for an unknown variant.
        let detail = &problem_of(&replies[4]).detail;
        assert!(detail.contains("unknown variant `subscribe`"), "{detail}");
    }
}

#[tokio::test]
async fn websocket_session_pings_and_closes_a_silent_peer() {
    let (state, _writer) = state(Limits::default()).await;
    let (_in_tx, mut out_rx, task) = spawn_session(state, 4, Duration::from_millis(20));
    task.await.unwrap();
    assert_eq!(out_rx.recv().await, Some(Frame::Ping(b"dcmrta".to_vec())));
    assert_eq!(out_rx.recv().await, Some(Frame::Close));
}

#[tokio::test]
async fn websocket_reports_outcomes() {
    let (state, _writer) = state(Limits::default()).await;
    let decision = crate::allocate::allocate_one(&state, &direct_body()).await.unwrap();
    let outcome = |seq: u64, ttd: f64| {
        text_frame(&ClientMessage::Outcome {
            seq,
            decision_id: decision.decision_id.clone(),
            body: OutcomeBody { ttd, completion_s: None },
        })
    };
    let frames = vec![
        outcome(1, 2.5),
        outcome(2, 2.5),
        outcome(3, 3.5),
        // Malformed: the decision id is a number.
        Frame::Text(json!({"seq": 4, "type": "outcome", "decision_id": 5, "ttd": 3.5}).to_string()),
    ];
    let replies = server_messages(&ws_run(state, frames, 1).await);
    assert_eq!(replies.len(), 4, "{replies:?}");
    let created = |i: usize| match &replies[i].reply {
        Reply::Outcome(o) => o.created,
        other => panic!("not an outcome: {other:?}"),
    };
    assert!(created(0));
    assert!(!created(1));
    assert_eq!(problem_of(&replies[2]).status, 409);
    assert_eq!(problem_of(&replies[3]).status, 422);
}

/// At shutdown a session answers what it has read, then closes with 1001 while the peer is
/// still connected; a session opened after the stop closes at once.
#[tokio::test]
async fn websocket_sessions_drain_at_shutdown() {
    let limits = Limits { outcome_wait: Duration::from_millis(600), ..Limits::default() };
    let (state, _writer) = state(limits).await;
    let (in_tx, mut out_rx, task) = spawn_session(state.clone(), 4, Duration::from_secs(60));
    let decide = text_frame(&allocate(1));
    in_tx.send(Ok(decide.clone())).await.unwrap();
    let Some(first) = out_rx.recv().await else { panic!("no answer") };
    decision_of(&server_messages(&[first])[0]);
    assert_eq!(state.drain.open(), 1);
    // An outcome for an unknown decision waits `outcome_wait` before its 404: in flight when
    // the stop comes.
    let waiting = ClientMessage::Outcome {
        seq: 2,
        decision_id: uuid::Uuid::new_v4().to_string(),
        body: OutcomeBody { ttd: 1.0, completion_s: None },
    };
    in_tx.send(Ok(text_frame(&waiting))).await.unwrap();
    tokio::time::sleep(Duration::from_millis(200)).await;
    state.drain.stop();
    let closed = tokio::time::timeout(Duration::from_secs(5), task).await;
    assert!(closed.is_ok(), "the session did not close at the stop");
    let mut out = Vec::new();
    while let Ok(f) = out_rx.try_recv() {
        out.push(f);
    }
    assert_eq!(out.len(), 2, "{out:?}");
    let second = &server_messages(&out[..1])[0];
    assert_eq!((second.seq, problem_of(second).status), (Some(2), 404));
    assert_eq!(out[1], Frame::GoingAway);
    assert_eq!(state.drain.finish(Duration::from_secs(1)).await, 0);
    // The peer is still there, but nothing more is read.
    assert!(in_tx.send(Ok(decide.clone())).await.is_err() || in_tx.is_closed());
    let (late_tx, mut out_rx, task) = spawn_session(state, 4, Duration::from_secs(60));
    // Queued before the session first runs (the test runtime has one thread), yet not read.
    let _ = late_tx.send(Ok(decide)).await;
    task.await.unwrap();
    assert_eq!(out_rx.recv().await, Some(Frame::GoingAway));
    assert_eq!(out_rx.recv().await, None, "a session opened after the stop answered");
    drop(late_tx);
}

/// `Drain::finish` gives up after its timeout and reports the sessions still open.
#[tokio::test]
async fn drain_finish_reports_sessions_that_stay_open() {
    let drain = Arc::new(crate::Drain::default());
    let (guard, mut stopping) = drain.session();
    drain.stop();
    assert!(stopping.changed().await.is_ok() && *stopping.borrow());
    assert_eq!(drain.finish(Duration::from_millis(50)).await, 1);
    let waiter = {
        let drain = Arc::clone(&drain);
        tokio::spawn(async move { drain.finish(Duration::from_secs(5)).await })
    };
    tokio::time::sleep(Duration::from_millis(20)).await;
    drop(guard);
    assert_eq!(waiter.await.unwrap(), 0);
}

/// A WebSocket allocation is read in one typed pass with every field of the body, and answered
/// as the same body over HTTP is; errors keep the message's `seq`.
#[tokio::test]
async fn websocket_messages_carry_every_field_and_answer_as_http() {
    let (state, _writer) = state(Limits::default()).await;
    // Every field of the body, set, comes through a message written by hand (not by
    // `ClientMessage`'s own serialisation).
    let full = AllocateBody {
        experiment: Some("e".to_owned()),
        fleet: Some("f".to_owned()),
        time_s: None,
        seed: Some(3),
        width: Some(12),
        ..direct_body()
    };
    let mut full_message = tree(&full);
    full_message["seq"] = json!(4);
    full_message["type"] = json!("allocate");
    assert_eq!(
        ClientMessage::parse(&full_message.to_string()),
        Ok(ClientMessage::Allocate { seq: 4, body: Box::new(full) })
    );
    let text = serde_json::to_string(&allocate(9)).unwrap();
    let answer = |text: String| {
        let state = state.clone();
        async move {
            let reply = crate::ws::answer(&state, &text, &crate::ws::Mode::Stateless).await;
            serde_json::from_str::<dcmrta_api::ServerMessage>(&reply)
                .unwrap_or_else(|e| panic!("{reply}: {e}"))
        }
    };
    let reply = answer(text.clone()).await;
    assert_eq!(reply.seq, Some(9));
    let ws = decision_of(&reply);
    let app = crate::app(state.clone());
    let http: Decision = post(&app, "/v1/allocate", &direct_body()).await.json();
    assert_eq!((ws.task_id, &ws.distances), (http.task_id, &http.distances));
    assert_eq!(ws.task_id, 8);
    // A repeated key is refused, under the message's number when it can be read.
    let reply = answer(text.replacen('{', "{\"policy\":\"rbts\",", 1)).await;
    assert_eq!(reply.seq, Some(9));
    let problem = problem_of(&reply);
    assert!(problem.detail.contains("duplicate field"), "{problem:?}");
    let reply = answer(text.replacen("\"free_robot\":1", "\"free_robot\":77", 1)).await;
    assert_eq!(reply.seq, Some(9));
    assert_eq!(problem_of(&reply).status, 422, "{reply:?}");
}

/// An `update` message.
fn update(seq: u64, body: dcmrta_api::UpdateBody) -> Frame {
    text_frame(&ClientMessage::Update { seq, body: Box::new(body) })
}

/// An update that continues a scene: the clock and the free robot, nothing changed.
fn tick(time_s: f64, free_robot: u64) -> dcmrta_api::UpdateBody {
    dcmrta_api::UpdateBody::at(time_s, free_robot)
}

/// The update that opens [`direct_body`]'s scene at time 0.
fn opening() -> dcmrta_api::UpdateBody {
    dcmrta_api::UpdateBody::opening(direct_body(), 0.0)
}

/// Sends `frame` into a session spawned over channels and returns its next answer (pings
/// skipped).
async fn ask_session(
    tx: &tokio::sync::mpsc::Sender<Result<Frame, ()>>,
    rx: &mut tokio::sync::mpsc::Receiver<Frame>,
    frame: Frame,
) -> ServerMessage {
    tx.send(Ok(frame)).await.unwrap();
    loop {
        match rx.recv().await.unwrap() {
            Frame::Text(t) => return serde_json::from_str::<ServerMessage>(&t).unwrap(),
            Frame::Ping(_) => {}
            other => panic!("{other:?}"),
        }
    }
}

/// Each update of a scene session is decided as the stateless request with the fleet and
/// queue the scene should hold (worked out here by hand from the rules); errors change nothing.
#[tokio::test]
async fn a_scene_session_decides_each_update_as_the_full_request_it_stands_for() {
    let (state, _writer) = state(Limits::default()).await;
    let app = crate::app(state.clone());
    let (tx, mut rx, session) =
        spawn_session_in(state.clone(), crate::ws::Mode::scene(), 4, Duration::from_secs(60));
    let mut ask = async |frame: Frame| ask_session(&tx, &mut rx, frame).await;
    let kind = |m: &ServerMessage| problem_of(m).problem_kind();
    let same = |scene: &Decision, full: &Decision| {
        assert_eq!(
            (scene.task_id, &scene.scores, &scene.distances),
            (full.task_id, &full.scores, &full.distances)
        );
    };

    // Nothing to continue yet.
    assert_eq!(kind(&ask(update(1, tick(0.0, 1))).await), Some(ProblemKind::NoScene));
    // Opened: robot 1 at (0, 0) takes task 8 (pickup 1 away), 1 + 3 long.
    let first = ask(update(2, opening())).await;
    assert_eq!(first.seq, Some(2));
    let d1 = decision_of(&first).clone();
    same(&d1, &post(&app, "/v1/allocate", &direct_body()).await.json());
    assert_eq!(d1.task_id, 8);

    // Refused, and nothing applied: an unknown removal, a scene field, the clock going back.
    let unknown = dcmrta_api::UpdateBody { removed_tasks: vec![8], ..tick(1.0, 2) };
    assert_eq!(kind(&ask(update(3, unknown)).await), Some(ProblemKind::UnknownTask));
    let policy = dcmrta_api::UpdateBody { policy: Some("rbts".to_owned()), ..tick(1.0, 2) };
    let refused = ask(update(4, policy)).await;
    assert_eq!(kind(&refused), Some(ProblemKind::InvalidBody));
    assert!(problem_of(&refused).detail.contains("`policy` belongs to the update that opens"));
    let twice = dcmrta_api::UpdateBody {
        robots: vec![robot(2, 9, 9, 0.0), robot(2, 9, 8, 0.0)],
        ..tick(1.0, 2)
    };
    assert_eq!(kind(&ask(update(5, twice)).await), Some(ProblemKind::DuplicateId));
    let blocked = dcmrta_api::UpdateBody { queue: vec![task(9, (10, 0), (1, 1))], ..tick(1.0, 2) };
    assert_eq!(kind(&ask(update(6, blocked)).await), Some(ProblemKind::OffGrid));
    let negative = dcmrta_api::UpdateBody { robots: vec![robot(2, 9, 9, -1.0)], ..tick(1.0, 2) };
    assert_eq!(kind(&ask(update(6, negative)).await), Some(ProblemKind::InvalidNumber));

    // At 2 s robot 2 reports it is free; a task arrives. The scene: robot 1 busy for 4 - 2 s
    // more at (1, 3), robot 2 free at (9, 9), tasks 7 and 9.
    let second = dcmrta_api::UpdateBody {
        robots: vec![robot(2, 9, 9, 0.0)],
        queue: vec![task(9, (8, 8), (0, 9))],
        ..tick(2.0, 2)
    };
    let d2 = decision_of(&ask(update(7, second)).await).clone();
    let busy_1 =
        RobotBody { destination: Some(dcmrta_api::Point { x: 1, y: 3 }), ..robot(1, 1, 3, 2.0) };
    let full = AllocateBody {
        robots: vec![busy_1.clone(), robot(2, 9, 9, 0.0)],
        queue: vec![task(7, (3, 4), (3, 0)), task(9, (8, 8), (0, 9))],
        free_robot: 2,
        time_s: Some(2.0),
        ..direct_body()
    };
    same(&d2, &post(&app, "/v1/allocate", &full).await.json());
    assert_eq!(d2.task_id, 9);
    assert_eq!(kind(&ask(update(8, tick(1.5, 1))).await), Some(ProblemKind::InvalidNumber));

    // At 10 s, nothing reported: robot 1 is free by the plan, robot 2 still on task 9.
    let d3 = decision_of(&ask(update(9, tick(10.0, 1))).await).clone();
    let travel = d2.distances.iter().find(|d| d.task_id == 9).map(|d| d.k + d.l).unwrap();
    let full = AllocateBody {
        robots: vec![
            RobotBody { remaining_time: 0.0, ..busy_1 },
            RobotBody {
                destination: Some(dcmrta_api::Point { x: 0, y: 9 }),
                ..robot(2, 0, 9, (travel - 8.0).max(0.0))
            },
        ],
        queue: vec![task(7, (3, 4), (3, 0))],
        free_robot: 1,
        time_s: Some(10.0),
        ..direct_body()
    };
    same(&d3, &post(&app, "/v1/allocate", &full).await.json());
    // The queue is empty now; robot 2 leaves, and an update that opens a scene again starts
    // from what it carries.
    assert_eq!(kind(&ask(update(10, tick(11.0, 2))).await), Some(ProblemKind::EmptyQueue));
    let gone = dcmrta_api::UpdateBody {
        removed_robots: vec![2],
        queue: vec![task(9, (8, 8), (0, 9))],
        ..tick(11.0, 2)
    };
    assert_eq!(kind(&ask(update(11, gone)).await), Some(ProblemKind::UnknownRobot));
    let again = ask(update(12, opening())).await;
    same(decision_of(&again), &d1);
    drop(tx);
    session.await.unwrap();
}

/// A scene session checks only what an update brings while its layout stays the same, and
/// the whole scene again once the layout has been replaced under it: a robot that never moved
/// is refused on the new layout's blocked cell.
#[tokio::test]
async fn a_scene_session_checks_its_whole_scene_again_on_a_replaced_layout() {
    let (state, _writer) = state(Limits::default()).await;
    let app = crate::app(state.clone());
    let replace = async |map: &'static str| {
        let r = call(&app, "PUT", "/v1/layouts/island", Some(&bearer()), Body::from(map)).await;
        assert!(r.status.is_success(), "{r}");
    };
    replace(ISLAND_MAP).await;
    let (tx, mut rx, session) =
        spawn_session_in(state.clone(), crate::ws::Mode::scene(), 4, Duration::from_secs(60));
    let mut ask = async |frame: Frame| ask_session(&tx, &mut rx, frame).await;
    // Robot 3 stays busy at (2, 2) the whole time; robot 1 takes the tasks.
    let body = AllocateBody {
        layout: "island".to_owned(),
        width: None,
        height: None,
        robots: vec![robot(1, 0, 0, 0.0), robot(3, 2, 2, 1000.0)],
        queue: vec![task(10, (0, 1), (1, 1)), task(11, (1, 0), (0, 2)), task(12, (2, 0), (1, 2))],
        ..direct_body()
    };
    let opened = ask(update(1, dcmrta_api::UpdateBody::opening(body, 0.0))).await;
    decision_of(&opened);
    // On the same layout an update is decided, and a bad cell it brings is refused.
    decision_of(&ask(update(2, tick(100.0, 1))).await);
    let off = dcmrta_api::UpdateBody { queue: vec![task(13, (4, 0), (0, 0))], ..tick(101.0, 1) };
    let refused = ask(update(3, off)).await;
    assert_eq!(problem_of(&refused).problem_kind(), Some(ProblemKind::UnreachableCell));
    assert!(problem_of(&refused).detail.contains("task 13 origin (4, 0)"));
    // (2, 2) is blocked now: the scene's robot 3 is refused, though no update mentioned it.
    replace("type octile\nheight 3\nwidth 5\nmap\n...@.\n...@.\n..@@.\n").await;
    let refused = ask(update(4, tick(102.0, 1))).await;
    assert_eq!(problem_of(&refused).problem_kind(), Some(ProblemKind::BlockedCell));
    assert!(
        problem_of(&refused).detail.contains("robot 3 position (2, 2) is a blocked cell"),
        "{:?}",
        problem_of(&refused)
    );
    // Without robot 3 the scene is valid again on the new layout.
    let gone = dcmrta_api::UpdateBody { removed_robots: vec![3], ..tick(102.0, 1) };
    assert_eq!(decision_of(&ask(update(5, gone)).await).robot_id, 1);
    drop(tx);
    session.await.unwrap();
}

#[tokio::test]
async fn update_messages_need_the_scene_socket() {
    let (state, _writer) = state(Limits::default()).await;
    let out = ws_run(state, vec![update(1, opening())], 4).await;
    let replies = server_messages(&out);
    let problem = problem_of(&replies[0]);
    assert_eq!(problem.problem_kind(), Some(ProblemKind::InvalidBody));
    assert!(problem.detail.contains("/v1/ws/scene"), "{}", problem.detail);
}

/// A sink that keeps the frames and counts the flushes (one per write to the socket).
#[derive(Clone, Default)]
struct Recorder(Arc<std::sync::Mutex<(Vec<Frame>, usize)>>);

impl futures_util::Sink<Frame> for Recorder {
    type Error = ();

    fn poll_ready(
        self: std::pin::Pin<&mut Self>,
        _: &mut std::task::Context<'_>,
    ) -> std::task::Poll<Result<(), ()>> {
        std::task::Poll::Ready(Ok(()))
    }

    fn start_send(self: std::pin::Pin<&mut Self>, frame: Frame) -> Result<(), ()> {
        self.0.lock().unwrap().0.push(frame);
        Ok(())
    }

    fn poll_flush(
        self: std::pin::Pin<&mut Self>,
        _: &mut std::task::Context<'_>,
    ) -> std::task::Poll<Result<(), ()>> {
        self.0.lock().unwrap().1 += 1;
        std::task::Poll::Ready(Ok(()))
    }

    fn poll_close(
        self: std::pin::Pin<&mut Self>,
        _: &mut std::task::Context<'_>,
    ) -> std::task::Poll<Result<(), ()>> {
        std::task::Poll::Ready(Ok(()))
    }
}

/// Messages that are already there when an answer is ready are answered into the same write:
/// twenty pipelined updates come back in order, in far fewer than twenty writes.
#[tokio::test]
async fn pipelined_messages_are_answered_in_order_in_few_writes() {
    let (state, _writer) = state(Limits::default()).await;
    let mut frames = vec![update(0, opening())];
    for k in 1..20u64 {
        let next = dcmrta_api::UpdateBody {
            queue: vec![task(100 + k, (k as u32 % 10, 2), (3, 3))],
            ..tick(k as f64, 1 + k % 2)
        };
        frames.push(update(k, next));
    }
    frames.push(Frame::Close);
    let stream = futures_util::stream::iter(frames.into_iter().map(Ok::<_, ()>));
    let recorder = Recorder::default();
    let mode = crate::ws::Mode::scene();
    crate::ws::session(state, recorder.clone(), stream, mode, 4, Duration::from_secs(60)).await;
    let (out, flushes) = recorder.0.lock().unwrap().clone();
    let replies = server_messages(&out);
    let seqs: Vec<Option<u64>> = replies.iter().map(|r| r.seq).collect();
    assert_eq!(seqs, (0..20).map(Some).collect::<Vec<_>>());
    assert!(replies.iter().all(|r| matches!(r.reply, Reply::Decision(_))), "{replies:?}");
    assert!(flushes <= 4, "{flushes} writes for 20 answers");
}
