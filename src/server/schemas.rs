//! The schemas of the API's types that are not derived: references to the embedded JSON
//! Schemas of the solver's parameters and scenes (`proto/params.schema.json`,
//! `proto/scene.schema.json`), the `ParamsDocument` component, the scene spec, the stream's
//! `encoding` parameter and the doc-only mirrors of the solver's statistics. Types anywhere in
//! the server point their `#[schema(...)]` attributes here; `openapi.rs` assembles the document.
//!
//! `pbf_sim` depends on nothing but std, glam, rayon and serde (`tests/tidy.rs`), so no sim
//! type derives `ToSchema`: see `openapi.rs` for how each is described instead.

use serde_json::Value;
use utoipa::openapi::schema::{ObjectBuilder, OneOfBuilder, Schema, Type};
use utoipa::openapi::{Ref, RefOr};

use pbf_proto::overrides::MATERIAL_KEY;
use pbf_proto::{Channel, Encoding};
use pbf_sim::{Material, Preset};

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
pub(crate) fn params_document(sim_params: &Value) -> Value {
    let mut document = sim_params.clone();
    let names: Vec<&str> = Material::ALL.iter().map(|m| m.name()).collect();
    let list = Material::ALL
        .iter()
        .map(|m| match m.viscoelasticity() {
            None => format!(
                "{} ({} kg/m³, {} Pa·s)",
                m.name(),
                m.rest_density(),
                m.viscosity()
            ),
            Some(v) => format!(
                "{} ({} kg/m³, {} Pa·s solvent, conformation: G {} Pa, lambda {} s, yield \
                     {} Pa)",
                m.name(),
                m.rest_density(),
                m.viscosity(),
                v.elastic_modulus,
                v.relaxation_time,
                v.yield_stress
            ),
        })
        .collect::<Vec<_>>()
        .join(", ");
    document["title"] = Value::String(PARAMS_DOCUMENT.to_string());
    document["description"] = Value::String(format!(
        "Any subset of the parameters (SimParams, proto/params.schema.json), optionally with \
         `material`: a named fluid whose `rest_density`, `viscosity` and rheology are applied first, \
         over the base; every other field given overrides it, whatever the order of the keys. \
         Unknown fields are refused. Materials (GET /api/v1/materials): {list}."
    ));
    document["properties"][MATERIAL_KEY] = serde_json::json!({
        "type": "string",
        "enum": names,
        "description": "A material: sets `rest_density` (kg/m³), `viscosity` (Pa·s) and \
                        `rheology` (with a viscoelastic one's `elastic_modulus`, \
                        `relaxation_time` and `yield_stress`) before the other fields of this \
                        document. An unknown name is refused \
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
        /// Mean over the particles of tr(c) - 3 for their conformation tensors c: how
        /// stretched the polymer is on average (0 at rest and without the conformation model).
        mean_stretch: Option<f64>,
        /// Time per stage of this step, ms.
        stage_ms: StageTimes,
        /// Running or diverged.
        status: WorldStatus,
    }
}

/// The stream's `encoding` query parameter: the names of [`Encoding::ALL`].
pub(crate) struct EncodingName;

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

/// The stream's `channel` query parameter: the names of [`Channel::ALL`], or `none`.
pub(crate) struct ChannelName;

impl utoipa::PartialSchema for ChannelName {
    fn schema() -> RefOr<Schema> {
        let names = Channel::ALL.iter().map(|c| c.as_str()).chain(["none"]);
        ObjectBuilder::new()
            .schema_type(Type::String)
            .enum_values(Some(names))
            .default(Some("none".into()))
            .into()
    }
}

impl utoipa::ToSchema for ChannelName {}
