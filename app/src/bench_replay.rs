//! `gsnav bench replay`: what the replay service costs per planning step of a recording: open
//! it, rebuild the step (map at t, inputs, memory), and re-render every frontier's FPV with the
//! paper's 40 optimiser iterations; against the same re-render without optimisation (0
//! iterations) in the same run.

use anyhow::Result;
use gsnav_core::replay::{self, FrontierEdit, ReplayEdits};
use gsnav_recordings::Recording;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, clap::Args)]
pub struct BenchReplayArgs {
    /// The recording (default: house 1's episode recorded here first, 320x240, 120 steps).
    #[arg(long)]
    pub recording: Option<PathBuf>,
    /// Optimiser iterations per frontier.
    #[arg(long, default_value_t = 40)]
    pub iterations: u32,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, serde::Serialize)]
struct Row {
    step: u32,
    frontiers: usize,
    splats: usize,
    fpv_size: String,
    open_ms: f64,
    rebuild_ms: f64,
    viewpoints_ms: f64,
    fpv_ms: f64,
    compose_ms: f64,
    total_ms: f64,
    /// The same re-render without optimisation (0 iterations): the baseline.
    total_ms_no_optimisation: f64,
    ratio_vs_no_optimisation: f64,
}

fn edits(step: &replay::RecordedStep, iterations: u32) -> ReplayEdits {
    let frontiers = step.inputs.frontiers.iter().map(|f| (f.frontier_id, FrontierEdit { iterations: Some(iterations), ..FrontierEdit::default() })).collect();
    ReplayEdits { frontiers, ..ReplayEdits::default() }
}

pub fn bench_replay(args: &BenchReplayArgs) -> Result<()> {
    let tmp = std::env::temp_dir().join(format!("gsnav-bench-replay-{}.mcap", std::process::id()));
    let path = if let Some(p) = &args.recording {
        p.clone()
    } else {
        crate::bench_recordings::record_house1(120, &tmp)?;
        tmp.clone()
    };
    let steps = Recording::open(&path)?.planning_steps();
    anyhow::ensure!(!steps.is_empty(), "{}: no planning step to replay", path.display());
    let mut rows = Vec::new();
    for t in steps {
        let start = Instant::now();
        let rec = Recording::open(&path)?;
        let open_ms = start.elapsed().as_secs_f64() * 1e3;
        let t0 = Instant::now();
        let step = rec.planning_step(t)?;
        let rebuild_ms = t0.elapsed().as_secs_f64() * 1e3;
        let t1 = Instant::now();
        let out = replay::replay(&step, &edits(&step, args.iterations))?;
        let replay_ms = t1.elapsed().as_secs_f64() * 1e3;
        let t2 = Instant::now();
        replay::replay(&step, &edits(&step, 0))?;
        let base_ms = open_ms + rebuild_ms + t2.elapsed().as_secs_f64() * 1e3;
        let total_ms = open_ms + rebuild_ms + replay_ms;
        rows.push(Row {
            step: t,
            frontiers: step.inputs.frontiers.len(),
            splats: step.map.len(),
            fpv_size: format!("{}x{}", step.inputs.settings.fpv_width, step.inputs.settings.fpv_height),
            open_ms,
            rebuild_ms,
            viewpoints_ms: out.viewpoints_ms,
            fpv_ms: out.fpv_ms,
            compose_ms: out.compose_ms,
            total_ms,
            total_ms_no_optimisation: base_ms,
            ratio_vs_no_optimisation: total_ms / base_ms.max(1e-9),
        });
    }
    let _ = std::fs::remove_file(&tmp);
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({"recording": path.display().to_string(), "iterations": args.iterations, "steps": rows}))?
        );
        return Ok(());
    }
    println!("## Replay of each planning step of {} ({} optimiser iterations per frontier; goal: at most 1 s)\n", path.display(), args.iterations);
    println!(
        "| step | frontiers | splats | FPV | open ms | rebuild ms | viewpoints ms | FPVs ms | BEV + X + prompt ms | total ms | total, 0 iterations | ratio |"
    );
    println!("|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for r in &rows {
        println!(
            "| {} | {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.0} | {:.0} | {:.2} |",
            r.step,
            r.frontiers,
            r.splats,
            r.fpv_size,
            r.open_ms,
            r.rebuild_ms,
            r.viewpoints_ms,
            r.fpv_ms,
            r.compose_ms,
            r.total_ms,
            r.total_ms_no_optimisation,
            r.ratio_vs_no_optimisation
        );
    }
    Ok(())
}
