//! gsnav's FMM against scikit-fmm (`skfmm.distance`, order 2, and order 1 on two small cases)
//! and the L3MVN planner field.
//!
//! Expected outputs: `core/tests/data/fmm_*.{json,npy}` and `l3mvn_*.npy`, written by
//! `python3 scripts/reference/grid_algorithms.py` (run from the repository root; pinned
//! versions in its header). Habitat grids are read from the shared data set
//! (`../shared/data/habitat/topdown`); tests needing it are skipped when it is absent (not
//! under CI).
//!
//! gsnav ports scikit-fmm's marcher and heap, so the comparison is to rounding (1e-9 m), far
//! inside the 1% the issue asks for; the REFERENCE section 3 vectors are checked to 1e-4.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use gsnav_core::Grid;
use gsnav_core::fmm::{FmmOrder, PlannerFieldConfig, UNREACHED, distance_from_sources, distance_from_sources_within, planner_distance_cells, signed_distance};

/// Value the script writes for masked / unreached cells.
const UNREACHED_IN_FILE: f64 = -1.0;

/// Compares a gsnav field with scikit-fmm's, cell by cell: the same cells reached, and
/// `|got - want| <= tol_m`. Returns the largest absolute and relative differences.
fn compare(what: &str, got: &Grid<f64>, want: &[f64], reached: &[bool], tol_m: f64) -> (f64, f64) {
    assert_eq!(got.len(), want.len(), "{what}: size");
    let (mut max_abs, mut max_rel) = (0.0_f64, 0.0_f64);
    for (i, ((&g, &w), &r)) in got.as_slice().iter().zip(want).zip(reached).enumerate() {
        let (row, col) = got.row_col(i);
        assert_eq!(g.is_finite(), r, "{what}: cell ({row}, {col}) reached by gsnav: {}, by scikit-fmm: {r}", g.is_finite());
        if r {
            let d = (g - w).abs();
            assert!(d <= tol_m, "{what}: cell ({row}, {col}): gsnav {g}, scikit-fmm {w}");
            max_abs = max_abs.max(d);
            if w != 0.0 {
                max_rel = max_rel.max(d / w.abs());
            }
        }
    }
    eprintln!("{what}: max |diff| {max_abs:.3e}, max relative {max_rel:.3e}");
    (max_abs, max_rel)
}

fn json_grid(v: &serde_json::Value) -> (usize, usize, Vec<f64>) {
    let rows = v.as_array().unwrap();
    let w = rows[0].as_array().unwrap().len();
    let cells: Vec<f64> = rows.iter().flat_map(|r| r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap())).collect();
    (w, rows.len(), cells)
}

fn json_bools(v: &serde_json::Value) -> Vec<bool> {
    v.as_array().unwrap().iter().flat_map(|r| r.as_array().unwrap().iter().map(|x| x.as_bool().unwrap())).collect()
}

#[test]
fn small_grids_match_scikit_fmm_including_reference_vectors() {
    let cases: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(common::data_file("fmm_small.json")).unwrap()).unwrap();
    let cases = cases.as_array().unwrap();
    assert!(cases.len() >= 8);
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let dx = case["dx"].as_f64().unwrap();
        let (w, h, phi) = json_grid(&case["phi"]);
        let phi = Grid::from_vec(w, h, dx, phi).unwrap();
        let mask = (!case["mask"].is_null()).then(|| Grid::from_vec(w, h, dx, json_bools(&case["mask"])).unwrap());
        let order = match case["order"].as_u64().unwrap() {
            1 => FmmOrder::First,
            _ => FmmOrder::Second,
        };
        let got = signed_distance(&phi, mask.as_ref(), order).unwrap();
        let (_, _, want) = json_grid(&case["expected"]);
        let reached = json_bools(&case["reached"]);
        compare(name, &got, &want, &reached, 1e-9);
    }
    // The REFERENCE section 3 numbers themselves (the JSON cases hold scikit-fmm's output).
    let phi = Grid::from_vec(3, 3, 1.0, vec![1.0, 1.0, 1.0, 1.0, -1.0, 1.0, 1.0, 1.0, 1.0]).unwrap();
    let got = signed_distance(&phi, None, FmmOrder::Second).unwrap();
    let want = [1.2071, 0.5, 1.2071, 0.5, -0.3536, 0.5, 1.2071, 0.5, 1.2071];
    compare("REFERENCE 2-D vector", &got, &want, &[true; 9], 1e-4);
}

#[test]
fn habitat_grids_match_scikit_fmm_from_a_source_cell() {
    let summary = common::summary();
    for name in ["17DRP5sb8fy", "skokloster-castle", "van-gogh-room"] {
        let meta = &summary["real"][format!("fmm_{name}")];
        let dx = meta["dx"].as_f64().unwrap();
        let Some(nav) = common::habitat_topdown(name, dx) else { return };
        let src = common::source_cell(&nav);
        assert_eq!([src.0 as u64, src.1 as u64], [meta["source"][0].as_u64().unwrap(), meta["source"][1].as_u64().unwrap()], "{name}: source cell");
        let mut sources = nav.map(|_| false);
        sources[src] = true;
        let got = distance_from_sources(&nav, &sources).unwrap();
        let want = common::npy_f64(&format!("fmm_{name}.npy"), dx);
        let reached: Vec<bool> = want.as_slice().iter().map(|&v| v != UNREACHED_IN_FILE).collect();
        assert!(reached.iter().filter(|&&r| r).count() > 100, "{name}: too few reached cells to be a test");
        let (_, max_rel) = compare(&format!("FMM {name}"), &got, want.as_slice(), &reached, 1e-9);
        assert!(max_rel < 0.01);
        // The march stopped at a limit (a third and two thirds of the farthest reached
        // distance) is the full march up to the limit and unreached beyond it.
        let farthest = got.as_slice().iter().copied().filter(|d| d.is_finite()).fold(0.0, f64::max);
        for limit_m in [farthest / 3.0, farthest * 2.0 / 3.0] {
            let near = distance_from_sources_within(&nav, &sources, limit_m).unwrap();
            let (mut inside, mut beyond) = (0, 0);
            for (i, (&full, &cut)) in got.as_slice().iter().zip(near.as_slice()).enumerate() {
                if full <= limit_m {
                    assert_eq!(cut, full, "{name}, limit {limit_m} m: cell {:?}", nav.row_col(i));
                    inside += 1;
                } else {
                    assert_eq!(cut, UNREACHED, "{name}, limit {limit_m} m: cell {:?} at {full} m", nav.row_col(i));
                    beyond += usize::from(full.is_finite());
                }
            }
            assert!(inside > 100 && beyond > 100, "{name}, limit {limit_m} m: {inside} cells inside, {beyond} beyond: not a test");
        }
    }
}

#[test]
fn l3mvn_planner_field_matches_skimage_dilation_plus_scikit_fmm() {
    let Some(nav) = common::habitat_topdown("skokloster-castle", 0.05) else { return };
    let obstacles = nav.map(|&n| !n);
    let (gr, gc) = common::source_cell(&nav);
    let mut goal = nav.map(|_| false);
    for r in gr - 1..=gr + 1 {
        for c in gc - 1..=gc + 1 {
            goal[(r, c)] = true;
        }
    }
    let got = planner_distance_cells(&obstacles, &goal, PlannerFieldConfig::default()).unwrap();
    let want = common::npy_f64("l3mvn_skokloster-castle.npy", 1.0);
    compare("L3MVN field skokloster-castle", &got, want.as_slice(), &vec![true; want.len()], 1e-9);
    // The fill value (max + 1) is present, so the masked branch is exercised.
    let max = want.as_slice().iter().copied().fold(0.0, f64::max);
    assert!(want.as_slice().iter().filter(|&&v| v == max).count() > 1000);
}
