//! The statistics of the tables: [`dcmrta_stats`]'s summaries, the one implementation the
//! tables and the A/B reports share.

pub use dcmrta_stats::{Summary, percentile};
