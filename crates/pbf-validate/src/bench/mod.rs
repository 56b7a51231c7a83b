//! The solver benchmark behind `pbf-server bench`: the dam break at several sizes, timed as
//! (a) equal work per sub-step and (b) the cost of a physically sane 1/60 s frame: the
//! cheapest setting of sub-steps per frame and iterations per sub-step that stays sane.
//!
//! Timing is wall clock around each step of a [`Simulation`] (the CPU's [`World`], or
//! another backend's through [`run_size_on`]); the figures are medians. This module only
//! computes; the CLI prints.

use serde::Serialize;

mod scene;

pub use scene::{scene_cost_on, SceneReport};

use std::time::Instant;

use pbf_sim::{
    Limits, Material, Preset, Scene, SimError, SimParams, Simd, Simulation, StageTimes, World,
    WorldStatus,
};

/// Builds the worlds a benchmark steps, on one backend.
pub type Builder<'a> =
    &'a dyn Fn(Scene, SimParams, &Limits) -> Result<Box<dyn Simulation>, SimError>;

/// The CPU's [`World`], as a [`Builder`].
pub fn cpu_world(
    scene: Scene,
    params: SimParams,
    limits: &Limits,
) -> Result<Box<dyn Simulation>, SimError> {
    Ok(Box::new(World::new(scene, params, limits)?))
}

/// Steps `world` once and returns the step's wall time, ms.
fn timed_step(world: &mut dyn Simulation) -> f64 {
    let started = Instant::now();
    world.step();
    started.elapsed().as_secs_f64() * 1e3
}

/// Wall time of one step whose frame is then read, as a published frame in the viewer's
/// default colour is (the positions), ms: on the GPU this adds the positions' readback,
/// which a step alone leaves until they are asked for.
fn timed_frame(world: &mut dyn Simulation) -> f64 {
    let started = Instant::now();
    world.step();
    std::hint::black_box(world.positions().len());
    started.elapsed().as_secs_f64() * 1e3
}

/// Height of the dam-break column, m (the preset's).
pub const COLUMN_HEIGHT: f64 = 1.0;
/// Simulated time over which a frame setting must stay sane, s.
pub const SANE_WINDOW: f64 = 2.0;
/// Mean compression, averaged over the window, a sane run stays under (a fraction).
pub const SANE_MEAN_COMPRESSION: f64 = 0.01;
/// Frame length of the frame figure, s.
pub const FRAME: f32 = 1.0 / 60.0;
/// Sub-steps per frame tried for the frame figure.
pub const SUBSTEP_CANDIDATES: [u32; 9] = [1, 2, 3, 4, 5, 6, 8, 10, 12];
/// Density iterations per sub-step tried for the frame figure, with every sub-step count:
/// more iterations at fewer sub-steps is the other way to buy a sane frame.
pub const ITERATION_CANDIDATES: [u32; 5] = [4, 6, 8, 12, 16];
/// Over-relaxations of the second frame search (`SimParams::over_relaxation`), tried with
/// every (sub-steps, iterations) pair: a third way to buy a sane frame, at no cost per
/// iteration, but with more jitter at rest (README, "Parameters"), so it is reported beside
/// the plain-Jacobi figure, not instead of it.
pub const OVER_RELAXATION_CANDIDATES: [f32; 2] = [1.25, 1.5];

/// One frame setting of the frame search (all zeros: none).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct FrameSetting {
    /// Sub-steps per 1/60 s frame.
    pub substeps: u32,
    /// Density iterations per sub-step.
    pub iterations: u32,
    /// Over-relaxation of the iterations (`SimParams::over_relaxation`).
    pub over_relaxation: f32,
    /// What the sub-step timing (a) predicts one frame costs, ms: `substeps` x (the
    /// sub-step's cost outside the constraint solve + `iterations` x one iteration's cost).
    pub estimated_ms: f64,
}

/// Every (sub-steps, iterations) pair of the candidates with each of `over_relaxations`,
/// cheapest first by the estimate from a sub-step's median cost outside the constraint solve
/// (`fixed_ms`) and one density iteration's (`iteration_ms`); ties go to fewer sub-steps,
/// then to the smaller over-relaxation.
pub fn frame_settings(
    fixed_ms: f64,
    iteration_ms: f64,
    over_relaxations: &[f32],
) -> Vec<FrameSetting> {
    let mut settings = Vec::new();
    for substeps in SUBSTEP_CANDIDATES {
        for iterations in ITERATION_CANDIDATES {
            for &over_relaxation in over_relaxations {
                settings.push(FrameSetting {
                    substeps,
                    iterations,
                    over_relaxation,
                    estimated_ms: f64::from(substeps)
                        * (fixed_ms + f64::from(iterations) * iteration_ms),
                });
            }
        }
    }
    settings.sort_by(|a, b| {
        a.estimated_ms
            .total_cmp(&b.estimated_ms)
            .then(a.substeps.cmp(&b.substeps))
            .then(a.over_relaxation.total_cmp(&b.over_relaxation))
    });
    settings
}

/// The largest speed a sane dam break shows: 2 sqrt(2 g H) (the ideal front moves at
/// 1.41 sqrt(2 g H); impact jets a little faster).
pub fn sane_max_speed() -> f64 {
    2.0 * (2.0 * 9.81 * COLUMN_HEIGHT).sqrt()
}

/// What one size measured.
#[derive(Clone, Debug, Serialize)]
pub struct SizeReport {
    /// Particles in the dam break.
    pub particles: usize,
    /// Threads of the rayon pool.
    pub threads: usize,
    /// The backend that stepped it: `cpu`, or `gpu: ` and the adapter's name.
    pub backend: String,
    /// The SIMD path of the pair loops (`scalar`, `sse2`, `avx2`, `avx512`; `PBF_SIMD`).
    pub simd: &'static str,
    /// Density iterations per sub-step.
    pub iterations: u32,
    /// (a) Median wall time of one sub-step, ms.
    pub ms_per_substep: f64,
    /// (a) Median time per stage of one sub-step, ms.
    pub stages: std::collections::BTreeMap<String, f64>,
    /// (a) Median over the sub-steps of their stages' times summed, ms: on the GPU its own
    /// time from timestamp queries, without the submission, the statistics' readback and the
    /// host's work that `ms_per_substep` includes (0 where the adapter has no timestamps).
    pub stage_sum_ms: f64,
    /// (a) Particle sub-steps per second at the median.
    pub particle_steps_per_s: f64,
    /// (a) Nanoseconds per particle per density iteration (the sub-step's median over
    /// particles x iterations; includes the non-iteration stages).
    pub ns_per_particle_iteration: f64,
    /// Mean neighbours per particle during (a).
    pub mean_neighbours: f64,
    /// (b) The cheapest setting of plain Jacobi iterations that keeps the dam break sane, with
    /// its outcome; its fields sit at the top level of the JSON.
    #[serde(flatten)]
    pub frame: SaneFrame,
    /// (b, c) Limit on the largest speed, m/s.
    pub max_speed_limit: f64,
    /// (c) The same search with the iterations over-relaxed ([`OVER_RELAXATION_CANDIDATES`]).
    pub over_relaxed: SaneFrame,
}

/// What a frame search found: the first sane setting and its outcome, or all zeros and
/// `sane: false` when no setting was sane; with the settings tried before it.
#[derive(Clone, Debug, Default, Serialize)]
pub struct SaneFrame {
    /// Sub-steps per 1/60 s frame of the sane setting.
    pub substeps_per_frame: u32,
    /// Density iterations per sub-step of the sane setting.
    pub frame_iterations: u32,
    /// Over-relaxation of its iterations (1: plain Jacobi).
    pub over_relaxation: f32,
    /// What (a) predicted that setting's frame costs, ms.
    pub estimated_ms_per_frame: f64,
    /// Median wall time of one frame at that setting, ms.
    pub ms_per_frame: f64,
    /// Largest speed seen over the window, m/s.
    pub max_speed: f64,
    /// Mean compression averaged over the window's frames, a fraction.
    pub mean_compression: f64,
    /// Particles ever outside the container.
    pub lost: usize,
    /// Whether the setting met every criterion.
    pub sane: bool,
    /// The settings tried before it, and why they failed.
    pub rejected: Vec<String>,
}

impl SaneFrame {
    /// The report of a [`frame_search`].
    fn from_search((chosen, rejected): SearchResult) -> Self {
        match chosen {
            Some((setting, outcome)) => Self {
                substeps_per_frame: setting.substeps,
                frame_iterations: setting.iterations,
                over_relaxation: setting.over_relaxation,
                estimated_ms_per_frame: setting.estimated_ms,
                ms_per_frame: outcome.ms_per_frame,
                max_speed: outcome.max_speed,
                mean_compression: outcome.mean_compression,
                lost: outcome.lost,
                sane: outcome.sane,
                rejected,
            },
            None => Self {
                rejected,
                ..Default::default()
            },
        }
    }
}

/// A frame search's result: the first sane setting with its outcome (none when no setting
/// was sane), and the settings that failed before it, with why.
type SearchResult = (Option<(FrameSetting, FrameOutcome)>, Vec<String>);

/// Tries `settings` in order until one is sane (see [`SearchResult`]).
fn frame_search(
    build: Builder,
    scene: &pbf_sim::Scene,
    params: &SimParams,
    limits: &Limits,
    settings: Vec<FrameSetting>,
    progress: &mut dyn FnMut(&str),
) -> Result<SearchResult, SimError> {
    let limit = sane_max_speed();
    let mut rejected = Vec::new();
    for setting in settings {
        let name = if setting.over_relaxation == 1.0 {
            format!(
                "{} sub-steps x {} iterations (estimated {:.1} ms)",
                setting.substeps, setting.iterations, setting.estimated_ms
            )
        } else {
            format!(
                "{} sub-steps x {} iterations, over-relaxation {} (estimated {:.1} ms)",
                setting.substeps, setting.iterations, setting.over_relaxation, setting.estimated_ms
            )
        };
        progress(&format!("frame search: {name}"));
        let frame_params = SimParams {
            time_step: FRAME,
            substeps: setting.substeps,
            iterations: setting.iterations,
            over_relaxation: setting.over_relaxation,
            ..params.clone()
        };
        let outcome = frame_run(build(scene.clone(), frame_params, limits)?, limit);
        if outcome.sane {
            return Ok((Some((setting, outcome)), rejected));
        }
        rejected.push(format!("{name}: {}", outcome.verdict));
    }
    Ok((None, rejected))
}

/// One size's benchmark: `substeps` timed sub-steps for (a), then the frame search for (b).
/// `progress` is told what runs, for people watching.
pub fn run_size(
    particles: usize,
    substeps: usize,
    progress: &mut dyn FnMut(&str),
) -> Result<SizeReport, SimError> {
    run_size_on("cpu", &cpu_world, particles, substeps, progress)
}

/// [`run_size`] on the worlds `build` makes, reported as stepped by `backend`.
pub fn run_size_on(
    backend: &str,
    build: Builder,
    particles: usize,
    substeps: usize,
    progress: &mut dyn FnMut(&str),
) -> Result<SizeReport, SimError> {
    let (scene, params) = Preset::DamBreak.build(Some(particles))?;
    let limits = Limits {
        max_particles: particles.max(1),
    };
    let threads = rayon::current_num_threads();

    // (a) Equal work: single sub-steps of 1/120 s from the start of the flow.
    progress("sub-step timing");
    let substep_params = SimParams {
        time_step: FRAME / 2.0,
        substeps: 1,
        ..params.clone()
    };
    let mut world = build(scene.clone(), substep_params.clone(), &limits)?;
    for _ in 0..3 {
        world.step();
    }
    let mut totals = Vec::with_capacity(substeps);
    let mut per_stage = StageSeries::with_capacity(substeps);
    let mut sums = Vec::with_capacity(substeps);
    let mut neighbours = 0.0;
    for _ in 0..substeps.max(1) {
        totals.push(timed_step(world.as_mut()));
        let stats = world.stats();
        per_stage.push(&stats.stage_ms);
        sums.push(stats.stage_ms.total());
        neighbours += stats.mean_neighbours;
    }
    let ms_per_substep = median(&mut totals);
    let stage_sum_ms = median(&mut sums);
    let stages = per_stage.medians();
    // Said before the frame searches, which take far longer: a run cut short keeps it.
    progress(&format!(
        "sub-step {ms_per_substep:.3} ms (median of {}; stages summed {stage_sum_ms:.3} ms)",
        totals.len()
    ));
    let iterations = params.iterations;

    // (b) The cheapest setting, by (a)'s estimate, that keeps the flow sane over the window;
    // (c) the same with over-relaxed iterations.
    let constraint_ms = stages.get("constraint_solve").copied().unwrap_or(0.0);
    let fixed_ms = (ms_per_substep - constraint_ms).max(0.0);
    let iteration_ms = constraint_ms / f64::from(iterations.max(1));
    let plain = frame_settings(fixed_ms, iteration_ms, &[1.0]);
    let frame = SaneFrame::from_search(frame_search(
        build, &scene, &params, &limits, plain, progress,
    )?);
    let over = frame_settings(fixed_ms, iteration_ms, &OVER_RELAXATION_CANDIDATES);
    let over_relaxed = SaneFrame::from_search(frame_search(
        build, &scene, &params, &limits, over, progress,
    )?);
    Ok(SizeReport {
        particles,
        threads,
        backend: backend.to_string(),
        simd: Simd::default_path().name(),
        iterations,
        ms_per_substep,
        stages,
        stage_sum_ms,
        particle_steps_per_s: particles as f64 / (ms_per_substep * 1e-3),
        ns_per_particle_iteration: ms_per_substep * 1e6
            / (particles as f64 * f64::from(iterations)),
        mean_neighbours: neighbours / substeps.max(1) as f64,
        frame,
        max_speed_limit: sane_max_speed(),
        over_relaxed,
    })
}

#[derive(Default)]
struct FrameOutcome {
    sane: bool,
    verdict: String,
    ms_per_frame: f64,
    max_speed: f64,
    mean_compression: f64,
    lost: usize,
}

/// Runs frames over the sanity window, stopping early once a criterion is broken for good.
fn frame_run(mut world: Box<dyn Simulation>, speed_limit: f64) -> FrameOutcome {
    let frames = (SANE_WINDOW / f64::from(FRAME)).round() as usize;
    let mut times = Vec::with_capacity(frames);
    let mut compression_sum = 0.0;
    let mut outcome = FrameOutcome::default();
    for frame in 0..frames {
        times.push(timed_frame(world.as_mut()));
        let stats = world.stats();
        outcome.max_speed = outcome.max_speed.max(stats.max_speed);
        outcome.lost = outcome.lost.max(stats.outside);
        compression_sum += stats.mean_compression;
        if let WorldStatus::Diverged { reason, .. } = &stats.status {
            outcome.verdict = format!("diverged at frame {frame}: {reason}");
            return outcome;
        }
        if outcome.max_speed > speed_limit {
            outcome.verdict = format!(
                "max speed {:.2} m/s over the limit {:.2} at frame {frame}",
                outcome.max_speed, speed_limit
            );
            return outcome;
        }
        if compression_sum / frames as f64 > SANE_MEAN_COMPRESSION {
            outcome.verdict = format!(
                "mean compression over the window already above {} % at frame {frame}",
                SANE_MEAN_COMPRESSION * 100.0
            );
            return outcome;
        }
    }
    outcome.mean_compression = compression_sum / frames as f64;
    outcome.ms_per_frame = median(&mut times);
    outcome.sane = outcome.lost == 0;
    outcome.verdict = if outcome.sane {
        "sane".into()
    } else {
        format!("{} particles lost", outcome.lost)
    };
    outcome
}

/// Each stage's time over a series of steps, ms.
pub(crate) struct StageSeries {
    values: Vec<Vec<f64>>,
}

impl StageSeries {
    /// Room for `steps` steps.
    pub fn with_capacity(steps: usize) -> Self {
        let stages = StageTimes::default().named().len();
        Self {
            values: (0..stages).map(|_| Vec::with_capacity(steps)).collect(),
        }
    }

    /// Adds one step's stage times.
    pub fn push(&mut self, times: &StageTimes) {
        for (values, (_, ms)) in self.values.iter_mut().zip(times.named()) {
            values.push(ms);
        }
    }

    /// Each stage's median, by name.
    pub fn medians(&mut self) -> std::collections::BTreeMap<String, f64> {
        let names = StageTimes::default().named().map(|(name, _)| name);
        names
            .iter()
            .zip(self.values.iter_mut())
            .map(|(name, values)| (name.to_string(), median(values)))
            .collect()
    }
}

/// Median of `values` (sorted in place); 0 for none.
pub fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    let mid = values.len() / 2;
    if values.len() % 2 == 1 {
        values[mid]
    } else {
        0.5 * (values[mid - 1] + values[mid])
    }
}

/// What the viscosity solve costs on the dam break at one size.
#[derive(Clone, Debug, Serialize)]
pub struct ViscosityCost {
    /// Particles.
    pub particles: usize,
    /// Dynamic viscosity, Pa·s.
    pub viscosity: f32,
    /// Solver threads.
    pub threads: usize,
    /// The SIMD path of the pair loops.
    pub simd: &'static str,
    /// Median wall time of the viscosity solve per 1/60 s step (two sub-steps), ms.
    pub viscosity_ms_per_step: f64,
    /// Median wall time of the whole step with viscosity, ms.
    pub ms_per_step: f64,
    /// Median wall time of the same steps with viscosity 0, ms.
    pub ms_per_step_without: f64,
    /// Median conjugate-gradient iterations per step (both sub-steps together).
    pub cg_iterations_per_step: f64,
    /// Largest final relative residual seen.
    pub max_residual: f64,
}

/// Times `steps` steps of the dam break at `particles` with `viscosity` (Pa·s) and honey's
/// density, against the same steps without viscosity. Both start from the same state after
/// three steps of warm-up, so the flow (hence the work) is comparable.
pub fn viscosity_cost(
    particles: usize,
    viscosity: f32,
    steps: usize,
    progress: &mut dyn FnMut(&str),
) -> Result<ViscosityCost, SimError> {
    let (scene, params) = Preset::DamBreak.build(Some(particles))?;
    let limits = Limits {
        max_particles: particles.max(1),
    };
    let honey = SimParams {
        viscosity,
        ..Material::Honey20C.apply(&params)
    };
    // Per step: total ms, solve ms, CG iterations; and the largest residual.
    type Series = (Vec<f64>, Vec<f64>, Vec<f64>, f64);
    let mut measure = |viscosity: f32| -> Result<Series, SimError> {
        progress(if viscosity > 0.0 {
            "with viscosity"
        } else {
            "without viscosity"
        });
        let params = SimParams {
            viscosity,
            ..honey.clone()
        };
        let mut world = World::new(scene.clone(), params, &limits)?;
        for _ in 0..3 {
            world.step();
        }
        let (mut total, mut solve, mut iterations, mut residual) =
            (Vec::new(), Vec::new(), Vec::new(), 0.0f64);
        for _ in 0..steps.max(1) {
            let stats = world.step();
            total.push(stats.stage_ms.total());
            solve.push(stats.stage_ms.viscosity);
            iterations.push(f64::from(stats.viscosity_iterations));
            residual = residual.max(stats.viscosity_residual);
        }
        Ok((total, solve, iterations, residual))
    };
    let (mut total, mut solve, mut iterations, max_residual) = measure(viscosity)?;
    let (mut without, _, _, _) = measure(0.0)?;
    Ok(ViscosityCost {
        particles,
        viscosity,
        threads: rayon::current_num_threads(),
        simd: Simd::default_path().name(),
        viscosity_ms_per_step: median(&mut solve),
        ms_per_step: median(&mut total),
        ms_per_step_without: median(&mut without),
        cg_iterations_per_step: median(&mut iterations),
        max_residual,
    })
}

/// Simulated time of the dam-break frame that `bench --mesh` reconstructs, s: the column has
/// collapsed into a wave running along the floor, with a thin front and splashes.
pub const MESH_FRAME_TIME: f32 = 0.5;

/// The dam break at `particles` after `seconds` of flow at 2 sub-steps per 1/60 s frame:
/// its positions (m) and parameters. What the mesh benchmark and the mesh tests reconstruct.
pub fn dam_break_frame(
    particles: usize,
    seconds: f32,
) -> Result<(Vec<glam::Vec3A>, SimParams), SimError> {
    let (scene, params) = Preset::DamBreak.build(Some(particles))?;
    let params = SimParams {
        time_step: FRAME,
        substeps: 2,
        ..params
    };
    let limits = Limits {
        max_particles: particles.max(1),
    };
    let mut world = World::new(scene, params, &limits)?;
    let frames = (seconds / FRAME).round() as usize;
    for _ in 0..frames {
        world.step();
    }
    Ok((world.positions().to_vec(), world.params().clone()))
}

/// What reconstructing one dam-break frame costs.
#[derive(Clone, Debug, Serialize)]
pub struct MeshCost {
    /// Particles in the frame.
    pub particles: usize,
    /// Threads of the rayon pool.
    pub threads: usize,
    /// Simulated time of the frame, s.
    pub frame_time: f32,
    /// The reconstruction's parameters (defaults from the dam break's).
    pub surface: pbf_surface::SurfaceParams,
    /// Median wall time of one reconstruction (normals included), ms.
    pub ms: f64,
    /// Fastest reconstruction, ms.
    pub min_ms: f64,
    /// Triangles of the mesh.
    pub triangles: usize,
    /// Vertices of the mesh.
    pub vertices: usize,
    /// The mesh's volume over N x spacing³ (1 is the fluid's own volume).
    pub volume_ratio: f64,
}

/// Times `rounds` reconstructions of the dam break at `particles`, [`MESH_FRAME_TIME`] into
/// the flow, with the default surface parameters.
pub fn mesh_cost(
    particles: usize,
    rounds: usize,
    progress: &mut dyn FnMut(&str),
) -> Result<MeshCost, pbf_surface::SurfaceError> {
    progress("simulating the frame");
    let (positions, params) = dam_break_frame(particles, MESH_FRAME_TIME)
        .map_err(|e| pbf_surface::SurfaceError::Reconstruction(e.to_string()))?;
    let surface = pbf_surface::SurfaceParams::for_fluid(&params);
    let mut times = Vec::with_capacity(rounds);
    let mut mesh = pbf_surface::Mesh::default();
    for round in 0..rounds.max(1) {
        progress(&format!(
            "reconstruction {} of {}",
            round + 1,
            rounds.max(1)
        ));
        let started = std::time::Instant::now();
        mesh = pbf_surface::reconstruct(&positions, &surface)?;
        times.push(started.elapsed().as_secs_f64() * 1e3);
    }
    let fluid_volume = positions.len() as f64 * f64::from(params.particle_spacing).powi(3);
    Ok(MeshCost {
        particles: positions.len(),
        threads: rayon::current_num_threads(),
        frame_time: MESH_FRAME_TIME,
        surface,
        min_ms: times.iter().copied().fold(f64::INFINITY, f64::min),
        ms: median(&mut times),
        triangles: mesh.triangles.len(),
        vertices: mesh.vertices.len(),
        volume_ratio: mesh.signed_volume() / fluid_volume,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The search tries settings cheapest first: one sub-step with more iterations comes
    /// before two sub-steps where the estimate says it costs less, and every pair is there
    /// (with each over-relaxation asked for, the smaller first).
    #[test]
    fn frame_settings_are_every_pair_cheapest_first() {
        let settings = frame_settings(20.0, 10.0, &[1.0]);
        assert_eq!(
            settings.len(),
            SUBSTEP_CANDIDATES.len() * ITERATION_CANDIDATES.len()
        );
        assert!(settings
            .windows(2)
            .all(|w| w[0].estimated_ms <= w[1].estimated_ms));
        let pairs: Vec<(u32, u32)> = settings[..4]
            .iter()
            .map(|s| (s.substeps, s.iterations))
            .collect();
        // 60, 80, 100, then 1 x 12 (140) against 2 x 4 (120): 2 x 4 first.
        assert_eq!(pairs, [(1, 4), (1, 6), (1, 8), (2, 4)]);
        assert!(settings.iter().all(|s| s.over_relaxation == 1.0));
        assert_eq!(settings[0].estimated_ms, 60.0);
        // With over-relaxations, each pair's come together, the smaller first.
        let over = frame_settings(20.0, 10.0, &OVER_RELAXATION_CANDIDATES);
        assert_eq!(over.len(), 2 * settings.len());
        let first: Vec<(u32, u32, f32)> = over[..4]
            .iter()
            .map(|s| (s.substeps, s.iterations, s.over_relaxation))
            .collect();
        assert_eq!(
            first,
            [(1, 4, 1.25), (1, 4, 1.5), (1, 6, 1.25), (1, 6, 1.5)]
        );
    }
}
