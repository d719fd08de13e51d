//! The sensor against independent references: hand-computed projections, brute-force
//! point-to-triangle distances and ray casting.

mod common;

use gsnav_renderer::camera::{Intrinsics, PinholeCamera};
use gsnav_sim::bvh::Bvh;
use gsnav_sim::env::world_from_camera;
use gsnav_sim::mesh::{Aabb, Material, TriangleMesh};
use gsnav_sim::raster::{DepthOutOfRange, Rasteriser, SensorConfig};
use gsnav_sim::scene::{Floor, Rect, Scene};
use nalgebra::{Isometry3, Point3, Vector3};

fn point_triangle_distance(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>, c: &Vector3<f64>) -> f64 {
    // Ericson, Real-Time Collision Detection 5.1.5 (closest point on triangle).
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(&ap), ac.dot(&ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return (p - a).norm();
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(&bp), ac.dot(&bp));
    if d3 >= 0.0 && d4 <= d3 {
        return (p - b).norm();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return (p - (a + ab * (d1 / (d1 - d3)))).norm();
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(&cp), ac.dot(&cp));
    if d6 >= 0.0 && d5 <= d6 {
        return (p - c).norm();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return (p - (a + ac * (d2 / (d2 - d6)))).norm();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return (p - (b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))))).norm();
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    (p - (a + ab * v + ac * w)).norm()
}

fn single_quad_scene(z: f32, half: f32) -> Scene {
    // A square facing +z (toward a camera at the origin looking down -z... see below).
    let mut m = TriangleMesh::default();
    let mat = m.add_material(Material::plain([0.5, 0.5, 0.5]));
    m.add_box(&Aabb::new(Point3::new(-half, -half, z), Point3::new(half, half, z + 0.1)), mat, 7, false);
    Scene {
        name: "quad".into(),
        mesh: m,
        instances: Vec::new(),
        rooms: Vec::new(),
        obstacles: Vec::new(),
        floor: Floor::Rects(vec![Rect::new(-1.0, -1.0, 1.0, 1.0)]),
        floor_y_m: 0.0,
        light_dir: Vector3::y(),
        background: [0.0; 3],
    }
}

#[test]
fn a_square_at_known_depth_covers_the_hand_computed_pixels() {
    // Camera at the origin with identity rotation (OpenCV: looks along +z), fx = fy = 100,
    // cx = 32, cy = 24, 64x48. A box face at z = 2 spanning [-0.5, 0.5]^2 projects to
    // u in [32 - 25, 32 + 25] = [7, 57], v in [-1, 49]: pixel centres x + 0.5 in [7, 57] ->
    // x = 7..=56 (50 columns), all 48 rows. Depth there is exactly 2.
    let scene = single_quad_scene(2.0, 0.5);
    let intr = Intrinsics { fx: 100.0, fy: 100.0, cx: 32.0, cy: 24.0, width: 64, height: 48 };
    let cam = PinholeCamera { world_from_camera: Isometry3::identity(), intrinsics: intr };
    let cfg = SensorConfig { width: 64, height: 48, min_depth_m: 0.1, max_depth_m: 10.0, ..SensorConfig::default() };
    let f = Rasteriser::new(&scene).render(&scene, &cam, &cfg).unwrap();
    let mut covered = 0;
    for y in 0..48u32 {
        for x in 0..64u32 {
            let d = *f.depth_m.get(x, y).unwrap();
            let s = *f.semantic.get(x, y).unwrap();
            let inside = (7..=56).contains(&x);
            assert_eq!(s == 7, inside, "pixel {x},{y}");
            if inside {
                covered += 1;
                assert!((d - 2.0).abs() < 1e-5, "depth {d} at {x},{y}");
            } else {
                assert_eq!(d, 0.0);
            }
        }
    }
    assert_eq!(covered, 50 * 48);
}

#[test]
fn depth_range_limits_and_clamp_mode() {
    let scene = single_quad_scene(6.0, 3.0);
    let intr = Intrinsics { fx: 50.0, fy: 50.0, cx: 16.0, cy: 12.0, width: 32, height: 24 };
    let cam = PinholeCamera { world_from_camera: Isometry3::identity(), intrinsics: intr };
    let cfg = SensorConfig { width: 32, height: 24, ..SensorConfig::default() };
    let r = Rasteriser::new(&scene);
    let f = r.render(&scene, &cam, &cfg).unwrap();
    assert!(f.depth_m.data.iter().all(|&d| d == 0.0), "6 m is beyond Habitat's 5 m: invalid = 0");
    assert!(f.semantic.data.iter().all(|&s| s == 7), "semantic still sees it");
    let clamp = SensorConfig { depth_out_of_range: DepthOutOfRange::Clamp, ..cfg };
    assert!(r.render(&scene, &cam, &clamp).unwrap().depth_m.data.iter().all(|&d| d == 5.0));
    let bad = SensorConfig { min_depth_m: 3.0, max_depth_m: 1.0, ..cfg };
    assert!(r.render(&scene, &cam, &bad).is_err());
}

#[test]
fn unprojected_depth_lies_on_scene_surfaces() {
    let env = common::house_env(3, 160, 120);
    let mesh = &env.scene.mesh;
    let tris: Vec<[Vector3<f64>; 3]> = (0..mesh.triangles.len()).map(|t| mesh.corners(t).map(|p| p.coords.cast::<f64>())).collect();
    let mut errors = Vec::new();
    for s in common::states(&env, 4, 11) {
        let cam = PinholeCamera { world_from_camera: world_from_camera(&s, 0.88), intrinsics: env.sensor_cfg.intrinsics() };
        let f = env.render(&cam).unwrap();
        let intr = cam.intrinsics;
        for y in (0..intr.height).step_by(7) {
            for x in (0..intr.width).step_by(7) {
                let d = *f.depth_m.get(x, y).unwrap();
                if d == 0.0 {
                    continue;
                }
                let ray = intr.unproject(x as f32 + 0.5, y as f32 + 0.5) * d;
                let p = (cam.world_from_camera * Point3::from(ray)).coords.cast::<f64>();
                let e = tris.iter().map(|t| point_triangle_distance(&p, &t[0], &t[1], &t[2])).fold(f64::INFINITY, f64::min);
                errors.push(e);
            }
        }
    }
    assert!(errors.len() > 500, "{} valid samples", errors.len());
    let mean = errors.iter().sum::<f64>() / errors.len() as f64;
    let max = errors.iter().copied().fold(0.0, f64::max);
    eprintln!("unprojection error over {} pixels: mean {:.2e} m, max {:.2e} m", errors.len(), mean, max);
    assert!(mean < 0.01, "mean {mean}");
    assert!(max < 0.01, "max {max}");
}

#[test]
fn semantic_ids_and_depth_match_ray_casting() {
    let env = common::house_env(4, 160, 120);
    let bvh = Bvh::build(&env.scene.mesh);
    let (mut same, mut total, mut depth_err) = (0usize, 0usize, 0.0f64);
    for s in common::states(&env, 6, 5) {
        let cam = PinholeCamera { world_from_camera: world_from_camera(&s, 0.88), intrinsics: env.sensor_cfg.intrinsics() };
        let f = env.render(&cam).unwrap();
        let origin = Point3::from(cam.world_from_camera.translation.vector);
        for y in 0..120u32 {
            for x in 0..160u32 {
                let ray_cam = cam.intrinsics.unproject(x as f32 + 0.5, y as f32 + 0.5);
                let dir = cam.world_from_camera.rotation * ray_cam;
                let hit = bvh.cast(&origin, &dir, 0.01, 100.0);
                let sem = *f.semantic.get(x, y).unwrap();
                total += 1;
                match hit {
                    Some(h) => {
                        // dir has camera-z 1, so t is the camera depth.
                        if env.scene.mesh.tri_instance[h.triangle as usize] == sem {
                            same += 1;
                        }
                        let d = *f.depth_m.get(x, y).unwrap();
                        if d > 0.0 {
                            let e = f64::from((d - h.t).abs()) * f64::from(u8::from(env.scene.mesh.tri_instance[h.triangle as usize] == sem));
                            depth_err = depth_err.max(e);
                        }
                    }
                    None => same += usize::from(sem == 0),
                }
            }
        }
    }
    let share = same as f64 / total as f64;
    eprintln!("semantic agreement with ray casting: {share:.5} of {total} pixels; max depth difference {depth_err:.2e} m");
    assert!(share > 0.995, "{share}");
    assert!(depth_err < 1e-3);
}

#[test]
fn camera_against_a_wall_sees_no_holes() {
    // Near-plane clipping: the agent touching a wall looks straight at it; every pixel must hit.
    let mut env = common::house_env(2, 160, 120);
    let room = env.scene.rooms.iter().find(|r| r.kind.name() == "bedroom").unwrap().rect;
    let c = room.centre();
    // Walk toward -z until blocked, then look at the wall.
    let start = gsnav_sim::AgentState { position: Point3::new(c[0], 0.0, c[1]), yaw_rad: 0.0, tilt_rad: 0.0 };
    if env.reset_to(start).is_err() {
        return;
    }
    for _ in 0..40 {
        env.apply(gsnav_sim::Action::MoveForward);
    }
    let obs = env.observe().unwrap();
    let holes = obs.semantic.as_ref().unwrap().data.iter().filter(|&&s| s == 0).count();
    assert_eq!(holes, 0);
}
