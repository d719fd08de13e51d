//! The Gaussian set: structure of arrays in the parametrisation 3DGS trains and stores
//! (log-scales, logit opacities, unnormalised w-x-y-z quaternions, SH coefficients).

use crate::math::{covariance_3d, quat_to_rotation, sigmoid};
use crate::sh;

/// Problems with Gaussian parameters, naming the splat and the field.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GaussianError {
    #[error("splat {index}: {field} is not finite ({value})")]
    NotFinite { index: usize, field: &'static str, value: f32 },
    #[error("splat {index}: quaternion is zero (or its norm is not finite)")]
    ZeroQuaternion { index: usize },
    #[error("array {field} has {actual} entries, expected {expected}")]
    LengthMismatch { field: &'static str, expected: usize, actual: usize },
    #[error("SH degree {0} is not supported (0 to 3)")]
    UnsupportedShDegree(u32),
}

/// A set of 3D Gaussians. Every array has one entry per splat, except `sh`, which has
/// `sh::coeff_count(sh_degree)` RGB coefficients per splat, splat-major (`sh[i * K + k]`).
/// Serialised with each array as base64 little-endian bytes ([`crate::pixels`]): exact, and
/// `+inf` logits survive (JSON numbers cannot hold them).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GaussianSet {
    #[serde(with = "crate::pixels")]
    pub means: Vec<[f32; 3]>,
    /// Rotation quaternions as (w, x, y, z); normalised on use.
    #[serde(with = "crate::pixels")]
    pub rotations: Vec<[f32; 4]>,
    /// Natural log of the per-axis standard deviations.
    #[serde(with = "crate::pixels")]
    pub log_scales: Vec<[f32; 3]>,
    /// Opacity before the sigmoid; `+inf` (opacity 1) occurs in real files.
    #[serde(with = "crate::pixels")]
    pub opacity_logits: Vec<f32>,
    pub sh_degree: u32,
    #[serde(with = "crate::pixels")]
    pub sh: Vec<[f32; 3]>,
    /// Optional semantic label per splat.
    #[serde(with = "crate::pixels::option")]
    pub labels: Option<Vec<u32>>,
}

impl GaussianSet {
    /// An empty set with the given SH degree.
    #[must_use]
    pub fn with_sh_degree(sh_degree: u32) -> Self {
        Self { sh_degree, ..Self::default() }
    }

    #[must_use]
    pub fn len(&self) -> usize {
        self.means.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.means.is_empty()
    }

    /// SH coefficients per splat and channel.
    #[must_use]
    pub fn coeffs_per_splat(&self) -> usize {
        sh::coeff_count(self.sh_degree)
    }

    /// The SH coefficients of splat `i`.
    #[must_use]
    pub fn sh_of(&self, i: usize) -> &[[f32; 3]] {
        let k = self.coeffs_per_splat();
        &self.sh[i * k..(i + 1) * k]
    }

    /// Appends a splat with a plain RGB colour (stored as SH degree 0 plus zero higher bands).
    pub fn push_rgb(&mut self, mean: [f32; 3], rotation: [f32; 4], log_scale: [f32; 3], opacity_logit: f32, rgb: [f32; 3]) {
        self.means.push(mean);
        self.rotations.push(rotation);
        self.log_scales.push(log_scale);
        self.opacity_logits.push(opacity_logit);
        self.sh.push(sh::dc_from_rgb(rgb));
        for _ in 1..self.coeffs_per_splat() {
            self.sh.push([0.0; 3]);
        }
        if let Some(labels) = &mut self.labels {
            labels.push(0);
        }
    }

    /// Checks the array lengths and the SH degree only (the renderers skip splats with NaN or
    /// infinite parameters, so they need no more).
    pub fn validate_layout(&self) -> Result<(), GaussianError> {
        let n = self.len();
        if self.sh_degree > 3 {
            return Err(GaussianError::UnsupportedShDegree(self.sh_degree));
        }
        let check_len = |field, actual| {
            if actual == n { Ok(()) } else { Err(GaussianError::LengthMismatch { field, expected: n, actual }) }
        };
        check_len("rotations", self.rotations.len())?;
        check_len("log_scales", self.log_scales.len())?;
        check_len("opacity_logits", self.opacity_logits.len())?;
        if let Some(labels) = &self.labels {
            check_len("labels", labels.len())?;
        }
        let k = self.coeffs_per_splat();
        if self.sh.len() != n * k {
            return Err(GaussianError::LengthMismatch { field: "sh", expected: n * k, actual: self.sh.len() });
        }
        Ok(())
    }

    /// Checks array lengths, finiteness (opacity logits may be +/-inf) and quaternions.
    pub fn validate(&self) -> Result<(), GaussianError> {
        self.validate_layout()?;
        let n = self.len();
        for i in 0..n {
            let finite = |field: &'static str, values: &[f32]| {
                values.iter().find(|v| !v.is_finite()).map_or(Ok(()), |&value| Err(GaussianError::NotFinite { index: i, field, value }))
            };
            finite("mean", &self.means[i])?;
            finite("rotation", &self.rotations[i])?;
            finite("log_scale", &self.log_scales[i])?;
            if self.opacity_logits[i].is_nan() {
                return Err(GaussianError::NotFinite { index: i, field: "opacity", value: f32::NAN });
            }
            for c in self.sh_of(i) {
                finite("sh", c)?;
            }
            if quat_to_rotation(self.rotations[i]).is_none() {
                return Err(GaussianError::ZeroQuaternion { index: i });
            }
        }
        Ok(())
    }

    /// Opacity in [0, 1] of splat `i`.
    #[must_use]
    pub fn opacity(&self, i: usize) -> f32 {
        sigmoid(self.opacity_logits[i])
    }

    /// World covariance of splat `i` (upper triangle), or `None` for an invalid quaternion.
    #[must_use]
    pub fn covariance(&self, i: usize) -> Option<[f32; 6]> {
        let r = quat_to_rotation(self.rotations[i])?;
        Some(covariance_3d(&r, self.log_scales[i].map(f32::exp)))
    }

    /// Axis-aligned bounds of the means, or `None` for an empty set.
    #[must_use]
    pub fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        let first = *self.means.first()?;
        Some(self.means.iter().fold((first, first), |(mut lo, mut hi), m| {
            for a in 0..3 {
                lo[a] = lo[a].min(m[a]);
                hi[a] = hi[a].max(m[a]);
            }
            (lo, hi)
        }))
    }

    /// Bounds of the central `fraction` of the means per axis (robust to floaters).
    #[must_use]
    pub fn robust_bounds(&self, fraction: f32) -> Option<([f32; 3], [f32; 3])> {
        if self.is_empty() {
            return None;
        }
        let cut = ((1.0 - fraction.clamp(0.0, 1.0)) / 2.0 * self.len() as f32) as usize;
        let mut lo = [0.0; 3];
        let mut hi = [0.0; 3];
        for a in 0..3 {
            let mut v: Vec<f32> = self.means.iter().map(|m| m[a]).collect();
            v.sort_unstable_by(f32::total_cmp);
            lo[a] = v[cut.min(v.len() - 1)];
            hi[a] = v[(v.len() - 1).saturating_sub(cut)];
        }
        Some((lo, hi))
    }

    /// The splats at `indices`, in that order.
    #[must_use]
    pub fn subset(&self, indices: &[usize]) -> Self {
        let k = self.coeffs_per_splat();
        Self {
            means: indices.iter().map(|&i| self.means[i]).collect(),
            rotations: indices.iter().map(|&i| self.rotations[i]).collect(),
            log_scales: indices.iter().map(|&i| self.log_scales[i]).collect(),
            opacity_logits: indices.iter().map(|&i| self.opacity_logits[i]).collect(),
            sh_degree: self.sh_degree,
            sh: indices.iter().flat_map(|&i| self.sh[i * k..(i + 1) * k].iter().copied()).collect(),
            labels: self.labels.as_ref().map(|l| indices.iter().map(|&i| l[i]).collect()),
        }
    }
}
