//! The episode loop end to end on a simulated house: the headless navigator (offline prior
//! planner, semantic detector) finds the chair in house 1 and stops on a Habitat view point.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_core::detect::{ErrorModel, SemanticDetector};
use gsnav_core::local_planner::Action as CoreAction;
use gsnav_core::mapping::MappingConfig;
use gsnav_core::navigator::{NavEvent, NavObservation, Navigator, NavigatorConfig};
use gsnav_core::policy::baselines::PriorPlanner;
use gsnav_sim::episodes::{EpisodeConfig, SceneGoals, sample_episodes};
use gsnav_sim::metrics::EpisodeResult;
use gsnav_sim::{Action, AgentConfig, Env, HouseConfig, SensorConfig, generate_house};
use std::collections::HashMap;
use std::sync::Arc;

#[test]
fn navigator_finds_the_chair_in_house_1() {
    let scene = Arc::new(generate_house(1, &HouseConfig::default()).unwrap());
    let mut env = Env::new(scene.clone(), AgentConfig::habitat(), SensorConfig { width: 320, height: 240, ..SensorConfig::default() }).unwrap();
    let ecfg = EpisodeConfig { categories: vec!["chair".into()], ..EpisodeConfig::default() };
    let goals = SceneGoals::compute(&env, &ecfg);
    let episode = sample_episodes(&env, &goals, 1, 0, &ecfg).into_iter().next().unwrap();
    let categories: HashMap<u32, String> = scene.instances.iter().map(|i| (i.id, i.category.clone())).collect();
    let config = NavigatorConfig { mapping: MappingConfig { iterations: 0, stride: 4, ..MappingConfig::default() }, ..NavigatorConfig::default() };
    let mut nav = Navigator::new(config, "chair", Box::new(PriorPlanner::default()), Box::new(SemanticDetector::new(categories.clone(), ErrorModel::default())), categories).unwrap();
    let mut obs = env.reset_to(episode.start_state()).unwrap();
    let (mut steps, mut stopped) = (0u32, false);
    while steps < 500 {
        let nav_obs = NavObservation { rgb: obs.rgb.data.clone(), depth_m: obs.depth.data.clone(), semantic: obs.semantic.as_ref().map(|s| s.data.clone()), intrinsics: obs.intrinsics, world_from_camera: obs.world_from_camera };
        let a = match nav.step(&nav_obs).unwrap() {
            CoreAction::Stop => Action::Stop,
            CoreAction::Forward => Action::MoveForward,
            CoreAction::TurnLeft => Action::TurnLeft,
            CoreAction::TurnRight => Action::TurnRight,
            CoreAction::LookUp => Action::LookUp,
            CoreAction::LookDown => Action::LookDown,
        };
        obs = env.step(a).unwrap();
        steps += 1;
        if a == Action::Stop {
            stopped = true;
            break;
        }
    }
    let p = obs.agent.position;
    let dtg = goals.distance_to_goal(&env.grid, "chair", [p.x, p.z]).unwrap();
    let result = EpisodeResult::new(&episode.episode_id, &episode.scene_id, "chair", stopped, steps, episode.geodesic_distance, env.path_length_m, dtg);
    eprintln!("{result:?}");
    assert!(nav.events.iter().any(|e| matches!(e, NavEvent::ActivePerception { .. })), "active perception at the start");
    assert!(nav.events.iter().any(|e| matches!(e, NavEvent::Planned { .. })), "at least one planning decision");
    assert!(nav.events.iter().any(|e| matches!(e, NavEvent::Detected { category, .. } if category == "chair")));
    assert!(result.success, "{result:?}");
    assert!(result.spl > 0.1, "{result:?}");
}
