//! `gsnav info rec.mcap`: what a recording holds, and for a damaged one what was recovered.
//! Exit code 0 for a complete recording, 2 for a recovered prefix, 1 for an unreadable file.

use anyhow::Result;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct InfoArgs {
    /// A recording (`gsnav run --record`).
    pub recording: PathBuf,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Prints the summary; `Ok(2)` when only a prefix could be read. An MCAP file that is no gsnav
/// recording (a ROS 2 bag, say) gets its channels listed.
pub fn run(args: &InfoArgs) -> Result<i32> {
    let rec = match gsnav_recordings::Recording::open(&args.recording) {
        Ok(rec) => rec,
        Err(gsnav_recordings::RecordError::NotGsnav { .. }) => return foreign(args),
        Err(e) => return Err(e.into()),
    };
    let info = rec.info()?;
    if args.json {
        let v =
            serde_json::json!({ "recording": args.recording.display().to_string(), "meta": rec.meta, "info": info, "channels": rec.channels, "cut": rec.cut });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        let m = &rec.meta;
        println!(
            "{}: gsnav {}, event schema {}, {} episode {} (target {}), planner {}, detector {}",
            args.recording.display(),
            m.gsnav_version,
            m.event_schema,
            m.scene_id,
            m.episode_id,
            m.target,
            m.planner,
            m.detector
        );
        println!(
            "{} steps, {} events, {} planning steps {:?}, {} verification cycles, {} map keyframes (every {} steps), {} splats at the end",
            info.steps,
            info.events,
            info.planning_steps.len(),
            info.planning_steps,
            info.verification_steps.len(),
            info.keyframes,
            m.keyframe_every,
            info.final_splats
        );
        println!("\n| channel | messages | bytes |\n|---|---:|---:|");
        for (topic, (n, bytes)) in &rec.channels {
            println!("| {topic} | {n} | {bytes} |");
        }
        let config_lines = m.config_toml.lines().count();
        println!("\nconfig: {config_lines} lines of TOML (gsnav info --json prints it)");
    }
    match &rec.cut {
        None => Ok(0),
        Some(why) => {
            eprintln!("{}: cut or damaged, read {} steps: {why}", args.recording.display(), info.steps);
            Ok(2)
        }
    }
}

/// `gsnav info` on an MCAP file written by another tool: its profile, library and channels.
fn foreign(args: &InfoArgs) -> Result<i32> {
    let path = args.recording.display().to_string();
    let bytes = std::fs::read(&args.recording).map_err(|e| anyhow::anyhow!("cannot read {path}: {e}"))?;
    let s = gsnav_recordings::summarize_mcap(&bytes, &path)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&serde_json::json!({ "recording": path, "gsnav": false, "mcap": s }))?);
    } else {
        println!("{path}: an MCAP file, not a gsnav recording (profile '{}', written by '{}'), {} channels:", s.profile, s.library, s.channels.len());
        println!("\n| topic | schema | schema encoding | message encoding | messages | bytes |\n|---|---|---|---|---:|---:|");
        for c in &s.channels {
            println!("| {} | {} | {} | {} | {} | {} |", c.topic, c.schema, c.schema_encoding, c.message_encoding, c.messages, c.bytes);
        }
    }
    match &s.cut {
        None => Ok(0),
        Some(why) => {
            eprintln!("{path}: cut or damaged: {why}");
            Ok(2)
        }
    }
}
