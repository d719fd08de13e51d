//! Splat-order ("scatter") rasterisation: the forward pass walks the depth-sorted splats once,
//! each over its own footprint, instead of binning them into tiles first; the backward pass
//! replays what the forward recorded.
//!
//! Low-resolution views of large maps (the free-viewpoint optimiser's 160 x 120 FPVs of 50k
//! splats) have a few contributing pixels per splat: there the tile path spends most of its
//! time building and gathering tile lists. Here every band of image rows keeps per-pixel
//! compositing state (transmittance, accumulators) and each splat updates the 8-pixel lane
//! groups its footprint covers, in global depth order, so no list is built at all.
//!
//! The lane groups are the tile path's (8 pixels of one row, starting at a multiple of 8), and
//! the lane arithmetic is the tile path's instruction for instruction, so each pixel sees the
//! same splats in the same order with the same skip decisions: the forward images are
//! identical bit for bit (a test checks it). With `keep_backward_state` the forward also keeps
//! a tape (`ScatterTape`): every (splat, lane group) pair that contributed,
//! with the lanes' `exp(-sigma)`. The backward pass runs it back to front, with the tile path's
//! backward arithmetic on the recorded values, so it neither walks footprints nor re-evaluates
//! a Gaussian; its per-(splat, pixel) terms equal the tile path's, and only the order in which
//! a splat's terms are summed differs. `last_contributor` holds 1 + the global compositing
//! index of the last contributing splat (the tile path: its position in the pixel's tile list);
//! a render is differentiated by the path that made it
//! ([`crate::raster::RenderOutput::rasteriser`] records which).
//!
//! Rows are split into four bands per rayon thread (work stealing evens out crowded rows), each
//! with the list of splats reaching it; a splat crossing bands is walked in each. The backward
//! pass sums each splat's terms per band and the bands in order, so results are deterministic.
//! AVX2 + FMA only: elsewhere [`crate::raster::Rasteriser::Auto`] and `Scatter` take the tile
//! path.

#![cfg(target_arch = "x86_64")]

use std::arch::x86_64::{
    __m256, _CMP_GE_OQ, _CMP_GT_OQ, _CMP_LE_OQ, _CMP_LT_OQ, _CMP_NEQ_OQ, _mm256_add_ps, _mm256_and_ps, _mm256_andnot_ps, _mm256_blendv_ps, _mm256_castsi256_ps,
    _mm256_cmp_ps, _mm256_div_ps, _mm256_fmadd_ps, _mm256_fnmadd_ps, _mm256_loadu_ps, _mm256_min_ps, _mm256_movemask_ps, _mm256_mul_ps, _mm256_set1_epi32,
    _mm256_set1_ps, _mm256_setr_ps, _mm256_setzero_ps, _mm256_storeu_ps, _mm256_sub_ps, _mm256_xor_ps,
};

use rayon::prelude::*;

use crate::raster::{BandTape, LANES, Pixel, RenderOptions, RenderOutput, RowOut, ScatterTape, Splat2d, TapeEntry, exp_neg_avx2};

/// Row bands: four per rayon thread (at least one row each), so that work stealing evens out
/// views whose splats crowd into some rows.
fn bands(height: u32) -> Vec<(u32, u32)> {
    let n = (4 * rayon::current_num_threads() as u32).clamp(1, height.max(1));
    (0..n).map(|b| (b * height / n, (b + 1) * height / n)).filter(|(a, b)| a < b).collect()
}

/// For each band, the (depth-ordered) indices of the splats whose footprint reaches its rows:
/// one pass, so that a band visits only its own splats.
fn band_lists(splats: &[Splat2d], bands: &[(u32, u32)], height: u32) -> Vec<Vec<u32>> {
    let mut band_of_row = vec![0usize; height as usize];
    for (b, &(y0, y1)) in bands.iter().enumerate() {
        band_of_row[y0 as usize..y1 as usize].fill(b);
    }
    let mut lists = vec![Vec::new(); bands.len()];
    for (gi, s) in splats.iter().enumerate() {
        if s.y0 >= s.y1 || s.y1 > height {
            continue;
        }
        for list in &mut lists[band_of_row[s.y0 as usize]..=band_of_row[s.y1 as usize - 1]] {
            list.push(gi as u32);
        }
    }
    lists
}

/// Padded row length: whole lane groups, so a group never crosses a row.
fn stride(width: u32) -> usize {
    (width as usize).div_ceil(LANES) * LANES
}

/// Loads 8 floats at `p` (the caller keeps `p + 8 <= v.len()`).
#[inline(always)]
unsafe fn load(v: &[f32], p: usize) -> __m256 {
    debug_assert!(p + LANES <= v.len());
    // SAFETY: the caller keeps the 8 floats inside `v`.
    unsafe { _mm256_loadu_ps(v.as_ptr().add(p)) }
}

/// Stores 8 floats at `p` (the caller keeps `p + 8 <= v.len()`).
#[inline(always)]
unsafe fn store(v: &mut [f32], p: usize, x: __m256) {
    debug_assert!(p + LANES <= v.len());
    // SAFETY: the caller keeps the 8 floats inside `v`.
    unsafe { _mm256_storeu_ps(v.as_mut_ptr().add(p), x) }
}

/// Per-pixel forward state of one band (rows `y0..y1`, `stride` floats a row; integers are
/// stored as the bits of f32 lanes).
struct ForwardBand {
    y0: u32,
    y1: u32,
    /// Transmittance; negated once the pixel has terminated (and -1 in the padding lanes past
    /// the image's width), so its sign is the pixel's liveness.
    t: Vec<f32>,
    r: Vec<f32>,
    g: Vec<f32>,
    b: Vec<f32>,
    d: Vec<f32>,
    best_w: Vec<f32>,
    best_id: Vec<f32>,
    last: Vec<f32>,
    /// Per lane group: whether any of its pixels still composites (a splat skips dead groups,
    /// whose state it could not change).
    group_live: Vec<bool>,
    /// Lane groups evaluated (splat x 8-pixel row segment pairs).
    groups: usize,
    /// Contributing (splat, pixel) pairs.
    contributions: u64,
}

impl ForwardBand {
    fn new((y0, y1): (u32, u32), width: u32) -> Self {
        let stride = stride(width);
        let len = (y1 - y0) as usize * stride;
        let t_row: Vec<f32> = (0..stride).map(|x| if x < width as usize { 1.0 } else { -1.0 }).collect();
        Self {
            y0,
            y1,
            t: t_row.iter().copied().cycle().take(len).collect(),
            r: vec![0.0; len],
            g: vec![0.0; len],
            b: vec![0.0; len],
            d: vec![0.0; len],
            best_w: vec![0.0; len],
            best_id: vec![f32::from_bits(u32::MAX); len],
            last: vec![0.0; len],
            group_live: vec![true; len / LANES],
            groups: 0,
            contributions: 0,
        }
    }
}

/// Forward compositing of every splat (in depth order) into one band: the tile path's
/// `composite_group_avx2` per lane group, with the group's state in memory between splats.
#[target_feature(enable = "avx2,fma")]
fn forward_band<const TRACK: bool, const COLOUR: bool>(
    splats: &[Splat2d],
    list: &[u32],
    opts: &RenderOptions,
    width: u32,
    band: &mut ForwardBand,
    mut tape: Option<&mut Vec<TapeEntry>>,
) {
    let splat = _mm256_set1_ps;
    let stride = stride(width);
    let lane_index = _mm256_setr_ps(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0);
    let (one, zero) = (splat(1.0), _mm256_setzero_ps());
    let (max_alpha, threshold, stop) = (splat(opts.max_alpha), splat(opts.alpha_threshold()), splat(opts.transmittance_stop()));
    let sign = splat(-0.0);
    let (mut groups, mut contributions) = (0, 0u64);
    for &gi in list {
        let (gi, s) = (gi as usize, &splats[gi as usize]);
        let (ya, yb) = (s.y0.max(band.y0), s.y1.min(band.y1));
        if ya >= yb {
            continue;
        }
        let [ca, cb, cc] = s.conic;
        let (c0, c1, c2, z) = (splat(s.colour[0]), splat(s.colour[1]), splat(s.colour[2]), splat(s.depth));
        let index_plus_one = _mm256_castsi256_ps(_mm256_set1_epi32(gi as i32 + 1));
        let index = _mm256_castsi256_ps(_mm256_set1_epi32(gi as i32));
        let gx0 = s.x0 / LANES as u32 * LANES as u32;
        for y in ya..yb {
            let py = y as f32 + 0.5;
            let dy = py - s.v;
            let row = (y - band.y0) as usize * stride;
            let mut gx = gx0;
            while gx < s.x1 {
                let p = row + gx as usize;
                gx += LANES as u32;
                if !band.group_live[p / LANES] {
                    continue;
                }
                groups += 1;
                let px = _mm256_add_ps(splat((gx - LANES as u32) as f32 + 0.5), lane_index);
                let dx = _mm256_sub_ps(px, splat(s.u));
                let sigma = _mm256_fmadd_ps(_mm256_fmadd_ps(splat(0.5 * ca), dx, splat(cb * dy)), dx, splat(0.5 * cc * dy * dy));
                if _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(sigma, splat(s.max_sigma))) == 0 {
                    continue;
                }
                // SAFETY (loads and stores): `p` starts a lane group inside the band's rows.
                unsafe {
                    // A visited group has a live pixel (group_live).
                    let t = load(&band.t, p);
                    let live = _mm256_cmp_ps::<_CMP_GT_OQ>(t, zero);
                    let vis = exp_neg_avx2(_mm256_sub_ps(zero, sigma));
                    let alpha = _mm256_min_ps(_mm256_mul_ps(splat(s.opacity), vis), max_alpha);
                    let ok = _mm256_and_ps(_mm256_and_ps(_mm256_cmp_ps::<_CMP_GE_OQ>(sigma, zero), _mm256_cmp_ps::<_CMP_GE_OQ>(alpha, threshold)), live);
                    let next_t = _mm256_mul_ps(t, _mm256_sub_ps(one, alpha));
                    let term = _mm256_and_ps(ok, _mm256_cmp_ps::<_CMP_LE_OQ>(next_t, stop));
                    let contrib = _mm256_andnot_ps(term, ok);
                    if _mm256_movemask_ps(ok) == 0 {
                        continue;
                    }
                    let w = _mm256_and_ps(contrib, _mm256_mul_ps(alpha, t));
                    if COLOUR {
                        let cur_r = load(&band.r, p);
                        store(&mut band.r, p, _mm256_fmadd_ps(w, c0, cur_r));
                        let cur_g = load(&band.g, p);
                        store(&mut band.g, p, _mm256_fmadd_ps(w, c1, cur_g));
                        let cur_b = load(&band.b, p);
                        store(&mut band.b, p, _mm256_fmadd_ps(w, c2, cur_b));
                    }
                    let cur_d = load(&band.d, p);
                    store(&mut band.d, p, _mm256_fmadd_ps(w, z, cur_d));
                    // Terminating pixels keep T, negated.
                    store(&mut band.t, p, _mm256_xor_ps(_mm256_blendv_ps(t, next_t, contrib), _mm256_and_ps(term, sign)));
                    if _mm256_movemask_ps(_mm256_andnot_ps(term, live)) == 0 {
                        band.group_live[p / LANES] = false;
                    }
                    let contributing = _mm256_movemask_ps(contrib);
                    contributions += u64::from(contributing.count_ones());
                    if let Some(tape) = tape.as_deref_mut()
                        && contributing != 0
                    {
                        let mut entry = TapeEntry { splat: gi as u32, y, gx: gx - LANES as u32, vis: [0.0; LANES] };
                        _mm256_storeu_ps(entry.vis.as_mut_ptr(), _mm256_and_ps(contrib, vis));
                        tape.push(entry);
                    }
                    let cur_last = load(&band.last, p);
                    store(&mut band.last, p, _mm256_blendv_ps(cur_last, index_plus_one, contrib));
                    if TRACK {
                        let best_w = load(&band.best_w, p);
                        let better = _mm256_cmp_ps::<_CMP_GT_OQ>(w, best_w);
                        store(&mut band.best_w, p, _mm256_blendv_ps(best_w, w, better));
                        let cur_best_id = load(&band.best_id, p);
                        store(&mut band.best_id, p, _mm256_blendv_ps(cur_best_id, index, better));
                    }
                }
            }
        }
    }
    band.groups = groups;
    band.contributions = contributions;
}

/// Renders the depth-ordered `splats` into `out` (already sized by the caller), with the same
/// outputs and the same values as the tile path, recording `tape` for the backward pass when
/// given (its allocations are reused). Returns (lane groups evaluated, contributions).
pub(crate) fn forward(
    splats: &[Splat2d],
    labels: Option<&[u32]>,
    opts: &RenderOptions,
    out: &mut RenderOutput,
    mut tape: Option<&mut ScatterTape>,
) -> (usize, u64) {
    let (width, height) = (out.width, out.height);
    let track = opts.dominant_id || opts.semantic;
    let rows = bands(height);
    let lists = band_lists(splats, &rows, height);
    let tapes: Vec<Option<Vec<TapeEntry>>> = match tape.as_deref_mut() {
        Some(t) => {
            let mut old = std::mem::take(&mut t.bands);
            old.resize_with(rows.len(), BandTape::default);
            old.into_iter()
                .map(|mut b| {
                    b.entries.clear();
                    Some(b.entries)
                })
                .collect()
        }
        None => vec![None; rows.len()],
    };
    // Each band writes its own rows of the image.
    let mut rest = RowOut {
        tile_y: 0,
        colour: &mut out.colour,
        opacity: &mut out.opacity,
        depth: &mut out.depth_acc,
        expected: &mut out.depth_expected,
        ids: out.dominant_id.as_deref_mut(),
        labels: out.semantic.as_deref_mut(),
        last: out.last_contributor.as_deref_mut(),
        transmittance: out.transmittance.as_deref_mut(),
    };
    let mut images = Vec::with_capacity(rows.len());
    for &(y0, y1) in &rows {
        let (image, tail) = rest.split_at((y1 - y0) as usize * width as usize);
        images.push(image);
        rest = tail;
    }
    let done: Vec<(usize, u64, Option<Vec<TapeEntry>>)> = rows
        .clone()
        .into_par_iter()
        .zip(&lists)
        .zip(images)
        .zip(tapes)
        .map(|(((rows, list), mut image), mut entries)| {
            let mut band = ForwardBand::new(rows, width);
            let record = entries.as_mut();
            // SAFETY: this path is chosen only when the CPU has AVX2 and FMA.
            unsafe {
                match (track, opts.colour) {
                    (true, true) => forward_band::<true, true>(splats, list, opts, width, &mut band, record),
                    (true, false) => forward_band::<true, false>(splats, list, opts, width, &mut band, record),
                    (false, true) => forward_band::<false, true>(splats, list, opts, width, &mut band, record),
                    (false, false) => forward_band::<false, false>(splats, list, opts, width, &mut band, record),
                }
            }
            band.write(splats, labels, opts.background, width, &mut image);
            (band.groups, band.contributions, entries)
        })
        .collect();
    let counts = done.iter().fold((0, 0), |(g, c), (bg, bc, _)| (g + bg, c + bc));
    if let Some(t) = tape {
        t.bands = rows.into_iter().zip(done).map(|(rows, (_, _, entries))| BandTape { rows, entries: entries.unwrap_or_default() }).collect();
    }
    counts
}

impl ForwardBand {
    /// Writes the band's pixels into `image` (its rows of the output).
    fn write(&self, splats: &[Splat2d], labels: Option<&[u32]>, bg: [f32; 3], width: u32, image: &mut RowOut<'_>) {
        let stride = stride(width);
        for y in 0..(self.y1 - self.y0) as usize {
            for x in 0..width as usize {
                let (q, o) = (y * stride + x, y * width as usize + x);
                let best = self.best_id[q].to_bits();
                let dominant = if best == u32::MAX { u32::MAX } else { splats[best as usize].id };
                image.write(
                    o,
                    &Pixel { t: self.t[q].abs(), rgb: [self.r[q], self.g[q], self.b[q]], depth: self.d[q], dominant, last: self.last[q].to_bits() },
                    labels,
                    bg,
                );
            }
        }
    }
}

/// What the backward pass reads per pixel (the loss's folded gradients and the forward state).
pub(crate) struct BackwardPixels<'a> {
    pub v_colour: &'a [[f32; 3]],
    pub v_a: &'a [f32],
    pub v_d: &'a [f32],
    pub transmittance: &'a [f32],
}

/// Per-splat image-space gradient, as in [`crate::backward`].
pub(crate) type Record = [f32; 10];

/// Per-pixel backward state of one band.
struct BackwardBand {
    y0: u32,
    t: Vec<f32>,
    t_final: Vec<f32>,
    v_c: [Vec<f32>; 3],
    v_d: Vec<f32>,
    v_tail: Vec<f32>,
    buf: [Vec<f32>; 4],
    /// Per lane group: whether any pixel has a depth or colour gradient. Groups without one
    /// (the optimiser's opacity term covers every pixel, its depth term a few) need neither the
    /// back-to-front transmittance nor the partial sums: a splat's alpha gradient there is
    /// `T_final / (1 - alpha) v_tail`, whatever the order.
    group_full: Vec<bool>,
}

impl BackwardBand {
    fn new((y0, y1): (u32, u32), width: u32, px: &BackwardPixels<'_>, bg: [f32; 3]) -> Self {
        let stride = stride(width);
        let len = (y1 - y0) as usize * stride;
        let mut band = Self {
            y0,
            t: vec![0.0; len],
            t_final: vec![0.0; len],
            v_c: [vec![0.0; len], vec![0.0; len], vec![0.0; len]],
            v_d: vec![0.0; len],
            v_tail: vec![0.0; len],
            buf: [vec![0.0; len], vec![0.0; len], vec![0.0; len], vec![0.0; len]],
            group_full: vec![false; len / LANES],
        };
        for y in y0..y1 {
            for x in 0..width as usize {
                let (q, p) = ((y - y0) as usize * stride + x, y as usize * width as usize + x);
                let vc = px.v_colour.get(p).copied().unwrap_or([0.0; 3]);
                band.t_final[q] = px.transmittance[p];
                band.t[q] = px.transmittance[p];
                for ch in 0..3 {
                    band.v_c[ch][q] = vc[ch];
                }
                band.v_d[q] = px.v_d[p];
                band.group_full[q / LANES] |= vc.iter().any(|v| *v != 0.0) || px.v_d[p] != 0.0;
                band.v_tail[q] = px.v_a[p] - (bg[0] * vc[0] + bg[1] * vc[1] + bg[2] * vc[2]);
            }
        }
        band
    }
}

/// Replays one band's tape back to front: for each (splat, lane group) the forward recorded,
/// the tile path's `group_avx2` arithmetic on the recorded `exp(-sigma)`, each splat's
/// gradient accumulated in registers across its (consecutive) entries. Returns (Gaussian id,
/// record) for every splat with a non-zero record.
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_lines)]
fn backward_band<const COLOUR: bool>(
    splats: &[Splat2d],
    entries: &[TapeEntry],
    opts: &RenderOptions,
    width: u32,
    band: &mut BackwardBand,
) -> Vec<(u32, Record)> {
    let splat = _mm256_set1_ps;
    let stride = stride(width);
    let lane_index = _mm256_setr_ps(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0);
    let (one, zero) = (splat(1.0), _mm256_setzero_ps());
    let max_alpha = splat(opts.max_alpha);
    let mut records = Vec::new();
    let flush = |gi: usize, acc: &[__m256; 10], records: &mut Vec<(u32, Record)>| {
        let rec: Record = std::array::from_fn(|r| {
            // SAFETY: __m256 and [f32; 8] have the same size, and every bit pattern is a valid f32.
            let lanes = unsafe { std::mem::transmute::<__m256, [f32; LANES]>(acc[r]) };
            lanes.iter().sum()
        });
        if rec.iter().any(|v| *v != 0.0) {
            records.push((splats[gi].id, rec));
        }
    };
    let mut acc = [zero; 10];
    let mut current: Option<usize> = None;
    for e in entries.iter().rev() {
        let gi = e.splat as usize;
        if current != Some(gi) {
            if let Some(prev) = current {
                flush(prev, &acc, &mut records);
            }
            current = Some(gi);
            acc = [zero; 10];
        }
        let s = &splats[gi];
        let [ca, cb, cc] = s.conic;
        let (c0, c1, c2, z) = (splat(s.colour[0]), splat(s.colour[1]), splat(s.colour[2]), splat(s.depth));
        // The forward's pixel offsets, to the bit.
        let dy = (e.y as f32 + 0.5) - s.v;
        let dyv = splat(dy);
        let dx = _mm256_sub_ps(_mm256_add_ps(splat(e.gx as f32 + 0.5), lane_index), splat(s.u));
        let p = (e.y - band.y0) as usize * stride + e.gx as usize;
        // SAFETY (loads and stores): `p` starts a lane group inside the band's rows.
        unsafe {
            let vis = _mm256_loadu_ps(e.vis.as_ptr());
            let mask = _mm256_cmp_ps::<_CMP_NEQ_OQ>(vis, zero);
            let raw = _mm256_mul_ps(splat(s.opacity), vis);
            let alpha = _mm256_min_ps(raw, max_alpha);
            let ra = _mm256_div_ps(one, _mm256_sub_ps(one, alpha));
            // v_alpha = ra T_final v_tail + sum_ch (c T - buf ra) v_c + (z T - buf_d ra) v_d
            let mut v_alpha = _mm256_mul_ps(_mm256_mul_ps(ra, load(&band.t_final, p)), load(&band.v_tail, p));
            if band.group_full[p / LANES] {
                let t = _mm256_blendv_ps(load(&band.t, p), _mm256_mul_ps(load(&band.t, p), ra), mask);
                store(&mut band.t, p, t);
                let fac = _mm256_and_ps(mask, _mm256_mul_ps(alpha, t));
                let vd = load(&band.v_d, p);
                let bufd = load(&band.buf[3], p);
                if COLOUR {
                    let (vc0, vc1, vc2) = (load(&band.v_c[0], p), load(&band.v_c[1], p), load(&band.v_c[2], p));
                    let (buf0, buf1, buf2) = (load(&band.buf[0], p), load(&band.buf[1], p), load(&band.buf[2], p));
                    v_alpha = _mm256_fmadd_ps(_mm256_fnmadd_ps(buf0, ra, _mm256_mul_ps(c0, t)), vc0, v_alpha);
                    v_alpha = _mm256_fmadd_ps(_mm256_fnmadd_ps(buf1, ra, _mm256_mul_ps(c1, t)), vc1, v_alpha);
                    v_alpha = _mm256_fmadd_ps(_mm256_fnmadd_ps(buf2, ra, _mm256_mul_ps(c2, t)), vc2, v_alpha);
                    store(&mut band.buf[0], p, _mm256_fmadd_ps(c0, fac, buf0));
                    store(&mut band.buf[1], p, _mm256_fmadd_ps(c1, fac, buf1));
                    store(&mut band.buf[2], p, _mm256_fmadd_ps(c2, fac, buf2));
                    acc[6] = _mm256_add_ps(acc[6], _mm256_mul_ps(fac, vc0));
                    acc[7] = _mm256_add_ps(acc[7], _mm256_mul_ps(fac, vc1));
                    acc[8] = _mm256_add_ps(acc[8], _mm256_mul_ps(fac, vc2));
                }
                v_alpha = _mm256_fmadd_ps(_mm256_fnmadd_ps(bufd, ra, _mm256_mul_ps(z, t)), vd, v_alpha);
                store(&mut band.buf[3], p, _mm256_fmadd_ps(z, fac, bufd));
                acc[5] = _mm256_add_ps(acc[5], _mm256_mul_ps(fac, vd));
            }
            v_alpha = _mm256_and_ps(mask, v_alpha);
            let unclamped = _mm256_and_ps(mask, _mm256_cmp_ps::<_CMP_LT_OQ>(raw, max_alpha));
            let v_sigma = _mm256_and_ps(unclamped, _mm256_mul_ps(_mm256_sub_ps(zero, raw), v_alpha));
            acc[0] = _mm256_add_ps(acc[0], _mm256_sub_ps(zero, _mm256_mul_ps(v_sigma, _mm256_fmadd_ps(splat(ca), dx, splat(cb * dy)))));
            acc[1] = _mm256_add_ps(acc[1], _mm256_sub_ps(zero, _mm256_mul_ps(v_sigma, _mm256_fmadd_ps(splat(cb), dx, splat(cc * dy)))));
            acc[2] = _mm256_add_ps(acc[2], _mm256_mul_ps(_mm256_mul_ps(splat(0.5), _mm256_mul_ps(dx, dx)), v_sigma));
            acc[3] = _mm256_add_ps(acc[3], _mm256_mul_ps(_mm256_mul_ps(dx, dyv), v_sigma));
            acc[4] = _mm256_add_ps(acc[4], _mm256_mul_ps(splat(0.5 * dy * dy), v_sigma));
            acc[9] = _mm256_add_ps(acc[9], _mm256_and_ps(unclamped, _mm256_mul_ps(vis, v_alpha)));
        }
    }
    if let Some(prev) = current {
        flush(prev, &acc, &mut records);
    }
    records
}

/// The backward pass of a scatter render from its tape: per-splat image-space gradients
/// indexed by Gaussian id, summed band by band in order.
pub(crate) fn backward(splats: &[Splat2d], opts: &RenderOptions, width: u32, px: &BackwardPixels<'_>, tape: &ScatterTape, per_splat: &mut [Record]) {
    let records: Vec<Vec<(u32, Record)>> = tape
        .bands
        .par_iter()
        .map(|bt| {
            let mut band = BackwardBand::new(bt.rows, width, px, opts.background);
            // SAFETY: this path is chosen only when the CPU has AVX2 and FMA.
            unsafe {
                if px.v_colour.is_empty() {
                    backward_band::<false>(splats, &bt.entries, opts, width, &mut band)
                } else {
                    backward_band::<true>(splats, &bt.entries, opts, width, &mut band)
                }
            }
        })
        .collect();
    for band in &records {
        for (id, rec) in band {
            let acc = &mut per_splat[*id as usize];
            for k in 0..rec.len() {
                acc[k] += rec[k];
            }
        }
    }
}
