//! What a runner thread (live or replay) refuses, as a domain error: the session core knows no
//! HTTP. `error.rs` maps it to the API's answer, in `From<SessionError> for ApiError`.

use pbf_record::RecordError;
use pbf_sim::SimError;

/// Why a session (its handle or its runner) did not do what it was asked.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// The session's state does not allow it (pausing a paused session, seeking a live one,
    /// recording twice, ...); the message says what and what to do instead.
    #[error("{0}")]
    InvalidTransition(String),
    /// The runner has stopped (the session was deleted or the server is shutting down): it
    /// takes no more commands.
    #[error("the session has stopped")]
    Stopped,
    /// The world could not be built or the parameters applied.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The recording could not be read (a replay) or written.
    #[error("{}", record_message(.0))]
    Record(#[from] RecordError),
    /// A replay's seek target lies outside its recording.
    #[error("{field} = {value} is outside the recording: allowed {allowed}")]
    OutOfRecording {
        /// `step` or `time`.
        field: &'static str,
        /// The target asked for (a step, or a time in seconds).
        value: f64,
        /// The recording's range, for people (`[first, last]`, in seconds for a time).
        allowed: String,
    },
    /// The GPU backend was asked for and this server cannot give it (started without
    /// `--gpu`, no adapter found, or the GPU failed building the world): the message says
    /// which.
    #[error("backend: {0}")]
    Gpu(String),
    /// The OS would not start the runner's thread.
    #[error("cannot start a {thread} thread: {source}")]
    Unavailable {
        /// Which thread: `runner` or `replay`.
        thread: &'static str,
        /// The OS's refusal.
        source: std::io::Error,
    },
}

impl SessionError {
    /// Refused for the reason `message` gives.
    pub fn refused(message: impl Into<String>) -> Self {
        Self::InvalidTransition(message.into())
    }
}

/// A recording error as a client may read it: only the last component of a path, since the
/// server's directories are its own business. The same text a replay shows as the reason it
/// failed and the API answers.
pub(crate) fn record_message(e: &RecordError) -> String {
    match e {
        RecordError::NotARecording { path, why } => {
            format!(
                "{} is not a pbf-server MCAP recording: {why}",
                file_part(path)
            )
        }
        RecordError::Io { path, source } => {
            format!("i/o error on {}: {source}", file_part(path))
        }
        RecordError::Corrupt { path, why } => {
            format!("{} is damaged: {why}", file_part(path))
        }
        other => other.to_string(),
    }
}

/// The last component of a path.
fn file_part(path: &str) -> String {
    std::path::Path::new(path)
        .file_name()
        .map_or_else(|| path.to_string(), |n| n.to_string_lossy().into_owned())
}
