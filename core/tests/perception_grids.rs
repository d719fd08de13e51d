//! Exploration map, frontiers, clustering, guidance trajectories and the local planner on small
//! constructed inputs whose answers can be worked out by hand.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_core::Grid;
use gsnav_core::exploration::{
    ExplorationConfig, ExplorationError, ExplorationMap, MapExtent, ObstacleRule, build_exploration_map, unexplored_area_m2, with_floor_seen_around,
};
use gsnav_core::fmm::{PlannerFieldConfig, planner_distance_cells};
use gsnav_core::frontiers::{ClusterConfig, FrontierConfig, FrontierError, cluster_frontiers, extract_frontiers};
use gsnav_core::local_planner::{Action, LocalPlanner, LocalPlannerConfig, PlannerError};
use gsnav_core::trajectory::{TrajectoryConfig, TrajectoryError, clearance_cells, guidance_trajectories, guidance_trajectory};
use gsnav_renderer::GaussianSet;

const CELL: f64 = 0.05;

fn grid(w: usize, h: usize, fill: bool) -> Grid<bool> {
    Grid::new(w, h, CELL, fill).unwrap()
}

fn set_rect(g: &mut Grid<bool>, rows: std::ops::Range<usize>, cols: std::ops::Range<usize>, v: bool) {
    for r in rows {
        for c in cols.clone() {
            g[(r, c)] = v;
        }
    }
}

/// A `w` x `h` grid with a square room: free floor rows and columns `lo..hi`, one-cell walls
/// around it (rows / columns `lo - 1` and `hi`). Returns (obstacles, free).
fn walled_room(w: usize, h: usize, lo: usize, hi: usize) -> (Grid<bool>, Grid<bool>) {
    let mut obstacles = grid(w, h, false);
    let mut free = grid(w, h, false);
    set_rect(&mut free, lo..hi, lo..hi, true);
    let (a, b) = (lo - 1, hi + 1);
    for (rows, cols) in [(a..lo, a..b), (hi..b, a..b), (a..b, a..lo), (a..b, hi..b)] {
        set_rect(&mut obstacles, rows, cols, true);
    }
    (obstacles, free)
}

// ---------------------------------------------------------------- exploration map

/// An isotropic Gaussian of radius `s_m` and opacity `o` at world `p`.
fn push(set: &mut GaussianSet, p: [f32; 3], s_m: f32, o: f32) {
    set.push_rgb(p, [1.0, 0.0, 0.0, 0.0], [s_m.ln(); 3], (o / (1.0 - o)).ln(), [0.5, 0.5, 0.5]);
}

#[test]
fn exploration_map_splits_floor_obstacles_and_drops_the_ceiling() {
    // Floor: x, z in [0, 1) m at y = 0 (the agent's feet), a wall of Gaussians at x = 0.525 m
    // spanning heights 0.3 .. 1.2 m, a ceiling at 2.4 m over everything. Map: 1.5 m x 1.5 m
    // from (-0.25, -0.25).
    let mut set = GaussianSet::with_sh_degree(0);
    for i in 0..40 {
        for j in 0..40 {
            let (x, z) = (0.0125 + 0.025 * i as f32, 0.0125 + 0.025 * j as f32);
            push(&mut set, [x, 0.0, z], 0.02, 0.9);
            push(&mut set, [x, 2.4, z], 0.02, 0.9);
        }
    }
    for j in 0..40 {
        for k in 0..4 {
            push(&mut set, [0.525, 0.3 + 0.3 * k as f32, 0.0125 + 0.025 * j as f32], 0.02, 0.9);
        }
    }
    let config = ExplorationConfig::default();
    let extent = MapExtent { origin_xz_m: [-0.25, -0.25], width_cells: 30, height_cells: 30 };
    let map = build_exploration_map(&set, 0.0, &extent, &config).unwrap();
    assert_eq!(map.obstacles.origin_m(), [-0.25, -0.25]);
    // Hand-worked: floor covers cells 5..25 (x, z in [0, 1)), the wall lies in column
    // (0.525 + 0.25) / 0.05 = 15.5 -> 15.
    let wall_col = map.obstacles.cell_at_m([0.525, 0.5]).unwrap().1;
    assert_eq!(wall_col, 15);
    for r in 0..30 {
        for c in 0..30 {
            let on_floor = (5..25).contains(&r) && (5..25).contains(&c);
            let on_wall = c == 15 && (5..25).contains(&r);
            // Interior cells away from the edges are clear-cut; skip the one-cell blur band.
            let edge = [4, 5, 24, 25].contains(&r) || [4, 5, 24, 25, 14, 16].contains(&c);
            if edge {
                continue;
            }
            assert_eq!(map.obstacles[(r, c)], on_wall, "obstacle at ({r}, {c})");
            assert_eq!(map.traversable[(r, c)], on_floor && !on_wall, "traversable at ({r}, {c})");
        }
    }
    // The ceiling (2.4 m) is outside the obstacle band: if it counted, every floor cell would be
    // an obstacle. Widening the band to include it shows the render does see it.
    let with_ceiling = ExplorationConfig { obstacle_band_m: (0.1, 3.0), ..config };
    let map_c = build_exploration_map(&set, 0.0, &extent, &with_ceiling).unwrap();
    assert!(map_c.obstacles[(10, 10)] && !map_c.traversable[(10, 10)]);
    // Feet height matters: the same scene seen by an agent 2.4 m up (on the "ceiling" floor)
    // has the ceiling Gaussians as its floor and the y = 0 floor below its floor band.
    let upstairs = build_exploration_map(&set, 2.4, &extent, &config).unwrap();
    assert!(upstairs.traversable[(10, 10)] && !upstairs.obstacles[(10, 15)]);
    // The literal reading: obstacles exactly where the default reading has none.
    let literal = build_exploration_map(&set, 0.0, &extent, &ExplorationConfig { obstacle_rule: ObstacleRule::LiteralBelowTau, ..config }).unwrap();
    for (a, b) in literal.obstacles.as_slice().iter().zip(map.obstacles.as_slice()) {
        assert_eq!(*a, !*b);
    }
    // ... so its traversable floor is the floor under the wall only.
    assert!(literal.traversable[(10, 15)] && !literal.traversable[(10, 10)]);
    // Unknown outside the floor.
    assert!(!map.explored()[(1, 1)] && map.explored()[(10, 10)] && map.explored()[(10, 15)]);
}

#[test]
fn exploration_map_cells_are_placed_by_pixel_centres() {
    // One small obstacle Gaussian at the centre of cell (row, col) = (13, 6) of a map from
    // (0, 0): world (x, z) = ((6 + 0.5) 0.05, (13 + 0.5) 0.05). Its top-down opacity peaks there
    // and falls off equally on both sides along each axis (a half-cell offset would not).
    let mut set = GaussianSet::with_sh_degree(0);
    push(&mut set, [0.325, 0.5, 0.675], 0.03, 0.9);
    let extent = MapExtent { origin_xz_m: [0.0, 0.0], width_cells: 20, height_cells: 20 };
    let map = build_exploration_map(&set, 0.0, &extent, &ExplorationConfig::default()).unwrap();
    let o = &map.obstacle_opacity;
    assert_eq!(map.obstacles.cell_at_m([0.325, 0.675]), Some((13, 6)));
    let peak = o.as_slice().iter().copied().fold(0.0_f32, f32::max);
    assert_eq!(o[(13, 6)], peak);
    assert!(peak > 0.8);
    assert!((o[(13, 5)] - o[(13, 7)]).abs() < 1e-5 && (o[(12, 6)] - o[(14, 6)]).abs() < 1e-5);
    assert!(o[(13, 5)] > 0.1 && o[(13, 5)] < peak);
    // Nothing in the floor band.
    assert!(map.floor_opacity.as_slice().iter().all(|&f| f == 0.0));
}

#[test]
fn exploration_config_errors_name_the_field() {
    let bad = |c: ExplorationConfig| match c.validate() {
        Err(ExplorationError::Config { field, .. }) => field,
        other => panic!("expected a config error, got {other:?}"),
    };
    let d = ExplorationConfig::default();
    assert_eq!(bad(ExplorationConfig { opacity_threshold: 1.5, ..d }), "opacity_threshold");
    assert_eq!(bad(ExplorationConfig { cell_size_m: 0.0, ..d }), "cell_size_m");
    assert_eq!(bad(ExplorationConfig { floor_band_m: (0.2, 0.1), ..d }), "floor_band_m");
    assert_eq!(bad(ExplorationConfig { obstacle_band_m: (0.0, 1.0), ..d }), "obstacle_band_m");
    let set = GaussianSet::with_sh_degree(0);
    let empty = MapExtent { origin_xz_m: [0.0, 0.0], width_cells: 0, height_cells: 4 };
    assert!(matches!(build_exploration_map(&set, 0.0, &empty, &d), Err(ExplorationError::Extent(_))));
    let huge = MapExtent { origin_xz_m: [0.0, 0.0], width_cells: 1 << 20, height_cells: 1 << 20 };
    assert!(matches!(build_exploration_map(&set, 0.0, &huge, &d), Err(ExplorationError::Extent(_))));
    let ok = MapExtent { origin_xz_m: [0.0, 0.0], width_cells: 4, height_cells: 4 };
    assert!(matches!(build_exploration_map(&set, f32::NAN, &ok, &d), Err(ExplorationError::AgentHeight(_))));
}

// ---------------------------------------------------------------- frontiers and clusters

/// Room A (interior rows 10..40, cols 10..40) and room B (interior rows 10..40, cols 41..71)
/// share the wall at column 40, with a door at rows 22..29. A's top wall (row 9) has an opening
/// at columns 20..30 and B's bottom wall (row 40) one at columns 50..60, both into unknown.
fn two_rooms() -> (Grid<bool>, Grid<bool>, Grid<bool>) {
    let (w, h) = (90, 60);
    let mut obstacles = grid(w, h, false);
    let mut free = grid(w, h, false);
    set_rect(&mut free, 10..40, 10..71, true);
    set_rect(&mut obstacles, 9..10, 9..72, true);
    set_rect(&mut obstacles, 40..41, 9..72, true);
    set_rect(&mut obstacles, 9..41, 9..10, true);
    set_rect(&mut obstacles, 9..41, 71..72, true);
    set_rect(&mut obstacles, 9..41, 40..41, true);
    set_rect(&mut free, 10..40, 40..41, false);
    // Door between the rooms (explored free), openings to unknown (neither free nor obstacle).
    set_rect(&mut obstacles, 22..29, 40..41, false);
    set_rect(&mut free, 22..29, 40..41, true);
    set_rect(&mut obstacles, 9..10, 20..30, false);
    set_rect(&mut obstacles, 40..41, 50..60, false);
    let explored = obstacles.map(|&o| o);
    let explored = Grid::from_vec(w, h, CELL, explored.as_slice().iter().zip(free.as_slice()).map(|(&o, &f)| o || f).collect()).unwrap();
    (obstacles, explored, free)
}

/// An agent whose cell the map's splats cover (four obstacle cells around it, dilated over it)
/// still reaches the frontiers: its footprint is free for the distance march. With the
/// clearing off, the march starts in an obstacle and no frontier is in range.
#[test]
fn an_agent_on_a_mapped_obstacle_still_reaches_the_frontiers() {
    let (mut obstacles, explored, free) = two_rooms();
    let agent = (25, 25);
    for c in [(24, 25), (26, 25), (25, 24), (25, 26)] {
        obstacles[c] = true;
    }
    let f = extract_frontiers(&obstacles, &explored, &free, agent, &FrontierConfig::default()).unwrap();
    assert_eq!(f.pieces.len(), 2, "both openings in range");
    assert!((f.pieces[0].distance_m - 0.75).abs() < 0.02, "{}", f.pieces[0].distance_m);
    let off = FrontierConfig { agent_clear_radius_cells: 0, ..FrontierConfig::default() };
    let f_off = extract_frontiers(&obstacles, &explored, &free, agent, &off).unwrap();
    assert!(f_off.pieces.is_empty(), "{:?}", f_off.pieces.iter().map(|p| p.distance_m).collect::<Vec<_>>());
}

#[test]
fn frontiers_lie_at_the_openings_and_are_refined_into_free_space() {
    let (obstacles, explored, free) = two_rooms();
    let f = extract_frontiers(&obstacles, &explored, &free, (25, 25), &FrontierConfig::default()).unwrap();
    // Hand-worked: a 5 x 5 closing does not fill a 10-cell opening, so the outline there runs
    // along the room's first row inside it; the 3x3-dilated walls at the opening's ends remove
    // one cell each side: 8 cells per opening.
    assert_eq!(f.pieces.len(), 2);
    let a: Vec<_> = (21..29).map(|c| (10, c)).collect();
    let b: Vec<_> = (51..59).map(|c| (39, c)).collect();
    assert_eq!(f.pieces[0].cells, a);
    assert_eq!(f.pieces[1].cells, b);
    // Candidates are exactly those 16 cells (walls removed, nothing else on the outline).
    assert_eq!(f.candidates.as_slice().iter().filter(|&&c| c).count(), 16);
    // These cells are observed free already: refinement keeps them.
    assert_eq!(f.pieces[0].points, a);
    assert_eq!(f.pieces[1].points, b);
    assert!(f.points.iter().all(|&p| free[p]));
    // Distances: A's nearest cell (10, 25) is 15 cells straight up = 0.75 m; B's nearest,
    // (39, 51), is reached around the door's lower corner (about (27.5, 40.5)):
    // 15.7 + 15.6 cells = 1.57 m (FMM is a few per cent long on diagonals).
    assert!((f.pieces[0].distance_m - 0.75).abs() < 0.01, "{}", f.pieces[0].distance_m);
    assert!(f.pieces[1].distance_m > 1.55 && f.pieces[1].distance_m < 1.70, "{}", f.pieces[1].distance_m);
    // The distance window drops B's piece.
    let near = FrontierConfig { distance_range_m: (0.5, 1.0), ..FrontierConfig::default() };
    let f_near = extract_frontiers(&obstacles, &explored, &free, (25, 25), &near).unwrap();
    assert_eq!(f_near.pieces.len(), 1);
    assert_eq!(f_near.pieces[0].cells, a);

    // Clustering: one seed per room (EDT maximum 15 at each room's centre), the watershed splits
    // at the door, each opening's points fall in its room's region: two clusters, representatives
    // the points nearest the centroids (10, 24.5) and (39, 54.5) (first of the tied pair).
    let c = cluster_frontiers(&free, &f.pieces, &ClusterConfig::default()).unwrap();
    let seed_labels: std::collections::BTreeSet<i32> = c.seeds.as_slice().iter().copied().filter(|&l| l > 0).collect();
    assert_eq!(seed_labels.len(), 2, "seeds {seed_labels:?}");
    assert_eq!(c.clusters.len(), 2);
    assert_eq!(c.clusters[0].centroid_cell, [10.0, 24.5]);
    assert_eq!(c.clusters[0].representative, (10, 24));
    assert_eq!(c.clusters[1].centroid_cell, [39.0, 54.5]);
    assert_eq!(c.clusters[1].representative, (39, 54));
    assert_ne!(c.regions[(25, 25)], c.regions[(25, 55)]);
    assert_eq!(c.regions[(10, 24)], c.regions[(25, 25)]);
}

#[test]
fn a_room_with_one_opening_gives_one_cluster() {
    // Room A alone, with its top opening: every frontier point in one cluster at the opening.
    let (w, h) = (50, 50);
    let (mut obstacles, free) = walled_room(w, h, 10, 40);
    set_rect(&mut obstacles, 9..10, 15..35, false);
    let explored = Grid::from_vec(w, h, CELL, obstacles.as_slice().iter().zip(free.as_slice()).map(|(&o, &f)| o || f).collect()).unwrap();
    let f = extract_frontiers(&obstacles, &explored, &free, (30, 25), &FrontierConfig::default()).unwrap();
    // 20-cell opening, minus one dilated cell each end: cells 16..34 of row 10, one piece.
    assert_eq!(f.pieces.len(), 1);
    assert_eq!(f.pieces[0].cells, (16..34).map(|c| (10, c)).collect::<Vec<_>>());
    let c = cluster_frontiers(&free, &f.pieces, &ClusterConfig::default()).unwrap();
    assert_eq!(c.clusters.len(), 1);
    assert_eq!(c.clusters[0].points.len(), 18);
    assert_eq!(c.clusters[0].centroid_cell, [10.0, 24.5]);
}

#[test]
fn a_post_in_the_opening_splits_the_frontier_but_not_the_cluster() {
    // The one-opening room with a post (obstacle) at (9, 25) in the middle of the opening: the
    // dilated post removes cells 24..=26 of row 10, leaving pieces 16..=23 (8 cells) and
    // 27..=33 (7 cells). Both lie in the room's one watershed region: one cluster of 15 points,
    // centroid column (156 + 210) / 15 = 24.4, representative (10, 23) (1.4 cells away).
    let (w, h) = (50, 50);
    let (mut obstacles, free) = walled_room(w, h, 10, 40);
    set_rect(&mut obstacles, 9..10, 15..35, false);
    obstacles[(9, 25)] = true;
    let explored = Grid::from_vec(w, h, CELL, obstacles.as_slice().iter().zip(free.as_slice()).map(|(&o, &f)| o || f).collect()).unwrap();
    let f = extract_frontiers(&obstacles, &explored, &free, (30, 25), &FrontierConfig::default()).unwrap();
    assert_eq!(f.pieces.len(), 2);
    assert_eq!(f.pieces[0].cells, (16..24).map(|c| (10, c)).collect::<Vec<_>>());
    assert_eq!(f.pieces[1].cells, (27..34).map(|c| (10, c)).collect::<Vec<_>>());
    let c = cluster_frontiers(&free, &f.pieces, &ClusterConfig::default()).unwrap();
    assert_eq!(c.clusters.len(), 1);
    assert_eq!(c.clusters[0].points.len(), 15);
    assert!((c.clusters[0].centroid_cell[1] - 24.4).abs() < 1e-12);
    assert_eq!(c.clusters[0].representative, (10, 23));
}

/// A closed room whose far corner was never seen (a room looked into from its door): the
/// unexplored pocket is a hole in the explored region. L3MVN's external outline gives no
/// frontier at all; counting holes of at least `min_hole_area_m2` gives one piece along the
/// pocket's two open sides, and a pocket smaller than that area still gives none.
#[test]
fn an_unseen_corner_of_a_closed_room_is_a_frontier_when_holes_count() {
    let (w, h) = (60, 60);
    let (obstacles, mut free) = walled_room(w, h, 5, 55);
    // The pocket: rows 30..55, columns 25..55, 25 x 30 = 750 cells = 1.875 m^2 at 5 cm.
    set_rect(&mut free, 30..55, 25..55, false);
    let explored = Grid::from_vec(w, h, CELL, obstacles.as_slice().iter().zip(free.as_slice()).map(|(&o, &f)| o || f).collect()).unwrap();
    let agent = (15, 15);
    let l3mvn = FrontierConfig { hole_frontiers: false, ..FrontierConfig::default() };
    assert!(extract_frontiers(&obstacles, &explored, &free, agent, &l3mvn).unwrap().pieces.is_empty());
    let f = extract_frontiers(&obstacles, &explored, &free, agent, &FrontierConfig::default()).unwrap();
    // The outline: row 29 above the pocket and column 24 left of it; the dilated walls remove
    // row 54 and column 54. The two sides touch diagonally at (29, 25) / (30, 24): one piece.
    let mut expected: Vec<_> = (25..=53).map(|c| (29, c)).chain((30..=53).map(|r| (r, 24))).collect();
    expected.sort_unstable();
    assert_eq!(f.pieces.len(), 1);
    assert_eq!(f.pieces[0].cells, expected);
    assert!(f.pieces[0].points.iter().all(|&p| free[p]));
    let big = FrontierConfig { min_hole_area_m2: 2.0, ..FrontierConfig::default() };
    assert!(extract_frontiers(&obstacles, &explored, &free, agent, &big).unwrap().pieces.is_empty());
    let bad = FrontierConfig { min_hole_area_m2: f64::NAN, ..FrontierConfig::default() };
    assert!(matches!(extract_frontiers(&obstacles, &explored, &free, agent, &bad), Err(FrontierError::Config { field: "min_hole_area_m2", .. })));
}

/// An exploration map of `obstacles` and `traversable` (opacities unused).
fn exploration_map(obstacles: Grid<bool>, traversable: Grid<bool>) -> ExplorationMap {
    let zeros = Grid::from_vec(obstacles.width(), obstacles.height(), CELL, vec![0.0f32; obstacles.width() * obstacles.height()]).unwrap();
    ExplorationMap { floor_opacity: zeros.clone(), obstacle_opacity: zeros, obstacles, traversable }
}

/// The closed 60 x 60 room whose corner rows 30..55, columns 25..55 were never seen.
fn pocket_room() -> ExplorationMap {
    let (obstacles, mut free) = walled_room(60, 60, 5, 55);
    set_rect(&mut free, 30..55, 25..55, false);
    exploration_map(obstacles, free)
}

/// The unexplored area beside a frontier, on the closed room with the unseen corner: from the
/// frontier cell above the pocket, the whole pocket (750 cells = 1.875 m^2) within 3 m; within
/// 0.5 m the pocket cells of the half disc, sum over rows 1..=10 below of 2 floor(sqrt(100 -
/// dr^2)) + 1 = 148 cells; nothing from a cell far from any unknown.
#[test]
fn unexplored_area_beside_a_frontier_counts_the_pocket() {
    let map = pocket_room();
    assert!((unexplored_area_m2(&map, &[(29, 40)], 6, 3.0) - 750.0 * CELL * CELL).abs() < 1e-9);
    assert!((unexplored_area_m2(&map, &[(29, 40)], 6, 0.5) - 148.0 * CELL * CELL).abs() < 1e-9);
    assert_eq!(unexplored_area_m2(&map, &[(15, 15)], 6, 3.0), 0.0);
    assert_eq!(unexplored_area_m2(&map, &[(29, 40)], 6, 0.0), 0.0);
    assert_eq!(unexplored_area_m2(&map, &[(29, 40)], 6, f64::NAN), 0.0);
}

/// The root of `i` in a union-find forest, halving the path on the way.
fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

/// The area beside several frontier points (a cluster's) is the area of the union of what each
/// borders, counted once: a repeated point adds nothing, points whose discs lie apart add up,
/// and on random maps the pooled count equals a reference that labels the components of
/// (unknown and inside some disc) with union-find and sums those holding a seed cell.
#[test]
fn unexplored_area_beside_several_points_is_the_union() {
    let map = pocket_room();
    let one = unexplored_area_m2(&map, &[(29, 40)], 6, 0.5);
    assert!((unexplored_area_m2(&map, &[(29, 40), (29, 40)], 6, 0.5) - one).abs() < 1e-12);
    // (29, 28) and (29, 52) are 24 cells apart: 0.5 m discs (10 cells) do not meet.
    let (a, b) = (unexplored_area_m2(&map, &[(29, 28)], 6, 0.5), unexplored_area_m2(&map, &[(29, 52)], 6, 0.5));
    assert!(a > 0.0 && b > 0.0);
    assert!((unexplored_area_m2(&map, &[(29, 28), (29, 52)], 6, 0.5) - (a + b)).abs() < 1e-12);
    assert_eq!(unexplored_area_m2(&map, &[], 6, 3.0), 0.0);

    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    let mut next = move |n: u64| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state % n) as usize
    };
    for trial in 0..40 {
        let (w, h) = (48, 40);
        let mut obstacles = grid(w, h, false);
        let mut free = grid(w, h, false);
        for i in 0..w * h {
            match next(10) {
                0..=1 => obstacles[(i / w, i % w)] = true,
                2..=5 => free[(i / w, i % w)] = true,
                _ => {}
            }
        }
        let map = exploration_map(obstacles, free);
        let cells: Vec<(usize, usize)> = (0..=next(4)).map(|_| (next(h as u64), next(w as u64))).collect();
        let (seed, r) = (1 + next(3), 2 + next(8) as isize);
        let in_union =
            |row: usize, col: usize| cells.iter().any(|&(r0, c0)| (row as isize - r0 as isize).pow(2) + (col as isize - c0 as isize).pow(2) <= r * r);
        let open = |i: usize| in_union(i / w, i % w) && map.is_unknown((i / w, i % w));
        let mut parent: Vec<usize> = (0..w * h).collect();
        for i in (0..w * h).filter(|&i| open(i)) {
            for j in [i + 1, i + w] {
                if j < w * h && (j != i + 1 || j % w != 0) && open(j) {
                    let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                    parent[a] = b;
                }
            }
        }
        let seeded: std::collections::HashSet<usize> = (0..w * h)
            .filter(|&i| open(i) && cells.iter().any(|&(r0, c0)| (i / w).abs_diff(r0) <= seed && (i % w).abs_diff(c0) <= seed))
            .map(|i| find(&mut parent, i))
            .collect();
        let expected = (0..w * h).filter(|&i| open(i) && seeded.contains(&find(&mut parent, i))).count() as f64 * CELL * CELL;
        let got = unexplored_area_m2(&map, &cells, seed, r as f64 * CELL + 1e-9);
        assert!((got - expected).abs() < 1e-9, "trial {trial}: {got} vs {expected} (cells {cells:?}, seed {seed}, r {r})");
    }
}

/// The floor the camera cannot see where the agent stands: in a closed 5.5 m room whose floor
/// was seen all round except a 1.4 m disc around the agent (a camera 0.88 m up sees the floor
/// from ~1.4 m on), the disc is an enclosed pocket of ~6 m^2, so hole frontiers put a frontier
/// around the agent. Counting the floor within 1.6 m of the agent's positions as seen removes
/// it, keeps obstacles inside the disc obstacles, and leaves pockets away from every position.
#[test]
fn the_blind_disc_around_the_agent_is_no_frontier_once_counted_as_seen() {
    let (w, h) = (120, 120);
    let (mut obstacles, mut free) = walled_room(w, h, 5, 115);
    let agent = (60, 60);
    for r in 0..h {
        for c in 0..w {
            if (r as f64 - 60.0).hypot(c as f64 - 60.0) <= 28.0 {
                free[(r, c)] = false;
            }
        }
    }
    set_rect(&mut obstacles, 50..52, 70..72, true); // a box leg inside the disc
    let map = exploration_map(obstacles.clone(), free);
    let config = FrontierConfig::default();
    let before = extract_frontiers(&map.obstacles, &map.explored(), &map.traversable, agent, &config).unwrap();
    assert_eq!(before.pieces.len(), 1, "{:?}", before.pieces.iter().map(|p| p.cells.len()).collect::<Vec<_>>());
    assert!(before.pieces[0].distance_m > 1.0 && before.pieces[0].distance_m < 1.6, "{}", before.pieces[0].distance_m);
    let agent_xz = map.obstacles.cell_centre_m(agent.0, agent.1);
    let seen = with_floor_seen_around(&map, &[agent_xz, agent_xz], 1.6);
    let after = extract_frontiers(&seen.obstacles, &seen.explored(), &seen.traversable, agent, &config).unwrap();
    assert!(after.pieces.is_empty(), "{:?}", after.pieces);
    assert!(!seen.traversable[(50, 70)] && seen.obstacles[(50, 70)]);
    assert!(seen.traversable[agent] && !map.traversable[agent]);
    // A position 3.4 m away (68 cells > 32 + 28) does not reach the pocket: it and its frontier stay.
    let far = with_floor_seen_around(&map, &[map.obstacles.cell_centre_m(12, 108)], 1.6);
    assert_eq!(extract_frontiers(&far.obstacles, &far.explored(), &far.traversable, agent, &config).unwrap().pieces.len(), 1);
    assert_eq!(with_floor_seen_around(&map, &[agent_xz], f64::NAN), map);
}

#[test]
fn refinement_moves_closed_in_cells_into_observed_free_space() {
    // Free rows 5..35, columns 5..=30, and column 31 in odd rows only: a one-cell sawtooth edge
    // that the 5 x 5 closing fills, so the outline's right edge is column 31 in every row. In
    // even rows that cell is unobserved; its Chebyshev-1 free neighbours at Euclidean distance 1
    // are (r - 1, 31), (r, 30) and (r + 1, 31), and row-major order picks (r - 1, 31).
    let mut free = grid(40, 40, false);
    set_rect(&mut free, 5..35, 5..31, true);
    for r in (5..35).step_by(2) {
        free[(r, 31)] = true;
    }
    let obstacles = grid(40, 40, false);
    let f = extract_frontiers(&obstacles, &free, &free, (20, 15), &FrontierConfig::default()).unwrap();
    assert_eq!(f.pieces.len(), 1, "the outline is one closed loop");
    for r in 8..=30 {
        assert!(f.candidates[(r, 31)] && !f.candidates[(r, 30)], "outline at row {r}");
    }
    let right: Vec<_> = f.points.iter().copied().filter(|&(r, c)| (8..=30).contains(&r) && c >= 30).collect();
    assert_eq!(right, (9..=29).step_by(2).map(|r| (r, 31)).collect::<Vec<_>>());
    assert!(f.points.iter().all(|&p| free[p]));
    // With no search radius the unobserved cells are dropped instead.
    let none = FrontierConfig { refine_radius_cells: 0, ..FrontierConfig::default() };
    let g = extract_frontiers(&obstacles, &free, &free, (20, 15), &none).unwrap();
    assert_eq!(g.points, f.points);
    assert!(g.pieces[0].points.len() < g.pieces[0].cells.len());
}

#[test]
fn frontier_errors_are_typed() {
    let (obstacles, explored, free) = two_rooms();
    assert!(matches!(extract_frontiers(&obstacles, &explored, &free, (60, 0), &FrontierConfig::default()), Err(FrontierError::AgentOutside { .. })));
    let bad = FrontierConfig { distance_range_m: (3.0, 1.0), ..FrontierConfig::default() };
    assert!(matches!(extract_frontiers(&obstacles, &explored, &free, (25, 25), &bad), Err(FrontierError::Config { field: "distance_range_m", .. })));
    let wide = FrontierConfig { closing_half_cells: usize::MAX, ..FrontierConfig::default() };
    assert!(matches!(extract_frontiers(&obstacles, &explored, &free, (25, 25), &wide), Err(FrontierError::Config { field: "closing_half_cells", .. })));
    let small = grid(5, 5, false);
    assert!(matches!(extract_frontiers(&obstacles, &small, &free, (25, 25), &FrontierConfig::default()), Err(FrontierError::Grid(_))));
    let bad_c = ClusterConfig { seed_min_clearance_cells: f64::NAN, ..ClusterConfig::default() };
    assert!(matches!(cluster_frontiers(&free, &[], &bad_c), Err(FrontierError::Config { field: "seed_min_clearance_cells", .. })));
}

// ---------------------------------------------------------------- guidance trajectories

#[test]
fn trajectory_cost_matches_the_formula_in_a_corridor() {
    use std::f64::consts::{FRAC_PI_2, PI};
    // Corridor rows 10..13 between obstacle rows 9 and 13: the middle row 11 has clearance 2.
    let mut obstacles = grid(20, 20, false);
    set_rect(&mut obstacles, 9..10, 0..20, true);
    set_rect(&mut obstacles, 13..14, 0..20, true);
    let mut passable = grid(20, 20, false);
    set_rect(&mut passable, 10..13, 0..20, true);
    let clearance = clearance_cells(&obstacles);
    assert_eq!(clearance[(11, 5)], 2.0);
    let t = guidance_trajectory(&passable, &clearance, (11, 1), (11, 8), &TrajectoryConfig::default()).unwrap();
    assert_eq!(t.cells, (1..=8).map(|c| (11, c)).collect::<Vec<_>>());
    // C = 7 steps x (dL + w exp(2 (d_s - 2))) = 7 (4 + 5 e^16).
    let expected = 7.0 * (4.0 + 5.0 * 16.0_f64.exp());
    assert!((t.cost - expected).abs() < 1e-9 * expected, "{} vs {expected}", t.cost);
    assert_eq!(t.length_cells, 7.0);
    assert_eq!(t.min_clearance_cells, 2.0);
    // The turn onto it: the path runs along +col (grid angle 0).
    let turn = |heading: f64, lead: f64| t.initial_turn_rad(heading, lead);
    assert!(turn(0.0, 4.0).abs() < 1e-12);
    assert!((turn(FRAC_PI_2, 4.0) - FRAC_PI_2).abs() < 1e-12);
    assert!((turn(-FRAC_PI_2, 4.0) - FRAC_PI_2).abs() < 1e-12);
    assert!((turn(PI, 4.0) - PI).abs() < 1e-12);
    // Headings wrap: -3 pi / 2 is pi / 2; 30 deg off either way is 30 deg.
    assert!((turn(-3.0 * FRAC_PI_2, 4.0) - FRAC_PI_2).abs() < 1e-9);
    assert!((turn(-PI / 6.0, 4.0) - PI / 6.0).abs() < 1e-12 && (turn(PI / 6.0 + 4.0 * PI, 4.0) - PI / 6.0).abs() < 1e-9);
    // A lead past the end uses the last cell; no heading, or a one-cell path, turns nothing.
    assert!((turn(FRAC_PI_2, 100.0) - FRAC_PI_2).abs() < 1e-12);
    assert_eq!(turn(f64::NAN, 4.0), 0.0);
    let here = gsnav_core::trajectory::Trajectory { cells: vec![(3, 3)], cost: 0.0, length_cells: 0.0, min_clearance_cells: 0.0 };
    assert_eq!(here.initial_turn_rad(1.0, 4.0), 0.0);
    // The direction is taken over the lead, not the first cell: a path that steps one cell
    // diagonally and then runs along +col is nearly straight over 10 cells.
    let jog = gsnav_core::trajectory::Trajectory {
        cells: std::iter::once((11, 0)).chain((1..=12).map(|c| (10, c))).collect(),
        cost: 0.0,
        length_cells: 12.4,
        min_clearance_cells: 0.0,
    };
    assert!(jog.initial_turn_rad(0.0, 1.0) > 0.7, "{}", jog.initial_turn_rad(0.0, 1.0));
    assert!(jog.initial_turn_rad(0.0, 10.0) < 0.11, "{}", jog.initial_turn_rad(0.0, 10.0));
}

#[test]
fn trajectory_keeps_clear_of_a_pillar() {
    // A 60 x 60 open map with a pillar at rows 20..40, cols 26..34; start left, goal right.
    let mut obstacles = grid(60, 60, false);
    set_rect(&mut obstacles, 20..40, 26..34, true);
    let passable = obstacles.map(|&o| !o);
    let clearance = clearance_cells(&obstacles);
    let (start, goal) = ((30, 5), (30, 54));
    let paper = guidance_trajectory(&passable, &clearance, start, goal, &TrajectoryConfig::default()).unwrap();
    let plain = guidance_trajectory(&passable, &clearance, start, goal, &TrajectoryConfig { penalty_weight: 0.0, ..TrajectoryConfig::default() }).unwrap();
    // Without the penalty the shortest 8-connected path grazes the pillar (clearance 1 cell);
    // with the paper's cost it stays at d_s = 10 cells or more around it, except near the start
    // and goal, which lie 20 cells from the pillar anyway.
    assert_eq!(plain.min_clearance_cells, 1.0);
    assert!(paper.min_clearance_cells >= 9.0, "paper clearance {}", paper.min_clearance_cells);
    assert!(paper.length_cells > plain.length_cells);
    // A* (one goal) and Dijkstra (several goals in one search) find the same least costs.
    let goals = [goal, (5, 30), (55, 30), (30, 36), (45, 50)];
    let all = guidance_trajectories(&passable, &clearance, start, &goals, &TrajectoryConfig::default()).unwrap();
    for (g, t) in goals.iter().zip(&all) {
        let t = t.as_ref().unwrap();
        let single = guidance_trajectory(&passable, &clearance, start, *g, &TrajectoryConfig::default()).unwrap();
        assert!((single.cost - t.cost).abs() <= 1e-9 * t.cost, "goal {g:?}: A* {} vs Dijkstra {}", single.cost, t.cost);
        assert_eq!(*t.cells.last().unwrap(), *g);
    }
    // Path is 8-connected, starts and ends where asked, and avoids obstacles.
    assert_eq!((paper.cells[0], *paper.cells.last().unwrap()), (start, goal));
    for p in paper.cells.windows(2) {
        assert!(p[0].0.abs_diff(p[1].0) <= 1 && p[0].1.abs_diff(p[1].1) <= 1);
        assert!(!obstacles[p[1]]);
    }
}

#[test]
fn trajectory_errors_are_typed() {
    let mut obstacles = grid(20, 20, false);
    set_rect(&mut obstacles, 0..20, 10..11, true);
    let passable = obstacles.map(|&o| !o);
    let clearance = clearance_cells(&obstacles);
    let cfg = TrajectoryConfig::default();
    assert!(matches!(guidance_trajectory(&passable, &clearance, (5, 5), (5, 15), &cfg), Err(TrajectoryError::Unreachable { .. })));
    assert!(matches!(guidance_trajectory(&passable, &clearance, (5, 10), (5, 15), &cfg), Err(TrajectoryError::NotPassable { what: "start", .. })));
    assert!(matches!(guidance_trajectory(&passable, &clearance, (5, 5), (25, 5), &cfg), Err(TrajectoryError::NotPassable { what: "goal", .. })));
    let bad = TrajectoryConfig { penalty_weight: -1.0, ..cfg };
    assert!(matches!(guidance_trajectory(&passable, &clearance, (5, 5), (6, 6), &bad), Err(TrajectoryError::Config { field: "penalty_weight", .. })));
    let t = guidance_trajectory(&passable, &clearance, (5, 5), (5, 5), &cfg).unwrap();
    assert_eq!((t.cells, t.cost), (vec![(5, 5)], 0.0));
}

// ---------------------------------------------------------------- local planner

/// The centre of cell (row, col) in grid-world metres (x, y).
fn centre(row: usize, col: usize) -> [f64; 2] {
    [(col as f64 + 0.5) * CELL, (row as f64 + 0.5) * CELL]
}

fn goal_at(row: usize, col: usize) -> Grid<bool> {
    let mut g = grid(60, 60, false);
    g[(row, col)] = true;
    g
}

#[test]
fn planner_moves_toward_a_goal_ahead_and_turns_toward_others() {
    let obstacles = grid(60, 60, false);
    let plan = |goal: (usize, usize), heading: f64| {
        let mut p = LocalPlanner::new(LocalPlannerConfig::default()).unwrap();
        p.plan(&obstacles, &goal_at(goal.0, goal.1), centre(30, 30), heading).unwrap()
    };
    // Heading 0 = +col. Goal straight ahead: forward, short-term goal 5 cells ahead on the ring.
    let ahead = plan((30, 55), 0.0);
    assert_eq!(ahead.action, Action::Forward);
    assert_eq!(ahead.short_term_goal, (30, 35));
    assert!(ahead.heading_error_rad.abs() < 1e-12);
    // Goal behind: the error is about pi, a turn.
    let behind = plan((30, 3), 0.0);
    assert!(matches!(behind.action, Action::TurnLeft | Action::TurnRight), "{:?}", behind.action);
    assert!(behind.heading_error_rad.abs() > 3.0);
    // Facing +col in a top-down image (rows down), a goal at larger rows is on the right.
    assert_eq!(plan((55, 30), 0.0).action, Action::TurnRight);
    assert_eq!(plan((5, 30), 0.0).action, Action::TurnLeft);
    // Within half the turn angle (15 deg) of the heading: forward; the goal is 40 deg off: turn.
    assert_eq!(plan((55, 30), 80.0_f64.to_radians()).action, Action::Forward);
    assert_eq!(plan((55, 30), 50.0_f64.to_radians()).action, Action::TurnRight);
    // At the goal: stop.
    assert_eq!(plan((30, 33), 0.0).action, Action::Stop);
}

#[test]
fn planner_field_matches_the_fmm_module() {
    let mut obstacles = grid(60, 60, false);
    set_rect(&mut obstacles, 10..50, 40..42, true);
    let goal = goal_at(30, 55);
    let mut p = LocalPlanner::new(LocalPlannerConfig { march_until_agent: false, ..LocalPlannerConfig::default() }).unwrap();
    let step = p.plan(&obstacles, &goal, centre(30, 10), 0.0).unwrap();
    let reference = planner_distance_cells(&obstacles, &goal, PlannerFieldConfig::default()).unwrap();
    assert_eq!(step.distance_cells, reference);
    // The wall is in the way: the short-term goal leads around one of its ends, a turn.
    assert!(matches!(step.action, Action::TurnLeft | Action::TurnRight), "{:?}", step.action);
}

/// A gap the dilated map closes (5 cells, 25 cm, where a 3-cell dilation leaves none) cuts the
/// agent off from the goal. SemExp's planner then reads the agent as unreached and turns in
/// place for ever; with `relax_dilation_when_enclosed` the field comes from the thinnest
/// dilation that opens the gap (2 cells here: equal to the FMM module's field with that
/// dilation), and a point agent driven by the planner's actions walks through and stops at the
/// goal.
#[test]
fn planner_relaxes_the_dilation_when_a_gap_cuts_the_agent_off() {
    let mut obstacles = grid(60, 60, false);
    set_rect(&mut obstacles, 0..28, 30..32, true);
    set_rect(&mut obstacles, 33..60, 30..32, true);
    let goal = goal_at(30, 55);
    let whole = LocalPlannerConfig { march_until_agent: false, ..LocalPlannerConfig::default() };
    let relaxed = LocalPlanner::new(whole).unwrap().plan(&obstacles, &goal, centre(30, 10), 0.0).unwrap();
    let mut thinner = PlannerFieldConfig::default();
    for (dilation, connects) in [(3, false), (2, true)] {
        thinner.obstacle_dilation_cells = dilation;
        let field = planner_distance_cells(&obstacles, &goal, thinner).unwrap();
        let max = field.as_slice().iter().copied().fold(0.0, f64::max);
        assert_eq!(field[(30, 10)] < max, connects, "dilation {dilation}");
    }
    assert_eq!(relaxed.distance_cells, planner_distance_cells(&obstacles, &goal, thinner).unwrap());
    assert_eq!(relaxed.action, Action::Forward);
    let strict = LocalPlannerConfig { relax_dilation_when_enclosed: false, ..whole };
    let stuck = LocalPlanner::new(strict).unwrap().plan(&obstacles, &goal, centre(30, 10), 0.0).unwrap();
    assert_eq!(stuck.action, Action::TurnLeft, "the unrelaxed planner sees no way");
    assert_eq!(stuck.short_term_goal, (30, 10));

    // Closed loop (`drive`): the relaxed planner reaches the goal; the strict one never leaves.
    let walk = |config: LocalPlannerConfig| drive(config, &obstacles, &goal, centre(30, 10), 80).0;
    let stopped = walk(LocalPlannerConfig::default()).expect("the relaxed planner reaches the goal");
    let goal_m = centre(30, 55);
    assert!((stopped[0] - goal_m[0]).hypot(stopped[1] - goal_m[1]) < 0.8, "{stopped:?}");
    assert!(walk(LocalPlannerConfig { relax_dilation_when_enclosed: false, ..LocalPlannerConfig::default() }).is_none());

    // A wall with no gap: nothing to relax; an object target (widening) is unreachable.
    let mut closed = obstacles.clone();
    set_rect(&mut closed, 28..33, 30..32, true);
    let mut p = LocalPlanner::new(LocalPlannerConfig::default()).unwrap();
    assert_eq!(p.plan(&closed, &goal, centre(30, 10), 0.0).unwrap().action, Action::TurnLeft);
    assert!(matches!(p.plan_toward(&closed, &goal, centre(30, 10), 0.0, 18), Err(PlannerError::Unreachable { goal_dilation_cells: 18 })));
}

/// A point agent driven by the planner's actions: forward moves 0.25 m unless the segment
/// crosses an obstacle (a collision, counted), turns are 30 deg. Returns where it stopped (none:
/// not within `steps`), its turns and its collisions.
fn drive(config: LocalPlannerConfig, obstacles: &Grid<bool>, goal: &Grid<bool>, start: [f64; 2], steps: usize) -> (Option<[f64; 2]>, usize, usize) {
    let (stop, turns, collisions, _) = drive_counted(config, obstacles, goal, start, steps);
    (stop, turns, collisions)
}

/// [`drive`], with the number of actions before the stop (or `steps`).
fn drive_counted(
    config: LocalPlannerConfig,
    obstacles: &Grid<bool>,
    goal: &Grid<bool>,
    start: [f64; 2],
    steps: usize,
) -> (Option<[f64; 2]>, usize, usize, usize) {
    let mut planner = LocalPlanner::new(config).unwrap();
    let (mut at, mut heading, mut turns, mut collisions) = (start, 0.0f64, 0, 0);
    for step in 0..steps {
        match planner.plan(obstacles, goal, at, heading).unwrap().action {
            Action::Stop => return (Some(at), turns, collisions, step),
            Action::TurnLeft => (heading, turns) = (heading - 30f64.to_radians(), turns + 1),
            Action::TurnRight => (heading, turns) = (heading + 30f64.to_radians(), turns + 1),
            Action::Forward => {
                let to = [at[0] + 0.25 * heading.cos(), at[1] + 0.25 * heading.sin()];
                let free = (0..=25).all(|i| {
                    let t = f64::from(i) / 25.0;
                    obstacles.cell_at_m([at[0] + t * (to[0] - at[0]), at[1] + t * (to[1] - at[1])]).is_some_and(|c| !obstacles[c])
                });
                if free {
                    at = to;
                } else {
                    collisions += 1;
                }
            }
            a => panic!("unexpected {a:?}"),
        }
    }
    (None, turns, collisions, steps)
}

/// A corridor 1 m wide from cell (20, 5) toward (51, 105), 17 deg off the headings the agent
/// can take (0 and 30 deg), walls elsewhere: (obstacles, goal grid at (51, 105), goal in m).
fn skewed_corridor() -> (Grid<bool>, Grid<bool>, [f64; 2]) {
    let mut obstacles = grid(120, 80, true);
    let (dr, dc) = (31.0f64, 100.0f64);
    let len = dr.hypot(dc);
    for r in 0..80 {
        for c in 0..120 {
            let (pr, pc) = (r as f64 - 20.0, c as f64 - 5.0);
            let (along, across) = ((pr * dr + pc * dc) / len, (pr * dc - pc * dr) / len);
            if across.abs() < 10.0 && (-8.0..len + 8.0).contains(&along) {
                obstacles[(r, c)] = false;
            }
        }
    }
    let mut goal = grid(120, 80, false);
    goal[(51, 105)] = true;
    (obstacles, goal, centre(51, 105))
}

/// A corridor 17 deg off the headings the agent can take (0 and 30 deg): SemExp's rule (forward
/// only within 15 deg, the default) turns along it; `forward_tolerance_deg = 30` keeps walking
/// while each step still lands nearer the goal, with at most half the turns, and stops at the
/// same goal. With an obstacle where the step would land it turns.
#[test]
fn planner_keeps_walking_within_the_forward_tolerance() {
    let (obstacles, goal, goal_m) = skewed_corridor();
    let semexp = LocalPlannerConfig::default();
    let tolerant = LocalPlannerConfig { forward_tolerance_deg: 30.0, ..semexp };
    let (strict_stop, strict_turns, _) = drive(semexp, &obstacles, &goal, centre(20, 5), 200);
    let (tolerant_stop, tolerant_turns, collisions) = drive(tolerant, &obstacles, &goal, centre(20, 5), 200);
    for stop in [strict_stop, tolerant_stop] {
        let stop = stop.expect("reaches the goal");
        assert!((stop[0] - goal_m[0]).hypot(stop[1] - goal_m[1]) < 0.8, "{stop:?}");
    }
    assert_eq!(collisions, 0);
    assert!(strict_turns >= 4 && tolerant_turns <= strict_turns / 2, "turns: SemExp {strict_turns}, tolerant {tolerant_turns}");

    // Heading 20 deg left of a goal straight along the row: forward in the open (SemExp's rule
    // turns right), a turn with an obstacle where the step would land.
    let heading = -20f64.to_radians();
    let plan = |obstacles: &Grid<bool>, config: LocalPlannerConfig| {
        LocalPlanner::new(config).unwrap().plan(obstacles, &goal_at(30, 55), centre(30, 30), heading).unwrap()
    };
    let open = grid(60, 60, false);
    let step = plan(&open, tolerant);
    assert!((step.heading_error_rad.to_degrees() - 20.0).abs() < 1e-9, "{}", step.heading_error_rad.to_degrees());
    assert_eq!(step.action, Action::Forward);
    assert_eq!(plan(&open, semexp).action, Action::TurnRight);
    // Undilated, so that the obstacle moves the landing cell only, not the short-term goal.
    let thin = LocalPlannerConfig { obstacle_dilation_cells: 0, ..tolerant };
    assert_eq!(plan(&open, thin).action, Action::Forward);
    let mut blocked = open.clone();
    set_rect(&mut blocked, 27..29, 35..36, true);
    let step = plan(&blocked, thin);
    // Still within the tolerance: the landing check, not the error, makes it turn.
    assert!(step.heading_error_rad.abs() > 15f64.to_radians() && step.heading_error_rad.abs() <= 30f64.to_radians(), "{}", step.heading_error_rad.to_degrees());
    assert!(matches!(step.action, Action::TurnLeft | Action::TurnRight), "{:?}", step.action);
}

/// `lookahead_steps`: the corridor 17 deg off the headings is walked with fewer turns than
/// SemExp's rule and no more steps in all, without a collision; an L-shaped corridor (a
/// corner the straight line to the goal cuts) is walked round its corner without one, and a
/// goal behind the agent is turned to.
#[test]
fn lookahead_walks_between_headings_without_zig_zag_or_collisions() {
    let (corridor, goal, goal_m) = skewed_corridor();
    let semexp = LocalPlannerConfig::default();
    let ahead = LocalPlannerConfig { lookahead_steps: 4, ..semexp };
    let (greedy_stop, greedy_turns, _, greedy_steps) = drive_counted(semexp, &corridor, &goal, centre(20, 5), 200);
    let (ahead_stop, ahead_turns, collisions, ahead_steps) = drive_counted(ahead, &corridor, &goal, centre(20, 5), 200);
    for stop in [greedy_stop, ahead_stop] {
        let stop = stop.expect("reaches the goal");
        assert!((stop[0] - goal_m[0]).hypot(stop[1] - goal_m[1]) < 0.8, "{stop:?}");
    }
    assert_eq!(collisions, 0);
    assert!(ahead_turns < greedy_turns && ahead_steps <= greedy_steps, "turns {greedy_turns} -> {ahead_turns}, steps {greedy_steps} -> {ahead_steps}");

    // An L: 1 m wide along row 15 from column 5 to 60, then down column 55-75 to row 70.
    let mut l_shape = grid(80, 80, true);
    set_rect(&mut l_shape, 5..25, 5..75, false);
    set_rect(&mut l_shape, 5..75, 55..75, false);
    let mut goal = grid(80, 80, false);
    goal[(68, 65)] = true;
    let (stop, _, collisions) = drive(ahead, &l_shape, &goal, centre(15, 10), 300);
    let stop = stop.expect("reaches the goal round the corner");
    let goal_m = centre(68, 65);
    assert!((stop[0] - goal_m[0]).hypot(stop[1] - goal_m[1]) < 0.8, "{stop:?}");
    assert_eq!(collisions, 0);

    // The goal straight behind (heading 0 = +x, goal at -x): a turn, not a step away.
    let open = grid(60, 60, false);
    let step = LocalPlanner::new(ahead).unwrap().plan(&open, &goal_at(30, 5), centre(30, 40), 0.0).unwrap();
    assert!(matches!(step.action, Action::TurnLeft | Action::TurnRight), "{:?}", step.action);
    // Facing it, forward.
    let step = LocalPlanner::new(ahead).unwrap().plan(&open, &goal_at(30, 5), centre(30, 40), std::f64::consts::PI).unwrap();
    assert_eq!(step.action, Action::Forward);
}

/// The marching box (obstacles, goal and agent grown by `fmm_margin_cells`) changes nothing
/// inside a closed room: the field there and the action equal the whole-map march, and outside
/// the box the field reads as unreachable (larger than anything reached).
#[test]
fn planner_box_march_equals_the_whole_map_inside_a_closed_room() {
    let mut obstacles = grid(300, 300, false);
    // A room with walls at rows/cols 100 and 160, an inner wall with a gap.
    set_rect(&mut obstacles, 100..161, 100..102, true);
    set_rect(&mut obstacles, 100..161, 159..161, true);
    set_rect(&mut obstacles, 100..102, 100..161, true);
    set_rect(&mut obstacles, 159..161, 100..161, true);
    set_rect(&mut obstacles, 102..145, 130..132, true);
    let mut goal = grid(300, 300, false);
    goal[(120, 150)] = true;
    let agent = centre(120, 110);
    let whole = LocalPlannerConfig { fmm_margin_cells: None, march_until_agent: false, ..LocalPlannerConfig::default() };
    let boxed = LocalPlannerConfig { fmm_margin_cells: Some(10), march_until_agent: false, ..LocalPlannerConfig::default() };
    let a = LocalPlanner::new(whole).unwrap().plan(&obstacles, &goal, agent, 0.3).unwrap();
    let b = LocalPlanner::new(boxed).unwrap().plan(&obstacles, &goal, agent, 0.3).unwrap();
    assert_eq!(a.action, b.action);
    assert_eq!(a.short_term_goal, b.short_term_goal);
    for r in 102..159 {
        for c in 102..159 {
            assert_eq!(a.distance_cells[(r, c)], b.distance_cells[(r, c)], "cell ({r}, {c})");
        }
    }
    // Unreachable cells (walls, and here everything outside the closed room) read as the
    // largest distance reached + 1, in both marches.
    let unreachable = |f: &Grid<f64>| f.as_slice().iter().copied().fold(0.0, f64::max);
    assert_eq!(b.distance_cells[(10, 10)], unreachable(&b.distance_cells), "outside the box reads as unreachable");
    assert_eq!(a.distance_cells[(10, 10)], unreachable(&a.distance_cells));
    assert_eq!(unreachable(&a.distance_cells), unreachable(&b.distance_cells));
}

/// Stopping the march at the agent's cell changes no decision: on random maps (walls with
/// gaps, blocks, random goals, agent cells and headings) the action, the short-term goal and the
/// heading error equal the whole-box march's, and so does the field wherever the whole march
/// is no farther from the goal than the agent.
#[test]
fn planner_march_stopped_at_the_agent_gives_the_same_actions() {
    let mut state = 2024_u64;
    let mut next = |n: usize| {
        state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        ((state >> 33) as usize) % n
    };
    let (mut moves, mut cut_short) = (0, 0);
    for case in 0..80 {
        let n = 90;
        let mut obstacles = grid(n, n, false);
        for _ in 0..next(4) {
            let (row, gap) = (10 + next(n - 20), 5 + next(n - 20));
            set_rect(&mut obstacles, row..row + 2, 0..gap, true);
            set_rect(&mut obstacles, row..row + 2, (gap + 12).min(n)..n, true);
        }
        for _ in 0..next(6) {
            let (r, c, hr, wc) = (next(n - 10), next(n - 10), 2 + next(8), 2 + next(8));
            set_rect(&mut obstacles, r..r + hr, c..c + wc, true);
        }
        let mut goal = grid(n, n, false);
        goal[(next(n), next(n))] = true;
        let agent = loop {
            let cell = (next(n), next(n));
            if !obstacles[cell] {
                break cell;
            }
        };
        let heading = next(360) as f64 * std::f64::consts::PI / 180.0;
        let plan = |until: bool| {
            LocalPlanner::new(LocalPlannerConfig { march_until_agent: until, ..LocalPlannerConfig::default() })
                .unwrap()
                .plan(&obstacles, &goal, centre(agent.0, agent.1), heading)
                .unwrap()
        };
        let (full, until) = (plan(false), plan(true));
        assert_eq!(full.action, until.action, "case {case}");
        assert_eq!(full.short_term_goal, until.short_term_goal, "case {case}");
        assert_eq!(full.heading_error_rad, until.heading_error_rad, "case {case}");
        let at_agent = full.distance_cells[agent];
        for (i, (&f, &u)) in full.distance_cells.as_slice().iter().zip(until.distance_cells.as_slice()).enumerate() {
            if f <= at_agent {
                assert_eq!(f, u, "case {case}, cell {:?}", full.distance_cells.row_col(i));
            }
        }
        moves += usize::from(full.action != Action::Stop);
        cut_short += usize::from(full.distance_cells.as_slice().iter().zip(until.distance_cells.as_slice()).any(|(f, u)| f != u));
    }
    assert!(moves >= 60 && cut_short >= 40, "{moves} of 80 cases move, {cut_short} stop the march early: too few to be a test");
}

/// A goal whose surroundings are all obstacles (a screen behind its stand): the agent cannot
/// reach the goal disk. Plain `plan` stops metres away (SemExp's rule, kept for frontiers);
/// `plan_toward` widens the disk to the first ring the agent can reach and approaches it to its
/// edge, or says the goal is unreachable.
#[test]
fn an_enclosed_goal_is_unreachable_and_plan_toward_approaches_the_nearest_ring() {
    let mut obstacles = grid(60, 60, false);
    // A 21 x 21 block (dilated by 3 cells: 13.5 cells from its centre to free space), the goal
    // at its centre: the 10-cell goal disk lies inside the dilated block.
    set_rect(&mut obstacles, 20..41, 36..57, true);
    let goal = goal_at(30, 46);
    // Without widening (what frontier goals get), SemExp's rule: everything unreached reads as
    // the largest distance reached + 1 = 1, below the 5-cell stop distance: a stop 1.5 m away.
    let mut p = LocalPlanner::new(LocalPlannerConfig::default()).unwrap();
    let step = p.plan(&obstacles, &goal, centre(30, 10), 0.0).unwrap();
    assert_eq!((step.action, step.distance_cells[(30, 10)]), (Action::Stop, 1.0));
    // Not enough widening: still unreachable, naming the largest disk tried.
    let mut p = LocalPlanner::new(LocalPlannerConfig::default()).unwrap();
    assert!(matches!(p.plan_toward(&obstacles, &goal, centre(30, 10), 0.0, 12).unwrap_err(), PlannerError::Unreachable { goal_dilation_cells: 12 }));
    // Widened to 14 cells (the first disk reaching free space): the agent heads for it.
    let mut p = LocalPlanner::new(LocalPlannerConfig::default()).unwrap();
    let step = p.plan_toward(&obstacles, &goal, centre(30, 10), 0.0, 18).unwrap();
    assert_eq!(step.action, Action::Forward, "goal straight ahead");
    assert_eq!(step.distance_cells[(30, 32)], 0.0, "cell (30, 32) lies 14 cells from the goal: inside the 14-cell disk");
    assert!(step.distance_cells[(30, 31)] > 0.0);
    // It stops only at the disk's edge (within one cell), not 5 cells short as for a plain goal.
    for (col, stops) in [(25, false), (30, false), (31, true)] {
        let mut p = LocalPlanner::new(LocalPlannerConfig::default()).unwrap();
        let step = p.plan_toward(&obstacles, &goal, centre(30, col), 0.0, 18).unwrap();
        assert_eq!(step.action == Action::Stop, stops, "agent at column {col}: {:?}", step.action);
    }
}

/// An object against a room's outer wall behind a long sideboard (the room side of its goal
/// disk under the dilated obstacles, the far side beyond the wall in space the map never saw,
/// which the planner treats as free): the disk alone leads out of the room's door and round the
/// house through the unknown; kept to the observed floor (`plan_toward_on`) it widens to the
/// nearest reachable ring in the room and the agent walks straight there.
#[test]
fn an_object_target_is_approached_on_observed_floor_not_round_the_house() {
    let mut obstacles = grid(60, 60, false);
    for (rows, cols) in [(4..5, 4..41), (45..46, 4..41), (4..46, 4..5), (4..46, 40..41)] {
        set_rect(&mut obstacles, rows, cols, true);
    }
    set_rect(&mut obstacles, 4..5, 8..21, false); // the door, in the top wall
    set_rect(&mut obstacles, 12..39, 28..40, true); // the sideboard, against the right wall
    let mut floor = grid(60, 60, false);
    set_rect(&mut floor, 5..45, 5..40, true);
    set_rect(&mut floor, 12..39, 28..40, false);
    let goal = goal_at(25, 37);
    let agent = centre(25, 12);
    let mut p = LocalPlanner::new(LocalPlannerConfig::default()).unwrap();
    let round = p.plan_toward(&obstacles, &goal, agent, 0.0, 18).unwrap();
    let mut p = LocalPlanner::new(LocalPlannerConfig::default()).unwrap();
    let seen = p.plan_toward_on(&obstacles, &goal, agent, 0.0, 18, Some(&floor)).unwrap();
    // The disk alone: the cells beyond the wall (7 cells from the object) are goal, reached by
    // the way out of the door (up: the agent turns left, to -row) and round.
    assert_eq!(round.distance_cells[(25, 45)], 0.0);
    assert!(round.distance_cells[(25, 12)] > 60.0, "{}", round.distance_cells[(25, 12)]);
    assert!(round.short_term_goal.0 < 25, "toward the door: {:?}", round.short_term_goal);
    // On observed floor: the disk widened to 12 cells, whose ring (column 25) borders the
    // free floor in front of the sideboard's dilation, is goal, the far side is not, and the
    // agent goes straight ahead, 12.5 cells.
    assert!(seen.distance_cells[(25, 45)] > 0.0);
    assert_eq!(seen.distance_cells[(25, 25)], 0.0);
    assert!(seen.distance_cells[(25, 24)] > 0.0);
    assert!((seen.distance_cells[(25, 12)] - 12.5).abs() < 1.0, "{}", seen.distance_cells[(25, 12)]);
    assert_eq!(seen.action, Action::Forward);
    // No observed floor in the disk at all: the disk is kept whole, as without the mask.
    let mut p = LocalPlanner::new(LocalPlannerConfig::default()).unwrap();
    let none = p.plan_toward_on(&obstacles, &goal, agent, 0.0, 18, Some(&grid(60, 60, false))).unwrap();
    assert_eq!(none.distance_cells.as_slice(), round.distance_cells.as_slice());
}

#[test]
fn planner_marks_cells_ahead_after_a_failed_forward_step() {
    let obstacles = grid(60, 60, false);
    let goal = goal_at(30, 55);
    let mut p = LocalPlanner::new(LocalPlannerConfig::default()).unwrap();
    assert_eq!(p.plan(&obstacles, &goal, centre(30, 30), 0.0).unwrap().action, Action::Forward);
    // The agent did not move: a collision. First collision without motion: band width 1 + 2 = 3,
    // rows 29..=31, 2 cells deep starting 4 cells ahead: columns 34 and 35.
    let step = p.plan(&obstacles, &goal, centre(30, 30), 0.0).unwrap();
    assert!(step.collision_marked);
    let blocked = p.blocked().unwrap();
    let marked: Vec<_> = (0..60).flat_map(|r| (0..60).map(move |c| (r, c))).filter(|&rc| blocked[rc]).collect();
    assert_eq!(marked, vec![(29, 34), (29, 35), (30, 34), (30, 35), (31, 34), (31, 35)]);
    // The blocked band now lies across the straight way: the planner turns to go around.
    assert!(matches!(step.action, Action::TurnLeft | Action::TurnRight), "{:?}", step.action);
    // A forward step that moves 15 cm is no collision.
    let mut q = LocalPlanner::new(LocalPlannerConfig::default()).unwrap();
    q.plan(&obstacles, &goal, centre(30, 30), 0.0).unwrap();
    let moved = q.plan(&obstacles, &goal, centre(30, 33), 0.0).unwrap();
    assert!(!moved.collision_marked);
    assert!(q.blocked().unwrap().as_slice().iter().all(|&b| !b));
    // Turning is never a collision.
    let mut t = LocalPlanner::new(LocalPlannerConfig::default()).unwrap();
    assert_eq!(t.plan(&obstacles, &goal_at(30, 3), centre(30, 30), 0.0).unwrap().action, Action::TurnRight);
    assert!(!t.plan(&obstacles, &goal_at(30, 3), centre(30, 30), 0.5).unwrap().collision_marked);
}

#[test]
fn planner_errors_are_typed() {
    let bad = |c: LocalPlannerConfig| match LocalPlanner::new(c) {
        Err(PlannerError::Config { field, .. }) => field,
        other => panic!("expected a config error, got {other:?}"),
    };
    let d = LocalPlannerConfig::default();
    assert_eq!(bad(LocalPlannerConfig { turn_angle_deg: 0.0, ..d }), "turn_angle_deg");
    assert_eq!(bad(LocalPlannerConfig { step_ring_cells: 0.5, ..d }), "step_ring_cells");
    assert_eq!(bad(LocalPlannerConfig { collision_threshold_m: f64::NAN, ..d }), "collision_threshold_m");
    assert_eq!(bad(LocalPlannerConfig { collision_max_width_cells: 0, ..d }), "collision_max_width_cells");
    assert_eq!(bad(LocalPlannerConfig { goal_dilation_cells: usize::MAX, ..d }), "goal_dilation_cells");
    assert_eq!(bad(LocalPlannerConfig { step_ring_cells: 1e12, ..d }), "step_ring_cells");
    let obstacles = grid(60, 60, false);
    let mut p = LocalPlanner::new(d).unwrap();
    assert!(matches!(p.plan(&obstacles, &goal_at(1, 1), [-1.0, 0.5], 0.0), Err(PlannerError::AgentOutside { .. })));
    assert!(matches!(p.plan(&obstacles, &grid(60, 60, false), centre(3, 3), 0.0), Err(PlannerError::NoGoal)));
    assert!(matches!(p.plan(&obstacles, &goal_at(1, 1), centre(3, 3), f64::INFINITY), Err(PlannerError::BadHeading(_))));
    assert!(matches!(p.plan(&obstacles, &grid(5, 5, true), centre(3, 3), 0.0), Err(PlannerError::Grid(_))));
}
