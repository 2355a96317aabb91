//! `POST /v1/allocate` and `POST /v1/allocate/batch`: one decision, or several in order.
//!
//! The request body is parsed in two steps: serde turns JSON into the wire types below
//! (shape and types, unknown fields rejected), then [`Scene::parse`] turns those into domain
//! values (`RobotState`, `Task`, a resolved layout, a policy) checking everything a policy
//! relies on. After that the policy runs on trusted input and cannot fail on the request.

use std::collections::HashSet;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use dcmrta_alloc::{AllocationRequest, Policy, PolicyError, RobotState, Task};
use dcmrta_layout::Cell;
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

use dcmrta_api::{
    AllocateBody, BatchBody, BatchDecision, Decision, Distance, MAX_CLOCK_S, MAX_ID,
    MAX_REMAINING_TIME, Point, RobotBody, SceneRef, Score,
};

use super::db::DecisionRow;
use super::db::now_ms;
use super::policies::Resolved;
use super::problem::{ApiError, ApiJson, ProblemKind};
use super::registry::{Entry, Map};
use crate::state::AppState;
use dcmrta_api::{Experiment, Unit};

/// A parsed request: everything a policy needs, checked.
pub struct Scene {
    /// The layout and its navigator.
    pub entry: Arc<Entry>,
    /// Robots in request order.
    pub robots: Vec<RobotState>,
    /// Queue in request order.
    pub queue: Vec<Task>,
    /// The policy, or with an experiment one policy per arm in the experiment's order.
    pub policies: Vec<Resolved>,
    /// The experiment the request is routed by.
    pub experiment: Option<Arc<Experiment>>,
    /// The request's fleet id.
    pub fleet: Option<String>,
    /// The request's clock, seconds.
    pub time_s: Option<f64>,
    /// Seed of the random policy (drawn if the request had none).
    pub seed: Option<u64>,
}

/// What is known of a scene parsed before ([`Scene::parse_known`]): it passed every check on
/// `entry`, and since then only `robots` and `queue` were added or replaced.
pub(crate) struct Known<'a> {
    /// The entry the scene was checked on.
    pub entry: &'a Arc<Entry>,
    /// The robots added or replaced since.
    pub robots: &'a [dcmrta_api::RobotBody],
    /// The tasks added or replaced since.
    pub queue: &'a [dcmrta_api::TaskBody],
}

thread_local! {
    /// The random bits of this thread's decision ids: a ChaCha stream keyed once from the
    /// operating system, instead of a `getrandom` system call per id (which `Uuid::new_v7`
    /// makes, about a microsecond of every decision).
    static ID_BITS: std::cell::RefCell<ChaCha8Rng> = std::cell::RefCell::new({
        let (a, b) = (uuid::Uuid::new_v4().into_bytes(), uuid::Uuid::new_v4().into_bytes());
        let mut key = [0u8; 32];
        key[..16].copy_from_slice(&a);
        key[16..].copy_from_slice(&b);
        ChaCha8Rng::from_seed(key)
    });
}

/// A new decision id at Unix millisecond `ms`: a UUIDv7, so time-ordered, and the log's
/// primary-key index grows at its end instead of taking inserts all over its B-tree. No
/// shared counter: `now_v7`'s sits behind a process-wide mutex, and a worker preempted while
/// holding it stalled the others (p99 doubled under load); millisecond order is all the index
/// needs, and 74 random bits keep ids of the same millisecond apart.
pub(crate) fn decision_id(ms: i64) -> String {
    let mut bits = [0u8; 10];
    ID_BITS.with(|rng| rng.borrow_mut().fill_bytes(&mut bits));
    let ms = u64::try_from(ms).unwrap_or(0);
    uuid::Builder::from_unix_timestamp_millis(ms, &bits).into_uuid().to_string()
}

/// A seed from the operating system's randomness (through a v4 UUID).
pub(crate) fn fresh_seed() -> u64 {
    let bytes = uuid::Uuid::new_v4().into_bytes();
    u64::from_le_bytes([
        bytes[0], bytes[1], bytes[2], bytes[3], bytes[4], bytes[5], bytes[6], bytes[7],
    ])
}

fn cell(p: Point) -> Cell {
    Cell::new(p.x, p.y)
}

/// A robot's remaining time lies in 0 ..= [`MAX_REMAINING_TIME`] seconds.
pub(crate) fn check_remaining_time(r: &RobotBody) -> Result<(), ApiError> {
    if (0.0..=MAX_REMAINING_TIME).contains(&r.remaining_time) {
        return Ok(());
    }
    Err(ApiError::unprocessable(
        ProblemKind::InvalidNumber,
        format!(
            "robot {}: remaining_time {} is not a number in 0 ..= {MAX_REMAINING_TIME} seconds",
            r.id, r.remaining_time
        ),
    ))
}

/// A request's clock lies in 0 ..= [`MAX_CLOCK_S`] seconds.
pub(crate) fn check_clock(time_s: f64) -> Result<(), ApiError> {
    if (0.0..=MAX_CLOCK_S).contains(&time_s) {
        return Ok(());
    }
    Err(ApiError::unprocessable(
        ProblemKind::InvalidNumber,
        format!("time_s {time_s} is not a number in 0 ..= {MAX_CLOCK_S} seconds"),
    ))
}

fn check_id(id: u64, what: &str) -> Result<(), ApiError> {
    if id > MAX_ID {
        return Err(ApiError::unprocessable(
            ProblemKind::InvalidId,
            format!("{what} id {id} is larger than 2^53 - 1 = {MAX_ID}"),
        ));
    }
    Ok(())
}

/// Most robots × tasks (and most [`Policy::cost`] steps) of a request decided on the async
/// worker itself (when every distance field it needs is cached); larger ones go to the
/// blocking pool, where a slow decision
/// cannot hold up other connections and the decision timeout applies.
const INLINE_WORK: usize = 20_000;

impl Scene {
    /// Whether deciding is only cache lookups and a little arithmetic: every arm's policy
    /// costs at most [`INLINE_WORK`] steps ([`Policy::cost`]), at most [`INLINE_WORK`] robots
    /// × tasks, and a direct layout or a grid whose distance fields to every pickup and drop of
    /// the queue are cached.
    fn is_cheap(&self) -> bool {
        if self.robots.len().saturating_mul(self.queue.len()) > INLINE_WORK {
            return false;
        }
        // A learned policy qualifies while its features and network stay small (ten tasks and a
        // hundred robots with H = 32 are about 10 000 steps, some 15 µs); larger ones go to the
        // blocking pool.
        let (robots, tasks) = (self.robots.len(), self.queue.len());
        if self.policies.iter().any(|p| p.policy.cost(robots, tasks) > INLINE_WORK as u64) {
            return false;
        }
        match &self.entry.map {
            Map::Direct { .. } => true,
            Map::Grid(nav) => {
                self.queue.iter().all(|t| nav.is_cached(t.origin) && nav.is_cached(t.destination))
            }
        }
    }

    /// Parses the common part of a request. Cheap checks come first, so a request that is
    /// wrong in several ways gets the same error whatever the database says.
    pub async fn parse(
        state: &AppState,
        input: SceneRef<'_>,
        decisions: usize,
    ) -> Result<Scene, ApiError> {
        Scene::parse_known(state, input, decisions, None).await
    }

    /// [`Scene::parse`] of a scene that was parsed before: with `known`, only the robots and
    /// tasks it names are checked (ids, remaining times and, while the layout resolves to the
    /// same entry, cells), since the rest of `input` passed those checks on that entry. A
    /// layout replaced since has every cell checked again. The limits, the policy or
    /// experiment and the cost are checked as for any request.
    pub(crate) async fn parse_known(
        state: &AppState,
        input: SceneRef<'_>,
        decisions: usize,
        known: Option<Known<'_>>,
    ) -> Result<Scene, ApiError> {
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
        let named = match (input.policy, input.experiment) {
            (Some(p), None) => Some(state.policies.resolve(p).await?),
            (None, Some(_)) => None,
            (Some(_), Some(_)) => {
                return Err(ApiError::unprocessable(
                    ProblemKind::PolicyOrExperiment,
                    "name either a policy or an experiment, not both",
                ));
            }
            (None, None) => {
                return Err(ApiError::unprocessable(
                    ProblemKind::PolicyOrExperiment,
                    "missing field `policy` (or `experiment`)",
                ));
            }
        };
        if input.queue.is_empty() {
            return Err(ApiError::unprocessable(
                ProblemKind::EmptyQueue,
                "the task queue is empty",
            ));
        }
        let (new_robots, new_queue) =
            known.as_ref().map_or((input.robots, input.queue), |k| (k.robots, k.queue));
        let mut seen = HashSet::with_capacity(new_robots.len().max(new_queue.len()));
        for r in new_robots {
            if u32::try_from(r.id).is_err() {
                return Err(ApiError::unprocessable(
                    ProblemKind::InvalidId,
                    format!("robot id {} is larger than {}", r.id, u32::MAX),
                ));
            }
            if !seen.insert(r.id) {
                return Err(ApiError::unprocessable(
                    ProblemKind::DuplicateId,
                    format!("robot id {} appears more than once", r.id),
                ));
            }
            check_remaining_time(r)?;
        }
        if let Some(t) = input.time_s {
            check_clock(t)?;
        }
        seen.clear();
        for t in new_queue {
            check_id(t.id, "task")?;
            if !seen.insert(t.id) {
                return Err(ApiError::unprocessable(
                    ProblemKind::DuplicateId,
                    format!("task id {} appears more than once", t.id),
                ));
            }
        }
        let entry = state.registry.resolve(input.layout, input.width, input.height).await?;
        let (policies, experiment) = match (named, input.experiment) {
            (Some(p), _) => (vec![p], None),
            (None, Some(name)) => {
                let e = state.experiments.get(state.registry.db(), name).await?;
                super::experiments::check_running(&e)?;
                if e.unit == Unit::Fleet && input.fleet.is_none() {
                    return Err(ApiError::unprocessable(
                        ProblemKind::MissingFleet,
                        format!(
                            "experiment '{name}' assigns fleets to arms; the request needs a \
                             `fleet` id"
                        ),
                    ));
                }
                if e.unit == Unit::Switchback && input.time_s.is_none() {
                    return Err(ApiError::unprocessable(
                        ProblemKind::MissingTime,
                        format!(
                            "experiment '{name}' is a switchback: the request needs `time_s`, \
                             the fleet's clock in seconds, to find its window"
                        ),
                    ));
                }
                let mut policies = Vec::with_capacity(e.arms.len());
                for a in &e.arms {
                    policies.push(state.policies.resolve(&a.policy).await?);
                }
                (policies, Some(e))
            }
            (None, None) => unreachable_input()?,
        };
        for p in &policies {
            let cost = p
                .policy
                .cost(input.robots.len(), input.queue.len())
                .saturating_mul(decisions as u64);
            if cost > limits.max_decision_cost {
                return Err(ApiError::unprocessable(
                    ProblemKind::TooExpensive,
                    format!(
                        "{} decision(s) by {} over {} robots and {} tasks would cost about {cost} \
                         steps, more than the limit of {} (--max-decision-cost); send fewer \
                         robots or tasks",
                        decisions,
                        p.policy.name(),
                        input.robots.len(),
                        input.queue.len(),
                        limits.max_decision_cost
                    ),
                ));
            }
        }
        let (cell_robots, cell_queue) = match &known {
            Some(k) if Arc::ptr_eq(k.entry, &entry) => (new_robots, new_queue),
            _ => (input.robots, input.queue),
        };
        for r in cell_robots {
            entry.check_cell(cell(r.position), format_args!("robot {} position", r.id))?;
            if let Some(d) = r.destination {
                entry.check_cell(cell(d), format_args!("robot {} destination", r.id))?;
            }
        }
        for t in cell_queue {
            entry.check_cell(cell(t.origin), format_args!("task {} origin", t.id))?;
            entry.check_cell(cell(t.destination), format_args!("task {} destination", t.id))?;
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
        let seed = policies
            .iter()
            .any(|p| p.policy.draws_randomness())
            .then(|| input.seed.unwrap_or_else(fresh_seed));
        Ok(Scene {
            entry,
            robots,
            queue,
            policies,
            experiment,
            fleet: input.fleet.map(str::to_owned),
            time_s: input.time_s,
            seed,
        })
    }

    /// Index of robot `id`, or the "not in the fleet" error.
    pub fn robot_index(&self, id: u64) -> Result<usize, ApiError> {
        self.robots.iter().position(|r| u64::from(r.id) == id).ok_or_else(|| {
            ApiError::unprocessable(
                ProblemKind::UnknownRobot,
                format!("free robot {id} is not among the {} robots", self.robots.len()),
            )
        })
    }

    /// Decides for the robot at `free`, removes the chosen task from the queue and marks the
    /// robot busy until it has delivered it; returns the decision and its log record (the
    /// caller commits the record before answering).
    pub fn decide(
        &mut self,
        state: &AppState,
        free: usize,
        rng: &mut ChaCha8Rng,
        stop: &dyn Fn() -> bool,
    ) -> Result<(Decision, DecisionRow), ApiError> {
        let start = Instant::now();
        let decided_at_ms = now_ms();
        let decision_id = decision_id(decided_at_ms);
        let robot = self.robots[free];
        // A switchback's `time_s` was checked present at parsing.
        let route = self.experiment.as_ref().map(|e| {
            let fleet = self.fleet.as_deref().unwrap_or_default();
            dcmrta_stats::assign::route(
                e,
                fleet,
                robot.id,
                &decision_id,
                self.time_s.unwrap_or(0.0),
            )
        });
        let arm = route.map(|r| r.arm);
        let resolved = &self.policies[arm.unwrap_or(0)];
        let policy = resolved.policy.as_ref();
        let oracle = self.entry.oracle();
        let request = AllocationRequest {
            time: self.time_s.unwrap_or(0.0),
            free_robot: free,
            robots: &self.robots,
            queue: &self.queue,
            nav: oracle,
            extent: self.entry.extent(),
        };
        let choice = request_choice(policy, &request, rng, stop)?;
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
        // The batch rule the simulator's dispatcher applies too.
        self.robots[free] = robot.assigned(&task, busy);
        self.queue.remove(choice.index);
        let decision = Decision {
            decision_id,
            robot_id: u64::from(robot.id),
            task_id: task.id,
            policy: policy.name().to_owned(),
            version: resolved.version.clone(),
            seed: self.seed.filter(|_| policy.draws_randomness()),
            experiment: self.experiment.as_ref().map(|e| e.name.clone()),
            // The arm as the experiment names it: for `dcmrta/A@2` the policy's own name
            // lacks the version, and reports match decisions to arms by this text.
            arm: arm.and_then(|i| {
                self.experiment.as_ref().and_then(|e| e.arms.get(i)).map(|a| a.policy.clone())
            }),
            scores,
            distances,
            latency_us,
        };
        let row = DecisionRow {
            id: decision.decision_id.clone(),
            decided_at_ms,
            layout: self.entry.name.clone(),
            policy: decision.policy.clone(),
            version: decision.version.clone(),
            free_robot: robot.id.into(),
            task_id: i64::try_from(task.id).unwrap_or(i64::MAX),
            candidates: i64::try_from(choice.scores.len()).unwrap_or(i64::MAX),
            latency_us: i64::try_from(latency_us).unwrap_or(i64::MAX),
            experiment: decision.experiment.clone(),
            arm: decision.arm.clone(),
            fleet: self.fleet.clone(),
            time_s: self.time_s,
            window_index: route.and_then(|r| r.window),
            analysed: route.is_none_or(|r| r.analysed),
        };
        state.metrics.decision(&decision.policy, start.elapsed());
        Ok((decision, row))
    }
}

fn request_choice(
    policy: &dyn Policy,
    request: &AllocationRequest<'_>,
    rng: &mut ChaCha8Rng,
    stop: &dyn Fn() -> bool,
) -> Result<dcmrta_alloc::Choice, ApiError> {
    policy.choose_until(request, rng, stop).map_err(|e| match e {
        PolicyError::Stopped => abandoned(),
        e => ApiError::Internal(format!("policy {} failed: {e}", policy.name())),
    })
}

fn unreachable_input<T>() -> Result<T, ApiError> {
    Err(ApiError::Internal("neither a policy nor an experiment after parsing".to_owned()))
}

/// A permit for one request's work, or the immediate 503 when every permit is taken: the
/// service sheds load rather than queueing it. Taken before the request is parsed, so
/// everything a request costs (building a generated layout, distance fields, the policy)
/// counts against `--max-in-flight`.
pub(crate) fn permit(state: &AppState) -> Result<tokio::sync::OwnedSemaphorePermit, ApiError> {
    Arc::clone(&state.in_flight).try_acquire_owned().map_err(|_| {
        ApiError::Overloaded(format!(
            "{} decisions are already in flight; retry shortly",
            state.limits.max_in_flight
        ))
    })
}

/// One decision for `body`.
pub async fn allocate_one(state: &AppState, body: &AllocateBody) -> Result<Decision, ApiError> {
    let permit = permit(state)?;
    let scene = Scene::parse(state, body.scene(), 1).await?;
    let free = scene.robot_index(body.free_robot)?;
    decide_one(state, permit, scene, free).await.map(|(decision, _)| decision)
}

/// The decision for the robot at `free`, logged, and the scene after it (its task taken, its
/// robot busy).
pub(crate) async fn decide_one(
    state: &AppState,
    permit: tokio::sync::OwnedSemaphorePermit,
    scene: Scene,
    free: usize,
) -> Result<(Decision, Scene), ApiError> {
    let (mut decisions, scene) = decide_blocking(state, permit, scene, vec![free]).await?;
    let decision =
        decisions.pop().ok_or_else(|| ApiError::Internal("no decision was made".to_owned()))?;
    Ok((decision, scene))
}

/// Makes the decisions for the robots at `order`, in order ([`decide_all`]), and logs them
/// before they are answered; the scene after them.
async fn decide_blocking(
    state: &AppState,
    permit: tokio::sync::OwnedSemaphorePermit,
    scene: Scene,
    order: Vec<usize>,
) -> Result<(Vec<Decision>, Scene), ApiError> {
    let (made, scene) = decide_all(state, permit, scene, order).await?;
    let (decisions, rows): (Vec<Decision>, Vec<DecisionRow>) = made.into_iter().unzip();
    // Answered only once logged as the log's mode promises (buffered, or committed).
    state.log.commit(rows).await?;
    Ok((decisions, scene))
}

/// Decisions with their log records, and the scene after them.
type Made = (Vec<(Decision, DecisionRow)>, Scene);

/// The decisions for the robots at `order` with their log records, not yet logged. Cheap ones
/// ([`Scene::is_cheap`]) are made here; the others on the blocking pool: a distance field not
/// yet cached costs milliseconds of CPU on a large layout, which must not stall the async
/// workers serving other connections. One generator serves the whole sequence.
///
/// Past `--decision-timeout-ms` the request is answered 503 and the work is told to stop: it
/// checks between distance fields, between decisions and inside a policy's long steps
/// ([`Policy::choose_until`]), and each decision's cost was bounded by `--max-decision-cost`
/// before it started, so abandoned work ends soon and gives its permit back.
async fn decide_all(
    state: &AppState,
    permit: tokio::sync::OwnedSemaphorePermit,
    mut scene: Scene,
    order: Vec<usize>,
) -> Result<Made, ApiError> {
    if scene.is_cheap() {
        // Every distance is a cache lookup: microseconds, cheaper than the two thread
        // hand-offs of the blocking pool (which dominate a round trip on a small VM).
        let _permit = permit;
        let mut rng = ChaCha8Rng::seed_from_u64(scene.seed.unwrap_or(0));
        let made = order
            .into_iter()
            .map(|free| scene.decide(state, free, &mut rng, &|| false))
            .collect::<Result<_, _>>()?;
        return Ok((made, scene));
    }
    let timeout = state.limits.decision_timeout;
    let cancelled = Arc::new(AtomicBool::new(false));
    let task = {
        let state = state.clone();
        let cancelled = Arc::clone(&cancelled);
        // The blocking work logs under the request's span (its request id) too.
        let span = tracing::Span::current();
        tokio::task::spawn_blocking(move || {
            let _span = span.enter();
            let _permit = permit;
            let stop = || cancelled.load(Ordering::Relaxed);
            let stopped = || stop().then(abandoned);
            if let Map::Grid(nav) = &scene.entry.map {
                for t in &scene.queue {
                    if let Some(e) = stopped() {
                        return Err(e);
                    }
                    nav.field(t.origin);
                    nav.field(t.destination);
                }
            }
            let mut rng = ChaCha8Rng::seed_from_u64(scene.seed.unwrap_or(0));
            let mut decisions = Vec::with_capacity(order.len());
            for free in order {
                if let Some(e) = stopped() {
                    return Err(e);
                }
                decisions.push(scene.decide(&state, free, &mut rng, &stop)?);
            }
            Ok((decisions, scene))
        })
    };
    // Set on every way out of here, a timeout or the client going away (the future dropped).
    let _cancel = CancelOnDrop(cancelled);
    within(timeout, task)
        .await?
        .map_err(|e| ApiError::Internal(format!("the decision task failed: {e}")))?
}

/// What abandoned work returns; nobody reads it (the request was already answered 503).
fn abandoned() -> ApiError {
    ApiError::Timeout("the decision was abandoned".to_owned())
}

/// Tells abandoned work to stop when dropped.
struct CancelOnDrop(Arc<AtomicBool>);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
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
    let permit = permit(state)?;
    let scene = Scene::parse(state, body.scene(), body.free_robots.len().max(1)).await?;
    if body.free_robots.is_empty() {
        return Err(ApiError::unprocessable(ProblemKind::NoFreeRobot, "free_robots is empty"));
    }
    let mut order = Vec::with_capacity(body.free_robots.len());
    let mut seen = HashSet::new();
    for &id in &body.free_robots {
        if !seen.insert(id) {
            return Err(ApiError::unprocessable(
                ProblemKind::DuplicateId,
                format!("free robot {id} appears more than once in free_robots"),
            ));
        }
        order.push(scene.robot_index(id)?);
    }
    if order.len() > scene.queue.len() {
        return Err(ApiError::unprocessable(
            ProblemKind::NotEnoughTasks,
            format!(
                "{} free robots but only {} queued tasks; a task is never assigned twice",
                order.len(),
                scene.queue.len()
            ),
        ));
    }
    let (decisions, _) = decide_blocking(state, permit, scene, order).await?;
    Ok(BatchDecision { decisions })
}

/// The routes of this module: the body limit, and the client token when the server has one.
pub fn router(state: &AppState) -> axum::Router<AppState> {
    let body_limit = axum::extract::DefaultBodyLimit::max(state.limits.max_body_bytes);
    let client = axum::middleware::from_fn_with_state(state.clone(), super::auth::client);
    axum::Router::new()
        .route("/v1/allocate", axum::routing::post(allocate))
        .route("/v1/allocate/batch", axum::routing::post(batch))
        .layer(body_limit)
        .layer(client)
}

/// Allocate one task to the free robot.
#[utoipa::path(
    post, path = "/v1/allocate", operation_id = "allocate", tag = "allocation",
    request_body = AllocateBody,
    security((), ("client_token" = [])),
    responses(
        (status = 200, description = "The decision", body = Decision),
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
    post, path = "/v1/allocate/batch", operation_id = "allocateBatch", tag = "allocation",
    request_body = BatchBody,
    security((), ("client_token" = [])),
    responses(
        (status = 200, description = "One decision per free robot", body = BatchDecision),
    )
)]
pub async fn batch(
    axum::extract::State(state): axum::extract::State<AppState>,
    ApiJson(body): ApiJson<BatchBody>,
) -> Result<ApiJson<BatchDecision>, ApiError> {
    allocate_batch(&state, &body).await.map(ApiJson)
}
