//! Helpers shared by the integration tests (each test file that needs them says `mod common;`).

#![allow(dead_code)] // Each test binary uses its own share of these.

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

/// The real `pbf-server` binary, serving on 127.0.0.1 port 0 with `args` (and `--no-demo`
/// unless `demo`), killed when dropped.
pub struct Binary {
    /// The process.
    pub child: std::process::Child,
    /// `http://127.0.0.1:PORT`, no trailing slash.
    pub origin: String,
    /// `127.0.0.1:PORT`.
    pub address: String,
    /// The rest of its standard output, kept open so that its last words do not meet a
    /// closed pipe.
    _stdout: std::io::BufReader<std::process::ChildStdout>,
}

impl Binary {
    /// Starts it and waits for the URL it prints.
    pub fn start(args: &[&str]) -> Binary {
        Self::spawn(
            std::process::Command::new(env!("CARGO_BIN_EXE_pbf-server")),
            args,
        )
    }

    /// As [`Binary::start`], with every file it writes limited to `bytes` (a full disk, as
    /// far as the server can tell: writes past it fail with EFBIG). Through bash's `ulimit
    /// -f` (in 512-byte blocks), with SIGXFSZ ignored so that the write fails instead of the
    /// process being killed.
    pub fn start_with_file_limit(args: &[&str], blocks: u64) -> Binary {
        let mut command = std::process::Command::new("bash");
        command.args([
            "-c",
            &format!("trap '' XFSZ; ulimit -f {blocks}; exec \"$0\" \"$@\""),
            env!("CARGO_BIN_EXE_pbf-server"),
        ]);
        Self::spawn(command, args)
    }

    fn spawn(mut command: std::process::Command, args: &[&str]) -> Binary {
        use std::io::BufRead;
        let mut child = command
            .args(["--bind", "127.0.0.1:0", "--no-demo"])
            .args(args)
            .env("RUST_LOG", "warn")
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::inherit())
            .spawn()
            .expect("the pbf-server binary starts");
        let mut stdout = std::io::BufReader::new(child.stdout.take().unwrap());
        let mut line = String::new();
        stdout.read_line(&mut line).unwrap();
        let url = line
            .split("open ")
            .nth(1)
            .unwrap_or_else(|| panic!("no URL in {line:?}"))
            .trim()
            .trim_end_matches('/')
            .to_string();
        let address = url.trim_start_matches("http://").to_string();
        Binary {
            child,
            origin: url,
            address,
            _stdout: stdout,
        }
    }

    /// `origin` + `/api/v1` + `path`.
    pub fn api(&self, path: &str) -> String {
        format!("{}/api/v1{path}", self.origin)
    }

    /// Sends SIGTERM and waits for the exit, at most `within`; the exit status.
    pub fn terminate(&mut self, within: std::time::Duration) -> std::process::ExitStatus {
        let started = std::time::Instant::now();
        let _ = std::process::Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return status;
            }
            assert!(
                started.elapsed() < within,
                "still running {within:?} after SIGTERM"
            );
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    }
}

impl Drop for Binary {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A world's positions as bits, in the world's order: for bitwise comparisons.
pub fn position_bits(world: &pbf_sim::World) -> Vec<[u32; 3]> {
    world
        .positions()
        .iter()
        .map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
        .collect()
}
