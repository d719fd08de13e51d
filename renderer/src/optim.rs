//! Adam (Kingma & Ba 2015, the bias-corrected form PyTorch uses) for camera poses and Gaussian
//! parameters.
//!
//! - [`AdamGroup`]: the moments of one flat `f32` parameter array; every group keeps its own
//!   step count, so bias correction is per group.
//! - [`PoseAdam`]: a camera-to-world pose as position `p` (m) and unit quaternion `q` (w, x, y, z);
//!   one Adam step on the 7 numbers, then `q` is renormalised (a projection back onto the unit
//!   sphere; gradients are taken with respect to the 4 raw quaternion components).
//! - [`GaussianAdam`]: one group per parameter class of a [`GaussianSet`] with its own learning
//!   rate. Gaussian quaternions are *not* renormalised: the renderer normalises them on use, and
//!   its gradients are with respect to the unnormalised quaternion.
//!
//! Update, per element with gradient `g` at step `t` (1-based):
//! `m = b1 m + (1 - b1) g`, `v = b2 v + (1 - b2) g^2`,
//! `x -= lr * (m / (1 - b1^t)) / (sqrt(v / (1 - b2^t)) + eps)`.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use crate::gaussians::GaussianSet;

/// Inputs an optimiser step cannot use.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum OptimError {
    #[error("{what} has {actual} values, expected {expected}")]
    LengthMismatch { what: &'static str, expected: usize, actual: usize },
    #[error("{what}: gradient {index} is not finite ({value})")]
    NonFiniteGradient { what: &'static str, index: usize, value: f32 },
    #[error("{what}: learning rate {value} is negative or not finite")]
    InvalidLearningRate { what: &'static str, value: f64 },
    #[error("pose quaternion has zero or non-finite norm after the step")]
    DegenerateQuaternion,
}

/// Adam's constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamConfig {
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self { beta1: 0.9, beta2: 0.999, eps: 1e-8 }
    }
}

/// Adam state (first and second moments, step count) of one flat parameter array.
#[derive(Debug, Clone, PartialEq)]
pub struct AdamGroup {
    m: Vec<f32>,
    v: Vec<f32>,
    steps: u64,
}

impl AdamGroup {
    /// Zero moments for `len` parameters.
    #[must_use]
    pub fn new(len: usize) -> Self {
        Self { m: vec![0.0; len], v: vec![0.0; len], steps: 0 }
    }

    #[must_use]
    pub fn len(&self) -> usize {
        self.m.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.m.is_empty()
    }

    /// Steps taken so far.
    #[must_use]
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Forget the moments and the step count.
    pub fn reset(&mut self) {
        self.m.fill(0.0);
        self.v.fill(0.0);
        self.steps = 0;
    }

    /// One Adam step on `params` with `grads` (both of this group's length). Nothing changes
    /// when an input is rejected.
    pub fn step(&mut self, what: &'static str, config: &AdamConfig, learning_rate: f64, params: &mut [f32], grads: &[f32]) -> Result<(), OptimError> {
        check_len(what, self.len(), params.len())?;
        check_len(what, self.len(), grads.len())?;
        check_learning_rate(what, learning_rate)?;
        check_finite(what, grads)?;
        self.steps += 1;
        let t = self.steps.min(i32::MAX as u64) as i32;
        // The moments run in f32 with f32 betas; the bias corrections use those same (rounded)
        // betas, so that e.g. the first step is exactly `lr * g / (|g| + eps)`.
        let (b1, b2, eps) = (config.beta1 as f32, config.beta2 as f32, config.eps as f32);
        let bias1 = 1.0 - f64::from(b1).powi(t);
        let bias2 = 1.0 - f64::from(b2).powi(t);
        let step_size = (learning_rate / bias1) as f32;
        let inv_sqrt_bias2 = (1.0 / bias2.sqrt()) as f32;
        for (((x, &g), m), v) in params.iter_mut().zip(grads).zip(&mut self.m).zip(&mut self.v) {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            *x -= step_size * *m / (v.sqrt() * inv_sqrt_bias2 + eps);
        }
        Ok(())
    }
}

fn check_learning_rate(what: &'static str, value: f64) -> Result<(), OptimError> {
    if value >= 0.0 && value.is_finite() { Ok(()) } else { Err(OptimError::InvalidLearningRate { what, value }) }
}

fn check_finite(what: &'static str, grads: &[f32]) -> Result<(), OptimError> {
    match grads.iter().enumerate().find(|(_, g)| !g.is_finite()) {
        Some((index, &value)) => Err(OptimError::NonFiniteGradient { what, index, value }),
        None => Ok(()),
    }
}

fn check_len(what: &'static str, expected: usize, actual: usize) -> Result<(), OptimError> {
    if expected == actual { Ok(()) } else { Err(OptimError::LengthMismatch { what, expected, actual }) }
}

// ---------------------------------------------------------------------------------------------
// Camera pose.

/// A camera-to-world pose as the optimiser sees it: position (m) and unit quaternion (w, x, y, z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseParams {
    pub position_m: [f32; 3],
    pub quaternion_wxyz: [f32; 4],
}

impl PoseParams {
    /// From a world-from-camera isometry.
    #[must_use]
    pub fn from_isometry(world_from_camera: &Isometry3<f32>) -> Self {
        let t = world_from_camera.translation.vector;
        let q = world_from_camera.rotation.quaternion();
        Self { position_m: [t.x, t.y, t.z], quaternion_wxyz: [q.w, q.i, q.j, q.k] }
    }

    /// The world-from-camera isometry (the quaternion is normalised).
    #[must_use]
    pub fn to_isometry(&self) -> Isometry3<f32> {
        let [w, x, y, z] = self.quaternion_wxyz;
        let [px, py, pz] = self.position_m;
        Isometry3::from_parts(Translation3::new(px, py, pz), UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)))
    }
}

/// Learning rates of the two pose groups.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseLearningRates {
    /// Step scale of the position, m per step.
    pub position_m: f64,
    /// Step scale of each raw quaternion component (about rad/2 per step for small steps).
    pub quaternion: f64,
}

/// Adam over a camera pose: position and quaternion are separate groups with their own rates.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseAdam {
    pub config: AdamConfig,
    pub learning_rates: PoseLearningRates,
    position: AdamGroup,
    quaternion: AdamGroup,
}

impl PoseAdam {
    #[must_use]
    pub fn new(config: AdamConfig, learning_rates: PoseLearningRates) -> Self {
        Self { config, learning_rates, position: AdamGroup::new(3), quaternion: AdamGroup::new(4) }
    }

    /// Steps taken so far.
    #[must_use]
    pub fn steps(&self) -> u64 {
        self.position.steps()
    }

    /// One step: Adam on `p` and on the raw `q`, then `q /= |q|`. `grad_quaternion_wxyz` is the
    /// gradient with respect to the quaternion as stored (w, x, y, z), of a loss that normalises
    /// `q` on use (as the renderer does), so it has no component along `q`; a radial component
    /// would, through Adam's per-coordinate scaling, bias the rotation. The pose is unchanged
    /// on error.
    pub fn step(&mut self, pose: &mut PoseParams, grad_position: [f32; 3], grad_quaternion_wxyz: [f32; 4]) -> Result<(), OptimError> {
        let mut next = *pose;
        let (mut position, mut quaternion) = (self.position.clone(), self.quaternion.clone());
        position.step("pose position", &self.config, self.learning_rates.position_m, &mut next.position_m, &grad_position)?;
        quaternion.step("pose quaternion", &self.config, self.learning_rates.quaternion, &mut next.quaternion_wxyz, &grad_quaternion_wxyz)?;
        let norm = next.quaternion_wxyz.iter().map(|&c| f64::from(c) * f64::from(c)).sum::<f64>().sqrt();
        if !(norm > 0.0) || !norm.is_finite() {
            return Err(OptimError::DegenerateQuaternion);
        }
        for c in &mut next.quaternion_wxyz {
            *c = (f64::from(*c) / norm) as f32;
        }
        *pose = next;
        self.position = position;
        self.quaternion = quaternion;
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Gaussian parameters.

/// Learning rates per Gaussian parameter class.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GaussianLearningRates {
    /// Means, m per step (3DGS scales its 1.6e-4 by the scene extent; do that here too).
    pub means_m: f64,
    pub log_scales: f64,
    pub rotations: f64,
    pub opacity_logits: f64,
    /// Degree-0 SH coefficients.
    pub sh_dc: f64,
    /// SH coefficients of degree >= 1.
    pub sh_rest: f64,
}

impl Default for GaussianLearningRates {
    /// The original 3DGS rates (means for a scene extent of 1 m).
    fn default() -> Self {
        Self { means_m: 1.6e-4, log_scales: 5e-3, rotations: 1e-3, opacity_logits: 5e-2, sh_dc: 2.5e-3, sh_rest: 2.5e-3 / 20.0 }
    }
}

/// Gradients of a loss with respect to the parameters of a [`GaussianSet`], borrowed from
/// wherever the backward pass keeps them. Every array has one entry per splat, except `sh`,
/// which is either one entry per splat (degree-0 only; higher coefficients are then left alone)
/// or shaped like [`GaussianSet::sh`] (all coefficients, splat-major).
#[derive(Debug, Clone, Copy)]
pub struct GaussianGradsRef<'a> {
    pub means: &'a [[f32; 3]],
    pub log_scales: &'a [[f32; 3]],
    pub rotations: &'a [[f32; 4]],
    pub opacity_logits: &'a [f32],
    pub sh: &'a [[f32; 3]],
}

/// Adam over every parameter class of a [`GaussianSet`] of fixed size (densification and
/// pruning need a new optimiser, or state surgery this type does not offer).
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianAdam {
    pub config: AdamConfig,
    pub learning_rates: GaussianLearningRates,
    splats: usize,
    coeffs_per_splat: usize,
    means: AdamGroup,
    log_scales: AdamGroup,
    rotations: AdamGroup,
    opacity_logits: AdamGroup,
    sh_dc: AdamGroup,
    sh_rest: AdamGroup,
}

impl GaussianAdam {
    /// Zero state for the size of `set`.
    #[must_use]
    pub fn new(config: AdamConfig, learning_rates: GaussianLearningRates, set: &GaussianSet) -> Self {
        let n = set.len();
        let k = set.coeffs_per_splat();
        Self {
            config,
            learning_rates,
            splats: n,
            coeffs_per_splat: k,
            means: AdamGroup::new(3 * n),
            log_scales: AdamGroup::new(3 * n),
            rotations: AdamGroup::new(4 * n),
            opacity_logits: AdamGroup::new(n),
            sh_dc: AdamGroup::new(3 * n),
            sh_rest: AdamGroup::new(3 * n * k.saturating_sub(1)),
        }
    }

    /// One step on every class. Shapes, learning rates and gradients are all checked before
    /// anything changes, so on error the set and the state are untouched.
    pub fn step(&mut self, set: &mut GaussianSet, grads: &GaussianGradsRef<'_>) -> Result<(), OptimError> {
        let n = self.splats;
        let k = self.coeffs_per_splat;
        check_len("set means", n, set.means.len())?;
        check_len("set log-scales", n, set.log_scales.len())?;
        check_len("set rotations", n, set.rotations.len())?;
        check_len("set opacity logits", n, set.opacity_logits.len())?;
        check_len("set SH", n * k, set.sh.len())?;
        check_len("means gradient", n, grads.means.len())?;
        check_len("log-scale gradient", n, grads.log_scales.len())?;
        check_len("rotation gradient", n, grads.rotations.len())?;
        check_len("opacity-logit gradient", n, grads.opacity_logits.len())?;
        let sh_all = grads.sh.len() == n * k && k > 1;
        if !sh_all {
            check_len("SH gradient (one per splat, or shaped like the set's SH)", n, grads.sh.len())?;
        }
        let (cfg, lr) = (self.config, self.learning_rates);
        for (what, rate) in [
            ("means", lr.means_m),
            ("log-scales", lr.log_scales),
            ("rotations", lr.rotations),
            ("opacity logits", lr.opacity_logits),
            ("SH dc", lr.sh_dc),
            ("SH rest", lr.sh_rest),
        ] {
            check_learning_rate(what, rate)?;
        }
        check_finite("means", grads.means.as_flattened())?;
        check_finite("log-scales", grads.log_scales.as_flattened())?;
        check_finite("rotations", grads.rotations.as_flattened())?;
        check_finite("opacity logits", grads.opacity_logits)?;
        check_finite("SH", grads.sh.as_flattened())?;
        self.means.step("means", &cfg, lr.means_m, set.means.as_flattened_mut(), grads.means.as_flattened())?;
        self.log_scales.step("log-scales", &cfg, lr.log_scales, set.log_scales.as_flattened_mut(), grads.log_scales.as_flattened())?;
        self.rotations.step("rotations", &cfg, lr.rotations, set.rotations.as_flattened_mut(), grads.rotations.as_flattened())?;
        self.opacity_logits.step("opacity logits", &cfg, lr.opacity_logits, &mut set.opacity_logits, grads.opacity_logits)?;
        // SH: degree 0 is every k-th coefficient; gather, step, scatter.
        let stride = if sh_all { k } else { 1 };
        let mut dc: Vec<f32> = set.sh.iter().step_by(k).flat_map(|c| *c).collect();
        let dc_grad: Vec<f32> = grads.sh.iter().step_by(stride).flat_map(|c| *c).collect();
        self.sh_dc.step("SH dc", &cfg, lr.sh_dc, &mut dc, &dc_grad)?;
        for (dst, src) in set.sh.iter_mut().step_by(k).zip(dc.chunks_exact(3)) {
            dst.copy_from_slice(src);
        }
        if sh_all {
            let is_rest = |i: &usize| !i.is_multiple_of(k);
            let mut rest: Vec<f32> = (0..n * k).filter(is_rest).flat_map(|i| set.sh[i]).collect();
            let rest_grad: Vec<f32> = (0..n * k).filter(is_rest).flat_map(|i| grads.sh[i]).collect();
            self.sh_rest.step("SH rest", &cfg, lr.sh_rest, &mut rest, &rest_grad)?;
            for (i, src) in (0..n * k).filter(is_rest).zip(rest.chunks_exact(3)) {
                set.sh[i].copy_from_slice(src);
            }
        }
        Ok(())
    }
}
