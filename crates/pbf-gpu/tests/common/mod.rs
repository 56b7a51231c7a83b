//! What the GPU tests share: the adapter they run on, and the bits of a state.

use std::sync::Arc;

use glam::Vec3A;
use pbf_gpu::Gpu;

/// The adapter `PBF_GPU_ADAPTER` names (by a part of its name), or the best one: a GPU where
/// there is one, Mesa's lavapipe in CI (the test command installs it).
pub fn gpu() -> Arc<Gpu> {
    let wanted = std::env::var("PBF_GPU_ADAPTER").ok();
    match Gpu::open(wanted.as_deref()) {
        Ok(gpu) => gpu,
        Err(e) => panic!(
            "{e}. The GPU tests need a Vulkan adapter: `bash scripts/test.sh` installs Mesa's \
             lavapipe (Debian's mesa-vulkan-drivers)"
        ),
    }
}

/// The bits of each vector's components, to compare states bit for bit.
pub fn bits(v: &[Vec3A]) -> Vec<[u32; 3]> {
    v.iter().map(|p| p.to_array().map(f32::to_bits)).collect()
}
