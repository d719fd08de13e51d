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
