//! Turns the navigator's events into a recording's messages: gsnav's own JSON channels (every
//! event exactly, map keyframes) and Foxglove's well-known schemas for other tools (camera,
//! transforms, scene entities, planning images, the map as a point cloud, log lines).
//!
//! One [`MessageEncoder`] feeds both the MCAP writer and a live server, so a file and a live
//! view carry the same channels.

use crate::fox;
use crate::{KEYFRAME_TOPIC, RecordError, STEP_NS, event_topic};
use gsnav_core::navigator::seam::{exploration_map, planning_bev};
use gsnav_core::navigator::{EVENT_SCHEMA_VERSION, NavEvent, PlanningInputs, VersionedEvent};
use gsnav_renderer::GaussianSet;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Which images a recording keeps (`--record-images`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImageMode {
    /// No camera images; the app also turns the navigator's planning images off.
    None,
    /// The camera's RGB (`/camera/rgb`) and the planning images (FPVs, BEV, composite,
    /// verification views).
    #[default]
    Rgb,
    /// Also depth (`/camera/depth`), and the whole observation (semantics too) in `Observed`.
    All,
}

impl std::str::FromStr for ImageMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "none" => Ok(Self::None),
            "rgb" => Ok(Self::Rgb),
            "all" => Ok(Self::All),
            other => Err(format!("--record-images: '{other}' is none of none, rgb, all")),
        }
    }
}

/// A channel's schema and encodings.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelSchema {
    pub name: String,
    /// `jsonschema` or `protobuf`.
    pub encoding: String,
    pub data: Vec<u8>,
    /// `json` or `protobuf`.
    pub message_encoding: String,
}

/// One message of a recording.
#[derive(Clone, Debug)]
pub struct Message {
    pub topic: String,
    pub schema: Arc<ChannelSchema>,
    pub log_time_ns: u64,
    pub data: Vec<u8>,
}

/// The JSON schema of a gsnav channel: a title, the event schema's version and the top-level
/// fields, enough for a generic reader to know what it holds.
#[must_use]
pub fn gsnav_schema(name: &str, title: &str) -> Arc<ChannelSchema> {
    let data = serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "description": "gsnav JSON; images and float arrays are base64 of little-endian bytes with their pixel type named (gsnav_renderer::pixels)",
        "x-gsnav-event-schema": EVENT_SCHEMA_VERSION,
    })
    .to_string()
    .into_bytes();
    Arc::new(ChannelSchema { name: name.to_string(), encoding: "jsonschema".into(), data, message_encoding: "json".into() })
}

/// A keyframe message: the map after step `step`'s update.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Keyframe {
    pub step: u32,
    pub map: GaussianSet,
}

/// Encodes events into messages, keeping what the projections need across events: the map
/// (from the deltas, for keyframes and the BEV), the last planning inputs, the last pose.
#[derive(Debug)]
pub struct MessageEncoder {
    images: ImageMode,
    keyframe_every: u32,
    map: GaussianSet,
    inputs: Option<Box<PlanningInputs>>,
    last_position: Option<[f64; 3]>,
    step: u32,
    in_step: u64,
    event_schemas: std::collections::HashMap<&'static str, Arc<ChannelSchema>>,
    keyframe_schema: Arc<ChannelSchema>,
}

impl MessageEncoder {
    #[must_use]
    pub fn new(images: ImageMode, keyframe_every: u32) -> Self {
        let event_schemas =
            NavEvent::KINDS.iter().map(|&k| (k, gsnav_schema(&format!("gsnav.{k}"), &format!("gsnav navigator event {k} ({{schema, event}})")))).collect();
        Self {
            images,
            keyframe_every: keyframe_every.max(1),
            map: GaussianSet::with_sh_degree(0),
            inputs: None,
            last_position: None,
            step: 0,
            in_step: 1,
            event_schemas,
            keyframe_schema: gsnav_schema("gsnav.MapKeyframe", "gsnav Gaussian map keyframe (the map after the step's update)"),
        }
    }

    /// The step of the last event encoded.
    #[must_use]
    pub fn step(&self) -> u32 {
        self.step
    }

    /// Whether `event` starts a new step (the writer closes the previous step's chunk first).
    #[must_use]
    pub fn starts_step(&self, event: &NavEvent) -> bool {
        event.step() != self.step
    }

    fn next_time(&mut self) -> u64 {
        let t = u64::from(self.step) * STEP_NS + self.in_step;
        self.in_step += 1;
        t
    }

    fn push(&mut self, out: &mut Vec<Message>, topic: String, schema: Arc<ChannelSchema>, data: Vec<u8>) {
        let log_time_ns = self.next_time();
        out.push(Message { topic, schema, log_time_ns, data });
    }

    /// The messages of one event, in order: gsnav's JSON first, then the Foxglove projections.
    pub fn encode(&mut self, event: &NavEvent) -> Result<Vec<Message>, RecordError> {
        if event.step() != self.step {
            self.step = event.step();
            self.in_step = 0;
        }
        let kind = event.kind();
        let mut out = Vec::new();
        let stored = self.stored(event);
        let text = serde_json::to_vec(&VersionedEvent::new(stored.unwrap_or_else(|| event.clone())))
            .map_err(|e| RecordError::Encode { kind, message: e.to_string() })?;
        self.push(&mut out, event_topic(kind), Arc::clone(&self.event_schemas[kind]), text);
        let stamp = fox::stamp(self.step, self.in_step);
        let log = fox::log_line(event, stamp);
        self.push(&mut out, fox::LOG_TOPIC.into(), fox::schema::<foxglove::messages::Log>(), log);
        match event {
            NavEvent::Observed { world_from_camera, intrinsics, observation, .. } => {
                let position = fox::position(world_from_camera);
                for (topic, schema, data) in fox::camera(world_from_camera, intrinsics, stamp) {
                    self.push(&mut out, topic, schema, data);
                }
                if let Some(from) = self.last_position.replace(position) {
                    let (topic, schema, data) = fox::trajectory_segment(self.step, from, position, stamp);
                    self.push(&mut out, topic, schema, data);
                }
                if let Some(obs) = observation.as_deref().filter(|_| self.images != ImageMode::None) {
                    self.push(&mut out, fox::RGB_TOPIC.into(), fox::schema::<foxglove::messages::CompressedImage>(), fox::png_image(&obs.rgb, stamp)?);
                    if self.images == ImageMode::All {
                        self.push(&mut out, fox::DEPTH_TOPIC.into(), fox::schema::<foxglove::messages::RawImage>(), fox::depth_image(&obs.depth_m, stamp));
                    }
                }
            }
            NavEvent::MapUpdated { delta, .. } => {
                delta.apply(&mut self.map)?;
                if self.step.is_multiple_of(self.keyframe_every) {
                    let text = serde_json::to_vec(&Keyframe { step: self.step, map: self.map.clone() })
                        .map_err(|e| RecordError::Encode { kind: "keyframe", message: e.to_string() })?;
                    let schema = Arc::clone(&self.keyframe_schema);
                    self.push(&mut out, KEYFRAME_TOPIC.into(), schema, text);
                    self.push(&mut out, fox::SPLATS_TOPIC.into(), fox::schema::<foxglove::messages::PointCloud>(), fox::point_cloud(&self.map, stamp));
                }
            }
            NavEvent::Frontiers { points_xz_m, groups, .. } => {
                let floor_y_m = self.inputs.as_ref().map_or(0.0, |i| f64::from(i.feet_y_m));
                let (topic, schema, data) = fox::frontiers(points_xz_m, groups, floor_y_m, stamp);
                self.push(&mut out, topic, schema, data);
            }
            NavEvent::PlanningInputs { inputs, .. } => self.inputs = Some(inputs.clone()),
            NavEvent::FrontierViews { views, .. } => {
                if let Some(inputs) = self.inputs.take() {
                    let (topic, schema, data) = fox::virtual_cameras(views, &inputs, stamp);
                    self.push(&mut out, topic, schema, data);
                    if self.images != ImageMode::None && !views.is_empty() {
                        let bev = exploration_map(&self.map, &inputs).map(|emap| planning_bev(&emap, &inputs, views));
                        if let Ok(bev) = bev {
                            self.push(&mut out, fox::BEV_TOPIC.into(), fox::schema::<foxglove::messages::CompressedImage>(), fox::png_image(&bev, stamp)?);
                        }
                    }
                    self.inputs = Some(inputs);
                }
                for view in views {
                    if let Some(fpv) = view.fpv.as_ref().filter(|_| self.images != ImageMode::None) {
                        let topic = format!("{}/{}", fox::FPV_TOPIC, view.frontier_id);
                        self.push(&mut out, topic, fox::schema::<foxglove::messages::CompressedImage>(), fox::png_image(fpv, stamp)?);
                    }
                }
            }
            NavEvent::Composite { image, .. } if self.images != ImageMode::None && !image.is_empty() => {
                self.push(&mut out, fox::COMPOSITE_TOPIC.into(), fox::schema::<foxglove::messages::CompressedImage>(), fox::png_image(image, stamp)?);
            }
            NavEvent::Verified { verification, .. } if self.images != ImageMode::None => {
                for s in &verification.steps {
                    if let Some(image) = fox::verify_view_image(&s.view) {
                        self.push(&mut out, fox::VERIFY_TOPIC.into(), fox::schema::<foxglove::messages::CompressedImage>(), fox::png_image(&image, stamp)?);
                    }
                }
            }
            _ => {}
        }
        Ok(out)
    }

    /// The event as stored, when it differs from the one emitted: the observation is kept
    /// whole only with [`ImageMode::All`] (its RGB goes to `/camera/rgb` with `Rgb`).
    fn stored(&self, event: &NavEvent) -> Option<NavEvent> {
        match event {
            NavEvent::Observed { step, world_from_camera, intrinsics, observation: Some(_) } if self.images != ImageMode::All => {
                Some(NavEvent::Observed { step: *step, world_from_camera: *world_from_camera, intrinsics: *intrinsics, observation: None })
            }
            _ => None,
        }
    }
}
