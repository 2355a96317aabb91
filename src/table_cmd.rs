//! `dcmrta table`: the paper's Tables I and II, their runs spread over worker threads.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use dcmrta_layout::Layout;
use dcmrta_sim::table::{Job, RowSpec, TableSpec, aggregate};
use dcmrta_sim::{Report, SimConfig};

use crate::args::{RunArgs, TableArgs};
use crate::error::CliError;
use crate::resolve::{self, Allocator, Navigation};
use crate::{output, parallel};

/// A row, resolved once and shared by every job on it (so is the distance-field cache).
pub struct Row {
    pub layout: Arc<Layout>,
    pub nav: Navigation,
}

impl Row {
    /// Resolves a layout and navigation by name.
    pub fn new(layout: &str, nav: &str) -> Result<Row, CliError> {
        let layout = Arc::new(resolve::layout(layout)?);
        let nav = resolve::navigation(nav, &layout)?;
        Ok(Row { layout, nav })
    }

    /// One run on this row.
    pub fn run(
        &self,
        allocator: &Allocator,
        robots: usize,
        seed: u64,
        run: &RunArgs,
    ) -> Result<Report, CliError> {
        let tasks = resolve::tasks(&self.layout, None, run.task_mode, run.tasks, seed)?;
        let config = SimConfig { robots, queue: run.queue, seed, noise: run.noise, starts: None };
        self.nav.run(&self.layout, allocator, &tasks, &config, None)
    }
}

/// The `--policies` name that stands for each row's own shipped policy, `dcmrta/<row label>`.
pub const PER_ROW_POLICY: &str = "dcmrta";

/// The picture format of `--plot FILE`, by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PlotFormat {
    Svg,
    Png,
}

fn plot_format(path: &Path) -> Result<PlotFormat, CliError> {
    match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("svg") => Ok(PlotFormat::Svg),
        Some("png") => Ok(PlotFormat::Png),
        _ => Err(CliError::Usage(format!(
            "--plot {}: unknown picture format, expected a file ending in .svg or .png",
            path.display()
        ))),
    }
}

pub fn run(a: &TableArgs) -> Result<(), CliError> {
    // A bad plot path fails before any work is done (and leaves no empty file behind).
    let plot = match &a.plot {
        Some(path) => {
            let format = plot_format(path)?;
            let file = std::fs::File::create(path).map_err(CliError::io(path))?;
            Some((path, format, file))
        }
        None => None,
    };
    let result = run_table(a, plot.as_ref().map(|(p, f, _)| (*p, *f)));
    if result.is_err()
        && let Some((path, _, file)) = plot
    {
        drop(file);
        let _ = std::fs::remove_file(path);
    }
    result
}

fn run_table(a: &TableArgs, plot: Option<(&PathBuf, PlotFormat)>) -> Result<(), CliError> {
    let seeds = resolve::seeds(&a.seeds)?;
    if a.robots.is_empty() || a.robots.contains(&0) {
        return Err(CliError::Usage("--robots needs positive counts".into()));
    }
    if a.policies.is_empty() {
        return Err(CliError::Usage("--policies needs at least one policy".into()));
    }
    let candidate = match &a.candidate {
        None => a.policies.len() - 1,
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
    let default_rows = if Navigation::is_motion(&a.nav) { "A,B,C,D,E" } else { "Direct,A,B,C,D,E" };
    let layouts: Vec<String> =
        a.layouts.clone().unwrap_or_else(|| default_rows.split(',').map(String::from).collect());
    spec.rows = layouts
        .iter()
        .map(|l| match l.as_str() {
            "Direct" => {
                RowSpec { label: "Direct".into(), layout: "direct".into(), nav: "direct".into() }
            }
            other => RowSpec { label: other.into(), layout: other.into(), nav: a.nav.clone() },
        })
        .collect();
    let rows: Vec<Row> =
        spec.rows.iter().map(|r| Row::new(&r.layout, &r.nav)).collect::<Result<_, _>>()?;
    // Policies per row: `dcmrta` is each row's own shipped policy (`dcmrta/<row label>`); any
    // other name is one policy shared by every row (loaded once).
    let shared: Vec<Option<Allocator>> = a
        .policies
        .iter()
        .map(|p| (p != PER_ROW_POLICY).then(|| resolve::allocator(p)).transpose())
        .collect::<Result<_, _>>()?;
    // Before any run: a rollout reference needs an event-driven metric.
    for row in &rows {
        shared.iter().flatten().try_for_each(|p| row.nav.check(p))?;
    }
    let policies: Vec<Vec<Allocator>> = spec
        .rows
        .iter()
        .map(|row| {
            shared
                .iter()
                .map(|p| match p {
                    Some(p) => Ok(p.clone()),
                    None => resolve::policy(&format!("dcmrta/{}", row.label))
                        .map(|p| Allocator::Policy(Arc::from(p))),
                })
                .collect::<Result<Vec<_>, _>>()
        })
        .collect::<Result<_, _>>()?;
    // Check the task streams up front so that a layout the generator cannot use fails before
    // any work is done.
    for row in &rows {
        resolve::tasks(&row.layout, None, a.run.task_mode, a.run.tasks, spec.seeds[0])?;
    }

    let jobs = spec.jobs();
    let threads = parallel::threads(a.jobs);
    let start = Instant::now();
    let reports = parallel::run(&jobs, threads, |job: &Job| {
        rows[job.row].run(&policies[job.row][job.policy], job.robots, job.seed, &a.run)
    })?;
    let wall = start.elapsed().as_secs_f64();
    let incomplete =
        reports.iter().filter(|r| r.motion.as_ref().is_some_and(|m| m.incomplete)).count();
    let results: Vec<(Job, f64)> = jobs.iter().zip(&reports).map(|(j, r)| (*j, r.ttd)).collect();
    let table = aggregate(&spec, &results).map_err(CliError::Usage)?;
    let mut text = if a.csv { table.to_csv() } else { table.to_markdown() };
    if incomplete > 0 && !a.csv {
        text += &format!(
            "\nWARNING: {incomplete} run(s) hit the simulated-time cap; their TTD covers only the tasks picked up.\n"
        );
    }
    output::print(&text)?;
    if let Some(path) = &a.csv_out {
        std::fs::write(path, table.to_csv()).map_err(CliError::io(path))?;
    }
    if let Some(path) = &a.runs_out {
        let mut out = String::new();
        for r in &reports {
            out.push_str(&serde_json::to_string(r).expect("reports serialise"));
            out.push('\n');
        }
        std::fs::write(path, out).map_err(CliError::io(path))?;
    }
    if let Some((path, format)) = plot {
        let bytes = match format {
            PlotFormat::Svg => dcmrta_viz::table_plot_svg(&table).map(String::into_bytes),
            PlotFormat::Png => dcmrta_viz::table_plot_png(&table),
        }
        .map_err(|e| CliError::Usage(format!("{}: {e}", path.display())))?;
        std::fs::write(path, bytes).map_err(CliError::io(path))?;
    }
    eprintln!("{} runs on {threads} threads in {wall:.2} s", jobs.len());
    Ok(())
}
