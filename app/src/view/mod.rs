//! `gsnav view`: the viewer window. With a file it replays a recording (or a folder of an
//! eval's recordings); without one it runs a live default episode (procedural house, offline
//! planner, semantic detector) on a worker thread. The panels are `gsnav-panels`; this module
//! is the window, the file dialog, drag-and-drop and the services behind the panels' requests.

pub mod dialog;
pub mod live;
pub mod services;

use anyhow::{Context, Result};
use gsnav_panels::Viewer;
use gsnav_panels::time::TimeCommand;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Debug, clap::Args)]
pub struct ViewArgs {
    /// A recording (`gsnav run --record`) or a folder of an eval's recordings. Without it a
    /// live default episode runs (the flags below choose it).
    pub file: Option<PathBuf>,
    #[command(flatten)]
    pub live: live::LiveArgs,
    /// Show this step first (the nearest step with data at or before it).
    #[arg(long)]
    pub step: Option<u32>,
    /// Select this frontier first.
    #[arg(long)]
    pub frontier: Option<usize>,
    /// Window size, WxH.
    #[arg(long, default_value = "1280x720")]
    pub window: String,
    /// Save a PNG of the window after --screenshot-after-s seconds (and any re-render), then
    /// quit: the README's pictures are made this way under Xvfb.
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
    #[arg(long, default_value_t = 4.0)]
    pub screenshot_after_s: f64,
    /// Draw the 3D view with the CPU renderer even on a real GPU.
    #[arg(long)]
    pub cpu_view: bool,
    /// Replace the screenshot file if it exists.
    #[arg(long)]
    pub overwrite: bool,
}

/// The viewer with its services: what the window runs each frame (the UI tests run the same).
pub struct ViewerApp {
    pub viewer: Viewer,
    pub services: services::Services,
    seek: Option<u32>,
    select: Option<usize>,
    screenshot: Option<(PathBuf, Instant)>,
    screenshot_asked: bool,
    screenshot_slot: std::sync::Arc<std::sync::Mutex<Option<Result<PathBuf, String>>>>,
    /// A screenshot written (or why not): the window closes after it.
    pub screenshot_result: Option<Result<PathBuf, String>>,
}

impl std::fmt::Debug for ViewerApp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ViewerApp").field("viewer", &self.viewer).finish_non_exhaustive()
    }
}

impl ViewerApp {
    /// An empty viewer whose workers wake `ctx`.
    #[must_use]
    pub fn new(ctx: &egui::Context) -> Self {
        let c = ctx.clone();
        Self {
            viewer: Viewer::new(),
            services: services::Services::new(move || c.request_repaint()),
            seek: None,
            select: None,
            screenshot: None,
            screenshot_asked: false,
            screenshot_slot: std::sync::Arc::default(),
            screenshot_result: None,
        }
    }

    /// Opens `file`, or starts the live episode.
    pub fn start(&mut self, file: Option<&std::path::Path>, live: live::LiveArgs, step: Option<u32>, frontier: Option<usize>) {
        match file {
            Some(f) => self.services.open(f),
            None => self.services.start_live(live),
        }
        self.seek = step;
        self.select = frontier;
    }

    /// One frame: replies in, the panels, the dialog, requests out.
    pub fn frame_ui(&mut self, ui: &mut egui::Ui) {
        self.services.poll(&mut self.viewer);
        if let Some(s) = self.seek
            && self.viewer.store.timeline().last().is_some_and(|l| l >= s)
        {
            self.viewer.time.push(TimeCommand::Seek(s));
            if let Some(f) = self.select.take() {
                self.viewer.selected_frontier = Some(f);
            }
            self.seek = None;
        }
        let dropped: Vec<PathBuf> = ui.input(|i| i.raw.dropped_files.iter().map(|f| f.path().to_path_buf()).collect());
        if let Some(p) = dropped.into_iter().next() {
            self.services.open(&p);
        }
        self.viewer.ui(ui);
        if let Some(d) = &mut self.services.dialog {
            let (picked, keep) = d.ui(ui.ctx());
            if !keep {
                self.services.dialog = None;
            }
            if let Some(p) = picked {
                self.services.open(&p);
            }
        }
        let requests = self.viewer.take_requests();
        self.services.handle(&self.viewer, requests);
    }

    fn screenshot_ui(&mut self, ui: &egui::Ui) {
        let Some((path, at)) = &self.screenshot else { return };
        let busy = !self.viewer.jobs.is_empty() || self.seek.is_some() || self.viewer.store.is_empty();
        if !self.screenshot_asked && Instant::now() >= *at && (!busy || Instant::now() >= *at + Duration::from_mins(1)) {
            let (slot, path, ctx) = (self.screenshot_slot.clone(), path.clone(), ui.ctx().clone());
            let callback = egui::ScreenshotCallback::new(move |image| {
                let result = write_png(&path, &image).map(|()| path.clone()).map_err(|e| format!("{e:#}"));
                if let Ok(mut s) = slot.lock() {
                    *s = Some(result);
                }
                ctx.request_repaint();
            });
            ui.ctx().send_viewport_cmd(egui::ViewportCommand::Screenshot(callback));
            self.screenshot_asked = true;
        }
        ui.ctx().request_repaint_after(Duration::from_millis(100));
        if let Some(r) = self.screenshot_slot.lock().ok().and_then(|mut s| s.take()) {
            self.screenshot_result = Some(r);
            ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
        }
    }
}

fn write_png(path: &std::path::Path, image: &egui::ColorImage) -> Result<()> {
    let [w, h] = image.size;
    let rgb: Vec<u8> = image.pixels.iter().flat_map(|c| [c.r(), c.g(), c.b()]).collect();
    crate::io::write_rgb_png(path, w as u32, h as u32, &rgb)
}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.frame_ui(ui);
        self.screenshot_ui(ui);
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        if self.screenshot.is_none()
            && let Some(json) = self.viewer.layout_json()
        {
            storage.set_string(LAYOUT_KEY, json);
        }
    }
}

const LAYOUT_KEY: &str = "gsnav_layout";

/// Whether a window can be opened here (X11 or Wayland on Linux).
fn has_display() -> bool {
    if !cfg!(target_os = "linux") {
        return true;
    }
    ["DISPLAY", "WAYLAND_DISPLAY"].iter().any(|v| std::env::var_os(v).is_some_and(|x| !x.is_empty()))
}

pub fn run(args: &ViewArgs) -> Result<()> {
    if !has_display() {
        anyhow::bail!(
            "gsnav view needs a display, and there is none (DISPLAY and WAYLAND_DISPLAY are unset): record headless with `gsnav run --record rec.mcap` and open the file where there is a display or in the web viewer, or run under Xvfb (`xvfb-run gsnav view`)"
        );
    }
    if let Some(p) = &args.screenshot {
        crate::io::check_outputs(&[("--screenshot", Some(p))], args.overwrite)?;
    }
    if let Some(f) = &args.file {
        anyhow::ensure!(f.exists(), "{} does not exist", f.display());
    }
    let (w, h) = crate::eval_cmd::parse_size(&args.window).context("--window")?;
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_inner_size([w as f32, h as f32]).with_title("gsnav").with_app_id("gsnav").with_drag_and_drop(true),
        renderer: eframe::Renderer::Wgpu,
        persist_window: args.screenshot.is_none(),
        ..eframe::NativeOptions::default()
    };
    let result = std::sync::Arc::new(std::sync::Mutex::new(None));
    let result_out = result.clone();
    let (file, live, step, frontier) = (args.file.clone(), args.live.clone(), args.step, args.frontier);
    #[cfg(feature = "gpu")]
    let cpu_view = args.cpu_view;
    let screenshot = args.screenshot.clone().map(|p| (p, Instant::now() + Duration::from_secs_f64(args.screenshot_after_s.max(0.5))));
    eframe::run_native(
        "gsnav",
        options,
        Box::new(move |cc| {
            let mut app = ViewerApp::new(&cc.egui_ctx);
            if screenshot.is_none()
                && let Some(json) = cc.storage.and_then(|s| s.get_string(LAYOUT_KEY))
            {
                app.viewer.set_layout_json(&json);
            }
            app.screenshot = screenshot;
            // The 3D view on the window's GPU when it is a real one (lavapipe is slower than
            // the CPU renderer, docs/benchmarks.md); the toolbar's GPU box switches.
            #[cfg(feature = "gpu")]
            if let Some(rs) = cc.wgpu_render_state.as_ref() {
                match gsnav_panels::views::splat_gpu::GpuSplats::install(rs) {
                    Ok(g) => {
                        app.viewer.splat.use_gpu = !g.software && !cpu_view;
                        app.viewer.gpu = Some(g);
                    }
                    Err(e) => app.viewer.error(format!("the GPU splat view is off: {e}")),
                }
            }
            app.start(file.as_deref(), live, step, frontier);
            Ok(Box::new(ShotWatcher { app, out: result_out }))
        }),
    )
    .map_err(|e| anyhow::anyhow!("the viewer window failed: {e}"))?;
    let shot = result.lock().map_err(|_| anyhow::anyhow!("the viewer thread panicked"))?.take();
    match shot {
        Some(Ok(p)) => println!("screenshot -> {}", p.display()),
        Some(Err(e)) => anyhow::bail!("the screenshot: {e}"),
        None if args.screenshot.is_some() => anyhow::bail!("the window closed before the screenshot was taken"),
        None => {}
    }
    Ok(())
}

/// Hands the screenshot's outcome back to `run` when the window closes.
struct ShotWatcher {
    app: ViewerApp,
    out: std::sync::Arc<std::sync::Mutex<Option<Result<PathBuf, String>>>>,
}

impl eframe::App for ShotWatcher {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        self.app.ui(ui, frame);
        if let Some(r) = self.app.screenshot_result.take()
            && let Ok(mut o) = self.out.lock()
        {
            *o = Some(r);
        }
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        self.app.save(storage);
    }
}
