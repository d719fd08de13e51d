//! `gsnav sim ...` (views, top-down maps and ObjectNav datasets of procedural houses and mesh
//! scenes) and `gsnav bench sim` (sensor frame time, episode generation rate).

use anyhow::{Context, Result};
use gsnav_sim::env::{AgentState, Env, yaw_towards};
use gsnav_sim::scene::{RoomKind, Scene};
use gsnav_sim::{AgentConfig, HouseConfig, SensorConfig, generate_house};
use nalgebra::Point3;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Simulator subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum SimCommand {
    /// Render the agent's view in a procedural house (or a mesh scene) to PNG.
    View(ViewArgs),
    /// Draw a top-down map (rooms, objects, navigable area) of a house or mesh scene.
    Map(MapArgs),
    /// Generate an ObjectNav v1 dataset (JSON, gzip when the name ends in .gz).
    Episodes(EpisodesArgs),
}

#[derive(Debug, clap::Args)]
pub struct SceneArgs {
    /// Procedural house seed.
    #[arg(long, default_value_t = 0)]
    pub house: u64,
    /// A mesh scene (PLY, OBJ or GLB) instead of a house.
    #[arg(long)]
    pub mesh: Option<PathBuf>,
    /// Objects of the mesh scene (JSON: [{"category": "bed", "min": [x,y,z], "max": [x,y,z]}, ...]).
    #[arg(long)]
    pub objects: Option<PathBuf>,
    /// The mesh file's up axis: y (glTF, Habitat) or z (scans).
    #[arg(long, default_value = "y")]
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
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// Action preset: paper or habitat.
    #[arg(long, default_value = "habitat")]
    pub preset: String,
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
}

#[derive(Debug, clap::Args)]
pub struct EpisodesArgs {
    /// Number of houses (seeds first-house .. first-house + houses - 1).
    #[arg(long)]
    pub houses: u64,
    #[arg(long, default_value_t = 0)]
    pub first_house: u64,
    /// Episodes per house.
    #[arg(long)]
    pub per_house: usize,
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of the episode sampler (per house it is combined with the house seed).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

fn load_scene(a: &SceneArgs) -> Result<Scene> {
    match &a.mesh {
        None => Ok(generate_house(a.house, &HouseConfig::default())),
        Some(path) => {
            let up = match a.up.as_str() {
                "y" => gsnav_sim::meshio::UpAxis::Y,
                "z" => gsnav_sim::meshio::UpAxis::Z,
                other => anyhow::bail!("--up must be y or z, got '{other}'"),
            };
            let opts = gsnav_sim::meshio::MeshSceneOptions { up, ..Default::default() };
            let scene = gsnav_sim::meshio::load_mesh_scene(path, a.objects.as_deref(), &opts).with_context(|| format!("cannot load mesh scene {}", path.display()))?;
            Ok(scene)
        }
    }
}

fn room_kind(name: &str) -> Result<RoomKind> {
    RoomKind::ALL.into_iter().find(|k| k.name() == name).with_context(|| format!("unknown room '{name}' (one of {})", RoomKind::ALL.map(RoomKind::name).join(", ")))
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
    let scene = Arc::new(load_scene(&a.scene)?);
    let agent = AgentConfig::preset(&a.preset).with_context(|| format!("unknown preset '{}' (paper or habitat)", a.preset))?;
    let sensor = SensorConfig { width: a.width, height: a.height, ..SensorConfig::default() };
    let mut env = Env::new(scene, agent, sensor)?;
    let mut state = if let Some(pos) = &a.pos {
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
    let scene = Arc::new(load_scene(&a.scene)?);
    let env = Env::new(scene, AgentConfig::default(), SensorConfig { width: 8, height: 6, ..SensorConfig::default() })?;
    let (w, h, img) = draw_map(&env, a.scale);
    crate::io::write_rgb_png(&a.out, w, h, &img)?;
    eprintln!("wrote {} ({w}x{h}, {} cm per pixel)", a.out.display(), 5.0 / a.scale.max(1) as f32);
    Ok(())
}

fn episodes(a: &EpisodesArgs) -> Result<()> {
    let _ = (a, Path::new(""));
    anyhow::bail!("gsnav sim episodes is not implemented yet")
}

pub fn run(cmd: &SimCommand) -> Result<()> {
    match cmd {
        SimCommand::View(a) => view(a),
        SimCommand::Map(a) => map(a),
        SimCommand::Episodes(a) => episodes(a),
    }
}

/// `gsnav bench sim`.
pub fn bench(_json: bool) -> Result<()> {
    anyhow::bail!("gsnav bench sim is not implemented yet")
}
