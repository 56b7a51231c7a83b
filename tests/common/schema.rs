//! The one JSON Schema validator of the tests: the `jsonschema` crate (draft 2020-12) over a
//! whole document (proto/openapi.json, proto/scene.schema.json, proto/params.schema.json), with
//! the three rules the tests hold the documents to beyond the standard:
//!
//! - closed objects: an object may carry only the properties its schema names, whether or not
//!   the schema says `additionalProperties: false`, so a field the code sends and the document
//!   does not describe is an error too (utoipa leaves the server's answer schemas open);
//! - integers are written as integers: `3.0` is no `integer` (the standard lets it be one), so
//!   an integer field that the code starts writing as a float is caught;
//! - [`Numbers::AsF32`]: numbers compared as serde reads them into `f32` fields, for values
//!   made with `serde_json::to_value` (which widens an `f32` 0.1 to 0.10000000149011612).

use serde_json::{Map, Number, Value};

/// The URI the document is registered under; its local `$ref`s (`#/...`) are rewritten to it.
/// `.invalid` is reserved and never resolves; nothing is fetched anyway (no retriever is built
/// in without the crate's default features).
const DOCUMENT_URI: &str = "https://pbf-server.invalid/document.json";

/// The keyword marking an `integer` schema, checked by [`IntegerLiteral`].
const INTEGER_LITERAL: &str = "x-pbf-integer-literal";

/// How the numbers of the document and of the checked values are compared.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Numbers {
    /// As JSON has them (`f64`): for bodies the server wrote as text.
    AsWritten,
    /// As the `f32` each rounds to, on both sides: for values from `serde_json::to_value` of
    /// `f32` fields, checked against bounds that serde reads into `f32` too.
    AsF32,
}

/// A schema document, ready to check values against any schema in it or referring into it.
pub struct SchemaDocument {
    /// The document as given.
    original: Value,
    /// The document with the rules above applied, registered under [`DOCUMENT_URI`].
    registry: jsonschema::Registry<'static>,
    /// How numbers compare.
    numbers: Numbers,
}

impl SchemaDocument {
    /// Prepares `document` (closing its objects, marking its integers, rounding its numbers
    /// per `numbers`) and registers it, so that its `$ref`s resolve.
    pub fn new(document: &Value, numbers: Numbers) -> SchemaDocument {
        let prepared = prepare(document.clone(), numbers);
        let registry = jsonschema::Registry::new()
            .draft(jsonschema::Draft::Draft202012)
            .add(DOCUMENT_URI, prepared)
            .and_then(|builder| builder.prepare())
            .unwrap_or_else(|e| panic!("the schema document does not register: {e}"));
        SchemaDocument {
            original: document.clone(),
            registry,
            numbers,
        }
    }

    /// The document as given (to look up operations, properties and defaults in).
    pub fn document(&self) -> &Value {
        &self.original
    }

    /// Every way `value` misfits `schema` (a node of the document, or one like
    /// `{"$ref": "#/components/schemas/ErrorBody"}` that refers into it), each with the JSON
    /// pointer of the misfit part; empty when it fits.
    pub fn problems(&self, schema: &Value, value: &Value) -> Vec<String> {
        let schema = absolute_refs(prepare(schema.clone(), self.numbers));
        let validator = jsonschema::options()
            .with_draft(jsonschema::Draft::Draft202012)
            .with_registry(&self.registry)
            .with_keyword(INTEGER_LITERAL, |_, _, _| Ok(Box::new(IntegerLiteral)))
            .build(&schema)
            .unwrap_or_else(|e| panic!("the schema {schema} does not compile: {e}"));
        let value = rounded(value.clone(), self.numbers);
        let problems: Vec<String> = validator
            .iter_errors(&value)
            .map(|error| format!("{}: {error}", error.instance_path()))
            .collect();
        problems
    }

    /// `Ok` when `value` fits `schema` (as [`SchemaDocument::problems`]); else every misfit,
    /// one a line.
    pub fn check(&self, schema: &Value, value: &Value) -> Result<(), String> {
        let problems = self.problems(schema, value);
        if problems.is_empty() {
            Ok(())
        } else {
            Err(problems.join("\n"))
        }
    }
}

/// The keywords whose values are data, not schemas: nothing inside them is closed or marked.
const DATA_KEYWORDS: [&str; 5] = ["enum", "const", "default", "examples", "example"];

/// `node` with the rules applied to it and to every schema inside it: objects closed, integers
/// marked, numbers rounded per `numbers`. The map under `properties` holds property names, not
/// keywords: only its values are schemas.
fn prepare(node: Value, numbers: Numbers) -> Value {
    match node {
        Value::Object(map) => {
            let mut out = Map::new();
            for (key, value) in map {
                let value = if key == "properties" {
                    match value {
                        Value::Object(properties) => Value::Object(
                            properties
                                .into_iter()
                                .map(|(name, schema)| (name, prepare(schema, numbers)))
                                .collect(),
                        ),
                        other => other,
                    }
                } else if DATA_KEYWORDS.contains(&key.as_str()) {
                    rounded(value, numbers)
                } else {
                    prepare(value, numbers)
                };
                out.insert(key, value);
            }
            if out.get("properties").is_some_and(Value::is_object)
                && !out.contains_key("additionalProperties")
            {
                out.insert("additionalProperties".into(), Value::Bool(false));
            }
            let integer = match out.get("type") {
                Some(Value::String(name)) => name == "integer",
                Some(Value::Array(names)) => names.iter().any(|name| name == "integer"),
                _ => false,
            };
            if integer {
                out.insert(INTEGER_LITERAL.into(), Value::Bool(true));
            }
            Value::Object(out)
        }
        Value::Array(items) => Value::Array(
            items
                .into_iter()
                .map(|item| prepare(item, numbers))
                .collect(),
        ),
        other => rounded(other, numbers),
    }
}

/// `value` with every non-integer number replaced by the shortest decimal of the `f32` it
/// rounds to (under [`Numbers::AsF32`]): two numbers then compare as their `f32`s do.
/// Integers stay as they are (an `f32` would lose a `u64` seed's digits).
fn rounded(value: Value, numbers: Numbers) -> Value {
    if numbers == Numbers::AsWritten {
        return value;
    }
    match value {
        Value::Number(n) if !n.is_i64() && !n.is_u64() => {
            let wide = n.as_f64().expect("a float");
            let narrow = wide as f32;
            // Rust prints the shortest decimal that reads back as the same f32.
            let shortest: f64 = narrow.to_string().parse().expect("a decimal");
            match Number::from_f64(shortest) {
                Some(m) if narrow.is_finite() => Value::Number(m),
                _ => Value::Number(n),
            }
        }
        Value::Array(items) => Value::Array(
            items
                .into_iter()
                .map(|item| rounded(item, numbers))
                .collect(),
        ),
        Value::Object(map) => Value::Object(
            map.into_iter()
                .map(|(key, item)| (key, rounded(item, numbers)))
                .collect(),
        ),
        other => other,
    }
}

/// `node` with its local `$ref`s (`#/...`) pointing into the registered document: a node
/// checked on its own has no document around it.
fn absolute_refs(node: Value) -> Value {
    match node {
        Value::Object(map) => Value::Object(
            map.into_iter()
                .map(|(key, value)| match (key.as_str(), value) {
                    ("$ref", Value::String(target)) if target.starts_with('#') => {
                        (key, Value::String(format!("{DOCUMENT_URI}{target}")))
                    }
                    (_, value) => (key, absolute_refs(value)),
                })
                .collect(),
        ),
        Value::Array(items) => Value::Array(items.into_iter().map(absolute_refs).collect()),
        other => other,
    }
}

/// The check behind [`INTEGER_LITERAL`]: a number must be written as an integer (no fraction,
/// no exponent). Anything else passes here; `type` says whether it may be there at all.
struct IntegerLiteral;

impl<'i> jsonschema::Keyword<'i> for IntegerLiteral {
    fn validate(&self, instance: &'i Value) -> Result<(), jsonschema::ValidationError<'i>> {
        if jsonschema::Keyword::is_valid(self, instance) {
            Ok(())
        } else {
            Err(jsonschema::ValidationError::custom(format!(
                "{instance} is not written as an integer"
            )))
        }
    }

    fn is_valid(&self, instance: &'i Value) -> bool {
        !instance.is_number() || instance.is_i64() || instance.is_u64()
    }
}
