//! One disc-shaped agent: its parameters, its state, and the ORCA velocity
//! computation (RVO2's `Agent::computeNeighbors` and
//! `Agent::computeNewVelocity`).
//!
//! For every agent and step the computation is: collect the nearby obstacle
//! edges and the nearest agents, turn each into a half-plane of permitted
//! velocities (obstacle half-planes first, in order of distance, then agent
//! half-planes in order of distance), and pick the permitted velocity closest to
//! the preferred one with the linear programs of
//! [`linear_program`](crate::linear_program).

use serde::{Deserialize, Serialize};

use crate::candidates::{Candidates, Motion};
use crate::error::OrcaError;
use crate::kdtree::AgentTree;
use crate::line::Line;
use crate::linear_program::{linear_program2, linear_program3};
use crate::math::{
    RVO_EPSILON, Real, Vector, abs, abs_sq, det, div, dot, is_finite, normalize, sqr,
};
use crate::obstacle::Obstacle;
use crate::obstacle_tree::ObstacleTree;

/// The per-agent ORCA parameters (RVO2's `setAgentDefaults` / `addAgent`
/// arguments). All lengths are in the simulation's length unit, times in seconds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentParams {
    /// How far (centre to centre) another agent may be and still be considered
    /// a neighbour. Agents further away are ignored entirely.
    pub neighbor_dist: Real,
    /// The largest number of (nearest) agents taken into account. Zero makes the
    /// agent ignore all other agents.
    pub max_neighbors: usize,
    /// How far ahead in time (seconds) the agent guarantees to avoid other
    /// agents. Larger values make it react earlier but restrict its freedom more.
    pub time_horizon: Real,
    /// How far ahead in time (seconds) the agent guarantees to avoid obstacles.
    /// It also sets the obstacle search range, `time_horizon_obst · max_speed + radius`.
    pub time_horizon_obst: Real,
    /// The radius of the agent's disc.
    pub radius: Real,
    /// The agent's speed limit (length units per second); new velocities never
    /// exceed it.
    pub max_speed: Real,
}

impl AgentParams {
    /// Checks that every parameter is physically meaningful: finite, non-negative
    /// distances and speed, strictly positive time horizons (they are divided by).
    pub fn validate(&self) -> Result<(), OrcaError> {
        let checks: [(&'static str, Real, bool, &'static str); 5] = [
            ("neighbor_dist", self.neighbor_dist, true, "finite and non-negative"),
            ("time_horizon", self.time_horizon, false, "finite and positive"),
            ("time_horizon_obst", self.time_horizon_obst, false, "finite and positive"),
            ("radius", self.radius, true, "finite and non-negative"),
            ("max_speed", self.max_speed, true, "finite and non-negative"),
        ];
        for (name, value, zero_ok, requirement) in checks {
            let ok = value.is_finite() && if zero_ok { value >= 0.0 } else { value > 0.0 };
            if !ok {
                return Err(OrcaError::InvalidParam { name, value, requirement });
            }
        }
        Ok(())
    }
}

/// The simulated state of one agent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Agent {
    pub position: Vector,
    pub velocity: Vector,
    pub pref_velocity: Vector,
    pub params: AgentParams,
}

impl Agent {
    pub(crate) fn new(position: Vector, params: AgentParams, velocity: Vector) -> Self {
        Agent { position, velocity, pref_velocity: Vector::zeros(), params }
    }
}

/// Per-thread scratch buffers, reused across agents and steps so that the
/// velocity computation allocates nothing once the buffers have grown.
#[derive(Clone, Debug, Default)]
pub(crate) struct Scratch {
    /// `(squared distance, tree slot)` of the nearest agents.
    agent_neighbors: Vec<(Real, usize)>,
    /// `(squared distance, first vertex)` of the nearby obstacle edges.
    obstacle_neighbors: Vec<(Real, usize)>,
    /// The ORCA half-planes: obstacle lines first, then agent lines.
    lines: Vec<Line>,
    /// Scratch for `linear_program3`.
    proj_lines: Vec<Line>,
}

/// Everything an agent's velocity computation reads; shared by all threads.
#[derive(Clone, Copy)]
pub(crate) struct World<'a> {
    pub agents: &'a [Agent],
    pub tree: &'a AgentTree,
    pub obstacles: &'a [Obstacle],
    pub obstacle_tree: &'a ObstacleTree,
    pub time_step: Real,
    /// How far agents have moved, for the candidate lists.
    pub motion: Motion,
    /// Pull results that overshoot `max_speed` through rounding back onto the
    /// speed circle (off only to reproduce RVO2's arithmetic exactly in tests).
    pub clamp_speed: bool,
}

/// Computes agent `index`'s new velocity (neighbour search plus ORCA), without changing any
/// state but the agent's [`Candidates`].
///
/// The neighbours are RVO2's: the `max_neighbors` agents first in the order (squared
/// distance, order of the tree's traversal) among those closer than `neighbor_dist`. They
/// come from the agent's candidate list while it guarantees them (see [`crate::candidates`]).
/// Otherwise a new list is made, as wide as the agent's neighbours reached in the step before
/// (the furthest kept one's distance widened by twice a step's travel, it and that neighbour
/// approaching each other; `neighbor_dist` when fewer were kept) plus the list's margin, and
/// the neighbours come from it; when even that list cannot guarantee them, from RVO2's search
/// of the tree, and the list is made as wide as what the search found. The lists change the
/// work, never what is found.
pub(crate) fn compute_new_velocity(
    world: &World<'_>,
    index: usize,
    near: &mut Candidates,
    scratch: &mut Scratch,
) -> Vector {
    let agent = &world.agents[index];
    let p = &agent.params;

    // computeNeighbors
    scratch.obstacle_neighbors.clear();
    let range_sq = sqr(p.time_horizon_obst * p.max_speed + p.radius);
    world.obstacle_tree.query(
        world.obstacles,
        agent.position,
        range_sq,
        &mut scratch.obstacle_neighbors,
    );

    scratch.agent_neighbors.clear();
    if p.max_neighbors > 0 {
        let full_sq = sqr(p.neighbor_dist);
        let neighbors = &mut scratch.agent_neighbors;
        let select = |near: &Candidates, out: &mut Vec<(Real, usize)>| {
            near.select(world.tree, world.motion, agent.position, p.max_neighbors, full_sq, out)
        };
        let longest_step = p.max_speed * world.time_step;
        if !select(near, neighbors) {
            let reach_sq = near.reach_sq.min(full_sq);
            near.make(world.tree, world.motion, agent.position, index, reach_sq, longest_step);
            neighbors.clear();
            if !select(near, neighbors) {
                neighbors.clear();
                let mut range_sq = full_sq;
                world.tree.query(agent.position, index, p.max_neighbors, &mut range_sq, neighbors);
                let reach_sq = if neighbors.len() == p.max_neighbors { range_sq } else { full_sq };
                near.make(world.tree, world.motion, agent.position, index, reach_sq, longest_step);
            }
        }
        near.reach_sq = match neighbors.last() {
            Some(&(furthest_sq, _)) if neighbors.len() == p.max_neighbors => {
                // 1e-6 relative beyond the bound: rounding, and speeds a hair over the limit.
                sqr((furthest_sq.sqrt() + 2.0 * longest_step) * (1.0 + 1e-6))
            }
            _ => Real::INFINITY,
        };
    }

    // computeNewVelocity
    scratch.lines.clear();
    add_obstacle_lines(agent, world.obstacles, &scratch.obstacle_neighbors, &mut scratch.lines);
    let num_obst_lines = scratch.lines.len();
    add_agent_lines(agent, index, world, &scratch.agent_neighbors, &mut scratch.lines);

    let mut new_velocity = Vector::zeros();
    let line_fail =
        linear_program2(&scratch.lines, p.max_speed, agent.pref_velocity, false, &mut new_velocity);
    if line_fail < scratch.lines.len() {
        linear_program3(
            &scratch.lines,
            num_obst_lines,
            line_fail,
            p.max_speed,
            &mut new_velocity,
            &mut scratch.proj_lines,
        );
    }

    if is_finite(new_velocity) {
        // Deviation 6 from RVO2: the linear programs can overshoot the speed
        // circle through rounding (by up to ~1e-7 relative when linearProgram3
        // works with the intersection of two nearly parallel lines, far from the
        // origin); pull such a result back onto the circle.
        let speed_sq = abs_sq(new_velocity);
        if world.clamp_speed && speed_sq > sqr(p.max_speed) {
            new_velocity * (p.max_speed / speed_sq.sqrt())
        } else {
            new_velocity
        }
    } else {
        // Deviation 7 from RVO2 (which would propagate the NaN into the position):
        // keep moving as before, within the speed limit. The guards below make
        // this unreachable for validated inputs; it is a last line of defence
        // against overflow with extreme coordinates.
        let speed = abs(agent.velocity);
        if speed > p.max_speed { agent.velocity * (p.max_speed / speed) } else { agent.velocity }
    }
}

/// The obstacle half-planes (the first loop of RVO2's `computeNewVelocity`).
fn add_obstacle_lines(
    agent: &Agent,
    obstacles: &[Obstacle],
    neighbors: &[(Real, usize)],
    lines: &mut Vec<Line>,
) {
    let radius = agent.params.radius;
    let position = agent.position;
    let velocity = agent.velocity;
    let inv_time_horizon_obst = 1.0 / agent.params.time_horizon_obst;
    let radius_sq = sqr(radius);

    for &(_, first) in neighbors {
        let mut i1 = first;
        let mut i2 = obstacles[i1].next;
        let mut obstacle1 = &obstacles[i1];
        let mut obstacle2 = &obstacles[i2];

        let relative_position1 = obstacle1.point - position;
        let relative_position2 = obstacle2.point - position;

        // Skip edges whose velocity obstacle is already excluded by an earlier
        // obstacle line (both cut-off centres lie on its forbidden side).
        let already_covered = lines.iter().any(|line| {
            det(inv_time_horizon_obst * relative_position1 - line.point, line.direction)
                - inv_time_horizon_obst * radius
                >= -RVO_EPSILON
                && det(inv_time_horizon_obst * relative_position2 - line.point, line.direction)
                    - inv_time_horizon_obst * radius
                    >= -RVO_EPSILON
        });
        if already_covered {
            continue;
        }

        // Not yet covered: check for collisions.
        let dist_sq1 = abs_sq(relative_position1);
        let dist_sq2 = abs_sq(relative_position2);

        let obstacle_vector = obstacle2.point - obstacle1.point;
        let s = dot(-relative_position1, obstacle_vector) / abs_sq(obstacle_vector);
        let dist_sq_line = abs_sq(-relative_position1 - s * obstacle_vector);

        if s < 0.0 && dist_sq1 <= radius_sq {
            // Collision with the left vertex; ignored if the vertex is not convex.
            if obstacle1.is_convex {
                lines.push(Line {
                    point: Vector::zeros(),
                    direction: away_from_vertex(relative_position1, dist_sq1, obstacle1),
                });
            }
            continue;
        } else if s > 1.0 && dist_sq2 <= radius_sq {
            // Collision with the right vertex; ignored if not convex or if the
            // neighbouring edge will take care of it.
            if obstacle2.is_convex && det(relative_position2, obstacle2.unit_dir) >= 0.0 {
                lines.push(Line {
                    point: Vector::zeros(),
                    direction: away_from_vertex(relative_position2, dist_sq2, obstacle1),
                });
            }
            continue;
        } else if (0.0..=1.0).contains(&s) && dist_sq_line <= radius_sq {
            // Collision with the edge itself.
            lines.push(Line { point: Vector::zeros(), direction: -obstacle1.unit_dir });
            continue;
        }

        // No collision. Compute the legs; seen obliquely, both legs come from one
        // vertex. At a non-convex vertex the leg continues the cut-off line.
        let left_leg_direction;
        let right_leg_direction;

        if s < 0.0 && dist_sq_line <= radius_sq {
            // Seen obliquely: the left vertex alone defines the velocity obstacle.
            if !obstacle1.is_convex {
                continue;
            }
            i2 = i1;
            obstacle2 = obstacle1;
            let leg1 = (dist_sq1 - radius_sq).max(0.0).sqrt();
            left_leg_direction = left_leg(relative_position1, leg1, radius, dist_sq1);
            right_leg_direction = right_leg(relative_position1, leg1, radius, dist_sq1);
        } else if s > 1.0 && dist_sq_line <= radius_sq {
            // Seen obliquely: the right vertex alone defines the velocity obstacle.
            if !obstacle2.is_convex {
                continue;
            }
            i1 = i2;
            obstacle1 = obstacle2;
            let leg2 = (dist_sq2 - radius_sq).max(0.0).sqrt();
            left_leg_direction = left_leg(relative_position2, leg2, radius, dist_sq2);
            right_leg_direction = right_leg(relative_position2, leg2, radius, dist_sq2);
        } else {
            // The usual situation.
            left_leg_direction = if obstacle1.is_convex {
                let leg1 = (dist_sq1 - radius_sq).max(0.0).sqrt();
                left_leg(relative_position1, leg1, radius, dist_sq1)
            } else {
                -obstacle1.unit_dir
            };
            right_leg_direction = if obstacle2.is_convex {
                let leg2 = (dist_sq2 - radius_sq).max(0.0).sqrt();
                right_leg(relative_position2, leg2, radius, dist_sq2)
            } else {
                obstacle1.unit_dir
            };
        }

        // A leg at a convex vertex must not point into the neighbouring edge; use
        // that edge's cut-off line instead and remember the leg is "foreign": if
        // the velocity projects onto a foreign leg, the neighbouring edge's own
        // line handles it and no constraint is added here.
        let left_neighbor = &obstacles[obstacle1.prev];
        let mut left_leg_direction = left_leg_direction;
        let mut right_leg_direction = right_leg_direction;
        let mut is_left_leg_foreign = false;
        let mut is_right_leg_foreign = false;

        if obstacle1.is_convex && det(left_leg_direction, -left_neighbor.unit_dir) >= 0.0 {
            left_leg_direction = -left_neighbor.unit_dir;
            is_left_leg_foreign = true;
        }
        if obstacle2.is_convex && det(right_leg_direction, obstacle2.unit_dir) <= 0.0 {
            right_leg_direction = obstacle2.unit_dir;
            is_right_leg_foreign = true;
        }

        // Cut-off centres: the vertices scaled by 1/τ_obst.
        let left_cutoff = inv_time_horizon_obst * (obstacle1.point - position);
        let right_cutoff = inv_time_horizon_obst * (obstacle2.point - position);
        let cutoff_vec = right_cutoff - left_cutoff;
        let same_vertex = i1 == i2;

        // Project the current velocity on the velocity obstacle; first check the
        // cut-off circles.
        let t = if same_vertex {
            0.5
        } else {
            dot(velocity - left_cutoff, cutoff_vec) / abs_sq(cutoff_vec)
        };
        let t_left = dot(velocity - left_cutoff, left_leg_direction);
        let t_right = dot(velocity - right_cutoff, right_leg_direction);

        if (t < 0.0 && t_left < 0.0) || (same_vertex && t_left < 0.0 && t_right < 0.0) {
            // Project on the left cut-off circle.
            let unit_w = normalize(velocity - left_cutoff);
            lines.push(Line {
                direction: Vector::new(unit_w.y, -unit_w.x),
                point: left_cutoff + radius * inv_time_horizon_obst * unit_w,
            });
            continue;
        } else if t > 1.0 && t_right < 0.0 {
            // Project on the right cut-off circle.
            let unit_w = normalize(velocity - right_cutoff);
            lines.push(Line {
                direction: Vector::new(unit_w.y, -unit_w.x),
                point: right_cutoff + radius * inv_time_horizon_obst * unit_w,
            });
            continue;
        }

        // Project on the left leg, the right leg or the cut-off line, whichever is
        // closest to the velocity.
        let dist_sq_cutoff = if !(0.0..=1.0).contains(&t) || same_vertex {
            Real::INFINITY
        } else {
            abs_sq(velocity - (left_cutoff + t * cutoff_vec))
        };
        let dist_sq_left = if t_left < 0.0 {
            Real::INFINITY
        } else {
            abs_sq(velocity - (left_cutoff + t_left * left_leg_direction))
        };
        let dist_sq_right = if t_right < 0.0 {
            Real::INFINITY
        } else {
            abs_sq(velocity - (right_cutoff + t_right * right_leg_direction))
        };

        if dist_sq_cutoff <= dist_sq_left && dist_sq_cutoff <= dist_sq_right {
            // Project on the cut-off line.
            let direction = -obstacle1.unit_dir;
            lines.push(Line {
                direction,
                point: left_cutoff
                    + radius * inv_time_horizon_obst * Vector::new(-direction.y, direction.x),
            });
        } else if dist_sq_left <= dist_sq_right {
            // Project on the left leg.
            if is_left_leg_foreign {
                continue;
            }
            let direction = left_leg_direction;
            lines.push(Line {
                direction,
                point: left_cutoff
                    + radius * inv_time_horizon_obst * Vector::new(-direction.y, direction.x),
            });
        } else {
            // Project on the right leg.
            if is_right_leg_foreign {
                continue;
            }
            let direction = -right_leg_direction;
            lines.push(Line {
                direction,
                point: right_cutoff
                    + radius * inv_time_horizon_obst * Vector::new(-direction.y, direction.x),
            });
        }
    }
}

/// Direction of the ORCA line when the agent overlaps an obstacle vertex at
/// `relative_position` (vertex minus agent position): the permitted side is
/// "away from the vertex". If the agent's centre sits exactly on the vertex,
/// that direction is undefined (RVO2 divides by zero); then the outward side of
/// the vertex's edge `edge` is used instead (deviation, documented in the crate
/// docs).
#[inline]
fn away_from_vertex(relative_position: Vector, dist_sq: Real, edge: &Obstacle) -> Vector {
    if dist_sq > Real::MIN_POSITIVE {
        normalize(Vector::new(-relative_position.y, relative_position.x))
    } else {
        -edge.unit_dir
    }
}

/// Direction of the left tangent from the agent to the disc of radius `radius`
/// around `rel` (the vertex relative to the agent), with `leg = sqrt(|rel|² − r²)`.
#[inline(always)]
fn left_leg(rel: Vector, leg: Real, radius: Real, dist_sq: Real) -> Vector {
    div(Vector::new(rel.x * leg - rel.y * radius, rel.x * radius + rel.y * leg), dist_sq)
}

/// Direction of the right tangent (see [`left_leg`]).
#[inline(always)]
fn right_leg(rel: Vector, leg: Real, radius: Real, dist_sq: Real) -> Vector {
    div(Vector::new(rel.x * leg + rel.y * radius, -rel.x * radius + rel.y * leg), dist_sq)
}

/// The agent half-planes (the second loop of RVO2's `computeNewVelocity`):
/// each agent takes half of the responsibility for avoiding each neighbour.
fn add_agent_lines(
    agent: &Agent,
    index: usize,
    world: &World<'_>,
    neighbors: &[(Real, usize)],
    lines: &mut Vec<Line>,
) {
    let inv_time_horizon = 1.0 / agent.params.time_horizon;
    let inv_time_step = 1.0 / world.time_step;
    let tree_agents = world.tree.agents();

    for &(_, slot) in neighbors {
        let other = &tree_agents[slot];
        let relative_position = other.position - agent.position;
        let relative_velocity = agent.velocity - other.velocity;
        let dist_sq = abs_sq(relative_position);
        let combined_radius = agent.params.radius + other.radius;
        let combined_radius_sq = sqr(combined_radius);

        let direction;
        let u;

        if dist_sq > combined_radius_sq {
            // No collision. w: from the cut-off centre to the relative velocity.
            let w = relative_velocity - inv_time_horizon * relative_position;
            let w_length_sq = abs_sq(w);
            let dot_product1 = dot(w, relative_position);

            if dot_product1 < 0.0 && sqr(dot_product1) > combined_radius_sq * w_length_sq {
                // Project on the cut-off circle.
                let w_length = w_length_sq.sqrt();
                let unit_w = div(w, w_length);
                direction = Vector::new(unit_w.y, -unit_w.x);
                u = (combined_radius * inv_time_horizon - w_length) * unit_w;
            } else {
                // Project on the legs.
                let leg = (dist_sq - combined_radius_sq).sqrt();
                direction = if det(relative_position, w) > 0.0 {
                    // Left leg.
                    div(
                        Vector::new(
                            relative_position.x * leg - relative_position.y * combined_radius,
                            relative_position.x * combined_radius + relative_position.y * leg,
                        ),
                        dist_sq,
                    )
                } else {
                    // Right leg.
                    div(
                        -Vector::new(
                            relative_position.x * leg + relative_position.y * combined_radius,
                            -relative_position.x * combined_radius + relative_position.y * leg,
                        ),
                        dist_sq,
                    )
                };
                let dot_product2 = dot(relative_velocity, direction);
                u = dot_product2 * direction - relative_velocity;
            }
        } else {
            // Already colliding: project on the cut-off circle of one time step,
            // so that the overlap is resolved within the next step.
            let w = relative_velocity - inv_time_step * relative_position;
            let w_length = abs(w);
            let unit_w = if w_length > Real::MIN_POSITIVE {
                div(w, w_length)
            } else {
                separation_direction(relative_position, index, other.index)
            };
            direction = Vector::new(unit_w.y, -unit_w.x);
            u = (combined_radius * inv_time_step - w_length) * unit_w;
        }

        lines.push(Line { point: agent.velocity + 0.5 * u, direction });
    }
}

/// Fallback for the collision case when the relative velocity sits exactly on
/// the cut-off centre (`w = 0`, where RVO2 divides by zero): push the relative
/// velocity straight away from the other agent, or, if the two centres coincide
/// too, along ±x chosen by index order so that the two agents separate in
/// opposite directions. Deviation, documented in the crate docs.
#[inline(never)]
fn separation_direction(relative_position: Vector, me: usize, other: usize) -> Vector {
    let dist = abs(relative_position);
    if dist > Real::MIN_POSITIVE {
        div(-relative_position, dist)
    } else if me < other {
        Vector::new(-1.0, 0.0)
    } else {
        Vector::new(1.0, 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> AgentParams {
        AgentParams {
            neighbor_dist: 15.0,
            max_neighbors: 10,
            time_horizon: 10.0,
            time_horizon_obst: 10.0,
            radius: 1.5,
            max_speed: 2.0,
        }
    }

    #[test]
    fn parameter_validation_names_the_field() {
        type Case = (fn(&mut AgentParams), Option<(&'static str, &'static str)>);
        let cases: Vec<Case> = vec![
            (|_| {}, None),
            (|p| p.radius = 0.0, None),
            (|p| p.max_speed = 0.0, None),
            (|p| p.radius = -0.1, Some(("radius", "finite and non-negative"))),
            (|p| p.max_speed = Real::NAN, Some(("max_speed", "finite and non-negative"))),
            (
                |p| p.neighbor_dist = Real::INFINITY,
                Some(("neighbor_dist", "finite and non-negative")),
            ),
            (|p| p.time_horizon = 0.0, Some(("time_horizon", "finite and positive"))),
            (|p| p.time_horizon_obst = -1.0, Some(("time_horizon_obst", "finite and positive"))),
        ];
        for (k, (mutate, expected)) in cases.into_iter().enumerate() {
            let mut p = params();
            mutate(&mut p);
            match (p.validate(), expected) {
                (Ok(()), None) => {}
                (Err(OrcaError::InvalidParam { name, requirement, .. }), Some((n, r))) => {
                    assert_eq!((name, requirement), (n, r), "case {k}");
                }
                (got, want) => panic!("case {k}: got {got:?}, want {want:?}"),
            }
        }
    }

    #[test]
    fn params_round_trip_through_json() {
        let p = params();
        let text = serde_json::to_string(&p).unwrap();
        assert_eq!(
            text,
            r#"{"neighbor_dist":15.0,"max_neighbors":10,"time_horizon":10.0,"time_horizon_obst":10.0,"radius":1.5,"max_speed":2.0}"#
        );
        assert_eq!(serde_json::from_str::<AgentParams>(&text).unwrap(), p);
    }

    #[test]
    fn separation_fallback_is_antisymmetric() {
        let cases = [
            (Vector::new(0.0, 0.0), 1, 2, Vector::new(-1.0, 0.0)),
            (Vector::new(0.0, 0.0), 2, 1, Vector::new(1.0, 0.0)),
            (Vector::new(0.0, 2.0), 1, 2, Vector::new(0.0, -1.0)),
        ];
        for (rel, me, other, expected) in cases {
            assert_eq!(separation_direction(rel, me, other), expected);
        }
    }

    #[test]
    fn leg_directions_are_unit_tangents() {
        // From the origin, a disc of radius 3 at distance 5: tangents at ±asin(3/5).
        let rel = Vector::new(5.0, 0.0);
        let leg = (25.0_f64 - 9.0).sqrt();
        let l = left_leg(rel, leg, 3.0, 25.0);
        let r = right_leg(rel, leg, 3.0, 25.0);
        assert!((l - Vector::new(0.8, 0.6)).norm() < 1e-12, "{l:?}");
        assert!((r - Vector::new(0.8, -0.6)).norm() < 1e-12, "{r:?}");
    }
}
