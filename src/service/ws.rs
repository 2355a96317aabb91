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
//! buffered without bound. The server pings every `ping_interval` and closes a connection that
//! has not answered the previous ping. When the server shuts down, a session stops reading,
//! answers the messages it has read and closes with 1001 (going away). At most
//! `max_ws_sessions` sessions are open at once; an upgrade beyond that is answered 503
//! (`too-many-sessions`) without upgrading.
//!
//! [`session`] is written over any `Sink`/`Stream` of [`Frame`]s, so it is unit-tested with
//! channels; [`handler`] adapts axum's WebSocket to it.

use std::sync::Arc;
use std::time::Duration;

use axum::extract::State;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use futures_util::stream::FuturesUnordered;
use futures_util::{Sink, SinkExt, Stream, StreamExt};
use serde_json::{Map, Value};

use super::AppState;
use super::allocate::{AllocateBody, allocate_one};
use super::outcomes::{self, OutcomeBody};
use super::problem::{ApiError, Problem};

/// A parsed message.
enum Request {
    Allocate(Box<AllocateBody>),
    Outcome(String, OutcomeBody),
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

/// Answers one text message.
pub async fn answer(state: &AppState, text: &str) -> String {
    // The common case, a well-formed allocation, is read in one typed pass, without a JSON
    // tree of the message (a 100-robot message is hundreds of small maps); anything else
    // takes the general path, which also words every error.
    if let Some((seq, body)) = fast_allocate(text) {
        return match allocate_one(state, &body).await {
            Ok(decision) => match serde_json::to_string(&decision) {
                // `{"seq":n,"type":"decision",` + the decision's own fields.
                Ok(json) => match json.strip_prefix('{') {
                    Some(fields) if fields != "}" => {
                        format!("{{\"seq\":{seq},\"type\":\"decision\",{fields}")
                    }
                    _ => reply(Some(seq), Err(ApiError::Internal("empty decision".to_owned()))),
                },
                Err(e) => reply(Some(seq), Err(ApiError::Internal(e.to_string()))),
            },
            Err(e) => reply(Some(seq), Err(e)),
        };
    }
    let (seq, result) = match parse_message(text) {
        Ok((seq, Request::Allocate(body))) => (
            seq,
            allocate_one(state, &body)
                .await
                .map(|d| ("decision", serde_json::to_value(&d).unwrap_or(Value::Null))),
        ),
        Ok((seq, Request::Outcome(id, body))) => (
            seq,
            outcomes::record(state, &id, &body).await.map(|(created, o)| {
                let mut v = serde_json::to_value(&o).unwrap_or(Value::Null);
                v["created"] = Value::from(created);
                ("outcome", v)
            }),
        ),
        Err((seq, e)) => (seq, Err(e)),
    };
    reply(seq, result)
}

/// `{"seq": seq, "type": kind, ...value}` or `{"seq": seq, "type": "error", "problem": ...}`.
fn reply(seq: Option<u64>, result: Result<(&str, Value), ApiError>) -> String {
    let mut out = Map::new();
    out.insert("seq".to_owned(), seq.map_or(Value::Null, Value::from));
    match result {
        Ok((kind, value)) => {
            out.insert("type".to_owned(), Value::from(kind));
            if let Value::Object(fields) = value {
                out.extend(fields);
            }
        }
        Err(e) => {
            out.insert("type".to_owned(), Value::from("error"));
            out.insert(
                "problem".to_owned(),
                serde_json::to_value(e.problem()).unwrap_or(Value::Null),
            );
        }
    }
    Value::Object(out).to_string()
}

/// `{"seq": n, "type": "allocate", ...body}` read in one typed pass; `None` for anything
/// else, including every message with an error (the general path words it).
pub(super) fn fast_allocate(text: &str) -> Option<(u64, AllocateBody)> {
    let m: AllocateMessage = serde_json::from_str(text).ok()?;
    let body = AllocateBody {
        layout: m.layout,
        width: m.width,
        height: m.height,
        robots: m.robots,
        queue: m.queue,
        free_robot: m.free_robot,
        policy: m.policy,
        experiment: m.experiment,
        fleet: m.fleet,
        seed: m.seed,
    };
    Some((m.seq, body))
}

/// An `allocate` message: [`AllocateBody`]'s fields with `seq` and `type`. A second struct
/// rather than `#[serde(flatten)]`, which buffers the whole message and cannot be combined
/// with `deny_unknown_fields`; a test checks that every field of the body comes through.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct AllocateMessage {
    seq: u64,
    #[serde(rename = "type")]
    _kind: AllocateTag,
    layout: String,
    width: Option<u32>,
    height: Option<u32>,
    robots: Vec<super::allocate::RobotBody>,
    queue: Vec<super::allocate::TaskBody>,
    free_robot: u64,
    policy: Option<String>,
    experiment: Option<String>,
    fleet: Option<String>,
    seed: Option<u64>,
}

#[derive(serde::Deserialize)]
#[serde(rename_all = "lowercase")]
enum AllocateTag {
    Allocate,
}

type MessageError = (Option<u64>, ApiError);

fn parse_message(text: &str) -> Result<(Option<u64>, Request), MessageError> {
    let value: Value = serde_json::from_str(text)
        .map_err(|e| (None, ApiError::MalformedJson(format!("message is not JSON: {e}"))))?;
    let Value::Object(mut fields) = value else {
        return Err((None, ApiError::InvalidBody("message is not a JSON object".to_owned())));
    };
    let seq = match fields.remove("seq") {
        Some(v) => Some(v.as_u64().ok_or_else(|| {
            (None, ApiError::InvalidBody(format!("seq must be an unsigned integer, got {v}")))
        })?),
        None => None,
    };
    let Some(seq) = seq else {
        return Err((None, ApiError::InvalidBody("missing field `seq`".to_owned())));
    };
    let invalid = |e: serde_json::Error| (Some(seq), ApiError::InvalidBody(e.to_string()));
    match fields.remove("type") {
        Some(Value::String(t)) if t == "allocate" => {
            let body = serde_json::from_value(Value::Object(fields)).map_err(invalid)?;
            Ok((Some(seq), Request::Allocate(Box::new(body))))
        }
        Some(Value::String(t)) if t == "outcome" => {
            let id = match fields.remove("decision_id") {
                Some(Value::String(id)) => id,
                Some(other) => {
                    return Err((
                        Some(seq),
                        ApiError::InvalidBody(format!("decision_id must be a string, got {other}")),
                    ));
                }
                None => {
                    return Err((
                        Some(seq),
                        ApiError::InvalidBody("missing field `decision_id`".to_owned()),
                    ));
                }
            };
            let body = serde_json::from_value(Value::Object(fields)).map_err(invalid)?;
            Ok((Some(seq), Request::Outcome(id, body)))
        }
        Some(other) => Err((
            Some(seq),
            ApiError::InvalidBody(format!(
                "unknown message type {other}, expected \"allocate\" or \"outcome\""
            )),
        )),
        None => Err((Some(seq), ApiError::InvalidBody("missing field `type`".to_owned()))),
    }
}

/// Runs one session until the peer closes, the stream ends, or a ping goes unanswered.
pub async fn session<S, R, E>(
    state: AppState,
    mut sink: S,
    mut stream: R,
    window: usize,
    ping_interval: Duration,
) where
    S: Sink<Frame> + Unpin,
    R: Stream<Item = Result<Frame, E>> + Unpin,
{
    let (_open, mut stopping) = state.drain.session();
    let mut in_flight = FuturesUnordered::new();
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
                if sink.send(Frame::Text(reply)).await.is_err() {
                    return;
                }
            }
            frame = stream.next(), if reading && in_flight.len() < window.max(1) => {
                match frame {
                    Some(Ok(Frame::Text(text))) => {
                        let state = state.clone();
                        in_flight.push(async move { answer(&state, &text).await });
                    }
                    Some(Ok(Frame::Binary(_))) => {
                        let e = ApiError::InvalidBody("binary messages are not accepted; send JSON text".to_owned());
                        let reply = serde_json::json!({"seq": null, "type": "error", "problem": e.problem()});
                        if sink.send(Frame::Text(reply.to_string())).await.is_err() {
                            return;
                        }
                    }
                    Some(Ok(Frame::Pong(_))) => awaiting_pong = false,
                    Some(Ok(Frame::Ping(_))) => {}
                    // Finish the requests already received, then stop.
                    Some(Ok(Frame::Close | Frame::GoingAway)) | Some(Err(_)) | None => reading = false,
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

/// Allocation over a WebSocket (see the module documentation for the messages).
#[utoipa::path(
    get, path = "/v1/ws", operation_id = "websocket", tag = "allocation",
    description = "Upgrade to a WebSocket. Send text messages {\"seq\": n, \"type\": \"allocate\", ...AllocateBody}; each is answered by {\"seq\": n, \"type\": \"decision\", ...Decision} or {\"seq\": n, \"type\": \"error\", \"problem\": Problem}. {\"seq\": n, \"type\": \"outcome\", \"decision_id\": id, \"ttd\": s, \"completion_s\"?: s} reports an outcome (as POST /v1/decisions/{id}/outcome) and is answered {\"seq\": n, \"type\": \"outcome\", ...Outcome, \"created\": bool}. Bad messages do not close the connection; up to the server's window of messages are worked on at once and answers may arrive out of order.",
    security((), ("client_token" = [])),
    responses(
        (status = 101, description = "Switching to the WebSocket protocol"),
        (status = 401, description = "The server requires a client token (--client-token) and the request has none or a wrong one", body = Problem, content_type = "application/problem+json"),
        (status = 400, description = "Not a WebSocket upgrade request"),
        (status = 503, description = "The server has as many WebSocket sessions open as it allows (--max-ws-sessions); retry after the Retry-After seconds", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn handler(State(state): State<AppState>, upgrade: WebSocketUpgrade) -> Response {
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
            run(state, socket, window, ping).await;
            drop(slot);
        })
}

/// Read and write buffer of a WebSocket session: a typical allocation message (tens of robots
/// and tasks) fits in one read.
const WS_BUFFER_BYTES: usize = 8 << 10;

async fn run(state: AppState, socket: WebSocket, window: usize, ping: Duration) {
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
    session(state, Box::pin(sink), stream, window, ping).await;
}
