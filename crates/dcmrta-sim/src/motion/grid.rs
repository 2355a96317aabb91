//! Robots bucketed by where their centre is, in square buckets of a few layout cells, rebuilt
//! from the positions after every move, so that a robot's neighbours (idle robots making way,
//! overlap counting) are found in a few buckets instead of among every robot. A bucket's side
//! is chosen from the layout's area and the robot count, about four cells per robot: fine
//! enough that a search looks at few robots, coarse enough that a rebuild, which visits every
//! bucket, costs little beside the robots themselves (a 256 × 256 layout in one-cell buckets
//! would cost 65 536 visits a step for 1 000 robots).
//!
//! Written here rather than taken from a spatial-index crate: one counting sort into two flat
//! arrays (no hashing, and no allocation once the arrays have their size), and a search is one
//! contiguous slice per row of buckets.

use dcmrta_orca::Vector;

/// Robot indices by bucket; see the module docs.
#[derive(Debug, Default)]
pub(super) struct CellGrid {
    /// Cells along a bucket's side.
    side: usize,
    /// Buckets across and down.
    width: usize,
    height: usize,
    /// The robots of row-major bucket `b` are `items[starts[b]..starts[b + 1]]`.
    starts: Vec<u32>,
    /// Robot indices by bucket, ascending within a bucket.
    items: Vec<u32>,
    /// Each robot's bucket, by robot index (scratch of [`CellGrid::rebuild`]).
    buckets: Vec<u32>,
}

impl CellGrid {
    /// An empty grid over a layout of `width` × `height` cells for `robots` robots.
    pub fn new(width: u32, height: u32, robots: usize) -> Self {
        let (width, height) = (width.max(1) as usize, height.max(1) as usize);
        let per_bucket = (width * height) as f64 / (4 * robots.max(1)) as f64;
        let side = (per_bucket.sqrt().floor() as usize).max(1);
        let (width, height) = (width.div_ceil(side), height.div_ceil(side));
        CellGrid { side, width, height, starts: vec![0; width * height + 1], ..Self::default() }
    }

    /// The bucket column and row of `p`, clamped onto the grid: a centre outside it (a robot
    /// brushing the outer wall) counts in the nearest edge bucket. Clamping never moves two
    /// points further apart in buckets, so a search around a point still finds every robot
    /// within its reach.
    fn bucket(&self, p: Vector) -> (usize, usize) {
        // `as` saturates (NaN gives 0), and the clamp keeps the bucket on the grid.
        let at = |v: f64, n: usize| ((v.floor() as i64).max(0) as usize / self.side).min(n - 1);
        (at(p.x, self.width), at(p.y, self.height))
    }

    /// Buckets robots at `positions`, by index.
    pub fn rebuild(&mut self, positions: impl Iterator<Item = Vector>) {
        self.buckets.clear();
        self.starts.fill(0);
        for p in positions {
            let (x, y) = self.bucket(p);
            let b = y * self.width + x;
            self.buckets.push(b as u32);
            self.starts[b + 1] += 1;
        }
        for c in 1..self.starts.len() {
            self.starts[c] += self.starts[c - 1];
        }
        self.items.clear();
        self.items.resize(self.buckets.len(), 0);
        // `starts[b]` is bucket b's next free slot while filling, then shifted back.
        for (i, &b) in self.buckets.iter().enumerate() {
            let slot = &mut self.starts[b as usize];
            self.items[*slot as usize] = i as u32;
            *slot += 1;
        }
        for c in (1..self.starts.len()).rev() {
            self.starts[c] = self.starts[c - 1];
        }
        self.starts[0] = 0;
    }

    /// Every robot whose centre is within `reach` cells of `p` on both axes, and some
    /// further (those in the same buckets), each once, in no particular order.
    pub fn near(&self, p: Vector, reach: f64) -> impl Iterator<Item = usize> + '_ {
        let (x, y) = self.bucket(p);
        // Centres less than `reach` apart on an axis lie in cells at most ⌈reach⌉ apart, so in
        // buckets at most ⌈⌈reach⌉ / side⌉ apart.
        let cells = reach.max(0.0).ceil() as usize;
        let span = cells.div_ceil(self.side);
        let (x0, x1) = (x.saturating_sub(span), (x + span).min(self.width - 1));
        let rows = y.saturating_sub(span)..=(y + span).min(self.height - 1);
        rows.flat_map(move |row| {
            let (from, to) = (row * self.width + x0, row * self.width + x1 + 1);
            self.items[self.starts[from] as usize..self.starts[to] as usize].iter()
        })
        .map(|&i| i as usize)
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;

    proptest! {
        /// A search finds every robot within its reach on both axes, each once, whatever the
        /// layout's size, the robot count (so the bucket side) and the points (on, beside and
        /// off the layout).
        #[test]
        fn near_finds_every_robot_within_reach(
            (width, height) in (1u32..40, 1u32..40),
            points in prop::collection::vec((-2.0f64..42.0, -2.0f64..42.0), 1..60),
            robots in 1usize..100,
            reach in 0.0f64..3.5,
        ) {
            let mut grid = CellGrid::new(width, height, robots);
            let positions: Vec<Vector> = points.iter().map(|&(x, y)| Vector::new(x, y)).collect();
            grid.rebuild(positions.iter().copied());
            for &p in &positions {
                let mut found: Vec<usize> = grid.near(p, reach).collect();
                found.sort_unstable();
                let unique = found.len();
                found.dedup();
                prop_assert_eq!(found.len(), unique, "a robot found twice");
                for (j, q) in positions.iter().enumerate() {
                    if (q.x - p.x).abs() < reach && (q.y - p.y).abs() < reach {
                        prop_assert!(found.binary_search(&j).is_ok(), "robot {} at {:?} missed", j, q);
                    }
                }
            }
        }
    }

    /// Rebuilding with fewer robots forgets the others.
    #[test]
    fn a_rebuild_replaces_the_robots() {
        let mut grid = CellGrid::new(64, 64, 64);
        assert_eq!(grid.side, 4);
        grid.rebuild([Vector::new(0.5, 0.5), Vector::new(1.5, 0.5)].into_iter());
        assert_eq!(grid.near(Vector::new(0.5, 0.5), 1.0).count(), 2);
        grid.rebuild([Vector::new(60.5, 60.5)].into_iter());
        assert_eq!(grid.near(Vector::new(0.5, 0.5), 1.0).count(), 0);
        assert_eq!(grid.near(Vector::new(63.2, 63.9), 0.5).collect::<Vec<_>>(), vec![0]);
    }
}
