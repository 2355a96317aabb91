//! Scalar and 2-D vector helpers shared by every part of the ORCA port.
//!
//! These mirror RVO2's `Vector2.h` / `Definitions.h` (`absSq`, `det`, `leftOf`,
//! `distSqPointLineSegment`, `sqr`, `RVO_EPSILON`). They are written out component
//! by component instead of going through nalgebra's generic norm/dot machinery
//! for two reasons: the evaluation order of every floating-point operation is then
//! fixed by this file (bit-for-bit determinism does not depend on a library's
//! internal iteration order), and the hot loops stay cheap even in unoptimised
//! test builds.

/// The scalar type of all positions (metres, or any consistent length unit),
/// velocities (length units per second) and times (seconds).
///
/// RVO2 uses `float`; this port uses `f64` (see the crate documentation's list of
/// deviations).
pub type Real = f64;

/// A 2-D vector: a position in the plane, a displacement, or a velocity.
pub type Vector = nalgebra::Vector2<Real>;

/// RVO2's `RVO_EPSILON`: the tolerance below which determinants are treated as
/// zero (parallel lines) and below which points count as lying on a line.
pub const RVO_EPSILON: Real = 1e-5;

/// Squares a scalar (`sqr` in RVO2).
#[inline(always)]
pub fn sqr(a: Real) -> Real {
    a * a
}

/// Dot product `a · b` (RVO2's `operator*` between two vectors).
#[inline(always)]
pub fn dot(a: Vector, b: Vector) -> Real {
    a.x * b.x + a.y * b.y
}

/// Squared Euclidean length `|a|²` (`absSq`).
#[inline(always)]
pub fn abs_sq(a: Vector) -> Real {
    a.x * a.x + a.y * a.y
}

/// Euclidean length `|a|` (`abs`).
#[inline(always)]
pub fn abs(a: Vector) -> Real {
    abs_sq(a).sqrt()
}

/// `a / s` the way RVO2's `Vector2::operator/` computes it: multiplying by the
/// reciprocal `1/s` (one division instead of two; kept so that results follow
/// the reference's rounding).
#[inline(always)]
pub fn div(a: Vector, s: Real) -> Vector {
    let inv_s = 1.0 / s;
    Vector::new(a.x * inv_s, a.y * inv_s)
}

/// Unit vector in the direction of `a` (`normalize`). Like RVO2 it divides by
/// the length without a guard: callers make sure `a` is not zero.
#[inline(always)]
pub fn normalize(a: Vector) -> Vector {
    div(a, abs(a))
}

/// 2-D cross product (determinant of the 2×2 matrix with rows `a`, `b`): positive
/// when `b` points to the left of `a` (`det`).
#[inline(always)]
pub fn det(a: Vector, b: Vector) -> Real {
    a.x * b.y - a.y * b.x
}

/// Signed area test: positive when `c` lies to the left of the directed line
/// from `a` to `b` (`leftOf`). Its magnitude is the distance from the line times
/// `|b − a|`.
#[inline(always)]
pub fn left_of(a: Vector, b: Vector, c: Vector) -> Real {
    det(a - c, b - a)
}

/// Squared distance from point `c` to the segment `a`–`b`
/// (`distSqPointLineSegment`). `a` and `b` must differ; obstacles with
/// zero-length edges are rejected when they are added.
#[inline(always)]
pub fn dist_sq_point_line_segment(a: Vector, b: Vector, c: Vector) -> Real {
    let r = dot(c - a, b - a) / abs_sq(b - a);
    if r < 0.0 {
        abs_sq(c - a)
    } else if r > 1.0 {
        abs_sq(c - b)
    } else {
        abs_sq(c - (a + r * (b - a)))
    }
}

/// True when both components are finite (neither NaN nor infinite).
#[inline(always)]
pub fn is_finite(v: Vector) -> bool {
    v.x.is_finite() && v.y.is_finite()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primitives_match_their_definitions() {
        let cases: [(Vector, Vector, Real, Real); 3] = [
            (Vector::new(1.0, 0.0), Vector::new(0.0, 1.0), 0.0, 1.0),
            (Vector::new(2.0, 3.0), Vector::new(4.0, -1.0), 5.0, -14.0),
            (Vector::new(-1.5, 0.5), Vector::new(-1.5, 0.5), 2.5, 0.0),
        ];
        for (a, b, d, x) in cases {
            assert_eq!(dot(a, b), d, "dot {a:?} {b:?}");
            assert_eq!(det(a, b), x, "det {a:?} {b:?}");
        }
        assert_eq!(abs(Vector::new(3.0, 4.0)), 5.0);
        assert_eq!(normalize(Vector::new(0.0, -2.0)), Vector::new(0.0, -1.0));
        // (0,1) is left of the x axis pointing right.
        assert!(left_of(Vector::zeros(), Vector::new(1.0, 0.0), Vector::new(0.0, 1.0)) > 0.0);
        assert!(left_of(Vector::zeros(), Vector::new(1.0, 0.0), Vector::new(0.0, -1.0)) < 0.0);
    }

    #[test]
    fn point_segment_distance_covers_all_three_regions() {
        let a = Vector::new(0.0, 0.0);
        let b = Vector::new(4.0, 0.0);
        let cases = [
            (Vector::new(-3.0, 4.0), 25.0), // before a: distance to a
            (Vector::new(2.0, -3.0), 9.0),  // beside the segment: distance to the line
            (Vector::new(7.0, 4.0), 25.0),  // past b: distance to b
        ];
        for (c, expected) in cases {
            assert_eq!(dist_sq_point_line_segment(a, b, c), expected, "{c:?}");
        }
    }
}
