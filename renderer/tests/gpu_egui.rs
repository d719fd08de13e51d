//! The egui paint callback: splats drawn inside egui's own render pass from the compute
//! rasteriser's buffers (no read-back until the test reads the window), against the CPU
//! renderer, into a plain and an sRGB target, as egui_wgpu's renderer paints a frame.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_renderer::camera::frame_all;
use gsnav_renderer::gpu::{GpuContext, GpuGaussians, GpuLimits, SplatPaintCallback, SplatPainter, wgpu};
use gsnav_renderer::image::colour_to_rgb8;
use gsnav_renderer::{Camera, RenderOptions, ply, render};
use nalgebra::Vector3;

const SCREEN: [u32; 2] = [400, 300];
/// The callback's rect in points (= pixels here): its corner and size.
const AT: [u32; 2] = [50, 40];
const SIZE: [u32; 2] = [256, 192];

/// One egui frame with the splat callback and a grey clear colour, read back as RGBA8.
fn paint_frame(ctx: &GpuContext, format: wgpu::TextureFormat, callback: SplatPaintCallback, painter: SplatPainter) -> (Vec<u8>, Option<String>) {
    let mut renderer = egui_wgpu::Renderer::new(&ctx.device, format, egui_wgpu::RendererOptions::default());
    renderer.callback_resources.insert(painter);
    let rect = epaint::emath::Rect::from_min_size(epaint::emath::pos2(AT[0] as f32, AT[1] as f32), epaint::emath::vec2(SIZE[0] as f32, SIZE[1] as f32));
    let screen_rect = epaint::emath::Rect::from_min_size(epaint::emath::Pos2::ZERO, epaint::emath::vec2(SCREEN[0] as f32, SCREEN[1] as f32));
    let jobs =
        [epaint::ClippedPrimitive { clip_rect: screen_rect, primitive: epaint::Primitive::Callback(egui_wgpu::Callback::new_paint_callback(rect, callback)) }];
    let screen = egui_wgpu::ScreenDescriptor { size_in_pixels: SCREEN, pixels_per_point: 1.0 };
    let target = ctx.device.create_texture(&wgpu::TextureDescriptor {
        label: Some("window"),
        size: wgpu::Extent3d { width: SCREEN[0], height: SCREEN[1], depth_or_array_layers: 1 },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let view = target.create_view(&wgpu::TextureViewDescriptor::default());
    let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor::default());
    let cmds = renderer.update_buffers(&ctx.device, &ctx.queue, &mut enc, &jobs, &screen);
    {
        let pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("egui"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color { r: 0.5, g: 0.5, b: 0.5, a: 1.0 }), store: wgpu::StoreOp::Store },
            })],
            ..wgpu::RenderPassDescriptor::default()
        });
        renderer.render(&mut pass.forget_lifetime(), &jobs, &screen);
    }
    let row = (SCREEN[0] * 4).next_multiple_of(256);
    let read = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: u64::from(row * SCREEN[1]),
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    enc.copy_texture_to_buffer(
        target.as_image_copy(),
        wgpu::TexelCopyBufferInfo { buffer: &read, layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(row), rows_per_image: None } },
        wgpu::Extent3d { width: SCREEN[0], height: SCREEN[1], depth_or_array_layers: 1 },
    );
    ctx.queue.submit(cmds.into_iter().chain([enc.finish()]));
    read.slice(..).map_async(wgpu::MapMode::Read, |r| r.unwrap());
    ctx.device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    let bytes = read.slice(..).get_mapped_range().unwrap();
    let mut out = Vec::with_capacity((SCREEN[0] * SCREEN[1] * 4) as usize);
    for y in 0..SCREEN[1] as usize {
        out.extend_from_slice(&bytes[y * row as usize..y * row as usize + SCREEN[0] as usize * 4]);
    }
    let error = renderer.callback_resources.get::<SplatPainter>().and_then(|p| p.last_error.clone());
    (out, error)
}

#[test]
fn the_paint_callback_draws_the_cpu_image_inside_egui() {
    let ctx = match GpuContext::new(GpuLimits::Adapter) {
        Ok(c) => c,
        Err(e) => {
            assert!(std::env::var_os("CI").is_none(), "no GPU adapter in CI: {e}");
            eprintln!("SKIPPED: {e}");
            return;
        }
    };
    let Some(dir) = gsnav_renderer::data::data_dir_or_skip("the egui paint callback") else { return };
    let g = ply::read_ply(dir.join("splats/playbot_lod5.ply")).unwrap();
    let opts = RenderOptions { background: [0.1, 0.2, 0.3], ..RenderOptions::default() };
    let camera = frame_all(&g, &-Vector3::y(), 60f32.to_radians(), SIZE[0], SIZE[1]).unwrap();
    let cpu: Vec<[u8; 3]> = render(&g, &Camera::Pinhole(camera), &opts).unwrap().colour.iter().map(|c| colour_to_rgb8(*c)).collect();
    for format in [wgpu::TextureFormat::Rgba8Unorm, wgpu::TextureFormat::Rgba8UnormSrgb] {
        let mut painter = SplatPainter::new(&ctx.device, &ctx.queue, format).unwrap();
        let gaussians = GpuGaussians::upload(painter.context(), &g, &opts).unwrap();
        painter.set_gaussians(gaussians);
        let (window, error) = paint_frame(&ctx, format, SplatPaintCallback { camera, opts }, painter);
        assert_eq!(error, None);
        let mut sq = 0.0f64;
        let mut splat_pixels = 0;
        for y in 0..SCREEN[1] {
            for x in 0..SCREEN[0] {
                let p = &window[((y * SCREEN[0] + x) * 4) as usize..][..3];
                let inside = (AT[0]..AT[0] + SIZE[0]).contains(&x) && (AT[1]..AT[1] + SIZE[1]).contains(&y);
                if inside {
                    let c = cpu[((y - AT[1]) * SIZE[0] + (x - AT[0])) as usize];
                    sq += (0..3).map(|k| (f64::from(p[k]) - f64::from(c[k])).powi(2)).sum::<f64>();
                    splat_pixels += usize::from(c != colour_to_rgb8(opts.background));
                } else {
                    // egui's clear colour stays around the callback's rect.
                    let grey = if format.is_srgb() { 188 } else { 128 };
                    assert!(p.iter().all(|&v| v.abs_diff(grey) <= 1), "{format:?} at {x},{y}: {p:?}");
                }
            }
        }
        let mse = sq / f64::from(SIZE[0] * SIZE[1] * 3);
        let psnr = 10.0 * (255.0f64 * 255.0 / mse.max(1e-12)).log10();
        eprintln!("{format:?}: PSNR {psnr:.1} dB against the CPU render, {splat_pixels} pixels show splats");
        assert!(psnr >= 40.0, "{format:?}: {psnr} dB");
        assert!(splat_pixels > 5000, "{splat_pixels}");
    }
}
