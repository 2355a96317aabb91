//! A deterministic warehouse generator, for layouts of any size between the paper's 64×64
//! floors and 1024×1024 stress tests.
//!
//! The floor, inside a free `margin` along all four walls:
//!
//! ```text
//!   D..................................     D  drop station (left and right walls)
//!   D..########.########..########.....     #  shelf block: shelf_length × shelf_depth
//!   ...########.########..########.....     .  free; the free cells touching a shelf
//!   ...................................        are pickup cells
//!   ...................................        rows between bands: aisle_width
//!   ...########.########..########....D     1-cell gap between blocks (block_gap),
//!   ...########.########..########....D     wider cross aisle every cross_aisle_every
//!   ...................................     blocks (cross_aisle_width)
//! ```
//!
//! * Horizontal *bands* of shelves, each `shelf_depth` rows deep, are separated by
//!   `aisle_width` free rows. With the default depth of 2 every shelf cell faces an aisle.
//! * Along a band, blocks of `shelf_length` cells are separated by `block_gap` free cells, and
//!   after every `cross_aisle_every` blocks by a cross aisle of `cross_aisle_width` cells
//!   instead, so robots need not drive around a whole band.
//! * As many bands and blocks as fit are placed, and the whole pattern is centred; leftover
//!   space widens the margins.
//! * Free cells with a shelf as 4-neighbour are [`CellKind::Pickup`]; `stations_per_side`
//!   stations of `station_length` cells each, evenly spaced, are [`CellKind::Drop`] cells in
//!   the first and last columns (the walls where goods leave, as in the SBPL layouts'
//!   derived drop region). Drop wins where the two meet.
//! * Cells are 0.5 m, like the authors' 64×64 layouts.
//!
//! Every free cell is connected (margins and aisles are at least one cell wide), so the
//! layout always passes [`Layout::new`].
//!
//! Defaults ([`WarehouseParams::default`], a 64×64 floor): depth 2, length 10, gap 1, aisle
//! 2, a cross aisle of width 2 every 3 blocks, margin 3, 4 stations of 2 cells per side.
//! [`WarehouseParams::for_size`] keeps those and only shrinks the margin and the shelf length
//! for small floors and adds stations on tall ones.

use serde::{Deserialize, Serialize};

use crate::{CellKind, Layout, LayoutError, check_size};

/// Side of a generated cell in metres, matching the SBPL layouts' `cellsize(meters): 0.5`.
pub const GENERATED_CELL_SIZE_M: f64 = 0.5;

/// Parameters of [`generate`]. All lengths are in cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(default)]
pub struct WarehouseParams {
    /// Grid width (columns).
    pub width: u32,
    /// Grid height (rows).
    pub height: u32,
    /// Rows of shelf cells per band (default 2: every shelf cell faces an aisle).
    pub shelf_depth: u32,
    /// Columns of shelf cells per block (default 10).
    pub shelf_length: u32,
    /// Free columns between neighbouring blocks of the same group (default 1; 0 joins them).
    pub block_gap: u32,
    /// Free rows between bands (default 2: two robots can pass).
    pub aisle_width: u32,
    /// Blocks between two cross aisles (default 3).
    pub cross_aisle_every: u32,
    /// Width of a cross aisle in columns (default 2).
    pub cross_aisle_width: u32,
    /// Free border along all four walls (default 3; at least 1 so that every aisle connects).
    pub margin: u32,
    /// Drop stations on each of the left and right walls (default 4).
    pub stations_per_side: u32,
    /// Rows per drop station (default 2).
    pub station_length: u32,
}

impl Default for WarehouseParams {
    /// The 64×64 defaults listed in the [module documentation](self).
    fn default() -> Self {
        Self {
            width: 64,
            height: 64,
            shelf_depth: 2,
            shelf_length: 10,
            block_gap: 1,
            aisle_width: 2,
            cross_aisle_every: 3,
            cross_aisle_width: 2,
            margin: 3,
            stations_per_side: 4,
            station_length: 2,
        }
    }
}

impl WarehouseParams {
    /// Defaults adapted to a `width × height` floor: the margin is 2 below 64 cells and 3 from
    /// there, the shelf length at most half the space inside the margins (so small floors
    /// still get shelves), and one station per 16 rows on each side. Valid for every size from
    /// 8×8 to 4096×4096.
    pub fn for_size(width: u32, height: u32) -> Self {
        let margin = if width.min(height) < 64 { 2 } else { 3 };
        let inner_w = width.saturating_sub(2 * margin);
        Self {
            width,
            height,
            margin,
            shelf_length: (inner_w / 2).clamp(2, 10),
            stations_per_side: (height / 16).max(1),
            ..Self::default()
        }
    }
}

/// Builds the warehouse described by `params` (see the [module documentation](self)),
/// named `gen:WxH`.
///
/// # Errors
///
/// [`LayoutError::Dimensions`] when the size is outside `1..=4096`, a length that must be
/// positive is 0, or the shelves or stations do not fit; the message says which.
pub fn generate(params: &WarehouseParams) -> Result<Layout, LayoutError> {
    let p = params;
    let dims = |m: String| LayoutError::Dimensions(m);
    check_size(p.width, p.height)?;
    for (value, what) in [
        (p.shelf_depth, "shelf_depth"),
        (p.shelf_length, "shelf_length"),
        (p.aisle_width, "aisle_width"),
        (p.cross_aisle_every, "cross_aisle_every"),
        (p.cross_aisle_width, "cross_aisle_width"),
        (p.margin, "margin"),
        (p.stations_per_side, "stations_per_side"),
        (p.station_length, "station_length"),
    ] {
        if value == 0 {
            return Err(dims(format!("{what} must be at least 1")));
        }
    }
    // u64 so that absurd parameters cannot overflow.
    let (w, h) = (u64::from(p.width), u64::from(p.height));
    let margin = u64::from(p.margin);
    let (inner_w, inner_h) = (w.saturating_sub(2 * margin), h.saturating_sub(2 * margin));
    let (depth, length) = (u64::from(p.shelf_depth), u64::from(p.shelf_length));
    if inner_w < length || inner_h < depth {
        return Err(dims(format!(
            "a {length}×{depth} shelf block does not fit in {}×{} with margin {margin} \
             (needs at least {}×{})",
            p.width,
            p.height,
            length + 2 * margin,
            depth + 2 * margin
        )));
    }
    let stations = u64::from(p.stations_per_side) * u64::from(p.station_length);
    if stations > h {
        return Err(dims(format!(
            "{} stations of {} rows do not fit in height {}",
            p.stations_per_side, p.station_length, p.height
        )));
    }

    // Bands: n·depth + (n−1)·aisle ≤ inner_h.
    let aisle = u64::from(p.aisle_width);
    let bands = (inner_h + aisle) / (depth + aisle);
    let used_h = bands * depth + (bands - 1) * aisle;
    let top = margin + (inner_h - used_h) / 2;
    // Block starts along a band, relative to the first block.
    let mut starts = vec![0u64];
    loop {
        let i = starts.len() as u64;
        let step = if i.is_multiple_of(u64::from(p.cross_aisle_every)) {
            u64::from(p.cross_aisle_width)
        } else {
            u64::from(p.block_gap)
        };
        let next = starts[starts.len() - 1] + length + step;
        if next + length > inner_w {
            break;
        }
        starts.push(next);
    }
    let used_w = starts[starts.len() - 1] + length;
    let left = margin + (inner_w - used_w) / 2;

    let (wu, hu) = (w as usize, h as usize);
    let mut cells = vec![CellKind::Free; wu * hu];
    for band in 0..bands {
        let y0 = top + band * (depth + aisle);
        for y in y0..y0 + depth {
            for &s in &starts {
                let x0 = left + s;
                cells[y as usize * wu + x0 as usize..(y * w + x0 + length) as usize]
                    .fill(CellKind::Blocked);
            }
        }
    }
    // Pickup: free cells beside a shelf.
    let blocked = |x: usize, y: usize| cells[y * wu + x] == CellKind::Blocked;
    let mut pickup = Vec::new();
    for y in 0..hu {
        for x in 0..wu {
            if blocked(x, y) {
                continue;
            }
            let beside = (x > 0 && blocked(x - 1, y))
                || (x + 1 < wu && blocked(x + 1, y))
                || (y > 0 && blocked(x, y - 1))
                || (y + 1 < hu && blocked(x, y + 1));
            if beside {
                pickup.push(y * wu + x);
            }
        }
    }
    for i in pickup {
        cells[i] = CellKind::Pickup;
    }
    // Drop stations, evenly spaced along both side walls (inside the free margin).
    let (n, len) = (u64::from(p.stations_per_side), u64::from(p.station_length));
    for i in 0..n {
        let centre = (2 * i + 1) * h / (2 * n);
        let y0 = centre.saturating_sub(len / 2).min(h - len);
        for y in y0..y0 + len {
            cells[y as usize * wu] = CellKind::Drop;
            cells[y as usize * wu + wu - 1] = CellKind::Drop;
        }
    }
    let name = format!("gen:{}x{}", p.width, p.height);
    Ok(Layout::new(name, p.width, p.height, cells)?.with_cell_size(GENERATED_CELL_SIZE_M))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Cell;

    /// Generates `params` and checks the generator's promises.
    #[track_caller]
    fn check(params: WarehouseParams) -> Layout {
        let l = generate(&params).unwrap_or_else(|e| panic!("{params:?}: {e}"));
        assert_eq!((l.width(), l.height()), (params.width, params.height));
        let pickup = l.cells_of(CellKind::Pickup);
        let drop = l.cells_of(CellKind::Drop);
        assert!(!pickup.is_empty() && !drop.is_empty(), "{params:?}");
        assert!(!l.cells_of(CellKind::Blocked).is_empty(), "{params:?}");
        // Every passable cell is in the main area: nothing is cut off.
        let passable = l.kinds().iter().filter(|k| k.is_passable()).count();
        assert_eq!(l.main_area().len(), passable, "{params:?}");
        assert!(drop.iter().all(|c| c.x == 0 || c.x == params.width - 1));
        assert_eq!(generate(&params).unwrap(), l, "deterministic");
        l
    }

    #[test]
    fn default_is_the_documented_64() {
        let l = check(WarehouseParams::default());
        assert_eq!(WarehouseParams::for_size(64, 64), WarehouseParams::default());
        assert_eq!(l.name(), "gen:64x64");
        assert_eq!(l.cell_size_m(), 0.5);
        // 15 bands of 5 blocks of 10×2 shelf cells; 4 stations of 2 cells on each wall.
        assert_eq!(l.cells_of(CellKind::Blocked).len(), 15 * 5 * 20);
        assert_eq!(l.cells_of(CellKind::Drop).len(), 16);
        assert_eq!(l.kind(Cell::new(4, 3)), Some(CellKind::Blocked));
        assert_eq!(l.kind(Cell::new(4, 2)), Some(CellKind::Pickup));
        assert_eq!(l.kind(Cell::new(14, 3)), Some(CellKind::Pickup), "block gap");
        assert_eq!(l.kind(Cell::new(0, 7)), Some(CellKind::Drop));
    }

    #[test]
    fn valid_at_many_sizes() {
        for (w, h) in [(16, 16), (8, 8), (16, 100), (100, 16), (17, 23), (256, 256), (1024, 1024)] {
            check(WarehouseParams::for_size(w, h));
        }
        for w in (16..=90).step_by(7) {
            for h in (16..=90).step_by(5) {
                check(WarehouseParams::for_size(w, h));
            }
        }
        let narrow =
            WarehouseParams { block_gap: 0, cross_aisle_every: 1, margin: 1, ..Default::default() };
        check(narrow);
        check(WarehouseParams { shelf_depth: 5, aisle_width: 1, ..Default::default() });
    }

    #[test]
    fn rejects_what_cannot_fit() {
        let cases = [
            (WarehouseParams::for_size(0, 10), "0×10 is outside"),
            (WarehouseParams::for_size(5000, 10), "5000×10 is outside"),
            (
                WarehouseParams::for_size(4, 4),
                "a 2×2 shelf block does not fit in 4×4 with margin 2",
            ),
            (
                WarehouseParams { width: 12, height: 12, ..Default::default() },
                "needs at least 16×8",
            ),
            (WarehouseParams { margin: 0, ..Default::default() }, "margin must be at least 1"),
            (WarehouseParams { aisle_width: 0, ..Default::default() }, "aisle_width must be"),
            (
                WarehouseParams { stations_per_side: 40, ..Default::default() },
                "40 stations of 2 rows",
            ),
            (WarehouseParams { shelf_length: u32::MAX, ..Default::default() }, "does not fit"),
        ];
        for (params, needle) in cases {
            match generate(&params) {
                Err(LayoutError::Dimensions(m)) => {
                    assert!(m.contains(needle), "{m:?} lacks {needle:?}")
                }
                other => panic!("{params:?}: expected a Dimensions error, got {other:?}"),
            }
        }
    }
}
