//! The grid type: cells, cell classes and the validated [`Layout`].

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use crate::LayoutError;

/// Largest accepted width or height, so that `width * height` always fits in `u32` indices and
/// a request cannot make the service allocate an absurd grid.
pub const MAX_SIDE: u32 = 4096;

/// A grid cell: `x` is the column, `y` the row (0 = top row).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Cell {
    /// Column, 0 at the left.
    pub x: u32,
    /// Row, 0 at the top.
    pub y: u32,
}

impl Cell {
    /// The cell at column `x`, row `y`.
    pub const fn new(x: u32, y: u32) -> Self {
        Self { x, y }
    }

    /// Centre of the cell in continuous cell units: `(x + 0.5, y + 0.5)`.
    pub fn centre(self) -> (f64, f64) {
        (f64::from(self.x) + 0.5, f64::from(self.y) + 0.5)
    }

    /// Euclidean distance between the centres of two cells, in cells.
    pub fn euclidean(self, other: Cell) -> f64 {
        let dx = f64::from(self.x) - f64::from(other.x);
        let dy = f64::from(self.y) - f64::from(other.y);
        (dx * dx + dy * dy).sqrt()
    }
}

impl std::fmt::Display for Cell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "({}, {})", self.x, self.y)
    }
}

/// What occupies a cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CellKind {
    /// Open floor.
    Free,
    /// An obstacle: wall, rack, shelf.
    Blocked,
    /// Open floor from which a shelf is served (a task origin region).
    Pickup,
    /// Open floor at a station (a task destination region).
    Drop,
}

impl CellKind {
    /// Whether a robot may stand on a cell of this kind.
    pub fn is_passable(self) -> bool {
        !matches!(self, CellKind::Blocked)
    }
}

/// A validated warehouse grid.
///
/// Invariants (checked by [`Layout::new`]): `1 ≤ width, height ≤ 4096`, at least one passable
/// cell, and every declared pickup or drop cell lies in the *main area*: the largest
/// 4-connected component of passable cells (ties go to the component containing the
/// first passable cell in row-major order). Robots and tasks are only placed in the main area.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    name: String,
    width: u32,
    height: u32,
    cells: Vec<CellKind>,
    /// `true` for cells of the main area.
    main: Vec<bool>,
    /// Real-world side of one cell in metres (informational; 0.5 for the SBPL layouts).
    cell_size_m: f64,
}

/// Checks that a `width × height` grid is within `1×1 ..= MAX_SIDE×MAX_SIDE`: the one size
/// rule of every layout, checked before anything of that size is allocated.
///
/// # Errors
///
/// [`LayoutError::Dimensions`] saying the size is outside the bounds.
pub fn check_size(width: u32, height: u32) -> Result<(), LayoutError> {
    if !(1..=MAX_SIDE).contains(&width) || !(1..=MAX_SIDE).contains(&height) {
        return Err(LayoutError::Dimensions(format!(
            "{width}×{height} is outside 1×1 ..= {MAX_SIDE}×{MAX_SIDE}"
        )));
    }
    Ok(())
}

impl Layout {
    /// Builds and validates a layout from row-major cells (`cells[y * width + x]`).
    pub fn new(
        name: impl Into<String>,
        width: u32,
        height: u32,
        cells: Vec<CellKind>,
    ) -> Result<Self, LayoutError> {
        check_size(width, height)?;
        let expected = width as usize * height as usize;
        if cells.len() != expected {
            return Err(LayoutError::Dimensions(format!(
                "{width}×{height} needs {expected} cells, got {}",
                cells.len()
            )));
        }
        let main = main_area(width, height, &cells).ok_or(LayoutError::NoFreeCell)?;
        let has = |k: CellKind| cells.contains(&k);
        match (has(CellKind::Pickup), has(CellKind::Drop)) {
            (true, false) => {
                return Err(LayoutError::MissingRegion { present: "pickup", missing: "drop" });
            }
            (false, true) => {
                return Err(LayoutError::MissingRegion { present: "drop", missing: "pickup" });
            }
            _ => {}
        }
        for (i, kind) in cells.iter().enumerate() {
            let label = match kind {
                CellKind::Pickup => "pickup",
                CellKind::Drop => "drop",
                _ => continue,
            };
            if !main[i] {
                return Err(LayoutError::Unreachable {
                    kind: label,
                    x: (i % width as usize) as u32,
                    y: (i / width as usize) as u32,
                });
            }
        }
        Ok(Self { name: name.into(), width, height, cells, main, cell_size_m: 1.0 })
    }

    /// The same layout with another cell size in metres.
    pub fn with_cell_size(mut self, metres: f64) -> Self {
        self.cell_size_m = metres;
        self
    }

    /// The same layout under another name.
    pub fn with_name(mut self, name: impl Into<String>) -> Self {
        self.name = name.into();
        self
    }

    /// The layout's name (a built-in name or the name the caller gave).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of columns.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Number of rows.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Number of cells, `width × height`.
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// Always `false`: a layout has at least one cell.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// Real-world side of one cell in metres.
    pub fn cell_size_m(&self) -> f64 {
        self.cell_size_m
    }

    /// Whether `cell` lies inside the grid.
    pub fn contains(&self, cell: Cell) -> bool {
        cell.x < self.width && cell.y < self.height
    }

    /// Row-major index of `cell`. The cell must be inside the grid.
    pub fn index(&self, cell: Cell) -> usize {
        debug_assert!(self.contains(cell));
        cell.y as usize * self.width as usize + cell.x as usize
    }

    /// The cell with row-major index `index`.
    pub fn cell(&self, index: usize) -> Cell {
        let w = self.width as usize;
        Cell::new((index % w) as u32, (index / w) as u32)
    }

    /// The kind of `cell`, or `None` outside the grid.
    pub fn kind(&self, cell: Cell) -> Option<CellKind> {
        self.contains(cell).then(|| self.cells[self.index(cell)])
    }

    /// All cells' kinds in row-major order.
    pub fn kinds(&self) -> &[CellKind] {
        &self.cells
    }

    /// Whether `cell` is inside the grid and passable.
    pub fn is_passable(&self, cell: Cell) -> bool {
        self.kind(cell).is_some_and(CellKind::is_passable)
    }

    /// Whether `cell` is in the main area (see [`Layout`]).
    pub fn in_main_area(&self, cell: Cell) -> bool {
        self.contains(cell) && self.main[self.index(cell)]
    }

    /// The cells of the main area in row-major order.
    pub fn main_area(&self) -> Vec<Cell> {
        self.cells_where(|i, _| self.main[i])
    }

    /// Declared cells of `kind`, in row-major order.
    pub fn cells_of(&self, kind: CellKind) -> Vec<Cell> {
        self.cells_where(|_, k| k == kind)
    }

    /// Task origin region: the declared pickup cells; for layouts that declare none (such as
    /// the SBPL files, which only know free and blocked), the main-area cells that touch an
    /// obstacle on one of their four sides (shelf access). Falls back to
    /// the whole main area for an obstacle-free grid.
    pub fn pickup_region(&self) -> Vec<Cell> {
        let declared = self.cells_of(CellKind::Pickup);
        if !declared.is_empty() {
            return declared;
        }
        let beside_obstacle = self.cells_where(|i, _| self.main[i] && self.touches_blocked(i));
        if beside_obstacle.is_empty() { self.main_area() } else { beside_obstacle }
    }

    /// Task destination region: the declared drop cells; for layouts that declare none, the
    /// main-area cells in the first and last columns (stations along the side walls), or the
    /// whole main area if those columns hold none.
    pub fn drop_region(&self) -> Vec<Cell> {
        let declared = self.cells_of(CellKind::Drop);
        if !declared.is_empty() {
            return declared;
        }
        let last = self.width - 1;
        let sides = self.cells_where(|i, _| {
            let x = (i % self.width as usize) as u32;
            self.main[i] && (x == 0 || x == last)
        });
        if sides.is_empty() { self.main_area() } else { sides }
    }

    /// The passable 4-neighbours of `cell` (left, right, up, down order).
    pub fn neighbours4(&self, cell: Cell) -> impl Iterator<Item = Cell> + '_ {
        let (x, y) = (cell.x as i64, cell.y as i64);
        [(x - 1, y), (x + 1, y), (x, y - 1), (x, y + 1)].into_iter().filter_map(move |(nx, ny)| {
            let c = Cell::new(u32::try_from(nx).ok()?, u32::try_from(ny).ok()?);
            self.is_passable(c).then_some(c)
        })
    }

    /// The layout scaled by an integer `factor`: every cell becomes a `factor × factor` block of
    /// the same kind (how the DC-MRTA authors made their 256×256 layouts from 64×64 ones).
    pub fn expand(&self, factor: u32, name: impl Into<String>) -> Result<Self, LayoutError> {
        let (w, h) = (self.width.saturating_mul(factor), self.height.saturating_mul(factor));
        if factor == 0 || w > MAX_SIDE || h > MAX_SIDE {
            return Err(LayoutError::Dimensions(format!(
                "expanding {}×{} by {factor} is outside 1×1 ..= {MAX_SIDE}×{MAX_SIDE}",
                self.width, self.height
            )));
        }
        let mut cells = Vec::with_capacity(w as usize * h as usize);
        for y in 0..h {
            for x in 0..w {
                cells.push(self.cells[self.index(Cell::new(x / factor, y / factor))]);
            }
        }
        Ok(Layout::new(name, w, h, cells)?.with_cell_size(self.cell_size_m / f64::from(factor)))
    }

    /// The grid as text, one row per line: `.` free, `#` blocked, `P` pickup, `D` drop.
    pub fn to_ascii(&self) -> String {
        let mut s = String::with_capacity(self.cells.len() + self.height as usize);
        for row in self.cells.chunks(self.width as usize) {
            s.extend(row.iter().map(|k| match k {
                CellKind::Free => '.',
                CellKind::Blocked => '#',
                CellKind::Pickup => 'P',
                CellKind::Drop => 'D',
            }));
            s.push('\n');
        }
        s
    }

    fn cells_where(&self, keep: impl Fn(usize, CellKind) -> bool) -> Vec<Cell> {
        (0..self.cells.len()).filter(|&i| keep(i, self.cells[i])).map(|i| self.cell(i)).collect()
    }

    fn touches_blocked(&self, index: usize) -> bool {
        let c = self.cell(index);
        let (x, y) = (c.x as i64, c.y as i64);
        [(x - 1, y), (x + 1, y), (x, y - 1), (x, y + 1)].into_iter().any(|(nx, ny)| {
            nx >= 0
                && ny >= 0
                && (nx as u32) < self.width
                && (ny as u32) < self.height
                && self.cells[ny as usize * self.width as usize + nx as usize] == CellKind::Blocked
        })
    }
}

/// Marks the largest 4-connected passable component; `None` when nothing is passable.
fn main_area(width: u32, height: u32, cells: &[CellKind]) -> Option<Vec<bool>> {
    let (w, h) = (width as usize, height as usize);
    let mut component = vec![u32::MAX; cells.len()];
    let mut best: Option<(usize, u32)> = None;
    let mut queue = VecDeque::new();
    let mut next_id = 0u32;
    for start in 0..cells.len() {
        if !cells[start].is_passable() || component[start] != u32::MAX {
            continue;
        }
        let id = next_id;
        next_id += 1;
        component[start] = id;
        queue.push_back(start);
        let mut size = 0usize;
        while let Some(i) = queue.pop_front() {
            size += 1;
            let (x, y) = (i % w, i / w);
            let mut visit = |j: usize| {
                if cells[j].is_passable() && component[j] == u32::MAX {
                    component[j] = id;
                    queue.push_back(j);
                }
            };
            if x > 0 {
                visit(i - 1);
            }
            if x + 1 < w {
                visit(i + 1);
            }
            if y > 0 {
                visit(i - w);
            }
            if y + 1 < h {
                visit(i + w);
            }
        }
        if best.is_none_or(|(s, _)| size > s) {
            best = Some((size, id));
        }
    }
    let (_, id) = best?;
    Some(component.iter().map(|&c| c == id).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(rows: &[&str]) -> Result<Layout, LayoutError> {
        let width = rows[0].len() as u32;
        let cells = rows
            .iter()
            .flat_map(|r| r.chars())
            .map(|c| match c {
                '#' => CellKind::Blocked,
                'P' => CellKind::Pickup,
                'D' => CellKind::Drop,
                _ => CellKind::Free,
            })
            .collect();
        Layout::new("t", width, rows.len() as u32, cells)
    }

    #[test]
    fn main_area_is_largest_component() {
        let l = grid(&["..#.", "..#.", "###."]).unwrap();
        assert!(l.in_main_area(Cell::new(0, 0)));
        assert!(!l.in_main_area(Cell::new(3, 0)));
        assert_eq!(l.main_area().len(), 4);
    }

    #[test]
    fn rejects_unreachable_pickup_and_missing_regions() {
        assert_eq!(
            grid(&["..#P", "D.#.", "....", "####", "..P."]).unwrap_err(),
            LayoutError::Unreachable { kind: "pickup", x: 2, y: 4 }
        );
        assert_eq!(
            grid(&["P..", "..."]).unwrap_err(),
            LayoutError::MissingRegion { present: "pickup", missing: "drop" }
        );
        assert_eq!(grid(&["##", "##"]).unwrap_err(), LayoutError::NoFreeCell);
    }

    #[test]
    fn derived_regions() {
        let l = grid(&["....", ".#..", "...."]).unwrap();
        assert_eq!(
            l.pickup_region(),
            vec![Cell::new(1, 0), Cell::new(0, 1), Cell::new(2, 1), Cell::new(1, 2)]
        );
        assert_eq!(l.drop_region().len(), 6);
    }

    #[test]
    fn expand_repeats_cells() {
        let l = grid(&[".#", ".."]).unwrap().expand(2, "x").unwrap();
        assert_eq!(l.to_ascii(), "..##\n..##\n....\n....\n");
    }
}
