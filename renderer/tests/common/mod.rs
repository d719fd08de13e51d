//! An independent f64 reference renderer for tests: no tiles, no SIMD, no culling, `f64::exp`.
//! It applies gsplat's rules pixel by pixel over every splat, so it shares no code with
//! `gsnav_renderer::raster` and serves both as a brute-force check of the fast renderer and as a
//! noise-free function for finite differences (f32 rendering noise is about 1e-7 per pixel,
//! which swamps f32 central differences at the 1e-3 level).

#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use gsnav_renderer::GaussianSet;
use gsnav_renderer::camera::Intrinsics;
use nalgebra::{Matrix2, Matrix2x3, Matrix3, Quaternion, UnitQuaternion, Vector3};

/// Compositing rules, in f64.
#[derive(Clone, Copy, Debug)]
pub struct Rules {
    pub max_alpha: f64,
    pub alpha_threshold: f64,
    pub transmittance_stop: f64,
    pub background: [f64; 3],
    pub clamp_colours: bool,
}

impl Rules {
    /// gsplat's defaults (1/255 cutoff, stop at T = 1e-4).
    pub fn hard(max_alpha: f64, background: [f64; 3]) -> Self {
        Self { max_alpha, alpha_threshold: 1.0 / 255.0, transmittance_stop: 1e-4, background, clamp_colours: true }
    }
    /// The renderer's smoothed cutoff (1e-7, stop at T = 1e-12).
    pub fn smooth(background: [f64; 3]) -> Self {
        Self { max_alpha: 0.99, alpha_threshold: 1e-7, transmittance_stop: 1e-12, background, clamp_colours: true }
    }
}

/// A camera in f64: camera-to-world position and (w, x, y, z) quaternion (normalised here).
#[derive(Clone, Copy, Debug)]
pub struct Pose64 {
    pub position: [f64; 3],
    pub rotation: [f64; 4],
}

impl Pose64 {
    pub fn from_isometry(iso: &nalgebra::Isometry3<f32>) -> Self {
        let t = iso.translation.vector;
        let q = iso.rotation.quaternion();
        Self { position: [t.x, t.y, t.z].map(f64::from), rotation: [q.w, q.i, q.j, q.k].map(f64::from) }
    }
}

/// Per-pixel outputs in f64.
#[derive(Clone, Debug)]
pub struct Render64 {
    pub colour: Vec<[f64; 3]>,
    pub opacity: Vec<f64>,
    pub depth_acc: Vec<f64>,
    pub depth_expected: Vec<f64>,
    /// Pixels that stopped at the transmittance limit.
    pub terminated: usize,
}

/// Renders SH degree-0 splats. `ranks`: a fixed compositing order (rank per splat) instead of
/// sorting by depth.
pub fn render64(g: &GaussianSet, pose: &Pose64, k: &Intrinsics, rules: &Rules, ranks: Option<&[u32]>) -> Render64 {
    let (w, h) = (k.width as usize, k.height as usize);
    let (fx, fy, cx, cy) = (f64::from(k.fx), f64::from(k.fy), f64::from(k.cx), f64::from(k.cy));
    let q = pose.rotation;
    let world_from_camera = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3])).to_rotation_matrix().into_inner();
    let r = world_from_camera.transpose();
    let t = -(r * Vector3::from(pose.position));
    let mut splats = Vec::new();
    for i in 0..g.len() {
        let q = g.rotations[i].map(f64::from);
        let rq = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3])).to_rotation_matrix().into_inner();
        let s = Matrix3::from_diagonal(&Vector3::from(g.log_scales[i].map(|v| f64::from(v).exp())));
        let cov_w = rq * s * s * rq.transpose();
        let p = r * Vector3::from(g.means[i].map(f64::from)) + t;
        if p.z < 0.01 {
            continue;
        }
        let cov_c = r * cov_w * r.transpose();
        let tan_x = 0.5 * w as f64 / fx;
        let tan_y = 0.5 * h as f64 / fy;
        let tx = p.z * (p.x / p.z).clamp(-(cx / fx + 0.3 * tan_x), (w as f64 - cx) / fx + 0.3 * tan_x);
        let ty = p.z * (p.y / p.z).clamp(-(cy / fy + 0.3 * tan_y), (h as f64 - cy) / fy + 0.3 * tan_y);
        let j = Matrix2x3::new(fx / p.z, 0.0, -fx * tx / (p.z * p.z), 0.0, fy / p.z, -fy * ty / (p.z * p.z));
        let c2 = j * cov_c * j.transpose() + Matrix2::identity() * 0.3;
        let conic = c2.try_inverse().unwrap();
        let opacity = 1.0 / (1.0 + (-f64::from(g.opacity_logits[i])).exp());
        let dc = g.sh_of(i)[0].map(f64::from);
        let colour = dc.map(|c| {
            let v = 0.5 + 0.282_094_791_773_878_14 * c;
            if rules.clamp_colours { v.max(0.0) } else { v }
        });
        let key = ranks.map_or(p.z, |r| f64::from(r[i]));
        splats.push((key, p.z, fx * p.x / p.z + cx, fy * p.y / p.z + cy, conic, opacity, colour));
    }
    splats.sort_by(|a, b| a.0.total_cmp(&b.0));
    let n = w * h;
    let mut out = Render64 { colour: vec![[0.0; 3]; n], opacity: vec![0.0; n], depth_acc: vec![0.0; n], depth_expected: vec![0.0; n], terminated: 0 };
    for y in 0..h {
        for x in 0..w {
            let mut tr = 1.0f64;
            let p = y * w + x;
            for (_, z, u, v, conic, o, c) in &splats {
                let dx = x as f64 + 0.5 - u;
                let dy = y as f64 + 0.5 - v;
                let sigma = 0.5 * (conic[(0, 0)] * dx * dx + conic[(1, 1)] * dy * dy) + conic[(0, 1)] * dx * dy;
                if sigma < 0.0 {
                    continue;
                }
                let alpha = (o * (-sigma).exp()).min(rules.max_alpha);
                if alpha < rules.alpha_threshold {
                    continue;
                }
                let next = tr * (1.0 - alpha);
                if next <= rules.transmittance_stop {
                    out.terminated += 1;
                    break;
                }
                for ch in 0..3 {
                    out.colour[p][ch] += c[ch] * alpha * tr;
                }
                out.depth_acc[p] += z * alpha * tr;
                tr = next;
            }
            for ch in 0..3 {
                out.colour[p][ch] += tr * rules.background[ch];
            }
            out.opacity[p] = 1.0 - tr;
            out.depth_expected[p] = if out.opacity[p] > 0.0 { out.depth_acc[p] / out.opacity[p] } else { 0.0 };
        }
    }
    out
}

/// Whether this CPU takes the splat-order path (AVX2 + FMA).
#[allow(dead_code)] // not every test file uses it
pub fn cpu_scatters() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
