//! ROS 2 bags in MCAP (profile `ros2`, CDR messages) as an RGB-D stream: the camera's colour
//! (`sensor_msgs/Image` rgb8 / bgr8, or `CompressedImage` JPEG / PNG), depth (`Image` 16UC1
//! millimetres or 32FC1 metres), `CameraInfo`, and the camera's pose from `nav_msgs/Odometry`
//! or `tf2_msgs/TFMessage` (`/tf` with `/tf_static`), matched by time into the frames the
//! mapping takes, as the RGB-D sequence readers give them.

mod cdr;

use crate::RecordError;
use cdr::Cdr;
use gsnav_renderer::camera::Intrinsics;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use std::collections::BTreeMap;

/// Where the camera's pose comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PoseSource {
    /// `nav_msgs/Odometry` (its child frame, then `/tf_static` to the image's frame).
    #[default]
    Odom,
    /// `/tf` and `/tf_static`, from the root of the image frame's tree.
    Tf,
}

/// Which topics to read; `None`: the first of the right type.
#[derive(Clone, Debug, Default)]
pub struct BagTopics {
    pub rgb: Option<String>,
    pub depth: Option<String>,
    pub camera_info: Option<String>,
    pub odom: Option<String>,
    pub pose_source: PoseSource,
    /// Colour and pose within this of a depth image's stamp match it (nanoseconds).
    pub tolerance_ns: u64,
}

/// One RGB-D frame of a bag.
#[derive(Clone, Debug, PartialEq)]
pub struct BagFrame {
    pub stamp_ns: u64,
    /// Colour in [0, 1], row-major.
    pub rgb: Vec<[f32; 3]>,
    /// Depth in metres; 0 = no measurement.
    pub depth_m: Vec<f32>,
    pub intrinsics: Intrinsics,
    pub world_from_camera: Isometry3<f32>,
}

struct Stamped<T> {
    stamp_ns: u64,
    frame_id: String,
    value: T,
}

/// A rigid transform `parent_from_child` at a time.
#[derive(Clone, Debug)]
struct Tf {
    parent: String,
    child: String,
    stamp_ns: u64,
    parent_from_child: Isometry3<f64>,
}

fn bad(path: &str, topic: &str, why: impl std::fmt::Display) -> RecordError {
    RecordError::Decode { path: path.to_string(), index: 0, topic: topic.to_string(), message: why.to_string() }
}

fn header(c: &mut Cdr<'_>) -> Result<(u64, String), String> {
    let sec = c.i32()?;
    let nsec = c.u32()?;
    let stamp = (i64::from(sec) * 1_000_000_000 + i64::from(nsec)).max(0) as u64;
    Ok((stamp, c.string()?))
}

fn pose(c: &mut Cdr<'_>) -> Result<Isometry3<f64>, String> {
    let (x, y, z) = (c.f64()?, c.f64()?, c.f64()?);
    let (qx, qy, qz, qw) = (c.f64()?, c.f64()?, c.f64()?, c.f64()?);
    let q = Quaternion::new(qw, qx, qy, qz);
    if !(q.norm() > 1e-9) || ![x, y, z].iter().all(|v| v.is_finite()) {
        return Err("a pose with a zero quaternion or a non-finite position".into());
    }
    Ok(Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_quaternion(q)))
}

/// An image as decoded: stamp, frame, width, height, pixels.
type Decoded<P> = (u64, String, u32, u32, Vec<P>);

/// Colour from `sensor_msgs/Image` (rgb8, bgr8, rgba8, bgra8, mono8).
fn raw_colour(c: &mut Cdr<'_>) -> Result<Decoded<[f32; 3]>, String> {
    let (stamp, frame) = header(c)?;
    let (h, w) = (c.u32()?, c.u32()?);
    let encoding = c.string()?;
    let _big = c.u8()?;
    let step = c.u32()? as usize;
    let data = c.bytes()?;
    let (channels, order): (usize, [usize; 3]) = match encoding.as_str() {
        "rgb8" => (3, [0, 1, 2]),
        "bgr8" => (3, [2, 1, 0]),
        "rgba8" => (4, [0, 1, 2]),
        "bgra8" => (4, [2, 1, 0]),
        "mono8" => (1, [0, 0, 0]),
        other => return Err(format!("colour encoding '{other}' is not one of rgb8, bgr8, rgba8, bgra8, mono8")),
    };
    if step < w as usize * channels || data.len() < step * h as usize {
        return Err(format!("a {w}x{h} {encoding} image with step {step} and {} bytes", data.len()));
    }
    let mut rgb = Vec::with_capacity((w * h) as usize);
    for y in 0..h as usize {
        for x in 0..w as usize {
            let p = y * step + x * channels;
            rgb.push(order.map(|o| f32::from(data[p + o]) / 255.0));
        }
    }
    Ok((stamp, frame, w, h, rgb))
}

/// Colour from `sensor_msgs/CompressedImage` (JPEG or PNG).
fn compressed_colour(c: &mut Cdr<'_>) -> Result<Decoded<[f32; 3]>, String> {
    let (stamp, frame) = header(c)?;
    let format = c.string()?;
    let data = c.bytes()?;
    if data.starts_with(&[0x89, b'P', b'N', b'G']) {
        let (w, h, bytes) = gsnav_renderer::pixels::rgb8_from_png(data)?;
        return Ok((stamp, frame, w, h, bytes.chunks_exact(3).map(|p| [p[0], p[1], p[2]].map(|v| f32::from(v) / 255.0)).collect()));
    }
    let mut d = jpeg_decoder::Decoder::new(data);
    let pixels = d.decode().map_err(|e| format!("a CompressedImage ('{format}') that is neither PNG nor readable JPEG: {e}"))?;
    let info = d.info().ok_or("a JPEG without a header")?;
    let (w, h) = (u32::from(info.width), u32::from(info.height));
    let rgb: Vec<[f32; 3]> = match info.pixel_format {
        jpeg_decoder::PixelFormat::RGB24 => pixels.chunks_exact(3).map(|p| [p[0], p[1], p[2]].map(|v| f32::from(v) / 255.0)).collect(),
        jpeg_decoder::PixelFormat::L8 => pixels.iter().map(|&v| [f32::from(v) / 255.0; 3]).collect(),
        other => return Err(format!("a {other:?} JPEG (gsnav reads RGB and grey)")),
    };
    Ok((stamp, frame, w, h, rgb))
}

/// Depth from `sensor_msgs/Image` (16UC1 millimetres, 32FC1 metres).
fn depth(c: &mut Cdr<'_>) -> Result<Decoded<f32>, String> {
    let (stamp, frame) = header(c)?;
    let (h, w) = (c.u32()?, c.u32()?);
    let encoding = c.string()?;
    let big = c.u8()? != 0;
    let step = c.u32()? as usize;
    let data = c.bytes()?;
    let bytes = match encoding.as_str() {
        "16UC1" | "mono16" => 2,
        "32FC1" => 4,
        other => return Err(format!("depth encoding '{other}' is not 16UC1 or 32FC1")),
    };
    if step < w as usize * bytes || data.len() < step * h as usize {
        return Err(format!("a {w}x{h} {encoding} image with step {step} and {} bytes", data.len()));
    }
    let mut out = Vec::with_capacity((w * h) as usize);
    for y in 0..h as usize {
        for x in 0..w as usize {
            let p = y * step + x * bytes;
            let v = if bytes == 2 {
                let b = [data[p], data[p + 1]];
                f32::from(if big { u16::from_be_bytes(b) } else { u16::from_le_bytes(b) }) / 1000.0
            } else {
                let b = [data[p], data[p + 1], data[p + 2], data[p + 3]];
                if big { f32::from_be_bytes(b) } else { f32::from_le_bytes(b) }
            };
            out.push(if v.is_finite() && v > 0.0 { v } else { 0.0 });
        }
    }
    Ok((stamp, frame, w, h, out))
}

fn camera_info(c: &mut Cdr<'_>) -> Result<(u64, String, Intrinsics), String> {
    let (stamp, frame) = header(c)?;
    let (h, w) = (c.u32()?, c.u32()?);
    let _model = c.string()?;
    let n = c.u32()? as usize;
    for _ in 0..n {
        c.f64()?;
    }
    let mut k = [0.0; 9];
    for v in &mut k {
        *v = c.f64()?;
    }
    if !(k[0] > 0.0 && k[4] > 0.0) {
        return Err(format!("CameraInfo with focal lengths {} and {}", k[0], k[4]));
    }
    // ROS puts pixel centres at integers, gsnav at x + 0.5: its principal point is half a
    // pixel further.
    Ok((stamp, frame, Intrinsics { fx: k[0] as f32, fy: k[4] as f32, cx: (k[2] + 0.5) as f32, cy: (k[5] + 0.5) as f32, width: w, height: h }))
}

fn odometry(c: &mut Cdr<'_>) -> Result<Tf, String> {
    let (stamp_ns, parent) = header(c)?;
    let child = c.string()?;
    Ok(Tf { parent, child, stamp_ns, parent_from_child: pose(c)? })
}

fn tf_message(c: &mut Cdr<'_>) -> Result<Vec<Tf>, String> {
    let n = c.u32()? as usize;
    let mut out = Vec::with_capacity(n.min(1024));
    for _ in 0..n {
        let (stamp_ns, parent) = header(c)?;
        let child = c.string()?;
        out.push(Tf { parent, child, stamp_ns, parent_from_child: pose(c)? });
    }
    Ok(out)
}

/// The transforms by child frame, each kept in time order.
#[derive(Default)]
struct TfTree {
    dynamic: BTreeMap<String, Vec<Tf>>,
    fixed: BTreeMap<String, Tf>,
}

impl TfTree {
    /// The transform into `child` from its parent nearest to `t`, and the parent.
    fn parent_of(&self, child: &str, t: u64) -> Option<&Tf> {
        if let Some(tf) = self.fixed.get(child) {
            return Some(tf);
        }
        let list = self.dynamic.get(child)?;
        list.iter().min_by_key(|tf| tf.stamp_ns.abs_diff(t))
    }

    /// `ancestor_from_frame` walking up from `frame` until `stop(frame)` (or the root).
    fn up_from(&self, frame: &str, t: u64, stop: impl Fn(&str) -> bool) -> (String, Isometry3<f64>) {
        let (mut f, mut acc) = (frame.to_string(), Isometry3::identity());
        for _ in 0..64 {
            if stop(&f) {
                break;
            }
            let Some(tf) = self.parent_of(&f, t) else { break };
            acc = tf.parent_from_child * acc;
            f.clone_from(&tf.parent);
        }
        (f, acc)
    }
}

/// Reads a bag's RGB-D frames: one per depth image with a colour image and a pose within the
/// tolerance of its stamp.
pub fn read_bag(bytes: &[u8], name: &str, topics: &BagTopics) -> Result<Vec<BagFrame>, RecordError> {
    let summary = crate::summarize_mcap(bytes, name)?;
    let pick = |wanted: &Option<String>, types: &[&str]| -> Option<String> {
        wanted.clone().or_else(|| summary.channels.iter().find(|c| types.contains(&c.schema.as_str())).map(|c| c.topic.clone()))
    };
    let by_topic = |t: &str| summary.channels.iter().find(|c| c.topic == t).map(|c| c.schema.clone());
    let need =
        |what: &str, t: Option<String>| t.ok_or_else(|| RecordError::NotGsnav { path: name.into(), why: format!("no {what} topic (give it with its flag)") });
    let rgb_topic = need("colour image", pick(&topics.rgb, &["sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/Image"]).filter(|t| !t.contains("depth")))?;
    let depth_topic = need(
        "depth image",
        topics
            .depth
            .clone()
            .or_else(|| summary.channels.iter().find(|c| c.schema == "sensor_msgs/msg/Image" && c.topic.contains("depth")).map(|c| c.topic.clone())),
    )?;
    let info_topic = need("CameraInfo", pick(&topics.camera_info, &["sensor_msgs/msg/CameraInfo"]))?;
    let odom_topic = pick(&topics.odom, &["nav_msgs/msg/Odometry"]);
    let rgb_compressed = by_topic(&rgb_topic).is_some_and(|s| s.ends_with("CompressedImage"));
    let (mut colours, mut depths, mut infos, mut odoms) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut tree = TfTree::default();
    for m in mcap::MessageStream::new(bytes).map_err(|e| RecordError::NotGsnav { path: name.into(), why: e.to_string() })? {
        let m = m.map_err(|e| RecordError::Damaged { path: name.into(), why: e.to_string() })?;
        let topic = m.channel.topic.as_str();
        let mut c = Cdr::new(&m.data).map_err(|e| bad(name, topic, e))?;
        if topic == rgb_topic {
            let (stamp_ns, frame_id, w, h, rgb) =
                if rgb_compressed { compressed_colour(&mut c) } else { raw_colour(&mut c) }.map_err(|e| bad(name, topic, e))?;
            colours.push(Stamped { stamp_ns, frame_id, value: (w, h, rgb) });
        } else if topic == depth_topic {
            let (stamp_ns, frame_id, w, h, d) = depth(&mut c).map_err(|e| bad(name, topic, e))?;
            depths.push(Stamped { stamp_ns, frame_id, value: (w, h, d) });
        } else if topic == info_topic {
            let (stamp_ns, frame_id, k) = camera_info(&mut c).map_err(|e| bad(name, topic, e))?;
            infos.push(Stamped { stamp_ns, frame_id, value: k });
        } else if Some(topic) == odom_topic.as_deref() {
            odoms.push(odometry(&mut c).map_err(|e| bad(name, topic, e))?);
        } else if topic == "/tf" || topic == "/tf_static" {
            for tf in tf_message(&mut c).map_err(|e| bad(name, topic, e))? {
                if topic == "/tf_static" {
                    tree.fixed.insert(tf.child.clone(), tf);
                } else {
                    tree.dynamic.entry(tf.child.clone()).or_default().push(tf);
                }
            }
        }
    }
    let tolerance = if topics.tolerance_ns == 0 { 20_000_000 } else { topics.tolerance_ns };
    let mut frames = Vec::new();
    for d in &depths {
        let (w, h, depth_m) = &d.value;
        let Some(colour) = colours.iter().filter(|c| c.stamp_ns.abs_diff(d.stamp_ns) <= tolerance).min_by_key(|c| c.stamp_ns.abs_diff(d.stamp_ns)) else {
            continue;
        };
        let (cw, ch, rgb) = &colour.value;
        if (cw, ch) != (w, h) {
            return Err(bad(name, &rgb_topic, format!("a {cw}x{ch} colour image for a {w}x{h} depth image (register the depth to the colour camera)")));
        }
        let Some(info) = infos.iter().min_by_key(|i| i.stamp_ns.abs_diff(d.stamp_ns)) else { continue };
        let k = Intrinsics { width: *w, height: *h, ..info.value };
        let camera_frame = if d.frame_id.is_empty() { info.frame_id.clone() } else { d.frame_id.clone() };
        let world_from_camera = match topics.pose_source {
            PoseSource::Odom => {
                let Some(o) = odoms.iter().filter(|o| o.stamp_ns.abs_diff(d.stamp_ns) <= tolerance).min_by_key(|o| o.stamp_ns.abs_diff(d.stamp_ns)) else {
                    continue;
                };
                // The odometry's child frame down to the camera's optical frame, by the tf tree.
                let (top, child_from_camera) = tree.up_from(&camera_frame, d.stamp_ns, |f| f == o.child);
                if top != o.child {
                    return Err(bad(name, "/tf_static", format!("no transform from the odometry's frame {} to the camera's {camera_frame}", o.child)));
                }
                o.parent_from_child * child_from_camera
            }
            PoseSource::Tf => {
                if !tree.dynamic.values().flatten().any(|tf| tf.stamp_ns.abs_diff(d.stamp_ns) <= tolerance) {
                    continue;
                }
                tree.up_from(&camera_frame, d.stamp_ns, |_| false).1
            }
        };
        frames.push(BagFrame {
            stamp_ns: d.stamp_ns,
            rgb: rgb.clone(),
            depth_m: depth_m.clone(),
            intrinsics: k,
            world_from_camera: nalgebra::convert(world_from_camera),
        });
    }
    if frames.is_empty() {
        return Err(RecordError::NotGsnav {
            path: name.into(),
            why: format!(
                "no frame: {} depth, {} colour, {} CameraInfo and {} odometry messages matched within {} ms",
                depths.len(),
                colours.len(),
                infos.len(),
                odoms.len(),
                tolerance / 1_000_000
            ),
        });
    }
    Ok(frames)
}
