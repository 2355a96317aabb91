//! The OpenAPI 3.1 description of the service, generated from the handlers' and types'
//! annotations, served at `/openapi.json` and committed as `openapi/openapi.json`
//! (regenerate with `dcmrta serve --print-openapi > openapi/openapi.json`).

use axum::response::{IntoResponse, Response};
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa::openapi::{Content, Ref, ResponseBuilder};
use utoipa::{Modify, OpenApi};

use dcmrta_api::{
    AllocateBody, Arm, ArmReport, BatchBody, BatchDecision, Comparison, Decision, Distance,
    Experiment, ExperimentList, Health, LayoutDetail, LayoutInfo, LayoutList, LogStats,
    NewExperiment, OnnxModel, Outcome, OutcomeBody, PROBLEM_JSON, Point, PolicyInfo, PolicyList,
    PolicyUpload, PolicyVersion, Problem, ProblemType, Ready, Report, RobotBody, Score, TaskBody,
    Unit, UpdateBody,
};

/// The API description.
#[derive(OpenApi)]
#[openapi(
    info(
        title = "dcmrta allocation service",
        description = "Warehouse multi-robot task allocation (DC-MRTA): which queued task a free robot takes next. Errors are RFC 9457 problem details. WebSocket: GET /v1/ws with messages {seq, type: \"allocate\", ...AllocateBody} answered by {seq, type: \"decision\", ...Decision} or {seq, type: \"error\", problem}; {seq, type: \"outcome\", decision_id, ttd} reports an outcome. Allocation and outcomes require the client token (Authorization: Bearer) only when the server was started with one. The interactive page is GET /docs/. A connection beyond the server's limit (--max-connections) is answered 503 (type /problems/too-many-connections, Retry-After: 1) and closed before any request is read. A/B experiments: POST /v1/experiments, then name the experiment instead of a policy in allocation requests; report outcomes; GET /v1/experiments/{name}/report.",
        license(name = "MIT")
    ),
    paths(
        super::allocate::allocate,
        super::allocate::batch,
        super::layouts::list,
        super::layouts::get,
        super::layouts::put,
        super::layouts::delete,
        super::policy_routes::list,
        super::policy_routes::get,
        super::policy_routes::put,
        super::policy_routes::delete,
        super::ws::handler,
        super::ws::scene_handler,
        super::experiment_routes::create,
        super::experiment_routes::list,
        super::experiment_routes::get,
        super::experiment_routes::stop,
        super::experiment_routes::report,
        super::outcomes::post,
        super::problem::problem_type,
        super::health::healthz,
        super::health::readyz,
        super::telemetry::serve,
        serve,
    ),
    components(schemas(
        AllocateBody, BatchBody, Decision, BatchDecision, Score, Distance, Point, RobotBody,
        TaskBody, Problem, LayoutInfo, LayoutDetail, LayoutList, Health, LogStats, Ready,
        NewExperiment, Arm, Unit, Experiment, ExperimentList, Report, ArmReport, Comparison,
        UpdateBody, OutcomeBody, Outcome, PolicyList, PolicyInfo, PolicyVersion, PolicyUpload, OnnxModel, ProblemType
    )),
    modifiers(&BearerTokens, &BodyTimeouts, &ProblemResponses)
)]
pub struct ApiDoc;

struct BearerTokens;

impl Modify for BearerTokens {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        for name in ["admin_token", "client_token"] {
            components.add_security_scheme(
                name,
                SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
            );
        }
    }
}

use dcmrta_api::ProblemKind::{self, *};

/// The problems each operation answers, by operation id: the one place they are listed. The
/// OpenAPI description gets one response per status from it ([`ProblemResponses`]), naming
/// each problem type; a test checks that every operation is listed.
pub const PROBLEMS: &[(&str, &[&[ProblemKind]])] = &[
    ("allocate", &[ALLOCATE]),
    ("allocateBatch", &[ALLOCATE, BATCH_ONLY]),
    ("websocket", &[&[Unauthorized, TooManySessions]]),
    ("websocketScene", &[&[Unauthorized, TooManySessions]]),
    (
        "postOutcome",
        &[&[
            MalformedJson,
            Unauthorized,
            NotFound,
            Conflict,
            UnsupportedMediaType,
            InvalidBody,
            InvalidNumber,
            Unavailable,
        ]],
    ),
    ("listLayouts", &[&[Unavailable]]),
    ("getLayout", &[&[NotFound, Unavailable]]),
    (
        "putLayout",
        &[&[
            LayoutSyntax,
            Unauthorized,
            Conflict,
            TooLarge,
            InvalidLayoutName,
            InvalidLayout,
            Unavailable,
        ]],
    ),
    ("deleteLayout", &[&[Unauthorized, NotFound, Conflict, Unavailable]]),
    ("listPolicies", &[&[Unavailable]]),
    ("getPolicy", &[&[NotFound, Unavailable]]),
    (
        "putPolicy",
        &[&[
            MalformedJson,
            Unauthorized,
            Conflict,
            TooLarge,
            InvalidPolicyName,
            InvalidPolicyVersion,
            InvalidPolicy,
            InvalidQuery,
            Unavailable,
        ]],
    ),
    ("deletePolicy", &[&[Unauthorized, NotFound, Conflict, InvalidQuery, Unavailable]]),
    (
        "createExperiment",
        &[&[
            MalformedJson,
            Unauthorized,
            Conflict,
            UnsupportedMediaType,
            InvalidBody,
            InvalidExperimentName,
            InvalidArms,
            InvalidMinOutcomes,
            InvalidDesign,
            InvalidTime,
            UnknownPolicy,
            UnknownPolicyVersion,
            Unavailable,
        ]],
    ),
    ("listExperiments", &[&[Unavailable]]),
    ("getExperiment", &[&[NotFound, Unavailable]]),
    ("stopExperiment", &[&[Unauthorized, NotFound, Unavailable]]),
    ("experimentReport", &[&[NotFound, Unavailable]]),
    ("problemType", &[&[NotFound]]),
    ("healthz", &[]),
    ("readyz", &[&[Unavailable]]),
    ("metrics", &[]),
    ("openapi", &[]),
];

/// What `POST /v1/allocate` can answer besides its decision.
const ALLOCATE: &[ProblemKind] = &[
    MalformedJson,
    Unauthorized,
    TooLarge,
    UnsupportedMediaType,
    InvalidBody,
    PolicyOrExperiment,
    EmptyQueue,
    UnknownRobot,
    DuplicateId,
    InvalidId,
    InvalidNumber,
    OffGrid,
    BlockedCell,
    UnreachableCell,
    TooExpensive,
    UnknownLayout,
    InvalidSize,
    LayoutTooLarge,
    UnknownPolicy,
    UnknownPolicyVersion,
    UnknownExperiment,
    ExperimentNotRunning,
    MissingFleet,
    MissingTime,
    Unavailable,
    Overloaded,
    Timeout,
];

/// A batch answers what one allocation does, and two problems of its own.
const BATCH_ONLY: &[ProblemKind] = &[NoFreeRobot, NotEnoughTasks];

/// Adds each operation's problem responses from [`PROBLEMS`]: one per status, its description
/// listing the problem types (`/problems/{slug}`) a client may meet there.
struct ProblemResponses;

impl Modify for ProblemResponses {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        for item in openapi.paths.paths.values_mut() {
            let operations =
                [&mut item.get, &mut item.post, &mut item.put, &mut item.patch, &mut item.delete];
            for operation in operations.into_iter().flatten() {
                let id = operation.operation_id.as_deref().unwrap_or_default();
                let kinds: Vec<ProblemKind> = PROBLEMS
                    .iter()
                    .filter(|(op, _)| *op == id)
                    .flat_map(|(_, lists)| lists.iter().copied().flatten().copied())
                    .collect();
                let mut statuses: Vec<u16> = kinds.iter().map(|k| k.status()).collect();
                statuses.sort_unstable();
                statuses.dedup();
                for status in statuses {
                    let listed: Vec<String> = kinds
                        .iter()
                        .filter(|k| k.status() == status)
                        .map(|k| format!("{} ({})", k.uri(), k.title()))
                        .collect();
                    let response = ResponseBuilder::new()
                        .description(listed.join("; "))
                        .content(PROBLEM_JSON, Content::new(Some(Ref::from_schema_name("Problem"))))
                        .build();
                    operation.responses.responses.insert(status.to_string(), response.into());
                }
            }
        }
    }
}

/// Every operation that takes a body can be answered 408 when the body is too slow to arrive
/// (`--body-timeout-ms`, enforced for every route by one layer of the router, so it is added
/// here rather than repeated in each handler's annotation).
struct BodyTimeouts;

impl Modify for BodyTimeouts {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let response = ResponseBuilder::new()
            .description(
                "The body did not arrive in full within the server's body timeout \
                 (--body-timeout-ms); the connection is closed after this answer",
            )
            .content(PROBLEM_JSON, Content::new(Some(Ref::from_schema_name("Problem"))))
            .build();
        for item in openapi.paths.paths.values_mut() {
            let operations = [&mut item.post, &mut item.put, &mut item.patch, &mut item.delete];
            for operation in operations.into_iter().flatten() {
                if operation.request_body.is_some() {
                    operation
                        .responses
                        .responses
                        .entry("408".to_owned())
                        .or_insert_with(|| response.clone().into());
                }
            }
        }
    }
}

/// The description as pretty-printed JSON with a final newline, exactly as committed.
pub fn json() -> String {
    let mut text =
        ApiDoc::openapi().to_pretty_json().unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
    text.push('\n');
    text
}

/// This OpenAPI description.
#[utoipa::path(
    get, path = "/openapi.json", operation_id = "openapi", tag = "service",
    responses((status = 200, description = "The OpenAPI 3.1 description", content_type = "application/json"))
)]
pub async fn serve() -> Response {
    ([(axum::http::header::CONTENT_TYPE, "application/json")], json()).into_response()
}

/// The API's own description: `/openapi.json`, the interactive page at `/docs` and the
/// problem types at `/problems/{slug}`.
pub fn router() -> axum::Router<crate::state::AppState> {
    // The API page: Swagger UI's own files, reading the description from /openapi.json.
    let docs = utoipa_swagger_ui::SwaggerUi::new("/docs")
        .config(utoipa_swagger_ui::Config::new(["/openapi.json"]));
    axum::Router::new()
        .route("/openapi.json", axum::routing::get(serve))
        .route("/problems/{slug}", axum::routing::get(super::problem::problem_type))
        .merge(axum::Router::from(docs).layer(axum::middleware::from_fn(docs_not_found)))
}

/// Swagger UI answers a file it does not have with a bare 404; every error of the service is
/// problem JSON, so this one is too.
async fn docs_not_found(request: axum::extract::Request, next: axum::middleware::Next) -> Response {
    let path = request.uri().path().to_owned();
    let response = next.run(request).await;
    if response.status() == axum::http::StatusCode::NOT_FOUND {
        return super::problem::ApiError::NotFound(format!("no API page file at {path}"))
            .into_response();
    }
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_operation_lists_its_problems_once() {
        let doc = ApiDoc::openapi();
        let mut ids = Vec::new();
        for item in doc.paths.paths.values() {
            let operations = [&item.get, &item.post, &item.put, &item.patch, &item.delete];
            ids.extend(operations.into_iter().flatten().filter_map(|o| o.operation_id.clone()));
        }
        for id in &ids {
            assert!(PROBLEMS.iter().any(|(op, _)| op == id), "{id} is not in PROBLEMS");
        }
        for (op, _) in PROBLEMS {
            assert!(ids.iter().any(|id| id == op), "PROBLEMS lists {op}, which is no operation");
            assert_eq!(PROBLEMS.iter().filter(|(o, _)| o == op).count(), 1, "{op} twice");
        }
    }
}
