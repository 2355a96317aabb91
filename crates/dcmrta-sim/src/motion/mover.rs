//! A robot in continuous space: where it is, what it is doing with its task and the course it
//! follows.

use dcmrta_alloc::Task;
use dcmrta_layout::Cell;
use dcmrta_orca::Vector;

use super::paths::centre;
use super::stuck::Progress;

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
    /// How much longer than planned its task takes (the run's noise model), spent standing at
    /// the drop once there.
    pub delay: f64,
    /// Once at its drop, when it is done there.
    pub dwell_until: Option<f64>,
    /// Its progress towards the current goal (A* distance), and its wandering once stuck.
    pub progress: Progress,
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
            delay: 0.0,
            dwell_until: None,
            progress: Progress::new(),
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
        self.progress.restart(now);
    }
}
