//! Analytic gradients of the rasteriser against central finite differences: the 7 pose
//! parameters and every Gaussian parameter class, for losses on opacity, accumulated depth,
//! expected depth and colour, on constructed scenes and on a crop of a real splat file.
//!
//! The analytic side is the f32 renderer in its smoothed-cutoff mode. The finite differences
//! are taken of the independent f64 renderer in `common` (no alpha cutoff at all, no early
//! stop), with the compositing order of the base camera held fixed: f32 central differences
//! drown in rendering noise at the 1e-3 level, and re-sorting by depth makes the image jump
//! where two splats swap order, which no gradient describes.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_renderer::backward::{PixelGradients, Wants, backward};
use gsnav_renderer::camera::{Intrinsics, PinholeCamera, look_at};
use gsnav_renderer::raster::{Rasteriser, RenderOptions, RenderOutput, depth_ranks, render};
use gsnav_renderer::{Camera, GaussianSet, data, ply};
use nalgebra::{Isometry3, Point3, Vector3};

mod common;
use common::{Pose64, Render64, Rules, render64};

#[derive(Clone, Copy, Debug, PartialEq)]
enum Output {
    Opacity,
    DepthAcc,
    DepthExpected,
    /// Expected depth at a few chosen pixels only (what the ray-occlusion loss samples).
    DepthAtPixels,
    Colour,
}

/// Deterministic pseudo-random numbers in [0, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        ((self.0 >> 40) as f32) / (1u64 << 24) as f32
    }
}

/// A linear loss sum_p w_p * out_p with fixed random weights (its image gradient is w).
struct Loss {
    output: Output,
    w: Vec<f32>,
    w_rgb: Vec<[f32; 3]>,
}

impl Loss {
    fn new(output: Output, n: usize, seed: u64) -> Self {
        let mut r = Lcg(seed);
        Self { output, w: (0..n).map(|_| r.next() - 0.3).collect(), w_rgb: (0..n).map(|_| [r.next() - 0.3, r.next() - 0.3, r.next() - 0.3]).collect() }
    }
    /// Expected depth D / A is ill-conditioned where A is tiny (the smoothed cutoff leaves
    /// A ~ 1e-7 far from every splat); like the ray-occlusion loss, weigh only covered pixels.
    fn masked_for(mut self, fwd: &RenderOutput) -> Self {
        if matches!(self.output, Output::DepthExpected | Output::DepthAtPixels) {
            for (w, a) in self.w.iter_mut().zip(&fwd.opacity) {
                if *a < 0.3 {
                    *w = 0.0;
                }
            }
        }
        if self.output == Output::DepthAtPixels {
            // Keep every 25th covered pixel: a sparse set, as L_vis samples along a ray.
            let mut covered = 0;
            let mut kept = 0;
            for w in &mut self.w {
                if *w != 0.0 {
                    covered += 1;
                    if covered % 25 != 0 {
                        *w = 0.0;
                    } else {
                        kept += 1;
                    }
                }
            }
            assert!(kept >= 5, "only {kept} sampled pixels");
        }
        self
    }
    fn value(&self, out: &Render64) -> f64 {
        let dot = |v: &[f64]| v.iter().zip(&self.w).map(|(a, b)| a * f64::from(*b)).sum::<f64>();
        match self.output {
            Output::Opacity => dot(&out.opacity),
            Output::DepthAcc => dot(&out.depth_acc),
            Output::DepthExpected | Output::DepthAtPixels => dot(&out.depth_expected),
            Output::Colour => out.colour.iter().zip(&self.w_rgb).map(|(c, w)| (0..3).map(|k| c[k] * f64::from(w[k])).sum::<f64>()).sum(),
        }
    }
    fn pixel_gradients(&self) -> PixelGradients<'_> {
        match self.output {
            Output::Opacity => PixelGradients { opacity: Some(&self.w), ..PixelGradients::default() },
            Output::DepthAcc => PixelGradients { depth_acc: Some(&self.w), ..PixelGradients::default() },
            Output::DepthExpected | Output::DepthAtPixels => PixelGradients { depth_expected: Some(&self.w), ..PixelGradients::default() },
            Output::Colour => PixelGradients { colour: Some(&self.w_rgb), ..PixelGradients::default() },
        }
    }
}

fn opts() -> RenderOptions {
    RenderOptions { smooth_cutoff: true, keep_backward_state: true, background: [0.2, 0.3, 0.4], ..RenderOptions::default() }
}

/// Both rasterisers: every analytic gradient is checked through each (on CPUs without AVX2
/// `Scatter` takes the tile path, and the check repeats it).
const RASTERISERS: [Rasteriser; 2] = [Rasteriser::Tiles, Rasteriser::Scatter];

fn constructed_scene() -> GaussianSet {
    let mut g = GaussianSet::with_sh_degree(0);
    let mut r = Lcg(7);
    for i in 0..14 {
        let mean = [(r.next() - 0.5) * 1.6, (r.next() - 0.5) * 1.2, 2.0 + r.next() * 3.0];
        let q = [r.next() - 0.5, r.next() - 0.5, r.next() - 0.5, r.next() - 0.5];
        let scale = [0.08 + 0.3 * r.next(), 0.08 + 0.3 * r.next(), 0.05 + 0.2 * r.next()].map(f32::ln);
        // Opacities 0.25-0.85: alpha stays below the MAX_ALPHA clamp.
        let o: f32 = 0.25 + 0.6 * r.next();
        g.push_rgb(mean, q, scale, (o / (1.0 - o)).ln(), [r.next(), r.next(), r.next()]);
        let _ = i;
    }
    g
}

/// The relative error of the whole vector, ||analytic - fd|| / ||fd||, and the worst relative
/// error over the components above 1% of the largest (tinier ones are judged through the vector
/// error, since the f32 analytic gradient itself carries ~1e-7 absolute noise).
fn compare(name: &str, analytic: &[f64], fd: &[f64]) -> (f64, f64) {
    let scale = fd.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(scale > 0.0, "{name}: finite differences are all zero (test cannot fail)");
    let mut worst = 0.0f64;
    for (a, f) in analytic.iter().zip(fd) {
        if f.abs() > 1e-2 * scale {
            worst = worst.max((a - f).abs() / f.abs());
        }
    }
    let num: f64 = analytic.iter().zip(fd).map(|(a, f)| (a - f).powi(2)).sum::<f64>().sqrt();
    let den: f64 = fd.iter().map(|f| f * f).sum::<f64>().sqrt();
    (worst, num / den)
}

/// Rules of the f64 reference for finite differences: no cutoff, no early stop, so it is smooth.
fn fd_rules() -> Rules {
    Rules { alpha_threshold: 0.0, transmittance_stop: 0.0, ..Rules::smooth([0.2, 0.3, 0.4]) }
}

fn pose_check(g: &GaussianSet, base: &PinholeCamera, output: Output, seed: u64) -> (f64, f64) {
    let n = (base.intrinsics.width * base.intrinsics.height) as usize;
    let fwd = render(g, &Camera::Pinhole(*base), &RenderOptions { rasteriser: Rasteriser::Tiles, ..opts() }).unwrap();
    let loss = Loss::new(output, n, seed).masked_for(&fwd);
    let analytic_by = |rasteriser: Rasteriser| -> Vec<f64> {
        let o = RenderOptions { rasteriser, ..opts() };
        let fwd = render(g, &Camera::Pinhole(*base), &o).unwrap();
        let grads = backward(g, base, &o, &fwd, &loss.pixel_gradients(), Wants { pose: true, gaussians: false }).unwrap();
        grads.pose.unwrap().as_array().iter().map(|v| f64::from(*v)).collect()
    };
    let ranks = depth_ranks(g, base);
    let base64 = Pose64::from_isometry(&base.world_from_camera);
    let x0 = [base64.position[0], base64.position[1], base64.position[2], base64.rotation[0], base64.rotation[1], base64.rotation[2], base64.rotation[3]];
    let f = |x: &[f64; 7]| {
        let pose = Pose64 { position: [x[0], x[1], x[2]], rotation: [x[3], x[4], x[5], x[6]] };
        loss.value(&render64(g, &pose, &base.intrinsics, &fd_rules(), Some(&ranks)))
    };
    let h = 1e-6;
    let fd: Vec<f64> = (0..7)
        .map(|k| {
            let (mut a, mut b) = (x0, x0);
            a[k] += h;
            b[k] -= h;
            (f(&a) - f(&b)) / (2.0 * h)
        })
        .collect();
    let mut worst = (0.0f64, 0.0f64);
    for rasteriser in RASTERISERS {
        let analytic = analytic_by(rasteriser);
        let r = compare(&format!("pose {output:?} {rasteriser:?}"), &analytic, &fd);
        eprintln!("pose {output:?} {rasteriser:?}: worst component {:.2e}, vector {:.2e}\n  analytic {analytic:.5?}\n  fd       {fd:.5?}", r.0, r.1);
        worst = (worst.0.max(r.0), worst.1.max(r.1));
    }
    worst
}

fn test_intrinsics() -> Intrinsics {
    Intrinsics::from_hfov(64, 48, 70f32.to_radians())
}

/// The camera most checks view the constructed scene from.
fn scene_camera() -> PinholeCamera {
    let pose = look_at(&Point3::new(0.3, -0.2, -0.4), &Point3::new(0.0, 0.0, 3.5), &-Vector3::y()).unwrap();
    PinholeCamera { world_from_camera: pose, intrinsics: test_intrinsics() }
}

#[test]
fn pose_gradients_match_finite_differences_on_a_constructed_scene() {
    let g = constructed_scene();
    let cam = scene_camera();
    for (i, output) in [Output::Opacity, Output::DepthAcc, Output::DepthExpected, Output::DepthAtPixels, Output::Colour].into_iter().enumerate() {
        let (worst, vector) = pose_check(&g, &cam, output, 100 + i as u64);
        assert!(worst <= 1e-3 && vector <= 1e-3, "{output:?}: worst {worst:.2e}, vector {vector:.2e}");
    }
}

type Getter = fn(&mut GaussianSet, usize, usize) -> &mut f32;

fn param_check(g: &GaussianSet, cam: &PinholeCamera, output: Output, seed: u64, splats: &[usize]) -> Vec<(&'static str, f64, f64)> {
    let n = (cam.intrinsics.width * cam.intrinsics.height) as usize;
    let fwd = render(g, &Camera::Pinhole(*cam), &RenderOptions { rasteriser: Rasteriser::Tiles, ..opts() }).unwrap();
    let loss = Loss::new(output, n, seed).masked_for(&fwd);
    let grads_by: Vec<_> = RASTERISERS
        .iter()
        .map(|&rasteriser| {
            let o = RenderOptions { rasteriser, ..opts() };
            let fwd = render(g, &Camera::Pinhole(*cam), &o).unwrap();
            backward(g, cam, &o, &fwd, &loss.pixel_gradients(), Wants { pose: false, gaussians: true }).unwrap().gaussians.unwrap()
        })
        .collect();
    let ranks = depth_ranks(g, cam);
    let pose = Pose64::from_isometry(&cam.world_from_camera);
    let f = |gg: &GaussianSet| loss.value(&render64(gg, &pose, &cam.intrinsics, &fd_rules(), Some(&ranks)));
    let mut results = Vec::new();
    let k = g.coeffs_per_splat();
    let classes: [(&'static str, usize, Getter); 5] = [
        ("means", 3, |g, i, c| &mut g.means[i][c]),
        ("log_scales", 3, |g, i, c| &mut g.log_scales[i][c]),
        ("rotations", 4, |g, i, c| &mut g.rotations[i][c]),
        ("opacity_logits", 1, |g, i, _| &mut g.opacity_logits[i]),
        ("sh_dc", 3, |g, i, c| {
            let k = g.coeffs_per_splat();
            &mut g.sh[i * k][c]
        }),
    ];
    for (name, dims, get) in classes {
        if output != Output::Colour && name == "sh_dc" {
            continue; // colour coefficients do not affect opacity or depth
        }
        let mut analytic: Vec<Vec<f64>> = vec![Vec::new(); grads_by.len()];
        let mut fd = Vec::new();
        for &i in splats {
            for c in 0..dims {
                for (grads, analytic) in grads_by.iter().zip(&mut analytic) {
                    let a = match name {
                        "means" => grads.means[i][c],
                        "log_scales" => grads.log_scales[i][c],
                        "rotations" => grads.rotations[i][c],
                        "opacity_logits" => grads.opacity_logits[i],
                        _ => grads.sh[i * k][c],
                    };
                    analytic.push(f64::from(a));
                }
                // Central difference over the representable f32 step.
                let h = 1e-4f32;
                let mut plus = g.clone();
                *get(&mut plus, i, c) += h;
                let mut minus = g.clone();
                *get(&mut minus, i, c) -= h;
                let step = f64::from(*get(&mut plus, i, c)) - f64::from(*get(&mut minus, i, c));
                let d = (f(&plus) - f(&minus)) / step;
                fd.push(d);
            }
        }
        let (mut worst, mut vector) = (0.0f64, 0.0f64);
        for (rasteriser, analytic) in RASTERISERS.iter().zip(&analytic) {
            let r = compare(name, analytic, &fd);
            eprintln!("{output:?} {name} {rasteriser:?}: worst {:.2e} vector {:.2e}", r.0, r.1);
            if std::env::var_os("GRAD_DEBUG").is_some() {
                for (a, f) in analytic.iter().zip(&fd) {
                    eprintln!("    {a:12.6} {f:12.6} {:.2e}", (a - f).abs() / f.abs().max(1e-12));
                }
            }
            (worst, vector) = (worst.max(r.0), vector.max(r.1));
        }
        results.push((name, worst, vector));
    }
    results
}

#[test]
fn gaussian_gradients_match_finite_differences_on_a_constructed_scene() {
    let g = constructed_scene();
    let pose = look_at(&Point3::new(0.1, 0.0, -0.5), &Point3::new(0.0, 0.0, 3.0), &-Vector3::y()).unwrap();
    let cam = PinholeCamera { world_from_camera: pose, intrinsics: test_intrinsics() };
    let splats: Vec<usize> = (0..g.len()).collect();
    for (i, output) in [Output::Opacity, Output::DepthAcc, Output::DepthExpected, Output::Colour].into_iter().enumerate() {
        for (name, worst, vector) in param_check(&g, &cam, output, 200 + i as u64, &splats) {
            if output != Output::Colour && name == "sh_dc" {
                continue; // colour coefficients do not affect opacity or depth
            }
            assert!(worst <= 1e-3 && vector <= 1e-3, "{output:?} {name}: worst {worst:.2e}, vector {vector:.2e}");
        }
    }
}

/// Playbot splats inside a box around its head, rendered with SH degree 0 (the pose gradient
/// treats view-dependent colour as fixed, like gsplat).
fn real_crop() -> Option<(GaussianSet, PinholeCamera)> {
    let dir = data::data_dir_or_skip("gradient checks on a real splat crop")?;
    let g = ply::read_ply(dir.join("splats/playbot_lod5.ply")).unwrap();
    let (lo, hi) = g.robust_bounds(0.98).unwrap();
    let centre = Vector3::from(lo).lerp(&Vector3::from(hi), 0.5);
    let keep: Vec<usize> = (0..g.len()).filter(|&i| (Vector3::from(g.means[i]) - centre).norm() < 0.35).collect();
    assert!(keep.len() > 100, "crop has only {} splats", keep.len());
    let mut crop = g.subset(&keep);
    // Keep opacities below the MAX_ALPHA clamp so every splat passes gradient.
    for o in &mut crop.opacity_logits {
        *o = o.min(3.0);
    }
    let eye = Point3::from(centre + Vector3::new(0.1, -0.15, -1.2));
    let pose = look_at(&eye, &Point3::from(centre), &-Vector3::y()).unwrap();
    Some((crop, PinholeCamera { world_from_camera: pose, intrinsics: test_intrinsics() }))
}

#[test]
fn pose_gradients_match_finite_differences_on_a_real_crop() {
    let Some((g, cam)) = real_crop() else { return };
    let mut g0 = g;
    g0.sh = (0..g0.len()).map(|i| g0.sh_of(i)[0]).collect();
    g0.sh_degree = 0;
    for (i, output) in [Output::Opacity, Output::DepthExpected, Output::Colour].into_iter().enumerate() {
        let (worst, vector) = pose_check(&g0, &cam, output, 300 + i as u64);
        assert!(vector <= 1e-3 && worst <= 1e-3, "{output:?}: worst {worst:.2e}, vector {vector:.2e}");
    }
}

#[test]
fn gaussian_gradients_match_finite_differences_on_a_real_crop() {
    let Some((g, cam)) = real_crop() else { return };
    let mut g0 = g;
    g0.sh = (0..g0.len()).map(|i| g0.sh_of(i)[0]).collect();
    g0.sh_degree = 0;
    // Check the splats that matter most: the 12 with the largest opacity gradient.
    let o = opts();
    let n = (cam.intrinsics.width * cam.intrinsics.height) as usize;
    let loss = Loss::new(Output::Colour, n, 400);
    let fwd = render(&g0, &Camera::Pinhole(cam), &o).unwrap();
    let gr = backward(&g0, &cam, &o, &fwd, &loss.pixel_gradients(), Wants { pose: false, gaussians: true }).unwrap().gaussians.unwrap();
    let mut idx: Vec<usize> = (0..g0.len()).collect();
    idx.sort_by(|&a, &b| gr.opacity_logits[b].abs().total_cmp(&gr.opacity_logits[a].abs()));
    idx.truncate(12);
    for (i, output) in [Output::Opacity, Output::DepthExpected, Output::Colour].into_iter().enumerate() {
        for (name, worst, vector) in param_check(&g0, &cam, output, 400 + i as u64, &idx) {
            if output != Output::Colour && name == "sh_dc" {
                continue;
            }
            assert!(worst <= 1e-3 && vector <= 1e-3, "{output:?} {name}: worst {worst:.2e}, vector {vector:.2e}");
        }
    }
}

#[test]
fn portable_paths_give_the_same_gradients() {
    // Forward and backward without AVX2: the same gradients as the SIMD paths (to f32 rounding).
    let g = constructed_scene();
    let cam = scene_camera();
    let n = (cam.intrinsics.width * cam.intrinsics.height) as usize;
    let run = |simd: bool| {
        let o = RenderOptions { simd, ..opts() };
        let fwd = render(&g, &Camera::Pinhole(cam), &o).unwrap();
        let loss = Loss::new(Output::Colour, n, 9);
        let gr = backward(&g, &cam, &o, &fwd, &loss.pixel_gradients(), Wants { pose: true, gaussians: true }).unwrap();
        (fwd, gr)
    };
    let (fa, ga) = run(true);
    let (fb, gb) = run(false);
    let img = fa.colour.iter().zip(&fb.colour).flat_map(|(a, b)| (0..3).map(move |c| (a[c] - b[c]).abs())).fold(0.0f32, f32::max);
    assert!(img < 1e-5, "images differ by {img}");
    let pa = ga.pose.unwrap().as_array();
    let pb = gb.pose.unwrap().as_array();
    let scale = pa.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    for k in 0..7 {
        assert!((pa[k] - pb[k]).abs() <= 1e-4 * scale, "pose component {k}: {} vs {}", pa[k], pb[k]);
    }
    let (ma, mb) = (ga.gaussians.unwrap().means, gb.gaussians.unwrap().means);
    let scale = ma.iter().flatten().fold(0.0f32, |m, v| m.max(v.abs()));
    for (a, b) in ma.iter().flatten().zip(mb.iter().flatten()) {
        assert!((a - b).abs() <= 1e-4 * scale, "{a} vs {b}");
    }
}

#[test]
fn backward_needs_the_forward_state() {
    let g = constructed_scene();
    let cam = PinholeCamera { world_from_camera: Isometry3::identity(), intrinsics: test_intrinsics() };
    let plain = RenderOptions::default();
    let fwd = render(&g, &Camera::Pinhole(cam), &plain).unwrap();
    let w = vec![1.0f32; fwd.opacity.len()];
    let pg = PixelGradients { opacity: Some(&w), ..PixelGradients::default() };
    assert!(backward(&g, &cam, &plain, &fwd, &pg, Wants { pose: true, gaussians: false }).is_err());
    let short = vec![1.0f32; 3];
    let fwd2 = render(&g, &Camera::Pinhole(cam), &opts()).unwrap();
    let bad = PixelGradients { opacity: Some(&short), ..PixelGradients::default() };
    assert!(backward(&g, &cam, &opts(), &fwd2, &bad, Wants { pose: true, gaussians: false }).is_err());
}

#[test]
fn scatter_and_tile_gradients_agree_on_a_real_scene() {
    // The free-viewpoint optimiser's case: 160 x 120 of a real splat file. Two sets of losses:
    // opacity, expected depth and colour on every pixel; and the optimiser's own shape, opacity
    // on every pixel with expected depth on a sparse set of pixels and no colour, where the
    // splat-order backward takes its order-free path in the lane groups without a depth
    // gradient and the full one in the others. The per-(splat, pixel) terms are the same in
    // both paths; only the summation order differs.
    let Some(dir) = data::data_dir_or_skip("scatter vs tile gradients on a real splat file") else { return };
    let g = ply::read_ply(dir.join("splats/playbot_lod4.ply")).unwrap();
    let cam = gsnav_renderer::camera::frame_all(&g, &-Vector3::y(), 60f32.to_radians(), 160, 120).unwrap();
    let n = 160 * 120;
    let loss = Loss::new(Output::Colour, n, 11);
    let v_a = vec![-0.5f32; n];
    let v_d: Vec<f32> = (0..n).map(|p| ((p * 7919) % 13) as f32 * 0.01 - 0.06).collect();
    let v_d_sparse: Vec<f32> = (0..n).map(|p| if p % 389 == 0 { 0.05 } else { 0.0 }).collect();
    let every_pixel = PixelGradients { opacity: Some(&v_a), depth_expected: Some(&v_d), ..loss.pixel_gradients() };
    let optimiser_like = PixelGradients { opacity: Some(&v_a), depth_expected: Some(&v_d_sparse), ..PixelGradients::default() };
    for (case, pg) in [("every pixel", &every_pixel), ("optimiser-like", &optimiser_like)] {
        let run = |rasteriser| {
            let o = RenderOptions { keep_backward_state: true, rasteriser, ..RenderOptions::default() };
            let fwd = render(&g, &Camera::Pinhole(cam), &o).unwrap();
            let grads = backward(&g, &cam, &o, &fwd, pg, Wants { pose: true, gaussians: true }).unwrap();
            (fwd.rasteriser, grads)
        };
        let (used_t, gt) = run(Rasteriser::Tiles);
        let (used_s, gs) = run(Rasteriser::Scatter);
        assert_eq!(used_t, Rasteriser::Tiles);
        assert_eq!(used_s, if common::cpu_scatters() { Rasteriser::Scatter } else { Rasteriser::Tiles });
        let (pt, ps) = (gt.pose.unwrap().as_array(), gs.pose.unwrap().as_array());
        let scale = pt.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        assert!(scale > 0.0);
        for k in 0..7 {
            assert!((pt[k] - ps[k]).abs() <= 1e-4 * scale, "{case}: pose component {k}: {} vs {}", pt[k], ps[k]);
        }
        let (a, b) = (gt.gaussians.unwrap(), gs.gaussians.unwrap());
        let rel = |x: &[f32], y: &[f32]| {
            let diff: f64 = x.iter().zip(y).map(|(a, b)| f64::from((a - b).abs())).sum();
            let norm: f64 = x.iter().map(|a| f64::from(a.abs())).sum();
            assert!(norm > 0.0, "{case}: a gradient class is all zero");
            diff / norm
        };
        for (name, x, y) in [
            ("means", a.means.as_flattened(), b.means.as_flattened()),
            ("log-scales", a.log_scales.as_flattened(), b.log_scales.as_flattened()),
            ("opacity logits", &a.opacity_logits[..], &b.opacity_logits[..]),
        ] {
            let r = rel(x, y);
            assert!(r < 1e-5, "{case}: {name} differ by {r:.2e}");
        }
        if case == "every pixel" {
            let r = rel(a.sh.as_flattened(), b.sh.as_flattened());
            assert!(r < 1e-5, "{case}: sh differ by {r:.2e}");
        }
    }
}

#[test]
fn a_render_without_colour_differentiates_opacity_and_depth_alike() {
    // colour = false skips SH and the colour sums; opacity and depth, and their gradients,
    // stay exactly what the full render gives, and a colour gradient is refused.
    let g = constructed_scene();
    let cam = scene_camera();
    let n = (cam.intrinsics.width * cam.intrinsics.height) as usize;
    for rasteriser in RASTERISERS {
        let full = RenderOptions { rasteriser, ..opts() };
        let lean = RenderOptions { colour: false, ..full };
        let (a, b) = (render(&g, &Camera::Pinhole(cam), &full).unwrap(), render(&g, &Camera::Pinhole(cam), &lean).unwrap());
        assert_eq!(a.opacity, b.opacity);
        assert_eq!(a.depth_expected, b.depth_expected);
        let bg = lean.background;
        assert!(b.colour.iter().zip(b.transmittance.as_ref().unwrap()).all(|(c, t)| *c == [t * bg[0], t * bg[1], t * bg[2]]));
        let loss = Loss::new(Output::DepthExpected, n, 5);
        let v_a = vec![0.3f32; n];
        let pg = PixelGradients { opacity: Some(&v_a), ..loss.pixel_gradients() };
        let ga = backward(&g, &cam, &full, &a, &pg, Wants { pose: true, gaussians: false }).unwrap().pose.unwrap().as_array();
        let gb = backward(&g, &cam, &lean, &b, &pg, Wants { pose: true, gaussians: false }).unwrap().pose.unwrap().as_array();
        assert_eq!(ga, gb, "{rasteriser:?}");
        let colour_loss = Loss::new(Output::Colour, n, 6);
        assert!(backward(&g, &cam, &lean, &b, &colour_loss.pixel_gradients(), Wants { pose: true, gaussians: false }).is_err());
    }
}

#[test]
fn backward_of_a_prepared_set_equals_backward() {
    let g = constructed_scene();
    let cam = scene_camera();
    let n = (cam.intrinsics.width * cam.intrinsics.height) as usize;
    let loss = Loss::new(Output::Colour, n, 21);
    for rasteriser in RASTERISERS {
        let o = RenderOptions { rasteriser, ..opts() };
        let prepared = gsnav_renderer::PreparedGaussians::new(&g, &o);
        let mut fwd = RenderOutput::default();
        gsnav_renderer::render_prepared_into(&prepared, &Camera::Pinhole(cam), &o, &mut fwd).unwrap();
        let wants = Wants { pose: true, gaussians: true };
        let a = backward(&g, &cam, &o, &fwd, &loss.pixel_gradients(), wants).unwrap();
        let b = gsnav_renderer::backward::backward_prepared(&prepared, &cam, &o, &fwd, &loss.pixel_gradients(), wants).unwrap();
        assert_eq!(a, b, "{rasteriser:?}");
        // Without the kept projection both recompute it, and agree again.
        fwd.projected = None;
        let c = gsnav_renderer::backward::backward_prepared(&prepared, &cam, &o, &fwd, &loss.pixel_gradients(), wants).unwrap();
        assert_eq!(a, c, "{rasteriser:?} recomputed");
        let other = RenderOptions { smooth_cutoff: !o.smooth_cutoff, ..o };
        assert!(gsnav_renderer::backward::backward_prepared(&prepared, &cam, &other, &fwd, &loss.pixel_gradients(), wants).is_err());
    }
}

#[test]
fn a_splat_order_render_without_its_tape_differentiates_alike() {
    // The splat-order backward replays the tape its forward recorded; a render that lacks one
    // (here a tile render, whose images are the same bit for bit, relabelled) gets it recorded
    // again, and the gradients are the same.
    if !common::cpu_scatters() {
        return;
    }
    let g = constructed_scene();
    let cam = scene_camera();
    let n = (cam.intrinsics.width * cam.intrinsics.height) as usize;
    let loss = Loss::new(Output::Colour, n, 31);
    let v_a = vec![0.2f32; n];
    let pg = PixelGradients { opacity: Some(&v_a), ..loss.pixel_gradients() };
    let scatter = RenderOptions { rasteriser: Rasteriser::Scatter, ..opts() };
    let fwd = render(&g, &Camera::Pinhole(cam), &scatter).unwrap();
    assert_eq!(fwd.rasteriser, Rasteriser::Scatter);
    let mut relabelled = render(&g, &Camera::Pinhole(cam), &RenderOptions { rasteriser: Rasteriser::Tiles, ..opts() }).unwrap();
    assert_eq!(relabelled.transmittance, fwd.transmittance);
    relabelled.rasteriser = Rasteriser::Scatter;
    let wants = Wants { pose: true, gaussians: true };
    let (a, b) = (backward(&g, &cam, &scatter, &fwd, &pg, wants).unwrap(), backward(&g, &cam, &scatter, &relabelled, &pg, wants).unwrap());
    assert_eq!(a.pose, b.pose);
    assert_eq!(a.gaussians, b.gaussians);
}

#[test]
fn the_pose_only_chain_equals_the_full_chain() {
    // Pose-only backward passes chain eight splats at a time in lane arrays (vectorised where
    // the CPU has AVX2, portable otherwise); with the parameter gradients wanted too, the pose
    // comes from the per-splat chain. Both, on every rasteriser and with splats beyond the
    // Jacobian's frustum clamp on both axes, agree to f32 rounding.
    let mut g = constructed_scene();
    // Large splats centred beyond the clamp (1.3 x the half field of view: 0.91 across, 0.68 up
    // at z = 1 for the test camera looking down +z) whose footprints still reach the image.
    for (x, y) in [(3.3, 0.2), (-3.4, -0.3), (0.3, 2.6), (-0.2, -2.7)] {
        g.push_rgb([x, y, 3.0], [1.0, 0.1, 0.2, 0.0], [0.9f32, 0.7, 0.5].map(f32::ln), 0.0, [0.6, 0.4, 0.2]);
    }
    let n = (test_intrinsics().width * test_intrinsics().height) as usize;
    let axis =
        PinholeCamera { world_from_camera: look_at(&Point3::origin(), &Point3::new(0.0, 0.0, 1.0), &-Vector3::y()).unwrap(), intrinsics: test_intrinsics() };
    for cam in [scene_camera(), axis] {
        for rasteriser in RASTERISERS {
            for simd in [true, false] {
                let o = RenderOptions { rasteriser, simd, ..opts() };
                let fwd = render(&g, &Camera::Pinhole(cam), &o).unwrap();
                let loss = Loss::new(Output::Colour, n, 41);
                let v_d = vec![0.05f32; n];
                let pg = PixelGradients { depth_acc: Some(&v_d), ..loss.pixel_gradients() };
                let lanes = backward(&g, &cam, &o, &fwd, &pg, Wants { pose: true, gaussians: false }).unwrap().pose.unwrap().as_array();
                let full = backward(&g, &cam, &o, &fwd, &pg, Wants { pose: true, gaussians: true }).unwrap().pose.unwrap().as_array();
                let scale = full.iter().fold(0.0f32, |m, v| m.max(v.abs()));
                assert!(scale > 0.0);
                for k in 0..7 {
                    assert!((lanes[k] - full[k]).abs() <= 1e-5 * scale, "{rasteriser:?} simd {simd}: component {k}: {} vs {}", lanes[k], full[k]);
                }
            }
        }
    }
}
