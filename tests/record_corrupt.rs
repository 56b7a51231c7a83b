//! Damaged and hostile files in the data directory: every reader of `crates/pbf-record` ends in `Ok`
//! or a `RecordError` for any bytes, with bounded memory and time, never a panic or an abort.
//!
//! - The reproductions of the hostile test: a 17-byte file whose first record claims 2⁶⁰
//!   bytes, finished files whose metadata index claims 100 GiB, 2⁶³ and u64::MAX bytes, a
//!   chunk index and a chunk header that claim more than a chunk may hold, a decompression
//!   bomb (a zstd frame of a few hundred bytes that expands to 18 MB). Each is a clean error,
//!   listed with its `error` and skipped (with its error) by the start-up recovery, which still
//!   recovers a good unfinished file beside it.
//! - A fuzz-style property test, without new dependencies: real recordings (finished with zstd
//!   chunks, unfinished, finished with uncompressed chunks) mutated many times over by a seeded
//!   splitmix64 (bit flips, byte overwrites, truncations, inserted and deleted runs, length
//!   fields overwritten with huge values), each copy opened, listed, recovered and read back
//!   (every message decoded, `params_at`, `time_of_step`) under `catch_unwind`, in a thread of
//!   its own with a time limit, and with its peak allocation measured by a counting global
//!   allocator. `PBF_FUZZ_SEED` and `PBF_FUZZ_CASES` change the seed and the number of cases;
//!   `PBF_FUZZ_CASE` runs one case. A failure names the seed, the case and its mutations, and
//!   keeps the file.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::{Cell, RefCell};
use std::io::Write as _;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime};

use glam::Vec3A;
use pbf_record::bounded::{MAX_RECORD_BYTES, MIN_CHUNK_ALLOWANCE};
use pbf_record::{catalog, pointcloud, recover, FrameIn, RecordOptions, Recorder, RecordingStart};
use pbf_record::{RecordError, Recording};
use pbf_sim::{Preset, StepStats};

// ---------------------------------------------------------------------------------------------
// A counting allocator: live and peak bytes of this thread
// ---------------------------------------------------------------------------------------------

/// The system allocator, keeping per thread the bytes it holds, their peak and the largest
/// single request: each case runs on a thread of its own, so the figures are that case's.
struct CountingAllocator;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// A request above this is reported on stderr with the case that made it, before the system
/// allocator sees it: should it abort the process, the report says which case to rerun.
const HUGE_REQUEST: usize = 1 << 30;

thread_local! {
    /// Bytes allocated by this thread and not freed (by it).
    static LIVE: Cell<i64> = const { Cell::new(0) };
    /// The most `LIVE` has been since the last [`reset_peak`].
    static PEAK: Cell<i64> = const { Cell::new(0) };
    /// The largest single request since the last [`reset_peak`].
    static LARGEST: Cell<usize> = const { Cell::new(0) };
    /// What this thread runs, for the report of a huge request.
    static CASE: RefCell<String> = const { RefCell::new(String::new()) };
    /// Set while reporting, so the report's own allocations are not counted or reported.
    static IN_HOOK: Cell<bool> = const { Cell::new(false) };
}

fn grew(size: usize) {
    // `try_with`: a thread being torn down may still allocate.
    let _ = LARGEST.try_with(|l| l.set(l.get().max(size)));
    let _ = LIVE.try_with(|live| {
        let now = live.get() + size as i64;
        live.set(now);
        let _ = PEAK.try_with(|p| p.set(p.get().max(now)));
    });
    if size > HUGE_REQUEST && !IN_HOOK.try_with(Cell::get).unwrap_or(true) {
        let _ = IN_HOOK.try_with(|h| h.set(true));
        let _ = CASE.try_with(|case| {
            if let Ok(case) = case.try_borrow() {
                let _ = writeln!(std::io::stderr(), "allocation of {size} bytes in {case}");
            }
        });
        let _ = IN_HOOK.try_with(|h| h.set(false));
    }
}

fn shrank(size: usize) {
    let _ = LIVE.try_with(|live| live.set(live.get() - size as i64));
}

// SAFETY: every call is forwarded unchanged to `System`; the counting touches only
// const-initialised thread-locals without destructors (and, for a huge request, stderr).
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        grew(layout.size());
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        grew(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        shrank(layout.size());
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        grew(new_size);
        let moved = unsafe { System.realloc(ptr, layout, new_size) };
        shrank(if moved.is_null() {
            new_size
        } else {
            layout.size()
        });
        moved
    }
}

/// Starts measuring this thread's peak from what it holds now.
fn reset_peak() {
    PEAK.with(|p| p.set(LIVE.with(Cell::get)));
    LARGEST.with(|l| l.set(0));
}

/// Bytes above what the thread held at [`reset_peak`], at the peak; and the largest request.
fn peak_since_reset(base: i64) -> (u64, usize) {
    (
        (PEAK.with(Cell::get) - base).max(0) as u64,
        LARGEST.with(Cell::get),
    )
}

// ---------------------------------------------------------------------------------------------
// Recordings to break
// ---------------------------------------------------------------------------------------------

/// A fresh directory under the system's temporary one, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> TempDir {
        static NEXT: AtomicU32 = AtomicU32::new(0);
        let dir = std::env::temp_dir().join(format!(
            "pbf-corrupt-{tag}-{}-{}",
            std::process::id(),
            NEXT.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }

    fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Positions that do not compress to nothing: a little noise around a lattice.
fn positions(count: usize, step: u64) -> Vec<Vec3A> {
    let mut rng = SplitMix64(step.wrapping_mul(0x9e37_79b9) ^ 7);
    (0..count)
        .map(|i| {
            let jitter = (rng.next() % 1000) as f32 * 1e-5;
            Vec3A::new(
                (i % 10) as f32 * 0.01 + jitter,
                (i / 100) as f32 * 0.01 + step as f32 * 1e-4,
                ((i / 10) % 10) as f32 * 0.01 - jitter,
            )
        })
        .collect()
}

/// Writes a recording of `frames` frames of `points` points (with speeds) at `path`, one
/// chunk per frame (the writer flushes after every item), a change of parameters after the
/// first third; `compression` false writes uncompressed chunks.
fn write_recording(path: &Path, frames: u64, points: usize, compression: bool) {
    let (scene, params) = Preset::Report2018.build(None).unwrap();
    let recorder = Recorder::create(
        path,
        "corrupt",
        RecordingStart {
            session: "corrupt".into(),
            scene,
            params: params.clone(),
            started: SystemTime::now(),
        },
        RecordOptions {
            every: 2,
            speed: true,
            flush_interval: Duration::ZERO,
            compression,
            ..RecordOptions::default()
        },
    )
    .unwrap();
    for i in 0..frames {
        let step = i * 2;
        if i == frames / 3 {
            let mut changed = params.clone();
            changed.iterations = 3;
            recorder.params(step as f64 * 0.01, &changed).unwrap();
        }
        let positions = positions(points, step);
        // Tensors too (a viscoelastic run's /conformation), so that their decoder meets the
        // mutations as well.
        let tensors = positions
            .iter()
            .map(|p| [1.0 + p.x, 1.0, 1.0 - p.y, p.z, 0.0, 0.5 * p.x])
            .collect();
        recorder
            .record(FrameIn {
                step,
                time: step as f64 * 0.01,
                velocities: Some(positions.iter().map(|p| *p * 2.0).collect()),
                positions,
                conformations: Some(tensors),
                stats: StepStats::default(),
            })
            .unwrap();
    }
    recorder.finish();
}

/// An unfinished recording like a kill -9 leaves: the finished one cut inside its data.
fn write_unfinished(path: &Path, scratch: &Path) {
    write_recording(scratch, 20, 150, true);
    let bytes = std::fs::read(scratch).unwrap();
    std::fs::write(path, &bytes[..bytes.len() * 3 / 5]).unwrap();
    std::fs::remove_file(scratch).unwrap();
}

// ---------------------------------------------------------------------------------------------
// The structure of a file: where its length and offset fields are
// ---------------------------------------------------------------------------------------------

fn u64_at(bytes: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(bytes.get(at..at + 8)?.try_into().ok()?))
}

fn u32_at(bytes: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(bytes.get(at..at + 4)?.try_into().ok()?))
}

/// A record of the file: its opcode and where its body starts.
#[derive(Clone, Copy, Debug)]
struct RecordAt {
    opcode: u8,
    body: usize,
}

/// The records of a well-formed file, from offset `from` to its end (or the first that does
/// not fit), and those inside its uncompressed chunks.
fn records(bytes: &[u8], from: usize) -> Vec<RecordAt> {
    let mut found = Vec::new();
    let mut at = from;
    while let (Some(&opcode), Some(len)) = (bytes.get(at), u64_at(bytes, at + 1)) {
        let body = at + 9;
        let Some(end) = usize::try_from(len).ok().and_then(|l| body.checked_add(l)) else {
            break;
        };
        if end > bytes.len() {
            break;
        }
        found.push(RecordAt { opcode, body });
        if opcode == 0x06 {
            // An uncompressed chunk: its records, after the header.
            let compression = u32_at(bytes, body + 28).unwrap_or(u32::MAX) as usize;
            let records_at = body + 32 + compression + 8;
            if compression == 0 && records_at <= end {
                let mut inner = records_at;
                while let (Some(&opcode), Some(len)) = (bytes.get(inner), u64_at(bytes, inner + 1))
                {
                    let body = inner + 9;
                    match usize::try_from(len).ok().and_then(|l| body.checked_add(l)) {
                        Some(e) if e <= end => {
                            found.push(RecordAt { opcode, body });
                            inner = e;
                        }
                        _ => break,
                    }
                }
            }
        }
        at = end;
    }
    found
}

/// A length or offset field: where, and 4 or 8 bytes wide.
#[derive(Clone, Copy, Debug)]
struct Field {
    at: usize,
    width: usize,
    what: &'static str,
}

/// The length and offset fields of a well-formed file: every record's length, the chunk
/// headers' and chunk indexes' sizes and offsets, the metadata index, the footer, the string
/// and map lengths of schemas, channels and metadata, the summary offsets.
fn fields(bytes: &[u8]) -> Vec<Field> {
    let mut out = Vec::new();
    let mut push = |at: usize, width: usize, what: &'static str| {
        if at + width <= bytes.len() {
            out.push(Field { at, width, what });
        }
    };
    for r in records(bytes, 8) {
        let b = r.body;
        push(b - 8, 8, "a record's length");
        match r.opcode {
            0x02 => {
                push(b, 8, "the footer's summary start");
                push(b + 8, 8, "the footer's summary offset start");
            }
            0x03 => {
                push(b + 2, 4, "a schema name's length");
                if let Some(name) = u32_at(bytes, b + 2) {
                    let enc = b + 6 + name as usize;
                    push(enc, 4, "a schema encoding's length");
                    if let Some(e) = u32_at(bytes, enc) {
                        push(enc + 4 + e as usize, 4, "a schema's data length");
                    }
                }
            }
            0x04 => {
                push(b + 4, 4, "a channel topic's length");
                if let Some(topic) = u32_at(bytes, b + 4) {
                    let enc = b + 8 + topic as usize;
                    push(enc, 4, "a channel encoding's length");
                    if let Some(e) = u32_at(bytes, enc) {
                        push(enc + 4 + e as usize, 4, "a channel's metadata map length");
                    }
                }
            }
            0x06 => {
                push(b + 16, 8, "a chunk's uncompressed size");
                push(b + 28, 4, "a chunk's compression length");
                let c = u32_at(bytes, b + 28).unwrap_or(0) as usize;
                push(b + 32 + c, 8, "a chunk's compressed size");
            }
            0x07 => push(b + 2, 4, "a message index's length"),
            0x08 => {
                push(b + 16, 8, "a chunk index's chunk offset");
                push(b + 24, 8, "a chunk index's chunk length");
                push(b + 32, 4, "a chunk index's map length");
                if let Some(map) = u32_at(bytes, b + 32) {
                    let after = b + 36 + map as usize;
                    push(after, 8, "a chunk index's message index length");
                    push(after + 8, 4, "a chunk index's compression length");
                    let c = u32_at(bytes, after + 8).unwrap_or(0) as usize;
                    push(after + 12 + c, 8, "a chunk index's compressed size");
                    push(after + 20 + c, 8, "a chunk index's uncompressed size");
                }
            }
            0x0B => push(b + 42, 4, "the statistics' map length"),
            0x0C => {
                push(b, 4, "a metadata name's length");
                if let Some(name) = u32_at(bytes, b) {
                    let map = b + 4 + name as usize;
                    push(map, 4, "a metadata map's length");
                    push(map + 4, 4, "a metadata key's length");
                    if let Some(k) = u32_at(bytes, map + 4) {
                        push(map + 8 + k as usize, 4, "a metadata value's length");
                    }
                }
            }
            0x0D => {
                push(b, 8, "the metadata index's offset");
                push(b + 8, 8, "the metadata index's length");
                push(b + 16, 4, "the metadata index's name length");
            }
            0x0E => {
                push(b + 1, 8, "a summary offset's start");
                push(b + 9, 8, "a summary offset's length");
            }
            // A message: the first bytes of its payload (protobuf keys and lengths, JSON).
            0x05 => {
                push(b + 22, 4, "a message payload's first bytes");
                push(b + 26, 4, "a message payload's next bytes");
            }
            _ => {}
        }
    }
    out
}

/// Where the summary section starts, from the footer; 0 when the file has none.
fn summary_start(bytes: &[u8]) -> usize {
    // The footer is opcode, length and 20 bytes of body, then the end magic: its first field
    // is 28 bytes from the end.
    u64_at(bytes, bytes.len() - 28).unwrap_or(0) as usize
}

// ---------------------------------------------------------------------------------------------
// A deterministic PRNG and the mutations
// ---------------------------------------------------------------------------------------------

/// splitmix64: tiny, fast, and the same sequence from the same seed everywhere.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// A number in `0..n` (`n` > 0).
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }

    fn byte(&mut self) -> u8 {
        self.next() as u8
    }
}

/// Applies one random mutation to `bytes`, saying which.
fn mutate_once(rng: &mut SplitMix64, bytes: &mut Vec<u8>, fields: &[Field]) -> String {
    let len = bytes.len().max(1);
    match rng.below(12) {
        0 | 1 => {
            let flips = 1 + rng.below(8);
            let mut at = Vec::new();
            for _ in 0..flips {
                let (i, bit) = (rng.below(len), rng.below(8));
                if let Some(b) = bytes.get_mut(i) {
                    *b ^= 1 << bit;
                    at.push(format!("{i}:{bit}"));
                }
            }
            format!("flip bits {}", at.join(","))
        }
        2 | 3 => {
            let n = 1 + rng.below(16);
            let value = match rng.below(3) {
                0 => Some(0x00),
                1 => Some(0xff),
                _ => None,
            };
            let start = rng.below(len);
            for k in 0..n {
                let v = value.unwrap_or_else(|| rng.byte());
                if let Some(b) = bytes.get_mut(start + k * (1 + rng.below(4))) {
                    *b = v;
                }
            }
            format!("overwrite {n} bytes from {start} with {value:?} (None: random)")
        }
        4 => {
            let at = rng.below(len);
            bytes.truncate(at);
            format!("truncate at {at}")
        }
        5 => {
            let at = rng.below(len);
            let n = 1 + rng.below(64);
            let fill = rng.below(3);
            let run: Vec<u8> = (0..n)
                .map(|_| match fill {
                    0 => 0,
                    1 => 0xff,
                    _ => rng.byte(),
                })
                .collect();
            let at = at.min(bytes.len());
            bytes.splice(at..at, run);
            format!("insert {n} bytes (fill {fill}) at {at}")
        }
        6 => {
            let at = rng.below(len);
            let n = (1 + rng.below(256)).min(bytes.len().saturating_sub(at));
            bytes.drain(at..at + n);
            format!("delete {n} bytes at {at}")
        }
        7..=10 if !fields.is_empty() => {
            let field = fields[rng.below(fields.len())];
            let size = bytes.len() as u64;
            let current = if field.width == 8 {
                u64_at(bytes, field.at)
            } else {
                u32_at(bytes, field.at).map(u64::from)
            }
            .unwrap_or(0);
            let value = match rng.below(11) {
                0 => u64::MAX,
                1 => 1 << 63,
                2 => 1 << 40,
                3 => size + 1,
                4 => size,
                5 => 0,
                6 => u64::from(u32::MAX),
                7 => current.wrapping_add(1 + rng.below(64) as u64),
                8 => current.wrapping_sub(1 + rng.below(64) as u64),
                9 => MIN_CHUNK_ALLOWANCE + 1,
                _ => rng.next(),
            };
            if let Some(slot) = bytes.get_mut(field.at..field.at + field.width) {
                slot.copy_from_slice(&value.to_le_bytes()[..field.width]);
            }
            format!(
                "{} at {} ({} bytes) = {value:#x}",
                field.what, field.at, field.width
            )
        }
        _ => {
            // A huge value at a random place, aligned or not.
            let at = rng.below(len);
            let value = [u64::MAX, 1 << 63, 1 << 40, bytes.len() as u64 + 1][rng.below(4)];
            if let Some(slot) = bytes.get_mut(at..at + 8) {
                slot.copy_from_slice(&value.to_le_bytes());
            }
            format!("u64 {value:#x} at {at}")
        }
    }
}

// ---------------------------------------------------------------------------------------------
// What every case runs
// ---------------------------------------------------------------------------------------------

/// Runs `f`, naming it in the error when it panics.
fn no_panic<T>(what: &str, f: impl FnOnce() -> T) -> Result<T, String> {
    catch_unwind(AssertUnwindSafe(f)).map_err(|payload| {
        let said = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_default();
        format!("{what} panicked: {said}")
    })
}

/// Replays an open recording as the server would: every message from the start decoded, from
/// the middle on, the parameters and the step lookups.
fn read_back(recording: &Recording) -> Result<(), String> {
    no_panic("messages_from(0) and decode", || {
        if let Ok(messages) = recording.messages_from(0) {
            for message in messages {
                match message {
                    Ok(m) => {
                        let _ = m.decode();
                    }
                    Err(_) => break,
                }
            }
        }
    })?;
    let middle = recording.first_time_ns / 2 + recording.last_time_ns / 2;
    no_panic("messages_from(middle)", || {
        if let Ok(messages) = recording.messages_from(middle) {
            for m in messages.take(3).flatten() {
                let _ = m.decode();
            }
        }
    })?;
    for at in [0, middle, u64::MAX] {
        no_panic("params_at", || recording.params_at(at))?.ok();
    }
    let middle_step = recording.first_step / 2 + recording.last_step / 2;
    for step in [0, middle_step, u64::MAX] {
        no_panic("time_of_step", || recording.time_of_step(step))?.ok();
    }
    Ok(())
}

/// Opens, reads back, lists, recovers and recovers in place the file `bytes` in `dir` (empty
/// but for it): nothing may panic, and the listing and the recovery must agree with opening.
/// Says whether it opened.
fn exercise(dir: &Path, out_dir: &Path, bytes: &[u8]) -> Result<bool, String> {
    let path = dir.join("case.mcap");
    std::fs::write(&path, bytes).map_err(|e| e.to_string())?;
    let opened = no_panic("Recording::open", || Recording::open(&path))?;
    if let Ok(recording) = &opened {
        read_back(recording)?;
    }
    let listed = no_panic("catalog::list", || catalog::list(dir, |_| false))?
        .map_err(|e| format!("catalog::list failed: {e}"))?;
    match (listed.as_slice(), &opened) {
        ([one], Ok(_)) if one.error.is_none() => {}
        ([one], Err(_)) if one.error.is_some() => {}
        _ => {
            return Err(format!(
                "the listing {listed:?} does not agree with opening: {:?}",
                opened.as_ref().err()
            ))
        }
    }
    let fixed = out_dir.join("fixed.mcap");
    let _ = std::fs::remove_file(&fixed);
    let recovered = no_panic("recover", || recover::recover(&path, &fixed))?;
    if recovered.is_ok() {
        if let Ok(again) = no_panic("Recording::open (recovered)", || Recording::open(&fixed))? {
            read_back(&again)?;
        }
    }
    let _ = std::fs::remove_file(&fixed);
    let in_place = no_panic("catalog::recover_unfinished", || {
        catalog::recover_unfinished(dir)
    })?;
    let expected = match &opened {
        Ok(r) if r.finished() => 0,
        _ => 1,
    };
    if in_place.len() != expected || (opened.is_err() && in_place.iter().any(|(_, r)| r.is_ok())) {
        return Err(format!(
            "recover_unfinished gave {in_place:?} for a file that opened as {:?}",
            opened.as_ref().map(|r| r.finished())
        ));
    }
    Ok(opened.is_ok())
}

/// What a case did: its run time and memory.
struct Measured {
    /// Whether the file opened, or what went wrong.
    outcome: Result<bool, String>,
    elapsed: Duration,
    peak: u64,
    largest: usize,
}

/// Runs [`exercise`] on a thread of its own (a fresh allocation count, and a time limit that
/// catches a loop that never ends); an error when it ran past `limit` or its thread died.
fn measured(bytes: Vec<u8>, description: String, limit: Duration) -> Result<Measured, String> {
    let (done, result) = mpsc::channel();
    std::thread::Builder::new()
        .name("case".into())
        .spawn(move || {
            let dir = TempDir::new("case");
            let out = TempDir::new("out");
            CASE.with(|c| *c.borrow_mut() = description);
            let base = LIVE.with(Cell::get);
            reset_peak();
            let start = Instant::now();
            let outcome = exercise(&dir.0, &out.0, &bytes);
            let elapsed = start.elapsed();
            let (peak, largest) = peak_since_reset(base);
            let _ = done.send(Measured {
                outcome,
                elapsed,
                peak,
                largest,
            });
        })
        .map_err(|e| format!("no thread for the case: {e}"))?;
    result.recv_timeout(limit).map_err(|e| match e {
        mpsc::RecvTimeoutError::Timeout => format!("did not finish within {limit:?}"),
        mpsc::RecvTimeoutError::Disconnected => "its thread died".to_string(),
    })
}

fn env_u64(name: &str) -> Option<u64> {
    let text = std::env::var(name).ok()?;
    let text = text.trim();
    match text.strip_prefix("0x") {
        Some(hex) => u64::from_str_radix(hex, 16).ok(),
        None => text.parse().ok(),
    }
}

/// A case's own seed, from the run's seed and its number.
fn case_seed(seed: u64, case: u64) -> u64 {
    SplitMix64(seed ^ case.wrapping_mul(0xd134_2543_de82_ef95)).next()
}

#[test]
fn any_mutation_of_a_recording_reads_as_ok_or_an_error_within_bounds() {
    let seed = env_u64("PBF_FUZZ_SEED").unwrap_or(0x5eed_0fc0_ffee);
    // About 6 ms a case on a 2-core machine: 3000 cases in ~18 s.
    let cases = env_u64("PBF_FUZZ_CASES").unwrap_or(3000);
    let only = env_u64("PBF_FUZZ_CASE");
    // A case takes a few milliseconds (the slowest about 25 ms on an idle 2-core machine, a
    // second with a build beside it); a case over 2 s twice over is a failure, and one past
    // 20 s is a loop that does not end.
    let case_limit = Duration::from_secs(2);
    let hang_limit = Duration::from_secs(20);
    let slack: u64 = 64 << 20;

    let dir = TempDir::new("bases");
    let finished = dir.path("finished.mcap");
    write_recording(&finished, 24, 150, true);
    let unfinished = dir.path("unfinished.mcap");
    write_unfinished(&unfinished, &dir.path("scratch.mcap"));
    let plain = dir.path("plain.mcap");
    write_recording(&plain, 16, 120, false);
    let mut bases = Vec::new();
    for (name, path) in [
        ("finished", &finished),
        ("unfinished", &unfinished),
        ("uncompressed", &plain),
    ] {
        let bytes = std::fs::read(path).unwrap();
        let fields = fields(&bytes);
        assert!(
            fields.len() > 40,
            "{name}: only {} fields found",
            fields.len()
        );
        // What the good file needs: the bound is that plus the slack.
        let good = measured(bytes.clone(), format!("the good {name} file"), hang_limit)
            .unwrap_or_else(|e| panic!("the good {name} file: {e}"));
        let opened = good
            .outcome
            .unwrap_or_else(|e| panic!("the good {name} file fails: {e}"));
        assert!(opened, "the good {name} file does not open");
        eprintln!(
            "{name}: {} bytes, {} fields, good file {:?}, peak {} KiB",
            bytes.len(),
            fields.len(),
            good.elapsed,
            good.peak >> 10
        );
        bases.push((name, bytes, fields, good.peak));
    }

    let started = Instant::now();
    let (mut slowest, mut slowest_case, mut highest, mut errors, mut ran) =
        (Duration::ZERO, 0, 0u64, 0usize, 0u64);
    for case in 0..cases {
        if only.is_some_and(|o| o != case) {
            continue;
        }
        let mut rng = SplitMix64(case_seed(seed, case));
        let (name, base, fields, good_peak) = &bases[case as usize % bases.len()];
        let mut bytes = base.clone();
        // One mutation two times in three, else two or three.
        let count = match rng.below(3) {
            0 => 2 + rng.below(2),
            _ => 1,
        };
        let mutations: Vec<String> = (0..count)
            .map(|_| mutate_once(&mut rng, &mut bytes, fields))
            .collect();
        let description = format!(
            "seed {seed:#x} case {case} ({name}, rerun with PBF_FUZZ_SEED={seed:#x} \
             PBF_FUZZ_CASE={case}): {}",
            mutations.join("; ")
        );
        let keep = |why: &str| -> String {
            let kept = std::env::temp_dir().join(format!("pbf-corrupt-{seed:x}-{case}.mcap"));
            let _ = std::fs::write(&kept, &bytes);
            format!(
                "{description}: {why} (the file is kept at {})",
                kept.display()
            )
        };
        let run = || {
            measured(bytes.clone(), description.clone(), hang_limit)
                .unwrap_or_else(|e| panic!("{}", keep(&e)))
        };
        let mut m = run();
        if m.elapsed >= case_limit {
            // Once more, so a moment of load on the machine does not fail the test.
            let first = m.elapsed;
            m = run();
            assert!(
                m.elapsed < case_limit,
                "{}",
                keep(&format!("took {first:?}, then {:?}", m.elapsed))
            );
        }
        let opened = m.outcome.as_ref().unwrap_or_else(|e| panic!("{}", keep(e)));
        assert!(
            m.peak <= good_peak + slack && (m.largest as u64) <= good_peak + slack,
            "{}",
            keep(&format!(
                "peak allocation {} bytes (largest request {}), the good file needs {good_peak}",
                m.peak, m.largest
            ))
        );
        if m.elapsed > slowest {
            (slowest, slowest_case) = (m.elapsed, case);
        }
        highest = highest.max(m.peak);
        errors += usize::from(!opened);
        ran += 1;
    }
    eprintln!(
        "{ran} cases (seed {seed:#x}) in {:?}: {errors} could not be opened, slowest {:?} \
         (case {slowest_case}), highest peak {} KiB",
        started.elapsed(),
        slowest,
        highest >> 10
    );
}

/// A varint as protobuf writes it.
fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// A protobuf key.
fn key(out: &mut Vec<u8>, field: u64, wire: u64) {
    varint(out, (field << 3) | wire);
}

/// A length-delimited protobuf field.
fn len_field(out: &mut Vec<u8>, field: u64, bytes: &[u8]) {
    key(out, field, 2);
    varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}

/// A value at an edge: 0, the sizes around a point, the u32, usize and u64 limits, or random.
fn edge(rng: &mut SplitMix64) -> u64 {
    let edges = [
        0,
        1,
        4,
        8,
        11,
        12,
        16,
        u64::from(u32::MAX),
        u64::MAX,
        1 << 63,
        usize::MAX as u64 - 3,
        usize::MAX as u64 - 1,
        u64::MAX / 1_000_000_000 + 1,
    ];
    match rng.below(edges.len() + 3) {
        i if i < edges.len() => edges[i],
        _ => rng.next() % 64,
    }
}

/// An integer field written as a varint or a fixed32, at random.
fn int_field(rng: &mut SplitMix64, out: &mut Vec<u8>, field: u64, value: u64) {
    if rng.below(2) == 0 {
        key(out, field, 0);
        varint(out, value);
    } else {
        key(out, field, 5);
        out.extend_from_slice(&(value as u32).to_le_bytes());
    }
}

/// A `foxglove.PointCloud` built from edge values: timestamps, a stride and field offsets that
/// overflow, strides of 0, data that does not fill a point, fields missing or repeated.
fn random_cloud(rng: &mut SplitMix64) -> Vec<u8> {
    let mut out = Vec::new();
    let mut ts = Vec::new();
    key(&mut ts, 1, 0);
    varint(&mut ts, edge(rng));
    key(&mut ts, 2, 0);
    varint(&mut ts, edge(rng));
    len_field(&mut out, 1, &ts);
    let stride = edge(rng);
    int_field(rng, &mut out, 4, stride);
    for name in ["x", "y", "z", "speed", "x"] {
        if rng.below(8) == 0 {
            continue;
        }
        let mut f = Vec::new();
        len_field(&mut f, 1, name.as_bytes());
        let offset = edge(rng);
        int_field(rng, &mut f, 2, offset);
        key(&mut f, 3, 0);
        varint(&mut f, if rng.below(10) == 0 { edge(rng) } else { 7 });
        len_field(&mut out, 5, &f);
    }
    let data_len = match rng.below(3) {
        0 => (stride as usize).min(64) * rng.below(4),
        _ => rng.below(100),
    };
    len_field(&mut out, 6, &vec![0x3f; data_len]);
    out
}

#[test]
fn any_mutation_of_a_point_cloud_decodes_or_is_an_error() {
    let seed = env_u64("PBF_FUZZ_SEED").unwrap_or(0xc10d_5eed);
    let points = positions(40, 3);
    let speeds: Vec<f32> = (0..40).map(|i| i as f32 * 0.1).collect();
    let mut good = Vec::new();
    pointcloud::encode(&mut good, 1_234_567_890_123, &points, Some(&speeds));
    assert_eq!(pointcloud::decode(&good).unwrap().positions, points);
    // The header, before the point data, is where the lengths, offsets and the stride are.
    let header = good.len() - points.len() * 16;
    let started = Instant::now();
    for case in 0..20_000u64 {
        let mut rng = SplitMix64(case_seed(seed, case));
        // Every other case a cloud built from edge values, then mutated too.
        let built = case % 2 == 1;
        let mut bytes = if built {
            random_cloud(&mut rng)
        } else {
            good.clone()
        };
        let mut said = vec![format!("built: {built}")];
        for _ in 0..1 + rng.below(3) {
            let span = header.min(bytes.len());
            if span == 0 {
                break;
            }
            let at = rng.below(span);
            said.push(match rng.below(5) {
                0 => {
                    let bit = rng.below(8);
                    bytes[at] ^= 1 << bit;
                    format!("flip {at}:{bit}")
                }
                1 => {
                    let v = [0u8, 0xff, 0x80, rng.byte()][rng.below(4)];
                    bytes[at] = v;
                    format!("byte {at} = {v:#x}")
                }
                2 => {
                    // A varint, huge or small, over whatever was there.
                    let value =
                        [u64::MAX, 1 << 63, 1 << 40, usize::MAX as u64 - 3, 0, 4, 12][rng.below(7)];
                    let mut v = Vec::new();
                    varint(&mut v, value);
                    let end = (at + v.len()).min(bytes.len());
                    let n = end - at;
                    bytes.splice(at..end, v.into_iter().take(n.max(1)));
                    format!("varint {value:#x} at {at}")
                }
                3 => {
                    bytes.truncate(at);
                    format!("truncate at {at}")
                }
                _ => {
                    let n = 1 + rng.below(8);
                    let end = (at + n).min(bytes.len());
                    bytes.drain(at..end);
                    format!("delete {n} at {at}")
                }
            });
        }
        let decoded = no_panic("pointcloud::decode", || pointcloud::decode(&bytes))
            .unwrap_or_else(|e| panic!("seed {seed:#x} case {case}: {}: {e}", said.join("; ")));
        if let Ok(cloud) = decoded {
            // At least 12 bytes of payload a point.
            assert!(
                cloud.positions.len() * 12 <= bytes.len(),
                "seed {seed:#x} case {case}: {}: {} points from {} bytes",
                said.join("; "),
                cloud.positions.len(),
                bytes.len()
            );
        }
    }
    assert!(
        started.elapsed() < Duration::from_secs(5),
        "{:?}",
        started.elapsed()
    );
}

// ---------------------------------------------------------------------------------------------
// The reproductions
// ---------------------------------------------------------------------------------------------

/// Runs `f` measuring this thread's peak allocation above what it holds now.
fn with_peak<T>(f: impl FnOnce() -> T) -> (T, u64) {
    let base = LIVE.with(Cell::get);
    reset_peak();
    let out = f();
    (out, peak_since_reset(base).0)
}

/// `bad` (named `name` in `dir`, beside a good unfinished recording) is a clean error to open,
/// within `max_peak` bytes and a second; listed with its error; reported and left alone by
/// the start-up recovery, which recovers the good file.
fn assert_rejected_everywhere(name: &str, bad: &[u8], max_peak: u64) -> RecordError {
    let dir = TempDir::new("reject");
    let path = dir.path(name);
    std::fs::write(&path, bad).unwrap();
    write_unfinished(&dir.path("good.mcap"), &dir.path(".scratch"));
    let start = Instant::now();
    let (opened, peak) = with_peak(|| Recording::open(&path));
    let Err(error) = opened else {
        panic!("{name} opened");
    };
    assert!(start.elapsed() < Duration::from_secs(1), "{name}: slow");
    assert!(peak <= max_peak, "{name}: {peak} bytes allocated to open");

    let listed = catalog::list(&dir.0, |_| false).unwrap();
    let entry = listed.iter().find(|l| l.name == name).unwrap();
    assert!(entry.error.is_some(), "{name} listed without an error");
    assert_eq!(entry.size, bad.len() as u64);
    let good = listed.iter().find(|l| l.name == "good.mcap").unwrap();
    assert_eq!((good.error.as_deref(), good.finished), (None, false));

    let (recovered, peak) = with_peak(|| catalog::recover_unfinished(&dir.0));
    assert!(
        peak <= max_peak + (16 << 20),
        "{name}: {peak} bytes to recover"
    );
    let outcome = |n: &str| recovered.iter().find(|(m, _)| m == n).map(|(_, r)| r);
    assert!(
        matches!(outcome(name), Some(Err(_))),
        "{name}: {recovered:?}"
    );
    assert!(matches!(outcome("good.mcap"), Some(Ok(r)) if r.frames > 0));
    assert!(Recording::open(&dir.path("good.mcap")).unwrap().finished());
    assert_eq!(std::fs::read(&path).unwrap(), bad, "{name} was changed");
    error
}

#[test]
fn a_first_record_that_claims_2_to_the_60_bytes_is_an_error_not_an_abort() {
    let boom = b"\x89MCAP0\r\n\x01\x00\x00\x00\x00\x00\x00\x00\x10";
    let error = assert_rejected_everywhere("boom.mcap", boom, 4 << 20);
    assert!(matches!(error, RecordError::Corrupt { .. }), "{error}");
    assert!(error.to_string().contains("boom.mcap"), "{error}");
    // Recovering it directly keeps nothing and says it was cut short.
    let dir = TempDir::new("boom");
    std::fs::write(dir.path("boom.mcap"), boom).unwrap();
    let report = recover::recover(&dir.path("boom.mcap"), &dir.path("fixed.mcap")).unwrap();
    assert_eq!((report.messages, report.truncated), (0, true));
}

/// A finished recording with the u64 at `field` (found by `what`) set to `value`.
fn finished_with(value: u64, what: &str) -> Vec<u8> {
    let dir = TempDir::new("finished");
    let path = dir.path("r.mcap");
    write_recording(&path, 12, 100, true);
    let mut bytes = std::fs::read(&path).unwrap();
    let field = fields(&bytes)
        .into_iter()
        .find(|f| f.what == what)
        .unwrap_or_else(|| panic!("no {what}"));
    bytes[field.at..field.at + field.width].copy_from_slice(&value.to_le_bytes()[..field.width]);
    bytes
}

#[test]
fn a_metadata_index_that_claims_100_gib_or_2_to_the_63_is_an_error() {
    for value in [100 << 30, 1 << 63, u64::MAX, MAX_RECORD_BYTES + 1] {
        let bytes = finished_with(value, "the metadata index's length");
        let error = assert_rejected_everywhere("meta.mcap", &bytes, 4 << 20);
        assert!(
            matches!(error, RecordError::Corrupt { .. }),
            "{value}: {error}"
        );
    }
    let bytes = finished_with(u64::MAX - 3, "the metadata index's offset");
    assert_rejected_everywhere("offset.mcap", &bytes, 4 << 20);
}

#[test]
fn summaries_and_chunk_indexes_that_point_outside_the_file_are_errors() {
    for (what, value) in [
        ("a chunk index's uncompressed size", 1 << 40),
        ("a chunk index's uncompressed size", MIN_CHUNK_ALLOWANCE + 1),
        ("a chunk index's compressed size", u64::MAX),
        ("a chunk index's chunk offset", 1 << 63),
        ("a chunk index's compression length", 0xffff_ffff),
        ("the footer's summary start", u64::MAX),
        ("the footer's summary start", 1 << 40),
    ] {
        let bytes = finished_with(value, what);
        let error = assert_rejected_everywhere("index.mcap", &bytes, 4 << 20);
        assert!(
            matches!(error, RecordError::Corrupt { .. }),
            "{what}: {error}"
        );
    }
}

#[test]
fn chunks_that_claim_more_than_1024_times_the_file_in_all_are_an_error() {
    let dir = TempDir::new("budget");
    let path = dir.path("r.mcap");
    write_recording(&path, 24, 150, true);
    let mut bytes = std::fs::read(&path).unwrap();
    // Each chunk within its own bound (16 MiB whatever its size), 24 of them over the file's
    // 1024 times (its size is under 100 kB).
    assert!(bytes.len() * 1024 < 24 * MIN_CHUNK_ALLOWANCE as usize);
    for f in fields(&bytes) {
        if f.what == "a chunk index's uncompressed size" {
            bytes[f.at..f.at + 8].copy_from_slice(&MIN_CHUNK_ALLOWANCE.to_le_bytes());
        }
    }
    let error = assert_rejected_everywhere("budget.mcap", &bytes, 4 << 20);
    assert!(error.to_string().contains("may hold"), "{error}");
}

#[test]
fn a_chunk_that_claims_too_much_ends_an_unfinished_read_where_it_is() {
    let dir = TempDir::new("chunk");
    let path = dir.path("cut.mcap");
    write_unfinished(&path, &dir.path("scratch.mcap"));
    let good = Recording::open(&path).unwrap();
    let mut bytes = std::fs::read(&path).unwrap();
    let chunks: Vec<Field> = fields(&bytes)
        .into_iter()
        .filter(|f| f.what == "a chunk's uncompressed size")
        .collect();
    let third = chunks[chunks.len() / 3];
    for value in [1 << 40, u64::MAX, MAX_RECORD_BYTES + 1] {
        bytes[third.at..third.at + 8].copy_from_slice(&value.to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        let (opened, peak) = with_peak(|| Recording::open(&path).unwrap());
        assert!(peak < 8 << 20, "{peak} bytes allocated");
        assert!(
            opened.frames > 0 && opened.frames < good.frames,
            "{}",
            opened.frames
        );
    }
}

/// A recording of one frame of `points` points at the origin, without speeds: 12 bytes of zeros
/// a point, which zstd compresses to a few hundred bytes.
fn write_bomb(path: &Path, points: usize) {
    let (scene, params) = Preset::Report2018.build(None).unwrap();
    let recorder = Recorder::create(
        path,
        "bomb",
        RecordingStart {
            session: "bomb".into(),
            scene,
            params,
            started: SystemTime::now(),
        },
        RecordOptions {
            speed: false,
            ..RecordOptions::default()
        },
    )
    .unwrap();
    recorder
        .record(FrameIn {
            step: 0,
            time: 0.0,
            positions: vec![Vec3A::ZERO; points],
            velocities: None,
            conformations: None,
            stats: StepStats::default(),
        })
        .unwrap();
    recorder.finish();
}

#[test]
fn a_decompression_bomb_is_refused_before_it_is_decompressed() {
    let dir = TempDir::new("bomb");
    let path = dir.path("bomb.mcap");
    // 1.5 million points: an 18 MB message, more than the 16 MiB any chunk may hold whatever
    // its compressed size, in a chunk of a few hundred bytes.
    write_bomb(&path, 1_500_000);
    let bytes = std::fs::read(&path).unwrap();
    assert!(bytes.len() < 64 << 10, "the bomb is {} bytes", bytes.len());
    let error = assert_rejected_everywhere("bomb.mcap", &bytes, 4 << 20);
    assert!(matches!(error, RecordError::Corrupt { .. }), "{error}");
    assert!(error.to_string().contains("uncompressed"), "{error}");

    // Unfinished (no summary): read linearly, the chunk is refused for what it claims.
    let cut = &bytes[..summary_start(&bytes)];
    let unfinished = dir.path("unfinished.mcap");
    std::fs::write(&unfinished, cut).unwrap();
    let (opened, peak) = with_peak(|| Recording::open(&unfinished));
    assert!(peak < 4 << 20, "{peak} bytes allocated");
    assert_eq!(opened.unwrap().frames, 0);
    let (report, peak) =
        with_peak(|| recover::recover(&unfinished, &dir.path("fixed.mcap")).unwrap());
    assert!(peak < 8 << 20, "{peak} bytes allocated");
    assert_eq!((report.frames, report.truncated), (0, true));

    // The chunk's size edited down to 1 MiB, in its header and its index: the frame still
    // expands to 18 MB, but nothing decompresses past the 1 MiB claimed.
    let mut small = bytes.clone();
    for f in fields(&bytes) {
        let size = matches!(
            f.what,
            "a chunk's uncompressed size" | "a chunk index's uncompressed size"
        );
        if size && u64_at(&bytes, f.at).unwrap() > 16 << 20 {
            small[f.at..f.at + 8].copy_from_slice(&(1u64 << 20).to_le_bytes());
        }
    }
    assert_ne!(small, bytes);
    assert_rejected_everywhere("small.mcap", &small, 4 << 20);
    std::fs::write(&unfinished, &small[..summary_start(&small)]).unwrap();
    let (opened, peak) = with_peak(|| Recording::open(&unfinished));
    assert!(peak < 4 << 20, "{peak} bytes allocated");
    assert_eq!(opened.unwrap().frames, 0);
}
