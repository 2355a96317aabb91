//! The allocation service behind `dcmrta serve`: HTTP and WebSocket over axum, layouts and
//! the decision log in SQLite or PostgreSQL.
//!
//! [`app`] builds the router from an [`AppState`], so tests drive it with
//! `tower::ServiceExt::oneshot` as well as over a real socket. Every route module is named
//! after its resource; every error is an [`problem::ApiError`] answered as RFC 9457 problem
//! details. The policies and navigation are the pure crates' (`dcmrta-alloc`, `dcmrta-nav`):
//! the service only parses requests, resolves layouts and logs decisions.

pub mod allocate;
pub mod auth;
pub mod cache;
pub mod db;
pub mod decision_log;
pub mod experiment_routes;
pub mod experiments;
pub mod health;
pub mod layouts;
pub mod metrics;
pub mod names;
pub mod openapi;
pub mod outcomes;
pub mod policies;
pub mod policy_routes;
pub mod problem;
pub mod registry;
pub mod server;
pub mod state;
pub mod telemetry;
pub mod ws;
pub mod ws_scene;

#[cfg(test)]
mod tests;

use axum::Router;
use axum::response::IntoResponse;

pub use self::state::{AppState, DEFAULT_MAX_DECISION_COST, Drain, Limits, SessionGuard};

/// The service's routes: one router per resource, merged.
pub fn app(state: AppState) -> Router {
    Router::new()
        .merge(allocate::router(&state))
        .merge(ws::router(&state))
        .merge(outcomes::router(&state))
        .merge(layouts::router(&state))
        .merge(policy_routes::router(&state))
        .merge(experiment_routes::router(&state))
        .merge(health::router())
        .merge(openapi::router())
        .fallback(problem::not_found)
        .method_not_allowed_fallback(problem::method_not_allowed)
        .route_layer(axum::middleware::from_fn_with_state(
            state.metrics.clone(),
            telemetry::mark_route,
        ))
        .with_state(state.clone())
        // A panic is a bug; answer it as a 500 problem rather than dropping the connection.
        .layer(tower_http::catch_panic::CatchPanicLayer::custom(|_| {
            problem::ApiError::Internal("a handler panicked".to_owned()).into_response()
        }))
        // Every body must arrive in full within the body timeout of its request head.
        .layer(axum::middleware::map_request_with_state(
            state.limits.body_timeout,
            server::body_deadline,
        ))
        // Outside the panic catcher, so that every answer (unknown paths and caught panics
        // included) carries the request id, is counted and is logged in the request's span.
        .layer(tower_http::request_id::PropagateRequestIdLayer::x_request_id())
        .layer(
            tower_http::trace::TraceLayer::new_for_http()
                .make_span_with(telemetry::request_span)
                .on_request(())
                .on_response(telemetry::Answered(state.metrics.clone()))
                .on_failure(()),
        )
        .layer(tower_http::request_id::SetRequestIdLayer::x_request_id(
            tower_http::request_id::MakeRequestUuid,
        ))
        .layer(axum::middleware::map_request(telemetry::drop_unusable_request_id))
}
