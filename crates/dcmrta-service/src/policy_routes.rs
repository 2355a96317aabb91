//! `/v1/policies` over HTTP: list, show, upload and delete (admin) policies of the
//! [`PolicyRegistry`](crate::policies::PolicyRegistry).

use axum::body::Bytes;
use axum::extract::rejection::{BytesRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::StatusCode;
use dcmrta_api::{OnnxModel, PolicyInfo, PolicyList, PolicyUpload};

use crate::auth::Admin;
use crate::policies::{LEARNED_PREFIX, check_version};
use crate::problem::{ApiError, ApiJson, ProblemKind};
use crate::state::AppState;

/// The query string of the upload and delete routes: `?version=` only.
#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VersionQuery {
    /// The version to store, or to delete.
    pub version: Option<String>,
}

/// The `version` query parameter, checked by the version rule; any other parameter is an error.
fn version_param(
    query: Result<Query<VersionQuery>, QueryRejection>,
) -> Result<Option<String>, ApiError> {
    let Query(query) = query.map_err(|e| {
        let reason = match &e {
            QueryRejection::FailedToDeserializeQueryString(inner) => inner.body_text(),
            other => other.body_text(),
        };
        ApiError::unprocessable(
            ProblemKind::InvalidQuery,
            format!("{reason}; the only query parameter is version"),
        )
    })?;
    if let Some(v) = &query.version {
        check_version(v)?;
    }
    Ok(query.version)
}

/// The routes of this module.
pub fn router(state: &AppState) -> axum::Router<AppState> {
    let policy_limit = axum::extract::DefaultBodyLimit::max(state.limits.max_policy_bytes);
    axum::Router::new().route("/v1/policies", axum::routing::get(list)).route(
        "/v1/policies/{name}",
        axum::routing::get(get).put(put).delete(delete).layer(policy_limit),
    )
}

/// List every policy: the baselines and the learned policies with their versions and cards.
#[utoipa::path(
    get, path = "/v1/policies", operation_id = "listPolicies", tag = "policies",
    responses(
        (status = 200, description = "All policies", body = PolicyList),
    )
)]
pub async fn list(State(state): State<AppState>) -> Result<ApiJson<PolicyList>, ApiError> {
    Ok(ApiJson(PolicyList { policies: state.policies.list().await? }))
}

/// One policy with its versions and cards.
#[utoipa::path(
    get, path = "/v1/policies/{name}", operation_id = "getPolicy", tag = "policies",
    params(("name" = String, Path, description = "A baseline (`mpdm`) or a learned policy's bare name (`A` for `dcmrta/A`; `dcmrta%2FA` works too)", example = "A")),
    responses(
        (status = 200, description = "The policy", body = PolicyInfo),
    )
)]
pub async fn get(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> Result<ApiJson<PolicyInfo>, ApiError> {
    state
        .policies
        .info(&name)
        .await?
        .map(ApiJson)
        .ok_or_else(|| ApiError::NotFound(format!("no policy named '{name}'")))
}

/// Upload a version of a learned policy (admin). The body is the ONNX file; it is loaded
/// (interface, metadata, a probe run) before it is accepted. The version is `?version=`, else
/// the version of the card inside the model, else `1`. The card is the one inside the model.
#[utoipa::path(
    put, path = "/v1/policies/{name}", operation_id = "putPolicy", tag = "policies",
    params(
        ("name" = String, Path, description = "Bare name, requested as `dcmrta/<name>`: 1-64 of A-Z a-z 0-9 _ - ., not starting with '.'", example = "A"),
        ("version" = Option<String>, Query, description = "Version to store it as (default: the card's, else 1)", example = "2"),
    ),
    request_body(content = OnnxModel, content_type = "application/octet-stream", description = "The ONNX model"),
    responses(
        (status = 200, description = "The same bytes are stored under this version already", body = PolicyUpload),
        (status = 201, description = "Stored", body = PolicyUpload),
    ),
    security(("admin_token" = []))
)]
pub async fn put(
    State(state): State<AppState>,
    Path(name): Path<String>,
    query: Result<Query<VersionQuery>, QueryRejection>,
    _admin: Admin,
    body: Result<Bytes, BytesRejection>,
) -> Result<(StatusCode, ApiJson<PolicyUpload>), ApiError> {
    let body = body.map_err(|e| {
        ApiError::unreadable_upload(
            &e,
            e.status(),
            e.body_text(),
            ("the model", state.limits.max_policy_bytes),
            |reason| ApiError::MalformedJson(format!("the body could not be read: {reason}")),
        )
    })?;

    let version = version_param(query)?;
    let name = name.strip_prefix(LEARNED_PREFIX).unwrap_or(&name).to_owned();
    let (version, created) = state.policies.put(&name, version, body.to_vec()).await?;
    let status = if created { StatusCode::CREATED } else { StatusCode::OK };
    Ok((status, ApiJson(PolicyUpload { name: format!("{LEARNED_PREFIX}{name}"), version })))
}

/// Delete the uploaded versions of a learned policy, or one with `?version=` (admin).
#[utoipa::path(
    delete, path = "/v1/policies/{name}", operation_id = "deletePolicy", tag = "policies",
    params(
        ("name" = String, Path, description = "Bare name", example = "A"),
        ("version" = Option<String>, Query, description = "Only this version", example = "2"),
    ),
    responses(
        (status = 204, description = "Deleted"),
    ),
    security(("admin_token" = []))
)]
pub async fn delete(
    State(state): State<AppState>,
    Path(name): Path<String>,
    query: Result<Query<VersionQuery>, QueryRejection>,
    _admin: Admin,
) -> Result<StatusCode, ApiError> {
    let version = version_param(query)?;
    if state.policies.delete(&name, version.as_deref()).await? {
        Ok(StatusCode::NO_CONTENT)
    } else {
        let which = version.map_or(String::new(), |v| format!(" version '{v}'"));
        Err(ApiError::NotFound(format!("no uploaded policy '{name}'{which}")))
    }
}
