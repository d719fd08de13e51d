//! The wgpu backend against the CPU renderer (the reference) on the real splat files, on
//! whatever adapter wgpu finds: Mesa's lavapipe in CI (`apt-get install mesa-vulkan-drivers`).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_renderer::camera::{Camera, Intrinsics, OrthographicCamera, PanoramaCamera, PinholeCamera, frame_all};
use gsnav_renderer::gpu::{ComputeRenderer, GpuContext, GpuGaussians, GpuLimits};
use gsnav_renderer::loss::psnr_rgb_db;
use gsnav_renderer::{GaussianSet, RenderOptions, ply, render};
use nalgebra::{Isometry3, Point3, Translation3, Unit, Vector3};

/// A device, or None (a skip outside CI: CI installs lavapipe).
fn context(limits: GpuLimits) -> Option<GpuContext> {
    match GpuContext::new(limits) {
        Ok(c) => Some(c),
        Err(e) => {
            assert!(std::env::var_os("CI").is_none(), "no GPU adapter in CI: {e}");
            eprintln!("SKIPPED: {e}");
            None
        }
    }
}

/// Colour PSNR and the worst relative expected-depth error over pixels both cover (opacity
/// above 0.5 in both).
fn compare(cpu: &gsnav_renderer::RenderOutput, gpu: &gsnav_renderer::RenderOutput) -> (f64, f64, usize) {
    let psnr = psnr_rgb_db(&gpu.colour, &cpu.colour).unwrap();
    let mut worst = 0.0f64;
    let mut covered = 0;
    for p in 0..cpu.opacity.len() {
        if cpu.opacity[p] > 0.5 && gpu.opacity[p] > 0.5 {
            covered += 1;
            let e = f64::from((gpu.depth_expected[p] - cpu.depth_expected[p]).abs() / cpu.depth_expected[p].max(1e-6));
            worst = worst.max(e);
        }
    }
    (psnr, worst, covered)
}

fn splats(name: &str) -> Option<GaussianSet> {
    let dir = gsnav_renderer::data::data_dir_or_skip("gpu renders")?;
    Some(ply::read_ply(dir.join(format!("splats/{name}.ply"))).unwrap())
}

/// Scenes with the direction that is up in them.
const SCENES: [(&str, [f32; 3]); 7] = [
    ("donut", [0.0, 0.0, 1.0]),
    ("playbot_lod5", [0.0, -1.0, 0.0]),
    ("biker_opacity_gt0.8", [0.0, -1.0, 0.0]),
    ("guitar_opacity_gt0.5", [0.0, -1.0, 0.0]),
    ("train_first1000", [0.0, -1.0, 0.0]),
    ("fruit_drops_minimal", [0.0, -1.0, 0.0]),
    ("nine_splats_inf_opacity", [0.0, -1.0, 0.0]),
];

/// The cameras each scene is drawn through: framed pinhole views (320x240, and closer in at
/// an odd size), the paper's panorama from the framed pose, a top-down orthographic view.
fn cameras(g: &GaussianSet, up: Vector3<f32>) -> Vec<(&'static str, Camera)> {
    let cam = frame_all(g, &up, 60f32.to_radians(), 320, 240).unwrap();
    let near = PinholeCamera {
        world_from_camera: cam.world_from_camera * Translation3::new(0.0, 0.0, 0.5 * cam.world_from_camera.translation.vector.norm()),
        intrinsics: Intrinsics::from_hfov(157, 101, 70f32.to_radians()),
    };
    let finite: Vec<Vector3<f32>> = g.means.iter().map(|m| Vector3::from(*m)).filter(|m| m.iter().all(|v| v.is_finite())).collect();
    let centre = finite.iter().sum::<Vector3<f32>>() / finite.len() as f32;
    let reach = finite.iter().map(|m| (m - centre).norm()).fold(0.0f32, f32::max);
    let heights: Vec<f32> = finite.iter().map(|m| m.dot(&up)).collect();
    let band = (heights.iter().copied().fold(f32::INFINITY, f32::min), heights.iter().copied().fold(f32::NEG_INFINITY, f32::max));
    let down = if up.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let top = OrthographicCamera::top_down(&Point3::from(centre), &Unit::new_normalize(up), &down, 200, 160, 2.2 * reach / 200.0, band).unwrap();
    vec![
        ("pinhole", Camera::Pinhole(cam)),
        ("near 157x101", Camera::Pinhole(near)),
        ("panorama", Camera::Panorama(PanoramaCamera::paper(Isometry3::from_parts(Translation3::from(centre), cam.world_from_camera.rotation)))),
        ("top-down", Camera::Orthographic(top)),
    ]
}

#[test]
fn compute_matches_cpu_on_real_splats() {
    let Some(ctx) = context(GpuLimits::Adapter) else { return };
    eprintln!("adapter: {}", ctx.describe());
    let mut renderer = ComputeRenderer::new(&ctx).unwrap();
    let option_sets = [
        ("defaults", RenderOptions::default()),
        (
            "background, max_alpha 0.999, SH degree <= 1",
            RenderOptions { background: [0.25, 0.5, 0.75], max_alpha: 0.999, max_sh_degree: Some(1), ..RenderOptions::default() },
        ),
        ("no colour, unclamped", RenderOptions { colour: false, clamp_colours: false, ..RenderOptions::default() }),
    ];
    let mut worst_psnr = f64::INFINITY;
    for (name, up) in SCENES {
        let Some(g) = splats(name) else { return };
        for (what, opts) in option_sets {
            let gg = GpuGaussians::upload(&ctx, &g, &opts).unwrap();
            for (cam_name, cam) in cameras(&g, Vector3::from(up)) {
                let cpu = render(&g, &cam, &opts).unwrap();
                let gpu = renderer.render(&ctx, &gg, &cam, &opts).unwrap();
                assert_eq!((gpu.width, gpu.height), (cpu.width, cpu.height));
                let (psnr, depth, covered) = compare(&cpu, &gpu);
                if what == "defaults" {
                    dump(name, cam_name, &cpu, &gpu);
                }
                eprintln!(
                    "{name} ({} splats, SH {}), {cam_name}, {what}: PSNR {psnr:.1} dB, depth {:.5} %, {covered} px covered",
                    g.len(),
                    g.sh_degree,
                    depth * 100.0
                );
                assert!(psnr >= 40.0, "{name} {cam_name} {what}: PSNR {psnr}");
                assert!(depth <= 0.01, "{name} {cam_name} {what}: depth {depth}");
                let opacity_err = cpu.opacity.iter().zip(&gpu.opacity).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
                assert!(opacity_err < 1e-3, "{name} {cam_name} {what}: opacity {opacity_err}");
                // Pinhole and top-down counters: the same splats survive the culling.
                if cam_name != "panorama" {
                    assert_eq!(gpu.stats.splats_visible, cpu.stats.splats_visible, "{name} {cam_name}");
                }
                worst_psnr = worst_psnr.min(psnr);
            }
        }
    }
    eprintln!("worst colour PSNR {worst_psnr:.1} dB");
}

/// With GSNAV_GPU_DUMP=dir, the CPU and GPU images side by side as PNG.
fn dump(name: &str, cam: &str, cpu: &gsnav_renderer::RenderOutput, gpu: &gsnav_renderer::RenderOutput) {
    let Some(dir) = std::env::var_os("GSNAV_GPU_DUMP") else { return };
    let (w, h) = (cpu.width as usize, cpu.height as usize);
    let mut bytes = vec![0u8; 2 * w * h * 3];
    for y in 0..h {
        for x in 0..w {
            for (k, o) in [cpu, gpu].into_iter().enumerate() {
                let c = o.colour[y * w + x];
                let at = (y * 2 * w + k * w + x) * 3;
                for ch in 0..3 {
                    bytes[at + ch] = (c[ch].clamp(0.0, 1.0) * 255.0).round() as u8;
                }
            }
        }
    }
    let path = std::path::Path::new(&dir).join(format!("{name}_{}.png", cam.replace(' ', "_")));
    let mut enc = png::Encoder::new(std::fs::File::create(path).unwrap(), 2 * w as u32, h as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.write_header().unwrap().write_image_data(&bytes).unwrap();
}
