//! Micro benchmarks (divan): one dam-break sub-step and the grid with its neighbour lists at
//! 8k and 32k particles, the stream's frame encoder at 128k, and at 1M and 4M into a new
//! buffer per frame against a kept one (the server's frame buffers).
//!
//! `cargo bench --bench solver`. The headline figures come from `pbf-server bench`.

use divan::Bencher;
use pbf_sim::grid::Grid;
use pbf_sim::neighbours::NeighbourLists;
use pbf_sim::{Limits, Preset, SimParams, World};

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
        lists.build(&grid, &positions, h, world.simd());
    });
}

#[divan::bench(args = ["f32", "q16", "f32+speed", "q16+speed"], sample_count = 30)]
fn encode_frame_128k(bencher: Bencher, variant: &str) {
    let world = dam_break(128_000);
    let speeds: Vec<f32> = world.velocities().iter().map(|v| v.length()).collect();
    let encoding = if variant.starts_with("q16") {
        pbf_proto::Encoding::Q16
    } else {
        pbf_proto::Encoding::F32
    };
    let channel = variant
        .ends_with("speed")
        .then_some((pbf_proto::Channel::Speed, &speeds[..]));
    bencher.bench_local(|| {
        pbf_proto::encode(
            world.step_count(),
            world.time(),
            world.positions(),
            channel,
            encoding,
        )
    });
}

/// A lattice of `count` positions 1 cm apart, 100 a row and 100 rows a layer.
fn lattice(count: usize) -> Vec<glam::Vec3A> {
    (0..count)
        .map(|i| {
            glam::Vec3A::new(
                (i % 100) as f32,
                (i / 100 % 100) as f32,
                (i / 10_000) as f32,
            ) * 0.01
        })
        .collect()
}

/// The stream's f32 frame of 1M and 4M particles into a new buffer per frame, the frame
/// before dropped after the new one is written (the stream's watch cell holds the latest
/// frame until the next replaces it): what the server did before its frame buffers.
#[divan::bench(consts = [1_000_000, 4_000_000], sample_count = 15)]
fn encode_frame_new_buffer<const N: usize>(bencher: Bencher) {
    let positions = lattice(N);
    let mut held = Vec::new();
    bencher.bench_local(|| {
        let frame = pbf_proto::encode(1, 0.0, &positions, None, pbf_proto::Encoding::F32);
        held = frame;
    });
    divan::black_box(held.len());
}

/// The same frames into a buffer kept from the frame before (`encode_into`), as the
/// server's frame buffers give them: the memory is written again, not mapped afresh.
#[divan::bench(consts = [1_000_000, 4_000_000], sample_count = 15)]
fn encode_frame_kept_buffer<const N: usize>(bencher: Bencher) {
    let positions = lattice(N);
    let (mut held, mut spare) = (Vec::new(), Vec::new());
    bencher.bench_local(|| {
        pbf_proto::encode_into(
            &mut spare,
            1,
            0.0,
            &positions,
            None,
            pbf_proto::Encoding::F32,
        );
        std::mem::swap(&mut held, &mut spare);
    });
    divan::black_box(held.len());
}
