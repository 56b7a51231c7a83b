//! The GPU: one adapter, its device and queue, and the step's compiled pipelines, shared by
//! every world stepped on it.

use std::sync::{Arc, Mutex};

use super::error::GpuError;
use super::pipelines::{Pipelines, STORAGE_BUFFERS};

/// The most storage buffers one pass binds: the viscosity solve's reductions bind group 1 (the
/// indirect dispatch arguments they write) beside group 0.
const STORAGE_BUFFERS_PER_PASS: u32 = STORAGE_BUFFERS + 1;

/// An adapter ready to step worlds: device, queue and pipelines. Cheap to share
/// (`Arc<Gpu>`); the queue serialises the worlds' submissions.
pub struct Gpu {
    pub(crate) device: wgpu::Device,
    pub(crate) queue: wgpu::Queue,
    pub(crate) pipelines: Pipelines,
    info: wgpu::AdapterInfo,
    /// The first error the device reported outside an error scope (a lost device, an out of
    /// memory while stepping): the worlds stepped on it then stop with it.
    failure: Arc<Mutex<Option<String>>>,
}

impl Gpu {
    /// Opens the best Vulkan adapter whose name contains `wanted` (any adapter when `None`;
    /// case-insensitive): a discrete GPU before an integrated one, before a virtual one, before
    /// a CPU driver such as Mesa's lavapipe. [`GpuError::NoAdapter`] when none is found.
    pub fn open(wanted: Option<&str>) -> Result<Arc<Gpu>, GpuError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::VULKAN));
        let found: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
        let wanted_lower = wanted.map(str::to_lowercase);
        let mut matching: Vec<wgpu::Adapter> = adapters
            .into_iter()
            .filter(|a| {
                let name = a.get_info().name.to_lowercase();
                wanted_lower.as_ref().is_none_or(|w| name.contains(w))
            })
            .collect();
        matching.sort_by_key(|a| preference(a.get_info().device_type));
        let Some(adapter) = matching.into_iter().next() else {
            let reason = if found.is_empty() {
                "Vulkan lists none (install a GPU driver, or Mesa's lavapipe: Debian's \
                 mesa-vulkan-drivers)"
                    .to_string()
            } else {
                format!("Vulkan lists {}", found.join(", "))
            };
            return Err(GpuError::NoAdapter {
                wanted: wanted.map(str::to_string),
                reason,
            });
        };
        Self::on(adapter)
    }

    fn on(adapter: wgpu::Adapter) -> Result<Arc<Gpu>, GpuError> {
        let info = adapter.get_info();
        let limits = adapter.limits();
        let refuse = |reason: String| GpuError::Device {
            adapter: info.name.clone(),
            reason,
        };
        if limits.max_storage_buffers_per_shader_stage < STORAGE_BUFFERS_PER_PASS {
            return Err(refuse(format!(
                "it binds {} storage buffers per pass, the step needs \
                 {STORAGE_BUFFERS_PER_PASS}",
                limits.max_storage_buffers_per_shader_stage
            )));
        }
        // Timestamps give the stage times, where the adapter has them.
        let features = adapter.features() & wgpu::Features::TIMESTAMP_QUERY;
        let descriptor = wgpu::DeviceDescriptor {
            label: Some("pbf-gpu"),
            required_features: features,
            required_limits: limits,
            ..Default::default()
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&descriptor))
            .map_err(|e| refuse(e.to_string()))?;
        let failure = Arc::new(Mutex::new(None));
        let slot = Arc::clone(&failure);
        // wgpu's default handler panics; a world instead stops with the error.
        device.on_uncaptured_error(Arc::new(move |error: wgpu::Error| {
            let mut slot = slot.lock().unwrap_or_else(|e| e.into_inner());
            slot.get_or_insert_with(|| error.to_string());
        }));
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let pipelines = Pipelines::new(&device);
        if let Some(error) = pollster::block_on(scope.pop()) {
            return Err(refuse(format!(
                "the step's shaders do not compile: {error}"
            )));
        }
        Ok(Arc::new(Gpu {
            device,
            queue,
            pipelines,
            info,
            failure,
        }))
    }

    /// The adapter's name as its driver gives it ("NVIDIA H100 80GB HBM3", "llvmpipe (LLVM
    /// 15.0.6, 256 bits)").
    pub fn adapter_name(&self) -> &str {
        &self.info.name
    }

    /// The adapter in one line for people: name, kind and driver.
    pub fn describe(&self) -> String {
        let kind = match self.info.device_type {
            wgpu::DeviceType::DiscreteGpu => "discrete GPU",
            wgpu::DeviceType::IntegratedGpu => "integrated GPU",
            wgpu::DeviceType::VirtualGpu => "virtual GPU",
            wgpu::DeviceType::Cpu => "software (CPU) driver",
            wgpu::DeviceType::Other => "unknown kind",
        };
        let driver = [&self.info.driver, &self.info.driver_info]
            .into_iter()
            .filter(|s| !s.is_empty())
            .cloned()
            .collect::<Vec<_>>()
            .join(" ");
        if driver.is_empty() {
            format!("{} ({kind}, Vulkan)", self.info.name)
        } else {
            format!("{} ({kind}, Vulkan, {driver})", self.info.name)
        }
    }

    /// Whether the adapter has timestamp queries, which give the GPU's stage times.
    pub fn has_timestamps(&self) -> bool {
        self.device
            .features()
            .contains(wgpu::Features::TIMESTAMP_QUERY)
    }

    /// The largest storage buffer one binding may hold, bytes: it caps the particles a world
    /// may have on this adapter (64 bytes each in the largest buffer, the sort's target).
    pub fn max_binding_bytes(&self) -> u64 {
        self.device.limits().max_storage_buffer_binding_size
    }

    /// The device's first uncaptured error, if it reported one.
    pub(crate) fn failure(&self) -> Option<String> {
        self.failure
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }
}

fn preference(kind: wgpu::DeviceType) -> u8 {
    match kind {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    }
}
