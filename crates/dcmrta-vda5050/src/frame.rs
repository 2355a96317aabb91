//! The map frame: layout cells to VDA 5050 positions in metres and back.
//!
//! VDA 5050 positions are in a right-handed frame with z up, so x points right and y points up
//! on the map, and headings are counter-clockwise from the x axis. Layout rows count down from
//! the top (row 0 is the top row, as in `dcmrta-layout`). The frame's origin is the outer
//! **bottom-left corner** of the grid (the corner of cell `(0, height - 1)`), as a ROS occupancy
//! map's origin is its lower-left pixel, so a cell's centre is at
//!
//! ```text
//! x_m = origin_x_m + (column + 0.5) * cell_size_m
//! y_m = origin_y_m + (height - 1 - row + 0.5) * cell_size_m
//! ```
//!
//! and a position belongs to the cell whose square holds it, each cell's square being closed on
//! its left and bottom sides and open on its right and top ones.

use dcmrta_layout::{Cell, Layout};

use crate::message::{AgvPosition, NodePosition};

/// A frame that cannot be built, or a position or cell it cannot convert.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError {
    /// The map id is empty.
    #[error("the map id is empty")]
    EmptyMapId,
    /// The cell size is not a positive finite number of metres.
    #[error("the cell size must be positive and finite, not {0} m")]
    CellSize(f64),
    /// The origin is not finite.
    #[error("the origin must be finite, not ({0}, {1}) m")]
    Origin(f64, f64),
    /// The grid has no cells.
    #[error("the map must have at least one cell, not {0}x{1}")]
    Size(u32, u32),
    /// A cell outside the grid.
    #[error("cell ({}, {}) is outside the {width}x{height} map", cell.x, cell.y)]
    CellOffMap {
        /// The cell.
        cell: Cell,
        /// The grid's width in cells.
        width: u32,
        /// The grid's height in cells.
        height: u32,
    },
    /// A position outside the grid (or not a finite number).
    #[error("position ({x_m}, {y_m}) m is outside map {map_id:?}")]
    OffMap {
        /// x in metres.
        x_m: f64,
        /// y in metres.
        y_m: f64,
        /// The frame's map.
        map_id: String,
    },
    /// A position on another map.
    #[error("the position is on map {found:?}, not on map {expected:?}")]
    WrongMap {
        /// The frame's map.
        expected: String,
        /// The position's map.
        found: String,
    },
    /// The vehicle has not localised itself yet.
    #[error("the vehicle's position is not initialised")]
    NotInitialized,
}

/// How a layout's grid lies on a VDA 5050 map (see the module doc for the convention).
#[derive(Debug, Clone, PartialEq)]
pub struct MapFrame {
    map_id: String,
    origin_x_m: f64,
    origin_y_m: f64,
    cell_size_m: f64,
    width: u32,
    height: u32,
}

impl MapFrame {
    /// A `width` x `height` grid of `cell_size_m` squares on map `map_id`, its bottom-left
    /// corner at (`origin_x_m`, `origin_y_m`).
    pub fn new(
        map_id: &str,
        origin_x_m: f64,
        origin_y_m: f64,
        cell_size_m: f64,
        width: u32,
        height: u32,
    ) -> Result<Self, FrameError> {
        if map_id.is_empty() {
            return Err(FrameError::EmptyMapId);
        }
        if !(cell_size_m.is_finite() && cell_size_m > 0.0) {
            return Err(FrameError::CellSize(cell_size_m));
        }
        if !(origin_x_m.is_finite() && origin_y_m.is_finite()) {
            return Err(FrameError::Origin(origin_x_m, origin_y_m));
        }
        if width == 0 || height == 0 {
            return Err(FrameError::Size(width, height));
        }
        let map_id = map_id.to_owned();
        Ok(Self { map_id, origin_x_m, origin_y_m, cell_size_m, width, height })
    }

    /// The frame of `layout`'s whole grid.
    pub fn for_layout(
        map_id: &str,
        layout: &Layout,
        origin_x_m: f64,
        origin_y_m: f64,
        cell_size_m: f64,
    ) -> Result<Self, FrameError> {
        Self::new(map_id, origin_x_m, origin_y_m, cell_size_m, layout.width(), layout.height())
    }

    /// The map's id.
    pub fn map_id(&self) -> &str {
        &self.map_id
    }

    /// A cell's side in metres.
    pub fn cell_size_m(&self) -> f64 {
        self.cell_size_m
    }

    /// The grid's width and height in cells.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// The centre of `cell` in metres, `(x_m, y_m)`.
    pub fn centre(&self, cell: Cell) -> Result<(f64, f64), FrameError> {
        if cell.x >= self.width || cell.y >= self.height {
            return Err(FrameError::CellOffMap { cell, width: self.width, height: self.height });
        }
        let column = f64::from(cell.x) + 0.5;
        let rows_from_bottom = f64::from(self.height - 1 - cell.y) + 0.5;
        Ok((
            self.origin_x_m + column * self.cell_size_m,
            self.origin_y_m + rows_from_bottom * self.cell_size_m,
        ))
    }

    /// A point of the grid's continuous cell coordinates (cell `(x, y)` is the square
    /// `[x, x+1) × [y, y+1)`, y down the rows, as simulated motion has it) in metres on the map.
    pub fn grid_to_map(&self, x: f64, y: f64) -> (f64, f64) {
        (
            self.origin_x_m + x * self.cell_size_m,
            self.origin_y_m + (f64::from(self.height) - y) * self.cell_size_m,
        )
    }

    /// A position in metres on the map as a point of the grid's continuous cell coordinates
    /// (the inverse of [`grid_to_map`](Self::grid_to_map); not checked against the grid).
    pub fn map_to_grid(&self, x_m: f64, y_m: f64) -> (f64, f64) {
        (
            (x_m - self.origin_x_m) / self.cell_size_m,
            f64::from(self.height) - (y_m - self.origin_y_m) / self.cell_size_m,
        )
    }

    /// The map heading (radians counter-clockwise from x, in [-π, π]) of a direction
    /// `(dx, dy)` in grid coordinates, whose y points down.
    pub fn heading(dx: f64, dy: f64) -> f64 {
        (-dy).atan2(dx)
    }

    /// The cell holding the position (`x_m`, `y_m`).
    pub fn cell_at(&self, x_m: f64, y_m: f64) -> Result<Cell, FrameError> {
        let column = ((x_m - self.origin_x_m) / self.cell_size_m).floor();
        let from_bottom = ((y_m - self.origin_y_m) / self.cell_size_m).floor();
        // NaN fails both range checks, so a non-finite position is off the map too.
        let on_map = (0.0..f64::from(self.width)).contains(&column)
            && (0.0..f64::from(self.height)).contains(&from_bottom);
        if !on_map {
            return Err(FrameError::OffMap { x_m, y_m, map_id: self.map_id.clone() });
        }
        // In range, so both are whole numbers below a u32 dimension: the casts are exact.
        let (column, from_bottom) = (column as u32, from_bottom as u32);
        Ok(Cell::new(column, self.height - 1 - from_bottom))
    }

    /// The order node position of `cell`'s centre on this map, with no heading.
    pub fn node_position(&self, cell: Cell) -> Result<NodePosition, FrameError> {
        let (x, y) = self.centre(cell)?;
        Ok(NodePosition {
            x,
            y,
            theta: None,
            allowed_deviation_xy: None,
            map_id: self.map_id.clone(),
        })
    }

    /// The cell a vehicle reports itself in: it must be localised, on this map and on the grid.
    pub fn vehicle_cell(&self, position: &AgvPosition) -> Result<Cell, FrameError> {
        if !position.position_initialized {
            return Err(FrameError::NotInitialized);
        }
        if position.map_id != self.map_id {
            return Err(FrameError::WrongMap {
                expected: self.map_id.clone(),
                found: position.map_id.clone(),
            });
        }
        self.cell_at(position.x, position.y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> MapFrame {
        MapFrame::new("floor1", 10.0, -2.0, 0.5, 4, 3).unwrap()
    }

    #[test]
    fn cell_centres_follow_the_y_up_convention() {
        let f = frame();
        let check = |cell: Cell, expected: (f64, f64)| assert_eq!(f.centre(cell), Ok(expected));
        // Row 2 is the bottom row: its centre is half a cell above the origin.
        check(Cell::new(0, 2), (10.25, -1.75));
        check(Cell::new(0, 0), (10.25, -0.75));
        check(Cell::new(3, 0), (11.75, -0.75));
        check(Cell::new(1, 1), (10.75, -1.25));
    }

    #[test]
    fn every_cell_round_trips_through_its_centre_and_its_corners() {
        let f = frame();
        let (width, height) = f.size();
        for y in 0..height {
            for x in 0..width {
                let cell = Cell::new(x, y);
                let (x_m, y_m) = f.centre(cell).unwrap();
                assert_eq!(f.cell_at(x_m, y_m), Ok(cell));
                // Near the corners of the cell's square, inside it.
                let d = 0.499 * f.cell_size_m();
                for (dx, dy) in [(-d, -d), (-d, d), (d, -d), (d, d)] {
                    assert_eq!(f.cell_at(x_m + dx, y_m + dy), Ok(cell), "{cell:?} {dx} {dy}");
                }
            }
        }
        // The bottom-left corner belongs to the bottom-left cell; squares are half-open.
        assert_eq!(f.cell_at(10.0, -2.0), Ok(Cell::new(0, 2)));
        assert_eq!(f.cell_at(10.5, -1.5), Ok(Cell::new(1, 1)));
    }

    #[test]
    fn grid_points_map_to_metres_and_back() {
        let f = frame();
        // A cell centre in grid coordinates lands on the cell's centre in metres.
        for cell in [Cell::new(0, 2), Cell::new(3, 0), Cell::new(1, 1)] {
            let (x, y) = (f64::from(cell.x) + 0.5, f64::from(cell.y) + 0.5);
            assert_eq!(f.grid_to_map(x, y), f.centre(cell).unwrap());
            assert_eq!(f.map_to_grid(f.grid_to_map(x, y).0, f.grid_to_map(x, y).1), (x, y));
        }
        // The grid's top-left corner is the map's top-left corner: y grows up on the map.
        assert_eq!(f.grid_to_map(0.0, 0.0), (10.0, -0.5));
        assert_eq!(f.grid_to_map(4.0, 3.0), (12.0, -2.0));
        // Right is 0, down the rows is -π/2 on the map.
        assert_eq!(MapFrame::heading(1.0, 0.0), 0.0);
        assert_eq!(MapFrame::heading(0.0, 1.0), -std::f64::consts::FRAC_PI_2);
        assert_eq!(MapFrame::heading(0.0, -1.0), std::f64::consts::FRAC_PI_2);
    }

    #[test]
    fn positions_and_cells_off_the_map_are_refused() {
        let f = frame();
        for (x_m, y_m) in
            [(9.99, -1.0), (12.0, -1.0), (11.0, -2.01), (11.0, -0.5), (f64::NAN, -1.0)]
        {
            let err = f.cell_at(x_m, y_m).unwrap_err();
            assert!(matches!(err, FrameError::OffMap { map_id, .. } if map_id == "floor1"));
        }
        for cell in [Cell::new(4, 0), Cell::new(0, 3)] {
            assert_eq!(f.centre(cell), Err(FrameError::CellOffMap { cell, width: 4, height: 3 }));
            assert!(f.node_position(cell).is_err());
        }
    }

    #[test]
    fn bad_frames_are_refused() {
        assert_eq!(MapFrame::new("", 0.0, 0.0, 1.0, 1, 1), Err(FrameError::EmptyMapId));
        assert_eq!(MapFrame::new("m", 0.0, 0.0, 0.0, 1, 1), Err(FrameError::CellSize(0.0)));
        assert!(matches!(
            MapFrame::new("m", 0.0, 0.0, f64::NAN, 1, 1),
            Err(FrameError::CellSize(_))
        ));
        assert_eq!(
            MapFrame::new("m", f64::INFINITY, 0.0, 1.0, 1, 1),
            Err(FrameError::Origin(f64::INFINITY, 0.0))
        );
        assert_eq!(MapFrame::new("m", 0.0, 0.0, 1.0, 0, 5), Err(FrameError::Size(0, 5)));
    }

    #[test]
    fn vehicle_positions_must_be_localised_and_on_this_map() {
        let f = frame();
        let mut position = AgvPosition {
            x: 10.75,
            y: -1.25,
            theta: 0.0,
            map_id: "floor1".into(),
            position_initialized: true,
        };
        assert_eq!(f.vehicle_cell(&position), Ok(Cell::new(1, 1)));
        position.map_id = "floor2".into();
        assert_eq!(
            f.vehicle_cell(&position),
            Err(FrameError::WrongMap { expected: "floor1".into(), found: "floor2".into() })
        );
        position.position_initialized = false;
        assert_eq!(f.vehicle_cell(&position), Err(FrameError::NotInitialized));
    }
}
