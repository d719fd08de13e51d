//! Online mapping on a real RGB-D sequence: ICL-NUIM living room 1 (shared/data/rgbd/
//! icl_livingroom1: 640x480, fx = fy = 525, cx = 319.5, cy = 239.5 with OpenCV's integer pixel
//! centres, i.e. 320, 240 in gsnav's (x + 0.5) convention; depth PNG in mm, poses from
//! Open3D's `trajectory.log`, camera-to-world). Every 5th frame is mapped; frames in between
//! are held out and rendered from the map.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_core::mapping::{GaussianMap, MappingConfig, RgbdFrame};
use gsnav_renderer::camera::{Intrinsics, pose_from_row_major};
use gsnav_renderer::data;
use std::path::Path;

fn read_trajectory(path: &Path) -> Vec<[f32; 16]> {
    let text = std::fs::read_to_string(path).unwrap();
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    lines
        .chunks(5)
        .map(|block| {
            let mut m = [0.0f32; 16];
            for (r, line) in block[1..].iter().enumerate() {
                for (c, v) in line.split_whitespace().enumerate() {
                    m[r * 4 + c] = v.parse().unwrap();
                }
            }
            m
        })
        .collect()
}

fn read_rgb(path: &Path) -> Vec<[f32; 3]> {
    let mut decoder = jpeg_decoder::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let pixels = decoder.decode().unwrap();
    pixels.chunks_exact(3).map(|c| [f32::from(c[0]) / 255.0, f32::from(c[1]) / 255.0, f32::from(c[2]) / 255.0]).collect()
}

fn read_depth_m(path: &Path) -> Vec<f32> {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf[..info.buffer_size()].chunks_exact(2).map(|c| f32::from(u16::from_be_bytes([c[0], c[1]])) / 1000.0).collect()
}

/// Frame `i` at half resolution (2x2 colour means, valid-depth means).
fn frame(dir: &Path, poses: &[[f32; 16]], i: usize) -> RgbdFrame {
    let rgb = read_rgb(&dir.join(format!("image/{i:05}.jpg")));
    let depth = read_depth_m(&dir.join(format!("depth/{i:05}.png")));
    let (w, h) = (320usize, 240usize);
    let mut rgb2 = Vec::with_capacity(w * h);
    let mut depth2 = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            let idx = [(0, 0), (1, 0), (0, 1), (1, 1)].map(|(dx, dy)| (2 * y + dy) * 640 + 2 * x + dx);
            rgb2.push(std::array::from_fn(|c| idx.iter().map(|&p| rgb[p][c]).sum::<f32>() / 4.0));
            let valid: Vec<f32> = idx.iter().map(|&p| depth[p]).filter(|d| *d > 0.0).collect();
            depth2.push(if valid.is_empty() { 0.0 } else { valid.iter().sum::<f32>() / valid.len() as f32 });
        }
    }
    RgbdFrame {
        rgb: rgb2,
        depth_m: depth2,
        semantic: None,
        intrinsics: Intrinsics { fx: 262.5, fy: 262.5, cx: 160.0, cy: 120.0, width: 320, height: 240 },
        world_from_camera: pose_from_row_major(&poses[i]).unwrap(),
    }
}

#[test]
fn mapping_icl_livingroom_renders_held_out_frames() {
    let Some(root) = data::data_dir_or_skip("mapping on icl_livingroom1") else { return };
    let dir = root.join("rgbd/icl_livingroom1");
    let poses = read_trajectory(&dir.join("test_scene/trajectory.log"));
    assert_eq!(poses.len(), 211);
    let mut map = GaussianMap::new(MappingConfig::default()).unwrap();
    for i in (0..=60).step_by(5) {
        let report = map.insert(frame(&dir, &poses, i)).unwrap();
        eprintln!("frame {i}: +{} Gaussians, -{} pruned, L_g {:.4} -> {:.4}, {:.0} ms", report.added, report.pruned, report.loss_before, report.loss_after, report.duration_ms);
        assert!(report.loss_after <= report.loss_before + 1e-6, "the backend must not raise the loss on the new frame");
    }
    let stats = map.stats();
    eprintln!("map: {stats:?}");
    let mut psnrs = Vec::new();
    let mut depth_errors = Vec::new();
    for i in [2usize, 12, 22, 33, 47, 58] {
        let held_out = frame(&dir, &poses, i);
        let (psnr, depth_err) = map.evaluate(&held_out).unwrap();
        // With GSNAV_PICTURES=<folder>: the held-out frame beside its render from the map.
        if let Some(out) = std::env::var_os("GSNAV_PICTURES") {
            let render = map.render_at(&held_out).unwrap();
            let mut rgb = Vec::with_capacity(640 * 240 * 3);
            for y in 0..240 {
                for img in [&held_out.rgb, &render.colour] {
                    for x in 0..320 {
                        rgb.extend(img[y * 320 + x].map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8));
                    }
                }
            }
            let path = Path::new(&out).join(format!("mapping_icl_frame{i}.png"));
            let mut enc = png::Encoder::new(std::io::BufWriter::new(std::fs::File::create(&path).unwrap()), 640, 240);
            enc.set_color(png::ColorType::Rgb);
            enc.write_header().unwrap().write_image_data(&rgb).unwrap();
        }
        eprintln!("held-out frame {i}: PSNR {psnr:.2} dB, median depth error {:.1} mm", depth_err * 1000.0);
        psnrs.push(psnr);
        depth_errors.push(depth_err);
    }
    let mean_psnr = psnrs.iter().sum::<f64>() / psnrs.len() as f64;
    let worst_depth = depth_errors.iter().copied().fold(0.0f32, f32::max);
    eprintln!("held-out mean PSNR {mean_psnr:.2} dB, worst median depth error {:.1} mm", worst_depth * 1000.0);
    assert!(mean_psnr >= 20.0, "mean held-out PSNR {mean_psnr:.2} dB");
    assert!(worst_depth <= 0.05, "median depth error {worst_depth} m");
}

#[test]
fn bad_config_and_frames_are_errors() {
    assert!(GaussianMap::new(MappingConfig { stride: 0, ..MappingConfig::default() }).is_err());
    assert!(GaussianMap::new(MappingConfig { new_opacity: 1.5, ..MappingConfig::default() }).is_err());
    let mut map = GaussianMap::new(MappingConfig::default()).unwrap();
    let intrinsics = Intrinsics::from_hfov(8, 6, 1.0);
    let bad = RgbdFrame { rgb: vec![[0.0; 3]; 47], depth_m: vec![1.0; 48], semantic: None, intrinsics, world_from_camera: nalgebra::Isometry3::identity() };
    assert!(map.insert(bad).is_err());
    let mut nan = RgbdFrame { rgb: vec![[0.0; 3]; 48], depth_m: vec![1.0; 48], semantic: None, intrinsics, world_from_camera: nalgebra::Isometry3::identity() };
    nan.world_from_camera.translation.vector.x = f32::NAN;
    assert!(map.insert(nan).is_err());
    assert_eq!(map.stats().gaussians, 0, "nothing added by rejected frames");
}
