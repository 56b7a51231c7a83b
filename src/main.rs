//! The `pbf-server` command line: `serve` (the default), `run` (headless), `bench` (the solver
//! benchmark), `recover` (an unfinished recording into a finished one), `validate` (a
//! published law, run and fitted), `export` (a recording's frames as meshes or particle files).

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context as _, Result};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

mod cli;

use cli::export::{Export, ExportRequest, What};
use pbf_proto::overrides;
use pbf_record::{FrameIn, RecordOptions, Recorder, RecorderState, RecordingStart};
use pbf_server::{ServerConfig, ServerLimits};
use pbf_sim::Simd;
use pbf_sim::{Limits, Material, Preset, Scene, SimError, SimParams, World, WorldStatus};
use pbf_surface::SurfaceOverrides;
use pbf_validate::bench;
use pbf_validate::coil::{self, CoilConfig};
use pbf_validate::huppert::{self, HuppertConfig, HuppertReport};

#[derive(Parser)]
#[command(
    name = "pbf-server",
    version,
    about = "Position Based Fluids simulation, honey above all"
)]
#[command(args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// `serve`'s flags also work without the subcommand (`pbf-server --bind 0.0.0.0:8080`).
    #[command(flatten)]
    serve: ServeArgs,
}

#[derive(Subcommand)]
enum Command {
    /// Serve the API (and the demo honey sessions) until SIGINT or SIGTERM. The default.
    Serve(ServeArgs),
    /// Run a scene headless with a progress bar and print a summary.
    Run(RunArgs),
    /// Benchmark the solver: the dam break at several sizes (a 1 m water column, spacing
    /// 0.05 m, h 0.1 m, 4 iterations per sub-step), one scene from its start with --scene, or
    /// the surface reconstruction with --mesh.
    Bench(BenchArgs),
    /// Rewrite an unfinished recording (a crash, a kill) into a finished, indexed one: every
    /// frame up to its last flush.
    Recover(RecoverArgs),
    /// Run a validation against a published law and print the fit: `huppert` (a viscous
    /// puddle spreading on a no-slip floor, r_N ~ t^(1/8)).
    Validate(ValidateArgs),
    /// Write a recording's frames as surface meshes (marching cubes) or particle files, one
    /// file per frame (`frame_000042.ply`, by step), for Blender, Houdini or ParaView.
    Export(ExportArgs),
}

/// What `export` writes.
#[derive(clap::ValueEnum, Clone, Copy)]
enum ExportWhat {
    /// The fluid's surface, reconstructed by marching cubes over an SPH level set.
    Mesh,
    /// The particles as recorded, with their speeds when recorded.
    Particles,
}

#[derive(clap::Args)]
struct ExportArgs {
    /// The recording (an MCAP file of this server, finished or not).
    recording: PathBuf,
    /// The directory to write into (created when missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Meshes or particles.
    #[arg(long, value_enum, default_value = "mesh")]
    what: ExportWhat,
    /// File format: ply, obj or vtk for meshes; ply, vtk or bgeo for particles.
    #[arg(long, default_value = "ply")]
    format: String,
    /// One file every this many recorded frames.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    every: u32,
    /// First simulated time to export, s (default: the first frame).
    #[arg(long, value_name = "T", allow_negative_numbers = true)]
    from: Option<f64>,
    /// Last simulated time to export, s (default: the last frame).
    #[arg(long, value_name = "T", allow_negative_numbers = true)]
    to: Option<f64>,
    /// Overwrite files of the same names in DIR.
    #[arg(long)]
    force: bool,
    /// Particle radius r, m: each particle stands for a volume (2 r)³ (default: half the
    /// recording's particle spacing).
    #[arg(long, value_name = "M")]
    particle_radius: Option<f32>,
    /// Smoothing length, m: the kernel reaches twice it (default: half the recording's
    /// smoothing radius h).
    #[arg(long, value_name = "M")]
    smoothing_length: Option<f32>,
    /// Marching-cubes cell edge, m (default: 0.75 x the particle radius).
    #[arg(long, value_name = "M")]
    cube_size: Option<f32>,
    /// Surface density as a fraction of the rest density (default 0.6).
    #[arg(long, value_name = "FRACTION")]
    iso_level: Option<f32>,
    /// Threads for the reconstruction (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Print the summary as one JSON object.
    #[arg(long)]
    json: bool,
}

/// The laws `validate` knows.
#[derive(clap::ValueEnum, Clone, Copy)]
enum Law {
    /// Huppert (1982): axisymmetric viscous gravity current, r_N = 0.8939 (g V³/3 nu)^(1/8) t^(1/8).
    Huppert,
    /// Liquid rope coiling on the honey_coil preset: Omega R = U1, and over a sweep of the flow
    /// rate, Omega ~ (g Q³ / (nu a⁸))^(1/4) (Ribe 2004).
    Coil,
}

#[derive(clap::Args)]
struct ValidateArgs {
    /// The law.
    law: Law,
    /// Particles in the released puddle (about: the lattice under the profile).
    #[arg(long, default_value_t = HuppertConfig::default().particles)]
    particles: usize,
    /// Height over radius of the released similarity profile.
    #[arg(long, default_value_t = HuppertConfig::default().aspect)]
    aspect: f32,
    /// Particle spacing, m (h is twice it).
    #[arg(long, default_value_t = HuppertConfig::default().spacing)]
    spacing: f32,
    /// Dynamic viscosity, Pa·s.
    #[arg(long, default_value_t = HuppertConfig::default().viscosity)]
    viscosity: f32,
    /// Simulated seconds to run.
    #[arg(long, default_value_t = HuppertConfig::default().duration)]
    duration: f64,
    /// Fit the samples from this time on, s.
    #[arg(long, default_value_t = HuppertConfig::default().fit_from)]
    fit_from: f64,
    /// Sub-steps per 1/60 s step [default: huppert 1, coil the preset's 4].
    #[arg(long)]
    substeps: Option<u32>,
    /// Density-constraint iterations per sub-step [default: huppert 6, coil the preset's 4].
    #[arg(long)]
    iterations: Option<u32>,
    /// Relative residual at which the viscosity solve stops [default: huppert 1e-3, coil the
    /// preset's 1e-2].
    #[arg(long)]
    viscosity_tolerance: Option<f32>,
    /// coil: the flow rates to run, as multiples of the preset's (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "0.5,1,2")]
    flow_scales: Vec<f64>,
    /// coil: simulated time of each run, in fall times H / U0 (0.7 s at flow scale 1).
    #[arg(long, default_value_t = CoilConfig::default().duration_falls)]
    duration_falls: f64,
    /// coil: start of the fitted window, in fall times.
    #[arg(long, default_value_t = CoilConfig::default().fit_from_falls)]
    fit_from_falls: f64,
    /// Solver threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Write the samples to this CSV file. huppert: every step (time, radius, front, centre
    /// height, max speed, CG iterations), with the fit and the law as comment lines
    /// (`scripts/plot_huppert.py` draws it). coil: one row per run (flow rate, speeds, rope
    /// radius, Omega, R, the ratios; `scripts/plot_coil.py` draws it).
    #[arg(long, value_name = "FILE")]
    csv: Option<PathBuf>,
    /// Print the report as one JSON object instead of a summary.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
struct RecoverArgs {
    /// The unfinished recording.
    broken: PathBuf,
    /// Where to write the finished one (must not exist).
    fixed: PathBuf,
}

#[derive(clap::Args, Clone)]
struct ServeArgs {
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
    /// Seconds a client has to send a request's headers; a slower one is disconnected.
    #[arg(long, env = "PBF_HEADER_TIMEOUT", default_value_t = ServerLimits::default().header_timeout_s,
          value_parser = clap::value_parser!(u64).range(1..=3600))]
    header_timeout: u64,
}

#[derive(clap::Args)]
struct RunArgs {
    /// A preset name (report2018, dam_break, honey_drop, honey_pour, honey_coil) or a scene JSON file.
    #[arg(long, default_value = "honey_drop")]
    scene: String,
    /// A JSON file of parameters; any subset, over the preset's (or Table 1 for a file scene)
    /// and over --material; a `material` key in it works too.
    #[arg(long)]
    params: Option<PathBuf>,
    /// A material (honey_20c, honey_30c, honey_40c, water): its density (kg/m³) and viscosity
    /// (Pa·s) over the preset's parameters; fields of --params override it.
    #[arg(long)]
    material: Option<String>,
    /// Particle count for a preset (it fills to it).
    #[arg(long)]
    particles: Option<usize>,
    /// Steps to run.
    #[arg(long, default_value_t = 150)]
    steps: u64,
    /// Solver threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Most particles a scene may hold.
    #[arg(long, env = "PBF_MAX_PARTICLES", default_value_t = Limits::default().max_particles)]
    max_particles: usize,
    /// Print the summary as one JSON object.
    #[arg(long)]
    json: bool,
    /// Record the run into this MCAP file (never overwritten).
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
    /// With --record: one frame every this many steps.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=1000))]
    record_every: u32,
}

#[derive(clap::Args)]
struct BenchArgs {
    /// Particle counts, comma separated (default 8000,32000,128000; with --mesh
    /// 32000,128000; with --scene one count, the preset's own by default).
    #[arg(long, value_delimiter = ',')]
    particles: Vec<usize>,
    /// Timed sub-steps per size for the per-sub-step figure (default 30); with --scene, timed
    /// steps (default 120).
    #[arg(long)]
    steps: Option<usize>,
    /// Instead of the dam-break sizes, run this scene from its start and time every step: a
    /// preset name (report2018, dam_break, honey_drop, honey_pour, honey_coil) or a scene JSON file.
    #[arg(long, conflicts_with_all = ["viscosity", "mesh"])]
    scene: Option<String>,
    /// With --scene: untimed steps before the timed ones (to time a later stage of the flow).
    #[arg(long, default_value_t = 0, requires = "scene")]
    warmup: u64,
    /// With --scene: a JSON file of parameters over the scene's (as `run --params`).
    #[arg(long, requires = "scene")]
    params: Option<PathBuf>,
    /// With --scene: a material over the scene's parameters (as `run --material`).
    #[arg(long, requires = "scene")]
    material: Option<String>,
    /// Solver threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// One JSON object per line and size instead of a table.
    #[arg(long)]
    json: bool,
    /// Also time the viscosity solve at this dynamic viscosity (Pa·s; honey at 20 °C is 19)
    /// on the same dam break with honey's density, against the same steps without it.
    #[arg(long, value_name = "PA_S")]
    viscosity: Option<f32>,
    /// Instead of the solver, time the surface reconstruction (marching cubes, as `export`
    /// and `GET /sessions/{id}/surface` run it) of a dam-break frame 0.5 s into the flow.
    #[arg(long, conflicts_with = "viscosity")]
    mesh: bool,
    /// With --mesh: timed reconstructions per size.
    #[arg(long, default_value_t = 5, requires = "mesh")]
    rounds: usize,
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => e.exit(), // --help, --version
        Err(e) => {
            // One readable line, like every other error of this command.
            let text = e.to_string();
            let first = text.lines().next().unwrap_or("invalid arguments");
            eprintln!("{first} (see --help)");
            return ExitCode::from(2);
        }
    };
    if !matches!(cli.command, None | Some(Command::Serve(_))) {
        end_quietly_on_a_closed_pipe();
    }
    if let Err(e) = choose_simd() {
        eprintln!("error: {e:#}");
        return ExitCode::from(2);
    }
    let outcome = match cli.command {
        Some(Command::Run(args)) => run(args),
        Some(Command::Bench(args)) => bench_cmd(args),
        Some(Command::Recover(args)) => recover(args),
        Some(Command::Validate(args)) => validate(args),
        Some(Command::Export(args)) => export(args),
        Some(Command::Serve(args)) => serve(args),
        None => serve(cli.serve),
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One readable line: the error and its causes.
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// `PBF_SIMD=scalar|sse2|avx2|avx512` forces the solver's SIMD path for every world of this
/// process; unset (or empty), each uses the best this CPU runs (`Simd::best`).
fn choose_simd() -> Result<()> {
    let Some(name) = std::env::var_os("PBF_SIMD") else {
        return Ok(());
    };
    let name = name.to_string_lossy();
    if name.trim().is_empty() {
        return Ok(());
    }
    let simd: Simd = name.parse().context("PBF_SIMD")?;
    Simd::set_default(simd);
    Ok(())
}

/// Rust ignores SIGPIPE, so a print to a closed pipe (`pbf-server bench | head`) panics. The
/// commands that print take the signal's default back, and end as `cat` does. Not the server:
/// it must outlive any one peer, and its sockets and logs keep their errors as errors.
fn end_quietly_on_a_closed_pipe() {
    #[cfg(unix)]
    // SAFETY: called once at start, before any thread exists; SIG_DFL is a valid disposition.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

fn serve(args: ServeArgs) -> Result<()> {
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

fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    if threads == Some(0) {
        bail!("--threads must be at least 1");
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .context("cannot start the solver threads")
}

/// The scene and its parameters: a preset by name, or a scene file with Table 1 parameters.
fn load_scene(name: &str, particles: Option<usize>) -> Result<(Scene, SimParams)> {
    if let Ok(preset) = Preset::from_name(name) {
        return Ok(preset.build(particles)?);
    }
    let path = Path::new(name);
    if !path.exists() {
        // Neither: say both, with the preset names.
        let error = Preset::from_name(name).unwrap_err();
        bail!("{error}, and no file {name:?} exists");
    }
    if particles.is_some() {
        bail!("--particles applies to presets only; a scene file says its own blocks");
    }
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {name}"))?;
    let scene: Scene =
        serde_json::from_str(&text).with_context(|| format!("{name} is not a valid scene"))?;
    Ok((scene, SimParams::default()))
}

fn load_params(base: SimParams, file: Option<&Path>) -> Result<SimParams> {
    let Some(file) = file else {
        return Ok(base);
    };
    let text =
        std::fs::read_to_string(file).with_context(|| format!("cannot read {}", file.display()))?;
    let value: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", file.display()))?;
    overrides::apply(&base, &value).with_context(|| format!("in {}", file.display()))
}

/// The scene (a preset at `particles`, or a file) and its parameters: the preset's, then
/// `material` over them, then the `params` file over both.
fn load_scene_and_params(
    name: &str,
    particles: Option<usize>,
    material: Option<&str>,
    params: Option<&Path>,
) -> Result<(Scene, SimParams)> {
    let (scene, preset_params) = load_scene(name, particles)?;
    let base = match material {
        Some(material) => Material::from_name(material)
            .context("--material")?
            .apply(&preset_params),
        None => preset_params,
    };
    Ok((scene, load_params(base, params)?))
}

fn run(args: RunArgs) -> Result<()> {
    let (scene, params) = load_scene_and_params(
        &args.scene,
        args.particles,
        args.material.as_deref(),
        args.params.as_deref(),
    )?;
    let limits = Limits {
        max_particles: args.max_particles,
    };
    let pool = thread_pool(args.threads)?;
    let mut world = World::new(scene, params, &limits).map_err(|e| match e {
        SimError::TooManyParticles { .. } => {
            anyhow::anyhow!("{e}; raise it with --max-particles or PBF_MAX_PARTICLES")
        }
        other => other.into(),
    })?;
    let bar = ProgressBar::new(args.steps);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} steps  {per_sec}  eta {eta}  {msg}")
            .expect("valid template"),
    );
    let recorder = match &args.record {
        None => None,
        Some(path) => {
            let name = path.display().to_string();
            let start = RecordingStart {
                session: "run".into(),
                scene: world.scene().clone(),
                params: world.params().clone(),
                started: std::time::SystemTime::now(),
            };
            let options = RecordOptions {
                every: args.record_every,
                ..RecordOptions::default()
            };
            let recorder = Recorder::create(path, &name, start, options)
                .with_context(|| format!("cannot record into {name}"))?;
            recorder.params(world.time(), world.params())?;
            Some(recorder)
        }
    };
    let record = |world: &World| -> Result<()> {
        if let Some(recorder) = &recorder {
            if world
                .step_count()
                .is_multiple_of(u64::from(recorder.every()))
            {
                recorder.record(FrameIn {
                    step: world.step_count(),
                    time: world.time(),
                    positions: world.positions().to_vec(),
                    velocities: Some(world.velocities().to_vec()),
                    stats: world.stats().clone(),
                })?;
            }
        }
        Ok(())
    };
    record(&world)?;
    let started = Instant::now();
    let mut compression_sum = 0.0;
    pool.install(|| -> Result<()> {
        for _ in 0..args.steps {
            let stats = world.step();
            compression_sum += stats.mean_compression;
            let diverged = matches!(stats.status, WorldStatus::Diverged { .. });
            record(&world)?;
            let stats = world.stats();
            bar.set_message(format!(
                "compression {:.2} %  {:.1} ms/step",
                stats.mean_compression * 100.0,
                stats.stage_ms.total()
            ));
            bar.inc(1);
            if diverged {
                break;
            }
        }
        Ok(())
    })?;
    bar.finish_and_clear();
    let recorded = recorder.map(Recorder::finish);
    let elapsed = started.elapsed().as_secs_f64();
    let stats = world.stats();
    let steps = world.step_count();
    let summary = serde_json::json!({
        "scene": world.scene().name,
        "particles": stats.particles,
        "steps": steps,
        "simulated_s": stats.time,
        "steps_per_s": steps as f64 / elapsed.max(1e-9),
        "mean_compression": stats.mean_compression,
        "max_compression": stats.max_compression,
        "mean_compression_over_run": compression_sum / steps.max(1) as f64,
        "kinetic_energy_j": stats.kinetic_energy,
        "max_speed": stats.max_speed,
        "escaped": stats.outside,
        "status": stats.status,
        "params": world.params(),
    });
    if args.json {
        println!("{summary}");
    } else {
        println!(
            "{} particles, {} steps ({:.3} s simulated) in {:.2} s: {:.1} steps/s",
            stats.particles,
            steps,
            stats.time,
            elapsed,
            steps as f64 / elapsed.max(1e-9)
        );
        println!(
            "final density error: mean compression {:.3} %, max {:.2} %, signed mean {:+.3} %",
            stats.mean_compression * 100.0,
            stats.max_compression * 100.0,
            stats.mean_density_error * 100.0
        );
        println!(
            "kinetic energy {:.4} J, max speed {:.3} m/s, escaped particles {}",
            stats.kinetic_energy, stats.max_speed, stats.outside
        );
    }
    if let Some(status) = recorded {
        if status.state == RecorderState::Failed {
            bail!(
                "the recording {} failed: {}",
                status.name,
                status.error.unwrap_or_default()
            );
        }
        if !args.json {
            println!(
                "recorded {} frames, {} bytes, into {}",
                status.frames, status.bytes, status.name
            );
        }
    }
    if let WorldStatus::Diverged { reason, step } = &stats.status {
        bail!("the simulation diverged at step {step}: {reason}");
    }
    Ok(())
}

fn recover(args: RecoverArgs) -> Result<()> {
    let report = pbf_record::recover::recover(&args.broken, &args.fixed).with_context(|| {
        format!(
            "cannot recover {} into {}",
            args.broken.display(),
            args.fixed.display()
        )
    })?;
    println!(
        "recovered {} frames ({} messages) into {}{}",
        report.frames,
        report.messages,
        args.fixed.display(),
        if report.truncated {
            "; the source ended in an incomplete record after its last flush"
        } else {
            ""
        }
    );
    Ok(())
}

fn export(args: ExportArgs) -> Result<()> {
    let request = ExportRequest {
        recording: args.recording.clone(),
        out: args.out.clone(),
        what: match args.what {
            ExportWhat::Mesh => What::Mesh,
            ExportWhat::Particles => What::Particles,
        },
        format: Some(args.format.clone()),
        every: args.every,
        from: args.from,
        to: args.to,
        force: args.force,
        surface: SurfaceOverrides {
            particle_radius: args.particle_radius,
            smoothing_length: args.smoothing_length,
            cube_size: args.cube_size,
            iso_level: args.iso_level,
        },
    };
    let pool = thread_pool(args.threads)?;
    // Everything is checked before the first file is written.
    let plan = Export::plan(&request)?;
    let total = plan.frames().len() as u64;
    let bar = ProgressBar::new(total).with_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} frames  {per_sec}  eta {eta}  {msg}")
            .expect("a valid template"),
    );
    let unit = match request.what {
        What::Mesh => "triangles",
        What::Particles => "particles",
    };
    let summary = pool.install(|| {
        plan.run(&mut |_, count| {
            bar.set_message(format!("{count} {unit}"));
            bar.inc(1);
        })
    });
    bar.finish_and_clear();
    let summary = summary?;
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
        return Ok(());
    }
    let per_frame = summary.seconds / summary.frames.max(1) as f64;
    match request.what {
        What::Mesh => println!(
            "exported {} meshes ({}) into {}: {} triangles ({} per frame), {:.1} MB, in {:.1} s ({:.0} ms per frame)",
            summary.frames,
            summary.format,
            summary.out,
            summary.triangles,
            summary.triangles / summary.frames.max(1) as u64,
            summary.bytes as f64 / 1e6,
            summary.seconds,
            per_frame * 1e3
        ),
        What::Particles => println!(
            "exported {} particle files ({}) into {}: {} particles ({} per frame), {:.1} MB, in {:.1} s",
            summary.frames,
            summary.format,
            summary.out,
            summary.vertices,
            summary.vertices / summary.frames.max(1) as u64,
            summary.bytes as f64 / 1e6,
            summary.seconds
        ),
    }
    if let Some(s) = &summary.surface {
        println!(
            "surface: particle radius {} m, smoothing length {} m, cube {} m, iso level {}",
            s.particle_radius, s.smoothing_length, s.cube_size, s.iso_level
        );
    }
    Ok(())
}

fn bench_cmd(mut args: BenchArgs) -> Result<()> {
    if let Some(scene) = args.scene.clone() {
        return bench_scene(&args, &scene);
    }
    let steps = args.steps.unwrap_or(30);
    if args.particles.is_empty() {
        args.particles = if args.mesh {
            vec![32_000, 128_000]
        } else {
            vec![8_000, 32_000, 128_000]
        };
    }
    if args.particles.contains(&0) {
        bail!("--particles needs one or more counts of at least 1");
    }
    if args.mesh {
        return bench_mesh(&args);
    }
    if steps == 0 {
        bail!("--steps must be at least 1");
    }
    let pool = thread_pool(args.threads)?;
    if !args.json {
        println!(
            "dam break: 1 m column, spacing 0.05 m, h 0.1 m, 4 iterations per sub-step; \
             sane = max speed <= {:.2} m/s, mean compression over {} s <= {} %, nothing lost",
            bench::sane_max_speed(),
            bench::SANE_WINDOW,
            bench::SANE_MEAN_COMPRESSION * 100.0
        );
    }
    // Refused before the long dam-break runs, by the parameters' own range check.
    if let Some(viscosity) = args.viscosity {
        if viscosity == 0.0 {
            bail!("--viscosity 0 has no solve to time: give a viscosity in Pa·s");
        }
        SimParams {
            viscosity,
            ..SimParams::default()
        }
        .validate()
        .context("--viscosity")?;
    }
    for &particles in &args.particles {
        let report = with_spinner(&pool, particles, |progress| {
            bench::run_size(particles, steps, progress)
        })?;
        if args.json {
            println!("{}", serde_json::to_string(&report)?);
            continue;
        }
        let stages = stage_list(&report.stages);
        println!(
            "{:>7} particles, {} threads, {}: {:7.2} ms/sub-step (median; {}) {:.1} ns/particle/iteration, {:.0} neighbours",
            report.particles,
            report.threads,
            report.simd,
            report.ms_per_substep,
            stages,
            report.ns_per_particle_iteration,
            report.mean_neighbours,
        );
        if report.sane {
            println!(
                "          sane frame: {} sub-steps x {} iterations, {:7.2} ms/frame (median); max speed {:.2} m/s (limit {:.2}), mean compression {:.3} %, lost {}",
                report.substeps_per_frame,
                report.iterations,
                report.ms_per_frame,
                report.max_speed,
                report.max_speed_limit,
                report.mean_compression * 100.0,
                report.lost
            );
        } else {
            println!(
                "          no sane frame setting up to {:?} sub-steps",
                bench::SUBSTEP_CANDIDATES.last()
            );
        }
        for line in &report.rejected {
            println!("          rejected: {line}");
        }
    }
    let Some(viscosity) = args.viscosity else {
        return Ok(());
    };
    for &particles in &args.particles {
        let cost = with_spinner(&pool, particles, |progress| {
            bench::viscosity_cost(particles, viscosity, steps, progress)
        })?;
        if args.json {
            println!("{}", serde_json::to_string(&cost)?);
            continue;
        }
        println!(
            "{:>7} particles, {} threads, {}, viscosity {} Pa·s: solve {:.2} ms/step, {} CG iterations/step (medians), step {:.2} ms against {:.2} ms without (+{:.0} %), largest residual {:.1e}",
            cost.particles,
            cost.threads,
            cost.simd,
            cost.viscosity,
            cost.viscosity_ms_per_step,
            cost.cg_iterations_per_step,
            cost.ms_per_step,
            cost.ms_per_step_without,
            (cost.ms_per_step / cost.ms_per_step_without - 1.0) * 100.0,
            cost.max_residual
        );
    }
    Ok(())
}

/// Runs one size's measurement on `pool` under a spinner that says what it is doing.
fn with_spinner<T: Send, E: Into<anyhow::Error> + Send>(
    pool: &rayon::ThreadPool,
    particles: usize,
    measure: impl FnOnce(&mut dyn FnMut(&str)) -> Result<T, E> + Send,
) -> Result<T> {
    let spinner = ProgressBar::new_spinner();
    let outcome = pool.install(|| {
        measure(&mut |what| {
            spinner.set_message(format!("{particles} particles: {what}"));
            spinner.tick();
        })
    });
    spinner.finish_and_clear();
    outcome.map_err(Into::into)
}

/// Stage medians as "name ms, name ms, ...".
fn stage_list(stages: &std::collections::BTreeMap<String, f64>) -> String {
    stages
        .iter()
        .map(|(name, ms)| format!("{name} {ms:.2}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn bench_scene(args: &BenchArgs, name: &str) -> Result<()> {
    let particles = match args.particles[..] {
        [] => None,
        [count] => Some(count),
        _ => bail!("--scene takes one --particles count"),
    };
    let steps = args.steps.unwrap_or(120);
    if steps == 0 {
        bail!("--steps must be at least 1");
    }
    let (scene, params) = load_scene_and_params(
        name,
        particles,
        args.material.as_deref(),
        args.params.as_deref(),
    )?;
    // The scene's own size is the limit: a benchmark is not the place to refuse a big scene.
    let limits = Limits {
        max_particles: scene.max_particle_count(params.particle_spacing).max(1),
    };
    let pool = thread_pool(args.threads)?;
    let spinner = ProgressBar::new_spinner();
    let report = pool.install(|| {
        bench::scene_cost(
            scene,
            params,
            &limits,
            args.warmup,
            steps as u64,
            &mut |what| {
                spinner.set_message(format!("{name}: {what}"));
                spinner.tick();
            },
        )
    });
    spinner.finish_and_clear();
    let report = report?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        let stages = stage_list(&report.stages);
        println!(
            "{}: {} particles, {} threads, {}, {} sub-steps x {} iterations, steps {}..{}: \
             {:.2} ms/step, {:.2} steps/s, {:.3} x realtime (medians; {})",
            report.scene,
            report.particles,
            report.threads,
            report.simd,
            report.substeps,
            report.iterations,
            report.warmup_steps,
            report.warmup_steps + report.steps,
            report.ms_per_step,
            report.steps_per_s,
            report.realtime_factor,
            stages,
        );
        println!(
            "    viscosity solve {:.2} ms and {:.1} CG iterations per sub-step (medians), \
             largest residual {:.1e}; mean compression {:.3} %, max {:.2} %, max speed {:.2} m/s",
            report.viscosity_ms_per_substep,
            report.cg_iterations_per_substep,
            report.max_viscosity_residual,
            report.mean_compression * 100.0,
            report.max_compression * 100.0,
            report.max_speed,
        );
    }
    if let Some(reason) = &report.diverged {
        bail!("{name} diverged: {reason}");
    }
    Ok(())
}

fn bench_mesh(args: &BenchArgs) -> Result<()> {
    if args.rounds == 0 {
        bail!("--rounds must be at least 1");
    }
    let pool = thread_pool(args.threads)?;
    if !args.json {
        println!(
            "surface of the dam break (spacing 0.05 m, h 0.1 m) {} s into the flow; \
             marching cubes with the default parameters, median of {} reconstructions",
            bench::MESH_FRAME_TIME,
            args.rounds
        );
    }
    for &particles in &args.particles {
        let cost = with_spinner(&pool, particles, |progress| {
            bench::mesh_cost(particles, args.rounds, progress)
        })?;
        if args.json {
            println!("{}", serde_json::to_string(&cost)?);
            continue;
        }
        let s = &cost.surface;
        println!(
            "{:>7} particles, {} threads: {:8.1} ms (median; fastest {:.1}), {} triangles, {} vertices, volume {:.3} x N spacing³ (radius {} m, smoothing length {} m, cube {} m, iso {})",
            cost.particles,
            cost.threads,
            cost.ms,
            cost.min_ms,
            cost.triangles,
            cost.vertices,
            cost.volume_ratio,
            s.particle_radius,
            s.smoothing_length,
            s.cube_size,
            s.iso_level
        );
    }
    Ok(())
}

fn validate(args: ValidateArgs) -> Result<()> {
    if let Law::Coil = args.law {
        return validate_coil(args);
    }
    let defaults = HuppertConfig::default();
    let config = HuppertConfig {
        particles: args.particles,
        aspect: args.aspect,
        spacing: args.spacing,
        viscosity: args.viscosity,
        duration: args.duration,
        fit_from: args.fit_from,
        substeps: args.substeps.unwrap_or(defaults.substeps),
        iterations: args.iterations.unwrap_or(defaults.iterations),
        viscosity_tolerance: args
            .viscosity_tolerance
            .unwrap_or(defaults.viscosity_tolerance),
        ..defaults
    };
    let pool = thread_pool(args.threads)?;
    let bar = ProgressBar::new(1000).with_style(
        ProgressStyle::with_template("{bar:40} {percent:>3}% {elapsed} (eta {eta})")
            .expect("a valid template"),
    );
    let started = Instant::now();
    let report = pool.install(|| {
        huppert::run(&config, &mut |done| {
            bar.set_position((done * 1000.0) as u64)
        })
    });
    bar.finish_and_clear();
    let report = report?;
    let wall = started.elapsed().as_secs_f64();
    if let Some(path) = &args.csv {
        write_huppert_csv(path, &report)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
        return Ok(());
    }
    let c = &report.config;
    println!(
        "huppert: {} particles, spacing {} m, {} Pa·s (nu {:.4} m²/s), V {:.3e} m³, {} s in {:.1} s wall",
        report.particles, c.spacing, c.viscosity, report.kinematic_viscosity, report.volume, c.duration, wall
    );
    println!(
        "  fit from t = {} s: r_N = {:.4} (t - {:.3})^{:.4}; exponent error {:+.1} % (law 1/8)",
        c.fit_from,
        report.fit.law.prefactor,
        report.fit.origin,
        report.fit.law.exponent,
        report.exponent_error * 100.0
    );
    println!(
        "  at exponent 1/8: r_N = {:.4} (t - {:.3})^(1/8) against the law's {:.4}: prefactor {:+.1} %",
        report.fit_one_eighth.law.prefactor,
        report.fit_one_eighth.origin,
        report.law_prefactor,
        report.prefactor_error * 100.0
    );
    println!(
        "  max Reynolds number {:.3}; final centre thickness {:.1} spacings; {:.1} CG iterations per step",
        report.max_reynolds, report.final_thickness_spacings, report.mean_viscosity_iterations
    );
    Ok(())
}

/// `validate coil`: the flow-rate sweep, a line per run and the comparison with the
/// gravitational scale. Exits non-zero when a run does not coil or departs from the laws by
/// more than the documented tolerances (README, "Liquid rope coiling").
fn validate_coil(args: ValidateArgs) -> Result<()> {
    let defaults = CoilConfig::default();
    let config = CoilConfig {
        duration_falls: args.duration_falls,
        fit_from_falls: args.fit_from_falls,
        substeps: args.substeps.unwrap_or(defaults.substeps),
        iterations: args.iterations.unwrap_or(defaults.iterations),
        viscosity_tolerance: args
            .viscosity_tolerance
            .unwrap_or(defaults.viscosity_tolerance),
        ..defaults
    };
    if args.flow_scales.is_empty() {
        bail!("--flow-scales: give at least one flow scale in [0.1, 10]");
    }
    let pool = thread_pool(args.threads)?;
    let runs = args.flow_scales.len();
    let bar = ProgressBar::new(1000).with_style(
        ProgressStyle::with_template("{bar:40} {percent:>3}% {elapsed} (eta {eta}) {msg}")
            .expect("a valid template"),
    );
    let report = pool.install(|| {
        coil::sweep(&config, &args.flow_scales, &mut |run, done| {
            bar.set_message(format!("run {} of {runs}", run + 1));
            bar.set_position((((run as f64) + done) / runs as f64 * 1000.0) as u64)
        })
    });
    bar.finish_and_clear();
    let report = report?;
    if let Some(path) = &args.csv {
        write_coil_csv(path, &report)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        let first = &report.runs[0];
        println!(
            "coil: honey_coil, nu {:.3} m²/s, H {} m, H* {:.3}; window from {} fall times to {}",
            first.kinematic_viscosity,
            first.height,
            first.dimensionless_height,
            config.fit_from_falls,
            config.duration_falls
        );
        for r in &report.runs {
            println!(
                "  flow x{}: Q {:.3e} m³/s, Pi {:.0}; {:.1} turns, Omega {:+.2} rad/s, R {:.2} mm, U1 {:.4} m/s, a {:.2} mm ({:.1} spacings across); Omega R / U1 {:.3}; largest step back {:.0}°; Omega / (g Q³/nu a⁸)^(1/4) {:.3}; {} particles in {:.0} s",
                r.config.flow_scale,
                r.flow_rate,
                r.pi,
                r.turns,
                r.angular_frequency,
                r.coil_radius * 1e3,
                r.rope_speed,
                r.rope_radius * 1e3,
                r.rope_diameter_spacings,
                r.kinematic_ratio,
                r.largest_step_back.to_degrees(),
                r.gravitational_ratio,
                r.particles,
                r.wall_seconds
            );
        }
        if runs > 1 {
            println!(
                "  gravitational scale: constant {:.3}, largest departure {:.1} %; Omega ~ Q^{:.3} against the law's Q^{:.3} with the measured a",
                report.mean_gravitational_ratio,
                report.gravitational_spread * 100.0,
                report.frequency_exponent,
                report.gravitational_exponent
            );
        }
    }
    let failures = report.failures();
    if !failures.is_empty() {
        bail!("coil: {}", failures.join("; "));
    }
    Ok(())
}

fn write_coil_csv(path: &Path, report: &coil::SweepReport) -> Result<()> {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(
        out,
        "# coil: gravitational_constant {} gravitational_spread {} frequency_exponent {} gravitational_exponent {}",
        report.mean_gravitational_ratio,
        report.gravitational_spread,
        report.frequency_exponent,
        report.gravitational_exponent
    )?;
    writeln!(
        out,
        "flow_scale,flow_rate_m3_s,pi,nozzle_speed_m_s,rope_speed_m_s,rope_radius_m,omega_rad_s,coil_radius_m,kinematic_ratio,gravitational_omega_rad_s,gravitational_ratio,turns,largest_step_back_rad"
    )?;
    for r in &report.runs {
        writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.config.flow_scale,
            r.flow_rate,
            r.pi,
            r.nozzle_speed,
            r.rope_speed,
            r.rope_radius,
            r.angular_frequency.abs(),
            r.coil_radius,
            r.kinematic_ratio,
            r.gravitational_frequency,
            r.gravitational_ratio,
            r.turns,
            r.largest_step_back
        )?;
    }
    out.flush()?;
    Ok(())
}

fn write_huppert_csv(path: &Path, report: &HuppertReport) -> Result<()> {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    let c = &report.config;
    writeln!(
        out,
        "# huppert: particles {} spacing {} viscosity {} rest_density {} volume {} nu {}",
        report.particles,
        c.spacing,
        c.viscosity,
        c.rest_density,
        report.volume,
        report.kinematic_viscosity
    )?;
    writeln!(
        out,
        "# law_prefactor {} fit_from {} fit_prefactor {} fit_exponent {} fit_origin {} one_eighth_prefactor {} one_eighth_origin {}",
        report.law_prefactor,
        c.fit_from,
        report.fit.law.prefactor,
        report.fit.law.exponent,
        report.fit.origin,
        report.fit_one_eighth.law.prefactor,
        report.fit_one_eighth.origin
    )?;
    writeln!(
        out,
        "time_s,radius_m,front_m,centre_height_m,max_speed_m_s,cg_iterations"
    )?;
    for s in &report.samples {
        writeln!(
            out,
            "{},{},{},{},{},{}",
            s.time, s.radius, s.front, s.centre_height, s.max_speed, s.viscosity_iterations
        )?;
    }
    out.flush()?;
    Ok(())
}
