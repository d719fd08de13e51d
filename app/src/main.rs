//! The `gsnav` command line.

use gsnav_app::{
    bench, bench_episode, bench_grad, bench_perception, bench_recordings, bench_replay, bench_web, config, eval_cmd, eval_compare, export_cmd, info_cmd,
    malloc, map_cmd, render_cmd, replay_cmd, run_cmd, serve_cmd, serve_web, sim_cli, view,
};

use anyhow::Result;
use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(name = "gsnav", version, about = "3DGSNav in Rust: Gaussian-splat maps, VLM object navigation, and its visual debugger")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The viewer: a live default episode (house 1, chair, prior planner, semantic detector),
    /// or a recording (`gsnav view rec.mcap`) stepped frame by frame, with edits re-rendered.
    View(Box<view::ViewArgs>),
    /// Run one ObjectNav episode headless (default: house 1, chair, prior planner).
    Run(run_cmd::RunArgs),
    /// Run many ObjectNav episodes from a dataset: JSON lines per episode and a table of SR,
    /// SPL, SoftSPL and DTG per category.
    Eval(eval_cmd::EvalArgs),
    /// Merge the JSON lines of `gsnav eval` shards and print their tables.
    EvalMerge(eval_cmd::MergeArgs),
    /// Compare two `gsnav eval` result files episode by episode: SR and SPL differences with
    /// standard errors, gains and losses, McNemar's exact test, per category and overall.
    EvalCompare(eval_compare::CompareArgs),
    /// Render a Gaussian splat PLY file to PNG (and optionally depth/opacity).
    Render(render_cmd::RenderArgs),
    /// Build a Gaussian map from a real RGB-D sequence folder and write it as PLY.
    Map(map_cmd::MapArgs),
    /// Re-render a recorded planning step with edits (gaze points, unobserved colour,
    /// annotations, FPV size, prompt), re-ask planners and compare the answers; --list lists
    /// the planning steps.
    Replay(replay_cmd::ReplayArgs),
    /// Serve the navigator (or, with --sim, the simulator) over a small JSON protocol on
    /// localhost, for Python programs, habitat-lab and robots (docs/interop.md).
    Serve(serve_cmd::ServeArgs),
    /// Serve the web viewer (web/dist, from `cargo xtask web`) and a folder of recordings on
    /// localhost, with range requests: open `http://127.0.0.1:8080/?url=recordings/<file>`.
    ServeWeb(serve_web::ServeWebArgs),
    /// Export a recording for another tool: `gsnav export rrd in.mcap out.rrd` (Rerun; a build
    /// with --features rerun).
    Export(export_cmd::ExportArgs),
    /// What a recording (`gsnav run --record`) holds: steps, planning steps, channels, the
    /// map's size; for a damaged file what was recovered (exit 2) or that nothing was (exit 1).
    Info(info_cmd::InfoArgs),
    /// Print a complete navigator configuration (a preset, or a file's resolved values) as TOML.
    Config(config::ConfigArgs),
    /// Benchmarks: each prints a markdown table, or JSON with --json.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// The simulator: views, maps and ObjectNav episodes of procedural houses.
    #[command(subcommand)]
    Sim(sim_cli::SimCommand),
}

#[derive(Debug, Subcommand)]
enum BenchCommand {
    /// CPU rasteriser speed on the real splat files, against a plain single-threaded baseline.
    Render(bench::BenchRenderArgs),
    /// Forward vs backward (pose, parameters) times and one free-viewpoint iteration.
    Grad(bench_grad::BenchGradArgs),
    /// Perception stage timings (mapping, panorama + DBSCAN, exploration map, frontiers,
    /// clustering, trajectories, FMM), with scikit-fmm / scikit-learn when python3 has them.
    Perception(bench_perception::BenchPerceptionArgs),
    /// Wall time per episode and planning step, and each stage's share.
    Episode(bench_episode::BenchEpisodeArgs),
    /// Recording size by channel group, the writer's share of episode time, and open + seek +
    /// map_at against the keyframe interval, from memory, a file and byte ranges.
    Recordings(bench_recordings::BenchRecordingsArgs),
    /// The replay service per planning step: open, rebuild, re-render every FPV with 40
    /// optimiser iterations, against the same without optimisation.
    Replay(bench_replay::BenchReplayArgs),
    /// The viewer's frame time with the full layout (navigator map, 500k splats), and the time
    /// to open a 500-step recording.
    #[cfg(feature = "gpu")]
    Viewer(gsnav_app::bench_viewer::BenchViewerArgs),
    /// The web viewer in headless Chromium: wasm size, time to the first frame, to open the
    /// sample and a 500-step recording by range requests, and to re-render a planning step.
    Web(bench_web::BenchWebArgs),
    /// Simulator frame time and episode generation rate.
    Sim {
        /// Also measure this house size (frame time in its living room, episode generation with
        /// its start rules) beside the standard house, the baseline.
        #[arg(long, default_value = "standard", value_parser = sim_cli::parse_house_size)]
        house_size: gsnav_sim::house::HouseSize,
        #[arg(long)]
        json: bool,
    },
}

/// Output piped into a program that stops reading (`gsnav info rec.mcap | head`) ends gsnav
/// quietly, as it does other command-line tools, instead of panicking in `println!`.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn default_sigpipe() {
    // SAFETY: restores the default disposition of one signal, before any thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn default_sigpipe() {}

fn main() {
    malloc::keep_freed_memory();
    default_sigpipe();
    let cli = Cli::parse();
    let result: Result<()> = match &cli.command {
        Command::View(args) => view::run(args),
        Command::Render(args) => render_cmd::run(args),
        Command::Run(args) => run_cmd::run(args),
        Command::Eval(args) => eval_cmd::run(args),
        Command::Config(args) => config::print(args),
        Command::EvalMerge(args) => eval_cmd::merge(args),
        Command::EvalCompare(args) => eval_compare::run(args),
        Command::Map(args) => map_cmd::run(args),
        Command::Replay(args) => replay_cmd::run(args),
        Command::Serve(args) => serve_cmd::run(args),
        Command::ServeWeb(args) => serve_web::run(args),
        Command::Export(args) => export_cmd::run(args),
        Command::Bench(BenchCommand::Render(args)) => bench::bench_render(args),
        Command::Bench(BenchCommand::Grad(args)) => bench_grad::bench_grad(args),
        Command::Bench(BenchCommand::Perception(args)) => bench_perception::bench_perception(args),
        Command::Bench(BenchCommand::Sim { house_size, json }) => sim_cli::bench(*house_size, *json),
        Command::Bench(BenchCommand::Episode(args)) => bench_episode::bench_episode(args),
        Command::Bench(BenchCommand::Recordings(args)) => bench_recordings::bench_recordings(args),
        Command::Bench(BenchCommand::Replay(args)) => bench_replay::bench_replay(args),
        Command::Bench(BenchCommand::Web(args)) => bench_web::bench_web(args),
        #[cfg(feature = "gpu")]
        Command::Bench(BenchCommand::Viewer(args)) => gsnav_app::bench_viewer::bench_viewer(args),
        Command::Sim(cmd) => sim_cli::run(cmd),
        Command::Info(args) => match info_cmd::run(args) {
            Ok(0) => Ok(()),
            Ok(code) => std::process::exit(code),
            Err(e) => Err(e),
        },
    };
    if let Err(e) = result {
        // Every URL shown without its credentials or query, whatever produced the message.
        eprintln!("error: {}", gsnav_core::redact::redact_urls(&format!("{e:#}")));
        std::process::exit(1);
    }
}
