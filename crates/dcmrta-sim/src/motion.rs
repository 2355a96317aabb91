//! Continuous motion: robots follow their A* paths in continuous space, with ORCA collision
//! avoidance (the paper's A*+ORCA, §V-A) or without it (plain path following, to count the
//! collisions ORCA avoids — the paper's Table III).
//!
//! Units are cells and seconds. The paper's parameters are a radius of 1.5 units, a time step
//! of 0.25 s and a top speed of 2 units/s. We take 1 cell = 2 units, so the top speed is
//! 1 cell/s, the speed of the event-driven modes, and travel delays are comparable across the
//! paper's Tables I and II as the paper's own are. At that scale the paper's radius would be
//! 0.75 cells: a robot on a cell centre would overlap a shelf next to it, and two robots could
//! not pass in the layouts' 2-cell aisles. We therefore scale the radius to **0.4 cells** in
//! every continuous mode: a robot on any free cell centre clears the walls by 0.1 cells, and two
//! robots pass side by side in a 2-cell aisle.
//!
//! Each step (Δt = 0.25 s): every busy robot's preferred velocity points at its next waypoint
//! at top speed (slowing to stop on its goal); ORCA (or nothing) turns preferred velocities
//! into velocities; positions advance; collisions are counted; robots within the goal
//! tolerance of their pickup start carrying (their TTD is the time since assignment), robots at
//! their drop become free and are given a task at once, in id order, by the same dispatcher as
//! the event-driven simulator. Policies see A* distances from the cell each robot is in.
//!
//! A robot whose remaining A* distance has not shrunk by half a cell for `stuck_after` seconds
//! counts as stuck: it re-plans from where it is and wanders off its path in a seeded random
//! direction for 2 s. A run that reaches `max_time` ends with `incomplete = true`.

use std::collections::{HashMap, HashSet};

use dcmrta_alloc::{Policy, RobotState, Task};
use dcmrta_layout::{Cell, Layout};
use dcmrta_nav::{DistanceOracle, GridNav};
use dcmrta_orca::{Simulator, Vector};
use rand::Rng;

pub use crate::config::{MotionConfig, MotionMode};
use crate::config::{SimConfig, SimError, prepare};
use crate::dispatch::{Assignment, Dispatcher, initial_states};
pub use crate::report::MotionStats;
use crate::report::{Report, Totals, report};
use crate::rng::{Stream, stream};
use crate::trace::{Frame, Observer, RobotFrame, RobotPhase};
use crate::walls::wall_polygons;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Idle,
    ToPickup,
    ToDrop,
}

/// A robot in continuous space.
struct Mover {
    pos: Vector,
    /// The main-area cell the robot is in (or was last in, if it is brushing a wall).
    cell: Cell,
    phase: Phase,
    task: Option<Task>,
    waypoints: Vec<Vector>,
    next: usize,
    assigned_at: f64,
    entered: f64,
    l: f64,
    /// Best remaining A* distance to the current goal, and when it was reached.
    best: f64,
    last_progress: f64,
    /// Until when, and in which direction, a recovering robot wanders.
    wander_until: f64,
    wander: Vector,
}

fn centre(c: Cell) -> Vector {
    Vector::new(f64::from(c.x) + 0.5, f64::from(c.y) + 0.5)
}

/// Distance from point `p` to the unit square of cell `(x, y)`.
fn square_distance(p: Vector, x: i64, y: i64) -> f64 {
    let dx = (x as f64 - p.x).max(0.0).max(p.x - (x as f64 + 1.0));
    let dy = (y as f64 - p.y).max(0.0).max(p.y - (y as f64 + 1.0));
    (dx * dx + dy * dy).sqrt()
}

/// Distance from `p` to the nearest cell outside the main area within `reach`, or `reach`.
fn wall_clearance(layout: &Layout, p: Vector, reach: f64) -> f64 {
    let mut best = reach;
    let (x0, x1) = ((p.x - reach).floor() as i64, (p.x + reach).floor() as i64);
    let (y0, y1) = ((p.y - reach).floor() as i64, (p.y + reach).floor() as i64);
    for y in y0..=y1 {
        for x in x0..=x1 {
            let solid = x < 0 || y < 0 || !layout.in_main_area(Cell::new(x as u32, y as u32));
            if solid {
                best = best.min(square_distance(p, x, y));
            }
        }
    }
    best
}

/// Whether a disk of radius `r` can slide from `a` to `b` without touching a wall.
fn segment_clear(layout: &Layout, a: Vector, b: Vector, r: f64) -> bool {
    let len = (b - a).norm();
    let samples = (len / 0.2).ceil().max(1.0) as usize;
    (0..=samples).all(|i| wall_clearance(layout, a + (b - a) * (i as f64 / samples as f64), r) >= r)
}

/// Longest shortcut between path waypoints, in cells: bounds the smoothing work and keeps
/// preferred directions fresh.
const MAX_SHORTCUT: usize = 8;

/// The path from `from` to `to` as waypoints (cell centres), shortened where a disk of radius
/// `r` has line of sight. The first waypoint is the one after `from`.
fn waypoints(
    layout: &Layout,
    nav: &GridNav,
    from: Cell,
    to: Cell,
    r: f64,
) -> Result<Vec<Vector>, SimError> {
    let path = nav.path(from, to).ok_or(SimError::Unreachable { from, to })?;
    let mut out = Vec::new();
    let mut anchor = 0;
    while anchor + 1 < path.len() {
        let mut reach = anchor + 1;
        while reach + 1 < path.len()
            && reach + 1 - anchor <= MAX_SHORTCUT
            && segment_clear(layout, centre(path[anchor]), centre(path[reach + 1]), r)
        {
            reach += 1;
        }
        out.push(centre(path[reach]));
        anchor = reach;
    }
    if out.is_empty() {
        out.push(centre(to));
    }
    Ok(out)
}

/// The main-area cell containing `p`, or the nearest neighbouring one, or `fallback`.
fn cell_of(layout: &Layout, p: Vector, fallback: Cell) -> Cell {
    let (x, y) = (p.x.floor() as i64, p.y.floor() as i64);
    let mut best: Option<(f64, Cell)> = None;
    for (dx, dy) in [(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (1, -1), (-1, 1), (1, 1)] {
        let (cx, cy) = (x + dx, y + dy);
        if cx < 0 || cy < 0 {
            continue;
        }
        let c = Cell::new(cx as u32, cy as u32);
        if layout.in_main_area(c) {
            let d = (centre(c) - p).norm();
            if best.is_none_or(|(b, _)| d < b) {
                best = Some((d, c));
            }
            if dx == 0 && dy == 0 {
                return c;
            }
        }
    }
    best.map_or(fallback, |(_, c)| c)
}

/// Runs `tasks` with continuous motion on `layout`, using `nav` (A* on the same layout) for
/// paths and for the distances policies see. `observer`, if given, sees every decision and,
/// if it asks, a frame of the simulated positions every interval (rounded to whole steps).
pub fn simulate_motion(
    layout: &Layout,
    nav: &GridNav,
    policy: &dyn Policy,
    tasks: &[Task],
    config: &SimConfig,
    motion: &MotionConfig,
    mut observer: Option<&mut dyn Observer>,
) -> Result<Report, SimError> {
    motion.check()?;
    let a = motion.agent;
    let starts = prepare(layout, tasks, config)?;
    let dt = motion.time_step;
    let max_time = motion.time_cap(layout, tasks.len(), config.robots);
    let mut orca = match motion.mode {
        MotionMode::Free => None,
        MotionMode::Orca => {
            let mut sim =
                Simulator::new(dt, a).map_err(|e| SimError::Config(format!("ORCA: {e}")))?;
            for polygon in wall_polygons(layout) {
                let vertices: Vec<Vector> =
                    polygon.iter().map(|&(x, y)| Vector::new(x, y)).collect();
                sim.add_obstacle(&vertices)
                    .map_err(|e| SimError::Config(format!("ORCA obstacle: {e}")))?;
            }
            sim.process_obstacles();
            for &s in &starts {
                sim.add_agent(centre(s))
                    .map_err(|e| SimError::Config(format!("ORCA agent: {e}")))?;
            }
            Some(sim)
        }
    };
    let mut states = initial_states(&starts);
    let mut movers: Vec<Mover> = starts
        .iter()
        .map(|&s| Mover {
            pos: centre(s),
            cell: s,
            phase: Phase::Idle,
            task: None,
            waypoints: Vec::new(),
            next: 0,
            assigned_at: 0.0,
            entered: 0.0,
            l: 0.0,
            best: 0.0,
            last_progress: 0.0,
            wander_until: f64::NEG_INFINITY,
            wander: Vector::zeros(),
        })
        .collect();
    let mut dispatcher =
        Dispatcher::new(nav, policy, (layout.width(), layout.height()), tasks, config)?;
    let mut wander_rng = stream(config.seed, Stream::Noise);

    let mut stats = MotionStats::new(motion);
    let mut ttd = 0.0;
    let mut waits = Vec::with_capacity(tasks.len());
    let mut busy_steps = 0u64;
    let mut makespan = 0.0f64;
    let mut overlapping: HashSet<(usize, usize)> = HashSet::new();
    let mut in_wall = vec![false; movers.len()];
    let mut buckets: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    let mut free: Vec<usize> = (0..movers.len()).collect();
    let mut now = 0.0f64;
    let mut step: u64 = 0;
    let frame_every = observer
        .as_ref()
        .and_then(|o| o.frame_interval())
        .map(|interval| ((interval / dt).round() as u64).max(1));
    let mut new_pairs: Vec<(u32, u32)> = Vec::new();

    loop {
        // Hand out tasks to the robots that are free now, lowest id first.
        for &i in &free {
            if dispatcher.is_empty() {
                break;
            }
            refresh_states(&mut states, &movers, nav);
            let Assignment { task, l, entered, k: _ } =
                dispatcher.assign(now, i, &states, &mut observer)?;
            let m = &mut movers[i];
            m.waypoints = waypoints(layout, nav, m.cell, task.origin, a.radius)?;
            m.next = 0;
            m.phase = Phase::ToPickup;
            m.task = Some(task);
            m.assigned_at = now;
            m.entered = entered;
            m.l = l;
            m.best = f64::INFINITY;
            m.last_progress = now;
        }
        free.clear();
        let finished = dispatcher.is_empty() && movers.iter().all(|m| m.phase == Phase::Idle);
        // A frame every `every` steps, and one at the very end so a replay covers the run.
        if let (Some(every), Some(obs)) = (frame_every, observer.as_deref_mut())
            && (step.is_multiple_of(every) || finished || now >= max_time)
        {
            obs.frame(&motion_frame(now, &movers, &dispatcher, std::mem::take(&mut new_pairs)));
        }
        if finished {
            break;
        }
        if now >= max_time {
            stats.incomplete = true;
            break;
        }

        // Preferred velocities.
        let mut prefs = Vec::with_capacity(movers.len());
        for i in 0..movers.len() {
            if movers[i].phase == Phase::Idle {
                prefs.push(yield_velocity(&movers, i, a.radius, a.max_speed));
                continue;
            }
            let m = &mut movers[i];
            let mut v = Vector::zeros();
            {
                busy_steps += 1;
                // Move on once near the waypoint, but only when the way to the next one is
                // clear: turning early must not cut a corner into a shelf.
                while m.next + 1 < m.waypoints.len()
                    && (m.waypoints[m.next] - m.pos).norm() < motion.waypoint_tolerance
                    && segment_clear(layout, m.pos, m.waypoints[m.next + 1], a.radius)
                {
                    m.next += 1;
                }
                let d = m.waypoints[m.next] - m.pos;
                let dist = d.norm();
                let last = m.next + 1 == m.waypoints.len();
                if dist > 1e-9 {
                    let speed = if last { a.max_speed.min(dist / dt) } else { a.max_speed };
                    v = d * (speed / dist);
                }
                if now < m.wander_until {
                    v = (v + m.wander * a.max_speed) * 0.5;
                }
            }
            prefs.push(v);
        }

        // Motion.
        match orca.as_mut() {
            Some(sim) => {
                for (i, v) in prefs.iter().enumerate() {
                    sim.set_pref_velocity(i, *v).expect("agent indices match robots");
                }
                if motion.threads > 1 {
                    sim.step_parallel(motion.threads);
                } else {
                    sim.step();
                }
                for (i, m) in movers.iter_mut().enumerate() {
                    m.pos = sim.position(i);
                }
            }
            None => {
                for (m, v) in movers.iter_mut().zip(&prefs) {
                    m.pos += v * dt;
                }
            }
        }
        step += 1;
        now = step as f64 * dt;
        for m in movers.iter_mut() {
            m.cell = cell_of(layout, m.pos, m.cell);
        }

        let before = overlapping.clone();
        count_collisions(
            layout,
            &movers,
            a.radius,
            &mut buckets,
            &mut overlapping,
            &mut in_wall,
            &mut stats,
        );
        if frame_every.is_some() {
            let mut started: Vec<(u32, u32)> =
                overlapping.difference(&before).map(|&(i, j)| (i as u32, j as u32)).collect();
            started.sort_unstable();
            new_pairs.extend(started);
        }

        // Arrivals, lowest id first.
        for (i, m) in movers.iter_mut().enumerate() {
            let Some(task) = m.task else { continue };
            let goal = match m.phase {
                Phase::ToPickup => task.origin,
                Phase::ToDrop => task.destination,
                Phase::Idle => continue,
            };
            // At the goal: close to its centre, or inside the goal cell and kept from the
            // centre by other robots for as long as counts as stuck.
            let stuck = now - m.last_progress > motion.stuck_after;
            if (centre(goal) - m.pos).norm() <= motion.goal_tolerance || (stuck && m.cell == goal) {
                if m.phase == Phase::ToPickup {
                    ttd += now - m.assigned_at;
                    waits.push(now - m.entered);
                    m.phase = Phase::ToDrop;
                    m.waypoints = waypoints(layout, nav, task.origin, task.destination, a.radius)?;
                    m.next = 0;
                    m.best = f64::INFINITY;
                    m.last_progress = now;
                } else {
                    stats.completed += 1;
                    makespan = now;
                    m.phase = Phase::Idle;
                    m.task = None;
                    free.push(i);
                }
                continue;
            }
            // Progress and recovery.
            let remaining = nav.distance(m.cell, goal).unwrap_or(f64::INFINITY);
            if remaining < m.best - 0.5 {
                m.best = remaining;
                m.last_progress = now;
            } else if stuck {
                stats.stuck_events += 1;
                m.waypoints = waypoints(layout, nav, m.cell, goal, a.radius)?;
                m.next = 0;
                let angle = wander_rng.random::<f64>() * std::f64::consts::TAU;
                m.wander = Vector::new(angle.cos(), angle.sin());
                m.wander_until = now + 2.0;
                m.last_progress = now;
            }
        }
    }
    stats.steps = step;

    // On a complete run the loop ends at the last delivery, so `now` is the makespan; on an
    // incomplete one it is the time cap.
    debug_assert!(stats.incomplete || now == makespan);
    let totals = Totals {
        ttd,
        waits,
        end: now,
        busy: busy_steps as f64 * dt,
        decisions: dispatcher.decisions(),
    };
    Ok(report(layout, motion.mode.nav_name(), policy, tasks, config, totals, Some(stats)))
}

/// An idle robot's preferred velocity: it stands still, but steps out of the way of busy
/// robots that come within three radii, as parked warehouse robots yield. Without this an idle
/// robot left in an aisle at the end of a run can block a busy one for good (ORCA lets an agent
/// whose preferred velocity is zero move only as much as reciprocity forces it to).
fn yield_velocity(movers: &[Mover], i: usize, r: f64, max_speed: f64) -> Vector {
    let reach = 3.0 * r;
    let me = movers[i].pos;
    let mut push = Vector::zeros();
    for (j, other) in movers.iter().enumerate() {
        if j == i || other.phase == Phase::Idle {
            continue;
        }
        let away = me - other.pos;
        let d = away.norm();
        if d < reach && d > 1e-9 {
            push += away * ((reach - d) / (reach * d));
        }
    }
    let n = push.norm();
    if n > 1.0 { push * (0.5 * max_speed / n) } else { push * (0.5 * max_speed) }
}

/// The simulated positions now.
fn motion_frame(
    time: f64,
    movers: &[Mover],
    dispatcher: &Dispatcher<'_>,
    collisions: Vec<(u32, u32)>,
) -> Frame {
    let robots = movers
        .iter()
        .enumerate()
        .map(|(i, m)| {
            let (phase, goal) = match (m.phase, m.task) {
                (Phase::ToPickup, Some(t)) => (RobotPhase::ToPickup, Some(t.origin)),
                (Phase::ToDrop, Some(t)) => (RobotPhase::ToDrop, Some(t.destination)),
                _ => (RobotPhase::Idle, None),
            };
            RobotFrame { id: i as u32, x: m.pos.x, y: m.pos.y, phase, goal }
        })
        .collect();
    Frame { time, robots, queue: dispatcher.queued(), collisions }
}

/// Updates what policies see: each robot's cell, remaining time (A* distance to its goal, plus
/// the task length while driving to the pickup) and destination.
fn refresh_states(states: &mut [RobotState], movers: &[Mover], nav: &GridNav) {
    for (s, m) in states.iter_mut().zip(movers) {
        s.position = m.cell;
        let (remaining, destination) = match (m.phase, m.task) {
            (Phase::ToPickup, Some(t)) => {
                (nav.distance(m.cell, t.origin).unwrap_or(0.0) + m.l, Some(t.destination))
            }
            (Phase::ToDrop, Some(t)) => {
                (nav.distance(m.cell, t.destination).unwrap_or(0.0), Some(t.destination))
            }
            _ => (0.0, None),
        };
        s.remaining_time = remaining;
        s.destination = destination;
    }
}

/// Counts new robot–robot overlaps and wall penetrations deeper than 1% of the radius.
fn count_collisions(
    layout: &Layout,
    movers: &[Mover],
    r: f64,
    buckets: &mut HashMap<(i64, i64), Vec<usize>>,
    overlapping: &mut HashSet<(usize, usize)>,
    in_wall: &mut [bool],
    stats: &mut MotionStats,
) {
    let slack = 0.01 * r;
    for list in buckets.values_mut() {
        list.clear();
    }
    for (i, m) in movers.iter().enumerate() {
        buckets.entry((m.pos.x.floor() as i64, m.pos.y.floor() as i64)).or_default().push(i);
    }
    let mut now_overlapping = HashSet::new();
    for (i, m) in movers.iter().enumerate() {
        let (bx, by) = (m.pos.x.floor() as i64, m.pos.y.floor() as i64);
        for dy in -1..=1 {
            for dx in -1..=1 {
                let Some(list) = buckets.get(&(bx + dx, by + dy)) else { continue };
                for &j in list {
                    if j <= i {
                        continue;
                    }
                    let depth = 2.0 * r - (movers[j].pos - m.pos).norm();
                    if depth > slack {
                        stats.max_overlap = stats.max_overlap.max(depth / r);
                        now_overlapping.insert((i, j));
                    }
                }
            }
        }
    }
    stats.robot_collisions += now_overlapping.difference(overlapping).count() as u64;
    *overlapping = now_overlapping;
    for (m, inside) in movers.iter().zip(in_wall.iter_mut()) {
        let touching = wall_clearance(layout, m.pos, r) < r - slack;
        if touching && !*inside {
            stats.wall_collisions += 1;
        }
        *inside = touching;
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use dcmrta_alloc::Mpdm;
    use dcmrta_layout::{CellKind, builtin};
    use dcmrta_nav::Connectivity;

    use super::*;
    use crate::tasks::{TaskMode, generate_tasks};

    fn run(layout: &Layout, mode: MotionMode, robots: usize, tasks: &[Task], seed: u64) -> Report {
        let nav = GridNav::new(Arc::new(layout.clone()), Connectivity::Four);
        let config = SimConfig { robots, queue: 10, seed, ..SimConfig::default() };
        simulate_motion(layout, &nav, &Mpdm, tasks, &config, &MotionConfig::new(mode), None)
            .unwrap()
    }

    /// The A*+ORCA run of a small layout finishes all tasks; it is deterministic and the
    /// thread count does not change it.
    #[test]
    fn orca_run_completes_and_is_deterministic() {
        let layout = builtin("gen:24x24").unwrap();
        let tasks = generate_tasks(&layout, TaskMode::Regions, 40, 3).unwrap();
        let a = run(&layout, MotionMode::Orca, 8, &tasks, 3);
        let m = a.motion.as_ref().unwrap();
        assert!(!m.incomplete, "{a:?}");
        assert_eq!(m.completed, 40);
        assert_eq!(m.wall_collisions, 0, "ORCA keeps robots off the walls");
        assert!(a.ttd > 0.0 && a.makespan > 0.0);
        assert_eq!(a, run(&layout, MotionMode::Orca, 8, &tasks, 3));

        let nav = GridNav::new(Arc::new(layout.clone()), Connectivity::Four);
        let config = SimConfig { robots: 8, queue: 10, seed: 3, ..SimConfig::default() };
        let motion = MotionConfig { threads: 2, ..MotionConfig::new(MotionMode::Orca) };
        let parallel =
            simulate_motion(&layout, &nav, &Mpdm, &tasks, &config, &motion, None).unwrap();
        assert_eq!(a, parallel);
    }

    /// Two robots at the ends of a 12×3 corridor, each with the other's cell as its pickup
    /// (a one-task queue forces the assignment), so they drive straight at each other.
    fn corridor_swap() -> (Layout, [Task; 2], GridNav, SimConfig) {
        let layout = Layout::new("corridor", 12, 3, vec![CellKind::Free; 36]).unwrap();
        let tasks = [
            Task { id: 0, origin: Cell::new(11, 1), destination: Cell::new(10, 1) },
            Task { id: 1, origin: Cell::new(0, 1), destination: Cell::new(1, 1) },
        ];
        let nav = GridNav::new(Arc::new(layout.clone()), Connectivity::Four);
        let config = SimConfig {
            robots: 2,
            queue: 1,
            starts: Some(vec![Cell::new(0, 1), Cell::new(11, 1)]),
            ..SimConfig::default()
        };
        (layout, tasks, nav, config)
    }

    /// Two robots swapping ends of a corridor: without avoidance they drive through each
    /// other (one collision), with ORCA they pass without overlapping.
    #[test]
    fn head_on_in_a_corridor() {
        let (layout, tasks, nav, config) = corridor_swap();
        let go = |mode| {
            simulate_motion(&layout, &nav, &Mpdm, &tasks, &config, &MotionConfig::new(mode), None)
                .unwrap()
        };
        let free = go(MotionMode::Free);
        let orca = go(MotionMode::Orca);
        assert_eq!(free.motion.as_ref().unwrap().robot_collisions, 1, "{free:?}");
        let m = orca.motion.unwrap();
        assert_eq!(m.robot_collisions, 0, "{m:?}");
        assert_eq!(m.completed, 2);
        assert!(orca.ttd >= free.ttd, "avoiding costs time: {} vs {}", orca.ttd, free.ttd);
    }

    #[test]
    fn motion_frames_record_positions_and_collisions() {
        let (layout, tasks, nav, config) = corridor_swap();
        let mut rec = crate::trace::FrameRecorder::new(0.5);
        let motion = MotionConfig::new(MotionMode::Free);
        let r = simulate_motion(&layout, &nav, &Mpdm, &tasks, &config, &motion, Some(&mut rec))
            .unwrap();
        assert_eq!(rec.frames[0].time, 0.0);
        assert_eq!(rec.frames[1].time, 0.5);
        assert_eq!((rec.frames[0].robots[0].x, rec.frames[0].robots[0].y), (0.5, 1.5));
        // The robots drive at each other at 1 cell/s: after 0.5 s robot 0 is 0.5 cells on.
        assert_eq!(rec.frames[1].robots[0].x, 1.0);
        let hits: Vec<(u32, u32)> = rec.frames.iter().flat_map(|f| f.collisions.clone()).collect();
        assert_eq!(hits, vec![(0, 1)]);
        assert!(rec.frames.last().unwrap().time <= r.makespan + 0.5);
    }

    #[test]
    fn time_cap_ends_incomplete() {
        let layout = builtin("A").unwrap();
        let tasks = generate_tasks(&layout, TaskMode::Gaussian, 30, 1).unwrap();
        let nav = GridNav::new(Arc::new(layout.clone()), Connectivity::Four);
        let config = SimConfig { robots: 2, ..SimConfig::default() };
        let motion = MotionConfig { max_time: Some(20.0), ..MotionConfig::new(MotionMode::Orca) };
        let r = simulate_motion(&layout, &nav, &Mpdm, &tasks, &config, &motion, None).unwrap();
        let m = r.motion.unwrap();
        assert!(m.incomplete);
        assert!(m.completed < 30);
        assert_eq!(r.makespan, 20.0);
    }

    /// Issue 3 regression: with RBTS, 100 robots on layout A and seed 2, an idle robot parked
    /// in the gap between two shelves once kept a busy robot from its drop until the time cap.
    /// Idle robots now step aside, and every task is delivered.
    #[test]
    fn idle_robots_yield_issue_3() {
        let layout = builtin("A").unwrap();
        let tasks = generate_tasks(&layout, TaskMode::Gaussian, 500, 2).unwrap();
        let nav = GridNav::new(Arc::new(layout.clone()), Connectivity::Four);
        let config = SimConfig { robots: 100, queue: 10, seed: 2, ..SimConfig::default() };
        let motion = MotionConfig::new(MotionMode::Orca);
        let r = simulate_motion(&layout, &nav, &dcmrta_alloc::Rbts, &tasks, &config, &motion, None)
            .unwrap();
        let m = r.motion.unwrap();
        assert!(!m.incomplete, "{m:?}");
        assert_eq!(m.completed, 500);
        assert!(r.makespan < 1000.0, "{}", r.makespan);
    }

    #[test]
    fn bad_motion_parameters_are_rejected() {
        let layout = builtin("direct:8x8").unwrap();
        let tasks = generate_tasks(&layout, TaskMode::Gaussian, 3, 1).unwrap();
        let nav = GridNav::new(Arc::new(layout.clone()), Connectivity::Four);
        let config = SimConfig { robots: 1, ..SimConfig::default() };
        for radius in [0.0, 0.6, f64::NAN] {
            let mut motion = MotionConfig::new(MotionMode::Orca);
            motion.agent.radius = radius;
            let err =
                simulate_motion(&layout, &nav, &Mpdm, &tasks, &config, &motion, None).unwrap_err();
            assert!(err.to_string().contains("radius below half a cell"), "{err}");
        }
    }

    #[test]
    fn smoothed_paths_keep_clear_of_walls() {
        let layout = builtin("D").unwrap();
        let nav = GridNav::new(Arc::new(layout.clone()), Connectivity::Four);
        let cells = layout.main_area();
        for (i, &from) in cells.iter().enumerate().step_by(97) {
            let to = cells[(i * 7919) % cells.len()];
            let w = waypoints(&layout, &nav, from, to, 0.4).unwrap();
            let mut prev = centre(from);
            for &p in &w {
                assert!(segment_clear(&layout, prev, p, 0.4), "{from} → {to}: {prev:?} → {p:?}");
                prev = p;
            }
            assert_eq!(prev, centre(to));
        }
    }
}
