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
//! in the cropped region lies inside the image (border pixels still get gradient, through the
//! windows that reach them). The border mode matters for the full SSIM map ([`ssim_map_gray`]),
//! which is why the filter implements it in general. This is not the original 3DGS training
//! code's SSIM (zero padding, mean over the whole map); the two differ only in border handling.
//! The `*_with_grad` SSIM functions return `d SSIM / d rendered` (of the similarity itself).
//! SSIM works in `f64` throughout, which is what lets it match skimage to ~1e-8.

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
// Separable Gaussian filtering with scipy's 'reflect' border, and its adjoint, fused with the
// SSIM statistics so that each pass reads the images once.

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

/// Precomputed filter geometry for one image size (sides >= [`SSIM_WINDOW_PX`]).
struct Filter {
    width_px: usize,
    height_px: usize,
    kernel: [f64; SSIM_WINDOW_PX],
    rows: Taps,
    cols: Taps,
}

/// Number of local moments per pixel: `G x, G y, G x^2, G y^2, G xy`.
const MOMENTS: usize = 5;
/// Number of moment gradients per pixel: `d/d(G x)`, `d/d(G x^2)`, `d/d(G xy)`.
const MOMENT_GRADS: usize = 3;

// Planes are stored row-blocked: row `r` of plane `m` (of `M` planes) is
// `data[(r * M + m) * w..][..w]`, so one row of every plane is one contiguous block and the
// vertical passes are single long axpys.

impl Filter {
    fn new(width_px: usize, height_px: usize) -> Self {
        let kernel = gaussian_kernel();
        Self { width_px, height_px, kernel, rows: Taps::new(height_px, &kernel), cols: Taps::new(width_px, &kernel) }
    }

    /// Columns whose 11 taps lie inside the row (no reflection): `r..w-r`.
    fn interior_cols(&self) -> std::ops::Range<usize> {
        SSIM_RADIUS_PX..self.width_px - SSIM_RADIUS_PX
    }

    /// `dst = src` filtered along the row (reflect border); `dst` must be zero on entry.
    fn row_filter(&self, src: &[f64], dst: &mut [f64]) {
        let inner = self.interior_cols();
        let n_inner = inner.len();
        for c in (0..inner.start).chain(inner.end..self.width_px) {
            dst[c] = self.cols.gather[c].iter().map(|&(j, k)| k * src[j]).sum();
        }
        let d = &mut dst[inner];
        for (t, &k) in self.kernel.iter().enumerate() {
            for (o, &v) in d.iter_mut().zip(&src[t..t + n_inner]) {
                *o += k * v;
            }
        }
    }

    /// `dst += R^T src`, the adjoint of [`Filter::row_filter`] (reflected taps fold back).
    fn row_filter_adjoint(&self, src: &[f64], dst: &mut [f64]) {
        let inner = self.interior_cols();
        let n_inner = inner.len();
        for (t, &k) in self.kernel.iter().enumerate() {
            for (o, &v) in dst[t..t + n_inner].iter_mut().zip(&src[inner.clone()]) {
                *o += k * v;
            }
        }
        for c in (0..inner.start).chain(inner.end..self.width_px) {
            for &(j, k) in &self.cols.gather[c] {
                dst[j] += k * src[c];
            }
        }
    }

    /// Horizontal pass of the five moments, row-blocked.
    fn horizontal_moments(&self, x: &[f64], y: &[f64]) -> Vec<f64> {
        let w = self.width_px;
        let mut out = vec![0.0; MOMENTS * x.len()];
        out.par_chunks_mut(MOMENTS * w).enumerate().for_each_init(
            || vec![0.0; MOMENTS * w],
            |products, (row, dst)| {
                let (xr, yr) = (&x[row * w..(row + 1) * w], &y[row * w..(row + 1) * w]);
                for c in 0..w {
                    let (a, b) = (xr[c], yr[c]);
                    products[c] = a;
                    products[w + c] = b;
                    products[2 * w + c] = a * a;
                    products[3 * w + c] = b * b;
                    products[4 * w + c] = a * b;
                }
                for (src, d) in products.chunks_exact(w).zip(dst.chunks_exact_mut(w)) {
                    self.row_filter(src, d);
                }
            },
        );
        out
    }

    /// Vertical pass: the row-blocked moments of output row `y`, into `acc` (`MOMENTS * w`).
    fn vertical_moments(&self, horizontal: &[f64], y: usize, acc: &mut [f64]) {
        let block = MOMENTS * self.width_px;
        acc.fill(0.0);
        for &(yy, k) in &self.rows.gather[y] {
            for (a, &h) in acc.iter_mut().zip(&horizontal[yy * block..(yy + 1) * block]) {
                *a += k * h;
            }
        }
    }
}

/// SSIM's pieces at pixel `c` of a row-blocked moments row: `(A1, A2, B1, B2)` with
/// `A1 = 2 mu_x mu_y + C1`, `A2 = 2 cov_xy + C2`, `B1 = mu_x^2 + mu_y^2 + C1`,
/// `B2 = var_x + var_y + C2`, and `(mu_x, mu_y)`.
fn ssim_terms(acc: &[f64], w: usize, c: usize) -> ([f64; 4], f64, f64) {
    let (mx, my) = (acc[c], acc[w + c]);
    let var_x = acc[2 * w + c] - mx * mx;
    let var_y = acc[3 * w + c] - my * my;
    let cov = acc[4 * w + c] - mx * my;
    ([2.0 * mx * my + SSIM_C1, 2.0 * cov + SSIM_C2, mx * mx + my * my + SSIM_C1, var_x + var_y + SSIM_C2], mx, my)
}

/// The pixels the mean SSIM averages: `pad..w-pad` x `pad..h-pad`.
fn crop_ranges(width_px: usize, height_px: usize) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
    (SSIM_RADIUS_PX..width_px - SSIM_RADIUS_PX, SSIM_RADIUS_PX..height_px - SSIM_RADIUS_PX)
}

/// The full SSIM map of one channel.
fn ssim_map(filter: &Filter, x: &[f64], y: &[f64]) -> Vec<f64> {
    let w = filter.width_px;
    let horizontal = filter.horizontal_moments(x, y);
    let mut map = vec![0.0; x.len()];
    map.par_chunks_mut(w).enumerate().for_each_init(
        || vec![0.0; MOMENTS * w],
        |acc, (row, dst)| {
            filter.vertical_moments(&horizontal, row, acc);
            for (c, d) in dst.iter_mut().enumerate() {
                let ([a1, a2, b1, b2], _, _) = ssim_terms(acc, w, c);
                *d = a1 * a2 / (b1 * b2);
            }
        },
    );
    map
}

/// Mean SSIM of one channel and, if asked, its gradient with respect to `x`. Sizes checked by
/// the caller.
fn ssim_channel(filter: &Filter, x: &[f64], y: &[f64], want_grad: bool) -> (f64, Option<Vec<f64>>) {
    let (w, h) = (filter.width_px, filter.height_px);
    let (xs, ys) = crop_ranges(w, h);
    let inv_count = 1.0 / (xs.len() * ys.len()) as f64;
    let horizontal = filter.horizontal_moments(x, y);
    // Only the cropped rows matter for the mean. With the gradient, each cropped pixel also
    // yields d(mean)/d(moments): with D = B1 B2 and S = A1 A2 / D,
    //   dS/dmu_x = 2 mu_y (A2 - A1) / D + 2 mu_x S (1/B2 - 1/B1),
    //   dS/dE_xx = -S / B2,   dS/dE_xy = 2 A1 / D
    // (E_xx = G x^2, E_xy = G xy), and dL/dx = G^T(dL/dmu_x) + 2 x G^T(dL/dE_xx) + y G^T(dL/dE_xy).
    let row_sum = |acc: &mut Vec<f64>, row: usize, coef_row: Option<&mut [f64]>| -> f64 {
        filter.vertical_moments(&horizontal, row, acc);
        let mut sum = 0.0;
        match coef_row {
            None => {
                for c in xs.clone() {
                    let ([a1, a2, b1, b2], _, _) = ssim_terms(acc, w, c);
                    sum += a1 * a2 / (b1 * b2);
                }
            }
            Some(coef_row) => {
                for c in xs.clone() {
                    let ([a1, a2, b1, b2], mx, my) = ssim_terms(acc, w, c);
                    let d = b1 * b2;
                    let s = a1 * a2 / d;
                    sum += s;
                    coef_row[c] = inv_count * (2.0 * my * (a2 - a1) / d + 2.0 * mx * s * (1.0 / b2 - 1.0 / b1));
                    coef_row[w + c] = inv_count * (-s / b2);
                    coef_row[2 * w + c] = inv_count * (2.0 * a1 / d);
                }
            }
        }
        sum
    };
    let new_acc = || vec![0.0; MOMENTS * w];
    if !want_grad {
        // Row sums are collected in order and added sequentially: the value does not depend on
        // how rayon splits the work.
        let rows: Vec<f64> = ys.into_par_iter().map_init(new_acc, |acc, row| row_sum(acc, row, None)).collect();
        return (rows.iter().sum::<f64>() * inv_count, None);
    }
    let block = MOMENT_GRADS * w;
    let mut coef = vec![0.0; MOMENT_GRADS * x.len()];
    let rows: Vec<f64> =
        coef.par_chunks_mut(block).enumerate().filter(|(row, _)| ys.contains(row)).map_init(new_acc, |acc, (row, c)| row_sum(acc, row, Some(c))).collect();
    let sum: f64 = rows.iter().sum();
    // Adjoint of the vertical pass (a gather over the transposed row taps) ...
    let mut vertical = vec![0.0; MOMENT_GRADS * x.len()];
    vertical.par_chunks_mut(block).enumerate().for_each(|(yy, dst)| {
        for &(row, k) in filter.rows.scatter[yy].iter().filter(|(row, _)| ys.contains(row)) {
            for (o, &v) in dst.iter_mut().zip(&coef[row * block..(row + 1) * block]) {
                *o += k * v;
            }
        }
    });
    drop(coef);
    // ... then of the horizontal pass (a scatter within each row), combined into dL/dx.
    let mut grad = vec![0.0; x.len()];
    grad.par_chunks_mut(w).enumerate().for_each_init(
        || vec![0.0; block],
        |acc, (row, dst)| {
            acc.fill(0.0);
            for (src, a) in vertical[row * block..(row + 1) * block].chunks_exact(w).zip(acc.chunks_exact_mut(w)) {
                filter.row_filter_adjoint(src, a);
            }
            let (xr, yr) = (&x[row * w..(row + 1) * w], &y[row * w..(row + 1) * w]);
            for c in 0..w {
                dst[c] = acc[c] + 2.0 * xr[c] * acc[w + c] + yr[c] * acc[2 * w + c];
            }
        },
    );
    (sum * inv_count, Some(grad))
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
    Ok(ssim_map(&filter, &x, &y))
}

/// The RGB mean SSIM; the gradient is empty unless `want_grad`.
fn ssim_rgb_impl(rendered: &[[f32; 3]], target: &[[f32; 3]], width_px: usize, height_px: usize, want_grad: bool) -> Result<LossGrad<[f32; 3]>, LossError> {
    let n = pixel_count(width_px, height_px)?;
    check_len("rendered image", n, rendered.len())?;
    check_len("target image", n, target.len())?;
    check_ssim_size(width_px, height_px)?;
    let filter = Filter::new(width_px, height_px);
    let per_channel: Vec<(f64, Option<Vec<f64>>)> =
        (0..3).into_par_iter().map(|c| ssim_channel(&filter, &channel_f64(rendered, c), &channel_f64(target, c), want_grad)).collect();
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
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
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
    let grad_colour =
        mse.grad.iter().zip(&ssim.grad).map(|(gm, gs)| std::array::from_fn(|c| (k_mse * f64::from(gm[c]) + k_ssim * f64::from(gs[c])) as f32)).collect();
    let grad_depth_per_m = depth.grad.iter().map(|&g| (w.depth_per_m2 * f64::from(g)) as f32).collect();
    Ok(BackendLoss { total, colour_mse: mse.value, ssim: ssim.value, depth_mse_m2: depth.value, valid_depth_px: depth.valid_px, grad_colour, grad_depth_per_m })
}
