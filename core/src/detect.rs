//! Detectors behind one trait. `semantic` reads the instance-id image a simulator (or the map's
//! per-Gaussian labels) provides and maps instances to categories, with a configurable error
//! model (misses, false positives, confusions) so that an oracle detector can be made
//! imperfect on purpose. (`yolox` via tract and `http` come later.)

use std::collections::HashMap;

/// What a detector looks at.
#[derive(Clone, Copy, Debug)]
pub struct DetectorInput<'a> {
    pub width: u32,
    pub height: u32,
    /// RGB, row-major.
    pub rgb: &'a [[u8; 3]],
    /// Instance id per pixel, when the source has one (0 = none).
    pub semantic: Option<&'a [u32]>,
}

/// One detection, in pixel coordinates of the input.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    pub category: String,
    pub score: f32,
    /// x0, y0, x1, y1 (exclusive), pixels.
    pub bbox: [u32; 4],
    pub pixels: u32,
    /// The instance it came from, for detectors that know it.
    pub instance_id: Option<u32>,
}

/// A detector.
pub trait Detector {
    fn name(&self) -> String;
    /// Detections of any of `targets` (all categories when empty).
    fn detect(&mut self, input: &DetectorInput<'_>, targets: &[String]) -> Vec<Detection>;
}

/// The semantic detector's error model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErrorModel {
    /// Probability that a visible instance is not reported.
    pub miss_rate: f32,
    /// Probability per call of one false positive of a target category.
    pub false_positive_rate: f32,
    /// Probability that a reported instance gets another category.
    pub confusion_rate: f32,
    pub seed: u64,
}

impl Default for ErrorModel {
    /// A perfect oracle.
    fn default() -> Self {
        Self { miss_rate: 0.0, false_positive_rate: 0.0, confusion_rate: 0.0, seed: 0 }
    }
}

/// Detector over an instance-id image.
#[derive(Clone, Debug)]
pub struct SemanticDetector {
    /// Instance id -> category.
    pub categories: HashMap<u32, String>,
    /// Instances smaller than this many pixels are not reported.
    pub min_pixels: u32,
    pub errors: ErrorModel,
    rng: u64,
}

impl SemanticDetector {
    #[must_use]
    pub fn new(categories: HashMap<u32, String>, errors: ErrorModel) -> Self {
        Self { categories, min_pixels: 50, errors, rng: errors.seed }
    }

    fn uniform(&mut self) -> f32 {
        self.rng = self.rng.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.rng;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    }
}

impl Detector for SemanticDetector {
    fn name(&self) -> String {
        "semantic".into()
    }

    fn detect(&mut self, input: &DetectorInput<'_>, targets: &[String]) -> Vec<Detection> {
        let Some(sem) = input.semantic else { return Vec::new() };
        let w = input.width;
        // Per instance: pixel count and bounding box.
        let mut boxes: HashMap<u32, (u32, [u32; 4])> = HashMap::new();
        for (p, &id) in sem.iter().enumerate() {
            if id == 0 {
                continue;
            }
            let (x, y) = (p as u32 % w, p as u32 / w);
            let e = boxes.entry(id).or_insert((0, [x, y, x + 1, y + 1]));
            e.0 += 1;
            e.1 = [e.1[0].min(x), e.1[1].min(y), e.1[2].max(x + 1), e.1[3].max(y + 1)];
        }
        let mut ids: Vec<u32> = boxes.keys().copied().collect();
        ids.sort_unstable();
        let wanted = |c: &str| targets.is_empty() || targets.iter().any(|t| t == c);
        let mut out = Vec::new();
        for id in ids {
            let (pixels, bbox) = boxes[&id];
            let Some(cat) = self.categories.get(&id).cloned() else { continue };
            if pixels < self.min_pixels {
                continue;
            }
            if self.uniform() < self.errors.miss_rate {
                continue;
            }
            let category = if self.uniform() < self.errors.confusion_rate && !targets.is_empty() {
                let k = (self.uniform() * targets.len() as f32) as usize % targets.len();
                targets[k].clone()
            } else {
                cat
            };
            if wanted(&category) {
                let score = (pixels as f32 / (input.width * input.height) as f32 * 20.0).clamp(0.3, 1.0);
                out.push(Detection { category, score, bbox, pixels, instance_id: Some(id) });
            }
        }
        if !targets.is_empty() && self.uniform() < self.errors.false_positive_rate {
            let k = (self.uniform() * targets.len() as f32) as usize % targets.len();
            let (bw, bh) = ((input.width / 6).max(1), (input.height / 6).max(1));
            let x0 = (self.uniform() * (input.width - bw) as f32) as u32;
            let y0 = (self.uniform() * (input.height - bh) as f32) as u32;
            out.push(Detection { category: targets[k].clone(), score: 0.3, bbox: [x0, y0, x0 + bw, y0 + bh], pixels: bw * bh, instance_id: None });
        }
        out
    }
}
