//! The JSON Schemas in `proto/` against what serde really reads and writes: every key the
//! presets and `SimParams::default()` serialise is declared at its place, every required
//! property is present, required-ness and defaults match serde's, the declared numeric bounds
//! are the ones `validate` enforces, and the example scene `proto/examples/pour.json` loads and
//! pours.
//!
//! Documents are validated by the tests' one JSON Schema validator (tests/common/schema.rs,
//! the `jsonschema` crate), with numbers compared in f32 as serde reads them. The schema walker
//! below reads the schemas' structure (`$ref` into `$defs`, `properties`, `required`, `items`,
//! `default`) for the checks a validator does not make, and lints what serde needs of a
//! schema: closed objects (`additionalProperties: false`), declared properties and `items`.

use std::collections::BTreeSet;
use std::path::PathBuf;

use pbf_proto::overrides::{self, OverrideError};
use pbf_sim::{Limits, Preset, Scene, SimError, SimParams, World, WorldStatus};
use serde_json::{json, Map, Value};

mod common;

use common::schema::{Numbers, SchemaDocument};

const DRAFT_2020_12: &str = "https://json-schema.org/draft/2020-12/schema";

fn proto(file: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("proto")
        .join(file)
}

fn read_json(file: &str) -> Value {
    let path = proto(file);
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{} is not JSON: {e}", path.display()))
}

/// A loaded schema document.
struct Schema {
    root: Value,
    /// The validator over `root`.
    validator: SchemaDocument,
}

impl Schema {
    fn load(file: &str) -> Self {
        let root = read_json(file);
        assert_eq!(
            root.get("$schema").and_then(Value::as_str),
            Some(DRAFT_2020_12),
            "{file} must declare draft 2020-12"
        );
        Self::new(root)
    }

    /// `root` ready to check against.
    fn new(root: Value) -> Self {
        // serde reads the numbers into f32 fields, and the values come from `to_value`.
        let validator = SchemaDocument::new(&root, Numbers::AsF32);
        Self { root, validator }
    }

    /// The node a `$ref` (`#/...`, a JSON pointer into this document) points at.
    fn resolve(&self, reference: &str) -> &Value {
        let pointer = reference
            .strip_prefix('#')
            .unwrap_or_else(|| panic!("only local references are supported: {reference}"));
        self.root
            .pointer(pointer)
            .unwrap_or_else(|| panic!("dangling $ref {reference}"))
    }

    /// `key` of `node`, or else of the schema its `$ref` points at (siblings of `$ref` win).
    fn keyword<'a>(&'a self, node: &'a Value, key: &str) -> Option<&'a Value> {
        if let Some(v) = node.get(key) {
            return Some(v);
        }
        let reference = node.get("$ref")?.as_str()?;
        self.keyword(self.resolve(reference), key)
    }

    fn properties<'a>(&'a self, node: &'a Value) -> Option<&'a Map<String, Value>> {
        self.keyword(node, "properties").and_then(Value::as_object)
    }

    fn required<'a>(&'a self, node: &'a Value) -> Vec<&'a str> {
        self.keyword(node, "required")
            .and_then(Value::as_array)
            .map(|r| r.iter().filter_map(Value::as_str).collect())
            .unwrap_or_default()
    }

    /// Checks `value` against the whole schema, collecting problems with their paths: the
    /// schema's own (see [`Schema::lint`]) and every misfit of `value`.
    fn check(&self, value: &Value, problems: &mut Vec<String>) {
        self.lint(&self.root, "", problems);
        problems.extend(self.validator.problems(&self.root, value));
    }

    /// What serde needs of the schema under `node` (at `path`) and a validator does not check:
    /// every object closed (serde denies unknown fields) with its properties declared, each
    /// required one among them, every property and item typed (or a `$ref`), every array with
    /// its `items`.
    fn lint(&self, node: &Value, path: &str, problems: &mut Vec<String>) {
        let Value::Object(map) = node else {
            return;
        };
        let declares = |name: &str| match map.get("type") {
            Some(Value::String(t)) => t == name,
            Some(Value::Array(ts)) => ts.iter().any(|t| t == name),
            _ => false,
        };
        let properties = map.get("properties").and_then(Value::as_object);
        if properties.is_some() && map.get("additionalProperties") != Some(&Value::Bool(false)) {
            problems.push(format!(
                "{path}: serde denies unknown fields, so additionalProperties must be false"
            ));
        }
        if declares("object") && properties.is_none() {
            problems.push(format!("{path}: an object where the schema declares none"));
        }
        if declares("array") && map.get("items").is_none() {
            problems.push(format!("{path}: an array without `items`"));
        }
        for key in map
            .get("required")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
        {
            let key = key.as_str().unwrap_or_default();
            if !properties.is_some_and(|p| p.contains_key(key)) {
                problems.push(format!("{path}: required {key:?} is not a property"));
            }
        }
        let mut parts: Vec<(String, &Value)> = Vec::new();
        for (key, sub) in properties.into_iter().flatten() {
            parts.push((join(path, key), sub));
        }
        if let Some(item) = map.get("items") {
            parts.push((format!("{path}[]"), item));
        }
        for (at, sub) in &parts {
            if sub.get("type").is_none() && sub.get("$ref").is_none() {
                problems.push(format!("{at}: neither a type nor a $ref"));
            }
        }
        for (key, sub) in map
            .get("$defs")
            .and_then(Value::as_object)
            .into_iter()
            .flatten()
        {
            self.lint(sub, &format!("$defs/{key}"), problems);
        }
        for (at, sub) in parts {
            self.lint(sub, &at, problems);
        }
    }

    /// Every property path the schema declares (`container.min`, `blocks[].seed`).
    fn declared_paths(&self, node: &Value, path: &str, out: &mut BTreeSet<String>) {
        if let Some(properties) = self.properties(node) {
            for (key, sub) in properties {
                let at = join(path, key);
                out.insert(at.clone());
                self.declared_paths(sub, &at, out);
            }
        }
        if let Some(item) = self.keyword(node, "items") {
            self.declared_paths(item, &format!("{path}[]"), out);
        }
    }

    /// For every property with a `default` that `input` leaves out, the value serde filled in
    /// (`output`, the deserialised document serialised again) must be that default.
    fn check_defaults(
        &self,
        node: &Value,
        input: &Value,
        output: &Value,
        path: &str,
        problems: &mut Vec<String>,
    ) {
        match (input, output) {
            (Value::Object(given), Value::Object(written)) => {
                let Some(properties) = self.properties(node) else {
                    return;
                };
                for (key, sub) in properties {
                    let at = join(path, key);
                    match (given.get(key), written.get(key)) {
                        (Some(i), Some(o)) => self.check_defaults(sub, i, o, &at, problems),
                        (None, written_value) => {
                            let Some(default) = self.keyword(sub, "default") else {
                                continue;
                            };
                            match written_value {
                                Some(o) if same(default, o) => {}
                                Some(o) => problems.push(format!(
                                    "{at}: schema default {default}, serde's default {o}"
                                )),
                                None => problems.push(format!(
                                    "{at}: schema default {default}, serde wrote nothing"
                                )),
                            }
                        }
                        (Some(_), None) => {}
                    }
                }
            }
            (Value::Array(given), Value::Array(written)) => {
                if let Some(item) = self.keyword(node, "items") {
                    for (k, (i, o)) in given.iter().zip(written).enumerate() {
                        self.check_defaults(item, i, o, &format!("{path}[{k}]"), problems);
                    }
                }
            }
            _ => {}
        }
    }
}

fn join(path: &str, key: &str) -> String {
    if path.is_empty() {
        key.to_string()
    } else {
        format!("{path}.{key}")
    }
}

/// JSON equality with numbers compared in f32 (serde writes f32 fields widened to f64).
fn same(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            x.as_f64().map(|v| v as f32) == y.as_f64().map(|v| v as f32)
        }
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(p, q)| same(p, q))
        }
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len() && x.iter().all(|(k, v)| y.get(k).is_some_and(|w| same(v, w)))
        }
        _ => a == b,
    }
}

/// Every object key path in `value` (`blocks[].seed` for every block's `seed`).
fn value_paths(value: &Value, path: &str, out: &mut BTreeSet<String>) {
    match value {
        Value::Object(fields) => {
            for (key, v) in fields {
                let at = join(path, key);
                out.insert(at.clone());
                value_paths(v, &at, out);
            }
        }
        Value::Array(items) => {
            for v in items {
                value_paths(v, &format!("{path}[]"), out);
            }
        }
        _ => {}
    }
}

/// Every object inside `value`, with its JSON pointer and its schema node.
fn objects<'a>(
    schema: &'a Schema,
    node: &'a Value,
    value: &Value,
    pointer: &str,
    out: &mut Vec<(String, &'a Value)>,
) {
    match value {
        Value::Object(fields) => {
            out.push((pointer.to_string(), node));
            if let Some(properties) = schema.properties(node) {
                for (key, v) in fields {
                    if let Some(sub) = properties.get(key) {
                        objects(schema, sub, v, &format!("{pointer}/{key}"), out);
                    }
                }
            }
        }
        Value::Array(items) => {
            if let Some(item) = schema.keyword(node, "items") {
                for (i, v) in items.iter().enumerate() {
                    objects(schema, item, v, &format!("{pointer}/{i}"), out);
                }
            }
        }
        _ => {}
    }
}

#[track_caller]
fn assert_no_problems(what: &str, problems: &[String]) {
    assert!(
        problems.is_empty(),
        "{what} disagrees with its schema:\n  {}",
        problems.join("\n  ")
    );
}

fn pour_example() -> Value {
    read_json("examples/pour.json")
}

/// The parameters the example is run with: a 5 cm spacing, h = 2 spacings, Table 1 otherwise.
fn pour_params() -> SimParams {
    SimParams {
        particle_spacing: 0.05,
        smoothing_radius: 0.1,
        ..Default::default()
    }
}

fn preset_scenes() -> Vec<(Preset, Value)> {
    Preset::ALL
        .into_iter()
        .map(|p| {
            let (scene, _) = p.build(None).unwrap();
            (p, serde_json::to_value(&scene).unwrap())
        })
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Scene schema
// ---------------------------------------------------------------------------------------------

#[test]
fn schemas_parse_as_closed_objects() {
    for file in ["scene.schema.json", "params.schema.json"] {
        let schema = Schema::load(file);
        assert_eq!(schema.root["type"], "object", "{file}");
        assert_eq!(schema.root["additionalProperties"], false, "{file}");
        assert!(schema.root["description"].is_string(), "{file}");
        // Every property, at any depth, says what it is.
        let mut paths = BTreeSet::new();
        schema.declared_paths(&schema.root, "", &mut paths);
        assert!(!paths.is_empty());
        check_descriptions(&schema, &schema.root, "", file);
    }
}

fn check_descriptions(schema: &Schema, node: &Value, path: &str, file: &str) {
    if let Some(properties) = schema.properties(node) {
        for (key, sub) in properties {
            let at = join(path, key);
            assert!(
                schema.keyword(sub, "description").is_some(),
                "{file}: {at} has no description"
            );
            check_descriptions(schema, sub, &at, file);
        }
    }
    if let Some(item) = schema.keyword(node, "items") {
        check_descriptions(schema, item, &format!("{path}[]"), file);
    }
}

#[test]
fn presets_match_the_scene_schema() {
    let schema = Schema::load("scene.schema.json");
    for (preset, value) in preset_scenes() {
        let mut problems = Vec::new();
        schema.check(&value, &mut problems);
        assert_no_problems(preset.name(), &problems);
    }
}

#[test]
fn pour_example_matches_the_scene_schema() {
    let schema = Schema::load("scene.schema.json");
    let mut problems = Vec::new();
    schema.check(&pour_example(), &mut problems);
    assert_no_problems("proto/examples/pour.json", &problems);
    // And as serde writes it back.
    let scene: Scene = serde_json::from_value(pour_example()).unwrap();
    let mut problems = Vec::new();
    schema.check(&serde_json::to_value(&scene).unwrap(), &mut problems);
    assert_no_problems("pour.json re-serialised", &problems);
}

/// The validator refuses what the scene schema forbids, and the lint what serde needs of it.
#[test]
fn self_check_the_validator_refuses_misfits() {
    let schema = Schema::load("scene.schema.json");
    let problems = |schema: &Schema, doc: &Value| {
        let mut problems = Vec::new();
        schema.check(doc, &mut problems);
        problems
    };
    assert_no_problems(
        "proto/examples/pour.json",
        &problems(&schema, &pour_example()),
    );
    let misfits: [(&str, Value); 9] = [
        ("/bogus", json!(1)),
        ("/blocks/0/bogus", json!(1)),
        ("/container/friction", json!(1.5)),
        ("/blocks/0/jitter", json!(-0.1)),
        ("/container/open_top", json!("yes")),
        ("/container/min", json!([0.0, 0.0])),
        ("/emitters/0/speed", json!(0.0)),
        // An integer written as a float.
        ("/emitters/0/max_particles", json!(400.0)),
        // Just past the bound in f32 too.
        ("/container/friction", json!(1.0000002)),
    ];
    for (pointer, value) in misfits {
        let mut doc = pour_example();
        let (parent, key) = pointer.rsplit_once('/').unwrap();
        doc.pointer_mut(parent).unwrap()[key] = value.clone();
        assert!(
            !problems(&schema, &doc).is_empty(),
            "{pointer} = {value} was accepted"
        );
    }
    let mut doc = pour_example();
    doc.as_object_mut().unwrap().remove("container");
    assert!(!problems(&schema, &doc).is_empty(), "no container accepted");
    // Compared in f32: a hair below the minimum 0.001 in f64 is 0.001 as serde reads it.
    let mut doc = pour_example();
    doc["emitters"][0]["speed"] = json!(0.000_999_999_99);
    assert_no_problems("speed at its minimum in f32", &problems(&schema, &doc));
    // A schema that leaves an object open is refused, whatever the document.
    let mut open = schema.root.clone();
    open["$defs"]["Container"]
        .as_object_mut()
        .unwrap()
        .remove("additionalProperties");
    let open = Schema::new(open);
    assert!(
        problems(&open, &pour_example())
            .iter()
            .any(|p| p.contains("additionalProperties must be false")),
        "an open Container passed the lint"
    );
}

/// The schema declares exactly what serde writes: every property appears in some serialised
/// scene (the presets and the example together use every field), and nothing else does.
#[test]
fn scene_schema_declares_exactly_the_serialised_fields() {
    let schema = Schema::load("scene.schema.json");
    let mut declared = BTreeSet::new();
    schema.declared_paths(&schema.root, "", &mut declared);
    let mut written = BTreeSet::new();
    for (_, value) in preset_scenes() {
        value_paths(&value, "", &mut written);
    }
    let pour: Scene = serde_json::from_value(pour_example()).unwrap();
    value_paths(&serde_json::to_value(&pour).unwrap(), "", &mut written);
    let undeclared: Vec<_> = written.difference(&declared).collect();
    let unwritten: Vec<_> = declared.difference(&written).collect();
    assert!(
        undeclared.is_empty(),
        "serialised but not declared: {undeclared:?}"
    );
    assert!(
        unwritten.is_empty(),
        "declared but never serialised: {unwritten:?}"
    );
}

/// `required` is what serde requires: dropping a required key from a valid document fails,
/// dropping any other key succeeds; and an extra key fails anywhere (deny_unknown_fields).
#[test]
fn scene_schema_required_and_closed_match_serde() {
    let schema = Schema::load("scene.schema.json");
    let doc = pour_example();
    let mut found = Vec::new();
    objects(&schema, &schema.root, &doc, "", &mut found);
    // The root, the container, one block and one emitter.
    assert_eq!(
        found.len(),
        4,
        "{:?}",
        found.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    for (pointer, node) in found {
        let required = schema.required(node);
        let keys: Vec<String> = doc
            .pointer(&pointer)
            .and_then(Value::as_object)
            .unwrap()
            .keys()
            .cloned()
            .collect();
        for key in keys {
            let mut trimmed = doc.clone();
            trimmed
                .pointer_mut(&pointer)
                .and_then(Value::as_object_mut)
                .unwrap()
                .remove(&key);
            let result = serde_json::from_value::<Scene>(trimmed);
            let is_required = required.contains(&key.as_str());
            assert_eq!(
                result.is_err(),
                is_required,
                "{pointer}/{key}: schema says required = {is_required}, serde says {result:?}"
            );
        }
        let mut extended = doc.clone();
        extended
            .pointer_mut(&pointer)
            .and_then(Value::as_object_mut)
            .unwrap()
            .insert("bogus".into(), json!(1));
        assert!(
            serde_json::from_value::<Scene>(extended).is_err(),
            "{pointer}: serde accepted an unknown field"
        );
    }
}

/// Absent fields read as the schema's `default`s.
#[test]
fn scene_schema_defaults_match_serde() {
    let schema = Schema::load("scene.schema.json");
    let minimal = json!({ "container": { "min": [0, 0, 0], "max": [1, 1, 1] } });
    let with_parts = json!({
        "container": { "min": [0, 0, 0], "max": [1, 1, 1] },
        "blocks": [{ "min": [0, 0, 0], "max": [0.5, 0.5, 0.5] }],
        "emitters": [{
            "position": [0.5, 0.8, 0.5],
            "direction": [0, -1, 0],
            "radius": 0.1,
            "speed": 1,
            "max_particles": 10
        }]
    });
    for input in [minimal, with_parts] {
        let scene: Scene = serde_json::from_value(input.clone()).unwrap();
        let output = serde_json::to_value(&scene).unwrap();
        let mut problems = Vec::new();
        schema.check(&input, &mut problems);
        schema.check_defaults(&schema.root, &input, &output, "", &mut problems);
        assert_no_problems("a minimal scene", &problems);
        scene.validate(&SimParams::default()).unwrap();
    }
}

/// `null` reads as absent for the optional fields whose schema type allows it.
#[test]
fn scene_schema_nullable_fields_accept_null() {
    let mut doc = pour_example();
    doc["blocks"][0]["max_particles"] = Value::Null;
    doc["emitters"][0]["rate"] = Value::Null;
    let scene: Scene = serde_json::from_value(doc).unwrap();
    assert_eq!(scene.blocks[0].max_particles, None);
    assert_eq!(scene.emitters[0].rate, None);
}

// ---------------------------------------------------------------------------------------------
// Params schema
// ---------------------------------------------------------------------------------------------

#[test]
fn default_params_match_the_params_schema() {
    let schema = Schema::load("params.schema.json");
    let value = serde_json::to_value(SimParams::default()).unwrap();
    let mut problems = Vec::new();
    schema.check(&value, &mut problems);
    // Every declared property is one serde writes, and has serde's default.
    let properties = schema.properties(&schema.root).unwrap();
    for (key, sub) in properties {
        match value.get(key) {
            None => problems.push(format!("{key}: declared but not serialised")),
            Some(v) => match sub.get("default") {
                None => problems.push(format!("{key}: no default given")),
                Some(d) if !same(d, v) => {
                    problems.push(format!("{key}: schema default {d}, serde's default {v}"))
                }
                Some(_) => {}
            },
        }
    }
    assert!(
        schema.required(&schema.root).is_empty(),
        "every parameter is optional"
    );
    assert_eq!(
        properties.len(),
        value.as_object().unwrap().len(),
        "declared and serialised fields differ"
    );
    assert_no_problems("SimParams::default()", &problems);
}

#[test]
fn params_fields_are_all_optional_and_closed() {
    let full = serde_json::to_value(SimParams::default()).unwrap();
    for key in full.as_object().unwrap().keys() {
        let mut trimmed = full.clone();
        trimmed.as_object_mut().unwrap().remove(key);
        let params: SimParams =
            serde_json::from_value(trimmed).unwrap_or_else(|e| panic!("without {key}: {e}"));
        assert_eq!(params, SimParams::default(), "without {key}");
    }
    let mut extended = full;
    extended["bogus"] = json!(1);
    assert!(serde_json::from_value::<SimParams>(extended).is_err());
}

/// A value just past a bound the schema declares, in the direction that leaves the range.
fn past(bound: f64, upward: bool, integer: bool) -> f64 {
    let step = if integer {
        1.0
    } else {
        (bound.abs() * 1e-3).max(1e-6)
    };
    if upward {
        bound + step
    } else {
        bound - step
    }
}

/// Probes every numeric bound `node` declares: the value at an inclusive bound must be
/// accepted and one just past it refused; at an exclusive bound refused and just inside
/// accepted. `accepts` says whether the solver takes a value (`Err` carries why not). Returns
/// the number of probes.
fn probe_bounds(name: &str, node: &Value, accepts: impl Fn(f64) -> Result<(), String>) -> usize {
    let integer = has_schema_type(node, "integer");
    let mut probes = 0;
    let mut probe = |v: f64, ok: bool| {
        let result = accepts(v);
        assert_eq!(
            result.is_ok(),
            ok,
            "{name} = {v}: the schema says accepted = {ok}, the solver says {result:?}"
        );
        probes += 1;
    };
    let bound = |k: &str| node.get(k).and_then(Value::as_f64);
    if let Some(min) = bound("minimum") {
        probe(min, true);
        probe(past(min, false, integer), false);
    }
    if let Some(max) = bound("maximum") {
        probe(max, true);
        probe(past(max, true, integer), false);
    }
    if let Some(min) = bound("exclusiveMinimum") {
        probe(min, false);
        probe(past(min, true, integer), true);
    }
    if let Some(max) = bound("exclusiveMaximum") {
        probe(max, false);
        probe(past(max, false, integer), true);
    }
    probes
}

fn has_schema_type(node: &Value, name: &str) -> bool {
    match node.get("type") {
        Some(Value::String(s)) => s == name,
        Some(Value::Array(a)) => a.iter().any(|t| t == name),
        _ => false,
    }
}

/// A JSON number for `v`, an integer where the schema wants one.
fn number(v: f64, integer: bool) -> Value {
    if integer {
        json!(v as i64)
    } else {
        json!(v)
    }
}

/// The schema's numeric bounds are `validate`'s, checked through `overrides::apply` (the path
/// a parameter document takes). `smoothing_radius` is skipped: its real range is relative to
/// the spacing (tested in tests/validation.rs).
#[test]
fn params_schema_bounds_are_validates() {
    let schema = Schema::load("params.schema.json");
    let base = SimParams::default();
    let mut probes = 0;
    for (key, sub) in schema.properties(&schema.root).unwrap() {
        if key == "smoothing_radius" {
            continue;
        }
        // Arrays (gravity): probe the y component.
        let (node, error_field) = match sub.get("items") {
            Some(item) => (item, format!("{key}[1]")),
            None => (sub, key.clone()),
        };
        let integer = has_schema_type(node, "integer");
        let document = |v: f64| {
            let mut doc = if sub.get("items").is_some() {
                let mut g = serde_json::to_value(base.gravity).unwrap();
                g[1] = number(v, integer);
                json!({ key.as_str(): g })
            } else {
                json!({ key.as_str(): number(v, integer) })
            };
            // The radius must stay within [spacing, 5 x spacing] while the spacing moves.
            if key == "particle_spacing" {
                doc["smoothing_radius"] = json!(v * 2.0);
            }
            doc
        };
        probes += probe_bounds(key, node, |v| match overrides::apply(&base, &document(v)) {
            Ok(_) => Ok(()),
            Err(OverrideError::Invalid(SimError::InvalidParam { field, allowed, .. })) => {
                assert_eq!(field, error_field, "{key} = {v}");
                Err(allowed)
            }
            Err(other) => panic!("{key} = {v}: unexpected {other:?}"),
        });
    }
    // Nineteen bounded fields, two bounds each, two probes a bound.
    assert_eq!(probes, 19 * 2 * 2);
}

/// The scene schema's static numeric bounds are `Scene::validate`'s, probed on the example
/// scene through `World::new`. Skipped: corners and positions (`$ref` Point, whose real limits
/// are the container's), the nozzle radius (relative to the spacing) and the seed (bounded by
/// its type, u64). Array properties are probed on their first component.
#[test]
fn scene_schema_bounds_are_validates() {
    let schema = Schema::load("scene.schema.json");
    let doc = pour_example();
    let params = pour_params();
    let mut found = Vec::new();
    objects(&schema, &schema.root, &doc, "", &mut found);
    let mut probes = 0;
    for (pointer, node) in found {
        // "/blocks/0" is "blocks[0]" in error fields.
        let prefix = pointer
            .trim_start_matches('/')
            .split('/')
            .fold(String::new(), |acc, part| match part.parse::<usize>() {
                Ok(i) => format!("{acc}[{i}]"),
                Err(_) => join(&acc, part),
            });
        for (key, sub) in schema.properties(node).unwrap() {
            if sub.get("$ref").is_some() || key == "radius" || key == "seed" {
                continue;
            }
            let (bounds, component) = match sub.get("items") {
                Some(item) => (item, Some(0)),
                None => (sub, None),
            };
            let integer = has_schema_type(bounds, "integer");
            let document = |v: f64| {
                let mut d = doc.clone();
                let object = d.pointer_mut(&pointer).unwrap();
                match component {
                    Some(c) => object[key.as_str()][c] = number(v, integer),
                    None => object[key.as_str()] = number(v, integer),
                }
                // A slow nozzle would make the example's rate exceed a continuous stream.
                if key == "speed" {
                    object.as_object_mut().unwrap().remove("rate");
                }
                d
            };
            let name = join(&prefix, key);
            probes += probe_bounds(&name, bounds, |v| {
                let scene: Scene =
                    serde_json::from_value(document(v)).map_err(|e| format!("serde: {e}"))?;
                match World::new(scene, params.clone(), &Limits::default()) {
                    Ok(_) => Ok(()),
                    Err(e) => {
                        assert!(
                            e.field().starts_with(&prefix),
                            "{name} = {v}: the error names {:?}: {e}",
                            e.field()
                        );
                        Err(e.to_string())
                    }
                }
            });
        }
    }
    // friction, restitution: 4 each; velocity, jitter: 4 each, block max_particles 2;
    // direction, speed, start_time: 4 each, rate, max_particles and tube_length (its maximum
    // is 64 spacings, not static) 2 each.
    assert_eq!(probes, 4 + 4 + 4 + 4 + 2 + 4 + 4 + 4 + 2 + 2 + 2);
}

/// Each preset's parameters lie within the schema too.
#[test]
fn preset_params_match_the_params_schema() {
    let schema = Schema::load("params.schema.json");
    for preset in Preset::ALL {
        let value = serde_json::to_value(preset.params()).unwrap();
        let mut problems = Vec::new();
        schema.check(&value, &mut problems);
        assert_no_problems(preset.name(), &problems);
    }
}

// ---------------------------------------------------------------------------------------------
// The example scene
// ---------------------------------------------------------------------------------------------

#[test]
fn pour_example_builds_and_pours() {
    let text = std::fs::read_to_string(proto("examples/pour.json")).unwrap();
    let scene: Scene = serde_json::from_str(&text).unwrap();
    assert!(!scene.container.open_top, "the example is a closed box");
    assert_eq!(scene.blocks.len(), 1);
    assert_eq!(scene.emitters.len(), 1);
    assert!(scene.blocks[0].jitter > 0.0);
    assert_ne!(scene.blocks[0].seed, 0);
    assert!(scene.emitters[0].rate.is_some());

    let params = pour_params();
    let block_count = scene.blocks[0].particle_count(params.particle_spacing);
    let mut world = World::new(scene, params, &Limits::default()).unwrap();
    assert_eq!(world.particle_count(), block_count);
    assert_eq!(world.stats().outside, 0);
    for step in 1..=20 {
        let stats = world.step();
        assert_eq!(stats.outside, 0, "step {step}: particles escaped");
        assert_eq!(stats.status, WorldStatus::Running, "step {step}");
    }
    assert!(
        world.particle_count() > block_count,
        "the emitter should have poured: {} particles, the block alone {block_count}",
        world.particle_count()
    );
}
