//! Readers for the real RGB-D sequence folders in shared/data/rgbd: frame counts, intrinsics,
//! depth scales, and a geometric check of the poses (camera-to-world) and intrinsics: frame b's
//! depth, back-projected and moved into frame a's camera, must match frame a's own depth.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_renderer::data;
use gsnav_sim::rgbd::{RgbdError, RgbdLayout, RgbdObservation, RgbdSequence};
use nalgebra::Point3;

/// Median |z_a(projected) - z_b->a| over pixels that land in frame a with valid depth, metres.
fn reprojection_median_error(a: &RgbdObservation, b: &RgbdObservation) -> (f32, usize) {
    let k = b.intrinsics;
    let a_from_b = a.world_from_camera.inverse() * b.world_from_camera;
    let mut errors = Vec::new();
    for v in (0..k.height).step_by(4) {
        for u in (0..k.width).step_by(4) {
            let d = b.depth_m[(v * k.width + u) as usize];
            if d <= 0.0 {
                continue;
            }
            let p = a_from_b * Point3::from(k.unproject(u as f32 + 0.5, v as f32 + 0.5) * d);
            let Some((ua, va)) = a.intrinsics.project(&p.coords) else { continue };
            if ua < 0.0 || va < 0.0 || ua >= k.width as f32 || va >= k.height as f32 {
                continue;
            }
            let da = a.depth_m[(va as u32 * k.width + ua as u32) as usize];
            if da > 0.0 {
                errors.push((da - p.z).abs());
            }
        }
    }
    let n = errors.len();
    errors.sort_by(f32::total_cmp);
    (errors.get(n / 2).copied().unwrap_or(f32::INFINITY), n)
}

#[test]
fn icl_livingroom_reads_as_an_open3d_log_sequence() {
    let Some(root) = data::data_dir_or_skip("RGB-D readers") else { return };
    let seq = RgbdSequence::open(root.join("rgbd/icl_livingroom1")).unwrap();
    assert_eq!(seq.layout, RgbdLayout::Open3dLog);
    assert_eq!(seq.len(), 211);
    // The file's cx = 319.5 (OpenCV pixel centres) is 320.0 in gsnav's convention.
    assert_eq!((seq.intrinsics.fx, seq.intrinsics.cx, seq.intrinsics.width), (525.0, 320.0, 640));
    let (a, b) = (seq.load(0).unwrap(), seq.load(5).unwrap());
    assert!(a.world_from_camera.translation.vector.norm() < 1e-6, "first pose is identity");
    let (err, n) = reprojection_median_error(&a, &b);
    eprintln!("ICL 5 -> 0: median depth disagreement {:.1} mm over {n} pixels", err * 1000.0);
    assert!(n > 5000 && err < 0.03, "{err} m over {n}");
}

#[test]
fn open3d_rgbd_folder_reads_with_its_camera_json() {
    let Some(root) = data::data_dir_or_skip("RGB-D readers") else { return };
    let seq = RgbdSequence::open(root.join("rgbd/open3d_rgbd")).unwrap();
    assert_eq!(seq.layout, RgbdLayout::Open3dLog);
    assert_eq!(seq.len(), 5);
    assert_eq!((seq.intrinsics.fx, seq.intrinsics.fy, seq.intrinsics.cx, seq.intrinsics.cy), (525.0, 525.0, 320.0, 240.0));
    let f = seq.load(0).unwrap();
    let valid = f.depth_m.iter().filter(|d| **d > 0.0).count();
    assert!(valid > 100_000, "{valid} valid depth pixels");
}

#[test]
fn replica_office_reads_as_nice_slam_with_its_depth_scale() {
    let Some(root) = data::data_dir_or_skip("RGB-D readers") else { return };
    let seq = RgbdSequence::open(root.join("rgbd/replica_office0")).unwrap();
    assert_eq!(seq.layout, RgbdLayout::NiceSlam);
    assert_eq!(seq.len(), 4);
    assert_eq!((seq.intrinsics.width, seq.intrinsics.height, seq.depth_units_per_m), (1200, 680, 6553.5));
    let (a, b) = (seq.load(0).unwrap(), seq.load(1).unwrap());
    // traj.txt row 0, first entries.
    let r = a.world_from_camera.rotation.to_rotation_matrix();
    assert!((r[(0, 0)] - 0.906_249_1).abs() < 1e-5 && (a.world_from_camera.translation.vector.x + 0.356_915_9).abs() < 1e-5);
    let (err, n) = reprojection_median_error(&a, &b);
    eprintln!("Replica 1 -> 0: median depth disagreement {:.1} mm over {n} pixels", err * 1000.0);
    assert!(n > 5000 && err < 0.02, "{err} m over {n}");
}

#[test]
fn seven_scenes_and_3dmatch_read_per_frame_poses() {
    let Some(root) = data::data_dir_or_skip("RGB-D readers") else { return };
    let heads = RgbdSequence::open(root.join("rgbd/sevenscenes_heads20")).unwrap();
    assert_eq!((heads.layout, heads.len(), heads.intrinsics.fx, heads.intrinsics.cx), (RgbdLayout::SevenScenes, 20, 585.0, 320.5));
    let f = heads.load(0).unwrap();
    assert!(f.depth_m.iter().all(|d| *d < 60.0), "65535 (invalid) must read as 0, not 65.5 m");
    let (err, n) = reprojection_median_error(&heads.load(0).unwrap(), &heads.load(1).unwrap());
    eprintln!("7-Scenes 1 -> 0: median depth disagreement {:.1} mm over {n} pixels", err * 1000.0);
    assert!(n > 5000 && err < 0.03, "{err} m over {n}");
    let study = RgbdSequence::open(root.join("rgbd/3dmatch_studyroom")).unwrap();
    assert_eq!((study.len(), study.intrinsics.width), (5, 640));
    assert!((study.intrinsics.fx - 570.342_2).abs() < 1e-3);
    let (err, n) = reprojection_median_error(&study.load(0).unwrap(), &study.load(1).unwrap());
    eprintln!("3DMatch 1 -> 0: median depth disagreement {:.1} mm over {n} pixels", err * 1000.0);
    assert!(n > 5000 && err < 0.03, "{err} m over {n}");
}

#[test]
fn unknown_or_damaged_folders_give_errors() {
    let tmp = std::env::temp_dir().join(format!("gsnav-rgbd-{}", std::process::id()));
    std::fs::create_dir_all(tmp.join("depth")).unwrap();
    assert!(RgbdSequence::open(&tmp).is_err(), "no trajectory, no images");
    std::fs::create_dir_all(tmp.join("image")).unwrap();
    std::fs::write(tmp.join("trajectory.log"), "0 0 1\n1 0 0\n").unwrap();
    assert!(RgbdSequence::open(&tmp).is_err(), "truncated pose block");
    std::fs::write(tmp.join("camera-intrinsics.txt"), "585 0 320\n0 585").unwrap();
    assert!(RgbdSequence::open(&tmp).is_err(), "short intrinsics");
    std::fs::remove_dir_all(&tmp).ok();
}

/// A fresh, empty folder for one test (tests run in parallel in one process).
fn fresh_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("gsnav-rgbd-{}-{name}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A 4x2 PNG: 16-bit grey depth (1 m in mm) when `depth`, else 8-bit RGB grey.
fn write_tiny_png(path: &std::path::Path, depth: bool) {
    let mut enc = png::Encoder::new(std::io::BufWriter::new(std::fs::File::create(path).unwrap()), 4, 2);
    let data: Vec<u8> = if depth {
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Sixteen);
        [1000u16; 8].iter().flat_map(|v| v.to_be_bytes()).collect()
    } else {
        enc.set_color(png::ColorType::Rgb);
        vec![128; 4 * 2 * 3]
    };
    let mut w = enc.write_header().unwrap();
    w.write_image_data(&data).unwrap();
    w.finish().unwrap();
}

const IDENTITY_POSE: &str = "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n";

/// 7-Scenes: a frame with colour and depth but no pose file (or no depth) is an error naming the
/// frame, not a frame silently left out of the sequence.
#[test]
fn seven_scenes_frame_without_its_pose_or_depth_is_an_error_naming_it() {
    let dir = fresh_dir("7scenes-missing");
    std::fs::write(dir.join("camera-intrinsics.txt"), "585 0 2\n0 585 1\n0 0 1\n").unwrap();
    for stem in ["frame-000000", "frame-000001"] {
        write_tiny_png(&dir.join(format!("{stem}.color.png")), false);
        write_tiny_png(&dir.join(format!("{stem}.depth.png")), true);
    }
    std::fs::write(dir.join("frame-000000.pose.txt"), IDENTITY_POSE).unwrap();
    let e = RgbdSequence::open(&dir).unwrap_err().to_string();
    assert!(e.contains("frame-000001 has no pose file frame-000001.pose.txt"), "{e}");
    std::fs::write(dir.join("frame-000001.pose.txt"), IDENTITY_POSE).unwrap();
    let seq = RgbdSequence::open(&dir).unwrap();
    assert_eq!((seq.layout, seq.len()), (RgbdLayout::SevenScenes, 2), "with every file present both frames read");
    assert_eq!(seq.load(1).unwrap().depth_m, vec![1.0; 8]);
    std::fs::remove_file(dir.join("frame-000001.depth.png")).unwrap();
    let e = RgbdSequence::open(&dir).unwrap_err().to_string();
    assert!(e.contains("frame-000001 has no depth image frame-000001.depth.png"), "{e}");
    write_tiny_png(&dir.join("frame-000001.depth.png"), true);
    std::fs::write(dir.join("frame-000002.pose.txt"), IDENTITY_POSE).unwrap();
    let e = RgbdSequence::open(&dir).unwrap_err().to_string();
    assert!(e.contains("frame-000002 has no colour image"), "a pose without images: {e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Open3D/ICL: poses pair with frames by position, so a trajectory with more poses than frames
/// (one colour/depth pair missing) is an error, as one with fewer already was.
#[test]
fn open3d_log_with_another_pose_count_than_frames_is_an_error() {
    let dir = fresh_dir("open3d-count");
    std::fs::create_dir_all(dir.join("image")).unwrap();
    std::fs::create_dir_all(dir.join("depth")).unwrap();
    for i in 0..2 {
        write_tiny_png(&dir.join(format!("image/{i:05}.png")), false);
        write_tiny_png(&dir.join(format!("depth/{i:05}.png")), true);
    }
    let log = |n: usize| {
        use std::fmt::Write as _;
        (0..n).fold(String::new(), |mut s, i| {
            let _ = write!(s, "{i} {i} {n}\n{IDENTITY_POSE}");
            s
        })
    };
    for poses in [3, 1] {
        std::fs::write(dir.join("trajectory.log"), log(poses)).unwrap();
        match RgbdSequence::open(&dir) {
            Err(e @ RgbdError::PoseCount { frames: 2, .. }) => {
                assert!(e.to_string().contains("trajectory.log") && e.to_string().contains(&format!("{poses} poses for 2 frames")), "{e}");
            }
            other => panic!("{poses} poses for 2 frames: expected PoseCount, got {other:?}"),
        }
    }
    std::fs::write(dir.join("trajectory.log"), log(2)).unwrap();
    let seq = RgbdSequence::open(&dir).unwrap();
    assert_eq!((seq.layout, seq.len()), (RgbdLayout::Open3dLog, 2));
    std::fs::remove_dir_all(&dir).ok();
}

/// Replica/NICE-SLAM: depth is found by the colour image's frame number, so a gap in the depth
/// images is an error naming the frame rather than each later colour image getting the next depth.
#[test]
fn nice_slam_colour_without_its_numbered_depth_is_an_error() {
    let dir = fresh_dir("niceslam-gap");
    std::fs::create_dir_all(dir.join("results")).unwrap();
    std::fs::write(dir.join("cam_params.json"), r#"{"camera": {"w": 4, "h": 2, "fx": 4.0, "fy": 4.0, "cx": 1.5, "cy": 0.5, "scale": 1000.0}}"#).unwrap();
    std::fs::write(dir.join("traj.txt"), "1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n".repeat(3)).unwrap();
    for (colour, depth) in [(0, 0), (1, 2)] {
        write_tiny_png(&dir.join(format!("results/frame{colour:06}.png")), false);
        write_tiny_png(&dir.join(format!("results/depth{depth:06}.png")), true);
    }
    let e = RgbdSequence::open(&dir).unwrap_err().to_string();
    assert!(e.contains("frame000001") && e.contains("depth000001.png"), "{e}");
    std::fs::rename(dir.join("results/depth000002.png"), dir.join("results/depth000001.png")).unwrap();
    let seq = RgbdSequence::open(&dir).unwrap();
    assert_eq!((seq.layout, seq.len()), (RgbdLayout::NiceSlam, 2));
    // A frame numbered past the trajectory names the frame too.
    write_tiny_png(&dir.join("results/frame000005.png"), false);
    write_tiny_png(&dir.join("results/depth000005.png"), true);
    let e = RgbdSequence::open(&dir).unwrap_err().to_string();
    assert!(e.contains("frame000005") && e.contains("3 poses"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn downsampling_averages_colour_and_valid_depth_and_scales_intrinsics() {
    use gsnav_renderer::camera::Intrinsics;
    // 4x2 image, row-major: two 2x2 blocks. Left block (pixels 0, 1, 4, 5): depths 1, 2, 3 m and one invalid 0.
    let rgb = [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.2, 0.4, 0.6], [0.5, 0.5, 0.5], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.2, 0.4, 0.6], [0.5, 0.5, 0.5]].to_vec();
    let depth_m = vec![1.0, 2.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0];
    let intrinsics = Intrinsics { fx: 4.0, fy: 4.0, cx: 2.0, cy: 1.0, width: 4, height: 2 };
    let o = RgbdObservation { index: 7, rgb, depth_m, intrinsics, world_from_camera: nalgebra::Isometry3::identity() };
    let d = o.downsampled(2);
    assert_eq!((d.intrinsics.width, d.intrinsics.height), (2, 1));
    assert_eq!((d.intrinsics.fx, d.intrinsics.cx, d.intrinsics.cy), (2.0, 1.0, 0.5));
    assert_eq!(d.rgb[0], [0.5, 0.5, 0.5]);
    assert!((d.rgb[1][1] - 0.45).abs() < 1e-6);
    assert_eq!(d.depth_m, vec![2.0, 0.0], "mean of the valid samples; an all-invalid block stays invalid");
    assert_eq!(d.index, 7);
    assert_eq!(o.downsampled(1).rgb, o.rgb);
}
