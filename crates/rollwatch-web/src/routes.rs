//! The routes of both servers, their access rule and their headers: the cab server's
//! (`server`), or with a fleet the office server's (`office_routes`).

use axum::Router;
use axum::middleware;
use axum::routing::get;

use crate::office_routes;
use crate::server::{
    AppState, asset, cab_page, cab_status, cab_stream, event_page, not_found, office_page,
    page_config, require_token, security_headers,
};

/// The routes, their access rule and headers: the cab server's, or with a fleet the
/// office server's.
pub fn router(state: AppState) -> Router {
    let routes = Router::new()
        .route("/assets/{name}", get(asset))
        .route("/api/config", get(page_config));
    let routes = if state.fleet.is_some() {
        routes
            .route("/", get(office_page))
            .route("/tractor/{name}", get(cab_page))
            .route("/event/{tractor}/{id}", get(event_page))
            .route("/api/fleet/stream", get(office_routes::office_stream))
            .route("/api/fleet/office", get(office_routes::office_now))
            .route(
                "/api/fleet/tractor/{name}/stream",
                get(office_routes::tractor_stream),
            )
            .route(
                "/api/fleet/event/{tractor}/{id}",
                get(office_routes::event_series),
            )
    } else {
        routes
            .route("/", get(cab_page))
            .route("/api/cab/stream", get(cab_stream))
            .route("/api/cab/status", get(cab_status))
    };
    routes
        .fallback(not_found)
        .layer(middleware::from_fn_with_state(state.clone(), require_token))
        .layer(middleware::from_fn_with_state(
            state.clone(),
            security_headers,
        ))
        .with_state(state)
}
