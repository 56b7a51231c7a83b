//! What can go wrong on the GPU backend.

use pbf_sim::SimError;

/// An error of the GPU backend.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    /// No adapter was found (no GPU, no Vulkan driver, or none matched the name asked for).
    #[error("no GPU adapter{}: {reason}", match .wanted { Some(name) => format!(" named like '{name}'"), None => String::new() })]
    NoAdapter {
        /// The name filter asked for, if any.
        wanted: Option<String>,
        /// What was found instead.
        reason: String,
    },
    /// The adapter was found but refused the device or the limits the step needs.
    #[error("the GPU adapter '{adapter}' cannot run the step: {reason}")]
    Device {
        /// The adapter's name.
        adapter: String,
        /// Why.
        reason: String,
    },
    /// The parameters or the scene are invalid, as the CPU solver says, or ask for what the GPU
    /// step does not have yet (`supported`).
    #[error(transparent)]
    Sim(#[from] SimError),
    /// A GPU command failed (out of memory, a lost device, a failed map).
    #[error("the GPU failed: {0}")]
    Failed(String),
}
