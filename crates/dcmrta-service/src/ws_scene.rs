//! The scene a `GET /v1/ws/scene` session keeps between its `update` messages
//! ([`UpdateBody`]): each update brings only what changed since the last decision, so a
//! 100-robot fleet costs a few hundred bytes per decision instead of the whole state.
//!
//! An update is applied to a copy of the session's scene ([`SceneState::apply`]: robots and
//! tasks removed, added or replaced by id, the clock moved on); the result is decided exactly
//! as a `POST /v1/allocate` body with the same robots and queue, and the scene after the
//! decision (its task taken, its robot busy at the drop) becomes the session's. An update
//! answered with an error leaves the session's scene as it was.
//!
//! It is checked as that body would be, but only where it can have changed
//! ([`Scene::parse_known`]): the robots and tasks the update brings are checked (ids,
//! remaining times, cells), the rest of the scene passed the same checks at earlier updates,
//! on the same layout entry. When the layout now resolves to another entry (replaced since),
//! every cell is checked again. Limits, policy or experiment and cost are checked every time.

use std::sync::Arc;

use dcmrta_api::{
    Decision, DeltaRef, Point, ProblemKind, SceneError, SceneRef, SceneState, UpdateBody,
};

use super::allocate::{
    Known, Scene, check_clock, check_remaining_time, decide_one, fresh_seed, permit,
};
use super::problem::ApiError;
use super::registry::Entry;
use crate::state::AppState;

/// A session's scene: what its opening update named, and the fleet and queue as of its last
/// decision.
#[derive(Clone)]
pub struct SessionScene {
    named: Named,
    /// The `random` policy's seed of the first decision; the k-th draws from `seed + k`.
    seed: u64,
    /// Decisions made in this scene.
    decisions: u64,
    state: SceneState,
    /// The layout entry the scene was last checked on (none before its first decision): on
    /// the same entry an update's robots and tasks are all that needs checking.
    checked_on: Option<Arc<Entry>>,
}

/// What the opening update named; later updates keep it.
#[derive(Debug, Clone, PartialEq)]
struct Named {
    layout: String,
    width: Option<u32>,
    height: Option<u32>,
    policy: Option<String>,
    experiment: Option<String>,
    fleet: Option<String>,
}

fn invalid(detail: String) -> ApiError {
    ApiError::InvalidBody(detail)
}

/// Decides the update `body` against the session's `current` scene; the decision and the
/// session's next scene. `current` is not touched.
pub async fn update(
    state: &AppState,
    current: Option<&SessionScene>,
    body: &UpdateBody,
) -> Result<(Decision, SessionScene), ApiError> {
    let permit = permit(state)?;
    let limits = &state.limits;
    if body.robots.len() > limits.max_robots || body.removed_robots.len() > limits.max_robots {
        return Err(ApiError::TooLarge(format!(
            "an update of {} robots and {} removed, more than the limit of {}",
            body.robots.len(),
            body.removed_robots.len(),
            limits.max_robots
        )));
    }
    if body.queue.len() > limits.max_tasks || body.removed_tasks.len() > limits.max_tasks {
        return Err(ApiError::TooLarge(format!(
            "an update of {} tasks and {} removed, more than the limit of {}",
            body.queue.len(),
            body.removed_tasks.len(),
            limits.max_tasks
        )));
    }
    check_clock(body.time_s)?;
    // Checked here as well as by `Scene::parse`: the scene keeps free times, from which a
    // negative remaining time would come back as 0.
    for r in &body.robots {
        check_remaining_time(r)?;
    }
    let mut next = match (&body.layout, current) {
        (Some(layout), _) => open(layout, body)?,
        (None, None) => {
            return Err(ApiError::unprocessable(
                ProblemKind::NoScene,
                "this session has no scene yet: its first update names the `layout` and a \
                 `policy` (or `experiment`) and carries every robot and the whole queue",
            ));
        }
        (None, Some(current)) => advance(current, body)?,
    };
    let robots = next.state.robots();
    // What the scene held before this update passed every check on `checked_on`.
    let known = next.checked_on.as_ref().map(|entry| Known {
        entry,
        robots: &body.robots,
        queue: &body.queue,
    });
    let scene = Scene::parse_known(state, next.scene_ref(&robots), 1, known).await?;
    let free = scene.robot_index(body.free_robot)?;
    let (decision, scene) = decide_one(state, permit, scene, free).await?;
    // The decision changed its robot and took its task; nothing else.
    let busy = &scene.robots[free];
    let drop = Point { x: busy.position.x, y: busy.position.y };
    next.state.decided(free, decision.task_id, drop, busy.remaining_time);
    next.decisions += 1;
    next.checked_on = Some(Arc::clone(&scene.entry));
    Ok((decision, next))
}

impl SessionScene {
    fn scene_ref<'a>(&'a self, robots: &'a [dcmrta_api::RobotBody]) -> SceneRef<'a> {
        let n = &self.named;
        SceneRef {
            layout: &n.layout,
            width: n.width,
            height: n.height,
            robots,
            queue: self.state.queue(),
            policy: n.policy.as_deref(),
            experiment: n.experiment.as_deref(),
            fleet: n.fleet.as_deref(),
            time_s: Some(self.state.time_s()),
            seed: Some(self.seed.wrapping_add(self.decisions)),
        }
    }
}

/// The scene an update with `layout` opens: its robots and queue are the whole scene.
fn open(layout: &str, body: &UpdateBody) -> Result<SessionScene, ApiError> {
    if !body.removed_robots.is_empty() || !body.removed_tasks.is_empty() {
        return Err(invalid(
            "an update that opens a scene (with `layout`) removes nothing: it carries every \
             robot and the whole queue"
                .to_owned(),
        ));
    }
    Ok(SessionScene {
        named: Named {
            layout: layout.to_owned(),
            width: body.width,
            height: body.height,
            policy: body.policy.clone(),
            experiment: body.experiment.clone(),
            fleet: body.fleet.clone(),
        },
        seed: body.seed.unwrap_or_else(fresh_seed),
        decisions: 0,
        state: SceneState::open(body.time_s, &body.robots, &body.queue),
        checked_on: None,
    })
}

/// `current` moved on to the update's clock, with its removals, additions and replacements.
fn advance(current: &SessionScene, body: &UpdateBody) -> Result<SessionScene, ApiError> {
    let opening = [
        ("width", body.width.is_some()),
        ("height", body.height.is_some()),
        ("policy", body.policy.is_some()),
        ("experiment", body.experiment.is_some()),
        ("fleet", body.fleet.is_some()),
        ("seed", body.seed.is_some()),
    ];
    if let Some((name, _)) = opening.iter().find(|(_, present)| *present) {
        return Err(invalid(format!(
            "`{name}` belongs to the update that opens a scene, with `layout` (which replaces \
             the session's scene)"
        )));
    }
    let delta = DeltaRef {
        robots: &body.robots,
        queue: &body.queue,
        removed_robots: &body.removed_robots,
        removed_tasks: &body.removed_tasks,
    };
    let state = current.state.apply(body.time_s, delta).map_err(|e| match e {
        SceneError::ClockBack { time_s, scene_s } => ApiError::unprocessable(
            ProblemKind::InvalidNumber,
            format!(
                "time_s {time_s} is earlier than the scene's clock, {scene_s} s: the clock never \
                 goes back"
            ),
        ),
        SceneError::UnknownRobot(id) => ApiError::unprocessable(
            ProblemKind::UnknownRobot,
            format!("removed robot {id} is not in the scene"),
        ),
        SceneError::UnknownTask(id) => ApiError::unprocessable(
            ProblemKind::UnknownTask,
            format!("removed task {id} is not in the scene's queue"),
        ),
        SceneError::DuplicateRobot(id) => ApiError::unprocessable(
            ProblemKind::DuplicateId,
            format!("robot id {id} appears more than once in the update"),
        ),
        SceneError::DuplicateTask(id) => ApiError::unprocessable(
            ProblemKind::DuplicateId,
            format!("task id {id} appears more than once in the update"),
        ),
    })?;
    Ok(SessionScene {
        named: current.named.clone(),
        seed: current.seed,
        decisions: current.decisions,
        state,
        checked_on: current.checked_on.clone(),
    })
}
