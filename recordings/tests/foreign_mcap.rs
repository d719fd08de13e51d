//! Every MCAP file of the shared data (ROS 2 bags from rosbag2's tests, one made from a real
//! RGB-D sequence, the mcap crate's own samples) is summarised with its channels or refused
//! with a clear error: none is taken for a gsnav recording, none panics the reader.

#![allow(clippy::unwrap_used, clippy::expect_used)]

#[test]
fn the_shared_mcap_files_list_their_channels() {
    let Some(data) = gsnav_renderer::data::data_dir_or_skip("the shared MCAP files") else { return };
    let mut files = Vec::new();
    for sub in ["rosbag2", "generated_from_real", "mcap_crate_0.26.0"] {
        for e in std::fs::read_dir(data.join("mcap").join(sub)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "mcap") {
                files.push(p);
            }
        }
    }
    assert!(files.len() >= 10, "{} MCAP files", files.len());
    let mut listed = 0;
    for p in &files {
        let bytes = std::fs::read(p).unwrap();
        let name = p.display().to_string();
        match gsnav_recordings::Recording::from_bytes(&bytes, &name) {
            Err(gsnav_recordings::RecordError::NotGsnav { why, .. }) => assert!(!why.is_empty()),
            Err(e) => panic!("{name}: {e}"),
            Ok(_) => panic!("{name} is taken for a gsnav recording"),
        }
        match gsnav_recordings::summarize_mcap(&bytes, &name) {
            Ok(s) => {
                listed += 1;
                assert!(s.channels.iter().all(|c| !c.topic.is_empty() && c.messages > 0), "{name}: {s:?}");
                eprintln!("{}: {} channels ({}), {:?}", p.file_name().unwrap().to_string_lossy(), s.channels.len(), s.profile, s.cut);
            }
            Err(e) => assert!(e.to_string().contains("not an MCAP file"), "{name}: {e}"),
        }
    }
    let ros2 =
        gsnav_recordings::summarize_mcap(&std::fs::read(data.join("mcap/generated_from_real/icl_livingroom1_10frames_ros2.mcap")).unwrap(), "icl").unwrap();
    assert_eq!(ros2.profile, "ros2");
    assert!(ros2.channels.iter().any(|c| c.message_encoding == "cdr"), "{ros2:?}");
    assert!(listed >= files.len() - 2, "{listed} of {} listed", files.len());
}
