//! Readers for the real RGB-D sequence folders in shared/data/rgbd: frame counts, intrinsics,
//! depth scales, and a geometric check of the poses (camera-to-world) and intrinsics: frame b's
//! depth, back-projected and moved into frame a's camera, must match frame a's own depth.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_renderer::data;
use gsnav_sim::rgbd::{RgbdLayout, RgbdObservation, RgbdSequence};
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
