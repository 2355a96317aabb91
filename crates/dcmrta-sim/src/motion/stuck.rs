//! Arrival and being stuck: when a robot counts as at its goal, and how a robot that makes no
//! progress towards it recovers (the rule is in the [module doc](super)). A stuck robot inside
//! its goal cell counts as arrived.

use dcmrta_layout::Cell;
use dcmrta_nav::DistanceOracle;
use dcmrta_orca::Vector;
use rand::Rng;

use super::mover::Mover;
use super::paths::{Site, centre};
use crate::config::{MotionConfig, SimError};

/// Seconds a recovering robot wanders off its path.
const WANDER_FOR: f64 = 2.0;

/// Whether `m` is at `goal` at `now`: close to its centre, or inside the goal cell and kept
/// from the centre by other robots for as long as counts as stuck.
pub(super) fn arrived(m: &Mover, goal: Cell, now: f64, motion: &MotionConfig) -> bool {
    (centre(goal) - m.pos).norm() <= motion.goal_tolerance
        || (m.is_stuck(now, motion.stuck_after) && m.cell == goal)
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
    if remaining < m.best - 0.5 {
        m.best = remaining;
        m.last_progress = now;
        return Ok(false);
    }
    if !m.is_stuck(now, site.motion.stuck_after) {
        return Ok(false);
    }
    m.follow(site.course(m.cell, goal)?);
    let angle = rng.random::<f64>() * std::f64::consts::TAU;
    m.wander = Vector::new(angle.cos(), angle.sin());
    m.wander_until = now + WANDER_FOR;
    m.last_progress = now;
    Ok(true)
}
