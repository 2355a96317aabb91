//! Shared helpers of the text loaders: line splitting, whitespace tokens with 1-based character
//! columns, the end-of-input position and error construction.
//!
//! Every loader reports positions the same way ([`ParseError`]: 1-based line, 1-based column
//! counted in characters, not bytes), so the helpers live in one place.

use crate::{LayoutError, ParseError};

/// One line of the input without its line terminator (`\n` or `\r\n`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Line<'a> {
    /// 1-based line number.
    pub number: usize,
    /// The line's text without the terminator.
    pub text: &'a str,
}

/// The lines of `text`. Unlike `str::split('\n')` this yields no empty line after a final
/// newline, so "the file ends here" and "the file has an empty last line" are not confused.
pub(crate) fn lines(text: &str) -> impl Iterator<Item = Line<'_>> {
    text.split_inclusive('\n').enumerate().map(|(i, raw)| {
        let without_lf = raw.strip_suffix('\n').unwrap_or(raw);
        Line { number: i + 1, text: without_lf.strip_suffix('\r').unwrap_or(without_lf) }
    })
}

/// `text` without a leading UTF-8 byte-order mark. Editors do not show the mark as a column,
/// so positions are counted after it.
pub(crate) fn strip_bom(text: &str) -> &str {
    text.strip_prefix('\u{feff}').unwrap_or(text)
}

/// Position just past the last character: where "unexpected end of input" errors point.
pub(crate) fn end_position(text: &str) -> (usize, usize) {
    match lines(text).last() {
        None => (1, 1),
        Some(last) if text.ends_with('\n') => (last.number + 1, 1),
        Some(last) => (last.number, char_len(last.text) + 1),
    }
}

/// Number of characters (not bytes) of `s`; columns are counted in characters.
pub(crate) fn char_len(s: &str) -> usize {
    s.chars().count()
}

/// 1-based column of the character at byte offset `byte` of `line`.
pub(crate) fn column_of_byte(line: &str, byte: usize) -> usize {
    line.char_indices().take_while(|&(i, _)| i < byte).count() + 1
}

/// A whitespace-separated token with its 1-based character column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Token<'a> {
    /// 1-based column of the token's first character.
    pub column: usize,
    /// The token text.
    pub text: &'a str,
}

/// The whitespace-separated tokens of one line. Columns are computed in one pass, because the
/// SBPL rows have 64+ tokens and recounting from the line start per token would be quadratic.
pub(crate) fn tokens(line: &str) -> Vec<Token<'_>> {
    let mut out = Vec::new();
    let mut start: Option<(usize, usize)> = None; // (byte, column) of the current token
    let mut column = 0;
    for (byte, c) in line.char_indices() {
        column += 1;
        match (c.is_whitespace(), start) {
            (true, Some((b, col))) => {
                out.push(Token { column: col, text: &line[b..byte] });
                start = None;
            }
            (false, None) => start = Some((byte, column)),
            _ => {}
        }
    }
    if let Some((b, col)) = start {
        out.push(Token { column: col, text: &line[b..] });
    }
    out
}

/// Column of the first non-whitespace character of `line` (1 for a blank line).
pub(crate) fn first_non_blank_column(line: &str) -> usize {
    line.chars().position(|c| !c.is_whitespace()).map_or(1, |p| p + 1)
}

/// `s` quoted for a message: control characters escaped and long text shortened, so that an
/// error about a 10 000-character line stays readable.
pub(crate) fn quote(s: &str) -> String {
    const MAX: usize = 40;
    let mut out = String::from("'");
    for (i, c) in s.chars().enumerate() {
        if i == MAX {
            out.push('…');
            break;
        }
        out.extend(c.escape_debug());
    }
    out.push('\'');
    out
}

/// A single character quoted for a message (`'x'`, `'\t'`).
pub(crate) fn quote_char(c: char) -> String {
    format!("'{}'", c.escape_debug())
}

/// Builds the [`LayoutError::Parse`] for a position.
pub(crate) fn error(
    source_name: &str,
    line: usize,
    column: usize,
    message: impl Into<String>,
) -> LayoutError {
    LayoutError::Parse(ParseError {
        source_name: source_name.to_owned(),
        line,
        column,
        message: message.into(),
    })
}

#[cfg(test)]
pub(crate) mod testing {
    //! Assertions shared by the loaders' unit tests.

    use crate::{Layout, LayoutError};

    /// Asserts that `result` is a parse error at `line:column` whose message contains `needle`.
    #[track_caller]
    pub(crate) fn assert_parse_error(
        result: Result<Layout, LayoutError>,
        line: usize,
        column: usize,
        needle: &str,
    ) {
        match result {
            Err(LayoutError::Parse(e)) => {
                assert_eq!(
                    (e.line, e.column),
                    (line, column),
                    "wrong position for error {e} (expected message with {needle:?})"
                );
                assert!(e.message.contains(needle), "message {:?} lacks {needle:?}", e.message);
            }
            Err(other) => panic!("expected a parse error containing {needle:?}, got {other}"),
            Ok(l) => panic!(
                "expected a parse error containing {needle:?}, got a {}×{} layout",
                l.width(),
                l.height()
            ),
        }
    }

    /// Applies `edits` (position, byte, action) to `bytes`: 0 replaces, 1 inserts, 2 deletes.
    /// Used by the "mutated real file" property tests of every loader.
    pub(crate) fn mutate(text: &str, edits: &[(usize, u8, u8)]) -> String {
        let mut bytes = text.as_bytes().to_vec();
        for &(pos, byte, action) in edits {
            if bytes.is_empty() {
                bytes.push(byte);
                continue;
            }
            let i = pos % bytes.len();
            match action % 3 {
                0 => bytes[i] = byte,
                1 => bytes.insert(i, byte),
                _ => {
                    bytes.remove(i);
                }
            }
        }
        String::from_utf8_lossy(&bytes).into_owned()
    }

    /// Bytes that matter to the loaders' grammars, so that mutations often produce
    /// near-valid input instead of only garbage.
    pub(crate) const INTERESTING_BYTES: &[u8] = b" \n\r\t0123456789.,()#%:-{}[]\"\\@TGSEPDx";
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_and_end_position() {
        let ls: Vec<_> = lines("a\r\nbc\n\nd").map(|l| (l.number, l.text)).collect();
        assert_eq!(ls, vec![(1, "a"), (2, "bc"), (3, ""), (4, "d")]);
        for (text, end) in [("", (1, 1)), ("ab", (1, 3)), ("ab\n", (2, 1)), ("a\nxé", (2, 3))] {
            assert_eq!(end_position(text), end, "{text:?}");
        }
    }

    #[test]
    fn tokens_have_character_columns() {
        let t = tokens("  é1 \t22  3");
        let got: Vec<_> = t.iter().map(|t| (t.column, t.text)).collect();
        assert_eq!(got, vec![(3, "é1"), (7, "22"), (11, "3")]);
        assert_eq!(column_of_byte("é1x", 3), 3);
        assert_eq!(first_non_blank_column("   x"), 4);
        assert_eq!(quote("a\tb"), "'a\\tb'");
        assert_eq!(quote(&"x".repeat(50)).chars().count(), 43);
    }
}
