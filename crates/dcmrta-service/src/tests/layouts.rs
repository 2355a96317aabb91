//! `/v1/layouts`: the layout registry (writes by the admin only, built-ins fixed) and the
//! layout names requests may use (`direct:WxH`, `gen:WxH`).

use axum::body::Body;
use axum::http::StatusCode;
use dcmrta_api::{AllocateBody, Decision, LayoutDetail, LayoutInfo, LayoutList, ProblemKind};
use dcmrta_layout::Cell;

use super::support::*;
use crate::{Limits, app};

#[tokio::test]
async fn layout_registry_round_trip_and_admin_auth() {
    let limits = Limits { max_layout_bytes: 2000, ..Limits::default() };
    let (state, _writer) = state(limits).await;
    let app = app(state);
    let bearer = bearer();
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
            ProblemKind::Unauthorized,
            detail,
            "put auth",
        );
        let r = call(&app, "DELETE", "/v1/layouts/island", *auth, Body::empty()).await;
        assert_problem(&r, 401, ProblemKind::Unauthorized, detail, "delete auth");
    }
    let created = put("island", Some(&bearer), ISLAND_MAP).await;
    assert_eq!(created.status, StatusCode::CREATED, "{created}");
    let created: LayoutInfo = created.json();
    assert_eq!(created.name, "island");
    assert_eq!(created.width, 5);
    let replaced = put("island", Some(&bearer), ISLAND_MAP).await;
    assert_eq!(replaced.status, StatusCode::OK);
    assert_ne!(replaced.json::<LayoutInfo>().revision, created.revision);

    let got = get(&app, "/v1/layouts/island").await;
    assert_eq!(got.status, StatusCode::OK);
    let got: LayoutDetail = got.json();
    assert_eq!(got.grid, "...#.\n...#.\n...#.\n");
    assert_eq!(got.main_area_cells, 9);
    assert!(!got.info.builtin);
    let a: LayoutDetail = get(&app, "/v1/layouts/A").await.json();
    assert_eq!((a.info.builtin, a.info.width), (true, 64));

    let list: LayoutList = get(&app, "/v1/layouts").await.json();
    let names: Vec<&str> = list.layouts.iter().map(|l| l.name.as_str()).collect();
    let mut expected: Vec<&str> = dcmrta_layout::BUILTIN_NAMES.to_vec();
    expected.push("island");
    assert_eq!(names, expected);

    let bad: Vec<(&str, String, u16, ProblemKind, &str)> = vec![
        (
            "A",
            ISLAND_MAP.to_owned(),
            409,
            ProblemKind::Conflict,
            "'A' is a built-in layout; built-ins cannot be replaced or deleted",
        ),
        ("direct:8x8", ISLAND_MAP.to_owned(), 409, ProblemKind::Conflict, "built-in"),
        (
            "bad name!",
            ISLAND_MAP.to_owned(),
            422,
            ProblemKind::InvalidLayoutName,
            "must be 1 to 64 letters, digits",
        ),
        (
            "syntax",
            "type octile\nheight 2\nwidth 2\nmap\n.x\n..\n".to_owned(),
            400,
            ProblemKind::LayoutSyntax,
            "<request body>:5:2: unknown symbol 'x'",
        ),
        (
            "unknown-format",
            "hello\n".to_owned(),
            400,
            ProblemKind::LayoutSyntax,
            "<request body>:1:1:",
        ),
        (
            "no-free-cell",
            "type octile\nheight 1\nwidth 2\nmap\n@@\n".to_owned(),
            422,
            ProblemKind::InvalidLayout,
            "layout has no free cell",
        ),
        (
            "too-large",
            format!("{ISLAND_MAP}{}", " ".repeat(3000)),
            413,
            ProblemKind::TooLarge,
            "the layout is larger than the limit of 2000 bytes",
        ),
    ];
    for (name, text, status, kind, detail) in bad {
        let r = put(&name.replace(' ', "%20").replace('!', "%21"), Some(&bearer), &text).await;
        assert_problem(&r, status, kind, detail, name);
    }
    let r = delete(&app, "/v1/layouts/A").await;
    assert_problem(&r, 409, ProblemKind::Conflict, "built-in", "delete built-in");
    let r = delete(&app, "/v1/layouts/island").await;
    assert_eq!(r.status, StatusCode::NO_CONTENT);
    let r = delete(&app, "/v1/layouts/island").await;
    let detail = "no registered layout named 'island'";
    assert_problem(&r, 404, ProblemKind::NotFound, detail, "delete twice");
    let r = get(&app, "/v1/layouts/island").await;
    assert_problem(&r, 404, ProblemKind::NotFound, "no layout named 'island'", "get deleted");
}

#[tokio::test]
async fn writes_are_refused_without_a_configured_token() {
    let (state, _writer) = state(Limits::default()).await;
    let state = state.with_admin_token(None);
    let r =
        call(&app(state), "PUT", "/v1/layouts/x", Some(&bearer()), Body::from(ISLAND_MAP)).await;
    assert_problem(
        &r,
        401,
        ProblemKind::Unauthorized,
        "PUT /v1/layouts/x is disabled: the server has no admin token",
        "no token",
    );
    // Every admin endpoint names itself, not the layouts.
    let (other, _other_writer) = super::support::state(Limits::default()).await;
    let other = other.with_admin_token(None);
    let r = post(&app(other), "/v1/experiments", &two_arms("e", dcmrta_api::Unit::Robot)).await;
    assert_problem(
        &r,
        401,
        ProblemKind::Unauthorized,
        "POST /v1/experiments is disabled: the server has no admin token",
        "experiments without a token",
    );
}

/// `direct:WxH` and `gen:WxH` in requests mean what they mean on the CLI; a bad one is a 422
/// with the layout crate's own message.
#[tokio::test]
async fn parametric_layout_names_are_accepted_in_requests() {
    let (app, _writer) = default_app().await;
    let direct = AllocateBody {
        layout: "direct:10x10".to_owned(),
        width: None,
        height: None,
        ..direct_body()
    };
    let r = post(&app, "/v1/allocate", &direct).await;
    assert_eq!(r.status, StatusCode::OK, "{r}");
    let r: Decision = r.json();
    let plain: Decision = post(&app, "/v1/allocate", &direct_body()).await.json();
    assert_eq!((r.task_id, &r.distances), (plain.task_id, &plain.distances));
    let generated = dcmrta_layout::builtin("gen:32x24").unwrap();
    let free: Vec<Cell> = generated.main_area().into_iter().step_by(7).take(4).collect();
    let cell = |i: usize| (free[i].x, free[i].y);
    let body = AllocateBody {
        layout: "gen:32x24".to_owned(),
        width: None,
        height: None,
        robots: vec![robot(1, free[0].x, free[0].y, 0.0)],
        queue: vec![task(5, cell(1), cell(2)), task(6, cell(3), cell(0))],
        ..direct_body()
    };
    let r = post(&app, "/v1/allocate", &body).await;
    assert_eq!(r.status, StatusCode::OK, "{r}");
    let bad_gen = AllocateBody { layout: "gen:3x".to_owned(), ..body };
    let r = post(&app, "/v1/allocate", &bad_gen).await;
    assert_problem(&r, 422, ProblemKind::UnknownLayout, "gen:WxH", "bad gen name");
    let huge = AllocateBody { layout: "direct:9000x9000".to_owned(), ..direct };
    let r = post(&app, "/v1/allocate", &huge).await;
    assert_eq!(r.status.as_u16(), 422, "{r}");
}
