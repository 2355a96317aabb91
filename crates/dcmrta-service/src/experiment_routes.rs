//! `/v1/experiments` over HTTP: create (admin), list, show, stop (admin) and report.

use std::collections::HashMap;

use axum::extract::{Path, State};
use axum::http::StatusCode;
use dcmrta_api::{Experiment, ExperimentList, NewExperiment, Report};
use dcmrta_stats::report::{ReportInput, build_report};

use crate::auth::Admin;
use crate::db::now_ms;
use crate::experiments::{from_stored, parse_new, unknown_experiment};
use crate::problem::{ApiError, ApiJson, ProblemKind};
use crate::state::AppState;

/// The routes of this module.
pub fn router(state: &AppState) -> axum::Router<AppState> {
    let body_limit = axum::extract::DefaultBodyLimit::max(state.limits.max_body_bytes);
    axum::Router::new()
        .route("/v1/experiments", axum::routing::post(create).get(list).layer(body_limit))
        .route("/v1/experiments/{name}", axum::routing::get(get))
        .route("/v1/experiments/{name}/stop", axum::routing::post(stop))
        .route("/v1/experiments/{name}/report", axum::routing::get(report))
}

/// Create an experiment (admin).
#[utoipa::path(
    post, path = "/v1/experiments", operation_id = "createExperiment", tag = "experiments",
    request_body = NewExperiment,
    responses(
        (status = 201, description = "Created", body = Experiment),
    ),
    security(("admin_token" = []))
)]
pub async fn create(
    State(state): State<AppState>,
    _admin: Admin,
    body: Result<ApiJson<NewExperiment>, ApiError>,
) -> Result<(StatusCode, ApiJson<Experiment>), ApiError> {
    let ApiJson(body) = body?;
    // Every arm must name a policy this service can run: a baseline or a registered (shipped
    // or uploaded) learned policy, with its version if one is given.
    for arm in &body.arms {
        state.policies.resolve(&arm.policy).await?;
    }
    let stored = parse_new(body, now_ms())?;
    let name = stored.name.clone();
    if !state
        .registry
        .db()
        .insert_experiment(&stored)
        .await
        .map_err(|e| state.registry.db().unavailable(e))?
    {
        return Err(ApiError::Conflict(format!("an experiment named '{name}' exists already")));
    }
    state.experiments.forget(&name);
    Ok((StatusCode::CREATED, ApiJson(from_stored(stored)?)))
}

/// List the experiments.
#[utoipa::path(
    get, path = "/v1/experiments", operation_id = "listExperiments", tag = "experiments",
    responses(
        (status = 200, description = "All experiments, newest first", body = ExperimentList),
    )
)]
pub async fn list(State(state): State<AppState>) -> Result<ApiJson<ExperimentList>, ApiError> {
    let stored =
        state.registry.db().experiments().await.map_err(|e| state.registry.db().unavailable(e))?;
    let experiments = stored.into_iter().map(from_stored).collect::<Result<_, _>>()?;
    Ok(ApiJson(ExperimentList { experiments }))
}

async fn fetch(state: &AppState, name: &str) -> Result<Experiment, ApiError> {
    let stored = state
        .registry
        .db()
        .experiment(name)
        .await
        .map_err(|e| state.registry.db().unavailable(e))?;
    from_stored(stored.ok_or_else(|| unknown_experiment(name, ProblemKind::NotFound))?)
}

/// One experiment.
#[utoipa::path(
    get, path = "/v1/experiments/{name}", operation_id = "getExperiment", tag = "experiments",
    params(("name" = String, Path, description = "Experiment name")),
    responses(
        (status = 200, description = "The experiment", body = Experiment),
    )
)]
pub async fn get(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> Result<ApiJson<Experiment>, ApiError> {
    fetch(&state, &name).await.map(ApiJson)
}

/// Stop an experiment (admin): requests naming it are refused from now on; its report stays.
/// Stopping a stopped experiment changes nothing.
#[utoipa::path(
    post, path = "/v1/experiments/{name}/stop", operation_id = "stopExperiment", tag = "experiments",
    params(("name" = String, Path, description = "Experiment name")),
    responses(
        (status = 200, description = "The stopped experiment", body = Experiment),
    ),
    security(("admin_token" = []))
)]
pub async fn stop(
    State(state): State<AppState>,
    Path(name): Path<String>,
    _admin: Admin,
) -> Result<ApiJson<Experiment>, ApiError> {
    if !state
        .registry
        .db()
        .stop_experiment(&name, now_ms())
        .await
        .map_err(|e| state.registry.db().unavailable(e))?
    {
        return Err(unknown_experiment(&name, ProblemKind::NotFound));
    }
    state.experiments.forget(&name);
    fetch(&state, &name).await.map(ApiJson)
}

/// The report of an experiment.
#[utoipa::path(
    get, path = "/v1/experiments/{name}/report", operation_id = "experimentReport", tag = "experiments",
    params(("name" = String, Path, description = "Experiment name")),
    responses(
        (status = 200, description = "Per-arm statistics, comparisons with the control and a verdict", body = Report),
    )
)]
pub async fn report(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> Result<ApiJson<Report>, ApiError> {
    let experiment = fetch(&state, &name).await?;
    let db = state.registry.db();
    let decisions: HashMap<String, i64> =
        db.decisions_per_arm(&name).await.map_err(|e| db.unavailable(e))?.into_iter().collect();
    let outcomes = db.outcomes_per_arm(&name).await.map_err(|e| db.unavailable(e))?;
    let mut input = ReportInput { decisions, outcomes, ..ReportInput::default() };
    if !experiment.unit.interferes() {
        input.units = db.units(&name).await.map_err(|e| db.unavailable(e))?;
        input.clocks = db.clocks(&name).await.map_err(|e| db.unavailable(e))?.into_iter().collect();
    }
    Ok(ApiJson(build_report(&experiment, &input)))
}
