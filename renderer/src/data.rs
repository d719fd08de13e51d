//! Locating the third-party data set (`shared/data`) that tests and benchmarks read by path.

use std::path::PathBuf;

/// The data folder: `$GSNAV_DATA_DIR` if set, else `../shared/data` beside the workspace.
#[must_use]
pub fn shared_data_dir() -> Option<PathBuf> {
    if let Some(dir) = std::env::var_os("GSNAV_DATA_DIR") {
        return Some(PathBuf::from(dir));
    }
    let workspace = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let candidates = [workspace.join("../shared/data"), PathBuf::from("../shared/data")];
    candidates.into_iter().find(|p| p.is_dir()).and_then(|p| p.canonicalize().ok())
}

/// For tests: the data folder, or `None` after printing why the test is skipped. Under CI
/// (`CI` set) a missing folder is a failure, since CI always has the data.
///
/// # Panics
/// When running under CI and the data folder is missing.
#[must_use]
pub fn data_dir_or_skip(what: &str) -> Option<PathBuf> {
    match shared_data_dir() {
        Some(d) if d.is_dir() => Some(d),
        _ => {
            assert!(std::env::var_os("CI").is_none(), "{what}: ../shared/data (or $GSNAV_DATA_DIR) is missing, and CI must have it");
            eprintln!("SKIPPED {what}: ../shared/data not found (set GSNAV_DATA_DIR to run it)");
            None
        }
    }
}
