//! Agent motion and geodesics: randomized collision checks against brute-force geometry,
//! no-slide contact, and geodesic distances on constructed layouts against hand-computed values.

mod common;

use gsnav_sim::env::{Action, AgentState, Env};
use gsnav_sim::nav::{Collider, NavGrid};
use gsnav_sim::raster::SensorConfig;
use gsnav_sim::rng::SplitMix64;
use gsnav_sim::scene::{Floor, Rect, Scene};
use gsnav_sim::{AgentConfig, mesh::TriangleMesh};
use nalgebra::{Point3, Vector3};
use std::sync::Arc;

/// Distance from a point to the nearest obstacle, by brute force over every rectangle.
fn brute_clearance(scene: &Scene, p: [f32; 2]) -> f32 {
    scene.obstacles.iter().map(|r| r.distance_to(p)).fold(f32::INFINITY, f32::min)
}

#[test]
fn thousands_of_random_actions_never_enter_obstacles_or_cross_walls() {
    let mut total_moves = 0;
    let mut blocked_moves = 0;
    for seed in 0..4u64 {
        let mut env = common::house_env(seed, 8, 6);
        let scene = env.scene.clone();
        let r = env.agent_cfg.radius_m;
        let mut rng = SplitMix64::new(100 + seed);
        let starts = common::states(&env, 5, seed);
        for start in starts {
            env.set_start(AgentState { tilt_rad: 0.0, ..start });
            for _ in 0..600 {
                let before = env.state().position;
                // Mostly forward, so the agent reaches walls often.
                let a = match rng.below(10) {
                    0..=5 => Action::MoveForward,
                    6 | 7 => Action::TurnLeft,
                    8 => Action::TurnRight,
                    _ => [Action::LookUp, Action::LookDown][rng.below(2)],
                };
                env.apply(a);
                let after = env.state().position;
                let p = [after.x, after.z];
                let c = brute_clearance(&scene, p);
                assert!(c >= r - 1e-5, "seed {seed}: agent at {p:?} is {c} m from an obstacle (radius {r})");
                assert!(scene.floor.contains(p), "left the floor at {p:?}");
                // The straight segment walked never passed through an obstacle either.
                for k in 0..=50 {
                    let t = k as f32 / 50.0;
                    let q = [before.x + (after.x - before.x) * t, before.z + (after.z - before.z) * t];
                    assert!(brute_clearance(&scene, q) >= r - 1e-5, "segment {before:?} -> {after:?} crosses an obstacle");
                }
                if a == Action::MoveForward {
                    total_moves += 1;
                    blocked_moves += usize::from(env.collided());
                    // No sliding: the displacement is along the heading.
                    let f = env.state().forward_xz();
                    let (dx, dz) = (after.x - before.x, after.z - before.z);
                    assert!((dx * f[1] - dz * f[0]).abs() < 1e-5, "sideways motion {dx} {dz}");
                    assert!(dx * f[0] + dz * f[1] >= -1e-6);
                }
                let tilt = env.state().tilt_rad.to_degrees();
                assert!((-60.0 - 1e-3..=60.0 + 1e-3).contains(&tilt), "tilt {tilt} outside the habitat preset's limits");
                assert_eq!(env.state().position.y, 0.0);
            }
        }
    }
    eprintln!("{total_moves} forward moves, {blocked_moves} stopped by obstacles");
    assert!(total_moves > 6000);
    assert!(blocked_moves > 200, "the test must actually hit walls ({blocked_moves})");
}

fn box_scene(obstacles: Vec<Rect>, floor: Vec<Rect>) -> Arc<Scene> {
    Arc::new(Scene {
        name: "constructed".into(),
        mesh: TriangleMesh::default(),
        instances: Vec::new(),
        rooms: Vec::new(),
        obstacles,
        floor: Floor::Rects(floor),
        floor_y_m: 0.0,
        light_dir: Vector3::y(),
        background: [0.0; 3],
    })
}

#[test]
fn forward_into_a_wall_stops_at_contact_without_sliding() {
    // Wall face at z = -2 (the wall occupies z in [-2.2, -2]). The agent at z = 0 facing 30 deg
    // left of -Z walks forward in 0.25 m steps; it must stop where its disc touches the face:
    // centre z = -2 + 0.18 = -1.82, on the straight line of its heading (x = -tan(30) * 1.82).
    let scene = box_scene(vec![Rect::new(-10.0, -2.2, 10.0, -2.0)], vec![Rect::new(-10.0, -10.0, 10.0, 10.0)]);
    let mut env = Env::new(scene, AgentConfig::habitat(), SensorConfig { width: 8, height: 6, ..SensorConfig::default() }).unwrap();
    let yaw = 30f32.to_radians();
    env.set_start(AgentState { position: Point3::new(0.0, 0.0, 0.0), yaw_rad: yaw, tilt_rad: 0.0 });
    let mut last = env.state().position;
    for _ in 0..20 {
        env.apply(Action::MoveForward);
        last = env.state().position;
    }
    assert!(env.collided());
    assert!((last.z - -1.82).abs() <= 1e-3, "stopped at z = {}", last.z);
    assert!(last.z >= -1.82 - 1e-5, "penetrated the wall: z = {}", last.z);
    assert!((last.x - -(yaw.tan()) * -last.z).abs() < 1e-4, "slid along the wall: x = {}", last.x);
    // Walked distance = straight-line distance from the start (1.82 / cos 30).
    assert!((env.path_length_m - 1.82 / yaw.cos()).abs() < 2e-3, "path {}", env.path_length_m);
}

/// The geodesic from a to b on a grid built from these obstacles (any-angle; prints the
/// 16-neighbour Dijkstra value for comparison).
#[allow(clippy::unwrap_used)] // test helper
fn geodesic(obstacles: &[Rect], floor: Vec<Rect>, a: [f32; 2], b: [f32; 2]) -> f32 {
    let c = Collider::new(obstacles, &Floor::Rects(floor));
    let mut g = NavGrid::build(&c, 0.18, 0.05);
    let any_angle = g.geodesic_distance(a, b).unwrap();
    g.method = gsnav_sim::nav::GeodesicMethod::Dijkstra16;
    eprintln!("(reference 16-neighbour Dijkstra: {:.4} m)", g.geodesic_distance(a, b).unwrap());
    any_angle
}

#[test]
fn l_shaped_corridor_matches_hand_computed_length() {
    // Corridors 1 m wide: z in [0, 1] for x in [0, 6], then x in [5, 6] up to z = 6.
    // The shortest path for a disc of radius r = 0.18 from s = (0.5, 0.5) to g = (5.5, 5.5) wraps
    // the inner corner c = (5, 1): two tangents of length sqrt(|s - c|^2 - r^2) = 4.524113 and
    // an arc of r * (257.32 deg - 2 acos(r / |s - c|)) = 0.18 * 1.429014, total 9.305449 m.
    let floor = vec![Rect::new(-1.0, -1.0, 7.0, 7.0)];
    let walls = vec![
        Rect::new(-1.0, 1.0, 5.0, 7.0), // the block inside the L
        Rect::new(-1.0, -1.0, 7.0, 0.0),
        Rect::new(6.0, -1.0, 7.0, 7.0),
        Rect::new(-1.0, -1.0, 0.0, 1.0),
        Rect::new(5.0, 6.0, 7.0, 7.0),
    ];
    let d = geodesic(&walls, floor, [0.5, 0.5], [5.5, 5.5]);
    let expected = 9.305_449;
    let rel = d / expected - 1.0;
    eprintln!("L corridor: grid {d:.4} m, exact {expected:.4} m, relative error {rel:+.4}");
    assert!((-0.005..0.015).contains(&rel), "{d} vs {expected}");
}

#[test]
fn door_detour_matches_hand_computed_length() {
    // Two rooms split by a wall at x in [3, 3.1] with a door at z in [4, 5]. From s = (1.5, 1) to
    // g = (4.6, 1) the disc goes round the jamb corners (3, 4) and (3.1, 4): tangents of
    // sqrt(1.5^2 + 3^2 - r^2) = 3.349266 each, arcs of r * 66.511 deg each, and 0.1 m along the
    // top of the wall: 7.216440 m. The Euclidean distance is 3.1 m.
    let floor = vec![Rect::new(0.0, 0.0, 6.1, 6.0)];
    let walls = vec![Rect::new(3.0, 0.0, 3.1, 4.0), Rect::new(3.0, 5.0, 3.1, 6.0)];
    let d = geodesic(&walls, floor, [1.5, 1.0], [4.6, 1.0]);
    let expected = 7.216_44;
    let rel = d / expected - 1.0;
    eprintln!("door detour: grid {d:.4} m, exact {expected:.4} m, relative error {rel:+.4}");
    assert!((-0.005..0.015).contains(&rel), "{d} vs {expected}");
    // Closing the door disconnects the rooms.
    let closed = vec![Rect::new(3.0, 0.0, 3.1, 6.0)];
    let c = Collider::new(&closed, &Floor::Rects(vec![Rect::new(0.0, 0.0, 6.1, 6.0)]));
    let g = NavGrid::build(&c, 0.18, 0.05);
    assert!(g.geodesic_distance([1.5, 1.0], [4.6, 1.0]).is_none());
    assert_eq!(g.island_sizes.len(), 2);
}

#[test]
fn open_space_geodesic_error_against_euclidean() {
    // Every direction from a centre cell: the relative excess over the Euclidean distance.
    let c = Collider::new(&[], &Floor::Rects(vec![Rect::new(0.0, 0.0, 12.0, 12.0)]));
    let g = NavGrid::build(&c, 0.18, 0.05);
    let a = [6.025, 6.025];
    let f = g.distance_field(&[(g.cell_of(a).unwrap(), 0.0)]);
    let (mut worst, mut sum, mut n) = (0.0f32, 0.0f32, 0);
    for k in 0..f.distance_m.len() {
        let p = g.centre(k);
        let e = (p[0] - a[0]).hypot(p[1] - a[1]);
        if (2.0..5.5).contains(&e) {
            let rel = f.distance_m[k] / e - 1.0;
            assert!(rel >= -1e-5, "a grid path is never shorter than the straight line");
            worst = worst.max(rel);
            sum += rel;
            n += 1;
        }
    }
    eprintln!("open space, 2-5.5 m: mean relative excess {:.2e}, max {:.2e}", sum / n as f32, worst);
    // Any-angle paths are straight lines in open space (f32 rounding only).
    assert!(worst < 1e-5);
}
