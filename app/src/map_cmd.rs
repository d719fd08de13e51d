//! `gsnav map --from <folder>`: builds a Gaussian map from a real RGB-D sequence folder.

use anyhow::{Context, Result};
use gsnav_core::mapping::{GaussianMap, MappingConfig, RgbdFrame};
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
    /// Replace output files that exist already.
    #[arg(long)]
    pub overwrite: bool,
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

pub fn run(args: &MapArgs) -> Result<()> {
    crate::io::check_outputs(&[("--out", Some(&args.out))], args.overwrite)?;
    anyhow::ensure!(args.downsample >= 1, "--downsample must be at least 1");
    let seq = RgbdSequence::open(&args.from).with_context(|| format!("opening {}", args.from.display()))?;
    let k = seq.intrinsics;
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
    let mut map = GaussianMap::new(config)?;
    println!(
        "{}: {:?} layout, {} frames, {}x{}; mapping {} of them",
        args.from.display(),
        seq.layout,
        seq.len(),
        seq.intrinsics.width,
        seq.intrinsics.height,
        frames.len()
    );
    let bar = ProgressBar::new(frames.len() as u64);
    bar.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} frames {msg} [{elapsed_precise}]").unwrap_or_else(|_| ProgressStyle::default_bar()));
    for &i in &frames {
        let obs = seq.load(i).with_context(|| format!("loading frame {i}"))?;
        let report = map.insert(frame(obs.downsampled(args.downsample))).with_context(|| format!("mapping frame {i}"))?;
        bar.set_message(match report.loss_after {
            Some(l) => format!("{} Gaussians, L_g {l:.3}", map.gaussians.len()),
            None => format!("{} Gaussians", map.gaussians.len()),
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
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
}
