//! Helpers shared by the integration tests.
#![allow(dead_code)]
// Test helpers: a failure here is a test failure, so unwrap is the right tool.
#![allow(clippy::unwrap_used)]

use gsnav_sim::env::{AgentState, Env};
use gsnav_sim::{AgentConfig, HouseConfig, SensorConfig, generate_house};
use nalgebra::Point3;
use std::sync::Arc;

#[must_use]
pub fn house_env(seed: u64, w: u32, h: u32) -> Env {
    let scene = Arc::new(generate_house(seed, &HouseConfig::default()).unwrap());
    Env::new(scene, AgentConfig::habitat(), SensorConfig { width: w, height: h, ..SensorConfig::default() }).unwrap()
}

/// Some navigable agent states spread over the largest island, facing various ways.
#[must_use]
pub fn states(env: &Env, n: usize, seed: u64) -> Vec<AgentState> {
    let island = env.grid.largest_island().unwrap();
    let cells: Vec<usize> = (0..env.grid.navigable.len()).filter(|&k| env.grid.island[k] == island).collect();
    let mut rng = gsnav_sim::rng::SplitMix64::new(seed);
    (0..n)
        .map(|_| {
            let c = env.grid.centre(cells[rng.below(cells.len())]);
            AgentState { position: Point3::new(c[0], 0.0, c[1]), yaw_rad: rng.range(-3.1, 3.1), tilt_rad: rng.range(-0.4, 0.4) }
        })
        .collect()
}

#[must_use]
pub fn temp_path(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("gsnav-sim-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}
