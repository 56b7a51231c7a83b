//! Reading a recording back: open it, seek by time or by step, iterate its messages.
//!
//! A finished file is read through its summary: [`Recording::open`] reads the footer, the
//! summary and the metadata record with a few seeks, and [`Recording::messages_from`] starts
//! at the chunk that holds the asked time (mcap's indexed reader). An unfinished file (a
//! crash, a kill, a recording in progress) has no summary: it is scanned once, linearly, up to
//! its last complete chunk, and every later read is linear from the start. Seeking to a step
//! on a finished file is a binary search over its chunks (a chunk's first frame carries its
//! step in the message `sequence`), then a short linear read inside the chunk found.

use std::collections::HashMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use mcap::records::{op, Record};
use mcap::sans_io::indexed_reader::{
    IndexedReadEvent, IndexedReader, IndexedReaderOptions, ReadOrder,
};
use mcap::Summary;
use serde_json::Value;

use super::bounded::{
    check_metadata_index, corrupt, guarded, parse_checked, read_summary, LinearRecords, MAGIC,
    MAX_RECORD_BYTES,
};
use super::conformation::{self, ConformationCloud};
use super::error::RecordError;
use super::pointcloud::{self, Cloud};
use super::{CONFORMATION_TOPIC, METADATA_NAME, PARAMS_TOPIC, PARTICLES_TOPIC, STATS_TOPIC};
use pbf_sim::{Scene, SimParams};

/// Which of the recording's topics a message is on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Topic {
    /// `/particles`.
    Particles,
    /// `/stats`.
    Stats,
    /// `/params`.
    Params,
    /// `/conformation`.
    Conformation,
    /// Anything else (ignored).
    Other,
}

impl Topic {
    fn of(name: &str) -> Topic {
        match name {
            PARTICLES_TOPIC => Topic::Particles,
            STATS_TOPIC => Topic::Stats,
            PARAMS_TOPIC => Topic::Params,
            CONFORMATION_TOPIC => Topic::Conformation,
            _ => Topic::Other,
        }
    }
}

/// One message as stored.
#[derive(Clone, Debug)]
pub struct RawMessage {
    /// Its topic.
    pub topic: Topic,
    /// Simulated time, ns.
    pub log_time: u64,
    /// The step (mod 2³²) for `/particles`, `/stats` and `/conformation`; 0 for `/params`.
    pub sequence: u32,
    /// The payload.
    pub data: Vec<u8>,
}

/// A decoded message.
#[derive(Clone, Debug)]
pub enum Entry {
    /// A frame of particles.
    Frame {
        /// The step (mod 2³²).
        step: u64,
        /// Simulated time, ns.
        time_ns: u64,
        /// The points.
        cloud: Cloud,
    },
    /// A step's statistics, as recorded (JSON).
    Stats(Value),
    /// The parameters from this time on.
    Params(Box<SimParams>),
    /// A frame's conformation tensors (it precedes the frame).
    Conformation {
        /// The step (mod 2³²).
        step: u64,
        /// The tensors, with the frame's positions.
        cloud: ConformationCloud,
    },
    /// A message of another topic.
    Other,
}

impl RawMessage {
    /// Decodes the payload.
    pub fn decode(&self) -> Result<Entry, RecordError> {
        Ok(match self.topic {
            Topic::Particles => Entry::Frame {
                step: u64::from(self.sequence),
                time_ns: self.log_time,
                cloud: pointcloud::decode(&self.data)?,
            },
            Topic::Stats => Entry::Stats(serde_json::from_slice(&self.data).map_err(|e| {
                RecordError::Malformed {
                    topic: "/stats",
                    why: e.to_string(),
                }
            })?),
            Topic::Params => Entry::Params(Box::new(serde_json::from_slice(&self.data).map_err(
                |e| RecordError::Malformed {
                    topic: "/params",
                    why: e.to_string(),
                },
            )?)),
            Topic::Conformation => Entry::Conformation {
                step: u64::from(self.sequence),
                cloud: conformation::decode(&self.data)?,
            },
            Topic::Other => Entry::Other,
        })
    }
}

/// What the metadata record says.
#[derive(Clone, Debug)]
pub struct Meta {
    /// The scene recorded.
    pub scene: Scene,
    /// The parameters at the start.
    pub params: SimParams,
    /// The session's id.
    pub session: String,
    /// The version of the server that wrote it.
    pub server_version: String,
    /// Wall-clock start, RFC 3339 UTC.
    pub started: String,
    /// Recorded every this many steps.
    pub every: u32,
    /// Whether clouds carry speeds.
    pub speed: bool,
}

impl Meta {
    fn parse(
        path: &Path,
        map: &std::collections::BTreeMap<String, String>,
    ) -> Result<Meta, RecordError> {
        let bad = |why: String| RecordError::NotARecording {
            path: path.display().to_string(),
            why,
        };
        let get = |key: &str| {
            map.get(key)
                .cloned()
                .ok_or_else(|| bad(format!("its metadata has no {key:?}")))
        };
        let scene: Scene = serde_json::from_str(&get("scene")?)
            .map_err(|e| bad(format!("its metadata's scene: {e}")))?;
        let params: SimParams = serde_json::from_str(&get("params")?)
            .map_err(|e| bad(format!("its metadata's params: {e}")))?;
        Ok(Meta {
            scene,
            params,
            session: get("session").unwrap_or_default(),
            server_version: get("server_version").unwrap_or_default(),
            started: get("started").unwrap_or_default(),
            every: get("every").ok().and_then(|e| e.parse().ok()).unwrap_or(1),
            speed: get("speed").ok().is_some_and(|s| s == "true"),
        })
    }
}

/// An open recording.
pub struct Recording {
    path: PathBuf,
    summary: Option<Summary>,
    /// Its metadata.
    pub meta: Meta,
    /// Frames (`/particles` messages) in it, up to its last complete chunk.
    pub frames: u64,
    /// Log time of the first frame, ns.
    pub first_time_ns: u64,
    /// Log time of the last frame, ns.
    pub last_time_ns: u64,
    /// Step of the first frame.
    pub first_step: u64,
    /// Step of the last frame.
    pub last_step: u64,
    /// The file's size, bytes.
    pub size: u64,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> RecordError + '_ {
    move |e| RecordError::io(path, e)
}

/// An error of the MCAP library while reading `path`: damage, but for an I/O error.
fn read_error(path: &Path, e: mcap::McapError) -> RecordError {
    match e {
        mcap::McapError::Io(e) => RecordError::io(path, e),
        e => corrupt(path, e.to_string()),
    }
}

/// Options of every indexed read: file order, which for a recording is log-time order (the
/// writer and recovery write in time order) and keeps one chunk in memory at a time whatever
/// a damaged chunk index says about times (log-time order loads every chunk whose time range
/// overlaps the next message's, at once); and a limit on any record and chunk.
fn indexed_options() -> IndexedReaderOptions {
    IndexedReaderOptions::new()
        .with_order(ReadOrder::File)
        .with_record_length_limit(usize::try_from(MAX_RECORD_BYTES).unwrap_or(usize::MAX))
}

impl Recording {
    /// Opens a recording: through its summary when finished, by one linear scan when not.
    ///
    /// Any content gives `Ok` or an error, with memory bounded by the file's size and the
    /// limits of [`super::bounded`]: a file with a valid footer whose summary is damaged is
    /// [`RecordError::Corrupt`]; one without a footer is read up to its first incomplete or
    /// damaged record.
    pub fn open(path: &Path) -> Result<Recording, RecordError> {
        let mut file = File::open(path).map_err(io(path))?;
        let size = file.metadata().map_err(io(path))?.len();
        let mut magic = [0u8; 8];
        let not_mcap = || RecordError::NotARecording {
            path: path.display().to_string(),
            why: "it does not start with the MCAP magic".into(),
        };
        file.read_exact(&mut magic).map_err(|_| not_mcap())?;
        if &magic != MAGIC {
            return Err(not_mcap());
        }
        match read_summary(path, &mut file, size)? {
            Some(summary) => Self::open_indexed(path, file, summary, size),
            None => Self::open_linear(path, size),
        }
    }

    fn open_indexed(
        path: &Path,
        mut file: File,
        summary: Summary,
        size: u64,
    ) -> Result<Recording, RecordError> {
        let not = |why: &str| RecordError::NotARecording {
            path: path.display().to_string(),
            why: why.into(),
        };
        let index = summary
            .metadata_indexes
            .iter()
            .find(|m| m.name == METADATA_NAME)
            .ok_or_else(|| not("it has no pbf-server metadata"))?;
        // `read_summary` checked the index lies inside the data section and is at most
        // MAX_RECORD_BYTES; checked again here, where the allocation is.
        check_metadata_index(index, size).map_err(|why| corrupt(path, why))?;
        file.seek(SeekFrom::Start(index.offset)).map_err(io(path))?;
        let mut record = vec![0u8; index.length as usize];
        file.read_exact(&mut record).map_err(io(path))?;
        let (head, rest) = record
            .split_first_chunk::<9>()
            .ok_or_else(|| not("its metadata record is truncated"))?;
        let body_len = u64::from_le_bytes(head[1..9].try_into().unwrap_or([0xff; 8]));
        let body = usize::try_from(body_len)
            .ok()
            .and_then(|n| rest.get(..n))
            .ok_or_else(|| corrupt(path, "its metadata record is longer than its index says"))?;
        if head[0] != op::METADATA {
            return Err(corrupt(path, "its metadata index points elsewhere"));
        }
        let meta = match parse_checked(op::METADATA, body) {
            Ok(Record::Metadata(m)) => Meta::parse(path, &m.metadata)?,
            Ok(_) => return Err(corrupt(path, "its metadata index points elsewhere")),
            Err(why) => return Err(corrupt(path, format!("its metadata record: {why}"))),
        };
        let particles = summary
            .channels
            .values()
            .find(|c| c.topic == PARTICLES_TOPIC)
            .ok_or_else(|| not("it has no /particles channel"))?
            .id;
        let frames = summary
            .stats
            .as_ref()
            .and_then(|s| s.channel_message_counts.get(&particles).copied())
            .unwrap_or(0);
        let mut recording = Recording {
            path: path.to_path_buf(),
            summary: Some(summary),
            meta,
            frames,
            first_time_ns: 0,
            last_time_ns: 0,
            first_step: 0,
            last_step: 0,
            size,
        };
        if let Some((step, time)) = recording.first_frame_from(0)? {
            recording.first_step = step;
            recording.first_time_ns = time;
        }
        // The last frame: from the start of the last chunk that holds one.
        let last_chunk_start = recording
            .chunks()
            .iter()
            .filter(|c| c.message_index_offsets.contains_key(&particles))
            .map(|c| c.message_start_time)
            .max()
            .unwrap_or(0);
        for message in recording.messages_from(last_chunk_start)? {
            let message = message?;
            if message.topic == Topic::Particles {
                recording.last_step = u64::from(message.sequence);
                recording.last_time_ns = message.log_time;
            }
        }
        Ok(recording)
    }

    fn open_linear(path: &Path, size: u64) -> Result<Recording, RecordError> {
        let mut messages = Messages::linear(path, 0)?;
        let (mut frames, mut first, mut last) = (0u64, None, (0u64, 0u64));
        for message in messages.by_ref() {
            let message = message?;
            if message.topic == Topic::Particles {
                frames += 1;
                let at = (u64::from(message.sequence), message.log_time);
                first.get_or_insert(at);
                last = at;
            }
        }
        let meta = match (messages.metadata.take(), messages.damage.take()) {
            (Some(map), _) => Meta::parse(path, &map)?,
            // Damage before any metadata: say what it is rather than that metadata is missing.
            (None, Some(why)) => return Err(corrupt(path, why)),
            (None, None) => {
                return Err(RecordError::NotARecording {
                    path: path.display().to_string(),
                    why: "it has no pbf-server metadata".into(),
                })
            }
        };
        let first = first.unwrap_or((0, 0));
        Ok(Recording {
            path: path.to_path_buf(),
            summary: None,
            meta,
            frames,
            first_time_ns: first.1,
            last_time_ns: last.1,
            first_step: first.0,
            last_step: last.0,
            size,
        })
    }

    /// Whether the file is finished (summary and index present).
    pub fn finished(&self) -> bool {
        self.summary.is_some()
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Simulated seconds from the first frame to the last.
    pub fn duration_s(&self) -> f64 {
        self.last_time_ns.saturating_sub(self.first_time_ns) as f64 * 1e-9
    }

    fn chunks(&self) -> Vec<mcap::records::ChunkIndex> {
        let mut chunks = self
            .summary
            .as_ref()
            .map(|s| s.chunk_indexes.clone())
            .unwrap_or_default();
        chunks.sort_by_key(|c| (c.message_start_time, c.chunk_start_offset));
        chunks
    }

    /// Every message with a log time at or after `time_ns`, in file order, which is log-time
    /// order: the recorder and recovery write in time order.
    pub fn messages_from(&self, time_ns: u64) -> Result<Messages, RecordError> {
        match &self.summary {
            Some(summary) => Messages::indexed(&self.path, summary, self.size, time_ns),
            None => Messages::linear(&self.path, time_ns),
        }
    }

    fn first_frame_from(&self, time_ns: u64) -> Result<Option<(u64, u64)>, RecordError> {
        for message in self.messages_from(time_ns)? {
            let message = message?;
            if message.topic == Topic::Particles {
                return Ok(Some((u64::from(message.sequence), message.log_time)));
            }
        }
        Ok(None)
    }

    /// The parameters in force at `time_ns`: the last `/params` message logged at or before
    /// it (none when there is none). A finished file reads only the chunks that hold a
    /// `/params` message (its chunk index says which); an unfinished one reads up to `time_ns`.
    pub fn params_at(&self, time_ns: u64) -> Result<Option<SimParams>, RecordError> {
        let mut found = None;
        let mut take = |message: RawMessage| -> Result<(), RecordError> {
            if let Entry::Params(params) = message.decode()? {
                found = Some(*params);
            }
            Ok(())
        };
        match &self.summary {
            Some(summary) => {
                let options = indexed_options()
                    .include_topics([PARAMS_TOPIC])
                    .ending_at(time_ns);
                let reader = new_indexed_reader(&self.path, summary, options)?;
                let mut messages = Messages::with_reader(&self.path, summary, reader, self.size)?;
                for message in messages.by_ref() {
                    take(message?)?;
                }
            }
            None => {
                for message in Messages::linear(&self.path, 0)? {
                    let message = message?;
                    if message.log_time > time_ns {
                        break;
                    }
                    if message.topic == Topic::Params {
                        take(message)?;
                    }
                }
            }
        }
        Ok(found)
    }

    /// The log time (ns) of the first frame whose step is at least `step`; none past the end.
    pub fn time_of_step(&self, step: u64) -> Result<Option<u64>, RecordError> {
        let mut from = 0;
        if self.summary.is_some() {
            // Binary search: the last chunk whose first frame is at or before `step`.
            let starts: Vec<u64> = self.chunks().iter().map(|c| c.message_start_time).collect();
            let (mut lo, mut hi) = (0usize, starts.len());
            while lo < hi {
                let mid = (lo + hi) / 2;
                match self.first_frame_from(starts[mid])? {
                    Some((s, _)) if s <= step => lo = mid + 1,
                    _ => hi = mid,
                }
            }
            from = if lo == 0 { 0 } else { starts[lo - 1] };
        }
        for message in self.messages_from(from)? {
            let message = message?;
            if message.topic == Topic::Particles && u64::from(message.sequence) >= step {
                return Ok(Some(message.log_time));
            }
        }
        Ok(None)
    }
}

/// mcap's indexed reader over a summary [`read_summary`] checked.
fn new_indexed_reader(
    path: &Path,
    summary: &Summary,
    options: IndexedReaderOptions,
) -> Result<IndexedReader, RecordError> {
    match guarded(|| IndexedReader::new_with_options(summary, options)) {
        Ok(Ok(reader)) => Ok(reader),
        Ok(Err(e)) => Err(read_error(path, e)),
        Err(panic) => Err(corrupt(path, panic)),
    }
}

enum Source {
    Linear {
        records: Box<LinearRecords>,
        channels: HashMap<u16, Topic>,
    },
    Indexed {
        file: File,
        /// The file's size: no chunk is read past it.
        size: u64,
        reader: Box<IndexedReader>,
        channels: HashMap<u16, Topic>,
        chunk: Vec<u8>,
    },
}

/// The messages of a recording from a time on (see [`Recording::messages_from`]). A linear
/// read ends quietly at the first incomplete record, which is where an unfinished file ends,
/// or at the first damaged one; an indexed read ends with [`RecordError::Corrupt`] at a damaged
/// chunk.
pub struct Messages {
    source: Source,
    from: u64,
    done: bool,
    /// The metadata record, once a linear read has passed it.
    pub metadata: Option<std::collections::BTreeMap<String, String>>,
    /// Whether a linear read ended at an incomplete or damaged record rather than at the
    /// file's end.
    pub truncated: bool,
    /// Why a linear read ended early, when it did.
    damage: Option<String>,
    path: PathBuf,
}

impl Messages {
    fn linear(path: &Path, from: u64) -> Result<Messages, RecordError> {
        Ok(Messages {
            source: Source::Linear {
                records: Box::new(LinearRecords::open(path)?),
                channels: HashMap::new(),
            },
            from,
            done: false,
            metadata: None,
            truncated: false,
            damage: None,
            path: path.to_path_buf(),
        })
    }

    fn indexed(
        path: &Path,
        summary: &Summary,
        size: u64,
        from: u64,
    ) -> Result<Messages, RecordError> {
        let reader = new_indexed_reader(path, summary, indexed_options().starting_at(from))?;
        Self::with_reader(path, summary, reader, size)
    }

    fn with_reader(
        path: &Path,
        summary: &Summary,
        reader: IndexedReader,
        size: u64,
    ) -> Result<Messages, RecordError> {
        let file = File::open(path).map_err(io(path))?;
        let channels = summary
            .channels
            .iter()
            .map(|(id, c)| (*id, Topic::of(&c.topic)))
            .collect();
        Ok(Messages {
            source: Source::Indexed {
                file,
                size,
                reader: Box::new(reader),
                channels,
                chunk: Vec::new(),
            },
            // The reader's options filter by time.
            from: 0,
            done: false,
            metadata: None,
            truncated: false,
            damage: None,
            path: path.to_path_buf(),
        })
    }

    fn next_linear(&mut self) -> Result<Option<RawMessage>, RecordError> {
        let Source::Linear { records, channels } = &mut self.source else {
            return Ok(None);
        };
        loop {
            match records.next_record()? {
                None => {
                    self.truncated = records.truncated;
                    self.damage = records.damage.take();
                    return Ok(None);
                }
                Some(Record::Channel(c)) => {
                    channels.insert(c.id, Topic::of(&c.topic));
                }
                Some(Record::Metadata(m)) if m.name == METADATA_NAME => {
                    self.metadata = Some(m.metadata);
                }
                Some(Record::Message { header, data }) => match channels.get(&header.channel_id) {
                    Some(&topic) if header.log_time >= self.from => {
                        return Ok(Some(RawMessage {
                            topic,
                            log_time: header.log_time,
                            sequence: header.sequence,
                            data: data.into_owned(),
                        }))
                    }
                    _ => {}
                },
                Some(_) => {}
            }
        }
    }

    fn next_indexed(&mut self) -> Result<Option<RawMessage>, RecordError> {
        let Source::Indexed {
            file,
            size,
            reader,
            channels,
            chunk,
        } = &mut self.source
        else {
            return Ok(None);
        };
        let path = &self.path;
        loop {
            // The message is copied out under the guard: the reader's buffer is not used after
            // a panic.
            let event = guarded(|| {
                reader.next_event().map(|event| {
                    event.map(|event| match event {
                        IndexedReadEvent::Message { header, data } => Ok((header, data.to_vec())),
                        IndexedReadEvent::ReadChunkRequest { offset, length } => {
                            Err((offset, length))
                        }
                    })
                })
            })
            .map_err(|panic| corrupt(path, panic))?;
            let (offset, length) = match event {
                None => return Ok(None),
                Some(Err(e)) => return Err(read_error(path, e)),
                Some(Ok(Ok((header, data)))) => {
                    let topic = channels
                        .get(&header.channel_id)
                        .copied()
                        .unwrap_or(Topic::Other);
                    return Ok(Some(RawMessage {
                        topic,
                        log_time: header.log_time,
                        sequence: header.sequence,
                        data,
                    }));
                }
                Some(Ok(Err(request))) => request,
            };
            // `read_summary` checked every chunk lies inside the file; checked again where
            // the allocation is.
            if offset
                .checked_add(length as u64)
                .is_none_or(|end| end > *size)
            {
                return Err(corrupt(
                    path,
                    format!("a chunk of {length} bytes at {offset} lies past its end"),
                ));
            }
            file.seek(SeekFrom::Start(offset))
                .map_err(|e| RecordError::io(path, e))?;
            chunk.resize(length, 0);
            file.read_exact(chunk)
                .map_err(|e| RecordError::io(path, e))?;
            match guarded(|| reader.insert_chunk_record_data(offset, chunk)) {
                Ok(Ok(())) => {}
                Ok(Err(e)) => return Err(read_error(path, e)),
                Err(panic) => return Err(corrupt(path, panic)),
            }
        }
    }
}

impl Iterator for Messages {
    type Item = Result<RawMessage, RecordError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let next = match self.source {
            Source::Linear { .. } => self.next_linear(),
            Source::Indexed { .. } => self.next_indexed(),
        };
        match next {
            Ok(Some(m)) => Some(Ok(m)),
            Ok(None) => {
                self.done = true;
                None
            }
            Err(e) => {
                self.done = true;
                Some(Err(e))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recover::recover;
    use crate::{FrameIn, RecordOptions, Recorder, RecordingStart};
    use glam::Vec3A;
    use pbf_sim::{Preset, StepStats};
    use std::time::SystemTime;

    fn temp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("pbf-reader-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// Frames of 4000 points, every 3 steps from step 0, uncompressed: many 1 MiB chunks.
    fn write(path: &Path, frames: u64) {
        let (scene, params) = Preset::Report2018.build(None).unwrap();
        let recorder = Recorder::create(
            path,
            "t",
            RecordingStart {
                session: "t".into(),
                scene,
                params,
                started: SystemTime::now(),
            },
            RecordOptions {
                compression: false,
                every: 3,
                ..RecordOptions::default()
            },
        )
        .unwrap();
        for i in 0..frames {
            let step = i * 3;
            if step == 300 {
                let mut changed = Preset::Report2018.build(None).unwrap().1;
                changed.iterations = 3;
                recorder.params(step as f64 * 0.01, &changed).unwrap();
            }
            recorder
                .record(FrameIn {
                    step,
                    time: step as f64 * 0.01,
                    positions: vec![Vec3A::splat(step as f32); 4000],
                    velocities: None,
                    conformations: None,
                    stats: StepStats::default(),
                })
                .unwrap();
        }
        recorder.finish();
    }

    #[test]
    fn seeking_by_step_and_time_through_the_index_and_linearly_agree() {
        let dir = temp("seek");
        let path = dir.join("r.mcap");
        write(&path, 200);
        let finished = Recording::open(&path).unwrap();
        assert!(finished.finished());
        assert!(finished.summary.as_ref().unwrap().chunk_indexes.len() > 8);
        assert_eq!(
            (finished.frames, finished.first_step, finished.last_step),
            (200, 0, 597)
        );
        let cut = dir.join("cut.mcap");
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
        let unfinished = Recording::open(&cut).unwrap();
        assert!(!unfinished.finished());
        assert!(unfinished.frames > 100 && unfinished.frames < 200);
        for step in [0u64, 1, 2, 3, 4, 150, 299, 300, 301, 597] {
            let landed = step.div_ceil(3) * 3;
            let expected = crate::writer::time_ns(landed as f64 * 0.01);
            assert_eq!(
                finished.time_of_step(step).unwrap(),
                Some(expected),
                "step {step}"
            );
            if landed <= unfinished.last_step {
                assert_eq!(
                    unfinished.time_of_step(step).unwrap(),
                    Some(expected),
                    "step {step}"
                );
            }
        }
        assert_eq!(finished.time_of_step(598).unwrap(), None);
        // The parameters in force: the change logged at step 300 (3.0 s) on.
        for recording in [&finished, &unfinished] {
            let before = crate::writer::time_ns(2.99);
            assert_eq!(recording.params_at(before).unwrap(), None);
            let at = crate::writer::time_ns(3.0);
            assert_eq!(recording.params_at(at).unwrap().unwrap().iterations, 3);
            let later = crate::writer::time_ns(3.9);
            assert_eq!(recording.params_at(later).unwrap().unwrap().iterations, 3);
        }
        // From a time on: the first frame at or after it, both ways.
        let from = crate::writer::time_ns(1.005);
        for recording in [&finished, &unfinished] {
            let first = recording
                .messages_from(from)
                .unwrap()
                .map(|m| m.unwrap())
                .find(|m| m.topic == Topic::Particles)
                .unwrap();
            assert_eq!(first.sequence, 102);
        }
        // Recovery keeps every frame the unfinished file had, and finishes it.
        let fixed = dir.join("fixed.mcap");
        let report = recover(&cut, &fixed).unwrap();
        assert!(report.truncated);
        assert_eq!(report.frames, unfinished.frames);
        let recovered = Recording::open(&fixed).unwrap();
        assert!(recovered.finished());
        assert_eq!(recovered.frames, unfinished.frames);
        assert_eq!(recovered.last_step, unfinished.last_step);
        assert!(matches!(recover(&cut, &fixed), Err(RecordError::Exists(_))));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn files_that_are_not_recordings_are_named_errors() {
        let dir = temp("junk");
        let junk = dir.join("junk.mcap");
        std::fs::write(&junk, b"not mcap at all").unwrap();
        assert!(matches!(
            Recording::open(&junk),
            Err(RecordError::NotARecording { .. })
        ));
        std::fs::write(&junk, b"\x89MCAP0\r\n").unwrap();
        assert!(matches!(
            Recording::open(&junk),
            Err(RecordError::NotARecording { .. })
        ));
        assert!(matches!(
            Recording::open(&dir.join("missing.mcap")),
            Err(RecordError::Io { .. })
        ));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
