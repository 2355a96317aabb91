//! A/B experiments end to end: two replicas reporting one experiment from one database, and
//! `dcmrta ab` running the simulator under an experiment.

use std::collections::HashMap;
use std::process::Command;

use dcmrta_api::{Decision, Experiment, NewExperiment, Outcome, OutcomeBody, Report, Unit};
use serde_json::{Value, json};

use super::support::*;

/// Two replicas on one PostgreSQL database serve one experiment; outcomes are posted to the
/// other replica than the one that decided, at once (so the decision may still be in the
/// deciding replica's log buffer); both replicas report the same, complete numbers.
#[test]
fn postgres_replicas_report_one_experiment() {
    let Some(database) = TestDatabase::create() else { return };
    let a = Server::start(database.url(), &[]);
    let b = Server::start(database.url(), &[]);
    create_experiment(&a, "shared", Unit::Request, 5);
    let mut per_arm = HashMap::new();
    for i in 0..40u64 {
        let (decider, reporter) = if i % 2 == 0 { (&a, &b) } else { (&b, &a) };
        let r = decider.post("/v1/allocate", &experiment_request("shared", 1));
        assert_eq!(r.status, 200, "{r}");
        let d: Decision = r.json();
        let arm = d.arm.unwrap();
        let ttd = if arm == "mpdm" { 4.0 } else { 2.0 } + (i % 3) as f64;
        let path = format!("/v1/decisions/{}/outcome", d.decision_id);
        let r = reporter.post(&path, &OutcomeBody { ttd, completion_s: None });
        assert_eq!(r.status, 201, "{r}");
        assert_eq!(r.json::<Outcome>().arm.as_deref(), Some(arm.as_str()));
        *per_arm.entry(arm).or_insert(0u64) += 1;
    }
    let from_a: Report = a.get("/v1/experiments/shared/report").json();
    let from_b: Report = b.get("/v1/experiments/shared/report").json();
    assert_eq!(from_a, from_b, "every replica reports from the one database");
    for arm in &from_a.arms {
        let n = per_arm[&arm.policy];
        assert_eq!((arm.decisions, arm.outcomes), (n, n), "{from_a:?}");
    }
    assert!(from_a.verdict.starts_with("rbts has a lower (better) mean TTD"), "{from_a:?}");
    assert!(a.stop().success());
    assert!(b.stop().success());
}

/// `dcmrta ab` runs the simulator under an experiment, reports one outcome per decision and
/// prints the report; a second run adds to the same experiment.
#[test]
fn ab_runs_an_experiment_end_to_end() {
    let dir = temp_dir("ab");
    let server = Server::start(&sqlite_url(&dir), &[]);
    create_experiment(&server, "e2e", Unit::Robot, 30);
    let ws = server.ws_url();
    let ab = |extra: &[&str]| {
        let mut args = vec![
            "ab",
            "--server",
            ws.as_str(),
            "--experiment",
            "e2e",
            "--layout",
            "B",
            "--robots",
            "8",
            "--tasks",
            "120",
            "--seed",
            "2",
        ];
        args.extend_from_slice(extra);
        Command::new(env!("CARGO_BIN_EXE_dcmrta")).args(&args).output().unwrap()
    };
    let o = ab(&["--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // `dcmrta ab --json` is the CLI's own output: the run, and the service's report in it.
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (v["run"]["decisions"].clone(), v["run"]["outcomes_reported"].clone()),
        (json!(120), json!(120))
    );
    let report: Report = serde_json::from_value(v["report"].clone()).unwrap();
    let total: u64 = report.arms.iter().map(|a| a.outcomes).sum();
    assert_eq!(total, 120, "{v}");
    for arm in &report.arms {
        let run = v["run"]["arms"].as_array().unwrap().iter().find(|r| r["arm"] == arm.policy);
        let n = run.map_or(0, |r| r["decisions"].as_u64().unwrap());
        assert_eq!(arm.outcomes, n, "{v}");
        assert_eq!(arm.decisions, n, "{v}");
        if let Some(r) = run {
            let (a, b) = (arm.mean_ttd.unwrap(), r["mean_ttd"].as_f64().unwrap());
            assert!((a - b).abs() < 1e-9, "the report's mean is the run's: {a} vs {b}");
        }
    }
    let o = ab(&[]);
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(o.status.success(), "{text}");
    assert!(text.contains("outcomes     120 reported"), "{text}");
    assert!(text.contains("verdict      "), "{text}");
    let report: Report = server.get("/v1/experiments/e2e/report").json();
    let total: u64 = report.arms.iter().map(|a| a.outcomes).sum();
    assert_eq!(total, 240);
    let o = Command::new(env!("CARGO_BIN_EXE_dcmrta"))
        .args(["ab", "--server", &ws, "--experiment", "nope", "--tasks", "5"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no experiment named 'nope'"));
    assert!(server.stop().success());
}

/// `dcmrta ab` under a switchback experiment through the service decides and reports exactly
/// what the same experiment run in process does (`dcmrta_sim::experiment`, which
/// benches/ab_designs.rs runs hundreds of times): the same arm for every decision, the same
/// windows, the same report.
#[test]
fn ab_switchback_through_the_service_matches_the_run_in_process() {
    use std::sync::Arc;

    use dcmrta_alloc::{Mpdm, Policy, Rbts};
    use dcmrta_nav::{Connectivity, GridNav};
    use dcmrta_sim::{SimConfig, TaskMode, generate_tasks, simulate};

    let dir = temp_dir("ab-switchback");
    let server = Server::start(&sqlite_url(&dir), &[]);
    let create = NewExperiment {
        window_s: Some(900.0),
        burn_in_s: Some(120.0),
        planned_units: Some(2),
        ..two_arms("sb-e2e", Unit::Switchback)
    };
    let r = server.post_admin("/v1/experiments", &create);
    assert_eq!(r.status, 201, "{r}");
    let ws = server.ws_url();
    let args = ["ab", "--server", &ws, "--experiment", "sb-e2e", "--layout", "A", "--robots", "10"];
    let o = Command::new(env!("CARGO_BIN_EXE_dcmrta"))
        .args(args)
        .args(["--tasks", "700", "--seed", "3", "--json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    let served: Report = serde_json::from_value(v["report"].clone()).unwrap();
    let experiment: Experiment = server.get("/v1/experiments/sb-e2e").json();
    let layout = Arc::new(dcmrta_layout::builtin("A").unwrap());
    let nav = GridNav::new(Arc::clone(&layout), Connectivity::Four);
    let tasks = generate_tasks(&layout, TaskMode::Gaussian, 700, 3).unwrap();
    let config = SimConfig { robots: 10, seed: 3, ..SimConfig::default() };
    let arms: [&dyn Policy; 2] = [&Mpdm, &Rbts];
    let local = dcmrta_sim::experiment::run_experiment(&experiment, &arms, "", |p, obs| {
        simulate(&layout, &nav, p, &tasks, &config, Some(obs))
    })
    .unwrap();
    let r = &local.report;
    assert_eq!(served.unit_of_analysis, "window");
    assert!(served.horizon_reached, "{}", served.verdict);
    for (s, l) in served.arms.iter().zip(&r.arms) {
        assert_eq!(
            (s.decisions, s.outcomes, s.units),
            (l.decisions, l.outcomes, l.units),
            "{served:?}"
        );
        assert_eq!(s.analysed_units, 2);
        let close = |a: Option<f64>, b: Option<f64>| (a.unwrap() - b.unwrap()).abs() < 1e-9;
        assert!(close(s.unit_mean_ttd, l.unit_mean_ttd), "{s:?} vs {l:?}");
        assert!(close(s.throughput_per_h, l.throughput_per_h), "{s:?} vs {l:?}");
    }
    let (s, l) = (&served.comparisons[0], &r.comparisons[0]);
    assert!((s.p_value - l.p_value).abs() < 1e-9 && (s.df - l.df).abs() < 1e-9, "{s:?} vs {l:?}");
    assert_eq!(served.verdict, r.verdict);
    assert!(server.stop().success());
}
