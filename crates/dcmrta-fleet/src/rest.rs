//! The adapter's REST API: transport orders in, their status and the vehicles out, health and
//! metrics. Refusals are RFC 9457 problem details of the service's kinds
//! ([`dcmrta_api::ProblemKind`]).
//!
//! - `POST /v1/transport-orders` — [`NewTransportOrder`]; `201` with the stored order once it
//!   is committed, `200` with it for a repeat of the same id and body, `409` for the same id
//!   with another body, `422` for a place off the map, blocked or unreachable, `503` when the
//!   adapter holds `--max-active-orders` unfinished orders;
//! - `GET /v1/transport-orders/{id}` — [`TransportOrder`];
//! - `GET /v1/vehicles` — [`VehicleList`];
//! - `GET /healthz` (the process answers), `GET /readyz` (broker connected and subscribed,
//!   database answering; else `503`), `GET /metrics` (OpenMetrics).

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use axum::Router;
use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, Path, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use dcmrta_api::{
    FleetReady, NewTransportOrder, PROBLEM_JSON, Place, Point, Problem, ProblemKind,
    TransportOrder, VehicleList,
};
use dcmrta_layout::Cell;
use tokio::sync::oneshot;

use crate::run::{Event, Shared, now_ms};
use crate::store::Inserted;

/// The adapter's routes.
pub(crate) fn router(shared: Arc<Shared>) -> Router {
    let limit = shared.max_body_bytes;
    Router::new()
        .route("/v1/transport-orders", post(create))
        .route("/v1/transport-orders/{id}", get(show))
        .route("/v1/vehicles", get(vehicles))
        .route("/healthz", get(|| async { axum::Json(serde_json::json!({"status": "ok"})) }))
        .route("/readyz", get(ready))
        .route("/metrics", get(metrics))
        .fallback(not_found)
        .layer(DefaultBodyLimit::max(limit))
        .with_state(shared)
}

/// A refusal.
struct Refusal(ProblemKind, String);

impl Refusal {
    fn respond(self, shared: &Shared) -> Response {
        shared.metrics.rejected(self.0.slug());
        problem(self.0, self.1)
    }
}

fn problem(kind: ProblemKind, detail: String) -> Response {
    let status = StatusCode::from_u16(kind.status()).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
    let mut response = (status, axum::Json(Problem::new(kind, detail))).into_response();
    response.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
    if status == StatusCode::SERVICE_UNAVAILABLE {
        response.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
    }
    response
}

async fn not_found() -> Response {
    problem(ProblemKind::NotFound, "no such route".to_owned())
}

/// A transport-order id: 1 to 64 characters of A-Z a-z 0-9 _ - . (it becomes part of VDA 5050
/// order and action ids).
fn check_id(id: &str) -> Result<(), Refusal> {
    let ok = (1..=64).contains(&id.len())
        && id.bytes().all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.'));
    if ok {
        Ok(())
    } else {
        Err(Refusal(
            ProblemKind::InvalidBody,
            format!("the id {id:?} is not 1 to 64 characters of A-Z a-z 0-9 _ - ."),
        ))
    }
}

/// The cell of a place, refused if it is off the map, blocked or outside the area the
/// vehicles can reach.
fn cell_of(shared: &Shared, what: &str, place: Place) -> Result<Cell, Refusal> {
    let layout = &shared.layout;
    let cell = match place {
        Place::Cell(p) => {
            let cell = Cell::new(p.x, p.y);
            if !layout.contains(cell) {
                return Err(Refusal(
                    ProblemKind::OffGrid,
                    format!(
                        "the {what} cell {cell} is outside the {}x{} layout '{}'",
                        layout.width(),
                        layout.height(),
                        layout.name()
                    ),
                ));
            }
            cell
        }
        Place::Metres(m) => shared.frame.cell_at(m.x_m, m.y_m).map_err(|e| {
            Refusal(ProblemKind::OffGrid, format!("the {what} at ({}, {}) m: {e}", m.x_m, m.y_m))
        })?,
    };
    if !layout.is_passable(cell) {
        return Err(Refusal(
            ProblemKind::BlockedCell,
            format!("the {what} cell {cell} is blocked (a shelf or wall)"),
        ));
    }
    if !layout.in_main_area(cell) {
        return Err(Refusal(
            ProblemKind::UnreachableCell,
            format!("the {what} cell {cell} cannot be reached from the area the vehicles drive in"),
        ));
    }
    Ok(cell)
}

async fn create(State(shared): State<Arc<Shared>>, body: Bytes) -> Response {
    match accept(&shared, &body).await {
        Ok(response) => response,
        Err(refusal) => refusal.respond(&shared),
    }
}

async fn accept(shared: &Shared, body: &[u8]) -> Result<Response, Refusal> {
    let new: NewTransportOrder = serde_json::from_slice(body).map_err(|e| {
        let kind = if e.is_data() { ProblemKind::InvalidBody } else { ProblemKind::MalformedJson };
        Refusal(kind, e.to_string())
    })?;
    check_id(&new.id)?;
    let pickup = cell_of(shared, "pickup", new.pickup)?;
    let drop = cell_of(shared, "drop", new.drop)?;
    // Both in the main area, one connected region: the drop is reachable from the pickup.
    if shared.active.load(Ordering::Relaxed) >= shared.max_active {
        return Err(Refusal(
            ProblemKind::Overloaded,
            format!(
                "the adapter holds {} unfinished transport orders (--max-active-orders); retry later",
                shared.max_active
            ),
        ));
    }
    let order = TransportOrder::queued(
        &new.id,
        Point { x: pickup.x, y: pickup.y },
        Point { x: drop.x, y: drop.y },
        now_ms(),
    );
    // The canonical form of the body: field order and spacing do not make a repeat a conflict.
    let canonical = serde_json::to_string(&new).unwrap_or_default();
    let seq = shared.next_seq.fetch_add(1, Ordering::Relaxed);
    let inserted = shared.store.insert(&order, seq, &canonical).await.map_err(|e| {
        tracing::warn!(error = %e, "cannot store a transport order");
        Refusal(ProblemKind::Unavailable, "the database is unavailable; try again".to_owned())
    })?;
    match inserted {
        Inserted::New => {
            let id = order.id.clone();
            let _ = shared.events.send(Event::Submit(Box::new(order.clone()), seq));
            let mut response = (StatusCode::CREATED, axum::Json(order)).into_response();
            if let Ok(location) = HeaderValue::from_str(&format!("/v1/transport-orders/{id}")) {
                response.headers_mut().insert(header::LOCATION, location);
            }
            Ok(response)
        }
        Inserted::Existing(stored) => {
            let current = current(shared, &stored.id).await.unwrap_or(*stored);
            Ok((StatusCode::OK, axum::Json(current)).into_response())
        }
        Inserted::Conflict => Err(Refusal(
            ProblemKind::Conflict,
            format!("transport order '{}' exists with another body", new.id),
        )),
    }
}

/// The manager's view of an order it still holds.
async fn current(shared: &Shared, id: &str) -> Option<TransportOrder> {
    let (tx, rx) = oneshot::channel();
    shared.events.send(Event::Order(id.to_owned(), tx)).ok()?;
    tokio::time::timeout(Duration::from_secs(2), rx).await.ok()?.ok()?
}

async fn show(State(shared): State<Arc<Shared>>, Path(id): Path<String>) -> Response {
    if let Some(order) = current(&shared, &id).await {
        return axum::Json(order).into_response();
    }
    match shared.store.get(&id).await {
        Ok(Some(order)) => axum::Json(order).into_response(),
        Ok(None) => {
            Refusal(ProblemKind::NotFound, format!("no transport order '{id}'")).respond(&shared)
        }
        Err(e) => {
            tracing::warn!(error = %e, "cannot read a transport order");
            Refusal(ProblemKind::Unavailable, "the database is unavailable; try again".to_owned())
                .respond(&shared)
        }
    }
}

async fn vehicles(State(shared): State<Arc<Shared>>) -> Response {
    let (tx, rx) = oneshot::channel();
    let asked = shared.events.send(Event::Vehicles(tx)).is_ok();
    match tokio::time::timeout(Duration::from_secs(2), rx).await {
        Ok(Ok(vehicles)) if asked => axum::Json(VehicleList { vehicles }).into_response(),
        _ => Refusal(ProblemKind::Unavailable, "the fleet manager did not answer".to_owned())
            .respond(&shared),
    }
}

async fn ready(State(shared): State<Arc<Shared>>) -> Response {
    let ready = FleetReady {
        mqtt: shared.mqtt_up.load(Ordering::Relaxed),
        database: shared.store.ping().await,
    };
    let status =
        if ready.mqtt && ready.database { StatusCode::OK } else { StatusCode::SERVICE_UNAVAILABLE };
    (status, axum::Json(ready)).into_response()
}

async fn metrics(State(shared): State<Arc<Shared>>) -> Response {
    let mut response = shared.metrics.render().into_response();
    response.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/openmetrics-text; version=1.0.0; charset=utf-8"),
    );
    response
}
