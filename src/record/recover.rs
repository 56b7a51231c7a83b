//! Recovery: an unfinished recording (a crash, a kill -9, a power cut) rewritten into a
//! finished, indexed one.
//!
//! The source is read linearly up to its last complete record (everything up to the last
//! flush, [`super::RecordOptions::flush_interval`]); schemas, channels, the metadata and every
//! message are written again into a new file, which gets its summary and index. The source is
//! never changed; the destination is never overwritten.

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::Path;

use mcap::records::{MessageHeader, Record};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader};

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
    /// Whether the source ended in an incomplete record (it was unfinished).
    pub truncated: bool,
}

/// Rewrites `source` into a finished, indexed `destination` (which must not exist).
pub fn recover(source: &Path, destination: &Path) -> Result<RecoverReport, RecordError> {
    let mut input = BufReader::with_capacity(
        1 << 20,
        File::open(source).map_err(|e| RecordError::io(source, e))?,
    );
    let mut magic = [0u8; 8];
    if input.read_exact(&mut magic).is_err() || &magic != b"\x89MCAP0\r\n" {
        return Err(RecordError::NotARecording {
            path: source.display().to_string(),
            why: "it does not start with the MCAP magic".into(),
        });
    }
    let mut reader = LinearReader::new();
    // The magic was consumed above: hand it to the reader first.
    reader.insert(8).copy_from_slice(&magic);
    reader.notify_read(8);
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
    let mut at_eof = false;
    loop {
        let event = match reader.next_event() {
            None => break,
            Some(Err(_)) => {
                report.truncated = true;
                break;
            }
            Some(Ok(event)) => event,
        };
        match event {
            LinearReadEvent::ReadRequest(need) => {
                let n = input
                    .read(reader.insert(need))
                    .map_err(|e| RecordError::io(source, e))?;
                if n == 0 {
                    if at_eof {
                        report.truncated = true;
                        break;
                    }
                    at_eof = true;
                } else {
                    at_eof = false;
                }
                reader.notify_read(n);
            }
            LinearReadEvent::Record { opcode, data } => {
                let Ok(record) = mcap::parse_record(opcode, data) else {
                    report.truncated = true;
                    break;
                };
                match record {
                    Record::Schema { header, data } => {
                        let id = writer.add_schema(&header.name, &header.encoding, &data)?;
                        schemas.insert(header.id, id);
                    }
                    Record::Channel(c) => {
                        let schema = schemas.get(&c.schema_id).copied().unwrap_or(0);
                        let id = writer.add_channel(
                            schema,
                            &c.topic,
                            &c.message_encoding,
                            &c.metadata,
                        )?;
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
                    Record::DataEnd(_) | Record::Footer(_) => break,
                    _ => {}
                }
            }
        }
    }
    writer.finish()?;
    writer
        .into_inner()
        .flush()
        .map_err(|e| RecordError::io(destination, e))?;
    Ok(report)
}
