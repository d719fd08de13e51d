//! `gsnav bench recordings`: what a recording costs and how fast it is read back. One navigator
//! run of `--steps` steps (a Stop is replaced by a turn, so every run has its full length) is
//! recorded while its events are kept; the events are then written again with other keyframe
//! intervals, and each recording is opened and sought: open + the events of a random step +
//! `map_at` of it, from memory, from the file, and through a counting byte-range source (the
//! reads and bytes an HTTP range reader would fetch).

use anyhow::{Context, Result};
use gsnav_core::detect::{ErrorModel, SemanticDetector};
use gsnav_core::navigator::{EventSink, NavEvent, Navigator, NavigatorConfig};
use gsnav_core::policy::baselines::PriorPlanner;
use gsnav_recordings::{ByteSource, CountingSource, FileSource, ImageMode, RecordMeta, Recorder, Recording};
use gsnav_sim::episodes::{EpisodeConfig, SceneGoals, sample_episodes};
use gsnav_sim::{Env, HouseConfig, SensorConfig, generate_house};
use indicatif::{ProgressBar, ProgressStyle};
use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;
use std::time::Instant;

#[derive(Debug, clap::Args)]
pub struct BenchRecordingsArgs {
    /// Steps of the recorded run.
    #[arg(long, default_value_t = 500)]
    pub steps: u32,
    #[arg(long, default_value_t = 1)]
    pub house: u64,
    #[arg(long, default_value = "320x240")]
    pub size: String,
    /// Random steps sought per recording.
    #[arg(long, default_value_t = 40)]
    pub seeks: usize,
    /// The images recorded (none, rgb, all).
    #[arg(long, default_value = "rgb")]
    pub images: ImageMode,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, serde::Serialize)]
struct SeekRow {
    keyframe_every: u32,
    source: &'static str,
    file_bytes: u64,
    /// Open + events_at + map_at of a random step.
    ms_median: f64,
    ms_p95: f64,
    /// Per seek (open included): byte-range reads and bytes read.
    reads: f64,
    bytes_read: f64,
}

/// Opens a recording for one seek, with the counting source when there is one.
type Opener<'a> = &'a dyn Fn() -> Result<(Recording, Option<Arc<CountingSource<FileSource>>>)>;

/// A sink that times another.
struct Timed<'a> {
    inner: &'a mut dyn EventSink,
    ms: f64,
}

impl EventSink for Timed<'_> {
    fn emit(&mut self, e: &NavEvent) {
        let t = Instant::now();
        self.inner.emit(e);
        self.ms += t.elapsed().as_secs_f64() * 1e3;
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// The channel groups the bytes are summed by.
fn group(topic: &str) -> &'static str {
    match topic {
        t if t == "/gsnav/event/MapUpdated" || t == "/gsnav/map/keyframe" => "map (deltas, keyframes)",
        t if t.starts_with("/gsnav/") => "gsnav events",
        t if t.starts_with("/camera/") || t == "/tf" => "camera (images, calibration, tf)",
        t if t.starts_with("/planning/") || t.starts_with("/verify/") => "planning images",
        t if t.starts_with("/scene/") || t == "/map/splats" => "scene (entities, splat cloud)",
        _ => "log",
    }
}

/// House 1's episode of `steps` steps at 320x240 with RGB images, recorded into `path`: the
/// recording the replay and viewer benches read.
pub fn record_house1(steps: u32, path: &std::path::Path) -> Result<()> {
    let args = BenchRecordingsArgs { steps, house: 1, size: "320x240".into(), seeks: 1, images: ImageMode::Rgb, json: false };
    record_run(&args, path).map(|_| ())
}

/// Runs the navigator for `steps` steps, recording into `path`; the events, the episode's
/// wall time and the time spent in the recorder (ms).
pub fn record_run(args: &BenchRecordingsArgs, path: &std::path::Path) -> Result<(Vec<NavEvent>, f64, f64)> {
    let (w, h) = crate::eval_cmd::parse_size(&args.size)?;
    let scene = Arc::new(generate_house(args.house, &HouseConfig::default())?);
    let agent = gsnav_sim::AgentConfig::habitat();
    let mut env = Env::new(scene.clone(), agent, SensorConfig { width: w, height: h, ..SensorConfig::default() })?;
    let ecfg = EpisodeConfig::default();
    let goals = SceneGoals::compute(&env, &ecfg);
    let episode = sample_episodes(&env, &goals, 1, args.house, &ecfg).into_iter().next().with_context(|| format!("house {} has no episode", args.house))?;
    let categories: HashMap<u32, String> = scene.instances.iter().map(|i| (i.id, i.category.clone())).collect();
    let config = NavigatorConfig { keep_images: args.images != ImageMode::None, ..NavigatorConfig::default() };
    let detector = SemanticDetector::new(categories.clone(), ErrorModel::default());
    let mut nav = Navigator::new(config, &episode.object_category, Box::new(PriorPlanner::default()), Box::new(detector), categories)?
        .keeping_observations(args.images != ImageMode::None);
    let meta =
        RecordMeta { gsnav_version: env!("CARGO_PKG_VERSION").into(), target: episode.object_category.clone(), images: args.images, ..RecordMeta::default() };
    let mut recorder = Recorder::create(path, meta)?;
    let mut events: Vec<NavEvent> = Vec::new();
    let bar = ProgressBar::new(u64::from(args.steps));
    bar.set_style(ProgressStyle::with_template("recording {bar:30} {pos}/{len} steps").unwrap_or_else(|_| ProgressStyle::default_bar()));
    let mut obs = env.reset_to(episode.start_state())?;
    let start = Instant::now();
    let mut timed = Timed { inner: &mut recorder, ms: 0.0 };
    for _ in 0..args.steps {
        let mut sinks = gsnav_core::navigator::Tee(vec![&mut timed, &mut events]);
        let a = nav.step(&crate::episode::to_nav(&obs), &mut sinks)?;
        // Keep going past a Stop: the bench wants a recording of the full length.
        let a = if a == gsnav_core::Action::Stop { gsnav_core::Action::TurnLeft } else { a };
        obs = env.step(crate::episode::to_sim(a))?;
        bar.inc(1);
    }
    let recorder_ms = timed.ms;
    let t = Instant::now();
    recorder.finish()?;
    let recorder_ms = recorder_ms + t.elapsed().as_secs_f64() * 1e3;
    bar.finish_and_clear();
    Ok((events, start.elapsed().as_secs_f64() * 1e3, recorder_ms))
}

/// `seeks` random steps: open + events_at + map_at, timed; with the reads a source counted.
fn seek(open: Opener<'_>, last: u32, seeks: usize) -> Result<(Vec<f64>, f64, f64)> {
    let mut state = 0x2545_F491_4F6C_DD1D_u64;
    let (mut ms, mut reads, mut bytes) = (Vec::new(), 0.0, 0.0);
    for _ in 0..seeks {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let step = 1 + (state % u64::from(last)) as u32;
        let t = Instant::now();
        let (rec, counter) = open()?;
        let events = rec.events_at(step)?;
        let map = rec.map_at(step)?;
        ms.push(t.elapsed().as_secs_f64() * 1e3);
        anyhow::ensure!(
            !events.is_empty() && events.iter().any(|e| matches!(e, NavEvent::MapUpdated { splats, .. } if *splats == map.len())),
            "step {step}: the map read back is not the step's"
        );
        if let Some(c) = counter {
            let (r, b) = c.counts();
            reads += r as f64;
            bytes += b as f64;
        }
    }
    ms.sort_by(f64::total_cmp);
    Ok((ms, reads / seeks as f64, bytes / seeks as f64))
}

pub fn bench_recordings(args: &BenchRecordingsArgs) -> Result<()> {
    anyhow::ensure!(args.steps >= 2 && args.seeks >= 1, "--steps must be at least 2 and --seeks at least 1");
    let dir = std::env::temp_dir().join(format!("gsnav-bench-rec-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let path = dir.join("run.mcap");
    let (events, episode_ms, recorder_ms) = record_run(args, &path)?;
    let rec = Recording::open(&path)?;
    let last = rec.last_step();
    let mut groups: BTreeMap<&str, usize> = BTreeMap::new();
    for (topic, (_, bytes)) in rec.channel_stats()? {
        *groups.entry(group(&topic)).or_default() += bytes;
    }
    let file_bytes = std::fs::metadata(&path)?.len();
    let mut seeks = Vec::new();
    for k in [10u32, 25, 50, 100] {
        let meta = RecordMeta { keyframe_every: k, images: args.images, ..rec.meta.clone() };
        let mut r = Recorder::new(std::io::Cursor::new(Vec::new()), meta)?;
        for e in &events {
            r.emit(e);
        }
        let bytes = Arc::new(r.finish_into_inner()?.into_inner());
        let kpath = dir.join(format!("k{k}.mcap"));
        std::fs::write(&kpath, bytes.as_slice())?;
        let memory = {
            let bytes = Arc::clone(&bytes);
            move || Ok((Recording::from_source(Box::new(Arc::clone(&bytes)), "memory")?, None))
        };
        let file = || Ok((Recording::open(&kpath)?, None));
        let ranged = || {
            let c = Arc::new(CountingSource::new(FileSource::open(&kpath)?));
            Ok((Recording::from_source(Box::new(Arc::clone(&c)), "ranges")?, Some(c)))
        };
        for (source, open) in [("memory", &memory as Opener<'_>), ("file", &file), ("byte ranges", &ranged)] {
            let (ms, reads, b) = seek(open, last, args.seeks)?;
            seeks.push(SeekRow {
                keyframe_every: k,
                source,
                file_bytes: bytes.len() as u64,
                ms_median: percentile(&ms, 0.5),
                ms_p95: percentile(&ms, 0.95),
                reads,
                bytes_read: b,
            });
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    let overhead = 100.0 * recorder_ms / episode_ms;
    if args.json {
        let v = serde_json::json!({
            "house": args.house, "size": args.size, "steps": last, "images": args.images,
            "file_bytes": file_bytes, "file_bytes_per_step": file_bytes / u64::from(last),
            "message_bytes_per_step_by_group": groups.iter().map(|(g, b)| (g.to_string(), b / last as usize)).collect::<BTreeMap<_, _>>(),
            "episode_ms": episode_ms, "recorder_ms": recorder_ms, "recorder_share_of_episode_pct": overhead,
            "seeks": seeks,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!("## Recording: house {}, {}, {} steps, images {:?}\n", args.house, args.size, last, args.images);
    println!(
        "file: {file_bytes} bytes ({} per step, zstd chunks); writer: {recorder_ms:.0} ms of the episode's {episode_ms:.0} ms ({overhead:.2} %; goal at most 5 %)\n",
        file_bytes / u64::from(last)
    );
    println!("| channel group | message bytes per step (before compression) |\n|---|---:|");
    for (g, b) in &groups {
        println!("| {g} | {} |", b / last as usize);
    }
    println!("\n## Open + seek to a random step + map_at ({} seeks; goal: median at most 50 ms)\n", args.seeks);
    println!("| keyframe every | source | file bytes | median ms | p95 ms | reads per seek | bytes per seek |\n|---:|---|---:|---:|---:|---:|---:|");
    for s in &seeks {
        println!(
            "| {} | {} | {} | {:.2} | {:.2} | {} | {} |",
            s.keyframe_every,
            s.source,
            s.file_bytes,
            s.ms_median,
            s.ms_p95,
            if s.source == "byte ranges" { format!("{:.1}", s.reads) } else { "-".into() },
            if s.source == "byte ranges" { format!("{:.0}", s.bytes_read) } else { "-".into() }
        );
    }
    Ok(())
}
