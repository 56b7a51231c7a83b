//! Validation through the public API: every rule of `SimParams::validate` on its own, the
//! defaults (Table 1 of the report), the scene rules `World::new` enforces, the particle cap,
//! presets, `World::set_params` and `overrides::apply`.
//!
//! Each parameter rule has its own test so that a failure names the rule that broke.

use pbf_proto::overrides::{self, OverrideError};
use pbf_sim::{Container, Emitter, FluidBlock, Limits, Preset, Scene, SimError, SimParams, World};
use serde_json::json;

mod common;

use common::scenes;

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

/// Asserts that `params` is refused with `InvalidParam` naming `field`, and returns the refused
/// value as the error gives it.
#[track_caller]
fn assert_invalid(params: &SimParams, field: &str) -> String {
    match params.validate() {
        Err(SimError::InvalidParam {
            field: got,
            value,
            allowed,
        }) => {
            assert_eq!(got, field, "wrong field named for {params:?}");
            assert!(!allowed.is_empty(), "{field}: `allowed` is empty");
            assert!(!value.is_empty(), "{field}: `value` is empty");
            value
        }
        other => panic!("expected InvalidParam for {field}, got {other:?} for {params:?}"),
    }
}

/// One `#[test]` per rule: `SimParams { $field: $bad, ..Default::default() }` must be refused
/// naming `$field`, with the refused value in the error.
macro_rules! param_rule {
    ($($name:ident: $field:ident = $bad:expr;)*) => {
        $(
            #[test]
            fn $name() {
                let bad = $bad;
                let params = SimParams {
                    $field: bad,
                    ..Default::default()
                };
                let value = assert_invalid(&params, stringify!($field));
                assert_eq!(value, bad.to_string(), "the error should carry the refused value");
            }
        )*
    };
}

/// `SimParams` with `params` valid.
#[track_caller]
fn assert_valid(params: &SimParams) {
    if let Err(e) = params.validate() {
        panic!("expected {params:?} to validate, got {e}");
    }
}

/// A 2 m closed-sided, open-topped box at the origin.
fn container() -> Container {
    scenes::open_box([2.0, 2.0, 2.0])
}

/// A 1 m block in the corner: 10 x 10 x 10 = 1000 particles at the default spacing 0.1.
fn block() -> FluidBlock {
    scenes::block([0.0; 3], [1.0, 1.0, 1.0])
}

/// A nozzle pointing down at 1.5 m; 5 particles a disc at the default spacing.
fn emitter() -> Emitter {
    Emitter {
        position: [1.5, 1.5, 1.5],
        direction: [0.0, -1.0, 0.0],
        radius: 0.1,
        speed: 1.0,
        rate: None,
        max_particles: 50,
        start_time: 0.0,
        tube_length: 0.0,
    }
}

/// A scene named "test": `blocks` and `emitters` in [`container`].
fn scene(blocks: Vec<FluidBlock>, emitters: Vec<Emitter>) -> Scene {
    Scene {
        emitters,
        ..scenes::scene("test", container(), blocks)
    }
}

/// The error `World::new` gives for `scene` with default parameters and limits.
#[track_caller]
fn world_error(scene: Scene) -> SimError {
    match World::new(scene, SimParams::default(), &Limits::default()) {
        Ok(_) => panic!("expected World::new to refuse the scene"),
        Err(e) => e,
    }
}

/// Asserts an `InvalidScene` error whose field starts with `prefix`, with a reason.
#[track_caller]
fn assert_invalid_scene(error: SimError, prefix: &str) -> String {
    match error {
        SimError::InvalidScene { field, reason } => {
            assert!(
                field.starts_with(prefix),
                "field {field:?} should start with {prefix:?}"
            );
            assert!(!reason.is_empty(), "{field}: empty reason");
            field
        }
        other => panic!("expected InvalidScene at {prefix}, got {other:?}"),
    }
}

// ---------------------------------------------------------------------------------------------
// Defaults
// ---------------------------------------------------------------------------------------------

#[test]
fn defaults_validate() {
    assert_valid(&SimParams::default());
}

#[test]
fn defaults_are_table_1() {
    let p = SimParams::default();
    assert_eq!(p.rest_density, 1000.0);
    assert_eq!(p.time_step, 0.016);
    assert_eq!(p.smoothing_radius, 0.4);
    assert_eq!(p.relaxation, 200.0);
    assert_eq!(p.s_corr_k, 0.001);
    assert_eq!(p.s_corr_n, 4);
    assert_eq!(p.s_corr_delta_q, 0.3);
    assert_eq!(p.vorticity, 0.25);
    assert_eq!(p.xsph, 0.001);
    assert_eq!(p.iterations, 10);
    assert_eq!(p.over_relaxation, 1.0);
    assert_eq!(p.gravity, [0.0, -9.81, 0.0]);
    assert_eq!(p.particle_spacing, 0.1);
    assert_eq!(p.substeps, 1);
}

#[test]
fn default_particle_mass_is_one() {
    let mass = SimParams::default().particle_mass();
    assert!((mass - 1.0).abs() < 1e-6, "mass {mass}, expected 1 kg");
}

#[test]
fn default_substep_is_the_step() {
    let p = SimParams::default();
    assert_eq!(p.substep_length(), p.time_step);
    let p = SimParams {
        substeps: 4,
        ..Default::default()
    };
    assert!((p.substep_length() - 0.004).abs() < 1e-9);
}

#[test]
fn every_preset_validates() {
    for preset in Preset::ALL {
        let (scene, params) = preset.build(None).unwrap();
        assert_valid(&params);
        scene
            .validate(&params)
            .unwrap_or_else(|e| panic!("{}: {e}", preset.name()));
        assert_eq!(Preset::from_name(preset.name()), Ok(preset));
    }
}

// ---------------------------------------------------------------------------------------------
// Non-finite floats
// ---------------------------------------------------------------------------------------------

param_rule! {
    rest_density_nan: rest_density = f32::NAN;
    rest_density_infinite: rest_density = f32::INFINITY;
    time_step_nan: time_step = f32::NAN;
    time_step_infinite: time_step = f32::INFINITY;
    smoothing_radius_nan: smoothing_radius = f32::NAN;
    smoothing_radius_infinite: smoothing_radius = f32::INFINITY;
    particle_spacing_nan: particle_spacing = f32::NAN;
    particle_spacing_infinite: particle_spacing = f32::INFINITY;
    relaxation_nan: relaxation = f32::NAN;
    relaxation_infinite: relaxation = f32::INFINITY;
    s_corr_k_nan: s_corr_k = f32::NAN;
    s_corr_k_infinite: s_corr_k = f32::INFINITY;
    s_corr_delta_q_nan: s_corr_delta_q = f32::NAN;
    s_corr_delta_q_infinite: s_corr_delta_q = f32::INFINITY;
    vorticity_nan: vorticity = f32::NAN;
    vorticity_infinite: vorticity = f32::INFINITY;
    xsph_nan: xsph = f32::NAN;
    xsph_infinite: xsph = f32::INFINITY;
    over_relaxation_nan: over_relaxation = f32::NAN;
}

#[test]
fn relaxation_negative_infinity() {
    assert_invalid(
        &SimParams {
            relaxation: f32::NEG_INFINITY,
            ..Default::default()
        },
        "relaxation",
    );
}

// ---------------------------------------------------------------------------------------------
// Ranges
// ---------------------------------------------------------------------------------------------

param_rule! {
    rest_density_below_range: rest_density = 0.5;
    rest_density_above_range: rest_density = 100_001.0;
    rest_density_negative: rest_density = -1000.0;
    time_step_zero: time_step = 0.0;
    time_step_negative: time_step = -0.016;
    time_step_above_a_tenth: time_step = 0.11;
    time_step_typo: time_step = 16.0;
    substeps_zero: substeps = 0;
    substeps_above_64: substeps = 65;
    smoothing_radius_zero: smoothing_radius = 0.0;
    smoothing_radius_negative: smoothing_radius = -0.4;
    smoothing_radius_below_spacing: smoothing_radius = 0.09;
    smoothing_radius_above_five_spacings: smoothing_radius = 0.51;
    particle_spacing_zero: particle_spacing = 0.0;
    particle_spacing_below_range: particle_spacing = 5e-5;
    particle_spacing_above_range: particle_spacing = 11.0;
    relaxation_zero: relaxation = 0.0;
    relaxation_negative: relaxation = -200.0;
    relaxation_above_range: relaxation = 2e9;
    s_corr_k_negative: s_corr_k = -0.001;
    s_corr_k_above_one: s_corr_k = 1.5;
    s_corr_n_zero: s_corr_n = 0;
    s_corr_n_above_16: s_corr_n = 17;
    s_corr_delta_q_one: s_corr_delta_q = 1.0;
    s_corr_delta_q_above_one: s_corr_delta_q = 1.5;
    s_corr_delta_q_negative: s_corr_delta_q = -0.3;
    vorticity_negative: vorticity = -0.25;
    vorticity_above_100: vorticity = 101.0;
    xsph_above_one: xsph = 1.001;
    xsph_negative: xsph = -0.001;
    iterations_zero: iterations = 0;
    iterations_above_100: iterations = 101;
    over_relaxation_below_half: over_relaxation = 0.49;
    over_relaxation_above_two: over_relaxation = 2.01;
}

#[test]
fn gravity_y_out_of_range() {
    let value = assert_invalid(
        &SimParams {
            gravity: [0.0, -1001.0, 0.0],
            ..Default::default()
        },
        "gravity[1]",
    );
    assert_eq!(value, "-1001");
}

#[test]
fn gravity_x_out_of_range() {
    assert_invalid(
        &SimParams {
            gravity: [2000.0, -9.81, 0.0],
            ..Default::default()
        },
        "gravity[0]",
    );
}

#[test]
fn gravity_z_nan() {
    assert_invalid(
        &SimParams {
            gravity: [0.0, -9.81, f32::NAN],
            ..Default::default()
        },
        "gravity[2]",
    );
}

#[test]
fn gravity_y_infinite() {
    assert_invalid(
        &SimParams {
            gravity: [0.0, f32::NEG_INFINITY, 0.0],
            ..Default::default()
        },
        "gravity[1]",
    );
}

/// The radius limits follow the spacing: with 0.05 m spacing, 0.4 m is more than 5 spacings.
#[test]
fn smoothing_radius_limit_follows_spacing() {
    assert_invalid(
        &SimParams {
            particle_spacing: 0.05,
            ..Default::default()
        },
        "smoothing_radius",
    );
    assert_valid(&SimParams {
        particle_spacing: 0.05,
        smoothing_radius: 0.25,
        ..Default::default()
    });
}

/// A bad spacing is named as the spacing, not as the radius whose range it sets.
#[test]
fn bad_spacing_is_reported_before_radius() {
    assert_invalid(
        &SimParams {
            particle_spacing: f32::NAN,
            smoothing_radius: f32::NAN,
            ..Default::default()
        },
        "particle_spacing",
    );
}

#[test]
fn range_ends_are_accepted() {
    let ends = [
        SimParams {
            rest_density: 1.0,
            ..Default::default()
        },
        SimParams {
            rest_density: 100_000.0,
            ..Default::default()
        },
        SimParams {
            time_step: 0.1,
            ..Default::default()
        },
        SimParams {
            substeps: 64,
            ..Default::default()
        },
        SimParams {
            smoothing_radius: 0.1,
            ..Default::default()
        },
        SimParams {
            smoothing_radius: 0.5,
            ..Default::default()
        },
        SimParams {
            relaxation: 1e9,
            ..Default::default()
        },
        SimParams {
            s_corr_k: 0.0,
            ..Default::default()
        },
        SimParams {
            s_corr_k: 1.0,
            ..Default::default()
        },
        SimParams {
            s_corr_n: 1,
            ..Default::default()
        },
        SimParams {
            s_corr_n: 16,
            ..Default::default()
        },
        SimParams {
            s_corr_delta_q: 0.0,
            ..Default::default()
        },
        SimParams {
            s_corr_delta_q: 0.999,
            ..Default::default()
        },
        SimParams {
            vorticity: 0.0,
            ..Default::default()
        },
        SimParams {
            vorticity: 100.0,
            ..Default::default()
        },
        SimParams {
            xsph: 0.0,
            ..Default::default()
        },
        SimParams {
            xsph: 1.0,
            ..Default::default()
        },
        SimParams {
            iterations: 1,
            ..Default::default()
        },
        SimParams {
            iterations: 100,
            ..Default::default()
        },
        SimParams {
            over_relaxation: 0.5,
            ..Default::default()
        },
        SimParams {
            over_relaxation: 2.0,
            ..Default::default()
        },
        SimParams {
            gravity: [-1000.0, 1000.0, 0.0],
            ..Default::default()
        },
        SimParams {
            particle_spacing: 10.0,
            smoothing_radius: 20.0,
            ..Default::default()
        },
        SimParams {
            particle_spacing: 1e-4,
            smoothing_radius: 2e-4,
            ..Default::default()
        },
    ];
    for p in &ends {
        assert_valid(p);
    }
}

// ---------------------------------------------------------------------------------------------
// Scenes (Scene::validate through World::new)
// ---------------------------------------------------------------------------------------------

#[test]
fn valid_scene_builds() {
    let world = World::new(
        scene(vec![block()], vec![emitter()]),
        SimParams::default(),
        &Limits::default(),
    )
    .unwrap();
    assert_eq!(world.particle_count(), 1000);
    assert_eq!(world.stats().outside, 0);
}

#[test]
fn block_outside_container() {
    let mut b = block();
    b.min = [-1.0, 0.0, 0.0];
    assert_invalid_scene(world_error(scene(vec![b], vec![])), "blocks[0]");
}

#[test]
fn block_beyond_side_wall() {
    let mut b = block();
    b.max = [3.0, 1.0, 1.0];
    assert_invalid_scene(world_error(scene(vec![b], vec![])), "blocks[0]");
}

#[test]
fn second_block_outside_names_its_index() {
    let mut b = block();
    b.min = [0.0, 0.0, -0.5];
    assert_invalid_scene(world_error(scene(vec![block(), b], vec![])), "blocks[1]");
}

/// An open top lets a block start above the walls; a closed one does not.
#[test]
fn block_above_walls_needs_open_top() {
    let mut b = block();
    b.min = [0.0, 2.5, 0.0];
    b.max = [1.0, 3.5, 1.0];
    World::new(
        scene(vec![b.clone()], vec![]),
        SimParams::default(),
        &Limits::default(),
    )
    .unwrap();
    let mut closed = scene(vec![b], vec![]);
    closed.container.open_top = false;
    assert_invalid_scene(world_error(closed), "blocks[0]");
}

#[test]
fn block_without_particles() {
    let mut b = block();
    b.max = [1.0, 0.05, 1.0];
    assert_invalid_scene(world_error(scene(vec![b], vec![])), "blocks[0]");
}

#[test]
fn container_too_small() {
    let mut s = scene(vec![], vec![]);
    s.container.max = [0.15, 2.0, 2.0];
    let field = assert_invalid_scene(world_error(s), "container");
    assert_eq!(field, "container.max[0]");
}

#[test]
fn inverted_container() {
    let mut s = scene(vec![], vec![]);
    s.container.min = [0.0, 0.0, 3.0];
    let field = assert_invalid_scene(world_error(s), "container");
    assert_eq!(field, "container.max[2]");
}

#[test]
fn container_friction_out_of_range() {
    let mut s = scene(vec![], vec![]);
    s.container.friction = 1.5;
    match world_error(s) {
        SimError::InvalidParam { field, .. } => assert_eq!(field, "container.friction"),
        other => panic!("expected InvalidParam, got {other:?}"),
    }
}

#[test]
fn emitter_nozzle_outside() {
    let mut e = emitter();
    e.position = [5.0, 1.0, 1.0];
    let field = assert_invalid_scene(world_error(scene(vec![], vec![e])), "emitters[0]");
    assert_eq!(field, "emitters[0].position");
}

#[test]
fn emitter_zero_direction() {
    let mut e = emitter();
    e.direction = [0.0; 3];
    let field = assert_invalid_scene(world_error(scene(vec![], vec![e])), "emitters[0]");
    assert_eq!(field, "emitters[0].direction");
}

#[test]
fn emitter_without_particles() {
    let mut e = emitter();
    e.max_particles = 0;
    let field = assert_invalid_scene(world_error(scene(vec![], vec![e])), "emitters[0]");
    assert_eq!(field, "emitters[0].max_particles");
}

/// A rate above the continuous stream's would overlap the discs. (Scene range checks report
/// `InvalidParam` with the scene path as the field, like the container's friction.)
#[test]
fn emitter_rate_above_continuous() {
    let spacing = SimParams::default().particle_spacing;
    let mut e = emitter();
    let continuous = e.continuous_rate(spacing);
    // 5 particles a disc, a disc every spacing / speed = 0.1 s.
    assert!(
        (continuous - 50.0).abs() < 1e-3,
        "continuous rate {continuous}"
    );
    e.rate = Some(continuous * 1.5);
    match world_error(scene(vec![], vec![e.clone()])) {
        SimError::InvalidParam { field, allowed, .. } => {
            assert_eq!(field, "emitters[0].rate");
            assert!(!allowed.is_empty());
        }
        other => panic!("expected InvalidParam at emitters[0].rate, got {other:?}"),
    }
    // The continuous rate itself and any lower one are accepted.
    for rate in [continuous, continuous * 0.5] {
        e.rate = Some(rate);
        World::new(
            scene(vec![], vec![e.clone()]),
            SimParams::default(),
            &Limits::default(),
        )
        .unwrap();
    }
}

#[test]
fn emitter_radius_below_half_spacing() {
    let mut e = emitter();
    e.radius = 0.01;
    match world_error(scene(vec![], vec![e])) {
        SimError::InvalidParam { field, .. } => assert_eq!(field, "emitters[0].radius"),
        other => panic!("expected InvalidParam, got {other:?}"),
    }
}

#[test]
fn invalid_params_are_refused_before_the_scene() {
    let params = SimParams {
        iterations: 0,
        ..Default::default()
    };
    match World::new(scene(vec![block()], vec![]), params, &Limits::default()) {
        Err(SimError::InvalidParam { field, .. }) => assert_eq!(field, "iterations"),
        Err(other) => panic!("expected InvalidParam, got {other:?}"),
        Ok(_) => panic!("expected an error"),
    }
}

// ---------------------------------------------------------------------------------------------
// Particle cap
// ---------------------------------------------------------------------------------------------

#[test]
fn too_many_particles() {
    // 1000 in the block plus the emitter's 50.
    let limits = Limits {
        max_particles: 1000,
    };
    match World::new(
        scene(vec![block()], vec![emitter()]),
        SimParams::default(),
        &limits,
    ) {
        Err(SimError::TooManyParticles { count, cap }) => {
            assert_eq!(count, 1050);
            assert_eq!(cap, 1000);
        }
        Err(other) => panic!("expected TooManyParticles, got {other:?}"),
        Ok(_) => panic!("expected TooManyParticles"),
    }
}

#[test]
fn exactly_the_cap_is_allowed() {
    let limits = Limits {
        max_particles: 1050,
    };
    let world = World::new(
        scene(vec![block()], vec![emitter()]),
        SimParams::default(),
        &limits,
    )
    .unwrap();
    assert_eq!(world.particle_count(), 1000);
}

#[test]
fn block_max_particles_counts_against_the_cap() {
    let mut b = block();
    b.max_particles = Some(200);
    let limits = Limits { max_particles: 200 };
    let world = World::new(scene(vec![b], vec![]), SimParams::default(), &limits).unwrap();
    assert_eq!(world.particle_count(), 200);
}

// ---------------------------------------------------------------------------------------------
// Presets
// ---------------------------------------------------------------------------------------------

#[test]
fn unknown_preset() {
    match Preset::from_name("nope") {
        Err(SimError::UnknownPreset { name, known }) => {
            assert_eq!(name, "nope");
            for preset in Preset::ALL {
                assert!(known.contains(preset.name()), "{known:?}");
            }
        }
        other => panic!("expected UnknownPreset, got {other:?}"),
    }
}

#[test]
fn preset_with_zero_particles() {
    for preset in Preset::ALL {
        match preset.build(Some(0)) {
            Err(SimError::InvalidParam { field, allowed, .. }) => {
                assert_eq!(field, "particles");
                assert!(!allowed.is_empty());
            }
            other => panic!("{}: expected InvalidParam, got {other:?}", preset.name()),
        }
    }
}

/// Particles the world holds now plus those its emitters may still pour: a block preset holds
/// its count from the start, an emitter preset (honey_pour) pours it.
fn held_and_to_pour(world: &World) -> usize {
    let poured: usize = world.scene().emitters.iter().map(|e| e.max_particles).sum();
    world.particle_count() + poured
}

#[test]
fn preset_builds_the_count_asked_for() {
    for preset in Preset::ALL {
        for count in [1000, 4321] {
            let (scene, params) = preset.build(Some(count)).unwrap();
            let world = World::new(scene, params, &Limits::default()).unwrap();
            assert_eq!(held_and_to_pour(&world), count, "{}", preset.name());
        }
    }
}

/// Every preset builds a valid world at small counts: its container stays at least two
/// spacings on every axis (a one-layer dam-break tank once failed its own validation).
#[test]
fn preset_builds_small_counts() {
    for preset in Preset::ALL {
        for count in [1, 2, 8, 100, 400] {
            let (scene, params) = preset.build(Some(count)).unwrap();
            let world = World::new(scene, params, &Limits::default())
                .unwrap_or_else(|e| panic!("{} with {count}: {e}", preset.name()));
            assert_eq!(held_and_to_pour(&world), count, "{}", preset.name());
        }
    }
}

// ---------------------------------------------------------------------------------------------
// World::set_params
// ---------------------------------------------------------------------------------------------

fn report_world() -> World {
    let (scene, params) = Preset::Report2018.build(None).unwrap();
    World::new(scene, params, &Limits::default()).unwrap()
}

#[test]
fn set_params_refuses_a_new_spacing() {
    let mut world = report_world();
    let before = world.params().clone();
    let changed = SimParams {
        particle_spacing: 0.09,
        ..before.clone()
    };
    assert_valid(&changed);
    match world.set_params(changed) {
        Err(SimError::InvalidParam { field, allowed, .. }) => {
            assert_eq!(field, "particle_spacing");
            assert!(!allowed.is_empty());
        }
        other => panic!("expected InvalidParam for particle_spacing, got {other:?}"),
    }
    assert_eq!(
        world.params(),
        &before,
        "a refused change must leave the params alone"
    );
}

#[test]
fn set_params_refuses_invalid_params() {
    let mut world = report_world();
    let before = world.params().clone();
    let invalid = SimParams {
        xsph: 2.0,
        ..before.clone()
    };
    match world.set_params(invalid) {
        Err(SimError::InvalidParam { field, .. }) => assert_eq!(field, "xsph"),
        other => panic!("expected InvalidParam for xsph, got {other:?}"),
    }
    assert_eq!(world.params(), &before);
}

#[test]
fn set_params_accepts_a_valid_change() {
    let mut world = report_world();
    let changed = SimParams {
        iterations: 3,
        smoothing_radius: 0.3,
        ..world.params().clone()
    };
    world.set_params(changed.clone()).unwrap();
    assert_eq!(world.params(), &changed);
    world.step();
    assert_eq!(world.stats().outside, 0);
}

// ---------------------------------------------------------------------------------------------
// overrides::apply
// ---------------------------------------------------------------------------------------------

#[test]
fn override_unknown_field() {
    let err = overrides::apply(
        &SimParams::default(),
        &json!({"iterations": 4, "itterations": 4}),
    )
    .unwrap_err();
    match &err {
        OverrideError::Unknown { field, known } => {
            assert_eq!(field, "itterations");
            assert!(known.contains("iterations"), "{known}");
        }
        other => panic!("expected Unknown, got {other:?}"),
    }
    assert_eq!(err.field(), Some("itterations"));
    assert!(err.to_string().contains("itterations"));
}

#[test]
fn override_wrong_type() {
    let err = overrides::apply(&SimParams::default(), &json!({"iterations": "ten"})).unwrap_err();
    match &err {
        OverrideError::WrongType { field, message } => {
            assert_eq!(field, "iterations");
            assert!(!message.is_empty());
        }
        other => panic!("expected WrongType, got {other:?}"),
    }
    assert_eq!(err.field(), Some("iterations"));
}

#[test]
fn override_wrong_type_names_the_bad_field_among_good_ones() {
    let err = overrides::apply(
        &SimParams::default(),
        &json!({"xsph": 0.1, "gravity": [0.0, -9.81], "iterations": 4}),
    )
    .unwrap_err();
    match err {
        OverrideError::WrongType { field, .. } => assert_eq!(field, "gravity"),
        other => panic!("expected WrongType, got {other:?}"),
    }
}

#[test]
fn override_integer_field_refuses_a_fraction() {
    let err = overrides::apply(&SimParams::default(), &json!({"substeps": 2.5})).unwrap_err();
    match err {
        OverrideError::WrongType { field, .. } => assert_eq!(field, "substeps"),
        other => panic!("expected WrongType, got {other:?}"),
    }
}

#[test]
fn override_out_of_range() {
    let err = overrides::apply(&SimParams::default(), &json!({"time_step": 0.5})).unwrap_err();
    match &err {
        OverrideError::Invalid(SimError::InvalidParam { field, allowed, .. }) => {
            assert_eq!(field, "time_step");
            assert!(!allowed.is_empty());
        }
        other => panic!("expected Invalid, got {other:?}"),
    }
    assert_eq!(err.field(), Some("time_step"));
}

/// Fields valid alone can be invalid together: the merged set is validated.
#[test]
fn override_validates_the_merged_set() {
    let err =
        overrides::apply(&SimParams::default(), &json!({"particle_spacing": 0.05})).unwrap_err();
    match err {
        OverrideError::Invalid(SimError::InvalidParam { field, .. }) => {
            assert_eq!(field, "smoothing_radius")
        }
        other => panic!("expected Invalid, got {other:?}"),
    }
    let ok = overrides::apply(
        &SimParams::default(),
        &json!({"particle_spacing": 0.05, "smoothing_radius": 0.1}),
    )
    .unwrap();
    assert_eq!(ok.particle_spacing, 0.05);
    assert_eq!(ok.smoothing_radius, 0.1);
}

#[test]
fn override_subset_keeps_the_rest_of_the_base() {
    let base = Preset::DamBreak.params();
    let merged = overrides::apply(
        &base,
        &json!({"iterations": 7, "gravity": [0.0, -1.62, 0.0]}),
    )
    .unwrap();
    let expected = SimParams {
        iterations: 7,
        gravity: [0.0, -1.62, 0.0],
        ..base.clone()
    };
    assert_eq!(merged, expected);
    assert_ne!(
        merged.particle_spacing,
        SimParams::default().particle_spacing
    );
}

#[test]
fn override_empty_object_is_the_base() {
    let base = Preset::HoneyDrop.params();
    assert_eq!(overrides::apply(&base, &json!({})).unwrap(), base);
}

#[test]
fn override_not_an_object() {
    for doc in [json!([1, 2]), json!("iterations"), json!(null), json!(4)] {
        let err = overrides::apply(&SimParams::default(), &doc).unwrap_err();
        assert!(
            matches!(err, OverrideError::NotAnObject),
            "{doc}: expected NotAnObject, got {err:?}"
        );
        assert_eq!(err.field(), None);
    }
}
