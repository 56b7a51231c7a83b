//! The server: an axum app that owns simulation sessions. Only this library (and the
//! binary's `serve`) knows HTTP, WebSocket and async; each session's solver runs on its own OS thread (`session`), never on
//! a tokio worker.
//!
//! # Layout, from the bottom up
//! Each layer imports only the layers below it (`farm-studio look src/server` finds no circle).
//! - Foundations: `config` (limits and token), `error` (the one JSON error shape and its
//!   `ErrorCode`s; every other error becomes an `ApiError` there), `channel_ids` (small
//!   stable numbers per session, for the Foxglove channels), `schemas` (the schema
//!   helpers the types point at), `metrics` (the counters), `interrupts` (how a command
//!   reaches a runner in the middle of a long step), `settle`, `listener` (the accept loop:
//!   connection cap, header deadline).
//! - The session core, which knows no HTTP: `session` (the live runner thread and its
//!   commands), `frames` (its latest encoded frames, one `watch` cell per stream variant;
//!   `frame_buffers`, the buffers they are encoded into, recycled),
//!   `session_views` (what a snapshot shows of a recording and a
//!   replay), `session_error` (what a runner refuses), `replay_runner` (the replay runner
//!   thread), `manager` (sessions by id, and the limits).
//! - Shared by the handlers: `state` (`AppState`), `extract` (the JSON body reader),
//!   `recording_plan` (checking and starting a recording, locating a recording file),
//!   `params_change` (a session's parameters from a JSON subset: PATCH and Foxglove).
//! - Handlers, one resource each: `sessions`, `recordings`, `replays`, `stream` (the
//!   WebSocket), `foxglove` (the Foxglove WebSocket endpoint; its messages in
//!   `foxglove_wire`), `surface` (a session's frame as a surface mesh), `presets`, `materials`,
//!   `web` (the embedded browser viewer), `metrics_page` (`GET /metrics`); `openapi`
//!   assembles their document.
//! - Middleware: `guard` (host, origin, token), `cors`.
//! - This file: the routes, `serve` and the shutdown.

// Every public item carries a doc comment; the compiler checks it, clippy's -D warnings makes
// it an error.
#![warn(missing_docs)]

pub mod backend;
pub mod channel_ids;
pub mod config;
pub mod cors;
pub mod error;
pub mod extract;
pub mod foxglove;
pub mod foxglove_wire;
mod frame_buffers;
pub mod frames;
pub mod guard;
mod interrupts;
pub mod listener;
pub mod manager;
pub mod materials;
pub mod metrics;
pub mod metrics_page;
pub mod openapi;
pub mod params_change;
pub mod presets;
pub mod recording_plan;
pub mod recordings;
pub mod replay_runner;
pub mod replays;
pub mod schemas;
pub mod session;
pub mod session_error;
pub mod session_views;
pub mod sessions;
pub mod settle;
pub mod state;
pub mod stream;
pub mod surface;
pub mod web;

use std::future::Future;
use std::sync::Arc;

use axum::extract::DefaultBodyLimit;
use axum::routing::{get, patch, post};
use axum::Router;
use tokio::net::TcpListener;
use tokio::sync::watch;
use tracing::{info, warn};

use backend::{Backend, GpuAccess};

pub use config::{ServerConfig, ServerLimits};
pub use manager::SessionManager;
use session::{Pace, RunOptions};
pub use state::AppState;

use pbf_sim::Preset;

/// The routes, with the state.
pub fn app(state: AppState) -> Router {
    let body_limit = state.config.limits.max_body_bytes;
    let api = Router::new()
        .route("/sessions", post(sessions::create).get(sessions::list))
        .route(
            "/sessions/{id}",
            get(sessions::get).delete(sessions::delete),
        )
        .route("/sessions/{id}/params", patch(sessions::patch_params))
        .route("/sessions/{id}/options", patch(sessions::set_options))
        .route("/sessions/{id}/pause", post(sessions::pause))
        .route("/sessions/{id}/resume", post(sessions::resume))
        .route("/sessions/{id}/step", post(sessions::step))
        .route("/sessions/{id}/reset", post(sessions::reset))
        .route("/sessions/{id}/stream", get(stream::stream))
        .route("/foxglove", get(foxglove::foxglove))
        .route("/sessions/{id}/surface", get(surface::surface))
        .route("/presets", get(presets::list))
        .route("/materials", get(materials::list))
        .route(
            "/sessions/{id}/recording",
            post(recordings::start).delete(recordings::stop),
        )
        .route("/recordings", get(recordings::list))
        .route(
            "/recordings/{name}",
            get(recordings::download).delete(recordings::delete),
        )
        .route("/replays", post(replays::create_replay))
        .route("/replays/{id}", patch(replays::patch_replay))
        .route("/replays/{id}/seek", post(replays::seek))
        .route("/openapi.json", get(openapi::serve))
        .route("/healthz", get(sessions::healthz));
    Router::new()
        .nest("/api/v1", api)
        .route("/healthz", get(sessions::healthz))
        .route("/metrics", get(metrics_page::serve))
        .route("/", get(web::index))
        .fallback(web::file_or_not_found)
        .layer(DefaultBodyLimit::max(body_limit))
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            cors::layer,
        ))
        // Outermost: host, origin and token are checked before anything else runs.
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            guard::layer,
        ))
        .with_state(state)
}

/// Serves on `listener` until `shutdown` resolves; then closes every viewer with a close
/// frame, stops every runner and returns.
pub async fn serve(
    listener: TcpListener,
    config: ServerConfig,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    // Opening a GPU blocks (the driver's enumeration); a failure is kept and told to whoever
    // asks for a GPU session, the CPU sessions run regardless.
    let (enabled, adapter) = (config.gpu, config.gpu_adapter.clone());
    let gpu = tokio::task::spawn_blocking(move || GpuAccess::open(enabled, adapter.as_deref()))
        .await
        .map_err(std::io::Error::other)?;
    match &gpu {
        GpuAccess::Off => {}
        GpuAccess::Ready(gpu) => info!("GPU sessions step on {}", gpu.describe()),
        GpuAccess::Missing(why) => warn!("--gpu: {why}; sessions step on the CPU only"),
    }
    let manager = Arc::new(SessionManager::new(config.limits, gpu));
    let (stop_tx, stop_rx) = watch::channel(false);
    // Recordings a crash left unfinished are finished (summary, index) before anything else.
    let dir = config.data_dir.clone();
    let recovered =
        tokio::task::spawn_blocking(move || pbf_record::catalog::recover_unfinished(&dir))
            .await
            .map_err(std::io::Error::other)?;
    for (name, outcome) in recovered {
        match outcome {
            Ok(report) => info!(
                "recovered the unfinished recording {name}: {} frames up to its last flush",
                report.frames
            ),
            Err(e) => warn!("cannot read or recover the recording {name}, left as it is: {e}"),
        }
    }
    if config.demo {
        start_demos(&manager, config.demo_loop).await?;
    }
    let state = AppState {
        surface_jobs: Arc::new(tokio::sync::Semaphore::new(config.limits.max_surface_jobs)),
        metrics: manager.metrics.clone(),
        manager: manager.clone(),
        config: Arc::new(config),
        shutdown: stop_rx,
        foxglove_clients: Default::default(),
        foxglove_channels: Default::default(),
    };
    let graceful = async move {
        shutdown.await;
        // Viewers close first, so the graceful shutdown does not wait on their sockets.
        let _ = stop_tx.send(true);
    };
    let connections = listener::ConnectionLimits {
        max_connections: state.config.limits.max_connections,
        header_timeout: std::time::Duration::from_secs(state.config.limits.header_timeout_s),
    };
    listener::serve(listener, app(state), connections, graceful).await?;
    for session in manager.drain() {
        session.stop().await;
    }
    Ok(())
}

/// The demo sessions: `honey_drop` running, and `honey_pour` paused at step 0 (two demos
/// stepping at once would share the cores and both lag; the viewer's Play starts the second).
async fn start_demos(manager: &Arc<SessionManager>, demo_loop: bool) -> std::io::Result<()> {
    let demo = RunOptions {
        pace: Pace::Realtime,
        publish_every: 1,
        max_steps: None,
        loop_when_settled: demo_loop,
    };
    for (preset, paused) in [(Preset::HoneyDrop, false), (Preset::HoneyPour, true)] {
        let (scene, params) = preset.build(None).expect("the demo presets are valid");
        let (manager, options) = (manager.clone(), demo);
        let session = tokio::task::spawn_blocking(move || {
            manager.create_with(scene, params, options, Backend::Cpu, paused)
        })
        .await
        .map_err(std::io::Error::other)?
        .map_err(|e| std::io::Error::other(e.message))?;
        let state = if paused {
            "paused at step 0 (Play starts it)"
        } else {
            "running"
        };
        info!("demo session {} ({}): {state}", session.id, preset.name());
    }
    Ok(())
}

/// Resolves on SIGINT or SIGTERM.
pub async fn shutdown_signal() {
    let interrupt = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut signal) => {
                signal.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        _ = interrupt => {}
        _ = terminate => {}
    }
}
