//! A robot in continuous space: where it is, what it is doing with its task and the course it
//! follows.

use dcmrta_alloc::Task;
use dcmrta_layout::Cell;
use dcmrta_orca::Vector;

use super::paths::centre;

/// What a robot is doing with its task.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Phase {
    /// No task.
    Idle,
    /// Driving to the pickup.
    ToPickup,
    /// Carrying the task to the drop.
    ToDrop,
}

/// A robot in continuous space.
pub(super) struct Mover {
    /// Centre, in cells.
    pub pos: Vector,
    /// The main-area cell the robot is in (or was last in, if it is brushing a wall).
    pub cell: Cell,
    /// What it is doing.
    pub phase: Phase,
    /// Its task, while busy.
    pub task: Option<Task>,
    /// The course to the current goal.
    pub waypoints: Vec<Vector>,
    /// Index into `waypoints` of the next one.
    pub next: usize,
    /// When it was given its task.
    pub assigned_at: f64,
    /// When its task entered the visible queue.
    pub entered: f64,
    /// Its task's length, pickup to drop.
    pub l: f64,
    /// Best remaining A* distance to the current goal, and when it was reached.
    pub best: f64,
    /// When the robot last made progress (see `best`).
    pub last_progress: f64,
    /// Until when, and in which direction, a recovering robot wanders.
    pub wander_until: f64,
    /// The direction a recovering robot wanders in (a unit vector).
    pub wander: Vector,
}

impl Mover {
    /// An idle robot on the centre of `cell`.
    pub fn at(cell: Cell) -> Self {
        Mover {
            pos: centre(cell),
            cell,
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
        }
    }

    /// The cell it is heading for: its task's pickup or drop, or `None` if it is idle.
    pub fn goal(&self) -> Option<Cell> {
        let task = self.task?;
        match self.phase {
            Phase::ToPickup => Some(task.origin),
            Phase::ToDrop => Some(task.destination),
            Phase::Idle => None,
        }
    }

    /// Follows `waypoints` from the first.
    pub fn follow(&mut self, waypoints: Vec<Vector>) {
        self.waypoints = waypoints;
        self.next = 0;
    }

    /// Follows `waypoints` to a new goal, counting progress afresh from `now`.
    pub fn set_course(&mut self, waypoints: Vec<Vector>, now: f64) {
        self.follow(waypoints);
        self.best = f64::INFINITY;
        self.last_progress = now;
    }

    /// Whether it has gone longer than `stuck_after` seconds without progress.
    pub fn is_stuck(&self, now: f64, stuck_after: f64) -> bool {
        now - self.last_progress > stuck_after
    }
}
