//! Recovery: an unfinished recording (a crash, a kill -9, a power cut) rewritten into a
//! finished, indexed one.
//!
//! The source is read linearly up to its last complete record (everything up to the last
//! flush, [`super::RecordOptions::flush_interval`]), or up to its first damaged one; schemas,
//! channels, the metadata and every message are written again into a new file, which gets its
//! summary and index. The source is never changed; the destination is never overwritten. The
//! read is [`super::bounded`]'s: memory bounded by the file, never a panic, whatever it holds.

use std::collections::HashMap;
use std::io::{BufWriter, Write};
use std::path::Path;

use mcap::records::{MessageHeader, Record};

use super::bounded::{corrupt, guarded, LinearRecords};
use super::error::RecordError;
use super::writer::create_new;
use super::PARTICLES_TOPIC;

/// What a recovery kept.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecoverReport {
    /// Messages copied, all topics.
    pub messages: u64,
    /// `/particles` messages (frames) copied.
    pub frames: u64,
    /// Whether the source ended in an incomplete (or damaged) record: it was unfinished.
    pub truncated: bool,
}

/// Rewrites `source` into a finished, indexed `destination` (which must not exist).
pub fn recover(source: &Path, destination: &Path) -> Result<RecoverReport, RecordError> {
    guarded(|| rewrite(source, destination)).unwrap_or_else(|panic| Err(corrupt(source, panic)))
}

fn rewrite(source: &Path, destination: &Path) -> Result<RecoverReport, RecordError> {
    let mut records = LinearRecords::open(source)?;
    let output = create_new(destination)?;
    let mut writer = mcap::WriteOptions::new()
        .compression_threads(0)
        .library(format!(
            "pbf-server {} (recovered)",
            env!("CARGO_PKG_VERSION")
        ))
        .create(BufWriter::with_capacity(1 << 20, output))?;
    let mut schemas: HashMap<u16, u16> = HashMap::new();
    let mut channels: HashMap<u16, (u16, bool)> = HashMap::new();
    let mut report = RecoverReport {
        messages: 0,
        frames: 0,
        truncated: false,
    };
    while let Some(record) = records.next_record()? {
        match record {
            Record::Schema { header, data } => {
                let id = writer.add_schema(&header.name, &header.encoding, &data)?;
                schemas.insert(header.id, id);
            }
            Record::Channel(c) => {
                let schema = schemas.get(&c.schema_id).copied().unwrap_or(0);
                let id = writer.add_channel(schema, &c.topic, &c.message_encoding, &c.metadata)?;
                channels.insert(c.id, (id, c.topic == PARTICLES_TOPIC));
            }
            Record::Metadata(m) => writer.write_metadata(&m)?,
            Record::Message { header, data } => {
                if let Some(&(id, particles)) = channels.get(&header.channel_id) {
                    writer.write_to_known_channel(
                        &MessageHeader {
                            channel_id: id,
                            ..header
                        },
                        &data,
                    )?;
                    report.messages += 1;
                    report.frames += u64::from(particles);
                }
            }
            _ => {}
        }
    }
    report.truncated = records.truncated;
    writer.finish()?;
    writer
        .into_inner()
        .flush()
        .map_err(|e| RecordError::io(destination, e))?;
    Ok(report)
}
