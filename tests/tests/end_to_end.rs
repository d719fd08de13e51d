//! Across the crates: a headless episode (`gsnav run --record`) writes a recording, the replay
//! service rebuilds a planning step from it and reproduces it bit for bit, and the viewer
//! harness opens the same file and shows that step with the same inputs, map and answer.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use clap::Parser;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use gsnav_app::view::ViewerApp;
use gsnav_core::replay::{self, ReplayEdits};
use gsnav_panels::time::TimeCommand;
use std::time::{Duration, Instant};

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    run: gsnav_app::run_cmd::RunArgs,
}

#[test]
fn a_headless_episode_replays_and_the_viewer_shows_the_same_step() {
    let dir = std::env::temp_dir().join(format!("gsnav_e2e_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rec_path = dir.join("episode.mcap");
    let out = dir.join("episode.png");
    let args = Cli::parse_from([
        "run",
        "--house",
        "1",
        "--target",
        "chair",
        "--size",
        "96x72",
        "--max-steps",
        "40",
        "--record",
        rec_path.to_str().unwrap(),
        "--record-images",
        "all",
        "--out",
        out.to_str().unwrap(),
    ])
    .run;
    gsnav_app::run_cmd::run(&args).expect("the headless episode runs");

    // The replay service rebuilds the first planning step from the file, bit for bit.
    let rec = gsnav_recordings::Recording::open(&rec_path).unwrap();
    let t = *rec.planning_steps().first().expect("a planning step in 40 steps");
    let step = rec.planning_step(t).unwrap();
    let out = replay::replay(&step, &ReplayEdits::default()).unwrap();
    let r = replay::reproduction(&step, &out);
    assert!(r.exact(), "the replay reproduces step {t}: {r:?}");

    // The viewer opens the same file and shows that step.
    let ctx = egui::Context::default();
    let mut app = ViewerApp::new(&ctx);
    app.services.open(&rec_path);
    let mut h = Harness::builder().with_size(egui::vec2(1280.0, 800.0)).build_ui_state(|ui, app: &mut ViewerApp| app.frame_ui(ui), app);
    let start = Instant::now();
    while h.state().viewer.store.is_empty() {
        assert!(start.elapsed() < Duration::from_mins(1), "the viewer did not open the file: {:?}", h.state().viewer.messages);
        h.step();
        std::thread::sleep(Duration::from_millis(10));
    }
    h.state_mut().viewer.time.push(TimeCommand::Seek(t));
    h.run_steps(3);
    assert_eq!(h.state().viewer.time.step(), t);
    h.get_by_label(&format!("planning step {t}"));
    let shown = h.state_mut().viewer.recorded_step(t).unwrap();
    assert_eq!(shown.inputs, step.inputs, "the same planning inputs");
    assert_eq!(shown.map.means, step.map.means, "the same map at step {t}");
    assert_eq!(shown.answer, step.answer, "the same answer");
    assert_eq!(h.state().viewer.chosen_frontier(), step.answer.as_ref().and_then(|a| a.chosen_frontier));
    std::fs::remove_dir_all(&dir).ok();
}
