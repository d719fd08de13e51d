//! Episodes, view points, datasets and metrics: Habitat's rules on gsnav houses, the real
//! ObjectNav files in shared/data, round trips, and an oracle run through the metrics.

mod common;

use gsnav_renderer::camera::PinholeCamera;
use gsnav_renderer::data::data_dir_or_skip;
use gsnav_sim::dataset::{ObjectNavDataset, load_split, read_dataset, write_dataset};
use gsnav_sim::env::{AgentState, world_from_camera, xyzw_to_yaw};
use gsnav_sim::episodes::{EpisodeConfig, SceneGoals, oracle_action, run_episode, sample_episodes};
use gsnav_sim::metrics::summarize;
use gsnav_sim::scene::Rect;
use nalgebra::Point3;
use std::collections::BTreeMap;

#[test]
fn sampled_episodes_follow_habitat_rules() {
    let env = common::house_env(7, 160, 120);
    let cfg = EpisodeConfig::default();
    let goals = SceneGoals::compute(&env, &cfg);
    assert!(goals.objects.len() >= 4, "categories present: {:?}", goals.objects.keys());
    let eps = sample_episodes(&env, &goals, 40, 3, &cfg);
    assert_eq!(eps.len(), 40);
    let mut near_straight = 0;
    for e in &eps {
        let p = [e.start_position[0], e.start_position[2]];
        assert!(env.grid.is_navigable(p));
        assert!((1.0..=30.0).contains(&e.geodesic_distance), "{}", e.geodesic_distance);
        // The stored geodesic distance is the distance to the nearest view point from the start.
        let d = goals.distance_to_goal(&env.grid, &e.object_category, p).unwrap();
        assert!((d - e.geodesic_distance).abs() < 1e-4);
        assert!(e.geodesic_distance >= e.euclidean_distance - 1e-4, "geodesic {} < euclidean {}", e.geodesic_distance, e.euclidean_distance);
        near_straight += usize::from(e.geodesic_distance / e.euclidean_distance < 1.05);
        let q = e.start_rotation;
        assert!((q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3] - 1.0).abs() < 1e-5 && q[0] == 0.0 && q[2] == 0.0);
        assert!(env.scene.instance(e.closest_goal_object_id).is_some_and(|i| i.category == e.object_category));
    }
    // The straight-episode rejection keeps only a minority of near-straight episodes.
    assert!(near_straight < eps.len() / 2, "{near_straight} of {} near-straight", eps.len());
}

#[test]
fn view_points_are_navigable_near_the_box_and_see_the_object_when_rendered() {
    let env = common::house_env(2, 160, 120);
    let cfg = EpisodeConfig::default();
    let goals = SceneGoals::compute(&env, &cfg);
    let (mut checked, mut seen) = (0u32, 0u32);
    for objs in goals.objects.values() {
        for o in objs {
            let foot = Rect::from_aabb(&o.aabb);
            for (k, v) in o.view_points.iter().enumerate() {
                let p = [v.position.x, v.position.z];
                assert!(env.grid.is_navigable(p));
                assert!(foot.distance_to(p) <= 1.0 + 1e-5);
                if k % 7 != 0 {
                    continue;
                }
                // Independent check with the rasteriser: the object shows in the semantic image
                // rendered from the view point at the sensor's full field of view.
                let s = AgentState { position: v.position, yaw_rad: v.yaw_rad, tilt_rad: 0.0 };
                let cam = PinholeCamera { world_from_camera: world_from_camera(&s, 0.88), intrinsics: env.sensor_cfg.intrinsics() };
                let f = env.render(&cam).unwrap();
                checked += 1;
                seen += u32::from(f.semantic.data.contains(&o.instance_id));
            }
        }
    }
    eprintln!("{seen} of {checked} sampled view points show their object when rendered");
    assert!(checked > 50);
    assert!(f64::from(seen) >= 0.97 * f64::from(checked), "{seen}/{checked}");
}

#[test]
fn gsnav_dataset_reloads_identically() {
    let mut d = ObjectNavDataset::new_hm3d();
    for seed in 10..12 {
        let env = common::house_env(seed, 64, 48);
        let cfg = EpisodeConfig::default();
        let goals = SceneGoals::compute(&env, &cfg);
        d.add_scene(&sample_episodes(&env, &goals, 6, seed, &cfg), &goals);
    }
    d.validate("memory").unwrap();
    for name in ["round.json.gz", "round.json"] {
        let p = common::temp_path(name);
        write_dataset(&p, &d).unwrap();
        let back = read_dataset(&p).unwrap();
        assert_eq!(back, d);
        // Rewriting gives the same bytes.
        let p2 = common::temp_path(&format!("again_{name}"));
        write_dataset(&p2, &back).unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), std::fs::read(&p2).unwrap());
    }
    assert_eq!(d.episodes.len(), 12);
    assert_eq!(d.category_to_task_category_id["tv_monitor"], 4);
    let e = &d.episodes[0];
    let goals = d.goals_of(e).unwrap();
    assert!(goals.iter().all(|g| g.object_category == e.object_category && !g.view_points.is_empty()));
}

/// The whole report a CLI prints for `e` (`{:#}` of anyhow: the message, then every `source()`).
fn report(e: &dyn std::error::Error) -> String {
    std::iter::successors(Some(e), |e| e.source()).map(ToString::to_string).collect::<Vec<_>>().join(": ")
}

#[test]
fn bad_dataset_files_give_one_clear_error_each() {
    let mut d = ObjectNavDataset::new_hm3d();
    let env = common::house_env(10, 64, 48);
    let cfg = EpisodeConfig::default();
    let goals = SceneGoals::compute(&env, &cfg);
    d.add_scene(&sample_episodes(&env, &goals, 4, 10, &cfg), &goals);
    let good = common::temp_path("bad_files_good.json.gz");
    write_dataset(&good, &d).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    // A gzip cut in half: the read error names the file and the cause, once.
    let cut = common::temp_path("bad_files_cut.json.gz");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let r = report(&read_dataset(&cut).unwrap_err());
    assert!(r.starts_with(&format!("cannot read {}: ", cut.display())), "{r}");
    assert_eq!(r.matches(&cut.display().to_string()).count(), 1, "{r}");
    let cause = r.rsplit(": ").next().unwrap().to_string();
    assert_eq!(r.matches(&cause).count(), 1, "the cause is printed twice: {r}");
    // Plain text that is not JSON.
    let text = common::temp_path("bad_files_text.json");
    std::fs::write(&text, "episodes: none\n").unwrap();
    let r = report(&read_dataset(&text).unwrap_err());
    assert!(r.contains("is not an ObjectNav v1 dataset") && r.contains("line 1"), "{r}");
    assert_eq!(r.matches("line 1").count(), 1, "{r}");
    // A missing file, and a write into a folder that does not exist: "write", not "read".
    let r = report(&read_dataset(std::path::Path::new("/nonexistent/episodes.json.gz")).unwrap_err());
    assert!(r.starts_with("cannot read /nonexistent/episodes.json.gz: "), "{r}");
    let r = report(&write_dataset(std::path::Path::new("/nonexistent/out.json.gz"), &d).unwrap_err());
    assert!(r.starts_with("cannot write /nonexistent/out.json.gz: "), "{r}");
    assert_eq!(r.matches("No such file").count(), 1, "{r}");
}

struct Expect {
    path: &'static str,
    episodes: usize,
    goal_keys: usize,
    goal_objects: usize,
    view_points: usize,
    categories: &'static [&'static str],
    task_ids: usize,
}

#[test]
fn real_objectnav_files_load_with_the_right_contents() {
    let Some(root) = data_dir_or_skip("real ObjectNav episode files") else { return };
    // Counts from the files themselves (python3 json + gzip, independently of this reader).
    let expect = [
        Expect {
            path: "objectnav/habitat-challenge_2020/objectgoal_mp3d/val_mini/val_mini.json.gz",
            episodes: 30,
            goal_keys: 8,
            goal_objects: 27,
            view_points: 5932,
            categories: &["bed", "cabinet", "chair", "counter", "plant", "seating", "table", "towel"],
            task_ids: 21,
        },
        Expect {
            path: "objectnav/habitat-challenge_2022/objectgoal_hm3d/val_mini/content/TEEsavR23oF.json.gz",
            episodes: 15,
            goal_keys: 5,
            goal_objects: 21,
            view_points: 4675,
            categories: &["bed", "chair", "plant", "sofa", "toilet"],
            task_ids: 6,
        },
        Expect {
            path: "objectnav/habitat-challenge_2022/objectgoal_hm3d/val_mini/content/wcojb4TFT35.json.gz",
            episodes: 15,
            goal_keys: 5,
            goal_objects: 19,
            view_points: 4976,
            categories: &["bed", "chair", "sofa", "toilet", "tv_monitor"],
            task_ids: 6,
        },
        Expect {
            path: "objectnav/habitat-challenge_2022/objectgoal_hm3d/val_mini/val_mini.json.gz",
            episodes: 0,
            goal_keys: 0,
            goal_objects: 0,
            view_points: 0,
            categories: &[],
            task_ids: 6,
        },
        Expect {
            path: "objectnav/habitat-challenge_2023/objectnav/hm3d/v2/val_mini/content/TEEsavR23oF.json.gz",
            episodes: 15,
            goal_keys: 6,
            goal_objects: 31,
            view_points: 6330,
            categories: &["bed", "chair", "plant", "sofa", "tv_monitor"],
            task_ids: 6,
        },
        Expect {
            path: "objectnav/habitat-challenge_2023/objectnav/hm3d/v2/val_mini/content/wcojb4TFT35.json.gz",
            episodes: 15,
            goal_keys: 6,
            goal_objects: 27,
            view_points: 6117,
            categories: &["bed", "chair", "plant", "sofa", "toilet", "tv_monitor"],
            task_ids: 6,
        },
        Expect {
            path: "objectnav/habitat-challenge_2023/objectnav/hm3d/v2/val_mini/val_mini.json.gz",
            episodes: 0,
            goal_keys: 0,
            goal_objects: 0,
            view_points: 0,
            categories: &[],
            task_ids: 6,
        },
        Expect {
            path: "objectnav/home-robot_mp3d_example/train/content/17DRP5sb8fy.json.gz",
            episodes: 50_000,
            goal_keys: 16,
            goal_objects: 66,
            view_points: 10_571,
            categories: &[
                "bed",
                "cabinet",
                "chair",
                "chest_of_drawers",
                "clothes",
                "counter",
                "cushion",
                "picture",
                "shower",
                "sink",
                "sofa",
                "stool",
                "table",
                "toilet",
                "towel",
                "tv_monitor",
            ],
            task_ids: 21,
        },
        Expect {
            path: "objectnav/home-robot_mp3d_example/train/train.json.gz",
            episodes: 0,
            goal_keys: 0,
            goal_objects: 0,
            view_points: 0,
            categories: &[],
            task_ids: 21,
        },
    ];
    // Every .json.gz under objectnav/ is covered.
    let mut found = Vec::new();
    let mut stack = vec![root.join("objectnav")];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.to_string_lossy().ends_with(".json.gz") {
                found.push(p.strip_prefix(&root).unwrap().to_string_lossy().into_owned());
            }
        }
    }
    found.sort();
    let mut listed: Vec<String> = expect.iter().map(|e| e.path.to_owned()).collect();
    listed.sort();
    assert_eq!(found, listed);
    for x in &expect {
        let d = read_dataset(&root.join(x.path)).unwrap();
        assert_eq!(d.episodes.len(), x.episodes, "{}", x.path);
        assert_eq!(d.goals_by_category.len(), x.goal_keys, "{}", x.path);
        assert_eq!(d.goals_by_category.values().map(Vec::len).sum::<usize>(), x.goal_objects, "{}", x.path);
        assert_eq!(d.goals_by_category.values().flatten().map(|g| g.view_points.len()).sum::<usize>(), x.view_points, "{}", x.path);
        let mut cats: Vec<&str> = d.episodes.iter().map(|e| e.object_category.as_str()).collect();
        cats.sort_unstable();
        cats.dedup();
        assert_eq!(cats, x.categories, "{}", x.path);
        assert_eq!(d.category_to_task_category_id.len(), x.task_ids, "{}", x.path);
        d.validate(x.path).unwrap();
        for e in &d.episodes {
            assert!((1.0..=30.0).contains(&e.info.geodesic_distance), "{}: {}", x.path, e.info.geodesic_distance);
            let yaw = xyzw_to_yaw(e.start_rotation);
            assert!(yaw.is_finite());
        }
    }
    // Field values of the first HM3D v1 goal (read off the file with python).
    let d = read_dataset(&root.join(expect[1].path)).unwrap();
    let bed = &d.goals_by_category["TEEsavR23oF.basis.glb_bed"][0];
    assert_eq!(bed.object_id, serde_json::json!(16));
    assert_eq!(bed.object_name.as_deref(), Some("bed_16"));
    assert_eq!(bed.position, [-0.11123, 4.2913, -7.6972]);
    assert_eq!(bed.view_points[0].agent_state.position, [-1.11982, 3.16338, -7.01944]);
    assert_eq!(bed.view_points[0].agent_state.rotation, [0.0, -0.47024, 0.0, 0.88254]);
    assert_eq!(bed.view_points[0].iou, 1.83422);
    let e0 = &d.episodes[0];
    assert_eq!((e0.episode_id.as_str(), e0.object_category.as_str()), ("39", "toilet"));
    assert_eq!(e0.start_position, [1.95021, 0.16338, -5.66802]);
    assert_eq!(e0.info.closest_goal_object_id, Some(serde_json::json!(51)));
    assert_eq!(d.category_to_task_category_id["sofa"], 5);
    // The split reader merges the top-level file with content/.
    let split = load_split(&root.join("objectnav/habitat-challenge_2022/objectgoal_hm3d/val_mini/val_mini.json.gz")).unwrap();
    assert_eq!(split.episodes.len(), 30);
    assert_eq!(split.goals_by_category.len(), 10);
    // MP3D's shortest paths survive a round trip of the real file.
    let mp3d = read_dataset(&root.join(expect[0].path)).unwrap();
    let p = common::temp_path("mp3d.json.gz");
    write_dataset(&p, &mp3d).unwrap();
    assert_eq!(read_dataset(&p).unwrap(), mp3d);
    assert!(mp3d.extra.contains_key("category_to_mp3d_category_id"));
}

#[test]
fn oracle_follower_succeeds_and_metrics_are_consistent() {
    let mut env = common::house_env(1, 32, 24);
    let cfg = EpisodeConfig::default();
    let goals = SceneGoals::compute(&env, &cfg);
    let eps = sample_episodes(&env, &goals, 20, 9, &cfg);
    let goals2 = goals.clone();
    let mut results = Vec::new();
    for e in &eps {
        let r = run_episode(&mut env, &goals, e, |env| oracle_action(env, &goals2, &e.object_category)).unwrap();
        // Nobody walks less than the geodesic distance (minus the success radius and the grid's corner quantisation).
        if r.success {
            assert!(r.path_length_m >= 0.98 * r.start_distance_m - 0.1, "{r:?}");
        }
        results.push(r);
    }
    let s = summarize(&results);
    eprintln!(
        "oracle on house 1: success {:.2}, SPL {:.3}, SoftSPL {:.3}, DTG {:.3} m",
        s.overall.success, s.overall.spl, s.overall.soft_spl, s.overall.distance_to_goal_m
    );
    for (c, m) in &s.per_category {
        eprintln!("  {c}: {} episodes, success {:.2}, SPL {:.3}", m.episodes, m.success, m.spl);
    }
    assert!(s.overall.success >= 0.9, "{:?}", s.overall);
    assert!(s.overall.spl > 0.6 && s.overall.spl <= 1.0);
    let by_cat: BTreeMap<_, _> = s.per_category.iter().map(|(k, v)| (k.clone(), v.episodes)).collect();
    assert_eq!(by_cat.values().sum::<usize>(), 20);
    // A policy that stops at once fails every episode and has zero SPL.
    let r = run_episode(&mut env, &goals, &eps[0], |_| gsnav_sim::Action::Stop).unwrap();
    assert!(!r.success && r.spl == 0.0 && r.called_stop && r.steps == 1);
    assert!((r.distance_to_goal_m - eps[0].geodesic_distance).abs() < 1e-3);
    let _ = Point3::<f32>::origin();
}

#[test]
fn goals_rebuilt_from_a_written_file_score_like_the_originals() {
    let env = common::house_env(13, 32, 24);
    let cfg = EpisodeConfig::default();
    let goals = SceneGoals::compute(&env, &cfg);
    let eps = sample_episodes(&env, &goals, 10, 1, &cfg);
    let mut d = ObjectNavDataset::new_hm3d();
    d.add_scene(&eps, &goals);
    let p = common::temp_path("rebuild.json.gz");
    write_dataset(&p, &d).unwrap();
    let back = read_dataset(&p).unwrap();
    assert_eq!(gsnav_sim::house::house_seed_from_scene_id(&back.episodes[0].scene_id), Some(13));
    let from_file = SceneGoals::from_dataset(&env, &back, &back.episodes[0].scene_id);
    // Only categories some episode uses are written; their fields are the same.
    for e in &back.episodes {
        let a = goals.fields.get(&e.object_category).unwrap();
        let b = from_file.fields.get(&e.object_category).unwrap();
        assert_eq!(a, b, "{}", e.object_category);
        let ep = gsnav_sim::episodes::Episode::from_record(e);
        let p = [ep.start_position[0], ep.start_position[2]];
        assert!((from_file.distance_to_goal(&env.grid, &ep.object_category, p).unwrap() - ep.geodesic_distance).abs() < 1e-4);
    }
}
