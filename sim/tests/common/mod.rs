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

/// A file path in a directory of its own under the system's temp dir, removed with the
/// directory when this is dropped (a test that fails leaves nothing behind either).
pub struct TempFile {
    dir: std::path::PathBuf,
    path: std::path::PathBuf,
}

impl std::ops::Deref for TempFile {
    type Target = std::path::Path;
    fn deref(&self) -> &std::path::Path {
        &self.path
    }
}

impl AsRef<std::path::Path> for TempFile {
    fn as_ref(&self) -> &std::path::Path {
        &self.path
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

#[must_use]
pub fn temp_path(name: &str) -> TempFile {
    let dir = std::env::temp_dir().join(format!("gsnav-sim-tests-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    TempFile { path: dir.join(name), dir }
}
