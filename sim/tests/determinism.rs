//! The same seed gives byte-identical houses, frames and episode files; different seeds differ.

mod common;

use gsnav_sim::dataset::{ObjectNavDataset, write_dataset};
use gsnav_sim::episodes::{EpisodeConfig, SceneGoals, sample_episodes};
use gsnav_sim::{HouseConfig, generate_house};

#[test]
fn same_seed_same_house_different_seed_different_house() {
    let a = generate_house(17, &HouseConfig::default()).unwrap();
    let b = generate_house(17, &HouseConfig::default()).unwrap();
    assert_eq!(a, b);
    let c = generate_house(18, &HouseConfig::default()).unwrap();
    assert_ne!(a.mesh.positions, c.mesh.positions);
    // A house has every required room type and goal objects.
    let kinds: Vec<_> = a.rooms.iter().map(|r| r.kind.name()).collect();
    for k in ["living_room", "kitchen", "bedroom", "bathroom", "hallway"] {
        assert!(kinds.contains(&k), "{kinds:?} lacks {k}");
    }
}

#[test]
fn frames_are_byte_identical() {
    let e1 = common::house_env(5, 320, 240);
    let e2 = common::house_env(5, 320, 240);
    for s in common::states(&e1, 5, 1) {
        let cam =
            gsnav_renderer::camera::PinholeCamera { world_from_camera: gsnav_sim::env::world_from_camera(&s, 0.88), intrinsics: e1.sensor_cfg.intrinsics() };
        let f1 = e1.render(&cam).unwrap();
        let f2 = e2.render(&cam).unwrap();
        assert_eq!(f1, f2);
        // And rendering again into the same buffers gives the same bytes.
        let mut f3 = e1.render(&cam).unwrap();
        e1.render_into(&cam, &mut f3).unwrap();
        assert_eq!(f1, f3);
    }
}

#[test]
fn episode_files_are_byte_identical() {
    let write = |name: &str| {
        let mut d = ObjectNavDataset::new_hm3d();
        for seed in 0..2 {
            let env = common::house_env(seed, 64, 48);
            let cfg = EpisodeConfig::default();
            let goals = SceneGoals::compute(&env, &cfg);
            let eps = sample_episodes(&env, &goals, 8, seed, &cfg);
            assert_eq!(eps.len(), 8);
            d.add_scene(&eps, &goals);
        }
        let p = common::temp_path(name);
        write_dataset(&p, &d).unwrap();
        std::fs::read(p).unwrap()
    };
    assert_eq!(write("a.json.gz"), write("b.json.gz"));
}

#[test]
fn frames_do_not_depend_on_the_thread_count() {
    let env = common::house_env(6, 320, 240);
    let s = common::states(&env, 3, 2);
    let render_all = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            s.iter()
                .map(|st| {
                    let cam = gsnav_renderer::camera::PinholeCamera {
                        world_from_camera: gsnav_sim::env::world_from_camera(st, 0.88),
                        intrinsics: env.sensor_cfg.intrinsics(),
                    };
                    env.render(&cam).unwrap()
                })
                .collect::<Vec<_>>()
        })
    };
    assert_eq!(render_all(1), render_all(3));
}

#[test]
fn goals_do_not_depend_on_the_thread_count() {
    let env = common::house_env(8, 16, 12);
    let cfg = EpisodeConfig::default();
    let in_pool = |threads: usize| rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(|| SceneGoals::compute(&env, &cfg));
    let (a, b) = (in_pool(1), in_pool(3));
    assert_eq!(a.objects, b.objects);
    assert_eq!(a.fields, b.fields);
    assert_eq!(a.nearest_object, b.nearest_object);
}
