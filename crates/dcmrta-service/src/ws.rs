//! `GET /v1/ws`: allocation over a WebSocket.
//!
//! Each text message is `{"seq": n, "type": "allocate", ...the /v1/allocate body}`; the answer
//! is `{"seq": n, "type": "decision", ...the decision}` or `{"seq": n, "type": "error",
//! "problem": {...}}`. `{"seq": n, "type": "outcome", "decision_id": "...", "ttd": 7.5}` (and
//! optionally `completion_s`) reports an outcome as `POST /v1/decisions/{id}/outcome` does and
//! is answered `{"seq": n, "type": "outcome", ...the outcome, "created": bool}`, so a simulator
//! reports outcomes over the socket it already holds. A bad message gets an error answer and
//! the connection stays open.
//! Up to `window` requests are worked on at once (answers may come out of order; `seq` pairs
//! them); beyond that the session stops reading, so a fast client is slowed down rather than
//! buffered without bound. A message that arrives while none is in flight is answered on the
//! session's own task (no hand-off, the shortest round trip); one that arrives while others
//! are in flight is answered on a task of its own, so one connection's decisions run on every
//! core. The server pings every `ping_interval` and closes a connection that
//! has not answered the previous ping. When the server shuts down, a session stops reading,
//! answers the messages it has read and closes with 1001 (going away). At most
//! `max_ws_sessions` sessions are open at once; an upgrade beyond that is answered 503
//! (`too-many-sessions`) without upgrading.
//!
//! `GET /v1/ws/scene` is the same session keeping a scene ([`super::ws_scene`]): it also
//! takes `update` messages, which carry only what changed since the last decision. Its
//! messages are answered one at a time, in order (each update builds on the scene the one
//! before it left).
//!
//! [`session`] is written over any `Sink`/`Stream` of [`Frame`]s, so it is unit-tested with
//! channels; [`handler`] adapts axum's WebSocket to it.

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::State;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use futures_util::stream::FuturesUnordered;
use futures_util::{FutureExt, Sink, SinkExt, Stream, StreamExt};

use dcmrta_api::{ClientMessage, RecordedOutcome, Reply, ServerMessage};

use super::allocate::allocate_one;
use super::outcomes;
use super::problem::ApiError;
use super::ws_scene::{self, SessionScene};
use crate::state::AppState;

/// The scene of a `/v1/ws/scene` session. Its messages are answered one at a time, so the
/// lock is never contended; it is held only to take the scene out and put it back.
type SceneSlot = Arc<std::sync::Mutex<Option<SessionScene>>>;

/// Where a session's `update` messages go.
#[derive(Clone)]
pub enum Mode {
    /// `GET /v1/ws`: no scene; up to the window of messages at once.
    Stateless,
    /// `GET /v1/ws/scene`: the session's scene; one message at a time.
    Scene(SceneSlot),
}

impl Mode {
    /// A scene session with no scene yet.
    pub fn scene() -> Mode {
        Mode::Scene(SceneSlot::default())
    }
}

/// A WebSocket frame, as far as the session cares.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Frame {
    /// A text message.
    Text(String),
    /// A binary message (refused with an error answer).
    Binary(Vec<u8>),
    /// A ping (answered by the WebSocket layer itself).
    Ping(Vec<u8>),
    /// A pong.
    Pong(Vec<u8>),
    /// The peer closes, or the session closes normally.
    Close,
    /// The session closes because the server is shutting down (close code 1001).
    GoingAway,
}

/// Answers one text message: parsed in one typed pass ([`ClientMessage::parse`]), answered
/// with a [`ServerMessage`].
pub async fn answer(state: &AppState, text: &str, mode: &Mode) -> String {
    let (seq, reply) = match ClientMessage::parse(text) {
        Ok(ClientMessage::Allocate { seq, body }) => {
            (Some(seq), allocate_one(state, &body).await.map(Reply::Decision))
        }
        Ok(ClientMessage::Update { seq, body }) => {
            let reply = match mode {
                Mode::Stateless => Err(ApiError::InvalidBody(
                    "`update` messages edit a session's scene: open the WebSocket at \
                     /v1/ws/scene"
                        .to_owned(),
                )),
                Mode::Scene(slot) => {
                    let current = slot.lock().map(|mut s| s.take()).unwrap_or_default();
                    let made = ws_scene::update(state, current.as_ref(), &body).await;
                    let (reply, kept) = match made {
                        Ok((decision, next)) => (Ok(Reply::Decision(decision)), Some(next)),
                        Err(e) => (Err(e), current),
                    };
                    if let Ok(mut s) = slot.lock() {
                        *s = kept;
                    }
                    reply
                }
            };
            (Some(seq), reply)
        }
        Ok(ClientMessage::Outcome { seq, decision_id, body }) => (
            Some(seq),
            outcomes::record(state, &decision_id, &body)
                .await
                .map(|(created, outcome)| Reply::Outcome(RecordedOutcome { outcome, created })),
        ),
        Err(e) => (e.seq, Err(ApiError::from(e))),
    };
    let reply = reply.unwrap_or_else(|e| Reply::Error { problem: e.problem() });
    message(ServerMessage { seq, reply })
}

/// Room for an answer written in one go: a decision over ten tasks is about 820 bytes, and a
/// buffer grown from serde_json's default of 128 bytes is copied three times on the way.
const ANSWER_BYTES: usize = 1024;

/// The text of `message`.
fn message(message: ServerMessage) -> String {
    let mut text = Vec::with_capacity(ANSWER_BYTES);
    serde_json::to_writer(&mut text, &message)
        .map_err(|e| e.to_string())
        // serde_json writes UTF-8 only.
        .and_then(|()| String::from_utf8(text).map_err(|e| e.to_string()))
        .unwrap_or_else(|e| {
            let problem = ApiError::Internal(format!("cannot write an answer: {e}")).problem();
            let reply = Reply::Error { problem };
            // A problem always serialises: strings and a number.
            serde_json::to_string(&ServerMessage { seq: message.seq, reply }).unwrap_or_default()
        })
}

/// An answer being worked on: on the session's task, or a spawned task's result.
type Answering = Pin<Box<dyn Future<Output = String> + Send>>;

/// The answer to `text`: worked on inline when nothing else is in flight, else on a task of
/// its own (another core may take it). A spawned answer that panics is answered with a
/// problem, without the message's `seq` (it is not known here), and the session goes on.
fn answering(state: AppState, text: String, inline: bool, mode: &Mode) -> Answering {
    let mode = mode.clone();
    if inline {
        return Box::pin(async move { answer(&state, &text, &mode).await });
    }
    let task = tokio::spawn(async move { answer(&state, &text, &mode).await });
    Box::pin(async move {
        task.await.unwrap_or_else(|e| {
            let problem = ApiError::Internal(format!("the answer failed: {e}")).problem();
            message(ServerMessage { seq: None, reply: Reply::Error { problem } })
        })
    })
}

/// What a frame read means for the session.
enum Read {
    /// A text message to answer.
    Answer(String),
    /// A frame refused at once, with this answer.
    Refuse(String),
    /// The peer's pong.
    Pong,
    /// Nothing to do (a ping, which the WebSocket layer answers).
    Nothing,
    /// The peer closed, the stream failed or ended: finish what was read, then stop.
    Stop,
}

fn read<E>(frame: Option<Result<Frame, E>>) -> Read {
    match frame {
        Some(Ok(Frame::Text(text))) => Read::Answer(text),
        Some(Ok(Frame::Binary(_))) => {
            let e = ApiError::InvalidBody(
                "binary messages are not accepted; send JSON text".to_owned(),
            );
            Read::Refuse(message(ServerMessage {
                seq: None,
                reply: Reply::Error { problem: e.problem() },
            }))
        }
        Some(Ok(Frame::Pong(_))) => Read::Pong,
        Some(Ok(Frame::Ping(_))) => Read::Nothing,
        Some(Ok(Frame::Close | Frame::GoingAway)) | Some(Err(_)) | None => Read::Stop,
    }
}

/// Acts on a frame read: a message to answer joins `in_flight` (on the session's task when
/// nothing else is in flight); a refusal comes back, to be written.
fn take(
    read: Read,
    in_flight: &mut FuturesUnordered<Answering>,
    state: &AppState,
    mode: &Mode,
    awaiting_pong: &mut bool,
    reading: &mut bool,
) -> Option<String> {
    match read {
        Read::Answer(text) => {
            let inline = in_flight.is_empty();
            in_flight.push(answering(state.clone(), text, inline, mode));
        }
        Read::Refuse(reply) => return Some(reply),
        Read::Pong => *awaiting_pong = false,
        Read::Nothing => {}
        Read::Stop => *reading = false,
    }
    None
}

/// Most answers written together before a flush.
const WRITE_BATCH: usize = 64;

/// Runs one session until the peer closes, the stream ends, or a ping goes unanswered. A
/// scene session works on one message at a time whatever `window` says.
///
/// An answer is written at once unless more are ready: after each answer, the answers already
/// made and the messages already received (answered in turn when that takes no waiting) go
/// into the same write, up to [`WRITE_BATCH`]. A client that pipelines gets its answers in
/// fewer writes and wake-ups; one that waits for each answer gets it as soon as it is made.
pub async fn session<S, R, E>(
    state: AppState,
    mut sink: S,
    mut stream: R,
    mode: Mode,
    window: usize,
    ping_interval: Duration,
) where
    S: Sink<Frame> + Unpin,
    R: Stream<Item = Result<Frame, E>> + Unpin,
{
    let (_open, mut stopping) = state.drain.session();
    let window = match mode {
        Mode::Stateless => window.max(1),
        Mode::Scene(_) => 1,
    };
    let mut in_flight = FuturesUnordered::<Answering>::new();
    let mut ping = tokio::time::interval(ping_interval);
    ping.reset();
    let mut awaiting_pong = false;
    let mut going_away = *stopping.borrow_and_update();
    let mut reading = !going_away;
    loop {
        if !reading && in_flight.is_empty() {
            break;
        }
        tokio::select! {
            // Shutdown: read nothing more, answer what was read, then close with 1001.
            _ = stopping.changed(), if !going_away => {
                going_away = true;
                reading = false;
            }
            Some(reply) = in_flight.next(), if !in_flight.is_empty() => {
                if sink.feed(Frame::Text(reply)).await.is_err() {
                    return;
                }
                // Polled without waiting: whatever is not ready is polled again, with this
                // task's waker, by the next `select!`.
                for _ in 1..WRITE_BATCH {
                    if !in_flight.is_empty()
                        && let Some(Some(reply)) = in_flight.next().now_or_never()
                    {
                        if sink.feed(Frame::Text(reply)).await.is_err() {
                            return;
                        }
                        continue;
                    }
                    if !(reading && in_flight.len() < window) {
                        break;
                    }
                    let Some(frame) = stream.next().now_or_never() else { break };
                    let read = read(frame);
                    if let Some(reply) = take(read, &mut in_flight, &state, &mode, &mut awaiting_pong, &mut reading)
                        && sink.feed(Frame::Text(reply)).await.is_err()
                    {
                        return;
                    }
                }
                if sink.flush().await.is_err() {
                    return;
                }
            }
            frame = stream.next(), if reading && in_flight.len() < window => {
                let read = read(frame);
                if let Some(reply) = take(read, &mut in_flight, &state, &mode, &mut awaiting_pong, &mut reading)
                    && sink.send(Frame::Text(reply)).await.is_err()
                {
                    return;
                }
            }
            _ = ping.tick() => {
                if awaiting_pong {
                    break;
                }
                awaiting_pong = true;
                if sink.send(Frame::Ping(b"dcmrta".to_vec())).await.is_err() {
                    return;
                }
            }
        }
    }
    let _ = sink.send(if going_away { Frame::GoingAway } else { Frame::Close }).await;
}

/// The routes of this module: the client token when the server has one.
pub fn router(state: &AppState) -> axum::Router<AppState> {
    let client = axum::middleware::from_fn_with_state(state.clone(), super::auth::client);
    axum::Router::new()
        .route("/v1/ws", axum::routing::get(handler))
        .route("/v1/ws/scene", axum::routing::get(scene_handler))
        .layer(client)
}

/// Allocation over a WebSocket (see the module documentation for the messages).
#[utoipa::path(
    get, path = "/v1/ws", operation_id = "websocket", tag = "allocation",
    description = "Upgrade to a WebSocket. Send text messages {\"seq\": n, \"type\": \"allocate\", ...AllocateBody}; each is answered by {\"seq\": n, \"type\": \"decision\", ...Decision} or {\"seq\": n, \"type\": \"error\", \"problem\": Problem}. {\"seq\": n, \"type\": \"outcome\", \"decision_id\": id, \"ttd\": s, \"completion_s\"?: s} reports an outcome (as POST /v1/decisions/{id}/outcome) and is answered {\"seq\": n, \"type\": \"outcome\", ...Outcome, \"created\": bool}. Bad messages do not close the connection; up to the server's window of messages are worked on at once and answers may arrive out of order.",
    security((), ("client_token" = [])),
    responses(
        (status = 101, description = "Switching to the WebSocket protocol"),
        (status = 400, description = "Not a WebSocket upgrade request"),
    )
)]
pub async fn handler(State(state): State<AppState>, upgrade: WebSocketUpgrade) -> Response {
    upgrade_to(state, upgrade, Mode::Stateless)
}

/// Allocation over a WebSocket that keeps a scene (see the module documentation).
#[utoipa::path(
    get, path = "/v1/ws/scene", operation_id = "websocketScene", tag = "allocation",
    description = "Upgrade to a WebSocket that keeps a scene between messages, answered one at a time and in order. Besides the messages of /v1/ws it takes {\"seq\": n, \"type\": \"update\", ...UpdateBody}: the first update names the layout and the policy or experiment and carries every robot and the whole queue; later ones carry only the robots and tasks that changed or left, the clock time_s and the free robot. Between updates every robot's remaining time falls by the time elapsed, and each decision takes its task out of the queue and marks its robot busy at the drop. Each update is answered like an allocate message; one answered with an error changes nothing.",
    security((), ("client_token" = [])),
    responses(
        (status = 101, description = "Switching to the WebSocket protocol"),
        (status = 400, description = "Not a WebSocket upgrade request"),
    )
)]
pub async fn scene_handler(State(state): State<AppState>, upgrade: WebSocketUpgrade) -> Response {
    upgrade_to(state, upgrade, Mode::scene())
}

fn upgrade_to(state: AppState, upgrade: WebSocketUpgrade, mode: Mode) -> Response {
    // The slot is taken before upgrading, so a burst of upgrades cannot overshoot the limit;
    // it is given back when the session ends (or when the upgrade never completes).
    let Ok(slot) = Arc::clone(&state.ws_sessions).try_acquire_owned() else {
        let e = ApiError::TooManySessions(format!(
            "the server has {} WebSocket sessions open, its limit; retry shortly",
            state.limits.max_ws_sessions
        ));
        return ([(header::RETRY_AFTER, "1")], e).into_response();
    };
    let window = state.limits.ws_window;
    let ping = state.limits.ws_ping_interval;
    upgrade
        .max_message_size(state.limits.max_body_bytes)
        // The read buffer is allocated in full when the session opens (128 KiB by default, so
        // 1000 idle sessions would hold 125 MiB of it); a message larger than it is still read whole, in
        // several reads, up to `max_message_size`. The write buffer only batches frames before
        // they are written, and every answer is flushed at once anyway.
        .read_buffer_size(WS_BUFFER_BYTES)
        .write_buffer_size(WS_BUFFER_BYTES)
        .on_upgrade(move |socket| async move {
            run(state, socket, mode, window, ping).await;
            drop(slot);
        })
}

/// Read and write buffer of a WebSocket session: a typical allocation message (tens of robots
/// and tasks) fits in one read.
const WS_BUFFER_BYTES: usize = 8 << 10;

async fn run(state: AppState, socket: WebSocket, mode: Mode, window: usize, ping: Duration) {
    let metrics = Arc::clone(&state.metrics);
    let _open = metrics.ws_session();
    let (sink, stream) = socket.split();
    let sink = sink.with(|frame: Frame| async move {
        Ok::<_, axum::Error>(match frame {
            Frame::Text(t) => Message::Text(t.into()),
            Frame::Binary(b) => Message::Binary(b.into()),
            Frame::Ping(p) => Message::Ping(p.into()),
            Frame::Pong(p) => Message::Pong(p.into()),
            Frame::Close => Message::Close(None),
            Frame::GoingAway => Message::Close(Some(axum::extract::ws::CloseFrame {
                code: axum::extract::ws::close_code::AWAY,
                reason: "the server is shutting down".into(),
            })),
        })
    });
    let stream = stream.map(|m| {
        m.map(|m| match m {
            Message::Text(t) => Frame::Text(t.to_string()),
            Message::Binary(b) => Frame::Binary(b.to_vec()),
            Message::Ping(p) => Frame::Ping(p.to_vec()),
            Message::Pong(p) => Frame::Pong(p.to_vec()),
            Message::Close(_) => Frame::Close,
        })
    });
    session(state, Box::pin(sink), stream, mode, window, ping).await;
}
