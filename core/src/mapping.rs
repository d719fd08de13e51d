//! Online Gaussian mapping from posed RGB-D frames (paper section 3.1.1): SplaTAM's
//! insertion rule, the backend optimisation with the paper's loss L_g over a window of recent
//! keyframes, and pruning.
//!
//! - Insertion: render the map at the new frame's pose; every sampled pixel (a `stride`-spaced
//!   grid) with valid depth where the rendered silhouette is below `silhouette_threshold` (0.5),
//!   or where the rendered depth lies behind the measured depth by more than
//!   `depth_error_factor` (50) times the median depth error, gets a new isotropic Gaussian:
//!   centre = the back-projected pixel, scale = depth / focal length * stride (the footprint of
//!   the sampled pixel), opacity 0.5, colour from the image, label from the semantic image.
//! - Relabelling (gsnav, frames with semantic labels): a sampled pixel whose label differs from
//!   the map's dominant label there, measured more than `relabel_depth_margin_m` in front of
//!   the rendered depth, also gets a Gaussian. Without the backend (the navigator's default)
//!   the map's median depth error is 0.1-0.4 m, so 50 times it never fires, and an object seen
//!   after the wall behind it (a TV 0.2 m in front of a wall, already covered by the wall's
//!   large far-range splats) would never enter the map.
//! - Backend: `iterations` Adam steps on L_g = l1 (l ||I~ - I||^2 + (1 - l)(1 - SSIM)) +
//!   l2 ||D~ - D||^2 ({l, l1, l2} = {0.2, 1.0, 0.7}), cycling over the last `window` keyframes,
//!   with an optional wall-time budget; 0 iterations is allowed.
//! - Pruning: Gaussians with opacity below `prune_opacity` (0.005) are removed.

use gsnav_renderer::backward::{PixelGradients, Wants, backward};
use gsnav_renderer::camera::{Intrinsics, PinholeCamera};
use gsnav_renderer::loss::{BackendLossWeights, backend_loss, psnr_rgb_db};
use gsnav_renderer::optim::{AdamConfig, GaussianAdam, GaussianGradsRef, GaussianLearningRates};
use gsnav_renderer::raster::{RenderOptions, RenderOutput, render};
use gsnav_renderer::{Camera, GaussianSet};
use nalgebra::{Isometry3, Point3};
use std::collections::VecDeque;
use std::time::Instant;

/// Errors from the mapper, naming what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum MappingError {
    #[error("mapping config value {name} is invalid: {why}")]
    Config { name: &'static str, why: String },
    #[error("RGB-D frame is inconsistent: {0}")]
    Frame(String),
    #[error(transparent)]
    Render(#[from] gsnav_renderer::raster::RenderError),
    #[error(transparent)]
    Backward(#[from] gsnav_renderer::backward::BackwardError),
    #[error(transparent)]
    Loss(#[from] gsnav_renderer::loss::LossError),
    #[error(transparent)]
    Optim(#[from] gsnav_renderer::optim::OptimError),
}

/// Mapping parameters; the defaults are SplaTAM's and the paper's.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MappingConfig {
    /// One candidate Gaussian per `stride` x `stride` pixels.
    pub stride: u32,
    /// New Gaussians where the rendered opacity is below this.
    pub silhouette_threshold: f32,
    /// ... or where the rendered depth is behind the measurement by more than this times the
    /// median depth error.
    pub depth_error_factor: f32,
    /// Frames with labels: also add where the label disagrees with the map's and the measured
    /// depth is this much in front of the rendered one (metres; `inf` switches it off).
    pub relabel_depth_margin_m: f32,
    /// Opacity of new Gaussians.
    pub new_opacity: f32,
    /// Prune Gaussians whose opacity falls below this.
    pub prune_opacity: f32,
    /// Backend iterations per inserted frame (0 allowed).
    pub iterations: u32,
    /// Stop the backend after this much wall time per frame (milliseconds), if set.
    pub time_budget_ms: Option<f64>,
    /// Keyframes the backend cycles over.
    pub window: usize,
    pub loss: BackendLossWeights,
    pub learning_rates: GaussianLearningRates,
}

impl Default for MappingConfig {
    fn default() -> Self {
        Self {
            stride: 4,
            silhouette_threshold: 0.5,
            depth_error_factor: 50.0,
            relabel_depth_margin_m: 0.05,
            new_opacity: 0.5,
            prune_opacity: 0.005,
            iterations: 20,
            time_budget_ms: None,
            window: 5,
            loss: BackendLossWeights::default(),
            // 3DGS rates, with means for a room-sized (~3 m) scene and faster colour for online use.
            learning_rates: GaussianLearningRates { means_m: 1.6e-4 * 3.0, sh_dc: 1e-2, ..GaussianLearningRates::default() },
        }
    }
}

impl MappingConfig {
    /// Checks every value, naming the bad one.
    pub fn validate(&self) -> Result<(), MappingError> {
        let bad = |name, why: String| Err(MappingError::Config { name, why });
        if self.stride == 0 {
            return bad("stride", "must be at least 1".into());
        }
        if !(self.silhouette_threshold > 0.0 && self.silhouette_threshold <= 1.0) {
            return bad("silhouette_threshold", format!("must be in (0, 1], got {}", self.silhouette_threshold));
        }
        if !(self.depth_error_factor > 0.0 && self.depth_error_factor.is_finite()) {
            return bad("depth_error_factor", format!("must be finite and positive, got {}", self.depth_error_factor));
        }
        let l = &self.loss;
        let r = &self.learning_rates;
        for (name, v) in [
            ("loss.colour_mse_share", l.colour_mse_share),
            ("loss.photometric", l.photometric),
            ("loss.depth_per_m2", l.depth_per_m2),
            ("learning_rates.means_m", r.means_m),
            ("learning_rates.log_scales", r.log_scales),
            ("learning_rates.rotations", r.rotations),
            ("learning_rates.opacity_logits", r.opacity_logits),
            ("learning_rates.sh_dc", r.sh_dc),
            ("learning_rates.sh_rest", r.sh_rest),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(name, format!("must be finite and >= 0, got {v}"));
            }
        }
        if l.colour_mse_share > 1.0 {
            return bad("loss.colour_mse_share", format!("must be in [0, 1], got {}", l.colour_mse_share));
        }
        if !(self.relabel_depth_margin_m >= 0.0) {
            return bad("relabel_depth_margin_m", format!("must be >= 0 (inf: off), got {}", self.relabel_depth_margin_m));
        }
        if !(self.new_opacity > 0.0 && self.new_opacity < 1.0) {
            return bad("new_opacity", format!("must be in (0, 1), got {}", self.new_opacity));
        }
        if !(self.prune_opacity >= 0.0 && self.prune_opacity < self.new_opacity) {
            return bad("prune_opacity", format!("must be in [0, new_opacity), got {}", self.prune_opacity));
        }
        if self.window == 0 {
            return bad("window", "must be at least 1".into());
        }
        if let Some(ms) = self.time_budget_ms
            && !(ms >= 0.0)
        {
            return bad("time_budget_ms", format!("must be >= 0, got {ms}"));
        }
        Ok(())
    }
}

/// One posed RGB-D observation.
#[derive(Clone, Debug, PartialEq)]
pub struct RgbdFrame {
    /// Linear RGB in [0, 1], row-major.
    pub rgb: Vec<[f32; 3]>,
    /// Depth in metres along the optical axis; 0 = invalid.
    pub depth_m: Vec<f32>,
    /// Optional semantic label per pixel.
    pub semantic: Option<Vec<u32>>,
    pub intrinsics: Intrinsics,
    pub world_from_camera: Isometry3<f32>,
}

impl RgbdFrame {
    /// Pixel counts against the intrinsics, a finite pose, valid intrinsics.
    pub fn check(&self) -> Result<(), MappingError> {
        let n = self.intrinsics.width as usize * self.intrinsics.height as usize;
        if self.rgb.len() != n || self.depth_m.len() != n || self.semantic.as_ref().is_some_and(|s| s.len() != n) {
            return Err(MappingError::Frame(format!(
                "{}x{} intrinsics need {n} pixels; got rgb {}, depth {}, semantic {:?}",
                self.intrinsics.width,
                self.intrinsics.height,
                self.rgb.len(),
                self.depth_m.len(),
                self.semantic.as_ref().map(Vec::len)
            )));
        }
        let t = self.world_from_camera.translation.vector;
        if !t.iter().all(|v| v.is_finite()) || !self.world_from_camera.rotation.coords.iter().all(|v| v.is_finite()) {
            return Err(MappingError::Frame("pose contains NaN or infinity".into()));
        }
        self.intrinsics.validate().map_err(|e| MappingError::Frame(e.to_string()))
    }

    fn camera(&self) -> PinholeCamera {
        PinholeCamera { world_from_camera: self.world_from_camera, intrinsics: self.intrinsics }
    }
}

/// What one [`GaussianMap::insert`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct InsertReport {
    pub added: usize,
    pub pruned: usize,
    pub iterations: u32,
    /// L_g on the new frame before and after the backend; `None` when the backend ran no
    /// iterations (the loss is then not computed: it costs two renders and an SSIM).
    pub loss_before: Option<f64>,
    pub loss_after: Option<f64>,
    pub duration_ms: f64,
}

/// Map statistics.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MapStats {
    pub gaussians: usize,
    pub frames: usize,
    pub bounds_min: [f32; 3],
    pub bounds_max: [f32; 3],
    pub mean_opacity: f32,
}

/// The Gaussian map with its recent keyframes.
#[derive(Clone, Debug)]
pub struct GaussianMap {
    pub gaussians: GaussianSet,
    pub config: MappingConfig,
    keyframes: VecDeque<RgbdFrame>,
    frames: usize,
}

impl GaussianMap {
    /// An empty map (SH degree 0; labels kept when frames carry them).
    pub fn new(config: MappingConfig) -> Result<Self, MappingError> {
        config.validate()?;
        Ok(Self { gaussians: GaussianSet::with_sh_degree(0), config, keyframes: VecDeque::new(), frames: 0 })
    }

    fn render_options() -> RenderOptions {
        RenderOptions { keep_backward_state: true, ..RenderOptions::default() }
    }

    /// Renders the map from a frame's camera (colour, opacity, depth).
    pub fn render_at(&self, frame: &RgbdFrame) -> Result<RenderOutput, MappingError> {
        Ok(render(&self.gaussians, &Camera::Pinhole(frame.camera()), &Self::render_options())?)
    }

    /// Adds a frame: densify where the map is empty or wrong, optimise over the window, prune.
    pub fn insert(&mut self, frame: RgbdFrame) -> Result<InsertReport, MappingError> {
        frame.check()?;
        let start = Instant::now();
        let relabel = frame.semantic.is_some() && self.gaussians.labels.is_some() && self.config.relabel_depth_margin_m.is_finite();
        let before = render(&self.gaussians, &Camera::Pinhole(frame.camera()), &RenderOptions { semantic: relabel, ..RenderOptions::default() })?;
        let added = self.densify(&frame, &before);
        self.keyframes.push_back(frame);
        while self.keyframes.len() > self.config.window {
            self.keyframes.pop_front();
        }
        self.frames += 1;
        let newest = self.keyframes.len() - 1;
        let backend = self.config.iterations > 0 && !self.gaussians.is_empty();
        let loss_before = if backend { Some(self.loss_on(newest)?) } else { None };
        let iterations = self.optimise(start)?;
        let pruned = self.prune();
        let loss_after = if backend { Some(self.loss_on(newest)?) } else { None };
        Ok(InsertReport { added, pruned, iterations, loss_before, loss_after, duration_ms: start.elapsed().as_secs_f64() * 1e3 })
    }

    /// SplaTAM densification on the stride grid.
    fn densify(&mut self, frame: &RgbdFrame, rendered: &RenderOutput) -> usize {
        let k = frame.intrinsics;
        let (w, h) = (k.width as usize, k.height as usize);
        let stride = self.config.stride as usize;
        // Median depth error over pixels where the map has something.
        let mut errors: Vec<f32> = (0..w * h)
            .filter(|&p| frame.depth_m[p] > 0.0 && rendered.opacity[p] > self.config.silhouette_threshold)
            .map(|p| (rendered.depth_expected[p] - frame.depth_m[p]).abs())
            .collect();
        let median_error = if errors.is_empty() {
            f32::INFINITY
        } else {
            let mid = errors.len() / 2;
            *errors.select_nth_unstable_by(mid, f32::total_cmp).1
        };
        let focal = 0.5 * (k.fx + k.fy);
        let opacity_logit = (self.config.new_opacity / (1.0 - self.config.new_opacity)).ln();
        if frame.semantic.is_some() && self.gaussians.labels.is_none() {
            self.gaussians.labels = Some(vec![0; self.gaussians.len()]);
        }
        let mut added = 0;
        for y in (0..h).step_by(stride) {
            for x in (0..w).step_by(stride) {
                let p = y * w + x;
                let d = frame.depth_m[p];
                if !(d > 0.0 && d.is_finite()) {
                    continue;
                }
                let empty = rendered.opacity[p] < self.config.silhouette_threshold;
                let behind = rendered.depth_expected[p] - d > self.config.depth_error_factor * median_error;
                let relabel = match (&rendered.semantic, &frame.semantic) {
                    (Some(map_label), Some(seen)) => map_label[p] != u32::MAX && map_label[p] != seen[p] && rendered.depth_expected[p] - d > self.config.relabel_depth_margin_m,
                    _ => false,
                };
                if !(empty || behind || relabel) {
                    continue;
                }
                let ray = k.unproject(x as f32 + 0.5, y as f32 + 0.5);
                let world = frame.world_from_camera * Point3::from(ray * d);
                let scale = d / focal * stride as f32;
                self.gaussians.push_rgb([world.x, world.y, world.z], [1.0, 0.0, 0.0, 0.0], [scale.ln(); 3], opacity_logit, frame.rgb[p]);
                if let (Some(labels), Some(sem)) = (&mut self.gaussians.labels, &frame.semantic)
                    && let Some(last) = labels.last_mut()
                {
                    *last = sem[p];
                }
                added += 1;
            }
        }
        added
    }

    fn loss_on(&self, keyframe: usize) -> Result<f64, MappingError> {
        let f = &self.keyframes[keyframe];
        let out = self.render_at(f)?;
        let (w, h) = (f.intrinsics.width as usize, f.intrinsics.height as usize);
        Ok(backend_loss(&out.colour, &f.rgb, &out.depth_expected, &f.depth_m, w, h, &self.config.loss)?.total)
    }

    /// Backend: Adam on L_g, cycling newest-first over the window.
    fn optimise(&mut self, start: Instant) -> Result<u32, MappingError> {
        if self.config.iterations == 0 || self.gaussians.is_empty() {
            return Ok(0);
        }
        let mut adam = GaussianAdam::new(AdamConfig::default(), self.config.learning_rates, &self.gaussians);
        let opts = Self::render_options();
        let mut done = 0;
        for it in 0..self.config.iterations {
            if let Some(budget) = self.config.time_budget_ms
                && start.elapsed().as_secs_f64() * 1e3 >= budget
            {
                break;
            }
            let f = &self.keyframes[self.keyframes.len() - 1 - (it as usize % self.keyframes.len())];
            let cam = f.camera();
            let out = render(&self.gaussians, &Camera::Pinhole(cam), &opts)?;
            let (w, h) = (f.intrinsics.width as usize, f.intrinsics.height as usize);
            let loss = backend_loss(&out.colour, &f.rgb, &out.depth_expected, &f.depth_m, w, h, &self.config.loss)?;
            let pg = PixelGradients { colour: Some(&loss.grad_colour), depth_expected: Some(&loss.grad_depth_per_m), ..PixelGradients::default() };
            let Some(g) = backward(&self.gaussians, &cam, &opts, &out, &pg, Wants { pose: false, gaussians: true })?.gaussians else {
                break;
            };
            adam.step(&mut self.gaussians, &GaussianGradsRef { means: &g.means, log_scales: &g.log_scales, rotations: &g.rotations, opacity_logits: &g.opacity_logits, sh: &g.sh })?;
            done += 1;
        }
        Ok(done)
    }

    /// Removes Gaussians whose opacity fell below `prune_opacity`; returns how many.
    pub fn prune(&mut self) -> usize {
        let keep: Vec<usize> = (0..self.gaussians.len()).filter(|&i| self.gaussians.opacity(i) >= self.config.prune_opacity).collect();
        let pruned = self.gaussians.len() - keep.len();
        if pruned > 0 {
            self.gaussians = self.gaussians.subset(&keep);
        }
        pruned
    }

    /// Statistics of the map.
    #[must_use]
    pub fn stats(&self) -> MapStats {
        let (lo, hi) = self.gaussians.bounds().unwrap_or(([0.0; 3], [0.0; 3]));
        let n = self.gaussians.len();
        let mean_opacity = if n == 0 { 0.0 } else { (0..n).map(|i| self.gaussians.opacity(i)).sum::<f32>() / n as f32 };
        MapStats { gaussians: n, frames: self.frames, bounds_min: lo, bounds_max: hi, mean_opacity }
    }

    /// PSNR (dB) and median absolute depth error (m, over pixels with valid measured depth) of
    /// the map rendered at `frame` (for held-out evaluation).
    pub fn evaluate(&self, frame: &RgbdFrame) -> Result<(f64, f32), MappingError> {
        frame.check()?;
        let out = self.render_at(frame)?;
        let psnr = psnr_rgb_db(&out.colour, &frame.rgb)?;
        let mut errors: Vec<f32> = frame.depth_m.iter().zip(&out.depth_expected).filter(|(d, _)| **d > 0.0).map(|(d, r)| (r - d).abs()).collect();
        let median = if errors.is_empty() {
            0.0
        } else {
            let mid = errors.len() / 2;
            *errors.select_nth_unstable_by(mid, f32::total_cmp).1
        };
        Ok((psnr, median))
    }
}
