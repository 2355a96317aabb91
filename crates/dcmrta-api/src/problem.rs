//! RFC 9457 problem details, and every kind of problem the service answers.
//!
//! Each kind is listed once, in [`ProblemKind`], with its slug, status and title. Its `type`
//! URI is `/problems/{slug}`, a reference relative to the service (RFC 9457 §3.1.1), which
//! the service itself answers with [`ProblemType`].

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// An RFC 9457 problem details object (`application/problem+json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Problem {
    /// A URI identifying the kind of problem, `/problems/{slug}` (relative to the service,
    /// which answers it); stable, for programs to match on.
    #[serde(rename = "type")]
    pub kind: String,
    /// A short summary of the kind of problem, the same for every occurrence.
    pub title: String,
    /// The HTTP status code.
    pub status: u16,
    /// What went wrong in this occurrence, precise enough to fix the request.
    pub detail: String,
}

impl Problem {
    /// The problem of `kind` with `detail`.
    pub fn new(kind: ProblemKind, detail: impl Into<String>) -> Problem {
        Problem {
            kind: kind.uri(),
            title: kind.title().to_owned(),
            status: kind.status(),
            detail: detail.into(),
        }
    }

    /// The kind of this problem, if its `type` is one of [`ProblemKind`]'s URIs.
    pub fn problem_kind(&self) -> Option<ProblemKind> {
        self.kind.strip_prefix(PROBLEM_PATH).and_then(ProblemKind::from_slug)
    }
}

/// The media type of problem details.
pub const PROBLEM_JSON: &str = "application/problem+json";

/// Where the problem types are described: `type` is this path and the slug.
pub const PROBLEM_PATH: &str = "/problems/";

/// Every kind of problem the service answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ProblemKind {
    /// The body (or WebSocket message) is not well-formed JSON.
    MalformedJson,
    /// An uploaded layout's text does not parse; the detail names the line and column.
    LayoutSyntax,
    /// The endpoint needs a bearer token (the admin token, or the client token when the server has one) and the request has none or a wrong one.
    Unauthorized,
    /// No such route, layout, policy, experiment or decision.
    NotFound,
    /// The path exists but not with this method.
    MethodNotAllowed,
    /// The request body did not arrive in full within the server's body timeout (--body-timeout-ms); the connection is closed.
    BodyTimeout,
    /// The operation is not allowed on this resource in its current state, e.g. replacing a built-in layout or an outcome reported twice with different values.
    Conflict,
    /// The body, or a list in it (robots, tasks), is larger than the server's limit.
    TooLarge,
    /// The body's Content-Type is not the one the endpoint takes (application/json for JSON bodies).
    UnsupportedMediaType,
    /// The body is JSON but not of the expected shape: a missing or unknown field, or a value of the wrong type.
    InvalidBody,
    /// An allocation request names neither a policy nor an experiment, or both.
    PolicyOrExperiment,
    /// The task queue of an allocation request is empty.
    EmptyQueue,
    /// A batch request lists no free robot.
    NoFreeRobot,
    /// A batch request has more free robots than queued tasks; a task is never assigned twice.
    NotEnoughTasks,
    /// The free robot is not among the request's robots.
    UnknownRobot,
    /// A scene update removes a task that is not in the session's queue.
    UnknownTask,
    /// A scene update continues a scene the WebSocket session has not opened.
    NoScene,
    /// A robot or task id appears more than once in a request.
    DuplicateId,
    /// An id is out of range: robot ids fit in 32 bits, task ids in 2^53 - 1.
    InvalidId,
    /// A number is not finite or out of its range (remaining_time: 0 ..= 1e6 s; ttd and completion_s: finite, at least 0).
    InvalidNumber,
    /// A cell lies outside the layout.
    OffGrid,
    /// A cell is blocked (a shelf or wall), not in the layout's main area.
    BlockedCell,
    /// A cell cannot be reached from the others on the layout's grid.
    UnreachableCell,
    /// The decision would cost more steps than the server allows (--max-decision-cost); send fewer robots or tasks.
    TooExpensive,
    /// No layout of that name is built in or registered.
    UnknownLayout,
    /// An uploaded layout parses but cannot be used (no main area, no pickup or drop cells, too large).
    InvalidLayout,
    /// A layout name is not 1 to 64 characters of A-Z a-z 0-9 _ - .
    InvalidLayoutName,
    /// The width or height of a direct or generated layout is out of range, or given for a layout that has its own.
    InvalidSize,
    /// A generated layout would have more cells than the server builds (--max-generated-cells).
    LayoutTooLarge,
    /// No policy of that name: a baseline, a shipped or uploaded learned policy dcmrta/NAME.
    UnknownPolicy,
    /// An uploaded ONNX model does not load as a policy.
    InvalidPolicy,
    /// A policy name is not 1 to 64 characters of A-Z a-z 0-9 _ - .
    InvalidPolicyName,
    /// The policy has no version of that name.
    UnknownPolicyVersion,
    /// A policy version is not 1 to 64 characters of A-Z a-z 0-9 _ - .
    InvalidPolicyVersion,
    /// An allocation request names an experiment that does not exist.
    UnknownExperiment,
    /// The experiment is scheduled for later or stopped; name a policy instead.
    ExperimentNotRunning,
    /// The experiment assigns fleets to arms and the request has no fleet id.
    MissingFleet,
    /// The request names a switchback experiment but carries no `time_s` (the fleet's clock).
    MissingTime,
    /// The experiment's design fields do not fit its unit (window of a switchback, planned
    /// horizon, the interference override of `robot`/`request`).
    InvalidDesign,
    /// An experiment name is not 1 to 64 characters of A-Z a-z 0-9 _ - .
    InvalidExperimentName,
    /// An experiment needs 2 to 16 arms with distinct policies and weights in 1 ..= 1 000 000.
    InvalidArms,
    /// min_outcomes is outside 2 ..= 1 000 000 000.
    InvalidMinOutcomes,
    /// A start or stop time is not Unix milliseconds at least 0, or the stop is not after the start.
    InvalidTime,
    /// A query parameter does not parse.
    InvalidQuery,
    /// The server failed to answer; the cause is in its log.
    Internal,
    /// The database cannot be reached right now; retry later.
    Unavailable,
    /// Too many decisions are in flight (--max-in-flight), or the decision log could not take the decision in time (--log-wait-ms); retry shortly.
    Overloaded,
    /// The decision took longer than the server allows (--decision-timeout-ms) and was abandoned.
    Timeout,
    /// The server has as many WebSocket sessions open as it allows (--max-ws-sessions); retry after Retry-After seconds.
    TooManySessions,
    /// The server has as many connections open as it allows (--max-connections); retry after Retry-After seconds.
    TooManyConnections,
}

impl ProblemKind {
    /// Every kind, by status.
    pub const ALL: [ProblemKind; 50] = [
        ProblemKind::MalformedJson,
        ProblemKind::LayoutSyntax,
        ProblemKind::Unauthorized,
        ProblemKind::NotFound,
        ProblemKind::MethodNotAllowed,
        ProblemKind::BodyTimeout,
        ProblemKind::Conflict,
        ProblemKind::TooLarge,
        ProblemKind::UnsupportedMediaType,
        ProblemKind::InvalidBody,
        ProblemKind::PolicyOrExperiment,
        ProblemKind::EmptyQueue,
        ProblemKind::NoFreeRobot,
        ProblemKind::NotEnoughTasks,
        ProblemKind::UnknownRobot,
        ProblemKind::UnknownTask,
        ProblemKind::NoScene,
        ProblemKind::DuplicateId,
        ProblemKind::InvalidId,
        ProblemKind::InvalidNumber,
        ProblemKind::OffGrid,
        ProblemKind::BlockedCell,
        ProblemKind::UnreachableCell,
        ProblemKind::TooExpensive,
        ProblemKind::UnknownLayout,
        ProblemKind::InvalidLayout,
        ProblemKind::InvalidLayoutName,
        ProblemKind::InvalidSize,
        ProblemKind::LayoutTooLarge,
        ProblemKind::UnknownPolicy,
        ProblemKind::InvalidPolicy,
        ProblemKind::InvalidPolicyName,
        ProblemKind::UnknownPolicyVersion,
        ProblemKind::InvalidPolicyVersion,
        ProblemKind::UnknownExperiment,
        ProblemKind::ExperimentNotRunning,
        ProblemKind::MissingFleet,
        ProblemKind::MissingTime,
        ProblemKind::InvalidDesign,
        ProblemKind::InvalidExperimentName,
        ProblemKind::InvalidArms,
        ProblemKind::InvalidMinOutcomes,
        ProblemKind::InvalidTime,
        ProblemKind::InvalidQuery,
        ProblemKind::Internal,
        ProblemKind::Unavailable,
        ProblemKind::Overloaded,
        ProblemKind::Timeout,
        ProblemKind::TooManySessions,
        ProblemKind::TooManyConnections,
    ];

    /// The stable slug, the last segment of the `type` URI.
    pub fn slug(self) -> &'static str {
        match self {
            ProblemKind::MalformedJson => "malformed-json",
            ProblemKind::LayoutSyntax => "layout-syntax",
            ProblemKind::Unauthorized => "unauthorized",
            ProblemKind::NotFound => "not-found",
            ProblemKind::MethodNotAllowed => "method-not-allowed",
            ProblemKind::BodyTimeout => "body-timeout",
            ProblemKind::Conflict => "conflict",
            ProblemKind::TooLarge => "too-large",
            ProblemKind::UnsupportedMediaType => "unsupported-media-type",
            ProblemKind::InvalidBody => "invalid-body",
            ProblemKind::PolicyOrExperiment => "policy-or-experiment",
            ProblemKind::EmptyQueue => "empty-queue",
            ProblemKind::NoFreeRobot => "no-free-robot",
            ProblemKind::NotEnoughTasks => "not-enough-tasks",
            ProblemKind::UnknownRobot => "unknown-robot",
            ProblemKind::UnknownTask => "unknown-task",
            ProblemKind::NoScene => "no-scene",
            ProblemKind::DuplicateId => "duplicate-id",
            ProblemKind::InvalidId => "invalid-id",
            ProblemKind::InvalidNumber => "invalid-number",
            ProblemKind::OffGrid => "off-grid",
            ProblemKind::BlockedCell => "blocked-cell",
            ProblemKind::UnreachableCell => "unreachable-cell",
            ProblemKind::TooExpensive => "too-expensive",
            ProblemKind::UnknownLayout => "unknown-layout",
            ProblemKind::InvalidLayout => "invalid-layout",
            ProblemKind::InvalidLayoutName => "invalid-layout-name",
            ProblemKind::InvalidSize => "invalid-size",
            ProblemKind::LayoutTooLarge => "layout-too-large",
            ProblemKind::UnknownPolicy => "unknown-policy",
            ProblemKind::InvalidPolicy => "invalid-policy",
            ProblemKind::InvalidPolicyName => "invalid-policy-name",
            ProblemKind::UnknownPolicyVersion => "unknown-policy-version",
            ProblemKind::InvalidPolicyVersion => "invalid-policy-version",
            ProblemKind::UnknownExperiment => "unknown-experiment",
            ProblemKind::ExperimentNotRunning => "experiment-not-running",
            ProblemKind::MissingFleet => "missing-fleet",
            ProblemKind::MissingTime => "missing-time",
            ProblemKind::InvalidDesign => "invalid-design",
            ProblemKind::InvalidExperimentName => "invalid-experiment-name",
            ProblemKind::InvalidArms => "invalid-arms",
            ProblemKind::InvalidMinOutcomes => "invalid-min-outcomes",
            ProblemKind::InvalidTime => "invalid-time",
            ProblemKind::InvalidQuery => "invalid-query",
            ProblemKind::Internal => "internal",
            ProblemKind::Unavailable => "unavailable",
            ProblemKind::Overloaded => "overloaded",
            ProblemKind::Timeout => "timeout",
            ProblemKind::TooManySessions => "too-many-sessions",
            ProblemKind::TooManyConnections => "too-many-connections",
        }
    }

    /// The HTTP status code.
    pub fn status(self) -> u16 {
        match self {
            ProblemKind::MalformedJson => 400,
            ProblemKind::LayoutSyntax => 400,
            ProblemKind::Unauthorized => 401,
            ProblemKind::NotFound => 404,
            ProblemKind::MethodNotAllowed => 405,
            ProblemKind::BodyTimeout => 408,
            ProblemKind::Conflict => 409,
            ProblemKind::TooLarge => 413,
            ProblemKind::UnsupportedMediaType => 415,
            ProblemKind::InvalidBody => 422,
            ProblemKind::PolicyOrExperiment => 422,
            ProblemKind::EmptyQueue => 422,
            ProblemKind::NoFreeRobot => 422,
            ProblemKind::NotEnoughTasks => 422,
            ProblemKind::UnknownRobot => 422,
            ProblemKind::UnknownTask => 422,
            ProblemKind::NoScene => 422,
            ProblemKind::DuplicateId => 422,
            ProblemKind::InvalidId => 422,
            ProblemKind::InvalidNumber => 422,
            ProblemKind::OffGrid => 422,
            ProblemKind::BlockedCell => 422,
            ProblemKind::UnreachableCell => 422,
            ProblemKind::TooExpensive => 422,
            ProblemKind::UnknownLayout => 422,
            ProblemKind::InvalidLayout => 422,
            ProblemKind::InvalidLayoutName => 422,
            ProblemKind::InvalidSize => 422,
            ProblemKind::LayoutTooLarge => 422,
            ProblemKind::UnknownPolicy => 422,
            ProblemKind::InvalidPolicy => 422,
            ProblemKind::InvalidPolicyName => 422,
            ProblemKind::UnknownPolicyVersion => 422,
            ProblemKind::InvalidPolicyVersion => 422,
            ProblemKind::UnknownExperiment => 422,
            ProblemKind::ExperimentNotRunning => 422,
            ProblemKind::MissingFleet => 422,
            ProblemKind::MissingTime => 422,
            ProblemKind::InvalidDesign => 422,
            ProblemKind::InvalidExperimentName => 422,
            ProblemKind::InvalidArms => 422,
            ProblemKind::InvalidMinOutcomes => 422,
            ProblemKind::InvalidTime => 422,
            ProblemKind::InvalidQuery => 422,
            ProblemKind::Internal => 500,
            ProblemKind::Unavailable => 503,
            ProblemKind::Overloaded => 503,
            ProblemKind::Timeout => 503,
            ProblemKind::TooManySessions => 503,
            ProblemKind::TooManyConnections => 503,
        }
    }

    /// The short summary, the same for every occurrence.
    pub fn title(self) -> &'static str {
        match self {
            ProblemKind::MalformedJson => "Malformed JSON",
            ProblemKind::LayoutSyntax => "Layout does not parse",
            ProblemKind::Unauthorized => "Unauthorized",
            ProblemKind::NotFound => "Not found",
            ProblemKind::MethodNotAllowed => "Method not allowed",
            ProblemKind::BodyTimeout => "Request body timed out",
            ProblemKind::Conflict => "Conflict",
            ProblemKind::TooLarge => "Request too large",
            ProblemKind::UnsupportedMediaType => "Unsupported media type",
            ProblemKind::InvalidBody => "Invalid request body",
            ProblemKind::PolicyOrExperiment => "Policy or experiment",
            ProblemKind::EmptyQueue => "Empty queue",
            ProblemKind::NoFreeRobot => "No free robot",
            ProblemKind::NotEnoughTasks => "Not enough tasks",
            ProblemKind::UnknownRobot => "Unknown robot",
            ProblemKind::UnknownTask => "Unknown task",
            ProblemKind::NoScene => "No scene",
            ProblemKind::DuplicateId => "Duplicate id",
            ProblemKind::InvalidId => "Invalid id",
            ProblemKind::InvalidNumber => "Invalid number",
            ProblemKind::OffGrid => "Cell off the grid",
            ProblemKind::BlockedCell => "Blocked cell",
            ProblemKind::UnreachableCell => "Unreachable cell",
            ProblemKind::TooExpensive => "Decision too expensive",
            ProblemKind::UnknownLayout => "Unknown layout",
            ProblemKind::InvalidLayout => "Invalid layout",
            ProblemKind::InvalidLayoutName => "Invalid layout name",
            ProblemKind::InvalidSize => "Invalid size",
            ProblemKind::LayoutTooLarge => "Layout too large",
            ProblemKind::UnknownPolicy => "Unknown policy",
            ProblemKind::InvalidPolicy => "Invalid policy",
            ProblemKind::InvalidPolicyName => "Invalid policy name",
            ProblemKind::UnknownPolicyVersion => "Unknown policy version",
            ProblemKind::InvalidPolicyVersion => "Invalid policy version",
            ProblemKind::UnknownExperiment => "Unknown experiment",
            ProblemKind::ExperimentNotRunning => "Experiment not running",
            ProblemKind::MissingFleet => "Missing fleet",
            ProblemKind::MissingTime => "Missing time",
            ProblemKind::InvalidDesign => "Invalid experiment design",
            ProblemKind::InvalidExperimentName => "Invalid experiment name",
            ProblemKind::InvalidArms => "Invalid arms",
            ProblemKind::InvalidMinOutcomes => "Invalid min_outcomes",
            ProblemKind::InvalidTime => "Invalid time",
            ProblemKind::InvalidQuery => "Invalid query",
            ProblemKind::Internal => "Internal server error",
            ProblemKind::Unavailable => "Service unavailable",
            ProblemKind::Overloaded => "Service overloaded",
            ProblemKind::Timeout => "Decision timed out",
            ProblemKind::TooManySessions => "Too many WebSocket sessions",
            ProblemKind::TooManyConnections => "Too many connections",
        }
    }

    /// What the kind means and how to fix a request that meets it.
    pub fn description(self) -> &'static str {
        match self {
            ProblemKind::MalformedJson => {
                "The body (or WebSocket message) is not well-formed JSON."
            }
            ProblemKind::LayoutSyntax => {
                "An uploaded layout's text does not parse; the detail names the line and column."
            }
            ProblemKind::Unauthorized => {
                "The endpoint needs a bearer token (the admin token, or the client token when the server has one) and the request has none or a wrong one."
            }
            ProblemKind::NotFound => "No such route, layout, policy, experiment or decision.",
            ProblemKind::MethodNotAllowed => "The path exists but not with this method.",
            ProblemKind::BodyTimeout => {
                "The request body did not arrive in full within the server's body timeout (--body-timeout-ms); the connection is closed."
            }
            ProblemKind::Conflict => {
                "The operation is not allowed on this resource in its current state, e.g. replacing a built-in layout or an outcome reported twice with different values."
            }
            ProblemKind::TooLarge => {
                "The body, or a list in it (robots, tasks), is larger than the server's limit."
            }
            ProblemKind::UnsupportedMediaType => {
                "The body's Content-Type is not the one the endpoint takes (application/json for JSON bodies)."
            }
            ProblemKind::InvalidBody => {
                "The body is JSON but not of the expected shape: a missing or unknown field, or a value of the wrong type."
            }
            ProblemKind::PolicyOrExperiment => {
                "An allocation request names neither a policy nor an experiment, or both."
            }
            ProblemKind::EmptyQueue => "The task queue of an allocation request is empty.",
            ProblemKind::NoFreeRobot => "A batch request lists no free robot.",
            ProblemKind::NotEnoughTasks => {
                "A batch request has more free robots than queued tasks; a task is never assigned twice."
            }
            ProblemKind::UnknownRobot => "The free robot is not among the request's robots.",
            ProblemKind::UnknownTask => {
                "A scene update removes a task that is not in the session's queue."
            }
            ProblemKind::NoScene => {
                "A scene update (`GET /v1/ws/scene`) continues a scene the session has not \
                 opened: the first update names the layout and a policy or experiment and \
                 carries the whole fleet and queue."
            }
            ProblemKind::DuplicateId => "A robot or task id appears more than once in a request.",
            ProblemKind::InvalidId => {
                "An id is out of range: robot ids fit in 32 bits, task ids in 2^53 - 1."
            }
            ProblemKind::InvalidNumber => {
                "A number is not finite or out of its range (remaining_time: 0 ..= 1e6 s; ttd and completion_s: finite, at least 0)."
            }
            ProblemKind::OffGrid => "A cell lies outside the layout.",
            ProblemKind::BlockedCell => {
                "A cell is blocked (a shelf or wall), not in the layout's main area."
            }
            ProblemKind::UnreachableCell => {
                "A cell cannot be reached from the others on the layout's grid."
            }
            ProblemKind::TooExpensive => {
                "The decision would cost more steps than the server allows (--max-decision-cost); send fewer robots or tasks."
            }
            ProblemKind::UnknownLayout => "No layout of that name is built in or registered.",
            ProblemKind::InvalidLayout => {
                "An uploaded layout parses but cannot be used (no main area, no pickup or drop cells, too large)."
            }
            ProblemKind::InvalidLayoutName => {
                "A layout name is not 1 to 64 characters of A-Z a-z 0-9 _ - ."
            }
            ProblemKind::InvalidSize => {
                "The width or height of a direct or generated layout is out of range, or given for a layout that has its own."
            }
            ProblemKind::LayoutTooLarge => {
                "A generated layout would have more cells than the server builds (--max-generated-cells)."
            }
            ProblemKind::UnknownPolicy => {
                "No policy of that name: a baseline, a shipped or uploaded learned policy dcmrta/NAME."
            }
            ProblemKind::InvalidPolicy => "An uploaded ONNX model does not load as a policy.",
            ProblemKind::InvalidPolicyName => {
                "A policy name is not 1 to 64 characters of A-Z a-z 0-9 _ - ."
            }
            ProblemKind::UnknownPolicyVersion => "The policy has no version of that name.",
            ProblemKind::InvalidPolicyVersion => {
                "A policy version is not 1 to 64 characters of A-Z a-z 0-9 _ - ."
            }
            ProblemKind::UnknownExperiment => {
                "An allocation request names an experiment that does not exist."
            }
            ProblemKind::ExperimentNotRunning => {
                "The experiment is scheduled for later or stopped; name a policy instead."
            }
            ProblemKind::MissingFleet => {
                "The experiment assigns fleets to arms and the request has no fleet id."
            }
            ProblemKind::MissingTime => {
                "The experiment is a switchback and the request has no time_s (the fleet's clock)."
            }
            ProblemKind::InvalidDesign => {
                "The experiment's design fields do not fit its unit: window_s and burn_in_s are for switchback, planned_units for switchback and fleet, and robot or request need allow_interference."
            }
            ProblemKind::InvalidExperimentName => {
                "An experiment name is not 1 to 64 characters of A-Z a-z 0-9 _ - ."
            }
            ProblemKind::InvalidArms => {
                "An experiment needs 2 to 16 arms with distinct policies and weights in 1 ..= 1 000 000."
            }
            ProblemKind::InvalidMinOutcomes => "min_outcomes is outside 2 ..= 1 000 000 000.",
            ProblemKind::InvalidTime => {
                "A start or stop time is not Unix milliseconds at least 0, or the stop is not after the start."
            }
            ProblemKind::InvalidQuery => "A query parameter does not parse.",
            ProblemKind::Internal => "The server failed to answer; the cause is in its log.",
            ProblemKind::Unavailable => "The database cannot be reached right now; retry later.",
            ProblemKind::Overloaded => {
                "Too many decisions are in flight (--max-in-flight), or the decision log could not take the decision in time (--log-wait-ms); retry shortly."
            }
            ProblemKind::Timeout => {
                "The decision took longer than the server allows (--decision-timeout-ms) and was abandoned."
            }
            ProblemKind::TooManySessions => {
                "The server has as many WebSocket sessions open as it allows (--max-ws-sessions); retry after Retry-After seconds."
            }
            ProblemKind::TooManyConnections => {
                "The server has as many connections open as it allows (--max-connections); retry after Retry-After seconds."
            }
        }
    }

    /// The `type` URI: `/problems/{slug}`.
    pub fn uri(self) -> String {
        format!("{PROBLEM_PATH}{}", self.slug())
    }

    /// The kind of `slug`.
    pub fn from_slug(slug: &str) -> Option<ProblemKind> {
        ProblemKind::ALL.into_iter().find(|k| k.slug() == slug)
    }
}

/// `GET /problems/{slug}`: what a problem type means.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(example = json!({"type": "/problems/empty-queue", "title": "Empty queue", "status": 422,
    "description": "The task queue of an allocation request is empty."}))]
pub struct ProblemType {
    /// The `type` URI problems of this kind carry.
    #[serde(rename = "type")]
    pub kind: String,
    /// Its title.
    pub title: String,
    /// Its status code.
    pub status: u16,
    /// What it means.
    pub description: String,
}

impl From<ProblemKind> for ProblemType {
    fn from(kind: ProblemKind) -> Self {
        ProblemType {
            kind: kind.uri(),
            title: kind.title().to_owned(),
            status: kind.status(),
            description: kind.description().to_owned(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_slug_is_listed_once_and_found_again() {
        let mut slugs: Vec<&str> = ProblemKind::ALL.iter().map(|k| k.slug()).collect();
        slugs.sort_unstable();
        let n = slugs.len();
        slugs.dedup();
        assert_eq!(slugs.len(), n, "a slug is listed twice");
        for k in ProblemKind::ALL {
            assert_eq!(ProblemKind::from_slug(k.slug()), Some(k));
            assert_eq!(Problem::new(k, "x").problem_kind(), Some(k));
            assert!((400..600).contains(&k.status()), "{k:?}");
        }
    }
}
