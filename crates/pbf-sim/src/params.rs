//! The solver's parameters: every variable of the report's Table 1, in SI units, plus the few
//! the report left implicit (gravity, particle spacing, sub-steps).
//!
//! Defaults are Table 1 of the report exactly. Each field's doc gives its unit, default and the
//! range [`SimParams::validate`] accepts; the ranges are wide enough for any sane fluid and narrow
//! enough that a typo (a time step of 16 instead of 0.016) is refused before it reaches a step.

use serde::{Deserialize, Serialize};

use super::error::SimError;

/// Parameters of one PBF simulation. `serde` fills every missing field with its default, so a
/// JSON document may give any subset: `{"iterations": 4}` is a complete parameter set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimParams {
    /// Rest density rho_0 of the fluid, kg/m³. Default 1000 (Table 1). Range [1, 100000].
    pub rest_density: f32,
    /// Length of one step (one published frame of simulated time), seconds. Default 0.016
    /// (Table 1). Range (0, 0.1]. Each step is split into `substeps` equal sub-steps.
    pub time_step: f32,
    /// Sub-steps per step: Algorithm 1 runs this many times per step with
    /// `time_step / substeps` each. Default 1. Range [1, 64].
    pub substeps: u32,
    /// Smoothing radius h of the SPH kernels, metres. Default 0.4 (Table 1). Range: at least
    /// `particle_spacing` and at most 5 x `particle_spacing` (beyond that a particle has over 500
    /// neighbours and the step crawls without gaining accuracy).
    pub smoothing_radius: f32,
    /// Distance between neighbouring particles in a fluid block at rest, metres. It fixes the
    /// particle mass (`rest_density` x spacing³; 0.1 with 1000 kg/m³ gives the report's mass 1).
    /// Default 0.1. Range [0.0001, 10].
    pub particle_spacing: f32,
    /// Constraint-force-mixing relaxation epsilon of eq. 8, 1/m² (the unit of the sum of squared
    /// constraint gradients it is added to). Larger is softer. Default 200 (Table 1).
    /// Range (0, 1e9].
    pub relaxation: f32,
    /// Strength k of the artificial pressure s_corr (eq. 10), m² (the unit of lambda).
    /// 0 switches it off. Default 0.001 (Table 1). Range [0, 1].
    pub s_corr_k: f32,
    /// Exponent n of s_corr (eq. 10). Default 4 (Table 1). Range [1, 16].
    pub s_corr_n: u32,
    /// Reference distance |delta q| of s_corr (eq. 10) as a fraction of `smoothing_radius`.
    /// Default 0.3 (Table 1: 0.3 h). Range [0, 1).
    pub s_corr_delta_q: f32,
    /// Vorticity confinement strength delta of eq. 13, m/s: the added acceleration is
    /// delta x (N x omega), with the vorticity omega in 1/s. 0 switches it off.
    /// Default 0.25 (Table 1). Range [0, 100].
    pub vorticity: f32,
    /// XSPH coefficient c of eq. 14, dimensionless: each sub-step moves a particle's velocity by
    /// the fraction c toward the volume-weighted kernel average of its neighbours' velocities.
    /// 0 switches it off; 1 is full averaging. Default 0.001 (Table 1). Range [0, 1].
    pub xsph: f32,
    /// Jacobi iterations of the density constraint per sub-step (maxIter of Algorithm 1).
    /// Default 10 (Table 1). Range [1, 100].
    pub iterations: u32,
    /// Over-relaxation omega of those iterations, dimensionless: each lambda (eq. 8) is
    /// scaled by it, so each correction (eq. 11) goes omega times as far (s_corr unscaled).
    /// 1 is the report's plain Jacobi; above 1 the column converges in fewer iterations (the
    /// dam break at one 1/60 s sub-step: sane at 4 iterations with 1.5, 8 with 1), too far
    /// above it overshoots and the fluid boils. Default 1. Range [0.5, 2].
    pub over_relaxation: f32,
    /// Dynamic viscosity mu of the fluid, Pa·s (honey at 20 °C: about 19; water: 0.001).
    /// 0 switches the viscosity solve off. Solved implicitly every sub-step (Weiler et al.
    /// 2018), so any value is stable; the conjugate gradient needs more iterations as
    /// `mu / rest_density * substep / smoothing_radius²` grows. Separate from `xsph`, which only
    /// smooths. Default 0 (the report has no physical viscosity). Range [0, 100000].
    pub viscosity: f32,
    /// Relative residual |b - A v| / |b| at which the viscosity solve stops, dimensionless.
    /// Default 0.001. Range [1e-6, 0.5].
    pub viscosity_tolerance: f32,
    /// Most conjugate-gradient iterations of the viscosity solve per sub-step. Default 100.
    /// Range [1, 1000].
    pub viscosity_max_iterations: u32,
    /// Gravity, m/s², as [x, y, z] with y up. Default [0, -9.81, 0]. Each component's
    /// magnitude at most 1000.
    pub gravity: [f32; 3],
    /// How the fluid's stress depends on its motion. Default [`Rheology::Newtonian`]: the
    /// `viscosity` alone. [`Rheology::Conformation`] adds an elastic polymer stress carried by a
    /// conformation tensor per particle (Oldroyd-B with a yield limit, `conformation`), set by
    /// `elastic_modulus`, `relaxation_time` and `yield_stress`; `viscosity` is then the solvent's.
    pub rheology: Rheology,
    /// Elastic modulus G of the conformation model, Pa: the polymer stress is G (c - I) for the
    /// conformation tensor c. Read only with `rheology: "conformation"`. Default 1000 (a soft
    /// gel). Range [0, 1e8]; 0 leaves only the solvent's viscosity.
    pub elastic_modulus: f32,
    /// Relaxation time lambda of the conformation model, s: with the fluid held still, c relaxes
    /// toward I (and the elastic stress toward 0) as exp(-t / lambda). Short is a fluid (a
    /// viscosity G lambda), long a solid. Read only with `rheology: "conformation"`.
    /// Default 1. Range [1e-6, 1e4].
    pub relaxation_time: f32,
    /// Yield stress of the conformation model, Pa: the elastic stress's von Mises equivalent
    /// never exceeds it; beyond it the fluid flows plastically and keeps the new shape.
    /// 0 switches the limit off (pure Oldroyd-B). Read only with `rheology: "conformation"`.
    /// Default 0. Range [0, 1e8].
    pub yield_stress: f32,
}

/// The constitutive model of a [`SimParams`]: how stress follows motion.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Rheology {
    /// Stress from the viscosity alone (honey, water): today's behaviour.
    #[default]
    Newtonian,
    /// Oldroyd-B viscoelasticity through a conformation tensor per particle, with an optional
    /// yield stress: gels that bounce, polymer melts that string, doughs that keep a dent.
    Conformation,
}

impl Rheology {
    /// The name used in JSON.
    pub fn name(self) -> &'static str {
        match self {
            Rheology::Newtonian => "newtonian",
            Rheology::Conformation => "conformation",
        }
    }
}

impl Default for SimParams {
    fn default() -> Self {
        Self {
            rest_density: 1000.0,
            time_step: 0.016,
            substeps: 1,
            smoothing_radius: 0.4,
            particle_spacing: 0.1,
            relaxation: 200.0,
            s_corr_k: 0.001,
            s_corr_n: 4,
            s_corr_delta_q: 0.3,
            vorticity: 0.25,
            xsph: 0.001,
            iterations: 10,
            over_relaxation: 1.0,
            viscosity: 0.0,
            viscosity_tolerance: 1e-3,
            viscosity_max_iterations: 100,
            gravity: [0.0, -9.81, 0.0],
            rheology: Rheology::Newtonian,
            elastic_modulus: 1000.0,
            relaxation_time: 1.0,
            yield_stress: 0.0,
        }
    }
}

/// The largest `viscosity` accepted, Pa·s (pitch-like; honey is 2 to 60).
pub const MAX_VISCOSITY: f32 = 100_000.0;

/// The largest `elastic_modulus` and `yield_stress` accepted, Pa (a stiff rubber is 1e6; the
/// margin lets a Newtonian limit G = mu / lambda be reached with short relaxation times).
pub const MAX_ELASTIC_MODULUS: f32 = 1e8;

/// The shortest and longest `relaxation_time` accepted, s.
pub const RELAXATION_TIME_RANGE: (f32, f32) = (1e-6, 1e4);

/// The largest `smoothing_radius / particle_spacing` accepted.
pub const MAX_RADIUS_PER_SPACING: f32 = 5.0;

impl SimParams {
    /// Mass of one particle, kg: `rest_density` x `particle_spacing`³.
    pub fn particle_mass(&self) -> f32 {
        self.rest_density * self.particle_spacing.powi(3)
    }

    /// Whether the conformation model runs: `rheology` is conformation.
    pub fn is_viscoelastic(&self) -> bool {
        self.rheology == Rheology::Conformation
    }

    /// Length of one sub-step, seconds.
    pub fn substep_length(&self) -> f32 {
        self.time_step / self.substeps as f32
    }

    /// Checks every field against its documented range; the first violation is returned as
    /// [`SimError::InvalidParam`] naming the field, the value and the allowed range.
    pub fn validate(&self) -> Result<(), SimError> {
        check_range("rest_density", self.rest_density, 1.0, 100_000.0)?;
        check_open_low("time_step", self.time_step, 0.0, 0.1)?;
        check_count("substeps", self.substeps, 1, 64)?;
        check_range("particle_spacing", self.particle_spacing, 1e-4, 10.0)?;
        let spacing = self.particle_spacing;
        check_range(
            "smoothing_radius",
            self.smoothing_radius,
            spacing,
            spacing * MAX_RADIUS_PER_SPACING,
        )?;
        check_open_low("relaxation", self.relaxation, 0.0, 1e9)?;
        check_range("s_corr_k", self.s_corr_k, 0.0, 1.0)?;
        check_count("s_corr_n", self.s_corr_n, 1, 16)?;
        check_open_high("s_corr_delta_q", self.s_corr_delta_q, 0.0, 1.0)?;
        check_range("vorticity", self.vorticity, 0.0, 100.0)?;
        check_range("xsph", self.xsph, 0.0, 1.0)?;
        check_count("iterations", self.iterations, 1, 100)?;
        check_range("over_relaxation", self.over_relaxation, 0.5, 2.0)?;
        check_range("viscosity", self.viscosity, 0.0, MAX_VISCOSITY)?;
        check_range("viscosity_tolerance", self.viscosity_tolerance, 1e-6, 0.5)?;
        check_count(
            "viscosity_max_iterations",
            self.viscosity_max_iterations,
            1,
            1000,
        )?;
        check_range(
            "elastic_modulus",
            self.elastic_modulus,
            0.0,
            MAX_ELASTIC_MODULUS,
        )?;
        let (shortest, longest) = RELAXATION_TIME_RANGE;
        check_range("relaxation_time", self.relaxation_time, shortest, longest)?;
        check_range("yield_stress", self.yield_stress, 0.0, MAX_ELASTIC_MODULUS)?;
        for (axis, g) in ["gravity[0]", "gravity[1]", "gravity[2]"]
            .into_iter()
            .zip(self.gravity)
        {
            check_range(axis, g, -1000.0, 1000.0)?;
        }
        Ok(())
    }
}

fn invalid(field: &str, value: impl ToString, allowed: String) -> SimError {
    SimError::InvalidParam {
        field: field.to_string(),
        value: value.to_string(),
        allowed,
    }
}

/// `low <= value <= high`, finite.
pub(crate) fn check_range(field: &str, value: f32, low: f32, high: f32) -> Result<(), SimError> {
    if value.is_finite() && value >= low && value <= high {
        Ok(())
    } else {
        Err(invalid(field, value, format!("[{low}, {high}]")))
    }
}

/// `low < value <= high`, finite.
fn check_open_low(field: &str, value: f32, low: f32, high: f32) -> Result<(), SimError> {
    if value.is_finite() && value > low && value <= high {
        Ok(())
    } else {
        Err(invalid(field, value, format!("({low}, {high}]")))
    }
}

/// `low <= value < high`, finite.
fn check_open_high(field: &str, value: f32, low: f32, high: f32) -> Result<(), SimError> {
    if value.is_finite() && value >= low && value < high {
        Ok(())
    } else {
        Err(invalid(field, value, format!("[{low}, {high})")))
    }
}

fn check_count(field: &str, value: u32, low: u32, high: u32) -> Result<(), SimError> {
    if (low..=high).contains(&value) {
        Ok(())
    } else {
        Err(invalid(field, value, format!("integer in [{low}, {high}]")))
    }
}
