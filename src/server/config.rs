//! What the server is configured with: its limits and its token.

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
}

impl Default for ServerLimits {
    fn default() -> Self {
        Self {
            max_sessions: 8,
            max_particles_per_session: 500_000,
            max_total_particles: 2_000_000,
            max_viewers: 32,
            max_body_bytes: 1 << 20,
        }
    }
}

/// The server's configuration.
#[derive(Clone, Debug, Default)]
pub struct ServerConfig {
    /// The limits.
    pub limits: ServerLimits,
    /// When set, mutating routes and the stream require `Authorization: Bearer <token>` (or
    /// `?token=` on the stream).
    pub token: Option<String>,
    /// Start a demo honey session at boot.
    pub demo: bool,
    /// Origins allowed to call the API from another site's page (CORS). None by default: the
    /// viewer is served from the same origin and needs none.
    pub cors_origins: Vec<String>,
}
