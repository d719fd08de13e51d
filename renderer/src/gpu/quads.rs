//! The path for devices without compute shaders (WebGL2): each splat an instanced quad over
//! its pixel footprint, depth-sorted on the host, composited back to front by fixed-function
//! "over" blending into float targets (colour with opacity; accumulated depth): f32 where the
//! device can blend them (`FLOAT32_BLENDABLE`, WebGL2's EXT_float_blend), else half floats.
//! There is no transmittance stop, and half floats round the sums at every blend, so it is
//! close to the compute path, not equal (tests: at least 30 dB against the CPU).

use super::compute::views_of;
use super::frame::FrameUniform;
use super::readback::{read_buffers, staging};
use super::{GpuContext, GpuError};
use crate::camera::Camera;
use crate::gaussians::GaussianSet;
use crate::raster::View;
use crate::raster::{RenderOptions, RenderOutput, RenderStats, prepare_one, splat_colour};
use nalgebra::Vector3;
use rayon::prelude::*;
use wgpu::util::DeviceExt as _;

const UNIFORM_SLOT: u64 = 256;

/// Gaussians as the quad path keeps them: the prepared geometry in a float texture, and what
/// the host needs per frame (means for the depth order, SH for view-dependent colour).
#[derive(Debug)]
pub struct QuadScene {
    data: wgpu::Texture,
    means: Vec<[f32; 3]>,
    valid: Vec<bool>,
    sh: Vec<[f32; 3]>,
    sh_degree: u32,
    coeffs: usize,
    smooth_cutoff: bool,
}

/// Texels per row of the data textures (WebGL2 guarantees 2048).
fn texture_width(ctx: &GpuContext) -> u32 {
    ctx.limits.max_texture_dimension_2d.min(4096)
}

fn float_texture(ctx: &GpuContext, label: &str, texels: &[[f32; 4]]) -> Result<wgpu::Texture, GpuError> {
    let width = texture_width(ctx);
    let rows = (texels.len() as u32).div_ceil(width).max(1);
    if rows > ctx.limits.max_texture_dimension_2d {
        return Err(GpuError::TooLarge {
            what: "the quad path's splat texture",
            needed_bytes: texels.len() as u64 * 16,
            limit_bytes: u64::from(width) * u64::from(ctx.limits.max_texture_dimension_2d) * 16,
        });
    }
    let mut padded = texels.to_vec();
    padded.resize((width * rows) as usize, [0.0; 4]);
    ctx.checked(|| {
        ctx.device.create_texture_with_data(
            &ctx.queue,
            &wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d { width, height: rows, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::Rgba32Float,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            },
            wgpu::util::TextureDataOrder::LayerMajor,
            bytemuck::cast_slice(&padded),
        )
    })
}

impl QuadScene {
    pub fn upload(ctx: &GpuContext, g: &GaussianSet, opts: &RenderOptions) -> Result<Self, GpuError> {
        g.validate_layout().map_err(crate::raster::RenderError::from)?;
        let prepared: Vec<_> = (0..g.len()).into_par_iter().map(|i| prepare_one(g, i, opts)).collect();
        let mut texels = Vec::with_capacity(3 * g.len());
        let mut valid = Vec::with_capacity(g.len());
        for (p, m) in prepared.iter().zip(&g.means) {
            let ok = p.radius_m >= 0.0;
            valid.push(ok);
            let c = p.cov3d;
            if ok {
                texels.extend([[m[0], m[1], m[2], p.opacity], [c[0], c[1], c[2], c[3]], [c[4], c[5], p.radius_m, p.extent_sigma]]);
            } else {
                texels.extend([[0.0; 4], [0.0; 4], [0.0, 0.0, -1.0, 0.0]]);
            }
        }
        let data = float_texture(ctx, "gsnav quad splats", &texels)?;
        let sh = g.sh.iter().map(|c| c.map(|v| if v.is_finite() { v } else { 0.0 })).collect();
        Ok(Self { data, means: g.means.clone(), valid, sh, sh_degree: g.sh_degree, coeffs: g.coeffs_per_splat(), smooth_cutoff: opts.smooth_cutoff })
    }

    /// Every splat's colour as `camera` sees it (the CPU projection's rule).
    fn colours(&self, camera: &Camera, opts: &RenderOptions) -> Vec<[f32; 4]> {
        let (pos, fwd, ortho) = match camera {
            Camera::Pinhole(c) => (c.world_from_camera.translation.vector, c.world_from_camera.rotation * Vector3::z(), false),
            Camera::Panorama(p) => (p.world_from_rig.translation.vector, p.world_from_rig.rotation * Vector3::z(), false),
            Camera::Orthographic(o) => (o.world_from_camera.translation.vector, o.world_from_camera.rotation * Vector3::z(), true),
        };
        let degree = opts.max_sh_degree.map_or(self.sh_degree, |d| d.min(self.sh_degree));
        (0..self.means.len())
            .into_par_iter()
            .map(|i| {
                let c = splat_colour(&self.sh[i * self.coeffs..(i + 1) * self.coeffs], degree, self.means[i], &pos, &fwd, ortho, opts);
                [c[0], c[1], c[2], 0.0]
            })
            .collect()
    }

    /// Back-to-front order of the splats that can show in `view`: by camera depth of the
    /// mean, ties by index, reversed (the compute path's front-to-back order, reversed).
    fn back_to_front(&self, view: &View, opts: &RenderOptions) -> Vec<u32> {
        let (world_from_camera, band) = match view {
            View::Pinhole(c) => (c.world_from_camera, (opts.near_m, opts.far_m)),
            View::Orthographic(o) => (o.world_from_camera, o.depth_band_m),
        };
        let camera_from_world = world_from_camera.inverse();
        let mut keyed: Vec<(u32, u32)> = (0..self.means.len())
            .into_par_iter()
            .filter(|&i| self.valid[i])
            .filter_map(|i| {
                let z = (camera_from_world * nalgebra::Point3::from(self.means[i])).z;
                (z >= band.0 && z <= band.1).then_some((z.to_bits(), i as u32))
            })
            .collect();
        keyed.par_sort_unstable();
        keyed.into_iter().rev().map(|(_, i)| i).collect()
    }
}

/// The instanced-quad renderer.
pub struct QuadRenderer {
    pipeline: wgpu::RenderPipeline,
    format: wgpu::TextureFormat,
}

impl std::fmt::Debug for QuadRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QuadRenderer").finish_non_exhaustive()
    }
}

impl QuadRenderer {
    /// Blending into f32 targets where the device can, else half floats.
    pub fn new(ctx: &GpuContext) -> Result<Self, GpuError> {
        Self::with_precision(ctx, ctx.device.features().contains(wgpu::Features::FLOAT32_BLENDABLE))
    }

    /// Half-float targets whatever the device can (WebGL2 without EXT_float_blend).
    pub fn half_precision(ctx: &GpuContext) -> Result<Self, GpuError> {
        Self::with_precision(ctx, false)
    }

    fn with_precision(ctx: &GpuContext, full: bool) -> Result<Self, GpuError> {
        let over =
            wgpu::BlendComponent { src_factor: wgpu::BlendFactor::One, dst_factor: wgpu::BlendFactor::OneMinusSrcAlpha, operation: wgpu::BlendOperation::Add };
        let format = if full { wgpu::TextureFormat::Rgba32Float } else { wgpu::TextureFormat::Rgba16Float };
        let target = Some(wgpu::ColorTargetState { format, blend: Some(wgpu::BlendState { color: over, alpha: over }), write_mask: wgpu::ColorWrites::ALL });
        let pipeline = ctx.checked(|| {
            let module = ctx.device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("gsnav quads"),
                source: wgpu::ShaderSource::Wgsl(
                    concat!(include_str!("shaders/frame.wgsl"), include_str!("shaders/splat.wgsl"), include_str!("shaders/quads.wgsl")).into(),
                ),
            });
            ctx.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("gsnav quads"),
                layout: None,
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs"),
                    compilation_options: wgpu::PipelineCompilationOptions::default(),
                    buffers: &[Some(wgpu::VertexBufferLayout {
                        array_stride: 4,
                        step_mode: wgpu::VertexStepMode::Instance,
                        attributes: &wgpu::vertex_attr_array![0 => Uint32],
                    })],
                },
                primitive: wgpu::PrimitiveState { topology: wgpu::PrimitiveTopology::TriangleStrip, ..wgpu::PrimitiveState::default() },
                depth_stencil: None,
                multisample: wgpu::MultisampleState::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some("fs"),
                    compilation_options: wgpu::PipelineCompilationOptions::default(),
                    targets: &[target.clone(), target],
                }),
                multiview_mask: None,
                cache: None,
            })
        })?;
        Ok(Self { pipeline, format })
    }

    /// Whether the targets are f32 (else half floats).
    #[must_use]
    pub fn full_precision(&self) -> bool {
        self.format == wgpu::TextureFormat::Rgba32Float
    }

    /// Renders `scene` through `camera` and reads the outputs back (colour, opacity,
    /// accumulated and expected depth).
    pub fn render(&self, ctx: &GpuContext, scene: &QuadScene, camera: &Camera, opts: &RenderOptions) -> Result<RenderOutput, GpuError> {
        opts.validate()?;
        if opts.dominant_id || opts.semantic || opts.keep_backward_state {
            return Err(GpuError::Unsupported("dominant ids, labels or backward state (use the CPU renderer)"));
        }
        if opts.smooth_cutoff != scene.smooth_cutoff {
            return Err(
                crate::raster::RenderError::Option { name: "smooth_cutoff", why: "differs from the options the Gaussians were uploaded with".into() }.into()
            );
        }
        let (views, width, height) = views_of(camera)?;
        let colours = float_texture(ctx, "gsnav quad colours", &scene.colours(camera, opts))?;
        let orders: Vec<Vec<u32>> = views.iter().map(|v| scene.back_to_front(v, opts)).collect();
        let mut indices: Vec<u32> = orders.iter().flatten().copied().collect();
        if indices.is_empty() {
            indices.push(0);
        }
        let (vw, _) = views.first().map_or((0, 0), View::size);
        let frames: Vec<u8> = views
            .iter()
            .enumerate()
            .flat_map(|(k, v)| {
                let f = FrameUniform::new(v, opts, scene.means.len() as u32, scene.sh_degree, scene.coeffs as u32, k as u32 * vw, width);
                let mut slot = bytemuck::bytes_of(&f).to_vec();
                slot.resize(UNIFORM_SLOT as usize, 0);
                slot
            })
            .collect();
        let texel = if self.full_precision() { 16 } else { 8 };
        let row_bytes = (width * texel).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let read_colour = staging(ctx, "quad colour", u64::from(row_bytes) * u64::from(height));
        let read_depth = staging(ctx, "quad depth", u64::from(row_bytes) * u64::from(height));
        ctx.checked(|| {
            let target = |label| {
                ctx.device.create_texture(&wgpu::TextureDescriptor {
                    label: Some(label),
                    size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format: self.format,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
                    view_formats: &[],
                })
            };
            let (colour_t, depth_t) = (target("quad colour"), target("quad depth"));
            let frame_buf = ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("quad frames"),
                contents: &frames,
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let instances = ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("quad order"),
                contents: bytemuck::cast_slice(&indices),
                usage: wgpu::BufferUsages::VERTEX,
            });
            let data_view = scene.data.create_view(&wgpu::TextureViewDescriptor::default());
            let colour_view = colours.create_view(&wgpu::TextureViewDescriptor::default());
            let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("gsnav quads") });
            {
                let views_t = [colour_t.create_view(&wgpu::TextureViewDescriptor::default()), depth_t.create_view(&wgpu::TextureViewDescriptor::default())];
                let attachment = |v| {
                    Some(wgpu::RenderPassColorAttachment {
                        view: v,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT), store: wgpu::StoreOp::Store },
                    })
                };
                let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("gsnav quads"),
                    color_attachments: &[attachment(&views_t[0]), attachment(&views_t[1])],
                    ..wgpu::RenderPassDescriptor::default()
                });
                pass.set_pipeline(&self.pipeline);
                let mut first = 0u32;
                for (k, (view, order)) in views.iter().zip(&orders).enumerate() {
                    let (w, h) = view.size();
                    let bind = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                        label: None,
                        layout: &self.pipeline.get_bind_group_layout(0),
                        entries: &[
                            wgpu::BindGroupEntry {
                                binding: 0,
                                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                                    buffer: &frame_buf,
                                    offset: k as u64 * UNIFORM_SLOT,
                                    size: wgpu::BufferSize::new(std::mem::size_of::<FrameUniform>() as u64),
                                }),
                            },
                            wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&data_view) },
                            wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::TextureView(&colour_view) },
                        ],
                    });
                    let x = k as u32 * vw;
                    pass.set_viewport(x as f32, 0.0, w as f32, h as f32, 0.0, 1.0);
                    pass.set_scissor_rect(x, 0, w, h);
                    pass.set_bind_group(0, &bind, &[]);
                    pass.set_vertex_buffer(0, instances.slice(..));
                    let count = order.len() as u32;
                    if count > 0 {
                        pass.draw(0..4, first..first + count);
                    }
                    first += count;
                }
            }
            for (t, b) in [(&colour_t, &read_colour), (&depth_t, &read_depth)] {
                enc.copy_texture_to_buffer(
                    t.as_image_copy(),
                    wgpu::TexelCopyBufferInfo {
                        buffer: b,
                        layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(row_bytes), rows_per_image: Some(height) },
                    },
                    wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
                );
            }
            ctx.queue.submit([enc.finish()]);
        })?;
        let bytes = read_buffers(ctx, &[&read_colour, &read_depth])?;
        let mut out = RenderOutput::empty(width, height, opts);
        let bg = opts.background;
        for y in 0..height as usize {
            for x in 0..width as usize {
                let at = y * row_bytes as usize + x * texel as usize;
                let texel4 = |b: &[u8]| {
                    if texel == 16 { std::array::from_fn(|k| f32::from_le_bytes([b[4 * k], b[4 * k + 1], b[4 * k + 2], b[4 * k + 3]])) } else { half4(b) }
                };
                let c: [f32; 4] = texel4(&bytes[0][at..at + texel as usize]);
                let d: [f32; 4] = texel4(&bytes[1][at..at + texel as usize]);
                let p = y * width as usize + x;
                let alpha = c[3];
                out.colour[p] = [c[0] + (1.0 - alpha) * bg[0], c[1] + (1.0 - alpha) * bg[1], c[2] + (1.0 - alpha) * bg[2]];
                out.opacity[p] = alpha;
                out.depth_acc[p] = d[0];
                out.depth_expected[p] = if alpha > 0.0 { d[0] / alpha } else { 0.0 };
            }
        }
        out.stats = RenderStats { splats_total: scene.means.len(), splats_visible: orders.last().map_or(0, Vec::len), intersections: 0, contributions: 0 };
        Ok(out)
    }
}

/// Four little-endian half floats.
fn half4(b: &[u8]) -> [f32; 4] {
    std::array::from_fn(|k| half_to_f32(u16::from_le_bytes([b[2 * k], b[2 * k + 1]])))
}

/// IEEE binary16 to binary32.
fn half_to_f32(h: u16) -> f32 {
    let sign = u32::from(h >> 15) << 31;
    let exp = u32::from((h >> 10) & 0x1f);
    let man = u32::from(h & 0x3ff);
    let bits = match (exp, man) {
        (0, 0) => sign,
        (0, _) => {
            // Subnormal: normalise.
            let shift = man.leading_zeros() - 21;
            sign | ((113 - shift) << 23) | (((man << shift) & 0x3ff) << 13)
        }
        (31, _) => sign | 0x7f80_0000 | (man << 13),
        _ => sign | ((exp + 112) << 23) | (man << 13),
    };
    f32::from_bits(bits)
}

#[cfg(test)]
mod tests {
    use super::half_to_f32;

    #[test]
    fn half_floats_convert_exactly() {
        assert_eq!(half_to_f32(0x3c00), 1.0);
        assert_eq!(half_to_f32(0xc000), -2.0);
        assert_eq!(half_to_f32(0x7bff), 65504.0);
        assert_eq!(half_to_f32(0x0001), 2f32.powi(-24));
        assert_eq!(half_to_f32(0x03ff), 1023.0 * 2f32.powi(-24));
        assert_eq!(half_to_f32(0x3555), 0.333_251_95);
        assert!(half_to_f32(0x7c00).is_infinite());
    }
}
