//! The REST routes under `/api/v1`.

use std::sync::Arc;

use axum::extract::{FromRequest, Path, Request, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::de::DeserializeOwned;
use serde::Deserialize;
use serde_json::Value;
use utoipa::ToSchema;

use super::error::{ApiError, ErrorBody};
use super::session::{Command, Pace, RunOptions, Session, Snapshot};
use super::AppState;
use pbf_proto::overrides;
use pbf_sim::{Preset, Scene, SimParams};

/// A JSON body whose every failure is an [`ApiError`]: 413 too large, 400 not JSON, 422 the
/// wrong fields.
pub struct JsonBody<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned> FromRequest<S> for JsonBody<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, ApiError> {
        // A body must say it is JSON: a browser page of another site can send text/plain
        // without asking the server first (a "simple" request), never application/json.
        let declared_json = req
            .headers()
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .map(|v| {
                v.split(';')
                    .next()
                    .unwrap_or_default()
                    .trim()
                    .to_ascii_lowercase()
            })
            .is_some_and(|t| t == "application/json" || t.ends_with("+json"));
        let bytes = axum::body::Bytes::from_request(req, state)
            .await
            .map_err(|e| {
                if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
                    ApiError::new(
                        StatusCode::PAYLOAD_TOO_LARGE,
                        "body_too_large",
                        "the request body is larger than the limit (--max-body-bytes)",
                    )
                } else {
                    ApiError::bad_json(e.body_text())
                }
            })?;
        if bytes.is_empty() {
            return parse(b"{}").map(JsonBody);
        }
        if !declared_json {
            return Err(ApiError::new(
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "unsupported_media_type",
                "a request body must be JSON with Content-Type: application/json",
            ));
        }
        parse(&bytes).map(JsonBody)
    }
}

/// `8262.0` as `8262`: JSON Schema calls a number with no fraction an integer, and clients
/// (JavaScript's, Python's `json` of a float) send one so; serde would refuse it for an
/// integer field. Floats are read from integers anyway, so nothing else changes.
fn integral_floats_as_integers(value: Value) -> Value {
    match value {
        Value::Number(n) if n.is_f64() => {
            let f = n.as_f64().unwrap_or(f64::NAN);
            // Below 2^53 every integer is exact in an f64.
            if f.fract() == 0.0 && f.abs() < 9_007_199_254_740_992.0 {
                Value::from(f as i64)
            } else {
                Value::Number(n)
            }
        }
        Value::Array(items) => {
            Value::Array(items.into_iter().map(integral_floats_as_integers).collect())
        }
        Value::Object(map) => Value::Object(
            map.into_iter()
                .map(|(k, v)| (k, integral_floats_as_integers(v)))
                .collect(),
        ),
        other => other,
    }
}

fn parse<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    let value: Value =
        serde_json::from_slice(bytes).map_err(|e| ApiError::bad_json(format!("not JSON: {e}")))?;
    let value = integral_floats_as_integers(value);
    // serde reads a struct from an array too (its fields in order): every body is an object.
    if !value.is_object() {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_body",
            "the body must be a JSON object",
        ));
    }
    // The path tells which field was wrong even when serde's message does not name it (an
    // unknown enum variant names only the value).
    serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner().to_string();
        let field = match inner.strip_prefix("unknown field `") {
            // An unknown field is reported at its parent; name the field itself.
            Some(rest) => rest.split('`').next().map(str::to_string),
            None if path != "." => Some(path),
            None => None,
        };
        let mut error = ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid_body", inner);
        error.field = field;
        error
    })
}

/// `POST /sessions` body.
#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateSession {
    /// A preset name or an inline scene document. Default "honey_drop".
    #[serde(default)]
    #[schema(schema_with = super::openapi::scene_spec)]
    pub scene: Option<Value>,
    /// Particle count for a preset, [1, 100000000] (the server's `--max-particles` bounds it
    /// further).
    #[serde(default)]
    #[schema(minimum = 1, maximum = 100_000_000)]
    pub particles: Option<usize>,
    /// Any subset of the parameters, over the preset's (Table 1 for an inline scene),
    /// optionally with `material` (applied first; the other fields override it).
    #[serde(default)]
    #[schema(schema_with = super::openapi::params_document_ref)]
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
    pub record: Option<super::recordings::StartRecording>,
}

/// `POST /sessions/{id}/reset` body: all optional; the session's own scene and params by default.
#[derive(Deserialize, Default, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ResetSession {
    /// A preset name or an inline scene.
    #[serde(default)]
    #[schema(schema_with = super::openapi::scene_spec)]
    pub scene: Option<Value>,
    /// Particle count for a preset, [1, 100000000].
    #[serde(default)]
    #[schema(minimum = 1, maximum = 100_000_000)]
    pub particles: Option<usize>,
    /// Parameters over the new scene's (or the session's current ones), optionally with
    /// `material` (applied first; the other fields override it).
    #[serde(default)]
    #[schema(schema_with = super::openapi::params_document_ref)]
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
    Err(ApiError::new(
        StatusCode::UNPROCESSABLE_ENTITY,
        "invalid_parameter",
        format!("publish_every = {publish_every} is out of range: allowed [1, 1000]"),
    )
    .with_field("publish_every"))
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
                return Err(ApiError::new(
                    StatusCode::UNPROCESSABLE_ENTITY,
                    "invalid_body",
                    "particles applies to presets only; an inline scene says its own blocks",
                )
                .with_field("particles"));
            }
            let scene: Scene = serde_json::from_value(document.clone()).map_err(|e| {
                ApiError::new(
                    StatusCode::UNPROCESSABLE_ENTITY,
                    "invalid_scene",
                    format!("scene: {e}"),
                )
                .with_field("scene")
            })?;
            Ok((scene, SimParams::default()))
        }
        Some(_) => Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_scene",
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
        (status = 400, description = "The body is not JSON (`malformed_json`)", body = ErrorBody),
        (status = 409, description = "The world could not be built: its builder task failed \
                                      (`invalid_transition`)", body = ErrorBody),
        (status = 413, description = "The body is larger than `--max-body-bytes` \
                                      (`body_too_large`)", body = ErrorBody),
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
        .map(|r| super::recordings::RecordingPlan::check(&state, r))
        .transpose()
        .map_err(|e| {
            let field = e.field.clone().map(|f| format!("record.{f}"));
            ApiError { field, ..e }
        })?;
    let manager = state.manager.clone();
    let paused = plan.is_some();
    // Resolving the scene and building its world fill blocks: off the async workers.
    let (scene, particles, overrides) = (body.scene, body.particles, body.params);
    let session = tokio::task::spawn_blocking(move || {
        let (scene, base) = resolve_scene(scene.as_ref(), particles)?;
        let params = match &overrides {
            Some(overrides) => overrides::apply(&base, overrides)?,
            None => base,
        };
        manager.create_with(scene, params, options, paused)
    })
    .await
    .map_err(ApiError::joined)??;
    let snapshot = match plan {
        None => session.snapshot(),
        // Paused at step 0 until the recording is in place, so step 0 is its first frame.
        Some(plan) => match super::recordings::start_on(&state, &session, plan).await {
            Ok(_) => session.ask(Command::Resume).await?,
            Err(e) => {
                if let Ok(session) = state.manager.remove(&session.id) {
                    stop(session).await;
                }
                return Err(e);
            }
        },
    };
    let location = format!("/api/v1/sessions/{}", snapshot.id);
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        Json(snapshot),
    )
        .into_response())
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
) -> Result<StatusCode, ApiError> {
    let session = state.manager.remove(&id)?;
    stop(session).await;
    Ok(StatusCode::NO_CONTENT)
}

/// Stops a session's runner off the async workers.
pub async fn stop(session: Arc<Session>) {
    let _ = tokio::task::spawn_blocking(move || session.stop()).await;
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
        (status = 400, description = "The body is not JSON (`malformed_json`)", body = ErrorBody),
        (status = 404, description = "No session with that id (`not_found`)", body = ErrorBody),
        (status = 409, description = "The session's runner has stopped (`invalid_transition`)",
            body = ErrorBody),
        (status = 413, description = "The body is larger than `--max-body-bytes` \
                                      (`body_too_large`)", body = ErrorBody),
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
    let current = session.snapshot().params;
    let params = overrides::apply(&current, &overrides)?;
    if params.particle_spacing != current.particle_spacing {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "needs_reset",
            format!(
                "particle_spacing fixes the particles and cannot change on a running session: \
                 POST /api/v1/sessions/{id}/reset with the new params"
            ),
        )
        .with_field("particle_spacing"));
    }
    Ok(Json(
        session
            .ask(|reply| Command::SetParams(params, reply))
            .await?,
    ))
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
        (status = 400, description = "The body is not JSON (`bad_json`)", body = ErrorBody),
        (status = 404, description = "No session with that id (`not_found`)", body = ErrorBody),
        (status = 409, description = "The session's runner has stopped (`invalid_transition`)",
            body = ErrorBody),
        (status = 413, description = "The body is larger than `--max-body-bytes` \
                                      (`body_too_large`)", body = ErrorBody),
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
        (status = 400, description = "The body is not JSON (`malformed_json`)", body = ErrorBody),
        (status = 404, description = "No session with that id (`not_found`)", body = ErrorBody),
        (status = 409, description = "The session is not paused, a batch is running already, \
                                      or its runner has stopped (`invalid_transition`)",
            body = ErrorBody),
        (status = 413, description = "The body is larger than `--max-body-bytes` \
                                      (`body_too_large`)", body = ErrorBody),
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
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_parameter",
            format!(
                "count = {} is out of range: allowed [1, {MAX_STEP_COUNT}]",
                body.count
            ),
        )
        .with_field("count"));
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
        (status = 400, description = "The body is not JSON (`malformed_json`)", body = ErrorBody),
        (status = 404, description = "No session with that id (`not_found`)", body = ErrorBody),
        (status = 409, description = "The session's runner has stopped (`invalid_transition`)",
            body = ErrorBody),
        (status = 413, description = "The body is larger than `--max-body-bytes` \
                                      (`body_too_large`)", body = ErrorBody),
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
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_body",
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
    .await
    .map_err(ApiError::joined)??;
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
