// Per splat: cull, project (EWA with the clamped Jacobian, gsplat's conventions as the CPU
// rasteriser has them), colour from SH, pixel footprint and tile rectangle, depth key.

@group(0) @binding(0) var<uniform> frame: Frame;
// Prepared splats, 3 x vec4 each: mean.xyz, opacity | cov xx xy xz yy | cov yz zz, radius, extent.
@group(0) @binding(1) var<storage, read> splats: array<vec4f>;
@group(0) @binding(2) var<storage, read> sh: array<f32>;
// Projected, 3 x vec4 each: u v conic.a conic.b | conic.c opacity depth max_sigma | r g b 0.
@group(0) @binding(3) var<storage, read_write> proj_f: array<vec4f>;
// Pixel footprint lo (x0 | y0 << 16), hi (x1 | y1 << 16), tile rect lo, hi (half-open).
@group(0) @binding(4) var<storage, read_write> proj_u: array<vec4u>;
@group(0) @binding(5) var<storage, read_write> keys: array<u32>;
@group(0) @binding(6) var<storage, read_write> vals: array<u32>;
@group(0) @binding(7) var<storage, read_write> counts: array<u32>;

const CULLED: u32 = 0xffffffffu;
const C0: f32 = 0.2820948;
const C1: f32 = 0.4886025;

fn finite(x: f32) -> bool {
    return abs(x) <= 3.4028235e38;
}

fn lo_px(a_in: f32, size: u32) -> i32 {
    let a = min(max(a_in, -1.0), f32(size) + 1.0);
    let i = i32(a);
    var c = i;
    if (f32(i) < a) {
        c = i + 1;
    }
    return clamp(c, 0, i32(size));
}

fn hi_px(b_in: f32, size: u32) -> i32 {
    let b = min(max(b_in, -2.0), f32(size) + 1.0);
    let i = i32(b);
    var f = i;
    if (f32(i) > b) {
        f = i - 1;
    }
    return clamp(f + 1, 0, i32(size));
}

fn coeff(base: u32, k: u32) -> vec3f {
    let o = base + 3u * k;
    return vec3f(sh[o], sh[o + 1u], sh[o + 2u]);
}

// The SH colour (without the +0.5) along the unit direction d, as `sh::eval`.
fn sh_colour(i: u32, d: vec3f) -> vec3f {
    let deg = frame.info.y;
    let base = i * frame.info.z * 3u;
    var c = C0 * coeff(base, 0u);
    if (deg == 0u) {
        return c;
    }
    let x = d.x;
    let y = d.y;
    let z = d.z;
    c += (-C1 * y) * coeff(base, 1u) + (C1 * z) * coeff(base, 2u) + (-C1 * x) * coeff(base, 3u);
    if (deg == 1u) {
        return c;
    }
    let xx = x * x;
    let yy = y * y;
    let zz = z * z;
    c += (1.0925484 * x * y) * coeff(base, 4u) + (-1.0925484 * y * z) * coeff(base, 5u)
        + (0.31539157 * (2.0 * zz - xx - yy)) * coeff(base, 6u) + (-1.0925484 * x * z) * coeff(base, 7u)
        + (0.5462742 * (xx - yy)) * coeff(base, 8u);
    if (deg == 2u) {
        return c;
    }
    c += (-0.5900436 * y * (3.0 * xx - yy)) * coeff(base, 9u) + (2.8906114 * x * y * z) * coeff(base, 10u)
        + (-0.4570458 * y * (4.0 * zz - xx - yy)) * coeff(base, 11u)
        + (0.37317634 * z * (2.0 * zz - 3.0 * xx - 3.0 * yy)) * coeff(base, 12u)
        + (-0.4570458 * x * (4.0 * zz - xx - yy)) * coeff(base, 13u) + (1.4453057 * z * (xx - yy)) * coeff(base, 14u)
        + (-0.5900436 * x * (xx - 3.0 * yy)) * coeff(base, 15u);
    return c;
}

@compute @workgroup_size(256)
fn project(@builtin(workgroup_id) wid: vec3u, @builtin(num_workgroups) nwg: vec3u, @builtin(local_invocation_index) lid: u32) {
    let i = (wid.x + wid.y * nwg.x) * 256u + lid;
    if (i >= frame.info.x) {
        return;
    }
    keys[i] = CULLED;
    vals[i] = i;
    counts[i] = 0u;
    let s0 = splats[3u * i];
    let s1 = splats[3u * i + 1u];
    let s2 = splats[3u * i + 2u];
    let radius = s2.z;
    if (!(radius >= 0.0)) {
        return;
    }
    let m = s0.xyz;
    let r0 = frame.rot0.xyz;
    let r1 = frame.rot1.xyz;
    let r2 = frame.rot2.xyz;
    let p = vec3f(dot(r0, m), dot(r1, m), dot(r2, m)) + frame.trans.xyz;
    let ortho = (frame.info.w & FLAG_ORTHO) != 0u;
    let w = frame.size.x;
    let h = frame.size.y;
    var j0: vec3f;
    var j1: vec3f;
    var u: f32;
    var v: f32;
    if (ortho) {
        if (!(p.z >= frame.band.x && p.z <= frame.band.y)) {
            return;
        }
        let s = 1.0 / frame.intr.x;
        j0 = vec3f(s, 0.0, 0.0);
        j1 = vec3f(0.0, s, 0.0);
        u = p.x / frame.intr.x + frame.intr.z;
        v = p.y / frame.intr.y + frame.intr.w;
    } else {
        let z = p.z;
        // z > 0 explicitly: WGSL may assume no infinities, so 1 / 0 must not be relied on.
        if (!(z >= frame.band.x && z <= frame.band.y && z > 0.0)) {
            return;
        }
        let zr = z + radius;
        let f0 = frame.frustum0;
        if (p.x - radius > f0.x * zr || p.x + radius < -f0.y * zr || p.y - radius > f0.z * zr || p.y + radius < -f0.w * zr) {
            return;
        }
        let rz = 1.0 / z;
        let f1 = frame.frustum1;
        let tx = z * min(max(p.x * rz, -f1.y), f1.x);
        let ty = z * min(max(p.y * rz, -f1.w), f1.z);
        let fx = frame.intr.x;
        let fy = frame.intr.y;
        j0 = vec3f(fx * rz, 0.0, -fx * tx * rz * rz);
        j1 = vec3f(0.0, fy * rz, -fy * ty * rz * rz);
        u = fx * p.x * rz + frame.intr.z;
        v = fy * p.y * rz + frame.intr.w;
    }
    // Sigma_2d = T Sigma_w T^T with T = J R (2 x 3).
    let t0 = j0.x * r0 + j0.z * r2;
    let t1 = j1.y * r1 + j1.z * r2;
    let cxx = s1.x;
    let cxy = s1.y;
    let cxz = s1.z;
    let cyy = s1.w;
    let cyz = s2.x;
    let czz = s2.y;
    let st0 = vec3f(cxx * t0.x + cxy * t0.y + cxz * t0.z, cxy * t0.x + cyy * t0.y + cyz * t0.z, cxz * t0.x + cyz * t0.y + czz * t0.z);
    let st1 = vec3f(cxx * t1.x + cxy * t1.y + cxz * t1.z, cxy * t1.x + cyy * t1.y + cyz * t1.z, cxz * t1.x + cyz * t1.y + czz * t1.z);
    let eps = frame.band.z;
    let s00 = dot(t0, st0) + eps;
    let s01 = dot(t1, st0);
    let s11 = dot(t1, st1) + eps;
    let det = s00 * s11 - s01 * s01;
    if (!(det > 0.0)) {
        return;
    }
    let inv = 1.0 / det;
    let extent = s2.w;
    let rx = extent * sqrt(s00);
    let ry = extent * sqrt(s11);
    if (!(finite(u) && finite(v) && finite(rx) && finite(ry))) {
        return;
    }
    let x0 = lo_px(u - rx - 0.5, w);
    let x1 = hi_px(u + rx - 0.5, w);
    let y0 = lo_px(v - ry - 0.5, h);
    let y1 = hi_px(v + ry - 0.5, h);
    if (!(x0 < x1 && y0 < y1)) {
        return;
    }
    var rgb = vec3f(-0.5);
    if ((frame.info.w & FLAG_COLOUR) != 0u) {
        var d = frame.cam_fwd.xyz;
        if (!ortho && frame.info.y > 0u) {
            let dv = m - frame.cam_pos.xyz;
            let n = length(dv);
            if (n > 0.0) {
                d = dv / n;
            }
        }
        rgb = sh_colour(i, d);
    }
    rgb += vec3f(0.5);
    if ((frame.info.w & FLAG_CLAMP) != 0u) {
        rgb = max(rgb, vec3f(0.0));
    }
    let opacity = s0.w;
    let max_sigma = log(opacity / frame.cut.x);
    proj_f[3u * i] = vec4f(u, v, s11 * inv, -s01 * inv);
    proj_f[3u * i + 1u] = vec4f(s00 * inv, opacity, p.z, max_sigma);
    proj_f[3u * i + 2u] = vec4f(rgb, 0.0);
    let ux0 = u32(x0);
    let uy0 = u32(y0);
    let ux1 = u32(x1);
    let uy1 = u32(y1);
    let tx0 = ux0 / TILE;
    let ty0 = uy0 / TILE;
    let tx1 = (ux1 - 1u) / TILE + 1u;
    let ty1 = (uy1 - 1u) / TILE + 1u;
    proj_u[i] = vec4u(ux0 | (uy0 << 16u), ux1 | (uy1 << 16u), tx0 | (ty0 << 16u), tx1 | (ty1 << 16u));
    keys[i] = bitcast<u32>(p.z);
    counts[i] = (tx1 - tx0) * (ty1 - ty0);
}
