//! The OpenAPI 3.1 document of the REST API, served at `GET /api/v1/openapi.json` and committed
//! as `proto/openapi.json`. This file only assembles it: the list of operations, the
//! responses every operation shares, the security schemes and the embedded JSON Schemas; the
//! schema helpers the types point at are in `schemas.rs`.
//!
//! It is generated from the code, so it cannot drift: every handler (`sessions.rs`,
//! `recordings.rs`, `replays.rs`, `surface.rs`, `presets.rs`, `materials.rs`) carries a
//! `#[utoipa::path]` attribute (method, path, body, the statuses only it answers), and the
//! server's own types (`Snapshot`, `RunOptions`, the request bodies, `ErrorBody` with its
//! `ErrorCode`) derive `utoipa::ToSchema`. `tests/openapi.rs` compares the served document
//! with the committed one; regenerate the file with
//! `cargo run --release --example openapi > proto/openapi.json`.
//!
//! # The solver's types
//!
//! `pbf_sim` depends on nothing but std, glam, rayon and serde (`tests/tidy.rs`), so no sim
//! type derives `ToSchema`. Instead:
//! - `SimParams` and `Scene` (with its `Point`, `Container`, `FluidBlock` and `Emitter`) are the
//!   normative JSON Schemas `proto/params.schema.json` and `proto/scene.schema.json`, embedded
//!   as components when the document is built: their `$defs` become components of their own and
//!   `#/$defs/X` references become `#/components/schemas/X`. Those files are what
//!   `tests/scene_schema.rs` checks against serde, so the document says what they say.
//! - A parameter document in a request (`POST /sessions` `params`, reset `params`, the PATCH
//!   of params) is `SimParams` plus `material` (see `pbf_proto::overrides`): the
//!   `ParamsDocument` component, built by `schemas::params_document` from the embedded
//!   `SimParams` with a `material` property whose enum is `Material::ALL`'s names. `material`
//!   is not a `SimParams` field, so it stays out of `proto/params.schema.json`.
//! - `StepStats` (with `StageTimes` and `WorldStatus`) has no JSON Schema; it is mirrored in
//!   `schemas::sim`, field for field, and `tests/openapi.rs` checks real serialized statistics
//!   (a running and a diverged world) against the mirror, so a field added to the solver's
//!   statistics and not there fails a test.
//! - The stream (`GET /api/v1/sessions/{id}/stream`, a WebSocket upgrade in `stream.rs`) and the
//!   health check's second mount are described by doc-only functions here.

use std::sync::OnceLock;

use axum::Json;
use serde_json::{Map, Value};
use utoipa::openapi::path::Operation;
use utoipa::openapi::security::{
    ApiKey, ApiKeyValue, HttpAuthScheme, HttpBuilder, SecurityRequirement, SecurityScheme,
};
use utoipa::openapi::{Content, Ref, RefOr, Required, Response};
use utoipa::{Modify, OpenApi};

use super::error::ErrorBody;
use super::schemas::{self, PARAMS_DOCUMENT};
use super::{materials, presets, recordings, replays, sessions, surface};

/// The normative parameter schema, embedded as the `SimParams` component.
const PARAMS_SCHEMA: &str = include_str!("../../proto/params.schema.json");
/// The normative scene schema, embedded as the `Scene` component (its `$defs` beside it).
const SCENE_SCHEMA: &str = include_str!("../../proto/scene.schema.json");

#[derive(OpenApi)]
#[openapi(
    info(
        title = "pbf-server",
        version = env!("CARGO_PKG_VERSION"),
        description = "Position Based Fluids simulation sessions: create one, steer it over \
                       REST, watch its particles over a WebSocket (proto/PROTOCOL.md). Every \
                       error the API answers is an `ErrorBody` (the framework's own rejections \
                       of a malformed WebSocket upgrade are plain text). The `bearer` security \
                       applies only when the server runs with `--token`; reads need it too \
                       unless the server runs with `--public-read`; the health check and this \
                       document never do. Every route refuses a host not in `--allowed-host` \
                       and a cross-site origin not in `--cors-origin` (403).",
        license(name = "MIT OR Apache-2.0")
    ),
    paths(
        sessions::create,
        sessions::list,
        sessions::get,
        sessions::delete,
        sessions::patch_params,
        sessions::set_options,
        sessions::pause,
        sessions::resume,
        sessions::step,
        sessions::reset,
        surface::surface,
        presets::list,
        materials::list,
        recordings::start,
        recordings::stop,
        recordings::list,
        recordings::download,
        recordings::delete,
        replays::create_replay,
        replays::seek,
        replays::patch_replay,
        stream,
        foxglove,
        api_healthz,
        serve,
        sessions::healthz
    ),
    components(schemas(ErrorBody)),
    modifiers(&Security, &SharedResponses),
    tags(
        (name = "sessions", description = "Simulation sessions: create, read, steer, delete."),
        (name = "recordings", description = "Recording sessions to MCAP, and the data \
                                             directory's files."),
        (name = "replays", description = "Recordings played back as sessions: seek, speed, \
                                          loop."),
        (name = "stream", description = "The WebSocket of one viewer (proto/PROTOCOL.md)."),
        (name = "meta", description = "Health and this document.")
    )
)]
struct ApiDoc;

/// Adds the security schemes the operations name.
struct Security;

impl Modify for Security {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(
                HttpBuilder::new()
                    .scheme(HttpAuthScheme::Bearer)
                    .description(Some(
                        "`Authorization: Bearer <token>`, required by every route but the \
                         health check and this document when the server runs with `--token` \
                         (`PBF_TOKEN`); with `--public-read`, by the mutating routes only",
                    ))
                    .build(),
            ),
        );
        components.add_security_scheme(
            "token_query",
            SecurityScheme::ApiKey(ApiKey::Query(ApiKeyValue::with_description(
                "token",
                "the same token as `?token=`, on GET routes (a WebSocket or a download link \
                 cannot set headers)",
            ))),
        );
    }
}

/// The routes that never need the token.
const OPEN_PATHS: [&str; 3] = ["/healthz", "/api/v1/healthz", "/api/v1/openapi.json"];

/// What the guard (`guard.rs`) and the body reader (`extract::JsonBody`) answer for every
/// operation, written once here instead of on every handler:
/// - 403 for a host or an origin that is not allowed (every route);
/// - security and 401 on every route but [`OPEN_PATHS`] (GETs may give the token as
///   `?token=`);
/// - for an operation with a body: 400 not JSON, 413 too large, 415 not declared JSON, and
///   the body is not required (an empty one is `{}`; utoipa marks a body required unless its
///   type is an `Option`, and an `Option` would document a JSON `null`, which is refused).
///
/// A status a handler documents itself keeps its own description.
struct SharedResponses;

impl Modify for SharedResponses {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        for (path, item) in openapi.paths.paths.iter_mut() {
            let open = OPEN_PATHS.contains(&path.as_str());
            if let Some(get) = item.get.as_mut() {
                share_responses(get, true, open);
            }
            let others = [
                &mut item.put,
                &mut item.post,
                &mut item.delete,
                &mut item.options,
                &mut item.head,
                &mut item.patch,
                &mut item.trace,
            ];
            for operation in others.into_iter().flatten() {
                share_responses(operation, false, open);
            }
        }
    }
}

/// Adds [`SharedResponses`] to one operation; `get` lets it take the token from the query.
fn share_responses(operation: &mut Operation, get: bool, open: bool) {
    let responses = &mut operation.responses.responses;
    let mut add = |status: &str, description: &str| {
        let error = Response::builder()
            .description(description)
            .content(
                "application/json",
                Content::new(Some(Ref::from_schema_name("ErrorBody"))),
            )
            .build();
        responses
            .entry(status.to_string())
            .or_insert(RefOr::T(error));
    };
    add(
        "403",
        "The request names a host that is not one of `--allowed-host` \
         (`host_not_allowed`), or comes from a page of another origin than the server's own \
         and `--cors-origin` (`origin_not_allowed`)",
    );
    if !open {
        add(
            "401",
            "The server runs with `--token` and the request did not carry it \
             (`unauthorized`): `Authorization: Bearer <token>`, or `?token=` on a GET",
        );
    }
    if let Some(body) = operation.request_body.as_mut() {
        body.required = Some(Required::False);
        add("400", "The body is not JSON (`malformed_json`)");
        add(
            "413",
            "The body is larger than `--max-body-bytes` (`body_too_large`)",
        );
        add(
            "415",
            "A body came without `Content-Type: application/json` \
             (`unsupported_media_type`)",
        );
    }
    if !open {
        let mut security = vec![
            SecurityRequirement::default(),
            SecurityRequirement::new("bearer", Vec::<String>::new()),
        ];
        if get {
            security.push(SecurityRequirement::new(
                "token_query",
                Vec::<String>::new(),
            ));
        }
        operation.security = Some(security);
    }
}

/// The OpenAPI 3.1 document: what utoipa derives from the handlers (with the
/// [`SharedResponses`]), with the JSON Schemas of the parameters and the scene embedded as
/// components.
pub fn document() -> Value {
    let mut doc = serde_json::to_value(ApiDoc::openapi()).expect("an OpenAPI document is JSON");
    let schemas = doc
        .pointer_mut("/components/schemas")
        .and_then(Value::as_object_mut)
        .expect("the document has component schemas");
    embed(schemas, "SimParams", PARAMS_SCHEMA);
    embed(schemas, "Scene", SCENE_SCHEMA);
    let document = schemas::params_document(&schemas["SimParams"]);
    insert_new(schemas, PARAMS_DOCUMENT.to_string(), document);
    doc
}

/// `GET /api/v1/openapi.json`: the [`document`], built once.
#[utoipa::path(
    get,
    path = "/api/v1/openapi.json",
    tag = "meta",
    operation_id = "openapi",
    summary = "This document",
    description = "The OpenAPI 3.1 document of this API, generated from the handlers; the same \
                   as proto/openapi.json in the repository.",
    responses((status = 200, description = "The OpenAPI document", body = serde_json::Value))
)]
pub async fn serve() -> Json<&'static Value> {
    static DOCUMENT: OnceLock<Value> = OnceLock::new();
    Json(DOCUMENT.get_or_init(document))
}

/// Puts the JSON Schema `text` into `schemas` as `name`, its `$defs` as components of their own.
fn embed(schemas: &mut Map<String, Value>, name: &str, text: &str) {
    let mut schema: Value = serde_json::from_str(text)
        .unwrap_or_else(|e| panic!("the {name} JSON Schema in proto/ is not JSON: {e}"));
    let object = schema
        .as_object_mut()
        .unwrap_or_else(|| panic!("the {name} JSON Schema is not an object"));
    // The document's dialect (OpenAPI 3.1's, a superset of 2020-12) applies; with `$id` gone
    // nothing changes the base URI of the rewritten references.
    object.remove("$schema");
    object.remove("$id");
    if let Some(Value::Object(defs)) = object.remove("$defs") {
        for (def, mut def_schema) in defs {
            rewrite_refs(&mut def_schema);
            insert_new(schemas, def, def_schema);
        }
    }
    rewrite_refs(&mut schema);
    insert_new(schemas, name.to_string(), schema);
}

/// `#/$defs/X` becomes `#/components/schemas/X`, everywhere in `value`.
fn rewrite_refs(value: &mut Value) {
    match value {
        Value::Object(map) => {
            if let Some(Value::String(target)) = map.get_mut("$ref") {
                if let Some(def) = target.strip_prefix("#/$defs/") {
                    *target = format!("#/components/schemas/{def}");
                }
            }
            map.values_mut().for_each(rewrite_refs);
        }
        Value::Array(items) => items.iter_mut().for_each(rewrite_refs),
        _ => {}
    }
}

fn insert_new(schemas: &mut Map<String, Value>, name: String, schema: Value) {
    assert!(
        !schemas.contains_key(&name),
        "component {name:?} is defined twice (a derived schema and an embedded one)"
    );
    schemas.insert(name, schema);
}

/// `GET /api/v1/sessions/{id}/stream`, for the document only: the handler is
/// `stream::stream`.
#[utoipa::path(
    get,
    path = "/api/v1/sessions/{id}/stream",
    tag = "stream",
    operation_id = "stream",
    summary = "Watch a session (WebSocket)",
    description = "Upgrades to a WebSocket (subprotocol `pbf.v1`; send \
                   `Sec-WebSocket-Protocol: pbf.v1`). The server sends a JSON `hello` first, \
                   then the latest binary particle frames (a slow viewer skips frames; one \
                   that sends `{\"type\":\"ack\",\"frames\":N}` after drawing is paced, at \
                   most 2 frames unacknowledged), `stats` at most 10 times a second and `state` and `params` messages as they change; \
                   it closes with a close frame when the session is deleted or the server stops. \
                   Messages are specified in proto/PROTOCOL.md. The checks run in this order: \
                   the host and the origin (403), the token (401), the upgrade headers (400, \
                   426, plain text from the framework), the session (404), the encoding and \
                   the channel (422), the viewer limit (429). A viewer that takes no message \
                   for 10 s, or sends nothing (not even a pong to the stream's pings, every \
                   15 s) for 45 s, is dropped; messages from viewers are limited to 4 KiB.",
    params(
        ("id" = String, Path, description = "Session id", example = "s1"),
        ("encoding" = inline(Option<schemas::EncodingName>), Query,
            description = "Position encoding of the binary frames: `f32` (default) or `q16`",
            example = "q16"),
        ("channel" = inline(Option<schemas::ChannelName>), Query,
            description = "The per-particle channel after the positions (PROTOCOL.md 4.4): \
                           `speed` (m/s), `stretch` (tr(c) - 3 of the conformation model; 0 \
                           for a Newtonian fluid) or `none` (default)",
            example = "stretch"),
        ("speed" = Option<String>, Query,
            description = "`1` or `true` is `channel=speed` (the first spelling); any other \
                           value or none leaves it to `channel`",
            example = "1")
    ),
    responses(
        (status = 101, description = "Switching Protocols: the WebSocket is open",
            headers(("Sec-WebSocket-Protocol" = String,
                description = "`pbf.v1`, when the request asked for it"))),
        (status = 400, description = "Not a WebSocket upgrade (a missing or wrong Connection, \
                                      Upgrade, Sec-WebSocket-Key or Sec-WebSocket-Version \
                                      header) or an unreadable query string: plain text from \
                                      the framework, not an ErrorBody",
            body = String, content_type = "text/plain"),
        (status = 404, description = "No session with that id", body = ErrorBody),
        (status = 422, description = "`encoding` is neither `f32` nor `q16` (field `encoding`), \
                                      or `channel` names no channel or asks for `stretch` \
                                      with `speed=1` (field `channel`)",
            body = ErrorBody),
        (status = 426, description = "The connection cannot be upgraded (e.g. HTTP/1.0): plain \
                                      text from the framework, not an ErrorBody",
            body = String, content_type = "text/plain"),
        (status = 429, description = "The session has `--max-viewers` viewers already (field \
                                      `viewers`)",
            body = ErrorBody)
    )
)]
#[allow(dead_code)]
fn stream() {}

/// `GET /api/v1/foxglove`, for the document only: the handler is `foxglove::foxglove`.
#[utoipa::path(
    get,
    path = "/api/v1/foxglove",
    tag = "sessions",
    operation_id = "foxglove",
    summary = "Connect Foxglove (WebSocket)",
    description = "Upgrades to a WebSocket of the Foxglove protocol (ws-protocol; subprotocol \
                   `foxglove.sdk.v1` or `foxglove.websocket.v1`). The server sends \
                   `serverInfo` (capabilities `parameters`, `parametersSubscribe`), then \
                   advertises two channels per session, `/sessions/{id}/particles` \
                   (`foxglove.PointCloud`, protobuf) and `/sessions/{id}/stats` (JSON), as \
                   sessions come and go. Subscriptions get the latest message, never a \
                   backlog. Parameters are named `{session}.{field}`; `setParameters` is \
                   checked as `PATCH .../params` is, and a refusal comes back as a status \
                   message of level 2. The token, when the server has one, is needed even \
                   with `--public-read` (the endpoint changes parameters); `?token=` where the \
                   client cannot send headers. The checks run in this order: the host and the \
                   origin (403), the token (401), the upgrade headers (400, 426, plain text \
                   from the framework), the subprotocol (422), the client limit (429).",
    params(
        ("token" = Option<String>, Query,
            description = "The bearer token, for clients that cannot send headers")
    ),
    responses(
        (status = 101, description = "Switching Protocols: the WebSocket is open",
            headers(("Sec-WebSocket-Protocol" = String,
                description = "`foxglove.sdk.v1` or `foxglove.websocket.v1`"))),
        (status = 400, description = "Not a WebSocket upgrade (a missing or wrong Connection, \
                                      Upgrade, Sec-WebSocket-Key or Sec-WebSocket-Version \
                                      header): plain text from the framework, not an \
                                      ErrorBody",
            body = String, content_type = "text/plain"),
        (status = 422, description = "Neither Foxglove subprotocol was asked for (field \
                                      `Sec-WebSocket-Protocol`)", body = ErrorBody),
        (status = 426, description = "The connection cannot be upgraded (e.g. HTTP/1.0): plain \
                                      text from the framework, not an ErrorBody",
            body = String, content_type = "text/plain"),
        (status = 429, description = "`--max-foxglove-clients` are connected already (field \
                                      `foxglove_clients`)", body = ErrorBody)
    )
)]
#[allow(dead_code)]
fn foxglove() {}

/// `GET /api/v1/healthz`, for the document only: the handler is `sessions::healthz`, which also
/// answers `GET /healthz`.
#[utoipa::path(
    get,
    path = "/api/v1/healthz",
    tag = "meta",
    operation_id = "api_healthz",
    summary = "Health check",
    description = "`ok` while the server serves; the same as `GET /healthz`.",
    responses((status = 200, description = "The server is up", body = String,
        content_type = "text/plain", example = "ok"))
)]
#[allow(dead_code)]
fn api_healthz() {}
