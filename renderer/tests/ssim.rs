//! gsnav's SSIM against scikit-image's `structural_similarity(a, b, gaussian_weights=True,
//! sigma=1.5, use_sample_covariance=False, data_range=1)` on real 3DMatch colour frames.
//!
//! The expected values in `tests/data/ssim_skimage.json` come from
//! `scripts/reference/ssim_skimage.py`; to regenerate them, from the repository root:
//!
//! ```text
//! pip install numpy==2.4.6 scikit-image==0.26.0 pillow==13.0.0
//! python3 scripts/reference/ssim_skimage.py
//! ```
//!
//! Each case names two PNGs under `../shared/data` and the same crop / stride / grayscale steps
//! the script applies (see its docstring); both sides decode the same 8-bit pixels.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use gsnav_renderer::loss::{LossError, ssim_gray, ssim_map_gray, ssim_rgb};

const TOLERANCE: f64 = 1e-4;

struct Planar {
    width: usize,
    height: usize,
    rgb: Vec<[f32; 3]>,
}

fn decode_rgb8(path: &Path) -> (usize, usize, Vec<u8>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb, "{}", path.display());
    assert_eq!(info.bit_depth, png::BitDepth::Eight, "{}", path.display());
    buf.truncate(info.buffer_size());
    (info.width as usize, info.height as usize, buf)
}

/// Decode, /255, crop [x0, y0, w, h], keep every stride-th row and column: the script's steps.
fn load(path: &Path, crop: Option<[usize; 4]>, stride: usize) -> Planar {
    let (w, h, bytes) = decode_rgb8(path);
    let [x0, y0, cw, ch] = crop.unwrap_or([0, 0, w, h]);
    assert!(x0 + cw <= w && y0 + ch <= h);
    let mut rgb = Vec::new();
    let (mut width, mut height) = (0, 0);
    for y in (y0..y0 + ch).step_by(stride) {
        height += 1;
        width = 0;
        for x in (x0..x0 + cw).step_by(stride) {
            width += 1;
            let i = 3 * (y * w + x);
            rgb.push([0, 1, 2].map(|c| (f64::from(bytes[i + c]) / 255.0) as f32));
        }
    }
    Planar { width, height, rgb }
}

/// skimage.color.rgb2gray's weights, as the script writes them out.
fn gray(rgb: &[[f32; 3]]) -> Vec<f32> {
    rgb.iter().map(|p| (0.2125 * f64::from(p[0]) + 0.7154 * f64::from(p[1]) + 0.0721 * f64::from(p[2])) as f32).collect()
}

#[test]
fn ssim_matches_scikit_image_on_real_frames() {
    let Some(data) = gsnav_renderer::data::data_dir_or_skip("SSIM vs scikit-image") else { return };
    let expected: serde_json::Value = serde_json::from_str(include_str!("data/ssim_skimage.json")).unwrap();
    let cases = expected["cases"].as_array().unwrap();
    assert!(cases.len() >= 8);
    let mut worst = 0.0f64;
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let crop = case["crop"].as_array().map(|c| {
            let v: Vec<usize> = c.iter().map(|x| x.as_u64().unwrap() as usize).collect();
            [v[0], v[1], v[2], v[3]]
        });
        let stride = case["stride"].as_u64().unwrap() as usize;
        let a = load(&data.join(case["a"].as_str().unwrap()), crop, stride);
        let b = load(&data.join(case["b"].as_str().unwrap()), crop, stride);
        assert_eq!((a.width, a.height), (case["width"].as_u64().unwrap() as usize, case["height"].as_u64().unwrap() as usize), "{name}: size");
        let got = match case["mode"].as_str().unwrap() {
            "rgb" => ssim_rgb(&a.rgb, &b.rgb, a.width, a.height).unwrap(),
            "gray" => ssim_gray(&gray(&a.rgb), &gray(&b.rgb), a.width, a.height).unwrap(),
            other => panic!("{name}: unknown mode {other}"),
        };
        let want = case["ssim"].as_f64().unwrap();
        let diff = (got - want).abs();
        worst = worst.max(diff);
        println!("{name:40} {}x{}: gsnav {got:.10} skimage {want:.10} |diff| {diff:.2e}", a.width, a.height);
        assert!(diff <= TOLERANCE, "{name}: gsnav {got} vs skimage {want}");
        if let Some(map) = case.get("map").and_then(|m| m.as_array()) {
            // skimage's full map, borders included: checks the 'reflect' border handling too.
            assert_eq!(case["mode"], "gray");
            let ours = ssim_map_gray(&gray(&a.rgb), &gray(&b.rgb), a.width, a.height).unwrap();
            assert_eq!(ours.len(), map.len());
            let worst_px = ours.iter().zip(map).map(|(o, m)| (o - m.as_f64().unwrap()).abs()).fold(0.0, f64::max);
            println!("{name:40} full map: largest |diff| {worst_px:.2e} over {} pixels", ours.len());
            assert!(worst_px <= TOLERANCE, "{name}: full SSIM map differs by {worst_px}");
        }
    }
    println!("largest |gsnav - skimage| = {worst:.2e}");
}

/// A direct, unoptimised SSIM map in f64: 2-D 11x11 window with scipy's 'reflect' border, the
/// definition written out once more without the separable filter or the tap tables.
fn naive_ssim_map(x: &[f32], y: &[f32], w: usize, h: usize) -> Vec<f64> {
    let g1: Vec<f64> = (-5i32..=5).map(|t| (-f64::from(t * t) / (2.0 * 1.5 * 1.5)).exp()).collect();
    let s: f64 = g1.iter().sum();
    let reflect = |i: isize, n: usize| -> usize {
        let n = n as isize;
        let mut i = i;
        while i < 0 || i >= n {
            i = if i < 0 { -i - 1 } else { 2 * n - i - 1 };
        }
        i as usize
    };
    let mut out = vec![0.0; w * h];
    for py in 0..h {
        for px in 0..w {
            let (mut mx, mut my, mut xx, mut yy, mut xy) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for dy in -5isize..=5 {
                for dx in -5isize..=5 {
                    let wt = g1[(dy + 5) as usize] * g1[(dx + 5) as usize] / (s * s);
                    let q = reflect(py as isize + dy, h) * w + reflect(px as isize + dx, w);
                    let (a, b) = (f64::from(x[q]), f64::from(y[q]));
                    mx += wt * a;
                    my += wt * b;
                    xx += wt * a * a;
                    yy += wt * b * b;
                    xy += wt * a * b;
                }
            }
            let (c1, c2) = (1e-4, 9e-4);
            out[py * w + px] = (2.0 * mx * my + c1) * (2.0 * (xy - mx * my) + c2) / ((mx * mx + my * my + c1) * (xx - mx * mx + yy - my * my + c2));
        }
    }
    out
}

#[test]
fn full_ssim_map_matches_a_direct_2d_window_including_reflected_borders() {
    // Small images (13 x 12, and 11 x 11 where every border reflects) of pseudo-random values.
    for (w, h, seed) in [(13usize, 12usize, 1u64), (11, 11, 7), (24, 17, 3)] {
        let mut state = seed;
        let mut next = || {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let x: Vec<f32> = (0..w * h).map(|_| next()).collect();
        let y: Vec<f32> = x.iter().map(|v| 0.7 * v + 0.3 * next()).collect();
        let fast = ssim_map_gray(&x, &y, w, h).unwrap();
        let naive = naive_ssim_map(&x, &y, w, h);
        for (i, (a, b)) in fast.iter().zip(&naive).enumerate() {
            assert!((a - b).abs() < 1e-12, "{w}x{h} pixel {i}: {a} vs {b}");
        }
        // The mean is over the 5-pixel-cropped map.
        let mean: f64 =
            (5..h - 5).flat_map(|py| (5..w - 5).map(move |px| (px, py))).map(|(px, py)| naive[py * w + px]).sum::<f64>() / ((w - 10) * (h - 10)) as f64;
        assert!((ssim_gray(&x, &y, w, h).unwrap() - mean).abs() < 1e-12);
    }
}

#[test]
fn ssim_rejects_images_smaller_than_the_window_and_mismatched_lengths() {
    let a = vec![0.5f32; 10 * 20];
    assert_eq!(ssim_gray(&a, &a, 10, 20), Err(LossError::TooSmallForSsim { width_px: 10, height_px: 20, min_px: 11 }));
    let b = vec![0.5f32; 11 * 11];
    assert!(matches!(ssim_gray(&b, &a, 11, 11), Err(LossError::LengthMismatch { .. })));
    assert!((ssim_gray(&b, &b, 11, 11).unwrap() - 1.0).abs() < 1e-12);
}
