//! `gsnav bench perception`: the perception stage's timings on a simulated house (mapping per
//! frame, panorama + DBSCAN, exploration map, frontiers, clustering, guidance trajectories on a
//! 20 m x 20 m map at 5 cm), FMM on a 480x480 real navigability grid, DBSCAN of a panorama's
//! low-opacity pixels; scipy + scikit-image (clustering), scikit-fmm and scikit-learn on the same
//! inputs in the same run when python3 has them.

use crate::bench::median_ms;
use anyhow::{Context, Result};
use gsnav_core::Grid;
use gsnav_core::active::{ActiveConfig, plan_view};
use gsnav_core::dbscan::dbscan;
use gsnav_core::exploration::{ExplorationConfig, MapExtent, build_exploration_map};
use gsnav_core::fmm::distance_from_sources;
use gsnav_core::frontiers::{ClusterConfig, FrontierConfig, cluster_frontiers, extract_frontiers};
use gsnav_core::mapping::{GaussianMap, MappingConfig, RgbdFrame};
use gsnav_core::npy::load_npy;
use gsnav_core::trajectory::{TrajectoryConfig, clearance_cells, guidance_trajectory};
use gsnav_renderer::data;
use gsnav_sim::env::AgentState;
use gsnav_sim::scene::RoomKind;
use gsnav_sim::{Action, AgentConfig, Env, HouseConfig, SensorConfig, generate_house};
use serde::Serialize;
use std::sync::Arc;
use std::time::Instant;

#[derive(Debug, clap::Args)]
pub struct BenchPerceptionArgs {
    /// Print JSON instead of the markdown table.
    #[arg(long)]
    pub json: bool,
    /// Timed repetitions per case (the median is reported).
    #[arg(long, default_value_t = 9)]
    pub repeats: usize,
}

#[derive(Debug, Serialize)]
struct Row {
    what: String,
    input: String,
    ms: f64,
    /// The Python reference on the same input in the same run, when available.
    reference: Option<String>,
    reference_ms: Option<f64>,
    paper_ms: Option<f64>,
}

/// Times `python3 -c script` printing one number (milliseconds); `None` when python3 or the
/// module is missing.
fn python_ms(script: &str) -> Option<f64> {
    let out = std::process::Command::new("python3").arg("-c").arg(script).output().ok()?;
    if !out.status.success() {
        return None;
    }
    String::from_utf8_lossy(&out.stdout).trim().parse().ok()
}

fn write_npy_bool_as_f32(path: &std::path::Path, g: &Grid<bool>) -> Result<()> {
    let values: Vec<f32> = g.as_slice().iter().map(|&b| f32::from(u8::from(b))).collect();
    crate::io::write_npy_f32(path, &[g.height(), g.width()], &values)
}

pub fn bench_perception(args: &BenchPerceptionArgs) -> Result<()> {
    let mut rows = Vec::new();
    // A scripted exploration of house 7 (as in core's perception test): 2 rooms and the hallway,
    // a full turn level and one looking down at each; 160x120 frames.
    let scene = Arc::new(generate_house(7, &HouseConfig::default())?);
    let sensor = SensorConfig { width: 160, height: 120, ..SensorConfig::default() };
    let mut env = Env::new(scene.clone(), AgentConfig::habitat(), sensor)?;
    let mut rooms: Vec<_> = scene.rooms.iter().filter(|r| r.kind != RoomKind::Hallway).take(2).collect();
    rooms.extend(scene.rooms.iter().filter(|r| r.kind == RoomKind::Hallway).take(1));
    let mut frames = Vec::new();
    let mut agent = env.state();
    let turns = (360.0 / env.agent_cfg.turn_deg).round() as usize;
    for room in rooms {
        let c = [(room.rect.min[0] + room.rect.max[0]) / 2.0, (room.rect.min[1] + room.rect.max[1]) / 2.0];
        let k = env.grid.nearest_navigable(c, 2.0).context("no navigable cell near a room centre")?;
        let p = env.grid.centre(k);
        let mut obs = env.reset_to(AgentState { position: nalgebra::Point3::new(p[0], scene.floor_y_m, p[1]), yaw_rad: 0.0, tilt_rad: 0.0 })?;
        for tilt in 0..2 {
            if tilt == 1 {
                obs = env.step(Action::LookDown)?;
            }
            for _ in 0..turns {
                frames.push(RgbdFrame::from(&crate::episode::to_nav(&obs)));
                obs = env.step(Action::TurnLeft)?;
            }
        }
        agent = obs.agent;
    }
    // Mapping per frame: insertion only, and with 20 backend iterations (a 5-frame window).
    let mut insert_only = GaussianMap::new(MappingConfig { iterations: 0, ..MappingConfig::default() })?;
    let start = Instant::now();
    for f in &frames {
        insert_only.insert(f.clone())?;
    }
    let per_frame = start.elapsed().as_secs_f64() * 1e3 / frames.len() as f64;
    rows.push(Row {
        what: "mapping: insertion per frame".into(),
        input: format!("house 7, {} frames 160x120", frames.len()),
        ms: per_frame,
        reference: None,
        reference_ms: None,
        paper_ms: None,
    });
    let mut with_backend = GaussianMap::new(MappingConfig::default())?;
    let subset: Vec<&RgbdFrame> = frames.iter().step_by(6).take(6).collect();
    let start = Instant::now();
    for f in &subset {
        with_backend.insert((*f).clone())?;
    }
    rows.push(Row {
        what: "mapping: insertion + 20 backend iterations per frame".into(),
        input: format!("house 7, {} frames 160x120", subset.len()),
        ms: start.elapsed().as_secs_f64() * 1e3 / subset.len() as f64,
        reference: None,
        reference_ms: None,
        paper_ms: None,
    });
    let map = &insert_only.gaussians;
    // Active perception: panorama + DBSCAN at the last pose.
    let last = frames.last().context("no frames")?;
    let pose = last.world_from_camera;
    let active_ms = median_ms(args.repeats, || plan_view(map, &pose, 0.0, &nalgebra::Vector3::y(), &ActiveConfig::default()).map(|_| ()).map_err(Into::into))?;
    rows.push(Row {
        what: "active perception: panorama (3 x 120x150) + DBSCAN".into(),
        input: format!("{} Gaussians", map.len()),
        ms: active_ms,
        reference: None,
        reference_ms: None,
        paper_ms: None,
    });
    // Exploration map on a 20 m x 20 m extent at 5 cm.
    let centre = [f64::from(agent.position.x), f64::from(agent.position.z)];
    let extent = MapExtent::centred(centre, 20.0, 0.05);
    let ecfg = ExplorationConfig::default();
    let emap_ms = median_ms(args.repeats, || build_exploration_map(map, agent.position.y, &extent, &ecfg).map(|_| ()).map_err(Into::into))?;
    let emap = build_exploration_map(map, agent.position.y, &extent, &ecfg)?;
    rows.push(Row {
        what: "exploration map (top-down render + classes)".into(),
        input: "20 m x 20 m at 5 cm (400x400)".into(),
        ms: emap_ms,
        reference: None,
        reference_ms: None,
        paper_ms: None,
    });
    let explored = emap.explored();
    let agent_cell = emap.obstacles.cell_at_m(centre).context("agent outside the map")?;
    let fcfg = FrontierConfig::default();
    let frontier_ms =
        median_ms(args.repeats, || extract_frontiers(&emap.obstacles, &explored, &emap.traversable, agent_cell, &fcfg).map(|_| ()).map_err(Into::into))?;
    let frontiers = extract_frontiers(&emap.obstacles, &explored, &emap.traversable, agent_cell, &fcfg)?;
    rows.push(Row {
        what: "frontier extraction (L3MVN + Chebyshev refinement)".into(),
        input: format!("400x400, {} pieces", frontiers.pieces.len()),
        ms: frontier_ms,
        reference: None,
        reference_ms: None,
        paper_ms: None,
    });
    let ccfg = ClusterConfig::default();
    let cluster_ms = median_ms(args.repeats, || cluster_frontiers(&emap.traversable, &frontiers.pieces, &ccfg).map(|_| ()).map_err(Into::into))?;
    let clustering = cluster_frontiers(&emap.traversable, &frontiers.pieces, &ccfg)?;
    // The same three steps in scipy + scikit-image on the same map (the way a Python
    // implementation computes them: EDT, window-maximum seeds labelled 8-connected, watershed;
    // on this map its labels equal gsnav's cell for cell, checked when this row was added).
    let tmp = std::env::temp_dir().join(format!("gsnav-bench-perception-{}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    write_npy_bool_as_f32(&tmp.join("traversable.npy"), &emap.traversable)?;
    let sk_cluster_ms = python_ms(&format!(
        "import numpy as np, time\nfrom scipy import ndimage as ndi\nfrom skimage.segmentation import watershed\nfree = np.load('{}') > 0.5\ndef run():\n    d = ndi.distance_transform_edt(free)\n    m = ndi.maximum_filter(d, size={}, mode='constant', cval=-np.inf)\n    seeds, _ = ndi.label(free & (d >= {}) & (d >= m), structure=np.ones((3, 3)))\n    return watershed(-d, seeds, mask=free)\nrun()\nt = []\nfor _ in range({}):\n    s = time.perf_counter(); run(); t.append(time.perf_counter() - s)\nprint(sorted(t)[len(t)//2] * 1e3)",
        tmp.join("traversable.npy").display(),
        2 * ccfg.seed_window_cells + 1,
        ccfg.seed_min_clearance_cells,
        args.repeats.max(3)
    ));
    rows.push(Row {
        what: "frontier clustering (EDT + seeds + watershed)".into(),
        input: format!("400x400, {} clusters", clustering.clusters.len()),
        ms: cluster_ms,
        reference: Some("scipy + scikit-image".into()),
        reference_ms: sk_cluster_ms,
        paper_ms: Some(6.3),
    });
    let clearance = clearance_cells(&emap.obstacles);
    let mut passable = emap.traversable.clone();
    passable[agent_cell] = true;
    let tcfg = TrajectoryConfig::default();
    let goals: Vec<_> = clustering.clusters.iter().map(|c| c.representative).collect();
    if !goals.is_empty() {
        let traj_ms = median_ms(args.repeats, || {
            for g in &goals {
                let _ = guidance_trajectory(&passable, &clearance, agent_cell, *g, &tcfg);
            }
            Ok(())
        })? / goals.len() as f64;
        rows.push(Row {
            what: "guidance trajectory (per trajectory)".into(),
            input: format!("400x400, {} goals", goals.len()),
            ms: traj_ms,
            reference: None,
            reference_ms: None,
            paper_ms: Some(2.4),
        });
    }
    // FMM on a real 480x480 navigability grid and DBSCAN of panorama pixels, with the Python
    // references on the same inputs.
    let data_dir = data::shared_data_dir().context("shared/data not found: set GSNAV_DATA_DIR")?;
    let small = load_npy(&data_dir.join("habitat/topdown/skokloster-castle_topdown_binary.npy"))?.to_grid_bool(0.05)?;
    let (n, sh, sw) = (480, small.height(), small.width());
    let cells = (0..n).flat_map(|r| (0..n).map(move |c| (r, c))).map(|(r, c)| small[(r * sh / n, c * sw / n)]).collect();
    let nav = Grid::from_vec(n, n, 0.05, cells)?;
    let (mut best, mut src) = (i64::MAX, (0, 0));
    for r in 0..n {
        for c in 0..n {
            let d2 = (2 * r as i64 - (n as i64 - 1)).pow(2) + (2 * c as i64 - (n as i64 - 1)).pow(2);
            if nav[(r, c)] && d2 < best {
                (best, src) = (d2, (r, c));
            }
        }
    }
    let mut sources = nav.map(|_| false);
    sources[src] = true;
    let fmm_ms = median_ms(args.repeats, || distance_from_sources(&nav, &sources).map(|_| ()).map_err(Into::into))?;
    write_npy_bool_as_f32(&tmp.join("nav.npy"), &nav)?;
    let skfmm_ms = python_ms(&format!(
        "import numpy as np, skfmm, time\nnav = np.load('{}') > 0.5\nphi = np.ones(nav.shape); phi[{}, {}] = -1\nm = np.ma.MaskedArray(phi, ~nav)\nt = []\nfor _ in range({}):\n    s = time.perf_counter(); skfmm.distance(m, dx=0.05); t.append(time.perf_counter() - s)\nprint(sorted(t)[len(t)//2] * 1e3)",
        tmp.join("nav.npy").display(),
        src.0,
        src.1,
        args.repeats.max(3)
    ));
    rows.push(Row {
        what: "FMM (second order, masked)".into(),
        input: "skokloster-castle navigability, 480x480".into(),
        ms: fmm_ms,
        reference: Some("scikit-fmm".into()),
        reference_ms: skfmm_ms,
        paper_ms: None,
    });
    let points_npy = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../core/tests/data/dbscan_panorama_points.npy");
    let pts = load_npy(&points_npy)?;
    let gsnav_core::npy::NpyData::F64(v) = pts.data else { anyhow::bail!("{}: expected float64", points_npy.display()) };
    let points: Vec<[f64; 2]> = v.chunks_exact(2).map(|c| [c[0], c[1]]).collect();
    let eps = 2.5f64.to_radians();
    let db_ms = median_ms(args.repeats, || dbscan(&points, eps, 10).map(|_| ()).map_err(Into::into))?;
    let sk_ms = python_ms(&format!(
        "import numpy as np, time\nfrom sklearn.cluster import DBSCAN\np = np.load('{}')\nt = []\nfor _ in range({}):\n    s = time.perf_counter(); DBSCAN(eps={eps}, min_samples=10).fit(p); t.append(time.perf_counter() - s)\nprint(sorted(t)[len(t)//2] * 1e3)",
        points_npy.display(),
        args.repeats.max(3)
    ));
    rows.push(Row {
        what: "DBSCAN of a panorama's low-opacity pixels".into(),
        input: format!("{} points, eps 2.5 deg, min_samples 10", points.len()),
        ms: db_ms,
        reference: Some("scikit-learn".into()),
        reference_ms: sk_ms,
        paper_ms: None,
    });
    std::fs::remove_dir_all(&tmp).ok();

    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(
                &serde_json::json!({ "bench": "perception", "threads": rayon::current_num_threads(), "allocator": crate::malloc::describe(), "unit": "ms (median)", "results": rows })
            )?
        );
    } else {
        println!("| what | input | ms | reference | reference ms | ratio | paper ms (RTX 4060 Ti) |");
        println!("|---|---|---:|---|---:|---:|---:|");
        for r in &rows {
            println!(
                "| {} | {} | {:.2} | {} | {} | {} | {} |",
                r.what,
                r.input,
                r.ms,
                r.reference.as_deref().unwrap_or(""),
                r.reference_ms.map_or_else(|| if r.reference.is_some() { "n/a (python module missing)".into() } else { String::new() }, |v| format!("{v:.2}")),
                r.reference_ms.map_or_else(String::new, |v| format!("{:.2}x", r.ms / v)),
                r.paper_ms.map_or_else(String::new, |v| format!("{v:.1}")),
            );
        }
        println!(
            "\n{} rayon threads; medians of {} runs after one warm-up (mapping: mean per frame). Ratio = gsnav / reference. {}",
            rayon::current_num_threads(),
            args.repeats,
            crate::malloc::describe()
        );
    }
    Ok(())
}
