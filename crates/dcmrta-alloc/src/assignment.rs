//! Min-cost assignment of every row to a distinct column, kept with its dual potentials so
//! that the optimum *without one column* costs one augmenting path instead of a new solve.
//!
//! Written by hand because the look-ahead needs exactly that re-optimisation: `pathfinding`'s
//! `kuhn_munkres` (the reference this module is tested against) returns the matching but not
//! its potentials, so every "the free robot takes task t" was a fresh `O(r²·n)` solve; here
//! one solve and at most `r` augmentations of `O(r·n)` answer all `n` of them.
//!
//! The method is the shortest-augmenting-path Hungarian algorithm with potentials `u` (rows)
//! and `v` (columns). Its invariants after every row it adds: `u[i] + v[j] ≤ cost(i, j)` for all
//! pairs, equality on matched pairs, `v[j] ≤ 0`, and `v[j] = 0` for every unmatched column: the
//! dual certificate of optimality of a rows-into-columns matching. Removing a column keeps all
//! of them for the rest; unmatching its row and adding that row back by one more augmentation
//! (which never uses the removed column) restores a certified optimum.

/// Larger than any reduced cost of the costs this module is given (each below 2⁶⁰).
const INF: i64 = i64::MAX / 4;

/// An optimal assignment of the `rows` rows of a row-major cost matrix to distinct columns
/// (`rows ≤ cols`).
#[derive(Debug, Clone)]
pub(crate) struct Assignment<'a> {
    costs: &'a [i64],
    cols: usize,
    /// Row potentials, index 1..=rows (0 is the search's root).
    u: Vec<i64>,
    /// Column potentials, index 1..=cols (0 is the search's root).
    v: Vec<i64>,
    /// `row_of[j]`: the row (1-based) matched to column `j` (1-based), 0 for none.
    row_of: Vec<usize>,
    /// The optimal total cost.
    total: i64,
}

impl<'a> Assignment<'a> {
    /// Solves the assignment of `rows` rows of `costs` (`rows × cols`, row-major), or gives up
    /// with `None` when `stop()` says so (asked before each row). Panics if `rows > cols` or
    /// the matrix has another size: callers build both from one queue.
    pub(crate) fn solve(
        costs: &'a [i64],
        rows: usize,
        cols: usize,
        stop: &dyn Fn() -> bool,
    ) -> Option<Self> {
        assert!(rows <= cols && costs.len() == rows * cols, "{rows} x {cols} with {}", costs.len());
        let mut a = Self {
            costs,
            cols,
            u: vec![0; rows + 1],
            v: vec![0; cols + 1],
            row_of: vec![0; cols + 1],
            total: 0,
        };
        for row in 1..=rows {
            if stop() {
                return None;
            }
            a.add_row(row, None);
        }
        a.total = a.matched_cost();
        Some(a)
    }

    /// The total cost of the optimal assignment.
    pub(crate) fn total(&self) -> i64 {
        self.total
    }

    fn matched_cost(&self) -> i64 {
        (1..=self.cols).filter(|&j| self.row_of[j] != 0).map(|j| self.cost(self.row_of[j], j)).sum()
    }

    /// The total cost of the optimal assignment of the same rows when column `col` (0-based)
    /// may not be used. Needs `rows < cols`.
    pub(crate) fn total_without(&self, col: usize) -> i64 {
        let j = col + 1;
        let row = self.row_of[j];
        if row == 0 {
            // Removing a column nobody uses cannot make the optimum cheaper, and it is still
            // feasible.
            return self.total();
        }
        let mut rest = self.clone();
        rest.row_of[j] = 0;
        rest.add_row(row, Some(j));
        rest.matched_cost()
    }

    fn cost(&self, row: usize, col: usize) -> i64 {
        self.costs[(row - 1) * self.cols + (col - 1)]
    }

    /// Matches the unmatched `row` by a shortest augmenting path in reduced costs, never
    /// through column `banned`, and updates the potentials.
    fn add_row(&mut self, row: usize, banned: Option<usize>) {
        let m = self.cols;
        let mut min_reduced = vec![INF; m + 1];
        let mut visited = vec![false; m + 1];
        let mut came_from = vec![0usize; m + 1];
        if let Some(b) = banned {
            // Never entered, never updated.
            visited[b] = true;
        }
        self.row_of[0] = row;
        let mut j0 = 0;
        loop {
            visited[j0] = true;
            let i0 = self.row_of[j0];
            let (mut delta, mut j1) = (INF, 0);
            for j in 1..=m {
                if visited[j] {
                    continue;
                }
                let reduced = self.cost(i0, j) - self.u[i0] - self.v[j];
                if reduced < min_reduced[j] {
                    min_reduced[j] = reduced;
                    came_from[j] = j0;
                }
                if min_reduced[j] < delta {
                    delta = min_reduced[j];
                    j1 = j;
                }
            }
            assert!(j1 != 0, "no free column left for row {row}");
            for j in 0..=m {
                if Some(j) == banned {
                    continue;
                }
                if visited[j] {
                    self.u[self.row_of[j]] += delta;
                    self.v[j] -= delta;
                } else {
                    min_reduced[j] -= delta;
                }
            }
            j0 = j1;
            if self.row_of[j0] == 0 {
                break;
            }
        }
        // Flip the path back to the root.
        while j0 != 0 {
            let j1 = came_from[j0];
            self.row_of[j0] = self.row_of[j1];
            j0 = j1;
        }
        self.row_of[0] = 0;
    }
}

#[cfg(test)]
mod tests {
    use pathfinding::kuhn_munkres::kuhn_munkres_min;
    use pathfinding::matrix::Matrix;
    use proptest::prelude::*;

    use super::*;

    fn reference(costs: &[i64], rows: usize, cols: usize, without: Option<usize>) -> i64 {
        if rows == 0 {
            return 0;
        }
        let keep: Vec<usize> = (0..cols).filter(|&c| Some(c) != without).collect();
        let m = Matrix::from_rows(
            (0..rows).map(|r| keep.iter().map(|&c| costs[r * cols + c]).collect::<Vec<_>>()),
        )
        .unwrap();
        kuhn_munkres_min(&m).0
    }

    /// Hand-checked: rows {0: [4, 1, 3], 1: [2, 0, 5]}. Best: 0→1 (1), 1→0 (2) = 3. Without
    /// column 1: 0→2 (3) + 1→0 (2) = 5. Without column 0: 0→1 (1) + 1→2 (5) = 6, or
    /// 0→2 (3) + 1→1 (0) = 3. Without column 2: 3.
    #[test]
    fn a_hand_checked_matrix() {
        let costs = [4, 1, 3, 2, 0, 5];
        let a = Assignment::solve(&costs, 2, 3, &|| false).unwrap();
        assert_eq!(a.total(), 3);
        assert_eq!([0, 1, 2].map(|c| a.total_without(c)), [3, 5, 3]);
    }

    #[test]
    fn a_stop_gives_up() {
        assert!(Assignment::solve(&[1, 2], 1, 2, &|| true).is_none());
    }

    #[test]
    fn no_rows_cost_nothing() {
        let a = Assignment::solve(&[], 0, 4, &|| false).unwrap();
        assert_eq!((a.total(), a.total_without(2)), (0, 0));
    }

    proptest! {
        /// Every total, and every total without one column, equals a fresh Kuhn–Munkres solve
        /// (with costs as the look-ahead makes them: some pairs unreachable at 2⁴⁰).
        #[test]
        fn equals_fresh_solves(
            rows in 0usize..7,
            extra in 1usize..4,
            seed in proptest::collection::vec((0i64..50_000, 0u8..10), 60),
        ) {
            let cols = rows + extra;
            let costs: Vec<i64> = seed
                .iter()
                .cycle()
                .take(rows * cols)
                .map(|&(c, u)| if u == 0 { 1 << 40 } else { c })
                .collect();
            let a = Assignment::solve(&costs, rows, cols, &|| false).unwrap();
            prop_assert_eq!(a.total(), reference(&costs, rows, cols, None));
            for col in 0..cols {
                prop_assert_eq!(a.total_without(col), reference(&costs, rows, cols, Some(col)));
            }
        }
    }
}
