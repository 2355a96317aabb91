//! Who may call what: the admin token (writes: layouts, policies, experiments) and the client
//! token (allocation and outcomes, when the server has one).
//!
//! Tokens travel as `Authorization: Bearer <token>` and are compared in constant time. Every
//! refusal names the endpoint and the token it needs.

use axum::extract::{FromRequestParts, Request, State};
use axum::http::request::Parts;
use axum::http::{HeaderMap, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use subtle::ConstantTimeEq;

use crate::problem::ApiError;
use crate::state::AppState;

/// Proof that a request carries the admin token: take it as a handler argument (before the
/// body), and a request without the token is refused before its body is read.
#[derive(Debug, Clone, Copy)]
pub struct Admin;

impl FromRequestParts<AppState> for Admin {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Admin, ApiError> {
        let endpoint = format!("{} {}", parts.method, parts.uri.path());
        let Some(expected) = state.admin_token.as_deref() else {
            return Err(ApiError::Unauthorized(format!(
                "{endpoint} is disabled: the server has no admin token (--admin-token)"
            )));
        };
        check_bearer(&parts.headers, &[expected], "admin", &endpoint)?;
        Ok(Admin)
    }
}

/// Middleware: the client token (or the admin token) when the server has a client token.
pub async fn client(State(state): State<AppState>, request: Request, next: Next) -> Response {
    if let Some(client) = state.client_token.as_deref() {
        let accepted: Vec<&str> =
            std::iter::once(client).chain(state.admin_token.as_deref()).collect();
        let endpoint = format!("{} {}", request.method(), request.uri().path());
        if let Err(e) = check_bearer(request.headers(), &accepted, "client", &endpoint) {
            return e.into_response();
        }
    }
    next.run(request).await
}

/// Checks that `headers` carry `Authorization: Bearer <t>` with `t` one of `accepted`
/// (compared in constant time); `what` names the token and `endpoint` the request in the
/// message.
pub fn check_bearer(
    headers: &HeaderMap,
    accepted: &[&str],
    what: &str,
    endpoint: &str,
) -> Result<(), ApiError> {
    let Some(value) = headers.get(header::AUTHORIZATION) else {
        return Err(ApiError::Unauthorized(format!(
            "missing Authorization: Bearer <token> header ({endpoint} requires the {what} token)"
        )));
    };
    let token = value.to_str().ok().and_then(|v| v.strip_prefix("Bearer ")).ok_or_else(|| {
        ApiError::Unauthorized(format!(
            "malformed Authorization header: expected Bearer <token> ({endpoint} requires the \
             {what} token)"
        ))
    })?;
    // Every candidate is compared, so the time does not tell which one matched.
    let matched = accepted
        .iter()
        .fold(subtle::Choice::from(0), |any, t| any | token.as_bytes().ct_eq(t.as_bytes()));
    if bool::from(matched) {
        Ok(())
    } else {
        Err(ApiError::Unauthorized(format!("wrong {what} token for {endpoint}")))
    }
}
