//! The real binary killed with SIGKILL while it records: `pbf-server recover` turns the file
//! into a finished one holding every frame up to the last flush, and a restarted server
//! recovers it in place by itself.

use std::time::{Duration, Instant};

use pbf_record::Recording;
use serde_json::{json, Value};

mod common;

use common::binary::Binary;
use common::Scratch;

/// The binary serving with `dir` as its data directory.
fn serve(dir: &Scratch) -> Binary {
    Binary::start(&["--data-dir", dir.0.to_str().unwrap()])
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_recording_recovers_every_frame_up_to_the_last_flush() {
    let dir = Scratch::new("record-kill");
    let http = reqwest::Client::new();
    let mut server = serve(&dir);
    let session: Value = http
        .post(server.api("/sessions"))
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
        .get(server.api(&format!("/sessions/{id}")))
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
    server.signal("KILL");
    server.child.wait().unwrap();

    let killed = dir.join("killed.mcap");
    let opened = Recording::open(&killed).unwrap();
    assert!(!opened.finished(), "a killed recording has no summary");
    let broken = dir.join("copy-of-killed.bin");
    std::fs::copy(&killed, &broken).unwrap();
    let fixed = dir.join("fixed.mcap");
    let output = Binary::command()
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
    let again = Binary::command()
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
    let mut server = serve(&dir);
    let list: Value = http
        .get(server.api("/recordings"))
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
    server.signal("TERM");
    assert!(server.child.wait().unwrap().success());
}

#[test]
fn run_records_a_headless_run_and_never_overwrites() {
    let dir = Scratch::new("record-run");
    let path = dir.join("run.mcap");
    let run = || {
        Binary::command()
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
    let refused = Binary::command()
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
}
