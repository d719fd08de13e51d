//! Real RGB-D sequence folders as an observation source, beside the simulator. Three layouts
//! found in public data (and in `shared/data/rgbd`) are read:
//! - Open3D / ICL-NUIM: `image/` (or `color/`) + `depth/` folders of numbered files and an
//!   Open3D `.log` trajectory (5 lines per pose: a header, then the 4x4 camera-to-world rows);
//!   intrinsics from a `camera*.json` (Open3D's column-major `intrinsic_matrix`) when present,
//!   else the PrimeSense defaults (525, 525, 319.5, 239.5) these sequences use; depth in mm.
//! - Replica / NICE-SLAM: `results/frame*.jpg` + `results/depth*.png`, `traj.txt` (one row-major
//!   4x4 camera-to-world per line, row k for frame k) and `cam_params.json` (fx, fy, cx, cy and the
//!   depth `scale`, 6553.5 per metre for Replica).
//! - 7-Scenes / 3DMatch: `frame-NNNNNN.color.(png|jpg)`, `frame-NNNNNN.depth.png` (mm; 65535 =
//!   invalid) and `frame-NNNNNN.pose.txt` (4x4 camera-to-world), `camera-intrinsics.txt` (3x3 K).
//!
//! Poses use OpenCV camera axes. Depth 0 (or the format's invalid code) becomes 0 = invalid.
//! These datasets give intrinsics with pixel centres at integer coordinates (OpenCV); gsnav's
//! renderer puts them at (x + 0.5, y + 0.5) (gsplat), so the principal point is shifted by +0.5 px
//! on reading: [`RgbdSequence::intrinsics`] is in gsnav's convention.

use gsnav_renderer::camera::{Intrinsics, pose_from_row_major};
use nalgebra::Isometry3;
use std::path::{Path, PathBuf};

/// Problems reading a sequence, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum RgbdError {
    #[error("cannot read {path}: {error}")]
    Io { path: String, error: std::io::Error },
    #[error("{0}: not a known RGB-D sequence layout (Open3D/ICL log, NICE-SLAM traj.txt, 7-Scenes/3DMatch frame-*.pose.txt)")]
    UnknownLayout(String),
    #[error("{path}: {why}")]
    Parse { path: String, why: String },
    #[error("{path}: cannot decode image: {why}")]
    Image { path: String, why: String },
    #[error("{path}: {poses} poses for {frames} frames; the trajectory needs exactly one pose per colour/depth pair, in order")]
    PoseCount { path: String, frames: usize, poses: usize },
    #[error("frame {0} is out of range")]
    NoFrame(usize),
}

/// The layout a folder was read as.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RgbdLayout {
    Open3dLog,
    NiceSlam,
    SevenScenes,
}

#[derive(Clone, Debug)]
struct FrameFiles {
    colour: PathBuf,
    depth: PathBuf,
    world_from_camera: Isometry3<f32>,
}

/// A folder of posed RGB-D frames.
#[derive(Clone, Debug)]
pub struct RgbdSequence {
    pub root: PathBuf,
    pub layout: RgbdLayout,
    /// In gsnav's convention (pixel centres at x + 0.5): the files' cx, cy plus 0.5.
    pub intrinsics: Intrinsics,
    /// Raw depth units per metre.
    pub depth_units_per_m: f32,
    /// Raw depth value meaning "no measurement" besides 0.
    pub invalid_depth: Option<u16>,
    frames: Vec<FrameFiles>,
}

/// One decoded frame.
#[derive(Clone, Debug, PartialEq)]
pub struct RgbdObservation {
    pub index: usize,
    /// Colour in [0, 1], row-major.
    pub rgb: Vec<[f32; 3]>,
    /// Depth in metres along the optical axis; 0 = invalid.
    pub depth_m: Vec<f32>,
    pub intrinsics: Intrinsics,
    pub world_from_camera: Isometry3<f32>,
}

impl RgbdObservation {
    /// Box-filtered by `factor` (colour: mean; depth: mean of the valid samples), with the
    /// intrinsics scaled (gsnav's pixel coordinates, centres at x + 0.5, simply scale).
    #[must_use]
    pub fn downsampled(&self, factor: u32) -> Self {
        let factor = factor.max(1);
        let k = self.intrinsics;
        let (w, h) = (k.width / factor, k.height / factor);
        let f = factor as usize;
        let mut rgb = Vec::with_capacity((w * h) as usize);
        let mut depth_m = Vec::with_capacity((w * h) as usize);
        for y in 0..h as usize {
            for x in 0..w as usize {
                let (mut c, mut d, mut nd) = ([0.0f32; 3], 0.0f32, 0u32);
                for dy in 0..f {
                    for dx in 0..f {
                        let p = (y * f + dy) * k.width as usize + x * f + dx;
                        for ch in 0..3 {
                            c[ch] += self.rgb[p][ch];
                        }
                        if self.depth_m[p] > 0.0 {
                            d += self.depth_m[p];
                            nd += 1;
                        }
                    }
                }
                rgb.push(c.map(|v| v / (f * f) as f32));
                depth_m.push(if nd > 0 { d / nd as f32 } else { 0.0 });
            }
        }
        let s = factor as f32;
        let intrinsics = Intrinsics { fx: k.fx / s, fy: k.fy / s, cx: k.cx / s, cy: k.cy / s, width: w, height: h };
        Self { index: self.index, rgb, depth_m, intrinsics, world_from_camera: self.world_from_camera }
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RgbdError + '_ {
    move |error| RgbdError::Io { path: path.display().to_string(), error }
}

fn parse_err(path: &Path, why: impl Into<String>) -> RgbdError {
    RgbdError::Parse { path: path.display().to_string(), why: why.into() }
}

fn numbers(path: &Path) -> Result<Vec<f32>, RgbdError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    text.split_whitespace().map(|w| w.parse::<f32>().map_err(|_| parse_err(path, format!("'{w}' is not a number")))).collect()
}

fn pose(path: &Path, m: &[f32]) -> Result<Isometry3<f32>, RgbdError> {
    let arr: [f32; 16] = m.try_into().map_err(|_| parse_err(path, format!("a pose needs 16 numbers, got {}", m.len())))?;
    pose_from_row_major(&arr).map_err(|e| parse_err(path, e.to_string()))
}

fn sorted_files(dir: &Path, keep: impl Fn(&str) -> bool) -> Result<Vec<PathBuf>, RgbdError> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io_err(dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(&keep))
        .collect();
    files.sort();
    Ok(files)
}

/// Whether a file name has one of `exts` (case-insensitive).
fn has_ext(name: &str, exts: &[&str]) -> bool {
    Path::new(name).extension().and_then(|e| e.to_str()).is_some_and(|e| exts.iter().any(|x| e.eq_ignore_ascii_case(x)))
}

fn is_image(name: &str) -> bool {
    has_ext(name, &["png", "jpg", "jpeg"])
}

impl RgbdSequence {
    /// Opens a folder, detecting its layout.
    pub fn open(root: impl AsRef<Path>) -> Result<Self, RgbdError> {
        let root = root.as_ref().to_path_buf();
        if root.join("cam_params.json").is_file() {
            return Self::open_nice_slam(root);
        }
        if root.join("camera-intrinsics.txt").is_file() {
            return Self::open_seven_scenes(root);
        }
        Self::open_open3d(root)
    }

    fn open_open3d(root: PathBuf) -> Result<Self, RgbdError> {
        let log = ["test_scene/trajectory.log", "trajectory.log", "odometry.log"]
            .iter()
            .map(|p| root.join(p))
            .find(|p| p.is_file())
            .ok_or_else(|| RgbdError::UnknownLayout(root.display().to_string()))?;
        let colour_dir =
            ["image", "color", "rgb"].iter().map(|d| root.join(d)).find(|p| p.is_dir()).ok_or_else(|| RgbdError::UnknownLayout(root.display().to_string()))?;
        let depth_dir = root.join("depth");
        let colours = sorted_files(&colour_dir, is_image)?;
        let depths = sorted_files(&depth_dir, |n| has_ext(n, &["png"]))?;
        if colours.len() != depths.len() {
            return Err(parse_err(&root, format!("{} colour images but {} depth images", colours.len(), depths.len())));
        }
        let values = numbers(&log)?;
        // Blocks of 3 header numbers + 16 matrix entries.
        if values.len() % 19 != 0 {
            return Err(parse_err(&log, format!("{} numbers is not a whole number of 19-number pose blocks", values.len())));
        }
        let poses: Vec<Isometry3<f32>> = values.chunks(19).map(|b| pose(&log, &b[3..])).collect::<Result<_, _>>()?;
        // Poses pair with frames by position, so any other count (a frame missing from the folders,
        // a trajectory for a longer run) would give every later frame the wrong pose.
        if poses.len() != colours.len() {
            return Err(RgbdError::PoseCount { path: log.display().to_string(), frames: colours.len(), poses: poses.len() });
        }
        let mut intrinsics = Intrinsics { fx: 525.0, fy: 525.0, cx: 319.5, cy: 239.5, width: 640, height: 480 };
        if let Some(json) = sorted_files(&root, |n| n.starts_with("camera") && has_ext(n, &["json"]))?.first() {
            let text = std::fs::read_to_string(json).map_err(io_err(json))?;
            let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| parse_err(json, e.to_string()))?;
            let k: Vec<f32> =
                v["intrinsic_matrix"].as_array().map(|a| a.iter().filter_map(serde_json::Value::as_f64).map(|x| x as f32).collect()).unwrap_or_default();
            let (w, h) = (v["width"].as_u64(), v["height"].as_u64());
            if let (9, Some(w), Some(h)) = (k.len(), w, h) {
                // Column-major 3x3.
                intrinsics = Intrinsics { fx: k[0], fy: k[4], cx: k[6], cy: k[7], width: w as u32, height: h as u32 };
            }
        }
        let frames =
            colours.into_iter().zip(depths).zip(poses).map(|((colour, depth), world_from_camera)| FrameFiles { colour, depth, world_from_camera }).collect();
        let intrinsics = opencv_to_gsnav(intrinsics);
        Ok(Self { root, layout: RgbdLayout::Open3dLog, intrinsics, depth_units_per_m: 1000.0, invalid_depth: None, frames })
    }

    fn open_nice_slam(root: PathBuf) -> Result<Self, RgbdError> {
        let params = root.join("cam_params.json");
        let text = std::fs::read_to_string(&params).map_err(io_err(&params))?;
        let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| parse_err(&params, e.to_string()))?;
        let c = &v["camera"];
        let get = |k: &str| c[k].as_f64().map(|x| x as f32).ok_or_else(|| parse_err(&params, format!("camera.{k} missing")));
        let intrinsics = Intrinsics { fx: get("fx")?, fy: get("fy")?, cx: get("cx")?, cy: get("cy")?, width: get("w")? as u32, height: get("h")? as u32 };
        let scale = get("scale")?;
        // The frames may sit in a sub-folder (office0/results).
        let results = std::iter::once(root.join("results"))
            .chain(std::fs::read_dir(&root).map_err(io_err(&root))?.filter_map(|e| e.ok().map(|e| e.path().join("results"))))
            .find(|p| p.is_dir())
            .ok_or_else(|| RgbdError::UnknownLayout(root.display().to_string()))?;
        let traj = results.parent().map(|p| p.join("traj.txt")).filter(|p| p.is_file()).unwrap_or_else(|| root.join("traj.txt"));
        let values = numbers(&traj)?;
        if values.len() % 16 != 0 {
            return Err(parse_err(&traj, format!("{} numbers is not a whole number of 4x4 poses", values.len())));
        }
        let colours = sorted_files(&results, |n| n.starts_with("frame") && is_image(n))?;
        let depths = sorted_files(&results, |n| n.starts_with("depth") && has_ext(n, &["png"]))?;
        if colours.len() != depths.len() {
            return Err(parse_err(&results, format!("{} colour images but {} depth images", colours.len(), depths.len())));
        }
        let mut frames = Vec::with_capacity(colours.len());
        // Depth and pose are found by the colour image's frame number, not by position, so a
        // missing file is an error naming the frame rather than a shift of every later frame.
        for colour in colours {
            let number = colour.file_stem().and_then(|s| s.to_str()).unwrap_or_default().trim_start_matches("frame").to_string();
            let index: usize = number.parse().map_err(|_| parse_err(&colour, "no frame number in the name"))?;
            let depth = results.join(format!("depth{number}.png"));
            if !depth.is_file() {
                return Err(parse_err(&colour, format!("no depth image depth{number}.png beside it")));
            }
            let m = values
                .get(index * 16..index * 16 + 16)
                .ok_or_else(|| parse_err(&colour, format!("frame {index} has no pose: {} holds {} poses", traj.display(), values.len() / 16)))?;
            frames.push(FrameFiles { colour, depth, world_from_camera: pose(&traj, m)? });
        }
        let intrinsics = opencv_to_gsnav(intrinsics);
        Ok(Self { root, layout: RgbdLayout::NiceSlam, intrinsics, depth_units_per_m: scale, invalid_depth: None, frames })
    }

    fn open_seven_scenes(root: PathBuf) -> Result<Self, RgbdError> {
        let kpath = root.join("camera-intrinsics.txt");
        let k = numbers(&kpath)?;
        if k.len() != 9 {
            return Err(parse_err(&kpath, format!("a 3x3 matrix needs 9 numbers, got {}", k.len())));
        }
        // Frames may sit in seq-* sub-folders.
        let mut dirs = vec![root.clone()];
        dirs.extend(sorted_files(&root, |n| n.starts_with("seq-"))?);
        let mut frames = Vec::new();
        for dir in dirs.iter().filter(|d| d.is_dir()) {
            // Every frame any of the three files names, so that one lacking a file is an error, not dropped.
            let mut stems: Vec<String> = sorted_files(dir, |n| n.starts_with("frame-") && SEVEN_SCENES_SUFFIXES.iter().any(|s| n.ends_with(s)))?
                .iter()
                .filter_map(|p| p.file_name().and_then(|n| n.to_str()))
                .filter_map(|n| SEVEN_SCENES_SUFFIXES.iter().find_map(|s| n.strip_suffix(s)))
                .map(str::to_string)
                .collect();
            stems.sort();
            stems.dedup();
            for stem in &stems {
                frames.push(seven_scenes_frame(dir, stem)?);
            }
        }
        if frames.is_empty() {
            return Err(RgbdError::UnknownLayout(root.display().to_string()));
        }
        let (w, h) = png_size(&frames[0].depth)?;
        let intrinsics = opencv_to_gsnav(Intrinsics { fx: k[0], fy: k[4], cx: k[2], cy: k[5], width: w, height: h });
        Ok(Self { root, layout: RgbdLayout::SevenScenes, intrinsics, depth_units_per_m: 1000.0, invalid_depth: Some(65535), frames })
    }

    #[must_use]
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Decodes frame `k` (0-based position in the sequence).
    pub fn load(&self, k: usize) -> Result<RgbdObservation, RgbdError> {
        let f = self.frames.get(k).ok_or(RgbdError::NoFrame(k))?;
        let (cw, ch, rgb) = read_colour(&f.colour)?;
        let (dw, dh, raw) = read_depth_u16(&f.depth)?;
        let (w, h) = (self.intrinsics.width, self.intrinsics.height);
        if (cw, ch) != (w, h) || (dw, dh) != (w, h) {
            return Err(parse_err(&f.colour, format!("colour {cw}x{ch} and depth {dw}x{dh} do not match the intrinsics' {w}x{h}")));
        }
        let depth_m = raw.iter().map(|&d| if d == 0 || Some(d) == self.invalid_depth { 0.0 } else { f32::from(d) / self.depth_units_per_m }).collect();
        Ok(RgbdObservation { index: k, rgb, depth_m, intrinsics: self.intrinsics, world_from_camera: f.world_from_camera })
    }
}

/// The endings of a 7-Scenes / 3DMatch frame's files after `frame-NNNNNN`.
const SEVEN_SCENES_SUFFIXES: [&str; 4] = [".color.png", ".color.jpg", ".depth.png", ".pose.txt"];

/// The colour, depth and pose files of 7-Scenes frame `stem` in `dir`, or an error naming the
/// frame and the files it lacks.
fn seven_scenes_frame(dir: &Path, stem: &str) -> Result<FrameFiles, RgbdError> {
    let colour = ["png", "jpg"].iter().map(|e| dir.join(format!("{stem}.color.{e}"))).find(|p| p.is_file());
    let depth = dir.join(format!("{stem}.depth.png"));
    let pose_file = dir.join(format!("{stem}.pose.txt"));
    let missing: Vec<String> = [
        (colour.is_none(), format!("colour image {stem}.color.png or .jpg")),
        (!depth.is_file(), format!("depth image {stem}.depth.png")),
        (!pose_file.is_file(), format!("pose file {stem}.pose.txt")),
    ]
    .into_iter()
    .filter_map(|(lacks, what)| lacks.then_some(what))
    .collect();
    match colour {
        Some(colour) if missing.is_empty() => Ok(FrameFiles { colour, depth, world_from_camera: pose(&pose_file, &numbers(&pose_file)?)? }),
        _ => Err(parse_err(dir, format!("{stem} has no {} (each frame needs a colour image, a depth image and a pose)", missing.join(" and no ")))),
    }
}

/// From pixel centres at integers (OpenCV, these datasets) to pixel centres at +0.5 (gsnav).
fn opencv_to_gsnav(k: Intrinsics) -> Intrinsics {
    Intrinsics { cx: k.cx + 0.5, cy: k.cy + 0.5, ..k }
}

fn png_size(path: &Path) -> Result<(u32, u32), RgbdError> {
    let file = std::fs::File::open(path).map_err(io_err(path))?;
    let reader =
        png::Decoder::new(std::io::BufReader::new(file)).read_info().map_err(|e| RgbdError::Image { path: path.display().to_string(), why: e.to_string() })?;
    let info = reader.info();
    Ok((info.width, info.height))
}

fn read_png(path: &Path) -> Result<(png::OutputInfo, Vec<u8>), RgbdError> {
    let img = |why: String| RgbdError::Image { path: path.display().to_string(), why };
    let file = std::fs::File::open(path).map_err(io_err(path))?;
    let mut reader = png::Decoder::new(std::io::BufReader::new(file)).read_info().map_err(|e| img(e.to_string()))?;
    let size = reader.output_buffer_size().ok_or_else(|| img("image too large".into()))?;
    let mut buf = vec![0; size];
    let info = reader.next_frame(&mut buf).map_err(|e| img(e.to_string()))?;
    buf.truncate(info.buffer_size());
    Ok((info, buf))
}

fn read_depth_u16(path: &Path) -> Result<(u32, u32, Vec<u16>), RgbdError> {
    let (info, buf) = read_png(path)?;
    if info.bit_depth != png::BitDepth::Sixteen || info.color_type != png::ColorType::Grayscale {
        return Err(RgbdError::Image {
            path: path.display().to_string(),
            why: format!("depth must be 16-bit grey, got {:?} {:?}", info.bit_depth, info.color_type),
        });
    }
    Ok((info.width, info.height, buf.chunks_exact(2).map(|c| u16::from_be_bytes([c[0], c[1]])).collect()))
}

fn read_colour(path: &Path) -> Result<(u32, u32, Vec<[f32; 3]>), RgbdError> {
    let img = |why: String| RgbdError::Image { path: path.display().to_string(), why };
    if path.to_str().is_some_and(|n| has_ext(n, &["png"])) {
        let (info, buf) = read_png(path)?;
        if info.bit_depth != png::BitDepth::Eight {
            return Err(img(format!("colour must be 8-bit, got {:?}", info.bit_depth)));
        }
        let channels = match info.color_type {
            png::ColorType::Rgb => 3,
            png::ColorType::Rgba => 4,
            other => return Err(img(format!("colour must be RGB or RGBA, got {other:?}"))),
        };
        let rgb = buf.chunks_exact(channels).map(|c| [c[0], c[1], c[2]].map(|v| f32::from(v) / 255.0)).collect();
        return Ok((info.width, info.height, rgb));
    }
    let file = std::fs::File::open(path).map_err(io_err(path))?;
    let mut decoder = jpeg_decoder::Decoder::new(std::io::BufReader::new(file));
    let pixels = decoder.decode().map_err(|e| img(e.to_string()))?;
    let info = decoder.info().ok_or_else(|| img("no image header".into()))?;
    if info.pixel_format != jpeg_decoder::PixelFormat::RGB24 {
        return Err(img(format!("JPEG must be RGB, got {:?}", info.pixel_format)));
    }
    let rgb = pixels.chunks_exact(3).map(|c| [c[0], c[1], c[2]].map(|v| f32::from(v) / 255.0)).collect();
    Ok((u32::from(info.width), u32::from(info.height), rgb))
}
