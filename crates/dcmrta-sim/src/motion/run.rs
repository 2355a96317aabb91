//! The state of a continuous run and its steps: hand tasks to the free robots, move every
//! robot, count collisions, handle arrivals and robots that are stuck.

use dcmrta_alloc::{Policy, RobotState, Task};
use dcmrta_nav::DistanceOracle;
use dcmrta_orca::Simulator;
use rand_chacha::ChaCha8Rng;

use super::collisions::Collisions;
use super::grid::CellGrid;
use super::mover::{Mover, Phase};
use super::paths::{Site, cell_of};
use super::stuck::Arrival;
use super::{step, stuck};
use crate::config::{SimConfig, SimError, prepare};
use crate::dispatch::{Assignment, Dispatcher, initial_states};
use crate::noise::NoiseModel;
use crate::report::{MotionStats, Totals};
use crate::rng::{Stream, stream};
use crate::trace::{Frame, Observer, RobotFrame, RobotPhase};

/// A continuous run in progress.
pub(super) struct Run<'a> {
    /// The layout, A* on it and the motion parameters.
    site: Site<'a>,
    /// Simulated-time cap.
    max_time: f64,
    /// Steps between frames, if the observer asked for frames.
    frame_every: Option<u64>,
    /// The ORCA simulator, in ORCA mode; its agents are the robots, by index.
    orca: Option<Simulator>,
    /// The pool of the ORCA velocity phase, with more than one ORCA thread and a crowd large
    /// enough to share out.
    pool: Option<step::OrcaPool>,
    /// The robots, by index.
    movers: Vec<Mover>,
    /// What policies see of the robots, refreshed from `movers` before every decision.
    states: Vec<RobotState>,
    /// Robots that became free in the last step, lowest index first.
    free: Vec<usize>,
    /// The visible queue and the policy.
    dispatcher: Dispatcher<'a>,
    /// How much longer than planned tasks take.
    noise: NoiseModel,
    /// The run's noise stream: the directions stuck robots wander in and the tasks' delays.
    wander_rng: ChaCha8Rng,
    /// Overlaps and wall contacts carried from step to step.
    collisions: Collisions,
    /// The robots by where they are, rebuilt whenever they have moved (positions change only in
    /// [`step::advance`]).
    grid: CellGrid,
    /// Collisions, stuck robots and deliveries so far.
    stats: MotionStats,
    /// Sum of the travel delays of the tasks picked up.
    ttd: f64,
    /// Wait (queue entry to pickup) of every task picked up.
    waits: Vec<f64>,
    /// Robot-steps spent busy.
    busy_steps: u64,
    /// Time of the last delivery.
    makespan: f64,
    /// Steps simulated.
    step: u64,
    /// Simulated time: `step` time steps.
    now: f64,
}

impl<'a> Run<'a> {
    /// All robots free at their start cells at time 0 and the queue filled; frames every
    /// `frame_every` steps if given.
    pub fn new(
        site: Site<'a>,
        policy: &'a dyn Policy,
        tasks: &'a [Task],
        config: &SimConfig,
        frame_every: Option<u64>,
    ) -> Result<Self, SimError> {
        let layout = site.layout;
        let starts = prepare(layout, tasks, config)?;
        let max_time = site.motion.time_cap(layout, tasks.len(), config.robots);
        let orca = step::orca_for(layout, &starts, site.motion)?;
        let pool = step::orca_pool(site.motion, orca.as_ref())?;
        let movers: Vec<Mover> = starts.iter().map(|&s| Mover::at(s)).collect();
        let mut grid = CellGrid::new(layout.width(), layout.height(), movers.len());
        grid.rebuild(movers.iter().map(|m| m.pos));
        let dispatcher =
            Dispatcher::new(site.nav, policy, (layout.width(), layout.height()), tasks, config)?;
        Ok(Run {
            site,
            max_time,
            frame_every,
            orca,
            pool,
            movers,
            states: initial_states(&starts),
            free: (0..starts.len()).collect(),
            dispatcher,
            noise: config.noise,
            wander_rng: stream(config.seed, Stream::Noise),
            collisions: Collisions::new(starts.len(), frame_every.is_some()),
            grid,
            stats: MotionStats::new(site.motion),
            ttd: 0.0,
            waits: Vec::with_capacity(tasks.len()),
            busy_steps: 0,
            makespan: 0.0,
            step: 0,
            now: 0.0,
        })
    }

    /// Steps until every task is delivered or the time cap is reached.
    pub fn until_done(&mut self, observer: &mut Option<&mut dyn Observer>) -> Result<(), SimError> {
        loop {
            self.hand_out(observer)?;
            let finished =
                self.dispatcher.is_empty() && self.movers.iter().all(|m| m.phase == Phase::Idle);
            let capped = self.now >= self.max_time;
            self.frame(observer, finished || capped);
            if finished {
                return Ok(());
            }
            if capped {
                self.stats.incomplete = true;
                return Ok(());
            }
            self.advance()?;
        }
    }

    /// What the run adds up to, and its motion statistics.
    pub fn finish(mut self) -> (Totals, MotionStats) {
        self.stats.steps = self.step;
        // On a complete run the loop ends at the last delivery, so `now` is the makespan; on an
        // incomplete one it is the time cap.
        debug_assert!(self.stats.incomplete || self.now == self.makespan);
        let totals = Totals {
            ttd: self.ttd,
            waits: self.waits,
            end: self.now,
            busy: self.busy_steps as f64 * self.site.motion.time_step,
            decisions: self.dispatcher.decisions(),
        };
        (totals, self.stats)
    }

    /// Hands out tasks to the robots that are free now, lowest index first, while there are
    /// tasks.
    fn hand_out(&mut self, observer: &mut Option<&mut dyn Observer>) -> Result<(), SimError> {
        for &i in &self.free {
            if self.dispatcher.is_empty() {
                break;
            }
            refresh_states(&mut self.states, &self.movers, self.site.nav);
            let Assignment { task, l, entered, k } =
                self.dispatcher.assign(self.now, i, &self.states, observer)?;
            let m = &mut self.movers[i];
            // Drawn now, in hand-out order, for determinism; policies never see it (see
            // `refresh_states`), only its effect once the robot is late.
            m.delay = self.noise.delay(k + l, &mut self.wander_rng);
            m.set_course(self.site.course(m.cell, task.origin)?, self.now);
            m.phase = Phase::ToPickup;
            m.task = Some(task);
            m.assigned_at = self.now;
            m.entered = entered;
            m.l = l;
        }
        self.free.clear();
        Ok(())
    }

    /// Hands the observer a frame every `frame_every` steps, and one when the run ends here
    /// (`last`), so that a replay covers the whole run.
    fn frame(&mut self, observer: &mut Option<&mut dyn Observer>, last: bool) {
        let (Some(every), Some(obs)) = (self.frame_every, observer.as_deref_mut()) else { return };
        if !(self.step.is_multiple_of(every) || last) {
            return;
        }
        let robots = self
            .movers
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
        let collisions = self.collisions.take_started();
        obs.frame(&Frame { time: self.now, robots, queue: self.dispatcher.queued(), collisions });
    }

    /// One time step: robots move, collisions are counted, arrivals and stuck robots handled.
    fn advance(&mut self) -> Result<(), SimError> {
        let site = self.site;
        let started = self.pool.as_ref().and_then(step::OrcaPool::start);
        self.busy_steps += self.movers.iter().filter(|m| m.phase != Phase::Idle).count() as u64;
        let prefs = step::preferred_velocities(&mut self.movers, &self.grid, site, self.now);
        step::advance(
            &mut self.movers,
            self.orca.as_mut(),
            self.pool.as_ref(),
            &prefs,
            site.motion,
        );
        self.step += 1;
        self.now = self.step as f64 * site.motion.time_step;
        for m in self.movers.iter_mut() {
            m.cell = cell_of(site.layout, m.pos, m.cell);
        }
        self.grid.rebuild(self.movers.iter().map(|m| m.pos));
        self.collisions.count(site, &self.movers, &self.grid, &mut self.stats);
        if let (Some(pool), Some(start)) = (self.pool.as_mut(), started) {
            pool.record(start);
        }
        self.arrivals()
    }

    /// Robots at their pickup start carrying (their travel delay is the time since they were
    /// assigned); robots at their drop become free. The others' progress is tracked, and the
    /// stuck ones recover. Lowest index first.
    fn arrivals(&mut self) -> Result<(), SimError> {
        let (site, now) = (self.site, self.now);
        for (i, m) in self.movers.iter_mut().enumerate() {
            let (Some(task), Some(goal)) = (m.task, m.goal()) else { continue };
            if let Some(until) = m.dwell_until {
                // At the drop, spending the task's delay: done once it has passed.
                if now < until {
                    continue;
                }
                self.stats.completed += 1;
                self.makespan = now;
                m.phase = Phase::Idle;
                m.task = None;
                m.dwell_until = None;
                self.free.push(i);
                continue;
            }
            let arrival = stuck::arrived(m, goal, now, site.motion);
            if arrival == Arrival::No {
                if stuck::track_progress(m, goal, now, site, &mut self.wander_rng)? {
                    self.stats.stuck_events += 1;
                }
                continue;
            }
            if arrival == Arrival::StuckInCell {
                self.stats.stuck_arrivals += 1;
            }
            if m.phase == Phase::ToPickup {
                self.ttd += now - m.assigned_at;
                self.waits.push(now - m.entered);
                m.phase = Phase::ToDrop;
                m.set_course(site.course(task.origin, task.destination)?, now);
            } else if m.delay > 0.0 {
                // At the drop later than planned: the task's delay is spent standing here.
                m.dwell_until = Some(now + m.delay);
            } else {
                self.stats.completed += 1;
                self.makespan = now;
                m.phase = Phase::Idle;
                m.task = None;
                self.free.push(i);
            }
        }
        Ok(())
    }
}

/// Updates what policies see: each robot's cell, remaining time (A* distance to its goal, plus
/// the task length while driving to the pickup) and destination. The remaining time is the
/// plan's estimate from where the robot is: a task's delay is not in it (a robot spending its
/// delay at the drop is 0 s from done).
fn refresh_states(states: &mut [RobotState], movers: &[Mover], nav: &dyn DistanceOracle) {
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
