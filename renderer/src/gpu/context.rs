//! The adapter, device and queue.

use super::GpuError;

/// Which limits to ask the device for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum GpuLimits {
    /// WebGPU's defaults (`wgpu::Limits::default()`): what a browser grants everywhere.
    WebGpuDefault,
    /// Everything the adapter offers (larger buffers: maps of millions of splats).
    #[default]
    Adapter,
}

/// A wgpu device and queue with what they were created with.
#[derive(Debug)]
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter_info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
}

impl GpuContext {
    /// The first adapter wgpu finds (a discrete GPU before an integrated one, lavapipe where
    /// there is no other), with `limits`.
    pub fn new(limits: GpuLimits) -> Result<Self, GpuError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle());
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            ..Default::default()
        }))
        .map_err(|e| GpuError::NoAdapter(e.to_string()))?;
        Self::from_adapter(&adapter, limits)
    }

    /// A device on `adapter`.
    pub fn from_adapter(adapter: &wgpu::Adapter, limits: GpuLimits) -> Result<Self, GpuError> {
        let required_limits = match limits {
            GpuLimits::WebGpuDefault => wgpu::Limits::default(),
            GpuLimits::Adapter => adapter.limits(),
        };
        // Blending into f32 targets (WebGL2's EXT_float_blend) where the adapter has it: the
        // quad path then sums in full precision.
        let required_features = adapter.features() & wgpu::Features::FLOAT32_BLENDABLE;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("gsnav"),
            required_features,
            required_limits: required_limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device(e.to_string()))?;
        Ok(Self { device, queue, adapter_info: adapter.get_info(), limits: required_limits })
    }

    /// A context on a device someone else made (egui's, a viewer's), with that device's limits.
    #[must_use]
    pub fn from_device(device: wgpu::Device, queue: wgpu::Queue) -> Self {
        let limits = device.limits();
        let adapter_info = device.adapter_info();
        Self { device, queue, adapter_info, limits }
    }

    /// The adapter in a few words ("llvmpipe (LLVM 15.0.6, 256 bits) on Vulkan").
    #[must_use]
    pub fn describe(&self) -> String {
        format!("{} on {:?}", self.adapter_info.name, self.adapter_info.backend)
    }

    /// The largest storage binding this device allows, in bytes.
    #[must_use]
    pub fn max_binding_bytes(&self) -> u64 {
        self.limits.max_storage_buffer_binding_size.min(self.limits.max_buffer_size)
    }

    /// Fails with [`GpuError::TooLarge`] when `bytes` do not fit one binding.
    pub(crate) fn check_binding(&self, what: &'static str, bytes: u64) -> Result<(), GpuError> {
        let limit = self.max_binding_bytes();
        if bytes > limit { Err(GpuError::TooLarge { what, needed_bytes: bytes, limit_bytes: limit }) } else { Ok(()) }
    }

    /// Runs `f`, then turns any validation or out-of-memory error it caused into a
    /// [`GpuError`] (wgpu reports them asynchronously otherwise, by panicking).
    pub(crate) fn checked<T>(&self, f: impl FnOnce() -> T) -> Result<T, GpuError> {
        let scope_oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let scope_val = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let out = f();
        let val = pollster::block_on(scope_val.pop());
        let oom = pollster::block_on(scope_oom.pop());
        if let Some(e) = val.or(oom) {
            return Err(GpuError::Validation(e.to_string()));
        }
        Ok(out)
    }
}
