//! `gsnav run`: one ObjectNav episode in a procedural house with the headless navigator.
//! With no arguments: house 1, target chair, the offline `prior` planner and the `semantic`
//! detector. Prints the outcome (Habitat's Success / SPL / SoftSPL / DTG) and writes a BEV picture
//! of the episode (exploration map, history, chosen frontiers).

use crate::episode::{NavArgs, run_episode};
use crate::io::write_rgb_png;
use anyhow::{Context, Result};
use gsnav_core::navigator::{EventSink, NavEvent, Tee};
use gsnav_sim::dataset::read_dataset;
use gsnav_sim::episodes::{Episode, EpisodeConfig, SceneGoals, sample_episodes};
use gsnav_sim::{Env, SensorConfig};
use indicatif::{ProgressBar, ProgressStyle};
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

/// The episode a run plays in a procedural house and the navigator's options: `gsnav run`'s
/// and the viewer's live episode.
#[derive(Debug, Clone, clap::Args)]
pub struct EpisodeArgs {
    /// Procedural house seed.
    #[arg(long, default_value_t = 1)]
    pub house: u64,
    /// Procedural house size: standard (4-6 rooms) or large (8-10 rooms).
    #[arg(long, default_value = "standard", value_parser = crate::sim_cli::parse_house_size)]
    pub house_size: gsnav_sim::house::HouseSize,
    /// Target category (HM3D: chair, bed, plant, toilet, tv_monitor, sofa).
    #[arg(long, default_value = "chair")]
    pub target: String,
    #[command(flatten)]
    pub nav: NavArgs,
    /// Episode step limit (Habitat: 500).
    #[arg(long, default_value_t = 500)]
    pub max_steps: u32,
    /// Seed of the start position (and of the random planner).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Sensor size WxH given to the navigator.
    #[arg(long, default_value = "320x240")]
    pub size: String,
}

#[derive(Debug, clap::Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub episode: EpisodeArgs,
    /// Episode picture (BEV with the trajectory and chosen frontiers).
    #[arg(long, default_value = "episode.png")]
    pub out: PathBuf,
    /// Also write the planner's composite images X and the FPVs of each planning step (before
    /// and after viewpoint optimisation) into this folder.
    #[arg(long)]
    pub frames: Option<PathBuf>,
    /// Write every planner answer as JSON lines (replay them with --planner replay --replay).
    #[arg(long)]
    pub record_answers: Option<PathBuf>,
    /// Rerun one episode of a `gsnav eval` dataset (with --episode-id): its house, target and
    /// start replace --house, --target and --seed, and the random planner gets eval's seed, so
    /// a failure in an evaluation can be looked at with pictures and --frames.
    #[arg(long, requires = "episode_id")]
    pub episodes: Option<PathBuf>,
    #[arg(long, requires = "episodes")]
    pub episode_id: Option<String>,
    /// Record every event of the episode into this MCAP file (read it with `gsnav info`).
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// With --record or --foxglove: the images kept. `none`: no camera images, and the
    /// navigator keeps no planning images (unless --frames asks for them); `rgb`: the camera's
    /// RGB and the planning images (FPVs, BEV, composite, verification views); `all`: also
    /// depth, and whole observations in the `Observed` events.
    #[arg(long, default_value = "rgb", value_parser = clap::value_parser!(gsnav_recordings::ImageMode))]
    pub record_images: gsnav_recordings::ImageMode,
    /// Serve the recording's channels live over Foxglove's WebSocket protocol while the
    /// episode runs (default address 127.0.0.1:8765; port 0 picks a free one), for the
    /// Foxglove app (Open connection > Foxglove WebSocket).
    #[arg(long, num_args = 0..=1, default_missing_value = crate::live::DEFAULT_ADDR, value_name = "ADDR")]
    pub foxglove: Option<String>,
    /// With --foxglove: wait for a client to connect before the first step.
    #[arg(long, requires = "foxglove")]
    pub foxglove_wait: bool,
    /// Replace output files that exist already (--out, --record, --record-answers, --frames
    /// images).
    #[arg(long)]
    pub overwrite: bool,
}

/// `--record-answers`: the planner's answers appended (and flushed) as they are given.
struct AnswerLog {
    file: std::fs::File,
    written: usize,
    error: Option<std::io::Error>,
}

impl EventSink for AnswerLog {
    fn emit(&mut self, e: &NavEvent) {
        use std::io::Write as _;
        if let NavEvent::Planned { step, frontiers, answer } = e {
            let record =
                gsnav_core::policy::replay::RecordedAnswer { step: *step, frontier_ids: frontiers.iter().map(|(id, _)| *id).collect(), answer: answer.clone() };
            let written =
                serde_json::to_string(&record).map_err(std::io::Error::other).and_then(|line| writeln!(self.file, "{line}")).and_then(|()| self.file.flush());
            match written {
                Ok(()) => self.written += 1,
                Err(e) => {
                    self.error.get_or_insert(e);
                }
            }
        }
    }
}

/// The lines `gsnav run` prints after the outcome, gathered as the events come: each
/// re-verification cycle, each goal taken or retried, each sighting.
#[derive(Default)]
struct RunLines {
    verified: Vec<String>,
    goals: Vec<String>,
    sighted: Vec<String>,
}

impl EventSink for RunLines {
    fn emit(&mut self, e: &NavEvent) {
        match e {
            NavEvent::Verified { step, detection, verification, .. } => {
                let actions: Vec<String> = verification.steps.iter().map(|s| format!("{} ({})", s.answer.action.token(), s.answer.reasoning)).collect();
                self.verified.push(format!(
                    "step {step}: re-verified {} ({} px): {} -> {}",
                    detection.category,
                    detection.pixels,
                    actions.join("; "),
                    if verification.confirmed { "confirmed" } else { "left" }
                ));
            }
            NavEvent::Detected { step, category, pixels, xz_m } => {
                self.goals.push(format!("step {step}: {category} ({pixels} px) is the goal, its floor point at ({:.2}, {:.2})", xz_m[0], xz_m[1]));
            }
            NavEvent::TargetRetried { step, xz_m } => {
                self.goals.push(format!("step {step}: nothing left to explore; walking again to the target given up at ({:.2}, {:.2})", xz_m[0], xz_m[1]));
            }
            NavEvent::Sighted { step, sighting: s, replanned, approach_xz_m } => self.sighted.push(format!(
                "step {step}: sighted a {} beyond the depth range ({} px, farther than {:.1} m, bearing {:.0} deg from ({:.1}, {:.1})){}",
                s.category,
                s.pixels,
                s.min_range_m,
                s.direction_xz[1].atan2(s.direction_xz[0]).to_degrees(),
                s.origin_xz_m[0],
                s.origin_xz_m[1],
                match (approach_xz_m, replanned) {
                    (Some(p), _) => format!(" -> walking along it to ({:.1}, {:.1})", p[0], p[1]),
                    (None, true) => " -> re-planned".to_string(),
                    (None, false) => String::new(),
                }
            )),
            _ => {}
        }
    }
}

/// The episode a run or the viewer's live mode plays: a dataset's episode (`episodes`: the
/// file and the id) or one sampled in procedural house `args.house` for `args.target`. Returns the
/// house, the target category, the planner's seed, the scene, the simulator, the goals and
/// the episode.
#[allow(clippy::type_complexity)]
pub fn episode_setup(
    args: &EpisodeArgs,
    episodes: Option<(&std::path::Path, &str)>,
    agent: gsnav_sim::AgentConfig,
    sensor: SensorConfig,
) -> Result<(u64, String, u64, Arc<gsnav_sim::scene::Scene>, Env, SceneGoals, Episode)> {
    let (house, house_size, target_name, seed) = (args.house, args.house_size, args.target.as_str(), args.seed);
    Ok(if let Some((path, id)) = episodes {
        let dataset = read_dataset(path)?;
        let rec = dataset.episodes.iter().find(|e| e.episode_id == id).with_context(|| format!("{} has no episode '{id}'", path.display()))?;
        let (house, scene, goals) = crate::eval_cmd::dataset_house(&dataset, &rec.scene_id, agent)?;
        let env = Env::new(scene.clone(), agent, sensor)?;
        (house, rec.object_category.clone(), crate::eval_cmd::episode_seed(&rec.episode_id), scene, env, goals, Episode::from_record(rec))
    } else {
        // The target by its ObjectNav name (couch -> sofa); an unknown one is named, not
        // reported as "no reachable episode".
        let target = gsnav_core::categories::objectnav_category(target_name);
        anyhow::ensure!(
            gsnav_core::categories::OBJECTNAV_CATEGORIES.contains(&target.as_str()),
            "unknown --target '{}' (one of {})",
            target_name,
            gsnav_core::categories::OBJECTNAV_CATEGORIES.join(", ")
        );
        let scene = Arc::new(gsnav_sim::house::generate_sized_house(house, house_size)?);
        anyhow::ensure!(
            scene.instances.iter().any(|i| gsnav_core::categories::objectnav_category(&i.category) == target),
            "house {house} has no {target} (try another --house)"
        );
        let env = Env::new(scene.clone(), agent, sensor)?;
        let ecfg = EpisodeConfig { categories: vec![target.clone()], ..EpisodeConfig::default() };
        let goals = SceneGoals::compute(&env, &ecfg);
        let episode = sample_episodes(&env, &goals, 1, seed, &ecfg)
            .into_iter()
            .next()
            .with_context(|| format!("house {house} has a {target}, but no start 1-30 m from a view point of one is reachable"))?;
        (house, target, seed, scene, env, goals, episode)
    })
}

pub fn run(args: &RunArgs) -> Result<()> {
    // Every output is checked before the episode: none is replaced without --overwrite, no two
    // flags name one file, and each folder can be written.
    crate::io::check_outputs(
        &[("--out", Some(&args.out)), ("--record-answers", args.record_answers.as_deref()), ("--record", args.record.as_deref())],
        args.overwrite,
    )?;
    if let Some(dir) = &args.frames {
        crate::io::check_output_dir("--frames", dir, "step_", args.overwrite)?;
    }
    let e = &args.episode;
    let (w, h) = crate::eval_cmd::parse_size(&e.size)?;
    let (mut config, agent) = e.nav.navigator_config()?;
    let sensor = SensorConfig { width: w, height: h, ..SensorConfig::default() };
    let episodes = args.episodes.as_deref().zip(args.episode_id.as_deref());
    let (house, target, planner_seed, scene, mut env, goals, episode) = episode_setup(e, episodes, agent, sensor)?;
    let categories: HashMap<u32, String> = scene.instances.iter().map(|i| (i.id, i.category.clone())).collect();
    if args.frames.is_some() {
        // Keep every optimiser iteration's FPV, to write the views before and after.
        config.viewpoint.keep_fpvs = true;
    }
    let fpv_size = (config.fpv_width, config.fpv_height);
    // A dead VLM endpoint or a refused key fails the run here, before the episode.
    e.nav.check_endpoints()?;
    let recording = args.record.is_some() || args.foxglove.is_some();
    if recording && args.record_images == gsnav_recordings::ImageMode::None && args.frames.is_none() {
        config.keep_images = false;
    }
    let config_toml = toml::to_string(&config)?;
    let keep_observations = recording && args.record_images != gsnav_recordings::ImageMode::None;
    let nav = e.nav.navigator(config, &target, planner_seed, &categories, Some((&env.grid, &goals)))?.keeping_observations(keep_observations);
    println!(
        "house {}: find a {} ({:.1} m geodesic from the start), planner {:?}, verifier {:?}, ablation {}, semantic detector ({:?}), {}x{} sensor",
        house,
        target,
        episode.geodesic_distance,
        e.nav.planner,
        e.nav.verifier,
        e.nav.ablation_label(),
        e.nav.detector_errors,
        w,
        h
    );
    let bar = ProgressBar::new(u64::from(e.max_steps));
    bar.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} steps {msg}").unwrap_or_else(|_| ProgressStyle::default_bar()));
    // Planner answers are written as they come (a VLM's answers cost money): an episode that
    // ends in an error keeps every answer given before it.
    let mut answers = match &args.record_answers {
        Some(path) => {
            Some(AnswerLog { file: std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?, written: 0, error: None })
        }
        None => None,
    };
    // The planning and re-verification images are written as they are made.
    let mut frames = match &args.frames {
        Some(dir) => Some(FrameWriter::new(dir, fpv_size)?),
        None => None,
    };
    // The recording: every event as it comes, each step's chunk closed at the next.
    let mut recorder = match &args.record {
        Some(path) => {
            let (planner, _, detector) = e.nav.setup_labels()?;
            let meta = gsnav_recordings::RecordMeta {
                gsnav_version: env!("CARGO_PKG_VERSION").into(),
                scene_id: episode.scene_id.clone(),
                episode_id: episode.episode_id.clone(),
                target: target.clone(),
                planner,
                detector,
                config_toml,
                images: args.record_images,
                ..gsnav_recordings::RecordMeta::default()
            };
            Some(gsnav_recordings::Recorder::create(path, meta)?)
        }
        None => None,
    };
    // Live: the same messages to Foxglove's WebSocket server (through the recorder when there
    // is one, so each message is encoded once).
    let mut streamer = None;
    if let Some(addr) = &args.foxglove {
        let live = crate::live::FoxgloveLive::start(addr)?;
        println!("serving the episode live on ws://{}:{} (Foxglove WebSocket)", addr.rsplit_once(':').map_or("127.0.0.1", |(h, _)| h), live.port());
        if args.foxglove_wait {
            live.wait_for_client();
        }
        match recorder.take() {
            Some(r) => recorder = Some(r.with_tap(Box::new(live))),
            None => streamer = Some(gsnav_recordings::Streamer::new(Box::new(live), args.record_images, 0)),
        }
    }
    let mut lines = RunLines::default();
    let mut sinks: Vec<&mut dyn EventSink> = vec![&mut lines];
    if let Some(r) = &mut recorder {
        sinks.push(r);
    }
    if let Some(s) = &mut streamer {
        sinks.push(s);
    }
    if let Some(a) = &mut answers {
        sinks.push(a);
    }
    if let Some(f) = &mut frames {
        sinks.push(f);
    }
    let run = run_episode(&mut env, &goals, &episode, nav, e.max_steps, e.nav.allow_fallback, &mut Tee(sinks), |nav, steps| {
        bar.set_position(u64::from(steps));
        bar.set_message(format!("{} Gaussians, goal {:?}", nav.map.gaussians.len(), nav.goal().map(|g| format!("{g:?}"))));
    });
    bar.finish_and_clear();
    if let (Some(r), Some(path)) = (recorder, &args.record) {
        let messages = r.finish().with_context(|| format!("recording into {}", path.display()))?;
        println!("{messages} messages recorded -> {} (gsnav info {})", path.display(), path.display());
    }
    if let (Some(log), Some(path)) = (&answers, &args.record_answers) {
        match &log.error {
            // A failed write loses answers that cost money: the run fails (after what it can
            // still report), not a warning.
            Some(e) => eprintln!("error: could not write every planner answer to {}: {e}", path.display()),
            None => println!("{} planner answers -> {}", log.written, path.display()),
        }
    }
    let run = run?;
    let (nav, obs, result) = (&run.navigator, &run.final_observation, &run.result);
    let p = obs.agent.position;
    let c = run.log.counts;
    println!(
        "{}: success {}, SPL {:.3}, SoftSPL {:.3}, distance to goal {:.2} m, {} steps, path {:.1} m, {} planning decisions, {} Gaussians, {:.1} s",
        if result.success { "SUCCESS" } else { "FAILURE" },
        result.success,
        result.spl,
        result.soft_spl,
        result.distance_to_goal_m,
        result.steps,
        result.path_length_m,
        c.planning_steps,
        nav.map.gaussians.len(),
        run.timing.total_ms / 1e3
    );
    println!(
        "events: {} active-perception turns, {} planning decisions ({} re-plans on the way), {} frontier goals explored on the way, {} times no frontier, {} times none reachable, {} detections, {} retries of given-up targets",
        c.active_perception, c.planning_steps, c.replans, c.frontiers_explored, c.no_frontiers, c.unreachable, c.detections, c.targets_retried
    );
    for line in lines.verified.iter().chain(&lines.goals).chain(&lines.sighted) {
        println!("{line}");
    }
    let beyond = nav.context_sightings().categories();
    if !beyond.is_empty() {
        println!(
            "seen beyond the depth range (context for the planner): {}",
            beyond.iter().map(|(c, n)| if *n > 1 { format!("{c} x{n}") } else { c.clone() }).collect::<Vec<_>>().join(", ")
        );
    }
    println!(
        "re-verification: {} cycles, {} confirmed; planner failures: {}; detector failures: {}",
        c.verifications, c.verifications_confirmed, c.planner_failures, c.detector_failures
    );
    let d = &run.diagnostics;
    let step_or_never = |s: Option<u32>| s.map_or_else(|| "never".to_string(), |s| format!("at step {s}"));
    println!(
        "steps: {} forward, {} turns ({} queued by active perception; {} looking around, {} on the way to goals, {} in place without a goal), {} looks; ground truth: a {target} was in view {} ({} steps in all), confirmed {}, {} re-verifications rejected a true {target}; {} sightings beyond the depth range ({} of a true {target})",
        d.forward,
        d.turn,
        c.active_perception_turns,
        c.look_around_turns,
        c.path_turns,
        c.idle_turns,
        d.look,
        step_or_never(d.first_visible_step),
        d.visible_steps,
        step_or_never(c.first_confirmed_step),
        d.rejected_true_targets,
        d.sightings,
        d.true_sightings
    );
    println!("actions (F forward, L / R turns, l / r looking around, < / > in place without a goal, S stop): {}", run.log.actions);
    println!("{}", serde_json::to_string(result)?);
    if let (Some(f), Some(dir)) = (&mut frames, &args.frames) {
        if let Some(e) = f.error.take() {
            return Err(e.context(format!("writing the planning images into {}", dir.display())));
        }
        println!("{} planning and re-verification images -> {}", f.written, dir.display());
    }
    // The episode picture: the planner's BEV function, drawn with the run's annotation settings.
    if let Some(emap) = nav.exploration_map(obs.agent.position.y)? {
        let f = obs.agent.forward_xz();
        let scene = gsnav_core::navigator::seam::BevScene {
            history_xz_m: nav.history_xz_m(),
            agent_xz_m: [f64::from(p.x), f64::from(p.z)],
            heading_rad: gsnav_core::exploration::heading_in_map_rad([f64::from(f[0]), f64::from(f[1])]),
            frontiers: run.log.chosen.iter().map(|&(id, xz_m)| gsnav_core::navigator::seam::BevMark { id, xz_m, trajectory_cells: Vec::new() }).collect(),
            // Every sighting the episode made, as the planner's BEV showed it.
            sightings: &run.log.sightings,
            // The other objects seen beyond the depth range (the latest ray of each), labelled.
            context_sightings: &nav.context_sightings().sightings,
            crop_to_history: true,
        };
        let bev = gsnav_core::navigator::seam::bev_image(&emap, &scene, &nav.config.annotation);
        let rgb: Vec<u8> = bev.data.iter().flatten().copied().collect();
        write_rgb_png(&args.out, bev.width, bev.height, &rgb)?;
        println!("episode picture -> {}", args.out.display());
    }
    if let (Some(AnswerLog { error: Some(e), written, .. }), Some(path)) = (&answers, &args.record_answers) {
        anyhow::bail!("could not write every planner answer to {} ({written} written): {e}", path.display());
    }
    Ok(())
}

/// `--frames`: per planning step, the composite image X and, per frontier, its FPV before and
/// after the viewpoint optimisation side by side (`step_NNN_X.png`, `step_NNN_frontier_K.png`);
/// per re-verification cycle, each rendered view (colour beside the map's instance labels, the
/// candidate's projection marked: `step_NNN_verify_CATEGORY_{confirmed,left}_K.png`). Written
/// as the events come; the first error stops the writing and is reported after the episode.
struct FrameWriter {
    dir: PathBuf,
    fpv_size: (u32, u32),
    written: usize,
    error: Option<anyhow::Error>,
}

impl FrameWriter {
    fn new(dir: &std::path::Path, fpv_size: (u32, u32)) -> Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        Ok(Self { dir: dir.to_path_buf(), fpv_size, written: 0, error: None })
    }

    fn write(&mut self, e: &NavEvent) -> Result<()> {
        let dir = &self.dir;
        match e {
            NavEvent::Composite { step, image, .. } => {
                let rgb: Vec<u8> = image.data.iter().flatten().copied().collect();
                write_rgb_png(&dir.join(format!("step_{step:03}_X.png")), image.width, image.height, &rgb)?;
                self.written += 1;
            }
            NavEvent::FrontierViews { step, views } => {
                for v in views {
                    let Some(vp) = &v.viewpoint else { continue };
                    let (Some(first), Some(last)) = (vp.iterations.first().and_then(|i| i.fpv.as_ref()), vp.iterations.last().and_then(|i| i.fpv.as_ref()))
                    else {
                        continue;
                    };
                    let (w, h) = (self.fpv_size.0 as usize, self.fpv_size.1 as usize);
                    let panels = [first, last];
                    write_two_panels(&dir.join(format!("step_{step:03}_frontier_{}.png", v.frontier_id)), w, h, |k, x, y| {
                        gsnav_renderer::image::colour_to_rgb8(panels[k][y * w + x])
                    })?;
                    self.written += 1;
                }
            }
            NavEvent::Verified { step, detection, verification, .. } => {
                for (k, vs) in verification.steps.iter().enumerate() {
                    let name = format!("step_{step:03}_verify_{}_{}_{k}.png", detection.category, verification_tag(verification.confirmed));
                    if write_verify_view(&dir.join(name), &vs.view)? {
                        self.written += 1;
                    }
                }
            }
            _ => {}
        }
        Ok(())
    }
}

impl EventSink for FrameWriter {
    fn emit(&mut self, e: &NavEvent) {
        if self.error.is_none()
            && let Err(err) = self.write(e)
        {
            self.error = Some(err);
        }
    }
}

fn verification_tag(confirmed: bool) -> &'static str {
    if confirmed { "confirmed" } else { "left" }
}

/// One re-verification view: the rendered colour and, beside it, the map's instance labels
/// (one hashed colour per instance, unobserved pixels black), the candidate marked with a red
/// cross on both. False when the view kept no image (`keep_images` off).
fn write_verify_view(path: &std::path::Path, view: &gsnav_core::verify::VerifyView) -> Result<bool> {
    let (w, h) = (view.width as usize, view.height as usize);
    if view.colour.len() != w * h || view.opacity.len() != w * h {
        return Ok(false);
    }
    // A red cross of 9 pixels at the candidate's projection, on both panels.
    let on_cross = |x: usize, y: usize| {
        view.candidate_px.is_some_and(|(u, v)| {
            let (dx, dy) = (x as i64 - u as i64, y as i64 - v as i64);
            (dx == 0 && dy.abs() <= 4) || (dy == 0 && dx.abs() <= 4)
        })
    };
    write_two_panels(path, w, h, |panel, x, y| {
        let p = y * w + x;
        if on_cross(x, y) {
            [255, 0, 0]
        } else if panel == 0 {
            gsnav_renderer::image::colour_to_rgb8(view.colour[p])
        } else if view.opacity[p] < 0.5 {
            [0, 0, 0]
        } else {
            gsnav_renderer::image::label_colour(view.semantic.as_ref().map_or(0, |s| s[p]))
        }
    })?;
    Ok(true)
}

/// Two `w` x `h` panels side by side with a 4-pixel white gap; `pixel(panel, x, y)`.
fn write_two_panels(path: &std::path::Path, w: usize, h: usize, pixel: impl Fn(usize, usize, usize) -> [u8; 3]) -> Result<()> {
    let gap = 4usize;
    let out_w = 2 * w + gap;
    let mut rgb = vec![255u8; out_w * h * 3];
    for panel in 0..2 {
        for y in 0..h {
            for x in 0..w {
                let o = (y * out_w + panel * (w + gap) + x) * 3;
                rgb[o..o + 3].copy_from_slice(&pixel(panel, x, y));
            }
        }
    }
    write_rgb_png(path, out_w as u32, h as u32, &rgb)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        nav: crate::episode::NavArgs,
    }

    /// `--record-answers` writes each answer during the episode, as a `RecordedAnswer` line the
    /// replay planner reads: after every step the file holds exactly the decisions made so far
    /// (so an episode that fails later keeps them), and replaying it gives the same decisions.
    #[test]
    fn answers_are_recorded_as_they_are_given_and_replay() {
        let cli = Cli::parse_from(["t"]);
        let (config, agent) = cli.nav.navigator_config().unwrap();
        let (mut env, goals, episode, categories) = crate::episode::house_1_chair(agent);
        let nav = cli.nav.navigator(config.clone(), "chair", 0, &categories, None).unwrap();
        let path = std::env::temp_dir().join(format!("gsnav-answers-{}.jsonl", std::process::id()));
        let mut log = AnswerLog { file: std::fs::File::create(&path).unwrap(), written: 0, error: None };
        let mut lines_after_step = Vec::new();
        let mut events = Vec::new();
        let run = run_episode(&mut env, &goals, &episode, nav, 60, false, &mut Tee(vec![&mut log, &mut events]), |_, _| {
            let on_disk = std::fs::read_to_string(&path).unwrap().lines().count();
            lines_after_step.push(on_disk);
        })
        .unwrap();
        let decided_after_step: Vec<usize> =
            (1..=run.result.steps).map(|s| events.iter().filter(|e| matches!(e, NavEvent::Planned { step, .. } if *step <= s)).count()).collect();
        assert_eq!(lines_after_step, decided_after_step, "the file holds every decision made so far");
        let planned: Vec<(u32, Option<usize>)> =
            events.iter().filter_map(|e| if let NavEvent::Planned { step, answer, .. } = e { Some((*step, answer.chosen_frontier)) } else { None }).collect();
        assert!(!planned.is_empty() && log.written == planned.len() && log.error.is_none());
        let recorded: Vec<(u32, Option<usize>)> = std::fs::read_to_string(&path)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str::<gsnav_core::policy::replay::RecordedAnswer>(l).unwrap())
            .map(|r| (r.step, r.answer.chosen_frontier))
            .collect();
        assert_eq!(recorded, planned);
        // The same episode from the recording makes the same decisions.
        let replay = Cli::parse_from(["t", "--planner", "replay", "--replay", path.to_str().unwrap()]);
        let nav = replay.nav.navigator(config, "chair", 0, &categories, None).unwrap();
        let mut again = Vec::new();
        run_episode(&mut env, &goals, &episode, nav, 60, false, &mut again, |_, _| {}).unwrap();
        let replayed: Vec<(u32, Option<usize>)> =
            again.iter().filter_map(|e| if let NavEvent::Planned { step, answer, .. } = e { Some((*step, answer.chosen_frontier)) } else { None }).collect();
        assert_eq!(replayed, planned);
        let _ = std::fs::remove_file(&path);
    }

    /// `gsnav run` as a user types it (house 1, chair), small and short.
    #[derive(Parser)]
    struct RunCli {
        #[command(flatten)]
        a: RunArgs,
    }

    fn run_with(dir: &std::path::Path, extra: &[&str]) -> Result<()> {
        let out = dir.join("episode.png");
        let mut args = vec!["t", "--size", "96x72", "--out", out.to_str().unwrap()];
        if !extra.contains(&"--max-steps") {
            args.extend(["--max-steps", "40"]);
        }
        run(&RunCli::parse_from(args.iter().chain(extra)).a)
    }

    fn temp(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("gsnav-run-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// No output is replaced without --overwrite (the recorded answers and the picture), a
    /// folder that cannot be written is refused before the episode, and answers that could not
    /// all be written fail the run.
    #[test]
    fn run_outputs_are_never_replaced_silently() {
        let d = temp("outputs");
        let answers = d.join("answers.jsonl");
        std::fs::write(&answers, "paid for\n").unwrap();
        let err = format!("{:#}", run_with(&d, &["--record-answers", answers.to_str().unwrap()]).unwrap_err());
        assert!(err.contains("--record-answers") && err.contains("--overwrite"), "{err}");
        assert_eq!(std::fs::read_to_string(&answers).unwrap(), "paid for\n");
        run_with(&d, &["--record-answers", answers.to_str().unwrap(), "--overwrite"]).unwrap();
        assert!(std::fs::read_to_string(&answers).unwrap().contains("\"frontier_ids\""));
        let err = format!("{:#}", run_with(&d, &[]).unwrap_err());
        assert!(err.contains("episode.png") && err.contains("--overwrite"), "the picture exists now: {err}");
        let err = format!("{:#}", run(&RunCli::parse_from(["t", "--max-steps", "2", "--out", "/proc/x.png"]).a).unwrap_err());
        assert!(err.contains("cannot write into /proc"), "{err}");
        for (target, want) in [("", "unknown --target ''"), ("unicorn", "unknown --target 'unicorn'")] {
            let err = format!("{:#}", run_with(&d, &["--overwrite", "--target", target]).unwrap_err());
            assert!(err.contains(want) && err.contains("tv_monitor"), "{err}");
        }
        if std::path::Path::new("/dev/full").exists() {
            let err = format!("{:#}", run_with(&d, &["--overwrite", "--record-answers", "/dev/full"]).unwrap_err());
            assert!(err.contains("/dev/full") && err.contains("could not write every planner answer"), "{err}");
        }
        let _ = std::fs::remove_dir_all(&d);
    }

    /// A replay of an empty recording is refused, and one of another episode diverges: without
    /// --allow-fallback the run fails at the first decision the recording cannot make, with
    /// it every such decision is a counted fallback, never the replay's.
    #[test]
    fn a_planner_that_never_answered_is_not_reported_as_that_planner() {
        let d = temp("replay");
        let empty = d.join("empty.jsonl");
        std::fs::write(&empty, "").unwrap();
        let err = format!("{:#}", run_with(&d, &["--planner", "replay", "--replay", empty.to_str().unwrap()]).unwrap_err());
        assert!(err.contains("holds no answers"), "{err}");
        // Answers recorded in house 3 replayed in house 1.
        let other = d.join("house3.jsonl");
        let out3 = d.join("h3.png");
        run(&RunCli::parse_from([
            "t",
            "--house",
            "3",
            "--target",
            "bed",
            "--size",
            "96x72",
            "--max-steps",
            "40",
            "--out",
            out3.to_str().unwrap(),
            "--record-answers",
            other.to_str().unwrap(),
        ])
        .a)
        .unwrap();
        let cli = Cli::parse_from(["t", "--planner", "replay", "--replay", other.to_str().unwrap()]);
        let (config, agent) = cli.nav.navigator_config().unwrap();
        let (mut env, goals, episode, categories) = crate::episode::house_1_chair(agent);
        let nav = cli.nav.navigator(config.clone(), "chair", 0, &categories, None).unwrap();
        let err = run_episode(&mut env, &goals, &episode, nav, 60, false, &mut gsnav_core::navigator::NullSink, |_, _| {}).unwrap_err();
        let no = err.downcast_ref::<crate::episode::NoPlannerAnswer>().expect("the planner's failure ends the episode");
        assert!(no.why.contains("diverged"), "{no}");
        let nav = cli.nav.navigator(config, "chair", 0, &categories, None).unwrap();
        let run = run_episode(&mut env, &goals, &episode, nav, 60, true, &mut gsnav_core::navigator::NullSink, |_, _| {}).unwrap();
        let c = run.log.counts;
        assert!(c.planning_steps > 0 && c.fallback_decisions > 0 && c.fallback_decisions <= c.planning_steps, "{c:?}");
        let _ = std::fs::remove_dir_all(&d);
    }

    /// A VLM URL with a password: a dead endpoint fails the run before the episode (the probe),
    /// and neither the error nor, with fallbacks allowed, the recorded answers or the events
    /// hold the password.
    #[test]
    fn url_credentials_reach_no_output() {
        let d = temp("creds");
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let url = format!("http://alice:s3cr3t-pw@127.0.0.1:{port}/v1?token=t0ken-q");
        let err = format!("{:#}", run_with(&d, &["--planner", "vlm", "--vlm-url", &url, "--vlm-attempts", "1"]).unwrap_err());
        assert!(err.contains("does not answer") && err.contains("--no-probe"), "{err}");
        assert!(!err.contains("s3cr3t") && !err.contains("t0ken"), "{err}");
        let answers = d.join("answers.jsonl");
        let with_fallback = [
            "--planner",
            "vlm",
            "--vlm-url",
            &url,
            "--vlm-attempts",
            "1",
            "--no-probe",
            "--allow-fallback",
            "--record-answers",
            answers.to_str().unwrap(),
            "--max-steps",
            "15",
        ];
        run_with(&d, &with_fallback).unwrap();
        let recorded = std::fs::read_to_string(&answers).unwrap();
        assert!(recorded.contains("fell back") && !recorded.contains("s3cr3t") && !recorded.contains("t0ken"), "{recorded}");
        let _ = std::fs::remove_dir_all(&d);
    }

    /// `gsnav run --record` writes a recording that `gsnav info` reads whole (exit 0); cut, it
    /// reads the complete prefix (exit 2); a file that is no recording is an error.
    #[test]
    fn run_records_and_info_reads_it() {
        let d = temp("record");
        let rec = d.join("ep.mcap");
        run_with(&d, &["--record", rec.to_str().unwrap()]).unwrap();
        let info = |p: &std::path::Path| crate::info_cmd::run(&crate::info_cmd::InfoArgs { recording: p.to_path_buf(), json: true });
        assert_eq!(info(&rec).unwrap(), 0);
        let r = gsnav_recordings::Recording::open(&rec).unwrap();
        assert!(r.last_step() > 10 && !r.planning_steps().is_empty() && r.meta.target == "chair" && r.meta.config_toml.contains("[mapping]"), "{:?}", r.meta);
        let bytes = std::fs::read(&rec).unwrap();
        let cut = d.join("cut.mcap");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        assert_eq!(info(&cut).unwrap(), 2);
        let junk = d.join("junk.mcap");
        std::fs::write(&junk, b"not an mcap").unwrap();
        assert!(format!("{:#}", info(&junk).unwrap_err()).contains("not an MCAP file"));
        let same = d.join("episode.png");
        let err = format!("{:#}", run_with(&d, &["--overwrite", "--record", same.to_str().unwrap()]).unwrap_err());
        assert!(err.contains("same file"), "{err}");
        let _ = std::fs::remove_dir_all(&d);
    }
}
