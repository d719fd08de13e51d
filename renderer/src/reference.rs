//! A deliberately plain renderer: one thread, no tiles, no SIMD, no culling tricks, textbook
//! matrix algebra with nalgebra and `f32::exp` from libm. It follows the same conventions as
//! [`crate::raster`] (gsplat's), but shares none of its code, so the two check each other in
//! tests; `gsnav bench render` measures the fast renderer's speed-up against it.

use crate::camera::{Camera, Intrinsics, OrthographicCamera, PinholeCamera};
use crate::gaussians::GaussianSet;
use crate::raster::{RenderError, RenderOptions, RenderOutput, RenderStats};
use crate::sh;
use nalgebra::{Matrix2, Matrix2x3, Matrix3, Quaternion, UnitQuaternion, Vector2, Vector3};

struct Projected {
    depth: f32,
    mean_px: Vector2<f32>,
    conic: Matrix2<f32>,
    opacity: f32,
    colour: [f32; 3],
    extent_px: Vector2<f32>,
}

enum PlainView {
    Pinhole(PinholeCamera),
    Ortho(OrthographicCamera),
}

/// Renders any camera the plain way (panoramas view by view, concatenated).
pub fn render_reference(g: &GaussianSet, camera: &Camera, opts: &RenderOptions) -> Result<RenderOutput, RenderError> {
    opts.validate()?;
    let views: Vec<PlainView> = match camera {
        Camera::Pinhole(c) => vec![PlainView::Pinhole(*c)],
        Camera::Panorama(p) => p.views().into_iter().map(PlainView::Pinhole).collect(),
        Camera::Orthographic(o) => vec![PlainView::Ortho(*o)],
    };
    let mut parts: Vec<RenderOutput> = views.iter().map(|v| render_one(g, v, opts)).collect();
    Ok(if parts.len() == 1 { parts.swap_remove(0) } else { RenderOutput::concat_horizontal(&parts) })
}

fn project(g: &GaussianSet, i: usize, view: &PlainView, opts: &RenderOptions) -> Option<Projected> {
    let (world_from_camera, width, height) = match view {
        PlainView::Pinhole(c) => (c.world_from_camera, c.intrinsics.width, c.intrinsics.height),
        PlainView::Ortho(c) => (c.world_from_camera, c.width, c.height),
    };
    let camera_from_world = world_from_camera.inverse();
    let r_cw: Matrix3<f32> = camera_from_world.rotation.to_rotation_matrix().into_inner();
    let q = g.rotations[i];
    let quat = UnitQuaternion::try_new(Quaternion::new(q[0], q[1], q[2], q[3]), 1e-12)?;
    let scale = Matrix3::from_diagonal(&Vector3::from(g.log_scales[i].map(f32::exp)));
    let m = quat.to_rotation_matrix().into_inner() * scale;
    let cov_world = m * m.transpose();
    let mean_world = Vector3::from(g.means[i]);
    let p = camera_from_world.rotation * mean_world + camera_from_world.translation.vector;
    let cov_cam = r_cw * cov_world * r_cw.transpose();
    let (j, mean_px) = match view {
        PlainView::Pinhole(c) => {
            let Intrinsics { fx, fy, cx, cy, .. } = c.intrinsics;
            if !(p.z >= opts.near_m && p.z <= opts.far_m) {
                return None;
            }
            let tan_x = 0.5 * width as f32 / fx;
            let tan_y = 0.5 * height as f32 / fy;
            let tx = p.z * (p.x / p.z).clamp(-(cx / fx + 0.3 * tan_x), (width as f32 - cx) / fx + 0.3 * tan_x);
            let ty = p.z * (p.y / p.z).clamp(-(cy / fy + 0.3 * tan_y), (height as f32 - cy) / fy + 0.3 * tan_y);
            let j = Matrix2x3::new(fx / p.z, 0.0, -fx * tx / (p.z * p.z), 0.0, fy / p.z, -fy * ty / (p.z * p.z));
            (j, Vector2::new(fx * p.x / p.z + cx, fy * p.y / p.z + cy))
        }
        PlainView::Ortho(c) => {
            if !(p.z >= c.depth_band_m.0 && p.z <= c.depth_band_m.1) {
                return None;
            }
            let s = 1.0 / c.metres_per_pixel;
            let (u, v) = c.project(&p);
            (Matrix2x3::new(s, 0.0, 0.0, 0.0, s, 0.0), Vector2::new(u, v))
        }
    };
    let cov_px = j * cov_cam * j.transpose() + Matrix2::identity() * opts.eps2d_px2;
    let conic = cov_px.try_inverse()?;
    if !(cov_px.determinant() > 0.0) {
        return None;
    }
    let opacity = 1.0 / (1.0 + (-g.opacity_logits[i]).exp());
    if !(opacity >= opts.alpha_threshold()) {
        return None;
    }
    let extent = (2.0 * (opacity / opts.alpha_threshold()).ln()).sqrt().min(opts.extent_cap_sigma());
    let dir = match view {
        PlainView::Pinhole(_) => (mean_world - world_from_camera.translation.vector).try_normalize(0.0).unwrap_or_else(Vector3::z),
        PlainView::Ortho(_) => world_from_camera.rotation * Vector3::z(),
    };
    let degree = opts.max_sh_degree.map_or(g.sh_degree, |d| d.min(g.sh_degree));
    let raw = sh::eval(degree, g.sh_of(i), [dir.x, dir.y, dir.z]);
    let colour = raw.map(|c| if opts.clamp_colours { (c + 0.5).max(0.0) } else { c + 0.5 });
    Some(Projected { depth: p.z, mean_px, conic, opacity, colour, extent_px: Vector2::new(extent * cov_px[(0, 0)].sqrt(), extent * cov_px[(1, 1)].sqrt()) })
}

fn render_one(g: &GaussianSet, view: &PlainView, opts: &RenderOptions) -> RenderOutput {
    let (width, height) = match view {
        PlainView::Pinhole(c) => (c.intrinsics.width, c.intrinsics.height),
        PlainView::Ortho(c) => (c.width, c.height),
    };
    let mut splats: Vec<Projected> = (0..g.len()).filter_map(|i| project(g, i, view, opts)).collect();
    splats.sort_by(|a, b| a.depth.total_cmp(&b.depth));
    let n = width as usize * height as usize;
    let mut t = vec![1.0f32; n];
    let mut done = vec![false; n];
    let mut colour = vec![[0.0f32; 3]; n];
    let mut depth = vec![0.0f32; n];
    let mut contributions = 0u64;
    for s in &splats {
        // Pixels whose centres lie inside the splat's extent box.
        let x0 = ((s.mean_px.x - s.extent_px.x - 0.5).ceil().max(0.0)) as u32;
        let x1 = ((s.mean_px.x + s.extent_px.x - 0.5).floor() + 1.0).clamp(0.0, width as f32) as u32;
        let y0 = ((s.mean_px.y - s.extent_px.y - 0.5).ceil().max(0.0)) as u32;
        let y1 = ((s.mean_px.y + s.extent_px.y - 0.5).floor() + 1.0).clamp(0.0, height as f32) as u32;
        for y in y0..y1 {
            for x in x0..x1 {
                let p = (y * width + x) as usize;
                if done[p] {
                    continue;
                }
                let d = Vector2::new(x as f32 + 0.5, y as f32 + 0.5) - s.mean_px;
                let sigma = 0.5 * (d.transpose() * s.conic * d)[(0, 0)];
                if sigma < 0.0 {
                    continue;
                }
                let alpha = (s.opacity * (-sigma).exp()).min(opts.max_alpha);
                if alpha < opts.alpha_threshold() {
                    continue;
                }
                let next_t = t[p] * (1.0 - alpha);
                if next_t <= opts.transmittance_stop() {
                    done[p] = true;
                    continue;
                }
                let w = alpha * t[p];
                for (c, sc) in colour[p].iter_mut().zip(&s.colour) {
                    *c += w * sc;
                }
                depth[p] += w * s.depth;
                t[p] = next_t;
                contributions += 1;
            }
        }
    }
    let opacity: Vec<f32> = t.iter().map(|t| 1.0 - t).collect();
    let expected = depth.iter().zip(&opacity).map(|(d, a)| if *a > 0.0 { d / a } else { 0.0 }).collect();
    for (c, t) in colour.iter_mut().zip(&t) {
        for (v, bg) in c.iter_mut().zip(&opts.background) {
            *v += t * bg;
        }
    }
    RenderOutput {
        width,
        height,
        colour,
        opacity,
        depth_acc: depth,
        depth_expected: expected,
        dominant_id: None,
        semantic: None,
        last_contributor: None,
        transmittance: None,
        projected: None,
        tape: None,
        stats: RenderStats { splats_total: g.len(), splats_visible: splats.len(), intersections: 0, contributions },
        rasteriser: crate::raster::Rasteriser::Tiles,
    }
}
