//! `POST /v1/allocate` and `POST /v1/allocate/batch`: what the policies decide, every way a
//! request can be wrong, and who may allocate when the server has a client token.

use std::sync::Arc;

use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use dcmrta_alloc::{Rbts, RobotState, Task};
use dcmrta_api::{
    AllocateBody, BatchDecision, Decision, Distance, OutcomeBody, ProblemKind, Score, TaskBody,
};
use dcmrta_layout::{Cell, CellKind};
use serde_json::{Value, json};
use tower::ServiceExt;

use super::support::*;
use crate::{Limits, app};

/// Decision ids are UUIDv7 stamped with their decision's millisecond, their random bits from
/// a generator of the thread: distinct within one millisecond, and on several threads.
#[test]
fn decision_ids_are_v7_of_their_millisecond_and_distinct() {
    let ms: i64 = 1_797_712_820_049;
    let threads: Vec<_> = (0..3)
        .map(|_| {
            std::thread::spawn(move || {
                (0..10_000).map(|_| crate::allocate::decision_id(ms)).collect::<Vec<_>>()
            })
        })
        .collect();
    let ids: Vec<String> = threads.into_iter().flat_map(|t| t.join().unwrap()).collect();
    let distinct: std::collections::HashSet<&String> = ids.iter().collect();
    assert_eq!(distinct.len(), ids.len());
    for id in &ids {
        let uuid = uuid::Uuid::parse_str(id).unwrap();
        assert_eq!(uuid.get_version_num(), 7, "{id}");
        assert_eq!(uuid.get_variant(), uuid::Variant::RFC4122, "{id}");
        let (s, ns) = uuid.get_timestamp().unwrap().to_unix();
        assert_eq!(i64::try_from(s * 1000 + u64::from(ns) / 1_000_000), Ok(ms), "{id}");
    }
}

#[tokio::test]
async fn mpdm_on_direct_takes_the_nearest_pickup_and_reports_k_and_l() {
    let (app, _writer) = default_app().await;
    let r = post(&app, "/v1/allocate", &direct_body()).await;
    assert_eq!(r.status, StatusCode::OK, "{r}");
    assert_eq!(r.content_type, "application/json");
    // Reading it as a `Decision` checks every field's presence and type (`latency_us` too).
    let d: Decision = r.json();
    assert_eq!(d.task_id, 8);
    assert_eq!(d.robot_id, 1);
    assert_eq!(d.policy, "mpdm");
    assert_eq!(d.version, env!("CARGO_PKG_VERSION"));
    assert_eq!(
        d.scores,
        [Score { task_id: 7, score: Some(-5.0) }, Score { task_id: 8, score: Some(-1.0) }]
    );
    assert_eq!(
        d.distances,
        [Distance { task_id: 7, k: 5.0, l: 4.0 }, Distance { task_id: 8, k: 1.0, l: 3.0 }]
    );
    assert!(uuid::Uuid::parse_str(&d.decision_id).is_ok());
    assert!(!r.text().contains("\"seed\""), "no seed without the random policy: {r}");
}

/// The service's answer on a grid layout is the policy's own answer with A* distances.
#[tokio::test]
async fn rbts_on_layout_a_matches_the_policy_in_process() {
    let (app, _writer) = default_app().await;
    let layout = dcmrta_layout::builtin("A").unwrap();
    let cells = layout.main_area();
    let pick = |i: usize| cells[(i * 7919) % cells.len()];
    let robots: Vec<RobotState> = (0..6)
        .map(|i| RobotState {
            id: i as u32 + 1,
            position: pick(i),
            remaining_time: if i == 0 { 0.0 } else { i as f64 },
            destination: None,
        })
        .collect();
    let queue: Vec<Task> = (0..8)
        .map(|i| Task { id: 100 + i as u64, origin: pick(10 + i), destination: pick(30 + i) })
        .collect();
    let expected = choose_in_process(&Rbts, "A", &robots, &queue);
    let r = post(&app, "/v1/allocate", &scene_body("A", &robots, &queue, "rbts")).await;
    assert_eq!(r.status, StatusCode::OK, "{r}");
    let d: Decision = r.json();
    assert_eq!(d.task_id, queue[expected.index].id);
    let scores: Vec<f64> = d.scores.iter().map(|s| s.score.unwrap()).collect();
    assert_eq!(scores, expected.scores);
}

#[tokio::test]
async fn random_is_reproducible_with_a_seed_and_reports_a_drawn_seed() {
    let (app, _writer) = default_app().await;
    let queue: Vec<TaskBody> = (0..20).map(|i| task(i, (i as u32 % 10, 5), (0, 0))).collect();
    let body = AllocateBody { queue, policy: Some("random".to_owned()), ..direct_body() };
    let seeded = AllocateBody { seed: Some(42), ..body.clone() };
    let a: Decision = post(&app, "/v1/allocate", &seeded).await.json();
    let b: Decision = post(&app, "/v1/allocate", &seeded).await.json();
    assert_eq!(a.task_id, b.task_id);
    assert_eq!(a.seed, Some(42));
    let mut chosen = std::collections::HashSet::new();
    for s in 0..30 {
        let r = post(&app, "/v1/allocate", &AllocateBody { seed: Some(s), ..body.clone() }).await;
        chosen.insert(r.json::<Decision>().task_id);
    }
    assert!(chosen.len() > 1, "different seeds choose different tasks");
    let drawn: Decision = post(&app, "/v1/allocate", &body).await.json();
    assert!(drawn.seed.is_some());
}

/// Every way a request can be wrong, with its status, problem type and detail.
#[tokio::test]
async fn bad_requests_are_problem_details() {
    let limits = Limits { max_body_bytes: 4096, max_robots: 3, max_tasks: 3, ..Limits::default() };
    let (state, _writer) = state(limits).await;
    let app = app(state);
    let layout_a = dcmrta_layout::builtin("A").unwrap();
    let blocked = layout_a.cells_of(CellKind::Blocked)[0];
    let ok = direct_body();
    let blocked_detail =
        format!("robot 1 position ({}, {}) is a blocked cell of layout 'A'", blocked.x, blocked.y);
    let on_a = |cell: Cell| AllocateBody {
        layout: "A".to_owned(),
        width: None,
        height: None,
        robots: vec![robot(1, cell.x, cell.y, 0.0)],
        queue: vec![task(7, (1, 1), (1, 2))],
        ..direct_body()
    };
    // Register the island layout for the unreachable-cell case.
    let put =
        call(&app, "PUT", "/v1/layouts/island", Some(&bearer()), Body::from(ISLAND_MAP)).await;
    assert_eq!(put.status, StatusCode::CREATED, "{put}");
    let on_island = AllocateBody {
        layout: "island".to_owned(),
        queue: vec![task(7, (1, 1), (4, 1))],
        ..on_a(Cell::new(0, 0))
    };

    let cases: Vec<(&str, Value, u16, ProblemKind, &str)> = vec![
        (
            "unknown layout",
            with(on_a(Cell::new(1, 1)), "layout", json!("Z")),
            422,
            ProblemKind::UnknownLayout,
            "unknown layout 'Z'",
        ),
        (
            "unknown policy",
            with(&ok, "policy", json!("greedy")),
            422,
            ProblemKind::UnknownPolicy,
            "unknown policy 'greedy', expected one of random, mpdm, rbts",
        ),
        (
            // The simulator's clairvoyant reference sees the future; a service has none.
            "the clairvoyant reference",
            with(&ok, "policy", json!("oracle-rollout:30")),
            422,
            ProblemKind::UnknownPolicy,
            "unknown policy 'oracle-rollout:30'",
        ),
        (
            "free robot not in fleet",
            with(&ok, "free_robot", json!(9)),
            422,
            ProblemKind::UnknownRobot,
            "free robot 9 is not among the 2 robots",
        ),
        (
            "empty queue",
            with(&ok, "queue", json!([])),
            422,
            ProblemKind::EmptyQueue,
            "the task queue is empty",
        ),
        (
            "duplicate robot",
            with(&ok, "robots", json!([robot(1, 0, 0, 0.0), robot(1, 2, 2, 0.0)])),
            422,
            ProblemKind::DuplicateId,
            "robot id 1 appears more than once",
        ),
        (
            "duplicate task",
            with(&ok, "queue", json!([task(7, (1, 1), (2, 2)), task(7, (3, 3), (2, 2))])),
            422,
            ProblemKind::DuplicateId,
            "task id 7 appears more than once",
        ),
        (
            "NaN as a string",
            with(
                &ok,
                "robots",
                json!([{"id": 1, "position": {"x": 0, "y": 0}, "remaining_time": "NaN"}]),
            ),
            422,
            ProblemKind::InvalidBody,
            "robots[0].remaining_time: invalid type: string \"NaN\", expected f64",
        ),
        (
            "negative time",
            with(&ok, "robots", json!([robot(1, 0, 0, -1.0)])),
            422,
            ProblemKind::InvalidNumber,
            "robot 1: remaining_time -1 is not a number in 0 ..= 1000000 seconds",
        ),
        (
            "fractional cell",
            with(
                &ok,
                "robots",
                json!([{"id": 1, "position": {"x": 0.5, "y": 0}, "remaining_time": 0}]),
            ),
            422,
            ProblemKind::InvalidBody,
            "robots[0].position.x: invalid type: floating point `0.5`, expected u32",
        ),
        (
            "missing field",
            json!({"layout": "direct"}),
            422,
            ProblemKind::InvalidBody,
            "missing field `robots`",
        ),
        (
            "unknown field",
            with(&ok, "robot", json!(1)),
            422,
            ProblemKind::InvalidBody,
            "unknown field `robot`",
        ),
        (
            "task id over 2^53",
            with(&ok, "queue", json!([task(1 << 53, (1, 1), (2, 2))])),
            422,
            ProblemKind::InvalidId,
            "task id 9007199254740992 is larger than 2^53 - 1",
        ),
        (
            "robot id over u32",
            with(
                with(&ok, "robots", json!([robot(1 << 32, 0, 0, 0.0)])),
                "free_robot",
                json!(1u64 << 32),
            ),
            422,
            ProblemKind::InvalidId,
            "robot id 4294967296 is larger than 4294967295",
        ),
        (
            "off-grid robot",
            with(&ok, "robots", json!([robot(1, 10, 0, 0.0)])),
            422,
            ProblemKind::OffGrid,
            "robot 1 position (10, 0) is outside the 10×10 layout 'direct:10x10'",
        ),
        (
            "off-grid task",
            with(&ok, "queue", json!([task(7, (1, 1), (2, 99))])),
            422,
            ProblemKind::OffGrid,
            "task 7 destination (2, 99) is outside",
        ),
        ("blocked cell", tree(on_a(blocked)), 422, ProblemKind::BlockedCell, &blocked_detail),
        (
            "unreachable cell",
            tree(on_island),
            422,
            ProblemKind::UnreachableCell,
            "task 7 destination (4, 1) cannot be reached from the main area of layout 'island'",
        ),
        (
            "size for a grid layout",
            with(on_a(Cell::new(1, 1)), "width", json!(10)),
            422,
            ProblemKind::InvalidSize,
            "width and height apply only to layout \"direct\"",
        ),
        (
            "direct too large",
            with(&ok, "width", json!(5000)),
            422,
            ProblemKind::InvalidSize,
            "direct layout 5000×10 is outside",
        ),
        (
            "too many robots",
            with(&ok, "robots", json!((1..=4).map(|i| robot(i, 0, 0, 0.0)).collect::<Vec<_>>())),
            413,
            ProblemKind::TooLarge,
            "4 robots, more than the limit of 3",
        ),
        (
            "too many tasks",
            with(&ok, "queue", json!((1..=4).map(|i| task(i, (1, 1), (2, 2))).collect::<Vec<_>>())),
            413,
            ProblemKind::TooLarge,
            "4 queued tasks, more than the limit of 3",
        ),
        (
            "body too large",
            with(&ok, "layout", json!("x".repeat(5000))),
            413,
            ProblemKind::TooLarge,
            "the body is larger than the limit",
        ),
    ];
    for (case, body, status, kind, detail) in cases {
        let r = post(&app, "/v1/allocate", &body).await;
        assert_problem(&r, status, kind, detail, case);
    }
    // Bodies that are not JSON at all.
    let raw: Vec<(&str, &str, u16, ProblemKind, &str)> = vec![
        (
            "syntax",
            "{\"layout\": ",
            400,
            ProblemKind::MalformedJson,
            "Failed to parse the request body as JSON",
        ),
        (
            "number out of range",
            "{\"layout\": \"direct\", \"robots\": [{\"id\": 1, \"position\": {\"x\": 0, \"y\": 0}, \"remaining_time\": 1e999}], \"queue\": [], \"free_robot\": 1, \"policy\": \"mpdm\"}",
            400,
            ProblemKind::MalformedJson,
            "number out of range",
        ),
        (
            "not an object",
            "42",
            422,
            ProblemKind::InvalidBody,
            "invalid type: integer `42`, expected struct AllocateBody",
        ),
    ];
    for (case, text, status, kind, detail) in raw {
        let r = call(&app, "POST", "/v1/allocate", None, Body::from(text)).await;
        assert_problem(&r, status, kind, detail, case);
    }
    let no_type = app
        .clone()
        .oneshot(Request::post("/v1/allocate").body(json_body(&ok)).unwrap())
        .await
        .unwrap();
    assert_eq!(no_type.status(), StatusCode::UNSUPPORTED_MEDIA_TYPE);
    let r = get(&app, "/v1/nothing").await;
    assert_problem(&r, 404, ProblemKind::NotFound, "no route for GET /v1/nothing", "unknown path");
    let r = get(&app, "/v1/allocate").await;
    assert_problem(
        &r,
        405,
        ProblemKind::MethodNotAllowed,
        "GET is not allowed on /v1/allocate",
        "wrong method",
    );
}

#[tokio::test]
async fn batch_assigns_in_order_and_never_the_same_task_twice() {
    let (app, _writer) = default_app().await;
    let body = batch_of(
        AllocateBody {
            robots: vec![robot(1, 0, 0, 0.0), robot(2, 1, 0, 0.0), robot(3, 9, 9, 0.0)],
            queue: vec![task(7, (2, 0), (2, 5)), task(8, (9, 8), (0, 9)), task(9, (5, 5), (0, 0))],
            ..direct_body()
        },
        vec![2, 1, 3],
    );
    let r = post(&app, "/v1/allocate/batch", &body).await;
    assert_eq!(r.status, StatusCode::OK, "{r}");
    let d = r.json::<BatchDecision>().decisions;
    let pairs: Vec<(u64, u64)> = d.iter().map(|d| (d.robot_id, d.task_id)).collect();
    // Robot 2 takes the nearest (7); robot 1 chooses among the rest (9 is nearer than 8);
    // robot 3 gets the last.
    assert_eq!(pairs, vec![(2, 7), (1, 9), (3, 8)]);
    assert_eq!(d[1].scores.len(), 2, "the chosen task left the queue");
    let cases: Vec<(&str, Value, ProblemKind, &str)> = vec![
        (
            "more robots than tasks",
            with(&body, "queue", json!([task(7, (2, 0), (2, 5))])),
            ProblemKind::NotEnoughTasks,
            "3 free robots but only 1 queued tasks",
        ),
        (
            "repeated free robot",
            with(&body, "free_robots", json!([1, 1])),
            ProblemKind::DuplicateId,
            "free robot 1 appears more than once in free_robots",
        ),
        (
            "unknown free robot",
            with(&body, "free_robots", json!([1, 5])),
            ProblemKind::UnknownRobot,
            "free robot 5 is not among the 3 robots",
        ),
        (
            "no free robot",
            with(&body, "free_robots", json!([])),
            ProblemKind::NoFreeRobot,
            "free_robots is empty",
        ),
    ];
    for (case, body, kind, detail) in cases {
        let r = post(&app, "/v1/allocate/batch", &body).await;
        assert_problem(&r, 422, kind, detail, case);
    }
}

/// With a client token, allocation (HTTP, batch, WebSocket) and outcomes need it or the admin
/// token; everything else stays as it was.
#[tokio::test]
async fn a_client_token_guards_allocation_and_outcomes_only() {
    let (state, _writer) = state(Limits::default()).await;
    let app = app(state.with_client_token(Some(Arc::from("client-secret"))));
    let r = call(&app, "POST", "/v1/allocate", None, json_body(&direct_body())).await;
    assert_problem(&r, 401, ProblemKind::Unauthorized, "requires the client token", "no token");
    for (auth, ok) in [
        ("Bearer wrong", false),
        ("Bearer client-secret-and-more", false),
        ("Basic Y2xpZW50", false),
        ("Bearer client-secret", true),
        ("Bearer s3cret-token", true),
    ] {
        let r = call(&app, "POST", "/v1/allocate", Some(auth), json_body(&direct_body())).await;
        if ok {
            assert_eq!(r.status, StatusCode::OK, "{auth}: {r}");
        } else {
            assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{auth}: {r}");
        }
    }
    let r = post(&app, "/v1/allocate/batch", &batch_of(direct_body(), vec![1])).await;
    assert_problem(&r, 401, ProblemKind::Unauthorized, "client token", "batch");
    let outcome = format!("/v1/decisions/{}/outcome", uuid::Uuid::new_v4());
    let r = post(&app, &outcome, &OutcomeBody { ttd: 1.0, completion_s: None }).await;
    assert_problem(&r, 401, ProblemKind::Unauthorized, "client token", "outcome");
    let upgrade = Request::builder()
        .uri("/v1/ws")
        .header(header::CONNECTION, "upgrade")
        .header(header::UPGRADE, "websocket")
        .header(header::SEC_WEBSOCKET_VERSION, "13")
        .header(header::SEC_WEBSOCKET_KEY, "dGhlIHNhbXBsZSBub25jZQ==")
        .body(Body::empty())
        .unwrap();
    let response = app.clone().oneshot(upgrade).await.unwrap();
    assert_eq!(response.status(), StatusCode::UNAUTHORIZED, "websocket upgrade");
    for open in ["/v1/layouts", "/v1/policies", "/v1/experiments", "/healthz", "/openapi.json"] {
        assert_eq!(get(&app, open).await.status, StatusCode::OK, "{open}");
    }
}
