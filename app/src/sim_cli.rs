//! `gsnav sim ...` (views, top-down maps and ObjectNav datasets of procedural houses and mesh
//! scenes, and the shortest-path oracle scored on a dataset) and `gsnav bench sim` (sensor frame
//! time, episode generation rate). The simulator itself lives in the gsnav-sim crate.

use crate::bench::median_ms;
use anyhow::{Context, Result};
use gsnav_renderer::camera::PinholeCamera;
use gsnav_sim::dataset::{ObjectNavDataset, read_dataset, write_dataset};
use gsnav_sim::env::{AgentState, Env, world_from_camera, yaw_towards};
use gsnav_sim::episodes::{Episode, EpisodeConfig, SceneGoals, oracle_action, run_episode, sample_episodes};
use gsnav_sim::house::{HouseSize, generate_sized_house, house_of_scene_id};
use gsnav_sim::metrics::{summarize, write_jsonl};
use gsnav_sim::scene::{RoomKind, Scene};
use gsnav_sim::{AgentConfig, SensorConfig};
use nalgebra::Point3;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

/// Simulator subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum SimCommand {
    /// Render the agent's view in a procedural house (or a mesh scene) to PNG.
    View(ViewArgs),
    /// Draw a top-down map (rooms, objects, navigable area) of a house or mesh scene.
    Map(MapArgs),
    /// Generate an ObjectNav v1 dataset (JSON, gzip when the name ends in .gz).
    Episodes(EpisodesArgs),
    /// Run the shortest-path oracle on a gsnav dataset and score it (JSON lines + summary).
    Oracle(OracleArgs),
    /// Count the share of each kind of room holding each object category over a range of
    /// houses: the statistics behind the prior's `room_model = "gsnav_houses"` (houses 0-999).
    RoomTable(RoomTableArgs),
    /// Statistics of a dataset of gsnav houses, set beside HM3D's in docs/hm3d.md: start
    /// distances, geodesic / Euclidean ratios, target instances, rooms, area, objects.
    Stats(crate::sim_stats::StatsArgs),
}

#[derive(Debug, clap::Args)]
pub struct RoomTableArgs {
    /// Number of houses (seeds first-house .. first-house + houses - 1).
    #[arg(long, default_value_t = 1000)]
    pub houses: u64,
    #[arg(long, default_value_t = 0)]
    pub first_house: u64,
    /// Procedural house size: standard, large or hm3d.
    #[arg(long, default_value = "standard", value_parser = parse_house_size)]
    pub house_size: HouseSize,
    /// Print JSON (`rooms` per kind, `shares` per category and kind) instead of a markdown table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, clap::Args)]
pub struct OracleArgs {
    /// A dataset written by `gsnav sim episodes` (houses are rebuilt from their scene ids).
    #[arg(long)]
    pub dataset: PathBuf,
    /// Per-episode results as JSON lines.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Action preset: paper or habitat.
    #[arg(long, default_value = "habitat")]
    pub preset: String,
    /// Replace output files that exist already.
    #[arg(long)]
    pub overwrite: bool,
}

#[derive(Debug, clap::Args)]
pub struct SceneArgs {
    /// Procedural house seed.
    #[arg(long, default_value_t = 0)]
    pub house: u64,
    /// Procedural house size: standard (4-6 rooms), large (8-10 rooms) or hm3d (14-24 nested rooms).
    #[arg(long, default_value = "standard", value_parser = parse_house_size)]
    pub house_size: HouseSize,
    /// A mesh scene (PLY, OBJ or GLB) instead of a house.
    #[arg(long)]
    pub mesh: Option<PathBuf>,
    /// Objects of the mesh scene (JSON: `[{"category": "bed", "min": [x,y,z], "max": [x,y,z]}, ...]`).
    #[arg(long)]
    pub objects: Option<PathBuf>,
    /// The mesh file's up axis: y, z, or auto (a Habitat stage config beside the file, else z
    /// for PLY scans and y for glTF/OBJ).
    #[arg(long, default_value = "auto")]
    pub up: String,
}

#[derive(Debug, clap::Args)]
pub struct ViewArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    #[arg(long)]
    pub out: PathBuf,
    /// Depth as 16-bit PNG in millimetres.
    #[arg(long)]
    pub depth: Option<PathBuf>,
    /// Depth as an 8-bit picture (black = 0 or invalid, brighter = nearer, white at the minimum range).
    #[arg(long)]
    pub depth_vis: Option<PathBuf>,
    /// Semantic instance ids as a colour PNG (one colour per id).
    #[arg(long)]
    pub semantic: Option<PathBuf>,
    /// Agent position "x,z" (default: a corner of the living room looking in).
    #[arg(long)]
    pub pos: Option<String>,
    /// Agent yaw in degrees (0 faces -Z, positive turns left).
    #[arg(long)]
    pub yaw: Option<f32>,
    /// Camera tilt in degrees (positive looks up).
    #[arg(long, default_value_t = 0.0)]
    pub tilt: f32,
    /// Room type to look into when no position is given.
    #[arg(long, default_value = "living_room")]
    pub room: String,
    /// Stand on the best ObjectNav view point of the first object of this category instead.
    #[arg(long)]
    pub look_at: Option<String>,
    /// Stand at the start of this episode of --dataset (its house replaces --house).
    #[arg(long, requires = "dataset")]
    pub episode: Option<String>,
    /// A dataset written by `gsnav sim episodes` (for --episode).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// Action preset: paper or habitat.
    #[arg(long, default_value = "habitat")]
    pub preset: String,
    /// Replace output files that exist already.
    #[arg(long)]
    pub overwrite: bool,
}

#[derive(Debug, clap::Args)]
pub struct MapArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    #[arg(long)]
    pub out: PathBuf,
    /// Pixels per 5 cm grid cell.
    #[arg(long, default_value_t = 2)]
    pub scale: u32,
    /// Replace output files that exist already.
    #[arg(long)]
    pub overwrite: bool,
}

#[derive(Debug, clap::Args)]
pub struct EpisodesArgs {
    /// Number of houses (seeds first-house .. first-house + houses - 1).
    #[arg(long, default_value_t = 1)]
    pub houses: u64,
    #[arg(long, default_value_t = 0)]
    pub first_house: u64,
    /// Episodes per house.
    #[arg(long)]
    pub per_house: usize,
    #[arg(long)]
    pub out: PathBuf,
    /// Procedural house size: standard (4-6 rooms, `gsnav/house_<seed>.house`) or large
    /// (8-10 rooms, `gsnav/house_large_<seed>.house`) or hm3d (14-24 rooms, many behind rooms, HM3D's
    /// statistics, `gsnav/house_hm3d_<seed>.house`; docs/hm3d.md).
    #[arg(long, default_value = "standard", value_parser = parse_house_size)]
    pub house_size: HouseSize,
    /// Start rules: habitat (starts uniform over navigable cells under Habitat's limits, all
    /// categories alike) or hm3d (the same limits, with HM3D v1 val's start-distance deciles
    /// and category frequencies; docs/hm3d.md). Default: hm3d for `--house-size hm3d`,
    /// else habitat.
    #[arg(long, value_parser = ["habitat", "hm3d"])]
    pub starts: Option<String>,
    /// Seed of the episode sampler (per house it is combined with the house seed).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Episodes for a mesh scene (needs --objects) instead of houses.
    #[arg(long)]
    pub mesh: Option<PathBuf>,
    /// Objects of the mesh scene (JSON list of {category, min, max}).
    #[arg(long)]
    pub objects: Option<PathBuf>,
    /// Up axis of the mesh file (y, z or auto).
    #[arg(long, default_value = "auto")]
    pub up: String,
    /// Goal categories (comma-separated ObjectNav names, synonyms such as couch and tv allowed;
    /// default: HM3D's six; for --mesh, those of its objects).
    #[arg(long)]
    pub categories: Option<String>,
    /// Replace output files that exist already.
    #[arg(long)]
    pub overwrite: bool,
}

/// `--house-size` values.
pub fn parse_house_size(s: &str) -> Result<HouseSize, String> {
    s.parse().map_err(|e: gsnav_sim::house::HouseError| e.0)
}

fn load_scene(a: &SceneArgs) -> Result<Scene> {
    match &a.mesh {
        None => Ok(generate_sized_house(a.house, a.house_size)?),
        Some(path) => {
            let up = match a.up.as_str() {
                "y" => gsnav_sim::meshio::UpAxis::Y,
                "z" => gsnav_sim::meshio::UpAxis::Z,
                "auto" => gsnav_sim::meshio::UpAxis::Auto,
                other => anyhow::bail!("--up must be y, z or auto, got '{other}'"),
            };
            let opts = gsnav_sim::meshio::MeshSceneOptions { up, ..Default::default() };
            let scene =
                gsnav_sim::meshio::load_mesh_scene(path, a.objects.as_deref(), &opts).with_context(|| format!("cannot load mesh scene {}", path.display()))?;
            Ok(scene)
        }
    }
}

fn room_kind(name: &str) -> Result<RoomKind> {
    RoomKind::ALL
        .into_iter()
        .find(|k| k.name() == name)
        .with_context(|| format!("unknown room '{name}' (one of {})", RoomKind::ALL.map(RoomKind::name).join(", ")))
}

/// A pleasant default view: the navigable cell of the room farthest from its centre, looking at the centre.
fn default_view(env: &Env, kind: RoomKind) -> Option<AgentState> {
    let scene = &env.scene;
    let room = scene.rooms.iter().find(|r| r.kind == kind).map_or_else(|| scene.floor.bounds(), |r| r.rect);
    let island = env.grid.largest_island()?;
    let centre = room.centre();
    let mut best: Option<(f32, usize)> = None;
    for k in 0..env.grid.navigable.len() {
        let p = env.grid.centre(k);
        if env.grid.island[k] == island && room.inflate(-0.3).contains(p) {
            let d = (p[0] - centre[0]).hypot(p[1] - centre[1]);
            if best.is_none_or(|b| d > b.0) {
                best = Some((d, k));
            }
        }
    }
    let k = best?.1;
    let p = env.grid.centre(k);
    Some(AgentState { position: Point3::new(p[0], scene.floor_y_m, p[1]), yaw_rad: yaw_towards(p, centre), tilt_rad: 0.0 })
}

fn palette(id: u32) -> [u8; 3] {
    if id == 0 {
        return [0, 0, 0];
    }
    let mut h = id.wrapping_mul(0x9E37_79B1);
    h ^= h >> 15;
    [(h & 0xFF) as u8 | 0x30, ((h >> 8) & 0xFF) as u8 | 0x30, ((h >> 16) & 0xFF) as u8 | 0x30]
}

fn view(a: &ViewArgs) -> Result<()> {
    crate::io::check_outputs(
        &[("--out", Some(&a.out)), ("--depth", a.depth.as_deref()), ("--depth-vis", a.depth_vis.as_deref()), ("--semantic", a.semantic.as_deref())],
        a.overwrite,
    )?;
    let episode = match (&a.episode, &a.dataset) {
        (Some(id), Some(path)) => {
            let d = read_dataset(path)?;
            let rec = d.episodes.iter().find(|e| &e.episode_id == id).with_context(|| format!("no episode '{id}' in {}", path.display()))?;
            Some(Episode::from_record(rec))
        }
        _ => None,
    };
    let scene = match &episode {
        Some(ep) => {
            let scene = house_of_scene_id(&ep.scene_id).with_context(|| format!("scene '{}' is not a gsnav house", ep.scene_id))??;
            eprintln!("episode {}: find a {} ({:.2} m away)", ep.episode_id, ep.object_category, ep.geodesic_distance);
            Arc::new(scene)
        }
        None => Arc::new(load_scene(&a.scene)?),
    };
    let agent = AgentConfig::preset(&a.preset).with_context(|| format!("unknown preset '{}' (paper or habitat)", a.preset))?;
    let sensor = SensorConfig { width: a.width, height: a.height, ..SensorConfig::default() };
    let mut env = Env::new(scene, agent, sensor)?;
    let mut state = if let Some(ep) = &episode {
        ep.start_state()
    } else if let Some(cat) = &a.look_at {
        let cfg = EpisodeConfig { categories: vec![cat.clone()], ..EpisodeConfig::default() };
        let goals = SceneGoals::compute(&env, &cfg);
        let obj = goals
            .objects
            .get(cat)
            .and_then(|o| o.iter().find(|o| !o.view_points.is_empty()))
            .with_context(|| format!("no '{cat}' with a view point in this scene"))?;
        let centre = obj.aabb.centre();
        // Much of the object visible from not too close (a view, not a close-up).
        let vp = obj
            .view_points
            .iter()
            .max_by(|p, q| {
                let d = |v: &gsnav_sim::episodes::ViewPoint| (v.position.x - centre.x).hypot(v.position.z - centre.z);
                (p.visible_fraction + 0.3 * d(p)).total_cmp(&(q.visible_fraction + 0.3 * d(q)))
            })
            .context("no view point")?;
        AgentState { position: vp.position, yaw_rad: vp.yaw_rad, tilt_rad: 0.0 }
    } else if let Some(pos) = &a.pos {
        let [x, z] = crate::io::parse_floats::<2>("--pos", pos)?;
        AgentState { position: Point3::new(x, env.scene.floor_y_m, z), yaw_rad: 0.0, tilt_rad: 0.0 }
    } else {
        default_view(&env, room_kind(&a.room)?).context("the scene has no navigable cell to stand on")?
    };
    if let Some(y) = a.yaw {
        state.yaw_rad = y.to_radians();
    }
    state.tilt_rad = a.tilt.to_radians();
    let obs = env.reset_to(state)?;
    let rgb: Vec<u8> = obs.rgb.data.iter().flatten().copied().collect();
    crate::io::write_rgb_png(&a.out, obs.rgb.width, obs.rgb.height, &rgb)?;
    if let Some(p) = &a.depth {
        let mm: Vec<u16> = obs.depth.data.iter().map(|d| (d * 1000.0).round().clamp(0.0, 65535.0) as u16).collect();
        crate::io::write_grey16_png(p, obs.depth.width, obs.depth.height, &mm)?;
    }
    if let Some(p) = &a.depth_vis {
        let max = env.sensor_cfg.max_depth_m;
        let g: Vec<u8> = obs.depth.data.iter().map(|&d| if d > 0.0 { (255.0 * (1.0 - 0.85 * d / max)).round() as u8 } else { 0 }).collect();
        crate::io::write_grey_png(p, obs.depth.width, obs.depth.height, &g)?;
    }
    if let (Some(p), Some(sem)) = (&a.semantic, &obs.semantic) {
        let c: Vec<u8> = sem.data.iter().flat_map(|&id| palette(id)).collect();
        crate::io::write_rgb_png(p, sem.width, sem.height, &c)?;
    }
    let s = obs.agent;
    eprintln!("wrote {} (agent at x={:.2} z={:.2}, yaw {:.0} deg)", a.out.display(), s.position.x, s.position.z, s.yaw_rad.to_degrees());
    Ok(())
}

/// Map colours per room type and per object category.
fn room_colour(k: RoomKind) -> [u8; 3] {
    match k {
        RoomKind::Bedroom => [196, 214, 240],
        RoomKind::Bathroom => [190, 236, 236],
        RoomKind::Kitchen => [246, 230, 180],
        RoomKind::LivingRoom => [236, 206, 186],
        RoomKind::DiningRoom => [206, 232, 190],
        RoomKind::Office => [220, 210, 236],
        RoomKind::Hallway => [226, 226, 226],
    }
}

fn category_colour(c: &str) -> [u8; 3] {
    match c {
        "bed" => [40, 80, 200],
        "chair" => [230, 120, 20],
        "sofa" => [200, 30, 60],
        "toilet" => [20, 170, 190],
        "tv_monitor" => [120, 30, 160],
        "plant" => [30, 150, 40],
        _ => [120, 110, 100],
    }
}

/// Draws the top-down map: navigable floor in the room's colour, other floor darker, obstacles
/// grey, objects filled with their category colour (goal categories bright, others brown-grey).
pub fn draw_map(env: &Env, scale: u32) -> (u32, u32, Vec<u8>) {
    let g = &env.grid;
    let s = scale.max(1) as usize;
    let (w, h) = (g.width * s, g.height * s);
    let mut img = vec![40u8; w * h * 3];
    let scene = &env.scene;
    for k in 0..g.navigable.len() {
        let p = g.centre(k);
        let room = scene.room_at(p).map(|r| scene.rooms[r].kind);
        let mut c = room.map_or([200, 200, 200], room_colour);
        if !g.navigable[k] {
            c = if scene.floor.contains(p) { c.map(|v| (f32::from(v) * 0.55) as u8) } else { [40, 40, 40] };
        }
        if env.collider.clearance(p, 0.0) <= 0.0 {
            c = [90, 90, 90];
        }
        let (i, j) = (k % g.width, k / g.width);
        for dy in 0..s {
            for dx in 0..s {
                let o = ((j * s + dy) * w + i * s + dx) * 3;
                img[o..o + 3].copy_from_slice(&c);
            }
        }
    }
    for inst in scene.instances.iter().filter(|i| i.is_object) {
        let c = category_colour(&inst.category);
        let to_px = |x: f32, z: f32| (((x - g.origin[0]) / g.cell_m * s as f32) as i64, ((z - g.origin[1]) / g.cell_m * s as f32) as i64);
        let (x0, y0) = to_px(inst.aabb.min.x, inst.aabb.min.z);
        let (x1, y1) = to_px(inst.aabb.max.x, inst.aabb.max.z);
        for y in y0.max(0)..=y1.min(h as i64 - 1) {
            for x in x0.max(0)..=x1.min(w as i64 - 1) {
                let edge = y == y0 || y == y1 || x == x0 || x == x1;
                let o = (y as usize * w + x as usize) * 3;
                let cc = if edge { c.map(|v| v / 2) } else { c };
                img[o..o + 3].copy_from_slice(&cc);
            }
        }
    }
    (w as u32, h as u32, img)
}

fn map(a: &MapArgs) -> Result<()> {
    crate::io::check_outputs(&[("--out", Some(&a.out))], a.overwrite)?;
    let scene = Arc::new(load_scene(&a.scene)?);
    let env = Env::new(scene, AgentConfig::default(), SensorConfig { width: 8, height: 6, ..SensorConfig::default() })?;
    let (w, h, img) = draw_map(&env, a.scale);
    crate::io::write_rgb_png(&a.out, w, h, &img)?;
    eprintln!("wrote {} ({w}x{h}, {} cm per pixel)", a.out.display(), 5.0 / a.scale.max(1) as f32);
    Ok(())
}

/// Episodes of one house: (episodes, goals).
fn house_episodes(seed: u64, size: HouseSize, per_house: usize, sampler_seed: u64, cfg: &EpisodeConfig) -> Result<(Vec<Episode>, SceneGoals)> {
    let scene = Arc::new(generate_sized_house(seed, size)?);
    let env = Env::new(scene, AgentConfig::default(), SensorConfig::default())?;
    let goals = SceneGoals::compute(&env, cfg);
    let eps = sample_episodes(&env, &goals, per_house, sampler_seed ^ seed.wrapping_mul(0x9E37_79B9_7F4A_7C15), cfg);
    Ok((eps, goals))
}

/// `--categories`: comma-separated names, canonicalised (couch -> sofa, tv -> tv_monitor), each
/// one of `known`.
fn parse_categories(text: &str, known: &[String]) -> Result<Vec<String>> {
    let cats: Vec<String> = text.split(',').map(str::trim).filter(|s| !s.is_empty()).map(gsnav_core::categories::objectnav_category).collect();
    anyhow::ensure!(!cats.is_empty(), "--categories names no category");
    for c in &cats {
        anyhow::ensure!(known.contains(c), "unknown category '{c}' in --categories (one of {})", known.join(", "));
    }
    Ok(cats)
}

pub(crate) fn episodes(a: &EpisodesArgs) -> Result<()> {
    crate::io::check_outputs(&[("--out", Some(&a.out))], a.overwrite)?;
    anyhow::ensure!(a.houses > 0 && a.per_house > 0, "--houses and --per-house must be positive");
    let mut d = ObjectNavDataset::new_hm3d();
    if let Some(mesh) = &a.mesh {
        anyhow::ensure!(a.objects.is_some(), "--mesh needs --objects (the goal objects' boxes and categories)");
        let scene =
            load_scene(&SceneArgs { house: 0, house_size: HouseSize::Standard, mesh: Some(mesh.clone()), objects: a.objects.clone(), up: a.up.clone() })?;
        let env = Env::new(Arc::new(scene), AgentConfig::default(), SensorConfig::default())?;
        let mut cfg = EpisodeConfig::default();
        if let Some(c) = &a.categories {
            let mut known: Vec<String> = env.scene.instances.iter().map(|i| gsnav_core::categories::objectnav_category(&i.category)).collect();
            known.sort();
            known.dedup();
            cfg.categories = parse_categories(c, &known)?;
        }
        let goals = SceneGoals::compute(&env, &cfg);
        let eps = sample_episodes(&env, &goals, a.per_house, a.seed, &cfg);
        anyhow::ensure!(!eps.is_empty(), "no episode could be sampled (no goal object with a reachable view point 1-30 m from a start)");
        d.add_scene(&eps, &goals);
        write_dataset(&a.out, &d)?;
        eprintln!("wrote {} episodes of {} to {}", d.episodes.len(), mesh.display(), a.out.display());
        return Ok(());
    }
    let hm3d_starts = a.starts.as_deref().map_or(a.house_size == HouseSize::Hm3d, |s| s == "hm3d");
    let mut cfg = if hm3d_starts { EpisodeConfig::hm3d() } else { EpisodeConfig::default() };
    if let Some(c) = &a.categories {
        let known: Vec<String> = gsnav_core::categories::OBJECTNAV_CATEGORIES.iter().map(|c| (*c).to_string()).collect();
        cfg.categories = parse_categories(c, &known)?;
        if hm3d_starts {
            // HM3D's frequency for its six categories, 1 episode's worth for others.
            let hm3d = gsnav_sim::episodes::HM3D_CATEGORIES;
            let w = gsnav_sim::episodes::HM3D_V1_CATEGORY_EPISODES;
            cfg.category_weights = cfg.categories.iter().map(|c| hm3d.iter().position(|h| h == c).map_or(1.0, |i| w[i])).collect();
        }
    }
    for seed in a.first_house..a.first_house + a.houses {
        let (eps, goals) = house_episodes(seed, a.house_size, a.per_house, a.seed, &cfg)?;
        if eps.len() < a.per_house {
            eprintln!("house {seed}: only {} of {} episodes could be sampled", eps.len(), a.per_house);
        }
        d.add_scene(&eps, &goals);
    }
    write_dataset(&a.out, &d)?;
    let mut per_cat = std::collections::BTreeMap::<&str, usize>::new();
    for e in &d.episodes {
        *per_cat.entry(e.object_category.as_str()).or_default() += 1;
    }
    eprintln!("wrote {} episodes of {} houses to {} ({per_cat:?})", d.episodes.len(), a.houses, a.out.display());
    Ok(())
}

fn oracle(a: &OracleArgs) -> Result<()> {
    crate::io::check_outputs(&[("--out", a.out.as_deref())], a.overwrite)?;
    let d = read_dataset(&a.dataset)?;
    let agent = AgentConfig::preset(&a.preset).with_context(|| format!("unknown preset '{}' (paper or habitat)", a.preset))?;
    let mut scenes: Vec<&str> = d.episodes.iter().map(|e| e.scene_id.as_str()).collect();
    scenes.sort_unstable();
    scenes.dedup();
    let mut results = Vec::new();
    for scene_id in scenes {
        let scene = house_of_scene_id(scene_id).with_context(|| format!("scene '{scene_id}' is not a gsnav house"))??;
        let mut env = Env::new(Arc::new(scene), agent, SensorConfig { width: 8, height: 6, ..SensorConfig::default() })?;
        let goals = SceneGoals::from_dataset(&env, &d, scene_id);
        for rec in d.episodes.iter().filter(|e| e.scene_id == scene_id) {
            let ep = Episode::from_record(rec);
            let r = run_episode(&mut env, &goals, &ep, |env| oracle_action(env, &goals, &ep.object_category))?;
            results.push(r);
        }
    }
    if let Some(p) = &a.out {
        let f = std::fs::File::create(p).with_context(|| format!("cannot create {}", p.display()))?;
        write_jsonl(std::io::BufWriter::new(f), &results).with_context(|| format!("cannot write {}", p.display()))?;
    }
    print!("{}", summarize(&results).markdown_table());
    Ok(())
}

pub fn run(cmd: &SimCommand) -> Result<()> {
    match cmd {
        SimCommand::View(a) => view(a),
        SimCommand::Map(a) => map(a),
        SimCommand::Episodes(a) => episodes(a),
        SimCommand::Oracle(a) => oracle(a),
        SimCommand::RoomTable(a) => room_table(a),
        SimCommand::Stats(a) => crate::sim_stats::stats(a),
    }
}

/// `gsnav sim room-table`: the markdown (or JSON) table of `room_object_shares`.
fn room_table(a: &RoomTableArgs) -> Result<()> {
    let end = a.first_house.checked_add(a.houses).context("--first-house + --houses overflows")?;
    let counted = gsnav_sim::house::room_object_shares(a.first_house..end, a.house_size)?;
    print!("{}", room_table_text(&counted, a, a.json)?);
    Ok(())
}

fn room_table_text(counted: &gsnav_sim::house::RoomObjectShares, a: &RoomTableArgs, json: bool) -> Result<String> {
    let kinds: Vec<&str> = RoomKind::ALL.iter().map(|k| k.name()).collect();
    if json {
        let rooms: serde_json::Map<String, serde_json::Value> = kinds.iter().zip(counted.rooms).map(|(k, n)| ((*k).to_owned(), n.into())).collect();
        let shares: serde_json::Map<String, serde_json::Value> = counted
            .shares
            .iter()
            .map(|(c, row)| (c.clone(), kinds.iter().zip(row).map(|(k, v)| ((*k).to_owned(), f64::from(*v).into())).collect::<serde_json::Map<_, _>>().into()))
            .collect();
        let v = serde_json::json!({ "first_house": a.first_house, "houses": a.houses, "house_size": a.house_size, "rooms": rooms, "room_share": kinds.iter().zip(counted.kind_shares()).map(|(k, v)| ((*k).to_owned(), f64::from(v).into())).collect::<serde_json::Map<_, _>>(), "shares": shares });
        return Ok(format!("{}\n", serde_json::to_string_pretty(&v)?));
    }
    let mut out = format!(
        "Share of the rooms of each kind holding each category, houses {}-{} ({} size):\n\n| category | {} |\n|---|{}\n",
        a.first_house,
        a.first_house + a.houses.saturating_sub(1),
        format!("{:?}", a.house_size).to_lowercase(),
        kinds.join(" | "),
        "---:|".repeat(kinds.len())
    );
    out += &format!("| (rooms counted) | {} |\n", counted.rooms.iter().map(ToString::to_string).collect::<Vec<_>>().join(" | "));
    out += &format!("| (share of all rooms) | {} |\n", counted.kind_shares().iter().map(|v| format!("{v:.3}")).collect::<Vec<_>>().join(" | "));
    for (c, row) in &counted.shares {
        out += &format!("| {c} | {} |\n", row.iter().map(|v| format!("{v:.3}")).collect::<Vec<_>>().join(" | "));
    }
    Ok(out)
}

/// The episode rules a house size samples with by default (`--starts`): HM3D's for `hm3d`.
#[must_use]
pub fn default_episode_config(size: HouseSize) -> EpisodeConfig {
    if size == HouseSize::Hm3d { EpisodeConfig::hm3d() } else { EpisodeConfig::default() }
}

/// `gsnav bench sim`: frame time of the sensor at 640x480 and 320x240 in house 0 of each size
/// (the living room view of `gsnav sim view`), and episode generation throughput; the standard
/// house first, as the baseline, then `size` when it is another.
pub fn bench(size: HouseSize, json: bool) -> Result<()> {
    let house_seed = 0;
    let mut sizes = vec![HouseSize::Standard];
    if size != HouseSize::Standard {
        sizes.push(size);
    }
    let mut rows = Vec::new();
    let mut ep_rows = Vec::new();
    for size in sizes {
        let name = format!("{size:?}").to_lowercase();
        let scene = Arc::new(generate_sized_house(house_seed, size)?);
        let triangles = scene.mesh.triangles.len();
        for (w, h) in [(640u32, 480u32), (320, 240)] {
            let mut env = Env::new(scene.clone(), AgentConfig::default(), SensorConfig { width: w, height: h, ..SensorConfig::default() })?;
            let state = default_view(&env, RoomKind::LivingRoom).context("no view")?;
            env.reset_to(state)?;
            let views: Vec<_> = (0..12)
                .map(|k| {
                    let mut s = state;
                    s.yaw_rad += k as f32 * 30f32.to_radians();
                    s
                })
                .collect();
            let mut i = 0;
            let mut frame = env.render(&env.camera())?;
            let ms = median_ms(36, || {
                let s = views[i % views.len()];
                i += 1;
                let cam = PinholeCamera { world_from_camera: world_from_camera(&s, env.agent_cfg.camera_height_m), intrinsics: env.sensor_cfg.intrinsics() };
                env.render_into(&cam, &mut frame)?;
                Ok(())
            })?;
            let input = format!("{name} house {house_seed}, {triangles} triangles, 12 yaws in the living room");
            rows.push(serde_json::json!({ "what": "sensor frame into reused buffers (rgb + depth + semantic)", "house_size": name, "input": input, "width": w, "height": h, "ms_per_frame_median": ms }));
            let mut i = 0;
            let ms_obs = median_ms(36, || {
                let s = views[i % views.len()];
                i += 1;
                env.reset_to(s)?;
                Ok(())
            })?;
            rows.push(serde_json::json!({ "what": "Env observation (new image buffers each step)", "house_size": name, "input": input, "width": w, "height": h, "ms_per_frame_median": ms_obs }));
        }
        let houses = 3u64;
        let per_house = 20usize;
        let start = Instant::now();
        let mut n_eps = 0usize;
        let mut goal_time = 0.0;
        for seed in 0..houses {
            let t0 = Instant::now();
            let (eps, _) = house_episodes(seed, size, per_house, 0, &default_episode_config(size))?;
            goal_time += t0.elapsed().as_secs_f64();
            n_eps += eps.len();
        }
        let secs = start.elapsed().as_secs_f64();
        ep_rows.push(serde_json::json!({ "what": "episode generation (house + grid + view points + sampling)", "house_size": name, "input": format!("{name} houses 0..{houses}, {per_house} episodes each"), "episodes": n_eps, "seconds": secs, "episodes_per_second": n_eps as f64 / secs, "seconds_per_house": goal_time / houses as f64 }));
    }
    let threads = rayon::current_num_threads();
    let mut out = String::new();
    if json {
        out = serde_json::to_string_pretty(&serde_json::json!({ "bench": "sim", "threads": threads, "frames": rows, "episodes": ep_rows }))?;
        out.push('\n');
    } else {
        let base = |r: &serde_json::Value| {
            rows.iter()
                .find(|b| b["house_size"] == "standard" && b["what"] == r["what"] && b["width"] == r["width"])
                .and_then(|b| b["ms_per_frame_median"].as_f64())
                .unwrap_or(f64::NAN)
        };
        out.push_str("| what | input | size | ms per frame (median of 36) | vs standard |\n|---|---|---|---:|---:|\n");
        for r in &rows {
            let ms = r["ms_per_frame_median"].as_f64().unwrap_or(0.0);
            out.push_str(&format!(
                "| {} | {} | {}x{} | {ms:.2} | {:.2} |\n",
                r["what"].as_str().unwrap_or(""),
                r["input"].as_str().unwrap_or(""),
                r["width"],
                r["height"],
                ms / base(r)
            ));
        }
        out.push_str("\n| what | input | episodes | seconds | episodes / s | s per house |\n|---|---|---:|---:|---:|---:|\n");
        for e in &ep_rows {
            out.push_str(&format!(
                "| {} | {} | {} | {:.2} | {:.1} | {:.2} |\n",
                e["what"].as_str().unwrap_or(""),
                e["input"].as_str().unwrap_or(""),
                e["episodes"],
                e["seconds"].as_f64().unwrap_or(0.0),
                e["episodes_per_second"].as_f64().unwrap_or(0.0),
                e["seconds_per_house"].as_f64().unwrap_or(0.0)
            ));
        }
        out.push_str(&format!("\n{threads} rayon threads.\n"));
    }
    // A closed pipe (`| head`) is not an error worth a panic.
    match std::io::Write::write_all(&mut std::io::stdout().lock(), out.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => return Err(e.into()),
        _ => {}
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    /// `gsnav sim room-table`: over houses 0-999 it prints the table the prior's counted room
    /// model embeds (`GSNAV_HOUSES_SHARES`, to its 3 decimals), in markdown and as JSON.
    #[test]
    fn room_table_prints_the_prior_table() {
        let a = RoomTableArgs { houses: 1000, first_house: 0, house_size: HouseSize::Standard, json: false };
        let counted = gsnav_sim::house::room_object_shares(0..1000, HouseSize::Standard).unwrap();
        let md = room_table_text(&counted, &a, false).unwrap();
        assert!(md.contains("houses 0-999"), "{md}");
        for (c, row) in gsnav_core::policy::baselines::GSNAV_HOUSES_SHARES {
            let want = format!("| {c} | {} |", row.iter().map(|v| format!("{v:.3}")).collect::<Vec<_>>().join(" | "));
            assert!(md.contains(&want), "{want} not in\n{md}");
        }
        let v: serde_json::Value = serde_json::from_str(&room_table_text(&counted, &a, true).unwrap()).unwrap();
        assert_eq!(v["houses"], 1000);
        let bathroom_toilet = v["shares"]["toilet"]["bathroom"].as_f64().unwrap();
        assert!((bathroom_toilet - 0.909).abs() < 6e-4, "{bathroom_toilet}");
        assert_eq!(v["rooms"].as_object().unwrap().len(), 7);
    }

    /// `--categories` applies to procedural houses too (it was read only for meshes), takes
    /// synonyms, and refuses a name that is no ObjectNav category.
    #[test]
    fn episode_categories_apply_to_houses_and_unknown_ones_are_refused() {
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            a: EpisodesArgs,
        }
        use clap::Parser as _;
        let dir = std::env::temp_dir().join(format!("gsnav-cats-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("d.json.gz");
        let make = |cats: &str| {
            episodes(&Cli::parse_from(["t", "--houses", "2", "--per-house", "3", "--categories", cats, "--overwrite", "--out", out.to_str().unwrap()]).a)
        };
        make("bed").unwrap();
        let d = read_dataset(&out).unwrap();
        assert!(
            d.episodes.len() >= 3 && d.episodes.iter().all(|e| e.object_category == "bed"),
            "{:?}",
            d.episodes.iter().map(|e| &e.object_category).collect::<Vec<_>>()
        );
        make("couch").unwrap();
        assert!(read_dataset(&out).unwrap().episodes.iter().all(|e| e.object_category == "sofa"));
        let err = format!("{:#}", make("unicorn").unwrap_err());
        assert!(err.contains("unknown category 'unicorn'") && err.contains("tv_monitor"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
