//! The API's one error shape: `{"error": {"code", "message", "field"}}` with a 4xx status for
//! the client's mistakes.

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Serialize;
use utoipa::ToSchema;

use pbf_proto::overrides::OverrideError;
use pbf_record::RecordError;
use pbf_sim::SimError;

/// An error answered to a client.
#[derive(Debug, Clone, PartialEq)]
pub struct ApiError {
    /// HTTP status.
    pub status: StatusCode,
    /// Machine-readable code (`not_found`, `invalid_parameter`, ...).
    pub code: &'static str,
    /// For people: what is wrong and what is allowed.
    pub message: String,
    /// The offending field, when there is one.
    pub field: Option<String>,
}

/// The JSON body of every error: `{"error": {"code", "message", "field"}}`. An `ApiError`
/// answers with this very type, so the OpenAPI schema derived from it is the wire shape.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[schema(example = json!({"error": {
    "code": "invalid_parameter",
    "message": "iterations = 0 is out of range: allowed [1, 100]",
    "field": "iterations"
}}))]
pub struct ErrorBody {
    /// What went wrong.
    pub error: ErrorDetail,
}

/// The inside of an `ErrorBody`.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct ErrorDetail {
    /// Machine-readable code: `malformed_json`, `unauthorized`, `not_found`,
    /// `invalid_transition`, `body_too_large`, `invalid_body`, `invalid_parameter`,
    /// `unknown_parameter`, `unknown_material`, `invalid_scene`, `unknown_preset`, `needs_reset`,
    /// `limit_reached`, `unavailable`, `invalid_name`, `name_taken`, `not_a_recording`,
    /// `recording_failed`, `internal`.
    pub code: String,
    /// For people: what is wrong and what is allowed.
    pub message: String,
    /// The offending field, when there is one; absent otherwise (never null).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub field: Option<String>,
}

impl ApiError {
    /// An error with no field.
    pub fn new(status: StatusCode, code: &'static str, message: impl Into<String>) -> Self {
        Self {
            status,
            code,
            message: message.into(),
            field: None,
        }
    }

    /// 404: no session with that id.
    pub fn no_session(id: &str) -> Self {
        Self::new(
            StatusCode::NOT_FOUND,
            "not_found",
            format!("no session {id:?}"),
        )
    }

    /// 409: the session's state does not allow that.
    pub fn conflict(message: impl Into<String>) -> Self {
        Self::new(StatusCode::CONFLICT, "invalid_transition", message)
    }

    /// 429: a configured limit is reached.
    pub fn limit(message: impl Into<String>) -> Self {
        Self::new(StatusCode::TOO_MANY_REQUESTS, "limit_reached", message)
    }

    /// 400: the body is not the JSON it should be.
    pub fn bad_json(message: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, "malformed_json", message)
    }

    /// 500: a task of the server's own failed (a panic in a blocking task); never the
    /// client's mistake.
    pub fn internal(message: impl Into<String>) -> Self {
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", message)
    }

    /// The answer for a blocking task that did not finish (it panicked or was cancelled).
    pub fn joined(e: tokio::task::JoinError) -> Self {
        Self::internal(format!("a server task failed: {e}"))
    }

    /// Names the offending field.
    pub fn with_field(mut self, field: impl Into<String>) -> Self {
        self.field = Some(field.into());
        self
    }
}

impl From<SimError> for ApiError {
    fn from(e: SimError) -> Self {
        let status = match e {
            SimError::TooManyParticles { .. } => StatusCode::TOO_MANY_REQUESTS,
            _ => StatusCode::UNPROCESSABLE_ENTITY,
        };
        let code = match e {
            SimError::InvalidParam { .. } => "invalid_parameter",
            SimError::InvalidScene { .. } => "invalid_scene",
            SimError::TooManyParticles { .. } => "limit_reached",
            SimError::UnknownPreset { .. } => "unknown_preset",
            SimError::UnknownMaterial { .. } => "unknown_material",
        };
        let field = e.field().to_string();
        ApiError::new(status, code, e.to_string()).with_field(field)
    }
}

impl From<OverrideError> for ApiError {
    fn from(e: OverrideError) -> Self {
        match e {
            OverrideError::Invalid(sim) => sim.into(),
            other => {
                let field = other.field().map(str::to_string);
                let code = match other {
                    OverrideError::Unknown { .. } => "unknown_parameter",
                    _ => "invalid_parameter",
                };
                let mut error =
                    ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, code, other.to_string());
                error.field = field.filter(|f| !f.is_empty());
                error
            }
        }
    }
}

/// The last component of a path, for messages to clients: the server's directories are its
/// own business.
fn file_part(path: &str) -> String {
    std::path::Path::new(path)
        .file_name()
        .map_or_else(|| path.to_string(), |n| n.to_string_lossy().into_owned())
}

impl From<RecordError> for ApiError {
    fn from(e: RecordError) -> Self {
        let message = match &e {
            RecordError::NotARecording { path, why } => {
                format!(
                    "{} is not a pbf-server MCAP recording: {why}",
                    file_part(path)
                )
            }
            RecordError::Io { path, source } => {
                format!("i/o error on {}: {source}", file_part(path))
            }
            RecordError::Corrupt { path, why } => {
                format!("{} is damaged: {why}", file_part(path))
            }
            other => other.to_string(),
        };
        match e {
            RecordError::InvalidName { .. } => {
                ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid_name", message)
                    .with_field("name")
            }
            RecordError::Exists(_) => {
                ApiError::new(StatusCode::CONFLICT, "name_taken", message).with_field("name")
            }
            RecordError::NotFound(_) => ApiError::new(StatusCode::NOT_FOUND, "not_found", message),
            // Deleted between the check and the open (a concurrent DELETE).
            RecordError::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
                ApiError::new(StatusCode::NOT_FOUND, "not_found", message)
            }
            RecordError::NotARecording { .. }
            | RecordError::Malformed { .. }
            | RecordError::Corrupt { .. } => {
                ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "not_a_recording", message)
                    .with_field("recording")
            }
            // The server's own trouble (disk, permissions), not the client's.
            _ => ApiError::new(
                StatusCode::INTERNAL_SERVER_ERROR,
                "recording_failed",
                message,
            ),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = ErrorBody {
            error: ErrorDetail {
                code: self.code.to_string(),
                message: self.message,
                field: self.field,
            },
        };
        (self.status, Json(body)).into_response()
    }
}
