//! The viewer as a user meets it (egui_kittest, AccessKit queries, one shared wgpu device on
//! lavapipe for the snapshots): open a sample recording, step to a planning step, edit the
//! prompt and re-ask a mock VLM on loopback (scripts/mock_vlm.py) to see both answers side by
//! side, drag a gaze point and see the FPV change, switch the unobserved colour and see the
//! pixels change, pause and step a live episode, and bad input that leaves the app usable.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use egui::{Key, Modifiers};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use gsnav_app::view::ViewerApp;
use gsnav_app::view::live::LiveArgs;
use gsnav_core::navigator::NavEvent;
use gsnav_panels::requests::{PlannerChoice, Slot};
use std::path::PathBuf;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

fn sample(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../recordings/samples").join(name)
}

/// One wgpu device (lavapipe here) for every harness of this file: each harness gets its own
/// egui renderer on it.
fn shared_device() -> egui_wgpu::WgpuSetup {
    static RS: OnceLock<egui_wgpu::RenderState> = OnceLock::new();
    let rs = RS.get_or_init(|| egui_kittest::wgpu::create_render_state(egui_kittest::wgpu::default_wgpu_setup(), egui_wgpu::RendererOptions::default()));
    egui_wgpu::WgpuSetup::Existing(egui_wgpu::WgpuSetupExisting {
        instance: rs.instance.clone(),
        adapter: rs.adapter.clone(),
        device: rs.device.clone(),
        queue: rs.queue.clone(),
    })
}

fn harness(app: ViewerApp) -> Harness<'static, ViewerApp> {
    Harness::builder()
        .with_size(egui::vec2(1400.0, 900.0))
        .renderer(egui_kittest::wgpu::WgpuTestRenderer::from_setup(shared_device()))
        .build_ui_state(|ui, app: &mut ViewerApp| app.frame_ui(ui), app)
}

/// Steps the UI until `done` holds (workers run on threads), failing after `secs`.
fn wait_for(h: &mut Harness<'_, ViewerApp>, secs: u64, what: &str, mut done: impl FnMut(&ViewerApp) -> bool) {
    let t = Instant::now();
    while !done(h.state()) {
        if t.elapsed() > Duration::from_secs(secs) {
            let v = &h.state().viewer;
            let e = v.edits.as_ref().map(|e| {
                (
                    e.step,
                    e.replay.is_some(),
                    e.current_replay().is_some(),
                    e.replay_error.clone(),
                    e.pending_asks.clone(),
                    e.answers.keys().copied().collect::<Vec<_>>(),
                )
            });
            panic!(
                "timed out waiting for {what}; step {}, playing {}, jobs {:?}, edits {e:?}, messages {:?}",
                v.time.step(),
                v.time.playing(),
                v.jobs,
                v.messages
            );
        }
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
    h.step();
}

/// Clicks the widget labelled `label` as a user would: scrolled into view first.
fn click(h: &mut Harness<'_, ViewerApp>, label: &str) {
    h.get_by_label(label).scroll_to_me();
    // Scrolling animates: wait until the widget is in the window and stays put.
    let screen = egui::Rect::from_min_size(egui::Pos2::ZERO, egui::vec2(1400.0, 900.0));
    let mut last = egui::Rect::NOTHING;
    for _ in 0..120 {
        h.step();
        let r = h.get_by_label(label).rect();
        if r == last && screen.contains_rect(r) {
            break;
        }
        last = r;
    }
    let node = h.get_by_label(label);
    assert!(screen.contains_rect(node.rect()), "'{label}' lies off the window at {:?}", node.rect());
    // Through AccessKit (as assistive technology clicks): the widget's own click, wherever
    // a text field's growth has moved it this frame.
    node.click_accesskit();
    h.run_steps(2);
}

fn opened(file: &str) -> Harness<'static, ViewerApp> {
    let ctx = egui::Context::default();
    let mut app = ViewerApp::new(&ctx);
    app.services.open(&sample(file));
    let mut h = harness(app);
    wait_for(&mut h, 60, "the recording", |a| !a.viewer.store.is_empty());
    h
}

/// The first planning step with frontier views, reached with the timeline's shortcut.
fn to_planning_step(h: &mut Harness<'_, ViewerApp>) -> u32 {
    h.key_press_modifiers(Modifiers::SHIFT, Key::ArrowRight);
    h.run_steps(3);
    let step = h.state().viewer.time.step();
    assert!(h.state().viewer.store.timeline().planning.contains(&step), "Shift+Right did not reach a planning step (at {step})");
    step
}

struct MockVlm(std::process::Child, u16);

impl Drop for MockVlm {
    fn drop(&mut self) {
        let _ = self.0.kill();
    }
}

fn mock_vlm() -> MockVlm {
    use std::io::BufRead;
    let python = std::env::var("GSNAV_PYTHON").unwrap_or_else(|_| "python3".into());
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scripts/mock_vlm.py");
    let mut child = std::process::Command::new(python).arg(script).arg("0").stdout(std::process::Stdio::piped()).spawn().expect("python3 runs the mock VLM");
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let port = line.trim().rsplit(' ').next().unwrap().parse().unwrap();
    MockVlm(child, port)
}

#[test]
fn a_prompt_edit_reasks_the_vlm_and_both_answers_show_side_by_side() {
    let vlm = mock_vlm();
    let mut h = opened("house2_bed_vlm_mock.mcap");
    let step = to_planning_step(&mut h);
    h.get_by_label(&format!("planning step {step}"));
    let recorded = h.state().viewer.chosen_frontier().expect("the sample's planner chose a frontier");
    // Edit the template as a user: open the editor, type at its end, re-render.
    click(&mut h, "edit the prompt template");
    h.get_by_role(egui::accesskit::Role::MultilineTextInput).scroll_to_me();
    h.run_steps(30);
    h.get_by_role(egui::accesskit::Role::MultilineTextInput).focus();
    h.run_steps(1);
    h.key_press_modifiers(Modifiers::COMMAND, Key::End);
    h.get_by_role(egui::accesskit::Role::MultilineTextInput).type_text("\nPrefer the lowest id.");
    h.run_steps(2);
    click(&mut h, "Re-render with this prompt");
    wait_for(&mut h, 120, "the replay", |a| a.viewer.edits.as_ref().is_some_and(|e| e.current_replay().is_some()));
    assert!(h.state().viewer.edits.as_ref().unwrap().current_replay().unwrap().prompt.contains("Prefer the lowest id."));
    // Planner A: the mock VLM on loopback.
    h.state_mut().viewer.planners.a = PlannerChoice::Vlm {
        preset: "vllm".into(),
        url: format!("http://127.0.0.1:{}/v1", vlm.1),
        model: "mock".into(),
        api_key: String::new(),
        timeout_s: 30.0,
    };
    click(&mut h, "Ask A");
    wait_for(&mut h, 60, "the answer of A", |a| a.viewer.edits.as_ref().is_some_and(|e| e.answers.contains_key(&Slot::A)));
    let (_, answer) = &h.state().viewer.edits.as_ref().unwrap().answers[&Slot::A];
    let new = answer.as_ref().expect("the mock answered").answer.chosen_frontier.unwrap();
    assert_ne!(new, recorded, "the edited prompt asks for the lowest id, the recorded answer took the highest");
    // Both answers side by side, the difference marked.
    h.get_by_label("recorded");
    h.get_by_label_contains("A (vlm:mock");
    h.get_by_label(&format!("{recorded} (differs)"));
    h.get_by_label(&format!("{new} (differs)"));
    h.get_by_label_contains(&format!("the choice: {recorded} -> {new}"));
    // The edit saved as a branch recording, which names its parent and holds the new answer.
    let dir = std::env::temp_dir().join(format!("gsnav_viewer_branch_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("branch.mcap");
    h.state_mut().viewer.branch_path = path.display().to_string();
    click(&mut h, "Save branch");
    wait_for(&mut h, 60, "the branch", |a| a.viewer.messages.iter().any(|m| m.text.contains("branch of step")));
    let rec = gsnav_recordings::Recording::open(&path).unwrap();
    let b = rec.meta.branch.as_ref().expect("the branch names its parent");
    assert_eq!(b.step, step);
    assert!(b.parent.ends_with("house2_bed_vlm_mock.mcap"));
    let branched = rec.planning_step(step).unwrap();
    assert_eq!(branched.answer.unwrap().chosen_frontier, Some(new));
    assert!(branched.prompt.unwrap().contains("Prefer the lowest id."));
    // Never over an existing file.
    click(&mut h, "Save branch");
    wait_for(&mut h, 60, "the refusal", |a| a.viewer.messages.iter().any(|m| m.error && m.text.contains("exists already")));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn dragging_the_gaze_point_changes_the_fpv() {
    let mut h = opened("house2_bed_vlm_mock.mcap");
    let step = to_planning_step(&mut h);
    // The FPV gallery is a tab beside the optimiser.
    h.get_by_label("FPV gallery").click();
    h.run_steps(3);
    let views: Vec<_> = h
        .state()
        .viewer
        .store
        .events_at(step)
        .iter()
        .find_map(|e| if let NavEvent::FrontierViews { views, .. } = e { Some(views.clone()) } else { None })
        .unwrap();
    let view = views.iter().find(|v| v.fpv.is_some()).expect("the sample records FPVs").clone();
    let recorded = view.fpv.clone().unwrap();
    let rect = h.get_by_label(&format!("optimised view of frontier {}", view.frontier_id)).rect();
    let from = rect.center();
    let to = rect.left_top() + egui::vec2(rect.width() * 0.2, rect.height() * 0.6);
    h.drag_at(from);
    h.run_steps(1);
    h.hover_at(from + (to - from) * 0.5);
    h.run_steps(1);
    h.hover_at(to);
    h.run_steps(1);
    h.drop_at(to);
    wait_for(&mut h, 120, "the replay", |a| a.viewer.edits.as_ref().is_some_and(|e| e.current_replay().is_some()));
    let e = h.state().viewer.edits.as_ref().unwrap();
    let (u, v) = e.gaze_px[&view.frontier_id];
    assert!((u - recorded.width as f32 * 0.2).abs() < 3.0 && (v - recorded.height as f32 * 0.6).abs() < 3.0, "gaze ({u}, {v})");
    let out = e.current_replay().unwrap();
    let edited = out.views.iter().find(|x| x.frontier_id == view.frontier_id).and_then(|x| x.fpv.clone()).unwrap();
    let changed = edited.data.iter().zip(&recorded.data).filter(|(a, b)| a != b).count();
    assert!(changed > recorded.data.len() / 10, "only {changed} of {} FPV pixels changed", recorded.data.len());
    assert!(h.query_all_by_label("edited replay").count() >= 1);
}

#[test]
fn the_unobserved_colour_changes_the_composite() {
    let mut h = opened("house2_bed_vlm_mock.mcap");
    let step = to_planning_step(&mut h);
    let composite =
        h.state().viewer.store.events_at(step).iter().find_map(|e| if let NavEvent::Composite { image, .. } = e { Some(image.clone()) } else { None }).unwrap();
    click(&mut h, "white");
    wait_for(&mut h, 120, "the replay", |a| a.viewer.edits.as_ref().is_some_and(|e| e.current_replay().is_some()));
    let out = h.state().viewer.edits.as_ref().unwrap().current_replay().unwrap().clone();
    assert_eq!((out.composite.width, out.composite.height), (composite.width, composite.height));
    let changed: Vec<[u8; 3]> = out.composite.data.iter().zip(&composite.data).filter(|(a, b)| a != b).map(|(a, _)| *a).collect();
    let white = changed.iter().filter(|p| **p == [255, 255, 255]).count();
    assert!(changed.len() > 500, "only {} pixels of X changed", changed.len());
    assert!(white * 10 > changed.len() * 8, "{white} of the {} changed pixels are white", changed.len());
    h.get_by_label("X as the edits make it");
    // A pixel snapshot of the whole window (the render time over the 3D view left out).
    h.state_mut().viewer.splat.show_stats = false;
    h.run_steps(2);
    h.snapshot("unobserved_white");
}

#[test]
fn a_live_episode_pauses_and_steps() {
    use clap::Parser;
    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        live: LiveArgs,
    }
    let args = Cli::parse_from(["view", "--paused", "--max-steps", "40", "--size", "96x72"]).live;
    let ctx = egui::Context::default();
    let mut app = ViewerApp::new(&ctx);
    app.start(None, args, None, None);
    let mut h = harness(app);
    let acted = |a: &ViewerApp| {
        a.viewer.store.timeline().steps.iter().filter(|s| a.viewer.store.events_at(**s).iter().any(|e| matches!(e, NavEvent::Acted { .. }))).count()
    };
    wait_for(&mut h, 60, "the live episode", |a| a.viewer.live.as_ref().is_some_and(|l| l.paused));
    // Paused from the start: the navigator takes one step, then waits.
    wait_for(&mut h, 60, "step 1", |a| acted(a) == 1);
    std::thread::sleep(Duration::from_millis(300));
    h.run_steps(3);
    assert_eq!(acted(h.state()), 1, "a paused navigator waits");
    h.get_by_label("Step navigator").click();
    wait_for(&mut h, 60, "step 2", |a| acted(a) == 2);
    std::thread::sleep(Duration::from_millis(300));
    h.run_steps(3);
    assert_eq!(acted(h.state()), 2, "one step per click");
    h.get_by_label("Resume").click();
    wait_for(&mut h, 120, "more steps", |a| acted(a) >= 6);
    h.get_by_label("Pause navigator").click();
    h.run_steps(3);
    assert!(h.state().viewer.live.as_ref().unwrap().paused);
    h.state_mut().viewer.request(gsnav_panels::Request::Live(gsnav_panels::requests::LiveCommand::Stop));
    wait_for(&mut h, 60, "the end", |a| a.viewer.live.as_ref().is_some_and(|l| l.ended.is_some()));
    let ended = h.state().viewer.live.as_ref().unwrap().ended.clone().unwrap().unwrap();
    assert!(ended.contains("stopped by the user"), "{ended}");
}

#[test]
fn bad_input_gives_a_message_and_the_app_stays_usable() {
    let dir = std::env::temp_dir().join(format!("gsnav_viewer_bad_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let corrupt = dir.join("corrupt.mcap");
    std::fs::write(&corrupt, b"\x89MCAP0\r\nthis is not a recording").unwrap();
    let mut h = opened("house1_chair_success.mcap");
    h.state_mut().services.open(&corrupt);
    wait_for(&mut h, 30, "the error", |a| a.viewer.messages.iter().any(|m| m.error && m.text.contains("corrupt.mcap")));
    h.get_by_label_contains("cannot open");
    // The recording open before is still shown and still steps.
    assert!(!h.state().viewer.store.is_empty());
    let before = h.state().viewer.time.step();
    h.key_press(Key::ArrowRight);
    h.run_steps(2);
    assert!(h.state().viewer.time.step() > before);
    // A malformed prompt template: the replay says why.
    let mut h = opened("house2_bed_vlm_mock.mcap");
    to_planning_step(&mut h);
    let e = h.state_mut().viewer.edits_for_current().unwrap();
    e.prompt.as_mut().unwrap().text = "Choose among {frontier_ids and {no_such_placeholder}".into();
    h.state_mut().viewer.request_replay();
    wait_for(&mut h, 60, "the replay error", |a| a.viewer.edits.as_ref().is_some_and(|e| e.replay_error.is_some()));
    h.get_by_label_contains("the replay failed");
    // An unreachable VLM.
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    h.state_mut().viewer.edits.as_mut().unwrap().prompt = h.state().viewer.edits.as_ref().unwrap().recorded_prompt.clone();
    h.state_mut().viewer.planners.b = PlannerChoice::Vlm {
        preset: "vllm".into(),
        url: format!("http://127.0.0.1:{port}/v1"),
        model: "none".into(),
        api_key: "sk-secret-123".into(),
        timeout_s: 5.0,
    };
    click(&mut h, "Ask B");
    wait_for(&mut h, 120, "the failed answer", |a| a.viewer.edits.as_ref().is_some_and(|e| e.answers.get(&Slot::B).is_some_and(|(_, r)| r.is_err())));
    let node = h.get_by_label_contains("B (vlm:none");
    let text = format!("{node:?}");
    assert!(!text.contains("sk-secret-123"), "the key never shows");
    // Still usable: the timeline steps.
    let before = h.state().viewer.time.step();
    h.key_press(Key::ArrowRight);
    h.run_steps(2);
    assert!(h.state().viewer.time.step() > before);
    std::fs::remove_dir_all(&dir).ok();
}

/// The 3D view on the GPU (the renderer's paint callback inside egui's pass, on lavapipe here)
/// draws the picture the CPU renderer draws, within 8-bit rounding.
#[test]
fn the_gpu_3d_view_draws_what_the_cpu_renders() {
    let rs = egui_kittest::wgpu::create_render_state(egui_kittest::wgpu::default_wgpu_setup(), egui_wgpu::RendererOptions::default());
    let ctx = egui::Context::default();
    let mut app = ViewerApp::new(&ctx);
    app.viewer.gpu = Some(gsnav_panels::views::splat_gpu::GpuSplats::install(&rs).expect("the painter installs"));
    app.services.open(&sample("house1_chair_success.mcap"));
    let mut h = Harness::builder()
        .with_size(egui::vec2(1000.0, 700.0))
        .renderer(egui_kittest::wgpu::WgpuTestRenderer::from_render_state(rs))
        .build_ui_state(|ui, app: &mut ViewerApp| app.frame_ui(ui), app);
    wait_for(&mut h, 60, "the recording", |a| !a.viewer.store.is_empty());
    h.key_press(Key::End);
    h.run_steps(3);
    {
        let v = &mut h.state_mut().viewer;
        v.splat.show_stats = false;
        v.splat.layers = gsnav_panels::views::splat_view::Layers {
            map: true,
            agent: false,
            trajectory: false,
            frontiers: false,
            clusters: false,
            guidance: false,
            cameras: false,
        };
    }
    h.run_steps(3);
    let rect = h.get_by_label("3D map view").rect();
    let cpu = h.render().unwrap();
    h.state_mut().viewer.splat.use_gpu = true;
    h.run_steps(3);
    let gpu = h.render().unwrap();
    assert!(h.state().viewer.splat.error.is_none(), "{:?}", h.state().viewer.splat.error);
    let (mut se, mut n, mut lit) = (0.0f64, 0usize, 0usize);
    for y in rect.top() as u32 + 2..rect.bottom() as u32 - 2 {
        for x in rect.left() as u32 + 2..rect.right() as u32 - 2 {
            let (a, b) = (cpu.get_pixel(x, y).0, gpu.get_pixel(x, y).0);
            for c in 0..3 {
                se += (f64::from(a[c]) - f64::from(b[c])).powi(2);
            }
            n += 3;
            lit += usize::from(a[0].max(a[1]).max(a[2]) > 60);
        }
    }
    let psnr = 10.0 * (255.0f64.powi(2) / (se / n as f64).max(1e-12)).log10();
    eprintln!("the 3D view, GPU against CPU: {psnr:.1} dB over {} pixels", n / 3);
    assert!(lit > n / 3 / 10, "the view shows the map ({lit} lit pixels)");
    assert!(psnr > 35.0, "GPU against CPU: {psnr:.1} dB");
}
