//! Shared by the recording tests: an episode of house 1 recorded by the library.

#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use gsnav_core::detect::{ErrorModel, SemanticDetector};
use gsnav_core::navigator::{NavEvent, Navigator, NavigatorConfig, Tee};
use gsnav_core::policy::baselines::PriorPlanner;
use gsnav_recordings::{ImageMode, RecordMeta, Recorder};
use gsnav_renderer::GaussianSet;

pub fn observation(obs: &gsnav_sim::Observation) -> gsnav_core::Observation {
    gsnav_core::Observation {
        rgb: obs.rgb.clone(),
        depth_m: obs.depth.clone(),
        semantic: obs.semantic.clone(),
        intrinsics: obs.intrinsics,
        world_from_camera: obs.world_from_camera,
    }
}

pub fn sim_action(a: gsnav_core::Action) -> gsnav_sim::Action {
    match a {
        gsnav_core::Action::Stop => gsnav_sim::Action::Stop,
        gsnav_core::Action::Forward => gsnav_sim::Action::MoveForward,
        gsnav_core::Action::TurnLeft => gsnav_sim::Action::TurnLeft,
        gsnav_core::Action::TurnRight => gsnav_sim::Action::TurnRight,
        gsnav_core::Action::LookUp => gsnav_sim::Action::LookUp,
        gsnav_core::Action::LookDown => gsnav_sim::Action::LookDown,
    }
}

/// What an episode runs with: the house generator, the agent and navigator configuration, and
/// the planner (the prior planner unless given).
pub struct Setup {
    pub house: gsnav_sim::HouseConfig,
    pub agent: gsnav_sim::AgentConfig,
    pub config: NavigatorConfig,
    pub planner: Option<Box<dyn gsnav_core::policy::Planner>>,
}

impl Default for Setup {
    fn default() -> Self {
        Self { house: gsnav_sim::HouseConfig::default(), agent: gsnav_sim::AgentConfig::habitat(), config: NavigatorConfig::default(), planner: None }
    }
}

/// An episode of house `house` toward `category` recorded into memory: the recording's bytes,
/// every event the navigator emitted and its map after every step. The navigator keeps its
/// observations unless `images` is [`ImageMode::None`].
pub fn record(house: u64, category: &str, steps: usize, keyframe_every: u32, images: ImageMode) -> (Vec<u8>, Vec<NavEvent>, Vec<GaussianSet>) {
    record_with(Setup::default(), house, category, steps, keyframe_every, images)
}

/// [`record`] with another setup.
pub fn record_with(
    setup: Setup,
    house: u64,
    category: &str,
    steps: usize,
    keyframe_every: u32,
    images: ImageMode,
) -> (Vec<u8>, Vec<NavEvent>, Vec<GaussianSet>) {
    let scene = std::sync::Arc::new(gsnav_sim::generate_house(house, &setup.house).unwrap());
    let mut env =
        gsnav_sim::Env::new(scene.clone(), setup.agent, gsnav_sim::SensorConfig { width: 96, height: 72, ..gsnav_sim::SensorConfig::default() }).unwrap();
    let ecfg = gsnav_sim::episodes::EpisodeConfig { categories: vec![category.into()], ..Default::default() };
    let goals = gsnav_sim::episodes::SceneGoals::compute(&env, &ecfg);
    let episode = gsnav_sim::episodes::sample_episodes(&env, &goals, 1, 0, &ecfg).swap_remove(0);
    let categories: std::collections::HashMap<u32, String> = scene.instances.iter().map(|i| (i.id, i.category.clone())).collect();
    let planner = setup.planner.unwrap_or_else(|| Box::new(PriorPlanner::default()));
    let mut nav = Navigator::new(setup.config, category, planner, Box::new(SemanticDetector::new(categories.clone(), ErrorModel::default())), categories)
        .unwrap()
        .keeping_observations(images != ImageMode::None);
    let meta = RecordMeta {
        gsnav_version: "test".into(),
        scene_id: episode.scene_id.clone(),
        episode_id: episode.episode_id.clone(),
        target: category.into(),
        keyframe_every,
        images,
        ..RecordMeta::default()
    };
    let mut recorder = Recorder::new(std::io::Cursor::new(Vec::new()), meta).unwrap();
    let (mut events, mut maps) = (Vec::new(), Vec::new());
    let mut obs = env.reset_to(episode.start_state()).unwrap();
    for _ in 0..steps {
        let a = nav.step(&observation(&obs), &mut Tee(vec![&mut recorder, &mut events])).unwrap();
        maps.push(nav.map.gaussians.clone());
        if a == gsnav_core::Action::Stop {
            break;
        }
        obs = env.step(sim_action(a)).unwrap();
    }
    assert!(recorder.error().is_none(), "{:?}", recorder.error());
    let bytes = recorder.finish_into_inner().unwrap().into_inner();
    (bytes, events, maps)
}

/// House 1's chair episode, `steps` steps, recorded into the file `path`.
pub fn record_episode(path: &std::path::Path, steps: usize) {
    let (bytes, _, _) = record(1, "chair", steps, 10, ImageMode::Rgb);
    std::fs::write(path, bytes).unwrap();
}

/// `scripts/mock_vlm.py` on a free loopback port, killed when dropped; `None` (the test skips,
/// saying why) without python3, which CI has.
pub struct MockVlm {
    pub port: u16,
    child: std::process::Child,
}

impl MockVlm {
    pub fn start() -> Option<Self> {
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../scripts/mock_vlm.py");
        let Ok(mut child) = std::process::Command::new("python3").arg(script).arg("0").stdout(std::process::Stdio::piped()).spawn() else {
            assert!(std::env::var_os("CI").is_none(), "python3 is needed for the VLM mock");
            eprintln!("SKIPPED: no python3 for scripts/mock_vlm.py");
            return None;
        };
        let mut line = String::new();
        std::io::BufRead::read_line(&mut std::io::BufReader::new(child.stdout.take()?), &mut line).ok()?;
        let port = line.trim().strip_prefix("ready on ").and_then(|p| p.parse().ok()).expect("the mock VLM says its port");
        Some(Self { port, child })
    }
}

impl Drop for MockVlm {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
