//! The navigator's events ([`NavEvent`]) and where they go ([`EventSink`]). Every payload is
//! serialisable (serde), so a recorder, a live channel and the viewer's store read the same
//! values; [`EVENT_SCHEMA_VERSION`] names the shape.

use super::FrontierGrouping;
use super::memory::{Goal, NavMemory};
use super::seam::PlanningInputs;
use crate::action::Action;
use crate::active::ActivePerception;
use crate::detect::Detection;
use crate::mapping::{InsertReport, MapDelta};
use crate::observation::Observation;
use crate::policy::{FrontierFacts, PlannerAnswer};
use crate::sighting::Sighting;
use crate::verify::Verification;
use crate::viewpoint::ViewpointResult;
use gsnav_renderer::camera::Intrinsics;
use gsnav_renderer::image::{Image, Rgb8};
use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

/// The version of the event schema: bumped whenever an event's serialised shape changes, so a
/// reader can refuse (or convert) a recording written by another version.
pub const EVENT_SCHEMA_VERSION: u32 = 2;

/// An event with the schema version it was written in (the unit a recording stores).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VersionedEvent {
    pub schema: u32,
    pub event: NavEvent,
}

impl VersionedEvent {
    #[must_use]
    pub fn new(event: NavEvent) -> Self {
        Self { schema: EVENT_SCHEMA_VERSION, event }
    }
}

/// Where the navigator's events go, as they happen ([`super::Navigator::step`]): a recorder, a
/// live channel, the app's counters, an in-memory vector. An error in a sink is the sink's to
/// keep (the episode does not stop for it).
pub trait EventSink {
    fn emit(&mut self, event: &NavEvent);
}

/// Keeps every event (tests, and runs that look at the whole episode afterwards).
impl EventSink for Vec<NavEvent> {
    fn emit(&mut self, event: &NavEvent) {
        self.push(event.clone());
    }
}

/// Drops every event.
#[derive(Clone, Copy, Debug, Default)]
pub struct NullSink;

impl EventSink for NullSink {
    fn emit(&mut self, _event: &NavEvent) {}
}

/// Sends each event to every sink in turn.
pub struct Tee<'a>(pub Vec<&'a mut dyn EventSink>);

impl std::fmt::Debug for Tee<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Tee({} sinks)", self.0.len())
    }
}

impl EventSink for Tee<'_> {
    fn emit(&mut self, event: &NavEvent) {
        for sink in &mut self.0 {
            sink.emit(event);
        }
    }
}

impl<F: FnMut(&NavEvent)> EventSink for F {
    fn emit(&mut self, event: &NavEvent) {
        self(event);
    }
}

/// Why the navigator took an action ([`NavEvent::Acted`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ActionCause {
    /// Queued by active perception (the turns toward the largest unobserved region) or by the
    /// full turn in place that replaces it when it is off.
    LookAround,
    /// The local planner (FMM) walking toward a frontier goal.
    Frontier,
    /// Toward a confirmed target, or STOP beside it.
    Target,
    /// Toward a point on a sighting's ray (`sighting.approach`).
    Sighting,
    /// Nothing left to explore: a turn in place, then STOP after a full turn.
    NoGoal,
    /// No goal could be kept within a step's tries (each was reached, dropped or unreachable):
    /// a turn in place.
    NoWay,
}

impl ActionCause {
    pub(super) fn of(goal: &Goal) -> Self {
        match goal {
            Goal::Frontier { .. } => Self::Frontier,
            Goal::Target { .. } => Self::Target,
            Goal::Sighting { .. } => Self::Sighting,
        }
    }
}

/// An FPV as the renderer produced it (row-major, `width` x `height`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FpvRender {
    pub width: u32,
    pub height: u32,
    #[serde(with = "gsnav_renderer::pixels")]
    pub colour: Vec<[f32; 3]>,
    #[serde(with = "gsnav_renderer::pixels")]
    pub opacity: Vec<f32>,
}

/// One offered frontier as the planner saw it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrontierView {
    pub frontier_id: usize,
    /// The representative frontier point on the floor (x, z).
    pub xz_m: [f64; 2],
    /// Its guidance trajectory (map cells) and length.
    pub trajectory_cells: Vec<(usize, usize)>,
    pub path_length_m: f32,
    /// The virtual viewpoint: initialisation and every optimiser iteration (`None` when the
    /// planner does not read views and no images are kept).
    pub viewpoint: Option<ViewpointResult>,
    /// The gaze point (the frontier's projection) in the FPV, when in front of the camera.
    pub gaze_px: Option<(f32, f32)>,
    /// The annotated FPV (when `keep_images` or the planner reads images).
    pub fpv: Option<Image<Rgb8>>,
    /// The FPV as rendered, before annotation (linear colour and opacity; with `fpv`).
    pub render: Option<FpvRender>,
    pub facts: FrontierFacts,
}

impl FrontierView {
    /// Whether the gaze point lies inside a `width` x `height` FPV.
    #[must_use]
    pub fn gaze_in_view(&self, width: u32, height: u32) -> bool {
        self.gaze_px.is_some_and(|(u, v)| (0.0..width as f32).contains(&u) && (0.0..height as f32).contains(&v))
    }
}

/// One frontier offered at a planning step (or left out, having been given up on) and the
/// frontier points it stands for ([`NavEvent::Frontiers`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrontierGroup {
    /// The id the planner saw it under ([`FrontierView::frontier_id`]); `None` when it was not
    /// offered (a frontier given up on or reached, within 0.5 m).
    pub frontier_id: Option<usize>,
    /// The representative point (x, z) and the group's frontier points (x, z; one for
    /// discrete frontier points).
    pub representative_xz_m: [f64; 2],
    pub points_xz_m: Vec<[f64; 2]>,
}

/// Ground-truth metrics of one step, from whoever runs the episode (the navigator has no
/// ground truth), sent by the runner to the sink after the step's own events
/// ([`NavEvent::Metrics`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StepMetrics {
    /// Geodesic distance from the agent to the nearest goal view point after the step's action
    /// (`None`: not reachable on the simulator's grid).
    pub distance_to_goal_m: Option<f32>,
    /// Path walked so far (metres).
    pub path_length_m: f32,
    /// Whether the step's observation showed at least `min_target_pixels` of a target object.
    pub target_in_view: bool,
    /// The navigator's wall time for the step.
    pub navigator_ms: f64,
}

/// What happened, for the viewer and the episode picture. A step's events come in this order:
/// [`NavEvent::Observed`], [`NavEvent::MapUpdated`], detections and what they led to, active
/// perception and planning, then [`NavEvent::Acted`], the navigator's last event of the step,
/// and [`NavEvent::Metrics`] when the runner records them. Each goes to the step's
/// [`EventSink`] as it happens, so a recorder streams them and nothing piles up in the navigator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum NavEvent {
    /// The observation of step `step`: its camera pose and intrinsics always, the images too when
    /// the navigator keeps observations ([`super::Navigator::keeping_observations`]).
    Observed {
        step: u32,
        world_from_camera: Isometry3<f32>,
        intrinsics: Intrinsics,
        observation: Option<Box<Observation>>,
    },
    /// What inserting the step's frame did to the Gaussian map, and the splats it holds after.
    /// `delta` is what changed, so that applying the deltas from step 1 on to an empty map
    /// rebuilds the map bit for bit ([`crate::mapping::MapDelta::apply`]).
    MapUpdated {
        step: u32,
        report: InsertReport,
        splats: usize,
        delta: Box<MapDelta>,
    },
    /// Everything the detector reported on the step's observation (only when it reported
    /// something), before the pixel threshold and re-verification.
    Detections {
        step: u32,
        detections: Vec<Detection>,
    },
    /// The detector failed on the step's observation and reported nothing (a remote detector's
    /// error; the message never contains the URL's credentials or query).
    DetectorFailed {
        step: u32,
        error: String,
    },
    /// An active-perception decision in full: the panorama's opacity, the clusters of its
    /// unobserved pixels, the target direction and the adjustment (`None`: the view is complete
    /// enough, no turn). Only when the navigator keeps observations; the summary of a decision
    /// that turns is [`NavEvent::ActivePerception`].
    Panorama {
        step: u32,
        perception: Box<ActivePerception>,
    },
    ActivePerception {
        step: u32,
        yaw_steps: i32,
        pitch_steps: i32,
        unobserved_share: f32,
    },
    /// A planning step's frontier points (x, z) and how they were grouped into the frontiers
    /// offered ([`FrontierGrouping`]): one group per cluster, piece or discrete point.
    Frontiers {
        step: u32,
        grouping: FrontierGrouping,
        points_xz_m: Vec<[f64; 2]>,
        groups: Vec<FrontierGroup>,
    },
    /// What the navigator remembers at a planning step, before it plans (with the map at the
    /// step and [`NavEvent::PlanningInputs`], what a replay of the step needs).
    MemorySnapshot {
        step: u32,
        memory: Box<NavMemory>,
    },
    /// Everything a planning step reads besides the map and the memory, before the views: the
    /// input of the planning seam ([`super::seam`]).
    PlanningInputs {
        step: u32,
        inputs: Box<PlanningInputs>,
    },
    /// The frontiers of one planning step with their views (before the planner answered).
    FrontierViews {
        step: u32,
        views: Vec<FrontierView>,
    },
    /// No view of this frontier could be made (its virtual viewpoint failed): it is not offered
    /// at this planning step.
    ViewpointFailed {
        step: u32,
        frontier_id: usize,
        error: String,
    },
    /// The composite image X and the prompt given to the planner.
    Composite {
        step: u32,
        image: Image<Rgb8>,
        prompt: String,
    },
    Planned {
        step: u32,
        frontiers: Vec<(usize, [f64; 2])>,
        answer: PlannerAnswer,
    },
    /// The planner gave no answer (the message never contains API keys); the nearest frontier
    /// was taken instead.
    PlannerFailed {
        step: u32,
        error: String,
    },
    /// A detection that became (or, re-verified, was considered for) the target goal.
    Detected {
        step: u32,
        category: String,
        pixels: u32,
        xz_m: [f64; 2],
    },
    /// A re-verification cycle on a candidate.
    Verified {
        step: u32,
        detection: Detection,
        centre_m: [f32; 3],
        verification: Verification,
    },
    NoFrontiers {
        step: u32,
    },
    /// The frontier being walked to was explored on the way (`replan_explored_frontiers`).
    FrontierExplored {
        step: u32,
        xz_m: [f64; 2],
    },
    /// Nothing left to explore: the agent walks again to a target it gave up on.
    TargetRetried {
        step: u32,
        xz_m: [f64; 2],
    },
    /// The planner is asked again on the way to this frontier (`replan_interval_steps`).
    Replanned {
        step: u32,
        xz_m: [f64; 2],
    },
    /// Frontiers exist but no guidance trajectory reaches any of them.
    Unreachable {
        step: u32,
        frontiers: usize,
    },
    /// The target detected beyond the depth range in consecutive frames ([`crate::sighting`]);
    /// `replanned`: the planner is asked again at once.
    /// `approach_xz_m`: the point on its ray walked to (`sighting.approach`).
    Sighted {
        step: u32,
        sighting: Sighting,
        replanned: bool,
        approach_xz_m: Option<[f64; 2]>,
    },
    /// The action of step `step` and why it was taken (one per step, the last event of it).
    Acted {
        step: u32,
        action: Action,
        cause: ActionCause,
    },
    /// An object other than the target first seen beyond the depth range (`sighting.context`;
    /// later frames renew its ray without an event, [`super::Navigator::context_sightings`] has the
    /// latest).
    ContextSighted {
        step: u32,
        sighting: Sighting,
    },
    /// Ground truth at the end of step `step` from the episode's runner (`gsnav run`, `eval`).
    Metrics {
        step: u32,
        metrics: StepMetrics,
    },
}

impl NavEvent {
    /// Every variant's name, in declaration order ([`Self::kind`]).
    pub const KINDS: [&'static str; 25] = [
        "Observed",
        "MapUpdated",
        "Detections",
        "DetectorFailed",
        "Panorama",
        "ActivePerception",
        "Frontiers",
        "MemorySnapshot",
        "PlanningInputs",
        "FrontierViews",
        "ViewpointFailed",
        "Composite",
        "Planned",
        "PlannerFailed",
        "Detected",
        "Verified",
        "NoFrontiers",
        "FrontierExplored",
        "TargetRetried",
        "Replanned",
        "Unreachable",
        "Sighted",
        "Acted",
        "ContextSighted",
        "Metrics",
    ];

    /// The variant's name (a recording's channel per kind).
    #[must_use]
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Observed { .. } => "Observed",
            Self::MapUpdated { .. } => "MapUpdated",
            Self::Detections { .. } => "Detections",
            Self::DetectorFailed { .. } => "DetectorFailed",
            Self::Panorama { .. } => "Panorama",
            Self::ActivePerception { .. } => "ActivePerception",
            Self::Frontiers { .. } => "Frontiers",
            Self::MemorySnapshot { .. } => "MemorySnapshot",
            Self::PlanningInputs { .. } => "PlanningInputs",
            Self::FrontierViews { .. } => "FrontierViews",
            Self::ViewpointFailed { .. } => "ViewpointFailed",
            Self::Composite { .. } => "Composite",
            Self::Planned { .. } => "Planned",
            Self::PlannerFailed { .. } => "PlannerFailed",
            Self::Detected { .. } => "Detected",
            Self::Verified { .. } => "Verified",
            Self::NoFrontiers { .. } => "NoFrontiers",
            Self::FrontierExplored { .. } => "FrontierExplored",
            Self::TargetRetried { .. } => "TargetRetried",
            Self::Replanned { .. } => "Replanned",
            Self::Unreachable { .. } => "Unreachable",
            Self::Sighted { .. } => "Sighted",
            Self::Acted { .. } => "Acted",
            Self::ContextSighted { .. } => "ContextSighted",
            Self::Metrics { .. } => "Metrics",
        }
    }

    /// The step the event belongs to (every event carries one).
    #[must_use]
    pub fn step(&self) -> u32 {
        match self {
            Self::Observed { step, .. }
            | Self::MapUpdated { step, .. }
            | Self::Detections { step, .. }
            | Self::DetectorFailed { step, .. }
            | Self::Panorama { step, .. }
            | Self::ActivePerception { step, .. }
            | Self::Frontiers { step, .. }
            | Self::MemorySnapshot { step, .. }
            | Self::PlanningInputs { step, .. }
            | Self::FrontierViews { step, .. }
            | Self::ViewpointFailed { step, .. }
            | Self::Composite { step, .. }
            | Self::Planned { step, .. }
            | Self::PlannerFailed { step, .. }
            | Self::Detected { step, .. }
            | Self::Verified { step, .. }
            | Self::NoFrontiers { step }
            | Self::FrontierExplored { step, .. }
            | Self::TargetRetried { step, .. }
            | Self::Replanned { step, .. }
            | Self::Unreachable { step, .. }
            | Self::Sighted { step, .. }
            | Self::Acted { step, .. }
            | Self::ContextSighted { step, .. }
            | Self::Metrics { step, .. } => *step,
        }
    }
}
