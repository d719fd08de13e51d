//! `gsnav bench episode`: wall time per episode, per step and per planning step, and the share
//! of each stage of the loop, for the full method, the same episodes with discrete frontier
//! points in place of the paper's clusters (the cost the clustering saves: one optimised FPV per
//! region rather than per point), and (the baseline measured in the same run) without
//! free-viewpoint optimisation.

use crate::episode::{Ablation, NavArgs, run_episode};
use anyhow::{Context, Result};
use gsnav_core::navigator::NavEvent;
use gsnav_sim::episodes::{SceneGoals, sample_episodes};
use gsnav_sim::{Env, SensorConfig};
use std::collections::HashMap;
use std::sync::Arc;

#[derive(Debug, clap::Args)]
pub struct BenchEpisodeArgs {
    /// Houses (seeds first..first+houses-1), one episode each.
    #[arg(long, default_value_t = 4)]
    pub houses: u64,
    #[arg(long, default_value_t = 1)]
    pub first_house: u64,
    /// Step limit per episode.
    #[arg(long, default_value_t = 300)]
    pub max_steps: u32,
    #[arg(long, default_value = "320x240")]
    pub size: String,
    /// Backend optimisation iterations per frame (`[navigator.mapping] iterations`; the
    /// navigator's default is 0, `MappingConfig`'s own 20).
    #[arg(long)]
    pub mapping_iterations: Option<u32>,
    /// Procedural house size (hm3d: its start rules, and the 36 m map of
    /// `configs/hm3d-houses.toml`).
    #[arg(long, default_value = "standard", value_parser = crate::sim_cli::parse_house_size)]
    pub house_size: gsnav_sim::house::HouseSize,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Default, serde::Serialize)]
struct Setup {
    config: String,
    episodes: usize,
    steps: usize,
    planning_steps: usize,
    /// Frontier FPVs rendered for the planner (one optimised viewpoint each), in all and per
    /// planning step.
    frontier_views: usize,
    frontier_views_per_planning_step: f64,
    ms_per_episode: f64,
    ms_per_step: f64,
    ms_per_planning_step_mean: f64,
    ms_per_planning_step_median: f64,
    simulator_ms: f64,
    navigator_ms: f64,
    /// (stage, ms summed over the episodes, share of the navigator's time in %).
    stages: Vec<(String, f64, f64)>,
    successes: usize,
    /// What a recording stores for the map: each step's delta and the whole map, in bytes
    /// (packed f32 parameters, `MapDelta::payload_bytes`), median and largest over the steps.
    map_delta_bytes_per_step_median: usize,
    map_delta_bytes_per_step_max: usize,
    full_map_bytes_median: usize,
    full_map_bytes_max: usize,
}

fn measure(label: &str, ablation: Ablation, args: &BenchEpisodeArgs) -> Result<Setup> {
    let (w, h) = crate::eval_cmd::parse_size(&args.size)?;
    let nav_args = NavArgs {
        planner: crate::episode::PlannerKind::Prior,
        verifier: crate::episode::VerifierKind::Map,
        vlm_preset: "vllm".into(),
        vlm_model: None,
        vlm_url: None,
        verifier_vlm_preset: None,
        verifier_vlm_model: None,
        verifier_vlm_url: None,
        ablation: vec![ablation],
        detector_errors: crate::episode::DetectorErrors::Perfect,
        detector: crate::episode::DetectorKind::Semantic,
        yolox_dir: None,
        detector_url: None,
        replay: None,
        config: None,
        agent: None,
        vlm_timeout_s: 30.0,
        vlm_attempts: 2,
        detector_timeout_s: 10.0,
        detector_attempts: 1,
        allow_fallback: false,
        no_probe: true,
    };
    let (mut config, agent) = nav_args.navigator_config()?;
    config.keep_images = false;
    if let Some(n) = args.mapping_iterations {
        config.mapping.iterations = n;
    }
    if args.house_size == gsnav_sim::house::HouseSize::Hm3d {
        config.map_size_m = config.map_size_m.max(48.0);
    }
    let (mut delta_bytes, mut map_bytes) = (Vec::new(), Vec::new());
    let mut s = Setup { config: label.into(), ..Setup::default() };
    let mut stage_ms: Vec<(String, f64)> = Vec::new();
    let mut planning: Vec<f64> = Vec::new();
    let mut total_ms = 0.0;
    for seed in args.first_house..args.first_house + args.houses {
        let scene = Arc::new(gsnav_sim::house::generate_sized_house(seed, args.house_size)?);
        let mut env = Env::new(scene.clone(), agent, SensorConfig { width: w, height: h, ..SensorConfig::default() })?;
        let ecfg = crate::sim_cli::default_episode_config(args.house_size);
        let goals = SceneGoals::compute(&env, &ecfg);
        let episode = sample_episodes(&env, &goals, 1, seed, &ecfg).into_iter().next().with_context(|| format!("house {seed} has no episode"))?;
        let categories: HashMap<u32, String> = scene.instances.iter().map(|i| (i.id, i.category.clone())).collect();
        let nav = nav_args.navigator(config.clone(), &episode.object_category, seed, &categories, Some((&env.grid, &goals)))?;
        let mut sink = |e: &NavEvent| {
            if let NavEvent::MapUpdated { delta, splats, .. } = e {
                delta_bytes.push(delta.payload_bytes());
                map_bytes.push(splats * delta.bytes_per_splat());
            }
        };
        let run = run_episode(&mut env, &goals, &episode, nav, args.max_steps, false, &mut sink, |_, _| {})?;
        s.episodes += 1;
        s.steps += run.step_ms.len();
        s.successes += usize::from(run.result.success);
        s.simulator_ms += run.timing.simulator_ms;
        s.navigator_ms += run.timing.navigator_ms;
        total_ms += run.timing.total_ms;
        s.frontier_views += run.log.counts.fpvs;
        let t = &run.navigator.timings;
        planning.extend(&t.planning_step_ms);
        for (k, (name, ms)) in t.stages().into_iter().enumerate() {
            if stage_ms.len() <= k {
                stage_ms.push((name.to_string(), 0.0));
            }
            stage_ms[k].1 += ms;
        }
    }
    s.planning_steps = planning.len();
    let median_max = |v: &mut Vec<usize>| {
        v.sort_unstable();
        (v.get(v.len() / 2).copied().unwrap_or(0), v.last().copied().unwrap_or(0))
    };
    (s.map_delta_bytes_per_step_median, s.map_delta_bytes_per_step_max) = median_max(&mut delta_bytes);
    (s.full_map_bytes_median, s.full_map_bytes_max) = median_max(&mut map_bytes);
    s.frontier_views_per_planning_step = s.frontier_views as f64 / s.planning_steps.max(1) as f64;
    s.ms_per_episode = total_ms / s.episodes.max(1) as f64;
    s.ms_per_step = total_ms / s.steps.max(1) as f64;
    s.ms_per_planning_step_mean = planning.iter().sum::<f64>() / planning.len().max(1) as f64;
    planning.sort_by(f64::total_cmp);
    s.ms_per_planning_step_median = planning.get(planning.len() / 2).copied().unwrap_or(0.0);
    let accounted: f64 = stage_ms.iter().map(|(_, m)| m).sum();
    stage_ms.push(("other (bookkeeping, conversions)".into(), (s.navigator_ms - accounted).max(0.0)));
    s.stages = stage_ms.into_iter().map(|(n, m)| (n, m, 100.0 * m / s.navigator_ms.max(1e-9))).collect();
    Ok(s)
}

pub fn bench_episode(args: &BenchEpisodeArgs) -> Result<()> {
    let full = measure("full method (prior planner, paper defaults)", Ablation::None, args)?;
    let points = measure("no clustering (discrete frontier points)", Ablation::NoClustering, args)?;
    let base = measure("baseline: no free-viewpoint optimisation", Ablation::NoViewpointOpt, args)?;
    let per_planning_step = |a: &Setup, b: &Setup| a.ms_per_planning_step_mean / b.ms_per_planning_step_mean.max(1e-9);
    let views_no_clustering_vs_full = points.frontier_views_per_planning_step / full.frontier_views_per_planning_step.max(1e-9);
    let backend = args.mapping_iterations.map_or_else(String::new, |n| format!(", {n} backend iterations per frame"));
    let input = format!(
        "{} houses {}..{}, one episode each, {} sensor, <= {} steps{backend}",
        format!("{:?}", args.house_size).to_lowercase(),
        args.first_house,
        args.first_house + args.houses - 1,
        args.size,
        args.max_steps
    );
    if args.json {
        let v = serde_json::json!({
            "bench": "episode",
            "input": input,
            "threads": rayon::current_num_threads(),
            "allocator": crate::malloc::describe(),
            "setups": [full, points, base],
            "ratio_ms_per_planning_step_full_vs_baseline": per_planning_step(&full, &base),
            "ratio_ms_per_planning_step_no_clustering_vs_full": per_planning_step(&points, &full),
            "ratio_frontier_views_per_planning_step_no_clustering_vs_full": views_no_clustering_vs_full,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    let setups = [&full, &points, &base];
    println!("episodes: {input}, {} threads; {}\n", rayon::current_num_threads(), crate::malloc::describe());
    println!(
        "| config | episodes | successes | steps | planning steps | frontier FPVs / planning step | ms / episode | ms / step | ms / planning step (mean) | (median) | simulator share |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for s in setups {
        println!(
            "| {} | {} | {} | {} | {} | {:.2} | {:.0} | {:.1} | {:.0} | {:.0} | {:.1} % |",
            s.config,
            s.episodes,
            s.successes,
            s.steps,
            s.planning_steps,
            s.frontier_views_per_planning_step,
            s.ms_per_episode,
            s.ms_per_step,
            s.ms_per_planning_step_mean,
            s.ms_per_planning_step_median,
            100.0 * s.simulator_ms / (s.simulator_ms + s.navigator_ms).max(1e-9)
        );
    }
    println!(
        "\nplanning step, full method vs baseline: {:.2}x; no clustering vs full method: {:.2}x ({:.2}x the frontier FPVs)\n",
        per_planning_step(&full, &base),
        per_planning_step(&points, &full),
        views_no_clustering_vs_full
    );
    println!("| stage | full: ms (sum) | full: share | no clustering: ms (sum) | no clustering: share | baseline: ms (sum) | baseline: share |");
    println!("|---|---:|---:|---:|---:|---:|---:|");
    for (((name, ms, share), (_, pms, pshare)), (_, bms, bshare)) in full.stages.iter().zip(&points.stages).zip(&base.stages) {
        println!("| {name} | {ms:.0} | {share:.1} % | {pms:.0} | {pshare:.1} % | {bms:.0} | {bshare:.1} % |");
    }
    println!("\nmap deltas (what a recording stores per step; packed f32 parameters):\n");
    println!("| config | delta bytes / step (median) | (max) | full map bytes (median) | (max) | median delta / median map |");
    println!("|---|---:|---:|---:|---:|---:|");
    for s in setups {
        let share = 100.0 * s.map_delta_bytes_per_step_median as f64 / s.full_map_bytes_median.max(1) as f64;
        println!(
            "| {} | {} | {} | {} | {} | {share:.2} % |",
            s.config, s.map_delta_bytes_per_step_median, s.map_delta_bytes_per_step_max, s.full_map_bytes_median, s.full_map_bytes_max
        );
    }
    Ok(())
}
