//! The WebSocket messages of `GET /v1/ws`.
//!
//! A client sends text messages, each a JSON object with a sequence number `seq` and a `type`:
//!
//! - `{"seq": n, "type": "allocate", ...AllocateBody}`: one decision, as `POST /v1/allocate`;
//! - `{"seq": n, "type": "outcome", "decision_id": id, ...OutcomeBody}`: an outcome, as
//!   `POST /v1/decisions/{id}/outcome`;
//! - `{"seq": n, "type": "update", ...UpdateBody}` (only on `GET /v1/ws/scene`): what changed
//!   in the session's scene since its last decision, and the robot now free.
//!
//! The server answers each with a [`ServerMessage`] carrying the same `seq`:
//! `{"seq": n, "type": "decision", ...Decision}`, `{"seq": n, "type": "outcome", ...Outcome,
//! "created": bool}` or `{"seq": n, "type": "error", "problem": Problem}` (`seq` is `null` when
//! the message was too broken to read it).

use serde::{Deserialize, Serialize, Serializer};

use utoipa::ToSchema;

use crate::allocate::{AllocateBody, Decision, RobotBody, TaskBody};
use crate::outcome::{OutcomeBody, RecordedOutcome};
use crate::problem::{Problem, ProblemKind};

/// A message from the client.
#[derive(Debug, Clone, PartialEq)]
pub enum ClientMessage {
    /// `{"seq": n, "type": "allocate", ...AllocateBody}`.
    Allocate {
        /// Sequence number, echoed in the answer.
        seq: u64,
        /// The allocation request.
        body: Box<AllocateBody>,
    },
    /// `{"seq": n, "type": "update", ...UpdateBody}`.
    Update {
        /// Sequence number, echoed in the answer.
        seq: u64,
        /// What changed, and the free robot.
        body: Box<UpdateBody>,
    },
    /// `{"seq": n, "type": "outcome", "decision_id": id, ...OutcomeBody}`.
    Outcome {
        /// Sequence number, echoed in the answer.
        seq: u64,
        /// The decision the outcome is for.
        decision_id: String,
        /// The outcome.
        body: OutcomeBody,
    },
}

/// `{"type": "update"}` on `GET /v1/ws/scene`: the session keeps a scene (layout, policy or
/// experiment, robots and queue) between messages, so each decision sends only what changed.
///
/// The update that names a `layout` opens the scene (or replaces it): it carries the whole fleet
/// and queue and the scene's `policy` or `experiment`, `fleet` and `seed`. Later updates carry
/// none of these; they name the robots whose state the client knows to differ from the scene's
/// (added or replaced by id), the tasks newly queued (added, or replaced by id), and the ids that
/// left. Between updates the scene follows its own plan: every robot's remaining time falls by
/// the time elapsed (`time_s` is required and never decreases; not below 0), and a decision
/// takes its task out of the queue and marks its robot busy at the task's drop for the travel
/// it takes (as the simulator's dispatcher does). An update answered with an error changes
/// nothing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UpdateBody {
    /// Opens the scene: `direct`, a built-in layout or a registered layout.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub layout: Option<String>,
    /// Width of the `direct` layout; only with `layout`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub width: Option<u32>,
    /// Height of the `direct` layout; only with `layout`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height: Option<u32>,
    /// The scene's policy; only with `layout` (exactly one of `policy` and `experiment`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub policy: Option<String>,
    /// The scene's experiment; only with `layout`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub experiment: Option<String>,
    /// The scene's fleet id; only with `layout`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fleet: Option<String>,
    /// Seed of the `random` policy; only with `layout`. The scene's k-th decision (from 0)
    /// draws from `seed + k`; without it a fresh seed is drawn when the scene opens.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// The fleet's clock at this event, seconds: finite, 0 to 10^11, never less than the
    /// previous update's.
    pub time_s: f64,
    /// Robots added or replaced (by id), remaining times counted from `time_s`; with
    /// `layout`, every robot.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub robots: Vec<RobotBody>,
    /// Tasks added to the queue or replaced (by id; new ones at the end); with `layout`, the
    /// whole queue, oldest first.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub queue: Vec<TaskBody>,
    /// Ids of robots that left the fleet.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub removed_robots: Vec<u64>,
    /// Ids of tasks that left the queue without a decision of this scene.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub removed_tasks: Vec<u64>,
    /// Id of the free robot to decide for.
    pub free_robot: u64,
}

impl UpdateBody {
    /// An update that continues a scene at `time_s` for `free_robot`, with nothing changed (add
    /// what did).
    pub fn at(time_s: f64, free_robot: u64) -> UpdateBody {
        UpdateBody {
            layout: None,
            width: None,
            height: None,
            policy: None,
            experiment: None,
            fleet: None,
            seed: None,
            time_s,
            robots: Vec::new(),
            queue: Vec::new(),
            removed_robots: Vec::new(),
            removed_tasks: Vec::new(),
            free_robot,
        }
    }

    /// The update that opens the scene of `body` at `time_s`: its layout, policy or experiment,
    /// fleet id, seed, fleet, queue and free robot.
    pub fn opening(body: AllocateBody, time_s: f64) -> UpdateBody {
        UpdateBody {
            layout: Some(body.layout),
            width: body.width,
            height: body.height,
            policy: body.policy,
            experiment: body.experiment,
            fleet: body.fleet,
            seed: body.seed,
            robots: body.robots,
            queue: body.queue,
            ..UpdateBody::at(time_s, body.free_robot)
        }
    }
}

/// A message that cannot be read, with the `seq` to answer it under (when it could be found).
#[derive(Debug, Clone, PartialEq)]
pub struct MessageError {
    /// The message's `seq`, if it has a readable one.
    pub seq: Option<u64>,
    /// [`ProblemKind::MalformedJson`] or [`ProblemKind::InvalidBody`].
    pub kind: ProblemKind,
    /// What is wrong.
    pub detail: String,
}

/// The `type` of a client message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
enum ClientType {
    Allocate,
    Update,
    Outcome,
}

/// Every field either message may have: the message is read in one typed pass (no JSON tree;
/// a 100-robot message is hundreds of small maps) and then checked against its `type`.
/// A struct of its own rather than `#[serde(tag = "type")]` with `#[serde(flatten)]`, which
/// buffer the whole message and cannot refuse unknown fields.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMessage {
    seq: Option<u64>,
    #[serde(rename = "type")]
    kind: Option<ClientType>,
    layout: Option<String>,
    width: Option<u32>,
    height: Option<u32>,
    robots: Option<Vec<RobotBody>>,
    queue: Option<Vec<TaskBody>>,
    free_robot: Option<u64>,
    policy: Option<String>,
    experiment: Option<String>,
    fleet: Option<String>,
    time_s: Option<f64>,
    seed: Option<u64>,
    removed_robots: Option<Vec<u64>>,
    removed_tasks: Option<Vec<u64>>,
    decision_id: Option<String>,
    ttd: Option<f64>,
    completion_s: Option<f64>,
}

/// Only the `seq` of a message (serde skips the other fields without building them), to
/// answer one that does not parse under its own number.
#[derive(Deserialize)]
struct SeqOnly {
    seq: Option<u64>,
}

fn missing(seq: u64, field: &str) -> MessageError {
    MessageError {
        seq: Some(seq),
        kind: ProblemKind::InvalidBody,
        detail: format!("missing field `{field}`"),
    }
}

impl ClientMessage {
    /// Reads one text message.
    pub fn parse(text: &str) -> Result<ClientMessage, MessageError> {
        let raw: RawMessage = serde_json::from_str(text).map_err(|e| {
            // The message's number, if it has a readable one, so the client can pair the
            // error with its request.
            let seq = serde_json::from_str::<SeqOnly>(text).ok().and_then(|s| s.seq);
            if e.is_syntax() || e.is_eof() {
                MessageError {
                    seq,
                    kind: ProblemKind::MalformedJson,
                    detail: format!("message is not JSON: {e}"),
                }
            } else {
                MessageError { seq, kind: ProblemKind::InvalidBody, detail: e.to_string() }
            }
        })?;
        let Some(seq) = raw.seq else {
            return Err(MessageError {
                seq: None,
                kind: ProblemKind::InvalidBody,
                detail: "missing field `seq`".to_owned(),
            });
        };
        let misplaced = |fields: &[(&str, bool)], kind: &str| {
            fields.iter().find(|(_, present)| *present).map(|(name, _)| MessageError {
                seq: Some(seq),
                kind: ProblemKind::InvalidBody,
                detail: format!("unknown field `{name}` in an `{kind}` message"),
            })
        };
        match raw.kind {
            None => Err(missing(seq, "type")),
            Some(ClientType::Allocate) => {
                let extra = [
                    ("removed_robots", raw.removed_robots.is_some()),
                    ("removed_tasks", raw.removed_tasks.is_some()),
                    ("decision_id", raw.decision_id.is_some()),
                    ("ttd", raw.ttd.is_some()),
                    ("completion_s", raw.completion_s.is_some()),
                ];
                if let Some(e) = misplaced(&extra, "allocate") {
                    return Err(e);
                }
                let body = AllocateBody {
                    layout: raw.layout.ok_or_else(|| missing(seq, "layout"))?,
                    width: raw.width,
                    height: raw.height,
                    robots: raw.robots.ok_or_else(|| missing(seq, "robots"))?,
                    queue: raw.queue.ok_or_else(|| missing(seq, "queue"))?,
                    free_robot: raw.free_robot.ok_or_else(|| missing(seq, "free_robot"))?,
                    policy: raw.policy,
                    experiment: raw.experiment,
                    fleet: raw.fleet,
                    time_s: raw.time_s,
                    seed: raw.seed,
                };
                Ok(ClientMessage::Allocate { seq, body: Box::new(body) })
            }
            Some(ClientType::Update) => {
                let extra = [
                    ("decision_id", raw.decision_id.is_some()),
                    ("ttd", raw.ttd.is_some()),
                    ("completion_s", raw.completion_s.is_some()),
                ];
                if let Some(e) = misplaced(&extra, "update") {
                    return Err(e);
                }
                let body = UpdateBody {
                    layout: raw.layout,
                    width: raw.width,
                    height: raw.height,
                    policy: raw.policy,
                    experiment: raw.experiment,
                    fleet: raw.fleet,
                    seed: raw.seed,
                    time_s: raw.time_s.ok_or_else(|| missing(seq, "time_s"))?,
                    robots: raw.robots.unwrap_or_default(),
                    queue: raw.queue.unwrap_or_default(),
                    removed_robots: raw.removed_robots.unwrap_or_default(),
                    removed_tasks: raw.removed_tasks.unwrap_or_default(),
                    free_robot: raw.free_robot.ok_or_else(|| missing(seq, "free_robot"))?,
                };
                Ok(ClientMessage::Update { seq, body: Box::new(body) })
            }
            Some(ClientType::Outcome) => {
                let extra = [
                    ("layout", raw.layout.is_some()),
                    ("width", raw.width.is_some()),
                    ("height", raw.height.is_some()),
                    ("robots", raw.robots.is_some()),
                    ("queue", raw.queue.is_some()),
                    ("free_robot", raw.free_robot.is_some()),
                    ("policy", raw.policy.is_some()),
                    ("experiment", raw.experiment.is_some()),
                    ("fleet", raw.fleet.is_some()),
                    ("time_s", raw.time_s.is_some()),
                    ("seed", raw.seed.is_some()),
                    ("removed_robots", raw.removed_robots.is_some()),
                    ("removed_tasks", raw.removed_tasks.is_some()),
                ];
                if let Some(e) = misplaced(&extra, "outcome") {
                    return Err(e);
                }
                Ok(ClientMessage::Outcome {
                    seq,
                    decision_id: raw.decision_id.ok_or_else(|| missing(seq, "decision_id"))?,
                    body: OutcomeBody {
                        ttd: raw.ttd.ok_or_else(|| missing(seq, "ttd"))?,
                        completion_s: raw.completion_s,
                    },
                })
            }
        }
    }

    /// The message's sequence number.
    pub fn seq(&self) -> u64 {
        match self {
            ClientMessage::Allocate { seq, .. }
            | ClientMessage::Update { seq, .. }
            | ClientMessage::Outcome { seq, .. } => *seq,
        }
    }
}

/// `{"seq": n, "type": ..., ...fields}` of a client message.
#[derive(Serialize)]
struct Tagged<'a, T> {
    seq: u64,
    #[serde(rename = "type")]
    kind: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    decision_id: Option<&'a str>,
    #[serde(flatten)]
    body: &'a T,
}

impl Serialize for ClientMessage {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match self {
            ClientMessage::Allocate { seq, body } => {
                Tagged { seq: *seq, kind: "allocate", decision_id: None, body: body.as_ref() }
                    .serialize(serializer)
            }
            ClientMessage::Update { seq, body } => {
                Tagged { seq: *seq, kind: "update", decision_id: None, body: body.as_ref() }
                    .serialize(serializer)
            }
            ClientMessage::Outcome { seq, decision_id, body } => {
                Tagged { seq: *seq, kind: "outcome", decision_id: Some(decision_id), body }
                    .serialize(serializer)
            }
        }
    }
}

/// A message from the server: the answer to the client message numbered `seq`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ServerMessage {
    /// The client message's `seq`; `null` when it could not be read.
    pub seq: Option<u64>,
    /// The answer.
    #[serde(flatten)]
    pub reply: Reply,
}

/// The answer in a [`ServerMessage`], by its `type`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum Reply {
    /// `"type": "decision"` and the decision's fields.
    Decision(Decision),
    /// `"type": "outcome"`, the outcome's fields and `created`.
    Outcome(RecordedOutcome),
    /// `"type": "error"` and the problem.
    Error {
        /// What went wrong.
        problem: Problem,
    },
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::allocate::Point;

    fn body() -> AllocateBody {
        AllocateBody {
            layout: "direct".to_owned(),
            width: Some(8),
            height: None,
            robots: vec![RobotBody {
                id: 1,
                position: Point { x: 0, y: 0 },
                remaining_time: 0.0,
                destination: None,
            }],
            queue: vec![TaskBody {
                id: 7,
                origin: Point { x: 1, y: 1 },
                destination: Point { x: 2, y: 2 },
            }],
            free_robot: 1,
            policy: Some("mpdm".to_owned()),
            experiment: Some("e".to_owned()),
            fleet: Some("f".to_owned()),
            time_s: Some(1.5),
            seed: Some(3),
        }
    }

    #[test]
    fn client_messages_round_trip() {
        let messages = [
            ClientMessage::Allocate { seq: 4, body: Box::new(body()) },
            ClientMessage::Update {
                seq: 6,
                body: Box::new(UpdateBody {
                    robots: body().robots,
                    removed_robots: vec![2],
                    removed_tasks: vec![8, 9],
                    ..UpdateBody::at(4.0, 1)
                }),
            },
            ClientMessage::Update { seq: 7, body: Box::new(UpdateBody::opening(body(), 2.0)) },
            ClientMessage::Outcome {
                seq: 5,
                decision_id: "d".to_owned(),
                body: OutcomeBody { ttd: 1.5, completion_s: Some(3.0) },
            },
        ];
        for m in messages {
            let text = serde_json::to_string(&m).unwrap();
            assert_eq!(ClientMessage::parse(&text), Ok(m), "{text}");
        }
    }

    #[test]
    fn broken_messages_name_their_fault_and_keep_their_seq() {
        let cases = [
            ("{", None, ProblemKind::MalformedJson, "not JSON"),
            (r#"{"type":"allocate"}"#, None, ProblemKind::InvalidBody, "`seq`"),
            (r#"{"seq":2}"#, Some(2), ProblemKind::InvalidBody, "`type`"),
            (r#"{"seq":2,"type":"nope"}"#, Some(2), ProblemKind::InvalidBody, "unknown variant"),
            (r#"{"seq":3,"type":"allocate","robots":7}"#, Some(3), ProblemKind::InvalidBody, ""),
            (r#"{"seq":3,"type":"allocate","x":1}"#, Some(3), ProblemKind::InvalidBody, "`x`"),
            (
                r#"{"seq":3,"type":"outcome","ttd":1}"#,
                Some(3),
                ProblemKind::InvalidBody,
                "decision_id",
            ),
            (
                r#"{"seq":3,"type":"outcome","decision_id":"d","ttd":1,"layout":"A"}"#,
                Some(3),
                ProblemKind::InvalidBody,
                "`layout` in an `outcome`",
            ),
            (r#"{"seq":1,"seq":2}"#, None, ProblemKind::InvalidBody, "duplicate field"),
            (
                r#"{"seq":4,"type":"update","free_robot":1}"#,
                Some(4),
                ProblemKind::InvalidBody,
                "time_s",
            ),
            (
                r#"{"seq":4,"type":"update","time_s":1}"#,
                Some(4),
                ProblemKind::InvalidBody,
                "free_robot",
            ),
            (
                r#"{"seq":4,"type":"update","time_s":1,"free_robot":1,"ttd":2}"#,
                Some(4),
                ProblemKind::InvalidBody,
                "`ttd` in an `update`",
            ),
            (
                r#"{"seq":4,"type":"allocate","removed_tasks":[1]}"#,
                Some(4),
                ProblemKind::InvalidBody,
                "`removed_tasks` in an `allocate`",
            ),
        ];
        for (text, seq, kind, words) in cases {
            let e = ClientMessage::parse(text).unwrap_err();
            assert_eq!((e.seq, e.kind), (seq, kind), "{text}: {e:?}");
            assert!(e.detail.contains(words), "{text}: {}", e.detail);
        }
    }

    #[test]
    fn server_messages_have_seq_then_type_then_fields() {
        let m = ServerMessage {
            seq: Some(9),
            reply: Reply::Error { problem: Problem::new(ProblemKind::EmptyQueue, "empty") },
        };
        let text = serde_json::to_string(&m).unwrap();
        assert!(text.starts_with(r#"{"seq":9,"type":"error","problem":{"#), "{text}");
        assert_eq!(serde_json::from_str::<ServerMessage>(&text).unwrap(), m);
    }
}
