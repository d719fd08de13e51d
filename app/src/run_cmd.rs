//! `gsnav run`: one ObjectNav episode in a procedural house with the headless navigator.
//! With no arguments: house 1, target chair, the offline `prior` planner and the `semantic`
//! detector. Prints the outcome (Habitat's Success / SPL / SoftSPL / DTG) and writes a BEV picture
//! of the episode (exploration map, history, chosen frontiers).

use crate::io::write_rgb_png;
use anyhow::{Context, Result};
use gsnav_core::annotate::{AnnotationConfig, BevFrontier, annotate_bev};
use gsnav_core::detect::{ErrorModel, SemanticDetector};
use gsnav_core::local_planner::Action as CoreAction;
use gsnav_core::navigator::{NavEvent, NavObservation, Navigator, NavigatorConfig};
use gsnav_core::policy::Planner;
use gsnav_core::policy::baselines::{NearestPlanner, PriorPlanner, RandomPlanner};
use gsnav_sim::episodes::{EpisodeConfig, SceneGoals, sample_episodes};
use gsnav_sim::metrics::EpisodeResult;
use gsnav_sim::{Action, AgentConfig, Env, HouseConfig, Observation, SensorConfig, generate_house};
use indicatif::{ProgressBar, ProgressStyle};
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PlannerKind {
    Prior,
    Nearest,
    Random,
}

#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Procedural house seed.
    #[arg(long, default_value_t = 1)]
    pub house: u64,
    /// Target category (HM3D: chair, bed, plant, toilet, tv_monitor, sofa).
    #[arg(long, default_value = "chair")]
    pub target: String,
    #[arg(long, value_enum, default_value_t = PlannerKind::Prior)]
    pub planner: PlannerKind,
    /// Episode step limit (Habitat: 500).
    #[arg(long, default_value_t = 500)]
    pub max_steps: u32,
    /// Seed of the start position (and of the random planner).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Sensor size WxH given to the navigator.
    #[arg(long, default_value = "320x240")]
    pub size: String,
    /// Episode picture (BEV with the trajectory and chosen frontiers).
    #[arg(long, default_value = "episode.png")]
    pub out: PathBuf,
}

fn to_nav(obs: &Observation) -> NavObservation {
    NavObservation {
        rgb: obs.rgb.data.clone(),
        depth_m: obs.depth.data.clone(),
        semantic: obs.semantic.as_ref().map(|s| s.data.clone()),
        intrinsics: obs.intrinsics,
        world_from_camera: obs.world_from_camera,
    }
}

pub fn run(args: &RunArgs) -> Result<()> {
    let (w, h) = args.size.split_once('x').and_then(|(a, b)| Some((a.parse::<u32>().ok()?, b.parse::<u32>().ok()?))).context("--size must look like 320x240")?;
    let scene = Arc::new(generate_house(args.house, &HouseConfig::default())?);
    let sensor = SensorConfig { width: w, height: h, ..SensorConfig::default() };
    let mut env = Env::new(scene.clone(), AgentConfig::habitat(), sensor)?;
    let ecfg = EpisodeConfig { categories: vec![args.target.clone()], ..EpisodeConfig::default() };
    let goals = SceneGoals::compute(&env, &ecfg);
    let episode = sample_episodes(&env, &goals, 1, args.seed, &ecfg).into_iter().next().with_context(|| format!("house {} has no reachable {} episode", args.house, args.target))?;
    let categories: HashMap<u32, String> = scene.instances.iter().map(|i| (i.id, i.category.clone())).collect();
    let planner: Box<dyn Planner> = match args.planner {
        PlannerKind::Prior => Box::new(PriorPlanner::default()),
        PlannerKind::Nearest => Box::new(NearestPlanner),
        PlannerKind::Random => Box::new(RandomPlanner::new(args.seed)),
    };
    let detector = Box::new(SemanticDetector::new(categories.clone(), ErrorModel::default()));
    let config = NavigatorConfig { mapping: gsnav_core::mapping::MappingConfig { iterations: 0, stride: 4, ..Default::default() }, ..NavigatorConfig::default() };
    let mut nav = Navigator::new(config, &args.target, planner, detector, categories)?;
    println!(
        "house {}: find a {} ({:.1} m geodesic from the start), planner {:?}, semantic detector, {}x{} sensor",
        args.house, args.target, episode.geodesic_distance, args.planner, w, h
    );
    let bar = ProgressBar::new(u64::from(args.max_steps));
    bar.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} steps {msg}").unwrap_or_else(|_| ProgressStyle::default_bar()));
    let mut obs = env.reset_to(episode.start_state())?;
    let mut called_stop = false;
    let mut steps = 0;
    while steps < args.max_steps {
        let action = nav.step(&to_nav(&obs)).context("navigator step")?;
        let a = match action {
            CoreAction::Stop => Action::Stop,
            CoreAction::Forward => Action::MoveForward,
            CoreAction::TurnLeft => Action::TurnLeft,
            CoreAction::TurnRight => Action::TurnRight,
            CoreAction::LookUp => Action::LookUp,
            CoreAction::LookDown => Action::LookDown,
        };
        obs = env.step(a)?;
        steps += 1;
        bar.set_message(format!("{} Gaussians, goal {:?}", nav.map.gaussians.len(), nav.goal.map(|g| format!("{g:?}"))));
        bar.inc(1);
        if a == Action::Stop {
            called_stop = true;
            break;
        }
    }
    bar.finish_and_clear();
    let p = obs.agent.position;
    let dtg = goals.distance_to_goal(&env.grid, &args.target, [p.x, p.z]).unwrap_or(f32::INFINITY);
    let result = EpisodeResult::new(&episode.episode_id, &episode.scene_id, &args.target, called_stop, steps, episode.geodesic_distance, env.path_length_m, dtg);
    println!(
        "{}: success {}, SPL {:.3}, SoftSPL {:.3}, distance to goal {:.2} m, {} steps, path {:.1} m, {} planning decisions, {} Gaussians",
        if result.success { "SUCCESS" } else { "FAILURE" },
        result.success,
        result.spl,
        result.soft_spl,
        result.distance_to_goal_m,
        result.steps,
        result.path_length_m,
        nav.events.iter().filter(|e| matches!(e, NavEvent::Planned { .. })).count(),
        nav.map.gaussians.len()
    );
    let count = |f: fn(&NavEvent) -> bool| nav.events.iter().filter(|e| f(e)).count();
    println!(
        "events: {} active-perception turns, {} planning decisions, {} times no frontier, {} times none reachable, {} detections",
        count(|e| matches!(e, NavEvent::ActivePerception { .. })),
        count(|e| matches!(e, NavEvent::Planned { .. })),
        count(|e| matches!(e, NavEvent::NoFrontiers { .. })),
        count(|e| matches!(e, NavEvent::Unreachable { .. })),
        count(|e| matches!(e, NavEvent::Detected { .. }))
    );
    println!("{}", serde_json::to_string(&result)?);
    // The episode picture.
    if let Some(emap) = nav.exploration_map(obs.agent.position.y)? {
        let cell = |xz: [f64; 2]| emap.obstacles.cell_at_m(xz);
        let history: Vec<(usize, usize)> = nav.history_xz_m.iter().filter_map(|&xz| cell(xz)).collect();
        let frontiers: Vec<BevFrontier> = nav
            .events
            .iter()
            .filter_map(|e| match e {
                NavEvent::Planned { answer, frontiers, .. } => answer.chosen_frontier.and_then(|id| frontiers.iter().find(|(i, _)| *i == id)).and_then(|(id, xz)| cell(*xz).map(|c| BevFrontier { id: *id, cell: c, trajectory: Vec::new() })),
                _ => None,
            })
            .collect();
        let agent = cell([f64::from(p.x), f64::from(p.z)]).unwrap_or((0, 0));
        let f = obs.agent.forward_xz();
        let heading = gsnav_core::exploration::heading_in_map_rad([f64::from(f[0]), f64::from(f[1])]);
        let bev = annotate_bev(&emap, &history, agent, heading, &frontiers, &AnnotationConfig::default());
        let rgb: Vec<u8> = bev.data.iter().flatten().copied().collect();
        write_rgb_png(&args.out, bev.width, bev.height, &rgb)?;
        println!("episode picture -> {}", args.out.display());
    }
    Ok(())
}
