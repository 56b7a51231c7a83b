//! The density constraint (eq. 1-11): one Jacobi iteration is a lambda pass (eq. 8) and a
//! correction pass (eq. 11), both gather-only over the neighbour lists.
//!
//! The constraint is clamped to compression, C = max(rho / rho_0 - 1, 0): a particle with too
//! few neighbours (a free surface, a splash) is not pulled toward others, which is what makes
//! PBF clump; s_corr (eq. 10) still gives the surface its small cohesion.

use glam::Vec3A;

use super::context::Context;
use super::kernels::powi_small;
use super::neighbours::NeighbourLists;
use super::parallel::map_particles;

/// Computes lambda (eq. 8) for every particle from the predicted positions.
pub(crate) fn lambdas(ctx: &Context, predicted: &[Vec3A], lists: &NeighbourLists, out: &mut [f32]) {
    let k = &ctx.kernels;
    let gradient_scale = ctx.mass / ctx.rest_density;
    map_particles(out, lists, |i, neighbours| {
        let p = predicted[i];
        let mut density = ctx.self_density;
        let mut gradient_i = Vec3A::ZERO;
        let mut sum_squares = 0.0f32;
        for &j in neighbours {
            let r = p - predicted[j as usize];
            let r2 = r.length_squared();
            if r2 >= k.h2 {
                continue;
            }
            density += ctx.mass * k.poly6(r2);
            let g = k.spiky_grad_r2(r, r2) * gradient_scale;
            gradient_i += g;
            sum_squares += g.length_squared();
        }
        let wall = ctx.walls.term(p, k, ctx.rest_density);
        density += wall.density;
        gradient_i += wall.gradient / ctx.rest_density;
        let constraint = (density / ctx.rest_density - 1.0).max(0.0);
        -constraint / (sum_squares + gradient_i.length_squared() + ctx.relaxation)
    });
}

/// Computes the corrected positions (eq. 11), clamped to `max_correction` and into the
/// container, from the predicted positions and lambdas; writes them to `out`.
pub(crate) fn corrected_positions(
    ctx: &Context,
    predicted: &[Vec3A],
    lambdas: &[f32],
    ids: &[u32],
    lists: &NeighbourLists,
    out: &mut [Vec3A],
) {
    let k = &ctx.kernels;
    let scale = ctx.mass / ctx.rest_density;
    map_particles(out, lists, |i, neighbours| {
        let p = predicted[i];
        let lambda_i = lambdas[i];
        let mut delta = Vec3A::ZERO;
        for &j in neighbours {
            let j = j as usize;
            let r = p - predicted[j];
            let r2 = r.length_squared();
            if r2 >= k.h2 {
                continue;
            }
            let s_corr = if ctx.s_corr_k > 0.0 {
                -ctx.s_corr_k * powi_small(k.poly6(r2) * ctx.inverse_w_delta_q, ctx.s_corr_n)
            } else {
                0.0
            };
            delta += k.spiky_grad_r2(r, r2) * (lambda_i + lambdas[j] + s_corr);
        }
        delta *= scale;
        // The walls carry no constraint of their own: only this particle's lambda acts. (A
        // mirrored lambda, 2 lambda_i, balances the fluid's push exactly but was measured to
        // pump energy into the layers next to the walls: a settled column boiled at 0.7 m/s
        // rms instead of 0.1. The price of lambda_i alone: outer layers settle about a
        // quarter spacing closer to the walls than on the lattice.)
        let wall = ctx.walls.term(p, k, ctx.rest_density);
        delta += wall.gradient * (lambda_i / ctx.rest_density);
        let length = delta.length();
        if length > ctx.max_correction {
            delta *= ctx.max_correction / length;
        }
        ctx.walls.clamp(p + delta, ids[i])
    });
}
