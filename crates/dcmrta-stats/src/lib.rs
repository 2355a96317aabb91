//! The statistics of DC-MRTA, in one place for the paper's tables and the A/B reports.
//!
//! - [`t`]: Student's t distribution (CDF and quantiles, fractional degrees of freedom);
//! - [`summary`]: a table cell's [`Summary`] over seeds (mean, sd, 95% CI) and percentiles;
//! - [`welch`]: [`Sample`] moments and Welch's two-sample test;
//! - [`assign`]: the hash that assigns experiment units to arms;
//! - [`report`]: an A/B experiment's report from its per-arm statistics.
//!
//! Pure functions of their inputs: no I/O, no clock, no randomness.

pub mod assign;
pub mod report;
pub mod summary;
pub mod t;
pub mod welch;

pub use assign::{arm_index, unit_hash};
pub use summary::{Summary, percentile};
pub use t::{t_cdf, t_quantile};
pub use welch::{Sample, Welch, welch};
