//! Image losses with exact analytic gradients with respect to the rendered image.
//!
//! Conventions shared by every function here:
//! - Images are row-major, `width * height` pixels, `index = y * width + x`; colour images are
//!   `&[[f32; 3]]` (linear 0..1 values, data range 1), single-channel images `&[f32]`.
//! - The first image argument is always the *rendered* one (the one gradients are taken with
//!   respect to), the second the target/measurement.
//! - Values are returned as `f64` (sums are accumulated in `f64`); gradients as `f32`, shaped
//!   like the rendered image, ready for the rasteriser's backward pass.
//! - "L2" / `||a - b||^2` means the **mean** of the squared differences over all pixels (and over
//!   the three channels for colour), i.e. the MSE, as 3DGS-style trainers use it; "L1" the mean
//!   absolute difference. Means make the loss weights independent of the image size.
//!
//! SSIM follows scikit-image's `structural_similarity(a, b, gaussian_weights=True, sigma=1.5,
//! use_sample_covariance=False, data_range=1)` (checked against its 0.26 source):
//! - local statistics with scipy's `gaussian_filter(sigma=1.5, truncate=3.5, mode='reflect')`,
//!   a separable 11-tap kernel `exp(-x^2 / (2 * 1.5^2))`, x = -5..=5, normalised to sum 1;
//!   'reflect' repeats the edge pixel (`d c b a | a b c d | d c b a`);
//! - population (co)variances `E[xy] - E[x]E[y]`, C1 = (0.01)^2, C2 = (0.03)^2;
//! - the SSIM map is averaged after cropping `(11 - 1) / 2 = 5` pixels from every border, so
//!   an image must be at least 11 x 11 (skimage's own minimum); for colour the result is the
//!   mean of the three per-channel means (skimage's `channel_axis`).
//!
//! Because of that crop, the averaged SSIM never reads a reflected pixel: every window centred
//! in the cropped region lies inside the image. The border mode still matters for the full
//! SSIM map ([`ssim_map_gray`]), and is implemented (and its adjoint) for that reason.

use rayon::prelude::*;

/// Standard deviation of the SSIM window, pixels.
pub const SSIM_SIGMA_PX: f64 = 1.5;
/// Radius of the SSIM window, pixels: `int(3.5 * 1.5 + 0.5)` as in scipy.
pub const SSIM_RADIUS_PX: usize = 5;
/// Side of the SSIM window, pixels; also the smallest image side SSIM accepts.
pub const SSIM_WINDOW_PX: usize = 2 * SSIM_RADIUS_PX + 1;
/// SSIM's luminance constant `(K1 * data_range)^2` with K1 = 0.01, data range 1.
pub const SSIM_C1: f64 = 0.01 * 0.01;
/// SSIM's contrast constant `(K2 * data_range)^2` with K2 = 0.03, data range 1.
pub const SSIM_C2: f64 = 0.03 * 0.03;

/// Invalid inputs to a loss.
#[derive(Debug, thiserror::Error, Clone, PartialEq, Eq)]
pub enum LossError {
    #[error("{what} has {actual} pixels, expected {expected}")]
    LengthMismatch { what: &'static str, expected: usize, actual: usize },
    #[error("{what} is empty")]
    Empty { what: &'static str },
    #[error("image size {width_px} x {height_px} overflows usize")]
    SizeOverflow { width_px: usize, height_px: usize },
    #[error("SSIM needs images of at least {min_px} x {min_px} pixels, got {width_px} x {height_px}")]
    TooSmallForSsim { width_px: usize, height_px: usize, min_px: usize },
}

/// A loss value and its gradient with respect to the rendered image (same shape).
#[derive(Debug, Clone, PartialEq)]
pub struct LossGrad<P> {
    pub value: f64,
    pub grad: Vec<P>,
}

fn check_len(what: &'static str, expected: usize, actual: usize) -> Result<(), LossError> {
    if expected == actual { Ok(()) } else { Err(LossError::LengthMismatch { what, expected, actual }) }
}

fn check_ssim_size(width_px: usize, height_px: usize) -> Result<(), LossError> {
    if width_px < SSIM_WINDOW_PX || height_px < SSIM_WINDOW_PX {
        return Err(LossError::TooSmallForSsim { width_px, height_px, min_px: SSIM_WINDOW_PX });
    }
    Ok(())
}

fn pixel_count(width_px: usize, height_px: usize) -> Result<usize, LossError> {
    width_px.checked_mul(height_px).ok_or(LossError::SizeOverflow { width_px, height_px })
}

// ---------------------------------------------------------------------------------------------
// Separable Gaussian filtering with scipy's 'reflect' border, and its adjoint.

/// scipy's `_gaussian_kernel1d(1.5, 0, 5)`.
fn gaussian_kernel() -> [f64; SSIM_WINDOW_PX] {
    let mut k = [0.0; SSIM_WINDOW_PX];
    let mut sum = 0.0;
    for (t, w) in k.iter_mut().enumerate() {
        let x = t as f64 - SSIM_RADIUS_PX as f64;
        *w = (-0.5 / (SSIM_SIGMA_PX * SSIM_SIGMA_PX) * x * x).exp();
        sum += *w;
    }
    for w in &mut k {
        *w /= sum;
    }
    k
}

/// scipy's 'reflect' (half-sample symmetric) index for any `i`, `n >= 1`.
fn reflect(i: isize, n: usize) -> usize {
    let period = 2 * n as isize;
    let m = i.rem_euclid(period) as usize;
    if m >= n { 2 * n - 1 - m } else { m }
}

/// Taps of the 1-D reflect-padded correlation along one axis of length `n`: `gather[i]` lists
/// the (source index, weight) pairs output `i` sums; `scatter[j]` lists the (output index,
/// weight) pairs that read source `j` (the transpose, used by the adjoint).
struct Taps {
    gather: Vec<[(usize, f64); SSIM_WINDOW_PX]>,
    scatter: Vec<Vec<(usize, f64)>>,
}

impl Taps {
    fn new(n: usize, kernel: &[f64; SSIM_WINDOW_PX]) -> Self {
        let mut gather = vec![[(0, 0.0); SSIM_WINDOW_PX]; n];
        let mut scatter = vec![Vec::with_capacity(SSIM_WINDOW_PX); n];
        for (i, taps) in gather.iter_mut().enumerate() {
            for (t, tap) in taps.iter_mut().enumerate() {
                let j = reflect(i as isize + t as isize - SSIM_RADIUS_PX as isize, n);
                *tap = (j, kernel[t]);
                scatter[j].push((i, kernel[t]));
            }
        }
        Self { gather, scatter }
    }
}

/// Precomputed filter geometry for one image size.
struct Filter {
    width_px: usize,
    height_px: usize,
    kernel: [f64; SSIM_WINDOW_PX],
    rows: Taps,
    cols: Taps,
}

impl Filter {
    fn new(width_px: usize, height_px: usize) -> Self {
        let kernel = gaussian_kernel();
        Self { width_px, height_px, kernel, rows: Taps::new(height_px, &kernel), cols: Taps::new(width_px, &kernel) }
    }

    /// Columns whose 11 taps lie inside the row (no reflection): `r..w-r`.
    fn interior_cols(&self) -> std::ops::Range<usize> {
        SSIM_RADIUS_PX..self.width_px.saturating_sub(SSIM_RADIUS_PX).max(SSIM_RADIUS_PX)
    }

    /// `out = G src`, where G is the separable reflect-padded Gaussian (scipy `gaussian_filter`).
    fn apply(&self, src: &[f64], out: &mut [f64]) {
        let w = self.width_px;
        let mut tmp = vec![0.0; src.len()];
        // Horizontal pass (rows are independent).
        tmp.par_chunks_mut(w).zip(src.par_chunks(w)).for_each(|(dst, row)| {
            for x in (0..w).filter(|x| !self.interior_cols().contains(x)) {
                dst[x] = self.cols.gather[x].iter().map(|&(j, k)| k * row[j]).sum();
            }
            let inner = self.interior_cols();
            let n_inner = inner.len();
            let d = &mut dst[inner.clone()];
            d.fill(0.0);
            for (t, &k) in self.kernel.iter().enumerate() {
                for (o, &s) in d.iter_mut().zip(&row[t..t + n_inner]) {
                    *o += k * s;
                }
            }
        });
        // Vertical pass (each output row is a weighted sum of 11 rows of `tmp`).
        out.par_chunks_mut(w).enumerate().for_each(|(y, dst)| {
            dst.fill(0.0);
            for &(yy, k) in &self.rows.gather[y] {
                for (o, &s) in dst.iter_mut().zip(&tmp[yy * w..(yy + 1) * w]) {
                    *o += k * s;
                }
            }
        });
    }

    /// `out = G^T g`, the adjoint of [`Filter::apply`] (reflected taps fold back onto the pixel
    /// they read).
    fn apply_adjoint(&self, g: &[f64], out: &mut [f64]) {
        let w = self.width_px;
        let mut tmp = vec![0.0; g.len()];
        // Adjoint of the vertical pass: a gather over the transposed row taps.
        tmp.par_chunks_mut(w).enumerate().for_each(|(yy, dst)| {
            dst.fill(0.0);
            for &(y, k) in &self.rows.scatter[yy] {
                for (o, &s) in dst.iter_mut().zip(&g[y * w..(y + 1) * w]) {
                    *o += k * s;
                }
            }
        });
        // Adjoint of the horizontal pass: a scatter within each row.
        out.par_chunks_mut(w).zip(tmp.par_chunks(w)).for_each(|(dst, row)| {
            dst.fill(0.0);
            let inner = self.interior_cols();
            let n_inner = inner.len();
            for (t, &k) in self.kernel.iter().enumerate() {
                for (o, &s) in dst[t..t + n_inner].iter_mut().zip(&row[inner.clone()]) {
                    *o += k * s;
                }
            }
            for x in (0..w).filter(|x| !inner.contains(x)) {
                for &(j, k) in &self.cols.gather[x] {
                    dst[j] += k * row[x];
                }
            }
        });
    }
}

// ---------------------------------------------------------------------------------------------
// SSIM core (f64, one channel).

/// Local statistics and the SSIM map of one channel.
struct SsimStats {
    mu_x: Vec<f64>,
    mu_y: Vec<f64>,
    /// `A1 = 2 mu_x mu_y + C1`, `A2 = 2 cov_xy + C2`, `B1 = mu_x^2 + mu_y^2 + C1`,
    /// `B2 = var_x + var_y + C2`.
    a1: Vec<f64>,
    a2: Vec<f64>,
    b1: Vec<f64>,
    b2: Vec<f64>,
    map: Vec<f64>,
}

fn ssim_stats(filter: &Filter, x: &[f64], y: &[f64]) -> SsimStats {
    let n = x.len();
    let filt = |v: Vec<f64>| {
        let mut out = vec![0.0; n];
        filter.apply(&v, &mut out);
        out
    };
    let mu_x = filt(x.to_vec());
    let mu_y = filt(y.to_vec());
    let e_xx = filt(x.iter().map(|v| v * v).collect());
    let e_yy = filt(y.iter().map(|v| v * v).collect());
    let e_xy = filt(x.iter().zip(y).map(|(a, b)| a * b).collect());
    let (mut a1, mut a2, mut b1, mut b2, mut map) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    for p in 0..n {
        let (mx, my) = (mu_x[p], mu_y[p]);
        let var_x = e_xx[p] - mx * mx;
        let var_y = e_yy[p] - my * my;
        let cov = e_xy[p] - mx * my;
        a1[p] = 2.0 * mx * my + SSIM_C1;
        a2[p] = 2.0 * cov + SSIM_C2;
        b1[p] = mx * mx + my * my + SSIM_C1;
        b2[p] = var_x + var_y + SSIM_C2;
        map[p] = a1[p] * a2[p] / (b1[p] * b2[p]);
    }
    SsimStats { mu_x, mu_y, a1, a2, b1, b2, map }
}

/// The pixels the mean SSIM averages: `pad..w-pad` x `pad..h-pad`.
fn crop_ranges(width_px: usize, height_px: usize) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
    (SSIM_RADIUS_PX..width_px - SSIM_RADIUS_PX, SSIM_RADIUS_PX..height_px - SSIM_RADIUS_PX)
}

fn cropped_mean(map: &[f64], width_px: usize, height_px: usize) -> f64 {
    let (xs, ys) = crop_ranges(width_px, height_px);
    let count = xs.len() * ys.len();
    let sum: f64 = ys.map(|y| map[y * width_px + xs.start..y * width_px + xs.end].iter().sum::<f64>()).sum();
    sum / count as f64
}

/// Mean SSIM of one channel and, if asked, its gradient with respect to `x`. Sizes checked by
/// the caller.
fn ssim_channel(filter: &Filter, x: &[f64], y: &[f64], want_grad: bool) -> (f64, Option<Vec<f64>>) {
    let (w, h) = (filter.width_px, filter.height_px);
    let s = ssim_stats(filter, x, y);
    let value = cropped_mean(&s.map, w, h);
    if !want_grad {
        return (value, None);
    }
    // d(mean)/d(map) = 1/count inside the crop, 0 outside. Chain through the filtered moments
    // mu_x = G x, E_xx = G x^2, E_xy = G (x y):
    //   dS/dmu_x = 2 mu_y (A2 - A1) / D + 2 mu_x S (1/B2 - 1/B1),  D = B1 B2,
    //   dS/dE_xx = -S / B2,   dS/dE_xy = 2 A1 / D,
    // and dL/dx = G^T(dL/dmu_x) + 2 x G^T(dL/dE_xx) + y G^T(dL/dE_xy).
    let n = x.len();
    let (xs, ys) = crop_ranges(w, h);
    let inv_count = 1.0 / (xs.len() * ys.len()) as f64;
    let (mut g_mu, mut g_xx, mut g_xy) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    for yy in ys {
        for xx in xs.clone() {
            let p = yy * w + xx;
            let d = s.b1[p] * s.b2[p];
            let sv = s.map[p];
            g_mu[p] = inv_count * (2.0 * s.mu_y[p] * (s.a2[p] - s.a1[p]) / d + 2.0 * s.mu_x[p] * sv * (1.0 / s.b2[p] - 1.0 / s.b1[p]));
            g_xx[p] = inv_count * (-sv / s.b2[p]);
            g_xy[p] = inv_count * (2.0 * s.a1[p] / d);
        }
    }
    let mut t_mu = vec![0.0; n];
    let mut t_xx = vec![0.0; n];
    let mut t_xy = vec![0.0; n];
    filter.apply_adjoint(&g_mu, &mut t_mu);
    filter.apply_adjoint(&g_xx, &mut t_xx);
    filter.apply_adjoint(&g_xy, &mut t_xy);
    let grad = (0..n).map(|p| t_mu[p] + 2.0 * x[p] * t_xx[p] + y[p] * t_xy[p]).collect();
    (value, Some(grad))
}

fn ssim_checked(rendered: &[f64], target: &[f64], width_px: usize, height_px: usize) -> Result<Filter, LossError> {
    let n = pixel_count(width_px, height_px)?;
    check_len("rendered image", n, rendered.len())?;
    check_len("target image", n, target.len())?;
    check_ssim_size(width_px, height_px)?;
    Ok(Filter::new(width_px, height_px))
}

/// Mean SSIM of two single-channel `f64` images and its gradient with respect to `rendered`
/// (the core the `f32` functions use; public so tests can take finite differences in `f64`).
pub fn ssim_gray_f64(rendered: &[f64], target: &[f64], width_px: usize, height_px: usize) -> Result<LossGrad<f64>, LossError> {
    let filter = ssim_checked(rendered, target, width_px, height_px)?;
    let (value, grad) = ssim_channel(&filter, rendered, target, true);
    Ok(LossGrad { value, grad: grad.unwrap_or_default() })
}

fn to_f64(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&a| f64::from(a)).collect()
}

fn channel_f64(v: &[[f32; 3]], c: usize) -> Vec<f64> {
    v.iter().map(|p| f64::from(p[c])).collect()
}

/// Mean SSIM of two single-channel images (skimage convention, see the module docs).
pub fn ssim_gray(rendered: &[f32], target: &[f32], width_px: usize, height_px: usize) -> Result<f64, LossError> {
    let (x, y) = (to_f64(rendered), to_f64(target));
    let filter = ssim_checked(&x, &y, width_px, height_px)?;
    Ok(ssim_channel(&filter, &x, &y, false).0)
}

/// Mean SSIM of two single-channel images and `d SSIM / d rendered`.
pub fn ssim_gray_with_grad(rendered: &[f32], target: &[f32], width_px: usize, height_px: usize) -> Result<LossGrad<f32>, LossError> {
    let r = ssim_gray_f64(&to_f64(rendered), &to_f64(target), width_px, height_px)?;
    Ok(LossGrad { value: r.value, grad: r.grad.iter().map(|&g| g as f32).collect() })
}

/// The full (uncropped) SSIM map of two single-channel images, as skimage's `full=True` returns.
pub fn ssim_map_gray(rendered: &[f32], target: &[f32], width_px: usize, height_px: usize) -> Result<Vec<f64>, LossError> {
    let (x, y) = (to_f64(rendered), to_f64(target));
    let filter = ssim_checked(&x, &y, width_px, height_px)?;
    Ok(ssim_stats(&filter, &x, &y).map)
}

/// The RGB mean SSIM; the gradient is empty unless `want_grad`.
fn ssim_rgb_impl(rendered: &[[f32; 3]], target: &[[f32; 3]], width_px: usize, height_px: usize, want_grad: bool) -> Result<LossGrad<[f32; 3]>, LossError> {
    let n = pixel_count(width_px, height_px)?;
    check_len("rendered image", n, rendered.len())?;
    check_len("target image", n, target.len())?;
    check_ssim_size(width_px, height_px)?;
    let filter = Filter::new(width_px, height_px);
    let per_channel: Vec<(f64, Option<Vec<f64>>)> = (0..3).into_par_iter().map(|c| ssim_channel(&filter, &channel_f64(rendered, c), &channel_f64(target, c), want_grad)).collect();
    let value = per_channel.iter().map(|(v, _)| v).sum::<f64>() / 3.0;
    if !want_grad {
        return Ok(LossGrad { value, grad: Vec::new() });
    }
    let mut grad = vec![[0.0f32; 3]; n];
    for (c, (_, g)) in per_channel.iter().enumerate() {
        if let Some(g) = g {
            for (dst, &v) in grad.iter_mut().zip(g) {
                dst[c] = (v / 3.0) as f32;
            }
        }
    }
    Ok(LossGrad { value, grad })
}

/// Mean SSIM of two RGB images: the mean over the channels of each channel's mean SSIM.
pub fn ssim_rgb(rendered: &[[f32; 3]], target: &[[f32; 3]], width_px: usize, height_px: usize) -> Result<f64, LossError> {
    Ok(ssim_rgb_impl(rendered, target, width_px, height_px, false)?.value)
}

/// Mean SSIM of two RGB images and `d SSIM / d rendered` per pixel and channel.
pub fn ssim_rgb_with_grad(rendered: &[[f32; 3]], target: &[[f32; 3]], width_px: usize, height_px: usize) -> Result<LossGrad<[f32; 3]>, LossError> {
    ssim_rgb_impl(rendered, target, width_px, height_px, true)
}

// ---------------------------------------------------------------------------------------------
// L1, L2 (MSE), PSNR.

fn unflatten(flat: &[f32]) -> Vec<[f32; 3]> {
    flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

fn check_pair(rendered: usize, target: usize) -> Result<(), LossError> {
    check_len("target image", rendered, target)?;
    if rendered == 0 {
        return Err(LossError::Empty { what: "rendered image" });
    }
    Ok(())
}

/// Mean absolute difference over all values and its gradient `sign(r - t) / n` (0 where equal).
pub fn l1_loss(rendered: &[f32], target: &[f32]) -> Result<LossGrad<f32>, LossError> {
    check_pair(rendered.len(), target.len())?;
    let inv_n = 1.0 / rendered.len() as f64;
    let sum: f64 = rendered.iter().zip(target).map(|(&r, &t)| (f64::from(r) - f64::from(t)).abs()).sum();
    let grad = rendered
        .iter()
        .zip(target)
        .map(|(&r, &t)| {
            let d = f64::from(r) - f64::from(t);
            if d > 0.0 {
                inv_n as f32
            } else if d < 0.0 {
                -inv_n as f32
            } else {
                0.0
            }
        })
        .collect();
    Ok(LossGrad { value: sum * inv_n, grad })
}

/// [`l1_loss`] over the three channels of every pixel (mean over `3 * pixels` values).
pub fn l1_loss_rgb(rendered: &[[f32; 3]], target: &[[f32; 3]]) -> Result<LossGrad<[f32; 3]>, LossError> {
    let r = l1_loss(rendered.as_flattened(), target.as_flattened())?;
    Ok(LossGrad { value: r.value, grad: unflatten(&r.grad) })
}

/// Mean squared difference over all values (MSE) and its gradient `2 (r - t) / n`.
pub fn l2_loss(rendered: &[f32], target: &[f32]) -> Result<LossGrad<f32>, LossError> {
    check_pair(rendered.len(), target.len())?;
    let inv_n = 1.0 / rendered.len() as f64;
    let sum: f64 = rendered.iter().zip(target).map(|(&r, &t)| (f64::from(r) - f64::from(t)).powi(2)).sum();
    let grad = rendered.iter().zip(target).map(|(&r, &t)| (2.0 * (f64::from(r) - f64::from(t)) * inv_n) as f32).collect();
    Ok(LossGrad { value: sum * inv_n, grad })
}

/// [`l2_loss`] over the three channels of every pixel (mean over `3 * pixels` values).
pub fn l2_loss_rgb(rendered: &[[f32; 3]], target: &[[f32; 3]]) -> Result<LossGrad<[f32; 3]>, LossError> {
    let r = l2_loss(rendered.as_flattened(), target.as_flattened())?;
    Ok(LossGrad { value: r.value, grad: unflatten(&r.grad) })
}

/// A depth loss over the pixels with a valid measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct MaskedLoss {
    /// Mean over the valid pixels (0 when there are none).
    pub value: f64,
    /// Gradient with respect to the rendered depth; 0 at invalid pixels.
    pub grad: Vec<f32>,
    /// Number of pixels with a valid measurement.
    pub valid_px: usize,
}

/// Whether a measured depth counts: finite and > 0 (sensors write 0 where they have no return).
#[must_use]
pub fn depth_is_valid(measured_depth_m: f32) -> bool {
    measured_depth_m.is_finite() && measured_depth_m > 0.0
}

/// Mean squared depth error (m^2) over the pixels whose measured depth is valid
/// ([`depth_is_valid`]); gradient `2 (r - d) / valid_px` there and 0 elsewhere. With no valid
/// pixel the value and gradient are 0.
pub fn masked_depth_l2_loss(rendered_depth_m: &[f32], measured_depth_m: &[f32]) -> Result<MaskedLoss, LossError> {
    check_pair(rendered_depth_m.len(), measured_depth_m.len())?;
    let valid_px = measured_depth_m.iter().filter(|&&d| depth_is_valid(d)).count();
    if valid_px == 0 {
        return Ok(MaskedLoss { value: 0.0, grad: vec![0.0; rendered_depth_m.len()], valid_px });
    }
    let inv_n = 1.0 / valid_px as f64;
    let mut sum = 0.0;
    let grad = rendered_depth_m
        .iter()
        .zip(measured_depth_m)
        .map(|(&r, &d)| {
            if depth_is_valid(d) {
                let diff = f64::from(r) - f64::from(d);
                sum += diff * diff;
                (2.0 * diff * inv_n) as f32
            } else {
                0.0
            }
        })
        .collect();
    Ok(MaskedLoss { value: sum * inv_n, grad, valid_px })
}

/// PSNR in dB, `10 log10(data_range^2 / MSE)`, over all values; `+inf` for identical images.
pub fn psnr_db(rendered: &[f32], target: &[f32], data_range: f64) -> Result<f64, LossError> {
    check_pair(rendered.len(), target.len())?;
    let mse = rendered.iter().zip(target).map(|(&r, &t)| (f64::from(r) - f64::from(t)).powi(2)).sum::<f64>() / rendered.len() as f64;
    Ok(10.0 * (data_range * data_range / mse).log10())
}

/// [`psnr_db`] of two RGB images with data range 1 (MSE over all three channels).
pub fn psnr_rgb_db(rendered: &[[f32; 3]], target: &[[f32; 3]]) -> Result<f64, LossError> {
    psnr_db(rendered.as_flattened(), target.as_flattened(), 1.0)
}

// ---------------------------------------------------------------------------------------------
// The paper's backend loss.

/// Weights of the backend loss `L_g = l1 (l ||I~ - I||^2 + (1 - l)(1 - SSIM(I~, I))) + l2 ||D~ - D||^2`
/// (paper eq. for L_g; defaults `{l, l1, l2} = {0.2, 1.0, 0.7}`, paper sec. 4.1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BackendLossWeights {
    /// `l`: share of the colour MSE against `1 - SSIM` inside the photometric term.
    pub colour_mse_share: f64,
    /// `l1`: weight of the photometric term.
    pub photometric: f64,
    /// `l2`: weight of the depth term, per m^2 of mean squared depth error.
    pub depth_per_m2: f64,
}

impl Default for BackendLossWeights {
    fn default() -> Self {
        Self { colour_mse_share: 0.2, photometric: 1.0, depth_per_m2: 0.7 }
    }
}

/// The backend loss, its parts and its gradients.
#[derive(Debug, Clone, PartialEq)]
pub struct BackendLoss {
    pub total: f64,
    /// `||I~ - I||^2`: mean over pixels and channels of the squared colour difference.
    pub colour_mse: f64,
    /// `SSIM(I~, I)`: mean over channels of the cropped mean SSIM (skimage convention).
    pub ssim: f64,
    /// `||D~ - D||^2`: mean over valid-depth pixels of the squared depth difference, m^2.
    pub depth_mse_m2: f64,
    /// Pixels with a valid measured depth (finite, > 0); the others are ignored.
    pub valid_depth_px: usize,
    /// `dL/dI~` per pixel and channel.
    pub grad_colour: Vec<[f32; 3]>,
    /// `dL/dD~` per pixel, 1/m (0 at invalid-depth pixels).
    pub grad_depth_per_m: Vec<f32>,
}

/// The paper's backend (mapping) loss `L_g` of a rendered colour + depth image against an RGB-D
/// observation, with its gradients with respect to the rendered colour and depth.
///
/// `||.||^2` are means (see [`BackendLoss`]); depth pixels whose measured depth is 0 (or not
/// finite) are left out of the depth mean and get zero gradient.
pub fn backend_loss(
    rendered_rgb: &[[f32; 3]],
    target_rgb: &[[f32; 3]],
    rendered_depth_m: &[f32],
    measured_depth_m: &[f32],
    width_px: usize,
    height_px: usize,
    weights: &BackendLossWeights,
) -> Result<BackendLoss, LossError> {
    let n = pixel_count(width_px, height_px)?;
    check_len("rendered colour", n, rendered_rgb.len())?;
    check_len("rendered depth", n, rendered_depth_m.len())?;
    check_len("measured depth", n, measured_depth_m.len())?;
    let mse = l2_loss_rgb(rendered_rgb, target_rgb)?;
    let ssim = ssim_rgb_with_grad(rendered_rgb, target_rgb, width_px, height_px)?;
    let depth = masked_depth_l2_loss(rendered_depth_m, measured_depth_m)?;
    let w = weights;
    let total = w.photometric * (w.colour_mse_share * mse.value + (1.0 - w.colour_mse_share) * (1.0 - ssim.value)) + w.depth_per_m2 * depth.value;
    let k_mse = w.photometric * w.colour_mse_share;
    let k_ssim = -w.photometric * (1.0 - w.colour_mse_share);
    let grad_colour = mse
        .grad
        .iter()
        .zip(&ssim.grad)
        .map(|(gm, gs)| std::array::from_fn(|c| (k_mse * f64::from(gm[c]) + k_ssim * f64::from(gs[c])) as f32))
        .collect();
    let grad_depth_per_m = depth.grad.iter().map(|&g| (w.depth_per_m2 * f64::from(g)) as f32).collect();
    Ok(BackendLoss { total, colour_mse: mse.value, ssim: ssim.value, depth_mse_m2: depth.value, valid_depth_px: depth.valid_px, grad_colour, grad_depth_per_m })
}
