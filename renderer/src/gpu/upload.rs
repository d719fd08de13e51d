//! The splats on the device: per splat the camera-independent part of rendering (the CPU
//! rasteriser's [`crate::raster::PreparedSplat`]: mean, activated opacity, 3D covariance,
//! bounding radius, extent) in 48 bytes, and its SH coefficients. Invalid splats (NaN, zero
//! quaternions, infinite scales, opacity below 1/255) go up with a negative radius, so no NaN
//! or infinity ever reaches a shader. A growing map is updated in place from its deltas:
//! appended, changed and renumbered (after pruning) splats are written, the rest stays.

use super::{GpuContext, GpuError};
use crate::gaussians::GaussianSet;
use crate::raster::{PreparedSplat, RenderOptions, prepare_one};
use rayon::prelude::*;

/// Floats per splat in the geometry buffer.
const GEOMETRY_FLOATS: usize = 12;

/// Bytes written to the device, for checking that updates stay incremental.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct UploadStats {
    pub bytes_written: u64,
    /// Times the buffers were (re)created and filled whole from the host.
    pub full_uploads: u32,
    /// Times the buffers grew, keeping their contents (copied on the device).
    pub regrowths: u32,
}

/// Gaussians resident on a device.
#[derive(Debug)]
pub struct GpuGaussians {
    pub(crate) geometry: wgpu::Buffer,
    pub(crate) sh: wgpu::Buffer,
    pub(crate) len: u32,
    capacity: u32,
    pub(crate) sh_degree: u32,
    pub(crate) coeffs: u32,
    pub(crate) smooth_cutoff: bool,
    pub stats: UploadStats,
}

fn geometry_of(p: &PreparedSplat, mean: [f32; 3]) -> [f32; GEOMETRY_FLOATS] {
    if !(p.radius_m >= 0.0) {
        return [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0];
    }
    let c = p.cov3d;
    [mean[0], mean[1], mean[2], p.opacity, c[0], c[1], c[2], c[3], c[4], c[5], p.radius_m, p.extent_sigma]
}

fn finite_or_zero(v: f32) -> f32 {
    if v.is_finite() { v } else { 0.0 }
}

impl GpuGaussians {
    /// Uploads `g` whole (the cutoff mode of `opts` is baked into the preparation).
    pub fn upload(ctx: &GpuContext, g: &GaussianSet, opts: &RenderOptions) -> Result<Self, GpuError> {
        g.validate_layout().map_err(crate::raster::RenderError::from)?;
        let coeffs = g.coeffs_per_splat() as u32;
        let capacity = (g.len() as u32).max(1);
        let (geometry, sh) = Self::buffers(ctx, capacity, coeffs)?;
        let mut out = Self { geometry, sh, len: 0, capacity, sh_degree: g.sh_degree, coeffs, smooth_cutoff: opts.smooth_cutoff, stats: UploadStats::default() };
        out.write_range(ctx, g, 0, g.len(), opts);
        out.len = g.len() as u32;
        out.stats.full_uploads = 1;
        Ok(out)
    }

    fn buffers(ctx: &GpuContext, capacity: u32, coeffs: u32) -> Result<(wgpu::Buffer, wgpu::Buffer), GpuError> {
        let geometry_bytes = u64::from(capacity) * (GEOMETRY_FLOATS * 4) as u64;
        let sh_bytes = u64::from(capacity) * u64::from(coeffs) * 12;
        ctx.check_binding("the splats' geometry", geometry_bytes)?;
        ctx.check_binding("the splats' SH coefficients", sh_bytes)?;
        let make = |label, size: u64| {
            ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size.max(16),
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            })
        };
        ctx.checked(|| (make("gsnav splats", geometry_bytes), make("gsnav sh", sh_bytes)))
    }

    /// Writes splats `start..end` of `g`.
    fn write_range(&mut self, ctx: &GpuContext, g: &GaussianSet, start: usize, end: usize, opts: &RenderOptions) {
        if start >= end {
            return;
        }
        let mut geometry = vec![0.0f32; (end - start) * GEOMETRY_FLOATS];
        geometry.par_chunks_mut(GEOMETRY_FLOATS).enumerate().for_each(|(k, out)| {
            let i = start + k;
            out.copy_from_slice(&geometry_of(&prepare_one(g, i, opts), g.means[i]));
        });
        let k = self.coeffs as usize;
        let sh: Vec<f32> = g.sh[start * k..end * k].iter().flat_map(|c| c.map(finite_or_zero)).collect();
        ctx.queue.write_buffer(&self.geometry, (start * GEOMETRY_FLOATS * 4) as u64, bytemuck::cast_slice(&geometry));
        ctx.queue.write_buffer(&self.sh, (start * k * 12) as u64, bytemuck::cast_slice(&sh));
        self.stats.bytes_written += (geometry.len() * 4 + sh.len() * 4) as u64;
    }

    /// Brings the device copy up to `g` after a map update: the splats in `changed`
    /// (indices below the device's length) are rewritten, runs of neighbours in one write;
    /// every splat from `renumbered_from` on (pruning shifted them; the first pruned index of
    /// a map delta) and past the device's length is written. Growing past the buffers'
    /// capacity copies what is there on the device; only a change of SH degree or cutoff mode
    /// uploads everything again.
    pub fn update(&mut self, ctx: &GpuContext, g: &GaussianSet, changed: &[u32], renumbered_from: Option<usize>, opts: &RenderOptions) -> Result<(), GpuError> {
        g.validate_layout().map_err(crate::raster::RenderError::from)?;
        let n = g.len();
        if g.coeffs_per_splat() as u32 != self.coeffs || opts.smooth_cutoff != self.smooth_cutoff {
            let coeffs = g.coeffs_per_splat() as u32;
            let capacity = (n as u32).max(1);
            let (geometry, sh) = Self::buffers(ctx, capacity, coeffs)?;
            (self.geometry, self.sh, self.capacity, self.coeffs, self.sh_degree, self.smooth_cutoff) =
                (geometry, sh, capacity, coeffs, g.sh_degree, opts.smooth_cutoff);
            self.write_range(ctx, g, 0, n, opts);
            self.len = n as u32;
            self.stats.full_uploads += 1;
            return Ok(());
        }
        // Splats below this index are where they were on the device.
        let kept = (self.len as usize).min(renumbered_from.unwrap_or(usize::MAX)).min(n);
        if n > self.capacity as usize {
            // Grow by half again (a growing map reallocates rarely); the kept splats are
            // copied on the device, not sent again.
            let capacity = (n as u32).max(self.capacity + self.capacity / 2);
            let (geometry, sh) = Self::buffers(ctx, capacity, self.coeffs)?;
            let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("gsnav grow splats") });
            enc.copy_buffer_to_buffer(&self.geometry, 0, &geometry, 0, Some(kept as u64 * (GEOMETRY_FLOATS * 4) as u64));
            enc.copy_buffer_to_buffer(&self.sh, 0, &sh, 0, Some(kept as u64 * u64::from(self.coeffs) * 12));
            ctx.queue.submit([enc.finish()]);
            (self.geometry, self.sh, self.capacity) = (geometry, sh, capacity);
            self.stats.regrowths += 1;
        }
        let mut sorted: Vec<usize> = changed.iter().map(|&i| i as usize).filter(|&i| i < kept).collect();
        sorted.sort_unstable();
        sorted.dedup();
        let mut k = 0;
        while k < sorted.len() {
            let mut e = k + 1;
            while e < sorted.len() && sorted[e] == sorted[e - 1] + 1 {
                e += 1;
            }
            self.write_range(ctx, g, sorted[k], sorted[e - 1] + 1, opts);
            k = e;
        }
        self.write_range(ctx, g, kept, n, opts);
        self.len = n as u32;
        Ok(())
    }

    /// Splats on the device.
    #[must_use]
    pub fn len(&self) -> usize {
        self.len as usize
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}
