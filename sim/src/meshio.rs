//! Mesh scenes: PLY (ASCII and binary), OBJ and GLB (glTF 2.0 binary) files as environments.
//!
//! A loaded mesh is turned into a [`Scene`]: its up axis is brought to +Y, the floor height is
//! found as the height with the most upward-facing area (in the lower half of the mesh), floor
//! cells (5 cm) are those under upward-facing triangles near that height, and obstacle cells are
//! those where any surface lies between `max_climb_m` and `agent_height_m` above the floor
//! (sampled every 2.5 cm on each triangle). An optional JSON file lists objects (category and
//! box, in the scene's Y-up frame); triangles whose centroid lies in an object's box get its
//! semantic id. Bad files give a [`MeshError`] saying what is wrong and where.
//!
//! GLB support: triangle primitives with POSITION, optional COLOR_0 and indices, node
//! transforms (matrix or TRS), material `baseColorFactor`. Textures are not decoded (surfaces
//! show the base colour factor); Draco/meshopt compression, sparse accessors and external
//! buffers are rejected with a clear error.

use crate::mesh::{Aabb, Material, Pattern, TriangleMesh};
use crate::scene::{Floor, Instance, Rect, Scene};
use nalgebra::{Matrix4, Point3, Quaternion, UnitQuaternion, Vector3};
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    #[error("cannot read {path}: {error}")]
    Io { path: String, error: std::io::Error },
    #[error("{path} is not a valid {format} file: {why}")]
    Format { path: String, format: &'static str, why: String },
    #[error("{path}: {what} is not supported")]
    Unsupported { path: String, what: String },
    #[error("{path}: unknown mesh file extension (expected .ply, .obj or .glb)")]
    Extension { path: String },
    #[error("objects file {path}: {why}")]
    Objects { path: String, why: String },
    #[error("{path}: the mesh has no usable floor ({why})")]
    NoFloor { path: String, why: String },
}

/// The up axis of a mesh file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UpAxis {
    Y,
    /// Z up (scans such as Replica): converted with (x, y, z) -> (x, z, -y).
    Z,
    /// From a Habitat stage config beside the file (`<stem>.stage_config.json`, its `"up"`),
    /// else by format: PLY scans Z up (Habitat's and Replica's convention), glTF and OBJ Y up.
    Auto,
}

/// The up axis [`UpAxis::Auto`] picks for a file.
#[must_use]
pub fn resolve_up_axis(path: &Path) -> UpAxis {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let stem = name.split('.').next().unwrap_or(name);
    let config = path.with_file_name(format!("{stem}.stage_config.json"));
    if let Ok(text) = std::fs::read_to_string(&config)
        && let Ok(v) = serde_json::from_str::<serde_json::Value>(&text)
        && let Some(up) = v.get("up").and_then(|u| u.as_array())
    {
        let c: Vec<f64> = up.iter().filter_map(serde_json::Value::as_f64).collect();
        if c.len() == 3 {
            return if c[2].abs() > c[1].abs() { UpAxis::Z } else { UpAxis::Y };
        }
    }
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    if ext.as_deref() == Some("ply") { UpAxis::Z } else { UpAxis::Y }
}

/// How a mesh becomes a scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshSceneOptions {
    pub up: UpAxis,
    pub agent_height_m: f32,
    pub max_climb_m: f32,
    pub cell_m: f32,
    /// Floor height override (metres, after the up conversion).
    pub floor_y_m: Option<f32>,
}

impl Default for MeshSceneOptions {
    fn default() -> Self {
        Self { up: UpAxis::Y, agent_height_m: 0.88, max_climb_m: 0.2, cell_m: 0.05, floor_y_m: None }
    }
}

fn fmt_err(path: &str, format: &'static str, why: impl Into<String>) -> MeshError {
    MeshError::Format { path: path.to_owned(), format, why: why.into() }
}

/// Loads a mesh by extension.
pub fn load_mesh(path: &Path) -> Result<TriangleMesh, MeshError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|error| MeshError::Io { path: name.clone(), error })?;
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    let mesh = match ext.as_deref() {
        Some("ply") => read_ply(&bytes, &name)?,
        Some("obj") => read_obj(&bytes, &name)?,
        Some("glb") => read_glb(&bytes, &name)?,
        _ => return Err(MeshError::Extension { path: name }),
    };
    if mesh.triangles.is_empty() {
        return Err(fmt_err(&name, "mesh", "it has no triangles"));
    }
    mesh.validate().map_err(|why| fmt_err(&name, "mesh", why))?;
    Ok(mesh)
}

// ---------------------------------------------------------------- PLY

#[derive(Clone, Copy, Debug, PartialEq)]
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
}

#[derive(Clone, Debug)]
struct Prop {
    name: String,
    scalar: Scalar,
    /// Count type for list properties.
    list: Option<Scalar>,
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Prop>,
}

#[derive(Clone, Copy, PartialEq)]
enum PlyFormat {
    Ascii,
    Le,
    Be,
}

struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
    format: PlyFormat,
    tokens: std::str::SplitAsciiWhitespace<'a>,
}

impl Reader<'_> {
    fn value(&mut self, s: Scalar) -> Option<f64> {
        if self.format == PlyFormat::Ascii {
            return self.tokens.next()?.parse::<f64>().ok();
        }
        let n = s.size();
        let b = self.data.get(self.pos..self.pos + n)?;
        self.pos += n;
        let mut a = [0u8; 8];
        a[..n].copy_from_slice(b);
        if self.format == PlyFormat::Be {
            a[..n].reverse();
        }
        Some(match s {
            Scalar::I8 => f64::from(a[0] as i8),
            Scalar::U8 => f64::from(a[0]),
            Scalar::I16 => f64::from(i16::from_le_bytes([a[0], a[1]])),
            Scalar::U16 => f64::from(u16::from_le_bytes([a[0], a[1]])),
            Scalar::I32 => f64::from(i32::from_le_bytes([a[0], a[1], a[2], a[3]])),
            Scalar::U32 => f64::from(u32::from_le_bytes([a[0], a[1], a[2], a[3]])),
            Scalar::F32 => f64::from(f32::from_le_bytes([a[0], a[1], a[2], a[3]])),
            Scalar::F64 => f64::from_le_bytes(a),
        })
    }
}

/// Reads a PLY mesh: `vertex` (x, y, z, optional red/green/blue) and `face` (vertex_indices or
/// vertex_index; polygons are fanned into triangles).
pub fn read_ply(bytes: &[u8], path: &str) -> Result<TriangleMesh, MeshError> {
    let e = |why: &str| fmt_err(path, "PLY", why);
    let end = bytes.windows(10).position(|w| w == b"end_header").ok_or_else(|| e("no end_header line"))?;
    let header = std::str::from_utf8(&bytes[..end]).map_err(|_| e("header is not text"))?;
    let mut lines = header.lines();
    if lines.next().map(str::trim) != Some("ply") {
        return Err(e("first line is not 'ply'"));
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    for line in lines {
        let t: Vec<&str> = line.split_whitespace().collect();
        match t.as_slice() {
            ["format", f, _] => {
                format = Some(match *f {
                    "ascii" => PlyFormat::Ascii,
                    "binary_little_endian" => PlyFormat::Le,
                    "binary_big_endian" => PlyFormat::Be,
                    other => return Err(e(&format!("unknown format '{other}'"))),
                });
            }
            ["element", name, count] => elements.push(Element {
                name: (*name).to_owned(),
                count: count.parse().map_err(|_| e(&format!("bad element count '{count}'")))?,
                props: Vec::new(),
            }),
            ["property", "list", c, s, name] => {
                let el = elements.last_mut().ok_or_else(|| e("property before any element"))?;
                el.props.push(Prop {
                    name: (*name).to_owned(),
                    scalar: Scalar::parse(s).ok_or_else(|| e(&format!("unknown type '{s}'")))?,
                    list: Some(Scalar::parse(c).ok_or_else(|| e(&format!("unknown type '{c}'")))?),
                });
            }
            ["property", s, name] => {
                let el = elements.last_mut().ok_or_else(|| e("property before any element"))?;
                el.props.push(Prop { name: (*name).to_owned(), scalar: Scalar::parse(s).ok_or_else(|| e(&format!("unknown type '{s}'")))?, list: None });
            }
            [] | ["comment" | "obj_info", ..] => {}
            other => return Err(e(&format!("unexpected header line '{}'", other.join(" ")))),
        }
    }
    let format = format.ok_or_else(|| e("no format line"))?;
    let mut body = end + 10;
    while body < bytes.len() && (bytes[body] == b'\r' || bytes[body] == b'\n') {
        body += 1;
        if format != PlyFormat::Ascii && bytes[body - 1] == b'\n' {
            break;
        }
    }
    let text = if format == PlyFormat::Ascii { std::str::from_utf8(&bytes[body..]).map_err(|_| e("ASCII body is not text"))? } else { "" };
    let mut r = Reader { data: bytes, pos: body, format, tokens: text.split_ascii_whitespace() };
    let mut mesh = TriangleMesh::default();
    let mut colours: Vec<[f32; 3]> = Vec::new();
    let mut has_colour = false;
    for el in &elements {
        let idx = |n: &str| el.props.iter().position(|p| p.name == n);
        let (xi, yi, zi) = (idx("x"), idx("y"), idx("z"));
        let (ri, gi, bi) = (idx("red").or(idx("r")), idx("green").or(idx("g")), idx("blue").or(idx("b")));
        let fi = idx("vertex_indices").or(idx("vertex_index"));
        if el.name == "vertex" {
            if xi.is_none() || yi.is_none() || zi.is_none() {
                return Err(e("vertex element lacks x, y or z"));
            }
            has_colour = ri.is_some() && gi.is_some() && bi.is_some();
        }
        let mut vals = vec![0.0f64; el.props.len()];
        let mut list: Vec<u32> = Vec::new();
        for row in 0..el.count {
            for (k, p) in el.props.iter().enumerate() {
                if let Some(ct) = p.list {
                    let n = r.value(ct).ok_or_else(|| e(&format!("{} {row} is truncated", el.name)))? as usize;
                    list.clear();
                    for _ in 0..n {
                        let v = r.value(p.scalar).ok_or_else(|| e(&format!("{} {row} is truncated", el.name)))?;
                        list.push(v as u32);
                    }
                } else {
                    vals[k] = r.value(p.scalar).ok_or_else(|| e(&format!("{} {row} is truncated", el.name)))?;
                }
            }
            if el.name == "vertex" {
                let (x, y, z) = (vals[xi.unwrap_or(0)], vals[yi.unwrap_or(0)], vals[zi.unwrap_or(0)]);
                mesh.positions.push(Point3::new(x as f32, y as f32, z as f32));
                if has_colour {
                    let scale =
                        |k: usize| if el.props[k].scalar == Scalar::F32 || el.props[k].scalar == Scalar::F64 { vals[k] as f32 } else { vals[k] as f32 / 255.0 };
                    colours.push([scale(ri.unwrap_or(0)), scale(gi.unwrap_or(0)), scale(bi.unwrap_or(0))]);
                }
            } else if el.name == "face" {
                if fi.is_none() {
                    return Err(e("face element lacks vertex_indices"));
                }
                for k in 1..list.len().saturating_sub(1) {
                    mesh.triangles.push([list[0], list[k], list[k + 1]]);
                }
            }
        }
    }
    let m = mesh.add_material(Material::with([0.85, 0.85, 0.85], Pattern::Plain));
    mesh.tri_material = vec![m; mesh.triangles.len()];
    mesh.tri_instance = vec![0; mesh.triangles.len()];
    if has_colour {
        mesh.colours = Some(colours);
    }
    mesh.double_sided = true;
    Ok(mesh)
}

// ---------------------------------------------------------------- OBJ

/// Reads a Wavefront OBJ: `v x y z [r g b]` and `f` (any polygon, `v/vt/vn` forms, negative
/// indices). Materials are not read.
pub fn read_obj(bytes: &[u8], path: &str) -> Result<TriangleMesh, MeshError> {
    let text = std::str::from_utf8(bytes).map_err(|_| fmt_err(path, "OBJ", "not UTF-8 text"))?;
    let mut mesh = TriangleMesh::default();
    let mut colours = Vec::new();
    let mut any_colour = false;
    for (ln, line) in text.lines().enumerate() {
        let mut t = line.split_whitespace();
        match t.next() {
            Some("v") => {
                let v: Vec<f32> =
                    t.map(str::parse::<f32>).collect::<Result<_, _>>().map_err(|_| fmt_err(path, "OBJ", format!("line {}: bad number", ln + 1)))?;
                if v.len() < 3 {
                    return Err(fmt_err(path, "OBJ", format!("line {}: a vertex needs 3 coordinates", ln + 1)));
                }
                mesh.positions.push(Point3::new(v[0], v[1], v[2]));
                if v.len() >= 6 {
                    any_colour = true;
                    colours.push([v[3], v[4], v[5]]);
                } else {
                    colours.push([0.8, 0.8, 0.8]);
                }
            }
            Some("f") => {
                let n = mesh.positions.len() as i64;
                let mut idx = Vec::new();
                for tok in t {
                    let first = tok.split('/').next().unwrap_or("");
                    let i: i64 = first.parse().map_err(|_| fmt_err(path, "OBJ", format!("line {}: bad face index '{tok}'", ln + 1)))?;
                    let k = if i < 0 { n + i } else { i - 1 };
                    if k < 0 || k >= n {
                        return Err(fmt_err(path, "OBJ", format!("line {}: face index {i} out of range (1..={n})", ln + 1)));
                    }
                    idx.push(k as u32);
                }
                for k in 1..idx.len().saturating_sub(1) {
                    mesh.triangles.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    let m = mesh.add_material(Material::plain([0.85, 0.85, 0.85]));
    mesh.tri_material = vec![m; mesh.triangles.len()];
    mesh.tri_instance = vec![0; mesh.triangles.len()];
    if any_colour {
        mesh.colours = Some(colours);
    }
    mesh.double_sided = true;
    Ok(mesh)
}

// ---------------------------------------------------------------- GLB

fn jget<'a>(v: &'a serde_json::Value, k: &str) -> Option<&'a serde_json::Value> {
    v.get(k)
}

/// Reads a binary glTF 2.0 file.
pub fn read_glb(bytes: &[u8], path: &str) -> Result<TriangleMesh, MeshError> {
    let e = |why: String| fmt_err(path, "GLB", why);
    let unsup = |what: String| MeshError::Unsupported { path: path.to_owned(), what };
    if bytes.len() < 20 || &bytes[0..4] != b"glTF" {
        return Err(e("missing 'glTF' magic".into()));
    }
    let u32_at = |o: usize| -> Option<u32> { bytes.get(o..o + 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]])) };
    let version = u32_at(4).unwrap_or(0);
    if version != 2 {
        return Err(unsup(format!("glTF version {version}")));
    }
    let mut off = 12;
    let mut json: Option<serde_json::Value> = None;
    let mut bin: &[u8] = &[];
    while off + 8 <= bytes.len() {
        let len = u32_at(off).unwrap_or(0) as usize;
        let kind = u32_at(off + 4).unwrap_or(0);
        let data = bytes.get(off + 8..off + 8 + len).ok_or_else(|| e(format!("chunk at byte {off} runs past the end")))?;
        match kind {
            0x4E4F_534A => json = Some(serde_json::from_slice(data).map_err(|x| e(format!("JSON chunk: {x}")))?),
            0x004E_4942 => bin = data,
            _ => {}
        }
        off += 8 + len.div_ceil(4) * 4;
    }
    let g = json.ok_or_else(|| e("no JSON chunk".into()))?;
    for ext in ["extensionsRequired"] {
        if let Some(list) = jget(&g, ext).and_then(|v| v.as_array())
            && !list.is_empty()
        {
            return Err(unsup(format!("required extensions {list:?}")));
        }
    }
    let arr = |k: &str| jget(&g, k).and_then(|v| v.as_array()).cloned().unwrap_or_default();
    let (accessors, views, meshes, nodes, materials, buffers) =
        (arr("accessors"), arr("bufferViews"), arr("meshes"), arr("nodes"), arr("materials"), arr("buffers"));
    if buffers.iter().any(|b| jget(b, "uri").is_some()) {
        return Err(unsup("external buffers (uri)".into()));
    }
    let read_acc = |ai: usize| -> Result<(Vec<f32>, usize), MeshError> {
        let a = accessors.get(ai).ok_or_else(|| e(format!("accessor {ai} missing")))?;
        if jget(a, "sparse").is_some() {
            return Err(unsup("sparse accessors".into()));
        }
        let count = jget(a, "count").and_then(serde_json::Value::as_u64).ok_or_else(|| e(format!("accessor {ai} has no count")))? as usize;
        let comps = match jget(a, "type").and_then(|v| v.as_str()) {
            Some("SCALAR") => 1,
            Some("VEC2") => 2,
            Some("VEC3") => 3,
            Some("VEC4") => 4,
            other => return Err(unsup(format!("accessor type {other:?}"))),
        };
        let ct = jget(a, "componentType").and_then(serde_json::Value::as_u64).unwrap_or(0);
        let (size, norm) = match ct {
            5120 | 5121 => (1, 127.0f32.max(if ct == 5121 { 255.0 } else { 127.0 })),
            5122 | 5123 => (2, if ct == 5123 { 65535.0 } else { 32767.0 }),
            5125 | 5126 => (4, 1.0),
            _ => return Err(e(format!("accessor {ai} has component type {ct}"))),
        };
        let normalized = jget(a, "normalized").and_then(serde_json::Value::as_bool).unwrap_or(false);
        let vi = jget(a, "bufferView").and_then(serde_json::Value::as_u64).ok_or_else(|| unsup(format!("accessor {ai} without bufferView")))? as usize;
        let v = views.get(vi).ok_or_else(|| e(format!("bufferView {vi} missing")))?;
        let offset = |j: &serde_json::Value| usize::try_from(jget(j, "byteOffset").and_then(serde_json::Value::as_u64).unwrap_or(0)).unwrap_or(usize::MAX);
        let base = offset(v).checked_add(offset(a)).ok_or_else(|| e(format!("accessor {ai}: byte offsets overflow")))?;
        let stride = jget(v, "byteStride").and_then(serde_json::Value::as_u64).map_or(size * comps, |s| s as usize);
        // Check the extent before allocating, so a corrupt count cannot ask for terabytes.
        // (An overflowing extent cannot fit either.)
        let end = count
            .checked_sub(1)
            .and_then(|c| c.checked_mul(stride))
            .and_then(|x| x.checked_add(base))
            .and_then(|x| x.checked_add(size * comps))
            .unwrap_or(usize::MAX);
        if count > 0 && end > bin.len() {
            return Err(e(format!("accessor {ai} ({count} x {comps} values) reads past the binary chunk ({} bytes)", bin.len())));
        }
        let mut out = Vec::with_capacity(count * comps);
        for i in 0..count {
            for c in 0..comps {
                let o = base + i * stride + c * size;
                let b = bin.get(o..o + size).ok_or_else(|| e(format!("accessor {ai} reads past the binary chunk")))?;
                let x = match ct {
                    5120 => f32::from(b[0] as i8),
                    5121 => f32::from(b[0]),
                    5122 => f32::from(i16::from_le_bytes([b[0], b[1]])),
                    5123 => f32::from(u16::from_le_bytes([b[0], b[1]])),
                    5125 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
                    _ => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
                };
                out.push(if normalized && ct != 5126 { x / norm } else { x });
            }
        }
        Ok((out, comps))
    };
    let mut mesh = TriangleMesh::default();
    let mut colours: Vec<[f32; 3]> = Vec::new();
    // Traverse the node graph from the default scene's roots (or all roots).
    let mut roots: Vec<usize> = jget(&g, "scenes")
        .and_then(|s| s.as_array())
        .and_then(|s| s.get(jget(&g, "scene").and_then(serde_json::Value::as_u64).unwrap_or(0) as usize))
        .and_then(|s| jget(s, "nodes"))
        .and_then(|n| n.as_array())
        .map(|n| n.iter().filter_map(|x| x.as_u64().map(|x| x as usize)).collect())
        .unwrap_or_default();
    if roots.is_empty() {
        let mut child = vec![false; nodes.len()];
        for n in &nodes {
            for c in jget(n, "children").and_then(|c| c.as_array()).into_iter().flatten() {
                if let Some(c) = c.as_u64().and_then(|c| child.get_mut(c as usize)) {
                    *c = true;
                }
            }
        }
        roots = (0..nodes.len()).filter(|&i| !child[i]).collect();
    }
    let mut stack: Vec<(usize, Matrix4<f32>, usize)> = roots.into_iter().map(|r| (r, Matrix4::identity(), 0)).collect();
    while let Some((ni, parent, depth)) = stack.pop() {
        if depth > 64 {
            return Err(e("node hierarchy deeper than 64 (a cycle?)".into()));
        }
        let n = nodes.get(ni).ok_or_else(|| e(format!("node {ni} missing")))?;
        let nums =
            |k: &str| -> Option<Vec<f32>> { jget(n, k).and_then(|v| v.as_array()).map(|a| a.iter().filter_map(|x| x.as_f64().map(|x| x as f32)).collect()) };
        let local = if let Some(m) = nums("matrix").filter(|m| m.len() == 16) {
            Matrix4::from_column_slice(&m)
        } else {
            let t = nums("translation").filter(|v| v.len() == 3).unwrap_or_else(|| vec![0.0; 3]);
            let r = nums("rotation").filter(|v| v.len() == 4).unwrap_or_else(|| vec![0.0, 0.0, 0.0, 1.0]);
            let s = nums("scale").filter(|v| v.len() == 3).unwrap_or_else(|| vec![1.0; 3]);
            let q = UnitQuaternion::from_quaternion(Quaternion::new(r[3], r[0], r[1], r[2]));
            Matrix4::new_translation(&Vector3::new(t[0], t[1], t[2])) * q.to_homogeneous() * Matrix4::new_nonuniform_scaling(&Vector3::new(s[0], s[1], s[2]))
        };
        let world = parent * local;
        for c in jget(n, "children").and_then(|c| c.as_array()).into_iter().flatten() {
            if let Some(c) = c.as_u64() {
                stack.push((c as usize, world, depth + 1));
            }
        }
        let Some(mi) = jget(n, "mesh").and_then(serde_json::Value::as_u64) else { continue };
        let m = meshes.get(mi as usize).ok_or_else(|| e(format!("mesh {mi} missing")))?;
        for prim in jget(m, "primitives").and_then(|p| p.as_array()).into_iter().flatten() {
            let mode = jget(prim, "mode").and_then(serde_json::Value::as_u64).unwrap_or(4);
            if mode != 4 {
                continue;
            }
            if jget(prim, "extensions").is_some_and(|x| x.get("KHR_draco_mesh_compression").is_some()) {
                return Err(unsup("Draco-compressed primitives".into()));
            }
            let attrs = jget(prim, "attributes").ok_or_else(|| e("primitive without attributes".into()))?;
            let pi = jget(attrs, "POSITION").and_then(serde_json::Value::as_u64).ok_or_else(|| e("primitive without POSITION".into()))? as usize;
            let (pos, pc) = read_acc(pi)?;
            if pc != 3 {
                return Err(e("POSITION is not VEC3".into()));
            }
            let nv = pos.len() / 3;
            let base = mesh.positions.len() as u32;
            for v in pos.chunks_exact(3) {
                let p = world.transform_point(&Point3::new(v[0], v[1], v[2]));
                mesh.positions.push(p);
            }
            let factor = jget(prim, "material")
                .and_then(serde_json::Value::as_u64)
                .and_then(|k| materials.get(k as usize))
                .and_then(|m| jget(m, "pbrMetallicRoughness"))
                .and_then(|p| jget(p, "baseColorFactor"))
                .and_then(|f| f.as_array())
                .map_or([0.8, 0.8, 0.8], |f| [0, 1, 2].map(|i| f.get(i).and_then(serde_json::Value::as_f64).unwrap_or(0.8) as f32));
            if let Some(ci) = jget(attrs, "COLOR_0").and_then(serde_json::Value::as_u64) {
                let (c, cc) = read_acc(ci as usize)?;
                for k in 0..nv {
                    colours.push([0, 1, 2].map(|i| c.get(k * cc + i).copied().unwrap_or(1.0) * factor[i]));
                }
            } else {
                colours.extend(std::iter::repeat_n(factor, nv));
            }
            let idx: Vec<u32> = if let Some(ii) = jget(prim, "indices").and_then(serde_json::Value::as_u64) {
                read_acc(ii as usize)?.0.iter().map(|&x| x as u32).collect()
            } else {
                (0..nv as u32).collect()
            };
            if let Some(bad) = idx.iter().find(|&&i| i as usize >= nv) {
                return Err(e(format!("index {bad} out of range ({nv} vertices)")));
            }
            for t in idx.chunks_exact(3) {
                mesh.triangles.push([base + t[0], base + t[1], base + t[2]]);
            }
        }
    }
    let m = mesh.add_material(Material::plain([1.0, 1.0, 1.0]));
    mesh.tri_material = vec![m; mesh.triangles.len()];
    mesh.tri_instance = vec![0; mesh.triangles.len()];
    mesh.colours = Some(colours);
    mesh.double_sided = true;
    Ok(mesh)
}

// ---------------------------------------------------------------- scenes

/// One object of a mesh scene's objects file.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct ObjectBox {
    pub category: String,
    pub min: [f32; 3],
    pub max: [f32; 3],
}

/// Loads a mesh file and (optionally) its objects file into a scene.
pub fn load_mesh_scene(path: &Path, objects: Option<&Path>, opts: &MeshSceneOptions) -> Result<Scene, MeshError> {
    let mut mesh = load_mesh(path)?;
    let name = path.display().to_string();
    let up = if opts.up == UpAxis::Auto { resolve_up_axis(path) } else { opts.up };
    if up == UpAxis::Z {
        for p in &mut mesh.positions {
            *p = Point3::new(p.x, p.z, -p.y);
        }
    }
    let boxes: Vec<ObjectBox> = match objects {
        None => Vec::new(),
        Some(o) => {
            let on = o.display().to_string();
            let text = std::fs::read_to_string(o).map_err(|error| MeshError::Io { path: on.clone(), error })?;
            let b: Vec<ObjectBox> = serde_json::from_str(&text).map_err(|x| MeshError::Objects { path: on.clone(), why: x.to_string() })?;
            if let Some(bad) = b.iter().find(|b| (0..3).any(|i| !(b.min[i] <= b.max[i]))) {
                return Err(MeshError::Objects { path: on, why: format!("box of '{}' has min {:?} > max {:?}", bad.category, bad.min, bad.max) });
            }
            b
        }
    };
    scene_from_mesh(mesh, &name, &boxes, opts)
}

/// The most navigable-grid cells a mesh scene may need (about 350 m x 350 m at the default 5 cm).
pub const MAX_GRID_CELLS: usize = 50_000_000;
/// The tallest mesh scene (metres).
pub const MAX_HEIGHT_M: f32 = 1000.0;

/// Builds a scene (floor, obstacles, instances) from a Y-up mesh.
pub fn scene_from_mesh(mut mesh: TriangleMesh, name: &str, boxes: &[ObjectBox], opts: &MeshSceneOptions) -> Result<Scene, MeshError> {
    let bounds = mesh.bounds();
    let no_floor = |why: String| MeshError::NoFloor { path: name.to_owned(), why };
    if bounds.is_empty() {
        return Err(no_floor("empty mesh".into()));
    }
    let span = bounds.max - bounds.min;
    if !span.iter().all(|v| v.is_finite()) {
        return Err(no_floor(format!("the mesh's bounds are not finite ({:?} .. {:?})", bounds.min, bounds.max)));
    }
    // A scene the grids cannot hold (a stray far vertex, a wrong unit) is refused before they
    // are allocated.
    let cells = (f64::from(span.x) / f64::from(opts.cell_m) + 3.0) * (f64::from(span.z) / f64::from(opts.cell_m) + 3.0);
    if !(cells <= MAX_GRID_CELLS as f64) || span.y > MAX_HEIGHT_M {
        return Err(no_floor(format!(
            "the mesh spans {:.1} x {:.1} x {:.1} m (x, y, z): at {} m cells that is over {MAX_GRID_CELLS} grid cells or {MAX_HEIGHT_M} m of height (a stray far vertex, or a unit other than metres?)",
            span.x, span.y, span.z, opts.cell_m
        )));
    }
    // Floor height: the 5 cm height bin with the most upward-facing area, in the lower half.
    let bin = 0.05f32;
    let nb = ((bounds.max.y - bounds.min.y) / bin).ceil() as usize + 1;
    let mut area = vec![0.0f32; nb];
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(t);
        let n = (b - a).cross(&(c - a));
        let l = n.norm();
        if l > 0.0 && n.y / l > 0.9 {
            let y = (a.y + b.y + c.y) / 3.0;
            area[((y - bounds.min.y) / bin) as usize] += l / 2.0;
        }
    }
    let half = nb.div_ceil(2).max(1);
    let floor_y = opts.floor_y_m.unwrap_or_else(|| {
        let (k, _) = area[..half].iter().enumerate().fold((0, -1.0f32), |acc, (k, &a)| if a > acc.1 { (k, a) } else { acc });
        bounds.min.y + (k as f32 + 0.5) * bin
    });
    let cell = opts.cell_m;
    let origin = [bounds.min.x - cell, bounds.min.z - cell];
    let width = ((bounds.max.x - origin[0]) / cell).ceil() as usize + 2;
    let height = ((bounds.max.z - origin[1]) / cell).ceil() as usize + 2;
    let mut floor = vec![false; width * height];
    let mut blocked = vec![false; width * height];
    let to_cell = |x: f32, z: f32| -> Option<usize> {
        let i = ((x - origin[0]) / cell).floor();
        let j = ((z - origin[1]) / cell).floor();
        (i >= 0.0 && j >= 0.0 && (i as usize) < width && (j as usize) < height).then(|| j as usize * width + i as usize)
    };
    let (lo, hi) = (floor_y + opts.max_climb_m, floor_y + opts.agent_height_m);
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(t);
        let n = (b - a).cross(&(c - a));
        let l = n.norm();
        let up = l > 0.0 && n.y.abs() / l > 0.9;
        let ymin = a.y.min(b.y).min(c.y);
        let ymax = a.y.max(b.y).max(c.y);
        let is_floor = up && ymax < floor_y + 0.1 && ymin > floor_y - 0.1;
        let in_band = ymax > lo && ymin < hi;
        if !is_floor && !in_band {
            continue;
        }
        // Sample the triangle every cell / 2.
        let longest = (b - a).norm().max((c - a).norm()).max((c - b).norm());
        let steps = ((longest / (cell * 0.5)).ceil() as usize).clamp(1, 2000);
        for i in 0..=steps {
            for j in 0..=(steps - i) {
                let (u, v) = (i as f32 / steps as f32, j as f32 / steps as f32);
                let p = a + (b - a) * u + (c - a) * v;
                if let Some(k) = to_cell(p.x, p.z) {
                    if is_floor {
                        floor[k] = true;
                    } else if p.y > lo && p.y < hi {
                        blocked[k] = true;
                    }
                }
            }
        }
    }
    if !floor.iter().any(|&f| f) {
        return Err(no_floor(format!("no upward-facing surface near y = {floor_y:.2} m")));
    }
    // Obstacles: blocked cells merged into runs per row.
    let mut obstacles = Vec::new();
    for j in 0..height {
        let mut i = 0;
        while i < width {
            if blocked[j * width + i] {
                let s = i;
                while i < width && blocked[j * width + i] {
                    i += 1;
                }
                obstacles.push(Rect::new(
                    origin[0] + s as f32 * cell,
                    origin[1] + j as f32 * cell,
                    origin[0] + i as f32 * cell,
                    origin[1] + (j + 1) as f32 * cell,
                ));
            } else {
                i += 1;
            }
        }
    }
    // Instances: 1 = the mesh itself; objects from 2 on.
    let mut instances = vec![Instance { id: 1, category: "structure".into(), aabb: bounds, room: None, is_object: false, breaks_prior: false }];
    for (k, b) in boxes.iter().enumerate() {
        instances.push(Instance {
            id: k as u32 + 2,
            category: b.category.clone(),
            aabb: Aabb::new(Point3::from(b.min), Point3::from(b.max)),
            room: None,
            is_object: true,
            breaks_prior: false,
        });
    }
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(t);
        let cen = Point3::from((a.coords + b.coords + c.coords) / 3.0);
        mesh.tri_instance[t] = instances[1..].iter().find(|i| i.aabb.distance_to(&cen) <= 0.02).map_or(1, |i| i.id);
    }
    // Give scans without colour a readable look: tint by surface orientation.
    if mesh.colours.is_none() {
        let floor_m = mesh.add_material(Material::with([0.62, 0.50, 0.38], Pattern::Planks { width_m: 0.15, length_m: 1.2 }));
        let wall_m = mesh.add_material(Material::with([0.85, 0.83, 0.78], Pattern::Noise { scale_m: 0.2, amplitude: 0.05 }));
        let other_m = mesh.add_material(Material::with([0.70, 0.62, 0.55], Pattern::Noise { scale_m: 0.05, amplitude: 0.08 }));
        for t in 0..mesh.triangles.len() {
            let [a, b, c] = mesh.corners(t);
            let n = (b - a).cross(&(c - a));
            let l = n.norm().max(1e-12);
            let ymax = a.y.max(b.y).max(c.y);
            mesh.tri_material[t] = if n.y.abs() / l > 0.9 && ymax < floor_y + 0.1 {
                floor_m
            } else if n.y.abs() / l < 0.2 && (b.y - a.y).abs().max((c.y - a.y).abs()) > 0.5 {
                wall_m
            } else {
                other_m
            };
        }
    }
    let light_dir = Vector3::new(0.35, 0.85, 0.4).normalize();
    Ok(Scene {
        name: name.to_owned(),
        mesh,
        instances,
        rooms: Vec::new(),
        obstacles,
        floor: Floor::Grid { origin, cell_m: cell, width, height, cells: floor },
        floor_y_m: floor_y,
        light_dir,
        background: [0.0, 0.0, 0.0],
    })
}
