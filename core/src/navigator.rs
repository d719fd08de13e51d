//! The episode loop: `Navigator::step(observation) -> action`, environment-agnostic.
//!
//! Per step: the RGB-D frame goes into the Gaussian map; the detector looks for the target; a
//! confirmed target becomes the goal, approached with the FMM local planner until the agent is
//! within `stop_distance_m` of it, then STOP. Without a goal the navigator plans: active
//! perception first (at the episode start and whenever a frontier goal is reached, in place of a
//! 360 deg spin), then the exploration map, frontiers, clustering and guidance trajectories, the
//! FPV of each frontier rendered from its virtual viewpoint, and the planner's choice. Every
//! decision is kept as a [`NavEvent`] for the viewer.
//!
//! This first version re-verifies nothing (a detection with enough pixels is trusted), and the
//! events are in memory only (no recording yet).

use crate::active::{ActiveConfig, plan_view};
use crate::detect::{Detector, DetectorInput};
use crate::exploration::{ExplorationConfig, ExplorationMap, MapExtent, build_exploration_map, heading_in_map_rad};
use crate::frontiers::{ClusterConfig, FrontierConfig, cluster_frontiers, extract_frontiers};
use crate::local_planner::{Action, LocalPlanner, LocalPlannerConfig};
use crate::mapping::{GaussianMap, MappingConfig, RgbdFrame};
use crate::policy::{FrontierFacts, Planner, PlannerAnswer, PlanningQuery};
use crate::trajectory::{TrajectoryConfig, clearance_cells, guidance_trajectories};
use crate::viewpoint::{ViewpointConfig, ViewpointMode, initial_viewpoint};
use gsnav_renderer::camera::{Intrinsics, PinholeCamera, look_at};
use gsnav_renderer::raster::{RenderOptions, render};
use gsnav_renderer::Camera;
use nalgebra::{Isometry3, Point3, Vector3};
use std::collections::{HashMap, VecDeque};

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
    #[error("planner failed: {0}")]
    Planner(String),
}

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
#[derive(Clone, Debug)]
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
    /// Steps without getting 5 cm closer to the goal before giving it up.
    pub stall_steps: u32,
    /// A stalled target goal ends the episode with STOP when this close (metres).
    pub stall_stop_distance_m: f32,
    /// FPV size for the planner's frontier views.
    pub fpv_width: u32,
    pub fpv_height: u32,
}

impl Default for NavigatorConfig {
    fn default() -> Self {
        Self {
            mapping: MappingConfig { iterations: 0, stride: 2, ..MappingConfig::default() },
            exploration: ExplorationConfig::default(),
            frontiers: FrontierConfig::default(),
            clusters: ClusterConfig::default(),
            trajectory: TrajectoryConfig::default(),
            local: LocalPlannerConfig::default(),
            active: ActiveConfig::default(),
            viewpoint: ViewpointConfig { mode: ViewpointMode::InitialOnly, ..ViewpointConfig::default() },
            active_perception: true,
            map_size_m: 30.0,
            camera_height_m: 0.88,
            min_target_pixels: 150,
            stop_distance_m: 0.8,
            blind_radius_m: 1.6,
            stall_steps: 25,
            stall_stop_distance_m: 1.5,
            fpv_width: 96,
            fpv_height: 72,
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
}

/// What happened, for the viewer and the episode picture.
#[derive(Clone, Debug)]
pub enum NavEvent {
    ActivePerception { step: u32, yaw_steps: i32, pitch_steps: i32, unobserved_share: f32 },
    Planned { step: u32, frontiers: Vec<(usize, [f64; 2])>, answer: PlannerAnswer },
    Detected { step: u32, category: String, pixels: u32, xz_m: [f64; 2] },
    NoFrontiers { step: u32 },
    /// Frontiers exist but no guidance trajectory reaches any of them.
    Unreachable { step: u32, frontiers: usize },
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
    planner: Box<dyn Planner>,
    detector: Box<dyn Detector>,
    /// Instance id -> category, to read the map's semantic labels in FPVs.
    instance_categories: HashMap<u32, String>,
    local: LocalPlanner,
    pending: VecDeque<Action>,
    extent: Option<MapExtent>,
    steps: u32,
    need_look_around: bool,
    failed_frontiers: Vec<[f64; 2]>,
    /// Targets given up on (unreachable or no progress); detections near them are ignored.
    failed_targets: Vec<[f64; 2]>,
    /// Centre of the target object being approached.
    target_centre_xz_m: Option<[f64; 2]>,
    /// Steps since the distance to the current goal last improved, and the best distance.
    stalled_steps: u32,
    best_goal_distance_m: f64,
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
        Ok(Self {
            config,
            target: target.to_string(),
            map,
            events: Vec::new(),
            history_xz_m: Vec::new(),
            goal: None,
            planner,
            detector,
            instance_categories,
            local,
            pending: VecDeque::new(),
            extent: None,
            steps: 0,
            need_look_around: true,
            failed_frontiers: Vec::new(),
            failed_targets: Vec::new(),
            target_centre_xz_m: None,
            stalled_steps: 0,
            best_goal_distance_m: f64::INFINITY,
        })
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

    /// One step: map, detect, decide.
    pub fn step(&mut self, obs: &NavObservation) -> Result<Action, NavError> {
        self.steps += 1;
        let agent = Self::agent_xz(obs);
        if self.extent.is_none() {
            self.extent = Some(MapExtent::centred(agent, self.config.map_size_m, self.config.exploration.cell_size_m));
        }
        self.history_xz_m.push(agent);
        self.map.insert(RgbdFrame {
            rgb: obs.rgb.iter().map(|p| p.map(|c| f32::from(c) / 255.0)).collect(),
            depth_m: obs.depth_m.clone(),
            semantic: obs.semantic.clone(),
            intrinsics: obs.intrinsics,
            world_from_camera: obs.world_from_camera,
        })?;
        self.detect_target(obs);
        if let Some(a) = self.pending.pop_front() {
            return Ok(a);
        }
        for _ in 0..3 {
            if self.goal.is_none() {
                if self.need_look_around {
                    self.need_look_around = false;
                    if self.look_around(obs)?
                        && let Some(a) = self.pending.pop_front()
                    {
                        return Ok(a);
                    }
                }
                if !self.plan(obs)? {
                    // Nothing to explore: look around again, else give up.
                    return Ok(Action::TurnLeft);
                }
            }
            let Some(goal) = self.goal else { continue };
            let xz = match goal {
                Goal::Frontier { xz_m, .. } | Goal::Target { xz_m } => xz_m,
            };
            let d = (agent[0] - xz[0]).hypot(agent[1] - xz[1]);
            if d + 0.05 < self.best_goal_distance_m {
                self.best_goal_distance_m = d;
                self.stalled_steps = 0;
            } else {
                self.stalled_steps += 1;
            }
            if let Goal::Target { .. } = goal {
                if d <= f64::from(self.config.stop_distance_m) {
                    return Ok(Action::Stop);
                }
                // No progress toward a target in view: stop if it is close, else drop it.
                if self.stalled_steps >= self.config.stall_steps {
                    if d <= f64::from(self.config.stall_stop_distance_m) {
                        return Ok(Action::Stop);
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
            let Some(emap) = self.exploration_map(feet)? else { continue };
            let mut goal_grid = emap.obstacles.filled_like(false);
            let Some(cell) = emap.obstacles.cell_at_m(xz) else {
                self.set_goal(None);
                continue;
            };
            goal_grid[cell] = true;
            match self.local.plan(&emap.obstacles, &goal_grid, agent, Self::heading(obs)) {
                Ok(step) if step.action == Action::Stop => {
                    if matches!(goal, Goal::Target { .. }) {
                        return Ok(Action::Stop);
                    }
                    // Frontier reached: look around and plan again.
                    self.set_goal(None);
                    self.need_look_around = true;
                }
                Ok(step) => return Ok(step.action),
                Err(_) => {
                    // Unreachable on the current map: drop it and plan again.
                    match goal {
                        Goal::Frontier { xz_m, .. } => self.failed_frontiers.push(xz_m),
                        Goal::Target { xz_m } => self.failed_targets.push(self.target_centre_xz_m.unwrap_or(xz_m)),
                    }
                    self.set_goal(None);
                }
            }
        }
        Ok(Action::TurnLeft)
    }

    fn set_goal(&mut self, goal: Option<Goal>) {
        self.goal = goal;
        self.stalled_steps = 0;
        self.best_goal_distance_m = f64::INFINITY;
    }

    /// Turns toward the biggest unobserved region (active perception) or spins once.
    fn look_around(&mut self, obs: &NavObservation) -> Result<bool, NavError> {
        if self.config.active_perception {
            let r = plan_view(&self.map.gaussians, &obs.world_from_camera, 0.0, &Vector3::y(), &self.config.active)?;
            let Some(adj) = r.adjustment else { return Ok(false) };
            self.events.push(NavEvent::ActivePerception { step: self.steps, yaw_steps: adj.yaw_steps, pitch_steps: adj.pitch_steps, unobserved_share: r.unobserved_fraction });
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

    /// A detection of the target with enough pixels becomes the goal.
    fn detect_target(&mut self, obs: &NavObservation) {
        let k = obs.intrinsics;
        let input = DetectorInput { width: k.width, height: k.height, rgb: &obs.rgb, semantic: obs.semantic.as_deref() };
        let dets = self.detector.detect(&input, std::slice::from_ref(&self.target));
        let Some(best) = dets.iter().filter(|d| d.pixels >= self.config.min_target_pixels).max_by_key(|d| d.pixels) else { return };
        // The target's floor position: the median (x, z) of its back-projected pixels (of its
        // instance mask when the detector knows it, else of its box).
        let [x0, y0, x1, y1] = best.bbox;
        let (mut xs, mut zs) = (Vec::new(), Vec::new());
        let agent = Self::agent_xz(obs);
        let mut nearest = (f64::INFINITY, [0.0f64; 2]);
        for y in y0..y1 {
            for x in x0..x1 {
                let p = (y * k.width + x) as usize;
                let on_object = match (best.instance_id, obs.semantic.as_deref()) {
                    (Some(id), Some(sem)) => sem[p] == id,
                    _ => true,
                };
                let d = obs.depth_m[p];
                if on_object && d > 0.0 {
                    let w = obs.world_from_camera * Point3::from(k.unproject(x as f32 + 0.5, y as f32 + 0.5) * d);
                    xs.push(w.x);
                    zs.push(w.z);
                    let dist = (f64::from(w.x) - agent[0]).hypot(f64::from(w.z) - agent[1]);
                    if dist < nearest.0 {
                        nearest = (dist, [f64::from(w.x), f64::from(w.z)]);
                    }
                }
            }
        }
        if xs.is_empty() {
            return;
        }
        let mid = xs.len() / 2;
        let centre = [f64::from(*xs.select_nth_unstable_by(mid, f32::total_cmp).1), f64::from(*zs.select_nth_unstable_by(mid, f32::total_cmp).1)];
        if self.failed_targets.iter().any(|f| (f[0] - centre[0]).hypot(f[1] - centre[1]) < 1.0) {
            return;
        }
        // Head for the object's nearest visible point (success is measured to the object's
        // extent, not its centre), remembering the centre to recognise the object again.
        self.target_centre_xz_m = Some(centre);
        let xz = nearest.1;
        self.events.push(NavEvent::Detected { step: self.steps, category: best.category.clone(), pixels: best.pixels, xz_m: xz });
        if matches!(self.goal, Some(Goal::Target { .. })) {
            // Refine the position of the target already being approached.
            self.goal = Some(Goal::Target { xz_m: xz });
        } else {
            self.set_goal(Some(Goal::Target { xz_m: xz }));
        }
    }

    /// Frontiers -> clusters -> trajectories -> FPV facts -> planner. False when there is nothing
    /// to explore.
    fn plan(&mut self, obs: &NavObservation) -> Result<bool, NavError> {
        let feet = self.feet_y(obs);
        let Some(emap) = self.exploration_map(feet)? else { return Ok(false) };
        let agent = Self::agent_xz(obs);
        let Some(agent_cell) = emap.obstacles.cell_at_m(agent) else { return Ok(false) };
        let explored = emap.explored();
        let frontiers = extract_frontiers(&emap.obstacles, &explored, &emap.traversable, agent_cell, &self.config.frontiers)?;
        let clustering = cluster_frontiers(&emap.traversable, &frontiers.pieces, &self.config.clusters)?;
        let cell_m = emap.obstacles.cell_size_m();
        let mut reps: Vec<(usize, (usize, usize))> = Vec::new();
        for c in &clustering.clusters {
            let xz = emap.obstacles.cell_centre_m(c.representative.0, c.representative.1);
            if self.failed_frontiers.iter().any(|f| (f[0] - xz[0]).hypot(f[1] - xz[1]) < 0.5) {
                continue;
            }
            reps.push((reps.len(), c.representative));
        }
        if reps.is_empty() {
            self.events.push(NavEvent::NoFrontiers { step: self.steps });
            return Ok(false);
        }
        // Passable: traversable floor, plus what the camera cannot see but the agent has stood on
        // or stands beside: non-obstacle cells within `blind_radius_m` of the agent (the floor
        // closer than camera_height / tan(vFoV / 2) is out of view) and along its history.
        let mut passable = emap.traversable.clone();
        let mut open_disc = |centre: (usize, usize), radius_m: f64| {
            let r = (radius_m / cell_m) as isize;
            for dr in -r..=r {
                for dc in -r..=r {
                    let (rr, cc) = (centre.0 as isize + dr, centre.1 as isize + dc);
                    if dr * dr + dc * dc <= r * r
                        && rr >= 0
                        && cc >= 0
                        && let Some(v) = passable.get_mut(rr as usize, cc as usize)
                    {
                        *v |= !emap.obstacles[(rr as usize, cc as usize)];
                    }
                }
            }
        };
        open_disc(agent_cell, self.config.blind_radius_m);
        for xz in &self.history_xz_m {
            if let Some(c) = emap.obstacles.cell_at_m(*xz) {
                open_disc(c, 0.3);
            }
        }
        let clearance = clearance_cells(&emap.obstacles);
        let goals: Vec<_> = reps.iter().map(|(_, c)| *c).collect();
        let mut trajectories = guidance_trajectories(&passable, &clearance, agent_cell, &goals, &self.config.trajectory)?;
        if trajectories.iter().all(Option::is_none) {
            // Nothing reachable over observed floor: allow unobserved cells that are not
            // obstacles (the local planner treats them as passable too).
            let open = emap.obstacles.map(|&o| !o);
            trajectories = guidance_trajectories(&open, &clearance, agent_cell, &goals, &self.config.trajectory)?;
        }
        let cam_y = obs.world_from_camera.translation.vector.y;
        let fpv_k = Intrinsics::from_hfov(self.config.fpv_width, self.config.fpv_height, 79f32.to_radians());
        let mut facts = Vec::new();
        let mut offered = Vec::new();
        for ((id, rep), traj) in reps.iter().zip(&trajectories) {
            let rep_xz = emap.obstacles.cell_centre_m(rep.0, rep.1);
            let frontier = Point3::new(rep_xz[0] as f32, cam_y, rep_xz[1] as f32);
            let (path_m, points): (f32, Vec<Point3<f32>>) = match traj {
                Some(t) => (
                    (t.length_cells * cell_m) as f32,
                    t.cells.iter().map(|c| {
                        let xz = emap.obstacles.cell_centre_m(c.0, c.1);
                        Point3::new(xz[0] as f32, cam_y, xz[1] as f32)
                    }).collect(),
                ),
                None => continue,
            };
            let pose = if let Ok(v) = initial_viewpoint(&points, &frontier, &Vector3::y(), &self.config.viewpoint) {
                v.world_from_camera
            } else {
                // No trajectory point in (r_min, r_max]: view from the agent.
                let eye = Point3::new(agent[0] as f32, cam_y, agent[1] as f32);
                let Ok(p) = look_at(&eye, &frontier, &Vector3::y()) else { continue };
                p
            };
            let fpv = render(&self.map.gaussians, &Camera::Pinhole(PinholeCamera { world_from_camera: pose, intrinsics: fpv_k }), &RenderOptions { semantic: self.map.gaussians.labels.is_some(), ..RenderOptions::default() })?;
            let n = fpv.opacity.len() as f32;
            let unobserved = fpv.opacity.iter().filter(|a| **a < self.config.active.tau).count() as f32 / n;
            let mut counts: HashMap<String, u32> = HashMap::new();
            if let Some(labels) = &fpv.semantic {
                for l in labels {
                    if let Some(cat) = self.instance_categories.get(l) {
                        *counts.entry(cat.clone()).or_insert(0) += 1;
                    }
                }
            }
            let mut seen: Vec<(String, f32)> = counts.into_iter().map(|(c, k)| (c, k as f32 / n)).collect();
            seen.sort_by(|a, b| a.0.cmp(&b.0));
            facts.push(FrontierFacts { frontier_id: *id, path_length_m: path_m, unobserved_share: unobserved, categories_seen: seen });
            offered.push((*id, rep_xz));
        }
        if offered.is_empty() {
            self.events.push(NavEvent::Unreachable { step: self.steps, frontiers: reps.len() });
            return Ok(false);
        }
        let query = PlanningQuery { target_category: self.target.clone(), frontier_ids: offered.iter().map(|(id, _)| *id).collect(), images: Vec::new(), prompt: String::new(), frontiers: facts };
        let answer = self.planner.choose(&query).map_err(|e| NavError::Planner(e.to_string()))?;
        let chosen = answer.chosen_frontier.and_then(|id| offered.iter().find(|(i, _)| *i == id)).copied().unwrap_or(offered[0]);
        self.events.push(NavEvent::Planned { step: self.steps, frontiers: offered, answer });
        self.set_goal(Some(Goal::Frontier { id: chosen.0, xz_m: chosen.1 }));
        Ok(true)
    }
}
