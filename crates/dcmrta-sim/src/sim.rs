//! The event-driven lifelong simulator for the direct and A* navigation modes (paper §IV).
//!
//! `M` robots start on distinct seeded cells of the layout's main area, all free at time 0. The
//! visible queue holds the first `N` tasks of the stream and is refilled from it as tasks are
//! taken. Repeatedly, the free robot is the one that becomes free earliest (ties: lowest robot
//! index); the policy picks a queued task for it; its travel delay (TTD) is the navigation
//! distance to the pickup (robots move one cell per second, as in the paper's Table I); it is
//! then busy for `TTD + l` seconds, `l` being the task length (pickup to drop), plus the delay
//! the run's [`NoiseModel`](crate::NoiseModel) draws, and becomes free again at the drop. The
//! run ends when every task of the stream has been completed.
//!
//! **What policies know.** A warehouse system knows a busy robot's plan, not its future: every
//! request tells each robot's *planned* remaining time, `TTD + l` from its decision minus the
//! time elapsed since, clipped at 0, the same for every policy. The delay is drawn when the
//! task is handed out but only moves the robot's free event; it reaches a policy only as the
//! time at which that robot asks for its next task.
//!
//! Robots are not tracked along their paths between decisions: a busy robot is reported to
//! policies at its drop cell, with its remaining time. Task length is computed as the distance
//! from the drop to the pickup, which equals pickup-to-drop on the undirected grid and lets grid
//! metrics answer every query from fields rooted at pickups.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use dcmrta_alloc::{Mpdm, Policy, RobotState, Task};
use dcmrta_layout::{Cell, Layout};
use dcmrta_nav::DistanceOracle;
use rand::Rng;

use crate::NoiseModel;
use crate::config::prepare;
pub use crate::config::{SimConfig, SimError, start_cells};
use crate::dispatch::{Assignment, Dispatcher, initial_states};
pub use crate::report::{DecisionRecord, QueuedTaskRecord, Report};
use crate::report::{Totals, report};
use crate::rng::{Stream, StreamRng, stream};
use crate::rollout::{Future, Rollout};
use crate::trace::{Frame, Observer, Polyline, RobotFrame, RobotPhase};

/// A robot becoming free: ordered so that `BinaryHeap` pops the earliest time, then the lowest
/// robot index.
#[derive(Debug, Clone, Copy, PartialEq)]
struct FreeEvent {
    time: f64,
    robot: usize,
}

impl Eq for FreeEvent {}

impl Ord for FreeEvent {
    fn cmp(&self, other: &Self) -> Ordering {
        other.time.total_cmp(&self.time).then_with(|| other.robot.cmp(&self.robot))
    }
}

impl PartialOrd for FreeEvent {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// Runs `tasks` through the simulator and reports. `observer`, if given, sees every decision
/// and, if it asks for them, frames with each robot placed along its path (see [`crate::trace`]).
pub fn simulate(
    layout: &Layout,
    nav: &dyn DistanceOracle,
    policy: &dyn Policy,
    tasks: &[Task],
    config: &SimConfig,
    observer: Option<&mut dyn Observer>,
) -> Result<Report, SimError> {
    let state = Events::new(layout, nav, policy, tasks, config, Drawn::new(config), Told::Planned)?;
    run_events(layout, nav, Rollouts::None, tasks, config, state, observer)
}

/// Runs `tasks` with the rollout reference's decisions (see [`crate::rollout`]): the same run
/// as [`simulate`] in every other respect.
pub fn simulate_rollout(
    layout: &Layout,
    nav: &dyn DistanceOracle,
    oracle: &Rollout,
    tasks: &[Task],
    config: &SimConfig,
    observer: Option<&mut dyn Observer>,
) -> Result<Report, SimError> {
    // The rollouts' policy; the run's own decisions are the oracle's.
    let state = Events::new(layout, nav, &Mpdm, tasks, config, Drawn::new(config), Told::Planned)?;
    run_events(layout, nav, Rollouts::Decide(oracle), tasks, config, state, observer)
}

/// What the event loop tells policies a busy robot's remaining time is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Told {
    /// The plan's prediction: the decision's `k + l` minus the time elapsed since, clipped at 0.
    Planned,
    /// The realised time, delay included: information no warehouse has, kept only so that the
    /// tests can show they detect a loop that leaks it.
    #[cfg(test)]
    Realised,
}

/// How much longer than planned each task takes: drawn once per decision, in decision order,
/// from the task's planned time `k + l`. A clone draws the same future.
trait Delays: Clone {
    /// The delay of the next task handed out, planned to take `planned` seconds.
    fn draw(&mut self, planned: f64) -> f64;
}

/// The run's noise model, drawn from the run's noise stream.
#[derive(Clone)]
struct Drawn {
    model: NoiseModel,
    rng: StreamRng,
}

impl Drawn {
    fn new(config: &SimConfig) -> Self {
        Drawn { model: config.noise, rng: stream(config.seed, Stream::Noise) }
    }
}

impl Delays for Drawn {
    fn draw(&mut self, planned: f64) -> f64 {
        self.model.delay(planned, &mut self.rng)
    }
}

/// An event-driven run between two decisions: everything the rest of the run depends on, the
/// future delays included, so that a clone runs on exactly as the run itself would.
#[derive(Clone)]
struct Events<'a, D> {
    robots: Vec<RobotState>,
    /// When each robot becomes free, and when its plan said it would: only the plan is told.
    free_at: Vec<f64>,
    planned_at: Vec<f64>,
    events: BinaryHeap<FreeEvent>,
    dispatcher: Dispatcher<'a>,
    delays: D,
    told: Told,
}

/// One decision carried out.
struct Step {
    /// Where the robot was when it was given the task.
    pub from: Cell,
    /// The task and its travel delay `k`.
    pub assignment: Assignment,
    /// How long the task takes, delay included.
    pub duration: f64,
}

impl<'a, D: Delays> Events<'a, D> {
    /// Every robot free at its start at time 0, the queue holding the stream's first tasks.
    fn new(
        layout: &Layout,
        nav: &'a dyn DistanceOracle,
        policy: &'a dyn Policy,
        tasks: &'a [Task],
        config: &SimConfig,
        delays: D,
        told: Told,
    ) -> Result<Self, SimError> {
        let starts = prepare(layout, tasks, config)?;
        let robots = initial_states(&starts);
        let n = robots.len();
        Ok(Events {
            robots,
            free_at: vec![0.0; n],
            planned_at: vec![0.0; n],
            events: (0..n).map(|robot| FreeEvent { time: 0.0, robot }).collect(),
            dispatcher: Dispatcher::new(
                nav,
                policy,
                (layout.width(), layout.height()),
                tasks,
                config,
            )?,
            delays,
            told,
        })
    }

    /// The next robot to become free and when, every robot's remaining time set as of then;
    /// `None` once every task has been handed out.
    fn next_free(&mut self) -> Option<(f64, usize)> {
        if self.dispatcher.is_empty() {
            return None;
        }
        let FreeEvent { time: now, robot } = self.events.pop()?;
        let ends = match self.told {
            Told::Planned => &self.planned_at,
            #[cfg(test)]
            Told::Realised => &self.free_at,
        };
        for (r, &end) in self.robots.iter_mut().zip(ends) {
            r.remaining_time = (end - now).max(0.0);
        }
        self.robots[robot].destination = None;
        Some((now, robot))
    }

    /// Gives `robot`, free at `now` ([`Events::next_free`]), the task at `index` of the queue,
    /// or the policy's choice without an index, and draws its delay.
    fn assign(
        &mut self,
        now: f64,
        robot: usize,
        index: Option<usize>,
        observer: &mut Option<&mut dyn Observer>,
    ) -> Result<Step, SimError> {
        let from = self.robots[robot].position;
        let assignment = match index {
            None => self.dispatcher.assign(now, robot, &self.robots, observer)?,
            Some(i) => self.dispatcher.assign_index(now, robot, &self.robots, i, observer)?,
        };
        let planned = assignment.k + assignment.l;
        let duration = planned + self.delays.draw(planned);
        let done = now + duration;
        self.free_at[robot] = done;
        self.planned_at[robot] = now + planned;
        self.robots[robot] = self.robots[robot].assigned(&assignment.task, planned);
        self.events.push(FreeEvent { time: done, robot });
        Ok(Step { from, assignment, duration })
    }
}

/// The queue index of the least of `totals` (ties: the oldest task); `None` when the robot
/// reaches no queued pickup, so that the run's policy reports it as it would.
fn best_total(totals: &[Option<f64>]) -> Option<usize> {
    let mut best: Option<(f64, usize)> = None;
    for (index, &total) in totals.iter().enumerate() {
        if let Some(total) = total
            && best.is_none_or(|(b, _)| total < b)
        {
            best = Some((total, index));
        }
    }
    best.map(|(_, index)| index)
}

/// What a rollout reference computes for `state`'s free robot `robot` at `now`: for each
/// queued task (oldest first), the travel delay of its rollouts ([`true_totals`] or
/// [`sampled_totals`]), or `None` for a task whose pickup the robot does not reach. `seen` is
/// every task that has entered the queue so far; `draws` the run's rollout stream.
fn rollout_totals<D: Delays>(
    state: &Events<'_, D>,
    now: f64,
    robot: usize,
    rollout: &Rollout,
    seen: &[Task],
    draws: &mut StreamRng,
) -> Result<Vec<Option<f64>>, SimError> {
    match rollout.future() {
        Future::True => true_totals(state, now, robot, rollout.horizon()),
        Future::Sampled { samples } => {
            sampled_totals(state, now, robot, rollout.horizon(), samples, seen, draws)
        }
    }
}

/// The travel delay of `copy` given the task at `index` of its queue for `robot` at `now`
/// and rolled on by MPDM for `horizon` decisions in all; `None` when the robot does not reach
/// that pickup.
fn rolled<D: Delays>(
    mut copy: Events<'_, D>,
    now: f64,
    robot: usize,
    index: usize,
    horizon: usize,
) -> Result<Option<f64>, SimError> {
    copy.dispatcher = copy.dispatcher.with_policy(&Mpdm);
    let mut total = match copy.assign(now, robot, Some(index), &mut None) {
        Ok(step) => step.assignment.k,
        Err(SimError::Unreachable { .. }) => return Ok(None),
        Err(e) => return Err(e),
    };
    for _ in 1..horizon {
        let Some((t, r)) = copy.next_free() else { break };
        total += copy.assign(t, r, None, &mut None)?.assignment.k;
    }
    Ok(Some(total))
}

/// `oracle-rollout`: each task's rollout is a copy of the run itself, the true future tasks
/// and delays included.
fn true_totals<D: Delays>(
    state: &Events<'_, D>,
    now: f64,
    robot: usize,
    horizon: usize,
) -> Result<Vec<Option<f64>>, SimError> {
    (0..state.dispatcher.queue_len())
        .map(|index| rolled(state.clone(), now, robot, index, horizon))
        .collect()
}

/// The planned execution: no task takes longer than its plan.
#[derive(Clone)]
struct AsPlanned;

impl Delays for AsPlanned {
    fn draw(&mut self, _planned: f64) -> f64 {
        0.0
    }
}

/// `sampled-rollout`: for each of `samples` futures — `horizon` tasks drawn uniformly from
/// `seen`, the tasks that have entered the queue so far — every queued task is rolled out on a
/// copy that knows only the plan: each busy robot free at its planned time (or now, if that has
/// passed while it is still busy), every task taking exactly its planned time. Each task's
/// total is the mean over the futures; all tasks are rolled on the same futures.
fn sampled_totals<D: Delays>(
    state: &Events<'_, D>,
    now: f64,
    robot: usize,
    horizon: usize,
    samples: usize,
    seen: &[Task],
    draws: &mut StreamRng,
) -> Result<Vec<Option<f64>>, SimError> {
    let mut totals = vec![Some(0.0); state.dispatcher.queue_len()];
    let events: BinaryHeap<FreeEvent> = state
        .events
        .iter()
        .map(|e| FreeEvent { time: state.planned_at[e.robot].max(now), robot: e.robot })
        .collect();
    let planned: Vec<f64> = state.planned_at.iter().map(|&t| t.max(now)).collect();
    let mut future = Vec::with_capacity(horizon);
    for _ in 0..samples {
        future.clear();
        if !seen.is_empty() {
            future.extend((0..horizon).map(|_| seen[draws.random_range(0..seen.len())]));
        }
        for (index, total) in totals.iter_mut().enumerate() {
            let Some(sum) = *total else { continue };
            let copy = Events {
                robots: state.robots.clone(),
                free_at: planned.clone(),
                planned_at: planned.clone(),
                events: events.clone(),
                dispatcher: state.dispatcher.clone().with_stream(&future),
                delays: AsPlanned,
                told: state.told,
            };
            *total = rolled(copy, now, robot, index, horizon)?.map(|t| sum + t);
        }
    }
    Ok(totals.into_iter().map(|t| t.map(|sum| sum / samples as f64)).collect())
}

/// Runs `tasks` with `policy` deciding, as [`simulate`] does, and before each of its decisions
/// hands `expert` what the rollout reference `oracle` computes there ([`rollout_totals`]: for
/// each queued task, oldest first, the travel delay of its rollouts, or `None` when
/// unreachable). The policy never sees them: they are labels for training a policy to imitate
/// the reference on the states it visits itself.
pub fn simulate_with_rollouts(
    layout: &Layout,
    nav: &dyn DistanceOracle,
    policy: &dyn Policy,
    oracle: &Rollout,
    tasks: &[Task],
    config: &SimConfig,
    expert: &mut dyn FnMut(&[Option<f64>]),
) -> Result<Report, SimError> {
    let state = Events::new(layout, nav, policy, tasks, config, Drawn::new(config), Told::Planned)?;
    run_events(layout, nav, Rollouts::Tell(oracle, expert), tasks, config, state, None)
}

/// What the event loop does with the clairvoyant reference's rollouts.
enum Rollouts<'o, 'e> {
    /// Nothing: the state's policy decides.
    None,
    /// The reference decides.
    Decide(&'o Rollout),
    /// The state's policy decides; the rollouts' totals are handed to the closure first.
    Tell(&'o Rollout, &'e mut dyn FnMut(&[Option<f64>])),
}

/// The event loop of [`simulate`] and [`simulate_rollout`] from `state` to the last task: the
/// state's policy decides, or the clairvoyant reference does ([`Rollouts`]).
fn run_events<D: Delays>(
    layout: &Layout,
    nav: &dyn DistanceOracle,
    mut rollouts: Rollouts<'_, '_>,
    tasks: &[Task],
    config: &SimConfig,
    mut state: Events<'_, D>,
    mut observer: Option<&mut dyn Observer>,
) -> Result<Report, SimError> {
    let mut ttd = 0.0;
    let mut busy = 0.0f64;
    let mut makespan = 0.0f64;
    let mut waits = Vec::with_capacity(tasks.len());
    let mut frames = observer
        .as_ref()
        .and_then(|o| o.frame_interval())
        .map(|every| EventFrames::new(every, state.robots.len()));
    // The sampled futures of `sampled-rollout`, drawn in decision order.
    let mut draws = stream(config.seed, Stream::Rollout);
    while let Some((now, robot)) = state.next_free() {
        if let (Some(f), Some(obs)) = (frames.as_mut(), observer.as_deref_mut()) {
            f.up_to(now, &state.robots, &state.dispatcher, obs);
        }
        // What a rollout reference may sample from: the tasks that have entered the queue.
        let seen = &tasks[..tasks.len() - state.dispatcher.stream_left()];
        let index = match &mut rollouts {
            Rollouts::None => None,
            Rollouts::Decide(rollout) => {
                best_total(&rollout_totals(&state, now, robot, rollout, seen, &mut draws)?)
            }
            Rollouts::Tell(rollout, expert) => {
                expert(&rollout_totals(&state, now, robot, rollout, seen, &mut draws)?);
                None
            }
        };
        let Step { from, assignment, duration } = state.assign(now, robot, index, &mut observer)?;
        let Assignment { task, entered, k, .. } = assignment;
        ttd += k;
        busy += duration;
        waits.push(now + k - entered);
        let done = now + duration;
        makespan = makespan.max(done);
        if let Some(f) = frames.as_mut() {
            f.plans[robot] = Some(Plan::new(nav, from, task, now, k, done));
        }
    }
    if let (Some(f), Some(obs)) = (frames, observer) {
        f.finish(makespan, &state.robots, &state.dispatcher, obs);
    }
    let name = match rollouts {
        Rollouts::Decide(oracle) => oracle.to_string(),
        Rollouts::None | Rollouts::Tell(..) => state.dispatcher.policy_name().to_owned(),
    };
    Ok(report(
        layout,
        nav.metric_name(),
        &name,
        tasks,
        config,
        Totals { ttd, waits, end: makespan, busy, decisions: state.dispatcher.decisions() },
        None,
    ))
}

/// An event-driven robot's current task, for placing it along its path in frames.
#[derive(Clone)]
struct Plan {
    start: f64,
    k: f64,
    done: f64,
    task: Task,
    to_pickup: Polyline,
    to_drop: Polyline,
}

impl Plan {
    /// The plan of a robot at `from` that took `task` at `start`, reaches the pickup `k`
    /// seconds later and is done at `done`, along the paths of `nav` (straight lines where it
    /// has none).
    fn new(
        nav: &dyn DistanceOracle,
        from: Cell,
        task: Task,
        start: f64,
        k: f64,
        done: f64,
    ) -> Self {
        let line =
            |a: Cell, b: Cell| Polyline::through(&nav.path(a, b).unwrap_or_else(|| vec![a, b]));
        Plan {
            start,
            k,
            done,
            task,
            to_pickup: line(from, task.origin),
            to_drop: line(task.origin, task.destination),
        }
    }
}

/// The frames of an event-driven run: one every `every` seconds, each taken before the
/// decisions of its time, and one at the very end.
struct EventFrames {
    /// Seconds between frames.
    every: f64,
    /// Time of the next frame.
    next: f64,
    /// Every robot's latest plan, by index.
    plans: Vec<Option<Plan>>,
}

impl EventFrames {
    /// The first frame at time 0, for `robots` robots without plans.
    fn new(every: f64, robots: usize) -> Self {
        Self { every, next: 0.0, plans: vec![None; robots] }
    }

    /// Hands `obs` the frames due up to `now`, the decisions of `now` not yet made, and
    /// returns the time of the last of them (`None` if none was due).
    fn up_to(
        &mut self,
        now: f64,
        robots: &[RobotState],
        dispatcher: &Dispatcher<'_>,
        obs: &mut dyn Observer,
    ) -> Option<f64> {
        let mut last = None;
        while self.next <= now {
            obs.frame(&event_frame(self.next, robots, &self.plans, dispatcher));
            last = Some(self.next);
            self.next += self.every;
        }
        last
    }

    /// Hands `obs` the frames due up to `end`, the end of the run, and one at `end` itself
    /// unless it was due, so that a replay covers the whole run.
    fn finish(
        mut self,
        end: f64,
        robots: &[RobotState],
        dispatcher: &Dispatcher<'_>,
        obs: &mut dyn Observer,
    ) {
        if self.up_to(end, robots, dispatcher, obs).is_none_or(|last| last < end) {
            obs.frame(&event_frame(end, robots, &self.plans, dispatcher));
        }
    }
}

/// Where every robot is at `time` if it drives its paths at one cell per second.
fn event_frame(
    time: f64,
    robots: &[RobotState],
    plans: &[Option<Plan>],
    dispatcher: &Dispatcher<'_>,
) -> Frame {
    let robots = robots
        .iter()
        .zip(plans)
        .map(|(r, plan)| {
            let (x, y) = r.position.centre();
            let idle = RobotFrame { id: r.id, x, y, phase: RobotPhase::Idle, goal: None };
            let Some(p) = plan else { return idle };
            // Frames are taken before the decisions of their time, so `time ≥ p.start`.
            let ((x, y), phase, goal) = if time < p.start + p.k {
                (p.to_pickup.at(time - p.start), RobotPhase::ToPickup, Some(p.task.origin))
            } else if time < p.done {
                (p.to_drop.at(time - p.start - p.k), RobotPhase::ToDrop, Some(p.task.destination))
            } else {
                (p.task.destination.centre(), RobotPhase::Idle, None)
            };
            RobotFrame { id: r.id, x, y, phase, goal }
        })
        .collect();
    Frame { time, robots, queue: dispatcher.queued(), collisions: Vec::new() }
}

#[cfg(test)]
mod tests {
    use std::collections::HashSet;

    use dcmrta_alloc::{Mpdm, Rbts, baseline};
    use dcmrta_layout::CellKind;
    use dcmrta_nav::Direct;
    use proptest::prelude::*;

    use super::*;
    use crate::NoiseModel;
    use crate::tasks::{TaskMode, generate_tasks};

    fn open(w: u32, h: u32) -> Layout {
        Layout::new("open", w, h, vec![CellKind::Free; (w * h) as usize]).unwrap()
    }

    fn task(id: u64, o: (u32, u32), d: (u32, u32)) -> Task {
        Task { id, origin: Cell::new(o.0, o.1), destination: Cell::new(d.0, d.1) }
    }

    /// One robot at (0, 0) on a 10×1 corridor, a 2-task queue and three tasks.
    fn single_robot_corridor() -> (Layout, [Task; 3], SimConfig) {
        let tasks = [task(0, (4, 0), (6, 0)), task(1, (2, 0), (1, 0)), task(2, (9, 0), (8, 0))];
        let config = SimConfig {
            robots: 1,
            queue: 2,
            starts: Some(vec![Cell::new(0, 0)]),
            ..SimConfig::default()
        };
        (open(10, 1), tasks, config)
    }

    /// One robot at (0,0) on a corridor, queue 2, MPDM, direct metric.
    /// t=0: queue T0 (o 4, d 6), T1 (o 2, d 1): k = 4, 2 → T1; TTD 2, l 1, free at 3 at x=1.
    /// T2 (o 9, d 8) enters the queue at t=0 as T1 leaves it.
    /// Queue T0, T2: k = 3, 8 → T0; TTD 3, l 2, free at 8 at x=6.
    /// Queue T2: k = 3; TTD 3, l 1, free at 12 at x=8. Total TTD 8, makespan 12.
    /// Waits: T1 entered 0, picked at 2; T0 entered 0, picked at 6; T2 entered 0, picked at 11.
    #[test]
    fn hand_computed_single_robot() {
        let (layout, tasks, config) = single_robot_corridor();
        let mut chosen = Vec::new();
        let mut obs = |d: &DecisionRecord| chosen.push((d.time, d.chosen, d.ttd));
        let r = simulate(&layout, &Direct, &Mpdm, &tasks, &config, Some(&mut obs)).unwrap();
        assert_eq!(chosen, vec![(0.0, 1, 2.0), (3.0, 0, 3.0), (8.0, 2, 3.0)]);
        assert_eq!((r.ttd, r.makespan, r.decisions), (8.0, 12.0, 3));
        assert!((r.mean_wait - (2.0 + 6.0 + 11.0) / 3.0).abs() < 1e-12);
        assert_eq!(r.p95_wait, 11.0);
        assert_eq!(r.utilisation, 1.0);
    }

    /// Frames place the robot along its path at one cell per second.
    #[test]
    fn event_frames_follow_paths() {
        let (layout, tasks, config) = single_robot_corridor();
        let mut rec = crate::trace::FrameRecorder::new(1.0);
        simulate(&layout, &Direct, &Mpdm, &tasks, &config, Some(&mut rec)).unwrap();
        let xs: Vec<(f64, RobotPhase)> =
            rec.frames.iter().map(|f| (f.robots[0].x, f.robots[0].phase)).collect();
        use RobotPhase::*;
        // T1: 0.5 → 2.5 (t 0..2), carry to 1.5 (t 2..3); T0: → 4.5 (t 3..6), carry to 6.5 (6..8);
        // T2: → 9.5 (8..11), carry to 8.5 (11..12); done at 12. A frame at a decision's time
        // is taken just before the decision, so the robot is idle at t = 0, 3 and 8.
        let expected = [
            (0.5, Idle),
            (1.5, ToPickup),
            (2.5, ToDrop),
            (1.5, Idle),
            (2.5, ToPickup),
            (3.5, ToPickup),
            (4.5, ToDrop),
            (5.5, ToDrop),
            (6.5, Idle),
            (7.5, ToPickup),
            (8.5, ToPickup),
            (9.5, ToDrop),
            (8.5, Idle),
        ];
        assert_eq!(xs, expected, "frames at t = 0, 1, ..., 12 (the makespan)");
        assert_eq!(rec.frames[0].queue.len(), 2);
        assert_eq!(rec.frames.last().unwrap().queue.len(), 0);
    }

    /// Two robots: the free robot is the one free earliest, ties by index.
    #[test]
    fn free_robot_order() {
        let layout = open(10, 1);
        let tasks = [task(0, (1, 0), (2, 0)), task(1, (9, 0), (8, 0)), task(2, (5, 0), (5, 0))];
        let config = SimConfig {
            robots: 2,
            queue: 1,
            starts: Some(vec![Cell::new(0, 0), Cell::new(9, 0)]),
            ..SimConfig::default()
        };
        let mut seen = Vec::new();
        let mut obs = |d: &DecisionRecord| seen.push((d.time, d.robot, d.chosen));
        simulate(&layout, &Direct, &Mpdm, &tasks, &config, Some(&mut obs)).unwrap();
        // R0 takes T0 at t=0 (k 1, l 1, free at 2); R1 takes T1 at t=0 (k 0, l 1, free at 1);
        // R1 is free first and takes T2.
        assert_eq!(seen, vec![(0.0, 0, 0), (0.0, 1, 1), (1.0, 1, 2)]);
    }

    #[test]
    fn config_errors_are_typed() {
        let layout = open(3, 1);
        let tasks = [task(0, (0, 0), (1, 0))];
        let run = |c: SimConfig, t: &[Task]| {
            simulate(&layout, &Direct, &Mpdm, t, &c, None).unwrap_err().to_string()
        };
        assert_eq!(
            run(SimConfig { robots: 4, ..SimConfig::default() }, &tasks),
            "invalid configuration: cannot place 4 robots on the 3 reachable free cells of layout 'open'"
        );
        assert_eq!(
            run(SimConfig { robots: 0, ..SimConfig::default() }, &tasks),
            "invalid configuration: at least one robot is needed"
        );
        assert_eq!(
            run(SimConfig { robots: 1, queue: 0, ..SimConfig::default() }, &tasks),
            "invalid configuration: the queue must hold at least one task"
        );
        assert_eq!(
            run(SimConfig { robots: 1, ..SimConfig::default() }, &[task(3, (0, 0), (5, 0))]),
            "task 3: destination (5, 0) is not a reachable free cell of layout 'open'"
        );
        assert_eq!(
            run(SimConfig { robots: 1, ..SimConfig::default() }, &[]),
            "invalid configuration: at least one task is needed"
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        /// Invariants on random runs: every task assigned exactly once, TTD ≥ 0, makespan at
        /// least the longest single task, identical reports for identical seeds.
        #[test]
        fn invariants(robots in 1usize..30, queue in 1usize..12, n in 1usize..120, seed in 0u64..1000, policy in 0usize..3, noise in 0usize..3) {
            let layout = open(32, 24);
            let tasks = generate_tasks(&layout, TaskMode::Gaussian, n, seed).unwrap();
            let policy = baseline(["random", "mpdm", "rbts"][policy]).unwrap();
            let noise = [NoiseModel::None, NoiseModel::Paper, NoiseModel::Exponential { factor: 0.3 }][noise];
            let config = SimConfig { robots, queue, seed, noise, starts: None };
            let mut ids = Vec::new();
            let mut longest = 0.0f64;
            let mut obs = |d: &DecisionRecord| {
                assert!(d.ttd >= 0.0);
                let t = d.queue.iter().find(|q| q.id == d.chosen).unwrap();
                longest = longest.max(d.ttd + t.l);
                assert!(d.queue.len() <= queue);
                ids.push(d.chosen);
            };
            let r = simulate(&layout, &Direct, policy.as_ref(), &tasks, &config, Some(&mut obs)).unwrap();
            let unique: HashSet<_> = ids.iter().copied().collect();
            prop_assert_eq!(ids.len(), n);
            prop_assert_eq!(unique, tasks.iter().map(|t| t.id).collect::<HashSet<_>>());
            prop_assert!(r.ttd >= 0.0);
            prop_assert!(r.makespan + 1e-9 >= longest);
            prop_assert!(r.utilisation <= 1.0 + 1e-9);
            let again = simulate(&layout, &Direct, policy.as_ref(), &tasks, &config, None).unwrap();
            prop_assert_eq!(r, again);
        }
    }

    /// One request as a policy saw it, bit for bit: the time, the free robot, every robot's
    /// id, position, remaining time and destination, and the queue's task ids.
    #[derive(Debug, Clone, PartialEq, Eq)]
    struct Seen {
        time: u64,
        free_robot: usize,
        robots: Vec<(u32, Cell, u64, Option<Cell>)>,
        queue: Vec<u64>,
    }

    /// A policy that notes every request it is given and decides as `inner` does.
    struct Recording<P> {
        inner: P,
        seen: std::sync::Mutex<Vec<Seen>>,
    }

    impl<P: Policy> Policy for Recording<P> {
        fn name(&self) -> &str {
            "recording"
        }

        fn choose(
            &self,
            request: &dcmrta_alloc::AllocationRequest<'_>,
            rng: &mut dyn rand::RngCore,
        ) -> Result<dcmrta_alloc::Choice, dcmrta_alloc::PolicyError> {
            let robots = request
                .robots
                .iter()
                .map(|r| (r.id, r.position, r.remaining_time.to_bits(), r.destination))
                .collect();
            let queue = request.queue.iter().map(|t| t.id).collect();
            let seen = Seen {
                time: request.time.to_bits(),
                free_robot: request.free_robot,
                robots,
                queue,
            };
            self.seen.lock().unwrap().push(seen);
            self.inner.choose(request, rng)
        }
    }

    /// What one run with given delays showed its policy, for each decision its time, planned
    /// time `k + l` and drawn delay, and what was decided: (time bits, robot, task id).
    struct Recorded {
        seen: Vec<Seen>,
        decisions: Vec<(f64, f64, f64)>,
        chosen: Vec<(u64, u32, u64)>,
    }

    /// Delays of `model` drawn from `before`, and from `after` from decision `from` on, each
    /// noted in `draws`.
    #[derive(Clone)]
    struct Switching {
        model: NoiseModel,
        before: StreamRng,
        after: StreamRng,
        from: Option<usize>,
        draws: std::rc::Rc<std::cell::RefCell<Vec<f64>>>,
    }

    impl Delays for Switching {
        fn draw(&mut self, planned: f64) -> f64 {
            let mut draws = self.draws.borrow_mut();
            let d = if self.from.is_some_and(|j| draws.len() >= j) {
                self.model.delay(planned, &mut self.after)
            } else {
                self.model.delay(planned, &mut self.before)
            };
            draws.push(d);
            d
        }
    }

    /// A 20-robot run of 150 tasks on an open 64×64 grid under lookahead (which reads the
    /// remaining times), the remaining times `told`, the delays `exp:0.3` of a stream of
    /// seed `seed` up to decision `j` and of seed `seed + 1000` from decision `j` on.
    fn recorded(told: Told, seed: u64, j: usize, switch: bool) -> Recorded {
        recorded_by(told, seed, j, switch, None)
    }

    /// [`recorded`], decided by `rollout` instead when given.
    fn recorded_by(
        told: Told,
        seed: u64,
        j: usize,
        switch: bool,
        rollout: Option<&Rollout>,
    ) -> Recorded {
        let layout = open(64, 64);
        let tasks = generate_tasks(&layout, TaskMode::Gaussian, 150, seed).unwrap();
        let config = SimConfig { robots: 20, seed, ..SimConfig::default() };
        let draws = std::rc::Rc::new(std::cell::RefCell::new(Vec::new()));
        let delays = Switching {
            model: NoiseModel::Exponential { factor: 0.3 },
            before: stream(seed, Stream::Noise),
            after: stream(seed + 1000, Stream::Noise),
            from: switch.then_some(j),
            draws: std::rc::Rc::clone(&draws),
        };
        let policy =
            Recording { inner: dcmrta_alloc::Lookahead::default(), seen: Default::default() };
        let mut planned = Vec::new();
        let mut chosen = Vec::new();
        let mut obs = |d: &DecisionRecord| {
            let l = d.queue.iter().find(|q| q.id == d.chosen).unwrap().l;
            planned.push((d.time, d.ttd + l));
            chosen.push((d.time.to_bits(), d.robot, d.chosen));
        };
        let state = Events::new(&layout, &Direct, &policy, &tasks, &config, delays, told).unwrap();
        let rollouts = rollout.map_or(Rollouts::None, Rollouts::Decide);
        run_events(&layout, &Direct, rollouts, &tasks, &config, state, Some(&mut obs)).unwrap();
        let draws = draws.borrow();
        let decisions = planned.iter().zip(draws.iter()).map(|(&(t, p), &d)| (t, p, d)).collect();
        Recorded { seen: policy.seen.into_inner().unwrap(), decisions, chosen }
    }

    /// The first time the delays of two runs that agree before decision `j` and differ from
    /// it on could tell apart: the earliest at which a robot given its task at decision `j` or
    /// later (while the runs still agree) becomes free in either run.
    fn first_difference(a: &Recorded, b: &Recorded, j: usize) -> f64 {
        let mut horizon = f64::INFINITY;
        for (&(t, p, da), &(_, _, db)) in a.decisions.iter().zip(&b.decisions).skip(j) {
            if t >= horizon {
                break;
            }
            horizon = horizon.min(t + p + da.min(db));
        }
        horizon
    }

    /// The requests of two runs whose delays agree before decision `j` and differ from it on,
    /// up to [`first_difference`], each run's own prefix, and how many come after decision `j`.
    fn prefixes(a: &Recorded, b: &Recorded, j: usize) -> (Vec<Seen>, Vec<Seen>, usize) {
        let horizon = first_difference(a, b, j);
        let before = |r: &Recorded| -> Vec<Seen> {
            r.seen.iter().take_while(|s| f64::from_bits(s.time) < horizon).cloned().collect()
        };
        let (pa, pb) = (before(a), before(b));
        let after_j = pa.len().saturating_sub(j + 1);
        (pa, pb, after_j)
    }

    /// `sampled-rollout` decides from the plan alone: changing the delays from decision `j` on
    /// changes none of its decisions before the first robot those delays make late (or early)
    /// is free (at least three of them after `j`, so the check is not empty). The clairvoyant
    /// `oracle-rollout`, which rolls the true delays on, decides differently there.
    #[test]
    fn future_delays_do_not_reach_the_sampled_rollout() {
        let sampled = Rollout::sampled(6, 2).unwrap();
        let oracle = Rollout::new(6).unwrap();
        let mut oracle_differs = 0;
        for (seed, j) in [(11, 0), (12, 30), (13, 90)] {
            for (rollout, clairvoyant) in [(&sampled, false), (&oracle, true)] {
                let a = recorded_by(Told::Planned, seed, j, false, Some(rollout));
                let b = recorded_by(Told::Planned, seed, j, true, Some(rollout));
                let horizon = first_difference(&a, &b, j);
                let before = |r: &Recorded| -> Vec<(u64, u32, u64)> {
                    r.chosen.iter().take_while(|c| f64::from_bits(c.0) < horizon).copied().collect()
                };
                let (da, db) = (before(&a), before(&b));
                assert!(da.len() >= j + 4, "seed {seed}, j {j}: {} decisions", da.len());
                if clairvoyant {
                    oracle_differs += usize::from(da != db);
                } else {
                    assert_eq!(da, db, "seed {seed}, j {j}");
                }
            }
        }
        assert!(oracle_differs >= 1, "the clairvoyant reference must be caught reading delays");
    }

    /// With planned remaining times, changing the delays from decision `j` on changes nothing
    /// a policy is shown before the first robot those delays make late (or early) is free:
    /// every request up to then is bit-identical, including the decisions made while the
    /// changed tasks are under way (at least five of them, so the check is not empty).
    #[test]
    fn future_delays_do_not_reach_policies() {
        for (seed, j) in [(11, 0), (12, 30), (13, 90)] {
            let a = recorded(Told::Planned, seed, j, false);
            let b = recorded(Told::Planned, seed, j, true);
            assert_eq!(a.decisions[..j], b.decisions[..j], "seed {seed}: same draws before {j}");
            assert_ne!(a.decisions[j].2, b.decisions[j].2, "seed {seed}: the draws differ at {j}");
            let (pa, pb, after_j) = prefixes(&a, &b, j);
            assert!(after_j >= 5, "seed {seed}, j {j}: only {after_j} requests after decision j");
            assert_eq!(pa, pb, "seed {seed}, j {j}");
        }
    }

    /// The check above is sensitive: the same runs with the realised remaining times (the
    /// delay counted before it happens) show the policy different requests before that event,
    /// because the robot given task `j` reports a remaining time that contains its delay.
    #[test]
    fn realised_remaining_times_would_leak() {
        for (seed, j) in [(11, 0), (12, 30), (13, 90)] {
            let a = recorded(Told::Realised, seed, j, false);
            let b = recorded(Told::Realised, seed, j, true);
            let (pa, pb, after_j) = prefixes(&a, &b, j);
            assert!(after_j >= 1, "seed {seed}, j {j}: no request after decision j");
            assert_eq!(pa[..=j], pb[..=j], "seed {seed}: the requests before the draw agree");
            assert_ne!(pa, pb, "seed {seed}, j {j}: a leaking loop must be caught");
        }
    }

    /// `simulate` draws `config.noise` from the run's noise stream: `paper` and `exp:0.3`
    /// change the makespan, not MPDM's decisions (it reads no remaining time), and a seed
    /// gives the same run twice.
    #[test]
    fn noise_models_delay_tasks() {
        let layout = open(64, 64);
        let tasks = generate_tasks(&layout, TaskMode::Gaussian, 200, 5).unwrap();
        let run = |noise: NoiseModel| {
            let config = SimConfig { robots: 20, seed: 5, noise, ..SimConfig::default() };
            simulate(&layout, &Direct, &Mpdm, &tasks, &config, None).unwrap()
        };
        let none = run(NoiseModel::None);
        let paper = run(NoiseModel::Paper);
        let exp = run(NoiseModel::Exponential { factor: 0.3 });
        assert!(none.makespan < paper.makespan && paper.makespan < exp.makespan);
        assert_eq!(exp, run(NoiseModel::Exponential { factor: 0.3 }));
        assert_eq!(none.decisions, exp.decisions);
    }

    /// The same seed gives the same tasks and starts for every policy, so policies are compared
    /// on identical inputs; RBTS and MPDM still decide differently.
    #[test]
    fn policies_share_inputs() {
        let layout = open(64, 64);
        let tasks = generate_tasks(&layout, TaskMode::Gaussian, 200, 5).unwrap();
        let config = SimConfig { robots: 20, seed: 5, ..SimConfig::default() };
        let mut first = Vec::new();
        let mut obs = |d: &DecisionRecord| first.push((d.robot, d.position));
        let a = simulate(&layout, &Direct, &Mpdm, &tasks, &config, Some(&mut obs)).unwrap();
        let mut second = Vec::new();
        let mut obs = |d: &DecisionRecord| second.push((d.robot, d.position));
        let b = simulate(&layout, &Direct, &Rbts, &tasks, &config, Some(&mut obs)).unwrap();
        assert_eq!(first[..20], second[..20], "same robots at the same starts");
        assert_ne!(a.ttd, b.ttd);
    }
}
