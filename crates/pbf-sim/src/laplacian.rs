//! The viscosity solve's velocity Laplacian as numbers: its constants and its sums over the
//! rest lattice. The implicit solve (`viscosity`), the walls' drag (`wall_shear`) and the
//! container (`walls`) all build on these, so the operator is defined once, here, and this
//! file imports nothing of the solver's.
//!
//! The Laplacian is Weiler et al.'s (2018) SPH form
//!
//! ```text
//! lap v_i = 2 (d + 2) sum_j V_j (v_ij . x_ij) / (|x_ij|² + 0.01 h²) grad W_ij     (d = 3)
//! ```
//!
//! with [`LAPLACIAN_FACTOR`] = 2 (d + 2) and [`LAPLACIAN_EPSILON`] the 0.01. On a lattice at
//! rest spacing the particle sum falls short of the continuous integral (65 % at h = 2
//! spacings, 88 % at 3): [`lattice_correction`] is the factor that makes it exact, built from
//! [`layer_couplings`], the sums layer by layer, which also calibrate the walls' no-slip
//! offset.

/// The Laplacian's factor 2 (d + 2) for d = 3 dimensions.
pub const LAPLACIAN_FACTOR: f32 = 10.0;

/// The regulariser 0.01 h² of the Laplacian's denominator, in units of h².
pub const LAPLACIAN_EPSILON: f32 = 0.01;

/// The pair sum of the Laplacian's x x-block between one site of a cubic lattice and the sites
/// of the layer `dm` spacings above it, for `dm` in `-reach..=reach` (reach = ceil(h / spacing)),
/// in units of spacing 1 and dt nu 1, uncorrected: sum over the layer of 10 (-f(r)) / (r² +
/// eps h²) x², with grad W = f(r) r (spiky) and `ratio` = h / spacing. The lattice correction
/// and the walls' no-slip calibration are both built from these.
pub(crate) fn layer_couplings(ratio: f64) -> Vec<f64> {
    let reach = ratio.ceil() as i32;
    let norm = 45.0 / (std::f64::consts::PI * ratio.powi(6));
    let epsilon = f64::from(LAPLACIAN_EPSILON) * ratio * ratio;
    (-reach..=reach)
        .map(|dm| {
            let mut total = 0.0;
            for i in -reach..=reach {
                for l in -reach..=reach {
                    let r2 = f64::from(i * i + dm * dm + l * l);
                    let r = r2.sqrt();
                    if r2 == 0.0 || r >= ratio {
                        continue;
                    }
                    let minus_f = norm * (ratio - r).powi(2) / r;
                    total +=
                        f64::from(LAPLACIAN_FACTOR) * minus_f / (r2 + epsilon) * f64::from(i * i);
                }
            }
            total
        })
        .collect()
}

/// The factor that makes the pair sum of the Laplacian exact for a shear flow on a cubic
/// lattice at `spacing` (m) with kernels of radius `h` (m): lap v_x of v = (y², 0, 0) is 2, and
/// the sum over the lattice sites around one site gives 2 / factor. About 1.53 at h = 2
/// spacings, 1.13 at 3. Computed once per parameter set (`Walls::new` keeps it).
pub(crate) fn lattice_correction(spacing: f32, h: f32) -> f32 {
    // Site i at the origin, j in layer dm: v_ij = (-dm², 0, 0), so each layer's x x-coupling
    // enters times dm².
    let couplings = layer_couplings(f64::from(h / spacing));
    let reach = (couplings.len() / 2) as i64;
    let sum: f64 = couplings
        .iter()
        .enumerate()
        .map(|(k, c)| c * ((k as i64 - reach) as f64).powi(2))
        .sum();
    if sum > 0.0 {
        (2.0 / sum) as f32
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lattice_correction_matches_the_direct_sums() {
        // Direct sums of the shear response (see the module docs): 1.309 at 2, 1.767 at 3.
        assert!((lattice_correction(0.05, 0.1) - 2.0 / 1.309).abs() < 2e-3);
        assert!((lattice_correction(1.0, 3.0) - 2.0 / 1.767).abs() < 2e-3);
    }
}
