//! The statistics of a step, from the sums the GPU's statistics passes left
//! (`stats_partial` and `stats_total` in `shaders/step.wgsl`), made as the CPU world makes its
//! own (`World::measure` in pbf-sim): the same quantities, the same divergence rules.

use pbf_sim::{SimParams, StageTimes, StepStats, WorldStatus};

/// The statistics passes' twelve words (`STAT_LANES`), as read back: three lanes of four.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Totals {
    /// Sums of |v|² (m²/s²), of the signed density error, of the compression (its positive
    /// part), and of tr(c) - 3.
    pub sums: [f32; 4],
    /// Particles with a non-finite position or velocity, particles outside the container
    /// (those included), neighbour entries; the fourth is unused.
    pub counts: [f32; 4],
    /// The largest |v|² and compression over the particles whose values are finite; the rest
    /// unused.
    pub maxima: [f32; 4],
}

impl Totals {
    /// From the twelve words in the order the shader writes them.
    pub fn from_words(words: &[f32]) -> Self {
        let lane = |k: usize| -> [f32; 4] { std::array::from_fn(|j| words[4 * k + j]) };
        Self {
            sums: lane(0),
            counts: lane(1),
            maxima: lane(2),
        }
    }
}

/// A step's state, as the GPU summed it.
pub(crate) struct State<'a> {
    pub params: &'a SimParams,
    /// Particles in the world.
    pub particles: usize,
    pub totals: Totals,
    /// Whether some particle follows the conformation model (the stretch sum means nothing
    /// otherwise).
    pub viscoelastic: bool,
    pub step: u64,
    pub time: f64,
}

/// The statistics of `state`, with the stage times `stage_ms`.
pub(crate) fn measure(state: &State, stage_ms: StageTimes) -> StepStats {
    let n = state.particles;
    let Totals {
        sums,
        counts,
        maxima,
    } = state.totals;
    let [kinetic, signed, compression, stretched] = sums.map(f64::from);
    let [non_finite, outside, neighbours, _] = counts.map(|c| c as usize);
    let count = n.max(1) as f64;
    let status = if non_finite > 0 {
        WorldStatus::Diverged {
            reason: format!(
                "{non_finite} particles have a non-finite position or velocity (the time step may be too long for this speed)"
            ),
            step: state.step,
        }
    } else if outside > 0 {
        WorldStatus::Diverged {
            reason: format!("{outside} particles escaped the container"),
            step: state.step,
        }
    } else {
        WorldStatus::Running
    };
    StepStats {
        step: state.step,
        time: state.time,
        particles: n,
        mean_compression: compression / count,
        max_compression: f64::from(maxima[1]).max(0.0),
        mean_density_error: signed / count,
        kinetic_energy: 0.5 * f64::from(state.params.particle_mass()) * kinetic,
        max_speed: f64::from(maxima[0]).sqrt(),
        outside: outside.max(non_finite),
        mean_neighbours: neighbours as f64 / count,
        viscosity_iterations: 0,
        viscosity_residual: 0.0,
        mean_stretch: if state.viscoelastic {
            stretched / count
        } else {
            0.0
        },
        stage_ms,
        status,
    }
}
