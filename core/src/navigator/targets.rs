//! Targets: detections of the target placed by depth, re-verified into the goal; depthless
//! ones tracked into sightings beyond the depth range ([`crate::sighting`]); other objects seen
//! beyond the range kept as context sightings.

use super::events::{EventSink, NavEvent};
use super::memory::{Goal, Rejection};
use super::{DETECTOR_FAILURES_IN_A_ROW_MAX, NavError, Navigator, timed};
use crate::detect::{Detection, DetectorInput};
use crate::observation::Observation;
use crate::sighting::Sighting;
use crate::verify::{CameraView, Verification, verify_candidate_seen};
use nalgebra::{Point3, Vector3};
use std::collections::HashMap;

/// A depthless pixel whose ray meets the floor this much short of the frame's farthest valid
/// depth is taken as nearer than the sensor's minimum range (`Navigator::may_lie_beyond`; a
/// margin for rounding, not for noise: the simulator's depth is exact).
const FLOOR_HIT_TOLERANCE_M: f64 = 0.05;

impl Navigator {
    /// A detection of the target with enough pixels becomes a candidate; re-verified (or
    /// trusted, with re-verification off) it becomes the goal.
    pub(super) fn detect_target(&mut self, obs: &Observation, out: &mut dyn EventSink) -> Result<(), NavError> {
        let mut glimpses = Vec::new();
        self.detect_target_placed(obs, &mut glimpses, out)?;
        let made = self.mem.sightings.observe(self.mem.steps, glimpses, &self.config.sighting);
        for i in made {
            let sighting = self.mem.sightings.sightings[i].clone();
            let mut approach_xz_m = None;
            let mut replanned = false;
            if !matches!(self.mem.goal, Some(Goal::Target { .. })) {
                if self.config.sighting.approach {
                    // Walk along the ray to the farthest known floor before the depth range.
                    approach_xz_m = self.sighting_approach_point(obs, &sighting)?;
                    if let Some(xz_m) = approach_xz_m {
                        self.mem.sightings.sightings[i].followed = true;
                        self.mem.pending.clear();
                        self.set_goal(Some(Goal::Sighting { xz_m }));
                    }
                } else if self.config.sighting.replan
                    && self.planner.reads_views()
                    && self.mem.pending.is_empty()
                    && let Some(Goal::Frontier { xz_m, .. }) = self.mem.goal
                {
                    // Only a planner that reads the views can use a sighting: ask it again at
                    // once on the way to a frontier.
                    out.emit(&NavEvent::Replanned { step: self.mem.steps, xz_m });
                    self.set_goal(None);
                    replanned = true;
                }
            }
            out.emit(&NavEvent::Sighted { step: self.mem.steps, sighting, replanned, approach_xz_m });
        }
        Ok(())
    }

    /// Where to walk to bring a sighting into the depth range: the farthest traversable cell of
    /// the exploration map on its ray short of `min_range_m - 0.5 m` (the ray is a line of
    /// sight, over what the map may hold as obstacles on it, low furniture, which the local
    /// planner walks round); with none, the farthest cell there that is not an obstacle
    /// (unknown cells are free to the local planner). At least 1 m from the agent (`None`: no
    /// such cell).
    fn sighting_approach_point(&mut self, obs: &Observation, s: &Sighting) -> Result<Option<[f64; 2]>, NavError> {
        let Some(emap) = self.step_exploration_map(self.feet_y(&obs.world_from_camera))? else { return Ok(None) };
        let agent = obs.agent_xz_m();
        let cell_m = emap.obstacles.cell_size_m();
        let mut unknown = None;
        let mut t = s.min_range_m - 0.5;
        while t > 0.0 {
            let p = [s.origin_xz_m[0] + t * s.direction_xz[0], s.origin_xz_m[1] + t * s.direction_xz[1]];
            if (p[0] - agent[0]).hypot(p[1] - agent[1]) < 1.0 {
                break;
            }
            match emap.obstacles.cell_at_m(p) {
                Some(c) if emap.traversable[c] => return Ok(Some(p)),
                Some(c) if !emap.obstacles[c] => {
                    unknown.get_or_insert(p);
                }
                _ => {}
            }
            t -= cell_m;
        }
        Ok(unknown)
    }

    /// [`Self::detect_target`] for detections with depth; those of the target without any go
    /// to `glimpses`.
    fn detect_target_placed(&mut self, obs: &Observation, glimpses: &mut Vec<Sighting>, out: &mut dyn EventSink) -> Result<(), NavError> {
        let k = obs.intrinsics;
        let input = DetectorInput { width: k.width, height: k.height, rgb: &obs.rgb.data, semantic: obs.semantic_data() };
        let dets = timed!(self.timings.detection_ms, self.detector.detect(&input, std::slice::from_ref(&self.target)));
        if let Some(error) = self.detector.take_error() {
            self.mem.detector_failures_in_a_row += 1;
            if self.mem.detector_failures_in_a_row >= DETECTOR_FAILURES_IN_A_ROW_MAX {
                return Err(NavError::Detector { frames: self.mem.detector_failures_in_a_row, last: error });
            }
            out.emit(&NavEvent::DetectorFailed { step: self.mem.steps, error });
        } else {
            self.mem.detector_failures_in_a_row = 0;
        }
        if !dets.is_empty() {
            out.emit(&NavEvent::Detections { step: self.mem.steps, detections: dets.clone() });
        }
        let approaching = matches!(self.mem.goal, Some(Goal::Target { .. }));
        let mut candidates: Vec<&Detection> = dets.iter().filter(|d| d.pixels >= self.config.min_target_pixels).collect();
        candidates.sort_by_key(|d| std::cmp::Reverse(d.pixels));
        for best in candidates {
            // The target's position: the median of its back-projected pixels (of its instance
            // mask when the detector knows it, else of its box) and its nearest visible point.
            let (mut xs, mut ys, mut zs) = (Vec::new(), Vec::new(), Vec::new());
            let agent = obs.agent_xz_m();
            let mut nearest = (f64::INFINITY, [0.0f64; 2]);
            for (x, y, p) in Self::object_pixels(obs, best) {
                let d = obs.depth_m.data[p];
                if d > 0.0 && d.is_finite() {
                    let w = obs.world_from_camera * Point3::from(k.unproject(x as f32 + 0.5, y as f32 + 0.5) * d);
                    xs.push(w.x);
                    ys.push(w.y);
                    zs.push(w.z);
                    let dist = (f64::from(w.x) - agent[0]).hypot(f64::from(w.z) - agent[1]);
                    if dist < nearest.0 {
                        nearest = (dist, [f64::from(w.x), f64::from(w.z)]);
                    }
                }
            }
            if xs.is_empty() {
                if let Some(g) = self.glimpse(obs, best) {
                    glimpses.push(g);
                }
                continue;
            }
            if let Some(id) = best.instance_id {
                // Placed by depth now: a candidate like any other.
                self.mem.sightings.forget_instance(id);
            }
            let mid = xs.len() / 2;
            let median = |v: &mut Vec<f32>| *v.select_nth_unstable_by(mid, f32::total_cmp).1;
            let centre_m = [median(&mut xs), median(&mut ys), median(&mut zs)];
            let centre = [f64::from(centre_m[0]), f64::from(centre_m[2])];
            let near = |list: &[[f64; 2]], r: f64| list.iter().any(|f| (f[0] - centre[0]).hypot(f[1] - centre[1]) < r);
            if near(&self.mem.failed_targets, 1.0) {
                continue;
            }
            if approaching {
                // Refine the target being approached; other detections wait until it is done.
                let same = match (best.instance_id, self.mem.target_instance) {
                    (Some(a), Some(b)) => a == b,
                    _ => self.mem.target_centre_xz_m.is_some_and(|c| (c[0] - centre[0]).hypot(c[1] - centre[1]) < 1.0),
                };
                if same || !self.config.reverification {
                    self.mem.target_centre_xz_m = Some(centre);
                    // The goal follows the object's nearest visible point, but while the agent
                    // turns in place only to a nearer one: which of its points is in view
                    // changes with every turn, and following each one made the agent turn left
                    // and right between two of them, in place, until the target was given up as
                    // stalled (house 1110, a sofa 5 m away).
                    let now_m = match self.mem.goal {
                        Some(Goal::Target { xz_m }) => (xz_m[0] - agent[0]).hypot(xz_m[1] - agent[1]),
                        _ => f64::INFINITY,
                    };
                    let moved = self.mem.target_refined_at_xz_m.is_none_or(|p| (p[0] - agent[0]).hypot(p[1] - agent[1]) > 0.05);
                    if moved || nearest.0 < now_m {
                        self.mem.goal = Some(Goal::Target { xz_m: nearest.1 });
                        self.mem.target_refined_at_xz_m = Some(agent);
                    }
                    return Ok(());
                }
                continue;
            }
            if self.config.reverification {
                let same_candidate = |r: &Rejection| match (best.instance_id, r.instance) {
                    (Some(a), Some(b)) => a == b,
                    _ => (r.centre_xz_m[0] - centre[0]).hypot(r.centre_xz_m[1] - centre[1]) < 0.5,
                };
                let earlier = self.mem.rejected.iter().position(same_candidate);
                if let Some(i) = earlier
                    && (best.pixels as f32) < self.config.reverify_pixel_growth * self.mem.rejected[i].pixels as f32
                {
                    continue;
                }
                let centre_point = Point3::new(centre_m[0], centre_m[1], centre_m[2]);
                let verification = timed!(
                    self.timings.reverification_ms,
                    verify_candidate_seen(
                        &self.map.gaussians,
                        &obs.world_from_camera,
                        &centre_point,
                        best,
                        &self.target,
                        &Vector3::y(),
                        Some(CameraView { width: k.width, height: k.height, rgb: &obs.rgb.data }),
                        self.verifier.as_mut(),
                        &self.config.verify
                    )
                )?;
                let confirmed = verification.confirmed;
                let verification = if self.config.keep_images {
                    verification
                } else {
                    Verification {
                        steps: verification
                            .steps
                            .into_iter()
                            .map(|mut s| {
                                s.view.colour.clear();
                                s.view.opacity.clear();
                                s.view.semantic = None;
                                s
                            })
                            .collect(),
                        ..verification
                    }
                };
                out.emit(&NavEvent::Verified { step: self.mem.steps, detection: best.clone(), centre_m, verification });
                if !confirmed {
                    let rejection = Rejection { instance: best.instance_id, centre_xz_m: centre, pixels: best.pixels };
                    match earlier {
                        Some(i) => self.mem.rejected[i] = rejection,
                        None => self.mem.rejected.push(rejection),
                    }
                    continue;
                }
            }
            // Head for the object's nearest visible point (success is measured to the object's
            // extent, not its centre), remembering the centre to recognise the object again.
            self.mem.target_centre_xz_m = Some(centre);
            self.mem.target_instance = best.instance_id;
            out.emit(&NavEvent::Detected { step: self.mem.steps, category: best.category.clone(), pixels: best.pixels, xz_m: nearest.1 });
            self.set_goal(Some(Goal::Target { xz_m: nearest.1 }));
            return Ok(());
        }
        Ok(())
    }

    /// Objects other than the target with no valid depth on any of their pixels (beyond the
    /// sensor's range), by the observation's instance labels: kept as context sightings
    /// (`sighting.context`).
    pub(super) fn observe_context(&mut self, obs: &Observation, out: &mut dyn EventSink) {
        let cfg = self.config.sighting;
        let Some(sem) = obs.semantic_data().filter(|_| cfg.context) else { return };
        let k = obs.intrinsics;
        let w = k.width as usize;
        // Per instance: whether any pixel has valid depth, and the pixel centres (u, v).
        let mut per: HashMap<u32, (bool, Vec<f32>, Vec<f32>)> = HashMap::new();
        for (p, &id) in sem.iter().enumerate() {
            if id == 0 || !self.context_categories.contains_key(&id) {
                continue;
            }
            let e = per.entry(id).or_default();
            let d = obs.depth_m.data.get(p).copied().unwrap_or(0.0);
            e.0 |= d > 0.0 && d.is_finite();
            e.1.push((p % w) as f32 + 0.5);
            e.2.push((p / w) as f32 + 0.5);
        }
        let max_pixels = cfg.max_view_share * (k.width * k.height) as f32;
        let min_range_m = Self::farthest_depth_m(obs);
        let mut ids: Vec<u32> = per.keys().copied().collect();
        ids.sort_unstable();
        for id in ids {
            let Some((placed, us, vs)) = per.remove(&id) else { continue };
            let Some(category) = self.context_categories.get(&id) else { continue };
            let n = us.len();
            if placed || n < cfg.context_min_pixels as usize || n as f32 > max_pixels {
                continue;
            }
            let Some(sighting) = self.ray_sighting(obs, us, vs, min_range_m, category.clone(), Some(id), n as u32) else { continue };
            if self.mem.context_sightings.observe(sighting.clone()) {
                out.emit(&NavEvent::ContextSighted { step: self.mem.steps, sighting });
            }
        }
    }

    /// A detection of the target with no valid depth on any of its pixels, as a ray on the
    /// floor through its pixels' median (of its instance mask when known, else of its box);
    /// `None` when it covers so much of the view that it is nearer than the sensor's range.
    fn glimpse(&self, obs: &Observation, det: &Detection) -> Option<Sighting> {
        let k = obs.intrinsics;
        if self.config.sighting.min_observations == 0 || det.pixels as f32 > self.config.sighting.max_view_share * (k.width * k.height) as f32 {
            return None;
        }
        let (us, vs): (Vec<f32>, Vec<f32>) = Self::object_pixels(obs, det).map(|(x, y, _)| (x as f32 + 0.5, y as f32 + 0.5)).unzip();
        self.ray_sighting(obs, us, vs, Self::farthest_depth_m(obs), det.category.clone(), det.instance_id, det.pixels)
    }

    /// The farthest valid depth in the observation (m): how far the sensor saw (0 when nothing).
    fn farthest_depth_m(obs: &Observation) -> f64 {
        f64::from(obs.depth_m.data.iter().copied().filter(|d| d.is_finite() && *d > 0.0).fold(0.0f32, f32::max))
    }

    /// Whether the depthless pixel (`u`, `v`) can show something beyond `range_m` of depth
    /// (the farthest valid depth in the frame): its ray must stay above the floor that far.
    /// The sensor reads 0 nearer than its minimum range as well as beyond its maximum, and
    /// anything standing on the floor within `range_m` along a ray that meets the floor sooner
    /// would have read a valid depth; such a pixel is nearer than the minimum range.
    fn may_lie_beyond(&self, obs: &Observation, u: f32, v: f32, range_m: f64) -> bool {
        // Camera-frame ray with z = 1: depth z reaches height camera + z * ray.y.
        let ray_y = (obs.world_from_camera.rotation * obs.intrinsics.unproject(u, v)).y;
        ray_y >= 0.0 || f64::from(self.config.camera_height_m / -ray_y) > range_m - FLOOR_HIT_TOLERANCE_M
    }

    /// A sighting made now: the floor ray from the camera through the median of the object's
    /// pixel centres (`us`, `vs`), starting at `min_range_m`; `None` with no pixels, a ray
    /// straight up or down, or a pixel whose ray meets the floor within `min_range_m` (the
    /// object is nearer than the sensor's minimum range: [`Self::may_lie_beyond`]).
    #[allow(clippy::too_many_arguments)]
    fn ray_sighting(
        &self,
        obs: &Observation,
        mut us: Vec<f32>,
        mut vs: Vec<f32>,
        min_range_m: f64,
        category: String,
        instance: Option<u32>,
        pixels: u32,
    ) -> Option<Sighting> {
        if us.is_empty() || us.iter().zip(&vs).any(|(&u, &v)| !self.may_lie_beyond(obs, u, v, min_range_m)) {
            return None;
        }
        let mid = us.len() / 2;
        let u = *us.select_nth_unstable_by(mid, f32::total_cmp).1;
        let v = *vs.select_nth_unstable_by(mid, f32::total_cmp).1;
        let ray = obs.world_from_camera.rotation * obs.intrinsics.unproject(u, v);
        let norm = f64::from(ray.x).hypot(f64::from(ray.z));
        if !(norm > 1e-6) {
            return None;
        }
        Some(Sighting {
            step: self.mem.steps,
            category,
            instance,
            origin_xz_m: obs.agent_xz_m(),
            direction_xz: [f64::from(ray.x) / norm, f64::from(ray.z) / norm],
            min_range_m,
            pixels,
            followed: false,
        })
    }

    /// A detection's pixels (x, y, index): those of its instance mask inside its box when the
    /// detector names the instance and the observation has labels, else the whole box.
    fn object_pixels<'a>(obs: &'a Observation, det: &'a Detection) -> impl Iterator<Item = (u32, u32, usize)> + 'a {
        let k = obs.intrinsics;
        let [x0, y0, x1, y1] = det.bbox;
        (y0..y1.min(k.height)).flat_map(move |y| (x0..x1.min(k.width)).map(move |x| (x, y, (y * k.width + x) as usize))).filter(move |&(_, _, p)| {
            match (det.instance_id, obs.semantic_data()) {
                (Some(id), Some(sem)) => sem[p] == id,
                _ => true,
            }
        })
    }
}
