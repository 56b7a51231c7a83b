//! The viscous drag of a wall: what the implicit viscosity solve (`viscosity`) would sum over
//! the fluid at rest behind a planar wall, integrated once over the half-space and tabulated.
//!
//! The solve's Laplacian (Weiler et al. 2018) couples particles i and j through the 3 x 3 block
//! `-10 V f(r) / (r² + 0.01 h²) r r^T` (`laplacian`), where `grad W_ij = f(r) r` (spiky). A wall is treated as
//! a half-space of fluid at rest spacing moving with the wall (here: not moving), as the density
//! wall term treats it. Summed over that half-space, the block is diagonal in the wall's frame:
//! one value for the two directions along the wall (shear: this is the no-slip drag) and one
//! across it. Both depend on the distance only, so they are integrated numerically once, in
//! units of h (the integrals scale as 1 / h²), and interpolated.

use std::sync::OnceLock;

use super::laplacian::{layer_couplings, LAPLACIAN_EPSILON, LAPLACIAN_FACTOR};

/// Table entries over distances [0, h].
const ENTRIES: usize = 129;

/// Half-space integrals of `-f(r) / (r² + eps h²) x x^T` over the fluid behind a plane at
/// distance `d` (in units of h) from the particle, times h², dimensionless.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct WallShear {
    /// Each of the two directions along the wall.
    pub along: f32,
    /// The direction across the wall.
    pub across: f32,
}

struct Table {
    along: [f32; ENTRIES],
    across: [f32; ENTRIES],
}

/// The integrals at distance `d` (in units of h, clamped to [0, 1]; 0 beyond 1) from the wall's
/// virtual fluid, times h². Linear interpolation in a table of 129 entries.
pub(crate) fn wall_shear(d: f32) -> WallShear {
    if d >= 1.0 {
        return WallShear::default();
    }
    let table = TABLE.get_or_init(integrate);
    let x = d.max(0.0) * (ENTRIES - 1) as f32;
    let i = (x as usize).min(ENTRIES - 2);
    let t = x - i as f32;
    WallShear {
        along: table.along[i] + (table.along[i + 1] - table.along[i]) * t,
        across: table.across[i] + (table.across[i + 1] - table.across[i]) * t,
    }
}

static TABLE: OnceLock<Table> = OnceLock::new();

/// The table [`wall_shear`] interpolates, as (along, across) pairs at distances `k / 128` h,
/// for a solver outside this crate that must interpolate the same values.
pub(crate) fn wall_shear_table() -> Vec<[f32; 2]> {
    let table = TABLE.get_or_init(integrate);
    table
        .along
        .iter()
        .zip(&table.across)
        .map(|(&along, &across)| [along, across])
        .collect()
}

/// Midpoint quadrature in cylindrical coordinates about the wall normal through the particle:
/// z from d to 1 (depth behind the particle, along the normal), rho from 0 to sqrt(1 - z²).
/// The integrand in units of h: -f r_a r_b / (r² + eps) with f = -(45 / pi) (1 - u)² / u.
/// Along the wall the angular average of x² is rho² / 2 (times 2 pi rho d rho); across it, z².
fn integrate() -> Table {
    const STEPS: usize = 200;
    let mut table = Table {
        along: [0.0; ENTRIES],
        across: [0.0; ENTRIES],
    };
    for (entry, d) in (0..ENTRIES).map(|e| (e, e as f64 / (ENTRIES - 1) as f64)) {
        let (mut along, mut across) = (0.0f64, 0.0f64);
        let dz = (1.0 - d) / STEPS as f64;
        for a in 0..STEPS {
            let z = d + (a as f64 + 0.5) * dz;
            let reach = (1.0 - z * z).max(0.0).sqrt();
            let drho = reach / STEPS as f64;
            for b in 0..STEPS {
                let rho = (b as f64 + 0.5) * drho;
                let u = (rho * rho + z * z).sqrt();
                if u >= 1.0 {
                    continue;
                }
                let g = 45.0 / std::f64::consts::PI * (1.0 - u).powi(2)
                    / (u * (u * u + f64::from(LAPLACIAN_EPSILON)));
                let ring = 2.0 * std::f64::consts::PI * rho * drho * dz;
                along += g * 0.5 * rho * rho * ring;
                across += g * z * z * ring;
            }
        }
        table.along[entry] = along as f32;
        table.across[entry] = across as f32;
    }
    table
}

/// How far behind the wall plane the walls' virtual fluid must start, m, so that the viscosity
/// solve's no-slip plane is the wall plane itself.
///
/// A steady shear flow u = (y - y_0) along a wall, on a cubic lattice at rest spacing whose
/// first layer is half a spacing from the wall, is found from the discrete equations of the
/// solve (pair sums by layer, the walls' [`wall_shear`] term); its straight part far from the
/// wall extrapolates to zero at y_0. With the virtual fluid starting at the plane, y_0 is a
/// third of a spacing behind it at h = 2 spacings: a slip of that length, which lets a film a
/// few particles thick flow measurably faster than a no-slip one. The offset is found by
/// bisection so that y_0 = 0, in the way `walls::lattice_offset` is found for the density.
pub(crate) fn no_slip_offset(spacing: f32, h: f32, lattice_correction: f32) -> f32 {
    let ratio = f64::from(h / spacing);
    let reach = ratio.ceil() as i32;
    // Coupling of a layer with the layer `dm` above it, corrected as the solve's pairs are.
    let coupling: Vec<f64> = layer_couplings(ratio)
        .into_iter()
        .map(|c| c * f64::from(lattice_correction))
        .collect();
    let plane_of = |offset: f64| -> f64 {
        let layers = (6 * reach + 8) as usize;
        let fixed = reach as usize;
        let n = layers - fixed;
        let height = |k: usize| k as f64 + 0.5;
        let mut a = vec![vec![0.0f64; n]; n];
        let mut b = vec![0.0f64; n];
        for k in 0..n {
            let wall = wall_shear(((height(k) + offset) / ratio) as f32).along;
            a[k][k] += f64::from(LAPLACIAN_FACTOR) * f64::from(wall) / (ratio * ratio);
            for (index, &c) in coupling.iter().enumerate() {
                let m = k as i64 + index as i64 - i64::from(reach);
                if m < 0 || m as usize == k {
                    continue;
                }
                a[k][k] += c;
                let m = m as usize;
                if m < n {
                    a[k][m] -= c;
                } else {
                    // The layers on top are held on the line u = y.
                    b[k] += c * height(m);
                }
            }
        }
        let u = solve_dense(a, b);
        // The straight part: two layers past the wall's reach, below the held ones.
        let (lower, upper) = (fixed + 2, n - fixed - 1);
        let slope = (u[upper] - u[lower]) / (height(upper) - height(lower));
        height(lower) - u[lower] / slope
    };
    // The no-slip plane moves toward the fluid as the virtual fluid comes closer; the first
    // layer must stay in front of it (offset > -0.5).
    let (mut lo, mut hi) = (-0.49f64, ratio);
    if plane_of(lo) <= 0.0 {
        return (lo * f64::from(spacing)) as f32;
    }
    if plane_of(hi) >= 0.0 {
        return (hi * f64::from(spacing)) as f32;
    }
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if plane_of(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (0.5 * (lo + hi) * f64::from(spacing)) as f32
}

/// Gaussian elimination without pivoting (the matrix is diagonally dominant).
fn solve_dense(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for col in 0..n {
        let (upper, lower) = a.split_at_mut(col + 1);
        let pivot = &upper[col];
        for (offset, row) in lower.iter_mut().enumerate() {
            let factor = row[col] / pivot[col];
            if factor == 0.0 {
                continue;
            }
            for (target, &source) in row[col..].iter_mut().zip(&pivot[col..]) {
                *target -= factor * source;
            }
            b[col + 1 + offset] -= factor * b[col];
        }
    }
    let mut x = vec![0.0; n];
    for row in (0..n).rev() {
        let tail: f64 = (row + 1..n).map(|k| a[row][k] * x[k]).sum();
        x[row] = (b[row] - tail) / a[row][row];
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_no_slip_offset_puts_the_virtual_fluid_in_front_of_the_plane_at_two_spacings() {
        // Without an offset the plane of zero velocity is a third of a spacing behind the
        // wall; the offset found brings the virtual fluid forward, less than half a spacing.
        let offset = no_slip_offset(0.05, 0.1, 1.528) / 0.05;
        assert!(offset < -0.05 && offset > -0.49, "{offset} spacings");
    }

    /// The same integral over the whole kernel ball, isotropic: one third of the trace.
    fn full_space_component() -> f64 {
        // (45 / pi) * (1/3) * int_0^1 (1 - u)² / (u (u² + eps)) u² 4 pi u² du.
        let steps = 200_000;
        let du = 1.0 / steps as f64;
        let eps = f64::from(LAPLACIAN_EPSILON);
        (0..steps)
            .map(|k| {
                let u = (k as f64 + 0.5) * du;
                60.0 * (1.0 - u).powi(2) * u.powi(3) / (u * u + eps) * du
            })
            .sum()
    }

    #[test]
    fn a_wall_at_the_particle_covers_half_the_ball_and_nothing_beyond_h() {
        let full = full_space_component();
        // Without the regulariser the full-space value is exactly 5.
        assert!(full > 4.0 && full < 5.0, "{full}");
        let at_wall = wall_shear(0.0);
        for (name, value) in [("along", at_wall.along), ("across", at_wall.across)] {
            let relative = (f64::from(value) - full / 2.0).abs() / (full / 2.0);
            assert!(relative < 0.01, "{name}: {value} against {}", full / 2.0);
        }
        assert_eq!(wall_shear(1.0), WallShear::default());
        assert_eq!(wall_shear(3.0), WallShear::default());
        // Monotonic: the farther the wall, the less it drags.
        let mut last = wall_shear(0.0);
        for k in 1..=20 {
            let now = wall_shear(k as f32 / 20.0);
            assert!(
                now.along <= last.along && now.across <= last.across,
                "at {k}/20"
            );
            last = now;
        }
    }
}
