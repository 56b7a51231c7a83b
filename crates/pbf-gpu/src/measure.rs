//! The statistics of a state read back from the GPU, computed as the CPU world computes its
//! own (`World::measure` in pbf-sim): the same sums, the same divergence rules.

use glam::Vec3A;
use pbf_sim::conformation::{stretch, Conformation};
use pbf_sim::scene::Container;
use pbf_sim::{SimParams, StageTimes, StepStats, WorldStatus};

/// A state after a step, as read back.
pub(crate) struct State<'a> {
    pub params: &'a SimParams,
    pub container: &'a Container,
    pub positions: &'a [Vec3A],
    pub velocities: &'a [Vec3A],
    /// One per particle, or empty when there are none yet.
    pub densities: &'a [f32],
    /// One per particle, or empty where no particle follows the conformation model.
    pub conformations: &'a [Conformation],
    /// Neighbour entries summed over the particles.
    pub neighbours: u64,
    pub step: u64,
    pub time: f64,
}

/// The statistics of `state`, with the stage times `stage_ms`.
pub(crate) fn measure(state: &State, stage_ms: StageTimes) -> StepStats {
    let n = state.positions.len();
    let rest_density = state.params.rest_density;
    let have_density = state.densities.len() == n;
    let (mut kinetic, mut max_speed2) = (0.0f64, 0.0f64);
    let (mut non_finite, mut outside) = (0usize, 0usize);
    let (mut signed, mut compression, mut max_compression) = (0.0f64, 0.0f64, 0.0f64);
    for (k, (&x, &v)) in state.positions.iter().zip(state.velocities).enumerate() {
        let speed2 = f64::from(v.length_squared());
        kinetic += speed2;
        max_speed2 = max_speed2.max(speed2);
        if !x.is_finite() || !v.is_finite() {
            non_finite += 1;
        }
        if !state.container.contains(x) {
            outside += 1;
        }
        if have_density {
            let error = f64::from(state.densities[k] / rest_density - 1.0);
            signed += error;
            compression += error.max(0.0);
            max_compression = max_compression.max(error);
        }
    }
    let count = n.max(1) as f64;
    let stretched: f64 = state
        .conformations
        .iter()
        .map(|c| f64::from(stretch(c)))
        .sum();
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
        max_compression: max_compression.max(0.0),
        mean_density_error: signed / count,
        kinetic_energy: 0.5 * f64::from(state.params.particle_mass()) * kinetic,
        max_speed: max_speed2.sqrt(),
        outside: outside.max(non_finite),
        mean_neighbours: state.neighbours as f64 / count,
        viscosity_iterations: 0,
        viscosity_residual: 0.0,
        mean_stretch: stretched / count,
        stage_ms,
        status,
    }
}
