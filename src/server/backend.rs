//! Which solver steps a session: the CPU's `pbf_sim::World`, always there, or the GPU's
//! `pbf_gpu::GpuWorld`, when the server was started with `--gpu` and found an adapter. The
//! choice is made where a world is built; after that the runner sees a `Simulation` only.

use std::sync::Arc;

use pbf_gpu::{Gpu, GpuError, GpuWorld};
use pbf_sim::{Limits, Scene, SimParams, Simulation, World};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::session_error::SessionError;

/// The solver a session steps on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// The CPU solver on every core: the reference, and the default.
    #[default]
    Cpu,
    /// The GPU solver (wgpu compute shaders): a server started with `--gpu` that found an
    /// adapter. It steps every rheology and material the CPU does.
    Gpu,
}

impl Backend {
    /// The name used in JSON and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Cpu => "cpu",
            Backend::Gpu => "gpu",
        }
    }
}

/// The server's GPU: none asked for, asked for and missing (why), or open.
#[derive(Clone)]
pub enum GpuAccess {
    /// The server was started without `--gpu`.
    Off,
    /// `--gpu` was given and no adapter could be opened: the reason.
    Missing(String),
    /// The adapter the GPU sessions step on.
    Ready(Arc<Gpu>),
}

impl GpuAccess {
    /// Opens the GPU when `enabled`: the best Vulkan adapter whose name contains `adapter`
    /// (any when `None`). A failure is kept, not returned: the server serves CPU sessions and
    /// answers GPU ones with the reason.
    pub fn open(enabled: bool, adapter: Option<&str>) -> Self {
        if !enabled {
            return GpuAccess::Off;
        }
        match Gpu::open(adapter) {
            Ok(gpu) => GpuAccess::Ready(gpu),
            Err(e) => GpuAccess::Missing(e.to_string()),
        }
    }

    /// The adapter, in one line for people, when one is open.
    pub fn describe(&self) -> Option<String> {
        match self {
            GpuAccess::Ready(gpu) => Some(gpu.describe()),
            _ => None,
        }
    }

    /// Builds the world of `scene` and `params` on `backend` within `limits`.
    pub fn build(
        &self,
        backend: Backend,
        scene: Scene,
        params: SimParams,
        limits: &Limits,
    ) -> Result<Box<dyn Simulation>, SessionError> {
        match (backend, self) {
            (Backend::Cpu, _) => Ok(Box::new(World::new(scene, params, limits)?)),
            (Backend::Gpu, GpuAccess::Ready(gpu)) => {
                match GpuWorld::new(Arc::clone(gpu), scene, params, limits) {
                    Ok(world) => Ok(Box::new(world)),
                    Err(GpuError::Sim(e)) => Err(e.into()),
                    Err(e) => Err(SessionError::Gpu(e.to_string())),
                }
            }
            (Backend::Gpu, GpuAccess::Off) => Err(SessionError::Gpu(
                "this server was started without --gpu: only backend \"cpu\" is available".into(),
            )),
            (Backend::Gpu, GpuAccess::Missing(why)) => Err(SessionError::Gpu(format!(
                "this server found no GPU ({why}): only backend \"cpu\" is available"
            ))),
        }
    }
}
