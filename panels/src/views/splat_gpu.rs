//! The 3D view drawn on the GPU (feature `gpu`): the renderer's compute rasteriser runs in an
//! egui-wgpu paint callback and draws straight into egui's render pass (`SplatPainter`,
//! docs/gpu.md). The map is uploaded when it changes; nothing is read back. The app installs
//! it when its window runs on wgpu; the CPU renderer stays the fallback.

use egui_wgpu::RenderState;
use gsnav_renderer::GaussianSet;
use gsnav_renderer::camera::PinholeCamera;
use gsnav_renderer::gpu::{GpuGaussians, SplatPaintCallback, SplatPainter, wgpu};
use gsnav_renderer::raster::RenderOptions;
use std::sync::Arc;

/// The GPU splat view's handle on the window's device.
pub struct GpuSplats {
    render_state: RenderState,
    /// The map on the device (its address and size when uploaded).
    uploaded: Option<(usize, usize)>,
    /// The adapter, as wgpu names it.
    pub adapter: String,
    /// A software adapter (lavapipe, llvmpipe, SwiftShader): slower than the CPU renderer.
    pub software: bool,
}

impl std::fmt::Debug for GpuSplats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuSplats").field("adapter", &self.adapter).field("uploaded", &self.uploaded).finish_non_exhaustive()
    }
}

impl GpuSplats {
    /// Installs the splat painter into the window's egui-wgpu renderer.
    pub fn install(render_state: &RenderState) -> Result<Self, String> {
        let painter = SplatPainter::new(&render_state.device, &render_state.queue, render_state.target_format).map_err(|e| e.to_string())?;
        render_state.renderer.write().callback_resources.insert(painter);
        let info = render_state.adapter.get_info();
        Ok(Self {
            render_state: render_state.clone(),
            uploaded: None,
            adapter: format!("{} ({:?})", info.name, info.backend),
            software: info.device_type == wgpu::DeviceType::Cpu,
        })
    }

    /// Uploads `map` when it is not the one on the device.
    fn ensure(&mut self, map: &Arc<GaussianSet>, opts: &RenderOptions) -> Result<(), String> {
        let key = (Arc::as_ptr(map) as usize, map.len());
        if self.uploaded == Some(key) {
            return Ok(());
        }
        let mut renderer = self.render_state.renderer.write();
        let painter = renderer.callback_resources.get_mut::<SplatPainter>().ok_or("the splat painter is not installed")?;
        let g = GpuGaussians::upload(painter.context(), map, opts).map_err(|e| e.to_string())?;
        painter.set_gaussians(g);
        self.uploaded = Some(key);
        Ok(())
    }

    /// Adds the paint callback that draws `map` from `camera` (intrinsics of `rect`'s size
    /// in physical pixels) into `rect`.
    pub fn paint(
        &mut self,
        painter: &egui::Painter,
        rect: egui::Rect,
        map: &Arc<GaussianSet>,
        camera: PinholeCamera,
        opts: RenderOptions,
    ) -> Result<(), String> {
        self.ensure(map, &opts)?;
        if let Some(e) = self.render_state.renderer.read().callback_resources.get::<SplatPainter>().and_then(|p| p.last_error.clone()) {
            return Err(format!("the GPU splat view: {e}"));
        }
        painter.add(egui_wgpu::Callback::new_paint_callback(rect, SplatPaintCallback { camera, opts }));
        Ok(())
    }
}
