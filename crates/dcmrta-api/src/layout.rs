//! The layout registry: `/v1/layouts`.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// A layout as listed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct LayoutInfo {
    /// Name to use in allocation requests.
    pub name: String,
    /// Compiled into the service (cannot be replaced or deleted).
    pub builtin: bool,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// For registered layouts, changes on every write.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub revision: Option<String>,
}

/// One layout in full.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct LayoutDetail {
    /// Name, kind, size and revision.
    #[serde(flatten)]
    pub info: LayoutInfo,
    /// Cells of the main area (where robots and tasks may be).
    pub main_area_cells: usize,
    /// Pickup cells.
    pub pickup_cells: usize,
    /// Drop cells.
    pub drop_cells: usize,
    /// The grid as text: `.` free, `#` blocked, `P` pickup, `D` drop.
    pub grid: String,
}

/// All layouts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct LayoutList {
    /// Built-ins first, then registered layouts by name.
    pub layouts: Vec<LayoutInfo>,
}
