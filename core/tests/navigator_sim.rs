//! The episode loop end to end on a simulated house: the headless navigator (offline prior
//! planner, semantic detector) finds the chair in house 1 and stops on a Habitat view point.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use gsnav_core::detect::{ErrorModel, SemanticDetector};
use gsnav_core::local_planner::Action as CoreAction;
use gsnav_core::mapping::MappingConfig;
use gsnav_core::navigator::{EventSink, NavEvent, Navigator, NavigatorConfig};
use gsnav_core::policy::baselines::PriorPlanner;
use gsnav_sim::Action;
use gsnav_sim::metrics::EpisodeResult;
use std::collections::HashMap;

/// The second of `house`'s two episodes as `gsnav sim episodes --per-house 2` samples them (the
/// odd episode ids of an eval dataset), with a 320 x 240 sensor.
fn second_dataset_episode(house: u64) -> common::HouseEpisode {
    common::sampled_house_episode(house, &gsnav_sim::episodes::EpisodeConfig::default(), 2, house.wrapping_mul(0x9E37_79B9_7F4A_7C15), 1, 320, 240)
}

/// A navigator for `ep`'s target with the prior planner and the perfect semantic detector.
fn prior_navigator(config: NavigatorConfig, ep: &common::HouseEpisode) -> Navigator {
    prior_navigator_with(config, ep, PriorPlanner::default())
}

fn prior_navigator_with(config: NavigatorConfig, ep: &common::HouseEpisode, planner: PriorPlanner) -> Navigator {
    Navigator::new(
        config,
        &ep.episode.object_category,
        Box::new(planner),
        Box::new(SemanticDetector::new(ep.categories.clone(), ErrorModel::default())),
        ep.categories.clone(),
    )
    .unwrap()
}

/// The prior with the 15 m^2 unexplored-area cap it had before 3650-3699 (the default is 30):
/// the routes of house 1110's second episode that the sighting and target-goal tests were
/// written on.
fn prior_with_the_15_m2_cap() -> PriorPlanner {
    PriorPlanner { weights: gsnav_core::policy::baselines::PriorWeights { unknown_area_cap_m2: 15.0, ..Default::default() } }
}

#[test]
fn navigator_finds_the_chair_in_house_1() {
    let common::HouseEpisode { mut env, goals, episode, categories } = common::house_episode(1, "chair", 320, 240);
    let config = NavigatorConfig { mapping: MappingConfig { iterations: 0, stride: 4, ..MappingConfig::default() }, ..NavigatorConfig::default() };
    let mut nav = Navigator::new(
        config,
        "chair",
        Box::new(PriorPlanner::default()),
        Box::new(SemanticDetector::new(categories.clone(), ErrorModel::default())),
        categories,
    )
    .unwrap();
    let mut events: Vec<NavEvent> = Vec::new();
    let mut obs = env.reset_to(episode.start_state()).unwrap();
    let (mut steps, mut stopped) = (0u32, false);
    while steps < 500 {
        let nav_obs = common::nav_observation(&obs);
        let a = common::sim_action(nav.step(&nav_obs, &mut events).unwrap());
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
    assert!(events.iter().any(|e| matches!(e, NavEvent::ActivePerception { .. })), "active perception at the start");
    assert!(events.iter().any(|e| matches!(e, NavEvent::Planned { .. })), "at least one planning decision");
    assert!(events.iter().any(|e| matches!(e, NavEvent::Detected { category, .. } if category == "chair")));
    assert!(result.success, "{result:?}");
    assert!(result.spl > 0.1, "{result:?}");
}

/// A detector that sees a "chair" on the floor in front of the agent in every frame.
struct FloorChair;

impl gsnav_core::detect::Detector for FloorChair {
    fn name(&self) -> String {
        "floor-chair".into()
    }
    fn detect(&mut self, input: &gsnav_core::detect::DetectorInput<'_>, _targets: &[String]) -> Vec<gsnav_core::detect::Detection> {
        let (w, h) = (input.width, input.height);
        vec![gsnav_core::detect::Detection {
            category: "chair".into(),
            score: 0.9,
            bbox: [w * 3 / 8, h * 5 / 6, w * 5 / 8, h],
            pixels: w * h / 24,
            instance_id: None,
        }]
    }
}

/// FloorChair with a pixel count that grows on each call by the factors given (the object
/// seen closer, or less occluded).
struct GrowingFloorChair {
    factors: Vec<f32>,
    calls: usize,
}

impl gsnav_core::detect::Detector for GrowingFloorChair {
    fn name(&self) -> String {
        "growing-floor-chair".into()
    }
    fn detect(&mut self, input: &gsnav_core::detect::DetectorInput<'_>, targets: &[String]) -> Vec<gsnav_core::detect::Detection> {
        let f = self.factors.get(self.calls).copied().unwrap_or(1.0);
        self.calls += 1;
        let mut d = FloorChair.detect(input, targets);
        for det in &mut d {
            det.pixels = (det.pixels as f32 * f) as u32;
        }
        d
    }
}

/// A left candidate is verified again only once it is seen with `reverify_pixel_growth` (2) times
/// the pixels it had when it was left: 1.5x is not enough, 2.5x is, and the new rejection
/// raises the bar to 2 x 2.5x.
#[test]
fn a_left_candidate_is_reverified_when_seen_much_larger() {
    let common::HouseEpisode { mut env, episode, categories, .. } = common::house_episode(1, "chair", 160, 120);
    let nav_obs = common::nav_observation(&env.reset_to(episode.start_state()).unwrap());
    let detector = GrowingFloorChair { factors: vec![1.0, 1.5, 2.5, 3.0, 4.9, 5.1], calls: 0 };
    let config = NavigatorConfig { keep_images: false, ..NavigatorConfig::default() };
    let mut nav = Navigator::new(config, "chair", Box::new(PriorPlanner::default()), Box::new(detector), categories).unwrap();
    let mut events: Vec<NavEvent> = Vec::new();
    let mut verified_per_step = Vec::new();
    for _ in 0..6 {
        nav.step(&nav_obs, &mut events).unwrap();
        verified_per_step.push(events.iter().filter(|e| matches!(e, NavEvent::Verified { .. })).count());
    }
    // Verified at 1x (left), skipped at 1.5x, verified at 2.5x (left), skipped at 3x and 4.9x
    // (< 2 x 2.5x), verified at 5.1x.
    assert_eq!(verified_per_step, vec![1, 1, 2, 2, 2, 3]);
}

/// Re-verification in the loop: a false detection on the floor is rendered, judged and left
/// (no target goal), while without re-verification the same detection becomes the goal; the
/// planning step keeps the optimised viewpoints (41 iterations each: start + 40 Adam steps).
#[test]
fn reverification_leaves_a_false_detection_that_is_trusted_without_it() {
    let common::HouseEpisode { mut env, episode, categories, .. } = common::house_episode(1, "chair", 160, 120);
    let obs = env.reset_to(episode.start_state()).unwrap();
    let nav_obs = common::nav_observation(&obs);
    for reverification in [true, false] {
        let config = NavigatorConfig { reverification, ..NavigatorConfig::default() };
        let mut nav = Navigator::new(config, "chair", Box::new(PriorPlanner::default()), Box::new(FloorChair), categories.clone()).unwrap();
        let mut events: Vec<NavEvent> = Vec::new();
        nav.step(&nav_obs, &mut events).unwrap();
        let verified: Vec<_> = events.iter().filter_map(|e| if let NavEvent::Verified { verification, .. } = e { Some(verification) } else { None }).collect();
        if reverification {
            assert_eq!(verified.len(), 1);
            assert!(!verified[0].confirmed, "{:?}", verified[0].steps.iter().map(|s| &s.answer.reasoning).collect::<Vec<_>>());
            assert!(!matches!(nav.goal(), Some(gsnav_core::navigator::Goal::Target { .. })), "{:?}", nav.goal());
            // The same false detection is not re-verified on the next frame.
            nav.step(&nav_obs, &mut events).unwrap();
            assert_eq!(events.iter().filter(|e| matches!(e, NavEvent::Verified { .. })).count(), 1);
        } else {
            assert!(verified.is_empty());
            assert!(matches!(nav.goal(), Some(gsnav_core::navigator::Goal::Target { .. })), "{:?}", nav.goal());
        }
    }
    // A planning step with the paper's viewpoint optimisation keeps every iteration.
    let config = NavigatorConfig { active_perception: false, ..NavigatorConfig::default() };
    let mut nav =
        Navigator::new(config, "chair", Box::new(PriorPlanner::default()), Box::new(SemanticDetector::new(HashMap::new(), ErrorModel::default())), categories)
            .unwrap();
    let mut events: Vec<NavEvent> = Vec::new();
    let mut obs = obs;
    for _ in 0..14 {
        let nav_obs = common::nav_observation(&obs);
        let a = nav.step(&nav_obs, &mut events).unwrap();
        obs = env.step(if a == CoreAction::Forward { Action::MoveForward } else { Action::TurnLeft }).unwrap();
        if events.iter().any(|e| matches!(e, NavEvent::Planned { .. })) {
            break;
        }
    }
    let views = events.iter().find_map(|e| if let NavEvent::FrontierViews { views, .. } = e { Some(views) } else { None }).expect("a planning step");
    assert!(!views.is_empty());
    for v in views {
        let vp = v.viewpoint.as_ref().expect("the prior planner reads views");
        assert!(vp.iterations.len() == 41 || vp.initial.is_none(), "{} iterations", vp.iterations.len());
        assert!(v.fpv.is_some(), "keep_images is on by default");
    }
    assert!(events.iter().any(|e| matches!(e, NavEvent::Composite { .. })));
    assert!(nav.timings.viewpoints_ms > 0.0 && !nav.timings.planning_step_ms.is_empty());
}

/// `replan_explored_frontiers`: in house 3 the frontier the agent walks to for the chair is
/// seen on the way. Then the navigator chooses again at once (a planning decision, or "no
/// frontier", in the same step; no look-around), and the map at that step has no unknown cell
/// within the refinement radius + 2 of the frontier's point (checked here on the navigator's
/// exploration map, cell by cell). Switched off, the same episode never does so. Sightings are
/// off: with them this episode takes another path, on which no frontier is explored on the way.
#[test]
fn a_frontier_explored_on_the_way_is_replaced_at_once() {
    let run = |replan: bool| {
        let common::HouseEpisode { mut env, episode, categories, .. } = common::house_episode(3, "chair", 320, 240);
        let config = NavigatorConfig {
            replan_explored_frontiers: replan,
            sighting: gsnav_core::sighting::SightingConfig { min_observations: 0, ..Default::default() },
            ..NavigatorConfig::default()
        };
        let radius = config.frontiers.refine_radius_cells + 2;
        let mut nav = Navigator::new(
            config,
            "chair",
            Box::new(PriorPlanner::default()),
            Box::new(SemanticDetector::new(categories.clone(), ErrorModel::default())),
            categories,
        )
        .unwrap();
        let mut events: Vec<NavEvent> = Vec::new();
        let mut obs = env.reset_to(episode.start_state()).unwrap();
        let mut explored_events = 0;
        for _ in 0..200 {
            let before = events.len();
            let nav_obs = common::nav_observation(&obs);
            let a = common::sim_action(nav.step(&nav_obs, &mut events).unwrap());
            let new = &events[before..];
            if let Some(i) = new.iter().position(|e| matches!(e, NavEvent::FrontierExplored { .. })) {
                explored_events += 1;
                let NavEvent::FrontierExplored { step, xz_m } = &new[i] else { unreachable!() };
                assert!(
                    new[i + 1..].iter().any(|e| matches!(e, NavEvent::Planned { step: s, .. } | NavEvent::NoFrontiers { step: s } if s == step)),
                    "no new decision after the explored frontier at step {step}"
                );
                assert!(!new.iter().any(|e| matches!(e, NavEvent::ActivePerception { .. })), "no look-around at an explored frontier");
                let feet = nav_obs.world_from_camera.translation.vector.y - nav.config.camera_height_m;
                let emap = nav.exploration_map(feet).unwrap().unwrap();
                let (r0, c0) = emap.obstacles.cell_at_m(*xz_m).unwrap();
                for r in r0 - radius..=r0 + radius {
                    for c in c0 - radius..=c0 + radius {
                        assert!(emap.obstacles[(r, c)] || emap.traversable[(r, c)], "unknown cell ({r}, {c}) near the explored frontier at step {step}");
                    }
                }
            }
            obs = env.step(a).unwrap();
            if a == Action::Stop {
                break;
            }
        }
        explored_events
    };
    assert!(run(true) >= 1, "the test needs an episode where a frontier is seen on the way");
    assert_eq!(run(false), 0);
}

/// `replan_interval_steps`: walking to a frontier, the navigator asks the planner again every
/// N steps. Each such re-plan comes N or more steps after the last decision, is a decision in
/// the same step with no look-around, and (the frontier is not given up) the frontier being
/// walked to is mostly still on offer. Off (0, the default), the same episode never re-plans.
#[test]
fn the_planner_is_asked_again_on_the_way_every_interval() {
    let run = |interval: u32| {
        let common::HouseEpisode { mut env, episode, categories, .. } = common::house_episode(3, "chair", 320, 240);
        let config = NavigatorConfig { replan_interval_steps: interval, ..NavigatorConfig::default() };
        let mut nav = Navigator::new(
            config,
            "chair",
            Box::new(PriorPlanner::default()),
            Box::new(SemanticDetector::new(categories.clone(), ErrorModel::default())),
            categories,
        )
        .unwrap();
        let mut events: Vec<NavEvent> = Vec::new();
        let mut obs = env.reset_to(episode.start_state()).unwrap();
        let (mut replans, mut still_offered, mut last_decision) = (0, 0, 0);
        for _ in 0..150 {
            let before = events.len();
            let a = common::sim_action(nav.step(&common::nav_observation(&obs), &mut events).unwrap());
            let new = &events[before..];
            if let Some(i) = new.iter().position(|e| matches!(e, NavEvent::Replanned { .. })) {
                replans += 1;
                let NavEvent::Replanned { step, xz_m } = &new[i] else { unreachable!() };
                assert!(*step >= last_decision + interval, "re-plan at step {step}, last decision at {last_decision}");
                assert!(!new.iter().any(|e| matches!(e, NavEvent::ActivePerception { .. })), "no look-around on the way");
                let offered = new[i + 1..]
                    .iter()
                    .find_map(|e| if let NavEvent::Planned { step: s, frontiers, .. } = e { (s == step).then_some(frontiers) } else { None });
                let offered = offered.unwrap_or_else(|| panic!("no decision in the step of the re-plan ({step})"));
                still_offered += usize::from(offered.iter().any(|(_, f)| (f[0] - xz_m[0]).hypot(f[1] - xz_m[1]) < 1.0));
            }
            if let Some(s) = new.iter().rev().find_map(|e| if let NavEvent::Planned { step, .. } = e { Some(*step) } else { None }) {
                last_decision = s;
            }
            obs = env.step(a).unwrap();
            if a == Action::Stop {
                break;
            }
        }
        (replans, still_offered)
    };
    let (replans, still_offered) = run(8);
    assert!(replans >= 2, "the test needs an episode with re-plans on the way ({replans})");
    assert!(2 * still_offered >= replans, "the frontier walked to was on offer again in {still_offered} of {replans} re-plans");
    assert_eq!(run(0).0, 0);
}

/// `target_retries`: house 1019's TV behind a wall (the episode of the next test), with stall
/// progress in a straight line. The TV is confirmed from the start, its approach is given up as
/// stalled, and the agent explores the rest of the house until no frontier is left. Then it
/// walks to the TV again and stops on one of its Habitat view points (the simulator's distance
/// to goal); with retries off it stops far from it. (House 3's sofa served here until the
/// target goal stopped swinging between the sofa's points: its approach no longer stalls.)
#[test]
fn a_target_given_up_on_is_walked_to_again_when_nothing_is_left() {
    let run = |retries: u32| {
        let mut ep = second_dataset_episode(1019);
        assert_eq!(ep.episode.object_category, "tv_monitor");
        let config = NavigatorConfig { target_retries: retries, stall_progress_along_path: false, ..NavigatorConfig::default() };
        let mut nav = prior_navigator(config, &ep);
        let mut events: Vec<NavEvent> = Vec::new();
        let (stopped, dtg) = common::run_to_stop(&mut nav, &mut ep, 300, &mut events);
        let retried: Vec<u32> = events.iter().filter_map(|e| if let NavEvent::TargetRetried { step, .. } = e { Some(*step) } else { None }).collect();
        let no_frontier_before = |s: u32| events.iter().any(|e| matches!(e, NavEvent::NoFrontiers { step } if *step == s));
        assert!(retried.iter().all(|s| no_frontier_before(*s)), "a retry only when no frontier is left: {retried:?}");
        (stopped, dtg, retried.len())
    };
    let (stopped, dtg, retries) = run(2);
    assert!(stopped && dtg < 0.1 && retries == 1, "stopped {stopped}, {dtg} m from the sofa's view points, {retries} retries");
    let (stopped, dtg, retries) = run(0);
    assert!(stopped && dtg > 1.0 && retries == 0, "without retries: stopped {stopped} {dtg} m away, {retries} retries");
}

/// `stall_progress_along_path`: house 1019's second episode (as `gsnav sim episodes` samples
/// it). The TV is confirmed from the start, behind a wall: the way round leads away from it,
/// and walls seen on the way lengthen the path. Progress measured along the local planner's
/// path (re-based when the map lengthens it) keeps the target, and the agent stops on one of
/// its Habitat view points; measured in a straight line the approach is given up as stalled
/// and the episode ends far from the TV.
#[test]
fn a_target_behind_a_wall_is_not_given_up_as_stalled() {
    let run = |along_path: bool| {
        let mut ep = second_dataset_episode(1019);
        assert_eq!(ep.episode.object_category, "tv_monitor");
        let config = NavigatorConfig { stall_progress_along_path: along_path, ..NavigatorConfig::default() };
        let mut nav = prior_navigator(config, &ep);
        let mut events: Vec<NavEvent> = Vec::new();
        let (stopped, dtg) = common::run_to_stop(&mut nav, &mut ep, 150, &mut events);
        let confirmed_at = events.iter().find_map(|e| if let NavEvent::Detected { step, .. } = e { Some(*step) } else { None });
        (stopped, dtg, confirmed_at)
    };
    let (stopped, dtg, confirmed_at) = run(true);
    assert!(confirmed_at.is_some_and(|s| s <= 3), "the TV is confirmed from the start ({confirmed_at:?})");
    assert!(stopped && dtg < 0.1, "along the path: stopped {stopped}, {dtg} m from the TV's view points");
    let (stopped, dtg, _) = run(false);
    assert!(!(stopped && dtg < 0.1) && dtg > 1.0, "in a straight line: stopped {stopped}, {dtg} m from the TV's view points");
}

/// A sighting's ray against an object's box on the floor (x, z of its min and max corners): the
/// bearings of the box's corners relative to the ray (radians, least and greatest; the ray
/// passes through the box when they straddle 0) and an upper bound on the distance from the
/// ray's origin to the box (its centre's distance plus half its diagonal, metres).
fn ray_against_box(s: &gsnav_core::sighting::Sighting, min_xz: [f32; 2], max_xz: [f32; 2]) -> (f64, f64, f64) {
    let bearing = |x: f32, z: f32| (f64::from(z) - s.origin_xz_m[1]).atan2(f64::from(x) - s.origin_xz_m[0]);
    let ray = s.direction_xz[1].atan2(s.direction_xz[0]);
    let wrap = |a: f64| (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
    let ([x0, z0], [x1, z1]) = (min_xz, max_xz);
    let corners = [wrap(bearing(x0, z0) - ray), wrap(bearing(x1, z0) - ray), wrap(bearing(x0, z1) - ray), wrap(bearing(x1, z1) - ray)];
    let (lo, hi) = corners.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), c| (l.min(*c), h.max(*c)));
    let far_m =
        f64::from(((x0 + x1) / 2.0 - s.origin_xz_m[0] as f32).hypot((z0 + z1) / 2.0 - s.origin_xz_m[1] as f32)) + 0.5 * f64::from((x1 - x0).hypot(z1 - z0));
    (lo, hi, far_m)
}

/// Sightings: house 1110's second episode (as `gsnav sim episodes` samples it), a sofa across a
/// living room wider than the 5 m depth range. Each sighting's ray is checked against the
/// simulator's ground truth: its instance is the sofa, its bearing passes through the sofa's box
/// (within 3 degrees of the bearing to one of its corners' span), and the sofa lies beyond the
/// sighting's minimum range. With sightings the agent walks along the ray (to a point on it
/// short of the range) and finds the sofa; with them off the sofa is placed later, if at all.
#[test]
fn a_target_beyond_the_depth_range_is_sighted_along_its_true_bearing() {
    let run = |min_observations: u32| {
        let mut ep = second_dataset_episode(1110);
        assert_eq!(ep.episode.object_category, "sofa");
        // The route on which the sofa is seen across the room, beyond the depth range, is the
        // one the frontier views read literally lead to (with the defaults' views the prior
        // chooses other frontiers first, first sees the sofa at step 113, within the range, and
        // stops by it at step 136); sightings do not depend on the views.
        let viewpoint = gsnav_core::viewpoint::ViewpointConfig {
            occlusion_by_opacity: false,
            vis_sample_lookup: gsnav_core::viewpoint::SampleLookup::Nearest,
            ..Default::default()
        };
        // Yaw-only active perception keeps the route these 150 steps were sized for (the looks up
        // and down of `execute_pitch` take two steps each; sightings do not depend on them).
        let config = NavigatorConfig {
            sighting: gsnav_core::sighting::SightingConfig { min_observations, ..Default::default() },
            viewpoint,
            active: gsnav_core::active::ActiveConfig { execute_pitch: false, ..Default::default() },
            ..NavigatorConfig::default()
        };
        let mut nav = prior_navigator_with(config, &ep, prior_with_the_15_m2_cap());
        let mut events: Vec<NavEvent> = Vec::new();
        let (stopped, dtg) = common::run_to_stop(&mut nav, &mut ep, 150, &mut events);
        let sightings: Vec<_> = events
            .iter()
            .filter_map(|e| if let NavEvent::Sighted { sighting, approach_xz_m, .. } = e { Some((sighting.clone(), *approach_xz_m)) } else { None })
            .collect();
        let confirmed_at = events.iter().find_map(|e| if let NavEvent::Detected { step, .. } = e { Some(*step) } else { None });
        (ep, stopped, dtg, sightings, confirmed_at, nav.steps())
    };
    let (ep, stopped, dtg, sightings, confirmed_at, steps) = run(2);
    assert!(!sightings.is_empty(), "the sofa across the room is sighted");
    for (s, _) in &sightings {
        let id = s.instance.expect("the semantic detector names instances");
        let inst = ep.env.scene.instances.iter().find(|i| i.id == id).unwrap();
        assert_eq!(inst.category, "sofa", "sighting of instance {id}");
        let (lo, hi, far_m) = ray_against_box(s, [inst.aabb.min.x, inst.aabb.min.z], [inst.aabb.max.x, inst.aabb.max.z]);
        let tol = 3f64.to_radians();
        assert!(
            lo - tol <= 0.0 && 0.0 <= hi + tol,
            "step {}: the ray misses the sofa's box by bearing ({:.1}..{:.1} deg off)",
            s.step,
            lo.to_degrees(),
            hi.to_degrees()
        );
        assert!(
            far_m >= s.min_range_m && s.min_range_m > 4.0,
            "step {}: the sofa ({far_m:.1} m to its far corner) lies beyond the range {:.1} m",
            s.step,
            s.min_range_m
        );
    }
    let approaches: Vec<_> = sightings.iter().filter_map(|(s, a)| a.map(|p| (s, p))).collect();
    assert!(!approaches.is_empty(), "a sighting is walked to");
    for (s, p) in approaches {
        let v = [p[0] - s.origin_xz_m[0], p[1] - s.origin_xz_m[1]];
        let along = v[0] * s.direction_xz[0] + v[1] * s.direction_xz[1];
        let off = (v[0] * s.direction_xz[1] - v[1] * s.direction_xz[0]).abs();
        assert!(
            off < 1e-6 && along >= 1.0 && along <= s.min_range_m - 0.5 + 1e-9,
            "the approach point {p:?} lies on the ray short of its range ({along:.2} m along, {off:.2} m off)"
        );
    }
    assert!(stopped && dtg < 0.1, "with sightings: stopped {stopped}, {dtg} m from the sofa's view points, {steps} steps");
    let (_, stopped_off, dtg_off, none, confirmed_off, steps_off) = run(0);
    assert!(none.is_empty());
    assert!(
        confirmed_off.is_none_or(|c| confirmed_at.is_some_and(|s| s < c)),
        "the sofa is placed at step {confirmed_at:?} with sightings, {confirmed_off:?} without"
    );
    assert!(
        !(stopped_off && dtg_off < 0.1) || steps_off > steps,
        "without sightings: stopped {stopped_off} {dtg_off} m away after {steps_off} steps (with: {steps})"
    );
}

/// (planning step, frontier id, the categories seen beyond it).
type Beyond = (u32, usize, Vec<(String, u32)>);

/// Context sightings: in the same episode, the objects other than the sofa seen with no valid
/// depth are kept as rays. Each is checked against the simulator's ground truth: the instance's
/// category (its ObjectNav name) is the sighting's, the ray's bearing passes through the
/// instance's box (within 3 degrees), and the box's far corner lies beyond the sighting's
/// minimum range. Frontiers in a ray's cone carry its category to the planner, the prior's
/// description names it, and with `context` off there are none.
#[test]
fn objects_beyond_the_depth_range_tell_the_planner_what_lies_past_a_frontier() {
    use gsnav_core::detect::objectnav_category;
    let run = |context: bool| {
        let mut ep = second_dataset_episode(1110);
        let config = NavigatorConfig { sighting: gsnav_core::sighting::SightingConfig { context, ..Default::default() }, ..NavigatorConfig::default() };
        let mut nav = prior_navigator(config, &ep);
        let mut events: Vec<NavEvent> = Vec::new();
        common::run_to_stop(&mut nav, &mut ep, 150, &mut events);
        (ep, nav, events)
    };
    let (ep, nav, events) = run(true);
    let sightings = &nav.context_sightings().sightings;
    assert!(sightings.len() >= 2, "objects across the living room are seen beyond the range: {sightings:?}");
    // One event per instance, when it is first seen.
    let mut first: Vec<u32> = events.iter().filter_map(|e| if let NavEvent::ContextSighted { sighting, .. } = e { sighting.instance } else { None }).collect();
    let n_events = first.len();
    first.sort_unstable();
    first.dedup();
    assert_eq!((n_events, first.len()), (sightings.len(), sightings.len()));
    for s in sightings {
        let id = s.instance.expect("context sightings come from instance labels");
        let inst = ep.env.scene.instances.iter().find(|i| i.id == id).unwrap();
        assert_eq!(objectnav_category(&inst.category), s.category, "sighting of instance {id}");
        assert_ne!(s.category, "sofa", "the target is sighted by the detector, not as context");
        let (lo, hi, far_m) = ray_against_box(s, [inst.aabb.min.x, inst.aabb.min.z], [inst.aabb.max.x, inst.aabb.max.z]);
        let tol = 3f64.to_radians();
        assert!(
            lo - tol <= 0.0 && 0.0 <= hi + tol,
            "{} at step {}: the ray misses its box by bearing ({:.1}..{:.1} deg off)",
            s.category,
            s.step,
            lo.to_degrees(),
            hi.to_degrees()
        );
        assert!(far_m >= s.min_range_m, "{} at step {}: its far corner ({far_m:.1} m) lies within the range {:.1} m", s.category, s.step, s.min_range_m);
    }
    // Some frontier offered to the planner carried a category seen beyond it, and the prior's
    // description of that frontier names it.
    let beyond: Vec<Beyond> = events
        .iter()
        .filter_map(|e| if let NavEvent::FrontierViews { step, views } = e { Some((*step, views)) } else { None })
        .flat_map(|(step, views)| {
            views.iter().filter(|v| !v.facts.categories_beyond.is_empty()).map(move |v| (step, v.frontier_id, v.facts.categories_beyond.clone()))
        })
        .collect();
    assert!(!beyond.is_empty(), "no frontier carried a context sighting ({} sightings)", sightings.len());
    let (step, id, cats) = &beyond[0];
    let described = events.iter().find_map(|e| match e {
        NavEvent::Planned { step: s, answer, .. } if s == step => answer.per_frontier.iter().find(|o| o.frontier_id == *id).map(|o| o.description.clone()),
        _ => None,
    });
    assert!(described.as_deref().is_some_and(|d| d.contains(&format!("beyond [{}", cats[0].0))), "step {step}, frontier {id} ({cats:?}): {described:?}");
    let (_, off, off_events) = run(false);
    assert!(off.context_sightings().sightings.is_empty());
    assert!(off_events.iter().all(|e| !matches!(e, NavEvent::FrontierViews { views, .. } if views.iter().any(|v| !v.facts.categories_beyond.is_empty()))));
}

/// While the agent turns in place, the goal on a target being approached moves to the object's
/// nearest visible point only when that is nearer. Following whichever point was in view made
/// the agent turn left and right in place between two points of the sofa in house 1110 (the
/// episode above) for 25 steps, until the target was given up as stalled (this test then fails).
/// Here no more than 3 turns in a row alternate while a target is the goal, and the agent
/// reaches the sofa.
#[test]
fn the_target_goal_does_not_swing_between_the_objects_points() {
    use gsnav_core::navigator::Goal;
    let mut ep = second_dataset_episode(1110);
    let mut nav = prior_navigator_with(NavigatorConfig::default(), &ep, prior_with_the_15_m2_cap());
    let mut events: Vec<NavEvent> = Vec::new();
    let mut obs = ep.env.reset_to(ep.episode.start_state()).unwrap();
    let (mut alternating, mut longest, mut last_turn) = (0usize, 0usize, None);
    let mut target_steps = 0;
    for _ in 0..150 {
        let a = nav.step(&common::nav_observation(&obs), &mut events).unwrap();
        if let Some(Goal::Target { .. }) = nav.goal() {
            target_steps += 1;
            let turn = match a {
                CoreAction::TurnLeft => Some(true),
                CoreAction::TurnRight => Some(false),
                _ => None,
            };
            alternating = match (turn, last_turn) {
                (Some(t), Some(l)) if t != l => alternating + 1,
                (Some(_), _) => 1,
                _ => 0,
            };
            last_turn = turn;
            longest = longest.max(alternating);
        } else {
            (alternating, last_turn) = (0, None);
        }
        let action = common::sim_action(a);
        obs = ep.env.step(action).unwrap();
        if action == Action::Stop {
            break;
        }
    }
    assert!(target_steps > 5, "the sofa is approached ({target_steps} steps with it as the goal)");
    assert!(longest <= 3, "{longest} turns in a row alternated left and right while approaching the sofa");
    let p = obs.agent.position;
    let dtg = ep.goals.distance_to_goal(&ep.env.grid, "sofa", [p.x, p.z]).unwrap();
    assert!(dtg < 0.1, "the agent ended {dtg} m from the sofa's view points");
}

/// The frontiers offered at the first planning step of house 1's chair episode under each
/// grouping (the observations up to then are the same whatever the grouping).
fn first_offer(config: NavigatorConfig) -> Vec<gsnav_core::navigator::FrontierView> {
    first_offer_of(common::house_episode(1, "chair", 320, 240), config)
}

/// The frontiers offered at the first planning step of `ep` (the prior planner, the perfect
/// semantic detector).
fn first_offer_of(mut ep: common::HouseEpisode, config: NavigatorConfig) -> Vec<gsnav_core::navigator::FrontierView> {
    let mut nav = prior_navigator(config, &ep);
    let mut events: Vec<NavEvent> = Vec::new();
    let mut obs = ep.env.reset_to(ep.episode.start_state()).unwrap();
    for _ in 0..60 {
        let a = common::sim_action(nav.step(&common::nav_observation(&obs), &mut events).unwrap());
        if let Some(views) = events.iter().find_map(|e| if let NavEvent::FrontierViews { views, .. } = e { Some(views.clone()) } else { None }) {
            return views;
        }
        obs = ep.env.step(a).unwrap();
    }
    panic!("no planning step in 60 steps");
}

/// Clusters, L3MVN pieces and discrete points (the paper's "no clustering") offer different
/// frontiers: discrete points lie at least `POOL_SPACING_M` apart and outnumber the clusters,
/// which group several of them. With `pooled_facts` a cluster's facts are read over all its
/// points: the same frontiers, each with at least the unexplored area and the mapped objects
/// of its representative point alone, and more for some.
#[test]
fn clusters_pool_the_facts_of_their_frontier_points() {
    use gsnav_core::navigator::{FrontierGrouping, POOL_SPACING_M};
    let with =
        |frontier_grouping, pooled_facts| first_offer(NavigatorConfig { frontier_grouping, pooled_facts, max_frontiers: 100, ..NavigatorConfig::default() });
    let clusters = with(FrontierGrouping::Clusters, true);
    let points = with(FrontierGrouping::Points, true);
    let pieces = with(FrontierGrouping::Pieces, true);
    eprintln!("{} clusters, {} pieces, {} points", clusters.len(), pieces.len(), points.len());
    assert!(points.len() > clusters.len() && points.len() >= pieces.len(), "{} points, {} pieces, {} clusters", points.len(), pieces.len(), clusters.len());
    for (i, a) in points.iter().enumerate() {
        for b in &points[i + 1..] {
            let d = (a.xz_m[0] - b.xz_m[0]).hypot(a.xz_m[1] - b.xz_m[1]);
            assert!(d >= POOL_SPACING_M - 1e-9, "points {} and {} lie {d:.2} m apart", a.frontier_id, b.frontier_id);
        }
    }
    let alone = with(FrontierGrouping::Clusters, false);
    assert_eq!(alone.iter().map(|v| (v.frontier_id, v.xz_m)).collect::<Vec<_>>(), clusters.iter().map(|v| (v.frontier_id, v.xz_m)).collect::<Vec<_>>());
    let mut richer = 0;
    for (p, a) in clusters.iter().zip(&alone) {
        let (fp, fa) = (&p.facts, &a.facts);
        assert_eq!(fp.categories_seen, fa.categories_seen, "frontier {}: the FPV is the same", p.frontier_id);
        assert!(fp.unknown_area_m2 >= fa.unknown_area_m2 - 1e-6, "frontier {}: {} < {}", p.frontier_id, fp.unknown_area_m2, fa.unknown_area_m2);
        for (c, d) in &fa.categories_near {
            assert!(
                fp.categories_near.iter().any(|(k, e)| k == c && e <= d),
                "frontier {}: {c} at {d} m lost when pooled: {:?}",
                p.frontier_id,
                fp.categories_near
            );
        }
        if fp.unknown_area_m2 > fa.unknown_area_m2 + 1e-6 || fp.categories_near.len() > fa.categories_near.len() {
            richer += 1;
        }
    }
    assert!(richer > 0, "pooling changed no frontier's facts: {:?}", clusters.iter().map(|v| &v.facts).collect::<Vec<_>>());
}

/// The planning step right after the frontier being walked to was seen explored on the way
/// gives every frontier its distance to that goal (`from_explored_goal_m`); every other
/// planning step gives none. House 2's toilet episode, walked with the prior planner.
#[test]
fn the_frontier_just_explored_reaches_the_next_planning_step_only() {
    let mut ep = common::house_episode(2, "toilet", 320, 240);
    let mut nav = prior_navigator(NavigatorConfig::default(), &ep);
    let mut events: Vec<NavEvent> = Vec::new();
    let mut obs = ep.env.reset_to(ep.episode.start_state()).unwrap();
    for _ in 0..150 {
        let a = common::sim_action(nav.step(&common::nav_observation(&obs), &mut events).unwrap());
        obs = ep.env.step(a).unwrap();
        if a == Action::Stop {
            break;
        }
    }
    let (mut explored, mut with, mut without) = (None::<[f64; 2]>, 0, 0);
    for e in &events {
        match e {
            NavEvent::FrontierExplored { xz_m, .. } => explored = Some(*xz_m),
            NavEvent::FrontierViews { step, views } => {
                for v in views {
                    let expected = explored.map(|g| (g[0] - v.xz_m[0]).hypot(g[1] - v.xz_m[1]) as f32);
                    match (v.facts.from_explored_goal_m, expected) {
                        (Some(d), Some(x)) => assert!((d - x).abs() < 1e-4, "step {step}, frontier {}: {d} m, expected {x}", v.frontier_id),
                        (got, x) => assert_eq!(got, x, "step {step}, frontier {}", v.frontier_id),
                    }
                }
                if explored.is_some() {
                    with += 1;
                } else {
                    without += 1;
                }
                explored = None;
            }
            _ => {}
        }
    }
    eprintln!(
        "{with} planning steps after a frontier explored on the way, {without} others; {} explored",
        events.iter().filter(|e| matches!(e, NavEvent::FrontierExplored { .. })).count()
    );
    assert!(with > 0 && without > 0, "{with} planning steps after an explored frontier, {without} others: the episode does not show the rule");
}

/// Every sighting made in a few episodes, of the target and of other objects, checked against
/// the simulator's ground truth: the instance's box lies (in part) beyond the sighting's
/// minimum range. The sensor reads 0 nearer than 0.5 m as well as beyond 5 m, so an object
/// right in front of the agent has no valid depth either; it must not become a ray "beyond".
#[test]
fn no_sighting_is_of_an_object_within_the_depth_range() {
    let mut checked = 0;
    let mut wrong = Vec::new();
    for house in [1105, 1107, 1110, 1112] {
        let mut ep = second_dataset_episode(house);
        let mut nav = prior_navigator(NavigatorConfig::default(), &ep);
        let mut events: Vec<NavEvent> = Vec::new();
        common::run_to_stop(&mut nav, &mut ep, 150, &mut events);
        let made = events.iter().filter_map(|e| match e {
            NavEvent::Sighted { sighting, .. } | NavEvent::ContextSighted { sighting, .. } => Some(sighting.clone()),
            _ => None,
        });
        for s in made.chain(nav.context_sightings().sightings.iter().cloned()) {
            let Some(id) = s.instance else { continue };
            let inst = ep.env.scene.instances.iter().find(|i| i.id == id).unwrap();
            let (_, _, far_xz_m) = ray_against_box(&s, [inst.aabb.min.x, inst.aabb.min.z], [inst.aabb.max.x, inst.aabb.max.z]);
            // The sensor's range is a depth, at most the distance in 3D: add the box's largest
            // height offset from the camera.
            let camera_y = ep.episode.start_state().position.y + NavigatorConfig::default().camera_height_m;
            let dy = f64::from((camera_y - inst.aabb.min.y).abs().max((inst.aabb.max.y - camera_y).abs()));
            let far_m = far_xz_m.hypot(dy);
            checked += 1;
            if far_m < s.min_range_m {
                wrong.push(format!(
                    "house {house}: {} (instance {id}) at step {}: its farthest point {far_m:.2} m away, range {:.2} m",
                    s.category, s.step, s.min_range_m
                ));
            }
        }
    }
    eprintln!("{checked} sightings checked");
    assert!(checked >= 10, "only {checked} sightings were made");
    assert!(wrong.is_empty(), "{} of {checked} sightings were of objects within the range:\n{}", wrong.len(), wrong.join("\n"));
}

/// The frontier FPVs of real planning steps keep their gaze point (the frontier's projection,
/// the red dot the planner is asked about) in the image with gsnav's defaults
/// (`vis_sample_lookup = "bilinear"` and `occlusion_by_opacity`), and mostly lose it with the
/// paper's loss read literally on the nearest pixel. The first planning step of house 1's chair episode and of the
/// second episodes of houses 1105, 1107, 1110 and 1112.
#[test]
fn bilinear_lookup_and_occlusion_by_opacity_keep_the_frontier_in_its_fpv() {
    use gsnav_core::viewpoint::{SampleLookup, ViewpointConfig};
    let defaults = ViewpointConfig::default();
    assert_eq!((defaults.vis_sample_lookup, defaults.occlusion_by_opacity), (SampleLookup::Bilinear, true));
    let episodes = || {
        [
            common::house_episode(1, "chair", 320, 240),
            second_dataset_episode(1105),
            second_dataset_episode(1107),
            second_dataset_episode(1110),
            second_dataset_episode(1112),
        ]
    };
    let share = |viewpoint: ViewpointConfig| -> (usize, usize) {
        let config = NavigatorConfig { viewpoint, ..NavigatorConfig::default() };
        let mut counts = (0, 0);
        for ep in episodes() {
            let views = first_offer_of(ep, config.clone());
            counts.0 += views.iter().filter(|v| v.gaze_in_view(config.fpv_width, config.fpv_height)).count();
            counts.1 += views.iter().filter(|v| v.viewpoint.is_some()).count();
        }
        counts
    };
    let literal = share(ViewpointConfig { vis_sample_lookup: SampleLookup::Nearest, occlusion_by_opacity: false, ..ViewpointConfig::default() });
    let fixed = share(defaults);
    eprintln!("gaze point in the FPV: literal nearest {} of {}, bilinear with occlusion by opacity {} of {}", literal.0, literal.1, fixed.0, fixed.1);
    assert!(literal.1 >= 10 && fixed.1 >= 10, "too few FPVs: {literal:?} {fixed:?}");
    let (lit, fix) = (literal.0 as f64 / literal.1 as f64, fixed.0 as f64 / fixed.1 as f64);
    assert!(fix >= 0.7, "bilinear + occlusion by opacity: {fix:.2} of the FPVs show the gaze point");
    assert!(fix >= lit + 0.25, "bilinear + occlusion by opacity {fix:.2} against literal {lit:.2}");
}

/// The events the viewer and recordings are built from, on house 1's chair episode with
/// observations kept: every step opens with its observation (the pose and images passed in)
/// and the map update (splat counts that add up to the map), every detector output is the one
/// an independent detector gives on the same frame, every panorama labels exactly its
/// low-opacity pixels, every frontier the planner is offered is one of its planning step's
/// frontier groups, and each step ends with `Acted` then the runner's `Metrics`.
#[test]
fn every_step_emits_what_the_viewer_shows_in_order() {
    use gsnav_core::detect::{Detector, DetectorInput};
    use gsnav_core::navigator::{FrontierGrouping, StepMetrics};
    let common::HouseEpisode { mut env, goals, episode, categories } = common::house_episode(1, "chair", 320, 240);
    let config = NavigatorConfig { mapping: MappingConfig { iterations: 0, stride: 4, ..MappingConfig::default() }, ..NavigatorConfig::default() };
    let tau = config.active.tau;
    let mut nav = Navigator::new(
        config,
        "chair",
        Box::new(PriorPlanner::default()),
        Box::new(SemanticDetector::new(categories.clone(), ErrorModel::default())),
        categories.clone(),
    )
    .unwrap()
    .keeping_observations(true);
    let mut events: Vec<NavEvent> = Vec::new();
    let mut reference_detector = SemanticDetector::new(categories, ErrorModel::default());
    let mut obs = env.reset_to(episode.start_state()).unwrap();
    let mut passed = Vec::new();
    let mut splats = 0usize;
    let (mut planning_steps, mut panoramas, mut detection_steps) = (0, 0, 0);
    for step in 1..=200u32 {
        let nav_obs = common::nav_observation(&obs);
        let before = events.len();
        let a = common::sim_action(nav.step(&nav_obs, &mut events).unwrap());
        obs = env.step(a).unwrap();
        let p = obs.agent.position;
        events.emit(&NavEvent::Metrics {
            step,
            metrics: StepMetrics {
                distance_to_goal_m: goals.distance_to_goal(&env.grid, "chair", [p.x, p.z]),
                path_length_m: env.path_length_m,
                target_in_view: false,
                navigator_ms: 0.0,
            },
        });
        let new = &events[before..];
        assert!(new.iter().all(|e| event_step(e) == step), "step {step}: every event carries its step");
        // Opens with the observation, then the map update.
        match &new[0] {
            NavEvent::Observed { world_from_camera, intrinsics, observation: Some(o), .. } => {
                assert_eq!(*world_from_camera, nav_obs.world_from_camera);
                assert_eq!(*intrinsics, nav_obs.intrinsics);
                assert!(o.rgb == nav_obs.rgb && o.depth_m == nav_obs.depth_m && o.semantic == nav_obs.semantic, "step {step}: the images passed in");
            }
            e => panic!("step {step} opens with {e:?}"),
        }
        match &new[1] {
            NavEvent::MapUpdated { report, splats: after, .. } => {
                assert_eq!(*after, splats + report.added - report.pruned, "step {step}: added - pruned");
                splats = *after;
            }
            e => panic!("step {step}: second event {e:?}"),
        }
        assert!(
            matches!(new[new.len() - 2], NavEvent::Acted { .. }) && matches!(new[new.len() - 1], NavEvent::Metrics { .. }),
            "step {step} ends with Acted, Metrics"
        );
        let input =
            DetectorInput { width: nav_obs.intrinsics.width, height: nav_obs.intrinsics.height, rgb: &nav_obs.rgb.data, semantic: nav_obs.semantic_data() };
        let expected = reference_detector.detect(&input, &["chair".to_string()]);
        let got: Vec<_> = new.iter().filter_map(|e| if let NavEvent::Detections { detections, .. } = e { Some(detections.clone()) } else { None }).collect();
        assert_eq!(got, if expected.is_empty() { vec![] } else { vec![expected] }, "step {step}: the detector's output");
        detection_steps += usize::from(!got.is_empty());
        for e in new {
            if let NavEvent::Panorama { perception, .. } = e {
                panoramas += 1;
                let r = perception.as_ref();
                assert_eq!(r.opacity.len(), (r.width * r.height) as usize);
                assert!(r.opacity.iter().zip(&r.cluster_of_pixel).all(|(&o, &c)| (o < tau) == (c != -2)), "step {step}: unobserved pixels are those under tau");
                let turned = new.iter().find_map(|e| if let NavEvent::ActivePerception { yaw_steps, .. } = e { Some(*yaw_steps) } else { None });
                assert_eq!(turned, r.adjustment.map(|a| a.yaw_steps), "step {step}: the summary is the panorama's adjustment");
            }
        }
        if let Some(offered) = new.iter().find_map(|e| if let NavEvent::Planned { frontiers, .. } = e { Some(frontiers.clone()) } else { None }) {
            planning_steps += 1;
            let Some(NavEvent::Frontiers { grouping, points_xz_m, groups, .. }) = new.iter().find(|e| matches!(e, NavEvent::Frontiers { .. })) else {
                panic!("step {step}: planned without a Frontiers event")
            };
            assert_eq!(*grouping, FrontierGrouping::Clusters);
            let ids: Vec<(usize, [f64; 2])> = groups.iter().filter_map(|g| Some((g.frontier_id?, g.representative_xz_m))).collect();
            // Ids 1.. in order; the planner is offered the reachable ones (at most `max_frontiers`).
            assert!(ids.iter().enumerate().all(|(i, (id, _))| *id == i + 1), "step {step}: {ids:?}");
            assert!(offered.iter().all(|o| ids.contains(o)), "step {step}: every frontier offered is a group, at its representative");
            for g in groups {
                assert!(g.points_xz_m.iter().all(|q| points_xz_m.contains(q)), "step {step}: a group's points are frontier points");
                assert!(g.points_xz_m.contains(&g.representative_xz_m), "step {step}: a cluster is represented by one of its points");
            }
        }
        passed.push(nav_obs);
        if a == Action::Stop {
            break;
        }
    }
    assert_eq!(splats, nav.map.gaussians.len());
    let observed = events.iter().filter(|e| matches!(e, NavEvent::Observed { .. })).count();
    assert_eq!(observed, passed.len());
    eprintln!("{} steps, {planning_steps} planning steps, {panoramas} panoramas, detections on {detection_steps} steps", passed.len());
    assert!(planning_steps > 0 && panoramas > 0 && detection_steps > 0, "the episode plans, looks around and sees the chair");
}

/// A NaN pose is refused before it changes anything: no step counted, no event, and the next,
/// valid observation is step 1.
#[test]
fn a_nan_pose_is_refused_without_touching_the_navigator() {
    let common::HouseEpisode { mut env, episode, categories, .. } = common::house_episode(1, "chair", 160, 120);
    let config = NavigatorConfig { mapping: MappingConfig { iterations: 0, stride: 4, ..MappingConfig::default() }, ..NavigatorConfig::default() };
    let mut nav = Navigator::new(
        config,
        "chair",
        Box::new(PriorPlanner::default()),
        Box::new(SemanticDetector::new(categories.clone(), ErrorModel::default())),
        categories,
    )
    .unwrap();
    let mut events: Vec<NavEvent> = Vec::new();
    let good = common::nav_observation(&env.reset_to(episode.start_state()).unwrap());
    let mut bad = good.clone();
    bad.world_from_camera.translation.vector.x = f32::NAN;
    let e = nav.step(&bad, &mut events).unwrap_err().to_string();
    assert!(e.contains("NaN"), "{e}");
    assert_eq!((nav.steps(), events.len(), nav.history_xz_m().len()), (0, 0, 0));
    let mut short = good.clone();
    short.depth_m.data.pop();
    assert!(nav.step(&short, &mut events).unwrap_err().to_string().contains("pixels"));
    nav.step(&good, &mut events).unwrap();
    assert_eq!(nav.steps(), 1);
    assert!(matches!(events[0], NavEvent::Observed { step: 1, observation: None, .. }), "images are not kept by default");
    let pose = nav.history_xz_m()[0];
    assert!(pose[0].is_finite() && pose[1].is_finite());
}

fn event_step(e: &NavEvent) -> u32 {
    e.step()
}
