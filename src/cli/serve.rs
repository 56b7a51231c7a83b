//! `pbf-server serve` (the default command): the API and the demo sessions until a signal.

use std::io::Write as _;
use std::path::PathBuf;

use anyhow::{Context as _, Result};

use pbf_server::{ServerConfig, ServerLimits};
use pbf_sim::Simd;

#[derive(clap::Args, Clone)]
pub(crate) struct ServeArgs {
    /// Address to listen on (port 0 picks a free port).
    #[arg(long, env = "PBF_BIND", default_value = "127.0.0.1:8080")]
    bind: std::net::SocketAddr,
    /// Require this bearer token on every route but the health checks and the OpenAPI
    /// document (reads too, unless --public-read).
    #[arg(long, env = "PBF_TOKEN")]
    token: Option<String>,
    /// Do not start the demo honey sessions.
    #[arg(long, env = "PBF_NO_DEMO")]
    no_demo: bool,
    /// The demo sessions start again once their honey has settled (the session option
    /// `loop_when_settled`), so a page opened at any time shows honey falling.
    #[arg(long, env = "PBF_DEMO_LOOP", default_value_t = true, action = clap::ArgAction::Set, value_name = "BOOL")]
    demo_loop: bool,
    /// Sessions at once.
    #[arg(long, env = "PBF_MAX_SESSIONS", default_value_t = ServerLimits::default().max_sessions)]
    max_sessions: usize,
    /// Particles in one session.
    #[arg(long, env = "PBF_MAX_PARTICLES", default_value_t = ServerLimits::default().max_particles_per_session)]
    max_particles: usize,
    /// Particles in all sessions together.
    #[arg(long, env = "PBF_MAX_TOTAL_PARTICLES", default_value_t = ServerLimits::default().max_total_particles)]
    max_total_particles: usize,
    /// Viewers of one session.
    #[arg(long, env = "PBF_MAX_VIEWERS", default_value_t = ServerLimits::default().max_viewers)]
    max_viewers: usize,
    /// Largest request body, bytes.
    #[arg(long, env = "PBF_MAX_BODY_BYTES", default_value_t = ServerLimits::default().max_body_bytes)]
    max_body_bytes: usize,
    /// An origin allowed to call the API cross-site (CORS); repeat or comma-separate. None by
    /// default.
    #[arg(long = "cors-origin", env = "PBF_CORS_ORIGINS", value_delimiter = ',')]
    cors_origins: Vec<String>,
    /// Where recordings are written and replayed from (created at the first recording).
    #[arg(long, env = "PBF_DATA_DIR", default_value = pbf_server::config::DEFAULT_DATA_DIR)]
    data_dir: PathBuf,
    /// Replays at once.
    #[arg(long, env = "PBF_MAX_REPLAYS", default_value_t = ServerLimits::default().max_replays)]
    max_replays: usize,
    /// Largest recording, bytes; one that grows past it is stopped (finished, state failed).
    #[arg(long, env = "PBF_MAX_RECORDING_BYTES", default_value_t = ServerLimits::default().max_recording_bytes)]
    max_recording_bytes: u64,
    /// Surface reconstructions (GET /sessions/{id}/surface) at once; more are answered 429.
    /// 0 turns the route off.
    #[arg(long, env = "PBF_MAX_SURFACE_JOBS", default_value_t = ServerLimits::default().max_surface_jobs)]
    max_surface_jobs: usize,
    /// A host name requests may name (Host header); repeat or comma-separate. Default: the
    /// bind address, localhost, 127.0.0.1 and ::1, or any host when bound to 0.0.0.0 or ::.
    /// `*` allows any.
    #[arg(
        long = "allowed-host",
        env = "PBF_ALLOWED_HOSTS",
        value_delimiter = ','
    )]
    allowed_hosts: Vec<String>,
    /// With --token: GETs (sessions, stream, recordings, metrics) work without it.
    #[arg(long, env = "PBF_PUBLIC_READ")]
    public_read: bool,
    /// Connections at once (WebSockets included); more are closed when accepted.
    #[arg(long, env = "PBF_MAX_CONNECTIONS", default_value_t = ServerLimits::default().max_connections)]
    max_connections: usize,
    /// Foxglove clients connected at once (`/api/v1/foxglove`); one more is refused with 429.
    #[arg(long, env = "PBF_MAX_FOXGLOVE_CLIENTS", default_value_t = ServerLimits::default().max_foxglove_clients)]
    max_foxglove_clients: usize,
    /// Seconds a client has to send a request's headers; a slower one is disconnected.
    #[arg(long, env = "PBF_HEADER_TIMEOUT", default_value_t = ServerLimits::default().header_timeout_s,
          value_parser = clap::value_parser!(u64).range(1..=3600))]
    header_timeout: u64,
    /// Open a GPU (Vulkan) at start, so that sessions may ask for `"backend": "gpu"`. Without
    /// an adapter the server still starts and says why; GPU sessions are then refused (422).
    #[arg(long, env = "PBF_GPU")]
    gpu: bool,
    /// With --gpu: the adapter to open, by a part of its name (case-insensitive; default the
    /// best: a discrete GPU, then an integrated one, then Mesa's lavapipe on the CPU).
    #[arg(long, env = "PBF_GPU_ADAPTER", requires = "gpu")]
    gpu_adapter: Option<String>,
}

/// Runs `serve` on its own tokio runtime until SIGINT or SIGTERM.
pub(crate) fn serve(args: ServeArgs) -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .init();
    let config = ServerConfig {
        limits: ServerLimits {
            max_sessions: args.max_sessions,
            max_particles_per_session: args.max_particles,
            max_total_particles: args.max_total_particles,
            max_viewers: args.max_viewers,
            max_body_bytes: args.max_body_bytes,
            max_replays: args.max_replays,
            max_recording_bytes: args.max_recording_bytes,
            max_surface_jobs: args.max_surface_jobs,
            max_connections: args.max_connections,
            max_foxglove_clients: args.max_foxglove_clients,
            header_timeout_s: args.header_timeout,
        },
        token: args.token.clone(),
        demo: !args.no_demo,
        demo_loop: args.demo_loop,
        cors_origins: args.cors_origins.clone(),
        data_dir: args.data_dir.clone(),
        allowed_hosts: if args.allowed_hosts.is_empty() {
            pbf_server::config::default_allowed_hosts(args.bind)
        } else {
            args.allowed_hosts.clone()
        },
        public_read: args.public_read,
        gpu: args.gpu,
        gpu_adapter: args.gpu_adapter.clone(),
    };
    let runtime = tokio::runtime::Runtime::new().context("cannot start the async runtime")?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(args.bind)
            .await
            .with_context(|| format!("cannot listen on {}", args.bind))?;
        let address = listener.local_addr()?;
        println!("pbf-server listening: open http://{address}/");
        tracing::info!(
            "solver: {} threads, SIMD path {} (PBF_SIMD to choose)",
            rayon::current_num_threads(),
            Simd::default_path()
        );
        pbf_server::serve(listener, config, pbf_server::shutdown_signal())
            .await
            .context("the server stopped with an error")
    })?;
    // Not println!: with nobody reading stdout any more (a closed pipe) it would panic at
    // the very end of a clean shutdown.
    let _ = writeln!(std::io::stdout(), "pbf-server stopped");
    Ok(())
}
