//! Sightings: the target detected where the depth sensor gives nothing (beyond its range), so
//! the detection cannot be placed on the map, re-verified or approached. gsnav's addition (the
//! paper places every detection by its depth): a detection of the target seen in
//! `min_observations` consecutive frames (the same instance, or for a detector without
//! instances the same bearing) with no valid depth on any of its pixels becomes a [`Sighting`],
//! a ray on the floor from the camera through the detection, starting at the depth range.
//! The sensor also reads 0 nearer than its minimum range (0.5 m in Habitat's), so "no valid
//! depth" alone does not mean far: an object makes no sighting when any of its pixels' rays
//! meets the floor within the frame's farthest valid depth, where anything standing on the
//! floor would have read a depth (`Navigator::may_lie_beyond`); without this rule, near
//! chairs, shelves and tables made sightings (docs/configuration.md).
//!
//! - `approach` (default): the agent walks along the ray (every planner) to the farthest
//!   traversable point short of the depth range, then looks around as at a reached frontier.
//!   The target should then be in range, where the usual candidate -> re-verification ->
//!   approach takes over (what it did to SR: docs/configuration.md).
//! - Always: a frontier the ray points through (within a cone around it) leads toward the
//!   target, and the planner is told so ([`crate::policy::FrontierFacts::target_sightings`],
//!   the VLM prompt's detector note, orange rays on the BEV). With `approach` off, a planner
//!   that reads views is asked again at once instead (`replan`).
//!
//! Other objects seen beyond the depth range say what lies past a frontier (`context`): every
//! object of a known category other than the target, with no valid depth on any of its pixels,
//! is kept as a [`Sighting`] (the latest per instance, from one frame: the categories come from
//! the same labels as the map's semantic channel, not from the noisy detector), and a frontier
//! inside its cone carries the category ([`crate::policy::FrontierFacts::categories_beyond`]):
//! the prior reads it as room evidence, the VLM prompt names it. The FPVs cannot show these
//! objects: they are rendered from the map, which holds only what depth placed.

use serde::{Deserialize, Serialize};

/// Sighting parameters (`[navigator.sighting]` in a config file).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SightingConfig {
    /// Consecutive observations a depthless detection needs to become a sighting (0: off, no
    /// sightings). One frame is not enough: a detector confuses a far object now and then.
    pub min_observations: u32,
    /// Half-angle of the cone around the sighting ray in which a frontier counts as pointing
    /// toward it (degrees).
    pub cone_half_angle_deg: f32,
    /// The cone is at least this wide (metres off the ray on each side), near its apex.
    pub min_half_width_m: f32,
    /// Frontiers farther along the ray than this are not counted (metres).
    pub max_range_m: f32,
    /// A depthless detection covering more than this share of the image is too close for the
    /// sensor (nearer than its minimum range), not far: it is not a sighting.
    pub max_view_share: f32,
    /// Ask the planner again at once when a new sighting is made on the way to a frontier (only
    /// planners that read the views, which can use it).
    pub replan: bool,
    /// Walk along a new sighting's ray instead (every planner): to the farthest traversable
    /// point short of the depth range, where the target should come into range, then look
    /// around as at a reached frontier.
    pub approach: bool,
    /// Keep other objects seen beyond the depth range as evidence of what lies past the
    /// frontiers their rays cross (`FrontierFacts::categories_beyond`; see the module doc).
    pub context: bool,
    /// Pixels an object needs in a frame to count as seen beyond the depth range (`context`;
    /// the semantic detector's own minimum).
    pub context_min_pixels: u32,
}

impl Default for SightingConfig {
    fn default() -> Self {
        Self {
            min_observations: 2,
            cone_half_angle_deg: 15.0,
            min_half_width_m: 1.0,
            max_range_m: 15.0,
            max_view_share: 0.3,
            replan: true,
            approach: true,
            context: true,
            context_min_pixels: 50,
        }
    }
}

impl SightingConfig {
    /// The first bad value, as (`sighting.<field>`, why).
    #[must_use]
    pub fn first_invalid(&self) -> Option<(&'static str, String)> {
        if !(self.cone_half_angle_deg.is_finite() && self.cone_half_angle_deg > 0.0 && self.cone_half_angle_deg < 90.0) {
            return Some(("sighting.cone_half_angle_deg", format!("{} must be in (0, 90)", self.cone_half_angle_deg)));
        }
        for (field, v) in [("sighting.min_half_width_m", self.min_half_width_m), ("sighting.max_range_m", self.max_range_m)] {
            if !(v.is_finite() && v > 0.0) {
                return Some((field, format!("{v} must be finite and > 0")));
            }
        }
        if !(self.max_view_share > 0.0 && self.max_view_share <= 1.0) {
            return Some(("sighting.max_view_share", format!("{} must be in (0, 1]", self.max_view_share)));
        }
        None
    }
}

/// A target seen beyond the depth range: a ray on the floor plane.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sighting {
    /// The step it was made (the last of its `min_observations` frames).
    pub step: u32,
    pub category: String,
    /// The detector's instance, when it has one.
    pub instance: Option<u32>,
    /// The camera's floor position (x, z) when it was made.
    pub origin_xz_m: [f64; 2],
    /// Unit direction (x, z) from the camera through the detection.
    pub direction_xz: [f64; 2],
    /// The target lies at least this far along the ray: the farthest valid depth in that frame
    /// (the sensor saw nothing of the target up to there).
    pub min_range_m: f64,
    pub pixels: u32,
    /// A frontier it pointed to was chosen; it no longer counts (a new sighting of the same
    /// target, from where the agent then is, replaces it).
    pub followed: bool,
}

impl Sighting {
    /// Whether the floor point `xz_m` lies in the cone around the ray: ahead of its origin, at
    /// most `max_range_m` along it, and off it by at most `max(min_half_width_m, along *
    /// tan(cone_half_angle))`.
    #[must_use]
    pub fn covers(&self, xz_m: [f64; 2], cfg: &SightingConfig) -> bool {
        let v = [xz_m[0] - self.origin_xz_m[0], xz_m[1] - self.origin_xz_m[1]];
        let d = self.direction_xz;
        let along = v[0] * d[0] + v[1] * d[1];
        if !(along > 0.0 && along <= f64::from(cfg.max_range_m)) {
            return false;
        }
        let off = (v[0] * d[1] - v[1] * d[0]).abs();
        off <= f64::from(cfg.min_half_width_m).max(along * f64::from(cfg.cone_half_angle_deg).to_radians().tan())
    }

    /// The map cells along the ray from its origin to `min_range_m + beyond_m` (one per
    /// `cell_m`, those on the map), up to the first cell past the origin's that is `blocked`
    /// (a wall the map holds now: the ray is not drawn through it), and how many of them lie
    /// before `min_range_m`.
    #[must_use]
    pub fn ray_cells(
        &self,
        beyond_m: f64,
        cell_m: f64,
        cell_at: impl Fn([f64; 2]) -> Option<(usize, usize)>,
        blocked: impl Fn((usize, usize)) -> bool,
    ) -> (Vec<(usize, usize)>, usize) {
        let n = ((self.min_range_m + beyond_m) / cell_m).ceil().max(0.0) as usize;
        let (mut cells, mut near) = (Vec::new(), 0);
        for k in 0..=n {
            let t = k as f64 * cell_m;
            let p = [self.origin_xz_m[0] + t * self.direction_xz[0], self.origin_xz_m[1] + t * self.direction_xz[1]];
            if let Some(c) = cell_at(p)
                && cells.last() != Some(&c)
            {
                if !cells.is_empty() && blocked(c) {
                    break;
                }
                cells.push(c);
                if t < self.min_range_m {
                    near = cells.len();
                }
            }
        }
        (cells, near)
    }

    /// Angle between two sightings' directions (radians, in [0, pi]).
    #[must_use]
    pub fn angle_to(&self, direction_xz: [f64; 2]) -> f64 {
        let d = self.direction_xz;
        (d[0] * direction_xz[1] - d[1] * direction_xz[0]).atan2(d[0] * direction_xz[0] + d[1] * direction_xz[1]).abs()
    }
}

/// How far past the depth range a context sighting's ray is drawn on the BEV (m): the object
/// lies somewhere beyond the range, so its label sits just past it.
pub const CONTEXT_RAY_BEYOND_M: f64 = 1.0;

/// Objects other than the target seen beyond the depth range (`SightingConfig::context`): the
/// latest sighting of each instance.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct ContextSightings {
    pub sightings: Vec<Sighting>,
}

impl ContextSightings {
    /// Keeps `s`, replacing an earlier sighting of the same instance (one without an instance
    /// is kept beside the others). True when it is the instance's first.
    pub fn observe(&mut self, s: Sighting) -> bool {
        if let Some(i) = s.instance.and_then(|id| self.sightings.iter().position(|k| k.instance == Some(id))) {
            self.sightings[i] = s;
            false
        } else {
            self.sightings.push(s);
            true
        }
    }

    /// The categories whose sightings' cones cover any of `points_xz_m` (a frontier's points),
    /// each with how many instances of it were sighted there, sorted by name.
    #[must_use]
    pub fn beyond(&self, points_xz_m: &[[f64; 2]], cfg: &SightingConfig) -> Vec<(String, u32)> {
        Self::count(self.sightings.iter().filter(|s| points_xz_m.iter().any(|&p| s.covers(p, cfg))))
    }

    /// Each sighting as the BEV draws it ([`crate::annotate::draw_context_sightings_bev`]): its
    /// ray to [`CONTEXT_RAY_BEYOND_M`] past the depth range on a map of `cell_m` cells, not
    /// stopped at walls (as a sighting's cone is not), and its category.
    #[must_use]
    pub fn rays(&self, cell_m: f64, cell_at: impl Fn([f64; 2]) -> Option<(usize, usize)>) -> Vec<crate::annotate::ContextRay> {
        self.sightings
            .iter()
            .map(|s| {
                let (cells, near_len) = s.ray_cells(CONTEXT_RAY_BEYOND_M, cell_m, &cell_at, |_| false);
                crate::annotate::ContextRay { cells, near_len, category: s.category.clone() }
            })
            .collect()
    }

    /// Every category sighted, with how many instances, sorted by name.
    #[must_use]
    pub fn categories(&self) -> Vec<(String, u32)> {
        Self::count(self.sightings.iter())
    }

    fn count<'a>(sightings: impl Iterator<Item = &'a Sighting>) -> Vec<(String, u32)> {
        let mut out: Vec<(String, u32)> = Vec::new();
        for s in sightings {
            match out.iter_mut().find(|(c, _)| *c == s.category) {
                Some((_, n)) => *n += 1,
                None => out.push((s.category.clone(), 1)),
            }
        }
        out.sort();
        out
    }
}

/// Counts consecutive glimpses of each candidate (a depthless detection in one frame, as a
/// [`Sighting`] of that step) and keeps the sightings made.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct SightingTracker {
    /// (last glimpse, frames in a row).
    streaks: Vec<(Sighting, u32)>,
    pub sightings: Vec<Sighting>,
}

impl SightingTracker {
    /// Adds the frame `step`'s glimpses (of the target category, each with that `step`).
    /// Returns the index in `sightings` of each sighting made or renewed by this frame.
    pub fn observe(&mut self, step: u32, glimpses: Vec<Sighting>, cfg: &SightingConfig) -> Vec<usize> {
        let same_bearing = (2.0 * f64::from(cfg.cone_half_angle_deg)).to_radians();
        let mut next: Vec<(Sighting, u32)> = Vec::new();
        for g in glimpses {
            // The streak this glimpse continues: the same instance, or (no instance) a bearing
            // within twice the cone's half-angle seen the frame before.
            let prev = self.streaks.iter().find(|(p, _)| {
                p.step + 1 == step
                    && match (p.instance, g.instance) {
                        (Some(a), Some(b)) => a == b,
                        (None, None) => p.angle_to(g.direction_xz) <= same_bearing,
                        _ => false,
                    }
            });
            let run = prev.map_or(1, |(_, n)| n + 1);
            next.push((Sighting { step, followed: false, ..g }, run));
        }
        self.streaks = next;
        if cfg.min_observations == 0 {
            return Vec::new();
        }
        let mut made = Vec::new();
        for (g, run) in &self.streaks {
            if *run < cfg.min_observations {
                continue;
            }
            let sighting = g.clone();
            // The same target seen again replaces its sighting (from where the agent is now).
            let existing = self.sightings.iter().position(|s| match (s.instance, g.instance) {
                (Some(a), Some(b)) => a == b,
                (None, None) => {
                    s.angle_to(g.direction_xz) <= same_bearing && (s.origin_xz_m[0] - g.origin_xz_m[0]).hypot(s.origin_xz_m[1] - g.origin_xz_m[1]) < 1.0
                }
                _ => false,
            });
            if let Some(i) = existing {
                // A streak renews its sighting every frame; a followed one seen in a new streak
                // counts as new.
                let renewed = self.sightings[i].followed;
                self.sightings[i] = Sighting { followed: false, ..sighting };
                if renewed && *run == cfg.min_observations {
                    made.push(i);
                }
            } else {
                self.sightings.push(sighting);
                made.push(self.sightings.len() - 1);
            }
        }
        made
    }

    /// Sightings not yet followed whose cone covers any of `points_xz_m` (a frontier's points).
    #[must_use]
    pub fn pointing_at(&self, points_xz_m: &[[f64; 2]], cfg: &SightingConfig) -> Vec<usize> {
        self.sightings.iter().enumerate().filter(|(_, s)| !s.followed && points_xz_m.iter().any(|&p| s.covers(p, cfg))).map(|(i, _)| i).collect()
    }

    /// The sightings not yet followed.
    pub fn open(&self) -> impl Iterator<Item = &Sighting> {
        self.sightings.iter().filter(|s| !s.followed)
    }

    /// Forgets the sightings of `instance` (a target placed by depth now: it is a candidate).
    pub fn forget_instance(&mut self, instance: u32) {
        self.sightings.retain(|s| s.instance != Some(instance));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn glimpse(instance: Option<u32>, dir_deg: f64) -> Sighting {
        let a = dir_deg.to_radians();
        Sighting {
            step: 0,
            category: "sofa".into(),
            instance,
            origin_xz_m: [0.0, 0.0],
            direction_xz: [a.cos(), a.sin()],
            min_range_m: 5.0,
            pixels: 400,
            followed: false,
        }
    }

    #[test]
    fn a_sighting_needs_consecutive_frames() {
        let cfg = SightingConfig::default();
        let mut t = SightingTracker::default();
        assert!(t.observe(1, vec![glimpse(Some(7), 0.0)], &cfg).is_empty());
        // A gap restarts the count.
        assert!(t.observe(3, vec![glimpse(Some(7), 0.0)], &cfg).is_empty());
        assert_eq!(t.observe(4, vec![glimpse(Some(7), 1.0)], &cfg), vec![0]);
        // Renewed by the next frame, not made again.
        assert!(t.observe(5, vec![glimpse(Some(7), 2.0)], &cfg).is_empty());
        assert_eq!(t.sightings.len(), 1);
        assert_eq!(t.sightings[0].step, 5);
        // Without instances, a bearing that jumps is another candidate.
        let mut t = SightingTracker::default();
        t.observe(1, vec![glimpse(None, 0.0)], &cfg);
        assert!(t.observe(2, vec![glimpse(None, 90.0)], &cfg).is_empty());
        assert_eq!(t.observe(3, vec![glimpse(None, 95.0)], &cfg).len(), 1);
        // Off.
        let off = SightingConfig { min_observations: 0, ..cfg };
        let mut t = SightingTracker::default();
        for s in 1..5 {
            assert!(t.observe(s, vec![glimpse(Some(1), 0.0)], &off).is_empty());
        }
    }

    #[test]
    fn a_followed_sighting_counts_again_when_seen_anew() {
        let cfg = SightingConfig::default();
        let mut t = SightingTracker::default();
        t.observe(1, vec![glimpse(Some(7), 0.0)], &cfg);
        assert_eq!(t.observe(2, vec![glimpse(Some(7), 0.0)], &cfg), vec![0]);
        assert_eq!(t.pointing_at(&[[4.0, 0.0]], &cfg), vec![0]);
        assert_eq!(t.pointing_at(&[[-4.0, 0.0], [4.0, 0.0], [4.5, 0.0]], &cfg), vec![0]);
        assert!(t.pointing_at(&[[-4.0, 0.0]], &cfg).is_empty());
        t.sightings[0].followed = true;
        assert!(t.pointing_at(&[[4.0, 0.0]], &cfg).is_empty());
        // Still in view on the way (the streak goes on): not new.
        assert!(t.observe(3, vec![glimpse(Some(7), 0.0)], &cfg).is_empty());
        assert!(!t.sightings[0].followed);
        t.sightings[0].followed = true;
        // Lost and seen again: new.
        t.observe(10, vec![glimpse(Some(7), 0.0)], &cfg);
        assert_eq!(t.observe(11, vec![glimpse(Some(7), 0.0)], &cfg), vec![0]);
        t.forget_instance(7);
        assert!(t.sightings.is_empty());
    }

    #[test]
    fn context_sightings_keep_the_latest_ray_per_instance_and_count_categories() {
        let cfg = SightingConfig::default();
        let mut c = ContextSightings::default();
        let at = |instance: Option<u32>, category: &str, dir_deg: f64| Sighting { category: category.into(), ..glimpse(instance, dir_deg) };
        assert!(c.observe(at(Some(1), "sink", 0.0)));
        assert!(c.observe(at(Some(2), "sink", 5.0)));
        assert!(c.observe(at(Some(3), "bed", 90.0)));
        // Instance 1 seen again, now straight along +z: it no longer points along +x.
        assert!(!c.observe(at(Some(1), "sink", 90.0)));
        assert_eq!(c.sightings.len(), 3);
        assert_eq!(c.beyond(&[[6.0, 0.0]], &cfg), vec![("sink".to_string(), 1)]);
        assert_eq!(c.beyond(&[[0.0, 6.0]], &cfg), vec![("bed".to_string(), 1), ("sink".to_string(), 1)]);
        assert!(c.beyond(&[[-6.0, 0.0]], &cfg).is_empty());
        // A frontier of several points: each instance whose cone covers any of them, once.
        assert_eq!(c.beyond(&[[6.0, 0.0], [0.0, 6.0], [-6.0, 0.0]], &cfg), vec![("bed".to_string(), 1), ("sink".to_string(), 2)]);
        assert_eq!(c.categories(), vec![("bed".to_string(), 1), ("sink".to_string(), 2)]);
        // Without an instance every sighting counts.
        assert!(c.observe(at(None, "sink", 0.0)));
        assert!(c.observe(at(None, "sink", 1.0)));
        assert_eq!(c.beyond(&[[6.0, 0.0]], &cfg), vec![("sink".to_string(), 3)]);
    }

    #[test]
    fn the_cone_covers_what_lies_ahead_along_the_ray() {
        let cfg = SightingConfig::default();
        let s = Sighting {
            step: 1,
            category: "tv".into(),
            instance: None,
            origin_xz_m: [1.0, 2.0],
            direction_xz: [0.0, 1.0],
            min_range_m: 5.0,
            pixels: 300,
            followed: false,
        };
        // Ahead on the ray, near and far.
        assert!(s.covers([1.0, 2.5], &cfg));
        assert!(s.covers([1.0, 16.9], &cfg));
        // Beyond max_range, behind, or off the cone.
        assert!(!s.covers([1.0, 17.5], &cfg));
        assert!(!s.covers([1.0, 1.0], &cfg));
        // 0.9 m off at 1 m along: inside the minimum width; 2 m off at 4 m along: outside
        // (tan 15 deg * 4 = 1.07 m); 2 m off at 10 m: inside (2.68 m).
        assert!(s.covers([1.9, 3.0], &cfg));
        assert!(!s.covers([3.0, 6.0], &cfg));
        assert!(s.covers([-1.0, 12.0], &cfg));
        assert!((s.angle_to([1.0, 0.0]) - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    }
}
