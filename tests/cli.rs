//! The `pbf-server` binary end to end: `run` and `bench` on good input print what they promise,
//! and bad input fails with one `error:` line on stderr that names the problem (never a panic).

use std::path::PathBuf;
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use serde_json::Value;

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

/// Runs the binary with `args` (and `PBF_MAX_PARTICLES` unset, so the default cap applies).
fn pbf(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pbf-server"))
        .args(args)
        .env_remove("PBF_MAX_PARTICLES")
        .output()
        .expect("the pbf-server binary runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// Asserts that `args` succeeds without a panic; returns its stdout.
#[track_caller]
fn succeeds(args: &[&str]) -> String {
    let out = pbf(args);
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
    let out = pbf(args);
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
