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
    #[error("a {width} x {height} image has more cells than the watershed's 32-bit queue indices hold")]
    TooLarge { width: usize, height: usize },
}

/// A queue entry: `(value, age)` order-preserving in the high 96 bits (the value's bits mapped
/// so unsigned order is float order, then a 32-bit age), the padded cell index in the low 32.
/// Two entries compare by `key >> 32` only: the index never breaks a tie, as in skimage.
#[derive(Debug, Clone, Copy)]
struct Item {
    key: u128,
}

impl Item {
    fn new(value: f64, age: u32, index: u32) -> Self {
        // +0.0 turns -0.0 into 0.0, which `<` treats as equal; then flip so that unsigned order
        // of the bits is the float order (finite values only: the caller rejects the rest).
        let bits = (value + 0.0).to_bits();
        let ordered = if bits >> 63 == 1 { !bits } else { bits | 1 << 63 };
        Self { key: u128::from(ordered) << 64 | u128::from(age) << 32 | u128::from(index) }
    }

    fn value(self) -> f64 {
        let ordered = (self.key >> 64) as u64;
        f64::from_bits(if ordered >> 63 == 1 { ordered & !(1 << 63) } else { !ordered })
    }

    fn index(self) -> usize {
        (self.key & 0xffff_ffff) as usize
    }
}

#[inline]
fn smaller(a: Item, b: Item) -> bool {
    a.key >> 32 < b.key >> 32
}

/// skimage's `heap_general.pxi` heap (same sift order, so equal keys pop identically); sifts
/// move a hole instead of swapping, which places every item where the swaps would.
struct Heap {
    items: Vec<Item>,
}

impl Heap {
    fn push(&mut self, item: Item) {
        let mut child = self.items.len();
        self.items.push(item);
        while child > 0 {
            let parent = (child - 1) / 2;
            if !smaller(item, self.items[parent]) {
                break;
            }
            self.items[child] = self.items[parent];
            child = parent;
        }
        self.items[child] = item;
    }

    fn pop(&mut self) -> Option<Item> {
        let top = *self.items.first()?;
        let Some(last) = self.items.pop() else { return Some(top) };
        let len = self.items.len();
        if len == 0 {
            return Some(top);
        }
        // skimage swaps the last item to the root and sifts it down: at each level the smaller
        // child moves up while it is smaller than the sifted item. skimage takes the right child
        // only when it is smaller than the left one and than the sifted item, which is the same
        // as: the child = right if right < left else left (chosen without a branch), moved up
        // if child < sifted.
        let mut i = 0;
        loop {
            let l = 2 * i + 1;
            if l >= len {
                break;
            }
            let r = l + 1;
            let child = l + usize::from(r < len && smaller(self.items[r.min(len - 1)], self.items[l]));
            if !smaller(self.items[child], last) {
                break;
            }
            self.items[i] = self.items[child];
            i = child;
        }
        self.items[i] = last;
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
    // Ages count pushes (at most one per cell), indices address the padded grid: both u32.
    if u32::try_from(pw.saturating_mul(ph)).is_err() {
        return Err(WatershedError::TooLarge { width: w, height: h });
    }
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
            heap.push(Item::new(value[p], 0, p as u32));
        }
    }
    let mut age = 1_u32;
    while let Some(elem) = heap.pop() {
        let (index, elem_value) = (elem.index(), elem.value());
        for &off in offsets {
            // In bounds: popped cells are inside the padding, whose cells are never in the mask.
            let n = (index as isize + off) as usize;
            if !in_mask[n] || output[n] != 0 {
                continue;
            }
            age += 1;
            output[n] = output[index];
            heap.push(Item::new(value[n].max(elem_value), age, n as u32));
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
    fn queue_keys_order_as_value_then_age() {
        let values = [-1e300, -3.5, -1.0, -f64::MIN_POSITIVE, -0.0, 0.0, 1e-310, 2.0, 7.25, 1e300];
        for &a in &values {
            for &b in &values {
                for (age_a, age_b) in [(0, 0), (1, 2), (5, 3)] {
                    let (x, y) = (Item::new(a, age_a, 9), Item::new(b, age_b, 4));
                    assert_eq!(smaller(x, y), a < b || (a == b && age_a < age_b), "{a} age {age_a} vs {b} age {age_b}");
                }
            }
            assert_eq!(Item::new(a, 3, 77).value(), a + 0.0);
            assert_eq!(Item::new(a, 3, 77).index(), 77);
        }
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
