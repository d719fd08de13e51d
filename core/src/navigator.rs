//! The episode loop: `Navigator::step(observation) -> action`, environment-agnostic.
//!
//! Per step: the RGB-D frame goes into the Gaussian map; the detector looks for the target; a
//! confirmed target becomes the goal, approached with the FMM local planner until the agent is
//! within `stop_distance_m` of it, then STOP. Without a goal the navigator plans: active
//! perception first (at the episode start and whenever a frontier goal is reached, in place of a
//! 360 deg spin), then the exploration map, frontiers, clustering and guidance trajectories, the
//! FPV of each frontier rendered from its virtual viewpoint, and the planner's choice. Every
//! decision is kept as a [`NavEvent`] for the viewer, and so is every step's observation, map
//! update, detector output and action (the order is on [`NavEvent`]).
//!
//! A new candidate is re-verified by render-only view changes ([`crate::verify`]); one the
//! verifier left is verified again only once seen with `reverify_pixel_growth` times its pixels
//! (closer or less occluded). A detection of the target with no depth at all (beyond the
//! sensor's range) is a glimpse; two in a row make a sighting ([`crate::sighting`]), walked to
//! along its ray and told to the planner. The events are in memory (`Navigator::events`); a
//! recorder takes them after each step.

use crate::active::{ActiveConfig, ActivePerception, plan_view};
use crate::annotate::{AnnotationConfig, BevFrontier, annotate_bev, annotate_fpv, composite, context_ray_extent, crop_bev, draw_context_sightings_bev, draw_sightings_bev, encode_png};
use crate::detect::{Detection, Detector, DetectorInput};
use crate::exploration::{ExplorationConfig, ExplorationMap, MapExtent, build_exploration_map, heading_in_map_rad, open_disc, unexplored_area_m2, with_floor_seen_around};
use crate::frontiers::{Cell, ClusterConfig, FrontierConfig, cluster_frontiers, extract_frontiers, representative_point};
use crate::local_planner::{Action, LocalPlanner, LocalPlannerConfig};
use crate::mapping::{GaussianMap, InsertReport, MappingConfig, RgbdFrame};
use std::borrow::Cow;
use crate::policy::prompts::{PLANNER_V3, PromptKind, PromptTemplate, default_prompt_dir};
use crate::policy::{FrontierFacts, Planner, PlannerAnswer, PlanningQuery, QueryImage};
use crate::sighting::{ContextSightings, Sighting, SightingConfig, SightingTracker};
use crate::trajectory::{TrajectoryConfig, clearance_cells, guidance_trajectories};
use crate::verify::{CameraView, MapVerifier, Verification, Verifier, VerifyConfig, verify_candidate_seen};
use crate::viewpoint::{ViewpointConfig, ViewpointMode, ViewpointResult, select_viewpoint};
use gsnav_renderer::camera::{Intrinsics, PinholeCamera};
use gsnav_renderer::image::{Image, Rgb8};
use gsnav_renderer::raster::{RenderOptions, render};
use gsnav_renderer::Camera;
use std::path::PathBuf;
use nalgebra::{Isometry3, Point3, Vector3};
use std::collections::{HashMap, VecDeque};

/// Adds the wall time of an expression to a timing slot (milliseconds).
macro_rules! timed {
    ($slot:expr, $e:expr) => {{
        let t0 = std::time::Instant::now();
        let r = $e;
        $slot += t0.elapsed().as_secs_f64() * 1e3;
        r
    }};
}

/// Wall time spent per stage of the loop, summed over the episode (milliseconds).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct StageTimings {
    pub mapping_ms: f64,
    pub detection_ms: f64,
    pub reverification_ms: f64,
    pub active_perception_ms: f64,
    pub exploration_map_ms: f64,
    pub frontiers_ms: f64,
    pub clustering_ms: f64,
    pub trajectories_ms: f64,
    pub viewpoints_ms: f64,
    pub fpv_ms: f64,
    pub visual_prompt_ms: f64,
    pub planner_ms: f64,
    pub local_planner_ms: f64,
    /// Planning steps and the wall time of each (frontiers to the planner's answer).
    pub planning_step_ms: Vec<f64>,
}

impl StageTimings {
    /// (stage, milliseconds) in loop order.
    #[must_use]
    pub fn stages(&self) -> [(&'static str, f64); 13] {
        [
            ("mapping", self.mapping_ms),
            ("detection", self.detection_ms),
            ("re-verification", self.reverification_ms),
            ("active perception", self.active_perception_ms),
            ("exploration map", self.exploration_map_ms),
            ("frontiers", self.frontiers_ms),
            ("clustering", self.clustering_ms),
            ("guidance trajectories", self.trajectories_ms),
            ("viewpoint optimisation", self.viewpoints_ms),
            ("FPV render + facts", self.fpv_ms),
            ("visual prompt (BEV, composite)", self.visual_prompt_ms),
            ("planner", self.planner_ms),
            ("local planner (FMM)", self.local_planner_ms),
        ]
    }
}

/// Errors of the episode loop.
#[derive(Debug, thiserror::Error)]
pub enum NavError {
    #[error(transparent)]
    Mapping(#[from] crate::mapping::MappingError),
    #[error(transparent)]
    Exploration(#[from] crate::exploration::ExplorationError),
    #[error(transparent)]
    Frontier(#[from] crate::frontiers::FrontierError),
    #[error(transparent)]
    Trajectory(#[from] crate::trajectory::TrajectoryError),
    #[error(transparent)]
    Local(#[from] crate::local_planner::PlannerError),
    #[error(transparent)]
    Active(#[from] crate::active::ActiveError),
    #[error(transparent)]
    Render(#[from] gsnav_renderer::raster::RenderError),
    #[error(transparent)]
    Camera(#[from] gsnav_renderer::camera::CameraError),
    #[error(transparent)]
    Viewpoint(#[from] crate::viewpoint::ViewpointError),
    #[error(transparent)]
    Verify(#[from] crate::verify::VerifyError),
    #[error(transparent)]
    Prompt(#[from] crate::policy::prompts::PromptError),
    #[error("navigator config field {field} is invalid: {why}")]
    Config { field: &'static str, why: String },
    #[error("planner failed: {0}")]
    Planner(String),
    #[error("the detector failed on {frames} frames in a row; the last error: {last}")]
    Detector { frames: u32, last: String },
}

/// The most cells a side of the exploration map may have (`map_size_m / cell_size_m`).
pub const MAX_MAP_SIDE_CELLS: f64 = 8192.0;

/// The episode ends with [`NavError::Detector`] once the detector has failed on this many frames
/// in a row (a remote detector that is down or answers garbage): searching blind only wastes
/// the episode's steps (and, with a hung server, its timeout on every one).
pub const DETECTOR_FAILURES_IN_A_ROW_MAX: u32 = 10;

/// One observation as the navigator sees it.
#[derive(Clone, Debug)]
pub struct NavObservation {
    pub rgb: Vec<[u8; 3]>,
    pub depth_m: Vec<f32>,
    /// Instance id per pixel, when the source has one.
    pub semantic: Option<Vec<u32>>,
    pub intrinsics: Intrinsics,
    pub world_from_camera: Isometry3<f32>,
}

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
    /// Approach an object target to floor the map has observed: its goal disk (widened or not)
    /// is kept to observed floor cells when it holds any (gsnav's choice). The disk of an object
    /// against an outer wall otherwise reaches past the wall into unseen space, which the
    /// planner treats as free, and the way there runs round the house (house 1821's TV,
    /// confirmed 1.9 m away at step 5, was walked away from for the other 145 steps).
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
    /// unexplored area beside it, the sightings through it) over its frontier points: a
    /// cluster's (a piece's, a discrete point alone), one every [`POOL_SPACING_M`]. The
    /// paper's clustering models the frontiers of one region jointly; off (the default: the
    /// prior measured no gain from it, 78 -> 78 and 70 -> 68 SR on two ranges of 100 episodes),
    /// each is read at its representative point alone. The FPV is rendered toward the
    /// representative either way.
    pub pooled_facts: bool,
    /// The `prior` planner's score weights.
    pub prior: crate::policy::baselines::PriorWeights,
    /// Keep the annotated FPVs and the composite image in the events (for the viewer).
    pub keep_images: bool,
    /// Folder with the prompt templates (`None`: the shipped `core/prompts`).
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
        for (field, v) in [("camera_height_m", self.camera_height_m), ("stop_distance_m", self.stop_distance_m), ("stall_stop_distance_m", self.stall_stop_distance_m), ("gaze_sigma_share", self.gaze_sigma_share)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, format!("{v} must be finite and > 0"));
            }
        }
        if self.fpv_width < 8 || self.fpv_height < 8 || self.fpv_width > 4096 || self.fpv_height > 4096 {
            return bad("fpv_width", format!("{}x{} is not within 8x8 .. 4096x4096", self.fpv_width, self.fpv_height));
        }
        let side_cells = self.map_size_m / self.exploration.cell_size_m;
        if !(side_cells <= MAX_MAP_SIDE_CELLS) {
            return bad("map_size_m", format!("{} m at exploration.cell_size_m = {} m is {side_cells:.0} cells a side; at most {MAX_MAP_SIDE_CELLS}", self.map_size_m, self.exploration.cell_size_m));
        }
        if !(1..=16).contains(&self.annotation.bev_scale) {
            return bad("annotation.bev_scale", format!("{} must be 1 to 16 pixels per map cell", self.annotation.bev_scale));
        }
        if (f64::from(self.active.turn_step_deg) - self.local.turn_angle_deg).abs() > 1e-6 {
            return bad("active.turn_step_deg", format!("{} deg differs from the agent's turn, local.turn_angle_deg = {} deg: active perception turns the agent", self.active.turn_step_deg, self.local.turn_angle_deg));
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
        if self.max_frontiers == 0 {
            return bad("max_frontiers", "must be at least 1".into());
        }
        if !(self.reverify_pixel_growth.is_finite() && self.reverify_pixel_growth >= 1.0) {
            return bad("reverify_pixel_growth", format!("{} must be finite and >= 1", self.reverify_pixel_growth));
        }
        for (field, name) in [("planner_prompt", &self.planner_prompt), ("verifier_prompt", &self.verifier_prompt)] {
            if name.trim().is_empty() {
                return bad(field, "must name a template file in prompt_dir (e.g. planner_v3.txt)".into());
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
    /// refined frontier points, one every [`POOL_SPACING_M`] so neighbouring cells are not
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
    /// the FPV is aimed there. On houses 2100-2699 the prior found 76 of 131 toilets with it,
    /// against 62 with the centroid (72 with discrete points), but 94 of 113 chairs against 100
    /// and 97 of 140 beds against 102: the trade discrete points make, so not the default.
    NearestToAgent,
}

/// The point of `points` nearest `to` (the first of equals); `None` for no points.
#[must_use]
pub fn nearest_point(points: &[Cell], to: Cell) -> Option<Cell> {
    let d2 = |p: &Cell| p.0.abs_diff(to.0).pow(2) + p.1.abs_diff(to.1).pow(2);
    points.iter().copied().min_by_key(d2)
}

/// Spacing of the frontier points a frontier's facts are pooled over (`pooled_facts`): about
/// the size of a doorway, so each opening of a cluster is read, while a long frontier is not
/// read at every cell.
pub const POOL_SPACING_M: f64 = 0.5;

/// A frontier's `FrontierFacts::turn_deg` is the turn onto its guidance trajectory's direction
/// over this first stretch of it (metres).
pub const TURN_LEAD_M: f64 = 0.5;

/// A depthless pixel whose ray meets the floor this much short of the frame's farthest valid
/// depth is taken as nearer than the sensor's minimum range (`Navigator::may_lie_beyond`; a
/// margin for rounding, not for noise: the simulator's depth is exact).
const FLOOR_HIT_TOLERANCE_M: f64 = 0.05;

/// `rep`, then each of `points` (in order) at least `spacing_cells` from every point kept
/// before it: every point lies within `spacing_cells` of a kept one.
fn spread_points(rep: (usize, usize), points: &[(usize, usize)], spacing_cells: f64) -> Vec<(usize, usize)> {
    let mut kept = vec![rep];
    let far = |a: (usize, usize), b: (usize, usize)| (a.0.abs_diff(b.0) as f64).hypot(a.1.abs_diff(b.1) as f64) >= spacing_cells;
    for &p in points {
        if kept.iter().all(|&k| far(k, p)) {
            kept.push(p);
        }
    }
    kept
}

/// Object splats of the map on the floor plane: (x, z) and an index into `names`.
#[derive(Debug, Default)]
struct ObjectSplats {
    splats: Vec<([f32; 2], usize)>,
    names: Vec<String>,
}

impl ObjectSplats {
    /// Categories with a splat within `radius_m` of any of `points_xz_m`, each with the
    /// distance (m) from the nearest of them to its nearest splat, sorted by name.
    fn near(&self, points_xz_m: &[[f64; 2]], radius_m: f32) -> Vec<(String, f32)> {
        let mut nearest_sq = vec![f32::INFINITY; self.names.len()];
        for xz_m in points_xz_m {
            let (x, z) = (xz_m[0] as f32, xz_m[1] as f32);
            for (p, k) in &self.splats {
                let d2 = (p[0] - x).powi(2) + (p[1] - z).powi(2);
                nearest_sq[*k] = nearest_sq[*k].min(d2);
            }
        }
        self.names.iter().zip(nearest_sq).filter(|(_, d2)| *d2 <= radius_m * radius_m).map(|(n, d2)| (n.clone(), d2.sqrt())).collect()
    }
}

/// Why the navigator took an action ([`NavEvent::Acted`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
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
    fn of(goal: &Goal) -> Self {
        match goal {
            Goal::Frontier { .. } => Self::Frontier,
            Goal::Target { .. } => Self::Target,
            Goal::Sighting { .. } => Self::Sighting,
        }
    }
}

/// What the navigator is heading for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Goal {
    /// A representative frontier (id, floor point x, z).
    Frontier { id: usize, xz_m: [f64; 2] },
    /// A detected target (floor point x, z).
    Target { xz_m: [f64; 2] },
    /// A point on a sighting's ray, from where the sighted target should lie in the depth
    /// range (`sighting.approach`).
    Sighting { xz_m: [f64; 2] },
}

/// A candidate the verifier left: its instance (when the detector knows it) or its centre, and
/// the detection's pixels at the time.
#[derive(Clone, Copy, Debug)]
struct Rejection {
    instance: Option<u32>,
    centre_xz_m: [f64; 2],
    pixels: u32,
}

/// One offered frontier as the planner saw it.
#[derive(Clone, Debug)]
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
#[derive(Clone, Debug, PartialEq)]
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
/// ground truth): [`Navigator::record_metrics`].
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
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
/// and [`NavEvent::Metrics`] when the runner records them. A recorder that streams events takes
/// them after every step (`std::mem::take(&mut nav.events)`), so kept images do not pile up.
#[derive(Clone, Debug)]
pub enum NavEvent {
    /// The observation of step `step`: its camera pose and intrinsics always, the images too when
    /// the navigator keeps observations ([`Navigator::keeping_observations`]).
    Observed { step: u32, world_from_camera: Isometry3<f32>, intrinsics: Intrinsics, observation: Option<Box<NavObservation>> },
    /// What inserting the step's frame did to the Gaussian map, and the splats it holds after.
    MapUpdated { step: u32, report: InsertReport, splats: usize },
    /// Everything the detector reported on the step's observation (only when it reported
    /// something), before the pixel threshold and re-verification.
    Detections { step: u32, detections: Vec<Detection> },
    /// The detector failed on the step's observation and reported nothing (a remote detector's
    /// error; the message never contains the URL's credentials or query).
    DetectorFailed { step: u32, error: String },
    /// An active-perception decision in full: the panorama's opacity, the clusters of its
    /// unobserved pixels, the target direction and the adjustment (`None`: the view is complete
    /// enough, no turn). Only when the navigator keeps observations; the summary of a decision
    /// that turns is [`NavEvent::ActivePerception`].
    Panorama { step: u32, perception: Box<ActivePerception> },
    ActivePerception { step: u32, yaw_steps: i32, pitch_steps: i32, unobserved_share: f32 },
    /// A planning step's frontier points (x, z) and how they were grouped into the frontiers
    /// offered ([`FrontierGrouping`]): one group per cluster, piece or discrete point.
    Frontiers { step: u32, grouping: FrontierGrouping, points_xz_m: Vec<[f64; 2]>, groups: Vec<FrontierGroup> },
    /// The frontiers of one planning step with their views (before the planner answered).
    FrontierViews { step: u32, views: Vec<FrontierView> },
    /// No view of this frontier could be made (its virtual viewpoint failed): it is not offered
    /// at this planning step.
    ViewpointFailed { step: u32, frontier_id: usize, error: String },
    /// The composite image X and the prompt given to the planner.
    Composite { step: u32, image: Image<Rgb8>, prompt: String },
    Planned { step: u32, frontiers: Vec<(usize, [f64; 2])>, answer: PlannerAnswer },
    /// The planner gave no answer (the message never contains API keys); the nearest frontier
    /// was taken instead.
    PlannerFailed { step: u32, error: String },
    /// A detection that became (or, re-verified, was considered for) the target goal.
    Detected { step: u32, category: String, pixels: u32, xz_m: [f64; 2] },
    /// A re-verification cycle on a candidate.
    Verified { step: u32, detection: Detection, centre_m: [f32; 3], verification: Verification },
    NoFrontiers { step: u32 },
    /// The frontier being walked to was explored on the way (`replan_explored_frontiers`).
    FrontierExplored { step: u32, xz_m: [f64; 2] },
    /// Nothing left to explore: the agent walks again to a target it gave up on.
    TargetRetried { step: u32, xz_m: [f64; 2] },
    /// The planner is asked again on the way to this frontier (`replan_interval_steps`).
    Replanned { step: u32, xz_m: [f64; 2] },
    /// Frontiers exist but no guidance trajectory reaches any of them.
    Unreachable { step: u32, frontiers: usize },
    /// The target detected beyond the depth range in consecutive frames ([`crate::sighting`]);
    /// `replanned`: the planner is asked again at once.
    /// `approach_xz_m`: the point on its ray walked to (`sighting.approach`).
    Sighted { step: u32, sighting: Sighting, replanned: bool, approach_xz_m: Option<[f64; 2]> },
    /// The action of step `step` and why it was taken (one per step, the last event of it).
    Acted { step: u32, action: Action, cause: ActionCause },
    /// An object other than the target first seen beyond the depth range (`sighting.context`;
    /// later frames renew its ray without an event, [`Navigator::context_sightings`] has the
    /// latest).
    ContextSighted { step: u32, sighting: Sighting },
    /// Ground truth at the end of step `step` from the episode's runner (`gsnav run`, `eval`).
    Metrics { step: u32, metrics: StepMetrics },
}

/// The navigator.
pub struct Navigator {
    pub config: NavigatorConfig,
    pub target: String,
    pub map: GaussianMap,
    pub events: Vec<NavEvent>,
    /// Floor positions (x, z) of the agent, one per step.
    pub history_xz_m: Vec<[f64; 2]>,
    pub goal: Option<Goal>,
    /// Where the time went.
    pub timings: StageTimings,
    planner: Box<dyn Planner>,
    detector: Box<dyn Detector>,
    verifier: Box<dyn Verifier>,
    planner_prompt: Option<PromptTemplate>,
    /// Instance id -> category, to read the map's semantic labels in FPVs.
    instance_categories: HashMap<u32, String>,
    local: LocalPlanner,
    pending: VecDeque<Action>,
    extent: Option<MapExtent>,
    steps: u32,
    /// The step of the last planner decision (for `replan_interval_steps`).
    planned_at_step: u32,
    need_look_around: bool,
    /// Frontiers given up on or reached; not offered again until none is left.
    failed_frontiers: Vec<[f64; 2]>,
    /// The frontier goal last seen explored on the way, until the next planning step reads it
    /// (`FrontierFacts::from_explored_goal_m`).
    explored_goal_xz_m: Option<[f64; 2]>,
    /// Targets given up on (unreachable or no progress); detections near them are ignored.
    failed_targets: Vec<[f64; 2]>,
    /// Centre of the target object being approached, and its instance when known.
    target_centre_xz_m: Option<[f64; 2]>,
    target_instance: Option<u32>,
    /// Where the agent stood when the target goal last moved.
    target_refined_at_xz_m: Option<[f64; 2]>,
    /// Given-up targets walked to again (`target_retries`).
    target_retries: u32,
    /// Candidates the verifier left, with the pixels they had then.
    rejected: Vec<Rejection>,
    /// Steps since the distance to the current goal last improved, and the best distance.
    stalled_steps: u32,
    best_goal_distance_m: f64,
    /// Turns in place in a row with nothing to explore.
    idle_turns: u32,
    /// Depthless detections of the target and the sightings made of them.
    sightings: SightingTracker,
    /// Other objects seen beyond the depth range (`sighting.context`).
    context_sightings: ContextSightings,
    /// Instance id -> ObjectNav category of the objects that can be context sightings (not
    /// structure, not the target).
    context_categories: HashMap<u32, String>,
    /// Keep every observation's images and every panorama in the events.
    keep_observations: bool,
    /// Frames in a row on which the detector failed.
    detector_failures_in_a_row: u32,
}

impl std::fmt::Debug for Navigator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Navigator").field("target", &self.target).field("steps", &self.steps).field("goal", &self.goal).finish_non_exhaustive()
    }
}

impl Navigator {
    pub fn new(config: NavigatorConfig, target: &str, planner: Box<dyn Planner>, detector: Box<dyn Detector>, instance_categories: HashMap<u32, String>) -> Result<Self, NavError> {
        let map = GaussianMap::new(config.mapping)?;
        let local = LocalPlanner::new(config.local)?;
        config.validate()?;
        let planner_prompt = if planner.wants_images() {
            let dir = config.prompt_dir.clone().unwrap_or_else(default_prompt_dir);
            Some(PromptTemplate::load_named(&dir, &config.planner_prompt, PromptKind::Planner)?)
        } else {
            None
        };
        let verifier: Box<dyn Verifier> = Box::new(MapVerifier { opacity_threshold: config.verify.map_opacity_threshold, last_min_window_share: config.verify.map_last_min_window_share, ..MapVerifier::new(instance_categories.clone()) });
        let target_category = crate::detect::objectnav_category(target);
        let context_categories = instance_categories
            .iter()
            .map(|(id, c)| (*id, crate::detect::objectnav_category(c)))
            .filter(|(_, c)| !crate::policy::baselines::is_structure(c) && *c != target_category)
            .collect();
        Ok(Self {
            config,
            target: target.to_string(),
            map,
            events: Vec::new(),
            history_xz_m: Vec::new(),
            goal: None,
            timings: StageTimings::default(),
            planner,
            detector,
            verifier,
            planner_prompt,
            instance_categories,
            local,
            pending: VecDeque::new(),
            extent: None,
            steps: 0,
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
            context_categories,
            keep_observations: false,
            detector_failures_in_a_row: 0,
        })
    }

    /// Keeps each step's observation (RGB, depth, instance labels) in its [`NavEvent::Observed`]
    /// and each active-perception panorama as a [`NavEvent::Panorama`], for recordings and the
    /// viewer (off by default: an evaluation needs neither).
    #[must_use]
    pub fn keeping_observations(mut self, keep: bool) -> Self {
        self.keep_observations = keep;
        self
    }

    /// Adds the runner's ground truth for the step just taken (after [`Self::step`]).
    pub fn record_metrics(&mut self, metrics: StepMetrics) {
        self.events.push(NavEvent::Metrics { step: self.steps, metrics });
    }

    /// Replaces the verifier (default: [`MapVerifier`] over the map's semantic channel).
    #[must_use]
    pub fn with_verifier(mut self, verifier: Box<dyn Verifier>) -> Self {
        self.verifier = verifier;
        self
    }

    /// The planner's name, as its answers carry it.
    #[must_use]
    pub fn planner_name(&self) -> String {
        self.planner.name()
    }

    /// The objects other than the target seen beyond the depth range so far (the latest
    /// sighting of each instance; `sighting.context`).
    #[must_use]
    pub fn context_sightings(&self) -> &ContextSightings {
        &self.context_sightings
    }

    /// Steps taken so far.
    #[must_use]
    pub fn steps(&self) -> u32 {
        self.steps
    }

    fn agent_xz(obs: &NavObservation) -> [f64; 2] {
        let t = obs.world_from_camera.translation.vector;
        [f64::from(t.x), f64::from(t.z)]
    }

    fn heading(obs: &NavObservation) -> f64 {
        let f = obs.world_from_camera.rotation * Vector3::z();
        heading_in_map_rad([f64::from(f.x), f64::from(f.z)])
    }

    fn feet_y(&self, obs: &NavObservation) -> f32 {
        obs.world_from_camera.translation.vector.y - self.config.camera_height_m
    }

    /// The current exploration map.
    pub fn exploration_map(&self, feet_y_m: f32) -> Result<Option<ExplorationMap>, NavError> {
        let Some(extent) = &self.extent else { return Ok(None) };
        Ok(Some(build_exploration_map(&self.map.gaussians, feet_y_m, extent, &self.config.exploration)?))
    }

    /// One step: map, detect, decide. The action and why it was taken are also an
    /// [`NavEvent::Acted`].
    pub fn step(&mut self, obs: &NavObservation) -> Result<Action, NavError> {
        let (action, cause) = self.decide(obs)?;
        self.events.push(NavEvent::Acted { step: self.steps, action, cause });
        Ok(action)
    }

    /// Map, detect, decide: the action and its cause.
    fn decide(&mut self, obs: &NavObservation) -> Result<(Action, ActionCause), NavError> {
        let t_map = std::time::Instant::now();
        let frame = RgbdFrame {
            rgb: obs.rgb.iter().map(|p| p.map(|c| f32::from(c) / 255.0)).collect(),
            depth_m: obs.depth_m.clone(),
            semantic: obs.semantic.clone(),
            intrinsics: obs.intrinsics,
            world_from_camera: obs.world_from_camera,
        };
        // A bad observation (NaN pose, wrong pixel count) is refused before it touches any
        // state: the step is not counted and the map extent is not fixed from it.
        frame.check()?;
        self.steps += 1;
        let agent = Self::agent_xz(obs);
        if self.extent.is_none() {
            self.extent = Some(MapExtent::centred(agent, self.config.map_size_m, self.config.exploration.cell_size_m));
        }
        self.history_xz_m.push(agent);
        let observation = self.keep_observations.then(|| Box::new(obs.clone()));
        self.events.push(NavEvent::Observed { step: self.steps, world_from_camera: obs.world_from_camera, intrinsics: obs.intrinsics, observation });
        let report = self.map.insert(frame)?;
        self.events.push(NavEvent::MapUpdated { step: self.steps, report, splats: self.map.gaussians.len() });
        self.timings.mapping_ms += t_map.elapsed().as_secs_f64() * 1e3;
        self.detect_target(obs)?;
        self.observe_context(obs);
        if let Some(a) = self.pending.pop_front() {
            return Ok((a, ActionCause::LookAround));
        }
        for _ in 0..3 {
            if self.goal.is_none() {
                if self.need_look_around {
                    self.need_look_around = false;
                    if timed!(self.timings.active_perception_ms, self.look_around(obs))?
                        && let Some(a) = self.pending.pop_front()
                    {
                        return Ok((a, ActionCause::LookAround));
                    }
                }
                let t_plan = std::time::Instant::now();
                let planned = self.plan(obs)?;
                self.timings.planning_step_ms.push(t_plan.elapsed().as_secs_f64() * 1e3);
                if !planned {
                    // Nothing to explore: forget given-up frontiers and look around once
                    // more (a full turn); with still nothing to explore, give up (STOP).
                    if !self.failed_frontiers.is_empty() {
                        self.failed_frontiers.clear();
                        continue;
                    }
                    // A target given up on (no progress, or unreachable on the map of then)
                    // is the last hope: walk to it again, on the map as it is now, the most
                    // recent first (at most `target_retries` times an episode).
                    if self.target_retries < self.config.target_retries
                        && let Some(centre) = self.failed_targets.pop()
                    {
                        self.target_retries += 1;
                        self.events.push(NavEvent::TargetRetried { step: self.steps, xz_m: centre });
                        self.target_centre_xz_m = Some(centre);
                        self.target_instance = None;
                        self.set_goal(Some(Goal::Target { xz_m: centre }));
                        continue;
                    }
                    self.idle_turns += 1;
                    let full_turn = (360.0 / self.config.local.turn_angle_deg).round() as u32;
                    if self.idle_turns > full_turn {
                        return Ok((Action::Stop, ActionCause::NoGoal));
                    }
                    return Ok((Action::TurnLeft, ActionCause::NoGoal));
                }
                self.idle_turns = 0;
            }
            let Some(goal) = self.goal else { continue };
            let xz = match goal {
                Goal::Frontier { xz_m, .. } | Goal::Target { xz_m } | Goal::Sighting { xz_m } => xz_m,
            };
            let d = (agent[0] - xz[0]).hypot(agent[1] - xz[1]);
            if !self.config.stall_progress_along_path {
                self.note_progress(d);
            }
            if let Goal::Target { .. } = goal {
                if d <= f64::from(self.config.stop_distance_m) {
                    return Ok((Action::Stop, ActionCause::Target));
                }
                // No progress toward a target in view: stop if it is close, else drop it.
                if self.stalled_steps >= self.config.stall_steps {
                    if d <= f64::from(self.config.stall_stop_distance_m) {
                        return Ok((Action::Stop, ActionCause::Target));
                    }
                    self.failed_targets.push(self.target_centre_xz_m.unwrap_or(xz));
                    self.set_goal(None);
                    continue;
                }
            } else if self.stalled_steps >= self.config.stall_steps {
                if let Goal::Frontier { xz_m, .. } = goal {
                    self.failed_frontiers.push(xz_m);
                }
                self.set_goal(None);
                continue;
            }
            let feet = self.feet_y(obs);
            let Some(emap) = timed!(self.timings.exploration_map_ms, self.exploration_map(feet))? else { continue };
            let mut goal_grid = emap.obstacles.filled_like(false);
            let Some(cell) = emap.obstacles.cell_at_m(xz) else {
                self.set_goal(None);
                continue;
            };
            if self.config.replan_interval_steps > 0 && matches!(goal, Goal::Frontier { .. }) && self.steps >= self.planned_at_step + self.config.replan_interval_steps {
                // Ask again on the way; the frontier is not given up, so it stays on offer.
                self.events.push(NavEvent::Replanned { step: self.steps, xz_m: xz });
                self.set_goal(None);
                continue;
            }
            if self.config.replan_explored_frontiers && matches!(goal, Goal::Frontier { .. }) && !emap.unknown_within(cell, self.config.frontiers.refine_radius_cells + 2) {
                // Seen on the way: nothing left to explore there; choose again (no look-around:
                // the agent has not arrived anywhere).
                self.failed_frontiers.push(xz);
                self.explored_goal_xz_m = Some(xz);
                self.events.push(NavEvent::FrontierExplored { step: self.steps, xz_m: xz });
                self.set_goal(None);
                continue;
            }
            goal_grid[cell] = true;
            // An object target may stand where the map holds all its surroundings as obstacles:
            // approach the nearest reachable ring around it instead (frontiers are not widened).
            let widen = if matches!(goal, Goal::Target { .. }) { self.config.local.target_widen_cells } else { 0 };
            // An object target is approached to floor the map has seen (not to disk cells
            // beyond the wall it stands against): `target_goal_on_seen_floor`.
            let stand_on = (matches!(goal, Goal::Target { .. }) && self.config.target_goal_on_seen_floor).then_some(&emap.traversable);
            match timed!(self.timings.local_planner_ms, self.local.plan_toward_on(&emap.obstacles, &goal_grid, agent, Self::heading(obs), widen, stand_on)) {
                Ok(step) if step.action == Action::Stop => {
                    if matches!(goal, Goal::Target { .. }) {
                        return Ok((Action::Stop, ActionCause::Target));
                    }
                    // Frontier reached: remember it (a frontier the agent stands on is not
                    // offered again, or the planner can pick it forever), look around, plan.
                    if let Goal::Frontier { xz_m, .. } = goal {
                        self.failed_frontiers.push(xz_m);
                    }
                    self.set_goal(None);
                    self.need_look_around = true;
                }
                Ok(step) => {
                    if self.config.stall_progress_along_path {
                        // Progress along the local planner's path (its field at the agent):
                        // a goal behind a wall is approached by walking away from it first.
                        let cell_m = emap.obstacles.cell_size_m();
                        let along = emap.obstacles.cell_at_m(agent).map_or(d, |c| step.distance_cells[c] * cell_m);
                        // A path the map lengthened (a wall seen where the planner assumed
                        // free space) is the new baseline: progress counts from there.
                        if self.best_goal_distance_m.is_finite() && along > self.best_goal_distance_m + 0.25 {
                            self.best_goal_distance_m = along;
                        }
                        self.note_progress(along);
                    }
                    return Ok((step.action, ActionCause::of(&goal)));
                }
                Err(_) => {
                    // Unreachable on the current map: drop it and plan again.
                    match goal {
                        Goal::Frontier { xz_m, .. } => self.failed_frontiers.push(xz_m),
                        Goal::Target { xz_m } => self.failed_targets.push(self.target_centre_xz_m.unwrap_or(xz_m)),
                        Goal::Sighting { .. } => {}
                    }
                    self.set_goal(None);
                }
            }
        }
        Ok((Action::TurnLeft, ActionCause::NoWay))
    }

    /// Counts a step toward the goal now `distance_m` away: progress is 5 cm nearer than ever.
    fn note_progress(&mut self, distance_m: f64) {
        if distance_m + 0.05 < self.best_goal_distance_m {
            self.best_goal_distance_m = distance_m;
            self.stalled_steps = 0;
        } else {
            self.stalled_steps += 1;
        }
    }

    fn set_goal(&mut self, goal: Option<Goal>) {
        if goal.is_some() {
            // A new goal ends a turn in place for want of one.
            self.idle_turns = 0;
        }
        if matches!(goal, Some(Goal::Target { .. } | Goal::Sighting { .. })) {
            // The search resumes elsewhere, if at all.
            self.explored_goal_xz_m = None;
        }
        self.goal = goal;
        self.stalled_steps = 0;
        self.best_goal_distance_m = f64::INFINITY;
        self.target_refined_at_xz_m = None;
    }

    /// Turns toward the biggest unobserved region (active perception) or spins once.
    fn look_around(&mut self, obs: &NavObservation) -> Result<bool, NavError> {
        if self.config.active_perception {
            let r = plan_view(&self.map.gaussians, &obs.world_from_camera, 0.0, &Vector3::y(), &self.config.active)?;
            let adjustment = r.adjustment;
            let unobserved_fraction = r.unobserved_fraction;
            if self.keep_observations {
                self.events.push(NavEvent::Panorama { step: self.steps, perception: Box::new(r) });
            }
            let Some(adj) = adjustment else { return Ok(false) };
            self.events.push(NavEvent::ActivePerception { step: self.steps, yaw_steps: adj.yaw_steps, pitch_steps: adj.pitch_steps, unobserved_share: unobserved_fraction });
            for _ in 0..adj.yaw_steps.unsigned_abs() {
                self.pending.push_back(if adj.yaw_steps > 0 { Action::TurnRight } else { Action::TurnLeft });
            }
            Ok(!self.pending.is_empty())
        } else {
            let turns = (360.0 / self.config.local.turn_angle_deg).round() as usize;
            self.pending.extend(std::iter::repeat_n(Action::TurnLeft, turns));
            Ok(true)
        }
    }

    /// A detection of the target with enough pixels becomes a candidate; re-verified (or
    /// trusted, with re-verification off) it becomes the goal.
    fn detect_target(&mut self, obs: &NavObservation) -> Result<(), NavError> {
        let mut glimpses = Vec::new();
        self.detect_target_placed(obs, &mut glimpses)?;
        let made = self.sightings.observe(self.steps, glimpses, &self.config.sighting);
        for i in made {
            let sighting = self.sightings.sightings[i].clone();
            let mut approach_xz_m = None;
            let mut replanned = false;
            if !matches!(self.goal, Some(Goal::Target { .. })) {
                if self.config.sighting.approach {
                    // Walk along the ray to the farthest known floor before the depth range.
                    approach_xz_m = self.sighting_approach_point(obs, &sighting)?;
                    if let Some(xz_m) = approach_xz_m {
                        self.sightings.sightings[i].followed = true;
                        self.pending.clear();
                        self.set_goal(Some(Goal::Sighting { xz_m }));
                    }
                } else if self.config.sighting.replan && self.planner.reads_views() && self.pending.is_empty()
                    && let Some(Goal::Frontier { xz_m, .. }) = self.goal
                {
                    // Only a planner that reads the views can use a sighting: ask it again at
                    // once on the way to a frontier.
                    self.events.push(NavEvent::Replanned { step: self.steps, xz_m });
                    self.set_goal(None);
                    replanned = true;
                }
            }
            self.events.push(NavEvent::Sighted { step: self.steps, sighting, replanned, approach_xz_m });
        }
        Ok(())
    }

    /// Where to walk to bring a sighting into the depth range: the farthest traversable cell of
    /// the exploration map on its ray short of `min_range_m - 0.5 m` (the ray is a line of
    /// sight, over what the map may hold as obstacles on it, low furniture, which the local
    /// planner walks round); with none, the farthest cell there that is not an obstacle
    /// (unknown cells are free to the local planner). At least 1 m from the agent (`None`: no
    /// such cell).
    fn sighting_approach_point(&mut self, obs: &NavObservation, s: &Sighting) -> Result<Option<[f64; 2]>, NavError> {
        let Some(emap) = timed!(self.timings.exploration_map_ms, self.exploration_map(self.feet_y(obs)))? else { return Ok(None) };
        let agent = Self::agent_xz(obs);
        let cell_m = emap.obstacles.cell_size_m();
        let mut unknown = None;
        let mut t = s.min_range_m - 0.5;
        while t > 0.0 {
            let p = [s.origin_xz_m[0] + t * s.direction_xz[0], s.origin_xz_m[1] + t * s.direction_xz[1]];
            if (p[0] - agent[0]).hypot(p[1] - agent[1]) < 1.0 {
                break;
            }
            match emap.obstacles.cell_at_m(p) {
                Some(c) if emap.traversable[c] => return Ok(Some(p)),
                Some(c) if !emap.obstacles[c] => {
                    unknown.get_or_insert(p);
                }
                _ => {}
            }
            t -= cell_m;
        }
        Ok(unknown)
    }

    /// [`Self::detect_target`] for detections with depth; those of the target without any go
    /// to `glimpses`.
    fn detect_target_placed(&mut self, obs: &NavObservation, glimpses: &mut Vec<Sighting>) -> Result<(), NavError> {
        let k = obs.intrinsics;
        let input = DetectorInput { width: k.width, height: k.height, rgb: &obs.rgb, semantic: obs.semantic.as_deref() };
        let dets = timed!(self.timings.detection_ms, self.detector.detect(&input, std::slice::from_ref(&self.target)));
        if let Some(error) = self.detector.take_error() {
            self.detector_failures_in_a_row += 1;
            if self.detector_failures_in_a_row >= DETECTOR_FAILURES_IN_A_ROW_MAX {
                return Err(NavError::Detector { frames: self.detector_failures_in_a_row, last: error });
            }
            self.events.push(NavEvent::DetectorFailed { step: self.steps, error });
        } else {
            self.detector_failures_in_a_row = 0;
        }
        if !dets.is_empty() {
            self.events.push(NavEvent::Detections { step: self.steps, detections: dets.clone() });
        }
        let approaching = matches!(self.goal, Some(Goal::Target { .. }));
        let mut candidates: Vec<&Detection> = dets.iter().filter(|d| d.pixels >= self.config.min_target_pixels).collect();
        candidates.sort_by_key(|d| std::cmp::Reverse(d.pixels));
        for best in candidates {
            // The target's position: the median of its back-projected pixels (of its instance
            // mask when the detector knows it, else of its box) and its nearest visible point.
            let (mut xs, mut ys, mut zs) = (Vec::new(), Vec::new(), Vec::new());
            let agent = Self::agent_xz(obs);
            let mut nearest = (f64::INFINITY, [0.0f64; 2]);
            for (x, y, p) in Self::object_pixels(obs, best) {
                let d = obs.depth_m[p];
                if d > 0.0 && d.is_finite() {
                    let w = obs.world_from_camera * Point3::from(k.unproject(x as f32 + 0.5, y as f32 + 0.5) * d);
                    xs.push(w.x);
                    ys.push(w.y);
                    zs.push(w.z);
                    let dist = (f64::from(w.x) - agent[0]).hypot(f64::from(w.z) - agent[1]);
                    if dist < nearest.0 {
                        nearest = (dist, [f64::from(w.x), f64::from(w.z)]);
                    }
                }
            }
            if xs.is_empty() {
                if let Some(g) = self.glimpse(obs, best) {
                    glimpses.push(g);
                }
                continue;
            }
            if let Some(id) = best.instance_id {
                // Placed by depth now: a candidate like any other.
                self.sightings.forget_instance(id);
            }
            let mid = xs.len() / 2;
            let median = |v: &mut Vec<f32>| *v.select_nth_unstable_by(mid, f32::total_cmp).1;
            let centre_m = [median(&mut xs), median(&mut ys), median(&mut zs)];
            let centre = [f64::from(centre_m[0]), f64::from(centre_m[2])];
            let near = |list: &[[f64; 2]], r: f64| list.iter().any(|f| (f[0] - centre[0]).hypot(f[1] - centre[1]) < r);
            if near(&self.failed_targets, 1.0) {
                continue;
            }
            if approaching {
                // Refine the target being approached; other detections wait until it is done.
                let same = match (best.instance_id, self.target_instance) {
                    (Some(a), Some(b)) => a == b,
                    _ => self.target_centre_xz_m.is_some_and(|c| (c[0] - centre[0]).hypot(c[1] - centre[1]) < 1.0),
                };
                if same || !self.config.reverification {
                    self.target_centre_xz_m = Some(centre);
                    // The goal follows the object's nearest visible point, but while the agent
                    // turns in place only to a nearer one: which of its points is in view
                    // changes with every turn, and following each one made the agent turn left
                    // and right between two of them, in place, until the target was given up as
                    // stalled (house 1110, a sofa 5 m away).
                    let now_m = match self.goal {
                        Some(Goal::Target { xz_m }) => (xz_m[0] - agent[0]).hypot(xz_m[1] - agent[1]),
                        _ => f64::INFINITY,
                    };
                    let moved = self.target_refined_at_xz_m.is_none_or(|p| (p[0] - agent[0]).hypot(p[1] - agent[1]) > 0.05);
                    if moved || nearest.0 < now_m {
                        self.goal = Some(Goal::Target { xz_m: nearest.1 });
                        self.target_refined_at_xz_m = Some(agent);
                    }
                    return Ok(());
                }
                continue;
            }
            if self.config.reverification {
                let same_candidate = |r: &Rejection| match (best.instance_id, r.instance) {
                    (Some(a), Some(b)) => a == b,
                    _ => (r.centre_xz_m[0] - centre[0]).hypot(r.centre_xz_m[1] - centre[1]) < 0.5,
                };
                let earlier = self.rejected.iter().position(same_candidate);
                if let Some(i) = earlier
                    && (best.pixels as f32) < self.config.reverify_pixel_growth * self.rejected[i].pixels as f32
                {
                    continue;
                }
                let centre_point = Point3::new(centre_m[0], centre_m[1], centre_m[2]);
                let verification = timed!(self.timings.reverification_ms, verify_candidate_seen(&self.map.gaussians, &obs.world_from_camera, &centre_point, best, &self.target, &Vector3::y(), Some(CameraView { width: k.width, height: k.height, rgb: &obs.rgb }), self.verifier.as_mut(), &self.config.verify))?;
                let confirmed = verification.confirmed;
                let verification = if self.config.keep_images {
                    verification
                } else {
                    Verification { steps: verification.steps.into_iter().map(|mut s| { s.view.colour.clear(); s.view.opacity.clear(); s.view.semantic = None; s }).collect(), ..verification }
                };
                self.events.push(NavEvent::Verified { step: self.steps, detection: best.clone(), centre_m, verification });
                if !confirmed {
                    let rejection = Rejection { instance: best.instance_id, centre_xz_m: centre, pixels: best.pixels };
                    match earlier {
                        Some(i) => self.rejected[i] = rejection,
                        None => self.rejected.push(rejection),
                    }
                    continue;
                }
            }
            // Head for the object's nearest visible point (success is measured to the object's
            // extent, not its centre), remembering the centre to recognise the object again.
            self.target_centre_xz_m = Some(centre);
            self.target_instance = best.instance_id;
            self.events.push(NavEvent::Detected { step: self.steps, category: best.category.clone(), pixels: best.pixels, xz_m: nearest.1 });
            self.set_goal(Some(Goal::Target { xz_m: nearest.1 }));
            return Ok(());
        }
        Ok(())
    }

    /// Objects other than the target with no valid depth on any of their pixels (beyond the
    /// sensor's range), by the observation's instance labels: kept as context sightings
    /// (`sighting.context`).
    fn observe_context(&mut self, obs: &NavObservation) {
        let cfg = self.config.sighting;
        let Some(sem) = obs.semantic.as_deref().filter(|_| cfg.context) else { return };
        let k = obs.intrinsics;
        let w = k.width as usize;
        // Per instance: whether any pixel has valid depth, and the pixel centres (u, v).
        let mut per: HashMap<u32, (bool, Vec<f32>, Vec<f32>)> = HashMap::new();
        for (p, &id) in sem.iter().enumerate() {
            if id == 0 || !self.context_categories.contains_key(&id) {
                continue;
            }
            let e = per.entry(id).or_default();
            let d = obs.depth_m.get(p).copied().unwrap_or(0.0);
            e.0 |= d > 0.0 && d.is_finite();
            e.1.push((p % w) as f32 + 0.5);
            e.2.push((p / w) as f32 + 0.5);
        }
        let max_pixels = cfg.max_view_share * (k.width * k.height) as f32;
        let min_range_m = Self::farthest_depth_m(obs);
        let mut ids: Vec<u32> = per.keys().copied().collect();
        ids.sort_unstable();
        for id in ids {
            let Some((placed, us, vs)) = per.remove(&id) else { continue };
            let Some(category) = self.context_categories.get(&id) else { continue };
            let n = us.len();
            if placed || n < cfg.context_min_pixels as usize || n as f32 > max_pixels {
                continue;
            }
            let Some(sighting) = self.ray_sighting(obs, us, vs, min_range_m, category.clone(), Some(id), n as u32) else { continue };
            if self.context_sightings.observe(sighting.clone()) {
                self.events.push(NavEvent::ContextSighted { step: self.steps, sighting });
            }
        }
    }

    /// A detection of the target with no valid depth on any of its pixels, as a ray on the
    /// floor through its pixels' median (of its instance mask when known, else of its box);
    /// `None` when it covers so much of the view that it is nearer than the sensor's range.
    fn glimpse(&self, obs: &NavObservation, det: &Detection) -> Option<Sighting> {
        let k = obs.intrinsics;
        if self.config.sighting.min_observations == 0 || det.pixels as f32 > self.config.sighting.max_view_share * (k.width * k.height) as f32 {
            return None;
        }
        let (us, vs): (Vec<f32>, Vec<f32>) = Self::object_pixels(obs, det).map(|(x, y, _)| (x as f32 + 0.5, y as f32 + 0.5)).unzip();
        self.ray_sighting(obs, us, vs, Self::farthest_depth_m(obs), det.category.clone(), det.instance_id, det.pixels)
    }

    /// The farthest valid depth in the observation (m): how far the sensor saw (0 when nothing).
    fn farthest_depth_m(obs: &NavObservation) -> f64 {
        f64::from(obs.depth_m.iter().copied().filter(|d| d.is_finite() && *d > 0.0).fold(0.0f32, f32::max))
    }

    /// Whether the depthless pixel (`u`, `v`) can show something beyond `range_m` of depth
    /// (the farthest valid depth in the frame): its ray must stay above the floor that far.
    /// The sensor reads 0 nearer than its minimum range as well as beyond its maximum, and
    /// anything standing on the floor within `range_m` along a ray that meets the floor sooner
    /// would have read a valid depth; such a pixel is nearer than the minimum range.
    fn may_lie_beyond(&self, obs: &NavObservation, u: f32, v: f32, range_m: f64) -> bool {
        // Camera-frame ray with z = 1: depth z reaches height camera + z * ray.y.
        let ray_y = (obs.world_from_camera.rotation * obs.intrinsics.unproject(u, v)).y;
        ray_y >= 0.0 || f64::from(self.config.camera_height_m / -ray_y) > range_m - FLOOR_HIT_TOLERANCE_M
    }

    /// A sighting made now: the floor ray from the camera through the median of the object's
    /// pixel centres (`us`, `vs`), starting at `min_range_m`; `None` with no pixels, a ray
    /// straight up or down, or a pixel whose ray meets the floor within `min_range_m` (the
    /// object is nearer than the sensor's minimum range: [`Self::may_lie_beyond`]).
    #[allow(clippy::too_many_arguments)]
    fn ray_sighting(&self, obs: &NavObservation, mut us: Vec<f32>, mut vs: Vec<f32>, min_range_m: f64, category: String, instance: Option<u32>, pixels: u32) -> Option<Sighting> {
        if us.is_empty() || us.iter().zip(&vs).any(|(&u, &v)| !self.may_lie_beyond(obs, u, v, min_range_m)) {
            return None;
        }
        let mid = us.len() / 2;
        let u = *us.select_nth_unstable_by(mid, f32::total_cmp).1;
        let v = *vs.select_nth_unstable_by(mid, f32::total_cmp).1;
        let ray = obs.world_from_camera.rotation * obs.intrinsics.unproject(u, v);
        let norm = f64::from(ray.x).hypot(f64::from(ray.z));
        if !(norm > 1e-6) {
            return None;
        }
        Some(Sighting { step: self.steps, category, instance, origin_xz_m: Self::agent_xz(obs), direction_xz: [f64::from(ray.x) / norm, f64::from(ray.z) / norm], min_range_m, pixels, followed: false })
    }

    /// A detection's pixels (x, y, index): those of its instance mask inside its box when the
    /// detector names the instance and the observation has labels, else the whole box.
    fn object_pixels<'a>(obs: &'a NavObservation, det: &'a Detection) -> impl Iterator<Item = (u32, u32, usize)> + 'a {
        let k = obs.intrinsics;
        let [x0, y0, x1, y1] = det.bbox;
        (y0..y1.min(k.height)).flat_map(move |y| (x0..x1.min(k.width)).map(move |x| (x, y, (y * k.width + x) as usize))).filter(move |&(_, _, p)| match (det.instance_id, obs.semantic.as_deref()) {
            (Some(id), Some(sem)) => sem[p] == id,
            _ => true,
        })
    }

    /// The map's object splats (labelled with a known object category, opacity at least the
    /// active perception's tau), for [`ObjectSplats::near`].
    fn object_splats(&self) -> ObjectSplats {
        let g = &self.map.gaussians;
        let Some(labels) = g.labels.as_ref().filter(|_| self.config.context_radius_m > 0.0) else { return ObjectSplats::default() };
        let mut names: Vec<String> = self.instance_categories.values().filter(|c| !crate::policy::baselines::is_structure(&crate::detect::objectnav_category(c))).cloned().collect();
        names.sort();
        names.dedup();
        let logit_tau = (self.config.active.tau / (1.0 - self.config.active.tau)).ln();
        let splats = labels
            .iter()
            .zip(&g.means)
            .zip(&g.opacity_logits)
            .filter(|(_, logit)| **logit >= logit_tau)
            .filter_map(|((l, m), _)| {
                let k = names.binary_search(self.instance_categories.get(l)?).ok()?;
                Some(([m[0], m[2]], k))
            })
            .collect();
        ObjectSplats { splats, names }
    }

    /// Frontiers -> clusters -> trajectories -> virtual viewpoints and FPVs -> visual prompt ->
    /// planner. False when there is nothing to explore.
    fn plan(&mut self, obs: &NavObservation) -> Result<bool, NavError> {
        // Read by this planning step only.
        let explored_goal = self.explored_goal_xz_m.take();
        let feet = self.feet_y(obs);
        let Some(emap) = timed!(self.timings.exploration_map_ms, self.exploration_map(feet))? else { return Ok(false) };
        let agent = Self::agent_xz(obs);
        let Some(agent_cell) = emap.obstacles.cell_at_m(agent) else { return Ok(false) };
        // The agent's start and current positions: there the disc was never seen from outside it (on
        // the way along the path, the camera saw the floor ahead before the agent stood on it).
        let stood: Vec<[f64; 2]> = self.history_xz_m.first().into_iter().chain(self.history_xz_m.last()).copied().collect();
        let seen_map = if self.config.blind_floor_explored { Cow::Owned(with_floor_seen_around(&emap, &stood, self.config.blind_radius_m)) } else { Cow::Borrowed(&emap) };
        let explored = seen_map.explored();
        let mut frontiers = timed!(self.timings.frontiers_ms, extract_frontiers(&emap.obstacles, &explored, &emap.traversable, agent_cell, &self.config.frontiers))?;
        if frontiers.pieces.is_empty() {
            // Nothing within L3MVN's distance range: look for frontiers at any distance before
            // concluding that nothing is left to explore.
            let far = FrontierConfig { distance_range_m: (self.config.frontiers.distance_range_m.0, 2.0 * self.config.map_size_m), ..self.config.frontiers };
            frontiers = timed!(self.timings.frontiers_ms, extract_frontiers(&emap.obstacles, &explored, &emap.traversable, agent_cell, &far))?;
        }
        let t_cluster = std::time::Instant::now();
        // Each frontier offered: its representative point and its frontier points.
        let spacing_cells = POOL_SPACING_M / emap.obstacles.cell_size_m();
        let representatives: Vec<(Cell, Vec<Cell>)> = match self.config.frontier_grouping {
            FrontierGrouping::Clusters => cluster_frontiers(&emap.traversable, &frontiers.pieces, &self.config.clusters)?
                .clusters
                .into_iter()
                .map(|c| match self.config.cluster_representative {
                    ClusterRepresentative::Centroid => (c.representative, c.points),
                    ClusterRepresentative::NearestToAgent => (nearest_point(&c.points, agent_cell).unwrap_or(c.representative), c.points),
                })
                .collect(),
            FrontierGrouping::Points => match frontiers.points.split_first() {
                Some((&first, rest)) => spread_points(first, rest, spacing_cells).into_iter().map(|p| (p, vec![p])).collect(),
                None => Vec::new(),
            },
            // Each frontier piece, represented by its point nearest its centroid.
            FrontierGrouping::Pieces => frontiers.pieces.iter().filter_map(|p| Some((representative_point(&p.points)?.1, p.points.clone()))).collect(),
        };
        self.timings.clustering_ms += t_cluster.elapsed().as_secs_f64() * 1e3;
        let cell_m = emap.obstacles.cell_size_m();
        let t_traj = std::time::Instant::now();
        let mut reps: Vec<(usize, (usize, usize))> = Vec::new();
        // The points each frontier's facts are read at (`pooled_facts`): cells and floor
        // points, by id - 1.
        let mut fact_points: Vec<(Vec<Cell>, Vec<[f64; 2]>)> = Vec::new();
        let centre_m = |c: &Cell| emap.obstacles.cell_centre_m(c.0, c.1);
        let mut groups = Vec::with_capacity(representatives.len());
        for (rep, points) in representatives {
            let xz = emap.obstacles.cell_centre_m(rep.0, rep.1);
            let given_up = self.failed_frontiers.iter().any(|f| (f[0] - xz[0]).hypot(f[1] - xz[1]) < 0.5);
            groups.push(FrontierGroup { frontier_id: (!given_up).then_some(reps.len() + 1), representative_xz_m: xz, points_xz_m: points.iter().map(centre_m).collect() });
            if given_up {
                continue;
            }
            reps.push((reps.len() + 1, rep));
            let cells = if self.config.pooled_facts { spread_points(rep, &points, spacing_cells) } else { vec![rep] };
            let xz: Vec<[f64; 2]> = cells.iter().map(|c| emap.obstacles.cell_centre_m(c.0, c.1)).collect();
            fact_points.push((cells, xz));
        }
        self.events.push(NavEvent::Frontiers { step: self.steps, grouping: self.config.frontier_grouping, points_xz_m: frontiers.points.iter().map(centre_m).collect(), groups });
        if reps.is_empty() {
            self.events.push(NavEvent::NoFrontiers { step: self.steps });
            return Ok(false);
        }
        // Passable: traversable floor, plus what the camera cannot see but the agent has stood on
        // or stands beside: non-obstacle cells within `blind_radius_m` of the agent (the floor
        // closer than camera_height / tan(vFoV / 2) is out of view) and along its history.
        let mut passable = emap.traversable.clone();
        open_disc(&mut passable, &emap.obstacles, agent_cell, self.config.blind_radius_m);
        for xz in &self.history_xz_m {
            if let Some(c) = emap.obstacles.cell_at_m(*xz) {
                open_disc(&mut passable, &emap.obstacles, c, 0.3);
            }
        }
        // The agent's own footprint is free whatever the map says (see
        // `FrontierConfig::agent_clear_radius_cells`), or no trajectory could start.
        let footprint = self.config.frontiers.agent_clear_radius_cells;
        passable.fill_square(agent_cell, footprint, true);
        let clearance = clearance_cells(&emap.obstacles);
        let goals: Vec<_> = reps.iter().map(|(_, c)| *c).collect();
        let mut trajectories = guidance_trajectories(&passable, &clearance, agent_cell, &goals, &self.config.trajectory)?;
        if trajectories.iter().all(Option::is_none) {
            // Nothing reachable over observed floor: allow unobserved cells that are not
            // obstacles (the local planner treats them as passable too).
            let mut open = emap.obstacles.map(|&o| !o);
            open.fill_square(agent_cell, footprint, true);
            trajectories = guidance_trajectories(&open, &clearance, agent_cell, &goals, &self.config.trajectory)?;
        }
        self.timings.trajectories_ms += t_traj.elapsed().as_secs_f64() * 1e3;
        // The reachable frontiers, shortest trajectories first, at most `max_frontiers`.
        let mut reachable: Vec<(usize, (usize, usize), crate::trajectory::Trajectory)> = reps.iter().zip(trajectories).filter_map(|((id, rep), t)| t.map(|t| (*id, *rep, t))).collect();
        if reachable.is_empty() {
            self.events.push(NavEvent::Unreachable { step: self.steps, frontiers: reps.len() });
            return Ok(false);
        }
        reachable.sort_by(|a, b| a.2.length_cells.total_cmp(&b.2.length_cells));
        reachable.truncate(self.config.max_frontiers.max(1));
        reachable.sort_by_key(|r| r.0);
        let cam_y = obs.world_from_camera.translation.vector.y;
        let fpv_k = Intrinsics::from_hfov(self.config.fpv_width, self.config.fpv_height, self.config.fpv_hfov_deg.to_radians());
        let agent_eye = Point3::new(agent[0] as f32, cam_y, agent[1] as f32);
        let wants_images = self.planner.wants_images();
        let needs_views = wants_images || self.config.keep_images || self.planner.reads_views();
        let mut views = Vec::new();
        let t_objects = std::time::Instant::now();
        let objects = if needs_views { self.object_splats() } else { ObjectSplats::default() };
        self.timings.fpv_ms += t_objects.elapsed().as_secs_f64() * 1e3;
        // The facts every planner gets, read at the frontier's fact points; those from its FPV
        // and the mapped objects are added where views are rendered.
        let heading = Self::heading(obs);
        let map_facts = |id: usize, xz_m: [f64; 2], traj: &crate::trajectory::Trajectory| {
            let (cells, points) = &fact_points[id - 1];
            let unknown_area_m2 = unexplored_area_m2(&seen_map, cells, self.config.frontiers.refine_radius_cells + 1, f64::from(self.config.context_radius_m)) as f32;
            FrontierFacts { frontier_id: id, xz_m, path_length_m: (traj.length_cells * cell_m) as f32, unobserved_share: 0.0, categories_seen: Vec::new(), categories_near: Vec::new(), unknown_area_m2, target_sightings: self.sightings.pointing_at(points, &self.config.sighting).len() as u32, categories_beyond: self.context_sightings.beyond(points, &self.config.sighting), turn_deg: traj.initial_turn_rad(heading, TURN_LEAD_M / cell_m).to_degrees() as f32, from_explored_goal_m: explored_goal.map(|g| (g[0] - xz_m[0]).hypot(g[1] - xz_m[1]) as f32) }
        };
        for (id, rep, traj) in &reachable {
            let rep_xz = emap.obstacles.cell_centre_m(rep.0, rep.1);
            if !needs_views {
                let facts = map_facts(*id, rep_xz, traj);
                views.push(FrontierView { frontier_id: *id, xz_m: rep_xz, trajectory_cells: traj.cells.clone(), path_length_m: facts.path_length_m, viewpoint: None, gaze_px: None, fpv: None, facts });
                continue;
            }
            let frontier = Point3::new(rep_xz[0] as f32, cam_y, rep_xz[1] as f32);
            let points: Vec<Point3<f32>> = traj
                .cells
                .iter()
                .map(|c| {
                    let xz = emap.obstacles.cell_centre_m(c.0, c.1);
                    Point3::new(xz[0] as f32, cam_y, xz[1] as f32)
                })
                .collect();
            let t_view = std::time::Instant::now();
            let viewpoint = match select_viewpoint(&self.map.gaussians, &fpv_k, &agent_eye, &points, &frontier, &Vector3::y(), &self.config.viewpoint) {
                Ok(v) => v,
                // No trajectory point in (r_min, r_max] (the frontier is close): view from the agent.
                Err(crate::viewpoint::ViewpointError::NoCandidate) => {
                    let from_agent = ViewpointConfig { mode: ViewpointMode::FromAgent, ..self.config.viewpoint };
                    match select_viewpoint(&self.map.gaussians, &fpv_k, &agent_eye, &points, &frontier, &Vector3::y(), &from_agent) {
                        Ok(v) => v,
                        Err(e) => {
                            self.events.push(NavEvent::ViewpointFailed { step: self.steps, frontier_id: *id, error: e.to_string() });
                            continue;
                        }
                    }
                }
                Err(e) => {
                    self.events.push(NavEvent::ViewpointFailed { step: self.steps, frontier_id: *id, error: e.to_string() });
                    continue;
                }
            };
            self.timings.viewpoints_ms += t_view.elapsed().as_secs_f64() * 1e3;
            let t_fpv = std::time::Instant::now();
            let pose = viewpoint.world_from_camera;
            let fpv = render(&self.map.gaussians, &Camera::Pinhole(PinholeCamera { world_from_camera: pose, intrinsics: fpv_k }), &RenderOptions { semantic: self.map.gaussians.labels.is_some(), ..RenderOptions::default() })?;
            let gaze_px = fpv_k.project(&(pose.inverse() * frontier).coords);
            let (w, h) = (fpv_k.width as usize, fpv_k.height as usize);
            let n = (w * h) as f32;
            let unobserved = fpv.opacity.iter().filter(|a| **a < self.config.active.tau).count() as f32 / n;
            // Category shares, weighted toward the gaze point when it is drawn.
            let sigma = self.config.gaze_sigma_share * w as f32;
            let weight = |p: usize| -> f32 {
                match gaze_px.filter(|_| self.config.annotation.gaze_point) {
                    Some((gu, gv)) => {
                        let (du, dv) = ((p % w) as f32 + 0.5 - gu, (p / w) as f32 + 0.5 - gv);
                        (-(du * du + dv * dv) / (2.0 * sigma * sigma)).exp()
                    }
                    None => 1.0,
                }
            };
            let total_weight: f32 = (0..w * h).map(weight).sum::<f32>().max(1e-6);
            let mut counts: HashMap<String, f32> = HashMap::new();
            if let Some(labels) = &fpv.semantic {
                for (p, l) in labels.iter().enumerate() {
                    if let Some(cat) = self.instance_categories.get(l) {
                        *counts.entry(cat.clone()).or_insert(0.0) += weight(p);
                    }
                }
            }
            let mut seen: Vec<(String, f32)> = counts.into_iter().map(|(c, k)| (c, k / total_weight)).collect();
            seen.sort_by(|a, b| a.0.cmp(&b.0));
            let categories_near = objects.near(&fact_points[*id - 1].1, self.config.context_radius_m);
            let facts = FrontierFacts { unobserved_share: unobserved, categories_seen: seen, categories_near, ..map_facts(*id, rep_xz, traj) };
            let image = (self.config.keep_images || wants_images).then(|| annotate_fpv(fpv_k.width, fpv_k.height, &fpv.colour, &fpv.opacity, gaze_px, &self.config.annotation));
            views.push(FrontierView { frontier_id: *id, xz_m: rep_xz, trajectory_cells: traj.cells.clone(), path_length_m: facts.path_length_m, viewpoint: Some(viewpoint), gaze_px, fpv: image, facts });
            self.timings.fpv_ms += t_fpv.elapsed().as_secs_f64() * 1e3;
        }
        if views.is_empty() {
            self.events.push(NavEvent::Unreachable { step: self.steps, frontiers: reps.len() });
            return Ok(false);
        }
        let offered: Vec<(usize, [f64; 2])> = views.iter().map(|v| (v.frontier_id, v.xz_m)).collect();
        let ids: Vec<usize> = offered.iter().map(|(id, _)| *id).collect();
        let facts: Vec<FrontierFacts> = views.iter().map(|v| v.facts.clone()).collect();
        // The visual prompt: annotated FPVs beside the annotated BEV, one composite image X.
        let t_prompt = std::time::Instant::now();
        let (mut images, mut prompt) = (Vec::new(), String::new());
        if self.config.keep_images || wants_images {
            let history: Vec<(usize, usize)> = self.history_xz_m.iter().filter_map(|&xz| emap.obstacles.cell_at_m(xz)).collect();
            let bev_frontiers: Vec<BevFrontier> = views.iter().filter_map(|v| emap.obstacles.cell_at_m(v.xz_m).map(|cell| BevFrontier { id: v.frontier_id, cell, trajectory: v.trajectory_cells.clone() })).collect();
            let mut bev = annotate_bev(&emap, &history, agent_cell, Self::heading(obs), &bev_frontiers, &self.config.annotation);
            let rays: Vec<_> = self.sightings.open().map(|s| s.ray_cells(3.0, cell_m, |xz| emap.obstacles.cell_at_m(xz), |c| emap.obstacles[c])).collect();
            draw_sightings_bev(&mut bev, &rays, &self.config.annotation);
            let context = self.context_sightings.rays(cell_m, |xz| emap.obstacles.cell_at_m(xz));
            draw_context_sightings_bev(&mut bev, &context, &self.config.annotation);
            let mut extra: Vec<(usize, usize)> = bev_frontiers.iter().map(|f| f.cell).collect();
            extra.extend(context_ray_extent(&context, &self.config.annotation));
            extra.push(agent_cell);
            let (bev, _) = crop_bev(&bev, &emap, &extra, 20, &self.config.annotation);
            let fpvs: Vec<(usize, Image<Rgb8>)> = views.iter().filter_map(|v| v.fpv.clone().map(|f| (v.frontier_id, f))).collect();
            let x = composite(&fpvs, &bev, 3);
            if let Some(template) = &self.planner_prompt {
                let image_list = format!("one composite image: the FPVs of frontiers {} (labelled in their top-left corners) on the left, the bird's-eye map on the right", ids.iter().map(ToString::to_string).collect::<Vec<_>>().join(", "));
                let notes = PromptTemplate::detector_notes(&self.target, &facts);
                prompt = template.fill_planner(&self.target, &ids, &image_list, &notes, &crate::annotate::unobserved_colour_name(self.config.annotation.unobserved_colour))?;
                images.push(QueryImage::png("composite X", encode_png(&x)));
            }
            self.events.push(NavEvent::Composite { step: self.steps, image: x, prompt: prompt.clone() });
        }
        self.timings.visual_prompt_ms += t_prompt.elapsed().as_secs_f64() * 1e3;
        self.events.push(NavEvent::FrontierViews { step: self.steps, views });
        let query = PlanningQuery { target_category: self.target.clone(), frontier_ids: ids, images, prompt, frontiers: facts };
        let answer = match timed!(self.timings.planner_ms, self.planner.choose(&query)) {
            Ok(a) => a,
            Err(e) => {
                // A planner that fails (timeout, HTTP error, unusable answer) does not end the
                // episode: the shortest trajectory's frontier is taken, and the failure is kept.
                let nearest = query.frontiers.iter().min_by(|a, b| a.path_length_m.total_cmp(&b.path_length_m)).map(|f| f.frontier_id);
                self.events.push(NavEvent::PlannerFailed { step: self.steps, error: e.to_string() });
                PlannerAnswer { per_frontier: Vec::new(), reasoning: format!("planner failed ({e}); fell back to the nearest frontier"), chosen_frontier: nearest, confidence: None, raw_text: String::new(), planner: format!("{} (failed, nearest fallback)", self.planner.name()) }
            }
        };
        let chosen = answer.chosen_frontier.and_then(|id| offered.iter().find(|(i, _)| *i == id)).copied().unwrap_or(offered[0]);
        self.events.push(NavEvent::Planned { step: self.steps, frontiers: offered, answer });
        self.planned_at_step = self.steps;
        // A sighting is followed once: the frontier it pointed to was chosen.
        for i in self.sightings.pointing_at(&fact_points[chosen.0 - 1].1, &self.config.sighting) {
            self.sightings.sightings[i].followed = true;
        }
        self.set_goal(Some(Goal::Frontier { id: chosen.0, xz_m: chosen.1 }));
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use super::{nearest_point, spread_points};

    /// The kept points start with the representative, lie `spacing` apart, and every point
    /// lies within `spacing` of one of them (checked by brute force on a line and a block).
    #[test]
    fn spread_points_cover_the_points_at_the_spacing() {
        let line: Vec<(usize, usize)> = (0..40).map(|c| (5, c)).collect();
        assert_eq!(spread_points((5, 20), &line, 10.0), vec![(5, 20), (5, 0), (5, 10), (5, 30)]);
        let block: Vec<(usize, usize)> = (0..12).flat_map(|r| (0..17).map(move |c| (r, c))).collect();
        for spacing in [1.0, 2.5, 4.0, 7.0] {
            let kept = spread_points((6, 8), &block, spacing);
            assert_eq!(kept[0], (6, 8));
            let d = |a: (usize, usize), b: (usize, usize)| (a.0.abs_diff(b.0) as f64).hypot(a.1.abs_diff(b.1) as f64);
            for (i, a) in kept.iter().enumerate() {
                assert!(kept[i + 1..].iter().all(|b| d(*a, *b) >= spacing), "spacing {spacing}: {kept:?}");
            }
            assert!(block.iter().all(|p| kept.iter().any(|k| d(*k, *p) < spacing)), "spacing {spacing}: a point is left uncovered");
        }
    }

    #[test]
    fn nearest_point_is_the_first_of_the_closest() {
        let points = vec![(10, 10), (4, 7), (6, 3), (3, 6)];
        assert_eq!(nearest_point(&points, (5, 5)), Some((4, 7)));
        assert_eq!(nearest_point(&points, (9, 9)), Some((10, 10)));
        assert_eq!(nearest_point(&points, (6, 0)), Some((6, 3)));
        assert_eq!(nearest_point(&[], (0, 0)), None);
    }

}
