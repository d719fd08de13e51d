//! `gsnav export rrd` (feature `rerun`): a sample recording as a Rerun file, checked by Rerun's
//! own tools from the `rerun-sdk` wheel (installed by the test command): `rerun rrd verify`
//! loads and interprets it, and `rerun rrd print` lists the camera, the map as Gaussian splats,
//! the trajectory, the planning images, the answer and the metrics.

#![cfg(feature = "rerun")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

fn rerun_cli() -> Option<PathBuf> {
    let venv = std::env::var_os("GSNAV_PYTHON").map(PathBuf::from).and_then(|p| p.parent().map(|d| d.join("rerun")));
    let cli = venv.filter(|p| p.exists());
    if cli.is_none() {
        assert!(std::env::var_os("CI").is_none(), "the rerun CLI (rerun-sdk in the test venv) is needed");
        eprintln!("SKIPPED: no rerun CLI beside $GSNAV_PYTHON");
    }
    cli
}

#[test]
fn a_recording_exports_to_rerun_and_rerun_reads_it() {
    let Some(rerun) = rerun_cli() else { return };
    let samples = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../recordings/samples");
    for entry in std::fs::read_dir(&samples).unwrap() {
        let sample = entry.unwrap().path();
        if sample.extension().is_some_and(|e| e == "mcap") {
            check_export(&rerun, &sample);
        }
    }
}

fn check_export(rerun: &std::path::Path, sample: &std::path::Path) {
    let out = std::env::temp_dir().join(format!("gsnav-export-{}-{}.rrd", std::process::id(), sample.file_stem().unwrap().to_string_lossy()));
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_gsnav")).args(["export", "rrd"]).arg(sample).arg(&out).arg("--overwrite").output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let verify = std::process::Command::new(rerun).args(["rrd", "verify"]).arg(&out).output().unwrap();
    assert!(verify.status.success(), "rerun rrd verify: {}{}", String::from_utf8_lossy(&verify.stdout), String::from_utf8_lossy(&verify.stderr));
    let print = std::process::Command::new(rerun).args(["rrd", "print"]).arg(&out).output().unwrap();
    assert!(print.status.success());
    let text = String::from_utf8_lossy(&print.stdout);
    for needle in
        ["/world/map", "GaussianSplats3D", "/world/camera", "Pinhole", "/world/trajectory", "/planning/composite", "/planning/answer", "/metrics/path_length_m"]
    {
        assert!(text.contains(needle), "{}: rerun rrd print shows no {needle}", sample.display());
    }
    let _ = std::fs::remove_file(&out);
}
