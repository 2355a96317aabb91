//! Outcomes of decisions: `POST /v1/decisions/{id}/outcome`.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// `POST /v1/decisions/{id}/outcome`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"ttd": 7.5, "completion_s": 31.0}))]
pub struct OutcomeBody {
    /// Observed travel delay of the robot to the task's pickup, seconds (finite, ≥ 0).
    pub ttd: f64,
    /// Observed time until the task was completed, seconds (finite, ≥ 0).
    #[serde(default)]
    pub completion_s: Option<f64>,
}

/// A recorded outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(example = json!({
    "decision_id": "a0c9d322-446a-4ebf-ac9f-563995b76707", "experiment": "rbts-vs-mpdm",
    "arm": "rbts", "ttd": 7.5, "completion_s": 31.0, "reported_at_ms": 1_765_000_000_000_i64
}))]
pub struct Outcome {
    /// The decision.
    pub decision_id: String,
    /// Its experiment, if it was made under one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub experiment: Option<String>,
    /// Its arm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arm: Option<String>,
    /// Observed TTD, seconds.
    pub ttd: f64,
    /// Observed completion time, seconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub completion_s: Option<f64>,
    /// Unix milliseconds when it was first reported.
    pub reported_at_ms: i64,
}

/// An outcome as recorded, and whether this report created it (`false`: the same outcome had
/// been reported before). The body of `POST /v1/decisions/{id}/outcome`'s answer carries
/// `created` as its status code (201 or 200); a WebSocket reply carries it as a field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RecordedOutcome {
    /// The outcome.
    #[serde(flatten)]
    pub outcome: Outcome,
    /// Whether this report created it.
    pub created: bool,
}
