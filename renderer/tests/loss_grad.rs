//! Analytic gradients of `gsnav_renderer::loss` against central finite differences of the same
//! functions' values (whose SSIM is itself checked against scikit-image in `tests/ssim.rs`).
//!
//! Error measure, per component: `|analytic - fd| / max(|analytic|, |fd|, floor)`, where
//! `floor = 1e-6 * max|fd|` only keeps exact zeros from dividing by zero; the bound is 1e-3.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_renderer::loss::{
    BackendLossWeights, backend_loss, l1_loss, l1_loss_rgb, l2_loss, l2_loss_rgb, masked_depth_l2_loss, psnr_db, psnr_rgb_db, ssim_gray, ssim_gray_f64,
    ssim_gray_with_grad, ssim_rgb, ssim_rgb_with_grad,
};

const MAX_REL_ERR: f64 = 1e-3;
/// Finite-difference step for values in 0..1 (a power of two; see [`fd_f32`]).
const FD_STEP: f32 = 1.0 / 4096.0;

struct Rng(u64);

impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Largest per-component relative error (see the module docs).
fn max_rel_err(analytic: &[f64], fd: &[f64]) -> f64 {
    assert_eq!(analytic.len(), fd.len());
    let floor = 1e-6 * fd.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
    analytic.iter().zip(fd).map(|(a, n)| (a - n).abs() / a.abs().max(n.abs()).max(floor)).fold(0.0, f64::max)
}

/// Central differences of `f` at the `f32` point `x`, Richardson-extrapolated from steps `h` and
/// `h/2` (`(4 D(h/2) - D(h)) / 3` cancels the `h^2` error term, which otherwise dominates the
/// tiny gradients of flat real-image regions). `h` is a power of two, so `x +- h` is exact in f32
/// for values in 0..1; the step actually taken is used as the divisor anyway.
fn fd_f32(x: &[f32], h: f32, mut f: impl FnMut(&[f32]) -> f64) -> Vec<f64> {
    let mut p = x.to_vec();
    let mut central = |i: usize, step: f32| {
        let x0 = x[i];
        p[i] = x0 + step;
        let fp = f(&p);
        p[i] = x0 - step;
        let fm = f(&p);
        p[i] = x0;
        (fp - fm) / (f64::from(x0 + step) - f64::from(x0 - step))
    };
    (0..x.len()).map(|i| (4.0 * central(i, 0.5 * h) - central(i, h)) / 3.0).collect()
}

fn random_image(rng: &mut Rng, n: usize) -> Vec<f32> {
    (0..n).map(|_| (0.1 + 0.8 * rng.unit()) as f32).collect()
}

/// A target correlated with `x` (so SSIM is neither 1 nor ~0).
fn correlated(rng: &mut Rng, x: &[f32]) -> Vec<f32> {
    x.iter().map(|&v| (0.6 * f64::from(v) + 0.4 * rng.unit()) as f32).collect()
}

fn to_rgb(flat: &[f32]) -> Vec<[f32; 3]> {
    flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

fn widen(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&a| f64::from(a)).collect()
}

#[test]
fn ssim_gray_f64_gradient_matches_finite_differences() {
    let mut rng = Rng(11);
    for (w, h) in [(11usize, 11usize), (16, 13), (23, 19)] {
        let x: Vec<f64> = (0..w * h).map(|_| 0.1 + 0.8 * rng.unit()).collect();
        let y: Vec<f64> = x.iter().map(|v| 0.5 * v + 0.5 * rng.unit()).collect();
        let analytic = ssim_gray_f64(&x, &y, w, h).unwrap().grad;
        let step = 1e-5;
        let mut p = x.clone();
        let fd: Vec<f64> = (0..x.len())
            .map(|i| {
                p[i] = x[i] + step;
                let fp = ssim_gray_f64(&p, &y, w, h).unwrap().value;
                p[i] = x[i] - step;
                let fm = ssim_gray_f64(&p, &y, w, h).unwrap().value;
                p[i] = x[i];
                (fp - fm) / (2.0 * step)
            })
            .collect();
        let err = max_rel_err(&analytic, &fd);
        println!("SSIM gray f64 {w}x{h}: max rel err {err:.2e}");
        assert!(err <= MAX_REL_ERR, "{w}x{h}: {err}");
        // Every pixel, the borders included, influences the cropped mean.
        assert!(fd.iter().all(|g| g.abs() > 0.0));
    }
}

#[test]
fn ssim_f32_gradients_match_finite_differences() {
    let mut rng = Rng(5);
    let (w, h) = (14usize, 12usize);
    let x = random_image(&mut rng, w * h);
    let y = correlated(&mut rng, &x);
    let g = ssim_gray_with_grad(&x, &y, w, h).unwrap();
    assert!((g.value - ssim_gray(&x, &y, w, h).unwrap()).abs() < 1e-15);
    let fd = fd_f32(&x, FD_STEP, |p| ssim_gray(p, &y, w, h).unwrap());
    let err = max_rel_err(&widen(&g.grad), &fd);
    println!("SSIM gray f32 {w}x{h}: max rel err {err:.2e}");
    assert!(err <= MAX_REL_ERR);

    let xr = random_image(&mut rng, 3 * w * h);
    let yr = correlated(&mut rng, &xr);
    let (xr3, yr3) = (to_rgb(&xr), to_rgb(&yr));
    let g = ssim_rgb_with_grad(&xr3, &yr3, w, h).unwrap();
    assert!((g.value - ssim_rgb(&xr3, &yr3, w, h).unwrap()).abs() < 1e-15);
    let fd = fd_f32(&xr, FD_STEP, |p| ssim_rgb(&to_rgb(p), &yr3, w, h).unwrap());
    let err = max_rel_err(&widen(g.grad.as_flattened()), &fd);
    println!("SSIM rgb f32 {w}x{h}: max rel err {err:.2e}");
    assert!(err <= MAX_REL_ERR);
}

/// A crop of a real 3DMatch frame pair, RGB, 8-bit / 255.
type Rgb = Vec<[f32; 3]>;

fn real_crop(x0: usize, y0: usize, w: usize, h: usize) -> Option<(Rgb, Rgb)> {
    let data = gsnav_renderer::data::data_dir_or_skip("loss gradients on a real image crop")?;
    let load = |frame: &str| {
        let path = data.join(format!("rgbd/3dmatch_studyroom/seq-01/frame-{frame}.color.png"));
        let mut reader = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap())).read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb);
        let width = info.width as usize;
        let mut out = Vec::with_capacity(w * h);
        for y in y0..y0 + h {
            for x in x0..x0 + w {
                let i = 3 * (y * width + x);
                out.push([0, 1, 2].map(|c| f32::from(buf[i + c]) / 255.0));
            }
        }
        out
    };
    Some((load("000000"), load("000001")))
}

#[test]
fn ssim_and_backend_loss_gradients_on_a_real_image_crop() {
    let (w, h) = (32usize, 24usize);
    let Some((a, b)) = real_crop(300, 220, w, h) else { return };
    // SSIM (RGB) of frame 0's crop against frame 1's.
    let g = ssim_rgb_with_grad(&a, &b, w, h).unwrap();
    let fd = fd_f32(a.as_flattened(), FD_STEP, |p| ssim_rgb(&to_rgb(p), &b, w, h).unwrap());
    let err = max_rel_err(&widen(g.grad.as_flattened()), &fd);
    println!("SSIM rgb on a real {w}x{h} crop (ssim {:.4}): max rel err {err:.2e}", g.value);
    assert!(err <= MAX_REL_ERR);

    // Backend loss with a synthetic depth pair (a ramp, a quarter of the measurements missing).
    let mut rng = Rng(99);
    let measured: Vec<f32> = (0..w * h).map(|i| if i % 4 == 1 { 0.0 } else { (1.0 + 0.01 * i as f64) as f32 }).collect();
    let rendered: Vec<f32> = measured.iter().map(|&d| (f64::from(d.max(1.0)) + 0.3 * (rng.unit() - 0.5)) as f32).collect();
    let weights = BackendLossWeights::default();
    let l = backend_loss(&a, &b, &rendered, &measured, w, h, &weights).unwrap();
    let fd_c = fd_f32(a.as_flattened(), FD_STEP, |p| backend_loss(&to_rgb(p), &b, &rendered, &measured, w, h, &weights).unwrap().total);
    let err_c = max_rel_err(&widen(l.grad_colour.as_flattened()), &fd_c);
    let fd_d = fd_f32(&rendered, FD_STEP, |p| backend_loss(&a, &b, p, &measured, w, h, &weights).unwrap().total);
    let err_d = max_rel_err(&widen(&l.grad_depth_per_m), &fd_d);
    println!("backend loss on a real crop: total {:.5}, colour grad max rel err {err_c:.2e}, depth grad {err_d:.2e}", l.total);
    assert!(err_c <= MAX_REL_ERR && err_d <= MAX_REL_ERR);
    for (i, (&g, &f)) in l.grad_depth_per_m.iter().zip(&fd_d).enumerate() {
        if i % 4 == 1 {
            assert!(g == 0.0 && f == 0.0, "pixel {i} has no measurement: {g} {f}");
        }
    }
}

#[test]
fn backend_loss_gradients_on_random_images_with_other_weights() {
    let mut rng = Rng(3);
    let (w, h) = (12usize, 15usize);
    let xr = random_image(&mut rng, 3 * w * h);
    let target = to_rgb(&correlated(&mut rng, &xr));
    let measured: Vec<f32> = (0..w * h).map(|_| if rng.unit() < 0.3 { 0.0 } else { (0.5 + 3.0 * rng.unit()) as f32 }).collect();
    let rendered: Vec<f32> = (0..w * h).map(|_| (0.5 + 3.0 * rng.unit()) as f32).collect();
    let weights = BackendLossWeights { colour_mse_share: 0.6, photometric: 2.0, depth_per_m2: 0.25 };
    let l = backend_loss(&to_rgb(&xr), &target, &rendered, &measured, w, h, &weights).unwrap();
    let fd_c = fd_f32(&xr, FD_STEP, |p| backend_loss(&to_rgb(p), &target, &rendered, &measured, w, h, &weights).unwrap().total);
    let fd_d = fd_f32(&rendered, FD_STEP, |p| backend_loss(&to_rgb(&xr), &target, p, &measured, w, h, &weights).unwrap().total);
    let (err_c, err_d) = (max_rel_err(&widen(l.grad_colour.as_flattened()), &fd_c), max_rel_err(&widen(&l.grad_depth_per_m), &fd_d));
    println!("backend loss random {w}x{h}: colour {err_c:.2e}, depth {err_d:.2e}");
    assert!(err_c <= MAX_REL_ERR && err_d <= MAX_REL_ERR);
}

#[test]
fn backend_loss_value_is_the_papers_formula() {
    // Colour identical (SSIM 1, MSE 0): L = l2 * mean over valid pixels of (D~ - D)^2.
    let (w, h) = (11usize, 12usize);
    let rgb: Vec<[f32; 3]> = (0..w * h).map(|i| [0.2, 0.5, (i % 7) as f32 / 7.0]).collect();
    let measured: Vec<f32> = (0..w * h).map(|i| if i < 12 { 0.0 } else { 2.0 }).collect();
    let rendered: Vec<f32> = (0..w * h).map(|i| if i < 12 { 9.0 } else { 2.5 }).collect();
    let l = backend_loss(&rgb, &rgb, &rendered, &measured, w, h, &BackendLossWeights::default()).unwrap();
    assert_eq!(l.valid_depth_px, w * h - 12);
    assert!((l.ssim - 1.0).abs() < 1e-12 && l.colour_mse == 0.0);
    assert!((l.depth_mse_m2 - 0.25).abs() < 1e-12);
    assert!((l.total - 0.7 * 0.25).abs() < 1e-12, "{}", l.total);
    // Every colour channel off by 0.1 everywhere: MSE 0.01; SSIM of a constant shift, by hand:
    // the variance terms cancel (A2 = B2), so each pixel's SSIM is the luminance term
    // (2 mx my + C1) / (mx^2 + my^2 + C1) of its local means (constant image: the means are the
    // values). With x = 0.3, y = 0.4 everywhere:
    let x = vec![[0.3f32; 3]; w * h];
    let y = vec![[0.4f32; 3]; w * h];
    let depth = vec![1.0f32; w * h];
    let l = backend_loss(&x, &y, &depth, &depth, w, h, &BackendLossWeights::default()).unwrap();
    let (xf, yf) = (f64::from(0.3f32), f64::from(0.4f32));
    let ssim = (2.0 * xf * yf + 1e-4) / (xf * xf + yf * yf + 1e-4);
    let mse = (xf - yf).powi(2);
    assert!((l.ssim - ssim).abs() < 1e-9, "{} vs {ssim}", l.ssim);
    assert!((l.colour_mse - mse).abs() < 1e-12);
    assert!((l.total - (0.2 * mse + 0.8 * (1.0 - ssim))).abs() < 1e-9);
    assert_eq!(l.depth_mse_m2, 0.0);
}

#[test]
fn l1_l2_and_masked_depth_gradients_match_finite_differences() {
    let mut rng = Rng(21);
    let n = 60;
    let r = random_image(&mut rng, n);
    // Keep every |r - t| well above the step so that no kink of |.| lies inside a difference.
    let t: Vec<f32> = r.iter().map(|&v| if rng.unit() < 0.5 { v + 0.05 + 0.1 * rng.unit() as f32 } else { v - 0.05 - 0.1 * rng.unit() as f32 }).collect();
    let h = FD_STEP;
    for (name, analytic, fd) in [
        ("L1", l1_loss(&r, &t).unwrap().grad, fd_f32(&r, h, |p| l1_loss(p, &t).unwrap().value)),
        ("L2", l2_loss(&r, &t).unwrap().grad, fd_f32(&r, h, |p| l2_loss(p, &t).unwrap().value)),
        (
            "L1 rgb",
            l1_loss_rgb(&to_rgb(&r), &to_rgb(&t)).unwrap().grad.as_flattened().to_vec(),
            fd_f32(&r, h, |p| l1_loss_rgb(&to_rgb(p), &to_rgb(&t)).unwrap().value),
        ),
        (
            "L2 rgb",
            l2_loss_rgb(&to_rgb(&r), &to_rgb(&t)).unwrap().grad.as_flattened().to_vec(),
            fd_f32(&r, h, |p| l2_loss_rgb(&to_rgb(p), &to_rgb(&t)).unwrap().value),
        ),
    ] {
        let err = max_rel_err(&widen(&analytic), &fd);
        println!("{name}: max rel err {err:.2e}");
        assert!(err <= MAX_REL_ERR, "{name}: {err}");
    }
    // Values against direct sums.
    let l1: f64 = r.iter().zip(&t).map(|(&a, &b)| f64::from((a - b).abs())).sum::<f64>() / n as f64;
    assert!((l1_loss(&r, &t).unwrap().value - l1).abs() < 1e-6);

    let measured: Vec<f32> = (0..n)
        .map(|i| {
            if i % 3 == 0 {
                0.0
            } else if i == 7 {
                f32::NAN
            } else {
                1.0 + 0.1 * i as f32
            }
        })
        .collect();
    let m = masked_depth_l2_loss(&r, &measured).unwrap();
    assert_eq!(m.valid_px, n - n / 3 - 1);
    let fd = fd_f32(&r, h, |p| masked_depth_l2_loss(p, &measured).unwrap().value);
    let err = max_rel_err(&widen(&m.grad), &fd);
    println!("masked depth L2: max rel err {err:.2e}");
    assert!(err <= MAX_REL_ERR);
    let direct: f64 = (0..n).filter(|i| i % 3 != 0 && *i != 7).map(|i| (f64::from(r[i]) - f64::from(measured[i])).powi(2)).sum::<f64>() / m.valid_px as f64;
    assert!((m.value - direct).abs() < 1e-9);
    // No valid measurement at all: zero loss, zero gradient.
    let none = masked_depth_l2_loss(&r, &vec![0.0; n]).unwrap();
    assert_eq!((none.value, none.valid_px), (0.0, 0));
    assert!(none.grad.iter().all(|&g| g == 0.0));
}

#[test]
fn psnr_of_known_errors() {
    // Every value off by 0.1: MSE 0.01, PSNR 20 dB; off by 1/255 with range 1: 48.13 dB.
    let a = vec![0.5f32; 30];
    let b = vec![0.6f32; 30];
    let mse = (f64::from(0.6f32) - f64::from(0.5f32)).powi(2);
    assert!((psnr_db(&a, &b, 1.0).unwrap() - 10.0 * (1.0 / mse).log10()).abs() < 1e-9);
    assert!((psnr_db(&a, &b, 1.0).unwrap() - 20.0).abs() < 1e-4);
    let c = vec![[0.5f32 + 1.0 / 255.0; 3]; 10];
    let d = vec![[0.5f32; 3]; 10];
    assert!((psnr_rgb_db(&c, &d).unwrap() - 20.0 * 255f64.log10()).abs() < 1e-3);
    assert_eq!(psnr_db(&a, &a, 1.0).unwrap(), f64::INFINITY);
    assert!(psnr_db(&a, &b[..29], 1.0).is_err());
}
