//! Changing a running session's parameters from a JSON subset: what `PATCH
//! /api/v1/sessions/{id}/params` and the Foxglove endpoint's `setParameters` both do, so the
//! two validate alike and refuse with the same error.

use axum::http::StatusCode;
use serde_json::Value;

use super::error::{ApiError, ErrorCode};
use super::session::{Command, Session, Snapshot};
use pbf_proto::overrides;

/// Applies `overrides` (any subset of the parameters, a `material` key included) over the
/// session's parameters in force, and hands the result to its runner. Refuses what
/// `overrides::apply` refuses (a field out of range, unknown, of the wrong type) and a change
/// of `particle_spacing` (it needs a reset), naming the field.
pub async fn set_params(session: &Session, overrides: &Value) -> Result<Snapshot, ApiError> {
    let current = session.snapshot().params;
    let params = overrides::apply(&current, overrides)?;
    if params.particle_spacing != current.particle_spacing {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            ErrorCode::NeedsReset,
            format!(
                "particle_spacing fixes the particles and cannot change on a running session: \
                 POST /api/v1/sessions/{}/reset with the new params",
                session.id
            ),
        )
        .with_field("particle_spacing"));
    }
    Ok(session
        .ask(|reply| Command::SetParams(params, reply))
        .await?)
}
