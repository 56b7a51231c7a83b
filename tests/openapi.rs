//! The OpenAPI document: the one a real server serves at `/api/v1/openapi.json` is the one
//! committed as `proto/openapi.json`, it lists every route with its methods, its errors are the
//! error schema, and what the server really answers fits the schemas it documents.

use std::collections::{BTreeMap, BTreeSet};

use pbf_server::{ServerConfig, ServerLimits};
use pbf_sim::{StepStats, WorldStatus};
use reqwest::{Method, StatusCode};
use serde_json::{json, Value};

mod common;

use common::schema::{Numbers, SchemaDocument};
use common::server::TestServer;

const REGENERATE: &str = "cargo run --release --example openapi > proto/openapi.json";

fn committed() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/proto/openapi.json");
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {path}: {e}; generate it with `{REGENERATE}`"));
    serde_json::from_str(&text)
        .unwrap_or_else(|e| panic!("{path} is not JSON: {e}; regenerate it with `{REGENERATE}`"))
}

/// The JSON pointers where `a` and `b` differ (at most `limit`).
fn differences(a: &Value, b: &Value, at: &str, out: &mut Vec<String>, limit: usize) {
    if out.len() >= limit || a == b {
        return;
    }
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys: BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            for key in keys {
                let here = format!("{at}/{}", key.replace('~', "~0").replace('/', "~1"));
                match (x.get(key), y.get(key)) {
                    (Some(p), Some(q)) => differences(p, q, &here, out, limit),
                    (Some(_), None) => out.push(format!("{here}: only in the served document")),
                    (None, Some(_)) => out.push(format!("{here}: only in proto/openapi.json")),
                    (None, None) => unreachable!(),
                }
            }
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => {
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                differences(p, q, &format!("{at}/{i}"), out, limit);
            }
        }
        _ => out.push(format!("{at}: served {a}, committed {b}")),
    }
}

/// The operations of the document: (path, method) -> operation.
fn operations(doc: &Value) -> BTreeMap<(String, String), &Value> {
    const METHODS: [&str; 8] = [
        "get", "put", "post", "delete", "options", "head", "patch", "trace",
    ];
    let mut out = BTreeMap::new();
    for (path, item) in doc["paths"].as_object().expect("paths") {
        for (method, operation) in item.as_object().expect("a path item") {
            if METHODS.contains(&method.as_str()) {
                out.insert((path.clone(), method.clone()), operation);
            }
        }
    }
    out
}

#[tokio::test]
async fn the_served_document_is_the_committed_one() {
    let server = TestServer::start(ServerConfig::default()).await;
    let response = server
        .http
        .get(format!("{}/api/v1/openapi.json", server.origin))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::OK);
    let content_type = response.headers()["content-type"].to_str().unwrap();
    assert!(
        content_type.starts_with("application/json"),
        "{content_type}"
    );
    let served: Value = response.json().await.unwrap();
    server.stop().await;
    let committed = committed();
    let mut diffs = Vec::new();
    differences(&served, &committed, "", &mut diffs, 20);
    assert!(
        diffs.is_empty(),
        "proto/openapi.json differs from the document the server serves; regenerate it with \
         `{REGENERATE}` and commit it. First differences:\n  {}",
        diffs.join("\n  ")
    );
    assert_eq!(served, pbf_server::openapi::document());
}

#[test]
fn the_document_is_openapi_3_1_of_this_package() {
    let doc = pbf_server::openapi::document();
    assert_eq!(doc["openapi"], "3.1.0");
    assert_eq!(doc["info"]["title"], "pbf-server");
    assert_eq!(doc["info"]["version"], env!("CARGO_PKG_VERSION"));
}

/// README's route table, plus the document itself and the health check's two mounts.
fn expected_routes() -> BTreeMap<&'static str, BTreeSet<&'static str>> {
    [
        ("/api/v1/sessions", &["get", "post"][..]),
        ("/api/v1/sessions/{id}", &["get", "delete"]),
        ("/api/v1/sessions/{id}/params", &["patch"]),
        ("/api/v1/sessions/{id}/options", &["patch"]),
        ("/api/v1/sessions/{id}/pause", &["post"]),
        ("/api/v1/sessions/{id}/resume", &["post"]),
        ("/api/v1/sessions/{id}/step", &["post"]),
        ("/api/v1/sessions/{id}/reset", &["post"]),
        ("/api/v1/sessions/{id}/stream", &["get"]),
        ("/api/v1/foxglove", &["get"]),
        ("/api/v1/sessions/{id}/surface", &["get"]),
        ("/api/v1/sessions/{id}/recording", &["post", "delete"]),
        ("/api/v1/recordings", &["get"]),
        ("/api/v1/recordings/{name}", &["get", "delete"]),
        ("/api/v1/replays", &["post"]),
        ("/api/v1/replays/{id}", &["patch"]),
        ("/api/v1/replays/{id}/seek", &["post"]),
        ("/api/v1/healthz", &["get"]),
        ("/api/v1/openapi.json", &["get"]),
        ("/api/v1/presets", &["get"]),
        ("/api/v1/materials", &["get"]),
        ("/healthz", &["get"]),
    ]
    .into_iter()
    .map(|(path, methods)| (path, methods.iter().copied().collect()))
    .collect()
}

#[test]
fn every_route_has_its_methods() {
    let doc = pbf_server::openapi::document();
    let mut found: BTreeMap<&str, BTreeSet<&str>> = BTreeMap::new();
    let all = operations(&doc);
    for (path, method) in all.keys() {
        found.entry(path).or_default().insert(method);
    }
    assert_eq!(found, expected_routes());
    // Every operation has an id (code generators name functions by it), and they differ.
    let ids: Vec<&str> = operations(&doc)
        .values()
        .map(|op| op["operationId"].as_str().expect("an operationId"))
        .collect();
    let unique: BTreeSet<&str> = ids.iter().copied().collect();
    assert_eq!(unique.len(), ids.len(), "{ids:?}");
}

/// Responses answered by the framework (axum) before a handler runs, as plain text.
const PLAIN_TEXT_ERRORS: [(&str, &str); 4] = [
    ("/api/v1/sessions/{id}/stream", "400"),
    ("/api/v1/sessions/{id}/stream", "426"),
    ("/api/v1/foxglove", "400"),
    ("/api/v1/foxglove", "426"),
];

#[test]
fn error_responses_reference_the_error_schema() {
    let doc = pbf_server::openapi::document();
    let error_body = &doc["components"]["schemas"]["ErrorBody"];
    assert_eq!(error_body["required"], json!(["error"]));
    let detail = resolve(&doc, &error_body["properties"]["error"]);
    assert_eq!(detail["required"], json!(["code", "message"]));
    let properties: Vec<&str> = detail["properties"]
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    assert_eq!(properties, ["code", "field", "message"]);
    let mut errors = 0;
    for ((path, method), operation) in operations(&doc) {
        let responses = operation["responses"].as_object().expect("responses");
        for (status, response) in responses {
            if !status.starts_with('4') && !status.starts_with('5') {
                continue;
            }
            let content = &response["content"];
            if PLAIN_TEXT_ERRORS.contains(&(path.as_str(), status.as_str())) {
                assert!(
                    content["text/plain"].is_object(),
                    "{method} {path} {status}"
                );
                continue;
            }
            errors += 1;
            assert_eq!(
                content["application/json"]["schema"]["$ref"], "#/components/schemas/ErrorBody",
                "{method} {path} {status} must answer the error schema"
            );
        }
        // What every handler of that kind can answer is documented.
        let has = |status: &str| responses.contains_key(status);
        if path.contains("{id}") {
            assert!(has("404"), "{method} {path} looks a session up: 404");
        }
        let secured = operation["security"]
            .as_array()
            .is_some_and(|s| s.iter().any(|r| r.get("bearer").is_some()));
        if secured {
            assert!(has("401"), "{method} {path} takes a token: 401");
        }
        if operation.get("requestBody").is_some() {
            assert_eq!(
                operation["requestBody"]["required"], false,
                "{method} {path}"
            );
            for status in ["400", "413", "422"] {
                assert!(has(status), "{method} {path} reads a JSON body: {status}");
            }
        }
        // Every route takes the token but the health checks and this document; every route
        // answers 403 for a host or an origin it refuses, and a body route 415.
        let open = ["/healthz", "/api/v1/healthz", "/api/v1/openapi.json"].contains(&path.as_str());
        assert_eq!(secured, !open, "{method} {path}: security");
        assert!(has("403"), "{method} {path}: the guard's 403");
        if operation.get("requestBody").is_some() {
            assert!(has("415"), "{method} {path} reads a JSON body: 415");
        }
    }
    assert!(errors > 30, "only {errors} error responses");
}

/// `schema`, or what its `$ref` points at in `doc`.
fn resolve<'a>(doc: &'a Value, schema: &'a Value) -> &'a Value {
    match schema.get("$ref").and_then(Value::as_str) {
        Some(target) => {
            let pointer = target
                .strip_prefix('#')
                .unwrap_or_else(|| panic!("{target}: not a local reference"));
            let found = doc
                .pointer(pointer)
                .unwrap_or_else(|| panic!("{target} resolves to nothing"));
            resolve(doc, found)
        }
        None => schema,
    }
}

#[test]
fn every_reference_resolves() {
    fn walk(doc: &Value, value: &Value, count: &mut usize) {
        match value {
            Value::Object(map) => {
                if map.contains_key("$ref") {
                    resolve(doc, value);
                    *count += 1;
                }
                map.values().for_each(|v| walk(doc, v, count));
            }
            Value::Array(items) => items.iter().for_each(|v| walk(doc, v, count)),
            _ => {}
        }
    }
    let doc = pbf_server::openapi::document();
    let mut count = 0;
    walk(&doc, &doc, &mut count);
    assert!(count > 20, "only {count} references");
    // The embedded JSON Schemas came in whole, their $defs as components.
    for name in [
        "SimParams",
        "Scene",
        "Point",
        "Container",
        "FluidBlock",
        "Emitter",
    ] {
        assert!(
            doc["components"]["schemas"][name].is_object(),
            "component {name}"
        );
    }
    assert!(!doc.to_string().contains("$defs"));
}

// ---------------------------------------------------------------------------------------------
// Conformance: what the server answers fits the schema it documents
// ---------------------------------------------------------------------------------------------

/// The document as the tests check against it: `tests/common/schema.rs` holds the server's
/// answers to closed objects, so a field the code sends and the document does not describe is
/// an error too.
fn schemas(doc: &Value) -> SchemaDocument {
    SchemaDocument::new(doc, Numbers::AsWritten)
}

/// Checks an answer against the document: its status is documented for that operation, and its
/// body fits the documented schema (JSON bodies only).
fn conforms(
    schemas: &SchemaDocument,
    path: &str,
    method: &Method,
    status: StatusCode,
    body: &Value,
) {
    let method_name = method.as_str().to_lowercase();
    let operation = &schemas.document()["paths"][path][&method_name];
    assert!(operation.is_object(), "{method} {path} is not documented");
    let response = &operation["responses"][status.as_str()];
    assert!(
        response.is_object(),
        "{method} {path} answered {status}, which the document does not list: {body}"
    );
    if let Some(schema) = response["content"]["application/json"].get("schema") {
        if let Err(e) = schemas.check(schema, body) {
            panic!("{method} {path} {status}: the body does not fit the schema: {e}\n{body}");
        }
    }
}

struct Api<'a> {
    server: &'a TestServer,
    schemas: &'a SchemaDocument,
}

impl Api<'_> {
    /// Calls `path` (with `{id}` filled from `id`) and checks the answer against the document.
    async fn call(&self, method: Method, path: &str, id: &str, body: Value) -> (StatusCode, Value) {
        let concrete = path.replace("{id}", id);
        let body = (!body.is_null()).then_some(body);
        let (status, answer) = self.server.request(method.clone(), &concrete, body).await;
        conforms(self.schemas, path, &method, status, &answer);
        (status, answer)
    }
}

#[tokio::test]
async fn the_server_answers_what_the_document_says() {
    let doc = pbf_server::openapi::document();
    let server = TestServer::start(ServerConfig::default()).await;
    let schemas = schemas(&doc);
    let api = Api {
        server: &server,
        schemas: &schemas,
    };
    let sessions = "/api/v1/sessions";
    let session = "/api/v1/sessions/{id}";

    // A session through its life, each answer checked against its schema.
    let body = json!({"scene": "report2018", "pace": "max", "publish_every": 2});
    let (status, created) = api.call(Method::POST, sessions, "", body).await;
    assert_eq!(status, StatusCode::CREATED, "{created}");
    let id = created["id"].as_str().unwrap().to_string();
    let (status, _) = api
        .call(
            Method::POST,
            "/api/v1/sessions/{id}/pause",
            &id,
            Value::Null,
        )
        .await;
    assert_eq!(status, StatusCode::OK);
    let steps = json!({"count": 3});
    let (status, stepped) = api
        .call(Method::POST, "/api/v1/sessions/{id}/step", &id, steps)
        .await;
    assert_eq!(status, StatusCode::OK, "{stepped}");
    let change = json!({"iterations": 4, "gravity": [0, -5, 0]});
    let (status, _) = api
        .call(Method::PATCH, "/api/v1/sessions/{id}/params", &id, change)
        .await;
    assert_eq!(status, StatusCode::OK);
    let (status, listed) = api.call(Method::GET, sessions, "", Value::Null).await;
    assert_eq!(
        (status, listed.as_array().map(Vec::len)),
        (StatusCode::OK, Some(1))
    );
    let (status, _) = api.call(Method::GET, session, &id, Value::Null).await;
    assert_eq!(status, StatusCode::OK);
    let inline = json!({"scene": {"container": {"min": [0, 0, 0], "max": [1, 1, 1]},
        "blocks": [{"min": [0.2, 0.2, 0.2], "max": [0.6, 0.6, 0.6]}]}});
    let (status, reset) = api
        .call(Method::POST, "/api/v1/sessions/{id}/reset", &id, inline)
        .await;
    assert_eq!(status, StatusCode::OK, "{reset}");
    let (status, _) = api
        .call(
            Method::POST,
            "/api/v1/sessions/{id}/resume",
            &id,
            Value::Null,
        )
        .await;
    assert_eq!(status, StatusCode::OK);

    // Errors, each in the error schema.
    let (status, _) = api
        .call(
            Method::POST,
            "/api/v1/sessions/{id}/resume",
            &id,
            Value::Null,
        )
        .await;
    assert_eq!(status, StatusCode::CONFLICT);
    let (status, _) = api
        .call(
            Method::POST,
            "/api/v1/sessions/{id}/step",
            &id,
            json!({"count": 0}),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    let bad = json!({"iterations": 0});
    let (status, _) = api
        .call(Method::PATCH, "/api/v1/sessions/{id}/params", &id, bad)
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    let (status, _) = api
        .call(
            Method::POST,
            sessions,
            "",
            json!({"scene": "no_such_preset"}),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    let (status, body) = api
        .call(
            Method::PATCH,
            "/api/v1/sessions/{id}/params",
            &id,
            json!({"material": "treacle"}),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(body["error"]["code"], "unknown_material");
    let (status, materials) = api
        .call(Method::GET, "/api/v1/materials", "", Value::Null)
        .await;
    assert_eq!(
        (status, materials.as_array().map(Vec::len)),
        (StatusCode::OK, Some(7))
    );
    // Not JSON (400), and JSON without saying so (415): both documented.
    for (content_type, expected) in [
        ("application/json", StatusCode::BAD_REQUEST),
        ("text/plain", StatusCode::UNSUPPORTED_MEDIA_TYPE),
    ] {
        let response = server
            .http
            .post(format!("{}{sessions}", server.origin))
            .header("content-type", content_type)
            .body("{not json")
            .send()
            .await
            .unwrap();
        let status = response.status();
        let answer: Value = response.json().await.unwrap();
        conforms(&schemas, sessions, &Method::POST, status, &answer);
        assert_eq!(status, expected);
    }

    // Every documented operation on a session that does not exist: a documented 404 from
    // the handler itself (not the fallback for unknown routes), or the upgrade's 400.
    for ((path, method), _) in operations(&doc) {
        if !path.contains("{id}") {
            continue;
        }
        let method: Method = method.to_uppercase().parse().unwrap();
        let body = if method == Method::GET || method == Method::DELETE {
            Value::Null
        } else {
            json!({})
        };
        let (status, answer) = api.call(method.clone(), &path, "nope", body).await;
        if path.ends_with("/stream") {
            assert_eq!(status, StatusCode::BAD_REQUEST, "a plain GET is no upgrade");
            continue;
        }
        assert_eq!(status, StatusCode::NOT_FOUND, "{method} {path}: {answer}");
        let message = answer["error"]["message"].as_str().unwrap();
        assert!(message.contains("nope"), "{method} {path}: {message}");
    }
    for path in ["/healthz", "/api/v1/healthz"] {
        let (status, answer) = api.call(Method::GET, path, "", Value::Null).await;
        assert_eq!((status, answer), (StatusCode::OK, json!("ok")));
    }
    let (status, _) = api.call(Method::DELETE, session, &id, Value::Null).await;
    assert_eq!(status, StatusCode::NO_CONTENT);
    server.stop().await;
}

#[tokio::test]
async fn limits_and_tokens_answer_what_the_document_says() {
    let doc = pbf_server::openapi::document();
    let config = ServerConfig {
        limits: ServerLimits {
            max_sessions: 1,
            max_body_bytes: 256,
            ..ServerLimits::default()
        },
        token: Some("secret".into()),
        ..ServerConfig::default()
    };
    let server = TestServer::start(config).await;
    let schemas = schemas(&doc);
    let api = Api {
        server: &server,
        schemas: &schemas,
    };
    let sessions = "/api/v1/sessions";
    let (status, _) = api
        .call(Method::POST, sessions, "", json!({"scene": "report2018"}))
        .await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    let with_token = |body: Value| {
        server
            .http
            .post(format!("{}{sessions}", server.origin))
            .bearer_auth("secret")
            .json(&body)
    };
    let body = json!({"scene": "report2018", "pace": "max", "max_steps": 1});
    let response = with_token(body.clone()).send().await.unwrap();
    let status = response.status();
    conforms(
        &schemas,
        sessions,
        &Method::POST,
        status,
        &response.json().await.unwrap(),
    );
    assert_eq!(status, StatusCode::CREATED);
    let response = with_token(body).send().await.unwrap();
    let status = response.status();
    conforms(
        &schemas,
        sessions,
        &Method::POST,
        status,
        &response.json().await.unwrap(),
    );
    assert_eq!(status, StatusCode::TOO_MANY_REQUESTS);
    let big = json!({"scene": "report2018", "params": {"iterations": 4}, "pad": "x".repeat(300)});
    let response = with_token(big).send().await.unwrap();
    let status = response.status();
    conforms(
        &schemas,
        sessions,
        &Method::POST,
        status,
        &response.json().await.unwrap(),
    );
    assert_eq!(status, StatusCode::PAYLOAD_TOO_LARGE);
    server.stop().await;
}

#[test]
fn the_statistics_mirror_matches_the_solver() {
    // `StepStats` has no JSON Schema of its own: the document mirrors it. Real statistics,
    // running and diverged, must fit the mirror exactly (closed-world).
    let doc = pbf_server::openapi::document();
    let schemas = schemas(&doc);
    let schema = json!({"$ref": "#/components/schemas/StepStats"});
    let running = StepStats::default();
    let diverged = StepStats {
        status: WorldStatus::Diverged {
            reason: "a position is not finite".into(),
            step: 7,
        },
        ..StepStats::default()
    };
    // A diverged world's figures are NaN, which JSON writes as null: every figure of the
    // statistics (a top-level number that is not a count) must allow it.
    let mut not_finite = serde_json::to_value(&diverged).unwrap();
    for (name, value) in not_finite.as_object_mut().unwrap() {
        // The simulated time is a sum of time steps: finite whatever the particles do.
        if name != "time" && value.as_f64().is_some() && value.as_u64().is_none() {
            *value = Value::Null;
        }
    }
    for value in [
        serde_json::to_value(&running).unwrap(),
        serde_json::to_value(&diverged).unwrap(),
        not_finite,
    ] {
        schemas.check(&schema, &value).unwrap_or_else(|e| {
            panic!("serialized StepStats does not fit the document's mirror (src/server/schemas.rs): {e}: {value}")
        });
    }
    // And the mirror names no field the solver does not send.
    let value = serde_json::to_value(StepStats::default()).unwrap();
    let sent: BTreeSet<&String> = value.as_object().unwrap().keys().collect();
    let documented = &doc["components"]["schemas"]["StepStats"];
    let named: BTreeSet<&String> = documented["properties"]
        .as_object()
        .unwrap()
        .keys()
        .collect();
    assert_eq!(sent, named);
}

#[test]
fn bounds_in_the_document_are_the_code_s() {
    let doc = pbf_server::openapi::document();
    let count = &doc["components"]["schemas"]["StepSession"]["properties"]["count"];
    assert_eq!(
        count["maximum"].as_u64(),
        Some(pbf_server::sessions::MAX_STEP_COUNT)
    );
    let operations = operations(&doc);
    let parameter = |path: &str, name: &str| {
        operations[&(path.to_string(), "get".to_string())]["parameters"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["name"] == name)
            .cloned()
            .unwrap_or_else(|| panic!("{path} has no {name} parameter"))
    };
    let stream = "/api/v1/sessions/{id}/stream";
    let encoding = parameter(stream, "encoding");
    assert_eq!(encoding["schema"]["enum"], json!(["f32", "q16"]));
    let channel = parameter(stream, "channel");
    assert_eq!(
        channel["schema"]["enum"],
        json!(["speed", "stretch", "none"])
    );
    let format = parameter("/api/v1/sessions/{id}/surface", "format");
    let names: Vec<&str> = pbf_surface::MeshFormat::ALL
        .iter()
        .map(|f| f.name())
        .collect();
    assert_eq!(format["schema"]["enum"], json!(names));
    let presets = &doc["components"]["schemas"]["CreateSession"]["properties"]["scene"]["oneOf"][0];
    let names: Vec<&str> = pbf_sim::Preset::ALL.iter().map(|p| p.name()).collect();
    assert_eq!(presets["enum"], json!(names));
}

#[test]
fn request_params_are_sim_params_plus_a_material() {
    // The bodies that take parameters document `material` beside the SimParams fields; the
    // answers (Snapshot, presets) carry plain SimParams.
    let doc = pbf_server::openapi::document();
    let schemas = &doc["components"]["schemas"];
    let document = &schemas["ParamsDocument"];
    let sim = &schemas["SimParams"];
    let names: Vec<&str> = pbf_sim::Material::ALL.iter().map(|m| m.name()).collect();
    assert_eq!(document["properties"]["material"]["type"], "string");
    assert_eq!(document["properties"]["material"]["enum"], json!(names));
    let mut without = document["properties"].as_object().unwrap().clone();
    without.remove("material");
    assert_eq!(&Value::Object(without), &sim["properties"]);
    assert_eq!(document["additionalProperties"], false);
    assert!(sim["properties"].get("material").is_none());
    let reference = json!({"$ref": "#/components/schemas/ParamsDocument"});
    assert_eq!(schemas["CreateSession"]["properties"]["params"], reference);
    assert_eq!(schemas["ResetSession"]["properties"]["params"], reference);
    let patch = &doc["paths"]["/api/v1/sessions/{id}/params"]["patch"]["requestBody"];
    assert_eq!(patch["content"]["application/json"]["schema"], reference);
    let params = json!({"material": "honey_20c", "viscosity": 40});
    let validator = self::schemas(&doc);
    assert_eq!(validator.check(&reference, &params), Ok(()));
    let unknown = json!({"material": "treacle"});
    assert!(validator.check(&reference, &unknown).is_err());
}

#[test]
fn self_check_the_validator_refuses_misfits() {
    let doc = pbf_server::openapi::document();
    let schemas = schemas(&doc);
    let error = json!({"$ref": "#/components/schemas/ErrorBody"});
    let fits = json!({"error": {"code": "not_found", "message": "no session \"x\""}});
    assert_eq!(schemas.check(&error, &fits), Ok(()));
    for misfit in [
        json!({"error": {"code": "not_found"}}),
        json!({"error": {"code": "not_found", "message": "m", "extra": 1}}),
        json!({"error": {"code": 404, "message": "m"}}),
        json!({"error": {"code": "x", "message": "m", "field": null}}),
        json!([]),
    ] {
        assert!(schemas.check(&error, &misfit).is_err(), "{misfit}");
    }
    let step = json!({"$ref": "#/components/schemas/StepSession"});
    assert!(schemas.check(&step, &json!({"count": 3})).is_ok());
    assert!(schemas.check(&step, &json!({"count": 0})).is_err());
    assert!(schemas.check(&step, &json!({"count": 2.5})).is_err());
    // An integer is written as one: 3.0 is a float the code should not send (JSON Schema
    // alone would take it for an integer).
    assert!(schemas.check(&step, &json!({"count": 3.0})).is_err());
    let status = json!({"$ref": "#/components/schemas/WorldStatus"});
    assert!(schemas.check(&status, &json!({"state": "running"})).is_ok());
    assert!(schemas
        .check(&status, &json!({"state": "diverged"}))
        .is_err());
}
