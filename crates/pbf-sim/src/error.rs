//! The solver's one error type. Every error happens before a step: a world that was built steps
//! without failing, and trouble during a step (divergence) is a reported state, not an error.

/// Why parameters or a scene were refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A parameter is out of its documented range or not a finite number.
    #[error("{field} = {value} is out of range: allowed {allowed}")]
    InvalidParam {
        /// The field's name as it appears in JSON (`smoothing_radius`, `gravity[1]`).
        field: String,
        /// The refused value, as text.
        value: String,
        /// The allowed range, as text (`[1, 100]`, `(0, 0.1]`).
        allowed: String,
    },
    /// A scene element is malformed or does not fit its container.
    #[error("{field}: {reason}")]
    InvalidScene {
        /// Where in the scene document (`blocks[0].min`, `emitters[1].radius`).
        field: String,
        /// What is wrong and what would be accepted.
        reason: String,
    },
    /// The scene would hold more particles than the configured cap.
    #[error("the scene holds {count} particles, more than the cap of {cap}")]
    TooManyParticles {
        /// Particles the scene would create (blocks plus emitters' caps).
        count: usize,
        /// The configured limit ([`crate::Limits::max_particles`]).
        cap: usize,
    },
    /// A scene was asked for by a name that is not a preset.
    #[error("unknown scene preset {name:?}: known presets are {known}")]
    UnknownPreset {
        /// The name asked for.
        name: String,
        /// The preset names, comma separated.
        known: String,
    },
    /// A material was asked for by a name that is not one of [`crate::Material::ALL`].
    #[error("unknown material {name:?}: known materials are {known}")]
    UnknownMaterial {
        /// The name asked for.
        name: String,
        /// The material names, comma separated.
        known: String,
    },
}

impl SimError {
    /// The name of the offending field, for error bodies that point at it.
    pub fn field(&self) -> &str {
        match self {
            SimError::InvalidParam { field, .. } | SimError::InvalidScene { field, .. } => field,
            SimError::TooManyParticles { .. } => "particles",
            SimError::UnknownPreset { .. } => "scene",
            SimError::UnknownMaterial { .. } => "material",
        }
    }
}
