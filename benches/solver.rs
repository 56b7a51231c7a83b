//! Criterion-style micro benchmarks (divan) of the solver: one dam-break sub-step and the grid
//! with its neighbour lists, at 8k and 32k particles.
//!
//! `cargo bench --bench solver`. The headline figures come from `pbf-server bench`.

use divan::Bencher;
use pbf_server::sim::grid::Grid;
use pbf_server::sim::neighbours::NeighbourLists;
use pbf_server::sim::{Limits, Preset, SimParams, World};

fn main() {
    divan::main();
}

fn dam_break(particles: usize) -> World {
    let (scene, params) = Preset::DamBreak.build(Some(particles)).expect("preset");
    let params = SimParams {
        time_step: 1.0 / 120.0,
        substeps: 1,
        ..params
    };
    let mut world = World::new(scene, params, &Limits::default()).expect("world");
    // Let the column start to fall, so the lists are those of a moving flow.
    for _ in 0..10 {
        world.step();
    }
    world
}

#[divan::bench(args = [8000, 32000], sample_count = 20)]
fn substep(bencher: Bencher, particles: usize) {
    let mut world = dam_break(particles);
    bencher.bench_local(|| {
        world.step();
    });
}

#[divan::bench(args = [8000, 32000], sample_count = 20)]
fn grid_and_neighbour_lists(bencher: Bencher, particles: usize) {
    let world = dam_break(particles);
    let positions = world.positions().to_vec();
    let h = world.params().smoothing_radius;
    let mut grid = Grid::default();
    let mut lists = NeighbourLists::default();
    bencher.bench_local(|| {
        grid.build(&positions, h);
        lists.build(&grid, &positions, h);
    });
}
