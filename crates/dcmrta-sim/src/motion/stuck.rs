//! Arrival and being stuck: when a robot counts as at its goal, and how a robot that makes no
//! progress towards it recovers (the rule is in the [module doc](super)). A stuck robot inside
//! its goal cell counts as arrived.
//!
//! [`Progress`] is public so that other drivers of robots (the mock VDA 5050 vehicles of
//! `dcmrta-agvs`, whose course is fixed by their order and cannot be re-planned) count being
//! stuck and wander exactly as the simulator's robots do.

use dcmrta_layout::Cell;
use dcmrta_nav::DistanceOracle;
use dcmrta_orca::Vector;
use rand::Rng;

use super::mover::Mover;
use super::paths::{Site, centre};
use crate::config::{MotionConfig, SimError};

/// Seconds a recovering robot wanders off its path.
pub const WANDER_FOR: f64 = 2.0;

/// How far a robot has got towards its goal and since when it has not got closer; and, once
/// it was stuck, the direction it wanders in and until when.
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    /// Best remaining distance to the current goal, in cells.
    best: f64,
    /// When `best` was last shrunk by half a cell (or the goal was set).
    last_progress: f64,
    /// Until when a recovering robot wanders.
    wander_until: f64,
    /// The direction it wanders in (a unit vector).
    wander: Vector,
}

impl Default for Progress {
    fn default() -> Self {
        Self::new()
    }
}

impl Progress {
    /// No goal yet and no wandering.
    pub fn new() -> Self {
        Self {
            best: 0.0,
            last_progress: 0.0,
            wander_until: f64::NEG_INFINITY,
            wander: Vector::zeros(),
        }
    }

    /// Counts progress afresh from `now`, towards a new goal.
    pub fn restart(&mut self, now: f64) {
        self.best = f64::INFINITY;
        self.last_progress = now;
    }

    /// Whether the robot has gone longer than `stuck_after` seconds without progress.
    pub fn is_stuck(&self, now: f64, stuck_after: f64) -> bool {
        now - self.last_progress > stuck_after
    }

    /// Notes that `remaining` cells are left to the goal at `now`; returns whether the robot
    /// is stuck: the distance has not shrunk by half a cell for longer than `stuck_after`.
    pub fn note(&mut self, remaining: f64, now: f64, stuck_after: f64) -> bool {
        if remaining < self.best - 0.5 {
            self.best = remaining;
            self.last_progress = now;
            return false;
        }
        self.is_stuck(now, stuck_after)
    }

    /// Starts wandering at `now`, for [`WANDER_FOR`] seconds, in a direction drawn from `rng`;
    /// the wait for progress starts again from `now`, so that the robot is not stuck at once.
    pub fn wander(&mut self, now: f64, rng: &mut impl Rng) {
        let angle = rng.random::<f64>() * std::f64::consts::TAU;
        self.wander = Vector::new(angle.cos(), angle.sin());
        self.wander_until = now + WANDER_FOR;
        self.last_progress = now;
    }

    /// The preferred velocity `v` of a robot of top speed `max_speed` at `now`: mixed half and
    /// half with its wander direction while it wanders, as it is otherwise.
    pub fn steer(&self, v: Vector, now: f64, max_speed: f64) -> Vector {
        if now < self.wander_until { (v + self.wander * max_speed) * 0.5 } else { v }
    }
}

/// Whether, and by which rule, a robot is at its goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Arrival {
    /// Not yet.
    No,
    /// Its centre is within the goal tolerance of the goal cell's centre.
    Close,
    /// It is inside the goal cell, kept from the centre for as long as counts as stuck.
    StuckInCell,
}

/// Whether `m` is at `goal` at `now`: close to its centre, or inside the goal cell and kept
/// from the centre by other robots for as long as counts as stuck.
pub(super) fn arrived(m: &Mover, goal: Cell, now: f64, motion: &MotionConfig) -> Arrival {
    if (centre(goal) - m.pos).norm() <= motion.goal_tolerance {
        Arrival::Close
    } else if m.progress.is_stuck(now, motion.stuck_after) && m.cell == goal {
        Arrival::StuckInCell
    } else {
        Arrival::No
    }
}

/// Notes the progress of `m` towards `goal`, which it has not reached; if it is stuck, it
/// re-plans from its cell and starts wandering in a direction drawn from `rng`. Returns
/// whether it was stuck.
pub(super) fn track_progress(
    m: &mut Mover,
    goal: Cell,
    now: f64,
    site: Site<'_>,
    rng: &mut impl Rng,
) -> Result<bool, SimError> {
    let remaining = site.nav.distance(m.cell, goal).unwrap_or(f64::INFINITY);
    if !m.progress.note(remaining, now, site.motion.stuck_after) {
        return Ok(false);
    }
    m.follow(site.course(m.cell, goal)?);
    m.progress.wander(now, rng);
    Ok(true)
}
