//! ObjectNav goals and episodes, following Habitat's rules (REFERENCE section 4):
//!
//! - View points of a goal object: navigable positions within `max_distance_m` (1.0 m, measured
//!   in the floor plane) of the object's box from which some of the object is visible. gsnav
//!   tests visibility by casting rays from the camera (0.88 m above the floor, looking level
//!   toward the box centre) to sample points on the object's triangles; a sample counts when the
//!   first surface the ray hits belongs to the object and it lies inside the camera's field of
//!   view. `iou` in the written file is the visible share of the samples (Habitat writes its own
//!   rendered-coverage score there).
//! - Distance to goal: geodesic distance to the nearest view point of any instance of the
//!   category (one multi-source Dijkstra over the 5 cm grid per category).
//! - Episode sampling: random navigable start on the goal's island, geodesic distance in
//!   [1, 30] m, near-straight episodes (geodesic / Euclidean < 1.05) kept only with probability
//!   20 (ratio - 0.98)^2, random yaw.

use crate::bvh::Bvh;
use crate::env::{Env, yaw_to_xyzw, yaw_towards};
use crate::mesh::Aabb;
use crate::nav::{DistanceField, NavGrid};
use crate::rng::SplitMix64;
use crate::scene::{Instance, Rect};
use nalgebra::{Point3, Vector3};
use std::collections::BTreeMap;

/// HM3D ObjectNav categories in task-id order (chair 0 ... sofa 5).
pub const HM3D_CATEGORIES: [&str; 6] = ["chair", "bed", "plant", "toilet", "tv_monitor", "sofa"];

/// MP3D ObjectNav's 21 categories in task-id order.
pub const MP3D_CATEGORIES: [&str; 21] = [
    "chair",
    "table",
    "picture",
    "cabinet",
    "cushion",
    "sofa",
    "bed",
    "chest_of_drawers",
    "plant",
    "sink",
    "toilet",
    "stool",
    "towel",
    "tv_monitor",
    "shower",
    "bathtub",
    "counter",
    "fireplace",
    "gym_equipment",
    "seating",
    "clothes",
];

/// View point and episode rules.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeConfig {
    pub categories: Vec<String>,
    /// View points lie within this distance of the object's box (floor plane).
    pub view_point_max_distance_m: f32,
    /// Spacing of candidate view points (Habitat's generator uses about 0.1 m).
    pub view_point_stride_m: f32,
    /// Sample points per object for the visibility test.
    pub visibility_samples: usize,
    pub min_geodesic_m: f32,
    pub max_geodesic_m: f32,
    pub straight_ratio: f32,
    /// Tries per episode before giving up on a scene.
    pub max_tries: usize,
    /// Relative frequency of each of `categories` (same order); empty: all alike.
    pub category_weights: Vec<f32>,
    /// A start-distance distribution to reproduce: geodesic distances (m) at equally spaced
    /// quantiles from 0 to 1 (at least two, ascending). Each episode draws a distance from it
    /// (linear between quantiles) and a start within 0.25 m of it, under the rules above.
    /// Empty: starts uniform over the navigable cells (Habitat's generator).
    pub geodesic_quantiles_m: Vec<f32>,
}

/// Deciles (0, 10, ... 100 %) of the geodesic start-to-goal distance of HM3D v1 ObjectNav
/// (the benchmark of the paper's Table 1 and of its Random row): all 30 val_mini episodes, the
/// 8 whose goals are all on another floor included (docs/hm3d.md, measured from
/// `../shared/data/objectnav`). gsnav houses have one floor, so their far starts stand in for
/// the stairs.
pub const HM3D_V1_GEODESIC_DECILES_M: [f32; 11] = [3.02, 3.67, 4.05, 4.56, 5.82, 6.53, 7.96, 10.66, 12.76, 17.3, 26.25];

/// The same for the 52 same-floor episodes of v1 and v2 val_mini pooled (v2 has no cross-floor
/// episode).
pub const HM3D_SAME_FLOOR_GEODESIC_DECILES_M: [f32; 11] = [1.05, 2.5, 3.43, 3.69, 4.05, 4.64, 5.76, 6.01, 7.64, 8.39, 12.5];

/// Episodes per goal category in HM3D v1 val_mini (chair, bed, plant, toilet, tv_monitor, sofa,
/// as [`HM3D_CATEGORIES`]).
pub const HM3D_V1_CATEGORY_EPISODES: [f32; 6] = [7.0, 7.0, 5.0, 5.0, 3.0, 3.0];

impl EpisodeConfig {
    /// HM3D v1's episode statistics on top of Habitat's rules: the start-distance deciles and
    /// the category frequencies of its val_mini episodes.
    #[must_use]
    pub fn hm3d() -> Self {
        Self { category_weights: HM3D_V1_CATEGORY_EPISODES.to_vec(), geodesic_quantiles_m: HM3D_V1_GEODESIC_DECILES_M.to_vec(), ..Self::default() }
    }

    /// The weight of `category` ([`Self::category_weights`]; 1 when none are given).
    fn weight_of(&self, category: &str) -> f32 {
        if self.category_weights.is_empty() {
            return 1.0;
        }
        self.categories.iter().position(|c| c == category).and_then(|i| self.category_weights.get(i)).copied().unwrap_or(0.0)
    }

    /// A distance drawn from [`Self::geodesic_quantiles_m`] for `u` in [0, 1).
    fn quantile_distance(&self, u: f32) -> f32 {
        let q = &self.geodesic_quantiles_m;
        let x = u * (q.len() - 1) as f32;
        let i = (x.floor() as usize).min(q.len() - 2);
        q[i] + (x - i as f32) * (q[i + 1] - q[i])
    }
}

impl Default for EpisodeConfig {
    fn default() -> Self {
        Self {
            categories: HM3D_CATEGORIES.iter().map(|s| (*s).to_owned()).collect(),
            view_point_max_distance_m: 1.0,
            view_point_stride_m: 0.1,
            visibility_samples: 32,
            min_geodesic_m: 1.0,
            max_geodesic_m: 30.0,
            straight_ratio: 1.05,
            max_tries: 5000,
            category_weights: Vec::new(),
            geodesic_quantiles_m: Vec::new(),
        }
    }
}

/// A view point of a goal object.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewPoint {
    /// On the floor (agent position).
    pub position: Point3<f32>,
    /// Facing the object's box centre.
    pub yaw_rad: f32,
    /// Share of the object's sample points visible from here.
    pub visible_fraction: f32,
}

/// A goal object with its view points.
#[derive(Clone, Debug, PartialEq)]
pub struct GoalObject {
    pub instance_id: u32,
    pub category: String,
    pub aabb: Aabb,
    pub view_points: Vec<ViewPoint>,
}

/// The goals of one scene: per category, the objects and the distance-to-goal field.
#[derive(Clone, Debug)]
pub struct SceneGoals {
    pub objects: BTreeMap<String, Vec<GoalObject>>,
    pub fields: BTreeMap<String, DistanceField>,
    /// Per category and cell: index into `objects[category]` of the nearest goal.
    pub nearest_object: BTreeMap<String, Vec<u32>>,
}

/// Sample points on an instance's triangles (centroids of evenly spread triangles, and box-face
/// points when there are few triangles).
fn object_samples(env: &Env, inst: &Instance, n: usize) -> Vec<Point3<f32>> {
    let mesh = &env.scene.mesh;
    let tris: Vec<usize> = (0..mesh.triangles.len()).filter(|&t| mesh.tri_instance[t] == inst.id).collect();
    let mut out = Vec::new();
    if tris.is_empty() {
        return out;
    }
    let take = n.min(tris.len()).max(1);
    for k in 0..take {
        let t = tris[k * tris.len() / take];
        let [a, b, c] = mesh.corners(t);
        let centroid = Point3::from((a.coords + b.coords + c.coords) / 3.0);
        let nrm = (b - a).cross(&(c - a));
        let off = if nrm.norm() > 0.0 { nrm.normalize() * 0.002 } else { Vector3::zeros() };
        out.push(centroid + off);
    }
    out
}

/// The view points of one object (Habitat's rule, see the module doc).
#[must_use]
pub fn view_points(env: &Env, bvh: &Bvh, inst: &Instance, cfg: &EpisodeConfig) -> Vec<ViewPoint> {
    let samples = object_samples(env, inst, cfg.visibility_samples);
    if samples.is_empty() {
        return Vec::new();
    }
    let g: &NavGrid = &env.grid;
    let foot = Rect::from_aabb(&inst.aabb);
    let area = foot.inflate(cfg.view_point_max_distance_m);
    let centre = inst.aabb.centre();
    let stride = ((cfg.view_point_stride_m / g.cell_m).round() as usize).max(1);
    let intr = env.sensor_cfg.intrinsics();
    let tan_h = (intr.width as f32 / 2.0) / intr.fx;
    let tan_v = (intr.height as f32 / 2.0) / intr.fy;
    let cam_h = env.agent_cfg.camera_height_m;
    let floor_y = env.scene.floor_y_m;
    let i0 = (((area.min[0] - g.origin[0]) / g.cell_m).floor().max(0.0)) as usize;
    let j0 = (((area.min[1] - g.origin[1]) / g.cell_m).floor().max(0.0)) as usize;
    let i1 = (((area.max[0] - g.origin[0]) / g.cell_m).ceil() as usize).min(g.width);
    let j1 = (((area.max[1] - g.origin[1]) / g.cell_m).ceil() as usize).min(g.height);
    let mut out = Vec::new();
    // Align the stride lattice with the world (cells whose index is a multiple of stride).
    for j in (j0.div_ceil(stride) * stride..j1).step_by(stride) {
        for i in (i0.div_ceil(stride) * stride..i1).step_by(stride) {
            let k = j * g.width + i;
            if !g.navigable[k] {
                continue;
            }
            let p = g.centre(k);
            if foot.distance_to(p) > cfg.view_point_max_distance_m {
                continue;
            }
            let yaw = yaw_towards(p, [centre.x, centre.z]);
            let eye = Point3::new(p[0], floor_y + cam_h, p[1]);
            let fwd = Vector3::new(-yaw.sin(), 0.0, -yaw.cos());
            let right = Vector3::new(-fwd.z, 0.0, fwd.x);
            let mut seen = 0usize;
            for s in &samples {
                let d = s - eye;
                let z = d.dot(&fwd);
                if z <= 0.05 || (d.dot(&right) / z).abs() > tan_h || (d.y / z).abs() > tan_v {
                    continue;
                }
                if let Some(hit) = bvh.cast(&eye, &d, 1e-4, 1.0 + 1e-3)
                    && env.scene.mesh.tri_instance[hit.triangle as usize] == inst.id
                {
                    seen += 1;
                }
            }
            if seen > 0 {
                out.push(ViewPoint { position: Point3::new(p[0], floor_y, p[1]), yaw_rad: yaw, visible_fraction: seen as f32 / samples.len() as f32 });
            }
        }
    }
    out
}

impl SceneGoals {
    /// View points and distance fields for every goal category present in the scene.
    #[must_use]
    pub fn compute(env: &Env, cfg: &EpisodeConfig) -> Self {
        use rayon::prelude::*;
        let bvh = Bvh::build(&env.scene.mesh);
        let goal_instances: Vec<&Instance> = env.scene.instances.iter().filter(|i| i.is_object && cfg.categories.contains(&i.category)).collect();
        // Objects in parallel; collected in instance order, so the result does not depend on threads.
        let per_object: Vec<Vec<ViewPoint>> = goal_instances.par_iter().map(|inst| view_points(env, &bvh, inst, cfg)).collect();
        let mut objects: BTreeMap<String, Vec<GoalObject>> = BTreeMap::new();
        for (inst, vps) in goal_instances.into_iter().zip(per_object) {
            objects.entry(inst.category.clone()).or_default().push(GoalObject {
                instance_id: inst.id,
                category: inst.category.clone(),
                aabb: inst.aabb,
                view_points: vps,
            });
        }
        Self::with_objects(env, objects)
    }

    /// Geodesic distance from a floor point to the nearest view point of a category.
    #[must_use]
    pub fn distance_to_goal(&self, grid: &NavGrid, category: &str, p: [f32; 2]) -> Option<f32> {
        grid.lookup(self.fields.get(category)?, p)
    }

    /// Categories that have at least one view point.
    #[must_use]
    pub fn reachable_categories(&self) -> Vec<String> {
        self.fields.keys().cloned().collect()
    }

    /// The goals a dataset file gives for one scene (its `goals_by_category` entries whose key
    /// starts with the scene file's name), with distance fields from their view points; used to
    /// score episodes exactly against the view points the file was written with.
    #[must_use]
    pub fn from_dataset(env: &Env, dataset: &crate::dataset::ObjectNavDataset, scene_id: &str) -> Self {
        let base = scene_id.rsplit('/').next().unwrap_or(scene_id);
        let mut objects: BTreeMap<String, Vec<GoalObject>> = BTreeMap::new();
        for (key, goals) in &dataset.goals_by_category {
            let Some(cat) = key.strip_prefix(base).and_then(|k| k.strip_prefix('_')) else { continue };
            for g in goals {
                let id = g.object_id.as_u64().map_or(0, |v| v as u32);
                let aabb = env.scene.instance(id).map_or_else(|| Aabb::new(Point3::from(g.position), Point3::from(g.position)), |i| i.aabb);
                let view_points = g
                    .view_points
                    .iter()
                    .map(|v| ViewPoint {
                        position: Point3::from(v.agent_state.position),
                        yaw_rad: crate::env::xyzw_to_yaw(v.agent_state.rotation),
                        visible_fraction: v.iou,
                    })
                    .collect();
                objects.entry(cat.to_owned()).or_default().push(GoalObject { instance_id: id, category: cat.to_owned(), aabb, view_points });
            }
        }
        Self::with_objects(env, objects)
    }

    /// Distance fields for the given objects' view points.
    #[must_use]
    pub fn with_objects(env: &Env, objects: BTreeMap<String, Vec<GoalObject>>) -> Self {
        use rayon::prelude::*;
        let cats: Vec<(&String, &Vec<GoalObject>)> = objects.iter().collect();
        // One field per category, in parallel (each is a sequential, deterministic search).
        let computed: Vec<Option<(String, DistanceField, Vec<u32>)>> = cats
            .par_iter()
            .map(|(cat, objs)| {
                let mut sources = Vec::new();
                let mut labels = Vec::new();
                for (oi, o) in objs.iter().enumerate() {
                    for v in &o.view_points {
                        if let Some(k) = env.grid.cell_of([v.position.x, v.position.z]) {
                            sources.push((k, 0.0));
                            labels.push(oi as u32);
                        }
                    }
                }
                if sources.is_empty() {
                    return None;
                }
                let (f, lab) = env.grid.distance_field_labelled(&sources, &labels);
                Some(((*cat).clone(), f, lab))
            })
            .collect();
        let mut fields = BTreeMap::new();
        let mut nearest_object = BTreeMap::new();
        for (cat, f, lab) in computed.into_iter().flatten() {
            fields.insert(cat.clone(), f);
            nearest_object.insert(cat, lab);
        }
        Self { objects, fields, nearest_object }
    }
}

/// One ObjectNav episode.
#[derive(Clone, Debug, PartialEq)]
pub struct Episode {
    pub episode_id: String,
    pub scene_id: String,
    pub start_position: [f32; 3],
    pub start_rotation: [f32; 4],
    pub object_category: String,
    pub geodesic_distance: f32,
    pub euclidean_distance: f32,
    pub closest_goal_object_id: u32,
}

impl Episode {
    /// The agent state the episode starts in (level camera).
    #[must_use]
    pub fn start_state(&self) -> crate::env::AgentState {
        crate::env::AgentState { position: Point3::from(self.start_position), yaw_rad: crate::env::xyzw_to_yaw(self.start_rotation), tilt_rad: 0.0 }
    }

    /// An episode from a dataset record (real Habitat files or gsnav's own).
    #[must_use]
    pub fn from_record(r: &crate::dataset::EpisodeRecord) -> Self {
        Self {
            episode_id: r.episode_id.clone(),
            scene_id: r.scene_id.clone(),
            start_position: r.start_position,
            start_rotation: r.start_rotation,
            object_category: r.object_category.clone(),
            geodesic_distance: r.info.geodesic_distance,
            euclidean_distance: r.info.euclidean_distance.unwrap_or(f32::NAN),
            closest_goal_object_id: r.info.closest_goal_object_id.as_ref().and_then(serde_json::Value::as_u64).map_or(0, |v| v as u32),
        }
    }
}

/// Samples up to `n` episodes (fewer when the scene cannot provide them within the tries).
#[must_use]
pub fn sample_episodes(env: &Env, goals: &SceneGoals, n: usize, seed: u64, cfg: &EpisodeConfig) -> Vec<Episode> {
    if cfg.geodesic_quantiles_m.len() >= 2 || !cfg.category_weights.is_empty() {
        return sample_matched(env, goals, n, seed, cfg);
    }
    let mut rng = SplitMix64::new(seed ^ 0x000b_1ec7_a5e9);
    let cats = goals.reachable_categories();
    let mut out = Vec::new();
    if cats.is_empty() {
        return out;
    }
    let g = &env.grid;
    let nav_cells: Vec<usize> = (0..g.navigable.len()).filter(|&k| g.navigable[k]).collect();
    if nav_cells.is_empty() {
        return out;
    }
    let mut tries = 0;
    while out.len() < n && tries < cfg.max_tries * n.max(1) {
        tries += 1;
        let cat = &cats[rng.below(cats.len())];
        let k = nav_cells[rng.below(nav_cells.len())];
        let field = &goals.fields[cat];
        let d_geo = field.distance_m[k];
        if !d_geo.is_finite() || d_geo < cfg.min_geodesic_m || d_geo > cfg.max_geodesic_m {
            continue;
        }
        if let Some(e) = start_at(env, goals, cat, k, d_geo, out.len(), cfg, &mut rng) {
            out.push(e);
        }
    }
    out
}

/// The episode starting at cell `k` (geodesic `d_geo` to the nearest `cat` view point), or
/// `None` when Habitat's ratio rule drops it: the Euclidean distance is to the nearest view point
/// of the closest object, and the start's yaw is random. Draws the rule's number, then the yaw.
#[allow(clippy::too_many_arguments)] // the sampler's state, passed as it is
fn start_at(env: &Env, goals: &SceneGoals, cat: &str, k: usize, d_geo: f32, index: usize, cfg: &EpisodeConfig, rng: &mut SplitMix64) -> Option<Episode> {
    let obj = &goals.objects[cat][goals.nearest_object[cat][k] as usize];
    let p = env.grid.centre(k);
    let d_euc = obj.view_points.iter().map(|v| (v.position.x - p[0]).hypot(v.position.z - p[1])).fold(f32::INFINITY, f32::min);
    if !keeps_ratio(d_geo / d_euc.max(1e-6), cfg.straight_ratio, rng.f32()) {
        return None;
    }
    let yaw = rng.range(0.0, std::f32::consts::TAU);
    Some(Episode {
        episode_id: index.to_string(),
        scene_id: env.scene.name.clone(),
        start_position: [p[0], env.scene.floor_y_m, p[1]],
        start_rotation: yaw_to_xyzw(yaw),
        object_category: cat.to_owned(),
        geodesic_distance: d_geo,
        euclidean_distance: d_euc,
        closest_goal_object_id: obj.instance_id,
    })
}

/// Habitat's rule for near-straight episodes: one with geodesic / Euclidean `ratio` below
/// `straight_ratio` is kept only when `u` < 20 (ratio - 0.98)^2.
fn keeps_ratio(ratio: f32, straight_ratio: f32, u: f32) -> bool {
    ratio >= straight_ratio || u <= 20.0 * (ratio - 0.98).powi(2)
}

/// A category, its weight and its (distance, cell) pairs sorted by distance.
type CategoryCells = (String, f32, Vec<(f32, usize)>);

/// [`sample_episodes`] with category weights and a start-distance distribution: per episode a
/// category by weight and a distance from the quantiles, then a start among the cells whose
/// geodesic distance lies within 0.25 m of it, under the same limits and ratio rule. A distance
/// the scene cannot give is drawn again (the distribution is then cut to the scene's range).
fn sample_matched(env: &Env, goals: &SceneGoals, n: usize, seed: u64, cfg: &EpisodeConfig) -> Vec<Episode> {
    const WINDOW_M: f32 = 0.25;
    let mut rng = SplitMix64::new(seed ^ 0x000b_1ec7_a5e9 ^ 0x006d_6174_6368_6564);
    let g = &env.grid;
    // Per category: (distance, cell) of every navigable cell within the limits, by distance.
    let mut by_cat: Vec<CategoryCells> = Vec::new();
    for cat in goals.reachable_categories() {
        let w = cfg.weight_of(&cat);
        let field = &goals.fields[&cat];
        let mut cells: Vec<(f32, usize)> = (0..g.navigable.len())
            .filter(|&k| g.navigable[k])
            .map(|k| (field.distance_m[k], k))
            .filter(|(d, _)| d.is_finite() && *d >= cfg.min_geodesic_m && *d <= cfg.max_geodesic_m)
            .collect();
        cells.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        if w > 0.0 && !cells.is_empty() {
            by_cat.push((cat, w, cells));
        }
    }
    let total_w: f32 = by_cat.iter().map(|(_, w, _)| w).sum();
    let mut out = Vec::new();
    if by_cat.is_empty() {
        return out;
    }
    let mut tries = 0;
    while out.len() < n && tries < cfg.max_tries * n.max(1) {
        tries += 1;
        let mut u = rng.f32() * total_w;
        let mut ci = by_cat.len() - 1;
        for (i, (_, w, _)) in by_cat.iter().enumerate() {
            if u < *w {
                ci = i;
                break;
            }
            u -= w;
        }
        let (cat, _, cells) = &by_cat[ci];
        let (lo, hi) = if cfg.geodesic_quantiles_m.len() >= 2 {
            let d = cfg.quantile_distance(rng.f32());
            (cells.partition_point(|c| c.0 < d - WINDOW_M), cells.partition_point(|c| c.0 <= d + WINDOW_M))
        } else {
            (0, cells.len())
        };
        if lo >= hi {
            continue;
        }
        let (d_geo, k) = cells[lo + rng.below(hi - lo)];
        if let Some(e) = start_at(env, goals, cat, k, d_geo, out.len(), cfg, &mut rng) {
            out.push(e);
        }
    }
    out
}

/// A shortest-path follower (the oracle baseline, and a consistency check between geodesics and
/// motion): among the headings reachable by whole turns, take the one whose forward step lowers
/// the distance to goal most; turn toward it, or step forward when it is the current heading;
/// STOP once within the success distance (or when no step makes progress).
#[must_use]
pub fn oracle_action(env: &Env, goals: &SceneGoals, category: &str) -> crate::env::Action {
    use crate::env::Action;
    let s = env.state();
    let p = [s.position.x, s.position.z];
    let Some(here) = goals.distance_to_goal(&env.grid, category, p) else { return Action::Stop };
    if here < crate::metrics::SUCCESS_DISTANCE_M {
        return Action::Stop;
    }
    let a = &env.agent_cfg;
    let n = ((360.0 / a.turn_deg).round() as usize).max(1);
    let mut best: Option<(f32, usize)> = None;
    for k in 0..n {
        let yaw = s.yaw_rad + k as f32 * a.turn_deg.to_radians();
        let d = [-yaw.sin() * a.forward_step_m, -yaw.cos() * a.forward_step_m];
        let (q, _) = env.collider.sweep(p, d, a.radius_m);
        if let Some(v) = goals.distance_to_goal(&env.grid, category, q) {
            let turns = k.min(n - k);
            if best.is_none_or(|(bv, bk)| v < bv - 1e-4 || ((v - bv).abs() <= 1e-4 && turns < bk.min(n - bk))) {
                best = Some((v, k));
            }
        }
    }
    match best {
        Some((v, _)) if v >= here - 1e-3 => Action::Stop,
        Some((_, 0)) => Action::MoveForward,
        Some((_, k)) if k <= n / 2 => Action::TurnLeft,
        Some(_) => Action::TurnRight,
        None => Action::Stop,
    }
}

/// Runs one episode without rendering (policies that only need the state), scoring it with
/// Habitat's metrics.
pub fn run_episode(
    env: &mut Env,
    goals: &SceneGoals,
    ep: &Episode,
    mut policy: impl FnMut(&Env) -> crate::env::Action,
) -> Result<crate::metrics::EpisodeResult, crate::env::EnvError> {
    use crate::env::Action;
    let start = ep.start_state();
    if !env.collider.disc_free([start.position.x, start.position.z], env.agent_cfg.radius_m) {
        return Err(crate::env::EnvError::StartNotNavigable(ep.start_position));
    }
    env.set_start(start);
    let d0 = goals.distance_to_goal(&env.grid, &ep.object_category, [start.position.x, start.position.z]).unwrap_or(ep.geodesic_distance);
    let mut called_stop = false;
    let mut steps = 0;
    while !env.is_done() {
        let a = policy(env);
        env.apply(a);
        steps += 1;
        if a == Action::Stop {
            called_stop = true;
        }
    }
    let s = env.state();
    let dt = goals.distance_to_goal(&env.grid, &ep.object_category, [s.position.x, s.position.z]).unwrap_or(f32::INFINITY);
    Ok(crate::metrics::EpisodeResult::new(&ep.episode_id, &ep.scene_id, &ep.object_category, called_stop, steps, d0, env.path_length_m, dt))
}
