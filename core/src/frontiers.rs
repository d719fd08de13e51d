//! Frontiers of the exploration map following L3MVN (REFERENCE section 3), refined into observed
//! free space by Chebyshev distance (paper 3.1.3), and clustered by the paper's watershed over
//! the distance field of the explored free map.
//!
//! Extraction ([`extract_frontiers`]), step for step as REFERENCE section 3 lists L3MVN's:
//! 1. dilate the obstacles with a 3 x 3 square;
//! 2. explored = the explored map (> 0.1 in L3MVN's float map; here the explored cells);
//! 3. close it with a 5 x 5 square (OpenCV's border rule: outside counts as unset for the
//!    dilation and as set for the erosion, so closing never eats in from the map edge);
//! 4. take the outline of its largest 8-connected region (`cv2.findContours(RETR_EXTERNAL)` +
//!    `drawContours(thickness=1)`): cells of the region with a 4-neighbour outside the grid or
//!    in the background that is 4-connected to the outside (L3MVN: holes do not count; gsnav by
//!    default also counts holes of at least `min_hole_area_m2`, as VLFM does). The largest
//!    region is the one with most cells (OpenCV ranks by contour polygon area; the two agree
//!    except for regions of nearly equal size);
//! 5. remove the dilated obstacle cells; 6. clear a 2-cell border;
//! 7. group the rest into 8-connected pieces and keep pieces of more than 4 cells whose FMM
//!    distance from the agent (the smallest over the piece's cells, marched through cells that
//!    are not dilated obstacles) lies in 0.5 .. 5 m. The march stops at 5 m (scikit-fmm's
//!    narrow band): it freezes cells in order of distance, so every distance up to 5 m is the
//!    full march's and the kept pieces are the same.
//!
//! Refinement: every kept frontier cell that is not observed free (traversable) moves to the
//! nearest traversable cell by Chebyshev distance (ties: smallest Euclidean distance, then
//! row-major order), searched up to `refine_radius_cells`; a cell with none is dropped.
//!
//! Clustering ([`cluster_frontiers`]): the exact EDT of the traversable map (distance to the
//! nearest non-traversable cell); seeds = traversable cells whose distance is at least
//! `seed_min_clearance_cells` and is the maximum of the `(2 k + 1)^2` window around them
//! (`k = seed_window_cells`, as `skimage.feature.peak_local_max(min_distance=k)` but keeping
//! plateaus), 8-connected seed cells forming one marker; marker watershed of `-EDT` restricted to
//! the traversable map (by [`watershed_ranked`]: skimage's rules, but markers of equal distance
//! pop in row-major order; on the bench map the regions equal skimage's cell for cell); frontier points grouped by the region they lie in; each group's centroid
//! is the cluster's position and the group's point nearest to it its representative frontier
//! (a point that lies in observed free space). Points in no region (a free pocket without a
//! seed) form one cluster per frontier piece.

use thiserror::Error;

use crate::edt::squared_distances_cells;
use crate::fmm::{FmmError, distance_from_sources_within};
use crate::grid::{Grid, GridError};
use crate::watershed::{Connectivity, WatershedError, watershed_ranked};

/// A cell as `(row, col)`.
pub type Cell = (usize, usize);

/// Parameters of frontier extraction and refinement (L3MVN / paper defaults).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FrontierConfig {
    /// Half-size of the square that dilates obstacles (L3MVN: 1, a 3 x 3 square).
    pub obstacle_dilation_half_cells: usize,
    /// Half-size of the closing square (L3MVN: 2, a 5 x 5 square).
    pub closing_half_cells: usize,
    /// Cleared border width (L3MVN: 2).
    pub border_cells: usize,
    /// Pieces need more than this many cells (L3MVN: 4).
    pub min_piece_cells: usize,
    /// Kept pieces lie this far from the agent by FMM distance (L3MVN: 0.5 .. 5 m).
    pub distance_range_m: (f64, f64),
    /// Chebyshev search radius of the refinement into observed free space (cells).
    pub refine_radius_cells: usize,
    /// The distance march treats cells within this Chebyshev radius of the agent as free: the
    /// agent stands there, even when the map's splats around a door frame, dilated, cover its
    /// cell (L3MVN opens the 3 x 3 square around the agent; 3 cells = 0.15 m, inside the
    /// agent's 0.18 m radius). Without it a blocked agent cell reaches no frontier at all.
    pub agent_clear_radius_cells: usize,
    /// Unexplored pockets enclosed by the explored region (holes of step 4) count as frontiers
    /// when they cover at least `min_hole_area_m2`. L3MVN's external contour ignores them
    /// (`false`), so a room seen only through its door, whose unseen corner is walled in by
    /// mapped floor and walls, keeps no frontier and its objects are never looked for; VLFM
    /// keeps such pockets (REFERENCE section 3).
    pub hole_frontiers: bool,
    /// Smallest pocket that counts with `hole_frontiers` (VLFM: 1.5 m^2).
    pub min_hole_area_m2: f64,
}

impl Default for FrontierConfig {
    fn default() -> Self {
        Self {
            obstacle_dilation_half_cells: 1,
            closing_half_cells: 2,
            border_cells: 2,
            min_piece_cells: 4,
            distance_range_m: (0.5, 5.0),
            refine_radius_cells: 5,
            agent_clear_radius_cells: 3,
            hole_frontiers: true,
            min_hole_area_m2: 1.5,
        }
    }
}

/// Parameters of frontier clustering.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClusterConfig {
    /// Seeds are maxima of the EDT over a window of `2 k + 1` cells (k = this; 10 = 0.5 m).
    pub seed_window_cells: usize,
    /// Seeds need at least this clearance (cells).
    pub seed_min_clearance_cells: f64,
}

impl Default for ClusterConfig {
    fn default() -> Self {
        Self { seed_window_cells: 10, seed_min_clearance_cells: 2.0 }
    }
}

#[derive(Debug, Error)]
pub enum FrontierError {
    #[error("frontier config field {field} is invalid: {why}")]
    Config { field: &'static str, why: String },
    #[error("agent cell ({row}, {col}) lies outside the {width} x {height} map")]
    AgentOutside { row: usize, col: usize, width: usize, height: usize },
    #[error(transparent)]
    Grid(#[from] GridError),
    #[error(transparent)]
    Fmm(#[from] FmmError),
    #[error(transparent)]
    Watershed(#[from] WatershedError),
}

/// Largest window, radius or border accepted in cells (far beyond any map's use; keeps the
/// arithmetic from overflowing).
pub const MAX_RADIUS_CELLS: usize = 4096;

impl FrontierConfig {
    pub fn validate(&self) -> Result<(), FrontierError> {
        for (field, v) in [
            ("obstacle_dilation_half_cells", self.obstacle_dilation_half_cells),
            ("closing_half_cells", self.closing_half_cells),
            ("border_cells", self.border_cells),
            ("refine_radius_cells", self.refine_radius_cells),
            ("agent_clear_radius_cells", self.agent_clear_radius_cells),
        ] {
            if v > MAX_RADIUS_CELLS {
                return Err(FrontierError::Config { field, why: format!("{v} exceeds {MAX_RADIUS_CELLS}") });
            }
        }
        let (lo, hi) = self.distance_range_m;
        if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo <= hi) {
            return Err(FrontierError::Config { field: "distance_range_m", why: format!("({lo}, {hi}) must be finite with 0 <= min <= max") });
        }
        if !(self.min_hole_area_m2.is_finite() && self.min_hole_area_m2 >= 0.0) {
            return Err(FrontierError::Config { field: "min_hole_area_m2", why: format!("{} must be finite and >= 0", self.min_hole_area_m2) });
        }
        if self.min_piece_cells > crate::exploration::MAX_MAP_CELLS {
            return Err(FrontierError::Config {
                field: "min_piece_cells",
                why: format!("{} exceeds a whole map's {} cells", self.min_piece_cells, crate::exploration::MAX_MAP_CELLS),
            });
        }
        Ok(())
    }
}

impl ClusterConfig {
    pub fn validate(&self) -> Result<(), FrontierError> {
        if self.seed_window_cells > MAX_RADIUS_CELLS {
            return Err(FrontierError::Config { field: "seed_window_cells", why: format!("{} exceeds {MAX_RADIUS_CELLS}", self.seed_window_cells) });
        }
        if !(self.seed_min_clearance_cells.is_finite() && self.seed_min_clearance_cells > 0.0) {
            return Err(FrontierError::Config {
                field: "seed_min_clearance_cells",
                why: format!("{} must be positive and finite", self.seed_min_clearance_cells),
            });
        }
        Ok(())
    }
}

/// One kept frontier piece.
#[derive(Debug, Clone, PartialEq)]
pub struct FrontierPiece {
    /// The piece's cells before refinement, row-major order.
    pub cells: Vec<Cell>,
    /// Its refined points (observed free cells), row-major order, without repeats.
    pub points: Vec<Cell>,
    /// Smallest FMM distance from the agent over its cells (metres).
    pub distance_m: f64,
}

/// What [`extract_frontiers`] found, with its intermediate grids for viewers.
#[derive(Debug, Clone, PartialEq)]
pub struct Frontiers {
    /// The outline of the largest closed explored region, obstacles and border removed (step 6).
    pub candidates: Grid<bool>,
    /// FMM distance from the agent in metres, marched up to the far end of
    /// `distance_range_m` (no piece farther is kept): `f64::INFINITY` where not reached or
    /// beyond that distance.
    pub agent_distance_m: Grid<f64>,
    pub pieces: Vec<FrontierPiece>,
    /// Every piece's refined points, row-major order, without repeats.
    pub points: Vec<Cell>,
}

/// Square dilation (`outside = false`) or erosion (`outside = true`) with a `(2 r + 1)^2`
/// square, separably.
fn square_filter(grid: &Grid<bool>, r: usize, erode: bool) -> Grid<bool> {
    if r == 0 {
        return grid.clone();
    }
    let (w, h) = (grid.width(), grid.height());
    let src = grid.as_slice();
    let pick = |a: bool, b: bool| if erode { a && b } else { a || b };
    let mut rows = vec![erode; w * h];
    for row in 0..h {
        for col in 0..w {
            let (lo, hi) = (col.saturating_sub(r), (col + r).min(w - 1));
            rows[row * w + col] = src[row * w + lo..=row * w + hi].iter().fold(erode, |acc, &v| pick(acc, v));
        }
    }
    let mut out = vec![erode; w * h];
    for row in 0..h {
        let (lo, hi) = (row.saturating_sub(r), (row + r).min(h - 1));
        for col in 0..w {
            out[row * w + col] = (lo..=hi).fold(erode, |acc, rr| pick(acc, rows[rr * w + col]));
        }
    }
    grid.with_cells(out)
}

const N8: [(isize, isize); 8] = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)];
const N4: [(isize, isize); 4] = [(-1, 0), (0, -1), (0, 1), (1, 0)];

fn neighbour(w: usize, h: usize, row: usize, col: usize, d: (isize, isize)) -> Option<usize> {
    let (r, c) = (row as isize + d.0, col as isize + d.1);
    (r >= 0 && c >= 0 && (r as usize) < h && (c as usize) < w).then(|| r as usize * w + c as usize)
}

/// 8-connected components of the set cells: per-cell label (0 = unset, 1.. in row-major order
/// of each component's first cell) and the components' cells (row-major within a component
/// after sorting).
fn components8(grid: &Grid<bool>) -> (Vec<u32>, Vec<Vec<usize>>) {
    let (w, h) = (grid.width(), grid.height());
    let set = grid.as_slice();
    let mut label = vec![0_u32; set.len()];
    let mut comps = Vec::new();
    let mut stack = Vec::new();
    for start in 0..set.len() {
        if !set[start] || label[start] != 0 {
            continue;
        }
        let id = comps.len() as u32 + 1;
        label[start] = id;
        stack.push(start);
        let mut cells = Vec::new();
        while let Some(k) = stack.pop() {
            cells.push(k);
            for d in N8 {
                if let Some(n) = neighbour(w, h, k / w, k % w, d)
                    && set[n]
                    && label[n] == 0
                {
                    label[n] = id;
                    stack.push(n);
                }
            }
        }
        cells.sort_unstable();
        comps.push(cells);
    }
    (label, comps)
}

/// Step 4: the outer outline of the largest 8-connected region of `closed`.
fn outline_of_largest(closed: &Grid<bool>, min_hole_cells: Option<usize>) -> Grid<bool> {
    let (w, h) = (closed.width(), closed.height());
    let (_, comps) = components8(closed);
    let mut out = closed.filled_like(false);
    let Some(largest) = comps.iter().enumerate().max_by(|a, b| a.1.len().cmp(&b.1.len()).then(b.0.cmp(&a.0))).map(|(_, c)| c) else {
        return out;
    };
    let mut region = vec![false; w * h];
    for &k in largest {
        region[k] = true;
    }
    // The background in 4-connected components: the ones touching the grid's edge are the
    // outside; the others are holes, which count as outside when large enough.
    let mut open = vec![false; w * h];
    let mut seen = vec![false; w * h];
    let mut stack: Vec<usize> = Vec::new();
    let mut members: Vec<usize> = Vec::new();
    for start in 0..w * h {
        if region[start] || seen[start] {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        members.clear();
        let mut touches_edge = false;
        while let Some(k) = stack.pop() {
            members.push(k);
            let (row, col) = (k / w, k % w);
            touches_edge |= row == 0 || row == h - 1 || col == 0 || col == w - 1;
            for d in N4 {
                if let Some(n) = neighbour(w, h, row, col, d)
                    && !region[n]
                    && !seen[n]
                {
                    seen[n] = true;
                    stack.push(n);
                }
            }
        }
        if touches_edge || min_hole_cells.is_some_and(|m| members.len() >= m) {
            for &k in &members {
                open[k] = true;
            }
        }
    }
    let cells = out.as_mut_slice();
    for &k in largest {
        let (row, col) = (k / w, k % w);
        cells[k] = N4.iter().any(|&d| neighbour(w, h, row, col, d).is_none_or(|n| open[n]));
    }
    out
}

/// The nearest `free` cell to `(row, col)` by Chebyshev distance, up to `radius` (see the
/// module docs for ties).
fn refine(free: &Grid<bool>, row: usize, col: usize, radius: usize) -> Option<Cell> {
    if free[(row, col)] {
        return Some((row, col));
    }
    let (w, h) = (free.width() as isize, free.height() as isize);
    for r in 1..=radius as isize {
        let mut best: Option<(isize, Cell)> = None;
        for dr in -r..=r {
            for dc in -r..=r {
                if dr.abs() != r && dc.abs() != r {
                    continue;
                }
                let (rr, cc) = (row as isize + dr, col as isize + dc);
                if rr < 0 || cc < 0 || rr >= h || cc >= w || !free[(rr as usize, cc as usize)] {
                    continue;
                }
                let d2 = dr * dr + dc * dc;
                if best.is_none_or(|(b, _)| d2 < b) {
                    best = Some((d2, (rr as usize, cc as usize)));
                }
            }
        }
        if let Some((_, cell)) = best {
            return Some(cell);
        }
    }
    None
}

/// L3MVN frontiers of an exploration map (see the module docs): `obstacles`, `explored`
/// (observed cells) and `traversable` (observed free cells) on one grid, the agent at cell
/// `agent`.
pub fn extract_frontiers(
    obstacles: &Grid<bool>,
    explored: &Grid<bool>,
    traversable: &Grid<bool>,
    agent: Cell,
    config: &FrontierConfig,
) -> Result<Frontiers, FrontierError> {
    config.validate()?;
    obstacles.check_same_shape(explored, "explored")?;
    obstacles.check_same_shape(traversable, "traversable")?;
    let (w, h) = (obstacles.width(), obstacles.height());
    if agent.0 >= h || agent.1 >= w {
        return Err(FrontierError::AgentOutside { row: agent.0, col: agent.1, width: w, height: h });
    }
    let dilated = square_filter(obstacles, config.obstacle_dilation_half_cells, false);
    let closed = square_filter(&square_filter(explored, config.closing_half_cells, false), config.closing_half_cells, true);
    let cell_m = obstacles.cell_size_m();
    let min_hole_cells = config.hole_frontiers.then(|| ((config.min_hole_area_m2 / (cell_m * cell_m)).ceil() as usize).max(1));
    let mut candidates = outline_of_largest(&closed, min_hole_cells);
    let b = config.border_cells;
    for (k, c) in candidates.as_mut_slice().iter_mut().enumerate() {
        let (row, col) = (k / w, k % w);
        if dilated.as_slice()[k] || row < b || col < b || row + b >= h || col + b >= w {
            *c = false;
        }
    }
    let mut sources = obstacles.filled_like(false);
    sources[agent] = true;
    let mut passable = dilated.map(|&o| !o);
    passable.fill_square(agent, config.agent_clear_radius_cells, true);
    let agent_distance_m = distance_from_sources_within(&passable, &sources, config.distance_range_m.1)?;
    let (_, comps) = components8(&candidates);
    let mut taken = obstacles.filled_like(false);
    let mut pieces = Vec::new();
    let mut points = Vec::new();
    for comp in comps {
        if comp.len() <= config.min_piece_cells {
            continue;
        }
        let distance_m = comp.iter().map(|&k| agent_distance_m.as_slice()[k]).fold(f64::INFINITY, f64::min);
        if !(distance_m >= config.distance_range_m.0 && distance_m <= config.distance_range_m.1) {
            continue;
        }
        let cells: Vec<Cell> = comp.iter().map(|&k| (k / w, k % w)).collect();
        let mut piece_points: Vec<Cell> = cells.iter().filter_map(|&(r, c)| refine(traversable, r, c, config.refine_radius_cells)).collect();
        piece_points.sort_unstable();
        piece_points.dedup();
        for &p in &piece_points {
            if !taken[p] {
                taken[p] = true;
                points.push(p);
            }
        }
        pieces.push(FrontierPiece { cells, points: piece_points, distance_m });
    }
    points.sort_unstable();
    Ok(Frontiers { candidates, agent_distance_m, pieces, points })
}

/// One cluster of frontier points.
#[derive(Debug, Clone, PartialEq)]
pub struct FrontierCluster {
    /// Watershed region label (> 0), or `-(piece index + 1)` for points in no region.
    pub label: i32,
    /// Its frontier points, row-major order.
    pub points: Vec<Cell>,
    /// Mean `(row, col)` of the points, in (fractional) cell indices.
    pub centroid_cell: [f64; 2],
    /// The point nearest to the centroid: the representative frontier.
    pub representative: Cell,
}

/// The clustering and its intermediate grids.
#[derive(Debug, Clone, PartialEq)]
pub struct FrontierClustering {
    /// EDT of the traversable map, in cells.
    pub distance_cells: Grid<f64>,
    /// Seed markers (0: none).
    pub seeds: Grid<i32>,
    /// Watershed regions (0: outside the traversable map or not reached).
    pub regions: Grid<i32>,
    /// Clusters ordered by label (regions first, then unlabelled pieces).
    pub clusters: Vec<FrontierCluster>,
}

/// Buffers of [`WindowMaxScratch::window_max`], kept between calls.
#[derive(Default)]
struct WindowMaxScratch {
    prefix: Vec<u32>,
    suffix: Vec<u32>,
}

impl WindowMaxScratch {
    /// `out[i]` = the maximum of `src[i - k ..= i + k]` (clipped to the slice), by van Herk and
    /// Gil-Werman's block prefix/suffix maxima: three comparisons a value whatever `k` is. The
    /// slice is padded with `k` zeros (the smallest value) on each side, cut into blocks of
    /// `2 k + 1`; a window then spans the tail of one block and the head of the next.
    fn window_max(&mut self, src: &[u32], k: usize, out: &mut [u32]) {
        let (n, m) = (src.len(), 2 * k + 1);
        let len = n + 2 * k;
        let at = |p: usize| if p >= k && p - k < n { src[p - k] } else { 0 };
        self.prefix.clear();
        self.prefix.resize(len, 0);
        self.suffix.clear();
        self.suffix.resize(len, 0);
        // Block by block (no division per cell): prefix maxima forward, suffix maxima backward.
        for start in (0..len).step_by(m) {
            let end = (start + m).min(len);
            let mut run = 0;
            for p in start..end {
                run = run.max(at(p));
                self.prefix[p] = run;
            }
            run = 0;
            for p in (start..end).rev() {
                run = run.max(at(p));
                self.suffix[p] = run;
            }
        }
        for (i, o) in out.iter_mut().enumerate().take(n) {
            *o = self.suffix[i].max(self.prefix[i + 2 * k]);
        }
    }

    /// [`Self::window_max`] down every column of the row-major `w`-wide `src` at once: the
    /// same blocks, over whole rows, so the inner loops run along memory.
    fn window_max_columns(&mut self, src: &[u32], w: usize, k: usize, out: &mut [u32]) {
        let (h, m) = (src.len() / w.max(1), 2 * k + 1);
        let len = h + 2 * k;
        let zeros = vec![0_u32; w];
        let row = |p: usize| if p >= k && p - k < h { &src[(p - k) * w..(p - k + 1) * w] } else { &zeros[..] };
        self.prefix.clear();
        self.prefix.resize(len * w, 0);
        self.suffix.clear();
        self.suffix.resize(len * w, 0);
        for start in (0..len).step_by(m) {
            let end = (start + m).min(len);
            self.prefix[start * w..(start + 1) * w].copy_from_slice(row(start));
            for p in start + 1..end {
                let (done, next) = self.prefix.split_at_mut(p * w);
                for ((o, &prev), &v) in next[..w].iter_mut().zip(&done[(p - 1) * w..]).zip(row(p)) {
                    *o = prev.max(v);
                }
            }
            self.suffix[(end - 1) * w..end * w].copy_from_slice(row(end - 1));
            for p in (start..end - 1).rev() {
                let (upto, after) = self.suffix.split_at_mut((p + 1) * w);
                for ((o, &prev), &v) in upto[p * w..].iter_mut().zip(&after[..w]).zip(row(p)) {
                    *o = prev.max(v);
                }
            }
        }
        for (i, dst) in out.chunks_exact_mut(w).enumerate().take(h) {
            let (suffix, prefix) = (&self.suffix[i * w..(i + 1) * w], &self.prefix[(i + 2 * k) * w..(i + 2 * k + 1) * w]);
            for ((o, &s), &p) in dst.iter_mut().zip(suffix).zip(prefix) {
                *o = s.max(p);
            }
        }
    }
}

/// Local maxima of the EDT as seed markers (see the module docs), from the squared EDT
/// (`sqrt` is increasing, so maxima of squared distances are maxima of distances).
fn seed_markers(squared: &Grid<u32>, free: &Grid<bool>, config: &ClusterConfig) -> Grid<i32> {
    let (w, h) = (squared.width(), squared.height());
    let d2 = squared.as_slice();
    let k = config.seed_window_cells;
    // Separable window maximum: along each row, then down the columns of the row maxima.
    let mut row_max = vec![0; w * h];
    let mut scratch = WindowMaxScratch::default();
    for (src, dst) in d2.chunks_exact(w).zip(row_max.chunks_exact_mut(w)) {
        scratch.window_max(src, k, dst);
    }
    let mut window_max = vec![0; w * h];
    scratch.window_max_columns(&row_max, w, k, &mut window_max);
    let clear = |d2: u32| f64::from(d2).sqrt() >= config.seed_min_clearance_cells;
    let is_seed = free.with_cells((0..w * h).map(|i| free.as_slice()[i] && d2[i] >= window_max[i] && clear(d2[i])).collect());
    let (label, _) = components8(&is_seed);
    free.with_cells(label.into_iter().map(|l| l as i32).collect())
}

/// Seed markers and watershed regions of `traversable` (the whole grid, here the window), and
/// `distance(squared)` called once with the squared EDT (`None`: no non-traversable cell, every
/// distance infinite) before the watershed reuses its buffer. The watershed of `-EDT` runs on
/// ranks of the squared distances (the largest first), which order the same way.
fn seeds_regions(traversable: &Grid<bool>, config: &ClusterConfig, distance: impl FnOnce(Option<&Grid<u32>>)) -> Result<(Grid<i32>, Grid<i32>), FrontierError> {
    let Some(mut squared) = squared_distances_cells(traversable) else {
        // Every (infinite) distance is at least the clearance and its window's maximum: every
        // cell is a seed of one marker, and the watershed image is constant.
        distance(None);
        let seeds = traversable.with_cells(components8(traversable).0.into_iter().map(|l| l as i32).collect());
        let regions = watershed_ranked(&traversable.filled_like(0), &seeds, Some(traversable), Connectivity::Four)?;
        return Ok((seeds, regions));
    };
    let seeds = seed_markers(&squared, traversable, config);
    distance(Some(&squared));
    let max_d2 = squared.as_slice().iter().copied().max().unwrap_or(0);
    for d2 in squared.as_mut_slice() {
        *d2 = max_d2 - *d2;
    }
    let regions = watershed_ranked(&squared, &seeds, Some(traversable), Connectivity::Four)?;
    Ok((seeds, regions))
}

/// The mean `(row, col)` of `points` and the point nearest to it (the first of equals): how a
/// cluster, or a piece offered without clustering, is represented. `None` for no points.
#[must_use]
pub fn representative_point(points: &[Cell]) -> Option<([f64; 2], Cell)> {
    let n = points.len() as f64;
    let centroid_cell = [points.iter().map(|p| p.0 as f64).sum::<f64>() / n, points.iter().map(|p| p.1 as f64).sum::<f64>() / n];
    let d2 = |p: &Cell| (p.0 as f64 - centroid_cell[0]).powi(2) + (p.1 as f64 - centroid_cell[1]).powi(2);
    let representative = *points.iter().min_by(|a, b| d2(a).total_cmp(&d2(b)))?;
    Some((centroid_cell, representative))
}

/// Clusters frontier `pieces` (from [`extract_frontiers`]) over the `traversable` map.
///
/// The work runs on the window around the traversable cells grown by one cell, which gives
/// the same grids as the whole map (a test checks it): outside the window every cell is
/// non-traversable, so its EDT is 0, it holds no seed and the watershed's mask excludes it; a
/// traversable cell's nearest non-traversable cell outside the window is never nearer than the
/// window's border ring (clamping a point toward a box that holds the cell shortens both
/// coordinate differences); and the watershed pushes markers and neighbours in the same
/// row-major order, so ties break alike.
pub fn cluster_frontiers(traversable: &Grid<bool>, pieces: &[FrontierPiece], config: &ClusterConfig) -> Result<FrontierClustering, FrontierError> {
    config.validate()?;
    let mut distance_cells = traversable.filled_like(0.0);
    let (seeds, regions) = match traversable.window_where(|&t| t, 1) {
        Some(window) => {
            let (seeds, regions) = seeds_regions(&traversable.crop(&window), config, |squared| {
                let full_width = distance_cells.width();
                let out = distance_cells.as_mut_slice();
                for r in 0..window.height {
                    let start = (window.row0 + r) * full_width + window.col0;
                    let row = &mut out[start..start + window.width];
                    match squared {
                        Some(squared) => {
                            for (o, &d2) in row.iter_mut().zip(&squared.as_slice()[r * window.width..(r + 1) * window.width]) {
                                *o = f64::from(d2).sqrt();
                            }
                        }
                        None => row.fill(f64::INFINITY),
                    }
                }
            })?;
            (seeds.uncrop(traversable, &window, 0), regions.uncrop(traversable, &window, 0))
        }
        None => (traversable.filled_like(0), traversable.filled_like(0)),
    };
    let mut groups: std::collections::BTreeMap<i32, Vec<Cell>> = std::collections::BTreeMap::new();
    for (index, piece) in pieces.iter().enumerate() {
        for &p in &piece.points {
            let label = regions.get(p.0, p.1).copied().unwrap_or(0);
            let key = if label > 0 { label } else { -(index as i32 + 1) };
            groups.entry(key).or_default().push(p);
        }
    }
    let mut clusters: Vec<FrontierCluster> = groups
        .into_iter()
        .filter_map(|(label, mut points)| {
            points.sort_unstable();
            points.dedup();
            let (centroid_cell, representative) = representative_point(&points)?;
            Some(FrontierCluster { label, points, centroid_cell, representative })
        })
        .collect();
    clusters.sort_by_key(|c| (c.label < 0, c.label.abs()));
    Ok(FrontierClustering { distance_cells, seeds, regions, clusters })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// EDT (cells), seed markers and watershed regions.
    type ClusterGrids = (Grid<f64>, Grid<i32>, Grid<i32>);

    /// Free rectangles (rooms) on a `w` x `h` grid, from a seeded LCG; some touch the grid's
    /// edge; seed 0's grid is free everywhere.
    fn rooms(seed: u64, w: usize, h: usize) -> Grid<bool> {
        let mut state = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        let mut next = |n: usize| {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            ((state >> 33) as usize) % n
        };
        let mut grid = Grid::new(w, h, 0.05, seed == 0).unwrap();
        for _ in 0..=next(6) {
            let (rw, rh) = (3 + next(w / 2), 3 + next(h / 2));
            let (r0, c0) = (next(h - rh.min(h - 1)), next(w - rw.min(w - 1)));
            for row in r0..(r0 + rh).min(h) {
                for col in c0..(c0 + rw).min(w) {
                    grid[(row, col)] = true;
                }
            }
        }
        grid
    }

    /// The clustering grids computed the direct way, on the whole map, in floats: the EDT
    /// (checked against scipy in `edt_reference.rs`), the `(2 k + 1)^2` window maximum by
    /// brute force, 8-connected seeds; then the watershed of `-EDT`, by skimage's rules
    /// (`skimage_order`: [`watershed`], checked against scikit-image in
    /// `watershed_reference.rs`) or by [`watershed_ranked`]'s row-major order for tied markers
    /// on ranks of the float distances.
    fn direct_grids(traversable: &Grid<bool>, config: &ClusterConfig, skimage_order: bool) -> ClusterGrids {
        let (w, h) = (traversable.width(), traversable.height());
        let d = crate::edt::distance_transform_cells(traversable);
        let k = config.seed_window_cells as isize;
        let is_seed = traversable.with_cells(
            (0..w * h)
                .map(|i| {
                    let (row, col) = (i / w, i % w);
                    let mut max = f64::NEG_INFINITY;
                    for r in row as isize - k..=row as isize + k {
                        for c in col as isize - k..=col as isize + k {
                            if r >= 0 && c >= 0 && (r as usize) < h && (c as usize) < w {
                                max = max.max(d[(r as usize, c as usize)]);
                            }
                        }
                    }
                    traversable.as_slice()[i] && d.as_slice()[i] >= config.seed_min_clearance_cells && d.as_slice()[i] >= max
                })
                .collect(),
        );
        let seeds = traversable.with_cells(components8(&is_seed).0.into_iter().map(|l| l as i32).collect());
        let finite_max = (w + h) as f64;
        let image = d.map(|&v| -v.min(finite_max));
        let regions = if skimage_order {
            crate::watershed::watershed(&image, &seeds, Some(traversable), Connectivity::Four).unwrap()
        } else {
            let mut levels: Vec<f64> = image.as_slice().to_vec();
            levels.sort_by(f64::total_cmp);
            levels.dedup();
            let rank = image.map(|v| levels.partition_point(|l| l < v) as u32);
            watershed_ranked(&rank, &seeds, Some(traversable), Connectivity::Four).unwrap()
        };
        (d, seeds, regions)
    }

    #[test]
    fn the_clustering_grids_equal_the_direct_float_computation() {
        // cluster_frontiers crops to the traversable window, finds seeds from squared integer
        // distances and floods their ranks: none of it may change a cell. Where no markers of
        // two labels tie, the regions are skimage's too.
        let (mut cropped_somewhere, mut with_regions, mut tied_markers) = (false, 0, 0);
        for seed in 0..40 {
            let (w, h) = (37 + (seed as usize * 7) % 50, 29 + (seed as usize * 11) % 60);
            let traversable = rooms(seed, w, h);
            let config = ClusterConfig { seed_window_cells: 1 + seed as usize % 6, seed_min_clearance_cells: 1.0 + (seed % 3) as f64 };
            let (distance, seeds, regions) = direct_grids(&traversable, &config, false);
            let clustering = cluster_frontiers(&traversable, &[], &config).unwrap();
            assert!(clustering.seeds == seeds, "seed {seed}: seeds differ");
            assert!(clustering.regions == regions, "seed {seed}: regions differ");
            let finite = |g: &Grid<f64>| g.map(|d| if d.is_finite() { *d } else { -1.0 });
            assert_eq!(finite(&clustering.distance_cells), finite(&distance), "seed {seed}");
            let window = traversable.window_where(|&t| t, 1).unwrap();
            cropped_somewhere |= window.width < w && window.height < h;
            with_regions += usize::from(regions.as_slice().iter().any(|&l| l > 0));
            // Markers of different labels at one distance: ties the queue order decides.
            let mut labels_at: std::collections::BTreeMap<u64, std::collections::BTreeSet<i32>> = std::collections::BTreeMap::new();
            for (i, &l) in seeds.as_slice().iter().enumerate() {
                if l > 0 && distance.as_slice()[i].is_finite() {
                    labels_at.entry(distance.as_slice()[i].to_bits()).or_default().insert(l);
                }
            }
            if labels_at.values().any(|l| l.len() > 1) {
                tied_markers += 1;
            } else {
                assert!(direct_grids(&traversable, &config, true).2 == regions, "seed {seed}: untied markers, yet not skimage's regions");
            }
        }
        assert!(cropped_somewhere);
        assert!(with_regions >= 30, "only {with_regions} of 40 maps have watershed regions: the cases test little");
        assert!(tied_markers >= 5, "only {tied_markers} maps with tied markers of different labels");
    }

    #[test]
    fn the_block_window_maximum_equals_the_direct_one() {
        let mut scratch = WindowMaxScratch::default();
        let mut state = 7_u64;
        let mut next = move || {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            ((state >> 40) % 17) as u32
        };
        for n in [1, 2, 5, 13, 40] {
            let src: Vec<u32> = (0..n).map(|_| next()).collect();
            for k in [0, 1, 2, 6, 50] {
                let mut out = vec![0; n];
                scratch.window_max(&src, k, &mut out);
                let direct: Vec<u32> = (0..n).map(|i| src[i.saturating_sub(k)..=(i + k).min(n - 1)].iter().copied().max().unwrap()).collect();
                assert_eq!(out, direct, "n {n} k {k}");
            }
        }
        for (w, h) in [(1, 1), (3, 1), (1, 7), (5, 9), (11, 4)] {
            let src: Vec<u32> = (0..w * h).map(|_| next()).collect();
            for k in [0, 1, 3, 20] {
                let mut out = vec![0; w * h];
                scratch.window_max_columns(&src, w, k, &mut out);
                let direct: Vec<u32> = (0..w * h)
                    .map(|i| (i / w).saturating_sub(k)..=(i / w + k).min(h - 1))
                    .zip(0..)
                    .map(|(rows, i)| rows.map(|r| src[r * w + i % w]).max().unwrap())
                    .collect();
                assert_eq!(out, direct, "{w}x{h} k {k}");
            }
        }
    }

    #[test]
    fn a_map_without_traversable_cells_clusters_every_piece_alone() {
        let traversable = Grid::new(20, 10, 0.05, false).unwrap();
        let pieces = [
            FrontierPiece { cells: vec![(2, 2)], points: vec![(2, 2), (2, 3)], distance_m: 1.0 },
            FrontierPiece { cells: vec![(5, 5)], points: vec![(5, 5)], distance_m: 2.0 },
        ];
        let clustering = cluster_frontiers(&traversable, &pieces, &ClusterConfig::default()).unwrap();
        assert_eq!(clustering.clusters.iter().map(|c| c.label).collect::<Vec<_>>(), vec![-1, -2]);
        assert!(clustering.regions.as_slice().iter().all(|&l| l == 0));
    }
}
