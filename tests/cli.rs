//! The `pbf-server` binary end to end: `run`, `bench` and `export` on good input print (and
//! write) what they promise, and bad input fails with one `error:` line on stderr that names the
//! problem (never a panic).

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use serde_json::Value;

mod common;

use common::binary::Binary;

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// Asserts that `args` succeeds without a panic; returns its stdout.
#[track_caller]
fn succeeds(args: &[&str]) -> String {
    let out = Binary::run(args);
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert!(
        out.status.success(),
        "{args:?} failed ({}):\nstdout: {stdout}\nstderr: {stderr}",
        out.status
    );
    assert!(!stderr.contains("panicked"), "{args:?} panicked:\n{stderr}");
    stdout
}

/// Asserts that `args` fails with exactly one stderr line, starting `error:`, without a panic;
/// returns that line.
#[track_caller]
fn fails(args: &[&str]) -> String {
    let out = Binary::run(args);
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert!(
        !out.status.success(),
        "{args:?} should fail but exited 0:\nstdout: {stdout}\nstderr: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{args:?} panicked:\n{stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(
        lines.len(),
        1,
        "{args:?} should print exactly one line on stderr, got {}:\n{stderr}",
        lines.len()
    );
    assert!(
        lines[0].starts_with("error:"),
        "{args:?}: the stderr line should start with `error:`: {stderr}"
    );
    lines[0].to_string()
}

#[track_caller]
fn assert_mentions(line: &str, words: &[&str]) {
    for word in words {
        assert!(line.contains(word), "{word:?} missing from {line:?}");
    }
}

/// A file under the temporary directory, removed when dropped. The name is unique per process
/// and call, so parallel tests (and parallel test runs) do not collide.
struct TempFile(PathBuf);

impl TempFile {
    fn new(stem: &str, contents: &str) -> Self {
        static NEXT: AtomicUsize = AtomicUsize::new(0);
        let unique = NEXT.fetch_add(1, Ordering::Relaxed);
        let path = std::env::temp_dir().join(format!(
            "pbf-server-cli-{}-{unique}-{stem}.json",
            std::process::id()
        ));
        std::fs::write(&path, contents).expect("write a temporary file");
        Self(path)
    }

    fn path(&self) -> &str {
        self.0.to_str().expect("a UTF-8 temporary path")
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// The only non-empty line of `stdout`, parsed as a JSON object.
#[track_caller]
fn one_json_object(stdout: &str) -> serde_json::Map<String, Value> {
    let lines: Vec<&str> = stdout.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "expected one JSON line, got:\n{stdout}");
    match serde_json::from_str::<Value>(lines[0]) {
        Ok(Value::Object(map)) => map,
        Ok(other) => panic!("expected a JSON object, got {other}"),
        Err(e) => panic!("stdout is not JSON ({e}):\n{stdout}"),
    }
}

// ---------------------------------------------------------------------------------------------
// run
// ---------------------------------------------------------------------------------------------

#[test]
fn run_report2018_json_prints_one_summary_object() {
    let stdout = succeeds(&["run", "--scene", "report2018", "--steps", "20", "--json"]);
    let summary = one_json_object(&stdout);
    assert_eq!(summary["particles"], 512, "{summary:?}");
    assert_eq!(summary["steps"], 20, "{summary:?}");
    assert_eq!(summary["escaped"], 0, "{summary:?}");
    assert_eq!(summary["status"]["state"], "running", "{summary:?}");
    assert_eq!(summary["scene"], "report2018", "{summary:?}");
}

/// `pbf-server run ... | head -c 0`: the reader is gone before the summary is printed. The
/// command ends as Unix tools do (killed by SIGPIPE, nothing on stderr), not with a panic.
#[cfg(unix)]
#[test]
fn a_closed_pipe_ends_a_command_quietly() {
    use std::os::unix::process::ExitStatusExt;
    use std::process::Stdio;
    let mut child = Binary::command()
        .args(["run", "--scene", "report2018", "--steps", "20"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the pbf-server binary runs");
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = text(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.signal(), Some(13), "{:?}: {stderr}", out.status);
}

#[test]
fn run_material_sets_density_and_viscosity_and_params_override_it() {
    let base = ["run", "--scene", "report2018", "--steps", "2", "--json"];
    let with = |extra: &[&str]| {
        let args: Vec<&str> = base.iter().chain(extra).copied().collect();
        one_json_object(&succeeds(&args))["params"].clone()
    };
    let params = with(&["--material", "honey_30c"]);
    assert_eq!(params["rest_density"], 1415.0, "{params}");
    assert_eq!(params["viscosity"], 6.5, "{params}");
    assert_eq!(params["iterations"], 10, "the preset's own: {params}");
    // --params fields override --material.
    let file = TempFile::new("over-material", r#"{"viscosity": 40}"#);
    let params = with(&["--material", "honey_20c", "--params", file.path()]);
    assert_eq!(
        (&params["rest_density"], &params["viscosity"]),
        (&1420.0.into(), &40.0.into())
    );
    // A `material` key inside the params file, with a field beside it.
    let file = TempFile::new(
        "material-key",
        r#"{"rest_density": 1300, "material": "honey_40c"}"#,
    );
    let params = with(&["--params", file.path()]);
    assert_eq!(
        (&params["rest_density"], &params["viscosity"]),
        (&1300.0.into(), &2.0.into())
    );
    // Without a material the preset's parameters are untouched.
    let params = with(&[]);
    assert_eq!(
        (&params["rest_density"], &params["viscosity"]),
        (&1000.0.into(), &0.0.into())
    );
}

#[test]
fn run_dam_break_text_names_the_particle_count() {
    let stdout = succeeds(&[
        "run",
        "--scene",
        "dam_break",
        "--particles",
        "2000",
        "--steps",
        "3",
    ]);
    assert!(stdout.contains("2000 particles"), "{stdout}");
}

// ---------------------------------------------------------------------------------------------
// Bad input: one `error:` line naming the problem
// ---------------------------------------------------------------------------------------------

/// The help's lists of presets and materials are prose: each name the solver knows must be in
/// them.
#[test]
fn the_help_names_every_preset_and_material() {
    let run = succeeds(&["run", "--help"]);
    let bench = succeeds(&["bench", "--help"]);
    for preset in pbf_sim::Preset::ALL {
        assert!(
            run.contains(preset.name()),
            "run --help lacks {}",
            preset.name()
        );
        assert!(
            bench.contains(preset.name()),
            "bench --help lacks {}",
            preset.name()
        );
    }
    for material in pbf_sim::Material::ALL {
        assert!(
            run.contains(material.name()),
            "run --help lacks {}",
            material.name()
        );
    }
}

#[test]
fn an_unknown_scene_lists_the_presets() {
    let line = fails(&["run", "--scene", "no_such_scene", "--steps", "1"]);
    assert_mentions(
        &line,
        &[
            "no_such_scene",
            "report2018",
            "dam_break",
            "honey_drop",
            "honey_pour",
            "honey_coil",
        ],
    );
}

#[test]
fn an_unknown_material_lists_the_known_ones() {
    let line = fails(&[
        "run",
        "--scene",
        "report2018",
        "--material",
        "treacle",
        "--steps",
        "1",
    ]);
    assert_mentions(
        &line,
        &[
            "--material",
            "treacle",
            "honey_20c",
            "honey_30c",
            "honey_40c",
            "water",
        ],
    );
    let file = TempFile::new("unknown-material", r#"{"material": "treacle"}"#);
    let line = fails(&[
        "run",
        "--scene",
        "report2018",
        "--params",
        file.path(),
        "--steps",
        "1",
    ]);
    assert_mentions(&line, &["treacle", "honey_20c", "water", file.path()]);
}

#[test]
fn a_params_file_with_an_unknown_field_names_it() {
    let file = TempFile::new("unknown-field", r#"{"viscosity_of_honey": 3}"#);
    let line = fails(&["run", "--params", file.path(), "--steps", "1"]);
    assert_mentions(&line, &["viscosity_of_honey"]);
}

#[test]
fn a_params_file_out_of_range_names_the_field_and_the_range() {
    let file = TempFile::new("negative-radius", r#"{"smoothing_radius": -1}"#);
    let line = fails(&[
        "run",
        "--scene",
        "report2018",
        "--params",
        file.path(),
        "--steps",
        "1",
    ]);
    // report2018 runs Table 1: spacing 0.1, so h must lie in [0.1, 0.5].
    assert_mentions(&line, &["smoothing_radius", "-1", "allowed", "[0.1, 0.5]"]);
}

#[test]
fn a_params_file_that_is_not_json_says_so() {
    let file = TempFile::new("not-json", "iterations = 4\n");
    let line = fails(&["run", "--params", file.path(), "--steps", "1"]);
    assert_mentions(&line, &["not JSON", file.path()]);
}

#[test]
fn zero_threads_are_refused() {
    let line = fails(&[
        "run",
        "--scene",
        "report2018",
        "--threads",
        "0",
        "--steps",
        "1",
    ]);
    assert_mentions(&line, &["--threads"]);
}

#[test]
fn more_particles_than_the_cap_are_refused_with_the_cap() {
    let line = fails(&[
        "run",
        "--scene",
        "dam_break",
        "--particles",
        "10",
        "--max-particles",
        "5",
        "--steps",
        "1",
    ]);
    assert_mentions(&line, &["cap", "5", "10"]);
}

#[test]
fn bench_refuses_zero_particles() {
    let line = fails(&["bench", "--particles", "0", "--steps", "1"]);
    assert_mentions(&line, &["--particles"]);
}

#[test]
fn bench_refuses_zero_steps() {
    let line = fails(&["bench", "--particles", "100", "--steps", "0"]);
    assert_mentions(&line, &["--steps"]);
}

#[test]
fn a_scene_file_with_a_block_outside_its_container_names_the_block() {
    let scene = r#"{
        "name": "escaping block",
        "container": { "min": [0, 0, 0], "max": [1, 1, 1] },
        "blocks": [ { "min": [2, 0, 0], "max": [2.5, 0.5, 0.5] } ]
    }"#;
    let file = TempFile::new("block-outside", scene);
    let line = fails(&["run", "--scene", file.path(), "--steps", "1"]);
    assert_mentions(&line, &["blocks[0]", "inside the container"]);
}

// ---------------------------------------------------------------------------------------------
// bench
// ---------------------------------------------------------------------------------------------

#[test]
fn bench_json_prints_one_report_per_size() {
    let started = Instant::now();
    let stdout = succeeds(&["bench", "--particles", "1000", "--steps", "2", "--json"]);
    let elapsed = started.elapsed();
    let report = one_json_object(&stdout);
    for key in [
        "particles",
        "threads",
        "iterations",
        "substeps_per_frame",
        "frame_iterations",
        "estimated_ms_per_frame",
        "ms_per_substep",
        "ms_per_frame",
        "particle_steps_per_s",
        "ns_per_particle_iteration",
        "max_speed",
        "mean_compression",
        "lost",
    ] {
        let value = report.get(key);
        assert!(
            value.is_some_and(Value::is_number),
            "{key} should be a number in {report:?}"
        );
    }
    assert_eq!(report["particles"], 1000);
    let Some(Value::Object(stages)) = report.get("stages") else {
        panic!("stages should be an object in {report:?}");
    };
    assert!(!stages.is_empty(), "no stages in {report:?}");
    for (name, ms) in stages {
        assert!(ms.is_number(), "stage {name} is not a number: {ms}");
    }
    eprintln!("bench --particles 1000 --steps 2 took {elapsed:.1?}");
}

#[test]
fn bench_scene_times_a_preset_with_its_viscosity_solve_and_refuses_mistakes() {
    // The honey drop at 512 particles, 20 timed steps after 10: the fall, with viscosity.
    let stdout = succeeds(&[
        "bench",
        "--scene",
        "honey_drop",
        "--particles",
        "512",
        "--warmup",
        "10",
        "--steps",
        "20",
        "--json",
    ]);
    let report = one_json_object(&stdout);
    assert_eq!(report["scene"], "honey_drop");
    assert_eq!(report["particles"], 512);
    assert_eq!(report["warmup_steps"], 10);
    assert_eq!(report["steps"], 20);
    for key in [
        "ms_per_step",
        "steps_per_s",
        "realtime_factor",
        "viscosity_ms_per_substep",
        "cg_iterations_per_substep",
        "mean_compression",
    ] {
        let value = report[key].as_f64();
        assert!(value.is_some_and(|v| v > 0.0), "{key} in {report:?}");
    }
    // Steps per second and ms per step are one figure.
    let (ms, rate) = (
        report["ms_per_step"].as_f64().unwrap(),
        report["steps_per_s"].as_f64().unwrap(),
    );
    assert!((ms * rate - 1000.0).abs() < 1e-6, "{ms} ms, {rate} steps/s");
    assert_eq!(report["diverged"], Value::Null);
    // The table form names the scene and the solve.
    let text = succeeds(&["bench", "--scene", "report2018", "--steps", "2"]);
    assert_mentions(&text, &["report2018", "steps/s", "CG iterations"]);
    // Mistakes: one line each, exit non-zero.
    let line = fails(&["bench", "--scene", "nope", "--steps", "1"]);
    assert_mentions(&line, &["nope", "honey_pour"]);
    let line = fails(&["bench", "--scene", "honey_drop", "--particles", "10,20"]);
    assert_mentions(&line, &["one", "--particles"]);
    let line = fails(&["bench", "--scene", "honey_drop", "--steps", "0"]);
    assert_mentions(&line, &["--steps"]);
}

#[test]
fn bench_scene_on_the_gpu_names_the_adapter_and_times_the_same_scene() {
    // lavapipe in CI (the test command installs it); PBF_GPU_ADAPTER picks another.
    let adapter = std::env::var("PBF_GPU_ADAPTER").ok();
    let mut args = vec![
        "bench",
        "--scene",
        "report2018",
        "--steps",
        "3",
        "--backend",
        "gpu",
    ];
    if let Some(name) = adapter.as_deref() {
        args.extend(["--gpu-adapter", name]);
    }
    let text = succeeds(&args);
    assert_mentions(&text, &["report2018", "gpu: ", "ms/step"]);
    args.push("--json");
    let report = one_json_object(&succeeds(&args));
    let backend = report["backend"].as_str().unwrap_or_default();
    assert!(
        backend.starts_with("gpu: ") && backend.len() > 5,
        "{report:?}"
    );
    assert_eq!(report["particles"], 512);
    assert_eq!(report["steps"], 3);
    assert_eq!(report["diverged"], Value::Null);
    assert!(
        report["ms_per_step"].as_f64().is_some_and(|v| v > 0.0),
        "{report:?}"
    );
    // The CPU's report says so too.
    let cpu = one_json_object(&succeeds(&[
        "bench",
        "--scene",
        "report2018",
        "--steps",
        "1",
        "--json",
    ]));
    assert_eq!(cpu["backend"], "cpu");
}

// ---------------------------------------------------------------------------------------------
// export
// ---------------------------------------------------------------------------------------------

/// A dam break of 4,000 particles recorded every 5 steps for 20 steps: frames at steps 0, 5,
/// 10, 15 and 20 (t = 0 to 1/3 s at 1/60 s a step).
fn recorded_dam_break(dir: &common::Scratch) -> String {
    let path = dir.join("dam.mcap");
    let path = path.to_str().unwrap();
    succeeds(&[
        "run",
        "--scene",
        "dam_break",
        "--particles",
        "4000",
        "--steps",
        "20",
        "--record",
        path,
        "--record-every",
        "5",
    ]);
    path.to_string()
}

/// The files of `dir`, sorted.
fn files_in(dir: &std::path::Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    names
}

#[test]
fn export_writes_one_mesh_per_frame_that_an_independent_reader_opens() {
    let dir = common::Scratch::new("export-mesh");
    let recording = recorded_dam_break(&dir);
    let out = dir.join("meshes");
    let summary = one_json_object(&succeeds(&[
        "export",
        &recording,
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]));
    let names = files_in(&out);
    assert_eq!(
        names,
        [
            "frame_000000.ply",
            "frame_000005.ply",
            "frame_000010.ply",
            "frame_000015.ply",
            "frame_000020.ply"
        ]
    );
    assert_eq!(summary["frames"], 5);
    // The defaults come from the recording: spacing 0.05 m, h 0.1 m.
    assert_eq!(summary["surface"]["particle_radius"], 0.025);
    assert_eq!(summary["surface"]["smoothing_length"], 0.05);
    let paths: Vec<PathBuf> = names.iter().map(|n| out.join(n)).collect();
    let refs: Vec<&std::path::Path> = paths.iter().map(PathBuf::as_path).collect();
    let Some(read) = common::python_json("mesh_read.py", &refs) else {
        return;
    };
    let (mut vertices, mut faces) = (0, 0);
    for path in &paths {
        let r = &read[path.to_str().unwrap()];
        assert_eq!(r["format"], "format binary_little_endian 1.0", "{r}");
        assert!(r["faces"].as_u64().unwrap() > 1000, "{path:?}: {r}");
        vertices += r["vertices"].as_u64().unwrap();
        faces += r["faces"].as_u64().unwrap();
    }
    assert_eq!(summary["vertices"], vertices);
    assert_eq!(summary["triangles"], faces);
}

#[test]
fn export_picks_frames_by_time_and_every_and_writes_particles() {
    let dir = common::Scratch::new("export-particles");
    let recording = recorded_dam_break(&dir);
    let out = dir.join("particles");
    let stdout = succeeds(&[
        "export",
        &recording,
        "--out",
        out.to_str().unwrap(),
        "--what",
        "particles",
        "--format",
        "vtk",
        "--from",
        "0.05",
        "--to",
        "0.3",
        "--every",
        "2",
    ]);
    assert_mentions(
        &stdout,
        &["exported 2 particle files (vtk)", "8000 particles"],
    );
    // The frames from t = 0.05 to 0.3 s are steps 5, 10 and 15; every second one is kept.
    let names = files_in(&out);
    assert_eq!(names, ["frame_000005.vtk", "frame_000015.vtk"]);
    let path = out.join(&names[0]);
    let Some(read) = common::python_json("mesh_read.py", &[&path]) else {
        return;
    };
    let r = &read[path.to_str().unwrap()];
    assert_eq!(r["vertices"], 4000, "{r}");
    assert_eq!(r["vertex_cells"], 4000, "{r}");
    assert_eq!(r["point_data"], serde_json::json!(["speed"]), "{r}");
}

/// Runs a failing `export` and checks the standard's promises: exit code 1, one `error:` line
/// that mentions `words`, and `out` left as it was.
#[track_caller]
fn export_refused(args: &[&str], out: &std::path::Path, words: &[&str]) {
    let before = files_in(out);
    let existed = out.exists();
    let line = fails(args);
    assert_mentions(&line, words);
    assert_eq!(Binary::run(args).status.code(), Some(1), "{args:?}");
    assert_eq!(out.exists(), existed, "{args:?} created {out:?}");
    assert_eq!(files_in(out), before, "{args:?} wrote into {out:?}");
}

#[test]
fn export_refuses_bad_input_with_one_line_and_writes_nothing() {
    let dir = common::Scratch::new("export-refused");
    let recording = recorded_dam_break(&dir);
    let out = dir.join("out");
    let out_str = out.to_str().unwrap();

    // Not MCAP at all.
    let text_file = dir.join("notes.mcap");
    std::fs::write(&text_file, "not a recording").unwrap();
    export_refused(
        &["export", text_file.to_str().unwrap(), "--out", out_str],
        &out,
        &["notes.mcap", "is not a pbf-server MCAP recording"],
    );
    // A missing file.
    export_refused(
        &[
            "export",
            dir.join("none.mcap").to_str().unwrap(),
            "--out",
            out_str,
        ],
        &out,
        &["none.mcap"],
    );

    // A recording without frames: started and finished before any step.
    let empty = dir.join("empty.mcap");
    let (scene, params) = pbf_sim::Preset::DamBreak.build(Some(100)).unwrap();
    let recorder = pbf_record::Recorder::create(
        &empty,
        "empty",
        pbf_record::RecordingStart {
            session: "test".into(),
            scene,
            params,
            started: std::time::SystemTime::now(),
        },
        pbf_record::RecordOptions::default(),
    )
    .unwrap();
    recorder.finish();
    export_refused(
        &["export", empty.to_str().unwrap(), "--out", out_str],
        &out,
        &["empty.mcap holds no frames"],
    );

    // A range outside the recording (0 to 1/3 s), a reversed one, and one between frames.
    export_refused(
        &["export", &recording, "--out", out_str, "--from", "5"],
        &out,
        &["--from 5 s is outside the recording", "[0, 0.333333] s"],
    );
    export_refused(
        &["export", &recording, "--out", out_str, "--to", "-1"],
        &out,
        &["--to -1 s is outside the recording"],
    );
    export_refused(
        &[
            "export", &recording, "--out", out_str, "--from", "0.3", "--to", "0.1",
        ],
        &out,
        &["no recorded frame between --from 0.3 s and --to 0.1 s"],
    );
    export_refused(
        &[
            "export", &recording, "--out", out_str, "--from", "0.01", "--to", "0.05",
        ],
        &out,
        &["no recorded frame between"],
    );

    // Unknown formats, and a format that does not hold that kind of output.
    export_refused(
        &["export", &recording, "--out", out_str, "--format", "stl"],
        &out,
        &["unknown mesh format \"stl\"", "ply, obj, vtk"],
    );
    export_refused(
        &[
            "export",
            &recording,
            "--out",
            out_str,
            "--what",
            "particles",
            "--format",
            "obj",
        ],
        &out,
        &["unknown particle format \"obj\"", "ply, vtk, bgeo"],
    );
    // A reconstruction parameter out of range names it and its range.
    export_refused(
        &[
            "export",
            &recording,
            "--out",
            out_str,
            "--cube-size",
            "0.0001",
        ],
        &out,
        &["cube_size = 0.0001 is out of range", "x particle_radius"],
    );

    // An existing output: refused without --force, nothing touched; replaced with it.
    succeeds(&["export", &recording, "--out", out_str, "--to", "0.1"]);
    let first = out.join("frame_000000.ply");
    std::fs::write(&first, "left alone").unwrap();
    export_refused(
        &["export", &recording, "--out", out_str],
        &out,
        &[
            "already holds 2 of the files",
            "frame_000000.ply",
            "--force",
        ],
    );
    assert_eq!(std::fs::read(&first).unwrap(), b"left alone");
    succeeds(&["export", &recording, "--out", out_str, "--force"]);
    assert_eq!(files_in(&out).len(), 5);
    assert!(std::fs::read(&first).unwrap().starts_with(b"ply\n"));
    // An output that is a file.
    export_refused(
        &["export", &recording, "--out", text_file.to_str().unwrap()],
        &text_file,
        &["exists and is not a directory"],
    );
}

#[test]
fn bench_mesh_json_prints_the_reconstruction_cost() {
    let report = one_json_object(&succeeds(&[
        "bench",
        "--mesh",
        "--particles",
        "2000",
        "--rounds",
        "1",
        "--json",
    ]));
    assert_eq!(report["particles"], 2000);
    assert!(report["ms"].as_f64().unwrap() > 0.0, "{report:?}");
    assert!(report["triangles"].as_u64().unwrap() > 1000, "{report:?}");
    // A small dam break has much surface for its volume, and the iso surface lies a little
    // outside the outer particles: 2,000 particles measure about 1.08 (8,000: 1.03, the
    // bound of tests/surface.rs).
    let volume = report["volume_ratio"].as_f64().unwrap();
    assert!((0.95..1.12).contains(&volume), "{report:?}");
    assert_eq!(report["surface"]["iso_level"], 0.6);
}

#[test]
fn validate_refuses_a_bad_configuration_in_one_line_before_running() {
    let line = fails(&["validate", "coil", "--flow-scales", "1,20"]);
    assert_mentions(&line, &["flow_scale", "20", "[0.1, 10]"]);
    let line = fails(&["validate", "coil", "--fit-from-falls", "9"]);
    assert_mentions(&line, &["fit_from_falls", "duration_falls"]);
    let line = fails(&["validate", "huppert", "--aspect", "5"]);
    assert_mentions(&line, &["aspect", "[0.05, 2]"]);
}

#[test]
fn pbf_simd_chooses_the_path_and_an_unknown_one_is_refused() {
    let with = |simd: &str| {
        Binary::command()
            .args(["bench", "--scene", "report2018", "--steps", "2", "--json"])
            .env("PBF_SIMD", simd)
            .output()
            .expect("the pbf-server binary runs")
    };
    let out = with("sse2");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let report = one_json_object(&text(&out.stdout));
    assert_eq!(report["simd"], "sse2");

    let out = with("neon");
    assert_eq!(out.status.code(), Some(2));
    let stderr = text(&out.stderr);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert_mentions(&stderr, &["PBF_SIMD", "neon", "scalar, sse2, avx2, avx512"]);
}
