//! gsnav-sim: the environments the navigator runs in and is scored in.
//!
//! - [`house`]: procedural houses from a seed; [`meshio`]: PLY / OBJ / GLB mesh scenes.
//! - [`scene`], [`mesh`]: triangle meshes with materials and semantic instances, rooms, obstacles.
//! - [`raster`]: the RGB-D + semantic sensor (multithreaded CPU z-buffer rasteriser).
//! - [`env`]: Habitat's actions, the cylinder agent, [`env::Env`] with `reset` / `step`.
//! - [`nav`]: collisions, the 5 cm navigability grid and geodesic distances.
//! - [`bvh`]: ray casting (visibility of goal objects).
//! - [`episodes`], [`dataset`], [`metrics`]: view points, episode sampling, ObjectNav v1 JSON,
//!   Success / SPL / SoftSPL / DTG.

pub mod bvh;
pub mod dataset;
pub mod env;
pub mod episodes;
pub mod house;
pub mod mesh;
pub mod meshio;
pub mod metrics;
pub mod nav;
pub mod raster;
pub mod rng;
pub mod scene;

pub use env::{Action, AgentConfig, AgentState, Env, Observation};
pub use house::{HouseConfig, generate_house};
pub use raster::SensorConfig;
pub use scene::Scene;
