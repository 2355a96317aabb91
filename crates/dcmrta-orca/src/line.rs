//! The directed line that bounds one ORCA half-plane of permitted velocities.

use crate::math::Vector;

/// A directed line in velocity space (RVO2's `Line`).
///
/// It stands for the half-plane of velocities lying on or to the **left** of the
/// line when looking along `direction`: a velocity `v` is permitted exactly when
/// `det(direction, point − v) ≤ 0`. Each neighbouring agent or obstacle edge
/// contributes one such half-plane; the new velocity is the permitted velocity
/// closest to the preferred one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Line {
    /// A velocity on the boundary of the half-plane (length units per second).
    pub point: Vector,
    /// Unit vector along the boundary; permitted velocities lie to its left.
    pub direction: Vector,
}

impl Line {
    /// How far (in velocity units) `v` lies on the forbidden side of the line:
    /// positive when `v` violates the constraint, zero or negative when it
    /// satisfies it. This is the quantity `linearProgram3` minimises.
    #[inline(always)]
    pub fn violation(&self, v: Vector) -> crate::math::Real {
        crate::math::det(self.direction, self.point - v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permitted_side_is_the_left_of_the_direction() {
        // Boundary: the x axis, pointing right; permitted: y >= 0.
        let line = Line { point: Vector::new(0.0, 0.0), direction: Vector::new(1.0, 0.0) };
        let cases = [
            (Vector::new(3.0, 2.0), -2.0),
            (Vector::new(-1.0, -0.5), 0.5),
            (Vector::new(5.0, 0.0), 0.0),
        ];
        for (v, expected) in cases {
            assert_eq!(line.violation(v), expected, "{v:?}");
        }
    }
}
