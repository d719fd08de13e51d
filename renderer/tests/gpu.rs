//! The wgpu backend against the CPU renderer (the reference) on the real splat files, on
//! whatever adapter wgpu finds: Mesa's lavapipe in CI (`apt-get install mesa-vulkan-drivers`).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_renderer::camera::{Camera, Intrinsics, OrthographicCamera, PanoramaCamera, PinholeCamera, frame_all};
use gsnav_renderer::gpu::{ComputeRenderer, GpuContext, GpuGaussians, GpuLimits, QuadRenderer, QuadScene};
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
                // Pinhole and top-down counters: the same splats survive the culling (within a
                // few on the frustum's edge, where a GPU's fused multiply-adds may differ).
                if cam_name != "panorama" {
                    let (a, b) = (gpu.stats.splats_visible, cpu.stats.splats_visible);
                    assert!(a.abs_diff(b) <= 2 + b / 1000, "{name} {cam_name}: {a} visible against {b}");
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

/// The compute path within WebGPU's default limits (what every browser grants): the device
/// is created with exactly `wgpu::Limits::default()` and every pass validates and renders.
#[test]
fn compute_runs_within_webgpu_default_limits() {
    let Some(ctx) = context(GpuLimits::WebGpuDefault) else { return };
    assert_eq!(ctx.limits, gsnav_renderer::gpu::wgpu::Limits::default());
    let mut renderer = ComputeRenderer::new(&ctx).unwrap();
    let Some(g) = splats("donut") else { return };
    let opts = RenderOptions::default();
    let gg = GpuGaussians::upload(&ctx, &g, &opts).unwrap();
    for (cam_name, cam) in cameras(&g, Vector3::z()) {
        let cpu = render(&g, &cam, &opts).unwrap();
        let gpu = renderer.render(&ctx, &gg, &cam, &opts).unwrap();
        let (psnr, depth, _) = compare(&cpu, &gpu);
        assert!(psnr >= 40.0 && depth <= 0.01, "{cam_name}: {psnr} dB, depth {depth}");
    }
    // 1920x1080 needs more tile intersections than a new renderer's buffers hold: the frame
    // is drawn again with room for them, still within the limits.
    let mut fresh = ComputeRenderer::new(&ctx).unwrap();
    let first_capacity = fresh.capacity();
    let big = frame_all(&g, &Vector3::z(), 60f32.to_radians(), 1920, 1080).unwrap();
    let cpu = render(&g, &Camera::Pinhole(big), &opts).unwrap();
    let gpu = fresh.render(&ctx, &gg, &Camera::Pinhole(big), &opts).unwrap();
    assert!(
        gpu.stats.intersections as u32 > first_capacity && fresh.capacity() >= gpu.stats.intersections as u32,
        "{} intersections, capacity {first_capacity} -> {}",
        gpu.stats.intersections,
        fresh.capacity()
    );
    assert!(compare(&cpu, &gpu).0 >= 40.0);
    // Frames drawn without read-back grow the buffers too, from counters that come back
    // without waiting: the first frames lose splats, later ones are whole.
    let mut viewer = ComputeRenderer::new(&ctx).unwrap();
    for _ in 0..4 {
        viewer.draw(&ctx, &gg, &Camera::Pinhole(big), &opts).unwrap();
        ComputeRenderer::finish(&ctx).unwrap();
    }
    assert!(
        viewer.last_needed() as usize == gpu.stats.intersections && viewer.capacity() >= viewer.last_needed(),
        "{} {}",
        viewer.last_needed(),
        viewer.capacity()
    );
}

/// A set of `n` small splats in a box in front of a camera at the origin looking along +z.
fn random_splats(n: usize, seed: u64) -> GaussianSet {
    let mut g = GaussianSet::with_sh_degree(0);
    let mut state = seed;
    let mut next = move || {
        state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        ((state >> 40) as f32) / (1u64 << 24) as f32
    };
    for _ in 0..n {
        let mean = [next() * 4.0 - 2.0, next() * 3.0 - 1.5, 2.0 + next() * 6.0];
        let rotation = [next() - 0.5, next() - 0.5, next() - 0.5, next() - 0.5];
        let s = -4.5 + next() * 1.5;
        g.push_rgb(mean, rotation, [s, s + next() - 0.5, s], next() * 6.0 - 2.0, [next(), next(), next()]);
    }
    g
}

fn origin_camera(width: u32, height: u32) -> Camera {
    Camera::Pinhole(PinholeCamera { world_from_camera: Isometry3::identity(), intrinsics: Intrinsics::from_hfov(width, height, 70f32.to_radians()) })
}

/// NaN and infinite parameters, zero quaternions, splats at and behind the camera, and an
/// empty set neither crash nor hang, and render as the CPU renders them.
#[test]
fn degenerate_inputs_render_as_on_the_cpu() {
    let Some(ctx) = context(GpuLimits::Adapter) else { return };
    let mut renderer = ComputeRenderer::new(&ctx).unwrap();
    let opts = RenderOptions { background: [0.1, 0.2, 0.3], ..RenderOptions::default() };
    let cam = origin_camera(160, 120);
    let mut g = random_splats(2000, 7);
    let nan = f32::NAN;
    for (k, i) in (0..2000).step_by(7).enumerate() {
        match k % 8 {
            0 => g.means[i][0] = nan,
            1 => g.rotations[i] = [0.0; 4],
            2 => g.log_scales[i][1] = nan,
            3 => g.opacity_logits[i] = nan,
            4 => g.opacity_logits[i] = f32::INFINITY,
            5 => g.log_scales[i] = [90.0; 3],
            6 => g.means[i] = [0.0, 0.0, 0.0],
            _ => g.means[i][2] = -3.0,
        }
    }
    let empty = GaussianSet::with_sh_degree(0);
    for (what, set) in [("damaged", &g), ("empty", &empty)] {
        let cpu = render(set, &cam, &opts).unwrap();
        let gg = GpuGaussians::upload(&ctx, set, &opts).unwrap();
        let gpu = renderer.render(&ctx, &gg, &cam, &opts).unwrap();
        assert!(gpu.colour.iter().flatten().chain(&gpu.opacity).chain(&gpu.depth_expected).all(|v| v.is_finite()), "{what}: non-finite output");
        let (psnr, depth, _) = compare(&cpu, &gpu);
        assert!(psnr >= 40.0 && depth <= 0.01, "{what}: {psnr} dB, depth {depth}");
        assert!(gpu.stats.splats_visible.abs_diff(cpu.stats.splats_visible) <= 2, "{what}: {} against {}", gpu.stats.splats_visible, cpu.stats.splats_visible);
    }
}

/// Five million splats: with the adapter's limits they render (as the CPU does); within
/// WebGPU's defaults the upload is refused by name, without a crash.
#[test]
fn five_million_splats_render_or_are_refused_by_name() {
    let Some(ctx) = context(GpuLimits::Adapter) else { return };
    let g = random_splats(5_000_000, 11);
    let opts = RenderOptions::default();
    let cam = origin_camera(320, 240);
    match GpuGaussians::upload(&ctx, &g, &opts) {
        Ok(gg) => {
            let mut renderer = ComputeRenderer::new(&ctx).unwrap();
            let gpu = renderer.render(&ctx, &gg, &cam, &opts).unwrap();
            let cpu = render(&g, &cam, &opts).unwrap();
            let (psnr, depth, covered) = compare(&cpu, &gpu);
            eprintln!("5M splats: {psnr:.1} dB, depth {depth}, {covered} px covered, {} intersections", gpu.stats.intersections);
            assert!(psnr >= 40.0 && depth <= 0.01 && covered > 1000, "{psnr} dB, depth {depth}, {covered}");
        }
        Err(e) => assert!(e.to_string().contains("max_storage_buffer_binding_size"), "{e}"),
    }
    let Some(small) = context(GpuLimits::WebGpuDefault) else { return };
    let err = GpuGaussians::upload(&small, &g, &opts).unwrap_err().to_string();
    assert!(err.contains("splats' geometry") && err.contains("134217728"), "{err}");
}

/// A growing map updates the device copy in place: appended and changed splats are written,
/// the rest is not, and the render equals one from a fresh upload bit for bit.
#[test]
fn incremental_updates_equal_a_fresh_upload() {
    let Some(ctx) = context(GpuLimits::Adapter) else { return };
    let Some(full) = splats("donut") else { return };
    let opts = RenderOptions::default();
    let cam = Camera::Pinhole(frame_all(&full, &Vector3::z(), 60f32.to_radians(), 200, 150).unwrap());
    let mut renderer = ComputeRenderer::new(&ctx).unwrap();
    // Start with the first 40 %, then grow step by step, changing a few old splats each time.
    let mut map = full.clone();
    let keep = full.len() * 2 / 5;
    truncate(&mut map, keep);
    let mut gg = GpuGaussians::upload(&ctx, &map, &opts).unwrap();
    let first_bytes = gg.stats.bytes_written;
    let mut len = keep;
    let mut changed_total = 0;
    while len < full.len() {
        let next = (len + 5000).min(full.len());
        let mut grown = full.clone();
        truncate(&mut grown, next);
        let changed: Vec<u32> = (0..len as u32).step_by(997).collect();
        for &i in &changed {
            grown.opacity_logits[i as usize] -= 1.0;
            grown.means[i as usize][2] += 0.01;
        }
        changed_total += changed.len();
        map = grown;
        gg.update(&ctx, &map, &changed, None, &opts).unwrap();
        len = next;
    }
    let incremental = renderer.render(&ctx, &gg, &cam, &opts).unwrap();
    let fresh = renderer.render(&ctx, &GpuGaussians::upload(&ctx, &map, &opts).unwrap(), &cam, &opts).unwrap();
    assert!(incremental.colour == fresh.colour && incremental.depth_expected == fresh.depth_expected);
    // Written: the first upload, then only the appended and the changed splats (growing the
    // buffers copies on the device).
    let per_splat = first_bytes / keep as u64;
    assert_eq!(gg.stats.bytes_written, first_bytes + per_splat * ((full.len() - keep) as u64 + changed_total as u64), "{:?}", gg.stats);
    assert_eq!(gg.stats.full_uploads, 1, "{:?}", gg.stats);
    assert!(gg.stats.regrowths >= 2, "{:?}", gg.stats);
    // Pruning renumbers the splats after the first pruned one: with splats 1000..3000 pruned
    // and 500 appended, only those from index 1000 on are written again.
    let pruned: GaussianSet = {
        let mut p = map.clone();
        let keep_idx: Vec<usize> = (0..map.len()).filter(|i| !(1000..3000).contains(i)).collect();
        select(&mut p, &keep_idx);
        let extra: Vec<usize> = (0..500).collect();
        let mut appended = full.clone();
        select(&mut appended, &extra);
        append(&mut p, &appended);
        p
    };
    let before = gg.stats;
    gg.update(&ctx, &pruned, &[10, 20], Some(1000), &opts).unwrap();
    assert_eq!(gg.stats.full_uploads, before.full_uploads);
    assert_eq!(gg.stats.bytes_written - before.bytes_written, per_splat * (pruned.len() - 1000 + 2) as u64);
    let incremental = renderer.render(&ctx, &gg, &cam, &opts).unwrap();
    let fresh = renderer.render(&ctx, &GpuGaussians::upload(&ctx, &pruned, &opts).unwrap(), &cam, &opts).unwrap();
    assert!(incremental.colour == fresh.colour && incremental.depth_expected == fresh.depth_expected);
    assert_eq!(gg.len(), pruned.len());
}

/// Keeps the splats at `idx`, in that order.
fn select(g: &mut GaussianSet, idx: &[usize]) {
    let k = g.coeffs_per_splat();
    g.means = idx.iter().map(|&i| g.means[i]).collect();
    g.rotations = idx.iter().map(|&i| g.rotations[i]).collect();
    g.log_scales = idx.iter().map(|&i| g.log_scales[i]).collect();
    g.opacity_logits = idx.iter().map(|&i| g.opacity_logits[i]).collect();
    g.sh = idx.iter().flat_map(|&i| g.sh[i * k..(i + 1) * k].to_vec()).collect();
    g.labels = g.labels.as_ref().map(|l| idx.iter().map(|&i| l[i]).collect());
}

fn append(g: &mut GaussianSet, a: &GaussianSet) {
    g.means.extend_from_slice(&a.means);
    g.rotations.extend_from_slice(&a.rotations);
    g.log_scales.extend_from_slice(&a.log_scales);
    g.opacity_logits.extend_from_slice(&a.opacity_logits);
    g.sh.extend_from_slice(&a.sh);
}

fn truncate(g: &mut GaussianSet, n: usize) {
    let k = g.coeffs_per_splat();
    g.means.truncate(n);
    g.rotations.truncate(n);
    g.log_scales.truncate(n);
    g.opacity_logits.truncate(n);
    g.sh.truncate(n * k);
    if let Some(l) = &mut g.labels {
        l.truncate(n);
    }
}

/// The WebGL2-style path (instanced quads, fixed-function blending) against the CPU: at least
/// 30 dB of colour PSNR and 5 % of expected depth on covered pixels, for every real splat file
/// and camera model.
#[test]
fn quads_match_cpu_within_their_precision() {
    let Some(ctx) = context(GpuLimits::WebGpuDefault) else { return };
    let full = QuadRenderer::new(&ctx).unwrap();
    let half = QuadRenderer::half_precision(&ctx).unwrap();
    eprintln!("quad targets in f32: {}", full.full_precision());
    for quads in [full, half] {
        quads_against_cpu(&ctx, &quads);
    }
}

fn quads_against_cpu(ctx: &GpuContext, quads: &QuadRenderer) {
    // No transmittance stop: splats behind a pixel's stop still add their last ~1e-3 of
    // weight, which small depths (the top-down view's, from 1 cm above the band; a panorama
    // inside the scene) magnify at a few pixels: the bound is on the 99th percentile.
    let depth_tolerance = if quads.full_precision() { 0.01 } else { 0.03 };
    let mut worst = f64::INFINITY;
    for (name, up) in SCENES {
        let Some(g) = splats(name) else { return };
        for opts in [RenderOptions::default(), RenderOptions { background: [0.25, 0.5, 0.75], max_alpha: 0.999, ..RenderOptions::default() }] {
            let scene = QuadScene::upload(ctx, &g, &opts).unwrap();
            for (cam_name, cam) in cameras(&g, Vector3::from(up)) {
                let cpu = render(&g, &cam, &opts).unwrap();
                let gpu = quads.render(ctx, &scene, &cam, &opts).unwrap();
                let (psnr, worst_depth, covered) = compare(&cpu, &gpu);
                let depth = depth_percentile(&cpu, &gpu, 0.99);
                eprintln!(
                    "quads (f32 {}) {name} {cam_name}: PSNR {psnr:.1} dB, depth p99 {:.3} % (worst {:.3} %), {covered} px",
                    quads.full_precision(),
                    depth * 100.0,
                    worst_depth * 100.0
                );
                if opts.background == [0.0; 3] && quads.full_precision() {
                    dump(&format!("quads_{name}"), cam_name, &cpu, &gpu);
                }
                assert!(psnr >= 30.0, "{name} {cam_name}: {psnr} dB");
                assert!(depth <= depth_tolerance, "{name} {cam_name}: depth {depth}");
                worst = worst.min(psnr);
            }
        }
    }
    eprintln!("quads (f32 {}): worst colour PSNR {worst:.1} dB", quads.full_precision());
}

/// The `q` quantile of the relative expected-depth error over pixels both cover.
fn depth_percentile(cpu: &gsnav_renderer::RenderOutput, gpu: &gsnav_renderer::RenderOutput, q: f64) -> f64 {
    let mut e: Vec<f64> = (0..cpu.opacity.len())
        .filter(|&p| cpu.opacity[p] > 0.5 && gpu.opacity[p] > 0.5)
        .map(|p| f64::from((gpu.depth_expected[p] - cpu.depth_expected[p]).abs() / cpu.depth_expected[p].max(1e-6)))
        .collect();
    if e.is_empty() {
        return 0.0;
    }
    e.sort_by(f64::total_cmp);
    e[((e.len() - 1) as f64 * q) as usize]
}
