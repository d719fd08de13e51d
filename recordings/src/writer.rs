//! The MCAP writer: a sink of the navigator's events ([`Recorder`]).

use crate::{KEYFRAME_TOPIC, META_TOPIC, RecordError, STEP_NS, event_topic};
use gsnav_core::navigator::{EVENT_SCHEMA_VERSION, EventSink, NavEvent, VersionedEvent};
use gsnav_renderer::GaussianSet;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::io::{Seek, Write};

/// A full map keyframe every this many steps by default. Without the backend a step's delta
/// is a median of 2 kB against a map of 1.6 MB (`docs/benchmarks.md`), so `map_at` rebuilds
/// from at most 49 small deltas; with the backend a third of the map changes a step, and 10
/// suits better.
pub const DEFAULT_KEYFRAME_EVERY: u32 = 50;

/// What a recording says about its run (the `/gsnav/meta` message and the MCAP metadata
/// record `gsnav`). No API key or credentialed URL: endpoints are given as shown.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RecordMeta {
    pub gsnav_version: String,
    /// The event schema ([`EVENT_SCHEMA_VERSION`]).
    pub event_schema: u32,
    pub scene_id: String,
    pub episode_id: String,
    pub target: String,
    pub planner: String,
    pub detector: String,
    /// The resolved navigator configuration (TOML).
    pub config_toml: String,
    /// Steps between map keyframes.
    pub keyframe_every: u32,
}

/// A keyframe message: the map after step `step`'s update.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Keyframe {
    pub step: u32,
    pub map: GaussianSet,
}

/// Writes the navigator's events into an MCAP file as they come ([`EventSink`]). A write error
/// is kept (the episode goes on; nothing more is written) and returned by [`Recorder::finish`].
pub struct Recorder<W: Write + Seek> {
    writer: Option<mcap::Writer<W>>,
    channels: HashMap<&'static str, u16>,
    keyframe_channel: u16,
    /// The map as the deltas build it, for the keyframes.
    map: GaussianSet,
    keyframe_every: u32,
    step: u32,
    /// Messages within the current step (their log-time offset).
    in_step: u64,
    sequence: u32,
    error: Option<RecordError>,
}

impl<W: Write + Seek> std::fmt::Debug for Recorder<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder").field("step", &self.step).field("messages", &self.sequence).field("error", &self.error).finish_non_exhaustive()
    }
}

/// The JSON schema of a channel: self-describing enough for generic readers (Foxglove shows
/// the JSON; the title and version say what it is).
fn schema(title: &str) -> Vec<u8> {
    serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "x-gsnav-event-schema": EVENT_SCHEMA_VERSION,
    })
    .to_string()
    .into_bytes()
}

impl<W: Write + Seek> Recorder<W> {
    /// Starts a recording on `w` (zstd chunks), with the run's description first.
    pub fn new(w: W, mut meta: RecordMeta) -> Result<Self, RecordError> {
        meta.event_schema = EVENT_SCHEMA_VERSION;
        if meta.keyframe_every == 0 {
            meta.keyframe_every = DEFAULT_KEYFRAME_EVERY;
        }
        let options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("gsnav")
            .library(format!("gsnav {}", meta.gsnav_version))
            .chunk_size(None);
        let mut writer = mcap::Writer::with_options(w, options)?;
        let none = BTreeMap::new();
        let mut channels = HashMap::new();
        for kind in NavEvent::KINDS {
            let sid = writer.add_schema(&format!("gsnav.{kind}"), "jsonschema", &schema(&format!("gsnav navigator event {kind}")))?;
            channels.insert(kind, writer.add_channel(sid, &event_topic(kind), "json", &none)?);
        }
        let sid = writer.add_schema("gsnav.MapKeyframe", "jsonschema", &schema("gsnav Gaussian map keyframe (the map after the step's update)"))?;
        let keyframe_channel = writer.add_channel(sid, KEYFRAME_TOPIC, "json", &none)?;
        let sid = writer.add_schema("gsnav.RecordMeta", "jsonschema", &schema("gsnav recording description"))?;
        let meta_channel = writer.add_channel(sid, META_TOPIC, "json", &none)?;
        let text = serde_json::to_vec(&meta).map_err(|e| RecordError::Encode { kind: "meta", message: e.to_string() })?;
        writer.write_to_known_channel(&mcap::records::MessageHeader { channel_id: meta_channel, sequence: 0, log_time: 0, publish_time: 0 }, &text)?;
        let mut record = BTreeMap::new();
        record.insert("gsnav_version".to_string(), meta.gsnav_version.clone());
        record.insert("event_schema".to_string(), meta.event_schema.to_string());
        record.insert("scene_id".to_string(), meta.scene_id.clone());
        record.insert("episode_id".to_string(), meta.episode_id.clone());
        record.insert("target".to_string(), meta.target.clone());
        record.insert("planner".to_string(), meta.planner.clone());
        record.insert("detector".to_string(), meta.detector.clone());
        writer.write_metadata(&mcap::records::Metadata { name: "gsnav".into(), metadata: record })?;
        writer.flush()?;
        Ok(Self {
            writer: Some(writer),
            channels,
            keyframe_channel,
            map: GaussianSet::with_sh_degree(0),
            keyframe_every: meta.keyframe_every,
            step: 0,
            in_step: 1,
            sequence: 1,
            error: None,
        })
    }

    /// Closes the file (summary, indexes): the messages written, or the first error met while
    /// recording.
    pub fn finish(mut self) -> Result<u32, RecordError> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        if let Some(mut w) = self.writer.take() {
            w.finish()?;
        }
        Ok(self.sequence)
    }

    /// [`Self::finish`], then the stream written to (e.g. the bytes of an in-memory recording).
    pub fn finish_into_inner(mut self) -> Result<W, RecordError> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        let mut w = self.writer.take().ok_or_else(|| RecordError::Io { path: "the recording".into(), message: "already closed".into() })?;
        w.finish()?;
        Ok(w.into_inner())
    }

    /// The first error met, if any (recording stopped there).
    #[must_use]
    pub fn error(&self) -> Option<&RecordError> {
        self.error.as_ref()
    }

    fn write(&mut self, event: &NavEvent) -> Result<(), RecordError> {
        let Some(writer) = self.writer.as_mut() else { return Ok(()) };
        let step = event.step();
        if step != self.step {
            // The previous step is complete: close its chunk, so a kill loses at most this one.
            writer.flush()?;
            self.step = step;
            self.in_step = 0;
        }
        let kind = event.kind();
        let channel_id = self.channels[kind];
        let text = serde_json::to_vec(&VersionedEvent::new(event.clone())).map_err(|e| RecordError::Encode { kind, message: e.to_string() })?;
        let log_time = u64::from(step) * STEP_NS + self.in_step;
        writer.write_to_known_channel(&mcap::records::MessageHeader { channel_id, sequence: self.sequence, log_time, publish_time: log_time }, &text)?;
        self.sequence += 1;
        self.in_step += 1;
        if let NavEvent::MapUpdated { delta, .. } = event {
            delta.apply(&mut self.map)?;
            if step.is_multiple_of(self.keyframe_every) {
                let text = serde_json::to_vec(&Keyframe { step, map: self.map.clone() })
                    .map_err(|e| RecordError::Encode { kind: "keyframe", message: e.to_string() })?;
                let log_time = u64::from(step) * STEP_NS + self.in_step;
                writer.write_to_known_channel(
                    &mcap::records::MessageHeader { channel_id: self.keyframe_channel, sequence: self.sequence, log_time, publish_time: log_time },
                    &text,
                )?;
                self.sequence += 1;
                self.in_step += 1;
            }
        }
        Ok(())
    }
}

impl<W: Write + Seek> EventSink for Recorder<W> {
    fn emit(&mut self, event: &NavEvent) {
        if self.error.is_some() {
            return;
        }
        if let Err(e) = self.write(event) {
            self.error = Some(e);
            self.writer = None;
        }
    }
}

impl Recorder<std::io::BufWriter<std::fs::File>> {
    /// A recording into a new file at `path`.
    pub fn create(path: &std::path::Path, meta: RecordMeta) -> Result<Self, RecordError> {
        let file = std::fs::File::create(path).map_err(|e| RecordError::Io { path: path.display().to_string(), message: e.to_string() })?;
        Self::new(std::io::BufWriter::new(file), meta)
    }
}
