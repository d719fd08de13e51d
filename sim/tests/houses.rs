//! Procedural houses: real-home priors and the prior-breaking share, instance bookkeeping, and
//! that furniture never cuts a room off.

mod common;

use gsnav_sim::nav::{Collider, NavGrid};
use gsnav_sim::scene::{RoomKind, Scene};
use gsnav_sim::{HouseConfig, generate_house};

#[allow(clippy::unwrap_used)] // test helper
fn room_of(scene: &Scene, category: &str) -> Vec<(RoomKind, bool)> {
    scene
        .objects_of(category)
        .map(|i| {
            let c = i.aabb.centre();
            let r = scene.room_at([c.x, c.z]).map(|r| scene.rooms[r].kind).unwrap();
            (r, i.breaks_prior)
        })
        .collect()
}

#[test]
fn goal_objects_follow_priors_unless_told_to_break_them() {
    let keep = HouseConfig { prior_break_share: 0.0, ..HouseConfig::default() };
    let (mut beds, mut toilets) = (0, 0);
    for seed in 0..20 {
        let s = generate_house(seed, &keep).unwrap();
        for (k, broke) in room_of(&s, "bed") {
            assert_eq!(k, RoomKind::Bedroom, "seed {seed}");
            assert!(!broke);
            beds += 1;
        }
        for (k, _) in room_of(&s, "toilet") {
            assert_eq!(k, RoomKind::Bathroom, "seed {seed}");
            toilets += 1;
        }
        for (k, _) in room_of(&s, "sofa") {
            assert!(matches!(k, RoomKind::LivingRoom | RoomKind::Office), "seed {seed}: sofa in {k:?}");
        }
        for (k, _) in room_of(&s, "tv_monitor") {
            assert!(matches!(k, RoomKind::LivingRoom | RoomKind::Bedroom), "seed {seed}: tv in {k:?}");
        }
        assert!(s.instances.iter().all(|i| !i.breaks_prior));
    }
    assert!(beds >= 20 && toilets >= 20, "{beds} beds, {toilets} toilets");
    let break_all = HouseConfig { prior_break_share: 1.0, ..HouseConfig::default() };
    let mut moved = 0;
    for seed in 0..20 {
        let s = generate_house(seed, &break_all).unwrap();
        for (k, broke) in room_of(&s, "bed") {
            assert_ne!(k, RoomKind::Bedroom, "seed {seed}");
            assert!(broke);
            moved += 1;
        }
        for (k, _) in room_of(&s, "toilet") {
            assert_ne!(k, RoomKind::Bathroom, "seed {seed}");
        }
    }
    assert!(moved > 5, "{moved} beds placed against the prior");
}

#[test]
fn instances_are_unique_and_boxes_hold_their_triangles() {
    for seed in 0..10 {
        let s = generate_house(seed, &HouseConfig::default()).unwrap();
        let mut ids: Vec<u32> = s.instances.iter().map(|i| i.id).collect();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), s.instances.len());
        for t in 0..s.mesh.triangles.len() {
            let id = s.mesh.tri_instance[t];
            let inst = s.instance(id).unwrap();
            for p in s.mesh.corners(t) {
                assert!(inst.aabb.distance_to(&p) < 1e-4, "seed {seed}: triangle {t} of {} outside its box", inst.category);
            }
        }
        for cat in ["bed", "chair", "sofa", "toilet", "tv_monitor", "plant", "table", "cabinet", "sink", "shelf"] {
            let _ = s.objects_of(cat).count();
        }
        assert!(s.objects_of("chair").count() >= 1, "seed {seed}");
    }
}

#[test]
fn every_room_stays_reachable() {
    for seed in 0..20 {
        let s = generate_house(seed, &HouseConfig::default()).unwrap();
        let c = Collider::from_scene(&s);
        let g = NavGrid::build(&c, 0.18, 0.05);
        let island = g.largest_island().unwrap();
        for (ri, room) in s.rooms.iter().enumerate() {
            let reachable = (0..g.navigable.len()).filter(|&k| g.island[k] == island && s.room_at(g.centre(k)) == Some(ri)).count();
            let area = reachable as f32 * 0.0025;
            assert!(area > 1.0, "seed {seed}: only {area:.2} m^2 of the {} reachable", room.kind.name());
        }
    }
}

/// Large houses: 8-10 rooms, every one reachable, a longer hallway than any standard house, a
/// scene id that names the size and round-trips; standard ids are unchanged.
#[test]
fn large_houses_have_more_rooms_and_name_their_size() {
    use gsnav_sim::house::{HouseSize, generate_sized_house, house_from_scene_id, house_of_scene_id, house_seed_from_scene_id};
    let extent_x = |s: &Scene| s.rooms.iter().map(|r| r.rect.max[0]).fold(0.0_f32, f32::max) - s.rooms.iter().map(|r| r.rect.min[0]).fold(f32::MAX, f32::min);
    let longest_standard = (0..10).map(|seed| extent_x(&generate_house(seed, &HouseConfig::default()).unwrap())).fold(0.0_f32, f32::max);
    for seed in [3, 41, 900] {
        let s = generate_sized_house(seed, HouseSize::Large).unwrap();
        let rooms = s.rooms.iter().filter(|r| r.kind != RoomKind::Hallway).count();
        assert!((8..=10).contains(&rooms), "seed {seed}: {rooms} rooms");
        assert_eq!(s.name, format!("gsnav/house_large_{seed:08}.house"));
        assert_eq!(house_from_scene_id(&s.name), Some((HouseSize::Large, seed)));
        assert_eq!(house_seed_from_scene_id(&s.name), None, "a large id is not a standard house");
        assert_eq!(house_of_scene_id(&s.name).unwrap().unwrap().mesh.triangles.len(), s.mesh.triangles.len());
        assert!(extent_x(&s) > longest_standard * 1.2, "seed {seed}: {} m long, standard houses up to {longest_standard} m", extent_x(&s));
        let c = Collider::from_scene(&s);
        let g = NavGrid::build(&c, 0.18, 0.05);
        let island = g.largest_island().unwrap();
        for (ri, room) in s.rooms.iter().enumerate() {
            assert!(
                (0..g.navigable.len()).any(|k| g.island[k] == island && s.room_at(g.centre(k)) == Some(ri)),
                "seed {seed}: {} unreachable",
                room.kind.name()
            );
        }
    }
    let standard = generate_sized_house(7, HouseSize::Standard).unwrap();
    assert_eq!(standard.name, generate_house(7, &HouseConfig::default()).unwrap().name);
    assert_eq!(house_from_scene_id("gsnav/house_00000007.house"), Some((HouseSize::Standard, 7)));
    assert_eq!(house_from_scene_id("gsnav/house_big_7.house"), None);
    assert_eq!("large".parse::<HouseSize>(), Ok(HouseSize::Large));
    assert!("huge".parse::<HouseSize>().unwrap_err().0.contains("standard, large"));
}

#[test]
fn invalid_house_configs_are_rejected_with_the_field_named() {
    let cases = [
        (HouseConfig { room_width_m: (5.0, 3.0), ..HouseConfig::default() }, "room_width_m"),
        (HouseConfig { prior_break_share: 1.5, ..HouseConfig::default() }, "prior_break_share"),
        (HouseConfig { rooms_per_side: (1, 3), ..HouseConfig::default() }, "rooms_per_side"),
        (HouseConfig { wall_height_m: f32::NAN, ..HouseConfig::default() }, "wall_height_m"),
        (HouseConfig { room_depth_m: (1.0, 2.0), ..HouseConfig::default() }, "deep"),
    ];
    for (cfg, field) in cases {
        let e = generate_house(0, &cfg).unwrap_err().to_string();
        assert!(e.contains(field), "{e}");
    }
    assert!(HouseConfig::default().validate().is_ok());
}
