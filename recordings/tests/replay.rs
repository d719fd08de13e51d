//! The planning-step replay service on recordings: without edits it reproduces every planning
//! step of the samples exactly (FPVs bit for bit, the composite X, the prompt, the recorded
//! answer of the offline planner and of the mock VLM); each edit changes what it should and
//! nothing else; bad edits get clear errors.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use gsnav_core::policy::Planner;
use gsnav_core::replay::{self, Comparison, FrontierEdit, GazeEdit, ReplayEdits, ReplayError};
use gsnav_recordings::Recording;
use std::path::PathBuf;

fn sample(name: &str) -> Recording {
    Recording::open(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("samples").join(name)).unwrap()
}

fn mock_planner(port: u16) -> gsnav_core::policy::VlmPlanner {
    let mut vlm = gsnav_core::policy::VlmPreset::Vllm.config();
    vlm.base_url = format!("http://127.0.0.1:{port}/v1");
    vlm.model = "mock".into();
    vlm.api_key_env = None;
    vlm.api_key_required = false;
    vlm.timeout = std::time::Duration::from_secs(5);
    gsnav_core::policy::VlmPlanner::from_env(vlm).unwrap()
}

#[test]
fn a_replay_without_edits_reproduces_every_planning_step_of_the_samples() {
    let mock = common::MockVlm::start();
    let mut steps = 0;
    for name in ["house1_chair_success.mcap", "house4_toilet_noisy.mcap", "house2_bed_vlm_mock.mcap"] {
        let rec = sample(name);
        for t in rec.planning_steps() {
            let step = rec.planning_step(t).unwrap();
            let out = replay::replay(&step, &ReplayEdits::default()).unwrap();
            let r = replay::reproduction(&step, &out);
            assert!(r.exact() && r.fpvs_recorded > 0 && r.composite_equal == Some(true) && r.prompt_equal == Some(true), "{name} step {t}: {r:?}");
            let recorded = step.answer.as_ref().unwrap();
            let mut planner: Box<dyn Planner> = if recorded.planner.starts_with("vlm") {
                let Some(m) = &mock else { continue };
                Box::new(mock_planner(m.port))
            } else {
                Box::new(gsnav_core::policy::baselines::PriorPlanner::default())
            };
            let again = replay::ask(planner.as_mut(), &out.query, 1, &mut replay::Control::default()).unwrap().remove(0).answer;
            assert_eq!(again.chosen_frontier, recorded.chosen_frontier, "{name} step {t}");
            assert_eq!((&again.reasoning, &again.per_frontier), (&recorded.reasoning, &recorded.per_frontier), "{name} step {t}");
            let c = Comparison::new("recorded", recorded, None, "replayed", &again, Some(1.0));
            assert!(c.differences.is_empty(), "{name} step {t}: {:?}", c.differences);
            steps += 1;
        }
    }
    assert!(steps >= 4, "{steps} planning steps replayed");
}

/// A black unobserved colour changes exactly the unobserved pixels of every FPV (the viewpoints
/// stay); a moved gaze point moves that frontier's red dot and its optimised viewpoint and
/// leaves the other frontiers bit for bit.
#[test]
fn each_edit_changes_what_it_should_and_nothing_else() {
    let rec = sample("house1_chair_success.mcap");
    let t = rec.planning_steps()[0];
    let step = rec.planning_step(t).unwrap();
    let base = replay::replay(&step, &ReplayEdits::default()).unwrap();
    let black = replay::replay(&step, &ReplayEdits { unobserved_colour: Some(Some([0, 0, 0])), ..ReplayEdits::default() }).unwrap();
    let below = step.inputs.settings.annotation.unobserved_below;
    let mut changed = 0;
    for (a, b) in base.views.iter().zip(&black.views) {
        assert_eq!(a.viewpoint, b.viewpoint);
        let (fa, fb, render) = (a.fpv.as_ref().unwrap(), b.fpv.as_ref().unwrap(), a.render.as_ref().unwrap());
        for (i, (pa, pb)) in fa.data.iter().zip(&fb.data).enumerate() {
            if pa != pb {
                assert!(render.opacity[i] < below && *pb == [0, 0, 0], "frontier {} pixel {i}: changed but observed", a.frontier_id);
                changed += 1;
            } else if render.opacity[i] < below {
                // Unchanged unobserved pixels are under the gaze dot (drawn over the colour).
                assert!(
                    *pa != step.inputs.settings.annotation.unobserved_colour.unwrap(),
                    "frontier {} pixel {i}: unobserved but not repainted",
                    a.frontier_id
                );
            }
        }
    }
    assert!(changed > 0);
    assert_ne!(base.composite, black.composite);
    assert_eq!(base.prompt, black.prompt);

    let moved = base.views[0].frontier_id;
    let target = step.inputs.frontiers.iter().find(|f| f.frontier_id == moved).unwrap().xz_m;
    let edits = ReplayEdits {
        frontiers: [(moved, FrontierEdit { gaze: Some(GazeEdit::World { xz_m: [target[0] + 1.0, target[1] - 0.5] }), ..FrontierEdit::default() })].into(),
        ..ReplayEdits::default()
    };
    let gazed = replay::replay(&step, &edits).unwrap();
    for (a, b) in base.views.iter().zip(&gazed.views) {
        if a.frontier_id == moved {
            assert_ne!(a.gaze_px, b.gaze_px, "the red dot moved");
            assert_ne!(
                a.viewpoint.as_ref().unwrap().world_from_camera,
                b.viewpoint.as_ref().unwrap().world_from_camera,
                "the viewpoint was optimised toward the new point"
            );
        } else {
            assert!(a.fpv == b.fpv && a.viewpoint == b.viewpoint, "frontier {} changed", a.frontier_id);
        }
    }
    // A pixel of the FPV: the surface seen there becomes the gaze target.
    let view = &base.views[0];
    let render = view.render.as_ref().unwrap();
    let (w, _) = (render.width as usize, render.height);
    let px = render.opacity.iter().position(|&a| a > 0.9).unwrap();
    let edits = ReplayEdits {
        frontiers: [(moved, FrontierEdit { gaze: Some(GazeEdit::Pixel { u: (px % w) as f32, v: (px / w) as f32 }), ..FrontierEdit::default() })].into(),
        ..ReplayEdits::default()
    };
    let inputs = replay::edited_inputs(&step, &edits).unwrap();
    let f = inputs.frontiers.iter().find(|f| f.frontier_id == moved).unwrap();
    assert!(f.gaze_xz_m.is_some_and(|g| g != f.xz_m));
    // Fewer optimiser iterations: that frontier keeps that many (plus the start).
    let edits = ReplayEdits { frontiers: [(moved, FrontierEdit { iterations: Some(3), ..FrontierEdit::default() })].into(), ..ReplayEdits::default() };
    let few = replay::replay(&step, &edits).unwrap();
    let its = few.views.iter().find(|v| v.frontier_id == moved).unwrap().viewpoint.as_ref().unwrap().iterations.len();
    assert!(its <= 4, "{its} iterations kept");
}

/// A prompt edit changes the prompt and, against the mock VLM (its rule reads the prompt),
/// the answer; the comparison names the difference.
#[test]
fn a_prompt_edit_changes_the_answer_and_the_comparison_says_so() {
    let Some(mock) = common::MockVlm::start() else { return };
    let rec = sample("house2_bed_vlm_mock.mcap");
    let t = *rec.planning_steps().iter().find(|&&t| rec.planning_step(t).unwrap().inputs.frontiers.len() >= 2).expect("a step with two frontiers");
    let step = rec.planning_step(t).unwrap();
    let template = step.inputs.settings.planner_prompt.clone().unwrap();
    let edited = gsnav_core::navigator::seam::PromptText { name: "edited".into(), text: format!("{}\nPrefer the lowest id when in doubt.\n", template.text) };
    let out = replay::replay(&step, &ReplayEdits { prompt: Some(edited), ..ReplayEdits::default() }).unwrap();
    assert_ne!(out.prompt, step.prompt.clone().unwrap());
    let mut vlm = mock_planner(mock.port);
    let answers = replay::ask(&mut vlm, &out.query, 3, &mut replay::Control::default()).unwrap();
    let recorded = step.answer.as_ref().unwrap();
    let c = Comparison::new("recorded", recorded, None, "edited prompt", &answers[0].answer, Some(answers[0].latency_ms));
    assert_ne!(c.a_chosen, c.b_chosen);
    assert!(c.differences.iter().any(|d| d.starts_with("the choice:")), "{:?}", c.differences);
    assert!(c.markdown().contains("| chosen frontier |"));
    let d = replay::choice_distribution(&answers.iter().map(|a| a.answer.clone()).collect::<Vec<_>>());
    assert_eq!(d.values().sum::<usize>(), 3);
}

/// Progress comes per frontier, then the composition; a cancel stops the replay with nothing.
#[test]
fn a_replay_reports_progress_and_can_be_cancelled() {
    let rec = sample("house1_chair_success.mcap");
    let step = rec.planning_step(rec.planning_steps()[0]).unwrap();
    let mut seen = Vec::new();
    let mut progress = |p: replay::Progress| seen.push(p);
    replay::replay_with(&step, &ReplayEdits::default(), &mut replay::Control { cancel: None, progress: Some(&mut progress) }).unwrap();
    let n = step.inputs.frontiers.len();
    assert_eq!(seen.first(), Some(&replay::Progress::Views { done: 0, of: n }));
    assert_eq!(seen.last(), Some(&replay::Progress::Composed));
    assert_eq!(seen.len(), n + 2);
    let cancel = std::sync::atomic::AtomicBool::new(false);
    let mut frontiers_done = 0;
    let mut stop_after_one = |p: replay::Progress| {
        if let replay::Progress::Views { done, .. } = p {
            frontiers_done = done;
            if done == 1 {
                cancel.store(true, std::sync::atomic::Ordering::Relaxed);
            }
        }
    };
    let err =
        replay::replay_with(&step, &ReplayEdits::default(), &mut replay::Control { cancel: Some(&cancel), progress: Some(&mut stop_after_one) }).unwrap_err();
    assert!(matches!(err, ReplayError::Cancelled) && frontiers_done == 1, "{err}");
}

#[test]
fn bad_edits_get_clear_errors() {
    let rec = sample("house1_chair_success.mcap");
    let err = rec.planning_step(2).unwrap_err().to_string();
    assert!(err.contains("not a planning step") && err.contains(&format!("{:?}", rec.planning_steps())), "{err}");
    let step = rec.planning_step(rec.planning_steps()[0]).unwrap();
    let edit = |id: usize, gaze: GazeEdit| ReplayEdits {
        frontiers: [(id, FrontierEdit { gaze: Some(gaze), ..FrontierEdit::default() })].into(),
        ..ReplayEdits::default()
    };
    let err = replay::replay(&step, &edit(99, GazeEdit::World { xz_m: [0.0, 0.0] })).unwrap_err();
    assert!(matches!(err, ReplayError::NoFrontier { id: 99, .. }) && err.to_string().contains("not offered"), "{err}");
    let id = step.inputs.frontiers[0].frontier_id;
    let err = replay::replay(&step, &edit(id, GazeEdit::Pixel { u: 5000.0, v: 1.0 })).unwrap_err();
    assert!(err.to_string().contains("outside its"), "{err}");
    let err = replay::replay(&step, &ReplayEdits { fpv_size: Some((4, 4)), ..ReplayEdits::default() }).unwrap_err();
    assert!(err.to_string().contains("FPV size 4x4"), "{err}");
    let bad_prompt = gsnav_core::navigator::seam::PromptText { name: "bad".into(), text: "Choose among {frontier_idz}.".into() };
    let err = replay::replay(&step, &ReplayEdits { prompt: Some(bad_prompt), ..ReplayEdits::default() }).unwrap_err();
    assert!(err.to_string().contains("prompt"), "{err}");
    // An unreachable VLM: a closed port.
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let out = replay::replay(&step, &ReplayEdits::default()).unwrap();
    let err = replay::ask(&mut mock_planner(port), &out.query, 1, &mut replay::Control::default()).unwrap_err().to_string();
    assert!(err.contains("the planner vlm"), "{err}");
    // A step recorded without views (a planner that reads none): a pixel cannot be placed.
    let mut bare = step.clone();
    bare.views.clear();
    let err = replay::replay(&bare, &edit(id, GazeEdit::Pixel { u: 1.0, v: 1.0 })).unwrap_err();
    assert!(matches!(err, ReplayError::NoView { .. }), "{err}");
}

/// Every recorded re-verification cycle of the samples runs again from the map at its step
/// with the offline verifier and gives the same views and decisions; a replay verifier fed the
/// recorded decisions reproduces them with no model at all.
#[test]
fn recorded_verification_cycles_replay_exactly() {
    let mut cycles = 0;
    for name in ["house1_chair_success.mcap", "house4_toilet_noisy.mcap"] {
        let rec = sample(name);
        let config = rec.navigator_config().unwrap();
        let categories = rec.planning_step(rec.planning_steps()[0]).unwrap().inputs.instance_categories;
        let (answers, who) = rec.recorded_verifier_answers().unwrap();
        let mut replayer = gsnav_core::verify::ReplayVerifier::new(answers, &who);
        for (t, i) in rec.verification_cycles().unwrap() {
            let v = rec.verification(t, i).unwrap();
            assert!(v.camera.is_some(), "{name} step {t}: the camera image is recorded");
            let mut map_verifier = gsnav_core::verify::MapVerifier::configured(categories.clone().into_iter().collect(), &config.verify);
            let again = replay::replay_verification(&v, &mut map_verifier).unwrap();
            assert!(again == v.recorded, "{name} step {t} cycle {i}: the replayed cycle differs");
            let replayed = replay::replay_verification(&v, &mut replayer).unwrap();
            assert_eq!((replayed.steps, replayed.confirmed), (v.recorded.steps.clone(), v.recorded.confirmed), "{name} step {t}");
            cycles += 1;
        }
    }
    assert!(cycles >= 5, "{cycles} cycles");
    let err = sample("house1_chair_success.mcap").verification(3, 0).unwrap_err().to_string();
    assert!(err.contains("no re-verification cycle"), "{err}");
}

/// Edited detector notes reach the prompt and nothing else.
#[test]
fn edited_detector_notes_reach_the_prompt() {
    let rec = sample("house2_bed_vlm_mock.mcap");
    let step = rec.planning_step(rec.planning_steps()[0]).unwrap();
    let base = replay::replay(&step, &ReplayEdits::default()).unwrap();
    let notes = "A bed was glimpsed far beyond frontier 3.";
    let out = replay::replay(&step, &ReplayEdits { detector_notes: Some(notes.into()), ..ReplayEdits::default() }).unwrap();
    assert!(out.prompt.contains(notes) && !base.prompt.contains(notes));
    assert_eq!(out.composite, base.composite);
}
