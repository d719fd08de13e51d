//! An independent reader: Python's `mcap` package (installed by `scripts/test.sh` into
//! `~/.cache/gsnav/venv`, or `$GSNAV_PYTHON`) reads a recording made by `gsnav run --record`
//! and decodes every message of every channel as JSON; its counts per channel and its steps
//! equal gsnav's reader's. A recording cut in the middle reads in Python's streaming reader up
//! to the cut.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::PathBuf;

/// The Python with `mcap`, or `None` after saying why the test is skipped (CI must have it).
fn python() -> Option<PathBuf> {
    let p = std::env::var_os("GSNAV_PYTHON")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache/gsnav/venv/bin/python")))?;
    let ok = std::process::Command::new(&p).args(["-c", "import mcap, zstandard, foxglove_schemas_protobuf"]).output().is_ok_and(|o| o.status.success());
    if ok {
        return Some(p);
    }
    assert!(std::env::var_os("CI").is_none(), "{}: no Python with mcap, zstandard and foxglove-schemas-protobuf; scripts/test.sh installs them", p.display());
    eprintln!("SKIPPED the Python mcap reader: {} has no mcap (scripts/test.sh installs it)", p.display());
    None
}

fn read_with_python(python: &PathBuf, path: &std::path::Path, stream: bool) -> serde_json::Value {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scripts/read_recording.py");
    let mut cmd = std::process::Command::new(python);
    cmd.arg(&script).arg(path);
    if stream {
        cmd.arg("--stream");
    }
    let out = cmd.output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn pythons_mcap_reads_every_channel_of_a_recording() {
    let Some(python) = python() else { return };
    let dir = std::env::temp_dir().join(format!("gsnav-rec-py-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("ep.mcap");
    // The recording: a short episode written by the library exactly as `gsnav run --record` does.
    common::record_episode(&path, 40);
    let rec = gsnav_recordings::Recording::open(&path).unwrap();
    assert!(rec.cut.is_none());
    let py = read_with_python(&python, &path, false);
    assert_eq!(py["steps"].as_u64().unwrap(), u64::from(rec.last_step()));
    let channels = py["channels"].as_object().unwrap();
    let ours = rec.channel_stats().unwrap();
    for (topic, (n, _)) in &ours {
        let c = &channels[topic];
        assert_eq!(c["messages"].as_u64().unwrap() as usize, *n, "{topic}");
        let encodings = (c["schema_encoding"].as_str().unwrap(), c["message_encoding"].as_str().unwrap());
        let expected = if topic.starts_with("/gsnav/") { ("jsonschema", "json") } else { ("protobuf", "protobuf") };
        assert_eq!(encodings, expected, "{topic}");
    }
    assert_eq!(channels.len(), ours.len());
    let total: usize = ours.values().map(|c| c.0).sum();
    assert_eq!(py["decoded"].as_u64().unwrap() as usize, total, "Python decodes every message");
    // Foxglove's schemas are there, decoded by Foxglove's published classes.
    for topic in ["/camera/rgb", "/camera/calibration", "/tf", "/scene/trajectory", "/scene/frontiers", "/map/splats", "/log", "/planning/composite"] {
        assert!(channels.contains_key(topic), "{topic} missing: {:?}", channels.keys());
    }
    assert!(py["images"].as_u64().unwrap() > 0, "the events' images were checked");
    // Cut in the middle: Python's streaming reader reads the complete part.
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let py = read_with_python(&python, &cut, true);
    let ours = gsnav_recordings::Recording::open(&cut).unwrap();
    assert!(ours.cut.is_some() && ours.last_step() > 5);
    assert!(py["steps"].as_u64().unwrap() + 1 >= u64::from(ours.last_step()) && py["steps"].as_u64().unwrap() > 5, "{py}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every channel of every sample decodes in Python, the Foxglove ones with Foxglove's
/// published classes.
#[test]
fn python_decodes_every_channel_of_every_sample() {
    let Some(python) = python() else { return };
    let samples = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("samples");
    let mut n = 0;
    for entry in std::fs::read_dir(&samples).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "mcap") {
            continue;
        }
        let rec = gsnav_recordings::Recording::open(&path).unwrap();
        let total: usize = rec.channel_stats().unwrap().values().map(|c| c.0).sum();
        let py = read_with_python(&python, &path, false);
        assert_eq!(py["decoded"].as_u64().unwrap() as usize, total, "{}", path.display());
        assert!(py["channels"].as_object().unwrap().values().any(|c| c["schema"].as_str().unwrap().starts_with("foxglove.")), "{}", path.display());
        n += 1;
    }
    assert!(n >= 3, "{n} samples");
}

/// `tools/viser_replay.py --check` rebuilds the map at every step of every sample on its own
/// (numpy, from the keyframes and the per-step deltas in the JSON): its splat counts are
/// gsnav's `map_at`.
#[test]
fn the_viser_tool_rebuilds_the_map_at_every_step() {
    let Some(python) = python() else { return };
    let has_numpy = std::process::Command::new(&python).args(["-c", "import numpy"]).output().is_ok_and(|o| o.status.success());
    assert!(has_numpy || std::env::var_os("CI").is_none(), "numpy: scripts/test.sh installs it");
    if !has_numpy {
        eprintln!("SKIPPED the viser tool: no numpy");
        return;
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    for name in ["house1_chair_success.mcap", "house4_toilet_noisy.mcap"] {
        let path = root.join("samples").join(name);
        let out = std::process::Command::new(&python).arg(root.join("../tools/viser_replay.py")).arg(&path).arg("--check").output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let rec = gsnav_recordings::Recording::open(&path).unwrap();
        let counts = v["splats"].as_object().unwrap();
        assert_eq!(counts.len() as u32, rec.last_step(), "{name}");
        for (step, n) in counts {
            let step: u32 = step.parse().unwrap();
            assert_eq!(n.as_u64().unwrap() as usize, rec.map_at(step).unwrap().len(), "{name} step {step}");
        }
        assert_eq!(v["planning_steps"].as_array().unwrap().len(), rec.planning_steps().len());
    }
    // Served: the step slider moved through every step through viser's API, then stopped.
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let path = root.join("samples/house4_toilet_noisy.mcap");
    let out = std::process::Command::new(&python)
        .arg(root.join("../tools/viser_replay.py"))
        .arg(&path)
        .args(["--selftest", "--port", &port.to_string()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let last = String::from_utf8_lossy(&out.stdout).lines().last().unwrap_or_default().to_string();
    let v: serde_json::Value = serde_json::from_str(&last).unwrap();
    assert_eq!(v["shown"], v["steps"], "{v}");
}
