//! Grid connectivity (which moves a robot may make) and the padded passability grid that the
//! distance-field searches run on.

use dcmrta_layout::{Cell, Layout};

/// Which moves between neighbouring cells are allowed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Connectivity {
    /// Left, right, up, down; every move costs 1.
    #[default]
    Four,
    /// The four straight moves (cost 1) plus the four diagonals (cost √2), without corner
    /// cutting: a diagonal move is allowed only if both orthogonal cells it passes between are
    /// passable, so a robot never squeezes past the corner of a rack.
    Eight,
}

/// One move: column step, row step, cost.
pub(crate) type Move = (i32, i32, f64);

/// All moves in the fixed order used for tie-breaking: the four straight moves in the order of
/// [`Layout::neighbours4`] (left, right, up, down), then the diagonals
/// (up-left, up-right, down-left, down-right).
const MOVES: [Move; 8] = [
    (-1, 0, 1.0),
    (1, 0, 1.0),
    (0, -1, 1.0),
    (0, 1, 1.0),
    (-1, -1, std::f64::consts::SQRT_2),
    (1, -1, std::f64::consts::SQRT_2),
    (-1, 1, std::f64::consts::SQRT_2),
    (1, 1, std::f64::consts::SQRT_2),
];

impl Connectivity {
    /// The allowed moves, straight ones first (see `MOVES` for the order).
    pub(crate) fn moves(self) -> &'static [Move] {
        match self {
            Connectivity::Four => &MOVES[..4],
            Connectivity::Eight => &MOVES,
        }
    }

    /// A distance no path from `a` to `b` is shorter than: Manhattan for [`Connectivity::Four`],
    /// octile for [`Connectivity::Eight`], the latter shrunk by 1e-6 of itself to stay below
    /// the `f32` values a distance field stores (relative error ≤ 2⁻²⁴).
    pub(crate) fn lower_bound(self, a: Cell, b: Cell) -> f64 {
        let dx = f64::from(a.x.abs_diff(b.x));
        let dy = f64::from(a.y.abs_diff(b.y));
        match self {
            Connectivity::Four => dx + dy,
            Connectivity::Eight => {
                let (lo, hi) = (dx.min(dy), dx.max(dy));
                (hi - lo + std::f64::consts::SQRT_2 * lo) * (1.0 - 1e-6)
            }
        }
    }

    /// The [`crate::DistanceOracle::metric_name`] of a grid oracle with this connectivity.
    pub fn metric_name(self) -> &'static str {
        match self {
            Connectivity::Four => "astar",
            Connectivity::Eight => "astar8",
        }
    }
}

/// Passability of a layout with a one-cell blocked border around it.
///
/// The border lets the searches visit neighbours by plain index arithmetic (`i ± 1`,
/// `i ± stride`) with no coordinate bounds checks: a neighbour of an interior cell always
/// exists in the padded array, and border cells are never passable.
#[derive(Debug, Clone)]
pub(crate) struct OpenGrid {
    width: u32,
    height: u32,
    /// Row length of the padded grid, `width + 2`.
    stride: usize,
    /// `(width + 2) × (height + 2)` cells, row-major; `true` = passable.
    open: Vec<bool>,
}

impl OpenGrid {
    pub(crate) fn new(layout: &Layout) -> Self {
        let (w, h) = (layout.width() as usize, layout.height() as usize);
        let stride = w + 2;
        let mut open = vec![false; stride * (h + 2)];
        for (y, row) in layout.kinds().chunks(w).enumerate() {
            let start = (y + 1) * stride + 1;
            for (slot, kind) in open[start..start + w].iter_mut().zip(row) {
                *slot = kind.is_passable();
            }
        }
        Self { width: layout.width(), height: layout.height(), stride, open }
    }

    pub(crate) fn width(&self) -> u32 {
        self.width
    }

    pub(crate) fn height(&self) -> u32 {
        self.height
    }

    pub(crate) fn stride(&self) -> usize {
        self.stride
    }

    pub(crate) fn open(&self) -> &[bool] {
        &self.open
    }

    /// Padded index of `cell`, or `None` if the cell is outside the grid or blocked.
    pub(crate) fn passable_index(&self, cell: Cell) -> Option<usize> {
        if cell.x >= self.width || cell.y >= self.height {
            return None;
        }
        let i = (cell.y as usize + 1) * self.stride + cell.x as usize + 1;
        self.open[i].then_some(i)
    }

    /// Copies the interior of a padded per-cell array into an unpadded row-major one.
    pub(crate) fn unpad<T: Copy, U>(&self, padded: &[T], f: impl Fn(T) -> U) -> Box<[U]> {
        let w = self.width as usize;
        let mut out = Vec::with_capacity(w * self.height as usize);
        for y in 0..self.height as usize {
            let start = (y + 1) * self.stride + 1;
            out.extend(padded[start..start + w].iter().map(|&v| f(v)));
        }
        out.into_boxed_slice()
    }
}
