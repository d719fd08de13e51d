// One splat's projection into a view (EWA with the clamped Jacobian, gsplat's conventions as
// the CPU rasteriser has them), shared by the compute path's `project` and the quad path's
// vertex stage. Needs frame.wgsl's `Frame` bound as `frame`.

struct Projected2d {
    ok: bool,
    // The mean in pixels, the conic (a, b, c), the camera-frame depth.
    centre: vec2f,
    conic: vec3f,
    depth: f32,
    // The pixel footprint, half-open: x in x0..x1, y in y0..y1.
    lo: vec2i,
    hi: vec2i,
}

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

// Splat `s` (3 x vec4: mean.xyz, opacity | cov xx xy xz yy | cov yz zz, radius, extent) in
// the view of `frame`; `ok` is false for a culled splat.
fn project_splat(s0: vec4f, s1: vec4f, s2: vec4f) -> Projected2d {
    var out: Projected2d;
    out.ok = false;
    let radius = s2.z;
    if (!(radius >= 0.0)) {
        return out;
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
            return out;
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
            return out;
        }
        let zr = z + radius;
        let f0 = frame.frustum0;
        if (p.x - radius > f0.x * zr || p.x + radius < -f0.y * zr || p.y - radius > f0.z * zr || p.y + radius < -f0.w * zr) {
            return out;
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
        return out;
    }
    let inv = 1.0 / det;
    let extent = s2.w;
    let rx = extent * sqrt(s00);
    let ry = extent * sqrt(s11);
    if (!(finite(u) && finite(v) && finite(rx) && finite(ry))) {
        return out;
    }
    let x0 = lo_px(u - rx - 0.5, w);
    let x1 = hi_px(u + rx - 0.5, w);
    let y0 = lo_px(v - ry - 0.5, h);
    let y1 = hi_px(v + ry - 0.5, h);
    if (!(x0 < x1 && y0 < y1)) {
        return out;
    }
    out.ok = true;
    out.centre = vec2f(u, v);
    out.conic = vec3f(s11 * inv, -s01 * inv, s00 * inv);
    out.depth = p.z;
    out.lo = vec2i(x0, y0);
    out.hi = vec2i(x1, y1);
    return out;
}
