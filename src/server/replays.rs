//! The replay handlers: play a recording back as a session (`POST /api/v1/replays`), seek it
//! and change its speed and loop. The replay's runner is `replay_runner.rs`; pausing, resuming
//! and deleting a replay go through the session handlers.

use axum::extract::{Path, State};
use axum::response::Response;
use axum::Json;
use serde::Deserialize;
use utoipa::ToSchema;

use super::error::{ApiError, ErrorBody};
use super::extract::JsonBody;
use super::recording_plan::recording_path;
use super::replay_runner::ReplayOptions;
use super::session::{Command, SeekTo, Snapshot};
use super::sessions::created;
use super::state::AppState;

/// The slowest replay speed, x simulated time.
pub const MIN_SPEED: f64 = 0.1;
/// The fastest replay speed, x simulated time.
pub const MAX_SPEED: f64 = 10.0;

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

/// A replay speed from [`MIN_SPEED`] to [`MAX_SPEED`] (or none), or the 422 that names it.
fn check_speed(speed: Option<f64>) -> Result<(), ApiError> {
    match speed {
        Some(s) if !(MIN_SPEED..=MAX_SPEED).contains(&s) => {
            Err(ApiError::out_of_range("speed", s, "[0.1, 10]"))
        }
        _ => Ok(()),
    }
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
        (status = 404, description = "No recording of that name (`not_found`)", body = ErrorBody),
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
        recording_path(&state.config, &body.recording).map_err(|e| e.with_field("recording"))?;
    let manager = state.manager.clone();
    let options = ReplayOptions {
        speed: body.speed.unwrap_or(1.0),
        looping: body.looping.unwrap_or(false),
        paused: body.paused.unwrap_or(false),
    };
    let session =
        tokio::task::spawn_blocking(move || manager.create_replay(&file_name, &path, options))
            .await??;
    Ok(created(session.snapshot()))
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
        (status = 404, description = "No session with that id (`not_found`)", body = ErrorBody),
        (status = 409, description = "The session is live, not a replay \
                                      (`invalid_transition`)", body = ErrorBody),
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
        (None, Some(time)) => {
            return Err(ApiError::out_of_range(
                "time",
                time,
                "a finite number of seconds",
            ))
        }
        _ => {
            return Err(ApiError::invalid_parameter(
                "step",
                "give exactly one of step and time",
            ))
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
        (status = 404, description = "No session with that id (`not_found`)", body = ErrorBody),
        (status = 409, description = "The session is live, not a replay \
                                      (`invalid_transition`)", body = ErrorBody),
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
