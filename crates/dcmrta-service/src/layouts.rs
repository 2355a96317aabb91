//! The layout registry over HTTP: `GET /v1/layouts`, `GET|PUT|DELETE /v1/layouts/{name}`.
//!
//! Reads are open; writes need the admin token (`Authorization: Bearer <token>`), compared in
//! constant time. Without a configured token the write endpoints refuse every request.

use axum::extract::rejection::StringRejection;
use axum::extract::{Path, State};
use axum::http::StatusCode;

use dcmrta_api::{LayoutDetail, LayoutInfo, LayoutList};

use super::auth::Admin;
use super::problem::{ApiError, ApiJson};
use super::registry::{Entry, Map, is_builtin, summary_counts};
use crate::state::AppState;

fn info(entry: &Entry) -> LayoutInfo {
    let (width, height) = match &entry.map {
        Map::Direct { width, height } => (*width, *height),
        Map::Grid(nav) => (nav.layout().width(), nav.layout().height()),
    };
    LayoutInfo {
        name: entry.name.clone(),
        builtin: entry.revision.is_none(),
        width,
        height,
        revision: entry.revision.clone(),
    }
}

fn detail(entry: &Entry) -> LayoutDetail {
    let info = info(entry);
    match &entry.map {
        Map::Grid(nav) => {
            let (main_area_cells, pickup_cells, drop_cells) = summary_counts(nav.layout());
            LayoutDetail {
                info,
                main_area_cells,
                pickup_cells,
                drop_cells,
                grid: nav.layout().to_ascii(),
            }
        }
        Map::Direct { width, height } => LayoutDetail {
            main_area_cells: *width as usize * *height as usize,
            pickup_cells: 0,
            drop_cells: 0,
            grid: String::new(),
            info,
        },
    }
}

/// The routes of this module.
pub fn router(state: &AppState) -> axum::Router<AppState> {
    let layout_limit = axum::extract::DefaultBodyLimit::max(state.limits.max_layout_bytes);
    axum::Router::new().route("/v1/layouts", axum::routing::get(list)).route(
        "/v1/layouts/{name}",
        axum::routing::get(get).put(put).delete(delete).layer(layout_limit),
    )
}

/// List the built-in and registered layouts.
#[utoipa::path(
    get, path = "/v1/layouts", operation_id = "listLayouts", tag = "layouts",
    responses(
        (status = 200, description = "All layouts", body = LayoutList),
    )
)]
pub async fn list(State(state): State<AppState>) -> Result<ApiJson<LayoutList>, ApiError> {
    let mut layouts = Vec::new();
    for name in dcmrta_layout::BUILTIN_NAMES {
        let entry = if *name == "direct" {
            state.registry.resolve("direct", None, None).await?
        } else {
            match state.registry.builtin(name) {
                Some(e) => e,
                None => continue,
            }
        };
        let mut i = info(&entry);
        i.name = (*name).to_owned();
        layouts.push(i);
    }
    for stored in
        state.registry.db().layouts().await.map_err(|e| state.registry.db().unavailable(e))?
    {
        layouts.push(LayoutInfo {
            name: stored.name,
            builtin: false,
            width: u32::try_from(stored.width).unwrap_or(0),
            height: u32::try_from(stored.height).unwrap_or(0),
            revision: Some(stored.revision),
        });
    }
    Ok(ApiJson(LayoutList { layouts }))
}

/// One layout: size, region counts and the grid as text.
#[utoipa::path(
    get, path = "/v1/layouts/{name}", operation_id = "getLayout", tag = "layouts",
    params(("name" = String, Path, description = "Layout name")),
    responses(
        (status = 200, description = "The layout", body = LayoutDetail),
    )
)]
pub async fn get(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> Result<ApiJson<LayoutDetail>, ApiError> {
    let entry = if name == "direct" {
        Some(state.registry.resolve("direct", None, None).await?)
    } else if let Some(e) = state.registry.builtin(&name) {
        Some(e)
    } else if is_builtin(&name) {
        None
    } else {
        state.registry.registered(&name).await?
    };
    let entry = entry.ok_or_else(|| ApiError::NotFound(format!("no layout named '{name}'")))?;
    let mut d = detail(&entry);
    d.info.name = name;
    Ok(ApiJson(d))
}

/// Register or replace a layout (admin). The body is the layout text: MovingAI `.map`, SBPL
/// `.cfg` or the JSON grid format, recognised by its content.
#[utoipa::path(
    put, path = "/v1/layouts/{name}", operation_id = "putLayout", tag = "layouts",
    params(("name" = String, Path, description = "Layout name: 1-64 of A-Z a-z 0-9 _ - .")),
    request_body(content = String, content_type = "text/plain", description = "Layout text"),
    responses(
        (status = 200, description = "Replaced", body = LayoutInfo),
        (status = 201, description = "Created", body = LayoutInfo),
    ),
    security(("admin_token" = []))
)]
pub async fn put(
    State(state): State<AppState>,
    Path(name): Path<String>,
    _admin: Admin,
    body: Result<String, StringRejection>,
) -> Result<(StatusCode, ApiJson<LayoutInfo>), ApiError> {
    let body = body.map_err(|e| {
        ApiError::unreadable_upload(
            &e,
            e.status(),
            e.body_text(),
            ("the layout", state.limits.max_layout_bytes),
            |reason| ApiError::BadLayout(format!("the body is not UTF-8 text: {reason}")),
        )
    })?;

    let (entry, replaced) = state.registry.put(&name, body).await?;
    let status = if replaced { StatusCode::OK } else { StatusCode::CREATED };
    Ok((status, ApiJson(info(&entry))))
}

/// Delete a registered layout (admin).
#[utoipa::path(
    delete, path = "/v1/layouts/{name}", operation_id = "deleteLayout", tag = "layouts",
    params(("name" = String, Path, description = "Layout name")),
    responses(
        (status = 204, description = "Deleted"),
    ),
    security(("admin_token" = []))
)]
pub async fn delete(
    State(state): State<AppState>,
    Path(name): Path<String>,
    _admin: Admin,
) -> Result<StatusCode, ApiError> {
    if state.registry.delete(&name).await? {
        Ok(StatusCode::NO_CONTENT)
    } else {
        Err(ApiError::NotFound(format!("no registered layout named '{name}'")))
    }
}
