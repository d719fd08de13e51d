//! The recordable navigator: the map rebuilt from the `MapUpdated` deltas equals the
//! navigator's map at every step, bit for bit; and every planning step is reproduced from what
//! the events carry: the memory snapshot and the map give the same `PlanningInputs`, and the
//! seam functions called with those inputs give the same views (every optimiser iteration, the
//! raw and annotated FPVs), composite X, prompt and, for the offline planner, the same answer.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use gsnav_core::detect::{ErrorModel, SemanticDetector};
use gsnav_core::mapping::MapDelta;
use gsnav_core::navigator::seam::{self, SeamOptions};
use gsnav_core::navigator::{NavEvent, NavMemory, Navigator, NavigatorConfig, PlanningInputs};
use gsnav_core::policy::Planner;
use gsnav_core::policy::baselines::PriorPlanner;
use gsnav_renderer::GaussianSet;

/// Bit-for-bit equality of two Gaussian sets (`==` would take -0.0 for 0.0).
fn same_bits(a: &GaussianSet, b: &GaussianSet) -> bool {
    fn bits(v: impl IntoIterator<Item = f32>) -> Vec<u32> {
        v.into_iter().map(f32::to_bits).collect()
    }
    a.len() == b.len()
        && a.sh_degree == b.sh_degree
        && bits(a.means.iter().flatten().copied()) == bits(b.means.iter().flatten().copied())
        && bits(a.rotations.iter().flatten().copied()) == bits(b.rotations.iter().flatten().copied())
        && bits(a.log_scales.iter().flatten().copied()) == bits(b.log_scales.iter().flatten().copied())
        && bits(a.opacity_logits.iter().copied()) == bits(b.opacity_logits.iter().copied())
        && bits(a.sh.iter().flatten().copied()) == bits(b.sh.iter().flatten().copied())
        && a.labels == b.labels
}

/// Runs `steps` steps of house `house`'s first `category` episode with the prior planner,
/// calling `each` after every step with the navigator and that step's events.
fn run_episode(house: u64, category: &str, size: (u32, u32), config: NavigatorConfig, steps: usize, mut each: impl FnMut(&Navigator, &[NavEvent])) {
    let mut ep = common::house_episode(house, category, size.0, size.1);
    let mut nav = Navigator::new(
        config,
        category,
        Box::new(PriorPlanner::default()),
        Box::new(SemanticDetector::new(ep.categories.clone(), ErrorModel::default())),
        ep.categories.clone(),
    )
    .unwrap();
    let mut obs = ep.env.reset_to(ep.episode.start_state()).unwrap();
    for _ in 0..steps {
        let mut events = Vec::new();
        let a = common::sim_action(nav.step(&common::nav_observation(&obs), &mut events).unwrap());
        each(&nav, &events);
        if a == gsnav_sim::Action::Stop {
            break;
        }
        obs = ep.env.step(a).unwrap();
    }
}

/// Median and largest value.
fn median_max(v: &mut [usize]) -> (usize, usize) {
    v.sort_unstable();
    (v[v.len() / 2], v[v.len() - 1])
}

/// Applies every step's delta to a map that starts empty and compares it with the navigator's
/// map after the step; returns (delta bytes, full map bytes) per step.
fn rebuild_from_deltas(config: NavigatorConfig, steps: usize) -> Vec<(usize, usize)> {
    let mut map = GaussianSet::with_sh_degree(0);
    let mut sizes = Vec::new();
    run_episode(1, "chair", (160, 120), config, steps, |nav, events| {
        let deltas: Vec<&MapDelta> = events.iter().filter_map(|e| if let NavEvent::MapUpdated { delta, .. } = e { Some(&**delta) } else { None }).collect();
        assert_eq!(deltas.len(), 1, "one map update per step");
        let before = map.clone();
        deltas[0].apply(&mut map).unwrap();
        // Below `renumbered_from`, every splat the delta did not change is the one the map held
        // there before (what a device copy of the map relies on to rewrite only the rest).
        let kept = before.len().min(deltas[0].renumbered_from().unwrap_or(usize::MAX)).min(map.len());
        for i in (0..kept).filter(|i| deltas[0].changed_indices.binary_search(&(*i as u32)).is_err()) {
            assert!(
                map.means[i] == before.means[i] && map.opacity_logits[i].to_bits() == before.opacity_logits[i].to_bits(),
                "step {}: splat {i} moved",
                nav.steps()
            );
        }
        assert!(
            same_bits(&map, &nav.map.gaussians),
            "step {}: the rebuilt map differs ({} against {} splats)",
            nav.steps(),
            map.len(),
            nav.map.gaussians.len()
        );
        sizes.push((deltas[0].payload_bytes(), MapDelta::full_map_bytes(&map)));
    });
    sizes
}

#[test]
fn the_map_rebuilt_from_deltas_is_the_navigators_at_every_step() {
    let sizes = rebuild_from_deltas(NavigatorConfig::default(), 60);
    assert!(sizes.len() >= 40, "{} steps", sizes.len());
    let (mut delta, mut full): (Vec<usize>, Vec<usize>) = sizes.iter().copied().unzip();
    let ((dm, dx), (fm, fx)) = (median_max(&mut delta), median_max(&mut full));
    eprintln!("default config, {} steps: delta bytes per step median {dm}, max {dx}; full map median {fm}, max {fx}", sizes.len());
}

/// With the backend optimisation on (20 Adam iterations per frame, `MappingConfig`'s own
/// default), nearly every splat changes every step: the deltas carry the changed parameters.
#[test]
fn the_map_rebuilt_from_deltas_with_the_backend_is_the_navigators_at_every_step() {
    let mut config = NavigatorConfig::default();
    config.mapping.iterations = 20;
    let sizes = rebuild_from_deltas(config, 12);
    let (mut delta, mut full): (Vec<usize>, Vec<usize>) = sizes.iter().copied().unzip();
    let ((dm, dx), (fm, fx)) = (median_max(&mut delta), median_max(&mut full));
    eprintln!("backend (20 iterations), {} steps: delta bytes per step median {dm}, max {dx}; full map median {fm}, max {fx}", sizes.len());
    assert!(dm * 2 > fm, "the backend changes most of the map each step: {dm} of {fm} bytes");
}

/// A delta that does not fit the map is refused with a clear error.
#[test]
fn a_delta_for_another_map_is_refused() {
    let mut delta = None;
    run_episode(1, "chair", (64, 48), NavigatorConfig::default(), 2, |_, events| {
        for e in events {
            if let NavEvent::MapUpdated { delta: d, .. } = e {
                delta = Some((**d).clone());
            }
        }
    });
    let delta = delta.unwrap();
    let mut empty = GaussianSet::with_sh_degree(0);
    let err = delta.apply(&mut empty).unwrap_err().to_string();
    assert!(err.contains("expects a map of"), "{err}");
    let mut bad = delta.clone();
    bad.pruned = vec![u32::MAX];
    let mut map = GaussianSet::with_sh_degree(0);
    for _ in 0..delta.base_len {
        map.push_rgb([0.0; 3], [1.0, 0.0, 0.0, 0.0], [0.0; 3], 0.0, [0.5; 3]);
    }
    map.labels = delta.appended.labels.as_ref().map(|_| vec![0; delta.base_len]);
    assert!(bad.apply(&mut map).unwrap_err().to_string().contains("pruned"));
}

/// What one recorded planning step holds.
#[derive(Default)]
struct RecordedStep {
    map: GaussianSet,
    pose: Option<nalgebra::Isometry3<f32>>,
    memory: Option<NavMemory>,
    inputs: Option<PlanningInputs>,
    events: Vec<NavEvent>,
}

/// Every planning step of the first 120 steps of an episode, as the events tell it (the map
/// rebuilt from the deltas up to the step).
fn recorded_planning_steps(house: u64, category: &str, config: NavigatorConfig) -> Vec<RecordedStep> {
    let mut map = GaussianSet::with_sh_degree(0);
    let mut steps = Vec::new();
    run_episode(house, category, (160, 120), config, 120, |_, events| {
        let mut rec = RecordedStep::default();
        for e in events {
            match e {
                NavEvent::Observed { world_from_camera, .. } => rec.pose = Some(*world_from_camera),
                NavEvent::MapUpdated { delta, .. } => delta.apply(&mut map).unwrap(),
                NavEvent::MemorySnapshot { memory, .. } => rec.memory = Some((**memory).clone()),
                NavEvent::PlanningInputs { inputs, .. } => rec.inputs = Some((**inputs).clone()),
                _ => {}
            }
        }
        if rec.memory.is_some() {
            rec.map = map.clone();
            rec.events = events.to_vec();
            steps.push(rec);
        }
    });
    steps
}

/// The events of a planning step from its memory snapshot on (what a replay emits).
fn planning_events(events: &[NavEvent]) -> Vec<NavEvent> {
    let first = events.iter().position(|e| matches!(e, NavEvent::MemorySnapshot { .. })).unwrap();
    let last =
        events.iter().rposition(|e| matches!(e, NavEvent::Planned { .. } | NavEvent::NoFrontiers { .. } | NavEvent::Unreachable { .. })).unwrap_or(first);
    events[first..=last].to_vec()
}

#[test]
fn the_seam_reproduces_every_planning_step_of_the_prior() {
    let mut checked = 0;
    for (house, category) in [(1, "chair"), (3, "bed"), (7, "toilet")] {
        let ep = common::house_episode(house, category, 160, 120);
        for rec in recorded_planning_steps(house, category, NavigatorConfig::default()) {
            // 1. The map, the memory and the pose give the same planning step (inputs and all).
            let fresh = Navigator::new(
                NavigatorConfig::default(),
                category,
                Box::new(PriorPlanner::default()),
                Box::new(SemanticDetector::new(ep.categories.clone(), ErrorModel::default())),
                ep.categories.clone(),
            )
            .unwrap();
            let mut nav = fresh.resumed(rec.map.clone(), rec.memory.clone().unwrap());
            let mut replayed = Vec::new();
            nav.replan(&rec.pose.unwrap(), &mut replayed).unwrap();
            assert_eq!(replayed, planning_events(&rec.events), "house {house}: the replayed planning step's events");
            // 2. The seam alone, from the recorded inputs and the map, gives the same views,
            //    composite, prompt and answer.
            let Some(inputs) = &rec.inputs else { continue };
            let out = seam::plan_step(&rec.map, inputs, SeamOptions { render_views: true, images: true }).unwrap();
            let views = rec.events.iter().find_map(|e| if let NavEvent::FrontierViews { views, .. } = e { Some(views) } else { None });
            let Some(views) = views else { continue };
            assert_eq!(&out.views.views, views, "house {house} step {}: the frontier views", inputs.step);
            assert!(views.iter().all(|v| v.fpv.is_some() && v.render.is_some() && v.viewpoint.as_ref().is_some_and(|vp| !vp.iterations.is_empty())));
            let (image, prompt) =
                rec.events.iter().find_map(|e| if let NavEvent::Composite { image, prompt, .. } = e { Some((image, prompt)) } else { None }).unwrap();
            assert_eq!(out.composite.as_ref(), Some(image), "house {house} step {}: composite X", inputs.step);
            assert_eq!(&out.prompt, prompt);
            let answer = rec.events.iter().find_map(|e| if let NavEvent::Planned { answer, .. } = e { Some(answer) } else { None }).unwrap();
            assert_eq!(&PriorPlanner::default().choose(&out.query).unwrap(), answer, "house {house} step {}: the prior's answer", inputs.step);
            checked += 1;
        }
    }
    assert!(checked >= 8, "{checked} planning steps checked");
}

/// The episode picture's BEV and the planner's BEV are one function: the planning BEV drawn
/// again from the recorded inputs, with another annotation setting, changes only where the
/// setting draws (the trajectory colour here), and is the composite's right-hand part.
#[test]
fn the_planning_bev_honours_the_annotation_settings() {
    let rec = recorded_planning_steps(1, "chair", NavigatorConfig::default()).into_iter().find(|r| r.inputs.is_some()).unwrap();
    let inputs = rec.inputs.unwrap();
    let emap = seam::exploration_map(&rec.map, &inputs).unwrap();
    let views = seam::frontier_views(&rec.map, &inputs, SeamOptions { render_views: true, images: true }).unwrap().views;
    let bev = seam::planning_bev(&emap, &inputs, &views);
    let (x, _) = seam::visual_prompt(&emap, &inputs, &views).unwrap();
    assert!(x.width >= bev.width && x.height >= bev.height);
    let right = |img: &gsnav_renderer::image::Image<[u8; 3]>, w: u32, h: u32| -> Vec<[u8; 3]> {
        (0..h).flat_map(|y| (img.width - w..img.width).map(move |c| (c, y))).map(|(c, y)| *img.get(c, y).unwrap()).collect()
    };
    assert_eq!(right(&x, bev.width, bev.height), bev.data, "the BEV is the composite's right-hand part (top rows)");
    let mut other = inputs.clone();
    other.settings.annotation.gaze_point = !other.settings.annotation.gaze_point;
    other.settings.annotation.bev_scale = inputs.settings.annotation.bev_scale + 1;
    let bigger = seam::planning_bev(&emap, &other, &views);
    assert!(
        bigger.width > bev.width && bigger.height > bev.height,
        "bev_scale is honoured: {}x{} against {}x{}",
        bigger.width,
        bigger.height,
        bev.width,
        bev.height
    );
}
