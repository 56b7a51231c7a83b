//! The world: particles, the scene that holds them and the parameters that move them, stepped
//! by Algorithm 1 of the report.

use std::time::Instant;

use glam::{Vec3A, Vec4};
use rayon::prelude::*;

use super::checkpoint::{Checkpoint, Interrupted};
use super::conformation::{self, Conformation, ParticleRheology, IDENTITY};
use super::constraint;
use super::context::Context;
use super::emitter::EmitterState;
use super::error::SimError;
use super::grid::Grid;
use super::imposed::ImposedFlow;
use super::materials::Material;
use super::neighbours::{NeighbourLists, CHUNK};
use super::params::SimParams;
use super::pipe::Held;
use super::post;
use super::scene::Scene;
use super::simd::Simd;
use super::stats::{StageTimes, StepStats, WorldStatus};
use super::viscosity::{SolveReport, Viscosity, ViscositySolver};
use super::walls::Walls;

/// Limits on what a world may hold, set by whoever embeds the solver.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Most particles one world may hold (blocks plus emitters' caps). Default 500,000.
    pub max_particles: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_particles: 500_000,
        }
    }
}

/// A simulation: particles in a container, stepped by Position Based Fluids.
///
/// Particle arrays are kept sorted by grid cell (they are reordered every sub-step), so the
/// index of a particle changes; [`World::ids`] gives each slot's stable particle id.
pub struct World {
    params: SimParams,
    scene: Scene,
    walls: Walls,
    emitters: Vec<EmitterState>,
    /// Positions at the start of the sub-step (after it: the new positions), m.
    position: Vec<Vec3A>,
    /// Velocities, m/s.
    velocity: Vec<Vec3A>,
    /// Stable particle ids, in the same order as the arrays.
    id: Vec<u32>,
    /// What the last viscosity solve added to each velocity, m/s: its warm start. Empty while
    /// no particle is viscous.
    viscous_change: Vec<Vec3A>,
    /// Per particle, where its rheology comes from: 0 the parameters, k + 1 the material of
    /// the scene's block k. Empty when no block names a material (all from the parameters).
    material: Vec<u16>,
    /// Per scene block, the rheology of its material (`None`: the parameters').
    block_rheology: Vec<Option<ParticleRheology>>,
    /// Each particle's conformation tensor (`conformation`). Empty while no particle is
    /// viscoelastic.
    conformation: Vec<Conformation>,
    /// A flow every particle follows whatever the forces (`World::impose`).
    imposed: Option<ImposedFlow>,
    viscosity: ViscositySolver,
    /// The viscosity solves of the current step: iterations summed, largest residual.
    viscosity_report: SolveReport,
    /// The vector instructions of the pair loops.
    simd: Simd,
    next_id: u32,
    scratch: Scratch,
    grid: Grid,
    neighbours: NeighbourLists,
    step: u64,
    time: f64,
    stats: StepStats,
    /// The state before the step in progress, for [`World::step_unless`].
    checkpoint: Checkpoint,
}

/// Buffers reused by every sub-step.
#[derive(Default)]
struct Scratch {
    predicted: Vec<Vec3A>,
    corrected: Vec<Vec3A>,
    /// The predicted positions with each particle's lambda as the fourth component.
    lambda: Vec<Vec4>,
    /// Each particle's density and vorticity after the sub-step (only the density is read
    /// after the post passes; the vorticity is 0 without confinement).
    density_vorticity: Vec<(f32, Vec3A)>,
    velocity: Vec<Vec3A>,
    permuted_ids: Vec<u32>,
    permuted_materials: Vec<u16>,
    /// The conformation model's buffers: stresses (Pa), their forces (m/s), the next
    /// conformations, and the per-particle kinematic viscosities of the implicit solve between
    /// particles and against the walls (m²/s).
    stress: Vec<Conformation>,
    stress_forces: Vec<Vec3A>,
    next_conformation: Vec<Conformation>,
    pair_viscosity: Vec<f32>,
    wall_viscosity: Vec<f32>,
    /// Each particle's rheology this sub-step, by its `material` index.
    rheologies: Vec<ParticleRheology>,
    /// The particles inside a nozzle's pipe this sub-step.
    held: Held,
    /// Per-chunk partial sums of the statistics.
    partials: Vec<Partial>,
}

impl Scratch {
    /// One Jacobi iteration of the density constraint on `predicted`: the lambda pass, the
    /// correction pass into `corrected`, and the swap.
    fn project(&mut self, ctx: &Context, ids: &[u32], lists: &NeighbourLists) {
        constraint::lambdas(ctx, &self.predicted, lists, &mut self.lambda);
        constraint::corrected_positions(ctx, &self.lambda, ids, lists, &mut self.corrected);
        std::mem::swap(&mut self.predicted, &mut self.corrected);
    }
}

impl World {
    /// Builds the world: validates the parameters and the scene, checks the particle count
    /// against `limits`, and fills the blocks.
    pub fn new(scene: Scene, params: SimParams, limits: &Limits) -> Result<Self, SimError> {
        params.validate()?;
        scene.validate(&params)?;
        let spacing = params.particle_spacing;
        // Count before filling: a huge block must be refused, not allocated.
        check_count(scene.max_particle_count(spacing), limits)?;
        let mut position = Vec::new();
        let mut velocity = Vec::new();
        let mut material = Vec::new();
        for (k, block) in scene.blocks.iter().enumerate() {
            let filled = block.positions(spacing);
            velocity.extend(std::iter::repeat_n(
                Vec3A::from(block.velocity),
                filled.len(),
            ));
            let source = if block.material.is_some() { k + 1 } else { 0 };
            material.extend(std::iter::repeat_n(source as u16, filled.len()));
            position.extend(filled);
        }
        let named = scene.blocks.iter().any(|b| b.material.is_some());
        let mut world = Self::with_particles(scene, params, position, velocity, limits)?;
        if named {
            world.material = material;
        }
        Ok(world)
    }

    /// Builds a world whose particles are given (positions in m, velocities in m/s, one each)
    /// instead of filled from the scene's blocks; the scene's container and emitters apply.
    /// For restoring a state, and for tests (a block packed tighter than rest spacing).
    pub fn with_particles(
        scene: Scene,
        params: SimParams,
        position: Vec<Vec3A>,
        velocity: Vec<Vec3A>,
        limits: &Limits,
    ) -> Result<Self, SimError> {
        params.validate()?;
        scene.validate(&params)?;
        if position.len() != velocity.len() {
            return Err(SimError::InvalidScene {
                field: "velocities".into(),
                reason: format!(
                    "{} velocities for {} positions: give one per particle",
                    velocity.len(),
                    position.len()
                ),
            });
        }
        if let Some(i) = position
            .iter()
            .zip(&velocity)
            .position(|(p, v)| !p.is_finite() || !v.is_finite())
        {
            return Err(SimError::InvalidScene {
                field: format!("particles[{i}]"),
                reason: "positions and velocities must be finite numbers".into(),
            });
        }
        let spacing = params.particle_spacing;
        let poured = scene.emitters.iter().map(|e| e.max_particles);
        let count = poured.fold(position.len(), usize::saturating_add);
        check_count(count, limits)?;
        let id: Vec<u32> = (0..position.len() as u32).collect();
        let next_id = id.len() as u32;
        let walls = Walls::new(&scene.container, spacing, params.smoothing_radius);
        let emitters = scene
            .emitters
            .iter()
            .map(|e| EmitterState::new(e, spacing))
            .collect();
        if scene.blocks.len() >= usize::from(u16::MAX) {
            return Err(SimError::InvalidScene {
                field: "blocks".into(),
                reason: format!("at most {} blocks", u16::MAX - 1),
            });
        }
        let block_rheology = scene
            .blocks
            .iter()
            .map(|b| {
                let material = b.material.as_deref().map(Material::from_name).transpose();
                // Validated with the scene above.
                material.ok().flatten().map(ParticleRheology::of_material)
            })
            .collect();
        let mut world = Self {
            params,
            scene,
            walls,
            emitters,
            position,
            velocity,
            id,
            next_id,
            viscous_change: Vec::new(),
            material: Vec::new(),
            block_rheology,
            conformation: Vec::new(),
            imposed: None,
            viscosity: ViscositySolver::default(),
            viscosity_report: SolveReport::default(),
            simd: Simd::default_path(),
            scratch: Scratch::default(),
            grid: Grid::default(),
            neighbours: NeighbourLists::default(),
            step: 0,
            time: 0.0,
            stats: StepStats::default(),
            checkpoint: Checkpoint::default(),
        };
        world.reserve(count);
        world.fit_conformations();
        world.measure(StageTimes::default());
        Ok(world)
    }

    /// Gives every particle a conformation tensor (new ones at I) when some particle follows
    /// the conformation model, and none when no particle does; whether one does. Each
    /// sub-step calls it (emitted particles start unstretched; switching the model off forgets
    /// the stretch), and so do the world's creation and a change of parameters, so that
    /// [`World::conformations`] matches [`World::positions`] between steps too.
    fn fit_conformations(&mut self) -> bool {
        let viscoelastic = ParticleRheology::of_params(&self.params).is_viscoelastic()
            || self
                .block_rheology
                .iter()
                .flatten()
                .any(ParticleRheology::is_viscoelastic);
        let n = if viscoelastic { self.position.len() } else { 0 };
        self.conformation.resize(n, IDENTITY);
        viscoelastic
    }

    fn reserve(&mut self, count: usize) {
        let s = &mut self.scratch;
        for v in [
            &mut self.position,
            &mut self.velocity,
            &mut s.predicted,
            &mut s.corrected,
            &mut s.velocity,
        ] {
            v.reserve(count.saturating_sub(v.len()));
        }
        self.id.reserve(count.saturating_sub(self.id.len()));
        s.permuted_ids.reserve(count);
        s.lambda.reserve(count);
        s.density_vorticity.reserve(count);
    }

    /// Advances the world by one step (`params.substeps` sub-steps of Algorithm 1) and returns
    /// its statistics. A diverged world does not move; its statistics say why.
    pub fn step(&mut self) -> &StepStats {
        // Nothing can interrupt it, so nothing is saved.
        let _ = self.advance(&|| false);
        &self.stats
    }

    /// As [`World::step`], unless `interrupted` answers true first. It is asked before every
    /// sub-step, constraint iteration and viscosity iteration, so it is answered within one
    /// iteration (milliseconds for a scene of some thousands of particles). When it says yes
    /// the step is undone: the world is put back as it was before the step and
    /// [`Interrupted`] is returned; stepped again, it gives exactly what the uninterrupted step
    /// would have. The saving costs a copy of the particle arrays per step (`checkpoint`).
    pub fn step_unless(
        &mut self,
        interrupted: &(dyn Fn() -> bool + Sync),
    ) -> Result<&StepStats, Interrupted> {
        self.save_checkpoint();
        match self.advance(interrupted) {
            Ok(()) => Ok(&self.stats),
            Err(e) => {
                self.restore_checkpoint();
                Err(e)
            }
        }
    }

    fn advance(&mut self, interrupted: &(dyn Fn() -> bool + Sync)) -> Result<(), Interrupted> {
        if matches!(self.stats.status, WorldStatus::Diverged { .. }) {
            return Ok(());
        }
        let mut times = StageTimes::default();
        self.viscosity_report = SolveReport::default();
        let dt = self.params.substep_length();
        for _ in 0..self.params.substeps {
            if interrupted() {
                return Err(Interrupted);
            }
            self.substep(&mut times, interrupted)?;
            self.time += f64::from(dt);
        }
        self.step += 1;
        let started = Instant::now();
        self.measure(times);
        self.stats.stage_ms.velocity_and_post += elapsed_ms(started);
        Ok(())
    }

    fn save_checkpoint(&mut self) {
        let c = &mut self.checkpoint;
        // `clone_from` copies into the buffers already there: no allocation once warm.
        c.position.clone_from(&self.position);
        c.velocity.clone_from(&self.velocity);
        c.id.clone_from(&self.id);
        c.viscous_change.clone_from(&self.viscous_change);
        c.material.clone_from(&self.material);
        c.conformation.clone_from(&self.conformation);
        c.emitters.clear();
        c.emitters
            .extend(self.emitters.iter().map(EmitterState::progress));
        c.next_id = self.next_id;
        c.step = self.step;
        c.time = self.time;
    }

    fn restore_checkpoint(&mut self) {
        let c = &self.checkpoint;
        self.position.clone_from(&c.position);
        self.velocity.clone_from(&c.velocity);
        self.id.clone_from(&c.id);
        self.viscous_change.clone_from(&c.viscous_change);
        self.material.clone_from(&c.material);
        self.conformation.clone_from(&c.conformation);
        for (emitter, &progress) in self.emitters.iter_mut().zip(&c.emitters) {
            emitter.restore(progress);
        }
        self.next_id = c.next_id;
        self.step = c.step;
        self.time = c.time;
        // The densities are of a sub-step that is undone: none until the next step.
        self.scratch.density_vorticity.clear();
    }

    fn substep(
        &mut self,
        times: &mut StageTimes,
        interrupted: &(dyn Fn() -> bool + Sync),
    ) -> Result<(), Interrupted> {
        let started = Instant::now();
        let dt = self.params.substep_length();
        for emitter in &mut self.emitters {
            emitter.emit(
                self.time as f32,
                dt,
                &mut self.position,
                &mut self.velocity,
                &mut self.id,
                &mut self.next_id,
            );
        }
        let n = self.position.len();
        // New particles take the parameters' rheology and start unstretched.
        if !self.material.is_empty() {
            self.material.resize(n, 0);
        }
        let viscoelastic = self.fit_conformations();
        let s = &mut self.scratch;
        s.rheologies.clear();
        s.rheologies.push(ParticleRheology::of_params(&self.params));
        let from_params = s.rheologies[0];
        s.rheologies
            .extend(self.block_rheology.iter().map(|r| r.unwrap_or(from_params)));
        let viscous = viscoelastic || s.rheologies.iter().any(|r| r.viscosity > 0.0);
        // New particles start without a warm start; switching viscosity off forgets it.
        self.viscous_change
            .resize(if viscous { n } else { 0 }, Vec3A::ZERO);
        let mut ctx = Context::new(&self.params, &self.walls, self.simd, interrupted);
        if self.material.is_empty() {
            // One rheology: the solve's viscosity is the polymer's within the sub-step plus
            // the solvent's (exactly `viscosity` without the conformation model).
            ctx.kinematic_viscosity = from_params.implicit_viscosity(dt) / self.params.rest_density;
        }
        let gravity = Vec3A::from(self.params.gravity) * dt;
        let s = &mut self.scratch;
        s.predicted.resize(n, Vec3A::ZERO);
        // External forces and prediction, then the first boundary pass.
        s.predicted
            .par_iter_mut()
            .zip(self.velocity.par_iter_mut())
            .zip(self.position.par_iter().zip(self.id.par_iter()))
            .with_min_len(1024)
            .for_each(|((x_star, v), (&x, &id))| {
                *v += gravity;
                *x_star = ctx.walls.clamp(x + *v * dt, id);
            });
        times.prediction += elapsed_ms(started);

        let started = Instant::now();
        let h = self.params.smoothing_radius;
        self.grid.build(&s.predicted, h);
        let order = self.grid.order();
        permute(&mut self.position, &mut s.corrected, order);
        permute(&mut s.predicted, &mut s.corrected, order);
        permute(&mut self.velocity, &mut s.corrected, order);
        if viscous {
            permute(&mut self.viscous_change, &mut s.corrected, order);
        }
        if viscoelastic {
            permute(&mut self.conformation, &mut s.next_conformation, order);
        }
        if !self.material.is_empty() {
            permute(&mut self.material, &mut s.permuted_materials, order);
        }
        s.permuted_ids.resize(n, 0);
        s.permuted_ids
            .par_iter_mut()
            .zip(order.par_iter())
            .with_min_len(4096)
            .for_each(|(slot, &i)| *slot = self.id[i as usize]);
        std::mem::swap(&mut self.id, &mut s.permuted_ids);
        // Fluid inside a pipe moves at the nozzle's velocity, whatever gravity did to it.
        s.held.mark(&self.emitters, &self.position, dt);
        if let Some(flow) = &self.imposed {
            s.held.impose(&self.position, flow);
        }
        s.held.hold_velocities(&mut self.velocity);
        s.held.hold_positions(&self.position, &mut s.predicted, dt);
        self.neighbours
            .build(&self.grid, &s.predicted, h, self.simd);
        times.neighbour_search += elapsed_ms(started);

        let started = Instant::now();
        s.lambda.resize(n, Vec4::ZERO);
        s.corrected.resize(n, Vec3A::ZERO);
        for _ in 0..self.params.iterations {
            if interrupted() {
                return Err(Interrupted);
            }
            s.project(&ctx, &self.id, &self.neighbours);
        }
        s.held.hold_positions(&self.position, &mut s.predicted, dt);
        times.constraint_solve += elapsed_ms(started);

        let started = Instant::now();
        post::update_velocities(&ctx, &self.position, &s.predicted, &mut self.velocity);
        s.held.hold_velocities(&mut self.velocity);
        times.velocity_and_post += elapsed_ms(started);

        // Viscosity after the velocity update and before vorticity and XSPH: the velocities
        // the solve smooths are the constraint's, and vorticity is measured on viscous flow.
        if viscous {
            let started = Instant::now();
            // Taken out of the scratch for the step, so that the scratch's passes can borrow it.
            let rheologies = std::mem::take(&mut s.rheologies);
            let material = &self.material;
            let rheology_of = |i: usize| rheologies[material.get(i).map_or(0, |&m| usize::from(m))];
            if viscoelastic {
                // The stored elastic stress pushes first; the solve then adds the stress the
                // sub-step's own motion builds, as a viscosity (`conformation`).
                let limit = conformation::stored_modulus_limit(
                    self.params.rest_density,
                    self.params.smoothing_radius,
                    dt,
                );
                conformation::stresses(&self.conformation, &rheology_of, dt, limit, &mut s.stress);
                conformation::apply_stress(
                    &ctx,
                    &s.predicted,
                    &self.neighbours,
                    &s.stress,
                    &mut s.stress_forces,
                    &mut self.velocity,
                );
                s.held.hold_velocities(&mut self.velocity);
            }
            let viscosity = if material.is_empty() {
                Viscosity::Uniform {
                    wall: from_params.wall_viscosity(dt) / self.params.rest_density,
                }
            } else {
                let rest_density = self.params.rest_density;
                s.pair_viscosity.resize(n, 0.0);
                s.wall_viscosity.resize(n, 0.0);
                s.pair_viscosity
                    .par_iter_mut()
                    .zip(s.wall_viscosity.par_iter_mut())
                    .enumerate()
                    .with_min_len(4096)
                    .for_each(|(i, (pair, wall))| {
                        let rheology = rheology_of(i);
                        *pair = rheology.implicit_viscosity(dt) / rest_density;
                        *wall = rheology.wall_viscosity(dt) / rest_density;
                    });
                Viscosity::PerParticle {
                    pair: &s.pair_viscosity,
                    wall: &s.wall_viscosity,
                }
            };
            let report = self.viscosity.solve(
                &ctx,
                &s.predicted,
                &self.neighbours,
                &mut self.velocity,
                &mut self.viscous_change,
                s.held.mask(),
                viscosity,
            )?;
            self.viscosity_report.iterations += report.iterations;
            self.viscosity_report.residual = self.viscosity_report.residual.max(report.residual);
            // The particles move with the viscous velocity, not as the constraint left them.
            // The constraint's displacement is the pressure's push over the whole sub-step;
            // kept, it would let a viscous fluid flow freely for a sub-step every sub-step
            // (about g dt per sub-step of spurious speed where the surface slopes, which doubles
            // the spreading exponent of a viscous puddle). Advected with the solved velocity,
            // the split step's fixed point is the Stokes balance (ARCHITECTURE.md).
            s.predicted
                .par_iter_mut()
                .zip(self.position.par_iter().zip(self.velocity.par_iter()))
                .zip(self.id.par_iter())
                .with_min_len(1024)
                .for_each(|((x_star, (&x, &v)), &id)| *x_star = ctx.walls.clamp(x + v * dt, id));
            // Advecting with the smoothed velocity undoes part of the constraint's work (a
            // 6,000-particle honey pour held 3.6 % mean compression at 4 sub-steps). One more
            // constraint pass puts the density back; it moves positions only, so no pressure
            // push enters the velocity (0.6 %; the Huppert exponent error fell from 7 to 2 %).
            s.project(&ctx, &self.id, &self.neighbours);
            s.held.hold_positions(&self.position, &mut s.predicted, dt);
            if viscoelastic {
                // The stretch by the sub-step's whole motion, the extra pass's included: a
                // deformation the stress did not see would be flow without resistance (a gel
                // crept under its own weight at a hundredth of its relaxation time).
                let (from, to) = (&self.position, &s.predicted);
                s.velocity.resize(n, Vec3A::ZERO);
                s.velocity
                    .par_iter_mut()
                    .zip(from.par_iter().zip(to.par_iter()))
                    .with_min_len(4096)
                    .for_each(|(v, (&a, &b))| *v = (b - a) / dt);
                let kernel = conformation::Advance {
                    ctx: &ctx,
                    positions: &s.predicted,
                    velocity: &s.velocity,
                    conformation: &self.conformation,
                    rheology: &rheology_of,
                    lattice_moment: conformation::lattice_moment(
                        self.params.particle_spacing,
                        self.params.smoothing_radius,
                    ),
                };
                conformation::advance(&ctx, &self.neighbours, &kernel, &mut s.next_conformation);
                std::mem::swap(&mut self.conformation, &mut s.next_conformation);
            }
            s.rheologies = rheologies;
            times.viscosity += elapsed_ms(started);
        }

        let started = Instant::now();
        s.density_vorticity.resize(n, (0.0, Vec3A::ZERO));
        s.velocity.resize(n, Vec3A::ZERO);
        post::density_and_new_velocities(
            &ctx,
            &s.predicted,
            &self.velocity,
            &self.neighbours,
            &mut s.density_vorticity,
            &mut s.velocity,
        );
        s.held.hold_velocities(&mut s.velocity);
        std::mem::swap(&mut self.velocity, &mut s.velocity);
        std::mem::swap(&mut self.position, &mut s.predicted);
        times.velocity_and_post += elapsed_ms(started);
        Ok(())
    }

    /// Sets the statistics of the current state, with the given stage times. Reductions run
    /// over fixed chunks and combine in order, so they too are independent of the thread count.
    fn measure(&mut self, stage_ms: StageTimes) {
        let n = self.position.len();
        let rest_density = self.params.rest_density;
        let densities = &self.scratch.density_vorticity;
        let have_density = densities.len() == n;
        let container = &self.scene.container;
        let conformations = &self.conformation;
        let partials = &mut self.scratch.partials;
        partials.resize_with(n.div_ceil(CHUNK), Partial::default);
        partials
            .par_iter_mut()
            .zip(self.position.par_chunks(CHUNK))
            .zip(self.velocity.par_chunks(CHUNK))
            .enumerate()
            .for_each(|(c, ((part, xs), vs))| {
                *part = Partial::default();
                for (k, (&x, &v)) in xs.iter().zip(vs).enumerate() {
                    if let Some(c) = conformations.get(c * CHUNK + k) {
                        part.stretch += f64::from(conformation::stretch(c));
                    }
                    let speed2 = f64::from(v.length_squared());
                    part.kinetic += speed2;
                    part.max_speed2 = part.max_speed2.max(speed2);
                    if !x.is_finite() || !v.is_finite() {
                        part.non_finite += 1;
                    }
                    if !container.contains(x) {
                        part.outside += 1;
                    }
                    if have_density {
                        let error = f64::from(densities[c * CHUNK + k].0 / rest_density - 1.0);
                        part.signed += error;
                        part.compression += error.max(0.0);
                        part.max_compression = part.max_compression.max(error);
                    }
                }
            });
        let mut total = Partial::default();
        for p in self.scratch.partials.iter() {
            total.kinetic += p.kinetic;
            total.max_speed2 = total.max_speed2.max(p.max_speed2);
            total.non_finite += p.non_finite;
            total.outside += p.outside;
            total.signed += p.signed;
            total.compression += p.compression;
            total.max_compression = total.max_compression.max(p.max_compression);
            total.stretch += p.stretch;
        }
        let count = n.max(1) as f64;
        let status = if total.non_finite > 0 {
            WorldStatus::Diverged {
                reason: format!(
                    "{} particles have a non-finite position or velocity (the time step may be too long for this speed)",
                    total.non_finite
                ),
                step: self.step,
            }
        } else if total.outside > 0 {
            WorldStatus::Diverged {
                reason: format!("{} particles escaped the container", total.outside),
                step: self.step,
            }
        } else {
            WorldStatus::Running
        };
        self.stats = StepStats {
            step: self.step,
            time: self.time,
            particles: n,
            mean_compression: total.compression / count,
            max_compression: total.max_compression.max(0.0),
            mean_density_error: total.signed / count,
            kinetic_energy: 0.5 * f64::from(self.params.particle_mass()) * total.kinetic,
            max_speed: total.max_speed2.sqrt(),
            outside: total.outside.max(total.non_finite),
            mean_neighbours: self.neighbours.total() as f64 / count,
            viscosity_iterations: self.viscosity_report.iterations,
            viscosity_residual: self.viscosity_report.residual,
            mean_stretch: total.stretch / count,
            stage_ms,
            status,
        };
    }

    /// Replaces the parameters, validated. Parameters that fix the particles themselves
    /// (`particle_spacing`, hence the mass) cannot change on a built world: the error says so.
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
        self.walls = Walls::new(
            &self.scene.container,
            params.particle_spacing,
            params.smoothing_radius,
        );
        self.params = params;
        self.fit_conformations();
        Ok(())
    }

    /// The vector instructions the pair loops run on.
    pub fn simd(&self) -> Simd {
        self.simd
    }

    /// Runs the pair loops on `simd` from the next step on ([`Simd::default_path`] unless set).
    /// The paths agree to round-off, not bit for bit (`lanes`); each is deterministic.
    pub fn set_simd(&mut self, simd: Simd) {
        self.simd = simd;
    }

    /// The parameters in force.
    pub fn params(&self) -> &SimParams {
        &self.params
    }

    /// The scene the world was built from.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Particle positions, m, in the world's current (cell-sorted) order.
    pub fn positions(&self) -> &[Vec3A] {
        &self.position
    }

    /// Particle velocities, m/s, in the same order as [`World::positions`].
    pub fn velocities(&self) -> &[Vec3A] {
        &self.velocity
    }

    /// Makes every particle follow `flow` from the next step on, whatever the forces (the
    /// solver still computes them, and the conformation model reads the motion), or frees
    /// them (`None`). For rheometry: a block sheared at a known rate, then held still.
    pub fn impose(&mut self, flow: Option<ImposedFlow>) {
        self.imposed = flow;
    }

    /// Particle densities, kg/m³, from the last step's final positions, in the same order as
    /// [`World::positions`] (empty before the first step, right after an emission and after
    /// an interrupted step).
    pub fn densities(&self) -> impl ExactSizeIterator<Item = f32> + '_ {
        let d = &self.scratch.density_vorticity;
        let live = if d.len() == self.position.len() {
            &d[..]
        } else {
            &d[..0]
        };
        live.iter().map(|(density, _)| *density)
    }

    /// Each particle's conformation tensor (xx, yy, zz, xy, xz, yz; dimensionless, the
    /// identity at rest), one per particle in the same order as [`World::positions`], from
    /// the world's creation on. Empty while no particle follows the conformation model
    /// (`rheology` newtonian and no viscoelastic block).
    pub fn conformations(&self) -> &[Conformation] {
        &self.conformation
    }

    /// Stable particle ids, in the same order as [`World::positions`].
    pub fn ids(&self) -> &[u32] {
        &self.id
    }

    /// The emitters' running states (when each next disc is due, what each may still create),
    /// in the scene's order.
    pub fn emitters(&self) -> &[EmitterState] {
        &self.emitters
    }

    /// Where each particle's rheology comes from, in the same order as [`World::positions`]:
    /// 0 the parameters, k + 1 the material of the scene's block k. Empty when no block names
    /// a material (every particle follows the parameters).
    pub fn rheology_sources(&self) -> &[u16] {
        &self.material
    }

    /// Gives the particles their rheology's sources ([`World::rheology_sources`]), for a state
    /// given with [`World::with_particles`], which takes every particle's from the parameters.
    /// One per particle, each at most the scene's block count, or none: every particle's from
    /// the parameters. Where no block names a material they are ignored.
    pub fn set_rheology_sources(&mut self, sources: Vec<u16>) -> Result<(), SimError> {
        let blocks = self.scene.blocks.len();
        let invalid = |reason: String| SimError::InvalidScene {
            field: "rheology_sources".into(),
            reason,
        };
        if !sources.is_empty() && sources.len() != self.position.len() {
            return Err(invalid(format!(
                "{} sources for {} particles: give one per particle",
                sources.len(),
                self.position.len()
            )));
        }
        if let Some(i) = sources.iter().position(|&k| usize::from(k) > blocks) {
            return Err(invalid(format!(
                "particle {i} names source {}, past the scene's {blocks} blocks",
                sources[i]
            )));
        }
        if self.scene.blocks.iter().any(|b| b.material.is_some()) {
            self.material = sources;
        }
        Ok(())
    }

    /// Statistics of the last step (before the first step: of the initial state).
    pub fn stats(&self) -> &StepStats {
        &self.stats
    }

    /// Running, or diverged with a reason.
    pub fn status(&self) -> &WorldStatus {
        &self.stats.status
    }

    /// Steps taken.
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Particles in the world now.
    pub fn particle_count(&self) -> usize {
        self.position.len()
    }
}

#[derive(Default, Clone)]
struct Partial {
    kinetic: f64,
    max_speed2: f64,
    non_finite: usize,
    outside: usize,
    signed: f64,
    compression: f64,
    max_compression: f64,
    stretch: f64,
}

fn check_count(count: usize, limits: &Limits) -> Result<(), SimError> {
    if count > limits.max_particles {
        return Err(SimError::TooManyParticles {
            count,
            cap: limits.max_particles,
        });
    }
    Ok(())
}

/// `values = values[order]`, through `scratch`.
fn permute<T: Copy + Default + Send + Sync>(
    values: &mut Vec<T>,
    scratch: &mut Vec<T>,
    order: &[u32],
) {
    scratch.resize(values.len(), T::default());
    scratch
        .par_iter_mut()
        .zip(order.par_iter())
        .with_min_len(4096)
        .for_each(|(slot, &i)| *slot = values[i as usize]);
    std::mem::swap(values, scratch);
}

fn elapsed_ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Preset;

    /// Positions and velocities as bits, ids, step, time as bits.
    type Bits = (Vec<[u32; 3]>, Vec<[u32; 3]>, Vec<u32>, u64, u64);

    /// The state a step changes, bit for bit.
    fn state(world: &World) -> Bits {
        let bits = |v: &[Vec3A]| v.iter().map(|x| x.to_array().map(f32::to_bits)).collect();
        (
            bits(world.positions()),
            bits(world.velocities()),
            world.ids().to_vec(),
            world.step_count(),
            world.time().to_bits(),
        )
    }

    #[test]
    fn rheology_sources_given_to_a_world_of_given_particles_make_it_the_built_one() {
        let (scene, params) = Preset::ViscoelasticDrop.build(Some(300)).unwrap();
        let limits = Limits::default();
        let mut built = World::new(scene.clone(), params.clone(), &limits).unwrap();
        let sources = built.rheology_sources().to_vec();
        assert_eq!(&sources[..3], &[0, 0, 0]);
        assert_eq!(*sources.last().unwrap(), 3, "the third block's material");
        let (positions, velocities) = (built.positions().to_vec(), built.velocities().to_vec());
        let given = |sources: Vec<u16>| {
            let (p, v) = (positions.clone(), velocities.clone());
            let mut world =
                World::with_particles(scene.clone(), params.clone(), p, v, &limits).unwrap();
            world.set_rheology_sources(sources).map(|()| world)
        };
        let mut world = given(sources.clone()).unwrap();
        for _ in 0..3 {
            world.step();
            built.step();
            assert_eq!(state(&world), state(&built));
        }
        // One per particle, each naming a block or the parameters.
        let short = given(sources[1..].to_vec()).err().unwrap();
        assert_eq!(short.field(), "rheology_sources", "{short}");
        let mut past = sources.clone();
        past[0] = 4;
        let past = given(past).err().unwrap();
        assert!(
            past.to_string().contains("past the scene's 3 blocks"),
            "{past}"
        );
        assert!(given(Vec::new()).unwrap().rheology_sources().is_empty());
    }

    #[test]
    fn an_interrupted_step_is_undone_and_its_redo_matches_the_uninterrupted_step() {
        // The coil: an emitter that adds discs inside the step, a pipe, and a viscosity solve
        // of about a hundred iterations; the interruption falls at the first sub-step's
        // start, in the constraint iterations, in a viscosity solve and in the last sub-step.
        let (scene, params) = Preset::HoneyCoil.build(None).unwrap();
        let mut reference = World::new(scene.clone(), params.clone(), &Limits::default()).unwrap();
        let mut world = World::new(scene, params, &Limits::default()).unwrap();
        for _ in 0..20 {
            reference.step();
            world.step();
        }
        let mut asked_in_step = 0;
        for after in [0, 3, 40, 150, 10_000] {
            let before = state(&world);
            let asked = std::sync::atomic::AtomicUsize::new(0);
            let outcome = world
                .step_unless(&|| asked.fetch_add(1, std::sync::atomic::Ordering::Relaxed) >= after)
                .map(|_| ());
            let asked = asked.into_inner();
            if outcome.is_ok() {
                asked_in_step = asked;
                break;
            }
            assert_eq!(state(&world), before, "interrupted after {after} questions");
        }
        assert!(
            asked_in_step > 150,
            "the step asked only {asked_in_step} times"
        );
        reference.step();
        assert_eq!(state(&world), state(&reference));
        // And it goes on the same.
        world.step();
        reference.step();
        assert_eq!(state(&world), state(&reference));
    }

    #[test]
    fn a_non_finite_value_becomes_a_diverged_state_and_stops_the_world() {
        let (scene, params) = Preset::Report2018.build(None).unwrap();
        let mut world = World::new(scene, params, &Limits::default()).unwrap();
        world.step();
        // Nothing valid produces a NaN; put one in as a fault would.
        world.velocity[7] = Vec3A::new(f32::NAN, 0.0, 0.0);
        let stats = world.step().clone();
        let WorldStatus::Diverged { reason, step } = stats.status else {
            panic!("expected divergence, got {:?}", stats.status);
        };
        assert!(reason.contains("non-finite"), "{reason}");
        assert_eq!(step, 2);
        assert!(stats.outside > 0);
        let frozen = world.positions().to_vec();
        world.step();
        assert_eq!(world.step_count(), 2, "a diverged world does not step");
        assert_eq!(world.positions().len(), frozen.len());
    }
}
