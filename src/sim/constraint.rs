//! The density constraint (eq. 1-11): one Jacobi iteration is a lambda pass (eq. 8) and a
//! correction pass (eq. 11), both gather-only over the neighbour lists, four neighbours at a
//! time (see `lanes`).
//!
//! The constraint is clamped to compression, C = max(rho / rho_0 - 1, 0): a particle with too
//! few neighbours (a free surface, a splash) is not pulled toward others, which is what makes
//! PBF clump; s_corr (eq. 10) still gives the surface its small cohesion.

use glam::{Vec3A, Vec4};

use super::context::Context;
use super::lanes::LaneKernels;
use super::neighbours::NeighbourLists;
use super::parallel::map_particles;

/// Computes lambda (eq. 8) for every particle from the predicted positions.
pub(crate) fn lambdas(ctx: &Context, predicted: &[Vec3A], lists: &NeighbourLists, out: &mut [f32]) {
    let k = &ctx.kernels;
    let lanes = LaneKernels::new(k);
    let gradient_scale = Vec4::splat(ctx.mass / ctx.rest_density);
    map_particles(out, lists, |i, neighbours| {
        let p = predicted[i];
        let (mut density, mut sum_squares) = (Vec4::ZERO, Vec4::ZERO);
        let (mut gx, mut gy, mut gz) = (Vec4::ZERO, Vec4::ZERO, Vec4::ZERO);
        for group in neighbours.chunks(4) {
            let r = lanes.offsets(p, predicted, group);
            density += lanes.poly6(r.r2);
            let f = lanes.spiky_grad_factor(r.r2) * gradient_scale;
            let (ax, ay, az) = (r.x * f, r.y * f, r.z * f);
            gx += ax;
            gy += ay;
            gz += az;
            sum_squares += ax * ax + ay * ay + az * az;
        }
        let wall = ctx.walls.term(p, k, ctx.rest_density);
        let density = ctx.self_density + ctx.mass * density.element_sum() + wall.density;
        let gradient_i = Vec3A::new(gx.element_sum(), gy.element_sum(), gz.element_sum())
            + wall.gradient / ctx.rest_density;
        let constraint = (density / ctx.rest_density - 1.0).max(0.0);
        let denominator = sum_squares.element_sum() + gradient_i.length_squared() + ctx.relaxation;
        -constraint / denominator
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
    let lanes = LaneKernels::new(k);
    let scale = ctx.mass / ctx.rest_density;
    let s_corr_k = Vec4::splat(-ctx.s_corr_k);
    let inverse_w_delta_q = Vec4::splat(ctx.inverse_w_delta_q);
    let with_s_corr = ctx.s_corr_k > 0.0;
    map_particles(out, lists, |i, neighbours| {
        let p = predicted[i];
        let lambda_i = Vec4::splat(lambdas[i]);
        let (mut dx, mut dy, mut dz) = (Vec4::ZERO, Vec4::ZERO, Vec4::ZERO);
        for group in neighbours.chunks(4) {
            let r = lanes.offsets(p, predicted, group);
            let lambda = |k: usize| group.get(k).map_or(0.0, |&j| lambdas[j as usize]);
            let lambda_j = Vec4::new(lambda(0), lambda(1), lambda(2), lambda(3));
            let mut weight = lambda_i + lambda_j;
            if with_s_corr {
                let ratio = lanes.poly6(r.r2) * inverse_w_delta_q;
                weight += s_corr_k * powi_lanes(ratio, ctx.s_corr_n);
            }
            let f = lanes.spiky_grad_factor(r.r2) * weight;
            dx += r.x * f;
            dy += r.y * f;
            dz += r.z * f;
        }
        let mut delta = Vec3A::new(dx.element_sum(), dy.element_sum(), dz.element_sum()) * scale;
        // The walls carry no constraint of their own: only this particle's lambda acts. (A
        // mirrored lambda, 2 lambda_i, balances the fluid's push exactly but was measured to
        // pump energy into the layers next to the walls: a settled column boiled at 0.7 m/s
        // rms instead of 0.1. The price of lambda_i alone: outer layers settle about a
        // quarter spacing closer to the walls than on the lattice.)
        let wall = ctx.walls.term(p, k, ctx.rest_density);
        delta += wall.gradient * (lambdas[i] / ctx.rest_density);
        let length = delta.length();
        if length > ctx.max_correction {
            delta *= ctx.max_correction / length;
        }
        ctx.walls.clamp(p + delta, ids[i])
    });
}

/// x^n per lane for a small positive n, by repeated squaring.
#[inline(always)]
fn powi_lanes(x: Vec4, n: i32) -> Vec4 {
    let (mut base, mut n, mut result) = (x, n, Vec4::ONE);
    while n > 0 {
        if n & 1 == 1 {
            result *= base;
        }
        base *= base;
        n >>= 1;
    }
    result
}
