//! A VLM episode (planner and verifier against the loopback mock, `scripts/mock_vlm.py`)
//! recorded, then run again from its recording with `--planner replay --verifier replay` after
//! the mock is gone: the same actions, the same result, no calls.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::BufRead;

fn run(args: &[&str]) -> String {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gsnav")).args(args).env("VLLM_API_KEY", "none").output().unwrap();
    assert!(out.status.success(), "gsnav {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

fn result_lines(stdout: &str) -> Vec<String> {
    stdout.lines().filter(|l| l.starts_with("actions") || l.starts_with("{\"episode_id\"")).map(str::to_string).collect()
}

#[test]
fn a_recorded_vlm_episode_replays_without_calls() {
    let Ok(mut mock) = std::process::Command::new("python3")
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/../scripts/mock_vlm.py"))
        .arg("0")
        .stdout(std::process::Stdio::piped())
        .spawn()
    else {
        assert!(std::env::var_os("CI").is_none(), "python3 is needed for the VLM mock");
        eprintln!("SKIPPED: no python3 for scripts/mock_vlm.py");
        return;
    };
    let mut line = String::new();
    std::io::BufReader::new(mock.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let port: u16 = line.trim().strip_prefix("ready on ").expect("the mock says its port").parse().unwrap();
    let dir = std::env::temp_dir().join(format!("gsnav-vlm-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (a, b) = (dir.join("a.mcap"), dir.join("b.mcap"));
    let (a_png, b_png) = (dir.join("a.png"), dir.join("b.png"));
    let url = format!("http://127.0.0.1:{port}/v1");
    let common = ["run", "--house", "5", "--target", "chair", "--size", "96x72", "--max-steps", "150", "--overwrite"];
    let vlm = [
        &common[..],
        &["--planner", "vlm", "--verifier", "vlm", "--vlm-url", &url, "--vlm-model", "mock", "--record", a.to_str().unwrap(), "--out"],
        &[a_png.to_str().unwrap()],
    ]
    .concat();
    let first = run(&vlm);
    let _ = mock.kill();
    let _ = mock.wait();
    let rec = gsnav_recordings::Recording::open(&a).unwrap();
    assert!(!rec.verification_steps().is_empty(), "the episode re-verified a candidate with the VLM verifier");
    let replay = [
        &common[..],
        &["--planner", "replay", "--verifier", "replay", "--replay", a.to_str().unwrap(), "--record", b.to_str().unwrap(), "--out"],
        &[b_png.to_str().unwrap()],
    ]
    .concat();
    let second = run(&replay);
    assert_eq!(result_lines(&first), result_lines(&second), "the replayed episode acts as the recorded one");
    assert_eq!(result_lines(&first).len(), 2, "{first}");
    let _ = std::fs::remove_dir_all(&dir);
}
