//! Policy names, parsed once for the CLI, the service and the simulator's clients.

use std::fmt;
use std::str::FromStr;

use dcmrta_alloc::BASELINE_NAMES;

/// The prefix of a learned policy's name.
pub const LEARNED_PREFIX: &str = "dcmrta/";

/// What a policy name says.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PolicySpec {
    /// A baseline: one of [`BASELINE_NAMES`].
    Baseline(&'static str),
    /// A learned policy `dcmrta/NAME`, or one version of it `dcmrta/NAME@VERSION` (versions
    /// name uploads in the service).
    Learned {
        /// The name after the prefix: a plain file stem (no separators, not hidden).
        name: String,
        /// The version after `@`, if any.
        version: Option<String>,
    },
    /// An ONNX model file, `*.onnx` (the CLI loads it).
    File(String),
}

/// Why a name is no policy.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PolicySpecError {
    /// Neither a baseline, nor `dcmrta/…`, nor `*.onnx`.
    #[error("unknown policy '{0}', expected one of {baselines}, dcmrta/<name> or a .onnx file", baselines = BASELINE_NAMES.join(", "))]
    Unknown(String),
    /// `dcmrta/…` with an empty or non-plain name or version.
    #[error("bad policy '{0}': expected dcmrta/<name> or dcmrta/<name>@<version> with plain names")]
    BadName(String),
}

/// A plain name: not empty, no path separators, not hidden (`dcmrta/../x` must not reach
/// outside a policies directory).
fn is_plain(s: &str) -> bool {
    !s.is_empty() && !s.contains(['/', '\\', '@']) && !s.starts_with('.')
}

impl FromStr for PolicySpec {
    type Err = PolicySpecError;

    fn from_str(s: &str) -> Result<PolicySpec, PolicySpecError> {
        if let Some(&name) = BASELINE_NAMES.iter().find(|n| **n == s) {
            return Ok(PolicySpec::Baseline(name));
        }
        if let Some(rest) = s.strip_prefix(LEARNED_PREFIX) {
            let (name, version) = match rest.split_once('@') {
                Some((n, v)) => (n, Some(v)),
                None => (rest, None),
            };
            if !is_plain(name) || version.is_some_and(|v| !is_plain(v)) {
                return Err(PolicySpecError::BadName(s.to_owned()));
            }
            return Ok(PolicySpec::Learned {
                name: name.to_owned(),
                version: version.map(str::to_owned),
            });
        }
        if s.ends_with(".onnx") {
            return Ok(PolicySpec::File(s.to_owned()));
        }
        Err(PolicySpecError::Unknown(s.to_owned()))
    }
}

impl fmt::Display for PolicySpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PolicySpec::Baseline(name) => f.write_str(name),
            PolicySpec::Learned { name, version: None } => write!(f, "{LEARNED_PREFIX}{name}"),
            PolicySpec::Learned { name, version: Some(v) } => {
                write!(f, "{LEARNED_PREFIX}{name}@{v}")
            }
            PolicySpec::File(path) => f.write_str(path),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_and_print_back() {
        for name in ["mpdm", "random", "dcmrta/A", "dcmrta/A@2", "models/x.onnx"] {
            let spec: PolicySpec = name.parse().unwrap();
            assert_eq!(spec.to_string(), name);
        }
        assert_eq!("rbts".parse(), Ok(PolicySpec::Baseline("rbts")));
        assert_eq!(
            "dcmrta/B@v1".parse(),
            Ok(PolicySpec::Learned { name: "B".into(), version: Some("v1".into()) })
        );
        for bad in
            ["dcmrta/", "dcmrta/../x", "dcmrta/.h", "dcmrta/a\\b", "dcmrta/A@", "dcmrta/A@1@2"]
        {
            assert_eq!(
                bad.parse::<PolicySpec>(),
                Err(PolicySpecError::BadName(bad.into())),
                "{bad}"
            );
        }
        let e = "greedy".parse::<PolicySpec>().unwrap_err();
        assert!(e.to_string().starts_with("unknown policy 'greedy', expected one of random, mpdm"));
    }
}
