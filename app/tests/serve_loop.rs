//! The navigator as a service: `gsnav serve --sim` (the environment) and `gsnav serve` (the
//! navigator) in two processes, driven by the Python client (`python/examples/sim_episode.py`),
//! run house 1's episode exactly as `gsnav run` does in one: the same actions, the same result.
//! Also the Python adapter's tests (`python/tests`: the Habitat pose convention).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::BufRead;
use std::process::{Child, Command, Stdio};

struct Server(Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn serve(extra: &[&str]) -> (Server, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_gsnav")).args(["serve", "--addr", "127.0.0.1:0"]).args(extra).stdout(Stdio::piped()).spawn().unwrap();
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let url = line.trim().strip_prefix("serving on ").expect("gsnav serve says where").to_string();
    (Server(child), url)
}

fn python_ok() -> bool {
    let ok = Command::new("python3").arg("--version").output().is_ok_and(|o| o.status.success());
    if !ok {
        assert!(std::env::var_os("CI").is_none(), "python3 is needed");
        eprintln!("SKIPPED: no python3");
    }
    ok
}

/// `gsnav run`'s actions (in the service's letters: turns are L and R whatever their cause) and
/// its result line, for one episode.
fn gsnav_run(house: &str, target: &str, size: &str, max_steps: &str) -> (String, serde_json::Value) {
    let png = std::env::temp_dir().join(format!("gsnav-serve-{}-{house}.png", std::process::id()));
    let run = Command::new(env!("CARGO_BIN_EXE_gsnav"))
        .args(["run", "--house", house, "--target", target, "--size", size, "--max-steps", max_steps, "--overwrite", "--out"])
        .arg(&png)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let _ = std::fs::remove_file(&png);
    let stdout = String::from_utf8(run.stdout).unwrap();
    let result: serde_json::Value = serde_json::from_str(stdout.lines().find(|l| l.starts_with("{\"episode_id\"")).unwrap()).unwrap();
    // `gsnav run` tells turns apart by why they were made (l/r looking around, </> in place).
    let letters: String = stdout
        .lines()
        .find_map(|l| l.strip_prefix("actions ").and_then(|l| l.rsplit_once(": ")).map(|(_, a)| a.to_string()))
        .unwrap()
        .chars()
        .map(|c| match c {
            'l' | '<' => 'L',
            'r' | '>' => 'R',
            c => c,
        })
        .collect();
    (letters, result)
}

#[test]
fn the_loop_across_processes_acts_as_gsnav_run() {
    if !python_ok() {
        return;
    }
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let (_nav, nav_url) = serve(&[]);
    let (_sim, sim_url) = serve(&["--sim"]);
    let out = Command::new("python3")
        .arg(format!("{root}/python/examples/sim_episode.py"))
        .args([&nav_url, &sim_url, "--house", "1", "--target", "chair", "--size", "96x72", "--max-steps", "120"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let served: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let (letters, result) = gsnav_run("1", "chair", "96x72", "120");
    assert_eq!(served["actions"].as_str().unwrap(), letters);
    assert_eq!(served["result"], result);
}

#[test]
fn the_python_adapter_tests_pass() {
    if !python_ok() {
        return;
    }
    let out = Command::new("python3").args(["-m", "unittest", "discover", "-s", concat!(env!("CARGO_MANIFEST_DIR"), "/../python/tests")]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

/// Bad requests get an error naming the problem, and the server keeps serving.
#[test]
fn bad_requests_are_named() {
    let (_nav, url) = serve(&[]);
    let post = |path: &str, body: &str| {
        use std::io::{Read, Write};
        let addr = url.strip_prefix("http://").unwrap();
        let mut s = std::net::TcpStream::connect(addr).unwrap();
        write!(s, "POST {path} HTTP/1.1\r\nHost: x\r\nContent-Length: {}\r\n\r\n{body}", body.len()).unwrap();
        let mut reply = String::new();
        s.read_to_string(&mut reply).unwrap();
        reply
    };
    assert!(post("/step", "{}").contains("step before reset"));
    assert!(post("/reset", "{}").contains("target"));
    assert!(post("/reset", "not json").contains("not JSON"));
    assert!(post("/nope", "{}").contains("serves POST /reset"));
    let ok = post("/reset", r#"{"target": "chair"}"#);
    assert!(ok.starts_with("HTTP/1.1 200") && ok.contains("prior"), "{ok}");
    assert!(post("/step", r#"{"observation": {"rgb": 1}}"#).contains("observation"));
    // A real observation (from the simulator's side), then damaged: a wrong image size, a NaN
    // pose; each is refused by name and the service goes on.
    let (_sim, sim_url) = serve(&["--sim"]);
    let addr = sim_url.strip_prefix("http://").unwrap().to_string();
    let sim_post = |path: &str, body: &str| {
        use std::io::{Read, Write};
        let mut s = std::net::TcpStream::connect(&addr).unwrap();
        write!(s, "POST {path} HTTP/1.1\r\nContent-Length: {}\r\n\r\n{body}", body.len()).unwrap();
        let mut reply = String::new();
        s.read_to_string(&mut reply).unwrap();
        reply
    };
    let reply = sim_post("/reset", r#"{"house": 1, "target": "chair", "size": "64x48"}"#);
    let body: serde_json::Value = serde_json::from_str(reply.split("\r\n\r\n").nth(1).unwrap()).unwrap();
    let mut obs = body["observation"].clone();
    obs["intrinsics"]["width"] = 80.into();
    let err = post("/step", &serde_json::json!({"observation": obs}).to_string());
    assert!(err.contains("rgb is 64x48, the intrinsics 80x48"), "{err}");
    let mut obs = body["observation"].clone();
    obs["world_from_camera"]["translation"][0] = serde_json::Value::Null;
    let err = post("/step", &serde_json::json!({"observation": obs}).to_string());
    assert!(err.contains("HTTP/1.1 400"), "{err}");
    // A connection closed mid-request does not stop the service.
    drop(std::net::TcpStream::connect(url.strip_prefix("http://").unwrap()).unwrap());
    let ok = post("/step", &serde_json::json!({"observation": body["observation"]}).to_string());
    assert!(ok.starts_with("HTTP/1.1 200") && ok.contains("habitat_action"), "{ok}");
    assert!(sim_post("/step", r#"{"action": "jump"}"#).contains("none of Stop"));
}

/// The test venv's Python with numpy, or None (a skip outside CI).
fn numpy_python() -> Option<std::path::PathBuf> {
    let python = std::env::var_os("GSNAV_PYTHON").map(std::path::PathBuf::from).filter(|p| p.exists());
    let python = python.filter(|p| Command::new(p).args(["-c", "import numpy"]).output().is_ok_and(|o| o.status.success()));
    if python.is_none() {
        assert!(std::env::var_os("CI").is_none(), "the test venv's Python with numpy is needed");
        eprintln!("SKIPPED: no Python with numpy ($GSNAV_PYTHON)");
    }
    python
}

/// `python/examples/habitat_sim_episode.py` against a fresh pair of services: its JSON line.
fn habitat_episode(python: &std::path::Path, args: &[&str]) -> serde_json::Value {
    let (_nav, nav_url) = serve(&[]);
    let (_sim, sim_url) = serve(&["--sim"]);
    let out = Command::new(python)
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/../python/examples/habitat_sim_episode.py"))
        .args([&nav_url, &sim_url, "--check-poses"])
        .args(args)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Through the Habitat adapter: gsnav's simulator seen as habitat-lab's sensors (rgb, depth,
/// gps, compass, objectgoal, with habitat-lab's HeadingSensor and a semantic sensor), driven by
/// `GsnavHabitatAgent`, runs each episode to `gsnav run`'s outcome: the same actions and the
/// same result line. At every step the pose the adapter builds from GPS, compass, heading and
/// its tilt count is the simulator's camera pose in the adapter's frame.
#[test]
fn the_habitat_adapter_runs_episodes_as_gsnav_run() {
    let Some(python) = numpy_python() else { return };
    for (house, target, size, max_steps) in [("1", "chair", "96x72", "120"), ("3", "toilet", "128x96", "200")] {
        let v = habitat_episode(&python, &["--house", house, "--target", target, "--size", size, "--max-steps", max_steps, "--sensors", "heading,semantic"]);
        assert!(v["worst_pose_error"].as_f64().unwrap() < 1e-4, "{v}");
        let (letters, result) = gsnav_run(house, target, size, max_steps);
        assert_eq!(v["actions"].as_str().unwrap(), letters, "house {house}");
        assert_eq!(v["result"], result, "house {house}");
    }
}

/// Without the optional sensors the adapter's frame is habitat's start frame: its poses are the
/// simulator's moved into that frame.
#[test]
fn the_habitat_adapter_rebuilds_start_frame_poses() {
    let Some(python) = numpy_python() else { return };
    let v = habitat_episode(&python, &["--size", "96x72", "--max-steps", "40"]);
    assert!(v["worst_pose_error"].as_f64().unwrap() < 1e-4, "{v}");
    assert_eq!(v["result"]["steps"].as_u64().unwrap(), 40, "{v}");
}
