//! YOLOX-nano (COCO) as a [`Detector`], run in pure Rust by `tract-onnx` (feature `onnx`).
//!
//! Pre-processing as the model was exported (REFERENCE sec. 6): the image is resized by
//! `r = min(416 / w, 416 / h)` (bilinear) into the top-left corner of a 416 x 416 canvas padded
//! with 114, channels in BGR order, values 0-255, NCHW. The raw output `[1, 3549, 85]` is
//! decoded on the stride 8 / 16 / 32 grids: centre = (o + grid) s, size = exp(o) s, score =
//! objectness x class probability; boxes above `score_threshold` go through per-class NMS and
//! back to image pixels (divided by r). COCO names map to the ObjectNav categories (couch ->
//! sofa, tv -> tv_monitor, potted plant -> plant); other classes are reported with their COCO
//! name.

use crate::detect::{Detection, Detector, DetectorInput};
use std::path::Path;
use tract_onnx::prelude::*;

/// The model's input side.
pub const INPUT_SIZE: usize = 416;
const STRIDES: [usize; 3] = [8, 16, 32];

/// Errors loading or running the model.
#[derive(Debug, thiserror::Error)]
pub enum YoloxError {
    #[error("cannot load the YOLOX model {path}: {message}")]
    Load { path: String, message: String },
    #[error("cannot read the class names {path}: {message}")]
    Classes { path: String, message: String },
    #[error("YOLOX inference failed: {0}")]
    Run(String),
    #[error("YOLOX output has shape {shape:?}, expected [1, {expected}, 5 + classes]")]
    Output { shape: Vec<usize>, expected: usize },
    #[error("the image is {width}x{height} with {pixels} pixels")]
    Image { width: u32, height: u32, pixels: usize },
}

/// Thresholds of the decoder.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct YoloxConfig {
    pub score_threshold: f32,
    pub nms_iou: f32,
}

impl Default for YoloxConfig {
    fn default() -> Self {
        Self { score_threshold: 0.3, nms_iou: 0.45 }
    }
}

pub use crate::detect::objectnav_category;

type Model = Arc<TypedRunnableModel>;

/// The detector.
pub struct YoloxDetector {
    model: Model,
    /// Class names in the model's order (ObjectNav names where they map).
    pub classes: Vec<String>,
    pub config: YoloxConfig,
}

impl std::fmt::Debug for YoloxDetector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("YoloxDetector").field("classes", &self.classes.len()).field("config", &self.config).finish_non_exhaustive()
    }
}

impl YoloxDetector {
    /// Loads `yolox_nano.onnx` and `coco_classes.txt` (one name per line) from a folder.
    pub fn load(dir: &Path, config: YoloxConfig) -> Result<Self, YoloxError> {
        let model_path = dir.join("yolox_nano.onnx");
        let classes_path = dir.join("coco_classes.txt");
        let load_err = |e: &dyn std::fmt::Display| YoloxError::Load { path: model_path.display().to_string(), message: e.to_string() };
        let model = tract_onnx::onnx()
            .model_for_path(&model_path)
            .map_err(|e| load_err(&e))?
            .with_input_fact(0, f32::fact([1, 3, INPUT_SIZE, INPUT_SIZE]).into())
            .map_err(|e| load_err(&e))?
            .into_optimized()
            .map_err(|e| load_err(&e))?
            .into_runnable()
            .map_err(|e| load_err(&e))?;
        let text =
            std::fs::read_to_string(&classes_path).map_err(|e| YoloxError::Classes { path: classes_path.display().to_string(), message: e.to_string() })?;
        let classes: Vec<String> = text.lines().map(str::trim).filter(|l| !l.is_empty()).map(objectnav_category).collect();
        if classes.is_empty() {
            return Err(YoloxError::Classes { path: classes_path.display().to_string(), message: "no class names".into() });
        }
        Ok(Self { model, classes, config })
    }

    /// The letterboxed BGR input tensor and the scale r.
    #[must_use]
    pub fn preprocess(width: u32, height: u32, rgb: &[[u8; 3]]) -> (Tensor, f32) {
        let (w, h) = (width as usize, height as usize);
        let r = (INPUT_SIZE as f32 / w as f32).min(INPUT_SIZE as f32 / h as f32);
        // cv2.resize to (int(w r), int(h r)), as YOLOX's demo does.
        let (nw, nh) = (((w as f32 * r) as usize).clamp(1, INPUT_SIZE), ((h as f32 * r) as usize).clamp(1, INPUT_SIZE));
        let (scale_x, scale_y) = (w as f32 / nw as f32, h as f32 / nh as f32);
        let n = INPUT_SIZE * INPUT_SIZE;
        let mut data = vec![114.0f32; 3 * n];
        for y in 0..nh {
            // Bilinear sample at the pixel centre (OpenCV's INTER_LINEAR convention).
            let sy = ((y as f32 + 0.5) * scale_y - 0.5).clamp(0.0, (h - 1) as f32);
            let (y0, fy) = (sy.floor() as usize, sy - sy.floor());
            let y1 = (y0 + 1).min(h - 1);
            for x in 0..nw {
                let sx = ((x as f32 + 0.5) * scale_x - 0.5).clamp(0.0, (w - 1) as f32);
                let (x0, fx) = (sx.floor() as usize, sx - sx.floor());
                let x1 = (x0 + 1).min(w - 1);
                for c in 0..3 {
                    let p = |yy: usize, xx: usize| f32::from(rgb[yy * w + xx][c]);
                    let v = (p(y0, x0) * (1.0 - fx) + p(y0, x1) * fx) * (1.0 - fy) + (p(y1, x0) * (1.0 - fx) + p(y1, x1) * fx) * fy;
                    // BGR: channel 0 is blue.
                    data[(2 - c) * n + y * INPUT_SIZE + x] = v.round();
                }
            }
        }
        let tensor = tract_ndarray::Array4::from_shape_vec((1, 3, INPUT_SIZE, INPUT_SIZE), data)
            .map_or_else(|_| Tensor::from(tract_ndarray::Array4::<f32>::zeros((1, 3, INPUT_SIZE, INPUT_SIZE))), Tensor::from);
        (tensor, r)
    }

    /// Runs the model on an RGB image: every detection above the score threshold, after NMS.
    pub fn run(&self, width: u32, height: u32, rgb: &[[u8; 3]]) -> Result<Vec<Detection>, YoloxError> {
        if width == 0 || height == 0 || rgb.len() != width as usize * height as usize {
            return Err(YoloxError::Image { width, height, pixels: rgb.len() });
        }
        let (input, r) = Self::preprocess(width, height, rgb);
        let out = self.model.run(tvec!(input.into())).map_err(|e| YoloxError::Run(e.to_string()))?;
        let raw = out.first().ok_or_else(|| YoloxError::Run("no output".into()))?;
        let view = raw.to_plain_array_view::<f32>().map_err(|e| YoloxError::Run(e.to_string()))?;
        let shape = view.shape().to_vec();
        let anchors: usize = STRIDES.iter().map(|s| (INPUT_SIZE / s) * (INPUT_SIZE / s)).sum();
        if shape.len() != 3 || shape[0] != 1 || shape[1] != anchors || shape[2] != 5 + self.classes.len() {
            return Err(YoloxError::Output { shape, expected: anchors });
        }
        let flat: Vec<f32> = view.iter().copied().collect();
        Ok(self.decode(&flat, r, width, height))
    }

    /// Decodes the raw output (anchors x (5 + classes), row-major).
    #[must_use]
    pub fn decode(&self, raw: &[f32], r: f32, width: u32, height: u32) -> Vec<Detection> {
        let k = 5 + self.classes.len();
        let mut boxes: Vec<(usize, f32, [f32; 4])> = Vec::new();
        let mut anchor = 0;
        for s in STRIDES {
            let g = INPUT_SIZE / s;
            for gy in 0..g {
                for gx in 0..g {
                    let row = &raw[anchor * k..(anchor + 1) * k];
                    anchor += 1;
                    let obj = row[4];
                    let (cls, p) = row[5..].iter().enumerate().fold((0, f32::NEG_INFINITY), |best, (i, &v)| if v > best.1 { (i, v) } else { best });
                    let score = obj * p;
                    if !(score >= self.config.score_threshold) {
                        continue;
                    }
                    let sf = s as f32;
                    let (cx, cy) = ((row[0] + gx as f32) * sf, (row[1] + gy as f32) * sf);
                    let (bw, bh) = (row[2].exp() * sf, row[3].exp() * sf);
                    boxes.push((cls, score, [(cx - bw / 2.0) / r, (cy - bh / 2.0) / r, (cx + bw / 2.0) / r, (cy + bh / 2.0) / r]));
                }
            }
        }
        boxes.sort_by(|a, b| b.1.total_cmp(&a.1));
        let iou = |a: &[f32; 4], b: &[f32; 4]| {
            let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
            let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
            let inter = iw * ih;
            inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter).max(1e-9)
        };
        let mut kept: Vec<(usize, f32, [f32; 4])> = Vec::new();
        for b in boxes {
            if kept.iter().all(|k| k.0 != b.0 || iou(&k.2, &b.2) <= self.config.nms_iou) {
                kept.push(b);
            }
        }
        kept.into_iter()
            .filter_map(|(cls, score, b)| {
                let clamp = |v: f32, hi: u32| v.round().clamp(0.0, hi as f32) as u32;
                let bbox = [clamp(b[0], width), clamp(b[1], height), clamp(b[2], width), clamp(b[3], height)];
                (bbox[2] > bbox[0] && bbox[3] > bbox[1]).then(|| Detection {
                    category: self.classes[cls].clone(),
                    score,
                    bbox,
                    pixels: (bbox[2] - bbox[0]) * (bbox[3] - bbox[1]),
                    instance_id: None,
                })
            })
            .collect()
    }
}

impl Detector for YoloxDetector {
    fn name(&self) -> String {
        "yolox-nano".into()
    }

    fn detect(&mut self, input: &DetectorInput<'_>, targets: &[String]) -> Vec<Detection> {
        // A failed inference reports nothing (the navigator keeps exploring); the error is not
        // recoverable per frame and is caught by the detector's tests.
        self.run(input.width, input.height, input.rgb)
            .map(|d| d.into_iter().filter(|d| targets.is_empty() || targets.contains(&d.category)).collect())
            .unwrap_or_default()
    }
}
