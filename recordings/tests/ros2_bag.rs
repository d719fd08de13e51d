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
    // A ROS 2 bag without cameras says what is missing.
    let dir = data.join("mcap/rosbag2");
    let other = std::fs::read_dir(&dir).unwrap().filter_map(Result::ok).map(|e| e.path()).find(|p| p.extension().is_some_and(|e| e == "mcap")).unwrap();
    let err = read_bag(&std::fs::read(&other).unwrap(), "other", &BagTopics::default()).unwrap_err().to_string();
    assert!(err.contains("no colour image topic"), "{err}");
}
