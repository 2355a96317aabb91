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
//!
//! | format | loader | module |
//! |--------|--------|--------|
//! | SBPL environment `.cfg` (the DC-MRTA authors' layouts) | [`parse_cfg`] | [`cfg`](mod@cfg) |
//! | MovingAI `.map` (MAPF benchmarks) | [`parse_map`] | [`movingai`] |
//! | asprilo instance `.lp` | [`parse_lp`] | [`asprilo`] |
//! | JSON grid `.json` | [`parse_json`], [`to_json`] | [`json`] |
//! | any of the above, by name or content | [`parse`] | |
//! | built-in names (`A`…`E`, `open`, `-256`, `direct`, `gen:WxH`) | [`builtin()`] | [`builtin`](mod@builtin) |
//! | generated warehouses | [`generate()`] | [`generate`](mod@generate) |
//!
//! Every parse error is a [`ParseError`] with the source name and the 1-based line and
//! column (in characters) of the offending token, displayed as `file:line:col: message`.
//!
//! ```
//! use dcmrta_layout::{CellKind, builtin, parse};
//!
//! let a = builtin("A")?;
//! assert_eq!((a.width(), a.height()), (64, 64));
//! let tiny = parse(r#"{"rows": ["P.#", "..D"]}"#, "request body")?;
//! assert_eq!(tiny.cells_of(CellKind::Drop).len(), 1);
//! let err = parse("type octile\nheight 1\nwidth 2\nmap\n.x\n", "w.map").unwrap_err();
//! assert_eq!(
//!     err.to_string(),
//!     "w.map:5:2: unknown symbol 'x' at x = 1 in row 1 (y = 0), expected one of . G @ O T W S E"
//! );
//! # Ok::<(), dcmrta_layout::LayoutError>(())
//! ```

pub mod asprilo;
pub mod builtin;
pub mod cfg;
mod error;
pub mod generate;
mod grid;
pub mod json;
pub mod movingai;
mod text;

pub use asprilo::parse_lp;
pub use builtin::{BUILTIN_NAMES, BuiltinSpec, builtin};
pub use cfg::parse_cfg;
pub use error::{LayoutError, ParseError};
pub use generate::{GENERATED_CELL_SIZE_M, WarehouseParams, generate};
pub use grid::{Cell, CellKind, Layout, MAX_SIDE, check_size};
pub use json::{parse_json, to_json};
pub use movingai::parse_map;

/// A layout file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// SBPL environment configuration (`.cfg`), read by [`parse_cfg`].
    Cfg,
    /// MovingAI grid map (`.map`), read by [`parse_map`].
    MovingAi,
    /// asprilo instance (`.lp`), read by [`parse_lp`].
    Asprilo,
    /// JSON grid (`.json`), read by [`parse_json`].
    Json,
}

impl Format {
    /// The format a file name's extension names (case-insensitive), if any.
    pub fn from_extension(source_name: &str) -> Option<Self> {
        let (_, ext) = source_name.rsplit_once('.')?;
        match ext.to_ascii_lowercase().as_str() {
            "cfg" => Some(Self::Cfg),
            "map" => Some(Self::MovingAi),
            "lp" => Some(Self::Asprilo),
            "json" => Some(Self::Json),
            _ => None,
        }
    }

    /// The format the content looks like: an SBPL file starts with `discretization`, a
    /// MovingAI map with `type octile`, a JSON grid with `{`; an asprilo instance starts with
    /// comments and directives, so any text containing `init(` counts as one.
    pub fn sniff(text: &str) -> Option<Self> {
        let start = text.trim_start_matches('\u{feff}').trim_start();
        if start.starts_with("discretization") {
            Some(Self::Cfg)
        } else if start.starts_with("type octile") {
            Some(Self::MovingAi)
        } else if start.starts_with('{') {
            Some(Self::Json)
        } else if text.contains("init(") {
            Some(Self::Asprilo)
        } else {
            None
        }
    }

    /// Parses `text` in this format.
    pub fn parse(self, text: &str, source_name: &str) -> Result<Layout, LayoutError> {
        match self {
            Self::Cfg => parse_cfg(text, source_name),
            Self::MovingAi => parse_map(text, source_name),
            Self::Asprilo => parse_lp(text, source_name),
            Self::Json => parse_json(text, source_name),
        }
    }
}

/// Parses a layout in any supported format: chosen by the extension of `source_name`
/// (`.cfg`, `.map`, `.lp`, `.json`), otherwise by the content ([`Format::sniff`]).
///
/// # Errors
///
/// The chosen loader's errors; a [`ParseError`] at the first non-blank character when
/// neither the name nor the content tells the format.
pub fn parse(text: &str, source_name: &str) -> Result<Layout, LayoutError> {
    let Some(format) = Format::from_extension(source_name).or_else(|| Format::sniff(text)) else {
        let (line, column) = text::lines(text)
            .find(|l| !l.text.trim().is_empty())
            .map_or((1, 1), |l| (l.number, text::first_non_blank_column(l.text)));
        return Err(text::error(
            source_name,
            line,
            column,
            "cannot tell the layout format: expected a .cfg, .map, .lp or .json name, or \
             content starting with `discretization` (SBPL), `type octile` (MovingAI) or `{` \
             (JSON), or containing `init(` (asprilo)",
        ));
    };
    format.parse(text, source_name)
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;
    use crate::text::testing::{INTERESTING_BYTES, assert_parse_error, mutate};

    const MAP: &str = include_str!("../tests/data/warehouse-10-20-10-2-1.map");
    const LP: &str = include_str!("../tests/data/x11_y6_n66_r3_s12_ps2_pr5_u50_o3_N001.lp");
    const CFG: &str = include_str!("../data/rtaw_tight_64.cfg");

    #[test]
    fn chooses_by_extension_then_content() {
        let json = to_json(&builtin("B").unwrap());
        let check = |text: &str, name: &str, size: (u32, u32)| {
            let l = parse(text, name).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!((l.width(), l.height()), size, "{name}");
        };
        for name in ["x.cfg", "X.CFG", "layout", "dir.d/x.txt"] {
            check(CFG, name, (64, 64));
        }
        for name in ["w.map", "w"] {
            check(MAP, name, (161, 63));
        }
        for name in ["i.lp", "i.instance"] {
            check(LP, name, (11, 6));
        }
        for name in ["l.json", "body"] {
            check(&json, name, (64, 64));
        }
        for (text, name) in [(CFG, "b.cfg"), (MAP, "b.map"), (LP, "b.lp"), (&json, "b.json")] {
            let with_bom = format!("\u{feff}{text}");
            assert_eq!(parse(&with_bom, name).unwrap(), parse(text, name).unwrap(), "{name}");
            assert_eq!(parse(&with_bom, "b").unwrap(), parse(text, "b").unwrap(), "{name}");
        }
        // The extension wins over the content.
        assert!(matches!(parse(CFG, "x.map"), Err(LayoutError::Parse(_))));
        assert_eq!(Format::from_extension("a.b.Json"), Some(Format::Json));
        assert_eq!(Format::from_extension("noext"), None);
    }

    #[test]
    fn unknown_format_points_at_the_content() {
        assert_parse_error(parse("\n\n   hello", "x.txt"), 3, 4, "cannot tell the layout format");
        assert_parse_error(parse("", "x"), 1, 1, "expected a .cfg, .map, .lp or .json name");
        let e = parse("?", "req").unwrap_err().to_string();
        assert!(e.starts_with("req:1:1: cannot tell the layout format"), "{e}");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        #[test]
        fn parse_never_panics(s in "\\PC*", ext in prop::sample::select(vec!["", ".cfg", ".map", ".lp", ".json", ".txt"])) {
            let _ = parse(&s, &format!("p{ext}"));
        }

        #[test]
        fn parse_never_panics_on_mutated_files(
            which in 0usize..3,
            edits in prop::collection::vec(
                (any::<usize>(), prop::sample::select(INTERESTING_BYTES), 0u8..3), 1..8),
        ) {
            let _ = parse(&mutate([CFG, MAP, LP][which], &edits), "sniffed");
        }
    }
}
