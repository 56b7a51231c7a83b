//! The density constraint (eq. 1-11): one Jacobi iteration is a lambda pass (eq. 8) and a
//! correction pass (eq. 11), both gather-only over the neighbour lists, a lane's width of
//! neighbours at a time (see `lanes`).
//!
//! The lambda pass writes each particle's predicted position with its lambda in the fourth
//! lane, so the correction pass gets a neighbour's position and lambda in one load. A separate
//! gather of the lambdas cost the correction pass about a sixth of its time.
//!
//! The constraint is clamped to compression, C = max(rho / rho_0 - 1, 0): a particle with too
//! few neighbours (a free surface, a splash) is not pulled toward others, which is what makes
//! PBF clump; s_corr (eq. 10) still gives the surface its small cohesion.

use glam::{Vec3A, Vec4};

use super::context::Context;
use super::lanes::{gather_rows, Lane, LaneKernels};
use super::neighbours::NeighbourLists;
use super::parallel::{map_particles, ParticleKernel};

/// Computes lambda (eq. 8) for every particle from the predicted positions; writes each
/// particle's position with its lambda as the fourth component to `out`.
pub(crate) fn lambdas(
    ctx: &Context,
    predicted: &[Vec3A],
    lists: &NeighbourLists,
    out: &mut [Vec4],
) {
    map_particles(ctx.simd, out, lists, &Lambdas { ctx, predicted });
}

struct Lambdas<'a> {
    ctx: &'a Context<'a>,
    predicted: &'a [Vec3A],
}

impl ParticleKernel for Lambdas<'_> {
    type Value = Vec4;

    #[inline(always)]
    fn value<L: Lane>(&self, i: usize, neighbours: &[u32]) -> Vec4 {
        let (ctx, predicted) = (self.ctx, self.predicted);
        let k = &ctx.kernels;
        let lanes = LaneKernels::<L>::new(k);
        let gradient_scale = L::splat(ctx.mass / ctx.rest_density);
        let p = predicted[i];
        let (mut density, mut sum_squares) = (L::ZERO, L::ZERO);
        let (mut gx, mut gy, mut gz) = (L::ZERO, L::ZERO, L::ZERO);
        for group in neighbours.chunks(L::WIDTH) {
            let r = lanes.offsets(p, predicted, group);
            density += lanes.poly6(r.r2);
            let f = lanes.spiky_grad_factor(r.r2) * gradient_scale;
            let (ax, ay, az) = (r.x * f, r.y * f, r.z * f);
            gx += ax;
            gy += ay;
            gz += az;
            sum_squares += az.mul_add(az, ax.mul_add(ax, ay * ay));
        }
        let wall = ctx.walls.term(p, k, ctx.rest_density);
        let [density, gx, gy, gz] = L::element_sums(density, gx, gy, gz).to_array();
        let density = ctx.self_density + ctx.mass * density + wall.density;
        let gradient_i = Vec3A::new(gx, gy, gz) + wall.gradient / ctx.rest_density;
        let constraint = (density / ctx.rest_density - 1.0).max(0.0);
        let denominator = sum_squares.element_sum() + gradient_i.length_squared() + ctx.relaxation;
        p.extend(-constraint / denominator)
    }
}

/// Computes the corrected positions (eq. 11), clamped to `max_correction` and into the
/// container, from the predicted positions with their lambdas (the lambda pass's output);
/// writes them to `out`.
pub(crate) fn corrected_positions(
    ctx: &Context,
    with_lambdas: &[Vec4],
    ids: &[u32],
    lists: &NeighbourLists,
    out: &mut [Vec3A],
) {
    let kernel = Corrections {
        ctx,
        with_lambdas,
        ids,
    };
    map_particles(ctx.simd, out, lists, &kernel);
}

struct Corrections<'a> {
    ctx: &'a Context<'a>,
    /// Predicted positions, m, with lambda as the fourth component.
    with_lambdas: &'a [Vec4],
    ids: &'a [u32],
}

impl ParticleKernel for Corrections<'_> {
    type Value = Vec3A;

    #[inline(always)]
    fn value<L: Lane>(&self, i: usize, neighbours: &[u32]) -> Vec3A {
        let (ctx, with_lambdas) = (self.ctx, self.with_lambdas);
        let k = &ctx.kernels;
        let lanes = LaneKernels::<L>::new(k);
        let scale = ctx.mass / ctx.rest_density;
        let s_corr_k = L::splat(-ctx.s_corr_k);
        let inverse_w_delta_q = L::splat(ctx.inverse_w_delta_q);
        let with_s_corr = ctx.s_corr_k > 0.0;
        let own = with_lambdas[i];
        let (p, lambda) = (Vec3A::from(own.truncate()), own.w);
        let lambda_i = L::splat(lambda);
        // Padding lanes: a point outside the kernel, with lambda 0.
        let padding = lanes.padding(p).extend(0.0);
        let (mut dx, mut dy, mut dz) = (L::ZERO, L::ZERO, L::ZERO);
        for group in neighbours.chunks(L::WIDTH) {
            let [qx, qy, qz, lambda_j] = gather_rows::<L>(with_lambdas, group, padding);
            let r = lanes.offsets_to(p, qx, qy, qz);
            let mut weight = lambda_i + lambda_j;
            if with_s_corr {
                let ratio = lanes.poly6(r.r2) * inverse_w_delta_q;
                weight = s_corr_k.mul_add(powi_lanes(ratio, ctx.s_corr_n), weight);
            }
            let f = lanes.spiky_grad_factor(r.r2) * weight;
            dx = r.x.mul_add(f, dx);
            dy = r.y.mul_add(f, dy);
            dz = r.z.mul_add(f, dz);
        }
        let mut delta = L::element_sums3(dx, dy, dz) * scale;
        // The walls carry no constraint of their own: only this particle's lambda acts. (A
        // mirrored lambda, 2 lambda_i, balances the fluid's push exactly but was measured to
        // pump energy into the layers next to the walls: a settled column boiled at 0.7 m/s
        // rms instead of 0.1. The price of lambda_i alone: outer layers settle about a
        // quarter spacing closer to the walls than on the lattice.)
        let wall = ctx.walls.term(p, k, ctx.rest_density);
        delta += wall.gradient * (lambda / ctx.rest_density);
        let length = delta.length();
        if length > ctx.max_correction {
            delta *= ctx.max_correction / length;
        }
        ctx.walls.clamp(p + delta, self.ids[i])
    }
}

/// x^n per lane for a small positive n, by repeated squaring.
///
/// The exponents up to 4 (the default) are written out: the same products as the loop, so
/// the same bits, without the loop's branches and its chain of dependent multiplies, which
/// took a third of the correction pass's time in a profile of the dam break.
#[inline(always)]
fn powi_lanes<L: Lane>(x: L, n: i32) -> L {
    match n {
        1 => return x,
        2 => return x * x,
        3 => return x * (x * x),
        4 => {
            let square = x * x;
            return square * square;
        }
        _ => {}
    }
    let (mut base, mut n, mut result) = (x, n, L::ONE);
    while n > 0 {
        if n & 1 == 1 {
            result *= base;
        }
        base *= base;
        n >>= 1;
    }
    result
}
