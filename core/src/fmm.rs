//! Fast Marching Method on a 2-D grid, following scikit-fmm's `distance` step for step.
//!
//! [`signed_distance`] is `skfmm.distance(phi, dx=cell_size_m, order=...)` with an optional
//! mask (masked cells are never traversed): the same frozen-band initialisation from the zero
//! level set (linear interpolation of `phi` along each axis), the same first- and second-order
//! upwind updates (including scikit-fmm's fallback from second to first order when the
//! quadratic has no root, and its "jump over a frozen neighbour" refresh of second-order
//! stencils), and equal values frozen together (which makes the heap's order among ties
//! irrelevant, see `Heap`). The result therefore matches scikit-fmm to rounding, not only to
//! discretisation error.
//!
//! [`distance_from_sources`] is the navigation use (distance from source cells through
//! traversable cells) and [`planner_distance_cells`] is the L3MVN local planner's field
//! (REFERENCE section 3).

use thiserror::Error;

use crate::grid::{Grid, GridError};
use crate::morphology::dilate_disk;

/// Distance of cells that the march never reached: masked cells, cells cut off from the zero
/// level set by masked cells. (scikit-fmm returns these masked.)
pub const UNREACHED: f64 = f64::INFINITY;

/// Stencil order of the upwind update. scikit-fmm's default is [`FmmOrder::Second`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FmmOrder {
    First,
    #[default]
    Second,
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum FmmError {
    #[error(transparent)]
    Grid(#[from] GridError),
    #[error("phi is not finite at cell ({row}, {col})")]
    NonFinitePhi { row: usize, col: usize },
    #[error("phi has no zero level set outside the mask (no source cell)")]
    NoZeroContour,
    #[error("the march's distance limit must be >= 0 m, got {0}")]
    BadLimit(f64),
    #[error("the march's stop cell ({row}, {col}) lies outside the {width} x {height} grid")]
    StopCellOutside { row: usize, col: usize, width: usize, height: usize },
}

const FAR: u8 = 0;
const NARROW: u8 = 1;
const FROZEN: u8 = 2;
const MASK: u8 = 3;

/// Signed distance from the zero level set of `phi`, in metres (`phi.cell_size_m()` per cell),
/// positive where `phi > 0` and negative where `phi < 0`. Cells where `mask` is true are not
/// traversed; they and every cell the march cannot reach hold [`UNREACHED`].
///
/// Equivalent to `skfmm.distance(np.ma.MaskedArray(phi, mask), dx=cell_size_m, order=order)`.
pub fn signed_distance(phi: &Grid<f64>, mask: Option<&Grid<bool>>, order: FmmOrder) -> Result<Grid<f64>, FmmError> {
    signed_distance_within(phi, mask, order, f64::INFINITY)
}

/// [`signed_distance`] with the march stopped once it would freeze a cell farther than
/// `limit_m` from the zero level set (scikit-fmm's `narrow` band): every cell within `limit_m`
/// holds exactly the value the full march gives it (a frozen value never changes later, and
/// the march freezes cells in order of distance), every cell beyond holds [`UNREACHED`].
/// `f64::INFINITY` marches everywhere.
pub fn signed_distance_within(phi: &Grid<f64>, mask: Option<&Grid<bool>>, order: FmmOrder, limit_m: f64) -> Result<Grid<f64>, FmmError> {
    march_until(phi, mask, order, limit_m, None)
}

/// The march shared by the public entry points: stopped at `limit_m`, or right after the batch
/// of equal values that freezes `stop_cell` (`(row, col)`).
fn march_until(phi: &Grid<f64>, mask: Option<&Grid<bool>>, order: FmmOrder, limit_m: f64, stop_cell: Option<(usize, usize)>) -> Result<Grid<f64>, FmmError> {
    check_stop(limit_m, stop_cell, phi.width(), phi.height())?;
    if let Some(mask) = mask {
        phi.check_same_shape(mask, "mask")?;
    }
    if let Some(i) = phi.as_slice().iter().position(|v| !v.is_finite()) {
        let (row, col) = phi.row_col(i);
        return Err(FmmError::NonFinitePhi { row, col });
    }
    let mut marcher = Marcher::new(phi, mask, order);
    let pw = marcher.stride[0] as usize;
    marcher.march(limit_m, stop_cell.map(|(row, col)| (row + PAD) * pw + col + PAD))?;
    Ok(marcher.distances(phi))
}

/// Distance in metres from the `sources` cells through `traversable` cells (second order).
/// Source cells count as traversable even where `traversable` is false (as assigning 0 into a
/// numpy masked array unmasks the cell). Non-traversable and unreachable cells hold
/// [`UNREACHED`].
///
/// Equivalent to L3MVN's `set_multi_goal`: `phi = ma.masked_values(traversable * 1, 0);
/// phi[sources] = 0; skfmm.distance(phi, dx=cell_size_m)`.
pub fn distance_from_sources(traversable: &Grid<bool>, sources: &Grid<bool>) -> Result<Grid<f64>, FmmError> {
    distance_from_sources_within(traversable, sources, f64::INFINITY)
}

/// [`distance_from_sources`] up to `limit_m` (see [`signed_distance_within`]): exact within
/// the limit, [`UNREACHED`] beyond it.
pub fn distance_from_sources_within(traversable: &Grid<bool>, sources: &Grid<bool>, limit_m: f64) -> Result<Grid<f64>, FmmError> {
    sources_march(traversable, sources, limit_m, None)
}

/// [`distance_from_sources`] stopped right after the march freezes `cell` (with every cell of
/// the same distance): every cell at most as far from the sources as `cell` holds exactly the
/// full march's value (the march freezes cells in order of distance and never changes a frozen
/// value), every farther cell [`UNREACHED`]. When `cell` cannot be reached the march runs to
/// the end. The local planner needs no more: only cells nearer the goal than the agent can be
/// its short-term goal.
pub fn distance_from_sources_until(traversable: &Grid<bool>, sources: &Grid<bool>, cell: (usize, usize)) -> Result<Grid<f64>, FmmError> {
    sources_march(traversable, sources, f64::INFINITY, Some(cell))
}

fn sources_march(traversable: &Grid<bool>, sources: &Grid<bool>, limit_m: f64, stop_cell: Option<(usize, usize)>) -> Result<Grid<f64>, FmmError> {
    traversable.check_same_shape(sources, "sources")?;
    check_stop(limit_m, stop_cell, traversable.width(), traversable.height())?;
    // phi = 0 at the sources, 1 elsewhere, mask = not traversable and not a source: the general
    // initialisation then freezes exactly the sources (phi >= 0 has no sign change to
    // interpolate) and queues their unmasked neighbours, which `Marcher::for_sources` does
    // directly instead of scanning every cell three times.
    let mut marcher = Marcher::for_sources(traversable, sources);
    let pw = marcher.stride[0] as usize;
    marcher.march_from_sources(limit_m, stop_cell.map(|(row, col)| (row + PAD) * pw + col + PAD))?;
    Ok(marcher.distances(sources))
}

fn check_stop(limit_m: f64, stop_cell: Option<(usize, usize)>, width: usize, height: usize) -> Result<(), FmmError> {
    if limit_m.is_nan() || limit_m < 0.0 {
        return Err(FmmError::BadLimit(limit_m));
    }
    if let Some((row, col)) = stop_cell
        && (row >= height || col >= width)
    {
        return Err(FmmError::StopCellOutside { row, col, width, height });
    }
    Ok(())
}

/// Dilation radii of the L3MVN local planner (REFERENCE section 3), in cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlannerFieldConfig {
    /// Obstacles grow by a disk of this radius before the rest counts as traversable (L3MVN: 3).
    pub obstacle_dilation_cells: usize,
    /// The goal grows by a disk of this radius (L3MVN: 10).
    pub goal_dilation_cells: usize,
}

impl Default for PlannerFieldConfig {
    fn default() -> Self {
        Self { obstacle_dilation_cells: 3, goal_dilation_cells: 10 }
    }
}

/// The L3MVN local planner's distance-from-goal field, in cells (L3MVN marches with `dx = 1`):
/// traversable = not (obstacles dilated by a disk of `obstacle_dilation_cells`); goal = goal
/// dilated by a disk of `goal_dilation_cells`; second-order FMM from the goal cells through
/// traversable cells; every cell not reached gets (largest reached distance) + 1.
pub fn planner_distance_cells(obstacles: &Grid<bool>, goal: &Grid<bool>, config: PlannerFieldConfig) -> Result<Grid<f64>, FmmError> {
    obstacles.check_same_shape(goal, "goal")?;
    let traversable = dilate_disk(obstacles, config.obstacle_dilation_cells).map(|&o| !o);
    let goal = dilate_disk(goal, config.goal_dilation_cells);
    let unit = |g: &Grid<bool>| Grid::from_vec(g.width(), g.height(), 1.0, g.as_slice().to_vec());
    let mut field = distance_from_sources(&unit(&traversable)?, &unit(&goal)?)?;
    let max_reached = field.as_slice().iter().copied().filter(|d| d.is_finite()).fold(f64::NEG_INFINITY, f64::max);
    for d in field.as_mut_slice() {
        if !d.is_finite() {
            *d = max_reached + 1.0;
        }
    }
    Ok(obstacles.with_cells(field.into_vec()))
}

/// The narrow band's min-heap: a 4-ary heap (half the levels of scikit-fmm's binary heap)
/// with a back pointer per cell so that a queued cell's value can change. The heap's order
/// among equal values does not reach the result: the march pops every value equal to the
/// smallest as one batch and freezes them all before any update, and an update reads frozen
/// cells only, so each batch's frozen set and every value computed from it are the same
/// whatever order a heap gives ties (the tests compare with scikit-fmm to rounding; when this
/// heap replaced a port of scikit-fmm's binary heap, 21 marches on the habitat grids, with
/// integer-valued phi full of ties, gave bit-identical fields). Each cell enters at most once.
struct Heap {
    /// Heap order: (value, cell).
    slots: Vec<(f64, u32)>,
    /// Per cell: its position in `slots` while queued.
    back_pointer: Vec<u32>,
}

const ARITY: usize = 4;

impl Heap {
    fn new(cells: usize) -> Self {
        Self { slots: Vec::new(), back_pointer: vec![0; cells] }
    }

    fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    fn push(&mut self, cell: usize, value: f64) {
        let pos = self.slots.len();
        self.slots.push((value, cell as u32));
        self.sift_toward_root(pos);
    }

    fn peek(&self) -> f64 {
        self.slots[0].0
    }

    fn pop(&mut self) -> (usize, f64) {
        let (value, cell) = self.slots.swap_remove(0);
        if !self.slots.is_empty() {
            self.sift_toward_leaf(0);
        }
        (cell as usize, value)
    }

    /// Changes a queued cell's value and restores the heap.
    fn set(&mut self, cell: usize, new_value: f64) {
        let pos = self.back_pointer[cell] as usize;
        let old = self.slots[pos].0;
        self.slots[pos].0 = new_value;
        if new_value > old {
            self.sift_toward_leaf(pos);
        } else {
            self.sift_toward_root(pos);
        }
    }

    /// Moves the item at `pos` toward the root while it is smaller than its parent.
    #[inline]
    fn sift_toward_root(&mut self, mut pos: usize) {
        let item = self.slots[pos];
        while pos > 0 {
            let parent_pos = (pos - 1) / ARITY;
            let parent = self.slots[parent_pos];
            if !(item.0 < parent.0) {
                break;
            }
            self.slots[pos] = parent;
            self.back_pointer[parent.1 as usize] = pos as u32;
            pos = parent_pos;
        }
        self.slots[pos] = item;
        self.back_pointer[item.1 as usize] = pos as u32;
    }

    /// Moves the item at `pos` toward the leaves while a child is smaller.
    #[inline]
    fn sift_toward_leaf(&mut self, mut pos: usize) {
        let end = self.slots.len();
        let item = self.slots[pos];
        loop {
            let first = ARITY * pos + 1;
            if first >= end {
                break;
            }
            let mut child = first;
            let mut child_value = self.slots[first].0;
            for c in first + 1..(first + ARITY).min(end) {
                let v = self.slots[c].0;
                if v < child_value {
                    child = c;
                    child_value = v;
                }
            }
            if !(child_value < item.0) {
                break;
            }
            let moved = self.slots[child];
            self.slots[pos] = moved;
            self.back_pointer[moved.1 as usize] = pos as u32;
            pos = child;
        }
        self.slots[pos] = item;
        self.back_pointer[item.1 as usize] = pos as u32;
    }
}

/// Masked border added around the grid: scikit-fmm's stencils reach two cells out, and a
/// masked cell behaves exactly like one outside the grid at every place the marcher looks, so
/// the border replaces all bounds checks without changing any result.
const PAD: usize = 2;

/// A `width` x `height` grid padded by [`PAD`] masked cells (phi 0) on every side: `cell(i)` gives
/// the phi and flag of the unpadded grid's cell `i` (row-major). Returns phi, flags and the padded
/// width.
fn padded(width: usize, height: usize, cell: impl Fn(usize) -> (f64, u8)) -> (Vec<f64>, Vec<u8>, usize) {
    let pw = width + 2 * PAD;
    let len = pw * (height + 2 * PAD);
    let (mut phi, mut flag) = (vec![0.0; len], vec![MASK; len]);
    for row in 0..height {
        let dst = (row + PAD) * pw + PAD;
        let cells = phi[dst..dst + width].iter_mut().zip(&mut flag[dst..dst + width]);
        for (col, (p, f)) in cells.enumerate() {
            (*p, *f) = cell(row * width + col);
        }
    }
    (phi, flag, pw)
}

/// The marcher works on the grid padded by [`PAD`] masked cells on every side.
struct Marcher {
    phi: Vec<f64>,
    flag: Vec<u8>,
    distance: Vec<f64>,
    /// Index step along each dimension: rows, columns.
    stride: [isize; 2],
    dx: f64,
    idx2: f64,
    order: FmmOrder,
    heap: Heap,
}

impl Marcher {
    fn new(phi: &Grid<f64>, mask: Option<&Grid<bool>>, order: FmmOrder) -> Self {
        let (phi_cells, mask_cells) = (phi.as_slice(), mask.map(Grid::as_slice));
        let (padded_phi, flag, pw) = padded(phi.width(), phi.height(), |i| {
            let masked = mask_cells.is_some_and(|m| m[i]);
            (phi_cells[i], if masked { MASK } else { FAR })
        });
        Self::with_cells(padded_phi, flag, pw, phi.cell_size_m(), order)
    }

    /// The march from `sources` through `traversable` (second order), with the sources frozen
    /// at 0 (see `sources_march`); the narrow band is queued by [`Marcher::march_from_sources`].
    fn for_sources(traversable: &Grid<bool>, sources: &Grid<bool>) -> Self {
        let (t, s) = (traversable.as_slice(), sources.as_slice());
        let (padded_phi, flag, pw) = padded(traversable.width(), traversable.height(), |i| match (s[i], t[i]) {
            (true, _) => (0.0, FROZEN),
            (false, true) => (1.0, FAR),
            (false, false) => (1.0, MASK),
        });
        Self::with_cells(padded_phi, flag, pw, traversable.cell_size_m(), FmmOrder::Second)
    }

    fn with_cells(phi: Vec<f64>, flag: Vec<u8>, pw: usize, dx: f64, order: FmmOrder) -> Self {
        Self { distance: vec![0.0; flag.len()], phi, flag, stride: [pw as isize, 1], dx, idx2: 1.0 / dx / dx, order, heap: Heap::new(0) }
    }

    /// The frozen distances of the unpadded grid (`UNREACHED` elsewhere), shaped like `like`.
    fn distances<T>(&self, like: &Grid<T>) -> Grid<f64> {
        let (w, pw) = (like.width(), self.stride[0] as usize);
        let mut distance = Vec::with_capacity(like.len());
        for row in 0..like.height() {
            let start = (row + PAD) * pw + PAD;
            let cells = self.flag[start..start + w].iter().zip(&self.distance[start..start + w]);
            distance.extend(cells.map(|(&f, &d)| if f == FROZEN { d } else { UNREACHED }));
        }
        like.with_cells(distance)
    }

    /// [`Marcher::march`] for a marcher from [`Marcher::for_sources`]: the sources are frozen
    /// already; queue their unmasked far neighbours as `initialize_narrow` would (each gets the
    /// same update, which reads frozen cells only, whatever the order), then solve.
    fn march_from_sources(&mut self, limit_m: f64, stop_cell: Option<usize>) -> Result<(), FmmError> {
        self.heap = Heap::new(self.flag.len());
        let frozen: Vec<usize> = (0..self.flag.len()).filter(|&i| self.flag[i] == FROZEN).collect();
        for &s in &frozen {
            for dim in 0..2 {
                for dir in [-1, 1] {
                    let n = (s as isize + dir * self.stride[dim]) as usize;
                    if self.flag[n] == FAR {
                        self.flag[n] = NARROW;
                        let d = self.update(n);
                        self.distance[n] = d;
                        self.heap.push(n, d.abs());
                    }
                }
            }
        }
        self.solve(limit_m, stop_cell)
    }

    /// scikit-fmm's `_getN`: the neighbour `dir` steps along `dim` (0: rows, 1: columns), or
    /// `None` when its flag equals `excluded` (outside the grid is masked border here, and
    /// every caller treats a masked cell as scikit-fmm treats an out-of-bounds one).
    #[inline(always)]
    fn neighbour(&self, i: usize, dim: usize, dir: isize, excluded: u8) -> Option<usize> {
        let n = (i as isize + dir * self.stride[dim]) as usize;
        (self.flag[n] != excluded).then_some(n)
    }

    fn march(&mut self, limit_m: f64, stop_cell: Option<usize>) -> Result<(), FmmError> {
        self.initialize_frozen();
        self.heap = Heap::new(self.flag.len());
        self.initialize_narrow();
        self.solve(limit_m, stop_cell)
    }

    #[inline(always)]
    fn update(&self, i: usize) -> f64 {
        match self.order {
            FmmOrder::First => self.update_order_one(i),
            FmmOrder::Second => self.update_order_two(i),
        }
    }

    fn initialize_frozen(&mut self) {
        for i in 0..self.flag.len() {
            if self.flag[i] != MASK && self.phi[i] == 0.0 {
                self.flag[i] = FROZEN;
                self.distance[i] = 0.0;
            }
        }
        for i in 0..self.flag.len() {
            if self.flag[i] != FAR {
                continue;
            }
            let mut ldistance = [0.0_f64; 2];
            let mut borders = false;
            let phi_i = self.phi[i];
            for (dim, ld) in ldistance.iter_mut().enumerate() {
                for dir in [-1, 1] {
                    if let Some(n) = self.neighbour(i, dim, dir, MASK) {
                        let phi_n = self.phi[n];
                        if phi_i * phi_n < 0.0 {
                            borders = true;
                            let d = self.dx * phi_i / (phi_i - phi_n);
                            if *ld == 0.0 || *ld > d {
                                *ld = d;
                            }
                        }
                    }
                }
            }
            if borders {
                let mut dsum = 0.0;
                for &ld in &ldistance {
                    if ld > 0.0 {
                        dsum += 1.0 / ld / ld;
                    }
                }
                let d = (1.0 / dsum).sqrt();
                self.distance[i] = if phi_i < 0.0 { -d } else { d };
                self.flag[i] = FROZEN;
            }
        }
    }

    fn initialize_narrow(&mut self) {
        for i in 0..self.flag.len() {
            if self.flag[i] != FAR {
                continue;
            }
            'dims: for dim in 0..2 {
                for dir in [-1, 1] {
                    if let Some(n) = self.neighbour(i, dim, dir, MASK)
                        && self.flag[n] == FROZEN
                    {
                        self.flag[i] = NARROW;
                        let d = self.update(i);
                        self.distance[i] = d;
                        self.heap.push(i, d.abs());
                        break 'dims;
                    }
                }
            }
        }
    }

    fn solve(&mut self, limit_m: f64, stop_cell: Option<usize>) -> Result<(), FmmError> {
        if !self.flag.contains(&FROZEN) {
            return Err(FmmError::NoZeroContour);
        }
        let mut to_freeze = Vec::new();
        while !self.heap.is_empty() {
            to_freeze.clear();
            if self.heap.peek() > limit_m || stop_cell.is_some_and(|c| self.flag[c] == FROZEN) {
                break;
            }
            let (addr, value) = self.heap.pop();
            self.flag[addr] = FROZEN;
            to_freeze.push(addr);
            while !self.heap.is_empty() && value == self.heap.peek() {
                let (a, _) = self.heap.pop();
                self.flag[a] = FROZEN;
                to_freeze.push(a);
            }
            for &addr in &to_freeze {
                for dim in 0..2 {
                    for dir in [-1, 1] {
                        if let Some(n) = self.neighbour(addr, dim, dir, FROZEN) {
                            if self.flag[n] == NARROW {
                                let d = self.update(n);
                                if d != 0.0 {
                                    self.heap.set(n, d.abs());
                                    self.distance[n] = d;
                                }
                            } else if self.flag[n] == FAR {
                                let d = self.update(n);
                                if d != 0.0 {
                                    self.distance[n] = d;
                                    self.flag[n] = NARROW;
                                    self.heap.push(n, d.abs());
                                }
                            }
                        }
                        // Second order: refresh the narrow cell two steps away, whose stencil
                        // reaches over the frozen neighbour.
                        if self.order == FmmOrder::Second
                            && let Some(n1) = self.neighbour(addr, dim, dir, MASK)
                            && self.flag[n1] == FROZEN
                            && let Some(n2) = self.neighbour(addr, dim, 2 * dir, FROZEN)
                            && self.flag[n2] == NARROW
                        {
                            let d = self.update_order_two(n2);
                            if d != 0.0 {
                                self.heap.set(n2, d.abs());
                                self.distance[n2] = d;
                            }
                        }
                    }
                }
            }
        }
        Ok(())
    }

    fn update_order_one(&self, i: usize) -> f64 {
        let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
        for dim in 0..2 {
            let mut value = f64::MAX;
            for dir in [-1, 1] {
                if let Some(n) = self.neighbour(i, dim, dir, MASK)
                    && self.flag[n] == FROZEN
                    && self.distance[n].abs() < value.abs()
                {
                    value = self.distance[n];
                }
            }
            if value < f64::MAX {
                a += self.idx2;
                b -= self.idx2 * 2.0 * value;
                c += self.idx2 * (value * value);
            }
        }
        // No real root: the position of the parabola's minimum, as scikit-fmm does.
        self.solve_quadratic(i, a, b, c).unwrap_or(-b / (2.0 * a))
    }

    fn update_order_two(&self, i: usize) -> f64 {
        const AA: f64 = 9.0 / 4.0;
        const ONE_THIRD: f64 = 1.0 / 3.0;
        let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
        for dim in 0..2 {
            let mut value1 = f64::MAX;
            let mut value2 = f64::MAX;
            for dir in [-1, 1] {
                if let Some(n) = self.neighbour(i, dim, dir, MASK)
                    && self.flag[n] == FROZEN
                    && self.distance[n].abs() < value1.abs()
                {
                    value1 = self.distance[n];
                    // scikit-fmm keeps a value2 found on the other side when this side has
                    // none; kept as is, to match it.
                    if let Some(n2) = self.neighbour(i, dim, 2 * dir, MASK)
                        && self.flag[n2] == FROZEN
                    {
                        let d2 = self.distance[n2];
                        if (d2 <= value1 && value1 >= 0.0) || (d2 >= value1 && value1 <= 0.0) {
                            value2 = d2;
                        }
                    }
                }
            }
            if value2 < f64::MAX {
                let tp = ONE_THIRD * (4.0 * value1 - value2);
                a += self.idx2 * AA;
                b -= self.idx2 * 2.0 * AA * tp;
                c += self.idx2 * AA * (tp * tp);
            } else if value1 < f64::MAX {
                a += self.idx2;
                b -= self.idx2 * 2.0 * value1;
                c += self.idx2 * (value1 * value1);
            }
        }
        match self.solve_quadratic(i, a, b, c) {
            Some(d) => d,
            None => self.update_order_one(i),
        }
    }

    fn solve_quadratic(&self, i: usize, a: f64, b: f64, c: f64) -> Option<f64> {
        let c = c - 1.0;
        let det = b * b - 4.0 * a * c;
        if det >= 0.0 { if self.phi[i] > f64::EPSILON { Some((-b + det.sqrt()) / 2.0 / a) } else { Some((-b - det.sqrt()) / 2.0 / a) } } else { None }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_section_3_vectors() {
        // REFERENCE section 3: skfmm.distance([-1,-1,-1,1,1,1]) and the 3x3 case.
        let Ok(phi) = Grid::from_vec(6, 1, 1.0, vec![-1.0, -1.0, -1.0, 1.0, 1.0, 1.0]) else { panic!("grid") };
        let Ok(d) = signed_distance(&phi, None, FmmOrder::Second) else { panic!("fmm") };
        for (got, want) in d.as_slice().iter().zip([-2.5, -1.5, -0.5, 0.5, 1.5, 2.5]) {
            assert!((got - want).abs() < 1e-4, "{got} vs {want}");
        }
        let mut cells = vec![1.0; 9];
        cells[4] = -1.0;
        let Ok(phi) = Grid::from_vec(3, 3, 1.0, cells) else { panic!("grid") };
        let Ok(d) = signed_distance(&phi, None, FmmOrder::Second) else { panic!("fmm") };
        let want = [1.2071, 0.5, 1.2071, 0.5, -0.3536, 0.5, 1.2071, 0.5, 1.2071];
        for (got, want) in d.as_slice().iter().zip(want) {
            assert!((got - want).abs() < 1e-4, "{got} vs {want}");
        }
    }

    #[test]
    fn the_heap_pops_in_value_order_through_pushes_and_changes() {
        let cells = 300;
        let mut heap = Heap::new(cells);
        let mut queued: std::collections::BTreeMap<usize, f64> = std::collections::BTreeMap::new();
        let mut state = 99_u64;
        let mut next = |n: u64| {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (state >> 33) % n
        };
        let (mut last_popped, mut pops, mut largest) = (f64::NEG_INFINITY, 0, 0);
        for _ in 0..5000 {
            let cell = next(cells as u64) as usize;
            let value = (next(50) as f64) * 0.5 + last_popped.max(0.0);
            match next(4) {
                0 | 1 if !queued.contains_key(&cell) => {
                    heap.push(cell, value);
                    queued.insert(cell, value);
                }
                2 if queued.contains_key(&cell) => {
                    heap.set(cell, value);
                    queued.insert(cell, value);
                }
                _ if !heap.is_empty() => {
                    let smallest = queued.values().copied().fold(f64::INFINITY, f64::min);
                    assert_eq!(heap.peek(), smallest);
                    let (c, v) = heap.pop();
                    assert_eq!(v, smallest);
                    assert_eq!(queued.remove(&c), Some(v));
                    last_popped = v;
                    pops += 1;
                }
                _ => {}
            }
            largest = largest.max(queued.len());
        }
        assert!(pops > 1000 && largest > 25, "{pops} pops, at most {largest} queued: too little to be a test");
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        let Ok(phi) = Grid::new(4, 3, 1.0, 1.0) else { panic!("grid") };
        assert_eq!(signed_distance(&phi, None, FmmOrder::Second), Err(FmmError::NoZeroContour));
        let mut nan = phi.clone();
        nan[(2, 1)] = f64::NAN;
        assert_eq!(signed_distance(&nan, None, FmmOrder::Second), Err(FmmError::NonFinitePhi { row: 2, col: 1 }));
        let Ok(mask) = Grid::new(3, 4, 1.0, false) else { panic!("grid") };
        assert!(matches!(signed_distance(&phi, Some(&mask), FmmOrder::Second), Err(FmmError::Grid(GridError::ShapeMismatch { .. }))));
        // The only zero is masked: no source.
        let mut phi0 = phi.clone();
        phi0[(0, 0)] = 0.0;
        let mut m = phi.map(|_| false);
        m[(0, 0)] = true;
        assert_eq!(signed_distance(&phi0, Some(&m), FmmOrder::Second), Err(FmmError::NoZeroContour));
    }
}
