//! Each particle's rheology on the GPU: the constants of a sub-step that the viscosity solve
//! and the conformation model take from it, derived by pbf-sim's own `ParticleRheology`, so
//! the two backends share the rules (the implicit and the walls' viscosity, the stored
//! stress's modulus and its cap, the relaxation, the yield limit).

use pbf_sim::conformation::{stored_modulus_limit, ParticleRheology};
use pbf_sim::{Material, Scene, SimParams};

/// One rheology's constants for a sub-step of length dt, as the shader reads them
/// (`rheology_table`, two vec4 per entry, and `Params::own_rheology`):
/// - `[0]`: the kinematic viscosities of the solve between particles and against the walls
///   (m²/s: `implicit_viscosity` and `wall_viscosity` over the rest density), the stored
///   stress's modulus kappa capped at the stored modulus limit (Pa), and dt / lambda;
/// - `[1]`: the yield stress over the modulus (0: no yield limit), 1 where the rheology
///   follows the conformation model (else 0), and two unused entries.
pub(crate) type Entry = [[f32; 4]; 2];

/// The entry of `rheology` in a sub-step of `params`.
pub(crate) fn entry(rheology: ParticleRheology, params: &SimParams) -> Entry {
    let dt = params.substep_length();
    let rest_density = params.rest_density;
    let limit = stored_modulus_limit(rest_density, params.smoothing_radius, dt);
    let viscoelastic = rheology.is_viscoelastic();
    let yield_ratio = if viscoelastic && rheology.yield_stress > 0.0 {
        rheology.yield_stress / rheology.modulus
    } else {
        0.0
    };
    [
        [
            rheology.implicit_viscosity(dt) / rest_density,
            rheology.wall_viscosity(dt) / rest_density,
            rheology.stress_scale(dt).min(limit),
            dt / rheology.relaxation_time,
        ],
        [yield_ratio, f32::from(u8::from(viscoelastic)), 0.0, 0.0],
    ]
}

/// The parameters' own entry: every particle's where no block names a material.
pub(crate) fn own_entry(params: &SimParams) -> Entry {
    entry(ParticleRheology::of_params(params), params)
}

/// The entries by rheology source: entry 0 the parameters', entry k + 1 block k's (its
/// material's, or the parameters' where it names none), as `World::rheology_sources` indexes
/// them. Empty where no block names a material: then every particle takes the parameters'
/// entry from the uniforms.
pub(crate) fn table(scene: &Scene, params: &SimParams) -> Vec<Entry> {
    if !scene.blocks.iter().any(|b| b.material.is_some()) {
        return Vec::new();
    }
    let own = own_entry(params);
    let blocks = scene.blocks.iter().map(|block| {
        match block.material.as_deref().map(Material::from_name) {
            Some(Ok(material)) => entry(ParticleRheology::of_material(material), params),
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

/// Whether some particle's implicit viscosity is above 0, so that the solve runs (the CPU's
/// test: a viscous solvent, or a polymer whose stress the sub-step builds).
pub(crate) fn any_viscous(own: &Entry, table: &[Entry]) -> bool {
    std::iter::once(own)
        .chain(table)
        .any(|entry| entry[0][0] > 0.0)
}

/// Whether some particle follows the conformation model (the CPU's `fit_conformations`).
pub(crate) fn any_viscoelastic(own: &Entry, table: &[Entry]) -> bool {
    std::iter::once(own)
        .chain(table)
        .any(|entry| entry[1][1] > 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use pbf_sim::{Preset, Rheology};

    #[test]
    fn a_newtonian_entry_is_its_viscosity_alone() {
        let params = Preset::HoneyDrop.params();
        let [first, second] = own_entry(&params);
        let nu = params.viscosity / params.rest_density;
        assert_eq!([first[0], first[1], first[2]], [nu, nu, 0.0]);
        assert_eq!(second[1], 0.0);
    }

    #[test]
    fn a_viscoelastic_entry_adds_the_polymers_response_and_caps_the_modulus() {
        let params = SimParams {
            rheology: Rheology::Conformation,
            elastic_modulus: 1e9,
            yield_stress: 100.0,
            ..Preset::HoneyDrop.params()
        };
        let rheology = ParticleRheology::of_params(&params);
        let dt = params.substep_length();
        let [first, second] = own_entry(&params);
        assert!(first[0] > params.viscosity / params.rest_density);
        assert_eq!(
            first[0],
            rheology.implicit_viscosity(dt) / params.rest_density
        );
        let limit = stored_modulus_limit(params.rest_density, params.smoothing_radius, dt);
        assert_eq!(first[2], limit);
        assert_eq!(second, [100.0 / 1e9, 1.0, 0.0, 0.0]);
    }
}
