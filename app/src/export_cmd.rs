//! `gsnav export rrd in.mcap out.rrd` (feature `rerun`): a recording as a Rerun file, on a
//! `step` timeline: the camera (pose, pinhole, RGB), the Gaussian map as splats, the
//! trajectory, the frontiers, the planning images, the prompt and the answer, the metrics.

#[cfg(feature = "rerun")]
use anyhow::Context;
use anyhow::Result;
#[cfg(feature = "rerun")]
use gsnav_core::navigator::NavEvent;
#[cfg(feature = "rerun")]
use gsnav_recordings::Recording;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// The format: rrd (Rerun).
    pub format: String,
    /// The gsnav recording.
    pub recording: PathBuf,
    /// The file to write.
    pub out: PathBuf,
    /// Log the whole map every this many steps (and at the last); 1 logs it every step.
    #[arg(long, default_value_t = 10)]
    pub map_every: u32,
    #[arg(long)]
    pub overwrite: bool,
}

#[cfg(not(feature = "rerun"))]
pub fn run(_args: &ExportArgs) -> Result<()> {
    anyhow::bail!("gsnav export rrd needs a build with the Rerun SDK: cargo build --release -p gsnav --features rerun")
}

#[cfg(feature = "rerun")]
pub fn run(args: &ExportArgs) -> Result<()> {
    anyhow::ensure!(args.format == "rrd", "gsnav export {}: the one format is rrd (Rerun)", args.format);
    anyhow::ensure!(args.map_every >= 1, "--map-every must be at least 1");
    crate::io::check_outputs(&[("OUT", Some(&args.out))], args.overwrite)?;
    let rec = Recording::open(&args.recording)?;
    let rr = rerun::RecordingStreamBuilder::new("gsnav").save(&args.out).with_context(|| format!("cannot write {}", args.out.display()))?;
    rr.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Y_UP())?;
    let last = rec.last_step();
    let mut trajectory: Vec<[f32; 3]> = Vec::new();
    for step in rec.steps() {
        rr.set_time_sequence("step", i64::from(step));
        for e in rec.events_at(step)? {
            log_event(&rr, &e, &mut trajectory)?;
        }
        for (topic, m) in rec.messages_at(step)? {
            log_image(&rr, &topic, &m.data)?;
        }
        if step % args.map_every == 0 || step == last {
            log_map(&rr, &rec.map_at(step)?)?;
        }
    }
    rr.flush_blocking()?;
    println!("{} steps -> {} (rerun {})", last, args.out.display(), args.out.display());
    Ok(())
}

#[cfg(feature = "rerun")]
fn log_event(rr: &rerun::RecordingStream, e: &NavEvent, trajectory: &mut Vec<[f32; 3]>) -> Result<()> {
    match e {
        NavEvent::Observed { world_from_camera, intrinsics: k, .. } => {
            let t = world_from_camera.translation.vector;
            let q = world_from_camera.rotation;
            rr.log("world/camera", &rerun::Transform3D::from_translation_rotation([t.x, t.y, t.z], rerun::Quaternion::from_xyzw([q.i, q.j, q.k, q.w])))?;
            rr.log(
                "world/camera",
                &rerun::Pinhole::from_focal_length_and_resolution([k.fx, k.fy], [k.width as f32, k.height as f32]).with_principal_point([k.cx, k.cy]),
            )?;
            trajectory.push([t.x, t.y, t.z]);
            rr.log("world/trajectory", &rerun::LineStrips3D::new([trajectory.clone()]).with_colors([rerun::Color::from_rgb(30, 100, 255)]))?;
        }
        NavEvent::Frontiers { points_xz_m, groups, .. } => {
            let y = trajectory.last().map_or(0.0, |p| p[1]);
            let points: Vec<[f32; 3]> = points_xz_m.iter().map(|p| [p[0] as f32, y, p[1] as f32]).collect();
            rr.log("world/frontiers", &rerun::Points3D::new(points).with_colors([rerun::Color::from_rgb(255, 140, 0)]).with_radii([0.03]))?;
            let reps: Vec<[f32; 3]> = groups.iter().map(|g| [g.representative_xz_m[0] as f32, y, g.representative_xz_m[1] as f32]).collect();
            let labels: Vec<String> = groups.iter().map(|g| g.frontier_id.map_or(String::new(), |id| format!("F{id}"))).collect();
            rr.log("world/clusters", &rerun::Points3D::new(reps).with_colors([rerun::Color::from_rgb(255, 30, 30)]).with_radii([0.12]).with_labels(labels))?;
        }
        NavEvent::Composite { prompt, .. } => rr.log("planning/prompt", &rerun::TextDocument::new(prompt.clone()))?,
        NavEvent::Planned { answer, .. } => {
            let text = format!(
                "**{}** chose frontier {}\n\n{}\n\n{}",
                answer.planner,
                answer.chosen_frontier.map_or("none".into(), |f| f.to_string()),
                answer.reasoning,
                answer.per_frontier.iter().map(|o| format!("- F{}: {} ({:?})", o.frontier_id, o.description, o.score)).collect::<Vec<_>>().join("\n")
            );
            rr.log("planning/answer", &rerun::TextDocument::from_markdown(text))?;
        }
        NavEvent::Metrics { metrics, .. } => {
            if let Some(d) = metrics.distance_to_goal_m {
                rr.log("metrics/distance_to_goal_m", &rerun::Scalars::new([f64::from(d)]))?;
            }
            rr.log("metrics/path_length_m", &rerun::Scalars::new([f64::from(metrics.path_length_m)]))?;
        }
        _ => {}
    }
    Ok(())
}

/// The recording's Foxglove images (PNG) under their topics, the camera's under the camera.
#[cfg(feature = "rerun")]
fn log_image(rr: &rerun::RecordingStream, topic: &str, data: &[u8]) -> Result<()> {
    let entity = match topic {
        gsnav_recordings::fox::RGB_TOPIC => "world/camera/rgb".to_string(),
        t if t.starts_with("/planning/") || t.starts_with("/verify/") => t.trim_start_matches('/').to_string(),
        _ => return Ok(()),
    };
    let image = <foxglove::messages::CompressedImage as foxglove::Decode>::decode(data).context("a CompressedImage")?;
    rr.log(entity, &rerun::EncodedImage::from_file_contents(image.data.to_vec()))?;
    Ok(())
}

#[cfg(feature = "rerun")]
fn log_map(rr: &rerun::RecordingStream, map: &gsnav_renderer::GaussianSet) -> Result<()> {
    let k = map.coeffs_per_splat();
    let colours = (0..map.len()).map(|i| {
        let dc = map.sh.get(i * k).copied().unwrap_or_default();
        let [r, g, b] = gsnav_renderer::image::colour_to_rgb8(dc.map(|c| 0.5 + gsnav_renderer::sh::C0 * c));
        rerun::Color::from_unmultiplied_rgba(r, g, b, (map.opacity(i).clamp(0.0, 1.0) * 255.0).round() as u8)
    });
    let scales = map.log_scales.iter().map(|s| s.map(f32::exp));
    let quats = map.rotations.iter().map(|q| {
        let n = q.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-12);
        rerun::Quaternion::from_xyzw([q[1] / n, q[2] / n, q[3] / n, q[0] / n])
    });
    let splats = rerun::GaussianSplats3D::new(map.means.iter().copied()).with_scales(scales).with_quaternions(quats).with_colors(colours);
    rr.log("world/map", &splats)?;
    Ok(())
}
