//! Virtual viewpoints for frontier first-person views (paper section 3.2): initialisation on
//! the guidance trajectory and free-viewpoint optimisation through the renderer.
//!
//! Initialisation: among trajectory points p_i with r_min < ||p_i - P|| <= r_max, take the one
//! maximising `alpha * kappa_i + (1 - alpha) * d_i`, then look at the frontier P. The paper calls
//! kappa and d "normalised curvature and distance" and argues that turns closest to the frontier
//! see it best; gsnav reads them as kappa_i = turning angle at p_i over the largest among the
//! candidates, and d_i = (r_max - ||p_i - P||) / (r_max - r_min), i.e. closeness.
//!
//! Optimisation (camera quaternion q and translation t, `iterations` Adam steps):
//! `L = lo L_opa + lv L_vis + lc L_cos + lt L_traj` with
//! - `L_opa = E[1 - O~]` over the rendered FPV;
//! - `L_vis = E[1 - Pr_v]` over N samples: the frontier point and points on a small disc around
//!   it, perpendicular to the camera ray (on a pinhole camera every point of the one ray
//!   through P projects to P's pixel, so the samples spread around it). The paper's `Pr_v =
//!   sigma(D~_s - z_P)`, with D~_s the rendered expected depth at a sample's projection, z_s
//!   the sample's camera depth and k = 1 / m, is read in gsnav as `Pr_v = 1 - O~_s (1 -
//!   sigmoid(k (D~_s - z_s)))` (`occlusion_by_opacity`, the default): the ray is blocked with
//!   probability O~_s, the rendered opacity there, by a surface at D~_s. A frontier borders
//!   unobserved space, whose pixels render opacity 0 and expected depth 0, and read literally
//!   (`occlusion_by_opacity = false`) `sigmoid(0 - z_s)` counts a sample there as hidden behind
//!   a surface at depth 0: the loss then falls as z_s falls, by walking onto the frontier or by
//!   turning so that it leaves the image (z_s is a depth, which shrinks off-axis). Each
//!   sample's `Pr_v` is interpolated bilinearly between the four pixel centres around its
//!   projection (`vis_sample_lookup = "bilinear"`, the default), so that L is continuous in the
//!   pose and the image-space slope of the visibility moves the camera too; `"nearest"` reads
//!   the pixel a sample falls in, which makes L piecewise constant in where it projects (the
//!   gradient then sees only the rendered values at fixed pixels and the samples' depths,
//!   while a rotation carries image and samples across the pixels together). With both
//!   defaults the gaze point stays inside far more of the optimised FPVs than with the formula
//!   read literally, at the same SR for the prior planner (docs/configuration.md,
//!   docs/evaluation.md);
//! - `L_cos = (1 - cos^2 theta) E[Pr_v]`, theta between the camera's forward axis and the
//!   direction to P;
//! - `L_traj = -(1 / beta) ln sum_i w exp(-beta d_i)`, `d_i = ||t - p_i||`,
//!   `w = exp(-(1 - L_opa) d_P / 2)` with L_opa detached.
//!
//! Every iteration's pose and losses (and, on request, its FPV) are kept for the viewer.

use gsnav_renderer::backward::{BackwardError, PixelGradients, Wants, backward_prepared};
use gsnav_renderer::camera::{CameraError, Intrinsics, PinholeCamera, look_at};
use gsnav_renderer::optim::{AdamConfig, OptimError, PoseAdam, PoseLearningRates, PoseParams};
use gsnav_renderer::raster::{PreparedGaussians, Rasteriser, RenderError, RenderOptions, RenderOutput, render_prepared_into};
use gsnav_renderer::{Camera, GaussianSet};
use nalgebra::{Isometry3, Matrix3, Point3, Vector3};

/// Errors of viewpoint selection.
#[derive(Debug, thiserror::Error)]
pub enum ViewpointError {
    #[error("viewpoint config value {name} is invalid: {why}")]
    Config { name: &'static str, why: String },
    #[error("no guidance-trajectory point lies between r_min and r_max of the frontier")]
    NoCandidate,
    #[error(transparent)]
    Camera(#[from] CameraError),
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error(transparent)]
    Backward(#[from] BackwardError),
    #[error(transparent)]
    Optim(#[from] OptimError),
}

/// How the FPV's camera is chosen (the paper's ablations).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ViewpointMode {
    /// Initialise on the trajectory, then optimise (the paper's method).
    #[default]
    Optimised,
    /// Initialise on the trajectory only ("no free-viewpoint optimisation").
    InitialOnly,
    /// Look at the frontier from the agent's own position ("no virtual viewpoints").
    FromAgent,
}

/// How an occlusion-loss sample reads the rendered image at its projection.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SampleLookup {
    /// The pixel the sample falls in: `Pr_v` is piecewise constant in where the sample
    /// projects, so only the sample's depth z_s and the rendered values carry gradient, and a
    /// pose step that moves a sample across a pixel edge jumps by the difference.
    Nearest,
    /// `Pr_v` bilinearly interpolated between the four pixel centres around the projection
    /// (each pixel's own `Pr_v` from its depth and opacity, so that no depth is invented
    /// between a surface and the empty pixels beside it): continuous in the pose, and the
    /// image-space slope of the visibility moves the camera too (as a differentiable
    /// renderer's `grid_sample` lookup does). The default.
    #[default]
    Bilinear,
}

/// The pixels a sample at continuous pixel coordinates (u, v) reads, their weights and the
/// weights' derivatives d/du and d/dv.
struct SampleTaps {
    pixels: [usize; 4],
    weights: [f32; 4],
    d_du: [f32; 4],
    d_dv: [f32; 4],
    taps: usize,
    /// Per tap, the pixel's (Pr_v, dPr_v/dD~, dPr_v/dO~) for the sample's depth (filled by
    /// [`evaluate_view`]).
    pixel_pr: [(f32, f32, f32); 4],
}

impl SampleTaps {
    /// Pixel i covers [i, i + 1) with its centre at i + 0.5; beyond the outer centres the edge
    /// pixel's value holds (the neighbour index is clamped, so the slope there is 0).
    fn at(u: f32, v: f32, width: usize, height: usize, lookup: SampleLookup) -> Self {
        match lookup {
            SampleLookup::Nearest => Self {
                pixels: [v as usize * width + u as usize, 0, 0, 0],
                weights: [1.0, 0.0, 0.0, 0.0],
                d_du: [0.0; 4],
                d_dv: [0.0; 4],
                taps: 1,
                pixel_pr: [(0.0, 0.0, 0.0); 4],
            },
            SampleLookup::Bilinear => {
                let (x, y) = (u - 0.5, v - 0.5);
                let (x0f, y0f) = (x.floor(), y.floor());
                let (fx, fy) = (x - x0f, y - y0f);
                let clamp = |i: f32, n: usize| (i.max(0.0) as usize).min(n - 1);
                let (x0, x1) = (clamp(x0f, width), clamp(x0f + 1.0, width));
                let (y0, y1) = (clamp(y0f, height), clamp(y0f + 1.0, height));
                Self {
                    pixels: [y0 * width + x0, y0 * width + x1, y1 * width + x0, y1 * width + x1],
                    weights: [(1.0 - fx) * (1.0 - fy), fx * (1.0 - fy), (1.0 - fx) * fy, fx * fy],
                    d_du: [-(1.0 - fy), 1.0 - fy, -fy, fy],
                    d_dv: [-(1.0 - fx), -fx, 1.0 - fx, fx],
                    taps: 4,
                    pixel_pr: [(0.0, 0.0, 0.0); 4],
                }
            }
        }
    }
}

/// Parameters, with the paper's values (sec. 4.1) as defaults.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ViewpointConfig {
    pub mode: ViewpointMode,
    /// alpha, r_min, r_max.
    pub alpha: f32,
    pub r_min_m: f32,
    pub r_max_m: f32,
    /// The arc length on each side of a trajectory point over which its curvature (turning
    /// angle) is measured. 0 (the default) reads the paper literally, between neighbouring
    /// points; on a grid path those are map cells, so the angle is the 8-connected staircase's
    /// (0 or 45 deg kinks along any leg that is not axis-aligned or diagonal), and a real
    /// corner scores no higher than such a kink. A window of a few cells measures the path's
    /// own turns (gsnav's option).
    pub curvature_window_m: f32,
    /// lambda_o, lambda_v, lambda_c, lambda_t, beta.
    pub lambda_opa: f32,
    pub lambda_vis: f32,
    pub lambda_cos: f32,
    pub lambda_traj: f32,
    pub beta_per_m: f32,
    pub iterations: u32,
    /// Samples of the ray-occlusion loss and the radius of the disc they cover around P.
    pub vis_samples: usize,
    pub vis_sample_radius_m: f32,
    /// k in `sigmoid(k (D~_s - z_s))` (the paper's formula: 1 / m).
    pub occlusion_sharpness_per_m: f32,
    /// Weight the occlusion by the rendered opacity at the sample's pixel, `Pr_v = 1 - O~ (1 -
    /// sigmoid(k (D~_s - z_s)))`, so that unobserved pixels (opacity 0, expected depth 0) do not
    /// hide the frontier (gsnav's reading, the default; `false` is the paper's formula read
    /// literally; see the module doc, and docs/evaluation.md for what each did).
    pub occlusion_by_opacity: bool,
    /// How a sample reads the rendered depth and opacity at its projection (gsnav's choice: the
    /// paper does not say; see [`SampleLookup`]).
    pub vis_sample_lookup: SampleLookup,
    /// Adam step sizes of the pose.
    pub lr_position_m: f64,
    pub lr_quaternion: f64,
    /// Keep each iteration's rendered FPV (for the viewer's scrubber).
    pub keep_fpvs: bool,
    /// The renderer's rasterisation path (not a method parameter: both give the same images;
    /// `gsnav bench grad` times them side by side). Not read from config files.
    #[serde(skip)]
    pub rasteriser: Rasteriser,
}

impl Default for ViewpointConfig {
    fn default() -> Self {
        Self {
            mode: ViewpointMode::Optimised,
            alpha: 0.7,
            r_min_m: 1.0,
            r_max_m: 4.0,
            curvature_window_m: 0.0,
            lambda_opa: 0.01,
            lambda_vis: 1.0,
            lambda_cos: 0.01,
            lambda_traj: 0.1,
            beta_per_m: 5.0,
            iterations: 40,
            vis_samples: 16,
            vis_sample_radius_m: 0.25,
            occlusion_sharpness_per_m: 1.0,
            occlusion_by_opacity: true,
            vis_sample_lookup: SampleLookup::Bilinear,
            lr_position_m: 0.02,
            lr_quaternion: 0.005,
            keep_fpvs: false,
            rasteriser: Rasteriser::Auto,
        }
    }
}

impl ViewpointConfig {
    pub fn validate(&self) -> Result<(), ViewpointError> {
        let bad = |name, why: String| Err(ViewpointError::Config { name, why });
        if !(0.0..=1.0).contains(&self.alpha) {
            return bad("alpha", format!("must be in [0, 1], got {}", self.alpha));
        }
        if !(self.r_min_m >= 0.0 && self.r_max_m > self.r_min_m && self.r_max_m.is_finite()) {
            return bad("r_min_m/r_max_m", format!("need 0 <= r_min < r_max, got {} and {}", self.r_min_m, self.r_max_m));
        }
        for (name, v) in [("lambda_opa", self.lambda_opa), ("lambda_vis", self.lambda_vis), ("lambda_cos", self.lambda_cos), ("lambda_traj", self.lambda_traj)]
        {
            if !(v >= 0.0 && v.is_finite()) {
                return bad(name, format!("must be finite and >= 0, got {v}"));
            }
        }
        if !(self.curvature_window_m >= 0.0 && self.curvature_window_m <= self.r_max_m) {
            return bad("curvature_window_m", format!("must be in [0, r_max_m], got {}", self.curvature_window_m));
        }
        if !(self.beta_per_m > 0.0 && self.beta_per_m.is_finite()) {
            return bad("beta_per_m", format!("must be finite and positive, got {}", self.beta_per_m));
        }
        if !(self.vis_sample_radius_m >= 0.0 && self.vis_sample_radius_m.is_finite()) {
            return bad("vis_sample_radius_m", format!("must be finite and >= 0, got {}", self.vis_sample_radius_m));
        }
        if !(1..=MAX_VIS_SAMPLES).contains(&self.vis_samples) {
            return bad("vis_samples", format!("must be 1 to {MAX_VIS_SAMPLES}, got {}", self.vis_samples));
        }
        if self.iterations > MAX_ITERATIONS {
            return bad("iterations", format!("must be at most {MAX_ITERATIONS} Adam steps, got {}", self.iterations));
        }
        if !(self.occlusion_sharpness_per_m > 0.0 && self.occlusion_sharpness_per_m.is_finite()) {
            return bad("occlusion_sharpness_per_m", format!("must be finite and positive, got {}", self.occlusion_sharpness_per_m));
        }
        if !(self.lr_position_m > 0.0 && self.lr_quaternion > 0.0 && self.lr_position_m.is_finite() && self.lr_quaternion.is_finite()) {
            return bad("lr_position_m/lr_quaternion", format!("must be finite and positive, got {} and {}", self.lr_position_m, self.lr_quaternion));
        }
        Ok(())
    }
}

/// The initial virtual viewpoint: trajectory index, its score parts and the pose.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct InitialViewpoint {
    pub index: usize,
    pub curvature: f32,
    pub closeness: f32,
    pub score: f32,
    pub world_from_camera: Isometry3<f32>,
}

/// Turning angle (radians) of the trajectory at each point (0 at the ends).
/// The turning angle at each point: between the directions from the point `window_m` of arc
/// length back (at least the previous point) and to the point `window_m` ahead (at least the
/// next); 0 at the ends.
fn turning_angles(trajectory: &[Point3<f32>], window_m: f32) -> Vec<f32> {
    let n = trajectory.len();
    // Arc length at each point.
    let mut arc = vec![0.0f32; n];
    for i in 1..n {
        arc[i] = arc[i - 1] + (trajectory[i] - trajectory[i - 1]).norm();
    }
    (0..n)
        .map(|i| {
            if i == 0 || i + 1 >= n {
                return 0.0;
            }
            let back = (0..i).rev().find(|&j| arc[i] - arc[j] >= window_m).unwrap_or(0);
            let ahead = (i + 1..n).find(|&k| arc[k] - arc[i] >= window_m).unwrap_or(n - 1);
            let a = trajectory[i] - trajectory[back];
            let b = trajectory[ahead] - trajectory[i];
            match (a.try_normalize(1e-9), b.try_normalize(1e-9)) {
                (Some(a), Some(b)) => a.dot(&b).clamp(-1.0, 1.0).acos(),
                _ => 0.0,
            }
        })
        .collect()
}

/// Picks the initial viewpoint on the guidance trajectory (points at camera height).
pub fn initial_viewpoint(
    trajectory: &[Point3<f32>],
    frontier: &Point3<f32>,
    up: &Vector3<f32>,
    config: &ViewpointConfig,
) -> Result<InitialViewpoint, ViewpointError> {
    config.validate()?;
    let angles = turning_angles(trajectory, config.curvature_window_m);
    let candidates: Vec<usize> = (0..trajectory.len())
        .filter(|&i| {
            let d = (trajectory[i] - frontier).norm();
            d > config.r_min_m && d <= config.r_max_m
        })
        .collect();
    let max_angle = candidates.iter().map(|&i| angles[i]).fold(0.0f32, f32::max);
    let mut best: Option<InitialViewpoint> = None;
    for &i in &candidates {
        let curvature = if max_angle > 0.0 { angles[i] / max_angle } else { 0.0 };
        let closeness = (config.r_max_m - (trajectory[i] - frontier).norm()) / (config.r_max_m - config.r_min_m);
        let score = config.alpha * curvature + (1.0 - config.alpha) * closeness;
        if best.is_none_or(|b| score > b.score) {
            let world_from_camera = look_at(&trajectory[i], frontier, up)?;
            best = Some(InitialViewpoint { index: i, curvature, closeness, score, world_from_camera });
        }
    }
    best.ok_or(ViewpointError::NoCandidate)
}

/// The loss terms at one pose.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ViewLosses {
    pub opacity: f32,
    pub visibility: f32,
    pub alignment: f32,
    pub trajectory: f32,
    pub total: f32,
    /// `E[Pr_v]`: the share of the frontier's samples that are visible.
    pub visible_share: f32,
}

/// One optimiser iteration, for the viewer.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct ViewIteration {
    pub world_from_camera: Isometry3<f32>,
    pub losses: ViewLosses,
    /// The FPV colour, when `keep_fpvs`.
    pub fpv: Option<Vec<[f32; 3]>>,
}

/// The most ray-occlusion samples a config may ask for (each is a projection and a lookup per
/// iteration; the paper uses 16).
pub const MAX_VIS_SAMPLES: usize = 256;

/// The most Adam steps of the free-viewpoint optimisation a config may ask for (the paper: 40).
pub const MAX_ITERATIONS: u32 = 1000;

/// Result of [`select_viewpoint`].
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct ViewpointResult {
    pub initial: Option<InitialViewpoint>,
    /// Iteration 0 is the starting pose; then one entry per Adam step taken, the last being the
    /// final pose.
    pub iterations: Vec<ViewIteration>,
    pub world_from_camera: Isometry3<f32>,
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// Sample points of the ray-occlusion loss around P, perpendicular to the camera -> P ray.
fn vis_samples(camera_pos: &Point3<f32>, frontier: &Point3<f32>, config: &ViewpointConfig) -> Vec<Point3<f32>> {
    let ray = (frontier - camera_pos).try_normalize(1e-9).unwrap_or_else(Vector3::z);
    let helper = if ray.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let e1 = ray.cross(&helper).normalize();
    let e2 = ray.cross(&e1);
    let mut out = vec![*frontier];
    let n = config.vis_samples - 1;
    for k in 0..n {
        // Two rings (half and full radius), evenly spaced angles.
        let ring = if k % 2 == 0 { 0.5 } else { 1.0 };
        let ang = 2.0 * std::f32::consts::PI * k as f32 / n.max(1) as f32;
        out.push(frontier + (e1 * ang.cos() + e2 * ang.sin()) * (ring * config.vis_sample_radius_m));
    }
    out
}

/// Evaluates the losses at a camera pose and their gradient with respect to the camera-to-world
/// position p and the (tangent-projected) quaternion q; `frame` receives the rendered FPV.
pub fn evaluate_view(
    prepared: &PreparedGaussians<'_>,
    intrinsics: &Intrinsics,
    world_from_camera: &Isometry3<f32>,
    trajectory: &[Point3<f32>],
    frontier: &Point3<f32>,
    config: &ViewpointConfig,
    frame: &mut RenderOutput,
) -> Result<(ViewLosses, [f32; 3], [f32; 4]), ViewpointError> {
    let cam = PinholeCamera { world_from_camera: *world_from_camera, intrinsics: *intrinsics };
    // L uses opacity and depth only: colour is composited only for FPVs kept for the viewer.
    let opts = RenderOptions { keep_backward_state: true, colour: config.keep_fpvs, rasteriser: config.rasteriser, ..RenderOptions::default() };
    render_prepared_into(prepared, &Camera::Pinhole(cam), &opts, frame)?;
    let (w, h) = (intrinsics.width as usize, intrinsics.height as usize);
    let n_px = (w * h) as f32;
    let camera_from_world = world_from_camera.inverse();
    let cam_pos = Point3::from(world_from_camera.translation.vector);
    // L_opa.
    let l_opa = frame.opacity.iter().map(|a| 1.0 - a).sum::<f32>() / n_px;
    let mut v_opacity = vec![-config.lambda_opa / n_px; w * h];
    // L_vis and E[Pr_v].
    let samples = vis_samples(&cam_pos, frontier, config);
    let k = config.occlusion_sharpness_per_m;
    let mut v_depth = vec![0.0f32; w * h];
    let mut pr_sum = 0.0f32;
    let mut pr_terms: Vec<(Option<SampleTaps>, Point3<f32>)> = Vec::with_capacity(samples.len());
    // Each pixel's Pr_v for a sample at camera depth z, and its derivatives d/dD~, d/dO~.
    // `occlusion_by_opacity`: the ray is blocked with probability O (the rendered opacity), by
    // a surface at the expected depth D~: Pr_v = 1 - O (1 - sigma(D~ - z)). Where nothing is
    // drawn (O = 0, D~ = 0) the sample is then visible, not hidden behind a surface at depth 0.
    // Without it (O read as 1) Pr_v = sigma(D~ - z), the paper's.
    let pixel_pr = |p: usize, z: f32| -> (f32, f32, f32) {
        let s_depth = sigmoid(k * (frame.depth_expected[p] - z));
        let ds = s_depth * (1.0 - s_depth) * k;
        if config.occlusion_by_opacity {
            let o = frame.opacity[p];
            (1.0 - o * (1.0 - s_depth), o * ds, -(1.0 - s_depth))
        } else {
            (s_depth, ds, 0.0)
        }
    };
    for s in &samples {
        let pc = camera_from_world * s;
        let pixel = intrinsics.project(&pc.coords).filter(|&(u, v)| u >= 0.0 && v >= 0.0 && u < w as f32 && v < h as f32);
        // Outside the view (or behind) the sample is not seen at all: Pr_v = 0, no gradient.
        let Some((u, v)) = pixel else {
            pr_terms.push((None, pc));
            continue;
        };
        let mut taps = SampleTaps::at(u, v, w, h, config.vis_sample_lookup);
        let mut pr = 0.0f32;
        for i in 0..taps.taps {
            taps.pixel_pr[i] = pixel_pr(taps.pixels[i], pc.z);
            pr += taps.weights[i] * taps.pixel_pr[i].0;
        }
        pr_sum += pr;
        pr_terms.push((Some(taps), pc));
    }
    let ns = samples.len() as f32;
    let e_pr = pr_sum / ns;
    let l_vis = 1.0 - e_pr;
    // L_cos.
    let forward = world_from_camera.rotation * Vector3::z();
    let to_p = frontier - cam_pos;
    let dist_p = to_p.norm().max(1e-6);
    let cos = forward.dot(&to_p) / dist_p;
    let l_cos = (1.0 - cos * cos) * e_pr;
    // dL/dE[Pr_v] from L_vis and L_cos.
    let v_e_pr = -config.lambda_vis + config.lambda_cos * (1.0 - cos * cos);
    // Direct gradients (camera frame point depth z_s, and the alignment term) w.r.t. the pose.
    let mut v_pos = Vector3::zeros();
    let mut v_rcw = Matrix3::zeros(); // dL/dR_cw (camera_from_world rotation), for the z_s terms
    let r_cw = camera_from_world.rotation.to_rotation_matrix().into_inner();
    for (taps, pc) in &pr_terms {
        let Some(taps) = taps else { continue };
        let v_pr = v_e_pr / ns; // dL/dPr_v of this sample
        // dPr_v/dz_s and dPr_v/d(u, v) (the latter 0 for the nearest pixel).
        let (mut d_dz, mut d_du, mut d_dv) = (0.0f32, 0.0f32, 0.0f32);
        for i in 0..taps.taps {
            let p = taps.pixels[i];
            let (pr, d_ddepth, d_dopacity) = taps.pixel_pr[i];
            // Pr_v(D~ - z): d/dD~ = -d/dz.
            v_depth[p] += v_pr * taps.weights[i] * d_ddepth;
            v_opacity[p] += v_pr * taps.weights[i] * d_dopacity;
            d_dz -= taps.weights[i] * d_ddepth;
            d_du += taps.d_du[i] * pr;
            d_dv += taps.d_dv[i] * pr;
        }
        // u = fx x / z + cx, v = fy y / z + cy.
        let z = pc.z.max(1e-6);
        let v_pc = v_pr
            * Vector3::new(
                d_du * intrinsics.fx / z,
                d_dv * intrinsics.fy / z,
                d_dz - d_du * intrinsics.fx * pc.x / (z * z) - d_dv * intrinsics.fy * pc.y / (z * z),
            );
        // pc = R_cw (s - c): dpc/dc = -R_cw, dpc/dR_cw = (.) (s - c)^T.
        let s_world = world_from_camera * pc;
        v_pos -= r_cw.transpose() * v_pc;
        v_rcw += v_pc * (s_world - cam_pos).transpose();
    }
    // L_cos's own dependence on the pose: d(1 - cos^2)/d(...) = -2 cos dcos.
    let v_cos = config.lambda_cos * e_pr * (-2.0 * cos);
    // cos = f . (P - c) / |P - c|, f = R_wc e_z.
    let u = to_p / dist_p;
    let dcos_dc = -(forward - u * cos) / dist_p;
    v_pos += v_cos * dcos_dc;
    let v_forward = v_cos * u; // dL/df
    // L_traj (opacity detached): (1 - L_opa) d_P / (2 beta) - (1/beta) ln sum exp(-beta d_i).
    let beta = config.beta_per_m;
    let t_pos = world_from_camera.translation.vector;
    let mut l_traj = (1.0 - l_opa) * dist_p / (2.0 * beta);
    let mut v_t = (1.0 - l_opa) / (2.0 * beta) * (-(to_p / dist_p));
    if !trajectory.is_empty() {
        let d: Vec<f32> = trajectory.iter().map(|p| (t_pos - p.coords).norm()).collect();
        let dmin = d.iter().copied().fold(f32::INFINITY, f32::min);
        let weights: Vec<f32> = d.iter().map(|di| (-beta * (di - dmin)).exp()).collect();
        let z: f32 = weights.iter().sum();
        l_traj += dmin - z.ln() / beta;
        for ((p, di), wi) in trajectory.iter().zip(&d).zip(&weights) {
            if *di > 1e-9 {
                v_t += (wi / z) * (t_pos - p.coords) / *di;
            }
        }
    }
    v_pos += config.lambda_traj * v_t;
    let total = config.lambda_opa * l_opa + config.lambda_vis * l_vis + config.lambda_cos * l_cos + config.lambda_traj * l_traj;
    // Rendered-image terms through the backward pass.
    let pg = PixelGradients { opacity: Some(&v_opacity), depth_expected: Some(&v_depth), ..PixelGradients::default() };
    let grads = backward_prepared(prepared, &cam, &opts, frame, &pg, Wants { pose: true, gaussians: false })?;
    let gp = grads.pose.unwrap_or_default();
    // Direct terms: position, and rotation via R_cw (= R_wc^T) and the forward axis f = R_wc e_z.
    let mut v_rwc = v_rcw.transpose();
    // f = R_wc e_z: dL/dR_wc += v_f e_z^T.
    v_rwc += v_forward * Vector3::z().transpose();
    let q = world_from_camera.rotation.quaternion();
    let qv = [q.w, q.i, q.j, q.k];
    let jac = gsnav_renderer::math::rotation_jacobians(qv);
    let mut v_q: [f32; 4] = std::array::from_fn(|a| jac[a].component_mul(&v_rwc).sum());
    let dot: f32 = (0..4).map(|a| v_q[a] * qv[a]).sum();
    for a in 0..4 {
        v_q[a] -= dot * qv[a];
    }
    let position = [gp.position[0] + v_pos.x, gp.position[1] + v_pos.y, gp.position[2] + v_pos.z];
    let rotation = std::array::from_fn(|a| gp.rotation[a] + v_q[a]);
    Ok((ViewLosses { opacity: l_opa, visibility: l_vis, alignment: l_cos, trajectory: l_traj, total, visible_share: e_pr }, position, rotation))
}

/// Chooses the FPV camera for one frontier: initial viewpoint on the guidance trajectory (or the
/// agent's position), then, in [`ViewpointMode::Optimised`], `iterations` Adam steps on L.
pub fn select_viewpoint(
    map: &GaussianSet,
    intrinsics: &Intrinsics,
    agent_position: &Point3<f32>,
    trajectory: &[Point3<f32>],
    frontier: &Point3<f32>,
    up: &Vector3<f32>,
    config: &ViewpointConfig,
) -> Result<ViewpointResult, ViewpointError> {
    config.validate()?;
    let (initial, start) = match config.mode {
        ViewpointMode::FromAgent => (None, look_at(agent_position, frontier, up)?),
        ViewpointMode::InitialOnly | ViewpointMode::Optimised => {
            let init = initial_viewpoint(trajectory, frontier, up, config)?;
            (Some(init), init.world_from_camera)
        }
    };
    let opts = RenderOptions { keep_backward_state: true, ..RenderOptions::default() };
    let prepared = PreparedGaussians::new(map, &opts);
    let mut frame = RenderOutput::default();
    let steps = if config.mode == ViewpointMode::Optimised { config.iterations } else { 0 };
    let mut pose = PoseParams::from_isometry(&start);
    let mut adam = PoseAdam::new(AdamConfig::default(), PoseLearningRates { position_m: config.lr_position_m, quaternion: config.lr_quaternion });
    let mut iterations = Vec::with_capacity(steps as usize + 1);
    for step in 0..=steps {
        let iso = pose.to_isometry();
        let (losses, gp, gq) = evaluate_view(&prepared, intrinsics, &iso, trajectory, frontier, config, &mut frame)?;
        iterations.push(ViewIteration { world_from_camera: iso, losses, fpv: config.keep_fpvs.then(|| frame.colour.clone()) });
        if step < steps {
            adam.step(&mut pose, gp, gq)?;
        }
    }
    let world_from_camera = iterations.last().map_or(start, |i| i.world_from_camera);
    Ok(ViewpointResult { initial, iterations, world_from_camera })
}
