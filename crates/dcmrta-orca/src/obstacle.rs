//! Static polygonal obstacles as RVO2 stores them: a ring of vertices, where
//! each vertex also stands for the edge from it to the next vertex.
//!
//! Polygons are given counter-clockwise, so the obstacle's interior lies to the
//! left of every edge and agents are meant to stay on the right. A polygon of two
//! vertices is a segment (a "wall" that is solid from both sides). Concave
//! polygons are allowed: each vertex records whether it is convex, which the
//! ORCA line construction needs to know.

use crate::error::OrcaError;
use crate::math::{Real, Vector, is_finite, left_of, normalize};

/// One vertex of an obstacle polygon and the edge leaving it (RVO2's `Obstacle`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Obstacle {
    /// The vertex position.
    pub point: Vector,
    /// Unit vector from this vertex towards the next one (the edge direction).
    pub unit_dir: Vector,
    /// Whether the polygon is convex at this vertex (always true for segments and
    /// for vertices created by splitting an edge).
    pub is_convex: bool,
    /// Index of the next vertex of the same polygon (counter-clockwise).
    pub next: usize,
    /// Index of the previous vertex of the same polygon.
    pub prev: usize,
}

/// Appends a polygon's vertices to `obstacles`, linked into a ring, exactly as
/// RVO2's `addObstacle`. Returns the index of the first vertex.
///
/// Unlike RVO2 it rejects non-finite vertices and zero-length edges, whose
/// direction would be NaN.
pub(crate) fn push_polygon(
    obstacles: &mut Vec<Obstacle>,
    vertices: &[Vector],
) -> Result<usize, OrcaError> {
    let n = vertices.len();
    if n < 2 {
        return Err(OrcaError::TooFewVertices(n));
    }
    if let Some(v) = vertices.iter().find(|v| !is_finite(**v)) {
        return Err(OrcaError::NonFinite { what: "obstacle vertex", x: v.x, y: v.y });
    }
    for i in 0..n {
        let j = (i + 1) % n;
        if vertices[i] == vertices[j] {
            return Err(OrcaError::DegenerateEdge { first: i, second: j });
        }
    }

    let first = obstacles.len();
    for i in 0..n {
        let next_vertex = vertices[if i == n - 1 { 0 } else { i + 1 }];
        let prev_vertex = vertices[if i == 0 { n - 1 } else { i - 1 }];
        let is_convex = n == 2 || left_of(prev_vertex, vertices[i], next_vertex) >= 0.0;
        obstacles.push(Obstacle {
            point: vertices[i],
            unit_dir: normalize(next_vertex - vertices[i]),
            is_convex,
            next: first + if i == n - 1 { 0 } else { i + 1 },
            prev: first + if i == 0 { n - 1 } else { i - 1 },
        });
    }
    Ok(first)
}

/// Splits the edge leaving vertex `j1` at parameter `t` ∈ (0, 1) along it, as
/// RVO2's obstacle-tree construction does, and returns the new vertex's index.
/// The new vertex is convex (it lies on a straight edge) and inherits the edge
/// direction.
pub(crate) fn split_edge(obstacles: &mut Vec<Obstacle>, j1: usize, t: Real) -> usize {
    let j2 = obstacles[j1].next;
    let point = obstacles[j1].point + t * (obstacles[j2].point - obstacles[j1].point);
    let id = obstacles.len();
    obstacles.push(Obstacle {
        point,
        unit_dir: obstacles[j1].unit_dir,
        is_convex: true,
        next: j2,
        prev: j1,
    });
    obstacles[j1].next = id;
    obstacles[j2].prev = id;
    id
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: Real, y: Real) -> Vector {
        Vector::new(x, y)
    }

    #[test]
    fn polygons_become_rings_with_convexity() {
        let mut obstacles = Vec::new();
        // An L-shaped (concave) hexagon, counter-clockwise; the vertex at (1, 1) is reflex.
        let l_shape =
            [v(0.0, 0.0), v(2.0, 0.0), v(2.0, 1.0), v(1.0, 1.0), v(1.0, 2.0), v(0.0, 2.0)];
        assert_eq!(push_polygon(&mut obstacles, &l_shape), Ok(0));
        let convex: Vec<bool> = obstacles.iter().map(|o| o.is_convex).collect();
        assert_eq!(convex, [true, true, true, false, true, true]);
        assert_eq!(obstacles[5].next, 0);
        assert_eq!(obstacles[0].prev, 5);
        assert_eq!(obstacles[1].unit_dir, v(0.0, 1.0));

        // A segment appended afterwards: indices continue, both ends convex.
        assert_eq!(push_polygon(&mut obstacles, &[v(5.0, 5.0), v(5.0, 9.0)]), Ok(6));
        assert_eq!((obstacles[6].next, obstacles[7].next, obstacles[6].prev), (7, 6, 7));
        assert!(obstacles[6].is_convex && obstacles[7].is_convex);
    }

    #[test]
    fn invalid_polygons_are_rejected() {
        let cases: Vec<(Vec<Vector>, OrcaError)> = vec![
            (vec![], OrcaError::TooFewVertices(0)),
            (vec![v(1.0, 1.0)], OrcaError::TooFewVertices(1)),
            (vec![v(0.0, 0.0), v(0.0, 0.0)], OrcaError::DegenerateEdge { first: 0, second: 1 }),
            (
                vec![v(0.0, 0.0), v(1.0, 0.0), v(0.0, 0.0)],
                OrcaError::DegenerateEdge { first: 2, second: 0 },
            ),
            (
                vec![v(0.0, 0.0), v(Real::INFINITY, 0.0)],
                OrcaError::NonFinite { what: "obstacle vertex", x: Real::INFINITY, y: 0.0 },
            ),
        ];
        for (vertices, expected) in cases {
            let mut obstacles = Vec::new();
            assert_eq!(push_polygon(&mut obstacles, &vertices), Err(expected), "{vertices:?}");
            assert!(obstacles.is_empty());
        }
    }

    #[test]
    fn splitting_inserts_a_convex_vertex_in_the_ring() {
        let mut obstacles = Vec::new();
        push_polygon(&mut obstacles, &[v(0.0, 0.0), v(4.0, 0.0), v(0.0, 4.0)]).unwrap();
        let new = split_edge(&mut obstacles, 0, 0.25);
        assert_eq!(new, 3);
        assert_eq!(obstacles[3].point, v(1.0, 0.0));
        assert_eq!((obstacles[0].next, obstacles[3].next, obstacles[1].prev), (3, 1, 3));
        assert!(obstacles[3].is_convex);
        assert_eq!(obstacles[3].unit_dir, obstacles[0].unit_dir);
    }
}
