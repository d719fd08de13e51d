//! `gsnav bench render --gpu`: frame time against splat count on the GPU (the compute
//! rasteriser with and without reading the image back, the instanced-quad path) and the CPU
//! renderer on the same scenes in the same run.

use crate::bench::median_ms;
use anyhow::Result;
use gsnav_renderer::camera::{Intrinsics, PinholeCamera};
use gsnav_renderer::gpu::{ComputeRenderer, GpuContext, GpuGaussians, GpuLimits, QuadRenderer, QuadScene};
use gsnav_renderer::raster::{RenderOptions, render, render_into};
use gsnav_renderer::{Camera, GaussianSet};
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::Isometry3;
use serde::Serialize;

#[derive(Debug, Serialize)]
struct Row {
    scene: &'static str,
    splats: usize,
    size: String,
    visible_splats: usize,
    intersections: usize,
    cpu_ms: f64,
    gpu_compute_ms: f64,
    gpu_compute_readback_ms: f64,
    gpu_quads_readback_ms: f64,
    cpu_over_gpu_compute: f64,
}

/// `n` random Gaussians in a 4 x 3 x 6 m box 2 m in front of a camera at the origin, sized so
/// that their 3-sigma discs add up to about 8 times the box's cross-section at every count.
pub fn synthetic_scene(n: usize, seed: u64) -> GaussianSet {
    let mut g = GaussianSet::with_sh_degree(0);
    let mut state = seed;
    let mut next = move || {
        state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        ((state >> 40) as f32) / (1u64 << 24) as f32
    };
    let sigma = (8.0 * 12.0 / (n.max(1) as f32 * 9.0 * std::f32::consts::PI)).sqrt();
    for _ in 0..n {
        let mean = [next() * 4.0 - 2.0, next() * 3.0 - 1.5, 2.0 + next() * 6.0];
        let rotation = [next() - 0.5, next() - 0.5, next() - 0.5, next() - 0.5];
        let s = (sigma * (0.5 + next())).ln();
        g.push_rgb(mean, rotation, [s, s + 0.5 * (next() - 0.5), s], next() * 6.0 - 2.0, [next(), next(), next()]);
    }
    g
}

/// Frame time against splat count on log-log axes, one panel per image size: the CPU renderer
/// (grey), the GPU compute path without read-back (blue) and the quad path with read-back
/// (orange), with the decades labelled.
fn plot(rows: &[Row], sizes: &[(u32, u32)]) -> gsnav_renderer::Image<gsnav_renderer::image::Rgb8> {
    use gsnav_core::annotate::{BLACK, draw_text};
    const W: usize = 360;
    const H: usize = 280;
    const L: usize = 56;
    const T: usize = 40;
    const PW: usize = W - L - 16;
    const PH: usize = H - T - 60;
    let (width, height) = (W * sizes.len().max(1), H);
    let mut img = gsnav_renderer::Image { width: width as u32, height: height as u32, data: vec![[255, 255, 255]; width * height] };
    let ms_all = rows.iter().flat_map(|r| [r.cpu_ms, r.gpu_compute_ms, r.gpu_quads_readback_ms]).filter(|v| *v > 0.0);
    let (lo_ms, hi_ms) = ms_all.fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    let (y_lo, y_hi) = (lo_ms.max(1e-3).log10().floor(), hi_ms.max(1e-3).log10().ceil().max(lo_ms.max(1e-3).log10().floor() + 1.0));
    let (x_lo, x_hi) = (4.0f64, 6.5f64);
    let set = |img: &mut gsnav_renderer::Image<gsnav_renderer::image::Rgb8>, x: usize, y: usize, c: [u8; 3]| {
        if x < width && y < height {
            img.data[y * width + x] = c;
        }
    };
    for (k, &(w, h)) in sizes.iter().enumerate() {
        let ox = k * W + L;
        let px = |n: f64| ox + (((n.log10() - x_lo) / (x_hi - x_lo)).clamp(0.0, 1.0) * PW as f64) as usize;
        let py = |ms: f64| T + PH - (((ms.max(1e-3).log10() - y_lo) / (y_hi - y_lo)).clamp(0.0, 1.0) * PH as f64) as usize;
        draw_text(&mut img, &format!("{w}x{h}"), ox as f32, 8.0, 2, BLACK);
        for d in (y_lo as i32)..=(y_hi as i32) {
            let y = py(10f64.powi(d));
            for x in ox..ox + PW {
                set(&mut img, x, y, [225, 225, 225]);
            }
            draw_text(&mut img, &format!("{}", 10f64.powi(d)), (k * W + 4) as f32, y as f32 - 5.0, 2, BLACK);
        }
        for (n, label) in [(1e4, "10k"), (1e5, "100k"), (1e6, "1M")] {
            let x = px(n);
            for y in T..T + PH {
                set(&mut img, x, y, [225, 225, 225]);
            }
            draw_text(&mut img, label, x as f32 - 8.0, (T + PH + 6) as f32, 2, BLACK);
        }
        let size = format!("{w}x{h}");
        let series: [Series; 3] = [(|r| r.cpu_ms, [120, 120, 120]), (|r| r.gpu_compute_ms, [40, 90, 200]), (|r| r.gpu_quads_readback_ms, [230, 130, 30])];
        for (value, colour) in series {
            let pts: Vec<(usize, usize)> = rows.iter().filter(|r| r.size == size).map(|r| (px(r.splats as f64), py(value(r)))).collect();
            for pair in pts.windows(2) {
                let ((x0, y0), (x1, y1)) = (pair[0], pair[1]);
                let steps = x1.abs_diff(x0).max(y1.abs_diff(y0)).max(1);
                for s in 0..=steps {
                    let t = s as f64 / steps as f64;
                    let (x, y) = ((x0 as f64 + t * (x1 as f64 - x0 as f64)) as usize, (y0 as f64 + t * (y1 as f64 - y0 as f64)) as usize);
                    for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                        set(&mut img, x + dx, y + dy, colour);
                    }
                }
            }
            for &(x, y) in &pts {
                for dy in 0..5 {
                    for dx in 0..5 {
                        set(&mut img, (x + dx).saturating_sub(2), (y + dy).saturating_sub(2), colour);
                    }
                }
            }
        }
    }
    // The bottom row: what the axes are, then the legend.
    let title = "ms per frame vs splats";
    draw_text(&mut img, title, 8.0, (H - 16) as f32, 2, BLACK);
    let legend = [("cpu", [120, 120, 120]), ("gpu compute", [40, 90, 200]), ("gpu quads", [230, 130, 30])];
    let mut x = 8 + gsnav_core::annotate::text_size(title, 2).0 + 24;
    for (name, c) in legend {
        for dy in 0..10 {
            for dx in 0..10 {
                set(&mut img, x + dx, H - 16 + dy, c);
            }
        }
        draw_text(&mut img, name, (x + 14) as f32, (H - 16) as f32, 2, BLACK);
        x += 14 + gsnav_core::annotate::text_size(name, 2).0 + 16;
    }
    img
}

/// One plotted series: the value of a row, and its colour.
type Series = (fn(&Row) -> f64, [u8; 3]);

pub fn bench(json: bool, repeats: usize, max_splats: usize, sizes: &[(u32, u32)], plot_to: Option<&std::path::Path>) -> Result<()> {
    let ctx = GpuContext::new(GpuLimits::Adapter)?;
    let device = ctx.describe();
    let mut compute = ComputeRenderer::new(&ctx)?;
    let quads = QuadRenderer::new(&ctx)?;
    let opts = RenderOptions::default();
    let counts: Vec<usize> = [10_000, 100_000, 500_000, 1_000_000, 2_000_000].into_iter().filter(|&n| n <= max_splats).collect();
    let bar = ProgressBar::new((counts.len() * sizes.len()) as u64);
    bar.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} {msg}").unwrap_or_else(|_| ProgressStyle::default_bar()));
    let mut rows = Vec::new();
    for &n in &counts {
        let g = synthetic_scene(n, 7);
        let gg = GpuGaussians::upload(&ctx, &g, &opts)?;
        let scene = QuadScene::upload(&ctx, &g, &opts)?;
        for &(w, h) in sizes {
            bar.set_message(format!("{n} splats at {w}x{h}"));
            let cam = Camera::Pinhole(PinholeCamera { world_from_camera: Isometry3::identity(), intrinsics: Intrinsics::from_hfov(w, h, 70f32.to_radians()) });
            let mut out = render(&g, &cam, &opts)?;
            let cpu_ms = median_ms(repeats, || render_into(&g, &cam, &opts, &mut out).map_err(Into::into))?;
            // The first render sizes the intersection buffers; draws then reuse them.
            let first = compute.render(&ctx, &gg, &cam, &opts)?;
            let gpu_compute_ms = median_ms(repeats, || {
                compute.draw(&ctx, &gg, &cam, &opts)?;
                ComputeRenderer::finish(&ctx)?;
                Ok(())
            })?;
            let gpu_compute_readback_ms = median_ms(repeats, || compute.render(&ctx, &gg, &cam, &opts).map(|_| ()).map_err(Into::into))?;
            let gpu_quads_readback_ms = median_ms(repeats, || quads.render(&ctx, &scene, &cam, &opts).map(|_| ()).map_err(Into::into))?;
            rows.push(Row {
                scene: "synthetic box",
                splats: n,
                size: format!("{w}x{h}"),
                visible_splats: first.stats.splats_visible,
                intersections: first.stats.intersections,
                cpu_ms,
                gpu_compute_ms,
                gpu_compute_readback_ms,
                gpu_quads_readback_ms,
                cpu_over_gpu_compute: cpu_ms / gpu_compute_ms,
            });
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    if let Some(path) = plot_to {
        let img = plot(&rows, sizes);
        let rgb: Vec<u8> = img.data.iter().flatten().copied().collect();
        crate::io::write_rgb_png(path, img.width, img.height, &rgb)?;
        eprintln!("frame times -> {}", path.display());
    }
    if json {
        let v = serde_json::json!({
            "bench": "render-gpu", "device": device, "cpu_threads": rayon::current_num_threads(),
            "unit": "ms per frame (median)", "repeats": repeats, "results": rows,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!("| splats | size | visible | intersections | CPU ms | GPU compute ms | + read-back ms | GPU quads + read-back ms | CPU / GPU compute |");
        println!("|---:|---|---:|---:|---:|---:|---:|---:|---:|");
        for r in &rows {
            println!(
                "| {} | {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.2}x |",
                r.splats,
                r.size,
                r.visible_splats,
                r.intersections,
                r.cpu_ms,
                r.gpu_compute_ms,
                r.gpu_compute_readback_ms,
                r.gpu_quads_readback_ms,
                r.cpu_over_gpu_compute
            );
        }
        println!(
            "\nGPU: {device}; CPU: {} rayon threads. Medians of {repeats} runs after one warm-up. Scenes: random Gaussians in a 4 x 3 x 6 m box whose 3-sigma discs add up to about 8 times the box's cross-section.",
            rayon::current_num_threads()
        );
    }
    Ok(())
}
