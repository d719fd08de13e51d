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

pub fn bench(json: bool, repeats: usize, max_splats: usize, sizes: &[(u32, u32)]) -> Result<()> {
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
