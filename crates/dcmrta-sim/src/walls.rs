//! Grid walls as obstacle polygons for continuous motion.
//!
//! Every boundary between the *main area* (the reachable free cells) and everything else —
//! blocked cells, unreachable pockets, the outside of the grid — is traced into closed loops,
//! oriented with the obstacle on the left of each edge: shelves and walls inside the floor
//! become counter-clockwise polygons, and the outline around the floor becomes one clockwise
//! polygon (RVO2's convention for an enclosing obstacle). Collinear edges are merged, so a
//! shelf block of any size is four vertices, not one square per cell.
//!
//! Coordinates are in cells: cell `(x, y)` is the square `[x, x+1) × [y, y+1)`.

use std::collections::HashMap;

use dcmrta_layout::{Cell, Layout};

/// A closed polygon as its vertices in order; the obstacle lies to the left of each edge
/// `v[i] → v[i+1]` (counter-clockwise for a solid obstacle, clockwise for an enclosure).
pub type Polygon = Vec<(f64, f64)>;

/// Whether `(x, y)` is outside the main area (blocked, unreachable, or off the grid).
fn solid(layout: &Layout, x: i64, y: i64) -> bool {
    if x < 0 || y < 0 {
        return true;
    }
    !layout.in_main_area(Cell::new(x as u32, y as u32))
}

/// The boundary loops of the layout's main area.
pub fn wall_polygons(layout: &Layout) -> Vec<Polygon> {
    // Directed unit edges keyed by their start lattice point. Edge directions follow from
    // "solid on the left" (left of direction (dx, dy) is (-dy, dx)).
    let mut edges: HashMap<(i64, i64), Vec<(i64, i64)>> = HashMap::new();
    let mut count = 0usize;
    for cell in layout.main_area() {
        let (x, y) = (i64::from(cell.x), i64::from(cell.y));
        let mut add = |from: (i64, i64), to: (i64, i64)| {
            edges.entry(from).or_default().push(to);
            count += 1;
        };
        if solid(layout, x, y - 1) {
            add((x + 1, y), (x, y));
        }
        if solid(layout, x + 1, y) {
            add((x + 1, y + 1), (x + 1, y));
        }
        if solid(layout, x, y + 1) {
            add((x, y + 1), (x + 1, y + 1));
        }
        if solid(layout, x - 1, y) {
            add((x, y), (x, y + 1));
        }
    }
    // Deterministic order of loop starts, whatever the hash map does.
    let mut starts: Vec<(i64, i64)> = edges.keys().copied().collect();
    starts.sort_unstable();
    let mut polygons = Vec::new();
    let mut used = 0usize;
    for start in starts {
        while let Some(first) = edges.get_mut(&start).and_then(Vec::pop) {
            let mut points = vec![start];
            let (mut prev, mut at) = (start, first);
            used += 1;
            while at != start {
                points.push(at);
                let outgoing =
                    edges.get_mut(&at).expect("every traced vertex has an outgoing edge");
                // At a pinch point (two solid cells touching diagonally) two edges leave the
                // vertex; take the left turn, which stays around the same solid region, so the
                // loops touch at the point instead of crossing.
                let dir = (at.0 - prev.0, at.1 - prev.1);
                let pick = if outgoing.len() == 1 {
                    0
                } else {
                    let left = (-dir.1, dir.0);
                    outgoing.iter().position(|&n| (n.0 - at.0, n.1 - at.1) == left).unwrap_or(0)
                };
                let next = outgoing.swap_remove(pick);
                used += 1;
                prev = at;
                at = next;
            }
            polygons.push(simplify(&points));
        }
    }
    debug_assert_eq!(used, count, "every edge belongs to exactly one loop");
    polygons
}

/// Drops vertices where the loop goes straight on.
fn simplify(points: &[(i64, i64)]) -> Polygon {
    let n = points.len();
    (0..n)
        .filter(|&i| {
            let (a, b, c) = (points[(i + n - 1) % n], points[i], points[(i + 1) % n]);
            (b.0 - a.0) * (c.1 - b.1) - (b.1 - a.1) * (c.0 - b.0) != 0
        })
        .map(|i| (points[i].0 as f64, points[i].1 as f64))
        .collect()
}

/// Twice the signed area (shoelace); positive for counter-clockwise loops.
pub fn signed_area2(p: &Polygon) -> f64 {
    let n = p.len();
    (0..n).map(|i| p[i].0 * p[(i + 1) % n].1 - p[(i + 1) % n].0 * p[i].1).sum()
}

#[cfg(test)]
mod tests {
    use dcmrta_layout::{CellKind, Layout, builtin};

    use super::*;

    fn grid(rows: &[&str]) -> Layout {
        let cells = rows
            .iter()
            .flat_map(|r| r.chars())
            .map(|c| if c == '#' { CellKind::Blocked } else { CellKind::Free })
            .collect();
        Layout::new("t", rows[0].len() as u32, rows.len() as u32, cells).unwrap()
    }

    #[test]
    fn open_grid_is_one_clockwise_outline() {
        let p = wall_polygons(&grid(&["...", "..."]));
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].len(), 4);
        assert_eq!(signed_area2(&p[0]), -12.0, "clockwise, area 6");
    }

    #[test]
    fn shelf_block_is_one_ccw_rectangle() {
        let p = wall_polygons(&grid(&[".....", ".##..", ".##..", "....."]));
        assert_eq!(p.len(), 2);
        let mut areas: Vec<f64> = p.iter().map(signed_area2).collect();
        areas.sort_by(f64::total_cmp);
        assert_eq!(areas, vec![-40.0, 8.0]);
        assert!(p.iter().all(|p| p.len() == 4));
    }

    #[test]
    fn wall_touching_the_edge_joins_the_outline() {
        let p = wall_polygons(&grid(&["..#..", "..#..", "....."]));
        assert_eq!(p.len(), 1);
        assert_eq!(signed_area2(&p[0]), -2.0 * 13.0);
        assert_eq!(p[0].len(), 8);
    }

    #[test]
    fn diagonal_pinch_gives_separate_loops() {
        let p = wall_polygons(&grid(&["....", ".#..", "..#.", "...."]));
        assert_eq!(p.len(), 3, "{p:?}");
        assert_eq!(p.iter().filter(|p| signed_area2(p) > 0.0).count(), 2);
    }

    #[test]
    fn paper_layouts_have_few_vertices() {
        for name in ["A", "B", "C", "D", "E"] {
            let l = builtin(name).unwrap();
            let p = wall_polygons(&l);
            let vertices: usize = p.iter().map(Vec::len).sum();
            // Total area enclosed = the main area.
            let area: f64 = p.iter().map(|p| -signed_area2(p) / 2.0).sum();
            assert_eq!(area, l.main_area().len() as f64, "{name}");
            assert!(vertices < 400, "{name}: {vertices} vertices");
        }
    }
}
