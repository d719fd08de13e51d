//! gsnav-recordings: one MCAP file per episode.
//!
//! - [`writer`]: [`Recorder`], a sink of the navigator's events ([`gsnav_core::navigator::EventSink`]).
//!   Every event goes to a channel of its kind (`/gsnav/event/<Kind>`) as JSON with a JSON
//!   schema (self-described: any MCAP reader decodes it), log time `step * 0.1 s` plus its order
//!   in the step; the Gaussian map as a full keyframe every `keyframe_every` steps
//!   (`/gsnav/map/keyframe`) beside the per-step deltas the `MapUpdated` events carry; the run's
//!   description (config, episode, planner, version) as `/gsnav/meta` and an MCAP metadata
//!   record. Each step's chunk is closed when the next step starts, so a process killed
//!   mid-episode loses at most its last step.
//! - [`reader`]: [`Recording`], every event by step, the planning steps, and the map at any step
//!   (the last keyframe at or before it plus the deltas after it); a cut or damaged file gives
//!   its complete prefix and says where it was cut.

pub mod encode;
pub mod fox;
pub mod mcapio;
pub mod reader;
pub mod ros2;
pub mod source;
pub mod writer;

pub use encode::{ChannelSchema, ImageMode, Message, MessageEncoder};
pub use reader::{ChannelSummary, McapSummary, Recording, RecordingInfo, summarize_mcap};
pub use source::{ByteSource, CountingSource, FileSource};
pub use writer::{Branch, MessageTap, RecordMeta, Recorder, Streamer};

/// The channel of each event kind: `/gsnav/event/<Kind>`.
#[must_use]
pub fn event_topic(kind: &str) -> String {
    format!("/gsnav/event/{kind}")
}

/// The map keyframes' channel.
pub const KEYFRAME_TOPIC: &str = "/gsnav/map/keyframe";

/// The run's description's channel (one message, first).
pub const META_TOPIC: &str = "/gsnav/meta";

/// Nanoseconds of log time per navigator step (10 steps a simulated second, as the simulator's
/// stamps); an event's log time is its step's plus its order within the step.
pub const STEP_NS: u64 = 100_000_000;

/// Errors of the writer and the reader, naming what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("cannot write {path}: {message}")]
    Io { path: String, message: String },
    #[error("cannot read {path}: {message}")]
    Read { path: String, message: String },
    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    #[error("cannot encode a {kind} event: {message}")]
    Encode { kind: &'static str, message: String },
    #[error("{path}: not a gsnav recording: {why}")]
    NotGsnav { path: String, why: String },
    #[error("{path}: damaged: {why}")]
    Damaged { path: String, why: String },
    #[error(
        "{path}: written with event schema {found}, this gsnav reads event schema {expected}: regenerate it with this gsnav (scripts/make_samples.sh for the samples)"
    )]
    Schema { path: String, found: u32, expected: u32 },
    #[error("{path}: message {index} on {topic}: {message}")]
    Decode { path: String, index: usize, topic: String, message: String },
    #[error("{0}")]
    Map(#[from] gsnav_core::mapping::MapDeltaError),
    #[error("step {step} is not in the recording (it holds steps 1 to {last})")]
    NoStep { step: u32, last: u32 },
    #[error("step {step} has no re-verification cycle {index} (the cycles, as (step, index): {cycles:?})")]
    NotVerificationStep { step: u32, index: usize, cycles: Vec<(u32, usize)> },
    #[error("step {step} is not a planning step (the planning steps: {planning_steps:?})")]
    NotPlanningStep { step: u32, planning_steps: Vec<u32> },
}
