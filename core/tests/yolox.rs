//! YOLOX-nano through tract on real images (feature `onnx`). Expected scores are onnxruntime's on
//! the same model (REFERENCE sec. 6): Habitat's colour render of the van Gogh room
//! (`habitat/gt_data/van-gogh-room-color_sensor.npy`) chair 0.88 / bed 0.79; COCO val image 139
//! tv 0.90 / chair 0.67. The grey ambient-occlusion render `habitat/van-gogh-room.hbao.color.png`
//! (the same room without colour) gives chairs (0.73, 0.51) but no bed above 0.1: shading alone
//! is not enough for YOLOX-nano's bed class.

#![cfg(feature = "onnx")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_core::detect::{Detection, Detector, DetectorInput};
use gsnav_core::yolox::{YoloxConfig, YoloxDetector};
use gsnav_renderer::data::data_dir_or_skip;
use std::path::Path;

fn load_png(path: &Path) -> (u32, u32, Vec<[u8; 3]>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let ch = info.color_type.samples();
    assert_eq!(info.bit_depth, png::BitDepth::Eight);
    let rgb = buf[..info.buffer_size()].chunks_exact(ch).map(|p| [p[0], p[1], p[2]]).collect();
    (info.width, info.height, rgb)
}

fn load_jpeg(path: &Path) -> (u32, u32, Vec<[u8; 3]>) {
    let mut d = jpeg_decoder::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let px = d.decode().unwrap();
    let info = d.info().unwrap();
    assert_eq!(info.pixel_format, jpeg_decoder::PixelFormat::RGB24);
    (u32::from(info.width), u32::from(info.height), px.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect())
}

fn best(dets: &[Detection], category: &str) -> Option<f32> {
    dets.iter().filter(|d| d.category == category).map(|d| d.score).reduce(f32::max)
}

/// An RGBA u8 `.npy` (habitat-sim's colour sensor) as RGB.
fn load_rgba_npy(path: &Path) -> (u32, u32, Vec<[u8; 3]>) {
    let a = gsnav_core::npy::load_npy(path).unwrap();
    let [h, w, 4] = a.shape[..] else { panic!("{:?}", a.shape) };
    let gsnav_core::npy::NpyData::U8(v) = a.data else { panic!("expected uint8") };
    (w as u32, h as u32, v.chunks_exact(4).map(|p| [p[0], p[1], p[2]]).collect())
}

#[test]
fn yolox_finds_the_chair_and_the_bed_in_the_van_gogh_room() {
    let Some(data) = data_dir_or_skip("yolox on van-gogh-room") else { return };
    let mut det = YoloxDetector::load(&data.join("models/yolox_nano"), YoloxConfig::default()).unwrap();
    let (w, h, rgb) = load_rgba_npy(&data.join("habitat/gt_data/van-gogh-room-color_sensor.npy"));
    let dets = det.run(w, h, &rgb).unwrap();
    for d in &dets {
        eprintln!("colour render: {} {:.3} {:?}", d.category, d.score, d.bbox);
    }
    let chair = best(&dets, "chair").expect("a chair");
    let bed = best(&dets, "bed").expect("a bed");
    assert!((chair - 0.88).abs() < 0.03, "chair {chair}");
    assert!((bed - 0.79).abs() < 0.03, "bed {bed}");
    // The bed's box covers the bed (right half, lower half of the 640x480 image).
    let bed_box = dets.iter().find(|d| d.category == "bed").unwrap().bbox;
    assert!(bed_box[0] > 200 && bed_box[2] > 560 && bed_box[1] > 240, "{bed_box:?}");
    // Through the Detector trait with targets: only those categories come back.
    let input = DetectorInput { width: w, height: h, rgb: &rgb, semantic: None };
    let only = det.detect(&input, &["bed".to_string()]);
    assert!(!only.is_empty() && only.iter().all(|d| d.category == "bed"));
    assert!(dets.iter().all(|d| d.bbox[2] <= w && d.bbox[3] <= h && d.bbox[0] < d.bbox[2] && d.bbox[1] < d.bbox[3]));
    // The grey ambient-occlusion render of the same room: the chairs, no bed.
    let (w, h, rgb) = load_png(&data.join("habitat/van-gogh-room.hbao.color.png"));
    let dets = det.run(w, h, &rgb).unwrap();
    for d in &dets {
        eprintln!("hbao render: {} {:.3} {:?}", d.category, d.score, d.bbox);
    }
    assert!(best(&dets, "chair").is_some_and(|s| s > 0.6), "{dets:?}");
    assert_eq!(best(&dets, "bed"), None);
}

#[test]
fn yolox_on_a_coco_image_and_bad_input() {
    let Some(data) = data_dir_or_skip("yolox on COCO 139") else { return };
    let det = YoloxDetector::load(&data.join("models/yolox_nano"), YoloxConfig::default()).unwrap();
    let (w, h, rgb) = load_jpeg(&data.join("models/yolox_nano/000000000139.jpg"));
    let dets = det.run(w, h, &rgb).unwrap();
    let tv = best(&dets, "tv_monitor").expect("a tv");
    let chair = best(&dets, "chair").expect("a chair");
    assert!((tv - 0.90).abs() < 0.05, "tv {tv}");
    assert!((chair - 0.67).abs() < 0.07, "chair {chair}");
    // A wrong pixel count and a missing model are errors, not panics.
    assert!(det.run(w, h, &rgb[1..]).is_err());
    assert!(YoloxDetector::load(Path::new("/nonexistent"), YoloxConfig::default()).is_err());
}
