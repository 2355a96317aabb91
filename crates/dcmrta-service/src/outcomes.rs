//! `POST /v1/decisions/{id}/outcome`: what happened after a decision, for experiment reports.
//!
//! An outcome is written to the database before it is acknowledged, so an acknowledged outcome
//! survives a crash. Each decision has at most one: repeating the same outcome is answered 200
//! (so a client may retry after a lost answer), a different one 409.
//!
//! Decisions are logged asynchronously (the decision log's buffer), so an outcome can arrive —
//! at this replica or another — before its decision row is in the database. The handler then
//! polls for the row with a short backoff for up to `Limits::outcome_wait` (the buffer is
//! written within milliseconds while the database is healthy), and only then answers 404.

use std::time::Duration;

use axum::extract::{Path, State};
use axum::http::StatusCode;

use super::db::StoredOutcome;
use crate::state::AppState;
use dcmrta_api::{Outcome, OutcomeBody};

use super::db::now_ms;
use super::problem::{ApiError, ApiJson, ProblemKind};

impl From<StoredOutcome> for Outcome {
    fn from(o: StoredOutcome) -> Self {
        Outcome {
            decision_id: o.decision_id,
            experiment: o.experiment,
            arm: o.arm,
            ttd: o.ttd,
            completion_s: o.completion_s,
            reported_at_ms: o.reported_at_ms,
        }
    }
}

fn check_seconds(what: &str, v: f64) -> Result<(), ApiError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ApiError::unprocessable(
            ProblemKind::InvalidNumber,
            format!("{what} {v} is not a finite number of seconds ≥ 0"),
        ))
    }
}

/// Records `body` for decision `id`; `true` if it was new.
pub async fn record(
    state: &AppState,
    id: &str,
    body: &OutcomeBody,
) -> Result<(bool, Outcome), ApiError> {
    check_seconds("ttd", body.ttd)?;
    if let Some(c) = body.completion_s {
        check_seconds("completion_s", c)?;
    }
    let unknown = || ApiError::NotFound(format!("no decision with id '{id}'"));
    // Decision ids are v4 UUIDs in hyphenated lower case; anything else cannot exist.
    let id = match uuid::Uuid::try_parse(id) {
        Ok(u) => u.hyphenated().to_string(),
        Err(_) => return Err(unknown()),
    };
    let db = state.registry.db();
    let mut delay = Duration::from_millis(5);
    let mut waited = Duration::ZERO;
    let (experiment, arm) = loop {
        if let Some(found) = db.decision_arm(&id).await.map_err(|e| db.unavailable(e))? {
            break found;
        }
        if waited >= state.limits.outcome_wait {
            return Err(unknown());
        }
        let step = delay.min(state.limits.outcome_wait - waited);
        tokio::time::sleep(step).await;
        waited += step;
        delay = (delay * 2).min(Duration::from_millis(200));
    };
    let new = StoredOutcome {
        decision_id: id.clone(),
        experiment,
        arm,
        ttd: body.ttd,
        completion_s: body.completion_s,
        reported_at_ms: now_ms(),
    };
    match db.insert_outcome(&new).await.map_err(|e| db.unavailable(e))? {
        None => Ok((true, new.into())),
        Some(old) if old.ttd == new.ttd && old.completion_s == new.completion_s => {
            Ok((false, old.into()))
        }
        Some(old) => Err(ApiError::Conflict(format!(
            "decision {id} already has a different outcome (ttd {}, completion_s {}); an outcome \
             cannot be changed",
            old.ttd,
            old.completion_s.map_or("none".to_owned(), |c| c.to_string())
        ))),
    }
}

/// The routes of this module: the body limit, and the client token when the server has one.
pub fn router(state: &AppState) -> axum::Router<AppState> {
    let body_limit = axum::extract::DefaultBodyLimit::max(state.limits.max_body_bytes);
    let client = axum::middleware::from_fn_with_state(state.clone(), super::auth::client);
    axum::Router::new()
        .route("/v1/decisions/{id}/outcome", axum::routing::post(post))
        .layer(body_limit)
        .layer(client)
}

/// Report the observed outcome of a decision.
#[utoipa::path(
    post, path = "/v1/decisions/{id}/outcome", operation_id = "postOutcome", tag = "experiments",
    params(("id" = String, Path, description = "The decision id from the allocation answer")),
    request_body = OutcomeBody,
    security((), ("client_token" = [])),
    responses(
        (status = 201, description = "Recorded", body = Outcome),
        (status = 200, description = "The same outcome was recorded before", body = Outcome),
    )
)]
pub async fn post(
    State(state): State<AppState>,
    Path(id): Path<String>,
    body: Result<ApiJson<OutcomeBody>, ApiError>,
) -> Result<(StatusCode, ApiJson<Outcome>), ApiError> {
    let ApiJson(body) = body?;
    let (new, outcome) = record(&state, &id, &body).await?;
    Ok((if new { StatusCode::CREATED } else { StatusCode::OK }, ApiJson(outcome)))
}
