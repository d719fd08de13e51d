//! Policy: the planners that pick the next frontier, behind one trait with one answer type.
//!
//! Every planner (the VLM client, `replay`, `prior`, `nearest`, `random`) takes a
//! [`PlanningQuery`] and returns a [`PlannerAnswer`], so the viewer can compare any two answers
//! side by side (DESIGN.md, "Planners").
//!
//! - [`vlm`]: an OpenAI-compatible chat-completions client (Gemini, GLM-4.5V, vLLM, Ollama presets).
//! - [`parse`]: the lenient answer parser (REFERENCE.md section 5).
//! - [`prompts`]: the versioned prompt templates of `core/prompts/`, built in; a configured
//!   `prompt_dir` overrides them at run time.
//! - [`baselines`]: the offline planners `prior` (room/object co-occurrence), `nearest`, `random`.
//! - [`replay`]: answers recorded by `gsnav run --record-answers`, given back in order.

pub mod baselines;
pub mod parse;
pub mod prompts;
pub mod replay;
pub mod vlm;

use serde::{Deserialize, Serialize};
use std::fmt;

pub use parse::{ParseMethod, ParsedAnswer, VerifierAction, parse_planner_answer, parse_verifier_answer};
pub use prompts::{PromptError, PromptKind, PromptTemplate};
pub use vlm::{ApiKey, InvalidChoicePolicy, RetryPolicy, VlmConfig, VlmPlanner, VlmPreset};

/// The image encodings the planners accept.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ImageMime {
    Png,
    Jpeg,
}

impl ImageMime {
    /// The MIME type, as written in a data URL.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Png => "image/png",
            Self::Jpeg => "image/jpeg",
        }
    }
}

/// One image of a planning query: the composite image X, or any extra view.
#[derive(Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct QueryImage {
    /// What the image is, e.g. "composite X: frontier FPVs + BEV" (sent as text before the image).
    pub label: String,
    /// The encoded image (PNG or JPEG bytes, as `mime` says).
    pub bytes: Vec<u8>,
    pub mime: ImageMime,
}

impl QueryImage {
    #[must_use]
    pub fn png(label: impl Into<String>, bytes: Vec<u8>) -> Self {
        Self { label: label.into(), bytes, mime: ImageMime::Png }
    }

    #[must_use]
    pub fn jpeg(label: impl Into<String>, bytes: Vec<u8>) -> Self {
        Self { label: label.into(), bytes, mime: ImageMime::Jpeg }
    }

    /// The image as a `data:image/...;base64,...` URL.
    #[must_use]
    pub fn data_url(&self) -> String {
        use base64::Engine as _;
        format!("data:{};base64,{}", self.mime.as_str(), base64::engine::general_purpose::STANDARD.encode(&self.bytes))
    }
}

/// Debug prints the size, not the bytes (queries end up in logs and events).
impl fmt::Debug for QueryImage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("QueryImage")
            .field("label", &self.label)
            .field("mime", &self.mime)
            .field("bytes", &format_args!("<{} bytes>", self.bytes.len()))
            .finish()
    }
}

/// What the map and the detector tell about one frontier (what the offline planners read; a VLM
/// reads the images instead).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FrontierFacts {
    pub frontier_id: usize,
    /// The frontier's representative point on the floor (world x, z; metres).
    #[serde(default)]
    pub xz_m: [f64; 2],
    /// Length of the guidance trajectory to the frontier, metres.
    pub path_length_m: f32,
    /// Share of the frontier's FPV that is unobserved (rendered opacity below tau).
    pub unobserved_share: f32,
    /// Categories visible in the frontier's FPV (from the detector or the map's semantic
    /// channel) with the share of the FPV's pixels they cover.
    pub categories_seen: Vec<(String, f32)>,
    /// Object categories the map holds near the frontier (from the map's semantic channel),
    /// each with the horizontal distance in metres from the frontier to its nearest splat.
    #[serde(default)]
    pub categories_near: Vec<(String, f32)>,
    /// Unexplored floor area (m^2) next to the frontier on the exploration map: the unknown
    /// cells within the frontier refinement radius (+1 cell) of its representative point and
    /// every unknown cell 4-connected to them through unknown cells inside the disc of the
    /// navigator's `context_radius_m` around it (how much a visit can reveal; see
    /// `exploration::unexplored_area_m2`).
    #[serde(default)]
    pub unknown_area_m2: f32,
    /// Sightings of the target (detected beyond the depth range, not yet placed or verified;
    /// see `crate::sighting`) whose ray points through this frontier.
    #[serde(default)]
    pub target_sightings: u32,
    /// Categories (not the target) of objects seen beyond the depth range whose ray points
    /// through this frontier, each with how many instances (see `crate::sighting`'s `context`):
    /// what lies past it, which its FPV (rendered from the map) cannot show.
    #[serde(default)]
    pub categories_beyond: Vec<(String, u32)>,
    /// How far the agent turns before it walks the guidance trajectory (degrees, 0 to 180):
    /// from its heading to the trajectory's direction over its first 0.5 m. Turns are steps as
    /// forward moves are, so a frontier behind the agent costs more than its path length says.
    #[serde(default)]
    pub turn_deg: f32,
    /// Metres from this frontier's point to the frontier the agent was walking to when the
    /// map showed it explored on the way (`replan_explored_frontiers`), the planning step
    /// right after that; `None` otherwise. Small for what is left of the region being
    /// explored: a planner may finish it rather than hop to another.
    #[serde(default)]
    pub from_explored_goal_m: Option<f32>,
}

/// What a planner is asked: which frontier to explore next in search of `target_category`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanningQuery {
    /// The ObjectNav goal category, e.g. "chair".
    pub target_category: String,
    /// The frontier ids offered (the labels drawn on the FPVs and the BEV). An answer naming any
    /// other id is never trusted.
    pub frontier_ids: Vec<usize>,
    /// The images, in the order they are sent; the composite image X is one of them.
    pub images: Vec<QueryImage>,
    /// The prompt, already filled in (see [`prompts`]).
    pub prompt: String,
    /// Per-frontier facts for the offline planners (may be empty for a VLM).
    #[serde(default)]
    pub frontiers: Vec<FrontierFacts>,
}

/// What a planner says about one frontier.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrontierObservation {
    pub frontier_id: usize,
    /// What the frontier's FPV shows / why it is promising or not.
    pub description: String,
    /// The planner's score for the frontier (the prompt asks for 0-10), when it gave one.
    pub score: Option<f32>,
}

/// The one answer type every planner returns, VLM or not.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlannerAnswer {
    /// Per-frontier observations, only for offered frontier ids.
    pub per_frontier: Vec<FrontierObservation>,
    /// The planner's reasoning text.
    pub reasoning: String,
    /// The chosen frontier, always one of the offered ids; `None` when the planner made no
    /// usable choice and the configuration says to leave the fallback to the caller.
    pub chosen_frontier: Option<usize>,
    /// Confidence in the choice, in [0, 1] when given.
    pub confidence: Option<f32>,
    /// The raw response text (for a VLM: the message content, reasoning included if any).
    pub raw_text: String,
    /// Which planner answered, e.g. "vlm:gemini-3-pro", "prior", "nearest".
    pub planner: String,
    /// The tokens the endpoint reports it used (VLMs that say; summed over answer retries).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub usage: Option<TokenUsage>,
}

/// Token counts as OpenAI-compatible endpoints report them (`usage`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TokenUsage {
    pub prompt_tokens: u64,
    pub completion_tokens: u64,
    pub total_tokens: u64,
}

impl TokenUsage {
    /// `usage` of a chat completion body, when it has one.
    #[must_use]
    pub fn of(body: &serde_json::Value) -> Option<Self> {
        let u = body.get("usage")?;
        let n = |k: &str| u.get(k).and_then(serde_json::Value::as_u64);
        let (p, c) = (n("prompt_tokens"), n("completion_tokens"));
        (p.is_some() || c.is_some()).then(|| Self {
            prompt_tokens: p.unwrap_or(0),
            completion_tokens: c.unwrap_or(0),
            total_tokens: n("total_tokens").unwrap_or(p.unwrap_or(0) + c.unwrap_or(0)),
        })
    }

    /// The sum of two counts.
    #[must_use]
    pub fn plus(self, o: Self) -> Self {
        Self {
            prompt_tokens: self.prompt_tokens + o.prompt_tokens,
            completion_tokens: self.completion_tokens + o.completion_tokens,
            total_tokens: self.total_tokens + o.total_tokens,
        }
    }
}

/// A planner: picks the next frontier for a query.
pub trait Planner {
    /// A short label, as written in [`PlannerAnswer::planner`].
    fn name(&self) -> String;

    /// Answers one planning query.
    fn choose(&mut self, query: &PlanningQuery) -> Result<PlannerAnswer, PlannerError>;

    /// Whether the planner reads the images and the prompt (a VLM) rather than only the
    /// per-frontier facts; the navigator encodes the composite image X only for such planners.
    fn wants_images(&self) -> bool {
        false
    }

    /// Whether the choice depends on the frontiers' views at all (`nearest` and `random` only
    /// read path lengths); the navigator skips viewpoint optimisation and FPV renders for
    /// planners that do not, unless it keeps images for the viewer.
    fn reads_views(&self) -> bool {
        true
    }
}

/// Why a planner gave no answer. Messages never contain API keys or URL credentials: URLs are
/// shown without user info and query ([`crate::redact::shown_url`]), and the key and the URL's
/// password are replaced in the server texts they quote.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlannerError {
    #[error("the query offers no frontiers")]
    NoFrontiers,
    #[error("API key missing: environment variable {var} is not set or empty")]
    MissingApiKey { var: String },
    #[error("{url} needs HTTPS, but gsnav-core was built without the `tls` feature (plain HTTP only)")]
    TlsUnavailable { url: String },
    #[error("request to {url} timed out after {timeout_ms} ms ({attempts} attempt(s))")]
    Timeout { url: String, timeout_ms: u128, attempts: u32 },
    #[error("HTTP {status} from {url} after {attempts} attempt(s): {body_excerpt}")]
    HttpStatus { url: String, status: u16, body_excerpt: String, attempts: u32 },
    #[error("transport error talking to {url} after {attempts} attempt(s): {message}")]
    Transport { url: String, message: String, attempts: u32 },
    #[error("the response is not a chat completion: {reason}: {excerpt}")]
    MalformedResponse { reason: String, excerpt: String },
    #[error("the model returned an empty answer ({attempts} attempt(s))")]
    EmptyAnswer { attempts: u32 },
    #[error("could not read a frontier choice from the answer ({attempts} attempt(s)): {excerpt}")]
    Unparseable { excerpt: String, attempts: u32 },
    #[error("the answer chose frontier {chosen}, which was not offered (offered: {offered:?})")]
    FrontierOutOfRange { chosen: i64, offered: Vec<usize> },
    #[error("planner setting {field}: {why}")]
    Config { field: &'static str, why: String },
    #[error(
        "the run diverged from the answer recording at planning step {index} (recorded at step {recorded_step}): it offers frontiers {offered:?}, the recording {recorded:?}"
    )]
    ReplayDiverged { index: usize, recorded_step: u32, recorded: Vec<usize>, offered: Vec<usize> },
    #[error("the answer recording holds {held} answer(s) and this run asks for planning step {index}")]
    ReplayExhausted { index: usize, held: usize },
    #[error(transparent)]
    Prompt(#[from] PromptError),
}

/// The first `max_chars` characters of `text` (on a char boundary), with "..." when cut.
#[must_use]
pub fn excerpt(text: &str, max_chars: usize) -> String {
    let trimmed = text.trim();
    match trimmed.char_indices().nth(max_chars) {
        Some((cut, _)) => format!("{}...", &trimmed[..cut]),
        None => trimmed.to_owned(),
    }
}
