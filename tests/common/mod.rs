//! Helpers shared by the integration tests (each test file that needs them says `mod common;`):
//! the in-process server ([`server`]), the real binary ([`binary`]), scene builders
//! ([`scenes`]), the JSON Schema validator ([`schema`]), scratch directories and the Python of
//! the independent readers (here).

// Each test binary compiles all of tests/common and uses its own share of it: the rest would
// be dead code there, and `clippy --all-targets -D warnings` would fail on it.
#![allow(dead_code)]

pub mod binary;
pub mod scenes;
pub mod schema;
pub mod server;

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

/// The Python of `scripts/test.sh`'s tool set-up (`PBF_TEST_PYTHON`, else
/// `target/pytools/bin/python`), with the independent readers installed. In CI (`CI` set) it
/// must exist; elsewhere its absence skips the independent check with a note.
pub fn python() -> Option<PathBuf> {
    let path = std::env::var_os("PBF_TEST_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("target/pytools/bin/python"));
    if path.exists() {
        return Some(path);
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "{} is missing: scripts/test.sh's ensure_python_tools installs the independent \
         readers (mcap, plyfile, vtk, meshio); in CI they must run",
        path.display()
    );
    eprintln!(
        "note: {} is missing, the independent reader is skipped (run scripts/test.sh)",
        path.display()
    );
    None
}

/// Runs `tests/<script>` with `args` under [`python`] and parses its stdout as JSON.
pub fn python_json(script: &str, args: &[&Path]) -> Option<Value> {
    let python = python()?;
    let script = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join(script);
    let output = Command::new(python)
        .arg(&script)
        .args(args)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{} failed: {}",
        script.display(),
        String::from_utf8_lossy(&output.stderr)
    );
    Some(serde_json::from_slice(&output.stdout).unwrap())
}

/// A fresh, empty directory under the system's temporary directory, removed when dropped.
pub struct Scratch(pub PathBuf);

impl Scratch {
    /// `name` tells the tests' directories apart; the process id the runs.
    pub fn new(name: &str) -> Scratch {
        let dir = std::env::temp_dir().join(format!("pbf-test-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Scratch(dir)
    }

    /// A path inside it.
    pub fn join(&self, name: impl AsRef<Path>) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
