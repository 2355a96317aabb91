//! Request telemetry: every request gets an id (echoed in `x-request-id`, on every log line of
//! the request) and is counted by route and status in the state's
//! [`Metrics`](crate::metrics::Metrics); `GET /metrics`
//! serves them.

use std::time::Instant;

use axum::extract::{MatchedPath, Request, State};
use axum::http::{HeaderName, HeaderValue, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use tracing::Instrument;

use crate::state::AppState;

/// The request-id header.
pub static REQUEST_ID: HeaderName = HeaderName::from_static("x-request-id");

/// The client's request id if it is usable (1–128 visible ASCII characters), else a new UUID.
fn request_id(request: &Request) -> HeaderValue {
    request
        .headers()
        .get(&REQUEST_ID)
        .filter(|v| {
            let b = v.as_bytes();
            !b.is_empty() && b.len() <= 128 && b.iter().all(|c| c.is_ascii_graphic())
        })
        .cloned()
        .unwrap_or_else(|| {
            HeaderValue::from_str(&uuid::Uuid::new_v4().to_string())
                .unwrap_or_else(|_| HeaderValue::from_static("invalid"))
        })
}

/// The matched route pattern, handed from [`mark_route`] to [`track`] on the response.
#[derive(Debug, Clone, Copy)]
struct Route(&'static str);

/// Route middleware: notes the matched route pattern on the response (routing has happened
/// only inside the router, where [`track`] cannot see it).
pub async fn mark_route(State(state): State<AppState>, request: Request, next: Next) -> Response {
    let route = request.extensions().get::<MatchedPath>().map(|p| state.metrics.route(p.as_str()));
    let mut response = next.run(request).await;
    if let Some(route) = route {
        response.extensions_mut().insert(Route(route));
    }
    response
}

/// Middleware: gives every request an id (echoed in `x-request-id`), counts it by route and
/// status, and logs it (at debug level; 5xx at warn).
pub async fn track(State(state): State<AppState>, mut request: Request, next: Next) -> Response {
    let start = Instant::now();
    let id = request_id(&request);
    request.headers_mut().insert(REQUEST_ID.clone(), id.clone());
    let method = request.method().clone();
    // Every line logged while the request is served carries its id.
    let span = tracing::info_span!("request", request_id = id.to_str().unwrap_or(""));
    let mut response = next.run(request).instrument(span).await;
    let route = response.extensions().get::<Route>().map_or("unmatched", |r| r.0);
    let status = response.status().as_u16();
    state.metrics.request(route, status);
    let latency_us = u64::try_from(start.elapsed().as_micros()).unwrap_or(u64::MAX);
    let request_id = id.to_str().unwrap_or("");
    if status >= 500 {
        tracing::warn!(request_id, %method, route, status, latency_us, "request failed");
    } else {
        tracing::debug!(request_id, %method, route, status, latency_us, "request");
    }
    response.headers_mut().insert(REQUEST_ID.clone(), id);
    response
}

/// Prometheus metrics.
#[utoipa::path(
    get, path = "/metrics", operation_id = "metrics", tag = "service",
    responses((status = 200, description = "Metrics in the Prometheus text exposition format 0.0.4", content_type = "text/plain; version=0.0.4",
        example = "# TYPE dcmrta_http_requests_total counter\ndcmrta_http_requests_total{route=\"/v1/allocate\",status=\"200\"} 42\n"))
)]
pub async fn serve(State(state): State<AppState>) -> Response {
    let text = state.metrics.render(&state.log.stats(), state.registry.db().errors());
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4; charset=utf-8")], text).into_response()
}
