//! Distance fields: the shortest-path distance from every cell of a layout to one target cell.
//!
//! Allocation asks "how far is each robot from this task's pickup?" over and over for the same
//! few targets, so one single-source search per target, answering every source cell, beats an
//! A* per pair by orders of magnitude. The grid graph is undirected (every move can be made in
//! both directions at the same cost), so the field also holds the distance *from* the target.
//!
//! Fields are built by breadth-first search for [`Connectivity::Four`] (unit costs) and by
//! Dijkstra for [`Connectivity::Eight`]. They store one `f32` per cell to halve the memory of a
//! cache of many fields; for `Four` the values are exact integers (every distance is below
//! 2²⁴ because a 4096 × 4096 grid has 2²⁴ cells), for `Eight` they are the `f64` Dijkstra
//! results rounded to `f32` (relative error ≤ 2⁻²⁴).

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use dcmrta_layout::{Cell, Layout};

use crate::connectivity::{Connectivity, OpenGrid};

/// Relative tolerance under which two candidate steps of an [`Connectivity::Eight`] field count
/// as a tie in [`DistanceField::path_from`]. Two equally short continuations can differ by the
/// `f32` rounding of two stored values (2 × 2⁻²⁴ ≈ 1.2e-7 relative); 2.5e-7 covers that.
const EIGHT_TIE_TOLERANCE: f64 = 2.5e-7;

/// Distances from every cell of a layout to one target cell (and, the grid graph being
/// undirected, from the target to every cell).
///
/// Built by [`DistanceField::compute`]: breadth-first search for [`Connectivity::Four`],
/// Dijkstra for [`Connectivity::Eight`]. One `f32` per cell, `f32::INFINITY` for blocked and
/// unreachable cells. `Four` values are exact integers; `Eight` values are `f64` sums rounded
/// to `f32` (relative error ≤ 2⁻²⁴, under 1e-4 cells at a distance of 1000).
#[derive(Clone, PartialEq)]
pub struct DistanceField {
    target: Cell,
    width: u32,
    height: u32,
    conn: Connectivity,
    /// Row-major (`y * width + x`), `f32::INFINITY` for blocked or unreachable cells.
    dist: Box<[f32]>,
}

impl std::fmt::Debug for DistanceField {
    // The derived impl would print every cell.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DistanceField")
            .field("target", &self.target)
            .field("width", &self.width)
            .field("height", &self.height)
            .field("conn", &self.conn)
            .finish_non_exhaustive()
    }
}

impl DistanceField {
    /// Computes the field of `target` on `layout`, or `None` if `target` is outside the grid or
    /// blocked.
    pub fn compute(layout: &Layout, target: Cell, conn: Connectivity) -> Option<DistanceField> {
        Self::compute_on(&OpenGrid::new(layout), target, conn)
    }

    /// [`DistanceField::compute`] on a prepared grid, so that [`crate::GridNav`] pads the
    /// layout once instead of once per field.
    pub(crate) fn compute_on(
        grid: &OpenGrid,
        target: Cell,
        conn: Connectivity,
    ) -> Option<DistanceField> {
        let t = grid.passable_index(target)?;
        let dist = match conn {
            Connectivity::Four => bfs(grid, t),
            Connectivity::Eight => dijkstra8(grid, t),
        };
        Some(DistanceField { target, width: grid.width(), height: grid.height(), conn, dist })
    }

    /// The cell this field measures distances to.
    pub fn target(&self) -> Cell {
        self.target
    }

    /// The connectivity the field was computed with.
    pub fn connectivity(&self) -> Connectivity {
        self.conn
    }

    /// Shortest distance between `cell` and the target in cells, or `None` if `cell` is outside
    /// the grid, blocked, or not connected to the target.
    #[inline]
    pub fn get(&self, cell: Cell) -> Option<f64> {
        if cell.x >= self.width || cell.y >= self.height {
            return None;
        }
        let d = self.dist[cell.y as usize * self.width as usize + cell.x as usize];
        (d != f32::INFINITY).then_some(f64::from(d))
    }

    /// A shortest path from `from` to the target, both ends included (`[from]` when `from` is
    /// the target), or `None` when [`get`](Self::get) is `None`.
    ///
    /// The path follows the field downhill: from each cell it steps to the neighbour `n`
    /// (under the field's connectivity, diagonals only between two passable orthogonal cells)
    /// that minimises `distance(n) + step cost`. Ties are broken deterministically:
    /// 1. keep the direction of the previous step if it is among the tied (fewer turns);
    /// 2. otherwise the first tied move in the order left, right, up, down, up-left,
    ///    up-right, down-left, down-right.
    ///
    /// For `Four` ties are exact. For `Eight`, candidates within a relative 2.5e-7 of the best
    /// count as tied, so that the `f32` rounding of the stored values does not decide between
    /// equally short paths; the path length then matches [`get`](Self::get) up to that
    /// rounding.
    pub fn path_from(&self, from: Cell) -> Option<Vec<Cell>> {
        let mut d = self.get(from)?;
        let mut path = Vec::with_capacity(d as usize + 1);
        path.push(from);
        let mut cur = from;
        let mut prev_move: Option<usize> = None;
        let moves = self.conn.moves();
        // Candidate steps of the current cell: (move index, cell, distance + step cost).
        let mut candidates: Vec<(usize, Cell, f64)> = Vec::with_capacity(moves.len());
        while cur != self.target {
            candidates.clear();
            for (k, &(dx, dy, cost)) in moves.iter().enumerate() {
                let Some(next) = self.step(cur, dx, dy) else { continue };
                let Some(nd) = self.get(next) else { continue };
                // Strictly downhill only: this is what guarantees termination even if the
                // rounded values of an `Eight` field were inconsistent.
                if nd >= d {
                    continue;
                }
                // Corner cutting: next to a reachable cell, "passable" and "has a finite
                // distance" coincide, so the field alone decides whether a diagonal is allowed.
                if dx != 0 && dy != 0 {
                    let sides = [self.step(cur, dx, 0), self.step(cur, 0, dy)];
                    if sides.iter().any(|s| s.and_then(|s| self.get(s)).is_none()) {
                        continue;
                    }
                }
                candidates.push((k, next, nd + cost));
            }
            let best = candidates.iter().map(|c| c.2).fold(f64::INFINITY, f64::min);
            let tolerance = match self.conn {
                Connectivity::Four => 0.0,
                Connectivity::Eight => d * EIGHT_TIE_TOLERANCE,
            };
            let mut tied = candidates.iter().filter(|c| c.2 <= best + tolerance);
            let &(k, next, _) = match prev_move {
                Some(p) => tied.clone().find(|c| c.0 == p).or_else(|| tied.next()),
                None => tied.next(),
            }?;
            prev_move = Some(k);
            cur = next;
            d = self.get(next)?;
            path.push(next);
        }
        Some(path)
    }

    /// Heap memory of the field plus its header, in bytes (what the cache budget counts).
    pub fn bytes(&self) -> usize {
        Self::bytes_for(self.width, self.height)
    }

    /// [`bytes`](Self::bytes) of a field of a `width × height` layout, known before computing
    /// one.
    pub(crate) fn bytes_for(width: u32, height: u32) -> usize {
        std::mem::size_of::<Self>() + width as usize * height as usize * std::mem::size_of::<f32>()
    }

    /// The neighbour of `cell` at offset `(dx, dy)`, or `None` if it falls outside the grid.
    fn step(&self, cell: Cell, dx: i32, dy: i32) -> Option<Cell> {
        let x = cell.x.checked_add_signed(dx).filter(|&x| x < self.width)?;
        let y = cell.y.checked_add_signed(dy).filter(|&y| y < self.height)?;
        Some(Cell::new(x, y))
    }
}

/// Breadth-first search from padded index `target` with unit costs: the hot path.
fn bfs(grid: &OpenGrid, target: usize) -> Box<[f32]> {
    const UNSEEN: u32 = u32::MAX;
    // Blocked and border cells look "already seen", so the inner loop needs one load and one
    // compare per neighbour and no separate passability lookup.
    const WALL: u32 = u32::MAX - 1;
    let stride = grid.stride();
    let mut dist: Vec<u32> =
        grid.open().iter().map(|&open| if open { UNSEEN } else { WALL }).collect();
    // A plain vector used as a FIFO: every cell enters at most once, so it never needs to
    // wrap around and `head` just walks forward.
    let mut queue: Vec<u32> = Vec::with_capacity(dist.len());
    dist[target] = 0;
    queue.push(target as u32);
    let mut head = 0;
    while let Some(&i) = queue.get(head) {
        head += 1;
        let i = i as usize;
        let d = dist[i] + 1;
        // In range: `i` is an interior cell of the padded grid.
        for j in [i - 1, i + 1, i - stride, i + stride] {
            if dist[j] == UNSEEN {
                dist[j] = d;
                queue.push(j as u32);
            }
        }
    }
    grid.unpad(&dist, |d| if d >= WALL { f32::INFINITY } else { d as f32 })
}

/// Dijkstra from padded index `target` on the 8-connected grid without corner cutting.
fn dijkstra8(grid: &OpenGrid, target: usize) -> Box<[f32]> {
    let stride = grid.stride() as isize;
    let open = grid.open();
    // (index offset, cost, offsets of the two orthogonal cells a diagonal passes between).
    let mut steps: Vec<(isize, f64, [isize; 2])> = Vec::with_capacity(8);
    for &(dx, dy, cost) in Connectivity::Eight.moves() {
        let (dx, dy) = (dx as isize, dy as isize);
        // Straight moves repeat their own offset as "sides"; that cell is checked anyway.
        let sides = if dx != 0 && dy != 0 { [dx, dy * stride] } else { [dx + dy * stride; 2] };
        steps.push((dx + dy * stride, cost, sides));
    }
    // Accumulate in f64 so long paths do not drift; round to f32 only when storing.
    let mut dist = vec![f64::INFINITY; open.len()];
    // Non-negative f64s order like their bit patterns, which gives an `Ord` key for free;
    // the index makes the pop order (and so the result) fully deterministic.
    let mut heap: BinaryHeap<Reverse<(u64, u32)>> = BinaryHeap::new();
    dist[target] = 0.0;
    heap.push(Reverse((0f64.to_bits(), target as u32)));
    while let Some(Reverse((bits, i))) = heap.pop() {
        let i = i as usize;
        let d = f64::from_bits(bits);
        if d > dist[i] {
            continue; // stale entry: `i` was settled with a shorter distance
        }
        for &(offset, cost, [a, b]) in &steps {
            // In range: `i` is interior and all offsets are within one cell.
            let j = i.wrapping_add_signed(offset);
            if !open[j] || !open[i.wrapping_add_signed(a)] || !open[i.wrapping_add_signed(b)] {
                continue;
            }
            let nd = d + cost;
            if nd < dist[j] {
                dist[j] = nd;
                heap.push(Reverse((nd.to_bits(), j as u32)));
            }
        }
    }
    grid.unpad(&dist, |d| d as f32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{Case, assert_valid_path, grid};

    const S2: f64 = std::f64::consts::SQRT_2;

    const CASES: &[Case] = &[
        // Around a wall: 1 up, 4 across, 1 down; corner cutting would allow 2 + 2√2.
        (&[".....", ".###.", "....."], Connectivity::Four, (0, 1), (4, 1), Some(6.0)),
        (&[".....", ".###.", "....."], Connectivity::Eight, (0, 1), (4, 1), Some(6.0)),
        // Open floor.
        (&["...", "...", "..."], Connectivity::Four, (0, 0), (2, 2), Some(4.0)),
        (&["...", "...", "..."], Connectivity::Eight, (0, 0), (2, 2), Some(2.0 * S2)),
        (&["....", "...."], Connectivity::Eight, (0, 0), (3, 1), Some(2.0 + S2)),
        // A diagonal past one blocked corner is not allowed, either way round.
        (&[".#", ".."], Connectivity::Eight, (0, 0), (1, 1), Some(2.0)),
        (&["#.", ".."], Connectivity::Eight, (0, 1), (1, 0), Some(2.0)),
        (&["..", ".#"], Connectivity::Eight, (1, 0), (0, 1), Some(2.0)),
        (&["..", ".."], Connectivity::Eight, (1, 0), (0, 1), Some(S2)),
        // Two blocked corners: no way through at all.
        (&[".#", "#."], Connectivity::Eight, (0, 0), (1, 1), None),
        (&[".#", "#."], Connectivity::Four, (0, 0), (1, 1), None),
        // A corridor with a detour.
        (&["#....", "#.##.", "...#.", "##.#."], Connectivity::Four, (0, 2), (4, 3), Some(9.0)),
        // Separate regions.
        (&["..#..", "..#.."], Connectivity::Four, (0, 0), (4, 1), None),
        (&["..#..", "..#.."], Connectivity::Eight, (0, 0), (4, 1), None),
        // Same cell.
        (&["..", ".."], Connectivity::Four, (1, 1), (1, 1), Some(0.0)),
        (&["..", ".."], Connectivity::Eight, (0, 1), (0, 1), Some(0.0)),
        (&["."], Connectivity::Eight, (0, 0), (0, 0), Some(0.0)),
        // Blocked source.
        (&["..#", "..."], Connectivity::Four, (2, 0), (0, 0), None),
        // Sources outside the grid.
        (&["..#", "..."], Connectivity::Four, (3, 0), (0, 0), None),
        (&["..#", "..."], Connectivity::Eight, (0, 2), (0, 0), None),
        (&["..#", "..."], Connectivity::Eight, (u32::MAX, u32::MAX), (0, 0), None),
    ];

    #[test]
    fn known_distances_and_paths() {
        for &(rows, conn, (fx, fy), (tx, ty), expected) in CASES {
            let layout = grid(rows);
            let (from, to) = (Cell::new(fx, fy), Cell::new(tx, ty));
            let field = DistanceField::compute(&layout, to, conn).unwrap();
            assert_eq!(field.target(), to);
            assert_eq!(field.connectivity(), conn);
            let got = field.get(from);
            match (got, expected) {
                (Some(g), Some(e)) => assert!((g - e).abs() < 1e-6, "{rows:?} {conn:?}: {g}≠{e}"),
                _ => assert_eq!(got, expected, "{rows:?} {conn:?} {from}→{to}"),
            }
            let path = field.path_from(from);
            assert_eq!(path.is_some(), expected.is_some());
            if let (Some(path), Some(e)) = (path, expected) {
                assert_valid_path(&layout, conn, &path, from, to, e);
            }
            if from == to {
                assert_eq!(field.path_from(from), Some(vec![from]));
            }
        }
    }

    #[test]
    fn blocked_or_outside_target_has_no_field() {
        let layout = grid(&["..#", "..."]);
        for conn in [Connectivity::Four, Connectivity::Eight] {
            for target in [Cell::new(2, 0), Cell::new(3, 0), Cell::new(0, 2)] {
                assert!(DistanceField::compute(&layout, target, conn).is_none());
            }
        }
    }

    #[test]
    fn whole_field_matches_hand_computed_values() {
        let layout = grid(&["...#", ".#..", "...#"]);
        let field = DistanceField::compute(&layout, Cell::new(0, 0), Connectivity::Four).unwrap();
        let inf = None;
        let expected = [
            [Some(0.0), Some(1.0), Some(2.0), inf],
            [Some(1.0), inf, Some(3.0), Some(4.0)],
            [Some(2.0), Some(3.0), Some(4.0), inf],
        ];
        for (y, row) in expected.iter().enumerate() {
            for (x, &e) in row.iter().enumerate() {
                assert_eq!(field.get(Cell::new(x as u32, y as u32)), e, "({x}, {y})");
            }
        }
        let eight = DistanceField::compute(&layout, Cell::new(0, 0), Connectivity::Eight).unwrap();
        // (2, 2): (0,0)→(0,1)→(0,2)→(1,2)→(2,2) is 4; no diagonal avoids the blocked (1, 1).
        assert_eq!(eight.get(Cell::new(2, 2)), Some(4.0));
        // (3, 1): the diagonals into it would pass the blocked (3, 0) or (3, 2), so it is
        // reached straight from (2, 1) at 3 + 1.
        assert_eq!(eight.get(Cell::new(3, 1)), Some(4.0));
    }

    #[test]
    fn tie_breaking_is_documented_order_and_keeps_direction() {
        let layout = grid(&["...", "...", "..."]);
        let field = DistanceField::compute(&layout, Cell::new(2, 2), Connectivity::Four).unwrap();
        // From (0, 0) right and down tie; "right" comes first, then the direction is kept.
        let path = field.path_from(Cell::new(0, 0)).unwrap();
        let cells: Vec<_> = [(0, 0), (1, 0), (2, 0), (2, 1), (2, 2)]
            .iter()
            .map(|&(x, y)| Cell::new(x, y))
            .collect();
        assert_eq!(path, cells);
        // Deterministic: the same query gives the same path.
        assert_eq!(field.path_from(Cell::new(0, 0)).unwrap(), cells);

        let open = grid(&[".....", "....."]);
        let field = DistanceField::compute(&open, Cell::new(4, 1), Connectivity::Eight).unwrap();
        // One diagonal and three straight steps in some order; straight first, then kept.
        let path = field.path_from(Cell::new(0, 0)).unwrap();
        let cells: Vec<_> = [(0, 0), (1, 0), (2, 0), (3, 0), (4, 1)]
            .iter()
            .map(|&(x, y)| Cell::new(x, y))
            .collect();
        assert_eq!(path, cells);
    }

    #[test]
    fn four_distances_are_integers_and_bytes_are_compact() {
        let layout = grid(&["........", ".##.##..", "........", "#.####.#"]);
        let field = DistanceField::compute(&layout, Cell::new(3, 3), Connectivity::Four);
        assert!(field.is_none(), "(3, 3) is blocked");
        let field = DistanceField::compute(&layout, Cell::new(6, 3), Connectivity::Four).unwrap();
        for y in 0..4 {
            for x in 0..8 {
                if let Some(d) = field.get(Cell::new(x, y)) {
                    assert_eq!(d, d.round());
                }
            }
        }
        assert_eq!(field.bytes(), std::mem::size_of::<DistanceField>() + 32 * 4);
        assert!(format!("{field:?}").contains("target"));
    }
}
