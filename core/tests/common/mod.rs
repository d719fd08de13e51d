//! Shared helpers for the reference-comparison tests: the expected files in `core/tests/data`
//! come from `scripts/reference/grid_algorithms.py` (rerun it from the repository root to
//! regenerate them; its header pins the Python package versions).

#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use gsnav_core::Grid;
use gsnav_core::npy::{NpyArray, NpyData, load_npy};

pub fn data_file(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

pub fn npy(name: &str) -> NpyArray {
    load_npy(&data_file(name)).unwrap_or_else(|e| panic!("{name}: {e} (regenerate with scripts/reference/grid_algorithms.py)"))
}

pub fn npy_f64(name: &str, cell_size_m: f64) -> Grid<f64> {
    npy(name).to_grid_f64(cell_size_m).unwrap()
}

pub fn npy_i32(name: &str) -> Grid<i32> {
    npy(name).to_grid_i32(1.0).unwrap()
}

pub fn npy_bool(name: &str) -> Grid<bool> {
    npy(name).to_grid_bool(1.0).unwrap()
}

/// An `N x 2` float64 array as points.
pub fn npy_points(name: &str) -> Vec<[f64; 2]> {
    let a = npy(name);
    assert_eq!(a.shape.len(), 2);
    assert_eq!(a.shape[1], 2);
    let NpyData::F64(v) = a.data else { panic!("{name}: expected float64") };
    v.chunks_exact(2).map(|c| [c[0], c[1]]).collect()
}

/// A 1-D int32 array.
pub fn npy_labels(name: &str) -> Vec<i32> {
    let a = npy(name);
    let NpyData::I32(v) = a.data else { panic!("{name}: expected int32") };
    v
}

pub fn summary() -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(data_file("summary.json")).unwrap()).unwrap()
}

/// A habitat top-down navigability grid (`true` = navigable) from the shared data set, or
/// `None` (test skipped) when the data set is absent outside CI.
pub fn habitat_topdown(name: &str, cell_size_m: f64) -> Option<Grid<bool>> {
    let dir = gsnav_renderer::data::data_dir_or_skip(&format!("habitat top-down grid {name}"))?;
    let path = dir.join("habitat/topdown").join(format!("{name}_topdown_binary.npy"));
    Some(load_npy(&path).unwrap().to_grid_bool(cell_size_m).unwrap())
}

/// The navigable cell nearest the grid centre (ties: first in row-major order); the script's
/// `source_cell`.
pub fn source_cell(navigable: &Grid<bool>) -> (usize, usize) {
    let (h, w) = (navigable.height() as i64, navigable.width() as i64);
    let mut best = (i64::MAX, (0, 0));
    for row in 0..navigable.height() {
        for col in 0..navigable.width() {
            if navigable[(row, col)] {
                let d2 = (2 * row as i64 - (h - 1)).pow(2) + (2 * col as i64 - (w - 1)).pow(2);
                if d2 < best.0 {
                    best = (d2, (row, col));
                }
            }
        }
    }
    best.1
}

/// The script's `resample_nearest`: `out[r, c] = grid[r * H / height, c * W / width]`.
pub fn resample_nearest(grid: &Grid<bool>, width: usize, height: usize) -> Grid<bool> {
    let cells = (0..height).flat_map(|r| (0..width).map(move |c| (r, c))).map(|(r, c)| grid[(r * grid.height() / height, c * grid.width() / width)]).collect();
    Grid::from_vec(width, height, grid.cell_size_m(), cells).unwrap()
}

/// The navigator's view of a simulator observation (what `gsnav run` passes too).
pub fn nav_observation(obs: &gsnav_sim::Observation) -> gsnav_core::Observation {
    gsnav_core::Observation {
        rgb: obs.rgb.clone(),
        depth_m: obs.depth.clone(),
        semantic: obs.semantic.clone(),
        intrinsics: obs.intrinsics,
        world_from_camera: obs.world_from_camera,
    }
}

/// The simulator's action for a navigator action.
pub fn sim_action(a: gsnav_core::local_planner::Action) -> gsnav_sim::Action {
    use gsnav_core::local_planner::Action as A;
    match a {
        A::Stop => gsnav_sim::Action::Stop,
        A::Forward => gsnav_sim::Action::MoveForward,
        A::TurnLeft => gsnav_sim::Action::TurnLeft,
        A::TurnRight => gsnav_sim::Action::TurnRight,
        A::LookUp => gsnav_sim::Action::LookUp,
        A::LookDown => gsnav_sim::Action::LookDown,
    }
}

/// One sampled ObjectNav episode in a procedural house (Habitat agent), with what the navigator
/// needs beside it.
pub struct HouseEpisode {
    pub env: gsnav_sim::Env,
    pub goals: gsnav_sim::episodes::SceneGoals,
    pub episode: gsnav_sim::episodes::Episode,
    /// Instance id -> category, for the semantic detector and the navigator.
    pub categories: std::collections::HashMap<u32, String>,
}

/// The first episode (sampler seed 0) toward `category` in house `house`, sensor `width` x `height`.
pub fn house_episode(house: u64, category: &str, width: u32, height: u32) -> HouseEpisode {
    let ecfg = gsnav_sim::episodes::EpisodeConfig { categories: vec![category.into()], ..gsnav_sim::episodes::EpisodeConfig::default() };
    sampled_house_episode(house, &ecfg, 1, 0, 0, width, height)
}

/// Episode `index` of `count` sampled with `sampler_seed` under `ecfg` in house `house` (e.g.
/// as `gsnav bench episode` or `gsnav sim episodes` sample them), sensor `width` x `height`.
pub fn sampled_house_episode(
    house: u64,
    ecfg: &gsnav_sim::episodes::EpisodeConfig,
    count: usize,
    sampler_seed: u64,
    index: usize,
    width: u32,
    height: u32,
) -> HouseEpisode {
    use gsnav_sim::episodes::{SceneGoals, sample_episodes};
    let scene = std::sync::Arc::new(gsnav_sim::generate_house(house, &gsnav_sim::HouseConfig::default()).unwrap());
    let env =
        gsnav_sim::Env::new(scene.clone(), gsnav_sim::AgentConfig::habitat(), gsnav_sim::SensorConfig { width, height, ..gsnav_sim::SensorConfig::default() })
            .unwrap();
    let goals = SceneGoals::compute(&env, ecfg);
    let episode = sample_episodes(&env, &goals, count, sampler_seed, ecfg).swap_remove(index);
    let categories = scene.instances.iter().map(|i| (i.id, i.category.clone())).collect();
    HouseEpisode { env, goals, episode, categories }
}

/// Drives `nav` in the episode from its start for at most `max_steps`; returns whether it
/// called STOP and the simulator's distance to goal where it ended; the events go to `events`.
pub fn run_to_stop(
    nav: &mut gsnav_core::navigator::Navigator,
    ep: &mut HouseEpisode,
    max_steps: usize,
    events: &mut Vec<gsnav_core::navigator::NavEvent>,
) -> (bool, f32) {
    let mut obs = ep.env.reset_to(ep.episode.start_state()).unwrap();
    let mut stopped = false;
    for _ in 0..max_steps {
        let a = sim_action(nav.step(&nav_observation(&obs), events).unwrap());
        obs = ep.env.step(a).unwrap();
        if a == gsnav_sim::Action::Stop {
            stopped = true;
            break;
        }
    }
    let p = obs.agent.position;
    (stopped, ep.goals.distance_to_goal(&ep.env.grid, &ep.episode.object_category, [p.x, p.z]).unwrap())
}
