//! Liquid rope coiling (Mahadevan, Ryu & Samuel 1998; Ribe 2004, Proc. R. Soc. A 460): a thin
//! thread of viscous fluid falling onto a plate buckles and lays itself down in a steadily
//! rotating coil. Two laws are checked on the [`honey_coil`] preset:
//!
//! - **Kinematics.** In steady coiling the rope is laid down at its own speed, so the contact
//!   point circles the nozzle's axis with `Omega R = U1` (Omega the angular frequency, R the
//!   coil's radius, U1 the rope's speed where it lands). This has no free constant.
//! - **The gravitational regime's frequency.** Where the coil's viscous forces balance gravity,
//!   `Omega ~ (g Q³ / (nu a⁸))^(1/4)` with Q the flow rate and a the rope's radius at the
//!   contact (Ribe 2004). The constant in front is O(1) and not predicted precisely, so a sweep
//!   of Q checks that the ratio of the measured Omega to this scale stays the same.
//!
//! Each step the run finds the falling rope (particles moving down at over half the nozzle's
//! speed, below the opening), takes its lowest two discs' worth of particles as the contact,
//! and records their centroid's angle and distance about the nozzle's axis. U1 is the mean
//! speed of the falling rope from 2 to 6 nozzle radii above the contact, and a = sqrt(Q / (pi
//! U1)) follows from the flux. Over the steady window the unwrapped angle is fitted by a line
//! (its slope is Omega), and the largest step back against the sense of rotation tells coiling
//! (it never turns back) from folding (it swings back and forth).

use std::f64::consts::PI;

use glam::Vec3A;

use super::InvalidConfig;
use crate::bench::median;
use pbf_sim::presets::honey_coil;
use pbf_sim::{Limits, Scene, SimError, SimParams, World, WorldStatus};

/// Turns the contact point must make over the fitted window to count as coiling.
pub const MIN_TURNS: f64 = 3.0;

/// The largest step back against the sense of rotation, rad, that still counts as coiling: a
/// folding rope swings back by about half a turn each fold; a coiling one only advances (the
/// measured contact jitters by a few degrees from step to step).
pub const MAX_STEP_BACK: f64 = std::f64::consts::FRAC_PI_4;

/// How far Omega R / U1 may be from 1, a fraction.
pub const KINEMATIC_TOLERANCE: f64 = 0.2;

/// How far each run's Omega / (g Q³ / (nu a⁸))^(1/4) may be from the sweep's mean, a fraction.
pub const GRAVITATIONAL_TOLERANCE: f64 = 0.25;

/// What to run. Times are given in units of the nozzle's fall time H / U0, so a sweep of the
/// flow rate (which changes U0) sees each run through the same stages.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct CoilConfig {
    /// The nozzle's speed as a multiple of the preset's 0.05 m/s: the flow rate's scale
    /// (the nozzle's radius stays 1.5 mm). Default 1. Range [0.1, 10].
    pub flow_scale: f64,
    /// Simulated time to run, in fall times H / U0 (0.7 s at a flow scale of 1). Default 6.
    pub duration_falls: f64,
    /// Start of the fitted window, in fall times. Default 2: the thread lands after about one
    /// and needs about as long again to settle into steady coiling.
    pub fit_from_falls: f64,
    /// Sub-steps per 1/60 s step. Default: the preset's 4.
    pub substeps: u32,
    /// Density-constraint iterations per sub-step. Default: the preset's 4.
    pub iterations: u32,
    /// Relative residual at which the viscosity solve stops. Default: the preset's 1e-2.
    pub viscosity_tolerance: f32,
}

impl Default for CoilConfig {
    fn default() -> Self {
        let params = honey_coil::params();
        Self {
            flow_scale: 1.0,
            duration_falls: 6.0,
            fit_from_falls: 2.0,
            substeps: params.substeps,
            iterations: params.iterations,
            viscosity_tolerance: params.viscosity_tolerance,
        }
    }
}

/// The contact point at one step.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Sample {
    /// Simulated time, s.
    pub time: f64,
    /// Angle of the contact point about the nozzle's axis, unwrapped (continuous across
    /// turns), rad.
    pub angle: f64,
    /// Distance of the contact point from the nozzle's axis, m.
    pub radius: f64,
    /// Height of the contact point above the plate, m.
    pub height: f64,
    /// Mean speed of the falling rope just above the contact, m/s (0 when none was found).
    pub rope_speed: f64,
}

/// What one run measured.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct CoilReport {
    /// What ran.
    pub config: CoilConfig,
    /// The nozzle's speed U0, m/s.
    pub nozzle_speed: f64,
    /// The flow rate Q, m³/s (particles per second x spacing³).
    pub flow_rate: f64,
    /// Kinematic viscosity nu, m²/s.
    pub kinematic_viscosity: f64,
    /// Fall height H, m.
    pub height: f64,
    /// H* = H (g / nu²)^(1/3).
    pub dimensionless_height: f64,
    /// Pi = (nu⁵ / (g Q³))^(1/5).
    pub pi: f64,
    /// Particles at the end.
    pub particles: usize,
    /// Start and end of the fitted window, s.
    pub window: (f64, f64),
    /// Every step's contact point (steps before the rope reached the plate are left out).
    pub samples: Vec<Sample>,
    /// The coil's angular frequency, rad/s: the slope of the unwrapped angle over the window,
    /// signed (positive counter-clockwise seen from above).
    pub angular_frequency: f64,
    /// Turns the contact point made over the window.
    pub turns: f64,
    /// The largest step back against the sense of rotation over the window, rad: 0 for a
    /// contact point that only ever advances.
    pub largest_step_back: f64,
    /// Median distance of the contact from the axis over the window, m.
    pub coil_radius: f64,
    /// Median speed of the rope just above the contact over the window, m/s.
    pub rope_speed: f64,
    /// The rope's radius at the contact, sqrt(Q / (pi U1)), m.
    pub rope_radius: f64,
    /// The rope's diameter at the contact in particle spacings.
    pub rope_diameter_spacings: f64,
    /// |Omega| R / U1: 1 for a rope laid at its own speed.
    pub kinematic_ratio: f64,
    /// The gravitational regime's scale (g Q³ / (nu a⁸))^(1/4), rad/s.
    pub gravitational_frequency: f64,
    /// |Omega| over that scale.
    pub gravitational_ratio: f64,
    /// Largest mean compression of any step, a fraction.
    pub max_mean_compression: f64,
    /// Wall time of the run, s.
    pub wall_seconds: f64,
}

/// Why a run could not report.
#[derive(Debug, thiserror::Error)]
pub enum CoilError {
    /// The configuration does not make a valid world.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The world diverged.
    #[error("the coiling run diverged: {0}")]
    Diverged(String),
    /// The rope never reached the plate, or too few samples fell in the window.
    #[error("no coil to measure: {0} samples in the fitted window (need 10); lengthen the run")]
    TooFewSamples(usize),
    /// The configuration is outside what the run supports.
    #[error(transparent)]
    Invalid(#[from] InvalidConfig),
}

/// The preset's scene with the nozzle at `config.flow_scale` times its speed, its parameters,
/// and the fall time H / U0 (s).
pub fn setup(config: &CoilConfig) -> Result<(Scene, SimParams, f64), CoilError> {
    if !(config.flow_scale.is_finite() && (0.1..=10.0).contains(&config.flow_scale)) {
        return Err(InvalidConfig {
            field: "flow_scale",
            value: config.flow_scale.to_string(),
            allowed: "[0.1, 10]",
        }
        .into());
    }
    if !(config.duration_falls.is_finite() && config.duration_falls > 0.0)
        || config.duration_falls > 100.0
    {
        return Err(InvalidConfig {
            field: "duration_falls",
            value: config.duration_falls.to_string(),
            allowed: "(0, 100] fall times",
        }
        .into());
    }
    if !(config.fit_from_falls >= 0.0 && config.fit_from_falls < config.duration_falls) {
        return Err(InvalidConfig {
            field: "fit_from_falls",
            value: config.fit_from_falls.to_string(),
            allowed: "[0, duration_falls) fall times",
        }
        .into());
    }
    let speed = honey_coil::NOZZLE_SPEED * config.flow_scale as f32;
    let fall_time = f64::from(honey_coil::NOZZLE_HEIGHT) / f64::from(speed);
    let params = SimParams {
        substeps: config.substeps,
        iterations: config.iterations,
        viscosity_tolerance: config.viscosity_tolerance,
        ..honey_coil::params()
    };
    // Enough particles for the whole run: the nozzle closes only if the run is longer.
    let mut scene = honey_coil::scene(1, speed);
    let rate = f64::from(scene.emitters[0].effective_rate(params.particle_spacing));
    let needed = (rate * fall_time * config.duration_falls).ceil() as usize + 1;
    scene.emitters[0].max_particles = needed;
    Ok((scene, params, fall_time))
}

/// Runs the pour and measures the coil. `progress` hears the fraction done after every step.
pub fn run(config: &CoilConfig, progress: &mut dyn FnMut(f64)) -> Result<CoilReport, CoilError> {
    let started = std::time::Instant::now();
    let (scene, params, fall_time) = setup(config)?;
    let emitter = scene.emitters[0].clone();
    let spacing = f64::from(params.particle_spacing);
    let rate = f64::from(emitter.effective_rate(params.particle_spacing));
    let disc = emitter.disc_offsets(params.particle_spacing).len();
    let limits = Limits {
        max_particles: scene.max_particle_count(params.particle_spacing),
    };
    let gravity = -f64::from(params.gravity[1]);
    let nu = f64::from(params.viscosity) / f64::from(params.rest_density);
    let height = f64::from(emitter.position[1] - scene.container.min[1]);
    let flow_rate = rate * spacing.powi(3);
    let mut world = World::new(scene, params, &limits)?;
    let probe = Probe {
        opening: Vec3A::from(emitter.position),
        axis: emitter.unit_direction(),
        plate: world.scene().container.min[1],
        speed: emitter.speed,
        nozzle_radius: emitter.radius,
        contact_particles: 2 * disc,
    };
    let duration = fall_time * config.duration_falls;
    let fit_from = fall_time * config.fit_from_falls;
    let mut samples: Vec<Sample> = Vec::new();
    let mut max_mean_compression = 0.0f64;
    while world.time() < duration {
        let stats = world.step();
        if let WorldStatus::Diverged { reason, .. } = &stats.status {
            return Err(CoilError::Diverged(reason.clone()));
        }
        max_mean_compression = max_mean_compression.max(stats.mean_compression);
        if let Some(mut sample) = probe.measure(&world) {
            if let Some(last) = samples.last() {
                sample.angle = unwrap(last.angle, sample.angle);
            }
            samples.push(sample);
        }
        progress((world.time() / duration).min(1.0));
    }
    let window: Vec<Sample> = samples
        .iter()
        .copied()
        .filter(|s| s.time >= fit_from)
        .collect();
    if window.len() < 10 {
        return Err(CoilError::TooFewSamples(window.len()));
    }
    let angular_frequency = slope(&window);
    let sense = angular_frequency.signum();
    let (first, last) = (window[0], window[window.len() - 1]);
    let turns = (last.angle - first.angle).abs() / (2.0 * PI);
    let mut ahead = first.angle * sense;
    let mut largest_step_back = 0.0f64;
    for s in &window {
        let advanced = s.angle * sense;
        ahead = ahead.max(advanced);
        largest_step_back = largest_step_back.max(ahead - advanced);
    }
    let mut radii: Vec<f64> = window.iter().map(|s| s.radius).collect();
    let mut speeds: Vec<f64> = window
        .iter()
        .map(|s| s.rope_speed)
        .filter(|&u| u > 0.0)
        .collect();
    let coil_radius = median(&mut radii);
    let rope_speed = median(&mut speeds);
    let rope_radius = (flow_rate / (PI * rope_speed)).sqrt();
    let gravitational_frequency =
        (gravity * flow_rate.powi(3) / (nu * rope_radius.powi(8))).powf(0.25);
    let l = (nu * nu / gravity).cbrt();
    Ok(CoilReport {
        config: config.clone(),
        nozzle_speed: f64::from(probe.speed),
        flow_rate,
        kinematic_viscosity: nu,
        height,
        dimensionless_height: height / l,
        pi: (nu.powi(5) / (gravity * flow_rate.powi(3))).powf(0.2),
        particles: world.particle_count(),
        window: (first.time, last.time),
        angular_frequency,
        turns,
        largest_step_back,
        coil_radius,
        rope_speed,
        rope_radius,
        rope_diameter_spacings: 2.0 * rope_radius / spacing,
        kinematic_ratio: angular_frequency.abs() * coil_radius / rope_speed,
        gravitational_frequency,
        gravitational_ratio: angular_frequency.abs() / gravitational_frequency,
        max_mean_compression,
        wall_seconds: started.elapsed().as_secs_f64(),
        samples,
    })
}

impl CoilReport {
    /// The coiling checks this run fails, one sentence each (empty when it coils): at least
    /// [`MIN_TURNS`] turns, no step back over [`MAX_STEP_BACK`], and Omega R / U1 within
    /// [`KINEMATIC_TOLERANCE`] of 1.
    pub fn failures(&self) -> Vec<String> {
        let scale = self.config.flow_scale;
        let mut failures = Vec::new();
        if self.turns < MIN_TURNS {
            failures.push(format!(
                "flow x{scale}: {:.1} turns (need {MIN_TURNS})",
                self.turns
            ));
        }
        if self.largest_step_back > MAX_STEP_BACK {
            failures.push(format!(
                "flow x{scale}: the contact turned back {:.0}° (coiling never turns back more than {:.0}°)",
                self.largest_step_back.to_degrees(),
                MAX_STEP_BACK.to_degrees()
            ));
        }
        if (self.kinematic_ratio - 1.0).abs() > KINEMATIC_TOLERANCE {
            failures.push(format!(
                "flow x{scale}: Omega R / U1 = {:.3} (1 within {:.0} %)",
                self.kinematic_ratio,
                KINEMATIC_TOLERANCE * 100.0
            ));
        }
        failures
    }
}

/// Finds the contact point in a world.
struct Probe {
    /// The nozzle's opening, m.
    opening: Vec3A,
    /// The nozzle's unit direction.
    axis: Vec3A,
    /// Height of the plate, m.
    plate: f32,
    /// The nozzle's speed, m/s.
    speed: f32,
    /// The nozzle's radius, m.
    nozzle_radius: f32,
    /// Particles that make the contact: two discs' worth.
    contact_particles: usize,
}

impl Probe {
    /// The contact point now, or `None` while no falling rope has reached within a nozzle
    /// radius of the plate (or of what lies on it: the rope's lowest falling part counts once
    /// it has stopped falling freely).
    fn measure(&self, world: &World) -> Option<Sample> {
        let threshold = 0.5 * self.speed;
        let mut falling: Vec<(Vec3A, Vec3A)> = world
            .positions()
            .iter()
            .zip(world.velocities())
            .filter(|(p, v)| -v.y > threshold && p.y < self.opening.y)
            .map(|(&p, &v)| (p, v))
            .collect();
        if falling.len() < self.contact_particles {
            return None;
        }
        falling.sort_by(|a, b| a.0.y.total_cmp(&b.0.y));
        let contact = &falling[..self.contact_particles];
        let centre = contact.iter().fold(Vec3A::ZERO, |sum, (p, _)| sum + *p)
            / self.contact_particles as f32;
        // Before the rope lands, its tip falls freely: nothing to measure yet.
        let landed = world
            .positions()
            .iter()
            .any(|p| p.y < self.plate + 2.0 * self.nozzle_radius);
        if !landed {
            return None;
        }
        // The axis point at the contact's height (the nozzle is tilted a little).
        let along = (centre.y - self.opening.y) / self.axis.y;
        let on_axis = self.opening + self.axis * along;
        let (dx, dz) = (
            f64::from(centre.x - on_axis.x),
            f64::from(centre.z - on_axis.z),
        );
        let (low, high) = (
            centre.y + 2.0 * self.nozzle_radius,
            centre.y + 6.0 * self.nozzle_radius,
        );
        let above: Vec<f32> = falling
            .iter()
            .filter(|(p, _)| p.y >= low && p.y < high)
            .map(|(_, v)| v.length())
            .collect();
        let rope_speed = if above.is_empty() {
            0.0
        } else {
            f64::from(above.iter().sum::<f32>()) / above.len() as f64
        };
        Some(Sample {
            time: world.time(),
            angle: dz.atan2(dx),
            radius: (dx * dx + dz * dz).sqrt(),
            height: f64::from(centre.y - self.plate),
            rope_speed,
        })
    }
}

/// `angle` (in (-pi, pi]) moved by whole turns to lie within half a turn of `previous`.
fn unwrap(previous: f64, angle: f64) -> f64 {
    let turns = ((previous - angle) / (2.0 * PI)).round();
    angle + turns * 2.0 * PI
}

/// The least-squares slope of angle against time, rad/s.
fn slope(samples: &[Sample]) -> f64 {
    let n = samples.len() as f64;
    let mean_t = samples.iter().map(|s| s.time).sum::<f64>() / n;
    let mean_a = samples.iter().map(|s| s.angle).sum::<f64>() / n;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for s in samples {
        sxy += (s.time - mean_t) * (s.angle - mean_a);
        sxx += (s.time - mean_t).powi(2);
    }
    if sxx > 0.0 {
        sxy / sxx
    } else {
        0.0
    }
}

/// One run of a flow-rate sweep and the scale it is compared with.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SweepReport {
    /// Every run, in the order of the flow scales.
    pub runs: Vec<CoilReport>,
    /// The geometric mean of the runs' `gravitational_ratio`: the law's measured constant.
    pub mean_gravitational_ratio: f64,
    /// The largest |ratio / mean - 1| over the runs: how far the runs depart from one
    /// constant, a fraction.
    pub gravitational_spread: f64,
    /// Omega = c Q^b fitted over the runs: the measured b.
    pub frequency_exponent: f64,
    /// The same fit of the gravitational scale (g Q³ / (nu a⁸))^(1/4) with each run's measured
    /// a: the b the gravitational law predicts (3/4 at a fixed a). The viscous regime's
    /// Omega ~ U1 / H would give 1 at a fixed a, the inertial one's (Q⁴ / (nu a¹⁰))^(1/3) 4/3.
    pub gravitational_exponent: f64,
}

impl SweepReport {
    /// Every run's failed checks, then the sweep's: with more than one run, each run's
    /// Omega / (g Q³ / (nu a⁸))^(1/4) within [`GRAVITATIONAL_TOLERANCE`] of the mean.
    pub fn failures(&self) -> Vec<String> {
        let mut failures: Vec<String> = self.runs.iter().flat_map(CoilReport::failures).collect();
        if self.runs.len() > 1 && self.gravitational_spread > GRAVITATIONAL_TOLERANCE {
            failures.push(format!(
                "Omega departs from the gravitational scale by {:.1} % (at most {:.0} %)",
                self.gravitational_spread * 100.0,
                GRAVITATIONAL_TOLERANCE * 100.0
            ));
        }
        failures
    }
}

/// Runs `config` at each of `flow_scales` and compares the frequencies with the gravitational
/// scale. `progress` hears (run index, fraction of that run done).
pub fn sweep(
    config: &CoilConfig,
    flow_scales: &[f64],
    progress: &mut dyn FnMut(usize, f64),
) -> Result<SweepReport, CoilError> {
    let configs: Vec<CoilConfig> = flow_scales
        .iter()
        .map(|&flow_scale| CoilConfig {
            flow_scale,
            ..config.clone()
        })
        .collect();
    // Every configuration checked before any runs: a mistake in the last is not found after
    // minutes of the first.
    for run_config in &configs {
        setup(run_config)?;
    }
    let mut runs = Vec::with_capacity(configs.len());
    for (i, run_config) in configs.iter().enumerate() {
        runs.push(run(run_config, &mut |f| progress(i, f))?);
    }
    let count = runs.len().max(1) as f64;
    let mean_gravitational_ratio =
        (runs.iter().map(|r| r.gravitational_ratio.ln()).sum::<f64>() / count).exp();
    let gravitational_spread = runs
        .iter()
        .map(|r| (r.gravitational_ratio / mean_gravitational_ratio - 1.0).abs())
        .fold(0.0, f64::max);
    let points: Vec<(f64, f64)> = runs
        .iter()
        .map(|r| (r.flow_rate, r.angular_frequency.abs()))
        .collect();
    let exponent =
        |points: &[(f64, f64)]| super::fit::power_law(points).map_or(f64::NAN, |f| f.exponent);
    let law: Vec<(f64, f64)> = runs
        .iter()
        .map(|r| (r.flow_rate, r.gravitational_frequency))
        .collect();
    Ok(SweepReport {
        frequency_exponent: exponent(&points),
        gravitational_exponent: exponent(&law),
        runs,
        mean_gravitational_ratio,
        gravitational_spread,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unwrapping_follows_the_angle_across_turns() {
        let mut angle = 0.0;
        let mut previous = 0.0;
        for k in 1..=40 {
            let true_angle = f64::from(k) * 0.5;
            let wrapped = true_angle.sin().atan2(true_angle.cos());
            angle = unwrap(previous, wrapped);
            previous = angle;
        }
        assert!((angle - 20.0).abs() < 1e-9);
    }
}
