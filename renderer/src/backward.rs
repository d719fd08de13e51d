//! Backward passes of the CPU rasteriser: gradients of a loss on the rendered images with
//! respect to the camera pose (camera-to-world position p and unit quaternion q) and to the
//! Gaussian parameters (means, log-scales, quaternions, logit opacities, SH coefficients).
//!
//! The caller renders with `keep_backward_state` (which records each pixel's final
//! transmittance and last contributing splat), computes dL/d(image) for any of colour, opacity,
//! accumulated depth and expected depth, and calls [`backward`]. Per pixel, splats are walked
//! back to front from the last contributor, recovering T by dividing by (1 - alpha), exactly as
//! gsplat's `rasterize_to_pixels` backward does. The pass needs no float atomics: each tile
//! writes one gradient record per (tile, splat) pair, records are reduced per splat in a fixed
//! order, then chained to the 7 pose parameters and to each splat's parameters, so results are
//! deterministic.
//!
//! Conventions and limits:
//! - The lane arithmetic mirrors the forward pass bit for bit (same FMA use, same fast exp),
//!   so the same splats pass the alpha tests in both directions.
//! - Where alpha was clamped at `max_alpha` the gradient through sigma and opacity is zero
//!   (as in gsplat). Clamped-at-zero SH colours pass no gradient.
//! - View-dependent colour is treated as fixed with respect to the camera position and the
//!   means (gsplat detaches the SH view directions the same way); with SH degree 0 this is exact.

use crate::camera::PinholeCamera;
use crate::gaussians::GaussianSet;
use crate::math::fast_exp_neg_impl;
use crate::raster::{self, LANES, RenderError, RenderOptions, RenderOutput, Splat2d, View};
use crate::sh;
use nalgebra::{Matrix2, Matrix2x3, Matrix3, Vector3};
use rayon::prelude::*;

/// Errors from [`backward`].
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum BackwardError {
    #[error("the forward render was made without keep_backward_state")]
    NoBackwardState,
    #[error("pixel gradient '{name}' has {actual} entries, the render has {expected}")]
    SizeMismatch { name: &'static str, expected: usize, actual: usize },
    #[error(transparent)]
    Render(#[from] RenderError),
}

/// dL/d(rendered image) for each output the loss uses (`None`: the loss ignores it).
#[derive(Clone, Copy, Debug, Default)]
pub struct PixelGradients<'a> {
    pub colour: Option<&'a [[f32; 3]]>,
    pub opacity: Option<&'a [f32]>,
    pub depth_acc: Option<&'a [f32]>,
    pub depth_expected: Option<&'a [f32]>,
}

/// What to differentiate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Wants {
    pub pose: bool,
    pub gaussians: bool,
}

/// Gradient with respect to the camera: position p (world, metres) and the world_from_camera
/// quaternion q (w, x, y, z), projected onto the tangent space of the unit sphere.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PoseGradient {
    pub position: [f32; 3],
    pub rotation: [f32; 4],
}

impl PoseGradient {
    /// The 7 numbers `[px, py, pz, qw, qx, qy, qz]`.
    #[must_use]
    pub fn as_array(&self) -> [f32; 7] {
        let [a, b, c] = self.position;
        let [w, x, y, z] = self.rotation;
        [a, b, c, w, x, y, z]
    }
}

/// Gradients with respect to every Gaussian parameter, shaped like [`GaussianSet`]'s arrays.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GaussianGradients {
    pub means: Vec<[f32; 3]>,
    pub log_scales: Vec<[f32; 3]>,
    /// With respect to the stored (unnormalised) quaternions.
    pub rotations: Vec<[f32; 4]>,
    pub opacity_logits: Vec<f32>,
    pub sh: Vec<[f32; 3]>,
}

/// Result of [`backward`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Gradients {
    pub pose: Option<PoseGradient>,
    pub gaussians: Option<GaussianGradients>,
}

/// Per-splat image-space gradient: d/d(u, v), d/d(conic a, b, c), d/d(depth z), d/d(colour),
/// d/d(opacity).
const RECORD: usize = 10;
type Record = [f32; RECORD];

/// Back-propagates pixel gradients of a pinhole render (`forward` must come from
/// [`raster::render_into`] with the same `g`, `camera` and `opts`, with `keep_backward_state`).
pub fn backward(
    g: &GaussianSet,
    camera: &PinholeCamera,
    opts: &RenderOptions,
    forward: &RenderOutput,
    grads: &PixelGradients<'_>,
    wants: Wants,
) -> Result<Gradients, BackwardError> {
    backward_with(g, None, camera, opts, forward, grads, wants)
}

/// [`backward`] of a render of `prepared` ([`crate::raster::render_prepared_into`]): reuses
/// its per-splat 3D covariances instead of recomputing them (the free-viewpoint optimiser's
/// map stays fixed over its iterations). The gradients are identical.
pub fn backward_prepared(
    prepared: &crate::raster::PreparedGaussians<'_>,
    camera: &PinholeCamera,
    opts: &RenderOptions,
    forward: &RenderOutput,
    grads: &PixelGradients<'_>,
    wants: Wants,
) -> Result<Gradients, BackwardError> {
    prepared.check_options(opts)?;
    backward_with(prepared.gaussians(), Some(&prepared.splats), camera, opts, forward, grads, wants)
}

fn backward_with(
    g: &GaussianSet,
    prepared: Option<&[raster::PreparedSplat]>,
    camera: &PinholeCamera,
    opts: &RenderOptions,
    forward: &RenderOutput,
    grads: &PixelGradients<'_>,
    wants: Wants,
) -> Result<Gradients, BackwardError> {
    opts.validate()?;
    camera.intrinsics.validate().map_err(RenderError::from)?;
    let (Some(last), Some(transmittance)) = (&forward.last_contributor, &forward.transmittance) else {
        return Err(BackwardError::NoBackwardState);
    };
    let (width, height) = (camera.intrinsics.width, camera.intrinsics.height);
    let n = width as usize * height as usize;
    let check = |name: &'static str, len: usize| if len == n { Ok(()) } else { Err(BackwardError::SizeMismatch { name, expected: n, actual: len }) };
    check("forward", last.len())?;
    if let Some(v) = grads.colour {
        check("colour", v.len())?;
        if !opts.colour {
            return Err(RenderError::Option { name: "colour", why: "a colour gradient needs a render with colour".into() }.into());
        }
    }
    for (name, v) in [("opacity", grads.opacity), ("depth_acc", grads.depth_acc), ("depth_expected", grads.depth_expected)] {
        if let Some(v) = v {
            check(name, v.len())?;
        }
    }
    // Fold dL/d(expected depth) into dL/dD and dL/dA (ED = D / A, A = 1 - T).
    let mut v_a = vec![0.0f32; n];
    let mut v_d = vec![0.0f32; n];
    for p in 0..n {
        v_a[p] = grads.opacity.map_or(0.0, |v| v[p]);
        v_d[p] = grads.depth_acc.map_or(0.0, |v| v[p]);
        if let Some(ved) = grads.depth_expected {
            let a = 1.0 - transmittance[p];
            if a > 0.0 {
                v_d[p] += ved[p] / a;
                v_a[p] -= ved[p] * forward.depth_acc[p] / (a * a);
            }
        }
    }
    let zero_colour = vec![[0.0f32; 3]; 0];
    let pixel = PixelInputs { v_colour: grads.colour.unwrap_or(&zero_colour), v_a: &v_a, v_d: &v_d, last, transmittance };

    // The forward's projected splats in compositing order (recomputed if it did not keep them;
    // projection and ordering are deterministic, so the result is identical).
    let recomputed;
    let splats: &[Splat2d] = if let Some(p) = &forward.projected {
        p
    } else {
        let owned;
        let prep = if let Some(p) = prepared {
            p
        } else {
            owned = raster::prepare(g, opts);
            &owned
        };
        recomputed = raster::project_all(g, prep, &View::Pinhole(*camera), opts).sorted(None);
        &recomputed
    };
    #[cfg(target_arch = "x86_64")]
    if forward.rasteriser == raster::Rasteriser::Scatter {
        // The forward's tape (recorded again if the render lost it; the forward is
        // deterministic, so the tape is identical).
        let recorded;
        let tape = if let Some(t) = &forward.tape {
            t
        } else {
            let mut scratch = RenderOutput::empty(width, height, opts);
            let mut t = raster::ScatterTape::default();
            crate::scatter::forward(splats, None, opts, &mut scratch, Some(&mut t));
            recorded = t;
            &recorded
        };
        let px = crate::scatter::BackwardPixels { v_colour: pixel.v_colour, v_a: pixel.v_a, v_d: pixel.v_d, transmittance };
        let mut per_splat = vec![[0.0f32; RECORD]; g.len()];
        crate::scatter::backward(splats, opts, width, &px, tape, &mut per_splat);
        return Ok(chain(g, prepared, camera, opts, &per_splat, wants));
    }
    let ts = raster::auto_tile_size(width, height, opts);
    let tiles_x = width.div_ceil(ts) as usize;
    let tiles_y = height.div_ceil(ts) as usize;
    let buckets = raster::row_buckets(splats, ts, tiles_y);
    let ctx = BackwardContext { splats, buckets: &buckets, pixel: &pixel, opts, width, height, ts, tiles_x };
    let rows: Vec<Vec<(u32, Record)>> = (0..tiles_y).into_par_iter().map(|ty| ctx.row(ty)).collect();
    // Reduce per splat in a fixed order.
    let mut per_splat = vec![[0.0f32; RECORD]; g.len()];
    for row in &rows {
        for (id, rec) in row {
            let acc = &mut per_splat[*id as usize];
            for k in 0..RECORD {
                acc[k] += rec[k];
            }
        }
    }
    drop(rows);
    Ok(chain(g, prepared, camera, opts, &per_splat, wants))
}

struct PixelInputs<'a> {
    v_colour: &'a [[f32; 3]],
    v_a: &'a [f32],
    v_d: &'a [f32],
    last: &'a [u32],
    transmittance: &'a [f32],
}

struct BackwardContext<'a> {
    splats: &'a [Splat2d],
    buckets: &'a [Vec<u32>],
    pixel: &'a PixelInputs<'a>,
    opts: &'a RenderOptions,
    width: u32,
    height: u32,
    ts: u32,
    tiles_x: usize,
}

impl BackwardContext<'_> {
    /// One row of tiles: gradient records (splat id, image-space gradient).
    fn row(&self, ty: usize) -> Vec<(u32, Record)> {
        let y0 = ty as u32 * self.ts;
        let y1 = (y0 + self.ts).min(self.height);
        let mut tile_lists: Vec<Vec<u32>> = vec![Vec::new(); self.tiles_x];
        let gpr = raster::groups_per_row(self.ts);
        let mut group_lists: Vec<Vec<u32>> = vec![Vec::new(); self.ts as usize * gpr];
        let mut local: Vec<Splat2d> = Vec::new();
        let mut acc: Vec<Record> = Vec::new();
        let mut acc8: Vec<[[f32; LANES]; RECORD]> = Vec::new();
        // SIMD path: accumulators are zeroed on first touch, and only touched splats reduced.
        let mut touched_flag: Vec<bool> = Vec::new();
        let mut touched: Vec<u32> = Vec::new();
        // The same path as the forward pass took.
        let simd = raster::simd_available(self.opts);
        let mut records = Vec::new();
        raster::bin_row(self.splats, &self.buckets[ty], self.ts, &mut tile_lists);
        for tx in 0..self.tiles_x {
            let x0 = tx as u32 * self.ts;
            let x1 = (x0 + self.ts).min(self.width);
            raster::gather_tile(self.splats, &tile_lists[tx], x0, (y0, y1), self.ts, &mut local, &mut group_lists);
            if simd {
                if acc8.len() < local.len() {
                    acc8.resize(local.len(), [[0.0; LANES]; RECORD]);
                }
                touched_flag.clear();
                touched_flag.resize(local.len(), false);
                touched.clear();
            } else {
                acc.clear();
                acc.resize(local.len(), [0.0; RECORD]);
            }
            for y in y0..y1 {
                let mut gx = x0;
                while gx < x1 {
                    let lanes = ((x1 - gx) as usize).min(LANES);
                    let row_list = &group_lists[(y - y0) as usize * gpr + ((gx - x0) as usize) / LANES];
                    if row_list.is_empty() {
                        gx += LANES as u32;
                        continue;
                    }
                    if simd {
                        #[cfg(target_arch = "x86_64")]
                        // SAFETY: `simd` is true only when the CPU has AVX2 and FMA.
                        unsafe {
                            group_avx2(self, &local, row_list, gx, y, lanes, &mut acc8, &mut touched_flag, &mut touched);
                        }
                    } else {
                        group::<false>(self, &local, row_list, gx, y, lanes, &mut acc);
                    }
                    gx += LANES as u32;
                }
            }
            if simd {
                for &k in &touched {
                    let rec: Record = std::array::from_fn(|r| acc8[k as usize][r].iter().sum());
                    if rec.iter().any(|v| *v != 0.0) {
                        records.push((local[k as usize].id, rec));
                    }
                }
            } else {
                for (k, rec) in acc.iter().enumerate() {
                    if rec.iter().any(|v| *v != 0.0) {
                        records.push((local[k].id, *rec));
                    }
                }
            }
        }
        records
    }
}

/// AVX2 + FMA version of [`group`], with the same arithmetic as the forward's AVX2 path. Each
/// splat's gradient is accumulated per lane into `acc8` and summed over lanes once per tile.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_lines)]
fn group_avx2(
    ctx: &BackwardContext<'_>,
    local: &[Splat2d],
    list: &[u32],
    gx: u32,
    y: u32,
    lanes: usize,
    acc8: &mut [[[f32; LANES]; RECORD]],
    touched_flag: &mut [bool],
    touched: &mut Vec<u32>,
) {
    use std::arch::x86_64::{
        __m256, _CMP_GE_OQ, _CMP_LE_OQ, _CMP_LT_OQ, _mm256_add_ps, _mm256_and_ps, _mm256_blendv_ps, _mm256_castsi256_ps, _mm256_cmp_ps, _mm256_cmpgt_epi32,
        _mm256_div_ps, _mm256_fmadd_ps, _mm256_fnmadd_ps, _mm256_loadu_ps, _mm256_loadu_si256, _mm256_min_ps, _mm256_movemask_ps, _mm256_mul_ps,
        _mm256_set1_epi32, _mm256_set1_ps, _mm256_setr_ps, _mm256_setzero_ps, _mm256_storeu_ps, _mm256_sub_ps,
    };
    let splat = _mm256_set1_ps;
    let exp_neg = |x: __m256| raster::exp_neg_avx2(x);
    let px = ctx.pixel;
    let bg = ctx.opts.background;
    let mut last = [0i32; LANES];
    let (mut t_final, mut v_d, mut v_tail) = ([0.0f32; LANES], [0.0f32; LANES], [0.0f32; LANES]);
    let mut v_c = [[0.0f32; LANES]; 3];
    let mut max_last = 0u32;
    for l in 0..lanes {
        let p = (y * ctx.width + gx) as usize + l;
        let vc = px.v_colour.get(p).copied().unwrap_or([0.0; 3]);
        if !(vc.iter().any(|v| *v != 0.0) || px.v_a[p] != 0.0 || px.v_d[p] != 0.0) {
            continue;
        }
        last[l] = px.last[p] as i32;
        max_last = max_last.max(px.last[p]);
        t_final[l] = px.transmittance[p];
        for ch in 0..3 {
            v_c[ch][l] = vc[ch];
        }
        v_d[l] = px.v_d[p];
        v_tail[l] = px.v_a[p] - (bg[0] * vc[0] + bg[1] * vc[1] + bg[2] * vc[2]);
    }
    if max_last == 0 {
        return;
    }
    // SAFETY (all loads below): the arrays hold exactly LANES = 8 values.
    let load = |a: &[f32; LANES]| unsafe { _mm256_loadu_ps(a.as_ptr()) };
    let last_v = unsafe { _mm256_loadu_si256(last.as_ptr().cast()) };
    let t_final_v = load(&t_final);
    let mut t = t_final_v;
    let (vc0, vc1, vc2, vd, vtail) = (load(&v_c[0]), load(&v_c[1]), load(&v_c[2]), load(&v_d), load(&v_tail));
    let (mut buf0, mut buf1, mut buf2, mut bufd) = (_mm256_setzero_ps(), _mm256_setzero_ps(), _mm256_setzero_ps(), _mm256_setzero_ps());
    let lane_index = _mm256_setr_ps(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0);
    let pxv = _mm256_add_ps(splat(gx as f32 + 0.5), lane_index);
    let (one, zero) = (splat(1.0), _mm256_setzero_ps());
    let (max_alpha, threshold) = (splat(ctx.opts.max_alpha), splat(ctx.opts.alpha_threshold()));
    let py = y as f32 + 0.5;
    for j in (0..max_last as usize).rev() {
        let k = list[j] as usize;
        let s = &local[k];
        let [ca, cb, cc] = s.conic;
        let dy = py - s.v;
        let dx = _mm256_sub_ps(pxv, splat(s.u));
        let sigma = _mm256_fmadd_ps(_mm256_fmadd_ps(splat(0.5 * ca), dx, splat(cb * dy)), dx, splat(0.5 * cc * dy * dy));
        if _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(sigma, splat(s.max_sigma))) == 0 {
            continue;
        }
        let vis = exp_neg(_mm256_sub_ps(zero, sigma));
        let raw = _mm256_mul_ps(splat(s.opacity), vis);
        let alpha = _mm256_min_ps(raw, max_alpha);
        let before_last = _mm256_castsi256_ps(_mm256_cmpgt_epi32(last_v, _mm256_set1_epi32(j as i32)));
        let mask = _mm256_and_ps(_mm256_and_ps(before_last, _mm256_cmp_ps::<_CMP_GE_OQ>(sigma, zero)), _mm256_cmp_ps::<_CMP_GE_OQ>(alpha, threshold));
        if _mm256_movemask_ps(mask) == 0 {
            continue;
        }
        let ra = _mm256_div_ps(one, _mm256_sub_ps(one, alpha));
        t = _mm256_blendv_ps(t, _mm256_mul_ps(t, ra), mask);
        let fac = _mm256_and_ps(mask, _mm256_mul_ps(alpha, t));
        let (c0, c1, c2, z) = (splat(s.colour[0]), splat(s.colour[1]), splat(s.colour[2]), splat(s.depth));
        // v_alpha = ra T_final v_tail + sum_ch (c T - buf ra) v_c + (z T - buf_d ra) v_d
        let mut v_alpha = _mm256_mul_ps(_mm256_mul_ps(ra, t_final_v), vtail);
        v_alpha = _mm256_fmadd_ps(_mm256_fnmadd_ps(buf0, ra, _mm256_mul_ps(c0, t)), vc0, v_alpha);
        v_alpha = _mm256_fmadd_ps(_mm256_fnmadd_ps(buf1, ra, _mm256_mul_ps(c1, t)), vc1, v_alpha);
        v_alpha = _mm256_fmadd_ps(_mm256_fnmadd_ps(buf2, ra, _mm256_mul_ps(c2, t)), vc2, v_alpha);
        v_alpha = _mm256_fmadd_ps(_mm256_fnmadd_ps(bufd, ra, _mm256_mul_ps(z, t)), vd, v_alpha);
        v_alpha = _mm256_and_ps(mask, v_alpha);
        buf0 = _mm256_fmadd_ps(c0, fac, buf0);
        buf1 = _mm256_fmadd_ps(c1, fac, buf1);
        buf2 = _mm256_fmadd_ps(c2, fac, buf2);
        bufd = _mm256_fmadd_ps(z, fac, bufd);
        let unclamped = _mm256_and_ps(mask, _mm256_cmp_ps::<_CMP_LT_OQ>(raw, max_alpha));
        let v_sigma = _mm256_and_ps(unclamped, _mm256_mul_ps(_mm256_sub_ps(zero, raw), v_alpha));
        let dyv = splat(dy);
        if !touched_flag[k] {
            touched_flag[k] = true;
            touched.push(k as u32);
            acc8[k] = [[0.0; LANES]; RECORD];
        }
        let rec = &mut acc8[k];
        let mut add = |r: usize, v: __m256| {
            // SAFETY: rec[r] holds exactly 8 floats.
            unsafe {
                let cur = _mm256_loadu_ps(rec[r].as_ptr());
                _mm256_storeu_ps(rec[r].as_mut_ptr(), _mm256_add_ps(cur, v));
            }
        };
        add(0, _mm256_sub_ps(zero, _mm256_mul_ps(v_sigma, _mm256_fmadd_ps(splat(ca), dx, splat(cb * dy)))));
        add(1, _mm256_sub_ps(zero, _mm256_mul_ps(v_sigma, _mm256_fmadd_ps(splat(cb), dx, splat(cc * dy)))));
        add(2, _mm256_mul_ps(_mm256_mul_ps(splat(0.5), _mm256_mul_ps(dx, dx)), v_sigma));
        add(3, _mm256_mul_ps(_mm256_mul_ps(dx, dyv), v_sigma));
        add(4, _mm256_mul_ps(splat(0.5 * dy * dy), v_sigma));
        add(5, _mm256_mul_ps(fac, vd));
        add(6, _mm256_mul_ps(fac, vc0));
        add(7, _mm256_mul_ps(fac, vc1));
        add(8, _mm256_mul_ps(fac, vc2));
        add(9, _mm256_and_ps(unclamped, _mm256_mul_ps(vis, v_alpha)));
    }
}

/// Back to front over one lane group, mirroring the forward's per-group decisions (portable
/// version, matching the forward's portable path).
#[inline(always)]
fn group<const FMA: bool>(ctx: &BackwardContext<'_>, local: &[Splat2d], list: &[u32], gx: u32, y: u32, lanes: usize, acc: &mut [Record]) {
    let px = ctx.pixel;
    let bg = ctx.opts.background;
    let (max_alpha, threshold) = (ctx.opts.max_alpha, ctx.opts.alpha_threshold());
    let mut t = [0.0f32; LANES];
    let mut t_final = [0.0f32; LANES];
    let mut last = [0u32; LANES];
    let mut v_c = [[0.0f32; 3]; LANES];
    let mut v_d = [0.0f32; LANES];
    // Per lane: ra * T_final * (dL/dA - bg . dL/dC), the part of dL/dalpha from A and the background.
    let mut v_tail = [0.0f32; LANES];
    let mut buf_c = [[0.0f32; 3]; LANES];
    let mut buf_d = [0.0f32; LANES];
    let mut any = false;
    for l in 0..lanes {
        let p = (y * ctx.width + gx) as usize + l;
        let vc = px.v_colour.get(p).copied().unwrap_or([0.0; 3]);
        let nonzero = vc.iter().any(|v| *v != 0.0) || px.v_a[p] != 0.0 || px.v_d[p] != 0.0;
        if !nonzero {
            continue;
        }
        last[l] = px.last[p];
        t_final[l] = px.transmittance[p];
        t[l] = t_final[l];
        v_c[l] = vc;
        v_d[l] = px.v_d[p];
        v_tail[l] = px.v_a[p] - (bg[0] * vc[0] + bg[1] * vc[1] + bg[2] * vc[2]);
        any |= last[l] > 0;
    }
    if !any {
        return;
    }
    let max_last = last.iter().copied().max().unwrap_or(0) as usize;
    let py = y as f32 + 0.5;
    for j in (0..max_last).rev() {
        let k = list[j] as usize;
        let s = &local[k];
        let [ca, cb, cc] = s.conic;
        let dy = py - s.v;
        let mut sigma = [0.0f32; LANES];
        let mut in_range = false;
        for l in 0..LANES {
            let dx = (gx + l as u32) as f32 + 0.5 - s.u;
            sigma[l] = if FMA { (0.5 * ca).mul_add(dx, cb * dy).mul_add(dx, 0.5 * cc * dy * dy) } else { (0.5 * ca * dx + cb * dy) * dx + 0.5 * cc * dy * dy };
            in_range |= sigma[l] <= s.max_sigma;
        }
        if !in_range {
            continue;
        }
        let rec = &mut acc[k];
        for l in 0..lanes {
            if j as u32 >= last[l] || sigma[l] < 0.0 {
                continue;
            }
            let vis = fast_exp_neg_impl::<FMA>(-sigma[l]);
            let raw = s.opacity * vis;
            let alpha = if raw < max_alpha { raw } else { max_alpha };
            if !(alpha >= threshold) {
                continue;
            }
            let ra = 1.0 / (1.0 - alpha);
            t[l] *= ra;
            let tl = t[l];
            let fac = alpha * tl;
            let mut v_alpha = ra * t_final[l] * v_tail[l];
            for ch in 0..3 {
                rec[6 + ch] += fac * v_c[l][ch];
                v_alpha += (s.colour[ch] * tl - buf_c[l][ch] * ra) * v_c[l][ch];
                buf_c[l][ch] += s.colour[ch] * fac;
            }
            rec[5] += fac * v_d[l];
            v_alpha += (s.depth * tl - buf_d[l] * ra) * v_d[l];
            buf_d[l] += s.depth * fac;
            if raw < max_alpha {
                let dx = (gx + l as u32) as f32 + 0.5 - s.u;
                let v_sigma = -raw * v_alpha;
                rec[2] += 0.5 * dx * dx * v_sigma;
                rec[3] += dx * dy * v_sigma;
                rec[4] += 0.5 * dy * dy * v_sigma;
                // sigma depends on the mean through dx = px - u, dy = py - v.
                rec[0] -= v_sigma * (ca * dx + cb * dy);
                rec[1] -= v_sigma * (cb * dx + cc * dy);
                rec[9] += vis * v_alpha;
            }
        }
    }
}

/// dL/dq for a unit quaternion given dL/dR(q).
fn quaternion_vjp(q: [f32; 4], v_r: &Matrix3<f32>) -> [f32; 4] {
    let jac = crate::math::rotation_jacobians(q);
    std::array::from_fn(|k| jac[k].component_mul(v_r).sum())
}

fn symmetric(m: [f32; 6]) -> Matrix3<f32> {
    Matrix3::new(m[0], m[1], m[2], m[1], m[3], m[4], m[2], m[4], m[5])
}

/// One splat's share of the gradients.
struct One {
    v_r_cw: Matrix3<f32>,
    v_t_cw: Vector3<f32>,
    mean: [f32; 3],
    log_scale: [f32; 3],
    rotation: [f32; 4],
    opacity_logit: f32,
    sh: Vec<[f32; 3]>,
}

/// Splats per chunk of the pose gradient's fixed-order sum.
const POSE_CHUNK: usize = 1024;

/// A pose gradient's rotation and translation parts (w.r.t. camera_from_world).
type PoseShare = (Matrix3<f32>, Vector3<f32>);

/// The per-view constants of the pose-only chain.
struct PoseLanes {
    r: [[f32; 3]; 3],
    t: [f32; 3],
    fx: f32,
    fy: f32,
    /// The Jacobian's clamp (as in [`chain`]).
    lim: [f32; 4],
    eps2d_px2: f32,
}

/// Pose shares of a run of Gaussians, per lane: dL/dR_cw (row-major) and dL/dt_cw.
struct PoseAcc {
    r: [[f32; LANES]; 9],
    t: [[f32; LANES]; 3],
}

impl PoseLanes {
    /// Adds the pose shares of Gaussians `base..base + count` (count <= 8) to `acc`, lane `l`
    /// holding Gaussian `base + l`: [`chain`]'s pose arithmetic for eight splats at a time in
    /// lane arrays (the loop over lanes vectorises), without the parameter gradients.
    #[inline(always)]
    #[allow(clippy::too_many_lines, clippy::similar_names)]
    fn add(
        &self,
        g: &GaussianSet,
        prepared: Option<&[raster::PreparedSplat]>,
        opts: &RenderOptions,
        per_splat: &[Record],
        base: usize,
        count: usize,
        acc: &mut PoseAcc,
    ) {
        let mut mu = [[0.0f32; LANES]; 3];
        let mut cw = [[0.0f32; LANES]; 6];
        let mut rec = [[0.0f32; LANES]; 6];
        let mut valid = [0.0f32; LANES];
        // Lanes without a share keep a harmless splat in front of the camera.
        mu[2] = [1.0; LANES];
        cw[0] = [1.0; LANES];
        cw[3] = [1.0; LANES];
        cw[5] = [1.0; LANES];
        let mut any = false;
        for l in 0..count {
            let i = base + l;
            let r = &per_splat[i];
            if r.iter().all(|v| *v == 0.0) {
                continue;
            }
            let prep = prepared.map_or_else(|| raster::prepare_one(g, i, opts), |p| p[i]);
            if !(prep.radius_m >= 0.0) {
                continue;
            }
            any = true;
            valid[l] = 1.0;
            for a in 0..3 {
                mu[a][l] = g.means[i][a];
            }
            for a in 0..6 {
                cw[a][l] = prep.cov3d[a];
                rec[a][l] = r[a];
            }
        }
        if !any {
            return;
        }
        let r = &self.r;
        let (fx, fy) = (self.fx, self.fy);
        let [lim_xp, lim_xn, lim_yp, lim_yn] = self.lim;
        for l in 0..LANES {
            let m = [mu[0][l], mu[1][l], mu[2][l]];
            let p = [0, 1, 2].map(|a| r[a][0] * m[0] + r[a][1] * m[1] + r[a][2] * m[2] + self.t[a]);
            // cov_w (symmetric) and T = R cov_w, cov_c = T R^T.
            let c = [[cw[0][l], cw[1][l], cw[2][l]], [cw[1][l], cw[3][l], cw[4][l]], [cw[2][l], cw[4][l], cw[5][l]]];
            let tm: [[f32; 3]; 3] = std::array::from_fn(|a| std::array::from_fn(|b| r[a][0] * c[0][b] + r[a][1] * c[1][b] + r[a][2] * c[2][b]));
            let cc: [[f32; 3]; 3] = std::array::from_fn(|a| std::array::from_fn(|b| tm[a][0] * r[b][0] + tm[a][1] * r[b][1] + tm[a][2] * r[b][2]));
            let rz = 1.0 / p[2];
            let (ux, uy) = (p[0] * rz, p[1] * rz);
            let x_clamped = ux < -lim_xn || ux > lim_xp;
            let y_clamped = uy < -lim_yn || uy > lim_yp;
            let tx = p[2] * ux.clamp(-lim_xn, lim_xp);
            let ty = p[2] * uy.clamp(-lim_yn, lim_yp);
            let (j00, j02, j11, j12) = (fx * rz, -fx * tx * rz * rz, fy * rz, -fy * ty * rz * rz);
            // cov2 = J cov_c J^T + eps I, J = [[j00, 0, j02], [0, j11, j12]].
            let a2 = j00 * j00 * cc[0][0] + 2.0 * j00 * j02 * cc[0][2] + j02 * j02 * cc[2][2] + self.eps2d_px2;
            let b2 = j00 * j11 * cc[0][1] + j00 * j12 * cc[0][2] + j02 * j11 * cc[1][2] + j02 * j12 * cc[2][2];
            let d2 = j11 * j11 * cc[1][1] + 2.0 * j11 * j12 * cc[1][2] + j12 * j12 * cc[2][2] + self.eps2d_px2;
            let det = a2 * d2 - b2 * b2;
            let ok = valid[l] > 0.0 && det != 0.0;
            let inv = 1.0 / if ok { det } else { 1.0 };
            let (k00, k01, k11) = (d2 * inv, -b2 * inv, a2 * inv);
            // v_cov2 = -(K v_q K), v_q = [[r2, r3 / 2], [r3 / 2, r4]].
            let (q00, q01, q11) = (rec[2][l], 0.5 * rec[3][l], rec[4][l]);
            let (m00, m01, m10, m11) = (k00 * q00 + k01 * q01, k00 * q01 + k01 * q11, k01 * q00 + k11 * q01, k01 * q01 + k11 * q11);
            let (v00, v01, v10, v11) = (-(m00 * k00 + m01 * k01), -(m00 * k01 + m01 * k11), -(m10 * k00 + m11 * k01), -(m10 * k01 + m11 * k11));
            // v_cov_c = J^T V J.
            let w0 = [v00 * j00, v01 * j11, v00 * j02 + v01 * j12];
            let w1 = [v10 * j00, v11 * j11, v10 * j02 + v11 * j12];
            let vc: [[f32; 3]; 3] = [w0.map(|w| j00 * w), w1.map(|w| j11 * w), std::array::from_fn(|b| j02 * w0[b] + j12 * w1[b])];
            // v_J = 2 V J cov_c: the entries the mean's gradient reads.
            let u0: [f32; 3] = std::array::from_fn(|b| j00 * cc[0][b] + j02 * cc[2][b]);
            let u1: [f32; 3] = std::array::from_fn(|b| j11 * cc[1][b] + j12 * cc[2][b]);
            let vj00 = 2.0 * (v00 * u0[0] + v01 * u1[0]);
            let vj02 = 2.0 * (v00 * u0[2] + v01 * u1[2]);
            let vj11 = 2.0 * (v10 * u0[1] + v11 * u1[1]);
            let vj12 = 2.0 * (v10 * u0[2] + v11 * u1[2]);
            let (v_u, v_v) = (rec[0][l], rec[1][l]);
            let mut vp = [v_u * fx * rz, v_v * fy * rz, -(v_u * fx * p[0] + v_v * fy * p[1]) * rz * rz + rec[5][l]];
            vp[2] += -(vj00 * fx + vj11 * fy) * rz * rz;
            if x_clamped {
                vp[2] += vj02 * fx * (tx * rz) * rz * rz;
            } else {
                vp[0] += vj02 * -fx * rz * rz;
                vp[2] += vj02 * 2.0 * fx * p[0] * rz * rz * rz;
            }
            if y_clamped {
                vp[2] += vj12 * fy * (ty * rz) * rz * rz;
            } else {
                vp[1] += vj12 * -fy * rz * rz;
                vp[2] += vj12 * 2.0 * fy * p[1] * rz * rz * rz;
            }
            let keep = if ok { 1.0 } else { 0.0 };
            for a in 0..3 {
                acc.t[a][l] += keep * vp[a];
                for b in 0..3 {
                    let share = vp[a] * m[b] + 2.0 * (vc[a][0] * tm[0][b] + vc[a][1] * tm[1][b] + vc[a][2] * tm[2][b]);
                    acc.r[a * 3 + b][l] += keep * share;
                }
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn pose_chunk_avx2(
    lanes: &PoseLanes,
    g: &GaussianSet,
    prepared: Option<&[raster::PreparedSplat]>,
    opts: &RenderOptions,
    per_splat: &[Record],
    range: std::ops::Range<usize>,
) -> PoseAcc {
    pose_chunk_portable(lanes, g, prepared, opts, per_splat, range)
}

#[inline(always)]
fn pose_chunk_portable(
    lanes: &PoseLanes,
    g: &GaussianSet,
    prepared: Option<&[raster::PreparedSplat]>,
    opts: &RenderOptions,
    per_splat: &[Record],
    range: std::ops::Range<usize>,
) -> PoseAcc {
    let mut acc = PoseAcc { r: [[0.0; LANES]; 9], t: [[0.0; LANES]; 3] };
    for base in range.clone().step_by(LANES) {
        lanes.add(g, prepared, opts, per_splat, base, (range.end - base).min(LANES), &mut acc);
    }
    acc
}

/// Chains per-splat image-space gradients to the pose and the Gaussian parameters.
fn chain(
    g: &GaussianSet,
    prepared: Option<&[raster::PreparedSplat]>,
    camera: &PinholeCamera,
    opts: &RenderOptions,
    per_splat: &[Record],
    wants: Wants,
) -> Gradients {
    let k_ = camera.intrinsics;
    let (width, height) = (k_.width as f32, k_.height as f32);
    let camera_from_world = camera.world_from_camera.inverse();
    let r_cw: Matrix3<f32> = camera_from_world.rotation.to_rotation_matrix().into_inner();
    let t_cw = camera_from_world.translation.vector;
    let cam_pos = camera.world_from_camera.translation.vector;
    let degree = opts.max_sh_degree.map_or(g.sh_degree, |d| d.min(g.sh_degree));
    let coeffs = g.coeffs_per_splat();
    let tan_x = 0.5 * width / k_.fx;
    let tan_y = 0.5 * height / k_.fy;
    let lim_xp = (width - k_.cx) / k_.fx + 0.3 * tan_x;
    let lim_xn = k_.cx / k_.fx + 0.3 * tan_x;
    let lim_yp = (height - k_.cy) / k_.fy + 0.3 * tan_y;
    let lim_yn = k_.cy / k_.fy + 0.3 * tan_y;

    let one = |i: usize| -> Option<One> {
        let rec = &per_splat[i];
        if rec.iter().all(|v| *v == 0.0) {
            return None;
        }
        let prep = prepared.map_or_else(|| raster::prepare_one(g, i, opts), |p| p[i]);
        if !(prep.radius_m >= 0.0) {
            return None;
        }
        let mu = Vector3::from(g.means[i]);
        let p = r_cw * mu + t_cw;
        let cov_w = symmetric(prep.cov3d);
        let cov_c = r_cw * cov_w * r_cw.transpose();
        let rz = 1.0 / p.z;
        let (ux, uy) = (p.x * rz, p.y * rz);
        let x_clamped = ux < -lim_xn || ux > lim_xp;
        let y_clamped = uy < -lim_yn || uy > lim_yp;
        let tx = p.z * ux.clamp(-lim_xn, lim_xp);
        let ty = p.z * uy.clamp(-lim_yn, lim_yp);
        let j = Matrix2x3::new(k_.fx * rz, 0.0, -k_.fx * tx * rz * rz, 0.0, k_.fy * rz, -k_.fy * ty * rz * rz);
        let cov2 = j * cov_c * j.transpose() + Matrix2::identity() * opts.eps2d_px2;
        let conic = cov2.try_inverse()?;
        // Image-space gradient.
        let (v_u, v_v) = (rec[0], rec[1]);
        let v_q = Matrix2::new(rec[2], 0.5 * rec[3], 0.5 * rec[3], rec[4]);
        let v_cov2 = -(conic * v_q * conic);
        let v_cov_c = j.transpose() * v_cov2 * j;
        let v_j = 2.0 * v_cov2 * j * cov_c;
        let mut v_p = Vector3::new(v_u * k_.fx * rz, v_v * k_.fy * rz, -(v_u * k_.fx * p.x + v_v * k_.fy * p.y) * rz * rz + rec[5]);
        // Jacobian entries' dependence on the camera-frame mean.
        v_p.z += -(v_j[(0, 0)] * k_.fx + v_j[(1, 1)] * k_.fy) * rz * rz;
        if x_clamped {
            v_p.z += v_j[(0, 2)] * k_.fx * (tx * rz) * rz * rz; // d(-fx L / z)/dz = fx L / z^2
        } else {
            v_p.x += v_j[(0, 2)] * -k_.fx * rz * rz;
            v_p.z += v_j[(0, 2)] * 2.0 * k_.fx * p.x * rz * rz * rz;
        }
        if y_clamped {
            v_p.z += v_j[(1, 2)] * k_.fy * (ty * rz) * rz * rz;
        } else {
            v_p.y += v_j[(1, 2)] * -k_.fy * rz * rz;
            v_p.z += v_j[(1, 2)] * 2.0 * k_.fy * p.y * rz * rz * rz;
        }
        let v_r_cw = v_p * mu.transpose() + 2.0 * v_cov_c * r_cw * cov_w;
        let mut out = One { v_r_cw, v_t_cw: v_p, mean: [0.0; 3], log_scale: [0.0; 3], rotation: [0.0; 4], opacity_logit: 0.0, sh: Vec::new() };
        if wants.gaussians {
            let v_mu = r_cw.transpose() * v_p;
            out.mean = [v_mu.x, v_mu.y, v_mu.z];
            let v_cov_w = r_cw.transpose() * v_cov_c * r_cw;
            let q_raw = g.rotations[i];
            let norm = (q_raw.iter().map(|v| v * v).sum::<f32>()).sqrt();
            let qn = q_raw.map(|v| v / norm);
            let rq = crate::math::quat_to_rotation(qn).map_or_else(Matrix3::identity, |m| Matrix3::from_fn(|a, b| m[a][b]));
            let scale = Vector3::from(g.log_scales[i].map(f32::exp));
            let m = rq * Matrix3::from_diagonal(&scale);
            let v_m = 2.0 * v_cov_w * m;
            let mut v_rq = v_m;
            for col in 0..3 {
                let v_s: f32 = (0..3).map(|row| v_m[(row, col)] * rq[(row, col)]).sum();
                out.log_scale[col] = v_s * scale[col];
                for row in 0..3 {
                    v_rq[(row, col)] = v_m[(row, col)] * scale[col];
                }
            }
            let v_qn = quaternion_vjp(qn, &v_rq);
            let dot: f32 = (0..4).map(|a| v_qn[a] * qn[a]).sum();
            out.rotation = std::array::from_fn(|a| (v_qn[a] - dot * qn[a]) / norm);
            let o = prep.opacity;
            out.opacity_logit = rec[9] * o * (1.0 - o);
            let dir = (mu - cam_pos).try_normalize(0.0).unwrap_or_else(|| camera.world_from_camera.rotation * Vector3::z());
            let basis = sh::basis(degree, [dir.x, dir.y, dir.z]);
            let raw = sh::eval(degree, g.sh_of(i), [dir.x, dir.y, dir.z]);
            let mask = raw.map(|c| if opts.clamp_colours && c + 0.5 < 0.0 { 0.0 } else { 1.0 });
            out.sh = (0..coeffs)
                .map(|kk| if kk < sh::coeff_count(degree) { std::array::from_fn(|ch| basis[kk] * rec[6 + ch] * mask[ch]) } else { [0.0; 3] })
                .collect();
        }
        Some(out)
    };
    // The pose gradient sums the splats' shares in chunks of POSE_CHUNK, then the chunks in
    // order: deterministic, and without keeping every share when only the pose is wanted.
    let add = |(r, t): PoseShare, o: &One| (r + o.v_r_cw, t + o.v_t_cw);
    let zero = || (Matrix3::zeros(), Vector3::zeros());
    let (parts, chunk_sums): (Vec<Option<One>>, Vec<PoseShare>) = if wants.gaussians {
        let parts: Vec<Option<One>> = (0..g.len()).into_par_iter().with_min_len(POSE_CHUNK).map(one).collect();
        let sums = parts.chunks(POSE_CHUNK).map(|c| c.iter().flatten().fold(zero(), add)).collect();
        (parts, sums)
    } else {
        // Pose only: eight splats at a time in lanes.
        let r: [[f32; 3]; 3] = std::array::from_fn(|a| std::array::from_fn(|b| r_cw[(a, b)]));
        let lanes = PoseLanes { r, t: [t_cw.x, t_cw.y, t_cw.z], fx: k_.fx, fy: k_.fy, lim: [lim_xp, lim_xn, lim_yp, lim_yn], eps2d_px2: opts.eps2d_px2 };
        let simd = raster::simd_available(opts);
        let sums = (0..g.len().div_ceil(POSE_CHUNK))
            .into_par_iter()
            .map(|c| {
                let range = c * POSE_CHUNK..g.len().min((c + 1) * POSE_CHUNK);
                #[cfg(target_arch = "x86_64")]
                // SAFETY: taken only when the CPU has AVX2 and FMA.
                let acc = if simd {
                    unsafe { pose_chunk_avx2(&lanes, g, prepared, opts, per_splat, range) }
                } else {
                    pose_chunk_portable(&lanes, g, prepared, opts, per_splat, range)
                };
                #[cfg(not(target_arch = "x86_64"))]
                let acc = {
                    let _ = simd;
                    pose_chunk_portable(&lanes, g, prepared, opts, per_splat, range)
                };
                let sum = |lanes: &[f32; LANES]| lanes.iter().sum::<f32>();
                (Matrix3::from_fn(|a, b| sum(&acc.r[a * 3 + b])), Vector3::new(sum(&acc.t[0]), sum(&acc.t[1]), sum(&acc.t[2])))
            })
            .collect();
        (Vec::new(), sums)
    };
    let mut result = Gradients::default();
    if wants.pose {
        let (v_r_cw, v_t_cw) = chunk_sums.iter().fold(zero(), |(r, t), (cr, ct)| (r + cr, t + ct));
        // R_cw = R(q)^T, t_cw = -R(q)^T p.
        let r_q: Matrix3<f32> = camera.world_from_camera.rotation.to_rotation_matrix().into_inner();
        let pos = camera.world_from_camera.translation.vector;
        let v_pos = -(r_q * v_t_cw);
        let v_rq = v_r_cw.transpose() - pos * v_t_cw.transpose();
        let q = camera.world_from_camera.rotation.quaternion();
        let qv = [q.w, q.i, q.j, q.k];
        let v_q = quaternion_vjp(qv, &v_rq);
        let dot: f32 = (0..4).map(|a| v_q[a] * qv[a]).sum();
        result.pose = Some(PoseGradient { position: [v_pos.x, v_pos.y, v_pos.z], rotation: std::array::from_fn(|a| v_q[a] - dot * qv[a]) });
    }
    if wants.gaussians {
        let n = g.len();
        let mut gg = GaussianGradients {
            means: vec![[0.0; 3]; n],
            log_scales: vec![[0.0; 3]; n],
            rotations: vec![[0.0; 4]; n],
            opacity_logits: vec![0.0; n],
            sh: vec![[0.0; 3]; n * coeffs],
        };
        for (i, o) in parts.into_iter().enumerate() {
            if let Some(o) = o {
                gg.means[i] = o.mean;
                gg.log_scales[i] = o.log_scale;
                gg.rotations[i] = o.rotation;
                gg.opacity_logits[i] = o.opacity_logit;
                gg.sh[i * coeffs..(i + 1) * coeffs].copy_from_slice(&o.sh);
            }
        }
        result.gaussians = Some(gg);
    }
    result
}
