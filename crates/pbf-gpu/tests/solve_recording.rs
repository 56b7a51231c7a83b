//! The viscosity solve's recorded iterations: the adaptive budget records about what the last
//! steps needed instead of all `viscosity_max_iterations`, and a step whose solve outruns it is
//! stepped again from its start with all of them. Either way the world must be the one that
//! recording every iteration gives, bit for bit (on lavapipe in CI, as the other GPU tests).

use std::sync::Arc;

use glam::Vec3A;
use pbf_gpu::{GpuWorld, SolveRecording};
use pbf_sim::{Emitter, Limits, Preset, Simulation, World, WorldStatus};

mod common;

use common::{bits, gpu};

/// A block of honey stirred at random (each particle its own velocity, up to 0.3 m/s), and a
/// nozzle above it pouring into it: the first step's solve needs far more iterations than the
/// first budget, so that step is stepped again (its discs poured again, with the same ids),
/// and the budget follows. Every step, the adaptive world is the one that records all
/// iterations. Its particles are read back on even steps only, so that the step redone is
/// redone from the GPU's own backups, and a frame nobody read changes nothing.
#[test]
fn the_adaptive_budget_steps_a_cut_step_again_and_gives_the_bits_of_recording_all() {
    let gpu = gpu();
    let (mut scene, mut params) = Preset::HoneyDrop.build(Some(1000)).unwrap();
    let (low, high) = (scene.container.min, scene.container.max);
    let spacing = params.particle_spacing;
    scene.emitters.push(Emitter {
        position: [
            0.5 * (low[0] + high[0]),
            high[1] - 4.0 * spacing,
            0.5 * (low[2] + high[2]),
        ],
        direction: [0.0, -1.0, 0.0],
        radius: 2.0 * spacing,
        speed: 0.5,
        rate: None,
        max_particles: 300,
        start_time: 0.0,
        tube_length: 0.0,
    });
    // A stiffer honey solved tighter: many iterations for the first step.
    params.viscosity = 2000.0;
    params.viscosity_tolerance = 1e-5;
    let limits = Limits::default();
    let built = World::new(scene.clone(), params.clone(), &limits).unwrap();
    let stirred: Vec<Vec3A> = (0..built.particle_count())
        .map(|i| {
            let t = i as f32;
            Vec3A::new((t * 0.71).sin(), (t * 1.37).cos(), (t * 2.13).sin()) * 0.3
        })
        .collect();
    let world =
        World::with_particles(scene, params, built.positions().to_vec(), stirred, &limits).unwrap();
    let mut adaptive = GpuWorld::from_world(Arc::clone(&gpu), &world).unwrap();
    let mut all = GpuWorld::from_world(gpu, &world).unwrap();
    all.set_solve_recording(SolveRecording::All);
    let mut most = 0;
    for step in 1..=4 {
        let (a, b) = (adaptive.step().clone(), all.step().clone());
        assert_eq!(a.status, WorldStatus::Running, "step {step}");
        if step % 2 == 0 {
            assert!(
                adaptive.ids() == all.ids()
                    && bits(adaptive.positions()) == bits(all.positions())
                    && bits(adaptive.velocities()) == bits(all.velocities()),
                "step {step}: the adaptive recording differs from recording all"
            );
        }
        // The statistics the GPU summed, of the same bits.
        assert_eq!(a.kinetic_energy, b.kinetic_energy, "step {step}");
        assert_eq!(a.mean_density_error, b.mean_density_error, "step {step}");
        assert_eq!(a.max_speed, b.max_speed, "step {step}");
        assert_eq!(a.mean_neighbours, b.mean_neighbours, "step {step}");
        assert_eq!(
            a.viscosity_iterations, b.viscosity_iterations,
            "step {step}"
        );
        assert_eq!(a.viscosity_residual, b.viscosity_residual, "step {step}");
        assert_eq!(a.particles, b.particles, "step {step}: poured");
        most = most.max(a.viscosity_iterations);
        assert_eq!(all.steps_redone(), 0);
    }
    assert!(
        adaptive.positions().len() > built.particle_count(),
        "nothing poured"
    );
    assert_eq!(
        adaptive.frames_read(),
        2,
        "read back after steps 2 and 4 only, once each"
    );
    eprintln!(
        "stirred honey 1k: {} steps redone; at most {most} CG iterations in a step",
        adaptive.steps_redone()
    );
    assert_eq!(
        adaptive.steps_redone(),
        1,
        "the first step outruns its budget, then the budget follows (at most {most} \
         iterations in a step)"
    );
}
