//! `gsnav eval`: many ObjectNav episodes from a dataset, with a progress bar, one JSON line per
//! episode and a markdown table of SR, SPL, SoftSPL and DTG per category and overall.
//! `gsnav eval-merge` joins the JSON lines of shards and prints the same table.

use crate::episode::{EpisodeDiagnostics, EventCounts, NavArgs, run_episode};
use anyhow::{Context, Result};
use gsnav_sim::dataset::read_dataset;
use gsnav_sim::episodes::{Episode, SceneGoals};
use gsnav_sim::house::{generate_sized_house, house_from_scene_id};
use gsnav_sim::metrics::{EpisodeResult, summarize};
use gsnav_sim::{Env, SensorConfig};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::io::Write;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use gsnav_core::navigator::NavEvent;
use gsnav_core::policy::FrontierFacts;
use gsnav_core::policy::baselines::{PriorPlanner, PriorTerms, PriorWeights};

#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// ObjectNav dataset (.json or .json.gz) of gsnav houses (`gsnav sim episodes`).
    #[arg(long)]
    pub episodes: PathBuf,
    #[command(flatten)]
    pub nav: NavArgs,
    /// Run shard i of n (0-based): episodes whose index modulo n is i.
    #[arg(long, default_value = "0/1")]
    pub shard: String,
    /// Only these episode ids (comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
    /// At most this many episodes (after sharding).
    #[arg(long)]
    pub limit: Option<usize>,
    /// Episode step limit (Habitat: 500).
    #[arg(long, default_value_t = 500)]
    pub max_steps: u32,
    /// Sensor size WxH.
    #[arg(long, default_value = "320x240")]
    pub size: String,
    /// Episodes run at once (each also uses the thread pool for rendering).
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
    /// Per-episode JSON lines (written as episodes finish). An existing file with results is
    /// an error unless `--resume` or `--overwrite` says what to do with it.
    #[arg(long)]
    pub out: PathBuf,
    /// Keep the results already in `--out` and run only the episodes it lacks (those that
    /// ended in an error are run again); the table covers them all.
    #[arg(long, conflicts_with = "overwrite")]
    pub resume: bool,
    /// Replace an existing `--out` (and `--decisions`).
    #[arg(long)]
    pub overwrite: bool,
    /// Also write every planning decision as a JSON line: the frontiers offered with their facts
    /// and the prior planner's terms, the choice, and the simulator's ground truth (each
    /// frontier's geodesic distance to the nearest goal view point, and the oracle frontier
    /// whose path plus that distance is shortest). For studying and fitting planners
    /// (`scripts/fit_prior.py`).
    #[arg(long)]
    pub decisions: Option<PathBuf>,
    /// Record every episode into this folder, one MCAP file each, named by scene and episode id
    /// (the result line names it; `gsnav info` reads it). An evaluation keeps no images
    /// (`--record-images none`): the replay re-renders the views from the recorded map.
    #[arg(long)]
    pub record_dir: Option<PathBuf>,
    /// Measure every frontier FPV against the simulator's render from the same virtual
    /// viewpoint (PSNR, per planning step; `fpv_fidelity` in each line; docs/hm3d.md).
    #[arg(long)]
    pub fpv_fidelity: bool,
}

/// What one episode of `gsnav eval` gives: its result, event counts, ground truth, decision
/// lines and FPV fidelity.
type Ran = (EpisodeResult, EventCounts, EpisodeDiagnostics, Vec<String>, Option<crate::fidelity::FidelitySummary>);

/// One frontier of a [`DecisionRow`].
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DecisionFrontier {
    pub frontier_id: usize,
    /// The representative frontier point on the floor (world x, z).
    pub xz_m: [f64; 2],
    pub facts: FrontierFacts,
    /// The prior planner's score terms under the run's `[navigator.prior]` weights.
    pub prior_terms: PriorTerms,
    pub prior_score: f32,
    /// Geodesic distance from the frontier point to the nearest goal view point (simulator
    /// ground truth; `None` where the point is off the navigable floor).
    pub frontier_to_goal_m: Option<f32>,
    /// `path_length_m + frontier_to_goal_m`.
    pub oracle_cost_m: Option<f32>,
}

/// One line of `gsnav eval --decisions`: a planning decision.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DecisionRow {
    pub episode_id: String,
    pub scene_id: String,
    pub category: String,
    pub planner: String,
    pub step: u32,
    /// The agent's floor position (world x, z) and its geodesic distance to the nearest goal
    /// view point.
    pub agent_xz_m: [f64; 2],
    pub agent_to_goal_m: Option<f32>,
    pub chosen_frontier: Option<usize>,
    /// The frontier of smallest `oracle_cost_m`.
    pub oracle_frontier: Option<usize>,
    pub frontiers: Vec<DecisionFrontier>,
}

/// The planning decisions of a finished episode with the simulator's ground truth.
fn decision_rows(
    rec: &Episode,
    planner: &str,
    events: &[NavEvent],
    history_xz_m: &[[f64; 2]],
    weights: PriorWeights,
    env: &Env,
    goals: &SceneGoals,
) -> Vec<DecisionRow> {
    let prior = PriorPlanner { weights };
    let to_goal = |xz: [f64; 2]| goals.distance_to_goal(&env.grid, &rec.object_category, [xz[0] as f32, xz[1] as f32]);
    let mut rows = Vec::new();
    for e in events {
        let NavEvent::Planned { step, frontiers: offered, answer } = e else { continue };
        let Some(views) = events.iter().find_map(|v| match v {
            NavEvent::FrontierViews { step: s, views } if s == step => Some(views),
            _ => None,
        }) else {
            continue;
        };
        let frontiers: Vec<DecisionFrontier> = views
            .iter()
            .filter(|v| offered.iter().any(|(id, _)| *id == v.frontier_id))
            .map(|v| {
                let prior_terms = prior.terms(&rec.object_category, &v.facts);
                let frontier_to_goal_m = to_goal(v.xz_m);
                DecisionFrontier {
                    frontier_id: v.frontier_id,
                    xz_m: v.xz_m,
                    prior_score: prior_terms.score(&weights),
                    prior_terms,
                    frontier_to_goal_m,
                    oracle_cost_m: frontier_to_goal_m.map(|d| d + v.facts.path_length_m),
                    facts: v.facts.clone(),
                }
            })
            .collect();
        let oracle_frontier = frontiers.iter().filter_map(|f| f.oracle_cost_m.map(|c| (f.frontier_id, c))).min_by(|a, b| a.1.total_cmp(&b.1)).map(|(id, _)| id);
        let agent_xz_m = history_xz_m.get((*step as usize).saturating_sub(1)).copied().unwrap_or([f64::NAN; 2]);
        rows.push(DecisionRow {
            episode_id: rec.episode_id.clone(),
            scene_id: rec.scene_id.clone(),
            category: rec.object_category.clone(),
            planner: planner.to_owned(),
            step: *step,
            agent_xz_m,
            agent_to_goal_m: to_goal(agent_xz_m),
            chosen_frontier: answer.chosen_frontier,
            oracle_frontier,
            frontiers,
        });
    }
    rows
}

/// JSON has no infinity: serde_json writes a non-finite float as `null`, read back as infinity.
fn null_as_infinity<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    Ok(Option::<f32>::deserialize(d)?.unwrap_or(f32::INFINITY))
}

/// One line of `results.jsonl`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EvalRow {
    pub episode_id: String,
    pub scene_id: String,
    pub category: String,
    pub success: bool,
    pub spl: f32,
    pub soft_spl: f32,
    /// Geodesic distance to the nearest view point at the end (metres; infinite, written as
    /// `null`, where the agent ended off the goal's part of the navigable grid).
    #[serde(deserialize_with = "null_as_infinity")]
    pub distance_to_goal: f32,
    pub steps: u32,
    pub planner: String,
    pub ablation: String,
    pub called_stop: bool,
    pub start_distance_m: f32,
    pub path_length_m: f32,
    pub planning_steps: usize,
    pub verifications: usize,
    pub verifications_confirmed: usize,
    pub planner_failures: usize,
    /// Frames on which the detector failed and reported nothing (absent in rows written before
    /// they were counted).
    #[serde(default)]
    pub detector_failures: usize,
    /// How the steps were spent: forward moves, turns, looks up or down (absent in rows
    /// written before these were recorded).
    #[serde(default)]
    pub forward_steps: u32,
    #[serde(default)]
    pub turn_steps: u32,
    #[serde(default)]
    pub look_steps: u32,
    /// Turns queued by active perception (part of `turn_steps`).
    #[serde(default)]
    pub active_perception_turns: usize,
    /// `turn_steps` by cause: looking around (active perception, as executed), on the way to a
    /// goal (the local planner), in place without a goal.
    #[serde(default)]
    pub look_around_turns: usize,
    #[serde(default)]
    pub path_turns: usize,
    #[serde(default)]
    pub idle_turns: usize,
    /// The step at which re-verification first confirmed a target (none: never).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_confirmed_step: Option<u32>,
    /// Ground truth: the first step whose observation showed at least `min_target_pixels` of
    /// a target object (none: never).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_visible_step: Option<u32>,
    /// Ground truth: how many observations showed that much of a target object.
    #[serde(default)]
    pub visible_steps: u32,
    /// Ground truth: re-verifications that rejected a true target object.
    #[serde(default)]
    pub rejected_true_targets: u32,
    /// Sightings of the target beyond the depth range, and (ground truth) those of a true one.
    #[serde(default)]
    pub sightings: u32,
    #[serde(default)]
    pub true_sightings: u32,
    /// Objects other than the target seen beyond the depth range (context sightings; absent in
    /// rows written before they were kept).
    #[serde(default)]
    pub context_sightings: usize,
    /// Frontier FPVs rendered for the planner, and those with the gaze point inside the image
    /// (absent in rows written before they were counted).
    #[serde(default)]
    pub fpvs: usize,
    #[serde(default)]
    pub fpv_gazes_in_view: usize,
    pub wall_ms: f64,
    /// The agent's actions and the step limit the episode ran under (absent in rows written
    /// before they were recorded): `eval-compare` names them, since they change SR more than
    /// most options.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub agent: Option<AgentSetup>,
    /// Decisions the planner did not make (it failed and the nearest frontier was taken, or it
    /// named no offered frontier), with `--allow-fallback` (absent in rows written before).
    #[serde(default)]
    pub fallback_decisions: usize,
    /// The episode's recording (`--record-dir`), by file name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recording: Option<String>,
    /// The FPVs against the simulator's ground truth (`--fpv-fidelity`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fpv_fidelity: Option<crate::fidelity::FidelitySummary>,
    /// What ran: `--resume` refuses to mix rows of another setup (absent in rows written
    /// before setups were recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub setup: Option<EvalSetup>,
    /// Set when the episode could not be run to the end (it counts as a failure).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// Everything an evaluation's rows depend on besides the episode: the dataset (by content),
/// the step limit and agent, the sensor, the planner, verifier and detector (VLMs by model and
/// endpoint, without credentials), the navigator configuration (by hash) and the ablations.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct EvalSetup {
    pub dataset: String,
    pub dataset_fnv1a: String,
    pub max_steps: u32,
    pub agent: String,
    pub size: String,
    pub planner: String,
    pub verifier: String,
    pub detector: String,
    pub config_fnv1a: String,
    pub ablation: String,
}

impl EvalSetup {
    /// What differs from `other`, one "field: this run's value, the other's" per field.
    #[must_use]
    pub fn differences(&self, other: &Self) -> Vec<String> {
        let a = serde_json::to_value(self).unwrap_or_default();
        let b = serde_json::to_value(other).unwrap_or_default();
        let (Some(a), Some(b)) = (a.as_object(), b.as_object()) else { return vec!["the setup".into()] };
        a.iter()
            .filter(|(k, v)| b.get(*k) != Some(*v))
            .map(|(k, v)| format!("{k}: {v} in this run, {} there", b.get(k).unwrap_or(&serde_json::Value::Null)))
            .collect()
    }
}

/// The recording file of an episode in `--record-dir`: `gsnav_<scene>_<episode>.mcap`, with
/// every character of the ids that is not alphanumeric, `-` or `.` written as `_`.
fn recording_name(scene_id: &str, episode_id: &str) -> String {
    let clean = |s: &str| s.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '.' { c } else { '_' }).collect::<String>();
    format!("gsnav_{}_{}.mcap", clean(scene_id), clean(episode_id))
}

/// [`fnv1a`] in hex: a content identity without a hashing dependency.
fn fnv1a_hex(bytes: &[u8]) -> String {
    format!("{:016x}", fnv1a(bytes))
}

/// The agent an episode ran with: its actions and the step limit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentSetup {
    pub forward_step_m: f32,
    pub turn_deg: f32,
    pub tilt_deg: f32,
    pub max_steps: u32,
}

impl std::fmt::Display for AgentSetup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "forward {} m / turn {} deg / look {} deg, {} steps", self.forward_step_m, self.turn_deg, self.tilt_deg, self.max_steps)
    }
}

/// A dataset scene: the procedural house its id names (seed and scene) and its goals as the
/// dataset gives them (shared by `gsnav eval` and `gsnav run --episodes`).
pub fn dataset_house(
    dataset: &gsnav_sim::dataset::ObjectNavDataset,
    scene_id: &str,
    agent: gsnav_sim::AgentConfig,
) -> Result<(u64, Arc<gsnav_sim::Scene>, SceneGoals)> {
    let (size, seed) = house_from_scene_id(scene_id).with_context(|| format!("scene '{scene_id}' is not a gsnav house (gsnav eval runs procedural houses)"))?;
    let scene = Arc::new(generate_sized_house(seed, size)?);
    // The goals need the navigable grid only: a tiny sensor is enough.
    let env = Env::new(scene.clone(), agent, SensorConfig { width: 8, height: 6, ..SensorConfig::default() })?;
    let goals = SceneGoals::from_dataset(&env, dataset, scene_id);
    Ok((seed, scene, goals))
}

/// The random planner's seed for an episode (FNV-1a of its id), shared with `gsnav run
/// --episodes` so a rerun makes the same choices.
pub fn episode_seed(episode_id: &str) -> u64 {
    fnv1a(episode_id.as_bytes())
}

/// FNV-1a (64-bit) of `bytes`: the episodes' seeds and the setups' content identities.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |a, b| (a ^ u64::from(*b)).wrapping_mul(0x100_0000_01b3))
}

pub fn parse_size(s: &str) -> Result<(u32, u32)> {
    s.split_once('x')
        .and_then(|(a, b)| Some((a.parse::<u32>().ok()?, b.parse::<u32>().ok()?)))
        .filter(|(w, h)| (16..=4096).contains(w) && (16..=4096).contains(h))
        .with_context(|| format!("--size must look like 320x240 (16x16 to 4096x4096), got '{s}'"))
}

fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let (i, n) = s
        .split_once('/')
        .and_then(|(a, b)| Some((a.parse::<usize>().ok()?, b.parse::<usize>().ok()?)))
        .with_context(|| format!("--shard must look like 0/4, got '{s}'"))?;
    anyhow::ensure!(n > 0 && i < n, "--shard {s}: need 0 <= i < n");
    Ok((i, n))
}

/// The markdown table of a set of rows (`gsnav_sim::metrics`' summary).
pub fn table(rows: &[EvalRow]) -> String {
    let results: Vec<EpisodeResult> = rows.iter().map(EvalRow::to_result).collect();
    summarize(&results).markdown_table()
}

impl EvalRow {
    /// The row as the simulator's episode result (for its summaries).
    pub fn to_result(&self) -> EpisodeResult {
        EpisodeResult {
            episode_id: self.episode_id.clone(),
            scene_id: self.scene_id.clone(),
            object_category: self.category.clone(),
            called_stop: self.called_stop,
            steps: self.steps,
            start_distance_m: self.start_distance_m,
            path_length_m: self.path_length_m,
            distance_to_goal_m: self.distance_to_goal,
            success: self.success,
            spl: self.spl,
            soft_spl: self.soft_spl,
        }
    }
}

pub fn run(args: &EvalArgs) -> Result<()> {
    // The outputs first: distinct files in writable folders, and --out locked against a second
    // gsnav writing it (existing contents are prepare_out's to judge).
    crate::io::check_outputs(&[("--out", Some(&args.out)), ("--decisions", args.decisions.as_deref())], true)?;
    if let Some(dir) = &args.record_dir {
        crate::io::check_output_dir("--record-dir", dir, "gsnav_", args.overwrite || args.resume)?;
    }
    let _lock = crate::io::lock_output("--out", &args.out)?;
    let (w, h) = parse_size(&args.size)?;
    let (shard, shards) = parse_shard(&args.shard)?;
    let (mut config, agent) = args.nav.navigator_config()?;
    args.nav.check_endpoints()?;
    // Nothing here looks at the images: keep only what the planner needs.
    config.keep_images = false;
    let dataset = read_dataset(&args.episodes)?;
    let mut records: Vec<_> = dataset.episodes.iter().enumerate().filter(|(i, _)| i % shards == shard).map(|(_, e)| e).collect();
    if !args.only.is_empty() {
        records.retain(|r| args.only.contains(&r.episode_id));
    }
    if let Some(n) = args.limit {
        records.truncate(n);
    }
    if records.is_empty() {
        let mut why = vec![format!("{} episodes in the file", dataset.episodes.len()), format!("shard {}", args.shard)];
        if !args.only.is_empty() {
            why.push(format!("--only {} (no such episode id in the shard)", args.only.join(",")));
        }
        if let Some(n) = args.limit {
            why.push(format!("--limit {n}"));
        }
        anyhow::bail!("no episodes of {} to run: {}", args.episodes.display(), why.join(", "));
    }
    // Scenes: houses rebuilt from their scene ids, with their goals.
    let mut scenes: HashMap<String, (Arc<gsnav_sim::Scene>, SceneGoals)> = HashMap::new();
    for r in &records {
        if scenes.contains_key(&r.scene_id) {
            continue;
        }
        let (_, scene, goals) = dataset_house(&dataset, &r.scene_id, agent)?;
        scenes.insert(r.scene_id.clone(), (scene, goals));
    }
    let planner_label = match args.nav.planner {
        crate::episode::PlannerKind::Vlm => format!("vlm:{}", args.nav.vlm_preset),
        crate::episode::PlannerKind::Replay => anyhow::bail!("gsnav eval replays no recordings (one recording is one episode: use gsnav run --planner replay)"),
        p => format!("{p:?}").to_lowercase(),
    };
    let ablation = args.nav.ablation_label();
    let setup = AgentSetup { forward_step_m: agent.forward_step_m, turn_deg: agent.turn_deg, tilt_deg: agent.tilt_deg, max_steps: args.max_steps };
    // The agent's actions too: a config file copied from configs/paper.toml keeps `preset =
    // "paper"` (forward 0.2 m), which changes SR at a step limit more than most options do.
    eprintln!(
        "{} episodes (shard {}), planner {planner_label}, ablation {ablation}, detector errors {:?}, agent {setup}, {w}x{h}, {} at once -> {}",
        records.len(),
        args.shard,
        args.nav.detector_errors,
        args.jobs,
        args.out.display()
    );
    let (planner_desc, verifier_desc, detector_desc) = args.nav.setup_labels()?;
    let dataset_bytes = std::fs::read(&args.episodes).with_context(|| format!("cannot read {}", args.episodes.display()))?;
    let eval_setup = EvalSetup {
        dataset: args.episodes.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
        dataset_fnv1a: fnv1a_hex(&dataset_bytes),
        max_steps: args.max_steps,
        agent: setup.to_string(),
        size: format!("{w}x{h}"),
        planner: planner_desc,
        verifier: verifier_desc,
        detector: detector_desc,
        config_fnv1a: fnv1a_hex(toml::to_string(&config)?.as_bytes()),
        ablation: ablation.clone(),
    };
    let config_toml = toml::to_string(&config)?;
    let kept = prepare_out(args, &eval_setup, &records)?;
    let kept_count = kept.len();
    if !kept.is_empty() {
        let done: std::collections::HashSet<(&str, &str)> = kept.iter().map(|r| (r.scene_id.as_str(), r.episode_id.as_str())).collect();
        records.retain(|r| !done.contains(&(r.scene_id.as_str(), r.episode_id.as_str())));
        eprintln!("--resume: {} results kept from {}, {} episodes left to run", kept.len(), args.out.display(), records.len());
    }
    let out = std::fs::OpenOptions::new().create(true).append(true).open(&args.out).with_context(|| format!("cannot open {}", args.out.display()))?;
    let out = Mutex::new(std::io::BufWriter::new(out));
    let decisions = match &args.decisions {
        Some(p) => Some(Mutex::new(std::io::BufWriter::new(
            std::fs::OpenOptions::new().create(true).append(true).open(p).with_context(|| format!("cannot open {}", p.display()))?,
        ))),
        None => None,
    };
    // The first episode whose planner gave no answer (without --allow-fallback).
    let stopped: Mutex<Option<String>> = Mutex::new(None);
    // Lines that could not be written (a full disk): the run goes on and fails at the end.
    let write_failures: Mutex<Vec<String>> = Mutex::new(Vec::new());
    let rows = Mutex::new(kept);
    let bar = ProgressBar::new(records.len() as u64);
    bar.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} episodes, {elapsed} (eta {eta}) {msg}").unwrap_or_else(|_| ProgressStyle::default_bar()));
    let pool = rayon::ThreadPoolBuilder::new().num_threads(args.jobs.max(1)).build()?;
    pool.install(|| {
        records.par_iter().for_each(|rec| {
            // After a planner that gave no answer (no --allow-fallback) no episode starts: each
            // would fail the same way, and --resume runs them later.
            if stopped.lock().is_ok_and(|s| s.is_some()) {
                return;
            }
            let t = std::time::Instant::now();
            let ep = Episode::from_record(rec);
            let run = || -> Result<Ran> {
                let (scene, goals) = &scenes[&rec.scene_id];
                let categories: HashMap<u32, String> = scene.instances.iter().map(|i| (i.id, i.category.clone())).collect();
                let mut env = Env::new(scene.clone(), agent, SensorConfig { width: w, height: h, ..SensorConfig::default() })?;
                let seed = episode_seed(&rec.episode_id);
                let nav = args.nav.navigator(config.clone(), &ep.object_category, seed, &categories, Some((&env.grid, goals)))?;
                // Every event is kept only when the decisions are written.
                let mut events: Vec<NavEvent> = Vec::new();
                let mut recorder = match &args.record_dir {
                    Some(dir) => {
                        let path = dir.join(recording_name(&rec.scene_id, &rec.episode_id));
                        let meta = gsnav_recordings::RecordMeta {
                            gsnav_version: env!("CARGO_PKG_VERSION").into(),
                            scene_id: rec.scene_id.clone(),
                            episode_id: rec.episode_id.clone(),
                            target: ep.object_category.clone(),
                            planner: eval_setup.planner.clone(),
                            detector: eval_setup.detector.clone(),
                            config_toml: config_toml.clone(),
                            images: gsnav_recordings::ImageMode::None,
                            ..gsnav_recordings::RecordMeta::default()
                        };
                        Some(gsnav_recordings::Recorder::create(&path, meta)?)
                    }
                    None => None,
                };
                let mut sinks: Vec<&mut dyn gsnav_core::navigator::EventSink> = Vec::new();
                if decisions.is_some() {
                    sinks.push(&mut events);
                }
                if let Some(r) = &mut recorder {
                    sinks.push(r);
                }
                let pending = crate::fidelity::PendingViews::default();
                let mut pending_sink = &pending;
                let mut meter = args
                    .fpv_fidelity
                    .then(|| crate::fidelity::FidelityMeter::new(scene.clone(), SensorConfig { width: w, height: h, ..SensorConfig::default() }));
                if meter.is_some() {
                    sinks.push(&mut pending_sink);
                }
                let mut meter_error = None;
                let r = run_episode(&mut env, goals, &ep, nav, args.max_steps, args.nav.allow_fallback, &mut gsnav_core::navigator::Tee(sinks), |nav, _| {
                    if let Some(m) = &mut meter
                        && let Err(e) = m.measure(nav, &pending)
                    {
                        meter_error.get_or_insert(e);
                    }
                });
                if let Some(e) = meter_error {
                    return Err(e.context("measuring FPV fidelity"));
                }
                if let Some(rec) = recorder {
                    rec.finish()?;
                }
                let r = r?;
                let counts = r.log.counts;
                let decision_lines = if decisions.is_some() {
                    decision_rows(&ep, &planner_label, &events, r.navigator.history_xz_m(), config.prior, &env, goals)
                        .iter()
                        .filter_map(|d| serde_json::to_string(d).ok())
                        .collect()
                } else {
                    Vec::new()
                };
                Ok((r.result, counts, r.diagnostics, decision_lines, meter.and_then(|m| m.summary())))
            };
            let write_lines = |file: &Mutex<std::io::BufWriter<std::fs::File>>, path: &std::path::Path, lines: &[String]| {
                let written = file.lock().map_err(|_| std::io::Error::other("a writer panicked")).and_then(|mut f| {
                    for line in lines {
                        writeln!(f, "{line}")?;
                    }
                    f.flush()
                });
                if let Err(e) = written
                    && let Ok(mut failures) = write_failures.lock()
                {
                    failures.push(format!("{}: episode {}: {e}", path.display(), rec.episode_id));
                }
            };
            let (result, counts, actions, fidelity, error) = match run() {
                Ok((r, c, a, decision_lines, fidelity)) => {
                    if let (Some(file), Some(path)) = (&decisions, &args.decisions) {
                        write_lines(file, path, &decision_lines);
                    }
                    (r, c, a, fidelity, None)
                }
                // An episode that could not run to the end is a failure that never left the
                // start (DTG = its start distance).
                Err(e) => {
                    if let Some(no) = e.downcast_ref::<crate::episode::NoPlannerAnswer>()
                        && let Ok(mut s) = stopped.lock()
                    {
                        s.get_or_insert_with(|| format!("episode {}: {no}", rec.episode_id));
                    }
                    let d = rec.info.geodesic_distance;
                    (
                        EpisodeResult::new(&rec.episode_id, &rec.scene_id, &rec.object_category, false, 0, d, 0.0, d),
                        EventCounts::default(),
                        EpisodeDiagnostics::default(),
                        None,
                        Some(gsnav_core::redact::redact_urls(&format!("{e:#}"))),
                    )
                }
            };
            let row = EvalRow {
                episode_id: result.episode_id,
                scene_id: result.scene_id,
                category: result.object_category,
                success: result.success,
                spl: result.spl,
                soft_spl: result.soft_spl,
                distance_to_goal: result.distance_to_goal_m,
                steps: result.steps,
                planner: planner_label.clone(),
                ablation: ablation.clone(),
                called_stop: result.called_stop,
                start_distance_m: result.start_distance_m,
                path_length_m: result.path_length_m,
                planning_steps: counts.planning_steps,
                verifications: counts.verifications,
                verifications_confirmed: counts.verifications_confirmed,
                planner_failures: counts.planner_failures,
                detector_failures: counts.detector_failures,
                forward_steps: actions.forward,
                turn_steps: actions.turn,
                look_steps: actions.look,
                active_perception_turns: counts.active_perception_turns,
                look_around_turns: counts.look_around_turns,
                path_turns: counts.path_turns,
                idle_turns: counts.idle_turns,
                first_confirmed_step: counts.first_confirmed_step,
                first_visible_step: actions.first_visible_step,
                visible_steps: actions.visible_steps,
                rejected_true_targets: actions.rejected_true_targets,
                sightings: actions.sightings,
                true_sightings: actions.true_sightings,
                context_sightings: counts.context_sightings,
                fpvs: counts.fpvs,
                fpv_gazes_in_view: counts.fpv_gazes_in_view,
                wall_ms: t.elapsed().as_secs_f64() * 1e3,
                agent: Some(setup),
                fallback_decisions: counts.fallback_decisions,
                recording: args.record_dir.as_ref().map(|_| recording_name(&rec.scene_id, &rec.episode_id)),
                fpv_fidelity: fidelity,
                setup: Some(eval_setup.clone()),
                error,
            };
            // A line per finished episode, flushed at once: nothing is lost if the run stops.
            match serde_json::to_string(&row) {
                Ok(line) => write_lines(&out, &args.out, &[line]),
                Err(e) => {
                    if let Ok(mut failures) = write_failures.lock() {
                        failures.push(format!("episode {}: {e}", rec.episode_id));
                    }
                }
            }
            if let Ok(mut rows) = rows.lock() {
                rows.push(row);
                let ok = rows.iter().filter(|r| r.success).count();
                bar.set_message(format!("SR {:.1} %", 100.0 * ok as f64 / rows.len() as f64));
            }
            bar.inc(1);
        });
    });
    bar.finish_and_clear();
    let mut rows = rows.into_inner().map_err(|_| anyhow::anyhow!("a worker panicked"))?;
    rows.sort_by(|a, b| a.episode_id.cmp(&b.episode_id));
    let errors = rows.iter().filter(|r| r.error.is_some()).count();
    if errors > 0 {
        eprintln!("{errors} episode(s) ended in an error (counted as failures; see the \"error\" field in {})", args.out.display());
    }
    println!("planner {planner_label}, ablation {ablation}\n");
    print!("{}", table(&rows));
    let fallbacks: usize = rows.iter().map(|r| r.fallback_decisions).sum();
    let decisions: usize = rows.iter().map(|r| r.planning_steps).sum();
    if fallbacks > 0 {
        println!(
            "\nthe planner made {} of {decisions} decisions; {fallbacks} fell back to the nearest (or first) frontier (--allow-fallback)",
            decisions - fallbacks
        );
    }
    let failures = write_failures.into_inner().map_err(|_| anyhow::anyhow!("a writer panicked"))?;
    if let Some(first) = failures.first() {
        anyhow::bail!("{} result line(s) could not be written (the table above has them all); the first: {first}", failures.len());
    }
    if let Some(why) = stopped.into_inner().map_err(|_| anyhow::anyhow!("a worker panicked"))? {
        let not_run = records.len().saturating_sub(rows.len().saturating_sub(kept_count));
        anyhow::bail!("{why}; {not_run} episode(s) not run (gsnav eval --resume runs them and the failed one)");
    }
    Ok(())
}

/// What to do with an existing `--out`: nothing there (or empty) starts afresh; with results it
/// is an error unless `--overwrite` (truncate it and `--decisions`) or `--resume` (keep its rows
/// of this setup that did not end in an error, rewriting the file with only those).
fn prepare_out(args: &EvalArgs, setup: &EvalSetup, records: &[&gsnav_sim::dataset::EpisodeRecord]) -> Result<Vec<EvalRow>> {
    let existing = match std::fs::metadata(&args.out) {
        Ok(m) if m.len() > 0 => read_rows(&args.out)?,
        _ => Vec::new(),
    };
    if existing.is_empty() || args.overwrite {
        // --decisions is a file of its own: it is not truncated unless --overwrite says so.
        if let Some(p) = &args.decisions {
            crate::io::check_output("--decisions", p, args.overwrite)?;
        }
        std::fs::File::create(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
        if let Some(p) = &args.decisions {
            std::fs::File::create(p).with_context(|| format!("cannot create {}", p.display()))?;
        }
        return Ok(Vec::new());
    }
    if !args.resume {
        anyhow::bail!(
            "{} already holds {} results: pass --resume to keep them and run the episodes it lacks, or --overwrite to replace it",
            args.out.display(),
            existing.len()
        );
    }
    let wanted: std::collections::HashSet<(&str, &str)> = records.iter().map(|r| (r.scene_id.as_str(), r.episode_id.as_str())).collect();
    let mut seen = std::collections::HashSet::new();
    for r in &existing {
        let Some(theirs) = &r.setup else {
            anyhow::bail!(
                "--resume: {} holds rows written before gsnav recorded each row's setup (episode {}): start afresh with --overwrite, or write to a new --out",
                args.out.display(),
                r.episode_id
            );
        };
        let diff = setup.differences(theirs);
        anyhow::ensure!(diff.is_empty(), "--resume: {} episode {} was run with another setup: {}", args.out.display(), r.episode_id, diff.join("; "));
        anyhow::ensure!(
            seen.insert((r.scene_id.as_str(), r.episode_id.as_str())),
            "--resume: episode {} of {} appears twice in {}",
            r.episode_id,
            r.scene_id,
            args.out.display()
        );
        anyhow::ensure!(
            wanted.contains(&(r.scene_id.as_str(), r.episode_id.as_str())),
            "--resume: {} holds episode {} of {}, which this run (dataset, --shard, --only, --limit) does not have",
            args.out.display(),
            r.episode_id,
            r.scene_id
        );
    }
    let kept: Vec<EvalRow> = existing.into_iter().filter(|r| r.error.is_none()).collect();
    let mut text = String::new();
    for r in &kept {
        text.push_str(&serde_json::to_string(r)?);
        text.push('\n');
    }
    let tmp = args.out.with_extension("resume.tmp");
    std::fs::write(&tmp, text).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, &args.out).with_context(|| format!("cannot replace {}", args.out.display()))?;
    Ok(kept)
}

#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// Shard results (JSON lines from `gsnav eval --out`).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Merged JSON lines (sorted by setup, scene and episode id; an episode twice is an error).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace --out if it exists.
    #[arg(long)]
    pub overwrite: bool,
}

/// The rows of a `gsnav eval --out` file (blank lines skipped; a bad line is an error naming
/// the file and line).
pub fn read_rows(path: &std::path::Path) -> Result<Vec<EvalRow>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        rows.push(serde_json::from_str(line).with_context(|| format!("{}:{}: not an eval result line", path.display(), i + 1))?);
    }
    Ok(rows)
}

/// Sort key of a merged row: the setup, the scene, then the episode id in numeric order where
/// it is a number ("2" before "10").
fn merge_key(r: &EvalRow) -> (&str, &str, String, &str, Option<u64>, &str) {
    (&r.planner, &r.ablation, setup_key(r), &r.scene_id, r.episode_id.parse().ok(), &r.episode_id)
}

/// A row's recorded setup as one comparable string ("" for rows written before setups).
fn setup_key(r: &EvalRow) -> String {
    r.setup.as_ref().and_then(|s| serde_json::to_string(s).ok()).unwrap_or_default()
}

pub fn merge(args: &MergeArgs) -> Result<()> {
    if let Some(out) = &args.out {
        // --out may not be one of the inputs, and is not replaced without --overwrite.
        for p in &args.inputs {
            anyhow::ensure!(!crate::io::same_file(out, p), "--out {} is one of the inputs", out.display());
        }
        crate::io::check_output("--out", out, args.overwrite)?;
    }
    let mut rows: Vec<EvalRow> = Vec::new();
    for p in &args.inputs {
        let r = read_rows(p)?;
        anyhow::ensure!(!r.is_empty(), "{} holds no eval result lines", p.display());
        rows.extend(r);
    }
    rows.sort_by(|a, b| merge_key(a).cmp(&merge_key(b)));
    // An episode is its scene and id (gsnav datasets number their episodes from 0 each).
    for pair in rows.windows(2) {
        anyhow::ensure!(
            merge_key(&pair[0]) != merge_key(&pair[1]),
            "episode {} of {} ({}, {}) appears twice",
            pair[0].episode_id,
            pair[0].scene_id,
            pair[0].planner,
            pair[0].ablation
        );
    }
    if let Some(p) = &args.out {
        let mut f = std::io::BufWriter::new(std::fs::File::create(p).with_context(|| format!("cannot create {}", p.display()))?);
        for r in &rows {
            writeln!(f, "{}", serde_json::to_string(r)?).with_context(|| format!("cannot write {}", p.display()))?;
        }
        f.flush().with_context(|| format!("cannot write {}", p.display()))?;
    }
    // One table per setup: rows of one planner and ablation run with different step limits,
    // sensors or datasets are not pooled.
    let mut by_setup: BTreeMap<(String, String, String), Vec<EvalRow>> = BTreeMap::new();
    for r in rows {
        by_setup.entry((r.planner.clone(), r.ablation.clone(), setup_key(&r))).or_default().push(r);
    }
    for ((planner, ablation, _), rs) in &by_setup {
        let detail = rs[0].setup.as_ref().map_or_else(String::new, |s| format!(", {} steps, {}, {}, detector {}", s.max_steps, s.size, s.dataset, s.detector));
        println!("planner {planner}, ablation {ablation}{detail}\n");
        println!("{}", table(rs));
        let (fallbacks, decisions): (usize, usize) = rs.iter().map(|r| (r.fallback_decisions, r.planning_steps)).fold((0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        if fallbacks > 0 {
            println!(
                "the planner made {} of {decisions} decisions; {fallbacks} fell back to the nearest (or first) frontier (--allow-fallback)\n",
                decisions - fallbacks
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    /// The flags of `gsnav eval`, as the tests type them.
    #[derive(Parser)]
    struct EvalCli {
        #[command(flatten)]
        a: EvalArgs,
    }

    /// `per_house` episodes of house 2 written to `data` (`gsnav sim episodes`).
    fn write_dataset(data: &std::path::Path, per_house: usize) {
        #[derive(Parser)]
        struct EpisodesCli {
            #[command(flatten)]
            a: crate::sim_cli::EpisodesArgs,
        }
        let n = per_house.to_string();
        crate::sim_cli::episodes(
            &EpisodesCli::parse_from(["t", "--houses", "1", "--first-house", "2", "--per-house", &n, "--overwrite", "--out", data.to_str().unwrap()]).a,
        )
        .unwrap();
    }
    use clap::Parser;
    use gsnav_sim::episodes::{EpisodeConfig, sample_episodes};

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        nav: NavArgs,
    }

    /// House 1's chair episode (sampler seed 0) run with the default options for at most
    /// `max_steps`: the config, simulator, goals, episode and the finished run.
    /// An episode run with every event it sent.
    struct Ran {
        run: crate::episode::EpisodeRun,
        events: Vec<NavEvent>,
    }

    impl std::ops::Deref for Ran {
        type Target = crate::episode::EpisodeRun;
        fn deref(&self) -> &Self::Target {
            &self.run
        }
    }

    fn house_1_chair(max_steps: u32) -> (gsnav_core::navigator::NavigatorConfig, Env, SceneGoals, Episode, Ran) {
        house_1_chair_with(&[], max_steps)
    }

    /// [`house_1_chair`] with more command-line options.
    fn house_1_chair_with(options: &[&str], max_steps: u32) -> (gsnav_core::navigator::NavigatorConfig, Env, SceneGoals, Episode, Ran) {
        house_1_chair_configured(options, max_steps, |_| {})
    }

    /// [`house_1_chair_with`], the navigator config changed by `change` first.
    fn house_1_chair_configured(
        options: &[&str],
        max_steps: u32,
        change: impl FnOnce(&mut gsnav_core::navigator::NavigatorConfig),
    ) -> (gsnav_core::navigator::NavigatorConfig, Env, SceneGoals, Episode, Ran) {
        let cli = Cli::parse_from(std::iter::once("test").chain(options.iter().copied()));
        let (mut config, agent) = cli.nav.navigator_config().unwrap();
        change(&mut config);
        let (mut env, goals, episode, categories) = crate::episode::house_1_chair(agent);
        let nav = cli.nav.navigator(config.clone(), "chair", 0, &categories, Some((&env.grid, &goals))).unwrap();
        let mut events = Vec::new();
        let run = run_episode(&mut env, &goals, &episode, nav, max_steps, cli.nav.allow_fallback, &mut events, |_, _| {}).unwrap();
        (config, env, goals, episode, Ran { run, events })
    }

    /// `--decisions` on a real episode (house 1, chair, the prior planner): the oracle is the
    /// frontier of least path + geodesic, the logged prior scores are the planner's own, and
    /// the ground truth is in the simulator's frame: at the first decision (the agent has only
    /// turned) the agent's geodesic distance is the episode's, and no frontier's path plus
    /// geodesic undercuts the agent's own geodesic (the triangle inequality) by more than the
    /// map's slack. A frame or axis mix-up between navigator and simulator breaks both.
    #[test]
    fn decisions_carry_the_simulators_ground_truth() {
        let (config, env, goals, episode, run) = house_1_chair(60);
        let rows = decision_rows(&episode, "prior", &run.events, run.navigator.history_xz_m(), config.prior, &env, &goals);
        let planned: Vec<&gsnav_core::policy::PlannerAnswer> =
            run.events.iter().filter_map(|e| if let NavEvent::Planned { answer, .. } = e { Some(answer) } else { None }).collect();
        assert!(!rows.is_empty() && rows.len() == planned.len(), "{} rows, {} decisions", rows.len(), planned.len());
        let first = &rows[0];
        assert!((first.agent_to_goal_m.unwrap() - episode.geodesic_distance).abs() < 0.05, "{:?} vs {}", first.agent_to_goal_m, episode.geodesic_distance);
        for (row, answer) in rows.iter().zip(&planned) {
            assert!(!row.frontiers.is_empty());
            assert_eq!(row.chosen_frontier, answer.chosen_frontier);
            let costs: Vec<(usize, f32)> = row.frontiers.iter().filter_map(|f| f.oracle_cost_m.map(|c| (f.frontier_id, c))).collect();
            let best = costs.iter().min_by(|a, b| a.1.total_cmp(&b.1)).map(|c| c.0);
            assert_eq!(row.oracle_frontier, best);
            let agent_to_goal = row.agent_to_goal_m.unwrap();
            for f in &row.frontiers {
                let logged = answer.per_frontier.iter().find(|o| o.frontier_id == f.frontier_id).and_then(|o| o.score);
                assert_eq!(logged, Some(f.prior_score), "frontier {}", f.frontier_id);
                if let Some(c) = f.oracle_cost_m {
                    assert!(c >= agent_to_goal - 0.5, "frontier {} at {:?}: path + geodesic {c} < the agent's geodesic {agent_to_goal}", f.frontier_id, f.xz_m);
                }
            }
        }
    }

    /// `--planner oracle` on a real episode (house 1, chair): every decision takes the frontier
    /// that `--decisions` computes as the oracle's from the frontier views (the simulator's
    /// geodesic from each view's point plus its path), so the facts carry each frontier's own
    /// position; it finds the chair; and without the simulator's ground truth it is refused
    /// with a message that says why.
    #[test]
    fn the_oracle_planner_takes_the_ground_truth_frontier() {
        let (config, env, goals, episode, run) = house_1_chair_with(&["--planner", "oracle"], 150);
        let rows = decision_rows(&episode, "oracle", &run.events, run.navigator.history_xz_m(), config.prior, &env, &goals);
        assert!(!rows.is_empty(), "the oracle planned at least once");
        let planned: Vec<&gsnav_core::policy::PlannerAnswer> =
            run.events.iter().filter_map(|e| if let NavEvent::Planned { answer, .. } = e { Some(answer) } else { None }).collect();
        let mut compared = 0;
        for (row, answer) in rows.iter().zip(&planned) {
            for f in &row.frontiers {
                let score = answer.per_frontier.iter().find(|o| o.frontier_id == f.frontier_id).and_then(|o| o.score);
                let expected = f.oracle_cost_m.map(|c| -c);
                assert!(
                    score.zip(expected).is_some_and(|(a, b)| (a - b).abs() < 1e-3),
                    "step {} frontier {} at {:?}: the oracle scored {score:?}, the ground truth is {expected:?}",
                    row.step,
                    f.frontier_id,
                    f.xz_m
                );
            }
            if row.frontiers.len() > 1 && row.oracle_frontier.is_some() {
                assert_eq!(
                    row.chosen_frontier,
                    row.oracle_frontier,
                    "step {}: {:?}",
                    row.step,
                    row.frontiers.iter().map(|f| (f.frontier_id, f.oracle_cost_m)).collect::<Vec<_>>()
                );
                compared += 1;
            }
        }
        assert!(compared >= 1, "a decision between several frontiers: {rows:?}", rows = rows.iter().map(|r| r.frontiers.len()).collect::<Vec<_>>());
        assert!(run.result.success, "{:?}", run.result);
        let cli = Cli::parse_from(["test", "--planner", "oracle"]);
        let err = cli.nav.navigator(config, "chair", 0, &HashMap::new(), None).err().map(|e| format!("{e:#}")).unwrap_or_default();
        assert!(err.contains("ground truth"), "{err}");
    }

    /// `gsnav eval-merge` keys an episode by scene and id: shards of two datasets (whose ids
    /// both start at 0) merge, sorted numerically by id within a scene; the same episode twice
    /// is an error.
    #[test]
    fn merge_pairs_scene_and_episode_ids() {
        let row = |scene: u64, id: &str| -> EvalRow {
            serde_json::from_value(serde_json::json!({
                "episode_id": id, "scene_id": format!("gsnav/house_{scene:08}.house"), "category": "chair",
                "success": true, "spl": 0.5, "soft_spl": 0.5, "distance_to_goal": 0.5, "steps": 100, "planner": "prior",
                "ablation": "none", "called_stop": true, "start_distance_m": 5.0, "path_length_m": 6.0, "planning_steps": 3,
                "verifications": 1, "verifications_confirmed": 1, "planner_failures": 0, "wall_ms": 1.0
            }))
            .unwrap()
        };
        let dir = std::env::temp_dir().join(format!("gsnav-merge-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let write = |name: &str, rows: &[EvalRow]| {
            let p = dir.join(name);
            std::fs::write(&p, rows.iter().map(|r| serde_json::to_string(r).unwrap() + "\n").collect::<String>()).unwrap();
            p
        };
        let a = write("a.jsonl", &[row(2100, "10"), row(2100, "2"), row(2100, "0")]);
        let b = write("b.jsonl", &[row(2200, "0"), row(2200, "1")]);
        let out = dir.join("merged.jsonl");
        merge(&MergeArgs { inputs: vec![a.clone(), b], out: Some(out.clone()), overwrite: false }).unwrap();
        let merged: Vec<(String, String)> = read_rows(&out).unwrap().into_iter().map(|r| (r.scene_id[16..20].to_owned(), r.episode_id)).collect();
        let expected: Vec<(String, String)> =
            [("2100", "0"), ("2100", "2"), ("2100", "10"), ("2200", "0"), ("2200", "1")].iter().map(|(s, e)| ((*s).to_owned(), (*e).to_owned())).collect();
        assert_eq!(merged, expected);
        // An empty input is an error, not an empty table; --out is not replaced without
        // --overwrite and may not be an input.
        let empty = write("empty.jsonl", &[]);
        let err = format!("{:#}", merge(&MergeArgs { inputs: vec![a.clone(), empty], out: None, overwrite: false }).unwrap_err());
        assert!(err.contains("holds no eval result lines"), "{err}");
        let err = format!("{:#}", merge(&MergeArgs { inputs: vec![a.clone()], out: Some(out.clone()), overwrite: false }).unwrap_err());
        assert!(err.contains("--overwrite"), "{err}");
        let err = format!("{:#}", merge(&MergeArgs { inputs: vec![a.clone()], out: Some(a.clone()), overwrite: true }).unwrap_err());
        assert!(err.contains("is one of the inputs"), "{err}");
        // A full disk names the file it could not write.
        if std::path::Path::new("/dev/full").exists() {
            let full = std::path::PathBuf::from("/dev/full");
            let err = format!("{:#}", merge(&MergeArgs { inputs: vec![a.clone()], out: Some(full), overwrite: true }).unwrap_err());
            assert!(err.contains("cannot write /dev/full"), "{err}");
        }
        let err = format!("{:#}", merge(&MergeArgs { inputs: vec![a.clone(), a], out: None, overwrite: false }).unwrap_err());
        assert!(err.contains("episode 0 of gsnav/house_00002100.house") && err.contains("twice"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// The paper's two other ablations of Table 3 map onto the config: no re-verification
    /// actions (the verifier decides at its first view) and no planner CoT (the template
    /// without reasoning steps, which loads).
    #[test]
    fn the_verification_action_and_cot_ablations_set_their_config() {
        let (config, _) = Cli::parse_from(["t", "--ablation", "no-verification-actions", "--ablation", "no-cot"]).nav.navigator_config().unwrap();
        assert_eq!(config.verify.max_actions, 1);
        assert_eq!(config.planner_prompt, gsnav_core::policy::prompts::PLANNER_V3_NO_COT);
        let (full, _) = Cli::parse_from(["t"]).nav.navigator_config().unwrap();
        assert_eq!((full.verify.max_actions, full.planner_prompt.as_str()), (5, gsnav_core::policy::prompts::PLANNER_V3));
        config.validate().unwrap();
        gsnav_core::policy::prompts::PromptTemplate::load_named(
            &gsnav_core::policy::prompts::default_prompt_dir(),
            &config.planner_prompt,
            gsnav_core::policy::prompts::PromptKind::Planner,
        )
        .unwrap();
    }

    /// The paper's split: Gemini plans, GLM-4.5V verifies. `--verifier-vlm-preset` gives the
    /// verifier its own endpoint (its preset's model and URL, not the planner's overrides);
    /// without it the verifier shares the planner's endpoint with its own overrides on top; a
    /// missing key is found before any episode runs, naming the endpoint and the variable.
    #[test]
    fn the_verifier_can_have_its_own_vlm_endpoint() {
        use gsnav_core::policy::vlm::VlmPreset;
        let cli = Cli::parse_from([
            "t",
            "--planner",
            "vlm",
            "--vlm-preset",
            "gemini",
            "--vlm-model",
            "gemini-x",
            "--verifier",
            "vlm",
            "--verifier-vlm-preset",
            "glm-4.5v",
        ]);
        let (planner, verifier) = (cli.nav.vlm_config().unwrap(), cli.nav.verifier_vlm_config().unwrap());
        let glm = VlmPreset::from_name("glm-4.5v").unwrap().config();
        assert_eq!((planner.model.as_str(), planner.base_url.as_str()), ("gemini-x", VlmPreset::Gemini.config().base_url.as_str()));
        assert_eq!((verifier.model.as_str(), verifier.base_url.as_str()), (glm.model.as_str(), glm.base_url.as_str()));
        let cli = Cli::parse_from(["t", "--vlm-preset", "vllm", "--vlm-model", "Qwen/A", "--vlm-url", "http://gpu:8000/v1", "--verifier-vlm-model", "Qwen/B"]);
        let v = cli.nav.verifier_vlm_config().unwrap();
        assert_eq!((v.model.as_str(), v.base_url.as_str()), ("Qwen/B", "http://gpu:8000/v1"));
        let err = format!("{:#}", Cli::parse_from(["t", "--verifier-vlm-preset", "gpt-9"]).nav.verifier_vlm_config().unwrap_err());
        assert!(err.contains("--verifier-vlm-preset 'gpt-9'"), "{err}");
        if std::env::var_os("ZHIPUAI_API_KEY").is_none() {
            let cli = Cli::parse_from(["t", "--verifier", "vlm", "--verifier-vlm-preset", "glm-4.5v"]);
            let err = format!("{:#}", cli.nav.check_endpoints().unwrap_err());
            assert!(err.contains("the verifier's VLM endpoint") && err.contains("ZHIPUAI_API_KEY"), "{err}");
        }
        assert!(Cli::parse_from(["t"]).nav.check_endpoints().is_ok(), "the offline setup needs no endpoint");
        // The request limits: the defaults bound a dead endpoint to about a minute a decision,
        // the flags set both endpoints', and a timeout must be a positive number of seconds.
        let c = Cli::parse_from(["t"]).nav.vlm_config().unwrap();
        assert!(c.timeout.as_secs_f64() * f64::from(c.retry.max_attempts) + c.retry.max_delay.as_secs_f64() <= 75.0, "{c:?}");
        let cli = Cli::parse_from(["t", "--vlm-timeout-s", "5", "--vlm-attempts", "1", "--verifier", "vlm"]);
        for c in [cli.nav.vlm_config().unwrap(), cli.nav.verifier_vlm_config().unwrap()] {
            assert_eq!((c.timeout, c.retry.max_attempts), (std::time::Duration::from_secs(5), 1));
        }
        for bad in ["nan", "0", "-1", "inf", "601"] {
            assert!(Cli::try_parse_from(["t", "--vlm-timeout-s", bad]).is_err(), "{bad}");
        }
    }

    /// `--out` keeps what it holds: a second run into it is refused (naming `--resume` and
    /// `--overwrite`); `--resume` keeps its results and runs only the missing episodes and those
    /// that ended in an error; `--resume` refuses results of another setup; `--overwrite`
    /// starts afresh. A `null` distance to goal (infinity, which JSON cannot hold) reads back.
    #[test]
    fn eval_out_is_resumed_not_overwritten() {
        let dir = std::env::temp_dir().join(format!("gsnav-resume-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let data = dir.join("d.json.gz");
        let out = dir.join("r.jsonl");
        let _ = std::fs::remove_file(&out);
        write_dataset(&data, 3);
        let eval = |extra: &[&str]| {
            // The defaults of this test, unless `extra` gives its own.
            let mut args = vec!["t", "--episodes", data.to_str().unwrap(), "--jobs", "1", "--out", out.to_str().unwrap()];
            for (flag, value) in [("--max-steps", "3"), ("--size", "80x60")] {
                if !extra.contains(&flag) {
                    args.extend([flag, value]);
                }
            }
            run(&EvalCli::parse_from(args.iter().chain(extra)).a)
        };
        eval(&[]).unwrap();
        let first = read_rows(&out).unwrap();
        assert_eq!(first.len(), 3);
        let err = format!("{:#}", eval(&[]).unwrap_err());
        assert!(err.contains("already holds 3 results") && err.contains("--resume") && err.contains("--overwrite"), "{err}");
        assert_eq!(read_rows(&out).unwrap().len(), 3, "the refused run left the file as it was");
        // One result lost and one that ended in an error: --resume runs those two only.
        let mut rows = first.clone();
        rows.truncate(2);
        rows[1].error = Some("killed".into());
        rows[0].wall_ms = -1.0;
        std::fs::write(&out, rows.iter().map(|r| serde_json::to_string(r).unwrap() + "\n").collect::<String>()).unwrap();
        eval(&["--resume"]).unwrap();
        let resumed = read_rows(&out).unwrap();
        assert_eq!(resumed.len(), 3, "{resumed:?}");
        assert_eq!(resumed[0].wall_ms, -1.0, "the kept result is not run again");
        assert!(resumed.iter().all(|r| r.error.is_none()));
        let mut ids: Vec<&str> = resumed.iter().map(|r| r.episode_id.as_str()).collect();
        ids.sort_unstable();
        assert_eq!(ids, ["0", "1", "2"]);
        // --resume refuses rows of another setup, naming what differs.
        for (extra, field) in [
            (&["--planner", "random"][..], "planner: \"random\" in this run, \"prior\" there"),
            (&["--max-steps", "4"][..], "max_steps"),
            (&["--size", "96x72"][..], "size"),
            (&["--detector-errors", "noisy"][..], "detector"),
            (&["--ablation", "no-gaze-point"][..], "ablation"),
        ] {
            let args: Vec<&str> = std::iter::once("--resume").chain(extra.iter().copied()).collect();
            let err = format!("{:#}", eval(&args).unwrap_err());
            assert!(err.contains("another setup") && err.contains(field), "{extra:?}: {err}");
        }
        let config = dir.join("c.toml");
        std::fs::write(&config, "[navigator]\nstall_steps = 24\n").unwrap();
        let err = format!("{:#}", eval(&["--resume", "--config", config.to_str().unwrap()]).unwrap_err());
        assert!(err.contains("config_fnv1a"), "{err}");
        // A duplicated row, and a row of an episode this run does not have.
        let text = std::fs::read_to_string(&out).unwrap();
        std::fs::write(&out, format!("{text}{}", text.lines().next().unwrap()) + "\n").unwrap();
        assert!(format!("{:#}", eval(&["--resume"]).unwrap_err()).contains("appears twice"));
        std::fs::write(&out, &text).unwrap();
        assert!(format!("{:#}", eval(&["--resume", "--only", "0"]).unwrap_err()).contains("does not have"));
        // --decisions is not truncated without --overwrite, and may not be --out itself.
        let decisions = dir.join("dec.jsonl");
        std::fs::write(&decisions, "keep\n").unwrap();
        let fresh = dir.join("fresh.jsonl");
        let run_to = |o: &std::path::Path, extra: &[&str]| {
            let args =
                ["t", "--episodes", data.to_str().unwrap(), "--max-steps", "3", "--size", "80x60", "--jobs", "1", "--limit", "1", "--out", o.to_str().unwrap()];
            run(&EvalCli::parse_from(args.iter().chain(extra)).a)
        };
        let err = format!("{:#}", run_to(&fresh, &["--decisions", decisions.to_str().unwrap()]).unwrap_err());
        assert!(err.contains("--decisions") && err.contains("--overwrite"), "{err}");
        assert_eq!(std::fs::read_to_string(&decisions).unwrap(), "keep\n");
        let same = format!("{}/./fresh.jsonl", dir.display());
        assert!(format!("{:#}", run_to(&fresh, &["--decisions", &same]).unwrap_err()).contains("same file"));
        // A second gsnav writing the same --out is refused while the first holds it.
        let held = crate::io::lock_output("--out", &fresh).unwrap();
        assert!(format!("{:#}", run_to(&fresh, &[]).unwrap_err()).contains("another gsnav"));
        drop(held);
        eval(&["--overwrite"]).unwrap();
        let again = read_rows(&out).unwrap();
        assert_eq!(again.len(), 3);
        assert!(again.iter().all(|r| r.wall_ms >= 0.0), "overwritten");
        // Infinity is written as null and read back as infinity.
        let mut far = again[0].clone();
        far.distance_to_goal = f32::INFINITY;
        let line = serde_json::to_string(&far).unwrap();
        assert!(line.contains("\"distance_to_goal\":null"), "{line}");
        std::fs::write(&out, line + "\n").unwrap();
        assert_eq!(read_rows(&out).unwrap()[0].distance_to_goal, f32::INFINITY);
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Episodes a dataset gets wrong end in an error that names the fault before any step:
    /// a category the scene has no object of (there is nothing to find and no distance to
    /// score) and a zero start rotation (no heading).
    #[test]
    fn bad_episodes_are_refused_with_the_reason() {
        let cli = Cli::parse_from(["test"]);
        let (config, agent) = cli.nav.navigator_config().unwrap();
        let scene = Arc::new(generate_sized_house(1, gsnav_sim::house::HouseSize::default()).unwrap());
        let mut env = Env::new(scene.clone(), agent, SensorConfig { width: 32, height: 24, ..SensorConfig::default() }).unwrap();
        let ecfg = EpisodeConfig { categories: vec!["chair".into()], ..EpisodeConfig::default() };
        let goals = SceneGoals::compute(&env, &ecfg);
        let good = sample_episodes(&env, &goals, 1, 0, &ecfg).into_iter().next().unwrap();
        let categories: HashMap<u32, String> = scene.instances.iter().map(|i| (i.id, i.category.clone())).collect();
        let mut run = |episode: &Episode| {
            let nav = cli.nav.navigator(config.clone(), &episode.object_category, 0, &categories, Some((&env.grid, &goals))).unwrap();
            run_episode(&mut env, &goals, episode, nav, 5, false, &mut gsnav_core::navigator::NullSink, |_, _| {})
                .map(|r| r.result.steps)
                .map_err(|e| format!("{e:#}"))
        };
        assert_eq!(run(&good), Ok(5));
        let spoon = Episode { object_category: "spoon".into(), ..good.clone() };
        let err = run(&spoon).unwrap_err();
        assert!(err.contains("no goal object of category 'spoon'") && err.contains("known: chair"), "{err}");
        let no_heading = Episode { start_rotation: [0.0; 4], ..good.clone() };
        let err = run(&no_heading).unwrap_err();
        assert!(err.contains("start heading") && err.contains("not finite"), "{err}");
    }

    /// `verify.map_opacity_threshold` and `verify.map_last_min_window_share`: on house 1's
    /// chair route at 640x480 (the default prior) the map verifier leaves the true chair at
    /// its first sighting, far off through a doorway, where the map holds a few faint new
    /// splats of it; counting labels from opacity 0.25 and judging at the last action from 4 %
    /// of the window, the same cycle confirms it.
    #[test]
    fn a_faint_far_target_is_confirmed_with_the_map_verifiers_options() {
        let verified = |run: &Ran| -> Vec<(u32, Option<u32>, bool, usize)> {
            run.events
                .iter()
                .filter_map(|e| {
                    if let NavEvent::Verified { step, detection, verification, .. } = e {
                        Some((*step, detection.instance_id, verification.confirmed, verification.steps.len()))
                    } else {
                        None
                    }
                })
                .collect()
        };
        let (_, _, _, _, default) = house_1_chair_configured(&[], 150, |_| {});
        let first_seen = default.diagnostics.first_visible_step.unwrap();
        let first = verified(&default)[0];
        assert!(
            first.0 == first_seen && first.1 == Some(28) && !first.2 && first.3 == 1,
            "the chair is left at its first sighting (step {first_seen}) at once: {first:?}"
        );
        let (_, _, _, _, options) = house_1_chair_configured(&[], 150, |c| {
            c.verify.map_opacity_threshold = 0.25;
            c.verify.map_last_min_window_share = 0.04;
        });
        let first = verified(&options)[0];
        assert!(first.0 == first_seen && first.1 == Some(28) && first.2 && first.3 == 5, "the same cycle confirms it at its fifth action: {first:?}");
        assert_eq!(options.diagnostics.rejected_true_targets, 0, "{:?}", verified(&options));
        assert!(options.result.success && options.result.steps < default.result.steps, "{:?} against {:?}", options.result, default.result);
    }

    /// The per-episode diagnostics agree with the episode and with each other on a real run
    /// (house 1, chair, perfect detector): the actions add up to the steps, forward steps bound
    /// the path, and the target is confirmed no earlier than the simulator first showed
    /// enough of it (both in the navigator's step numbers; with a perfect detector the
    /// confirmation comes at the first such view or later).
    #[test]
    fn episode_diagnostics_agree_with_the_simulator() {
        // The route the checks were written on: the prior with the 15 m^2 unexplored-area cap
        // it had before 3650-3699. With the default 30 (an 84-step route) re-verification
        // leaves chair 28 at its first sighting (step 30), far off through a doorway: the map
        // holds a few faint new splats of it, 20 chair-labelled pixels in the 160x120 view, 3
        // of them at the verifier's 0.5 opacity or more, and the window reads as wall. That is
        // the verifier's business, not the diagnostics' (docs/evaluation.md, 3700-3799).
        let (_, _, _, _, run) = house_1_chair_configured(&[], 150, |c| c.prior.unknown_area_cap_m2 = 15.0);
        assert!(run.result.success, "the default episode succeeds: {:?}", run.result);
        let d = run.diagnostics;
        assert_eq!(d.forward + d.turn + d.look + 1, run.result.steps, "{d:?}");
        assert!(run.result.path_length_m <= 0.25 * d.forward as f32 + 1e-3 && run.result.path_length_m > 0.0);
        let counts = run.log.counts;
        let (visible, confirmed) = (d.first_visible_step.unwrap(), counts.first_confirmed_step.unwrap());
        assert!(visible <= confirmed && confirmed <= run.result.steps, "visible {visible}, confirmed {confirmed}");
        assert!(d.visible_steps >= 1 && d.visible_steps <= run.result.steps);
        assert!(counts.active_perception_turns <= d.turn as usize);
        // Every step's action is an event with its cause: the turns by cause add up to the
        // simulator's turns, looking around never turns more than active perception queued,
        // and the episode starts by looking around and ends with STOP at the chair.
        assert_eq!(counts.look_around_turns + counts.path_turns + counts.idle_turns, d.turn as usize, "{counts:?}");
        assert!(counts.look_around_turns >= 1 && counts.look_around_turns <= counts.active_perception_turns, "{counts:?}");
        assert!(counts.path_turns >= 1, "{counts:?}");
        let actions = run.log.actions.clone();
        assert_eq!(actions.chars().count(), run.result.steps as usize, "{actions}");
        assert_eq!(actions.matches('F').count(), d.forward as usize, "{actions}");
        assert_eq!(actions.matches(['l', 'r']).count(), counts.look_around_turns, "{actions}");
        assert!(actions.ends_with('S') && actions.starts_with(['l', 'r']), "{actions}");
        assert_eq!(d.rejected_true_targets, 0, "a perfect detector and the map verifier reject no true chair here");
    }

    /// A planner endpoint that is down: the probe fails the evaluation before any episode;
    /// without the probe the first episode's planner failure ends the run (non-zero, the rest
    /// not started) instead of every decision silently falling back; with --allow-fallback the
    /// rows count the fallbacks. The URL's password and query reach no result line and no
    /// error.
    #[test]
    fn a_dead_planner_endpoint_fails_the_evaluation_and_leaks_nothing() {
        let dir = std::env::temp_dir().join(format!("gsnav-dead-vlm-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let data = dir.join("d.json.gz");
        let out = dir.join("r.jsonl");
        write_dataset(&data, 3);
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let url = format!("http://alice:s3cr3t-pw@127.0.0.1:{port}/v1?key=qu3ry");
        let eval = |extra: &[&str]| {
            let args = [
                "t",
                "--episodes",
                data.to_str().unwrap(),
                "--max-steps",
                "30",
                "--size",
                "80x60",
                "--jobs",
                "1",
                "--planner",
                "vlm",
                "--vlm-url",
                &url,
                "--vlm-attempts",
                "1",
                "--overwrite",
                "--out",
                out.to_str().unwrap(),
            ];
            run(&EvalCli::parse_from(args.iter().chain(extra)).a).map_err(|e| format!("{e:#}"))
        };
        let clean = |text: &str| !text.contains("s3cr3t") && !text.contains("qu3ry");
        let err = eval(&[]).unwrap_err();
        assert!(err.contains("does not answer") && clean(&err), "{err}");
        assert_eq!(std::fs::read_to_string(&out).unwrap_or_default(), "", "no episode ran");
        let err = eval(&["--no-probe"]).unwrap_err();
        assert!(err.contains("gave no usable answer") && err.contains("--resume") && clean(&err), "{err}");
        let rows = read_rows(&out).unwrap();
        assert_eq!(rows.len(), 1, "the first episode failed and no other started");
        assert!(rows[0].error.as_deref().is_some_and(|e| e.contains("gave no usable answer")));
        assert!(clean(&std::fs::read_to_string(&out).unwrap()));
        eval(&["--no-probe", "--allow-fallback"]).unwrap();
        let rows = read_rows(&out).unwrap();
        assert!(rows.len() == 3 && rows.iter().all(|r| r.error.is_none() && r.fallback_decisions == r.planning_steps && r.planning_steps > 0), "{rows:?}");
        assert!(clean(&std::fs::read_to_string(&out).unwrap()));
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// `--record-dir`: one recording per episode, named in its result line, holding the
    /// episode's steps; a second run into the same folder needs --overwrite.
    #[test]
    fn eval_records_each_episode() {
        let dir = std::env::temp_dir().join(format!("gsnav-eval-rec-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let data = dir.join("d.json.gz");
        let out = dir.join("r.jsonl");
        let recs = dir.join("recs");
        write_dataset(&data, 2);
        let eval = |extra: &[&str]| {
            let args = [
                "t",
                "--episodes",
                data.to_str().unwrap(),
                "--max-steps",
                "12",
                "--size",
                "80x60",
                "--jobs",
                "1",
                "--record-dir",
                recs.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ];
            run(&EvalCli::parse_from(args.iter().chain(extra)).a).map_err(|e| format!("{e:#}"))
        };
        eval(&[]).unwrap();
        let rows = read_rows(&out).unwrap();
        assert_eq!(rows.len(), 2);
        for r in &rows {
            let name = r.recording.as_deref().unwrap();
            let rec = gsnav_recordings::Recording::open(&recs.join(name)).unwrap();
            assert!(
                rec.cut.is_none() && rec.meta.episode_id == r.episode_id && rec.last_step() == r.steps,
                "{name}: {} steps, row {}",
                rec.last_step(),
                r.steps
            );
        }
        let err = eval(&["--limit", "1"]).unwrap_err();
        assert!(err.contains("--overwrite"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
