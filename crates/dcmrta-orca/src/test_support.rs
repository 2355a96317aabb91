//! Helpers shared by the unit tests: physical sanity checks on a simulator state.

use crate::math::{Real, Vector, dist_sq_point_line_segment};
use crate::simulator::Simulator;

/// The deepest pairwise overlap, as a fraction of the smaller radius of the
/// pair (0 when no two discs overlap). Brute force, for small crowds.
pub(crate) fn deepest_overlap(sim: &Simulator) -> Real {
    let mut worst: Real = 0.0;
    for i in 0..sim.num_agents() {
        for j in i + 1..sim.num_agents() {
            let (ri, rj) = (sim.params(i).radius, sim.params(j).radius);
            let depth = ri + rj - (sim.position(i) - sim.position(j)).norm();
            worst = worst.max(depth / ri.min(rj));
        }
    }
    worst
}

/// Panics unless every position and velocity is finite and no agent is faster
/// than its speed limit (up to rounding).
pub(crate) fn assert_sane(sim: &Simulator, context: &str) {
    for i in 0..sim.num_agents() {
        let (p, v) = (sim.position(i), sim.velocity(i));
        assert!(p.x.is_finite() && p.y.is_finite(), "{context}: agent {i} position {p:?}");
        assert!(v.x.is_finite() && v.y.is_finite(), "{context}: agent {i} velocity {v:?}");
        let max = sim.params(i).max_speed;
        assert!(v.norm() <= max + 1e-9, "{context}: agent {i} speed {} > {max}", v.norm());
    }
}

/// Even-odd rule: whether `p` is strictly inside the polygon.
pub(crate) fn point_in_polygon(p: Vector, polygon: &[Vector]) -> bool {
    let mut inside = false;
    let mut j = polygon.len() - 1;
    for i in 0..polygon.len() {
        let (a, b) = (polygon[i], polygon[j]);
        if (a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// Distance from `p` to the polygon's boundary (or to a segment, for two vertices).
pub(crate) fn distance_to_boundary(p: Vector, polygon: &[Vector]) -> Real {
    (0..polygon.len())
        .map(|i| dist_sq_point_line_segment(polygon[i], polygon[(i + 1) % polygon.len()], p))
        .fold(Real::INFINITY, Real::min)
        .sqrt()
}
