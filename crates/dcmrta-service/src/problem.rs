//! The service's one error type and its wire form, RFC 9457 problem details.
//!
//! Every failure a handler can meet is an [`ApiError`]; it maps once to a status code, a stable
//! `type` URI and a human-readable `detail`. Server-side failures (5xx) are logged with their
//! cause and answered without it. [`ApiJson`] is the JSON extractor whose rejections come back
//! in the same format, so a malformed body never produces axum's plain-text answer.

use axum::extract::rejection::JsonRejection;
use axum::extract::{FromRequest, Request};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;

pub use dcmrta_api::{PROBLEM_JSON, Problem, ProblemKind};

/// Reading a request body failed because it had not arrived in full by its deadline.
#[derive(Debug, Clone, Copy, thiserror::Error)]
#[error("the request body did not arrive in full within {} ms", .0.as_millis())]
pub struct BodyTimeout(pub std::time::Duration);

/// Why a request failed.
#[derive(Debug, Clone, PartialEq)]
pub enum ApiError {
    /// The body is not JSON, or not well-formed (400).
    MalformedJson(String),
    /// Uploaded layout text does not parse (400); the detail has line and column.
    BadLayout(String),
    /// The body is JSON but does not have the expected shape or types (422).
    InvalidBody(String),
    /// The request is well-formed but its content cannot be used (422): unknown ids, off-grid
    /// cells, duplicates, an empty queue and the like.
    Unprocessable {
        /// The kind of problem.
        kind: ProblemKind,
        /// What exactly is wrong.
        detail: String,
    },
    /// The body is not `application/json` (415).
    UnsupportedMediaType(String),
    /// The body, or a list in it, is larger than the configured limit (413).
    TooLarge(String),
    /// No such resource (404).
    NotFound(String),
    /// Missing, malformed or wrong admin token (401).
    Unauthorized(String),
    /// The path exists but not with this method (405).
    MethodNotAllowed(String),
    /// The operation is not allowed on this resource, e.g. deleting a built-in layout (409).
    Conflict(String),
    /// The database cannot be reached right now (503).
    Unavailable(String),
    /// Too many decisions in flight; the request was shed (503).
    Overloaded(String),
    /// The decision took longer than the configured timeout (503).
    Timeout(String),
    /// The request body did not arrive in full within the server's body timeout (408).
    BodyTimeout(String),
    /// The server has as many WebSocket sessions open as it allows (503).
    TooManySessions(String),
    /// The server has as many connections open as it allows (503); written by the accept
    /// loop, before any request is read.
    TooManyConnections(String),
    /// A bug or an unexpected server-side failure (500); the detail is logged, not sent.
    Internal(String),
}

impl ApiError {
    /// A 422 of the given kind.
    pub fn unprocessable(kind: ProblemKind, detail: impl Into<String>) -> Self {
        ApiError::Unprocessable { kind, detail: detail.into() }
    }

    /// The status code this error is answered with.
    pub fn status(&self) -> StatusCode {
        StatusCode::from_u16(self.kind().status()).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR)
    }

    /// The kind of problem this error is answered as.
    pub fn kind(&self) -> ProblemKind {
        match self {
            ApiError::MalformedJson(_) => ProblemKind::MalformedJson,
            ApiError::BadLayout(_) => ProblemKind::LayoutSyntax,
            ApiError::InvalidBody(_) => ProblemKind::InvalidBody,
            ApiError::Unprocessable { kind, .. } => *kind,
            ApiError::UnsupportedMediaType(_) => ProblemKind::UnsupportedMediaType,
            ApiError::TooLarge(_) => ProblemKind::TooLarge,
            ApiError::NotFound(_) => ProblemKind::NotFound,
            ApiError::Unauthorized(_) => ProblemKind::Unauthorized,
            ApiError::Conflict(_) => ProblemKind::Conflict,
            ApiError::MethodNotAllowed(_) => ProblemKind::MethodNotAllowed,
            ApiError::Unavailable(_) => ProblemKind::Unavailable,
            ApiError::Overloaded(_) => ProblemKind::Overloaded,
            ApiError::Timeout(_) => ProblemKind::Timeout,
            ApiError::BodyTimeout(_) => ProblemKind::BodyTimeout,
            ApiError::TooManySessions(_) => ProblemKind::TooManySessions,
            ApiError::TooManyConnections(_) => ProblemKind::TooManyConnections,
            ApiError::Internal(_) => ProblemKind::Internal,
        }
    }

    /// The problem details object of this error; 5xx details are replaced by a generic text.
    pub fn problem(&self) -> Problem {
        let detail = match self {
            ApiError::Internal(_) => "the server failed to answer; the cause is logged".to_owned(),
            ApiError::MalformedJson(d)
            | ApiError::BadLayout(d)
            | ApiError::InvalidBody(d)
            | ApiError::Unprocessable { detail: d, .. }
            | ApiError::UnsupportedMediaType(d)
            | ApiError::TooLarge(d)
            | ApiError::NotFound(d)
            | ApiError::Unauthorized(d)
            | ApiError::Conflict(d)
            | ApiError::MethodNotAllowed(d)
            | ApiError::Unavailable(d)
            | ApiError::Overloaded(d)
            | ApiError::Timeout(d)
            | ApiError::BodyTimeout(d)
            | ApiError::TooManySessions(d)
            | ApiError::TooManyConnections(d) => d.clone(),
        };
        Problem::new(self.kind(), detail)
    }
}

impl ApiError {
    /// The answer to an upload whose body could not be read (the rejection's `status` and
    /// `text`): 413 past `limit` bytes (`what` names the upload), the body timeout, else
    /// `otherwise` of the reason.
    pub fn unreadable_upload(
        rejection: &(dyn std::error::Error + 'static),
        status: StatusCode,
        text: String,
        (what, limit): (&str, usize),
        otherwise: impl FnOnce(String) -> ApiError,
    ) -> ApiError {
        if status == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::TooLarge(format!("{what} is larger than the limit of {limit} bytes"))
        } else if let Some(timeout) = ApiError::body_timeout(rejection) {
            timeout
        } else {
            otherwise(text)
        }
    }

    /// The 408 for a body read that failed because the body's deadline passed (see
    /// [`super::server::DeadlineBody`]); `None` for any other failure. `rejection` is whatever
    /// reading the body returned (a `BytesRejection`, a `StringRejection`, …): the
    /// [`BodyTimeout`] is looked for along its chain of sources.
    pub fn body_timeout(rejection: &(dyn std::error::Error + 'static)) -> Option<ApiError> {
        let mut error = Some(rejection);
        while let Some(e) = error {
            if let Some(BodyTimeout(after)) = e.downcast_ref::<BodyTimeout>() {
                return Some(ApiError::BodyTimeout(format!(
                    "the request body did not arrive in full within {} ms of the request head \
                     (the server's body timeout)",
                    after.as_millis()
                )));
            }
            error = e.source();
        }
        None
    }
}

impl From<dcmrta_api::MessageError> for ApiError {
    fn from(e: dcmrta_api::MessageError) -> Self {
        match e.kind {
            ProblemKind::MalformedJson => ApiError::MalformedJson(e.detail),
            _ => ApiError::InvalidBody(e.detail),
        }
    }
}

impl From<JsonRejection> for ApiError {
    fn from(rejection: JsonRejection) -> Self {
        if let Some(timeout) = ApiError::body_timeout(&rejection) {
            return timeout;
        }
        match rejection {
            JsonRejection::JsonSyntaxError(e) => ApiError::MalformedJson(e.body_text()),
            JsonRejection::JsonDataError(e) => ApiError::InvalidBody(e.body_text()),
            JsonRejection::MissingJsonContentType(_) => ApiError::UnsupportedMediaType(
                "expected a body with Content-Type: application/json".to_owned(),
            ),
            JsonRejection::BytesRejection(e) if e.status() == StatusCode::PAYLOAD_TOO_LARGE => {
                ApiError::TooLarge(format!("the body is larger than the limit: {}", e.body_text()))
            }
            other => ApiError::MalformedJson(other.body_text()),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        if let ApiError::Internal(cause) = &self {
            tracing::error!(cause = %cause, "internal error");
        }
        let mut response = problem_response(&self.problem());
        if matches!(self, ApiError::BodyTimeout(_)) {
            // The rest of the body may still be on its way: the connection cannot carry
            // another request, and hyper closes it after this answer.
            response.headers_mut().insert(header::CONNECTION, HeaderValue::from_static("close"));
        }
        response
    }
}

/// The HTTP response carrying `problem`.
pub fn problem_response(problem: &Problem) -> Response {
    let status = StatusCode::from_u16(problem.status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
    let mut response = (status, axum::Json(problem)).into_response();
    response.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
    response
}

/// Whether the request says its body is JSON (`application/json` or `application/*+json`),
/// as `axum::Json` requires.
fn json_content_type(headers: &axum::http::HeaderMap) -> bool {
    let Some(value) = headers.get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()) else {
        return false;
    };
    let essence = value.split(';').next().unwrap_or_default().trim().to_ascii_lowercase();
    essence == "application/json"
        || essence.strip_prefix("application/").is_some_and(|s| s.ends_with("+json"))
}

/// `axum::Json` with rejections answered as problem details.
#[derive(Debug, Clone, Copy, Default)]
pub struct ApiJson<T>(pub T);

impl<S: Send + Sync, T: serde::de::DeserializeOwned> FromRequest<S> for ApiJson<T> {
    type Rejection = ApiError;

    async fn from_request(request: Request, state: &S) -> Result<Self, ApiError> {
        if !json_content_type(request.headers()) {
            // axum's own rejection (415), answered as a problem.
            let axum::Json(value) = axum::Json::<T>::from_request(request, state).await?;
            return Ok(ApiJson(value));
        }
        let bytes = axum::body::Bytes::from_request(request, state)
            .await
            .map_err(|e| ApiError::from(axum::extract::rejection::JsonRejection::from(e)))?;
        // Plain serde_json first: axum::Json tracks the path of every field it reads
        // (serde_path_to_error), which costs more than the decision itself on a 100-robot
        // body. Only a body that fails is parsed again through axum::Json, for its message
        // with the path of the bad field.
        match serde_json::from_slice::<T>(&bytes) {
            Ok(value) => Ok(ApiJson(value)),
            Err(_) => {
                let axum::Json(value) = axum::Json::<T>::from_bytes(&bytes)?;
                Ok(ApiJson(value))
            }
        }
    }
}

impl<T: Serialize> IntoResponse for ApiJson<T> {
    fn into_response(self) -> Response {
        axum::Json(self.0).into_response()
    }
}

/// Requests for an unknown path are answered as problem details, not an empty 404.
pub async fn not_found(request: Request) -> ApiError {
    ApiError::NotFound(format!("no route for {} {}", request.method(), request.uri().path()))
}

/// A known path asked with a method it does not have.
pub async fn method_not_allowed(request: Request) -> ApiError {
    ApiError::MethodNotAllowed(format!(
        "{} is not allowed on {}",
        request.method(),
        request.uri().path()
    ))
}

/// What a problem type means: the document its `type` URI names.
#[utoipa::path(
    get, path = "/problems/{slug}", operation_id = "problemType", tag = "service",
    params(("slug" = String, Path, description = "The last segment of a problem's `type`")),
    responses(
        (status = 200, description = "The problem type", body = dcmrta_api::ProblemType),
    )
)]
pub async fn problem_type(
    axum::extract::Path(slug): axum::extract::Path<String>,
) -> Result<ApiJson<dcmrta_api::ProblemType>, ApiError> {
    ProblemKind::from_slug(&slug)
        .map(|k| ApiJson(k.into()))
        .ok_or_else(|| ApiError::NotFound(format!("no problem type '{slug}'")))
}
