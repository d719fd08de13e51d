//! A small typed 2-D grid: the map type every grid algorithm in this crate reads and writes.
//!
//! Cells are stored row-major (`cells[row * width + col]`). Row 0 is the first row of the
//! array, as in numpy, so a grid loaded from a `.npy` file indexes the same way
//! (`grid[(row, col)]` is `array[row, col]`). World placement: `origin_m` is the world `(x, y)`
//! of the outer corner of cell `(0, 0)`; `x` grows with `col` and `y` with `row`, each cell
//! `cell_size_m` on a side.

use std::ops::{Index, IndexMut};

use thiserror::Error;

/// Why a grid could not be built, or why two grids cannot be used together.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GridError {
    #[error("grid is empty ({width} x {height} cells)")]
    Empty { width: usize, height: usize },
    #[error("grid of {width} x {height} cells needs {} values, got {got}", width * height)]
    LengthMismatch { width: usize, height: usize, got: usize },
    #[error("cell size must be finite and > 0, got {0} m")]
    BadCellSize(f64),
    #[error("origin must be finite, got ({0}, {1}) m")]
    BadOrigin(f64, f64),
    #[error("{what}: expected {expected_width} x {expected_height} cells, got {width} x {height}")]
    ShapeMismatch { what: &'static str, expected_width: usize, expected_height: usize, width: usize, height: usize },
}

/// A rectangle of cells: rows `row0 .. row0 + height`, columns `col0 .. col0 + width`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CellWindow {
    pub row0: usize,
    pub col0: usize,
    pub width: usize,
    pub height: usize,
}

/// A `width` x `height` grid of `T`, row-major, with a cell size in metres and a world origin.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid<T> {
    width: usize,
    height: usize,
    cell_size_m: f64,
    origin_m: [f64; 2],
    cells: Vec<T>,
}

fn check_geometry(width: usize, height: usize, cell_size_m: f64) -> Result<(), GridError> {
    if width == 0 || height == 0 {
        return Err(GridError::Empty { width, height });
    }
    if !(cell_size_m > 0.0) || !cell_size_m.is_finite() {
        return Err(GridError::BadCellSize(cell_size_m));
    }
    Ok(())
}

impl<T: Clone> Grid<T> {
    /// A grid with every cell set to `fill`, origin at `(0, 0)`.
    pub fn new(width: usize, height: usize, cell_size_m: f64, fill: T) -> Result<Self, GridError> {
        check_geometry(width, height, cell_size_m)?;
        Ok(Self { width, height, cell_size_m, origin_m: [0.0, 0.0], cells: vec![fill; width * height] })
    }

    /// A grid of the same shape, cell size and origin as `self`, every cell `fill`.
    #[must_use]
    pub fn filled_like<U: Clone>(&self, fill: U) -> Grid<U> {
        Grid { width: self.width, height: self.height, cell_size_m: self.cell_size_m, origin_m: self.origin_m, cells: vec![fill; self.cells.len()] }
    }
}

impl<T> Grid<T> {
    /// A grid from row-major cells (`cells.len() == width * height`), origin at `(0, 0)`.
    pub fn from_vec(width: usize, height: usize, cell_size_m: f64, cells: Vec<T>) -> Result<Self, GridError> {
        check_geometry(width, height, cell_size_m)?;
        if cells.len() != width * height {
            return Err(GridError::LengthMismatch { width, height, got: cells.len() });
        }
        Ok(Self { width, height, cell_size_m, origin_m: [0.0, 0.0], cells })
    }

    /// The same grid placed with cell `(0, 0)`'s outer corner at world `origin_m` = `(x, y)`.
    pub fn with_origin_m(mut self, origin_m: [f64; 2]) -> Result<Self, GridError> {
        if !origin_m[0].is_finite() || !origin_m[1].is_finite() {
            return Err(GridError::BadOrigin(origin_m[0], origin_m[1]));
        }
        self.origin_m = origin_m;
        Ok(self)
    }

    #[must_use]
    pub fn width(&self) -> usize {
        self.width
    }

    #[must_use]
    pub fn height(&self) -> usize {
        self.height
    }

    /// Number of cells (`width * height`, never 0).
    #[must_use]
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// Always false: a grid has at least one cell. Here for the `len` convention.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    #[must_use]
    pub fn cell_size_m(&self) -> f64 {
        self.cell_size_m
    }

    #[must_use]
    pub fn origin_m(&self) -> [f64; 2] {
        self.origin_m
    }

    /// Row-major cells.
    #[must_use]
    pub fn as_slice(&self) -> &[T] {
        &self.cells
    }

    pub fn as_mut_slice(&mut self) -> &mut [T] {
        &mut self.cells
    }

    #[must_use]
    pub fn into_vec(self) -> Vec<T> {
        self.cells
    }

    /// Row-major index of `(row, col)`, or `None` outside the grid.
    #[must_use]
    pub fn index_of(&self, row: usize, col: usize) -> Option<usize> {
        (row < self.height && col < self.width).then_some(row * self.width + col)
    }

    /// `(row, col)` of a row-major index (no bounds check beyond the arithmetic).
    #[must_use]
    pub fn row_col(&self, index: usize) -> (usize, usize) {
        (index / self.width, index % self.width)
    }

    #[must_use]
    pub fn get(&self, row: usize, col: usize) -> Option<&T> {
        self.index_of(row, col).map(|i| &self.cells[i])
    }

    pub fn get_mut(&mut self, row: usize, col: usize) -> Option<&mut T> {
        self.index_of(row, col).map(|i| &mut self.cells[i])
    }

    /// Sets every cell within Chebyshev distance `half` of `centre` (clipped to the grid).
    pub fn fill_square(&mut self, centre: (usize, usize), half: usize, value: T)
    where
        T: Clone,
    {
        for row in centre.0.saturating_sub(half)..(centre.0.saturating_add(half + 1)).min(self.height) {
            for col in centre.1.saturating_sub(half)..(centre.1.saturating_add(half + 1)).min(self.width) {
                self.cells[row * self.width + col] = value.clone();
            }
        }
    }

    /// The smallest window holding every cell for which `keep` is true, grown by `margin` cells
    /// on each side (clipped to the grid); `None` when no cell is kept.
    #[must_use]
    pub fn window_where(&self, mut keep: impl FnMut(&T) -> bool, margin: usize) -> Option<CellWindow> {
        let (mut row_lo, mut row_hi, mut col_lo, mut col_hi) = (usize::MAX, 0, usize::MAX, 0);
        for (row, cells) in self.cells.chunks_exact(self.width).enumerate() {
            let mut kept = cells.iter().enumerate().filter(|(_, c)| keep(c)).map(|(col, _)| col);
            if let Some(first) = kept.next() {
                let last = kept.last().unwrap_or(first);
                row_lo = row_lo.min(row);
                row_hi = row;
                col_lo = col_lo.min(first);
                col_hi = col_hi.max(last);
            }
        }
        (row_lo != usize::MAX).then(|| {
            let (row0, col0) = (row_lo.saturating_sub(margin), col_lo.saturating_sub(margin));
            let (row1, col1) = (row_hi.saturating_add(margin).min(self.height - 1), col_hi.saturating_add(margin).min(self.width - 1));
            CellWindow { row0, col0, width: col1 - col0 + 1, height: row1 - row0 + 1 }
        })
    }

    /// The cells inside `window` as a grid of their own, placed where they lie in the world
    /// (cell `(r, c)` of the result is cell `(window.row0 + r, window.col0 + c)` of `self`).
    /// Panics when the window does not lie inside the grid (a programming error).
    #[must_use]
    pub fn crop(&self, window: &CellWindow) -> Grid<T>
    where
        T: Clone,
    {
        assert!(
            window.width > 0 && window.height > 0 && window.col0 + window.width <= self.width && window.row0 + window.height <= self.height,
            "crop: window {window:?} outside the {} x {} grid",
            self.width,
            self.height
        );
        let mut cells = Vec::with_capacity(window.width * window.height);
        for row in window.row0..window.row0 + window.height {
            cells.extend_from_slice(&self.cells[row * self.width + window.col0..row * self.width + window.col0 + window.width]);
        }
        Grid {
            width: window.width,
            height: window.height,
            cell_size_m: self.cell_size_m,
            origin_m: [self.origin_m[0] + window.col0 as f64 * self.cell_size_m, self.origin_m[1] + window.row0 as f64 * self.cell_size_m],
            cells,
        }
    }

    /// The inverse of [`Grid::crop`]: a grid shaped like `full` holding `self` at `window` and
    /// `fill` everywhere else. Panics when `self` is not `window`-sized or the window does not lie
    /// inside `full` (programming errors).
    #[must_use]
    pub fn uncrop<U>(&self, full: &Grid<U>, window: &CellWindow, fill: T) -> Grid<T>
    where
        T: Clone,
    {
        assert!(
            self.width == window.width
                && self.height == window.height
                && window.col0 + window.width <= full.width
                && window.row0 + window.height <= full.height,
            "uncrop: {} x {} grid into window {window:?} of a {} x {} grid",
            self.width,
            self.height,
            full.width,
            full.height
        );
        let mut out =
            Grid { width: full.width, height: full.height, cell_size_m: full.cell_size_m, origin_m: full.origin_m, cells: vec![fill; full.cells.len()] };
        for (r, cells) in self.cells.chunks_exact(self.width).enumerate() {
            let start = (window.row0 + r) * full.width + window.col0;
            out.cells[start..start + window.width].clone_from_slice(cells);
        }
        out
    }

    /// The same geometry with every cell mapped through `f`.
    #[must_use]
    pub fn map<U>(&self, f: impl FnMut(&T) -> U) -> Grid<U> {
        Grid { width: self.width, height: self.height, cell_size_m: self.cell_size_m, origin_m: self.origin_m, cells: self.cells.iter().map(f).collect() }
    }

    /// The same geometry with new row-major cells; `cells.len()` must equal `self.len()`.
    pub(crate) fn with_cells<U>(&self, cells: Vec<U>) -> Grid<U> {
        assert_eq!(cells.len(), self.cells.len(), "with_cells: cell count");
        Grid { width: self.width, height: self.height, cell_size_m: self.cell_size_m, origin_m: self.origin_m, cells }
    }

    /// Whether `other` has the same width and height.
    #[must_use]
    pub fn same_shape<U>(&self, other: &Grid<U>) -> bool {
        self.width == other.width && self.height == other.height
    }

    /// `Ok` when `other` has this grid's width and height; `what` names `other` in the error.
    pub fn check_same_shape<U>(&self, other: &Grid<U>, what: &'static str) -> Result<(), GridError> {
        if self.same_shape(other) {
            Ok(())
        } else {
            Err(GridError::ShapeMismatch { what, expected_width: self.width, expected_height: self.height, width: other.width, height: other.height })
        }
    }

    /// World `(x, y)` of the centre of cell `(row, col)`.
    #[must_use]
    pub fn cell_centre_m(&self, row: usize, col: usize) -> [f64; 2] {
        [self.origin_m[0] + (col as f64 + 0.5) * self.cell_size_m, self.origin_m[1] + (row as f64 + 0.5) * self.cell_size_m]
    }

    /// The cell `(row, col)` containing world point `(x, y)`, or `None` outside the grid.
    #[must_use]
    pub fn cell_at_m(&self, point_m: [f64; 2]) -> Option<(usize, usize)> {
        let col = ((point_m[0] - self.origin_m[0]) / self.cell_size_m).floor();
        let row = ((point_m[1] - self.origin_m[1]) / self.cell_size_m).floor();
        if !(col >= 0.0 && row >= 0.0) || col >= self.width as f64 || row >= self.height as f64 {
            return None;
        }
        Some((row as usize, col as usize))
    }
}

impl<T> Index<(usize, usize)> for Grid<T> {
    type Output = T;

    /// `grid[(row, col)]`; panics outside the grid, like slice indexing.
    fn index(&self, (row, col): (usize, usize)) -> &T {
        assert!(row < self.height && col < self.width, "cell ({row}, {col}) outside {} x {} grid", self.width, self.height);
        &self.cells[row * self.width + col]
    }
}

impl<T> IndexMut<(usize, usize)> for Grid<T> {
    fn index_mut(&mut self, (row, col): (usize, usize)) -> &mut T {
        assert!(row < self.height && col < self.width, "cell ({row}, {col}) outside {} x {} grid", self.width, self.height);
        &mut self.cells[row * self.width + col]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_geometry_is_a_typed_error() {
        assert_eq!(Grid::new(0, 3, 0.05, 0u8), Err(GridError::Empty { width: 0, height: 3 }));
        assert_eq!(Grid::new(2, 3, 0.0, 0u8), Err(GridError::BadCellSize(0.0)));
        assert!(matches!(Grid::new(2, 3, f64::NAN, 0u8), Err(GridError::BadCellSize(_))));
        assert_eq!(Grid::from_vec(2, 3, 1.0, vec![0u8; 5]), Err(GridError::LengthMismatch { width: 2, height: 3, got: 5 }));
        assert!(Grid::new(2, 3, 1.0, 0u8).and_then(|g| g.with_origin_m([f64::INFINITY, 0.0])).is_err());
    }

    #[test]
    fn row_major_indexing_and_world_placement() {
        let g = Grid::from_vec(3, 2, 0.5, (0..6).collect::<Vec<i32>>()).and_then(|g| g.with_origin_m([1.0, -2.0]));
        let Ok(g) = g else { panic!("valid grid") };
        assert_eq!(g[(1, 2)], 5);
        assert_eq!(g.get(2, 0), None);
        assert_eq!(g.row_col(4), (1, 1));
        assert_eq!(g.cell_centre_m(1, 2), [1.0 + 1.25, -2.0 + 0.75]);
        assert_eq!(g.cell_at_m([1.0 + 1.25, -2.0 + 0.75]), Some((1, 2)));
        assert_eq!(g.cell_at_m([0.99, -2.0]), None);
        assert_eq!(g.cell_at_m([2.5, -2.0]), None);
    }

    #[test]
    fn a_window_crops_and_uncrops_in_place() {
        // 6 x 4, kept cells at (1, 2) and (2, 4).
        let mut g = Grid::new(6, 4, 0.5, 0u8).unwrap().with_origin_m([1.0, -2.0]).unwrap();
        g[(1, 2)] = 7;
        g[(2, 4)] = 9;
        assert_eq!(g.window_where(|&v| v > 0, 0), Some(CellWindow { row0: 1, col0: 2, width: 3, height: 2 }));
        let window = g.window_where(|&v| v > 0, 1).unwrap();
        assert_eq!(window, CellWindow { row0: 0, col0: 1, width: 5, height: 4 });
        assert_eq!(g.window_where(|&v| v > 0, 100), Some(CellWindow { row0: 0, col0: 0, width: 6, height: 4 }));
        assert_eq!(g.window_where(|&v| v > 100, 1), None);
        let crop = g.crop(&window);
        assert_eq!((crop.width(), crop.height()), (5, 4));
        assert_eq!(crop[(1, 1)], 7);
        assert_eq!(crop[(2, 3)], 9);
        // The cropped grid lies where its cells lie in the world.
        assert_eq!(crop.cell_centre_m(1, 1), g.cell_centre_m(1, 2));
        let back = crop.map(|&v| v + 1).uncrop(&g, &window, 0);
        assert_eq!(back[(1, 2)], 8);
        assert_eq!(back[(2, 4)], 10);
        assert_eq!(back[(0, 0)], 0);
        assert_eq!(back[(0, 1)], 1);
        assert_eq!(back.origin_m(), g.origin_m());
    }
}
