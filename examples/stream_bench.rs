//! The streaming benchmark: a real server in this process on 127.0.0.1 port 0 (no demo
//! session), real HTTP (reqwest) and WebSocket (tokio-tungstenite, subprotocol `pbf.v1`)
//! clients, all traffic on loopback. The server runs on its own tokio runtime on its own thread,
//! the clients on this one; both share the machine's cores with the solver.
//!
//! `cargo run --release --example stream_bench`
//!
//! It prints four tables:
//! - (a) bytes per frame of each stream variant (f32, q16, each with and without the speed
//!   channel) of a `dam_break` session of 128,000 particles at pace max, with the time this
//!   process takes to encode (`pbf_proto::frame::encode`, what the runner calls once per step per
//!   watched variant) and to decode (`pbf_proto::frame::decode`) the same frames;
//! - (b) frames per second delivered to 1 and to 16 concurrent viewers (f32, and q16 for 16) of
//!   a `dam_break` session of 32,000 particles at pace max publishing every step;
//! - (c) the solver's steps per second over the same windows, with 0, 1 and 16 viewers, and the
//!   slowdown against 0 viewers. Every window starts from the same reset world (paused, reset,
//!   viewers connected, resumed) and runs to the step count the first 0-viewer window reached in
//!   5 s, so all do the same solver work (the solver is deterministic). The conditions run in 3
//!   rounds, alternately forwards and backwards; the load of other processes on the machine is
//!   measured (/proc/stat), a window waits for a quiet machine and is rerun when it was not;
//! - (d) the latency from the end of a step to the frame's arrival, bracketed with single steps
//!   (`POST /step` on the paused session); at pace max it cannot be measured from outside, and
//!   the output says which server hook would allow it.
//!
//! Every phase is bounded by a deadline; a stalled stream or request is an error.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use futures_util::StreamExt;
use glam::Vec3A;
use pbf_proto::{Encoding, FrameHeader};
use pbf_server::ServerConfig;
use serde_json::{json, Value};
use tokio::net::TcpStream;
use tokio::sync::{mpsc, watch};
use tokio::task::JoinHandle;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

/// Any error of the benchmark.
type BoxError = Box<dyn std::error::Error + Send + Sync>;
/// The benchmark's result type.
type Result<T> = std::result::Result<T, BoxError>;
/// A client WebSocket.
type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// Particles of the frame-size phase (a).
const SIZE_PARTICLES: usize = 128_000;
/// Frames read per variant in phase (a).
const SIZE_FRAMES: usize = 5;
/// Particles of the streaming phases (b), (c) and (d).
const STREAM_PARTICLES: usize = 32_000;
/// Concurrent viewers of the crowded runs.
const CROWD: usize = 16;
/// Length of the reference window (0 viewers); the others run to its step count.
const WINDOW: Duration = Duration::from_secs(5);
/// The longest a window with viewers may run to reach the reference's step count.
const WINDOW_CAP: Duration = Duration::from_secs(20);
/// How often the session is polled (GET) during a window.
const POLL: Duration = Duration::from_millis(20);
/// The server's own steps/s is used only after this much of a window: it averages over about
/// the last second, and its first value after a resume spans the pause before it.
const RATE_SETTLE: Duration = Duration::from_secs(2);
/// Viewers are given this long to receive their first frames before a window starts.
const SETTLE: Duration = Duration::from_millis(300);
/// Single steps timed in phase (d), per viewer count.
const LATENCY_STEPS: usize = 30;
/// The longest phase (d) may run per viewer count.
const LATENCY_CAP: Duration = Duration::from_secs(15);
/// Idle time between two single steps of phase (d).
const LATENCY_GAP: Duration = Duration::from_millis(30);
/// The longest to wait for any one message or request.
const IO_TIMEOUT: Duration = Duration::from_secs(30);
/// The conditions of phases (b) and (c): viewers and their encoding.
const CONDITIONS: [(usize, Encoding); 4] = [
    (0, Encoding::F32),
    (1, Encoding::F32),
    (CROWD, Encoding::F32),
    (CROWD, Encoding::Q16),
];
/// Rounds over the conditions, alternately forwards and backwards.
const ROUNDS: usize = 3;
/// A window during which other processes kept more than this many cores busy is run again.
const OTHER_LOAD_LIMIT: f64 = 0.2;
/// Tries per window; the one with the least load from other processes is kept.
const WINDOW_TRIES: usize = 3;
/// Before each window, the benchmark waits (in steps of `QUIET_PROBE`) until other processes
/// keep at most `OTHER_LOAD_LIMIT` cores busy, for at most this long over the whole run.
const QUIET_BUDGET: Duration = Duration::from_secs(90);
/// One probe of the other processes' load.
const QUIET_PROBE: Duration = Duration::from_millis(500);
/// The stream variants: encoding and speed channel.
const VARIANTS: [(Encoding, bool); 4] = [
    (Encoding::F32, false),
    (Encoding::F32, true),
    (Encoding::Q16, false),
    (Encoding::Q16, true),
];

/// Starts the server, runs phases (a) to (d) in order and prints their tables.
#[tokio::main]
async fn main() -> Result<()> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let load_at_start = load_average();
    // On its own thread and tokio runtime, as `pbf-server serve` runs it.
    let server = TestServer::start_on_own_thread(ServerConfig {
        demo: false,
        ..Default::default()
    });
    let client = Client::new(server.address);
    println!(
        "pbf-server stream benchmark: server in this process on {} ({cores} cores, shared by \
         the solver, the server's runtime and the clients)",
        server.address
    );

    let sizes = frame_sizes(&client).await?;
    print_sizes(&sizes);

    let id = client.create(STREAM_PARTICLES).await?["id"]
        .as_str()
        .ok_or("the created session has no id")?
        .to_string();
    client
        .post(&format!("/sessions/{id}/pause"), json!({}))
        .await?;
    // A B C D, then D C B A: a drift of the machine's speed weighs on every condition alike.
    let mut order: Vec<(usize, Encoding)> = Vec::new();
    for round in 0..ROUNDS {
        if round % 2 == 0 {
            order.extend(CONDITIONS);
        } else {
            order.extend(CONDITIONS.iter().rev());
        }
    }
    let mut windows: Vec<WindowRow> = Vec::new();
    let mut quiet_budget = QUIET_BUDGET;
    for (viewers, encoding) in order {
        let target = windows.first().map(|r| r.steps);
        let mut best: Option<WindowRow> = None;
        for tries in 1..=WINDOW_TRIES {
            wait_for_quiet(&mut quiet_budget).await;
            let mut row = run_window(&client, &id, viewers, encoding, target).await?;
            row.tries = tries;
            let other = row.other_cores.unwrap_or(0.0);
            if best
                .as_ref()
                .is_none_or(|b| other < b.other_cores.unwrap_or(0.0))
            {
                best = Some(row);
            }
            if other <= OTHER_LOAD_LIMIT {
                break;
            }
        }
        windows.extend(best);
    }
    print_windows(&windows);

    let mut latencies = Vec::new();
    for viewers in [1, CROWD] {
        latencies.push(single_step_latency(&client, &id, viewers).await?);
    }
    let one_viewer = &conditions(&windows)[1];
    print_latency(&latencies, one_viewer);
    println!();
    println!(
        "load average (1, 5, 15 min): {} at the start, {} at the end",
        load_at_start,
        load_average()
    );

    client.delete(&id).await?;
    server.stop_within(IO_TIMEOUT).await;
    Ok(())
}

// ---- the server ---------------------------------------------------------------------------

// The tests' in-process server (tests/common/server.rs), included by path: examples cannot
// `mod` the tests' common module. The benchmark uses only its own-thread start and its stop;
// the rest (the tests' request helpers) is dead code here.
#[allow(dead_code)]
#[path = "../tests/common/server.rs"]
mod test_server;

use test_server::TestServer;

// ---- the clients --------------------------------------------------------------------------

/// The REST client and the addresses of the API.
struct Client {
    /// `http://ADDR/api/v1`.
    base: String,
    /// `ws://ADDR/api/v1`.
    ws_base: String,
    /// One keep-alive HTTP client.
    http: reqwest::Client,
}

impl Client {
    /// A client of the server at `address`.
    fn new(address: SocketAddr) -> Client {
        Client {
            base: format!("http://{address}/api/v1"),
            ws_base: format!("ws://{address}/api/v1"),
            http: reqwest::Client::new(),
        }
    }

    /// Sends a request and gives the JSON body of a success, or an error with the body.
    async fn send(&self, request: reqwest::RequestBuilder) -> Result<Value> {
        let response = tokio::time::timeout(IO_TIMEOUT, request.send()).await??;
        let status = response.status();
        let text = tokio::time::timeout(IO_TIMEOUT, response.text()).await??;
        if !status.is_success() {
            return Err(format!("HTTP {status}: {text}").into());
        }
        Ok(serde_json::from_str(&text).unwrap_or(Value::String(text)))
    }

    /// `GET /api/v1{path}`.
    async fn get(&self, path: &str) -> Result<Value> {
        self.send(self.http.get(format!("{}{path}", self.base)))
            .await
    }

    /// `POST /api/v1{path}` with a JSON body.
    async fn post(&self, path: &str, body: Value) -> Result<Value> {
        self.send(self.http.post(format!("{}{path}", self.base)).json(&body))
            .await
    }

    /// `DELETE /api/v1/sessions/{id}`.
    async fn delete(&self, id: &str) -> Result<()> {
        self.send(self.http.delete(format!("{}/sessions/{id}", self.base)))
            .await?;
        Ok(())
    }

    /// Creates a `dam_break` session of `particles` at pace max, publishing every step.
    async fn create(&self, particles: usize) -> Result<Value> {
        self.post(
            "/sessions",
            json!({
                "scene": "dam_break",
                "particles": particles,
                "pace": "max",
                "publish_every": 1,
            }),
        )
        .await
    }

    /// Waits until the session counts exactly `viewers` viewers (closed streams of an earlier
    /// window are gone, so the runner encodes only what this window watches).
    async fn wait_viewers(&self, id: &str, viewers: usize) -> Result<()> {
        let deadline = Instant::now() + IO_TIMEOUT;
        loop {
            let snapshot = self.get(&format!("/sessions/{id}")).await?;
            if snapshot["viewers"].as_u64() == Some(viewers as u64) {
                return Ok(());
            }
            if Instant::now() > deadline {
                return Err(format!("the session has not {viewers} viewers: {snapshot}").into());
            }
            tokio::time::sleep(POLL).await;
        }
    }

    /// Opens a viewer's stream and reads its `hello`.
    async fn connect(&self, id: &str, encoding: Encoding, speed: bool) -> Result<Ws> {
        let query = format!(
            "?encoding={}{}",
            encoding_name(encoding),
            if speed { "&speed=1" } else { "" }
        );
        let mut request =
            format!("{}/sessions/{id}/stream{query}", self.ws_base).into_client_request()?;
        request
            .headers_mut()
            .insert("Sec-WebSocket-Protocol", pbf_proto::SUBPROTOCOL.parse()?);
        let (mut ws, response) =
            tokio::time::timeout(IO_TIMEOUT, tokio_tungstenite::connect_async(request)).await??;
        let protocol = response.headers().get("sec-websocket-protocol");
        if protocol.and_then(|p| p.to_str().ok()) != Some(pbf_proto::SUBPROTOCOL) {
            return Err(format!("the server answered subprotocol {protocol:?}").into());
        }
        let deadline = Instant::now() + IO_TIMEOUT;
        loop {
            match tokio::time::timeout_at(deadline.into(), ws.next()).await? {
                Some(Ok(Message::Text(text))) => {
                    let hello: Value = serde_json::from_str(&text)?;
                    if hello["type"] != "hello" {
                        return Err(format!("the first message is not hello: {text}").into());
                    }
                    return Ok(ws);
                }
                Some(Ok(Message::Ping(_) | Message::Pong(_))) => {}
                other => return Err(format!("no hello: {other:?}").into()),
            }
        }
    }
}

/// The query value of an encoding.
fn encoding_name(encoding: Encoding) -> &'static str {
    match encoding {
        Encoding::F32 => "f32",
        Encoding::Q16 => "q16",
    }
}

/// A variant's name: `f32`, `f32+speed`, `q16`, `q16+speed`.
fn variant_name(encoding: Encoding, speed: bool) -> String {
    format!(
        "{}{}",
        encoding_name(encoding),
        if speed { "+speed" } else { "" }
    )
}

/// One frame as a viewer received it.
#[derive(Clone, Copy, Debug)]
struct Seen {
    /// Which viewer of the crowd.
    viewer: usize,
    /// When the whole message had arrived.
    at: Instant,
    /// The frame's length, bytes.
    bytes: usize,
    /// The step in the frame's header.
    step: u64,
}

/// Viewers that record every frame they receive, each in its own task, until told to stop.
struct Crowd {
    /// Turns true to stop the viewers.
    stop: watch::Sender<bool>,
    /// Every frame every viewer received, in arrival order per viewer.
    seen: mpsc::UnboundedReceiver<Seen>,
    /// The viewers' tasks.
    tasks: Vec<JoinHandle<Result<()>>>,
}

impl Crowd {
    /// Connects `viewers` viewers of one variant (each has read its hello) and starts them.
    async fn connect(
        client: &Client,
        id: &str,
        viewers: usize,
        encoding: Encoding,
        speed: bool,
    ) -> Result<Crowd> {
        let (stop, stopped) = watch::channel(false);
        let (sink, seen) = mpsc::unbounded_channel();
        let mut tasks = Vec::with_capacity(viewers);
        for viewer in 0..viewers {
            let ws = client.connect(id, encoding, speed).await?;
            tasks.push(tokio::spawn(watch_frames(
                viewer,
                ws,
                sink.clone(),
                stopped.clone(),
            )));
        }
        Ok(Crowd { stop, seen, tasks })
    }

    /// Drops every frame received so far.
    fn forget(&mut self) {
        while self.seen.try_recv().is_ok() {}
    }

    /// Stops the viewers and gives every frame not yet taken.
    async fn finish(mut self) -> Result<Vec<Seen>> {
        let _ = self.stop.send(true);
        for task in self.tasks {
            tokio::time::timeout(IO_TIMEOUT, task).await???;
        }
        let mut seen = Vec::new();
        while let Ok(frame) = self.seen.try_recv() {
            seen.push(frame);
        }
        Ok(seen)
    }
}

/// One viewer: reads its stream, checks every frame's header and length, reports each frame.
async fn watch_frames(
    viewer: usize,
    mut ws: Ws,
    sink: mpsc::UnboundedSender<Seen>,
    mut stop: watch::Receiver<bool>,
) -> Result<()> {
    loop {
        tokio::select! {
            _ = stop.changed() => break,
            message = ws.next() => match message {
                None | Some(Ok(Message::Close(_))) => break,
                Some(Err(e)) => return Err(e.into()),
                Some(Ok(Message::Binary(bytes))) => {
                    let at = Instant::now();
                    let header = FrameHeader::parse(&bytes)?;
                    if bytes.len() != header.frame_len() {
                        return Err(format!(
                            "a frame of {} bytes, its header says {}",
                            bytes.len(),
                            header.frame_len()
                        )
                        .into());
                    }
                    let _ = sink.send(Seen { viewer, at, bytes: bytes.len(), step: header.step });
                }
                Some(Ok(_)) => {} // stats, state and params messages
            }
        }
    }
    let _ = ws.close(None).await;
    Ok(())
}

// ---- (a) frame sizes ----------------------------------------------------------------------

/// Phase (a): one variant's frames at 128k particles.
struct SizeRow {
    /// Encoding of the positions.
    encoding: Encoding,
    /// Whether the speed channel follows.
    speed: bool,
    /// Particles in the frames (header).
    particles: usize,
    /// Median frame length, bytes.
    bytes: f64,
    /// PROTOCOL.md section 7's length for that count, bytes.
    expected: usize,
    /// Median time of `pbf_proto::frame::encode` on the same data, here, ms.
    encode_ms: f64,
    /// Median time of `pbf_proto::frame::decode` of the received frames, here, ms.
    decode_ms: f64,
}

/// Reads `SIZE_FRAMES` frames of each variant from a 128k session (one variant at a time), then
/// deletes the session and times encoding and decoding with no solver running.
async fn frame_sizes(client: &Client) -> Result<Vec<SizeRow>> {
    let created = client.create(SIZE_PARTICLES).await?;
    let id = created["id"].as_str().ok_or("no id")?.to_string();
    let mut received = Vec::new();
    for (encoding, speed) in VARIANTS {
        let mut ws = client.connect(&id, encoding, speed).await?;
        let deadline = Instant::now() + IO_TIMEOUT;
        let mut frames = Vec::new();
        while frames.len() < SIZE_FRAMES {
            match tokio::time::timeout_at(deadline.into(), ws.next()).await {
                Err(_) => return Err(format!("too few {encoding:?} frames within 30 s").into()),
                Ok(None) => return Err("the stream closed".into()),
                Ok(Some(message)) => {
                    if let Message::Binary(bytes) = message? {
                        frames.push(bytes);
                    }
                }
            }
        }
        let _ = ws.close(None).await;
        received.push((encoding, speed, frames));
    }
    client.delete(&id).await?;

    let mut positions: Vec<Vec3A> = Vec::new();
    let mut speeds: Vec<f32> = Vec::new();
    let mut rows = Vec::new();
    for (encoding, speed, frames) in &received {
        let mut decode_ms = Vec::new();
        let mut lengths = Vec::new();
        let mut last = None;
        for frame in frames {
            let started = Instant::now();
            let decoded = pbf_proto::decode(frame)?;
            decode_ms.push(ms(started.elapsed()));
            lengths.push(frame.len() as f64);
            last = Some(decoded);
        }
        let last = last.ok_or("no frame")?;
        let particles = last.header.count as usize;
        if *encoding == Encoding::F32 && !speed {
            positions = last.positions.iter().map(|&p| Vec3A::from(p)).collect();
        }
        if let Some(s) = &last.values {
            if speeds.is_empty() {
                speeds = s.clone();
            }
        }
        rows.push(SizeRow {
            encoding: *encoding,
            speed: *speed,
            particles,
            bytes: median(&lengths),
            expected: pbf_proto::frame_len(particles, *encoding, *speed),
            encode_ms: 0.0,
            decode_ms: median(&decode_ms),
        });
    }
    for row in &mut rows {
        let channel = row
            .speed
            .then_some((pbf_proto::Channel::Speed, &speeds[..]));
        if channel.is_some_and(|(_, s)| s.len() != positions.len()) {
            return Err("the frames' particle counts differ".into());
        }
        let mut times = Vec::new();
        for _ in 0..SIZE_FRAMES {
            let started = Instant::now();
            let bytes = pbf_proto::encode(1, 0.0, &positions, channel, row.encoding);
            times.push(ms(started.elapsed()));
            std::hint::black_box(bytes);
        }
        row.encode_ms = median(&times);
    }
    Ok(rows)
}

/// Prints table (a).
fn print_sizes(rows: &[SizeRow]) {
    println!();
    println!(
        "(a) bytes per frame: dam_break, {SIZE_PARTICLES} particles requested, pace max; \
         median of {SIZE_FRAMES} frames per variant"
    );
    println!(
        "    encode = pbf_proto::frame::encode on the same data in this process (the runner calls \
         it once per step for each watched variant); decode = pbf_proto::frame::decode"
    );
    println!(
        "    {:<10} {:>9} {:>12} {:>9} {:>20} {:>10} {:>10}",
        "variant",
        "particles",
        "bytes/frame",
        "B/part.",
        "PROTOCOL.md length",
        "encode ms",
        "decode ms"
    );
    for r in rows {
        let per = (r.bytes - pbf_proto::HEADER_LEN as f64) / r.particles.max(1) as f64;
        let check = if r.bytes as usize == r.expected {
            "= 64 + k n"
        } else {
            "MISMATCH"
        };
        println!(
            "    {:<10} {:>9} {:>12} {:>9.2} {:>20} {:>10.2} {:>10.2}",
            variant_name(r.encoding, r.speed),
            r.particles,
            grouped(r.bytes as usize),
            per,
            check,
            r.encode_ms,
            r.decode_ms
        );
    }
}

// ---- (b) and (c) streaming windows --------------------------------------------------------

/// One streaming window of phases (b) and (c).
struct WindowRow {
    /// Connected viewers.
    viewers: usize,
    /// Their encoding (no speed channel).
    encoding: Encoding,
    /// Window length, s: from the first sight of a step to the first sight of the last one.
    seconds: f64,
    /// Steps taken in the window.
    steps: u64,
    /// Whether a window with viewers reached the reference step count before its cap.
    equal_work: bool,
    /// Steps over seconds, from the step counts of GET.
    steps_per_s: f64,
    /// The server's own `steps_per_s` (GET) after `RATE_SETTLE`.
    server_steps_per_s: Vec<f64>,
    /// Solver time of each step seen (the sum of `stats.stage_ms`), ms.
    solver_ms: Vec<f64>,
    /// Frames per second each viewer received in the window.
    fps: Vec<f64>,
    /// The fraction of the window's steps whose frame each viewer received.
    delivered: Vec<f64>,
    /// Bytes per second all viewers received together.
    bytes_per_s: f64,
    /// Viewer 0's intervals between consecutive frames in the window, ms.
    intervals_ms: Vec<f64>,
    /// CPU time this process (server, solver and clients) used per second of the window:
    /// cores kept busy. None where /proc/self/stat cannot be read.
    cores_busy: Option<f64>,
    /// Cores that other processes kept busy in the window (machine's busy time from
    /// /proc/stat less this process's). None where it cannot be read.
    other_cores: Option<f64>,
    /// Tries this window took (a try with other load over `OTHER_LOAD_LIMIT` is repeated).
    tries: usize,
}

/// One GET sample of a window.
struct Sample {
    /// When its response arrived.
    at: Instant,
    /// Steps taken.
    step: u64,
    /// The server's steps per second.
    steps_per_s: f64,
    /// The last step's solver time, ms.
    solver_ms: f64,
    /// This process's CPU time so far, s.
    cpu_s: Option<f64>,
    /// The whole machine's busy CPU time so far, s.
    machine_s: Option<f64>,
}

/// The sum of a snapshot's `stats.stage_ms` values, ms.
fn solver_ms(snapshot: &Value) -> f64 {
    snapshot["stats"]["stage_ms"]
        .as_object()
        .map_or(0.0, |stages| {
            stages.values().filter_map(Value::as_f64).sum()
        })
}

/// CPU time (user + system) this process has used, s, from /proc/self/stat (Linux; clock
/// ticks of USER_HZ = 100, the value Linux fixes for user space).
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // The fields after the command name, which is in parentheses: state is field 3, utime 14.
    let rest = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// Busy CPU time (all but idle and iowait) of the whole machine, s, from /proc/stat's first
/// line (USER_HZ = 100; guest time is already inside user time).
fn machine_busy_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let line = stat.lines().next()?.strip_prefix("cpu ")?;
    let ticks: Vec<f64> = line
        .split_whitespace()
        .map(|t| t.parse().unwrap_or(0.0))
        .collect();
    // user nice system idle iowait irq softirq steal [guest guest_nice]
    let busy: f64 = ticks.iter().take(8).sum::<f64>() - ticks.get(3)? - ticks.get(4)?;
    Some(busy / 100.0)
}

/// Cores that other processes keep busy over `QUIET_PROBE` (None where /proc cannot be read).
async fn other_load() -> Option<f64> {
    let (m0, c0) = (machine_busy_seconds()?, cpu_seconds()?);
    tokio::time::sleep(QUIET_PROBE).await;
    let (m1, c1) = (machine_busy_seconds()?, cpu_seconds()?);
    Some(((m1 - m0) - (c1 - c0)).max(0.0) / QUIET_PROBE.as_secs_f64())
}

/// Waits until other processes keep at most `OTHER_LOAD_LIMIT` cores busy, spending at most
/// what is left of `budget`.
async fn wait_for_quiet(budget: &mut Duration) {
    while !budget.is_zero() {
        match other_load().await {
            Some(load) if load > OTHER_LOAD_LIMIT => *budget = budget.saturating_sub(QUIET_PROBE),
            _ => return,
        }
    }
}

/// The machine's load averages, from /proc/loadavg.
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|l| l.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}

/// Resets the paused session, connects `viewers`, resumes it and polls it. The window runs
/// from the first sight of step 1 or later to the first sight of the last step counted: for
/// `WINDOW` when `target` is none, else until `target` more steps (at most `WINDOW_CAP`).
/// Then the session is paused again.
async fn run_window(
    client: &Client,
    id: &str,
    viewers: usize,
    encoding: Encoding,
    target: Option<u64>,
) -> Result<WindowRow> {
    let session = format!("/sessions/{id}");
    let reset = client.post(&format!("{session}/reset"), json!({})).await?;
    if reset["state"] != "paused" || reset["step"] != 0 {
        return Err(format!("the reset session is not paused at step 0: {reset}").into());
    }
    let crowd = Crowd::connect(client, id, viewers, encoding, false).await?;
    tokio::time::sleep(SETTLE).await;
    client.wait_viewers(id, viewers).await?;
    client.post(&format!("{session}/resume"), json!({})).await?;
    let resumed = Instant::now();
    // Each sample is the first sight of its step count.
    let mut samples: Vec<Sample> = Vec::new();
    loop {
        tokio::time::sleep(POLL).await;
        let snapshot = client.get(&session).await?;
        let at = Instant::now();
        let cpu_s = cpu_seconds();
        let machine_s = machine_busy_seconds();
        let step = snapshot["step"].as_u64().ok_or("no step")?;
        if step == 0 || samples.last().is_some_and(|s| s.step == step) {
            if at - resumed > WINDOW_CAP {
                return Err("the session does not step".into());
            }
            continue;
        }
        samples.push(Sample {
            at,
            step,
            steps_per_s: snapshot["steps_per_s"].as_f64().unwrap_or(0.0),
            solver_ms: solver_ms(&snapshot),
            cpu_s,
            machine_s,
        });
        let (first, last) = (&samples[0], &samples[samples.len() - 1]);
        let done = match target {
            None => last.at - first.at >= WINDOW,
            Some(n) => last.step - first.step >= n || last.at - first.at >= WINDOW_CAP,
        };
        if done {
            break;
        }
    }
    client.post(&format!("{session}/pause"), json!({})).await?;
    let seen = crowd.finish().await?;

    let (first, last) = (&samples[0], &samples[samples.len() - 1]);
    let seconds = (last.at - first.at).as_secs_f64();
    let steps = last.step - first.step;
    // The frames of the window's steps, by the step in their header.
    let in_window = |s: &&Seen| s.step > first.step && s.step <= last.step;
    let received: Vec<f64> = (0..viewers)
        .map(|v| {
            seen.iter()
                .filter(in_window)
                .filter(|s| s.viewer == v)
                .count() as f64
        })
        .collect();
    let bytes: usize = seen.iter().filter(in_window).map(|s| s.bytes).sum();
    let arrivals: Vec<Instant> = seen
        .iter()
        .filter(in_window)
        .filter(|s| s.viewer == 0)
        .map(|s| s.at)
        .collect();
    Ok(WindowRow {
        viewers,
        encoding,
        seconds,
        steps,
        equal_work: target.is_none_or(|n| steps >= n),
        steps_per_s: steps as f64 / seconds,
        server_steps_per_s: samples
            .iter()
            .filter(|s| s.at - resumed >= RATE_SETTLE)
            .map(|s| s.steps_per_s)
            .collect(),
        solver_ms: samples.iter().map(|s| s.solver_ms).collect(),
        fps: received.iter().map(|n| n / seconds).collect(),
        delivered: received.iter().map(|n| n / steps.max(1) as f64).collect(),
        bytes_per_s: bytes as f64 / seconds,
        intervals_ms: arrivals.windows(2).map(|w| ms(w[1] - w[0])).collect(),
        cores_busy: first.cpu_s.zip(last.cpu_s).map(|(a, b)| (b - a) / seconds),
        other_cores: first
            .machine_s
            .zip(last.machine_s)
            .zip(first.cpu_s.zip(last.cpu_s))
            .map(|((m0, m1), (c0, c1))| ((m1 - m0) - (c1 - c0)).max(0.0) / seconds),
        tries: 1,
    })
}

/// The windows of one condition (viewers, encoding) over every round.
struct Condition<'a> {
    /// Connected viewers.
    viewers: usize,
    /// Their encoding.
    encoding: Encoding,
    /// Its windows, one per round.
    runs: Vec<&'a WindowRow>,
}

impl Condition<'_> {
    /// Every window's values of one field, pooled.
    fn pooled(&self, field: impl Fn(&WindowRow) -> &[f64]) -> Vec<f64> {
        self.runs
            .iter()
            .flat_map(|r| field(r).iter().copied())
            .collect()
    }

    /// The mean of one number over the rounds.
    fn mean(&self, field: impl Fn(&WindowRow) -> f64) -> f64 {
        self.runs.iter().map(|r| field(r)).sum::<f64>() / self.runs.len().max(1) as f64
    }

    /// Each round's steps per second.
    fn rates(&self) -> Vec<f64> {
        self.runs.iter().map(|r| r.steps_per_s).collect()
    }
}

/// Groups the windows by condition, in the order of `CONDITIONS`.
fn conditions(rows: &[WindowRow]) -> Vec<Condition<'_>> {
    CONDITIONS
        .iter()
        .map(|&(viewers, encoding)| Condition {
            viewers,
            encoding,
            runs: rows
                .iter()
                .filter(|r| r.viewers == viewers && (viewers == 0 || r.encoding == encoding))
                .collect(),
        })
        .collect()
}

/// Prints tables (b) and (c).
fn print_windows(rows: &[WindowRow]) {
    let conditions = conditions(rows);
    println!();
    println!(
        "(b) frames delivered: dam_break, {STREAM_PARTICLES} particles, pace max, publish_every \
         1 (a frame is published after every step); {ROUNDS} rounds, alternately A B C D and \
         D C B A, each window from the same reset world"
    );
    println!(
        "    {:>7} {:<8} {:>10} {:>15} {:>9} {:>21} {:>16}",
        "viewers",
        "encoding",
        "windows s",
        "frames/s median",
        "min",
        "delivered / published",
        "MB/s all viewers"
    );
    for c in conditions.iter().filter(|c| c.viewers > 0) {
        let fps = c.pooled(|r| &r.fps);
        let fps_median = median(&fps);
        let fps_min = fps.iter().copied().fold(f64::INFINITY, f64::min);
        let seconds: Vec<String> = c.runs.iter().map(|r| format!("{:.1}", r.seconds)).collect();
        println!(
            "    {:>7} {:<8} {:>10} {:>15.1} {:>9.1} {:>20.0}% {:>16.1}",
            c.viewers,
            encoding_name(c.encoding),
            seconds.join("+"),
            fps_median,
            fps_min,
            100.0 * median(&c.pooled(|r| &r.delivered)),
            c.mean(|r| r.bytes_per_s) / 1e6
        );
    }
    println!();
    println!(
        "(c) solver rate over the same windows (GET /api/v1/sessions/{{id}} every {} ms); every \
         window runs the same steps from the reset: as many as the first 0-viewer window took in \
         {} s",
        POLL.as_millis(),
        WINDOW.as_secs()
    );
    println!(
        "    {:>7} {:<8} {:>6} {:>19} {:>14} {:>14} {:>12} {:>14} {:>11} {:>11} {:>9}",
        "viewers",
        "encoding",
        "steps",
        "steps/s (rounds)",
        "server steps/s",
        "solver ms/step",
        "wall ms/step",
        "other ms/step",
        "cores busy",
        "other procs",
        "slowdown"
    );
    let reference = conditions
        .first()
        .map_or(f64::NAN, |c| c.mean(|r| r.steps_per_s));
    for c in &conditions {
        let rate = c.mean(|r| r.steps_per_s);
        let rounds: Vec<String> = c.rates().iter().map(|r| format!("{r:.2}")).collect();
        let solver = mean(&c.pooled(|r| &r.solver_ms));
        let wall = 1000.0 / rate.max(1e-9);
        let mean_of = |values: Vec<f64>| {
            if values.is_empty() {
                "-".to_string()
            } else {
                format!("{:.2}", values.iter().sum::<f64>() / values.len() as f64)
            }
        };
        let busy = mean_of(c.runs.iter().filter_map(|r| r.cores_busy).collect());
        let other = mean_of(c.runs.iter().filter_map(|r| r.other_cores).collect());
        let retried = c.runs.iter().map(|r| r.tries - 1).sum::<usize>();
        let slowdown = if c.viewers == 0 {
            "-".to_string()
        } else {
            format!("{:.1} %", 100.0 * (1.0 - rate / reference))
        };
        println!(
            "    {:>7} {:<8} {:>6} {:>19} {:>14.2} {:>14.2} {:>12.2} {:>14.2} {:>11} {:>11} {:>9}{}{}",
            c.viewers,
            if c.viewers == 0 {
                "-"
            } else {
                encoding_name(c.encoding)
            },
            c.runs.first().map_or(0, |r| r.steps),
            format!("{rate:.2} ({})", rounds.join(", ")),
            median(&c.pooled(|r| &r.server_steps_per_s)),
            solver,
            wall,
            wall - solver,
            busy,
            other,
            slowdown,
            if c.runs.iter().all(|r| r.equal_work) {
                ""
            } else {
                "  (cap reached: fewer steps)"
            },
            if retried > 0 {
                format!("  ({retried} window(s) rerun: other load)")
            } else {
                String::new()
            }
        );
    }
    let loaded = rows
        .iter()
        .filter(|r| r.other_cores.is_some_and(|o| o > OTHER_LOAD_LIMIT))
        .count();
    if loaded > 0 {
        println!(
            "    WARNING: in {loaded} of {} windows other processes kept more than \
             {OTHER_LOAD_LIMIT} cores busy even after {WINDOW_TRIES} tries: those rates are not \
             an idle machine's",
            rows.len()
        );
    }
    if let Some(zero) = conditions.first() {
        let rates = zero.rates();
        let spread = rates.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            - rates.iter().copied().fold(f64::INFINITY, f64::min);
        println!(
            "    noise: the 0-viewer rounds differ by {:.1} % of their mean; a slowdown within \
             that is not resolved",
            100.0 * spread / zero.mean(|r| r.steps_per_s)
        );
    }
    println!(
        "    steps/s = steps / window, from the first sight (GET) of a step to that of the \
         last, mean of the rounds; server steps/s = median of the snapshot's steps_per_s from \
         {} s after resume; solver ms = mean over the steps seen of the sum of \
         stats.stage_ms; other = wall - solver (encoding, publishing, the runner loop, and the \
         cores the viewers' sends took); cores busy = CPU time of this whole process (server, \
         solver, clients) per second; other procs = cores busy in other processes \
         (/proc/stat), a window over {OTHER_LOAD_LIMIT} is run again, up to {WINDOW_TRIES} \
         tries",
        RATE_SETTLE.as_secs()
    );
}

// ---- (d) latency --------------------------------------------------------------------------

/// Phase (d) for one viewer count.
struct LatencyRow {
    /// Connected viewers.
    viewers: usize,
    /// Steps timed.
    steps: usize,
    /// Per frame: received minus response arrived (a lower bound of the latency), ms.
    lower_ms: Vec<f64>,
    /// Per frame: received minus (request sent + solver time), an upper bound, ms.
    upper_ms: Vec<f64>,
    /// Per step: the upper bound of the last viewer to receive the frame, ms.
    last_upper_ms: Vec<f64>,
    /// Median solver time of the steps, ms.
    solver_ms: f64,
    /// Cores other processes kept busy meanwhile (None where /proc cannot be read).
    other_cores: Option<f64>,
}

/// Single steps on the paused session: each `POST /step {"count": 1}` is timed and its frame
/// awaited at every viewer.
///
/// The runner steps, publishes the frame, then answers. So the end of the step lies after the
/// request was sent plus the step's own solver time (`stats.stage_ms` of the response, which
/// the step's wall time is at least), and before the response arrived: for each frame,
/// `received - response <= latency <= received - (request + solver)`.
async fn single_step_latency(client: &Client, id: &str, viewers: usize) -> Result<LatencyRow> {
    let session = format!("/sessions/{id}");
    client.post(&format!("{session}/reset"), json!({})).await?;
    let mut crowd = Crowd::connect(client, id, viewers, Encoding::F32, false).await?;
    tokio::time::sleep(SETTLE).await;
    client.wait_viewers(id, viewers).await?;
    wait_for_quiet(&mut QUIET_BUDGET.div_f64(6.0)).await;
    crowd.forget();
    let started = Instant::now();
    let (machine_0, cpu_0) = (machine_busy_seconds(), cpu_seconds());
    let mut row = LatencyRow {
        viewers,
        steps: 0,
        lower_ms: Vec::new(),
        upper_ms: Vec::new(),
        last_upper_ms: Vec::new(),
        solver_ms: 0.0,
        other_cores: None,
    };
    let mut solver = Vec::new();
    while row.steps < LATENCY_STEPS && started.elapsed() < LATENCY_CAP {
        let request = Instant::now();
        let snapshot = client
            .post(&format!("{session}/step"), json!({"count": 1}))
            .await?;
        let response = Instant::now();
        let step = snapshot["step"].as_u64().ok_or("no step")?;
        let solver_ms = solver_ms(&snapshot);
        let mut arrived = vec![None; viewers];
        let deadline = Instant::now() + IO_TIMEOUT;
        while arrived.iter().any(Option::is_none) {
            let seen = tokio::time::timeout_at(deadline.into(), crowd.seen.recv())
                .await?
                .ok_or("a viewer stopped")?;
            if seen.step == step {
                arrived[seen.viewer] = Some(seen.at);
            }
        }
        let mut last: f64 = f64::NEG_INFINITY;
        for at in arrived.into_iter().flatten() {
            let upper = ms(at - request) - solver_ms;
            row.lower_ms
                .push(ms(at.saturating_duration_since(response)));
            row.upper_ms.push(upper);
            last = last.max(upper);
        }
        row.last_upper_ms.push(last);
        solver.push(solver_ms);
        row.steps += 1;
        tokio::time::sleep(LATENCY_GAP).await;
    }
    let seconds = started.elapsed().as_secs_f64();
    row.other_cores = machine_0
        .zip(machine_busy_seconds())
        .zip(cpu_0.zip(cpu_seconds()))
        .map(|((m0, m1), (c0, c1))| ((m1 - m0) - (c1 - c0)).max(0.0) / seconds);
    crowd.finish().await?;
    row.solver_ms = median(&solver);
    Ok(row)
}

/// Prints table (d) and what cannot be measured at pace max.
fn print_latency(rows: &[LatencyRow], one_viewer: &Condition<'_>) {
    println!();
    println!(
        "(d) latency from the end of a step to the frame received, f32, {STREAM_PARTICLES} \
         particles, single steps (session paused; POST /step {{\"count\":1}}, then {} ms idle)",
        LATENCY_GAP.as_millis()
    );
    println!(
        "    bracket per frame: lower = received - response arrived (floored at 0), upper = \
         received - (request sent + the step's solver ms); includes encoding and delivery"
    );
    println!(
        "    {:>7} {:>5} {:>7} {:>14} {:>9} {:>14} {:>9} {:>9} {:>22} {:>11}",
        "viewers",
        "steps",
        "frames",
        "solver ms/step",
        "lower ms",
        "upper ms (med)",
        "upper p90",
        "upper max",
        "last viewer upper med",
        "other procs"
    );
    for r in rows {
        println!(
            "    {:>7} {:>5} {:>7} {:>14.2} {:>9.2} {:>14.2} {:>9.2} {:>9.2} {:>22.2} {:>11}",
            r.viewers,
            r.steps,
            r.upper_ms.len(),
            r.solver_ms,
            median(&r.lower_ms),
            median(&r.upper_ms),
            percentile(&r.upper_ms, 90.0),
            r.upper_ms.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            median(&r.last_upper_ms),
            r.other_cores.map_or("-".to_string(), |o| format!("{o:.2}"))
        );
    }
    let intervals = one_viewer.pooled(|r| &r.intervals_ms);
    let solver = median(&one_viewer.pooled(|r| &r.solver_ms));
    let wall = 1000.0 / one_viewer.mean(|r| r.steps_per_s).max(1e-9);
    println!();
    println!(
        "    streaming at pace max: NOT MEASURED. A frame carries its step and simulated time,"
    );
    println!(
        "    not a wall-clock time, and nothing the server sends says when a step ended, so from"
    );
    println!(
        "    outside only the spacing of the frames is visible. With 1 viewer (windows (b)) frames"
    );
    println!(
        "    arrived every {:.2} ms median (p95 {:.2}, max {:.2}) while a step took {:.2} ms of",
        median(&intervals),
        percentile(&intervals, 95.0),
        intervals.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        solver
    );
    println!(
        "    solver time and {wall:.2} ms of wall time; a constant delay cancels out of intervals, so"
    );
    println!(
        "    they show jitter, not latency. Between the single steps above the solver is idle;"
    );
    println!(
        "    at pace max its threads compete with the sends for the cores, so the latency there"
    );
    println!("    is likely larger than the bracket, by an amount not measured.");
    println!(
        "    Hook that would make it measurable: the runner takes the wall clock (SystemTime,"
    );
    println!("    Unix microseconds) when World::step returns, keeps it in the Snapshot, and the");
    println!(
        "    `stats` message carries it as `step_ended_unix_us` beside `step` (a new field is"
    );
    println!(
        "    allowed within pbf.v1, PROTOCOL.md section 5); a viewer on the same host matches it"
    );
    println!(
        "    to the frame whose header step equals stats.step and subtracts its receive time."
    );
}

// ---- helpers ------------------------------------------------------------------------------

/// A duration in milliseconds.
fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1000.0
}

/// The mean (NaN of nothing).
fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
}

/// The median (NaN of nothing).
fn median(values: &[f64]) -> f64 {
    percentile(values, 50.0)
}

/// The `p`th percentile by linear interpolation between the closest ranks (NaN of nothing).
fn percentile(values: &[f64], p: f64) -> f64 {
    let mut sorted: Vec<f64> = values.iter().copied().filter(|v| !v.is_nan()).collect();
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted.sort_by(f64::total_cmp);
    let rank = p / 100.0 * (sorted.len() - 1) as f64;
    let (lo, hi) = (rank.floor() as usize, rank.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (rank - lo as f64)
}

/// `1572928` as `1 572 928`.
fn grouped(n: usize) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(' ');
        }
        out.push(c);
    }
    out
}
