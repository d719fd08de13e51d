//! Exact Euclidean distance transform (Meijster, Roerdink and Hesselink 2000), in integer
//! arithmetic: every distance is the square root of an exact integer, as in
//! `scipy.ndimage.distance_transform_edt`.

use crate::grid::Grid;

/// Distance, in cells, from each `true` (foreground) cell to the nearest `false` (background)
/// cell; background cells get 0. Equivalent to `scipy.ndimage.distance_transform_edt(grid)`.
/// When the grid has no background cell at all, every cell is `f64::INFINITY` (scipy's output
/// is not meaningful there).
#[must_use]
pub fn distance_transform_cells(foreground: &Grid<bool>) -> Grid<f64> {
    match squared_distances_cells(foreground) {
        Some(squared) => squared.map(|&d| f64::from(d).sqrt()),
        None => foreground.filled_like(f64::INFINITY),
    }
}

/// [`distance_transform_cells`] times the grid's cell size: metres.
#[must_use]
pub fn distance_transform_m(foreground: &Grid<bool>) -> Grid<f64> {
    let cell = foreground.cell_size_m();
    distance_transform_cells(foreground).map(|d| d * cell)
}

/// Squared distance in cells to the nearest background cell (`None` when the grid has none).
#[must_use]
pub fn squared_distance_transform_cells(foreground: &Grid<bool>) -> Grid<Option<u64>> {
    match squared_distances_cells(foreground) {
        Some(squared) => squared.map(|&d| Some(u64::from(d))),
        None => foreground.filled_like(None),
    }
}

/// Squared distance in cells from each cell to the nearest background cell, or `None` when
/// the grid has no background cell at all (then no distance is finite). Exact on grids up to
/// 46340 cells a side, whose squared distances fit a `u32` (farther ones would saturate at
/// `u32::MAX`); one `u32` buffer holds the column pass and then the result.
#[must_use]
pub fn squared_distances_cells(foreground: &Grid<bool>) -> Option<Grid<u32>> {
    if foreground.as_slice().iter().all(|&f| f) {
        return None;
    }
    let (w, h) = (foreground.width(), foreground.height());
    let fg = foreground.as_slice();
    // Larger than any real distance along a column or row, small enough that inf^2 sums fit.
    let inf = u32::try_from(w + h).unwrap_or(u32::MAX);
    // Phase 1: per column, distance to the nearest background cell in that column; swept a row
    // at a time (every column at once) so the loops run along memory and vectorise.
    let mut out = vec![0_u32; w * h];
    for (o, &f) in out[..w].iter_mut().zip(&fg[..w]) {
        *o = if f { inf } else { 0 };
    }
    for row in 1..h {
        let (above, rest) = out.split_at_mut(row * w);
        let above = &above[(row - 1) * w..];
        for ((o, &f), &a) in rest[..w].iter_mut().zip(&fg[row * w..(row + 1) * w]).zip(above) {
            *o = if f { a.saturating_add(1).min(inf) } else { 0 };
        }
    }
    for row in (0..h.saturating_sub(1)).rev() {
        let (upto, below) = out.split_at_mut((row + 1) * w);
        for (o, &b) in upto[row * w..].iter_mut().zip(&below[..w]) {
            *o = (*o).min(b.saturating_add(1));
        }
    }
    // Phase 2: per row, the lower envelope of the parabolas (x - i)^2 + g(i)^2, from a copy of
    // the row's column distances g into the row itself; in i32 where every sum fits (sides
    // summing to at most 30000 cells: (w - 1)^2 + inf^2 < 2^31), which divides faster.
    if w + h <= 30_000 {
        envelope_rows::<i32>(&mut out, w);
    } else {
        envelope_rows::<i64>(&mut out, w);
    }
    Some(foreground.with_cells(out))
}

/// The integer type of the envelope arithmetic.
trait EnvelopeInt: Copy + Ord + std::ops::Add<Output = Self> + std::ops::Sub<Output = Self> + std::ops::Mul<Output = Self> {
    const ONE: Self;
    fn of(v: usize) -> Self;
    fn of_u32(v: u32) -> Self;
    fn div_euclid(self, by: Self) -> Self;
    fn to_u32(self) -> u32;
}

impl EnvelopeInt for i32 {
    const ONE: Self = 1;
    fn of(v: usize) -> Self {
        v as i32
    }
    fn of_u32(v: u32) -> Self {
        v as i32
    }
    fn div_euclid(self, by: Self) -> Self {
        i32::div_euclid(self, by)
    }
    fn to_u32(self) -> u32 {
        self as u32
    }
}

impl EnvelopeInt for i64 {
    const ONE: Self = 1;
    fn of(v: usize) -> Self {
        v as i64
    }
    fn of_u32(v: u32) -> Self {
        i64::from(v)
    }
    fn div_euclid(self, by: Self) -> Self {
        i64::div_euclid(self, by)
    }
    fn to_u32(self) -> u32 {
        u32::try_from(self).unwrap_or(u32::MAX)
    }
}

/// Meijster's second phase over every `w`-cell row of `rows`, in place: column distances in,
/// squared distances out.
fn envelope_rows<I: EnvelopeInt>(rows: &mut [u32], w: usize) {
    let mut g2 = vec![I::of(0); w];
    let mut s = vec![0_usize; w];
    let mut t = vec![I::of(0); w];
    let w_i = I::of(w);
    for row in rows.chunks_exact_mut(w) {
        for (g2, &g) in g2.iter_mut().zip(row.iter()) {
            *g2 = I::of_u32(g) * I::of_u32(g);
        }
        let f = |x: I, i: usize| (x - I::of(i)) * (x - I::of(i)) + g2[i];
        let sep = |i: usize, u: usize| {
            let (i_, u_) = (I::of(i), I::of(u));
            (u_ * u_ - i_ * i_ + g2[u] - g2[i]).div_euclid(I::of(2) * (u_ - i_))
        };
        let mut q: isize = 0;
        s[0] = 0;
        t[0] = I::of(0);
        for u in 1..w {
            while q >= 0 && f(t[q as usize], s[q as usize]) > f(t[q as usize], u) {
                q -= 1;
            }
            if q < 0 {
                q = 0;
                s[0] = u;
            } else {
                let wv = I::ONE + sep(s[q as usize], u);
                if wv < w_i {
                    q += 1;
                    s[q as usize] = u;
                    t[q as usize] = wv;
                }
            }
        }
        for u in (0..w).rev() {
            // Finite: some column holds a background cell, and its parabola, at most
            // (w - 1)^2 + (h - 1)^2, lies below every column's without one (at least inf^2).
            row[u] = f(I::of(u), s[q as usize]).to_u32();
            if I::of(u) == t[q as usize] {
                q -= 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force over all background cells.
    fn brute(fg: &Grid<bool>) -> Vec<Option<u64>> {
        let (w, h) = (fg.width(), fg.height());
        (0..w * h)
            .map(|i| {
                let (r, c) = (i / w, i % w);
                (0..w * h)
                    .filter(|&j| !fg.as_slice()[j])
                    .map(|j| {
                        let (dr, dc) = ((j / w) as i64 - r as i64, (j % w) as i64 - c as i64);
                        (dr * dr + dc * dc) as u64
                    })
                    .min()
            })
            .collect()
    }

    #[test]
    fn matches_brute_force_on_pseudo_random_grids() {
        let mut state = 12345_u64;
        for (w, h, p) in [(1, 1, 50), (1, 9, 30), (11, 1, 30), (13, 7, 20), (17, 19, 5), (8, 8, 100), (9, 5, 0)] {
            let cells = (0..w * h)
                .map(|_| {
                    state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
                    (state >> 33) % 100 >= p
                })
                .collect();
            let Ok(g) = Grid::from_vec(w, h, 1.0, cells) else { panic!("grid") };
            assert_eq!(squared_distance_transform_cells(&g).as_slice(), brute(&g).as_slice(), "{w}x{h} p={p}");
        }
    }

    #[test]
    fn the_i64_envelope_equals_the_i32_one() {
        // Grids with sides summing past 30000 cells take the i64 path; its arithmetic must
        // agree with the i32 path (itself checked by brute force above) wherever both fit.
        let mut state = 99_u64;
        for w in [1, 2, 7, 40, 333] {
            let rows: Vec<u32> = (0..w * 5)
                .map(|_| {
                    state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
                    ((state >> 40) % 60) as u32
                })
                .collect();
            let (mut narrow, mut wide) = (rows.clone(), rows);
            envelope_rows::<i32>(&mut narrow, w);
            envelope_rows::<i64>(&mut wide, w);
            assert_eq!(narrow, wide, "width {w}");
        }
    }
}
