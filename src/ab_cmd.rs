//! `dcmrta ab`: an A/B experiment end to end on one machine. The simulator drives a running
//! `dcmrta serve` over its WebSocket with every request naming the experiment (the service
//! picks each decision's arm), reports every decision's outcome — its travel delay to the
//! pickup, which the simulator knows — over the same socket, then fetches the experiment's
//! report over HTTP and prints it.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::Arc;
use std::time::Duration;

use dcmrta_sim::{DecisionRecord, Observer, SimConfig};
use serde_json::{Value, json};

use crate::args::AbArgs;
use crate::error::CliError;
use crate::remote::RemotePolicy;
use crate::{output, resolve};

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

/// `host:port` and the path prefix of a `ws://` URL.
fn http_authority(ws_url: &str) -> Result<String, CliError> {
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
    Ok(authority.to_owned())
}

/// A minimal HTTP/1.1 GET (`Connection: close`), enough for the service's JSON answers.
fn http_get(authority: &str, path: &str) -> Result<(u16, String), String> {
    let mut stream =
        TcpStream::connect(authority).map_err(|e| format!("cannot connect to {authority}: {e}"))?;
    stream.set_read_timeout(Some(Duration::from_secs(30))).map_err(|e| e.to_string())?;
    write!(stream, "GET {path} HTTP/1.1\r\nHost: {authority}\r\nConnection: close\r\n\r\n")
        .map_err(|e| format!("cannot send to {authority}: {e}"))?;
    let mut raw = Vec::new();
    stream.read_to_end(&mut raw).map_err(|e| format!("cannot read from {authority}: {e}"))?;
    let raw = String::from_utf8_lossy(&raw);
    let (head, body) = raw.split_once("\r\n\r\n").ok_or("the service sent no HTTP header")?;
    let status = head
        .split(' ')
        .nth(1)
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| format!("unexpected status line {:?}", head.lines().next()))?;
    Ok((status, body.to_owned()))
}

pub fn run(a: &AbArgs) -> Result<(), CliError> {
    let authority = http_authority(&a.server)?;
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
    let path = format!("/v1/experiments/{}/report", a.experiment);
    let (status, body) = http_get(&authority, &path).map_err(CliError::Usage)?;
    let experiment_report: Value = serde_json::from_str(&body).map_err(|e| {
        CliError::Usage(format!("GET {path}: status {status}, not JSON ({e}): {body}"))
    })?;
    if status != 200 {
        let detail = experiment_report["detail"].as_str().unwrap_or(&body);
        return Err(CliError::Usage(format!("GET {path}: {status}: {detail}")));
    }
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
        let run: Vec<Value> = per_arm
            .iter()
            .map(|(arm, n, sum)| json!({"arm": arm, "decisions": n, "mean_ttd": sum / *n as f64}))
            .collect();
        let printed = json!({
            "run": {"layout": report.layout, "nav": report.nav, "robots": report.robots,
                    "tasks": report.tasks, "seed": report.seed, "decisions": report.decisions,
                    "outcomes_reported": created, "outcomes_repeated": repeated, "arms": run},
            "report": experiment_report,
        });
        return output::print(&format!("{printed}\n"));
    }
    let mut text = String::new();
    text += &format!(
        "run          layout {} · {} · {} robots · {} tasks · seed {}\n",
        report.layout, report.nav, report.robots, report.tasks, report.seed
    );
    for (arm, n, sum) in &per_arm {
        text += &format!("  this run   {arm}: {n} decisions, mean TTD {:.2} s\n", sum / *n as f64);
    }
    text += &format!("outcomes     {created} reported ({repeated} already known)\n");
    text += &format!(
        "\nexperiment   {} ({})\n",
        a.experiment,
        experiment_report["status"].as_str().unwrap_or("?")
    );
    text += "arm            weight  decisions  outcomes  mean TTD      sd  95% CI\n";
    for arm in experiment_report["arms"].as_array().into_iter().flatten() {
        let num = |k: &str| arm[k].as_f64().map_or("—".to_owned(), |v| format!("{v:.2}"));
        let ci = match arm["ci95"].as_array() {
            Some(ci) if ci.len() == 2 => format!(
                "[{:.2}, {:.2}]",
                ci[0].as_f64().unwrap_or(f64::NAN),
                ci[1].as_f64().unwrap_or(f64::NAN)
            ),
            _ => "—".to_owned(),
        };
        text += &format!(
            "{:<14} {:>6}  {:>9}  {:>8}  {:>8}  {:>6}  {ci}\n",
            arm["policy"].as_str().unwrap_or("?"),
            arm["weight"].to_string(),
            arm["decisions"].to_string(),
            arm["outcomes"].to_string(),
            num("mean_ttd"),
            num("sd_ttd"),
        );
    }
    for c in experiment_report["comparisons"].as_array().into_iter().flatten() {
        let f = |k: &str| c[k].as_f64().unwrap_or(f64::NAN);
        text += &format!(
            "{} − {}: {:+.2} s, 95% CI [{:+.2}, {:+.2}], Welch t = {:.2}, df = {:.1}, p = {:.4}\n",
            c["treatment"].as_str().unwrap_or("?"),
            c["control"].as_str().unwrap_or("?"),
            f("difference"),
            c["ci95"][0].as_f64().unwrap_or(f64::NAN),
            c["ci95"][1].as_f64().unwrap_or(f64::NAN),
            f("t"),
            f("df"),
            f("p_value"),
        );
    }
    text += &format!("verdict      {}\n", experiment_report["verdict"].as_str().unwrap_or(""));
    output::print(&text)
}
