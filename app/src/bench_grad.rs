//! `gsnav bench grad`: forward vs pose-backward vs parameter-backward times on real splat files,
//! and one free-viewpoint iteration as the optimiser runs it (`evaluate_view` + Adam update).

use crate::bench::median_ms;
use anyhow::{Context, Result};
use gsnav_core::viewpoint::{ViewpointConfig, evaluate_view};
use gsnav_renderer::backward::{PixelGradients, Wants, backward};
use gsnav_renderer::camera::frame_all;
use gsnav_renderer::optim::{AdamConfig, PoseAdam, PoseLearningRates, PoseParams};
use gsnav_renderer::raster::{PreparedGaussians, Rasteriser, RenderOptions, render, render_into};
use gsnav_renderer::{Camera, data};
use nalgebra::{Point3, Vector3};
use serde::Serialize;

#[derive(Debug, clap::Args)]
pub struct BenchGradArgs {
    /// Print JSON instead of the markdown table.
    #[arg(long)]
    pub json: bool,
    /// Timed repetitions per case (the median is reported).
    #[arg(long, default_value_t = 9)]
    pub repeats: usize,
    /// Only scenes whose name contains this.
    #[arg(long)]
    pub scene: Option<String>,
    /// Only this size (e.g. 160x120).
    #[arg(long)]
    pub size: Option<String>,
}

#[derive(Debug, Serialize)]
struct Row {
    scene: String,
    size: String,
    splats: usize,
    forward_ms: f64,
    pose_backward_ms: f64,
    param_backward_ms: f64,
    pose_backward_over_forward: f64,
    /// One free-viewpoint iteration as the optimiser runs it (`evaluate_view`: render, L, the
    /// pose backward of its opacity and depth terms; then the Adam step).
    viewpoint_iteration_ms: f64,
    /// The path the default (`Rasteriser::Auto`) took for it: "scatter" or "tiles".
    viewpoint_rasteriser: &'static str,
    /// The same iteration forced onto the tile path, in the same run: the baseline.
    viewpoint_iteration_tiles_ms: f64,
    viewpoint_iteration_vs_tiles: f64,
}

pub fn bench_grad(args: &BenchGradArgs) -> Result<()> {
    let dir = data::shared_data_dir().context("shared/data not found: set GSNAV_DATA_DIR")?.join("splats");
    let mut rows = Vec::new();
    for (scene, up) in [("playbot_lod4", -Vector3::y()), ("guitar_opacity_gt0.5", -Vector3::y()), ("donut", Vector3::z())] {
        if args.scene.as_ref().is_some_and(|s| !scene.contains(s.as_str())) {
            continue;
        }
        let g = crate::io::read_ply(&dir.join(format!("{scene}.ply")))?;
        for (w, h) in [(160u32, 120u32), (640, 480)] {
            if args.size.as_ref().is_some_and(|s| *s != format!("{w}x{h}")) {
                continue;
            }
            let cam = frame_all(&g, &up, 60f32.to_radians(), w, h)?;
            let opts = RenderOptions { keep_backward_state: true, ..RenderOptions::default() };
            let plain = RenderOptions::default();
            let mut out = render(&g, &Camera::Pinhole(cam), &opts)?;
            let forward_ms = median_ms(args.repeats, || render_into(&g, &Camera::Pinhole(cam), &plain, &mut out).map_err(Into::into))?;
            let out = render(&g, &Camera::Pinhole(cam), &opts)?;
            // A loss on opacity, depth and colour (all pixels weighted), as the viewpoint optimiser uses.
            let n = (w * h) as usize;
            let v_c = vec![[0.1f32, -0.2, 0.05]; n];
            let v_a = vec![-0.5f32; n];
            let v_d = vec![0.01f32; n];
            let pg = PixelGradients { colour: Some(&v_c), opacity: Some(&v_a), depth_expected: Some(&v_d), ..PixelGradients::default() };
            let pose_backward_ms =
                median_ms(args.repeats, || backward(&g, &cam, &opts, &out, &pg, Wants { pose: true, gaussians: false }).map(|_| ()).map_err(Into::into))?;
            let param_backward_ms =
                median_ms(args.repeats, || backward(&g, &cam, &opts, &out, &pg, Wants { pose: false, gaussians: true }).map(|_| ()).map_err(Into::into))?;
            // One free-viewpoint iteration exactly as the optimiser runs it
            // (`gsnav_core::viewpoint::evaluate_view`: render, the paper's L with its weights,
            // the pose backward of the opacity and depth terms; then the Adam step), with the
            // frontier at the scene's centre and a guidance trajectory running toward it.
            let auto = ViewpointConfig::default();
            let eye = Point3::from(cam.world_from_camera.translation.vector);
            let (lo, hi) = g.robust_bounds(0.98).context("empty splat set")?;
            let frontier = Point3::new((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, (lo[2] + hi[2]) / 2.0);
            let trajectory: Vec<Point3<f32>> = (0..=10).map(|k| eye + (frontier - eye) * (k as f32 / 10.0)).collect();
            // The map is fixed during viewpoint optimisation: prepare it once, as the optimiser
            // does. Each setup starts from the same pose and takes the same Adam steps.
            let prepared = PreparedGaussians::new(&g, &opts);
            let iteration_ms = |vcfg: &ViewpointConfig| -> Result<(f64, &'static str)> {
                let mut pose = PoseParams::from_isometry(&cam.world_from_camera);
                let mut adam = PoseAdam::new(AdamConfig::default(), PoseLearningRates { position_m: vcfg.lr_position_m, quaternion: vcfg.lr_quaternion });
                let mut frame = render(&g, &Camera::Pinhole(cam), &opts)?;
                let ms = median_ms(args.repeats, || {
                    let (_, gp, gq) = evaluate_view(&prepared, &cam.intrinsics, &pose.to_isometry(), &trajectory, &frontier, vcfg, &mut frame)?;
                    adam.step(&mut pose, gp, gq)?;
                    Ok(())
                })?;
                Ok((ms, if frame.rasteriser == Rasteriser::Scatter { "scatter" } else { "tiles" }))
            };
            let (viewpoint_iteration_ms, viewpoint_rasteriser) = iteration_ms(&auto)?;
            let (viewpoint_iteration_tiles_ms, _) = iteration_ms(&ViewpointConfig { rasteriser: Rasteriser::Tiles, ..auto })?;
            rows.push(Row {
                scene: scene.to_string(),
                size: format!("{w}x{h}"),
                splats: g.len(),
                forward_ms,
                pose_backward_ms,
                param_backward_ms,
                pose_backward_over_forward: pose_backward_ms / forward_ms,
                viewpoint_iteration_ms,
                viewpoint_rasteriser,
                viewpoint_iteration_tiles_ms,
                viewpoint_iteration_vs_tiles: viewpoint_iteration_ms / viewpoint_iteration_tiles_ms,
            });
        }
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(
                &serde_json::json!({ "bench": "grad", "threads": rayon::current_num_threads(), "allocator": crate::malloc::describe(), "unit": "ms (median)", "results": rows })
            )?
        );
    } else {
        println!(
            "| scene | size | splats | forward ms | pose backward ms | param backward ms | pose backward / forward | viewpoint iteration ms | (path) | viewpoint iteration, tiles ms | ratio |"
        );
        println!("|---|---|---:|---:|---:|---:|---:|---:|---|---:|---:|");
        for r in &rows {
            println!(
                "| {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.2}x | {:.2} | {} | {:.2} | {:.2}x |",
                r.scene,
                r.size,
                r.splats,
                r.forward_ms,
                r.pose_backward_ms,
                r.param_backward_ms,
                r.pose_backward_over_forward,
                r.viewpoint_iteration_ms,
                r.viewpoint_rasteriser,
                r.viewpoint_iteration_tiles_ms,
                r.viewpoint_iteration_vs_tiles
            );
        }
        println!(
            "\n{} rayon threads; medians of {} runs after one warm-up. Viewpoint iteration = gsnav_core::viewpoint::evaluate_view (render, the paper's L, pose backward of its opacity and depth terms) + Adam step, from the framing pose on (each repetition is the next optimiser step); (path) = the rasteriser the default chose; tiles = the same steps forced onto the tile path in this run. {}",
            rayon::current_num_threads(),
            args.repeats,
            crate::malloc::describe()
        );
    }
    Ok(())
}
