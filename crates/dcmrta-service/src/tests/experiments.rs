//! `/v1/experiments` and `POST /v1/decisions/{id}/outcome`: A/B experiments created and
//! stopped by the admin, requests routed to arms, outcomes recorded once, and the reports.

use std::collections::{HashMap, HashSet};
use std::time::Duration;

use axum::Router;
use axum::body::Body;
use axum::http::StatusCode;
use dcmrta_api::{
    AllocateBody, BatchDecision, Decision, Experiment, ExperimentList, NewExperiment, OutcomeBody,
    ProblemKind, Report, Unit,
};
use serde_json::json;

use super::support::*;
use crate::{Limits, app};

#[tokio::test]
async fn experiments_are_created_listed_and_stopped_by_the_admin_only() {
    let (app, _writer) = default_app().await;
    let body = two_arms("ab1", Unit::Robot);
    let wrong = "Bearer nope".to_owned();
    for (auth, detail) in [
        (None, "missing Authorization"),
        (Some("Basic abc"), "malformed Authorization"),
        (Some("Bearer"), "malformed Authorization"),
        (Some(wrong.as_str()), "wrong admin token"),
    ] {
        let r = call(&app, "POST", "/v1/experiments", auth, json_body(&body)).await;
        assert_problem(&r, 401, ProblemKind::Unauthorized, detail, &format!("create {auth:?}"));
        let r = call(&app, "POST", "/v1/experiments/ab1/stop", auth, Body::empty()).await;
        assert_problem(&r, 401, ProblemKind::Unauthorized, detail, &format!("stop {auth:?}"));
    }
    // Unauthorised callers learn nothing about the body either.
    let r = post(&app, "/v1/experiments", &json!({"bad": 1})).await;
    assert_eq!(r.status, StatusCode::UNAUTHORIZED);
    let r = post_admin(&app, "/v1/experiments", &body).await;
    assert_eq!(r.status, StatusCode::CREATED, "{r}");
    let created: Experiment = r.json();
    assert_eq!(created.status, "running");
    assert_eq!(created.min_outcomes, 30);
    assert_eq!(created.arms, body.arms);
    let r = post_admin(&app, "/v1/experiments", &body).await;
    let detail = "an experiment named 'ab1' exists already";
    assert_problem(&r, 409, ProblemKind::Conflict, detail, "again");
    // Invalid experiments; the JSON trees are the ones the types cannot write.
    let arms = tree(&body.arms);
    let cases = [
        (
            tree(NewExperiment { name: "x y".to_owned(), ..two_arms("x", Unit::Robot) }),
            ProblemKind::InvalidExperimentName,
        ),
        (
            json!({"name": "x", "unit": "robot", "allow_interference": true, "arms": [{"policy": "mpdm"}]}),
            ProblemKind::InvalidArms,
        ),
        (
            json!({"name": "x", "unit": "robot", "allow_interference": true, "arms": [{"policy": "mpdm"}, {"policy": "mpdm"}]}),
            ProblemKind::InvalidArms,
        ),
        (
            json!({"name": "x", "unit": "robot", "allow_interference": true, "arms": [{"policy": "mpdm"}, {"policy": "nope"}]}),
            ProblemKind::UnknownPolicy,
        ),
        (
            json!({"name": "x", "unit": "robot", "allow_interference": true, "arms": [{"policy": "mpdm", "weight": 0}, {"policy": "rbts"}]}),
            ProblemKind::InvalidArms,
        ),
        (
            json!({"name": "x", "unit": "robot", "allow_interference": true, "arms": arms, "starts_at_ms": 10, "stops_at_ms": 5}),
            ProblemKind::InvalidTime,
        ),
        (
            json!({"name": "x", "unit": "robot", "allow_interference": true, "arms": arms, "min_outcomes": 1}),
            ProblemKind::InvalidMinOutcomes,
        ),
    ];
    for (bad, kind) in cases {
        let r = post_admin(&app, "/v1/experiments", &bad).await;
        assert_problem(&r, 422, kind, "", &bad.to_string());
    }
    // Designs: each field fits its unit, and interfering units need the override.
    let designs = [
        (json!({"unit": "request"}), "the comparison is biased"),
        (json!({"unit": "robot", "allow_interference": false}), "allow_interference"),
        (json!({"unit": "robot", "allow_interference": true, "planned_units": 5}), "min_outcomes"),
        (json!({"unit": "fleet", "window_s": 60}), "window_s is for unit `switchback`"),
        (json!({"unit": "fleet", "allow_interference": true}), "no interference to allow"),
        (json!({"unit": "switchback"}), "needs window_s"),
        (json!({"unit": "switchback", "window_s": 0.5}), "window_s 0.5 is outside"),
        (json!({"unit": "switchback", "window_s": 1e9}), "is outside 1 ..= 604800"),
        (json!({"unit": "switchback", "window_s": 60, "burn_in_s": 60}), "burn_in_s 60 is outside"),
        (json!({"unit": "switchback", "window_s": 60, "burn_in_s": -1}), "burn_in_s -1 is outside"),
        (json!({"unit": "switchback", "window_s": 60, "planned_units": 1}), "planned_units 1"),
        (
            json!({"unit": "switchback", "window_s": 60, "arms": [{"policy": "mpdm", "weight": 40}, {"policy": "rbts", "weight": 40}]}),
            "add up to 80, more than 64",
        ),
    ];
    for (fields, detail) in designs {
        let mut bad = json!({"name": "x", "arms": arms});
        for (k, v) in fields.as_object().unwrap() {
            bad[k] = v.clone();
        }
        let r = post_admin(&app, "/v1/experiments", &bad).await;
        assert_problem(&r, 422, ProblemKind::InvalidDesign, detail, &bad.to_string());
    }
    let team = json!({"name": "x", "unit": "team", "arms": []});
    let r = post_admin(&app, "/v1/experiments", &team).await;
    assert_problem(&r, 422, ProblemKind::InvalidBody, "unknown variant `team`", "unit");
    let list: ExperimentList = get(&app, "/v1/experiments").await.json();
    assert_eq!(list.experiments.len(), 1, "{list:?}");
    let r = get(&app, "/v1/experiments/ab1").await;
    assert_eq!((r.status, r.json::<Experiment>().unit), (StatusCode::OK, Unit::Robot));
    let r = get(&app, "/v1/experiments/nope").await;
    assert_problem(&r, 404, ProblemKind::NotFound, "no experiment named 'nope'", "get unknown");
    let stop = |name: &str| {
        let app = app.clone();
        let uri = format!("/v1/experiments/{name}/stop");
        async move { call(&app, "POST", &uri, Some(&bearer()), Body::empty()).await }
    };
    let r = stop("nope").await;
    assert_problem(&r, 404, ProblemKind::NotFound, "no experiment named 'nope'", "stop unknown");
    let r = post(&app, "/v1/allocate", &experiment_body("ab1", 3)).await;
    assert_eq!(r.status, StatusCode::OK, "{r}");
    let r = stop("ab1").await;
    assert_eq!(r.status, StatusCode::OK);
    let stopped: Experiment = r.json();
    assert_eq!(stopped.status, "stopped");
    let again: Experiment = stop("ab1").await.json();
    assert_eq!(again.stopped_at_ms, stopped.stopped_at_ms, "stopping twice keeps the first time");
    let r = post(&app, "/v1/allocate", &experiment_body("ab1", 3)).await;
    let detail = "experiment 'ab1' is stopped";
    assert_problem(&r, 422, ProblemKind::ExperimentNotRunning, detail, "stopped");
    // A scheduled experiment does not take requests yet.
    let scheduled =
        NewExperiment { starts_at_ms: Some(i64::MAX / 2), ..two_arms("later", Unit::Robot) };
    let r = post_admin(&app, "/v1/experiments", &scheduled).await;
    assert_eq!(r.json::<Experiment>().status, "scheduled", "{r}");
    let r = post(&app, "/v1/allocate", &experiment_body("later", 3)).await;
    assert_problem(&r, 422, ProblemKind::ExperimentNotRunning, "is scheduled", "scheduled");
}

#[tokio::test]
async fn requests_are_routed_to_arms_by_a_sticky_hash() {
    let (state, writer) = state(Limits::default()).await;
    let db = state.registry.db().clone();
    let app = app(state);
    for (name, unit) in
        [("by-robot", Unit::Robot), ("by-fleet", Unit::Fleet), ("by-request", Unit::Request)]
    {
        let r = post_admin(&app, "/v1/experiments", &two_arms(name, unit)).await;
        assert_eq!(r.status, StatusCode::CREATED, "{r}");
    }
    let mut arms_seen = HashSet::new();
    for robot in 1..=10u64 {
        let arms = two_arms("by-robot", Unit::Robot).arms;
        let expected = ["mpdm", "rbts"][dcmrta_stats::arm_index(
            arms.iter().map(|a| a.weight),
            dcmrta_stats::unit_hash("by-robot", &robot.to_string()),
        )];
        for _ in 0..2 {
            let r = post(&app, "/v1/allocate", &experiment_body("by-robot", robot)).await;
            assert_eq!(r.status, StatusCode::OK, "{r}");
            let d: Decision = r.json();
            assert_eq!(d.experiment.as_deref(), Some("by-robot"));
            assert_eq!(d.arm.as_deref(), Some(expected), "robot {robot}");
            assert_eq!(d.policy, expected);
        }
        arms_seen.insert(expected);
    }
    assert_eq!(arms_seen.len(), 2, "ten robots reach both arms");
    // Fleet: the fleet id decides, whatever the robot.
    let r = post(&app, "/v1/allocate", &experiment_body("by-fleet", 1)).await;
    assert_problem(&r, 422, ProblemKind::MissingFleet, "needs a `fleet` id", "no fleet");
    let fleet_arm = |fleet: &str| {
        let app = app.clone();
        let fleet = fleet.to_owned();
        async move {
            let mut arms = HashSet::new();
            for robot in 1..=10 {
                let body = AllocateBody {
                    fleet: Some(fleet.clone()),
                    ..experiment_body("by-fleet", robot)
                };
                arms.insert(post(&app, "/v1/allocate", &body).await.json::<Decision>().arm);
            }
            arms
        }
    };
    assert_eq!(fleet_arm("warehouse-7").await.len(), 1);
    // Request: independent draws, both arms over 40 requests.
    let mut arms = HashSet::new();
    for _ in 0..40 {
        let r = post(&app, "/v1/allocate", &experiment_body("by-request", 1)).await;
        arms.insert(r.json::<Decision>().arm);
    }
    assert_eq!(arms.len(), 2);
    // Both, neither, unknown.
    let both = AllocateBody { policy: Some("mpdm".to_owned()), ..experiment_body("by-robot", 1) };
    assert_problem(
        &post(&app, "/v1/allocate", &both).await,
        422,
        ProblemKind::PolicyOrExperiment,
        "not both",
        "both",
    );
    let neither = AllocateBody { experiment: None, ..experiment_body("by-robot", 1) };
    assert_problem(
        &post(&app, "/v1/allocate", &neither).await,
        422,
        ProblemKind::PolicyOrExperiment,
        "missing field `policy`",
        "neither",
    );
    let r = post(&app, "/v1/allocate", &experiment_body("nope", 1)).await;
    let detail = "no experiment named 'nope'";
    assert_problem(&r, 422, ProblemKind::UnknownExperiment, detail, "unknown");
    // Batch: each free robot on its own arm.
    let batch = batch_of(experiment_body("by-robot", 1), vec![1, 2]);
    let r = post(&app, "/v1/allocate/batch", &batch).await;
    assert_eq!(r.status, StatusCode::OK, "{r}");
    let decisions = r.json::<BatchDecision>().decisions;
    assert!(decisions.iter().all(|d| d.experiment.as_deref() == Some("by-robot")));
    writer.shutdown().await;
    let rows = db.decisions(1000).await.unwrap();
    assert!(
        rows.iter().all(|r| r.experiment.is_some() && r.arm.as_deref() == Some(r.policy.as_str()))
    );
}

#[tokio::test]
async fn outcomes_are_idempotent_and_reports_compare_the_arms() {
    let limits = Limits { outcome_wait: Duration::from_millis(300), ..Limits::default() };
    let (state, _writer) = state(limits).await;
    let app = app(state);
    let create = NewExperiment { min_outcomes: Some(5), ..two_arms("rep", Unit::Request) };
    let r = post_admin(&app, "/v1/experiments", &create).await;
    assert_eq!(r.status, StatusCode::CREATED);
    let report = |app: Router| async move { get(&app, "/v1/experiments/rep/report").await };
    let r = report(app.clone()).await;
    assert_eq!(r.status, StatusCode::OK, "{r}");
    let r: Report = r.json();
    assert!(r.verdict.starts_with("No verdict yet"), "{r:?}");
    assert!(r.warning.as_deref().unwrap().starts_with("Biased under interference"), "{r:?}");
    // mpdm outcomes around 10 s, rbts around 5 s: a clear winner once both have 5. Each arm
    // cycles through +0, +1, +2 s on its own, so an arm of n decisions has a mean within 1/n s
    // of base + 1 however the (random) routing splits the 60 decisions.
    let mut counts = HashMap::new();
    let mut first = None;
    for _ in 0..60 {
        let d: Decision = post(&app, "/v1/allocate", &experiment_body("rep", 1)).await.json();
        let arm = d.arm.unwrap();
        let count = counts.entry(arm.clone()).or_insert(0u64);
        let ttd = if arm == "mpdm" { 10.0 } else { 5.0 } + (*count % 3) as f64;
        *count += 1;
        let uri = format!("/v1/decisions/{}/outcome", d.decision_id);
        let r = post(&app, &uri, &OutcomeBody { ttd, completion_s: Some(30.0) }).await;
        assert_eq!(r.status, StatusCode::CREATED, "{r}");
        let o: dcmrta_api::Outcome = r.json();
        assert_eq!((o.arm, o.experiment.as_deref()), (Some(arm), Some("rep")));
        first.get_or_insert((uri, ttd));
    }
    let (uri, ttd) = first.unwrap();
    let r = post(&app, &uri, &OutcomeBody { ttd, completion_s: Some(30.0) }).await;
    assert_eq!(r.status, StatusCode::OK, "the same outcome again: {r}");
    let r = post(&app, &uri, &OutcomeBody { ttd: ttd + 1.0, completion_s: None }).await;
    let detail = "already has a different outcome";
    assert_problem(&r, 409, ProblemKind::Conflict, detail, "conflict");
    for (body, kind) in [
        (json!({"ttd": -1.0}), ProblemKind::InvalidNumber),
        (json!({"ttd": "NaN"}), ProblemKind::InvalidBody),
        (json!({"ttd": 1.0, "extra": 1}), ProblemKind::InvalidBody),
        (json!({"ttd": 1.0, "completion_s": -3}), ProblemKind::InvalidNumber),
    ] {
        assert_problem(&post(&app, &uri, &body).await, 422, kind, "", &body.to_string());
    }
    let some_outcome = OutcomeBody { ttd: 1.0, completion_s: None };
    let unknown = format!("/v1/decisions/{}/outcome", uuid::Uuid::new_v4());
    let r = post(&app, &unknown, &some_outcome).await;
    assert_problem(&r, 404, ProblemKind::NotFound, "no decision with id", "unknown id");
    let r = post(&app, "/v1/decisions/not-a-uuid/outcome", &some_outcome).await;
    let detail = "no decision with id 'not-a-uuid'";
    assert_problem(&r, 404, ProblemKind::NotFound, detail, "malformed id");
    let b: Report = report(app.clone()).await.json();
    assert_eq!(b.arms[0].policy, "mpdm");
    for (i, arm) in ["mpdm", "rbts"].iter().enumerate() {
        assert_eq!(b.arms[i].outcomes, counts[*arm], "{b:?}");
        assert_eq!(b.arms[i].decisions, counts[*arm], "{b:?}");
    }
    let c = &b.comparisons[0];
    assert_eq!((c.control.as_str(), c.treatment.as_str()), ("mpdm", "rbts"));
    assert!((c.difference + 5.0).abs() < 0.6, "{b:?}");
    assert!(c.p_value < 1e-6, "{b:?}");
    assert!(b.verdict.starts_with("rbts has a lower (better) mean TTD than mpdm"), "{b:?}");
}

/// Switchback: the window of the request's clock picks the arm (the documented balanced
/// order), burn-in decisions are logged but not analysed, and the report tests complete
/// windows at the planned horizon.
#[tokio::test]
async fn switchbacks_route_by_the_fleet_clock_and_report_windows() {
    let limits = Limits { outcome_wait: Duration::from_millis(300), ..Limits::default() };
    let (state, writer) = state(limits).await;
    let db = state.registry.db().clone();
    let app = app(state);
    let create = NewExperiment {
        burn_in_s: Some(10.0),
        planned_units: Some(3),
        ..two_arms("sb", Unit::Switchback)
    };
    let r = post_admin(&app, "/v1/experiments", &create).await;
    assert_eq!(r.status, StatusCode::CREATED, "{r}");
    let e: Experiment = r.json();
    assert_eq!((e.window_s, e.burn_in_s, e.planned_units), (Some(600.0), Some(10.0), Some(3)));
    let r = post(&app, "/v1/allocate", &experiment_body("sb", 1)).await;
    assert_problem(&r, 422, ProblemKind::MissingTime, "needs `time_s`", "no clock");
    for bad in [-1.0, 1e12] {
        let body = AllocateBody { time_s: Some(bad), ..experiment_body("sb", 1) };
        let r = post(&app, "/v1/allocate", &body).await;
        assert_problem(&r, 422, ProblemKind::InvalidNumber, "time_s", &bad.to_string());
    }
    let at = |t: f64| AllocateBody {
        time_s: Some(t),
        fleet: Some("north".to_owned()),
        ..experiment_body("sb", 1 + (t as u64) % 10)
    };
    let mut analysed = HashMap::<(String, i64), usize>::new();
    // Irregular gaps (30 to 69 s), so windows differ in their numbers of decisions.
    let mut t = 0.0;
    for step in 0..=80 {
        t += f64::from(30 + (step * 7) % 40);
        let d: Decision = post(&app, "/v1/allocate", &at(t)).await.json();
        let window = (t / 600.0).floor() as i64;
        let arm =
            ["mpdm", "rbts"][dcmrta_stats::assign::switchback_arm("sb", "north", window, &[1, 1])];
        assert_eq!(d.arm.as_deref(), Some(arm), "t = {t}");
        // mpdm windows around 10 s, rbts windows around 6 s.
        let ttd = if arm == "mpdm" { 10.0 } else { 6.0 } + f64::from(step % 7) * 0.5;
        let uri = format!("/v1/decisions/{}/outcome", d.decision_id);
        let r = post(&app, &uri, &OutcomeBody { ttd, completion_s: None }).await;
        assert_eq!(r.status, StatusCode::CREATED, "{r}");
        if t - window as f64 * 600.0 >= 10.0 {
            *analysed.entry((arm.to_owned(), window)).or_default() += 1;
        }
    }
    let r: Report = get(&app, "/v1/experiments/sb/report").await.json();
    assert_eq!(r.unit_of_analysis, "window");
    assert!(r.warning.is_none());
    // Windows before the clock's are complete.
    let open = (t / 600.0).floor() as i64;
    assert!(open >= 6, "{t}");
    let complete =
        |arm: &str| (0..open).filter(|w| analysed.contains_key(&(arm.to_owned(), *w))).count();
    for a in &r.arms {
        assert_eq!(a.units as usize, complete(&a.policy), "{r:?}");
        assert_eq!(a.analysed_units, 3, "the planned horizon: {r:?}");
    }
    assert!(r.horizon_reached, "{}", r.verdict);
    let c = &r.comparisons[0];
    assert!(c.difference < -3.0 && c.p_value < r.significance, "{r:?}");
    assert!(c.df < 5.0, "degrees of freedom from 3 windows per arm: {c:?}");
    assert!(r.verdict.starts_with("rbts has a lower (better) mean TTD than mpdm"), "{}", r.verdict);
    assert_eq!(r.throughput.len(), 1, "{r:?}");
    writer.shutdown().await;
    let rows = db.decisions(1000).await.unwrap();
    let logged: Vec<_> = rows.iter().filter(|d| d.experiment.as_deref() == Some("sb")).collect();
    assert_eq!(logged.len(), 81);
    for d in logged {
        let t = d.time_s.unwrap();
        let w = (t / 600.0).floor() as i64;
        assert_eq!((d.window_index, d.analysed), (Some(w), t - w as f64 * 600.0 >= 10.0), "{d:?}");
        assert_eq!(d.fleet.as_deref(), Some("north"));
    }
}
