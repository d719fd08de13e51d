//! The perception stage on a simulated house (gsnav-sim): a scripted exploration (turning in
//! place, level and looking down, in a few rooms) mapped with `GaussianMap` (no backend
//! iterations, to keep it fast), then the exploration map against the simulator's ground truth,
//! frontiers, clusters and guidance trajectories.
//!
//! Set `GSNAV_PERCEPTION_IMAGE=path.png` to also write the picture (exploration map, frontiers,
//! clusters, trajectories).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use gsnav_core::Grid;
use gsnav_core::exploration::{CellClass, ExplorationConfig, ExplorationMap, MapExtent, build_exploration_map, heading_in_map_rad};
use gsnav_core::frontiers::{ClusterConfig, FrontierClustering, FrontierConfig, Frontiers, cluster_frontiers, extract_frontiers};
use gsnav_core::local_planner::{Action as CoreAction, LocalPlanner, LocalPlannerConfig};
use gsnav_core::mapping::{GaussianMap, MappingConfig, RgbdFrame};
use gsnav_core::trajectory::{Trajectory, TrajectoryConfig, clearance_cells, guidance_trajectories};
use gsnav_sim::env::AgentState;
use gsnav_sim::nav::NavGrid;
use gsnav_sim::scene::RoomKind;
use gsnav_sim::{Action, AgentConfig, Env, HouseConfig, Observation, SensorConfig, generate_house};
use std::sync::Arc;

/// The mapper's frame for a simulator observation (through the navigator's observation type,
/// whose `From` holds the one u8 -> f32 conversion).
fn frame(obs: &Observation) -> RgbdFrame {
    RgbdFrame::from(&common::nav_observation(obs))
}

struct Explored {
    env: Env,
    map: ExplorationMap,
    agent: AgentState,
    frames: usize,
}

/// Teleports to the centres of the first two rooms, then the hallway (where the agent ends), and
/// turns a full circle at each twice: camera level, then looking down one step.
fn explore(seed: u64) -> Explored {
    let scene = Arc::new(generate_house(seed, &HouseConfig::default()).unwrap());
    let sensor = SensorConfig { width: 160, height: 120, ..SensorConfig::default() };
    let mut env = Env::new(scene.clone(), AgentConfig::habitat(), sensor).unwrap();
    let mut rooms: Vec<_> = scene.rooms.iter().filter(|r| r.kind != RoomKind::Hallway).take(2).collect();
    rooms.extend(scene.rooms.iter().filter(|r| r.kind == RoomKind::Hallway).take(1));
    let mut gmap = GaussianMap::new(MappingConfig { iterations: 0, stride: 1, ..MappingConfig::default() }).unwrap();
    let turns = (360.0 / env.agent_cfg.turn_deg).round() as usize;
    let mut frames = 0;
    let mut agent = env.state();
    for room in rooms {
        let c = [(room.rect.min[0] + room.rect.max[0]) / 2.0, (room.rect.min[1] + room.rect.max[1]) / 2.0];
        let k = env.grid.nearest_navigable(c, 2.0).unwrap();
        let p = env.grid.centre(k);
        let mut obs = env.reset_to(AgentState { position: nalgebra::Point3::new(p[0], scene.floor_y_m, p[1]), yaw_rad: 0.0, tilt_rad: 0.0 }).unwrap();
        for tilt in 0..2 {
            if tilt == 1 {
                obs = env.step(Action::LookDown).unwrap();
            }
            for _ in 0..turns {
                gmap.insert(frame(&obs)).unwrap();
                frames += 1;
                obs = env.step(Action::TurnLeft).unwrap();
            }
        }
        agent = obs.agent;
    }
    let extent =
        MapExtent { origin_xz_m: [f64::from(env.grid.origin[0]), f64::from(env.grid.origin[1])], width_cells: env.grid.width, height_cells: env.grid.height };
    let config = ExplorationConfig { cell_size_m: f64::from(env.grid.cell_m), ..ExplorationConfig::default() };
    let map = build_exploration_map(&gmap.gaussians, agent.position.y, &extent, &config).unwrap();
    Explored { env, map, agent, frames }
}

fn iou(a: &[bool], b: &[bool], within: &[bool]) -> f64 {
    let (mut inter, mut union) = (0usize, 0usize);
    for ((&x, &y), &w) in a.iter().zip(b).zip(within) {
        if w {
            inter += usize::from(x && y);
            union += usize::from(x || y);
        }
    }
    inter as f64 / union.max(1) as f64
}

/// Chebyshev distance from `p` to the nearest cell where `target` holds (searching up to `max`).
fn chebyshev_to(target: &Grid<bool>, p: (usize, usize), max: usize) -> Option<usize> {
    (0..=max).find(|&r| {
        let (r0, c0) = (p.0.saturating_sub(r), p.1.saturating_sub(r));
        let (r1, c1) = ((p.0 + r).min(target.height() - 1), (p.1 + r).min(target.width() - 1));
        (r0..=r1).any(|rr| (c0..=c1).any(|cc| target[(rr, cc)]))
    })
}

#[test]
fn exploration_map_frontiers_and_trajectories_in_a_simulated_house() {
    let t0 = std::time::Instant::now();
    let Explored { env, map, agent, frames } = explore(7);
    let map_s = t0.elapsed().as_secs_f64();
    let grid = &env.grid;
    let cell = f64::from(grid.cell_m);
    let explored = map.explored();
    // Ground truth 1: the free floor (a navigability grid for a point agent).
    let floor_free = NavGrid::build(&env.collider, 0.001, grid.cell_m);
    assert_eq!((floor_free.width, floor_free.height, floor_free.origin), (grid.width, grid.height, grid.origin));
    let iou_floor = iou(map.traversable.as_slice(), &floor_free.navigable, explored.as_slice());
    // Ground truth 2: the navigable grid for the agent's radius, against the exploration map's
    // free cells at least that far (EDT) from its obstacles.
    let radius_cells = f64::from(env.agent_cfg.radius_m) / cell;
    let clearance = clearance_cells(&map.obstacles);
    let free_for_agent: Vec<bool> = map.traversable.as_slice().iter().zip(clearance.as_slice()).map(|(&t, &d)| t && d > radius_cells).collect();
    let iou_nav = iou(&free_for_agent, &grid.navigable, explored.as_slice());
    let observed_m2 = explored.as_slice().iter().filter(|&&e| e).count() as f64 * cell * cell;
    let free_m2 = map.traversable.as_slice().iter().filter(|&&e| e).count() as f64 * cell * cell;
    println!("{frames} frames mapped in {map_s:.1} s; map {} x {} cells; observed {observed_m2:.1} m^2, free {free_m2:.1} m^2", grid.width, grid.height);
    println!("IoU over the observed area: free vs point-agent free floor {iou_floor:.3}; agent-radius free vs navigable grid {iou_nav:.3}");
    assert!(observed_m2 > 20.0);
    assert!(iou_floor >= 0.85, "IoU vs free floor {iou_floor}");
    assert!(iou_nav >= 0.85, "IoU vs navigable grid {iou_nav}");

    // Frontiers: every point observed free and near unexplored space: an outline cell touches a
    // cell outside the closed explored region (unexplored), and refinement moves it at most
    // `refine_radius_cells` (Chebyshev).
    let agent_cell = map.obstacles.cell_at_m([f64::from(agent.position.x), f64::from(agent.position.z)]).unwrap();
    let fcfg = FrontierConfig::default();
    let frontiers = extract_frontiers(&map.obstacles, &explored, &map.traversable, agent_cell, &fcfg).unwrap();
    assert!(!frontiers.points.is_empty());
    let unexplored = explored.map(|&e| !e);
    let reach = fcfg.refine_radius_cells + 1;
    let mut gaps: Vec<usize> = frontiers.points.iter().map(|&p| chebyshev_to(&unexplored, p, reach).unwrap_or(usize::MAX)).collect();
    gaps.sort_unstable();
    println!(
        "{} frontier pieces, {} points; Chebyshev cells to unexplored: median {}, max {}",
        frontiers.pieces.len(),
        frontiers.points.len(),
        gaps[gaps.len() / 2],
        gaps[gaps.len() - 1]
    );
    assert!(frontiers.points.iter().all(|&p| map.traversable[p]));
    assert!(gaps[gaps.len() - 1] <= reach, "a frontier point lies {} cells from unexplored space", gaps[gaps.len() - 1]);
    for piece in &frontiers.pieces {
        assert!(piece.distance_m >= 0.5 && piece.distance_m <= 5.0);
    }

    // Clusters and a guidance trajectory to each representative. The agent's own footprint is
    // below the camera's view; it is free (the agent stands there), so cells within 0.5 m of the
    // agent that are not obstacles are passable too.
    let clustering = cluster_frontiers(&map.traversable, &frontiers.pieces, &ClusterConfig::default()).unwrap();
    assert!(!clustering.clusters.is_empty());
    assert!(clustering.clusters.len() <= frontiers.pieces.len() + 4, "{} clusters for {} pieces", clustering.clusters.len(), frontiers.pieces.len());
    let mut passable = map.traversable.clone();
    let r_cells = (0.5 / cell) as isize;
    for dr in -r_cells..=r_cells {
        for dc in -r_cells..=r_cells {
            let (r, c) = (agent_cell.0 as isize + dr, agent_cell.1 as isize + dc);
            if dr * dr + dc * dc <= r_cells * r_cells
                && r >= 0
                && c >= 0
                && let Some(v) = passable.get_mut(r as usize, c as usize)
            {
                *v |= !map.obstacles[(r as usize, c as usize)];
            }
        }
    }
    let goals: Vec<_> = clustering.clusters.iter().map(|c| c.representative).collect();
    let t1 = std::time::Instant::now();
    let trajectories: Vec<Trajectory> =
        guidance_trajectories(&passable, &clearance, agent_cell, &goals, &TrajectoryConfig::default()).unwrap().into_iter().flatten().collect();
    let traj_ms = t1.elapsed().as_secs_f64() * 1e3;
    assert!(!trajectories.is_empty());
    let map_clearance_m = trajectories.iter().map(|t| t.min_clearance_cells).fold(f64::INFINITY, f64::min) * cell;
    // The simulator's own clearance (distance to the nearest obstacle footprint) along the paths.
    let true_clearance_m = trajectories
        .iter()
        .flat_map(|t| t.cells.iter())
        .map(|&(r, c)| {
            let p = map.obstacles.cell_centre_m(r, c);
            f64::from(env.collider.clearance([p[0] as f32, p[1] as f32], 1.0))
        })
        .fold(f64::INFINITY, f64::min);
    println!(
        "{} clusters, {} trajectories in {traj_ms:.2} ms (one Dijkstra); min clearance {map_clearance_m:.2} m in the map, {true_clearance_m:.2} m to the simulator's obstacles",
        clustering.clusters.len(),
        trajectories.len()
    );
    assert!(true_clearance_m >= f64::from(env.agent_cfg.radius_m), "trajectory within {true_clearance_m} m of an obstacle");

    if let Ok(path) = std::env::var("GSNAV_PERCEPTION_IMAGE") {
        write_picture(&path, &map, &frontiers, &clustering, &trajectories, agent_cell);
    }
}

#[test]
fn local_planner_drives_the_simulated_agent_to_a_frontier() {
    // From the end of the scripted exploration, drive the simulator's agent with the local
    // planner (on the fixed exploration map) to the representative frontier farthest from the
    // agent (FMM distance) that it can reach. This also checks the heading convention end to end: the sim's
    // TurnLeft (yaw + 30 deg) must be core's TurnLeft.
    let Explored { mut env, map, agent, .. } = explore(7);
    let explored = map.explored();
    let agent_cell = map.obstacles.cell_at_m([f64::from(agent.position.x), f64::from(agent.position.z)]).unwrap();
    let frontiers = extract_frontiers(&map.obstacles, &explored, &map.traversable, agent_cell, &FrontierConfig::default()).unwrap();
    let clustering = cluster_frontiers(&map.traversable, &frontiers.pieces, &ClusterConfig::default()).unwrap();
    let goal_cell = clustering
        .clusters
        .iter()
        .map(|c| c.representative)
        .filter(|p| frontiers.agent_distance_m[*p].is_finite())
        .max_by(|a, b| {
            let d = |p: &(usize, usize)| frontiers.agent_distance_m[*p];
            d(a).total_cmp(&d(b))
        })
        .unwrap();
    let mut goal = map.obstacles.filled_like(false);
    goal[goal_cell] = true;
    let goal_m = map.obstacles.cell_centre_m(goal_cell.0, goal_cell.1);
    let start_m = [f64::from(agent.position.x), f64::from(agent.position.z)];
    let mut planner = LocalPlanner::new(LocalPlannerConfig::default()).unwrap();
    let mut obs = env.observe().unwrap();
    let (mut steps, mut stopped, mut collisions) = (0, false, 0);
    while steps < 200 {
        let p = [f64::from(obs.agent.position.x), f64::from(obs.agent.position.z)];
        let f = obs.agent.forward_xz();
        let step = planner.plan(&map.obstacles, &goal, p, heading_in_map_rad([f64::from(f[0]), f64::from(f[1])])).unwrap();
        collisions += usize::from(step.collision_marked);
        let action = match step.action {
            CoreAction::Stop => {
                stopped = true;
                break;
            }
            CoreAction::Forward => Action::MoveForward,
            CoreAction::TurnLeft => Action::TurnLeft,
            CoreAction::TurnRight => Action::TurnRight,
            CoreAction::LookUp => Action::LookUp,
            CoreAction::LookDown => Action::LookDown,
        };
        obs = env.step(action).unwrap();
        steps += 1;
    }
    let end_m = [f64::from(obs.agent.position.x), f64::from(obs.agent.position.z)];
    let start_dist = (start_m[0] - goal_m[0]).hypot(start_m[1] - goal_m[1]);
    let end_dist = (end_m[0] - goal_m[0]).hypot(end_m[1] - goal_m[1]);
    println!(
        "local planner: goal {start_dist:.2} m away at the start, {end_dist:.2} m at the end; {steps} steps, stopped {stopped}, {collisions} collisions marked, path {:.2} m",
        env.path_length_m
    );
    assert!(stopped, "no stop within 200 steps");
    // Stop rule: within 5 cells of the goal dilated by 10 cells, so within 0.75 m (+ a cell).
    assert!(end_dist <= 0.80, "stopped {end_dist} m from the goal");
    assert!(start_dist > 3.0, "goal only {start_dist} m away");
}

/// The exploration map (unknown dark grey, free light, obstacles black) with watershed regions
/// tinted, frontier points red, trajectories green, cluster representatives blue, the agent
/// purple; 2 pixels per cell.
fn write_picture(path: &str, map: &ExplorationMap, frontiers: &Frontiers, clustering: &FrontierClustering, trajectories: &[Trajectory], agent: (usize, usize)) {
    let (w, h) = (map.obstacles.width(), map.obstacles.height());
    let classes = map.classes();
    let tints = [[235, 225, 200], [200, 225, 235], [215, 235, 200], [235, 205, 225], [225, 225, 235], [240, 230, 190]];
    let mut rgb: Vec<[u8; 3]> = (0..w * h)
        .map(|k| match classes.as_slice()[k] {
            CellClass::Unknown => [70, 70, 70],
            CellClass::Obstacle => [10, 10, 10],
            CellClass::Traversable => {
                let l = clustering.regions.as_slice()[k];
                if l > 0 { tints[l as usize % tints.len()] } else { [240, 240, 240] }
            }
        })
        .collect();
    let dot = |rgb: &mut Vec<[u8; 3]>, (r, c): (usize, usize), radius: isize, colour: [u8; 3]| {
        for dr in -radius..=radius {
            for dc in -radius..=radius {
                let (rr, cc) = (r as isize + dr, c as isize + dc);
                if dr * dr + dc * dc <= radius * radius && rr >= 0 && cc >= 0 && (rr as usize) < h && (cc as usize) < w {
                    rgb[rr as usize * w + cc as usize] = colour;
                }
            }
        }
    };
    for t in trajectories {
        for &p in &t.cells {
            dot(&mut rgb, p, 0, [20, 160, 40]);
        }
    }
    for &p in &frontiers.points {
        dot(&mut rgb, p, 0, [220, 30, 30]);
    }
    for c in &clustering.clusters {
        dot(&mut rgb, c.representative, 3, [30, 60, 220]);
    }
    dot(&mut rgb, agent, 4, [150, 40, 170]);
    let scale = 2;
    let mut bytes = Vec::with_capacity(w * h * 3 * scale * scale);
    for r in 0..h * scale {
        for c in 0..w * scale {
            bytes.extend_from_slice(&rgb[(r / scale) * w + c / scale]);
        }
    }
    let file = std::fs::File::create(path).unwrap();
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), (w * scale) as u32, (h * scale) as u32);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.write_header().unwrap().write_image_data(&bytes).unwrap();
}
