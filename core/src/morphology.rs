//! Binary morphology with disk footprints, as L3MVN uses it (`skimage.morphology.disk` and
//! `binary_dilation`, cells outside the grid counting as false).

use crate::grid::Grid;

/// Offsets `(d_row, d_col)` of `skimage.morphology.disk(radius)`: all with
/// `d_row^2 + d_col^2 <= radius^2`.
#[must_use]
pub fn disk_offsets(radius_cells: usize) -> Vec<(isize, isize)> {
    let r = radius_cells as isize;
    let mut offsets = Vec::new();
    for dr in -r..=r {
        for dc in -r..=r {
            if dr * dr + dc * dc <= r * r {
                offsets.push((dr, dc));
            }
        }
    }
    offsets
}

/// Binary dilation of `grid` by a disk of `radius_cells` (a cell is set when any set cell lies
/// within the disk around it). Matches `skimage.morphology.binary_dilation(grid, disk(radius))`.
#[must_use]
pub fn dilate_disk(grid: &Grid<bool>, radius_cells: usize) -> Grid<bool> {
    let (w, h) = (grid.width() as isize, grid.height() as isize);
    let r = radius_cells as isize;
    // Per row offset: the half-width of the disk's chord.
    let half_width: Vec<isize> = (-r..=r).map(|dr| (0..=r).rev().find(|dc| dr * dr + dc * dc <= r * r).unwrap_or(0)).collect();
    let src = grid.as_slice();
    let mut out = grid.filled_like(false);
    let dst = out.as_mut_slice();
    for row in 0..h {
        for col in 0..w {
            if !src[(row * w + col) as usize] {
                continue;
            }
            for (k, dr) in (-r..=r).enumerate() {
                let rr = row + dr;
                if rr < 0 || rr >= h {
                    continue;
                }
                let c0 = (col - half_width[k]).max(0);
                let c1 = (col + half_width[k]).min(w - 1);
                dst[(rr * w + c0) as usize..=(rr * w + c1) as usize].fill(true);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disk_three_has_skimage_shape() {
        // skimage.morphology.disk(3).sum() == 29; disk(10).sum() == 317.
        assert_eq!(disk_offsets(3).len(), 29);
        assert_eq!(disk_offsets(10).len(), 317);
        assert_eq!(disk_offsets(0), vec![(0, 0)]);
    }

    #[test]
    fn dilation_of_one_cell_is_the_disk_clipped_to_the_grid() {
        let Ok(mut g) = Grid::new(9, 7, 1.0, false) else { panic!("grid") };
        g[(1, 2)] = true;
        let d = dilate_disk(&g, 3);
        for row in 0..7 {
            for col in 0..9 {
                let (dr, dc) = (row as isize - 1, col as isize - 2);
                assert_eq!(d[(row, col)], dr * dr + dc * dc <= 9, "cell ({row}, {col})");
            }
        }
    }
}
