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

/// A float mapped to a `u64` whose unsigned order is the float order (finite values only: the
/// caller rejects the rest); `+ 0.0` turns -0.0 into 0.0, which `<` treats as equal.
fn ordered_bits(value: f64) -> u64 {
    let bits = (value + 0.0).to_bits();
    if bits >> 63 == 1 { !bits } else { bits | 1 << 63 }
}

/// The inverse of [`ordered_bits`].
#[cfg(test)]
fn from_ordered_bits(ordered: u64) -> f64 {
    f64::from_bits(if ordered >> 63 == 1 { ordered & !(1 << 63) } else { !ordered })
}

/// A queue entry packed as `(value, age, index)` from the high bits down: `value` the
/// [`ordered_bits`] of the priority, `age` the insertion counter, `index` the padded cell in
/// `index_bits` bits (ages use as many: both count at most the padded cells). Two entries
/// compare by `key >> index_bits` only, so the index never breaks a tie, as in skimage.
fn pack(value: u64, age: u32, index: u32, index_bits: u32) -> u128 {
    u128::from(value) << (2 * index_bits) | u128::from(age) << index_bits | u128::from(index)
}

/// skimage's `heap_general.pxi` heap (same sift order, so equal keys pop identically); sifts
/// move a hole instead of swapping, which places every item where the swaps would.
struct Heap {
    items: Vec<u128>,
    /// Keys compare by `key >> shift` (the index bits).
    shift: u32,
}

impl Heap {
    #[inline]
    fn smaller(&self, a: u128, b: u128) -> bool {
        a >> self.shift < b >> self.shift
    }

    fn push(&mut self, item: u128) {
        let mut child = self.items.len();
        self.items.push(item);
        while child > 0 {
            let parent = (child - 1) / 2;
            if !self.smaller(item, self.items[parent]) {
                break;
            }
            self.items[child] = self.items[parent];
            child = parent;
        }
        self.items[child] = item;
    }

    fn pop(&mut self) -> Option<u128> {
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
            let child = l + usize::from(r < len && self.smaller(self.items[r.min(len - 1)], self.items[l]));
            if !self.smaller(self.items[child], last) {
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
    if let Some(i) = image.as_slice().iter().position(|v| !v.is_finite()) {
        let (row, col) = image.row_col(i);
        return Err(WatershedError::NonFiniteImage { row, col });
    }
    let mut padded = Padded::new(markers, mask, connectivity, |i| ordered_bits(image.as_slice()[i]))?;
    padded.heap_flood(MarkerAges::Zero);
    Ok(padded.labels(markers))
}

/// The watershed of any image whose values order as `rank` does (a smaller rank is a lower
/// value, equal ranks are equal values), flooded by a bucket queue: one FIFO per rank, which
/// pops in (value, age) order in constant time where a heap takes a logarithm.
///
/// Every rule of [`watershed`] holds but one: markers of equal value pop in row-major order
/// (as if they entered with ages 0, 1, 2, ... instead of skimage's common age 0, whose ties its
/// heap's layout breaks). Labels can therefore differ from skimage's only where markers of
/// different labels share a value and their floods meet; a test checks that they are identical
/// everywhere else, and that the bucket queue equals the heap with those marker ages.
pub fn watershed_ranked(rank: &Grid<u32>, markers: &Grid<i32>, mask: Option<&Grid<bool>>, connectivity: Connectivity) -> Result<Grid<i32>, WatershedError> {
    rank.check_same_shape(markers, "markers")?;
    let max_rank = rank.as_slice().iter().copied().max().unwrap_or(0);
    // One bucket per rank: sparse ranks far above the cell count would cost more buckets than
    // cells; the heap with the same marker ages gives the same labels (a test checks it).
    if max_rank as usize > 4 * rank.len() + 1024 {
        let mut padded = Padded::new(markers, mask, connectivity, |i| u64::from(rank.as_slice()[i]))?;
        padded.heap_flood(MarkerAges::RowMajor);
        return Ok(padded.labels(markers));
    }
    let mut padded = Padded::new(markers, mask, connectivity, |i| rank.as_slice()[i])?;
    padded.bucket_flood(max_rank);
    Ok(padded.labels(markers))
}

/// How markers enter the heap flood.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum MarkerAges {
    /// All at age 0 (skimage).
    Zero,
    /// Ages 0, 1, 2, ... in row-major order ([`watershed_ranked`]'s rule).
    RowMajor,
}

/// The grids a flood works on, padded by one cell of mask = false (as skimage pads) so
/// neighbours never leave the grid.
struct Padded<V> {
    width: usize,
    height: usize,
    in_mask: Vec<bool>,
    /// Order-preserving values.
    values: Vec<V>,
    /// Labels (markers to start with).
    output: Vec<i32>,
    offsets: Vec<isize>,
    /// Bits of a padded cell index.
    index_bits: u32,
}

impl<V: Copy + Default> Padded<V> {
    fn new(markers: &Grid<i32>, mask: Option<&Grid<bool>>, connectivity: Connectivity, value: impl Fn(usize) -> V) -> Result<Self, WatershedError> {
        if let Some(mask) = mask {
            markers.check_same_shape(mask, "mask")?;
        }
        let (w, h) = (markers.width(), markers.height());
        let pw = w + 2;
        // Ages count pushes (at most one per cell), indices address the padded grid: both u32.
        let cells = pw.saturating_mul(h + 2);
        if u32::try_from(cells).is_err() {
            return Err(WatershedError::TooLarge { width: w, height: h });
        }
        let mut in_mask = vec![false; cells];
        let mut values = vec![V::default(); cells];
        let mut output = vec![0_i32; cells];
        for row in 0..h {
            for col in 0..w {
                let (i, p) = (row * w + col, (row + 1) * pw + col + 1);
                in_mask[p] = mask.is_none_or(|m| m.as_slice()[i]);
                values[p] = value(i);
                output[p] = if in_mask[p] { markers.as_slice()[i] } else { 0 };
            }
        }
        let pwi = pw as isize;
        let offsets = match connectivity {
            Connectivity::Four => vec![-pwi, -1, 1, pwi],
            Connectivity::Eight => vec![-pwi, -1, 1, pwi, -pwi - 1, -pwi + 1, pwi - 1, pwi + 1],
        };
        Ok(Self { width: w, height: h, in_mask, values, output, offsets, index_bits: usize::BITS - cells.leading_zeros() })
    }

    /// Labels popped cell `index`'s unlabelled in-mask neighbours with its label and hands
    /// each to `push`. In bounds: popped cells lie inside the padding, which is never in the
    /// mask.
    #[inline]
    fn spread(&mut self, index: usize, mut push: impl FnMut(usize)) {
        for &off in &self.offsets {
            let n = (index as isize + off) as usize;
            if self.in_mask[n] && self.output[n] == 0 {
                self.output[n] = self.output[index];
                push(n);
            }
        }
    }

    /// The unpadded labels, shaped like `like`.
    fn labels(&self, like: &Grid<i32>) -> Grid<i32> {
        let pw = self.width + 2;
        let mut labels = Vec::with_capacity(self.width * self.height);
        for row in 0..self.height {
            labels.extend_from_slice(&self.output[(row + 1) * pw + 1..(row + 1) * pw + 1 + self.width]);
        }
        like.with_cells(labels)
    }
}

impl Padded<u64> {
    /// The priority flood with skimage's heap.
    fn heap_flood(&mut self, marker_ages: MarkerAges) {
        let bits = self.index_bits;
        let mut heap = Heap { items: Vec::with_capacity(self.in_mask.len() / 4), shift: bits };
        let mut age = 0_u32;
        for (p, &label) in self.output.iter().enumerate() {
            if label != 0 {
                heap.push(pack(self.values[p], age, p as u32, bits));
                if marker_ages == MarkerAges::RowMajor {
                    age += 1;
                }
            }
        }
        age += 1;
        while let Some(elem) = heap.pop() {
            let index = (elem & ((1 << bits) - 1)) as usize;
            let elem_value = (elem >> (2 * bits)) as u64;
            let values = std::mem::take(&mut self.values);
            self.spread(index, |n| {
                age += 1;
                heap.push(pack(values[n].max(elem_value), age, n as u32, bits));
            });
            self.values = values;
        }
    }
}

impl Padded<u32> {
    /// The priority flood with a bucket queue over values `0 ..= max_value`: FIFO lists
    /// threaded through `next` (each cell enters once). Pushed values are never below the
    /// popped one, so the lowest non-empty bucket only moves up.
    fn bucket_flood(&mut self, max_value: u32) {
        const NONE: u32 = u32::MAX;
        let buckets = max_value as usize + 1;
        let (mut head, mut tail) = (vec![NONE; buckets], vec![NONE; buckets]);
        let mut next = vec![NONE; self.in_mask.len()];
        let push = |bucket: usize, cell: usize, head: &mut [u32], tail: &mut [u32], next: &mut [u32]| {
            if tail[bucket] == NONE {
                head[bucket] = cell as u32;
            } else {
                next[tail[bucket] as usize] = cell as u32;
            }
            tail[bucket] = cell as u32;
        };
        for (p, &label) in self.output.iter().enumerate() {
            if label != 0 {
                push(self.values[p] as usize, p, &mut head, &mut tail, &mut next);
            }
        }
        let mut current = 0;
        while current < buckets {
            let cell = head[current];
            if cell == NONE {
                current += 1;
                continue;
            }
            head[current] = next[cell as usize];
            if head[current] == NONE {
                tail[current] = NONE;
            }
            let values = std::mem::take(&mut self.values);
            self.spread(cell as usize, |n| push((values[n] as usize).max(current), n, &mut head, &mut tail, &mut next));
            self.values = values;
        }
    }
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
                    let heap = Heap { items: Vec::new(), shift: 7 };
                    let (x, y) = (pack(ordered_bits(a), age_a, 9, 7), pack(ordered_bits(b), age_b, 4, 7));
                    assert_eq!(heap.smaller(x, y), a < b || (a == b && age_a < age_b), "{a} age {age_a} vs {b} age {age_b}");
                }
            }
            assert_eq!(from_ordered_bits((pack(ordered_bits(a), 3, 77, 7) >> 14) as u64), a + 0.0);
            assert_eq!(pack(ordered_bits(a), 3, 77, 7) & 127, 77);
        }
    }

    fn grid<T>(w: usize, h: usize, v: Vec<T>) -> Grid<T> {
        Grid::from_vec(w, h, 1.0, v).unwrap_or_else(|_| panic!("grid"))
    }

    /// Random integer images with few levels (many ties), random markers of few labels, random
    /// masks, from a seeded LCG.
    fn random_case(seed: u64) -> (Grid<u32>, Grid<i32>, Grid<bool>) {
        let mut state = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        let mut next = |n: u64| {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (state >> 33) % n
        };
        let (w, h) = (3 + next(30) as usize, 3 + next(30) as usize);
        let levels = 1 + next(6) as u32;
        let rank: Vec<u32> = (0..w * h).map(|_| next(u64::from(levels)) as u32).collect();
        let markers: Vec<i32> = (0..w * h).map(|_| if next(12) == 0 { 1 + next(4) as i32 } else { 0 }).collect();
        let mask: Vec<bool> = (0..w * h).map(|_| next(8) != 0).collect();
        (grid(w, h, rank), grid(w, h, markers), grid(w, h, mask))
    }

    #[test]
    fn the_bucket_queue_equals_the_heap_with_row_major_marker_ages() {
        for seed in 0..300 {
            let (rank, markers, mask) = random_case(seed);
            for connectivity in [Connectivity::Four, Connectivity::Eight] {
                for mask in [None, Some(&mask)] {
                    let Ok(got) = watershed_ranked(&rank, &markers, mask, connectivity) else { panic!("ranked") };
                    let Ok(mut reference) = Padded::new(&markers, mask, connectivity, |i| u64::from(rank.as_slice()[i])) else { panic!("padded") };
                    reference.heap_flood(MarkerAges::RowMajor);
                    assert_eq!(got, reference.labels(&markers), "seed {seed} {connectivity:?} mask {}", mask.is_some());
                }
            }
        }
    }

    #[test]
    fn sparse_ranks_take_the_heap_and_label_alike() {
        // Ranks spread far beyond the cell count (the same order, scaled) take the heap; the
        // labels must not change.
        for seed in 0..60 {
            let (rank, markers, mask) = random_case(seed);
            let spread = rank.map(|&r| r * 1_000_003);
            assert!(spread.as_slice().iter().copied().max().unwrap_or(0) as usize > 4 * rank.len() + 1024 || rank.as_slice().iter().all(|&r| r == 0));
            for connectivity in [Connectivity::Four, Connectivity::Eight] {
                let Ok(a) = watershed_ranked(&rank, &markers, Some(&mask), connectivity) else { panic!("dense") };
                let Ok(b) = watershed_ranked(&spread, &markers, Some(&mask), connectivity) else { panic!("sparse") };
                assert_eq!(a, b, "seed {seed} {connectivity:?}");
            }
        }
    }

    #[test]
    fn the_bucket_queue_equals_skimage_order_unless_markers_of_two_labels_tie() {
        let (mut untied, mut differing) = (0, 0);
        for seed in 0..300 {
            let (rank, markers, mask) = random_case(seed);
            let Ok(got) = watershed_ranked(&rank, &markers, Some(&mask), Connectivity::Four) else { panic!("ranked") };
            let Ok(skimage) = watershed(&rank.map(|&r| f64::from(r)), &markers, Some(&mask), Connectivity::Four) else { panic!("watershed") };
            let mut labels_at = std::collections::BTreeMap::<u32, std::collections::BTreeSet<i32>>::new();
            for i in 0..rank.len() {
                if markers.as_slice()[i] != 0 && mask.as_slice()[i] {
                    labels_at.entry(rank.as_slice()[i]).or_default().insert(markers.as_slice()[i]);
                }
            }
            if labels_at.values().all(|l| l.len() == 1) {
                untied += 1;
                assert_eq!(got, skimage, "seed {seed}");
            } else {
                differing += usize::from(got != skimage);
            }
        }
        // Both kinds occur, and skimage's heap order does decide some tied cases.
        assert!(untied >= 20, "only {untied} untied cases");
        assert!(differing >= 1, "no tied case differs: the rule is not exercised");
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
