//! Re-verification: render-only view actions move the camera as the paper says (checked by
//! projecting known points, not by re-reading the code's formula), the offline map verifier
//! confirms real targets, leaves false positives, turns toward a cut-off target and moves closer
//! to a tiny one, and a cycle never exceeds its action cap.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_core::detect::Detection;
use gsnav_core::policy::parse::VerifierAnswer;
use gsnav_core::policy::{ParseMethod, PlannerError, VerifierAction};
use gsnav_core::verify::{MapVerifier, Verifier, VerifyConfig, VerifyQuery, apply_view_action, verify_candidate};
use gsnav_renderer::GaussianSet;
use gsnav_renderer::camera::{Intrinsics, look_at};
use nalgebra::{Point3, Vector3};
use std::collections::HashMap;

const FLOOR: u32 = 1;
const CHAIR: u32 = 7;
const TABLE: u32 = 8;

fn categories() -> HashMap<u32, String> {
    HashMap::from([(FLOOR, "floor".to_string()), (CHAIR, "chair".to_string()), (TABLE, "table".to_string())])
}

/// A labelled box of small opaque splats centred at `centre` with half sizes `half`.
fn add_box(g: &mut GaussianSet, labels: &mut Vec<u32>, centre: [f32; 3], half: [f32; 3], label: u32) {
    let step = 0.04;
    let n = |h: f32| ((2.0 * h / step).ceil() as i32).max(1);
    for ix in 0..=n(half[0]) {
        for iy in 0..=n(half[1]) {
            for iz in 0..=n(half[2]) {
                let p = [centre[0] - half[0] + ix as f32 * step, centre[1] - half[1] + iy as f32 * step, centre[2] - half[2] + iz as f32 * step];
                g.push_rgb(p, [1.0, 0.0, 0.0, 0.0], [0.03f32.ln(); 3], 4.0, [0.5, 0.4, 0.3]);
                labels.push(label);
            }
        }
    }
}

/// Floor (y = 0) in front of the camera, a chair 2 m ahead and a table 1 m to its right.
fn room() -> GaussianSet {
    let mut g = GaussianSet::with_sh_degree(0);
    let mut labels = Vec::new();
    add_box(&mut g, &mut labels, [0.0, 0.0, -3.0], [2.5, 0.0, 2.5], FLOOR);
    add_box(&mut g, &mut labels, [0.0, 0.45, -2.0], [0.25, 0.45, 0.25], CHAIR);
    add_box(&mut g, &mut labels, [1.0, 0.4, -2.0], [0.3, 0.4, 0.3], TABLE);
    g.labels = Some(labels);
    g
}

fn detection() -> Detection {
    Detection { category: "chair".into(), score: 0.8, bbox: [0, 0, 10, 10], pixels: 500, instance_id: None }
}

fn camera_at(eye: [f32; 3], target: [f32; 3]) -> nalgebra::Isometry3<f32> {
    look_at(&Point3::from(eye), &Point3::from(target), &Vector3::y()).unwrap()
}

#[test]
fn view_actions_move_and_turn_the_rendered_camera() {
    let cfg = VerifyConfig::default();
    let up = Vector3::y();
    // Looking down -z and 20 deg down at the floor: forward moves 0.25 m along -z only.
    let pose = camera_at([0.0, 0.88, 0.0], [0.0, 0.88 - 20f32.to_radians().tan(), -1.0]);
    let fwd = apply_view_action(&pose, VerifierAction::Forward, &up, &cfg);
    let moved = fwd.translation.vector - pose.translation.vector;
    assert!((moved - Vector3::new(0.0, 0.0, -0.25)).norm() < 1e-5, "{moved:?}");
    assert_eq!(fwd.rotation, pose.rotation);
    let back = apply_view_action(&pose, VerifierAction::Backward, &up, &cfg);
    assert!((back.translation.vector - pose.translation.vector - Vector3::new(0.0, 0.0, 0.25)).norm() < 1e-5);
    // A point 10 deg to the left of the view (seen left of the image centre) is at the centre
    // column after turning left by 10 deg; turning right moves it further left.
    let k = Intrinsics::from_hfov(160, 120, 79f32.to_radians());
    let level = camera_at([0.0, 0.88, 0.0], [0.0, 0.88, -1.0]);
    let a = 10f32.to_radians();
    let p = Point3::new(-3.0 * a.sin(), 0.88, -3.0 * a.cos());
    let u = |pose: &nalgebra::Isometry3<f32>| k.project(&(pose.inverse() * p).coords).unwrap().0;
    assert!(u(&level) < k.cx - 10.0, "the point starts left of centre");
    let left = apply_view_action(&level, VerifierAction::TurnLeft, &up, &cfg);
    assert!((u(&left) - k.cx).abs() < 1e-3, "after turning left it is centred: u = {}, cx = {}", u(&left), k.cx);
    let right = apply_view_action(&level, VerifierAction::TurnRight, &up, &cfg);
    assert!(u(&right) < u(&level));
    assert_eq!(left.translation, level.translation);
    for a in [VerifierAction::Confirm, VerifierAction::Leave] {
        assert_eq!(apply_view_action(&level, a, &up, &cfg), level);
    }
}

#[test]
fn map_verifier_confirms_a_chair_and_leaves_a_false_positive_on_the_floor() {
    let map = room();
    let cfg = VerifyConfig::default();
    let mut v = MapVerifier::new(categories());
    let start = camera_at([0.0, 0.88, 0.0], [0.0, 0.45, -2.0]);
    let chair = verify_candidate(&map, &start, &Point3::new(0.0, 0.45, -2.0), &detection(), "chair", &Vector3::y(), &mut v, &cfg).unwrap();
    assert!(chair.confirmed, "{:?}", chair.steps.iter().map(|s| &s.answer.reasoning).collect::<Vec<_>>());
    // A "chair" detected on the floor 1 m to the left: the map says floor.
    let fp = verify_candidate(&map, &start, &Point3::new(-1.0, 0.0, -2.0), &detection(), "chair", &Vector3::y(), &mut v, &cfg).unwrap();
    assert!(!fp.confirmed);
    assert_eq!(fp.steps.last().unwrap().answer.action, VerifierAction::Leave);
    assert!(fp.steps.last().unwrap().answer.reasoning.contains("floor"), "{}", fp.steps.last().unwrap().answer.reasoning);
    // A "chair" on the table (a detector confusion): left, naming the table.
    let conf = verify_candidate(&map, &start, &Point3::new(1.0, 0.4, -2.0), &detection(), "chair", &Vector3::y(), &mut v, &cfg).unwrap();
    assert!(!conf.confirmed);
    assert!(conf.steps.last().unwrap().answer.reasoning.contains("table"));
}

#[test]
fn map_verifier_turns_toward_a_cut_off_target_and_approaches_a_tiny_one() {
    let map = room();
    let cfg = VerifyConfig::default();
    let mut v = MapVerifier::new(categories());
    // The chair at the left edge of the view (the camera looks 38 deg to its right).
    let start = camera_at([0.0, 0.88, 0.0], [2.0 * 38f32.to_radians().tan() * 1.0, 0.45, -2.0]);
    let r = verify_candidate(&map, &start, &Point3::new(0.0, 0.45, -2.0), &detection(), "chair", &Vector3::y(), &mut v, &cfg).unwrap();
    assert_eq!(r.steps[0].answer.action, VerifierAction::TurnLeft, "{:?}", r.steps[0].answer);
    assert!(r.confirmed, "{:?}", r.steps.iter().map(|s| (s.answer.action, s.answer.reasoning.clone())).collect::<Vec<_>>());
    // The same chair seen from 12 m: under 1 % of the view, so the verifier moves closer first.
    let far = camera_at([0.0, 0.88, 10.0], [0.0, 0.45, -2.0]);
    let mut far_map = room();
    // Extend the floor so the far camera has something around the chair.
    let mut labels = far_map.labels.take().unwrap();
    add_box(&mut far_map, &mut labels, [0.0, 0.0, 4.0], [2.5, 0.0, 4.0], FLOOR);
    far_map.labels = Some(labels);
    let r = verify_candidate(&far_map, &far, &Point3::new(0.0, 0.45, -2.0), &detection(), "chair", &Vector3::y(), &mut v, &cfg).unwrap();
    assert_eq!(r.steps[0].answer.action, VerifierAction::Forward, "{:?}", r.steps[0].answer);
    // Each forward step is rendered 0.25 m closer.
    if r.steps.len() > 1 {
        let d = r.steps[0].view.world_from_camera.translation.vector - r.steps[1].view.world_from_camera.translation.vector;
        assert!((d.norm() - 0.25).abs() < 1e-4);
    }
}

#[test]
fn map_verifier_turns_toward_a_far_off_centre_target_before_moving_closer() {
    // The chair 12 m away and 30 deg left of the view: moving forward along the view would
    // carry it out of the image, so the verifier turns left first, and the candidate stays in
    // view through the cycle.
    let mut map = room();
    let mut labels = map.labels.take().unwrap();
    add_box(&mut map, &mut labels, [0.0, 0.0, 4.0], [6.0, 0.0, 6.0], FLOOR);
    map.labels = Some(labels);
    let eye = [0.0, 0.88, 10.0];
    let chair = [0.0, 0.45, -2.0];
    let yaw = 30f32.to_radians();
    let look = [eye[0] + 12.0 * yaw.sin(), 0.45, eye[2] - 12.0 * yaw.cos()];
    let start = camera_at(eye, look);
    let cfg = VerifyConfig::default();
    let mut v = MapVerifier::new(categories());
    let r = verify_candidate(&map, &start, &Point3::from(chair), &detection(), "chair", &Vector3::y(), &mut v, &cfg).unwrap();
    let trace: Vec<_> = r.steps.iter().map(|s| (s.answer.action, s.view.candidate_px, s.answer.reasoning.clone())).collect();
    assert_eq!(r.steps[0].answer.action, VerifierAction::TurnLeft, "{trace:?}");
    for s in &r.steps {
        let (u, _) = s.view.candidate_px.expect("in front of the camera");
        assert!(u >= 0.0 && u < cfg.width as f32, "the candidate left the view: {trace:?}");
    }
    // Turning brought it toward the centre.
    let off = |s: &gsnav_core::verify::VerifyStep| (s.view.candidate_px.unwrap().0 - 0.5 * cfg.width as f32).abs();
    assert!(off(r.steps.last().unwrap()) < off(&r.steps[0]), "{trace:?}");
}

/// A verifier that never decides.
struct AlwaysForward(usize);

impl Verifier for AlwaysForward {
    fn name(&self) -> String {
        "always-forward".into()
    }
    fn decide(&mut self, q: &VerifyQuery<'_>) -> Result<VerifierAnswer, PlannerError> {
        self.0 += 1;
        assert_eq!(q.action_index, self.0);
        assert_eq!(q.history.len(), self.0 - 1);
        Ok(VerifierAnswer { action: VerifierAction::Forward, reasoning: String::new(), confidence: None, method: ParseMethod::Offline })
    }
}

#[test]
fn a_cycle_stops_at_the_action_cap_unconfirmed() {
    let map = room();
    let cfg = VerifyConfig::default();
    let start = camera_at([0.0, 0.88, 0.0], [0.0, 0.45, -2.0]);
    let mut v = AlwaysForward(0);
    let r = verify_candidate(&map, &start, &Point3::new(0.0, 0.45, -2.0), &detection(), "chair", &Vector3::y(), &mut v, &cfg).unwrap();
    assert_eq!(r.steps.len(), 5);
    assert!(!r.confirmed);
    let bad = VerifyConfig { max_actions: 0, ..cfg };
    assert!(matches!(
        verify_candidate(&map, &start, &Point3::new(0.0, 0.45, -2.0), &detection(), "chair", &Vector3::y(), &mut v, &bad),
        Err(gsnav_core::verify::VerifyError::Config { field: "max_actions", .. })
    ));
    for (bad, field) in [
        (VerifyConfig { map_opacity_threshold: 0.0, ..cfg }, "map_opacity_threshold"),
        (VerifyConfig { map_opacity_threshold: 1.0, ..cfg }, "map_opacity_threshold"),
        (VerifyConfig { map_last_min_window_share: f32::NAN, ..cfg }, "map_last_min_window_share"),
        (VerifyConfig { map_last_min_window_share: 0.0, ..cfg }, "map_last_min_window_share"),
    ] {
        let err = bad.validate().unwrap_err();
        assert!(matches!(err, gsnav_core::verify::VerifyError::Config { field: f, .. } if f == field), "{err}");
    }
}

/// A verifier whose backend fails (a VLM that timed out).
struct TimesOut;

impl Verifier for TimesOut {
    fn name(&self) -> String {
        "times-out".into()
    }
    fn decide(&mut self, _: &VerifyQuery<'_>) -> Result<VerifierAnswer, PlannerError> {
        Err(PlannerError::Timeout { url: "http://127.0.0.1:9/v1/chat/completions".into(), timeout_ms: 1500, attempts: 3 })
    }
}

/// A failing verifier ends the cycle in an error whose report (the message and every
/// `source()`, as the CLI prints it) says "verifier failed" and the cause, each once.
#[test]
fn a_failing_verifier_is_reported_with_its_cause_once() {
    let map = room();
    let start = camera_at([0.0, 0.88, 0.0], [0.0, 0.45, -2.0]);
    let err = verify_candidate(&map, &start, &Point3::new(0.0, 0.45, -2.0), &detection(), "chair", &Vector3::y(), &mut TimesOut, &VerifyConfig::default())
        .unwrap_err();
    assert!(matches!(err, gsnav_core::verify::VerifyError::Verifier(PlannerError::Timeout { .. })));
    let report = std::iter::successors(Some(&err as &dyn std::error::Error), |e| e.source()).map(ToString::to_string).collect::<Vec<_>>().join(": ");
    assert_eq!(report, "verifier failed: request to http://127.0.0.1:9/v1/chat/completions timed out after 1500 ms (3 attempt(s))");
}
