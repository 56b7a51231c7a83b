//! Named materials: the density and dynamic viscosity of real fluids, so that "honey at 20 °C"
//! is a name rather than two numbers to look up. A material sets only `rest_density` and
//! `viscosity`; explicitly given parameters override it (see `pbf_proto::overrides`).
//!
//! Figures: `docs/facts.md`, section 2 (clover honey, 16 % water: 19 Pa·s at 20 °C, 6.5 at 30 °C,
//! 2 at 40 °C; density 1417 to 1423 kg/m³ at 20 °C), water at 20 °C 998 kg/m³ and 1.0 mPa·s.

use super::error::SimError;
use super::params::SimParams;

/// A fluid with a known density and viscosity.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Material {
    /// Clover honey (16 % water) at 20 °C: 1420 kg/m³, 19 Pa·s.
    Honey20C,
    /// The same honey at 30 °C: 1415 kg/m³, 6.5 Pa·s.
    Honey30C,
    /// The same honey at 40 °C: 1410 kg/m³, 2 Pa·s.
    Honey40C,
    /// Water at 20 °C: 998 kg/m³, 0.001 Pa·s.
    Water,
}

impl Material {
    /// Every material, in the order they are listed to users.
    pub const ALL: [Material; 4] = [
        Material::Honey20C,
        Material::Honey30C,
        Material::Honey40C,
        Material::Water,
    ];

    /// The name used in JSON, the CLI and the API.
    pub fn name(self) -> &'static str {
        match self {
            Material::Honey20C => "honey_20c",
            Material::Honey30C => "honey_30c",
            Material::Honey40C => "honey_40c",
            Material::Water => "water",
        }
    }

    /// The material of that name.
    pub fn from_name(name: &str) -> Result<Material, SimError> {
        Material::ALL
            .into_iter()
            .find(|m| m.name() == name)
            .ok_or_else(|| SimError::UnknownMaterial {
                name: name.to_string(),
                known: Material::names(),
            })
    }

    /// Every material's name, comma separated, for messages that list the known ones.
    pub fn names() -> String {
        Material::ALL.map(Material::name).join(", ")
    }

    /// One sentence for people choosing a material.
    pub fn description(self) -> &'static str {
        match self {
            Material::Honey20C => "Clover honey at 20 °C (16 % water): 1420 kg/m³, 19 Pa·s.",
            Material::Honey30C => "The same honey warmed to 30 °C: 1415 kg/m³, 6.5 Pa·s.",
            Material::Honey40C => "The same honey at 40 °C: 1410 kg/m³, 2 Pa·s.",
            Material::Water => "Water at 20 °C: 998 kg/m³, 0.001 Pa·s.",
        }
    }

    /// Density at rest, kg/m³.
    pub fn rest_density(self) -> f32 {
        match self {
            Material::Honey20C => 1420.0,
            // Honey expands by about 0.04 % per kelvin.
            Material::Honey30C => 1415.0,
            Material::Honey40C => 1410.0,
            Material::Water => 998.0,
        }
    }

    /// Dynamic viscosity, Pa·s.
    pub fn viscosity(self) -> f32 {
        match self {
            Material::Honey20C => 19.0,
            Material::Honey30C => 6.5,
            Material::Honey40C => 2.0,
            Material::Water => 0.001,
        }
    }

    /// `params` with this material's density and viscosity; every other field kept.
    pub fn apply(self, params: &SimParams) -> SimParams {
        SimParams {
            rest_density: self.rest_density(),
            viscosity: self.viscosity(),
            ..params.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_values_are_valid_parameters() {
        for material in Material::ALL {
            assert_eq!(Material::from_name(material.name()).unwrap(), material);
            material.apply(&SimParams::default()).validate().unwrap();
        }
        let err = Material::from_name("treacle").unwrap_err().to_string();
        assert!(
            err.contains("honey_20c") && err.contains("treacle"),
            "{err}"
        );
    }
}
