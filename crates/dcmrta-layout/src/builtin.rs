//! Built-in layouts, compiled into the crate so that experiments need no files.
//!
//! | name | layout |
//! |------|--------|
//! | `A` | `rtaw_usc_64.cfg` |
//! | `B` | `rtaw_compact_64.cfg` |
//! | `C` | `rtaw_compact_2_64.cfg` |
//! | `D` | `rtaw_tight_64.cfg` |
//! | `E` | `rtaw_tight_2_64.cfg` |
//! | `open` | `rtaw_open_64.cfg` |
//! | `A-256` … `E-256`, `open-256` | the 64×64 layout expanded ×4 ([`Layout::expand`]) |
//! | `direct` | an obstacle-free 64×64 floor |
//! | `direct:WxH` | an obstacle-free `W × H` floor, e.g. `direct:300x300` |
//! | `gen:WxH` | [`generate()`](crate::generate()) with [`WarehouseParams::for_size`]`(W, H)`, e.g. `gen:256x256` |
//!
//! **Why this mapping.** The paper's Fig. 2 shows five layouts, A–E, ordered by compactness
//! (how much of the floor the racks take). The authors' repository holds six SBPL files whose
//! names say the same: `usc` (3536 free cells), `compact` (3296) and `compact_2` (3336),
//! `tight` and `tight_2` (3068 each), and `open` (3536). So A is the least compact (`usc`),
//! B and C are the two `compact` files and D and E the two `tight` files, each pair in the
//! files' own numbering. `open` is not one of the five figures, so it keeps its own name
//! rather than being squeezed into the letters.
//! The 256×256 variants are how the authors made larger layouts: every cell becomes a 4×4
//! block (cell size 0.125 m instead of 0.5 m). `direct` is the paper's "direct navigation"
//! setting: the same floor without obstacles. `direct` and `direct:WxH` use 0.5 m cells like
//! the SBPL layouts.
//!
//! A built-in layout is named as asked: `builtin("direct:300x300")` is named
//! `"direct:300x300"`.

use crate::{CellKind, Layout, LayoutError, WarehouseParams, check_size, generate, parse_cfg};

/// The fixed built-in names. The parametric forms `direct:WxH` and `gen:WxH` (with `W` and
/// `H` in `1..=4096`; `gen` needs at least about 8×8) are accepted by [`builtin`] too.
pub const BUILTIN_NAMES: &[&str] = &[
    "A", "B", "C", "D", "E", "open", "A-256", "B-256", "C-256", "D-256", "E-256", "open-256",
    "direct",
];

/// The SBPL source of each 64×64 built-in: (name, file name, text).
const SOURCES: [(&str, &str, &str); 6] = [
    ("A", "rtaw_usc_64.cfg", include_str!("../data/rtaw_usc_64.cfg")),
    ("B", "rtaw_compact_64.cfg", include_str!("../data/rtaw_compact_64.cfg")),
    ("C", "rtaw_compact_2_64.cfg", include_str!("../data/rtaw_compact_2_64.cfg")),
    ("D", "rtaw_tight_64.cfg", include_str!("../data/rtaw_tight_64.cfg")),
    ("E", "rtaw_tight_2_64.cfg", include_str!("../data/rtaw_tight_2_64.cfg")),
    ("open", "rtaw_open_64.cfg", include_str!("../data/rtaw_open_64.cfg")),
];

/// Side of a `direct` cell in metres, that of the SBPL layouts.
const DIRECT_CELL_SIZE_M: f64 = 0.5;

/// A built-in layout name, parsed but not built: checking a name (and its size) costs
/// nothing, whatever size it asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BuiltinSpec {
    /// One of [`BUILTIN_NAMES`] (`direct` included: a 64×64 floor).
    Fixed(&'static str),
    /// `direct:WxH`: an obstacle-free `W × H` floor.
    Direct {
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
    },
    /// `gen:WxH`: a generated warehouse.
    Generated {
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
    },
}

impl BuiltinSpec {
    /// Parses `name`, checking the syntax and, for `direct:WxH` and `gen:WxH`, that both
    /// sides are in `1..=MAX_SIDE` ([`check_size`]; whether a generated warehouse fits is only known when it
    /// is built).
    ///
    /// # Errors
    ///
    /// [`LayoutError::UnknownBuiltin`] for an unknown name or a malformed `WxH`;
    /// [`LayoutError::Dimensions`] for a size outside `1..=MAX_SIDE`.
    pub fn parse(name: &str) -> Result<BuiltinSpec, LayoutError> {
        if let Some(fixed) = BUILTIN_NAMES.iter().find(|n| **n == name) {
            return Ok(BuiltinSpec::Fixed(fixed));
        }
        let sized = |size: &str, form: &str| -> Result<(u32, u32), LayoutError> {
            let (w, h) = parse_size(name, size, form)?;
            check_size(w, h)?;
            Ok((w, h))
        };
        if let Some(size) = name.strip_prefix("direct:") {
            let (width, height) = sized(size, "direct")?;
            return Ok(BuiltinSpec::Direct { width, height });
        }
        if let Some(size) = name.strip_prefix("gen:") {
            let (width, height) = sized(size, "gen")?;
            return Ok(BuiltinSpec::Generated { width, height });
        }
        Err(LayoutError::UnknownBuiltin { name: name.to_owned(), hint: accepted_names() })
    }

    /// Whether `name` has the form of a parametric built-in, `direct:…` or `gen:…` (well
    /// formed or not), so that it is parsed as one and never looked up elsewhere.
    pub fn is_parametric(name: &str) -> bool {
        name.starts_with("direct:") || name.starts_with("gen:")
    }

    /// Whether `name` belongs to the built-ins: one of [`BUILTIN_NAMES`] or a parametric
    /// form ([`is_parametric`](Self::is_parametric)), whatever its size. No other layout (a
    /// registered one, say) may take such a name.
    pub fn reserves(name: &str) -> bool {
        BUILTIN_NAMES.contains(&name) || BuiltinSpec::is_parametric(name)
    }

    /// Width and height in cells, known without building.
    pub fn size(&self) -> (u32, u32) {
        match *self {
            BuiltinSpec::Fixed(name) if name.ends_with("-256") => (256, 256),
            BuiltinSpec::Fixed(_) => (64, 64),
            BuiltinSpec::Direct { width, height } | BuiltinSpec::Generated { width, height } => {
                (width, height)
            }
        }
    }

    /// Builds the layout, named `name` (callers pass the name as asked, or
    /// [`BuiltinSpec`]'s canonical `Display`).
    ///
    /// # Errors
    ///
    /// [`LayoutError::Dimensions`] for a generated warehouse that does not fit.
    pub fn build(&self, name: &str) -> Result<Layout, LayoutError> {
        match *self {
            BuiltinSpec::Fixed("direct") => direct(name, 64, 64),
            BuiltinSpec::Fixed(fixed) => {
                let base = fixed.strip_suffix("-256").unwrap_or(fixed);
                let Some(&(_, file, text)) = SOURCES.iter().find(|s| s.0 == base) else {
                    return Err(LayoutError::UnknownBuiltin {
                        name: name.to_owned(),
                        hint: accepted_names(),
                    });
                };
                let layout = parse_cfg(text, file)?;
                if fixed.ends_with("-256") {
                    layout.expand(4, name)
                } else {
                    Ok(layout.with_name(name))
                }
            }
            BuiltinSpec::Direct { width, height } => direct(name, width, height),
            BuiltinSpec::Generated { width, height } => {
                Ok(generate(&WarehouseParams::for_size(width, height))?.with_name(name))
            }
        }
    }
}

/// The canonical name: `gen:04096X4096` and `gen:4096x4096` are both `gen:4096x4096`.
impl std::fmt::Display for BuiltinSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BuiltinSpec::Fixed(name) => f.write_str(name),
            BuiltinSpec::Direct { width, height } => write!(f, "direct:{width}x{height}"),
            BuiltinSpec::Generated { width, height } => write!(f, "gen:{width}x{height}"),
        }
    }
}

impl std::str::FromStr for BuiltinSpec {
    type Err = LayoutError;

    fn from_str(name: &str) -> Result<Self, Self::Err> {
        BuiltinSpec::parse(name)
    }
}

/// The built-in layout `name` (see the [module documentation](self)), named as asked.
///
/// # Errors
///
/// [`LayoutError::UnknownBuiltin`] for an unknown name or a malformed `WxH` (the hint says
/// what is accepted); [`LayoutError::Dimensions`] for a size outside `1..=4096` or a
/// generated warehouse that does not fit.
pub fn builtin(name: &str) -> Result<Layout, LayoutError> {
    BuiltinSpec::parse(name)?.build(name)
}

/// An obstacle-free floor; the size is checked before anything is allocated.
fn direct(name: &str, width: u32, height: u32) -> Result<Layout, LayoutError> {
    check_size(width, height)?;
    let cells = vec![CellKind::Free; width as usize * height as usize];
    Ok(Layout::new(name, width, height, cells)?.with_cell_size(DIRECT_CELL_SIZE_M))
}

/// The accepted names, for the hint of [`LayoutError::UnknownBuiltin`].
fn accepted_names() -> String {
    format!(
        "expected one of {}, direct:WxH or gen:WxH (e.g. direct:300x300)",
        BUILTIN_NAMES.join(", ")
    )
}

/// Parses the `WxH` of a parametric name (syntax only; [`BuiltinSpec::parse`] checks the
/// range).
fn parse_size(name: &str, size: &str, form: &str) -> Result<(u32, u32), LayoutError> {
    let bad = |what: String| LayoutError::UnknownBuiltin {
        name: name.to_owned(),
        hint: format!(
            "{what}; expected {form}:WxH with positive integers W and H, e.g. {form}:300x300"
        ),
    };
    let Some((w, h)) = size.split_once(['x', 'X']) else {
        return Err(bad(format!("the size {size:?} has no 'x' between width and height")));
    };
    let number = |text: &str, what: &str| {
        // `u32::from_str` accepts a leading '+'; a size is plain digits.
        if text.is_empty() || !text.bytes().all(|b| b.is_ascii_digit()) {
            return Err(bad(format!("the {what} {text:?} is not a positive integer")));
        }
        text.parse::<u32>().map_err(|_| bad(format!("the {what} {text} is too large")))
    };
    Ok((number(w, "width")?, number(h, "height")?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_fixed_name_loads() {
        for &name in BUILTIN_NAMES {
            let l = builtin(name).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(l.name(), name);
            let side = if name.ends_with("-256") { 256 } else { 64 };
            assert_eq!((l.width(), l.height()), (side, side), "{name}");
            assert!(!l.pickup_region().is_empty() && !l.drop_region().is_empty(), "{name}");
        }
    }

    #[test]
    fn mapping_and_expansion() {
        let free = |name: &str| {
            builtin(name).unwrap().kinds().iter().filter(|k| **k == CellKind::Free).count()
        };
        let counts: Vec<usize> =
            ["A", "B", "C", "D", "E", "open"].iter().map(|n| free(n)).collect();
        assert_eq!(counts, vec![3536, 3296, 3336, 3068, 3068, 3536]);
        for base in ["A", "B", "C", "D", "E", "open"] {
            let small = builtin(base).unwrap();
            let big = builtin(&format!("{base}-256")).unwrap();
            let blocked = |l: &Layout| l.cells_of(CellKind::Blocked).len();
            assert_eq!(blocked(&big), 16 * blocked(&small), "{base}");
            assert_eq!(big.cell_size_m(), 0.125);
            assert_eq!(big, small.expand(4, format!("{base}-256")).unwrap());
        }
    }

    #[test]
    fn parametric_names() {
        let d = builtin("direct:300x200").unwrap();
        assert_eq!((d.name(), d.width(), d.height()), ("direct:300x200", 300, 200));
        assert!(d.kinds().iter().all(|k| *k == CellKind::Free));
        assert_eq!(d.cell_size_m(), 0.5);
        assert_eq!(builtin("direct").unwrap().len(), 64 * 64);
        let square = builtin("direct:300x300").unwrap();
        assert_eq!((square.width(), square.height()), (300, 300));
        let g = builtin("gen:256x256").unwrap();
        assert_eq!((g.name(), g.width(), g.height()), ("gen:256x256", 256, 256));
        assert!(!g.cells_of(CellKind::Pickup).is_empty());
        assert_eq!(builtin("gen:40X20").unwrap().width(), 40);
    }

    #[test]
    fn bad_names() {
        let cases = [
            ("", "expected one of A, B, C, D, E, open, A-256"),
            ("a", "direct:WxH or gen:WxH"),
            ("F-256", "expected one of"),
            ("direct:", "the size \"\" has no 'x'"),
            ("direct:300", "the size \"300\" has no 'x'"),
            ("direct:x3", "the width \"\" is not a positive integer"),
            ("direct:30xq", "the height \"q\" is not a positive integer; expected direct:WxH"),
            ("gen:+3x3", "the width \"+3\""),
            ("gen:3x99999999999", "the height 99999999999 is too large; expected gen:WxH"),
        ];
        for (name, needle) in cases {
            match builtin(name) {
                Err(LayoutError::UnknownBuiltin { name: n, hint }) => {
                    assert_eq!(n, name);
                    assert!(hint.contains(needle), "{name:?}: {hint:?} lacks {needle:?}");
                }
                other => panic!("{name:?}: expected UnknownBuiltin, got {other:?}"),
            }
        }
        for (name, needle) in [
            ("direct:0x5", "0×5 is outside"),
            ("direct:5000x5", "outside"),
            ("gen:4x4", "does not fit"),
            ("direct:100000x100000", "outside"),
            ("direct:4294967295x4294967295", "outside"),
            ("gen:40000x40000", "outside"),
        ] {
            match builtin(name) {
                Err(LayoutError::Dimensions(m)) => assert!(m.contains(needle), "{name}: {m}"),
                other => panic!("{name:?}: expected Dimensions, got {other:?}"),
            }
        }
    }

    /// Parsing checks the size without building anything, and names one layout one way.
    #[test]
    fn specs_are_checked_without_building_and_canonical() {
        let g = BuiltinSpec::parse("gen:04096X4096").unwrap();
        assert_eq!(g, BuiltinSpec::Generated { width: 4096, height: 4096 });
        assert_eq!(g.to_string(), "gen:4096x4096");
        assert_eq!(g.size(), (4096, 4096));
        assert_eq!("gen:4096x4096".parse::<BuiltinSpec>().unwrap(), g);
        assert_eq!(BuiltinSpec::parse("direct:3X7").unwrap().to_string(), "direct:3x7");
        assert_eq!(BuiltinSpec::parse("C-256").unwrap().size(), (256, 256));
        assert_eq!(BuiltinSpec::parse("direct").unwrap().size(), (64, 64));
        for name in ["direct:0x1", "direct:4097x1", "gen:1x4294967295"] {
            assert!(matches!(BuiltinSpec::parse(name), Err(LayoutError::Dimensions(_))), "{name}");
        }
        for &name in BUILTIN_NAMES {
            let spec = BuiltinSpec::parse(name).unwrap();
            let l = spec.build(name).unwrap();
            assert_eq!((l.width(), l.height()), spec.size(), "{name}");
        }
    }
}
