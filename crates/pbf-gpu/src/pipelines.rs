//! The step's compute pipelines: one per entry point of `shaders/step.wgsl`, all on one bind
//! group layout (the uniforms and the storage buffers), compiled once per device.

use super::device::STORAGE_BUFFERS;

/// The WGSL source of the step.
const SOURCE: &str = include_str!("shaders/step.wgsl");

/// Invocations per workgroup of the per-particle passes (`WORKGROUP` in the shader).
pub(crate) const WORKGROUP: u32 = 128;
/// Cells per workgroup of the prefix sum (`SCAN` in the shader).
pub(crate) const SCAN: u32 = 256;

/// One pipeline per pass.
pub(crate) struct Pipelines {
    pub layout: wgpu::BindGroupLayout,
    pub predict: wgpu::ComputePipeline,
    pub count: wgpu::ComputePipeline,
    pub scan_blocks: wgpu::ComputePipeline,
    pub scan_top: wgpu::ComputePipeline,
    pub add_offsets: wgpu::ComputePipeline,
    pub scatter: wgpu::ComputePipeline,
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
}

impl Pipelines {
    pub fn new(device: &wgpu::Device) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("pbf step"),
            source: wgpu::ShaderSource::Wgsl(SOURCE.into()),
        });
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
        entries.extend(
            (1..=STORAGE_BUFFERS).map(|binding| wgpu::BindGroupLayoutEntry {
                binding,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Storage { read_only: false },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }),
        );
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("pbf step"),
            entries: &entries,
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("pbf step"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = |entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        Self {
            predict: pipeline("predict"),
            count: pipeline("count"),
            scan_blocks: pipeline("scan_blocks"),
            scan_top: pipeline("scan_top"),
            add_offsets: pipeline("add_offsets"),
            scatter: pipeline("scatter"),
            lambdas: pipeline("lambda_pass"),
            corrections: pipeline("correction_pass"),
            update_velocities: pipeline("update_velocities"),
            density_vorticity: pipeline("density_vorticity"),
            confine_and_smooth: pipeline("confine_and_smooth"),
            viscosity_assemble: pipeline("viscosity_assemble"),
            viscosity_residual: pipeline("viscosity_residual"),
            reduce_start: pipeline("reduce_start"),
            viscosity_product: pipeline("viscosity_product"),
            reduce_alpha: pipeline("reduce_alpha"),
            viscosity_update: pipeline("viscosity_update"),
            reduce_beta: pipeline("reduce_beta"),
            viscosity_direction: pipeline("viscosity_direction"),
            viscosity_finish: pipeline("viscosity_finish"),
            reduce_finish: pipeline("reduce_finish"),
            layout,
        }
    }
}
