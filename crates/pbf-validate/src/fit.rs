//! Least-squares fits of power laws y = a x^b, in log-log space.

/// A fitted power law y = `prefactor` x^`exponent`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PowerLaw {
    /// a, in the units of y per unit of x^b.
    pub prefactor: f64,
    /// b, dimensionless.
    pub exponent: f64,
}

/// The least-squares line through (ln x, ln y): exponent and prefactor both free. `None` with
/// fewer than two points, a non-positive value, or all x equal.
pub fn power_law(points: &[(f64, f64)]) -> Option<PowerLaw> {
    if points.len() < 2 || points.iter().any(|&(x, y)| x <= 0.0 || y <= 0.0) {
        return None;
    }
    let n = points.len() as f64;
    let (mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0);
    for &(x, y) in points {
        let (lx, ly) = (x.ln(), y.ln());
        sx += lx;
        sy += ly;
        sxx += lx * lx;
        sxy += lx * ly;
    }
    let spread = n * sxx - sx * sx;
    if spread <= f64::EPSILON * n * sxx.abs().max(1.0) {
        return None;
    }
    let exponent = (n * sxy - sx * sy) / spread;
    let intercept = (sy - exponent * sx) / n;
    Some(PowerLaw {
        prefactor: intercept.exp(),
        exponent,
    })
}

/// The least-squares prefactor a of y = a x^`exponent` with the exponent fixed: the geometric
/// mean of y / x^exponent. `None` when empty or a value is not positive.
pub fn prefactor_at(points: &[(f64, f64)], exponent: f64) -> Option<f64> {
    if points.is_empty() || points.iter().any(|&(x, y)| x <= 0.0 || y <= 0.0) {
        return None;
    }
    let mean = points
        .iter()
        .map(|&(x, y)| y.ln() - exponent * x.ln())
        .sum::<f64>()
        / points.len() as f64;
    Some(mean.exp())
}

/// A power law in time measured from a fitted origin: y = a (x - origin)^b.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ShiftedPowerLaw {
    /// The law, in x - origin.
    pub law: PowerLaw,
    /// The fitted origin, in the units of x.
    pub origin: f64,
}

/// The least-squares power law in `x - origin`, the origin free in `[lowest, below the first
/// x)`: a scan of 2000 origins, each with its log-log line (its exponent free, or held at
/// `exponent`), keeping the smallest residual. `None` when no origin gives a fit.
pub fn shifted_power_law(
    points: &[(f64, f64)],
    lowest: f64,
    exponent: Option<f64>,
) -> Option<ShiftedPowerLaw> {
    let first = points.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    if !first.is_finite() || lowest >= first {
        return None;
    }
    const SCAN: usize = 2000;
    let mut best: Option<(f64, ShiftedPowerLaw)> = None;
    let mut shifted = Vec::with_capacity(points.len());
    for k in 0..SCAN {
        // Up to (not at) the first x, where the logarithm is undefined.
        let origin = lowest + (first - lowest) * k as f64 / SCAN as f64;
        shifted.clear();
        shifted.extend(points.iter().map(|&(x, y)| (x - origin, y)));
        let law = match exponent {
            None => power_law(&shifted),
            Some(b) => prefactor_at(&shifted, b).map(|prefactor| PowerLaw {
                prefactor,
                exponent: b,
            }),
        };
        let Some(law) = law else {
            continue;
        };
        let residual: f64 = shifted
            .iter()
            .map(|&(x, y)| (y.ln() - law.prefactor.ln() - law.exponent * x.ln()).powi(2))
            .sum();
        if best.as_ref().is_none_or(|(r, _)| residual < *r) {
            best = Some((residual, ShiftedPowerLaw { law, origin }));
        }
    }
    best.map(|(_, fit)| fit)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_an_exact_power_law_and_refuses_degenerate_input() {
        let points: Vec<(f64, f64)> = (1..20)
            .map(|k| {
                let x = k as f64 * 0.5;
                (x, 0.3 * x.powf(0.125))
            })
            .collect();
        let law = power_law(&points).unwrap();
        assert!((law.exponent - 0.125).abs() < 1e-12, "{law:?}");
        assert!((law.prefactor - 0.3).abs() < 1e-12, "{law:?}");
        assert!((prefactor_at(&points, 0.125).unwrap() - 0.3).abs() < 1e-12);
        assert_eq!(power_law(&points[..1]), None);
        assert_eq!(power_law(&[(1.0, 1.0), (1.0, 2.0)]), None);
        assert_eq!(power_law(&[(1.0, 1.0), (2.0, -1.0)]), None);
        assert_eq!(prefactor_at(&[], 0.125), None);
        // The same law with its clock started 0.7 before x = 0.
        let late: Vec<(f64, f64)> = points.iter().map(|&(x, y)| (x - 0.7, y)).collect();
        let shifted = shifted_power_law(&late, -5.0, None).unwrap();
        assert!((shifted.origin + 0.7).abs() < 0.01, "{shifted:?}");
        assert!((shifted.law.exponent - 0.125).abs() < 2e-3, "{shifted:?}");
        let held = shifted_power_law(&late, -5.0, Some(0.125)).unwrap();
        assert!((held.origin + 0.7).abs() < 0.01 && (held.law.prefactor - 0.3).abs() < 1e-3);
    }
}
