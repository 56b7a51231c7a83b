//! [`GpuWorld`]: a world stepped on the GPU, with the CPU world's interface.

use std::cell::{Cell, OnceCell, RefCell};
use std::sync::Arc;
use std::time::Instant;

use glam::Vec3A;
use pbf_sim::conformation::{Conformation, IDENTITY};
use pbf_sim::emitter::{EmitterState, Pipe};
use pbf_sim::walls::{WallGeometry, Walls};
use pbf_sim::{
    Interrupted, Limits, Scene, SimError, SimParams, Simulation, StageTimes, StepStats, World,
};

use super::buffers::{
    Buffers, STATS, STATS_OFFSET, STEP_READBACK_BYTES, STEP_SCALARS_BYTES, STEP_SCALARS_OFFSET,
    VEC4, WORD,
};
use super::device::Gpu;
use super::error::GpuError;
use super::frame::{fitted, Arrays, Frame};
use super::measure::{measure, State, Totals};
use super::pipelines::{Pipelines, WORKGROUP};
use super::rheology;
use super::timing::{Stage, Timing};
use super::uniforms::{GridShape, Uniforms, MAX_PIPES};

/// The most particles one dispatch reaches: 65,535 workgroups of 128.
pub const MAX_GPU_PARTICLES: usize = 65_535 * WORKGROUP as usize;

/// A simulation on the GPU: the same scene, parameters and step as [`World`], the passes in
/// compute shaders (`shaders/step.wgsl`).
///
/// Nothing leaves the GPU inside a step. After it, the GPU sums the step's statistics as the
/// CPU's world measures its own, and the step reads back those few words only. Each array of
/// the particles (positions, velocities, densities, ids and, where the conformation model
/// runs, conformations) is read back at most once per step, when it is first asked for: a
/// session that publishes every fourth step, or a batch of steps, reads only the frames it
/// shows, and a viewer that shows positions alone reads only those (`frame.rs`).
/// The arrays are in the GPU's cell-sorted order, which is not the CPU's:
/// [`Simulation::ids`] gives each slot's stable id.
///
/// Particles within a cell keep their order from the sub-step before (a stable counting
/// sort, as on the CPU), whatever order the GPU's atomics ran in, so two runs of the same world
/// on the same adapter are the same bit for bit.
pub struct GpuWorld {
    gpu: Arc<Gpu>,
    params: SimParams,
    scene: Scene,
    grid: GridShape,
    buffers: Buffers,
    /// Particles in the world (the emitters add some between sub-steps).
    count: usize,
    /// The particles after the last step, each array read back when first asked for.
    frame: Frame,
    /// The latest array of each kind read, given where a readback fails (the next step then
    /// reports the GPU's failure).
    last_read: RefCell<Arrays>,
    /// Steps whose particles were read back (some array of them), so far.
    frames_read: Cell<u64>,
    /// Bytes of particle arrays read back so far.
    bytes_read: Cell<u64>,
    /// Whether the GPU's conformation buffer holds every particle's tensor: some particle
    /// follows the conformation model.
    tensors: bool,
    step: u64,
    time: f64,
    stats: StepStats,
    /// Stage times from the GPU's timestamps, where the adapter has them.
    timing: Option<Timing>,
    /// Wall time of the last step, submission to the readback of its statistics, ms.
    wall_ms: f64,
    /// The last step's viscosity solves: iterations summed, largest final residual.
    viscosity: (u32, f64),
    /// By rheology source, the sub-step's constants (`rheology.rs`); empty for one rheology.
    rheology_table: Vec<rheology::Entry>,
    /// Each particle id's rheology source (empty for one rheology).
    sources_by_id: Vec<u32>,
    /// The emitters' running states. They emit on the host, as on the CPU, and hand their
    /// discs to the GPU between sub-steps.
    emitters: Vec<EmitterState>,
    /// The id of the next emitted particle.
    next_id: u32,
    /// The sub-step's constants for the particle count of the last upload
    /// (`Uniforms::for_count` makes another count's).
    uniforms: Uniforms,
    /// How the viscosity solve's iterations are recorded, and the budget the adaptive
    /// recording gives the next step, iterations per sub-step.
    recording: SolveRecording,
    solve_budget: u32,
    /// The most iterations a sub-step's solve took in the last step run.
    most_iterations: u32,
    /// Steps stepped again, their solve having outrun the budget.
    redone: u64,
}

/// How many of the viscosity solve's iterations a step records per sub-step. Every recorded
/// iteration past convergence still costs its five dispatches (the per-particle ones dispatch
/// no workgroup, the two one-workgroup reductions return at once). Where
/// `viscosity_max_iterations` is far above the need (the coil allows 500 and needs about 45)
/// they were most of the solve's time on lavapipe, and on a GPU, where a dispatch costs
/// microseconds, thousands of them a sub-step would be most of the step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SolveRecording {
    /// Twice the most iterations a sub-step needed in the last step, and 8 more (at least 8,
    /// 32 for the first step; falling by an eighth a step at most). A step whose solve was
    /// still running when its recorded iterations ran out is stepped again from its start
    /// with all of them recorded: the result is always that of [`SolveRecording::All`], bit
    /// for bit, and the world counts the steps redone ([`GpuWorld::steps_redone`]).
    #[default]
    Adaptive,
    /// Every iteration up to `viscosity_max_iterations`: no step is ever stepped again.
    All,
}

/// The budget of the first step, iterations per sub-step.
const FIRST_BUDGET: u32 = 32;
/// The budget's floor, and what it adds to twice the need.
const MIN_BUDGET: u32 = 8;
const BUDGET_MARGIN: u32 = 8;

/// What a step changes on the host, kept to step it again (the GPU keeps its particles in
/// the backup buffers).
struct StepStart {
    emitters: Vec<EmitterState>,
    next_id: u32,
    time: f64,
    uniforms: Uniforms,
    count: usize,
}

/// How a step's run ended.
enum Ran {
    /// Its statistics read back: the first sub-step that had particles, if one had, and the
    /// statistics passes' sums (zeros where no sub-step had particles).
    Recorded(Option<u32>, Totals),
    /// Some sub-step's solve outran its recorded iterations: nothing was read back.
    Cut,
    /// The GPU failed, as the driver says.
    Failed(String),
}

impl GpuWorld {
    /// Builds the world as [`World::new`] does (the same validation, the same particles), and
    /// uploads it. What the GPU step does not do is refused as [`supported`] says.
    pub fn new(
        gpu: Arc<Gpu>,
        scene: Scene,
        params: SimParams,
        limits: &Limits,
    ) -> Result<Self, GpuError> {
        supported(&scene)?;
        let world = World::new(scene, params, limits)?;
        Self::from_world(gpu, &world)
    }

    /// The state of a CPU world (between its steps) moved to the GPU: its particles, scene,
    /// parameters, step count and time.
    pub fn from_world(gpu: Arc<Gpu>, world: &World) -> Result<Self, GpuError> {
        let (scene, params) = (world.scene().clone(), world.params().clone());
        supported(&scene)?;
        let n = world.particle_count();
        let emitters = world.emitters().to_vec();
        // The buffers hold what the emitters will add too: they are sized once.
        let capacity = emitters
            .iter()
            .map(EmitterState::remaining)
            .fold(n, usize::saturating_add);
        // The largest buffer (the sort's target) holds 64 bytes per particle.
        let by_memory = gpu.max_binding_bytes() / (4 * VEC4);
        let cap = MAX_GPU_PARTICLES.min(usize::try_from(by_memory).unwrap_or(usize::MAX));
        if capacity > cap {
            return Err(SimError::TooManyParticles {
                count: capacity,
                cap,
            }
            .into());
        }
        let next_id = world.ids().iter().max().map_or(0, |&id| id + 1);
        let grid = GridShape::new(&scene.container, params.smoothing_radius, capacity);
        let rheology_table = rheology::table(&scene, &params);
        let sources_by_id = match rheology_table.is_empty() {
            true => Vec::new(),
            // Emitted particles follow the parameters (source 0), as on the CPU.
            false => rheology::sources_by_id(
                world.rheology_sources(),
                world.ids(),
                next_id as usize + (capacity - n),
            ),
        };
        let pipes = pipes_of(&emitters, &params);
        let (uniforms, walls) = uniforms_of(&scene, &params, &grid, n, &rheology_table, &pipes);
        let buffers = Buffers::new(
            &gpu,
            capacity,
            &grid,
            &uniforms,
            &walls.shear_table,
            (&sources_by_id, &rheology_table),
        );
        let arrays = Arrays {
            position: world.positions().to_vec(),
            velocity: world.velocities().to_vec(),
            id: world.ids().to_vec(),
            density: world.densities().collect(),
            conformation: world.conformations().to_vec(),
        };
        let mut gpu_world = Self {
            params,
            scene,
            grid,
            buffers,
            count: n,
            frame: Frame::default(),
            last_read: RefCell::default(),
            frames_read: Cell::new(0),
            bytes_read: Cell::new(0),
            tensors: false,
            step: world.step_count(),
            time: world.time(),
            stats: world.stats().clone(),
            timing: Timing::new(&gpu.device, &gpu.queue),
            wall_ms: 0.0,
            viscosity: (0, 0.0),
            rheology_table,
            sources_by_id,
            emitters,
            next_id,
            uniforms,
            recording: SolveRecording::default(),
            solve_budget: FIRST_BUDGET,
            most_iterations: 0,
            redone: 0,
            gpu,
        };
        gpu_world.upload(arrays);
        Ok(gpu_world)
    }

    /// Gives every particle a conformation, I where it had none, where some particle follows
    /// the conformation model, and forgets them where none does, as the CPU's world does;
    /// whether one does.
    fn fit_conformations(&mut self) -> bool {
        let viscoelastic = self.viscoelastic();
        if viscoelastic && !self.tensors && self.count > 0 {
            let rows = conformation_rows(&vec![IDENTITY; self.count]);
            let queue = &self.gpu.queue;
            queue.write_buffer(&self.buffers.conformation, 0, bytemuck::cast_slice(&rows));
        }
        if viscoelastic != self.tensors {
            // A frame already read shows the switch too.
            if let Some(conformation) = self.frame.conformation.get_mut() {
                *conformation = match viscoelastic {
                    true => vec![IDENTITY; self.count],
                    false => Vec::new(),
                };
            }
        }
        self.tensors = viscoelastic;
        viscoelastic
    }

    /// Writes `arrays` (a CPU world's particles) to the GPU, and keeps them as the frame
    /// until the first step.
    fn upload(&mut self, mut arrays: Arrays) {
        let queue = &self.gpu.queue;
        let b = &self.buffers;
        let (position, velocity) = (to_vec4(&arrays.position), to_vec4(&arrays.velocity));
        queue.write_buffer(&b.position, 0, bytemuck::cast_slice(&position));
        queue.write_buffer(&b.velocity, 0, bytemuck::cast_slice(&velocity));
        queue.write_buffer(&b.ids, 0, bytemuck::cast_slice(&arrays.id));
        let viscoelastic = self.viscoelastic();
        if viscoelastic && arrays.conformation.len() == self.count {
            let rows = conformation_rows(&arrays.conformation);
            queue.write_buffer(&b.conformation, 0, bytemuck::cast_slice(&rows));
            self.tensors = true;
        } else {
            arrays.conformation.clear();
        }
        self.frame = Frame::of(arrays);
        self.fit_conformations();
    }

    /// Advances the world by one step (`params.substeps` sub-steps) and returns its
    /// statistics. A diverged world does not move; its statistics say why, as on the CPU. A
    /// failing GPU (a lost device) diverges the world with the driver's message.
    ///
    /// The viscosity solve's iterations are recorded up to a budget that follows what the
    /// last steps needed ([`SolveRecording`]); a step whose solve was still running when its
    /// budget ran out is stepped again from its start with every iteration recorded, so the
    /// result is the one recording them all gives, bit for bit.
    pub fn step(&mut self) -> &StepStats {
        if matches!(self.stats.status, pbf_sim::WorldStatus::Diverged { .. }) {
            return &self.stats;
        }
        let started = Instant::now();
        // The last step's frame goes with it (what was read of it kept for a readback that
        // fails).
        std::mem::take(&mut self.frame).keep_in(self.last_read.get_mut());
        let max_iterations = self.params.viscosity_max_iterations;
        let budget = match self.recording {
            SolveRecording::All => max_iterations,
            SolveRecording::Adaptive => self.solve_budget.min(max_iterations),
        };
        let start = StepStart {
            emitters: self.emitters.clone(),
            next_id: self.next_id,
            time: self.time,
            uniforms: self.uniforms,
            count: self.count,
        };
        let mut ran = self.run(budget, false);
        if matches!(ran, Ran::Cut) {
            // Back to the step's start: the particles and the warm start are in their
            // backups on the GPU, the rest here.
            self.emitters = start.emitters;
            self.next_id = start.next_id;
            self.time = start.time;
            self.uniforms = start.uniforms;
            self.count = start.count;
            let queue = &self.gpu.queue;
            queue.write_buffer(
                &self.buffers.uniforms,
                0,
                bytemuck::bytes_of(&self.uniforms),
            );
            self.redone += 1;
            ran = self.run(max_iterations, true);
        }
        let recorded = match ran {
            Ran::Recorded(first, totals) => Ok((first, totals)),
            // With every iteration recorded nothing is cut (the shader ends the solve at
            // `viscosity_max_iterations`): this would be a broken shader, not the world's.
            Ran::Cut => Err("a step with every iteration recorded was cut".to_string()),
            Ran::Failed(reason) => Err(reason),
        };
        let (first_recorded, totals) = match recorded {
            Ok(recorded) => recorded,
            Err(reason) => {
                self.step += 1;
                self.stats.status = pbf_sim::WorldStatus::Diverged {
                    reason: format!("the GPU failed: {reason}"),
                    step: self.step,
                };
                return &self.stats;
            }
        };
        // The budget rises at once to twice the need and some, and falls slowly after it.
        let need = 2 * self.most_iterations + BUDGET_MARGIN;
        let fallen = budget - budget / 8;
        self.solve_budget = need
            .max(fallen)
            .clamp(MIN_BUDGET, max_iterations.max(MIN_BUDGET));
        self.step += 1;
        let substeps = self.params.substeps;
        let times = match (&self.timing, first_recorded) {
            (Some(timing), Some(first)) => timing.read(first..substeps, self.viscous()),
            _ => StageTimes::default(),
        };
        self.wall_ms = started.elapsed().as_secs_f64() * 1e3;
        self.stats = measure(
            &State {
                params: &self.params,
                particles: self.count,
                totals,
                viscoelastic: self.tensors,
                step: self.step,
                time: self.time,
            },
            times,
        );
        if self.viscous() {
            (
                self.stats.viscosity_iterations,
                self.stats.viscosity_residual,
            ) = self.viscosity;
        }
        if let Some(failure) = self.gpu.failure() {
            self.stats.status = pbf_sim::WorldStatus::Diverged {
                reason: format!("the GPU failed: {failure}"),
                step: self.step,
            };
        }
        &self.stats
    }

    /// Records, submits and reads back one step's statistics, with `budget` of the viscosity
    /// solve's iterations recorded per sub-step; `restore` first puts the step's start back
    /// from its backups (a step stepped again).
    fn run(&mut self, budget: u32, restore: bool) -> Ran {
        let substeps = self.params.substeps;
        let dt = self.params.substep_length();
        let gpu = Arc::clone(&self.gpu);
        let device = &gpu.device;
        let new_encoder = || {
            device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("pbf step"),
            })
        };
        let mut encoder = new_encoder();
        let viscoelastic = self.fit_conformations();
        let mut n = self.count;
        // The first sub-step with particles: an emitter's first disc may come later.
        let mut first_recorded = None;
        // The viscosity statistics count from 0 each step.
        self.gpu.queue.write_buffer(
            &self.buffers.scalars,
            STEP_SCALARS_OFFSET,
            &[0u8; STEP_SCALARS_BYTES as usize],
        );
        let b = &self.buffers;
        if !self.viscous() {
            // Switching the viscosity off forgets the warm start, as on the CPU.
            encoder.clear_buffer(&b.viscous_change, 0, None);
        }
        let (vec4s, words) = (n as u64 * VEC4, n as u64 * WORD);
        // The step's start, which a step that may be cut keeps to step again from: particles,
        // tensors and the warm start.
        let mut kept = vec![
            (&b.position, &b.position_backup, vec4s),
            (&b.velocity, &b.velocity_backup, vec4s),
            (&b.ids, &b.ids_backup, words),
            (&b.viscous_change, &b.viscous_backup, vec4s),
        ];
        if viscoelastic {
            kept.push((&b.conformation, &b.conformation_backup, 2 * vec4s));
        }
        let may_be_cut = self.viscous() && budget < self.params.viscosity_max_iterations;
        if n > 0 && (restore || may_be_cut) {
            for (live, backup, bytes) in kept {
                match restore {
                    true => encoder.copy_buffer_to_buffer(backup, 0, live, 0, bytes),
                    false => encoder.copy_buffer_to_buffer(live, 0, backup, 0, bytes),
                }
            }
        }
        for substep in 0..substeps {
            let discs = self.due_discs(dt);
            if !discs.ids.is_empty() {
                // The sub-steps recorded so far run first, with the count they were recorded
                // for: the new particles and the new count are written before the next
                // submission, after the ones before it.
                if first_recorded.is_some() {
                    let done = std::mem::replace(&mut encoder, new_encoder());
                    self.gpu.queue.submit([done.finish()]);
                }
                self.write_particles(n, &discs, viscoelastic);
                n += discs.ids.len();
                let uniforms = self.uniforms.for_count(n);
                self.gpu.queue.write_buffer(
                    &self.buffers.uniforms,
                    0,
                    bytemuck::bytes_of(&uniforms),
                );
                self.uniforms = uniforms;
            }
            if n > 0 {
                first_recorded.get_or_insert(substep);
                self.record_substep(&mut encoder, substep, n as u64, budget);
            }
            self.time += f64::from(dt);
        }
        self.count = n;
        if first_recorded.is_none() {
            self.gpu.queue.submit([encoder.finish()]);
            self.most_iterations = 0;
            return Ran::Recorded(None, Totals::default());
        }
        self.record_statistics(&mut encoder, n as u64);
        if let Some(timing) = &self.timing {
            timing.record_resolve(&mut encoder, substeps);
        }
        self.gpu.queue.submit([encoder.finish()]);
        match self.read_step() {
            Ok(Some(totals)) => Ran::Recorded(first_recorded, totals),
            Ok(None) => Ran::Cut,
            Err(reason) => Ran::Failed(reason),
        }
    }

    /// The number of steps stepped again because their viscosity solve outran the recorded
    /// iterations ([`SolveRecording::Adaptive`]): each cost about one more step.
    pub fn steps_redone(&self) -> u64 {
        self.redone
    }

    /// How the viscosity solve's iterations are recorded from the next step on.
    pub fn set_solve_recording(&mut self, recording: SolveRecording) {
        self.recording = recording;
    }

    /// The discs the emitters let out in the sub-step from now to `dt` s later, as the CPU
    /// emits them at a sub-step's start.
    fn due_discs(&mut self, dt: f32) -> Discs {
        let mut discs = Discs::default();
        for emitter in &mut self.emitters {
            emitter.emit(
                self.time as f32,
                dt,
                &mut discs.position,
                &mut discs.velocity,
                &mut discs.ids,
                &mut self.next_id,
            );
        }
        discs
    }

    /// Writes `discs` to the GPU after its `n` particles (unstretched, where the
    /// conformation model runs).
    fn write_particles(&self, n: usize, discs: &Discs, viscoelastic: bool) {
        let (queue, b) = (&self.gpu.queue, &self.buffers);
        let (at4, at1) = (n as u64 * VEC4, n as u64 * WORD);
        let (position, velocity) = (to_vec4(&discs.position), to_vec4(&discs.velocity));
        queue.write_buffer(&b.position, at4, bytemuck::cast_slice(&position));
        queue.write_buffer(&b.velocity, at4, bytemuck::cast_slice(&velocity));
        queue.write_buffer(&b.ids, at1, bytemuck::cast_slice(&discs.ids));
        // New particles start without a warm start.
        let zeros = vec![[0.0f32; 4]; discs.ids.len()];
        queue.write_buffer(&b.viscous_change, at4, bytemuck::cast_slice(&zeros));
        if viscoelastic {
            let rows = conformation_rows(&vec![IDENTITY; discs.ids.len()]);
            queue.write_buffer(&b.conformation, 2 * at4, bytemuck::cast_slice(&rows));
        }
    }

    fn record_substep(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        substep: u32,
        n: u64,
        budget: u32,
    ) {
        let p: &Pipelines = &self.gpu.pipelines;
        let b = &self.buffers;
        let particles = (n as u32).div_ceil(WORKGROUP);
        let blocks = self.grid.scan_blocks();
        let timing = self.timing.as_ref();
        // One compute pass per dispatch, so that each sees the writes of the one before;
        // the first and last pass of a stage carry its timestamps.
        let dispatch = |encoder: &mut wgpu::CommandEncoder,
                        pipeline: &wgpu::ComputePipeline,
                        groups: Groups,
                        stage: Stage,
                        (first, last): (bool, bool)| {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: None,
                timestamp_writes: timing.and_then(|t| t.writes(substep, stage, first, last)),
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &b.bind_group, &[]);
            match groups {
                Groups::Count(count) => pass.dispatch_workgroups(count, 1, 1),
                Groups::Reduction => {
                    pass.set_bind_group(1, &b.dispatch_group, &[]);
                    pass.dispatch_workgroups(1, 1, 1);
                }
                Groups::WhileSolving => pass.dispatch_workgroups_indirect(&b.solve_dispatch, 0),
            }
        };
        let pass = |encoder: &mut wgpu::CommandEncoder,
                    pipeline: &wgpu::ComputePipeline,
                    groups: u32,
                    stage: Stage,
                    at: (bool, bool)| {
            dispatch(encoder, pipeline, Groups::Count(groups), stage, at);
        };
        const ONLY: (bool, bool) = (true, true);
        const FIRST: (bool, bool) = (true, false);
        const MIDDLE: (bool, bool) = (false, false);
        const LAST: (bool, bool) = (false, true);
        pass(encoder, &p.predict, particles, Stage::Prediction, ONLY);
        // The counting sort by cell of the predicted positions.
        encoder.clear_buffer(&b.cell_count, 0, None);
        let search = Stage::NeighbourSearch;
        pass(encoder, &p.count, particles, search, FIRST);
        pass(encoder, &p.scan_blocks, blocks, search, MIDDLE);
        pass(encoder, &p.scan_top, 1, search, MIDDLE);
        pass(encoder, &p.add_offsets, blocks, search, MIDDLE);
        pass(encoder, &p.place_slots, particles, search, MIDDLE);
        pass(encoder, &p.stable_ranks, particles, search, MIDDLE);
        let viscoelastic = self.viscoelastic();
        if viscoelastic {
            pass(encoder, &p.scatter_conformation, particles, search, MIDDLE);
        }
        pass(encoder, &p.scatter, particles, search, LAST);
        let vec4s = n * VEC4;
        let words = n * WORD;
        encoder.copy_buffer_to_buffer(&b.sorted4, 0, &b.position, 0, vec4s);
        encoder.copy_buffer_to_buffer(&b.sorted4, vec4s, &b.velocity, 0, vec4s);
        encoder.copy_buffer_to_buffer(&b.sorted4, 2 * vec4s, &b.predicted, 0, vec4s);
        encoder.copy_buffer_to_buffer(&b.sorted4, 3 * vec4s, &b.viscous_change, 0, vec4s);
        encoder.copy_buffer_to_buffer(&b.sorted1, 0, &b.ids, 0, words);
        encoder.copy_buffer_to_buffer(&b.sorted1, words, &b.cell_of, 0, words);
        if viscoelastic {
            encoder.copy_buffer_to_buffer(&b.stress, 0, &b.conformation, 0, 2 * vec4s);
        }
        // The density constraint's Jacobi iterations.
        let iterations = self.params.iterations;
        let solve = Stage::ConstraintSolve;
        for k in 0..iterations {
            pass(encoder, &p.lambdas, particles, solve, (k == 0, false));
            pass(
                encoder,
                &p.corrections,
                particles,
                solve,
                (false, k + 1 == iterations),
            );
            encoder.copy_buffer_to_buffer(&b.corrected, 0, &b.predicted, 0, vec4s);
        }
        let holds = self.uniforms.holds();
        if holds {
            pass(encoder, &p.hold_positions, particles, solve, MIDDLE);
        }
        pass(
            encoder,
            &p.update_velocities,
            particles,
            Stage::VelocityAndPost,
            ONLY,
        );
        if self.viscous() {
            // The implicit solve on the constraint's velocities, `budget` iterations recorded
            // (after convergence the reductions return at once and the per-particle passes
            // dispatch no workgroup), then the motion with the solved velocity and one more
            // constraint pass (world.rs).
            let solve = Stage::Viscosity;
            let (reduction, solving) = (Groups::Reduction, Groups::WhileSolving);
            if viscoelastic {
                // The stored elastic stress pushes first; the solve then adds the stress the
                // sub-step's own motion builds, as a viscosity (pbf-sim's conformation.rs).
                pass(encoder, &p.stresses, particles, solve, FIRST);
                pass(encoder, &p.apply_stress, particles, solve, MIDDLE);
            }
            let assemble_at = if viscoelastic { MIDDLE } else { FIRST };
            pass(
                encoder,
                &p.viscosity_assemble,
                particles,
                solve,
                assemble_at,
            );
            pass(encoder, &p.viscosity_residual, particles, solve, MIDDLE);
            dispatch(encoder, &p.reduce_start, reduction, solve, MIDDLE);
            // The recorded iterations, five dispatches each, in one compute pass: wgpu makes
            // each dispatch of a compute pass its own usage scope and puts a barrier before
            // one that uses a storage buffer a dispatch before it wrote (read-write storage is
            // not an ordered use on Vulkan), so each sees the one before as separate passes
            // do (the bits are the same), for less of wgpu's encoding on the host: a
            // 1,000-particle honey_drop step took 0.9 to 1.5 ms to encode here with a pass per
            // dispatch, 0.7 to 0.9 ms so.
            let mut iterations = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("pbf viscosity iterations"),
                timestamp_writes: None,
            });
            iterations.set_bind_group(0, &b.bind_group, &[]);
            for _ in 0..budget {
                for (pipeline, groups) in [
                    (&p.viscosity_product, solving),
                    (&p.reduce_alpha, reduction),
                    (&p.viscosity_update, solving),
                    (&p.reduce_beta, reduction),
                    (&p.viscosity_direction, solving),
                ] {
                    iterations.set_pipeline(pipeline);
                    match groups {
                        Groups::Reduction => {
                            iterations.set_bind_group(1, &b.dispatch_group, &[]);
                            iterations.dispatch_workgroups(1, 1, 1);
                        }
                        _ => iterations.dispatch_workgroups_indirect(&b.solve_dispatch, 0),
                    }
                }
            }
            drop(iterations);
            pass(encoder, &p.viscosity_finish, particles, solve, MIDDLE);
            pass(encoder, &p.reduce_finish, 1, solve, MIDDLE);
            pass(encoder, &p.lambdas, particles, solve, MIDDLE);
            // The stage's last pass carries its closing timestamp.
            let last_at = |is_last: bool| if is_last { LAST } else { MIDDLE };
            pass(
                encoder,
                &p.corrections,
                particles,
                solve,
                last_at(!holds && !viscoelastic),
            );
            encoder.copy_buffer_to_buffer(&b.corrected, 0, &b.predicted, 0, vec4s);
            if holds {
                let at = last_at(!viscoelastic);
                pass(encoder, &p.hold_positions, particles, solve, at);
            }
            if viscoelastic {
                // The stretch by the sub-step's whole motion, the extra pass's included.
                pass(encoder, &p.advance_conformation, particles, solve, LAST);
            }
        }
        let post = Stage::Post;
        pass(encoder, &p.density_vorticity, particles, post, FIRST);
        pass(encoder, &p.confine_and_smooth, particles, post, LAST);
        encoder.copy_buffer_to_buffer(&b.new_velocity, 0, &b.velocity, 0, vec4s);
        encoder.copy_buffer_to_buffer(&b.predicted, 0, &b.position, 0, vec4s);
    }

    /// Records the statistics passes over `n` particles, and the copy of their sums and the
    /// solve's step statistics into the step's staging buffer.
    fn record_statistics(&self, encoder: &mut wgpu::CommandEncoder, n: u64) {
        let (p, b) = (&self.gpu.pipelines, &self.buffers);
        let particles = (n as u32).div_ceil(WORKGROUP);
        // One pass: the second dispatch sees the first's partial sums, as the solve's
        // iterations see each other's (record_substep says why).
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("pbf statistics"),
            timestamp_writes: None,
        });
        pass.set_bind_group(0, &b.bind_group, &[]);
        for (pipeline, groups) in [(&p.stats_partial, particles), (&p.stats_total, 1)] {
            pass.set_pipeline(pipeline);
            pass.dispatch_workgroups(groups, 1, 1);
        }
        drop(pass);
        encoder.copy_buffer_to_buffer(
            &b.scalars,
            STEP_SCALARS_OFFSET,
            &b.step_staging,
            0,
            STEP_READBACK_BYTES,
        );
    }

    /// Waits for the step and reads its statistics: their sums, or `None` where some
    /// sub-step's viscosity solve outran its recorded iterations (the step is then stepped
    /// again, and its stage times are discarded).
    fn read_step(&mut self) -> Result<Option<Totals>, String> {
        if let Some(timing) = &self.timing {
            timing.map();
        }
        let staging = &self.buffers.step_staging;
        let words: Vec<f32> = self.map_and_read(staging, STEP_READBACK_BYTES, |bytes| {
            bytemuck::cast_slice(bytes).to_vec()
        })?;
        let [iterations, residual, most, cut] = [words[0], words[1], words[2], words[3]];
        self.most_iterations = most as u32;
        if cut > 0.0 {
            if let Some(timing) = &self.timing {
                // Its stage times are the redone step's.
                timing.discard();
            }
            return Ok(None);
        }
        self.viscosity = (iterations as u32, f64::from(residual));
        let at = ((STATS_OFFSET - STEP_SCALARS_OFFSET) / WORD) as usize;
        Ok(Some(Totals::from_words(&words[at..at + STATS as usize])))
    }

    /// Maps `buffer` (whose copies were submitted), waits for the GPU, and gives what `read`
    /// makes of its bytes.
    fn map_and_read<T>(
        &self,
        buffer: &wgpu::Buffer,
        bytes: u64,
        read: impl FnOnce(&[u8]) -> T,
    ) -> Result<T, String> {
        let slice = buffer.slice(..bytes);
        let (sender, receiver) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |result| {
            let _ = sender.send(result);
        });
        self.gpu
            .device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| e.to_string())?;
        receiver
            .recv()
            .map_err(|e| e.to_string())?
            .map_err(|e| e.to_string())?;
        let made = {
            let view = slice.get_mapped_range().map_err(|e| e.to_string())?;
            read(&view)
        };
        buffer.unmap();
        Ok(made)
    }

    /// One array of the particles after the last step, read back from `buffer` (`stride`
    /// bytes a particle, `decode` appending the values of its bytes) on the first call after
    /// the step, into the memory of the last array of its kind read (`last` picks it out of
    /// [`Arrays`]): a new array each step would be memory the system maps afresh, page by
    /// page, 64 MB of positions at 4M particles (`frame.rs`). Where the readback fails, that
    /// last array, fitted to the particle count: the next step reports the GPU's failure.
    fn array<'a, T: Clone + Default>(
        &'a self,
        cell: &'a OnceCell<Vec<T>>,
        (buffer, stride): (&wgpu::Buffer, u64),
        decode: impl FnOnce(&[u8], &mut Vec<T>),
        last: impl FnOnce(&mut Arrays) -> &mut Vec<T>,
    ) -> &'a [T] {
        if cell.get().is_none() && self.frame.is_unread() {
            self.frames_read.set(self.frames_read.get() + 1);
        }
        cell.get_or_init(|| {
            let mut arrays = self.last_read.borrow_mut();
            let kept = last(&mut arrays);
            let read = self.read_array(buffer, stride, |bytes| {
                // Only a readback that mapped takes the last array's memory.
                let mut values = std::mem::take(&mut *kept);
                values.clear();
                decode(bytes, &mut values);
                values
            });
            read.unwrap_or_else(|_| fitted(kept, self.count))
        })
    }

    /// Steps whose particles were read back, some array of them: at most one a step, and
    /// only the steps whose particles were asked for.
    pub fn frames_read(&self) -> u64 {
        self.frames_read.get()
    }

    /// Bytes of particle arrays read back from the GPU so far: 16 a particle for the
    /// positions, the velocities and the densities each, 4 for the ids, 32 for the
    /// conformations.
    pub fn bytes_read(&self) -> u64 {
        self.bytes_read.get()
    }

    /// Copies the particles' `stride`-byte values from `buffer` into the staging buffer and
    /// gives what `read` makes of them (of no bytes where there are no particles: wgpu maps
    /// no empty range).
    fn read_array<T>(
        &self,
        buffer: &wgpu::Buffer,
        stride: u64,
        read: impl FnOnce(&[u8]) -> Vec<T>,
    ) -> Result<Vec<T>, String> {
        let bytes = self.count as u64 * stride;
        if bytes == 0 {
            return Ok(read(&[]));
        }
        let device = &self.gpu.device;
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("pbf frame readback"),
        });
        encoder.copy_buffer_to_buffer(buffer, 0, &self.buffers.staging, 0, bytes);
        self.gpu.queue.submit([encoder.finish()]);
        self.bytes_read.set(self.bytes_read.get() + bytes);
        self.map_and_read(&self.buffers.staging, bytes, read)
    }

    /// Replaces the parameters, validated as [`World::set_params`] does (the spacing cannot
    /// change), from the next step on. A new smoothing radius may resize the grid.
    pub fn set_params(&mut self, params: SimParams) -> Result<(), SimError> {
        params.validate()?;
        if params.particle_spacing != self.params.particle_spacing {
            return Err(SimError::InvalidParam {
                field: "particle_spacing".into(),
                value: params.particle_spacing.to_string(),
                allowed: format!(
                    "{} (the spacing fixes the particles: rebuild the world to change it)",
                    self.params.particle_spacing
                ),
            });
        }
        let n = self.count;
        let capacity = self.buffers.capacity;
        let grid = GridShape::new(&self.scene.container, params.smoothing_radius, capacity);
        // The parameters' rheology and rest density enter the table, the sub-step's length
        // it and the pipes' reach.
        let table = rheology::table(&self.scene, &params);
        let pipes = pipes_of(&self.emitters, &params);
        let (uniforms, walls) = uniforms_of(&self.scene, &params, &grid, n, &table, &pipes);
        let regridded = grid != self.grid;
        if !regridded {
            let queue = &self.gpu.queue;
            queue.write_buffer(&self.buffers.uniforms, 0, bytemuck::bytes_of(&uniforms));
            if !table.is_empty() {
                let bytes = bytemuck::cast_slice(&table);
                queue.write_buffer(&self.buffers.rheology_table, 0, bytes);
            }
        } else {
            // The grid's buffers change size: new buffers, the particles copied over.
            let new = Buffers::new(
                &self.gpu,
                capacity,
                &grid,
                &uniforms,
                &walls.shear_table,
                (&self.sources_by_id, &table),
            );
            let old = std::mem::replace(&mut self.buffers, new);
            self.copy_particles(&old, n as u64);
            self.grid = grid;
        }
        self.rheology_table = table;
        self.uniforms = uniforms;
        self.params = params;
        // Switching the conformation model on starts every particle unstretched; switching
        // it off forgets the stretch (as on the CPU).
        self.fit_conformations();
        Ok(())
    }

    /// Copies the `n` particles' state from `old` buffers into the world's (a new grid):
    /// positions, velocities, ids, densities, the warm start and the tensors.
    fn copy_particles(&self, old: &Buffers, n: u64) {
        if n == 0 {
            return;
        }
        let b = &self.buffers;
        let (vec4s, words) = (n * VEC4, n * WORD);
        let mut arrays = vec![
            (&old.position, &b.position, vec4s),
            (&old.velocity, &b.velocity, vec4s),
            (&old.ids, &b.ids, words),
            (&old.density, &b.density, vec4s),
            (&old.viscous_change, &b.viscous_change, vec4s),
        ];
        if self.tensors {
            arrays.push((&old.conformation, &b.conformation, 2 * vec4s));
        }
        let device = &self.gpu.device;
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("pbf regrid"),
        });
        for (from, to, bytes) in arrays {
            encoder.copy_buffer_to_buffer(from, 0, to, 0, bytes);
        }
        self.gpu.queue.submit([encoder.finish()]);
    }

    /// Whether the viscosity solve runs: some particle's implicit viscosity, the
    /// parameters' or a block's material's, is above 0 (a polymer's always is).
    fn viscous(&self) -> bool {
        let own = rheology::own_entry(&self.params);
        rheology::any_viscous(&own, &self.rheology_table) || self.viscoelastic()
    }

    /// Whether some particle follows the conformation model: the parameters' rheology or a
    /// block's material is viscoelastic.
    fn viscoelastic(&self) -> bool {
        let own = rheology::own_entry(&self.params);
        rheology::any_viscoelastic(&own, &self.rheology_table)
    }

    /// Wall time of the last step from its submission to the end of its statistics' readback,
    /// ms: what a caller waits per step that it does not show (the stage times in
    /// [`Simulation::stats`] are the GPU's own; reading the particles adds their readback).
    pub fn last_step_wall_ms(&self) -> f64 {
        self.wall_ms
    }

    /// The GPU the world steps on.
    pub fn gpu(&self) -> &Arc<Gpu> {
        &self.gpu
    }

    /// Particle densities, kg/m³, at the last step's final positions, in the same order as
    /// the positions (empty before the first step).
    pub fn densities(&self) -> &[f32] {
        let first = |bytes: &[u8], out: &mut Vec<f32>| {
            let rows: &[[f32; 4]] = bytemuck::cast_slice(bytes);
            out.extend(rows.iter().map(|d| d[0]));
        };
        let at = (&self.buffers.density, VEC4);
        let densities = self.array(&self.frame.density, at, first, |a| &mut a.density);
        if densities.len() == self.count {
            densities
        } else {
            &[]
        }
    }
}

impl Simulation for GpuWorld {
    fn backend(&self) -> &'static str {
        "gpu"
    }

    /// Asks `interrupted` before the step only: the step is one submission to the GPU, which
    /// nothing stops half way (a step of a world the GPU runs in realtime takes milliseconds).
    fn step_unless(
        &mut self,
        interrupted: &(dyn Fn() -> bool + Sync),
    ) -> Result<&StepStats, Interrupted> {
        if interrupted() {
            return Err(Interrupted);
        }
        Ok(self.step())
    }

    fn set_params(&mut self, params: SimParams) -> Result<(), SimError> {
        GpuWorld::set_params(self, params)
    }

    fn params(&self) -> &SimParams {
        &self.params
    }

    fn scene(&self) -> &Scene {
        &self.scene
    }

    fn positions(&self) -> &[Vec3A] {
        let at = (&self.buffers.position, VEC4);
        self.array(&self.frame.position, at, xyz, |a| &mut a.position)
    }

    fn velocities(&self) -> &[Vec3A] {
        let at = (&self.buffers.velocity, VEC4);
        self.array(&self.frame.velocity, at, xyz, |a| &mut a.velocity)
    }

    fn ids(&self) -> &[u32] {
        let words = |bytes: &[u8], out: &mut Vec<u32>| {
            out.extend_from_slice(bytemuck::cast_slice(bytes));
        };
        let at = (&self.buffers.ids, WORD);
        self.array(&self.frame.id, at, words, |a| &mut a.id)
    }

    fn conformations(&self) -> &[Conformation] {
        let cell = &self.frame.conformation;
        if !self.tensors && cell.get().is_none() {
            // No particle follows the conformation model: nothing to read.
            return &[];
        }
        let tensors = |bytes: &[u8], out: &mut Vec<Conformation>| {
            let rows: &[[f32; 4]] = bytemuck::cast_slice(bytes);
            out.extend(
                (rows.chunks_exact(2))
                    .map(|r| [r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2]]),
            );
        };
        let at = (&self.buffers.conformation, 2 * VEC4);
        self.array(cell, at, tensors, |a| &mut a.conformation)
    }

    fn stats(&self) -> &StepStats {
        &self.stats
    }

    fn step_count(&self) -> u64 {
        self.step
    }

    fn time(&self) -> f64 {
        self.time
    }
}

/// Particles an emitter let out: positions (m), velocities (m/s), ids.
#[derive(Default)]
struct Discs {
    position: Vec<Vec3A>,
    velocity: Vec<Vec3A>,
    ids: Vec<u32>,
}

/// How many workgroups a pass dispatches.
#[derive(Clone, Copy)]
enum Groups {
    /// This many, with group 0 bound.
    Count(u32),
    /// One, with group 1 (the solve's dispatch arguments, which it writes) bound too.
    Reduction,
    /// The count in the solve's dispatch arguments: the particles' while the viscosity solve
    /// runs, none once it has converged.
    WhileSolving,
}

fn uniforms_of(
    scene: &Scene,
    params: &SimParams,
    grid: &GridShape,
    n: usize,
    rheology_table: &[rheology::Entry],
    pipes: &[Pipe],
) -> (Uniforms, WallGeometry) {
    let walls = Walls::new(
        &scene.container,
        params.particle_spacing,
        params.smoothing_radius,
    )
    .geometry();
    let materials = rheology_table.len() as u32;
    (
        Uniforms::new(params, &scene.container, &walls, grid, n, materials, pipes),
        walls,
    )
}

/// The emitters' pipes as they hold fluid in a sub-step of `params`.
fn pipes_of(emitters: &[EmitterState], params: &SimParams) -> Vec<Pipe> {
    let dt = params.substep_length();
    emitters.iter().filter_map(|e| e.pipe(dt)).collect()
}

/// Appends the xyz of vec4 rows' bytes to `out`.
fn xyz(bytes: &[u8], out: &mut Vec<Vec3A>) {
    let rows: &[[f32; 4]] = bytemuck::cast_slice(bytes);
    out.extend(rows.iter().map(|r| Vec3A::new(r[0], r[1], r[2])));
}

fn to_vec4(values: &[Vec3A]) -> Vec<[f32; 4]> {
    values.iter().map(|v| v.extend(0.0).to_array()).collect()
}

/// Conformations as the shader keeps them: two vec4 each, the diagonal then the rest.
fn conformation_rows(values: &[Conformation]) -> Vec<[f32; 4]> {
    let rows = values
        .iter()
        .flat_map(|&[xx, yy, zz, xy, xz, yz]| [[xx, yy, zz, 0.0], [xy, xz, yz, 0.0]]);
    rows.collect()
}

/// Refuses what the GPU step does not do, naming the field, as the CPU solver refuses a value
/// out of range (the server answers 422 with it): more emitters with a pipe than the uniforms
/// hold. (Every rheology and material steps on both backends.)
pub fn supported(scene: &Scene) -> Result<(), SimError> {
    // The pipes' geometry is in the uniforms.
    let piped: Vec<usize> = (scene.emitters.iter().enumerate())
        .filter(|(_, e)| e.tube_length > 0.0)
        .map(|(k, _)| k)
        .collect();
    if let Some(&k) = piped.get(MAX_PIPES) {
        return Err(SimError::InvalidScene {
            field: format!("emitters[{k}].tube_length"),
            reason: format!(
                "0 past the first {MAX_PIPES} emitters with a pipe on the GPU backend: use the \
                 CPU backend for more"
            ),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use pbf_sim::{Preset, WorldStatus};

    /// The statistics passes' divergence rules, as the CPU world's own test has them: nothing
    /// valid produces a NaN, so one is put in as a fault would, and the step that meets it
    /// must say so (WGSL has no isnan, and a compiler may fold `x != x` away: the passes test
    /// the bits).
    #[test]
    fn a_non_finite_value_on_the_gpu_becomes_a_diverged_state_and_stops_the_world() {
        let wanted = std::env::var("PBF_GPU_ADAPTER").ok();
        let gpu = Gpu::open(wanted.as_deref()).expect(
            "a Vulkan adapter: `bash scripts/test.sh` installs Mesa's lavapipe \
             (Debian's mesa-vulkan-drivers)",
        );
        let (scene, params) = Preset::Report2018.build(None).unwrap();
        let mut world = GpuWorld::new(gpu, scene, params, &Limits::default()).unwrap();
        assert_eq!(world.step().status, WorldStatus::Running);
        let nan = [f32::NAN, 0.0, 0.0, 0.0];
        let queue = &world.gpu.queue;
        queue.write_buffer(
            &world.buffers.velocity,
            7 * VEC4,
            bytemuck::cast_slice(&nan),
        );
        let stats = world.step().clone();
        let WorldStatus::Diverged { reason, step } = stats.status else {
            panic!("expected divergence, got {:?}", stats.status);
        };
        assert!(reason.contains("non-finite"), "{reason}");
        assert_eq!(step, 2);
        assert!(stats.outside > 0);
        let frozen = world.positions().len();
        world.step();
        assert_eq!(world.step_count(), 2, "a diverged world does not step");
        assert_eq!(world.positions().len(), frozen);
    }

    /// Each array is read back on its first use after a step, once: what a viewer showing
    /// positions alone costs is their 16 bytes a particle, and a recording's arrays add
    /// theirs as it asks for them. The arrays read one at a time are the ones a world whose
    /// arrays are all read holds (the GPU steps the same bits), and each is read into the
    /// memory of the one before it.
    #[test]
    fn each_array_is_read_back_once_a_step_when_first_asked_for() {
        let wanted = std::env::var("PBF_GPU_ADAPTER").ok();
        let gpu = Gpu::open(wanted.as_deref()).expect("a Vulkan adapter (lavapipe)");
        let (scene, params) = Preset::ViscoelasticDrop.build(Some(400)).unwrap();
        let limits = Limits::default();
        let new = || GpuWorld::new(Arc::clone(&gpu), scene.clone(), params.clone(), &limits);
        let (mut lazy, mut eager) = (new().unwrap(), new().unwrap());
        let n = lazy.count as u64;
        assert!(lazy.tensors && n > 0);
        // The uploaded arrays are the host's: nothing to read before the first step.
        assert_eq!(lazy.positions().len() as u64, n);
        assert_eq!((lazy.frames_read(), lazy.bytes_read()), (0, 0));
        let memory = lazy.positions().as_ptr();
        for step in 1..=3u64 {
            lazy.step();
            eager.step();
            assert_eq!(lazy.bytes_read(), (step - 1) * (16 + 16 + 4 + 32) * n);
            let positions = lazy.positions().to_vec();
            assert_eq!(lazy.positions(), &positions[..], "read once");
            assert_eq!(
                lazy.positions().as_ptr(),
                memory,
                "into the last array's memory"
            );
            assert_eq!(lazy.bytes_read() - (step - 1) * 68 * n, 16 * n);
            assert_eq!(lazy.frames_read(), step);
            let (ids, tensors) = (lazy.ids().to_vec(), lazy.conformations().to_vec());
            let velocities = lazy.velocities().to_vec();
            assert_eq!(lazy.bytes_read(), step * 68 * n, "each array once");
            assert_eq!(lazy.frames_read(), step, "one frame a step");
            // The other world reads its arrays in another order, densities too.
            assert_eq!(eager.densities().len() as u64, n);
            assert_eq!(eager.conformations(), &tensors[..]);
            assert_eq!(eager.velocities(), &velocities[..]);
            assert_eq!(eager.ids(), &ids[..]);
            assert_eq!(eager.positions(), &positions[..]);
        }
        // A step whose particles nobody asks for reads none.
        lazy.step();
        lazy.step();
        assert_eq!((lazy.frames_read(), lazy.bytes_read()), (3, 3 * 68 * n));
    }
}
