//! Viscoelasticity: the conformation model (Oldroyd-B with a yield limit), after Barreiro,
//! García-Fernández, Alduán and Otaduy 2017, "Conformation Constraints for Efficient
//! Viscoelastic Fluid Simulation". ARCHITECTURE.md ("Viscoelasticity") says what was taken from
//! the paper and where this departs from it.
//!
//! Each particle carries a conformation tensor c (symmetric 3 x 3, the identity at rest: the
//! mean stretch of the polymer chains it holds). The polymer stress is `tau = G (c - I)`, and c
//! evolves by the upper-convected derivative with relaxation toward I:
//!
//! ```text
//! dc/dt = L c + c L^T - (c - I) / lambda,     L = grad v (L_ab = d v_a / d x_b)
//! ```
//!
//! Over a sub-step of length dt it is integrated as
//!
//! ```text
//! c' = (F c F^T + (dt / lambda) I) / (1 + dt / lambda),     F = I + dt L
//! ```
//!
//! `F c F^T` is the stretch by the sub-step's motion (positive definite whatever dt |L|), and
//! the relaxation is backward Euler, so c stays symmetric positive definite and decays toward I
//! at any dt / lambda. With the yield limit the deviatoric part of c - I is then scaled back so
//! that the stress's von Mises equivalent `G sqrt(3/2) |dev(c - I)|` stays at or below the
//! yield stress: what is cut is plastic flow, and the shape it leaves is the new rest shape.
//!
//! The stress enters the velocities in two parts (`World`'s viscous branch). Written for the
//! new velocity, `tau' = kappa (c - I) + kappa dt (L c + c L^T)` with `kappa = G / (1 + dt /
//! lambda)`:
//! - the stored part `kappa (c - I)` is a force, its SPH divergence ([`StressForces`]);
//! - the part that grows with the sub-step's motion is, with c near I, a viscosity
//!   `kappa dt`, added to the solvent's in the implicit viscosity solve.
//!
//! Together they are backward Euler for the elastic stress, stable at any modulus. As lambda
//! tends to 0 at fixed G lambda = mu, `kappa dt` tends to mu and the stored part to 0: the
//! Newtonian fluid of viscosity mu, solved as it is without the model.

use glam::{Mat3A, Vec3A};

use super::context::Context;
use super::kernels::Kernels;
use super::lanes::Lane;
use super::materials::Material;
use super::neighbours::NeighbourLists;
use super::parallel::{map_particles, ParticleKernel};
use super::params::SimParams;

/// A conformation tensor, dimensionless: its components xx, yy, zz, xy, xz, yz. The identity
/// ([`IDENTITY`]) is a fluid at rest.
pub type Conformation = [f32; 6];

/// The conformation of an unstretched fluid.
pub const IDENTITY: Conformation = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0];

/// The tensor as a matrix.
#[inline(always)]
pub(crate) fn to_matrix(c: &Conformation) -> Mat3A {
    let [xx, yy, zz, xy, xz, yz] = *c;
    Mat3A::from_cols(
        Vec3A::new(xx, xy, xz),
        Vec3A::new(xy, yy, yz),
        Vec3A::new(xz, yz, zz),
    )
}

/// The symmetric part of a matrix as a tensor.
#[inline(always)]
pub(crate) fn from_matrix(m: &Mat3A) -> Conformation {
    let (a, b, c) = (m.x_axis, m.y_axis, m.z_axis);
    [
        a.x,
        b.y,
        c.z,
        0.5 * (a.y + b.x),
        0.5 * (a.z + c.x),
        0.5 * (b.z + c.y),
    ]
}

/// tr(c) - 3: how stretched a particle's polymer is (0 at rest, the shear strain squared under a
/// simple shear).
#[inline]
pub fn stretch(c: &Conformation) -> f32 {
    c[0] + c[1] + c[2] - 3.0
}

/// One particle's constitutive parameters for a sub-step, from the session's parameters or
/// from its block's material. (Public so that another backend's step derives its constants
/// from the same rules.)
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleRheology {
    /// The solvent's dynamic viscosity, Pa·s (the whole viscosity of a Newtonian fluid).
    pub viscosity: f32,
    /// Elastic modulus G, Pa; 0 for a Newtonian fluid (no polymer stress).
    pub modulus: f32,
    /// Relaxation time lambda, s.
    pub relaxation_time: f32,
    /// Yield stress, Pa; 0 for none.
    pub yield_stress: f32,
}

impl ParticleRheology {
    /// The rheology `params` give.
    pub fn of_params(params: &SimParams) -> Self {
        Self {
            viscosity: params.viscosity,
            modulus: if params.is_viscoelastic() {
                params.elastic_modulus
            } else {
                0.0
            },
            relaxation_time: params.relaxation_time,
            yield_stress: params.yield_stress,
        }
    }

    /// The rheology of a named material.
    pub fn of_material(material: Material) -> Self {
        let v = material.viscoelasticity();
        Self {
            viscosity: material.viscosity(),
            modulus: v.map_or(0.0, |v| v.elastic_modulus),
            relaxation_time: v.map_or(1.0, |v| v.relaxation_time),
            yield_stress: v.map_or(0.0, |v| v.yield_stress),
        }
    }

    /// Whether it carries a polymer stress.
    pub fn is_viscoelastic(&self) -> bool {
        self.modulus > 0.0
    }

    /// kappa = G / (1 + dt / lambda), Pa: the stress per unit of stretch after a sub-step's
    /// relaxation.
    #[inline]
    pub fn stress_scale(&self, dt: f32) -> f32 {
        self.modulus / (1.0 + dt / self.relaxation_time)
    }

    /// The dynamic viscosity of the implicit solve, Pa·s: the solvent's plus the polymer's
    /// response within the sub-step, kappa dt.
    #[inline]
    pub fn implicit_viscosity(&self, dt: f32) -> f32 {
        self.viscosity + self.stress_scale(dt) * dt
    }

    /// The dynamic viscosity of the walls' drag, Pa·s: the solvent's plus the part of the
    /// polymer's kappa dt that relaxes within the sub-step, the fraction dt / (lambda + dt).
    /// The rest is elastic: the stress it would build against a wall has nowhere to be stored,
    /// so as a drag it would only dissipate (a dropped gel stuck to the floor instead of
    /// bouncing). In the Newtonian limit (lambda << dt) the fraction tends to 1 and the walls
    /// are no-slip for the whole G lambda, as for a Newtonian fluid.
    #[inline]
    pub fn wall_viscosity(&self, dt: f32) -> f32 {
        let relaxing = dt / (self.relaxation_time + dt);
        self.viscosity + self.stress_scale(dt) * dt * relaxing
    }
}

/// The lattice sum of `V (x_j - x_i) (x) grad_i W_ij`, which is this times I: the moment that
/// makes the SPH velocity gradient exact for a linear field on the rest lattice (0.956 at h = 2
/// spacings; 1 in the continuum).
pub fn lattice_moment(spacing: f32, h: f32) -> f32 {
    let kernels = Kernels::new(h);
    let reach = (h / spacing).ceil() as i32;
    let volume = spacing * spacing * spacing;
    let mut sum = 0.0f64;
    for i in -reach..=reach {
        for j in -reach..=reach {
            for k in -reach..=reach {
                // d = x_j - x_i; the gradient is taken at r = x_i - x_j = -d.
                let d = Vec3A::new(i as f32, j as f32, k as f32) * spacing;
                let grad = kernels.spiky_grad(-d, d.length());
                sum += f64::from(volume * d.x * grad.x);
            }
        }
    }
    if sum > 0.0 {
        sum as f32
    } else {
        1.0
    }
}

/// The stored stress's acceleration times dt, m/s, per particle: with `stress[i]` = kappa_i
/// (c_i - I) (Pa), `dt m / rho_0² sum_j (tau_i + tau_j) grad_i W_ij`, the symmetric SPH
/// divergence of the stress over the density (it conserves momentum: each pair's terms are
/// equal and opposite).
pub(crate) struct StressForces<'a> {
    pub ctx: &'a Context<'a>,
    pub positions: &'a [Vec3A],
    pub stress: &'a [Conformation],
}

impl ParticleKernel for StressForces<'_> {
    type Value = Vec3A;

    #[inline(always)]
    fn value<L: Lane>(&self, i: usize, neighbours: &[u32]) -> Vec3A {
        let ctx = self.ctx;
        let p = self.positions[i];
        let tau_i = to_matrix(&self.stress[i]);
        let mut sum = Vec3A::ZERO;
        for &j in neighbours {
            let j = j as usize;
            let r = p - self.positions[j];
            let grad = ctx.kernels.spiky_grad(r, r.length());
            sum += (tau_i + to_matrix(&self.stress[j])) * grad;
        }
        sum * (ctx.dt * ctx.mass / (ctx.rest_density * ctx.rest_density))
    }
}

/// Each particle's conformation after the sub-step, from the velocity gradient of `velocity`
/// at `positions`.
pub(crate) struct Advance<'a> {
    pub ctx: &'a Context<'a>,
    pub positions: &'a [Vec3A],
    pub velocity: &'a [Vec3A],
    pub conformation: &'a [Conformation],
    /// Particle i's rheology.
    pub rheology: &'a (dyn Fn(usize) -> ParticleRheology + Sync),
    /// The moment `sum_j V (x_j - x_i) . grad_i W_ij / 3` of the rest lattice (1 in the
    /// continuum; [`lattice_moment`]).
    pub lattice_moment: f32,
}

impl ParticleKernel for Advance<'_> {
    type Value = Conformation;

    #[inline(always)]
    fn value<L: Lane>(&self, i: usize, neighbours: &[u32]) -> Conformation {
        let rheology = (self.rheology)(i);
        if !rheology.is_viscoelastic() {
            return IDENTITY;
        }
        let ctx = self.ctx;
        let (p, v) = (self.positions[i], self.velocity[i]);
        // L = sum_j V (v_j - v_i) (x) grad_i W_ij over the neighbourhood's own moment
        // m = tr(sum_j V (x_j - x_i) (x) grad_i W_ij) / 3, which makes it exact for a linear
        // field where the neighbourhood is isotropic. The fluid settles denser or looser than
        // the lattice it was released on (a block's interior read 0.57 of its shear with the
        // lattice's m), so m is measured, not assumed. It is a scalar, and floored at half the
        // lattice's: inverting the whole moment matrix would also correct a surface's
        // anisotropy, but its near-singular ones at a splash's edge blew a dropped gel apart.
        let mut gradient = Mat3A::ZERO;
        let mut moment = 0.0;
        for &j in neighbours {
            let j = j as usize;
            let r = p - self.positions[j];
            let grad = ctx.kernels.spiky_grad(r, r.length());
            let dv = self.velocity[j] - v;
            gradient += Mat3A::from_cols(dv * grad.x, dv * grad.y, dv * grad.z);
            moment -= r.dot(grad);
        }
        let moment = (moment * ctx.volume / 3.0).max(0.5 * self.lattice_moment);
        let gradient = gradient * (ctx.volume / moment);
        // The fluid is incompressible: the divergence the estimate finds is the density
        // constraint's correction of a compression, not a stretch of the polymer. Left in, the
        // settling of a released lattice alone grew tr(c) - 3 by 0.07 per sub-step.
        let divergence = (gradient.x_axis.x + gradient.y_axis.y + gradient.z_axis.z) / 3.0;
        let gradient = gradient - Mat3A::from_diagonal(glam::Vec3::splat(divergence));
        let dt = ctx.dt;
        let deformation = Mat3A::IDENTITY + gradient * dt;
        let c = to_matrix(&self.conformation[i]);
        let stretched = deformation * c * deformation.transpose();
        let relax = dt / rheology.relaxation_time;
        let relaxed = (stretched + Mat3A::IDENTITY * relax) * (1.0 / (1.0 + relax));
        let mut next = from_matrix(&relaxed);
        limit_stretch(&mut next);
        if rheology.yield_stress > 0.0 {
            yield_limit(&mut next, rheology.yield_stress / rheology.modulus);
        }
        next
    }
}

/// The Frobenius norm of a symmetric tensor given by its six components.
#[inline]
fn frobenius(t: &Conformation) -> f32 {
    let diagonal = t[0] * t[0] + t[1] * t[1] + t[2] * t[2];
    let off = t[3] * t[3] + t[4] * t[4] + t[5] * t[5];
    (diagonal + 2.0 * off).sqrt()
}

/// The largest tr(c) - 3: finite extensibility. Oldroyd-B's chains stretch without bound in
/// an extension faster than 1 / (2 lambda) (a falling thread); real chains have a length. Past
/// the bound c is pulled back toward I along c - I (a convex combination, so it stays positive
/// definite): chains stretched about ten times their rest length, as FENE models allow.
pub const MAX_STRETCH: f32 = 100.0;

/// Pulls c back toward I so that tr(c) - 3 is at most [`MAX_STRETCH`].
#[inline]
pub(crate) fn limit_stretch(c: &mut Conformation) {
    let excess = stretch(c);
    if excess > MAX_STRETCH {
        let keep = MAX_STRETCH / excess;
        for value in &mut c[..3] {
            *value = 1.0 + (*value - 1.0) * keep;
        }
        for value in &mut c[3..] {
            *value *= keep;
        }
    }
}

/// Scales the deviatoric part of c - I back so that `sqrt(3/2) |dev(c - I)|` is at most
/// `limit` (the yield stress over G). c stays positive definite: the result is a convex
/// combination of c and (tr c / 3) I.
#[inline]
pub(crate) fn yield_limit(c: &mut Conformation, limit: f32) {
    let mean = (c[0] + c[1] + c[2]) / 3.0;
    let dev = [c[0] - mean, c[1] - mean, c[2] - mean];
    let norm2 = dev[0] * dev[0]
        + dev[1] * dev[1]
        + dev[2] * dev[2]
        + 2.0 * (c[3] * c[3] + c[4] * c[4] + c[5] * c[5]);
    let equivalent = (1.5 * norm2).sqrt();
    if equivalent > limit {
        let keep = limit / equivalent;
        for (k, d) in dev.iter().enumerate() {
            c[k] = mean + d * keep;
        }
        for value in &mut c[3..] {
            *value *= keep;
        }
    }
}

/// The largest elastic wave Courant number `sqrt(G / rho) dt / h` the stored stress is applied
/// at. The stored stress is an explicit force; the part of the stress the sub-step builds is
/// implicit (the viscosity solve), but the two SPH operators differ at the particle scale, and
/// above about 0.5 a resting gel's particle-scale noise grew until it blew apart (G 10 kPa at
/// 1 cm and 1/240 s: 0.66 blew up after 2.5 s; 5 kPa, 0.47, held for 8 s).
pub const ELASTIC_COURANT: f32 = 0.45;

/// The largest modulus the stored stress carries at this resolution and sub-step, Pa:
/// `rest_density (ELASTIC_COURANT h / dt)²`. A stiffer material's stored stress is carried at
/// this modulus (it stays stiffer within each sub-step, through the implicit part).
pub fn stored_modulus_limit(rest_density: f32, h: f32, dt: f32) -> f32 {
    let speed = ELASTIC_COURANT * h / dt;
    rest_density * speed * speed
}

/// The stresses kappa_i (c_i - I), Pa, into `stress`, with kappa and the stress's Frobenius
/// norm both capped at `limit` Pa ([`stored_modulus_limit`]).
pub(crate) fn stresses(
    conformation: &[Conformation],
    rheology: &(dyn Fn(usize) -> ParticleRheology + Sync),
    dt: f32,
    limit: f32,
    stress: &mut Vec<Conformation>,
) {
    use rayon::prelude::*;
    stress.resize(conformation.len(), [0.0; 6]);
    stress
        .par_iter_mut()
        .zip(conformation.par_iter())
        .enumerate()
        .with_min_len(1024)
        .for_each(|(i, (tau, c))| {
            let kappa = rheology(i).stress_scale(dt).min(limit);
            let strain = [c[0] - 1.0, c[1] - 1.0, c[2] - 1.0, c[3], c[4], c[5]];
            // The stress's size is bounded as its modulus is: a stretched polymer stiffens
            // the fluid as a modulus does (a pour of polymer honey, stretched in extension
            // beyond lambda rate = 1/2, blew apart at 50 km/s before this bound).
            let norm = frobenius(&strain);
            let scale = if kappa * norm > limit {
                limit / norm
            } else {
                kappa
            };
            *tau = strain.map(|e| scale * e);
        });
}

/// `velocity[i] += dt (div tau / rho)_i` for the stored stresses `stress`.
pub(crate) fn apply_stress(
    ctx: &Context,
    positions: &[Vec3A],
    lists: &NeighbourLists,
    stress: &[Conformation],
    forces: &mut Vec<Vec3A>,
    velocity: &mut [Vec3A],
) {
    use rayon::prelude::*;
    forces.resize(positions.len(), Vec3A::ZERO);
    let kernel = StressForces {
        ctx,
        positions,
        stress,
    };
    map_particles(ctx.simd, forces, lists, &kernel);
    velocity
        .par_iter_mut()
        .zip(forces.par_iter())
        .with_min_len(4096)
        .for_each(|(v, &dv)| *v += dv);
}

/// The conformations after the sub-step into `next` (see [`Advance`]).
pub(crate) fn advance(
    ctx: &Context,
    lists: &NeighbourLists,
    kernel: &Advance,
    next: &mut Vec<Conformation>,
) {
    next.resize(kernel.conformation.len(), IDENTITY);
    map_particles(ctx.simd, next, lists, kernel);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_yield_limit_caps_the_equivalent_stress_and_keeps_the_trace() {
        let mut c = [1.2, 0.9, 0.95, 0.3, 0.0, -0.1];
        let trace = c[0] + c[1] + c[2];
        yield_limit(&mut c, 0.1);
        let mean = (c[0] + c[1] + c[2]) / 3.0;
        let dev2: f32 = (0..3).map(|k| (c[k] - mean).powi(2)).sum::<f32>()
            + 2.0 * (c[3] * c[3] + c[4] * c[4] + c[5] * c[5]);
        assert!(((1.5 * dev2).sqrt() - 0.1).abs() < 1e-5);
        assert!((c[0] + c[1] + c[2] - trace).abs() < 1e-5);
        // Below the limit nothing changes.
        let mut small = [1.01, 1.0, 0.99, 0.001, 0.0, 0.0];
        let before = small;
        yield_limit(&mut small, 0.5);
        assert_eq!(small, before);
    }

    #[test]
    fn the_lattice_moment_is_near_one() {
        let at_two = lattice_moment(0.05, 0.1);
        let at_four = lattice_moment(1.0, 4.0);
        assert!((at_two - 0.9563).abs() < 1e-3, "{at_two}");
        assert!((at_four - 1.0).abs() < 0.05, "{at_four}");
    }

    #[test]
    fn the_newtonian_limit_of_the_implicit_viscosity_is_g_lambda() {
        let dt = 1e-3;
        let rheology = |lambda: f32| ParticleRheology {
            viscosity: 1.0,
            modulus: 10.0 / lambda,
            relaxation_time: lambda,
            yield_stress: 0.0,
        };
        // lambda << dt: the polymer adds G lambda = 10 Pa·s.
        assert!((rheology(1e-6).implicit_viscosity(dt) - 11.0).abs() < 0.02);
        // lambda >> dt: it adds only G dt, the elastic response within the sub-step.
        assert!((rheology(10.0).implicit_viscosity(dt) - 1.001).abs() < 1e-4);
    }
}
