//! What a run looked like over time: an [`Observer`] sees every decision and, if it asks,
//! snapshots ([`Frame`]s) of every robot at a fixed interval — enough to replay a run.
//!
//! The continuous modes snapshot the simulated positions. The event-driven modes do not move
//! robots between decisions, so their frames place each robot along its navigation path at
//! one cell per second (the speed those modes assume): the replay shows what the event model
//! means, not a physical simulation.

use dcmrta_layout::Cell;
use serde::Serialize;

use crate::report::DecisionRecord;

/// What a robot is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RobotPhase {
    /// No task.
    Idle,
    /// Driving to the pickup of its task.
    ToPickup,
    /// Carrying its task to the drop.
    ToDrop,
}

/// One robot in a frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobotFrame {
    /// Robot id.
    pub id: u32,
    /// Centre, in cells (cell `(x, y)` spans `[x, x+1) × [y, y+1)`).
    pub x: f64,
    /// Centre, in cells.
    pub y: f64,
    /// What it is doing.
    pub phase: RobotPhase,
    /// The cell it is heading for (its pickup or drop), if busy.
    pub goal: Option<Cell>,
}

/// A snapshot of the run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Frame {
    /// Simulated time in seconds.
    pub time: f64,
    /// Every robot, by id.
    pub robots: Vec<RobotFrame>,
    /// The visible queue's unallocated tasks as (pickup, drop).
    pub queue: Vec<(Cell, Cell)>,
    /// Robot pairs (by id) that started overlapping since the previous frame.
    pub collisions: Vec<(u32, u32)>,
}

/// Watches a run. Every method has a do-nothing default; a closure over `&DecisionRecord` is
/// an observer of decisions only.
pub trait Observer {
    /// Called for every allocation decision.
    fn decision(&mut self, _record: &DecisionRecord) {}

    /// Seconds between frames, or `None` (the default) for no frames.
    fn frame_interval(&self) -> Option<f64> {
        None
    }

    /// Called with each frame, in time order, when `frame_interval` is set.
    fn frame(&mut self, _frame: &Frame) {}
}

impl<F: FnMut(&DecisionRecord)> Observer for F {
    fn decision(&mut self, record: &DecisionRecord) {
        self(record)
    }
}

/// An observer that keeps every frame (and ignores decisions).
#[derive(Debug, Clone, Default)]
pub struct FrameRecorder {
    /// Seconds between frames.
    pub interval: f64,
    /// The frames so far.
    pub frames: Vec<Frame>,
}

impl FrameRecorder {
    /// A recorder taking a frame every `interval` seconds.
    pub fn new(interval: f64) -> Self {
        Self { interval, frames: Vec::new() }
    }
}

impl Observer for FrameRecorder {
    fn frame_interval(&self) -> Option<f64> {
        (self.interval > 0.0 && self.interval.is_finite()).then_some(self.interval)
    }

    fn frame(&mut self, frame: &Frame) {
        self.frames.push(frame.clone());
    }
}

/// A polyline with its cumulative lengths, for placing an event-driven robot along its path.
#[derive(Debug, Clone, Default)]
pub(crate) struct Polyline {
    points: Vec<(f64, f64)>,
    cumulative: Vec<f64>,
}

impl Polyline {
    /// The path through the centres of `cells`.
    pub fn through(cells: &[Cell]) -> Self {
        let points: Vec<(f64, f64)> = cells.iter().map(|c| c.centre()).collect();
        let mut cumulative = Vec::with_capacity(points.len());
        let mut total = 0.0;
        for (i, p) in points.iter().enumerate() {
            if i > 0 {
                let q = points[i - 1];
                total += ((p.0 - q.0).powi(2) + (p.1 - q.1).powi(2)).sqrt();
            }
            cumulative.push(total);
        }
        Self { points, cumulative }
    }

    /// The point `distance` along the line (clamped to its ends).
    pub fn at(&self, distance: f64) -> (f64, f64) {
        let Some(&last) = self.points.last() else { return (0.0, 0.0) };
        let i = self.cumulative.partition_point(|&c| c <= distance);
        if i == 0 {
            return self.points[0];
        }
        if i >= self.points.len() {
            return last;
        }
        let (a, b) = (self.points[i - 1], self.points[i]);
        let span = self.cumulative[i] - self.cumulative[i - 1];
        let f = if span > 0.0 { (distance - self.cumulative[i - 1]) / span } else { 0.0 };
        (a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polyline_interpolates_by_length() {
        let p = Polyline::through(&[Cell::new(0, 0), Cell::new(2, 0), Cell::new(2, 1)]);
        assert_eq!(p.at(-1.0), (0.5, 0.5));
        assert_eq!(p.at(1.0), (1.5, 0.5));
        assert_eq!(p.at(2.5), (2.5, 1.0));
        assert_eq!(p.at(99.0), (2.5, 1.5));
    }
}
