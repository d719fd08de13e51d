//! The exploration map (paper appendix B): a top-down opacity render of the Gaussian map with
//! floor and ceiling removed by height relative to the agent, split into obstacles, traversable
//! floor and unknown cells.
//!
//! Frame: the world is Y up. The map is a [`Grid`] whose columns grow with world `x` and rows
//! with world `z`, so grid `(x, y)` in metres is world `(x, z)` and the grid drawn as an image
//! (row 0 at the top) is the scene seen from above, not mirrored. Turning left (counterclockwise
//! seen from above) therefore *decreases* the grid angle `atan2(d_row, d_col)`; see
//! [`heading_in_map_rad`].
//!
//! Two top-down orthographic renders at one pixel per cell (`OrthographicCamera::top_down`
//! draws only Gaussians whose mean height lies in its band):
//! - floor band: heights in `floor_band_m` relative to the agent's feet; its opacity says where
//!   floor has been observed;
//! - obstacle band: heights in `obstacle_band_m` relative to the feet (above the floor, below
//!   the ceiling); its opacity says where something stands.
//!
//! Reading of appendix B (REFERENCE section 1): the paper's sentence "regions with opacity
//! values below tau are regarded as obstacles" reads inverted once floor and ceiling are gone,
//! since high top-down opacity is where things stand. gsnav's default
//! ([`ObstacleRule::OpacityAtLeastTau`]): obstacle = obstacle-band opacity >= tau;
//! traversable = floor-band opacity >= tau and not obstacle; unknown otherwise. The literal
//! reading is [`ObstacleRule::LiteralBelowTau`] (obstacle = obstacle-band opacity < tau).

use gsnav_renderer::camera::{CameraError, OrthographicCamera};
use gsnav_renderer::raster::{RenderError, RenderOptions, render};
use gsnav_renderer::{Camera, GaussianSet};
use nalgebra::{Point3, Unit, Vector3};
use thiserror::Error;

use crate::grid::{Grid, GridError};

/// How the obstacle-band opacity becomes obstacles (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObstacleRule {
    /// gsnav's reading: obstacle where the obstacle-band opacity is >= tau.
    #[default]
    OpacityAtLeastTau,
    /// The paper's sentence taken literally: obstacle where the obstacle-band opacity is < tau.
    LiteralBelowTau,
}

/// Parameters of the exploration map. Heights are metres relative to the agent's feet.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExplorationConfig {
    /// Map cell size (paper / L3MVN: 5 cm).
    pub cell_size_m: f64,
    /// Opacity threshold tau (paper: 0.3).
    pub opacity_threshold: f32,
    /// Gaussians with mean height in this band are floor (default: -0.15 .. 0.10 m).
    pub floor_band_m: (f32, f32),
    /// Gaussians with mean height in this band are obstacles; above it is ceiling, which is
    /// dropped (default: 0.10 .. 1.50 m; the agent is 0.88 m tall).
    pub obstacle_band_m: (f32, f32),
    pub obstacle_rule: ObstacleRule,
}

impl Default for ExplorationConfig {
    fn default() -> Self {
        Self { cell_size_m: 0.05, opacity_threshold: 0.3, floor_band_m: (-0.15, 0.10), obstacle_band_m: (0.10, 1.50), obstacle_rule: ObstacleRule::default() }
    }
}

#[derive(Debug, Error)]
pub enum ExplorationError {
    #[error("exploration config field {field} is invalid: {why}")]
    Config { field: &'static str, why: String },
    #[error("map extent is invalid: {0}")]
    Extent(String),
    #[error("agent feet height must be finite, got {0} m")]
    AgentHeight(f32),
    #[error(transparent)]
    Camera(#[from] CameraError),
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error(transparent)]
    Grid(#[from] GridError),
}

impl ExplorationConfig {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ExplorationError> {
        let bad = |field: &'static str, why: String| Err(ExplorationError::Config { field, why });
        if !(self.cell_size_m > 0.0 && self.cell_size_m.is_finite()) {
            return bad("cell_size_m", format!("{} must be positive and finite", self.cell_size_m));
        }
        if !(self.opacity_threshold > 0.0 && self.opacity_threshold < 1.0) {
            return bad("opacity_threshold", format!("{} must lie in (0, 1)", self.opacity_threshold));
        }
        for (field, (lo, hi)) in [("floor_band_m", self.floor_band_m), ("obstacle_band_m", self.obstacle_band_m)] {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return bad(field, format!("({lo}, {hi}) must be finite with min < max"));
            }
        }
        if self.obstacle_band_m.0 < self.floor_band_m.1 {
            return bad("obstacle_band_m", format!("starts at {} m, inside the floor band ending at {} m", self.obstacle_band_m.0, self.floor_band_m.1));
        }
        Ok(())
    }
}

/// Largest map accepted, in cells (2^26 = 8192 x 8192: about 410 m on a side at 5 cm).
pub const MAX_MAP_CELLS: usize = 1 << 26;

/// Where the map lies: world `(x, z)` of the outer corner of cell `(0, 0)` and its size in
/// cells (the cell size comes from [`ExplorationConfig::cell_size_m`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MapExtent {
    pub origin_xz_m: [f64; 2],
    pub width_cells: usize,
    pub height_cells: usize,
}

impl MapExtent {
    /// A square map of `size_m` on a side centred on world `(x, z)` = `centre_xz_m`.
    #[must_use]
    pub fn centred(centre_xz_m: [f64; 2], size_m: f64, cell_size_m: f64) -> Self {
        let cells = (size_m / cell_size_m).round().max(1.0) as usize;
        let half = cells as f64 * cell_size_m / 2.0;
        Self { origin_xz_m: [centre_xz_m[0] - half, centre_xz_m[1] - half], width_cells: cells, height_cells: cells }
    }

    /// World (x, z) of the centre of cell (`row`, `col`) on a map of `cell_size_m` cells (the
    /// same value as the exploration map's `Grid::cell_centre_m`).
    #[must_use]
    pub fn cell_centre_m(&self, cell_size_m: f64, (row, col): (usize, usize)) -> [f64; 2] {
        [self.origin_xz_m[0] + (col as f64 + 0.5) * cell_size_m, self.origin_xz_m[1] + (row as f64 + 0.5) * cell_size_m]
    }
}

/// Which of the three classes a cell is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CellClass {
    Unknown,
    Traversable,
    Obstacle,
}

/// The exploration map and the renders it came from, all on the same grid.
#[derive(Debug, Clone, PartialEq)]
pub struct ExplorationMap {
    /// Top-down opacity of the floor band.
    pub floor_opacity: Grid<f32>,
    /// Top-down opacity of the obstacle band (floor and ceiling removed).
    pub obstacle_opacity: Grid<f32>,
    pub obstacles: Grid<bool>,
    /// Observed floor that is not an obstacle.
    pub traversable: Grid<bool>,
}

impl ExplorationMap {
    /// Whether `cell` is unknown: neither obstacle nor observed floor.
    #[must_use]
    pub fn is_unknown(&self, cell: (usize, usize)) -> bool {
        !self.obstacles[cell] && !self.traversable[cell]
    }

    /// Whether an unknown cell lies within Chebyshev distance `radius` of `cell` (clipped to
    /// the map).
    #[must_use]
    pub fn unknown_within(&self, cell: (usize, usize), radius: usize) -> bool {
        let (w, h) = (self.obstacles.width(), self.obstacles.height());
        (cell.0.saturating_sub(radius)..=(cell.0 + radius).min(h - 1))
            .any(|r| (cell.1.saturating_sub(radius)..=(cell.1 + radius).min(w - 1)).any(|c| self.is_unknown((r, c))))
    }

    /// Observed cells: obstacle or traversable.
    #[must_use]
    pub fn explored(&self) -> Grid<bool> {
        let cells = self.obstacles.as_slice().iter().zip(self.traversable.as_slice()).map(|(&o, &t)| o || t).collect();
        self.obstacles.with_cells(cells)
    }

    /// Per-cell class, for viewers.
    #[must_use]
    pub fn classes(&self) -> Grid<CellClass> {
        let cells = self
            .obstacles
            .as_slice()
            .iter()
            .zip(self.traversable.as_slice())
            .map(|(&o, &t)| {
                if o {
                    CellClass::Obstacle
                } else if t {
                    CellClass::Traversable
                } else {
                    CellClass::Unknown
                }
            })
            .collect();
        self.obstacles.with_cells(cells)
    }
}

/// Unexplored area next to `cells` (a frontier's points), in m^2: the unknown cells (neither
/// obstacle nor traversable) within Chebyshev distance `seed_radius_cells` of any of `cells`, and
/// every unknown cell 4-connected to them through unknown cells, counted within `radius_m`
/// (Euclidean) of any of `cells` (the union of the discs; each cell counted once). A frontier
/// cell refined into free space lies within the refinement radius of the unknown it borders, so
/// this is how much a visit to the frontier can reveal nearby; 0 for a radius under one cell or
/// no cells. With one cell it is the area beside that point; with a cluster's points, the area
/// the cluster borders as a whole.
#[must_use]
pub fn unexplored_area_m2(map: &ExplorationMap, cells: &[(usize, usize)], seed_radius_cells: usize, radius_m: f64) -> f64 {
    let cell_m = map.obstacles.cell_size_m();
    let r = if radius_m.is_finite() && radius_m > 0.0 { (radius_m / cell_m).floor().min(MAX_AREA_RADIUS_CELLS) as isize } else { 0 };
    let (Some(row_min), Some(row_max), Some(col_min), Some(col_max)) =
        (cells.iter().map(|c| c.0).min(), cells.iter().map(|c| c.0).max(), cells.iter().map(|c| c.1).min(), cells.iter().map(|c| c.1).max())
    else {
        return 0.0;
    };
    if r <= 0 {
        return 0.0;
    }
    let (h, w) = (map.obstacles.height() as isize, map.obstacles.width() as isize);
    // The box holding every disc, clipped to the map (cells off the map are never unknown).
    let (top, left) = ((row_min as isize - r).max(0), (col_min as isize - r).max(0));
    let (bottom, right) = ((row_max as isize + r).min(h - 1), (col_max as isize + r).min(w - 1));
    if top > bottom || left > right {
        return 0.0;
    }
    let box_w = (right - left + 1) as usize;
    let index = |row: isize, col: isize| ((row - top) as usize) * box_w + (col - left) as usize;
    let in_box = |row: isize, col: isize| row >= top && row <= bottom && col >= left && col <= right;
    let mut allowed = vec![false; box_w * (bottom - top + 1) as usize];
    for &(row0, col0) in cells {
        let (row0, col0) = (row0 as isize, col0 as isize);
        for dr in -r..=r {
            for dc in -r..=r {
                if dr * dr + dc * dc <= r * r && in_box(row0 + dr, col0 + dc) {
                    allowed[index(row0 + dr, col0 + dc)] = true;
                }
            }
        }
    }
    let open = |row: isize, col: isize| in_box(row, col) && allowed[index(row, col)] && map.is_unknown((row as usize, col as usize));
    let mut seen = vec![false; allowed.len()];
    let mut stack = Vec::new();
    let seed = (seed_radius_cells.min(MAX_AREA_RADIUS_CELLS as usize) as isize).min(r);
    for &(row0, col0) in cells {
        let (row0, col0) = (row0 as isize, col0 as isize);
        for dr in -seed..=seed {
            for dc in -seed..=seed {
                let (row, col) = (row0 + dr, col0 + dc);
                if open(row, col) && !seen[index(row, col)] {
                    seen[index(row, col)] = true;
                    stack.push((row, col));
                }
            }
        }
    }
    let mut count = 0usize;
    while let Some((row, col)) = stack.pop() {
        count += 1;
        for (er, ec) in [(-1, 0), (1, 0), (0, -1), (0, 1)] {
            let (nr, nc) = (row + er, col + ec);
            if open(nr, nc) && !seen[index(nr, nc)] {
                seen[index(nr, nc)] = true;
                stack.push((nr, nc));
            }
        }
    }
    count as f64 * cell_m * cell_m
}

/// Sets every cell of `grid` within `radius_m` (Euclidean, on the cell lattice) of `centre` that
/// is not an obstacle in `obstacles` (same shape) to true; cells off the grid are skipped. A
/// radius under one cell opens the centre alone; a negative or NaN one opens nothing.
pub fn open_disc(grid: &mut Grid<bool>, obstacles: &Grid<bool>, centre: (usize, usize), radius_m: f64) {
    if !(radius_m >= 0.0) {
        return;
    }
    let r = (radius_m / obstacles.cell_size_m()).floor().min(MAX_AREA_RADIUS_CELLS) as isize;
    for dr in -r..=r {
        for dc in -r..=r {
            let (row, col) = (centre.0 as isize + dr, centre.1 as isize + dc);
            if dr * dr + dc * dc <= r * r
                && row >= 0
                && col >= 0
                && let Some(free) = obstacles.get(row as usize, col as usize).map(|&o| !o)
                && let Some(v) = grid.get_mut(row as usize, col as usize)
            {
                *v |= free;
            }
        }
    }
}

/// `map` with every non-obstacle cell within `radius_m` of one of `centres_xz_m` (world x, z)
/// counted as traversable: the floor the agent stood on or beside, which its camera cannot see
/// from there (see `NavigatorConfig::blind_floor_explored`). Centres outside the grid are skipped.
#[must_use]
pub fn with_floor_seen_around(map: &ExplorationMap, centres_xz_m: &[[f64; 2]], radius_m: f64) -> ExplorationMap {
    let mut out = map.clone();
    if !(radius_m.is_finite() && radius_m > 0.0) {
        return out;
    }
    let mut centres: Vec<(usize, usize)> = centres_xz_m.iter().filter_map(|xz| map.obstacles.cell_at_m(*xz)).collect();
    centres.sort_unstable();
    centres.dedup();
    for centre in centres {
        open_disc(&mut out.traversable, &map.obstacles, centre, radius_m);
    }
    out
}

/// Largest radius [`unexplored_area_m2`] searches, in cells (1024 = 51 m at 5 cm).
const MAX_AREA_RADIUS_CELLS: f64 = 1024.0;

/// The grid angle `atan2(d_row, d_col)` of a world floor direction `(x, z)`.
#[must_use]
pub fn heading_in_map_rad(forward_xz: [f64; 2]) -> f64 {
    forward_xz[1].atan2(forward_xz[0])
}

/// Renders the exploration map of `gaussians` over `extent`, with the agent's feet at world
/// height `agent_feet_y_m` (floor and ceiling are found relative to it).
pub fn build_exploration_map(
    gaussians: &GaussianSet,
    agent_feet_y_m: f32,
    extent: &MapExtent,
    config: &ExplorationConfig,
) -> Result<ExplorationMap, ExplorationError> {
    config.validate()?;
    if !agent_feet_y_m.is_finite() {
        return Err(ExplorationError::AgentHeight(agent_feet_y_m));
    }
    let (w, h) = (extent.width_cells, extent.height_cells);
    if w == 0 || h == 0 || w.checked_mul(h).is_none_or(|n| n > MAX_MAP_CELLS) {
        return Err(ExplorationError::Extent(format!("{w} x {h} cells (at least 1 x 1, at most {MAX_MAP_CELLS} cells)")));
    }
    let cell = config.cell_size_m;
    let centre = Point3::new((extent.origin_xz_m[0] + w as f64 * cell / 2.0) as f32, agent_feet_y_m, (extent.origin_xz_m[1] + h as f64 * cell / 2.0) as f32);
    if !(centre.x.is_finite() && centre.z.is_finite()) {
        return Err(ExplorationError::Extent(format!("origin {:?} is not finite", extent.origin_xz_m)));
    }
    let up = Unit::new_normalize(Vector3::y());
    let image_down = Vector3::z();
    let options = RenderOptions { background: [0.0; 3], ..RenderOptions::default() };
    let band_render = |band: (f32, f32)| -> Result<Vec<f32>, ExplorationError> {
        let camera =
            OrthographicCamera::top_down(&centre, &up, &image_down, w as u32, h as u32, cell as f32, (agent_feet_y_m + band.0, agent_feet_y_m + band.1))?;
        Ok(render(gaussians, &Camera::Orthographic(camera), &options)?.opacity)
    };
    let floor = band_render(config.floor_band_m)?;
    let obstacle = band_render(config.obstacle_band_m)?;
    let template = Grid::new(w, h, cell, false)?.with_origin_m(extent.origin_xz_m)?;
    let tau = config.opacity_threshold;
    let obstacles: Vec<bool> = obstacle
        .iter()
        .map(|&o| match config.obstacle_rule {
            ObstacleRule::OpacityAtLeastTau => o >= tau,
            ObstacleRule::LiteralBelowTau => o < tau,
        })
        .collect();
    let traversable = floor.iter().zip(&obstacles).map(|(&f, &o)| f >= tau && !o).collect();
    Ok(ExplorationMap {
        floor_opacity: template.with_cells(floor),
        obstacle_opacity: template.with_cells(obstacle),
        obstacles: template.with_cells(obstacles),
        traversable: template.with_cells(traversable),
    })
}
