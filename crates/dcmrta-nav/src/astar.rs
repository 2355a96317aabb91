//! Plain textbook A* between two cells.
//!
//! [`crate::GridNav`] answers from cached distance fields; this search is deliberately written
//! independently of that code (its own neighbour generation on [`Layout`] coordinates, its own
//! queue) so that tests can use it as a reference, and it suits one-off queries where building
//! a whole field would be wasted work.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::f64::consts::SQRT_2;

use dcmrta_layout::{Cell, Layout};

use crate::Connectivity;

/// Shortest path from `from` to `to` with its length, or `None` if either end is outside the
/// grid or blocked, or `to` cannot be reached. The path includes both ends; `from == to`
/// gives `(0.0, vec![from])`.
///
/// Heuristic: Manhattan distance for [`Connectivity::Four`], octile distance for
/// [`Connectivity::Eight`] (both admissible and consistent, so the first expansion of `to` is
/// optimal). Moves and corner-cutting rules are those of [`Connectivity`].
pub fn astar(
    layout: &Layout,
    from: Cell,
    to: Cell,
    conn: Connectivity,
) -> Option<(f64, Vec<Cell>)> {
    if !layout.is_passable(from) || !layout.is_passable(to) {
        return None;
    }
    let n = layout.len();
    let mut g = vec![f64::INFINITY; n];
    let mut parent = vec![usize::MAX; n];
    let mut closed = vec![false; n];
    // Min-heap on f = g + h; f and g are non-negative, so their bit patterns order like their
    // values. Among equal f, the larger g (the node nearer the goal) comes first: on open
    // floor whole rectangles of cells share one f, and this keeps A* from expanding them all.
    let mut open: BinaryHeap<Reverse<(u64, Reverse<u64>, usize)>> = BinaryHeap::new();
    let start = layout.index(from);
    g[start] = 0.0;
    open.push(Reverse((heuristic(from, to, conn).to_bits(), Reverse(0), start)));
    while let Some(Reverse((_, _, i))) = open.pop() {
        if closed[i] {
            continue;
        }
        closed[i] = true;
        let cell = layout.cell(i);
        if cell == to {
            let mut path = vec![cell];
            let mut j = i;
            while parent[j] != usize::MAX {
                j = parent[j];
                path.push(layout.cell(j));
            }
            path.reverse();
            return Some((g[i], path));
        }
        for (next, cost) in successors(layout, cell, conn) {
            let j = layout.index(next);
            let tentative = g[i] + cost;
            if !closed[j] && tentative < g[j] {
                g[j] = tentative;
                parent[j] = i;
                let f = tentative + heuristic(next, to, conn);
                open.push(Reverse((f.to_bits(), Reverse(tentative.to_bits()), j)));
            }
        }
    }
    None
}

/// Manhattan (Four) or octile (Eight) distance, a lower bound on the travel distance.
fn heuristic(a: Cell, b: Cell, conn: Connectivity) -> f64 {
    let dx = f64::from(a.x.abs_diff(b.x));
    let dy = f64::from(a.y.abs_diff(b.y));
    match conn {
        Connectivity::Four => dx + dy,
        Connectivity::Eight => dx.max(dy) + (SQRT_2 - 1.0) * dx.min(dy),
    }
}

/// Passable neighbours of `cell` with move costs; diagonals only without corner cutting.
fn successors(
    layout: &Layout,
    cell: Cell,
    conn: Connectivity,
) -> impl Iterator<Item = (Cell, f64)> {
    let at = move |dx: i64, dy: i64| {
        let x = u32::try_from(i64::from(cell.x) + dx).ok()?;
        let y = u32::try_from(i64::from(cell.y) + dy).ok()?;
        let c = Cell::new(x, y);
        layout.is_passable(c).then_some(c)
    };
    let diagonals = match conn {
        Connectivity::Four => &[][..],
        Connectivity::Eight => &[(-1, -1), (1, -1), (-1, 1), (1, 1)][..],
    };
    let diagonal = move |&(dx, dy): &(i64, i64)| {
        at(dx, 0)?;
        at(0, dy)?;
        Some((at(dx, dy)?, SQRT_2))
    };
    layout.neighbours4(cell).map(|c| (c, 1.0)).chain(diagonals.iter().filter_map(diagonal))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{Case, assert_valid_path, grid};

    #[test]
    fn known_paths() {
        let cases: &[Case] = &[
            (&[".....", ".###.", "....."], Connectivity::Four, (0, 1), (4, 1), Some(6.0)),
            (&[".....", ".###.", "....."], Connectivity::Eight, (0, 1), (4, 1), Some(6.0)),
            (&["...", "...", "..."], Connectivity::Eight, (0, 0), (2, 2), Some(2.0 * SQRT_2)),
            (&[".#", ".."], Connectivity::Eight, (0, 0), (1, 1), Some(2.0)),
            (&[".#", "#."], Connectivity::Eight, (0, 0), (1, 1), None),
            (&["..#..", "..#.."], Connectivity::Four, (0, 0), (4, 1), None),
            (&["..", ".."], Connectivity::Four, (1, 0), (1, 0), Some(0.0)),
            (&["..#"], Connectivity::Four, (0, 0), (2, 0), None),
            (&["..#"], Connectivity::Four, (2, 0), (0, 0), None),
            (&["..#"], Connectivity::Four, (0, 0), (5, 0), None),
        ];
        for &(rows, conn, (fx, fy), (tx, ty), expected) in cases {
            let layout = grid(rows);
            let (from, to) = (Cell::new(fx, fy), Cell::new(tx, ty));
            let got = astar(&layout, from, to, conn);
            assert_eq!(got.as_ref().map(|g| g.0), expected, "{rows:?} {conn:?} {from}→{to}");
            if let Some((d, path)) = got {
                assert_valid_path(&layout, conn, &path, from, to, d);
            }
        }
    }

    #[test]
    fn heuristics_are_lower_bounds() {
        let (a, b) = (Cell::new(1, 7), Cell::new(4, 3));
        assert_eq!(heuristic(a, b, Connectivity::Four), 7.0);
        assert!((heuristic(a, b, Connectivity::Eight) - (1.0 + 3.0 * SQRT_2)).abs() < 1e-12);
    }
}
