//! Recording to MCAP, reading recordings back, recovering unfinished ones.
//!
//! Plain std threads and files: no async runtime, no HTTP (`tests/tidy.rs` checks it). The
//! server drives this module from its runner threads and off its async workers.
//!
//! # A recording
//! One MCAP file (zstd chunks, summary and index when finished) with three channels, a fourth
//! for viscoelastic runs, and one metadata record:
//! - [`PARTICLES_TOPIC`]: `foxglove.PointCloud` in protobuf ([`pointcloud`]), one message per
//!   recorded step; the message's `sequence` is the step (mod 2³²), its `log_time` and
//!   `publish_time` the simulated time in nanoseconds.
//! - [`STATS_TOPIC`]: the step's statistics as JSON (schema [`STATS_SCHEMA`]), same log time.
//! - [`CONFORMATION_TOPIC`], only while the world carries conformation tensors: each
//!   particle's tensor and stretch as a `foxglove.PointCloud` ([`conformation`]), written just
//!   before the step's `/particles` message, same log time and sequence.
//! - [`PARAMS_TOPIC`]: the parameters as JSON (schema: `proto/params.schema.json`), at the
//!   start and at every change, logged at the simulated time from which they apply.
//! - Metadata [`METADATA_NAME`]: `scene` and `params` (JSON), `session`, `server_version`,
//!   `started` (RFC 3339 UTC), `every` and `speed`.
//!
//! # Layout
//! - [`names`]: file names a client may choose. [`pointcloud`]: the protobuf encoding.
//!   [`conformation`]: the tensors' message, a point cloud with more fields.
//! - [`writer`]: the recorder and its writer thread. [`reader`]: open, seek and read back.
//! - [`recover`]: an unfinished file into a finished, indexed one. [`catalog`]: the data
//!   directory's listing. [`error`]: [`RecordError`].
//! - [`bounded`]: reading any bytes with bounded memory and time, never a panic: the limits
//!   every length in a file is checked against, the summary and linear reads built on them.

// Every public item carries a doc comment (with units and defaults where it has them); the
// compiler checks it, clippy's -D warnings makes it an error.
#![warn(missing_docs)]

pub mod bounded;
pub mod catalog;
pub mod conformation;
pub mod error;
pub mod names;
pub mod pointcloud;
pub mod reader;
pub mod recover;
pub mod writer;

pub use error::RecordError;
pub use reader::{Entry, Recording};
pub use writer::{FrameIn, RecordOptions, Recorder, RecorderState, RecorderStatus, RecordingStart};

/// The particles' topic.
pub const PARTICLES_TOPIC: &str = "/particles";
/// The statistics' topic.
pub const STATS_TOPIC: &str = "/stats";
/// The conformation tensors' topic (viscoelastic runs only).
pub const CONFORMATION_TOPIC: &str = "/conformation";
/// The parameters' topic.
pub const PARAMS_TOPIC: &str = "/params";
/// The name of the metadata record this server writes.
pub const METADATA_NAME: &str = "pbf-server";

/// The JSON Schema of the parameters (`/params`), the normative one.
pub const PARAMS_SCHEMA: &str = include_str!("../../../proto/params.schema.json");

/// The JSON Schema of a `/stats` message (a step's statistics), so Foxglove can plot it.
pub const STATS_SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "pbf.StepStats",
  "description": "Statistics of the state after a step",
  "type": "object",
  "properties": {
    "step": {"type": "integer", "description": "steps taken"},
    "time": {"type": "number", "description": "simulated time, s"},
    "particles": {"type": "integer"},
    "mean_compression": {"type": ["number", "null"], "description": "mean max(rho/rho0 - 1, 0)"},
    "max_compression": {"type": ["number", "null"]},
    "mean_density_error": {"type": ["number", "null"], "description": "mean rho/rho0 - 1"},
    "kinetic_energy": {"type": ["number", "null"], "description": "J"},
    "max_speed": {"type": ["number", "null"], "description": "m/s"},
    "outside": {"type": "integer"},
    "mean_neighbours": {"type": ["number", "null"]},
    "viscosity_iterations": {"type": "integer", "description": "CG iterations of the viscosity solve in the step"},
    "viscosity_residual": {"type": ["number", "null"], "description": "largest final relative residual of the viscosity solve"},
    "mean_stretch": {"type": ["number", "null"], "description": "mean tr(c) - 3 of the conformation tensors (0 without the conformation model)"},
    "stage_ms": {
      "type": "object",
      "description": "wall-clock time of the step by stage, ms",
      "properties": {
        "prediction": {"type": "number"},
        "neighbour_search": {"type": "number"},
        "constraint_solve": {"type": "number"},
        "viscosity": {"type": "number"},
        "velocity_and_post": {"type": "number"}
      }
    },
    "status": {
      "type": "object",
      "properties": {
        "state": {"type": "string", "enum": ["running", "diverged"]},
        "reason": {"type": "string"},
        "step": {"type": "integer"}
      }
    }
  }
}"#;
