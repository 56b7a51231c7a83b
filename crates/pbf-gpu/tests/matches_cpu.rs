//! The GPU step against the CPU step (the reference), on a real adapter: a GPU where there is
//! one, Mesa's lavapipe in CI (the test command installs it). Not bitwise: the GPU sums in
//! another order (and keeps another order within a cell), and a splashing fluid amplifies
//! round-off. The tolerance is the CPU's own: the same world given its particles in another
//! order sums the same terms in another order too, so the GPU must stay as close to the CPU
//! as a few times that spread, with a floor where the spread is near zero.

use std::sync::Arc;

use glam::Vec3A;
use pbf_gpu::{GpuError, GpuWorld};
use pbf_sim::conformation::Conformation;
use pbf_sim::{
    Limits, Material, Preset, Scene, SimParams, Simd, Simulation, StepStats, World, WorldStatus,
};

mod common;

use common::{bits, gpu};

/// Positions ordered by particle id.
fn by_id(positions: &[Vec3A], ids: &[u32]) -> Vec<Vec3A> {
    let mut out = vec![Vec3A::ZERO; positions.len()];
    for (&p, &id) in positions.iter().zip(ids) {
        out[id as usize] = p;
    }
    out
}

/// Conformations ordered by particle id.
fn conformations_by_id(conformations: &[Conformation], ids: &[u32]) -> Vec<Conformation> {
    let mut out = vec![[0.0; 6]; conformations.len()];
    for (&c, &id) in conformations.iter().zip(ids) {
        out[id as usize] = c;
    }
    out
}

/// Root-mean-square Frobenius distance between two sets of the same particles'
/// conformations (dimensionless: strain).
fn rms_strain(a: &[Conformation], b: &[Conformation]) -> f64 {
    let sum: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| {
            (0..6)
                .map(|k| {
                    let d = f64::from(x[k] - y[k]);
                    // The off-diagonal components count twice in the tensor.
                    if k < 3 {
                        d * d
                    } else {
                        2.0 * d * d
                    }
                })
                .sum::<f64>()
        })
        .sum();
    (sum / a.len().max(1) as f64).sqrt()
}

/// Root-mean-square distance between two states of the same particles, m.
fn rms_distance(a: &[Vec3A], b: &[Vec3A]) -> f64 {
    let sum: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| f64::from(x.distance_squared(*y)))
        .sum();
    (sum / a.len().max(1) as f64).sqrt()
}

struct Run {
    /// Per step: the rms distance (in spacings) of the GPU from the CPU, and of the second CPU
    /// run (`Spread`) from it.
    gpu_distance: Vec<f64>,
    cpu_distance: Vec<f64>,
    /// Per step, where the conformation model runs: the rms strain of the GPU's
    /// conformations from the CPU's, and of the second CPU run's.
    gpu_strain: Vec<f64>,
    cpu_strain: Vec<f64>,
    /// Per step: the statistics of the CPU, the second CPU run and the GPU.
    stats: Vec<[StepStats; 3]>,
}

/// The second CPU run, which measures the CPU's own spread.
#[derive(Clone, Copy, PartialEq)]
enum Spread {
    /// The same particles given in the reverse order: its counting sort keeps another order
    /// within each cell, so it sums the same terms in another order, as the GPU does.
    Reversed,
    /// The same world with its pair loops on another SIMD path (SSE2 where the reference's is
    /// wider, else the scalar one), which sums in another order and fuses otherwise: for a
    /// world that starts empty and fills from an emitter, where reversing changes nothing.
    OtherPath,
}

fn run(preset: Preset, particles: Option<usize>, steps: usize) -> Run {
    let (scene, params) = preset.build(particles).unwrap();
    run_world(scene, params, steps, Spread::Reversed)
}

fn run_world(scene: Scene, params: SimParams, steps: usize, spread: Spread) -> Run {
    let limits = Limits::default();
    let mut reference = World::new(scene.clone(), params.clone(), &limits).unwrap();
    let n = reference.particle_count();
    let mut other = match spread {
        Spread::Reversed => {
            let reversed = |v: &[Vec3A]| v.iter().rev().copied().collect::<Vec<_>>();
            let mut other = World::with_particles(
                scene.clone(),
                params.clone(),
                reversed(reference.positions()),
                reversed(reference.velocities()),
                &limits,
            )
            .unwrap();
            // Each particle keeps its block's material.
            let sources = reference.rheology_sources().iter().rev().copied().collect();
            other.set_rheology_sources(sources).unwrap();
            other
        }
        Spread::OtherPath => {
            let mut other = World::new(scene.clone(), params.clone(), &limits).unwrap();
            let sse2: Simd = "sse2".parse().unwrap();
            let path = if reference.simd() == sse2 {
                "scalar".parse().unwrap()
            } else {
                sse2
            };
            other.set_simd(path);
            other
        }
    };
    let mut gpu_world = GpuWorld::new(gpu(), scene, params.clone(), &limits).unwrap();
    let spacing = f64::from(params.particle_spacing);
    let mut run = Run {
        gpu_distance: Vec::new(),
        cpu_distance: Vec::new(),
        gpu_strain: Vec::new(),
        cpu_strain: Vec::new(),
        stats: Vec::new(),
    };
    for _ in 0..steps {
        let stats = [
            reference.step().clone(),
            other.step().clone(),
            gpu_world.step().clone(),
        ];
        let base = by_id(reference.positions(), reference.ids());
        let other_ids: Vec<u32> = match spread {
            Spread::Reversed => other.ids().iter().map(|&id| n as u32 - 1 - id).collect(),
            Spread::OtherPath => other.ids().to_vec(),
        };
        let cpu = by_id(other.positions(), &other_ids);
        the_statistics_are_the_particles(&gpu_world, &stats[2]);
        let gpu = by_id(gpu_world.positions(), gpu_world.ids());
        run.gpu_distance.push(rms_distance(&base, &gpu) / spacing);
        run.cpu_distance.push(rms_distance(&base, &cpu) / spacing);
        if !reference.conformations().is_empty() {
            assert_eq!(
                gpu_world.conformations().len(),
                gpu_world.positions().len(),
                "a conformation per particle"
            );
            let base = conformations_by_id(reference.conformations(), reference.ids());
            let cpu = conformations_by_id(other.conformations(), &other_ids);
            let gpu = conformations_by_id(gpu_world.conformations(), gpu_world.ids());
            run.gpu_strain.push(rms_strain(&base, &gpu));
            run.cpu_strain.push(rms_strain(&base, &cpu));
        } else {
            assert!(gpu_world.conformations().is_empty(), "conformations");
        }
        run.stats.push(stats);
    }
    if std::env::var_os("PBF_GPU_SERIES").is_some() {
        for (k, (g, c)) in run.gpu_distance.iter().zip(&run.cpu_distance).enumerate() {
            eprintln!(
                "step {:3}: GPU {g:.3e}, second CPU run {c:.3e} spacings",
                k + 1
            );
        }
        for (k, (g, c)) in run.gpu_strain.iter().zip(&run.cpu_strain).enumerate() {
            eprintln!(
                "step {:3}: GPU {g:.3e}, second CPU run {c:.3e} strain",
                k + 1
            );
        }
    }
    run
}

/// The statistics the GPU summed (`stats`) are those of its particles as read back, measured
/// as the CPU's world measures its own (`World::measure`): up to the f32 sums' round-off,
/// exactly for the counts and the maxima.
fn the_statistics_are_the_particles(world: &GpuWorld, stats: &StepStats) {
    let (x, v, rho) = (world.positions(), world.velocities(), world.densities());
    let params = world.params();
    let n = x.len();
    assert_eq!(stats.particles, n, "particles");
    assert_eq!(rho.len(), n, "a density per particle");
    let count = n.max(1) as f64;
    let speeds2: Vec<f64> = v.iter().map(|v| f64::from(v.length_squared())).collect();
    let errors: Vec<f64> = (rho.iter())
        .map(|&d| f64::from(d / params.rest_density - 1.0))
        .collect();
    let kinetic = 0.5 * f64::from(params.particle_mass()) * speeds2.iter().sum::<f64>();
    let signed = errors.iter().sum::<f64>() / count;
    let compression = errors.iter().map(|e| e.max(0.0)).sum::<f64>() / count;
    let most = |values: &mut dyn Iterator<Item = f64>| values.fold(0.0f64, f64::max);
    let max_speed = most(&mut speeds2.iter().copied()).sqrt();
    let max_compression = most(&mut errors.iter().copied());
    let outside = x
        .iter()
        .filter(|&&p| !world.scene().container.contains(p))
        .count();
    let stretch = (world.conformations().iter())
        .map(|c| f64::from(pbf_sim::conformation::stretch(c)))
        .sum::<f64>()
        / count;
    let close = |what: &str, gpu: f64, cpu: f64, scale: f64| {
        let allowed = 1e-5 * scale.max(cpu.abs());
        assert!(
            (gpu - cpu).abs() <= allowed,
            "{what}: {gpu:e} summed on the GPU, {cpu:e} from its particles (allowed {allowed:e})"
        );
    };
    close("kinetic energy", stats.kinetic_energy, kinetic, 0.0);
    close("max speed", stats.max_speed, max_speed, 0.0);
    // Density errors to 1e-6: the GPU's division rho / rho0 may be 2.5 ulp off (WGSL's
    // accuracy), about 1.5e-7 of each error.
    close("mean density error", stats.mean_density_error, signed, 0.1);
    close("mean compression", stats.mean_compression, compression, 0.1);
    close(
        "max compression",
        stats.max_compression,
        max_compression,
        0.1,
    );
    close("mean stretch", stats.mean_stretch, stretch, 1e-3);
    assert_eq!(stats.outside, outside, "particles outside the container");
}

fn check(name: &str, run: &Run) {
    let last = run.stats.last().unwrap();
    let [reference, _, gpu] = last;
    assert_eq!(gpu.status, WorldStatus::Running, "{name}: {:?}", gpu.status);
    assert_eq!(gpu.particles, reference.particles, "{name}: particles lost");
    assert_eq!(gpu.outside, 0, "{name}");
    for (step, (g, c)) in run.gpu_distance.iter().zip(&run.cpu_distance).enumerate() {
        // Ten times the reordered CPU's spread (the GPU also fuses multiply-adds where the
        // CPU does not: measured up to 4.1 times on lavapipe, when its order within a cell
        // still followed its atomics), or a thousandth of a spacing where that is less (both
        // start at round-off, 1e-7 to 1e-6 spacings after one step, and grow alike). A wrong
        // term shows at once: its error is not round-off.
        let allowed = (10.0 * c).max(1e-3);
        assert!(
            *g <= allowed,
            "{name}, step {}: the GPU is {g:.4} spacings (rms) from the CPU reference, the \
             second CPU run {c:.4}; allowed {allowed:.4}",
            step + 1
        );
    }
    // (Before an emitter's first disc there is nothing to compare.)
    let filled = run
        .stats
        .iter()
        .enumerate()
        .filter(|(_, [r, _, _])| r.particles > 0);
    for (step, [r, _, g]) in filled {
        assert_eq!(
            g.particles,
            r.particles,
            "{name}, step {}: emitted",
            step + 1
        );
        let error = (g.mean_density_error - r.mean_density_error).abs();
        assert!(
            error <= 0.005,
            "{name}, step {}: mean density error {:.5} on the GPU, {:.5} on the CPU",
            step + 1,
            g.mean_density_error,
            r.mean_density_error
        );
        let compression = (g.mean_compression - r.mean_compression).abs();
        assert!(
            compression <= 0.005,
            "{name}, step {}: mean compression {:.5} on the GPU, {:.5} on the CPU",
            step + 1,
            g.mean_compression,
            r.mean_compression
        );
        let neighbours = (g.mean_neighbours - r.mean_neighbours).abs() / r.mean_neighbours;
        assert!(
            neighbours <= 0.02,
            "{name}, step {}: {:.2} neighbours on the GPU, {:.2} on the CPU",
            step + 1,
            g.mean_neighbours,
            r.mean_neighbours
        );
    }
    for (step, (g, c)) in run.gpu_strain.iter().zip(&run.cpu_strain).enumerate() {
        // The same rule for the conformations, with a floor of 1e-4 strain (a ten-thousandth
        // of the largest stretch a landing gel reaches here).
        let allowed = (10.0 * c).max(1e-4);
        assert!(
            *g <= allowed,
            "{name}, step {}: the GPU's conformations are {g:.3e} (rms strain) from the CPU \
             reference's, the second CPU run's {c:.3e}; allowed {allowed:.3e}",
            step + 1
        );
    }
    for (step, [r, _, g]) in run.stats.iter().enumerate() {
        let allowed = (0.05 * r.mean_stretch.abs()).max(1e-4);
        assert!(
            (g.mean_stretch - r.mean_stretch).abs() <= allowed,
            "{name}, step {}: mean stretch {:.5} on the GPU, {:.5} on the CPU",
            step + 1,
            g.mean_stretch,
            r.mean_stretch
        );
    }
    if !run.gpu_strain.is_empty() {
        let ratio = (run.gpu_strain.iter().zip(&run.cpu_strain))
            .filter(|(_, c)| **c > 1e-5)
            .map(|(g, c)| g / c)
            .fold(0.0f64, f64::max);
        let largest = |v: &[f64]| v.iter().copied().fold(0.0f64, f64::max);
        eprintln!(
            "{name}: largest rms strain from the CPU's conformations: GPU {:.3e}, the second \
             CPU run {:.3e}; largest ratio {ratio:.2}",
            largest(&run.gpu_strain),
            largest(&run.cpu_strain)
        );
    }
    let pairs = || run.gpu_distance.iter().zip(&run.cpu_distance);
    let largest = pairs().fold((0.0f64, 0.0f64), |a, (g, c)| (a.0.max(*g), a.1.max(*c)));
    let ratio = pairs()
        .filter(|(_, c)| **c > 1e-4)
        .map(|(g, c)| g / c)
        .fold(0.0f64, f64::max);
    eprintln!(
        "{name}: largest rms distance from the CPU over {} steps: GPU {:.4} spacings, the \
         second CPU run {:.4}; largest ratio GPU / second CPU run {ratio:.2}",
        run.stats.len(),
        largest.0,
        largest.1
    );
}

#[test]
fn the_report_scene_on_the_gpu_follows_the_cpu_for_100_steps() {
    let run = run(Preset::Report2018, None, 100);
    check("report2018", &run);
}

#[test]
fn a_4k_dam_break_on_the_gpu_follows_the_cpu_for_100_steps() {
    let run = run(Preset::DamBreak, Some(4000), 100);
    check("dam_break 4k", &run);
}

#[test]
fn honey_on_the_gpu_follows_the_cpu_viscosity_solve_and_all_for_60_steps() {
    let run = run(Preset::HoneyDrop, Some(2000), 60);
    check("honey_drop 2k", &run);
    // The solve converges as on the CPU: about as many iterations, to the tolerance.
    let (mut gpu_iterations, mut cpu_iterations) = (0u64, 0u64);
    for [cpu, _, gpu] in &run.stats {
        assert!(
            gpu.viscosity_residual <= 1.5e-3,
            "step {}: residual {}",
            gpu.step,
            gpu.viscosity_residual
        );
        gpu_iterations += u64::from(gpu.viscosity_iterations);
        cpu_iterations += u64::from(cpu.viscosity_iterations);
    }
    // (None while the block falls freely: its velocity is uniform, the warm start exact.)
    assert!(gpu_iterations > 0, "no solve took an iteration");
    let ratio = gpu_iterations as f64 / cpu_iterations as f64;
    eprintln!(
        "honey_drop 2k: {gpu_iterations} CG iterations on the GPU, {cpu_iterations} on the CPU"
    );
    assert!(
        (0.8..=1.25).contains(&ratio),
        "{gpu_iterations} against {cpu_iterations}"
    );
}

/// Two runs of the same world on the same adapter are the same bit for bit, step after step:
/// the sort within a cell is stable whatever order the atomics ran in, and every sum (over
/// neighbours, over workgroups) has a fixed order. A splashing dam break would amplify any
/// difference of order to a visible one within these steps; honey covers the viscosity
/// solve, whose iterations past convergence are dispatched empty, and the viscoelastic blobs
/// the conformation model (their tensors compared too).
#[test]
fn two_gpu_runs_of_the_same_world_are_the_same_bit_for_bit() {
    let gpu = gpu();
    let runs = [
        (Preset::DamBreak, 40),
        (Preset::HoneyDrop, 30),
        (Preset::ViscoelasticDrop, 15),
    ];
    for (preset, steps) in runs {
        let (scene, params) = preset.build(Some(2000)).unwrap();
        let limits = Limits::default();
        let mut first =
            GpuWorld::new(Arc::clone(&gpu), scene.clone(), params.clone(), &limits).unwrap();
        let mut second = GpuWorld::new(Arc::clone(&gpu), scene, params, &limits).unwrap();
        for step in 1..=steps {
            let (a, b) = (first.step().clone(), second.step().clone());
            let name = preset.name();
            assert_eq!(a.status, WorldStatus::Running, "{name}, step {step}");
            assert_eq!(
                first.ids(),
                second.ids(),
                "{name}, step {step}: another order"
            );
            assert!(
                bits(first.positions()) == bits(second.positions())
                    && bits(first.velocities()) == bits(second.velocities()),
                "{name}, step {step}: the two runs differ"
            );
            let tensor_bits = |c: &[Conformation]| -> Vec<[u32; 6]> {
                c.iter().map(|t| t.map(f32::to_bits)).collect()
            };
            assert!(
                tensor_bits(first.conformations()) == tensor_bits(second.conformations()),
                "{name}, step {step}: the conformations differ"
            );
            assert_eq!(a.viscosity_iterations, b.viscosity_iterations, "{name}");
            assert_eq!(a.mean_density_error, b.mean_density_error, "{name}");
        }
    }
}

/// Three blobs of honey at 30 °C (the parameters'), honey at 40 °C and water dropped side by
/// side: the solve takes each particle's viscosity from its block's material, each pair's
/// mean, as on the CPU.
#[test]
fn blocks_of_newtonian_materials_on_the_gpu_follow_the_cpu_for_40_steps() {
    let (mut scene, params) = Preset::ViscoelasticDrop.build(Some(1500)).unwrap();
    let params = Material::Honey30C.apply(&params);
    let materials = [None, Some(Material::Honey40C), Some(Material::Water)];
    for (block, material) in scene.blocks.iter_mut().zip(materials) {
        block.material = material.map(|m| m.name().to_string());
    }
    let run = run_world(scene, params, 40, Spread::Reversed);
    check("three newtonian blobs", &run);
    let iterations: u32 = run
        .stats
        .iter()
        .map(|[_, _, gpu]| gpu.viscosity_iterations)
        .sum();
    assert!(iterations > 0, "no solve took an iteration");
}

/// Honey poured from a nozzle 18 cm up: the emitter lets its discs out on the host, as on the
/// CPU, and hands them to the GPU between sub-steps; the stream falls, lands and heaps.
#[test]
fn a_honey_pour_on_the_gpu_follows_the_cpu_as_it_lands_for_24_steps() {
    let (scene, params) = Preset::HoneyPour.build(Some(1000)).unwrap();
    let run = run_world(scene, params, 24, Spread::OtherPath);
    check("honey_pour 1k", &run);
    // It pours for 7 steps; the stream lands at about the 9th.
    let poured = run
        .stats
        .iter()
        .position(|[cpu, _, _]| cpu.particles == 1000);
    assert!(
        poured.is_some_and(|step| step < 10),
        "the pour did not end: {poured:?}"
    );
}

/// The coil's nozzle holds the fluid in its pipe at the nozzle's speed: the thread hangs from
/// it. The held particles are Dirichlet rows of the viscosity solve, on the GPU as on the CPU.
#[test]
fn a_thread_held_in_the_coils_pipe_on_the_gpu_follows_the_cpu_for_20_steps() {
    let (scene, mut params) = Preset::HoneyCoil.build(Some(800)).unwrap();
    // Every recorded CG iteration costs the GPU's reductions even once converged: on lavapipe
    // 500 of them a sub-step would take most of this test's time. The thread's first steps
    // converge in fewer, on both.
    params.viscosity_max_iterations = 150;
    let run = run_world(scene, params, 20, Spread::OtherPath);
    check("honey_coil 800", &run);
    let [cpu, _, gpu] = run.stats.last().unwrap();
    assert!(cpu.viscosity_iterations > 0 && gpu.viscosity_iterations > 0);
}

/// The three blobs of viscoelastic_drop, dropped and landing: a bouncy gel (the parameters'
/// rheology), honey with a little polymer, and a modelling dough with a yield stress. The
/// stored stress, the polymer's part of the solve's viscosity, and each conformation's stretch,
/// relaxation and limits, on the GPU as on the CPU.
#[test]
fn viscoelastic_blobs_on_the_gpu_follow_the_cpu_conformations_and_all_for_30_steps() {
    let (scene, params) = Preset::ViscoelasticDrop.build(Some(1500)).unwrap();
    let run = run_world(scene, params, 30, Spread::Reversed);
    check("viscoelastic_drop 1.5k", &run);
    // The blobs have landed and the polymer is stretched: the comparison is of something.
    let [cpu, _, gpu] = run.stats.last().unwrap();
    eprintln!(
        "viscoelastic_drop 1.5k: mean stretch {:.4} on the CPU, {:.4} on the GPU",
        cpu.mean_stretch, gpu.mean_stretch
    );
    assert!(cpu.mean_stretch > 1e-3, "{}", cpu.mean_stretch);
}

/// A gel whose rheology is the parameters' alone (no block names a material), so the
/// uniforms carry it; switched off and on again live, as on the CPU: off forgets the stretch,
/// on starts every particle unstretched.
#[test]
fn a_gel_of_the_parameters_on_the_gpu_follows_the_cpu_and_switches_live() {
    let (mut scene, params) = Preset::ViscoelasticDrop.build(Some(1000)).unwrap();
    for block in &mut scene.blocks {
        block.material = None;
    }
    let run = run_world(scene.clone(), params.clone(), 16, Spread::Reversed);
    check("a gel of the parameters", &run);
    let limits = Limits::default();
    let mut world = GpuWorld::new(gpu(), scene, params.clone(), &limits).unwrap();
    for _ in 0..12 {
        world.step();
    }
    assert!(world.stats().mean_stretch > 1e-3, "{:?}", world.stats());
    let newtonian = SimParams {
        rheology: pbf_sim::Rheology::Newtonian,
        ..params.clone()
    };
    world.set_params(newtonian).unwrap();
    assert!(world.conformations().is_empty());
    world.step();
    assert!(world.conformations().is_empty());
    assert_eq!(world.stats().mean_stretch, 0.0);
    world.set_params(params).unwrap();
    let n = world.positions().len();
    assert_eq!(
        world.conformations(),
        vec![[1.0, 1.0, 1.0, 0.0, 0.0, 0.0]; n]
    );
    world.step();
    assert_eq!(world.stats().status, WorldStatus::Running);
    assert!(world.stats().mean_stretch > 0.0, "{:?}", world.stats());
}

#[test]
fn a_world_the_gpu_cannot_step_is_refused_naming_the_field() {
    let gpu = gpu();
    // More pipes than the uniforms hold.
    let (mut scene, params) = Preset::HoneyCoil.build(Some(1000)).unwrap();
    scene.emitters = vec![scene.emitters[0].clone(); 5];
    let Err(GpuError::Sim(sim)) =
        GpuWorld::new(Arc::clone(&gpu), scene, params, &Limits::default())
    else {
        panic!("five pipes were accepted");
    };
    assert_eq!(sim.field(), "emitters[4].tube_length", "{sim}");
    let (scene, _) = Preset::Report2018.build(None).unwrap();
    let bad = SimParams {
        iterations: 0,
        ..SimParams::default()
    };
    let Err(GpuError::Sim(_)) = GpuWorld::new(gpu, scene, bad, &Limits::default()) else {
        panic!("invalid parameters were accepted");
    };
}

#[test]
fn parameters_changed_between_steps_take_effect_and_a_new_radius_regrids() {
    let gpu = gpu();
    let timestamps = gpu.has_timestamps();
    let (scene, params) = Preset::DamBreak.build(Some(2000)).unwrap();
    let mut world = GpuWorld::new(gpu, scene, params.clone(), &Limits::default()).unwrap();
    for _ in 0..5 {
        world.step();
    }
    let times = world.stats().stage_ms;
    eprintln!("stage times (timestamps: {timestamps}): {times:?}");
    if timestamps {
        // Each stage took some time, and all of them no more than the whole step did.
        for (stage, ms) in times.named() {
            assert!(stage == "viscosity" || ms > 0.0, "{stage}: {ms} ms");
        }
        assert!(times.total() <= world.last_step_wall_ms(), "{times:?}");
    }
    let before = world.stats().mean_neighbours;
    world
        .set_params(SimParams {
            smoothing_radius: params.smoothing_radius * 1.5,
            ..params.clone()
        })
        .unwrap();
    world.step();
    let after = world.stats().mean_neighbours;
    assert!(
        after > 2.0 * before,
        "h x 1.5: {before:.1} neighbours before, {after:.1} after"
    );
    assert_eq!(world.stats().status, WorldStatus::Running);
    let spacing = world.set_params(SimParams {
        particle_spacing: 0.1,
        ..params
    });
    assert!(spacing.is_err());
}
