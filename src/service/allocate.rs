//! `POST /v1/allocate` and `POST /v1/allocate/batch`: one decision, or several in order.
//!
//! The request body is parsed in two steps: serde turns JSON into the wire types below
//! (shape and types, unknown fields rejected), then [`Scene::parse`] turns those into domain
//! values (`RobotState`, `Task`, a resolved layout, a policy) checking everything a policy
//! relies on. After that the policy runs on trusted input and cannot fail on the request.

use std::collections::HashSet;
use std::sync::Arc;
use std::time::Instant;

use dcmrta_alloc::{AllocationRequest, BASELINE_NAMES, Policy, RobotState, Task, baseline};
use dcmrta_layout::Cell;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::AppState;
use super::db::DecisionRow;
use super::problem::{ApiError, ApiJson, Problem};
use super::registry::{Entry, now_ms};

/// Largest id accepted: 2^53 − 1, the largest integer every JSON client represents exactly.
pub const MAX_ID: u64 = (1 << 53) - 1;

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
    /// Seconds until the robot finishes its current task (0 when free); finite, ≥ 0.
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

/// `POST /v1/allocate`: which queued task should the free robot take?
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AllocateBody {
    /// `direct`, a built-in layout (`A`–`E`, `open`, `*-256`) or a registered layout.
    pub layout: String,
    /// Width of the `direct` layout (default 64); only for `direct`.
    #[serde(default)]
    pub width: Option<u32>,
    /// Height of the `direct` layout (default 64); only for `direct`.
    #[serde(default)]
    pub height: Option<u32>,
    /// All robots, the free one included.
    pub robots: Vec<RobotBody>,
    /// The visible queue, oldest first.
    pub queue: Vec<TaskBody>,
    /// Id of the free robot.
    pub free_robot: u64,
    /// `mpdm`, `rbts` or `random`.
    pub policy: String,
    /// Seed of the `random` policy; without it a fresh seed is drawn and returned.
    #[serde(default)]
    pub seed: Option<u64>,
}

/// `POST /v1/allocate/batch`: several free robots, assigned in the given order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct BatchBody {
    /// As in [`AllocateBody`].
    pub layout: String,
    /// As in [`AllocateBody`].
    #[serde(default)]
    pub width: Option<u32>,
    /// As in [`AllocateBody`].
    #[serde(default)]
    pub height: Option<u32>,
    /// All robots, the free ones included.
    pub robots: Vec<RobotBody>,
    /// The visible queue, oldest first; at least as many tasks as free robots.
    pub queue: Vec<TaskBody>,
    /// Ids of the free robots, in the order they are served; no repeats.
    pub free_robots: Vec<u64>,
    /// `mpdm`, `rbts` or `random`.
    pub policy: String,
    /// Seed of the `random` policy (one generator for the whole batch).
    #[serde(default)]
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
    /// Version of the policy implementation (the service's version for the baselines).
    pub version: String,
    /// The seed used by the `random` policy.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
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

/// The version reported for the baseline policies.
pub const POLICY_VERSION: &str = env!("CARGO_PKG_VERSION");

/// A parsed request: everything a policy needs, checked.
pub struct Scene {
    /// The layout and its navigator.
    pub entry: Arc<Entry>,
    /// Robots in request order.
    pub robots: Vec<RobotState>,
    /// Queue in request order.
    pub queue: Vec<Task>,
    /// The policy.
    pub policy: Box<dyn Policy>,
    /// Seed of the random policy (drawn if the request had none).
    pub seed: Option<u64>,
}

/// A seed from the operating system's randomness (through a v4 UUID).
fn fresh_seed() -> u64 {
    let bytes = uuid::Uuid::new_v4().into_bytes();
    u64::from_le_bytes([
        bytes[0], bytes[1], bytes[2], bytes[3], bytes[4], bytes[5], bytes[6], bytes[7],
    ])
}

fn cell(p: Point) -> Cell {
    Cell::new(p.x, p.y)
}

fn check_id(id: u64, what: &str) -> Result<(), ApiError> {
    if id > MAX_ID {
        return Err(ApiError::unprocessable(
            "invalid-id",
            format!("{what} id {id} is larger than 2^53 - 1 = {MAX_ID}"),
        ));
    }
    Ok(())
}

/// The parts of a request common to both endpoints.
pub struct SceneInput<'a> {
    /// Layout name.
    pub layout: &'a str,
    /// `direct` width.
    pub width: Option<u32>,
    /// `direct` height.
    pub height: Option<u32>,
    /// Robots.
    pub robots: &'a [RobotBody],
    /// Queue.
    pub queue: &'a [TaskBody],
    /// Policy name.
    pub policy: &'a str,
    /// Seed.
    pub seed: Option<u64>,
}

impl Scene {
    /// Parses the common part of a request. Cheap checks come first, so a request that is
    /// wrong in several ways gets the same error whatever the database says.
    pub async fn parse(state: &AppState, input: SceneInput<'_>) -> Result<Scene, ApiError> {
        let limits = &state.limits;
        if input.robots.len() > limits.max_robots {
            return Err(ApiError::TooLarge(format!(
                "{} robots, more than the limit of {}",
                input.robots.len(),
                limits.max_robots
            )));
        }
        if input.queue.len() > limits.max_tasks {
            return Err(ApiError::TooLarge(format!(
                "{} queued tasks, more than the limit of {}",
                input.queue.len(),
                limits.max_tasks
            )));
        }
        let policy = baseline(input.policy).ok_or_else(|| {
            ApiError::unprocessable(
                "unknown-policy",
                format!(
                    "unknown policy '{}', expected one of {}",
                    input.policy,
                    BASELINE_NAMES.join(", ")
                ),
            )
        })?;
        if input.queue.is_empty() {
            return Err(ApiError::unprocessable("empty-queue", "the task queue is empty"));
        }
        let mut seen = HashSet::new();
        for r in input.robots {
            if u32::try_from(r.id).is_err() {
                return Err(ApiError::unprocessable(
                    "invalid-id",
                    format!("robot id {} is larger than {}", r.id, u32::MAX),
                ));
            }
            if !seen.insert(r.id) {
                return Err(ApiError::unprocessable(
                    "duplicate-id",
                    format!("robot id {} appears more than once", r.id),
                ));
            }
            if !r.remaining_time.is_finite() || r.remaining_time < 0.0 {
                return Err(ApiError::unprocessable(
                    "invalid-number",
                    format!(
                        "robot {}: remaining_time {} is not a finite number ≥ 0",
                        r.id, r.remaining_time
                    ),
                ));
            }
        }
        seen.clear();
        for t in input.queue {
            check_id(t.id, "task")?;
            if !seen.insert(t.id) {
                return Err(ApiError::unprocessable(
                    "duplicate-id",
                    format!("task id {} appears more than once", t.id),
                ));
            }
        }
        let entry = state.registry.resolve(input.layout, input.width, input.height).await?;
        for r in input.robots {
            entry.check_cell(cell(r.position), &format!("robot {} position", r.id))?;
            if let Some(d) = r.destination {
                entry.check_cell(cell(d), &format!("robot {} destination", r.id))?;
            }
        }
        for t in input.queue {
            entry.check_cell(cell(t.origin), &format!("task {} origin", t.id))?;
            entry.check_cell(cell(t.destination), &format!("task {} destination", t.id))?;
        }
        let robots = input
            .robots
            .iter()
            .map(|r| RobotState {
                // Checked to fit above.
                id: u32::try_from(r.id).unwrap_or(u32::MAX),
                position: cell(r.position),
                remaining_time: r.remaining_time,
                destination: r.destination.map(cell),
            })
            .collect();
        let queue = input
            .queue
            .iter()
            .map(|t| Task { id: t.id, origin: cell(t.origin), destination: cell(t.destination) })
            .collect();
        let seed = (policy.name() == "random").then(|| input.seed.unwrap_or_else(fresh_seed));
        Ok(Scene { entry, robots, queue, policy, seed })
    }

    /// Index of robot `id`, or the "not in the fleet" error.
    pub fn robot_index(&self, id: u64) -> Result<usize, ApiError> {
        self.robots.iter().position(|r| u64::from(r.id) == id).ok_or_else(|| {
            ApiError::unprocessable(
                "unknown-robot",
                format!("free robot {id} is not among the {} robots", self.robots.len()),
            )
        })
    }

    /// Decides for the robot at `free`, removes the chosen task from the queue, marks the
    /// robot busy until it has delivered it, and logs the decision.
    pub fn decide(
        &mut self,
        state: &AppState,
        free: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<Decision, ApiError> {
        let start = Instant::now();
        let oracle = self.entry.oracle();
        let request = AllocationRequest {
            time: 0.0,
            free_robot: free,
            robots: &self.robots,
            queue: &self.queue,
            nav: oracle,
        };
        let choice = self.policy.choose(&request, rng).map_err(|e| {
            ApiError::Internal(format!("policy {} failed: {e}", self.policy.name()))
        })?;
        let robot = self.robots[free];
        let mut distances = Vec::with_capacity(self.queue.len());
        for t in &self.queue {
            // Every cell was checked to lie in the main area, so both are finite.
            let k = oracle.distance(robot.position, t.origin);
            let l = oracle.distance(t.origin, t.destination);
            let (Some(k), Some(l)) = (k, l) else {
                return Err(ApiError::Internal(format!("no path for task {}", t.id)));
            };
            distances.push(Distance { task_id: t.id, k, l });
        }
        let Some(task) = self.queue.get(choice.index).copied() else {
            return Err(ApiError::Internal(format!("policy chose index {}", choice.index)));
        };
        let scores = self
            .queue
            .iter()
            .zip(&choice.scores)
            .map(|(t, &s)| Score { task_id: t.id, score: s.is_finite().then_some(s) })
            .collect();
        let latency_us = u64::try_from(start.elapsed().as_micros()).unwrap_or(u64::MAX);
        let busy = distances[choice.index].k + distances[choice.index].l;
        self.robots[free] = RobotState {
            id: robot.id,
            position: task.destination,
            remaining_time: busy,
            destination: Some(task.destination),
        };
        self.queue.remove(choice.index);
        let decision = Decision {
            decision_id: uuid::Uuid::new_v4().to_string(),
            robot_id: u64::from(robot.id),
            task_id: task.id,
            policy: self.policy.name().to_owned(),
            version: POLICY_VERSION.to_owned(),
            seed: self.seed,
            scores,
            distances,
            latency_us,
        };
        state.log.record(DecisionRow {
            id: decision.decision_id.clone(),
            decided_at_ms: now_ms(),
            layout: self.entry.name.clone(),
            policy: decision.policy.clone(),
            version: decision.version.clone(),
            free_robot: robot.id.into(),
            task_id: i64::try_from(task.id).unwrap_or(i64::MAX),
            candidates: i64::try_from(choice.scores.len()).unwrap_or(i64::MAX),
            latency_us: i64::try_from(latency_us).unwrap_or(i64::MAX),
        });
        Ok(decision)
    }
}

/// One decision for `body`.
pub async fn allocate_one(state: &AppState, body: &AllocateBody) -> Result<Decision, ApiError> {
    let scene = Scene::parse(
        state,
        SceneInput {
            layout: &body.layout,
            width: body.width,
            height: body.height,
            robots: &body.robots,
            queue: &body.queue,
            policy: &body.policy,
            seed: body.seed,
        },
    )
    .await?;
    let free = scene.robot_index(body.free_robot)?;
    let mut decisions = decide_blocking(state, scene, vec![free]).await?;
    decisions.pop().ok_or_else(|| ApiError::Internal("no decision was made".to_owned()))
}

/// Makes the decisions for the robots at `order`, in order, on the blocking pool: a distance
/// field not yet cached costs milliseconds of CPU on a large layout, which must not stall the
/// async workers serving other connections. One generator serves the whole sequence.
async fn decide_blocking(
    state: &AppState,
    mut scene: Scene,
    order: Vec<usize>,
) -> Result<Vec<Decision>, ApiError> {
    // Shed rather than queue: with every permit taken the answer is an immediate 503. The
    // permit moves into the blocking task, so a decision that outlives its timeout still counts
    // until it really ends.
    let permit = Arc::clone(&state.in_flight).try_acquire_owned().map_err(|_| {
        ApiError::Overloaded(format!(
            "{} decisions are already in flight; retry shortly",
            state.limits.max_in_flight
        ))
    })?;
    let timeout = state.limits.decision_timeout;
    let state = state.clone();
    let task = tokio::task::spawn_blocking(move || {
        let _permit = permit;
        let mut rng = ChaCha8Rng::seed_from_u64(scene.seed.unwrap_or(0));
        order.into_iter().map(|free| scene.decide(&state, free, &mut rng)).collect()
    });
    within(timeout, task)
        .await?
        .map_err(|e| ApiError::Internal(format!("the decision task failed: {e}")))?
}

/// `work`'s output, or a 503 timeout problem after `timeout`.
pub(crate) async fn within<T>(
    timeout: std::time::Duration,
    work: impl std::future::Future<Output = T>,
) -> Result<T, ApiError> {
    tokio::time::timeout(timeout, work).await.map_err(|_| {
        ApiError::Timeout(format!("the decision took longer than {} ms", timeout.as_millis()))
    })
}

/// Decisions for every free robot of `body`, in order.
pub async fn allocate_batch(state: &AppState, body: &BatchBody) -> Result<BatchDecision, ApiError> {
    let scene = Scene::parse(
        state,
        SceneInput {
            layout: &body.layout,
            width: body.width,
            height: body.height,
            robots: &body.robots,
            queue: &body.queue,
            policy: &body.policy,
            seed: body.seed,
        },
    )
    .await?;
    if body.free_robots.is_empty() {
        return Err(ApiError::unprocessable("no-free-robot", "free_robots is empty"));
    }
    let mut order = Vec::with_capacity(body.free_robots.len());
    let mut seen = HashSet::new();
    for &id in &body.free_robots {
        if !seen.insert(id) {
            return Err(ApiError::unprocessable(
                "duplicate-id",
                format!("free robot {id} appears more than once in free_robots"),
            ));
        }
        order.push(scene.robot_index(id)?);
    }
    if order.len() > scene.queue.len() {
        return Err(ApiError::unprocessable(
            "not-enough-tasks",
            format!(
                "{} free robots but only {} queued tasks; a task is never assigned twice",
                order.len(),
                scene.queue.len()
            ),
        ));
    }
    let decisions = decide_blocking(state, scene, order).await?;
    Ok(BatchDecision { decisions })
}

/// Allocate one task to the free robot.
#[utoipa::path(
    post, path = "/v1/allocate", tag = "allocation",
    request_body = AllocateBody,
    responses(
        (status = 200, description = "The decision", body = Decision),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body, robots or tasks over the limit", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not application/json", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Unusable request: unknown layout, policy or robot, empty queue, duplicate ids, invalid numbers, off-grid, blocked or unreachable cells", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The layout database is unavailable, too many decisions are in flight (overloaded), or the decision timed out", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn allocate(
    axum::extract::State(state): axum::extract::State<AppState>,
    ApiJson(body): ApiJson<AllocateBody>,
) -> Result<ApiJson<Decision>, ApiError> {
    allocate_one(&state, &body).await.map(ApiJson)
}

/// Allocate tasks to several free robots in order; no task is assigned twice.
#[utoipa::path(
    post, path = "/v1/allocate/batch", tag = "allocation",
    request_body = BatchBody,
    responses(
        (status = 200, description = "One decision per free robot", body = BatchDecision),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body, robots or tasks over the limit", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not application/json", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Unusable request (as for /v1/allocate, and more free robots than tasks or repeated free robots)", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The layout database is unavailable, too many decisions are in flight (overloaded), or the decision timed out", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn batch(
    axum::extract::State(state): axum::extract::State<AppState>,
    ApiJson(body): ApiJson<BatchBody>,
) -> Result<ApiJson<BatchDecision>, ApiError> {
    allocate_batch(&state, &body).await.map(ApiJson)
}
