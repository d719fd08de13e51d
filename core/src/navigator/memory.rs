//! What the navigator remembers between steps ([`NavMemory`]): one serialisable value,
//! snapshotted at every planning step ([`super::NavEvent::MemorySnapshot`]) so that a replay
//! of the step knows what the navigator knew. The map is not in it (it is rebuilt from the
//! [`crate::mapping::MapDelta`]s), nor the configuration or the planner.

use crate::action::Action;
use crate::exploration::MapExtent;
use crate::sighting::{ContextSightings, SightingTracker};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// What the navigator is heading for.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Goal {
    /// A representative frontier (id, floor point x, z).
    Frontier { id: usize, xz_m: [f64; 2] },
    /// A detected target (floor point x, z).
    Target { xz_m: [f64; 2] },
    /// A point on a sighting's ray, from where the sighted target should lie in the depth
    /// range (`sighting.approach`).
    Sighting { xz_m: [f64; 2] },
}

impl Goal {
    /// The goal's floor point (x, z).
    #[must_use]
    pub fn xz_m(&self) -> [f64; 2] {
        match *self {
            Self::Frontier { xz_m, .. } | Self::Target { xz_m } | Self::Sighting { xz_m } => xz_m,
        }
    }
}

/// A candidate the verifier left: its instance (when the detector knows it) or its centre, and
/// the detection's pixels at the time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rejection {
    pub instance: Option<u32>,
    pub centre_xz_m: [f64; 2],
    pub pixels: u32,
}

/// Everything the navigator carries from one step to the next, apart from the map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NavMemory {
    /// Steps taken so far.
    pub steps: u32,
    /// The exploration map's extent, fixed at the first observation.
    pub extent: Option<MapExtent>,
    /// Floor positions (x, z) of the agent, one per step.
    pub history_xz_m: Vec<[f64; 2]>,
    pub goal: Option<Goal>,
    /// Actions queued by active perception (or the full turn that replaces it).
    pub pending: VecDeque<Action>,
    /// The step of the last planner decision (for `replan_interval_steps`).
    pub planned_at_step: u32,
    /// Look around before the next planning step (at the start and at reached frontiers).
    pub need_look_around: bool,
    /// Frontiers given up on or reached; not offered again until none is left.
    pub failed_frontiers: Vec<[f64; 2]>,
    /// The frontier goal last seen explored on the way, until the next planning step reads it
    /// (`FrontierFacts::from_explored_goal_m`).
    pub explored_goal_xz_m: Option<[f64; 2]>,
    /// Targets given up on (unreachable or no progress); detections near them are ignored.
    pub failed_targets: Vec<[f64; 2]>,
    /// Centre of the target object being approached, and its instance when known.
    pub target_centre_xz_m: Option<[f64; 2]>,
    pub target_instance: Option<u32>,
    /// Where the agent stood when the target goal last moved.
    pub target_refined_at_xz_m: Option<[f64; 2]>,
    /// Given-up targets walked to again (`target_retries`).
    pub target_retries: u32,
    /// Candidates the verifier left, with the pixels they had then.
    pub rejected: Vec<Rejection>,
    /// Steps since the distance to the current goal last improved, and the best distance
    /// (infinite before the first step toward a goal).
    pub stalled_steps: u32,
    #[serde(with = "nonfinite_f64")]
    pub best_goal_distance_m: f64,
    /// Turns in place in a row with nothing to explore.
    pub idle_turns: u32,
    /// Depthless detections of the target and the sightings made of them.
    pub sightings: SightingTracker,
    /// Other objects seen beyond the depth range (`sighting.context`).
    pub context_sightings: ContextSightings,
    /// Frames in a row on which the detector failed.
    pub detector_failures_in_a_row: u32,
}

impl Default for NavMemory {
    fn default() -> Self {
        Self {
            steps: 0,
            extent: None,
            history_xz_m: Vec::new(),
            goal: None,
            pending: VecDeque::new(),
            planned_at_step: 0,
            need_look_around: true,
            failed_frontiers: Vec::new(),
            explored_goal_xz_m: None,
            failed_targets: Vec::new(),
            target_centre_xz_m: None,
            target_instance: None,
            target_refined_at_xz_m: None,
            target_retries: 0,
            rejected: Vec::new(),
            stalled_steps: 0,
            best_goal_distance_m: f64::INFINITY,
            idle_turns: 0,
            sightings: SightingTracker::default(),
            context_sightings: ContextSightings::default(),
            detector_failures_in_a_row: 0,
        }
    }
}

/// An `f64` that may be infinite or NaN, which JSON numbers cannot hold: finite values are
/// numbers, the others the strings `"inf"`, `"-inf"` and `"nan"`.
pub mod nonfinite_f64 {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else if v.is_nan() {
            s.serialize_str("nan")
        } else if *v > 0.0 {
            s.serialize_str("inf")
        } else {
            s.serialize_str("-inf")
        }
    }

    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Repr {
        Number(f64),
        Text(String),
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        match Repr::deserialize(d)? {
            Repr::Number(v) => Ok(v),
            Repr::Text(t) => match t.as_str() {
                "inf" => Ok(f64::INFINITY),
                "-inf" => Ok(f64::NEG_INFINITY),
                "nan" => Ok(f64::NAN),
                other => Err(serde::de::Error::custom(format!("expected a number, \"inf\", \"-inf\" or \"nan\", got \"{other}\""))),
            },
        }
    }
}
