//! Foxglove's well-known schemas (protobuf, from the `foxglove` crate): what Foxglove, Rerun's
//! MCAP importer and Python's `mcap` readers show without gsnav's code.
//!
//! Frames: `world` is gsnav's (y up, metres); `map` is Foxglove's display root (z up), with
//! a fixed transform `map -> world`; `camera` is the agent's camera (x right, y down, z
//! forward, as Foxglove expects of image frames).

use crate::RecordError;
use crate::encode::ChannelSchema;
use foxglove::Encode;
use foxglove::messages as fm;
use gsnav_core::navigator::{FrontierGroup, FrontierView, NavEvent, PlanningInputs};
use gsnav_core::verify::VerifyView;
use gsnav_renderer::camera::Intrinsics;
use gsnav_renderer::image::{Image, Rgb8, colour_to_rgb8};
use gsnav_renderer::{GaussianSet, sh};
use nalgebra::Isometry3;
use std::sync::Arc;

pub const LOG_TOPIC: &str = "/log";
pub const TF_TOPIC: &str = "/tf";
pub const CALIBRATION_TOPIC: &str = "/camera/calibration";
pub const RGB_TOPIC: &str = "/camera/rgb";
pub const DEPTH_TOPIC: &str = "/camera/depth";
pub const TRAJECTORY_TOPIC: &str = "/scene/trajectory";
pub const FRONTIERS_TOPIC: &str = "/scene/frontiers";
pub const VIRTUAL_CAMERAS_TOPIC: &str = "/scene/virtual_cameras";
pub const SPLATS_TOPIC: &str = "/map/splats";
pub const BEV_TOPIC: &str = "/planning/bev";
pub const COMPOSITE_TOPIC: &str = "/planning/composite";
/// One channel per frontier id: `/planning/fpv/<id>`.
pub const FPV_TOPIC: &str = "/planning/fpv";
pub const VERIFY_TOPIC: &str = "/verify/view";

/// The schema of a Foxglove message type, as the `foxglove` crate publishes it.
#[must_use]
pub fn schema<T: Encode>() -> Arc<ChannelSchema> {
    let s = T::get_schema();
    Arc::new(ChannelSchema {
        name: s.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
        encoding: s.as_ref().map(|s| s.encoding.clone()).unwrap_or_default(),
        data: s.map(|s| s.data.into_owned()).unwrap_or_default(),
        message_encoding: T::get_message_encoding(),
    })
}

fn bytes<T: Encode>(m: &T) -> Vec<u8> {
    let mut buf = Vec::with_capacity(m.encoded_len().unwrap_or(64));
    // Encoding into a Vec cannot run out of room.
    let _ = m.encode(&mut buf);
    buf
}

/// A message's timestamp: its log time (step * 0.1 s plus its order within the step).
#[must_use]
pub fn stamp(step: u32, in_step: u64) -> fm::Timestamp {
    let ns = u64::from(step) * crate::STEP_NS + in_step;
    fm::Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn vec3(v: [f64; 3]) -> fm::Vector3 {
    fm::Vector3 { x: v[0], y: v[1], z: v[2] }
}

fn pose(world_from: &Isometry3<f32>) -> fm::Pose {
    let t = world_from.translation.vector;
    let q = world_from.rotation;
    fm::Pose {
        position: Some(vec3([f64::from(t.x), f64::from(t.y), f64::from(t.z)])),
        orientation: Some(fm::Quaternion { x: f64::from(q.i), y: f64::from(q.j), z: f64::from(q.k), w: f64::from(q.w) }),
    }
}

fn point(p: [f64; 3]) -> fm::Point3 {
    fm::Point3 { x: p[0], y: p[1], z: p[2] }
}

#[allow(clippy::unnecessary_wraps)] // the messages' colour fields are options
fn colour(r: f64, g: f64, b: f64, a: f64) -> Option<fm::Color> {
    Some(fm::Color { r, g, b, a })
}

/// The camera's position in the world (metres).
#[must_use]
pub fn position(world_from_camera: &Isometry3<f32>) -> [f64; 3] {
    let t = world_from_camera.translation.vector;
    [f64::from(t.x), f64::from(t.y), f64::from(t.z)]
}

/// The transforms (`map -> world`, `world -> camera`) and the calibration of one observation.
#[must_use]
pub fn camera(world_from_camera: &Isometry3<f32>, k: &Intrinsics, stamp: fm::Timestamp) -> Vec<(String, Arc<ChannelSchema>, Vec<u8>)> {
    let half = std::f64::consts::FRAC_1_SQRT_2;
    let p = pose(world_from_camera);
    let tf = fm::FrameTransforms {
        transforms: vec![
            // y up -> z up: +90 degrees about x.
            fm::FrameTransform {
                timestamp: Some(stamp),
                parent_frame_id: "map".into(),
                child_frame_id: "world".into(),
                translation: Some(vec3([0.0; 3])),
                rotation: Some(fm::Quaternion { x: half, y: 0.0, z: 0.0, w: half }),
            },
            fm::FrameTransform {
                timestamp: Some(stamp),
                parent_frame_id: "world".into(),
                child_frame_id: "camera".into(),
                translation: p.position,
                rotation: p.orientation,
            },
        ],
    };
    // Foxglove (as ROS) puts pixel centres at integers, gsnav at x + 0.5.
    let (fx, fy, cx, cy) = (f64::from(k.fx), f64::from(k.fy), f64::from(k.cx) - 0.5, f64::from(k.cy) - 0.5);
    let calibration = fm::CameraCalibration {
        timestamp: Some(stamp),
        frame_id: "camera".into(),
        width: k.width,
        height: k.height,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: vec![fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        r: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: vec![fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    };
    vec![(TF_TOPIC.into(), schema::<fm::FrameTransforms>(), bytes(&tf)), (CALIBRATION_TOPIC.into(), schema::<fm::CameraCalibration>(), bytes(&calibration))]
}

/// A CompressedImage (PNG) in the camera frame.
pub fn png_image(image: &Image<Rgb8>, stamp: fm::Timestamp) -> Result<Vec<u8>, RecordError> {
    let data = gsnav_renderer::pixels::rgb8_png(image.width, image.height, image.data.as_flattened())
        .map_err(|message| RecordError::Encode { kind: "png", message })?;
    Ok(bytes(&fm::CompressedImage { timestamp: Some(stamp), frame_id: "camera".into(), data: data.into(), format: "png".into() }))
}

/// Depth as a RawImage, 32FC1 metres (exact).
#[must_use]
pub fn depth_image(depth_m: &Image<f32>, stamp: fm::Timestamp) -> Vec<u8> {
    let data = gsnav_renderer::pixels::to_bytes(&depth_m.data);
    bytes(&fm::RawImage {
        timestamp: Some(stamp),
        frame_id: "camera".into(),
        width: depth_m.width,
        height: depth_m.height,
        encoding: "32FC1".into(),
        step: depth_m.width * 4,
        data: data.into(),
    })
}

/// A verification view as an 8-bit image.
#[must_use]
pub fn verify_view_image(view: &VerifyView) -> Option<Image<Rgb8>> {
    Image::from_vec(view.width, view.height, view.colour.iter().map(|&c| colour_to_rgb8(c)).collect())
}

fn entity(id: String, stamp: fm::Timestamp) -> fm::SceneEntity {
    fm::SceneEntity { timestamp: Some(stamp), frame_id: "world".into(), id, ..fm::SceneEntity::default() }
}

fn scene(entities: Vec<fm::SceneEntity>) -> Vec<u8> {
    bytes(&fm::SceneUpdate { deletions: Vec::new(), entities })
}

/// The agent's path from the previous step to this one: one entity per step, kept (lifetime
/// 0), so the whole trajectory costs one segment a step.
#[must_use]
pub fn trajectory_segment(step: u32, from: [f64; 3], to: [f64; 3], stamp: fm::Timestamp) -> (String, Arc<ChannelSchema>, Vec<u8>) {
    let mut e = entity(format!("trajectory/{step}"), stamp);
    e.lines.push(fm::LinePrimitive {
        r#type: fm::line_primitive::Type::LineStrip as i32,
        thickness: 3.0,
        scale_invariant: true,
        points: vec![point(from), point(to)],
        color: colour(0.1, 0.4, 1.0, 1.0),
        ..fm::LinePrimitive::default()
    });
    (TRAJECTORY_TOPIC.into(), schema::<fm::SceneUpdate>(), scene(vec![e]))
}

fn sphere(p: [f64; 3], size_m: f64, c: Option<fm::Color>) -> fm::SpherePrimitive {
    fm::SpherePrimitive {
        pose: Some(fm::Pose { position: Some(vec3(p)), orientation: Some(fm::Quaternion { w: 1.0, ..fm::Quaternion::default() }) }),
        size: Some(vec3([size_m; 3])),
        color: c,
    }
}

/// The frontier cells and their clusters (with ids where offered) on the floor at `floor_y_m`.
#[must_use]
pub fn frontiers(points_xz_m: &[[f64; 2]], groups: &[FrontierGroup], floor_y_m: f64, stamp: fm::Timestamp) -> (String, Arc<ChannelSchema>, Vec<u8>) {
    let mut cells = entity("frontiers".into(), stamp);
    let y_m = floor_y_m + 0.6;
    cells.spheres = points_xz_m.iter().map(|p| sphere([p[0], floor_y_m, p[1]], 0.06, colour(1.0, 0.55, 0.0, 0.8))).collect();
    let mut clusters = entity("clusters".into(), stamp);
    for g in groups {
        let [x, z] = g.representative_xz_m;
        clusters.spheres.push(sphere([x, floor_y_m, z], 0.25, colour(1.0, 0.1, 0.1, 0.9)));
        if let Some(id) = g.frontier_id {
            clusters.texts.push(fm::TextPrimitive {
                pose: Some(fm::Pose { position: Some(vec3([x, y_m, z])), orientation: None }),
                billboard: true,
                font_size: 18.0,
                scale_invariant: true,
                color: colour(1.0, 1.0, 1.0, 1.0),
                text: format!("F{id}"),
            });
        }
    }
    (FRONTIERS_TOPIC.into(), schema::<fm::SceneUpdate>(), scene(vec![cells, clusters]))
}

/// The virtual cameras (arrows along their viewing directions) and the guidance trajectories
/// of a planning step's frontiers.
#[must_use]
pub fn virtual_cameras(views: &[FrontierView], inputs: &PlanningInputs, stamp: fm::Timestamp) -> (String, Arc<ChannelSchema>, Vec<u8>) {
    let mut cams = entity("virtual_cameras".into(), stamp);
    let mut paths = entity("guidance".into(), stamp);
    let cell = inputs.settings.exploration.cell_size_m;
    let y = f64::from(inputs.feet_y_m) + 0.05;
    for v in views {
        if let Some(vp) = &v.viewpoint {
            // An arrow points along +x of its pose: turn the camera's z (forward) onto x.
            let forward = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::y_axis(), -std::f32::consts::FRAC_PI_2);
            let arrow_pose = Isometry3::from_parts(vp.world_from_camera.translation, vp.world_from_camera.rotation * forward);
            cams.arrows.push(fm::ArrowPrimitive {
                pose: Some(pose(&arrow_pose)),
                shaft_length: 0.4,
                shaft_diameter: 0.04,
                head_length: 0.15,
                head_diameter: 0.1,
                color: colour(0.2, 0.9, 0.3, 1.0),
            });
        }
        let points: Vec<_> = v
            .trajectory_cells
            .iter()
            .map(|&c| {
                let [x, z] = inputs.extent.cell_centre_m(cell, c);
                point([x, y, z])
            })
            .collect();
        if points.len() >= 2 {
            paths.lines.push(fm::LinePrimitive {
                r#type: fm::line_primitive::Type::LineStrip as i32,
                thickness: 2.0,
                scale_invariant: true,
                points,
                color: colour(0.2, 0.9, 0.3, 0.8),
                ..fm::LinePrimitive::default()
            });
        }
    }
    (VIRTUAL_CAMERAS_TOPIC.into(), schema::<fm::SceneUpdate>(), scene(vec![cams, paths]))
}

/// The fields of a splat in [`point_cloud`]: position, display colour (8-bit RGBA), opacity,
/// scales (metres), rotation (w, x, y, z).
const SPLAT_FIELDS: [(&str, u32, fm::packed_element_field::NumericType); 15] = {
    use fm::packed_element_field::NumericType::{Float32 as F, Uint8 as U};
    [
        ("x", 0, F),
        ("y", 4, F),
        ("z", 8, F),
        ("red", 12, U),
        ("green", 13, U),
        ("blue", 14, U),
        ("alpha", 15, U),
        ("opacity", 16, F),
        ("scale_0", 20, F),
        ("scale_1", 24, F),
        ("scale_2", 28, F),
        ("rot_0", 32, F),
        ("rot_1", 36, F),
        ("rot_2", 40, F),
        ("rot_3", 44, F),
    ]
};
const SPLAT_STRIDE: usize = 48;

/// The map as a PointCloud with packed fields (a neutral way to store splats).
#[must_use]
pub fn point_cloud(map: &GaussianSet, stamp: fm::Timestamp) -> Vec<u8> {
    let mut data = Vec::with_capacity(map.len() * SPLAT_STRIDE);
    let k = map.coeffs_per_splat();
    for i in 0..map.len() {
        for v in map.means[i] {
            data.extend_from_slice(&v.to_le_bytes());
        }
        let dc = map.sh.get(i * k).copied().unwrap_or_default();
        let rgb = colour_to_rgb8(dc.map(|c| 0.5 + sh::C0 * c));
        let opacity = map.opacity(i);
        data.extend_from_slice(&rgb);
        data.push((opacity.clamp(0.0, 1.0) * 255.0).round() as u8);
        data.extend_from_slice(&opacity.to_le_bytes());
        for s in map.log_scales[i] {
            data.extend_from_slice(&s.exp().to_le_bytes());
        }
        let q = map.rotations[i];
        let norm = q.iter().map(|v| v * v).sum::<f32>().sqrt();
        for v in q {
            data.extend_from_slice(&(if norm > 0.0 { v / norm } else { v }).to_le_bytes());
        }
    }
    let fields = SPLAT_FIELDS.iter().map(|&(name, offset, t)| fm::PackedElementField { name: name.into(), offset, r#type: t as i32 }).collect();
    bytes(&fm::PointCloud { timestamp: Some(stamp), frame_id: "world".into(), pose: None, point_stride: SPLAT_STRIDE as u32, fields, data: data.into() })
}

/// A human-readable line for every event (Foxglove's Log panel).
#[must_use]
pub fn log_line(event: &NavEvent, stamp: fm::Timestamp) -> Vec<u8> {
    use fm::log::Level;
    let (level, text) = match event {
        NavEvent::DetectorFailed { error, .. } => (Level::Warning, format!("detector failed: {error}")),
        NavEvent::PlannerFailed { error, .. } => (Level::Warning, format!("planner failed: {error}")),
        NavEvent::ViewpointFailed { frontier_id, error, .. } => (Level::Warning, format!("viewpoint of frontier {frontier_id} failed: {error}")),
        NavEvent::Planned { frontiers, answer, .. } => (
            Level::Info,
            format!(
                "planned among {} frontiers: chose {} ({})",
                frontiers.len(),
                answer.chosen_frontier.map_or("none".into(), |f| format!("F{f}")),
                answer.reasoning.chars().take(200).collect::<String>()
            ),
        ),
        NavEvent::Verified { detection, verification, .. } => (
            Level::Info,
            format!("{} re-verified by {}: {}", detection.category, verification.verifier, if verification.confirmed { "confirmed" } else { "rejected" }),
        ),
        NavEvent::Acted { action, cause, .. } => (Level::Info, format!("action {action:?} ({cause:?})")),
        NavEvent::Detected { category, pixels, .. } => (Level::Info, format!("detected {category} ({pixels} px)")),
        other => (Level::Debug, other.kind().to_string()),
    };
    bytes(&fm::Log {
        timestamp: Some(stamp),
        level: level as i32,
        message: format!("step {}: {text}", event.step()),
        name: "gsnav".into(),
        file: String::new(),
        line: 0,
    })
}
