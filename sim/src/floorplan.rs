//! Floor plans for the procedural houses: where rooms, hallways and doors are.
//!
//! - `corridor`: one hallway with a row of rooms on each side (the `standard` and `large`
//!   houses).
//! - `nested`: an HM3D-like plan (the `hm3d` houses): a footprint cut by a hallway spine and
//!   sometimes a branch hallway, the rest split recursively into rooms of Habitat-home sizes, and
//!   doors chosen as a random spanning tree over room adjacency, so that many rooms open only
//!   onto another room (rooms behind rooms), plus a few extra doors that make loops.
//!
//! Both return rooms with their kinds and the doors; `house` builds walls, floors and furniture
//! from them.

use crate::rng::SplitMix64;
use crate::scene::{Rect, Room, RoomKind};

/// A door: an opening in the boundary line `line` (x = const when `along_z`, else z = const),
/// spanning `[a, b]` along the other axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Door {
    pub along_z: bool,
    pub line: f32,
    pub a: f32,
    pub b: f32,
}

/// Rooms (hallways included) and the doors between them.
#[derive(Clone, Debug, Default)]
pub(crate) struct Plan {
    pub rooms: Vec<Room>,
    pub doors: Vec<Door>,
}

/// Parameters of the nested (HM3D-like) plan.
#[derive(Clone, Debug, PartialEq)]
pub struct NestedPlan {
    /// Footprint width (x) and depth (z) ranges in metres.
    pub footprint_m: ((f32, f32), (f32, f32)),
    /// A region is split further while its area exceeds a size drawn from this range (m^2).
    pub room_area_m2: (f32, f32),
    /// No room side is shorter than this.
    pub min_room_side_m: f32,
    /// Probability of a branch hallway off the spine.
    pub branch_probability: f32,
    /// Weight of a door from a hallway against a door from a room when the spanning tree grows
    /// (below 1: more rooms are reached through other rooms).
    pub hallway_door_weight: f32,
}

impl Default for NestedPlan {
    fn default() -> Self {
        Self { footprint_m: ((16.0, 20.0), (12.0, 15.0)), room_area_m2: (7.0, 18.0), min_room_side_m: 2.4, branch_probability: 0.75, hallway_door_weight: 0.6 }
    }
}

impl NestedPlan {
    /// Checks ranges; `door_width_m` and `wall_thickness_m` are the house's.
    pub(crate) fn validate(&self, door_width_m: f32, wall_thickness_m: f32) -> Result<(), String> {
        let ((w0, w1), (d0, d1)) = self.footprint_m;
        let (a0, a1) = self.room_area_m2;
        for (name, lo, hi) in [("footprint width", w0, w1), ("footprint depth", d0, d1), ("room_area_m2", a0, a1)] {
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
                return Err(format!("nested plan {name} = ({lo}, {hi}) must be 0 < min <= max"));
            }
        }
        let side = self.min_room_side_m;
        if !(side.is_finite() && side >= door_width_m + 2.0 * wall_thickness_m + 0.6 && side >= 2.4) {
            return Err(format!("nested plan min_room_side_m {side} must be at least 2.4 m and door width + 0.6 m"));
        }
        if !(w0.min(d0) >= 3.0 * side) {
            return Err(format!("nested plan footprint ({w0}, {d0}) must be at least 3 x min_room_side_m ({side}) on each side"));
        }
        if !((0.0..=1.0).contains(&self.branch_probability) && self.hallway_door_weight > 0.0 && self.hallway_door_weight.is_finite()) {
            return Err(format!(
                "nested plan branch_probability {} must be in [0, 1] and hallway_door_weight {} positive",
                self.branch_probability, self.hallway_door_weight
            ));
        }
        Ok(())
    }
}

/// The corridor plan: a hallway along +x with rows of rooms to its north (-z) and south (+z);
/// every room has a door to the hallway, neighbours in a row sometimes share a door.
pub(crate) fn corridor(cfg: &crate::house::HouseConfig, rng: &mut SplitMix64) -> Plan {
    let hall_w = rng.range(cfg.hallway_width_m.0, cfg.hallway_width_m.1);
    let span = cfg.rooms_per_side.1.saturating_sub(cfg.rooms_per_side.0) + 1;
    let n_north = cfg.rooms_per_side.0.max(1) + rng.below(span);
    let n_south = cfg.rooms_per_side.0.max(1) + rng.below(span);
    let depth_n = rng.range(cfg.room_depth_m.0, cfg.room_depth_m.1);
    let depth_s = rng.range(cfg.room_depth_m.0, cfg.room_depth_m.1);
    let mut widths_n: Vec<f32> = (0..n_north).map(|_| rng.range(cfg.room_width_m.0, cfg.room_width_m.1)).collect();
    let mut widths_s: Vec<f32> = (0..n_south).map(|_| rng.range(cfg.room_width_m.0, cfg.room_width_m.1)).collect();
    let (sum_n, sum_s): (f32, f32) = (widths_n.iter().sum(), widths_s.iter().sum());
    let length = sum_n.max(sum_s);
    if let Some(w) = if sum_n < sum_s { widths_n.last_mut() } else { widths_s.last_mut() } {
        *w += (sum_n - sum_s).abs();
    }
    let z_hall0 = depth_n;
    let z_hall1 = depth_n + hall_w;
    let z_south1 = z_hall1 + depth_s;
    let mut rects = Vec::new();
    let mut x = 0.0;
    for w in &widths_n {
        rects.push((Rect::new(x, 0.0, x + w, z_hall0), true));
        x += w;
    }
    x = 0.0;
    for w in &widths_s {
        rects.push((Rect::new(x, z_hall1, x + w, z_south1), false));
        x += w;
    }
    let plain: Vec<Rect> = rects.iter().map(|(r, _)| *r).collect();
    let kinds = corridor_kinds(&plain, rng);
    let mut rooms: Vec<Room> = plain.iter().zip(&kinds).map(|(r, k)| Room { kind: *k, rect: *r }).collect();
    rooms.push(Room { kind: RoomKind::Hallway, rect: Rect::new(0.0, z_hall0, length, z_hall1) });

    let dw = cfg.door_width_m;
    let t = cfg.wall_thickness_m;
    let mut doors = Vec::new();
    for (r, north) in &rects {
        let lo = r.min[0] + t + 0.1;
        let hi = (r.max[0] - t - 0.1 - dw).max(lo);
        let a = rng.range(lo, hi);
        doors.push(Door { along_z: false, line: if *north { z_hall0 } else { z_hall1 }, a, b: a + dw });
    }
    for row in [true, false] {
        let row_rects: Vec<&Rect> = rects.iter().filter(|(_, n)| *n == row).map(|(r, _)| r).collect();
        for pair in row_rects.windows(2) {
            if rng.chance(cfg.extra_door_probability) {
                let (z0, z1) = (pair[0].min[1], pair[0].max[1]);
                let lo = z0 + t + 0.3;
                let hi = (z1 - t - 0.3 - dw).max(lo);
                let a = rng.range(lo, hi);
                doors.push(Door { along_z: true, line: pair[0].max[0], a, b: a + dw });
            }
        }
    }
    Plan { rooms, doors }
}

/// Room kinds of the corridor plan: the largest room is the living room, the smallest a
/// bathroom; a kitchen and a bedroom go to random others; the rest from bedroom / dining room /
/// office.
fn corridor_kinds(rects: &[Rect], rng: &mut SplitMix64) -> Vec<RoomKind> {
    let mut order: Vec<usize> = (0..rects.len()).collect();
    order.sort_by(|&a, &b| rects[b].area().total_cmp(&rects[a].area()).then(a.cmp(&b)));
    let mut kinds = vec![RoomKind::Bedroom; rects.len()];
    let mut required = vec![RoomKind::Kitchen, RoomKind::Bedroom];
    rng.shuffle(&mut required);
    let optional = [RoomKind::Bedroom, RoomKind::DiningRoom, RoomKind::Office];
    let last = order.len() - 1;
    let mut middle: Vec<usize> = order[1..last].to_vec();
    rng.shuffle(&mut middle);
    kinds[order[0]] = RoomKind::LivingRoom;
    kinds[order[last]] = RoomKind::Bathroom;
    for (rank, &room) in middle.iter().enumerate() {
        kinds[room] = if rank < required.len() { required[rank] } else { optional[rng.below(optional.len())] };
    }
    kinds
}

/// Cuts `r` with a strip `width` wide centred on the line at `frac` of its extent: across z
/// (a strip along x) when `strip_along_x`, else across x. Returns (before, strip, after).
fn carve(r: Rect, strip_along_x: bool, frac: f32, width: f32) -> (Rect, Rect, Rect) {
    if strip_along_x {
        let c = r.min[1] + frac * (r.max[1] - r.min[1]);
        let (z0, z1) = (c - width / 2.0, c + width / 2.0);
        (Rect::new(r.min[0], r.min[1], r.max[0], z0), Rect::new(r.min[0], z0, r.max[0], z1), Rect::new(r.min[0], z1, r.max[0], r.max[1]))
    } else {
        let c = r.min[0] + frac * (r.max[0] - r.min[0]);
        let (x0, x1) = (c - width / 2.0, c + width / 2.0);
        (Rect::new(r.min[0], r.min[1], x0, r.max[1]), Rect::new(x0, r.min[1], x1, r.max[1]), Rect::new(x1, r.min[1], r.max[0], r.max[1]))
    }
}

/// Splits `r` recursively (longer side, 30-70 %, no side below `min_side`) until each piece is
/// below an area drawn from `area`.
fn split_rooms(r: Rect, area: (f32, f32), min_side: f32, rng: &mut SplitMix64, out: &mut Vec<Rect>) {
    let target = rng.range(area.0, area.1);
    let (w, d) = (r.max[0] - r.min[0], r.max[1] - r.min[1]);
    let along_x = w >= d;
    let len = if along_x { w } else { d };
    if r.area() <= target || len < 2.0 * min_side {
        out.push(r);
        return;
    }
    let lo = (0.3 * len).max(min_side);
    let hi = (0.7 * len).min(len - min_side);
    let cut = rng.range(lo, hi.max(lo));
    let (a, b) = if along_x {
        (Rect::new(r.min[0], r.min[1], r.min[0] + cut, r.max[1]), Rect::new(r.min[0] + cut, r.min[1], r.max[0], r.max[1]))
    } else {
        (Rect::new(r.min[0], r.min[1], r.max[0], r.min[1] + cut), Rect::new(r.min[0], r.min[1] + cut, r.max[0], r.max[1]))
    };
    split_rooms(a, area, min_side, rng, out);
    split_rooms(b, area, min_side, rng, out);
}

/// The wall two rectangles share: (along_z, line, from, to), when it is at least `min_len` long.
fn shared_wall(a: &Rect, b: &Rect, min_len: f32) -> Option<(bool, f32, f32, f32)> {
    const EPS: f32 = 1e-3;
    for (line_a, line_b) in [(a.max[0], b.min[0]), (a.min[0], b.max[0])] {
        if (line_a - line_b).abs() < EPS {
            let (s0, s1) = (a.min[1].max(b.min[1]), a.max[1].min(b.max[1]));
            if s1 - s0 >= min_len {
                return Some((true, line_a, s0, s1));
            }
        }
    }
    for (line_a, line_b) in [(a.max[1], b.min[1]), (a.min[1], b.max[1])] {
        if (line_a - line_b).abs() < EPS {
            let (s0, s1) = (a.min[0].max(b.min[0]), a.max[0].min(b.max[0]));
            if s1 - s0 >= min_len {
                return Some((false, line_a, s0, s1));
            }
        }
    }
    None
}

/// The nested (HM3D-like) plan; see the module docs. Rooms the door tree cannot reach (no wall
/// long enough for a door to a reached room) are left out, as solid space.
pub(crate) fn nested(cfg: &crate::house::HouseConfig, plan: &NestedPlan, rng: &mut SplitMix64) -> Plan {
    let width = rng.range(plan.footprint_m.0.0, plan.footprint_m.0.1);
    let depth = rng.range(plan.footprint_m.1.0, plan.footprint_m.1.1);
    let root = Rect::new(0.0, 0.0, width, depth);
    let spine_w = rng.range(cfg.hallway_width_m.0, cfg.hallway_width_m.1);
    let spine_along_x = width >= depth;
    let (a, spine, b) = carve(root, spine_along_x, rng.range(0.38, 0.62), spine_w);
    let mut halls = vec![spine];
    let (big, small) = if a.area() >= b.area() { (a, b) } else { (b, a) };
    let mut regions = vec![small];
    let big_len = if spine_along_x { big.max[0] - big.min[0] } else { big.max[1] - big.min[1] };
    let branch_w = rng.range(cfg.hallway_width_m.0, cfg.hallway_width_m.1);
    if rng.chance(plan.branch_probability) && big_len >= 4.0 * plan.min_room_side_m + branch_w {
        let (c, branch, e) = carve(big, !spine_along_x, rng.range(0.3, 0.7), branch_w);
        halls.push(branch);
        regions.extend([c, e]);
    } else {
        regions.push(big);
    }
    let mut rects = Vec::new();
    for r in regions {
        split_rooms(r, plan.room_area_m2, plan.min_room_side_m, rng, &mut rects);
    }
    let n_halls = halls.len();
    let all: Vec<Rect> = halls.iter().chain(&rects).copied().collect();
    let (doors, reached) = door_tree(cfg, plan, &all, n_halls, rng);
    let kept: Vec<usize> = (n_halls..all.len()).filter(|&i| reached[i]).collect();
    let kept_rects: Vec<Rect> = kept.iter().map(|&i| all[i]).collect();
    let kinds = nested_kinds(&kept_rects, rng);
    let mut rooms: Vec<Room> = kept_rects.iter().zip(kinds).map(|(r, kind)| Room { kind, rect: *r }).collect();
    rooms.extend(halls.iter().zip(&reached).filter(|(_, r)| **r).map(|(h, _)| Room { kind: RoomKind::Hallway, rect: *h }));
    Plan { rooms, doors }
}

/// Doors of the nested plan: hallways open onto each other; a random spanning tree grows from
/// them over shared walls long enough for a door (hallway walls weighted by
/// `hallway_door_weight`), then each remaining shared wall gets a door with
/// `extra_door_probability`. Returns the doors and which rectangles were reached.
fn door_tree(cfg: &crate::house::HouseConfig, plan: &NestedPlan, all: &[Rect], n_halls: usize, rng: &mut SplitMix64) -> (Vec<Door>, Vec<bool>) {
    let t = cfg.wall_thickness_m;
    let dw = cfg.door_width_m;
    let min_len = dw + 2.0 * (t + 0.15);
    let mut walls = Vec::new();
    for i in 0..all.len() {
        for j in i + 1..all.len() {
            // Hallways meet over their whole width, which may be narrower than a door's wall.
            let need = if i < n_halls && j < n_halls { 0.5 } else { min_len };
            if let Some(w) = shared_wall(&all[i], &all[j], need) {
                walls.push((i, j, w));
            }
        }
    }
    let door_on = |(along_z, line, s0, s1): (bool, f32, f32, f32), rng: &mut SplitMix64| {
        let lo = s0 + t + 0.15;
        let a = rng.range(lo, (s1 - t - 0.15 - dw).max(lo));
        Door { along_z, line, a, b: a + dw }
    };
    let mut reached = vec![false; all.len()];
    let mut used = vec![false; walls.len()];
    let mut doors = Vec::new();
    for (k, &(i, j, (along_z, line, s0, s1))) in walls.iter().enumerate() {
        if i < n_halls && j < n_halls {
            // Hallways meet in an opening as wide as their shared wall.
            doors.push(Door { along_z, line, a: s0 + 0.02, b: s1 - 0.02 });
            used[k] = true;
        }
    }
    // The spine is reached; a branch hallway through its opening onto the spine.
    reached[0] = true;
    for &(i, j, _) in walls.iter().filter(|(i, j, _)| *i < n_halls && *j < n_halls) {
        if reached[i] || reached[j] {
            reached[i] = true;
            reached[j] = true;
        }
    }
    loop {
        let open: Vec<(usize, f32)> = walls
            .iter()
            .enumerate()
            .filter(|(k, (i, j, _))| !used[*k] && reached[*i] != reached[*j])
            .map(|(k, (i, j, _))| (k, if (reached[*i] && *i < n_halls) || (reached[*j] && *j < n_halls) { plan.hallway_door_weight } else { 1.0 }))
            .collect();
        let total: f32 = open.iter().map(|(_, w)| w).sum();
        if open.is_empty() || total <= 0.0 {
            break;
        }
        let mut u = rng.f32() * total;
        let mut pick = open[open.len() - 1].0;
        for (k, w) in &open {
            if u < *w {
                pick = *k;
                break;
            }
            u -= w;
        }
        let (i, j, wall) = walls[pick];
        used[pick] = true;
        reached[i] = true;
        reached[j] = true;
        doors.push(door_on(wall, rng));
    }
    for (k, &(i, j, wall)) in walls.iter().enumerate() {
        if !used[k] && reached[i] && reached[j] && rng.chance(cfg.extra_door_probability) {
            doors.push(door_on(wall, rng));
        }
    }
    (doors, reached)
}

/// Room kinds of the nested plan, by area: the largest is the living room, the smallest
/// `1 + n / 5` are bathrooms; of the rest, shuffled, a kitchen, two bedrooms, a dining room and
/// an office come first, then bedrooms (twice as likely), offices and dining rooms.
fn nested_kinds(rects: &[Rect], rng: &mut SplitMix64) -> Vec<RoomKind> {
    let n = rects.len();
    let mut kinds = vec![RoomKind::Bedroom; n];
    if n == 0 {
        return kinds;
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| rects[b].area().total_cmp(&rects[a].area()).then(a.cmp(&b)));
    kinds[order[0]] = RoomKind::LivingRoom;
    let baths = (1 + n / 5).min(n - 1);
    for &i in &order[n - baths..] {
        kinds[i] = RoomKind::Bathroom;
    }
    let mut middle: Vec<usize> = order[1..n - baths].to_vec();
    rng.shuffle(&mut middle);
    let required = [RoomKind::Kitchen, RoomKind::Bedroom, RoomKind::Bedroom, RoomKind::DiningRoom, RoomKind::Office];
    let optional = [RoomKind::Bedroom, RoomKind::Bedroom, RoomKind::Office, RoomKind::DiningRoom];
    for (rank, &room) in middle.iter().enumerate() {
        kinds[room] = required.get(rank).copied().unwrap_or_else(|| optional[rng.below(optional.len())]);
    }
    kinds
}
