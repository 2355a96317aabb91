//! Navigation metrics: how far a robot travels between two cells.
//!
//! [`DistanceOracle`] is what allocation policies and the simulator ask. Two implementations:
//! [`Direct`] (Euclidean distance between cell centres, a straight line, obstacles ignored) and
//! [`GridNav`] (shortest paths on the layout's grid, 4-connected or 8-connected without corner
//! cutting, see [`Connectivity`], answered from per-target [`DistanceField`]s kept in a bounded
//! cache). [`astar`] is a plain A* for one-off queries and as a reference in tests.
//!
//! Distances are in cells; at the simulator's speed of one cell per second they are also seconds.

mod astar;
mod connectivity;
mod field;
mod gridnav;
#[cfg(test)]
mod testutil;

pub use astar::astar;
pub use connectivity::Connectivity;
use dcmrta_layout::Cell;
pub use field::DistanceField;
pub use gridnav::{CacheStats, DEFAULT_CACHE_BYTES, GridNav};

/// Answers travel-distance and path queries between cells.
///
/// Implementations are shared between threads (the service answers many requests with one
/// oracle), so methods take `&self`; caches use interior mutability.
pub trait DistanceOracle: Send + Sync {
    /// Travel distance from `from` to `to` in cells, or `None` if `to` cannot be reached.
    fn distance(&self, from: Cell, to: Cell) -> Option<f64>;

    /// Distances from each cell of `froms` to the single target `to`, written to `out`
    /// (cleared first) in the same order. Grid oracles answer this from one distance field.
    fn distances_to(&self, to: Cell, froms: &[Cell], out: &mut Vec<Option<f64>>) {
        out.clear();
        out.extend(froms.iter().map(|&f| self.distance(f, to)));
    }

    /// The earliest arrival at `to` of robots that set off from `starts`, each a (start time,
    /// cell): the least `time + distance(cell, to)`, or `None` if no start reaches `to`.
    /// `starts` must be sorted by time, ascending, which lets an oracle stop once the times
    /// alone reach the best arrival found; each distance is the one [`distance`] answers, so
    /// the result is the same number as the plain minimum over all starts.
    ///
    /// [`distance`]: DistanceOracle::distance
    fn earliest_arrival(&self, to: Cell, starts: &[(f64, Cell)]) -> Option<f64> {
        debug_assert!(starts.is_sorted_by(|a, b| a.0 <= b.0), "starts are not sorted by time");
        let cells: Vec<Cell> = starts.iter().map(|&(_, c)| c).collect();
        let mut d = Vec::with_capacity(cells.len());
        self.distances_to(to, &cells, &mut d);
        starts
            .iter()
            .zip(&d)
            .filter_map(|(&(t, _), d)| d.map(|d| t + d))
            .fold(None, |best: Option<f64>, a| Some(best.map_or(a, |b| b.min(a))))
    }

    /// A shortest path from `from` to `to`, both ends included, or `None` if unreachable.
    fn path(&self, from: Cell, to: Cell) -> Option<Vec<Cell>>;

    /// Short name of the metric (`direct`, `astar`, `astar8`).
    fn metric_name(&self) -> &'static str;
}

/// Euclidean distance between cell centres; the path is the straight segment between them.
#[derive(Debug, Clone, Copy, Default)]
pub struct Direct;

impl DistanceOracle for Direct {
    fn distance(&self, from: Cell, to: Cell) -> Option<f64> {
        Some(from.euclidean(to))
    }

    fn path(&self, from: Cell, to: Cell) -> Option<Vec<Cell>> {
        Some(if from == to { vec![from] } else { vec![from, to] })
    }

    fn metric_name(&self) -> &'static str {
        "direct"
    }
}
