//! Image and array writers shared by the subcommands.

use anyhow::{Context, Result};
use std::io::Write;
use std::path::Path;

/// Reads a splat PLY. A format error is reported as "loading PATH: ..." (the PLY errors do not
/// name the file); an I/O error already names it.
pub fn read_ply(path: &Path) -> Result<gsnav_renderer::GaussianSet> {
    gsnav_renderer::ply::read_ply(path).map_err(|e| match e {
        gsnav_renderer::ply::PlyError::Io { .. } => anyhow::Error::from(e),
        other => anyhow::Error::from(other).context(format!("loading {}", path.display())),
    })
}

/// Writes 8-bit RGB pixels as PNG.
pub fn write_rgb_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    write_png(path, width, height, png::ColorType::Rgb, png::BitDepth::Eight, rgb)
}

/// Writes 8-bit grey pixels as PNG.
pub fn write_grey_png(path: &Path, width: u32, height: u32, grey: &[u8]) -> Result<()> {
    write_png(path, width, height, png::ColorType::Grayscale, png::BitDepth::Eight, grey)
}

/// Writes 16-bit grey values as PNG (big-endian samples, as PNG stores them).
pub fn write_grey16_png(path: &Path, width: u32, height: u32, values: &[u16]) -> Result<()> {
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_be_bytes()).collect();
    write_png(path, width, height, png::ColorType::Grayscale, png::BitDepth::Sixteen, &bytes)
}

fn write_png(path: &Path, width: u32, height: u32, colour: png::ColorType, depth: png::BitDepth, data: &[u8]) -> Result<()> {
    let file = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    encoder.set_color(colour);
    encoder.set_depth(depth);
    let mut writer = encoder.write_header().with_context(|| format!("cannot write PNG header to {}", path.display()))?;
    writer.write_image_data(data).with_context(|| format!("cannot write PNG data to {}", path.display()))?;
    writer.finish().with_context(|| format!("cannot finish {}", path.display()))?;
    Ok(())
}

/// Writes a float32 array as NumPy `.npy` (version 1.0, little endian, C order).
pub fn write_npy_f32(path: &Path, shape: &[usize], values: &[f32]) -> Result<()> {
    anyhow::ensure!(shape.iter().product::<usize>() == values.len(), "npy shape {shape:?} does not match {} values", values.len());
    let shape_txt = match shape {
        [n] => format!("({n},)"),
        _ => format!("({})", shape.iter().map(ToString::to_string).collect::<Vec<_>>().join(", ")),
    };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape_txt}, }}");
    // Pad so that magic (6) + version (2) + length (2) + header + '\n' is a multiple of 64.
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + values.len() * 4);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::File::create(path).and_then(|mut f| f.write_all(&out)).with_context(|| format!("cannot write {}", path.display()))
}

/// Parses "a,b,c" into floats, naming the flag on error.
pub fn parse_floats<const N: usize>(flag: &str, text: &str) -> Result<[f32; N]> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    anyhow::ensure!(parts.len() == N, "{flag} needs {N} comma-separated numbers, got '{text}'");
    let mut out = [0.0f32; N];
    for (o, p) in out.iter_mut().zip(&parts) {
        *o = p.parse::<f32>().with_context(|| format!("{flag}: '{p}' is not a number"))?;
        anyhow::ensure!(o.is_finite(), "{flag}: '{p}' is not finite");
    }
    Ok(out)
}

/// Checks a command's output files before any work starts: no two flags name the same file,
/// none exists already (non-empty) unless `overwrite`, none is a folder, and each one's folder
/// exists and can be written (a probe file is created and removed). `outputs` pairs each flag
/// with its path (`None`: not given).
pub fn check_outputs(outputs: &[(&str, Option<&Path>)], overwrite: bool) -> Result<()> {
    let given: Vec<(&str, &Path)> = outputs.iter().filter_map(|(f, p)| p.map(|p| (*f, p))).collect();
    for (i, (fa, a)) in given.iter().enumerate() {
        for (fb, b) in &given[i + 1..] {
            anyhow::ensure!(!same_file(a, b), "{fa} and {fb} name the same file ({}): give each output its own path", a.display());
        }
    }
    for (flag, path) in &given {
        check_output(flag, path, overwrite)?;
    }
    Ok(())
}

/// One output file: see [`check_outputs`].
pub fn check_output(flag: &str, path: &Path, overwrite: bool) -> Result<()> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_dir() => anyhow::bail!("{flag} {} is a folder, not a file", path.display()),
        Ok(m) if m.is_file() && m.len() > 0 && !overwrite => {
            anyhow::bail!("{flag} {} already exists: pass --overwrite to replace it", path.display())
        }
        _ => {}
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    anyhow::ensure!(dir.is_dir(), "{flag} {}: the folder {} does not exist", path.display(), dir.display());
    let probe = dir.join(format!(".gsnav-write-check-{}", std::process::id()));
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
        .map(drop)
        .and_then(|()| std::fs::remove_file(&probe))
        .with_context(|| format!("{flag} {}: cannot write into {}", path.display(), dir.display()))
}

/// An output folder (`--frames`): created if missing and writable; refused when it already
/// holds files whose names start with `prefix` (what the command would write) unless `overwrite`.
pub fn check_output_dir(flag: &str, dir: &Path, prefix: &str, overwrite: bool) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("{flag}: cannot create {}", dir.display()))?;
    if !overwrite {
        let clash = std::fs::read_dir(dir)
            .with_context(|| format!("{flag}: cannot read {}", dir.display()))?
            .filter_map(std::result::Result::ok)
            .find(|e| e.file_name().to_string_lossy().starts_with(prefix));
        if let Some(e) = clash {
            anyhow::bail!(
                "{flag} {} already holds {} (and perhaps more of a run's images): pass --overwrite to replace them",
                dir.display(),
                e.file_name().to_string_lossy()
            );
        }
    }
    check_output(flag, &dir.join(".gsnav-probe"), true)
}

/// Whether two paths name the same file: by device and inode when both exist, else by the
/// canonical folder and the file name.
#[must_use]
pub fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    if let (Ok(ma), Ok(mb)) = (std::fs::metadata(a), std::fs::metadata(b)) {
        use std::os::unix::fs::MetadataExt as _;
        return ma.dev() == mb.dev() && ma.ino() == mb.ino();
    }
    let canonical = |p: &Path| -> Option<std::path::PathBuf> {
        if let Ok(c) = p.canonicalize() {
            return Some(c);
        }
        let dir = match p.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        Some(dir.canonicalize().ok()?.join(p.file_name()?))
    };
    match (canonical(a), canonical(b)) {
        (Some(x), Some(y)) => x == y,
        _ => a == b,
    }
}

/// An exclusive advisory lock on `<path>.lock`, held while a run writes `path` (a second
/// gsnav writing the same results file is refused); the lock file is removed on drop.
#[derive(Debug)]
pub struct OutputLock {
    path: std::path::PathBuf,
    _file: std::fs::File,
}

/// Locks `path` for this process ([`OutputLock`]).
pub fn lock_output(flag: &str, path: &Path) -> Result<OutputLock> {
    let mut name = path.as_os_str().to_owned();
    name.push(".lock");
    let lock_path = std::path::PathBuf::from(name);
    let file = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(false)
        .open(&lock_path)
        .with_context(|| format!("cannot create the lock file {}", lock_path.display()))?;
    match file.try_lock() {
        Ok(()) => Ok(OutputLock { path: lock_path, _file: file }),
        Err(std::fs::TryLockError::WouldBlock) => {
            anyhow::bail!("{flag} {} is being written by another gsnav (lock file {})", path.display(), lock_path.display())
        }
        Err(std::fs::TryLockError::Error(e)) => Err(e).with_context(|| format!("cannot lock {}", lock_path.display())),
    }
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn temp_dir(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("gsnav-io-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// Existing outputs need --overwrite, two flags cannot name one file (also through `./`
    /// or a hard link), a missing or unwritable folder is refused before any work, and a
    /// second lock on one results file is refused while the first is held.
    #[test]
    fn outputs_are_checked_before_the_work() {
        let d = temp_dir("outputs");
        let a = d.join("a.jsonl");
        std::fs::write(&a, "keep\n").unwrap();
        let err = format!("{:#}", check_outputs(&[("--out", Some(&a))], false).unwrap_err());
        assert!(err.contains("--out") && err.contains("--overwrite"), "{err}");
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "keep\n");
        check_outputs(&[("--out", Some(&a))], true).unwrap();
        let dotted = d.join(".").join("a.jsonl");
        let err = format!("{:#}", check_outputs(&[("--out", Some(&a)), ("--decisions", Some(&dotted))], true).unwrap_err());
        assert!(err.contains("same file"), "{err}");
        let linked = d.join("linked.jsonl");
        std::fs::hard_link(&a, &linked).unwrap();
        assert!(same_file(&a, &linked));
        let new = d.join("new.png");
        assert!(!same_file(&a, &new) && same_file(&new, &d.join(".").join("new.png")));
        let err = format!("{:#}", check_outputs(&[("--out", Some(&d.join("missing").join("x.png")))], false).unwrap_err());
        assert!(err.contains("does not exist"), "{err}");
        let err = format!("{:#}", check_outputs(&[("--out", Some(Path::new("/proc/x.png")))], false).unwrap_err());
        assert!(err.contains("cannot write into /proc"), "{err}");
        let frames = d.join("frames");
        check_output_dir("--frames", &frames, "step_", false).unwrap();
        std::fs::write(frames.join("step_007_X.png"), "x").unwrap();
        assert!(format!("{:#}", check_output_dir("--frames", &frames, "step_", false).unwrap_err()).contains("step_007_X.png"));
        check_output_dir("--frames", &frames, "step_", true).unwrap();
        let held = lock_output("--out", &a).unwrap();
        let err = format!("{:#}", lock_output("--out", &a).unwrap_err());
        assert!(err.contains("another gsnav"), "{err}");
        drop(held);
        lock_output("--out", &a).unwrap();
        let _ = std::fs::remove_dir_all(&d);
    }
}
