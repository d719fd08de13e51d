//! gsnav's exact EDT against `scipy.ndimage.distance_transform_edt`.
//!
//! Expected outputs: `core/tests/data/edt_small.json` and `edt_17DRP5sb8fy.npy`, written by
//! `python3 scripts/reference/grid_algorithms.py` (repository root). The habitat grid itself
//! is read from the shared data set (skipped when absent, outside CI).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use gsnav_core::Grid;
use gsnav_core::edt::{distance_transform_cells, distance_transform_m};

fn assert_matches(what: &str, got: &Grid<f64>, want: &[f64]) {
    assert_eq!(got.len(), want.len(), "{what}: size");
    for (i, (&g, &w)) in got.as_slice().iter().zip(want).enumerate() {
        // Both are sqrt of the same integer: equal to the last bit (1e-12 allows JSON rounding).
        assert!((g - w).abs() <= 1e-12, "{what}: cell {:?}: gsnav {g}, scipy {w}", got.row_col(i));
    }
}

#[test]
fn small_grids_match_scipy() {
    let cases: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(common::data_file("edt_small.json")).unwrap()).unwrap();
    let mut compared = 0;
    for (k, case) in cases.as_array().unwrap().iter().enumerate() {
        let rows = case["input"].as_array().unwrap();
        let (h, w) = (rows.len(), rows[0].as_array().unwrap().len());
        let cells: Vec<bool> = rows.iter().flat_map(|r| r.as_array().unwrap().iter().map(|v| v.as_u64().unwrap() != 0)).collect();
        if cells.iter().all(|&c| c) {
            continue; // no background: scipy's output is not meaningful; gsnav gives infinity
        }
        let grid = Grid::from_vec(w, h, 1.0, cells).unwrap();
        let want: Vec<f64> = case["expected"].as_array().unwrap().iter().flat_map(|r| r.as_array().unwrap().iter().map(|v| v.as_f64().unwrap())).collect();
        assert_matches(&format!("case {k}"), &distance_transform_cells(&grid), &want);
        compared += 1;
    }
    assert_eq!(compared, 4);
}

#[test]
fn habitat_grid_matches_scipy() {
    let Some(nav) = common::habitat_topdown("17DRP5sb8fy", 0.05) else { return };
    let want = common::npy_f64("edt_17DRP5sb8fy.npy", 0.05);
    let got = distance_transform_cells(&nav);
    assert_matches("EDT 17DRP5sb8fy", &got, want.as_slice());
    assert!(want.as_slice().iter().any(|&d| d > 5.0), "grid has some open space");
    // Metres: the same field times the cell size.
    let got_m = distance_transform_m(&nav);
    assert!(got_m.as_slice().iter().zip(want.as_slice()).all(|(&g, &w)| (g - 0.05 * w).abs() < 1e-12));
}

#[test]
fn no_background_gives_infinity() {
    let grid = Grid::new(4, 3, 1.0, true).unwrap();
    assert!(distance_transform_cells(&grid).as_slice().iter().all(|d| d.is_infinite()));
}
