//! The OpenAPI 3.1 document of the REST API, served at `GET /api/v1/openapi.json` and committed
//! as `proto/openapi.json`.
//!
//! It is generated from the code, so it cannot drift: every handler in `routes.rs` carries a
//! `#[utoipa::path]` attribute (method, path, body, every status it can answer), and the
//! server's own types (`Snapshot`, `RunOptions`, the request bodies, `ErrorBody`) derive
//! `utoipa::ToSchema`. `tests/openapi.rs` compares the served document with the committed one;
//! regenerate the file with `cargo run --release --example openapi > proto/openapi.json`.
//!
//! # The solver's types
//!
//! `src/sim` depends on nothing but std, glam, rayon and serde (`tests/tidy.rs`), so no sim type
//! derives `ToSchema`. Instead:
//! - `SimParams` and `Scene` (with its `Point`, `Container`, `FluidBlock` and `Emitter`) are the
//!   normative JSON Schemas `proto/params.schema.json` and `proto/scene.schema.json`, embedded
//!   as components when the document is built: their `$defs` become components of their own and
//!   `#/$defs/X` references become `#/components/schemas/X`. Those files are what
//!   `tests/scene_schema.rs` checks against serde, so the document says what they say.
//! - A parameter document in a request (`POST /sessions` `params`, reset `params`, the PATCH
//!   of params) is `SimParams` plus `material` (see `pbf_proto::overrides`): the `ParamsDocument`
//!   component, built here from the embedded `SimParams` with a `material` property whose enum
//!   is [`Material::ALL`]'s names. `material` is not a `SimParams` field, so it stays out of
//!   `proto/params.schema.json`.
//! - `StepStats` (with `StageTimes` and `WorldStatus`) has no JSON Schema; it is mirrored in
//!   `sim` below, field for field, and `tests/openapi.rs` checks real serialized statistics
//!   (a running and a diverged world) against the mirror, so a field added to the solver's
//!   statistics and not here fails a test.
//! - The stream (`GET /api/v1/sessions/{id}/stream`, a WebSocket upgrade in `stream.rs`) and the
//!   health check's second mount are described by doc-only functions here.

use std::sync::OnceLock;

use axum::Json;
use serde_json::{json, Map, Value};
use utoipa::openapi::schema::{ObjectBuilder, OneOfBuilder, Schema, Type};
use utoipa::openapi::security::{ApiKey, ApiKeyValue, HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa::openapi::{Ref, RefOr};
use utoipa::{Modify, OpenApi};

use super::error::ErrorBody;
use super::{materials, presets, recordings, routes, surface};
use pbf_proto::overrides::MATERIAL_KEY;
use pbf_proto::Encoding;
use pbf_sim::{Material, Preset};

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
        routes::create,
        routes::list,
        routes::get,
        routes::delete,
        routes::patch_params,
        routes::set_options,
        routes::pause,
        routes::resume,
        routes::step,
        routes::reset,
        surface::surface,
        presets::list,
        materials::list,
        recordings::start,
        recordings::stop,
        recordings::list,
        recordings::download,
        recordings::delete,
        recordings::create_replay,
        recordings::seek,
        recordings::patch_replay,
        stream,
        api_healthz,
        serve,
        routes::healthz
    ),
    components(schemas(ErrorBody)),
    modifiers(&Security),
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

/// The OpenAPI 3.1 document: what utoipa derives from the handlers, with the JSON Schemas of
/// the parameters and the scene embedded as components.
pub fn document() -> Value {
    let mut doc = serde_json::to_value(ApiDoc::openapi()).expect("an OpenAPI document is JSON");
    let schemas = doc
        .pointer_mut("/components/schemas")
        .and_then(Value::as_object_mut)
        .expect("the document has component schemas");
    embed(schemas, "SimParams", PARAMS_SCHEMA);
    embed(schemas, "Scene", SCENE_SCHEMA);
    let document = params_document(&schemas["SimParams"]);
    insert_new(schemas, PARAMS_DOCUMENT.to_string(), document);
    // Every JSON body is read by `routes::JsonBody`, which takes an empty body for `{}`: none
    // is required (utoipa marks a body required unless its type is an `Option`, and an
    // `Option` would document a JSON `null`, which is refused).
    let paths = doc.get_mut("paths").and_then(Value::as_object_mut);
    for (path, item) in paths.into_iter().flat_map(|p| p.iter_mut()) {
        let open = OPEN_PATHS.contains(&path.as_str());
        for (method, operation) in item.as_object_mut().into_iter().flat_map(|o| o.iter_mut()) {
            guarded(operation, method == "get", open);
        }
    }
    doc
}

/// The routes that never need the token.
const OPEN_PATHS: [&str; 3] = ["/healthz", "/api/v1/healthz", "/api/v1/openapi.json"];

/// What the guard (`guard.rs`) and the body reader (`routes::JsonBody`) add to every
/// operation, written once here instead of on every handler: 403 for a host or an origin
/// that is not allowed; security and 401 on every route but the open ones (GETs may give
/// the token as `?token=`); 415 for a body that is not declared JSON. A body is never
/// required: an empty one is `{}` (utoipa marks a body required unless its type is an
/// `Option`, and an `Option` would document a JSON `null`, which is refused).
fn guarded(operation: &mut Value, get: bool, open: bool) {
    let error = |description: &str| {
        json!({"description": description,
               "content": {"application/json": {"schema":
                   {"$ref": "#/components/schemas/ErrorBody"}}}})
    };
    let responses = &mut operation["responses"];
    responses["403"] = error(
        "The request names a host that is not one of `--allowed-host` \
         (`host_not_allowed`), or comes from a page of another origin than the server's own \
         and `--cors-origin` (`origin_not_allowed`)",
    );
    if !open {
        responses["401"] = error(
            "The server runs with `--token` and the request did not carry it \
             (`unauthorized`): `Authorization: Bearer <token>`, or `?token=` on a GET",
        );
        let mut security = vec![json!({}), json!({"bearer": []})];
        if get {
            security.push(json!({"token_query": []}));
        }
        operation["security"] = Value::Array(security);
    }
    if let Some(body) = operation.get_mut("requestBody") {
        body["required"] = Value::Bool(false);
        operation["responses"]["415"] = error(
            "A body came without `Content-Type: application/json` \
             (`unsupported_media_type`)",
        );
    }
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

/// The schema of a `SimParams` field: a reference to the embedded `proto/params.schema.json`.
/// Every field there is optional, so it describes a full set and any subset alike.
pub(crate) fn sim_params() -> Ref {
    Ref::from_schema_name("SimParams")
}

/// The component name of a parameter document in a request: `SimParams` plus `material`.
pub const PARAMS_DOCUMENT: &str = "ParamsDocument";

/// The schema of a parameter document in a request body: a reference to `ParamsDocument`.
pub(crate) fn params_document_ref() -> Ref {
    Ref::from_schema_name(PARAMS_DOCUMENT)
}

/// `ParamsDocument`: the embedded `SimParams` schema (closed, every field optional) with a
/// `material` property naming one of [`Material::ALL`].
fn params_document(sim_params: &Value) -> Value {
    let mut document = sim_params.clone();
    let names: Vec<&str> = Material::ALL.iter().map(|m| m.name()).collect();
    let list = Material::ALL
        .iter()
        .map(|m| {
            format!(
                "{} ({} kg/m³, {} Pa·s)",
                m.name(),
                m.rest_density(),
                m.viscosity()
            )
        })
        .collect::<Vec<_>>()
        .join(", ");
    document["title"] = Value::String(PARAMS_DOCUMENT.to_string());
    document["description"] = Value::String(format!(
        "Any subset of the parameters (SimParams, proto/params.schema.json), optionally with \
         `material`: a named fluid whose `rest_density` and `viscosity` are applied first, \
         over the base; every other field given overrides it, whatever the order of the keys. \
         Unknown fields are refused. Materials (GET /api/v1/materials): {list}."
    ));
    document["properties"][MATERIAL_KEY] = serde_json::json!({
        "type": "string",
        "enum": names,
        "description": "A material: sets `rest_density` (kg/m³) and `viscosity` (Pa·s) \
                        before the other fields of this document. An unknown name is refused \
                        with `unknown_material`.",
    });
    document
}

/// The schema of a scene spec in a request: a preset name (from [`Preset::ALL`]) or an inline
/// scene document (the embedded `proto/scene.schema.json`).
pub(crate) fn scene_spec() -> RefOr<Schema> {
    let presets = ObjectBuilder::new()
        .schema_type(Type::String)
        .enum_values(Some(Preset::ALL.iter().map(|p| p.name())))
        .description(Some("A preset's name"))
        .build();
    let one_of = OneOfBuilder::new()
        .item(presets)
        .item(Ref::from_schema_name("Scene"))
        .description(Some(
            "A preset name or an inline scene document (proto/scene.schema.json)",
        ))
        .build();
    RefOr::T(Schema::OneOf(one_of))
}

/// Doc-only mirrors of the solver's statistics, which have no JSON Schema of their own (see the
/// module docs). They are never built; `tests/openapi.rs` checks them against the real ones.
#[allow(dead_code)]
pub(crate) mod sim {
    use serde::Serialize;
    use utoipa::ToSchema;

    /// Wall-clock time of one step by stage, milliseconds (summed over its sub-steps).
    #[derive(Serialize, ToSchema)]
    pub(crate) struct StageTimes {
        /// Emission, external forces, prediction and the first boundary pass.
        prediction: f64,
        /// Bounding box, grid, counting sort, reordering and the neighbour lists.
        neighbour_search: f64,
        /// The `iterations` Jacobi passes of the density constraint.
        constraint_solve: f64,
        /// The implicit viscosity solve (0 when `viscosity` is 0).
        viscosity: f64,
        /// Velocity update, wall contact, vorticity confinement, XSPH and the statistics.
        velocity_and_post: f64,
    }

    /// Whether a world steps on.
    #[derive(Serialize, ToSchema)]
    #[serde(tag = "state", rename_all = "snake_case")]
    pub(crate) enum WorldStatus {
        /// Stepping normally.
        Running,
        /// A step produced a non-finite value or lost a particle; the world no longer steps.
        Diverged {
            /// What went wrong, for people.
            reason: String,
            /// The step during which it happened.
            step: u64,
        },
    }

    /// Statistics of the state after a step. A figure that is not a finite number (in a
    /// world that diverged) is `null`, as JSON has no NaN or infinity.
    #[derive(Serialize, ToSchema)]
    pub(crate) struct StepStats {
        /// Steps taken so far.
        step: u64,
        /// Simulated time, seconds.
        time: f64,
        /// Particles in the world.
        particles: usize,
        /// Mean over particles of the compression max(rho / rest_density - 1, 0), a fraction.
        mean_compression: Option<f64>,
        /// Largest compression of any particle, a fraction.
        max_compression: Option<f64>,
        /// Mean signed density error rho / rest_density - 1 (negative at free surfaces), a
        /// fraction.
        mean_density_error: Option<f64>,
        /// Kinetic energy, joules.
        kinetic_energy: Option<f64>,
        /// Largest particle speed, m/s.
        max_speed: Option<f64>,
        /// Particles outside the container or with a non-finite position. Always 0 unless
        /// diverged.
        outside: usize,
        /// Mean neighbours per particle in the last sub-step.
        mean_neighbours: Option<f64>,
        /// Conjugate-gradient iterations of the viscosity solve, summed over the step's
        /// sub-steps (0 when `viscosity` is 0).
        viscosity_iterations: u32,
        /// Largest relative residual the viscosity solve ended a sub-step with (0 when
        /// `viscosity` is 0).
        viscosity_residual: Option<f64>,
        /// Time per stage of this step, ms.
        stage_ms: StageTimes,
        /// Running or diverged.
        status: WorldStatus,
    }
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
                   then the latest binary particle frames (a slow viewer skips frames), `stats` \
                   at most 10 times a second and `state` and `params` messages as they change; \
                   it closes with a close frame when the session is deleted or the server stops. \
                   Messages are specified in proto/PROTOCOL.md. The checks run in this order: \
                   the host and the origin (403), the token (401), the upgrade headers (400, \
                   426, plain text from the framework), the session (404), the encoding (422), \
                   the viewer limit (429). A viewer that takes no message for 10 s, or sends \
                   nothing (not even a pong to the stream's pings, every 15 s) for 45 s, is \
                   dropped; messages from viewers are limited to 4 KiB.",
    params(
        ("id" = String, Path, description = "Session id", example = "s1"),
        ("encoding" = inline(Option<EncodingName>), Query,
            description = "Position encoding of the binary frames: `f32` (default) or `q16`",
            example = "q16"),
        ("speed" = Option<String>, Query,
            description = "`1` or `true` adds the per-particle speed channel; any other value \
                           or none leaves it out",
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
        (status = 422, description = "`encoding` is neither `f32` nor `q16` (field `encoding`)",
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

/// The stream's `encoding` query parameter: the names of [`Encoding::ALL`].
struct EncodingName;

impl utoipa::PartialSchema for EncodingName {
    fn schema() -> RefOr<Schema> {
        ObjectBuilder::new()
            .schema_type(Type::String)
            .enum_values(Some(Encoding::ALL.iter().map(|e| e.as_str())))
            .default(Some(Encoding::default().as_str().into()))
            .into()
    }
}

impl utoipa::ToSchema for EncodingName {}

/// `GET /api/v1/healthz`, for the document only: the handler is `routes::healthz`, which also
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
