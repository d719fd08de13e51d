//! `gsnav map --from <folder>`: builds a Gaussian map from a real RGB-D sequence folder.

use anyhow::{Context, Result};
use gsnav_core::mapping::{GaussianMap, MappingConfig, RgbdFrame};
use gsnav_renderer::ply;
use gsnav_sim::rgbd::{RgbdObservation, RgbdSequence};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct MapArgs {
    /// RGB-D sequence folder (Open3D/ICL-NUIM log, Replica/NICE-SLAM, 7-Scenes/3DMatch
    /// layouts), or a ROS 2 bag in MCAP (`.mcap`: colour, depth, CameraInfo, and odometry or tf).
    #[arg(long)]
    pub from: PathBuf,
    /// In a bag: the colour topic (sensor_msgs/Image rgb8/bgr8 or CompressedImage; default the
    /// first such topic without "depth" in its name).
    #[arg(long)]
    pub rgb_topic: Option<String>,
    /// In a bag: the depth topic (Image 16UC1 mm or 32FC1 m, registered to the colour camera;
    /// default the first Image topic with "depth" in its name).
    #[arg(long)]
    pub depth_topic: Option<String>,
    /// In a bag: the CameraInfo topic (default the first).
    #[arg(long)]
    pub camera_info_topic: Option<String>,
    /// In a bag: the odometry topic for --pose-source odom (default the first).
    #[arg(long)]
    pub odom_topic: Option<String>,
    /// In a bag: the camera's pose from nav_msgs/Odometry (then /tf_static to the camera's
    /// frame) or from the /tf tree.
    #[arg(long, value_enum, default_value_t = PoseFrom::Odom)]
    pub pose_source: PoseFrom,
    /// Frames to map, START:END:STEP over the sequence's frames (END exclusive; default all).
    #[arg(long)]
    pub frames: Option<String>,
    /// Downsample the images by this factor before mapping (2: 640x480 -> 320x240).
    #[arg(long, default_value_t = 2)]
    pub downsample: u32,
    /// Backend iterations per frame (0 allowed).
    #[arg(long, default_value_t = 20)]
    pub iterations: u32,
    /// Keyframe window of the backend.
    #[arg(long, default_value_t = 5)]
    pub window: usize,
    /// One candidate Gaussian per STRIDE x STRIDE pixels (of the downsampled image).
    #[arg(long, default_value_t = 4)]
    pub stride: u32,
    /// Output PLY (INRIA layout; opens with `gsnav render`).
    #[arg(long)]
    pub out: PathBuf,
    /// Also record the mapping into this MCAP file: one step per frame, with the camera (per
    /// --record-images), its pose and the map's delta, so `gsnav info` and the viewer show the
    /// map at any frame.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// With --record: the camera images kept (none, rgb, all: also depth).
    #[arg(long, default_value = "rgb")]
    pub record_images: gsnav_recordings::ImageMode,
    /// Replace output files that exist already.
    #[arg(long)]
    pub overwrite: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PoseFrom {
    Odom,
    Tf,
}

/// The frames of `--from`: a sequence folder's, or a bag's matched by time.
enum Source {
    Folder(RgbdSequence),
    Bag(Vec<gsnav_recordings::ros2::BagFrame>),
}

impl Source {
    fn open(args: &MapArgs) -> Result<Self> {
        if args.from.is_file() && args.from.extension().is_some_and(|e| e == "mcap") {
            let bytes = std::fs::read(&args.from).with_context(|| format!("cannot read {}", args.from.display()))?;
            let topics = gsnav_recordings::ros2::BagTopics {
                rgb: args.rgb_topic.clone(),
                depth: args.depth_topic.clone(),
                camera_info: args.camera_info_topic.clone(),
                odom: args.odom_topic.clone(),
                pose_source: if args.pose_source == PoseFrom::Tf { gsnav_recordings::ros2::PoseSource::Tf } else { gsnav_recordings::ros2::PoseSource::Odom },
                tolerance_ns: 0,
            };
            return Ok(Self::Bag(gsnav_recordings::ros2::read_bag(&bytes, &args.from.display().to_string(), &topics)?));
        }
        Ok(Self::Folder(RgbdSequence::open(&args.from).with_context(|| format!("opening {}", args.from.display()))?))
    }

    fn len(&self) -> usize {
        match self {
            Self::Folder(s) => s.len(),
            Self::Bag(f) => f.len(),
        }
    }

    fn intrinsics(&self) -> gsnav_renderer::camera::Intrinsics {
        match self {
            Self::Folder(s) => s.intrinsics,
            Self::Bag(f) => f[0].intrinsics,
        }
    }

    fn describe(&self) -> String {
        match self {
            Self::Folder(s) => format!("{:?} layout", s.layout),
            Self::Bag(_) => "a ROS 2 bag".into(),
        }
    }

    fn load(&self, i: usize) -> Result<RgbdObservation> {
        match self {
            Self::Folder(s) => Ok(s.load(i)?),
            Self::Bag(f) => {
                let b = f.get(i).with_context(|| format!("the bag has {} frames", f.len()))?;
                Ok(RgbdObservation {
                    index: i,
                    rgb: b.rgb.clone(),
                    depth_m: b.depth_m.clone(),
                    intrinsics: b.intrinsics,
                    world_from_camera: b.world_from_camera,
                })
            }
        }
    }
}

fn parse_frames(text: &str, len: usize) -> Result<Vec<usize>> {
    let parts: Vec<&str> = text.split(':').collect();
    anyhow::ensure!((1..=3).contains(&parts.len()), "--frames must look like START:END:STEP, got '{text}'");
    let num = |s: &str, default: usize| -> Result<usize> {
        if s.is_empty() { Ok(default) } else { s.parse().with_context(|| format!("--frames: '{s}' is not a number")) }
    };
    let start = num(parts[0], 0)?;
    let end = num(parts.get(1).copied().unwrap_or(""), len)?.min(len);
    let step = num(parts.get(2).copied().unwrap_or(""), 1)?;
    anyhow::ensure!(step > 0, "--frames: STEP must be at least 1");
    anyhow::ensure!(start < end, "--frames: no frames in {start}..{end} (the sequence has {len})");
    Ok((start..end).step_by(step).collect())
}

fn frame(o: RgbdObservation) -> RgbdFrame {
    RgbdFrame { rgb: o.rgb, depth_m: o.depth_m, semantic: None, intrinsics: o.intrinsics, world_from_camera: o.world_from_camera }
}

/// The frame as the navigator's observation (8-bit colour), for the recording.
fn observation(f: &RgbdFrame) -> Option<gsnav_core::Observation> {
    let (w, h) = (f.intrinsics.width, f.intrinsics.height);
    Some(gsnav_core::Observation {
        rgb: gsnav_renderer::image::Image::from_vec(w, h, f.rgb.iter().map(|&c| gsnav_renderer::image::colour_to_rgb8(c)).collect())?,
        depth_m: gsnav_renderer::image::Image::from_vec(w, h, f.depth_m.clone())?,
        semantic: None,
        intrinsics: f.intrinsics,
        world_from_camera: f.world_from_camera,
    })
}

fn recorder(args: &MapArgs, path: &std::path::Path, config: &MappingConfig) -> Result<gsnav_recordings::Recorder<std::io::BufWriter<std::fs::File>>> {
    let meta = gsnav_recordings::RecordMeta {
        gsnav_version: env!("CARGO_PKG_VERSION").into(),
        scene_id: args.from.display().to_string(),
        episode_id: args.frames.clone().unwrap_or_else(|| "all".into()),
        planner: "none (gsnav map)".into(),
        detector: "none".into(),
        config_toml: {
            let mut t = toml::Table::new();
            t.insert("mapping".into(), toml::Value::try_from(config)?);
            toml::to_string(&t)?
        },
        images: args.record_images,
        ..gsnav_recordings::RecordMeta::default()
    };
    Ok(gsnav_recordings::Recorder::create(path, meta)?)
}

pub fn run(args: &MapArgs) -> Result<()> {
    crate::io::check_outputs(&[("--out", Some(&args.out)), ("--record", args.record.as_deref())], args.overwrite)?;
    anyhow::ensure!(args.downsample >= 1, "--downsample must be at least 1");
    let seq = Source::open(args)?;
    let k = seq.intrinsics();
    let (w, h) = (k.width / args.downsample, k.height / args.downsample);
    anyhow::ensure!(
        w >= 8 && h >= 8,
        "--downsample {} leaves {w}x{h} pixels of the {}x{} frames; at most {}",
        args.downsample,
        k.width,
        k.height,
        (k.width.min(k.height) / 8).max(1)
    );
    let frames = match &args.frames {
        Some(text) => parse_frames(text, seq.len())?,
        None => (0..seq.len()).collect(),
    };
    let config = MappingConfig { iterations: args.iterations, window: args.window, stride: args.stride, ..MappingConfig::default() };
    let mut rec = args.record.as_deref().map(|p| recorder(args, p, &config)).transpose()?;
    let mut map = GaussianMap::new(config)?;
    println!("{}: {}, {} frames, {}x{}; mapping {} of them", args.from.display(), seq.describe(), seq.len(), k.width, k.height, frames.len());
    let bar = ProgressBar::new(frames.len() as u64);
    bar.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} frames {msg} [{elapsed_precise}]").unwrap_or_else(|_| ProgressStyle::default_bar()));
    for (n, &i) in frames.iter().enumerate() {
        let obs = seq.load(i).with_context(|| format!("loading frame {i}"))?;
        let f = frame(obs.downsampled(args.downsample));
        let report = match &mut rec {
            Some(r) => {
                use gsnav_core::navigator::{EventSink, NavEvent};
                let step = n as u32 + 1;
                let observation = if args.record_images == gsnav_recordings::ImageMode::None { None } else { observation(&f).map(Box::new) };
                r.emit(&NavEvent::Observed { step, world_from_camera: f.world_from_camera, intrinsics: f.intrinsics, observation });
                let (report, delta) = map.insert_with_delta(f).with_context(|| format!("mapping frame {i}"))?;
                r.emit(&NavEvent::MapUpdated { step, report, splats: map.gaussians.len(), delta: Box::new(delta) });
                report
            }
            None => map.insert(f).with_context(|| format!("mapping frame {i}"))?,
        };
        bar.set_message(match report.loss_after {
            Some(l) => format!("{} Gaussians, L_g {l:.3}", map.gaussians.len()),
            None => format!("{} Gaussians", map.gaussians.len()),
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
    if let (Some(r), Some(path)) = (rec, &args.record) {
        let messages = r.finish().with_context(|| format!("recording into {}", path.display()))?;
        println!("{messages} messages recorded -> {} (gsnav info {})", path.display(), path.display());
    }
    let stats = map.stats();
    ply::write_ply(&args.out, &map.gaussians)?;
    println!(
        "map: {} Gaussians from {} frames, bounds [{:.2}, {:.2}, {:.2}] .. [{:.2}, {:.2}, {:.2}] m, mean opacity {:.2} -> {}",
        stats.gaussians,
        stats.frames,
        stats.bounds_min[0],
        stats.bounds_min[1],
        stats.bounds_min[2],
        stats.bounds_max[0],
        stats.bounds_max[1],
        stats.bounds_max[2],
        stats.mean_opacity,
        args.out.display()
    );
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
        a: MapArgs,
    }

    /// A --downsample that leaves no image says so (it used to fail at the first frame with
    /// "image size must be non-zero, got 0x0"), and an existing --out is kept.
    #[test]
    fn a_downsample_too_large_for_the_frames_is_refused_by_name() {
        let Some(data) = gsnav_renderer::data::data_dir_or_skip("gsnav map --downsample") else { return };
        let from = data.join("rgbd/open3d_rgbd");
        let out = std::env::temp_dir().join(format!("gsnav-map-{}.ply", std::process::id()));
        let _ = std::fs::remove_file(&out);
        let args = |d: &str| Cli::parse_from(["t", "--from", from.to_str().unwrap(), "--downsample", d, "--frames", "0:1", "--out", out.to_str().unwrap()]).a;
        let err = format!("{:#}", run(&args("1000")).unwrap_err());
        assert!(err.contains("--downsample 1000 leaves 0x0 pixels"), "{err}");
        std::fs::write(&out, "keep").unwrap();
        let err = format!("{:#}", run(&args("4")).unwrap_err());
        assert!(err.contains("--overwrite"), "{err}");
        assert_eq!(std::fs::read_to_string(&out).unwrap(), "keep");
        let _ = std::fs::remove_file(&out);
    }

    /// `gsnav map --from bag.mcap`: a real robot's ROS 2 bag (ICL frames written by rosbags)
    /// builds the same map as the same frames from the sequence folder, and records.
    #[test]
    fn a_ros2_bag_maps_like_its_sequence_folder() {
        let Some(data) = gsnav_renderer::data::data_dir_or_skip("gsnav map --from bag.mcap") else { return };
        let dir = std::env::temp_dir().join(format!("gsnav-map-bag-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (bag_ply, rec) = (dir.join("bag.ply"), dir.join("bag.mcap"));
        let bag = data.join("mcap/generated_from_real/icl_livingroom1_10frames_ros2.mcap");
        let a = |from: &std::path::Path, out: &std::path::Path, extra: &[&str]| {
            let mut v =
                vec!["t", "--from", from.to_str().unwrap(), "--downsample", "4", "--frames", "0:10:3", "--iterations", "0", "--out", out.to_str().unwrap()];
            v.extend_from_slice(extra);
            Cli::parse_from(v).a
        };
        run(&a(&bag, &bag_ply, &["--record", rec.to_str().unwrap(), "--pose-source", "tf"])).unwrap();
        let from_bag = gsnav_renderer::ply::read_ply(&bag_ply).unwrap();
        let r = gsnav_recordings::Recording::open(&rec).unwrap();
        assert_eq!((r.last_step(), r.map_at(4).unwrap().len()), (4, from_bag.len()));
        // The folder's frames, moved into the bag's frame (its first pose is the identity).
        let folder_ply = dir.join("folder.ply");
        run(&a(&data.join("rgbd/icl_livingroom1"), &folder_ply, &[])).unwrap();
        let from_folder = gsnav_renderer::ply::read_ply(&folder_ply).unwrap();
        let n = from_bag.len() as f32;
        assert!((from_bag.len() as f32 - from_folder.len() as f32).abs() / n < 0.05, "{} vs {} splats", from_bag.len(), from_folder.len());
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// `gsnav map --record`: one step per frame; the recorded map at the last frame is the PLY
    /// written, and the camera is on Foxglove's channels.
    #[test]
    fn map_records_each_frame() {
        let Some(data) = gsnav_renderer::data::data_dir_or_skip("gsnav map --record") else { return };
        let dir = std::env::temp_dir().join(format!("gsnav-map-rec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (out, rec) = (dir.join("map.ply"), dir.join("map.mcap"));
        let from = data.join("rgbd/open3d_rgbd");
        let args = Cli::parse_from([
            "t",
            "--from",
            from.to_str().unwrap(),
            "--downsample",
            "4",
            "--frames",
            "0:3",
            "--iterations",
            "2",
            "--out",
            out.to_str().unwrap(),
            "--record",
            rec.to_str().unwrap(),
        ])
        .a;
        run(&args).unwrap();
        let r = gsnav_recordings::Recording::open(&rec).unwrap();
        assert!(r.cut.is_none());
        assert_eq!(r.last_step(), 3);
        let ply = gsnav_renderer::ply::read_ply(&out).unwrap();
        assert_eq!(r.map_at(3).unwrap().len(), ply.len());
        assert_eq!(r.channel_stats().unwrap()["/camera/rgb"].0, 3);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
