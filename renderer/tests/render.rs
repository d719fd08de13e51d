//! Rasteriser behaviour against independent computations: a brute-force f64 per-pixel
//! evaluator written separately from the tiled code, closed-form depths, and known points
//! through the top-down and panorama cameras.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_renderer::camera::{Intrinsics, OrthographicCamera, PanoramaCamera, PinholeCamera, frame_all, look_at};
use gsnav_renderer::raster::{Rasteriser, RenderOptions, RenderOutput, render};
use gsnav_renderer::reference::render_reference;
use gsnav_renderer::{Camera, GaussianSet, data, ply};
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

mod common;
use common::{Pose64, Rules, render64};

/// Large, fully opaque splats stacked in depth: alpha is clipped at MAX_ALPHA at their centres
/// and pixels covered by three of them terminate early.
fn saturating_scene() -> GaussianSet {
    let mut g = GaussianSet::with_sh_degree(0);
    // Six big splats around the optical axis, 3 to 6 m away: near the axis each has
    // alpha ~ MAX_ALPHA, so pixels there reach T <= 1e-4 before the last splat.
    let specs = [
        ([0.0, 0.0, 3.0], [0.5, 0.45, 0.1], [1.0, 0.2, 0.1]),
        ([0.1, 0.05, 3.6], [0.6, 0.5, 0.2], [0.1, 0.9, 0.2]),
        ([-0.1, -0.05, 4.2], [0.7, 0.6, 0.3], [0.2, 0.3, 1.0]),
        ([0.05, 0.1, 4.8], [0.8, 0.7, 0.4], [0.9, 0.9, 0.9]),
        ([0.4, -0.3, 3.3], [0.15, 0.8, 0.1], [0.5, 0.1, 0.7]),
        ([-0.05, 0.0, 5.5], [1.0, 0.9, 0.5], [0.3, 0.6, 0.1]),
    ];
    for (i, (mean, scale, rgb)) in specs.into_iter().enumerate() {
        let rot = UnitQuaternion::from_euler_angles(0.3 * i as f32, 0.2, -0.4 * i as f32);
        let q = rot.quaternion();
        g.push_rgb(mean, [q.w, q.i, q.j, q.k], scale.map(f32::ln), f32::INFINITY, rgb);
    }
    g
}

fn test_camera(width: u32, height: u32) -> PinholeCamera {
    PinholeCamera { world_from_camera: Isometry3::identity(), intrinsics: Intrinsics::from_hfov(width, height, 60f32.to_radians()) }
}

#[test]
fn saturating_splats_match_a_brute_force_evaluator() {
    let g = saturating_scene();
    let cam = test_camera(96, 72);
    for max_alpha in [0.99f32, 0.999] {
        let opts = RenderOptions { max_alpha, background: [0.25, 0.5, 0.75], ..RenderOptions::default() };
        let ours = render(&g, &Camera::Pinhole(cam), &opts).unwrap();
        let bg = opts.background.map(f64::from);
        let reference = render64(&g, &Pose64::from_isometry(&cam.world_from_camera), &cam.intrinsics, &Rules::hard(f64::from(max_alpha), bg), None);
        let terminated = reference.terminated;
        let mut worst = 0.0f64;
        for p in 0..reference.colour.len() {
            for ch in 0..3 {
                worst = worst.max((f64::from(ours.colour[p][ch]) - reference.colour[p][ch]).abs());
            }
            worst = worst.max((f64::from(ours.opacity[p]) - reference.opacity[p]).abs());
            worst = worst.max((f64::from(ours.depth_acc[p]) - reference.depth_acc[p]).abs() / 6.0);
        }
        assert!(worst <= 1e-4, "max_alpha {max_alpha}: worst error {worst}");
        // The scene really saturates: alpha hits the clamp and pixels stop early.
        let centre = (36 * 96 + 48) as usize;
        assert!(ours.opacity[centre] > 0.99, "{}", ours.opacity[centre]);
        assert!(terminated > 100, "only {terminated} pixels terminated");
    }
}

#[test]
fn tiled_and_plain_renderers_agree_on_real_splats() {
    let Some(dir) = data::data_dir_or_skip("renderer cross-check on playbot") else { return };
    let g = ply::read_ply(dir.join("splats/playbot_lod5.ply")).unwrap();
    let cam = frame_all(&g, &-Vector3::y(), 60f32.to_radians(), 160, 120).unwrap();
    for (rasteriser, tile_size) in [(Rasteriser::Tiles, Some(8)), (Rasteriser::Tiles, Some(16)), (Rasteriser::Scatter, None)] {
        let opts = RenderOptions { tile_size, rasteriser, ..RenderOptions::default() };
        let a = render(&g, &Camera::Pinhole(cam), &opts).unwrap();
        let b = render_reference(&g, &Camera::Pinhole(cam), &opts).unwrap();
        let worst = a.colour.iter().zip(&b.colour).flat_map(|(x, y)| (0..3).map(move |c| (x[c] - y[c]).abs())).fold(0.0f32, f32::max);
        assert!(worst < 2e-5, "{rasteriser:?} tile {tile_size:?}: {worst}");
        assert_eq!(a.stats.contributions, b.stats.contributions);
    }
}

/// Every output but `last_contributor` (whose indexing differs by design) must be identical.
fn assert_same_render(what: &str, a: &RenderOutput, b: &RenderOutput) {
    assert!(a.colour == b.colour, "{what}: colour");
    assert!(a.opacity == b.opacity, "{what}: opacity");
    assert!(a.depth_acc == b.depth_acc, "{what}: accumulated depth");
    assert!(a.depth_expected == b.depth_expected, "{what}: expected depth");
    assert!(a.dominant_id == b.dominant_id, "{what}: dominant id");
    assert!(a.semantic == b.semantic, "{what}: semantic");
    assert!(a.transmittance == b.transmittance, "{what}: transmittance");
    assert_eq!(a.stats.contributions, b.stats.contributions, "{what}: contributions");
}

#[test]
fn scatter_renders_equal_tile_renders_bit_for_bit() {
    // The splat-order path evaluates the tile path's lane groups with its arithmetic, in the
    // same per-pixel order: the images must be identical, not merely close.
    let scatters = common::cpu_scatters();
    let mut cases: Vec<(String, GaussianSet, PinholeCamera)> = vec![("saturating".into(), saturating_scene(), test_camera(96, 72))];
    if let Some(dir) = data::data_dir_or_skip("scatter vs tile renders of real splat files") {
        for (name, up) in [("playbot_lod5", -Vector3::y()), ("donut", Vector3::z()), ("guitar_opacity_gt0.5", -Vector3::y())] {
            let g = ply::read_ply(dir.join(format!("splats/{name}.ply"))).unwrap();
            let cam = frame_all(&g, &up, 60f32.to_radians(), 160, 120).unwrap();
            // Also from closer in (larger splats, many terminated pixels) and at an odd width.
            let near = PinholeCamera {
                world_from_camera: cam.world_from_camera * Translation3::new(0.0, 0.0, 0.5 * cam.world_from_camera.translation.vector.norm()),
                intrinsics: Intrinsics::from_hfov(157, 101, 70f32.to_radians()),
            };
            cases.push((name.into(), g.clone(), cam));
            cases.push((format!("{name} near, 157x101"), g, near));
        }
    }
    for (_, g, _) in &mut cases {
        // Labels, so the semantic output (the largest-weight splat's label) is compared too.
        g.labels = Some((0..g.len() as u32).map(|i| i % 7).collect());
    }
    for (name, g, cam) in &cases {
        for (max_alpha, background, smooth_cutoff) in [(0.99, [0.0; 3], false), (0.999, [0.25, 0.5, 0.75], false), (0.99, [0.1, 0.2, 0.3], true)] {
            let opts = RenderOptions {
                max_alpha,
                background,
                smooth_cutoff,
                dominant_id: true,
                semantic: true,
                keep_backward_state: true,
                ..RenderOptions::default()
            };
            let scatter = render(g, &Camera::Pinhole(*cam), &RenderOptions { rasteriser: Rasteriser::Scatter, ..opts }).unwrap();
            assert_eq!(scatter.rasteriser, if scatters { Rasteriser::Scatter } else { Rasteriser::Tiles });
            for tile_size in [Some(8), Some(16)] {
                let tiles = render(g, &Camera::Pinhole(*cam), &RenderOptions { rasteriser: Rasteriser::Tiles, tile_size, ..opts }).unwrap();
                assert_eq!(tiles.rasteriser, Rasteriser::Tiles);
                assert_same_render(&format!("{name}, max_alpha {max_alpha}, smooth {smooth_cutoff}, tile {tile_size:?}"), &scatter, &tiles);
            }
            assert!(scatter.stats.contributions > 1000 || name == "saturating", "{name}: only {} contributions", scatter.stats.contributions);
        }
    }
}

#[test]
fn expected_depth_of_one_opaque_splat_is_its_distance() {
    for distance in [0.5f32, 2.0, 7.3, 40.0] {
        let mut g = GaussianSet::with_sh_degree(0);
        g.push_rgb([0.0, 0.0, distance], [1.0, 0.0, 0.0, 0.0], [0.05f32.ln(); 3], f32::INFINITY, [1.0, 1.0, 1.0]);
        let cam = test_camera(64, 48);
        let out = render(&g, &Camera::Pinhole(cam), &RenderOptions::default()).unwrap();
        // The centre pixels straddle the optical axis; every covered pixel has ED = z.
        for p in 0..out.opacity.len() {
            if out.opacity[p] > 0.01 {
                let rel = (out.depth_expected[p] - distance).abs() / distance;
                assert!(rel <= 1e-4, "distance {distance}: pixel {p} ED {} ({rel})", out.depth_expected[p]);
                assert!((out.depth_acc[p] - out.opacity[p] * distance).abs() <= 1e-4 * distance);
            }
        }
        assert!(out.opacity.iter().any(|&a| a > 0.3));
    }
}

/// One small splat at `point`; returns the pixel with the highest opacity.
fn brightest_pixel(point: [f32; 3], camera: &Camera) -> (u32, u32, f32) {
    let mut g = GaussianSet::with_sh_degree(0);
    g.push_rgb(point, [1.0, 0.0, 0.0, 0.0], [0.01f32.ln(); 3], 5.0, [1.0, 1.0, 1.0]);
    let out = render(&g, camera, &RenderOptions::default()).unwrap();
    let (i, a) = out.opacity.iter().enumerate().fold((0, 0.0f32), |best, (i, &a)| if a > best.1 { (i, a) } else { best });
    ((i as u32) % out.width, (i as u32) / out.width, a)
}

#[test]
fn top_down_camera_places_a_point_at_its_pixel() {
    let up = Unit::new_normalize(Vector3::y());
    // Image x = +X, image down = +Z, 5 cm per pixel, centred on (2, 0, -1).
    let cam = OrthographicCamera::top_down(&Point3::new(2.0, 0.0, -1.0), &up, &Vector3::z(), 200, 160, 0.05, (-0.5, 2.5)).unwrap();
    for &(x, y, z) in &[(2.012f32, 1.0f32, -0.987f32), (3.01, 0.2, -1.52), (0.03, 2.4, 2.91), (-2.93, 0.0, -4.79)] {
        let expected_u = ((x - 2.0) / 0.05 + 100.0).floor() as u32;
        let expected_v = ((z + 1.0) / 0.05 + 80.0).floor() as u32;
        let (u, v, a) = brightest_pixel([x, y, z], &Camera::Orthographic(cam));
        assert!(a > 0.1, "point not drawn");
        assert_eq!((u, v), (expected_u, expected_v), "point ({x},{y},{z})");
        let (pu, pv) = cam.project_world(&Point3::new(x, y, z));
        assert_eq!((pu.floor() as u32, pv.floor() as u32), (u, v));
    }
    // Outside the height band the point disappears.
    let (_, _, a) = brightest_pixel([2.0, 3.0, -1.0], &Camera::Orthographic(cam));
    assert_eq!(a, 0.0);
}

#[test]
fn panorama_places_a_point_at_its_pixel() {
    // Rig at (1, 0.88, 2), facing world -Z (Y up).
    let eye = Point3::new(1.0, 0.88, 2.0);
    let rig = look_at(&eye, &(eye + Vector3::new(0.0, 0.0, -1.0)), &Vector3::y()).unwrap();
    let pano = PanoramaCamera::paper(rig);
    for &(yaw_deg, pitch_deg) in &[(0.0f32, 0.0f32), (90.0, 10.0), (-150.0, -30.0), (175.0, 50.0), (-45.0, 60.0)] {
        let (yaw, pitch) = (yaw_deg.to_radians(), pitch_deg.to_radians());
        // Direction in the rig frame (x right, y down, z forward), then in the world.
        let d_rig = Vector3::new(yaw.sin() * pitch.cos(), -pitch.sin(), yaw.cos() * pitch.cos());
        let point = eye + rig.rotation * d_rig * 3.0;
        let (u, v) = pano.project_direction(&d_rig).unwrap();
        let (pu, pv, a) = brightest_pixel([point.x, point.y, point.z], &Camera::Panorama(pano));
        assert!(a > 0.1, "yaw {yaw_deg} pitch {pitch_deg}: not drawn");
        assert!(
            (pu as f32 - u.floor()).abs() <= 1.0 && (pv as f32 - v.floor()).abs() <= 1.0,
            "yaw {yaw_deg} pitch {pitch_deg}: drawn at ({pu},{pv}), expected ({u},{v})"
        );
        let (_, y2, p2) = pano.pixel_direction(u, v);
        assert!((y2 - yaw).abs() < 1e-3 && (p2 - pitch).abs() < 1e-3);
    }
    // Straight ahead lands in the middle view's centre column.
    let (u, _, _) = brightest_pixel([1.0, 0.88, -1.0], &Camera::Panorama(pano));
    assert!((179..=180).contains(&u), "{u}");
}

#[test]
fn dominant_id_and_semantic_label_follow_the_largest_weight() {
    let mut g = GaussianSet::with_sh_degree(0);
    g.labels = Some(Vec::new());
    g.push_rgb([0.0, 0.0, 2.0], [1.0, 0.0, 0.0, 0.0], [0.2f32.ln(); 3], 0.5, [1.0, 0.0, 0.0]); // opacity 0.62, front
    g.push_rgb([0.0, 0.0, 3.0], [1.0, 0.0, 0.0, 0.0], [0.3f32.ln(); 3], f32::INFINITY, [0.0, 1.0, 0.0]); // opaque, behind
    g.labels = Some(vec![7, 9]);
    let cam = test_camera(64, 48);
    let opts = RenderOptions { dominant_id: true, semantic: true, ..RenderOptions::default() };
    let out = render(&g, &Camera::Pinhole(cam), &opts).unwrap();
    let centre = (24 * 64 + 32) as usize;
    // Front weight ~0.62, back weight ~0.99 * 0.38: the front splat dominates at the centre.
    assert_eq!(out.dominant_id.as_ref().unwrap()[centre], 0);
    assert_eq!(out.semantic.as_ref().unwrap()[centre], 7);
    // Near the edge of the front splat the opaque one behind wins.
    let edge = (24 * 64 + 32 + 12) as usize;
    assert_eq!(out.semantic.as_ref().unwrap()[edge], 9, "opacity {}", out.opacity[edge]);
    assert_eq!(out.semantic.as_ref().unwrap()[0], u32::MAX);
    // Asking for labels on an unlabelled set is an error, not a panic.
    g.labels = None;
    assert!(render(&g, &Camera::Pinhole(cam), &opts).is_err());
}

#[test]
fn real_splats_render_to_finite_non_empty_images() {
    let Some(dir) = data::data_dir_or_skip("rendering real splat files") else { return };
    for (name, up) in [("playbot_lod4.ply", -Vector3::y()), ("donut.ply", Vector3::z()), ("guitar_opacity_gt0.5.ply", -Vector3::y())] {
        let g = ply::read_ply(dir.join("splats").join(name)).unwrap();
        let cam = frame_all(&g, &up, 60f32.to_radians(), 320, 240).unwrap();
        let out = render(&g, &Camera::Pinhole(cam), &RenderOptions::default()).unwrap();
        assert!(out.colour.iter().all(|c| c.iter().all(|v| v.is_finite())), "{name}");
        assert!(out.depth_expected.iter().all(|v| v.is_finite()), "{name}");
        let covered = out.opacity.iter().filter(|&&a| a > 0.5).count() as f32 / out.opacity.len() as f32;
        assert!((0.02..0.9).contains(&covered), "{name}: {covered} of the image covered");
        // Not one flat colour: the object has texture.
        let mean: f32 = out.colour.iter().map(|c| c[0]).sum::<f32>() / out.colour.len() as f32;
        let var: f32 = out.colour.iter().map(|c| (c[0] - mean).powi(2)).sum::<f32>() / out.colour.len() as f32;
        assert!(var > 1e-3, "{name}: variance {var}");
    }
}

#[test]
fn invalid_options_and_cameras_are_errors() {
    let g = saturating_scene();
    let cam = test_camera(32, 24);
    for opts in [
        RenderOptions { max_alpha: 1.5, ..RenderOptions::default() },
        RenderOptions { near_m: -1.0, ..RenderOptions::default() },
        RenderOptions { tile_size: Some(7), ..RenderOptions::default() },
        RenderOptions { background: [f32::NAN, 0.0, 0.0], ..RenderOptions::default() },
    ] {
        assert!(render(&g, &Camera::Pinhole(cam), &opts).is_err());
    }
    let mut bad = cam;
    bad.intrinsics.fx = 0.0;
    assert!(render(&g, &Camera::Pinhole(bad), &RenderOptions::default()).is_err());
    // NaN splats are skipped by the renderer, never a panic.
    let mut nan = g.clone();
    nan.means[0][0] = f32::NAN;
    nan.rotations[1] = [0.0; 4];
    let out = render(&nan, &Camera::Pinhole(cam), &RenderOptions::default()).unwrap();
    assert!(out.colour.iter().all(|c| c.iter().all(|v| v.is_finite())));
    let _ = Translation3::new(0.0f32, 0.0, 0.0);
}

#[test]
fn auto_scatters_pinhole_views_up_to_640x480() {
    let Some(dir) = data::data_dir_or_skip("the rasteriser choice on real splat files") else { return };
    let scatter = if common::cpu_scatters() { Rasteriser::Scatter } else { Rasteriser::Tiles };
    for (name, up, size, want) in [
        ("donut", Vector3::z(), (160, 120), scatter),
        ("donut", Vector3::z(), (640, 480), scatter),
        ("playbot_lod4", -Vector3::y(), (160, 120), scatter),
        ("playbot_lod4", -Vector3::y(), (641, 480), Rasteriser::Tiles),
    ] {
        let g = ply::read_ply(dir.join(format!("splats/{name}.ply"))).unwrap();
        let cam = frame_all(&g, &up, 60f32.to_radians(), size.0, size.1).unwrap();
        let out = render(&g, &Camera::Pinhole(cam), &RenderOptions::default()).unwrap();
        assert_eq!(out.rasteriser, want, "{name} {size:?}");
    }
}
