//! `dcmrta sim`: one run, its report, and optionally its decision log.

use std::io::{BufWriter, Write};
use std::sync::Arc;
use std::time::Instant;

use dcmrta_sim::{DecisionRecord, Report, SimConfig, simulate};
use serde::Serialize;

use crate::args::SimArgs;
use crate::error::CliError;
use crate::{output, resolve};

/// The report as printed: the simulator's deterministic report plus the wall time.
#[derive(Serialize)]
struct Printed<'a> {
    #[serde(flatten)]
    report: &'a Report,
    wall_time_s: f64,
}

pub fn run(a: &SimArgs) -> Result<(), CliError> {
    let layout = Arc::new(resolve::layout(&a.layout)?);
    let nav = resolve::nav(&a.nav, &layout)?;
    let policy = resolve::policy(&a.policy)?;
    let tasks =
        resolve::tasks(&layout, a.task_file.as_deref(), a.run.task_mode, a.run.tasks, a.seed)?;
    let config = SimConfig {
        robots: a.robots,
        queue: a.run.queue,
        seed: a.seed,
        noise: a.run.noise,
        starts: None,
    };

    let mut log = match &a.decisions {
        Some(path) => {
            Some((BufWriter::new(std::fs::File::create(path).map_err(CliError::io(path))?), path))
        }
        None => None,
    };
    let mut log_error: Option<std::io::Error> = None;
    let mut write_decision = |d: &DecisionRecord| {
        if let (Some((w, _)), None) = (log.as_mut(), log_error.as_ref()) {
            let line = serde_json::to_string(d).expect("decision records serialise");
            if let Err(e) = writeln!(w, "{line}") {
                log_error = Some(e);
            }
        }
    };
    let start = Instant::now();
    let report = simulate(
        &layout,
        nav.as_ref(),
        policy.as_ref(),
        &tasks,
        &config,
        Some(&mut write_decision),
    )?;
    let wall_time_s = start.elapsed().as_secs_f64();
    if let Some((mut w, path)) = log {
        if let Some(e) = log_error {
            return Err(CliError::io(path)(e));
        }
        w.flush().map_err(CliError::io(path))?;
    }

    if a.json {
        let printed = Printed { report: &report, wall_time_s };
        output::print(&(serde_json::to_string(&printed).expect("reports serialise") + "\n"))
    } else {
        let r = &report;
        let mut text = String::new();
        text += &format!("layout       {}\n", r.layout);
        text += &format!("navigation   {}\n", r.nav);
        text += &format!("policy       {}\n", r.policy);
        text += &format!("robots       {}\n", r.robots);
        text += &format!("tasks        {} (queue {})\n", r.tasks, r.queue);
        text += &format!("seed         {}\n", r.seed);
        text += &format!("total TTD    {:.1} s (mean {:.2} s per task)\n", r.ttd, r.mean_ttd);
        text += &format!("makespan     {:.1} s\n", r.makespan);
        text += &format!("wait         mean {:.2} s, p95 {:.2} s\n", r.mean_wait, r.p95_wait);
        text += &format!("utilisation  {:.1} %\n", 100.0 * r.utilisation);
        text += &format!("decisions    {}\n", r.decisions);
        text += &format!("wall time    {:.3} s\n", wall_time_s);
        output::print(&text)
    }
}
