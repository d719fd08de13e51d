//! Offline planners behind the same [`Planner`] trait and [`PlannerAnswer`] as the VLM:
//! - `prior`: the offline default. It reads what each frontier's FPV shows (categories from the
//!   detector or the map's semantic channel, with their pixel shares), the unobserved share and
//!   the path length, and scores frontiers with a room/object co-occurrence prior. It is a
//!   heuristic, and its answer says so and says what it used.
//! - `nearest`: the frontier with the shortest guidance trajectory.
//! - `random`: a uniformly random frontier (the paper's "Random" row), seeded.

use super::{FrontierObservation, Planner, PlannerAnswer, PlannerError, PlanningQuery};
use crate::detect::objectnav_category;

/// How strongly seeing `context` suggests `target` is near (0 none .. 1 strong), for the HM3D
/// categories. A hand-made table of common-sense co-occurrences in homes (beds in bedrooms with
/// nightstands and wardrobes; toilets in bathrooms with sinks and bathtubs; TVs and sofas
/// together in living rooms; chairs with tables); it is a heuristic, not learnt.
#[must_use]
pub fn co_occurrence(target: &str, context: &str) -> f32 {
    let t = objectnav_category(target);
    let c = objectnav_category(context);
    if t == c {
        return 1.0;
    }
    let table: &[(&str, &[(&str, f32)])] = &[
        ("bed", &[("pillow", 0.8), ("nightstand", 0.8), ("wardrobe", 0.6), ("cabinet", 0.3), ("lamp", 0.3), ("chest_of_drawers", 0.6)]),
        ("toilet", &[("sink", 0.8), ("bathtub", 0.8), ("shower", 0.8), ("towel", 0.7), ("mirror", 0.4)]),
        ("tv_monitor", &[("sofa", 0.8), ("tv_stand", 0.9), ("cabinet", 0.3), ("table", 0.3), ("shelf", 0.3), ("chair", 0.2)]),
        ("sofa", &[("tv_monitor", 0.8), ("tv_stand", 0.6), ("table", 0.4), ("plant", 0.3), ("shelf", 0.3), ("cushion", 0.7)]),
        ("chair", &[("table", 0.8), ("desk", 0.7), ("counter", 0.4), ("sofa", 0.3), ("tv_monitor", 0.2), ("shelf", 0.2)]),
        ("plant", &[("sofa", 0.3), ("table", 0.3), ("window", 0.3), ("shelf", 0.3), ("chair", 0.2), ("bed", 0.2)]),
    ];
    table
        .iter()
        .find(|(k, _)| *k == t)
        .and_then(|(_, row)| row.iter().find(|(k, _)| *k == c).map(|(_, v)| *v))
        .unwrap_or(0.0)
}

/// Weights of the prior planner's score.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PriorWeights {
    /// Per unit of co-occurrence x sqrt(pixel share) of what the FPV shows.
    pub evidence: f32,
    /// Per unit of unobserved share (new space to explore).
    pub unobserved: f32,
    /// Per metre of path.
    pub distance_per_m: f32,
}

impl Default for PriorWeights {
    fn default() -> Self {
        Self { evidence: 4.0, unobserved: 1.0, distance_per_m: 0.15 }
    }
}

fn facts_for(q: &PlanningQuery) -> Result<Vec<&super::FrontierFacts>, PlannerError> {
    if q.frontier_ids.is_empty() {
        return Err(PlannerError::NoFrontiers);
    }
    Ok(q.frontier_ids.iter().filter_map(|id| q.frontiers.iter().find(|f| f.frontier_id == *id)).collect())
}

/// The co-occurrence prior planner (see the module doc).
#[derive(Clone, Debug, Default)]
pub struct PriorPlanner {
    pub weights: PriorWeights,
}

impl Planner for PriorPlanner {
    fn name(&self) -> String {
        "prior (co-occurrence heuristic, not a VLM)".into()
    }

    fn choose(&mut self, q: &PlanningQuery) -> Result<PlannerAnswer, PlannerError> {
        let facts = facts_for(q)?;
        let w = self.weights;
        let mut per_frontier = Vec::new();
        let mut best: Option<(usize, f32)> = None;
        for f in &facts {
            let mut evidence = 0.0f32;
            let mut seen = Vec::new();
            for (cat, share) in &f.categories_seen {
                let c = co_occurrence(&q.target_category, cat);
                if c > 0.0 {
                    evidence += c * share.max(0.0).sqrt();
                }
                seen.push(format!("{cat} {:.0}%", share * 100.0));
            }
            let score = w.evidence * evidence + w.unobserved * f.unobserved_share - w.distance_per_m * f.path_length_m;
            let description = format!(
                "sees [{}]; {:.0}% unobserved; {:.1} m away; evidence for {} {:.2}",
                seen.join(", "),
                f.unobserved_share * 100.0,
                f.path_length_m,
                q.target_category,
                evidence
            );
            per_frontier.push(FrontierObservation { frontier_id: f.frontier_id, description, score: Some(score) });
            if best.is_none_or(|(_, s)| score > s) {
                best = Some((f.frontier_id, score));
            }
        }
        let chosen = best.map(|(id, _)| id).or_else(|| q.frontier_ids.first().copied());
        let reasoning = match best {
            Some((id, s)) => format!(
                "Heuristic (not a VLM): score = {} x co-occurrence evidence of what each FPV shows + {} x unobserved share - {} x path metres, using the detector's categories per frontier; frontier {id} scores highest ({s:.2}).",
                w.evidence, w.unobserved, w.distance_per_m
            ),
            None => "Heuristic (not a VLM): no facts were given for the offered frontiers; taking the first.".into(),
        };
        let raw_text = serde_json::to_string(&per_frontier).unwrap_or_default();
        Ok(PlannerAnswer { per_frontier, reasoning, chosen_frontier: chosen, confidence: None, raw_text, planner: self.name() })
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
        })
    }
}
