//! The JSON text messages of the stream (normative spec: `proto/PROTOCOL.md`).
//!
//! Every message is one JSON object whose `type` names it: `hello` (always first), `stats`,
//! `state`, `params` and `error`. Fields are snake_case. A client ignores fields and message
//! types it does not know; new ones may be added within `pbf.v1`.
//!
//! ```
//! use pbf_proto::messages::Message;
//!
//! let message = Message::State { state: "paused".into(), reason: None };
//! let json = serde_json::to_string(&message).unwrap();
//! assert_eq!(json, r#"{"type":"state","state":"paused"}"#);
//! assert_eq!(serde_json::from_str::<Message>(&json).unwrap(), message);
//! ```

use serde::{Deserialize, Deserializer, Serialize};

use super::frame::Encoding;
use pbf_sim::{Container, Region, SimParams, StageTimes, StepStats};

/// The version of the stream protocol, sent in `hello.protocol`.
pub const PROTOCOL_VERSION: u32 = 1;

/// The WebSocket subprotocol of version 1 (`Sec-WebSocket-Protocol: pbf.v1`).
pub const SUBPROTOCOL: &str = "pbf.v1";

/// A text message of the stream, from the server to a viewer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Message {
    /// The first message of every stream: what the session is and how frames will come.
    Hello {
        /// The protocol version, [`PROTOCOL_VERSION`].
        protocol: u32,
        /// The session's id.
        session: String,
        /// Particles in the world when the stream opened (frames carry their own count, which
        /// grows while emitters pour).
        particles: usize,
        /// The parameters in force.
        params: SimParams,
        /// The container, for drawing it.
        container: Container,
        /// The region the viewer frames first, where the scene names one (`Scene::focus`);
        /// absent otherwise.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        focus: Option<Region>,
        /// The position encoding of the binary frames that follow.
        encoding: Encoding,
    },
    /// Statistics of a recent step, at most 10 per second. A value that is not finite (a
    /// diverged world's energy) is written as JSON `null` and read back as NaN.
    Stats {
        /// Steps taken so far.
        step: u64,
        /// Simulated time, seconds.
        #[serde(deserialize_with = "f64_or_null")]
        time: f64,
        /// Mean over particles of max(rho / rest_density - 1, 0), a fraction.
        #[serde(deserialize_with = "f64_or_null")]
        mean_compression: f64,
        /// Largest compression of any particle, a fraction.
        #[serde(deserialize_with = "f64_or_null")]
        max_compression: f64,
        /// Mean signed density error rho / rest_density - 1 (negative at free surfaces), a
        /// fraction.
        #[serde(deserialize_with = "f64_or_null")]
        mean_density_error: f64,
        /// Kinetic energy, joules.
        #[serde(deserialize_with = "f64_or_null")]
        kinetic_energy: f64,
        /// Largest particle speed, m/s.
        #[serde(deserialize_with = "f64_or_null")]
        max_speed: f64,
        /// Particles outside the container or with a non-finite position (0 unless diverged).
        outside: usize,
        /// Steps per second of wall time, as the runner measures it.
        #[serde(deserialize_with = "f64_or_null")]
        steps_per_s: f64,
        /// How far the simulation is behind its pace, seconds of wall time (0 when it keeps up
        /// or runs as fast as it can).
        #[serde(deserialize_with = "f64_or_null")]
        lag_s: f64,
        /// Conjugate-gradient iterations of the viscosity solve in the step, summed over its
        /// sub-steps (0 when viscosity is off; absent from older streams).
        #[serde(default)]
        viscosity_iterations: u32,
        /// Wall-clock time of the step by stage, milliseconds.
        stage_ms: StageMs,
    },
    /// The session's state changed.
    State {
        /// The new state, lowercase: `running`, `paused`, `finished` (the step limit was
        /// reached) or `failed` (the world diverged).
        state: String,
        /// Why, for people: a diverged world's cause, a shutdown. Absent when there is nothing
        /// to say.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        reason: Option<String>,
    },
    /// The parameters changed (applied from the next step on).
    Params {
        /// The full parameter set now in force.
        params: SimParams,
    },
    /// Something went wrong for this viewer or this session.
    Error {
        /// A stable machine-readable code, snake_case (`unexpected_message`).
        code: String,
        /// A sentence for people.
        message: String,
    },
}

impl Message {
    /// The value of this message's `type` field.
    pub fn type_name(&self) -> &'static str {
        match self {
            Message::Hello { .. } => "hello",
            Message::Stats { .. } => "stats",
            Message::State { .. } => "state",
            Message::Params { .. } => "params",
            Message::Error { .. } => "error",
        }
    }

    /// A `stats` message from a step's statistics and the runner's own figures.
    pub fn stats(step: &StepStats, steps_per_s: f64, lag_s: f64) -> Message {
        Message::Stats {
            step: step.step,
            time: step.time,
            mean_compression: step.mean_compression,
            max_compression: step.max_compression,
            mean_density_error: step.mean_density_error,
            kinetic_energy: step.kinetic_energy,
            max_speed: step.max_speed,
            outside: step.outside,
            steps_per_s,
            lag_s,
            viscosity_iterations: step.viscosity_iterations,
            stage_ms: step.stage_ms.into(),
        }
    }
}

/// Wall-clock time of one step by stage, milliseconds: [`StageTimes`] on the wire.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StageMs {
    /// Emission, external forces, prediction and the first boundary pass.
    pub prediction: f64,
    /// Grid, counting sort, reordering and the neighbour lists.
    pub neighbour_search: f64,
    /// The Jacobi passes of the density constraint.
    pub constraint_solve: f64,
    /// The implicit viscosity solve (0 when viscosity is off). Absent from streams written
    /// before it existed, hence the default.
    #[serde(default)]
    pub viscosity: f64,
    /// Velocity update, wall contact, vorticity confinement, XSPH and the statistics.
    pub velocity_and_post: f64,
}

impl From<StageTimes> for StageMs {
    fn from(t: StageTimes) -> StageMs {
        StageMs {
            prediction: t.prediction,
            neighbour_search: t.neighbour_search,
            constraint_solve: t.constraint_solve,
            viscosity: t.viscosity,
            velocity_and_post: t.velocity_and_post,
        }
    }
}

/// A number, or `null` (what serde_json writes for a non-finite one) as NaN.
fn f64_or_null<'de, D: Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(deserializer)?.unwrap_or(f64::NAN))
}
