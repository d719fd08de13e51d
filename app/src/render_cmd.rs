//! `gsnav render`: one image of a splat file.

use crate::io::{parse_floats, write_grey_png, write_grey16_png, write_npy_f32, write_rgb_png};
use anyhow::{Context, Result};
use gsnav_renderer::camera::{self, Intrinsics, OrthographicCamera, PanoramaCamera, PinholeCamera};
use gsnav_renderer::image::colour_to_rgb8;
use gsnav_renderer::raster::{RenderOptions, RenderOutput, render};
use gsnav_renderer::{Camera, GaussianSet};
use nalgebra::{Point3, Unit, Vector3};
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum CameraKind {
    Pinhole,
    Panorama,
    Topdown,
}

#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    /// Gaussian splat PLY file (INRIA layout).
    pub file: PathBuf,
    /// Camera position x,y,z (world). With --target.
    #[arg(long)]
    pub eye: Option<String>,
    /// Point the camera looks at x,y,z (world).
    #[arg(long)]
    pub target: Option<String>,
    /// World up direction x,y,z (INRIA/COLMAP scenes: 0,-1,0).
    #[arg(long, default_value = "0,-1,0")]
    pub up: String,
    /// Horizontal field of view in degrees.
    #[arg(long, default_value_t = 60.0)]
    pub fov: f32,
    /// Image size WxH.
    #[arg(long, default_value = "640x480")]
    pub size: String,
    /// Camera model. Panorama: the paper's 3 x (120 x 150) views at the eye; topdown: orthographic
    /// along -up over the splats' bounds.
    #[arg(long, value_enum, default_value_t = CameraKind::Pinhole)]
    pub camera: CameraKind,
    /// Exact camera: 16 numbers, row-major 4x4 camera-to-world, OpenCV axes. Needs --intrinsics.
    #[arg(long, allow_hyphen_values = true)]
    pub pose: Option<String>,
    /// Exact intrinsics fx,fy,cx,cy (pixels) for --pose.
    #[arg(long)]
    pub intrinsics: Option<String>,
    /// Place the camera to frame the whole splat set (the default when no eye/pose is given).
    #[arg(long)]
    pub frame_all: bool,
    /// Background colour r,g,b in [0, 1].
    #[arg(long, default_value = "0,0,0")]
    pub background: String,
    /// Alpha clamp per splat (0.99 gsplat; 0.999 older gsplat and brush).
    #[arg(long, default_value_t = 0.99)]
    pub max_alpha: f32,
    /// Output colour PNG.
    #[arg(long)]
    pub out: PathBuf,
    /// Expected depth as a 16-bit PNG in millimetres.
    #[arg(long)]
    pub depth: Option<PathBuf>,
    /// Opacity (1 - T) as an 8-bit PNG.
    #[arg(long)]
    pub opacity: Option<PathBuf>,
    /// Expected depth as float32 .npy (metres, H x W).
    #[arg(long)]
    pub depth_npy: Option<PathBuf>,
    /// Opacity as float32 .npy (H x W).
    #[arg(long)]
    pub opacity_npy: Option<PathBuf>,
    /// Top-down camera: metres per pixel (default: fit the bounds).
    #[arg(long)]
    pub metres_per_pixel: Option<f32>,
    /// Replace output files that exist already.
    #[arg(long)]
    pub overwrite: bool,
    /// Render on the GPU (wgpu; lavapipe where there is no GPU) instead of the CPU.
    #[arg(long)]
    pub gpu: bool,
    /// The GPU path: the compute rasteriser, or the instanced quads of devices without compute.
    #[arg(long, value_enum, default_value_t = crate::gpu_cli::GpuPath::Compute, requires = "gpu")]
    pub gpu_path: crate::gpu_cli::GpuPath,
}

fn parse_size(text: &str) -> Result<(u32, u32)> {
    let (w, h) = text.split_once(['x', 'X']).with_context(|| format!("--size must look like 640x480, got '{text}'"))?;
    let w: u32 = w.trim().parse().with_context(|| format!("--size width '{w}' is not a number"))?;
    let h: u32 = h.trim().parse().with_context(|| format!("--size height '{h}' is not a number"))?;
    anyhow::ensure!(w > 0 && h > 0 && w <= 16384 && h <= 16384, "--size must be between 1x1 and 16384x16384, got {w}x{h}");
    Ok((w, h))
}

/// Builds the camera the arguments describe.
pub fn camera_from_args(args: &RenderArgs, g: &GaussianSet) -> Result<Camera> {
    let (width, height) = parse_size(&args.size)?;
    let up = Vector3::from(parse_floats::<3>("--up", &args.up)?);
    anyhow::ensure!(args.fov > 0.0 && args.fov < 180.0, "--fov must be in (0, 180) degrees, got {}", args.fov);
    let hfov = args.fov.to_radians();
    let pinhole = if let Some(pose) = &args.pose {
        let m = parse_floats::<16>("--pose", pose)?;
        let world_from_camera = camera::pose_from_row_major(&m)?;
        let intrinsics = match &args.intrinsics {
            Some(text) => {
                let [fx, fy, cx, cy] = parse_floats::<4>("--intrinsics", text)?;
                Intrinsics { fx, fy, cx, cy, width, height }
            }
            None => anyhow::bail!("--pose needs --intrinsics fx,fy,cx,cy"),
        };
        intrinsics.validate()?;
        PinholeCamera { world_from_camera, intrinsics }
    } else if let (Some(eye), Some(target), false) = (&args.eye, &args.target, args.frame_all) {
        let eye = Point3::from(parse_floats::<3>("--eye", eye)?);
        let target = Point3::from(parse_floats::<3>("--target", target)?);
        PinholeCamera { world_from_camera: camera::look_at(&eye, &target, &up)?, intrinsics: Intrinsics::from_hfov(width, height, hfov) }
    } else {
        anyhow::ensure!(args.eye.is_none() == args.target.is_none() || args.frame_all, "--eye and --target go together");
        camera::frame_all(g, &up, hfov, width, height)?
    };
    Ok(match args.camera {
        CameraKind::Pinhole => Camera::Pinhole(pinhole),
        CameraKind::Panorama => {
            // The rig stands at the camera position with its y axis along -up (gravity).
            let rig = camera::look_at(
                &Point3::from(pinhole.world_from_camera.translation.vector),
                &(Point3::from(pinhole.world_from_camera.translation.vector) + horizontal_forward(&pinhole, &up)),
                &up,
            )?;
            Camera::Panorama(PanoramaCamera::paper(rig))
        }
        CameraKind::Topdown => {
            let (lo, hi) = g.bounds().context("cannot frame an empty splat set")?;
            let up_n = Unit::try_new(up, 1e-9).context("--up is zero")?;
            let heights = g.means.iter().map(|m| up_n.dot(&Vector3::from(*m)));
            let (hmin, hmax) = heights.fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), h| (a.min(h), b.max(h)));
            let centre = Point3::from((Vector3::from(lo) + Vector3::from(hi)) / 2.0);
            let span = (Vector3::from(hi) - Vector3::from(lo)).norm();
            let mpp = args.metres_per_pixel.unwrap_or(span / width.min(height) as f32);
            let image_down = horizontal_forward(&pinhole, &up) * -1.0;
            Camera::Orthographic(OrthographicCamera::top_down(&centre, &up_n, &image_down, width, height, mpp, (hmin - 1.0, hmax + 1.0))?)
        }
    })
}

fn horizontal_forward(cam: &PinholeCamera, up: &Vector3<f32>) -> Vector3<f32> {
    let up = up.normalize();
    let f = cam.world_from_camera.rotation * Vector3::z();
    let h = f - up * up.dot(&f);
    if h.norm() > 1e-3 { h.normalize() } else { cam.world_from_camera.rotation * -Vector3::y() }
}

pub fn run(args: &RenderArgs) -> Result<()> {
    crate::io::check_outputs(
        &[
            ("--out", Some(&args.out)),
            ("--depth", args.depth.as_deref()),
            ("--opacity", args.opacity.as_deref()),
            ("--depth-npy", args.depth_npy.as_deref()),
            ("--opacity-npy", args.opacity_npy.as_deref()),
        ],
        args.overwrite,
    )?;
    let g = crate::io::read_ply(&args.file)?;
    let camera = camera_from_args(args, &g)?;
    let opts = RenderOptions { background: parse_floats::<3>("--background", &args.background)?, max_alpha: args.max_alpha, ..RenderOptions::default() };
    let start = std::time::Instant::now();
    let (out, on) = if args.gpu {
        let (out, device) = crate::gpu_cli::render(&g, &camera, &opts, args.gpu_path)?;
        (out, format!(" on {device}"))
    } else {
        (render(&g, &camera, &opts)?, String::new())
    };
    let ms = start.elapsed().as_secs_f64() * 1e3;
    write_outputs(args, &out)?;
    println!(
        "rendered {} splats ({} visible, {} tile intersections) at {}x{}{on} in {ms:.1} ms -> {}",
        out.stats.splats_total,
        out.stats.splats_visible,
        out.stats.intersections,
        out.width,
        out.height,
        args.out.display()
    );
    Ok(())
}

fn write_outputs(args: &RenderArgs, out: &RenderOutput) -> Result<()> {
    let (w, h) = (out.width, out.height);
    let rgb: Vec<u8> = out.colour.iter().flat_map(|c| colour_to_rgb8(*c)).collect();
    write_rgb_png(&args.out, w, h, &rgb)?;
    if let Some(p) = &args.depth {
        let mm: Vec<u16> = out.depth_expected.iter().map(|d| (d * 1000.0).round().clamp(0.0, 65535.0) as u16).collect();
        write_grey16_png(p, w, h, &mm)?;
    }
    if let Some(p) = &args.opacity {
        let a: Vec<u8> = out.opacity.iter().map(|a| (a.clamp(0.0, 1.0) * 255.0).round() as u8).collect();
        write_grey_png(p, w, h, &a)?;
    }
    let shape = [h as usize, w as usize];
    if let Some(p) = &args.depth_npy {
        write_npy_f32(p, &shape, &out.depth_expected)?;
    }
    if let Some(p) = &args.opacity_npy {
        write_npy_f32(p, &shape, &out.opacity)?;
    }
    let _: &Path = &args.out;
    Ok(())
}
