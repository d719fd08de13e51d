//! Marker-based watershed by priority flooding, following
//! `skimage.segmentation.watershed(image, markers, connectivity=..., mask=...)` (compactness 0,
//! no watershed line) step for step, so labels match exactly:
//! - markers outside the mask are dropped (`markers * mask`);
//! - every marker cell enters the queue with age 0, in row-major order;
//! - the queue pops the lowest value, ties by lowest age (insertion counter), with the same
//!   binary heap as skimage's `heap_general.pxi`, so ties between markers of equal value and
//!   age pop in skimage's order too;
//! - a popped cell pushes each unlabelled in-mask neighbour (neighbour order: up, left, right,
//!   down, then for 8-connectivity up-left, up-right, down-left, down-right), labelling it at
//!   push time with the popped cell's label, at priority `max(image[neighbour], value)`;
//! - skimage's default connectivity is 1 ([`Connectivity::Four`]).
//!
//! Cells outside the mask, and cells no marker can reach, are labelled 0.

use thiserror::Error;

use crate::grid::{Grid, GridError};

/// Neighbourhood of a cell. skimage's `connectivity=1` is `Four`, `connectivity=2` is `Eight`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Connectivity {
    #[default]
    Four,
    Eight,
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum WatershedError {
    #[error(transparent)]
    Grid(#[from] GridError),
    #[error("image is not finite at cell ({row}, {col})")]
    NonFiniteImage { row: usize, col: usize },
}

#[derive(Debug, Clone, Copy)]
struct Item {
    value: f64,
    age: u64,
    index: usize,
}

#[inline]
fn smaller(a: &Item, b: &Item) -> bool {
    if a.value != b.value {
        return a.value < b.value;
    }
    a.age < b.age
}

/// skimage's `heap_general.pxi` heap (same sift order, so equal keys pop identically).
struct Heap {
    items: Vec<Item>,
}

impl Heap {
    fn push(&mut self, item: Item) {
        let mut child = self.items.len();
        self.items.push(item);
        while child > 0 {
            let parent = (child - 1) / 2;
            if smaller(&self.items[child], &self.items[parent]) {
                self.items.swap(parent, child);
                child = parent;
            } else {
                break;
            }
        }
    }

    fn pop(&mut self) -> Option<Item> {
        let n = self.items.len();
        if n == 0 {
            return None;
        }
        let top = self.items[0];
        let last = n - 1;
        self.items.swap(0, last);
        self.items.pop();
        let len = self.items.len();
        let mut i = 0;
        let mut smallest = 0;
        loop {
            let (l, r) = (2 * i + 1, 2 * i + 2);
            if l < len {
                if smaller(&self.items[l], &self.items[i]) {
                    smallest = l;
                }
                if r < len && smaller(&self.items[r], &self.items[smallest]) {
                    smallest = r;
                }
            } else {
                break;
            }
            if smallest == i {
                break;
            }
            self.items.swap(i, smallest);
            i = smallest;
        }
        Some(top)
    }
}

/// Labels of the watershed of `image` flooded from `markers` (non-zero = a marker's label),
/// restricted to `mask` (true = may be labelled; `None`: everywhere). See the module docs for
/// the exact rules.
pub fn watershed(image: &Grid<f64>, markers: &Grid<i32>, mask: Option<&Grid<bool>>, connectivity: Connectivity) -> Result<Grid<i32>, WatershedError> {
    image.check_same_shape(markers, "markers")?;
    if let Some(mask) = mask {
        image.check_same_shape(mask, "mask")?;
    }
    if let Some(i) = image.as_slice().iter().position(|v| !v.is_finite()) {
        let (row, col) = image.row_col(i);
        return Err(WatershedError::NonFiniteImage { row, col });
    }
    let (w, h) = (image.width(), image.height());
    // Padded by one cell of mask = false, as skimage pads, so neighbours never leave the grid.
    let (pw, ph) = (w + 2, h + 2);
    let mut in_mask = vec![false; pw * ph];
    let mut value = vec![0.0; pw * ph];
    let mut output = vec![0_i32; pw * ph];
    for row in 0..h {
        for col in 0..w {
            let (i, p) = (row * w + col, (row + 1) * pw + col + 1);
            in_mask[p] = mask.is_none_or(|m| m.as_slice()[i]);
            value[p] = image.as_slice()[i];
            output[p] = if in_mask[p] { markers.as_slice()[i] } else { 0 };
        }
    }
    let pwi = pw as isize;
    let four = [-pwi, -1, 1, pwi];
    let eight = [-pwi, -1, 1, pwi, -pwi - 1, -pwi + 1, pwi - 1, pwi + 1];
    let offsets: &[isize] = match connectivity {
        Connectivity::Four => &four,
        Connectivity::Eight => &eight,
    };
    let mut heap = Heap { items: Vec::with_capacity(w * h) };
    for (p, &label) in output.iter().enumerate() {
        if label != 0 {
            heap.push(Item { value: value[p], age: 0, index: p });
        }
    }
    let mut age = 1_u64;
    while let Some(elem) = heap.pop() {
        for &off in offsets {
            // In bounds: popped cells are inside the padding, whose cells are never in the mask.
            let n = (elem.index as isize + off) as usize;
            if !in_mask[n] || output[n] != 0 {
                continue;
            }
            age += 1;
            output[n] = output[elem.index];
            heap.push(Item { value: value[n].max(elem.value), age, index: n });
        }
    }
    let mut labels = Vec::with_capacity(w * h);
    for row in 0..h {
        labels.extend_from_slice(&output[(row + 1) * pw + 1..(row + 1) * pw + 1 + w]);
    }
    Ok(image.with_cells(labels))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_basins_split_at_the_ridge() {
        // 1-D valley profile with a ridge at col 4; markers in each valley.
        let Ok(image) = Grid::from_vec(9, 1, 1.0, vec![1.0, 0.0, 1.0, 2.0, 5.0, 2.0, 1.0, 0.0, 1.0]) else { panic!("grid") };
        let mut m = vec![0; 9];
        m[1] = 1;
        m[7] = 2;
        let Ok(markers) = Grid::from_vec(9, 1, 1.0, m) else { panic!("grid") };
        let Ok(l) = watershed(&image, &markers, None, Connectivity::Four) else { panic!("watershed") };
        assert_eq!(l.as_slice(), &[1, 1, 1, 1, 1, 2, 2, 2, 2]);
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        let Ok(image) = Grid::new(3, 2, 1.0, 0.0) else { panic!("grid") };
        let Ok(markers) = Grid::new(2, 3, 1.0, 0) else { panic!("grid") };
        assert!(matches!(watershed(&image, &markers, None, Connectivity::Four), Err(WatershedError::Grid(_))));
        let mut nan = image.clone();
        nan[(1, 2)] = f64::NAN;
        let Ok(markers) = Grid::new(3, 2, 1.0, 0) else { panic!("grid") };
        assert_eq!(watershed(&nan, &markers, None, Connectivity::Four), Err(WatershedError::NonFiniteImage { row: 1, col: 2 }));
    }
}
