//! Allocation: `POST /v1/allocate`, `POST /v1/allocate/batch` and their answers.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Largest id accepted: 2^53 − 1, the largest integer every JSON client represents exactly.
pub const MAX_ID: u64 = (1 << 53) - 1;

/// Largest `time_s` accepted, in seconds (about 3 200 years of Unix time).
pub const MAX_CLOCK_S: f64 = 1e11;

/// Largest `remaining_time` accepted, in seconds (about 11.6 days): far beyond any task, and
/// small enough that every sum and every normalised network input stays finite.
pub const MAX_REMAINING_TIME: f64 = 1e6;

/// A grid cell: `x` is the column, `y` the row (0 at the top).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Point {
    /// Column.
    pub x: u32,
    /// Row.
    pub y: u32,
}

/// A robot as sent by the client.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RobotBody {
    /// Robot id, unique in the request.
    pub id: u64,
    /// Where the robot is, or for a busy robot the cell where it will become free.
    pub position: Point,
    /// Seconds until the robot finishes its current task (0 when free); 0 ..= 1e6.
    pub remaining_time: f64,
    /// The drop cell of its current task, if any.
    #[serde(default)]
    pub destination: Option<Point>,
}

/// A queued task as sent by the client.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TaskBody {
    /// Task id, unique in the request.
    pub id: u64,
    /// Pickup cell.
    pub origin: Point,
    /// Drop cell.
    pub destination: Point,
}

/// Declares an allocation request: the scene fields every request shares (layout, robots,
/// queue, policy or experiment, fleet, seed), then the request's own fields, with
/// [`scene`](AllocateBody::scene) to borrow the shared part. A macro because serde's
/// `flatten` would buffer the whole body and cannot refuse unknown fields.
macro_rules! allocation_request {
    ($(#[$meta:meta])* pub struct $name:ident { $($own:tt)* }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
        #[serde(deny_unknown_fields)]
        pub struct $name {
            /// `direct`, a built-in layout (`A`–`E`, `open`, `*-256`) or a registered layout.
            pub layout: String,
            /// Width of the `direct` layout (default 64); only for `direct`.
            #[serde(default)]
            pub width: Option<u32>,
            /// Height of the `direct` layout (default 64); only for `direct`.
            #[serde(default)]
            pub height: Option<u32>,
            /// All robots, the free ones included.
            pub robots: Vec<RobotBody>,
            /// The visible queue, oldest first.
            pub queue: Vec<TaskBody>,
            $($own)*
            /// `mpdm`, `rbts`, `random`, `lookahead`, a learned policy `dcmrta/<name>` (its
            /// latest version) or `dcmrta/<name>@<version>` (see `GET /v1/policies`); exactly
            /// one of `policy` and `experiment`.
            #[serde(default)]
            pub policy: Option<String>,
            /// A running experiment: the request is routed to one of its arms by the hash of
            /// the experiment name and the unit id (see `POST /v1/experiments`); with unit
            /// `robot` each free robot is routed on its own.
            #[serde(default)]
            pub experiment: Option<String>,
            /// The fleet (warehouse) this request comes from: the unit id of `fleet`
            /// experiments; a switchback experiment gives every fleet its own order of arms.
            #[serde(default)]
            pub fleet: Option<String>,
            /// The fleet's clock at this event, in seconds (Unix time, or a simulator's
            /// time): finite, 0 to 10^11. Needed by switchback experiments, whose windows are
            /// cut from it; logged with the decision.
            #[serde(default)]
            pub time_s: Option<f64>,
            /// Seed of the `random` policy (one generator for all decisions of the request);
            /// without it a fresh seed is drawn and returned.
            #[serde(default)]
            pub seed: Option<u64>,
        }

        impl $name {
            /// The scene fields, borrowed.
            pub fn scene(&self) -> SceneRef<'_> {
                SceneRef {
                    layout: &self.layout,
                    width: self.width,
                    height: self.height,
                    robots: &self.robots,
                    queue: &self.queue,
                    policy: self.policy.as_deref(),
                    experiment: self.experiment.as_deref(),
                    fleet: self.fleet.as_deref(),
                    time_s: self.time_s,
                    seed: self.seed,
                }
            }
        }
    };
}

allocation_request! {
    /// `POST /v1/allocate`: which queued task should the free robot take?
    pub struct AllocateBody {
        /// Id of the free robot.
        pub free_robot: u64,
    }
}

allocation_request! {
    /// `POST /v1/allocate/batch`: several free robots, assigned in the given order; at least
    /// as many queued tasks as free robots.
    pub struct BatchBody {
        /// Ids of the free robots, in the order they are served; no repeats.
        pub free_robots: Vec<u64>,
    }
}

/// The fields every allocation request shares, borrowed from [`AllocateBody`] or
/// [`BatchBody`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneRef<'a> {
    /// Layout name.
    pub layout: &'a str,
    /// `direct` width.
    pub width: Option<u32>,
    /// `direct` height.
    pub height: Option<u32>,
    /// Every robot.
    pub robots: &'a [RobotBody],
    /// The queue.
    pub queue: &'a [TaskBody],
    /// Policy name.
    pub policy: Option<&'a str>,
    /// Experiment name.
    pub experiment: Option<&'a str>,
    /// Fleet id.
    pub fleet: Option<&'a str>,
    /// The fleet's clock, seconds.
    pub time_s: Option<f64>,
    /// Seed of the `random` policy.
    pub seed: Option<u64>,
}

/// A task's score under the policy (higher is preferred; `null` for a task it would never
/// choose).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Score {
    /// Task id.
    pub task_id: u64,
    /// Score; `null` stands for −∞.
    pub score: Option<f64>,
}

/// The distances the decision was based on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Distance {
    /// Task id.
    pub task_id: u64,
    /// Travel distance from the free robot to the pickup, in cells.
    pub k: f64,
    /// Travel distance from the pickup to the drop, in cells.
    pub l: f64,
}

/// One decision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Decision {
    /// UUID of the decision, as logged.
    pub decision_id: String,
    /// The free robot.
    pub robot_id: u64,
    /// The chosen task.
    pub task_id: u64,
    /// The policy that chose.
    pub policy: String,
    /// Version of the policy that chose: the service's version for the baselines, the
    /// registry version for a learned policy (`1` for `dcmrta/A@1`).
    pub version: String,
    /// The seed used by the `random` policy.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// The experiment the request named, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub experiment: Option<String>,
    /// The experiment's arm that decided (its policy, the same as `policy`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arm: Option<String>,
    /// One score per queued task, in queue order.
    pub scores: Vec<Score>,
    /// `k` and `l` per queued task, in queue order.
    pub distances: Vec<Distance>,
    /// Time the service took to decide, in microseconds.
    pub latency_us: u64,
}

/// Answer of the batch endpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct BatchDecision {
    /// One decision per free robot, in request order.
    pub decisions: Vec<Decision>,
}
