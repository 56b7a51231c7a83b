//! The recording benchmark: what recording costs the solver, and what it writes.
//!
//! `cargo run --release --example record_bench [-- PARTICLES STEPS ROUNDS]` (default
//! 128000 15 3)
//!
//! A `dam_break` world of PARTICLES particles is stepped STEPS steps per window, in three
//! conditions: not recording, recording every step with zstd chunks (the default), and
//! recording every step with uncompressed chunks. Every window starts from a freshly built
//! world, so every window does the same solver work (the solver is deterministic); the
//! conditions run ROUNDS times, in alternating order. Each step is timed from before
//! `World::step` to after the frame is handed to the recorder (`Recorder::record`, which
//! blocks when the writer is behind), and the window's wall time runs until the file is
//! finished. Printed, per condition: the median ms per step, the slowdown against not
//! recording, bytes per frame, and the MB/s that reached the file (bytes over the window's
//! wall time, finish included). Last, the writer alone: 40 frames of one world handed over as
//! fast as it takes them (its capacity in ms per frame and MB/s, with and without zstd).

use std::path::PathBuf;
use std::time::{Instant, SystemTime};

use pbf_record::{FrameIn, RecordOptions, Recorder, RecordingStart};
use pbf_sim::{Limits, Preset, World};
use pbf_validate::bench::median;

#[derive(Clone, Copy, PartialEq)]
enum Condition {
    Off,
    Zstd,
    Plain,
}

impl Condition {
    fn name(self) -> &'static str {
        match self {
            Condition::Off => "not recording",
            Condition::Zstd => "recording, zstd",
            Condition::Plain => "recording, uncompressed",
        }
    }
}

#[derive(Default)]
struct Totals {
    step_ms: Vec<f64>,
    bytes: u64,
    frames: u64,
    wall_s: f64,
}

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("PARTICLES STEPS ROUNDS are numbers"))
        .collect();
    let particles = args.first().copied().unwrap_or(128_000);
    let steps = args.get(1).copied().unwrap_or(15);
    let rounds = args.get(2).copied().unwrap_or(3);
    let dir: PathBuf =
        std::env::temp_dir().join(format!("pbf-record-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temporary directory");
    let (scene, params) = Preset::DamBreak
        .build(Some(particles))
        .expect("the dam break builds");
    let limits = Limits {
        max_particles: usize::MAX,
    };
    let conditions = [Condition::Off, Condition::Zstd, Condition::Plain];
    let mut totals: Vec<Totals> = conditions.iter().map(|_| Totals::default()).collect();
    let threads = rayon::current_num_threads();
    println!(
        "dam_break, {particles} particles, {steps} steps a window, {rounds} rounds, {threads} solver threads"
    );
    let mut window = 0;
    for round in 0..rounds {
        let order: Vec<usize> = if round % 2 == 0 {
            (0..conditions.len()).collect()
        } else {
            (0..conditions.len()).rev().collect()
        };
        for index in order {
            let condition = conditions[index];
            let mut world =
                World::new(scene.clone(), params.clone(), &limits).expect("a valid world");
            let path = dir.join(format!("w{window}.mcap"));
            window += 1;
            let recorder = (condition != Condition::Off).then(|| {
                Recorder::create(
                    &path,
                    "bench",
                    RecordingStart {
                        session: "bench".into(),
                        scene: scene.clone(),
                        params: params.clone(),
                        started: SystemTime::now(),
                    },
                    RecordOptions {
                        compression: condition == Condition::Zstd,
                        ..RecordOptions::default()
                    },
                )
                .expect("the recording starts")
            });
            let started = Instant::now();
            for _ in 0..steps {
                let t = Instant::now();
                world.step();
                if let Some(recorder) = &recorder {
                    recorder
                        .record(FrameIn::of_world(&world, true))
                        .expect("the frame is taken");
                }
                totals[index].step_ms.push(t.elapsed().as_secs_f64() * 1e3);
            }
            if let Some(recorder) = recorder {
                let status = recorder.finish();
                totals[index].bytes += status.bytes;
                totals[index].frames += status.frames;
            }
            totals[index].wall_s += started.elapsed().as_secs_f64();
            let _ = std::fs::remove_file(&path);
        }
    }
    let base = median(&mut totals[0].step_ms.clone());
    println!(
        "{:<26} {:>12} {:>10} {:>16} {:>10}",
        "condition", "ms/step", "slowdown", "bytes/frame", "MB/s"
    );
    for (condition, t) in conditions.iter().zip(&mut totals) {
        let ms = median(&mut t.step_ms);
        let (per_frame, rate) = match t.bytes.checked_div(t.frames) {
            Some(per_frame) => (
                per_frame.to_string(),
                format!("{:.1}", t.bytes as f64 / t.wall_s / 1e6),
            ),
            None => ("-".into(), "-".into()),
        };
        println!(
            "{:<26} {:>12.1} {:>9.1}% {:>16} {:>10}",
            condition.name(),
            ms,
            (ms / base - 1.0) * 100.0,
            per_frame,
            rate
        );
    }
    println!(
        "raw positions + speeds: {} bytes/frame (16 per particle)",
        particles * 16
    );
    // The writer alone: frames of one world handed over as fast as it takes them, so the
    // figure is the writer thread's capacity (encoding, compression, disk), not the solver's.
    let mut world = World::new(scene.clone(), params.clone(), &limits).expect("a valid world");
    for _ in 0..10 {
        world.step();
    }
    for compression in [true, false] {
        let path = dir.join(format!("alone-{compression}.mcap"));
        let recorder = Recorder::create(
            &path,
            "bench",
            RecordingStart {
                session: "bench".into(),
                scene: scene.clone(),
                params: params.clone(),
                started: SystemTime::now(),
            },
            RecordOptions {
                compression,
                ..RecordOptions::default()
            },
        )
        .expect("the recording starts");
        let frames = 40u64;
        let started = Instant::now();
        for i in 0..frames {
            recorder
                .record(FrameIn {
                    step: i,
                    time: i as f64 * 0.01,
                    positions: world.positions().to_vec(),
                    velocities: Some(world.velocities().to_vec()),
                    conformations: None,
                    stats: world.stats().clone(),
                })
                .expect("the frame is taken");
        }
        let status = recorder.finish();
        let wall = started.elapsed().as_secs_f64();
        println!(
            "writer alone, {}: {:.1} ms/frame, {:.1} MB/s written, {} bytes/frame",
            if compression { "zstd" } else { "uncompressed" },
            wall * 1e3 / frames as f64,
            status.bytes as f64 / wall / 1e6,
            status.bytes / frames
        );
        let _ = std::fs::remove_file(&path);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
