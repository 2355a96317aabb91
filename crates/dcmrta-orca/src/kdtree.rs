//! The k-d tree over agent positions that answers "which agents are the
//! `max_neighbors` closest ones within `neighbor_dist`" (RVO2's
//! `KdTree::buildAgentTree` and `queryAgentTreeRecursive`).
//!
//! It is rebuilt at the start of every step. Like RVO2 it partitions a
//! persistent array of agents in place, so the order left by the previous step
//! is the starting order of the next one; this matters for bit-exact
//! reproduction of RVO2's neighbour order when distances tie. Unlike RVO2 the
//! array holds a compact copy of each agent's position, velocity and radius
//! rather than a pointer, so the queries and the ORCA-line construction read
//! neighbours from one contiguous, cache-friendly block.

use crate::agent::Agent;
use crate::math::{Real, Vector, abs_sq, sqr};

/// Largest number of agents in a leaf (RVO2's `MAX_LEAF_SIZE`).
pub(crate) const MAX_LEAF_SIZE: usize = 10;

/// What a neighbour query needs to know about an agent, in tree order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct TreeAgent {
    /// Current position.
    pub position: Vector,
    /// Current velocity (the one other agents reciprocate against).
    pub velocity: Vector,
    /// Disc radius.
    pub radius: Real,
    /// Index of the agent in the simulator.
    pub index: usize,
}

#[derive(Clone, Copy, Debug, Default)]
struct Node {
    begin: usize,
    end: usize,
    left: usize,
    right: usize,
    min_x: Real,
    max_x: Real,
    min_y: Real,
    max_y: Real,
}

/// The agent k-d tree: agents in tree order plus an implicit binary tree over
/// contiguous ranges of them.
#[derive(Clone, Debug, Default)]
pub(crate) struct AgentTree {
    agents: Vec<TreeAgent>,
    nodes: Vec<Node>,
    /// By agent index, its slot in `agents`.
    slots: Vec<usize>,
}

impl AgentTree {
    /// The agents in tree order; neighbour queries return indices into this slice.
    #[inline(always)]
    pub(crate) fn agents(&self) -> &[TreeAgent] {
        &self.agents
    }

    /// Rebuilds the tree from the agents' current state, on the calling thread.
    pub(crate) fn build(&mut self, states: &[Agent]) {
        self.build_with(states, false);
    }

    /// Rebuilds the tree, building the two halves of each of the largest nodes on two
    /// threads of the current rayon pool (`rayon::join`). The subtrees of a node hold disjoint
    /// agents and disjoint nodes, and each is partitioned exactly as [`build`](Self::build)
    /// partitions it, so the tree is the same bit for bit.
    pub(crate) fn build_parallel(&mut self, states: &[Agent]) {
        self.build_with(states, true);
    }

    fn build_with(&mut self, states: &[Agent], parallel: bool) {
        if self.agents.len() < states.len() {
            // Newly added agents join at the end, as in RVO2.
            for (index, s) in states.iter().enumerate().skip(self.agents.len()) {
                self.agents.push(TreeAgent {
                    position: s.position,
                    velocity: s.velocity,
                    radius: s.params.radius,
                    index,
                });
            }
            self.nodes.resize(2 * self.agents.len() - 1, Node::default());
        }
        for a in &mut self.agents {
            let s = &states[a.index];
            a.position = s.position;
            a.velocity = s.velocity;
            a.radius = s.params.radius;
        }
        if !self.agents.is_empty() {
            let n = self.agents.len();
            build_range(&mut self.agents, &mut self.nodes[..2 * n - 1], 0, 0, parallel);
        }
        self.slots.resize(self.agents.len(), 0);
        for (slot, a) in self.agents.iter().enumerate() {
            self.slots[a.index] = slot;
        }
    }

    /// The tree slot of agent `index`.
    #[inline(always)]
    pub(crate) fn slot_of(&self, index: usize) -> usize {
        self.slots[index]
    }

    /// The position of agent `index`.
    #[inline(always)]
    pub(crate) fn position_of(&self, index: usize) -> Vector {
        self.agents[self.slots[index]].position
    }

    /// Whether a query from `p` visits tree slot `a` before slot `b` (RVO2's order among
    /// neighbours at equal distances): at the node where their paths part, the query goes
    /// first to the child whose box is nearer `p`, to the right one when both are as near;
    /// within a leaf, in slot order.
    pub(crate) fn visits_first(&self, p: Vector, a: usize, b: usize) -> bool {
        let mut node = &self.nodes[0];
        while node.end - node.begin > MAX_LEAF_SIZE {
            let (left, right) = (&self.nodes[node.left], &self.nodes[node.right]);
            let (a_left, b_left) = (a < left.end, b < left.end);
            if a_left == b_left {
                node = if a_left { left } else { right };
                continue;
            }
            let left_first = box_dist_sq(left, p) < box_dist_sq(right, p);
            return a_left == left_first;
        }
        a < b
    }

    /// Appends to `out` the index of every agent but `self_index` whose squared distance
    /// from `p` is below `range_sq`, in no particular order.
    pub(crate) fn collect_within(
        &self,
        p: Vector,
        self_index: usize,
        range_sq: Real,
        out: &mut Vec<usize>,
    ) {
        if !self.agents.is_empty() {
            self.collect_recursive(p, self_index, range_sq, out, 0);
        }
    }

    fn collect_recursive(
        &self,
        p: Vector,
        self_index: usize,
        range_sq: Real,
        out: &mut Vec<usize>,
        node: usize,
    ) {
        let n = &self.nodes[node];
        if n.end - n.begin <= MAX_LEAF_SIZE {
            for other in &self.agents[n.begin..n.end] {
                if other.index != self_index && abs_sq(p - other.position) < range_sq {
                    out.push(other.index);
                }
            }
        } else {
            for child in [n.left, n.right] {
                if box_dist_sq(&self.nodes[child], p) < range_sq {
                    self.collect_recursive(p, self_index, range_sq, out, child);
                }
            }
        }
    }

    /// RVO2's `computeAgentNeighbors`: fills `out` with up to `max_neighbors`
    /// `(squared distance, tree slot)` pairs for the agents closest to `position`
    /// with squared distance below `range_sq`, excluding the agent `self_index`,
    /// sorted by increasing distance. `range_sq` shrinks to the distance of the
    /// furthest kept neighbour once `max_neighbors` are found. `out` must be
    /// empty and `max_neighbors` positive.
    pub(crate) fn query(
        &self,
        position: Vector,
        self_index: usize,
        max_neighbors: usize,
        range_sq: &mut Real,
        out: &mut Vec<(Real, usize)>,
    ) {
        debug_assert!(max_neighbors > 0 && out.is_empty());
        if !self.agents.is_empty() {
            self.query_recursive(position, self_index, max_neighbors, range_sq, out, 0);
        }
    }

    fn query_recursive(
        &self,
        p: Vector,
        self_index: usize,
        max_neighbors: usize,
        range_sq: &mut Real,
        out: &mut Vec<(Real, usize)>,
        node: usize,
    ) {
        let n = &self.nodes[node];
        if n.end - n.begin <= MAX_LEAF_SIZE {
            for slot in n.begin..n.end {
                let other = &self.agents[slot];
                if other.index != self_index {
                    insert_agent_neighbor(
                        abs_sq(p - other.position),
                        slot,
                        max_neighbors,
                        range_sq,
                        out,
                    );
                }
            }
        } else {
            let (left, right) = (n.left, n.right);
            let dist_sq_left = box_dist_sq(&self.nodes[left], p);
            let dist_sq_right = box_dist_sq(&self.nodes[right], p);

            // Visit the nearer child first; the range may shrink before the other.
            if dist_sq_left < dist_sq_right {
                if dist_sq_left < *range_sq {
                    self.query_recursive(p, self_index, max_neighbors, range_sq, out, left);
                    if dist_sq_right < *range_sq {
                        self.query_recursive(p, self_index, max_neighbors, range_sq, out, right);
                    }
                }
            } else if dist_sq_right < *range_sq {
                self.query_recursive(p, self_index, max_neighbors, range_sq, out, right);
                if dist_sq_left < *range_sq {
                    self.query_recursive(p, self_index, max_neighbors, range_sq, out, left);
                }
            }
        }
    }
}

/// Squared distance from `p` to the bounding box of `b` (RVO2's `distSqLeft`/`distSqRight`).
#[inline(always)]
fn box_dist_sq(b: &Node, p: Vector) -> Real {
    sqr((b.min_x - p.x).max(0.0))
        + sqr((p.x - b.max_x).max(0.0))
        + sqr((b.min_y - p.y).max(0.0))
        + sqr((p.y - b.max_y).max(0.0))
}

/// RVO2's `insertAgentNeighbor`: keeps the `max_neighbors` closest candidates
/// sorted by distance and tightens the search range once the list is full.
#[inline(always)]
fn insert_agent_neighbor(
    dist_sq: Real,
    slot: usize,
    max_neighbors: usize,
    range_sq: &mut Real,
    out: &mut Vec<(Real, usize)>,
) {
    if dist_sq < *range_sq {
        insert_neighbor((dist_sq, slot), max_neighbors, range_sq, out, |e| dist_sq < e.0);
    }
}

/// Inserts `entry` into `out` (at most `max_neighbors` entries, sorted) after every entry it
/// does not come `before`, dropping the last entry when `out` is full, and sets `range_sq` to
/// the last entry's squared distance once `out` is full. The caller has checked that `entry`
/// belongs in `out`: it is in range, and before the last entry when `out` is full.
#[inline(always)]
pub(crate) fn insert_neighbor(
    entry: (Real, usize),
    max_neighbors: usize,
    range_sq: &mut Real,
    out: &mut Vec<(Real, usize)>,
    before: impl Fn(&(Real, usize)) -> bool,
) {
    if out.len() < max_neighbors {
        out.push(entry);
    }
    let mut i = out.len() - 1;
    while i != 0 && before(&out[i - 1]) {
        out[i] = out[i - 1];
        i -= 1;
    }
    out[i] = entry;
    if out.len() == max_neighbors {
        *range_sq = out[out.len() - 1].0;
    }
}

/// Fewest agents in a node whose two halves [`AgentTree::build_parallel`] builds on two
/// threads: below it a `rayon::join` costs more than the half it hands over. Tests use 16, so
/// that their crowds of tens of agents take the parallel path too.
const PARALLEL_BUILD_MIN: usize = if cfg!(test) { 16 } else { 256 };

/// RVO2's `buildAgentTreeRecursive` over the agents `agents` (tree slots `begin..`) and the
/// nodes `nodes` of their subtree (node `node..`; a subtree of `n` agents has `2n − 1` nodes:
/// the root, then the left subtree's, then the right subtree's). Nodes store absolute slots
/// and node numbers, as the queries read them.
fn build_range(
    agents: &mut [TreeAgent],
    nodes: &mut [Node],
    begin: usize,
    node: usize,
    parallel: bool,
) {
    let len = agents.len();
    let first = agents[0].position;
    let (mut min_x, mut max_x, mut min_y, mut max_y) = (first.x, first.x, first.y, first.y);
    for a in &agents[1..] {
        max_x = max_x.max(a.position.x);
        min_x = min_x.min(a.position.x);
        max_y = max_y.max(a.position.y);
        min_y = min_y.min(a.position.y);
    }
    let n = &mut nodes[0];
    n.begin = begin;
    n.end = begin + len;
    n.min_x = min_x;
    n.max_x = max_x;
    n.min_y = min_y;
    n.max_y = max_y;

    if len > MAX_LEAF_SIZE {
        // Split the longer side of the bounding box at its middle.
        let is_vertical = max_x - min_x > max_y - min_y;
        let split_value = if is_vertical { 0.5 * (max_x + min_x) } else { 0.5 * (max_y + min_y) };
        let coord = |a: &TreeAgent| if is_vertical { a.position.x } else { a.position.y };

        // Hoare-style partition with RVO2's exact swap pattern.
        let mut left = 0;
        let mut right = len;
        while left < right {
            while left < right && coord(&agents[left]) < split_value {
                left += 1;
            }
            while right > left && coord(&agents[right - 1]) >= split_value {
                right -= 1;
            }
            if left < right {
                agents.swap(left, right - 1);
                left += 1;
                right -= 1;
            }
        }

        // Nothing fell below the split value (coincident positions, or a box so
        // thin that the midpoint rounds to its edge): split off one agent.
        if left == 0 {
            left = 1;
        }

        let (left_node, right_node) = (node + 1, node + 2 * left);
        nodes[0].left = left_node;
        nodes[0].right = right_node;
        let (left_agents, right_agents) = agents.split_at_mut(left);
        let (left_nodes, right_nodes) = nodes[1..].split_at_mut(2 * left - 1);
        if parallel && len >= PARALLEL_BUILD_MIN {
            rayon::join(
                || build_range(left_agents, left_nodes, begin, left_node, true),
                || build_range(right_agents, right_nodes, begin + left, right_node, true),
            );
        } else {
            build_range(left_agents, left_nodes, begin, left_node, parallel);
            build_range(right_agents, right_nodes, begin + left, right_node, parallel);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::{Agent, AgentParams};

    fn params() -> AgentParams {
        AgentParams {
            neighbor_dist: 10.0,
            max_neighbors: 10,
            time_horizon: 1.0,
            time_horizon_obst: 1.0,
            radius: 0.5,
            max_speed: 1.0,
        }
    }

    /// A small deterministic scatter of points, with some duplicates.
    fn scatter(n: usize) -> Vec<Agent> {
        let mut state: u64 = 12345;
        (0..n)
            .map(|i| {
                let mut next = || {
                    state =
                        state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    ((state >> 33) as Real / (1u64 << 31) as Real) * 40.0 - 20.0
                };
                let p =
                    if i % 17 == 3 { Vector::new(1.0, 1.0) } else { Vector::new(next(), next()) };
                Agent::new(p, params(), Vector::zeros())
            })
            .collect()
    }

    #[test]
    fn neighbour_queries_match_brute_force() {
        for &n in &[1, 5, 11, 40, 200] {
            let agents = scatter(n);
            let mut tree = AgentTree::default();
            tree.build(&agents);
            for &(k, range) in &[(1usize, 3.0), (4, 6.0), (10, 10.0), (50, 100.0)] {
                for (i, a) in agents.iter().enumerate() {
                    let mut range_sq = range * range;
                    let mut out = Vec::new();
                    tree.query(a.position, i, k, &mut range_sq, &mut out);
                    let got: Vec<Real> = out.iter().map(|&(d, _)| d).collect();
                    let mut want: Vec<Real> = agents
                        .iter()
                        .enumerate()
                        .filter(|&(j, _)| j != i)
                        .map(|(_, b)| abs_sq(a.position - b.position))
                        .filter(|&d| d < range * range)
                        .collect();
                    want.sort_by(Real::total_cmp);
                    want.truncate(k);
                    assert_eq!(got, want, "n={n} k={k} agent {i}");
                    for &(d, slot) in &out {
                        assert_eq!(abs_sq(a.position - tree.agents()[slot].position), d);
                        assert_ne!(tree.agents()[slot].index, i);
                    }
                }
            }
        }
    }

    /// Every slot in the order a query visits them when nothing is pruned.
    fn visit_order(tree: &AgentTree, p: Vector, node: usize, out: &mut Vec<usize>) {
        let n = &tree.nodes[node];
        if n.end - n.begin <= MAX_LEAF_SIZE {
            out.extend(n.begin..n.end);
        } else {
            let (l, r) = (n.left, n.right);
            let left_first = box_dist_sq(&tree.nodes[l], p) < box_dist_sq(&tree.nodes[r], p);
            let (a, b) = if left_first { (l, r) } else { (r, l) };
            visit_order(tree, p, a, out);
            visit_order(tree, p, b, out);
        }
    }

    /// Agents on a lattice (many exactly equal distances), some coincident, and a scatter.
    fn lattice(n: usize) -> Vec<Agent> {
        (0..n)
            .map(|i| {
                let p = Vector::new((i % 9) as Real, (i / 9 % 7) as Real);
                Agent::new(p, params(), Vector::zeros())
            })
            .chain(scatter(40))
            .collect()
    }

    #[test]
    fn visits_first_is_the_order_of_the_query() {
        for agents in [lattice(63), lattice(130), scatter(200)] {
            let mut tree = AgentTree::default();
            tree.build(&agents);
            for q in agents.iter().map(|a| a.position).chain([Vector::new(4.5, 3.0)]) {
                let mut order = Vec::new();
                visit_order(&tree, q, 0, &mut order);
                assert_eq!(order.len(), agents.len());
                let mut rank = vec![0; order.len()];
                for (k, &slot) in order.iter().enumerate() {
                    rank[slot] = k;
                }
                for a in 0..agents.len() {
                    for b in 0..agents.len() {
                        if a != b {
                            let want = rank[a] < rank[b];
                            assert_eq!(tree.visits_first(q, a, b), want, "{q:?}: {a} {b}");
                        }
                    }
                }
                // And RVO2's query keeps equal distances in that order.
                let mut range_sq = Real::INFINITY;
                let mut out = Vec::new();
                tree.query(q, usize::MAX, agents.len(), &mut range_sq, &mut out);
                for w in out.windows(2) {
                    if w[0].0 == w[1].0 {
                        assert!(tree.visits_first(q, w[0].1, w[1].1));
                    }
                }
            }
        }
    }

    #[test]
    fn collect_within_finds_exactly_the_agents_in_range() {
        for agents in [lattice(130), scatter(200)] {
            let mut tree = AgentTree::default();
            tree.build(&agents);
            for (i, a) in agents.iter().enumerate() {
                for range in [0.0, 1.0, 2.5, 30.0] {
                    let mut got = Vec::new();
                    tree.collect_within(a.position, i, range * range, &mut got);
                    got.sort_unstable();
                    let want: Vec<usize> = (0..agents.len())
                        .filter(|&j| j != i)
                        .filter(|&j| abs_sq(a.position - agents[j].position) < range * range)
                        .collect();
                    assert_eq!(got, want, "agent {i}, range {range}");
                    for &j in &got {
                        assert_eq!(tree.position_of(j), agents[j].position);
                    }
                }
            }
        }
    }

    #[test]
    fn rebuild_keeps_every_agent_exactly_once() {
        let mut agents = scatter(57);
        let mut tree = AgentTree::default();
        tree.build(&agents[..30]);
        tree.build(&agents);
        agents[3].position = Vector::new(100.0, -100.0);
        tree.build(&agents);
        let mut seen: Vec<usize> = tree.agents().iter().map(|a| a.index).collect();
        seen.sort_unstable();
        assert_eq!(seen, (0..57).collect::<Vec<_>>());
        let moved = tree.agents().iter().find(|a| a.index == 3).unwrap();
        assert_eq!(moved.position, Vector::new(100.0, -100.0));
    }
}
