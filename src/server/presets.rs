//! `GET /api/v1/presets`: the scenes a session can be created from, with the parameters each
//! was tuned with, so a client (the viewer's create form) can offer them without hard-coding.

use axum::Json;
use serde::Serialize;
use utoipa::ToSchema;

use pbf_sim::{Preset, SimParams};

/// One preset as the API lists it.
#[derive(Debug, Serialize, ToSchema)]
pub struct PresetInfo {
    /// The name to give as `scene` when creating or resetting a session.
    pub name: &'static str,
    /// One sentence for people.
    pub description: &'static str,
    /// Particles it holds when `particles` is not given.
    pub particles: usize,
    /// The parameters it was tuned with (what a session created from it starts with).
    #[schema(schema_with = super::schemas::sim_params)]
    pub params: SimParams,
}

/// `GET /api/v1/presets`.
#[utoipa::path(
    get,
    path = "/api/v1/presets",
    operation_id = "list_presets",
    tag = "sessions",
    summary = "List the scene presets",
    description = "Every preset a session can be created from, in the order they are offered to \
                   users, with its default particle count and the parameters it was tuned with.",
    responses((status = 200, description = "The presets", body = [PresetInfo]))
)]
pub async fn list() -> Json<Vec<PresetInfo>> {
    Json(
        Preset::ALL
            .into_iter()
            .map(|preset| PresetInfo {
                name: preset.name(),
                description: preset.description(),
                particles: preset.default_particles(),
                params: preset.params(),
            })
            .collect(),
    )
}
