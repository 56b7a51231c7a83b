//! The reconstruction's parameters, in metres, and their defaults from the simulation's own.
//!
//! The level set is splashsurf's: each particle carries the volume (2 r)³ and the rest density,
//! its density is spread with a cubic-spline kernel of compact support 2 x `smoothing_length`,
//! and the surface is where the density falls to `iso_level` of the rest density. The defaults
//! make that level set the solver's own: r is half the particle spacing, so (2 r)³ is the
//! spacing³ a particle stands for, and the kernel reaches the solver's smoothing radius h.

use pbf_sim::SimParams;

use super::error::SurfaceError;

/// Parameters of one reconstruction, resolved (every field set). Build one with
/// [`SurfaceParams::for_fluid`], then [`SurfaceParams::with`] the caller's overrides.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SurfaceParams {
    /// Particle radius r, m: each particle's volume is (2 r)³. Default half the particle
    /// spacing. Range [1e-5, 10] m.
    pub particle_radius: f32,
    /// Smoothing length, m: the kernel's compact support is twice it. Default half the
    /// solver's smoothing radius h (so the support is h). Range [1, 8] x `particle_radius`.
    pub smoothing_length: f32,
    /// Edge of a marching-cubes cell, m. Default 0.75 x `particle_radius`. Range [0.25, 8] x
    /// `particle_radius`, and the kernel's support (2 x `smoothing_length`) at most
    /// [`MAX_SUPPORT_IN_CUBES`] cells, which bounds the work per particle.
    pub cube_size: f32,
    /// Density at the surface as a fraction of the rest density. Default 0.6 (splashsurf's).
    /// Range [0.01, 1.5].
    pub iso_level: f32,
}

/// Overrides of [`SurfaceParams`]: each field given replaces the default. Units as there.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurfaceOverrides {
    /// Particle radius, m.
    pub particle_radius: Option<f32>,
    /// Smoothing length, m.
    pub smoothing_length: Option<f32>,
    /// Marching-cubes cell edge, m.
    pub cube_size: Option<f32>,
    /// Iso level, a fraction of the rest density.
    pub iso_level: Option<f32>,
}

/// Default cell edge over the particle radius. A coarser cell is faster and loses detail
/// below a particle; 0.75 r keeps the thinnest honey thread (a few particles across) round.
pub const DEFAULT_CUBE_OVER_RADIUS: f32 = 0.75;
/// Default iso level (splashsurf's).
pub const DEFAULT_ISO_LEVEL: f32 = 0.6;
/// The most marching-cubes cells the kernel's support may span: the work per particle grows
/// with its cube, so this bounds a reconstruction's cost at about 30 x the default's.
pub const MAX_SUPPORT_IN_CUBES: f32 = 16.0;

impl SurfaceParams {
    /// The defaults for a fluid simulated with `params`: r = spacing / 2, smoothing length
    /// h / 2, cell edge 0.75 r, iso level 0.6.
    pub fn for_fluid(params: &SimParams) -> SurfaceParams {
        let particle_radius = params.particle_spacing / 2.0;
        SurfaceParams {
            particle_radius,
            smoothing_length: params.smoothing_radius / 2.0,
            cube_size: DEFAULT_CUBE_OVER_RADIUS * particle_radius,
            iso_level: DEFAULT_ISO_LEVEL,
        }
    }

    /// These parameters with the overrides given, validated. The defaults of the cell edge
    /// follow an overridden radius (0.75 x the new radius) unless it is given too.
    pub fn with(self, overrides: &SurfaceOverrides) -> Result<SurfaceParams, SurfaceError> {
        let particle_radius = overrides.particle_radius.unwrap_or(self.particle_radius);
        let resolved = SurfaceParams {
            particle_radius,
            smoothing_length: overrides.smoothing_length.unwrap_or(self.smoothing_length),
            cube_size: overrides
                .cube_size
                .unwrap_or(if overrides.particle_radius.is_some() {
                    DEFAULT_CUBE_OVER_RADIUS * particle_radius
                } else {
                    self.cube_size
                }),
            iso_level: overrides.iso_level.unwrap_or(self.iso_level),
        };
        resolved.validate()?;
        Ok(resolved)
    }

    /// Checks every field against its documented range.
    pub fn validate(&self) -> Result<(), SurfaceError> {
        let r = self.particle_radius;
        check("particle_radius", r, 1e-5, 10.0, "[1e-5, 10] m".into())?;
        let relative = |low: f32, high: f32| {
            format!(
                "[{low}, {high}] x particle_radius = [{}, {}] m",
                low * r,
                high * r
            )
        };
        check(
            "smoothing_length",
            self.smoothing_length,
            r,
            8.0 * r,
            relative(1.0, 8.0),
        )?;
        check(
            "cube_size",
            self.cube_size,
            0.25 * r,
            8.0 * r,
            relative(0.25, 8.0),
        )?;
        let support_in_cubes = 2.0 * self.smoothing_length / self.cube_size;
        if support_in_cubes > MAX_SUPPORT_IN_CUBES {
            return Err(SurfaceError::InvalidParam {
                field: "cube_size",
                value: self.cube_size.to_string(),
                allowed: format!(
                    "at least 2 x smoothing_length / {MAX_SUPPORT_IN_CUBES} = {} m (the kernel may span at most {MAX_SUPPORT_IN_CUBES} cells)",
                    2.0 * self.smoothing_length / MAX_SUPPORT_IN_CUBES
                ),
            });
        }
        check("iso_level", self.iso_level, 0.01, 1.5, "[0.01, 1.5]".into())
    }
}

fn check(
    field: &'static str,
    value: f32,
    low: f32,
    high: f32,
    allowed: String,
) -> Result<(), SurfaceError> {
    // Written so that NaN fails: every comparison with NaN is false.
    if value >= low && value <= high {
        Ok(())
    } else {
        Err(SurfaceError::InvalidParam {
            field,
            value: value.to_string(),
            allowed,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_the_solvers_own_kernel_and_volume() {
        let params = SimParams {
            particle_spacing: 0.05,
            smoothing_radius: 0.1,
            ..SimParams::default()
        };
        let s = SurfaceParams::for_fluid(&params);
        assert_eq!(s.particle_radius, 0.025);
        assert_eq!(2.0 * s.smoothing_length, 0.1);
        assert!(s.validate().is_ok());
    }

    #[test]
    fn an_override_out_of_range_names_its_field_and_range() {
        let s = SurfaceParams::for_fluid(&SimParams::default());
        let e = s
            .with(&SurfaceOverrides {
                cube_size: Some(1e-6),
                ..Default::default()
            })
            .unwrap_err();
        assert_eq!(e.field(), Some("cube_size"));
        assert!(e.to_string().contains("x particle_radius"), "{e}");
        let e = s
            .with(&SurfaceOverrides {
                iso_level: Some(f32::NAN),
                ..Default::default()
            })
            .unwrap_err();
        assert_eq!(e.field(), Some("iso_level"));
        // A fine cell under a wide kernel is refused by the work bound, not only by range.
        let e = s
            .with(&SurfaceOverrides {
                smoothing_length: Some(8.0 * s.particle_radius),
                cube_size: Some(0.3 * s.particle_radius),
                ..Default::default()
            })
            .unwrap_err();
        assert!(e.to_string().contains("cells"), "{e}");
    }
}
