//! The CPU rasteriser against gsplat's own forward renders (brush's golden test cases:
//! `shared/data/splats/golden/{tiny,basic}_case.safetensors`, made with gsplat's
//! `rasterization`, SH degree 3 colours + 0.5 without clamping, black background).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_renderer::camera::{Intrinsics, PinholeCamera};
use gsnav_renderer::raster::{RenderOptions, render_pinhole};
use gsnav_renderer::{GaussianSet, data};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use std::collections::HashMap;
use std::path::Path;

/// Minimal safetensors reader (F32 tensors only): 8-byte header length, JSON header, data.
fn read_safetensors(path: &Path) -> HashMap<String, (Vec<usize>, Vec<f32>)> {
    let bytes = std::fs::read(path).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let data = &bytes[8 + n..];
    let mut out = HashMap::new();
    for (name, t) in header.as_object().unwrap() {
        if name == "__metadata__" {
            continue;
        }
        assert_eq!(t["dtype"], "F32", "{name}");
        let shape: Vec<usize> = t["shape"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as usize).collect();
        let off: Vec<usize> = t["data_offsets"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as usize).collect();
        let values = data[off[0]..off[1]].chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect();
        out.insert(name.clone(), (shape, values));
    }
    out
}

fn load_case(path: &Path) -> (GaussianSet, Vec<f32>, (usize, usize)) {
    let t = read_safetensors(path);
    let n = t["means"].0[0];
    let mut g = GaussianSet::with_sh_degree(3);
    for i in 0..n {
        let v = |name: &str, k: usize| t[name].1[i * k..(i + 1) * k].to_vec();
        g.means.push(v("means", 3).try_into().unwrap());
        g.rotations.push(v("quats", 4).try_into().unwrap());
        g.log_scales.push(v("scales", 3).try_into().unwrap());
        g.opacity_logits.push(t["opacities"].1[i]);
        for k in 0..16 {
            let c = &t["coeffs"].1[(i * 16 + k) * 3..(i * 16 + k) * 3 + 3];
            g.sh.push([c[0], c[1], c[2]]);
        }
    }
    g.validate().unwrap();
    let (shape, img) = t["out_img"].clone();
    (g, img, (shape[1], shape[0]))
}

fn golden_camera(width: usize, height: usize) -> PinholeCamera {
    PinholeCamera {
        world_from_camera: Isometry3::from_parts(Translation3::new(0.123, 0.456, -8.0), UnitQuaternion::identity()),
        intrinsics: Intrinsics { fx: 61.5, fy: 61.5, cx: width as f32 / 2.0, cy: height as f32 / 2.0, width: width as u32, height: height as u32 },
    }
}

fn max_error(case: &str, max_alpha: f32, tile_size: Option<u32>, simd: bool) -> Option<f32> {
    let dir = data::data_dir_or_skip("gsplat golden renders")?;
    let (g, golden, (w, h)) = load_case(&dir.join(format!("splats/golden/{case}.safetensors")));
    let opts = RenderOptions { clamp_colours: false, max_alpha, tile_size, simd, ..RenderOptions::default() };
    let out = render_pinhole(&g, &golden_camera(w, h), &opts).unwrap();
    let mut worst = 0.0f32;
    for p in 0..w * h {
        let ours = [out.colour[p][0], out.colour[p][1], out.colour[p][2], out.opacity[p]];
        for c in 0..4 {
            worst = worst.max((ours[c] - golden[p * 4 + c]).abs());
        }
    }
    Some(worst)
}

#[test]
fn tiny_case_matches_gsplat() {
    for tile in [None, Some(8), Some(16)] {
        for simd in [true, false] {
            if let Some(e) = max_error("tiny_case", 0.999, tile, simd) {
                assert!(e <= 1e-4, "tiny_case tile {tile:?} simd {simd}: max abs error {e}");
            }
        }
    }
}

#[test]
fn basic_case_matches_gsplat() {
    for tile in [None, Some(8), Some(16)] {
        for simd in [true, false] {
            if let Some(e) = max_error("basic_case", 0.999, tile, simd) {
                assert!(e <= 1e-4, "basic_case tile {tile:?} simd {simd}: max abs error {e}");
            }
        }
    }
}

#[test]
fn print_errors_for_both_alpha_clamps() {
    for case in ["tiny_case", "basic_case"] {
        for a in [0.99, 0.999] {
            if let Some(e) = max_error(case, a, None, true) {
                eprintln!("{case} max_alpha {a}: max abs error {e:.3e}");
            }
        }
    }
}

#[test]
fn golden_images_are_not_trivial() {
    // Guards the comparison itself: the golden renders have real content, and a wrong setting
    // (clamped colours, a shifted principal point) is detected.
    let Some(dir) = data::data_dir_or_skip("gsplat golden renders") else { return };
    for case in ["tiny_case", "basic_case"] {
        let (g, golden, (w, h)) = load_case(&dir.join(format!("splats/golden/{case}.safetensors")));
        let covered = (0..w * h).filter(|p| golden[p * 4 + 3] > 0.05).count();
        assert!(covered > w * h / 50, "{case}: only {covered} pixels with alpha > 0.05");
        let mut cam = golden_camera(w, h);
        cam.intrinsics.cx += 0.5;
        let out = render_pinhole(&g, &cam, &RenderOptions { clamp_colours: false, max_alpha: 0.999, ..RenderOptions::default() }).unwrap();
        let worst = (0..w * h).map(|p| (out.opacity[p] - golden[p * 4 + 3]).abs()).fold(0.0f32, f32::max);
        assert!(worst > 1e-3, "{case}: half-pixel shift went unnoticed ({worst})");
    }
}
