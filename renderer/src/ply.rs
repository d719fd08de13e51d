//! Gaussian splat PLY files in the INRIA layout (`x y z [nx ny nz] f_dc_0..2 f_rest_*
//! opacity scale_0..2 rot_0..3`), parsed by property name: any order, any scalar type,
//! unknown properties ignored, SH degree from the `f_rest` count (channel-major).
//! Binary little/big endian and ASCII bodies are read; files are written binary little endian.

use crate::gaussians::GaussianSet;
use crate::math::quat_to_rotation;
use crate::sh;
use std::io::Write;
use std::path::Path;

/// Everything that can be wrong with a PLY file, naming where.
#[derive(Debug, thiserror::Error)]
pub enum PlyError {
    #[error("cannot read {path}: {error}")]
    Io { path: String, error: std::io::Error },
    #[error("cannot write {path}: {error}")]
    Write { path: String, error: std::io::Error },
    #[error("not a PLY file: {0}")]
    NotPly(String),
    #[error("PLY header line {line}: {why}")]
    Header { line: usize, why: String },
    #[error("PLY has no 'vertex' element")]
    NoVertexElement,
    #[error("PLY vertex element lacks property '{0}' needed for Gaussian splats")]
    MissingProperty(String),
    #[error("PLY has {0} f_rest properties; a Gaussian PLY has 0, 9, 24 or 45 (SH degree 0-3)")]
    BadShCount(usize),
    #[error(
        "PLY body is truncated: the header declares {declared} vertices ({expected_bytes} bytes) but the file holds {actual_bytes} bytes, enough for {complete} complete vertices"
    )]
    Truncated { declared: usize, complete: usize, expected_bytes: usize, actual_bytes: usize },
    #[error("PLY body has {extra_bytes} bytes after the {declared} declared vertices: the vertex count in the header is wrong")]
    TrailingData { declared: usize, extra_bytes: usize },
    #[error("PLY ASCII body, vertex {index}: {why}")]
    Ascii { index: usize, why: String },
    #[error("splat {index}: property '{property}' is {value}")]
    NotFinite { index: usize, property: String, value: f32 },
    #[error("splat {index}: rotation quaternion (rot_0..3) is zero")]
    ZeroQuaternion { index: usize },
    #[error("{0}")]
    Unsupported(String),
}

/// What to do with splats carrying NaN, infinite (non-opacity) values or zero quaternions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum InvalidSplats {
    /// Fail with an error naming the first bad splat and property.
    #[default]
    Error,
    /// Drop them and count them in [`PlyRead::dropped`].
    Drop,
}

/// A loaded file with what the reader noticed.
#[derive(Clone, Debug)]
pub struct PlyRead {
    pub gaussians: GaussianSet,
    /// Splats dropped under [`InvalidSplats::Drop`].
    pub dropped: usize,
    /// Vertex properties that were present but not used.
    pub ignored_properties: Vec<String>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Format {
    Ascii,
    BinaryLe,
    BinaryBe,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }
    fn read(self, b: &[u8], le: bool) -> f64 {
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                if le { <$t>::from_le_bytes(a) } else { <$t>::from_be_bytes(a) }
            }};
        }
        match self {
            Self::I8 => f64::from(b[0] as i8),
            Self::U8 => f64::from(b[0]),
            Self::I16 => f64::from(get!(i16, 2)),
            Self::U16 => f64::from(get!(u16, 2)),
            Self::I32 => f64::from(get!(i32, 4)),
            Self::U32 => f64::from(get!(u32, 4)),
            Self::F32 => f64::from(get!(f32, 4)),
            Self::F64 => get!(f64, 8),
        }
    }
}

#[derive(Debug)]
struct Element {
    name: String,
    count: usize,
    props: Vec<(String, Scalar)>,
    has_list: bool,
}

struct Header {
    format: Format,
    elements: Vec<Element>,
    body_offset: usize,
}

fn parse_header(bytes: &[u8]) -> Result<Header, PlyError> {
    if !bytes.starts_with(b"ply") {
        return Err(PlyError::NotPly("the file does not start with 'ply'".into()));
    }
    let end_marker = b"end_header";
    let pos = bytes
        .windows(end_marker.len())
        .take(1 << 20)
        .position(|w| w == end_marker)
        .ok_or_else(|| PlyError::NotPly("no 'end_header' line in the first MiB".into()))?;
    let mut body_offset = pos + end_marker.len();
    // The header ends with "end_header\n" (or "\r\n").
    if bytes.get(body_offset) == Some(&b'\r') {
        body_offset += 1;
    }
    if bytes.get(body_offset) == Some(&b'\n') {
        body_offset += 1;
    }
    let text = std::str::from_utf8(&bytes[..pos]).map_err(|_| PlyError::NotPly("header is not ASCII".into()))?;
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let words: Vec<&str> = line.split_whitespace().collect();
        let header_err = |why: String| PlyError::Header { line: line_no, why };
        match words.first().copied() {
            None | Some("ply" | "comment" | "obj_info") => {}
            Some("format") => {
                format = Some(match words.get(1).copied() {
                    Some("ascii") => Format::Ascii,
                    Some("binary_little_endian") => Format::BinaryLe,
                    Some("binary_big_endian") => Format::BinaryBe,
                    other => return Err(header_err(format!("unknown format {other:?}"))),
                });
            }
            Some("element") => {
                let (Some(name), Some(count)) = (words.get(1), words.get(2)) else {
                    return Err(header_err(format!("malformed element line '{line}'")));
                };
                let count = count.parse::<usize>().map_err(|_| header_err(format!("element count '{count}' is not a number")))?;
                elements.push(Element { name: (*name).to_string(), count, props: Vec::new(), has_list: false });
            }
            Some("property") => {
                let Some(el) = elements.last_mut() else {
                    return Err(header_err("property before any element".into()));
                };
                if words.get(1) == Some(&"list") {
                    el.has_list = true;
                    continue;
                }
                let (Some(ty), Some(name)) = (words.get(1), words.get(2)) else {
                    return Err(header_err(format!("malformed property line '{line}'")));
                };
                let ty = Scalar::parse(ty).ok_or_else(|| header_err(format!("unknown property type '{ty}'")))?;
                el.props.push(((*name).to_string(), ty));
            }
            Some(other) => return Err(header_err(format!("unexpected keyword '{other}'"))),
        }
    }
    let format = format.ok_or_else(|| PlyError::Header { line: 2, why: "missing 'format' line".into() })?;
    Ok(Header { format, elements, body_offset })
}

/// Column indices of the properties a Gaussian needs.
struct Columns {
    mean: [usize; 3],
    dc: Option<[usize; 3]>,
    rgb_u8: Option<[usize; 3]>,
    rest: Vec<usize>,
    opacity: usize,
    scale: [usize; 3],
    rot: [usize; 4],
    label: Option<usize>,
    ignored: Vec<String>,
}

fn columns(el: &Element) -> Result<Columns, PlyError> {
    let find = |name: &str| el.props.iter().position(|(n, _)| n == name);
    let need = |name: &str| find(name).ok_or_else(|| PlyError::MissingProperty(name.to_string()));
    let mean = [need("x")?, need("y")?, need("z")?];
    let dc = match (find("f_dc_0"), find("f_dc_1"), find("f_dc_2")) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    let rgb_u8 = match (find("red"), find("green"), find("blue")) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    if dc.is_none() && rgb_u8.is_none() {
        return Err(PlyError::MissingProperty("f_dc_0".into()));
    }
    let mut rest = Vec::new();
    while let Some(i) = find(&format!("f_rest_{}", rest.len())) {
        rest.push(i);
    }
    let rest_total = el.props.iter().filter(|(n, _)| n.starts_with("f_rest_")).count();
    if rest_total != rest.len() || ![0, 9, 24, 45].contains(&rest.len()) {
        return Err(PlyError::BadShCount(rest_total));
    }
    let opacity = need("opacity")?;
    let scale = [need("scale_0")?, need("scale_1")?, need("scale_2")?];
    let rot = [need("rot_0")?, need("rot_1")?, need("rot_2")?, need("rot_3")?];
    let label = ["label", "semantic", "semantic_id", "class_id"].iter().find_map(|n| find(n));
    let mut used: Vec<usize> = mean.iter().chain(scale.iter()).chain(rot.iter()).copied().collect();
    used.extend(dc.iter().flatten());
    if dc.is_none() {
        used.extend(rgb_u8.iter().flatten());
    }
    used.extend(&rest);
    used.push(opacity);
    used.extend(label);
    let ignored = el.props.iter().enumerate().filter(|(i, _)| !used.contains(i)).map(|(_, (n, _))| n.clone()).collect();
    Ok(Columns { mean, dc, rgb_u8, rest, opacity, scale, rot, label, ignored })
}

/// Reads a Gaussian PLY file, failing on the first invalid splat.
pub fn read_ply(path: impl AsRef<Path>) -> Result<GaussianSet, PlyError> {
    read_ply_with(path, InvalidSplats::Error).map(|r| r.gaussians)
}

/// Reads a Gaussian PLY file with a policy for invalid splats.
pub fn read_ply_with(path: impl AsRef<Path>, invalid: InvalidSplats) -> Result<PlyRead, PlyError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|error| PlyError::Io { path: path.display().to_string(), error })?;
    parse_ply(&bytes, invalid)
}

/// Parses PLY bytes.
pub fn parse_ply(bytes: &[u8], invalid: InvalidSplats) -> Result<PlyRead, PlyError> {
    let header = parse_header(bytes)?;
    let vertex_pos = header.elements.iter().position(|e| e.name == "vertex").ok_or(PlyError::NoVertexElement)?;
    let el = &header.elements[vertex_pos];
    if el.has_list {
        return Err(PlyError::Unsupported("list properties on the vertex element are not supported".into()));
    }
    let cols = columns(el)?;
    let body = &bytes[header.body_offset.min(bytes.len())..];
    let n = el.count;
    let nprops = el.props.len();
    // A count no body can hold (sizes that overflow, rows beyond the file) is a truncated file,
    // found before anything is allocated for it.
    let impossible = || PlyError::Truncated { declared: n, complete: 0, expected_bytes: usize::MAX, actual_bytes: body.len() };
    let cells = n.checked_mul(nprops).ok_or_else(impossible)?;
    // Rows of f64 values, one per vertex.
    let mut values;
    match header.format {
        Format::BinaryLe | Format::BinaryBe => {
            let mut skip = 0usize;
            for e in &header.elements[..vertex_pos] {
                if e.has_list {
                    return Err(PlyError::Unsupported(format!("element '{}' with list properties before 'vertex'", e.name)));
                }
                skip = e.count.checked_mul(e.props.iter().map(|(_, t)| t.size()).sum::<usize>()).and_then(|b| b.checked_add(skip)).ok_or_else(impossible)?;
            }
            let stride: usize = el.props.iter().map(|(_, t)| t.size()).sum();
            let expected = n.checked_mul(stride).and_then(|b| b.checked_add(skip)).ok_or_else(impossible)?;
            if body.len() < expected {
                return Err(PlyError::Truncated {
                    declared: n,
                    complete: body.len().saturating_sub(skip) / stride.max(1),
                    expected_bytes: expected,
                    actual_bytes: body.len(),
                });
            }
            let later_elements = &header.elements[vertex_pos + 1..];
            if later_elements.is_empty() && body.len() > expected {
                return Err(PlyError::TrailingData { declared: n, extra_bytes: body.len() - expected });
            }
            values = vec![0.0f64; cells];
            let le = header.format == Format::BinaryLe;
            let offsets: Vec<usize> = el
                .props
                .iter()
                .scan(0, |o, (_, t)| {
                    let here = *o;
                    *o += t.size();
                    Some(here)
                })
                .collect();
            for (i, row) in values.chunks_mut(nprops).enumerate() {
                let rec = &body[skip + i * stride..skip + (i + 1) * stride];
                for (p, v) in row.iter_mut().enumerate() {
                    *v = el.props[p].1.read(&rec[offsets[p]..], le);
                }
            }
        }
        Format::Ascii => {
            let text = std::str::from_utf8(body).map_err(|_| PlyError::Ascii { index: 0, why: "body is not text".into() })?;
            let mut lines = text.lines().filter(|l| !l.trim().is_empty());
            for e in &header.elements[..vertex_pos] {
                // Stops at the end of the text, whatever the count says.
                lines.by_ref().take(e.count).for_each(drop);
            }
            let available = lines.clone().count();
            if available < n {
                return Err(PlyError::Truncated { declared: n, complete: available, expected_bytes: 0, actual_bytes: body.len() });
            }
            values = vec![0.0f64; cells];
            for (i, row) in values.chunks_mut(nprops).enumerate() {
                let line = lines.next().ok_or(PlyError::Truncated { declared: n, complete: i, expected_bytes: 0, actual_bytes: body.len() })?;
                let mut words = line.split_whitespace();
                for v in row.iter_mut() {
                    let w = words.next().ok_or_else(|| PlyError::Ascii { index: i, why: format!("expected {nprops} values in '{line}'") })?;
                    *v = w.parse::<f64>().map_err(|_| PlyError::Ascii { index: i, why: format!("'{w}' is not a number") })?;
                }
                // A longer row means the header and the body disagree on the properties.
                if words.next().is_some() {
                    return Err(PlyError::Ascii { index: i, why: format!("more than the {nprops} declared values in '{line}'") });
                }
            }
            // As in binary: text after the last vertex, when no element follows, means the count is wrong.
            // Blank lines were filtered out above, so a final newline or empty line is fine.
            if header.elements[vertex_pos + 1..].is_empty()
                && let Some(first) = lines.next()
            {
                let start = first.as_ptr().addr() - text.as_ptr().addr();
                return Err(PlyError::TrailingData { declared: n, extra_bytes: text[start..].trim_end().len() });
            }
        }
    }
    build(el, &cols, &values, invalid)
}

fn build(el: &Element, cols: &Columns, values: &[f64], invalid: InvalidSplats) -> Result<PlyRead, PlyError> {
    let nprops = el.props.len();
    let n = el.count;
    let rest_per_channel = cols.rest.len() / 3;
    let degree = match rest_per_channel {
        0 => 0,
        3 => 1,
        8 => 2,
        _ => 3,
    };
    let k = sh::coeff_count(degree);
    let mut g = GaussianSet::with_sh_degree(degree);
    g.means.reserve(n);
    g.sh.reserve(n * k);
    let mut labels = cols.label.map(|_| Vec::with_capacity(n));
    let mut dropped = 0usize;
    for i in 0..n {
        let row = &values[i * nprops..(i + 1) * nprops];
        let get = |c: usize| row[c] as f32;
        let check = |c: usize, allow_inf: bool| -> Result<f32, PlyError> {
            let v = get(c);
            if v.is_nan() || (!allow_inf && v.is_infinite()) { Err(PlyError::NotFinite { index: i, property: el.props[c].0.clone(), value: v }) } else { Ok(v) }
        };
        let splat = (|| -> Result<_, PlyError> {
            let mean = [check(cols.mean[0], false)?, check(cols.mean[1], false)?, check(cols.mean[2], false)?];
            let rot = [check(cols.rot[0], false)?, check(cols.rot[1], false)?, check(cols.rot[2], false)?, check(cols.rot[3], false)?];
            if quat_to_rotation(rot).is_none() {
                return Err(PlyError::ZeroQuaternion { index: i });
            }
            let scale = [check(cols.scale[0], false)?, check(cols.scale[1], false)?, check(cols.scale[2], false)?];
            let opacity = check(cols.opacity, true)?;
            let mut coeffs = vec![[0.0f32; 3]; k];
            if let Some(dc) = cols.dc {
                coeffs[0] = [check(dc[0], false)?, check(dc[1], false)?, check(dc[2], false)?];
            } else if let Some(rgb) = cols.rgb_u8 {
                coeffs[0] = sh::dc_from_rgb([get(rgb[0]) / 255.0, get(rgb[1]) / 255.0, get(rgb[2]) / 255.0]);
            }
            // f_rest is channel-major: all R coefficients (bands 1..), then G, then B.
            for ch in 0..3 {
                for j in 0..rest_per_channel {
                    coeffs[1 + j][ch] = check(cols.rest[ch * rest_per_channel + j], false)?;
                }
            }
            Ok((mean, rot, scale, opacity, coeffs))
        })();
        match splat {
            Ok((mean, rot, scale, opacity, coeffs)) => {
                g.means.push(mean);
                g.rotations.push(rot);
                g.log_scales.push(scale);
                g.opacity_logits.push(opacity);
                g.sh.extend_from_slice(&coeffs);
                if let (Some(l), Some(c)) = (&mut labels, cols.label) {
                    l.push(row[c].max(0.0) as u32);
                }
            }
            Err(e) => match invalid {
                InvalidSplats::Error => return Err(e),
                InvalidSplats::Drop => dropped += 1,
            },
        }
    }
    g.labels = labels;
    Ok(PlyRead { gaussians: g, dropped, ignored_properties: cols.ignored.clone() })
}

/// Writes a Gaussian set as a binary little-endian INRIA PLY (normals written as zero; labels,
/// if any, as a `uint label` property).
pub fn write_ply(path: impl AsRef<Path>, g: &GaussianSet) -> Result<(), PlyError> {
    let path = path.as_ref();
    let bytes = ply_bytes(g);
    std::fs::File::create(path).and_then(|mut f| f.write_all(&bytes)).map_err(|error| PlyError::Write { path: path.display().to_string(), error })
}

/// The bytes [`write_ply`] writes.
#[must_use]
pub fn ply_bytes(g: &GaussianSet) -> Vec<u8> {
    let k = g.coeffs_per_splat();
    let rest = (k - 1) * 3;
    let mut header = String::from("ply\nformat binary_little_endian 1.0\ncomment written by gsnav\n");
    header += &format!("element vertex {}\n", g.len());
    for name in ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"] {
        header += &format!("property float {name}\n");
    }
    for j in 0..rest {
        header += &format!("property float f_rest_{j}\n");
    }
    for name in ["opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"] {
        header += &format!("property float {name}\n");
    }
    if g.labels.is_some() {
        header += "property uint label\n";
    }
    header += "end_header\n";
    let mut out = header.into_bytes();
    let per = (17 + rest) * 4 + if g.labels.is_some() { 4 } else { 0 };
    out.reserve(per * g.len());
    let put = |v: f32, out: &mut Vec<u8>| out.extend_from_slice(&v.to_le_bytes());
    for i in 0..g.len() {
        for v in g.means[i] {
            put(v, &mut out);
        }
        for _ in 0..3 {
            put(0.0, &mut out);
        }
        let c = g.sh_of(i);
        for v in c[0] {
            put(v, &mut out);
        }
        for ch in 0..3 {
            for coeff in &c[1..] {
                put(coeff[ch], &mut out);
            }
        }
        put(g.opacity_logits[i], &mut out);
        for v in g.log_scales[i] {
            put(v, &mut out);
        }
        for v in g.rotations[i] {
            put(v, &mut out);
        }
        if let Some(labels) = &g.labels {
            out.extend_from_slice(&labels[i].to_le_bytes());
        }
    }
    out
}
