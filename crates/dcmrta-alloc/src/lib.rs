//! Task allocation: which queued task the free robot takes next.
//!
//! Every policy — the baselines here, the learned policy and the service later — implements
//! the one synchronous [`Policy`] trait. A policy sees an [`AllocationRequest`]: the time, all
//! robots ([`RobotState`]), the visible queue ([`Task`]), which robot is free, and the
//! navigation metric ([`DistanceOracle`]) in use. It answers with a [`Choice`]: the index of the
//! chosen task in the queue and a score per task (higher is preferred).
//!
//! Policies hold no per-run state (`&self`), so one instance can serve many simulations or
//! requests at once; randomness comes from the caller's generator, which keeps runs seeded.

mod assignment;
mod baselines;
mod lookahead;

use dcmrta_layout::Cell;
use dcmrta_nav::DistanceOracle;
use rand::RngCore;
use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use baselines::{Mpdm, RandomPolicy, Rbts};
pub use lookahead::Lookahead;

/// A pickup-and-delivery task: drive to `origin`, pick up, drive to `destination`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Task {
    /// Identifier, unique within a run or request.
    pub id: u64,
    /// Pickup cell.
    pub origin: Cell,
    /// Drop cell.
    pub destination: Cell,
}

/// What a policy knows about one robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RobotState {
    /// Robot identifier.
    pub id: u32,
    /// Where the robot is. In the event-driven simulator a busy robot is reported at the cell
    /// where it will become free (the drop cell of its current task), since it is not tracked
    /// along its path between decisions.
    pub position: Cell,
    /// Seconds until the robot finishes its current task (0 for the free robot).
    pub remaining_time: f64,
    /// The drop cell of its current task, if it has one.
    pub destination: Option<Cell>,
}

impl RobotState {
    /// The assignment rule shared by the simulator's dispatcher and the service's batch
    /// endpoint: a robot that took `task` is busy for `busy` seconds and then free at the
    /// task's drop cell.
    pub fn assigned(self, task: &Task, busy: f64) -> RobotState {
        RobotState {
            id: self.id,
            position: task.destination,
            remaining_time: busy,
            destination: Some(task.destination),
        }
    }
}

/// One "robot free" decision to make.
pub struct AllocationRequest<'a> {
    /// Simulation (or wall) time of the event, in seconds.
    pub time: f64,
    /// Index into `robots` of the free robot.
    pub free_robot: usize,
    /// All robots, the free one included.
    pub robots: &'a [RobotState],
    /// The visible task queue, oldest first.
    pub queue: &'a [Task],
    /// The navigation metric in use.
    pub nav: &'a dyn DistanceOracle,
    /// Width and height of the grid in cells (for the direct metric, of its bounding grid).
    /// Learned policies normalise positions and distances by it; the baselines ignore it.
    pub extent: (u32, u32),
}

impl AllocationRequest<'_> {
    /// The free robot's state, or an error if `free_robot` is out of range.
    pub fn free(&self) -> Result<&RobotState, PolicyError> {
        self.robots.get(self.free_robot).ok_or(PolicyError::FreeRobotOutOfRange {
            index: self.free_robot,
            robots: self.robots.len(),
        })
    }

    /// `k` for every queued task: the travel distance from the free robot to the task's
    /// origin (`None` where unreachable), in queue order.
    pub fn pickup_distances(&self) -> Result<Vec<Option<f64>>, PolicyError> {
        let from = self.free()?.position;
        Ok(self.queue.iter().map(|t| self.nav.distance(from, t.origin)).collect())
    }
}

/// A policy's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Choice {
    /// Index of the chosen task in the request's queue.
    pub index: usize,
    /// One score per queued task, higher is preferred; `f64::NEG_INFINITY` for a task the
    /// policy would never choose (its pickup is unreachable). Learned policies put
    /// probabilities here.
    pub scores: Vec<f64>,
}

/// Why a policy could not choose.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PolicyError {
    /// The queue is empty.
    #[error("the task queue is empty")]
    EmptyQueue,
    /// `free_robot` does not index into `robots`.
    #[error("free robot index {index} is out of range for {robots} robots")]
    FreeRobotOutOfRange {
        /// The index given.
        index: usize,
        /// Number of robots.
        robots: usize,
    },
    /// No queued task's pickup can be reached from the free robot.
    #[error("no queued task can be reached from the free robot at {from}")]
    NoReachableTask {
        /// The free robot's position.
        from: Cell,
    },
    /// A policy-specific failure (for example model inference).
    #[error("policy failed: {0}")]
    Failed(String),
    /// The caller asked the decision to stop ([`Policy::choose_until`]).
    #[error("the decision was stopped before it finished")]
    Stopped,
}

/// A task-allocation policy.
pub trait Policy: Send + Sync {
    /// Short name (`mpdm`, `rbts`, `random`, ...).
    fn name(&self) -> &str;

    /// Chooses a task for the free robot. `rng` is the caller's seeded generator; deterministic
    /// policies ignore it.
    fn choose(
        &self,
        request: &AllocationRequest<'_>,
        rng: &mut dyn RngCore,
    ) -> Result<Choice, PolicyError>;

    /// [`Policy::choose`], giving up with [`PolicyError::Stopped`] as soon as `stop()` says
    /// so: a policy whose decision can be long checks it between its steps, so a caller that
    /// no longer wants the answer (a timed-out request) gets its CPU back. The default never
    /// checks, which suits policies that are quick.
    fn choose_until(
        &self,
        request: &AllocationRequest<'_>,
        rng: &mut dyn RngCore,
        stop: &dyn Fn() -> bool,
    ) -> Result<Choice, PolicyError> {
        let _ = stop;
        self.choose(request, rng)
    }

    /// An upper estimate of the work of one decision over `robots` robots and `tasks` queued
    /// tasks, in elementary steps (a distance lookup, one cell update of a matching; a learned
    /// network's vectorised multiply-adds count several to a step, as many as take no longer
    /// than a lookup), distance fields not counted. A service bounds a request's cost with it
    /// before any work starts. The default, `robots + tasks` lookups, fits the myopic
    /// baselines.
    fn cost(&self, robots: usize, tasks: usize) -> u64 {
        (robots as u64).saturating_add(tasks as u64)
    }

    /// Whether the choice depends on the caller's generator (so a caller that wants the
    /// decision reproducible must fix and report its seed); `false` for deterministic policies.
    fn draws_randomness(&self) -> bool {
        false
    }
}

/// The index of the largest finite score; ties go to the lowest index (the oldest task).
pub fn argmax(scores: &[f64]) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (i, &s) in scores.iter().enumerate() {
        if s.is_finite() && best.is_none_or(|b| s > scores[b]) {
            best = Some(i);
        }
    }
    best
}

/// Looks up a non-learned policy by name: `random`, `mpdm`, `rbts` or `lookahead`.
pub fn baseline(name: &str) -> Option<Box<dyn Policy>> {
    match name {
        "random" => Some(Box::new(RandomPolicy)),
        "mpdm" => Some(Box::new(Mpdm)),
        "rbts" => Some(Box::new(Rbts)),
        "lookahead" => Some(Box::new(Lookahead::default())),
        _ => None,
    }
}

/// Names accepted by [`baseline`].
pub const BASELINE_NAMES: &[&str] = &["random", "mpdm", "rbts", "lookahead"];

#[cfg(test)]
mod tests {
    use dcmrta_layout::Cell;

    use crate::{RobotState, Task};

    /// A robot that takes a task keeps its id, is reported at the drop cell with the drop as
    /// its destination, and is busy for the given time.
    #[test]
    fn assigned_robot_is_busy_until_the_drop() {
        let robot =
            RobotState { id: 7, position: Cell::new(1, 2), remaining_time: 0.0, destination: None };
        let task = Task { id: 3, origin: Cell::new(4, 2), destination: Cell::new(9, 5) };
        let after = robot.assigned(&task, 12.5);
        assert_eq!(
            after,
            RobotState {
                id: 7,
                position: Cell::new(9, 5),
                remaining_time: 12.5,
                destination: Some(Cell::new(9, 5)),
            }
        );
    }
}
