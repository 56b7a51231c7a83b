//! The passes after the position solve: velocity from positions with wall contact, then
//! vorticity confinement (eq. 12-13) and XSPH (eq. 14). Without vorticity confinement the
//! density and XSPH share one pass ([`density_and_new_velocities`]): the vorticity of every
//! neighbour is what needs a pass of its own first.
//!
//! Both smoothing terms are weighted by the particle volume m / rho_0, the SPH form of the
//! report's sums: with it XSPH's c is a dimensionless fraction and the vorticity is a real curl
//! (1/s), the same at any particle spacing. (The report's literal sums assume a mass of 1.)

use glam::Vec3A;
use rayon::prelude::*;

use super::context::Context;
use super::lanes::{gather, velocity_offsets, Lane, LaneKernels, MAX_WIDTH};
use super::neighbours::NeighbourLists;
use super::parallel::{map_particles, map_summing, ParticleKernel, SummingKernel};

/// v = (x* - x) / dt, then wall friction and restitution. `velocity` holds the velocity the
/// prediction used and is overwritten.
pub(crate) fn update_velocities(
    ctx: &Context,
    start: &[Vec3A],
    solved: &[Vec3A],
    velocity: &mut [Vec3A],
) {
    let inverse_dt = 1.0 / ctx.dt;
    velocity
        .par_iter_mut()
        .zip(start.par_iter().zip(solved.par_iter()))
        .with_min_len(1024)
        .for_each(|(v, (&x, &x_star))| {
            let from_positions = (x_star - x) * inverse_dt;
            *v = ctx.walls.contact(x_star, *v, from_positions);
        });
}

/// Density (for the statistics) of every particle into `density_vorticity`, and the new
/// velocities after vorticity confinement (eq. 13) and XSPH (eq. 14), both from the same
/// (Jacobi) velocities, into `out`.
///
/// With confinement, two passes: every neighbour's vorticity is needed before it. Without,
/// one: density and XSPH together (to the bit what the two passes give then, the same sums in
/// the same order), the vorticity half of `density_vorticity` left at zero.
pub(crate) fn density_and_new_velocities(
    ctx: &Context,
    positions: &[Vec3A],
    velocity: &[Vec3A],
    lists: &NeighbourLists,
    density_vorticity: &mut [(f32, Vec3A)],
    out: &mut [Vec3A],
) {
    let first = |beside| DensityAnd {
        beside,
        ctx,
        positions,
        velocity,
    };
    if ctx.vorticity > 0.0 {
        map_summing(
            ctx.simd,
            density_vorticity,
            lists,
            &first(Beside::Vorticity),
        );
        let kernel = ConfineAndSmooth {
            ctx,
            positions,
            velocity,
            density_vorticity,
        };
        map_particles(ctx.simd, out, lists, &kernel);
    } else {
        map_summing(
            ctx.simd,
            density_vorticity,
            lists,
            &first(Beside::SmoothedVelocity),
        );
        out.par_iter_mut()
            .zip(density_vorticity.par_iter_mut())
            .with_min_len(4096)
            .for_each(|(v, (_, smoothed))| *v = std::mem::take(smoothed));
    }
}

/// What the first pass computes beside each particle's density.
#[derive(Clone, Copy)]
enum Beside {
    /// Its vorticity omega (eq. 12), 1/s, for [`ConfineAndSmooth`].
    Vorticity,
    /// Its XSPH-smoothed velocity (eq. 14), m/s: all that is left to do without confinement.
    SmoothedVelocity,
}

struct DensityAnd<'a> {
    beside: Beside,
    ctx: &'a Context<'a>,
    positions: &'a [Vec3A],
    velocity: &'a [Vec3A],
}

impl SummingKernel<4> for DensityAnd<'_> {
    type Value = (f32, Vec3A);

    /// The sum of poly6 and, by component, of the vorticity's or XSPH's terms.
    #[inline(always)]
    fn sums<L: Lane>(&self, i: usize, neighbours: &[u32]) -> [L; 4] {
        match self.beside {
            Beside::Vorticity => self.vorticity::<L>(i, neighbours),
            Beside::SmoothedVelocity => self.smoothed::<L>(i, neighbours),
        }
    }

    /// Each particle's density (its own share, the neighbours' and the walls') and its
    /// vorticity or smoothed velocity.
    #[inline(always)]
    fn finish<L: Lane>(&self, first: usize, sums: &[L; 4], out: &mut [(f32, Vec3A)]) {
        let ctx = self.ctx;
        let [density, x, y, z] = *sums;
        let mut columns = [[0.0f32; MAX_WIDTH]; 4];
        (L::splat(ctx.mass) * density + L::splat(ctx.self_density)).store(&mut columns[0]);
        let scale = match self.beside {
            Beside::Vorticity => ctx.volume,
            Beside::SmoothedVelocity => ctx.xsph * ctx.volume,
        };
        let scale = L::splat(scale);
        (x * scale).store(&mut columns[1]);
        (y * scale).store(&mut columns[2]);
        (z * scale).store(&mut columns[3]);
        let points = &self.positions[first..first + out.len()];
        let velocities = &self.velocity[first..first + out.len()];
        for (k, (slot, (&p, &v))) in out
            .iter_mut()
            .zip(points.iter().zip(velocities))
            .enumerate()
        {
            let wall = ctx.walls.term(p, &ctx.kernels, ctx.rest_density).density;
            let sum = Vec3A::new(columns[1][k], columns[2][k], columns[3][k]);
            let beside = match self.beside {
                Beside::Vorticity => sum,
                // Without XSPH the sums are zero: the velocity stays v, to the bit.
                Beside::SmoothedVelocity if ctx.xsph > 0.0 => v + sum,
                Beside::SmoothedVelocity => v,
            };
            *slot = (columns[0][k] + wall, beside);
        }
    }
}

impl DensityAnd<'_> {
    /// The sums of density and vorticity (eq. 12).
    #[inline(always)]
    fn vorticity<L: Lane>(&self, i: usize, neighbours: &[u32]) -> [L; 4] {
        let (ctx, positions, velocity) = (self.ctx, self.positions, self.velocity);
        let lanes = LaneKernels::<L>::new(&ctx.kernels);
        let (p, v) = (positions[i], velocity[i]);
        let mut density = L::ZERO;
        let (mut cx, mut cy, mut cz) = (L::ZERO, L::ZERO, L::ZERO);
        for group in neighbours.chunks(L::WIDTH) {
            let r = lanes.offsets(p, positions, group);
            density += lanes.poly6(r.r2);
            // (v_i - v_j) x grad_i W_ij, a group at a time.
            let dv = velocity_offsets::<L>(v, velocity, group);
            let f = lanes.spiky_grad_factor(r.r2);
            let (gx, gy, gz) = (r.x * f, r.y * f, r.z * f);
            cx += dv.y * gz - dv.z * gy;
            cy += dv.z * gx - dv.x * gz;
            cz += dv.x * gy - dv.y * gx;
        }
        [density, cx, cy, cz]
    }

    /// The sums of density and of XSPH's (v_j - v_i) W_ij (eq. 14).
    #[inline(always)]
    fn smoothed<L: Lane>(&self, i: usize, neighbours: &[u32]) -> [L; 4] {
        let (ctx, positions, velocity) = (self.ctx, self.positions, self.velocity);
        let lanes = LaneKernels::<L>::new(&ctx.kernels);
        let want_xsph = ctx.xsph > 0.0;
        let (p, v) = (positions[i], velocity[i]);
        let mut density = L::ZERO;
        let (mut ax, mut ay, mut az) = (L::ZERO, L::ZERO, L::ZERO);
        for group in neighbours.chunks(L::WIDTH) {
            let r = lanes.offsets(p, positions, group);
            let w = lanes.poly6(r.r2);
            density += w;
            if want_xsph {
                // (v_j - v_i) W_ij; the padding lanes have W = 0.
                let dv = velocity_offsets::<L>(v, velocity, group);
                ax -= dv.x * w;
                ay -= dv.y * w;
                az -= dv.z * w;
            }
        }
        [density, ax, ay, az]
    }
}

/// Vorticity confinement (eq. 13) and XSPH (eq. 14) from the density pass's vorticities: the
/// second pass where confinement is on.
struct ConfineAndSmooth<'a> {
    ctx: &'a Context<'a>,
    positions: &'a [Vec3A],
    velocity: &'a [Vec3A],
    density_vorticity: &'a [(f32, Vec3A)],
}

impl ParticleKernel for ConfineAndSmooth<'_> {
    type Value = Vec3A;

    #[inline(always)]
    fn value<L: Lane>(&self, i: usize, neighbours: &[u32]) -> Vec3A {
        let (ctx, positions, velocity) = (self.ctx, self.positions, self.velocity);
        let density_vorticity = self.density_vorticity;
        let lanes = LaneKernels::<L>::new(&ctx.kernels);
        let want_xsph = ctx.xsph > 0.0;
        let (p, v) = (positions[i], velocity[i]);
        let omega = density_vorticity[i].1;
        let omega_len = L::splat(omega.length());
        let (mut ex, mut ey, mut ez) = (L::ZERO, L::ZERO, L::ZERO);
        let (mut ax, mut ay, mut az) = (L::ZERO, L::ZERO, L::ZERO);
        for group in neighbours.chunks(L::WIDTH) {
            let r = lanes.offsets(p, positions, group);
            let other: L = gather(group, |j| density_vorticity[j].1.length());
            let f = lanes.spiky_grad_factor(r.r2) * (other - omega_len);
            ex = r.x.mul_add(f, ex);
            ey = r.y.mul_add(f, ey);
            ez = r.z.mul_add(f, ez);
            if want_xsph {
                // (v_j - v_i) W_ij; the padding lanes have W = 0.
                let dv = velocity_offsets::<L>(v, velocity, group);
                let w = lanes.poly6(r.r2);
                ax -= dv.x * w;
                ay -= dv.y * w;
                az -= dv.z * w;
            }
        }
        let mut next = v;
        // N = eta / |eta|: toward higher vorticity; undefined (no force) where flat.
        let eta = L::element_sums3(ex, ey, ez) * ctx.volume;
        let eta_len = eta.length();
        if eta_len > 1e-9 {
            next += (eta / eta_len).cross(omega) * (ctx.vorticity * ctx.dt);
        }
        if want_xsph {
            let average = L::element_sums3(ax, ay, az);
            next += average * (ctx.xsph * ctx.volume);
        }
        next
    }
}
