//! The one rule for names the API stores or looks up: layouts, learned policies (and their
//! versions) and experiments.
//!
//! A name is 1 to 64 characters of ASCII letters, digits, `_`, `-` and `.`, and begins with a
//! letter or a digit. So `.`, `..`, hidden-file and option-like names (`.x`, `-x`) are refused
//! everywhere: a policy name is also a file stem in a policies directory, and every name
//! appears in URLs and logs.

use super::problem::{ApiError, ProblemKind};

/// Longest name.
pub const MAX_NAME_LEN: usize = 64;

/// The rule, as the error messages state it.
pub const RULE: &str =
    "1 to 64 letters, digits, '_', '-' and '.', beginning with a letter or a digit";

/// Whether `name` follows the rule.
pub fn is_valid(name: &str) -> bool {
    let bytes = name.as_bytes();
    !bytes.is_empty()
        && bytes.len() <= MAX_NAME_LEN
        && bytes[0].is_ascii_alphanumeric()
        && bytes.iter().all(|&b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.'))
}

/// Checks `name` as a `what` (`layout name`, `policy version`, ...): 422 of `kind`.
pub fn check(name: &str, what: &str, kind: ProblemKind) -> Result<(), ApiError> {
    if is_valid(name) {
        return Ok(());
    }
    let shown: String = name.chars().take(80).collect();
    Err(ApiError::unprocessable(kind, format!("{what} {shown:?} must be {RULE}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rule() {
        for ok in ["A", "a", "0", "gen-1", "v1.2_beta", &"x".repeat(64)] {
            assert!(is_valid(ok), "{ok:?}");
        }
        for bad in ["", ".", "..", ".x", "-x", "_x", "a/b", "a b", "é", &"x".repeat(65), "a\0"] {
            assert!(!is_valid(bad), "{bad:?}");
        }
        let e = check("..", "layout name", ProblemKind::InvalidLayoutName).unwrap_err();
        assert!(e.problem().detail.contains("beginning with a letter or a digit"));
    }
}
