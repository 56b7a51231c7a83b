//! The honey_pour preset: a stream from a nozzle onto the floor of an open-top box. The stream
//! must leave the nozzle downward, reach the floor and pour exactly its cap with nothing lost;
//! honey (19 Pa·s) must pile up under the nozzle where water spreads across the floor.
//!
//! Reduced counts keep the file fast: `build(Some(n))` keeps the geometry and pours less.

use glam::Vec3A;
use pbf_sim::presets::honey_pour;
use pbf_sim::{Limits, Material, Preset, SimParams, World, WorldStatus};

const LIMITS: Limits = Limits {
    max_particles: 1_000_000,
};

/// A pour of `count` particles of `material` (the preset's parameters otherwise).
fn pour(count: usize, material: Material) -> World {
    let (scene, params) = Preset::HoneyPour.build(Some(count)).unwrap();
    World::new(scene, material.apply(&params), &LIMITS).unwrap()
}

/// Horizontal distance of `p` from the nozzle's axis, m.
fn from_axis(p: Vec3A) -> f32 {
    let [x, _, z] = honey_pour::nozzle();
    Vec3A::new(p.x - x, 0.0, p.z - z).length()
}

/// The `q` quantile of `values` (sorted in place); 0 when empty.
fn quantile(values: &mut [f32], q: f32) -> f32 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f32::total_cmp);
    values[((values.len() - 1) as f32 * q).round() as usize]
}

/// Steps `world` `steps` times; panics if it diverges or loses a particle on the way.
fn run(world: &mut World, steps: usize) {
    for _ in 0..steps {
        let stats = world.step();
        assert_eq!(stats.status, WorldStatus::Running, "{stats:?}");
        assert_eq!(stats.outside, 0, "{stats:?}");
    }
}

/// What the fluid on the floor looks like: the radius holding 95 % of the particles around
/// the nozzle's axis (m), and the heap's height under the nozzle: the 98th percentile of the
/// heights of the particles within 1.5 cm of the axis (m).
fn puddle(world: &World) -> (f32, f32) {
    let mut radii: Vec<f32> = world.positions().iter().map(|&p| from_axis(p)).collect();
    let mut heights: Vec<f32> = world
        .positions()
        .iter()
        .filter(|&&p| from_axis(p) < 0.015)
        .map(|p| p.y)
        .collect();
    (quantile(&mut radii, 0.95), quantile(&mut heights, 0.98))
}

#[test]
fn the_preset_is_a_thin_stream_of_honey_from_a_nozzle_high_above_the_floor() {
    let (scene, params) = Preset::HoneyPour.build(None).unwrap();
    assert_eq!(Preset::from_name("honey_pour"), Ok(Preset::HoneyPour));
    assert_eq!(params.rest_density, Material::Honey20C.rest_density());
    assert_eq!(params.viscosity, Material::Honey20C.viscosity());
    assert!((params.time_step - 1.0 / 60.0).abs() < 1e-7);
    assert!(scene.blocks.is_empty(), "the box starts empty");
    assert!(scene.container.open_top);
    assert!(
        scene.container.friction > 0.0,
        "honey does not slide on glass"
    );
    let [nozzle] = &scene.emitters[..] else {
        panic!("one nozzle: {:?}", scene.emitters);
    };
    assert_eq!(nozzle.max_particles, Preset::HoneyPour.default_particles());
    assert!((10_000..=20_000).contains(&nozzle.max_particles));
    let height = nozzle.position[1] - scene.container.min[1];
    assert!((0.15..=0.30).contains(&height), "fall of {height} m");
    assert_eq!(nozzle.unit_direction(), Vec3A::NEG_Y);
    // At least 5 particles across the thread (docs/facts.md: coiling needs 4 to 6).
    let across = nozzle
        .disc_offsets(params.particle_spacing)
        .iter()
        .filter(|o| o.z.abs() < 1e-6)
        .count();
    assert!(across >= 5, "{across} particles across");
    // The floor holds the puddle of water the whole pour would make, a layer 2 spacings deep.
    let volume = nozzle.max_particles as f32 * params.particle_spacing.powi(3);
    let floor = (scene.container.max[0] - scene.container.min[0])
        * (scene.container.max[2] - scene.container.min[2]);
    assert!(floor * 2.0 * params.particle_spacing > volume);
}

#[test]
fn the_stream_leaves_the_nozzle_reaches_the_floor_and_pours_exactly_its_cap() {
    let cap = 3000;
    let mut world = pour(cap, Material::Honey20C);
    let nozzle = Vec3A::from(honey_pour::nozzle());
    let s = honey_pour::SPACING;
    assert_eq!(world.particle_count(), 0, "the nozzle opens at t = 0");
    run(&mut world, 3);
    // After 0.05 s: a column under the nozzle, every particle moving down.
    assert!(world.particle_count() > 0);
    for (p, v) in world.positions().iter().zip(world.velocities()) {
        assert!(from_axis(*p) < honey_pour::NOZZLE_RADIUS + s, "{p:?}");
        assert!(p.y <= nozzle.y + s && p.y > nozzle.y - 0.1, "{p:?}");
        assert!(v.y < 0.0, "{v:?}");
    }
    // The fall takes about 0.13 s; 0.3 s in, the stream has reached the floor.
    let mut lowest = f32::INFINITY;
    for _ in 0..15 {
        run(&mut world, 1);
        let floor = world.positions().iter().map(|p| p.y).fold(lowest, f32::min);
        lowest = lowest.min(floor);
    }
    assert!(lowest < 2.0 * s, "the stream got down to {lowest} m");
    // The cap (0.36 s at 8,400 particles/s) is poured, then nothing more.
    run(&mut world, 12);
    assert_eq!(world.particle_count(), cap);
    run(&mut world, 30);
    assert_eq!(world.particle_count(), cap);
    let stats = world.stats();
    // Nothing moves faster than the fall gives (with a margin for the splash).
    let fall = (honey_pour::NOZZLE_SPEED.powi(2) + 2.0 * 9.81 * nozzle.y).sqrt();
    assert!(stats.max_speed < 1.5 * f64::from(fall), "{stats:?}");
    assert!(stats.mean_compression < 0.01, "{stats:?}");
    // Everything is in the box, and all of it is on the floor's half of the box's height.
    assert!(world.positions().iter().all(|p| p.y < nozzle.y));
}

/// The lowest part of the falling thread: the horizontal offset (m) from the nozzle's axis of
/// the centroid of the 100 lowest particles near the axis that fall faster than 0.3 m/s (about
/// five of the nozzle's discs). None when nothing falls.
fn tip_offset(world: &World) -> Option<f32> {
    let mut falling: Vec<Vec3A> = world
        .positions()
        .iter()
        .zip(world.velocities())
        .filter(|(p, v)| v.y < -0.3 && from_axis(**p) < 0.04)
        .map(|(p, _)| *p)
        .collect();
    falling.sort_by(|a, b| a.y.total_cmp(&b.y));
    let tip = &falling[..falling.len().min(100)];
    let centroid = tip.iter().copied().sum::<Vec3A>() / tip.len().max(1) as f32;
    (!tip.is_empty()).then(|| from_axis(centroid))
}

/// A pour of 5,000 particles (0.6 s at the nozzle) watched for 1.25 s: the puddle at the end,
/// and the mean offset of the thread's tip while the stream lands on what it has poured
/// (0.3 s to 0.6 s).
struct Outcome {
    radius: f32,
    height: f32,
    tip: f32,
}

fn pour_and_watch(material: Material) -> Outcome {
    let mut world = pour(5000, material);
    let mut offsets = Vec::new();
    for step in 1..=75 {
        run(&mut world, 1);
        if (18..=36).contains(&step) {
            offsets.extend(tip_offset(&world));
        }
    }
    assert_eq!(world.particle_count(), 5000);
    let (radius, height) = puddle(&world);
    let tip = offsets.iter().sum::<f32>() / offsets.len().max(1) as f32;
    Outcome {
        radius,
        height,
        tip,
    }
}

#[test]
fn water_spreads_across_the_floor_where_honey_piles_up_and_buckles() {
    let water = pour_and_watch(Material::Water);
    let honey = pour_and_watch(Material::Honey20C);
    let figures = format!(
        "water: radius {:.1} mm, height {:.1} mm, tip {:.2} mm off the axis; \
         honey: radius {:.1} mm, height {:.1} mm, tip {:.2} mm",
        water.radius * 1e3,
        water.height * 1e3,
        water.tip * 1e3,
        honey.radius * 1e3,
        honey.height * 1e3,
        honey.tip * 1e3,
    );
    println!("{figures}");
    assert!(water.radius > 1.6 * honey.radius, "{figures}");
    assert!(honey.height > 3.0 * water.height, "{figures}");
    // The water lands straight (the nozzle and its discs are symmetric); honey's thread
    // buckles as it lands on its own heap and its tip swings off the axis.
    assert!(honey.tip > 0.4 * honey_pour::NOZZLE_RADIUS, "{figures}");
    assert!(honey.tip > 4.0 * water.tip, "{figures}");
}

/// The viscosity is the only difference between the two runs above: the material sets
/// density and viscosity, nothing else.
#[test]
fn the_materials_differ_in_density_and_viscosity_only() {
    let (_, params) = Preset::HoneyPour.build(Some(10)).unwrap();
    let as_water = Material::Water.apply(&params);
    let back = SimParams {
        rest_density: params.rest_density,
        viscosity: params.viscosity,
        ..as_water.clone()
    };
    assert_eq!(back, params);
    assert!(as_water.viscosity < 0.01 && params.viscosity > 10.0);
}
