//! The session handlers under `/api/v1/sessions` (create, read, steer, delete) and the health
//! check. Each is a thin layer over the session core: it reads the request, asks the session's
//! runner (`Session::ask`) or the manager, and answers its snapshot.

use axum::extract::{Path, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Deserialize;
use serde_json::Value;
use utoipa::ToSchema;

use super::backend::Backend;
use super::error::{ApiError, ErrorBody, ErrorCode};
use super::extract::{JsonBody, UnreadBody};
use super::params_change::set_params;
use super::recording_plan::{self, RecordingPlan, StartRecording};
use super::session::{Command, Pace, RunOptions, Snapshot};
use super::state::AppState;
use pbf_proto::overrides;
use pbf_sim::{Preset, Scene, SimParams};

/// `POST /sessions` body.
#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateSession {
    /// A preset name or an inline scene document. Default "honey_drop".
    #[serde(default)]
    #[schema(schema_with = super::schemas::scene_spec)]
    pub scene: Option<Value>,
    /// Particle count for a preset, [1, 100000000] (the server's `--max-particles` bounds it
    /// further).
    #[serde(default)]
    #[schema(minimum = 1, maximum = 100_000_000)]
    pub particles: Option<usize>,
    /// Any subset of the parameters, over the preset's (Table 1 for an inline scene),
    /// optionally with `material` (applied first; the other fields override it).
    #[serde(default)]
    #[schema(schema_with = super::schemas::params_document_ref)]
    pub params: Option<Value>,
    /// Realtime (default) or max.
    #[serde(default)]
    pub pace: Pace,
    /// Publish every k steps. Default 1, range [1, 1000].
    #[serde(default)]
    #[schema(minimum = 1, maximum = 1000, default = 1)]
    pub publish_every: Option<u32>,
    /// Stop after this many steps.
    #[serde(default)]
    pub max_steps: Option<u64>,
    /// Start again from the scene's first state once the motion has died down (the rms speed
    /// under 2 % of sqrt(g x spacing) for 3 simulated seconds; never while recording).
    /// Default false.
    #[serde(default)]
    #[schema(default = false)]
    pub loop_when_settled: Option<bool>,
    /// Record from the first step (as `POST /sessions/{id}/recording` with this body).
    #[serde(default)]
    pub record: Option<StartRecording>,
    /// The solver that steps it: `cpu` (the default and the reference) or `gpu`, which needs
    /// a server started with `--gpu` that found an adapter, and a world of at most 4
    /// emitters with a pipe; otherwise 422 naming the field.
    #[serde(default)]
    pub backend: Backend,
}

/// `POST /sessions/{id}/reset` body: all optional; the session's own scene and params by default.
#[derive(Deserialize, Default, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ResetSession {
    /// A preset name or an inline scene.
    #[serde(default)]
    #[schema(schema_with = super::schemas::scene_spec)]
    pub scene: Option<Value>,
    /// Particle count for a preset, [1, 100000000].
    #[serde(default)]
    #[schema(minimum = 1, maximum = 100_000_000)]
    pub particles: Option<usize>,
    /// Parameters over the new scene's (or the session's current ones), optionally with
    /// `material` (applied first; the other fields override it).
    #[serde(default)]
    #[schema(schema_with = super::schemas::params_document_ref)]
    pub params: Option<Value>,
}

/// `PATCH /sessions/{id}/options` body: the fields to change, the others stay.
#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SetOptions {
    /// Realtime or max.
    #[serde(default)]
    pub pace: Option<Pace>,
    /// Publish every k steps, [1, 1000].
    #[serde(default)]
    #[schema(minimum = 1, maximum = 1000)]
    pub publish_every: Option<u32>,
    /// Stop after this many steps in all (`null` removes the limit; absent keeps it).
    #[serde(default, deserialize_with = "present")]
    #[schema(value_type = Option<u64>)]
    pub max_steps: Option<Option<u64>>,
    /// Start again from the scene's first state once the motion has died down.
    #[serde(default)]
    pub loop_when_settled: Option<bool>,
}

/// Tells an explicit `null` (Some(None)) from an absent field (None, by `default`).
fn present<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<Option<u64>>, D::Error> {
    Option::<u64>::deserialize(d).map(Some)
}

/// `publish_every` within [1, 1000], or the 422 that names it.
fn check_publish_every(publish_every: u32) -> Result<u32, ApiError> {
    if (1..=1000).contains(&publish_every) {
        return Ok(publish_every);
    }
    Err(ApiError::out_of_range(
        "publish_every",
        publish_every,
        "[1, 1000]",
    ))
}

/// `POST /sessions/{id}/step` body.
#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StepSession {
    /// Steps to take, [1, 10000]. Default 1.
    #[serde(default = "one")]
    #[schema(minimum = 1, maximum = 10000, default = 1)]
    pub count: u64,
}

fn one() -> u64 {
    1
}

/// The maximum `count` of one step request.
pub const MAX_STEP_COUNT: u64 = 10_000;

/// Resolves a scene spec (preset name or inline document) and its base parameters.
fn resolve_scene(
    spec: Option<&Value>,
    particles: Option<usize>,
) -> Result<(Scene, SimParams), ApiError> {
    match spec {
        None => Ok(Preset::HoneyDrop.build(particles)?),
        Some(Value::String(name)) => Ok(Preset::from_name(name)?.build(particles)?),
        Some(document @ Value::Object(_)) => {
            if particles.is_some() {
                return Err(ApiError::invalid_body(
                    "particles applies to presets only; an inline scene says its own blocks",
                )
                .with_field("particles"));
            }
            let scene: Scene = serde_json::from_value(document.clone()).map_err(|e| {
                ApiError::new(
                    StatusCode::UNPROCESSABLE_ENTITY,
                    ErrorCode::InvalidScene,
                    format!("scene: {e}"),
                )
                .with_field("scene")
            })?;
            Ok((scene, SimParams::default()))
        }
        Some(_) => Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            ErrorCode::InvalidScene,
            "scene must be a preset name or a scene document",
        )
        .with_field("scene")),
    }
}

/// `POST /api/v1/sessions`.
#[utoipa::path(
    post,
    path = "/api/v1/sessions",
    tag = "sessions",
    summary = "Create a session",
    description = "Builds a world from a preset or an inline scene, with any subset of the \
                   parameters over the preset's (Table 1 for an inline scene), and starts \
                   stepping it. An empty body is `{}`: a honey_drop session at realtime pace.",
    request_body(content = CreateSession, description = "The session to create"),
    responses(
        (status = 201, description = "Created and running", body = Snapshot,
            headers(("Location" = String, description = "`/api/v1/sessions/{id}`"))),
        (status = 409, description = "`record.name` names a recording that exists \
                                      (`name_taken`)", body = ErrorBody),
        (status = 422, description = "A field is wrong (`invalid_body`: not the fields of the \
                                      body, or `particles` with an inline scene), a parameter \
                                      is out of range or unknown (`invalid_parameter`, \
                                      `unknown_parameter`), no such material \
                                      (`unknown_material`, field `material`), the scene is \
                                      invalid (`invalid_scene`) or no such preset \
                                      (`unknown_preset`); `field` names it", body = ErrorBody),
        (status = 429, description = "`--max-sessions` sessions run already, or the scene has \
                                      more particles than a session may or than are left of \
                                      `--max-total-particles` (`limit_reached`)",
            body = ErrorBody),
        (status = 503, description = "The runner thread could not be started (`unavailable`)",
            body = ErrorBody)
    )
)]
pub async fn create(
    State(state): State<AppState>,
    JsonBody(body): JsonBody<CreateSession>,
) -> Result<Response, ApiError> {
    let publish_every = check_publish_every(body.publish_every.unwrap_or(1))?;
    let options = RunOptions {
        pace: body.pace,
        publish_every,
        max_steps: body.max_steps,
        loop_when_settled: body.loop_when_settled.unwrap_or(false),
    };
    // A bad recording request creates no session.
    let plan = body
        .record
        .as_ref()
        .map(|r| RecordingPlan::check(&state.config, r))
        .transpose()
        .map_err(|e| {
            let field = e.field.clone().map(|f| format!("record.{f}"));
            ApiError { field, ..e }
        })?;
    let manager = state.manager.clone();
    let paused = plan.is_some();
    // Resolving the scene and building its world fill blocks: off the async workers.
    let (scene, particles, overrides) = (body.scene, body.particles, body.params);
    let body_backend = body.backend;
    let session = tokio::task::spawn_blocking(move || {
        let (scene, base) = resolve_scene(scene.as_ref(), particles)?;
        let params = match &overrides {
            Some(overrides) => overrides::apply(&base, overrides)?,
            None => base,
        };
        manager.create_with(scene, params, options, body_backend, paused)
    })
    .await??;
    let snapshot = match plan {
        None => session.snapshot(),
        // Paused at step 0 until the recording is in place, so step 0 is its first frame.
        Some(plan) => match recording_plan::start_on(&state.config, &session, plan).await {
            Ok(_) => session.ask(Command::Resume).await?,
            Err(e) => {
                if let Ok(session) = state.manager.remove(&session.id) {
                    session.stop().await;
                }
                return Err(e);
            }
        },
    };
    Ok(created(snapshot))
}

/// 201 Created: a new session's snapshot, and its `Location` (`/api/v1/sessions/{id}`); a
/// replay is a session too (`replays::create`).
pub(crate) fn created(snapshot: Snapshot) -> Response {
    let location = format!("/api/v1/sessions/{}", snapshot.id);
    (
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        Json(snapshot),
    )
        .into_response()
}

/// `GET /api/v1/sessions`.
#[utoipa::path(
    get,
    path = "/api/v1/sessions",
    tag = "sessions",
    summary = "List the sessions",
    description = "Every live session, by id.",
    responses((status = 200, description = "The sessions", body = Vec<Snapshot>))
)]
pub async fn list(State(state): State<AppState>) -> Json<Vec<Snapshot>> {
    Json(state.manager.all().iter().map(|s| s.snapshot()).collect())
}

/// `GET /api/v1/sessions/{id}`.
#[utoipa::path(
    get,
    path = "/api/v1/sessions/{id}",
    tag = "sessions",
    summary = "Read a session",
    description = "State, step, simulated time, particles, parameters, the latest statistics, \
                   steps/s, lag and viewers.",
    params(("id" = String, Path, description = "Session id", example = "s1")),
    responses(
        (status = 200, description = "The session", body = Snapshot),
        (status = 404, description = "No session with that id (`not_found`)", body = ErrorBody),
    )
)]
pub async fn get(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Snapshot>, ApiError> {
    Ok(Json(state.manager.get(&id)?.snapshot()))
}

/// `DELETE /api/v1/sessions/{id}`: stops the runner; viewers get a close frame.
#[utoipa::path(
    delete,
    path = "/api/v1/sessions/{id}",
    tag = "sessions",
    summary = "Delete a session",
    description = "Stops its runner; its viewers get a close frame.",
    params(("id" = String, Path, description = "Session id", example = "s1")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No session with that id (`not_found`)", body = ErrorBody),
    )
)]
pub async fn delete(
    State(state): State<AppState>,
    Path(id): Path<String>,
    _body: UnreadBody,
) -> Result<StatusCode, ApiError> {
    state.manager.remove(&id)?.stop().await;
    Ok(StatusCode::NO_CONTENT)
}

/// `PATCH /api/v1/sessions/{id}/params`: any subset, validated, applied at the next step.
#[utoipa::path(
    patch,
    path = "/api/v1/sessions/{id}/params",
    tag = "sessions",
    summary = "Change parameters",
    description = "Any subset of the parameters over the session's current ones, validated as \
                   a whole and applied at the next step; every viewer gets a `params` message. \
                   A `material` (GET /api/v1/materials) sets `rest_density` and `viscosity` \
                   first; the other fields given override it. `particle_spacing` cannot change \
                   on a session (reset it instead).",
    params(("id" = String, Path, description = "Session id", example = "s1")),
    request_body(content = ref("#/components/schemas/ParamsDocument"),
        description = "Any subset of the parameters, optionally with `material` (its density \
                       and viscosity first, the other fields over them); `{}` or an empty \
                       body changes nothing"),
    responses(
        (status = 200, description = "The session with its new parameters", body = Snapshot),
        (status = 404, description = "No session with that id (`not_found`)", body = ErrorBody),
        (status = 409, description = "The session's runner has stopped (`invalid_transition`)",
            body = ErrorBody),
        (status = 422, description = "A parameter is out of range, of the wrong type or \
                                      unknown (`invalid_parameter`, `unknown_parameter`), no \
                                      such material (`unknown_material`, field `material`), \
                                      the body is not an object, or `particle_spacing` changed \
                                      (`needs_reset`); `field` names it", body = ErrorBody)
    )
)]
pub async fn patch_params(
    State(state): State<AppState>,
    Path(id): Path<String>,
    JsonBody(overrides): JsonBody<Value>,
) -> Result<Json<Snapshot>, ApiError> {
    let session = state.manager.get(&id)?;
    Ok(Json(set_params(&session, &overrides).await?))
}

/// `PATCH /api/v1/sessions/{id}/options`.
#[utoipa::path(
    patch,
    path = "/api/v1/sessions/{id}/options",
    tag = "sessions",
    summary = "Change how a session runs",
    description = "Pace (`realtime` or `max`), `publish_every` and `max_steps`, from the next \
                   step on. Fields left out keep their value. Reaching a lowered `max_steps` \
                   finishes a running session.",
    params(("id" = String, Path, description = "Session id", example = "s1")),
    request_body(content = SetOptions, description = "The options to change"),
    responses(
        (status = 200, description = "The session with its new options", body = Snapshot),
        (status = 404, description = "No session with that id (`not_found`)", body = ErrorBody),
        (status = 409, description = "The session's runner has stopped (`invalid_transition`)",
            body = ErrorBody),
        (status = 422, description = "An unknown field or a wrong value (`invalid_body`, \
                                      `invalid_parameter`); `field` names it", body = ErrorBody)
    )
)]
pub async fn set_options(
    State(state): State<AppState>,
    Path(id): Path<String>,
    JsonBody(body): JsonBody<SetOptions>,
) -> Result<Json<Snapshot>, ApiError> {
    let session = state.manager.get(&id)?;
    let current = session.snapshot().options;
    let options = RunOptions {
        pace: body.pace.unwrap_or(current.pace),
        publish_every: check_publish_every(body.publish_every.unwrap_or(current.publish_every))?,
        max_steps: body.max_steps.unwrap_or(current.max_steps),
        loop_when_settled: body.loop_when_settled.unwrap_or(current.loop_when_settled),
    };
    Ok(Json(
        session
            .ask(|reply| Command::SetOptions(options, reply))
            .await?,
    ))
}

/// `POST /api/v1/sessions/{id}/pause`.
#[utoipa::path(
    post,
    path = "/api/v1/sessions/{id}/pause",
    tag = "sessions",
    summary = "Pause a session",
    description = "A running session stops stepping until resumed (or stepped by hand). The body, if any, is ignored.",
    params(("id" = String, Path, description = "Session id", example = "s1")),
    responses(
        (status = 200, description = "The paused session", body = Snapshot),
        (status = 404, description = "No session with that id (`not_found`)", body = ErrorBody),
        (status = 409, description = "The session is not running (`invalid_transition`)", body = ErrorBody)
    )
)]
pub async fn pause(
    State(state): State<AppState>,
    Path(id): Path<String>,
    _body: UnreadBody,
) -> Result<Json<Snapshot>, ApiError> {
    let session = state.manager.get(&id)?;
    Ok(Json(session.ask(Command::Pause).await?))
}

/// `POST /api/v1/sessions/{id}/resume`.
#[utoipa::path(
    post,
    path = "/api/v1/sessions/{id}/resume",
    tag = "sessions",
    summary = "Resume a session",
    description = "A paused session steps again; realtime pace restarts its clock. The body, if any, is ignored.",
    params(("id" = String, Path, description = "Session id", example = "s1")),
    responses(
        (status = 200, description = "The running session", body = Snapshot),
        (status = 404, description = "No session with that id (`not_found`)", body = ErrorBody),
        (status = 409, description = "The session is not paused (`invalid_transition`)", body = ErrorBody)
    )
)]
pub async fn resume(
    State(state): State<AppState>,
    Path(id): Path<String>,
    _body: UnreadBody,
) -> Result<Json<Snapshot>, ApiError> {
    let session = state.manager.get(&id)?;
    Ok(Json(session.ask(Command::Resume).await?))
}

/// `POST /api/v1/sessions/{id}/step` {count}: exactly `count` steps of a paused session.
#[utoipa::path(
    post,
    path = "/api/v1/sessions/{id}/step",
    tag = "sessions",
    summary = "Step a paused session",
    description = "Exactly `count` steps, now, after which the session is still paused (or \
                   failed, when the world diverged). An empty body is one step. The steps run \
                   one at a time with every other command served between them (a PATCH, a \
                   pause, a delete takes effect after the current step). The answer comes when \
                   the batch is done (200), or after 2 s with the batch going on (202): its \
                   progress is the session's `batch` (`count`, `steps_left`; null when done). \
                   Resume, reset or delete end a batch early.",
    params(("id" = String, Path, description = "Session id", example = "s1")),
    request_body(content = StepSession, description = "How many steps"),
    responses(
        (status = 200, description = "The session after the steps", body = Snapshot),
        (status = 202, description = "The session 2 s into a batch that goes on: `batch` says \
                                      how far it is", body = Snapshot),
        (status = 404, description = "No session with that id (`not_found`)", body = ErrorBody),
        (status = 409, description = "The session is not paused, a batch is running already, \
                                      or its runner has stopped (`invalid_transition`)",
            body = ErrorBody),
        (status = 422, description = "`count` is out of [1, 10000] (`invalid_parameter`) or \
                                      the body has other fields (`invalid_body`)",
            body = ErrorBody)
    )
)]
pub async fn step(
    State(state): State<AppState>,
    Path(id): Path<String>,
    JsonBody(body): JsonBody<StepSession>,
) -> Result<(StatusCode, Json<Snapshot>), ApiError> {
    if !(1..=MAX_STEP_COUNT).contains(&body.count) {
        return Err(ApiError::out_of_range(
            "count",
            body.count,
            &format!("[1, {MAX_STEP_COUNT}]"),
        ));
    }
    let session = state.manager.get(&id)?;
    let snapshot = session
        .ask(|reply| Command::Step(body.count, reply))
        .await?;
    let status = if snapshot.batch.is_some() {
        StatusCode::ACCEPTED
    } else {
        StatusCode::OK
    };
    Ok((status, Json(snapshot)))
}

/// `POST /api/v1/sessions/{id}/reset`, optionally with a new scene and params.
#[utoipa::path(
    post,
    path = "/api/v1/sessions/{id}/reset",
    tag = "sessions",
    summary = "Reset a session",
    description = "Rebuilds the world at step 0, from its own scene and parameters or from \
                   those given. A finished or failed session runs again; a paused one stays \
                   paused.",
    params(("id" = String, Path, description = "Session id", example = "s1")),
    request_body(content = ResetSession,
        description = "A new scene and/or parameters; empty for the session's own"),
    responses(
        (status = 200, description = "The rebuilt session", body = Snapshot),
        (status = 404, description = "No session with that id (`not_found`)", body = ErrorBody),
        (status = 409, description = "The session's runner has stopped (`invalid_transition`)",
            body = ErrorBody),
        (status = 422, description = "A field is wrong (`invalid_body`), a parameter is out of \
                                      range or unknown (`invalid_parameter`, \
                                      `unknown_parameter`), no such material \
                                      (`unknown_material`, field `material`), the scene is \
                                      invalid (`invalid_scene`) or no such preset \
                                      (`unknown_preset`); `field` names it", body = ErrorBody),
        (status = 429, description = "The new scene has more particles than this session may \
                                      (`limit_reached`)", body = ErrorBody)
    )
)]
pub async fn reset(
    State(state): State<AppState>,
    Path(id): Path<String>,
    JsonBody(body): JsonBody<ResetSession>,
) -> Result<Json<Snapshot>, ApiError> {
    let session = state.manager.get(&id)?;
    if body.particles.is_some() && body.scene.is_none() {
        return Err(ApiError::invalid_body(
            "particles needs a scene: give the preset to fill, e.g. {\"scene\": \"dam_break\", \"particles\": 32000}",
        )
        .with_field("particles"));
    }
    let manager = state.manager.clone();
    let runner = session.clone();
    // Resolving the scene and rebuilding the world: off the async workers (the runner
    // builds it; this thread waits for its answer).
    let (snapshot, new_scene) = tokio::task::spawn_blocking(move || {
        let replacement = if body.scene.is_some() || body.params.is_some() {
            let (scene, base) = match &body.scene {
                Some(spec) => resolve_scene(Some(spec), body.particles)?,
                None => (
                    runner
                        .scene
                        .lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .clone(),
                    runner.snapshot().params,
                ),
            };
            let params = match &body.params {
                Some(overrides) => overrides::apply(&base, overrides)?,
                None => base,
            };
            Some((scene, params))
        } else {
            None
        };
        let new_scene = replacement.as_ref().map(|(scene, _)| scene.clone());
        manager
            .reset(&runner, replacement)
            .map(|snapshot| (snapshot, new_scene))
    })
    .await??;
    // The runner accepted it: new viewers' hello shows the new container.
    if let Some(scene) = new_scene {
        *session.scene.lock().unwrap_or_else(|p| p.into_inner()) = scene;
    }
    Ok(Json(snapshot))
}

/// `GET /healthz`.
#[utoipa::path(
    get,
    path = "/healthz",
    tag = "meta",
    summary = "Health check",
    description = "`ok` while the server serves; also at `/api/v1/healthz`.",
    responses((status = 200, description = "The server is up", body = String,
        content_type = "text/plain", example = "ok"))
)]
pub async fn healthz() -> &'static str {
    "ok"
}
