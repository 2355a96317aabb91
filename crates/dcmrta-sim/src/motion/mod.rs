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
//! Radii up to the paper's 0.75 cells ([`MAX_RADIUS`]) are accepted as a sensitivity check.
//! A robot wider than half a cell cannot keep its radius from a shelf beside a cell centre, so
//! its course keeps half a cell from the walls, as the grid path itself does, and ORCA's walls
//! hold the robot off the shelves. It cannot pass a 1-cell gap (A* still routes through them: a
//! robot facing one is stuck and recovers until it gets through or the time cap ends the run),
//! and two such robots cannot pass each other in a 2-cell aisle. Collision counting searches as
//! many cells around a robot as two radii reach.
//!
//! Each step (Δt = 0.25 s): every busy robot's preferred velocity points at its next waypoint
//! at top speed (slowing to stop on its goal); ORCA (or nothing) turns preferred velocities
//! into velocities; positions advance; collisions are counted; robots within the goal
//! tolerance of their pickup start carrying (their TTD is the time since assignment), robots at
//! their drop become free (after standing there for the task's delay, if the run's noise model
//! draws one) and are given a task at once, in id order, by the same dispatcher as the
//! event-driven simulator. Policies see A* distances from the cell each robot is in.
//!
//! A robot whose remaining A* distance has not shrunk by half a cell for `stuck_after` seconds
//! counts as stuck: it re-plans from where it is and wanders off its path in a seeded random
//! direction for 2 s. A run that reaches `max_time` ends with `incomplete = true`.

mod collisions;
mod grid;
mod mover;
mod paths;
mod run;
mod step;
mod stuck;

use dcmrta_alloc::{Policy, Task};
use dcmrta_layout::Layout;
use dcmrta_nav::GridNav;

pub use crate::config::{MAX_RADIUS, MotionConfig, MotionMode};
// The pieces of a continuous run that other drivers of robots reuse (the mock VDA 5050
// vehicles of `dcmrta-agvs`), so that their robots move exactly as the simulator's do.
use crate::config::{SimConfig, SimError};
pub use crate::report::MotionStats;
use crate::report::{Report, report};
use crate::trace::Observer;
use paths::Site;
pub use paths::{centre, segment_clear, smooth};
use run::Run;
pub use step::{follow_course, make_way, orca_simulator};
pub use stuck::{Progress, WANDER_FOR};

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
    let frame_every = observer
        .as_ref()
        .and_then(|o| o.frame_interval())
        .map(|interval| ((interval / motion.time_step).round() as u64).max(1));
    let mut run = Run::new(Site { layout, nav, motion }, policy, tasks, config, frame_every)?;
    run.until_done(&mut observer)?;
    let (totals, stats) = run.finish();
    Ok(report(layout, motion.mode.nav_name(), policy.name(), tasks, config, totals, Some(stats)))
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use dcmrta_alloc::Mpdm;
    use dcmrta_layout::{Cell, CellKind, builtin};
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

    /// Robots of the paper's radius, 0.75 cells, deliver every task on layout A: their courses
    /// keep half a cell from the shelves, as the grid path does, so that they move on from one
    /// waypoint to the next although they cannot keep their own radius from a shelf. They take
    /// a little longer than robots of 0.4 cells (with courses planned for the full radius, 500
    /// tasks took them twelve times the travel delay, in over 8000 recoveries).
    #[test]
    fn robots_of_the_papers_radius_deliver_on_layout_a() {
        let layout = builtin("A").unwrap();
        let tasks = generate_tasks(&layout, TaskMode::Gaussian, 60, 3).unwrap();
        let nav = GridNav::new(Arc::new(layout.clone()), Connectivity::Four);
        let config = SimConfig { robots: 10, queue: 10, seed: 3, ..SimConfig::default() };
        let go = |radius| {
            let mut motion = MotionConfig::new(MotionMode::Orca);
            motion.agent.radius = radius;
            simulate_motion(&layout, &nav, &Mpdm, &tasks, &config, &motion, None).unwrap()
        };
        let (narrow, wide) = (go(0.4), go(MAX_RADIUS));
        let m = wide.motion.as_ref().unwrap();
        assert!(!m.incomplete, "{wide:?}");
        assert_eq!((m.completed, m.radius), (60, 0.75));
        assert!(wide.ttd < 1.5 * narrow.ttd, "TTD {} against {} at 0.4", wide.ttd, narrow.ttd);
        assert_eq!(wide, go(MAX_RADIUS), "deterministic");
    }

    /// A robot of 0.75 cells cannot bring its centre closer than 0.35 cells to the centre of a
    /// corner cell (ORCA holds it 0.75 from both walls). With a goal tolerance of 0.2 it reaches
    /// its corner pickup and its corner drop only by the stuck rule, and the report counts both;
    /// with the default tolerance of 0.5 it reaches both the usual way.
    #[test]
    fn arrivals_by_the_stuck_rule_are_counted() {
        let layout = Layout::new("room", 4, 4, vec![CellKind::Free; 16]).unwrap();
        let tasks = [Task { id: 0, origin: Cell::new(0, 0), destination: Cell::new(3, 0) }];
        let nav = GridNav::new(Arc::new(layout.clone()), Connectivity::Four);
        let config = SimConfig {
            robots: 1,
            queue: 1,
            starts: Some(vec![Cell::new(3, 3)]),
            ..SimConfig::default()
        };
        let go = |goal_tolerance| {
            let mut motion = MotionConfig { goal_tolerance, ..MotionConfig::new(MotionMode::Orca) };
            motion.agent.radius = MAX_RADIUS;
            simulate_motion(&layout, &nav, &Mpdm, &tasks, &config, &motion, None).unwrap()
        };
        let strict = go(0.2);
        let m = strict.motion.as_ref().unwrap();
        assert_eq!((m.completed, m.stuck_arrivals, m.incomplete), (1, 2, false), "{m:?}");
        // Each arrival waited out the 30 s without progress.
        assert!(strict.makespan > 60.0, "{}", strict.makespan);
        let usual = go(0.5);
        let m = usual.motion.as_ref().unwrap();
        assert_eq!((m.completed, m.stuck_arrivals), (1, 0), "{m:?}");
        assert!(usual.makespan < 10.0, "{}", usual.makespan);
    }

    /// The motion configuration's speed clamp reaches the ORCA simulator; runs with it on and
    /// off both deliver everything.
    #[test]
    fn the_speed_clamp_follows_the_motion_config() {
        let layout = builtin("gen:24x24").unwrap();
        let tasks = generate_tasks(&layout, TaskMode::Regions, 40, 3).unwrap();
        let nav = GridNav::new(Arc::new(layout.clone()), Connectivity::Four);
        let config = SimConfig { robots: 8, queue: 10, seed: 3, ..SimConfig::default() };
        for on in [true, false] {
            let motion = MotionConfig { speed_clamp: on, ..MotionConfig::new(MotionMode::Orca) };
            let sim = orca_simulator(&layout, &layout.main_area()[..3], &motion).unwrap();
            assert_eq!(sim.speed_clamp(), on);
            let r = simulate_motion(&layout, &nav, &Mpdm, &tasks, &config, &motion, None).unwrap();
            assert_eq!(r.motion.unwrap().completed, 40, "clamp {on}");
        }
        assert!(MotionConfig::new(MotionMode::Orca).speed_clamp, "on by default");
    }

    /// The continuous modes apply the noise model as a wait at the drop: with `exp:0.3` every
    /// task is still delivered, later, and the same seed gives the same run; `none` draws
    /// nothing, so the robots wander as they would without a model.
    #[test]
    fn noise_models_delay_continuous_runs() {
        let layout = builtin("gen:24x24").unwrap();
        let tasks = generate_tasks(&layout, TaskMode::Regions, 40, 3).unwrap();
        let nav = GridNav::new(Arc::new(layout.clone()), Connectivity::Four);
        let go = |noise: crate::NoiseModel| {
            let config = SimConfig { robots: 8, queue: 10, seed: 3, noise, starts: None };
            let motion = MotionConfig::new(MotionMode::Orca);
            simulate_motion(&layout, &nav, &Mpdm, &tasks, &config, &motion, None).unwrap()
        };
        let none = go(crate::NoiseModel::None);
        let exp = go(crate::NoiseModel::Exponential { factor: 0.3 });
        assert_eq!(none, run(&layout, MotionMode::Orca, 8, &tasks, 3));
        let m = exp.motion.as_ref().unwrap();
        assert!(!m.incomplete && m.completed == 40, "{m:?}");
        assert!(exp.makespan > none.makespan, "{} vs {}", exp.makespan, none.makespan);
        assert_eq!(exp, go(crate::NoiseModel::Exponential { factor: 0.3 }));
    }

    #[test]
    fn bad_motion_parameters_are_rejected() {
        let layout = builtin("direct:8x8").unwrap();
        let tasks = generate_tasks(&layout, TaskMode::Gaussian, 3, 1).unwrap();
        let nav = GridNav::new(Arc::new(layout.clone()), Connectivity::Four);
        let config = SimConfig { robots: 1, ..SimConfig::default() };
        for radius in [0.0, -0.4, 0.76, f64::NAN, f64::INFINITY] {
            let mut motion = MotionConfig::new(MotionMode::Orca);
            motion.agent.radius = radius;
            let err =
                simulate_motion(&layout, &nav, &Mpdm, &tasks, &config, &motion, None).unwrap_err();
            assert_eq!(
                err.to_string(),
                format!(
                    "invalid configuration: robot radius {radius} cells: give more than 0 and at \
                     most 0.75"
                )
            );
        }
        let mut motion = MotionConfig::new(MotionMode::Orca);
        motion.agent.max_speed = 0.0;
        let err =
            simulate_motion(&layout, &nav, &Mpdm, &tasks, &config, &motion, None).unwrap_err();
        assert_eq!(
            err.to_string(),
            "invalid configuration: motion parameters must be finite and positive"
        );
        for radius in [0.45, 0.5, 0.6, MAX_RADIUS] {
            let mut motion = MotionConfig::new(MotionMode::Orca);
            motion.agent.radius = radius;
            let r = simulate_motion(&layout, &nav, &Mpdm, &tasks, &config, &motion, None).unwrap();
            assert_eq!(r.motion.unwrap().completed, 3, "radius {radius}");
        }
    }
}
