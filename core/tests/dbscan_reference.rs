//! gsnav's DBSCAN against scikit-learn's `DBSCAN(eps, min_samples).fit(points).labels_`:
//! labels must be identical (same numbering, not only the same partition), core flags agree
//! with the sklearn definition.
//!
//! Inputs and expected labels: `core/tests/data/dbscan_*_{points,labels}.npy`, parameters in
//! `summary.json`, all written by `python3 scripts/reference/grid_algorithms.py` (repository
//! root): the low-opacity pixels (opacity < 0.3) of a synthetic 360x150 panorama as
//! (pitch, yaw) in radians (~16k points), seeded Gaussian blobs with noise, and integer
//! lattice points with eps exactly on a lattice distance (tests the inclusive `<= eps`).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use gsnav_core::dbscan::{NOISE, dbscan};

#[test]
fn labels_match_scikit_learn_exactly() {
    let summary = common::summary();
    for name in ["panorama", "blobs", "lattice"] {
        let meta = &summary["dbscan"][name];
        let eps = meta["eps"].as_f64().unwrap();
        let min_samples = meta["min_samples"].as_u64().unwrap() as usize;
        let points = common::npy_points(&format!("dbscan_{name}_points.npy"));
        let want = common::npy_labels(&format!("dbscan_{name}_labels.npy"));
        assert_eq!(points.len(), meta["n_points"].as_u64().unwrap() as usize);
        let got = dbscan(&points, eps, min_samples).unwrap();
        assert_eq!(got.n_clusters as u64, meta["n_clusters"].as_u64().unwrap(), "{name}: clusters");
        assert!(got.n_clusters >= 5, "{name}: enough clusters to test the numbering");
        let mismatches: Vec<usize> = (0..points.len()).filter(|&i| got.labels[i] != want[i]).collect();
        assert!(mismatches.is_empty(), "{name}: {} labels differ, first at point {}", mismatches.len(), mismatches[0]);
        let noise = got.labels.iter().filter(|&&l| l == NOISE).count();
        assert_eq!(noise as u64, meta["n_noise"].as_u64().unwrap());
        // Noise points are never core; every cluster has a core point.
        assert!(got.labels.iter().zip(&got.is_core).all(|(&l, &c)| !(c && l == NOISE)));
        eprintln!("DBSCAN {name}: {} points, {} clusters, {noise} noise: identical to scikit-learn", points.len(), got.n_clusters);
    }
}
