//! Unit tests of the service through its router (`tower::ServiceExt::oneshot`, no socket), of
//! the decision log and of the WebSocket session over channels.

use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use dcmrta_alloc::{AllocationRequest, Policy, Rbts, RobotState, Task};
use dcmrta_layout::{Cell, CellKind};
use dcmrta_nav::{Connectivity, GridNav};
use serde_json::{Value, json};
use tower::ServiceExt;

use super::db::{Db, DecisionRow};
use super::decision_log::{DecisionLog, LogConfig, LogMode, LogWriter};
use super::registry::Registry;
use super::ws::{Frame, session};
use super::{AppState, Limits, app};

const TOKEN: &str = "s3cret-token";

/// A layout with a passable cell outside the main area: (4, 0)–(4, 2) is a 3-cell strip cut
/// off by the wall in column 3 from the 9-cell main area.
const ISLAND_MAP: &str = "type octile\nheight 3\nwidth 5\nmap\n...@.\n...@.\n...@.\n";

async fn state(limits: Limits) -> (AppState, LogWriter) {
    let db = Db::connect("sqlite::memory:", 1).await.unwrap();
    let (log, writer) = DecisionLog::start(db.clone(), LogConfig::default());
    let state = AppState::new(
        Arc::new(Registry::new(db, Duration::from_secs(5), 8 << 20)),
        log,
        Some(Arc::from(TOKEN)),
        limits,
    );
    (state, writer)
}

struct Reply {
    status: StatusCode,
    content_type: String,
    body: Value,
}

async fn call(app: &Router, method: &str, uri: &str, auth: Option<&str>, body: Body) -> Reply {
    let mut request = Request::builder().method(method).uri(uri);
    if method == "POST" {
        request = request.header(header::CONTENT_TYPE, "application/json");
    }
    if let Some(a) = auth {
        request = request.header(header::AUTHORIZATION, a);
    }
    let response = app.clone().oneshot(request.body(body).unwrap()).await.unwrap();
    let status = response.status();
    let content_type = response
        .headers()
        .get(header::CONTENT_TYPE)
        .map(|v| v.to_str().unwrap().to_owned())
        .unwrap_or_default();
    let bytes = axum::body::to_bytes(response.into_body(), usize::MAX).await.unwrap();
    let body = if bytes.is_empty() { Value::Null } else { serde_json::from_slice(&bytes).unwrap() };
    Reply { status, content_type, body }
}

async fn post(app: &Router, uri: &str, body: &Value) -> Reply {
    call(app, "POST", uri, None, Body::from(body.to_string())).await
}

/// Asserts a problem-details answer with `status`, type slug and a detail containing `detail`.
fn assert_problem(reply: &Reply, status: u16, slug: &str, detail: &str, case: &str) {
    assert_eq!(reply.status.as_u16(), status, "{case}: {}", reply.body);
    assert_eq!(reply.content_type, "application/problem+json", "{case}");
    let p = &reply.body;
    assert_eq!(p["status"], status, "{case}");
    assert_eq!(p["type"], format!("/problems/{slug}"), "{case}: {p}");
    assert!(p["title"].as_str().is_some_and(|t| !t.is_empty()), "{case}");
    let d = p["detail"].as_str().unwrap();
    assert!(d.contains(detail), "{case}: expected '{detail}' in '{d}'");
}

fn robot(id: u64, x: u32, y: u32, remaining: f64) -> Value {
    json!({"id": id, "position": {"x": x, "y": y}, "remaining_time": remaining})
}

fn task(id: u64, o: (u32, u32), d: (u32, u32)) -> Value {
    json!({"id": id, "origin": {"x": o.0, "y": o.1}, "destination": {"x": d.0, "y": d.1}})
}

/// A valid `direct` request: robot 1 at (0, 0) is free; task 7's pickup is 5 away, task 8's 1.
fn direct_body() -> Value {
    json!({
        "layout": "direct", "width": 10, "height": 10,
        "robots": [robot(1, 0, 0, 0.0), robot(2, 9, 9, 4.5)],
        "queue": [task(7, (3, 4), (3, 0)), task(8, (1, 0), (1, 3))],
        "free_robot": 1, "policy": "mpdm"
    })
}

fn with(mut body: Value, key: &str, value: Value) -> Value {
    body[key] = value;
    body
}

#[tokio::test]
async fn mpdm_on_direct_takes_the_nearest_pickup_and_reports_k_and_l() {
    let (state, _writer) = state(Limits::default()).await;
    let app = app(state);
    let r = post(&app, "/v1/allocate", &direct_body()).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    assert_eq!(r.content_type, "application/json");
    let b = &r.body;
    assert_eq!(b["task_id"], 8);
    assert_eq!(b["robot_id"], 1);
    assert_eq!(b["policy"], "mpdm");
    assert_eq!(b["version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(b["scores"], json!([{"task_id": 7, "score": -5.0}, {"task_id": 8, "score": -1.0}]));
    assert_eq!(
        b["distances"],
        json!([{"task_id": 7, "k": 5.0, "l": 4.0}, {"task_id": 8, "k": 1.0, "l": 3.0}])
    );
    assert!(uuid::Uuid::parse_str(b["decision_id"].as_str().unwrap()).is_ok());
    assert!(b["latency_us"].as_u64().is_some());
    assert!(b.get("seed").is_none());
}

/// The service's answer on a grid layout is the policy's own answer with A* distances.
#[tokio::test]
async fn rbts_on_layout_a_matches_the_policy_in_process() {
    let (state, _writer) = state(Limits::default()).await;
    let app = app(state);
    let layout = Arc::new(dcmrta_layout::builtin("A").unwrap());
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
    let nav = GridNav::new(Arc::clone(&layout), Connectivity::Four);
    let request = AllocationRequest {
        time: 0.0,
        free_robot: 0,
        robots: &robots,
        queue: &queue,
        nav: &nav,
        extent: (64, 64),
    };
    let expected = Rbts
        .choose(&request, &mut <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0))
        .unwrap();
    let body = json!({
        "layout": "A",
        "robots": robots.iter().map(|r| robot(r.id.into(), r.position.x, r.position.y, r.remaining_time)).collect::<Vec<_>>(),
        "queue": queue.iter().map(|t| task(t.id, (t.origin.x, t.origin.y), (t.destination.x, t.destination.y))).collect::<Vec<_>>(),
        "free_robot": 1, "policy": "rbts"
    });
    let r = post(&app, "/v1/allocate", &body).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    assert_eq!(r.body["task_id"], queue[expected.index].id);
    let scores: Vec<f64> =
        r.body["scores"].as_array().unwrap().iter().map(|s| s["score"].as_f64().unwrap()).collect();
    assert_eq!(scores, expected.scores);
}

#[tokio::test]
async fn random_is_reproducible_with_a_seed_and_reports_a_drawn_seed() {
    let (state, _writer) = state(Limits::default()).await;
    let app = app(state);
    let queue: Vec<Value> = (0..20).map(|i| task(i, (i as u32 % 10, 5), (0, 0))).collect();
    let body = with(with(direct_body(), "queue", json!(queue)), "policy", json!("random"));
    let seeded = with(body.clone(), "seed", json!(42));
    let a = post(&app, "/v1/allocate", &seeded).await.body;
    let b = post(&app, "/v1/allocate", &seeded).await.body;
    assert_eq!(a["task_id"], b["task_id"]);
    assert_eq!(a["seed"], 42);
    let mut chosen = std::collections::HashSet::new();
    for s in 0..30 {
        let r = post(&app, "/v1/allocate", &with(body.clone(), "seed", json!(s))).await;
        chosen.insert(r.body["task_id"].as_u64().unwrap());
    }
    assert!(chosen.len() > 1, "different seeds choose different tasks");
    let drawn = post(&app, "/v1/allocate", &body).await.body;
    assert!(drawn["seed"].as_u64().is_some());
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
    let on_a = |cell: Cell| {
        json!({"layout": "A", "robots": [robot(1, cell.x, cell.y, 0.0)],
               "queue": [task(7, (1, 1), (1, 2))], "free_robot": 1, "policy": "mpdm"})
    };
    // Register the island layout for the unreachable-cell case.
    let put = call(
        &app,
        "PUT",
        "/v1/layouts/island",
        Some(&format!("Bearer {TOKEN}")),
        Body::from(ISLAND_MAP),
    )
    .await;
    assert_eq!(put.status, StatusCode::CREATED, "{}", put.body);
    let on_island = json!({"layout": "island", "robots": [robot(1, 0, 0, 0.0)],
        "queue": [task(7, (1, 1), (4, 1))], "free_robot": 1, "policy": "mpdm"});

    let cases: Vec<(&str, Value, u16, &str, &str)> = vec![
        (
            "unknown layout",
            with(on_a(Cell::new(1, 1)), "layout", json!("Z")),
            422,
            "unknown-layout",
            "unknown layout 'Z'",
        ),
        (
            "unknown policy",
            with(ok.clone(), "policy", json!("greedy")),
            422,
            "unknown-policy",
            "unknown policy 'greedy', expected one of random, mpdm, rbts",
        ),
        (
            "free robot not in fleet",
            with(ok.clone(), "free_robot", json!(9)),
            422,
            "unknown-robot",
            "free robot 9 is not among the 2 robots",
        ),
        (
            "empty queue",
            with(ok.clone(), "queue", json!([])),
            422,
            "empty-queue",
            "the task queue is empty",
        ),
        (
            "duplicate robot",
            with(ok.clone(), "robots", json!([robot(1, 0, 0, 0.0), robot(1, 2, 2, 0.0)])),
            422,
            "duplicate-id",
            "robot id 1 appears more than once",
        ),
        (
            "duplicate task",
            with(ok.clone(), "queue", json!([task(7, (1, 1), (2, 2)), task(7, (3, 3), (2, 2))])),
            422,
            "duplicate-id",
            "task id 7 appears more than once",
        ),
        (
            "NaN as a string",
            with(
                ok.clone(),
                "robots",
                json!([{"id": 1, "position": {"x": 0, "y": 0}, "remaining_time": "NaN"}]),
            ),
            422,
            "invalid-body",
            "robots[0].remaining_time: invalid type: string \"NaN\", expected f64",
        ),
        (
            "negative time",
            with(ok.clone(), "robots", json!([robot(1, 0, 0, -1.0)])),
            422,
            "invalid-number",
            "robot 1: remaining_time -1 is not a number in 0 ..= 1000000 seconds",
        ),
        (
            "fractional cell",
            with(
                ok.clone(),
                "robots",
                json!([{"id": 1, "position": {"x": 0.5, "y": 0}, "remaining_time": 0}]),
            ),
            422,
            "invalid-body",
            "robots[0].position.x: invalid type: floating point `0.5`, expected u32",
        ),
        (
            "missing field",
            json!({"layout": "direct"}),
            422,
            "invalid-body",
            "missing field `robots`",
        ),
        (
            "unknown field",
            with(ok.clone(), "robot", json!(1)),
            422,
            "invalid-body",
            "unknown field `robot`",
        ),
        (
            "task id over 2^53",
            with(ok.clone(), "queue", json!([task(1 << 53, (1, 1), (2, 2))])),
            422,
            "invalid-id",
            "task id 9007199254740992 is larger than 2^53 - 1",
        ),
        (
            "robot id over u32",
            with(
                with(ok.clone(), "robots", json!([robot(1 << 32, 0, 0, 0.0)])),
                "free_robot",
                json!(1u64 << 32),
            ),
            422,
            "invalid-id",
            "robot id 4294967296 is larger than 4294967295",
        ),
        (
            "off-grid robot",
            with(ok.clone(), "robots", json!([robot(1, 10, 0, 0.0)])),
            422,
            "off-grid",
            "robot 1 position (10, 0) is outside the 10×10 layout 'direct:10x10'",
        ),
        (
            "off-grid task",
            with(ok.clone(), "queue", json!([task(7, (1, 1), (2, 99))])),
            422,
            "off-grid",
            "task 7 destination (2, 99) is outside",
        ),
        ("blocked cell", on_a(blocked), 422, "blocked-cell", &blocked_detail),
        (
            "unreachable cell",
            on_island,
            422,
            "unreachable-cell",
            "task 7 destination (4, 1) cannot be reached from the main area of layout 'island'",
        ),
        (
            "size for a grid layout",
            with(on_a(Cell::new(1, 1)), "width", json!(10)),
            422,
            "invalid-size",
            "width and height apply only to layout \"direct\"",
        ),
        (
            "direct too large",
            with(ok.clone(), "width", json!(5000)),
            422,
            "invalid-size",
            "direct layout 5000×10 is outside",
        ),
        (
            "too many robots",
            with(
                ok.clone(),
                "robots",
                json!((1..=4).map(|i| robot(i, 0, 0, 0.0)).collect::<Vec<_>>()),
            ),
            413,
            "too-large",
            "4 robots, more than the limit of 3",
        ),
        (
            "too many tasks",
            with(
                ok.clone(),
                "queue",
                json!((1..=4).map(|i| task(i, (1, 1), (2, 2))).collect::<Vec<_>>()),
            ),
            413,
            "too-large",
            "4 queued tasks, more than the limit of 3",
        ),
        (
            "body too large",
            with(ok.clone(), "layout", json!("x".repeat(5000))),
            413,
            "too-large",
            "the body is larger than the limit",
        ),
    ];
    for (case, body, status, slug, detail) in cases {
        let r = post(&app, "/v1/allocate", &body).await;
        assert_problem(&r, status, slug, detail, case);
    }
    // Bodies that are not JSON at all.
    let raw: Vec<(&str, &str, u16, &str, &str)> = vec![
        (
            "syntax",
            "{\"layout\": ",
            400,
            "malformed-json",
            "Failed to parse the request body as JSON",
        ),
        (
            "number out of range",
            "{\"layout\": \"direct\", \"robots\": [{\"id\": 1, \"position\": {\"x\": 0, \"y\": 0}, \"remaining_time\": 1e999}], \"queue\": [], \"free_robot\": 1, \"policy\": \"mpdm\"}",
            400,
            "malformed-json",
            "number out of range",
        ),
        (
            "not an object",
            "42",
            422,
            "invalid-body",
            "invalid type: integer `42`, expected struct AllocateBody",
        ),
    ];
    for (case, text, status, slug, detail) in raw {
        let r = call(&app, "POST", "/v1/allocate", None, Body::from(text)).await;
        assert_problem(&r, status, slug, detail, case);
    }
    let no_type = app
        .clone()
        .oneshot(Request::post("/v1/allocate").body(Body::from(ok.to_string())).unwrap())
        .await
        .unwrap();
    assert_eq!(no_type.status(), StatusCode::UNSUPPORTED_MEDIA_TYPE);
    let r = call(&app, "GET", "/v1/nothing", None, Body::empty()).await;
    assert_problem(&r, 404, "not-found", "no route for GET /v1/nothing", "unknown path");
    let r = call(&app, "GET", "/v1/allocate", None, Body::empty()).await;
    assert_problem(
        &r,
        405,
        "method-not-allowed",
        "GET is not allowed on /v1/allocate",
        "wrong method",
    );
}

#[tokio::test]
async fn batch_assigns_in_order_and_never_the_same_task_twice() {
    let (state, _writer) = state(Limits::default()).await;
    let app = app(state);
    let body = json!({
        "layout": "direct", "width": 10, "height": 10,
        "robots": [robot(1, 0, 0, 0.0), robot(2, 1, 0, 0.0), robot(3, 9, 9, 0.0)],
        "queue": [task(7, (2, 0), (2, 5)), task(8, (9, 8), (0, 9)), task(9, (5, 5), (0, 0))],
        "free_robots": [2, 1, 3], "policy": "mpdm"
    });
    let r = post(&app, "/v1/allocate/batch", &body).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    let d = r.body["decisions"].as_array().unwrap();
    let pairs: Vec<(u64, u64)> = d
        .iter()
        .map(|d| (d["robot_id"].as_u64().unwrap(), d["task_id"].as_u64().unwrap()))
        .collect();
    // Robot 2 takes the nearest (7); robot 1 chooses among the rest (9 is nearer than 8);
    // robot 3 gets the last.
    assert_eq!(pairs, vec![(2, 7), (1, 9), (3, 8)]);
    assert_eq!(d[1]["scores"].as_array().unwrap().len(), 2, "the chosen task left the queue");
    let cases: Vec<(&str, Value, &str, &str)> = vec![
        (
            "more robots than tasks",
            with(body.clone(), "queue", json!([task(7, (2, 0), (2, 5))])),
            "not-enough-tasks",
            "3 free robots but only 1 queued tasks",
        ),
        (
            "repeated free robot",
            with(body.clone(), "free_robots", json!([1, 1])),
            "duplicate-id",
            "free robot 1 appears more than once in free_robots",
        ),
        (
            "unknown free robot",
            with(body.clone(), "free_robots", json!([1, 5])),
            "unknown-robot",
            "free robot 5 is not among the 3 robots",
        ),
        (
            "no free robot",
            with(body.clone(), "free_robots", json!([])),
            "no-free-robot",
            "free_robots is empty",
        ),
    ];
    for (case, body, slug, detail) in cases {
        let r = post(&app, "/v1/allocate/batch", &body).await;
        assert_problem(&r, 422, slug, detail, case);
    }
}

#[tokio::test]
async fn layout_registry_round_trip_and_admin_auth() {
    let limits = Limits { max_layout_bytes: 2000, ..Limits::default() };
    let (state, _writer) = state(limits).await;
    let app = app(state);
    let bearer = format!("Bearer {TOKEN}");
    let put = |name: &str, auth: Option<&str>, text: &str| {
        let app = app.clone();
        let uri = format!("/v1/layouts/{name}");
        let auth = auth.map(str::to_owned);
        let text = text.to_owned();
        async move { call(&app, "PUT", &uri, auth.as_deref(), Body::from(text)).await }
    };
    let auth_cases: Vec<(Option<&str>, &str)> = vec![
        (None, "missing Authorization: Bearer <token> header"),
        (Some("Bearer wrong"), "wrong admin token"),
        (Some("Bearer s3cret-token-and-more"), "wrong admin token"),
        (Some("Basic czNjcmV0"), "malformed Authorization header: expected Bearer <token>"),
        (Some(TOKEN), "malformed Authorization header"),
    ];
    for (auth, detail) in &auth_cases {
        assert_problem(
            &put("island", *auth, ISLAND_MAP).await,
            401,
            "unauthorized",
            detail,
            "put auth",
        );
        let r = call(&app, "DELETE", "/v1/layouts/island", *auth, Body::empty()).await;
        assert_problem(&r, 401, "unauthorized", detail, "delete auth");
    }
    let created = put("island", Some(&bearer), ISLAND_MAP).await;
    assert_eq!(created.status, StatusCode::CREATED, "{}", created.body);
    assert_eq!(created.body["name"], "island");
    assert_eq!(created.body["width"], 5);
    let first_revision = created.body["revision"].clone();
    let replaced = put("island", Some(&bearer), ISLAND_MAP).await;
    assert_eq!(replaced.status, StatusCode::OK);
    assert_ne!(replaced.body["revision"], first_revision);

    let got = call(&app, "GET", "/v1/layouts/island", None, Body::empty()).await;
    assert_eq!(got.status, StatusCode::OK);
    assert_eq!(got.body["grid"], "...#.\n...#.\n...#.\n");
    assert_eq!(got.body["main_area_cells"], 9);
    assert_eq!(got.body["builtin"], false);
    let a = call(&app, "GET", "/v1/layouts/A", None, Body::empty()).await;
    assert_eq!((a.body["builtin"].clone(), a.body["width"].clone()), (json!(true), json!(64)));

    let list = call(&app, "GET", "/v1/layouts", None, Body::empty()).await;
    let names: Vec<&str> = list.body["layouts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["name"].as_str().unwrap())
        .collect();
    let mut expected: Vec<&str> = dcmrta_layout::BUILTIN_NAMES.to_vec();
    expected.push("island");
    assert_eq!(names, expected);

    let bad: Vec<(&str, String, u16, &str, &str)> = vec![
        (
            "A",
            ISLAND_MAP.to_owned(),
            409,
            "conflict",
            "'A' is a built-in layout; built-ins cannot be replaced or deleted",
        ),
        ("direct:8x8", ISLAND_MAP.to_owned(), 409, "conflict", "built-in"),
        (
            "bad name!",
            ISLAND_MAP.to_owned(),
            422,
            "invalid-layout-name",
            "must be 1 to 64 letters, digits",
        ),
        (
            "syntax",
            "type octile\nheight 2\nwidth 2\nmap\n.x\n..\n".to_owned(),
            400,
            "layout-syntax",
            "<request body>:5:2: unknown symbol 'x'",
        ),
        ("unknown-format", "hello\n".to_owned(), 400, "layout-syntax", "<request body>:1:1:"),
        (
            "no-free-cell",
            "type octile\nheight 1\nwidth 2\nmap\n@@\n".to_owned(),
            422,
            "invalid-layout",
            "layout has no free cell",
        ),
        (
            "too-large",
            format!("{ISLAND_MAP}{}", " ".repeat(3000)),
            413,
            "too-large",
            "the layout is larger than the limit of 2000 bytes",
        ),
    ];
    for (name, text, status, slug, detail) in bad {
        let r = put(&name.replace(' ', "%20").replace('!', "%21"), Some(&bearer), &text).await;
        assert_problem(&r, status, slug, detail, name);
    }
    let r = call(&app, "DELETE", "/v1/layouts/A", Some(&bearer), Body::empty()).await;
    assert_problem(&r, 409, "conflict", "built-in", "delete built-in");
    let r = call(&app, "DELETE", "/v1/layouts/island", Some(&bearer), Body::empty()).await;
    assert_eq!(r.status, StatusCode::NO_CONTENT);
    let r = call(&app, "DELETE", "/v1/layouts/island", Some(&bearer), Body::empty()).await;
    assert_problem(&r, 404, "not-found", "no registered layout named 'island'", "delete twice");
    let r = call(&app, "GET", "/v1/layouts/island", None, Body::empty()).await;
    assert_problem(&r, 404, "not-found", "no layout named 'island'", "get deleted");
}

#[tokio::test]
async fn writes_are_refused_without_a_configured_token() {
    let (mut state, _writer) = state(Limits::default()).await;
    state.admin_token = None;
    let r = call(
        &app(state),
        "PUT",
        "/v1/layouts/x",
        Some(&format!("Bearer {TOKEN}")),
        Body::from(ISLAND_MAP),
    )
    .await;
    assert_problem(
        &r,
        401,
        "unauthorized",
        "is disabled: the server has no admin token",
        "no token",
    );
}

#[tokio::test]
async fn decisions_are_logged_and_flushed_at_shutdown() {
    let (state, writer) = state(Limits::default()).await;
    let db = state.registry.db().clone();
    let app = app(state.clone());
    let mut ids = Vec::new();
    for _ in 0..5 {
        ids.push(
            post(&app, "/v1/allocate", &direct_body()).await.body["decision_id"]
                .as_str()
                .unwrap()
                .to_owned(),
        );
    }
    writer.shutdown().await;
    let rows = db.decisions(100).await.unwrap();
    assert_eq!(rows.len(), 5);
    let mut logged: Vec<String> = rows.iter().map(|r| r.id.clone()).collect();
    logged.sort();
    ids.sort();
    assert_eq!(logged, ids);
    let r = &rows[0];
    assert_eq!(
        (r.layout.as_str(), r.policy.as_str(), r.free_robot, r.task_id, r.candidates),
        ("direct:10x10", "mpdm", 1, 8, 2)
    );
    assert_eq!(state.log.stats().written, 5);
}

fn log_row(i: usize) -> DecisionRow {
    DecisionRow {
        id: format!("d{i}"),
        decided_at_ms: i as i64,
        layout: "A".into(),
        policy: "mpdm".into(),
        version: "0".into(),
        free_robot: 1,
        task_id: 1,
        candidates: 1,
        latency_us: 1,
        experiment: None,
        arm: None,
    }
}

/// A full buffer refuses (503, counted) after the configured wait instead of dropping
/// anything it acknowledged; a request's records go in all or none.
#[tokio::test]
async fn a_full_log_refuses_after_its_wait_and_drops_nothing() {
    let db = Db::connect("sqlite::memory:", 1).await.unwrap();
    // A closed pool fails every insert, as an unreachable database does.
    db.close().await;
    let config = LogConfig { capacity: 2, wait: Duration::from_millis(50), ..LogConfig::default() };
    let (log, writer) = DecisionLog::start(db, config);
    log.commit(vec![log_row(0)]).await.unwrap();
    // The writer holds the first record (retrying); the buffer takes two more.
    tokio::time::sleep(Duration::from_millis(30)).await;
    log.commit(vec![log_row(1), log_row(2)]).await.unwrap();
    let started = std::time::Instant::now();
    let refused = log.commit(vec![log_row(3), log_row(4)]).await.unwrap_err();
    assert!(started.elapsed() >= Duration::from_millis(45), "{:?}", started.elapsed());
    assert!(refused.problem().kind.ends_with("/overloaded"), "{refused:?}");
    assert!(refused.problem().detail.contains("the decision was not made"), "{refused:?}");
    let stats = log.stats();
    assert_eq!((stats.refused, stats.pending), (2, 2), "{stats:?}");
    writer.shutdown().await;
    let stats = log.stats();
    assert_eq!((stats.written, stats.lost), (0, 3), "{stats:?}");
    assert!(stats.failed_attempts >= 3, "{stats:?}");
}

/// In `sync` mode a commit returns only once the row is in the database, and a database
/// that does not answer makes it a 503 after the wait, never an acknowledgement.
#[tokio::test]
async fn sync_commits_are_durable_before_they_return() {
    let db = Db::connect("sqlite::memory:", 1).await.unwrap();
    let config = LogConfig { mode: LogMode::Sync, ..LogConfig::default() };
    let (log, writer) = DecisionLog::start(db.clone(), config);
    for i in 0..20 {
        log.commit(vec![log_row(2 * i), log_row(2 * i + 1)]).await.unwrap();
        assert_eq!(db.decisions(1000).await.unwrap().len(), 2 * i + 2);
    }
    db.execute_for_tests("ALTER TABLE decisions RENAME TO decisions_away").await;
    let config = LogConfig { mode: LogMode::Sync, wait: Duration::from_millis(200), capacity: 10 };
    let (failing, failing_writer) = DecisionLog::start(db.clone(), config);
    let e = failing.commit(vec![log_row(100)]).await.unwrap_err();
    assert!(e.problem().kind.ends_with("/overloaded"), "{e:?}");
    assert_eq!(failing.stats().refused, 1);
    db.execute_for_tests("ALTER TABLE decisions_away RENAME TO decisions").await;
    failing_writer.shutdown().await;
    writer.shutdown().await;
}

/// Regression for issue 5's "retrying while the database is unavailable": inserts fail while
/// the table is gone and succeed, without losing a record, once it is back.
#[tokio::test]
async fn the_log_retries_until_the_database_is_back() {
    let db = Db::connect("sqlite::memory:", 1).await.unwrap();
    let (log, writer) = DecisionLog::start(db.clone(), LogConfig::default());
    let rename = |from: &'static str, to: &'static str| {
        let db = db.clone();
        async move { db.execute_for_tests(&format!("ALTER TABLE {from} RENAME TO {to}")).await }
    };
    rename("decisions", "decisions_away").await;
    for i in 0..3 {
        log.commit(vec![log_row(i)]).await.unwrap();
    }
    let mut failed = false;
    for _ in 0..100 {
        if log.stats().failed_attempts >= 2 {
            failed = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!(failed, "inserts fail while the table is missing: {:?}", log.stats());
    assert_eq!(log.stats().written, 0);
    rename("decisions_away", "decisions").await;
    let mut written = false;
    for _ in 0..200 {
        if log.stats().written == 3 {
            written = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(25)).await;
    }
    assert!(written, "the batch is written once the table is back: {:?}", log.stats());
    writer.shutdown().await;
    let ids: Vec<String> = db.decisions(10).await.unwrap().into_iter().map(|r| r.id).collect();
    assert_eq!(ids, vec!["d0", "d1", "d2"]);
    assert_eq!((log.stats().refused, log.stats().lost), (0, 0));
}

/// With the database gone, built-in layouts still allocate, registered ones are a 503, and
/// `/healthz` says so (quickly).
#[tokio::test]
async fn a_database_outage_is_a_503_for_registered_layouts_only() {
    let (state, _writer) = state(Limits::default()).await;
    state.registry.db().close().await;
    let app = app(state);
    let r = post(&app, "/v1/allocate", &direct_body()).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    let on_registered = with(
        with(with(direct_body(), "layout", json!("mine")), "width", Value::Null),
        "height",
        Value::Null,
    );
    let r = post(&app, "/v1/allocate", &on_registered).await;
    assert_problem(&r, 503, "unavailable", "the database is unavailable; try again", "outage");
    let r = call(&app, "GET", "/healthz", None, Body::empty()).await;
    assert_eq!((r.status, r.body["database"].clone()), (StatusCode::OK, json!("unavailable")));
}

/// A WebSocket session over channels on its own task: frames in, frames out.
fn spawn_session(
    state: AppState,
    window: usize,
    ping: Duration,
) -> (
    tokio::sync::mpsc::Sender<Result<Frame, ()>>,
    tokio::sync::mpsc::Receiver<Frame>,
    tokio::task::JoinHandle<()>,
) {
    let (in_tx, in_rx) = tokio::sync::mpsc::channel::<Result<Frame, ()>>(16);
    let (out_tx, out_rx) = tokio::sync::mpsc::channel::<Frame>(64);
    let stream =
        futures_util::stream::unfold(in_rx, |mut rx| async { rx.recv().await.map(|f| (f, rx)) });
    let sink = futures_util::sink::unfold(out_tx, |tx, frame: Frame| async move {
        tx.send(frame).await.map_err(|_| ())?;
        Ok::<_, ()>(tx)
    });
    let task = tokio::spawn(session(state, Box::pin(sink), Box::pin(stream), window, ping));
    (in_tx, out_rx, task)
}

/// Drives a WebSocket session over channels.
async fn ws_run(state: AppState, messages: Vec<Frame>, window: usize) -> Vec<Frame> {
    let (in_tx, mut out_rx, task) = spawn_session(state, window, Duration::from_secs(60));
    for m in messages {
        in_tx.send(Ok(m)).await.unwrap();
    }
    in_tx.send(Ok(Frame::Close)).await.unwrap();
    task.await.unwrap();
    let mut out = Vec::new();
    while let Ok(f) = out_rx.try_recv() {
        out.push(f);
    }
    out
}

#[tokio::test]
async fn websocket_session_answers_every_message_and_survives_errors() {
    let (state, _writer) = state(Limits::default()).await;
    let mut good = direct_body();
    good["seq"] = json!(1);
    good["type"] = json!("allocate");
    let unknown_policy = with(with(good.clone(), "seq", json!(3)), "policy", json!("nope"));
    let messages = vec![
        Frame::Text(good.to_string()),
        Frame::Text("{not json".into()),
        Frame::Text(unknown_policy.to_string()),
        Frame::Text(json!({"seq": 4, "type": "subscribe"}).to_string()),
        Frame::Binary(vec![1, 2]),
        Frame::Text(with(good.clone(), "seq", json!(6)).to_string()),
    ];
    for window in [1, 4] {
        let out = ws_run(state.clone(), messages.clone(), window).await;
        assert_eq!(out.last(), Some(&Frame::Close), "window {window}");
        let mut replies: Vec<Value> = out
            .iter()
            .filter_map(|f| match f {
                Frame::Text(t) => Some(serde_json::from_str(t).unwrap()),
                _ => None,
            })
            .collect();
        assert_eq!(replies.len(), 6, "window {window}: {replies:?}");
        replies.sort_by_key(|r| r["seq"].as_u64().unwrap_or(0));
        let summary: Vec<(Value, Value, Value)> = replies
            .iter()
            .map(|r| {
                (
                    r["seq"].clone(),
                    r["type"].clone(),
                    r["task_id"]
                        .clone()
                        .as_u64()
                        .map_or(r["problem"]["status"].clone(), Value::from),
                )
            })
            .collect();
        assert_eq!(
            summary,
            vec![
                (Value::Null, json!("error"), json!(400)),
                (Value::Null, json!("error"), json!(422)),
                (json!(1), json!("decision"), json!(8)),
                (json!(3), json!("error"), json!(422)),
                (json!(4), json!("error"), json!(422)),
                (json!(6), json!("decision"), json!(8)),
            ],
            "window {window}"
        );
        let problem = &replies[3]["problem"];
        assert_eq!(problem["type"], "/problems/unknown-policy");
        assert!(
            replies[4]["problem"]["detail"]
                .as_str()
                .unwrap()
                .contains("unknown variant `subscribe`")
        );
    }
}

#[tokio::test]
async fn websocket_session_pings_and_closes_a_silent_peer() {
    let (state, _writer) = state(Limits::default()).await;
    let (_in_tx, mut out_rx, task) = spawn_session(state, 4, Duration::from_millis(20));
    task.await.unwrap();
    assert_eq!(out_rx.recv().await, Some(Frame::Ping(b"dcmrta".to_vec())));
    assert_eq!(out_rx.recv().await, Some(Frame::Close));
}

/// `openapi/openapi.json` is what the code describes; regenerate it with
/// `cargo run -p dcmrta -- serve --print-openapi > openapi/openapi.json`.
#[test]
fn committed_openapi_matches_the_code() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../openapi/openapi.json");
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    assert!(
        committed == super::openapi::json(),
        "{path} is out of date: run `cargo run -p dcmrta -- serve --print-openapi > openapi/openapi.json`"
    );
    let doc: Value = serde_json::from_str(&committed).unwrap();
    assert!(doc["openapi"].as_str().unwrap().starts_with("3.1"));
    for path in
        ["/v1/allocate", "/v1/allocate/batch", "/v1/layouts", "/v1/layouts/{name}", "/healthz"]
    {
        assert!(doc["paths"].get(path).is_some(), "{path} is documented");
    }
    // Client generators need one operationId per operation.
    let mut ids: Vec<&str> = doc["paths"]
        .as_object()
        .unwrap()
        .values()
        .flat_map(|ops| ops.as_object().unwrap().values())
        .map(|op| op["operationId"].as_str().expect("every operation has an operationId"))
        .collect();
    let operations = ids.len();
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids.len(), operations, "operationIds repeat: {ids:?}");
}

/// Issue 5: with every decision permit taken a request is shed with 503 `overloaded` at once
/// (no queueing), and a permit comes back when its decision ends.
#[tokio::test]
async fn overload_is_shed_with_503_and_permits_return() {
    let (state, _writer) = state(Limits { max_in_flight: 1, ..Limits::default() }).await;
    let held = Arc::clone(&state.in_flight).try_acquire_owned().unwrap();
    let app = app(state.clone());
    let r = post(&app, "/v1/allocate", &direct_body()).await;
    assert_problem(&r, 503, "overloaded", "1 decisions are already in flight", "shed");
    let mut batch = direct_body();
    batch.as_object_mut().unwrap().remove("free_robot");
    batch["free_robots"] = json!([1]);
    let r = post(&app, "/v1/allocate/batch", &batch).await;
    assert_problem(&r, 503, "overloaded", "already in flight", "shed batch");
    drop(held);
    let r = post(&app, "/v1/allocate", &direct_body()).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    assert_eq!(state.in_flight.available_permits(), 1, "the decision's permit came back");
}

/// A decision slower than the timeout is answered with 503 `timeout`.
#[tokio::test]
async fn slow_work_times_out_with_503() {
    let err = super::allocate::within(Duration::from_millis(20), std::future::pending::<()>())
        .await
        .unwrap_err();
    let p = err.problem();
    assert_eq!((p.status, p.kind.as_str()), (503, "/problems/timeout"));
    assert_eq!(p.detail, "the decision took longer than 20 ms");
    assert_eq!(super::allocate::within(Duration::from_secs(1), async { 7 }).await.unwrap(), 7);
}

// ---- Issue 6: experiments, outcomes, reports, readiness, metrics, request ids. ----

async fn admin(app: &Router, method: &str, uri: &str, auth: Option<&str>, body: &Value) -> Reply {
    let mut request =
        Request::builder().method(method).uri(uri).header(header::CONTENT_TYPE, "application/json");
    if let Some(a) = auth {
        request = request.header(header::AUTHORIZATION, a);
    }
    let body = if body.is_null() { Body::empty() } else { Body::from(body.to_string()) };
    let response = app.clone().oneshot(request.body(body).unwrap()).await.unwrap();
    let status = response.status();
    let content_type = response
        .headers()
        .get(header::CONTENT_TYPE)
        .map(|v| v.to_str().unwrap().to_owned())
        .unwrap_or_default();
    let bytes = axum::body::to_bytes(response.into_body(), usize::MAX).await.unwrap();
    let body = if bytes.is_empty() { Value::Null } else { serde_json::from_slice(&bytes).unwrap() };
    Reply { status, content_type, body }
}

fn bearer() -> String {
    format!("Bearer {TOKEN}")
}

fn two_arms(name: &str, unit: &str) -> Value {
    json!({"name": name, "unit": unit,
           "arms": [{"policy": "mpdm", "weight": 1}, {"policy": "rbts", "weight": 1}]})
}

/// An experiment request for robot `robot` among ten free-to-busy robots on `direct`.
fn experiment_body(experiment: &str, free: u64) -> Value {
    let robots: Vec<Value> = (1..=10).map(|i| robot(i, (i as u32) % 10, 0, 0.0)).collect();
    json!({
        "layout": "direct", "width": 10, "height": 10, "robots": robots,
        "queue": [task(7, (3, 4), (3, 0)), task(8, (1, 0), (1, 3))],
        "free_robot": free, "experiment": experiment
    })
}

#[tokio::test]
async fn experiments_are_created_listed_and_stopped_by_the_admin_only() {
    let (state, _writer) = state(Limits::default()).await;
    let app = app(state);
    let body = two_arms("ab1", "robot");
    let wrong = "Bearer nope".to_owned();
    for (auth, detail) in [
        (None, "missing Authorization"),
        (Some("Basic abc"), "malformed Authorization"),
        (Some("Bearer"), "malformed Authorization"),
        (Some(wrong.as_str()), "wrong admin token"),
    ] {
        let r = admin(&app, "POST", "/v1/experiments", auth, &body).await;
        assert_problem(&r, 401, "unauthorized", detail, &format!("create {auth:?}"));
        let r = admin(&app, "POST", "/v1/experiments/ab1/stop", auth, &Value::Null).await;
        assert_problem(&r, 401, "unauthorized", detail, &format!("stop {auth:?}"));
    }
    // Unauthorised callers learn nothing about the body either.
    let r = admin(&app, "POST", "/v1/experiments", None, &json!({"bad": 1})).await;
    assert_eq!(r.status, StatusCode::UNAUTHORIZED);
    let r = admin(&app, "POST", "/v1/experiments", Some(&bearer()), &body).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.body);
    assert_eq!(r.body["status"], "running");
    assert_eq!(r.body["min_outcomes"], 30);
    assert_eq!(r.body["arms"], body["arms"]);
    let r = admin(&app, "POST", "/v1/experiments", Some(&bearer()), &body).await;
    assert_problem(&r, 409, "conflict", "an experiment named 'ab1' exists already", "again");
    let cases = [
        (json!({"name": "x y", "unit": "robot", "arms": body["arms"]}), "invalid-experiment-name"),
        (json!({"name": "x", "unit": "robot", "arms": [{"policy": "mpdm"}]}), "invalid-arms"),
        (
            json!({"name": "x", "unit": "robot", "arms": [{"policy": "mpdm"}, {"policy": "mpdm"}]}),
            "invalid-arms",
        ),
        (
            json!({"name": "x", "unit": "robot", "arms": [{"policy": "mpdm"}, {"policy": "nope"}]}),
            "unknown-policy",
        ),
        (
            json!({"name": "x", "unit": "robot", "arms": [{"policy": "mpdm", "weight": 0}, {"policy": "rbts"}]}),
            "invalid-arms",
        ),
        (
            json!({"name": "x", "unit": "robot", "arms": body["arms"], "starts_at_ms": 10, "stops_at_ms": 5}),
            "invalid-time",
        ),
        (
            json!({"name": "x", "unit": "robot", "arms": body["arms"], "min_outcomes": 1}),
            "invalid-min-outcomes",
        ),
    ];
    for (bad, slug) in cases {
        let r = admin(&app, "POST", "/v1/experiments", Some(&bearer()), &bad).await;
        assert_problem(&r, 422, slug, "", &bad.to_string());
    }
    let r = admin(
        &app,
        "POST",
        "/v1/experiments",
        Some(&bearer()),
        &json!({"name": "x", "unit": "team", "arms": []}),
    )
    .await;
    assert_problem(&r, 422, "invalid-body", "unknown variant `team`", "unit");
    let r = admin(&app, "GET", "/v1/experiments", None, &Value::Null).await;
    assert_eq!(r.body["experiments"].as_array().unwrap().len(), 1, "{}", r.body);
    let r = admin(&app, "GET", "/v1/experiments/ab1", None, &Value::Null).await;
    assert_eq!((r.status, r.body["unit"].clone()), (StatusCode::OK, json!("robot")));
    let r = admin(&app, "GET", "/v1/experiments/nope", None, &Value::Null).await;
    assert_problem(&r, 404, "not-found", "no experiment named 'nope'", "get unknown");
    let r = admin(&app, "POST", "/v1/experiments/nope/stop", Some(&bearer()), &Value::Null).await;
    assert_problem(&r, 404, "not-found", "no experiment named 'nope'", "stop unknown");
    let r = post(&app, "/v1/allocate", &experiment_body("ab1", 3)).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    let r = admin(&app, "POST", "/v1/experiments/ab1/stop", Some(&bearer()), &Value::Null).await;
    assert_eq!((r.status, r.body["status"].clone()), (StatusCode::OK, json!("stopped")));
    let stopped_at = r.body["stopped_at_ms"].clone();
    let r = admin(&app, "POST", "/v1/experiments/ab1/stop", Some(&bearer()), &Value::Null).await;
    assert_eq!(r.body["stopped_at_ms"], stopped_at, "stopping twice keeps the first time");
    let r = post(&app, "/v1/allocate", &experiment_body("ab1", 3)).await;
    assert_problem(&r, 422, "experiment-not-running", "experiment 'ab1' is stopped", "stopped");
    // A scheduled experiment does not take requests yet.
    let later = json!(i64::MAX / 2);
    let scheduled = with(two_arms("later", "robot"), "starts_at_ms", later);
    let r = admin(&app, "POST", "/v1/experiments", Some(&bearer()), &scheduled).await;
    assert_eq!(r.body["status"], "scheduled", "{}", r.body);
    let r = post(&app, "/v1/allocate", &experiment_body("later", 3)).await;
    assert_problem(&r, 422, "experiment-not-running", "is scheduled", "scheduled");
}

#[tokio::test]
async fn requests_are_routed_to_arms_by_a_sticky_hash() {
    let (state, writer) = state(Limits::default()).await;
    let db = state.registry.db().clone();
    let app = app(state);
    for (name, unit) in [("by-robot", "robot"), ("by-fleet", "fleet"), ("by-request", "request")] {
        let r =
            admin(&app, "POST", "/v1/experiments", Some(&bearer()), &two_arms(name, unit)).await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.body);
    }
    let mut arms_seen = std::collections::HashSet::new();
    for robot in 1..=10u64 {
        let expected = ["mpdm", "rbts"][dcmrta_stats::arm_index(
            &[1, 1],
            dcmrta_stats::unit_hash("by-robot", &robot.to_string()),
        )];
        for _ in 0..2 {
            let r = post(&app, "/v1/allocate", &experiment_body("by-robot", robot)).await;
            assert_eq!(r.status, StatusCode::OK, "{}", r.body);
            assert_eq!(r.body["experiment"], "by-robot");
            assert_eq!(r.body["arm"], expected, "robot {robot}");
            assert_eq!(r.body["policy"], expected);
        }
        arms_seen.insert(expected);
    }
    assert_eq!(arms_seen.len(), 2, "ten robots reach both arms");
    // Fleet: the fleet id decides, whatever the robot.
    let r = post(&app, "/v1/allocate", &experiment_body("by-fleet", 1)).await;
    assert_problem(&r, 422, "missing-fleet", "needs a `fleet` id", "no fleet");
    let fleet_arm = |fleet: &str| {
        let app = app.clone();
        let fleet = fleet.to_owned();
        async move {
            let mut arms = std::collections::HashSet::new();
            for robot in 1..=10 {
                let body = with(experiment_body("by-fleet", robot), "fleet", json!(fleet));
                arms.insert(post(&app, "/v1/allocate", &body).await.body["arm"].clone());
            }
            arms
        }
    };
    assert_eq!(fleet_arm("warehouse-7").await.len(), 1);
    // Request: independent draws, both arms over 40 requests.
    let mut arms = std::collections::HashSet::new();
    for _ in 0..40 {
        arms.insert(
            post(&app, "/v1/allocate", &experiment_body("by-request", 1)).await.body["arm"].clone(),
        );
    }
    assert_eq!(arms.len(), 2);
    // Both, neither, unknown.
    let both = with(experiment_body("by-robot", 1), "policy", json!("mpdm"));
    assert_problem(
        &post(&app, "/v1/allocate", &both).await,
        422,
        "policy-or-experiment",
        "not both",
        "both",
    );
    let mut neither = experiment_body("by-robot", 1);
    neither.as_object_mut().unwrap().remove("experiment");
    assert_problem(
        &post(&app, "/v1/allocate", &neither).await,
        422,
        "policy-or-experiment",
        "missing field `policy`",
        "neither",
    );
    let r = post(&app, "/v1/allocate", &experiment_body("nope", 1)).await;
    assert_problem(&r, 422, "unknown-experiment", "no experiment named 'nope'", "unknown");
    // Batch: each free robot on its own arm.
    let mut batch = experiment_body("by-robot", 1);
    batch.as_object_mut().unwrap().remove("free_robot");
    batch["free_robots"] = json!([1, 2]);
    let r = post(&app, "/v1/allocate/batch", &batch).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    assert!(r.body["decisions"].as_array().unwrap().iter().all(|d| d["experiment"] == "by-robot"));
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
    let create = with(two_arms("rep", "request"), "min_outcomes", json!(5));
    let r = admin(&app, "POST", "/v1/experiments", Some(&bearer()), &create).await;
    assert_eq!(r.status, StatusCode::CREATED);
    let report = |app: Router| async move {
        admin(&app, "GET", "/v1/experiments/rep/report", None, &Value::Null).await
    };
    let r = report(app.clone()).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    assert!(r.body["verdict"].as_str().unwrap().starts_with("Not enough data"), "{}", r.body);
    // mpdm outcomes around 10 s, rbts around 5 s: a clear winner once both have 5.
    let mut counts = std::collections::HashMap::new();
    let mut first = None;
    for i in 0..60 {
        let d = post(&app, "/v1/allocate", &experiment_body("rep", 1)).await.body;
        let arm = d["arm"].as_str().unwrap().to_owned();
        let n = counts.entry(arm.clone()).or_insert(0);
        *n += 1;
        let ttd = if arm == "mpdm" { 10.0 } else { 5.0 } + f64::from(i % 3);
        let uri = format!("/v1/decisions/{}/outcome", d["decision_id"].as_str().unwrap());
        let r = post(&app, &uri, &json!({"ttd": ttd, "completion_s": 30.0})).await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.body);
        assert_eq!(
            (r.body["arm"].clone(), r.body["experiment"].clone()),
            (json!(arm), json!("rep"))
        );
        first.get_or_insert((uri, ttd));
    }
    let (uri, ttd) = first.unwrap();
    let r = post(&app, &uri, &json!({"ttd": ttd, "completion_s": 30.0})).await;
    assert_eq!(r.status, StatusCode::OK, "the same outcome again: {}", r.body);
    let r = post(&app, &uri, &json!({"ttd": ttd + 1.0})).await;
    assert_problem(&r, 409, "conflict", "already has a different outcome", "conflict");
    for (body, slug) in [
        (json!({"ttd": -1.0}), "invalid-number"),
        (json!({"ttd": "NaN"}), "invalid-body"),
        (json!({"ttd": 1.0, "extra": 1}), "invalid-body"),
        (json!({"ttd": 1.0, "completion_s": -3}), "invalid-number"),
    ] {
        assert_problem(&post(&app, &uri, &body).await, 422, slug, "", &body.to_string());
    }
    let unknown = format!("/v1/decisions/{}/outcome", uuid::Uuid::new_v4());
    let r = post(&app, &unknown, &json!({"ttd": 1.0})).await;
    assert_problem(&r, 404, "not-found", "no decision with id", "unknown id");
    let r = post(&app, "/v1/decisions/not-a-uuid/outcome", &json!({"ttd": 1.0})).await;
    assert_problem(&r, 404, "not-found", "no decision with id 'not-a-uuid'", "malformed id");
    let r = report(app.clone()).await;
    let b = &r.body;
    assert_eq!(b["arms"][0]["policy"], "mpdm");
    for (i, arm) in ["mpdm", "rbts"].iter().enumerate() {
        assert_eq!(b["arms"][i]["outcomes"], counts[*arm], "{b}");
        assert_eq!(b["arms"][i]["decisions"], counts[*arm], "{b}");
    }
    let c = &b["comparisons"][0];
    assert_eq!((c["control"].clone(), c["treatment"].clone()), (json!("mpdm"), json!("rbts")));
    let diff = c["difference"].as_f64().unwrap();
    assert!((diff + 5.0).abs() < 0.6, "{b}");
    assert!(c["p_value"].as_f64().unwrap() < 1e-6, "{b}");
    assert!(
        b["verdict"].as_str().unwrap().starts_with("rbts has a lower (better) mean TTD than mpdm"),
        "{b}"
    );
}

#[tokio::test]
async fn readiness_metrics_and_request_ids() {
    let (state, _writer) = state(Limits::default()).await;
    let app = app(state.clone());
    let r = call(&app, "GET", "/readyz", None, Body::empty()).await;
    assert_eq!((r.status, r.body["status"].clone()), (StatusCode::OK, json!("ready")));
    post(&app, "/v1/allocate", &direct_body()).await;
    post(&app, "/v1/allocate", &json!({})).await;
    call(&app, "GET", "/nowhere", None, Body::empty()).await;
    let response = app
        .clone()
        .oneshot(
            Request::builder()
                .uri("/metrics")
                .header("x-request-id", "abc-123")
                .body(Body::empty())
                .unwrap(),
        )
        .await
        .unwrap();
    assert_eq!(response.headers()["x-request-id"], "abc-123", "echoed");
    let bytes = axum::body::to_bytes(response.into_body(), usize::MAX).await.unwrap();
    let text = String::from_utf8(bytes.to_vec()).unwrap();
    for line in [
        "dcmrta_http_requests_total{route=\"/v1/allocate\",status=\"200\"} 1",
        "dcmrta_http_requests_total{route=\"/v1/allocate\",status=\"422\"} 1",
        "dcmrta_http_requests_total{route=\"unmatched\",status=\"404\"} 1",
        "dcmrta_decision_seconds_count{policy=\"mpdm\"} 1",
        "dcmrta_decision_seconds_bucket{policy=\"mpdm\",le=\"+Inf\"} 1",
        "dcmrta_ws_sessions 0",
        "dcmrta_decision_log_refused_total 0",
        "# TYPE dcmrta_db_errors_total counter",
    ] {
        assert!(text.lines().any(|l| l == line), "missing {line:?} in\n{text}");
    }
    // Without a usable id one is generated (a UUID).
    let response = app
        .clone()
        .oneshot(
            Request::builder()
                .uri("/healthz")
                .header("x-request-id", "")
                .body(Body::empty())
                .unwrap(),
        )
        .await
        .unwrap();
    let id = response.headers()["x-request-id"].to_str().unwrap();
    assert!(uuid::Uuid::parse_str(id).is_ok(), "{id}");
    state.registry.db().close().await;
    let r = call(&app, "GET", "/readyz", None, Body::empty()).await;
    assert_problem(&r, 503, "unavailable", "not ready: the database does not answer", "down");
}

#[tokio::test]
async fn websocket_reports_outcomes() {
    let (state, _writer) = state(Limits::default()).await;
    let decision =
        super::allocate::allocate_one(&state, &serde_json::from_value(direct_body()).unwrap())
            .await
            .unwrap();
    let id = decision.decision_id.clone();
    let msg = |seq: u64, v: Value| {
        let mut v = v;
        v["seq"] = json!(seq);
        v["type"] = json!("outcome");
        Frame::Text(v.to_string())
    };
    let replies = ws_run(
        state,
        vec![
            msg(1, json!({"decision_id": id, "ttd": 2.5})),
            msg(2, json!({"decision_id": id, "ttd": 2.5})),
            msg(3, json!({"decision_id": id, "ttd": 3.5})),
            msg(4, json!({"decision_id": 5, "ttd": 3.5})),
        ],
        1,
    )
    .await;
    let texts: Vec<Value> = replies
        .iter()
        .filter_map(|f| match f {
            Frame::Text(t) => Some(serde_json::from_str(t).unwrap()),
            _ => None,
        })
        .collect();
    assert_eq!(texts.len(), 4, "{texts:?}");
    assert_eq!(
        (texts[0]["type"].clone(), texts[0]["created"].clone()),
        (json!("outcome"), json!(true))
    );
    assert_eq!(texts[1]["created"], false);
    assert_eq!(texts[2]["problem"]["status"], 409);
    assert_eq!(texts[3]["problem"]["status"], 422);
}

/// Mutations for the property test: values that are wrong in every way a client can be wrong.
fn nasty_values(rng: &mut rand_chacha::ChaCha8Rng) -> Value {
    use rand::Rng;
    let deep = |n: usize| {
        let mut v = json!(1);
        for _ in 0..n {
            v = json!([v]);
        }
        v
    };
    match rng.random_range(0..16) {
        0 => json!("NaN"),
        1 => json!("Infinity"),
        2 => json!(-1),
        3 => json!(u64::MAX),
        4 => json!(i64::MIN),
        5 => json!(1e300),
        6 => json!("ロボット🤖\u{0}\u{202e}"),
        7 => Value::Null,
        8 => json!([]),
        9 => json!({}),
        10 => deep(rng.random_range(1..200)),
        11 => json!(true),
        12 => json!("x".repeat(rng.random_range(0..5000))),
        13 => json!(-0.0),
        14 => json!(4_294_967_296_u64),
        _ => json!(rng.random::<u32>()),
    }
}

/// Replaces a random node of `v` (an object field or array element, at any depth) with a
/// nasty value, or deletes it.
fn mutate(v: &mut Value, rng: &mut rand_chacha::ChaCha8Rng) {
    use rand::Rng;
    match v {
        Value::Object(map) if !map.is_empty() => {
            let keys: Vec<String> = map.keys().cloned().collect();
            let key = &keys[rng.random_range(0..keys.len())];
            match rng.random_range(0..4) {
                0 => {
                    map.remove(key);
                }
                1 => {
                    map.insert(format!("{key}_extra"), nasty_values(rng));
                }
                2 => mutate(map.get_mut(key).unwrap(), rng),
                _ => {
                    map.insert(key.clone(), nasty_values(rng));
                }
            }
        }
        Value::Array(items) if !items.is_empty() => {
            let i = rng.random_range(0..items.len());
            if rng.random_bool(0.5) {
                mutate(&mut items[i], rng)
            } else {
                items[i] = nasty_values(rng)
            }
        }
        other => *other = nasty_values(rng),
    }
}

/// Issue 6: random and mutated bodies on every JSON endpoint never produce a 5xx or a panic;
/// every refusal is a problem-details object.
#[tokio::test]
async fn fuzzed_json_bodies_are_never_a_server_error() {
    use rand::{Rng, SeedableRng};
    let limits = Limits { outcome_wait: Duration::ZERO, ..Limits::default() };
    let (state, _writer) = state(limits).await;
    let app = app(state);
    let r = admin(&app, "POST", "/v1/experiments", Some(&bearer()), &two_arms("fz", "fleet")).await;
    assert_eq!(r.status, StatusCode::CREATED);
    let decision = post(&app, "/v1/allocate", &direct_body()).await.body;
    let outcome_uri =
        format!("/v1/decisions/{}/outcome", decision["decision_id"].as_str().unwrap());
    let mut batch = with(direct_body(), "free_robots", json!([1]));
    batch.as_object_mut().unwrap().remove("free_robot");
    let seeds: [(&str, Value); 5] = [
        ("/v1/allocate", direct_body()),
        (
            "/v1/allocate",
            with(with(experiment_body("fz", 1), "fleet", json!("f")), "layout", json!("A")),
        ),
        ("/v1/allocate/batch", batch),
        ("/v1/experiments", two_arms("fz2", "robot")),
        (outcome_uri.as_str(), json!({"ttd": 1.0, "completion_s": 2.0})),
    ];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
    let mut statuses = std::collections::BTreeMap::new();
    for i in 0..600 {
        let (uri, seed) = &seeds[i % seeds.len()];
        let mut body = seed.clone();
        for _ in 0..rng.random_range(1..4) {
            mutate(&mut body, &mut rng);
        }
        let text = match rng.random_range(0..10) {
            // Truncated, or raw garbage.
            0 => {
                let t = body.to_string().into_bytes();
                String::from_utf8_lossy(&t[..rng.random_range(0..t.len())]).into_owned()
            }
            1 => String::from_utf8_lossy(&(0..64).map(|_| rng.random::<u8>()).collect::<Vec<_>>())
                .into_owned(),
            2 => format!("{}{}", "[".repeat(100_000), "]".repeat(100_000)),
            3 => body.to_string().replace("1.0", "1e999"),
            _ => body.to_string(),
        };
        let request = Request::builder()
            .method("POST")
            .uri(*uri)
            .header(header::CONTENT_TYPE, "application/json")
            .header(header::AUTHORIZATION, bearer())
            .body(Body::from(text.clone()))
            .unwrap();
        let response = app.clone().oneshot(request).await.unwrap();
        let status = response.status();
        let bytes = axum::body::to_bytes(response.into_body(), usize::MAX).await.unwrap();
        assert!(
            status.as_u16() < 500,
            "{uri} {text:.300}: {status} {}",
            String::from_utf8_lossy(&bytes)
        );
        if status.as_u16() >= 400 {
            let p: Value = serde_json::from_slice(&bytes).unwrap();
            assert_eq!(p["status"], status.as_u16(), "{text:.300}");
        }
        *statuses.entry(status.as_u16()).or_insert(0) += 1;
    }
    // The mutations reach deep enough to be refused for many reasons, and some still pass.
    assert!(statuses.len() >= 4, "{statuses:?}");
}

/// Issue 6: garbage WebSocket frames are answered with errors and never end the session
/// early or panic; the last good request is still answered.
#[tokio::test]
async fn fuzzed_websocket_frames_are_answered_with_errors() {
    use rand::{Rng, SeedableRng};
    let (state, _writer) = state(Limits::default()).await;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut good = direct_body();
    good["type"] = json!("allocate");
    let mut frames = Vec::new();
    for seq in 0..50u64 {
        let frame = match rng.random_range(0..6) {
            0 => Frame::Binary((0..rng.random_range(0..2000)).map(|_| rng.random()).collect()),
            1 => Frame::Text("\u{feff}garbage ✗".repeat(rng.random_range(1..100))),
            2 => Frame::Text(format!("{}1{}", "{\"a\":[".repeat(5000), "]}".repeat(5000))),
            3 => Frame::Ping(vec![1, 2, 3]),
            _ => {
                let mut m = with(good.clone(), "seq", json!(seq));
                mutate(&mut m, &mut rng);
                Frame::Text(m.to_string())
            }
        };
        frames.push(frame);
    }
    frames.push(Frame::Text(with(good.clone(), "seq", json!(999)).to_string()));
    let out = ws_run(state, frames, 4).await;
    assert_eq!(out.last(), Some(&Frame::Close));
    let replies: Vec<Value> = out
        .iter()
        .filter_map(|f| match f {
            Frame::Text(t) => Some(serde_json::from_str(t).unwrap()),
            _ => None,
        })
        .collect();
    for r in &replies {
        if r["type"] == "error" {
            assert!(r["problem"]["status"].as_u64().unwrap() < 500, "{r}");
        }
    }
    assert!(replies.iter().any(|r| r["seq"] == 999 && r["type"] == "decision"), "{replies:?}");
}

/// Issue 5: with a client token, allocation (HTTP, batch, WebSocket) and outcomes need it or
/// the admin token; everything else stays as it was.
#[tokio::test]
async fn a_client_token_guards_allocation_and_outcomes_only() {
    let (state, _writer) = state(Limits::default()).await;
    let app = app(state.with_client_token(Some(Arc::from("client-secret"))));
    let body = Body::from(direct_body().to_string());
    let r = call(&app, "POST", "/v1/allocate", None, body).await;
    assert_problem(&r, 401, "unauthorized", "requires the client token", "no token");
    for (auth, ok) in [
        ("Bearer wrong", false),
        ("Bearer client-secret-and-more", false),
        ("Basic Y2xpZW50", false),
        ("Bearer client-secret", true),
        ("Bearer s3cret-token", true),
    ] {
        let body = Body::from(direct_body().to_string());
        let r = call(&app, "POST", "/v1/allocate", Some(auth), body).await;
        if ok {
            assert_eq!(r.status, StatusCode::OK, "{auth}: {}", r.body);
        } else {
            assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{auth}: {}", r.body);
        }
    }
    let batch = with(direct_body(), "free_robots", json!([1]));
    let r = post(&app, "/v1/allocate/batch", &batch).await;
    assert_problem(&r, 401, "unauthorized", "client token", "batch");
    let outcome = format!("/v1/decisions/{}/outcome", uuid::Uuid::new_v4());
    let r = post(&app, &outcome, &json!({"ttd": 1.0})).await;
    assert_problem(&r, 401, "unauthorized", "client token", "outcome");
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
        let r = app.clone().oneshot(Request::get(open).body(Body::empty()).unwrap()).await;
        assert_eq!(r.unwrap().status(), StatusCode::OK, "{open}");
    }
}

async fn get_raw(app: &Router, uri: &str) -> (StatusCode, String, String) {
    let response = app.clone().oneshot(Request::get(uri).body(Body::empty()).unwrap()).await;
    let response = response.unwrap();
    let status = response.status();
    let header_of =
        |h| response.headers().get(h).map(|v: &header::HeaderValue| v.to_str().unwrap().to_owned());
    let kind = header_of(header::CONTENT_TYPE).or(header_of(header::LOCATION)).unwrap_or_default();
    let bytes = axum::body::to_bytes(response.into_body(), usize::MAX).await.unwrap();
    (status, kind, String::from_utf8_lossy(&bytes).into_owned())
}

/// Issue 5: the API page is served from the binary: every file it loads is a relative URL
/// the service answers, and it reads the description from /openapi.json.
#[tokio::test]
async fn the_api_page_is_served_offline() {
    let (state, _writer) = state(Limits::default()).await;
    let app = app(state);
    let (status, location, _) = get_raw(&app, "/docs").await;
    assert_eq!((status.as_u16(), location.as_str()), (303, "/docs/"));
    let (status, kind, html) = get_raw(&app, "/docs/").await;
    assert_eq!(status, StatusCode::OK);
    assert!(kind.starts_with("text/html"), "{kind}");
    let mut assets = Vec::new();
    for attribute in ["src=\"", "href=\""] {
        for (at, _) in html.match_indices(attribute) {
            let rest = &html[at + attribute.len()..];
            assets.push(rest[..rest.find('"').unwrap()].to_owned());
        }
    }
    assert!(assets.iter().any(|a| a.ends_with("swagger-ui-bundle.js")), "{assets:?}");
    for asset in &assets {
        assert!(!asset.contains("//"), "{asset} is not served by the service");
        let path = format!("/docs/{}", asset.trim_start_matches("./"));
        let (status, _, _) = get_raw(&app, &path).await;
        assert_eq!(status, StatusCode::OK, "{path}");
    }
    let (_, _, init) = get_raw(&app, "/docs/swagger-initializer.js").await;
    assert!(init.contains("\"url\": \"/openapi.json\""), "{init}");
}

/// Issue 5: at shutdown a session answers what it has read, then closes with 1001 while the
/// peer is still connected; a session opened after the stop closes at once.
#[tokio::test]
async fn websocket_sessions_drain_at_shutdown() {
    let limits = Limits { outcome_wait: Duration::from_millis(600), ..Limits::default() };
    let (state, _writer) = state(limits).await;
    let (in_tx, mut out_rx, task) = spawn_session(state.clone(), 4, Duration::from_secs(60));
    let mut decide = direct_body();
    decide["seq"] = json!(1);
    decide["type"] = json!("allocate");
    in_tx.send(Ok(Frame::Text(decide.to_string()))).await.unwrap();
    let Some(Frame::Text(first)) = out_rx.recv().await else { panic!("no answer") };
    assert_eq!(serde_json::from_str::<Value>(&first).unwrap()["type"], "decision");
    assert_eq!(state.drain.open(), 1);
    // An outcome for an unknown decision waits `outcome_wait` before its 404: in flight when
    // the stop comes.
    let waiting = json!({"seq": 2, "type": "outcome", "decision_id": uuid::Uuid::new_v4().to_string(), "ttd": 1.0});
    in_tx.send(Ok(Frame::Text(waiting.to_string()))).await.unwrap();
    tokio::time::sleep(Duration::from_millis(200)).await;
    state.drain.stop();
    let closed = tokio::time::timeout(Duration::from_secs(5), task).await;
    assert!(closed.is_ok(), "the session did not close at the stop");
    let mut out = Vec::new();
    while let Ok(f) = out_rx.try_recv() {
        out.push(f);
    }
    assert_eq!(out.len(), 2, "{out:?}");
    let Frame::Text(second) = &out[0] else { panic!("{out:?}") };
    let second: Value = serde_json::from_str(second).unwrap();
    assert_eq!(
        (second["seq"].clone(), second["problem"]["status"].clone()),
        (json!(2), json!(404))
    );
    assert_eq!(out[1], Frame::GoingAway);
    assert_eq!(state.drain.finish(Duration::from_secs(1)).await, 0);
    // The peer is still there, but nothing more is read.
    assert!(in_tx.send(Ok(Frame::Text(decide.to_string()))).await.is_err() || in_tx.is_closed());
    let (late_tx, mut out_rx, task) = spawn_session(state, 4, Duration::from_secs(60));
    // Queued before the session first runs (the test runtime has one thread), yet not read.
    let _ = late_tx.send(Ok(Frame::Text(decide.to_string()))).await;
    task.await.unwrap();
    assert_eq!(out_rx.recv().await, Some(Frame::GoingAway));
    assert_eq!(out_rx.recv().await, None, "a session opened after the stop answered");
    drop(late_tx);
}

/// `Drain::finish` gives up after its timeout and reports the sessions still open.
#[tokio::test]
async fn drain_finish_reports_sessions_that_stay_open() {
    let drain = Arc::new(super::Drain::default());
    let (guard, mut stopping) = drain.session();
    drain.stop();
    assert!(stopping.changed().await.is_ok() && *stopping.borrow());
    assert_eq!(drain.finish(Duration::from_millis(50)).await, 1);
    let waiter = {
        let drain = Arc::clone(&drain);
        tokio::spawn(async move { drain.finish(Duration::from_secs(5)).await })
    };
    tokio::time::sleep(Duration::from_millis(20)).await;
    drop(guard);
    assert_eq!(waiter.await.unwrap(), 0);
}

/// `direct:WxH` and `gen:WxH` in requests mean what they mean on the CLI; a bad one is a 422
/// with the layout crate's own message.
#[tokio::test]
async fn parametric_layout_names_are_accepted_in_requests() {
    let (state, _writer) = state(Limits::default()).await;
    let app = app(state);
    let direct = with(direct_body(), "layout", json!("direct:10x10"));
    let direct = with(with(direct, "width", Value::Null), "height", Value::Null);
    let r = post(&app, "/v1/allocate", &direct).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    let plain = post(&app, "/v1/allocate", &direct_body()).await;
    assert_eq!(
        (r.body["task_id"].clone(), r.body["distances"].clone()),
        (plain.body["task_id"].clone(), plain.body["distances"].clone())
    );
    let generated = dcmrta_layout::builtin("gen:32x24").unwrap();
    let free: Vec<Cell> = generated.main_area().into_iter().step_by(7).take(4).collect();
    let point = |c: Cell| json!({"x": c.x, "y": c.y});
    let body = json!({
        "layout": "gen:32x24", "policy": "mpdm", "free_robot": 1,
        "robots": [{"id": 1, "position": point(free[0]), "remaining_time": 0}],
        "queue": [{"id": 5, "origin": point(free[1]), "destination": point(free[2])},
                  {"id": 6, "origin": point(free[3]), "destination": point(free[0])}],
    });
    let r = post(&app, "/v1/allocate", &body).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    let r = post(&app, "/v1/allocate", &with(body.clone(), "layout", json!("gen:3x"))).await;
    assert_problem(&r, 422, "unknown-layout", "gen:WxH", "bad gen name");
    let huge = with(with(direct_body(), "layout", json!("direct:9000x9000")), "width", Value::Null);
    let r = post(&app, "/v1/allocate", &with(huge, "height", Value::Null)).await;
    assert_eq!(r.status.as_u16(), 422, "{}", r.body);
}

/// A WebSocket allocation is read in one typed pass with every field of the body, and answered
/// as the same body over HTTP is; errors keep the message's `seq`.
#[tokio::test]
async fn websocket_messages_carry_every_field_and_answer_as_http() {
    let (state, _writer) = state(Limits::default()).await;
    // Every field of the body, set, comes through the message.
    let full: dcmrta_api::AllocateBody = serde_json::from_value(with(
        with(
            with(with(direct_body(), "experiment", json!("e")), "fleet", json!("f")),
            "seed",
            json!(3),
        ),
        "width",
        json!(12),
    ))
    .unwrap();
    let mut full_message = serde_json::to_value(&full).unwrap();
    full_message["seq"] = json!(4);
    full_message["type"] = json!("allocate");
    assert_eq!(
        dcmrta_api::ClientMessage::parse(&full_message.to_string()),
        Ok(dcmrta_api::ClientMessage::Allocate { seq: 4, body: Box::new(full) })
    );
    let mut message = direct_body();
    message["seq"] = json!(9);
    message["type"] = json!("allocate");
    let text = message.to_string();
    let reply: Value = serde_json::from_str(&super::ws::answer(&state, &text).await).unwrap();
    assert_eq!((reply["seq"].clone(), reply["type"].clone()), (json!(9), json!("decision")));
    let app = app(state.clone());
    let http = post(&app, "/v1/allocate", &direct_body()).await;
    assert_eq!(
        (reply["task_id"].clone(), reply["distances"].clone()),
        (http.body["task_id"].clone(), http.body["distances"].clone())
    );
    assert_eq!(reply["task_id"], 8);
    // A repeated key is refused, under the message's number when it can be read.
    let repeated = text.replacen('{', "{\"policy\":\"rbts\",", 1);
    let reply: Value = serde_json::from_str(&super::ws::answer(&state, &repeated).await).unwrap();
    assert_eq!((reply["seq"].clone(), reply["type"].clone()), (json!(9), json!("error")));
    assert!(reply["problem"]["detail"].as_str().unwrap().contains("duplicate field"), "{reply}");
    let bad = text.replacen("\"free_robot\":1", "\"free_robot\":77", 1);
    let reply: Value = serde_json::from_str(&super::ws::answer(&state, &bad).await).unwrap();
    assert_eq!((reply["seq"].clone(), reply["type"].clone()), (json!(9), json!("error")));
    assert_eq!(reply["problem"]["status"], 422, "{reply}");
}

/// A body that sends its first ten bytes and then nothing, never ending.
fn stalled_body() -> Body {
    use futures_util::StreamExt;
    let first = futures_util::stream::iter([Ok::<_, std::io::Error>(
        axum::body::Bytes::from_static(b"{\"layout\":"),
    )]);
    Body::from_stream(first.chain(futures_util::stream::pending()))
}

/// A body that does not arrive in full within the body timeout is answered 408 as a problem,
/// on the JSON routes and on the layout and policy uploads, which read their bodies themselves.
#[tokio::test]
async fn a_stalled_body_is_answered_408_after_the_body_timeout() {
    let limits = Limits { body_timeout: Duration::from_millis(200), ..Limits::default() };
    let (state, _writer) = state(limits).await;
    let app = app(state);
    let bearer = bearer();
    let cases = [
        ("POST", "/v1/allocate", None),
        ("POST", "/v1/experiments", Some(bearer.as_str())),
        ("PUT", "/v1/layouts/slow", Some(bearer.as_str())),
        ("PUT", "/v1/policies/slow", Some(bearer.as_str())),
    ];
    for (method, uri, auth) in cases {
        let reply = tokio::time::timeout(
            Duration::from_secs(10),
            call(&app, method, uri, auth, stalled_body()),
        )
        .await
        .unwrap_or_else(|_| panic!("{method} {uri}: no answer"));
        assert_problem(&reply, 408, "body-timeout", "within 200 ms", &format!("{method} {uri}"));
    }
    // A body that arrives in time is unaffected.
    let r = post(&app, "/v1/allocate", &direct_body()).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
}
