//! Running independent jobs on worker threads with a progress bar.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use indicatif::{ProgressBar, ProgressStyle};

use crate::error::CliError;

/// Runs `work` on every job using `threads` workers and returns the results in job order, so
/// the outcome does not depend on scheduling. The first error stops handing out jobs and is
/// returned. A progress bar is drawn on a terminal (and nowhere else).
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
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<R, CliError>>>> =
        Mutex::new((0..jobs.len()).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..threads.clamp(1, jobs.len().max(1)) {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(job) = jobs.get(i) else { break };
                    let out = work(job);
                    let failed = out.is_err();
                    results.lock().unwrap_or_else(|p| p.into_inner())[i] = Some(out);
                    bar.inc(1);
                    if failed {
                        next.store(jobs.len(), Ordering::Relaxed);
                    }
                }
            });
        }
    });
    bar.finish_and_clear();
    let mut out = Vec::with_capacity(jobs.len());
    for r in results.into_inner().unwrap_or_else(|p| p.into_inner()) {
        match r {
            Some(Ok(v)) => out.push(v),
            Some(Err(e)) => return Err(e),
            // Jobs left undone after a failure; the failure itself comes first in job order
            // or later in the loop, and is returned there.
            None => {}
        }
    }
    if out.len() != jobs.len() {
        return Err(CliError::Usage("a run failed before all runs finished".into()));
    }
    Ok(out)
}

/// The worker count: `requested`, or every core.
pub fn threads(requested: Option<usize>) -> usize {
    requested.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1)
}
