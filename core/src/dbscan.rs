//! DBSCAN on 2-D points with a uniform-grid neighbour search, giving the same labels as
//! scikit-learn's `DBSCAN(eps, min_samples).fit(points).labels_` (Euclidean metric).
//!
//! scikit-learn's semantics, which this follows exactly:
//! - neighbours of a point are the points at distance `<= eps`, the point itself included (its
//!   KD-tree compares squared distances, `dx*dx + dy*dy <= eps*eps`, as done here);
//! - a point is core when it has at least `min_samples` neighbours;
//! - clusters are numbered in order of their lowest-index core point (`dbscan_inner` scans the
//!   points in index order and floods a cluster from each unlabelled core point);
//! - a border point (not core, within `eps` of a core point) takes the label of the first
//!   cluster flooded that reaches it, i.e. the lowest-numbered cluster with a core point within
//!   `eps`; the flood order inside a cluster does not change any label;
//! - everything else is noise, [`NOISE`] (-1).
//!
//! So labels match scikit-learn's exactly, not only up to a permutation.

use thiserror::Error;

/// Label of points in no cluster.
pub const NOISE: i32 = -1;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum DbscanError {
    #[error("eps must be finite and > 0, got {0}")]
    BadEps(f64),
    #[error("min_samples must be at least 1")]
    BadMinSamples,
    #[error("point {index} is not finite")]
    NonFinitePoint { index: usize },
}

/// Labels and core flags of one DBSCAN run.
#[derive(Debug, Clone, PartialEq)]
pub struct DbscanResult {
    /// Per point: cluster id `0..n_clusters`, or [`NOISE`].
    pub labels: Vec<i32>,
    /// Per point: whether it is a core point.
    pub is_core: Vec<bool>,
    pub n_clusters: usize,
}

impl DbscanResult {
    /// Points per cluster, indexed by cluster id.
    #[must_use]
    pub fn cluster_sizes(&self) -> Vec<usize> {
        let mut sizes = vec![0; self.n_clusters];
        for &l in &self.labels {
            if l >= 0 {
                sizes[l as usize] += 1;
            }
        }
        sizes
    }
}

/// Points bucketed into square cells of side `>= eps`, so every neighbour of a point lies in
/// the 3x3 cells around its own. Points are copied in cell order for locality.
struct CellIndex {
    /// Start of each cell's run in `sorted` (length `cols * rows + 1`).
    starts: Vec<u32>,
    /// Original point index, in cell order.
    sorted: Vec<u32>,
    /// Coordinates in cell order.
    xy: Vec<[f64; 2]>,
    cell_of: Vec<u32>,
    cols: usize,
    rows: usize,
}

impl CellIndex {
    fn new(points: &[[f64; 2]], eps: f64) -> Self {
        let (mut min, mut max) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in points {
            for k in 0..2 {
                min[k] = min[k].min(p[k]);
                max[k] = max[k].max(p[k]);
            }
        }
        let extent = [max[0] - min[0], max[1] - min[1]];
        // Cells no smaller than eps, and no more than about 2 cells per point.
        let budget = (2 * points.len()).max(16) as f64;
        let mut cell = eps;
        if (extent[0] / cell + 1.0) * (extent[1] / cell + 1.0) > budget {
            cell = cell.max(((extent[0] + cell) * (extent[1] + cell) / budget).sqrt());
            while (extent[0] / cell + 1.0) * (extent[1] / cell + 1.0) > budget {
                cell *= 1.5;
            }
        }
        let cols = (extent[0] / cell) as usize + 1;
        let rows = (extent[1] / cell) as usize + 1;
        let cell_of: Vec<u32> = points
            .iter()
            .map(|p| {
                let cx = (((p[0] - min[0]) / cell) as usize).min(cols - 1);
                let cy = (((p[1] - min[1]) / cell) as usize).min(rows - 1);
                (cy * cols + cx) as u32
            })
            .collect();
        let mut starts = vec![0_u32; cols * rows + 1];
        for &c in &cell_of {
            starts[c as usize + 1] += 1;
        }
        for k in 1..starts.len() {
            starts[k] += starts[k - 1];
        }
        let mut fill = starts.clone();
        let mut sorted = vec![0_u32; points.len()];
        for (i, &c) in cell_of.iter().enumerate() {
            sorted[fill[c as usize] as usize] = i as u32;
            fill[c as usize] += 1;
        }
        let xy = sorted.iter().map(|&i| points[i as usize]).collect();
        Self { starts, sorted, xy, cell_of, cols, rows }
    }

    /// Calls `f(sorted position)` for every point within `eps` of `p` (itself included).
    #[inline]
    fn for_each_neighbour(&self, p: [f64; 2], cell: u32, eps2: f64, mut f: impl FnMut(usize)) {
        let (cx, cy) = (cell as usize % self.cols, cell as usize / self.cols);
        let (x0, x1) = (cx.saturating_sub(1), (cx + 1).min(self.cols - 1));
        for y in cy.saturating_sub(1)..=(cy + 1).min(self.rows - 1) {
            let a = self.starts[y * self.cols + x0] as usize;
            let b = self.starts[y * self.cols + x1 + 1] as usize;
            for (k, q) in self.xy[a..b].iter().enumerate() {
                let dx = p[0] - q[0];
                let dy = p[1] - q[1];
                if dx * dx + dy * dy <= eps2 {
                    f(a + k);
                }
            }
        }
    }
}

/// DBSCAN of 2-D `points` with radius `eps` (same unit as the points) and `min_samples`
/// (neighbours within `eps`, the point itself included, for a core point).
pub fn dbscan(points: &[[f64; 2]], eps: f64, min_samples: usize) -> Result<DbscanResult, DbscanError> {
    if !(eps > 0.0) || !eps.is_finite() {
        return Err(DbscanError::BadEps(eps));
    }
    if min_samples == 0 {
        return Err(DbscanError::BadMinSamples);
    }
    if let Some(index) = points.iter().position(|p| !p[0].is_finite() || !p[1].is_finite()) {
        return Err(DbscanError::NonFinitePoint { index });
    }
    let n = points.len();
    if n == 0 {
        return Ok(DbscanResult { labels: Vec::new(), is_core: Vec::new(), n_clusters: 0 });
    }
    let index = CellIndex::new(points, eps);
    let eps2 = eps * eps;
    // Core flags, in sorted order.
    let mut core_sorted = vec![false; n];
    for (s, &orig) in index.sorted.iter().enumerate() {
        let mut count = 0_usize;
        index.for_each_neighbour(index.xy[s], index.cell_of[orig as usize], eps2, |_| count += 1);
        core_sorted[s] = count >= min_samples;
    }
    let mut position = vec![0_u32; n];
    for (s, &orig) in index.sorted.iter().enumerate() {
        position[orig as usize] = s as u32;
    }
    // Flood clusters from unlabelled core points in original index order (dbscan_inner).
    let mut labels_sorted = vec![NOISE; n];
    let mut stack: Vec<usize> = Vec::new();
    let mut n_clusters = 0_i32;
    for i in 0..n {
        let s0 = position[i] as usize;
        if labels_sorted[s0] != NOISE || !core_sorted[s0] {
            continue;
        }
        labels_sorted[s0] = n_clusters;
        stack.push(s0);
        while let Some(s) = stack.pop() {
            let orig = index.sorted[s] as usize;
            index.for_each_neighbour(index.xy[s], index.cell_of[orig], eps2, |t| {
                if labels_sorted[t] == NOISE {
                    labels_sorted[t] = n_clusters;
                    if core_sorted[t] {
                        stack.push(t);
                    }
                }
            });
        }
        n_clusters += 1;
    }
    let mut labels = vec![NOISE; n];
    let mut is_core = vec![false; n];
    for (s, &orig) in index.sorted.iter().enumerate() {
        labels[orig as usize] = labels_sorted[s];
        is_core[orig as usize] = core_sorted[s];
    }
    Ok(DbscanResult { labels, is_core, n_clusters: n_clusters as usize })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_parameters_are_typed_errors() {
        assert_eq!(dbscan(&[[0.0, 0.0]], 0.0, 3), Err(DbscanError::BadEps(0.0)));
        assert!(matches!(dbscan(&[[0.0, 0.0]], f64::NAN, 3), Err(DbscanError::BadEps(_))));
        assert_eq!(dbscan(&[[0.0, 0.0]], 1.0, 0), Err(DbscanError::BadMinSamples));
        assert_eq!(dbscan(&[[0.0, 0.0], [f64::NAN, 1.0]], 1.0, 2), Err(DbscanError::NonFinitePoint { index: 1 }));
        assert_eq!(dbscan(&[], 1.0, 2).map(|r| r.n_clusters), Ok(0));
    }

    #[test]
    fn border_point_goes_to_the_first_cluster_and_eps_is_inclusive() {
        // Two chains of core points with a border point exactly eps from one core of each.
        // Cluster 0 is the one holding point 0; the border point (index 1) is shared.
        let pts = [[0.0, 0.0], [2.0, 0.0], [-0.5, 0.0], [-1.0, 0.0], [-1.5, 0.0], [4.0, 0.0], [4.5, 0.0], [5.0, 0.0], [5.5, 0.0], [3.0, 5.0]];
        let Ok(r) = dbscan(&pts, 2.0, 4) else { panic!("dbscan") };
        assert_eq!(r.labels, vec![0, 0, 0, 0, 0, 1, 1, 1, 1, NOISE]);
        assert_eq!(r.is_core, vec![true, false, true, true, true, true, true, true, true, false]);
        // Same points, the right cluster listed first: the border point follows it.
        let pts2 = [[4.0, 0.0], [2.0, 0.0], [4.5, 0.0], [5.0, 0.0], [5.5, 0.0], [0.0, 0.0], [-0.5, 0.0], [-1.0, 0.0], [-1.5, 0.0]];
        let Ok(r) = dbscan(&pts2, 2.0, 4) else { panic!("dbscan") };
        assert_eq!(r.labels, vec![0, 0, 0, 0, 0, 1, 1, 1, 1]);
    }
}
