//! `GET /metrics`: the server's counters (`metrics.rs`) in the Prometheus text format
//! (version 0.0.4), with the sessions and viewers of the moment.

use std::sync::atomic::Ordering;

use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;

use super::state::AppState;

/// The metrics page.
pub async fn serve(State(state): State<AppState>) -> impl IntoResponse {
    let sessions = state.manager.all();
    let viewers: u64 = sessions
        .iter()
        .map(|s| s.viewers.load(Ordering::Relaxed) as u64)
        .sum();
    (
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        state
            .metrics
            .prometheus_text(sessions.len() as u64, viewers),
    )
}
