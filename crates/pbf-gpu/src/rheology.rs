//! Per-block materials on the GPU: each particle's kinematic viscosity, between particles and
//! against the walls, looked up by where its rheology comes from, as the CPU's
//! `Viscosity::PerParticle` has them. Newtonian materials only (`supported` refuses the
//! others), so both viscosities are the material's `viscosity / rest_density`.

use pbf_sim::{Material, Scene, SimParams};

/// The kinematic viscosities (between particles, against the walls; m²/s) by rheology source:
/// entry 0 the parameters', entry k + 1 block k's (its material's, or the parameters' where it
/// names none), as `World::rheology_sources` indexes them. Empty where no block names a
/// material: then the solve takes the parameters' viscosity from the uniforms, as the CPU's
/// `Viscosity::Uniform`.
pub(crate) fn viscosity_table(scene: &Scene, params: &SimParams) -> Vec<[f32; 2]> {
    if !scene.blocks.iter().any(|b| b.material.is_some()) {
        return Vec::new();
    }
    // The world's one rest density divides every block's viscosity, as on the CPU.
    let kinematic = |viscosity: f32| {
        let nu = viscosity / params.rest_density;
        [nu, nu]
    };
    let own = kinematic(params.viscosity);
    let blocks = scene.blocks.iter().map(|block| {
        match block.material.as_deref().map(Material::from_name) {
            Some(Ok(material)) => kinematic(material.viscosity()),
            // An unknown name never reaches here: the world refuses it first.
            _ => own,
        }
    });
    std::iter::once(own).chain(blocks).collect()
}

/// Each particle's rheology source by its id (`World::rheology_sources` is by slot), so that
/// the shader finds it through the particle's id whatever order the sort left: `ids` entries
/// (every id the world will give, emitted ones included), 0 where none is given.
pub(crate) fn sources_by_id(sources: &[u16], ids: &[u32], len: usize) -> Vec<u32> {
    let mut by_id = vec![0u32; len];
    for (&source, &id) in sources.iter().zip(ids) {
        by_id[id as usize] = u32::from(source);
    }
    by_id
}

/// Whether some particle's viscosity is above 0, so that the solve runs (the CPU's test over
/// the parameters' and every block's rheology).
pub(crate) fn any_viscous(params: &SimParams, table: &[[f32; 2]]) -> bool {
    params.viscosity > 0.0 || table.iter().any(|[nu, _]| *nu > 0.0)
}
