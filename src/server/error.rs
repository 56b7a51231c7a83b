//! The API's one error shape: `{"error": {"code", "message", "field"}}` with a 4xx status for
//! the client's mistakes and a 5xx for the server's own. Every machine-readable code is an
//! [`ErrorCode`]; the session core's refusals ([`SessionError`]) and a failed blocking task
//! ([`tokio::task::JoinError`]) become an [`ApiError`] here and nowhere else.

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Serialize;
use utoipa::ToSchema;

use super::session_error::{record_message, SessionError};
use pbf_proto::overrides::OverrideError;
use pbf_record::RecordError;
use pbf_sim::SimError;

/// The machine-readable code of an error: what a client switches on. Serialised as the
/// snake_case name (`not_found`, `invalid_parameter`, ...); these names are the wire codes and
/// never change.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    /// 400: the body is not JSON.
    MalformedJson,
    /// 401: the server runs with `--token` and the request did not carry it.
    Unauthorized,
    /// 403: the request names a host that is not one of `--allowed-host`.
    HostNotAllowed,
    /// 403: the request comes from a page of another origin than the server's own and
    /// `--cors-origin`.
    OriginNotAllowed,
    /// 404: no such session, recording, route or file.
    NotFound,
    /// 409: the session's state does not allow that, or its runner has stopped.
    InvalidTransition,
    /// 413: the body is larger than `--max-body-bytes`.
    BodyTooLarge,
    /// 415: a body came without `Content-Type: application/json`.
    UnsupportedMediaType,
    /// 422: the body is not the fields it should be.
    InvalidBody,
    /// 422 (400 for an unreadable query string): a value is out of range or of the wrong type.
    InvalidParameter,
    /// 422: a parameter or query key that does not exist.
    UnknownParameter,
    /// 422: no material of that name.
    UnknownMaterial,
    /// 422: the scene is invalid.
    InvalidScene,
    /// 422: no preset of that name.
    UnknownPreset,
    /// 422: the change (`particle_spacing`) needs a reset, not a PATCH.
    NeedsReset,
    /// 429: a configured limit is reached.
    LimitReached,
    /// 503: a runner or replay thread could not be started.
    Unavailable,
    /// 422: not a valid recording name.
    InvalidName,
    /// 409: a recording of that name exists.
    NameTaken,
    /// 422: the file is not a pbf-server MCAP recording (or is damaged, or holds no frame).
    NotARecording,
    /// 500: the server could not write or read its data directory.
    RecordingFailed,
    /// 500: the server's own failure (a panic in one of its tasks); never the client's
    /// mistake.
    Internal,
}

/// An error answered to a client.
#[derive(Debug, Clone, PartialEq)]
pub struct ApiError {
    /// HTTP status.
    pub status: StatusCode,
    /// Machine-readable code.
    pub code: ErrorCode,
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
    /// Machine-readable code: one of the `ErrorCode` names.
    pub code: ErrorCode,
    /// For people: what is wrong and what is allowed.
    pub message: String,
    /// The offending field, when there is one; absent otherwise (never null).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub field: Option<String>,
}

impl ApiError {
    /// An error with no field.
    pub fn new(status: StatusCode, code: ErrorCode, message: impl Into<String>) -> Self {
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
            ErrorCode::NotFound,
            format!("no session {id:?}"),
        )
    }

    /// 409: the session's state does not allow that.
    pub fn conflict(message: impl Into<String>) -> Self {
        Self::new(StatusCode::CONFLICT, ErrorCode::InvalidTransition, message)
    }

    /// 429: a configured limit is reached.
    pub fn limit(message: impl Into<String>) -> Self {
        Self::new(
            StatusCode::TOO_MANY_REQUESTS,
            ErrorCode::LimitReached,
            message,
        )
    }

    /// 400: the body is not the JSON it should be.
    pub fn bad_json(message: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, ErrorCode::MalformedJson, message)
    }

    /// 422 `invalid_body`: the body is not the fields it should be.
    pub fn invalid_body(message: impl Into<String>) -> Self {
        Self::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            ErrorCode::InvalidBody,
            message,
        )
    }

    /// 422 `invalid_parameter` for a bad value of `field`.
    pub fn invalid_parameter(field: &str, message: impl Into<String>) -> Self {
        Self::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            ErrorCode::InvalidParameter,
            message,
        )
        .with_field(field)
    }

    /// 422 `invalid_parameter`: `field = value is out of range: allowed {allowed}`.
    pub fn out_of_range(field: &str, value: impl std::fmt::Display, allowed: &str) -> Self {
        Self::invalid_parameter(
            field,
            format!("{field} = {value} is out of range: allowed {allowed}"),
        )
    }

    /// 500: a task of the server's own failed; never the client's mistake.
    pub fn internal(message: impl Into<String>) -> Self {
        Self::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            ErrorCode::Internal,
            message,
        )
    }

    /// Names the offending field.
    pub fn with_field(mut self, field: impl Into<String>) -> Self {
        self.field = Some(field.into());
        self
    }
}

/// A blocking task (`spawn_blocking`) that did not finish: it panicked, or the runtime is
/// shutting down and cancelled it. The server's own failure, so a logged 500 `internal`, never
/// a 4xx the client would retry differently.
impl From<tokio::task::JoinError> for ApiError {
    fn from(e: tokio::task::JoinError) -> Self {
        tracing::error!("a blocking server task failed: {e}");
        ApiError::internal(format!("a server task failed: {e}"))
    }
}

impl From<SessionError> for ApiError {
    fn from(e: SessionError) -> Self {
        match e {
            SessionError::InvalidTransition(_) | SessionError::Stopped => {
                ApiError::conflict(e.to_string())
            }
            SessionError::Sim(sim) => sim.into(),
            SessionError::Record(record) => record.into(),
            SessionError::OutOfRecording { field, .. } => {
                ApiError::invalid_parameter(field, e.to_string())
            }
            SessionError::Gpu(_) => ApiError::invalid_parameter("backend", e.to_string()),
            SessionError::Unavailable { .. } => ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                ErrorCode::Unavailable,
                e.to_string(),
            ),
        }
    }
}

impl From<SimError> for ApiError {
    fn from(e: SimError) -> Self {
        let status = match e {
            SimError::TooManyParticles { .. } => StatusCode::TOO_MANY_REQUESTS,
            _ => StatusCode::UNPROCESSABLE_ENTITY,
        };
        let code = match e {
            SimError::InvalidParam { .. } => ErrorCode::InvalidParameter,
            SimError::InvalidScene { .. } => ErrorCode::InvalidScene,
            SimError::TooManyParticles { .. } => ErrorCode::LimitReached,
            SimError::UnknownPreset { .. } => ErrorCode::UnknownPreset,
            SimError::UnknownMaterial { .. } => ErrorCode::UnknownMaterial,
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
                    OverrideError::Unknown { .. } => ErrorCode::UnknownParameter,
                    _ => ErrorCode::InvalidParameter,
                };
                let mut error =
                    ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, code, other.to_string());
                error.field = field.filter(|f| !f.is_empty());
                error
            }
        }
    }
}

impl From<RecordError> for ApiError {
    fn from(e: RecordError) -> Self {
        let message = record_message(&e);
        match e {
            RecordError::InvalidName { .. } => ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                ErrorCode::InvalidName,
                message,
            )
            .with_field("name"),
            RecordError::Exists(_) => {
                ApiError::new(StatusCode::CONFLICT, ErrorCode::NameTaken, message)
                    .with_field("name")
            }
            RecordError::NotFound(_) => {
                ApiError::new(StatusCode::NOT_FOUND, ErrorCode::NotFound, message)
            }
            // Deleted between the check and the open (a concurrent DELETE).
            RecordError::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
                ApiError::new(StatusCode::NOT_FOUND, ErrorCode::NotFound, message)
            }
            RecordError::NotARecording { .. }
            | RecordError::Malformed { .. }
            | RecordError::Corrupt { .. } => ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                ErrorCode::NotARecording,
                message,
            )
            .with_field("recording"),
            // The server's own trouble (disk, permissions), not the client's.
            _ => ApiError::new(
                StatusCode::INTERNAL_SERVER_ERROR,
                ErrorCode::RecordingFailed,
                message,
            ),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = ErrorBody {
            error: ErrorDetail {
                code: self.code,
                message: self.message,
                field: self.field,
            },
        };
        (self.status, Json(body)).into_response()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every code with its wire name: what clients switch on, so none may change.
    const WIRE: [(ErrorCode, &str); 22] = [
        (ErrorCode::MalformedJson, "malformed_json"),
        (ErrorCode::Unauthorized, "unauthorized"),
        (ErrorCode::HostNotAllowed, "host_not_allowed"),
        (ErrorCode::OriginNotAllowed, "origin_not_allowed"),
        (ErrorCode::NotFound, "not_found"),
        (ErrorCode::InvalidTransition, "invalid_transition"),
        (ErrorCode::BodyTooLarge, "body_too_large"),
        (ErrorCode::UnsupportedMediaType, "unsupported_media_type"),
        (ErrorCode::InvalidBody, "invalid_body"),
        (ErrorCode::InvalidParameter, "invalid_parameter"),
        (ErrorCode::UnknownParameter, "unknown_parameter"),
        (ErrorCode::UnknownMaterial, "unknown_material"),
        (ErrorCode::InvalidScene, "invalid_scene"),
        (ErrorCode::UnknownPreset, "unknown_preset"),
        (ErrorCode::NeedsReset, "needs_reset"),
        (ErrorCode::LimitReached, "limit_reached"),
        (ErrorCode::Unavailable, "unavailable"),
        (ErrorCode::InvalidName, "invalid_name"),
        (ErrorCode::NameTaken, "name_taken"),
        (ErrorCode::NotARecording, "not_a_recording"),
        (ErrorCode::RecordingFailed, "recording_failed"),
        (ErrorCode::Internal, "internal"),
    ];

    #[test]
    fn every_code_serialises_to_its_wire_string() {
        for (code, wire) in WIRE {
            assert_eq!(serde_json::to_value(code).unwrap(), wire, "{code:?}");
        }
        // The match has no `_` arm: a new variant fails to compile here until it is listed.
        let listed = |code: ErrorCode| match code {
            ErrorCode::MalformedJson
            | ErrorCode::Unauthorized
            | ErrorCode::HostNotAllowed
            | ErrorCode::OriginNotAllowed
            | ErrorCode::NotFound
            | ErrorCode::InvalidTransition
            | ErrorCode::BodyTooLarge
            | ErrorCode::UnsupportedMediaType
            | ErrorCode::InvalidBody
            | ErrorCode::InvalidParameter
            | ErrorCode::UnknownParameter
            | ErrorCode::UnknownMaterial
            | ErrorCode::InvalidScene
            | ErrorCode::UnknownPreset
            | ErrorCode::NeedsReset
            | ErrorCode::LimitReached
            | ErrorCode::Unavailable
            | ErrorCode::InvalidName
            | ErrorCode::NameTaken
            | ErrorCode::NotARecording
            | ErrorCode::RecordingFailed
            | ErrorCode::Internal => WIRE.iter().any(|(c, _)| *c == code),
        };
        assert!(WIRE.iter().all(|(code, _)| listed(*code)));
    }

    #[tokio::test]
    async fn a_panicking_blocking_task_is_a_500_internal() {
        let joined = tokio::task::spawn_blocking(|| panic!("a bug in a blocking task")).await;
        let error = ApiError::from(joined.expect_err("the task panicked"));
        assert_eq!(error.status, StatusCode::INTERNAL_SERVER_ERROR);
        assert_eq!(error.code, ErrorCode::Internal);
        let body = serde_json::to_value(ErrorBody {
            error: ErrorDetail {
                code: error.code,
                message: error.message,
                field: error.field,
            },
        })
        .unwrap();
        assert_eq!(body["error"]["code"], "internal");
    }

    #[test]
    fn the_runners_refusals_keep_their_statuses_and_codes() {
        let refused = ApiError::from(SessionError::Stopped);
        assert_eq!(
            (refused.status, refused.code),
            (StatusCode::CONFLICT, ErrorCode::InvalidTransition)
        );
        assert_eq!(refused.message, "the session has stopped");
        let outside = ApiError::from(SessionError::OutOfRecording {
            field: "step",
            value: 7.0,
            allowed: "[0, 5]".into(),
        });
        assert_eq!(
            (outside.status, outside.code, outside.field.as_deref()),
            (
                StatusCode::UNPROCESSABLE_ENTITY,
                ErrorCode::InvalidParameter,
                Some("step")
            )
        );
        assert_eq!(
            outside.message,
            "step = 7 is outside the recording: allowed [0, 5]"
        );
    }
}
