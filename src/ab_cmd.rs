//! `dcmrta ab`: an A/B experiment end to end on one machine. The simulator drives a running
//! `dcmrta serve` over its WebSocket with every request naming the experiment (the service
//! picks each decision's arm), reports every decision's outcome — its travel delay to the
//! pickup, which the simulator knows — over the same socket, then fetches the experiment's
//! report over HTTP and prints it.

use std::sync::Arc;

use dcmrta_api::{Problem, Report};
use dcmrta_sim::{DecisionRecord, Observer, SimConfig};
use serde::Serialize;

use crate::args::AbArgs;
use crate::error::CliError;
use crate::remote::RemotePolicy;
use crate::{http, output, resolve};

/// Outcome messages in flight at once (the service's default WebSocket window).
const OUTCOME_WINDOW: usize = 16;

/// Collects the travel delay and chosen task of every decision, in order.
#[derive(Default)]
struct Outcomes(Vec<(u64, f64)>);

impl Observer for Outcomes {
    fn decision(&mut self, d: &DecisionRecord) {
        self.0.push((d.chosen, d.ttd));
    }
}

/// The `http://` base of the service behind a `ws://` URL.
fn http_base(ws_url: &str) -> Result<String, CliError> {
    let rest = ws_url.strip_prefix("ws://").ok_or_else(|| {
        CliError::Usage(format!(
            "--server {ws_url}: dcmrta ab needs a ws:// URL (the report is fetched over plain \
             HTTP from the same host)"
        ))
    })?;
    let authority = rest.split('/').next().unwrap_or_default();
    if authority.is_empty() {
        return Err(CliError::Usage(format!("--server {ws_url}: no host")));
    }
    Ok(format!("http://{authority}"))
}

/// One arm's share of this run.
#[derive(Serialize)]
struct RunArm {
    arm: String,
    decisions: usize,
    mean_ttd: f64,
}

/// The run, as `--json` prints it.
#[derive(Serialize)]
struct RunSummary<'a> {
    layout: &'a str,
    nav: &'a str,
    robots: usize,
    tasks: usize,
    seed: u64,
    decisions: usize,
    outcomes_reported: usize,
    outcomes_repeated: usize,
    arms: Vec<RunArm>,
}

/// What `--json` prints: the run and the experiment's report.
#[derive(Serialize)]
struct Printed<'a> {
    run: RunSummary<'a>,
    report: &'a Report,
}

/// The experiment's report from the service.
fn fetch_report(base: &str, experiment: &str) -> Result<Report, CliError> {
    let path = format!("/v1/experiments/{experiment}/report");
    let (status, body) = http::get(&format!("{base}{path}")).map_err(CliError::Usage)?;
    if status != 200 {
        let detail = serde_json::from_str::<Problem>(&body).map_or(body, |p| p.detail);
        return Err(CliError::Usage(format!("GET {path}: {status}: {detail}")));
    }
    serde_json::from_str(&body)
        .map_err(|e| CliError::Usage(format!("GET {path}: not an experiment report ({e}): {body}")))
}

pub fn run(a: &AbArgs) -> Result<(), CliError> {
    let base = http_base(&a.server)?;
    let check_name = |c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.');
    if a.experiment.is_empty() || !a.experiment.chars().all(check_name) {
        return Err(CliError::Usage(format!("--experiment {:?} is not a name", a.experiment)));
    }
    let layout = Arc::new(resolve::layout(&a.layout)?);
    let nav = resolve::navigation(&a.nav, &layout)?;
    let policy = RemotePolicy::connect_experiment(
        &a.server,
        a.token.as_deref(),
        &a.experiment,
        a.fleet.as_deref(),
        &layout,
        &a.nav,
    )?;
    let tasks = resolve::tasks(&layout, None, a.run.task_mode, a.run.tasks, a.seed)?;
    let config = SimConfig {
        robots: a.robots,
        queue: a.run.queue,
        seed: a.seed,
        noise: a.run.noise,
        starts: None,
    };
    let mut observed = Outcomes::default();
    let report = nav.simulate(&layout, &policy, &tasks, &config, Some(&mut observed))?;
    let decisions = policy.decisions();
    if decisions.len() != observed.0.len() {
        return Err(CliError::Usage(format!(
            "{} decisions from the service but {} in the run",
            decisions.len(),
            observed.0.len()
        )));
    }
    let mut outcomes = Vec::with_capacity(decisions.len());
    for (d, (chosen, ttd)) in decisions.iter().zip(&observed.0) {
        if d.task_id != *chosen {
            return Err(CliError::Usage(format!(
                "decision {} chose task {} but the run took {chosen}",
                d.id, d.task_id
            )));
        }
        outcomes.push((d.id.clone(), *ttd));
    }
    let (created, repeated) = policy
        .report_outcomes(&outcomes, OUTCOME_WINDOW)
        .map_err(|e| CliError::Usage(format!("reporting outcomes to {}: {e}", a.server)))?;
    let experiment_report = fetch_report(&base, &a.experiment)?;
    let mut per_arm: Vec<(String, usize, f64)> = Vec::new();
    for (d, (_, ttd)) in decisions.iter().zip(&observed.0) {
        match per_arm.iter_mut().find(|(arm, ..)| *arm == d.arm) {
            Some((_, n, sum)) => {
                *n += 1;
                *sum += ttd;
            }
            None => per_arm.push((d.arm.clone(), 1, *ttd)),
        }
    }
    per_arm.sort_by(|x, y| x.0.cmp(&y.0));
    if a.json {
        let arms = per_arm
            .iter()
            .map(|(arm, n, sum)| RunArm {
                arm: arm.clone(),
                decisions: *n,
                mean_ttd: sum / *n as f64,
            })
            .collect();
        let printed = Printed {
            run: RunSummary {
                layout: &report.layout,
                nav: &report.nav,
                robots: report.robots,
                tasks: report.tasks,
                seed: report.seed,
                decisions: report.decisions,
                outcomes_reported: created,
                outcomes_repeated: repeated,
                arms,
            },
            report: &experiment_report,
        };
        let json = serde_json::to_string(&printed)
            .map_err(|e| CliError::Usage(format!("cannot write the report: {e}")))?;
        return output::print(&format!("{json}\n"));
    }
    print_text(a, &report, &per_arm, (created, repeated), &experiment_report)
}

/// The run and the report as text.
fn print_text(
    a: &AbArgs,
    report: &dcmrta_sim::Report,
    per_arm: &[(String, usize, f64)],
    (created, repeated): (usize, usize),
    experiment_report: &Report,
) -> Result<(), CliError> {
    let mut text = String::new();
    text += &format!(
        "run          layout {} · {} · {} robots · {} tasks · seed {}\n",
        report.layout, report.nav, report.robots, report.tasks, report.seed
    );
    for (arm, n, sum) in per_arm {
        text += &format!("  this run   {arm}: {n} decisions, mean TTD {:.2} s\n", sum / *n as f64);
    }
    text += &format!("outcomes     {created} reported ({repeated} already known)\n");
    let r = experiment_report;
    text += &format!("\nexperiment   {} ({}, unit {})\n", a.experiment, r.status, r.unit);
    text += &format!("design       {}\n", r.design);
    text += &format!(
        "arm            weight  decisions  outcomes  mean TTD  {:>9}  analysed  unit TTD  unit sd  tasks/h\n",
        format!("{}s", r.unit_of_analysis)
    );
    let num =
        |v: Option<f64>, digits: usize| v.map_or("—".to_owned(), |v| format!("{v:.digits$}"));
    for arm in &r.arms {
        text += &format!(
            "{:<14} {:>6}  {:>9}  {:>8}  {:>8}  {:>9}  {:>8}  {:>8}  {:>7}  {:>7}\n",
            arm.policy,
            arm.weight,
            arm.decisions,
            arm.outcomes,
            num(arm.mean_ttd, 2),
            arm.units,
            arm.analysed_units,
            num(arm.unit_mean_ttd, 2),
            num(arm.unit_sd_ttd, 2),
            num(arm.throughput_per_h, 1),
        );
    }
    for c in r.comparisons.iter().chain(&r.throughput) {
        text += &format!(
            "{} {} − {}: {:+.2} ({:+.1}%), {:.1}% CI [{:+.2}, {:+.2}], Welch t = {:.2}, df = {:.1}, {}\n",
            c.metric,
            c.treatment,
            c.control,
            c.difference,
            c.relative * 100.0,
            c.confidence * 100.0,
            c.ci[0],
            c.ci[1],
            c.t,
            c.df,
            if c.p_value < 1e-4 {
                "p < 0.0001".to_owned()
            } else {
                format!("p = {:.4}", c.p_value)
            },
        );
    }
    if let Some(w) = &r.warning {
        text += &format!("warning      {w}\n");
    }
    text += &format!("verdict      {}\n", experiment_report.verdict);
    output::print(&text)
}
