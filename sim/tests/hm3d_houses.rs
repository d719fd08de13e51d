//! The HM3D-like houses (`HouseSize::Hm3d`) and HM3D's start rules (`EpisodeConfig::hm3d`):
//! nested rooms that are all reachable, many of them only through another room, and sampled
//! start distances that follow HM3D's measured deciles.

use gsnav_sim::episodes::{EpisodeConfig, HM3D_V1_GEODESIC_DECILES_M, SceneGoals, sample_episodes};
use gsnav_sim::house::{HouseSize, Layout, NestedPlan, generate_sized_house, house_from_scene_id, house_of_scene_id};
use gsnav_sim::nav::{Collider, NavGrid};
use gsnav_sim::scene::RoomKind;
use gsnav_sim::{AgentConfig, Env, HouseConfig, SensorConfig, generate_house};
use std::sync::Arc;

/// (rooms, rooms a hallway opens onto, rooms not reachable): rooms are not hallways; a room a
/// hallway opens onto has a navigable cell next to a navigable hallway cell; a reachable room
/// has floor on the grid's largest island.
#[allow(clippy::unwrap_used)] // test helper
fn rooms_on_a_hallway(seed: u64) -> (usize, usize, usize) {
    let s = generate_sized_house(seed, HouseSize::Hm3d).unwrap();
    let g = NavGrid::build(&Collider::from_scene(&s), 0.18, 0.05);
    let island = g.largest_island().unwrap();
    let room_of: Vec<Option<usize>> = (0..g.navigable.len()).map(|k| if g.island[k] == island { s.room_at(g.centre(k)) } else { None }).collect();
    let mut on_hall = vec![false; s.rooms.len()];
    for k in 0..g.navigable.len() {
        let Some(r) = room_of[k] else { continue };
        let (i, j) = (k % g.width, k / g.width);
        for (di, dj) in [(1i64, 0i64), (0, 1)] {
            let (ni, nj) = (i as i64 + di, j as i64 + dj);
            if ni as usize >= g.width || nj as usize >= g.height {
                continue;
            }
            let Some(o) = room_of[nj as usize * g.width + ni as usize] else { continue };
            if s.rooms[o].kind == RoomKind::Hallway && s.rooms[r].kind != RoomKind::Hallway {
                on_hall[r] = true;
            }
            if s.rooms[r].kind == RoomKind::Hallway && s.rooms[o].kind != RoomKind::Hallway {
                on_hall[o] = true;
            }
        }
    }
    let unreachable = (0..s.rooms.len()).filter(|ri| !room_of.contains(&Some(*ri))).count();
    let rooms: Vec<usize> = (0..s.rooms.len()).filter(|&r| s.rooms[r].kind != RoomKind::Hallway).collect();
    (rooms.len(), rooms.iter().filter(|&&r| on_hall[r]).count(), unreachable)
}

#[test]
fn hm3d_houses_nest_rooms_behind_rooms_and_reach_every_one() {
    let (mut rooms, mut on_hall, mut cut_off) = (0, 0, 0);
    for seed in 0..12 {
        let (n, h, u) = rooms_on_a_hallway(seed);
        assert!((12..=26).contains(&n), "house {seed}: {n} rooms");
        assert_eq!(u, 0, "house {seed}: {u} rooms (or hallways) cannot be entered");
        rooms += n;
        on_hall += h;
        cut_off += u;
    }
    assert_eq!(cut_off, 0);
    let behind = 1.0 - on_hall as f64 / rooms as f64;
    // The corridor houses open every room onto the hallway; here a real share opens only onto
    // other rooms.
    assert!(behind > 0.15, "{on_hall} of {rooms} rooms open onto a hallway");
    let s = generate_sized_house(5, HouseSize::Hm3d).unwrap();
    assert_eq!(s.name, "gsnav/house_hm3d_00000005.house");
    assert_eq!(house_from_scene_id(&s.name), Some((HouseSize::Hm3d, 5)));
    assert_eq!(house_of_scene_id(&s.name).unwrap().unwrap().mesh.triangles.len(), s.mesh.triangles.len());
    assert_eq!("hm3d".parse::<HouseSize>(), Ok(HouseSize::Hm3d));
    let clutter = ["box", "stool", "lamp", "basket"];
    assert!(s.instances.iter().any(|i| clutter.contains(&i.category.as_str())), "no clutter in house 5");
}

#[test]
fn invalid_nested_plans_are_rejected_with_the_field_named() {
    let nested = |plan: NestedPlan| HouseConfig { layout: Layout::Nested(plan), ..HouseSize::Hm3d.config() };
    let cases = [
        (nested(NestedPlan { footprint_m: ((15.0, 11.0), (9.0, 12.0)), ..NestedPlan::default() }), "footprint width"),
        (nested(NestedPlan { room_area_m2: (f32::NAN, 10.0), ..NestedPlan::default() }), "room_area_m2"),
        (nested(NestedPlan { min_room_side_m: 1.0, ..NestedPlan::default() }), "min_room_side_m"),
        (nested(NestedPlan { branch_probability: 2.0, ..NestedPlan::default() }), "branch_probability"),
        (HouseConfig { clutter_per_room: (3, 1), ..HouseSize::Hm3d.config() }, "clutter_per_room"),
    ];
    for (cfg, field) in cases {
        let e = generate_house(0, &cfg).unwrap_err().to_string();
        assert!(e.contains(field), "{e}");
    }
}

/// The target CDF: linear between HM3D's deciles.
fn hm3d_cdf(d: f32) -> f32 {
    let q = HM3D_V1_GEODESIC_DECILES_M;
    if d <= q[0] {
        return 0.0;
    }
    for i in 0..q.len() - 1 {
        if d <= q[i + 1] {
            return (i as f32 + (d - q[i]) / (q[i + 1] - q[i])) / (q.len() - 1) as f32;
        }
    }
    1.0
}

#[test]
fn hm3d_starts_follow_hm3d_start_distances_under_habitat_rules() {
    let cfg = EpisodeConfig::hm3d();
    let mut distances = Vec::new();
    let mut categories = std::collections::BTreeMap::<String, usize>::new();
    for seed in 0..6 {
        let scene = Arc::new(generate_sized_house(seed, HouseSize::Hm3d).unwrap());
        let env = Env::new(scene, AgentConfig::default(), SensorConfig::default()).unwrap();
        let goals = SceneGoals::compute(&env, &cfg);
        for e in sample_episodes(&env, &goals, 25, seed, &cfg) {
            let p = [e.start_position[0], e.start_position[2]];
            let field = goals.distance_to_goal(&env.grid, &e.object_category, p).unwrap();
            assert!((field - e.geodesic_distance).abs() < 0.06, "the episode's distance is the field's at its start");
            assert!(e.geodesic_distance >= cfg.min_geodesic_m && e.geodesic_distance <= cfg.max_geodesic_m);
            assert!(e.geodesic_distance >= e.euclidean_distance * 0.999, "geodesic below Euclidean");
            distances.push(e.geodesic_distance);
            *categories.entry(e.object_category).or_default() += 1;
        }
    }
    assert!(distances.len() >= 140, "{} episodes", distances.len());
    // Kolmogorov-Smirnov distance to HM3D's distribution; 150 draws of it stay below 0.11 at 95 %,
    // and the houses cut its long tail a little.
    distances.sort_by(f32::total_cmp);
    let n = distances.len() as f32;
    let ks = distances.iter().enumerate().map(|(i, d)| (hm3d_cdf(*d) - i as f32 / n).abs().max((hm3d_cdf(*d) - (i + 1) as f32 / n).abs())).fold(0.0, f32::max);
    assert!(ks < 0.15, "KS distance {ks} to HM3D's start distances");
    // Uniform starts over the same houses are further from it.
    let plain = EpisodeConfig::default();
    let mut uniform = Vec::new();
    for seed in 0..6 {
        let scene = Arc::new(generate_sized_house(seed, HouseSize::Hm3d).unwrap());
        let env = Env::new(scene, AgentConfig::default(), SensorConfig::default()).unwrap();
        let goals = SceneGoals::compute(&env, &plain);
        uniform.extend(sample_episodes(&env, &goals, 25, seed, &plain).into_iter().map(|e| e.geodesic_distance));
    }
    uniform.sort_by(f32::total_cmp);
    let m = uniform.len() as f32;
    let ks_uniform =
        uniform.iter().enumerate().map(|(i, d)| (hm3d_cdf(*d) - i as f32 / m).abs().max((hm3d_cdf(*d) - (i + 1) as f32 / m).abs())).fold(0.0, f32::max);
    assert!(ks < ks_uniform, "HM3D starts {ks} vs uniform starts {ks_uniform}");
    // Chairs are among HM3D v1's most frequent goals (7 of 30 episodes), sofas its rarest (3).
    assert!(categories.get("chair").copied().unwrap_or(0) > categories.get("sofa").copied().unwrap_or(0), "{categories:?}");
}
