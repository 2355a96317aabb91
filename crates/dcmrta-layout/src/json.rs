//! A JSON grid format: the layout as rows of symbols, easy to write by hand, to send in a
//! request body and to produce from other tools.
//!
//! ```json
//! {
//!   "name": "tiny",
//!   "width": 4,
//!   "height": 3,
//!   "cell_size_m": 0.5,
//!   "rows": [
//!     "P.#D",
//!     "..#.",
//!     "...."
//!   ]
//! }
//! ```
//!
//! * `rows` (required): one string per grid row, top row first, every row the same length.
//!   Symbols: `.` free, `#` or `@` blocked, `P` pickup, `D` drop (the symbols of
//!   [`Layout::to_ascii`], plus MovingAI's `@`).
//! * `width`, `height` (optional): when present they must match `rows`; they let a reader
//!   catch a truncated row list. `1 ≤ width, height ≤ 4096`.
//! * `cell_size_m` (optional, default 1): the side of a cell in metres, a positive number.
//! * `name` (optional): the layout's name; without it the source name is used.
//! * Any other key is an error, so that a misspelt key is not silently ignored.
//!
//! JSON syntax errors keep serde_json's line and column. Errors inside `rows` point at the
//! offending character of the row string in the JSON text and name it by array index and
//! 1-based column within the row, e.g. `rows[3] column 7: unknown symbol 'x', expected one of
//! . # @ P D`.
//!
//! [`to_json`] writes this format with one row per line; [`parse_json`] reads it back to an
//! equal layout.

use std::collections::HashMap;

use serde::Deserialize;

use crate::text::{self, quote_char};
use crate::{CellKind, Layout, LayoutError, MAX_SIDE};

/// The document as serde sees it; positions come from [`locate`].
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Document {
    name: Option<String>,
    width: Option<u32>,
    height: Option<u32>,
    cell_size_m: Option<f64>,
    rows: Vec<String>,
}

/// Parses the JSON grid format. `source_name` names the input in errors and is the layout's
/// name when the document has no `name`.
///
/// # Errors
///
/// [`LayoutError::Parse`] for invalid JSON, a missing `rows`, an unknown key or a wrongly
/// typed value (serde_json's line and column), and for an empty, ragged or too large grid,
/// an unknown symbol, or `width`/`height`/`cell_size_m` values that do not fit (the position
/// of the value or character in the text); the [`Layout::new`] errors.
pub fn parse_json(text: &str, source_name: &str) -> Result<Layout, LayoutError> {
    let text = text::strip_bom(text);
    // serde would read a top-level array as the struct's fields in order; that is not the
    // documented format, so only an object is accepted.
    if let Some(line) = text::lines(text).find(|l| !l.text.trim().is_empty()) {
        let column = text::first_non_blank_column(line.text);
        let first = line.text.trim_start().chars().next().unwrap_or(' ');
        if first != '{' {
            return Err(text::error(
                source_name,
                line.number,
                column,
                format!(
                    "expected a JSON object `{{\"rows\": [...]}}`, found {}",
                    quote_char(first)
                ),
            ));
        }
    }
    let doc: Document =
        serde_json::from_str(text).map_err(|e| serde_error(text, source_name, &e))?;
    // Only needed on the error paths below, but cheap next to serde's own pass.
    let spots = locate(text).unwrap_or_default();
    let key_pos = |key: &str| spots.keys.get(key).map_or((1, 1), |s| (s.line, s.column));
    let err = |(line, column): (usize, usize), message: String| {
        text::error(source_name, line, column, message)
    };
    // Position of character `index` of `rows[row]` (the closing quote for index = length).
    let row_char = |row: usize, index: usize| {
        spots.rows.get(row).map_or(key_pos("rows"), |start| char_position(text, *start, index))
    };

    for (key, value) in [("width", doc.width), ("height", doc.height)] {
        if let Some(v) = value.filter(|v| !(1..=MAX_SIDE).contains(v)) {
            return Err(err(key_pos(key), format!("`{key}` {v} is outside 1..={MAX_SIDE}")));
        }
    }
    // serde_json's default float parsing may be one unit in the last place off, which would
    // break the `to_json` round trip; Rust's own parser is exact, so the number's text is
    // re-read from the source (rather than enabling a serde_json feature for the workspace).
    let cell_size_m = doc.cell_size_m.map(|parsed| {
        spots
            .keys
            .get("cell_size_m")
            .and_then(|spot| {
                let raw = &text[spot.byte..];
                let end = raw.find([',', '}', ']', ' ', '\t', '\r', '\n']).unwrap_or(raw.len());
                raw[..end].parse::<f64>().ok()
            })
            .unwrap_or(parsed)
    });
    if let Some(size) = cell_size_m.filter(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(err(
            key_pos("cell_size_m"),
            format!("expected `cell_size_m` as a positive number of metres, found {size}"),
        ));
    }
    let Some(first) = doc.rows.first() else {
        return Err(err(
            key_pos("rows"),
            "expected at least one row in `rows`, found an empty array".to_owned(),
        ));
    };
    if doc.rows.len() > MAX_SIDE as usize {
        return Err(err(
            key_pos("rows"),
            format!("`rows` has {} rows, more than {MAX_SIDE}", doc.rows.len()),
        ));
    }
    if let Some(h) = doc.height.filter(|&h| h as usize != doc.rows.len()) {
        return Err(err(
            key_pos("height"),
            format!("`height` is {h} but `rows` has {} rows", doc.rows.len()),
        ));
    }
    let (width, width_source) = match doc.width {
        Some(w) => (w as usize, "`width`".to_owned()),
        None => {
            let w = first.chars().count();
            if w == 0 {
                return Err(err(
                    row_char(0, 0),
                    "rows[0] is empty, expected at least one cell".to_owned(),
                ));
            }
            if w > MAX_SIDE as usize {
                return Err(err(
                    row_char(0, MAX_SIDE as usize),
                    format!("rows[0] has {w} cells, more than {MAX_SIDE}"),
                ));
            }
            (w, "the length of rows[0]".to_owned())
        }
    };

    let mut cells = Vec::with_capacity(width * doc.rows.len());
    for (r, row) in doc.rows.iter().enumerate() {
        let mut len = 0;
        for (i, c) in row.chars().enumerate() {
            len = i + 1;
            if i == width {
                return Err(err(
                    row_char(r, i),
                    format!(
                        "rows[{r}] has {} cells, expected {width} ({width_source})",
                        row.chars().count()
                    ),
                ));
            }
            cells.push(match c {
                '.' => CellKind::Free,
                '#' | '@' => CellKind::Blocked,
                'P' => CellKind::Pickup,
                'D' => CellKind::Drop,
                _ => {
                    return Err(err(
                        row_char(r, i),
                        format!(
                            "rows[{r}] column {}: unknown symbol {}, expected one of . # @ P D",
                            i + 1,
                            quote_char(c)
                        ),
                    ));
                }
            });
        }
        if len < width {
            return Err(err(
                row_char(r, len),
                format!("rows[{r}] has {len} cells, expected {width} ({width_source})"),
            ));
        }
    }
    let name = doc.name.unwrap_or_else(|| source_name.to_owned());
    let layout = Layout::new(name, width as u32, doc.rows.len() as u32, cells)?;
    Ok(match cell_size_m {
        Some(metres) => layout.with_cell_size(metres),
        None => layout,
    })
}

/// Writes `layout` in the JSON grid format, one row per line, so that diffs of layout files
/// stay readable. [`parse_json`] reads the result back to an equal layout.
pub fn to_json(layout: &Layout) -> String {
    let quoted = |s: &str| serde_json::to_string(s).unwrap_or_else(|_| "\"\"".to_owned());
    let mut out = String::with_capacity(layout.len() + 8 * layout.height() as usize + 128);
    out.push_str("{\n");
    out.push_str(&format!("  \"name\": {},\n", quoted(layout.name())));
    out.push_str(&format!("  \"width\": {},\n", layout.width()));
    out.push_str(&format!("  \"height\": {},\n", layout.height()));
    // serde_json prints the shortest text that reads back to the same f64; a non-finite size
    // has no JSON spelling and is left out (reading back gives the default).
    if layout.cell_size_m().is_finite() {
        let size = serde_json::to_string(&layout.cell_size_m()).unwrap_or_else(|_| "1".to_owned());
        out.push_str(&format!("  \"cell_size_m\": {size},\n"));
    }
    out.push_str("  \"rows\": [\n");
    let ascii = layout.to_ascii();
    let rows: Vec<&str> = ascii.lines().collect();
    for (i, row) in rows.iter().enumerate() {
        let comma = if i + 1 < rows.len() { "," } else { "" };
        out.push_str(&format!("    \"{row}\"{comma}\n"));
    }
    out.push_str("  ]\n}\n");
    out
}

/// Turns a serde_json error into a [`ParseError`](crate::ParseError) at the same place.
/// serde_json counts columns in bytes and appends " at line L column C" to its message; ours
/// are characters and the position is separate.
fn serde_error(text: &str, source_name: &str, e: &serde_json::Error) -> LayoutError {
    let message = e.to_string();
    let suffix = format!(" at line {} column {}", e.line(), e.column());
    let message = message.strip_suffix(&suffix).unwrap_or(&message).to_owned();
    let line = e.line().max(1);
    let line_text = text::lines(text).nth(line - 1).map_or("", |l| l.text);
    let column = text::column_of_byte(line_text, e.column()).saturating_sub(1).max(1);
    text::error(source_name, line, column, message)
}

/// A place in the text: byte offset and 1-based line and character column.
#[derive(Debug, Clone, Copy, Default)]
struct Spot {
    byte: usize,
    line: usize,
    column: usize,
}

/// Where the top-level values and the row strings start.
#[derive(Debug, Default)]
struct Spots {
    /// Start of each top-level key's value.
    keys: HashMap<String, Spot>,
    /// Opening quote of each element of `rows`.
    rows: Vec<Spot>,
}

/// Finds value positions in a document serde_json has already accepted (so the scanner can be
/// minimal); `None` if the text is not shaped as expected.
fn locate(text: &str) -> Option<Spots> {
    let mut s = Scanner { bytes: text.as_bytes(), at: Spot { byte: 0, line: 1, column: 1 } };
    let mut spots = Spots::default();
    s.ws();
    s.expect(b'{')?;
    loop {
        s.ws();
        if s.peek()? == b'}' {
            return Some(spots);
        }
        let key = s.string()?;
        s.ws();
        s.expect(b':')?;
        s.ws();
        spots.keys.insert(key.clone(), s.at);
        if key == "rows" && s.peek()? == b'[' {
            s.bump();
            loop {
                s.ws();
                if s.peek()? == b']' {
                    s.bump();
                    break;
                }
                spots.rows.push(s.at);
                s.value(0)?;
                s.ws();
                if s.peek()? == b',' {
                    s.bump();
                }
            }
        } else {
            s.value(0)?;
        }
        s.ws();
        if s.peek()? == b',' {
            s.bump();
        }
    }
}

/// Position of decoded character `index` of the JSON string literal starting at `start` (its
/// opening quote); escapes such as `\u0041` take several source characters per character.
fn char_position(text: &str, start: Spot, index: usize) -> (usize, usize) {
    let mut s = Scanner { bytes: text.as_bytes(), at: start };
    s.bump(); // the opening quote
    for _ in 0..index {
        if s.string_char().is_none() {
            break;
        }
    }
    (s.at.line, s.at.column)
}

struct Scanner<'a> {
    bytes: &'a [u8],
    at: Spot,
}

impl Scanner<'_> {
    fn peek(&self) -> Option<u8> {
        self.bytes.get(self.at.byte).copied()
    }

    fn bump(&mut self) -> Option<u8> {
        let b = self.peek()?;
        self.at.byte += 1;
        if b == b'\n' {
            self.at.line += 1;
            self.at.column = 1;
        } else if b & 0xC0 != 0x80 {
            // Count a character at its first byte, not at UTF-8 continuation bytes.
            self.at.column += 1;
        }
        Some(b)
    }

    fn ws(&mut self) {
        while matches!(self.peek(), Some(b' ' | b'\t' | b'\n' | b'\r')) {
            self.bump();
        }
    }

    fn expect(&mut self, b: u8) -> Option<()> {
        (self.bump()? == b).then_some(())
    }

    /// A string literal, decoded.
    fn string(&mut self) -> Option<String> {
        self.expect(b'"')?;
        let mut out = String::new();
        loop {
            if self.peek()? == b'"' {
                self.bump();
                return Some(out);
            }
            out.push(self.string_char()?);
        }
    }

    /// One decoded character inside a string literal.
    fn string_char(&mut self) -> Option<char> {
        let start = self.at.byte;
        match self.bump()? {
            b'"' => None,
            b'\\' => match self.bump()? {
                b'u' => {
                    let hi = self.hex4()?;
                    if (0xD800..0xDC00).contains(&hi)
                        && self.bytes.get(self.at.byte) == Some(&b'\\')
                    {
                        self.bump();
                        self.expect(b'u')?;
                        let lo = self.hex4()?;
                        char::from_u32(0x10000 + ((hi - 0xD800) << 10) + (lo.checked_sub(0xDC00)?))
                    } else {
                        char::from_u32(hi)
                    }
                }
                b'n' => Some('\n'),
                b't' => Some('\t'),
                b'r' => Some('\r'),
                b'b' => Some('\u{8}'),
                b'f' => Some('\u{c}'),
                other => Some(other as char),
            },
            _ => {
                while self.peek().is_some_and(|b| b & 0xC0 == 0x80) {
                    self.bump();
                }
                std::str::from_utf8(&self.bytes[start..self.at.byte]).ok()?.chars().next()
            }
        }
    }

    fn hex4(&mut self) -> Option<u32> {
        let mut v = 0;
        for _ in 0..4 {
            v = v * 16 + char::from(self.bump()?).to_digit(16)?;
        }
        Some(v)
    }

    /// Skips any JSON value.
    fn value(&mut self, depth: usize) -> Option<()> {
        // serde_json refuses deeper nesting than this, so valid input never reaches it.
        if depth > 200 {
            return None;
        }
        match self.peek()? {
            b'"' => {
                self.string()?;
            }
            open @ (b'{' | b'[') => {
                let close = if open == b'{' { b'}' } else { b']' };
                self.bump();
                loop {
                    self.ws();
                    match self.peek()? {
                        b if b == close => {
                            self.bump();
                            break;
                        }
                        b',' | b':' => {
                            self.bump();
                        }
                        _ => self.value(depth + 1)?,
                    }
                }
            }
            _ => {
                let start = self.at.byte;
                while !matches!(
                    self.peek(),
                    None | Some(b',' | b'}' | b']' | b' ' | b'\t' | b'\n' | b'\r')
                ) {
                    self.bump();
                }
                // An empty scalar means the text is not JSON; stop rather than loop.
                if self.at.byte == start {
                    return None;
                }
            }
        }
        Some(())
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;
    use crate::text::testing::{INTERESTING_BYTES, assert_parse_error, mutate};

    #[test]
    fn parses_the_documented_example() {
        let text = r#"{
  "name": "tiny",
  "width": 4,
  "height": 3,
  "cell_size_m": 0.5,
  "rows": [
    "P.#D",
    "..@.",
    "...."
  ]
}"#;
        let l = parse_json(text, "t.json").unwrap();
        assert_eq!(l.name(), "tiny");
        assert_eq!(l.cell_size_m(), 0.5);
        assert_eq!(l.to_ascii(), "P.#D\n..#.\n....\n");
        let minimal = parse_json(r#"{"rows":[".."]}"#, "m.json").unwrap();
        assert_eq!((minimal.name(), minimal.cell_size_m()), ("m.json", 1.0));
    }

    #[test]
    fn every_error_has_its_position() {
        let cases: Vec<(&str, usize, usize, &str)> = vec![
            ("", 1, 1, "EOF while parsing a value"),
            ("[1]", 1, 1, "expected a JSON object `{\"rows\": [...]}`, found '['"),
            ("\n  42", 2, 3, "found '4'"),
            ("{\"rows\": [1]}", 1, 11, "invalid type: integer `1`, expected a string"),
            ("{\n  \"rows\": [\".\"],\n  \"colour\": 1\n}", 3, 10, "unknown field `colour`"),
            ("{\"name\": \"x\"}", 1, 13, "missing field `rows`"),
            ("{\"rows\": [\".\"]} x", 1, 17, "trailing characters"),
            // serde_json reports the key's closing quote, byte 5 but character 4.
            ("{\"é\": 1, \"rows\": [\".\"]}", 1, 4, "unknown field `é`"),
            ("{\"width\": -1, \"rows\": [\".\"]}", 1, 12, "invalid value: integer `-1`"),
            ("{\"width\": 0, \"rows\": [\".\"]}", 1, 11, "`width` 0 is outside 1..=4096"),
            ("{\"height\": 9999, \"rows\": [\".\"]}", 1, 12, "`height` 9999 is outside"),
            (
                "{\"cell_size_m\": -0.5, \"rows\": [\".\"]}",
                1,
                17,
                "positive number of metres, found -0.5",
            ),
            ("{\"rows\": []}", 1, 10, "expected at least one row in `rows`, found an empty array"),
            ("{\"rows\": [\"\"]}", 1, 12, "rows[0] is empty"),
            ("{\"height\": 2,\n \"rows\": [\".\"]}", 1, 12, "`height` is 2 but `rows` has 1 rows"),
            (
                "{\"rows\": [\n  \"...\",\n  \"..x.\"\n]}",
                3,
                6,
                "rows[1] column 3: unknown symbol 'x', expected one of . # @ P D",
            ),
            (
                "{\"rows\": [\"..\", \"...\"]}",
                1,
                20,
                "rows[1] has 3 cells, expected 2 (the length of rows[0])",
            ),
            ("{\"rows\": [\"..\", \".\"]}", 1, 19, "rows[1] has 1 cells, expected 2"),
            (
                "{\"width\": 3, \"rows\": [\"..\"]}",
                1,
                26,
                "rows[0] has 2 cells, expected 3 (`width`)",
            ),
            // Escapes: `\u002e` is one cell '.', six characters of text.
            ("{\"rows\": [\"\\u002e.\\tx\"]}", 1, 19, "rows[0] column 3: unknown symbol '\\t'"),
            ("{\"rows\": [\"\\ud83d\\ude00\"]}", 1, 12, "unknown symbol '😀'"),
        ];
        for (text, line, column, needle) in cases {
            assert_parse_error(parse_json(text, "t.json"), line, column, needle);
        }
        let wide = format!("{{\"rows\": [\"{}\"]}}", ".".repeat(4100));
        assert_parse_error(
            parse_json(&wide, "t.json"),
            1,
            4108,
            "rows[0] has 4100 cells, more than 4096",
        );
    }

    #[test]
    fn layout_errors_pass_through() {
        assert_eq!(
            parse_json(r#"{"rows": ["P."]}"#, "t").unwrap_err(),
            LayoutError::MissingRegion { present: "pickup", missing: "drop" }
        );
    }

    #[test]
    fn to_json_round_trips_builtins() {
        for name in ["A", "E-256", "gen:40x30"] {
            let l = crate::builtin(name).unwrap();
            let text = to_json(&l);
            assert_eq!(parse_json(&text, "x").unwrap(), l, "{name}");
        }
        let l = crate::builtin("A").unwrap();
        assert!(to_json(&l).starts_with("{\n  \"name\": \"A\",\n  \"width\": 64,\n"));
    }

    /// A valid random layout: free/blocked cells, and optionally one pickup and one drop cell
    /// in the main area.
    fn arb_layout() -> impl Strategy<Value = Layout> {
        (1u32..10, 1u32..10)
            .prop_flat_map(|(w, h)| {
                (
                    Just((w, h)),
                    prop::collection::vec(any::<bool>(), (w * h) as usize),
                    any::<Option<(usize, usize)>>(),
                    "\\PC{0,12}",
                    (1e-9f64..1e9),
                )
            })
            .prop_map(|((w, h), blocked, regions, name, size)| {
                let mut cells: Vec<CellKind> = blocked
                    .iter()
                    .map(|&b| if b { CellKind::Blocked } else { CellKind::Free })
                    .collect();
                cells[0] = CellKind::Free;
                let plain = Layout::new("p", w, h, cells.clone()).unwrap();
                let main = plain.main_area();
                if let Some((p, d)) = regions.filter(|_| main.len() >= 2) {
                    let (p, d) = (p % main.len(), d % main.len());
                    let d = if d == p { (p + 1) % main.len() } else { d };
                    cells[plain.index(main[p])] = CellKind::Pickup;
                    cells[plain.index(main[d])] = CellKind::Drop;
                }
                Layout::new(name, w, h, cells).unwrap().with_cell_size(size)
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        #[test]
        fn round_trips(layout in arb_layout()) {
            let text = to_json(&layout);
            prop_assert_eq!(parse_json(&text, "x").unwrap(), layout);
        }

        #[test]
        fn never_panics_on_arbitrary_text(s in "\\PC*") {
            let _ = parse_json(&s, "p.json");
            let _ = parse_json(&format!("{{\"rows\": [\"{s}\"]}}"), "p.json");
        }

        #[test]
        fn never_panics_on_mutated_documents(
            layout in arb_layout(),
            edits in prop::collection::vec(
                (any::<usize>(), prop::sample::select(INTERESTING_BYTES), 0u8..3), 1..8),
        ) {
            let _ = parse_json(&mutate(&to_json(&layout), &edits), "m.json");
        }
    }
}
