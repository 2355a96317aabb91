//! Loader for SBPL environment configuration files (`.cfg`), the format of the DC-MRTA
//! authors' layouts.
//!
//! ```text
//! discretization(cells): 64 64
//! obsthresh: 1
//! cost_inscribed_thresh: 1
//! cellsize(meters): 0.5
//! ...                                  (more `key: value` header lines, ignored)
//! environment:
//! 0 0 1 1 0 ...                        (H rows of W whitespace-separated integers)
//! ```
//!
//! * Line 1 must be `discretization(cells): W H` with `1 ≤ W, H ≤ 4096`.
//! * Header lines are `key: value`. `obsthresh` (default 1) is the cost from which a cell is an
//!   obstacle; `cellsize(meters)` (default 1) becomes [`Layout::cell_size_m`]. Other keys
//!   (start/end poses, velocities) describe a robot, not the floor, and are ignored. A key may
//!   appear only once.
//! * `environment:` ends the header. Then exactly `H` non-blank lines follow, each with exactly
//!   `W` non-negative integers; a value `>= obsthresh` is [`CellKind::Blocked`], any other is
//!   [`CellKind::Free`]. Blank lines between rows are skipped (SBPL reads the grid with
//!   `fscanf`, so they are harmless); any other text after the last row is an error, because it
//!   usually means the header's `H` is wrong.
//!
//! SBPL files only know free and blocked cells, so the loaded layout declares no pickup or drop
//! cells; [`Layout::pickup_region`] and [`Layout::drop_region`] derive them.

use crate::text::{self, Line, Token, end_position, first_non_blank_column, quote, tokens};
use crate::{CellKind, Layout, LayoutError, MAX_SIDE};

/// The first line's key.
const DISCRETIZATION: &str = "discretization(cells)";
/// Header key of the obstacle threshold.
const OBSTHRESH: &str = "obsthresh";
/// Header key of the cell size.
const CELLSIZE: &str = "cellsize(meters)";

/// Parses an SBPL `.cfg` layout. `source_name` names the input in errors and becomes the
/// layout's name.
///
/// # Errors
///
/// [`LayoutError::Parse`] with the 1-based line and column of the offending token for a
/// missing or malformed header, a non-numeric value, a row with the wrong number of cells,
/// missing rows or text after the last row; the [`Layout::new`] errors for a grid without a
/// free cell.
pub fn parse_cfg(text: &str, source_name: &str) -> Result<Layout, LayoutError> {
    let text = text::strip_bom(text);
    let err = |line: usize, column: usize, message: String| {
        text::error(source_name, line, column, message)
    };
    let mut lines = text::lines(text);

    // Line 1: `discretization(cells): W H`.
    let first = lines.next().unwrap_or(Line { number: 1, text: "" });
    let Some((key, rest, rest_column)) =
        split_key(first.text).filter(|(k, ..)| *k == DISCRETIZATION)
    else {
        let found = if first.text.trim().is_empty() {
            "an empty line".to_owned()
        } else {
            quote(first.text)
        };
        return Err(err(
            1,
            first_non_blank_column(first.text),
            format!("expected the header `{DISCRETIZATION}: W H`, found {found}"),
        ));
    };
    let dims = shift(tokens(rest), rest_column);
    let end_of_line = text::char_len(first.text) + 1;
    let side = |index: usize, what: &str| -> Result<u32, LayoutError> {
        let Some(tok) = dims.get(index) else {
            return Err(err(
                1,
                end_of_line,
                format!("expected the {what} after `{key}:`, found end of line"),
            ));
        };
        match tok.text.parse::<u32>() {
            Ok(v) if (1..=MAX_SIDE).contains(&v) => Ok(v),
            Ok(v) => Err(err(1, tok.column, format!("{what} {v} is outside 1..={MAX_SIDE}"))),
            Err(_) => Err(err(
                1,
                tok.column,
                format!("expected the {what} as a positive integer, found {}", quote(tok.text)),
            )),
        }
    };
    let width = side(0, "width")?;
    let height = side(1, "height")?;
    if let Some(extra) = dims.get(2) {
        return Err(err(
            1,
            extra.column,
            format!(
                "expected end of line after `{key}: {width} {height}`, found {}",
                quote(extra.text)
            ),
        ));
    }

    // Header lines up to `environment:`.
    let mut obsthresh: Option<(u32, usize)> = None; // (value, line)
    let mut cell_size: Option<(f64, usize)> = None;
    loop {
        let Some(line) = lines.next() else {
            let (l, c) = end_position(text);
            return Err(err(
                l,
                c,
                "expected an `environment:` line after the header, found end of input".to_owned(),
            ));
        };
        if line.text.trim().is_empty() {
            continue;
        }
        let Some((key, rest, rest_column)) = split_key(line.text) else {
            return Err(err(
                line.number,
                first_non_blank_column(line.text),
                format!(
                    "expected a header line `key: value` or `environment:`, found {}",
                    quote(line.text.trim())
                ),
            ));
        };
        let values = shift(tokens(rest), rest_column);
        let value_end = text::char_len(line.text) + 1;
        match key {
            "environment" => {
                if let Some(extra) = values.first() {
                    return Err(err(
                        line.number,
                        extra.column,
                        format!(
                            "expected end of line after `environment:`, found {}",
                            quote(extra.text)
                        ),
                    ));
                }
                break;
            }
            DISCRETIZATION => {
                return Err(err(
                    line.number,
                    first_non_blank_column(line.text),
                    format!("duplicate `{DISCRETIZATION}` header (first on line 1)"),
                ));
            }
            OBSTHRESH | CELLSIZE => {
                let first_seen = if key == OBSTHRESH {
                    obsthresh.map(|(_, l)| l)
                } else {
                    cell_size.map(|(_, l)| l)
                };
                if let Some(first_line) = first_seen {
                    return Err(err(
                        line.number,
                        first_non_blank_column(line.text),
                        format!("duplicate `{key}` header (first on line {first_line})"),
                    ));
                }
                let value = single_value(&values, key).map_err(|(column, message)| {
                    err(line.number, column.unwrap_or(value_end), message)
                })?;
                if key == OBSTHRESH {
                    let v = value.text.parse::<u32>().map_err(|_| {
                        err(
                            line.number,
                            value.column,
                            format!(
                                "expected `{OBSTHRESH}` as a non-negative integer, found {}",
                                quote(value.text)
                            ),
                        )
                    })?;
                    obsthresh = Some((v, line.number));
                } else {
                    let v = value.text.parse::<f64>().ok().filter(|v| v.is_finite() && *v > 0.0);
                    let v = v.ok_or_else(|| {
                        err(
                            line.number,
                            value.column,
                            format!(
                                "expected `{CELLSIZE}` as a positive number, found {}",
                                quote(value.text)
                            ),
                        )
                    })?;
                    cell_size = Some((v, line.number));
                }
            }
            // Robot and planner parameters: not part of the floor plan.
            _ => {}
        }
    }
    let obsthresh = obsthresh.map_or(1, |(v, _)| v);

    // The grid.
    let mut cells = Vec::with_capacity(width as usize * height as usize);
    let mut rows = 0u32;
    for line in lines {
        let toks = tokens(line.text);
        if toks.is_empty() {
            continue;
        }
        if rows == height {
            return Err(err(
                line.number,
                toks[0].column,
                format!(
                    "expected {height} rows after `environment:` (the header's H), found more: \
                     extra row starting with {}",
                    quote(toks[0].text)
                ),
            ));
        }
        let row_label = format!("row {} (y = {rows})", rows + 1);
        for (i, tok) in toks.iter().enumerate() {
            if i == width as usize {
                return Err(err(
                    line.number,
                    tok.column,
                    format!("expected {width} cells in {row_label}, found {}", toks.len()),
                ));
            }
            let value = tok.text.parse::<u32>().map_err(|_| {
                err(
                    line.number,
                    tok.column,
                    format!(
                        "expected a cell value (a non-negative integer; 0 is free, \
                         >= obsthresh {obsthresh} is blocked) in {row_label}, found {}",
                        quote(tok.text)
                    ),
                )
            })?;
            cells.push(if value >= obsthresh { CellKind::Blocked } else { CellKind::Free });
        }
        if toks.len() < width as usize {
            return Err(err(
                line.number,
                text::char_len(line.text) + 1,
                format!("expected {width} cells in {row_label}, found {}", toks.len()),
            ));
        }
        rows += 1;
    }
    if rows < height {
        let (l, c) = end_position(text);
        return Err(err(
            l,
            c,
            format!("expected {height} rows after `environment:` (the header's H), found {rows}"),
        ));
    }
    let layout = Layout::new(source_name, width, height, cells)?;
    Ok(match cell_size {
        Some((metres, _)) => layout.with_cell_size(metres),
        None => layout,
    })
}

/// Splits `key: rest` at the first colon; returns the trimmed key, the text after the colon
/// and the 1-based column where that text starts. `None` when the line has no colon.
fn split_key(line: &str) -> Option<(&str, &str, usize)> {
    let colon = line.find(':')?;
    let rest_column = text::column_of_byte(line, colon) + 1;
    Some((line[..colon].trim(), &line[colon + 1..], rest_column))
}

/// Turns token columns relative to a line suffix into columns of the whole line.
fn shift(toks: Vec<Token<'_>>, suffix_column: usize) -> Vec<Token<'_>> {
    toks.into_iter().map(|t| Token { column: t.column + suffix_column - 1, text: t.text }).collect()
}

/// The one value of a `key: value` header line; on error the column (`None` = end of line)
/// and message.
fn single_value<'a>(values: &[Token<'a>], key: &str) -> Result<Token<'a>, (Option<usize>, String)> {
    match values {
        [] => Err((None, format!("expected a value after `{key}:`, found end of line"))),
        [one] => Ok(*one),
        [_, extra, ..] => Err((
            Some(extra.column),
            format!("expected one value after `{key}:`, found also {}", quote(extra.text)),
        )),
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;
    use crate::text::testing::{INTERESTING_BYTES, assert_parse_error, mutate};

    const REAL: [(&str, &str, usize); 6] = [
        ("rtaw_usc_64.cfg", include_str!("../data/rtaw_usc_64.cfg"), 3536),
        ("rtaw_open_64.cfg", include_str!("../data/rtaw_open_64.cfg"), 3536),
        ("rtaw_compact_64.cfg", include_str!("../data/rtaw_compact_64.cfg"), 3296),
        ("rtaw_compact_2_64.cfg", include_str!("../data/rtaw_compact_2_64.cfg"), 3336),
        ("rtaw_tight_64.cfg", include_str!("../data/rtaw_tight_64.cfg"), 3068),
        ("rtaw_tight_2_64.cfg", include_str!("../data/rtaw_tight_2_64.cfg"), 3068),
    ];

    /// A small SBPL file: the standard header and the given rows.
    fn cfg(dims: &str, rows: &[&str]) -> String {
        let mut s = format!("discretization(cells): {dims}\nobsthresh: 1\ncellsize(meters): 0.5\n");
        s.push_str("environment:\n");
        for r in rows {
            s.push_str(r);
            s.push('\n');
        }
        s
    }

    #[test]
    fn parses_the_six_authors_layouts() {
        for (name, text, free) in REAL {
            let l = parse_cfg(text, name).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!((l.width(), l.height()), (64, 64), "{name}");
            let counted = l.kinds().iter().filter(|k| **k == CellKind::Free).count();
            assert_eq!(counted, free, "{name}");
            assert_eq!(l.cell_size_m(), 0.5, "{name}");
            assert_eq!(l.name(), name);
            assert!(l.cells_of(CellKind::Pickup).is_empty());
        }
    }

    #[test]
    fn good_small_inputs() {
        let check = |text: &str, ascii: &str, cell: f64| {
            let l = parse_cfg(text, "t.cfg").unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(l.to_ascii(), ascii, "{text:?}");
            assert_eq!(l.cell_size_m(), cell);
        };
        check(&cfg("3 2", &["0 1 0", "0 0 0"]), ".#.\n...\n", 0.5);
        // Windows line ends, blank lines between rows, tabs, no final newline.
        check("discretization(cells): 2 2\r\nenvironment:\r\n0\t1\r\n\r\n0 0", ".#\n..\n", 1.0);
        // Cost maps: with obsthresh 5, only values >= 5 are obstacles.
        check("discretization(cells):3 1\nobsthresh: 5\nenvironment:\n4 5 254\n", ".##\n", 1.0);
        // Unknown headers are ignored; trailing blank lines are fine.
        check(
            "discretization(cells): 1 1\nstart(meters,rads): 0 0 0\nenvironment:\n0\n\n  \n",
            ".\n",
            1.0,
        );
    }

    #[test]
    fn every_error_has_its_position() {
        let cases: Vec<(String, usize, usize, &str)> = vec![
            ("".into(), 1, 1, "expected the header `discretization(cells): W H`, found an empty"),
            ("hello 3 3\n".into(), 1, 1, "found 'hello 3 3'"),
            ("  size: 3 3\n".into(), 1, 3, "expected the header"),
            ("discretization(cells):\n".into(), 1, 23, "expected the width after"),
            ("discretization(cells): 3\n".into(), 1, 25, "expected the height after"),
            (
                "discretization(cells): x 3\n".into(),
                1,
                24,
                "width as a positive integer, found 'x'",
            ),
            ("discretization(cells): 3 -2\n".into(), 1, 26, "found '-2'"),
            ("discretization(cells): 0 3\n".into(), 1, 24, "width 0 is outside 1..=4096"),
            ("discretization(cells): 3 5000\n".into(), 1, 26, "height 5000 is outside"),
            ("discretization(cells): 3 3 3\n".into(), 1, 28, "expected end of line"),
            ("discretization(cells): 1 1\nobsthresh: 1\n".into(), 3, 1, "`environment:` line"),
            ("discretization(cells): 1 1\nobsthresh: 1".into(), 2, 13, "found end of input"),
            ("discretization(cells): 1 1\n0\n".into(), 2, 1, "expected a header line"),
            ("discretization(cells): 1 1\nobsthresh: high\n".into(), 2, 12, "found 'high'"),
            ("discretization(cells): 1 1\nobsthresh:\n".into(), 2, 11, "expected a value"),
            ("discretization(cells): 1 1\nobsthresh: 1 2\n".into(), 2, 14, "found also '2'"),
            ("discretization(cells): 1 1\ncellsize(meters): -1\n".into(), 2, 19, "positive"),
            ("discretization(cells): 1 1\ncellsize(meters): NaN\n".into(), 2, 19, "'NaN'"),
            (
                "discretization(cells): 1 1\nobsthresh: 1\n obsthresh: 2\n".into(),
                3,
                2,
                "duplicate `obsthresh` header (first on line 2)",
            ),
            (
                "discretization(cells): 1 1\ndiscretization(cells): 1 1\n".into(),
                2,
                1,
                "duplicate `discretization(cells)`",
            ),
            ("discretization(cells): 1 1\nenvironment: 0\n".into(), 2, 14, "found '0'"),
            (cfg("3 2", &["0 0 0", "0 x 0"]), 6, 3, "in row 2 (y = 1), found 'x'"),
            (cfg("3 2", &["0 0 0", "0 0 -1"]), 6, 5, "found '-1'"),
            (cfg("3 2", &["0 0 0", "0 0"]), 6, 4, "expected 3 cells in row 2 (y = 1), found 2"),
            (cfg("3 2", &["0 0 0 0", "0 0 0"]), 5, 7, "expected 3 cells in row 1 (y = 0), found 4"),
            (
                cfg("3 2", &["0 0 0"]),
                6,
                1,
                "expected 2 rows after `environment:` (the header's H), found 1",
            ),
            (cfg("3 2", &[]), 5, 1, "found 0"),
            (
                cfg("3 1", &["0 0 0", "", "  1 1 1"]),
                7,
                3,
                "found more: extra row starting with '1'",
            ),
        ];
        for (text, line, column, needle) in cases {
            assert_parse_error(parse_cfg(&text, "t.cfg"), line, column, needle);
        }
    }

    #[test]
    fn display_names_file_line_and_column() {
        let e = parse_cfg(&cfg("3 1", &["0 0"]), "my.cfg").unwrap_err();
        assert_eq!(e.to_string(), "my.cfg:5:4: expected 3 cells in row 1 (y = 0), found 2");
    }

    #[test]
    fn all_blocked_is_a_layout_error() {
        assert_eq!(parse_cfg(&cfg("2 1", &["1 1"]), "t").unwrap_err(), LayoutError::NoFreeCell);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        #[test]
        fn never_panics_on_arbitrary_text(s in "\\PC*") {
            let _ = parse_cfg(&s, "p.cfg");
            let _ = parse_cfg(&format!("discretization(cells): 2 2\nenvironment:\n{s}"), "p.cfg");
        }

        #[test]
        fn never_panics_on_mutated_real_files(
            which in 0usize..6,
            edits in prop::collection::vec(
                (any::<usize>(), prop::sample::select(INTERESTING_BYTES), 0u8..3), 1..8),
        ) {
            let _ = parse_cfg(&mutate(REAL[which].1, &edits), "m.cfg");
        }
    }
}
