//! Constants of one sub-step, derived once from the parameters and shared by every pass.

use super::kernels::Kernels;
use super::params::SimParams;
use super::simd::Simd;
use super::walls::Walls;

/// Everything a per-particle pass needs besides the particle arrays.
pub(crate) struct Context<'a> {
    /// Kernel constants for h.
    pub kernels: Kernels,
    /// The container's walls.
    pub walls: &'a Walls,
    /// Rest density, kg/m³.
    pub rest_density: f32,
    /// Particle mass, kg.
    pub mass: f32,
    /// mass / rest_density: a particle's volume at rest, m³.
    pub volume: f32,
    /// poly6 at r = 0 times the mass: a particle's own density contribution, kg/m³.
    pub self_density: f32,
    /// Relaxation epsilon of eq. 8, 1/m².
    pub relaxation: f32,
    /// Over-relaxation omega: the factor on every lambda.
    pub over_relaxation: f32,
    /// s_corr strength k, m².
    pub s_corr_k: f32,
    /// s_corr exponent n.
    pub s_corr_n: i32,
    /// 1 / W(delta q), m³.
    pub inverse_w_delta_q: f32,
    /// Largest position correction per iteration, m.
    pub max_correction: f32,
    /// Vorticity confinement strength, m/s.
    pub vorticity: f32,
    /// XSPH fraction.
    pub xsph: f32,
    /// Kinematic viscosity nu = viscosity / rest_density, m²/s (0: no viscosity solve).
    pub kinematic_viscosity: f32,
    /// Relative residual at which the viscosity solve stops.
    pub viscosity_tolerance: f32,
    /// Most conjugate-gradient iterations per viscosity solve.
    pub viscosity_max_iterations: u32,
    /// Sub-step length, s.
    pub dt: f32,
    /// The vector instructions of the pair loops.
    pub simd: Simd,
    /// Whether the step should stop: asked between iterations (`World::step_unless`).
    pub interrupted: &'a (dyn Fn() -> bool + Sync),
}

/// Largest position correction per Jacobi iteration, as a fraction of the particle spacing.
/// A safety net against a single bad configuration (particles pushed into a corner, a huge
/// time step) turning into an explosion; a well-posed step stays far below it.
pub const MAX_CORRECTION_PER_SPACING: f32 = 0.5;

impl<'a> Context<'a> {
    /// The constants for `params` inside `walls`, on the lanes of `simd`; `interrupted` says
    /// when to stop the step.
    pub fn new(
        params: &SimParams,
        walls: &'a Walls,
        simd: Simd,
        interrupted: &'a (dyn Fn() -> bool + Sync),
    ) -> Self {
        let kernels = Kernels::new(params.smoothing_radius);
        let mass = params.particle_mass();
        let delta_q = params.s_corr_delta_q * params.smoothing_radius;
        let w_delta_q = kernels.poly6(delta_q * delta_q);
        Self {
            kernels,
            walls,
            rest_density: params.rest_density,
            mass,
            volume: mass / params.rest_density,
            self_density: mass * kernels.poly6(0.0),
            relaxation: params.relaxation,
            over_relaxation: params.over_relaxation,
            s_corr_k: params.s_corr_k,
            s_corr_n: params.s_corr_n as i32,
            inverse_w_delta_q: if w_delta_q > 0.0 {
                1.0 / w_delta_q
            } else {
                0.0
            },
            max_correction: params.particle_spacing * MAX_CORRECTION_PER_SPACING,
            vorticity: params.vorticity,
            xsph: params.xsph,
            kinematic_viscosity: params.viscosity / params.rest_density,
            viscosity_tolerance: params.viscosity_tolerance,
            viscosity_max_iterations: params.viscosity_max_iterations,
            dt: params.substep_length(),
            simd,
            interrupted,
        }
    }
}
