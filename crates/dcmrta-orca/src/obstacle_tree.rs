//! The binary space partition over obstacle edges that finds each agent's
//! nearby obstacle edges (RVO2's `KdTree::buildObstacleTree` and
//! `queryObstacleTreeRecursive`).
//!
//! Every node holds one edge; the edges entirely to its left go into the left
//! subtree, those to its right into the right subtree, and an edge that crosses
//! the node's supporting line is split in two (a new vertex is appended to the
//! obstacle list, so the vertex count grows during processing). The split line
//! is the edge that best balances the two sides, as in RVO2.

use crate::math::{
    RVO_EPSILON, Real, Vector, abs_sq, det, dist_sq_point_line_segment, left_of, sqr,
};
use crate::obstacle::{Obstacle, split_edge};

/// Marks a missing child (RVO2's `NULL`).
const NONE: usize = usize::MAX;

#[derive(Clone, Copy, Debug)]
struct Node {
    /// The obstacle vertex whose outgoing edge this node splits space with.
    obstacle: usize,
    left: usize,
    right: usize,
}

/// The obstacle BSP tree, stored as an array of nodes.
#[derive(Clone, Debug)]
pub(crate) struct ObstacleTree {
    nodes: Vec<Node>,
    root: usize,
}

impl Default for ObstacleTree {
    fn default() -> Self {
        ObstacleTree { nodes: Vec::new(), root: NONE }
    }
}

/// Orders candidate splits as RVO2 does: by the larger side first, then by the smaller.
fn balance(left: usize, right: usize) -> (usize, usize) {
    (left.max(right), left.min(right))
}

impl ObstacleTree {
    /// Builds the tree over all edges in `obstacles`, splitting edges where
    /// needed (which appends vertices to `obstacles`).
    pub(crate) fn build(obstacles: &mut Vec<Obstacle>) -> Self {
        let mut tree = ObstacleTree::default();
        let all: Vec<usize> = (0..obstacles.len()).collect();
        tree.root = tree.build_recursive(obstacles, &all);
        tree
    }

    fn build_recursive(&mut self, obstacles: &mut Vec<Obstacle>, list: &[usize]) -> usize {
        if list.is_empty() {
            return NONE;
        }

        let mut optimal_split = 0;
        let mut min_left = list.len();
        let mut min_right = list.len();

        for (i, &i1) in list.iter().enumerate() {
            let mut left_size = 0;
            let mut right_size = 0;
            let p1 = obstacles[i1].point;
            let p2 = obstacles[obstacles[i1].next].point;

            for (j, &j1) in list.iter().enumerate() {
                if i == j {
                    continue;
                }
                let j1_left_of_i = left_of(p1, p2, obstacles[j1].point);
                let j2_left_of_i = left_of(p1, p2, obstacles[obstacles[j1].next].point);

                if j1_left_of_i >= -RVO_EPSILON && j2_left_of_i >= -RVO_EPSILON {
                    left_size += 1;
                } else if j1_left_of_i <= RVO_EPSILON && j2_left_of_i <= RVO_EPSILON {
                    right_size += 1;
                } else {
                    left_size += 1;
                    right_size += 1;
                }

                // This candidate can no longer beat the best one found so far.
                if balance(left_size, right_size) >= balance(min_left, min_right) {
                    break;
                }
            }

            if balance(left_size, right_size) < balance(min_left, min_right) {
                min_left = left_size;
                min_right = right_size;
                optimal_split = i;
            }
        }

        let mut left_list = Vec::with_capacity(min_left);
        let mut right_list = Vec::with_capacity(min_right);
        let i1 = list[optimal_split];
        let p1 = obstacles[i1].point;
        let p2 = obstacles[obstacles[i1].next].point;

        for (j, &j1) in list.iter().enumerate() {
            if j == optimal_split {
                continue;
            }
            let j1_point = obstacles[j1].point;
            let j2_point = obstacles[obstacles[j1].next].point;
            let j1_left_of_i = left_of(p1, p2, j1_point);
            let j2_left_of_i = left_of(p1, p2, j2_point);

            if j1_left_of_i >= -RVO_EPSILON && j2_left_of_i >= -RVO_EPSILON {
                left_list.push(j1);
            } else if j1_left_of_i <= RVO_EPSILON && j2_left_of_i <= RVO_EPSILON {
                right_list.push(j1);
            } else {
                // Edge j crosses the split line: cut it where it crosses. The two
                // endpoints are more than RVO_EPSILON apart on opposite sides, so the
                // denominator is non-zero and t lies strictly inside (0, 1).
                let t = det(p2 - p1, j1_point - p1) / det(p2 - p1, j1_point - j2_point);
                let new = split_edge(obstacles, j1, t);
                if j1_left_of_i > 0.0 {
                    left_list.push(j1);
                    right_list.push(new);
                } else {
                    right_list.push(j1);
                    left_list.push(new);
                }
            }
        }

        let node = self.nodes.len();
        self.nodes.push(Node { obstacle: i1, left: NONE, right: NONE });
        let left = self.build_recursive(obstacles, &left_list);
        let right = self.build_recursive(obstacles, &right_list);
        self.nodes[node].left = left;
        self.nodes[node].right = right;
        node
    }

    /// Collects into `out` the edges (by first-vertex index) within squared
    /// distance `range_sq` of `position` that face it (the agent is on their
    /// right, outer side), sorted by increasing squared distance. `out` is not
    /// cleared.
    pub(crate) fn query(
        &self,
        obstacles: &[Obstacle],
        position: Vector,
        range_sq: Real,
        out: &mut Vec<(Real, usize)>,
    ) {
        self.query_recursive(obstacles, position, range_sq, self.root, out);
    }

    fn query_recursive(
        &self,
        obstacles: &[Obstacle],
        position: Vector,
        range_sq: Real,
        node: usize,
        out: &mut Vec<(Real, usize)>,
    ) {
        if node == NONE {
            return;
        }
        let Node { obstacle, left, right } = self.nodes[node];
        let p1 = obstacles[obstacle].point;
        let p2 = obstacles[obstacles[obstacle].next].point;

        let agent_left_of_line = left_of(p1, p2, position);
        self.query_recursive(
            obstacles,
            position,
            range_sq,
            if agent_left_of_line >= 0.0 { left } else { right },
            out,
        );

        let dist_sq_line = sqr(agent_left_of_line) / abs_sq(p2 - p1);
        if dist_sq_line < range_sq {
            if agent_left_of_line < 0.0 {
                // Only an agent on the right (outer) side of the edge can see it.
                insert_obstacle_neighbor(p1, p2, obstacle, position, range_sq, out);
            }
            // The range reaches across the line: search the other side too.
            self.query_recursive(
                obstacles,
                position,
                range_sq,
                if agent_left_of_line >= 0.0 { right } else { left },
                out,
            );
        }
    }
}

/// RVO2's `insertObstacleNeighbor`: insertion into a list sorted by distance.
fn insert_obstacle_neighbor(
    p1: Vector,
    p2: Vector,
    obstacle: usize,
    position: Vector,
    range_sq: Real,
    out: &mut Vec<(Real, usize)>,
) {
    let dist_sq = dist_sq_point_line_segment(p1, p2, position);
    if dist_sq < range_sq {
        out.push((dist_sq, obstacle));
        let mut i = out.len() - 1;
        while i != 0 && dist_sq < out[i - 1].0 {
            out[i] = out[i - 1];
            i -= 1;
        }
        out[i] = (dist_sq, obstacle);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::obstacle::push_polygon;

    fn v(x: Real, y: Real) -> Vector {
        Vector::new(x, y)
    }

    /// Brute force: every edge within range whose outer side faces the point.
    fn brute_force(obstacles: &[Obstacle], p: Vector, range_sq: Real) -> Vec<(Real, usize)> {
        let mut all: Vec<(Real, usize)> = (0..obstacles.len())
            .filter(|&i| left_of(obstacles[i].point, obstacles[obstacles[i].next].point, p) < 0.0)
            .map(|i| {
                (
                    dist_sq_point_line_segment(
                        obstacles[i].point,
                        obstacles[obstacles[i].next].point,
                        p,
                    ),
                    i,
                )
            })
            .filter(|&(d, _)| d < range_sq)
            .collect();
        all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        all
    }

    #[test]
    fn crossing_edges_are_split_and_queries_match_brute_force() {
        let mut obstacles = Vec::new();
        // Two overlapping squares and a segment crossing both: forces splits.
        push_polygon(&mut obstacles, &[v(0.0, 0.0), v(4.0, 0.0), v(4.0, 4.0), v(0.0, 4.0)])
            .unwrap();
        push_polygon(&mut obstacles, &[v(2.0, 2.0), v(6.0, 2.0), v(6.0, 6.0), v(2.0, 6.0)])
            .unwrap();
        push_polygon(&mut obstacles, &[v(-1.0, 3.0), v(7.0, 1.0)]).unwrap();
        let before = obstacles.len();
        let tree = ObstacleTree::build(&mut obstacles);
        assert!(obstacles.len() > before, "expected some edges to be split");
        // Every ring is still closed and consistent after splitting.
        for (i, o) in obstacles.iter().enumerate() {
            assert_eq!(obstacles[o.next].prev, i);
        }

        for &(x, y, range) in &[
            (-2.0, -2.0, 9.0),
            (5.0, -1.0, 4.0),
            (8.0, 8.0, 30.0),
            (3.0, 7.0, 2.0),
            (1.0, 5.0, 100.0),
        ] {
            let p = v(x, y);
            let mut found = Vec::new();
            tree.query(&obstacles, p, range * range, &mut found);
            let mut sorted = found.clone();
            sorted.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            assert_eq!(sorted, brute_force(&obstacles, p, range * range), "query at {p:?}");
            assert!(found.windows(2).all(|w| w[0].0 <= w[1].0), "unsorted result at {p:?}");
        }
    }

    #[test]
    fn empty_tree_finds_nothing() {
        let mut obstacles = Vec::new();
        let tree = ObstacleTree::build(&mut obstacles);
        let mut found = Vec::new();
        tree.query(&obstacles, v(0.0, 0.0), 1e9, &mut found);
        assert!(found.is_empty());
    }
}
