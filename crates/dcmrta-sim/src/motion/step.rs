//! One step of motion: every robot's preferred velocity (busy robots steer along their
//! course, idle ones make way), turned into velocities by ORCA or taken as they are, and
//! positions advanced.

use dcmrta_layout::{Cell, Layout};
use dcmrta_orca::{Governor, Simulator, Vector, Way};

use super::grid::CellGrid;
use super::mover::{Mover, Phase};
use super::paths::{Site, centre, course_clearance, segment_clear};
use crate::config::{MotionConfig, MotionMode, SimError, StepClock};
use crate::walls::wall_polygons;

/// The thread pool of the ORCA velocity phase, and the governor that chooses each step
/// between it and the calling thread when the run has a clock to time steps with.
pub(super) struct OrcaPool {
    pool: rayon::ThreadPool,
    governor: Option<(Governor, StepClock)>,
}

impl OrcaPool {
    /// The clock's reading at the start of a step, if the pool is governed.
    pub fn start(&self) -> Option<f64> {
        self.governor.as_ref().map(|(_, StepClock(clock))| clock())
    }

    /// Tells the governor that the step begun at `start` has ended. The whole motion step is
    /// timed, not only its ORCA phase, so that whatever the pool costs the rest of the step
    /// (its threads competing for the cores after the phase) counts against it.
    pub fn record(&mut self, start: f64) {
        if let Some((governor, StepClock(clock))) = self.governor.as_mut() {
            governor.record(clock() - start);
        }
    }

    /// The way to run the next step.
    fn way(&self) -> Way {
        self.governor.as_ref().map_or(Way::Pool, |(g, _)| g.next())
    }
}

/// The pool for `orca`'s velocity phase, built once per run: `None` (the calling thread) in
/// free mode, for one thread, or for a crowd too small to share out (see
/// [`Simulator::threads_for`]).
pub(super) fn orca_pool(
    motion: &MotionConfig,
    orca: Option<&Simulator>,
) -> Result<Option<OrcaPool>, SimError> {
    // A crowd too small to share out builds no pool.
    if orca.is_none_or(|sim| sim.threads_for(motion.threads) <= 1) {
        return Ok(None);
    }
    let pool =
        rayon::ThreadPoolBuilder::new().num_threads(motion.threads).build().map_err(|e| {
            SimError::Config(format!("ORCA: cannot start {} threads: {e}", motion.threads))
        })?;
    Ok(Some(OrcaPool {
        pool,
        governor: motion.clock.map(|clock| (Governor::starting_on(Way::Caller), clock)),
    }))
}

/// The ORCA simulator for a run in ORCA mode, with the layout's walls as obstacles and one
/// agent per robot at its start; `None` in free mode.
pub(super) fn orca_for(
    layout: &Layout,
    starts: &[Cell],
    motion: &MotionConfig,
) -> Result<Option<Simulator>, SimError> {
    match motion.mode {
        MotionMode::Free => Ok(None),
        MotionMode::Orca => orca_simulator(layout, starts, motion).map(Some),
    }
}

/// An ORCA simulator of `motion`'s time step, agent parameters and speed clamp with `layout`'s
/// walls (see [`wall_polygons`]) as obstacles and one agent at the centre of each of `starts`,
/// by index: the world of a continuous run, for callers that drive the agents themselves.
pub fn orca_simulator(
    layout: &Layout,
    starts: &[Cell],
    motion: &MotionConfig,
) -> Result<Simulator, SimError> {
    let mut sim = Simulator::new(motion.time_step, motion.agent)
        .map_err(|e| SimError::Config(format!("ORCA: {e}")))?;
    sim.set_speed_clamp(motion.speed_clamp);
    for polygon in wall_polygons(layout) {
        let vertices: Vec<Vector> = polygon.iter().map(|&(x, y)| Vector::new(x, y)).collect();
        sim.add_obstacle(&vertices).map_err(|e| SimError::Config(format!("ORCA obstacle: {e}")))?;
    }
    sim.process_obstacles();
    for &s in starts {
        sim.add_agent(centre(s)).map_err(|e| SimError::Config(format!("ORCA agent: {e}")))?;
    }
    Ok(sim)
}

/// Every robot's preferred velocity at `now`, by robot index; `grid` holds the robots where
/// they are.
pub(super) fn preferred_velocities(
    movers: &mut [Mover],
    grid: &CellGrid,
    site: Site<'_>,
    now: f64,
) -> Vec<Vector> {
    let a = site.motion.agent;
    let mut prefs = Vec::with_capacity(movers.len());
    let mut near = Vec::new();
    for i in 0..movers.len() {
        let v = if movers[i].phase == Phase::Idle {
            yield_velocity(movers, grid, i, a.radius, a.max_speed, &mut near)
        } else {
            steer(&mut movers[i], site, now)
        };
        prefs.push(v);
    }
    prefs
}

/// A busy robot's preferred velocity: at top speed towards its next waypoint, slowing to stop
/// on the last one, and mixed with its wander direction while it recovers from being stuck.
fn steer(m: &mut Mover, Site { layout, motion, .. }: Site<'_>, now: f64) -> Vector {
    let a = motion.agent;
    let v = follow_course(layout, motion, m.pos, &m.waypoints, &mut m.next);
    m.progress.steer(v, now, a.max_speed)
}

/// The preferred velocity of a robot at `pos` following `waypoints` on `layout`, `next` the
/// index of the waypoint it heads for (moved on here): at top speed towards it, slowing to stop
/// on the last one so that it arrives within a step. It moves on to the following waypoint
/// once within `motion.waypoint_tolerance`, but only when the way there is clear (by the
/// clearance the course was planned for, at most half a cell): turning early must not cut a
/// corner into a shelf. No waypoints: standing still.
pub fn follow_course(
    layout: &Layout,
    motion: &MotionConfig,
    pos: Vector,
    waypoints: &[Vector],
    next: &mut usize,
) -> Vector {
    let a = motion.agent;
    if waypoints.is_empty() {
        return Vector::zeros();
    }
    while *next + 1 < waypoints.len()
        && (waypoints[*next] - pos).norm() < motion.waypoint_tolerance
        && segment_clear(layout, pos, waypoints[*next + 1], course_clearance(a.radius))
    {
        *next += 1;
    }
    let d = waypoints[*next] - pos;
    let dist = d.norm();
    let last = *next + 1 == waypoints.len();
    let mut v = Vector::zeros();
    if dist > 1e-9 {
        let speed = if last { a.max_speed.min(dist / motion.time_step) } else { a.max_speed };
        v = d * (speed / dist);
    }
    v
}

/// An idle robot's preferred velocity: it stands still, but steps out of the way of busy
/// robots that come within three radii, as parked warehouse robots yield. Without this an idle
/// robot left in an aisle at the end of a run can block a busy one for good (ORCA lets an agent
/// whose preferred velocity is zero move only as much as reciprocity forces it to).
fn yield_velocity(
    movers: &[Mover],
    grid: &CellGrid,
    i: usize,
    r: f64,
    max_speed: f64,
    near: &mut Vec<usize>,
) -> Vector {
    let me = movers[i].pos;
    // The busy robots in the cells that three radii reach, in index order: `make_way` adds
    // their pushes in the order a scan of every robot would, so the sum is the same to the bit.
    near.clear();
    near.extend(grid.near(me, 3.0 * r).filter(|&j| j != i && movers[j].phase != Phase::Idle));
    near.sort_unstable();
    make_way(me, near.iter().map(|&j| movers[j].pos), r, max_speed)
}

/// The preferred velocity of an idle robot of radius `r` at `me` among busy robots at `busy`:
/// zero, or away from those within three radii, harder the closer they are, at most half of
/// `max_speed`.
pub fn make_way(
    me: Vector,
    busy: impl IntoIterator<Item = Vector>,
    r: f64,
    max_speed: f64,
) -> Vector {
    let reach = 3.0 * r;
    let mut push = Vector::zeros();
    for other in busy {
        let away = me - other;
        let d = away.norm();
        if d < reach && d > 1e-9 {
            push += away * ((reach - d) / (reach * d));
        }
    }
    let n = push.norm();
    if n > 1.0 { push * (0.5 * max_speed / n) } else { push * (0.5 * max_speed) }
}

/// Moves every robot one step at the velocity ORCA makes of its preferred one (`orca`, on
/// `pool` if there is one, as its governor says), or at its preferred velocity (free mode).
pub(super) fn advance(
    movers: &mut [Mover],
    orca: Option<&mut Simulator>,
    pool: Option<&OrcaPool>,
    prefs: &[Vector],
    motion: &MotionConfig,
) {
    match orca {
        Some(sim) => {
            for (i, v) in prefs.iter().enumerate() {
                sim.set_pref_velocity(i, *v).expect("agent indices match robots");
            }
            match pool.map(|p| (p.way(), &p.pool)) {
                Some((Way::Pool, pool)) => sim.step_in(pool),
                Some((Way::Caller, _)) | None => sim.step(),
            }
            for (i, m) in movers.iter_mut().enumerate() {
                m.pos = sim.position(i);
            }
        }
        None => {
            for (m, v) in movers.iter_mut().zip(prefs) {
                m.pos += v * motion.time_step;
            }
        }
    }
}
