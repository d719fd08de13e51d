//! `gsnav bench render`: CPU rasteriser timings on the real splat files.

use anyhow::{Context, Result};
use gsnav_renderer::camera::{self, OrthographicCamera, PanoramaCamera};
use gsnav_renderer::raster::{RenderOptions, render, render_into};
use gsnav_renderer::reference::render_reference;
use gsnav_renderer::{Camera, GaussianSet, data};
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::{Point3, Unit, Vector3};
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

#[allow(clippy::struct_excessive_bools)] // independent command-line switches
#[derive(Debug, clap::Args)]
pub struct BenchRenderArgs {
    /// Print JSON instead of the markdown table.
    #[arg(long)]
    pub json: bool,
    /// Timed repetitions per case (the median is reported).
    #[arg(long, default_value_t = 15)]
    pub repeats: usize,
    /// Folder with the .ply files (default: shared/data/splats).
    #[arg(long)]
    pub splats: Option<PathBuf>,
    /// Only scenes whose file name contains this.
    #[arg(long)]
    pub scene: Option<String>,
    /// Only this camera model (pinhole, panorama, topdown).
    #[arg(long)]
    pub camera: Option<String>,
    /// Skip the plain reference renderer (no speed-up column).
    #[arg(long)]
    pub no_reference: bool,
    /// The GPU renderer instead: frame time against splat count (10k to 2M synthetic splats)
    /// on the GPU's paths and on the CPU in the same run.
    #[arg(long)]
    pub gpu: bool,
    /// With --gpu: the largest splat count.
    #[arg(long, default_value_t = 2_000_000, requires = "gpu")]
    pub max_splats: usize,
    /// With --gpu: image sizes, comma-separated.
    #[arg(long, default_value = "640x480,1920x1080", requires = "gpu")]
    pub sizes: String,
    /// With --gpu: also draw the frame times against splat count (log-log) into this PNG.
    #[arg(long, requires = "gpu")]
    pub plot: Option<PathBuf>,
    /// Replace the --plot file if it exists.
    #[arg(long)]
    pub overwrite: bool,
}

#[derive(Debug, Serialize)]
struct Row {
    scene: String,
    camera: &'static str,
    size: String,
    splats: usize,
    visible_splats: usize,
    intersections: usize,
    contributions: u64,
    ms: f64,
    ns_per_pixel_splat: f64,
    /// The plain single-threaded renderer on the same case (640x480 pinhole only).
    reference_ms: Option<f64>,
    speedup_vs_reference: Option<f64>,
}

/// Median wall time (ms) of `repeats` runs of `f` after one warm-up run; shared by the benches.
pub(crate) fn median_ms(repeats: usize, mut f: impl FnMut() -> Result<()>) -> Result<f64> {
    f()?; // warm-up
    let mut t = Vec::with_capacity(repeats);
    for _ in 0..repeats.max(1) {
        let start = Instant::now();
        f()?;
        t.push(start.elapsed().as_secs_f64() * 1e3);
    }
    t.sort_by(f64::total_cmp);
    Ok(t[t.len() / 2])
}

/// The bench's up direction per file: donut is z-up, the others use the INRIA/COLMAP -y.
fn up_for(scene: &str) -> Vector3<f32> {
    if scene.starts_with("donut") { Vector3::z() } else { -Vector3::y() }
}

fn cameras(g: &GaussianSet, scene: &str) -> Result<Vec<(&'static str, Camera)>> {
    let up = up_for(scene);
    let vga = camera::frame_all(g, &up, 60f32.to_radians(), 640, 480)?;
    let square = camera::frame_all(g, &up, 60f32.to_radians(), 256, 256)?;
    // Panorama rig at the 640x480 camera's position, facing the splats.
    let eye = Point3::from(vga.world_from_camera.translation.vector);
    let (lo, hi) = g.bounds().context("empty splat set")?;
    let centre = Point3::from((Vector3::from(lo) + Vector3::from(hi)) / 2.0);
    let mut toward = centre - eye;
    toward -= up * up.dot(&toward);
    let rig = camera::look_at(&eye, &(eye + toward), &up)?;
    let (rlo, rhi) = g.robust_bounds(0.98).context("empty splat set")?;
    let span = (Vector3::from(rhi) - Vector3::from(rlo)).norm();
    let up_n = Unit::new_normalize(up);
    let heights = g.means.iter().map(|m| up_n.dot(&Vector3::from(*m)));
    let (hmin, hmax) = heights.fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), h| (a.min(h), b.max(h)));
    let down_image = if up.z.abs() > 0.5 { -Vector3::y() } else { Vector3::z() };
    let top = OrthographicCamera::top_down(&centre, &up_n, &down_image, 256, 256, span / 256.0, (hmin, hmax))?;
    Ok(vec![
        ("pinhole", Camera::Pinhole(vga)),
        ("pinhole", Camera::Pinhole(square)),
        ("panorama", Camera::Panorama(PanoramaCamera::paper(rig))),
        ("topdown", Camera::Orthographic(top)),
    ])
}

pub fn bench_render(args: &BenchRenderArgs) -> Result<()> {
    if args.gpu {
        let sizes = args.sizes.split(',').map(crate::eval_cmd::parse_size).collect::<Result<Vec<_>>>()?;
        crate::io::check_outputs(&[("--plot", args.plot.as_deref())], args.overwrite)?;
        #[cfg(feature = "gpu")]
        return crate::bench_gpu::bench(args.json, args.repeats, args.max_splats, &sizes, args.plot.as_deref());
        #[cfg(not(feature = "gpu"))]
        anyhow::bail!("--gpu: this gsnav was built without the `gpu` feature ({} sizes asked)", sizes.len());
    }
    let dir = match &args.splats {
        Some(d) => d.clone(),
        None => data::shared_data_dir().context("shared/data not found: pass --splats DIR or set GSNAV_DATA_DIR")?.join("splats"),
    };
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .with_context(|| format!("cannot list {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "ply"))
        .filter(|p| args.scene.as_ref().is_none_or(|s| p.file_name().is_some_and(|n| n.to_string_lossy().contains(s.as_str()))))
        .collect();
    files.sort();
    anyhow::ensure!(!files.is_empty(), "no .ply files in {}", dir.display());
    let opts = RenderOptions::default();
    let bar = ProgressBar::new(files.len() as u64 * 4);
    bar.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} {msg}").unwrap_or_else(|_| ProgressStyle::default_bar()));
    let mut rows = Vec::new();
    for file in &files {
        let scene = file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let g = crate::io::read_ply(file)?;
        for (i, (kind, cam)) in cameras(&g, &scene)?.into_iter().enumerate() {
            if args.camera.as_ref().is_some_and(|c| c != kind) {
                continue;
            }
            bar.set_message(format!("{scene} {kind}"));
            // Steady state: one output whose buffers every timed render reuses.
            let mut out = render(&g, &cam, &opts)?;
            let ms = median_ms(args.repeats, || render_into(&g, &cam, &opts, &mut out).map_err(Into::into))?;
            let (w, h) = cam.size();
            let (reference_ms, speedup) = if i == 0 && !args.no_reference {
                let r = median_ms(2, || render_reference(&g, &cam, &opts).map(|_| ()).map_err(Into::into))?;
                (Some(r), Some(r / ms))
            } else {
                (None, None)
            };
            let size = match cam {
                Camera::Panorama(p) => format!("{}x({}x{})", p.view_count(), p.view_width, p.view_height),
                _ => format!("{w}x{h}"),
            };
            rows.push(Row {
                scene: scene.clone(),
                camera: kind,
                size,
                splats: g.len(),
                visible_splats: out.stats.splats_visible,
                intersections: out.stats.intersections,
                contributions: out.stats.contributions,
                ms,
                ns_per_pixel_splat: if out.stats.contributions > 0 { ms * 1e6 / out.stats.contributions as f64 } else { 0.0 },
                reference_ms,
                speedup_vs_reference: speedup,
            });
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    if args.json {
        let threads = rayon::current_num_threads();
        println!(
            "{}",
            serde_json::to_string_pretty(
                &serde_json::json!({ "bench": "render", "threads": threads, "allocator": crate::malloc::describe(), "unit": "ms per frame (median)", "results": rows })
            )?
        );
    } else {
        println!("| scene | camera | size | splats | visible | intersections | contributions | ms | ns / (pixel x splat) | plain reference ms | speed-up |");
        println!("|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|");
        for r in &rows {
            println!(
                "| {} | {} | {} | {} | {} | {} | {} | {:.2} | {:.2} | {} | {} |",
                r.scene,
                r.camera,
                r.size,
                r.splats,
                r.visible_splats,
                r.intersections,
                r.contributions,
                r.ms,
                r.ns_per_pixel_splat,
                r.reference_ms.map_or_else(String::new, |v| format!("{v:.1}")),
                r.speedup_vs_reference.map_or_else(String::new, |v| format!("{v:.1}x")),
            );
        }
        println!(
            "\n{} rayon threads; times are medians of {} runs after one warm-up. {}",
            rayon::current_num_threads(),
            args.repeats,
            crate::malloc::describe()
        );
    }
    Ok(())
}
