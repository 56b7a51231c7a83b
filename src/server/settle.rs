//! When a session counts as settled, for `loop_when_settled`: its motion has died down for a
//! while, so a demo can start again and a page opened at any time shows honey falling.
//!
//! "Settled" is measured on the root-mean-square speed, sqrt(2 E_k / (N m)), against a speed
//! of the scene's own scale, sqrt(g x spacing): a settled PBF fluid never reaches zero (its
//! constraint jitters the particles by a fraction of a spacing per second), and that floor
//! scales with the spacing. The honey drop (spacing 5 cm, sqrt(g s) = 0.70 m/s) falls at
//! 2.8 m/s rms at 0.5 s, spreads at 6 cm/s at 2 s, and holds a floor of 0.87 cm/s (1.2 % of
//! sqrt(g s)) from 8 s on (`run --scene honey_drop --record`, the /stats topic).

use pbf_sim::{SimParams, StepStats};

/// The rms speed below which a world counts as still, as a fraction of sqrt(g x spacing):
/// 2 %, above the settled honey drop's floor of 1.2 %, below its spreading (9 % at 2 s).
pub const SETTLED_SPEED_FRACTION: f64 = 0.02;

/// Simulated seconds the world must stay still before it counts as settled.
pub const SETTLED_FOR_S: f64 = 3.0;

/// Watches a world's steps for the moment it has been still for [`SETTLED_FOR_S`].
#[derive(Debug, Default)]
pub struct SettleWatch {
    /// Simulated time (s) since which the world has been still; none while it moves.
    still_since: Option<f64>,
}

impl SettleWatch {
    /// Takes one step's statistics; true once the world has been still for
    /// [`SETTLED_FOR_S`] simulated seconds without a break.
    pub fn observe(&mut self, stats: &StepStats, params: &SimParams) -> bool {
        if !is_still(stats, params) {
            self.still_since = None;
            return false;
        }
        let since = *self.still_since.get_or_insert(stats.time);
        stats.time - since >= SETTLED_FOR_S
    }

    /// Forgets what it saw (after a restart, or when the option is switched on).
    pub fn clear(&mut self) {
        self.still_since = None;
    }
}

/// The rms speed of the particles, m/s (0 for an empty world).
pub fn rms_speed(stats: &StepStats, params: &SimParams) -> f64 {
    let mass = stats.particles as f64 * f64::from(params.particle_mass());
    if mass > 0.0 {
        (2.0 * stats.kinetic_energy / mass).max(0.0).sqrt()
    } else {
        0.0
    }
}

/// Whether the world moves slower than [`SETTLED_SPEED_FRACTION`] of its own speed scale. An
/// empty world (an emitter that has not begun) is not still: it has not started.
fn is_still(stats: &StepStats, params: &SimParams) -> bool {
    let gravity = params
        .gravity
        .iter()
        .map(|g| f64::from(*g).powi(2))
        .sum::<f64>()
        .sqrt();
    // A world without gravity is measured on the scale of one under standard gravity.
    let gravity = if gravity > 1e-6 { gravity } else { 9.81 };
    let scale = (gravity * f64::from(params.particle_spacing)).sqrt();
    stats.particles > 0 && rms_speed(stats, params) < SETTLED_SPEED_FRACTION * scale
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(time: f64, rms: f64, params: &SimParams) -> StepStats {
        let particles = 100;
        let mass = particles as f64 * f64::from(params.particle_mass());
        StepStats {
            time,
            particles,
            kinetic_energy: 0.5 * mass * rms * rms,
            ..StepStats::default()
        }
    }

    #[test]
    fn settles_only_after_staying_still_long_enough() {
        let params = SimParams::default();
        let scale = (9.81f64 * f64::from(params.particle_spacing)).sqrt();
        let slow = 0.5 * SETTLED_SPEED_FRACTION * scale;
        let fast = 2.0 * SETTLED_SPEED_FRACTION * scale;
        let mut watch = SettleWatch::default();
        assert!(!watch.observe(&stats(0.0, slow, &params), &params));
        assert!(!watch.observe(&stats(2.9, slow, &params), &params));
        // A burst of motion starts the count again.
        assert!(!watch.observe(&stats(3.1, fast, &params), &params));
        assert!(!watch.observe(&stats(5.0, slow, &params), &params));
        assert!(!watch.observe(&stats(7.9, slow, &params), &params));
        assert!(watch.observe(&stats(8.0, slow, &params), &params));
        let empty = StepStats {
            time: 10.0,
            ..StepStats::default()
        };
        assert!(!watch.observe(&empty, &params));
    }
}
