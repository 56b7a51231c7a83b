//! The passes after the position solve: velocity from positions with wall contact, then
//! vorticity confinement (eq. 12-13) and XSPH (eq. 14).
//!
//! Both smoothing terms are weighted by the particle volume m / rho_0, the SPH form of the
//! report's sums: with it XSPH's c is a dimensionless fraction and the vorticity is a real curl
//! (1/s), the same at any particle spacing. (The report's literal sums assume a mass of 1.)

use glam::Vec3A;
use rayon::prelude::*;

use super::context::Context;
use super::neighbours::NeighbourLists;
use super::parallel::map_particles;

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

/// Density (for the statistics) and vorticity omega (eq. 12) of every particle.
pub(crate) fn density_and_vorticity(
    ctx: &Context,
    positions: &[Vec3A],
    velocity: &[Vec3A],
    lists: &NeighbourLists,
    out: &mut [(f32, Vec3A)],
) {
    let k = &ctx.kernels;
    let want_vorticity = ctx.vorticity > 0.0;
    map_particles(out, lists, |i, neighbours| {
        let (p, v) = (positions[i], velocity[i]);
        let mut density = ctx.self_density;
        let mut curl = Vec3A::ZERO;
        for &j in neighbours {
            let j = j as usize;
            let r = p - positions[j];
            let r2 = r.length_squared();
            if r2 >= k.h2 {
                continue;
            }
            density += ctx.mass * k.poly6(r2);
            if want_vorticity {
                curl += (v - velocity[j]).cross(k.spiky_grad_r2(r, r2));
            }
        }
        density += ctx.walls.term(p, k, ctx.rest_density).density;
        (density, curl * ctx.volume)
    });
}

/// New velocities: vorticity confinement (eq. 13) and XSPH (eq. 14), both from the same
/// (Jacobi) velocities, written to `out`.
pub(crate) fn confine_and_smooth(
    ctx: &Context,
    positions: &[Vec3A],
    velocity: &[Vec3A],
    density_vorticity: &[(f32, Vec3A)],
    lists: &NeighbourLists,
    out: &mut [Vec3A],
) {
    let k = &ctx.kernels;
    let want_vorticity = ctx.vorticity > 0.0;
    let want_xsph = ctx.xsph > 0.0;
    map_particles(out, lists, |i, neighbours| {
        let (p, v) = (positions[i], velocity[i]);
        if !want_vorticity && !want_xsph {
            return v;
        }
        let omega = density_vorticity[i].1;
        let omega_len = omega.length();
        let mut eta = Vec3A::ZERO;
        let mut average = Vec3A::ZERO;
        for &j in neighbours {
            let j = j as usize;
            let r = p - positions[j];
            let r2 = r.length_squared();
            if r2 >= k.h2 {
                continue;
            }
            if want_vorticity {
                let other = density_vorticity[j].1.length();
                eta += k.spiky_grad_r2(r, r2) * (other - omega_len);
            }
            average += (velocity[j] - v) * k.poly6(r2);
        }
        let mut next = v;
        if want_vorticity {
            // N = eta / |eta|: toward higher vorticity; undefined (no force) where flat.
            let eta = eta * ctx.volume;
            let eta_len = eta.length();
            if eta_len > 1e-9 {
                next += (eta / eta_len).cross(omega) * (ctx.vorticity * ctx.dt);
            }
        }
        if want_xsph {
            next += average * (ctx.xsph * ctx.volume);
        }
        next
    });
}
