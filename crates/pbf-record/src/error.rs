//! The recording module's one error type.

use thiserror::Error;

/// What can go wrong while recording, reading, recovering or listing recordings.
#[derive(Debug, Error)]
pub enum RecordError {
    /// A recording name that is not allowed (path traversal, odd characters, too long).
    #[error("recording name {name:?} is not allowed: {why}")]
    InvalidName {
        /// The name as given.
        name: String,
        /// What is wrong with it and what is allowed.
        why: String,
    },
    /// A file of that name exists already; recordings are never overwritten.
    #[error("a recording named {0:?} exists already; recordings are never overwritten")]
    Exists(String),
    /// No such recording.
    #[error("no recording named {0:?}")]
    NotFound(String),
    /// The file is not an MCAP file, or not one this server wrote (no metadata, no particles).
    #[error("{path} is not a pbf-server MCAP recording: {why}")]
    NotARecording {
        /// The file.
        path: String,
        /// What was wrong, for people.
        why: String,
    },
    /// The file is damaged: a length, an offset or an index in it cannot be right (it points
    /// past the file's end or claims more than the bounds of [`super::bounded`] allow), or the
    /// MCAP library could not read a part of it. Nothing was allocated for what it claims.
    #[error("{path} is damaged: {why}")]
    Corrupt {
        /// The file.
        path: String,
        /// What is wrong, for people.
        why: String,
    },
    /// A recorded message that cannot be decoded.
    #[error("a recorded {topic} message is malformed: {why}")]
    Malformed {
        /// Its topic.
        topic: &'static str,
        /// What is wrong.
        why: String,
    },
    /// The recording grew past the configured limit and was stopped (the file is finished).
    #[error("the recording reached its size limit of {limit} bytes and was stopped")]
    SizeLimit {
        /// The limit, bytes.
        limit: u64,
    },
    /// The writer thread stopped with an error earlier; no frame is accepted any more.
    #[error("the recording stopped: {0}")]
    Stopped(String),
    /// An I/O error (full disk, permissions, a vanished directory).
    #[error("i/o error on {path}: {source}")]
    Io {
        /// The file or directory.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP library refused to read or write (an I/O error says its cause: a full disk).
    #[error("mcap: {0}{cause}", cause = io_cause(.0))]
    Mcap(#[from] mcap::McapError),
}

/// The operating system's words for an I/O error inside the MCAP library, which its own
/// message leaves out.
fn io_cause(e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::Io(io) => format!(": {io}"),
        _ => String::new(),
    }
}

impl RecordError {
    /// An I/O error on `path`.
    pub fn io(path: impl AsRef<std::path::Path>, source: std::io::Error) -> Self {
        RecordError::Io {
            path: path.as_ref().display().to_string(),
            source,
        }
    }
}
