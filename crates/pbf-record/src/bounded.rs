//! Reading untrusted files with bounded memory and time: every length an MCAP file states is
//! checked against the file's size and the limits below before anything is allocated for it.
//!
//! A file in the data directory can hold any bytes (a crash, a bad disk, a file someone copied there), and
//! the server reads every one of them at start (recovery) and for every listing, so reading must
//! end in `Ok` or a [`RecordError`] for any content: never a panic, an abort, an allocation the
//! file's size does not justify, or a loop that does not end. mcap 0.26 does much of this when
//! asked (`record_length_limit`), but not all of it:
//! - Its record parser (`mcap::parse_record`, through binrw) reserves a string's stated length
//!   (up to 4 GiB) before reading it, so every record body is walked here first
//!   (`parse_checked`) and a string that does not fit in its record is refused.
//! - Its summary reader parses every summary record that way, so the summary is read here
//!   (`read_summary`), and the summary's chunk and metadata indexes are checked against the
//!   file before the indexed reader or [`super::reader`] follow them.
//! - Its linear reader has one limit for every record, in a chunk or not; here chunks are handed
//!   out whole (`emit_chunks`) and each is read by a reader of its own, whose limit is that
//!   chunk's own bound ([`chunk_uncompressed_limit`]), and all the chunks of a file together
//!   may decompress to [`file_uncompressed_limit`] at most (`LinearRecords`).
//! - A few of its paths assert or index on malformed input (an attachment record shorter than
//!   its CRC, an uncompressed chunk whose records overrun it, in a debug build an arithmetic
//!   overflow); every call into it is made under `guarded`, which turns a panic into an error.
//!
//! Memory the zstd decoder allocates itself (its window, in C, outside Rust's allocator) is
//! bounded by zstd: frames that need a window above 2²⁷ bytes (its default `windowLogMax`) are
//! refused, a failed `malloc` is an error there, and what it touches is what it decodes, which
//! is bounded by the chunk's checked uncompressed size.

use std::borrow::Cow;
use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::records::{op, ChunkIndex, MetadataIndex, Record};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::Summary;

use super::error::RecordError;

/// The most bytes one record may hold (a message, a chunk's compressed or uncompressed data,
/// the metadata record), whatever the file's size: 256 MiB. A frame is 16 bytes a particle plus
/// ~200, so this is 16 million particles, 32 times the default session limit; a chunk holds
/// 1 MiB of messages plus at most one message.
pub const MAX_RECORD_BYTES: u64 = 256 << 20;

/// What any compressed chunk may decompress to whatever its compressed size: 16 MiB. The
/// writer closes chunks at 1 MiB (uncompressed), and identical frames (a fluid at rest) can
/// compress far beyond [`MAX_COMPRESSION_RATIO`], so a chunk of up to a 15 MiB frame plus 1 MiB
/// is never refused for its ratio.
pub const MIN_CHUNK_ALLOWANCE: u64 = 16 << 20;

/// Above [`MIN_CHUNK_ALLOWANCE`], the most a compressed chunk may claim to decompress to, as a
/// multiple of its compressed size, and the most all of a file's chunks may claim together, as
/// a multiple of the file's size: 1024. Particle positions compress 2-4 times and JSON 5-20
/// times, and every frame's `/stats` (its step, its time, its timings) keeps a whole recording
/// far below this even when its frames are identical; a chunk or a file claiming more is
/// damaged or hostile. Refusing it keeps a few corrupt bytes from reserving hundreds of
/// megabytes, and a small file of zstd frames that each expand 30,000 times (the most zstd's
/// run-length blocks allow) from keeping a listing or the start-up recovery busy for minutes.
pub const MAX_COMPRESSION_RATIO: u64 = 1024;

/// The most bytes the summary section may span: 64 MiB. A chunk index is about 100 bytes, so
/// this is over 600,000 chunks (600 GiB of 1 MiB chunks); a larger summary means a damaged
/// footer, which must not make a listing read gigabytes into memory.
pub const MAX_SUMMARY_BYTES: u64 = 64 << 20;

/// The MCAP magic, at both ends of a file.
pub(crate) const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Opcode and length, in front of every record.
const RECORD_HEAD: usize = 1 + 8;

/// The footer record (opcode, length, 20 bytes of body) and the end magic.
const FOOTER_AND_MAGIC: u64 = 1 + 8 + 20 + 8;

/// The most a chunk compressed to `compressed_size` bytes may decompress to:
/// `min(MAX_RECORD_BYTES, max(MIN_CHUNK_ALLOWANCE, compressed_size × MAX_COMPRESSION_RATIO))`.
pub fn chunk_uncompressed_limit(compressed_size: u64) -> u64 {
    compressed_size
        .saturating_mul(MAX_COMPRESSION_RATIO)
        .clamp(MIN_CHUNK_ALLOWANCE, MAX_RECORD_BYTES)
}

/// The most all the chunks of a file of `file_size` bytes may decompress to together, which
/// bounds the work of reading it whole: `max(MIN_CHUNK_ALLOWANCE, file_size ×
/// MAX_COMPRESSION_RATIO)`.
pub fn file_uncompressed_limit(file_size: u64) -> u64 {
    file_size
        .saturating_mul(MAX_COMPRESSION_RATIO)
        .max(MIN_CHUNK_ALLOWANCE)
}

/// Runs `f`, turning a panic inside it (the MCAP library's asserts on malformed input) into an
/// error that says what it said. The state `f` worked on must not be used afterwards.
pub(crate) fn guarded<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    catch_unwind(AssertUnwindSafe(f)).map_err(|payload| {
        let said = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "no message".into());
        format!("the MCAP reader failed on it ({said})")
    })
}

/// A walk over a record body that checks each length-prefixed field fits in what is left,
/// mirroring how mcap's parser reads the body.
struct Layout<'a> {
    rest: &'a [u8],
}

impl Layout<'_> {
    fn skip(&mut self, n: usize) -> Result<(), String> {
        match self.rest.get(n..) {
            Some(rest) => {
                self.rest = rest;
                Ok(())
            }
            None => Err("a record ends inside a field".into()),
        }
    }

    fn u32(&mut self) -> Result<u32, String> {
        let value = self
            .rest
            .first_chunk::<4>()
            .map(|b| u32::from_le_bytes(*b))
            .ok_or("a record ends inside a length")?;
        self.skip(4)?;
        Ok(value)
    }

    /// A string: a u32 length and as many bytes, which must be there (mcap reserves the length
    /// before it reads).
    fn string(&mut self) -> Result<(), String> {
        let len = self.u32()? as usize;
        if len > self.rest.len() {
            return Err(format!(
                "a string claims {len} bytes where its record has {} left",
                self.rest.len()
            ));
        }
        self.skip(len)
    }

    /// A string-to-string map: a u32 byte length, then key and value strings while fewer than
    /// that many bytes were read (mcap's loop, which may read past the stated length).
    fn string_map(&mut self) -> Result<(), String> {
        let byte_len = self.u32()? as usize;
        let start = self.rest.len();
        while start - self.rest.len() < byte_len {
            self.string()?;
            self.string()?;
        }
        Ok(())
    }

    /// A map of u16 to u64 (10-byte entries), read as mcap does.
    fn int_map(&mut self) -> Result<(), String> {
        let byte_len = self.u32()? as usize;
        let start = self.rest.len();
        while start - self.rest.len() < byte_len {
            self.skip(10)?;
        }
        Ok(())
    }
}

/// Checks that every length-prefixed field of a record body fits in it, for the records this
/// module parses.
fn check_layout(opcode: u8, body: &[u8]) -> Result<(), String> {
    let mut l = Layout { rest: body };
    match opcode {
        op::SCHEMA => {
            l.skip(2)?;
            l.string()?;
            l.string()?;
        }
        op::CHANNEL => {
            l.skip(4)?;
            l.string()?;
            l.string()?;
            l.string_map()?;
        }
        op::METADATA => {
            l.string()?;
            l.string_map()?;
        }
        op::CHUNK => {
            l.skip(8 + 8 + 8 + 4)?;
            l.string()?;
        }
        op::CHUNK_INDEX => {
            l.skip(8 * 4)?;
            l.int_map()?;
            l.skip(8)?;
            l.string()?;
        }
        op::METADATA_INDEX => {
            l.skip(8 + 8)?;
            l.string()?;
        }
        op::STATISTICS => {
            l.skip(8 + 2 + 4 * 4 + 8 + 8)?;
            l.int_map()?;
        }
        // Fixed layouts: the parser reads them from the body and fails when it is short.
        op::MESSAGE | op::FOOTER | op::DATA_END => {}
        other => return Err(format!("records of opcode {other:#04x} are not read here")),
    }
    Ok(())
}

/// Parses a record body whose layout was checked first ([`check_layout`]), under [`guarded`].
/// Only the records this module and its callers read are parsed; others are refused.
pub(crate) fn parse_checked(opcode: u8, body: &[u8]) -> Result<Record<'_>, String> {
    check_layout(opcode, body)?;
    match guarded(|| mcap::parse_record(opcode, body)) {
        Ok(Ok(record)) => Ok(record),
        Ok(Err(e)) => Err(format!("a record of opcode {opcode:#04x}: {e}")),
        Err(panic) => Err(panic),
    }
}

/// Checks that the records of an uncompressed chunk lie inside it, end to end, so the reader
/// never counts past the chunk's end.
fn check_uncompressed_records(records: &[u8]) -> Result<(), String> {
    let mut rest = records;
    while !rest.is_empty() {
        let len = rest
            .get(1..RECORD_HEAD)
            .and_then(|b| b.try_into().ok())
            .map(u64::from_le_bytes)
            .ok_or("a record in an uncompressed chunk is cut")?;
        let after = usize::try_from(len)
            .ok()
            .and_then(|len| len.checked_add(RECORD_HEAD))
            .and_then(|end| rest.get(end..))
            .ok_or_else(|| {
                format!("a record in an uncompressed chunk claims {len} bytes, past the chunk")
            })?;
        rest = after;
    }
    Ok(())
}

/// A reader for one chunk record (its body as read from the file), limited to what that chunk
/// may hold: its checked uncompressed size, or its own size. What it may decompress is taken
/// from `budget`, what the file's chunks may still decompress to ([`file_uncompressed_limit`]).
fn chunk_reader(body: &[u8], budget: &mut u64) -> Result<Box<LinearReader>, String> {
    let Record::Chunk { header, data } = parse_checked(op::CHUNK, body)? else {
        return Err("a chunk record that does not parse as one".into());
    };
    let most = if header.compression.is_empty() {
        check_uncompressed_records(&data)?;
        data.len() as u64
    } else {
        let limit = chunk_uncompressed_limit(header.compressed_size);
        if header.uncompressed_size > limit {
            return Err(format!(
                "a chunk of {} compressed bytes claims {} uncompressed, more than the {limit} \
                 it may hold",
                header.compressed_size, header.uncompressed_size
            ));
        }
        header.uncompressed_size
    };
    *budget = budget.checked_sub(most).ok_or_else(|| {
        "its chunks claim to decompress to more than the file may hold (1024 times its size, \
         16 MiB at least)"
            .to_string()
    })?;
    // The chunk's header and padding count against the limit too, and they are in `body`.
    let limit = usize::try_from(most.max(body.len() as u64)).unwrap_or(usize::MAX);
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_record_length_limit(limit),
    );
    let total = RECORD_HEAD + body.len();
    let slot = reader.insert(total);
    let Some((head, rest)) = slot.split_first_chunk_mut::<RECORD_HEAD>() else {
        return Err("the chunk reader gave no room for the chunk".into());
    };
    head[0] = op::CHUNK;
    head[1..].copy_from_slice(&(body.len() as u64).to_le_bytes());
    let Some(rest) = rest.get_mut(..body.len()) else {
        return Err("the chunk reader gave no room for the chunk".into());
    };
    rest.copy_from_slice(body);
    reader.notify_read(total);
    Ok(Box::new(reader))
}

/// One step of a linear read.
enum Next {
    /// A record of the kinds [`LinearRecords`] yields.
    Record(Record<'static>),
    /// The data section ended (a data end or footer record, or the file's end at a record's
    /// end after the end magic).
    End,
    /// The file ends inside a record: where an unfinished file ends.
    Cut,
    /// The rest cannot be read: a damaged record. Why, for people.
    Damaged(String),
}

/// What to do with one record the reader yielded.
fn take(opcode: u8, body: &[u8]) -> Option<Next> {
    match opcode {
        op::SCHEMA | op::CHANNEL | op::METADATA | op::MESSAGE => {
            Some(match parse_checked(opcode, body) {
                Ok(record) => Next::Record(record.into_owned()),
                Err(why) => Next::Damaged(why),
            })
        }
        op::DATA_END | op::FOOTER => Some(Next::End),
        // Headers, indexes, attachments: not needed, so not parsed.
        _ => None,
    }
}

/// The schema, channel, metadata and message records of a file's data section, in file order,
/// read linearly with bounded memory: up to the data end, the file's end or the first damaged
/// or incomplete record (where an unfinished file ends), whichever comes first.
pub(crate) struct LinearRecords {
    path: PathBuf,
    file: BufReader<File>,
    /// Bytes of the file not handed to the reader yet: no read asks for more.
    unread: u64,
    outer: Box<LinearReader>,
    /// The reader of the chunk being read, if any.
    chunk: Option<Box<LinearReader>>,
    /// What the chunks still to come may decompress to, at most ([`file_uncompressed_limit`]).
    budget: u64,
    done: bool,
    /// Whether the read ended at an incomplete or damaged record rather than at the data end.
    pub truncated: bool,
    /// Why it ended early, when that was damage rather than the file's end.
    pub damage: Option<String>,
}

impl LinearRecords {
    /// Opens `path`; [`RecordError::NotARecording`] when it does not start with the MCAP magic.
    pub(crate) fn open(path: &Path) -> Result<LinearRecords, RecordError> {
        let io = |e| RecordError::io(path, e);
        let mut file = File::open(path).map_err(io)?;
        let size = file.metadata().map_err(io)?.len();
        let mut magic = [0u8; 8];
        if file.read_exact(&mut magic).is_err() || &magic != MAGIC {
            return Err(RecordError::NotARecording {
                path: path.display().to_string(),
                why: "it does not start with the MCAP magic".into(),
            });
        }
        file.seek(SeekFrom::Start(0)).map_err(io)?;
        // Records outside chunks (chunks come out whole and are read by a reader of their own,
        // `chunk_reader`) may be up to MAX_RECORD_BYTES; the reads that fill them are clamped
        // to what the file holds (`step`), so a record longer than the rest of the file is read
        // to the file's end and reported as cut, the way an unfinished file ends.
        let limit = usize::try_from(MAX_RECORD_BYTES).unwrap_or(usize::MAX);
        let outer = LinearReader::new_with_options(
            LinearReaderOptions::default()
                .with_emit_chunks(true)
                .with_record_length_limit(limit),
        );
        Ok(LinearRecords {
            path: path.to_path_buf(),
            file: BufReader::with_capacity(1 << 20, file),
            unread: size,
            outer: Box::new(outer),
            chunk: None,
            budget: file_uncompressed_limit(size),
            done: false,
            truncated: false,
            damage: None,
        })
    }

    /// The next schema, channel, metadata or message record; `None` at the end (see
    /// [`Self::truncated`]). Only I/O errors are errors: damage ends the read quietly, as an
    /// unfinished file ends.
    pub(crate) fn next_record(&mut self) -> Result<Option<Record<'static>>, RecordError> {
        if self.done {
            return Ok(None);
        }
        let step = guarded(|| self.step()).unwrap_or_else(|panic| Ok(Next::Damaged(panic)));
        match step {
            Ok(Next::Record(record)) => Ok(Some(record)),
            Ok(Next::End) => {
                self.done = true;
                Ok(None)
            }
            Ok(Next::Cut) => {
                self.done = true;
                self.truncated = true;
                Ok(None)
            }
            Ok(Next::Damaged(why)) => {
                self.done = true;
                self.truncated = true;
                self.damage = Some(why);
                Ok(None)
            }
            Err(e) => {
                self.done = true;
                Err(e)
            }
        }
    }

    fn step(&mut self) -> Result<Next, RecordError> {
        loop {
            if let Some(chunk) = self.chunk.as_mut() {
                match chunk.next_event() {
                    None => self.chunk = None,
                    Some(Err(e)) => return Ok(Next::Damaged(format!("in a chunk: {e}"))),
                    // The whole chunk was handed over: asking for more is its end.
                    Some(Ok(LinearReadEvent::ReadRequest(_))) => chunk.notify_read(0),
                    // A chunk holds schemas, channels and messages, nothing else: anything else is
                    // damage, and stopping there keeps garbage (zeros are records of opcode 0
                    // and length 0, 9 bytes each) from being walked record by record.
                    Some(Ok(LinearReadEvent::Record { opcode, data })) => match opcode {
                        op::SCHEMA | op::CHANNEL | op::MESSAGE => {
                            if let Some(next) = take(opcode, data) {
                                return Ok(next);
                            }
                        }
                        other => {
                            return Ok(Next::Damaged(format!(
                                "a chunk holds a record of opcode {other:#04x}"
                            )))
                        }
                    },
                }
                continue;
            }
            match self.outer.next_event() {
                None => return Ok(Next::End),
                Some(Err(mcap::McapError::UnexpectedEof)) => return Ok(Next::Cut),
                Some(Err(e)) => return Ok(Next::Damaged(e.to_string())),
                Some(Ok(LinearReadEvent::ReadRequest(need))) => {
                    // Never more than the file still holds: `insert` allocates what it is asked.
                    let want = need.min(usize::try_from(self.unread).unwrap_or(usize::MAX));
                    let n = if want == 0 {
                        0
                    } else {
                        self.file
                            .read(self.outer.insert(want))
                            .map_err(|e| RecordError::io(&self.path, e))?
                    };
                    self.unread = self.unread.saturating_sub(n as u64);
                    // 0 tells the reader the file ended; it ends or reports an incomplete record.
                    self.outer.notify_read(n);
                }
                Some(Ok(LinearReadEvent::Record {
                    opcode: op::CHUNK,
                    data,
                })) => match chunk_reader(data, &mut self.budget) {
                    Ok(reader) => self.chunk = Some(reader),
                    Err(why) => return Ok(Next::Damaged(why)),
                },
                Some(Ok(LinearReadEvent::Record { opcode, data })) => {
                    if let Some(next) = take(opcode, data) {
                        return Ok(next);
                    }
                }
            }
        }
    }
}

/// A damaged file's error.
pub(crate) fn corrupt(path: &Path, why: impl Into<String>) -> RecordError {
    RecordError::Corrupt {
        path: path.display().to_string(),
        why: why.into(),
    }
}

/// A finished file's summary, read and checked: `None` when the file has no valid footer, or a
/// footer that says there is no summary (an unfinished file, read linearly); an error when the
/// footer is valid but the summary is damaged or points outside the file.
///
/// Checked before anything follows them: every chunk index's compressed data lies inside the
/// data section and is at most [`MAX_RECORD_BYTES`], its uncompressed size is at most
/// [`chunk_uncompressed_limit`] (equal to the compressed size for an uncompressed chunk); every
/// metadata index lies inside the data section and is at most [`MAX_RECORD_BYTES`].
pub(crate) fn read_summary(
    path: &Path,
    file: &mut File,
    size: u64,
) -> Result<Option<Summary>, RecordError> {
    let io = |e| RecordError::io(path, e);
    if size < MAGIC.len() as u64 + FOOTER_AND_MAGIC {
        return Ok(None);
    }
    let footer_start = size - FOOTER_AND_MAGIC;
    file.seek(SeekFrom::Start(footer_start)).map_err(io)?;
    let mut footer = [0u8; FOOTER_AND_MAGIC as usize];
    file.read_exact(&mut footer).map_err(io)?;
    let field = |at: usize| -> u64 {
        footer
            .get(at..at + 8)
            .and_then(|b| b.try_into().ok())
            .map_or(0, u64::from_le_bytes)
    };
    if footer[0] != op::FOOTER || field(1) != 20 || &footer[29..] != MAGIC {
        return Ok(None);
    }
    let summary_start = field(9);
    if summary_start == 0 {
        return Ok(None);
    }
    if summary_start < MAGIC.len() as u64 || summary_start > footer_start {
        return Err(corrupt(
            path,
            format!(
                "its footer puts the summary at {summary_start}, outside the file ({size} bytes)"
            ),
        ));
    }
    let summary_len = footer_start - summary_start;
    if summary_len > MAX_SUMMARY_BYTES {
        return Err(corrupt(
            path,
            format!("its summary would span {summary_len} bytes, more than {MAX_SUMMARY_BYTES}"),
        ));
    }
    let mut section = vec![0u8; summary_len as usize];
    file.seek(SeekFrom::Start(summary_start)).map_err(io)?;
    file.read_exact(&mut section).map_err(io)?;
    let summary =
        parse_summary(&section).map_err(|why| corrupt(path, format!("its summary: {why}")))?;
    check_summary(&summary, summary_start, size).map_err(|why| corrupt(path, why))?;
    Ok(Some(summary))
}

/// The summary section's records into a [`Summary`].
fn parse_summary(section: &[u8]) -> Result<Summary, String> {
    let mut summary = Summary::default();
    let mut channels = Vec::new();
    let mut rest = section;
    while !rest.is_empty() {
        let (&opcode, after) = rest.split_first().ok_or("a record is cut")?;
        let len = after
            .first_chunk::<8>()
            .map(|b| u64::from_le_bytes(*b))
            .ok_or("a record is cut")?;
        let body = usize::try_from(len)
            .ok()
            .and_then(|len| after.get(8..8usize.checked_add(len)?))
            .ok_or_else(|| format!("a record claims {len} bytes, past the summary's end"))?;
        rest = &after[8 + body.len()..];
        match opcode {
            op::SCHEMA => {
                if let Record::Schema { header, data } = parse_checked(opcode, body)? {
                    summary.schemas.insert(
                        header.id,
                        Arc::new(mcap::Schema {
                            id: header.id,
                            name: header.name,
                            encoding: header.encoding,
                            data: Cow::Owned(data.into_owned()),
                        }),
                    );
                }
            }
            op::CHANNEL => {
                if let Record::Channel(c) = parse_checked(opcode, body)? {
                    channels.push(c);
                }
            }
            op::CHUNK_INDEX => {
                if let Record::ChunkIndex(index) = parse_checked(opcode, body)? {
                    summary.chunk_indexes.push(index);
                }
            }
            op::METADATA_INDEX => {
                if let Record::MetadataIndex(index) = parse_checked(opcode, body)? {
                    summary.metadata_indexes.push(index);
                }
            }
            op::STATISTICS => {
                if let Record::Statistics(stats) = parse_checked(opcode, body)? {
                    summary.stats = Some(stats);
                }
            }
            // Summary offsets, attachment indexes and anything else: not needed.
            _ => {}
        }
    }
    summary.channels = channels
        .into_iter()
        .map(|c| {
            let channel = mcap::Channel {
                id: c.id,
                topic: c.topic,
                schema: summary.schemas.get(&c.schema_id).cloned(),
                message_encoding: c.message_encoding,
                metadata: c.metadata,
            };
            (c.id, Arc::new(channel))
        })
        .collect::<HashMap<_, _>>();
    Ok(summary)
}

/// Where a chunk index's compressed data ends in the file, when it lies inside the data section
/// (`data_end`: where the summary starts) and its sizes are within the bounds.
fn check_chunk_index(index: &ChunkIndex, data_end: u64) -> Result<(), String> {
    let start = index
        .compressed_data_offset()
        .map_err(|e| format!("a chunk index: {e}"))?;
    let end = start.checked_add(index.compressed_size);
    if index.chunk_start_offset < MAGIC.len() as u64 || end.is_none_or(|end| end > data_end) {
        return Err(format!(
            "a chunk index puts {} bytes at {start}, outside the data section ({data_end} bytes)",
            index.compressed_size
        ));
    }
    if index.compressed_size > MAX_RECORD_BYTES {
        return Err(format!(
            "a chunk index claims {} compressed bytes, more than {MAX_RECORD_BYTES}",
            index.compressed_size
        ));
    }
    let limit = if index.compression.is_empty() {
        index.compressed_size
    } else {
        chunk_uncompressed_limit(index.compressed_size)
    };
    if index.uncompressed_size > limit {
        return Err(format!(
            "a chunk index claims {} uncompressed bytes from {} compressed, more than the {limit} \
             it may hold",
            index.uncompressed_size, index.compressed_size
        ));
    }
    Ok(())
}

/// Checks a metadata index against the data section (`data_end`: where the summary starts).
pub(crate) fn check_metadata_index(index: &MetadataIndex, data_end: u64) -> Result<(), String> {
    let end = index.offset.checked_add(index.length);
    if index.offset < MAGIC.len() as u64 || end.is_none_or(|end| end > data_end) {
        return Err(format!(
            "its metadata index puts {} bytes at {}, outside the data section ({data_end} bytes)",
            index.length, index.offset
        ));
    }
    if index.length > MAX_RECORD_BYTES || index.length < RECORD_HEAD as u64 {
        return Err(format!(
            "its metadata index claims a record of {} bytes",
            index.length
        ));
    }
    Ok(())
}

fn check_summary(summary: &Summary, data_end: u64, size: u64) -> Result<(), String> {
    let mut total = 0u64;
    for index in &summary.chunk_indexes {
        check_chunk_index(index, data_end)?;
        total = total.saturating_add(index.uncompressed_size);
    }
    let limit = file_uncompressed_limit(size);
    if total > limit {
        return Err(format!(
            "its chunk indexes claim {total} bytes uncompressed, more than the {limit} a file \
             of {size} bytes may hold"
        ));
    }
    for index in &summary.metadata_indexes {
        check_metadata_index(index, data_end)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_chunk_bound_is_the_allowance_the_ratio_or_the_cap() {
        assert_eq!(chunk_uncompressed_limit(0), MIN_CHUNK_ALLOWANCE);
        assert_eq!(chunk_uncompressed_limit(100), MIN_CHUNK_ALLOWANCE);
        assert_eq!(chunk_uncompressed_limit(64 << 10), 64 << 20);
        assert_eq!(chunk_uncompressed_limit(u64::MAX), MAX_RECORD_BYTES);
        assert_eq!(file_uncompressed_limit(1000), MIN_CHUNK_ALLOWANCE);
        assert_eq!(file_uncompressed_limit(1 << 30), 1 << 40);
        assert_eq!(file_uncompressed_limit(u64::MAX), u64::MAX);
    }

    /// A string field whose length prefix claims `claimed` bytes.
    fn string(out: &mut Vec<u8>, s: &[u8], claimed: u32) {
        out.extend_from_slice(&claimed.to_le_bytes());
        out.extend_from_slice(s);
    }

    /// A channel record body with one metadata entry whose value claims `claimed` bytes.
    fn channel(claimed: u32) -> Vec<u8> {
        let mut body = vec![1, 0, 0, 0];
        string(&mut body, b"/t", 2);
        string(&mut body, b"json", 4);
        let mut map = Vec::new();
        string(&mut map, b"k", 1);
        string(&mut map, b"v", claimed);
        body.extend_from_slice(&(map.len() as u32).to_le_bytes());
        body.extend_from_slice(&map);
        body
    }

    #[test]
    fn strings_longer_than_their_record_are_refused_before_parsing() {
        // A metadata record whose name claims 4 GiB: mcap would reserve it before reading.
        let mut metadata = Vec::new();
        string(&mut metadata, b"x", u32::MAX);
        assert!(parse_checked(op::METADATA, &metadata).is_err());
        assert!(parse_checked(op::CHANNEL, &channel(u32::MAX)).is_err());
        assert!(parse_checked(op::CHANNEL, &channel(2)).is_err());
        let Ok(Record::Channel(c)) = parse_checked(op::CHANNEL, &channel(1)) else {
            panic!("a good channel record did not parse");
        };
        assert_eq!(c.metadata.get("k").map(String::as_str), Some("v"));
    }

    #[test]
    fn an_attachment_shorter_than_its_crc_is_not_parsed() {
        // mcap's own parser would slice past the record's end here.
        assert!(parse_checked(op::ATTACHMENT, &[0u8; 40]).is_err());
    }

    #[test]
    fn uncompressed_chunk_records_must_fit_the_chunk() {
        let mut records = vec![op::MESSAGE];
        records.extend_from_slice(&3u64.to_le_bytes());
        records.extend_from_slice(b"abc");
        assert!(check_uncompressed_records(&records).is_ok());
        records.pop();
        assert!(check_uncompressed_records(&records).is_err());
        records[1..9].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(check_uncompressed_records(&records).is_err());
    }
}
