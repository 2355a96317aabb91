//! The geometry of a layout for disk-shaped robots: cell centres, clearance from walls, the
//! A* course from cell to cell smoothed where a robot has line of sight, and the cell a point
//! is in.

use dcmrta_layout::{Cell, Layout};
use dcmrta_nav::{DistanceOracle, GridNav};
use dcmrta_orca::Vector;

use crate::config::{MotionConfig, SimError};

/// What every part of a continuous run reads and none changes: the layout, A* on it and the
/// motion parameters.
#[derive(Clone, Copy)]
pub(super) struct Site<'a> {
    /// The layout.
    pub layout: &'a Layout,
    /// A* on the layout, for paths and the distances policies see.
    pub nav: &'a GridNav,
    /// The motion parameters.
    pub motion: &'a MotionConfig,
}

impl Site<'_> {
    /// The smoothed course from `from` to `to` for a robot of the run's radius (see
    /// [`waypoints`]).
    pub fn course(&self, from: Cell, to: Cell) -> Result<Vec<Vector>, SimError> {
        waypoints(self.layout, self.nav, from, to, course_clearance(self.motion.agent.radius))
    }
}

/// The clearance from walls that the course of a robot of radius `r` keeps: `r`, but at most
/// half a cell, the clearance of the grid path itself (a cell centre beside a shelf). A robot
/// wider than that cannot keep its radius from the walls on such a centre; its course keeps
/// half a cell, as the grid path does, and ORCA's walls keep the robot itself off the shelves
/// (without avoidance it brushes them, and the contacts are counted).
pub(super) fn course_clearance(r: f64) -> f64 {
    r.min(0.5)
}

/// The centre of cell `c`, in the cell coordinates of continuous motion (cell `(x, y)` is the
/// square `[x, x+1) × [y, y+1)`).
pub fn centre(c: Cell) -> Vector {
    Vector::new(f64::from(c.x) + 0.5, f64::from(c.y) + 0.5)
}

/// Distance from point `p` to the unit square of cell `(x, y)`.
fn square_distance(p: Vector, x: i64, y: i64) -> f64 {
    let dx = (x as f64 - p.x).max(0.0).max(p.x - (x as f64 + 1.0));
    let dy = (y as f64 - p.y).max(0.0).max(p.y - (y as f64 + 1.0));
    (dx * dx + dy * dy).sqrt()
}

/// Distance from `p` to the nearest cell outside the main area within `reach`, or `reach`.
pub(super) fn wall_clearance(layout: &Layout, p: Vector, reach: f64) -> f64 {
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

/// Whether a disk of radius `r` can slide from `a` to `b` without touching a wall (a cell
/// outside the main area), sampled every 0.2 cells.
pub fn segment_clear(layout: &Layout, a: Vector, b: Vector, r: f64) -> bool {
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
    let mut out: Vec<Vector> = smooth(layout, &path, r).into_iter().skip(1).map(centre).collect();
    if out.is_empty() {
        out.push(centre(to));
    }
    Ok(out)
}

/// The cells of `path` a robot of radius `r` steers by: its first cell, then from each kept
/// cell the farthest one of the next [`MAX_SHORTCUT`] that it sees in a straight line without
/// touching a wall, to the last cell. What the simulator's robots drive (the continuous modes'
/// waypoints are these cells' centres), so that a fleet adapter can send vehicles the same
/// course as order nodes.
pub fn smooth(layout: &Layout, path: &[Cell], r: f64) -> Vec<Cell> {
    let mut out = Vec::with_capacity(path.len());
    out.extend(path.first().copied());
    let mut anchor = 0;
    while anchor + 1 < path.len() {
        let mut reach = anchor + 1;
        while reach + 1 < path.len()
            && reach + 1 - anchor <= MAX_SHORTCUT
            && segment_clear(layout, centre(path[anchor]), centre(path[reach + 1]), r)
        {
            reach += 1;
        }
        out.push(path[reach]);
        anchor = reach;
    }
    out
}

/// The main-area cell containing `p`, or the nearest neighbouring one, or `fallback`.
pub(super) fn cell_of(layout: &Layout, p: Vector, fallback: Cell) -> Cell {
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

#[cfg(test)]
mod tests {
    use dcmrta_layout::builtin;
    use dcmrta_nav::Connectivity;
    use std::sync::Arc;

    use super::*;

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
