//! Real spherical harmonics up to degree 3, with the constants and sign conventions of the
//! original 3DGS code and gsplat (`spherical_harmonics`).

pub const C0: f32 = 0.282_094_8;
const C1: f32 = 0.488_602_5;
const C2: [f32; 5] = [1.092_548_4, -1.092_548_4, 0.315_391_57, -1.092_548_4, 0.546_274_2];
const C3: [f32; 7] = [-0.590_043_6, 2.890_611_4, -0.457_045_8, 0.373_176_34, -0.457_045_8, 1.445_305_7, -0.590_043_6];

/// Number of coefficients per colour channel for an SH degree.
#[must_use]
pub const fn coeff_count(degree: u32) -> usize {
    ((degree + 1) * (degree + 1)) as usize
}

/// The SH basis values for a unit direction, for all 16 coefficients of degree 3 (entries past
/// `coeff_count(degree)` are zero).
#[must_use]
pub fn basis(degree: u32, dir: [f32; 3]) -> [f32; 16] {
    let mut b = [0.0f32; 16];
    b[0] = C0;
    if degree == 0 {
        return b;
    }
    let [x, y, z] = dir;
    b[1] = -C1 * y;
    b[2] = C1 * z;
    b[3] = -C1 * x;
    if degree == 1 {
        return b;
    }
    let (xx, yy, zz) = (x * x, y * y, z * z);
    let (xy, yz, xz) = (x * y, y * z, x * z);
    b[4] = C2[0] * xy;
    b[5] = C2[1] * yz;
    b[6] = C2[2] * (2.0 * zz - xx - yy);
    b[7] = C2[3] * xz;
    b[8] = C2[4] * (xx - yy);
    if degree == 2 {
        return b;
    }
    b[9] = C3[0] * y * (3.0 * xx - yy);
    b[10] = C3[1] * xy * z;
    b[11] = C3[2] * y * (4.0 * zz - xx - yy);
    b[12] = C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy);
    b[13] = C3[4] * x * (4.0 * zz - xx - yy);
    b[14] = C3[5] * z * (xx - yy);
    b[15] = C3[6] * x * (xx - 3.0 * yy);
    b
}

/// Evaluates the SH colour (without the +0.5 offset) for a unit view direction.
#[must_use]
pub fn eval(degree: u32, coeffs: &[[f32; 3]], dir: [f32; 3]) -> [f32; 3] {
    let b = basis(degree, dir);
    let mut out = [0.0f32; 3];
    for (k, c) in coeffs.iter().take(coeff_count(degree)).enumerate() {
        for ch in 0..3 {
            out[ch] += b[k] * c[ch];
        }
    }
    out
}

/// SH degree-0 coefficient that renders as the given colour (`rgb = 0.5 + C0 * f_dc`).
#[must_use]
pub fn dc_from_rgb(rgb: [f32; 3]) -> [f32; 3] {
    rgb.map(|v| (v - 0.5) / C0)
}
