//! The wgpu backend (feature `gpu`): the CPU renderer's outputs (colour, opacity, accumulated
//! and expected depth) for the same Gaussians, cameras and options, on a GPU or on Mesa's
//! lavapipe.
//!
//! - [`GpuContext`]: an adapter and device, with WebGPU's default limits or the adapter's.
//! - [`GpuGaussians`]: the splats on the device, updated in place as a map grows.
//! - [`ComputeRenderer`]: the tile-based compute rasteriser (projection, a stable radix sort
//!   by depth, binning, a stable sort by tile, per-tile compositing), within WebGPU's default
//!   limits and with no read-back inside a frame.
//! - [`QuadRenderer`]: the path for where compute is unavailable (WebGL2): depth-sorted
//!   instanced quads with fixed-function blending.
//! - `SplatPainter` and `SplatPaintCallback` (feature `egui`): an egui paint callback that
//!   draws straight from the compute rasteriser's buffers, with no read-back.

mod compute;
mod context;
#[cfg(feature = "egui")]
mod egui;
mod frame;
mod quads;
mod readback;
mod upload;

/// The wgpu this backend is built on (for callers that share its device or types).
pub use wgpu;

pub use compute::ComputeRenderer;
pub use context::{GpuContext, GpuLimits};
#[cfg(feature = "egui")]
pub use egui::{SplatPaintCallback, SplatPainter};
pub use quads::{QuadRenderer, QuadScene};
pub use upload::{GpuGaussians, UploadStats};

/// What went wrong on the GPU path.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no GPU adapter (install mesa-vulkan-drivers for lavapipe): {0}")]
    NoAdapter(String),
    #[error("the GPU device could not be created: {0}")]
    Device(String),
    #[error("{what} needs {needed_bytes} bytes in one buffer; this device allows {limit_bytes} (max_storage_buffer_binding_size)")]
    TooLarge { what: &'static str, needed_bytes: u64, limit_bytes: u64 },
    #[error("the GPU reported an error: {0}")]
    Validation(String),
    #[error("reading the GPU's results back failed: {0}")]
    Readback(String),
    #[error(transparent)]
    Render(#[from] crate::raster::RenderError),
    #[error("the GPU renderer does not support {0}")]
    Unsupported(&'static str),
}
