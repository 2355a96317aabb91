//! Collision counting: robot pairs whose disks overlap and robots that penetrate a wall, by
//! more than 1% of the radius, each counted once per contiguous interval.

use std::collections::{HashMap, HashSet};

use super::mover::Mover;
use super::paths::{Site, wall_clearance};
use crate::report::MotionStats;

/// What the counting carries from one step to the next.
pub(super) struct Collisions {
    /// Robots by the cell their centre is in, reused between steps.
    buckets: HashMap<(i64, i64), Vec<usize>>,
    /// Robot pairs `(i, j)`, `i < j`, overlapping at the last count.
    overlapping: HashSet<(usize, usize)>,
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
        Self {
            buckets: HashMap::new(),
            overlapping: HashSet::new(),
            in_wall: vec![false; robots],
            record,
            started: Vec::new(),
        }
    }

    /// Counts into `stats` the robot–robot overlaps and wall penetrations deeper than 1% of
    /// the radius that have started since the last count.
    pub fn count(&mut self, site: Site<'_>, movers: &[Mover], stats: &mut MotionStats) {
        let r = site.motion.agent.radius;
        let slack = 0.01 * r;
        let now_overlapping = self.overlaps(movers, r, slack, stats);
        let started = now_overlapping.difference(&self.overlapping);
        stats.robot_collisions += started.clone().count() as u64;
        if self.record {
            let mut pairs: Vec<(u32, u32)> = started.map(|&(i, j)| (i as u32, j as u32)).collect();
            pairs.sort_unstable();
            self.started.extend(pairs);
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

    /// The robot pairs overlapping by more than `slack` now; the deepest overlap goes into
    /// `stats`.
    fn overlaps(
        &mut self,
        movers: &[Mover],
        r: f64,
        slack: f64,
        stats: &mut MotionStats,
    ) -> HashSet<(usize, usize)> {
        for list in self.buckets.values_mut() {
            list.clear();
        }
        for (i, m) in movers.iter().enumerate() {
            self.buckets
                .entry((m.pos.x.floor() as i64, m.pos.y.floor() as i64))
                .or_default()
                .push(i);
        }
        let mut now_overlapping = HashSet::new();
        for (i, m) in movers.iter().enumerate() {
            let (bx, by) = (m.pos.x.floor() as i64, m.pos.y.floor() as i64);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let Some(list) = self.buckets.get(&(bx + dx, by + dy)) else { continue };
                    for &j in list {
                        if j <= i {
                            continue;
                        }
                        let depth = 2.0 * r - (movers[j].pos - m.pos).norm();
                        if depth > slack {
                            stats.max_overlap = stats.max_overlap.max(depth / r);
                            now_overlapping.insert((i, j));
                        }
                    }
                }
            }
        }
        now_overlapping
    }

    /// The pairs that started overlapping since the last call (empty unless recording).
    pub fn take_started(&mut self) -> Vec<(u32, u32)> {
        std::mem::take(&mut self.started)
    }
}
