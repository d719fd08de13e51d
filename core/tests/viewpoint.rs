//! Virtual viewpoints: initialisation on the guidance trajectory, the analytic gradient of the
//! viewpoint loss against finite differences, and the optimiser clearing an occluded view.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_core::viewpoint::{SampleLookup, ViewpointConfig, ViewpointMode, evaluate_view, initial_viewpoint, select_viewpoint};
use gsnav_renderer::GaussianSet;
use gsnav_renderer::camera::{Intrinsics, look_at};
use gsnav_renderer::raster::{PreparedGaussians, RenderOptions, RenderOutput};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};

fn intrinsics() -> Intrinsics {
    Intrinsics::from_hfov(64, 48, 79f32.to_radians())
}

#[test]
fn initial_viewpoint_prefers_the_turn_closest_to_the_frontier() {
    let traj: Vec<Point3<f32>> =
        [(0.0, 0.0), (0.0, -1.0), (0.0, -2.0), (0.0, -3.0), (-1.0, -3.0), (-2.0, -3.0), (-3.0, -3.0)].iter().map(|&(x, z)| Point3::new(x, 0.88, z)).collect();
    let frontier = Point3::new(-4.0, 0.88, -3.0);
    let init = initial_viewpoint(&traj, &frontier, &Vector3::y(), &ViewpointConfig::default()).unwrap();
    // The turn at (0, -3) is 4 m away (inside r_max = 4) with the only non-zero curvature.
    assert_eq!(init.index, 3, "{init:?}");
    assert!((init.curvature - 1.0).abs() < 1e-6);
    // It looks at the frontier.
    let f = init.world_from_camera.rotation * Vector3::z();
    assert!((f - (frontier - traj[3]).normalize()).norm() < 1e-5);
    // No candidate inside (r_min, r_max] is an error, not a panic.
    assert!(initial_viewpoint(&traj[..1], &Point3::new(0.0, 0.88, -10.0), &Vector3::y(), &ViewpointConfig::default()).is_err());
}

/// On a grid path the literal curvature (between neighbouring cells) is the staircase's: a leg
/// at 63 deg to the axes is a run of 45 deg kinks, the real 63 deg corner before it is a 45 deg
/// kink too, and the kink nearest the frontier wins on closeness. Measured over 0.25 m of arc
/// on each side (`curvature_window_m`), the corner is the only turn and is chosen; and a window
/// of 0 is the literal reading.
#[test]
fn a_curvature_window_finds_the_corner_of_a_staircase_path() {
    let cell = 0.05f32;
    let mut traj: Vec<Point3<f32>> = (0..=60).map(|i| Point3::new(i as f32 * cell, 0.88, 0.0)).collect();
    let corner = traj.len() - 1;
    for k in 1..=40 {
        let last = traj[traj.len() - 1];
        traj.push(Point3::new(last.x + if k % 2 == 1 { cell } else { 0.0 }, 0.88, last.z - cell));
    }
    let end = traj[traj.len() - 1];
    let along = Vector3::new(0.5f32, 0.0, -1.0).normalize();
    let frontier = end + along * 1.2;
    let literal = initial_viewpoint(&traj, &frontier, &Vector3::y(), &ViewpointConfig::default()).unwrap();
    assert!(literal.index > corner + 2, "the literal reading picks a staircase kink on the second leg: {literal:?}");
    assert!((literal.curvature - 1.0).abs() < 1e-6, "a 45 deg kink is the largest angle: {literal:?}");
    let windowed = initial_viewpoint(&traj, &frontier, &Vector3::y(), &ViewpointConfig { curvature_window_m: 0.25, ..ViewpointConfig::default() }).unwrap();
    assert!(windowed.index.abs_diff(corner) <= 1, "the corner, at {corner}: {windowed:?}");
    let zero = initial_viewpoint(&traj, &frontier, &Vector3::y(), &ViewpointConfig { curvature_window_m: 0.0, ..ViewpointConfig::default() }).unwrap();
    assert_eq!(zero.index, literal.index);
    assert!(ViewpointConfig { curvature_window_m: -0.1, ..ViewpointConfig::default() }.validate().is_err());
}

/// The paper's loss read literally, on the nearest pixel (gsnav's defaults read it by opacity
/// and bilinearly).
fn literal() -> ViewpointConfig {
    ViewpointConfig { occlusion_by_opacity: false, vis_sample_lookup: SampleLookup::Nearest, ..ViewpointConfig::default() }
}

fn pose_at(x: [f64; 7]) -> Isometry3<f32> {
    Isometry3::from_parts(
        Translation3::new(x[0] as f32, x[1] as f32, x[2] as f32),
        UnitQuaternion::from_quaternion(Quaternion::new(x[3] as f32, x[4] as f32, x[5] as f32, x[6] as f32)),
    )
}

#[test]
fn viewpoint_loss_gradient_matches_finite_differences() {
    // An empty map renders depth 0 and opacity 0, so every term is a smooth function of the pose
    // (Pr_v = sigmoid(-z_s) through the samples' camera depths, alignment, trajectory); the
    // rendered-image terms use the renderer's own backward pass, checked in gsnav-renderer, and
    // the test below checks `occlusion_by_opacity` where something is drawn.
    let g = GaussianSet::with_sh_degree(0);
    let prepared = PreparedGaussians::new(&g, &RenderOptions { keep_backward_state: true, ..RenderOptions::default() });
    let traj: Vec<Point3<f32>> = (0..8).map(|i| Point3::new(0.3 * i as f32, 0.88, -0.5 * i as f32)).collect();
    let frontier = Point3::new(1.0, 0.9, -5.0);
    let cfg = ViewpointConfig { lambda_opa: 0.01, lambda_vis: 1.0, lambda_cos: 0.5, lambda_traj: 0.1, ..literal() };
    let start = look_at(&Point3::new(0.4, 1.0, -1.5), &(frontier + Vector3::new(0.4, 0.2, 0.0)), &Vector3::y()).unwrap();
    let mut frame = RenderOutput::default();
    let (_, gp, gq) = evaluate_view(&prepared, &intrinsics(), &start, &traj, &frontier, &cfg, &mut frame).unwrap();
    let t = start.translation.vector;
    let q = start.rotation.quaternion();
    let x0 = [t.x, t.y, t.z, q.w, q.i, q.j, q.k].map(f64::from);
    let f =
        |x: [f64; 7]| f64::from(evaluate_view(&prepared, &intrinsics(), &pose_at(x), &traj, &frontier, &cfg, &mut RenderOutput::default()).unwrap().0.total);
    let analytic = [gp[0], gp[1], gp[2], gq[0], gq[1], gq[2], gq[3]].map(f64::from);
    let h = 1e-3;
    for k in 0..7 {
        let (mut a, mut b) = (x0, x0);
        a[k] += h;
        b[k] -= h;
        let fd = (f(a) - f(b)) / (2.0 * h);
        let scale = analytic.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        eprintln!("component {k}: analytic {:.6} fd {fd:.6}", analytic[k]);
        assert!((analytic[k] - fd).abs() <= 2e-3 * scale.max(1e-3), "component {k}: analytic {} vs fd {fd}", analytic[k]);
    }
}

/// A floor-to-ceiling post of splats at z = -2.5 in front of the frontier, and a back wall
/// behind the frontier.
fn occluded_scene() -> GaussianSet {
    let mut g = GaussianSet::with_sh_degree(0);
    for iy in 0..30 {
        let y = 0.1 + 0.06 * iy as f32;
        for ix in 0..6 {
            let x = -0.12 + 0.05 * ix as f32;
            g.push_rgb([x, y, -2.5], [1.0, 0.0, 0.0, 0.0], [0.035f32.ln(); 3], 3.0, [0.8, 0.2, 0.2]);
        }
        for ix in 0..80 {
            let x = -2.0 + 0.05 * ix as f32;
            g.push_rgb([x, y, -6.0], [1.0, 0.0, 0.0, 0.0], [0.04f32.ln(); 3], 3.0, [0.2, 0.6, 0.3]);
        }
    }
    g
}

#[test]
fn optimisation_clears_an_occluded_view_of_the_frontier() {
    let g = occluded_scene();
    let frontier = Point3::new(0.0, 0.9, -4.5);
    // Guidance trajectory: straight toward the frontier, then stepping aside around the post.
    let traj: Vec<Point3<f32>> = (0..12).map(|i| Point3::new(if i < 4 { 0.0 } else { -0.15 * (i - 3) as f32 }, 0.9, -0.25 * i as f32)).collect();
    let k = Intrinsics::from_hfov(96, 72, 79f32.to_radians());
    let agent = Point3::new(0.0, 0.9, 0.0);
    // The paper's loss read literally on the nearest pixel, with the bilinear lookup, and with
    // both gsnav defaults (the bilinear lookup and `occlusion_by_opacity`).
    let base = ViewpointConfig { keep_fpvs: true, ..literal() };
    for cfg in [base, ViewpointConfig { vis_sample_lookup: SampleLookup::Bilinear, ..base }, ViewpointConfig { keep_fpvs: true, ..ViewpointConfig::default() }]
    {
        clears_the_view(&g, &k, &agent, &traj, &frontier, &cfg);
    }
    // Ablation modes.
    let no_opt = select_viewpoint(&g, &k, &agent, &traj, &frontier, &Vector3::y(), &ViewpointConfig { mode: ViewpointMode::InitialOnly, ..base }).unwrap();
    assert_eq!(no_opt.iterations.len(), 1);
    let from_agent = select_viewpoint(&g, &k, &agent, &traj, &frontier, &Vector3::y(), &ViewpointConfig { mode: ViewpointMode::FromAgent, ..base }).unwrap();
    assert!(from_agent.initial.is_none());
    assert!((from_agent.world_from_camera.translation.vector - agent.coords).norm() < 1e-6);
}

fn clears_the_view(g: &GaussianSet, k: &Intrinsics, agent: &Point3<f32>, traj: &[Point3<f32>], frontier: &Point3<f32>, cfg: &ViewpointConfig) {
    let (k, frontier) = (*k, *frontier);
    eprintln!("{:?}, occlusion_by_opacity {}", cfg.vis_sample_lookup, cfg.occlusion_by_opacity);
    let result = select_viewpoint(g, &k, agent, traj, &frontier, &Vector3::y(), cfg).unwrap();
    let first = result.iterations.first().unwrap().losses;
    let last = result.iterations.last().unwrap().losses;
    eprintln!("initial {:?}\nstart {first:?}\nend   {last:?}", result.initial);
    for (i, it) in result.iterations.iter().enumerate().step_by(5) {
        eprintln!(
            "  {i}: t {:?} L {:.4} vis {:.3} opa {:.3}",
            it.world_from_camera.translation.vector.as_slice(),
            it.losses.total,
            it.losses.visible_share,
            it.losses.opacity
        );
    }
    assert_eq!(result.iterations.len(), 41);
    assert!(result.iterations.iter().all(|i| i.fpv.is_some()));
    assert!(last.total < first.total, "L {} -> {}", first.total, last.total);
    assert!(last.visible_share > first.visible_share, "visible share {} -> {}", first.visible_share, last.visible_share);
    // The gaze point (the frontier's projection, where the annotation draws it) lies inside the
    // final FPV. (With the paper's lambda_c = 0.01 the view is not pulled to centre it.)
    let cam_from_world = result.world_from_camera.inverse();
    let (u, v) = k.project(&(cam_from_world * frontier).coords).unwrap();
    eprintln!("frontier projects to ({u:.1}, {v:.1}) in the {}x{} FPV", k.width, k.height);
    assert!(u >= 0.0 && v >= 0.0 && u < k.width as f32 && v < k.height as f32, "({u}, {v})");
}

/// A cloud of four very large faint splats around the frontier (the rendered opacity and
/// expected depth vary smoothly with the pose and little from pixel to pixel), a guidance
/// trajectory, the frontier and a starting pose looking just past it.
fn faint_cloud() -> (GaussianSet, Vec<Point3<f32>>, Point3<f32>, Isometry3<f32>) {
    let mut g = GaussianSet::with_sh_degree(0);
    for (i, c) in [[0.6, 0.9, -4.0], [1.4, 1.1, -5.5], [0.9, 0.6, -6.5], [1.8, 0.8, -4.5]].into_iter().enumerate() {
        g.push_rgb(c, [1.0, 0.0, 0.0, 0.0], [3.0f32.ln(); 3], -0.5 + 0.3 * i as f32, [0.5, 0.5, 0.5]);
    }
    let traj: Vec<Point3<f32>> = (0..8).map(|i| Point3::new(0.3 * i as f32, 0.88, -0.5 * i as f32)).collect();
    let frontier = Point3::new(1.0, 0.9, -5.0);
    let start = look_at(&Point3::new(0.4, 1.0, -1.5), &(frontier + Vector3::new(0.4, 0.2, 0.0)), &Vector3::y()).unwrap();
    (g, traj, frontier, start)
}

/// The loss gradient against finite differences where the samples' pixels are partly opaque:
/// a cloud of very large faint splats around the frontier, so that the rendered opacity and
/// expected depth vary smoothly with the pose and little from pixel to pixel (a sample reads
/// the pixel it falls in, and a step that moves it across a pixel edge jumps by the
/// difference), and both factors of `Pr_v = 1 - O~ (1 - sigmoid(D~ - z))` carry gradient.
#[test]
fn viewpoint_loss_gradient_matches_finite_differences_through_a_faint_cloud() {
    let (g, traj, frontier, start) = faint_cloud();
    let prepared = PreparedGaussians::new(&g, &RenderOptions { keep_backward_state: true, ..RenderOptions::default() });
    // No trajectory term: the paper detaches L_opa inside L_traj, so its analytic gradient leaves
    // out a path that finite differences see wherever something is drawn.
    let cfg = ViewpointConfig { lambda_opa: 0.01, lambda_vis: 1.0, lambda_cos: 0.5, lambda_traj: 0.0, occlusion_by_opacity: true, ..literal() };
    let mut frame = RenderOutput::default();
    let (losses, gp, gq) = evaluate_view(&prepared, &intrinsics(), &start, &traj, &frontier, &cfg, &mut frame).unwrap();
    // The samples see through the cloud only in part.
    assert!(losses.visible_share > 0.05 && losses.visible_share < 0.95, "{losses:?}");
    let t = start.translation.vector;
    let q = start.rotation.quaternion();
    let x0 = [t.x, t.y, t.z, q.w, q.i, q.j, q.k].map(f64::from);
    let f =
        |x: [f64; 7]| f64::from(evaluate_view(&prepared, &intrinsics(), &pose_at(x), &traj, &frontier, &cfg, &mut RenderOutput::default()).unwrap().0.total);
    let analytic = [gp[0], gp[1], gp[2], gq[0], gq[1], gq[2], gq[3]].map(f64::from);
    let scale = analytic.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    // The position only: a rotation moves every sample across the image at once, and a sample
    // reads the pixel it falls in, so rotation steps jump (the rotation chain of the same
    // per-sample terms is checked on the empty map above). A position step that moves one
    // sample across a pixel edge jumps too: each component must agree at one of three step
    // sizes (a wrong gradient agrees at none).
    for k in 0..3 {
        let fds: Vec<f64> = [1e-3, 4e-4, 1.6e-4]
            .iter()
            .map(|h| {
                let (mut a, mut b) = (x0, x0);
                a[k] += h;
                b[k] -= h;
                (f(a) - f(b)) / (2.0 * h)
            })
            .collect();
        eprintln!("component {k}: analytic {:.6} fd {fds:.6?}", analytic[k]);
        assert!(fds.iter().any(|fd| (analytic[k] - fd).abs() <= 1e-2 * scale.max(1e-3)), "component {k}: analytic {} vs fd {fds:?}", analytic[k]);
    }
}

/// A frontier is the edge of what the map holds: past it nothing is drawn (opacity 0, expected
/// depth 0). Here the post of `occluded_scene` stands in front of the frontier and nothing
/// stands behind it. Read literally, `sigmoid(0 - z_s)` counts the samples on those empty
/// pixels as hidden even with nothing between the camera and the frontier. With
/// `occlusion_by_opacity` they count as visible, the optimisation lowers L and raises the
/// visible share, and the gaze point stays in the FPV at every iteration.
#[test]
fn unobserved_space_past_the_frontier_does_not_hide_it() {
    let mut g = GaussianSet::with_sh_degree(0);
    for iy in 0..30 {
        for ix in 0..6 {
            g.push_rgb([-0.12 + 0.05 * ix as f32, 0.1 + 0.06 * iy as f32, -2.5], [1.0, 0.0, 0.0, 0.0], [0.035f32.ln(); 3], 3.0, [0.8, 0.2, 0.2]);
        }
    }
    let frontier = Point3::new(0.0, 0.9, -4.5);
    let traj: Vec<Point3<f32>> = (0..12).map(|i| Point3::new(if i < 4 { 0.0 } else { -0.15 * (i - 3) as f32 }, 0.9, -0.25 * i as f32)).collect();
    let k = Intrinsics::from_hfov(96, 72, 79f32.to_radians());
    let agent = Point3::new(0.0, 0.9, 0.0);
    // From beside the post, with nothing between the camera and the frontier, every sample is
    // visible.
    let beside = look_at(&Point3::new(-1.0, 0.9, -2.0), &frontier, &Vector3::y()).unwrap();
    let prepared = PreparedGaussians::new(&g, &RenderOptions { keep_backward_state: true, ..RenderOptions::default() });
    let (read_literally, _, _) = evaluate_view(&prepared, &k, &beside, &traj, &frontier, &literal(), &mut RenderOutput::default()).unwrap();
    assert!(read_literally.visible_share < 0.2, "{read_literally:?}");
    // On the nearest pixel and with the bilinear lookup (the defaults).
    for cfg in [ViewpointConfig { occlusion_by_opacity: true, ..literal() }, ViewpointConfig::default()] {
        let (clear, _, _) = evaluate_view(&prepared, &k, &beside, &traj, &frontier, &cfg, &mut RenderOutput::default()).unwrap();
        assert!(clear.visible_share > 0.99, "{cfg:?}: {clear:?}");
        keeps_the_frontier_in_view(&g, &k, &agent, &traj, &frontier, &cfg);
    }
}

fn keeps_the_frontier_in_view(g: &GaussianSet, k: &Intrinsics, agent: &Point3<f32>, traj: &[Point3<f32>], frontier: &Point3<f32>, cfg: &ViewpointConfig) {
    let (k, frontier) = (*k, *frontier);
    let result = select_viewpoint(g, &k, agent, traj, &frontier, &Vector3::y(), cfg).unwrap();
    let first = result.iterations.first().unwrap().losses;
    let last = result.iterations.last().unwrap().losses;
    eprintln!("start {first:?}\nend   {last:?}");
    assert!(last.total < first.total, "L {} -> {}", first.total, last.total);
    assert!(last.visible_share > first.visible_share, "visible share {} -> {}", first.visible_share, last.visible_share);
    for (i, it) in result.iterations.iter().enumerate() {
        let (u, v) = k.project(&(it.world_from_camera.inverse() * frontier).coords).unwrap();
        assert!(u >= 0.0 && v >= 0.0 && u < k.width as f32 && v < k.height as f32, "iteration {i}: the frontier projects to ({u}, {v})");
    }
}

/// With `vis_sample_lookup = "bilinear"` the loss is continuous in the pose, and its gradient
/// (through the rendered depth and opacity, the samples' depths and, new with the lookup, the
/// image-space slope of the visibility at each sample's projection) matches finite differences
/// in every component, rotation included, with one step size, through the faint cloud above,
/// read literally and with `occlusion_by_opacity` (within 0.7 % of the largest component). The
/// same check on the nearest-pixel lookup is off by 88-139 %: a rotation carries the image and
/// the samples across the pixels together, so the rendered values at a sample's fixed pixel
/// change (which the analytic gradient sees) while the sample itself sees much the same ray
/// (which finite differences see). The interpolation is piecewise linear, with kinks at the
/// pixel centres, so a scene of sharp small splats, whose value changes steeply between
/// neighbouring pixels, would need steps smaller than a pixel's share of the kink spacing.
#[test]
fn bilinear_sample_lookup_makes_the_loss_gradient_match_finite_differences_in_rotation() {
    let (g, traj, frontier, start) = faint_cloud();
    let prepared = PreparedGaussians::new(&g, &RenderOptions { keep_backward_state: true, ..RenderOptions::default() });
    let t = start.translation.vector;
    let q = start.rotation.quaternion();
    let x0 = [t.x, t.y, t.z, q.w, q.i, q.j, q.k].map(f64::from);
    // The largest relative disagreement over the seven components, at step h.
    let worst = |cfg: &ViewpointConfig, h: f64| -> f64 {
        let (losses, gp, gq) = evaluate_view(&prepared, &intrinsics(), &start, &traj, &frontier, cfg, &mut RenderOutput::default()).unwrap();
        assert!(losses.visible_share > 0.05 && losses.visible_share < 0.95, "{losses:?}");
        let f =
            |x: [f64; 7]| f64::from(evaluate_view(&prepared, &intrinsics(), &pose_at(x), &traj, &frontier, cfg, &mut RenderOutput::default()).unwrap().0.total);
        let analytic = [gp[0], gp[1], gp[2], gq[0], gq[1], gq[2], gq[3]].map(f64::from);
        let scale = analytic.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-3);
        (0..7)
            .map(|k| {
                let (mut a, mut b) = (x0, x0);
                a[k] += h;
                b[k] -= h;
                let fd = (f(a) - f(b)) / (2.0 * h);
                eprintln!("{:?} opacity {}: component {k}: analytic {:.6} fd {fd:.6}", cfg.vis_sample_lookup, cfg.occlusion_by_opacity, analytic[k]);
                (analytic[k] - fd).abs() / scale
            })
            .fold(0.0, f64::max)
    };
    // No trajectory term (L_opa is detached inside it, see above).
    for occlusion_by_opacity in [false, true] {
        let cfg = ViewpointConfig {
            lambda_opa: 0.01,
            lambda_vis: 1.0,
            lambda_cos: 0.5,
            lambda_traj: 0.0,
            occlusion_by_opacity,
            vis_sample_lookup: SampleLookup::Bilinear,
            ..literal()
        };
        let err = worst(&cfg, 1e-3);
        assert!(err < 1e-2, "bilinear, occlusion_by_opacity {occlusion_by_opacity}: worst relative error {err}");
        let nearest = worst(&ViewpointConfig { vis_sample_lookup: SampleLookup::Nearest, ..cfg }, 1e-3);
        eprintln!("occlusion_by_opacity {occlusion_by_opacity}: worst relative error bilinear {err:.2e}, nearest {nearest:.2e}");
        assert!(nearest > 5.0 * err.max(1e-3), "the nearest-pixel lookup agrees too ({nearest}): the scene does not test the lookup");
    }
}
