//! What the server is configured with: its limits, its token and its data directory.

use std::path::PathBuf;

/// Limits on what clients may create. Each is a `serve` flag and a `PBF_` environment variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ServerLimits {
    /// Sessions at once. Default 8.
    pub max_sessions: usize,
    /// Particles in one session. Default 500,000.
    pub max_particles_per_session: usize,
    /// Particles in all sessions together. Default 2,000,000.
    pub max_total_particles: usize,
    /// Viewers of one session's stream. Default 32.
    pub max_viewers: usize,
    /// Largest request body, bytes. Default 1 MiB.
    pub max_body_bytes: usize,
    /// Replays at once (they do not count against `max_sessions`). Default 4.
    pub max_replays: usize,
    /// Largest recording, bytes: a recording that grows past it is stopped (its file
    /// finished) with state `failed`. Default 10 GiB.
    pub max_recording_bytes: u64,
    /// Surface reconstructions (`GET /sessions/{id}/surface`) at once; a request beyond it
    /// is answered 429 at once. Each one uses every core for up to a second or two (128,000
    /// particles: about 0.4 s on 2 cores). 0 turns the route off. Default 1.
    pub max_surface_jobs: usize,
    /// Connections at once, WebSockets included; one more is closed when accepted. Default
    /// 512.
    pub max_connections: usize,
    /// Foxglove clients connected at once (`GET /api/v1/foxglove`); one more is refused
    /// with 429. Default 8.
    pub max_foxglove_clients: usize,
    /// Seconds a client has to send a request's headers (from the request's first byte, or
    /// the connection's opening); a slower one is disconnected. Default 10.
    pub header_timeout_s: u64,
}

impl Default for ServerLimits {
    fn default() -> Self {
        Self {
            max_sessions: 8,
            max_particles_per_session: 500_000,
            max_total_particles: 2_000_000,
            max_viewers: 32,
            max_body_bytes: 1 << 20,
            max_replays: 4,
            max_recording_bytes: 10 << 30,
            max_surface_jobs: 1,
            max_connections: 512,
            max_foxglove_clients: 8,
            header_timeout_s: 10,
        }
    }
}

/// The `--allowed-host` that accepts any host (what `guard.rs` checks against).
pub const ANY_HOST: &str = "*";

/// The default data directory: `./recordings`.
pub const DEFAULT_DATA_DIR: &str = "recordings";

/// The server's configuration.
#[derive(Clone, Debug)]
pub struct ServerConfig {
    /// The limits.
    pub limits: ServerLimits,
    /// When set, every route but the health checks and the OpenAPI document requires
    /// `Authorization: Bearer <token>` (or `?token=` on a GET); see `public_read`.
    pub token: Option<String>,
    /// Start the demo sessions at boot: `honey_drop` running and `honey_pour` paused at
    /// step 0.
    pub demo: bool,
    /// The demo sessions start again once settled (`loop_when_settled`), so a page opened at
    /// any time shows honey falling. Default true.
    pub demo_loop: bool,
    /// Origins allowed to call the API from another site's page (CORS). None by default: the
    /// viewer is served from the same origin and needs none.
    pub cors_origins: Vec<String>,
    /// Where recordings are written, listed and replayed from (created at the first
    /// recording). Default [`DEFAULT_DATA_DIR`].
    pub data_dir: PathBuf,
    /// The host names (or addresses) requests may name in `Host`; `*` is any. Default
    /// `127.0.0.1`, `localhost` and `::1` (the binary adds its bind address, or `*` when
    /// bound to all interfaces).
    pub allowed_hosts: Vec<String>,
    /// With a token: let GETs through without it (the stream, the recordings, the sessions);
    /// mutating routes still need it. Default false.
    pub public_read: bool,
    /// Open a GPU at start, so that sessions may ask for `backend: "gpu"` (`--gpu`). Default
    /// false: every session steps on the CPU.
    pub gpu: bool,
    /// With `gpu`: the adapter to open, by a part of its name, case-insensitive
    /// (`--gpu-adapter`). Default: the best one (a discrete GPU first).
    pub gpu_adapter: Option<String>,
}

/// The hosts a server bound to `bind` answers to when none are configured: any, when bound
/// to all interfaces (a container, a LAN server: name them with `--allowed-host` to check);
/// else the bound address and the loopback names.
pub fn default_allowed_hosts(bind: std::net::SocketAddr) -> Vec<String> {
    if bind.ip().is_unspecified() {
        return vec![ANY_HOST.to_string()];
    }
    let mut hosts = vec![bind.ip().to_string()];
    for name in ["localhost", "127.0.0.1", "::1"] {
        if !hosts.iter().any(|h| h == name) {
            hosts.push(name.to_string());
        }
    }
    hosts
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            limits: ServerLimits::default(),
            token: None,
            demo: false,
            demo_loop: true,
            cors_origins: Vec::new(),
            data_dir: PathBuf::from(DEFAULT_DATA_DIR),
            allowed_hosts: ["127.0.0.1", "localhost", "::1"].map(String::from).to_vec(),
            public_read: false,
            gpu: false,
            gpu_adapter: None,
        }
    }
}
