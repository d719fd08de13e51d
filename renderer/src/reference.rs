//! A deliberately plain renderer: one thread, no tiles, no SIMD, `f32::exp` from libm.
//! Splats are projected with the same code as the tiled rasteriser (the projection is the
//! spec), sorted front to back once, then each splat is composited over the pixels of its
//! footprint. It is the baseline `gsnav bench render` measures speed-ups against.

use crate::camera::Camera;
use crate::gaussians::GaussianSet;
use crate::raster::{self, ALPHA_THRESHOLD, RenderError, RenderOptions, RenderOutput, TRANSMITTANCE_STOP, View};

/// Renders a pinhole or orthographic camera (panoramas: one view at a time) the plain way.
pub fn render_reference(g: &GaussianSet, camera: &Camera, opts: &RenderOptions) -> Result<RenderOutput, RenderError> {
    opts.validate()?;
    let views: Vec<View> = match camera {
        Camera::Pinhole(c) => vec![View::Pinhole(*c)],
        Camera::Panorama(p) => p.views().into_iter().map(View::Pinhole).collect(),
        Camera::Orthographic(o) => vec![View::Orthographic(*o)],
    };
    let prep = raster::prepare(g, false);
    let mut parts = Vec::new();
    for view in &views {
        let (width, height) = view.size();
        let n = width as usize * height as usize;
        let mut splats = raster::project_all(g, &prep, view, opts, false);
        raster::sort_by_depth(&mut splats, false);
        let mut t = vec![1.0f32; n];
        let mut done = vec![false; n];
        let mut colour = vec![[0.0f32; 3]; n];
        let mut depth = vec![0.0f32; n];
        let mut contributions = 0u64;
        for s in &splats {
            for y in s.y0..s.y1 {
                for x in s.x0..s.x1 {
                    let p = (y * width + x) as usize;
                    if done[p] {
                        continue;
                    }
                    let dx = x as f32 + 0.5 - s.u;
                    let dy = y as f32 + 0.5 - s.v;
                    let sigma = 0.5 * (s.conic[0] * dx * dx + s.conic[2] * dy * dy) + s.conic[1] * dx * dy;
                    if sigma < 0.0 {
                        continue;
                    }
                    let alpha = (s.opacity * (-sigma).exp()).min(opts.max_alpha);
                    if alpha < ALPHA_THRESHOLD {
                        continue;
                    }
                    let next_t = t[p] * (1.0 - alpha);
                    if next_t <= TRANSMITTANCE_STOP {
                        done[p] = true;
                        continue;
                    }
                    let w = alpha * t[p];
                    for c in 0..3 {
                        colour[p][c] += w * s.colour[c];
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
            for ch in 0..3 {
                c[ch] += t * opts.background[ch];
            }
        }
        parts.push(RenderOutput {
            width,
            height,
            colour,
            opacity,
            depth_acc: depth,
            depth_expected: expected,
            dominant_id: None,
            semantic: None,
            stats: raster::RenderStats { splats_total: g.len(), splats_visible: splats.len(), intersections: 0, contributions },
        });
    }
    Ok(if parts.len() == 1 { parts.swap_remove(0) } else { RenderOutput::concat_horizontal(&parts) })
}
