//! A real ROS 2 bag (`../shared/data/mcap/generated_from_real`: 10 ICL-NUIM frames written by
//! the rosbags and mcap Python packages, JPEG colour, 16UC1 depth, CameraInfo, Odometry, TF)
//! read as RGB-D frames, against the same frames read from the ICL folder by the RGB-D
//! sequence reader: the same depth, the colour within JPEG's error, the same intrinsics, and
//! the same camera motion by odometry and by tf.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_recordings::ros2::{BagTopics, PoseSource, read_bag};

#[test]
fn the_icl_bag_reads_as_the_icl_frames() {
    let Some(data) = gsnav_renderer::data::data_dir_or_skip("the ROS 2 bag reader") else { return };
    let bag = std::fs::read(data.join("mcap/generated_from_real/icl_livingroom1_10frames_ros2.mcap")).unwrap();
    let frames = read_bag(&bag, "icl bag", &BagTopics::default()).unwrap();
    assert_eq!(frames.len(), 10);
    let by_tf = read_bag(&bag, "icl bag", &BagTopics { pose_source: PoseSource::Tf, ..BagTopics::default() }).unwrap();
    let seq = gsnav_sim::rgbd::RgbdSequence::open(data.join("rgbd/icl_livingroom1")).unwrap();
    let first = seq.load(0).unwrap().world_from_camera;
    for (i, f) in frames.iter().enumerate() {
        let o = seq.load(i).unwrap();
        assert_eq!((f.intrinsics.width, f.intrinsics.height), (o.intrinsics.width, o.intrinsics.height));
        assert!((f.intrinsics.fx - o.intrinsics.fx).abs() < 1e-3 && (f.intrinsics.cx - o.intrinsics.cx).abs() < 1e-3, "{:?} {:?}", f.intrinsics, o.intrinsics);
        // Depth: the bag's millimetres against the folder's units, to the millimetre.
        let worst = f.depth_m.iter().zip(&o.depth_m).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(worst <= 1.5e-3, "frame {i}: depth differs by {worst} m");
        // Colour: JPEG against the folder's PNG.
        let mse = f.rgb.iter().zip(&o.rgb).map(|(a, b)| (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f32>() / 3.0).sum::<f32>() / f.rgb.len() as f32;
        let psnr = -10.0 * mse.log10();
        assert!(psnr > 30.0, "frame {i}: colour at {psnr:.1} dB");
        // The motion since the first frame: the bag's poses start at the identity.
        let folder = first.inverse() * o.world_from_camera;
        let t = (f.world_from_camera.translation.vector - folder.translation.vector).norm();
        let r = f.world_from_camera.rotation.angle_to(&folder.rotation);
        assert!(t < 1e-3 && r < 1e-3, "frame {i}: the bag's pose differs from the folder's by {t} m and {r} rad");
        let (a, b) = (f.world_from_camera, by_tf[i].world_from_camera);
        assert!((a.translation.vector - b.translation.vector).norm() < 1e-6 && a.rotation.angle_to(&b.rotation) < 1e-6, "frame {i}: odom and tf differ");
    }
    // Every rosbag2 test bag (strings, logs, arrays, services, a wrong encoding) has no camera:
    // each says what it lacks, none panics.
    let mut n = 0;
    for p in
        std::fs::read_dir(data.join("mcap/rosbag2")).unwrap().filter_map(Result::ok).map(|e| e.path()).filter(|p| p.extension().is_some_and(|e| e == "mcap"))
    {
        let err = read_bag(&std::fs::read(&p).unwrap(), "bag", &BagTopics::default()).unwrap_err().to_string();
        assert!(err.contains("no colour image topic") || err.contains("no depth") || err.contains("MCAP"), "{}: {err}", p.display());
        n += 1;
    }
    assert!(n >= 10, "{n} bags");
}

/// A map built from the bag's even frames, rendered at the odd frames' poses (frames it never
/// saw), against those frames' colour: the PSNR of held-out views.
#[test]
fn the_bag_map_renders_the_frames_it_did_not_see() {
    let Some(data) = gsnav_renderer::data::data_dir_or_skip("the ROS 2 bag map") else { return };
    let bag = std::fs::read(data.join("mcap/generated_from_real/icl_livingroom1_10frames_ros2.mcap")).unwrap();
    let frames = read_bag(&bag, "icl bag", &BagTopics::default()).unwrap();
    let config = gsnav_core::mapping::MappingConfig { stride: 2, ..gsnav_core::mapping::MappingConfig::default() };
    let mut map = gsnav_core::mapping::GaussianMap::new(config).unwrap();
    let down = |f: &gsnav_recordings::ros2::BagFrame| {
        gsnav_sim::rgbd::RgbdObservation {
            index: 0,
            rgb: f.rgb.clone(),
            depth_m: f.depth_m.clone(),
            intrinsics: f.intrinsics,
            world_from_camera: f.world_from_camera,
        }
        .downsampled(4)
    };
    for f in frames.iter().step_by(2) {
        let o = down(f);
        map.insert(gsnav_core::mapping::RgbdFrame {
            rgb: o.rgb,
            depth_m: o.depth_m,
            semantic: None,
            intrinsics: o.intrinsics,
            world_from_camera: o.world_from_camera,
        })
        .unwrap();
    }
    let mut psnrs = Vec::new();
    for f in frames.iter().skip(1).step_by(2) {
        let o = down(f);
        let cam = gsnav_renderer::Camera::Pinhole(gsnav_renderer::camera::PinholeCamera { world_from_camera: o.world_from_camera, intrinsics: o.intrinsics });
        let r = gsnav_renderer::raster::render(&map.gaussians, &cam, &gsnav_renderer::raster::RenderOptions::default()).unwrap();
        let mse = r.colour.iter().zip(&o.rgb).map(|(a, b)| (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f32>() / 3.0).sum::<f32>() / o.rgb.len() as f32;
        psnrs.push(-10.0 * mse.log10());
    }
    eprintln!("held-out PSNR of the bag's odd frames: {psnrs:.1?} dB");
    assert!(psnrs.iter().all(|&p| p > 18.0), "{psnrs:?}");
}
