//! `bench --scene`: any preset or scene file run from its start for a number of steps, timed
//! step by step. It answers "how fast does this scene run, and what does its viscosity solve
//! cost", the figure a person tuning honey feels, where the dam-break sizes answer how the
//! solver scales.

use serde::Serialize;

use super::{median, timed_frame, Builder, StageSeries};
use pbf_sim::{Limits, Scene, SimError, SimParams, Simd, WorldStatus};

/// What one scene's run measured. Times are wall clock around each step (for the GPU,
/// submission to the end of the frame's readback); per-step figures are medians over the
/// timed steps.
#[derive(Clone, Debug, Serialize)]
pub struct SceneReport {
    /// The scene's name.
    pub scene: String,
    /// The backend that stepped it: `cpu`, or `gpu: ` and the adapter's name.
    pub backend: String,
    /// Threads of the rayon pool.
    pub threads: usize,
    /// The SIMD path of the pair loops (`scalar`, `sse2`, `avx2`, `avx512`; `PBF_SIMD`).
    pub simd: &'static str,
    /// Particles at the end of the run (an emitter scene grows as it runs).
    pub particles: usize,
    /// Steps run before timing (not in the figures).
    pub warmup_steps: u64,
    /// Steps timed.
    pub steps: u64,
    /// Sub-steps per step.
    pub substeps: u32,
    /// Density iterations per sub-step.
    pub iterations: u32,
    /// Median wall time of one step, ms.
    pub ms_per_step: f64,
    /// 1000 / `ms_per_step`: steps per second at the median.
    pub steps_per_s: f64,
    /// Simulated seconds per wall second at the median (1 is realtime).
    pub realtime_factor: f64,
    /// Median wall time of the viscosity solve per sub-step, ms (0 without viscosity).
    pub viscosity_ms_per_substep: f64,
    /// Median conjugate-gradient iterations per sub-step (0 without viscosity).
    pub cg_iterations_per_substep: f64,
    /// Largest final relative residual of the viscosity solve over the timed steps.
    pub max_viscosity_residual: f64,
    /// Median per stage of one step, ms (the GPU's from its timestamps, where it has them).
    pub stages: std::collections::BTreeMap<String, f64>,
    /// Mean over the timed steps of the mean compression, a fraction.
    pub mean_compression: f64,
    /// Largest compression of any particle over the timed steps, a fraction.
    pub max_compression: f64,
    /// Largest speed over the timed steps, m/s.
    pub max_speed: f64,
    /// Whether the world diverged during the run (its figures then stop there).
    pub diverged: Option<String>,
}

/// Runs `scene` with `params`, on the world `build` makes (`cpu_world` for the CPU), for
/// `warmup` untimed steps, then `steps` timed ones, reported as stepped by `backend`.
/// `progress` is told the step, for people watching.
#[allow(clippy::too_many_arguments)]
pub fn scene_cost_on(
    backend: &str,
    build: Builder,
    scene: Scene,
    params: SimParams,
    limits: &Limits,
    warmup: u64,
    steps: u64,
    progress: &mut dyn FnMut(&str),
) -> Result<SceneReport, SimError> {
    let name = scene.name.clone();
    let mut world = build(scene, params, limits)?;
    let substeps = world.params().substeps;
    let iterations = world.params().iterations;
    let time_step = f64::from(world.params().time_step);
    let mut diverged = None;
    for k in 0..warmup {
        progress(&format!("warm-up step {}/{warmup}", k + 1));
        if let WorldStatus::Diverged { reason, .. } = &world.step().status {
            diverged = Some(reason.clone());
            break;
        }
    }
    let capacity = steps as usize;
    let (mut totals, mut solve, mut cg) = (
        Vec::with_capacity(capacity),
        Vec::with_capacity(capacity),
        Vec::with_capacity(capacity),
    );
    let mut per_stage = StageSeries::with_capacity(capacity);
    let (mut compression_sum, mut max_compression, mut max_speed, mut max_residual) =
        (0.0, 0.0f64, 0.0f64, 0.0f64);
    let mut timed = 0;
    if diverged.is_none() {
        for k in 0..steps {
            progress(&format!("step {}/{steps}", k + 1));
            let ms = timed_frame(world.as_mut());
            let stats = world.stats();
            if let WorldStatus::Diverged { reason, .. } = &stats.status {
                diverged = Some(reason.clone());
                break;
            }
            timed += 1;
            totals.push(ms);
            per_stage.push(&stats.stage_ms);
            solve.push(stats.stage_ms.viscosity / f64::from(substeps));
            cg.push(f64::from(stats.viscosity_iterations) / f64::from(substeps));
            compression_sum += stats.mean_compression;
            max_compression = max_compression.max(stats.max_compression);
            max_speed = max_speed.max(stats.max_speed);
            max_residual = max_residual.max(stats.viscosity_residual);
        }
    }
    let ms_per_step = median(&mut totals);
    let stages = per_stage.medians();
    let steps_per_s = if ms_per_step > 0.0 {
        1e3 / ms_per_step
    } else {
        0.0
    };
    Ok(SceneReport {
        scene: name,
        backend: backend.to_string(),
        threads: rayon::current_num_threads(),
        simd: Simd::default_path().name(),
        particles: world.particle_count(),
        warmup_steps: warmup,
        steps: timed,
        substeps,
        iterations,
        ms_per_step,
        steps_per_s,
        realtime_factor: steps_per_s * time_step,
        viscosity_ms_per_substep: median(&mut solve),
        cg_iterations_per_substep: median(&mut cg),
        max_viscosity_residual: max_residual,
        stages,
        mean_compression: if timed > 0 {
            compression_sum / timed as f64
        } else {
            0.0
        },
        max_compression,
        max_speed,
        diverged,
    })
}
