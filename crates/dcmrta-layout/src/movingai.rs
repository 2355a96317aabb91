//! Loader for MovingAI grid maps (`.map`), the format of the MAPF benchmark sets and of the
//! League of Robot Runners (MAPF competition) warehouse maps.
//!
//! ```text
//! type octile
//! height 63
//! width 161
//! map
//! TTTTTTTTTT…                      (H rows of exactly W characters)
//! ```
//!
//! * Line 1 must be `type octile` (the only type MovingAI defines).
//! * Then `height H` and `width W` in either order, each exactly once, `1 ≤ W, H ≤ 4096`,
//!   then `map`. Blank header lines are skipped.
//! * Then exactly `H` lines of exactly `W` characters (a trailing `\r` is dropped); text other
//!   than blank lines after the last row is an error.
//!
//! Symbols:
//!
//! | symbol | meaning in the format             | cell kind here |
//! |--------|-----------------------------------|----------------|
//! | `.` `G` | passable terrain                 | [`CellKind::Free`] |
//! | `@` `O` | out of bounds                    | [`CellKind::Blocked`] |
//! | `T`    | tree (an obstacle in warehouse maps: racks) | [`CellKind::Blocked`] |
//! | `W`    | water                             | [`CellKind::Blocked`] |
//! | `E`    | emitter: where goods enter        | [`CellKind::Pickup`] (see below) |
//! | `S`    | service point: where goods leave  | [`CellKind::Drop`] (see below) |
//!
//! **E/S rule.** An emitter is where items appear, so it is a task origin (pickup); a service
//! point is where they are delivered, a task destination (drop). A [`Layout`] must declare
//! pickup and drop cells together or not at all, and plain MovingAI maps use `S` (swamp) as
//! ordinary passable terrain. So `E` and `S` become pickup and drop only when the map has
//! *both*; if only one of the two symbols appears, its cells are loaded as
//! [`CellKind::Free`] and the regions are derived by [`Layout::pickup_region`] /
//! [`Layout::drop_region`] as for maps without either.

use crate::text::{self, end_position, first_non_blank_column, quote, quote_char, tokens};
use crate::{CellKind, Layout, LayoutError, MAX_SIDE};

/// The accepted symbols, for error messages.
const SYMBOLS: &str = ". G @ O T W S E";

/// Parses a MovingAI `.map`. `source_name` names the input in errors and becomes the layout's
/// name.
///
/// # Errors
///
/// [`LayoutError::Parse`] with line and column for a malformed header, an unknown symbol, a
/// row of the wrong length, missing rows or text after the last row; the [`Layout::new`]
/// errors (for example an emitter that cannot be reached from the main area).
pub fn parse_map(text: &str, source_name: &str) -> Result<Layout, LayoutError> {
    let text = text::strip_bom(text);
    let err = |line: usize, column: usize, message: String| {
        text::error(source_name, line, column, message)
    };
    let mut lines = text::lines(text);

    let first = lines.next();
    let first_text = first.map_or("", |l| l.text);
    let toks = tokens(first_text);
    match toks.as_slice() {
        [t, o] if t.text == "type" && o.text == "octile" => {}
        [t, other, ..] if t.text == "type" && other.text != "octile" => {
            return Err(err(
                1,
                other.column,
                format!("expected map type `octile`, found {}", quote(other.text)),
            ));
        }
        [_, _, extra, ..] if toks[0].text == "type" => {
            return Err(err(
                1,
                extra.column,
                format!("expected end of line after `type octile`, found {}", quote(extra.text)),
            ));
        }
        _ => {
            let found = if first.is_none() {
                "end of input".to_owned()
            } else if toks.is_empty() {
                "an empty line".to_owned()
            } else {
                quote(first_text.trim())
            };
            return Err(err(
                1,
                first_non_blank_column(first_text),
                format!("expected the header `type octile`, found {found}"),
            ));
        }
    }

    // `height H` / `width W` in either order, then `map`.
    let mut height: Option<(u32, usize)> = None; // (value, line)
    let mut width: Option<(u32, usize)> = None;
    loop {
        let Some(line) = lines.next() else {
            let (l, c) = end_position(text);
            let missing = match (height, width) {
                (None, _) => "`height H`",
                (_, None) => "`width W`",
                _ => "`map`",
            };
            return Err(err(l, c, format!("expected {missing}, found end of input")));
        };
        let toks = tokens(line.text);
        let Some(key) = toks.first() else { continue };
        let slot = match key.text {
            "map" => {
                if let Some(extra) = toks.get(1) {
                    return Err(err(
                        line.number,
                        extra.column,
                        format!("expected end of line after `map`, found {}", quote(extra.text)),
                    ));
                }
                let missing = match (height, width) {
                    (None, _) => Some("height H"),
                    (_, None) => Some("width W"),
                    _ => None,
                };
                if let Some(missing) = missing {
                    return Err(err(
                        line.number,
                        key.column,
                        format!("expected `{missing}` before `map`"),
                    ));
                }
                break;
            }
            "height" => &mut height,
            "width" => &mut width,
            _ => {
                return Err(err(
                    line.number,
                    key.column,
                    format!(
                        "expected `height H`, `width W` or `map`, found {}",
                        quote(line.text.trim())
                    ),
                ));
            }
        };
        if let Some((_, first_line)) = *slot {
            return Err(err(
                line.number,
                key.column,
                format!("duplicate `{}` (first on line {first_line})", key.text),
            ));
        }
        let value = match toks.as_slice() {
            [] | [_] => {
                return Err(err(
                    line.number,
                    text::char_len(line.text) + 1,
                    format!("expected a number after `{}`, found end of line", key.text),
                ));
            }
            [_, v] => v,
            [_, _, extra, ..] => {
                return Err(err(
                    line.number,
                    extra.column,
                    format!(
                        "expected end of line after `{}`, found {}",
                        key.text,
                        quote(extra.text)
                    ),
                ));
            }
        };
        let v = match value.text.parse::<u32>() {
            Ok(v) if (1..=MAX_SIDE).contains(&v) => v,
            Ok(v) => {
                return Err(err(
                    line.number,
                    value.column,
                    format!("{} {v} is outside 1..={MAX_SIDE}", key.text),
                ));
            }
            Err(_) => {
                return Err(err(
                    line.number,
                    value.column,
                    format!(
                        "expected the {} as a positive integer, found {}",
                        key.text,
                        quote(value.text)
                    ),
                ));
            }
        };
        *slot = Some((v, line.number));
    }
    let (height, width) = (height.map_or(0, |h| h.0), width.map_or(0, |w| w.0));

    // The rows. Unlike the header, blank lines here are rows (of the wrong length).
    let mut cells = Vec::with_capacity(width as usize * height as usize);
    let mut rows = 0u32;
    for line in lines.by_ref() {
        if rows == height {
            if line.text.trim().is_empty() {
                continue;
            }
            return Err(err(
                line.number,
                first_non_blank_column(line.text),
                format!(
                    "expected {height} map rows (the header's height), found more: extra line {}",
                    quote(line.text.trim())
                ),
            ));
        }
        let mut len = 0usize;
        for (i, c) in line.text.chars().enumerate() {
            len = i + 1;
            if i == width as usize {
                return Err(err(
                    line.number,
                    i + 1,
                    format!(
                        "expected {width} characters in row {} (y = {rows}), found {}",
                        rows + 1,
                        text::char_len(line.text)
                    ),
                ));
            }
            cells.push(match c {
                '.' | 'G' => CellKind::Free,
                '@' | 'O' | 'T' | 'W' => CellKind::Blocked,
                'E' => CellKind::Pickup,
                'S' => CellKind::Drop,
                _ => {
                    return Err(err(
                        line.number,
                        i + 1,
                        format!(
                            "unknown symbol {} at x = {i} in row {} (y = {rows}), expected one of \
                             {SYMBOLS}",
                            quote_char(c),
                            rows + 1
                        ),
                    ));
                }
            });
        }
        if len < width as usize {
            return Err(err(
                line.number,
                len + 1,
                format!(
                    "expected {width} characters in row {} (y = {rows}), found {len}",
                    rows + 1
                ),
            ));
        }
        rows += 1;
    }
    if rows < height {
        let (l, c) = end_position(text);
        return Err(err(
            l,
            c,
            format!("expected {height} map rows (the header's height), found {rows}"),
        ));
    }

    // The E/S rule of the module documentation.
    let has = |k: CellKind| cells.contains(&k);
    if has(CellKind::Pickup) != has(CellKind::Drop) {
        for c in &mut cells {
            if matches!(c, CellKind::Pickup | CellKind::Drop) {
                *c = CellKind::Free;
            }
        }
    }
    Layout::new(source_name, width, height, cells)
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;
    use crate::text::testing::{INTERESTING_BYTES, assert_parse_error, mutate};

    const WAREHOUSE: &str = include_str!("../tests/data/warehouse-10-20-10-2-1.map");

    fn map(header: &str, rows: &[&str]) -> String {
        let mut s = format!("type octile\n{header}map\n");
        for r in rows {
            s.push_str(r);
            s.push('\n');
        }
        s
    }

    #[test]
    fn parses_the_movingai_warehouse() {
        let l = parse_map(WAREHOUSE, "warehouse.map").unwrap();
        assert_eq!((l.width(), l.height()), (161, 63));
        assert_eq!(l.kinds().iter().filter(|k| **k == CellKind::Free).count(), 5699);
        assert_eq!(l.kind(crate::Cell::new(26, 2)), Some(CellKind::Blocked));
        assert_eq!(l.kind(crate::Cell::new(36, 2)), Some(CellKind::Free));
        assert_eq!(l.name(), "warehouse.map");
    }

    #[test]
    fn good_small_inputs() {
        let check = |text: &str, ascii: &str| {
            let l = parse_map(text, "t.map").unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(l.to_ascii(), ascii, "{text:?}");
        };
        check(&map("height 2\nwidth 3\n", &[".G@", "OTW"]), "..#\n###\n");
        // Width before height, CRLF, blank header line, trailing blank lines.
        check("type octile\r\nwidth 2\r\n\r\nheight 1\r\nmap\r\n.@\r\n\r\n", ".#\n");
        // Both E and S: pickup and drop.
        check(&map("height 2\nwidth 3\n", &["E..", "..S"]), "P..\n..D\n");
        // Only S (swamp in plain MovingAI maps) or only E: plain free floor.
        check(&map("height 1\nwidth 3\n", &["S.S"]), "...\n");
        check(&map("height 1\nwidth 3\n", &["E@."]), ".#.\n");
    }

    #[test]
    fn every_error_has_its_position() {
        let hw = "height 2\nwidth 3\n";
        let cases: Vec<(String, usize, usize, &str)> = vec![
            ("".into(), 1, 1, "expected the header `type octile`, found end of input"),
            ("\n".into(), 1, 1, "found an empty line"),
            ("  octile map\n".into(), 1, 3, "found 'octile map'"),
            ("type hex\n".into(), 1, 6, "expected map type `octile`, found 'hex'"),
            ("type\n".into(), 1, 1, "expected the header `type octile`, found 'type'"),
            ("type octile 2\n".into(), 1, 13, "expected end of line after `type octile`"),
            ("type octile\n".into(), 2, 1, "expected `height H`, found end of input"),
            ("type octile\nheight 2\n".into(), 3, 1, "expected `width W`, found end of input"),
            ("type octile\nheight 2\nwidth 2".into(), 3, 8, "expected `map`, found end of input"),
            ("type octile\nmap\n".into(), 2, 1, "expected `height H` before `map`"),
            ("type octile\nheight 1\n map\n".into(), 3, 2, "expected `width W` before `map`"),
            ("type octile\nheight 1\nwidth 1\nmap x\n".into(), 4, 5, "after `map`, found 'x'"),
            ("type octile\nsize 3\n".into(), 2, 1, "expected `height H`, `width W` or `map`"),
            ("type octile\nheight\n".into(), 2, 7, "expected a number after `height`"),
            ("type octile\nheight 3 4\n".into(), 2, 10, "after `height`, found '4'"),
            (
                "type octile\nheight three\n".into(),
                2,
                8,
                "height as a positive integer, found 'three'",
            ),
            ("type octile\nwidth 0\n".into(), 2, 7, "width 0 is outside 1..=4096"),
            ("type octile\nwidth 4097\n".into(), 2, 7, "width 4097 is outside"),
            (
                "type octile\nwidth 2\nheight 2\n  width 2\n".into(),
                4,
                3,
                "duplicate `width` (first on line 2)",
            ),
            (
                map(hw, &["...", ".x."]),
                6,
                2,
                "unknown symbol 'x' at x = 1 in row 2 (y = 1), expected one of . G @ O T W S E",
            ),
            (map(hw, &["...", "..\t"]), 6, 3, "unknown symbol '\\t'"),
            (map(hw, &["...", ".."]), 6, 3, "expected 3 characters in row 2 (y = 1), found 2"),
            (map(hw, &["...", ""]), 6, 1, "found 0"),
            (map(hw, &["....", "..."]), 5, 4, "expected 3 characters in row 1 (y = 0), found 4"),
            (map(hw, &["..."]), 6, 1, "expected 2 map rows (the header's height), found 1"),
            (map(hw, &["...", "...", "", " ..."]), 8, 2, "found more: extra line '...'"),
        ];
        for (text, line, column, needle) in cases {
            assert_parse_error(parse_map(&text, "t.map"), line, column, needle);
        }
    }

    #[test]
    fn unreachable_emitter_is_a_layout_error() {
        let e = parse_map(&map("height 3\nwidth 3\n", &["E@.", "@..", "..S"]), "t").unwrap_err();
        assert_eq!(e, LayoutError::Unreachable { kind: "pickup", x: 0, y: 0 });
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        #[test]
        fn never_panics_on_arbitrary_text(s in "\\PC*") {
            let _ = parse_map(&s, "p.map");
            let _ = parse_map(&format!("type octile\nheight 2\nwidth 2\nmap\n{s}"), "p.map");
        }

        #[test]
        fn never_panics_on_mutated_real_file(
            edits in prop::collection::vec(
                (any::<usize>(), prop::sample::select(INTERESTING_BYTES), 0u8..3), 1..8),
        ) {
            let _ = parse_map(&mutate(WAREHOUSE, &edits), "m.map");
        }
    }
}
