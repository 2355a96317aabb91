//! The visible queue and the policy, shared by the event-driven and the continuous simulator
//! so that both allocate in exactly the same way: a free robot asks the [`Dispatcher`] for a
//! task and gets an [`Assignment`].

use dcmrta_alloc::{AllocationRequest, Policy, PolicyError, RobotState, Task};
use dcmrta_layout::Cell;
use dcmrta_nav::DistanceOracle;

use crate::config::{SimConfig, SimError};
use crate::report::{DecisionRecord, QueuedTaskRecord};
use crate::rng::{Stream, stream};
use crate::trace::Observer;

/// Free robots at their start cells.
pub(crate) fn initial_states(starts: &[Cell]) -> Vec<RobotState> {
    starts
        .iter()
        .enumerate()
        .map(|(i, &position)| RobotState {
            id: i as u32,
            position,
            remaining_time: 0.0,
            destination: None,
        })
        .collect()
}

/// A task in the visible queue.
#[derive(Clone)]
struct Queued {
    task: Task,
    /// Task length, pickup to drop.
    l: f64,
    /// When it entered the visible queue.
    entered: f64,
}

/// What the dispatcher gave a free robot.
pub(crate) struct Assignment {
    /// The task.
    pub task: Task,
    /// Its length, pickup to drop, by the metric.
    pub l: f64,
    /// When it entered the visible queue.
    pub entered: f64,
    /// The metric's distance from the robot to the pickup.
    pub k: f64,
}

/// The visible queue and the policy: shared by the event-driven and the continuous simulator,
/// so both allocate in exactly the same way. A clone carries on from the same point with the
/// same future stream (the clairvoyant reference runs clones ahead).
#[derive(Clone)]
pub(crate) struct Dispatcher<'a> {
    nav: &'a dyn DistanceOracle,
    policy: &'a dyn Policy,
    extent: (u32, u32),
    capacity: usize,
    stream: std::slice::Iter<'a, Task>,
    queue: Vec<Queued>,
    visible: Vec<Task>,
    rng: rand_chacha::ChaCha8Rng,
    decisions: usize,
}

impl<'a> Dispatcher<'a> {
    /// A dispatcher whose queue holds the first tasks of the stream at time 0.
    pub fn new(
        nav: &'a dyn DistanceOracle,
        policy: &'a dyn Policy,
        extent: (u32, u32),
        tasks: &'a [Task],
        config: &SimConfig,
    ) -> Result<Self, SimError> {
        let mut d = Dispatcher {
            nav,
            policy,
            extent,
            capacity: config.queue,
            stream: tasks.iter(),
            queue: Vec::with_capacity(config.queue),
            visible: Vec::with_capacity(config.queue),
            rng: stream(config.seed, Stream::Policy),
            decisions: 0,
        };
        d.refill(0.0)?;
        Ok(d)
    }

    /// Whether every task has been handed out.
    pub fn is_empty(&self) -> bool {
        self.queue.is_empty()
    }

    /// Decisions made so far.
    pub fn decisions(&self) -> usize {
        self.decisions
    }

    /// The name of the policy [`Dispatcher::assign`] asks.
    pub fn policy_name(&self) -> &str {
        self.policy.name()
    }

    /// The same dispatcher asking `policy` from now on (the clairvoyant reference's rollouts
    /// decide by MPDM whatever the run's own policy is).
    pub fn with_policy(mut self, policy: &'a dyn Policy) -> Self {
        self.policy = policy;
        self
    }

    /// How many tasks of the stream have not entered the queue yet.
    pub fn stream_left(&self) -> usize {
        self.stream.len()
    }

    /// The same dispatcher with `tasks` as the rest of its stream (`sampled-rollout`'s copies
    /// carry on with sampled futures).
    pub fn with_stream<'b>(self, tasks: &'b [Task]) -> Dispatcher<'b>
    where
        'a: 'b,
    {
        let mut d: Dispatcher<'b> = self;
        d.stream = tasks.iter();
        d
    }

    /// How many tasks the visible queue holds.
    pub fn queue_len(&self) -> usize {
        self.queue.len()
    }

    /// The visible queue as (pickup, drop) pairs, oldest first.
    pub fn queued(&self) -> Vec<(Cell, Cell)> {
        self.queue.iter().map(|q| (q.task.origin, q.task.destination)).collect()
    }

    fn refill(&mut self, now: f64) -> Result<(), SimError> {
        while self.queue.len() < self.capacity {
            let Some(&task) = self.stream.next() else { break };
            // Pickup-to-drop length, asked as drop-to-pickup: equal on the undirected grid,
            // and it keeps every field the grid metric computes rooted at a pickup.
            let l = self
                .nav
                .distance(task.destination, task.origin)
                .ok_or(SimError::Unreachable { from: task.origin, to: task.destination })?;
            self.queue.push(Queued { task, l, entered: now });
        }
        Ok(())
    }

    /// Asks the policy for robot `robot`'s next task, logs the decision, takes the task out
    /// of the queue and refills it. The queue must not be empty.
    pub fn assign(
        &mut self,
        now: f64,
        robot: usize,
        robots: &[RobotState],
        observer: &mut Option<&mut dyn Observer>,
    ) -> Result<Assignment, SimError> {
        self.visible.clear();
        self.visible.extend(self.queue.iter().map(|q| q.task));
        let request = AllocationRequest {
            time: now,
            free_robot: robot,
            robots,
            queue: &self.visible,
            nav: self.nav,
            extent: self.extent,
        };
        let policy = self.policy;
        let choice = policy.choose(&request, &mut self.rng).map_err(|error| SimError::Policy {
            policy: policy.name().into(),
            time: now,
            error,
        })?;
        self.assign_index(now, robot, robots, choice.index, observer)
    }

    /// Gives robot `robot` the task at `index` of the visible queue (oldest first), as
    /// [`Dispatcher::assign`] does with the policy's choice; the policy is not asked.
    pub fn assign_index(
        &mut self,
        now: f64,
        robot: usize,
        robots: &[RobotState],
        index: usize,
        observer: &mut Option<&mut dyn Observer>,
    ) -> Result<Assignment, SimError> {
        if index >= self.queue.len() {
            return Err(SimError::Policy {
                policy: self.policy.name().into(),
                time: now,
                error: PolicyError::Failed(format!(
                    "chose index {index} of a {}-task queue",
                    self.queue.len()
                )),
            });
        }
        let from = robots[robot].position;
        let chosen = self.queue[index].task;
        let k = self
            .nav
            .distance(from, chosen.origin)
            .ok_or(SimError::Unreachable { from, to: chosen.origin })?;
        if let Some(obs) = observer.as_mut() {
            let record = DecisionRecord {
                time: now,
                robot: robots[robot].id,
                position: from,
                queue: self
                    .queue
                    .iter()
                    .map(|q| QueuedTaskRecord {
                        id: q.task.id,
                        origin: q.task.origin,
                        destination: q.task.destination,
                        k: self.nav.distance(from, q.task.origin),
                        l: q.l,
                    })
                    .collect(),
                chosen: chosen.id,
                ttd: k,
            };
            obs.decision(&record);
        }
        let Queued { task, l, entered } = self.queue.remove(index);
        self.decisions += 1;
        self.refill(now)?;
        Ok(Assignment { task, l, entered, k })
    }
}
