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
    let squared = squared_distance_transform_cells(foreground);
    foreground.with_cells(squared.as_slice().iter().map(|&d| d.map_or(f64::INFINITY, |d| (d as f64).sqrt())).collect())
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
    let (w, h) = (foreground.width(), foreground.height());
    let fg = foreground.as_slice();
    // Larger than any real distance along a column or row, small enough that inf^2 sums fit.
    let inf = (w + h) as i64;
    // Phase 1: per column, distance to the nearest background cell in that column; swept a row
    // at a time (every column at once) so the loops run along memory and vectorise.
    let mut g = vec![0_i64; w * h];
    for (o, &f) in g[..w].iter_mut().zip(&fg[..w]) {
        *o = if f { inf } else { 0 };
    }
    for row in 1..h {
        let (above, rest) = g.split_at_mut(row * w);
        let above = &above[(row - 1) * w..];
        for ((o, &f), &a) in rest[..w].iter_mut().zip(&fg[row * w..(row + 1) * w]).zip(above) {
            *o = if f { (1 + a).min(inf) } else { 0 };
        }
    }
    for row in (0..h.saturating_sub(1)).rev() {
        let (upto, below) = g.split_at_mut((row + 1) * w);
        for (o, &b) in upto[row * w..].iter_mut().zip(&below[..w]) {
            *o = (*o).min(1 + b);
        }
    }
    // Phase 2: per row, lower envelope of the parabolas (x - i)^2 + g(i)^2.
    let mut out = vec![None; w * h];
    let mut s = vec![0_usize; w];
    let mut t = vec![0_i64; w];
    let w_i = w as i64;
    for row in 0..h {
        let gr = &g[row * w..(row + 1) * w];
        let f = |x: i64, i: usize| (x - i as i64) * (x - i as i64) + gr[i] * gr[i];
        let sep = |i: usize, u: usize| {
            let (i_, u_) = (i as i64, u as i64);
            (u_ * u_ - i_ * i_ + gr[u] * gr[u] - gr[i] * gr[i]).div_euclid(2 * (u_ - i_))
        };
        let mut q: isize = 0;
        s[0] = 0;
        t[0] = 0;
        for u in 1..w {
            while q >= 0 && f(t[q as usize], s[q as usize]) > f(t[q as usize], u) {
                q -= 1;
            }
            if q < 0 {
                q = 0;
                s[0] = u;
            } else {
                let wv = 1 + sep(s[q as usize], u);
                if wv < w_i {
                    q += 1;
                    s[q as usize] = u;
                    t[q as usize] = wv;
                }
            }
        }
        for u in (0..w).rev() {
            let d = f(u as i64, s[q as usize]);
            out[row * w + u] = (gr[s[q as usize]] < inf).then_some(d as u64);
            if u as i64 == t[q as usize] {
                q -= 1;
            }
        }
    }
    foreground.with_cells(out)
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
}
