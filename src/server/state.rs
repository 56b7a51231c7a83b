//! What every handler shares: the sessions, the configuration and the server's counters.

use std::sync::atomic::AtomicUsize;
use std::sync::Arc;

use tokio::sync::watch;

use super::channel_ids::ChannelIds;
use super::config::ServerConfig;
use super::manager::SessionManager;
use super::metrics::Metrics;

/// What every handler shares.
#[derive(Clone)]
pub struct AppState {
    /// The sessions.
    pub manager: Arc<SessionManager>,
    /// The configuration.
    pub config: Arc<ServerConfig>,
    /// Turns true when the server shuts down (viewers close).
    pub shutdown: watch::Receiver<bool>,
    /// The counters behind `/metrics`.
    pub metrics: Arc<Metrics>,
    /// Foxglove clients connected (`--max-foxglove-clients`).
    pub foxglove_clients: Arc<AtomicUsize>,
    /// The Foxglove channel ids of the sessions, stable for the server's life.
    pub foxglove_channels: Arc<ChannelIds>,
    /// Permits for surface reconstructions at once (`--max-surface-jobs`).
    pub surface_jobs: Arc<tokio::sync::Semaphore>,
}
