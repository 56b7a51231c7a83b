//! Liquid rope coiling on the honey_coil preset, and the nozzle's pipe that makes a hanging
//! thread possible. The full check is `pbf-server validate coil` (a sweep of three flow rates,
//! several minutes); the suite runs its fastest run: twice the preset's flow rate, whose coil
//! turns fastest (about 30 s on 2 cores).

use glam::Vec3A;
use pbf_sim::presets::honey_coil;
use pbf_sim::{Emitter, Limits, Preset, Scene, World, WorldStatus};
use pbf_validate::coil::{self, CoilConfig};

#[test]
fn a_thin_honey_thread_coils_and_is_laid_down_at_its_own_speed() {
    let config = CoilConfig {
        flow_scale: 2.0,
        duration_falls: 7.0,
        ..CoilConfig::default()
    };
    let report = coil::run(&config, &mut |_| {}).unwrap();
    let figures = format!(
        "{:.2} turns, step back {:.1}°, Omega {:.2} rad/s, R {:.2} mm, U1 {:.4} m/s, Omega R / U1 {:.3}, \
         rope {:.1} spacings across, max mean compression {:.2} %",
        report.turns,
        report.largest_step_back.to_degrees(),
        report.angular_frequency,
        report.coil_radius * 1e3,
        report.rope_speed,
        report.kinematic_ratio,
        report.rope_diameter_spacings,
        report.max_mean_compression * 100.0
    );
    // Coiling, not folding: the contact point goes round, at least three times, and never
    // swings back (a folding rope swings back about half a turn at every fold).
    assert!(report.turns >= coil::MIN_TURNS, "{figures}");
    assert!(report.largest_step_back <= coil::MAX_STEP_BACK, "{figures}");
    // The steady coil lays the rope at its own speed.
    assert!(
        (report.kinematic_ratio - 1.0).abs() <= coil::KINEMATIC_TOLERANCE,
        "{figures}"
    );
    // The same checks as `validate coil`'s.
    assert_eq!(report.failures(), Vec::<String>::new(), "{figures}");
    // Resolved: at least 5 particles across where it lands, and the density held.
    assert!(report.rope_diameter_spacings >= 5.0, "{figures}");
    assert!(report.max_mean_compression <= 0.01, "{figures}");
    // The coil is a coil around the nozzle's axis, well inside the plate.
    assert!(
        report.coil_radius > f64::from(honey_coil::NOZZLE_RADIUS)
            && report.coil_radius < f64::from(honey_coil::PLATE_SIDE) / 4.0,
        "{figures}"
    );
    eprintln!("coil (flow x2): {figures}");
}

/// A thread of the coil's honey from the preset's nozzle, with or without its pipe, after
/// `seconds`: the mean downward speed of the particles between 5 and 25 mm below the opening
/// (m/s), and the height of the thread's tip above the plate (m).
fn thread(tube_length: f32, seconds: f64) -> (f32, f32) {
    let (mut scene, params) = Preset::HoneyCoil.build(Some(4000)).unwrap();
    scene.emitters[0].tube_length = tube_length;
    let limits = Limits {
        max_particles: 4000,
    };
    let mut world = World::new(scene, params, &limits).unwrap();
    while world.time() < seconds {
        assert_eq!(world.step().status, WorldStatus::Running);
    }
    let top = honey_coil::NOZZLE_HEIGHT;
    let speeds: Vec<f32> = world
        .positions()
        .iter()
        .zip(world.velocities())
        .filter(|(p, _)| p.y < top - 0.005 && p.y > top - 0.025)
        .map(|(_, v)| -v.y)
        .collect();
    let tip = world
        .positions()
        .iter()
        .map(|p| p.y)
        .fold(f32::MAX, f32::min);
    let speed = speeds.iter().sum::<f32>() / speeds.len().max(1) as f32;
    (speed, tip)
}

#[test]
fn the_pipe_bears_the_thread_which_falls_away_from_a_bare_nozzle() {
    // After 0.3 s, hanging from the pipe, the thread has barely stretched: it moves at about
    // the nozzle's 0.05 m/s and its tip is some 20 mm above the plate (35 mm minus 0.05 m/s x
    // 0.3 s, plus the pipe). From a bare opening nothing holds it up: its tip has already
    // fallen to the plate.
    let (held, held_tip) = thread(honey_coil::TUBE_LENGTH, 0.3);
    let (free, free_tip) = thread(0.0, 0.3);
    let nozzle = honey_coil::NOZZLE_SPEED;
    let figures = format!(
        "from the pipe {held} m/s, tip at {held_tip} m; from a bare nozzle {free} m/s, tip at {free_tip} m"
    );
    eprintln!("{figures}");
    assert!(held < 1.5 * nozzle, "{figures}");
    assert!(held_tip > 0.015, "{figures}");
    assert!(free_tip < 0.002, "{figures}");
}

#[test]
fn the_pipe_keeps_its_fluid_at_the_nozzle_velocity_and_loses_nothing() {
    let (scene, params) = Preset::HoneyCoil.build(Some(3000)).unwrap();
    let emitter = scene.emitters[0].clone();
    let limits = Limits {
        max_particles: 3000,
    };
    let mut world = World::new(scene, params, &limits).unwrap();
    for _ in 0..30 {
        assert_eq!(world.step().status, WorldStatus::Running);
    }
    let opening = Vec3A::from(emitter.position);
    let axis = emitter.unit_direction();
    let velocity = axis * emitter.speed;
    let mut inside = 0;
    for (p, v) in world.positions().iter().zip(world.velocities()) {
        let along = (*p - opening).dot(axis);
        if along < -0.5 * honey_coil::SPACING && along > -emitter.tube_length {
            inside += 1;
            assert!((*v - velocity).length() < 1e-5, "{p:?} moves at {v:?}");
        }
    }
    // The pipe is full: about 4 discs of 29 (the discs in it at any moment).
    assert!(inside >= 3 * 29, "{inside} particles inside the pipe");
    let emitted = (30.0 / 60.0 * emitter.effective_rate(honey_coil::SPACING)) as usize;
    assert!(
        world.particle_count().abs_diff(emitted) <= 29,
        "{} particles",
        world.particle_count()
    );
}

#[test]
fn a_pipe_longer_than_64_spacings_or_outside_the_container_is_refused() {
    let (scene, params) = Preset::HoneyCoil.build(None).unwrap();
    let refused = |scene: Scene| match World::new(scene, params.clone(), &Limits::default()) {
        Err(error) => (error.field().to_string(), error.to_string()),
        Ok(_) => panic!("accepted"),
    };
    let with = |tube_length: f32, y: f32| {
        let mut scene = scene.clone();
        let emitter: &mut Emitter = &mut scene.emitters[0];
        emitter.tube_length = tube_length;
        emitter.position[1] = y;
        scene
    };
    let (field, reason) = refused(with(65.0 * honey_coil::SPACING, 0.03));
    assert_eq!(field, "emitters[0].tube_length");
    assert!(reason.contains("0.032"), "{reason}");
    // The pipe would stick out above the walls of a closed box.
    let mut closed = with(40.0 * honey_coil::SPACING, 0.035);
    closed.container.open_top = false;
    let (field, reason) = refused(closed);
    assert_eq!(field, "emitters[0].tube_length");
    assert!(reason.contains("inside the container"), "{reason}");
    let (field, _) = refused(with(-0.001, 0.03));
    assert_eq!(field, "emitters[0].tube_length");
}
