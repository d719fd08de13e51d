//! `gsnav map --from <folder>`: builds a Gaussian map from a real RGB-D sequence folder.

use anyhow::{Context, Result};
use gsnav_core::mapping::{GaussianMap, MappingConfig, RgbdFrame};
use gsnav_renderer::camera::Intrinsics;
use gsnav_renderer::ply;
use gsnav_sim::rgbd::{RgbdObservation, RgbdSequence};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct MapArgs {
    /// RGB-D sequence folder (Open3D/ICL-NUIM log, Replica/NICE-SLAM, 7-Scenes/3DMatch layouts).
    #[arg(long)]
    pub from: PathBuf,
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
}

fn parse_frames(text: &str, len: usize) -> Result<Vec<usize>> {
    let parts: Vec<&str> = text.split(':').collect();
    anyhow::ensure!((1..=3).contains(&parts.len()), "--frames must look like START:END:STEP, got '{text}'");
    let num = |s: &str, default: usize| -> Result<usize> { if s.is_empty() { Ok(default) } else { s.parse().with_context(|| format!("--frames: '{s}' is not a number")) } };
    let start = num(parts[0], 0)?;
    let end = num(parts.get(1).copied().unwrap_or(""), len)?.min(len);
    let step = num(parts.get(2).copied().unwrap_or(""), 1)?;
    anyhow::ensure!(step > 0, "--frames: STEP must be at least 1");
    anyhow::ensure!(start < end, "--frames: no frames in {start}..{end} (the sequence has {len})");
    Ok((start..end).step_by(step).collect())
}

/// Box-filters an observation by `factor` (colour: mean; depth: mean of the valid samples).
fn downsample(o: &RgbdObservation, factor: u32) -> RgbdFrame {
    let k = o.intrinsics;
    let (w, h) = (k.width / factor, k.height / factor);
    let f = factor as usize;
    let mut rgb = Vec::with_capacity((w * h) as usize);
    let mut depth_m = Vec::with_capacity((w * h) as usize);
    for y in 0..h as usize {
        for x in 0..w as usize {
            let (mut c, mut d, mut nd) = ([0.0f32; 3], 0.0f32, 0u32);
            for dy in 0..f {
                for dx in 0..f {
                    let p = (y * f + dy) * k.width as usize + x * f + dx;
                    for ch in 0..3 {
                        c[ch] += o.rgb[p][ch];
                    }
                    if o.depth_m[p] > 0.0 {
                        d += o.depth_m[p];
                        nd += 1;
                    }
                }
            }
            rgb.push(c.map(|v| v / (f * f) as f32));
            depth_m.push(if nd > 0 { d / nd as f32 } else { 0.0 });
        }
    }
    let s = factor as f32;
    // gsnav's pixel coordinates (centres at x + 0.5) simply scale.
    let intrinsics = Intrinsics { fx: k.fx / s, fy: k.fy / s, cx: k.cx / s, cy: k.cy / s, width: w, height: h };
    RgbdFrame { rgb, depth_m, semantic: None, intrinsics, world_from_camera: o.world_from_camera }
}

pub fn run(args: &MapArgs) -> Result<()> {
    anyhow::ensure!(args.downsample >= 1, "--downsample must be at least 1");
    let seq = RgbdSequence::open(&args.from).with_context(|| format!("opening {}", args.from.display()))?;
    let frames = match &args.frames {
        Some(text) => parse_frames(text, seq.len())?,
        None => (0..seq.len()).collect(),
    };
    let config = MappingConfig { iterations: args.iterations, window: args.window, stride: args.stride, ..MappingConfig::default() };
    let mut map = GaussianMap::new(config)?;
    println!("{}: {:?} layout, {} frames, {}x{}; mapping {} of them", args.from.display(), seq.layout, seq.len(), seq.intrinsics.width, seq.intrinsics.height, frames.len());
    let bar = ProgressBar::new(frames.len() as u64);
    bar.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} frames {msg} [{elapsed_precise}]").unwrap_or_else(|_| ProgressStyle::default_bar()));
    for &i in &frames {
        let obs = seq.load(i).with_context(|| format!("loading frame {i}"))?;
        let report = map.insert(downsample(&obs, args.downsample)).with_context(|| format!("mapping frame {i}"))?;
        bar.set_message(format!("{} Gaussians, L_g {:.3}", map.gaussians.len(), report.loss_after));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let stats = map.stats();
    ply::write_ply(&args.out, &map.gaussians).with_context(|| format!("writing {}", args.out.display()))?;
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
