//! Active perception (paper section 3.1.2, appendix A): instead of a passive 360 deg spin, render
//! the panoramic opacity field of the map around the agent, cluster the pixels whose opacity is
//! below tau (0.3) with DBSCAN in (pitch, yaw), and turn the real camera toward the centroid of
//! the largest cluster:
//! `(theta*, phi*) = Centroid(argmax_{C in Gamma({(theta, phi) : O~(theta, phi) < tau})} S(C))`.
//! It stops when the unobserved share of the panorama is small.
//!
//! Two details the paper leaves open, decided here: a pixel counts by the solid angle it covers
//! (the panorama's pinhole views have up to 4x more pixels per degree at their edges than at
//! their centres, which would pull centroids toward the view edges), and clusters that meet
//! across the panorama's +-180 deg yaw seam are merged.

use crate::dbscan::{self, DbscanError};
use gsnav_renderer::camera::{CameraError, PanoramaCamera, look_at};
use gsnav_renderer::raster::{RenderError, RenderOptions, render};
use gsnav_renderer::{Camera, GaussianSet};
use nalgebra::{Isometry3, Point3, Vector3};

/// Errors of active perception.
#[derive(Debug, thiserror::Error)]
pub enum ActiveError {
    #[error("active perception config value {name} is invalid: {why}")]
    Config { name: &'static str, why: String },
    #[error(transparent)]
    Camera(#[from] CameraError),
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error(transparent)]
    Dbscan(#[from] DbscanError),
}

/// Parameters (paper values where the paper gives them).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActiveConfig {
    /// Pixels with rendered opacity below tau count as unobserved (paper: 0.3).
    pub tau: f32,
    /// DBSCAN neighbourhood radius in degrees of (pitch, yaw).
    pub eps_deg: f64,
    /// DBSCAN minimum samples (the point itself included, as scikit-learn counts).
    pub min_samples: usize,
    /// Stop when the largest unobserved cluster covers less than this share of the panorama.
    pub stop_fraction: f32,
    /// The agent's turn and look steps (degrees): the paper's 30 and 40.
    pub turn_step_deg: f32,
    pub look_step_deg: f32,
    /// Camera tilt limits relative to level (degrees, up positive).
    pub min_pitch_deg: f32,
    pub max_pitch_deg: f32,
    /// Execute the pitch steps too (look up / look down, then back to level before moving on),
    /// as the paper's active perception moves the camera in pitch and yaw; false turns in yaw
    /// only. A config without the key (a recording made before it existed) reads false, so
    /// such recordings replay as they ran; the presets and `Default` have true.
    #[serde(default)]
    pub execute_pitch: bool,
}

impl Default for ActiveConfig {
    fn default() -> Self {
        Self {
            tau: 0.3,
            // The 120 x 150 px views of 120 x 150 deg span up to 2.9 deg per pixel at their
            // centres, so the neighbourhood must reach past the next pixel.
            eps_deg: 5.0,
            min_samples: 10,
            stop_fraction: 0.02,
            turn_step_deg: 30.0,
            look_step_deg: 40.0,
            min_pitch_deg: -80.0,
            max_pitch_deg: 80.0,
            execute_pitch: true,
        }
    }
}

impl ActiveConfig {
    pub fn validate(&self) -> Result<(), ActiveError> {
        let bad = |name, why: String| Err(ActiveError::Config { name, why });
        if !(self.tau > 0.0 && self.tau < 1.0) {
            return bad("tau", format!("must be in (0, 1), got {}", self.tau));
        }
        if !(self.eps_deg > 0.0 && self.eps_deg.is_finite()) {
            return bad("eps_deg", format!("must be finite and positive, got {}", self.eps_deg));
        }
        if self.min_samples == 0 {
            return bad("min_samples", "must be at least 1".into());
        }
        if !(self.stop_fraction >= 0.0 && self.stop_fraction < 1.0) {
            return bad("stop_fraction", format!("must be in [0, 1), got {}", self.stop_fraction));
        }
        // One turn or look of the agent: at least 1 deg (a tiny step would queue millions of
        // turns), at most half a turn.
        if !((1.0..=180.0).contains(&self.turn_step_deg) && (1.0..=180.0).contains(&self.look_step_deg)) {
            return bad("turn_step_deg/look_step_deg", format!("must be in [1, 180] deg, got {} and {}", self.turn_step_deg, self.look_step_deg));
        }
        for (name, v) in [("min_pitch_deg", self.min_pitch_deg), ("max_pitch_deg", self.max_pitch_deg)] {
            if !(v.is_finite() && (-90.0..=90.0).contains(&v)) {
                return bad(name, format!("must be finite, -90 to 90 deg, got {v}"));
            }
        }
        if !(self.min_pitch_deg < self.max_pitch_deg) {
            return bad("min_pitch_deg/max_pitch_deg", "need min < max".into());
        }
        Ok(())
    }
}

/// The discrete camera motion toward the target: `yaw_steps` turns (positive = right), then
/// `pitch_steps` looks (positive = up).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ViewAdjustment {
    pub yaw_steps: i32,
    pub pitch_steps: i32,
}

/// Everything one active-perception decision used, for the viewer.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct ActivePerception {
    /// The concatenated panorama's opacity (width x height, row-major).
    #[serde(with = "gsnav_renderer::pixels")]
    pub opacity: Vec<f32>,
    pub width: u32,
    pub height: u32,
    /// Per pixel: DBSCAN cluster of the unobserved pixel, -1 for noise, -2 for observed.
    #[serde(with = "gsnav_renderer::pixels")]
    pub cluster_of_pixel: Vec<i32>,
    /// Share of unobserved pixels.
    pub unobserved_fraction: f32,
    /// Pixels in each cluster (after merging across the seam).
    pub cluster_sizes: Vec<usize>,
    /// Centroid (yaw right, pitch up, degrees, relative to the agent's heading and level) of the
    /// largest cluster.
    pub target_deg: Option<(f32, f32)>,
    /// `None` once the largest cluster is below `stop_fraction`: the view is complete enough.
    pub adjustment: Option<ViewAdjustment>,
}

/// Union-find root with path halving.
fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

/// Merges clusters whose points meet across the +-180 deg yaw seam (within `eps_deg`), and
/// renumbers them 0.. in order of first appearance.
fn merge_across_seam(points: &[[f64; 2]], labels: &mut [i32], eps_deg: f64) {
    let n_clusters = labels.iter().copied().max().map_or(0, |m| (m + 1).max(0) as usize);
    if n_clusters < 2 {
        return;
    }
    let mut parent: Vec<usize> = (0..n_clusters).collect();
    let right: Vec<usize> = (0..points.len()).filter(|&i| labels[i] >= 0 && points[i][1] > 180.0 - eps_deg).collect();
    let left: Vec<usize> = (0..points.len()).filter(|&i| labels[i] >= 0 && points[i][1] < -180.0 + eps_deg).collect();
    for &a in &right {
        for &b in &left {
            let dp = points[a][0] - points[b][0];
            let dy = points[a][1] - points[b][1] - 360.0;
            if dp * dp + dy * dy <= eps_deg * eps_deg {
                let (ra, rb) = (find(&mut parent, labels[a] as usize), find(&mut parent, labels[b] as usize));
                if ra != rb {
                    parent[ra.max(rb)] = ra.min(rb);
                }
            }
        }
    }
    let mut renumber = vec![-1i32; n_clusters];
    let mut next = 0;
    for l in labels.iter_mut() {
        if *l >= 0 {
            let root = find(&mut parent, *l as usize);
            if renumber[root] < 0 {
                renumber[root] = next;
                next += 1;
            }
            *l = renumber[root];
        }
    }
}

/// The level panorama rig at a camera: same position, yaw of the camera's forward axis.
pub fn level_rig(world_from_camera: &Isometry3<f32>, up: &Vector3<f32>) -> Result<Isometry3<f32>, ActiveError> {
    let eye = Point3::from(world_from_camera.translation.vector);
    let up = up.normalize();
    let forward = world_from_camera.rotation * Vector3::z();
    let mut h = forward - up * up.dot(&forward);
    if h.norm() < 1e-6 {
        // Looking straight up or down: use the camera's image-up as the heading.
        h = world_from_camera.rotation * -Vector3::y();
    }
    Ok(look_at(&eye, &(eye + h.normalize()), &up)?)
}

/// Runs one active-perception decision for a camera at `world_from_camera` whose current pitch
/// (degrees, up positive) is `pitch_deg`, in a world whose up direction is `up`.
pub fn plan_view(
    g: &GaussianSet,
    world_from_camera: &Isometry3<f32>,
    pitch_deg: f32,
    up: &Vector3<f32>,
    config: &ActiveConfig,
) -> Result<ActivePerception, ActiveError> {
    config.validate()?;
    let pano = PanoramaCamera::paper(level_rig(world_from_camera, up)?);
    let out = render(g, &Camera::Panorama(pano), &RenderOptions::default())?;
    let (width, height) = (out.width, out.height);
    let mut points = Vec::new();
    let mut pixels = Vec::new();
    for v in 0..height {
        for u in 0..width {
            let p = (v * width + u) as usize;
            if out.opacity[p] < config.tau {
                let (_, yaw, pitch) = pano.pixel_direction(u as f32 + 0.5, v as f32 + 0.5);
                points.push([f64::from(pitch.to_degrees()), f64::from(yaw.to_degrees())]);
                pixels.push(p);
            }
        }
    }
    let n = (width * height) as usize;
    let mut cluster_of_pixel = vec![-2; n];
    // Solid angle of each pixel (relative): cos^3 of its angle to its view's optical axis.
    let k = pano.view_intrinsics();
    let weight = |p: usize| {
        let u = (p as u32 % width) % pano.view_width;
        let v = p as u32 / width;
        let xn = (u as f32 + 0.5 - k.cx) / k.fx;
        let yn = (v as f32 + 0.5 - k.cy) / k.fy;
        (1.0 + xn * xn + yn * yn).powf(-1.5)
    };
    let total_weight: f32 = (0..n).map(weight).sum();
    let unobserved_fraction = pixels.iter().map(|&p| weight(p)).sum::<f32>() / total_weight;
    if points.is_empty() {
        return Ok(ActivePerception {
            opacity: out.opacity,
            width,
            height,
            cluster_of_pixel,
            unobserved_fraction,
            cluster_sizes: Vec::new(),
            target_deg: None,
            adjustment: None,
        });
    }
    let mut clusters = dbscan::dbscan(&points, config.eps_deg, config.min_samples)?;
    merge_across_seam(&points, &mut clusters.labels, config.eps_deg);
    let n_clusters = clusters.labels.iter().copied().max().map_or(0, |m| (m + 1).max(0) as usize);
    let mut sizes = vec![0usize; n_clusters];
    let mut areas = vec![0.0f32; n_clusters];
    for (&p, &l) in pixels.iter().zip(&clusters.labels) {
        cluster_of_pixel[p] = l;
        if l >= 0 {
            sizes[l as usize] += 1;
            areas[l as usize] += weight(p);
        }
    }
    let Some((largest, &area)) = areas.iter().enumerate().filter(|(i, _)| sizes[*i] > 0).max_by(|a, b| a.1.total_cmp(b.1).then(b.0.cmp(&a.0))) else {
        return Ok(ActivePerception {
            opacity: out.opacity,
            width,
            height,
            cluster_of_pixel,
            unobserved_fraction,
            cluster_sizes: sizes,
            target_deg: None,
            adjustment: None,
        });
    };
    // Centroid by solid angle: mean pitch, circular mean yaw (the cluster may cross the seam).
    let (mut pitch_sum, mut sin_sum, mut cos_sum, mut w_sum) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for ((pt, &l), &p) in points.iter().zip(&clusters.labels).zip(&pixels) {
        if l == largest as i32 {
            let w = f64::from(weight(p));
            pitch_sum += w * pt[0];
            sin_sum += w * pt[1].to_radians().sin();
            cos_sum += w * pt[1].to_radians().cos();
            w_sum += w;
        }
    }
    let size = area / total_weight;
    let pitch = (pitch_sum / w_sum) as f32;
    let yaw = sin_sum.atan2(cos_sum).to_degrees() as f32;
    let adjustment = (size >= config.stop_fraction).then(|| {
        let yaw_steps = (yaw / config.turn_step_deg).round() as i32;
        let wanted_pitch = pitch.clamp(config.min_pitch_deg, config.max_pitch_deg);
        let pitch_steps = ((wanted_pitch - pitch_deg) / config.look_step_deg).round() as i32;
        ViewAdjustment { yaw_steps, pitch_steps }
    });
    Ok(ActivePerception {
        opacity: out.opacity,
        width,
        height,
        cluster_of_pixel,
        unobserved_fraction,
        cluster_sizes: sizes,
        target_deg: Some((yaw, pitch)),
        adjustment,
    })
}
