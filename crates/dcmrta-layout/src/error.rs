//! Errors of layout construction and parsing.

use thiserror::Error;

/// A parse error with its position in the source text.
///
/// `line` and `column` are 1-based; `column` counts characters. `source` names the input
/// (usually the file name the caller read the text from).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("{source_name}:{line}:{column}: {message}")]
pub struct ParseError {
    /// Name of the input (a file name, or a description such as `<request body>`).
    pub source_name: String,
    /// 1-based line number.
    pub line: usize,
    /// 1-based column (in characters).
    pub column: usize,
    /// What was expected and what was found.
    pub message: String,
}

/// Why a layout could not be built or loaded.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum LayoutError {
    /// The text could not be parsed.
    #[error(transparent)]
    Parse(#[from] ParseError),
    /// Width or height is zero, too large, or does not match the number of cells.
    #[error("invalid dimensions: {0}")]
    Dimensions(String),
    /// The layout has no passable cell.
    #[error("layout has no free cell")]
    NoFreeCell,
    /// A pickup or drop cell cannot be reached from the main connected area.
    #[error("{kind} cell ({x}, {y}) cannot be reached from the main connected area of the layout")]
    Unreachable {
        /// "pickup" or "drop".
        kind: &'static str,
        /// Column of the cell.
        x: u32,
        /// Row of the cell.
        y: u32,
    },
    /// The layout declares pickup cells but no drop cells, or the reverse.
    #[error("layout declares {present} cells but no {missing} cells")]
    MissingRegion {
        /// The class that is present.
        present: &'static str,
        /// The class that is missing.
        missing: &'static str,
    },
    /// An unknown built-in layout name or malformed parametric name.
    #[error("unknown layout '{name}': {hint}")]
    UnknownBuiltin {
        /// The name that was asked for.
        name: String,
        /// What names are accepted.
        hint: String,
    },
}
