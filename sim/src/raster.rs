//! The sensor: a CPU z-buffer triangle rasteriser producing RGB (u8), depth (metres, camera z
//! as Habitat's depth sensor reports it) and a semantic instance id per pixel.
//!
//! Pipeline per frame: vertices to camera space (parallel); per triangle back-face and
//! frustum culling, near-plane clipping (Sutherland-Hodgman against z = near) and projection
//! (parallel chunks); binning into 16-row strips; per strip (parallel, rayon) edge-function
//! rasterisation with 1/z interpolated linearly in screen space (exact for planar triangles)
//! into a visibility buffer (1/z, triangle id); then a shading pass that reconstructs the
//! world point from depth, evaluates the material's procedural pattern there and applies flat
//! Lambert shading from the scene's light direction. Pixel centres are at (x + 0.5, y + 0.5).
//! Output is deterministic: every pixel is decided by a fixed triangle order.

use crate::mesh::{Material, Pattern};
use crate::scene::Scene;
use gsnav_renderer::camera::{Intrinsics, PinholeCamera};
use gsnav_renderer::image::{Image, Rgb8};
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

/// What depth pixels outside `[min_depth_m, max_depth_m]` become.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum DepthOutOfRange {
    /// 0 (invalid), the gsnav default.
    Zero,
    /// Clamped to the range, as Habitat's depth sensor does.
    Clamp,
}

/// Sensor settings (Habitat ObjectNav defaults: 640x480, HFOV 79 deg, depth 0.5-5.0 m).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SensorConfig {
    pub width: u32,
    pub height: u32,
    pub hfov_deg: f32,
    pub min_depth_m: f32,
    pub max_depth_m: f32,
    pub depth_out_of_range: DepthOutOfRange,
    /// Near clipping plane (metres); geometry closer than this is cut away.
    pub near_clip_m: f32,
    /// Ambient share of the lighting (the rest is Lambert from the scene's light).
    pub ambient: f32,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            hfov_deg: 79.0,
            min_depth_m: 0.5,
            max_depth_m: 5.0,
            depth_out_of_range: DepthOutOfRange::Zero,
            near_clip_m: 0.01,
            ambient: 0.5,
        }
    }
}

impl SensorConfig {
    #[must_use]
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics::from_hfov(self.width, self.height, self.hfov_deg.to_radians())
    }

    pub fn validate(&self) -> Result<(), SensorError> {
        let bad = |why: String| Err(SensorError::Config(why));
        if self.width == 0 || self.height == 0 || self.width > 16384 || self.height > 16384 {
            return bad(format!("image size {}x{} must be 1..16384", self.width, self.height));
        }
        if !(self.hfov_deg > 0.0 && self.hfov_deg < 179.0) {
            return bad(format!("hfov_deg {} must be in (0, 179)", self.hfov_deg));
        }
        if !(self.min_depth_m >= 0.0 && self.max_depth_m > self.min_depth_m && self.max_depth_m.is_finite()) {
            return bad(format!("depth range [{}, {}] must satisfy 0 <= min < max < inf", self.min_depth_m, self.max_depth_m));
        }
        if !(self.near_clip_m > 0.0 && self.near_clip_m.is_finite()) {
            return bad(format!("near_clip_m {} must be positive", self.near_clip_m));
        }
        Ok(())
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SensorError {
    #[error("sensor config is invalid: {0}")]
    Config(String),
    #[error("camera is invalid: {0}")]
    Camera(String),
}

/// One rendered frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    pub rgb: Image<Rgb8>,
    /// Camera z in metres; 0 = no valid depth (see [`DepthOutOfRange`]).
    pub depth_m: Image<f32>,
    /// Semantic instance id; 0 = nothing.
    pub semantic: Image<u32>,
}

const NO_TRI: u32 = u32::MAX;
const STRIP_ROWS: usize = 16;

/// A projected triangle ready for rasterising.
#[derive(Clone, Copy, Debug)]
struct Setup {
    x: [f32; 3],
    y: [f32; 3],
    /// 1/z plane: iz = a u + b v + c (u, v at pixel centres).
    iz: [f32; 3],
    tri: u32,
    bbox: [i32; 4],
}

/// Per-scene data reused across frames (triangle normals) and the visibility-buffer scratch.
#[derive(Debug)]
pub struct Rasteriser {
    normals: Vec<Vector3<f32>>,
    scratch: std::sync::Mutex<(Vec<f32>, Vec<u32>)>,
}

impl Rasteriser {
    #[must_use]
    pub fn new(scene: &Scene) -> Self {
        let m = &scene.mesh;
        let normals = (0..m.triangles.len())
            .map(|t| {
                let [a, b, c] = m.corners(t);
                let n = (b - a).cross(&(c - a));
                let l = n.norm();
                if l > 0.0 { n / l } else { Vector3::y() }
            })
            .collect();
        Self { normals, scratch: std::sync::Mutex::new((Vec::new(), Vec::new())) }
    }

    /// Renders the scene from a camera into new images.
    pub fn render(&self, scene: &Scene, camera: &PinholeCamera, cfg: &SensorConfig) -> Result<Frame, SensorError> {
        let mut f = Frame {
            rgb: Image { width: 0, height: 0, data: Vec::new() },
            depth_m: Image { width: 0, height: 0, data: Vec::new() },
            semantic: Image { width: 0, height: 0, data: Vec::new() },
        };
        self.render_into(scene, camera, cfg, &mut f)?;
        Ok(f)
    }

    /// Renders into an existing frame, reusing its buffers (no allocation when the size is
    /// unchanged; fresh buffers cost page faults that are a large share of a frame).
    pub fn render_into(&self, scene: &Scene, camera: &PinholeCamera, cfg: &SensorConfig, out: &mut Frame) -> Result<(), SensorError> {
        cfg.validate()?;
        camera.intrinsics.validate().map_err(|e| SensorError::Camera(e.to_string()))?;
        if !camera.world_from_camera.translation.vector.iter().all(|v| v.is_finite()) {
            return Err(SensorError::Camera("camera position is not finite".into()));
        }
        let intr = camera.intrinsics;
        let (w, h) = (intr.width as usize, intr.height as usize);
        let mesh = &scene.mesh;
        let cam_from_world = camera.world_from_camera.inverse();
        let cam_pts: Vec<Vector3<f32>> = mesh.positions.par_iter().with_min_len(4096).map(|p| (cam_from_world * p).coords).collect();
        let near = cfg.near_clip_m;
        let double_sided = mesh.double_sided;
        let setups: Vec<Setup> = mesh
            .triangles
            .par_chunks(2048)
            .enumerate()
            .flat_map_iter(|(ci, chunk)| {
                let mut out = Vec::new();
                for (k, t) in chunk.iter().enumerate() {
                    let tri = (ci * 2048 + k) as u32;
                    let v = [cam_pts[t[0] as usize], cam_pts[t[1] as usize], cam_pts[t[2] as usize]];
                    if v[0].z < near && v[1].z < near && v[2].z < near {
                        continue;
                    }
                    if !double_sided {
                        let n = (v[1] - v[0]).cross(&(v[2] - v[0]));
                        if n.dot(&v[0]) >= 0.0 {
                            continue;
                        }
                    }
                    let Some(plane) = inv_depth_plane(&v, &intr) else { continue };
                    if v.iter().all(|p| p.z >= near) {
                        push_setup(&mut out, &v, tri, &intr, plane);
                    } else {
                        let poly = clip_near(&v, near);
                        for i in 1..poly.len().saturating_sub(1) {
                            push_setup(&mut out, &[poly[0], poly[i], poly[i + 1]], tri, &intr, plane);
                        }
                    }
                }
                out
            })
            .collect();
        let n_strips = h.div_ceil(STRIP_ROWS);
        let mut bins: Vec<Vec<u32>> = vec![Vec::new(); n_strips];
        for (i, s) in setups.iter().enumerate() {
            let s0 = (s.bbox[1] as usize) / STRIP_ROWS;
            let s1 = (s.bbox[3] as usize) / STRIP_ROWS;
            for b in &mut bins[s0..=s1.min(n_strips - 1)] {
                b.push(i as u32);
            }
        }
        let mut guard = self.scratch.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        let (inv_z, tri_id) = &mut *guard;
        inv_z.clear();
        inv_z.resize(w * h, 0.0);
        tri_id.clear();
        tri_id.resize(w * h, NO_TRI);
        inv_z.par_chunks_mut(STRIP_ROWS * w).zip(tri_id.par_chunks_mut(STRIP_ROWS * w)).zip(bins.par_iter()).enumerate().for_each(
            |(si, ((iz_buf, id_buf), bin))| {
                let y_lo = (si * STRIP_ROWS) as i32;
                let y_hi = y_lo + (iz_buf.len() / w) as i32 - 1;
                for &k in bin {
                    raster_strip(&setups[k as usize], y_lo, y_hi, w, iz_buf, id_buf);
                }
            },
        );
        // Shading.
        let rot = camera.world_from_camera.rotation.to_rotation_matrix();
        let origin = Point3::from(camera.world_from_camera.translation.vector);
        let (wu, hu) = (intr.width, intr.height);
        for img in [&mut out.rgb.width, &mut out.depth_m.width, &mut out.semantic.width] {
            *img = wu;
        }
        for img in [&mut out.rgb.height, &mut out.depth_m.height, &mut out.semantic.height] {
            *img = hu;
        }
        out.rgb.data.resize(w * h, [0; 3]);
        out.depth_m.data.resize(w * h, 0.0);
        out.semantic.data.resize(w * h, 0);
        let (rgb, depth, sem) = (&mut out.rgb.data, &mut out.depth_m.data, &mut out.semantic.data);
        let (inv_z, tri_id) = (&*inv_z, &*tri_id);
        let bg = gsnav_renderer::image::colour_to_rgb8(scene.background);
        let shade = Shade { scene, normals: &self.normals, ambient: cfg.ambient };
        rgb.par_chunks_mut(w).zip(depth.par_chunks_mut(w)).zip(sem.par_chunks_mut(w)).enumerate().for_each(|(y, ((rgb_row, d_row), s_row))| {
            for x in 0..w {
                let i = y * w + x;
                let t = tri_id[i];
                if t == NO_TRI {
                    rgb_row[x] = bg;
                    d_row[x] = 0.0;
                    s_row[x] = 0;
                    continue;
                }
                let z = 1.0 / inv_z[i];
                let ray = Vector3::new((x as f32 + 0.5 - intr.cx) / intr.fx, (y as f32 + 0.5 - intr.cy) / intr.fy, 1.0);
                let world = origin + rot * (ray * z);
                rgb_row[x] = shade.colour(t as usize, &world, &origin, z);
                s_row[x] = scene.mesh.tri_instance[t as usize];
                d_row[x] = if z < cfg.min_depth_m || z > cfg.max_depth_m {
                    match cfg.depth_out_of_range {
                        DepthOutOfRange::Zero => 0.0,
                        DepthOutOfRange::Clamp => z.clamp(cfg.min_depth_m, cfg.max_depth_m),
                    }
                } else {
                    z
                };
            }
        });
        Ok(())
    }
}

fn clip_near(v: &[Vector3<f32>; 3], near: f32) -> Vec<Vector3<f32>> {
    let mut out = Vec::with_capacity(4);
    for i in 0..3 {
        let (a, b) = (v[i], v[(i + 1) % 3]);
        let (ina, inb) = (a.z >= near, b.z >= near);
        if ina {
            out.push(a);
        }
        if ina != inb {
            // Always interpolate from the inside end (in f64), so the two triangles sharing an
            // edge get the same clipped point and no crack opens between them.
            let (p, q) = if ina { (a.cast::<f64>(), b.cast::<f64>()) } else { (b.cast::<f64>(), a.cast::<f64>()) };
            let t = (f64::from(near) - p.z) / (q.z - p.z);
            let mut x = (p + (q - p) * t).cast::<f32>();
            x.z = near;
            out.push(x);
        }
    }
    out
}

/// 1/z over the screen for the plane of a camera-space triangle: with the pixel ray
/// r = ((u - cx) / fx, (v - cy) / fy, 1) and the plane n . X = d, z = d / (n . r), so 1/z is
/// linear in (u, v). Computed from the unclipped 3D triangle in f64, so near-plane clipping and
/// far-off-screen vertices cost no precision. `None` when the plane passes through the eye.
fn inv_depth_plane(v: &[Vector3<f32>; 3], intr: &Intrinsics) -> Option<[f32; 3]> {
    let (a, b, c) = (v[0].cast::<f64>(), v[1].cast::<f64>(), v[2].cast::<f64>());
    let n = (b - a).cross(&(c - a));
    let d = n.dot(&a);
    if d.abs() <= 1e-12 * n.norm() * a.norm().max(1.0) || d == 0.0 {
        return None;
    }
    let (fx, fy, cx, cy) = (f64::from(intr.fx), f64::from(intr.fy), f64::from(intr.cx), f64::from(intr.cy));
    let pa = n.x / (fx * d);
    let pb = n.y / (fy * d);
    let pc = (n.z - n.x * cx / fx - n.y * cy / fy) / d;
    Some([pa as f32, pb as f32, pc as f32])
}

fn push_setup(out: &mut Vec<Setup>, v: &[Vector3<f32>; 3], tri: u32, intr: &Intrinsics, plane: [f32; 3]) {
    let mut x = [0.0f32; 3];
    let mut y = [0.0f32; 3];
    for i in 0..3 {
        let inv = 1.0 / v[i].z;
        x[i] = intr.fx * v[i].x * inv + intr.cx;
        y[i] = intr.fy * v[i].y * inv + intr.cy;
    }
    let (w, h) = (intr.width as f32, intr.height as f32);
    let min_x = x[0].min(x[1]).min(x[2]);
    let max_x = x[0].max(x[1]).max(x[2]);
    let min_y = y[0].min(y[1]).min(y[2]);
    let max_y = y[0].max(y[1]).max(y[2]);
    if max_x < 0.0 || max_y < 0.0 || min_x > w || min_y > h || !(min_x.is_finite() && max_x.is_finite() && min_y.is_finite() && max_y.is_finite()) {
        return;
    }
    let area = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]);
    if area.abs() < 1e-12 {
        return;
    }
    if area < 0.0 {
        x.swap(1, 2);
        y.swap(1, 2);
    }
    // Pixel centres covered: px + 0.5 in [min_x, max_x].
    let bx0 = ((min_x - 0.5).ceil().max(0.0)) as i32;
    let by0 = ((min_y - 0.5).ceil().max(0.0)) as i32;
    let bx1 = ((max_x - 0.5).floor().min(w - 1.0)) as i32;
    let by1 = ((max_y - 0.5).floor().min(h - 1.0)) as i32;
    if bx1 < bx0 || by1 < by0 {
        return;
    }
    out.push(Setup { x, y, iz: plane, tri, bbox: [bx0, by0, bx1, by1] });
}

/// Rasterises one triangle into the rows `y_lo..=y_hi` of a strip buffer.
fn raster_strip(s: &Setup, y_lo: i32, y_hi: i32, w: usize, iz_buf: &mut [f32], id_buf: &mut [u32]) {
    let y0 = s.bbox[1].max(y_lo);
    let y1 = s.bbox[3].min(y_hi);
    if y1 < y0 {
        return;
    }
    let (x, y) = (s.x, s.y);
    // Edge i is opposite vertex i: E_i(p) = (x_b - x_a)(p_y - y_a) - (y_b - y_a)(p_x - x_a) >= 0 inside.
    let edges = [(1usize, 2usize), (2, 0), (0, 1)];
    let mut ax = [0.0f32; 3];
    let mut ay = [0.0f32; 3];
    let mut c0 = [0.0f32; 3];
    let mut eps = [0.0f32; 3];
    for (i, (a, b)) in edges.iter().enumerate() {
        let dx = x[*b] - x[*a];
        let dy = y[*b] - y[*a];
        ax[i] = -dy;
        ay[i] = dx;
        c0[i] = dy * x[*a] - dx * y[*a];
        eps[i] = -1e-5 * (dx.abs() + dy.abs());
    }
    let [pa, pb, pc] = s.iz;
    for py in y0..=y1 {
        let fy = py as f32 + 0.5;
        // Span of this row where every edge is >= 0 (widened by a pixel; the exact test decides).
        let mut lo = s.bbox[0] as f32;
        let mut hi = s.bbox[2] as f32;
        let mut row_c = [0.0f32; 3];
        let mut empty = false;
        for i in 0..3 {
            row_c[i] = ay[i] * fy + c0[i];
            if ax[i] > 0.0 {
                lo = lo.max(-row_c[i] / ax[i] - 1.5);
            } else if ax[i] < 0.0 {
                hi = hi.min(-row_c[i] / ax[i] + 0.5);
            } else if row_c[i] < eps[i] {
                empty = true;
            }
        }
        if empty || hi < lo {
            continue;
        }
        let px0 = (lo.ceil() as i32).max(s.bbox[0]);
        let px1 = (hi.floor() as i32).min(s.bbox[2]);
        let row = (py - y_lo) as usize * w;
        let izr = pb * fy + pc;
        for px in px0..=px1 {
            let fx = px as f32 + 0.5;
            let e0 = ax[0] * fx + row_c[0];
            let e1 = ax[1] * fx + row_c[1];
            let e2 = ax[2] * fx + row_c[2];
            if e0 >= eps[0] && e1 >= eps[1] && e2 >= eps[2] {
                let iz = pa * fx + izr;
                let i = row + px as usize;
                if iz > iz_buf[i] {
                    iz_buf[i] = iz;
                    id_buf[i] = s.tri;
                }
            }
        }
    }
}

struct Shade<'a> {
    scene: &'a Scene,
    normals: &'a [Vector3<f32>],
    ambient: f32,
}

/// Floor without a libm call (the x86-64 baseline has no SSE4.1 round); exact for |x| < 2^31.
#[inline]
fn ffloor(x: f32) -> f32 {
    let i = x as i32 as f32;
    if i > x { i - 1.0 } else { i }
}

#[inline]
fn scale3(c: [f32; 3], k: f32) -> [f32; 3] {
    [c[0] * k, c[1] * k, c[2] * k]
}

fn hash2(i: i32, j: i32, salt: u32) -> f32 {
    let mut h = (i as u32).wrapping_mul(0x8DA6_B343) ^ (j as u32).wrapping_mul(0xD816_3841) ^ salt.wrapping_mul(0xCB1A_B31F);
    h ^= h >> 13;
    h = h.wrapping_mul(0x5BD1_E995);
    h ^= h >> 15;
    (h & 0xFF_FFFF) as f32 / 16_777_216.0
}

fn value_noise(s: f32, t: f32, salt: u32) -> f32 {
    let (fs, ft) = (ffloor(s), ffloor(t));
    let (i, j) = (fs as i32, ft as i32);
    let (u, v) = (s - fs, t - ft);
    let (u, v) = (u * u * (3.0 - 2.0 * u), v * v * (3.0 - 2.0 * v));
    let a = hash2(i, j, salt);
    let b = hash2(i + 1, j, salt);
    let c = hash2(i, j + 1, salt);
    let d = hash2(i + 1, j + 1, salt);
    (a + (b - a) * u) + ((c + (d - c) * u) - (a + (b - a) * u)) * v
}

/// The material's colour at a world point with normal `n` (patterns in the surface's plane).
#[must_use]
pub fn pattern_colour(m: &Material, p: &Point3<f32>, n: &Vector3<f32>) -> [f32; 3] {
    let (s, t) = if n.y.abs() >= n.x.abs() && n.y.abs() >= n.z.abs() {
        (p.x, p.z)
    } else if n.x.abs() >= n.z.abs() {
        (p.z, p.y)
    } else {
        (p.x, p.y)
    };
    let base = m.base;
    match m.pattern {
        Pattern::Plain => base,
        Pattern::Checker { cell_m, other } => {
            let k = (ffloor(s / cell_m) as i64 + ffloor(t / cell_m) as i64) & 1;
            if k == 0 { base } else { other }
        }
        Pattern::Tiles { cell_m, grout } => {
            let (u, v) = (s / cell_m, t / cell_m);
            let (fu, fv) = (u - ffloor(u), v - ffloor(v));
            let g = 0.006 / cell_m;
            if fu < g || fv < g {
                grout
            } else {
                let k = 0.95 + 0.08 * hash2(ffloor(u) as i32, ffloor(v) as i32, 7);
                scale3(base, k)
            }
        }
        Pattern::Planks { width_m, length_m } => {
            let row = ffloor(t / width_m);
            let off = hash2(row as i32, 0, 3) * length_m;
            let col = ffloor((s + off) / length_m);
            let ft = t / width_m - row;
            let fs = (s + off) / length_m - col;
            let k = 0.82 + 0.3 * hash2(row as i32, col as i32, 5);
            let grain = 1.0 + 0.03 * (s * 23.0 + std::f32::consts::TAU * hash2(row as i32, col as i32, 9)).sin();
            let gap = if ft < 0.04 || fs < 0.006 { 0.55 } else { 1.0 };
            scale3(base, k * grain * gap)
        }
        Pattern::Stripes { width_m, other } => {
            if (ffloor(s / width_m) as i64) & 1 == 0 {
                base
            } else {
                other
            }
        }
        Pattern::Noise { scale_m, amplitude } => {
            let n1 = value_noise(s / scale_m, t / scale_m, 1);
            let k = 1.0 + amplitude * 2.0 * (n1 - 0.5);
            scale3(base, k)
        }
    }
}

impl Shade<'_> {
    fn colour(&self, t: usize, p: &Point3<f32>, eye: &Point3<f32>, z: f32) -> Rgb8 {
        let mesh = &self.scene.mesh;
        let m = &mesh.materials[mesh.tri_material[t] as usize];
        let mut n = self.normals[t];
        if mesh.double_sided && n.dot(&(eye - p)) < 0.0 {
            n = -n;
        }
        let mut c = pattern_colour(m, p, &n);
        if let Some(cols) = &mesh.colours {
            let [a, b, cc] = mesh.corners(t);
            let (e1, e2, v) = (b - a, cc - a, p - a);
            let (d00, d01, d11) = (e1.dot(&e1), e1.dot(&e2), e2.dot(&e2));
            let (d20, d21) = (v.dot(&e1), v.dot(&e2));
            let den = d00 * d11 - d01 * d01;
            let (w1, w2) = if den.abs() > 1e-20 { ((d11 * d20 - d01 * d21) / den, (d00 * d21 - d01 * d20) / den) } else { (0.0, 0.0) };
            let w0 = 1.0 - w1 - w2;
            let tri = mesh.triangles[t];
            let (ca, cb, ccc) = (cols[tri[0] as usize], cols[tri[1] as usize], cols[tri[2] as usize]);
            let v = |k: usize| (ca[k] * w0 + cb[k] * w1 + ccc[k] * w2).clamp(0.0, 1.0);
            c = [c[0] * v(0), c[1] * v(1), c[2] * v(2)];
        }
        let lambert = n.dot(&self.scene.light_dir).max(0.0);
        // Ambient plus Lambert from the main light, plus light bounced up from the floor onto
        // down-facing surfaces (ceilings would otherwise be flat grey).
        let light = self.ambient + (1.0 - self.ambient) * lambert + 0.25 * (-n.y).max(0.0);
        let falloff = 1.0 / (1.0 + 0.04 * z);
        let k = light * (0.75 + 0.25 * falloff) + m.emissive;
        let q = |v: f32| ((v * k).clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
        [q(c[0]), q(c[1]), q(c[2])]
    }
}
