//! The reader: a recording's events by step, its planning steps and the map at any step.

use crate::writer::{Keyframe, RecordMeta};
use crate::{KEYFRAME_TOPIC, META_TOPIC, RecordError};
use gsnav_core::navigator::{EVENT_SCHEMA_VERSION, NavEvent, VersionedEvent};
use gsnav_renderer::GaussianSet;
use std::collections::BTreeMap;

/// A recording read into memory: every event (in the order written), the keyframes and the
/// description; for a cut or damaged file, what could be read and where it stopped.
#[derive(Debug)]
pub struct Recording {
    pub meta: RecordMeta,
    pub events: Vec<NavEvent>,
    /// Index into `events` of each step's first event, by step.
    steps: BTreeMap<u32, usize>,
    /// The keyframes by step.
    keyframes: BTreeMap<u32, GaussianSet>,
    /// Per channel: messages and bytes.
    pub channels: BTreeMap<String, (usize, usize)>,
    /// Why reading stopped early (`None`: the file is complete, with its footer).
    pub cut: Option<String>,
}

/// What `gsnav info` prints.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct RecordingInfo {
    pub steps: u32,
    pub planning_steps: Vec<u32>,
    pub verification_steps: Vec<u32>,
    pub events: usize,
    pub keyframes: usize,
    pub final_splats: usize,
    pub complete: bool,
}

impl Recording {
    /// Reads a recording file.
    pub fn open(path: &std::path::Path) -> Result<Self, RecordError> {
        let bytes = std::fs::read(path).map_err(|e| RecordError::Read { path: path.display().to_string(), message: e.to_string() })?;
        Self::from_bytes(&bytes, &path.display().to_string())
    }

    /// Reads a recording from its bytes (`name` for messages). A file cut short or damaged
    /// after its description yields the messages before the damage, with [`Self::cut`] set; one
    /// that is no gsnav recording, or of another event schema, is an error.
    pub fn from_bytes(bytes: &[u8], name: &str) -> Result<Self, RecordError> {
        let (readable, damaged) = readable_prefix(bytes);
        let mut rec = guarded(name, || Self::read_prefix(readable, name))?;
        if let Some(why) = damaged {
            rec.cut = Some(why);
        }
        Ok(rec)
    }

    fn read_prefix(bytes: &[u8], name: &str) -> Result<Self, RecordError> {
        let not_gsnav = |why: String| RecordError::NotGsnav { path: name.to_string(), why };
        let stream = bounded_messages(bytes);
        let mut meta = None;
        let mut rec =
            Self { meta: RecordMeta::default(), events: Vec::new(), steps: BTreeMap::new(), keyframes: BTreeMap::new(), channels: BTreeMap::new(), cut: None };
        for (index, message) in stream.enumerate() {
            let message = match message {
                Ok(m) => m,
                Err(e) => {
                    rec.cut = Some(format!("after {index} messages: {e}"));
                    break;
                }
            };
            let topic = message.channel.topic.clone();
            let entry = rec.channels.entry(topic.clone()).or_default();
            entry.0 += 1;
            entry.1 += message.data.len();
            let decode = |m: String| RecordError::Decode { path: name.to_string(), index, topic: topic.clone(), message: m };
            if topic == META_TOPIC {
                let m: RecordMeta = serde_json::from_slice(&message.data).map_err(|e| decode(e.to_string()))?;
                if m.event_schema != EVENT_SCHEMA_VERSION {
                    return Err(RecordError::Schema { path: name.to_string(), found: m.event_schema, expected: EVENT_SCHEMA_VERSION });
                }
                meta = Some(m);
            } else if meta.is_none() {
                return Err(not_gsnav(format!("its first message is on {topic}, not {META_TOPIC}")));
            } else if topic == KEYFRAME_TOPIC {
                let k: Keyframe = serde_json::from_slice(&message.data).map_err(|e| decode(e.to_string()))?;
                rec.keyframes.insert(k.step, k.map);
            } else if topic.starts_with("/gsnav/event/") {
                let v: VersionedEvent = serde_json::from_slice(&message.data).map_err(|e| decode(e.to_string()))?;
                if v.schema != EVENT_SCHEMA_VERSION {
                    return Err(RecordError::Schema { path: name.to_string(), found: v.schema, expected: EVENT_SCHEMA_VERSION });
                }
                rec.steps.entry(v.event.step()).or_insert(rec.events.len());
                rec.events.push(v.event);
            }
        }
        rec.meta =
            meta.ok_or_else(|| not_gsnav(format!("no {META_TOPIC} message{}", rec.cut.as_ref().map_or(String::new(), |c| format!(" (read stopped {c})")))))?;
        if rec.cut.is_none() && mcap::read::footer(bytes).is_err() {
            rec.cut = Some("the file ends without its footer (the writer did not finish)".into());
        }
        Ok(rec)
    }

    /// The last step recorded (0: none).
    #[must_use]
    pub fn last_step(&self) -> u32 {
        self.steps.keys().next_back().copied().unwrap_or(0)
    }

    /// The events of step `step`, in order.
    #[must_use]
    pub fn events_at(&self, step: u32) -> &[NavEvent] {
        let Some(&start) = self.steps.get(&step) else { return &[] };
        let end = self.steps.range(step + 1..).next().map_or(self.events.len(), |(_, &i)| i);
        &self.events[start..end]
    }

    /// The steps with a planning decision.
    #[must_use]
    pub fn planning_steps(&self) -> Vec<u32> {
        self.events.iter().filter(|e| matches!(e, NavEvent::Planned { .. })).map(NavEvent::step).collect()
    }

    /// The Gaussian map after step `step`'s update: the last keyframe at or before it, then the
    /// deltas of the steps after the keyframe.
    pub fn map_at(&self, step: u32) -> Result<GaussianSet, RecordError> {
        if !self.steps.contains_key(&step) {
            return Err(RecordError::NoStep { step, last: self.last_step() });
        }
        let (from, mut map) = match self.keyframes.range(..=step).next_back() {
            Some((&k, map)) => (k + 1, map.clone()),
            None => (1, GaussianSet::with_sh_degree(0)),
        };
        for s in from..=step {
            for e in self.events_at(s) {
                if let NavEvent::MapUpdated { delta, .. } = e {
                    delta.apply(&mut map)?;
                }
            }
        }
        Ok(map)
    }

    /// A summary for `gsnav info`.
    pub fn info(&self) -> Result<RecordingInfo, RecordError> {
        let last = self.last_step();
        let final_splats = if last == 0 { 0 } else { self.map_at(last)?.len() };
        let verification_steps = self.events.iter().filter(|e| matches!(e, NavEvent::Verified { .. })).map(NavEvent::step).collect();
        Ok(RecordingInfo {
            steps: last,
            planning_steps: self.planning_steps(),
            verification_steps,
            events: self.events.len(),
            keyframes: self.keyframes.len(),
            final_splats,
            complete: self.cut.is_none(),
        })
    }
}

/// One channel of any MCAP file ([`summarize_mcap`]).
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct ChannelSummary {
    pub topic: String,
    pub schema: String,
    pub schema_encoding: String,
    pub message_encoding: String,
    pub messages: usize,
    pub bytes: usize,
}

/// What any MCAP file holds, gsnav's or not (a ROS 2 bag, say): its channels with their
/// schemas and message counts, and where reading stopped when the file is damaged.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct McapSummary {
    pub profile: String,
    pub library: String,
    pub channels: Vec<ChannelSummary>,
    pub cut: Option<String>,
}

/// Reads every message of an MCAP file and counts them per channel; an error only when the
/// file is no MCAP at all.
pub fn summarize_mcap(bytes: &[u8], name: &str) -> Result<McapSummary, RecordError> {
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(RecordError::NotGsnav { path: name.to_string(), why: "not an MCAP file: it does not start with the MCAP magic".into() });
    }
    let (readable, damaged) = readable_prefix(bytes);
    let mut s = guarded(name, || summarize_prefix(readable, name))?;
    if let Some(why) = damaged {
        s.cut = Some(why);
    }
    Ok(s)
}

fn summarize_prefix(bytes: &[u8], name: &str) -> Result<McapSummary, RecordError> {
    let not_mcap = |why: String| RecordError::NotGsnav { path: name.to_string(), why: format!("not an MCAP file: {why}") };
    let (mut profile, mut library) = (String::new(), String::new());
    let mut records = mcap::read::LinearReader::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into()).map_err(|e| not_mcap(e.to_string()))?;
    if let Some(Ok(mcap::records::Record::Header(h))) = records.next() {
        profile = h.profile;
        library = h.library;
    }
    let stream = bounded_messages(bytes);
    let mut channels: BTreeMap<u16, ChannelSummary> = BTreeMap::new();
    let mut cut = None;
    for (index, m) in stream.enumerate() {
        match m {
            Ok(m) => {
                let c = channels.entry(m.channel.id).or_insert_with(|| ChannelSummary {
                    topic: m.channel.topic.clone(),
                    schema: m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
                    schema_encoding: m.channel.schema.as_ref().map(|s| s.encoding.clone()).unwrap_or_default(),
                    message_encoding: m.channel.message_encoding.clone(),
                    messages: 0,
                    bytes: 0,
                });
                c.messages += 1;
                c.bytes += m.data.len();
            }
            Err(e) => {
                cut = Some(format!("after {index} messages: {e}"));
                break;
            }
        }
    }
    if cut.is_none() && mcap::read::footer(bytes).is_err() {
        cut = Some("the file ends without its footer".into());
    }
    Ok(McapSummary { profile, library, channels: channels.into_values().collect(), cut })
}

/// The opcode of an MCAP chunk record.
const OP_CHUNK: u8 = 0x06;

/// The most a chunk may claim to decompress to, absolutely and per compressed byte: a damaged
/// size field would otherwise make the decompressor allocate it (and abort the process).
const MAX_CHUNK_BYTES: u64 = 1 << 30;
const MAX_CHUNK_RATIO: u64 = 2000;

/// The part of `bytes` that can be read safely: every record up to the first whose length runs
/// past the end or whose chunk claims an implausible uncompressed size (a damaged field), and
/// why it stopped there (`None`: nothing implausible).
fn readable_prefix(bytes: &[u8]) -> (&[u8], Option<String>) {
    let u64_at = |i: usize| bytes.get(i..i + 8).and_then(|b| b.try_into().ok()).map(u64::from_le_bytes);
    let mut pos = mcap::MAGIC.len();
    while pos + 9 <= bytes.len() {
        let op = bytes[pos];
        let Some(len) = u64_at(pos + 1) else { break };
        let body = pos + 9;
        if len > (bytes.len() - body) as u64 {
            break;
        }
        if op == OP_CHUNK {
            let claimed = u64_at(body + 16).unwrap_or(u64::MAX);
            if claimed > MAX_CHUNK_BYTES || claimed > len.saturating_mul(MAX_CHUNK_RATIO).saturating_add(1 << 16) {
                return (&bytes[..pos], Some(format!("a chunk at byte {pos} claims {claimed} uncompressed bytes from {len} (a damaged record)")));
            }
        }
        pos = body + len as usize;
    }
    (bytes, None)
}

/// Runs a reading pass over damaged input: a panic inside the MCAP reader (a corrupt field it
/// does not check) becomes an error instead of ending the process.
fn guarded<T>(what: &str, f: impl FnOnce() -> Result<T, RecordError>) -> Result<T, RecordError> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f))
        .unwrap_or_else(|_| Err(RecordError::Damaged { path: what.to_string(), why: "the MCAP reader failed on a damaged record".into() }))
}

/// The messages of `bytes` in file order, no record (inside a chunk too) longer than
/// [`MAX_CHUNK_BYTES`]: a damaged length field is an error, not an allocation of its size.
fn bounded_messages(bytes: &[u8]) -> mcap::io::MessageReader<std::io::Cursor<&[u8]>> {
    let options = mcap::sans_io::LinearReaderOptions::default().with_skip_end_magic(true).with_record_length_limit(MAX_CHUNK_BYTES as usize);
    mcap::io::MessageReader::new_with_options(std::io::Cursor::new(bytes), options)
}
