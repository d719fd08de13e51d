//! `gsnav bench viewer`: the viewer's frame time with the full layout (every panel, the 3D
//! view re-rendered each frame as the camera orbits, by the CPU renderer or on the GPU in
//! egui's pass, the frame drawn by egui-wgpu and read back), on a navigator map and on a
//! 500k-splat map (that map tiled); against the same layout with the camera still (the 3D
//! view's texture reused) in the same run. Then the time to
//! open a 500-step recording and show its first frame, and the memory the viewer holds. The UI
//! time (what the CPU spends per frame) is reported apart from drawing and reading back.

use crate::view::ViewerApp;
use anyhow::{Context, Result};
use egui_kittest::Harness;
use gsnav_core::mapping::MapDelta;
use gsnav_core::navigator::NavEvent;
use std::time::Instant;

#[derive(Debug, clap::Args)]
pub struct BenchViewerArgs {
    /// The recording for the frame times (default: the 500-step recording made first).
    #[arg(long)]
    pub recording: Option<std::path::PathBuf>,
    /// Window size, WxH.
    #[arg(long, default_value = "1280x720")]
    pub size: String,
    /// Frames timed per case.
    #[arg(long, default_value_t = 30)]
    pub frames: usize,
    /// Splats of the large map.
    #[arg(long, default_value_t = 500_000)]
    pub large_splats: usize,
    /// Steps of the recording opened (recorded here first).
    #[arg(long, default_value_t = 500)]
    pub open_steps: u32,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, serde::Serialize)]
struct FrameRow {
    map: String,
    splats: usize,
    size: String,
    camera: &'static str,
    /// What draws the 3D view.
    view: String,
    frames: usize,
    /// The UI's time per frame (layout, panels, the 3D view's CPU render, tessellation).
    ui_ms_mean: f64,
    ui_ms_p95: f64,
    /// Of that, the 3D view's render.
    splat_render_ms_mean: f64,
    /// Drawing the frame with egui-wgpu and reading it back.
    draw_ms_mean: f64,
    frame_ms_mean: f64,
    /// The UI's time against the still camera of the same map.
    ui_ratio_vs_still: f64,
}

/// Resident memory of this process (bytes), from /proc.
fn rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = s.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096)
}

fn harness(app: ViewerApp, w: u32, h: u32) -> Harness<'static, ViewerApp> {
    Harness::builder().with_size(egui::vec2(w as f32, h as f32)).wgpu().build_ui_state(|ui, app: &mut ViewerApp| app.frame_ui(ui), app)
}

/// A harness whose device also draws the 3D view (the splat painter installed), and the
/// adapter's name.
fn gpu_harness(mut app: ViewerApp, w: u32, h: u32) -> Result<(Harness<'static, ViewerApp>, String)> {
    let rs = egui_kittest::wgpu::create_render_state(egui_kittest::wgpu::default_wgpu_setup(), egui_wgpu::RendererOptions::default());
    let g = gsnav_panels::views::splat_gpu::GpuSplats::install(&rs).map_err(|e| anyhow::anyhow!("the GPU splat view: {e}"))?;
    let adapter = g.adapter.clone();
    app.viewer.gpu = Some(g);
    let h = Harness::builder()
        .with_size(egui::vec2(w as f32, h as f32))
        .renderer(egui_kittest::wgpu::WgpuTestRenderer::from_render_state(rs))
        .build_ui_state(|ui, app: &mut ViewerApp| app.frame_ui(ui), app);
    Ok((h, adapter))
}

fn wait_loaded(h: &mut Harness<'_, ViewerApp>) -> Result<()> {
    let t = Instant::now();
    while h.state().viewer.store.is_empty() {
        anyhow::ensure!(t.elapsed().as_secs() < 300, "the recording did not open: {:?}", h.state().viewer.messages);
        h.step();
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    Ok(())
}

/// Per frame of `frames` frames, orbiting or still: the UI's time (layout, the panels, the 3D
/// view's render when the camera moved, tessellation) and the time to draw it with egui-wgpu
/// and read it back (lavapipe here; a window presents instead of reading back).
fn time_frames(h: &mut Harness<'_, ViewerApp>, frames: usize, orbit: bool) -> Result<(Vec<f64>, Vec<f64>, f64)> {
    let (mut ui_ms, mut draw_ms) = (Vec::with_capacity(frames), Vec::with_capacity(frames));
    let mut render_ms = 0.0;
    for i in 0..frames + 2 {
        if orbit {
            h.state_mut().viewer.splat.yaw_rad += 0.05;
        }
        let t = Instant::now();
        h.step();
        let t_ui = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        h.render().map_err(|e| anyhow::anyhow!("drawing the frame: {e}"))?;
        if i >= 2 {
            ui_ms.push(t_ui);
            draw_ms.push(t.elapsed().as_secs_f64() * 1e3);
            render_ms += if orbit { h.state().viewer.splat.last_render_ms } else { 0.0 };
        }
    }
    Ok((ui_ms, draw_ms, render_ms / frames as f64))
}

fn stats(ms: &[f64]) -> (f64, f64) {
    let mean = ms.iter().sum::<f64>() / ms.len().max(1) as f64;
    let mut s = ms.to_vec();
    s.sort_by(f64::total_cmp);
    (mean, s.get(((s.len() as f64 * 0.95) as usize).min(s.len().saturating_sub(1))).copied().unwrap_or(0.0))
}

/// The viewer on `events`, at their last planning step (on a harness whose device draws the
/// 3D view too).
fn viewer_on(events: Vec<NavEvent>, name: &str, w: u32, h: u32) -> Result<(Harness<'static, ViewerApp>, String)> {
    let ctx = egui::Context::default();
    let mut app = ViewerApp::new(&ctx);
    app.viewer.receive(gsnav_panels::Reply::Opened { name: name.into(), events, note: None, meta: Vec::new() });
    let (mut hs, adapter) = gpu_harness(app, w, h)?;
    hs.step();
    let last = hs.state().viewer.store.timeline().planning.last().copied().context("no planning step")?;
    hs.state_mut().viewer.time.push(gsnav_panels::time::TimeCommand::Seek(last));
    hs.run_steps(3);
    Ok((hs, adapter))
}

/// The map tiled side by side until it holds `n` splats: one `MapUpdated` at the last step.
fn tiled(events: &[NavEvent], map: &gsnav_renderer::GaussianSet, n: usize) -> Vec<NavEvent> {
    let mut big = gsnav_renderer::GaussianSet::with_sh_degree(map.sh_degree);
    let k = n.div_ceil(map.len().max(1));
    let mut copies = Vec::new();
    for c in 0..k {
        let mut m = map.clone();
        for p in &mut m.means {
            p[0] += (c % 4) as f32 * 14.0;
            p[2] += (c / 4) as f32 * 14.0;
        }
        copies.push(m);
    }
    for m in &copies {
        big.means.extend_from_slice(&m.means);
        big.rotations.extend_from_slice(&m.rotations);
        big.log_scales.extend_from_slice(&m.log_scales);
        big.opacity_logits.extend_from_slice(&m.opacity_logits);
        big.sh.extend_from_slice(&m.sh);
    }
    big.labels = None;
    let total = big.len();
    let mut out: Vec<NavEvent> = events.iter().filter(|e| !matches!(e, NavEvent::MapUpdated { .. })).cloned().collect();
    let step = events.iter().map(NavEvent::step).min().unwrap_or(1);
    let delta = MapDelta { base_len: 0, appended: big, ..MapDelta::default() };
    out.push(NavEvent::MapUpdated { step, report: gsnav_core::mapping::InsertReport::default(), splats: total, delta: Box::new(delta) });
    out
}

pub fn bench_viewer(args: &BenchViewerArgs) -> Result<()> {
    let (w, h) = crate::eval_cmd::parse_size(&args.size)?;
    let size = format!("{w}x{h}");
    // The long recording: a 500-step episode of house 1 at 320x240 (its map is the navigator
    // map of the frame times, unless --recording names another).
    let tmp = std::env::temp_dir().join(format!("gsnav-bench-viewer-{}.mcap", std::process::id()));
    crate::bench_recordings::record_house1(args.open_steps, &tmp)?;
    let result = bench_with(args, &tmp, w, h, &size);
    std::fs::remove_file(&tmp).ok();
    result
}

fn bench_with(args: &BenchViewerArgs, recorded: &std::path::Path, w: u32, h: u32, size: &str) -> Result<()> {
    let path = args.recording.clone().unwrap_or_else(|| recorded.to_path_buf());
    let rec = gsnav_recordings::Recording::open(&path)?;
    let events = rec.events()?;
    let last_planning = rec.planning_steps().last().copied().context("the recording has no planning step")?;
    let map = rec.map_at(last_planning)?;
    let name = if args.recording.is_some() { path.display().to_string() } else { format!("house 1, {} steps, 320x240", args.open_steps) };
    let mut rows = Vec::new();
    for (label, evs) in [
        (format!("{name}: the navigator map at step {last_planning}"), events.clone()),
        (format!("that map tiled to {}k splats", args.large_splats / 1000), tiled(&events, &map, args.large_splats)),
    ] {
        let (mut hs, adapter) = viewer_on(evs, &label, w, h)?;
        let splats = {
            let v = &mut hs.state_mut().viewer;
            let step = v.time.step();
            v.maps.map_at(&v.store, step).ok().flatten().map_or(0, |m| m.len())
        };
        let mut still_ui = 0.0;
        for (orbit, gpu) in [(false, false), (true, false), (true, true)] {
            hs.state_mut().viewer.splat.use_gpu = gpu;
            let (ui, draw, render_ms) = time_frames(&mut hs, args.frames, orbit)?;
            let (ui_mean, ui_p95) = stats(&ui);
            let (draw_mean, _) = stats(&draw);
            if !orbit {
                still_ui = ui_mean;
            }
            rows.push(FrameRow {
                map: label.clone(),
                splats,
                size: size.to_string(),
                camera: if orbit { "orbiting" } else { "still" },
                view: if gpu { format!("GPU: {adapter}") } else { "CPU renderer".into() },
                frames: args.frames,
                ui_ms_mean: ui_mean,
                ui_ms_p95: ui_p95,
                splat_render_ms_mean: render_ms,
                draw_ms_mean: draw_mean,
                frame_ms_mean: ui_mean + draw_mean,
                ui_ratio_vs_still: ui_mean / still_ui.max(1e-9),
            });
        }
    }
    // Open the long recording and reach its first frame.
    let file_bytes = std::fs::metadata(recorded).map_or(0, |m| m.len());
    let rss_before = rss_bytes();
    let t = Instant::now();
    let ctx = egui::Context::default();
    let mut app = ViewerApp::new(&ctx);
    app.services.open(recorded);
    let mut hs = harness(app, w, h);
    wait_loaded(&mut hs)?;
    hs.step();
    hs.render().map_err(|e| anyhow::anyhow!("drawing the first frame: {e}"))?;
    let open_ms = t.elapsed().as_secs_f64() * 1e3;
    let steps = hs.state().viewer.store.timeline().steps.len();
    let rss_after = rss_bytes();
    let held_mb = match (rss_before, rss_after) {
        (Some(a), Some(b)) => Some(b.saturating_sub(a) as f64 / 1e6),
        _ => None,
    };
    drop(hs);
    let open = serde_json::json!({"recording_steps": steps, "file_mb": file_bytes as f64 / 1e6, "open_to_first_frame_ms": open_ms, "memory_held_mb": held_mb, "size": size});
    if args.json {
        println!("{}", serde_json::to_string_pretty(&serde_json::json!({"frames": rows, "open": open}))?);
        return Ok(());
    }
    println!(
        "| map | splats | size | camera | 3D view | frames | UI ms mean | UI ms p95 | of it, 3D render ms | draw + read back ms | frame ms | UI ratio vs still |\n|---|---:|---|---|---|---:|---:|---:|---:|---:|---:|---:|"
    );
    for r in &rows {
        println!(
            "| {} | {} | {} | {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.2} |",
            r.map,
            r.splats,
            r.size,
            r.camera,
            r.view,
            r.frames,
            r.ui_ms_mean,
            r.ui_ms_p95,
            r.splat_render_ms_mean,
            r.draw_ms_mean,
            r.frame_ms_mean,
            r.ui_ratio_vs_still
        );
    }
    println!(
        "\n| recording steps | file MB | open to first frame ms | memory held MB |\n|---:|---:|---:|---:|\n| {} | {:.1} | {:.0} | {} |",
        steps,
        file_bytes as f64 / 1e6,
        open_ms,
        held_mb.map_or("n/a".into(), |m| format!("{m:.0}"))
    );
    Ok(())
}
