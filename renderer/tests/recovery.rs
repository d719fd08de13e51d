//! End-to-end use of the gradients: recovering a camera pose by minimising the paper's
//! photometric + depth loss through the renderer, and fitting Gaussians to a real RGB-D frame.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_renderer::backward::{PixelGradients, Wants, backward};
use gsnav_renderer::camera::{PinholeCamera, frame_all};
use gsnav_renderer::loss::{BackendLossWeights, backend_loss};
use gsnav_renderer::optim::{AdamConfig, PoseAdam, PoseLearningRates, PoseParams};
use gsnav_renderer::raster::{RenderOptions, render};
use gsnav_renderer::{Camera, data, ply};
use nalgebra::{Unit, UnitQuaternion, Vector3};

#[test]
fn pose_recovery_converges_from_ten_percent_and_ten_degrees_away() {
    let Some(dir) = data::data_dir_or_skip("pose recovery on playbot") else { return };
    let g = ply::read_ply(dir.join("splats/playbot_lod4.ply")).unwrap();
    let (lo, hi) = g.robust_bounds(0.98).unwrap();
    let extent_m = (Vector3::from(hi) - Vector3::from(lo)).norm();
    let target_cam = frame_all(&g, &-Vector3::y(), 60f32.to_radians(), 160, 120).unwrap();
    let opts = RenderOptions { keep_backward_state: true, background: [0.5, 0.5, 0.5], ..RenderOptions::default() };
    let target = render(&g, &Camera::Pinhole(target_cam), &opts).unwrap();
    let (w, h) = (160usize, 120usize);

    // Start 10% of the extent and 10 degrees away, in fixed but arbitrary directions.
    let offset = Vector3::new(0.6, -0.3, 0.74).normalize() * (0.1 * extent_m);
    let axis = Unit::new_normalize(Vector3::new(-0.2, 0.9, 0.4));
    let mut start = target_cam.world_from_camera;
    start.translation.vector += offset;
    start.rotation = UnitQuaternion::from_axis_angle(&axis, 10f32.to_radians()) * start.rotation;
    let mut pose = PoseParams::from_isometry(&start);
    let lr_position = 0.01 * f64::from(extent_m);
    let mut adam = PoseAdam::new(AdamConfig::default(), PoseLearningRates { position_m: lr_position, quaternion: 0.01 });
    let weights = BackendLossWeights::default();
    let iterations = 300;
    for it in 0..iterations {
        // Step decay: fine steps for the last third.
        if it == 2 * iterations / 3 {
            adam.learning_rates = PoseLearningRates { position_m: lr_position * 0.1, quaternion: 0.001 };
        }
        let cam = PinholeCamera { world_from_camera: pose.to_isometry(), intrinsics: target_cam.intrinsics };
        let out = render(&g, &Camera::Pinhole(cam), &opts).unwrap();
        let loss = backend_loss(&out.colour, &target.colour, &out.depth_expected, &target.depth_expected, w, h, &weights).unwrap();
        let pg = PixelGradients { colour: Some(&loss.grad_colour), depth_expected: Some(&loss.grad_depth_per_m), ..PixelGradients::default() };
        let grads = backward(&g, &cam, &opts, &out, &pg, Wants { pose: true, gaussians: false }).unwrap();
        let gp = grads.pose.unwrap();
        adam.step(&mut pose, gp.position, gp.rotation).unwrap();
        if it % 50 == 0 {
            eprintln!("iteration {it}: loss {:.5}", loss.total);
        }
    }
    let end = pose.to_isometry();
    let position_error = (end.translation.vector - target_cam.world_from_camera.translation.vector).norm();
    let angle_error_deg = end.rotation.angle_to(&target_cam.world_from_camera.rotation).to_degrees();
    eprintln!("position error {:.4}% of the extent, rotation error {angle_error_deg:.3} deg", 100.0 * position_error / extent_m);
    assert!(position_error <= 0.005 * extent_m, "position error {position_error} m ({:.3}% of the extent)", 100.0 * position_error / extent_m);
    assert!(angle_error_deg <= 0.5, "rotation error {angle_error_deg} deg");
}

fn read_jpeg_rgb(path: &std::path::Path) -> (usize, usize, Vec<[f32; 3]>) {
    let mut decoder = jpeg_decoder::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let pixels = decoder.decode().unwrap();
    let info = decoder.info().unwrap();
    assert_eq!(info.pixel_format, jpeg_decoder::PixelFormat::RGB24);
    let rgb = pixels.chunks_exact(3).map(|c| [f32::from(c[0]) / 255.0, f32::from(c[1]) / 255.0, f32::from(c[2]) / 255.0]).collect();
    (usize::from(info.width), usize::from(info.height), rgb)
}

fn read_png_depth_m(path: &std::path::Path, scale_per_m: f32) -> (usize, usize, Vec<f32>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.bit_depth, png::BitDepth::Sixteen);
    let depth = buf[..info.buffer_size()].chunks_exact(2).map(|c| f32::from(u16::from_be_bytes([c[0], c[1]])) / scale_per_m).collect();
    (info.width as usize, info.height as usize, depth)
}

/// Averages 2x2 blocks (colour) / keeps valid depths (depth: mean of the valid ones).
fn half_rgb(w: usize, h: usize, img: &[[f32; 3]]) -> Vec<[f32; 3]> {
    let mut out = Vec::with_capacity(w * h / 4);
    for y in 0..h / 2 {
        for x in 0..w / 2 {
            let p = |dx: usize, dy: usize| img[(2 * y + dy) * w + 2 * x + dx];
            out.push(std::array::from_fn(|c| (p(0, 0)[c] + p(1, 0)[c] + p(0, 1)[c] + p(1, 1)[c]) / 4.0));
        }
    }
    out
}

fn half_depth(w: usize, h: usize, d: &[f32]) -> Vec<f32> {
    let mut out = Vec::with_capacity(w * h / 4);
    for y in 0..h / 2 {
        for x in 0..w / 2 {
            let v: Vec<f32> = [(0, 0), (1, 0), (0, 1), (1, 1)].iter().map(|&(dx, dy)| d[(2 * y + dy) * w + 2 * x + dx]).filter(|v| *v > 0.0).collect();
            out.push(if v.is_empty() { 0.0 } else { v.iter().sum::<f32>() / v.len() as f32 });
        }
    }
    out
}

#[test]
fn map_fitting_raises_psnr_of_a_real_rgbd_frame() {
    use gsnav_renderer::GaussianSet;
    use gsnav_renderer::camera::Intrinsics;
    use gsnav_renderer::loss::psnr_rgb_db;
    use gsnav_renderer::optim::{GaussianAdam, GaussianGradsRef, GaussianLearningRates};
    let Some(dir) = data::data_dir_or_skip("map fitting on icl_livingroom1") else { return };
    let seq = dir.join("rgbd/icl_livingroom1");
    let (w0, h0, rgb_full) = read_jpeg_rgb(&seq.join("image/00000.jpg"));
    let (dw, dh, depth_full) = read_png_depth_m(&seq.join("depth/00000.png"), 1000.0);
    assert_eq!((w0, h0, dw, dh), (640, 480, 640, 480));
    // Fit at 320 x 240. ICL's cx, cy = 319.5, 239.5 count pixel centres at integers (OpenCV);
    // in gsnav's convention (centres at x + 0.5) they are 320, 240, halved to 160, 120.
    let (w, h) = (320usize, 240usize);
    let rgb = half_rgb(w0, h0, &rgb_full);
    let depth = half_depth(w0, h0, &depth_full);
    let intrinsics = Intrinsics { fx: 262.5, fy: 262.5, cx: 160.0, cy: 120.0, width: w as u32, height: h as u32 };
    let cam = PinholeCamera { world_from_camera: nalgebra::Isometry3::identity(), intrinsics };
    // SplaTAM-style initialisation from every 2nd pixel of the half-size depth image:
    // isotropic scale = depth / focal * stride, opacity 0.5, colour from the image.
    let mut g = GaussianSet::with_sh_degree(0);
    let stride = 2;
    for y in (0..h).step_by(stride) {
        for x in (0..w).step_by(stride) {
            let d = depth[y * w + x];
            if !(d > 0.0) {
                continue;
            }
            let ray = intrinsics.unproject(x as f32 + 0.5, y as f32 + 0.5);
            let p = ray * d;
            let s = d / intrinsics.fx * stride as f32;
            g.push_rgb([p.x, p.y, p.z], [1.0, 0.0, 0.0, 0.0], [s.ln(); 3], 0.0, rgb[y * w + x]);
        }
    }
    assert!(g.len() > 15_000, "{} Gaussians", g.len());
    let opts = RenderOptions { keep_backward_state: true, ..RenderOptions::default() };
    let before = render(&g, &Camera::Pinhole(cam), &opts).unwrap();
    let psnr_before = psnr_rgb_db(&before.colour, &rgb).unwrap();
    // 3DGS rates, means scaled to the ~3 m scene, colour 4x faster for a one-frame fit.
    let lrs = GaussianLearningRates { means_m: 1.6e-4 * 3.0, sh_dc: 1e-2, ..GaussianLearningRates::default() };
    let mut adam = GaussianAdam::new(AdamConfig::default(), lrs, &g);
    let weights = BackendLossWeights::default();
    for it in 0..100 {
        let out = render(&g, &Camera::Pinhole(cam), &opts).unwrap();
        let loss = backend_loss(&out.colour, &rgb, &out.depth_expected, &depth, w, h, &weights).unwrap();
        let pg = PixelGradients { colour: Some(&loss.grad_colour), depth_expected: Some(&loss.grad_depth_per_m), ..PixelGradients::default() };
        let grads = backward(&g, &cam, &opts, &out, &pg, Wants { pose: false, gaussians: true }).unwrap().gaussians.unwrap();
        adam.step(
            &mut g,
            &GaussianGradsRef {
                means: &grads.means,
                log_scales: &grads.log_scales,
                rotations: &grads.rotations,
                opacity_logits: &grads.opacity_logits,
                sh: &grads.sh,
            },
        )
        .unwrap();
        if it % 10 == 0 {
            eprintln!(
                "iteration {it}: L_g {:.4} (colour MSE {:.5}, SSIM {:.4}, depth MSE {:.5} m^2)",
                loss.total, loss.colour_mse, loss.ssim, loss.depth_mse_m2
            );
        }
    }
    let after = render(&g, &Camera::Pinhole(cam), &opts).unwrap();
    let psnr_after = psnr_rgb_db(&after.colour, &rgb).unwrap();
    eprintln!("PSNR {psnr_before:.2} dB -> {psnr_after:.2} dB with {} Gaussians", g.len());
    assert!(psnr_after >= psnr_before + 3.0, "PSNR {psnr_before:.2} -> {psnr_after:.2} dB");
}
