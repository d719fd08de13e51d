//! `gsnav replay REC`: list a recording's planning steps, or re-render one with edits through
//! the replay service, re-ask a planner (K times), compare the answers, and save the edited
//! step as a branch recording.

use anyhow::{Context, Result};
use gsnav_core::navigator::seam::PromptText;
use gsnav_core::navigator::{EventSink, NavEvent};
use gsnav_core::policy::baselines::{NearestPlanner, PriorPlanner, RandomPlanner};
use gsnav_core::policy::{Planner, VlmPlanner};
use gsnav_core::replay::{self, Comparison, Control, FrontierEdit, GazeEdit, Progress, ReplayEdits, TimedAnswer};
use gsnav_core::viewpoint::ViewpointMode;
use gsnav_recordings::Recording;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ReplayPlanner {
    Prior,
    Nearest,
    Random,
    Vlm,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ReplayVerifierKind {
    Map,
    Vlm,
}

#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// The recording (`gsnav run --record`).
    pub recording: PathBuf,
    /// List the planning steps with their chosen frontiers.
    #[arg(long)]
    pub list: bool,
    /// The planning step to replay.
    #[arg(long, required_unless_present_any = ["list", "verification"])]
    pub step: Option<u32>,
    /// Replay a re-verification cycle instead: STEP or STEP:INDEX (the INDEX-th cycle of STEP).
    #[arg(long, conflicts_with = "step", value_name = "STEP[:INDEX]")]
    pub verification: Option<String>,
    /// The verifier to run the cycle with: the offline map verifier or a VLM (the --vlm-*
    /// endpoint flags).
    #[arg(long, value_enum, default_value_t = ReplayVerifierKind::Map)]
    pub verifier: ReplayVerifierKind,
    /// The verifier prompt template as a file (with --verifier vlm).
    #[arg(long)]
    pub verifier_prompt_file: Option<PathBuf>,
    /// Move frontier F's gaze point to pixel (U, V) of its recorded FPV: `F=U,V` (repeatable).
    #[arg(long, value_name = "F=U,V")]
    pub gaze: Vec<String>,
    /// Move frontier F's gaze point to the floor point (X, Z) in metres: `F=X,Z`.
    #[arg(long, value_name = "F=X,Z")]
    pub gaze_world: Vec<String>,
    /// Frontier F's viewpoint: `F=optimised|initial|agent`.
    #[arg(long, value_name = "F=MODE")]
    pub viewpoint: Vec<String>,
    /// Frontier F's optimiser iterations: `F=N`.
    #[arg(long, value_name = "F=N")]
    pub iterations: Vec<String>,
    /// The unobserved colour: purple (the paper's), black, gray, white, none, #rrggbb or R,G,B.
    #[arg(long)]
    pub unobserved: Option<String>,
    /// Annotation toggles, comma-separated: no-gaze-point, no-frontier-ids, no-history,
    /// no-pose, no-frontiers, no-context-rays (and the same without `no-` to turn one on).
    #[arg(long)]
    pub annotation: Option<String>,
    /// FPV size, WxH.
    #[arg(long)]
    pub fpv_size: Option<String>,
    /// The planner prompt template as a file (placeholders as in core/prompts/planner_v3.txt).
    #[arg(long)]
    pub prompt_file: Option<PathBuf>,
    /// The prompt's detector notes as a file, in place of the recorded sightings' notes.
    #[arg(long)]
    pub detector_notes_file: Option<PathBuf>,
    /// Re-ask this planner (without it the step is only re-rendered).
    #[arg(long, value_enum)]
    pub planner: Option<ReplayPlanner>,
    /// Compare with this planner's answer on the same inputs (instead of the recorded answer).
    #[arg(long, value_enum)]
    pub compare_planner: Option<ReplayPlanner>,
    /// Ask each planner this many times (the choices are summarised as a distribution).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=50))]
    pub repeat: u32,
    /// VLM endpoint of --planner vlm: preset (gemini, glm-4.5v, vllm, ollama), model, URL.
    #[arg(long, default_value = "vllm")]
    pub vlm_preset: String,
    #[arg(long)]
    pub vlm_model: Option<String>,
    #[arg(long)]
    pub vlm_url: Option<String>,
    /// VLM endpoint of --compare-planner vlm (default: --planner's).
    #[arg(long)]
    pub compare_vlm_preset: Option<String>,
    #[arg(long)]
    pub compare_vlm_model: Option<String>,
    #[arg(long)]
    pub compare_vlm_url: Option<String>,
    #[arg(long, default_value_t = 60.0)]
    pub vlm_timeout_s: f64,
    /// The folder for the FPVs, BEV, composite X, prompt, answers and comparison.
    #[arg(long, required_unless_present = "list")]
    pub out: Option<PathBuf>,
    /// Also save the edited step as a new recording naming its parent and the edits (the
    /// parent's steps up to the edited one, that step's views, X and answer replaced).
    #[arg(long)]
    pub branch: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
    /// Replace files that exist already.
    #[arg(long)]
    pub overwrite: bool,
}

/// `F=A,B` -> (F, A, B).
fn frontier_pair(flag: &str, text: &str) -> Result<(usize, f64, f64)> {
    let (f, rest) = text.split_once('=').with_context(|| format!("{flag} {text}: expected F=A,B"))?;
    let f = f.trim().parse().with_context(|| format!("{flag} {text}: '{f}' is not a frontier id"))?;
    let [a, b] = crate::io::parse_floats::<2>(flag, rest)?;
    Ok((f, f64::from(a), f64::from(b)))
}

fn frontier_value<'a>(flag: &str, text: &'a str) -> Result<(usize, &'a str)> {
    let (f, v) = text.split_once('=').with_context(|| format!("{flag} {text}: expected F=VALUE"))?;
    Ok((f.trim().parse().with_context(|| format!("{flag} {text}: '{f}' is not a frontier id"))?, v.trim()))
}

fn colour(text: &str) -> Result<Option<[u8; 3]>> {
    if let Ok([r, g, b]) = crate::io::parse_floats::<3>("--unobserved", text) {
        let byte = |v: f32| -> Result<u8> {
            anyhow::ensure!((0.0..=255.0).contains(&v) && v.fract() == 0.0, "--unobserved {text}: each of R,G,B must be 0 to 255");
            Ok(v as u8)
        };
        return Ok(Some([byte(r)?, byte(g)?, byte(b)?]));
    }
    gsnav_core::annotate::parse_unobserved_colour(text).map_err(|e| anyhow::anyhow!("--unobserved {text}: {e}"))
}

/// The edits the flags ask for.
fn edits(args: &ReplayArgs, step: &replay::RecordedStep) -> Result<ReplayEdits> {
    let mut e = ReplayEdits::default();
    for g in &args.gaze {
        let (f, u, v) = frontier_pair("--gaze", g)?;
        e.frontiers.entry(f).or_default().gaze = Some(GazeEdit::Pixel { u: u as f32, v: v as f32 });
    }
    for g in &args.gaze_world {
        let (f, x, z) = frontier_pair("--gaze-world", g)?;
        e.frontiers.entry(f).or_default().gaze = Some(GazeEdit::World { xz_m: [x, z] });
    }
    for v in &args.viewpoint {
        let (f, mode) = frontier_value("--viewpoint", v)?;
        let mode = match mode {
            "optimised" | "optimized" => ViewpointMode::Optimised,
            "initial" => ViewpointMode::InitialOnly,
            "agent" => ViewpointMode::FromAgent,
            other => anyhow::bail!("--viewpoint {v}: '{other}' is none of optimised, initial, agent"),
        };
        e.frontiers.entry(f).or_insert_with(FrontierEdit::default).mode = Some(mode);
    }
    for v in &args.iterations {
        let (f, n) = frontier_value("--iterations", v)?;
        let n: u32 = n.parse().with_context(|| format!("--iterations {v}: '{n}' is not a count"))?;
        anyhow::ensure!(n <= 1000, "--iterations {v}: at most 1000");
        e.frontiers.entry(f).or_default().iterations = Some(n);
    }
    if let Some(c) = &args.unobserved {
        e.unobserved_colour = Some(colour(c)?);
    }
    if let Some(list) = &args.annotation {
        let mut a = step.inputs.settings.annotation;
        for t in list.split(',').map(str::trim).filter(|t| !t.is_empty()) {
            let (on, name) = t.strip_prefix("no-").map_or((true, t), |n| (false, n));
            match name {
                "gaze-point" => a.gaze_point = on,
                "frontier-ids" => a.frontier_labels = on,
                "history" => a.history_trajectory = on,
                "pose" => a.agent_marker = on,
                "frontiers" => a.guidance_trajectories = on,
                "context-rays" => (a.context_rays, a.sighting_rays) = (on, on),
                other => anyhow::bail!("--annotation: '{other}' is none of gaze-point, frontier-ids, history, pose, frontiers, context-rays"),
            }
        }
        e.annotation = Some(a);
    }
    if let Some(size) = &args.fpv_size {
        e.fpv_size = Some(crate::eval_cmd::parse_size(size).with_context(|| format!("--fpv-size {size}"))?);
    }
    if let Some(p) = &args.detector_notes_file {
        e.detector_notes = Some(std::fs::read_to_string(p).with_context(|| format!("--detector-notes-file: cannot read {}", p.display()))?);
    }
    if let Some(p) = &args.prompt_file {
        let text = std::fs::read_to_string(p).with_context(|| format!("--prompt-file: cannot read {}", p.display()))?;
        e.prompt = Some(PromptText { name: p.file_name().map_or("edited".into(), |n| n.to_string_lossy().into_owned()), text });
    }
    Ok(e)
}

fn planner(kind: ReplayPlanner, preset: &str, model: Option<&str>, url: Option<&str>, timeout_s: f64) -> Result<Box<dyn Planner>> {
    Ok(match kind {
        ReplayPlanner::Prior => Box::new(PriorPlanner::default()),
        ReplayPlanner::Nearest => Box::new(NearestPlanner),
        ReplayPlanner::Random => Box::new(RandomPlanner::new(0)),
        ReplayPlanner::Vlm => {
            let mut c = crate::episode::vlm_endpoint("--vlm-preset", preset, model, url)?;
            c.timeout = std::time::Duration::from_secs_f64(timeout_s);
            Box::new(VlmPlanner::from_env(c)?)
        }
    })
}

fn list(rec: &Recording, json: bool) -> Result<()> {
    let mut rows = Vec::new();
    for t in rec.planning_steps() {
        let s = rec.planning_step(t)?;
        let offered: Vec<usize> = s.inputs.frontiers.iter().map(|f| f.frontier_id).collect();
        let (planner, chosen, reasoning) =
            s.answer.as_ref().map_or((String::new(), None, String::new()), |a| (a.planner.clone(), a.chosen_frontier, a.reasoning.chars().take(100).collect()));
        rows.push(serde_json::json!({"step": t, "offered": offered, "planner": planner, "chosen_frontier": chosen, "fpvs_recorded": s.views.iter().filter(|v| v.fpv.is_some()).count(), "reasoning": reasoning}));
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    println!("| step | offered frontiers | chosen | planner | FPVs recorded | reasoning |\n|---:|---|---:|---|---:|---|");
    for r in &rows {
        println!(
            "| {} | {:?} | {} | {} | {} | {} |",
            r["step"],
            r["offered"].as_array().map(|a| a.iter().filter_map(serde_json::Value::as_u64).collect::<Vec<_>>()).unwrap_or_default(),
            r["chosen_frontier"],
            r["planner"].as_str().unwrap_or(""),
            r["fpvs_recorded"],
            r["reasoning"].as_str().unwrap_or("").replace('|', "/")
        );
    }
    Ok(())
}

fn ask_bar(label: &str, planner: &mut dyn Planner, query: &gsnav_core::policy::PlanningQuery, k: u32) -> Result<Vec<TimedAnswer>> {
    let bar = ProgressBar::new(u64::from(k));
    bar.set_style(ProgressStyle::with_template("{msg} {bar:20} {pos}/{len} answers").unwrap_or_else(|_| ProgressStyle::default_bar()));
    bar.set_message(label.to_string());
    let mut progress = |p: Progress| {
        if let Progress::Answers { done, .. } = p {
            bar.set_position(done as u64);
        }
    };
    let answers = replay::ask(planner, query, k as usize, &mut Control { cancel: None, progress: Some(&mut progress) });
    bar.finish_and_clear();
    Ok(answers?)
}

pub fn run(args: &ReplayArgs) -> Result<()> {
    let rec = Recording::open(&args.recording)?;
    if let Some(why) = &rec.cut {
        eprintln!("warning: {} is cut or damaged ({why}): only its complete steps (1 to {}) replay", args.recording.display(), rec.last_step());
    }
    if args.list {
        return list(&rec, args.json);
    }
    if let Some(v) = &args.verification {
        let out = args.out.as_deref().context("--verification needs --out")?;
        return verification(args, &rec, v, out);
    }
    let (Some(t), Some(out)) = (args.step, args.out.as_deref()) else { anyhow::bail!("--step and --out are needed (or --list)") };
    crate::io::check_output_dir("--out", out, "", args.overwrite)?;
    if let Some(b) = &args.branch {
        crate::io::check_outputs(&[("--branch", Some(b))], args.overwrite)?;
        anyhow::ensure!(!crate::io::same_file(b, &args.recording), "--branch {} is the recording itself: the parent is never rewritten", b.display());
    }
    let step = rec.planning_step(t)?;
    let edits = edits(args, &step)?;
    let bar = ProgressBar::new(step.inputs.frontiers.len() as u64);
    bar.set_style(ProgressStyle::with_template("rendering {bar:20} {pos}/{len} frontier views").unwrap_or_else(|_| ProgressStyle::default_bar()));
    let mut progress = |p: Progress| {
        if let Progress::Views { done, .. } = p {
            bar.set_position(done as u64);
        }
    };
    let replayed = replay::replay_with(&step, &edits, &mut Control { cancel: None, progress: Some(&mut progress) });
    bar.finish_and_clear();
    let replayed = replayed?;
    // Every answer before anything is written: a failing planner leaves the folder as it was.
    let a = match args.planner {
        Some(kind) => {
            let mut p = planner(kind, &args.vlm_preset, args.vlm_model.as_deref(), args.vlm_url.as_deref(), args.vlm_timeout_s)?;
            Some(ask_bar(&p.name(), p.as_mut(), &replayed.query, args.repeat)?)
        }
        None => None,
    };
    let b = match args.compare_planner {
        Some(kind) => {
            let preset = args.compare_vlm_preset.as_deref().unwrap_or(&args.vlm_preset);
            let model = args.compare_vlm_model.as_deref().or(args.vlm_model.as_deref());
            let url = args.compare_vlm_url.as_deref().or(args.vlm_url.as_deref());
            let mut p = planner(kind, preset, model, url, args.vlm_timeout_s)?;
            Some(ask_bar(&p.name(), p.as_mut(), &replayed.query, args.repeat)?)
        }
        None => None,
    };
    write_outputs(args, out, &rec, &step, &edits, &replayed, a.as_deref(), b.as_deref())
}

/// `--verification STEP[:INDEX]`: the cycle run again with the chosen verifier; its views and
/// decisions written beside the recorded ones, and the decisions compared.
fn verification(args: &ReplayArgs, rec: &Recording, which: &str, out: &Path) -> Result<()> {
    let (t, i) = match which.split_once(':') {
        Some((t, i)) => (t.parse::<u32>().ok(), i.parse::<usize>().ok()),
        None => (which.parse().ok(), Some(0)),
    };
    let (Some(t), Some(i)) = (t, i) else { anyhow::bail!("--verification {which}: expected STEP or STEP:INDEX") };
    crate::io::check_output_dir("--out", out, "", args.overwrite)?;
    let v = rec.verification(t, i)?;
    let mut verifier: Box<dyn gsnav_core::verify::Verifier> = match args.verifier {
        ReplayVerifierKind::Map => {
            let config = rec.navigator_config()?;
            let categories = match rec.planning_steps().first() {
                Some(&p) => rec.planning_step(p)?.inputs.instance_categories.into_iter().collect(),
                None => std::collections::HashMap::new(),
            };
            Box::new(gsnav_core::verify::MapVerifier::configured(categories, &config.verify))
        }
        ReplayVerifierKind::Vlm => {
            let config = rec.navigator_config()?;
            let template = match &args.verifier_prompt_file {
                Some(p) => gsnav_core::policy::PromptTemplate::load(p, gsnav_core::policy::PromptKind::Verifier)?,
                None => gsnav_core::policy::PromptTemplate::load_configured(None, &config.verifier_prompt, gsnav_core::policy::PromptKind::Verifier)?,
            };
            let mut c = crate::episode::vlm_endpoint("--vlm-preset", &args.vlm_preset, args.vlm_model.as_deref(), args.vlm_url.as_deref())?;
            c.timeout = std::time::Duration::from_secs_f64(args.vlm_timeout_s);
            Box::new(gsnav_core::verify::VlmVerifier { client: VlmPlanner::from_env(c)?, template, annotation: config.annotation })
        }
    };
    let again = replay::replay_verification(&v, verifier.as_mut())?;
    for (k, s) in again.steps.iter().enumerate() {
        if let Some(img) = gsnav_recordings::fox::verify_view_image(&s.view) {
            crate::io::write_rgb_png(&out.join(format!("view_{}.png", k + 1)), img.width, img.height, img.data.as_flattened())?;
        }
    }
    let rows: Vec<_> = (0..v.recorded.steps.len().max(again.steps.len()))
        .map(|k| {
            let (a, b) = (v.recorded.steps.get(k).map(|s| &s.answer), again.steps.get(k).map(|s| &s.answer));
            serde_json::json!({"decision": k + 1, "recorded": a.map(|a| format!("{:?}", a.action)), "replayed": b.map(|b| format!("{:?}", b.action)),
                "recorded_reasoning": a.map(|a| a.reasoning.clone()), "replayed_reasoning": b.map(|b| b.reasoning.clone())})
        })
        .collect();
    let mut md = format!(
        "Re-verification at step {t} (cycle {i}) of a {} (candidate at {:?}): recorded by {} ({}), replayed by {} ({})\n\n| decision | recorded | replayed |\n|---:|---|---|\n",
        v.detection.category,
        v.centre_m,
        v.recorded.verifier,
        if v.recorded.confirmed { "confirmed" } else { "rejected" },
        again.verifier,
        if again.confirmed { "confirmed" } else { "rejected" }
    );
    for r in &rows {
        md.push_str(&format!("| {} | {} | {} |\n", r["decision"], r["recorded"].as_str().unwrap_or("-"), r["replayed"].as_str().unwrap_or("-")));
    }
    std::fs::write(
        out.join("verification.json"),
        serde_json::to_string_pretty(&serde_json::json!({"step": t, "index": i, "recorded": v.recorded, "replayed": again, "decisions": rows}))?,
    )?;
    std::fs::write(out.join("verification.md"), &md)?;
    println!("{md}");
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn write_outputs(
    args: &ReplayArgs,
    out: &Path,
    rec: &Recording,
    step: &replay::RecordedStep,
    edits: &ReplayEdits,
    r: &replay::ReplayOutput,
    a: Option<&[TimedAnswer]>,
    b: Option<&[TimedAnswer]>,
) -> Result<()> {
    let png =
        |name: &str, img: &gsnav_renderer::image::Image<[u8; 3]>| crate::io::write_rgb_png(&out.join(name), img.width, img.height, img.data.as_flattened());
    for v in &r.views {
        if let Some(fpv) = &v.fpv {
            png(&format!("fpv_{}.png", v.frontier_id), fpv)?;
        }
    }
    png("bev.png", &r.bev)?;
    png("composite.png", &r.composite)?;
    std::fs::write(out.join("prompt.txt"), &r.prompt)?;
    std::fs::write(out.join("edits.json"), serde_json::to_string_pretty(edits)?)?;
    let reproduction = replay::reproduction(step, r);
    let mut summary = serde_json::json!({
        "recording": args.recording.display().to_string(), "step": step.step, "edits": edits, "reproduction": reproduction,
        "frontiers": r.views.iter().map(|v| serde_json::json!({"frontier_id": v.frontier_id, "gaze_px": v.gaze_px,
            "iterations": v.viewpoint.as_ref().map(|vp| vp.iterations.len()), "unobserved_share": v.facts.unobserved_share})).collect::<Vec<_>>(),
        "failed": r.failed,
    });
    println!(
        "step {}: {} frontier views ({} failed), composite {}x{} -> {}",
        step.step,
        r.views.len(),
        r.failed.len(),
        r.composite.width,
        r.composite.height,
        out.display()
    );
    if edits.is_empty() {
        println!(
            "without edits: {} of {} recorded FPVs reproduced bit for bit, composite {:?}, prompt {:?}",
            reproduction.fpvs_equal, reproduction.fpvs_recorded, reproduction.composite_equal, reproduction.prompt_equal
        );
    }
    if let Some(a) = a {
        let answers: Vec<_> = a.iter().map(|t| t.answer.clone()).collect();
        std::fs::write(out.join("answers.json"), serde_json::to_string_pretty(a)?)?;
        summary["distribution"] = serde_json::json!(
            replay::choice_distribution(&answers)
                .iter()
                .map(|(k, v)| (k.map_or("none".into(), |k| k.to_string()), *v))
                .collect::<std::collections::BTreeMap<String, usize>>()
        );
        let comparison = match (b, &step.answer) {
            (Some(b), _) => {
                Some(Comparison::new(&a[0].answer.planner, &a[0].answer, Some(a[0].latency_ms), &b[0].answer.planner, &b[0].answer, Some(b[0].latency_ms)))
            }
            (None, Some(recorded)) => Some(Comparison::new("recorded", recorded, None, "replayed", &a[0].answer, Some(a[0].latency_ms))),
            (None, None) => None,
        };
        if let Some(b) = b {
            std::fs::write(out.join("answers_compare.json"), serde_json::to_string_pretty(b)?)?;
        }
        if let Some(c) = &comparison {
            std::fs::write(out.join("comparison.md"), c.markdown())?;
            std::fs::write(out.join("comparison.json"), serde_json::to_string_pretty(c)?)?;
            println!("{}", c.markdown());
        }
        println!("choices over {} answers: {}", a.len(), summary["distribution"]);
    }
    std::fs::write(out.join("replay.json"), serde_json::to_string_pretty(&summary)?)?;
    if let Some(path) = &args.branch {
        branch(path, &args.recording, rec, step, edits, r, a.and_then(|a| a.first()))?;
        println!("branch -> {} (parent {}, step {})", path.display(), args.recording.display(), step.step);
    }
    Ok(())
}

/// The branch recording: the parent's steps before the edited one as they were, then the edited
/// step with its inputs, views, composite and (when re-asked) answer replaced.
pub fn branch(
    path: &Path,
    parent: &Path,
    rec: &Recording,
    step: &replay::RecordedStep,
    edits: &ReplayEdits,
    r: &replay::ReplayOutput,
    answer: Option<&TimedAnswer>,
) -> Result<()> {
    let mut meta = rec.meta.clone();
    meta.branch = Some(gsnav_recordings::Branch { parent: parent.display().to_string(), step: step.step, edits: serde_json::to_string(edits)? });
    let mut w = gsnav_recordings::Recorder::create(path, meta)?;
    for s in 1..=step.step {
        for e in rec.events_at(s)? {
            let e = match e {
                NavEvent::PlanningInputs { step, .. } if step == r.inputs.step => NavEvent::PlanningInputs { step, inputs: Box::new(r.inputs.clone()) },
                NavEvent::FrontierViews { step: s2, .. } if s2 == step.step => NavEvent::FrontierViews { step: s2, views: r.views.clone() },
                NavEvent::Composite { step: s2, .. } if s2 == step.step => {
                    NavEvent::Composite { step: s2, image: r.composite.clone(), prompt: r.prompt.clone() }
                }
                NavEvent::Planned { step: s2, frontiers, answer: recorded } if s2 == step.step => {
                    NavEvent::Planned { step: s2, frontiers, answer: answer.map_or(recorded, |a| a.answer.clone()) }
                }
                e => e,
            };
            w.emit(&e);
        }
    }
    w.finish().with_context(|| format!("writing the branch {}", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        a: ReplayArgs,
    }

    fn sample() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../recordings/samples/house1_chair_success.mcap")
    }

    fn args(extra: &[&str]) -> ReplayArgs {
        let s = sample();
        let mut v = vec!["t", s.to_str().unwrap()];
        v.extend_from_slice(extra);
        Cli::parse_from(v).a
    }

    /// A replay writes the step's images, prompt, answers and comparison; a branch opens as a
    /// recording naming its parent; bad input fails before anything is written.
    #[test]
    fn replay_writes_its_outputs_and_bad_input_writes_nothing() {
        let dir = std::env::temp_dir().join(format!("gsnav-replay-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let out = dir.join("a");
        let branch = dir.join("branch.mcap");
        run(&args(&["--step", "7", "--unobserved", "black", "--planner", "prior", "--out", out.to_str().unwrap(), "--branch", branch.to_str().unwrap()]))
            .unwrap();
        for f in ["composite.png", "bev.png", "prompt.txt", "answers.json", "comparison.md", "comparison.json", "replay.json", "fpv_1.png"] {
            assert!(out.join(f).exists(), "{f}");
        }
        let b = Recording::open(&branch).unwrap();
        let info = b.meta.branch.clone().unwrap();
        assert_eq!((info.step, info.parent.as_str()), (7, sample().to_str().unwrap()));
        assert!(info.edits.contains("unobserved_colour"));
        assert_eq!(b.planning_steps(), vec![7]);
        // Nothing is written when the step is not a planning step, a frontier does not exist,
        // or the VLM cannot be reached.
        let empty = dir.join("b");
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let url = format!("http://127.0.0.1:{port}/v1");
        for (extra, expect) in [
            (vec!["--step", "8"], "not a planning step"),
            (vec!["--step", "7", "--gaze-world", "42=1,1"], "frontier 42 was not offered"),
            (vec!["--step", "7", "--gaze", "1=9999,1"], "outside its"),
            (vec!["--step", "7", "--planner", "vlm", "--vlm-url", &url, "--vlm-model", "m"], "the planner vlm"),
        ] {
            let mut a = extra.clone();
            a.extend(["--out", empty.to_str().unwrap()]);
            let err = format!("{:#}", run(&args(&a)).unwrap_err());
            assert!(err.contains(expect), "{extra:?}: {err}");
            let files: Vec<_> = std::fs::read_dir(&empty)
                .map(|d| d.filter_map(Result::ok).map(|e| e.file_name()).filter(|n| n != ".gsnav-probe").collect())
                .unwrap_or_default();
            assert!(files.is_empty(), "{extra:?} left {files:?}");
        }
        // A re-verification cycle, again with the offline verifier: the same decisions.
        let (t, i) = Recording::open(&sample()).unwrap().verification_cycles().unwrap()[0];
        let vdir = dir.join("v");
        run(&args(&["--verification", &format!("{t}:{i}"), "--out", vdir.to_str().unwrap()])).unwrap();
        let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(vdir.join("verification.json")).unwrap()).unwrap();
        assert_eq!(v["recorded"]["steps"], v["replayed"]["steps"]);
        assert!(vdir.join("view_1.png").exists());
        // The parent is never rewritten.
        let err =
            format!("{:#}", run(&args(&["--step", "7", "--out", empty.to_str().unwrap(), "--branch", sample().to_str().unwrap(), "--overwrite"])).unwrap_err());
        assert!(err.contains("never rewritten"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
