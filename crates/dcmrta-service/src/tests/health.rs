//! `/healthz`, `/readyz`, `/metrics`, request ids, `/openapi.json` and the API page `/docs`.

use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use dcmrta_api::{ProblemKind, Ready};
use serde_json::{Value, json};

use super::support::*;
use crate::{Limits, app};

/// `openapi/openapi.json` (at the workspace root) is what the code describes; regenerate it
/// with `cargo run -p dcmrta -- serve --print-openapi > openapi/openapi.json`.
#[test]
fn committed_openapi_matches_the_code() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../openapi/openapi.json");
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    assert!(
        committed == crate::openapi::json(),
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

#[tokio::test]
async fn readiness_metrics_and_request_ids() {
    let (state, _writer) = state(Limits::default()).await;
    let app = app(state.clone());
    let r = get(&app, "/readyz").await;
    assert_eq!((r.status, r.json::<Ready>().status.as_str()), (StatusCode::OK, "ready"));
    post(&app, "/v1/allocate", &direct_body()).await;
    post(&app, "/v1/allocate", &json!({})).await;
    get(&app, "/nowhere").await;
    let request = |uri: &str, id: &str| {
        Request::builder().uri(uri).header("x-request-id", id).body(Body::empty()).unwrap()
    };
    let r = send(&app, request("/metrics", "abc-123")).await;
    assert_eq!(r.headers["x-request-id"], "abc-123", "echoed");
    let text = r.text();
    for line in [
        "dcmrta_http_requests_total{route=\"/v1/allocate\",status=\"200\"} 1",
        "dcmrta_http_requests_total{route=\"/v1/allocate\",status=\"422\"} 1",
        "dcmrta_http_requests_total{route=\"unmatched\",status=\"404\"} 1",
        "dcmrta_decision_seconds_count{policy=\"mpdm\"} 1",
        "dcmrta_decision_seconds_bucket{le=\"+Inf\",policy=\"mpdm\"} 1",
        "# HELP dcmrta_decision_log_pending Decisions in the log buffer, not yet written.",
        "dcmrta_ws_sessions 0",
        "dcmrta_decision_log_refused_total 0",
        "# TYPE dcmrta_db_errors counter",
        "dcmrta_ws_sessions_opened_total 0",
        "# EOF",
    ] {
        assert!(text.lines().any(|l| l == line), "missing {line:?} in\n{text}");
    }
    // Without a usable id one is generated (a UUID).
    let r = send(&app, request("/healthz", "")).await;
    let id = r.headers["x-request-id"].to_str().unwrap();
    assert!(uuid::Uuid::parse_str(id).is_ok(), "{id}");
    state.registry.db().close().await;
    let r = get(&app, "/readyz").await;
    let detail = "not ready: the database does not answer";
    assert_problem(&r, 503, ProblemKind::Unavailable, detail, "down");
}

/// The API page is served from the binary: every file it loads is a relative URL the service
/// answers, and it reads the description from /openapi.json.
#[tokio::test]
async fn the_api_page_is_served_offline() {
    let (app, _writer) = default_app().await;
    let r = get(&app, "/docs").await;
    let location = r.headers[header::LOCATION].to_str().unwrap();
    assert_eq!((r.status.as_u16(), location), (303, "/docs/"));
    let r = get(&app, "/docs/").await;
    assert_eq!(r.status, StatusCode::OK);
    assert!(r.content_type.starts_with("text/html"), "{}", r.content_type);
    let html = r.text();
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
        assert_eq!(get(&app, &path).await.status, StatusCode::OK, "{path}");
    }
    let init = get(&app, "/docs/swagger-initializer.js").await.text();
    assert!(init.contains("\"url\": \"/openapi.json\""), "{init}");
}
