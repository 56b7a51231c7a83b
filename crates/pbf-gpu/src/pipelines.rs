//! The step's compute pipelines: one per entry point of `shaders/step.wgsl`, compiled once per
//! device, all on one bind group layout (the uniforms and the storage buffers, group 0); the
//! viscosity solve's three reductions also bind group 1, the indirect dispatch arguments of
//! the solve's per-particle passes, which those passes then read as their workgroup count (a
//! buffer may not be both in one dispatch, so the passes that read it do not bind it).

/// The WGSL source of the step.
const SOURCE: &str = include_str!("shaders/step.wgsl");

/// Storage buffers of the step's main bind group (`shaders/step.wgsl`, group 0): more than
/// the 8 WebGPU guarantees, so the device is asked for the adapter's own limit (lavapipe's is
/// 32).
pub(crate) const STORAGE_BUFFERS: u32 = 31;
/// Invocations per workgroup of the per-particle passes (`WORKGROUP` in the shader).
pub(crate) const WORKGROUP: u32 = 128;
/// Cells per workgroup of the prefix sum (`SCAN` in the shader).
pub(crate) const SCAN: u32 = 256;

/// One pipeline per pass.
pub(crate) struct Pipelines {
    pub layout: wgpu::BindGroupLayout,
    /// Group 1: the solve's dispatch arguments, written by `reduce_start`, `reduce_alpha` and
    /// `reduce_beta`.
    pub dispatch_layout: wgpu::BindGroupLayout,
    pub predict: wgpu::ComputePipeline,
    pub count: wgpu::ComputePipeline,
    pub scan_blocks: wgpu::ComputePipeline,
    pub scan_top: wgpu::ComputePipeline,
    pub add_offsets: wgpu::ComputePipeline,
    pub place_slots: wgpu::ComputePipeline,
    pub stable_ranks: wgpu::ComputePipeline,
    pub scatter: wgpu::ComputePipeline,
    pub hold_positions: wgpu::ComputePipeline,
    pub lambdas: wgpu::ComputePipeline,
    pub corrections: wgpu::ComputePipeline,
    pub update_velocities: wgpu::ComputePipeline,
    pub density_vorticity: wgpu::ComputePipeline,
    pub confine_and_smooth: wgpu::ComputePipeline,
    pub viscosity_assemble: wgpu::ComputePipeline,
    pub viscosity_residual: wgpu::ComputePipeline,
    pub reduce_start: wgpu::ComputePipeline,
    pub viscosity_product: wgpu::ComputePipeline,
    pub reduce_alpha: wgpu::ComputePipeline,
    pub viscosity_update: wgpu::ComputePipeline,
    pub reduce_beta: wgpu::ComputePipeline,
    pub viscosity_direction: wgpu::ComputePipeline,
    pub viscosity_finish: wgpu::ComputePipeline,
    pub reduce_finish: wgpu::ComputePipeline,
    pub scatter_conformation: wgpu::ComputePipeline,
    pub stresses: wgpu::ComputePipeline,
    pub apply_stress: wgpu::ComputePipeline,
    pub advance_conformation: wgpu::ComputePipeline,
    pub stats_partial: wgpu::ComputePipeline,
    pub stats_total: wgpu::ComputePipeline,
}

impl Pipelines {
    pub fn new(device: &wgpu::Device) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("pbf step"),
            source: wgpu::ShaderSource::Wgsl(SOURCE.into()),
        });
        let storage = |binding: u32| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only: false },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let mut entries = vec![wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        }];
        entries.extend((1..=STORAGE_BUFFERS).map(storage));
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("pbf step"),
            entries: &entries,
        });
        let dispatch_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("pbf solve dispatch"),
            entries: &[storage(0)],
        });
        let main = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("pbf step"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let with_dispatch = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("pbf solve reduction"),
            bind_group_layouts: &[Some(&layout), Some(&dispatch_layout)],
            immediate_size: 0,
        });
        let on = |layout: &wgpu::PipelineLayout, entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let pipeline = |entry: &str| on(&main, entry);
        let reduction = |entry: &str| on(&with_dispatch, entry);
        Self {
            predict: pipeline("predict"),
            count: pipeline("count"),
            scan_blocks: pipeline("scan_blocks"),
            scan_top: pipeline("scan_top"),
            add_offsets: pipeline("add_offsets"),
            place_slots: pipeline("place_slots"),
            stable_ranks: pipeline("stable_ranks"),
            scatter: pipeline("scatter"),
            hold_positions: pipeline("hold_positions"),
            lambdas: pipeline("lambda_pass"),
            corrections: pipeline("correction_pass"),
            update_velocities: pipeline("update_velocities"),
            density_vorticity: pipeline("density_vorticity"),
            confine_and_smooth: pipeline("confine_and_smooth"),
            viscosity_assemble: pipeline("viscosity_assemble"),
            viscosity_residual: pipeline("viscosity_residual"),
            reduce_start: reduction("reduce_start"),
            viscosity_product: pipeline("viscosity_product"),
            reduce_alpha: reduction("reduce_alpha"),
            viscosity_update: pipeline("viscosity_update"),
            reduce_beta: reduction("reduce_beta"),
            viscosity_direction: pipeline("viscosity_direction"),
            viscosity_finish: pipeline("viscosity_finish"),
            reduce_finish: pipeline("reduce_finish"),
            scatter_conformation: pipeline("scatter_conformation"),
            stresses: pipeline("stresses"),
            apply_stress: pipeline("apply_stress"),
            advance_conformation: pipeline("advance_conformation"),
            stats_partial: pipeline("stats_partial"),
            stats_total: pipeline("stats_total"),
            layout,
            dispatch_layout,
        }
    }
}
