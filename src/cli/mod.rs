//! The `pbf-server` binary's commands, one file each, and what several of them share (the
//! thread pool, loading a scene and its parameters); `main.rs` parses the command line and
//! calls them. Errors here are `anyhow`: this is the binary, and each ends as one line.

pub mod bench;
pub mod export;
pub mod exporter;
pub mod recover;
pub mod run;
pub mod serve;
pub mod validate;

use std::path::Path;

use anyhow::{bail, Context as _, Result};

use pbf_proto::overrides;
use std::sync::Arc;

use pbf_gpu::{Gpu, GpuError, GpuWorld};
use pbf_sim::{Material, Preset, Scene, SimParams, Simulation};

/// The GPU of `--backend gpu`: the best Vulkan adapter, or the one whose name contains
/// `adapter`; an error that says what was found when there is none.
fn open_gpu(adapter: Option<&str>) -> Result<Arc<Gpu>> {
    Gpu::open(adapter).context("--backend gpu")
}

/// A world on `gpu`, as the benchmarks and `run` build them; what the GPU step does not have
/// yet is refused as a parameter out of range.
fn gpu_world(
    gpu: &Arc<Gpu>,
    scene: Scene,
    params: SimParams,
    limits: &pbf_sim::Limits,
) -> Result<Box<dyn Simulation>, pbf_sim::SimError> {
    match GpuWorld::new(Arc::clone(gpu), scene, params, limits) {
        Ok(world) => Ok(Box::new(world)),
        Err(GpuError::Sim(e)) => Err(e),
        Err(e) => Err(pbf_sim::SimError::InvalidParam {
            field: "backend".into(),
            value: "gpu".into(),
            allowed: format!("cpu ({e})"),
        }),
    }
}

/// The solver's rayon pool: `threads` workers, or one per core.
pub(crate) fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    if threads == Some(0) {
        bail!("--threads must be at least 1");
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .context("cannot start the solver threads")
}

/// The scene and its parameters: a preset by name, or a scene file with Table 1 parameters.
fn load_scene(name: &str, particles: Option<usize>) -> Result<(Scene, SimParams)> {
    if let Ok(preset) = Preset::from_name(name) {
        return Ok(preset.build(particles)?);
    }
    let path = Path::new(name);
    if !path.exists() {
        // Neither: say both, with the preset names.
        let error = Preset::from_name(name).unwrap_err();
        bail!("{error}, and no file {name:?} exists");
    }
    if particles.is_some() {
        bail!("--particles applies to presets only; a scene file says its own blocks");
    }
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {name}"))?;
    let scene: Scene =
        serde_json::from_str(&text).with_context(|| format!("{name} is not a valid scene"))?;
    Ok((scene, SimParams::default()))
}

fn load_params(base: SimParams, file: Option<&Path>) -> Result<SimParams> {
    let Some(file) = file else {
        return Ok(base);
    };
    let text =
        std::fs::read_to_string(file).with_context(|| format!("cannot read {}", file.display()))?;
    let value: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", file.display()))?;
    overrides::apply(&base, &value).with_context(|| format!("in {}", file.display()))
}

/// The scene (a preset at `particles`, or a file) and its parameters: the preset's, then
/// `material` over them, then the `params` file over both.
fn load_scene_and_params(
    name: &str,
    particles: Option<usize>,
    material: Option<&str>,
    params: Option<&Path>,
) -> Result<(Scene, SimParams)> {
    let (scene, preset_params) = load_scene(name, particles)?;
    let base = match material {
        Some(material) => Material::from_name(material)
            .context("--material")?
            .apply(&preset_params),
        None => preset_params,
    };
    Ok((scene, load_params(base, params)?))
}
