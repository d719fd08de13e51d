//! Collision geometry and navigability.
//!
//! - [`Collider`]: exact 2D test of the agent's cylinder (a disc in the floor plane) against
//!   obstacle rectangles, bucketed in a 1 m grid. Forward motion tests the swept disc exactly
//!   (segment-to-rectangle distances) and bisects to the last collision-free point (1 mm), so
//!   the agent never slides and never grazes a corner between samples.
//! - [`NavGrid`]: 5 cm cells; a cell is navigable when its centre is on the floor and the disc
//!   of the agent radius around it touches no obstacle (the same test the agent's motion uses).
//! - Geodesic distances ([`GeodesicMethod::AnyAngle`], the default): Basic Theta* over the grid
//!   from any number of sources: 8-neighbour expansion where a cell may link straight to its
//!   parent's parent when the agent's disc can slide along that segment (cell walk, or exactly
//!   against the obstacle rectangles). Paths are polylines through cell centres, so in open space
//!   distances equal the Euclidean ones (measured max relative excess < 1e-5), and around corners
//!   the only loss is the 5 cm quantisation of where the path may bend: +0.8% on an L-shaped
//!   corridor and +1.1% on a door detour against hand-computed exact lengths (tests/motion.rs).
//!   Continuous points attach to the cells within 0.1 m they see directly.
//!   [`GeodesicMethod::Dijkstra16`] (king + knight moves) is kept as a reference: up to 2.7%
//!   longer than Euclidean in open space, +2.1% (L corridor) / +3.2% (door) on the two layouts.

use crate::scene::{Floor, Rect, Scene};
use rayon::prelude::*;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Obstacle rectangles with a bucket grid for fast disc queries.
#[derive(Clone, Debug, PartialEq)]
pub struct Collider {
    rects: Vec<Rect>,
    origin: [f32; 2],
    bucket_m: f32,
    nx: usize,
    nz: usize,
    buckets: Vec<Vec<u32>>,
    floor: Floor,
}

impl Collider {
    #[must_use]
    pub fn new(obstacles: &[Rect], floor: &Floor) -> Self {
        let fb = floor.bounds();
        let mut b = obstacles
            .iter()
            .fold(fb, |a, r| Rect { min: [a.min[0].min(r.min[0]), a.min[1].min(r.min[1])], max: [a.max[0].max(r.max[0]), a.max[1].max(r.max[1])] });
        if !(b.min[0].is_finite() && b.max[0].is_finite()) {
            b = Rect::new(0.0, 0.0, 1.0, 1.0);
        }
        let bucket_m = 1.0;
        let origin = [b.min[0] - 1.0, b.min[1] - 1.0];
        let nx = (((b.max[0] - origin[0]) / bucket_m).ceil() as usize + 2).max(1);
        let nz = (((b.max[1] - origin[1]) / bucket_m).ceil() as usize + 2).max(1);
        let mut buckets = vec![Vec::new(); nx * nz];
        for (k, r) in obstacles.iter().enumerate() {
            let (i0, j0) = Self::cell(origin, bucket_m, nx, nz, r.min);
            let (i1, j1) = Self::cell(origin, bucket_m, nx, nz, r.max);
            for j in j0..=j1 {
                for i in i0..=i1 {
                    buckets[j * nx + i].push(k as u32);
                }
            }
        }
        Self { rects: obstacles.to_vec(), origin, bucket_m, nx, nz, buckets, floor: floor.clone() }
    }

    #[must_use]
    pub fn from_scene(scene: &Scene) -> Self {
        Self::new(&scene.obstacles, &scene.floor)
    }

    fn cell(origin: [f32; 2], bucket: f32, nx: usize, nz: usize, p: [f32; 2]) -> (usize, usize) {
        let i = ((p[0] - origin[0]) / bucket).floor().clamp(0.0, (nx - 1) as f32) as usize;
        let j = ((p[1] - origin[1]) / bucket).floor().clamp(0.0, (nz - 1) as f32) as usize;
        (i, j)
    }

    /// Smallest distance from `p` to any obstacle within `radius + 1 bucket` (infinity if none).
    #[must_use]
    pub fn clearance(&self, p: [f32; 2], radius: f32) -> f32 {
        let (i0, j0) = Self::cell(self.origin, self.bucket_m, self.nx, self.nz, [p[0] - radius, p[1] - radius]);
        let (i1, j1) = Self::cell(self.origin, self.bucket_m, self.nx, self.nz, [p[0] + radius, p[1] + radius]);
        let mut best = f32::INFINITY;
        for j in j0..=j1 {
            for i in i0..=i1 {
                for &k in &self.buckets[j * self.nx + i] {
                    best = best.min(self.rects[k as usize].distance_to(p));
                }
            }
        }
        best
    }

    /// True when a disc of `radius` at `p` stands on the floor and overlaps no obstacle.
    #[must_use]
    pub fn disc_free(&self, p: [f32; 2], radius: f32) -> bool {
        p[0].is_finite() && p[1].is_finite() && self.floor.contains(p) && self.clearance(p, radius) >= radius
    }

    /// Moves a disc from `from` by `delta`; returns the last collision-free point along the
    /// straight segment (no sliding) and whether it was stopped early. The result is within 1 mm
    /// of contact. When `from` itself is not free, the agent stays.
    #[must_use]
    pub fn sweep(&self, from: [f32; 2], delta: [f32; 2], radius: f32) -> ([f32; 2], bool) {
        let at = |t: f32| [from[0] + delta[0] * t, from[1] + delta[1] * t];
        let len = delta[0].hypot(delta[1]);
        if len == 0.0 {
            return (from, false);
        }
        if !self.disc_free(from, radius) {
            return (from, true);
        }
        // The exact swept-disc test decides; bisection finds the last free point to 1 mm.
        if self.segment_free(from, at(1.0), radius) {
            return (at(1.0), false);
        }
        let (mut lo, mut hi) = (0.0f32, 1.0f32);
        while (hi - lo) * len > 1e-3 {
            let mid = 0.5 * (lo + hi);
            if self.segment_free(from, at(mid), radius) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        (at(lo), true)
    }

    #[must_use]
    pub fn rects(&self) -> &[Rect] {
        &self.rects
    }

    /// True when a disc of `radius` can slide along the straight segment a -> b: every point of
    /// it is on the floor (checked every 2.5 cm) and at least `radius` from every obstacle (exact).
    #[must_use]
    pub fn segment_free(&self, a: [f32; 2], b: [f32; 2], radius: f32) -> bool {
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let n = (len / 0.025).ceil().max(1.0) as usize;
        let samples_per_bucket = (len / (0.5 * self.bucket_m)).ceil().max(1.0) as usize;
        for s in 0..=n {
            let t = s as f32 / n as f32;
            if !self.floor.contains([a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t]) {
                return false;
            }
        }
        // Rectangles near the segment: the 3x3 buckets around samples every half bucket. A
        // rectangle listed twice is simply tested twice (cheaper than collecting and sorting).
        let mut last_bucket = usize::MAX;
        for s in 0..=samples_per_bucket {
            let t = s as f32 / samples_per_bucket as f32;
            let p = [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t];
            let (ci, cj) = Self::cell(self.origin, self.bucket_m, self.nx, self.nz, p);
            if cj * self.nx + ci == last_bucket {
                continue;
            }
            last_bucket = cj * self.nx + ci;
            for j in cj.saturating_sub(1)..=(cj + 1).min(self.nz - 1) {
                for i in ci.saturating_sub(1)..=(ci + 1).min(self.nx - 1) {
                    if self.buckets[j * self.nx + i].iter().any(|&k| segment_rect_distance(a, b, &self.rects[k as usize]) < radius) {
                        return false;
                    }
                }
            }
        }
        true
    }
}

fn point_segment_distance(p: [f32; 2], a: [f32; 2], b: [f32; 2]) -> f32 {
    let (dx, dz) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dz * dz;
    let t = if l2 > 0.0 { (((p[0] - a[0]) * dx + (p[1] - a[1]) * dz) / l2).clamp(0.0, 1.0) } else { 0.0 };
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dz)
}

/// Exact distance between a segment and a rectangle in the plane (0 when they intersect).
#[must_use]
pub fn segment_rect_distance(a: [f32; 2], b: [f32; 2], r: &Rect) -> f32 {
    // Liang-Barsky clip: does the segment enter the rectangle?
    let (dx, dz) = (b[0] - a[0], b[1] - a[1]);
    let (mut t0, mut t1) = (0.0f32, 1.0f32);
    let mut inside = true;
    for (p, q) in [(-dx, a[0] - r.min[0]), (dx, r.max[0] - a[0]), (-dz, a[1] - r.min[1]), (dz, r.max[1] - a[1])] {
        if p == 0.0 {
            if q < 0.0 {
                inside = false;
                break;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    if inside && t0 <= t1 {
        return 0.0;
    }
    let corners = [[r.min[0], r.min[1]], [r.max[0], r.min[1]], [r.max[0], r.max[1]], [r.min[0], r.max[1]]];
    let mut d = r.distance_to(a).min(r.distance_to(b));
    for c in corners {
        d = d.min(point_segment_distance(c, a, b));
    }
    d
}

/// Navigability grid over the floor plane. Cell (i, j) has its centre at
/// `origin + ((i + 0.5) cell_m, (j + 0.5) cell_m)` in (x, z).
#[derive(Clone, Debug, PartialEq)]
pub struct NavGrid {
    pub origin: [f32; 2],
    pub cell_m: f32,
    pub width: usize,
    pub height: usize,
    pub navigable: Vec<bool>,
    /// Connected component (8-connected) id per navigable cell; `u32::MAX` elsewhere.
    pub island: Vec<u32>,
    pub island_sizes: Vec<usize>,
    pub method: GeodesicMethod,
    /// The collider and radius the grid was built from; any-angle shortcuts that the cell test
    /// rejects are re-checked exactly against it.
    pub collider: Option<(Collider, f32)>,
}

/// How geodesic distance fields are computed on the grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum GeodesicMethod {
    /// Any-angle paths (Basic Theta*, 8-neighbour expansion with line-of-sight shortcuts).
    #[default]
    AnyAngle,
    /// Dijkstra over king + knight moves (16 neighbours); up to 2.7% longer than Euclidean in open space.
    Dijkstra16,
}

/// A distance field: geodesic metres from a set of sources to every cell (`f32::INFINITY` where
/// unreachable).
#[derive(Clone, Debug, PartialEq)]
pub struct DistanceField {
    pub distance_m: Vec<f32>,
}

#[derive(Copy, Clone, PartialEq)]
struct Node(f32, u32);
impl Eq for Node {}
impl PartialOrd for Node {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Node {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}

const NEIGHBOURS: [(i64, i64); 8] = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)];

impl NavGrid {
    /// Builds the grid for an agent of `radius_m` from a collider (cells of `cell_m`).
    #[must_use]
    pub fn build(collider: &Collider, radius_m: f32, cell_m: f32) -> Self {
        let b = collider.floor.bounds();
        let origin = [b.min[0], b.min[1]];
        let width = ((b.max[0] - b.min[0]) / cell_m).ceil().max(1.0) as usize;
        let height = ((b.max[1] - b.min[1]) / cell_m).ceil().max(1.0) as usize;
        let navigable: Vec<bool> = (0..width * height)
            .into_par_iter()
            .with_min_len(4096)
            .map(|k| {
                let (i, j) = (k % width, k / width);
                let p = [origin[0] + (i as f32 + 0.5) * cell_m, origin[1] + (j as f32 + 0.5) * cell_m];
                collider.disc_free(p, radius_m)
            })
            .collect();
        let mut g = Self {
            origin,
            cell_m,
            width,
            height,
            navigable,
            island: Vec::new(),
            island_sizes: Vec::new(),
            method: GeodesicMethod::default(),
            collider: Some((collider.clone(), radius_m)),
        };
        g.label_islands();
        g
    }

    fn label_islands(&mut self) {
        self.island = vec![u32::MAX; self.width * self.height];
        self.island_sizes.clear();
        let mut stack = Vec::new();
        for start in 0..self.navigable.len() {
            if !self.navigable[start] || self.island[start] != u32::MAX {
                continue;
            }
            let id = self.island_sizes.len() as u32;
            let mut size = 0;
            self.island[start] = id;
            stack.push(start);
            while let Some(k) = stack.pop() {
                size += 1;
                let (i, j) = ((k % self.width) as i64, (k / self.width) as i64);
                for (di, dj) in [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
                    if let Some(n) = self.index(i + di, j + dj)
                        && self.navigable[n]
                        && self.island[n] == u32::MAX
                    {
                        self.island[n] = id;
                        stack.push(n);
                    }
                }
            }
            self.island_sizes.push(size);
        }
    }

    /// The id of the largest island.
    #[must_use]
    pub fn largest_island(&self) -> Option<u32> {
        self.island_sizes.iter().enumerate().max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(&a.0))).map(|(i, _)| i as u32)
    }

    #[must_use]
    pub fn index(&self, i: i64, j: i64) -> Option<usize> {
        (i >= 0 && j >= 0 && (i as usize) < self.width && (j as usize) < self.height).then(|| j as usize * self.width + i as usize)
    }

    /// The cell containing a floor point (x, z).
    #[must_use]
    pub fn cell_of(&self, p: [f32; 2]) -> Option<usize> {
        self.index(((p[0] - self.origin[0]) / self.cell_m).floor() as i64, ((p[1] - self.origin[1]) / self.cell_m).floor() as i64)
    }

    /// The centre (x, z) of cell `k`.
    #[must_use]
    pub fn centre(&self, k: usize) -> [f32; 2] {
        [self.origin[0] + ((k % self.width) as f32 + 0.5) * self.cell_m, self.origin[1] + ((k / self.width) as f32 + 0.5) * self.cell_m]
    }

    #[must_use]
    pub fn is_navigable(&self, p: [f32; 2]) -> bool {
        self.cell_of(p).is_some_and(|k| self.navigable[k])
    }

    /// The navigable cell nearest to `p` within `max_m` (searching outward ring by ring).
    #[must_use]
    pub fn nearest_navigable(&self, p: [f32; 2], max_m: f32) -> Option<usize> {
        let ci = ((p[0] - self.origin[0]) / self.cell_m).floor() as i64;
        let cj = ((p[1] - self.origin[1]) / self.cell_m).floor() as i64;
        let max_r = (max_m / self.cell_m).ceil() as i64;
        let mut best: Option<(f32, usize)> = None;
        for r in 0..=max_r {
            for dj in -r..=r {
                for di in -r..=r {
                    if di.abs() != r && dj.abs() != r {
                        continue;
                    }
                    if let Some(k) = self.index(ci + di, cj + dj)
                        && self.navigable[k]
                    {
                        let c = self.centre(k);
                        let d = (c[0] - p[0]).hypot(c[1] - p[1]);
                        if d <= max_m && best.is_none_or(|(bd, bk)| d < bd || (d == bd && k < bk)) {
                            best = Some((d, k));
                        }
                    }
                }
            }
            if best.is_some() && (r as f32 - 1.0) * self.cell_m > best.map_or(0.0, |b| b.0) {
                break;
            }
        }
        best.map(|b| b.1)
    }

    /// Geodesic distances from the given sources (cell index, initial distance in metres).
    #[must_use]
    pub fn distance_field(&self, sources: &[(usize, f32)]) -> DistanceField {
        let labels = vec![0u32; sources.len()];
        self.distance_field_labelled(sources, &labels).0
    }

    /// As [`NavGrid::distance_field`], also returning per cell the label of the source it is
    /// nearest to (`u32::MAX` where unreachable).
    #[must_use]
    pub fn distance_field_labelled(&self, sources: &[(usize, f32)], labels: &[u32]) -> (DistanceField, Vec<u32>) {
        match self.method {
            GeodesicMethod::AnyAngle => self.any_angle_field(sources, labels),
            GeodesicMethod::Dijkstra16 => self.dijkstra16_field(sources, labels),
        }
    }

    /// True when the straight segment between the centres of cells `a` and `b` only passes
    /// through navigable cells (Amanatides-Woo traversal; passing exactly through a cell corner
    /// needs both cells beside it).
    #[must_use]
    pub fn line_of_sight(&self, a: usize, b: usize) -> bool {
        let w = self.width as i64;
        let (mut i, mut j) = ((a as i64) % w, (a as i64) / w);
        let (i1, j1) = ((b as i64) % w, (b as i64) / w);
        let (dx, dy) = ((i1 - i) as f64, (j1 - j) as f64);
        let (sx, sy) = (dx.signum() as i64, dy.signum() as i64);
        let t_dx = if dx == 0.0 { f64::INFINITY } else { 1.0 / dx.abs() };
        let t_dy = if dy == 0.0 { f64::INFINITY } else { 1.0 / dy.abs() };
        // From a cell centre the first boundary is half a cell away.
        let (mut tx, mut ty) = (0.5 * t_dx, 0.5 * t_dy);
        let nav = |i: i64, j: i64| self.index(i, j).is_some_and(|k| self.navigable[k]);
        loop {
            if !nav(i, j) {
                return false;
            }
            if i == i1 && j == j1 {
                return true;
            }
            if (tx - ty).abs() < 1e-9 {
                if !nav(i + sx, j) || !nav(i, j + sy) {
                    return false;
                }
                i += sx;
                j += sy;
                tx += t_dx;
                ty += t_dy;
            } else if tx < ty {
                i += sx;
                tx += t_dx;
            } else {
                j += sy;
                ty += t_dy;
            }
        }
    }

    /// Line of sight between two cell centres for the agent: the cell walk, or failing that the
    /// exact disc sweep against the obstacles.
    fn sees(&self, a: usize, b: usize) -> bool {
        self.line_of_sight(a, b) || self.collider.as_ref().is_some_and(|(c, r)| c.segment_free(self.centre(a), self.centre(b), *r))
    }

    /// Basic Theta* (Nash, Koenig et al. 2007) from many sources: any-angle paths; a cell's
    /// parent is the farthest point of its path it sees directly.
    fn any_angle_field(&self, sources: &[(usize, f32)], labels: &[u32]) -> (DistanceField, Vec<u32>) {
        let n = self.navigable.len();
        let mut g = vec![f32::INFINITY; n];
        let mut label = vec![u32::MAX; n];
        let mut parent = vec![u32::MAX; n];
        let mut closed = vec![false; n];
        let mut heap = BinaryHeap::new();
        for (&(k, d0), &l) in sources.iter().zip(labels) {
            if k < n && self.navigable[k] && (d0 < g[k] || (d0 == g[k] && l < label[k])) {
                g[k] = d0;
                label[k] = l;
                parent[k] = k as u32;
                heap.push(Node(d0, k as u32));
            }
        }
        let w = self.width as i64;
        let c = self.cell_m;
        let dist = |a: usize, b: usize| {
            let (ai, aj, bi, bj) = ((a as i64 % w) as f32, (a as i64 / w) as f32, (b as i64 % w) as f32, (b as i64 / w) as f32);
            c * (ai - bi).hypot(aj - bj)
        };
        let step_ok = |i: i64, j: i64, di: i64, dj: i64| {
            let free = |a: i64, b: i64| self.index(i + a, j + b).is_some_and(|m| self.navigable[m]);
            free(di, dj) && (di == 0 || dj == 0 || (free(di, 0) && free(0, dj)))
        };
        while let Some(Node(d, k)) = heap.pop() {
            let k = k as usize;
            if closed[k] || d > g[k] {
                continue;
            }
            let (i, j) = ((k as i64) % w, (k as i64) / w);
            closed[k] = true;
            let pk = parent[k] as usize;
            for (di, dj) in NEIGHBOURS {
                if !step_ok(i, j, di, dj) {
                    continue;
                }
                let Some(m) = self.index(i + di, j + dj) else { continue };
                if closed[m] {
                    continue;
                }
                // Basic Theta*: go straight from k's parent when it sees m, else via k.
                let via_parent = g[pk] + dist(pk, m);
                let (cand, par) = if via_parent < g[m] && (pk == k || self.sees(pk, m)) { (via_parent, pk) } else { (g[k] + dist(k, m), k) };
                if cand < g[m] {
                    g[m] = cand;
                    parent[m] = par as u32;
                    label[m] = label[k];
                    heap.push(Node(cand, m as u32));
                }
            }
        }
        (DistanceField { distance_m: g }, label)
    }

    fn dijkstra16_field(&self, sources: &[(usize, f32)], labels: &[u32]) -> (DistanceField, Vec<u32>) {
        let mut dist = vec![f32::INFINITY; self.navigable.len()];
        let mut label = vec![u32::MAX; self.navigable.len()];
        let mut heap = BinaryHeap::new();
        for (&(k, d0), &l) in sources.iter().zip(labels) {
            if k < dist.len() && self.navigable[k] && (d0 < dist[k] || (d0 == dist[k] && l < label[k])) {
                dist[k] = d0;
                label[k] = l;
                heap.push(Node(d0, k as u32));
            }
        }
        let c = self.cell_m;
        let diag = c * std::f32::consts::SQRT_2;
        let knight = c * 5f32.sqrt();
        let w = self.width as i64;
        while let Some(Node(d, k)) = heap.pop() {
            let k = k as usize;
            if d > dist[k] {
                continue;
            }
            let (i, j) = ((k as i64) % w, (k as i64) / w);
            let free = |di: i64, dj: i64| self.index(i + di, j + dj).is_some_and(|n| self.navigable[n]);
            let lk = label[k];
            let mut relax = |n: usize, cost: f32, heap: &mut BinaryHeap<Node>| {
                let nd = d + cost;
                if nd < dist[n] {
                    dist[n] = nd;
                    label[n] = lk;
                    heap.push(Node(nd, n as u32));
                }
            };
            for (di, dj) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
                if free(di, dj) {
                    relax(((j + dj) * w + i + di) as usize, c, &mut heap);
                }
            }
            for (di, dj) in [(1i64, 1i64), (1, -1), (-1, 1), (-1, -1)] {
                // No corner cutting: both side cells must be navigable.
                if free(di, dj) && free(di, 0) && free(0, dj) {
                    relax(((j + dj) * w + i + di) as usize, diag, &mut heap);
                }
            }
            for (di, dj) in [(2i64, 1i64), (2, -1), (-2, 1), (-2, -1), (1, 2), (-1, 2), (1, -2), (-1, -2)] {
                // A knight move passes through the two cells on its segment's sides.
                let (si, sj) = (di.signum(), dj.signum());
                let (a, b) = if di.abs() == 2 { ((si, 0), (si, sj)) } else { ((0, sj), (si, sj)) };
                if free(di, dj) && free(a.0, a.1) && free(b.0, b.1) {
                    relax(((j + dj) * w + i + di) as usize, knight, &mut heap);
                }
            }
        }
        (DistanceField { distance_m: dist }, label)
    }

    /// The navigable cells a continuous floor point attaches to, with the straight distance to
    /// each: cells whose centre is within 0.1 m and reachable in a straight line, or else the
    /// nearest navigable cell within 0.3 m.
    #[must_use]
    pub fn attach(&self, p: [f32; 2]) -> Vec<(usize, f32)> {
        let mut out = Vec::new();
        let ci = ((p[0] - self.origin[0]) / self.cell_m).floor() as i64;
        let cj = ((p[1] - self.origin[1]) / self.cell_m).floor() as i64;
        for dj in -2..=2 {
            for di in -2..=2 {
                if let Some(k) = self.index(ci + di, cj + dj)
                    && self.navigable[k]
                {
                    let c = self.centre(k);
                    let d = (c[0] - p[0]).hypot(c[1] - p[1]);
                    if d <= 0.1 && self.collider.as_ref().is_none_or(|(col, r)| col.segment_free(p, c, *r)) {
                        out.push((k, d));
                    }
                }
            }
        }
        if out.is_empty()
            && let Some(k) = self.nearest_navigable(p, 0.3)
        {
            let c = self.centre(k);
            out.push((k, (c[0] - p[0]).hypot(c[1] - p[1])));
        }
        out
    }

    /// Geodesic distance between two floor points; `None` when either is off the grid or they
    /// are not connected.
    #[must_use]
    pub fn geodesic_distance(&self, a: [f32; 2], b: [f32; 2]) -> Option<f32> {
        let src = self.attach(a);
        if src.is_empty() {
            return None;
        }
        let f = self.distance_field(&src);
        self.lookup(&f, b)
    }

    /// Distance at a continuous point from a field: the best attached cell's value plus the
    /// straight distance to it (`None` when unreachable or off the grid).
    #[must_use]
    pub fn lookup(&self, f: &DistanceField, p: [f32; 2]) -> Option<f32> {
        let d = self.attach(p).iter().map(|&(k, d)| f.distance_m[k] + d).fold(f32::INFINITY, f32::min);
        d.is_finite().then_some(d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn open(w: f32, h: f32) -> Collider {
        Collider::new(&[], &Floor::Rects(vec![Rect::new(0.0, 0.0, w, h)]))
    }

    #[test]
    fn sweep_stops_at_contact() {
        // Wall face at x = 2.0; disc radius 0.18 starting at x = 1.0 moving +x by 1.5 m must stop
        // with its centre at x = 1.82 (within 1 mm), z unchanged.
        let c = Collider::new(&[Rect::new(2.0, -5.0, 2.2, 5.0)], &Floor::Rects(vec![Rect::new(-5.0, -5.0, 5.0, 5.0)]));
        let (p, hit) = c.sweep([1.0, 0.3], [1.5, 0.0], 0.18);
        assert!(hit);
        assert!((p[0] - 1.82).abs() <= 1e-3 && p[0] <= 1.82, "{p:?}");
        assert_eq!(p[1], 0.3);
    }

    #[test]
    fn open_space_error_is_bounded() {
        let c = open(10.0, 10.0);
        let mut g = NavGrid::build(&c, 0.18, 0.05);
        g.method = GeodesicMethod::Dijkstra16;
        let a = [5.025, 5.025];
        let ka = g.cell_of(a).unwrap();
        let f = g.distance_field(&[(ka, 0.0)]);
        let mut worst = 0.0f32;
        for k in 0..f.distance_m.len() {
            let p = g.centre(k);
            let e = (p[0] - a[0]).hypot(p[1] - a[1]);
            if e > 1.0 && f.distance_m[k].is_finite() {
                worst = worst.max(f.distance_m[k] / e - 1.0);
            }
        }
        assert!(worst < 0.028 && worst > 0.01, "worst relative error {worst}");
    }
}
