//! Named scenes with the parameters they were made for. A preset can be asked for at a particle
//! count: it keeps its spacing and grows the fluid (and its container) to hold exactly that many.

use super::error::SimError;
use super::params::SimParams;
use super::scene::{Container, FluidBlock, Scene};

/// The scene presets, by name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Preset {
    /// The report's scene: 512 particles as an 8 x 8 x 8 block above an open box, Table 1
    /// parameters (150 steps of 0.016 s in the report).
    Report2018,
    /// A 1 m water column at one end of a tank (spacing 0.05 m, h 0.1 m, 4 iterations per
    /// sub-step): the benchmark scene. Extra particles deepen the tank (the flow stays the same).
    DamBreak,
    /// A block of honey falling into a glass box: the viewer's demo.
    HoneyDrop,
}

impl Preset {
    /// Every preset, in the order they are listed to users.
    pub const ALL: [Preset; 3] = [Preset::Report2018, Preset::DamBreak, Preset::HoneyDrop];

    /// The preset's name as used in JSON, the CLI and the API.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Report2018 => "report2018",
            Preset::DamBreak => "dam_break",
            Preset::HoneyDrop => "honey_drop",
        }
    }

    /// The preset of that name.
    pub fn from_name(name: &str) -> Result<Preset, SimError> {
        Preset::ALL
            .into_iter()
            .find(|p| p.name() == name)
            .ok_or_else(|| SimError::UnknownPreset {
                name: name.to_string(),
                known: Preset::ALL.map(Preset::name).join(", "),
            })
    }

    /// One sentence for people choosing a preset (the viewer's create form shows it).
    pub fn description(self) -> &'static str {
        match self {
            Preset::Report2018 => {
                "The report's scene: an 8 x 8 x 8 block falling into an open box, Table 1 \
                 parameters."
            }
            Preset::DamBreak => {
                "A 1 m water column collapsing across a tank: the benchmark scene (spacing \
                 0.05 m, 4 iterations)."
            }
            Preset::HoneyDrop => {
                "A block of honey falling into a glass box (heavy XSPH smoothing): the demo."
            }
        }
    }

    /// Particles the preset holds when no count is asked for.
    pub fn default_particles(self) -> usize {
        match self {
            Preset::Report2018 => 512,
            Preset::DamBreak => 8000,
            Preset::HoneyDrop => 8000,
        }
    }

    /// The parameters the preset was tuned with.
    pub fn params(self) -> SimParams {
        match self {
            Preset::Report2018 => SimParams::default(),
            Preset::DamBreak => dam_break_params(),
            Preset::HoneyDrop => SimParams {
                xsph: 0.2,
                vorticity: 0.0,
                ..dam_break_params()
            },
        }
    }

    /// The scene with `particles` particles (the preset's default when `None`), and the
    /// preset's parameters. The count must be at least 1.
    pub fn build(self, particles: Option<usize>) -> Result<(Scene, SimParams), SimError> {
        let count = particles.unwrap_or(self.default_particles());
        if count == 0 {
            return Err(SimError::InvalidParam {
                field: "particles".into(),
                value: "0".into(),
                allowed: "at least 1".into(),
            });
        }
        let params = self.params();
        let s = params.particle_spacing;
        let scene = match self {
            Preset::Report2018 => {
                let side = cube_side(count);
                let edge = side as f32 * s;
                let width = (edge * 2.5).max(2.0);
                let offset = (width - edge) * 0.5;
                Scene {
                    name: self.name().into(),
                    container: open_box([width, 1.0, width], 0.0),
                    blocks: vec![block([offset, 1.3, offset], [edge, edge, edge], count)],
                    emitters: vec![],
                }
            }
            Preset::DamBreak => {
                // A 1 m x 1 m column (x, y); the depth (z) holds the rest.
                let per_layer = 20 * 20;
                // At least two layers: the container must be two spacings deep.
                let depth_layers = count.div_ceil(per_layer).max(2);
                let depth = depth_layers as f32 * s;
                Scene {
                    name: self.name().into(),
                    container: open_box([3.2, 2.0, depth], 0.0),
                    blocks: vec![block([0.0, 0.0, 0.0], [1.0, 1.0, depth], count)],
                    emitters: vec![],
                }
            }
            Preset::HoneyDrop => {
                let side = cube_side(count);
                let edge = side as f32 * s;
                let width = (edge * 2.4).max(4.0 * s);
                let offset = (width - edge) * 0.5;
                let mut container = open_box([width, (edge * 1.6).max(4.0 * s), width], 0.2);
                container.open_top = true;
                Scene {
                    name: self.name().into(),
                    container,
                    blocks: vec![block(
                        [offset, edge * 0.6, offset],
                        [edge, edge, edge],
                        count,
                    )],
                    emitters: vec![],
                }
            }
        };
        Ok((scene, params))
    }
}

/// The dam break of the benchmark: spacing 0.05 m, h = 0.1 m, 4 iterations per sub-step.
fn dam_break_params() -> SimParams {
    SimParams {
        time_step: 1.0 / 60.0,
        substeps: 2,
        particle_spacing: 0.05,
        smoothing_radius: 0.1,
        iterations: 4,
        relaxation: 10.0,
        s_corr_k: 1e-5,
        vorticity: 0.0,
        xsph: 0.01,
        ..SimParams::default()
    }
}

/// The smallest n with n³ >= count.
fn cube_side(count: usize) -> usize {
    let mut side = (count as f64).cbrt().floor() as usize;
    while side * side * side < count {
        side += 1;
    }
    side.max(1)
}

fn open_box(size: [f32; 3], friction: f32) -> Container {
    Container {
        min: [0.0; 3],
        max: size,
        open_top: true,
        friction,
        restitution: 0.0,
    }
}

fn block(min: [f32; 3], size: [f32; 3], count: usize) -> FluidBlock {
    FluidBlock {
        min,
        max: std::array::from_fn(|a| min[a] + size[a]),
        velocity: [0.0; 3],
        jitter: 0.0,
        seed: 0,
        max_particles: Some(count),
    }
}
