//! The JSON body extractor of every handler that takes a body: each of its failures is an
//! [`ApiError`] in the API's one error shape, never the framework's plain-text rejection.

use axum::extract::{FromRequest, Request};
use axum::http::{header, StatusCode};
use serde::de::DeserializeOwned;
use serde_json::Value;

use super::error::{ApiError, ErrorCode};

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
        let bytes = read_body(req, state).await?;
        if bytes.is_empty() {
            return parse(b"{}").map(JsonBody);
        }
        if !declared_json {
            return Err(ApiError::new(
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                ErrorCode::UnsupportedMediaType,
                "a request body must be JSON with Content-Type: application/json",
            ));
        }
        parse(&bytes).map(JsonBody)
    }
}

/// The body of a request that takes none (`POST .../pause {}`), read to its end and dropped.
/// hyper closes a keep-alive connection whose request body was left unread when the rest of
/// it has not arrived yet as the answer goes out, and the client's next request on that
/// connection then fails without an answer ("server disconnected"): the Python client's
/// sweep met that in CI, about once in ten runs.
pub struct UnreadBody;

impl<S: Send + Sync> FromRequest<S> for UnreadBody {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, ApiError> {
        read_body(req, state).await.map(|_| UnreadBody)
    }
}

/// The whole body, within the limit (`--max-body-bytes`: 413 past it).
async fn read_body<S: Send + Sync>(req: Request, state: &S) -> Result<axum::body::Bytes, ApiError> {
    axum::body::Bytes::from_request(req, state)
        .await
        .map_err(|e| {
            if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
                ApiError::new(
                    StatusCode::PAYLOAD_TOO_LARGE,
                    ErrorCode::BodyTooLarge,
                    "the request body is larger than the limit (--max-body-bytes)",
                )
            } else {
                ApiError::bad_json(e.body_text())
            }
        })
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
        return Err(ApiError::invalid_body("the body must be a JSON object"));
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
        let mut error = ApiError::invalid_body(inner);
        error.field = field;
        error
    })
}
