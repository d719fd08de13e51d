//! One view's uniform block (`shaders/frame.wgsl`'s `Frame`), built from a camera and the
//! render options exactly as the CPU projection builds its per-view constants.

use crate::raster::{RenderOptions, View};
use nalgebra::Vector3;

#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct FrameUniform {
    rot: [[f32; 4]; 3],
    trans: [f32; 4],
    cam_pos: [f32; 4],
    cam_fwd: [f32; 4],
    intr: [f32; 4],
    frustum0: [f32; 4],
    frustum1: [f32; 4],
    band: [f32; 4],
    cut: [f32; 4],
    background: [f32; 4],
    size: [u32; 4],
    info: [u32; 4],
    target: [u32; 4],
}

/// The tile edge of the compute rasteriser (`TILE` in the shaders).
pub(crate) const TILE: u32 = 16;

impl FrameUniform {
    /// The block for `view` drawn at column `x_offset` of an output `stride` pixels wide, for
    /// `splats` splats of SH degree `sh_degree` (`coeffs` per channel).
    pub(crate) fn new(view: &View, opts: &RenderOptions, splats: u32, sh_degree: u32, coeffs: u32, x_offset: u32, stride: u32) -> Self {
        let world_from_camera = view.world_from_camera();
        let camera_from_world = world_from_camera.inverse();
        let rot = camera_from_world.rotation.to_rotation_matrix();
        let m = rot.matrix();
        let t = camera_from_world.translation.vector;
        let pos = world_from_camera.translation.vector;
        let fwd = world_from_camera.rotation * Vector3::z();
        let (width, height) = view.size();
        let degree = opts.max_sh_degree.map_or(sh_degree, |d| d.min(sh_degree));
        let mut flags = 0;
        let (intr, frustum0, frustum1, band) = match view {
            View::Pinhole(c) => {
                let k = &c.intrinsics;
                let margin_px = 2.0;
                let (w, h) = (width as f32, height as f32);
                let tan_x = 0.5 * w / k.fx;
                let tan_y = 0.5 * h / k.fy;
                (
                    [k.fx, k.fy, k.cx, k.cy],
                    [(w - k.cx + margin_px) / k.fx, (k.cx + margin_px) / k.fx, (h - k.cy + margin_px) / k.fy, (k.cy + margin_px) / k.fy],
                    [(w - k.cx) / k.fx + 0.3 * tan_x, k.cx / k.fx + 0.3 * tan_x, (h - k.cy) / k.fy + 0.3 * tan_y, k.cy / k.fy + 0.3 * tan_y],
                    [opts.near_m, opts.far_m, opts.eps2d_px2, opts.max_alpha],
                )
            }
            View::Orthographic(o) => {
                flags |= 1;
                let mpp = o.metres_per_pixel;
                ([mpp, mpp, width as f32 / 2.0, height as f32 / 2.0], [0.0; 4], [0.0; 4], [o.depth_band_m.0, o.depth_band_m.1, opts.eps2d_px2, opts.max_alpha])
            }
        };
        if opts.clamp_colours {
            flags |= 2;
        }
        if opts.colour {
            flags |= 4;
        }
        let bg = opts.background;
        Self {
            rot: [[m[(0, 0)], m[(0, 1)], m[(0, 2)], 0.0], [m[(1, 0)], m[(1, 1)], m[(1, 2)], 0.0], [m[(2, 0)], m[(2, 1)], m[(2, 2)], 0.0]],
            trans: [t.x, t.y, t.z, 0.0],
            cam_pos: [pos.x, pos.y, pos.z, 0.0],
            cam_fwd: [fwd.x, fwd.y, fwd.z, 0.0],
            intr,
            frustum0,
            frustum1,
            band,
            cut: [opts.alpha_threshold(), opts.transmittance_stop(), 0.0, 0.0],
            background: [bg[0], bg[1], bg[2], 0.0],
            size: [width, height, width.div_ceil(TILE), height.div_ceil(TILE)],
            info: [splats, degree, coeffs, flags],
            target: [x_offset, stride, 0, 0],
        }
    }
}
