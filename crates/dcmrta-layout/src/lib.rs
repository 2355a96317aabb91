//! Warehouse layouts as grids of classified cells.
//!
//! A [`Layout`] is a `width × height` grid. Coordinates: `x` is the column (0 at the left),
//! `y` is the row (0 at the top, i.e. the first row of a file). Cell `(x, y)` covers the unit
//! square `[x, x + 1) × [y, y + 1)` in cell units; its centre is `(x + 0.5, y + 0.5)`.
//!
//! Every cell is [`CellKind::Free`], [`CellKind::Blocked`], [`CellKind::Pickup`] (shelf access)
//! or [`CellKind::Drop`] (a station). Pickup and drop cells are passable.
//!
//! Loaders parse text that the caller has read; this crate never touches the file system.
//! Built-in layouts are compiled into the crate.
#![warn(missing_docs)]

mod error;
mod grid;

pub use error::{LayoutError, ParseError};
pub use grid::{Cell, CellKind, Layout};
