//! Helpers shared by the unit tests.

use dcmrta_layout::{Cell, CellKind, Layout};

use crate::Connectivity;

/// A hand-made case: (rows, connectivity, from, to, expected distance).
pub(crate) type Case = (&'static [&'static str], Connectivity, (u32, u32), (u32, u32), Option<f64>);

/// A layout from ASCII rows: `#` blocked, anything else free.
pub(crate) fn grid(rows: &[&str]) -> Layout {
    let width = rows[0].len() as u32;
    let cells = rows
        .iter()
        .flat_map(|r| r.chars())
        .map(|c| if c == '#' { CellKind::Blocked } else { CellKind::Free })
        .collect();
    Layout::new("test", width, rows.len() as u32, cells).expect("valid test layout")
}

/// Asserts that `path` runs from `from` to `to` over passable cells, each step a legal move
/// under `conn` (no corner cutting), with total cost `length` (to 1e-4).
pub(crate) fn assert_valid_path(
    layout: &Layout,
    conn: Connectivity,
    path: &[Cell],
    from: Cell,
    to: Cell,
    length: f64,
) {
    assert_eq!(path.first(), Some(&from), "path {path:?} must start at {from}");
    assert_eq!(path.last(), Some(&to), "path {path:?} must end at {to}");
    assert!(path.iter().all(|&c| layout.is_passable(c)), "path {path:?} crosses an obstacle");
    let mut total = 0.0;
    for pair in path.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let (dx, dy) = (a.x.abs_diff(b.x), a.y.abs_diff(b.y));
        total += match (dx, dy, conn) {
            (1, 0, _) | (0, 1, _) => 1.0,
            (1, 1, Connectivity::Eight) => {
                let side1 = Cell::new(b.x, a.y);
                let side2 = Cell::new(a.x, b.y);
                assert!(
                    layout.is_passable(side1) && layout.is_passable(side2),
                    "diagonal {a}→{b} cuts a corner"
                );
                std::f64::consts::SQRT_2
            }
            _ => panic!("{a}→{b} is not a {conn:?} move"),
        };
    }
    assert!((total - length).abs() < 1e-4, "path length {total} ≠ {length}: {path:?}");
}
