//! Collision counting: robot pairs whose disks overlap and robots that penetrate a wall, by
//! more than 1% of the radius, each counted once per contiguous interval.

use super::grid::CellGrid;
use super::mover::Mover;
use super::paths::{Site, wall_clearance};
use crate::report::MotionStats;

/// What the counting carries from one step to the next.
pub(super) struct Collisions {
    /// Robot pairs `(i, j)`, `i < j`, overlapping at the last count, in order.
    overlapping: Vec<(usize, usize)>,
    /// Robots in a wall at the last count.
    in_wall: Vec<bool>,
    /// Whether to keep the pairs that start overlapping, for frames.
    record: bool,
    /// Pairs (by id) that started overlapping since [`Collisions::take_started`] last ran.
    started: Vec<(u32, u32)>,
}

impl Collisions {
    /// Nothing overlapping among `robots` robots; `record` keeps the pairs that start
    /// overlapping.
    pub fn new(robots: usize, record: bool) -> Self {
        Self { overlapping: Vec::new(), in_wall: vec![false; robots], record, started: Vec::new() }
    }

    /// Counts into `stats` the robot–robot overlaps and wall penetrations deeper than 1% of
    /// the radius that have started since the last count; `grid` holds the robots as they are.
    pub fn count(
        &mut self,
        site: Site<'_>,
        movers: &[Mover],
        grid: &CellGrid,
        stats: &mut MotionStats,
    ) {
        let r = site.motion.agent.radius;
        let slack = 0.01 * r;
        let now_overlapping = overlaps(movers, grid, r, slack, stats);
        let before = &self.overlapping;
        let started = now_overlapping.iter().filter(|pair| before.binary_search(pair).is_err());
        stats.robot_collisions += started.clone().count() as u64;
        if self.record {
            self.started.extend(started.map(|&(i, j)| (i as u32, j as u32)));
        }
        self.overlapping = now_overlapping;
        for (m, inside) in movers.iter().zip(self.in_wall.iter_mut()) {
            let touching = wall_clearance(site.layout, m.pos, r) < r - slack;
            if touching && !*inside {
                stats.wall_collisions += 1;
            }
            *inside = touching;
        }
    }

    /// The pairs that started overlapping since the last call (empty unless recording).
    pub fn take_started(&mut self) -> Vec<(u32, u32)> {
        std::mem::take(&mut self.started)
    }
}

/// The robot pairs `(i, j)`, `i < j`, overlapping by more than `slack` now, in order; the
/// deepest overlap goes into `stats`.
fn overlaps(
    movers: &[Mover],
    grid: &CellGrid,
    r: f64,
    slack: f64,
    stats: &mut MotionStats,
) -> Vec<(usize, usize)> {
    // Two disks overlap only when their centres are closer than 2r.
    let mut now_overlapping = Vec::new();
    for (i, m) in movers.iter().enumerate() {
        for j in grid.near(m.pos, 2.0 * r) {
            if j <= i {
                continue;
            }
            let depth = 2.0 * r - (movers[j].pos - m.pos).norm();
            if depth > slack {
                stats.max_overlap = stats.max_overlap.max(depth / r);
                now_overlapping.push((i, j));
            }
        }
    }
    now_overlapping.sort_unstable();
    now_overlapping
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use dcmrta_layout::{Cell, CellKind, Layout};
    use dcmrta_nav::{Connectivity, GridNav};
    use dcmrta_orca::Vector;

    use super::*;
    use crate::config::{MotionConfig, MotionMode};

    /// Robots whose centres lie two cells apart overlap once the radius exceeds half a cell;
    /// the count finds them (and not below that radius, where they cannot overlap).
    #[test]
    fn overlaps_two_cells_apart_count_for_wide_robots() {
        let layout = Layout::new("strip", 6, 3, vec![CellKind::Free; 18]).unwrap();
        let nav = GridNav::new(Arc::new(layout.clone()), Connectivity::Four);
        let mut movers = [Mover::at(Cell::new(1, 1)), Mover::at(Cell::new(3, 1))];
        // Cells 1 and 3, 1.15 apart.
        movers[0].pos = Vector::new(1.9, 1.5);
        movers[1].pos = Vector::new(3.05, 1.5);
        for (radius, collisions) in [(0.4, 0), (0.5, 0), (0.6, 1), (0.75, 1)] {
            let mut motion = MotionConfig::new(MotionMode::Free);
            motion.agent.radius = radius;
            let site = Site { layout: &layout, nav: &nav, motion: &motion };
            let mut stats = MotionStats::new(&motion);
            let mut grid = CellGrid::new(6, 3, 2);
            grid.rebuild(movers.iter().map(|m| m.pos));
            Collisions::new(2, false).count(site, &movers, &grid, &mut stats);
            assert_eq!(stats.robot_collisions, collisions, "radius {radius}");
            assert_eq!(stats.wall_collisions, 0, "radius {radius}");
        }
    }
}
