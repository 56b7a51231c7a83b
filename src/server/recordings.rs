//! The recording handlers: start and stop a session's recording, and list, download and
//! delete the files of the data directory.
//!
//! File work (describing, deleting) runs off the async workers (`spawn_blocking`); the
//! recorder's writer is a thread of its own.

use axum::body::{Body, Bytes};
use axum::extract::{Path, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Serialize;
use tokio::io::AsyncReadExt;
use utoipa::ToSchema;

use super::error::{ApiError, ErrorBody};
use super::extract::{JsonBody, UnreadBody};
use super::recording_plan::{recording_path, start_on, RecordingPlan, StartRecording};
use super::session::{Command, Snapshot};
use super::session_views::RecordingView;
use super::state::AppState;
use pbf_record::catalog;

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
        (status = 404, description = "No session with that id (`not_found`)", body = ErrorBody),
        (status = 409, description = "The session records already or is a replay \
                                      (`invalid_transition`), or a recording of that name \
                                      exists (`name_taken`)", body = ErrorBody),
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
    let plan = RecordingPlan::check(&state.config, &body)?;
    let snapshot = start_on(&state.config, &session, plan).await?;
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
    _body: UnreadBody,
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
            .await??;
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
    let (file_name, path) = recording_path(&state.config, &name)?;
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
    _body: UnreadBody,
) -> Result<StatusCode, ApiError> {
    let (file_name, path) = recording_path(&state.config, &name)?;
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
    .await??;
    Ok(StatusCode::NO_CONTENT)
}
