//! The real binary killed with SIGKILL while it records: `pbf-server recover` turns the file
//! into a finished one holding every frame up to the last flush, and a restarted server
//! recovers it in place by itself.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use pbf_record::Recording;
use serde_json::{json, Value};

struct Served {
    child: Child,
    base: String,
    /// Kept open: the server prints a last line on SIGTERM.
    _stdout: BufReader<std::process::ChildStdout>,
}

fn serve(dir: &Path) -> Served {
    let mut child = Command::new(env!("CARGO_BIN_EXE_pbf-server"))
        .args(["--bind", "127.0.0.1:0", "--no-demo", "--data-dir"])
        .arg(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    stdout.read_line(&mut line).unwrap();
    let url = line
        .split("open ")
        .nth(1)
        .unwrap_or_else(|| panic!("no URL in {line:?}"))
        .trim()
        .to_string();
    Served {
        child,
        base: format!("{url}api/v1"),
        _stdout: stdout,
    }
}

fn signal(child: &Child, name: &str) {
    let status = Command::new("kill")
        .args([&format!("-{name}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_recording_recovers_every_frame_up_to_the_last_flush() {
    let dir: PathBuf = std::env::temp_dir().join(format!("pbf-record-kill-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let http = reqwest::Client::new();
    let mut served = serve(&dir);
    let session: Value = http
        .post(format!("{}/sessions", served.base))
        .json(&json!({"scene": "report2018", "record": {"name": "killed"}}))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let id = session["id"].as_str().expect("a session").to_string();
    let started = Instant::now();
    // Frames written before the first flush (every 2 s) are on disk after it.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let before_flush: Value = http
        .get(format!("{}/sessions/{id}", served.base))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert!(
        started.elapsed() < Duration::from_millis(1900),
        "too slow to test the flush"
    );
    let written = before_flush["recording"]["frames"].as_u64().unwrap();
    assert!(written > 20, "{before_flush}");
    tokio::time::sleep(Duration::from_millis(1500)).await;
    signal(&served.child, "KILL");
    served.child.wait().unwrap();

    let killed = dir.join("killed.mcap");
    let opened = Recording::open(&killed).unwrap();
    assert!(!opened.finished(), "a killed recording has no summary");
    let broken = dir.join("copy-of-killed.bin");
    std::fs::copy(&killed, &broken).unwrap();
    let fixed = dir.join("fixed.mcap");
    let output = Command::new(env!("CARGO_BIN_EXE_pbf-server"))
        .arg("recover")
        .arg(&broken)
        .arg(&fixed)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(String::from_utf8_lossy(&output.stdout).contains("recovered"));
    let recovered = Recording::open(&fixed).unwrap();
    assert!(
        recovered.finished(),
        "recovered files are finished and indexed"
    );
    assert!(
        recovered.frames >= written,
        "{} frames recovered, {written} were written before the flush",
        recovered.frames
    );
    assert_eq!(recovered.first_step, 0);
    assert_eq!(
        recovered.last_step + 1,
        recovered.frames,
        "no frame missing"
    );
    // Recovering again refuses to overwrite.
    let again = Command::new(env!("CARGO_BIN_EXE_pbf-server"))
        .arg("recover")
        .arg(&broken)
        .arg(&fixed)
        .output()
        .unwrap();
    assert!(!again.status.success());
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(
        stderr.starts_with("error:") && stderr.lines().count() == 1,
        "{stderr}"
    );

    // A restarted server finishes it in place and lists it.
    let mut served = serve(&dir);
    let list: Value = http
        .get(format!("{}/recordings", served.base))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let entry = list
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["name"] == "killed.mcap")
        .unwrap_or_else(|| panic!("{list}"));
    assert_eq!(entry["finished"], true, "{entry}");
    assert_eq!(entry["frames"], recovered.frames);
    signal(&served.child, "TERM");
    assert!(served.child.wait().unwrap().success());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn run_records_a_headless_run_and_never_overwrites() {
    let dir: PathBuf = std::env::temp_dir().join(format!("pbf-record-run-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("run.mcap");
    let run = || {
        Command::new(env!("CARGO_BIN_EXE_pbf-server"))
            .args([
                "run",
                "--scene",
                "report2018",
                "--steps",
                "12",
                "--record-every",
                "3",
                "--record",
            ])
            .arg(&path)
            .output()
            .unwrap()
    };
    let first = run();
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    assert!(String::from_utf8_lossy(&first.stdout).contains("recorded 5 frames"));
    let recording = Recording::open(&path).unwrap();
    assert!(recording.finished());
    assert_eq!(
        (recording.frames, recording.first_step, recording.last_step),
        (5, 0, 12)
    );
    assert_eq!(recording.meta.scene.name, "report2018");
    let size = std::fs::metadata(&path).unwrap().len();
    let second = run();
    assert!(!second.status.success());
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(
        stderr.starts_with("error:") && stderr.contains("exists"),
        "{stderr}"
    );
    assert_eq!(std::fs::metadata(&path).unwrap().len(), size, "untouched");
    let junk = dir.join("junk.mcap");
    std::fs::write(&junk, b"nope").unwrap();
    let refused = Command::new(env!("CARGO_BIN_EXE_pbf-server"))
        .arg("recover")
        .arg(&junk)
        .arg(dir.join("out.mcap"))
        .output()
        .unwrap();
    assert!(!refused.status.success());
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(
        stderr.contains("not a pbf-server MCAP recording") && stderr.lines().count() == 1,
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
