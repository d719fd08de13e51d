//! gsnav-sim: the environments the navigator runs in and is scored in.
//!
//! - [`house`]: procedural houses from a seed, on a [`floorplan`]; [`meshio`]: PLY / OBJ / GLB mesh scenes.
//! - [`scene`], [`mesh`]: triangle meshes with materials and semantic instances, rooms, obstacles.
//! - [`raster`]: the RGB-D + semantic sensor (multithreaded CPU z-buffer rasteriser).
//! - [`env`](mod@env): Habitat's actions, the cylinder agent, [`env::Env`] with `reset` / `step`.
//! - [`nav`]: collisions, the 5 cm navigability grid and geodesic distances.
//! - [`bvh`]: ray casting (visibility of goal objects).
//! - [`episodes`], [`dataset`], [`metrics`]: view points, episode sampling, ObjectNav v1 JSON,
//!   Success / SPL / SoftSPL / DTG.
//! - [`rgbd`]: real RGB-D sequence readers (Open3D / ICL log, Replica / NICE-SLAM, 7-Scenes /
//!   3DMatch).
//! - [`rng`]: the seeded PRNG that keeps houses, episodes and tests byte-identical.
//!
//! An episode loop as a navigator would run it:
//!
//! ```
//! use gsnav_sim::episodes::{EpisodeConfig, SceneGoals, sample_episodes};
//! use gsnav_sim::metrics::EpisodeResult;
//! use gsnav_sim::{Action, AgentConfig, Env, HouseConfig, SensorConfig, generate_house};
//! use std::sync::Arc;
//!
//! let scene = Arc::new(generate_house(7, &HouseConfig::default()).unwrap());
//! let sensor = SensorConfig { width: 160, height: 120, ..SensorConfig::default() };
//! let mut env = Env::new(scene, AgentConfig::habitat(), sensor).unwrap();
//! let cfg = EpisodeConfig::default();
//! let goals = SceneGoals::compute(&env, &cfg);
//! let episode = &sample_episodes(&env, &goals, 1, 0, &cfg)[0];
//! let mut obs = env.reset_to(episode.start_state()).unwrap();
//! while !obs.done {
//!     // obs.rgb, obs.depth (metres), obs.semantic, obs.world_from_camera, obs.intrinsics
//!     let action = if obs.step < 3 { Action::TurnLeft } else { Action::Stop };
//!     obs = env.step(action).unwrap();
//! }
//! let p = [obs.agent.position.x, obs.agent.position.z];
//! let dtg = goals.distance_to_goal(&env.grid, &episode.object_category, p).unwrap();
//! let r = EpisodeResult::new(&episode.episode_id, &episode.scene_id, &episode.object_category, true, obs.step, episode.geodesic_distance, env.path_length_m, dtg);
//! assert!(!r.success && r.spl == 0.0); // turning in place does not reach a goal 1-30 m away
//! ```

pub mod bvh;
pub mod dataset;
pub mod env;
pub mod episodes;
pub mod floorplan;
pub mod house;
pub mod mesh;
pub mod meshio;
pub mod metrics;
pub mod nav;
pub mod raster;
pub mod rgbd;
pub mod rng;
pub mod scene;

pub use env::{Action, AgentConfig, AgentState, Env, Observation};
pub use house::{HouseConfig, generate_house};
pub use raster::SensorConfig;
pub use scene::Scene;
