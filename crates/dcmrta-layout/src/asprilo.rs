//! Loader for asprilo warehouse instances (`.lp`, answer-set-programming facts), the layout
//! generator the DC-MRTA paper cites.
//!
//! An instance is a list of ground facts such as
//!
//! ```text
//! % comment
//! #program base.
//! init(object(node,1),value(at,(1,1))).
//! init(object(highway,1),value(at,(1,1))).
//! init(object(shelf,3),value(at,(7,3))).
//! init(object(pickingStation,1),value(at,(4,1))).
//! init(object(product,1),value(on,(9,4))).
//! ```
//!
//! What is read:
//!
//! * Only `init(object(TYPE,ID),value(at,(X,Y))).` facts with TYPE in `node`, `highway`,
//!   `robot`, `shelf`, `pickingStation` shape the grid. Other attributes (`on`, `line`,
//!   `pickingStation`, …), other object types (`product`, `order`, …) and other predicates are
//!   ignored, but must still be well-formed terms.
//! * Coordinates are 1-based, `X` the column and `Y` the row, `(1,1)` the top-left corner as
//!   drawn by the asprilo visualizer; cell `(X,Y)` is our [`crate::Cell`] `(X-1, Y-1)`.
//! * The grid is the bounding box of the nodes anchored at `(1,1)`: width = largest `X`,
//!   height = largest `Y`. A cell with a node (or a highway — highways are nodes where shelves
//!   may not be put down) is passable; a cell without one is [`CellKind::Blocked`].
//! * **Shelves.** In asprilo a shelf stands on a node and robots drive *under* it, so a shelf
//!   is not an obstacle for an empty robot. We keep the shelf's cell passable and mark it
//!   [`CellKind::Pickup`]: it is where a robot picks the shelf up. Blocking shelf cells
//!   instead would make each shelf unreachable for the robot sent to fetch it, and rows of
//!   shelves would become walls that cut other storage nodes off from the highways.
//! * `pickingStation` cells are [`CellKind::Drop`]; when a shelf and a station share a cell,
//!   the station wins (deliveries go there).
//! * Robots, shelves and stations must stand on a node, and coordinates must be `≥ 1` and
//!   `≤ 4096`; both are reported with the fact's position.
//! * As for MovingAI maps, a [`Layout`] needs pickup and drop cells together or neither: an
//!   instance with shelves but no picking station (or the reverse) is loaded with those cells
//!   as [`CellKind::Free`], and the regions are derived by [`Layout::pickup_region`] /
//!   [`Layout::drop_region`].
//!
//! Syntax accepted: `%` line comments, `%* … *%` block comments, directives starting with `#`
//! (skipped up to their final `.`), and facts whose arguments are constants, integers
//! (optionally negative), strings, function terms and tuples. Rules (`:-`) and variables are
//! rejected, because an instance file is plain data.

use std::collections::HashSet;

use crate::text;
use crate::{CellKind, Layout, LayoutError, MAX_SIDE};

/// Deepest term nesting accepted; instance facts nest 4 deep, and the limit keeps hostile input
/// from overflowing the stack of the recursive parser.
const MAX_DEPTH: usize = 64;

/// Parses an asprilo instance. `source_name` names the input in errors and becomes the
/// layout's name.
///
/// # Errors
///
/// [`LayoutError::Parse`] with line and column for a syntax error, a malformed `init` fact,
/// an `at` value that is not a pair of integers, a coordinate below 1 or above 4096, an
/// object that does not stand on a node, or an instance without nodes; the [`Layout::new`]
/// errors (for example a shelf in a part of the grid cut off from the main area).
pub fn parse_lp(text: &str, source_name: &str) -> Result<Layout, LayoutError> {
    let text = text::strip_bom(text);
    let err = |pos: Pos, message: String| text::error(source_name, pos.line, pos.column, message);
    let tokens = lex(text).map_err(|(pos, m)| err(pos, m))?;
    let mut parser = Parser { tokens: &tokens, next: 0, end: end_pos(text) };
    let mut nodes: HashSet<(u32, u32)> = HashSet::new();
    // Objects that must stand on a node, checked once all nodes are known (facts come in any
    // order): (kind, position of the `at` value, x, y).
    let mut placed: Vec<(Placed, Pos, u32, u32)> = Vec::new();
    while let Some(fact) = parser.statement().map_err(|(pos, m)| err(pos, m))? {
        let Some((object_type, value)) = at_fact(&fact).map_err(|(pos, m)| err(pos, m))? else {
            continue;
        };
        let placed_kind = match object_type {
            "node" | "highway" => None,
            "shelf" => Some(Placed::Shelf),
            "pickingStation" => Some(Placed::Station),
            "robot" => Some(Placed::Robot),
            _ => continue,
        };
        let (x, y) = coordinates(value).map_err(|(pos, m)| err(pos, m))?;
        match placed_kind {
            None => {
                nodes.insert((x, y));
            }
            Some(kind) => placed.push((kind, value.pos, x, y)),
        }
    }
    let Some(width) = nodes.iter().map(|&(x, _)| x).max() else {
        return Err(err(
            parser.end,
            "expected at least one `init(object(node,ID),value(at,(X,Y))).` fact, found none"
                .to_owned(),
        ));
    };
    let height = nodes.iter().map(|&(_, y)| y).max().unwrap_or(1);
    let index = |x: u32, y: u32| (y - 1) as usize * width as usize + (x - 1) as usize;
    let mut cells = vec![CellKind::Blocked; width as usize * height as usize];
    for &(x, y) in &nodes {
        cells[index(x, y)] = CellKind::Free;
    }
    for &(kind, pos, x, y) in &placed {
        if !nodes.contains(&(x, y)) {
            return Err(err(pos, format!("{} at ({x},{y}) is not on a node", kind.name())));
        }
    }
    for &(kind, _, x, y) in &placed {
        let cell = &mut cells[index(x, y)];
        match kind {
            Placed::Station => *cell = CellKind::Drop,
            Placed::Shelf if *cell != CellKind::Drop => *cell = CellKind::Pickup,
            _ => {}
        }
    }
    // The both-or-neither rule of the module documentation.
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

/// Objects whose `at` must be a node.
#[derive(Debug, Clone, Copy)]
enum Placed {
    Shelf,
    Station,
    Robot,
}

impl Placed {
    fn name(self) -> &'static str {
        match self {
            Placed::Shelf => "shelf",
            Placed::Station => "pickingStation",
            Placed::Robot => "robot",
        }
    }
}

/// A 1-based source position.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Pos {
    line: usize,
    column: usize,
}

/// An error before it gets the source name: position and message.
type Failure = (Pos, String);

fn end_pos(text: &str) -> Pos {
    let (line, column) = text::end_position(text);
    Pos { line, column }
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    /// A constant (lowercase start) or a variable (uppercase start).
    Name(String),
    Int(String),
    Str(String),
    /// One punctuation character: `( ) , . # -` and anything else the grammar rejects.
    Punct(char),
}

impl Tok {
    fn describe(&self) -> String {
        match self {
            Tok::Name(s) | Tok::Int(s) => text::quote(s),
            Tok::Str(s) => format!("the string {}", text::quote(s)),
            Tok::Punct(c) => text::quote_char(*c),
        }
    }
}

/// Splits `text` into tokens with positions, dropping whitespace and comments.
fn lex(text: &str) -> Result<Vec<(Tok, Pos)>, Failure> {
    let mut out = Vec::new();
    let mut chars = text.chars().peekable();
    let (mut line, mut column) = (1usize, 1usize);
    // Advances over one character, keeping line and column.
    macro_rules! bump {
        () => {{
            let c = chars.next();
            if c == Some('\n') {
                line += 1;
                column = 1;
            } else if c.is_some() {
                column += 1;
            }
            c
        }};
    }
    while let Some(&c) = chars.peek() {
        let pos = Pos { line, column };
        if c.is_whitespace() {
            bump!();
        } else if c == '%' {
            bump!();
            if chars.peek() == Some(&'*') {
                bump!();
                let mut prev = ' ';
                loop {
                    match bump!() {
                        None => return Err((pos, "unterminated block comment `%*`".to_owned())),
                        Some('%') if prev == '*' => break,
                        Some(ch) => prev = ch,
                    }
                }
            } else {
                while chars.peek().is_some_and(|&ch| ch != '\n') {
                    bump!();
                }
            }
        } else if c.is_ascii_alphabetic() || c == '_' {
            let mut s = String::new();
            while let Some(&ch) =
                chars.peek().filter(|ch| ch.is_ascii_alphanumeric() || **ch == '_' || **ch == '\'')
            {
                s.push(ch);
                bump!();
            }
            out.push((Tok::Name(s), pos));
        } else if c.is_ascii_digit() {
            let mut s = String::new();
            while let Some(&ch) = chars.peek().filter(|ch| ch.is_ascii_digit()) {
                s.push(ch);
                bump!();
            }
            out.push((Tok::Int(s), pos));
        } else if c == '"' {
            bump!();
            let mut s = String::new();
            loop {
                match bump!() {
                    None | Some('\n') => {
                        return Err((
                            pos,
                            "unterminated string: expected a closing '\"'".to_owned(),
                        ));
                    }
                    Some('"') => break,
                    Some('\\') => match bump!() {
                        Some(e) if e != '\n' => s.push(e),
                        _ => {
                            return Err((
                                pos,
                                "unterminated string: expected a closing '\"'".to_owned(),
                            ));
                        }
                    },
                    Some(ch) => s.push(ch),
                }
            }
            out.push((Tok::Str(s), pos));
        } else {
            bump!();
            out.push((Tok::Punct(c), pos));
        }
    }
    Ok(out)
}

#[derive(Debug, Clone, PartialEq)]
enum Term {
    Int(i64),
    Const(String),
    Str(String),
    Func(String, Vec<Node>),
    Tuple(Vec<Node>),
}

/// A term with the position of its first token.
#[derive(Debug, Clone, PartialEq)]
struct Node {
    term: Term,
    pos: Pos,
}

impl Node {
    /// How the term is named in "found …" messages.
    fn describe(&self) -> String {
        match &self.term {
            Term::Int(i) => format!("the integer {i}"),
            Term::Const(s) => format!("the constant {}", text::quote(s)),
            Term::Str(s) => format!("the string {}", text::quote(s)),
            Term::Func(name, args) => format!("the term {}({} arguments)", name, args.len()),
            Term::Tuple(items) => format!("a tuple of {} elements", items.len()),
        }
    }

    /// The function term `name(..)` with `arity` arguments, if this is one.
    fn func(&self, name: &str, arity: usize) -> Option<&[Node]> {
        match &self.term {
            Term::Func(n, args) if n == name && args.len() == arity => Some(args),
            _ => None,
        }
    }

    fn constant(&self) -> Option<&str> {
        match &self.term {
            Term::Const(s) => Some(s),
            _ => None,
        }
    }
}

struct Parser<'a> {
    tokens: &'a [(Tok, Pos)],
    next: usize,
    end: Pos,
}

impl Parser<'_> {
    fn peek(&self) -> Option<&(Tok, Pos)> {
        self.tokens.get(self.next)
    }

    fn here(&self) -> Pos {
        self.peek().map_or(self.end, |t| t.1)
    }

    fn found(&self) -> String {
        self.peek().map_or_else(|| "end of input".to_owned(), |t| t.0.describe())
    }

    fn eat(&mut self, c: char) -> bool {
        if self.peek().is_some_and(|t| t.0 == Tok::Punct(c)) {
            self.next += 1;
            true
        } else {
            false
        }
    }

    /// The next fact, skipping directives; `None` at the end of input.
    fn statement(&mut self) -> Result<Option<Node>, Failure> {
        loop {
            let Some((tok, pos)) = self.peek().cloned() else { return Ok(None) };
            if tok == Tok::Punct('#') {
                // `#program base.`, `#const n=1.`, `#show init/2.`: no layout content.
                while !self.eat('.') {
                    if self.peek().is_none() {
                        return Err((pos, "expected '.' at the end of this directive".to_owned()));
                    }
                    self.next += 1;
                }
                continue;
            }
            let fact = self.term(0)?;
            if !self.eat('.') {
                let message = if self.peek().is_some_and(|t| t.0 == Tok::Punct(':')) {
                    "expected '.' after the fact, found ':' (rules are not supported in an \
                     instance file)"
                        .to_owned()
                } else {
                    format!("expected '.' after the fact, found {}", self.found())
                };
                return Err((self.here(), message));
            }
            return Ok(Some(fact));
        }
    }

    fn term(&mut self, depth: usize) -> Result<Node, Failure> {
        let pos = self.here();
        if depth > MAX_DEPTH {
            return Err((pos, format!("terms nested deeper than {MAX_DEPTH} levels")));
        }
        let Some((tok, _)) = self.peek().cloned() else {
            return Err((pos, "expected a term, found end of input".to_owned()));
        };
        let term = match tok {
            Tok::Int(s) => {
                self.next += 1;
                Term::Int(parse_int(&s, false).ok_or((pos, format!("integer {s} is too large")))?)
            }
            Tok::Punct('-') => {
                self.next += 1;
                match self.peek().cloned() {
                    Some((Tok::Int(s), _)) => {
                        self.next += 1;
                        let v = parse_int(&s, true)
                            .ok_or((pos, format!("integer -{s} is too large")))?;
                        Term::Int(v)
                    }
                    _ => {
                        return Err((
                            self.here(),
                            format!("expected an integer after '-', found {}", self.found()),
                        ));
                    }
                }
            }
            Tok::Str(s) => {
                self.next += 1;
                Term::Str(s)
            }
            Tok::Name(name) if name.starts_with(|c: char| c.is_ascii_uppercase() || c == '_') => {
                return Err((
                    pos,
                    format!(
                        "unexpected variable {}: an instance holds only ground facts",
                        text::quote(&name)
                    ),
                ));
            }
            Tok::Name(name) => {
                self.next += 1;
                if self.eat('(') {
                    Term::Func(name, self.arguments(depth)?)
                } else {
                    Term::Const(name)
                }
            }
            Tok::Punct('(') => {
                self.next += 1;
                let mut items = self.arguments(depth)?;
                // `(t)` is just `t` in parentheses; `(a,b)` is a tuple.
                if items.len() == 1 {
                    let mut only = items.remove(0);
                    only.pos = pos;
                    return Ok(only);
                }
                Term::Tuple(items)
            }
            other => {
                return Err((pos, format!("expected a term, found {}", other.describe())));
            }
        };
        Ok(Node { term, pos })
    }

    /// Comma-separated terms up to the closing parenthesis (already past the opening one).
    fn arguments(&mut self, depth: usize) -> Result<Vec<Node>, Failure> {
        let mut args = Vec::new();
        if self.eat(')') {
            return Ok(args);
        }
        loop {
            args.push(self.term(depth + 1)?);
            if self.eat(')') {
                return Ok(args);
            }
            if !self.eat(',') {
                return Err((self.here(), format!("expected ',' or ')', found {}", self.found())));
            }
        }
    }
}

fn parse_int(digits: &str, negative: bool) -> Option<i64> {
    let v: i64 = digits.parse().ok()?;
    Some(if negative { -v } else { v })
}

/// For `init(object(TYPE,ID),value(at,VALUE))` returns `(TYPE, VALUE)`; `None` for facts
/// that do not place an object; an error for a malformed `init` fact.
fn at_fact(fact: &Node) -> Result<Option<(&str, &Node)>, Failure> {
    let Term::Func(name, args) = &fact.term else { return Ok(None) };
    if name != "init" {
        return Ok(None);
    }
    let [object, value] = args.as_slice() else {
        return Err((
            fact.pos,
            format!(
                "expected `init(object(TYPE,ID),value(ATTRIBUTE,VALUE))`, found init with {} \
                 arguments",
                args.len()
            ),
        ));
    };
    let object_args = object.func("object", 2).ok_or_else(|| {
        (object.pos, format!("expected `object(TYPE,ID)`, found {}", object.describe()))
    })?;
    let object_type = object_args[0].constant().ok_or_else(|| {
        (
            object_args[0].pos,
            format!("expected an object type such as `node`, found {}", object_args[0].describe()),
        )
    })?;
    let value_args = value.func("value", 2).ok_or_else(|| {
        (value.pos, format!("expected `value(ATTRIBUTE,VALUE)`, found {}", value.describe()))
    })?;
    Ok((value_args[0].constant() == Some("at")).then(|| (object_type, &value_args[1])))
}

/// The 1-based `(X,Y)` of an `at` value.
fn coordinates(value: &Node) -> Result<(u32, u32), Failure> {
    let Term::Tuple(items) = &value.term else {
        return Err((
            value.pos,
            format!(
                "expected a coordinate pair (X,Y) as the `at` value, found {}",
                value.describe()
            ),
        ));
    };
    let [x, y] = items.as_slice() else {
        return Err((
            value.pos,
            format!("expected a coordinate pair (X,Y), found a tuple of {} elements", items.len()),
        ));
    };
    let coordinate = |node: &Node, axis: &str| -> Result<u32, Failure> {
        match node.term {
            Term::Int(v) if v < 1 => Err((
                node.pos,
                format!("coordinate {axis} = {v} is below 1 (asprilo coordinates are 1-based)"),
            )),
            Term::Int(v) if v > i64::from(MAX_SIDE) => {
                Err((node.pos, format!("coordinate {axis} = {v} is above {MAX_SIDE}")))
            }
            Term::Int(v) => Ok(v as u32),
            _ => Err((
                node.pos,
                format!("expected an integer {axis} coordinate, found {}", node.describe()),
            )),
        }
    };
    Ok((coordinate(x, "X")?, coordinate(y, "Y")?))
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;
    use crate::Cell;
    use crate::text::testing::{INTERESTING_BYTES, assert_parse_error, mutate};

    const INSTANCE: &str = include_str!("../tests/data/x11_y6_n66_r3_s12_ps2_pr5_u50_o3_N001.lp");

    fn node(x: i64, y: i64) -> String {
        format!("init(object(node,1),value(at,({x},{y}))).\n")
    }

    #[test]
    fn parses_the_asprilo_instance() {
        let l = parse_lp(INSTANCE, "x11.lp").unwrap();
        assert_eq!((l.width(), l.height()), (11, 6));
        assert_eq!(l.cells_of(CellKind::Pickup).len(), 12, "one pickup per shelf");
        assert_eq!(l.cells_of(CellKind::Drop), vec![Cell::new(3, 0), Cell::new(7, 0)]);
        assert_eq!(l.kind(Cell::new(2, 2)), Some(CellKind::Pickup), "shelf 1 at (3,3)");
        assert_eq!(l.cells_of(CellKind::Blocked).len(), 0, "all 66 cells are nodes");
    }

    #[test]
    fn good_small_inputs() {
        let check = |text: &str, ascii: &str| {
            let l = parse_lp(text, "t.lp").unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(l.to_ascii(), ascii, "{text:?}");
        };
        // Missing nodes are obstacles; the grid starts at (1,1).
        check(&[node(1, 1), node(3, 1), node(2, 2), node(3, 2), node(1, 2)].concat(), ".#.\n...\n");
        // Shelf → pickup, station → drop, station wins a shared cell; highways are nodes.
        let text = [
            "%* block\ncomment *% #program base. #const n = 2.\n",
            "init(object(highway,1),value(at,(1,1))).",
            &node(2, 1),
            &node(3, 1),
            "init(object(shelf,1),value(at,(1,1))). init(object(shelf,2),value(at,(3,1))).\n",
            "init ( object ( pickingStation , 1 ) , value ( at , ( 3 , 1 ) ) ) .\n",
            "init(object(robot,1),value(at,(2,1))).\n",
            "init(object(product,1),value(on,(9,-4))). init(object(order,1),value(line,(1,\"x\"))).\n",
            "init(object(zone,1),value(at,(99,99))). other(fact). plain.\n",
        ]
        .concat();
        check(&text, "P.D\n");
        // Shelves without stations: plain floor (both-or-neither rule).
        check(
            &[node(1, 1), node(2, 1), "init(object(shelf,1),value(at,(1,1))).".into()].concat(),
            "..\n",
        );
    }

    #[test]
    fn every_error_has_its_position() {
        let n = node(1, 1);
        let cases: Vec<(String, usize, usize, &str)> = vec![
            ("".into(), 1, 1, "expected at least one `init(object(node,ID),value(at,(X,Y))).`"),
            ("% only a comment\n".into(), 2, 1, "found none"),
            (
                "init(object(node,1),value(at,(a,2))).".into(),
                1,
                31,
                "expected an integer X coordinate, found the constant 'a'",
            ),
            (
                "init(object(node,1),value(at,(2,\"b\"))).".into(),
                1,
                33,
                "integer Y coordinate, found the string 'b'",
            ),
            ("init(object(node,1),value(at,(0,2))).".into(), 1, 31, "coordinate X = 0 is below 1"),
            (
                "init(object(node,1),value(at,(2, -3))).".into(),
                1,
                34,
                "coordinate Y = -3 is below 1",
            ),
            (
                "init(object(node,1),value(at,(5000,1))).".into(),
                1,
                31,
                "coordinate X = 5000 is above 4096",
            ),
            (
                "init(object(node,1),value(at,(1,2,3))).".into(),
                1,
                30,
                "found a tuple of 3 elements",
            ),
            (
                "init(object(node,1),value(at,7)).".into(),
                1,
                30,
                "expected a coordinate pair (X,Y) as the `at` value, found the integer 7",
            ),
            ("init(object(node,1)).".into(), 1, 1, "found init with 1 arguments"),
            (
                "init(thing(node,1),value(at,(1,1))).".into(),
                1,
                6,
                "expected `object(TYPE,ID)`, found the term thing(2 arguments)",
            ),
            ("init(object(5,1),value(at,(1,1))).".into(), 1, 13, "expected an object type"),
            (
                "init(object(node,1),val(at,(1,1))).".into(),
                1,
                21,
                "expected `value(ATTRIBUTE,VALUE)`",
            ),
            (
                format!("{n}init(object(node,1),value(at,(1,1)))"),
                2,
                37,
                "expected '.' after the fact, found end of input",
            ),
            (format!("{n}a :- b."), 2, 3, "rules are not supported"),
            (
                format!("{n}init(object(node,1) value)."),
                2,
                21,
                "expected ',' or ')', found 'value'",
            ),
            (format!("{n}init(object(node,X),value(at,(1,1)))."), 2, 18, "unexpected variable 'X'"),
            (format!("{n}f(-a)."), 2, 4, "expected an integer after '-', found 'a'"),
            (
                format!("{n}f(99999999999999999999)."),
                2,
                3,
                "integer 99999999999999999999 is too large",
            ),
            (format!("{n}f(,)."), 2, 3, "expected a term, found ','"),
            (format!("{n}f(\"abc\n\")."), 2, 3, "unterminated string"),
            (format!("{n}%* never closed\n"), 2, 1, "unterminated block comment"),
            (format!("{n}  #program base\n"), 2, 3, "expected '.' at the end of this directive"),
            (format!("{n}{}.", "f(".repeat(100)), 2, 131, "nested deeper than 64"),
            (
                format!("{n}init(object(shelf,1),value(at,(2,1)))."),
                2,
                31,
                "shelf at (2,1) is not on a node",
            ),
            (
                format!("{n}\ninit(object(robot,4),value(at,(1,3)))."),
                3,
                31,
                "robot at (1,3) is not on a node",
            ),
        ];
        for (text, line, column, needle) in cases {
            assert_parse_error(parse_lp(&text, "t.lp"), line, column, needle);
        }
    }

    #[test]
    fn cut_off_shelf_is_a_layout_error() {
        let text = [
            node(1, 1),
            node(2, 1),
            node(4, 1),
            "init(object(pickingStation,1),value(at,(1,1))).".into(),
            "init(object(shelf,1),value(at,(4,1))).".into(),
        ]
        .concat();
        assert_eq!(
            parse_lp(&text, "t").unwrap_err(),
            LayoutError::Unreachable { kind: "pickup", x: 3, y: 0 }
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        #[test]
        fn never_panics_on_arbitrary_text(s in "\\PC*") {
            let _ = parse_lp(&s, "p.lp");
            let _ = parse_lp(&format!("init(object(node,1),value(at,({s}))."), "p.lp");
        }

        #[test]
        fn never_panics_on_mutated_real_file(
            edits in prop::collection::vec(
                (any::<usize>(), prop::sample::select(INTERESTING_BYTES), 0u8..3), 1..8),
        ) {
            let _ = parse_lp(&mutate(INSTANCE, &edits), "m.lp");
        }
    }
}
