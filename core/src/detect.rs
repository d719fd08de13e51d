//! Detectors behind one trait. `semantic` reads the instance-id image a simulator (or the map's
//! per-Gaussian labels) provides and maps instances to categories, with a configurable error
//! model (misses, false positives, confusions) so that an oracle detector can be made
//! imperfect on purpose; [`HttpDetector`] asks an external detector behind a JSON endpoint.
//! YOLOX-nano through tract is `crate::yolox` (the `onnx` feature).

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
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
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
    /// Why the last [`Self::detect`] reported nothing because it failed (a remote detector's
    /// transport, status or format error), once: the navigator records it as an event.
    fn take_error(&mut self) -> Option<String> {
        None
    }
}

pub use crate::redact::shown_url;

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

/// Why the HTTP detector returned nothing.
#[derive(Debug, thiserror::Error)]
pub enum DetectError {
    #[error("{url} needs HTTPS, but gsnav-core was built without the `tls` feature")]
    TlsUnavailable { url: String },
    #[error("detector request to {url} failed: {message}")]
    Transport { url: String, message: String },
    #[error("detector at {url} answered HTTP {status}: {excerpt}")]
    HttpStatus { url: String, status: u16, excerpt: String },
    #[error("detector at {url} answered something that is not a detection list ({why}): {excerpt}")]
    Malformed { url: String, why: String, excerpt: String },
}

#[derive(serde::Deserialize)]
struct HttpReply {
    detections: Vec<HttpDetection>,
}

#[derive(serde::Deserialize)]
struct HttpDetection {
    #[serde(alias = "label", alias = "class")]
    category: String,
    score: f32,
    bbox: [f32; 4],
}

/// An external detector behind a JSON endpoint (for example an open-vocabulary model such as
/// YOLOE or Grounding DINO served from Python). Request:
/// `POST {url}` with `{"width", "height", "targets": [...], "image": "data:image/png;base64,..."}`;
/// answer: `{"detections": [{"category" (or "label"), "score", "bbox": [x0, y0, x1, y1]}]}` in
/// pixels. Boxes are clamped to the image; a score outside [0, 1] or a bad box is an error.
/// The URL's credentials (user info, query) never reach an error, a reply excerpt or `Debug`.
pub struct HttpDetector {
    pub url: String,
    agent: ureq::Agent,
    /// The last failure (a frame with a failed request reports no detections).
    pub last_error: Option<String>,
    /// Requests per frame before the frame counts as failed (1: no retry).
    pub attempts: u32,
}

impl HttpDetector {
    pub fn new(url: &str, timeout: std::time::Duration) -> Result<Self, DetectError> {
        if url.trim().to_ascii_lowercase().starts_with("https://") && !cfg!(feature = "tls") {
            return Err(DetectError::TlsUnavailable { url: shown_url(url) });
        }
        let agent: ureq::Agent =
            ureq::Agent::config_builder().timeout_global(Some(timeout)).http_status_as_error(false).user_agent("gsnav-detector/0.1").build().into();
        Ok(Self { url: url.into(), agent, last_error: None, attempts: 1 })
    }

    /// Up to `attempts` requests per frame (at least 1) before the frame counts as failed.
    #[must_use]
    pub fn with_attempts(mut self, attempts: u32) -> Self {
        self.attempts = attempts.max(1);
        self
    }

    /// Any text for an error: every URL in it shown without credentials, and this URL's
    /// password replaced (a server may echo it).
    fn redact(&self, text: &str) -> String {
        crate::redact::redact_secrets(&crate::redact::redact_urls(text), &crate::redact::url_secrets(&self.url))
    }

    /// One request.
    pub fn request(&self, input: &DetectorInput<'_>, targets: &[String]) -> Result<Vec<Detection>, DetectError> {
        let img = gsnav_renderer::image::Image::from_vec(input.width, input.height, input.rgb.to_vec()).ok_or_else(|| DetectError::Malformed {
            url: shown_url(&self.url),
            why: "the input image has the wrong pixel count".into(),
            excerpt: String::new(),
        })?;
        let png = crate::annotate::encode_png(&img);
        let body = serde_json::json!({
            "width": input.width,
            "height": input.height,
            "targets": targets,
            "image": crate::policy::QueryImage::png("observation", png).data_url(),
        });
        let shown = shown_url(&self.url);
        let transport = |e: ureq::Error| DetectError::Transport { url: shown.clone(), message: self.redact(&e.to_string()) };
        let mut response = self.agent.post(&self.url).header("Content-Type", "application/json").send(body.to_string().as_bytes()).map_err(transport)?;
        let status = response.status().as_u16();
        let text = response.body_mut().with_config().limit(16 << 20).read_to_string().map_err(transport)?;
        let excerpt = crate::policy::excerpt(&self.redact(&text), 200);
        if status != 200 {
            return Err(DetectError::HttpStatus { url: shown, status, excerpt });
        }
        let reply: HttpReply =
            serde_json::from_str(&text).map_err(|e| DetectError::Malformed { url: shown.clone(), why: e.to_string(), excerpt: excerpt.clone() })?;
        let (w, h) = (input.width as f32, input.height as f32);
        reply
            .detections
            .into_iter()
            .map(|d| {
                let bad = |why: String| DetectError::Malformed { url: shown.clone(), why, excerpt: excerpt.clone() };
                if !(d.score.is_finite() && (0.0..=1.0).contains(&d.score)) {
                    return Err(bad(format!("score {} is not in [0, 1]", d.score)));
                }
                if !d.bbox.iter().all(|v| v.is_finite()) || d.bbox[2] <= d.bbox[0] || d.bbox[3] <= d.bbox[1] {
                    return Err(bad(format!("box {:?} is not [x0, y0, x1, y1] with x1 > x0, y1 > y0", d.bbox)));
                }
                let c = |v: f32, hi: f32| v.round().clamp(0.0, hi) as u32;
                let bbox = [c(d.bbox[0], w), c(d.bbox[1], h), c(d.bbox[2], w), c(d.bbox[3], h)];
                let category = objectnav_category(&d.category);
                Ok(Detection { category, score: d.score, bbox, pixels: (bbox[2] - bbox[0]) * (bbox[3] - bbox[1]), instance_id: None })
            })
            .filter(|d| d.as_ref().map_or(true, |d| d.pixels > 0 && (targets.is_empty() || targets.contains(&d.category))))
            .collect()
    }
}

/// Shows the URL as [`shown_url`] does.
impl std::fmt::Debug for HttpDetector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HttpDetector").field("url", &shown_url(&self.url)).field("last_error", &self.last_error).finish_non_exhaustive()
    }
}

impl Detector for HttpDetector {
    fn name(&self) -> String {
        format!("http:{}", shown_url(&self.url))
    }

    fn detect(&mut self, input: &DetectorInput<'_>, targets: &[String]) -> Vec<Detection> {
        let mut last = None;
        for _ in 0..self.attempts.max(1) {
            match self.request(input, targets) {
                Ok(d) => {
                    self.last_error = None;
                    return d;
                }
                Err(e) => last = Some(e.to_string()),
            }
        }
        self.last_error = last;
        Vec::new()
    }

    fn take_error(&mut self) -> Option<String> {
        self.last_error.take()
    }
}

pub use crate::categories::objectnav_category;
