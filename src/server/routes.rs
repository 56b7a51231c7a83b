//! The REST routes under `/api/v1`.

use std::sync::Arc;

use axum::extract::{FromRequest, Path, Request, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::de::DeserializeOwned;
use serde::Deserialize;
use serde_json::Value;

use super::error::ApiError;
use super::session::{Command, Pace, RunOptions, Session, Snapshot};
use super::AppState;
use crate::overrides;
use crate::sim::{Preset, Scene, SimParams};

/// A JSON body whose every failure is an [`ApiError`]: 413 too large, 400 not JSON, 422 the
/// wrong fields.
pub struct JsonBody<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned> FromRequest<S> for JsonBody<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, ApiError> {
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
        let bytes = if bytes.is_empty() {
            &b"{}"[..]
        } else {
            &bytes[..]
        };
        parse(bytes).map(JsonBody)
    }
}

fn parse<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    let value: Value =
        serde_json::from_slice(bytes).map_err(|e| ApiError::bad_json(format!("not JSON: {e}")))?;
    serde_json::from_value(value).map_err(|e| {
        let message = e.to_string();
        let field = message.split('`').nth(1).map(str::to_string);
        let mut error = ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid_body", message);
        error.field = field;
        error
    })
}

/// `POST /sessions` body.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CreateSession {
    /// A preset name or an inline scene document. Default "honey_drop".
    #[serde(default)]
    pub scene: Option<Value>,
    /// Particle count for a preset.
    #[serde(default)]
    pub particles: Option<usize>,
    /// Any subset of the parameters, over the preset's (Table 1 for an inline scene).
    #[serde(default)]
    pub params: Option<Value>,
    /// Realtime (default) or max.
    #[serde(default)]
    pub pace: Pace,
    /// Publish every k steps. Default 1, range [1, 1000].
    #[serde(default)]
    pub publish_every: Option<u32>,
    /// Stop after this many steps.
    #[serde(default)]
    pub max_steps: Option<u64>,
}

/// `POST /sessions/{id}/reset` body: all optional; the session's own scene and params by default.
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ResetSession {
    /// A preset name or an inline scene.
    #[serde(default)]
    pub scene: Option<Value>,
    /// Particle count for a preset.
    #[serde(default)]
    pub particles: Option<usize>,
    /// Parameters over the new scene's (or the session's current ones).
    #[serde(default)]
    pub params: Option<Value>,
}

/// `POST /sessions/{id}/step` body.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepSession {
    /// Steps to take, [1, 10000]. Default 1.
    #[serde(default = "one")]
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

/// Refuses a mutating request without the configured token.
fn authorize(state: &AppState, headers: &HeaderMap) -> Result<(), ApiError> {
    let Some(token) = &state.config.token else {
        return Ok(());
    };
    let given = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "));
    if given == Some(token.as_str()) {
        Ok(())
    } else {
        Err(ApiError::new(
            StatusCode::UNAUTHORIZED,
            "unauthorized",
            "this server requires Authorization: Bearer <token>",
        ))
    }
}

/// `POST /api/v1/sessions`.
pub async fn create(
    State(state): State<AppState>,
    headers: HeaderMap,
    JsonBody(body): JsonBody<CreateSession>,
) -> Result<Response, ApiError> {
    authorize(&state, &headers)?;
    let (scene, base) = resolve_scene(body.scene.as_ref(), body.particles)?;
    let params = match &body.params {
        Some(overrides) => overrides::apply(&base, overrides)?,
        None => base,
    };
    let publish_every = body.publish_every.unwrap_or(1);
    if !(1..=1000).contains(&publish_every) {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_parameter",
            format!("publish_every = {publish_every} is out of range: allowed [1, 1000]"),
        )
        .with_field("publish_every"));
    }
    let options = RunOptions {
        pace: body.pace,
        publish_every,
        max_steps: body.max_steps,
    };
    let manager = state.manager.clone();
    // Building a world fills its blocks: off the async workers.
    let session = tokio::task::spawn_blocking(move || manager.create(scene, params, options))
        .await
        .map_err(|_| ApiError::conflict("the session could not be built"))??;
    let snapshot = session.snapshot();
    let location = format!("/api/v1/sessions/{}", snapshot.id);
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        Json(snapshot),
    )
        .into_response())
}

/// `GET /api/v1/sessions`.
pub async fn list(State(state): State<AppState>) -> Json<Vec<Snapshot>> {
    Json(state.manager.all().iter().map(|s| s.snapshot()).collect())
}

/// `GET /api/v1/sessions/{id}`.
pub async fn get(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Snapshot>, ApiError> {
    Ok(Json(state.manager.get(&id)?.snapshot()))
}

/// `DELETE /api/v1/sessions/{id}`: stops the runner; viewers get a close frame.
pub async fn delete(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Result<StatusCode, ApiError> {
    authorize(&state, &headers)?;
    let session = state.manager.remove(&id)?;
    stop(session).await;
    Ok(StatusCode::NO_CONTENT)
}

/// Stops a session's runner off the async workers.
pub async fn stop(session: Arc<Session>) {
    let _ = tokio::task::spawn_blocking(move || session.stop()).await;
}

/// `PATCH /api/v1/sessions/{id}/params`: any subset, validated, applied at the next step.
pub async fn patch_params(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
    JsonBody(overrides): JsonBody<Value>,
) -> Result<Json<Snapshot>, ApiError> {
    authorize(&state, &headers)?;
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

/// `POST /api/v1/sessions/{id}/pause`.
pub async fn pause(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Result<Json<Snapshot>, ApiError> {
    authorize(&state, &headers)?;
    let session = state.manager.get(&id)?;
    Ok(Json(session.ask(Command::Pause).await?))
}

/// `POST /api/v1/sessions/{id}/resume`.
pub async fn resume(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Result<Json<Snapshot>, ApiError> {
    authorize(&state, &headers)?;
    let session = state.manager.get(&id)?;
    Ok(Json(session.ask(Command::Resume).await?))
}

/// `POST /api/v1/sessions/{id}/step` {count}: exactly `count` steps of a paused session.
pub async fn step(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
    JsonBody(body): JsonBody<StepSession>,
) -> Result<Json<Snapshot>, ApiError> {
    authorize(&state, &headers)?;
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
    Ok(Json(
        session
            .ask(|reply| Command::Step(body.count, reply))
            .await?,
    ))
}

/// `POST /api/v1/sessions/{id}/reset`, optionally with a new scene and params.
pub async fn reset(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
    JsonBody(body): JsonBody<ResetSession>,
) -> Result<Json<Snapshot>, ApiError> {
    authorize(&state, &headers)?;
    let session = state.manager.get(&id)?;
    let replacement = if body.scene.is_some() || body.params.is_some() || body.particles.is_some() {
        let (scene, base) = match &body.scene {
            Some(spec) => resolve_scene(Some(spec), body.particles)?,
            None => (
                session
                    .scene
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .clone(),
                session.snapshot().params,
            ),
        };
        let params = match &body.params {
            Some(overrides) => overrides::apply(&base, overrides)?,
            None => base,
        };
        *session.scene.lock().unwrap_or_else(|p| p.into_inner()) = scene.clone();
        Some((scene, params))
    } else {
        None
    };
    Ok(Json(
        session
            .ask(|reply| Command::Reset(replacement, reply))
            .await?,
    ))
}

/// `GET /healthz`.
pub async fn healthz() -> &'static str {
    "ok"
}
