//! `pbf-server run`: a scene stepped headless with a progress bar, and its summary.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context as _, Result};
use indicatif::{ProgressBar, ProgressStyle};

use pbf_record::{FrameIn, RecordOptions, Recorder, RecorderState, RecordingStart};
use pbf_sim::{Limits, SimError, Simulation, World, WorldStatus};

use super::{gpu_world, load_scene_and_params, open_gpu, thread_pool};

#[derive(clap::Args)]
pub(crate) struct RunArgs {
    /// A preset name (report2018, dam_break, honey_drop, honey_pour, honey_coil,
    /// viscoelastic_drop) or a scene JSON file.
    #[arg(long, default_value = "honey_drop")]
    scene: String,
    /// A JSON file of parameters; any subset, over the preset's (or Table 1 for a file scene)
    /// and over --material; a `material` key in it works too.
    #[arg(long)]
    params: Option<PathBuf>,
    /// A material (honey_20c, honey_30c, honey_40c, water, bouncy_gel, polymer_honey,
    /// modelling_dough): its density (kg/m³) and viscosity (Pa·s), and a viscoelastic one's
    /// rheology, over the preset's parameters; fields of --params override it.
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
    /// The solver: `cpu` (the reference), or `gpu` (wgpu compute shaders on the best Vulkan
    /// adapter; at most 4 emitters with a pipe).
    #[arg(long, default_value = "cpu", value_parser = ["cpu", "gpu"])]
    backend: String,
    /// With --backend gpu: the adapter, by a part of its name (default the best).
    #[arg(long)]
    gpu_adapter: Option<String>,
}

/// Runs `run`: the scene for `--steps` steps on its own pool, optionally recorded.
pub(crate) fn run(args: RunArgs) -> Result<()> {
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
    let built = match args.backend.as_str() {
        "gpu" => gpu_world(
            &open_gpu(args.gpu_adapter.as_deref())?,
            scene,
            params,
            &limits,
        ),
        _ => World::new(scene, params, &limits).map(|w| Box::new(w) as Box<dyn Simulation>),
    };
    let mut world = built.map_err(|e| match e {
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
    let record = |world: &dyn Simulation| -> Result<()> {
        if let Some(recorder) = &recorder {
            if world
                .step_count()
                .is_multiple_of(u64::from(recorder.every()))
            {
                recorder.record(FrameIn::of_world(world, true))?;
            }
        }
        Ok(())
    };
    record(world.as_ref())?;
    let started = Instant::now();
    let mut compression_sum = 0.0;
    pool.install(|| -> Result<()> {
        for _ in 0..args.steps {
            let stats = world.step();
            compression_sum += stats.mean_compression;
            let diverged = matches!(stats.status, WorldStatus::Diverged { .. });
            record(world.as_ref())?;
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
        "backend": world.backend(),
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
