//! pbf-server against salva3d 0.11 (DFSPH) on the same dam-break particles, in one process,
//! alternating steps so both see the same machine state.
//!
//! Equal work: one sub-step of 1/120 s each from the start of the flow; pbf-server at its bench
//! settings (4 density iterations), salva with 4 pressure and 1 divergence iterations (fixed:
//! min = max), particle radius 0.025 m (spacing 0.05 m) and kernel radius 0.1 m, its walls as two
//! layers of boundary particles. Salva splits a step by its CFL rule; its figure is per internal
//! sub-step. Usage: peer-salva [particles,...] [steps]

use std::time::Instant;

use nalgebra::Vector3;
use pbf_sim::{Limits, Preset, SimParams, World};
use salva3d::object::interaction_groups::InteractionGroups;
use salva3d::object::{Boundary, Fluid};
use salva3d::solver::{DFSPHSolver, DfsphParameters};
use salva3d::LiquidWorld;

fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let sizes: Vec<usize> = args
        .get(1)
        .map(|s| {
            s.split(',')
                .map(|n| n.parse().expect("a particle count"))
                .collect()
        })
        .unwrap_or_else(|| vec![8000, 32000, 128000]);
    let steps: usize = args
        .get(2)
        .map(|s| s.parse().expect("a step count"))
        .unwrap_or(20);
    println!(
        "threads {}; median ms per 1/120 s sub-step over {steps} sub-steps after 3 of warm-up",
        rayon::current_num_threads()
    );
    for particles in sizes {
        let (scene, params) = Preset::DamBreak.build(Some(particles)).expect("preset");
        let params = SimParams {
            time_step: 1.0 / 120.0,
            substeps: 1,
            ..params
        };
        let spacing = params.particle_spacing;
        let positions = scene.blocks[0].positions(spacing);
        let container = scene.container.clone();
        let mut ours = World::new(
            scene,
            params,
            &Limits {
                max_particles: particles,
            },
        )
        .expect("world");

        let radius = spacing / 2.0;
        let dfsph = DfsphParameters {
            min_pressure_iter: 4,
            max_pressure_iter: 4,
            min_divergence_iter: 1,
            max_divergence_iter: 1,
            ..DfsphParameters::default()
        };
        let solver: DFSPHSolver = DFSPHSolver::with_parameters(dfsph);
        // h = radius x smoothing factor x 2 = 0.1 m.
        let mut theirs = LiquidWorld::new(solver, radius, 2.0, 1.0);
        let fluid_points = positions
            .iter()
            .map(|p| Vector3::new(p.x, p.y, p.z))
            .collect();
        theirs.add_fluid(Fluid::new(
            fluid_points,
            radius,
            1000.0,
            InteractionGroups::all(),
        ));
        theirs.add_boundary(Boundary::new(
            tank_walls(&container, spacing),
            InteractionGroups::all(),
        ));

        let gravity = Vector3::new(0.0, -9.81, 0.0);
        let (mut ours_ms, mut theirs_ms) = (Vec::new(), Vec::new());
        let mut substeps = 0usize;
        for step in 0..steps + 3 {
            let started = Instant::now();
            ours.step();
            let ours_elapsed = started.elapsed().as_secs_f64() * 1e3;
            let started = Instant::now();
            theirs.step(1.0 / 120.0, &gravity);
            let theirs_elapsed = started.elapsed().as_secs_f64() * 1e3;
            if step >= 3 {
                ours_ms.push(ours_elapsed);
                let n = theirs.counters.nsubsteps.max(1);
                substeps += n;
                theirs_ms.push(theirs_elapsed / n as f64);
            }
        }
        let (a, b) = (median(&mut ours_ms), median(&mut theirs_ms));
        println!(
            "{particles:>7} particles: pbf-server {a:8.2} ms, salva3d {b:8.2} ms per sub-step ({:.2} internal sub-steps per step), salva / pbf-server = {:.2}",
            substeps as f64 / steps as f64,
            b / a
        );
    }
}

/// Two layers of boundary particles at the spacing behind the floor and the four side walls.
fn tank_walls(container: &pbf_sim::Container, spacing: f32) -> Vec<Vector3<f32>> {
    let (lo, hi) = (container.min, container.max);
    let mut points = Vec::new();
    let count = |a: usize| ((hi[a] - lo[a]) / spacing).round() as i32;
    // x, y, z sites from 2 layers outside to 2 outside on the far side (walls reach 0.5 m
    // above the fluid's start in y; the open top is left open).
    let height = count(1).min((1.6 / spacing) as i32);
    for ix in -2..count(0) + 2 {
        for iy in -2..height {
            for iz in -2..count(2) + 2 {
                let inside_x = (0..count(0)).contains(&ix);
                let inside_z = (0..count(2)).contains(&iz);
                let inside_y = iy >= 0;
                if inside_x && inside_z && inside_y {
                    continue;
                }
                let at = |i: i32, a: usize| lo[a] + (i as f32 + 0.5) * spacing;
                points.push(Vector3::new(at(ix, 0), at(iy, 1), at(iz, 2)));
            }
        }
    }
    points
}
