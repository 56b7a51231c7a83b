//! Physics checks of the solver: kernels, rest density, hydrostatics, spring-back, settling,
//! and bitwise determinism across thread counts.

mod common;

use common::scenes::{block, closed_box, position_bits, scene};
use glam::Vec3A;
use pbf_sim::kernels::Kernels;
use pbf_sim::{Limits, Preset, Scene, SimParams, Simd, StepStats, World, WorldStatus};

const LIMITS: Limits = Limits {
    max_particles: 1_000_000,
};

/// Water-like parameters at spacing 0.05 m, h = 0.1 m (the dam break's).
fn water(iterations: u32) -> SimParams {
    SimParams {
        iterations,
        ..Preset::DamBreak.params()
    }
}

/// A closed cube of side `side` (m) filled with fluid at rest spacing.
fn filled_cube(side: f32) -> Scene {
    let cube = [side, side, side];
    scene("cube", closed_box(cube), vec![block([0.0; 3], cube)])
}

fn run(world: &mut World, steps: usize) -> StepStats {
    for _ in 0..steps {
        world.step();
    }
    assert_eq!(*world.status(), WorldStatus::Running, "{:?}", world.stats());
    world.stats().clone()
}

// ---------------------------------------------------------------- kernels

#[test]
fn poly6_integrates_to_one_over_its_support() {
    for h in [0.1f32, 0.4, 1.0] {
        let k = Kernels::new(h);
        // Radial midpoint rule: integral of 4 pi r² W(r) dr over [0, h].
        let n = 20_000;
        let dr = f64::from(h) / n as f64;
        let integral: f64 = (0..n)
            .map(|i| {
                let r = (i as f64 + 0.5) * dr;
                4.0 * std::f64::consts::PI * r * r * f64::from(k.poly6((r * r) as f32)) * dr
            })
            .sum();
        assert!((integral - 1.0).abs() < 1e-4, "h = {h}: {integral}");
    }
}

#[test]
fn spiky_integrates_to_one_and_its_gradient_matches_a_finite_difference() {
    let h = 0.1f32;
    let k = Kernels::new(h);
    let n = 20_000;
    let dr = f64::from(h) / n as f64;
    let integral: f64 = (0..n)
        .map(|i| {
            let r = (i as f64 + 0.5) * dr;
            4.0 * std::f64::consts::PI * r * r * f64::from(k.spiky(r as f32)) * dr
        })
        .sum();
    assert!((integral - 1.0).abs() < 1e-4, "{integral}");
    for &(x, y, z) in &[
        (0.01f32, 0.02, 0.03),
        (0.05, -0.01, 0.0),
        (-0.07, 0.02, 0.04),
    ] {
        let r = Vec3A::new(x, y, z);
        let analytic = k.spiky_grad(r, r.length());
        let eps = 1e-4f32;
        for axis in 0..3 {
            let mut plus = r;
            let mut minus = r;
            plus[axis] += eps;
            minus[axis] -= eps;
            let numeric = (k.spiky(plus.length()) - k.spiky(minus.length())) / (2.0 * eps);
            let scale = analytic.length();
            assert!(
                (numeric - analytic[axis]).abs() < 2e-3 * scale,
                "axis {axis} at {r}: numeric {numeric}, analytic {}",
                analytic[axis]
            );
        }
    }
}

#[test]
fn kernels_vanish_at_and_beyond_h() {
    let k = Kernels::new(0.4);
    assert_eq!(k.poly6(0.4 * 0.4), 0.0);
    assert_eq!(k.poly6(1.0), 0.0);
    assert_eq!(k.spiky(0.4), 0.0);
    let r = Vec3A::new(0.4, 0.0, 0.0);
    assert_eq!(k.spiky_grad(r, 0.4), Vec3A::ZERO);
    assert_eq!(k.spiky_grad(Vec3A::ZERO, 0.0), Vec3A::ZERO);
    assert_eq!(k.wall_density(0.4, 1000.0), 0.0);
    assert_eq!(k.wall_density_slope(0.4, 1000.0), 0.0);
}

#[test]
fn wall_density_is_the_half_space_sum_of_poly6() {
    let (h, rest) = (0.1f32, 1000.0f32);
    let k = Kernels::new(h);
    assert!((k.wall_density(0.0, rest) - rest / 2.0).abs() < 1e-2);
    // Brute force: a fine lattice of fluid at rest filling the half-space y < 0.
    let spacing = h / 40.0;
    let mass = rest * spacing.powi(3);
    let n = 41;
    for d in [0.0f32, 0.02, 0.05, 0.08] {
        let mut sum = 0.0f64;
        for i in -n..=n {
            for j in 0..n {
                for l in -n..=n {
                    let p = Vec3A::new(
                        i as f32 * spacing,
                        -(j as f32 + 0.5) * spacing,
                        l as f32 * spacing,
                    );
                    let r = Vec3A::new(0.0, d, 0.0) - p;
                    sum += f64::from(mass * k.poly6(r.length_squared()));
                }
            }
        }
        let analytic = f64::from(k.wall_density(d, rest));
        assert!(
            (sum - analytic).abs() < 0.01 * f64::from(rest),
            "d = {d}: {sum} vs {analytic}"
        );
        let e = 1e-4;
        let numeric = (k.wall_density(d + e, rest) - k.wall_density((d - e).max(0.0), rest))
            / (d + e - (d - e).max(0.0));
        let slope = k.wall_density_slope(d, rest);
        assert!(
            (numeric - slope).abs() < 0.01 * slope.abs(),
            "d = {d}: {numeric} vs {slope}"
        );
    }
}

// ---------------------------------------------------------------- rest density

/// The poly6 sum over a cubic lattice at spacing s, in units of rest density (m = rho_0 s³).
fn lattice_density_ratio(h_per_spacing: i32) -> f64 {
    let h = f64::from(h_per_spacing);
    let norm = 315.0 / (64.0 * std::f64::consts::PI * h.powi(9));
    let n = h_per_spacing + 1;
    let mut sum = 0.0;
    for i in -n..=n {
        for j in -n..=n {
            for l in -n..=n {
                let r2 = f64::from(i * i + j * j + l * l);
                if r2 < h * h {
                    sum += norm * (h * h - r2).powi(3);
                }
            }
        }
    }
    sum
}

#[test]
fn a_lattice_at_rest_spacing_has_rest_density_in_its_interior() {
    // The discrete lattice sum of poly6 differs from its integral (exactly 1) by the
    // quadrature error of a kernel sampled 2 to 4 times per radius: +0.98 % at h = 2 s,
    // +0.22 % at 3 s, 0.00 % at 4 s. The solver's interior must read exactly that, and at
    // h = 2 s the constraint then holds a settled fluid 0.3 % wider than the lattice.
    for h_per_spacing in [2, 4] {
        let spacing = 0.1f32;
        let params = SimParams {
            particle_spacing: spacing,
            smoothing_radius: spacing * h_per_spacing as f32,
            gravity: [0.0; 3],
            iterations: 1,
            ..SimParams::default()
        };
        let side = 16.0 * spacing;
        let mut world = World::new(filled_cube(side), params, &LIMITS).unwrap();
        // One step with Table 1's soft relaxation barely moves the lattice.
        world.step();
        let expected = lattice_density_ratio(h_per_spacing) - 1.0;
        assert!(expected.abs() < 0.0099, "lattice sum {expected}");
        // Interior particles (more than h from every wall) read the lattice sum.
        let h = world.params().smoothing_radius;
        let rest = world.params().rest_density;
        let densities: Vec<f32> = world.densities().collect();
        let mut interior = 0;
        for (p, d) in world.positions().iter().zip(&densities) {
            let wall_distance = p.min_element().min((Vec3A::splat(side) - *p).min_element());
            if wall_distance > h {
                interior += 1;
                let error = f64::from(d / rest - 1.0);
                assert!(
                    (error - expected).abs() < 1e-3,
                    "h = {h_per_spacing} s: {error} at {p}, lattice sum {expected}"
                );
            }
        }
        assert!(interior > 100);
        // With the walls' virtual fluid the whole block reads the same within a few 1e-3
        // (edges and corners combine walls approximately; see Walls::term).
        let mean = world.stats().mean_density_error;
        assert!(
            (mean - expected).abs() < 3e-3,
            "h = {h_per_spacing} s: mean density error {mean}, lattice sum {expected}"
        );
    }
}

#[test]
fn a_settled_block_neither_expands_nor_implodes() {
    // A block at rest in a box that fits it, no gravity: nothing should move noticeably.
    let params = SimParams {
        gravity: [0.0; 3],
        ..water(4)
    };
    let spacing = params.particle_spacing;
    let side = 12.0 * spacing;
    let mut world = World::new(filled_cube(side), params, &LIMITS).unwrap();
    let extent = |world: &World| {
        let (lo, hi) = bounds(world);
        hi - lo
    };
    let start = extent(&world);
    let stats = run(&mut world, 200);
    let end = extent(&world);
    // Neither expands nor implodes: the block keeps its density within 2 % (measured: from
    // the lattice's +1.0 % to -1.1 %) and comes to rest. Its outer layers move a quarter
    // spacing toward the walls (measured: the extent grows by 0.026 m = 0.52 spacing), since
    // the walls push back with the particle's own lambda only (see constraint.rs); the bound
    // is one spacing.
    assert!(
        (end - start).abs().max_element() < spacing,
        "extent {start} -> {end}"
    );
    assert!(stats.mean_compression < 0.01, "{}", stats.mean_compression);
    assert!(
        stats.mean_density_error > -0.02,
        "{}",
        stats.mean_density_error
    );
    assert!(stats.max_speed < 0.05, "{}", stats.max_speed);
}

fn bounds(world: &World) -> (Vec3A, Vec3A) {
    world
        .positions()
        .iter()
        .fold((Vec3A::MAX, Vec3A::MIN), |(lo, hi), &p| {
            (lo.min(p), hi.max(p))
        })
}

// ---------------------------------------------------------------- hydrostatics

/// A column 30 particles deep (1.5 m) in a box that fits its 10 x 10 footprint, settled for
/// 4 s at 4 sub-steps per 1/60 s frame (dt = 1/240 s).
fn settled_column(iterations: u32) -> (World, Vec<f64>) {
    settled_column_with(iterations, 1.0)
}

/// [`settled_column`] with its iterations over-relaxed by `over_relaxation`.
fn settled_column_with(iterations: u32, over_relaxation: f32) -> (World, Vec<f64>) {
    let params = SimParams {
        substeps: 4,
        over_relaxation,
        ..water(iterations)
    };
    let spacing = params.particle_spacing;
    let (width, depth) = (10.0 * spacing, 30.0 * spacing);
    let scene = scene(
        "column",
        closed_box([width, depth * 1.5, width]),
        vec![block([0.0; 3], [width, depth, width])],
    );
    let mut world = World::new(scene, params, &LIMITS).unwrap();
    let mut energies = Vec::new();
    for _ in 0..8 {
        run(&mut world, 30);
        energies.push(world.stats().kinetic_energy);
    }
    (world, energies)
}

#[test]
fn a_hydrostatic_column_holds_rest_density_at_four_iterations() {
    let (world, energies) = settled_column(4);
    let stats = world.stats();
    assert_eq!(stats.particles, 3000);
    assert_eq!(stats.outside, 0);
    assert!(
        stats.mean_compression < 0.01,
        "mean compression {}",
        stats.mean_compression
    );
    // Kinetic energy decays from the settling transient (measured: to a quarter of the first
    // half-second's; what remains is the jitter of a 4-iteration solve, about 0.1 m/s rms).
    let first = energies[0];
    let last = *energies.last().unwrap();
    assert!(last < 0.4 * first, "energy {energies:?}");
    // The fill height stays near V / A (the lattice's top particle at 1.475 m). The outer
    // layers settle closer to the walls than on the lattice, so the column sits a little
    // lower; two spacings bound it (1.1 measured at 4 iterations).
    let top = world
        .positions()
        .iter()
        .map(|p| p.y)
        .fold(f32::MIN, f32::max);
    let spacing = world.params().particle_spacing;
    assert!(
        (top - (1.5 - spacing / 2.0)).abs() < 2.0 * spacing,
        "top {top}"
    );
}

#[test]
fn more_iterations_hold_a_column_closer_to_rest_density() {
    let errors: Vec<f64> = [2, 8]
        .iter()
        .map(|&n| settled_column(n).0.stats().mean_compression)
        .collect();
    assert!(errors[1] < errors[0], "{errors:?}");
}

/// Over-relaxation buys what iterations buy, at a price: at 4 iterations the column holds
/// closer to rest density with omega 1.5 than with plain Jacobi, nothing is lost, and it still
/// settles, but with more jitter left. (Measured: mean compression 0.49 % to 0.20 %, the last
/// half-second's kinetic energy 2.0 to 5.3 J, so about 1.6 times the rms speed. At 2
/// iterations omega 1.5 boils: 120 to 620 J against 2 to 9 J.)
#[test]
fn over_relaxation_holds_a_column_closer_at_the_same_iterations_with_more_jitter() {
    let (plain, plain_energies) = settled_column_with(4, 1.0);
    let (over, energies) = settled_column_with(4, 1.5);
    let (plain_error, error) = (
        plain.stats().mean_compression,
        over.stats().mean_compression,
    );
    assert!(
        error < 0.6 * plain_error,
        "mean compression {plain_error} -> {error}"
    );
    assert_eq!(over.stats().outside, 0);
    let (plain_last, last) = (*plain_energies.last().unwrap(), *energies.last().unwrap());
    assert!(last < 0.7 * energies[0], "energy {energies:?}");
    // The price, bounded: the jitter may grow, but not into a boil.
    assert!(
        last < 5.0 * plain_last,
        "energy {plain_energies:?} -> {energies:?}"
    );
}

// ---------------------------------------------------------------- spring-back, settling

#[test]
fn a_compressed_block_springs_back_to_rest_spacing() {
    // 10³ particles packed at 0.8 of the rest spacing (about twice the rest density) in the
    // corner of a closed box that holds them at rest spacing. They must spread to fill it at
    // rest density. Without the 1 / rest_density of the constraint gradient, lambda is
    // rest_density² too small and the block stays packed.
    let params = SimParams {
        gravity: [0.0; 3],
        ..water(4)
    };
    let spacing = params.particle_spacing;
    let n = 10;
    let packed = 0.8 * spacing;
    let origin = Vec3A::splat(packed / 2.0);
    let mut positions = Vec::new();
    for x in 0..n {
        for y in 0..n {
            for z in 0..n {
                positions.push(origin + Vec3A::new(x as f32, y as f32, z as f32) * packed);
            }
        }
    }
    let velocities = vec![Vec3A::ZERO; positions.len()];
    let side = n as f32 * spacing;
    let scene = scene("compressed", closed_box([side, side, side]), vec![]);
    let extent = |world: &World| {
        let (lo, hi) = world
            .positions()
            .iter()
            .fold((Vec3A::MAX, Vec3A::MIN), |(lo, hi), &p| {
                (lo.min(p), hi.max(p))
            });
        (hi - lo).min_element()
    };
    let mut world = World::with_particles(scene, params, positions, velocities, &LIMITS).unwrap();
    let packed_extent = extent(&world);
    // 4 s: the last of the spreading's slow sloshing decays slowly. The largest speed after
    // 3 s was 0.085 to 0.100 m/s depending on the SIMD path's round-off, after 4 s 0.050 to
    // 0.066 (after 5 s 0.034 to 0.038).
    let stats = run(&mut world, 240);
    let rest_extent = (n - 1) as f32 * spacing;
    assert!((packed_extent - (n - 1) as f32 * packed).abs() < 1e-4);
    assert!(
        extent(&world) > 0.95 * rest_extent,
        "extent {} m, rest {rest_extent} m",
        extent(&world)
    );
    assert!(stats.mean_compression < 0.01, "{}", stats.mean_compression);
    assert!(
        stats.max_speed < 0.1,
        "still moving at {} m/s",
        stats.max_speed
    );
}

#[test]
fn the_report2018_block_comes_to_rest_inside_its_box() {
    let (scene, params) = Preset::Report2018.build(None).unwrap();
    assert_eq!(params, SimParams::default());
    let mut world = World::new(scene, params, &LIMITS).unwrap();
    assert_eq!(world.particle_count(), 512);
    let mut max_outside = 0;
    for _ in 0..1500 {
        max_outside = max_outside.max(world.step().outside);
    }
    let stats = world.stats();
    assert_eq!(max_outside, 0);
    assert_eq!(*world.status(), WorldStatus::Running);
    assert!(
        stats.max_speed < 0.05,
        "still moving at {} m/s",
        stats.max_speed
    );
    let container = &world.scene().container;
    assert!(world.positions().iter().all(|&p| container.contains(p)));
    // At rest on the floor: nothing above the walls.
    assert!(world.positions().iter().all(|p| p.y < container.max[1]));
}

// ---------------------------------------------------------------- SIMD code generation

/// Every lane operation of the wide paths is an instruction in its kernel, never a call.
///
/// An intrinsic is only inlined into code compiled with its target features: the kernels get
/// them from pbf-sim's `dispatch` entries, but a closure written inside a kernel is a function
/// of its own, without them, unless it is inlined first. When it is not, each `_mm256_*`
/// becomes a call that passes its vectors through memory: the AVX2 neighbour search ran 6 to 7
/// times slower so (a closure handed to the grid's run visitor, on a Zen 3 CPU), with the same
/// results, so only the code can show it. This disassembles this test binary, which links the
/// solver's kernels on every path (the tests here step worlds), and names each pbf-sim
/// function that calls an intrinsic. Here and not in pbf-sim, which runs no processes.
#[test]
#[cfg(all(target_os = "linux", target_arch = "x86_64"))]
fn no_lane_operation_of_the_solver_is_called_out_of_line() {
    let exe = std::env::current_exe().expect("the test binary's path");
    let output = std::process::Command::new("objdump")
        .args(["-d", "--no-show-raw-insn", "-C"])
        .arg(&exe)
        .output()
        .expect("objdump (binutils, which the Rust linker needs) runs");
    assert!(
        output.status.success(),
        "objdump failed on {}",
        exe.display()
    );
    let listing = String::from_utf8_lossy(&output.stdout);
    let mut function = "";
    let mut callers = std::collections::BTreeSet::new();
    let mut kernels_seen = false;
    for line in listing.lines() {
        if let Some((_, name)) = line.strip_suffix(">:").and_then(|l| l.split_once(" <")) {
            function = name;
            kernels_seen |= function.contains("pbf_sim::dispatch::avx2");
            continue;
        }
        let calls = line.contains("\tcall") || line.contains("\tjmp");
        if calls && function.contains("pbf_sim") && line.contains("core_arch::x86") {
            callers.insert(function.to_owned());
        }
    }
    assert!(
        kernels_seen,
        "no AVX2 entry of pbf-sim found in the disassembly"
    );
    assert!(
        callers.is_empty(),
        "SIMD intrinsics called out of line (not inlined) in: {callers:#?}"
    );
}

// ---------------------------------------------------------------- determinism, divergence

fn dam_break_world(threads: usize, steps: usize, simd: Simd) -> World {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let (scene, params) = Preset::DamBreak.build(Some(4000)).unwrap();
        let params = SimParams {
            vorticity: 0.1,
            substeps: 1,
            ..params
        };
        let mut world = World::new(scene, params, &LIMITS).unwrap();
        world.set_simd(simd);
        run(&mut world, steps);
        world
    })
}

fn honey_world(steps: usize, simd: Simd) -> World {
    let (scene, params) = Preset::HoneyDrop.build(Some(3000)).unwrap();
    let mut world = World::new(scene, params, &LIMITS).unwrap();
    world.set_simd(simd);
    run(&mut world, steps);
    world
}

/// Positions by particle id (the world keeps them in grid order, which round-off can change).
fn by_id(world: &World) -> Vec<Vec3A> {
    let mut positions = vec![Vec3A::ZERO; world.positions().len()];
    for (&id, &p) in world.ids().iter().zip(world.positions()) {
        positions[id as usize] = p;
    }
    positions
}

#[test]
fn positions_are_bit_identical_for_one_two_and_three_threads_on_every_simd_path() {
    for simd in Simd::available() {
        let one = position_bits(&dam_break_world(1, 100, simd));
        assert!(
            one == position_bits(&dam_break_world(2, 100, simd)),
            "{simd}: 1 and 2 threads differ"
        );
        if simd == Simd::best() {
            let three = position_bits(&dam_break_world(3, 100, simd));
            assert!(one == three, "{simd}: 1 and 3 threads differ");
        }
    }
}

/// The wide paths fuse multiply-adds and sum their lanes in another order, so each differs
/// from the reference in the last bits. Before anything collides (honey falling for ten steps,
/// the viscosity solve included) that stays at round-off, and every particle is where the
/// reference put it. Measured on AVX-512 hardware, the largest distance in spacings: 5.5e-6
/// after one step and 4.5e-5 after ten on every path (one ULP of a coordinate near 1 m is
/// 2.4e-6 spacing here); the bounds are four times that.
#[test]
fn every_simd_path_matches_the_reference_to_round_off_until_the_flow_amplifies_it() {
    for (steps, bound) in [(1, 2e-5), (10, 2e-4)] {
        let reference = honey_world(steps, Simd::REFERENCE);
        let spacing = reference.params().particle_spacing;
        for simd in Simd::available() {
            let world = honey_world(steps, simd);
            let largest = by_id(&world)
                .iter()
                .zip(by_id(&reference))
                .map(|(a, b)| a.distance(b) / spacing)
                .fold(0.0f32, f32::max);
            assert!(
                largest <= bound,
                "{simd}, {steps} steps: a particle is {largest:.2e} spacings from the reference"
            );
        }
    }
}

/// After the impact, round-off grows like any small difference in a splashing flow (by about
/// ten times every two steps in the dam break; after 100 honey steps the median particle is a
/// quarter spacing from the reference's), so paths are compared by what the flow does, not
/// particle by particle: the centre of mass and the mean radius within 5 % of a spacing, the
/// mean compression and the kinetic energy within 25 % (measured: 8 % and 9 % apart, the
/// splash's own scatter).
#[test]
fn every_simd_path_gives_the_reference_flow_after_the_impact() {
    let summary = |world: &World| {
        let n = world.positions().len() as f32;
        let centre = world.positions().iter().copied().sum::<Vec3A>() / n;
        let spread = world
            .positions()
            .iter()
            .map(|p| Vec3A::new(p.x - centre.x, 0.0, p.z - centre.z).length())
            .sum::<f32>()
            / n;
        (centre.y, spread)
    };
    let mut reference = honey_world(100, Simd::REFERENCE);
    let (height, spread) = summary(&reference);
    let stats = run(&mut reference, 1);
    for simd in Simd::available() {
        let mut world = honey_world(100, simd);
        let (h, s) = summary(&world);
        let own = run(&mut world, 1);
        let spacing = world.params().particle_spacing;
        assert!(
            (h - height).abs() <= 0.05 * spacing,
            "{simd}: centre of mass at {h} m, reference {height} m"
        );
        assert!(
            (s - spread).abs() <= 0.05 * spacing,
            "{simd}: mean radius {s} m, reference {spread} m"
        );
        assert!(
            (own.mean_compression - stats.mean_compression).abs() <= 0.25 * stats.mean_compression,
            "{simd}: mean compression {} against {}",
            own.mean_compression,
            stats.mean_compression
        );
        assert!(
            (own.kinetic_energy - stats.kinetic_energy).abs() <= 0.25 * stats.kinetic_energy,
            "{simd}: kinetic energy {} J against {} J",
            own.kinetic_energy,
            stats.kinetic_energy
        );
    }
}

#[test]
fn non_finite_particles_are_refused_when_the_world_is_built() {
    let (scene, params) = Preset::Report2018.build(None).unwrap();
    let mut positions: Vec<Vec3A> = scene.blocks[0].positions(params.particle_spacing);
    positions[7] = Vec3A::new(f32::NAN, 1.0, 1.0);
    let velocities = vec![Vec3A::ZERO; positions.len()];
    let error = World::with_particles(scene, params, positions, velocities, &LIMITS)
        .err()
        .expect("a NaN position is refused");
    assert_eq!(error.field(), "particles[7]");
}

#[test]
fn stats_report_stage_times_and_counts() {
    let (scene, params) = Preset::DamBreak.build(Some(2000)).unwrap();
    let mut world = World::new(scene.clone(), params.clone(), &LIMITS).unwrap();
    let stats = run(&mut world, 3);
    assert_eq!(stats.step, 3);
    assert_eq!(stats.particles, 2000);
    assert!((stats.time - 3.0 / 60.0).abs() < 1e-6);
    for (name, ms) in stats.stage_ms.named() {
        // No viscosity, no viscosity solve.
        if name == "viscosity" {
            assert_eq!(ms, 0.0);
            assert_eq!(stats.viscosity_iterations, 0);
        } else {
            assert!(ms > 0.0, "{name} took no time");
        }
    }
    let honey = SimParams {
        viscosity: 19.0,
        ..params
    };
    let mut world = World::new(scene, honey, &LIMITS).unwrap();
    let viscous = run(&mut world, 3);
    assert!(viscous.stage_ms.viscosity > 0.0, "{viscous:?}");
    assert!(viscous.viscosity_iterations > 0, "{viscous:?}");
    assert!(stats.mean_neighbours > 10.0, "{}", stats.mean_neighbours);
    assert!(stats.kinetic_energy > 0.0);
}
