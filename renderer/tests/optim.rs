//! Adam: first steps against the closed form, convergence on quadratics, pose recovery with a
//! unit quaternion, and the Gaussian-set optimiser's groups and shape checks.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_renderer::GaussianSet;
use gsnav_renderer::optim::{
    AdamConfig, AdamGroup, GaussianAdam, GaussianGradsRef, GaussianLearningRates, OptimError, PoseAdam, PoseLearningRates, PoseParams,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};

#[test]
fn first_adam_step_moves_each_parameter_by_the_learning_rate_against_its_gradient_sign() {
    // With zero moments, step 1 gives m_hat = g and v_hat = g^2, so dx = -lr g / (|g| + eps).
    let cfg = AdamConfig::default();
    let mut group = AdamGroup::new(4);
    let mut x = [1.0f32, -2.0, 0.5, 3.0];
    let g = [0.3f32, -40.0, 1e-3, 0.0];
    group.step("x", &cfg, 0.01, &mut x, &g).unwrap();
    let expected = [1.0 - 0.01, -2.0 + 0.01, 0.5 - 0.01 * 1e-3 / (1e-3 + 1e-8), 3.0];
    for (a, e) in x.iter().zip(expected) {
        assert!((f64::from(*a) - e).abs() < 1e-6, "{a} vs {e}");
    }
    // Step 2 with the same gradient: m_hat = g, v_hat = g^2 again (bias correction), same move.
    group.step("x", &cfg, 0.01, &mut x, &g).unwrap();
    assert!((x[0] - 0.98).abs() < 1e-6 && (x[1] + 1.98).abs() < 1e-6);
    // Step 3 with the opposite gradient, by hand: m = 0.9*(0.19 g) - 0.1 g over 1 - 0.9^3 etc.
    let mut y = [0.0f32];
    let mut state = AdamGroup::new(1);
    for gk in [1.0f64, 1.0, -1.0] {
        state.step("y", &cfg, 0.1, &mut y, &[gk as f32]).unwrap();
    }
    let (b1, b2) = (0.9f64, 0.999f64);
    let m = [1.0, 1.0, -1.0f64].iter().fold(0.0, |m, g| b1 * m + (1.0 - b1) * g);
    let v = [1.0, 1.0, -1.0f64].iter().fold(0.0, |v, g: &f64| b2 * v + (1.0 - b2) * g * g);
    let third = 0.1 * (m / (1.0 - b1.powi(3))) / ((v / (1.0 - b2.powi(3))).sqrt() + 1e-8);
    assert!((f64::from(y[0]) - (-0.1 - 0.1 - third)).abs() < 1e-6, "{}", y[0]);
    assert_eq!(state.steps(), 3);
}

#[test]
fn adam_minimises_an_ill_conditioned_quadratic() {
    // f(x) = sum a_i (x_i - c_i)^2 with curvatures over four orders of magnitude.
    let a = [1e-2f32, 1.0, 10.0, 100.0];
    let c = [0.5f32, -1.0, 2.0, 0.25];
    let mut x = [3.0f32, 3.0, -3.0, -3.0];
    let mut group = AdamGroup::new(4);
    let cfg = AdamConfig::default();
    for it in 0..3000 {
        let g: Vec<f32> = (0..4).map(|i| 2.0 * a[i] * (x[i] - c[i])).collect();
        let lr = if it < 2000 { 0.05 } else { 0.005 };
        group.step("x", &cfg, lr, &mut x, &g).unwrap();
    }
    for i in 0..4 {
        assert!((x[i] - c[i]).abs() < 1e-2, "x[{i}] = {} vs {}", x[i], c[i]);
    }
}

#[test]
fn adam_rejects_bad_inputs_without_changing_anything() {
    let cfg = AdamConfig::default();
    let mut group = AdamGroup::new(2);
    let mut x = [1.0f32, 2.0];
    assert_eq!(group.step("x", &cfg, 0.1, &mut x, &[1.0]), Err(OptimError::LengthMismatch { what: "x", expected: 2, actual: 1 }));
    assert!(matches!(group.step("x", &cfg, 0.1, &mut x, &[1.0, f32::NAN]), Err(OptimError::NonFiniteGradient { index: 1, .. })));
    assert!(matches!(group.step("x", &cfg, -0.1, &mut x, &[1.0, 1.0]), Err(OptimError::InvalidLearningRate { .. })));
    assert_eq!(x, [1.0, 2.0]);
    assert_eq!(group.steps(), 0);
}

/// Gradient of `|p - p*|^2 + (1 - <q/|q|, q*>^2)`: the quaternion enters normalised, as in the
/// renderer, so its gradient with respect to the raw 4 components is tangential to `q`.
fn pose_loss_grad(pose: &PoseParams, target: &PoseParams) -> ([f32; 3], [f32; 4]) {
    let gp = std::array::from_fn(|i| 2.0 * (pose.position_m[i] - target.position_m[i]));
    let q = pose.quaternion_wxyz.map(f64::from);
    let qt = target.quaternion_wxyz.map(f64::from);
    let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    let qn = q.map(|c| c / norm);
    let dot: f64 = (0..4).map(|i| qn[i] * qt[i]).sum();
    // dL/dqn = -2 dot q*, then through qn = q/|q|: (I - qn qn^T) / |q|.
    let g_n = qt.map(|c| -2.0 * dot * c);
    let radial: f64 = (0..4).map(|i| g_n[i] * qn[i]).sum();
    let gq = std::array::from_fn(|i| ((g_n[i] - radial * qn[i]) / norm) as f32);
    (gp, gq)
}

#[test]
fn pose_adam_recovers_a_target_pose_and_keeps_the_quaternion_unit() {
    let target_iso = Isometry3::from_parts(Translation3::new(1.0, -0.5, 2.0), UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1));
    let start_iso = Isometry3::from_parts(Translation3::new(1.4, -0.1, 1.7), UnitQuaternion::from_euler_angles(0.1, 0.1, 0.8));
    let target = PoseParams::from_isometry(&target_iso);
    let mut pose = PoseParams::from_isometry(&start_iso);
    // Round trip of the parametrisation.
    assert!((pose.to_isometry().to_homogeneous() - start_iso.to_homogeneous()).abs().max() < 1e-6);
    let mut adam = PoseAdam::new(AdamConfig::default(), PoseLearningRates { position_m: 0.01, quaternion: 0.01 });
    for it in 0..600 {
        if it == 400 {
            adam.learning_rates = PoseLearningRates { position_m: 1e-3, quaternion: 1e-3 };
        }
        let (gp, gq) = pose_loss_grad(&pose, &target);
        adam.step(&mut pose, gp, gq).unwrap();
        let norm: f32 = pose.quaternion_wxyz.iter().map(|c| c * c).sum::<f32>().sqrt();
        assert!((norm - 1.0).abs() < 1e-6, "step {it}: |q| = {norm}");
    }
    let got = pose.to_isometry();
    let dp = (got.translation.vector - target_iso.translation.vector).norm();
    let angle_deg = got.rotation.angle_to(&target_iso.rotation).to_degrees();
    println!("pose after {} steps: position error {dp:.2e} m, rotation error {angle_deg:.2e} deg", adam.steps());
    assert!(dp < 1e-4, "{dp}");
    assert!(angle_deg < 0.01, "{angle_deg}");
    // A zero gradient leaves the (unit) pose where it is; a gradient that zeroes q is refused.
    let before = pose;
    let mut fresh = PoseAdam::new(AdamConfig::default(), PoseLearningRates { position_m: 0.1, quaternion: 0.1 });
    fresh.step(&mut pose, [0.0; 3], [0.0; 4]).unwrap();
    assert_eq!(pose, before);
    let mut tiny = PoseParams { position_m: [0.0; 3], quaternion_wxyz: [0.05, 0.0, 0.0, 0.0] };
    let mut big = PoseAdam::new(AdamConfig::default(), PoseLearningRates { position_m: 0.1, quaternion: 0.05 });
    assert_eq!(big.step(&mut tiny, [1.0; 3], [1.0, 0.0, 0.0, 0.0]), Err(OptimError::DegenerateQuaternion));
    assert_eq!(tiny.position_m, [0.0; 3], "pose must be unchanged on error");
    assert_eq!(big.steps(), 0);
}

fn small_set(sh_degree: u32) -> GaussianSet {
    let mut set = GaussianSet::with_sh_degree(sh_degree);
    for i in 0..5 {
        let f = i as f32;
        set.push_rgb([f, -f, 0.5 * f], [1.0, 0.1 * f, 0.0, 0.0], [-1.0, -1.5, -2.0 + 0.1 * f], 0.2 * f, [0.2, 0.4, 0.1 * f]);
    }
    set
}

#[test]
fn gaussian_adam_fits_every_parameter_class_to_a_target() {
    let start = small_set(1);
    let mut target = start.clone();
    for (i, m) in target.means.iter_mut().enumerate() {
        m[0] += 0.3;
        m[2] -= 0.1 * i as f32;
    }
    target.log_scales.iter_mut().for_each(|s| s[1] += 0.5);
    target.rotations.iter_mut().for_each(|q| q[3] += 0.2);
    target.opacity_logits.iter_mut().for_each(|o| *o -= 1.0);
    target.sh.iter_mut().for_each(|c| c[0] += 0.25);
    let mut set = start.clone();
    let lr = GaussianLearningRates { means_m: 0.01, log_scales: 0.01, rotations: 0.01, opacity_logits: 0.02, sh_dc: 0.01, sh_rest: 0.01 };
    let mut adam = GaussianAdam::new(AdamConfig::default(), lr, &set);
    let grad3 = |a: &[[f32; 3]], b: &[[f32; 3]]| -> Vec<[f32; 3]> { a.iter().zip(b).map(|(x, y)| std::array::from_fn(|c| 2.0 * (x[c] - y[c]))).collect() };
    for _ in 0..800 {
        let gm = grad3(&set.means, &target.means);
        let gs = grad3(&set.log_scales, &target.log_scales);
        let gr: Vec<[f32; 4]> = set.rotations.iter().zip(&target.rotations).map(|(x, y)| std::array::from_fn(|c| 2.0 * (x[c] - y[c]))).collect();
        let go: Vec<f32> = set.opacity_logits.iter().zip(&target.opacity_logits).map(|(x, y)| 2.0 * (x - y)).collect();
        let gsh = grad3(&set.sh, &target.sh);
        adam.step(&mut set, &GaussianGradsRef { means: &gm, log_scales: &gs, rotations: &gr, opacity_logits: &go, sh: &gsh }).unwrap();
    }
    let max_diff = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    assert!(max_diff(set.means.as_flattened(), target.means.as_flattened()) < 0.02);
    assert!(max_diff(set.log_scales.as_flattened(), target.log_scales.as_flattened()) < 0.02);
    assert!(max_diff(set.rotations.as_flattened(), target.rotations.as_flattened()) < 0.02);
    assert!(max_diff(&set.opacity_logits, &target.opacity_logits) < 0.04);
    assert!(max_diff(set.sh.as_flattened(), target.sh.as_flattened()) < 0.02);
}

#[test]
fn gaussian_adam_dc_only_gradients_leave_higher_sh_alone_and_shapes_are_checked() {
    let mut set = small_set(1);
    let k = set.coeffs_per_splat();
    assert_eq!(k, 4);
    let n = set.len();
    let before = set.clone();
    let lr = GaussianLearningRates::default();
    let mut adam = GaussianAdam::new(AdamConfig::default(), lr, &set);
    let zeros3 = vec![[0.0f32; 3]; n];
    let zeros4 = vec![[0.0f32; 4]; n];
    let zeros1 = vec![0.0f32; n];
    let dc_grad = vec![[1.0f32, -1.0, 0.0]; n];
    adam.step(&mut set, &GaussianGradsRef { means: &zeros3, log_scales: &zeros3, rotations: &zeros4, opacity_logits: &zeros1, sh: &dc_grad }).unwrap();
    for i in 0..n {
        let dc = set.sh[i * k];
        let old = before.sh[i * k];
        // First step: exactly -lr * sign(g) (up to eps) on degree 0.
        assert!((dc[0] - (old[0] - lr.sh_dc as f32)).abs() < 1e-6);
        assert!((dc[1] - (old[1] + lr.sh_dc as f32)).abs() < 1e-6);
        assert_eq!(dc[2], old[2]);
        assert_eq!(&set.sh[i * k + 1..(i + 1) * k], &before.sh[i * k + 1..(i + 1) * k]);
    }
    assert_eq!(
        (&set.means, &set.rotations, &set.log_scales, &set.opacity_logits),
        (&before.means, &before.rotations, &before.log_scales, &before.opacity_logits)
    );
    // Wrong shapes are refused and nothing moves.
    let snapshot = set.clone();
    let short = vec![[0.0f32; 3]; n - 1];
    let err = adam.step(&mut set, &GaussianGradsRef { means: &short, log_scales: &zeros3, rotations: &zeros4, opacity_logits: &zeros1, sh: &dc_grad });
    assert!(matches!(err, Err(OptimError::LengthMismatch { expected: 5, actual: 4, .. })), "{err:?}");
    let bad_sh = vec![[0.0f32; 3]; 2 * n];
    assert!(adam.step(&mut set, &GaussianGradsRef { means: &zeros3, log_scales: &zeros3, rotations: &zeros4, opacity_logits: &zeros1, sh: &bad_sh }).is_err());
    let mut nan = zeros1.clone();
    nan[2] = f32::INFINITY;
    assert!(matches!(
        adam.step(&mut set, &GaussianGradsRef { means: &zeros3, log_scales: &zeros3, rotations: &zeros4, opacity_logits: &nan, sh: &dc_grad }),
        Err(OptimError::NonFiniteGradient { .. })
    ));
    assert_eq!(set, snapshot);
    let mut grown = set.clone();
    grown.push_rgb([0.0; 3], [1.0, 0.0, 0.0, 0.0], [0.0; 3], 0.0, [0.5; 3]);
    assert!(
        adam.step(&mut grown, &GaussianGradsRef { means: &zeros3, log_scales: &zeros3, rotations: &zeros4, opacity_logits: &zeros1, sh: &dc_grad }).is_err()
    );
}
