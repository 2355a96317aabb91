//! Execution-time models: how much longer than planned a task takes.
//!
//! A task's *plan* is its travel to the pickup by the navigation metric plus its nominal length
//! (`k + l` seconds); a [`NoiseModel`] draws the delay on top of that plan from the run's noise
//! stream ([`crate::rng::Stream::Noise`]), so the same seed gives the same run. The delay is
//! what happens, never what policies are told: they see the planned remaining time (see
//! [`crate::sim`]).
//!
//! Models are named on the command line and parsed once ([`NoiseModel::from_str`]):
//!
//! - `none`: no delay (the default);
//! - `paper`: N(0.25, 0.25) s per task, clipped at 0, as the authors' code adds;
//! - `exp:F`: an exponential delay of mean `F · (k + l)`, `0 < F ≤` [`MAX_EXP_FACTOR`]
//!   (`exp:0.3`: tasks take 30% longer than planned on average, a long tail of slow ones).

use std::fmt;
use std::str::FromStr;

use serde::{Serialize, Serializer};
use thiserror::Error;

use crate::rng::standard_normal;

/// The largest factor `F` of `exp:F`: a mean delay of ten times the plan is far beyond any
/// warehouse the model stands for, and keeps every time finite.
pub const MAX_EXP_FACTOR: f64 = 10.0;

/// How a task's execution time departs from its plan.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum NoiseModel {
    /// Tasks take exactly their planned time.
    #[default]
    None,
    /// The authors' N(0.25, 0.25) s per task, clipped at 0.
    Paper,
    /// A delay ~ Exponential with mean `factor · (k + l)`.
    Exponential {
        /// The mean delay as a fraction of the planned time; finite, in `(0, MAX_EXP_FACTOR]`.
        factor: f64,
    },
}

/// Why a noise model name was not understood.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum NoiseError {
    /// Not one of the model names.
    #[error("unknown noise model {0:?}: expected none, paper or exp:F (e.g. exp:0.3)")]
    Unknown(String),
    /// `exp:` without a number after the colon.
    #[error("noise model {0:?}: exp:F needs a factor F after the colon, e.g. exp:0.3")]
    MissingFactor(String),
    /// `exp:F` with an F that is not a number.
    #[error("noise model {0:?}: the factor {1:?} is not a number")]
    NotANumber(String, String),
    /// `exp:F` with an F outside `(0, MAX_EXP_FACTOR]` or not finite.
    #[error("noise model {0:?}: the factor must be finite, above 0 and at most {MAX_EXP_FACTOR}")]
    OutOfRange(String),
}

impl FromStr for NoiseModel {
    type Err = NoiseError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "none" => Ok(NoiseModel::None),
            "paper" => Ok(NoiseModel::Paper),
            _ => {
                let Some(f) = s.strip_prefix("exp:") else {
                    return Err(NoiseError::Unknown(s.into()));
                };
                if f.is_empty() {
                    return Err(NoiseError::MissingFactor(s.into()));
                }
                let factor: f64 =
                    f.parse().map_err(|_| NoiseError::NotANumber(s.into(), f.into()))?;
                // `parse` accepts "nan" and "inf"; neither is a factor.
                if !(factor.is_finite() && factor > 0.0 && factor <= MAX_EXP_FACTOR) {
                    return Err(NoiseError::OutOfRange(s.into()));
                }
                Ok(NoiseModel::Exponential { factor })
            }
        }
    }
}

impl fmt::Display for NoiseModel {
    /// The name the model parses from: `none`, `paper` or `exp:F`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NoiseModel::None => f.write_str("none"),
            NoiseModel::Paper => f.write_str("paper"),
            NoiseModel::Exponential { factor } => write!(f, "exp:{factor}"),
        }
    }
}

impl Serialize for NoiseModel {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl NoiseModel {
    /// Whether tasks take longer than planned at all.
    pub fn is_none(&self) -> bool {
        matches!(self, NoiseModel::None)
    }

    /// The delay of a task planned to take `planned` seconds (`k + l`), drawn from `rng`.
    ///
    /// `none` draws nothing, so a run without noise leaves the stream untouched; the other
    /// models draw the same count of numbers for every task, so the stream's position depends
    /// only on how many tasks were handed out.
    pub fn delay(&self, planned: f64, rng: &mut impl rand::Rng) -> f64 {
        match *self {
            NoiseModel::None => 0.0,
            NoiseModel::Paper => (0.25 + 0.25 * standard_normal(rng)).max(0.0),
            NoiseModel::Exponential { factor } => {
                // Inverse-CDF sampling with `libm`, for the same reason as `standard_normal`;
                // `1 − u` is in (0, 1], so the logarithm is finite and the delay ≥ 0.
                let u = 1.0 - rng.random::<f64>();
                -factor * planned.max(0.0) * libm::log(u)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Stream, stream};

    fn check(input: &str, expected: Result<NoiseModel, &str>) {
        let got = input.parse::<NoiseModel>().map_err(|e| e.to_string());
        assert_eq!(got, expected.map_err(str::to_string), "{input:?}");
    }

    #[test]
    fn names_parse() {
        check("none", Ok(NoiseModel::None));
        check("paper", Ok(NoiseModel::Paper));
        check("exp:0.3", Ok(NoiseModel::Exponential { factor: 0.3 }));
        check("exp:10", Ok(NoiseModel::Exponential { factor: 10.0 }));
        check("exp:1e-3", Ok(NoiseModel::Exponential { factor: 0.001 }));
    }

    #[test]
    fn bad_names_are_precise_errors() {
        check(
            "foo",
            Err("unknown noise model \"foo\": expected none, paper or exp:F (e.g. exp:0.3)"),
        );
        check("", Err("unknown noise model \"\": expected none, paper or exp:F (e.g. exp:0.3)"));
        check(
            "Paper",
            Err("unknown noise model \"Paper\": expected none, paper or exp:F (e.g. exp:0.3)"),
        );
        check(
            "exp:",
            Err("noise model \"exp:\": exp:F needs a factor F after the colon, e.g. exp:0.3"),
        );
        check("exp:abc", Err("noise model \"exp:abc\": the factor \"abc\" is not a number"));
        let range = |s: &str| {
            format!("noise model {s:?}: the factor must be finite, above 0 and at most 10")
        };
        for bad in ["exp:-1", "exp:0", "exp:-0", "exp:nan", "exp:NaN", "exp:inf", "exp:10.5"] {
            check(bad, Err(&range(bad)));
        }
    }

    #[test]
    fn names_round_trip() {
        for name in ["none", "paper", "exp:0.3", "exp:2.5"] {
            let model: NoiseModel = name.parse().unwrap();
            assert_eq!(model.to_string(), name);
            assert_eq!(serde_json::to_string(&model).unwrap(), format!("\"{name}\""));
        }
    }

    /// `exp:0.3` on a 20 s plan has mean 6 s and standard deviation 6 s: over 20 000 draws the
    /// sample mean is within 6/√20000 ≈ 0.042 s of 6 s one time in three; 0.25 s is six
    /// standard errors. The share of draws above the mean is e⁻¹ ≈ 0.368 for an exponential.
    #[test]
    fn exponential_has_its_mean() {
        let model: NoiseModel = "exp:0.3".parse().unwrap();
        let mut rng = stream(7, Stream::Noise);
        let n = 20_000;
        let draws: Vec<f64> = (0..n).map(|_| model.delay(20.0, &mut rng)).collect();
        assert!(draws.iter().all(|d| d.is_finite() && *d >= 0.0));
        let mean = draws.iter().sum::<f64>() / n as f64;
        assert!((mean - 6.0).abs() < 0.25, "mean {mean}");
        let above = draws.iter().filter(|&&d| d > 6.0).count() as f64 / n as f64;
        assert!((above - (-1.0f64).exp()).abs() < 0.02, "share above the mean {above}");
        assert_eq!(model.delay(0.0, &mut rng), 0.0, "a task planned at 0 s takes 0 s");
    }

    /// `paper` is the authors' rule on the standard normal of the stream, and `none` leaves
    /// the stream where it was.
    #[test]
    fn paper_and_none_draws() {
        let mut a = stream(3, Stream::Noise);
        let mut b = stream(3, Stream::Noise);
        for _ in 0..100 {
            let d = NoiseModel::Paper.delay(17.0, &mut a);
            assert_eq!(d, (0.25 + 0.25 * standard_normal(&mut b)).max(0.0));
        }
        assert_eq!(NoiseModel::None.delay(17.0, &mut a), 0.0);
        assert_eq!(rand::Rng::random::<u64>(&mut a), rand::Rng::random::<u64>(&mut b));
    }
}
