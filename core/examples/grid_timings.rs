//! Times gsnav-core's grid algorithms on the inputs `scripts/reference/grid_algorithms.py
//! --timings` times scikit-fmm and scikit-learn on: FMM from the centre-most navigable cell of
//! the skokloster-castle habitat grid resampled (nearest) to 480x480, and DBSCAN of the
//! ~16k low-opacity panorama pixels in `core/tests/data`. Run with
//! `cargo run --release -p gsnav-core --example grid_timings` and compare with the script's
//! numbers from the same machine.

use std::error::Error;
use std::path::Path;
use std::time::Instant;

use gsnav_core::Grid;
use gsnav_core::dbscan::dbscan;
use gsnav_core::edt::distance_transform_cells;
use gsnav_core::fmm::{PlannerFieldConfig, distance_from_sources, planner_distance_cells};
use gsnav_core::npy::{NpyData, load_npy};
use gsnav_core::watershed::{Connectivity, watershed};

fn median_ms(runs: usize, mut f: impl FnMut()) -> f64 {
    let mut times: Vec<f64> = (0..runs)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[runs / 2]
}

fn source_cell(nav: &Grid<bool>) -> (usize, usize) {
    let (h, w) = (nav.height() as i64, nav.width() as i64);
    let mut best = (i64::MAX, (0, 0));
    for row in 0..nav.height() {
        for col in 0..nav.width() {
            let d2 = (2 * row as i64 - (h - 1)).pow(2) + (2 * col as i64 - (w - 1)).pow(2);
            if nav[(row, col)] && d2 < best.0 {
                best = (d2, (row, col));
            }
        }
    }
    best.1
}

fn main() -> Result<(), Box<dyn Error>> {
    let data = gsnav_renderer::data::shared_data_dir().ok_or("../shared/data not found (set GSNAV_DATA_DIR)")?;
    let small = load_npy(&data.join("habitat/topdown/skokloster-castle_topdown_binary.npy"))?.to_grid_bool(0.05)?;
    let (n, sh, sw) = (480, small.height(), small.width());
    let cells = (0..n).flat_map(|r| (0..n).map(move |c| (r, c))).map(|(r, c)| small[(r * sh / n, c * sw / n)]).collect();
    let nav = Grid::from_vec(n, n, 0.05, cells)?;
    let src = source_cell(&nav);
    let mut sources = nav.map(|_| false);
    sources[src] = true;
    let navigable = nav.as_slice().iter().filter(|&&v| v).count();
    let fmm_ms = median_ms(15, || {
        let _ = std::hint::black_box(distance_from_sources(&nav, &sources));
    });
    println!("FMM 480x480 (source {src:?}, {navigable} navigable cells): {fmm_ms:.2} ms median of 15");
    let obstacles = nav.map(|&v| !v);
    let planner_ms = median_ms(15, || {
        let _ = std::hint::black_box(planner_distance_cells(&obstacles, &sources, PlannerFieldConfig::default()));
    });
    println!("L3MVN planner field 480x480 (dilations + FMM): {planner_ms:.2} ms");
    let edt_ms = median_ms(15, || {
        std::hint::black_box(distance_transform_cells(&nav));
    });
    println!("EDT 480x480: {edt_ms:.2} ms");
    let image = distance_transform_cells(&nav).map(|d| -d);
    let mut markers = nav.map(|_| 0);
    for (k, i) in (0..nav.len()).filter(|&i| nav.as_slice()[i]).step_by(navigable / 12).enumerate() {
        markers.as_mut_slice()[i] = k as i32 + 1;
    }
    let ws_ms = median_ms(15, || {
        let _ = std::hint::black_box(watershed(&image, &markers, Some(&nav), Connectivity::Four));
    });
    println!("watershed 480x480 (-EDT, 12 markers, masked): {ws_ms:.2} ms");

    let tests_data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let points = load_npy(&tests_data.join("dbscan_panorama_points.npy"))?;
    let NpyData::F64(v) = points.data else { return Err("points: expected float64".into()) };
    let points: Vec<[f64; 2]> = v.chunks_exact(2).map(|c| [c[0], c[1]]).collect();
    let eps = 2.5_f64.to_radians();
    let db_ms = median_ms(31, || {
        let _ = std::hint::black_box(dbscan(&points, eps, 10));
    });
    println!("DBSCAN {} panorama points (eps 2.5 deg, min_samples 10): {db_ms:.2} ms median of 31", points.len());
    Ok(())
}
