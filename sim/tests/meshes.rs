//! Mesh scenes: the real PLY and GLB files load, render and give a navigable floor that agrees
//! with Habitat's own top-down navigability; bad files give clear errors.

mod common;

use gsnav_renderer::camera::PinholeCamera;
use gsnav_renderer::data::data_dir_or_skip;
use gsnav_sim::env::{AgentState, Env, world_from_camera};
use gsnav_sim::meshio::{MeshError, MeshSceneOptions, UpAxis, load_mesh, load_mesh_scene};
use gsnav_sim::nav::{Collider, NavGrid};
use gsnav_sim::{AgentConfig, SensorConfig};
use nalgebra::Point3;
use std::sync::Arc;

fn z_up() -> MeshSceneOptions {
    MeshSceneOptions { up: UpAxis::Z, ..MeshSceneOptions::default() }
}

/// Reads a 2-D boolean .npy (Habitat's top-down maps are Fortran-ordered `|b1`).
#[allow(clippy::unwrap_used)] // test helper
fn read_npy_bool(path: &std::path::Path) -> (usize, usize, Vec<bool>) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(&b[..6], b"\x93NUMPY");
    let hl = u16::from_le_bytes([b[8], b[9]]) as usize;
    let header = std::str::from_utf8(&b[10..10 + hl]).unwrap();
    assert!(header.contains("'|b1'"), "{header}");
    let fortran = header.contains("'fortran_order': True");
    let shape: Vec<usize> = header.split("'shape': (").nth(1).unwrap().split(')').next().unwrap().split(',').filter_map(|s| s.trim().parse().ok()).collect();
    let (rows, cols) = (shape[0], shape[1]);
    let data = &b[10 + hl..];
    let mut out = vec![false; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            out[r * cols + c] = data[if fortran { c * rows + r } else { r * cols + c }] != 0;
        }
    }
    (rows, cols, out)
}

#[test]
fn real_meshes_load_with_their_element_counts() {
    let Some(root) = data_dir_or_skip("real PLY/GLB meshes") else { return };
    let vg = load_mesh(&root.join("meshes/habitat_sim/van-gogh-room.mesh.ply")).unwrap();
    assert_eq!(vg.positions.len(), 12_064);
    assert!(vg.triangles.len() >= 11_272);
    assert!(vg.colours.is_none(), "the van-gogh PLY has normals and uv, no colours");
    let office = load_mesh(&root.join("rgbd/replica_office0/office0_mesh.ply")).unwrap();
    assert_eq!(office.positions.len(), 25_149);
    assert_eq!(office.triangles.len(), 50_000);
    let cols = office.colours.as_ref().unwrap();
    assert!(cols.iter().any(|c| c[0] != c[2]), "vertex colours are read");
    // GLB triangle counts from the files' accessors (python3 json + struct).
    let chair = load_mesh(&root.join("meshes/habitat_sim/chair.glb")).unwrap();
    assert_eq!(chair.triangles.len(), 1008);
    let stage = load_mesh(&root.join("meshes/habitat_sim/stage_floor1.glb")).unwrap();
    assert_eq!(stage.triangles.len(), 2048);
    let room = load_mesh(&root.join("meshes/habitat_sim/simple_room.glb")).unwrap();
    assert!(room.triangles.len() >= 84);
    // The stage's material colour (baseColorFactor 0.425, 0.8, 0.531) reaches the vertices.
    let c = stage.colours.as_ref().unwrap()[0];
    assert!((c[0] - 0.4249).abs() < 1e-3 && (c[1] - 0.8).abs() < 1e-3);
}

#[test]
fn van_gogh_navigability_agrees_with_habitats_topdown_map() {
    let Some(root) = data_dir_or_skip("van-gogh room vs Habitat top-down map") else { return };
    let scene = load_mesh_scene(&root.join("meshes/habitat_sim/van-gogh-room.mesh.ply"), None, &z_up()).unwrap();
    // Habitat's test map: 0.1 m cells, navmesh agent radius 0.1 m (habitat-sim's default).
    let (rows, cols, cells) = read_npy_bool(&root.join("habitat/topdown/van-gogh-room_topdown_binary.npy"));
    let habitat_area = cells.iter().filter(|&&c| c).count() as f32 * 0.01;
    let c = Collider::from_scene(&scene);
    let g = NavGrid::build(&c, 0.1, 0.05);
    let island = g.largest_island().unwrap();
    let ours: Vec<usize> = (0..g.navigable.len()).filter(|&k| g.island[k] == island).collect();
    let area = ours.len() as f32 * 0.05 * 0.05;
    let (mut x0, mut x1, mut z0, mut z1) = (f32::INFINITY, f32::NEG_INFINITY, f32::INFINITY, f32::NEG_INFINITY);
    for &k in &ours {
        let p = g.centre(k);
        (x0, x1, z0, z1) = (x0.min(p[0]), x1.max(p[0]), z0.min(p[1]), z1.max(p[1]));
    }
    eprintln!("navigable: gsnav {area:.2} m^2 over {:.2} x {:.2} m, Habitat {habitat_area:.2} m^2 over a {rows} x {cols} grid at 0.1 m", x1 - x0, z1 - z0);
    assert!((area / habitat_area - 1.0).abs() < 0.25, "{area} vs {habitat_area}");
    // Shape: our cells pooled to 0.1 m (navigable when 2 of 4 are), aligned with Habitat's map by
    // the corner of the navigable bounding box, best of the 8 axis flips/transposes and shifts of
    // up to 2 cells (the map's origin is not stored).
    let nx = ((x1 - x0) / 0.1).ceil() as usize + 1;
    let nz = ((z1 - z0) / 0.1).ceil() as usize + 1;
    let mut pooled = vec![0u8; nx * nz];
    for &k in &ours {
        let p = g.centre(k);
        pooled[((p[1] - z0) / 0.1) as usize * nx + ((p[0] - x0) / 0.1) as usize] += 1;
    }
    let mine: Vec<(i64, i64)> = (0..nx * nz).filter(|&k| pooled[k] >= 2).map(|k| ((k % nx) as i64, (k / nx) as i64)).collect();
    let theirs: Vec<(i64, i64)> = (0..rows * cols).filter(|&k| cells[k]).map(|k| ((k % cols) as i64, (k / cols) as i64)).collect();
    let norm = |v: &[(i64, i64)]| -> Vec<(i64, i64)> {
        let (mx, my) = (v.iter().map(|p| p.0).min().unwrap(), v.iter().map(|p| p.1).min().unwrap());
        v.iter().map(|p| (p.0 - mx, p.1 - my)).collect()
    };
    let theirs: std::collections::HashSet<(i64, i64)> = norm(&theirs).into_iter().collect();
    let mut best = 0.0f32;
    for variant in 0..8 {
        let t: Vec<(i64, i64)> = mine
            .iter()
            .map(|&(x, y)| {
                let (x, y) = if variant & 4 != 0 { (y, x) } else { (x, y) };
                (if variant & 1 != 0 { -x } else { x }, if variant & 2 != 0 { -y } else { y })
            })
            .collect();
        let t = norm(&t);
        for dx in -2..=2 {
            for dy in -2..=2 {
                let inter = t.iter().filter(|p| theirs.contains(&(p.0 + dx, p.1 + dy))).count();
                let iou = inter as f32 / (t.len() + theirs.len() - inter) as f32;
                best = best.max(iou);
            }
        }
    }
    eprintln!("navigable-area IoU with Habitat's top-down map: {best:.3}");
    assert!(best > 0.75, "IoU {best}");
}

#[test]
fn mesh_scenes_render_with_depth_on_their_surfaces() {
    let Some(root) = data_dir_or_skip("rendering real meshes") else { return };
    for (file, opts) in [("meshes/habitat_sim/van-gogh-room.mesh.ply", z_up()), ("rgbd/replica_office0/office0_mesh.ply", z_up())] {
        let scene = Arc::new(load_mesh_scene(&root.join(file), None, &opts).unwrap());
        let mut env = Env::new(scene.clone(), AgentConfig::habitat(), SensorConfig { width: 160, height: 120, ..SensorConfig::default() }).unwrap();
        let states = common::states(&env, 3, 4);
        let mesh = &scene.mesh;
        let mut hit = 0usize;
        let mut total = 0usize;
        for s in states {
            let s = AgentState { position: Point3::new(s.position.x, scene.floor_y_m, s.position.z), ..s };
            let obs = env.reset_to(s).unwrap();
            total += obs.semantic.as_ref().unwrap().len();
            hit += obs.semantic.as_ref().unwrap().data.iter().filter(|&&i| i != 0).count();
            // A few unprojected pixels lie on the mesh (nearest triangle by brute force).
            let cam = PinholeCamera { world_from_camera: world_from_camera(&s, 0.88), intrinsics: env.sensor_cfg.intrinsics() };
            for (x, y) in [(80u32, 60u32), (20, 100), (140, 30), (100, 90)] {
                let d = *obs.depth.get(x, y).unwrap();
                if d == 0.0 {
                    continue;
                }
                let p = cam.world_from_camera * Point3::from(cam.intrinsics.unproject(x as f32 + 0.5, y as f32 + 0.5) * d);
                let e = (0..mesh.triangles.len())
                    .map(|t| {
                        let [a, b, c] = mesh.corners(t);
                        let n = (b - a).cross(&(c - a));
                        if n.norm() == 0.0 {
                            return f32::INFINITY;
                        }
                        let n = n.normalize();
                        // Plane distance, counted only when the foot point is inside the triangle.
                        let dist = (p - a).dot(&n);
                        let q = p - n * dist;
                        let inside = [(a, b), (b, c), (c, a)].iter().all(|(u, v)| (v - u).cross(&(q - u)).dot(&n) >= -1e-6);
                        if inside { dist.abs() } else { f32::INFINITY }
                    })
                    .fold(f32::INFINITY, f32::min);
                assert!(e < 0.01, "{file}: pixel {x},{y} is {e} m off the mesh");
            }
        }
        eprintln!("{file}: {:.3} of pixels hit geometry", hit as f32 / total as f32);
        assert!(hit as f32 > 0.9 * total as f32);
    }
}

#[test]
fn bad_mesh_files_give_clear_errors() {
    let write = |name: &str, bytes: &[u8]| {
        let p = common::temp_path(name);
        std::fs::write(&p, bytes).unwrap();
        p
    };
    let msg = |r: Result<gsnav_sim::mesh::TriangleMesh, MeshError>| r.unwrap_err().to_string();
    let truncated = write("trunc.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\x00\x00\x00\x00");
    assert!(msg(load_mesh(&truncated)).contains("truncated"), "{}", msg(load_mesh(&truncated)));
    let not_ply = write("junk.ply", b"hello world, not a mesh");
    assert!(msg(load_mesh(&not_ply)).contains("not a valid PLY"));
    let bad_index = write("idx.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n");
    assert!(msg(load_mesh(&bad_index)).contains("indexes vertex"), "{}", msg(load_mesh(&bad_index)));
    let bad_obj = write("bad.obj", b"v 0 0 0\nv 1 0 0\nf 1 2 9\n");
    assert!(msg(load_mesh(&bad_obj)).contains("out of range"));
    let bad_glb = write("bad.glb", b"glTX\x02\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00");
    assert!(msg(load_mesh(&bad_glb)).contains("magic"));
    let ext = write("mesh.stl", b"solid");
    assert!(matches!(load_mesh(&ext), Err(MeshError::Extension { .. })));
    assert!(matches!(load_mesh(std::path::Path::new("/nonexistent/x.ply")), Err(MeshError::Io { .. })));
    // A good ASCII PLY and OBJ (a unit square) load.
    let ok = write("ok.ply", b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0 255 0 0\n1 0 0 255 0 0\n1 0 1 255 0 0\n0 0 1 255 0 0\n4 0 1 2 3\n");
    let m = load_mesh(&ok).unwrap();
    assert_eq!((m.positions.len(), m.triangles.len()), (4, 2));
    assert_eq!(m.colours.as_ref().unwrap()[0], [1.0, 0.0, 0.0]);
    let obj = write("ok.obj", b"# square\nv 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nf 1/1/1 2/2/2 3/3/3 4/4/4\nf -4 -3 -2\n");
    let m = load_mesh(&obj).unwrap();
    assert_eq!(m.triangles.len(), 3);
    assert_eq!(m.triangles[2], [0, 1, 2]);
    // An objects file with an inverted box is rejected with its category named.
    let objects = write("objs.json", br#"[{"category": "bed", "min": [0, 0, 0], "max": [1, -1, 1]}]"#);
    let e = load_mesh_scene(&ok, Some(&objects), &MeshSceneOptions::default()).unwrap_err().to_string();
    assert!(e.contains("bed"), "{e}");
    // One stray vertex 10,000 km away: the scene's grids would need 4e17 cells; refused
    // before they are allocated, naming the span.
    let far = write("far.ply", b"ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 0 1\n0 0 1\n10000000 0 0\n4 0 1 2 3\n");
    let e = load_mesh_scene(&far, None, &MeshSceneOptions::default()).unwrap_err().to_string();
    assert!(e.contains("spans 10000000.0 x 0.0 x 1.0 m") && e.contains("stray far vertex"), "{e}");
    assert!(load_mesh_scene(&ok, None, &MeshSceneOptions::default()).is_ok(), "the same square without it loads");
}

#[test]
fn objects_file_gives_semantic_ids_and_goals() {
    let Some(root) = data_dir_or_skip("van-gogh objects") else { return };
    // A box around the bed region (Y-up frame, read off `gsnav sim map --mesh ... --up z`).
    let p = common::temp_path("vg_objects.json");
    let scene0 = load_mesh_scene(&root.join("meshes/habitat_sim/van-gogh-room.mesh.ply"), None, &z_up()).unwrap();
    let b = scene0.mesh.bounds();
    let bed = serde_json::json!([{ "category": "bed", "min": [b.min.x, b.min.y, b.min.z], "max": [b.min.x + 1.0, b.min.y + 1.0, b.min.z + 1.0] }]);
    std::fs::write(&p, bed.to_string()).unwrap();
    let scene = load_mesh_scene(&root.join("meshes/habitat_sim/van-gogh-room.mesh.ply"), Some(&p), &z_up()).unwrap();
    let inst = scene.objects_of("bed").next().unwrap();
    let n = scene.mesh.tri_instance.iter().filter(|&&i| i == inst.id).count();
    assert!(n > 0, "some triangles fall in the box");
    let centroid_inside = (0..scene.mesh.triangles.len()).filter(|&t| scene.mesh.tri_instance[t] == inst.id).all(|t| {
        let [a, b2, c] = scene.mesh.corners(t);
        inst.aabb.distance_to(&Point3::from((a.coords + b2.coords + c.coords) / 3.0)) <= 0.02 + 1e-6
    });
    assert!(centroid_inside);
}

#[test]
fn van_gogh_depth_matches_habitats_own_render() {
    // habitat-sim's tests/gt_data: depth rendered by Habitat in the van-gogh room (640x480,
    // HFOV 90 deg, sensor 1.5 m above the agent) after `move_forward` (0.25 m) from the saved
    // state. gsnav renders the same view from the PLY of the same room.
    let Some(root) = data_dir_or_skip("van-gogh depth vs Habitat's render") else { return };
    let scene = load_mesh_scene(&root.join("meshes/habitat_sim/van-gogh-room.mesh.ply"), None, &z_up()).unwrap();
    let state: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(root.join("habitat/gt_data/van-gogh-room-state.json")).unwrap()).unwrap();
    let num = |k: &str, i: usize| state[k][i].as_f64().unwrap() as f32;
    let yaw = gsnav_sim::env::xyzw_to_yaw([num("rot", 0), num("rot", 1), num("rot", 2), num("rot", 3)]);
    let mut s = AgentState { position: Point3::new(num("pos", 0), num("pos", 1), num("pos", 2)), yaw_rad: yaw, tilt_rad: 0.0 };
    let f = s.forward_xz();
    s.position.x += 0.25 * f[0];
    s.position.z += 0.25 * f[1];
    let b = std::fs::read(root.join("habitat/gt_data/van-gogh-room-depth_sensor.npy")).unwrap();
    let hl = u16::from_le_bytes([b[8], b[9]]) as usize;
    assert!(std::str::from_utf8(&b[10..10 + hl]).unwrap().contains("(480, 640)"));
    let gt: Vec<f32> = b[10 + hl..].chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    let cfg = SensorConfig { hfov_deg: 90.0, min_depth_m: 0.0, max_depth_m: 100.0, ..SensorConfig::default() };
    let cam = PinholeCamera { world_from_camera: world_from_camera(&s, 1.5), intrinsics: cfg.intrinsics() };
    let frame = gsnav_sim::raster::Rasteriser::new(&scene).render(&scene, &cam, &cfg).unwrap();
    let mut err: Vec<f32> = frame.depth_m.data.iter().zip(&gt).filter(|(_, g)| **g > 0.0).map(|(a, g)| (a - g).abs()).collect();
    err.sort_by(f32::total_cmp);
    let within_2cm = err.iter().filter(|&&e| e < 0.02).count() as f32 / err.len() as f32;
    let p99 = err[err.len() * 99 / 100];
    eprintln!(
        "depth vs Habitat over {} pixels: median {:.2e} m, p99 {:.2e} m, max {:.3} m, {:.4} within 2 cm",
        err.len(),
        err[err.len() / 2],
        p99,
        err[err.len() - 1],
        within_2cm
    );
    assert!(err[err.len() / 2] < 1e-3);
    assert!(p99 < 0.01);
    assert!(within_2cm > 0.99);
}

#[test]
fn van_gogh_geodesics_match_habitats_golden_values() {
    // habitat-lab's test-sim-geodesic-distance golden file: navmesh geodesics in the van-gogh room
    // (agent radius 0.1 m). Points on top of furniture (Habitat's navmesh has islands there;
    // gsnav walks the floor only) must be unreachable from the floor in both.
    let Some(root) = data_dir_or_skip("van-gogh geodesics vs Habitat") else { return };
    let scene = load_mesh_scene(&root.join("meshes/habitat_sim/van-gogh-room.mesh.ply"), None, &z_up()).unwrap();
    let text =
        std::fs::read_to_string(root.join("habitat/habitat_lab_test_data/test-sim-geodesic-distance-test-golden.json")).unwrap().replace("Infinity", "null");
    let golden: serde_json::Value = serde_json::from_str(&text).unwrap();
    let grid = NavGrid::build(&Collider::from_scene(&scene), 0.1, 0.05);
    let xz = |v: &serde_json::Value| [v[0].as_f64().unwrap() as f32, v[2].as_f64().unwrap() as f32];
    let on_floor = |v: &serde_json::Value| (v[1].as_f64().unwrap() - 0.1767).abs() < 0.05;
    let mut worst = 0.0f64;
    let mut compared = 0;
    for e in golden["single_end"].as_array().unwrap() {
        let ours = grid.geodesic_distance(xz(&e["start"]), xz(&e["end"]));
        match e["expected"].as_f64() {
            None => assert!(ours.is_none(), "{e}: Habitat says unreachable, gsnav {ours:?}"),
            Some(expected) if on_floor(&e["start"]) && on_floor(&e["end"]) => {
                let diff = (f64::from(ours.unwrap()) - expected).abs();
                worst = worst.max(diff / expected.max(1.0));
                compared += 1;
            }
            Some(_) => assert!(ours.is_none(), "furniture-top island"),
        }
    }
    for e in golden["multi_end"].as_array().unwrap() {
        let Some(expected) = e["expected"].as_f64() else { continue };
        if !on_floor(&e["start"]) {
            continue;
        }
        let field = grid.distance_field(&grid.attach(xz(&e["start"])));
        let ours = e["ends"].as_array().unwrap().iter().filter_map(|p| grid.lookup(&field, xz(p))).fold(f32::INFINITY, f32::min);
        let diff = (f64::from(ours) - expected).abs();
        eprintln!("multi-end: gsnav {ours:.4} m, Habitat {expected:.4} m");
        worst = worst.max(diff / expected.max(1.0));
        compared += 1;
    }
    // Difference relative to max(distance, 1 m): under 1% (or 1 cm for paths shorter than 1 m).
    eprintln!("{compared} golden geodesics compared, worst |gsnav - Habitat| / max(d, 1 m) = {worst:.4}");
    assert!(compared >= 12);
    assert!(worst < 0.01, "{worst}");
}

#[test]
fn damaged_real_glb_gives_an_error_not_a_crash() {
    let Some(root) = data_dir_or_skip("damaged GLB") else { return };
    let bytes = std::fs::read(root.join("meshes/habitat_sim/stage_floor1.glb")).unwrap();
    for keep in [bytes.len() * 3 / 5, bytes.len() - 100, 40] {
        let p = common::temp_path(&format!("cut_{keep}.glb"));
        std::fs::write(&p, &bytes[..keep]).unwrap();
        let e = load_mesh(&p).unwrap_err().to_string();
        assert!(e.contains("GLB") || e.contains("glb"), "{e}");
    }
    // A count far beyond the buffer: patch the first accessor's count in the JSON chunk.
    let json_len = u32::from_le_bytes([bytes[12], bytes[13], bytes[14], bytes[15]]) as usize;
    let json = std::str::from_utf8(&bytes[20..20 + json_len]).unwrap();
    // The file with its JSON chunk replaced (padded with spaces to 4 bytes, as GLB requires).
    let with_json = |patched: String| {
        let patched = format!("{patched:<width$}", width = patched.len().div_ceil(4) * 4);
        let mut out = bytes[..12].to_vec();
        out.extend_from_slice(&(patched.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(patched.as_bytes());
        out.extend_from_slice(&bytes[20 + json_len.div_ceil(4) * 4..]);
        out
    };
    let p = common::temp_path("huge_count.glb");
    std::fs::write(&p, with_json(json.replacen("\"count\":", "\"count\":99999999", 1))).unwrap();
    let e = load_mesh(&p).unwrap_err().to_string();
    assert!(e.contains("past the binary chunk"), "{e}");
    // A count whose byte extent overflows (2^62 values): not taken for "fits".
    let at = json.find("\"count\":").unwrap() + "\"count\":".len();
    let digits = json[at..].chars().take_while(char::is_ascii_digit).count();
    std::fs::write(&p, with_json(format!("{}4611686018427387904{}", &json[..at], &json[at + digits..]))).unwrap();
    let e = load_mesh(&p).unwrap_err().to_string();
    assert!(e.contains("past the binary chunk"), "{e}");
}

#[test]
fn replica_office_depth_matches_the_real_frames() {
    // nvblox's Replica office0 sample: 4 depth frames (16-bit PNG, scale 6553.5) with
    // camera-to-world poses (row-major 4x4, OpenCV axes, the mesh's Z-up frame), 1200x680,
    // fx = fy = 600, cx = 599.5, cy = 339.5 (integer pixel centres; gsnav's centres are at +0.5).
    // The 50k-face mesh is a decimation of the one the frames were rendered from.
    let Some(root) = data_dir_or_skip("Replica office0 depth frames") else { return };
    let dir = root.join("rgbd/replica_office0");
    let scene = load_mesh_scene(&dir.join("office0_mesh.ply"), None, &z_up()).unwrap();
    let r = gsnav_sim::raster::Rasteriser::new(&scene);
    // The Z-up -> Y-up conversion (x, y, z) -> (x, z, -y) as a rotation applied to the poses.
    let yup_from_zup = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::x_axis(), -std::f32::consts::FRAC_PI_2);
    let intr = gsnav_renderer::camera::Intrinsics { fx: 600.0, fy: 600.0, cx: 600.0, cy: 340.0, width: 1200, height: 680 };
    let cfg = SensorConfig { width: 1200, height: 680, min_depth_m: 0.0, max_depth_m: 100.0, ..SensorConfig::default() };
    let traj = std::fs::read_to_string(dir.join("office0/traj.txt")).unwrap();
    for (i, line) in traj.lines().take(4).enumerate() {
        let v: Vec<f32> = line.split_whitespace().map(|x| x.parse().unwrap()).collect();
        let zup = gsnav_renderer::camera::pose_from_row_major(&v.try_into().unwrap()).unwrap();
        let pose = nalgebra::Isometry3::from_parts(nalgebra::Translation3::identity(), yup_from_zup) * zup;
        let f = r.render(&scene, &PinholeCamera { world_from_camera: pose, intrinsics: intr }, &cfg).unwrap();
        let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(dir.join(format!("office0/results/depth{i:06}.png"))).unwrap()));
        let mut reader = dec.read_info().unwrap();
        let mut buf = vec![0u8; reader.output_buffer_size().unwrap()];
        reader.next_frame(&mut buf).unwrap();
        let real: Vec<f32> = buf.chunks_exact(2).map(|c| f32::from(u16::from_be_bytes([c[0], c[1]])) / 6553.5).collect();
        assert_eq!(real.len(), f.depth_m.len());
        let mut err: Vec<f32> = f.depth_m.data.iter().zip(&real).filter(|(a, b)| **a > 0.0 && **b > 0.0).map(|(a, b)| (a - b).abs()).collect();
        err.sort_by(f32::total_cmp);
        let missing = f.depth_m.data.iter().zip(&real).filter(|(a, b)| **b > 0.0 && **a == 0.0).count();
        let (median, p99) = (err[err.len() / 2], err[err.len() * 99 / 100]);
        eprintln!("Replica frame {i}: {} pixels, median {median:.4} m, p99 {p99:.4} m, {missing} real pixels gsnav misses", err.len());
        assert!(median < 0.005 && p99 < 0.02);
        assert!(missing < real.len() / 1000);
    }
}

#[test]
fn up_axis_is_resolved_from_stage_configs_and_formats() {
    let Some(root) = data_dir_or_skip("up-axis resolution") else { return };
    let m = root.join("meshes/habitat_sim");
    // simple_room.stage_config.json says "up": [0, 0, 1].
    assert_eq!(gsnav_sim::meshio::resolve_up_axis(&m.join("simple_room.glb")), UpAxis::Z);
    assert_eq!(gsnav_sim::meshio::resolve_up_axis(&m.join("stage_floor1.glb")), UpAxis::Y);
    assert_eq!(gsnav_sim::meshio::resolve_up_axis(&m.join("van-gogh-room.mesh.ply")), UpAxis::Z);
    // Auto gives the same scene as the explicit axis.
    let auto = load_mesh_scene(&m.join("van-gogh-room.mesh.ply"), None, &MeshSceneOptions { up: UpAxis::Auto, ..MeshSceneOptions::default() }).unwrap();
    let z = load_mesh_scene(&m.join("van-gogh-room.mesh.ply"), None, &z_up()).unwrap();
    assert_eq!(auto.mesh.positions, z.mesh.positions);
    assert_eq!(auto.category_of(1), Some("structure"));
}
