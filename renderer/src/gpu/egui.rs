//! Drawing splats inside an egui UI straight from the GPU (feature `egui`): the compute
//! rasteriser renders into its buffers in the paint callback's `prepare`, and `paint` draws
//! them into egui's own render pass. Nothing is read back to the host.
//!
//! Install a [`SplatPainter`] once into the renderer's callback resources
//! (`render_state.renderer.write().callback_resources.insert(painter)`), keep its Gaussians
//! up to date with [`SplatPainter::gaussians_mut`], and each frame add
//! `egui_wgpu::Callback::new_paint_callback(rect, SplatPaintCallback { .. })` for a camera whose
//! intrinsics have the rect's size in physical pixels. One splat view per frame.

use super::compute::ComputeRenderer;
use super::upload::GpuGaussians;
use super::{GpuContext, GpuError};
use crate::camera::{Camera, PinholeCamera};
use crate::raster::RenderOptions;

#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
struct BlitUniform {
    width: u32,
    height: u32,
    srgb_target: u32,
    pad: u32,
}

/// The GPU state the paint callbacks share: the device, the compute rasteriser, the
/// Gaussians on the device and the pipeline that draws the result into egui's pass.
pub struct SplatPainter {
    ctx: GpuContext,
    renderer: ComputeRenderer,
    gaussians: Option<GpuGaussians>,
    pipeline: wgpu::RenderPipeline,
    uniform: wgpu::Buffer,
    srgb_target: bool,
    bind: Option<wgpu::BindGroup>,
    /// The last frame's error, if any (a callback cannot return one).
    pub last_error: Option<String>,
}

impl std::fmt::Debug for SplatPainter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SplatPainter")
            .field("gaussians", &self.gaussians.as_ref().map(GpuGaussians::len))
            .field("last_error", &self.last_error)
            .finish_non_exhaustive()
    }
}

impl SplatPainter {
    /// A painter on egui's device, drawing into targets of `target_format`.
    pub fn new(device: &wgpu::Device, queue: &wgpu::Queue, target_format: wgpu::TextureFormat) -> Result<Self, GpuError> {
        let ctx = GpuContext::from_device(device.clone(), queue.clone());
        let renderer = ComputeRenderer::new(&ctx)?;
        let pipeline = ctx.checked(|| {
            let module = ctx.device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("gsnav blit"),
                source: wgpu::ShaderSource::Wgsl(include_str!("shaders/blit.wgsl").into()),
            });
            ctx.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("gsnav blit"),
                layout: None,
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs"),
                    compilation_options: wgpu::PipelineCompilationOptions::default(),
                    buffers: &[],
                },
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: None,
                multisample: wgpu::MultisampleState::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some("fs"),
                    compilation_options: wgpu::PipelineCompilationOptions::default(),
                    targets: &[Some(wgpu::ColorTargetState { format: target_format, blend: None, write_mask: wgpu::ColorWrites::ALL })],
                }),
                multiview_mask: None,
                cache: None,
            })
        })?;
        let uniform = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("gsnav blit"),
            size: std::mem::size_of::<BlitUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Ok(Self { ctx, renderer, gaussians: None, pipeline, uniform, srgb_target: target_format.is_srgb(), bind: None, last_error: None })
    }

    /// The device this painter draws with (to upload Gaussians on).
    #[must_use]
    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// Replaces the Gaussians drawn.
    pub fn set_gaussians(&mut self, gaussians: GpuGaussians) {
        self.gaussians = Some(gaussians);
    }

    /// Reserves tile-intersection buffers for frames with up to `intersections` (frames that
    /// need more than the buffers hold lose splats until they grow, the frame after next).
    pub fn reserve(&mut self, intersections: u32) {
        self.renderer.reserve(intersections);
    }

    /// The compute rasteriser (its capacity and what frames needed).
    #[must_use]
    pub fn renderer(&self) -> &ComputeRenderer {
        &self.renderer
    }

    /// The Gaussians drawn, with the device, for in-place updates ([`GpuGaussians::update`]).
    pub fn gaussians_mut(&mut self) -> (&GpuContext, Option<&mut GpuGaussians>) {
        (&self.ctx, self.gaussians.as_mut())
    }

    fn prepare_frame(&mut self, camera: &PinholeCamera, opts: &RenderOptions) -> Result<Vec<wgpu::CommandBuffer>, GpuError> {
        let Some(g) = &self.gaussians else { return Ok(Vec::new()) };
        let cmd = self.renderer.encode_commands(&self.ctx, g, &Camera::Pinhole(*camera), opts)?;
        let k = &camera.intrinsics;
        let u = BlitUniform { width: k.width, height: k.height, srgb_target: u32::from(self.srgb_target), pad: 0 };
        self.ctx.queue.write_buffer(&self.uniform, 0, bytemuck::bytes_of(&u));
        let colour = self.renderer.colour_buffer().ok_or_else(|| GpuError::Readback("no output buffer".into()))?;
        self.bind = Some(self.ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("gsnav blit"),
            layout: &self.pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: self.uniform.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: colour.as_entire_binding() },
            ],
        }));
        Ok(vec![cmd])
    }
}

/// One frame's splat view: the camera (its intrinsics of the callback rect's size in physical
/// pixels) and the render options.
#[derive(Clone, Copy, Debug)]
pub struct SplatPaintCallback {
    pub camera: PinholeCamera,
    pub opts: RenderOptions,
}

impl egui_wgpu::CallbackTrait for SplatPaintCallback {
    fn prepare(
        &self,
        _device: &wgpu::Device,
        _queue: &wgpu::Queue,
        _screen: &egui_wgpu::ScreenDescriptor,
        _encoder: &mut wgpu::CommandEncoder,
        resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        let Some(painter) = resources.get_mut::<SplatPainter>() else { return Vec::new() };
        match painter.prepare_frame(&self.camera, &self.opts) {
            Ok(cmds) => {
                painter.last_error = None;
                cmds
            }
            Err(e) => {
                painter.last_error = Some(e.to_string());
                painter.bind = None;
                Vec::new()
            }
        }
    }

    fn paint(&self, _info: epaint::PaintCallbackInfo, pass: &mut wgpu::RenderPass<'static>, resources: &egui_wgpu::CallbackResources) {
        let Some(painter) = resources.get::<SplatPainter>() else { return };
        let Some(bind) = &painter.bind else { return };
        pass.set_pipeline(&painter.pipeline);
        pass.set_bind_group(0, bind, &[]);
        pass.draw(0..3, 0..1);
    }
}
