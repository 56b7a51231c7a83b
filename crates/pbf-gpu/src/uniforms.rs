//! The step's uniform block (`Params` in `shaders/step.wgsl`): the sub-step's constants, the
//! walls and the grid, laid out field for field as the shader declares them.

use pbf_sim::conformation::{lattice_moment, stored_modulus_limit, MAX_STRETCH};
use pbf_sim::emitter::Pipe;
use pbf_sim::kernels::Kernels;
use pbf_sim::scene::Container;
use pbf_sim::walls::WallGeometry;
use pbf_sim::{SimParams, LAPLACIAN_EPSILON, LAPLACIAN_FACTOR, MAX_CORRECTION_PER_SPACING};

use super::pipelines::{SCAN, WORKGROUP};
use super::rheology;

/// The most grid cells a world's grid may have: the prefix sum dispatches one workgroup per
/// 256 cells, and a dispatch has at most 65,535 workgroups per dimension.
const MAX_CELLS: u64 = 65_535 * SCAN as u64 - 1;
/// Cells per particle the grid may use before its cells grow past h (as on the CPU, so a huge
/// container around a small fluid does not take the memory).
const CELLS_PER_PARTICLE: u64 = 4;
const MIN_CELL_BUDGET: u64 = 1 << 16;

/// Where the grid lies: a box around the container, cells of at least h.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct GridShape {
    /// Lower corner, m.
    pub origin: [f32; 3],
    /// Cell side, m (h unless the cell budget made it larger).
    pub cell: f32,
    /// Cells per axis.
    pub dims: [u32; 3],
}

impl GridShape {
    /// The grid over `container` for kernels of radius `h` (m) and `particles` particles.
    /// Particles outside it (above an open top) fall into its border cells: the cell
    /// coordinates are clamped, which keeps particles closer than h in adjacent cells.
    pub fn new(container: &Container, h: f32, particles: usize) -> Self {
        let origin = container.min.map(|c| c - h);
        let mut upper = container.max.map(|c| c + h);
        if container.open_top {
            // Room for a splash above the walls; higher up the border cells take them.
            upper[1] += 4.0 * h;
        }
        let budget = (particles as u64 * CELLS_PER_PARTICLE).clamp(MIN_CELL_BUDGET, MAX_CELLS);
        let mut cell = h;
        loop {
            let dims: [u32; 3] = std::array::from_fn(|a| {
                (((upper[a] - origin[a]) / cell).ceil().clamp(1.0, 1e6)) as u32
            });
            let count: u64 = dims.iter().map(|&d| u64::from(d)).product();
            if count <= budget {
                return Self { origin, cell, dims };
            }
            cell *= 1.25;
        }
    }

    /// Cells in the grid.
    pub fn cells(&self) -> u32 {
        self.dims.iter().product()
    }

    /// Workgroups (blocks of 256 cells) of the prefix sum over the cells and one more entry.
    pub fn scan_blocks(&self) -> u32 {
        (self.cells() + 1).div_ceil(SCAN)
    }
}

/// `Params` of the shader, 624 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct Uniforms {
    n: u32,
    cells: u32,
    blocks: u32,
    plane_count: u32,
    dims: [u32; 4],
    origin: [f32; 4],
    h: f32,
    h2: f32,
    poly6_norm: f32,
    spiky_grad_norm: f32,
    rest_density: f32,
    mass: f32,
    self_density: f32,
    relaxation: f32,
    over_relaxation: f32,
    s_corr_k: f32,
    s_corr_n: u32,
    inverse_w_delta_q: f32,
    max_correction: f32,
    vorticity: f32,
    xsph: f32,
    dt: f32,
    gravity: [f32; 4],
    lower: [f32; 4],
    upper: [f32; 4],
    inner_lower: [f32; 4],
    inner_upper: [f32; 4],
    container_lower: [f32; 4],
    container_upper: [f32; 4],
    clamp_margin: f32,
    wall_offset: f32,
    contact_distance: f32,
    friction: f32,
    restitution: f32,
    volume: f32,
    materials: u32,
    pipe_count: u32,
    groups: u32,
    pair_scale: f32,
    wall_scale: f32,
    laplacian_epsilon: f32,
    shear_offset: f32,
    tolerance2: f32,
    speed_floor2: f32,
    max_iterations: u32,
    stored_stress_limit: f32,
    lattice_moment: f32,
    max_stretch: f32,
    unused: u32,
    own_rheology: [[f32; 4]; 2],
    planes: [[f32; 4]; 6],
    pipes: [[f32; 4]; 3 * MAX_PIPES],
}

/// The most emitters with a pipe one GPU world may have: their geometry is in the uniforms.
pub const MAX_PIPES: usize = 4;

impl Uniforms {
    /// The constants of a sub-step of `params` for `n` particles inside `container`'s
    /// `walls`, on `grid`: what `pbf_sim`'s `Context` derives for the CPU passes. `materials`
    /// is the length of the rheology table (`rheology.rs`), 0 where the parameters' rheology
    /// is everyone's.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        params: &SimParams,
        container: &Container,
        walls: &WallGeometry,
        grid: &GridShape,
        n: usize,
        materials: u32,
        held: &[Pipe],
    ) -> Self {
        let kernels = Kernels::new(params.smoothing_radius);
        let mass = params.particle_mass();
        let delta_q = params.s_corr_delta_q * params.smoothing_radius;
        let w_delta_q = kernels.poly6(delta_q * delta_q);
        let mut pipes = [[0.0; 4]; 3 * MAX_PIPES];
        for (slot, pipe) in pipes.chunks_mut(3).zip(held) {
            slot[0] = pipe.opening.extend(pipe.reach).to_array();
            slot[1] = pipe.direction.extend(pipe.bore2).to_array();
            slot[2] = pipe.velocity.extend(0.0).to_array();
        }
        let mut planes = [[0.0; 4]; 6];
        for (slot, plane) in planes.iter_mut().zip(&walls.planes) {
            *slot = [plane.axis as f32, plane.position, plane.inward, 0.0];
        }
        let [gx, gy, gz] = params.gravity;
        // The viscosity solve's constants, as `ViscositySolver::assemble` has them: for one
        // rheology the scales hold its nu; per particle they hold dt alone and the shader
        // multiplies in each pair's mean nu and each particle's nu against the walls.
        let dt = params.substep_length();
        let h = params.smoothing_radius;
        // One rheology: the solve's viscosity is the polymer's within the sub-step plus the
        // solvent's (`viscosity` alone for a Newtonian fluid), the walls' its relaxing part.
        let own_rheology = rheology::own_entry(params);
        let (nu, wall_nu) = if materials > 0 {
            (1.0, 1.0)
        } else {
            (own_rheology[0][0], own_rheology[0][1])
        };
        let volume = mass / params.rest_density;
        Self {
            n: n as u32,
            cells: grid.cells(),
            blocks: grid.scan_blocks(),
            plane_count: walls.planes.len().min(6) as u32,
            dims: [grid.dims[0], grid.dims[1], grid.dims[2], 0],
            origin: [
                grid.origin[0],
                grid.origin[1],
                grid.origin[2],
                1.0 / grid.cell,
            ],
            h: kernels.h,
            h2: kernels.h2,
            poly6_norm: kernels.poly6_norm(),
            spiky_grad_norm: kernels.spiky_grad_norm(),
            rest_density: params.rest_density,
            mass,
            self_density: mass * kernels.poly6(0.0),
            relaxation: params.relaxation,
            over_relaxation: params.over_relaxation,
            s_corr_k: params.s_corr_k,
            s_corr_n: params.s_corr_n,
            inverse_w_delta_q: if w_delta_q > 0.0 {
                1.0 / w_delta_q
            } else {
                0.0
            },
            max_correction: params.particle_spacing * MAX_CORRECTION_PER_SPACING,
            vorticity: params.vorticity,
            xsph: params.xsph,
            dt: params.substep_length(),
            gravity: [gx, gy, gz, 0.0],
            lower: finite4(walls.lower),
            upper: finite4(walls.upper),
            inner_lower: finite4(walls.inner_lower),
            inner_upper: finite4(walls.inner_upper),
            container_lower: finite4(container.min),
            container_upper: {
                let [x, y, z, _] = finite4(container.max);
                [x, y, z, if container.open_top { 1.0 } else { 0.0 }]
            },
            clamp_margin: walls.clamp_margin,
            wall_offset: walls.density_offset,
            contact_distance: walls.contact_distance,
            friction: walls.friction,
            restitution: walls.restitution,
            volume,
            materials,
            pipe_count: held.len().min(MAX_PIPES) as u32,
            groups: (n as u32).div_ceil(WORKGROUP),
            pair_scale: -LAPLACIAN_FACTOR * nu * dt * volume * walls.laplacian_correction,
            wall_scale: LAPLACIAN_FACTOR * wall_nu * dt / (h * h),
            laplacian_epsilon: LAPLACIAN_EPSILON * h * h,
            shear_offset: walls.shear_offset,
            tolerance2: params.viscosity_tolerance * params.viscosity_tolerance,
            speed_floor2: n as f32 * SPEED_FLOOR2,
            max_iterations: params.viscosity_max_iterations,
            stored_stress_limit: stored_modulus_limit(params.rest_density, h, dt),
            lattice_moment: lattice_moment(params.particle_spacing, h),
            max_stretch: MAX_STRETCH,
            unused: 0,
            own_rheology,
            planes,
            pipes,
        }
    }

    /// Whether some emitter's pipe holds fluid.
    pub fn holds(&self) -> bool {
        self.pipe_count > 0
    }

    /// The same constants for `n` particles: an emitter added some.
    pub fn for_count(&self, n: usize) -> Self {
        Self {
            n: n as u32,
            groups: (n as u32).div_ceil(WORKGROUP),
            speed_floor2: n as f32 * SPEED_FLOOR2,
            ..*self
        }
    }
}

/// The viscosity solve's speed floor per particle, squared (m²/s²): the CPU's 1e-4 m/s, so
/// that a fluid at rest does not chase round-off.
const SPEED_FLOOR2: f32 = 1e-8;

/// The corner with an open top's infinite height as a huge finite one: shaders may assume
/// that no value is infinite.
fn finite4(v: [f32; 3]) -> [f32; 4] {
    let f = |x: f32| x.clamp(-1e30, 1e30);
    [f(v[0]), f(v[1]), f(v[2]), 0.0]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_uniform_block_is_the_shaders_size() {
        // Params in step.wgsl: 17 rows of 16 bytes, the parameters' rheology (2 rows), then
        // 6 planes of 16 and 12 pipe rows.
        assert_eq!(std::mem::size_of::<Uniforms>(), 624);
        assert_eq!(624, (19 + 2 + 6 + 12) * 16);
    }

    #[test]
    fn a_huge_container_around_few_particles_gets_larger_cells_not_more_memory() {
        let container = Container {
            min: [0.0; 3],
            max: [100.0, 100.0, 100.0],
            open_top: false,
            friction: 0.0,
            restitution: 0.0,
        };
        let grid = GridShape::new(&container, 0.1, 1000);
        assert!(u64::from(grid.cells()) <= MIN_CELL_BUDGET, "{grid:?}");
        assert!(grid.cell >= 0.1);
        let small = GridShape::new(&container, 10.0, 1000);
        assert_eq!(small.cell, 10.0);
        assert_eq!(small.dims, [12, 12, 12]);
    }
}
