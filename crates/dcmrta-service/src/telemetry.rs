//! Request telemetry, assembled in [`app`](crate::app) from tower-http's layers: every request
//! gets an id (the client's `x-request-id` when usable, else a new UUID; echoed on the
//! response), is served inside a `request` span carrying that id (so every log line of the
//! request has it, blocking work included), and is counted by route and status in the state's
//! [`Metrics`]; `GET /metrics` serves them.

use std::sync::Arc;
use std::time::Duration;

use axum::extract::{MatchedPath, Request, State};
use axum::http::{HeaderName, Response as HttpResponse, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use tracing::Span;

use crate::metrics::Metrics;
use crate::state::AppState;

/// The request-id header.
pub static REQUEST_ID: HeaderName = HeaderName::from_static("x-request-id");

/// Request middleware, outside tower-http's `SetRequestId`: drops a client's request id that
/// is not 1–128 visible ASCII characters, so a new one is made instead (a log line never
/// carries control characters or kilobytes from a client).
pub async fn drop_unusable_request_id(mut request: Request) -> Request {
    let usable = request.headers().get(&REQUEST_ID).is_none_or(|v| {
        let b = v.as_bytes();
        !b.is_empty() && b.len() <= 128 && b.iter().all(|c| c.is_ascii_graphic())
    });
    if !usable {
        request.headers_mut().remove(&REQUEST_ID);
    }
    request
}

/// The `request` span of tower-http's `TraceLayer`: the request id and the method.
pub fn request_span(request: &Request) -> Span {
    let id = request.headers().get(&REQUEST_ID).and_then(|v| v.to_str().ok()).unwrap_or("");
    tracing::info_span!("request", request_id = id, method = %request.method())
}

/// The matched route pattern, handed from [`mark_route`] to [`Answered`] on the response.
#[derive(Debug, Clone, Copy)]
struct Route(&'static str);

/// Route middleware: notes the matched route pattern on the response (routing has happened
/// only inside the router, where the outer layers cannot see it).
pub async fn mark_route(
    State(metrics): State<Arc<Metrics>>,
    request: Request,
    next: Next,
) -> Response {
    let route = request.extensions().get::<MatchedPath>().map(|p| metrics.route(p.as_str()));
    let mut response = next.run(request).await;
    if let Some(route) = route {
        response.extensions_mut().insert(Route(route));
    }
    response
}

/// `TraceLayer`'s response hook: counts the answer by route and status, and logs it inside
/// the request's span (at debug level; 5xx at warn).
#[derive(Debug, Clone)]
pub struct Answered(pub Arc<Metrics>);

impl<B> tower_http::trace::OnResponse<B> for Answered {
    fn on_response(self, response: &HttpResponse<B>, latency: Duration, _span: &Span) {
        let route = response.extensions().get::<Route>().map_or("unmatched", |r| r.0);
        let status = response.status().as_u16();
        self.0.request(route, status);
        let latency_us = u64::try_from(latency.as_micros()).unwrap_or(u64::MAX);
        if status >= 500 {
            tracing::warn!(route, status, latency_us, "request failed");
        } else {
            tracing::debug!(route, status, latency_us, "request");
        }
    }
}

/// Prometheus metrics.
#[utoipa::path(
    get, path = "/metrics", operation_id = "metrics", tag = "service",
    responses((status = 200, description = "Metrics in the OpenMetrics text format 1.0.0", content_type = "application/openmetrics-text; version=1.0.0; charset=utf-8",
        example = "# TYPE dcmrta_http_requests counter\ndcmrta_http_requests_total{route=\"/v1/allocate\",status=\"200\"} 42\n# EOF\n"))
)]
pub async fn serve(State(state): State<AppState>) -> Response {
    let text = state.metrics.render(&state.log.stats(), state.registry.db().errors());
    ([(header::CONTENT_TYPE, "application/openmetrics-text; version=1.0.0; charset=utf-8")], text)
        .into_response()
}
