//! Online mapping on a real RGB-D sequence: ICL-NUIM living room 1 (shared/data/rgbd/
//! icl_livingroom1: 640x480, fx = fy = 525, cx = 319.5, cy = 239.5 with OpenCV's integer pixel
//! centres, i.e. 320, 240 in gsnav's (x + 0.5) convention; depth PNG in mm, poses from
//! Open3D's `trajectory.log`, camera-to-world; read by gsnav-sim's RGB-D reader). Every 5th frame
//! is mapped; frames in between are held out and rendered from the map.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_core::mapping::{GaussianMap, MappingConfig, RgbdFrame};
use gsnav_renderer::camera::Intrinsics;
use gsnav_renderer::data;
use gsnav_sim::rgbd::RgbdSequence;
use std::path::Path;

/// Frame `i` at half resolution, read with gsnav-sim's RGB-D sequence reader.
fn frame(seq: &RgbdSequence, i: usize) -> RgbdFrame {
    let o = seq.load(i).unwrap().downsampled(2);
    assert_eq!((o.intrinsics.width, o.intrinsics.cx), (320, 160.0));
    RgbdFrame { rgb: o.rgb, depth_m: o.depth_m, semantic: None, intrinsics: o.intrinsics, world_from_camera: o.world_from_camera }
}

#[test]
fn mapping_icl_livingroom_renders_held_out_frames() {
    let Some(root) = data::data_dir_or_skip("mapping on icl_livingroom1") else { return };
    let seq = RgbdSequence::open(root.join("rgbd/icl_livingroom1")).unwrap();
    assert_eq!(seq.len(), 211);
    let mut map = GaussianMap::new(MappingConfig::default()).unwrap();
    for i in (0..=60).step_by(5) {
        let report = map.insert(frame(&seq, i)).unwrap();
        let (Some(before), Some(after)) = (report.loss_before, report.loss_after) else { panic!("the backend ran, so the loss must be reported") };
        eprintln!("frame {i}: +{} Gaussians, -{} pruned, L_g {before:.4} -> {after:.4}, {:.0} ms", report.added, report.pruned, report.duration_ms);
        assert!(after <= before + 1e-6, "the backend must not raise the loss on the new frame");
    }
    let stats = map.stats();
    eprintln!("map: {stats:?}");
    let mut psnrs = Vec::new();
    let mut depth_errors = Vec::new();
    for i in [2usize, 12, 22, 33, 47, 58] {
        let held_out = frame(&seq, i);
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

/// Relabelling: a wall mapped first, then a "TV" 0.2 m in front of it. With the depth rule unable
/// to fire (factor 1e6, as with the navigator's unoptimised map whose median depth error is
/// 0.1-0.4 m), the TV enters the map only through the label rule; a label change measured
/// behind the map's surface adds nothing, and so does the rule switched off (`inf`).
#[test]
fn label_disagreement_in_front_of_the_map_adds_gaussians() {
    const WALL: u32 = 2;
    const TV: u32 = 5;
    let k = Intrinsics::from_hfov(64, 48, 79f32.to_radians());
    let n = 64 * 48;
    let centre = |p: usize| {
        let (x, y) = (p % 64, p / 64);
        (24..40).contains(&x) && (16..32).contains(&y)
    };
    let frame = |depth_centre: f32, label_centre: u32| RgbdFrame {
        rgb: (0..n).map(|p| if centre(p) { [0.1, 0.1, 0.1] } else { [0.8, 0.8, 0.8] }).collect(),
        depth_m: (0..n).map(|p| if centre(p) { depth_centre } else { 3.0 }).collect(),
        semantic: Some((0..n).map(|p| if centre(p) { label_centre } else { WALL }).collect()),
        intrinsics: k,
        world_from_camera: nalgebra::Isometry3::identity(),
    };
    let tv_gaussians = |margin: f32, depth_centre: f32| {
        let config = MappingConfig { iterations: 0, depth_error_factor: 1e6, relabel_depth_margin_m: margin, ..MappingConfig::default() };
        let mut map = GaussianMap::new(config).unwrap();
        map.insert(frame(3.0, WALL)).unwrap();
        let walls = map.gaussians.len();
        assert!(walls > 0);
        let report = map.insert(frame(depth_centre, TV)).unwrap();
        let labels = map.gaussians.labels.as_ref().unwrap();
        let tv = labels.iter().filter(|l| **l == TV).count();
        assert_eq!(report.added, tv, "only the TV's pixels are new");
        tv
    };
    // 16 x 16 pixels at stride 4: 16 samples.
    assert_eq!(tv_gaussians(0.05, 2.8), 16);
    assert_eq!(tv_gaussians(f32::INFINITY, 2.8), 0, "off: the wall's splats hide the TV");
    assert_eq!(tv_gaussians(0.05, 3.02), 0, "a label change within the margin is the same surface");
    assert_eq!(tv_gaussians(0.3, 2.8), 0, "0.2 m in front is inside a 0.3 m margin");
}
