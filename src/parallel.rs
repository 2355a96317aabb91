//! Running independent jobs on a rayon thread pool with a progress bar.

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

use crate::error::CliError;

/// Runs `work` on every job using a pool of `threads` workers and returns the results in job
/// order, so the outcome does not depend on scheduling. If jobs fail, one of their errors is
/// returned and jobs not yet started are skipped. A progress bar is drawn on a terminal (and
/// nowhere else).
pub fn run<J: Sync, R: Send>(
    jobs: &[J],
    threads: usize,
    work: impl Fn(&J) -> Result<R, CliError> + Sync,
) -> Result<Vec<R>, CliError> {
    let bar = ProgressBar::new(jobs.len() as u64).with_style(
        ProgressStyle::with_template(
            "{bar:40} {pos}/{len} runs  {elapsed_precise} elapsed, ETA {eta}",
        )
        .expect("static template"),
    );
    let pool = pool(threads.clamp(1, jobs.len().max(1)))?;
    let results = pool.install(|| {
        jobs.par_iter()
            .map(|job| {
                let out = work(job);
                bar.inc(1);
                out
            })
            .collect::<Result<Vec<R>, CliError>>()
    });
    bar.finish_and_clear();
    results
}

/// A rayon pool of `threads` worker threads (at least one).
pub fn pool(threads: usize) -> Result<rayon::ThreadPool, CliError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| CliError::Usage(format!("cannot start {threads} worker threads: {e}")))
}

/// The worker count: `requested`, or every core.
pub fn threads(requested: Option<usize>) -> usize {
    requested.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1)
}
