//! `dcmrta table`: the paper's Table I, its runs spread over worker threads.

use std::io::Write;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use dcmrta_alloc::Policy;
use dcmrta_layout::Layout;
use dcmrta_nav::DistanceOracle;
use dcmrta_sim::table::{Job, RowSpec, TableSpec, aggregate};
use dcmrta_sim::{Report, SimConfig, simulate};
use indicatif::{ProgressBar, ProgressStyle};

use crate::args::TableArgs;
use crate::error::CliError;
use crate::{output, resolve};

/// A row, resolved once and shared by every job on it (so is the distance-field cache).
struct Row {
    layout: Arc<Layout>,
    nav: Arc<dyn DistanceOracle>,
}

pub fn run(a: &TableArgs) -> Result<(), CliError> {
    let seeds = resolve::seeds(&a.seeds)?;
    if a.robots.is_empty() || a.robots.contains(&0) {
        return Err(CliError::Usage("--robots needs positive counts".into()));
    }
    let policies: Vec<Box<dyn Policy>> =
        a.policies.iter().map(|p| resolve::policy(p)).collect::<Result<_, _>>()?;
    let candidate = match &a.candidate {
        None => policies.len() - 1,
        Some(c) => a.policies.iter().position(|p| p == c).ok_or_else(|| {
            CliError::Usage(format!(
                "--candidate '{c}' is not one of --policies {}",
                a.policies.join(",")
            ))
        })?,
    };
    let mut spec = TableSpec::paper_table1(
        &a.nav,
        a.robots.clone(),
        a.policies.clone(),
        seeds,
        a.run.tasks,
        a.run.queue,
    );
    spec.candidate = candidate;
    spec.rows = a
        .layouts
        .iter()
        .map(|l| match l.as_str() {
            "Direct" => {
                RowSpec { label: "Direct".into(), layout: "direct".into(), nav: "direct".into() }
            }
            other => RowSpec { label: other.into(), layout: other.into(), nav: a.nav.clone() },
        })
        .collect();
    let rows: Vec<Row> = spec
        .rows
        .iter()
        .map(|r| {
            let layout = Arc::new(resolve::layout(&r.layout)?);
            let nav = resolve::nav(&r.nav, &layout)?;
            Ok(Row { layout, nav })
        })
        .collect::<Result<_, CliError>>()?;
    // Check the task streams up front so that a layout the generator cannot use fails before
    // any work is done.
    for row in &rows {
        resolve::tasks(&row.layout, None, a.run.task_mode, a.run.tasks, spec.seeds[0])?;
    }

    let jobs = spec.jobs();
    let threads = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let bar = ProgressBar::new(jobs.len() as u64).with_style(
        ProgressStyle::with_template(
            "{bar:40} {pos}/{len} runs  {elapsed_precise} elapsed, ETA {eta}  {msg}",
        )
        .expect("static template"),
    );
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<Report, CliError>>>> =
        Mutex::new((0..jobs.len()).map(|_| None).collect());
    let start = Instant::now();
    std::thread::scope(|s| {
        for _ in 0..threads.min(jobs.len()) {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(job) = jobs.get(i) else { break };
                    let out = run_job(&rows, &policies, a, job);
                    let failed = out.is_err();
                    results.lock().expect("no worker panics")[i] = Some(out);
                    bar.inc(1);
                    if failed {
                        // Stop handing out work; the first error is reported below.
                        next.store(jobs.len(), Ordering::Relaxed);
                    }
                }
            });
        }
    });
    bar.finish_and_clear();
    let wall = start.elapsed().as_secs_f64();

    let mut reports = Vec::with_capacity(jobs.len());
    for (job, r) in jobs.iter().zip(results.into_inner().expect("no worker panics")) {
        match r {
            Some(Ok(report)) => reports.push((*job, report)),
            Some(Err(e)) => return Err(e),
            None => {}
        }
    }
    if reports.len() != jobs.len() {
        return Err(CliError::Usage("a run failed before all runs finished".into()));
    }
    let table = aggregate(&spec, &reports.iter().map(|(j, r)| (*j, r.ttd)).collect::<Vec<_>>())
        .map_err(CliError::Usage)?;
    output::print(&if a.csv { table.to_csv() } else { table.to_markdown() })?;
    if let Some(path) = &a.csv_out {
        std::fs::write(path, table.to_csv()).map_err(CliError::io(path))?;
    }
    if let Some(path) = &a.runs_out {
        let mut out = String::new();
        for (_, r) in &reports {
            out.push_str(&serde_json::to_string(r).expect("reports serialise"));
            out.push('\n');
        }
        std::fs::write(path, out).map_err(CliError::io(path))?;
    }
    let _ = writeln!(std::io::stderr(), "{} runs on {threads} threads in {wall:.2} s", jobs.len());
    Ok(())
}

fn run_job(
    rows: &[Row],
    policies: &[Box<dyn Policy>],
    a: &TableArgs,
    job: &Job,
) -> Result<Report, CliError> {
    let row = &rows[job.row];
    let tasks = resolve::tasks(&row.layout, None, a.run.task_mode, a.run.tasks, job.seed)?;
    let config = SimConfig {
        robots: job.robots,
        queue: a.run.queue,
        seed: job.seed,
        noise: a.run.noise,
        starts: None,
    };
    Ok(simulate(
        &row.layout,
        row.nav.as_ref(),
        policies[job.policy].as_ref(),
        &tasks,
        &config,
        None,
    )?)
}
