//! Recording and replay over REST: start and stop a session's recording, list, download and
//! delete the files of the data directory, and play one back as a replay session.
//!
//! File work (creating, describing, deleting, opening a recording) runs off the async workers
//! (`spawn_blocking`); the recorder's writer and the replay's reader are threads of their own.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::SystemTime;

use axum::body::{Body, Bytes};
use axum::extract::{Path, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};
use tokio::io::AsyncReadExt;
use utoipa::ToSchema;

use super::error::{ApiError, ErrorBody};
use super::routes::JsonBody;
use super::session::{Command, SeekTo, Session, SessionKind, Snapshot};
use super::AppState;
use pbf_record::{catalog, names, RecordOptions, Recorder, RecorderState, RecorderStatus};

/// The largest `every` of a recording: one frame per this many steps.
pub const MAX_EVERY: u32 = 1000;
/// The slowest replay speed, x simulated time.
pub const MIN_SPEED: f64 = 0.1;
/// The fastest replay speed, x simulated time.
pub const MAX_SPEED: f64 = 10.0;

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

/// One file of the data directory, as `GET /api/v1/recordings` lists it.
#[derive(Clone, Debug, PartialEq, Serialize, ToSchema)]
pub struct RecordingListing {
    /// The file name.
    pub name: String,
    /// Size, bytes.
    pub size: u64,
    /// Whether it is finished (summary and index written). An unfinished file that is not
    /// being recorded is a crash's leftover: `pbf-server recover` (or a restart) finishes it.
    pub finished: bool,
    /// Whether a session is recording into it now.
    pub in_progress: bool,
    /// Frames in it.
    pub frames: u64,
    /// Simulated seconds from the first frame to the last.
    pub duration_s: f64,
    /// The session it recorded.
    pub session: Option<String>,
    /// Wall-clock start, RFC 3339 UTC.
    pub started: Option<String>,
    /// Step of the first frame.
    pub first_step: Option<u64>,
    /// Step of the last frame.
    pub last_step: Option<u64>,
    /// Why it cannot be read, when it cannot (it is listed all the same).
    pub error: Option<String>,
}

impl From<catalog::Listed> for RecordingListing {
    fn from(l: catalog::Listed) -> Self {
        RecordingListing {
            name: l.name,
            size: l.size,
            finished: l.finished,
            in_progress: false,
            frames: l.frames,
            duration_s: l.duration_s,
            session: l.session,
            started: l.started,
            first_step: l.first_step,
            last_step: l.last_step,
            error: l.error,
        }
    }
}

/// `POST /sessions/{id}/recording` body, and `record` of `POST /sessions`.
#[derive(Clone, Debug, Default, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StartRecording {
    /// File name in the data directory (`.mcap` is added): ASCII letters, digits, `_`, `-`,
    /// `.`, starting with a letter or digit, at most 100 characters. Default
    /// `<session>-<UTC time>.mcap`. An existing name is refused (409 `name_taken`).
    #[serde(default)]
    pub name: Option<String>,
    /// One frame every this many steps, [1, 1000]. Default 1.
    #[serde(default)]
    #[schema(minimum = 1, maximum = 1000, default = 1)]
    pub every: Option<u32>,
    /// Add each particle's speed to the cloud (for colouring). Default true.
    #[serde(default)]
    pub speed: Option<bool>,
}

/// `POST /replays` body.
#[derive(Clone, Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateReplay {
    /// The recording's name (as `GET /api/v1/recordings` lists it).
    pub recording: String,
    /// Playback speed, x simulated time, [0.1, 10]. Default 1.
    #[serde(default)]
    #[schema(minimum = 0.1, maximum = 10.0, default = 1.0)]
    pub speed: Option<f64>,
    /// Start again at the end. Default false.
    #[serde(default, rename = "loop")]
    pub looping: Option<bool>,
    /// Start paused on the first frame. Default false.
    #[serde(default)]
    pub paused: Option<bool>,
}

/// `POST /replays/{id}/seek` body: exactly one of `step` and `time`.
#[derive(Clone, Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SeekReplay {
    /// Land on the first frame at or after this step, within [first_step, last_step].
    #[serde(default)]
    pub step: Option<u64>,
    /// Land on the first frame at or after this simulated time, s, within [start_time,
    /// end_time].
    #[serde(default)]
    pub time: Option<f64>,
}

/// `PATCH /replays/{id}` body: any of the two.
#[derive(Clone, Debug, Default, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PatchReplay {
    /// Playback speed, x simulated time, [0.1, 10].
    #[serde(default)]
    #[schema(minimum = 0.1, maximum = 10.0)]
    pub speed: Option<f64>,
    /// Start again at the end.
    #[serde(default, rename = "loop")]
    pub looping: Option<bool>,
}

fn out_of_range(field: &str, value: impl std::fmt::Display, allowed: &str) -> ApiError {
    ApiError::new(
        StatusCode::UNPROCESSABLE_ENTITY,
        "invalid_parameter",
        format!("{field} = {value} is out of range: allowed {allowed}"),
    )
    .with_field(field)
}

fn check_speed(speed: Option<f64>) -> Result<(), ApiError> {
    match speed {
        Some(s) if !(MIN_SPEED..=MAX_SPEED).contains(&s) => {
            Err(out_of_range("speed", s, "[0.1, 10]"))
        }
        _ => Ok(()),
    }
}

/// The validated file name and options of a recording request, checked before anything
/// starts (so `POST /sessions` with a bad `record` creates no session).
pub(crate) struct RecordingPlan {
    name: Option<String>,
    options: RecordOptions,
}

impl RecordingPlan {
    pub(crate) fn check(state: &AppState, body: &StartRecording) -> Result<Self, ApiError> {
        let every = body.every.unwrap_or(1);
        if !(1..=MAX_EVERY).contains(&every) {
            return Err(out_of_range("every", every, "[1, 1000]"));
        }
        let name = body.name.as_deref().map(names::file_name).transpose()?;
        if let Some(name) = &name {
            if state.config.data_dir.join(name).exists() {
                return Err(pbf_record::RecordError::Exists(name.clone()).into());
            }
        }
        Ok(RecordingPlan {
            name,
            options: RecordOptions {
                every,
                speed: body.speed.unwrap_or(true),
                max_bytes: state.config.limits.max_recording_bytes,
                ..RecordOptions::default()
            },
        })
    }
}

/// Starts recording `session` as planned; the session's snapshot after it.
pub(crate) async fn start_on(
    state: &AppState,
    session: &Arc<Session>,
    plan: RecordingPlan,
) -> Result<Snapshot, ApiError> {
    if session.kind == SessionKind::Replay {
        return Err(ApiError::conflict(
            "a replay cannot be recorded: its file is the recording",
        ));
    }
    if session.recording_now().is_some() {
        return Err(ApiError::conflict(
            "the session records already: DELETE its recording first",
        ));
    }
    let dir = state.config.data_dir.clone();
    let snapshot = session.snapshot();
    let scene = super::session::lock(&session.scene).clone();
    let start = pbf_record::RecordingStart {
        session: session.id.clone(),
        scene,
        params: snapshot.params,
        started: SystemTime::now(),
    };
    let id = session.id.clone();
    let (recorder, path) = tokio::task::spawn_blocking(move || {
        std::fs::create_dir_all(&dir).map_err(|e| pbf_record::RecordError::io(&dir, e))?;
        let name = match plan.name {
            Some(name) => name,
            None => names::generated(&id, start.started, |n| dir.join(n).exists()),
        };
        let path = dir.join(&name);
        match Recorder::create(&path, &name, start, plan.options) {
            Ok(recorder) => Ok((recorder, path)),
            // Someone else's file: never touched.
            Err(e @ pbf_record::RecordError::Exists(_)) => Err(e),
            Err(e) => {
                // Created, then the first write failed (a full disk): the empty file would
                // hold the name and make the retry a 409.
                let _ = std::fs::remove_file(&path);
                Err(e)
            }
        }
    })
    .await
    .map_err(|_| ApiError::conflict("the recording could not be started"))??;
    match session
        .ask(|reply| Command::StartRecording(Box::new(recorder), reply))
        .await
    {
        Ok(snapshot) => Ok(snapshot),
        Err(e) => {
            // Refused (a concurrent start won): the empty file it made goes.
            let _ = tokio::task::spawn_blocking(move || std::fs::remove_file(path)).await;
            Err(e)
        }
    }
}

/// `POST /api/v1/sessions/{id}/recording`.
#[utoipa::path(
    post,
    path = "/api/v1/sessions/{id}/recording",
    operation_id = "start_recording",
    tag = "recordings",
    summary = "Start recording a session",
    description = "Records the session into an MCAP file of the data directory from its current \
                   step on: `/particles` (foxglove.PointCloud), `/stats`, `/params`. The \
                   current state is the first frame. An empty body records every step into a \
                   generated name. The recording ends with `DELETE`, a reset, the session's \
                   end (step limit, divergence, deletion) or the server's shutdown; each \
                   finishes the file.",
    params(("id" = String, Path, description = "Session id", example = "s1")),
    request_body(content = StartRecording, description = "Name, every, speed; all optional"),
    responses(
        (status = 201, description = "Recording; `recording` shows its progress", body = Snapshot),
        (status = 400, description = "The body is not JSON (`malformed_json`)", body = ErrorBody),
        (status = 404, description = "No session with that id (`not_found`)", body = ErrorBody),
        (status = 409, description = "The session records already or is a replay \
                                      (`invalid_transition`), or a recording of that name \
                                      exists (`name_taken`)", body = ErrorBody),
        (status = 413, description = "The body is larger than `--max-body-bytes` \
                                      (`body_too_large`)", body = ErrorBody),
        (status = 422, description = "A bad name (`invalid_name`), `every` out of [1, 1000] \
                                      (`invalid_parameter`) or other fields \
                                      (`invalid_body`); `field` names it", body = ErrorBody),
        (status = 500, description = "The file could not be created (`recording_failed`)",
            body = ErrorBody)
    )
)]
pub async fn start(
    State(state): State<AppState>,
    Path(id): Path<String>,
    JsonBody(body): JsonBody<StartRecording>,
) -> Result<Response, ApiError> {
    let session = state.manager.get(&id)?;
    let plan = RecordingPlan::check(&state, &body)?;
    let snapshot = start_on(&state, &session, plan).await?;
    Ok((StatusCode::CREATED, Json(snapshot)).into_response())
}

/// `DELETE /api/v1/sessions/{id}/recording`.
#[utoipa::path(
    delete,
    path = "/api/v1/sessions/{id}/recording",
    operation_id = "stop_recording",
    tag = "recordings",
    summary = "Stop recording a session",
    description = "Writes what is queued, then the summary and the index; the session goes on. \
                   Answers when the file is finished.",
    params(("id" = String, Path, description = "Session id", example = "s1")),
    responses(
        (status = 200, description = "Stopped; `recording` shows the finished file", body = Snapshot),
        (status = 404, description = "No session with that id (`not_found`)", body = ErrorBody),
        (status = 409, description = "The session is not recording (`invalid_transition`)",
            body = ErrorBody)
    )
)]
pub async fn stop(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Snapshot>, ApiError> {
    let session = state.manager.get(&id)?;
    Ok(Json(session.ask(Command::StopRecording).await?))
}

/// The recordings sessions are writing now, by name, with their status.
fn in_progress(state: &AppState) -> Vec<(String, RecordingView, String)> {
    state
        .manager
        .all()
        .iter()
        .filter_map(|s| {
            s.recording_now()?;
            let view = s.snapshot().recording?;
            Some((view.name.clone(), view, s.id.clone()))
        })
        .collect()
}

/// `GET /api/v1/recordings`.
#[utoipa::path(
    get,
    path = "/api/v1/recordings",
    operation_id = "list_recordings",
    tag = "recordings",
    summary = "List the recordings",
    description = "Every `.mcap` file of the data directory, by name: size, frames, duration, \
                   session, start, whether it is finished and whether it is being recorded \
                   now. A file that cannot be read is listed with its `error`.",
    responses(
        (status = 200, description = "The recordings", body = Vec<RecordingListing>),
        (status = 500, description = "The data directory cannot be read (`recording_failed`)",
            body = ErrorBody)
    )
)]
pub async fn list(State(state): State<AppState>) -> Result<Json<Vec<RecordingListing>>, ApiError> {
    let live = in_progress(&state);
    let dir = state.config.data_dir.clone();
    let skip: Vec<String> = live.iter().map(|(n, _, _)| n.clone()).collect();
    let listed =
        tokio::task::spawn_blocking(move || catalog::list(&dir, |n| skip.iter().any(|s| s == n)))
            .await
            .map_err(|_| ApiError::conflict("the listing failed"))??;
    let mut all: Vec<RecordingListing> = listed.into_iter().map(RecordingListing::from).collect();
    for (name, view, session) in live {
        all.push(RecordingListing {
            name,
            size: view.bytes,
            finished: false,
            in_progress: true,
            frames: view.frames,
            duration_s: view.duration_s,
            session: Some(session),
            started: Some(view.started),
            first_step: view.first_step,
            last_step: view.last_step,
            error: None,
        });
    }
    all.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(Json(all))
}

fn recording_path(state: &AppState, name: &str) -> Result<(String, PathBuf), ApiError> {
    let file = names::file_name(name)?;
    let path = catalog::path_of(&state.config.data_dir, &file)?;
    // A link could point anywhere on the server's disk: only plain files of the data
    // directory are recordings.
    let plain = std::fs::symlink_metadata(&path).is_ok_and(|m| m.file_type().is_file());
    if !plain {
        return Err(pbf_record::RecordError::NotFound(file).into());
    }
    Ok((file, path))
}

/// `GET /api/v1/recordings/{name}`.
#[utoipa::path(
    get,
    path = "/api/v1/recordings/{name}",
    operation_id = "download_recording",
    tag = "recordings",
    summary = "Download a recording",
    description = "The MCAP file, streamed, as an attachment (open it in Foxglove). A file \
                   being recorded is sent as far as it is written when the request comes.",
    params(("name" = String, Path, description = "Recording name", example = "honey.mcap")),
    responses(
        (status = 200, description = "The file", content_type = "application/octet-stream",
            headers(("Content-Disposition" = String, description = "`attachment; filename=\"{name}\"`"))),
        (status = 404, description = "No recording of that name (`not_found`)", body = ErrorBody),
        (status = 422, description = "Not a valid recording name (`invalid_name`)", body = ErrorBody)
    )
)]
pub async fn download(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> Result<Response, ApiError> {
    let (file_name, path) = recording_path(&state, &name)?;
    let file = tokio::fs::File::open(&path)
        .await
        .map_err(|e| ApiError::from(pbf_record::RecordError::io(&path, e)))?;
    let length = file
        .metadata()
        .await
        .map_err(|e| ApiError::from(pbf_record::RecordError::io(&path, e)))?
        .len();
    // Exactly the bytes there are now, even if a recorder is still appending.
    let reader = file.take(length);
    let stream = futures_util::stream::unfold(Some(reader), |reader| async move {
        let mut reader = reader?;
        let mut buffer = vec![0u8; 256 << 10];
        match reader.read(&mut buffer).await {
            Ok(0) => None,
            Ok(n) => {
                buffer.truncate(n);
                Some((
                    Ok::<Bytes, std::io::Error>(Bytes::from(buffer)),
                    Some(reader),
                ))
            }
            Err(e) => Some((Err(e), None)),
        }
    });
    Ok((
        [
            (header::CONTENT_TYPE, "application/octet-stream".to_string()),
            (header::CONTENT_LENGTH, length.to_string()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"{file_name}\""),
            ),
        ],
        Body::from_stream(stream),
    )
        .into_response())
}

/// `DELETE /api/v1/recordings/{name}`.
#[utoipa::path(
    delete,
    path = "/api/v1/recordings/{name}",
    operation_id = "delete_recording",
    tag = "recordings",
    summary = "Delete a recording",
    description = "Removes the file. A replay playing it goes on (it holds the file open).",
    params(("name" = String, Path, description = "Recording name", example = "honey.mcap")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No recording of that name (`not_found`)", body = ErrorBody),
        (status = 409, description = "A session is recording into it (`invalid_transition`)",
            body = ErrorBody),
        (status = 422, description = "Not a valid recording name (`invalid_name`)", body = ErrorBody)
    )
)]
pub async fn delete(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> Result<StatusCode, ApiError> {
    let (file_name, path) = recording_path(&state, &name)?;
    if let Some((_, _, session)) = in_progress(&state)
        .into_iter()
        .find(|(n, _, _)| *n == file_name)
    {
        return Err(ApiError::conflict(format!(
            "session {session} is recording into {file_name}: DELETE /api/v1/sessions/{session}/recording first"
        )));
    }
    tokio::task::spawn_blocking(move || {
        std::fs::remove_file(&path).map_err(|e| pbf_record::RecordError::io(&path, e))
    })
    .await
    .map_err(|_| ApiError::conflict("the file could not be deleted"))??;
    Ok(StatusCode::NO_CONTENT)
}

/// `POST /api/v1/replays`.
#[utoipa::path(
    post,
    path = "/api/v1/replays",
    tag = "replays",
    summary = "Replay a recording",
    description = "Starts a replay session: it is listed with the sessions (`kind: replay`), \
                   streams at `/api/v1/sessions/{id}/stream` with the live protocol (hello \
                   from the recording's scene and parameters, frames, stats, params), pauses \
                   and resumes through the sessions' routes, and seeks and changes speed and \
                   loop through `/api/v1/replays/{id}`. Frames come at the recorded simulated \
                   times, scaled by the speed. `DELETE /api/v1/sessions/{id}` ends it.",
    request_body(content = CreateReplay, description = "The recording, speed, loop, paused"),
    responses(
        (status = 201, description = "The replay, on its first frame", body = Snapshot,
            headers(("Location" = String, description = "`/api/v1/sessions/{id}`"))),
        (status = 400, description = "The body is not JSON (`malformed_json`)", body = ErrorBody),
        (status = 404, description = "No recording of that name (`not_found`)", body = ErrorBody),
        (status = 413, description = "The body is larger than `--max-body-bytes` \
                                      (`body_too_large`)", body = ErrorBody),
        (status = 422, description = "A bad name (`invalid_name`), a file that is not a \
                                      pbf-server MCAP recording or has no frame \
                                      (`not_a_recording`), a speed out of [0.1, 10] \
                                      (`invalid_parameter`) or other fields (`invalid_body`)",
            body = ErrorBody),
        (status = 429, description = "`--max-replays` replays run already (`limit_reached`)",
            body = ErrorBody),
        (status = 503, description = "The replay thread could not be started (`unavailable`)",
            body = ErrorBody)
    )
)]
pub async fn create_replay(
    State(state): State<AppState>,
    JsonBody(body): JsonBody<CreateReplay>,
) -> Result<Response, ApiError> {
    check_speed(body.speed)?;
    let (file_name, path) =
        recording_path(&state, &body.recording).map_err(|e| e.with_field("recording"))?;
    let manager = state.manager.clone();
    let options = super::replay::ReplayOptions {
        speed: body.speed.unwrap_or(1.0),
        looping: body.looping.unwrap_or(false),
        paused: body.paused.unwrap_or(false),
    };
    let session =
        tokio::task::spawn_blocking(move || manager.create_replay(&file_name, &path, options))
            .await
            .map_err(|_| ApiError::conflict("the replay could not be started"))??;
    let snapshot = session.snapshot();
    let location = format!("/api/v1/sessions/{}", snapshot.id);
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        Json(snapshot),
    )
        .into_response())
}

/// `POST /api/v1/replays/{id}/seek`.
#[utoipa::path(
    post,
    path = "/api/v1/replays/{id}/seek",
    operation_id = "seek_replay",
    tag = "replays",
    summary = "Seek a replay",
    description = "Lands on the first recorded frame at or after `step` or `time` (exactly one) \
                   and shows it at once, paused or not. A finished file seeks through its \
                   index; an unfinished one reads from its start.",
    params(("id" = String, Path, description = "Replay session id", example = "s2")),
    request_body(content = SeekReplay, description = "`{\"step\": n}` or `{\"time\": s}`"),
    responses(
        (status = 200, description = "The replay on the frame found", body = Snapshot),
        (status = 400, description = "The body is not JSON (`malformed_json`)", body = ErrorBody),
        (status = 404, description = "No session with that id (`not_found`)", body = ErrorBody),
        (status = 409, description = "The session is live, not a replay \
                                      (`invalid_transition`)", body = ErrorBody),
        (status = 413, description = "The body is larger than `--max-body-bytes` \
                                      (`body_too_large`)", body = ErrorBody),
        (status = 422, description = "Neither or both of `step` and `time`, or one outside \
                                      the recording (`invalid_parameter`); `field` names it",
            body = ErrorBody)
    )
)]
pub async fn seek(
    State(state): State<AppState>,
    Path(id): Path<String>,
    JsonBody(body): JsonBody<SeekReplay>,
) -> Result<Json<Snapshot>, ApiError> {
    let session = state.manager.get(&id)?;
    let target = match (body.step, body.time) {
        (Some(step), None) => SeekTo::Step(step),
        (None, Some(time)) if time.is_finite() => SeekTo::Time(time),
        (None, Some(time)) => return Err(out_of_range("time", time, "a finite number of seconds")),
        _ => {
            return Err(ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                "invalid_parameter",
                "give exactly one of step and time",
            )
            .with_field("step"))
        }
    };
    Ok(Json(
        session.ask(|reply| Command::Seek(target, reply)).await?,
    ))
}

/// `PATCH /api/v1/replays/{id}`.
#[utoipa::path(
    patch,
    path = "/api/v1/replays/{id}",
    tag = "replays",
    summary = "Change a replay's speed or loop",
    description = "Either or both; the new speed applies from the frame shown now.",
    params(("id" = String, Path, description = "Replay session id", example = "s2")),
    request_body(content = PatchReplay, description = "`speed` and/or `loop`"),
    responses(
        (status = 200, description = "The replay with its new settings", body = Snapshot),
        (status = 400, description = "The body is not JSON (`malformed_json`)", body = ErrorBody),
        (status = 404, description = "No session with that id (`not_found`)", body = ErrorBody),
        (status = 409, description = "The session is live, not a replay \
                                      (`invalid_transition`)", body = ErrorBody),
        (status = 413, description = "The body is larger than `--max-body-bytes` \
                                      (`body_too_large`)", body = ErrorBody),
        (status = 422, description = "`speed` out of [0.1, 10] (`invalid_parameter`) or other \
                                      fields (`invalid_body`)", body = ErrorBody)
    )
)]
pub async fn patch_replay(
    State(state): State<AppState>,
    Path(id): Path<String>,
    JsonBody(body): JsonBody<PatchReplay>,
) -> Result<Json<Snapshot>, ApiError> {
    let session = state.manager.get(&id)?;
    check_speed(body.speed)?;
    Ok(Json(
        session
            .ask(|reply| Command::SetReplay {
                speed: body.speed,
                looping: body.looping,
                reply,
            })
            .await?,
    ))
}
