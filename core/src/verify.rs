//! Re-verification (paper sec. 3.3): a candidate target from the detector goes to an
//! action-decision model that picks forward / backward 0.25 m, turn left / right 10 deg, confirm
//! or leave. The view changes are rendered from the Gaussian map, never executed; at most
//! `max_actions` decisions per cycle.
//!
//! Two verifiers share the [`Verifier`] trait:
//! - [`MapVerifier`], the offline stand-in for the action-decision VLM: it reads the map's
//!   semantic channel in the rendered view around the candidate's projection. Its errors come
//!   from the map only (holes, occlusion, framing), so it catches detector false positives and
//!   confusions but not map mistakes. It needs maps built from a source with instance ids.
//! - [`VlmVerifier`]: the verifier prompt and one image to an OpenAI-compatible endpoint,
//!   answers parsed leniently. As in the paper, the first decision sees the camera image the
//!   detector flagged the candidate in (the box outlined in green, its coordinates in the
//!   prompt; [`verify_candidate_seen`]); after a view change it sees the render from the map
//!   (unobserved pixels in the annotation colour, the candidate's centre as the red gaze dot).
//!   [`MapVerifier`] reads renders only, the first one from the agent's own pose.

use crate::annotate::{AnnotationConfig, annotate_fpv, encode_png, outline_box};
use crate::detect::Detection;
use crate::policy::parse::VerifierAnswer;
use crate::policy::prompts::PromptTemplate;
use crate::policy::vlm::{VlmPlanner, verifier_answer_schema};
use crate::policy::{ParseMethod, PlannerError, QueryImage, VerifierAction, parse_verifier_answer};
use gsnav_renderer::camera::{Intrinsics, PinholeCamera};
use gsnav_renderer::image::Image;
use gsnav_renderer::raster::{RenderOptions, render};
use gsnav_renderer::{Camera, GaussianSet};
use nalgebra::{Isometry3, Point3, Rotation3, UnitQuaternion, Vector3};
use std::collections::HashMap;

/// The most view actions one verification cycle may take (the paper: 5).
pub const MAX_ACTIONS: usize = 32;

/// Re-verification parameters (the paper's values as defaults).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VerifyConfig {
    /// Decisions per cycle (paper: 5).
    pub max_actions: usize,
    /// Forward / backward step of the rendered viewpoint (paper: 0.25 m).
    pub step_m: f32,
    /// Turn of the rendered viewpoint (paper: 10 deg).
    pub turn_deg: f32,
    /// Size of the rendered verification views.
    pub width: u32,
    pub height: u32,
    /// Horizontal field of view of the views (Habitat's camera: 79 deg).
    pub hfov_deg: f32,
    /// The offline map verifier counts a rendered pixel's label only where the rendered
    /// opacity is at least this (gsnav's value). An object first seen far off, through a
    /// doorway, is a few small new splats at opacity 0.5 that render fainter, so a lower value
    /// lets the verifier see it.
    pub map_opacity_threshold: f32,
    /// ... and judges an object once it covers this share of the window around the candidate;
    /// at the cycle's last action, this share (gsnav's option; the default is the same 0.1). The
    /// map's labels name objects as the map holds them, so a target still small after the
    /// cycle's approach is a target. Both stay at the verifier's old values; what lower ones did
    /// is in docs/configuration.md and docs/evaluation.md.
    pub map_last_min_window_share: f32,
}

impl Default for VerifyConfig {
    fn default() -> Self {
        Self {
            max_actions: 5,
            step_m: 0.25,
            turn_deg: 10.0,
            width: 160,
            height: 120,
            hfov_deg: 79.0,
            map_opacity_threshold: 0.5,
            map_last_min_window_share: 0.1,
        }
    }
}

/// Errors of the re-verification cycle.
#[derive(Debug, thiserror::Error)]
pub enum VerifyError {
    #[error("verify config field {field} is invalid: {why}")]
    Config { field: &'static str, why: String },
    #[error(transparent)]
    Render(#[from] gsnav_renderer::raster::RenderError),
    /// The verifier's own error is the `source()` (reports print the chain).
    #[error("verifier failed")]
    Verifier(#[from] PlannerError),
}

impl VerifyConfig {
    pub fn validate(&self) -> Result<(), VerifyError> {
        let bad = |field: &'static str, why: String| Err(VerifyError::Config { field, why });
        if !(1..=MAX_ACTIONS).contains(&self.max_actions) {
            return bad("max_actions", format!("must be 1 to {MAX_ACTIONS} (each is a rendered view and a verifier call), got {}", self.max_actions));
        }
        for (field, v) in [("step_m", self.step_m), ("turn_deg", self.turn_deg)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, format!("{v} must be finite and > 0"));
            }
        }
        if !(self.hfov_deg.is_finite() && self.hfov_deg > 1.0 && self.hfov_deg < 179.0) {
            return bad("hfov_deg", format!("{} must be in (1, 179)", self.hfov_deg));
        }
        if !(self.map_opacity_threshold > 0.0 && self.map_opacity_threshold < 1.0) {
            return bad("map_opacity_threshold", format!("{} must lie in (0, 1)", self.map_opacity_threshold));
        }
        if !(self.map_last_min_window_share > 0.0 && self.map_last_min_window_share <= 1.0) {
            return bad("map_last_min_window_share", format!("{} must lie in (0, 1]", self.map_last_min_window_share));
        }
        if self.width < 8 || self.height < 8 || self.width > 4096 || self.height > 4096 {
            return bad("width", format!("{}x{} is not within 8x8 .. 4096x4096", self.width, self.height));
        }
        Ok(())
    }
}

/// One rendered verification view.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct VerifyView {
    pub world_from_camera: Isometry3<f32>,
    pub width: u32,
    pub height: u32,
    #[serde(with = "gsnav_renderer::pixels")]
    pub colour: Vec<[f32; 3]>,
    #[serde(with = "gsnav_renderer::pixels")]
    pub opacity: Vec<f32>,
    /// The map's label per pixel (when the map has labels).
    #[serde(with = "gsnav_renderer::pixels::option")]
    pub semantic: Option<Vec<u32>>,
    /// The candidate's centre projected into the view (pixels), when in front of the camera.
    pub candidate_px: Option<(f32, f32)>,
}

/// What the verifier is asked.
#[derive(Clone, Copy, Debug)]
pub struct VerifyQuery<'a> {
    pub target: &'a str,
    pub detection: &'a Detection,
    pub view: &'a VerifyView,
    /// At the cycle's first decision, the camera image the detector flagged the candidate in
    /// (when the caller has it; the paper gives the action-decision VLM that image first and
    /// renders from the map only after a view change). `detection.bbox` is in its pixels.
    pub camera: Option<CameraView<'a>>,
    /// 1-based index of this decision in the cycle.
    pub action_index: usize,
    pub max_actions: usize,
    pub history: &'a [VerifierAction],
}

/// A camera image (row-major RGB).
#[derive(Clone, Copy, Debug)]
pub struct CameraView<'a> {
    pub width: u32,
    pub height: u32,
    pub rgb: &'a [[u8; 3]],
}

/// An action-decision model.
pub trait Verifier {
    fn name(&self) -> String;
    fn decide(&mut self, query: &VerifyQuery<'_>) -> Result<VerifierAnswer, PlannerError>;
}

/// One decision of a cycle, with the view it was made on.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct VerifyStep {
    pub view: VerifyView,
    pub answer: VerifierAnswer,
}

/// A whole cycle.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct Verification {
    pub steps: Vec<VerifyStep>,
    pub confirmed: bool,
    pub verifier: String,
}

/// The viewpoint after a render-only action (`Confirm` and `Leave` keep it): forward/backward
/// along the horizontal viewing direction, turns about the world's up axis.
#[must_use]
pub fn apply_view_action(world_from_camera: &Isometry3<f32>, action: VerifierAction, up: &Vector3<f32>, config: &VerifyConfig) -> Isometry3<f32> {
    let rot = world_from_camera.rotation;
    let forward = rot * Vector3::z();
    let horizontal = (forward - up * forward.dot(up)).try_normalize(1e-6).unwrap_or(forward);
    let left = -(rot * Vector3::x());
    let mut out = *world_from_camera;
    match action {
        VerifierAction::Forward => out.translation.vector += horizontal * config.step_m,
        VerifierAction::Backward => out.translation.vector -= horizontal * config.step_m,
        VerifierAction::TurnLeft | VerifierAction::TurnRight => {
            let axis = nalgebra::Unit::new_normalize(*up);
            let a = config.turn_deg.to_radians();
            // The sign that turns the view toward its left (independent of handedness).
            let toward_left = Rotation3::from_axis_angle(&axis, a);
            let sign = if (toward_left * forward).dot(&left) > 0.0 { 1.0 } else { -1.0 };
            let turn = if action == VerifierAction::TurnLeft { sign * a } else { -sign * a };
            out.rotation = UnitQuaternion::from_axis_angle(&axis, turn) * rot;
        }
        VerifierAction::Confirm | VerifierAction::Leave => {}
    }
    out
}

/// Renders a verification view from the map.
pub fn render_view(
    map: &GaussianSet,
    world_from_camera: &Isometry3<f32>,
    candidate_world: &Point3<f32>,
    config: &VerifyConfig,
) -> Result<VerifyView, VerifyError> {
    let k = Intrinsics::from_hfov(config.width, config.height, config.hfov_deg.to_radians());
    let cam = PinholeCamera { world_from_camera: *world_from_camera, intrinsics: k };
    let out = render(map, &Camera::Pinhole(cam), &RenderOptions { semantic: map.labels.is_some(), ..RenderOptions::default() })?;
    let in_camera = world_from_camera.inverse() * candidate_world;
    let candidate_px = k.project(&in_camera.coords);
    Ok(VerifyView {
        world_from_camera: *world_from_camera,
        width: config.width,
        height: config.height,
        colour: out.colour,
        opacity: out.opacity,
        semantic: out.semantic,
        candidate_px,
    })
}

/// Runs one cycle: render from `start`, ask, move the rendered viewpoint, until the verifier
/// confirms or leaves or `max_actions` decisions were made (the last one must decide; a view
/// change there counts as leave).
pub fn verify_candidate(
    map: &GaussianSet,
    start: &Isometry3<f32>,
    candidate_world: &Point3<f32>,
    detection: &Detection,
    target: &str,
    up: &Vector3<f32>,
    verifier: &mut dyn Verifier,
    config: &VerifyConfig,
) -> Result<Verification, VerifyError> {
    verify_candidate_seen(map, start, candidate_world, detection, target, up, None, verifier, config)
}

/// [`verify_candidate`], the first decision also given `camera`, the image the detector flagged
/// the candidate in (dropped if its pixel count does not match its size).
#[allow(clippy::too_many_arguments)]
pub fn verify_candidate_seen(
    map: &GaussianSet,
    start: &Isometry3<f32>,
    candidate_world: &Point3<f32>,
    detection: &Detection,
    target: &str,
    up: &Vector3<f32>,
    camera: Option<CameraView<'_>>,
    verifier: &mut dyn Verifier,
    config: &VerifyConfig,
) -> Result<Verification, VerifyError> {
    config.validate()?;
    let camera = camera.filter(|c| c.width > 0 && c.height > 0 && c.rgb.len() == c.width as usize * c.height as usize);
    let mut pose = *start;
    let mut steps: Vec<VerifyStep> = Vec::new();
    let mut history = Vec::new();
    let mut confirmed = false;
    for index in 1..=config.max_actions {
        let view = render_view(map, &pose, candidate_world, config)?;
        let query = VerifyQuery {
            target,
            detection,
            view: &view,
            camera: if index == 1 { camera } else { None },
            action_index: index,
            max_actions: config.max_actions,
            history: &history,
        };
        let answer = verifier.decide(&query)?;
        let action = answer.action;
        steps.push(VerifyStep { view, answer });
        history.push(action);
        match action {
            VerifierAction::Confirm => {
                confirmed = true;
                break;
            }
            VerifierAction::Leave => break,
            a => pose = apply_view_action(&pose, a, up, config),
        }
    }
    Ok(Verification { steps, confirmed, verifier: verifier.name() })
}

/// The offline verifier over the map's semantic channel.
#[derive(Clone, Debug)]
pub struct MapVerifier {
    /// Instance id -> category.
    pub categories: HashMap<u32, String>,
    /// Window around the candidate's projection, as a share of the view's larger side.
    pub window_share: f32,
    /// An object needs at least this share of the window's pixels to be judged.
    pub min_window_share: f32,
    /// ... at the cycle's last action, this share.
    pub last_min_window_share: f32,
    /// A target smaller than this share of the view is approached (forward) before deciding.
    pub min_view_share: f32,
    /// A target larger than this share of the view is backed away from before deciding.
    pub max_view_share: f32,
    /// Pixels with rendered opacity below this are holes.
    pub opacity_threshold: f32,
    /// A candidate further than this share of the view's width from its centre is turned
    /// toward before moving closer.
    pub centre_share: f32,
}

impl MapVerifier {
    /// The verifier with the two values the navigator's `[verify]` settings give it: the one
    /// the navigator runs, and the one a replay of its cycles must run.
    #[must_use]
    pub fn configured(categories: HashMap<u32, String>, config: &VerifyConfig) -> Self {
        Self { opacity_threshold: config.map_opacity_threshold, last_min_window_share: config.map_last_min_window_share, ..Self::new(categories) }
    }

    #[must_use]
    pub fn new(categories: HashMap<u32, String>) -> Self {
        // The two values the navigator's config sets ([`VerifyConfig`]) come from its defaults.
        let config = VerifyConfig::default();
        Self {
            categories,
            window_share: 0.08,
            min_window_share: 0.1,
            last_min_window_share: config.map_last_min_window_share,
            min_view_share: 0.01,
            max_view_share: 0.6,
            opacity_threshold: config.map_opacity_threshold,
            centre_share: 0.25,
        }
    }
}

fn answer(action: VerifierAction, reasoning: String) -> VerifierAnswer {
    VerifierAnswer { action, reasoning, confidence: None, method: ParseMethod::Offline }
}

impl Verifier for MapVerifier {
    fn name(&self) -> String {
        "map-semantic".into()
    }

    fn decide(&mut self, q: &VerifyQuery<'_>) -> Result<VerifierAnswer, PlannerError> {
        let v = q.view;
        let last = q.index_is_last();
        let Some(labels) = &v.semantic else {
            return Ok(answer(VerifierAction::Leave, "the map has no semantic channel to check the candidate against".into()));
        };
        let (w, h) = (i64::from(v.width), i64::from(v.height));
        let Some((u, vv)) = v.candidate_px else {
            return Ok(answer(VerifierAction::Leave, "the candidate is behind the view".into()));
        };
        if !(u >= 0.0 && vv >= 0.0 && u < w as f32 && vv < h as f32) {
            let turn = if u < 0.0 { VerifierAction::TurnLeft } else { VerifierAction::TurnRight };
            if last || !(vv >= 0.0 && vv < h as f32) {
                return Ok(answer(VerifierAction::Leave, format!("the candidate projects outside the view at ({u:.0}, {vv:.0})")));
            }
            return Ok(answer(turn, format!("the candidate projects outside the view at ({u:.0}, {vv:.0}); turning toward it")));
        }
        // Moving forward goes along the view, not toward the candidate: one far off-centre
        // would leave the view (or slip behind a door frame), so it is turned toward first.
        let undo = |a: VerifierAction, b: VerifierAction| q.history.last() == Some(&b) && a != b;
        let off_centre = (u - 0.5 * w as f32) / w as f32;
        let toward = if off_centre < 0.0 { VerifierAction::TurnLeft } else { VerifierAction::TurnRight };
        let opposite = if toward == VerifierAction::TurnLeft { VerifierAction::TurnRight } else { VerifierAction::TurnLeft };
        let centre_first = off_centre.abs() > self.centre_share && !undo(toward, opposite);
        // The dominant label in a window around the candidate's projection.
        let r = (self.window_share * w.max(h) as f32).max(2.0) as i64;
        let mut counts: HashMap<u32, u32> = HashMap::new();
        let mut window = 0u32;
        for y in (vv as i64 - r).max(0)..(vv as i64 + r + 1).min(h) {
            for x in (u as i64 - r).max(0)..(u as i64 + r + 1).min(w) {
                let p = (y * w + x) as usize;
                window += 1;
                if v.opacity[p] >= self.opacity_threshold {
                    *counts.entry(labels[p]).or_insert(0) += 1;
                }
            }
        }
        // The target among the window's objects, if it covers enough of it; else the
        // dominant object (floor and walls included: a candidate on the floor is no target).
        let min_pixels = ((if last { self.last_min_window_share } else { self.min_window_share }) * window as f32).max(4.0) as u32;
        let is_target = |id: &u32| self.categories.get(id).is_some_and(|c| c == q.target);
        let target_here =
            counts.iter().filter(|(id, n)| is_target(id) && **n >= min_pixels).max_by_key(|(id, n)| (**n, std::cmp::Reverse(**id))).map(|(id, n)| (*id, *n));
        let dominant = counts.iter().filter(|(id, _)| **id != 0).max_by_key(|(id, n)| (**n, std::cmp::Reverse(**id))).map(|(id, n)| (*id, *n));
        // A target present but small in the window: move closer before judging.
        let target_small = counts.iter().filter(|(id, n)| is_target(id) && **n >= 4).map(|(_, n)| *n).max();
        if target_here.is_none()
            && let Some(n) = target_small
            && !last
        {
            if centre_first {
                return Ok(answer(
                    toward,
                    format!("a {} covers only {n} of {window} window pixels, off-centre at x = {u:.0}; turning toward it before moving closer", q.target),
                ));
            }
            return Ok(answer(VerifierAction::Forward, format!("a {} covers only {n} of {window} window pixels; moving closer", q.target)));
        }
        let Some((id, n)) = target_here.or(dominant).filter(|(_, n)| *n >= min_pixels) else {
            let seen = counts.values().sum::<u32>();
            let why = format!("the map shows no object at the candidate ({seen} of {window} window pixels observed)");
            let action = if last || q.history.contains(&VerifierAction::Forward) {
                VerifierAction::Leave
            } else if centre_first {
                toward
            } else {
                VerifierAction::Forward
            };
            return Ok(answer(action, why));
        };
        let category = self.categories.get(&id).map_or("unknown", String::as_str);
        if category != q.target {
            return Ok(answer(
                VerifierAction::Leave,
                format!("the map labels the candidate as {category} (instance {id}, {n} of {window} window pixels), not {}", q.target),
            ));
        }
        // The target: check its framing in the whole view before confirming.
        let (mut x0, mut x1, mut pixels) = (w, -1, 0u32);
        for (p, &l) in labels.iter().enumerate() {
            if l == id && v.opacity[p] >= self.opacity_threshold {
                let x = p as i64 % w;
                x0 = x0.min(x);
                x1 = x1.max(x);
                pixels += 1;
            }
        }
        let share = pixels as f32 / (w * h) as f32;
        if !last {
            if share < self.min_view_share && centre_first {
                return Ok(answer(
                    toward,
                    format!("a {category} ({:.1} % of the view) is off-centre at x = {u:.0}; turning toward it before moving closer", share * 100.0),
                ));
            }
            if share < self.min_view_share && !undo(VerifierAction::Forward, VerifierAction::Backward) {
                return Ok(answer(VerifierAction::Forward, format!("a {category} ({:.1} % of the view) is too small to judge; moving closer", share * 100.0)));
            }
            if share > self.max_view_share && !undo(VerifierAction::Backward, VerifierAction::Forward) {
                return Ok(answer(VerifierAction::Backward, format!("the {category} fills {:.0} % of the view; stepping back", share * 100.0)));
            }
            let (cut_left, cut_right) = (x0 == 0, x1 == w - 1);
            if cut_left && !cut_right && !undo(VerifierAction::TurnLeft, VerifierAction::TurnRight) {
                return Ok(answer(VerifierAction::TurnLeft, format!("the {category} is cut off at the left edge")));
            }
            if cut_right && !cut_left && !undo(VerifierAction::TurnRight, VerifierAction::TurnLeft) {
                return Ok(answer(VerifierAction::TurnRight, format!("the {category} is cut off at the right edge")));
            }
        }
        Ok(answer(
            VerifierAction::Confirm,
            format!("the map labels the candidate as {category} (instance {id}, {n} of {window} window pixels, {:.1} % of the view)", share * 100.0),
        ))
    }
}

impl VerifyQuery<'_> {
    fn index_is_last(&self) -> bool {
        self.action_index >= self.max_actions
    }
}

/// The detector's box on the camera image (the paper's figures draw detections in green).
pub const BOX_GREEN: [u8; 3] = [0, 200, 0];

/// The action-decision VLM.
pub struct VlmVerifier {
    pub client: VlmPlanner,
    pub template: PromptTemplate,
    pub annotation: AnnotationConfig,
}

impl std::fmt::Debug for VlmVerifier {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VlmVerifier").field("template", &self.template.name()).finish_non_exhaustive()
    }
}

impl Verifier for VlmVerifier {
    fn name(&self) -> String {
        format!("vlm:{}", self.client.config().model)
    }

    fn decide(&mut self, q: &VerifyQuery<'_>) -> Result<VerifierAnswer, PlannerError> {
        let d = q.detection;
        let v = q.view;
        // The first decision sees the camera image with the detector's box (its coordinates
        // are that image's); later ones a render from the map, the candidate's centre marked
        // by the gaze dot when it is in view and the dot is on.
        let (detection, img, label) = if let Some(c) = q.camera {
            let mut img = Image::from_vec(c.width, c.height, c.rgb.to_vec()).unwrap_or_else(|| Image::new(c.width, c.height, [0, 0, 0]));
            outline_box(&mut img, d.bbox, BOX_GREEN);
            (
                format!(
                    "{} (confidence {:.2}), outlined in green in the image, box x {}-{}, y {}-{} of its {}x{} pixels",
                    d.category, d.score, d.bbox[0], d.bbox[2], d.bbox[1], d.bbox[3], c.width, c.height
                ),
                img,
                "camera image",
            )
        } else {
            let gaze = v.candidate_px.filter(|(u, y)| *u >= 0.0 && *y >= 0.0 && *u < v.width as f32 && *y < v.height as f32);
            let marked = match (self.annotation.gaze_point, gaze.is_some()) {
                (true, true) => "; its centre is the red dot in the image",
                (true, false) => "; its centre is outside this view",
                (false, _) => "",
            };
            (
                format!("{} (confidence {:.2}){marked}", d.category, d.score),
                annotate_fpv(v.width, v.height, &v.colour, &v.opacity, gaze, &self.annotation),
                "rendered candidate view",
            )
        };
        let history: Vec<&str> = q.history.iter().map(|a| a.token()).collect();
        let prompt = self.template.fill_verifier(
            q.target,
            &detection,
            q.action_index,
            q.max_actions,
            &history,
            &crate::annotate::unobserved_colour_name(self.annotation.unobserved_colour),
        )?;
        let png = encode_png(&img);
        let reply = self.client.ask(&prompt, &[QueryImage::png(label, png)], Some(("verifier_answer", verifier_answer_schema())))?;
        match parse_verifier_answer(&reply.content) {
            Some(a) => Ok(a),
            None => Ok(VerifierAnswer {
                action: VerifierAction::Leave,
                reasoning: format!("unparseable answer, treated as leave: {}", crate::policy::excerpt(&reply.content, 200)),
                confidence: None,
                method: ParseMethod::Fallback,
            }),
        }
    }
}

/// The `replay` verifier: the decisions of a recording's verification cycles, in order, so a
/// recorded VLM episode runs again without calls.
#[derive(Clone, Debug)]
pub struct ReplayVerifier {
    answers: Vec<VerifierAnswer>,
    next: usize,
    name: String,
}

impl ReplayVerifier {
    /// The decisions, in the order they were made; `name` says whose they were.
    #[must_use]
    pub fn new(answers: Vec<VerifierAnswer>, name: &str) -> Self {
        Self { answers, next: 0, name: format!("replay of {name}") }
    }
}

impl Verifier for ReplayVerifier {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn decide(&mut self, _query: &VerifyQuery<'_>) -> Result<VerifierAnswer, PlannerError> {
        let answer = self.answers.get(self.next).cloned().ok_or(PlannerError::ReplayExhausted { index: self.next, held: self.answers.len() })?;
        self.next += 1;
        Ok(answer)
    }
}
