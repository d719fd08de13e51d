//! glibc malloc settings for gsnav's allocation pattern.
//!
//! The navigator allocates and frees grids of a few MiB many times a step (FMM fields, EDTs,
//! exploration maps, renders). With glibc's defaults, blocks above the dynamic mmap threshold
//! are mapped and unmapped each time, and freed memory at the top of the heap past the trim
//! threshold goes back to the kernel: the next allocation then page-faults every page in
//! again, which costs a 480x480 FMM about a third of its time. gsnav therefore keeps freed
//! memory: blocks up to 32 MiB (glibc's largest mmap threshold) come from the heap, and the
//! heap is trimmed only past 512 MiB free. `GSNAV_MALLOC_DEFAULTS=1` keeps glibc's defaults
//! (to compare: `GSNAV_MALLOC_DEFAULTS=1 gsnav bench perception`).

/// The environment variable that keeps glibc's defaults.
pub const DEFAULTS_VAR: &str = "GSNAV_MALLOC_DEFAULTS";

use std::sync::atomic::{AtomicBool, Ordering};

static APPLIED: AtomicBool = AtomicBool::new(false);

/// Applies the settings (once, at start, before any thread exists).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
pub fn keep_freed_memory() {
    if std::env::var_os(DEFAULTS_VAR).is_some_and(|v| v == "1") {
        return;
    }
    // SAFETY: mallopt only changes allocator parameters; it is called from main before any
    // other thread runs, as glibc asks.
    let applied = unsafe { libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20) == 1 && libc::mallopt(libc::M_TRIM_THRESHOLD, 512 << 20) == 1 };
    APPLIED.store(applied, Ordering::Relaxed);
}

/// Other platforms keep their allocator's defaults.
#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
pub fn keep_freed_memory() {}

/// Which settings are in force, for benchmark footers and JSON.
pub fn describe() -> String {
    if APPLIED.load(Ordering::Relaxed) {
        format!("glibc malloc keeps freed memory (mmap threshold 32 MiB, trim threshold 512 MiB; {DEFAULTS_VAR}=1 for glibc's defaults)")
    } else {
        "allocator: platform defaults".to_string()
    }
}
