//! The low-dimensional linear programs that pick a velocity inside the ORCA
//! half-planes (RVO2's `linearProgram1`, `linearProgram2`, `linearProgram3`).
//!
//! * [`linear_program2`] is the incremental 2-D solver: it looks for the
//!   velocity closest to the preferred one (or, in "direction" mode, the
//!   furthest one along a unit direction) inside the disc of radius `max_speed`
//!   and all half-planes, adding one half-plane at a time.
//! * [`linear_program1`] re-optimises on the boundary line of the half-plane
//!   that the current optimum violates (a 1-D program on that line).
//! * [`linear_program3`] is the fallback for infeasible programs: it minimises
//!   the largest violation of the agent half-planes while keeping the obstacle
//!   half-planes hard, by solving a 2-D program in "direction" mode on the
//!   projected (bisector) lines.
//!
//! The line order matters (the solvers are incremental and not randomised), so
//! callers keep RVO2's order: obstacle lines first, then agent lines by
//! increasing distance.

use crate::line::Line;
use crate::math::{RVO_EPSILON, Real, Vector, abs_sq, det, dot, normalize, sqr};

/// Solves the 1-D program on the boundary of `lines[line_no]`, subject to the
/// disc `|v| ≤ radius` and the half-planes `lines[..line_no]`.
///
/// With `direction_opt` it takes the end of the feasible interval furthest along
/// `opt_velocity` (a unit direction); otherwise the point of the interval closest
/// to `opt_velocity`. Returns `false`, leaving `result` untouched, when the
/// interval is empty (the program is infeasible).
pub fn linear_program1(
    lines: &[Line],
    line_no: usize,
    radius: Real,
    opt_velocity: Vector,
    direction_opt: bool,
    result: &mut Vector,
) -> bool {
    let line = lines[line_no];
    let dot_product = dot(line.point, line.direction);
    let discriminant = sqr(dot_product) + sqr(radius) - abs_sq(line.point);

    if discriminant < 0.0 {
        // The max-speed disc does not reach this line at all.
        return false;
    }

    let sqrt_discriminant = discriminant.sqrt();
    let mut t_left = -dot_product - sqrt_discriminant;
    let mut t_right = -dot_product + sqrt_discriminant;

    for other in &lines[..line_no] {
        let denominator = det(line.direction, other.direction);
        let numerator = det(other.direction, line.point - other.point);

        if denominator.abs() <= RVO_EPSILON {
            // (Almost) parallel lines: either `other` removes the whole line or none of it.
            if numerator < 0.0 {
                return false;
            }
            continue;
        }

        let t = numerator / denominator;

        if denominator >= 0.0 {
            // `other` bounds this line on the right.
            t_right = t_right.min(t);
        } else {
            // `other` bounds this line on the left.
            t_left = t_left.max(t);
        }

        if t_left > t_right {
            return false;
        }
    }

    if direction_opt {
        *result = if dot(opt_velocity, line.direction) > 0.0 {
            line.point + t_right * line.direction
        } else {
            line.point + t_left * line.direction
        };
    } else {
        // Project the optimisation velocity on the line, then clamp to the interval.
        let t = dot(line.direction, opt_velocity - line.point);
        *result = if t < t_left {
            line.point + t_left * line.direction
        } else if t > t_right {
            line.point + t_right * line.direction
        } else {
            line.point + t * line.direction
        };
    }

    true
}

/// Solves the 2-D program: the velocity inside the disc `|v| ≤ radius` and all
/// half-planes of `lines` that is closest to `opt_velocity` (or, with
/// `direction_opt`, furthest along the unit vector `opt_velocity`).
///
/// Returns `lines.len()` on success. On failure it returns the index of the first
/// line that could not be satisfied together with the lines before it, and
/// `result` holds the optimum for those earlier lines.
pub fn linear_program2(
    lines: &[Line],
    radius: Real,
    opt_velocity: Vector,
    direction_opt: bool,
    result: &mut Vector,
) -> usize {
    *result = if direction_opt {
        // The optimisation velocity is a unit direction in this mode.
        opt_velocity * radius
    } else if abs_sq(opt_velocity) > sqr(radius) {
        // Closest point of the disc to an outside point.
        normalize(opt_velocity) * radius
    } else {
        opt_velocity
    };

    for i in 0..lines.len() {
        if det(lines[i].direction, lines[i].point - *result) > 0.0 {
            // The current optimum violates line i: the new optimum lies on line i.
            let temp_result = *result;
            if !linear_program1(lines, i, radius, opt_velocity, direction_opt, result) {
                *result = temp_result;
                return i;
            }
        }
    }

    lines.len()
}

/// Fallback for an infeasible [`linear_program2`] that failed at `begin_line`:
/// finds the velocity in the disc `|v| ≤ radius` that minimises the largest
/// violation of the agent lines `lines[num_obst_lines..]` while satisfying the
/// obstacle lines `lines[..num_obst_lines]` as hard constraints (as far as they
/// are satisfiable).
///
/// `result` must hold the output of the failed [`linear_program2`]; it is
/// improved in place. `proj_lines` is scratch space, reused between calls so
/// the per-agent computation allocates nothing once warmed up (RVO2 builds a
/// fresh `std::vector` here).
pub fn linear_program3(
    lines: &[Line],
    num_obst_lines: usize,
    begin_line: usize,
    radius: Real,
    result: &mut Vector,
    proj_lines: &mut Vec<Line>,
) {
    let mut distance: Real = 0.0;

    for i in begin_line..lines.len() {
        if det(lines[i].direction, lines[i].point - *result) > distance {
            // The result violates line i by more than the current worst violation.
            proj_lines.clear();
            proj_lines.extend_from_slice(&lines[..num_obst_lines]);

            for j in num_obst_lines..i {
                let determinant = det(lines[i].direction, lines[j].direction);
                let point = if determinant.abs() <= RVO_EPSILON {
                    // Lines i and j are parallel.
                    if dot(lines[i].direction, lines[j].direction) > 0.0 {
                        // Same direction: line j adds nothing beyond line i.
                        continue;
                    }
                    // Opposite directions: the equal-violation line is halfway between.
                    0.5 * (lines[i].point + lines[j].point)
                } else {
                    lines[i].point
                        + (det(lines[j].direction, lines[i].point - lines[j].point) / determinant)
                            * lines[i].direction
                };
                let direction = normalize(lines[j].direction - lines[i].direction);
                proj_lines.push(Line { point, direction });
            }

            let temp_result = *result;
            let outward = Vector::new(-lines[i].direction.y, lines[i].direction.x);
            if linear_program2(proj_lines, radius, outward, true, result) < proj_lines.len() {
                // In principle impossible (the previous result is feasible for this
                // program); it happens only through rounding, and then the previous
                // result is kept, as in RVO2.
                *result = temp_result;
            }

            distance = det(lines[i].direction, lines[i].point - *result);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(px: Real, py: Real, dx: Real, dy: Real) -> Line {
        let d = normalize(Vector::new(dx, dy));
        Line { point: Vector::new(px, py), direction: d }
    }

    /// Largest violation of `lines` by `v` (≤ 0 when `v` satisfies them all).
    fn max_violation(lines: &[Line], v: Vector) -> Real {
        lines.iter().map(|l| l.violation(v)).fold(Real::NEG_INFINITY, Real::max)
    }

    #[test]
    fn feasible_programs_return_the_closest_permitted_velocity() {
        // (lines, radius, preferred, expected optimum)
        let cases: Vec<(Vec<Line>, Real, Vector, Vector)> = vec![
            // No constraints, preferred inside the disc: unchanged.
            (vec![], 2.0, Vector::new(1.0, 0.5), Vector::new(1.0, 0.5)),
            // No constraints, preferred outside the disc: scaled onto the rim.
            (vec![], 1.0, Vector::new(3.0, 4.0), Vector::new(0.6, 0.8)),
            // Permitted half-plane y >= 0.5 (line pointing in +x): preferred (1, 0) is
            // projected onto the line.
            (vec![line(0.0, 0.5, 1.0, 0.0)], 2.0, Vector::new(1.0, 0.0), Vector::new(1.0, 0.5)),
            // A corner: x <= 0.5 (line pointing +y has its left at -x) and y >= 0.5.
            (
                vec![line(0.0, 0.5, 1.0, 0.0), line(0.5, 0.0, 0.0, 1.0)],
                2.0,
                Vector::new(1.0, 0.0),
                Vector::new(0.5, 0.5),
            ),
        ];
        for (k, (lines, radius, pref, expected)) in cases.into_iter().enumerate() {
            let mut result = Vector::zeros();
            assert_eq!(
                linear_program2(&lines, radius, pref, false, &mut result),
                lines.len(),
                "case {k}"
            );
            assert!((result - expected).norm() < 1e-12, "case {k}: {result:?} != {expected:?}");
        }
    }

    #[test]
    fn infeasible_programs_minimise_the_largest_violation() {
        // Two opposite half-planes that do not overlap: y >= 1 and y <= -1.
        // The least-violating velocity is on y = 0 (violation 1 for both).
        // Then: three half-planes pushing outwards from the origin in a triangle
        // of inradius 0.5, i.e. "|v·n_k| >= 0.5 for all k" cannot hold at once.
        let cases: Vec<(Vec<Line>, Real, Real)> = vec![
            (vec![line(0.0, 1.0, 1.0, 0.0), line(0.0, -1.0, -1.0, 0.0)], 2.0, 1.0),
            (
                (0..3)
                    .map(|k| {
                        let a = k as Real * std::f64::consts::TAU / 3.0;
                        let n = Vector::new(a.cos(), a.sin());
                        // Permitted: v·n >= 0.5 (a half-plane away from the origin).
                        Line { point: 0.5 * n, direction: Vector::new(n.y, -n.x) }
                    })
                    .collect(),
                2.0,
                0.5,
            ),
        ];
        for (k, (lines, radius, best)) in cases.into_iter().enumerate() {
            let mut result = Vector::zeros();
            let fail = linear_program2(&lines, radius, Vector::zeros(), false, &mut result);
            assert!(fail < lines.len(), "case {k} should be infeasible");
            let mut scratch = Vec::new();
            linear_program3(&lines, 0, fail, radius, &mut result, &mut scratch);
            assert!(result.x.is_finite() && result.y.is_finite(), "case {k}");
            assert!(result.norm() <= radius + 1e-9, "case {k}");
            let worst = max_violation(&lines, result);
            assert!(
                (worst - best).abs() < 1e-9,
                "case {k}: worst violation {worst}, optimum {best}"
            );
        }
    }

    #[test]
    fn obstacle_lines_stay_hard_in_the_fallback() {
        // Obstacle line: x <= -0.5 (hard). Agent lines: y >= 1, y <= -1 (conflicting).
        let lines =
            vec![line(-0.5, 0.0, 0.0, 1.0), line(0.0, 1.0, 1.0, 0.0), line(0.0, -1.0, -1.0, 0.0)];
        let mut result = Vector::zeros();
        let fail = linear_program2(&lines, 2.0, Vector::new(1.0, 0.0), false, &mut result);
        assert_eq!(fail, 2);
        let mut scratch = Vec::new();
        linear_program3(&lines, 1, fail, 2.0, &mut result, &mut scratch);
        assert!(lines[0].violation(result) <= 1e-12, "obstacle line violated: {result:?}");
        assert!((max_violation(&lines[1..], result) - 1.0).abs() < 1e-9, "{result:?}");
    }
}
