//! gsnav's watershed against `skimage.segmentation.watershed(image, markers, connectivity=c,
//! mask=...)` for c = 1 (4-neighbours, skimage's default) and 2 (8-neighbours): labels must be
//! identical.
//!
//! Inputs and expected labels: `core/tests/data/watershed_*.npy`, written by
//! `python3 scripts/reference/grid_algorithms.py` (repository root): a small integer image with
//! many ties (with and without a mask), a constant plateau (pure FIFO tie-breaking between
//! markers), and -EDT of a habitat top-down grid masked to its navigable cells with 12 seeded
//! markers (the frontier-clustering use). The habitat case computes -EDT with gsnav's EDT,
//! which `edt_reference.rs` checks equals scipy's bit for bit.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use gsnav_core::Grid;
use gsnav_core::edt::distance_transform_cells;
use gsnav_core::watershed::{Connectivity, watershed};

fn assert_same_labels(what: &str, got: &Grid<i32>, want: &Grid<i32>) {
    assert!(got.same_shape(want), "{what}: shape");
    let diff: Vec<(usize, usize)> = (0..got.len()).filter(|&i| got.as_slice()[i] != want.as_slice()[i]).map(|i| got.row_col(i)).collect();
    assert!(diff.is_empty(), "{what}: {} cells differ, first {:?}", diff.len(), diff.first());
    let labels: std::collections::BTreeSet<i32> = want.as_slice().iter().copied().collect();
    assert!(labels.len() >= 3, "{what}: too few labels to be a test");
}

const CONNECTIVITIES: [(u8, Connectivity); 2] = [(1, Connectivity::Four), (2, Connectivity::Eight)];

#[test]
fn small_image_with_ties_matches_skimage() {
    let image = common::npy_f64("watershed_small_image.npy", 1.0);
    let markers = common::npy_i32("watershed_small_markers.npy");
    let mask = common::npy_bool("watershed_small_mask.npy");
    for (c, conn) in CONNECTIVITIES {
        let got = watershed(&image, &markers, Some(&mask), conn).unwrap();
        assert_same_labels(&format!("small masked c{c}"), &got, &common::npy_i32(&format!("watershed_small_labels_c{c}.npy")));
        let got = watershed(&image, &markers, None, conn).unwrap();
        assert_same_labels(&format!("small c{c}"), &got, &common::npy_i32(&format!("watershed_small_nomask_labels_c{c}.npy")));
    }
}

#[test]
fn plateau_splits_like_skimage() {
    let markers = common::npy_i32("watershed_plateau_markers.npy");
    let image = markers.map(|_| 0.0);
    for (c, conn) in CONNECTIVITIES {
        let got = watershed(&image, &markers, None, conn).unwrap();
        assert_same_labels(&format!("plateau c{c}"), &got, &common::npy_i32(&format!("watershed_plateau_labels_c{c}.npy")));
    }
}

#[test]
fn habitat_negative_edt_matches_skimage() {
    let Some(nav) = common::habitat_topdown("17DRP5sb8fy", 0.05) else { return };
    let image = distance_transform_cells(&nav).map(|d| -d);
    let markers = common::npy_i32("watershed_17DRP5sb8fy_markers.npy");
    for (c, conn) in CONNECTIVITIES {
        let got = watershed(&image, &markers, Some(&nav), conn).unwrap();
        assert_same_labels(&format!("17DRP5sb8fy c{c}"), &got, &common::npy_i32(&format!("watershed_17DRP5sb8fy_labels_c{c}.npy")));
    }
}
