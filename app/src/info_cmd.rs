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
    let channels = rec.channel_stats()?;
    let schemas = rec.channel_schemas();
    if args.json {
        let channels: Vec<_> =
            channels.iter().map(|(t, (n, b))| serde_json::json!({"topic": t, "schema": schemas.get(t), "messages": n, "bytes": b})).collect();
        let v = serde_json::json!({ "recording": args.recording.display().to_string(), "meta": rec.meta, "info": info, "channels": channels, "cut": rec.cut });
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
        if let Some(b) = &m.branch {
            println!("a branch of {} at planning step {} (edits: {})", b.parent, b.step, b.edits);
        }
        println!(
            "{} steps ({:.1} s simulated), {} events, {} planning steps {:?}, {} verification cycles, {} map keyframes (every {} steps), {} splats at the end, images: {:?}",
            info.steps,
            info.duration_s,
            info.events,
            info.planning_steps.len(),
            info.planning_steps,
            info.verification_steps.len(),
            info.keyframes,
            m.keyframe_every,
            info.final_splats,
            m.images
        );
        println!("\n| channel | schema | messages | bytes |\n|---|---|---:|---:|");
        for (topic, (n, bytes)) in &channels {
            println!("| {topic} | {} | {n} | {bytes} |", schemas.get(topic).map_or("", String::as_str));
        }
        println!("\nconfig: {} (gsnav info --json prints the whole TOML)", config_summary(&m.config_toml));
    }
    match &rec.cut {
        None => Ok(0),
        Some(why) => {
            eprintln!("{}: cut or damaged, read {} steps: {why}", args.recording.display(), info.steps);
            Ok(2)
        }
    }
}

/// The configuration's sections and a few of the settings that matter most when comparing runs.
fn config_summary(toml_text: &str) -> String {
    let Ok(value) = toml_text.parse::<toml::Table>() else { return format!("{} lines of TOML", toml_text.lines().count()) };
    let root = value.get("navigator").and_then(toml::Value::as_table).unwrap_or(&value);
    let get = |section: &str, key: &str| root.get(section).and_then(|s| s.get(key)).map(ToString::to_string);
    let mut parts = vec![format!("{} lines, sections {}", toml_text.lines().count(), root.keys().cloned().collect::<Vec<_>>().join(", "))];
    for (section, key) in [("mapping", "iterations"), ("viewpoint", "iterations"), ("annotation", "unobserved_colour"), ("verify", "max_actions")] {
        if let Some(v) = get(section, key) {
            parts.push(format!("{section}.{key} = {v}"));
        }
    }
    parts.join("; ")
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
