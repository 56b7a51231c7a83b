//! The recorder: a writer thread per recording, fed through a bounded channel.
//!
//! The session's runner hands every recorded frame (positions, velocities, conformation
//! tensors when the world has them, statistics) to
//! [`Recorder::record`], which blocks while the channel is full: a slow disk slows the solver
//! down, a frame is never dropped. The writer thread encodes each frame once
//! (`foxglove.PointCloud`, [`super::pointcloud`]), compresses chunks with zstd on its own
//! thread (`compression_threads(0)`: no zstd worker pool beside the solver's rayon threads),
//! and closes the open chunk every `flush_interval` (2 s by default), so a crash loses at
//! most that much. [`Recorder::finish`] (and dropping the recorder) writes the summary and
//! the index. An I/O error or the size limit stops the writer with a `failed` state that
//! [`Recorder::status`] shows; the sender then refuses frames, and the session goes on.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError, SyncSender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime};

use glam::Vec3A;
use mcap::records::MessageHeader;
use serde::Serialize;

use super::error::RecordError;
use super::names::utc_stamp;
use super::{conformation, pointcloud};
use super::{
    CONFORMATION_TOPIC, METADATA_NAME, PARAMS_SCHEMA, PARAMS_TOPIC, PARTICLES_TOPIC, STATS_SCHEMA,
    STATS_TOPIC,
};
use pbf_sim::conformation::Conformation;
use pbf_sim::{Scene, SimParams, Simulation, StepStats};

/// How a recording is written.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordOptions {
    /// Record every this many steps, at least 1. Default 1 (every step).
    pub every: u32,
    /// Add each particle's speed (m/s) to the cloud, for colouring. Default true.
    pub speed: bool,
    /// Close the open chunk at least this often, so a crash loses at most this much. Default
    /// 2 s.
    pub flush_interval: Duration,
    /// Stop the recording (finished, state `failed`) when the file grows past this, bytes.
    /// Default 10 GiB.
    pub max_bytes: u64,
    /// Frames the channel to the writer holds before the runner waits. Default 4.
    pub queue_frames: usize,
    /// zstd chunks (default true); false writes uncompressed chunks (benchmarks).
    pub compression: bool,
}

impl Default for RecordOptions {
    fn default() -> Self {
        Self {
            every: 1,
            speed: true,
            flush_interval: Duration::from_secs(2),
            max_bytes: 10 << 30,
            queue_frames: 4,
            compression: true,
        }
    }
}

/// What a recording starts from: written once, as the file's metadata record.
#[derive(Clone, Debug)]
pub struct RecordingStart {
    /// The session's id.
    pub session: String,
    /// The scene (its container draws the replay's box).
    pub scene: Scene,
    /// The parameters at the start.
    pub params: SimParams,
    /// Wall-clock start.
    pub started: SystemTime,
}

/// One recorded frame, as the runner hands it over (the writer encodes it).
#[derive(Clone, Debug, Default)]
pub struct FrameIn {
    /// Steps taken.
    pub step: u64,
    /// Simulated time, s (the message's log time, in ns).
    pub time: f64,
    /// Particle positions, m.
    pub positions: Vec<Vec3A>,
    /// Particle velocities, m/s, when the recording keeps speeds.
    pub velocities: Option<Vec<Vec3A>>,
    /// Each particle's conformation tensor, when the world carries them (the `/conformation`
    /// message; same order as `positions`).
    pub conformations: Option<Vec<Conformation>>,
    /// The step's statistics (the `/stats` message).
    pub stats: StepStats,
}

impl FrameIn {
    /// The world's state now: its step, time, positions, statistics, velocities when `speeds`,
    /// and its conformation tensors when it carries them.
    pub fn of_world(world: &dyn Simulation, speeds: bool) -> FrameIn {
        let tensors = world.conformations();
        FrameIn {
            step: world.step_count(),
            time: world.time(),
            positions: world.positions().to_vec(),
            velocities: speeds.then(|| world.velocities().to_vec()),
            conformations: (!tensors.is_empty() && tensors.len() == world.positions().len())
                .then(|| tensors.to_vec()),
            stats: world.stats().clone(),
        }
    }
}

/// Where a recording is in its life.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RecorderState {
    /// Frames are being written.
    Recording,
    /// Stopped and finished: summary and index written.
    Finished,
    /// Stopped by an error (`error` says which); the file was finished if it could be.
    Failed,
}

/// What a recording has done so far.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RecorderStatus {
    /// The file name in the data directory (or the path given on the command line).
    pub name: String,
    /// Recording, finished or failed.
    pub state: RecorderState,
    /// Why it failed, when it did.
    pub error: Option<String>,
    /// Every this many steps.
    pub every: u32,
    /// Whether clouds carry speeds.
    pub speed: bool,
    /// Frames written.
    pub frames: u64,
    /// Bytes written to the file so far.
    pub bytes: u64,
    /// Step of the first frame.
    pub first_step: Option<u64>,
    /// Step of the last frame.
    pub last_step: Option<u64>,
    /// Simulated seconds between the first and the last frame.
    pub duration_s: f64,
    /// Wall-clock start, RFC 3339 UTC.
    pub started: String,
}

/// Anything a recording can be written to (a file; a failing sink in tests).
pub trait Sink: Write + Seek + Send {}
impl<T: Write + Seek + Send> Sink for T {}

/// Counts the bytes that reach the sink, for the size limit and the status.
struct Counted {
    inner: Box<dyn Sink>,
    position: u64,
    high: Arc<AtomicU64>,
}

impl Write for Counted {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.position += n as u64;
        self.high.fetch_max(self.position, Ordering::Relaxed);
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl Seek for Counted {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.position = self.inner.seek(pos)?;
        Ok(self.position)
    }
}

enum Item {
    Frame(Box<FrameIn>),
    Params { time: f64, params: Box<SimParams> },
}

/// A recording in progress: the sending end of the writer thread's channel.
pub struct Recorder {
    sender: Option<SyncSender<Item>>,
    thread: Option<JoinHandle<()>>,
    status: Arc<Mutex<RecorderStatus>>,
    bytes: Arc<AtomicU64>,
    every: u32,
    speed: bool,
    path: PathBuf,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// Creates `path` for writing, refusing to overwrite anything that exists.
pub fn create_new(path: &Path) -> Result<File, RecordError> {
    OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::AlreadyExists => RecordError::Exists(
                path.file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default(),
            ),
            _ => RecordError::io(path, e),
        })
}

impl Recorder {
    /// Creates the file at `path` (never overwriting one) and starts the writer thread; the
    /// status names it `name`.
    pub fn create(
        path: &Path,
        name: &str,
        start: RecordingStart,
        options: RecordOptions,
    ) -> Result<Recorder, RecordError> {
        let file = create_new(path)?;
        let sink = BufWriter::with_capacity(1 << 20, file);
        let mut recorder = Recorder::with_sink(Box::new(sink), name, start, options)?;
        recorder.path = path.to_path_buf();
        Ok(recorder)
    }

    /// Starts a recording into any sink (tests use one that fails).
    pub fn with_sink(
        sink: Box<dyn Sink>,
        name: &str,
        start: RecordingStart,
        options: RecordOptions,
    ) -> Result<Recorder, RecordError> {
        let every = options.every.max(1);
        let bytes = Arc::new(AtomicU64::new(0));
        let counted = Counted {
            inner: sink,
            position: 0,
            high: bytes.clone(),
        };
        let mut writer = mcap::WriteOptions::new()
            .compression(options.compression.then_some(mcap::Compression::Zstd))
            .compression_threads(0)
            .profile("")
            .library(format!("pbf-server {}", env!("CARGO_PKG_VERSION")))
            .create(counted)?;
        let channels = Channels::add(&mut writer)?;
        writer.write_metadata(&metadata(&start, every, options.speed))?;
        let status = Arc::new(Mutex::new(RecorderStatus {
            name: name.to_string(),
            state: RecorderState::Recording,
            error: None,
            every,
            speed: options.speed,
            frames: 0,
            bytes: 0,
            first_step: None,
            last_step: None,
            duration_s: 0.0,
            started: utc_stamp(start.started),
        }));
        let (sender, inbox) = mpsc::sync_channel(options.queue_frames.max(1));
        let speed = options.speed;
        let thread = {
            let status = status.clone();
            let bytes = bytes.clone();
            std::thread::Builder::new()
                .name(format!("record-{}", start.session))
                .spawn(move || {
                    WriterThread {
                        writer: Some(writer),
                        channels,
                        status,
                        bytes,
                        options,
                        cloud: Vec::new(),
                        tensors: Vec::new(),
                        speeds: Vec::new(),
                        first_time: None,
                    }
                    .run(inbox)
                })
                .map_err(|e| RecordError::io("writer thread", e))?
        };
        Ok(Recorder {
            sender: Some(sender),
            thread: Some(thread),
            status,
            bytes,
            every,
            speed,
            path: PathBuf::new(),
        })
    }

    /// Record every this many steps.
    pub fn every(&self) -> u32 {
        self.every
    }

    /// Whether frames should carry velocities (the clouds' speed field).
    pub fn wants_speed(&self) -> bool {
        self.speed
    }

    /// The file, when the recorder was created on one.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Hands a frame to the writer, waiting while its channel is full (never dropping one).
    /// Fails when the writer has stopped (I/O error, size limit): the recording is over.
    pub fn record(&self, frame: FrameIn) -> Result<(), RecordError> {
        self.send(Item::Frame(Box::new(frame)))
    }

    /// Records a change of parameters (the `/params` topic) at simulated time `time`, s.
    pub fn params(&self, time: f64, params: &SimParams) -> Result<(), RecordError> {
        self.send(Item::Params {
            time,
            params: Box::new(params.clone()),
        })
    }

    fn send(&self, item: Item) -> Result<(), RecordError> {
        let sent = match &self.sender {
            Some(sender) => sender.send(item).is_ok(),
            None => false,
        };
        if sent {
            Ok(())
        } else {
            Err(RecordError::Stopped(
                self.status()
                    .error
                    .unwrap_or_else(|| "the writer has finished".into()),
            ))
        }
    }

    /// What it has done so far.
    pub fn status(&self) -> RecorderStatus {
        let mut s = lock(&self.status).clone();
        s.bytes = self.bytes.load(Ordering::Relaxed);
        s
    }

    /// Whether the writer has stopped with an error.
    pub fn failed(&self) -> bool {
        lock(&self.status).state == RecorderState::Failed
    }

    /// The shared status, for a view that outlives the recorder.
    pub fn status_cell(&self) -> Arc<Mutex<RecorderStatus>> {
        self.status.clone()
    }

    /// Writes what is queued, the summary and the index, and waits for the writer thread.
    pub fn finish(mut self) -> RecorderStatus {
        self.close();
        self.status()
    }

    fn close(&mut self) {
        // Closing the channel tells the writer to finish once it has written what is queued.
        self.sender = None;
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
        let mut s = lock(&self.status);
        s.bytes = self.bytes.load(Ordering::Relaxed);
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.close();
    }
}

fn metadata(start: &RecordingStart, every: u32, speed: bool) -> mcap::records::Metadata {
    let mut map = BTreeMap::new();
    map.insert("scene".into(), json(&start.scene));
    map.insert("params".into(), json(&start.params));
    map.insert("session".into(), start.session.clone());
    map.insert("server_version".into(), env!("CARGO_PKG_VERSION").into());
    map.insert("started".into(), utc_stamp(start.started));
    map.insert("every".into(), every.to_string());
    map.insert("speed".into(), speed.to_string());
    mcap::records::Metadata {
        name: METADATA_NAME.into(),
        metadata: map,
    }
}

/// Plain data as JSON (scenes and parameters cannot fail to serialize).
fn json<T: Serialize>(value: &T) -> String {
    serde_json::to_string(value).unwrap_or_default()
}

/// The channels' ids; `/conformation`'s once its first message is written.
struct Channels {
    particles: u16,
    stats: u16,
    params: u16,
    conformation: Option<u16>,
}

impl Channels {
    fn add(writer: &mut mcap::Writer<Counted>) -> Result<Channels, RecordError> {
        let cloud = writer.add_schema(
            pointcloud::SCHEMA_NAME,
            pointcloud::SCHEMA_ENCODING,
            pointcloud::DESCRIPTOR,
        )?;
        let stats = writer.add_schema("pbf.StepStats", "jsonschema", STATS_SCHEMA.as_bytes())?;
        let params = writer.add_schema("pbf.SimParams", "jsonschema", PARAMS_SCHEMA.as_bytes())?;
        let none = BTreeMap::new();
        Ok(Channels {
            particles: writer.add_channel(
                cloud,
                PARTICLES_TOPIC,
                pointcloud::MESSAGE_ENCODING,
                &none,
            )?,
            stats: writer.add_channel(stats, STATS_TOPIC, "json", &none)?,
            params: writer.add_channel(params, PARAMS_TOPIC, "json", &none)?,
            conformation: None,
        })
    }

    /// The `/conformation` channel, added the first time a frame carries tensors: a Newtonian
    /// recording has no such channel at all.
    fn conformation(&mut self, writer: &mut mcap::Writer<Counted>) -> Result<u16, RecordError> {
        if let Some(id) = self.conformation {
            return Ok(id);
        }
        // The same schema as /particles: mcap's writer hands back the id it already has.
        let cloud = writer.add_schema(
            pointcloud::SCHEMA_NAME,
            pointcloud::SCHEMA_ENCODING,
            pointcloud::DESCRIPTOR,
        )?;
        let id = writer.add_channel(
            cloud,
            CONFORMATION_TOPIC,
            pointcloud::MESSAGE_ENCODING,
            &BTreeMap::new(),
        )?;
        self.conformation = Some(id);
        Ok(id)
    }
}

/// Simulated seconds as the messages' log time, ns.
pub fn time_ns(time: f64) -> u64 {
    (time.max(0.0) * 1e9).round() as u64
}

struct WriterThread {
    writer: Option<mcap::Writer<Counted>>,
    channels: Channels,
    status: Arc<Mutex<RecorderStatus>>,
    bytes: Arc<AtomicU64>,
    options: RecordOptions,
    cloud: Vec<u8>,
    tensors: Vec<u8>,
    speeds: Vec<f32>,
    first_time: Option<f64>,
}

impl WriterThread {
    fn run(mut self, inbox: mpsc::Receiver<Item>) {
        let outcome = self.write_all(&inbox);
        // Finish the file in every case: after the size limit it is whole; after an I/O error
        // finishing may fail too, which the error state already says.
        let finished = self
            .writer
            .take()
            .map(|mut w| {
                let summary = w.finish().map(|_| ());
                let flushed = w.into_inner().flush().map_err(mcap::McapError::from);
                summary.and(flushed)
            })
            .unwrap_or(Ok(()));
        let mut s = lock(&self.status);
        s.bytes = self.bytes.load(Ordering::Relaxed);
        match outcome.and(finished.map_err(RecordError::from)) {
            Ok(()) => s.state = RecorderState::Finished,
            Err(e) => {
                s.state = RecorderState::Failed;
                s.error = Some(e.to_string());
            }
        }
    }

    fn write_all(&mut self, inbox: &mpsc::Receiver<Item>) -> Result<(), RecordError> {
        let mut last_flush = Instant::now();
        loop {
            let wait = self
                .options
                .flush_interval
                .saturating_sub(last_flush.elapsed());
            match inbox.recv_timeout(wait) {
                Ok(Item::Frame(frame)) => self.frame(*frame)?,
                Ok(Item::Params { time, params }) => {
                    let data = serde_json::to_vec(&*params).unwrap_or_default();
                    let t = time_ns(time);
                    self.write(self.channels.params, 0, t, &data)?;
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return Ok(()),
            }
            if last_flush.elapsed() >= self.options.flush_interval {
                if let Some(w) = self.writer.as_mut() {
                    w.flush()?;
                }
                last_flush = Instant::now();
            }
            let bytes = self.bytes.load(Ordering::Relaxed);
            if bytes > self.options.max_bytes {
                return Err(RecordError::SizeLimit {
                    limit: self.options.max_bytes,
                });
            }
        }
    }

    fn write(
        &mut self,
        channel: u16,
        sequence: u32,
        log_time: u64,
        data: &[u8],
    ) -> Result<(), RecordError> {
        let Some(w) = self.writer.as_mut() else {
            return Ok(());
        };
        w.write_to_known_channel(
            &MessageHeader {
                channel_id: channel,
                sequence,
                log_time,
                publish_time: log_time,
            },
            data,
        )?;
        Ok(())
    }

    fn frame(&mut self, frame: FrameIn) -> Result<(), RecordError> {
        let t = time_ns(frame.time);
        if let Some(tensors) = &frame.conformations {
            // Before the particles, so that a reader meets a frame's tensors before its frame.
            let channel = match self.writer.as_mut() {
                Some(w) => self.channels.conformation(w)?,
                None => return Ok(()),
            };
            let mut bytes = std::mem::take(&mut self.tensors);
            conformation::encode(&mut bytes, t, &frame.positions, tensors);
            let written = self.write(channel, frame.step as u32, t, &bytes);
            self.tensors = bytes;
            written?;
        }
        let speeds = match (&frame.velocities, self.options.speed) {
            (Some(v), true) => {
                self.speeds.clear();
                self.speeds.extend(v.iter().map(|v| v.length()));
                Some(&self.speeds[..])
            }
            _ => None,
        };
        let mut cloud = std::mem::take(&mut self.cloud);
        pointcloud::encode(&mut cloud, t, &frame.positions, speeds);
        // The step is the message's sequence number (replay seeks by it).
        let written = self.write(self.channels.particles, frame.step as u32, t, &cloud);
        self.cloud = cloud;
        written?;
        let stats = serde_json::to_vec(&frame.stats).unwrap_or_default();
        self.write(self.channels.stats, frame.step as u32, t, &stats)?;
        let first = *self.first_time.get_or_insert(frame.time);
        let mut s = lock(&self.status);
        s.frames += 1;
        s.first_step.get_or_insert(frame.step);
        s.last_step = Some(frame.step);
        s.duration_s = frame.time - first;
        s.bytes = self.bytes.load(Ordering::Relaxed);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pbf_sim::Preset;

    /// Accepts `room` bytes, then fails like a full disk.
    struct FullDisk {
        room: usize,
        data: std::io::Cursor<Vec<u8>>,
    }

    impl Write for FullDisk {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            if self.data.position() as usize + buf.len() > self.room {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::StorageFull,
                    "No space left on device",
                ));
            }
            self.data.write(buf)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl Seek for FullDisk {
        fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
            self.data.seek(pos)
        }
    }

    fn start() -> RecordingStart {
        let (scene, params) = Preset::Report2018.build(None).unwrap();
        RecordingStart {
            session: "t".into(),
            scene,
            params,
            started: SystemTime::now(),
        }
    }

    fn frame(step: u64) -> FrameIn {
        FrameIn {
            step,
            time: step as f64 * 0.01,
            positions: (0..2000)
                .map(|i| Vec3A::splat(i as f32 * step as f32))
                .collect(),
            ..Default::default()
        }
    }

    #[test]
    fn a_full_disk_fails_the_recording_without_a_panic() {
        let sink = FullDisk {
            room: 100_000,
            data: Default::default(),
        };
        let options = RecordOptions {
            compression: false,
            ..Default::default()
        };
        let recorder = Recorder::with_sink(Box::new(sink), "full", start(), options).unwrap();
        let mut refused = false;
        for step in 0..200 {
            if recorder.record(frame(step)).is_err() {
                refused = true;
                break;
            }
        }
        assert!(refused, "frames were accepted past a full disk");
        let status = recorder.finish();
        assert_eq!(status.state, RecorderState::Failed);
        assert!(
            status.error.as_deref().unwrap_or("").contains("space"),
            "{status:?}"
        );
    }

    #[test]
    fn the_size_limit_stops_and_finishes_the_file() {
        let options = RecordOptions {
            max_bytes: 200_000,
            compression: false,
            ..Default::default()
        };
        let sink = std::io::Cursor::new(Vec::new());
        let recorder = Recorder::with_sink(Box::new(sink), "small", start(), options).unwrap();
        let mut sent = 0;
        while recorder.record(frame(sent)).is_ok() && sent < 1000 {
            sent += 1;
        }
        let status = recorder.finish();
        assert_eq!(status.state, RecorderState::Failed);
        assert!(status.error.unwrap().contains("size limit"));
        assert!(status.frames > 0 && status.frames < 1000);
    }
}
