//! The one runner of the real `pbf-server` binary: as a server on 127.0.0.1 port 0
//! ([`Binary::start`] and its variants) or as one command run to its end ([`Binary::run`]).

use std::io::{BufRead, Read};
use std::process::{Command, ExitStatus, Output};
use std::time::{Duration, Instant};

/// The real `pbf-server` binary, serving on 127.0.0.1 port 0, killed when dropped.
pub struct Binary {
    /// The process.
    pub child: std::process::Child,
    /// `http://127.0.0.1:PORT`, no trailing slash.
    pub origin: String,
    /// `127.0.0.1:PORT`.
    pub address: String,
    /// The rest of its standard output, kept open so that its last words do not meet a
    /// closed pipe.
    stdout: std::io::BufReader<std::process::ChildStdout>,
}

impl Binary {
    /// The binary as a command, nothing set: every launch of the tests starts from here.
    pub fn command() -> Command {
        Command::new(env!("CARGO_BIN_EXE_pbf-server"))
    }

    /// Runs the binary with `args` to its end (and `PBF_MAX_PARTICLES` unset, so the default
    /// cap applies); its exit status and output.
    pub fn run(args: &[&str]) -> Output {
        Self::command()
            .args(args)
            .env_remove("PBF_MAX_PARTICLES")
            .output()
            .expect("the pbf-server binary runs")
    }

    /// Serves with `args` and `--no-demo`, logging warnings only; waits for the URL it prints.
    pub fn start(args: &[&str]) -> Binary {
        let mut command = Self::command();
        command.arg("--no-demo").env("RUST_LOG", "warn");
        Self::spawn(command, args)
    }

    /// Serves with `args` and its demo sessions, logging at `info`: the demo's lines on
    /// standard output are what a caller reads ([`Binary::rest_of_stdout`]).
    pub fn start_with_demo(args: &[&str]) -> Binary {
        let mut command = Self::command();
        command.env("RUST_LOG", "info");
        Self::spawn(command, args)
    }

    /// As [`Binary::start`], with every file it writes limited to `blocks` of 512 bytes (a
    /// full disk, as far as the server can tell: writes past it fail with EFBIG). Through
    /// bash's `ulimit -f`, with SIGXFSZ ignored so that the write fails instead of the process
    /// being killed.
    pub fn start_with_file_limit(args: &[&str], blocks: u64) -> Binary {
        let mut command = Command::new("bash");
        command
            .args([
                "-c",
                &format!("trap '' XFSZ; ulimit -f {blocks}; exec \"$0\" \"$@\""),
                env!("CARGO_BIN_EXE_pbf-server"),
            ])
            .arg("--no-demo")
            .env("RUST_LOG", "warn");
        Self::spawn(command, args)
    }

    /// Starts `command` on 127.0.0.1 port 0 with `args` and reads the URL it prints first.
    fn spawn(mut command: Command, args: &[&str]) -> Binary {
        let mut child = command
            .args(["--bind", "127.0.0.1:0"])
            .args(args)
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
            stdout,
        }
    }

    /// `origin` + `/api/v1` + `path`.
    pub fn api(&self, path: &str) -> String {
        format!("{}/api/v1{path}", self.origin)
    }

    /// `ws://127.0.0.1:PORT/api/v1` + `path`.
    pub fn ws(&self, path: &str) -> String {
        format!("ws://{}/api/v1{path}", self.address)
    }

    /// Sends it the signal `name` (`TERM`, `KILL`), as `kill -NAME` does.
    pub fn signal(&self, name: &str) {
        let status = Command::new("kill")
            .args([&format!("-{name}"), &self.child.id().to_string()])
            .status()
            .unwrap();
        assert!(status.success(), "kill -{name} failed: {status}");
    }

    /// Sends SIGTERM and waits for the exit, at most `within`; the exit status.
    pub fn terminate(&mut self, within: Duration) -> ExitStatus {
        let sent = Instant::now();
        self.signal("TERM");
        self.exit_after_term(sent, within)
    }

    /// Waits for the exit that a SIGTERM sent at `sent` asked for, until `within` after it;
    /// the exit status.
    pub fn exit_after_term(&mut self, sent: Instant, within: Duration) -> ExitStatus {
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return status;
            }
            assert!(
                sent.elapsed() < within,
                "still running {within:?} after SIGTERM"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// What it printed after the URL, to the end: call it once it has exited.
    pub fn rest_of_stdout(&mut self) -> String {
        let mut rest = String::new();
        self.stdout.read_to_string(&mut rest).unwrap();
        rest
    }
}

impl Drop for Binary {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
