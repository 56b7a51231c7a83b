//! `pbf-server bench`: the solver benchmark (the dam break at several sizes, one scene from
//! its start, or the surface reconstruction), printed or as JSON.

use std::io::IsTerminal as _;
use std::path::PathBuf;

use anyhow::{bail, Context as _, Result};
use indicatif::ProgressBar;

use pbf_sim::{Limits, SimParams};
use pbf_validate::bench;

use super::{gpu_world, load_scene_and_params, open_gpu, thread_pool};

#[derive(clap::Args)]
pub(crate) struct BenchArgs {
    /// Particle counts, comma separated (default 8000,32000,128000; with --mesh
    /// 32000,128000; with --scene one count, the preset's own by default).
    #[arg(long, value_delimiter = ',')]
    particles: Vec<usize>,
    /// Timed sub-steps per size for the per-sub-step figure (default 30); with --scene, timed
    /// steps (default 120).
    #[arg(long)]
    steps: Option<usize>,
    /// Instead of the dam-break sizes, run this scene from its start and time every step: a
    /// preset name (report2018, dam_break, honey_drop, honey_pour, honey_coil,
    /// viscoelastic_drop) or a scene JSON file.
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
    /// The solver to time: `cpu`, or `gpu` (the dam-break sizes or `--scene`; the adapter's
    /// name is printed). The GPU's stage times are its timestamps; its per-sub-step times
    /// are wall clock from submission to the readback of the step's statistics, and its
    /// frame and `--scene` step times include the positions' readback too, as a frame shown
    /// in the viewer's default colour needs it.
    #[arg(long, default_value = "cpu", value_parser = ["cpu", "gpu"],
          conflicts_with_all = ["mesh", "viscosity"])]
    backend: String,
    /// With --backend gpu: the adapter, by a part of its name (default the best).
    #[arg(long)]
    gpu_adapter: Option<String>,
}

/// Runs `bench`: the dam-break sizes, or `--scene` or `--mesh`, printed or as JSON.
pub(crate) fn bench_cmd(mut args: BenchArgs) -> Result<()> {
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
    let gpu = match args.backend.as_str() {
        "gpu" => Some(open_gpu(args.gpu_adapter.as_deref())?),
        _ => None,
    };
    if !args.json {
        if let Some(gpu) = &gpu {
            println!("GPU: {}", gpu.describe());
        }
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
        let report = with_spinner(&pool, particles, |progress| match &gpu {
            None => bench::run_size(particles, steps, progress),
            Some(gpu) => {
                let build = |scene, params, limits: &Limits| gpu_world(gpu, scene, params, limits);
                let backend = format!("gpu: {}", gpu.adapter_name());
                bench::run_size_on(&backend, &build, particles, steps, progress)
            }
        })?;
        if args.json {
            println!("{}", serde_json::to_string(&report)?);
            continue;
        }
        let stages = stage_list(&report.stages);
        println!(
            "{:>7} particles, {}: {:7.2} ms/sub-step (median; {}) {:.1} ns/particle/iteration, {:.0} neighbours",
            report.particles,
            match &gpu {
                Some(_) => report.backend.clone(),
                None => format!("{} threads, {}", report.threads, report.simd),
            },
            report.ms_per_substep,
            stages,
            report.ns_per_particle_iteration,
            report.mean_neighbours,
        );
        let frame = &report.frame;
        if frame.sane {
            println!(
                "          sane frame: {} sub-steps x {} iterations, {:7.2} ms/frame (median); max speed {:.2} m/s (limit {:.2}), mean compression {:.3} %, lost {}",
                frame.substeps_per_frame,
                frame.frame_iterations,
                frame.ms_per_frame,
                frame.max_speed,
                report.max_speed_limit,
                frame.mean_compression * 100.0,
                frame.lost
            );
        } else {
            println!(
                "          no sane frame setting up to {:?} sub-steps x {:?} iterations",
                bench::SUBSTEP_CANDIDATES.last(),
                bench::ITERATION_CANDIDATES.last(),
            );
        }
        for line in &frame.rejected {
            println!("          rejected: {line}");
        }
        let over = &report.over_relaxed;
        if over.sane {
            println!(
                "          over-relaxed: {} sub-steps x {} iterations, over-relaxation {}, {:7.2} ms/frame (median); max speed {:.2} m/s, mean compression {:.3} %, lost {} (more jitter at rest: README, \"Parameters\")",
                over.substeps_per_frame,
                over.frame_iterations,
                over.over_relaxation,
                over.ms_per_frame,
                over.max_speed,
                over.mean_compression * 100.0,
                over.lost
            );
        } else {
            println!(
                "          over-relaxed: no sane setting up to over-relaxation {:?}",
                bench::OVER_RELAXATION_CANDIDATES.last()
            );
        }
        for line in &over.rejected {
            println!("          over-relaxed, rejected: {line}");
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
    // Where nobody watches a terminal (a log, a script cut short by `timeout`), each step of
    // progress is a line, so that what was measured before a cut is kept.
    let as_lines = !std::io::stderr().is_terminal();
    let outcome = pool.install(|| {
        measure(&mut |what| {
            if as_lines {
                eprintln!("{particles} particles: {what}");
            }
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
    let gpu = match args.backend.as_str() {
        "gpu" => Some(open_gpu(args.gpu_adapter.as_deref())?),
        _ => None,
    };
    let build = |scene, params, limits: &Limits| match &gpu {
        Some(gpu) => gpu_world(gpu, scene, params, limits),
        None => bench::cpu_world(scene, params, limits),
    };
    let backend = match &gpu {
        Some(gpu) => format!("gpu: {}", gpu.adapter_name()),
        None => "cpu".to_string(),
    };
    let spinner = ProgressBar::new_spinner();
    let report = pool.install(|| {
        bench::scene_cost_on(
            &backend,
            &build,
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
            "{}: {} particles, {}, {} sub-steps x {} iterations, steps {}..{}: \
             {:.2} ms/step, {:.2} steps/s, {:.3} x realtime (medians; {})",
            report.scene,
            report.particles,
            match &gpu {
                Some(_) => report.backend.clone(),
                None => format!("{} threads, {}", report.threads, report.simd),
            },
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
