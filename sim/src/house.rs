//! Procedural houses from a seed: one floor, a hallway with rooms on both sides (bedroom,
//! bathroom, kitchen, living room, dining room, office), doors between rooms and the hallway
//! and sometimes between neighbouring rooms, walls and floors with a distinct procedural
//! texture per room type, and furniture built from primitive parts, placed with real-home
//! priors (beds in bedrooms, toilets in bathrooms, sofas and TVs in living rooms, chairs at
//! tables) plus a configurable share of prior-breaking placements. Every object is its own
//! semantic instance with a category and box. The same seed always gives the same house.

pub use crate::floorplan::NestedPlan;
use crate::floorplan::{self, Plan};
use crate::mesh::{Aabb, Material, Pattern, TriangleMesh};
use crate::rng::SplitMix64;
use crate::scene::{Floor, Instance, Rect, RoomKind, Scene};
use nalgebra::{Point3, Vector3};

/// Parameters of the house generator.
#[derive(Clone, Debug, PartialEq)]
pub struct HouseConfig {
    pub wall_height_m: f32,
    /// Thickness of a wall between two rooms (each room draws half).
    pub wall_thickness_m: f32,
    pub door_width_m: f32,
    pub door_height_m: f32,
    pub hallway_width_m: (f32, f32),
    pub room_width_m: (f32, f32),
    pub room_depth_m: (f32, f32),
    /// Rooms on each side of the hallway.
    pub rooms_per_side: (usize, usize),
    /// Probability of a door between two neighbouring rooms (besides their hallway doors).
    pub extra_door_probability: f32,
    /// Share of goal objects placed in a room where real homes rarely have them.
    pub prior_break_share: f32,
    /// Parts of furniture count as obstacles when they reach into [max_climb, agent height].
    pub max_climb_m: f32,
    pub agent_height_m: f32,
    /// Where rooms, hallways and doors are (see [`crate::floorplan`]).
    pub layout: Layout,
    /// Distractor pieces per room (boxes, stools, floor lamps, baskets; none of them a goal
    /// category), free-standing or against a wall: clutter that narrows passages and hides
    /// objects behind it.
    pub clutter_per_room: (usize, usize),
}

/// The floor plan a house is built on.
#[derive(Clone, Debug, PartialEq, Default)]
pub enum Layout {
    /// A hallway with a row of rooms on each side (`rooms_per_side`, `room_width_m`,
    /// `room_depth_m`).
    #[default]
    Corridor,
    /// HM3D-like: hallways cut a footprint, rooms split from the rest, doors a random tree over
    /// room adjacency, so rooms open onto rooms.
    Nested(NestedPlan),
}

/// A house configuration that cannot give a house.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("house config is invalid: {0}")]
pub struct HouseError(pub String);

impl HouseConfig {
    /// Checks ranges: positive finite sizes, ordered (min, max) pairs, shares in [0, 1], rooms
    /// at least as wide as a door and deep enough for furniture.
    pub fn validate(&self) -> Result<(), HouseError> {
        let bad = |w: String| Err(HouseError(w));
        let pairs = [("hallway_width_m", self.hallway_width_m), ("room_width_m", self.room_width_m), ("room_depth_m", self.room_depth_m)];
        for (name, (lo, hi)) in pairs {
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
                return bad(format!("{name} = ({lo}, {hi}) must be 0 < min <= max"));
            }
        }
        if !(self.room_width_m.0 >= self.door_width_m + 2.0 * self.wall_thickness_m + 0.6 && self.room_depth_m.0 >= 2.5) {
            return bad(format!(
                "rooms must be at least door width + 0.6 m wide and 2.5 m deep, got width {:?} depth {:?}",
                self.room_width_m, self.room_depth_m
            ));
        }
        if !(self.hallway_width_m.0 >= 1.0) {
            return bad(format!("hallway_width_m {:?} must be at least 1 m", self.hallway_width_m));
        }
        for (name, v) in [
            ("wall_height_m", self.wall_height_m),
            ("wall_thickness_m", self.wall_thickness_m),
            ("door_width_m", self.door_width_m),
            ("door_height_m", self.door_height_m),
            ("agent_height_m", self.agent_height_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{name} = {v} must be positive"));
            }
        }
        if !(self.door_height_m <= self.wall_height_m && self.wall_thickness_m < 1.0) {
            return bad(format!("door height {} must not exceed wall height {}", self.door_height_m, self.wall_height_m));
        }
        if !(self.rooms_per_side.0 >= 2 && self.rooms_per_side.0 <= self.rooms_per_side.1 && self.rooms_per_side.1 <= 8) {
            return bad(format!("rooms_per_side {:?} must satisfy 2 <= min <= max <= 8", self.rooms_per_side));
        }
        for (name, v) in [("extra_door_probability", self.extra_door_probability), ("prior_break_share", self.prior_break_share)] {
            if !(0.0..=1.0).contains(&v) {
                return bad(format!("{name} = {v} must be in [0, 1]"));
            }
        }
        if !(self.max_climb_m.is_finite() && self.max_climb_m >= 0.0 && self.max_climb_m < self.agent_height_m) {
            return bad(format!("max_climb_m {} must be in [0, agent height)", self.max_climb_m));
        }
        if !(self.clutter_per_room.0 <= self.clutter_per_room.1 && self.clutter_per_room.1 <= 12) {
            return bad(format!("clutter_per_room {:?} must satisfy min <= max <= 12", self.clutter_per_room));
        }
        if let Layout::Nested(plan) = &self.layout {
            plan.validate(self.door_width_m, self.wall_thickness_m).map_err(HouseError)?;
        }
        Ok(())
    }
}

impl Default for HouseConfig {
    fn default() -> Self {
        Self {
            wall_height_m: 2.6,
            wall_thickness_m: 0.12,
            door_width_m: 0.95,
            door_height_m: 2.05,
            hallway_width_m: (1.4, 1.8),
            room_width_m: (3.2, 5.0),
            room_depth_m: (3.4, 5.0),
            rooms_per_side: (2, 3),
            extra_door_probability: 0.35,
            prior_break_share: 0.1,
            max_climb_m: 0.2,
            agent_height_m: 0.88,
            layout: Layout::Corridor,
            clutter_per_room: (0, 0),
        }
    }
}

#[derive(Clone, Copy, Debug)]
enum Shape {
    Box,
    /// Vertical cylinder/cone: radius at the bottom and the top are the box's half-width and `top_scale` times it.
    Cylinder {
        top_scale: f32,
    },
    Ellipsoid,
}

#[derive(Clone, Copy, Debug)]
struct Part {
    local: Aabb,
    material: Material,
    shape: Shape,
}

/// A piece of furniture in its local frame: footprint centred on the origin, its back toward +z,
/// its front toward -z.
#[derive(Clone, Debug)]
struct Piece {
    category: &'static str,
    half_w: f32,
    half_d: f32,
    parts: Vec<Part>,
}

fn bx(x0: f32, y0: f32, z0: f32, x1: f32, y1: f32, z1: f32) -> Aabb {
    Aabb::new(Point3::new(x0, y0, z0), Point3::new(x1, y1, z1))
}

impl Piece {
    fn new(category: &'static str, half_w: f32, half_d: f32) -> Self {
        Self { category, half_w, half_d, parts: Vec::new() }
    }
    fn part(&mut self, b: Aabb, m: Material) {
        self.parts.push(Part { local: b, material: m, shape: Shape::Box });
    }
    fn cyl(&mut self, b: Aabb, m: Material, top_scale: f32) {
        self.parts.push(Part { local: b, material: m, shape: Shape::Cylinder { top_scale } });
    }
    fn blob(&mut self, b: Aabb, m: Material) {
        self.parts.push(Part { local: b, material: m, shape: Shape::Ellipsoid });
    }
}

const WHITE: [f32; 3] = [0.93, 0.93, 0.91];
const BLACK: [f32; 3] = [0.05, 0.05, 0.06];

fn jitter(rng: &mut SplitMix64, c: [f32; 3], amount: f32) -> [f32; 3] {
    let k = 1.0 + rng.range(-amount, amount);
    c.map(|v| (v * k).clamp(0.0, 1.0))
}

fn pick<T: Copy>(rng: &mut SplitMix64, v: &[T]) -> T {
    v[rng.below(v.len())]
}

fn wood(rng: &mut SplitMix64) -> Material {
    let c = pick(rng, &[[0.45, 0.29, 0.17], [0.62, 0.45, 0.29], [0.33, 0.21, 0.13], [0.72, 0.58, 0.40]]);
    Material::with(jitter(rng, c, 0.08), Pattern::Noise { scale_m: 0.05, amplitude: 0.06 })
}

fn fabric(rng: &mut SplitMix64) -> Material {
    let c = pick(rng, &[[0.55, 0.16, 0.14], [0.18, 0.30, 0.55], [0.25, 0.45, 0.30], [0.55, 0.50, 0.40], [0.40, 0.40, 0.44], [0.62, 0.42, 0.18]]);
    Material::with(jitter(rng, c, 0.08), Pattern::Noise { scale_m: 0.02, amplitude: 0.08 })
}

fn bed(rng: &mut SplitMix64) -> Piece {
    let w = pick(rng, &[0.95, 1.4, 1.6, 1.8]) / 2.0;
    let d = 1.0;
    let mut p = Piece::new("bed", w, d + 0.02);
    let frame = wood(rng);
    p.part(bx(-w, 0.0, -d, w, 0.30, d), frame);
    p.part(bx(-w + 0.03, 0.30, -d + 0.03, w - 0.03, 0.52, d - 0.05), Material::plain(WHITE));
    let blanket = fabric(rng);
    p.part(bx(-w - 0.01, 0.26, -d - 0.01, w + 0.01, 0.55, 0.35), blanket);
    p.part(bx(-w, 0.0, d - 0.05, w, 1.05, d + 0.02), frame);
    let pillows = if w > 0.6 { vec![-w / 2.0, w / 2.0] } else { vec![0.0] };
    for x in pillows {
        let hw = (w / 2.0 - 0.06).min(0.33);
        p.blob(bx(x - hw, 0.50, 0.52, x + hw, 0.66, 0.86), Material::plain([0.97, 0.96, 0.92]));
    }
    p
}

fn chair(rng: &mut SplitMix64, m: Material) -> Piece {
    let _ = rng;
    let h = 0.23;
    let mut p = Piece::new("chair", h, h);
    let leg = 0.035;
    for (x, z) in [(-h, -h), (h - leg, -h), (-h, h - leg), (h - leg, h - leg)] {
        p.part(bx(x, 0.0, z, x + leg, 0.44, z + leg), m);
    }
    p.part(bx(-h, 0.44, -h, h, 0.49, h), m);
    p.part(bx(-h, 0.49, h - 0.05, h, 0.95, h), m);
    p.part(bx(-h, 0.62, h - 0.05, -h + leg, 0.49, h), m);
    p
}

fn sofa(rng: &mut SplitMix64) -> Piece {
    let w = rng.range(0.85, 1.15);
    let d = 0.45;
    let m = fabric(rng);
    let darker = Material { base: m.base.map(|v| v * 0.8), ..m };
    let mut p = Piece::new("sofa", w, d);
    for x in [-w + 0.05, w - 0.1] {
        p.part(bx(x, 0.0, -d + 0.05, x + 0.05, 0.1, -d + 0.1), Material::plain(BLACK));
        p.part(bx(x, 0.0, d - 0.1, x + 0.05, 0.1, d - 0.05), Material::plain(BLACK));
    }
    p.part(bx(-w, 0.1, -d, w, 0.40, d), darker);
    let n = if w > 1.0 { 3 } else { 2 };
    let inner = w - 0.18;
    for i in 0..n {
        let x0 = -inner + 2.0 * inner * i as f32 / n as f32;
        let x1 = -inner + 2.0 * inner * (i + 1) as f32 / n as f32;
        p.part(bx(x0 + 0.01, 0.40, -d + 0.02, x1 - 0.01, 0.50, d - 0.2), m);
    }
    p.part(bx(-w, 0.40, d - 0.22, w, 0.88, d), darker);
    p.part(bx(-w, 0.1, -d, -w + 0.18, 0.64, d), darker);
    p.part(bx(w - 0.18, 0.1, -d, w, 0.64, d), darker);
    p
}

fn toilet() -> Piece {
    let mut p = Piece::new("toilet", 0.21, 0.36);
    let porcelain = Material::plain([0.95, 0.95, 0.96]);
    p.part(bx(-0.20, 0.40, 0.16, 0.20, 0.80, 0.36), porcelain);
    p.part(bx(-0.21, 0.80, 0.15, 0.21, 0.83, 0.36), porcelain);
    p.cyl(bx(-0.13, 0.0, -0.20, 0.13, 0.40, 0.06), porcelain, 1.45);
    p.part(bx(-0.09, 0.0, 0.0, 0.09, 0.40, 0.18), porcelain);
    p.cyl(bx(-0.19, 0.40, -0.30, 0.19, 0.43, 0.10), Material::plain([0.85, 0.85, 0.87]), 1.0);
    p.part(bx(-0.02, 0.76, 0.12, 0.02, 0.78, 0.16), Material::plain([0.7, 0.7, 0.72]));
    p
}

fn tv_stand(rng: &mut SplitMix64) -> Piece {
    let mut p = Piece::new("cabinet", 0.7, 0.22);
    let m = Material::with(jitter(rng, [0.18, 0.16, 0.15], 0.1), Pattern::Noise { scale_m: 0.05, amplitude: 0.05 });
    p.part(bx(-0.7, 0.0, -0.22, 0.7, 0.48, 0.22), m);
    p.part(bx(-0.66, 0.06, -0.225, -0.02, 0.42, -0.22), Material::plain([0.28, 0.26, 0.24]));
    p.part(bx(0.02, 0.06, -0.225, 0.66, 0.42, -0.22), Material::plain([0.28, 0.26, 0.24]));
    p
}

/// A TV standing on a surface at height `y0` (the stand is a separate piece).
fn tv(y0: f32) -> Piece {
    let mut p = Piece::new("tv_monitor", 0.56, 0.12);
    let frame = Material::plain([0.08, 0.08, 0.09]);
    p.part(bx(-0.18, y0, -0.10, 0.18, y0 + 0.02, 0.10), frame);
    p.part(bx(-0.03, y0 + 0.02, -0.01, 0.03, y0 + 0.15, 0.03), frame);
    p.part(bx(-0.56, y0 + 0.12, -0.02, 0.56, y0 + 0.78, 0.03), frame);
    p.part(
        bx(-0.53, y0 + 0.15, -0.025, 0.53, y0 + 0.75, -0.02),
        Material { base: [0.10, 0.18, 0.32], pattern: Pattern::Stripes { width_m: 0.12, other: [0.14, 0.24, 0.40] }, emissive: 0.35 },
    );
    p
}

fn plant(rng: &mut SplitMix64) -> Piece {
    let scale = rng.range(0.8, 1.3);
    let r = 0.16 * scale.min(1.1);
    let mut p = Piece::new("plant", r + 0.12, r + 0.12);
    let pot_c = pick(rng, &[[0.66, 0.34, 0.20], [0.85, 0.85, 0.82], [0.25, 0.28, 0.32]]);
    let pot = Material::plain(jitter(rng, pot_c, 0.05));
    let h = 0.35 * scale;
    p.cyl(bx(-r * 0.75, 0.0, -r * 0.75, r * 0.75, h, r * 0.75), pot, 1.0 / 0.75);
    p.cyl(bx(-r * 0.95, h - 0.02, -r * 0.95, r * 0.95, h + 0.005, r * 0.95), Material::plain([0.25, 0.17, 0.10]), 1.0);
    p.part(bx(-0.015, h, -0.015, 0.015, h + 0.35 * scale, 0.015), Material::plain([0.35, 0.25, 0.12]));
    let leaf = Material::with(jitter(rng, [0.16, 0.45, 0.14], 0.15), Pattern::Noise { scale_m: 0.03, amplitude: 0.25 });
    let blobs = 4 + rng.below(3);
    for i in 0..blobs {
        let a = std::f32::consts::TAU * i as f32 / blobs as f32 + rng.range(0.0, 0.6);
        let rr = if i == 0 { 0.0 } else { rng.range(0.06, 0.12) * scale };
        let (cx, cz) = (rr * a.cos(), rr * a.sin());
        let cy = h + rng.range(0.25, 0.6) * scale;
        let s = rng.range(0.10, 0.15) * scale;
        p.blob(bx(cx - s, cy - s * 1.3, cz - s, cx + s, cy + s * 1.3, cz + s), leaf);
    }
    p
}

fn table(rng: &mut SplitMix64, half_w: f32, half_d: f32, height: f32) -> Piece {
    let m = wood(rng);
    let mut p = Piece::new("table", half_w, half_d);
    p.part(bx(-half_w, height - 0.04, -half_d, half_w, height, half_d), m);
    let leg = 0.05;
    for (x, z) in [
        (-half_w + 0.04, -half_d + 0.04),
        (half_w - 0.04 - leg, -half_d + 0.04),
        (-half_w + 0.04, half_d - 0.04 - leg),
        (half_w - 0.04 - leg, half_d - 0.04 - leg),
    ] {
        p.part(bx(x, 0.0, z, x + leg, height - 0.04, z + leg), m);
    }
    p
}

fn cabinet(rng: &mut SplitMix64, half_w: f32, half_d: f32, height: f32) -> Piece {
    let m = wood(rng);
    let panel = Material { base: m.base.map(|v| v * 0.8), ..m };
    let mut p = Piece::new("cabinet", half_w, half_d);
    p.part(bx(-half_w, 0.0, -half_d, half_w, height, half_d), m);
    let doors = if half_w > 0.35 { 2 } else { 1 };
    for i in 0..doors {
        let x0 = -half_w + 0.03 + (2.0 * half_w - 0.06) * i as f32 / doors as f32;
        let x1 = -half_w + 0.03 + (2.0 * half_w - 0.06) * (i + 1) as f32 / doors as f32 - 0.02;
        p.part(bx(x0, 0.06, -half_d - 0.01, x1, height - 0.05, -half_d), panel);
        let hx = if i == 0 { x1 - 0.05 } else { x0 + 0.03 };
        p.part(bx(hx, height * 0.55, -half_d - 0.03, hx + 0.02, height * 0.55 + 0.1, -half_d - 0.01), Material::plain([0.75, 0.75, 0.7]));
    }
    p
}

fn bathroom_sink(rng: &mut SplitMix64) -> Piece {
    let mut p = cabinet(rng, 0.32, 0.24, 0.80);
    p.category = "sink";
    let porcelain = Material::plain([0.96, 0.96, 0.97]);
    p.part(bx(-0.32, 0.80, -0.24, 0.32, 0.86, 0.24), porcelain);
    p.part(bx(-0.2, 0.86, -0.16, 0.2, 0.865, 0.12), Material::plain([0.6, 0.68, 0.72]));
    p.cyl(bx(-0.02, 0.86, 0.15, 0.02, 1.0, 0.19), Material::plain([0.75, 0.75, 0.78]), 1.0);
    p
}

fn kitchen_counter(rng: &mut SplitMix64, half_w: f32) -> (Piece, Piece) {
    let mut c = cabinet(rng, half_w, 0.3, 0.86);
    c.category = "counter";
    c.part(bx(-half_w - 0.01, 0.86, -0.31, half_w + 0.01, 0.9, 0.3), Material::with([0.75, 0.74, 0.72], Pattern::Noise { scale_m: 0.01, amplitude: 0.1 }));
    let mut s = Piece::new("sink", 0.3, 0.22);
    s.part(bx(-0.3, 0.9, -0.22, 0.3, 0.905, 0.2), Material::plain([0.65, 0.67, 0.7]));
    s.part(bx(-0.26, 0.905, -0.18, 0.26, 0.91, 0.12), Material::plain([0.45, 0.47, 0.5]));
    s.cyl(bx(-0.02, 0.905, 0.14, 0.02, 1.15, 0.18), Material::plain([0.8, 0.8, 0.82]), 1.0);
    (c, s)
}

fn shelf(rng: &mut SplitMix64) -> Piece {
    let (w, d, h) = (0.45, 0.17, 1.8);
    let m = wood(rng);
    let mut p = Piece::new("shelf", w, d);
    p.part(bx(-w, 0.0, -d, -w + 0.03, h, d), m);
    p.part(bx(w - 0.03, 0.0, -d, w, h, d), m);
    p.part(bx(-w, 0.0, d - 0.02, w, h, d), m);
    for i in 0..5 {
        let y = 0.05 + i as f32 * 0.43;
        p.part(bx(-w, y, -d, w, y + 0.03, d), m);
        if i < 4 {
            let mut x = -w + 0.05;
            while x < w - 0.12 {
                let bw = rng.range(0.03, 0.07);
                let bh = rng.range(0.18, 0.32);
                if rng.chance(0.8) {
                    let c = pick(rng, &[[0.6, 0.1, 0.1], [0.1, 0.2, 0.5], [0.1, 0.4, 0.2], [0.8, 0.7, 0.3], [0.3, 0.3, 0.3], [0.9, 0.9, 0.85]]);
                    p.part(bx(x, y + 0.03, -d + 0.03, x + bw, y + 0.03 + bh, d - 0.03), Material::plain(jitter(rng, c, 0.1)));
                }
                x += bw + 0.005;
            }
        }
    }
    p
}

/// Room materials: (floor, walls) per room type, with small colour variation per house.
fn room_materials(kind: RoomKind, rng: &mut SplitMix64) -> (Material, Material) {
    let j = |rng: &mut SplitMix64, c: [f32; 3]| jitter(rng, c, 0.06);
    match kind {
        RoomKind::Bedroom => (
            Material::with(j(rng, [0.62, 0.44, 0.28]), Pattern::Planks { width_m: 0.14, length_m: 1.2 }),
            Material::with(j(rng, [0.70, 0.76, 0.86]), Pattern::Stripes { width_m: 0.08, other: [0.64, 0.70, 0.82] }),
        ),
        RoomKind::Bathroom => (
            Material::with(j(rng, [0.85, 0.86, 0.88]), Pattern::Checker { cell_m: 0.2, other: [0.35, 0.45, 0.55] }),
            Material::with(j(rng, [0.78, 0.90, 0.92]), Pattern::Tiles { cell_m: 0.15, grout: [0.6, 0.65, 0.66] }),
        ),
        RoomKind::Kitchen => (
            Material::with(j(rng, [0.90, 0.88, 0.82]), Pattern::Checker { cell_m: 0.35, other: [0.25, 0.24, 0.23] }),
            Material::with(j(rng, [0.93, 0.88, 0.70]), Pattern::Noise { scale_m: 0.2, amplitude: 0.04 }),
        ),
        RoomKind::LivingRoom => (
            Material::with(j(rng, [0.45, 0.30, 0.18]), Pattern::Planks { width_m: 0.2, length_m: 1.8 }),
            Material::with(j(rng, [0.86, 0.80, 0.68]), Pattern::Noise { scale_m: 0.3, amplitude: 0.05 }),
        ),
        RoomKind::DiningRoom => (
            Material::with(j(rng, [0.58, 0.40, 0.24]), Pattern::Checker { cell_m: 0.25, other: [0.48, 0.32, 0.19] }),
            Material::with(j(rng, [0.72, 0.82, 0.66]), Pattern::Stripes { width_m: 0.25, other: [0.66, 0.77, 0.60] }),
        ),
        RoomKind::Office => (
            Material::with(j(rng, [0.36, 0.40, 0.48]), Pattern::Noise { scale_m: 0.015, amplitude: 0.18 }),
            Material::with(j(rng, [0.82, 0.82, 0.84]), Pattern::Noise { scale_m: 0.3, amplitude: 0.03 }),
        ),
        RoomKind::Hallway => (
            Material::with(j(rng, [0.66, 0.64, 0.60]), Pattern::Tiles { cell_m: 0.5, grout: [0.40, 0.39, 0.37] }),
            Material::with(j(rng, [0.94, 0.93, 0.90]), Pattern::Plain),
        ),
    }
}

struct Builder<'a> {
    cfg: &'a HouseConfig,
    mesh: TriangleMesh,
    instances: Vec<Instance>,
    obstacles: Vec<Rect>,
    next_id: u32,
}

impl Builder<'_> {
    fn new_instance(&mut self, category: &str, room: Option<usize>, is_object: bool) -> u32 {
        let id = self.next_id;
        self.next_id += 1;
        self.instances.push(Instance { id, category: category.to_owned(), aabb: Aabb::empty(), room, is_object, breaks_prior: false });
        id
    }

    fn add_box(&mut self, b: &Aabb, m: Material, id: u32, obstacle: bool) {
        let mi = self.mesh.add_material(m);
        self.mesh.add_box(b, mi, id, b.min.y <= 1e-4);
        self.grow(id, b, obstacle);
    }

    fn grow(&mut self, id: u32, b: &Aabb, obstacle: bool) {
        if let Some(inst) = self.instances.iter_mut().rev().find(|i| i.id == id) {
            inst.aabb.union(b);
        }
        if obstacle && b.max.y > self.cfg.max_climb_m && b.min.y < self.cfg.agent_height_m {
            self.obstacles.push(Rect::from_aabb(b));
        }
    }

    /// Places a piece: rotated by `quarter_turns` x 90 deg about +y (counter-clockwise from
    /// above) and moved so its footprint centre is at `at`.
    fn place(&mut self, piece: &Piece, at: [f32; 2], quarter_turns: u32, room: Option<usize>) -> u32 {
        let id = self.new_instance(piece.category, room, true);
        let rot = |x: f32, z: f32| -> (f32, f32) {
            match quarter_turns % 4 {
                0 => (x, z),
                1 => (z, -x),
                2 => (-x, -z),
                _ => (-z, x),
            }
        };
        for part in &piece.parts {
            let (ax, az) = rot(part.local.min.x, part.local.min.z);
            let (bx_, bz) = rot(part.local.max.x, part.local.max.z);
            let world = Aabb::new(Point3::new(ax + at[0], part.local.min.y, az + at[1]), Point3::new(bx_ + at[0], part.local.max.y, bz + at[1]));
            let mi = self.mesh.add_material(part.material);
            match part.shape {
                Shape::Box => self.mesh.add_box(&world, mi, id, world.min.y <= 1e-4),
                Shape::Cylinder { top_scale } => {
                    let c = world.centre();
                    let r = (world.size().x.min(world.size().z)) / 2.0;
                    self.mesh.add_cylinder([c.x, c.z], world.min.y, world.max.y, r, r * top_scale, 14, mi, id);
                    let rr = r * top_scale.max(1.0);
                    let grown = Aabb::new(Point3::new(c.x - rr, world.min.y, c.z - rr), Point3::new(c.x + rr, world.max.y, c.z + rr));
                    self.grow(id, &grown, true);
                    continue;
                }
                Shape::Ellipsoid => self.mesh.add_ellipsoid(world.centre(), world.size() / 2.0, 6, 10, mi, id),
            }
            self.grow(id, &world, true);
        }
        id
    }
}

/// The footprint a piece covers when placed (world rectangle).
fn footprint(piece: &Piece, at: [f32; 2], quarter_turns: u32) -> Rect {
    let (hw, hd) = if quarter_turns.is_multiple_of(2) { (piece.half_w, piece.half_d) } else { (piece.half_d, piece.half_w) };
    Rect::new(at[0] - hw, at[1] - hd, at[0] + hw, at[1] + hd)
}

/// Placement state of one room: its inner rectangle and what is already taken.
struct RoomSpace {
    inner: Rect,
    taken: Vec<Rect>,
}

impl RoomSpace {
    fn fits(&self, r: &Rect) -> bool {
        r.min[0] >= self.inner.min[0] - 1e-4
            && r.max[0] <= self.inner.max[0] + 1e-4
            && r.min[1] >= self.inner.min[1] - 1e-4
            && r.max[1] <= self.inner.max[1] + 1e-4
            && !self.taken.iter().any(|t| t.overlaps(r, 0.02))
    }

    /// A spot against a wall: returns (centre, quarter turns) with the piece's back to the wall.
    fn against_wall(&self, piece: &Piece, rng: &mut SplitMix64, gap: f32) -> Option<([f32; 2], u32)> {
        for _ in 0..40 {
            let side = rng.below(4);
            // Back (+z local) toward: 0 = +z wall (no turn), 1 = +x wall, 2 = -z wall, 3 = -x wall.
            let turns = side as u32;
            let (hw, hd) = if turns.is_multiple_of(2) { (piece.half_w, piece.half_d) } else { (piece.half_d, piece.half_w) };
            let i = &self.inner;
            let at = match side {
                0 => [rng.range(i.min[0] + hw, (i.max[0] - hw).max(i.min[0] + hw)), i.max[1] - hd - gap],
                1 => [i.max[0] - hw - gap, rng.range(i.min[1] + hd, (i.max[1] - hd).max(i.min[1] + hd))],
                2 => [rng.range(i.min[0] + hw, (i.max[0] - hw).max(i.min[0] + hw)), i.min[1] + hd + gap],
                _ => [i.min[0] + hw + gap, rng.range(i.min[1] + hd, (i.max[1] - hd).max(i.min[1] + hd))],
            };
            let fp = footprint(piece, at, turns);
            if self.fits(&fp) {
                return Some((at, turns));
            }
        }
        None
    }

    /// A free-standing spot anywhere in the room (random quarter turn).
    fn anywhere(&self, half: [f32; 2], rng: &mut SplitMix64, margin: f32) -> Option<[f32; 2]> {
        for _ in 0..40 {
            let i = self.inner;
            if i.max[0] - i.min[0] < 2.0 * (half[0] + margin) || i.max[1] - i.min[1] < 2.0 * (half[1] + margin) {
                return None;
            }
            let at = [rng.range(i.min[0] + half[0] + margin, i.max[0] - half[0] - margin), rng.range(i.min[1] + half[1] + margin, i.max[1] - half[1] - margin)];
            let r = Rect::new(at[0] - half[0], at[1] - half[1], at[0] + half[0], at[1] + half[1]);
            if self.fits(&r) {
                return Some(at);
            }
        }
        None
    }
}

/// What a room should contain by real-home priors. Goal categories: chair, bed, plant, toilet,
/// tv_monitor, sofa.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Item {
    Bed,
    Nightstand,
    Toilet,
    BathSink,
    Counter,
    DiningSet,
    Desk,
    Sofa,
    TvOnStand,
    CoffeeTable,
    Armchair,
    Plant,
    Shelf,
    Cabinet,
}

fn items_for(kind: RoomKind, rng: &mut SplitMix64) -> Vec<Item> {
    let mut v = Vec::new();
    let maybe = |v: &mut Vec<Item>, p: f32, i: Item, rng: &mut SplitMix64| {
        if rng.chance(p) {
            v.push(i);
        }
    };
    match kind {
        RoomKind::Bedroom => {
            v.extend([Item::Bed, Item::Nightstand]);
            maybe(&mut v, 0.5, Item::Nightstand, rng);
            maybe(&mut v, 0.35, Item::Desk, rng);
            maybe(&mut v, 0.3, Item::Shelf, rng);
            maybe(&mut v, 0.35, Item::Plant, rng);
            maybe(&mut v, 0.2, Item::TvOnStand, rng);
        }
        RoomKind::Bathroom => {
            v.extend([Item::Toilet, Item::BathSink]);
            maybe(&mut v, 0.3, Item::Cabinet, rng);
            maybe(&mut v, 0.2, Item::Plant, rng);
        }
        RoomKind::Kitchen => {
            v.extend([Item::Counter, Item::DiningSet]);
            maybe(&mut v, 0.4, Item::Cabinet, rng);
            maybe(&mut v, 0.3, Item::Plant, rng);
        }
        RoomKind::LivingRoom => {
            v.extend([Item::Sofa, Item::TvOnStand, Item::CoffeeTable]);
            maybe(&mut v, 0.6, Item::Plant, rng);
            maybe(&mut v, 0.5, Item::Shelf, rng);
            maybe(&mut v, 0.4, Item::Armchair, rng);
            maybe(&mut v, 0.3, Item::Plant, rng);
        }
        RoomKind::DiningRoom => {
            v.push(Item::DiningSet);
            maybe(&mut v, 0.6, Item::Cabinet, rng);
            maybe(&mut v, 0.5, Item::Plant, rng);
            maybe(&mut v, 0.3, Item::Shelf, rng);
        }
        RoomKind::Office => {
            v.extend([Item::Desk, Item::Shelf]);
            maybe(&mut v, 0.5, Item::Cabinet, rng);
            maybe(&mut v, 0.5, Item::Plant, rng);
            maybe(&mut v, 0.3, Item::Sofa, rng);
        }
        RoomKind::Hallway => {
            maybe(&mut v, 0.5, Item::Plant, rng);
        }
    }
    v
}

/// Items holding a goal category, which may be moved to break the prior.
fn is_goal_item(i: Item) -> bool {
    matches!(i, Item::Bed | Item::Toilet | Item::Sofa | Item::TvOnStand | Item::Plant | Item::Armchair)
}

/// The house sizes a scene id can name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HouseSize {
    /// [`HouseConfig::default`]: 2-3 rooms on each side of the hallway (4-6 rooms, about
    /// 8-15 m x 8-12 m); `gsnav/house_<seed>.house`.
    #[default]
    Standard,
    /// 4-5 rooms on each side (8-10 rooms, a 13-25 m hallway), closer to the multi-room homes
    /// of HM3D, where a single floor takes a navigator's whole step budget to explore;
    /// `gsnav/house_large_<seed>.house`.
    Large,
    /// HM3D-like ([`HouseSize::config`], `docs/hm3d.md`): a 16-20 m x 12-15 m footprint cut by
    /// a hallway spine and usually a branch, 14-24 rooms of 7-18 m^2 with many reached only
    /// through another room, 1-3 clutter pieces per room;
    /// `gsnav/house_hm3d_<seed>.house`.
    Hm3d,
}

impl std::str::FromStr for HouseSize {
    type Err = HouseError;

    fn from_str(s: &str) -> Result<Self, HouseError> {
        match s {
            "standard" => Ok(Self::Standard),
            "large" => Ok(Self::Large),
            "hm3d" => Ok(Self::Hm3d),
            other => Err(HouseError(format!("house size '{other}' is not one of: standard, large, hm3d"))),
        }
    }
}

impl HouseSize {
    /// The generator settings of this size.
    #[must_use]
    pub fn config(self) -> HouseConfig {
        match self {
            Self::Standard => HouseConfig::default(),
            Self::Large => HouseConfig { rooms_per_side: (4, 5), ..HouseConfig::default() },
            Self::Hm3d => HouseConfig {
                layout: Layout::Nested(NestedPlan::default()),
                hallway_width_m: (1.1, 1.4),
                extra_door_probability: 0.15,
                clutter_per_room: (1, 3),
                ..HouseConfig::default()
            },
        }
    }

    /// The scene id of house `seed` of this size.
    #[must_use]
    pub fn scene_id(self, seed: u64) -> String {
        match self {
            Self::Standard => format!("gsnav/house_{seed:08}.house"),
            Self::Large => format!("gsnav/house_large_{seed:08}.house"),
            Self::Hm3d => format!("gsnav/house_hm3d_{seed:08}.house"),
        }
    }
}

/// The size and seed of a gsnav house from its scene id (`gsnav/house_00000042.house` ->
/// (standard, 42), `gsnav/house_large_00000042.house` -> (large, 42)).
#[must_use]
pub fn house_from_scene_id(scene_id: &str) -> Option<(HouseSize, u64)> {
    let base = scene_id.rsplit('/').next()?.strip_suffix(".house")?;
    if let Some(seed) = base.strip_prefix("house_large_") {
        return Some((HouseSize::Large, seed.parse().ok()?));
    }
    if let Some(seed) = base.strip_prefix("house_hm3d_") {
        return Some((HouseSize::Hm3d, seed.parse().ok()?));
    }
    Some((HouseSize::Standard, base.strip_prefix("house_")?.parse().ok()?))
}

/// The seed of a standard-size gsnav house from its scene id (`gsnav/house_00000042.house` ->
/// 42); `None` for other scenes, large houses included (see [`house_from_scene_id`]).
#[must_use]
pub fn house_seed_from_scene_id(scene_id: &str) -> Option<u64> {
    house_from_scene_id(scene_id).and_then(|(size, seed)| (size == HouseSize::Standard).then_some(seed))
}

/// The house a scene id names ([`house_from_scene_id`]), generated; `None` when the id names
/// no gsnav house.
#[must_use]
pub fn house_of_scene_id(scene_id: &str) -> Option<Result<Scene, HouseError>> {
    house_from_scene_id(scene_id).map(|(size, seed)| generate_sized_house(seed, size))
}

/// House `seed` of `size`, named with [`HouseSize::scene_id`]. An `hm3d` house whose furniture
/// or clutter cuts a small room off is furnished again from another furniture seed (the same
/// floor plan), up to 8 times, so that every room can be entered.
pub fn generate_sized_house(seed: u64, size: HouseSize) -> Result<Scene, HouseError> {
    let cfg = size.config();
    let mut scene = generate_house(seed, &cfg)?;
    if size == HouseSize::Hm3d {
        for attempt in 1..=8u64 {
            if every_room_reachable(&scene) {
                break;
            }
            scene = generate_furnished(seed, attempt, &cfg)?;
        }
    }
    scene.name = size.scene_id(seed);
    Ok(scene)
}

/// Whether every room has floor on the largest navigable island (agent radius 0.18 m, the 5 cm
/// grid).
fn every_room_reachable(scene: &Scene) -> bool {
    let grid = crate::nav::NavGrid::build(&crate::nav::Collider::from_scene(scene), 0.18, 0.05);
    let Some(island) = grid.largest_island() else { return false };
    let mut reached = vec![false; scene.rooms.len()];
    for k in 0..grid.navigable.len() {
        if grid.island[k] == island
            && let Some(r) = scene.room_at(grid.centre(k))
        {
            reached[r] = true;
        }
    }
    reached.iter().all(|r| *r)
}

/// Generates the house for `seed` (an error only for an invalid config).
///
/// Layout: a hallway along +x with `rooms_per_side` rooms to its north (-z) and south (+z);
/// every room has a door to the hallway, neighbours sometimes share a door.
pub fn generate_house(seed: u64, cfg: &HouseConfig) -> Result<Scene, HouseError> {
    generate_furnished(seed, 0, cfg)
}

/// [`generate_house`] with furniture and clutter from variant `attempt` of the seed's
/// furniture streams (0: the house's own); the floor plan and materials do not change.
fn generate_furnished(seed: u64, attempt: u64, cfg: &HouseConfig) -> Result<Scene, HouseError> {
    cfg.validate()?;
    let root = SplitMix64::new(seed ^ 0x6773_6E61_765F_686F);
    let furnish = if attempt == 0 { root.clone() } else { SplitMix64::new(seed ^ 0x6773_6E61_765F_686F ^ attempt.wrapping_mul(0x9E37_79B9_7F4A_7C15)) };
    let mut rng = root.fork(1);
    let Plan { rooms, doors } = match &cfg.layout {
        Layout::Corridor => floorplan::corridor(cfg, &mut rng),
        Layout::Nested(plan) => floorplan::nested(cfg, plan, &mut rng),
    };
    let t = cfg.wall_thickness_m;

    let mut b = Builder { cfg, mesh: TriangleMesh::default(), instances: Vec::new(), obstacles: Vec::new(), next_id: 1 };
    let mut mat_rng = root.fork(2);
    let h = cfg.wall_height_m;
    let half_t = t / 2.0;
    for (ri, room) in rooms.iter().enumerate() {
        let (floor_m, wall_m) = room_materials(room.kind, &mut mat_rng);
        let r = room.rect;
        let floor_id = b.new_instance("floor", Some(ri), false);
        let fm = b.mesh.add_material(floor_m);
        b.mesh.add_quad(
            [
                Point3::new(r.min[0], 0.0, r.min[1]),
                Point3::new(r.min[0], 0.0, r.max[1]),
                Point3::new(r.max[0], 0.0, r.max[1]),
                Point3::new(r.max[0], 0.0, r.min[1]),
            ],
            fm,
            floor_id,
        );
        b.grow(floor_id, &Aabb::new(Point3::new(r.min[0], 0.0, r.min[1]), Point3::new(r.max[0], 0.0, r.max[1])), false);
        let ceiling_id = b.new_instance("ceiling", Some(ri), false);
        let cm = b.mesh.add_material(Material::plain([0.92, 0.92, 0.9]));
        b.mesh.add_quad(
            [Point3::new(r.min[0], h, r.min[1]), Point3::new(r.max[0], h, r.min[1]), Point3::new(r.max[0], h, r.max[1]), Point3::new(r.min[0], h, r.max[1])],
            cm,
            ceiling_id,
        );
        b.grow(ceiling_id, &Aabb::new(Point3::new(r.min[0], h, r.min[1]), Point3::new(r.max[0], h, r.max[1])), false);
        let wall_id = b.new_instance("wall", Some(ri), false);
        // Four sides: (along_z, line, range, inward offset sign).
        let sides = [
            (false, r.min[1], (r.min[0], r.max[0]), 1.0),
            (false, r.max[1], (r.min[0], r.max[0]), -1.0),
            (true, r.min[0], (r.min[1], r.max[1]), 1.0),
            (true, r.max[0], (r.min[1], r.max[1]), -1.0),
        ];
        for (along_z, line, (s0, s1), inward) in sides {
            let mut cuts: Vec<(f32, f32)> =
                doors.iter().filter(|d| d.along_z == along_z && (d.line - line).abs() < 1e-4 && d.b > s0 && d.a < s1).map(|d| (d.a, d.b)).collect();
            cuts.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut pieces = Vec::new();
            let mut cur = s0;
            for (a, bb) in &cuts {
                if *a > cur {
                    pieces.push((cur, *a, 0.0));
                }
                pieces.push((*a, *bb, cfg.door_height_m));
                cur = *bb;
            }
            if cur < s1 {
                pieces.push((cur, s1, 0.0));
            }
            let (w0, w1) = if inward > 0.0 { (line, line + half_t) } else { (line - half_t, line) };
            for (a, bb, y0) in pieces {
                let bxx =
                    if along_z { Aabb::new(Point3::new(w0, y0, a), Point3::new(w1, h, bb)) } else { Aabb::new(Point3::new(a, y0, w0), Point3::new(bb, h, w1)) };
                b.add_box(&bxx, wall_m, wall_id, true);
            }
        }
    }

    // Furniture.
    let mut spaces: Vec<RoomSpace> = rooms.iter().map(|r| RoomSpace { inner: r.rect.inflate(-half_t - 0.02), taken: Vec::new() }).collect();
    for d in &doors {
        // Keep 1 m in front of every door free on both sides.
        let zone = if d.along_z {
            Rect::new(d.line - 1.0, d.a - 0.15, d.line + 1.0, d.b + 0.15)
        } else {
            Rect::new(d.a - 0.15, d.line - 1.0, d.b + 0.15, d.line + 1.0)
        };
        for s in &mut spaces {
            s.taken.push(zone);
        }
    }
    let mut frng = furnish.fork(3);
    let mut plan: Vec<(usize, Item, bool)> = Vec::new();
    for (ri, room) in rooms.iter().enumerate() {
        for item in items_for(room.kind, &mut frng) {
            if is_goal_item(item) && room.kind != RoomKind::Hallway && frng.chance(cfg.prior_break_share) {
                let others: Vec<usize> = (0..rooms.len()).filter(|&o| o != ri && rooms[o].kind != RoomKind::Hallway && rooms[o].kind != room.kind).collect();
                if !others.is_empty() {
                    plan.push((others[frng.below(others.len())], item, true));
                    continue;
                }
            }
            plan.push((ri, item, false));
        }
    }
    for (ri, item, breaks) in plan {
        let first_new = b.instances.len();
        place_item(&mut b, &mut spaces[ri], ri, item, &mut frng);
        if breaks {
            for inst in &mut b.instances[first_new..] {
                if crate::episodes::HM3D_CATEGORIES.contains(&inst.category.as_str()) {
                    inst.breaks_prior = true;
                }
            }
        }
    }

    if cfg.clutter_per_room.1 > 0 {
        let mut crng = furnish.fork(4);
        let (lo, hi) = cfg.clutter_per_room;
        for (ri, room) in rooms.iter().enumerate() {
            for _ in 0..lo + crng.below(hi - lo + 1) {
                place_clutter(&mut b, &mut spaces[ri], ri, room.kind == RoomKind::Hallway, &mut crng);
            }
        }
    }

    let light_dir = Vector3::new(0.35, 0.85, 0.4).normalize();
    Ok(Scene {
        name: HouseSize::Standard.scene_id(seed),
        mesh: b.mesh,
        instances: b.instances,
        floor: Floor::Rects(rooms.iter().map(|r| r.rect).collect()),
        rooms,
        obstacles: b.obstacles,
        floor_y_m: 0.0,
        light_dir,
        background: [0.0, 0.0, 0.0],
    })
}

fn place_against(b: &mut Builder, space: &mut RoomSpace, ri: usize, piece: &Piece, rng: &mut SplitMix64, gap: f32) -> Option<([f32; 2], u32)> {
    let (at, turns) = space.against_wall(piece, rng, gap)?;
    space.taken.push(footprint(piece, at, turns));
    b.place(piece, at, turns, Some(ri));
    Some((at, turns))
}

/// Offsets a local (x, z) by the rotation `turns` (same rotation as `Builder::place`).
fn rotate(turns: u32, x: f32, z: f32) -> [f32; 2] {
    match turns % 4 {
        0 => [x, z],
        1 => [z, -x],
        2 => [-x, -z],
        _ => [-z, x],
    }
}

/// One distractor piece: against a wall (always in hallways, so they stay passable) or
/// free-standing with 0.45 m around it.
fn place_clutter(b: &mut Builder, space: &mut RoomSpace, ri: usize, hallway: bool, rng: &mut SplitMix64) {
    let piece = match rng.below(4) {
        0 => boxes(rng),
        1 => stool(rng),
        2 => floor_lamp(rng),
        _ => basket(rng),
    };
    if hallway || rng.chance(0.5) {
        let _ = place_against(b, space, ri, &piece, rng, 0.02);
    } else if let Some(at) = space.anywhere([piece.half_w, piece.half_d], rng, 0.45) {
        let turns = rng.below(4) as u32;
        space.taken.push(footprint(&piece, at, turns).inflate(0.2));
        b.place(&piece, at, turns, Some(ri));
    }
}

/// One to three stacked cardboard boxes.
fn boxes(rng: &mut SplitMix64) -> Piece {
    let (hw, hd) = (rng.range(0.18, 0.32), rng.range(0.15, 0.28));
    let mut p = Piece::new("box", hw, hd);
    let mut y = 0.0;
    for i in 0..=rng.below(3) {
        let shrink = 1.0 - 0.15 * i as f32;
        let h = rng.range(0.2, 0.4);
        let m = Material::with(jitter(rng, [0.66, 0.50, 0.32], 0.08), Pattern::Noise { scale_m: 0.1, amplitude: 0.04 });
        p.part(bx(-hw * shrink, y, -hd * shrink, hw * shrink, y + h, hd * shrink), m);
        y += h;
    }
    p
}

/// A bar or kitchen stool: a round seat on four legs.
fn stool(rng: &mut SplitMix64) -> Piece {
    let r = rng.range(0.15, 0.2);
    let h = rng.range(0.45, 0.75);
    let m = wood(rng);
    let mut p = Piece::new("stool", r, r);
    let leg = 0.03;
    for (x, z) in [(-r * 0.7, -r * 0.7), (r * 0.7 - leg, -r * 0.7), (-r * 0.7, r * 0.7 - leg), (r * 0.7 - leg, r * 0.7 - leg)] {
        p.part(bx(x, 0.0, z, x + leg, h - 0.04, z + leg), m);
    }
    p.cyl(bx(-r, h - 0.04, -r, r, h, r), m, 1.0);
    p
}

/// A floor lamp: a base, a pole and a shade.
fn floor_lamp(rng: &mut SplitMix64) -> Piece {
    let h = rng.range(1.3, 1.7);
    let mut p = Piece::new("lamp", 0.2, 0.2);
    let metal = Material::plain(jitter(rng, [0.25, 0.25, 0.27], 0.2));
    p.cyl(bx(-0.15, 0.0, -0.15, 0.15, 0.03, 0.15), metal, 1.0);
    p.part(bx(-0.015, 0.03, -0.015, 0.015, h - 0.3, 0.015), metal);
    let shade = Material::plain(jitter(rng, [0.92, 0.86, 0.70], 0.06));
    p.cyl(bx(-0.2, h - 0.32, -0.2, 0.2, h, 0.2), shade, 0.6);
    p
}

/// A laundry basket.
fn basket(rng: &mut SplitMix64) -> Piece {
    let r = rng.range(0.18, 0.25);
    let h = rng.range(0.3, 0.5);
    let mut p = Piece::new("basket", r, r);
    let m = Material::with(jitter(rng, [0.72, 0.60, 0.38], 0.1), Pattern::Stripes { width_m: 0.03, other: [0.58, 0.47, 0.28] });
    p.cyl(bx(-r * 0.85, 0.0, -r * 0.85, r * 0.85, h, r * 0.85), m, 1.0 / 0.85);
    p
}

fn place_item(b: &mut Builder, space: &mut RoomSpace, ri: usize, item: Item, rng: &mut SplitMix64) {
    match item {
        Item::Bed => {
            let _ = place_against(b, space, ri, &bed(rng), rng, 0.0);
        }
        Item::Nightstand => {
            let _ = place_against(b, space, ri, &cabinet(rng, 0.25, 0.22, 0.55), rng, 0.0);
        }
        Item::Toilet => {
            let _ = place_against(b, space, ri, &toilet(), rng, 0.0);
        }
        Item::BathSink => {
            let _ = place_against(b, space, ri, &bathroom_sink(rng), rng, 0.0);
        }
        Item::Counter => {
            let hw = rng.range(0.8, 1.2);
            let (c, s) = kitchen_counter(rng, hw);
            if let Some((at, turns)) = place_against(b, space, ri, &c, rng, 0.0) {
                let off = rotate(turns, rng.range(-c.half_w + 0.35, c.half_w - 0.35), 0.05);
                b.place(&s, [at[0] + off[0], at[1] + off[1]], turns, Some(ri));
            }
        }
        Item::Shelf => {
            let _ = place_against(b, space, ri, &shelf(rng), rng, 0.0);
        }
        Item::Cabinet => {
            let w = rng.range(0.35, 0.6);
            let ht = rng.range(0.75, 1.1);
            let _ = place_against(b, space, ri, &cabinet(rng, w, 0.23, ht), rng, 0.0);
        }
        Item::Plant => {
            let p = plant(rng);
            let _ = place_against(b, space, ri, &p, rng, 0.02);
        }
        Item::Sofa => {
            let _ = place_against(b, space, ri, &sofa(rng), rng, 0.02);
        }
        Item::TvOnStand => {
            let stand = tv_stand(rng);
            if let Some((at, turns)) = place_against(b, space, ri, &stand, rng, 0.0) {
                let off = rotate(turns, 0.0, 0.05);
                b.place(&tv(0.48), [at[0] + off[0], at[1] + off[1]], turns, Some(ri));
            }
        }
        Item::Armchair => {
            let m = fabric(rng);
            let c = chair(rng, m);
            let _ = place_against(b, space, ri, &c, rng, 0.05);
        }
        Item::CoffeeTable => {
            let t = table(rng, 0.5, 0.3, 0.45);
            if let Some(at) = space.anywhere([0.5, 0.5], rng, 0.7) {
                space.taken.push(footprint(&t, at, 0).inflate(0.3));
                b.place(&t, at, rng.below(2) as u32, Some(ri));
            }
        }
        Item::Desk => {
            let t = table(rng, 0.6, 0.35, 0.75);
            let mut desk = t.clone();
            desk.half_d += 0.6; // room for the chair in front
            if let Some((at, turns)) = space.against_wall(&desk, rng, 0.0) {
                space.taken.push(footprint(&desk, at, turns));
                let toff = rotate(turns, 0.0, 0.6);
                b.place(&t, [at[0] + toff[0], at[1] + toff[1]], turns, Some(ri));
                let coff = rotate(turns, 0.0, -0.2);
                let m = wood(rng);
                // The chair faces the desk: turned half a circle from the desk.
                b.place(&chair(rng, m), [at[0] + coff[0], at[1] + coff[1]], turns + 2, Some(ri));
            }
        }
        Item::DiningSet => {
            // The largest set that fits: 4 chairs, then 2 (tables of 1.3 m and 0.7 m).
            let wanted = 1 + rng.below(2);
            for n_side in (1..=wanted).rev() {
                let half_w = 0.35 + 0.3 * n_side as f32;
                let (reach, margin) = if n_side == wanted { (0.75, 0.4) } else { (0.62, 0.2) };
                let Some(at) = space.anywhere([half_w + 0.2, 0.45 + reach], rng, margin) else { continue };
                let t = table(rng, half_w, 0.45, 0.75);
                space.taken.push(Rect::new(at[0] - half_w - 0.2, at[1] - 0.45 - reach, at[0] + half_w + 0.2, at[1] + 0.45 + reach));
                b.place(&t, at, 0, Some(ri));
                let m = wood(rng);
                for i in 0..n_side {
                    let x = -half_w + (2.0 * half_w) * (i as f32 + 0.5) / n_side as f32;
                    // Chairs on the -z side face +z (turned 2), on the +z side face -z (turn 0).
                    b.place(&chair(rng, m), [at[0] + x, at[1] - 0.45 - 0.12], 2, Some(ri));
                    b.place(&chair(rng, m), [at[0] + x, at[1] + 0.45 + 0.12], 0, Some(ri));
                }
                break;
            }
        }
    }
}

/// How often each object category stands in each kind of room over a range of houses: the
/// statistics a learnt room/object prior would take from a training split (as L3MVN and PONI
/// learn co-occurrence from training scenes). Counted per room: a room holds a category when
/// at least one object instance of it lies in the room (`Instance::room`), wherever the
/// generator put it, moved against the prior or not.
#[derive(Clone, Debug, PartialEq)]
pub struct RoomObjectShares {
    /// Rooms of each kind counted, in [`RoomKind::ALL`] order.
    pub rooms: [usize; 7],
    /// Per category: the share of the rooms of each kind (in [`RoomKind::ALL`] order) that hold
    /// it.
    pub shares: std::collections::BTreeMap<String, [f32; 7]>,
}

impl RoomObjectShares {
    /// The share of all rooms counted that are of each kind.
    #[must_use]
    pub fn kind_shares(&self) -> [f32; 7] {
        let total = self.rooms.iter().sum::<usize>().max(1) as f32;
        self.rooms.map(|n| n as f32 / total)
    }
}

/// Counts [`RoomObjectShares`] over the houses of `seeds` of one size.
pub fn room_object_shares(seeds: std::ops::Range<u64>, size: HouseSize) -> Result<RoomObjectShares, HouseError> {
    let mut rooms = [0usize; 7];
    let mut counts: std::collections::BTreeMap<String, [usize; 7]> = std::collections::BTreeMap::new();
    for seed in seeds {
        let scene = generate_sized_house(seed, size)?;
        for (ri, room) in scene.rooms.iter().enumerate() {
            let Some(kind) = RoomKind::ALL.iter().position(|k| *k == room.kind) else { continue };
            rooms[kind] += 1;
            let mut categories: Vec<&str> = scene.instances.iter().filter(|i| i.is_object && i.room == Some(ri)).map(|i| i.category.as_str()).collect();
            categories.sort_unstable();
            categories.dedup();
            for c in categories {
                counts.entry(c.to_owned()).or_default()[kind] += 1;
            }
        }
    }
    let shares = counts.into_iter().map(|(c, n)| (c, std::array::from_fn(|k| if rooms[k] == 0 { 0.0 } else { n[k] as f32 / rooms[k] as f32 }))).collect();
    Ok(RoomObjectShares { rooms, shares })
}
