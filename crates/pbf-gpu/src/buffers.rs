//! A world's buffers on the GPU and the bind group that names them for every pass.

use super::device::Gpu;
use super::uniforms::{GridShape, Uniforms};

/// Bytes of one particle's vec4 (xyz and an unused w: WGSL's storage arrays of vec3 are
/// padded to 16 bytes anyway).
pub(crate) const VEC4: u64 = 16;
/// Bytes of one u32 or f32.
pub(crate) const WORD: u64 = 4;
/// Entries of `scalars`: the viscosity solve's (`SCALAR_*` in the shader, 0 to 11), then the
/// step's statistics (`SCALAR_STATS`, [`STATS`] of them).
const SCALARS: u64 = 32;
/// Where the step's viscosity statistics sit among them (`SCALAR_STEP_ITERATIONS`,
/// `SCALAR_STEP_RESIDUAL`, `SCALAR_STEP_MOST`, `SCALAR_STEP_CUT`), and their bytes.
pub(crate) const STEP_SCALARS_OFFSET: u64 = 8 * WORD;
pub(crate) const STEP_SCALARS_BYTES: u64 = 4 * WORD;
/// Where the step's statistics start among the scalars (`SCALAR_STATS`), and their count
/// (`STAT_LANES`; `measure.rs` reads them).
pub(crate) const STATS_OFFSET: u64 = 16 * WORD;
pub(crate) const STATS: u64 = 12;
/// The bytes a step reads back: the scalars from the step's viscosity statistics to the end
/// of its statistics.
pub(crate) const STEP_READBACK_BYTES: u64 = STATS_OFFSET + STATS * WORD - STEP_SCALARS_OFFSET;
/// Partial sums per workgroup: the statistics' lanes (the viscosity solve uses 3).
const PARTIAL_LANES: u64 = STATS;

/// The storage of one world: the particle arrays, the grid's, and a staging buffer for the
/// once-per-step readback.
pub(crate) struct Buffers {
    pub uniforms: wgpu::Buffer,
    pub position: wgpu::Buffer,
    pub velocity: wgpu::Buffer,
    pub predicted: wgpu::Buffer,
    pub corrected: wgpu::Buffer,
    pub ids: wgpu::Buffer,
    pub cell_of: wgpu::Buffer,
    pub cell_count: wgpu::Buffer,
    pub sorted4: wgpu::Buffer,
    pub sorted1: wgpu::Buffer,
    pub density: wgpu::Buffer,
    pub new_velocity: wgpu::Buffer,
    pub viscous_change: wgpu::Buffer,
    /// `viscous_change` at a step's start, to step it again (`SolveRecording::Adaptive`).
    pub viscous_backup: wgpu::Buffer,
    pub scalars: wgpu::Buffer,
    /// By rheology source, the sub-step's constants (`rheology::table`), rewritten when the
    /// parameters change.
    pub rheology_table: wgpu::Buffer,
    /// Each particle's conformation tensor, two vec4 per particle (xx, yy, zz; xy, xz, yz),
    /// sorted with the particles; only the conformation model's passes touch it.
    pub conformation: wgpu::Buffer,
    /// The stored stresses (Pa), laid out as `conformation`; the sort's target for it too.
    pub stress: wgpu::Buffer,
    /// The workgroup counts (x, y, z) of the viscosity solve's per-particle passes: all the
    /// particles' workgroups while the solve runs, 0 once it has converged, so that the
    /// iterations recorded past convergence dispatch nothing.
    pub solve_dispatch: wgpu::Buffer,
    /// Binds `solve_dispatch` for the reductions that write it (group 1).
    pub dispatch_group: wgpu::BindGroup,
    /// A step's start, to step it again (`SolveRecording::Adaptive`): positions,
    /// velocities, ids and conformations, copied before a step that may be cut. Copy targets
    /// only, never bound.
    pub position_backup: wgpu::Buffer,
    pub velocity_backup: wgpu::Buffer,
    pub ids_backup: wgpu::Buffer,
    pub conformation_backup: wgpu::Buffer,
    /// A frame's readback, one array at a time as the particles are asked for
    /// (`frame.rs`): as large as the largest, the conformations.
    pub staging: wgpu::Buffer,
    /// Every step's readback: the viscosity solve's step statistics and the step's
    /// statistics ([`STEP_READBACK_BYTES`]).
    pub step_staging: wgpu::Buffer,
    pub bind_group: wgpu::BindGroup,
    /// Particles the buffers can hold.
    pub capacity: usize,
}

impl Buffers {
    /// Buffers for up to `capacity` particles on `grid`, the uniforms `uniforms`, the walls' drag table
    /// `shear` (`WallGeometry::shear_table`), and the per-particle viscosities: each id's
    /// rheology source and the table by source (`rheology.rs`; both empty for one rheology).
    pub fn new(
        gpu: &Gpu,
        capacity: usize,
        grid: &GridShape,
        uniforms: &Uniforms,
        shear: &[[f32; 2]],
        (sources_by_id, table): (&[u32], &[super::rheology::Entry]),
    ) -> Self {
        let device = &gpu.device;
        let n = capacity as u64;
        let storage = |label: &str, bytes: u64| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                // wgpu refuses empty bindings.
                size: bytes.max(VEC4),
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_SRC
                    | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let uniforms_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("uniforms"),
            size: std::mem::size_of::<Uniforms>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        gpu.queue
            .write_buffer(&uniforms_buffer, 0, bytemuck::bytes_of(uniforms));
        let cells = u64::from(grid.cells()) + 1;
        let position = storage("position", n * VEC4);
        let velocity = storage("velocity", n * VEC4);
        let predicted = storage("predicted", n * VEC4);
        let corrected = storage("corrected", n * VEC4);
        let lambdas = storage("lambdas", n * WORD);
        let ids = storage("ids", n * WORD);
        let cell_of = storage("cell_of", n * WORD);
        let rank = storage("rank", n * WORD);
        let cell_count = storage("cell_count", cells * WORD);
        let block_sums = storage("block_sums", u64::from(grid.scan_blocks()) * WORD);
        let cell_first = storage("cell_first", cells * WORD);
        let sorted4 = storage("sorted4", 4 * n * VEC4);
        let sorted1 = storage("sorted1", 2 * n * WORD);
        let density = storage("density", n * VEC4);
        let new_velocity = storage("new_velocity", n * VEC4);
        let neighbour_count = storage("neighbour_count", n * WORD);
        let groups = u64::from((n as u32).div_ceil(super::pipelines::WORKGROUP));
        let cg_rhs = storage("cg_rhs", n * VEC4);
        let cg_residual = storage("cg_residual", n * VEC4);
        let cg_preconditioned = storage("cg_preconditioned", n * VEC4);
        let cg_direction = storage("cg_direction", n * VEC4);
        let cg_product = storage("cg_product", n * VEC4);
        let viscous_change = storage("viscous_change", n * VEC4);
        let viscous_backup = storage("viscous_backup", n * VEC4);
        let preconditioner = storage("preconditioner", 3 * n * VEC4);
        let wall_drag = storage("wall_drag", n * VEC4);
        let partials = storage("partials", PARTIAL_LANES * groups * WORD);
        let scalars = storage("scalars", SCALARS * WORD);
        let shear_table = storage("shear_table", shear.len() as u64 * 8);
        let source_of_id = storage("source_of_id", sources_by_id.len() as u64 * WORD);
        let rheology_table = storage("rheology_table", table.len() as u64 * 2 * VEC4);
        if !table.is_empty() {
            gpu.queue
                .write_buffer(&source_of_id, 0, bytemuck::cast_slice(sources_by_id));
            gpu.queue
                .write_buffer(&rheology_table, 0, bytemuck::cast_slice(table));
        }
        let conformation = storage("conformation", 2 * n * VEC4);
        let stress = storage("stress", 2 * n * VEC4);
        let solve_dispatch = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("solve_dispatch"),
            size: 3 * WORD,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::INDIRECT,
            mapped_at_creation: false,
        });
        let dispatch_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("pbf solve dispatch"),
            layout: &gpu.pipelines.dispatch_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: solve_dispatch.as_entire_binding(),
            }],
        });
        gpu.queue
            .write_buffer(&shear_table, 0, bytemuck::cast_slice(shear));
        let read_back = |label: &str, bytes: u64| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: bytes,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        // The largest array read back: the conformations, 2 vec4 a particle.
        let staging = read_back("staging", (2 * n * VEC4).max(VEC4));
        let step_staging = read_back("step_staging", STEP_READBACK_BYTES);
        let position_backup = storage("position_backup", n * VEC4);
        let velocity_backup = storage("velocity_backup", n * VEC4);
        let ids_backup = storage("ids_backup", n * WORD);
        let conformation_backup = storage("conformation_backup", 2 * n * VEC4);
        let bound = [
            &uniforms_buffer,
            &position,
            &velocity,
            &predicted,
            &corrected,
            &lambdas,
            &ids,
            &cell_of,
            &rank,
            &cell_count,
            &block_sums,
            &cell_first,
            &sorted4,
            &sorted1,
            &density,
            &new_velocity,
            &neighbour_count,
            &cg_rhs,
            &cg_residual,
            &cg_preconditioned,
            &cg_direction,
            &cg_product,
            &viscous_change,
            &preconditioner,
            &wall_drag,
            &partials,
            &scalars,
            &shear_table,
            &source_of_id,
            &rheology_table,
            &conformation,
            &stress,
        ];
        let entries: Vec<wgpu::BindGroupEntry> = bound
            .iter()
            .enumerate()
            .map(|(binding, buffer)| wgpu::BindGroupEntry {
                binding: binding as u32,
                resource: buffer.as_entire_binding(),
            })
            .collect();
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("pbf step"),
            layout: &gpu.pipelines.layout,
            entries: &entries,
        });
        Self {
            uniforms: uniforms_buffer,
            position,
            velocity,
            predicted,
            corrected,
            ids,
            cell_of,
            cell_count,
            sorted4,
            sorted1,
            density,
            new_velocity,
            viscous_change,
            viscous_backup,
            scalars,
            rheology_table,
            conformation,
            stress,
            solve_dispatch,
            dispatch_group,
            position_backup,
            velocity_backup,
            ids_backup,
            conformation_backup,
            staging,
            step_staging,
            bind_group,
            capacity,
        }
    }
}
