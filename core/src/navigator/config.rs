//! The navigator's parameters ([`NavigatorConfig`]): every section's configuration and the
//! navigator's own values, with their validation. What each key means and where its default
//! comes from (the paper or gsnav) is tabled in `docs/configuration.md`.

use super::NavError;
use crate::active::ActiveConfig;
use crate::annotate::AnnotationConfig;
use crate::exploration::ExplorationConfig;
use crate::frontiers::{ClusterConfig, FrontierConfig};
use crate::local_planner::LocalPlannerConfig;
use crate::mapping::MappingConfig;
use crate::policy::prompts::PLANNER_V3;
use crate::sighting::SightingConfig;
use crate::trajectory::TrajectoryConfig;
use crate::verify::VerifyConfig;
use crate::viewpoint::ViewpointConfig;
use std::path::PathBuf;

/// The most cells a side of the exploration map may have (`map_size_m / cell_size_m`).
pub const MAX_MAP_SIDE_CELLS: f64 = 8192.0;

/// The fewest cells a side of the exploration map may have: a smaller map cannot hold a room.
pub const MIN_MAP_SIDE_CELLS: f64 = 16.0;

/// The most frontiers a planning step may offer.
pub const MAX_FRONTIERS: usize = 256;

/// The episode ends with [`NavError::Detector`] once the detector has failed on this many frames
/// in a row (a remote detector that is down or answers garbage): searching blind only wastes
/// the episode's steps (and, with a hung server, its timeout on every one).
pub const DETECTOR_FAILURES_IN_A_ROW_MAX: u32 = 10;

/// Navigator parameters.
#[allow(clippy::struct_excessive_bools)] // one switch per paper ablation
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NavigatorConfig {
    pub mapping: MappingConfig,
    pub exploration: ExplorationConfig,
    pub frontiers: FrontierConfig,
    pub clusters: ClusterConfig,
    pub trajectory: TrajectoryConfig,
    pub local: LocalPlannerConfig,
    pub active: ActiveConfig,
    pub viewpoint: ViewpointConfig,
    /// Use active perception (else a full turn in place) at the start and at reached frontiers.
    pub active_perception: bool,
    /// Side of the square exploration map, centred on the start (metres).
    pub map_size_m: f64,
    /// Camera height above the agent's feet (metres).
    pub camera_height_m: f32,
    /// A detection needs at least this many pixels to become the goal.
    pub min_target_pixels: u32,
    /// STOP when this close (metres, on the floor) to a target goal.
    pub stop_distance_m: f32,
    /// Radius around the agent treated as passable when not an obstacle (the floor the camera
    /// cannot see: 0.88 m / tan(31.5 deg) ~ 1.4 m for Habitat's camera).
    pub blind_radius_m: f64,
    /// Count the floor within `blind_radius_m` of the agent's start and current positions as
    /// explored when extracting frontiers and measuring the unexplored area beside them
    /// (non-obstacle cells only). The camera never sees that disc from where it stands; seen
    /// all round from farther away it would otherwise be an enclosed pocket, i.e. a hole
    /// frontier, around the agent (or behind it, at the start). Along the path the camera saw
    /// the floor ahead before the agent stood on it, so other positions are left alone: their
    /// discs may hold corners never seen (e.g. a bathroom corner beside its door).
    pub blind_floor_explored: bool,
    /// Plan again when the frontier being walked to has been explored on the way: no unknown
    /// cell is left within the frontier refinement radius (+ 2 cells) of its point, so nothing
    /// is left to see there (gsnav's choice; the paper plans when there is no goal, and a goal
    /// whose frontier is gone is none). Off: walk to the point first.
    pub replan_explored_frontiers: bool,
    /// While walking to a frontier, ask the planner again every this many steps (no
    /// look-around; the frontier being walked to stays on offer, so the planner may keep it).
    /// 0: the paper's rule, plan only when there is no goal. gsnav's option: what the agent sees
    /// on the way (objects mapped beside other frontiers) then reaches the planner before the
    /// goal is reached.
    pub replan_interval_steps: u32,
    /// Steps without getting 5 cm closer to the goal before giving it up.
    pub stall_steps: u32,
    /// Measure that progress along the local planner's path (its FMM field at the agent)
    /// rather than in a straight line (gsnav's choice). In a straight line, a goal behind a wall
    /// (a TV seen through a doorway from the start, whose way round leads away from it first)
    /// was given up after `stall_steps` of walking the right way.
    pub stall_progress_along_path: bool,
    /// Approach an object target on floor the map has observed: its goal disk (widened or not)
    /// is kept to observed floor cells when it holds any (gsnav's choice). Otherwise the disk of an
    /// object against an outer wall reaches past the wall into unseen space, which the planner
    /// treats as free, and the way there runs round the house (example: docs/configuration.md).
    pub target_goal_on_seen_floor: bool,
    /// A stalled target goal ends the episode with STOP when this close (metres).
    pub stall_stop_distance_m: f32,
    /// With nothing left to explore, walk again to a target given up on (its approach stalled
    /// or found no way on the map of then), up to this many times an episode; 0: STOP at once,
    /// as before. gsnav's choice: a target confirmed early and given up on was otherwise lost
    /// for the rest of the episode.
    pub target_retries: u32,
    /// FPV size for the planner's frontier views.
    pub fpv_width: u32,
    pub fpv_height: u32,
    /// Horizontal field of view of the FPVs (Habitat's camera: 79 deg).
    pub fpv_hfov_deg: f32,
    /// Visual prompts: the unobserved colour, the gaze point and the BEV annotations.
    pub annotation: AnnotationConfig,
    /// How frontier points are grouped into the frontiers offered: the paper's clustering, or
    /// for its "no clustering" ablation discrete frontier points (or L3MVN's connected pieces).
    pub frontier_grouping: FrontierGrouping,
    /// Where a cluster is offered (with the clusters grouping): the paper's point nearest the
    /// centroid of its points, or its point nearest the agent.
    pub cluster_representative: ClusterRepresentative,
    /// At most this many frontiers are offered, the shortest guidance trajectories first.
    pub max_frontiers: usize,
    /// Re-verify detections by rendered view changes (off: a detection with
    /// `min_target_pixels` is trusted; the paper's ablation).
    pub reverification: bool,
    pub verify: VerifyConfig,
    /// The target detected beyond the depth range ([`crate::sighting`]).
    pub sighting: SightingConfig,
    /// A candidate the verifier left is verified again only when it is seen with at least this
    /// many times the pixels it had then (closer, or less occluded), so a target first seen
    /// through a doorway or before the map held it is not lost for the episode, while a
    /// detector false positive is not re-checked on every frame.
    pub reverify_pixel_growth: f32,
    /// The offline planners weigh what an FPV shows by closeness to the gaze point (a Gaussian
    /// of this many FPV widths); with the gaze point switched off, all pixels weigh the same.
    pub gaze_sigma_share: f32,
    /// The offline planners also read the object categories the map holds within this
    /// horizontal distance of each frontier, and the unexplored area next to it within this
    /// distance (metres; 0 switches both off).
    pub context_radius_m: f32,
    /// Pool what the offline planners read about a frontier (the objects mapped near it, the
    /// unexplored area beside it, the sightings through it) over its frontier points, one every
    /// [`super::POOL_SPACING_M`], instead of reading them at its representative point. The
    /// paper's clustering models the frontiers of one region jointly. Off by default: the prior
    /// gained nothing from it (docs/configuration.md, docs/evaluation.md). The FPV is rendered
    /// toward the representative either way.
    pub pooled_facts: bool,
    /// The `prior` planner's score weights.
    pub prior: crate::policy::baselines::PriorWeights,
    /// Keep the annotated FPVs and the composite image in the events (for the viewer).
    pub keep_images: bool,
    /// Folder with the prompt templates (`None`: the copies of `core/prompts` built into the
    /// binary).
    pub prompt_dir: Option<PathBuf>,
    /// The VLM planner's template in `prompt_dir` ([`PLANNER_V3`]; `planner_v2.txt` or
    /// `planner_v1.txt` reproduce runs made with them, or name an edited copy).
    pub planner_prompt: String,
    /// The VLM verifier's template in `prompt_dir` (`verifier_v2.txt`; `verifier_v1.txt` for
    /// runs made with it).
    pub verifier_prompt: String,
}

impl Default for NavigatorConfig {
    fn default() -> Self {
        Self {
            // Insertion only, one candidate per 4x4 pixels: the backend (20 iterations) costs ~170 ms
            // per frame on 2 cores; enable it with `mapping.iterations` in a config file.
            mapping: MappingConfig { iterations: 0, stride: 4, ..MappingConfig::default() },
            exploration: ExplorationConfig::default(),
            frontiers: FrontierConfig::default(),
            clusters: ClusterConfig::default(),
            trajectory: TrajectoryConfig::default(),
            local: LocalPlannerConfig::default(),
            active: ActiveConfig::default(),
            viewpoint: ViewpointConfig::default(),
            active_perception: true,
            map_size_m: 30.0,
            camera_height_m: 0.88,
            min_target_pixels: 150,
            stop_distance_m: 0.8,
            blind_radius_m: 1.6,
            blind_floor_explored: true,
            replan_explored_frontiers: true,
            replan_interval_steps: 0,
            stall_steps: 25,
            stall_progress_along_path: true,
            target_goal_on_seen_floor: true,
            stall_stop_distance_m: 1.5,
            target_retries: 2,
            fpv_width: 96,
            fpv_height: 72,
            fpv_hfov_deg: 79.0,
            annotation: AnnotationConfig::default(),
            frontier_grouping: FrontierGrouping::Clusters,
            cluster_representative: ClusterRepresentative::Centroid,
            max_frontiers: 12,
            reverification: true,
            verify: VerifyConfig::default(),
            sighting: SightingConfig::default(),
            reverify_pixel_growth: 2.0,
            gaze_sigma_share: 0.25,
            context_radius_m: 3.0,
            pooled_facts: false,
            prior: crate::policy::baselines::PriorWeights::default(),
            keep_images: true,
            prompt_dir: None,
            planner_prompt: PLANNER_V3.into(),
            verifier_prompt: crate::policy::prompts::VERIFIER_V2.into(),
        }
    }
}

impl NavigatorConfig {
    /// Checks every section and the navigator's own values, naming the bad one.
    pub fn validate(&self) -> Result<(), NavError> {
        self.mapping.validate()?;
        self.exploration.validate()?;
        self.frontiers.validate()?;
        self.clusters.validate()?;
        self.trajectory.validate()?;
        self.local.validate()?;
        self.active.validate()?;
        self.viewpoint.validate()?;
        self.verify.validate()?;
        let bad = |field: &'static str, why: String| Err(NavError::Config { field, why });
        for (field, v) in [("map_size_m", self.map_size_m), ("blind_radius_m", self.blind_radius_m)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, format!("{v} must be finite and > 0"));
            }
        }
        for (field, v) in [
            ("camera_height_m", self.camera_height_m),
            ("stop_distance_m", self.stop_distance_m),
            ("stall_stop_distance_m", self.stall_stop_distance_m),
            ("gaze_sigma_share", self.gaze_sigma_share),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, format!("{v} must be finite and > 0"));
            }
        }
        if self.fpv_width < 8 || self.fpv_height < 8 || self.fpv_width > 4096 || self.fpv_height > 4096 {
            return bad("fpv_width", format!("{}x{} is not within 8x8 .. 4096x4096", self.fpv_width, self.fpv_height));
        }
        let side_cells = self.map_size_m / self.exploration.cell_size_m;
        if !(side_cells >= MIN_MAP_SIDE_CELLS) {
            return bad(
                "exploration.cell_size_m",
                format!(
                    "{} m cells make a map of {} m only {side_cells:.1} cells a side; at least {MIN_MAP_SIDE_CELLS}",
                    self.exploration.cell_size_m, self.map_size_m
                ),
            );
        }
        if !(side_cells <= MAX_MAP_SIDE_CELLS) {
            return bad(
                "map_size_m",
                format!(
                    "{} m at exploration.cell_size_m = {} m is {side_cells:.0} cells a side; at most {MAX_MAP_SIDE_CELLS}",
                    self.map_size_m, self.exploration.cell_size_m
                ),
            );
        }
        if let Some((field, why)) = self.annotation.first_invalid() {
            return bad(field, why);
        }
        if self.blind_radius_m > self.map_size_m {
            return bad("blind_radius_m", format!("{} must be at most map_size_m ({})", self.blind_radius_m, self.map_size_m));
        }
        if self.stall_steps == 0 {
            return bad("stall_steps", "must be at least 1 (0 gives every goal up at once)".into());
        }
        if (f64::from(self.active.turn_step_deg) - self.local.turn_angle_deg).abs() > 1e-6 {
            return bad(
                "active.turn_step_deg",
                format!(
                    "{} deg differs from the agent's turn, local.turn_angle_deg = {} deg: active perception turns the agent",
                    self.active.turn_step_deg, self.local.turn_angle_deg
                ),
            );
        }
        if !(self.fpv_hfov_deg.is_finite() && self.fpv_hfov_deg > 1.0 && self.fpv_hfov_deg < 179.0) {
            return bad("fpv_hfov_deg", format!("{} must be in (1, 179)", self.fpv_hfov_deg));
        }
        if !(self.context_radius_m.is_finite() && self.context_radius_m >= 0.0 && f64::from(self.context_radius_m) <= self.map_size_m) {
            return bad("context_radius_m", format!("{} must be finite, >= 0 and at most map_size_m ({})", self.context_radius_m, self.map_size_m));
        }
        if let Some((field, why)) = self.prior.first_invalid().or_else(|| self.sighting.first_invalid()) {
            return bad(field, why);
        }
        if !(1..=MAX_FRONTIERS).contains(&self.max_frontiers) {
            return bad("max_frontiers", format!("must be 1 to {MAX_FRONTIERS} (each is an optimised viewpoint and an FPV), got {}", self.max_frontiers));
        }
        if !(self.reverify_pixel_growth.is_finite() && self.reverify_pixel_growth >= 1.0) {
            return bad("reverify_pixel_growth", format!("{} must be finite and >= 1", self.reverify_pixel_growth));
        }
        // A name resolves inside prompt_dir (or the built-in set): no `..`, `/` or absolute path.
        for (field, name) in [("planner_prompt", &self.planner_prompt), ("verifier_prompt", &self.verifier_prompt)] {
            if let Err(e) = crate::policy::prompts::check_template_name(name) {
                return bad(field, format!("{e} (e.g. planner_v3.txt)"));
            }
        }
        Ok(())
    }
}

/// How the frontier points are grouped into the frontiers a planner is offered.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrontierGrouping {
    /// The paper's spatial-structure adaptive clustering (EDT skeleton seeds + watershed): one
    /// frontier per region, at the point nearest the centroid of its points.
    #[default]
    Clusters,
    /// L3MVN's frontier pieces (connected frontier cells), each at its point nearest its
    /// centroid: connectivity alone, no region model.
    Pieces,
    /// Discrete frontier points, no grouping (the paper's "no clustering" ablation): the
    /// refined frontier points, one every [`super::POOL_SPACING_M`] so neighbouring cells are not
    /// offered as separate frontiers.
    Points,
}

/// Where each cluster of frontier points is offered to the planner.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClusterRepresentative {
    /// The paper's: the point nearest the centroid of the cluster's points.
    #[default]
    Centroid,
    /// The cluster's point nearest the agent (straight-line distance on the map; gsnav's
    /// option). A region's centroid can lie far from the doorway the agent would enter by, and
    /// the FPV is aimed there. It finds more toilets but fewer chairs and beds, the trade that
    /// discrete points make, so it is not the default (docs/configuration.md).
    NearestToAgent,
}
