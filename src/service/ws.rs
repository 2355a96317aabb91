//! `GET /v1/ws`: allocation over a WebSocket.
//!
//! Each text message is `{"seq": n, "type": "allocate", ...the /v1/allocate body}`; the answer
//! is `{"seq": n, "type": "decision", ...the decision}` or `{"seq": n, "type": "error",
//! "problem": {...}}`. A bad message gets an error answer and the connection stays open.
//! Up to `window` requests are worked on at once (answers may come out of order; `seq` pairs
//! them); beyond that the session stops reading, so a fast client is slowed down rather than
//! buffered without bound. The server pings every `ping_interval` and closes a connection that
//! has not answered the previous ping.
//!
//! [`session`] is written over any `Sink`/`Stream` of [`Frame`]s, so it is unit-tested with
//! channels; [`handler`] adapts axum's WebSocket to it.

use std::time::Duration;

use axum::extract::State;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::response::Response;
use futures_util::stream::FuturesUnordered;
use futures_util::{Sink, SinkExt, Stream, StreamExt};
use serde_json::{Map, Value};

use super::AppState;
use super::allocate::{AllocateBody, allocate_one};
use super::problem::ApiError;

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
    /// The peer closes.
    Close,
}

/// Answers one text message.
pub async fn answer(state: &AppState, text: &str) -> String {
    let (seq, result) = match parse_message(text) {
        Ok((seq, body)) => (seq, allocate_one(state, &body).await),
        Err((seq, e)) => (seq, Err(e)),
    };
    let mut out = Map::new();
    out.insert("seq".to_owned(), seq.map_or(Value::Null, Value::from));
    match result {
        Ok(decision) => {
            out.insert("type".to_owned(), Value::from("decision"));
            if let Ok(Value::Object(fields)) = serde_json::to_value(&decision) {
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

type MessageError = (Option<u64>, ApiError);

fn parse_message(text: &str) -> Result<(Option<u64>, AllocateBody), MessageError> {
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
    match fields.remove("type") {
        Some(Value::String(t)) if t == "allocate" => {}
        Some(other) => {
            return Err((
                Some(seq),
                ApiError::InvalidBody(format!(
                    "unknown message type {other}, expected \"allocate\""
                )),
            ));
        }
        None => return Err((Some(seq), ApiError::InvalidBody("missing field `type`".to_owned()))),
    }
    let body = serde_json::from_value(Value::Object(fields))
        .map_err(|e| (Some(seq), ApiError::InvalidBody(e.to_string())))?;
    Ok((Some(seq), body))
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
    let mut in_flight = FuturesUnordered::new();
    let mut ping = tokio::time::interval(ping_interval);
    ping.reset();
    let mut awaiting_pong = false;
    let mut reading = true;
    loop {
        tokio::select! {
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
                    Some(Ok(Frame::Close)) | Some(Err(_)) | None => reading = false,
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
        if !reading && in_flight.is_empty() {
            break;
        }
    }
    let _ = sink.send(Frame::Close).await;
}

/// Allocation over a WebSocket (see the module documentation for the messages).
#[utoipa::path(
    get, path = "/v1/ws", tag = "allocation",
    description = "Upgrade to a WebSocket. Send text messages {\"seq\": n, \"type\": \"allocate\", ...AllocateBody}; each is answered by {\"seq\": n, \"type\": \"decision\", ...Decision} or {\"seq\": n, \"type\": \"error\", \"problem\": Problem}. Bad messages do not close the connection; up to the server's window of messages are worked on at once and answers may arrive out of order.",
    responses(
        (status = 101, description = "Switching to the WebSocket protocol"),
        (status = 400, description = "Not a WebSocket upgrade request"),
    )
)]
pub async fn handler(State(state): State<AppState>, upgrade: WebSocketUpgrade) -> Response {
    let window = state.limits.ws_window;
    let ping = state.limits.ws_ping_interval;
    upgrade
        .max_message_size(state.limits.max_body_bytes)
        .on_upgrade(move |socket| run(state, socket, window, ping))
}

async fn run(state: AppState, socket: WebSocket, window: usize, ping: Duration) {
    let (sink, stream) = socket.split();
    let sink = sink.with(|frame: Frame| async move {
        Ok::<_, axum::Error>(match frame {
            Frame::Text(t) => Message::Text(t.into()),
            Frame::Binary(b) => Message::Binary(b.into()),
            Frame::Ping(p) => Message::Ping(p.into()),
            Frame::Pong(p) => Message::Pong(p.into()),
            Frame::Close => Message::Close(None),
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
