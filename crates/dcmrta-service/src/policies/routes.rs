//! `/v1/policies` over HTTP: list, show, upload and delete (admin) policies of the
//! [`PolicyRegistry`](super::PolicyRegistry).

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{Path, RawQuery, State};
use axum::http::StatusCode;
use dcmrta_api::{OnnxModel, PolicyInfo, PolicyList, PolicyUpload};

use super::*;
use crate::auth::Admin;
use crate::problem::{ApiError, ApiJson, ProblemKind};
use crate::state::AppState;

/// The `version` query parameter (percent-decoded); any other parameter is an error.
fn version_param(query: Option<&str>) -> Result<Option<String>, ApiError> {
    let mut version = None;
    for pair in query.unwrap_or("").split('&').filter(|p| !p.is_empty()) {
        let (key, value) = pair.split_once('=').unwrap_or((pair, ""));
        if key != "version" {
            return Err(ApiError::unprocessable(
                ProblemKind::InvalidQuery,
                format!("unknown query parameter '{key}', expected only version"),
            ));
        }
        let decoded = percent_decode(value).ok_or_else(|| {
            ApiError::unprocessable(
                ProblemKind::InvalidQuery,
                format!("bad percent-encoding in {value:?}"),
            )
        })?;
        check_version(&decoded)?;
        version = Some(decoded);
    }
    Ok(version)
}

fn percent_decode(s: &str) -> Option<String> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = std::str::from_utf8(bytes.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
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
    RawQuery(query): RawQuery,
    _admin: Admin,
    body: Result<Bytes, BytesRejection>,
) -> Result<(StatusCode, ApiJson<PolicyUpload>), ApiError> {
    let body = body.map_err(|e| {
        if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::TooLarge(format!(
                "the model is larger than the limit of {} bytes",
                state.limits.max_policy_bytes
            ))
        } else if let Some(timeout) = ApiError::body_timeout(&e) {
            timeout
        } else {
            ApiError::MalformedJson(format!("the body could not be read: {}", e.body_text()))
        }
    })?;
    let version = version_param(query.as_deref())?;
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
    RawQuery(query): RawQuery,
    _admin: Admin,
) -> Result<StatusCode, ApiError> {
    let version = version_param(query.as_deref())?;
    if state.policies.delete(&name, version.as_deref()).await? {
        Ok(StatusCode::NO_CONTENT)
    } else {
        let which = version.map_or(String::new(), |v| format!(" version '{v}'"));
        Err(ApiError::NotFound(format!("no uploaded policy '{name}'{which}")))
    }
}
