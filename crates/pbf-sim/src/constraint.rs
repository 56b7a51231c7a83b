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
use super::lanes::{gather_rows, Lane, LaneKernels, MAX_WIDTH};
use super::neighbours::NeighbourLists;
use super::parallel::{map_summing, SummingKernel};

/// Computes lambda (eq. 8) for every particle from the predicted positions; writes each
/// particle's position with its lambda as the fourth component to `out`.
pub(crate) fn lambdas(
    ctx: &Context,
    predicted: &[Vec3A],
    lists: &NeighbourLists,
    out: &mut [Vec4],
) {
    map_summing(ctx.simd, out, lists, &Lambdas { ctx, predicted });
}

struct Lambdas<'a> {
    ctx: &'a Context<'a>,
    predicted: &'a [Vec3A],
}

impl SummingKernel<5> for Lambdas<'_> {
    type Value = Vec4;

    /// The sums of poly6, of grad_j C_i and of |grad_j C_i|² over the neighbours.
    #[inline(always)]
    fn sums<L: Lane>(&self, i: usize, neighbours: &[u32]) -> [L; 5] {
        let (ctx, predicted) = (self.ctx, self.predicted);
        let lanes = LaneKernels::<L>::new(&ctx.kernels);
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
        [density, gx, gy, gz, sum_squares]
    }

    /// Lambda (eq. 8) of each particle, with the walls' density and gradient added.
    #[inline(always)]
    fn finish<L: Lane>(&self, first: usize, sums: &[L; 5], out: &mut [Vec4]) {
        let (ctx, predicted) = (self.ctx, &self.predicted[first..first + out.len()]);
        let [density, gx, gy, gz, sum_squares] = *sums;
        let walls = WallLanes::<L>::of(ctx, predicted);
        let rest_density = L::splat(ctx.rest_density);
        let density = (L::splat(ctx.mass) * density + L::splat(ctx.self_density)) + walls.density;
        let (gx, gy, gz) = (
            gx + walls.gx / rest_density,
            gy + walls.gy / rest_density,
            gz + walls.gz / rest_density,
        );
        let constraint = (density / rest_density - L::ONE).max(L::ZERO);
        let denominator =
            sum_squares + gz.mul_add(gz, gx.mul_add(gx, gy * gy)) + L::splat(ctx.relaxation);
        let mut lambdas = [0.0f32; MAX_WIDTH];
        // Over-relaxed Jacobi: omega 1 multiplies by one, exactly (the report's bits).
        (-constraint / denominator * L::splat(ctx.over_relaxation)).store(&mut lambdas);
        for ((slot, &p), &lambda) in out.iter_mut().zip(predicted).zip(&lambdas) {
            *slot = p.extend(lambda);
        }
    }
}

/// The walls' density and gradient (see `Walls::term`) of a lane's width of particles, by
/// component; zeros for the particles farther than h from every wall, and past the block.
struct WallLanes<L> {
    density: L,
    gx: L,
    gy: L,
    gz: L,
}

impl<L: Lane> WallLanes<L> {
    #[inline(always)]
    fn of(ctx: &Context, points: &[Vec3A]) -> Self {
        let mut columns = [[0.0f32; MAX_WIDTH]; 4];
        for (k, &p) in points.iter().enumerate() {
            let wall = ctx.walls.term(p, &ctx.kernels, ctx.rest_density);
            columns[0][k] = wall.density;
            columns[1][k] = wall.gradient.x;
            columns[2][k] = wall.gradient.y;
            columns[3][k] = wall.gradient.z;
        }
        Self {
            density: L::load(&columns[0]),
            gx: L::load(&columns[1]),
            gy: L::load(&columns[2]),
            gz: L::load(&columns[3]),
        }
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
    map_summing(ctx.simd, out, lists, &kernel);
}

struct Corrections<'a> {
    ctx: &'a Context<'a>,
    /// Predicted positions, m, with lambda as the fourth component.
    with_lambdas: &'a [Vec4],
    ids: &'a [u32],
}

impl SummingKernel<3> for Corrections<'_> {
    type Value = Vec3A;

    /// The sums of (lambda_i + lambda_j + s_corr) grad W over the neighbours, by component.
    #[inline(always)]
    fn sums<L: Lane>(&self, i: usize, neighbours: &[u32]) -> [L; 3] {
        let (ctx, with_lambdas) = (self.ctx, self.with_lambdas);
        let lanes = LaneKernels::<L>::new(&ctx.kernels);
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
        [dx, dy, dz]
    }

    /// Each particle's correction (eq. 11), the walls' push added, clamped to
    /// `max_correction`, and its corrected position clamped into the container.
    #[inline(always)]
    fn finish<L: Lane>(&self, first: usize, sums: &[L; 3], out: &mut [Vec3A]) {
        let ctx = self.ctx;
        let own = &self.with_lambdas[first..first + out.len()];
        let mut points = [Vec3A::ZERO; MAX_WIDTH];
        let mut lambdas = [0.0f32; MAX_WIDTH];
        for (k, row) in own.iter().enumerate() {
            points[k] = Vec3A::from(row.truncate());
            lambdas[k] = row.w;
        }
        let walls = WallLanes::<L>::of(ctx, &points[..out.len()]);
        let scale = L::splat(ctx.mass / ctx.rest_density);
        // The walls carry no constraint of their own: only this particle's lambda acts. (A
        // mirrored lambda, 2 lambda_i, balances the fluid's push exactly but was measured to
        // pump energy into the layers next to the walls: a settled column boiled at 0.7 m/s
        // rms instead of 0.1. The price of lambda_i alone: outer layers settle about a
        // quarter spacing closer to the walls than on the lattice.)
        let wall_scale = L::load(&lambdas) / L::splat(ctx.rest_density);
        let [dx, dy, dz] = *sums;
        let dx = walls.gx.mul_add(wall_scale, dx * scale);
        let dy = walls.gy.mul_add(wall_scale, dy * scale);
        let dz = walls.gz.mul_add(wall_scale, dz * scale);
        let length = dz.mul_add(dz, dx.mul_add(dx, dy * dy)).sqrt();
        let max_correction = L::splat(ctx.max_correction);
        // Lanes within the bound divide by their length and keep 1.
        let too_long = length.cmpgt(max_correction);
        let shrink = L::select(too_long, max_correction / length, L::ONE);
        let mut columns = [[0.0f32; MAX_WIDTH]; 3];
        (dx * shrink).store(&mut columns[0]);
        (dy * shrink).store(&mut columns[1]);
        (dz * shrink).store(&mut columns[2]);
        let ids = &self.ids[first..first + out.len()];
        for (k, (slot, &id)) in out.iter_mut().zip(ids).enumerate() {
            let delta = Vec3A::new(columns[0][k], columns[1][k], columns[2][k]);
            *slot = ctx.walls.clamp(points[k] + delta, id);
        }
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
