//! Each agent's candidate list: the agents that were within a margin of its neighbour reach
//! when the list was made, so that the steps after can find RVO2's neighbours among them
//! instead of searching the k-d tree again (a Verlet list, as molecular dynamics keeps one).
//!
//! RVO2's neighbour search keeps the `max_neighbors` agents first in the order (squared
//! distance, order of the tree's traversal) among those closer than `neighbor_dist`. A list
//! made when the simulator had travelled `S₀` holds every agent within `radius` of the agent
//! then. If every agent has since moved at most `S − S₀` (the simulator's `travelled`, which
//! adds up the largest move of each step), an agent missing from the list is now at least
//! `safe = radius − 2(S − S₀)` away. So when the list yields a selection whose furthest
//! member (or `neighbor_dist`, when the selection is not full) is closer than `safe`, the
//! selection is RVO2's exactly; otherwise the caller searches the tree and makes a new list.
//! Equal distances are ordered as RVO2's traversal visits them
//! ([`AgentTree::visits_first`]), so the selection agrees with RVO2 even then.

use crate::kdtree::{AgentTree, insert_neighbor};
use crate::math::{Real, Vector, abs_sq, sqr};

/// A list is made this many of the agent's longest steps (`max_speed · time_step`, it and a
/// neighbour approaching each other) wider than its reach: wider lists last more steps and
/// cost more to scan.
const MARGIN_STEPS: Real = 6.0;

/// Relative slack on the comparisons that decide whether a list's selection is exact: the
/// distances are rounded by a few ulps, far less than this.
const SLACK: Real = 1e-9;

/// One agent's candidate list.
#[derive(Clone, Debug)]
pub(crate) struct Candidates {
    /// How far (squared) its neighbours reached in the step before, widened by twice a
    /// step's travel; infinite when fewer than `max_neighbors` were found. A new list is made
    /// this wide plus the margin (see `compute_new_velocity`).
    pub reach_sq: Real,
    /// Agent indices within `radius` of the agent when the list was made.
    list: Vec<usize>,
    radius: Real,
    /// The simulator's `travelled` when the list was made.
    made_at: Real,
    /// The simulator's epoch when the list was made; a list of another epoch is unusable
    /// (agents were added or moved by hand since).
    epoch: u64,
}

impl Default for Candidates {
    fn default() -> Self {
        Candidates {
            reach_sq: Real::INFINITY,
            list: Vec::new(),
            radius: 0.0,
            made_at: 0.0,
            epoch: u64::MAX,
        }
    }
}

/// What a list's check needs from the simulator.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Motion {
    /// The sum over all steps of the largest distance any agent moved in the step.
    pub travelled: Real,
    /// Bumped when agents are added or moved by hand.
    pub epoch: u64,
}

impl Candidates {
    /// Forgets the list (the next step searches the tree), keeping its capacity.
    #[cfg(test)]
    pub(crate) fn forget(&mut self) {
        self.epoch = u64::MAX;
    }

    /// Fills `out` (empty) with RVO2's neighbours of the agent at `position` from the list,
    /// as `(squared distance, tree slot)` sorted as RVO2 sorts them, and returns true; or
    /// returns false (with `out` in any state) when the list cannot guarantee them.
    pub(crate) fn select(
        &self,
        tree: &AgentTree,
        motion: Motion,
        position: Vector,
        max_neighbors: usize,
        full_sq: Real,
        out: &mut Vec<(Real, usize)>,
    ) -> bool {
        if self.epoch != motion.epoch {
            return false;
        }
        // NaN or −∞ when a step's move was not finite: the list is then never used.
        let safe = self.radius - 2.0 * (motion.travelled - self.made_at);
        // Far enough from zero that the distances' rounding stays within `SLACK`.
        if safe.is_nan() || safe <= 1e-3 * self.radius {
            return false;
        }
        let safe_sq = sqr(safe) * (1.0 - SLACK);
        let agents = tree.agents();
        // A selection that is not full reaches `neighbor_dist`: the list must cover it.
        let mut range_sq = full_sq;
        for &j in &self.list {
            let slot = tree.slot_of(j);
            let d = abs_sq(position - agents[slot].position);
            if d > range_sq || (d == range_sq && out.len() < max_neighbors) {
                continue;
            }
            let before =
                |e: &(Real, usize)| d < e.0 || (d == e.0 && tree.visits_first(position, slot, e.1));
            if out.len() == max_neighbors && !before(&out[out.len() - 1]) {
                continue;
            }
            insert_neighbor((d, slot), max_neighbors, &mut range_sq, out, before);
        }
        range_sq < safe_sq
    }

    /// Makes a new list for the agent `self_index` at `position` whose neighbours reach
    /// `reach_sq` (the furthest kept one's squared distance, or `neighbor_dist`² when fewer
    /// were found).
    pub(crate) fn make(
        &mut self,
        tree: &AgentTree,
        motion: Motion,
        position: Vector,
        self_index: usize,
        reach_sq: Real,
        longest_step: Real,
    ) {
        self.radius = (reach_sq.sqrt() + MARGIN_STEPS * 2.0 * longest_step) * (1.0 + SLACK);
        self.made_at = motion.travelled;
        self.epoch = motion.epoch;
        self.list.clear();
        tree.collect_within(position, self_index, sqr(self.radius), &mut self.list);
        // Nearest first: the steps after then find them nearly in order, and their
        // selection shifts little.
        let d = |j: usize| abs_sq(position - tree.position_of(j));
        self.list.sort_unstable_by(|&a, &b| d(a).total_cmp(&d(b)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::{Agent, AgentParams};

    fn crowd(shift: impl Fn(usize) -> Vector) -> Vec<Agent> {
        let params = AgentParams {
            neighbor_dist: 3.0,
            max_neighbors: 6,
            time_horizon: 1.0,
            time_horizon_obst: 1.0,
            radius: 0.2,
            max_speed: 1.0,
        };
        // A lattice (equal distances everywhere, so RVO2's order of equal distances decides
        // which neighbours are kept), with a few agents doubled up.
        (0..160)
            .map(|i| {
                let p = Vector::new((i % 16) as Real, (i / 16) as Real);
                let p = if i % 23 == 5 { Vector::new(3.0, 3.0) } else { p };
                Agent::new(p + shift(i), params, Vector::zeros())
            })
            .collect()
    }

    /// A list's selection is RVO2's search's, equal distances in the same order, whenever
    /// it claims to be; right after it is made, and after the agents have moved.
    #[test]
    fn a_list_selects_what_the_tree_search_finds() {
        let before = crowd(|_| Vector::zeros());
        let mut tree = AgentTree::default();
        tree.build(&before);
        let motion = Motion { travelled: 0.0, epoch: 1 };
        let mut lists = vec![Candidates::default(); before.len()];
        for (i, (a, list)) in before.iter().zip(&mut lists).enumerate() {
            let reach = if i % 3 == 0 { 9.0 } else { 1.5 + (i % 5) as Real };
            list.make(&tree, motion, a.position, i, reach, 0.1);
        }
        // Exact moves that keep the lattice's ties, then moves that break some.
        let moves: [&dyn Fn(usize) -> Vector; 3] =
            [&|_| Vector::zeros(), &|_| Vector::new(0.25, -0.5), &|i| {
                Vector::new(0.01 * (i % 7) as Real, -0.02 * (i % 3) as Real)
            }];
        for (m, shift) in moves.iter().enumerate() {
            let after = crowd(shift);
            let moved = (0..after.len()).map(|i| abs_sq(shift(i)).sqrt()).fold(0.0, Real::max);
            let mut tree = AgentTree::default();
            tree.build(&after);
            let motion = Motion { travelled: moved * (1.0 + 1e-9), epoch: 1 };
            let (mut exact, mut listed) = (0, 0);
            for (i, (a, list)) in after.iter().zip(&lists).enumerate() {
                let full_sq = sqr(a.params.neighbor_dist);
                let mut want = Vec::new();
                let mut range_sq = full_sq;
                tree.query(a.position, i, a.params.max_neighbors, &mut range_sq, &mut want);
                let mut got = Vec::new();
                let k = a.params.max_neighbors;
                if list.select(&tree, motion, a.position, k, full_sq, &mut got) {
                    assert_eq!(got, want, "move {m}, agent {i}");
                    listed += 1;
                }
                exact += 1;
            }
            assert!(listed * 2 > exact, "move {m}: only {listed} of {exact} lists were usable");
        }
        // Another epoch: no list is usable.
        let motion = Motion { travelled: 0.0, epoch: 2 };
        let mut out = Vec::new();
        let a = &before[0];
        assert!(!lists[0].select(&tree, motion, a.position, 6, 9.0, &mut out));
    }
}
