//! Small numeric helpers shared by the rasterisers.

/// Logistic sigmoid; `+inf` maps to 1 and `-inf` to 0 (real PLY files store infinite logits).
#[must_use]
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// Inverse of [`sigmoid`].
#[must_use]
pub fn logit(p: f32) -> f32 {
    (p / (1.0 - p)).ln()
}

/// Rotation matrix (row-major) of a quaternion (w, x, y, z), normalised here.
/// Returns `None` for a zero or non-finite quaternion.
#[must_use]
pub fn quat_to_rotation(q: [f32; 4]) -> Option<[[f32; 3]; 3]> {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if !(n > 0.0) || !n.is_finite() {
        return None;
    }
    let [w, x, y, z] = q.map(|v| v / n);
    Some([
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ])
}

/// World-space covariance `R S S^T R^T` as its upper triangle `[xx, xy, xz, yy, yz, zz]`.
#[must_use]
pub fn covariance_3d(rotation: &[[f32; 3]; 3], scale: [f32; 3]) -> [f32; 6] {
    // M = R S; Sigma = M M^T.
    let mut m = [[0.0f32; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            m[i][j] = rotation[i][j] * scale[j];
        }
    }
    let dot = |a: usize, b: usize| m[a][0] * m[b][0] + m[a][1] * m[b][1] + m[a][2] * m[b][2];
    [dot(0, 0), dot(0, 1), dot(0, 2), dot(1, 1), dot(1, 2), dot(2, 2)]
}

/// `exp(x)` for `x <= 0`, accurate to about 1e-6 relative for x >= -8, written so that the
/// compiler can vectorise loops that call it (no libm call). Inputs below -87 return ~0.
#[inline(always)]
#[must_use]
pub fn fast_exp_neg(x: f32) -> f32 {
    fast_exp_neg_impl::<false>(x)
}

/// [`fast_exp_neg`] with the polynomial in fused multiply-adds when `FMA` is true (only for
/// code compiled with the `fma` target feature; elsewhere `mul_add` is a slow libm call).
#[inline(always)]
#[must_use]
pub fn fast_exp_neg_impl<const FMA: bool>(x: f32) -> f32 {
    // Plain comparisons instead of f32::max/min/round/as: those carry NaN and saturation
    // semantics that cost extra instructions in the vectorised compositing loop.
    const SHIFT: f32 = 12_582_912.0; // 1.5 * 2^23: adding it rounds to an integer
    const C: [f32; 7] = [1.0 / 720.0, 1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0, 1.0];
    let x = if x < -87.0 { -87.0 } else { x };
    let x = if x > 0.0 { 0.0 } else { x };
    let t = x * std::f32::consts::LOG2_E;
    let r = t + SHIFT;
    let n = r - SHIFT;
    let ni = (r.to_bits() as i32).wrapping_sub(0x4B40_0000);
    let g = (t - n) * std::f32::consts::LN_2; // in [-ln2 / 2, ln2 / 2]
    let mut p = C[0];
    for &c in &C[1..] {
        p = if FMA { p.mul_add(g, c) } else { p * g + c };
    }
    let bits = (ni.wrapping_add(127) << 23) as u32;
    p * f32::from_bits(bits)
}

/// d R(q) / d q_k for a unit quaternion (w, x, y, z), as four 3x3 matrices.
#[must_use]
pub fn rotation_jacobians(q: [f32; 4]) -> [nalgebra::Matrix3<f32>; 4] {
    let [w, x, y, z] = q;
    [
        nalgebra::Matrix3::new(0.0, -2.0 * z, 2.0 * y, 2.0 * z, 0.0, -2.0 * x, -2.0 * y, 2.0 * x, 0.0),
        nalgebra::Matrix3::new(0.0, 2.0 * y, 2.0 * z, 2.0 * y, -4.0 * x, -2.0 * w, 2.0 * z, 2.0 * w, -4.0 * x),
        nalgebra::Matrix3::new(-4.0 * y, 2.0 * x, 2.0 * w, 2.0 * x, 0.0, 2.0 * z, -2.0 * w, 2.0 * z, -4.0 * y),
        nalgebra::Matrix3::new(-4.0 * z, -2.0 * w, 2.0 * x, 2.0 * w, -4.0 * z, 2.0 * y, 2.0 * x, 2.0 * y, 0.0),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_exp_matches_std() {
        // Over the range compositing uses (sigma <= ln 255 ~ 5.5) the error is below 1e-6
        // relative; further out it grows with the f32 rounding of x * log2(e).
        for (lo, tol) in [(-8.0f32, 1e-6), (-80.0, 1e-5)] {
            let mut worst = 0.0f64;
            for i in 0..=200_000 {
                let x = lo * i as f32 / 200_000.0;
                let a = f64::from(fast_exp_neg(x));
                let b = f64::from(x).exp();
                worst = worst.max(((a - b) / b).abs());
            }
            assert!(worst < tol, "range [{lo}, 0]: worst relative error {worst}");
        }
        assert!(fast_exp_neg(-1000.0) < 1e-37);
        assert!((fast_exp_neg(0.0) - 1.0).abs() < 1e-7);
    }

    #[test]
    fn quaternion_rotation_is_orthonormal_and_zero_is_rejected() {
        let r = quat_to_rotation([2.0, 0.3, -1.0, 0.5]).unwrap();
        for i in 0..3 {
            for j in 0..3 {
                let d: f32 = (0..3).map(|k| r[i][k] * r[j][k]).sum();
                assert!((d - if i == j { 1.0 } else { 0.0 }).abs() < 1e-6);
            }
        }
        assert!(quat_to_rotation([0.0; 4]).is_none());
        assert!(quat_to_rotation([f32::NAN, 0.0, 0.0, 1.0]).is_none());
    }

    #[test]
    fn sigmoid_handles_infinities() {
        assert_eq!(sigmoid(f32::INFINITY), 1.0);
        assert_eq!(sigmoid(f32::NEG_INFINITY), 0.0);
        assert!((logit(sigmoid(0.7)) - 0.7).abs() < 1e-6);
    }
}
