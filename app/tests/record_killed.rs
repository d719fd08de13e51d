//! `gsnav run --record` killed with SIGKILL in the middle of the episode: the recording keeps
//! every step before the one being written (each step's chunk is closed when the next starts),
//! for gsnav's reader and for Python's streaming `mcap` reader.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::{Duration, Instant};

#[test]
fn a_killed_recording_keeps_every_step_but_the_last() {
    let dir = std::env::temp_dir().join(format!("gsnav-killed-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let rec = dir.join("ep.mcap");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_gsnav"))
        .args(["run", "--house", "3", "--target", "bed", "--size", "160x120", "--max-steps", "500", "--record"])
        .arg(&rec)
        .arg("--out")
        .arg(dir.join("ep.png"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Kill it once a few steps' chunks are on disk (or when it is about to finish anyway).
    let start = Instant::now();
    while std::fs::metadata(&rec).map_or(0, |m| m.len()) < 400_000 && start.elapsed() < Duration::from_mins(1) {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let killed = child.try_wait().unwrap().is_none();
    child.kill().unwrap(); // SIGKILL on Unix: no destructor, no summary, no footer
    child.wait().unwrap();
    let r = gsnav_recordings::Recording::open(&rec).unwrap();
    if killed {
        assert!(r.cut.is_some(), "a killed recording says it was cut");
    }
    let last = r.last_step();
    eprintln!("killed: {killed}, {last} steps read, cut: {:?}", r.cut);
    assert!(last >= 3, "{last} steps read");
    for step in 1..last {
        let events = r.events_at(step).unwrap();
        assert!(events.iter().any(|e| matches!(e, gsnav_core::navigator::NavEvent::Acted { .. })), "step {step} of {last} is complete");
    }
    r.map_at(last.saturating_sub(1).max(1)).unwrap();
    // Python's streaming reader (when the test command's venv is there) reads it too.
    let python = std::env::var_os("GSNAV_PYTHON").map(std::path::PathBuf::from);
    if let Some(py) = python.filter(|p| p.exists()) {
        let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/read_recording.py");
        let out = std::process::Command::new(py).arg(script).arg(&rec).arg("--stream").output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert!(v["steps"].as_u64().unwrap() + 1 >= u64::from(last.saturating_sub(1)), "python read {v}, gsnav {last} steps");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
