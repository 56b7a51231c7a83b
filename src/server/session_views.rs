//! What a session's snapshot shows of its recording and of its replay: views the runners
//! keep up to date and `GET /api/v1/sessions/{id}` answers with.

use serde::Serialize;
use utoipa::ToSchema;

use pbf_record::{RecorderState, RecorderStatus};

/// Where a recording is in its life.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum RecordingState {
    /// Frames are being written.
    Recording,
    /// Stopped and finished: summary and index written.
    Finished,
    /// Stopped by an error (`error` says which: a full disk, the size limit); the session went
    /// on.
    Failed,
}

/// A session's recording, as GET shows it.
#[derive(Clone, Debug, PartialEq, Serialize, ToSchema)]
pub struct RecordingView {
    /// The file name in the data directory (`GET /api/v1/recordings/{name}`).
    pub name: String,
    /// Recording, finished or failed.
    pub state: RecordingState,
    /// Why it failed, when it did.
    pub error: Option<String>,
    /// One frame every this many steps.
    pub every: u32,
    /// Whether frames carry each particle's speed.
    pub speed: bool,
    /// Frames written.
    pub frames: u64,
    /// Bytes written so far.
    pub bytes: u64,
    /// Step of the first frame.
    pub first_step: Option<u64>,
    /// Step of the last frame.
    pub last_step: Option<u64>,
    /// Simulated seconds from the first frame to the last.
    pub duration_s: f64,
    /// Wall-clock start, RFC 3339 UTC.
    pub started: String,
}

impl From<&RecorderStatus> for RecordingView {
    fn from(s: &RecorderStatus) -> Self {
        RecordingView {
            name: s.name.clone(),
            state: match s.state {
                RecorderState::Recording => RecordingState::Recording,
                RecorderState::Finished => RecordingState::Finished,
                RecorderState::Failed => RecordingState::Failed,
            },
            error: s.error.clone(),
            every: s.every,
            speed: s.speed,
            frames: s.frames,
            bytes: s.bytes,
            first_step: s.first_step,
            last_step: s.last_step,
            duration_s: s.duration_s,
            started: s.started.clone(),
        }
    }
}

/// A replay's position and settings, for a timeline.
#[derive(Clone, Debug, PartialEq, Serialize, ToSchema)]
pub struct ReplayView {
    /// The recording played.
    pub recording: String,
    /// Playback speed, x simulated time, [0.1, 10].
    pub speed: f64,
    /// Whether it starts again at the end.
    #[serde(rename = "loop")]
    pub looping: bool,
    /// Simulated time of the first frame, s.
    pub start_time: f64,
    /// Simulated time of the last frame, s.
    pub end_time: f64,
    /// `end_time - start_time`, s.
    pub duration_s: f64,
    /// Step of the first frame.
    pub first_step: u64,
    /// Step of the last frame.
    pub last_step: u64,
    /// Frames in the recording.
    pub frames: u64,
    /// Steps between recorded frames.
    pub every: u32,
    /// Whether the file is finished and seeks use its index (false: an unfinished file, read
    /// linearly).
    pub indexed: bool,
}
