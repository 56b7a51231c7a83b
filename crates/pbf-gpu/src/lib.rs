//! The GPU backend: the PBF step of `pbf-sim` (the report's Algorithm 1) in wgpu compute
//! shaders, on Vulkan (a GPU, or Mesa's lavapipe on the CPU where there is none).
//!
//! Like `pbf-sim` this crate is computation only: no async runtime, HTTP or logging. It reuses
//! the solver's types (scene, parameters, statistics) and constants (kernels, walls), so the
//! two backends cannot drift apart in what they are given; the maths of each pass is ported
//! line for line in `shaders/step.wgsl`, and tests/matches_cpu.rs holds the two together.
//!
//! # Layout
//! - [`device`]: [`Gpu`], an adapter with its device, queue and pipelines.
//! - `pipelines`: the compute pipelines, one per pass; `shaders/step.wgsl`: the passes.
//! - `uniforms`: the sub-step's constants and the grid's shape, as the shader reads them.
//! - `buffers`: a world's storage; [`world`]: [`GpuWorld`], the step and its readback;
//!   `frame`: the particles as the host holds them, each array read back on its first use.
//! - `rheology`: each particle's rheology (its solve viscosities, its polymer's constants).
//! - `measure`: the statistics from the sums the GPU made; `timing`: stage times from timestamps.
//!
//! # What runs on the host
//! Emitters let their discs out on the host (`pbf_sim::emitter`), which writes them to the
//! GPU between sub-steps. More emitters with a pipe than the uniforms hold are refused by
//! [`supported`], naming the field.

#![warn(missing_docs)]

mod buffers;
pub mod device;
pub mod error;
mod frame;
mod measure;
mod pipelines;
mod rheology;
mod timing;
mod uniforms;
pub mod world;

pub use device::Gpu;
pub use error::GpuError;
pub use world::{supported, GpuWorld, SolveRecording, MAX_GPU_PARTICLES};
