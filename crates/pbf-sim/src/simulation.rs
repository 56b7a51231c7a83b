//! What a simulation offers whoever embeds it, whatever computes its steps: the CPU's
//! [`World`] here, or the GPU backend's world (crate `pbf-gpu`). The server, its stream and its
//! recorder see a world only through this trait, so a backend is chosen once, where the world
//! is built.

use glam::Vec3A;

use super::checkpoint::Interrupted;
use super::conformation::Conformation;
use super::error::SimError;
use super::params::SimParams;
use super::scene::Scene;
use super::stats::{StepStats, WorldStatus};
use super::world::World;

/// A world that steps: the interface the CPU [`World`] and the GPU backend share.
pub trait Simulation: Send {
    /// The backend that computes the steps: `"cpu"` or `"gpu"`.
    fn backend(&self) -> &'static str;

    /// Advances by one step unless `interrupted` answers true first; an interrupted step is
    /// undone (see [`World::step_unless`]). A backend that cannot stop inside a step asks
    /// before it only.
    fn step_unless(
        &mut self,
        interrupted: &(dyn Fn() -> bool + Sync),
    ) -> Result<&StepStats, Interrupted>;

    /// Advances by one step, uninterrupted, and returns its statistics.
    fn step(&mut self) -> &StepStats {
        // Nothing interrupts it, so it cannot fail.
        let _ = self.step_unless(&|| false);
        self.stats()
    }

    /// Replaces the parameters from the next step on, validated; the spacing cannot change.
    fn set_params(&mut self, params: SimParams) -> Result<(), SimError>;

    /// The parameters in force.
    fn params(&self) -> &SimParams;

    /// The scene the world was built from.
    fn scene(&self) -> &Scene;

    /// Particle positions, m, in the world's own order (see [`Simulation::ids`]).
    fn positions(&self) -> &[Vec3A];

    /// Particle velocities, m/s, in the same order.
    fn velocities(&self) -> &[Vec3A];

    /// Stable particle ids, in the same order.
    fn ids(&self) -> &[u32];

    /// Conformation tensors, one per particle in the same order, or none while no particle
    /// follows the conformation model.
    fn conformations(&self) -> &[Conformation];

    /// Statistics of the last step (before the first step: of the initial state).
    fn stats(&self) -> &StepStats;

    /// Steps taken.
    fn step_count(&self) -> u64;

    /// Simulated time, s.
    fn time(&self) -> f64;

    /// Running, or diverged with a reason.
    fn status(&self) -> &WorldStatus {
        &self.stats().status
    }

    /// Particles in the world now.
    fn particle_count(&self) -> usize {
        self.positions().len()
    }
}

impl Simulation for World {
    fn backend(&self) -> &'static str {
        "cpu"
    }

    fn step_unless(
        &mut self,
        interrupted: &(dyn Fn() -> bool + Sync),
    ) -> Result<&StepStats, Interrupted> {
        World::step_unless(self, interrupted)
    }

    fn set_params(&mut self, params: SimParams) -> Result<(), SimError> {
        World::set_params(self, params)
    }

    fn params(&self) -> &SimParams {
        World::params(self)
    }

    fn scene(&self) -> &Scene {
        World::scene(self)
    }

    fn positions(&self) -> &[Vec3A] {
        World::positions(self)
    }

    fn velocities(&self) -> &[Vec3A] {
        World::velocities(self)
    }

    fn ids(&self) -> &[u32] {
        World::ids(self)
    }

    fn conformations(&self) -> &[Conformation] {
        World::conformations(self)
    }

    fn stats(&self) -> &StepStats {
        World::stats(self)
    }

    fn step_count(&self) -> u64 {
        World::step_count(self)
    }

    fn time(&self) -> f64 {
        World::time(self)
    }
}
