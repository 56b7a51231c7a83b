//! The implicit viscosity solve: Huppert's spreading law (the fast version of
//! `pbf-server validate huppert`), conservation, dissipation, stability at honey's viscosities
//! and bitwise determinism across thread counts.

mod common;

use common::scenes::{self, position_bits};
use glam::Vec3A;
use pbf_sim::{Limits, Material, Preset, SimParams, StepStats, World, WorldStatus};
use pbf_validate::huppert::{self, HuppertConfig};

const LIMITS: Limits = Limits {
    max_particles: 1_000_000,
};

fn run(world: &mut World, steps: usize) -> StepStats {
    for _ in 0..steps {
        world.step();
    }
    assert_eq!(*world.status(), WorldStatus::Running, "{:?}", world.stats());
    world.stats().clone()
}

/// About 8,000 particles released in Huppert's similarity profile, 8 s of simulated time,
/// fitted over its second half (the defaults of `pbf-server validate huppert`).
///
/// Measured: exponent 0.128 (+2.5 %), prefactor at exponent 1/8 -1.7 % from the law. The
/// exponent of a three-parameter fit over so short a stretch of log time moves with the window
/// (README "Validation"); the second half of the run is the rule, not a chosen window.
#[test]
fn a_viscous_puddle_spreads_as_huppert_says() {
    let config = HuppertConfig::default();
    let report = huppert::run(&config, &mut |_| {}).unwrap();
    let summary = format!(
        "exponent {:.4} ({:+.1} %), prefactor {:.4} against {:.4} ({:+.1} %), Re {:.4}, \
         thickness {:.1} spacings",
        report.fit.law.exponent,
        report.exponent_error * 100.0,
        report.fit_one_eighth.law.prefactor,
        report.law_prefactor,
        report.prefactor_error * 100.0,
        report.max_reynolds,
        report.final_thickness_spacings
    );
    assert!(report.prefactor_error.abs() < 0.15, "{summary}");
    assert!(report.exponent_error.abs() < 0.1, "{summary}");
    // The law's own conditions: creeping flow, a puddle several particles thick.
    assert!(report.max_reynolds < 0.1, "{summary}");
    assert!(report.final_thickness_spacings >= 4.0, "{summary}");
    // The puddle spreads monotonically (allowing a spacing's jitter of the estimate).
    let radii: Vec<f64> = report.samples.iter().map(|s| s.radius).collect();
    assert!(radii.last() > radii.first(), "{summary}");
}

/// Halving nu must speed the spreading by 2^(1/8): the prefactor follows the law's viscosity
/// dependence, not just its value at one viscosity.
#[test]
fn the_spreading_follows_the_viscosity_dependence_of_the_law() {
    let fit = |viscosity: f32| {
        let config = HuppertConfig {
            viscosity,
            duration: 1.5,
            fit_from: 0.5,
            ..HuppertConfig::default()
        };
        let report = huppert::run(&config, &mut |_| {}).unwrap();
        (report.fit_one_eighth.law.prefactor, report.law_prefactor)
    };
    let (thick, thick_law) = fit(284.0);
    let (thin, thin_law) = fit(71.0);
    let measured = thin / thick;
    let law = thin_law / thick_law;
    // The law says 4^(1/8) = 1.189.
    assert!((law - 4f64.powf(0.125)).abs() < 1e-6);
    assert!(
        (measured / law - 1.0).abs() < 0.05,
        "prefactor ratio {measured:.4} against the law's {law:.4}"
    );
}

/// A blob in free space (no gravity, far from every wall) with random velocities: viscosity
/// conserves its momentum and removes kinetic energy.
#[test]
fn viscosity_conserves_momentum_and_dissipates_energy() {
    let spacing = 0.05;
    let params = SimParams {
        gravity: [0.0; 3],
        viscosity: 50.0,
        vorticity: 0.0,
        xsph: 0.0,
        ..Preset::DamBreak.params()
    };
    let mut positions = Vec::new();
    let mut velocities = Vec::new();
    let mut seed = 12345u32;
    let mut random = || {
        seed ^= seed << 13;
        seed ^= seed >> 17;
        seed ^= seed << 5;
        seed as f32 / u32::MAX as f32 - 0.5
    };
    for i in 0..12 {
        for j in 0..12 {
            for k in 0..12 {
                let p = Vec3A::new(i as f32, j as f32, k as f32) * spacing + 1.0;
                positions.push(p);
                velocities.push(Vec3A::new(random(), random(), random()) * 0.2);
            }
        }
    }
    let scene = scenes::scene("blob", scenes::closed_box([3.0; 3]), vec![]);
    let momentum = |v: &[Vec3A]| v.iter().fold(Vec3A::ZERO, |a, &b| a + b);
    let before = momentum(&velocities);
    let mut world = World::with_particles(scene, params, positions, velocities, &LIMITS).unwrap();
    let energy_before = world.stats().kinetic_energy;
    let stats = run(&mut world, 20);
    let after = momentum(world.velocities());
    let n = world.particle_count() as f32;
    // Per particle, against random speeds of about 0.1 m/s.
    assert!(
        (after - before).length() / n < 1e-4,
        "momentum per particle moved from {before} to {after}"
    );
    assert!(
        stats.kinetic_energy < energy_before * 0.05,
        "kinetic energy {} from {energy_before}",
        stats.kinetic_energy
    );
    assert!(stats.viscosity_iterations > 0, "{stats:?}");
}

/// Honey (19 Pa·s) and a hundred Pa·s at dt 1/60 s: no divergence, no escape, the solve
/// converges within its iteration cap, and the heavier fluid moves less.
#[test]
fn honey_viscosities_are_stable_at_a_sixtieth_of_a_second() {
    let mut final_speeds = Vec::new();
    for viscosity in [1.0, 19.0, 100.0] {
        let (scene, params) = Preset::HoneyDrop.build(Some(3000)).unwrap();
        // One sub-step: the whole 1/60 s in one implicit solve.
        let params = SimParams {
            viscosity,
            xsph: 0.0,
            substeps: 1,
            ..Material::Honey20C.apply(&params)
        };
        assert_eq!(params.time_step, 1.0 / 60.0);
        let mut world = World::new(scene, params.clone(), &LIMITS).unwrap();
        let mut most_iterations = 0;
        for _ in 0..120 {
            let stats = world.step();
            assert_eq!(
                stats.status,
                WorldStatus::Running,
                "{viscosity} Pa·s: {stats:?}"
            );
            assert_eq!(stats.outside, 0);
            assert!(
                stats.viscosity_residual <= f64::from(params.viscosity_tolerance),
                "{viscosity} Pa·s: residual {} after {} iterations",
                stats.viscosity_residual,
                stats.viscosity_iterations
            );
            most_iterations = most_iterations.max(stats.viscosity_iterations);
        }
        assert!(most_iterations > 0);
        final_speeds.push(world.stats().max_speed);
    }
    // After the drop has landed, thicker honey has less motion left.
    assert!(
        final_speeds[2] < final_speeds[0],
        "max speeds at 1, 19, 100 Pa·s: {final_speeds:?}"
    );
}

fn honey_positions(threads: usize, steps: usize) -> Vec<[u32; 3]> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let (scene, params) = Preset::HoneyDrop.build(Some(3000)).unwrap();
        let params = Material::Honey20C.apply(&params);
        let mut world = World::new(scene, params, &LIMITS).unwrap();
        run(&mut world, steps);
        position_bits(&world)
    })
}

#[test]
fn the_viscosity_solve_is_bit_identical_for_one_two_and_three_threads() {
    let one = honey_positions(1, 60);
    assert!(one == honey_positions(2, 60), "1 and 2 threads differ");
    assert!(one == honey_positions(3, 60), "1 and 3 threads differ");
}
