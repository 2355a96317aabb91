//! Liveness, readiness and metrics: `GET /healthz`, `GET /readyz`, `GET /metrics`.

use axum::Router;
use axum::extract::State;
use axum::routing::get;
use dcmrta_api::{Health, Ready};

use crate::problem::{ApiError, ApiJson};
use crate::state::AppState;
use crate::telemetry;

/// The routes of this module.
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/healthz", get(healthz))
        .route("/readyz", get(readyz))
        .route("/metrics", get(telemetry::serve))
}

/// Liveness, database state and decision log counters.
#[utoipa::path(
    get, path = "/healthz", operation_id = "healthz", tag = "service",
    responses((status = 200, description = "The service answers", body = Health))
)]
pub async fn healthz(State(state): State<AppState>) -> ApiJson<Health> {
    let database = if state.registry.db().ping().await { "ok" } else { "unavailable" };
    ApiJson(Health {
        status: "ok".to_owned(),
        database: database.to_owned(),
        version: env!("CARGO_PKG_VERSION").to_owned(),
        decision_log: state.log.stats(),
    })
}

/// Readiness: the database answers and the policies are loaded (the baselines and the shipped
/// learned policies, which every replica loads at start); 503 otherwise, so a load balancer
/// sends no traffic to a replica that could not log or look up layouts.
#[utoipa::path(
    get, path = "/readyz", operation_id = "readyz", tag = "service",
    responses(
        (status = 200, description = "Ready to serve", body = Ready),
    )
)]
pub async fn readyz(State(state): State<AppState>) -> Result<ApiJson<Ready>, ApiError> {
    if !state.registry.db().ping().await {
        return Err(ApiError::Unavailable("not ready: the database does not answer".to_owned()));
    }
    let mut policies: Vec<String> = dcmrta_alloc::BASELINE_NAMES
        .iter()
        .filter(|n| dcmrta_alloc::baseline(n).is_some())
        .map(|n| (*n).to_owned())
        .collect();
    policies.extend(state.policies.shipped());
    if policies.is_empty() {
        return Err(ApiError::Unavailable("not ready: no policy is loaded".to_owned()));
    }
    Ok(ApiJson(Ready { status: "ready".to_owned(), database: "ok".to_owned(), policies }))
}
