//! Offline planners behind the same [`Planner`] trait and [`PlannerAnswer`] as the VLM:
//! - `prior`: the offline default. It reads what each frontier's FPV shows (categories from the
//!   detector or the map's semantic channel, with their pixel shares), the objects the map holds
//!   near the frontier, the unobserved share and the path length. The objects give a posterior
//!   over room kinds (a room/object co-occurrence table, tempered naive Bayes), and with it the
//!   chance that the region beyond holds the target: a sink makes a toilet likely, a bed makes it
//!   unlikely; the unexplored area beside the frontier says how much a visit can reveal. It is a
//!   heuristic, and its answer says so and says what it used.
//! - `nearest`: the frontier with the shortest guidance trajectory.
//! - `random`: a uniformly random frontier (the paper's "Random" row), seeded.

use super::{FrontierObservation, Planner, PlannerAnswer, PlannerError, PlanningQuery};
use crate::detect::objectnav_category;

/// Room kinds of the prior's room model.
pub const ROOM_KINDS: [&str; 7] = ["bedroom", "bathroom", "kitchen", "living_room", "dining_room", "office", "hallway"];

/// How common each room kind is among the rooms a frontier leads into (a prior, sums to 1).
pub const ROOM_PRIOR: [f32; 7] = [0.25, 0.15, 0.12, 0.15, 0.10, 0.10, 0.13];

/// Likelihood of a category the table does not list, in every room (uninformative: it cancels).
const UNLISTED: f32 = 0.1;

pub use crate::categories::is_structure;

/// P(a room of kind `room` (index into [`ROOM_KINDS`]) holds something of `category`): a
/// hand-made table of common sense about homes (beds in bedrooms with nightstands and
/// wardrobes; toilets in bathrooms with sinks and bathtubs; TVs and sofas in living rooms;
/// tables and chairs in dining rooms, kitchens and offices). A heuristic, not learnt;
/// categories it does not list get `UNLISTED` everywhere.
#[must_use]
pub fn room_likelihood(room: usize, category: &str) -> f32 {
    let c = objectnav_category(category);
    let row: &[(&str, f32)] = match ROOM_KINDS.get(room) {
        Some(&"bedroom") => &[
            ("bed", 0.95),
            ("pillow", 0.9),
            ("nightstand", 0.8),
            ("cabinet", 0.7),
            ("wardrobe", 0.6),
            ("chest_of_drawers", 0.5),
            ("lamp", 0.5),
            ("table", 0.3),
            ("chair", 0.3),
            ("shelf", 0.3),
            ("plant", 0.3),
            ("tv_monitor", 0.25),
            ("sofa", 0.1),
            ("counter", 0.02),
            ("sink", 0.02),
            ("toilet", 0.01),
            ("bathtub", 0.01),
        ],
        Some(&"bathroom") => &[
            ("toilet", 0.95),
            ("sink", 0.9),
            ("towel", 0.7),
            ("mirror", 0.6),
            ("bathtub", 0.5),
            ("shower", 0.5),
            ("cabinet", 0.4),
            ("counter", 0.2),
            ("shelf", 0.2),
            ("plant", 0.15),
            ("chair", 0.03),
            ("table", 0.03),
            ("tv_monitor", 0.02),
            ("sofa", 0.01),
            ("bed", 0.01),
        ],
        Some(&"kitchen") => &[
            ("counter", 0.95),
            ("refrigerator", 0.9),
            ("oven", 0.8),
            ("sink", 0.8),
            ("cabinet", 0.7),
            ("table", 0.6),
            ("chair", 0.6),
            ("plant", 0.3),
            ("shelf", 0.3),
            ("tv_monitor", 0.1),
            ("sofa", 0.03),
            ("bed", 0.01),
            ("toilet", 0.01),
        ],
        Some(&"living_room") => &[
            ("sofa", 0.95),
            ("tv_monitor", 0.8),
            ("table", 0.8),
            ("cushion", 0.7),
            ("plant", 0.6),
            ("chair", 0.5),
            ("shelf", 0.5),
            ("lamp", 0.5),
            ("cabinet", 0.4),
            ("counter", 0.05),
            ("bed", 0.03),
            ("sink", 0.02),
            ("toilet", 0.01),
        ],
        Some(&"dining_room") => &[
            ("table", 0.95),
            ("chair", 0.95),
            ("cabinet", 0.5),
            ("plant", 0.5),
            ("shelf", 0.3),
            ("counter", 0.1),
            ("tv_monitor", 0.1),
            ("sofa", 0.1),
            ("sink", 0.05),
            ("bed", 0.01),
            ("toilet", 0.01),
        ],
        Some(&"office") => &[
            ("desk", 0.9),
            ("table", 0.9),
            ("chair", 0.9),
            ("shelf", 0.7),
            ("tv_monitor", 0.6),
            ("cabinet", 0.5),
            ("plant", 0.4),
            ("sofa", 0.2),
            ("bed", 0.05),
            ("sink", 0.02),
            ("toilet", 0.01),
        ],
        Some(&"hallway") => &[
            ("plant", 0.3),
            ("cabinet", 0.2),
            ("shelf", 0.2),
            ("table", 0.1),
            ("chair", 0.1),
            ("sofa", 0.05),
            ("counter", 0.02),
            ("sink", 0.02),
            ("tv_monitor", 0.02),
            ("bed", 0.01),
            ("toilet", 0.01),
        ],
        _ => &[],
    };
    row.iter().find(|(k, _)| *k == c).map_or(UNLISTED, |(_, v)| *v)
}

/// Which room/object table the prior planner reads (`prior.room_model`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RoomModel {
    /// The hand-made table of common sense about homes ([`room_likelihood`], [`ROOM_PRIOR`]):
    /// for any home, and what a VLM would bring.
    #[default]
    CommonSense,
    /// The shares counted on gsnav's procedural houses 0-999 ([`GSNAV_HOUSES_SHARES`]): what
    /// a prior learnt from a training split of the simulator's homes knows (as L3MVN and PONI
    /// learn co-occurrence from training scenes). Evaluations use other houses (docs/evaluation.md).
    GsnavHouses,
}

/// The share of the rooms of each kind that are of that kind, over gsnav's houses 0-999
/// (`gsnav_sim::house::room_object_shares`; a core test recounts it).
pub const GSNAV_HOUSES_ROOM_SHARES: [f32; 7] = [0.223, 0.166, 0.166, 0.166, 0.055, 0.058, 0.166];

/// Per category, the share of the rooms of each kind (in [`ROOM_KINDS`] order) that hold at
/// least one object of it, over gsnav's houses 0-999 (`gsnav_sim::house::room_object_shares`;
/// a core test recounts it). The generator moves a tenth of its goal objects to rooms where
/// homes rarely have them, which is why beds turn up in 2-3 % of kitchens.
pub const GSNAV_HOUSES_SHARES: [(&str, [f32; 7]); 11] = [
    ("bed", [0.904, 0.032, 0.029, 0.033, 0.018, 0.017, 0.0]),
    ("cabinet", [1.0, 0.331, 0.407, 0.899, 0.622, 0.540, 0.0]),
    ("chair", [0.287, 0.009, 0.827, 0.377, 0.901, 0.991, 0.0]),
    ("counter", [0.0, 0.0, 0.998, 0.0, 0.0, 0.0, 0.0]),
    ("plant", [0.328, 0.207, 0.296, 0.684, 0.450, 0.509, 0.509]),
    ("shelf", [0.292, 0.0, 0.0, 0.531, 0.324, 1.0, 0.0]),
    ("sink", [0.0, 1.0, 0.998, 0.0, 0.0, 0.0, 0.0]),
    ("sofa", [0.028, 0.025, 0.017, 0.894, 0.027, 0.221, 0.0]),
    ("table", [0.275, 0.0, 0.825, 1.0, 0.901, 0.991, 0.0]),
    ("toilet", [0.020, 0.909, 0.025, 0.025, 0.015, 0.026, 0.0]),
    ("tv_monitor", [0.195, 0.034, 0.039, 0.899, 0.030, 0.023, 0.0]),
];

/// The least likelihood the counted table gives (a share of 0 over 1000 houses is not
/// impossibility: the map's labels are noisy and a house from outside the range may differ).
pub const COUNTED_FLOOR: f32 = 0.02;

impl RoomModel {
    /// P(room kind) before any evidence, over [`ROOM_KINDS`].
    #[must_use]
    pub fn room_prior(self) -> [f32; 7] {
        match self {
            Self::CommonSense => ROOM_PRIOR,
            Self::GsnavHouses => GSNAV_HOUSES_ROOM_SHARES,
        }
    }

    /// P(a room of kind `room` holds something of `category`); `UNLISTED` for categories
    /// the table does not list.
    #[must_use]
    pub fn likelihood(self, room: usize, category: &str) -> f32 {
        match self {
            Self::CommonSense => room_likelihood(room, category),
            Self::GsnavHouses => {
                let c = objectnav_category(category);
                GSNAV_HOUSES_SHARES
                    .iter()
                    .find(|(k, _)| *k == c)
                    .and_then(|(_, row)| row.get(room))
                    .map_or(UNLISTED, |v| v.clamp(COUNTED_FLOOR, 1.0 - COUNTED_FLOOR))
            }
        }
    }

    /// The room posterior given soft evidence: `evidence` holds (category, weight in [0, 1])
    /// pairs, a weight of 1 meaning "certainly present", 0 "not seen". Each category multiplies
    /// the prior by `likelihood^weight` (a tempered naive Bayes); structure categories are
    /// ignored.
    #[must_use]
    pub fn posterior(self, evidence: &[(String, f32)]) -> [f32; 7] {
        let prior = self.room_prior();
        let mut log_p: [f32; 7] = std::array::from_fn(|r| prior[r].ln());
        for (category, weight) in evidence {
            let c = objectnav_category(category);
            if is_structure(&c) {
                continue;
            }
            if !(*weight > 0.0) {
                continue;
            }
            let w = weight.min(1.0);
            for (r, lp) in log_p.iter_mut().enumerate() {
                *lp += w * self.likelihood(r, &c).ln();
            }
        }
        let max = log_p.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let mut p = log_p.map(|l| (l - max).exp());
        let sum: f32 = p.iter().sum();
        for v in &mut p {
            *v /= sum;
        }
        p
    }

    /// P(the region beyond a frontier holds `target`) under the room posterior of `evidence`.
    #[must_use]
    pub fn target_probability(self, target: &str, evidence: &[(String, f32)]) -> f32 {
        let posterior = self.posterior(evidence);
        posterior.iter().enumerate().map(|(r, p)| p * self.likelihood(r, target)).sum()
    }
}

/// [`RoomModel::posterior`] of the common-sense table.
#[must_use]
pub fn room_posterior(evidence: &[(String, f32)]) -> [f32; 7] {
    RoomModel::CommonSense.posterior(evidence)
}

/// [`RoomModel::target_probability`] of the common-sense table.
#[must_use]
pub fn target_probability(target: &str, evidence: &[(String, f32)]) -> f32 {
    RoomModel::CommonSense.target_probability(target, evidence)
}

/// Weights of the prior planner's score (`[navigator.prior]` in a config file).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PriorWeights {
    /// The room/object table behind `room` and `room_log_odds` (gsnav's option: the paper's
    /// VLM brings its own common sense).
    pub room_model: RoomModel,
    /// Per unit of the target's own presence (the target seen in the FPV or the map nearby).
    pub target_seen: f32,
    /// Per unit of P(target | room posterior) above the prior's value (room/object evidence).
    pub room: f32,
    /// Per nat of ln(P(target | room posterior) / P(target | no evidence)): the room evidence
    /// as a weight of evidence, so that "a bedroom makes a toilet 15 times less likely" counts
    /// as much as "a sink makes it 6 times more likely" (the linear `room` term gives the first
    /// -0.14 and the second +0.75). gsnav's option; 0 (the default) leaves it out.
    pub room_log_odds: f32,
    /// When a sighting of the target (detected beyond the depth range) points through the
    /// frontier (gsnav's addition; 0 ignores sightings).
    pub target_sighted: f32,
    /// Per unit of the FPV's unobserved share.
    pub unobserved: f32,
    /// The share above which more unobserved pixels earn no more (gsnav's option; 1, the
    /// default, leaves the share uncapped). The paper's opacity loss says an FPV with too much
    /// unobserved space hinders analysis: an all-unobserved view shows that the frontier is
    /// unexplored, not that more lies behind it than behind a half-unobserved one.
    pub unobserved_cap: f32,
    /// Per m^2 of unexplored area next to the frontier, up to `unknown_area_cap_m2`.
    pub unknown_area_per_m2: f32,
    /// The most unexplored area a frontier is credited with (m^2); why 30: docs/configuration.md.
    pub unknown_area_cap_m2: f32,
    /// Explaining away (gsnav's option; 0, the default, leaves it out): a positive room gain
    /// counts in proportion to the unexplored area beside the frontier, fully from this many
    /// m^2 on. Objects mapped near a frontier say what room it lies in; when most of that
    /// room is already seen and the target was not in it, little of the room is left to hold
    /// the target, and the evidence should promise less.
    pub room_full_unknown_m2: f32,
    /// Per metre of path.
    pub distance_per_m: f32,
    /// Per degree the agent turns to set off along the frontier's trajectory
    /// (`FrontierFacts::turn_deg`; gsnav's addition). A turn is a step as a forward move is:
    /// 0.00125 makes a 30 deg turn cost what 0.25 m of path does at `distance_per_m` 0.15.
    pub turn_per_deg: f32,
    /// For the frontier nearest what was left of the region being explored: `continuation *
    /// exp(-d / continuation_scale_m)`, d the frontier's distance to the goal just seen
    /// explored on the way (`FrontierFacts::from_explored_goal_m`; gsnav's addition, 0 leaves
    /// it out). The planner chose that region on what it knew then; the walk there revealed
    /// little beyond it, so its remaining frontiers are hopped away from less readily.
    pub continuation: f32,
    /// Distance at which the continuation bonus falls to 37 % (metres).
    pub continuation_scale_m: f32,
    /// FPV pixel share at which a category counts as 63 % present (weight 1 - exp(-share / s)).
    pub share_scale: f32,
    /// Distance at which an object mapped near the frontier counts as 37 % present
    /// (weight exp(-d / s)).
    pub near_scale_m: f32,
    /// How present a category counts when objects of it were seen beyond the depth range in
    /// the frontier's direction (`FrontierFacts::categories_beyond`; 0 ignores them).
    pub beyond: f32,
}

impl Default for PriorWeights {
    fn default() -> Self {
        Self {
            room_model: RoomModel::CommonSense,
            target_seen: 4.0,
            room: 1.5,
            room_log_odds: 0.0,
            target_sighted: 3.0,
            unobserved: 0.5,
            unobserved_cap: 1.0,
            unknown_area_per_m2: 0.04,
            unknown_area_cap_m2: 30.0,
            room_full_unknown_m2: 0.0,
            distance_per_m: 0.15,
            turn_per_deg: 0.0,
            continuation: 0.0,
            continuation_scale_m: 1.5,
            share_scale: 0.01,
            near_scale_m: 1.5,
            beyond: 0.7,
        }
    }
}

impl PriorWeights {
    /// The first bad value, as (`prior.<field>`, why): weights finite and >= 0, scales > 0.
    #[must_use]
    pub fn first_invalid(&self) -> Option<(&'static str, String)> {
        for (field, v) in [
            ("prior.target_seen", self.target_seen),
            ("prior.room", self.room),
            ("prior.room_log_odds", self.room_log_odds),
            ("prior.target_sighted", self.target_sighted),
            ("prior.unobserved", self.unobserved),
            ("prior.unknown_area_per_m2", self.unknown_area_per_m2),
            ("prior.unknown_area_cap_m2", self.unknown_area_cap_m2),
            ("prior.room_full_unknown_m2", self.room_full_unknown_m2),
            ("prior.distance_per_m", self.distance_per_m),
            ("prior.turn_per_deg", self.turn_per_deg),
            ("prior.continuation", self.continuation),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Some((field, format!("{v} must be finite and >= 0")));
            }
        }
        if !(self.unobserved_cap.is_finite() && (0.0..=1.0).contains(&self.unobserved_cap)) {
            return Some(("prior.unobserved_cap", format!("{} must be in [0, 1] (a share)", self.unobserved_cap)));
        }
        if !(self.beyond.is_finite() && (0.0..=1.0).contains(&self.beyond)) {
            return Some(("prior.beyond", format!("{} must be in [0, 1] (a presence)", self.beyond)));
        }
        for (field, v) in
            [("prior.share_scale", self.share_scale), ("prior.near_scale_m", self.near_scale_m), ("prior.continuation_scale_m", self.continuation_scale_m)]
        {
            if !(v.is_finite() && v > 0.0) {
                return Some((field, format!("{v} must be finite and > 0")));
            }
        }
        None
    }
}

fn facts_for(q: &PlanningQuery) -> Result<Vec<&super::FrontierFacts>, PlannerError> {
    if q.frontier_ids.is_empty() {
        return Err(PlannerError::NoFrontiers);
    }
    Ok(q.frontier_ids.iter().filter_map(|id| q.frontiers.iter().find(|f| f.frontier_id == *id)).collect())
}

/// The room/object co-occurrence prior planner (see the module doc).
#[derive(Clone, Debug, Default)]
pub struct PriorPlanner {
    pub weights: PriorWeights,
}

/// What the prior planner's score is made of for one frontier: the score is the dot product of
/// these with [`PriorWeights`] ([`PriorTerms::score`]). Kept apart so the viewer can show the
/// breakdown and `gsnav eval --decisions` can log it beside the oracle's choice.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PriorTerms {
    /// Presence of the target itself in the frontier's evidence, in [0, 1].
    pub target_presence: f32,
    /// P(target | room posterior from the other objects) minus its prior value.
    pub room_gain: f32,
    /// ln(P(target | room posterior from the other objects) / its prior value).
    #[serde(default)]
    pub room_log_ratio: f32,
    /// 1 when a sighting of the target points through the frontier, else 0.
    #[serde(default)]
    pub target_sighted: f32,
    /// P(target | room posterior from the other objects).
    pub p_target_from_context: f32,
    /// The room posterior from the other objects (over [`ROOM_KINDS`]).
    pub room_posterior: [f32; 7],
    /// The FPV's unobserved share (as given: a NaN share makes the score NaN, which never wins).
    pub unobserved_share: f32,
    /// Unexplored m^2 beside the frontier, capped at `unknown_area_cap_m2` (NaN counts as 0).
    pub unknown_area_m2: f32,
    /// Path length (m).
    pub path_length_m: f32,
    /// The turn onto the trajectory (degrees).
    #[serde(default)]
    pub turn_deg: f32,
    /// exp(-d / continuation_scale_m) for d the distance to the goal just seen explored on the
    /// way; 0 when there is none.
    #[serde(default)]
    pub continuation: f32,
}

impl PriorTerms {
    /// `target_seen * presence + room * gain' + room_log_odds * log_ratio + target_sighted *
    /// sighted + unobserved * min(share, unobserved_cap) + unknown_area_per_m2 * area -
    /// distance_per_m * path - turn_per_deg * turn + continuation * continuation`, where gain'
    /// is the room gain, a positive one times `min(1, area / room_full_unknown_m2)` when that
    /// is set (explaining away).
    #[must_use]
    pub fn score(&self, w: &PriorWeights) -> f32 {
        let room_gain = if w.room_full_unknown_m2 > 0.0 && self.room_gain > 0.0 {
            self.room_gain * (self.unknown_area_m2 / w.room_full_unknown_m2).clamp(0.0, 1.0)
        } else {
            self.room_gain
        };
        // `>` keeps a NaN share NaN (`f32::min` would turn it into the cap).
        let unobserved = if self.unobserved_share > w.unobserved_cap { w.unobserved_cap } else { self.unobserved_share };
        w.target_seen * self.target_presence
            + w.room * room_gain
            + w.room_log_odds * self.room_log_ratio
            + w.target_sighted * self.target_sighted
            + w.unobserved * unobserved
            + w.unknown_area_per_m2 * self.unknown_area_m2
            - w.distance_per_m * self.path_length_m
            - w.turn_per_deg * self.turn_deg
            + w.continuation * self.continuation
    }
}

impl PriorPlanner {
    /// The score's terms for a frontier of a search for `target` (an ObjectNav category).
    #[must_use]
    pub fn terms(&self, target: &str, f: &super::FrontierFacts) -> PriorTerms {
        let target = objectnav_category(target);
        let evidence = self.evidence(f);
        let target_presence = evidence.iter().find(|(c, _)| *c == target).map_or(0.0, |(_, v)| *v);
        let context: Vec<(String, f32)> = evidence.iter().filter(|(c, _)| *c != target).cloned().collect();
        let model = self.weights.room_model;
        let p_target_from_context = model.target_probability(&target, &context);
        let p_target_prior = model.target_probability(&target, &[]);
        // NaN facts count as 0 (`max` / `min` return the number where one side is NaN).
        PriorTerms {
            target_presence,
            room_gain: p_target_from_context - p_target_prior,
            // Both are sums of positive table entries (> 0), so the ratio is finite.
            room_log_ratio: (p_target_from_context / p_target_prior).ln(),
            target_sighted: if f.target_sightings > 0 { 1.0 } else { 0.0 },
            p_target_from_context,
            room_posterior: model.posterior(&context),
            unobserved_share: f.unobserved_share,
            unknown_area_m2: f.unknown_area_m2.max(0.0).min(self.weights.unknown_area_cap_m2),
            path_length_m: f.path_length_m,
            turn_deg: f.turn_deg,
            // A NaN distance is no continuation.
            continuation: f.from_explored_goal_m.filter(|d| d.is_finite()).map_or(0.0, |d| (-d.max(0.0) / self.weights.continuation_scale_m.max(1e-6)).exp()),
        }
    }

    /// The frontier's evidence: every object category in its FPV (weighted by pixel share),
    /// mapped near it (weighted by distance) or seen beyond the depth range in its direction
    /// (weight `beyond`), the largest weight where several.
    fn evidence(&self, f: &super::FrontierFacts) -> Vec<(String, f32)> {
        let w = self.weights;
        let mut out: Vec<(String, f32)> = Vec::new();
        let mut add = |category: &str, weight: f32| {
            let c = objectnav_category(category);
            if is_structure(&c) || !(weight > 0.0) {
                return;
            }
            match out.iter_mut().find(|(k, _)| *k == c) {
                Some((_, v)) => *v = v.max(weight),
                None => out.push((c, weight)),
            }
        };
        // A NaN share or distance is no evidence (not "certainly present").
        for (c, share) in f.categories_seen.iter().filter(|(_, s)| s.is_finite()) {
            add(c, 1.0 - (-share.max(0.0) / w.share_scale.max(1e-6)).exp());
        }
        for (c, d) in f.categories_near.iter().filter(|(_, d)| d.is_finite()) {
            add(c, (-d.max(0.0) / w.near_scale_m.max(1e-6)).exp());
        }
        for (c, n) in &f.categories_beyond {
            if *n > 0 {
                add(c, w.beyond);
            }
        }
        out.sort_by(|a, b| a.0.cmp(&b.0));
        out
    }
}

impl Planner for PriorPlanner {
    fn name(&self) -> String {
        "prior (room/object co-occurrence heuristic, not a VLM)".into()
    }

    fn choose(&mut self, q: &PlanningQuery) -> Result<PlannerAnswer, PlannerError> {
        let facts = facts_for(q)?;
        let w = self.weights;
        if let Some((field, why)) = w.first_invalid() {
            return Err(PlannerError::Config { field, why });
        }
        let target = objectnav_category(&q.target_category);
        let mut per_frontier = Vec::new();
        let mut best: Option<(usize, f32)> = None;
        for f in &facts {
            let t = self.terms(&target, f);
            let score = t.score(&w);
            let (room, room_p) = t.room_posterior.iter().enumerate().fold((0, 0.0), |acc, (r, p)| if *p > acc.1 { (r, *p) } else { acc });
            let description = format!(
                "sees [{}]; near [{}]; beyond [{}]; likely {} ({:.0}%); {target} itself {:.2}{}; P({target} | the other objects) {:.2} (prior {:.2}); {:.0}% unobserved; {:.1} m^2 unexplored beside it; {:.1} m away, a {:.0} deg turn first{}",
                f.categories_seen.iter().map(|(c, s)| format!("{c} {:.0}%", s * 100.0)).collect::<Vec<_>>().join(", "),
                f.categories_near.iter().map(|(c, d)| format!("{c} {d:.1} m")).collect::<Vec<_>>().join(", "),
                f.categories_beyond.iter().map(|(c, n)| if *n > 1 { format!("{c} x{n}") } else { c.clone() }).collect::<Vec<_>>().join(", "),
                ROOM_KINDS[room],
                room_p * 100.0,
                t.target_presence,
                if f.target_sightings > 0 {
                    format!(" (and sighted beyond the depth range in its direction {} time(s))", f.target_sightings)
                } else {
                    String::new()
                },
                t.p_target_from_context,
                t.p_target_from_context - t.room_gain,
                f.unobserved_share * 100.0,
                f.unknown_area_m2,
                f.path_length_m,
                f.turn_deg,
                f.from_explored_goal_m.map_or(String::new(), |d| format!("; {d:.1} m from the frontier just explored on the way")),
            );
            per_frontier.push(FrontierObservation { frontier_id: f.frontier_id, description, score: Some(score) });
            if score.is_finite() && best.is_none_or(|(_, s)| score > s) {
                best = Some((f.frontier_id, score));
            }
        }
        let chosen = best.map(|(id, _)| id).or_else(|| q.frontier_ids.first().copied());
        let reasoning = match best {
            Some((id, s)) => format!(
                "Heuristic (not a VLM): score = {} x presence of the {target} itself + {} x (P({target} | {} room posterior from the objects each FPV shows, the map holds near the frontier and were seen beyond the depth range in its direction) - prior){}{} + {} x (a {target} sighted beyond the depth range in the frontier's direction) + {} x FPV unobserved share + {} x unexplored m^2 beside the frontier (at most {}) - {} x path metres{}{}; frontier {id} scores highest ({s:.2}).",
                w.target_seen,
                w.room,
                match w.room_model {
                    RoomModel::CommonSense => "common-sense",
                    RoomModel::GsnavHouses => "gsnav-houses-counted",
                },
                if w.room_full_unknown_m2 > 0.0 {
                    format!(" (a gain times the unexplored m^2 beside the frontier / {}, at most 1)", w.room_full_unknown_m2)
                } else {
                    String::new()
                },
                if w.room_log_odds > 0.0 { format!(" + {} x ln(that P / prior)", w.room_log_odds) } else { String::new() },
                w.target_sighted,
                w.unobserved,
                w.unknown_area_per_m2,
                w.unknown_area_cap_m2,
                w.distance_per_m,
                if w.turn_per_deg > 0.0 { format!(" - {} x degrees turned to set off", w.turn_per_deg) } else { String::new() },
                if w.continuation > 0.0 {
                    format!(" + {} x exp(-metres from the frontier just explored on the way / {})", w.continuation, w.continuation_scale_m)
                } else {
                    String::new()
                }
            ),
            None => "Heuristic (not a VLM): no facts were given for the offered frontiers; taking the first.".into(),
        };
        let raw_text = serde_json::to_string(&per_frontier).unwrap_or_default();
        Ok(PlannerAnswer { per_frontier, reasoning, chosen_frontier: chosen, confidence: None, raw_text, planner: self.name(), usage: None })
    }
}

/// The nearest-frontier baseline.
#[derive(Clone, Copy, Debug, Default)]
pub struct NearestPlanner;

impl Planner for NearestPlanner {
    fn reads_views(&self) -> bool {
        false
    }

    fn name(&self) -> String {
        "nearest".into()
    }

    fn choose(&mut self, q: &PlanningQuery) -> Result<PlannerAnswer, PlannerError> {
        let facts = facts_for(q)?;
        let best = facts.iter().min_by(|a, b| a.path_length_m.total_cmp(&b.path_length_m));
        let chosen = best.map(|f| f.frontier_id).or_else(|| q.frontier_ids.first().copied());
        let per_frontier = facts
            .iter()
            .map(|f| FrontierObservation { frontier_id: f.frontier_id, description: format!("{:.1} m away", f.path_length_m), score: Some(-f.path_length_m) })
            .collect();
        Ok(PlannerAnswer {
            per_frontier,
            reasoning: "Baseline: the frontier with the shortest guidance trajectory.".into(),
            chosen_frontier: chosen,
            confidence: None,
            raw_text: String::new(),
            planner: self.name(),
            usage: None,
        })
    }
}

/// The random-frontier baseline (SplitMix64, seeded: runs are reproducible).
#[derive(Clone, Copy, Debug)]
pub struct RandomPlanner {
    state: u64,
}

impl RandomPlanner {
    #[must_use]
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    fn next(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

impl Planner for RandomPlanner {
    fn reads_views(&self) -> bool {
        false
    }

    fn name(&self) -> String {
        "random".into()
    }

    fn choose(&mut self, q: &PlanningQuery) -> Result<PlannerAnswer, PlannerError> {
        if q.frontier_ids.is_empty() {
            return Err(PlannerError::NoFrontiers);
        }
        let k = (self.next() % q.frontier_ids.len() as u64) as usize;
        Ok(PlannerAnswer {
            per_frontier: Vec::new(),
            reasoning: "Baseline: a uniformly random frontier.".into(),
            chosen_frontier: Some(q.frontier_ids[k]),
            confidence: None,
            raw_text: String::new(),
            planner: self.name(),
            usage: None,
        })
    }
}
