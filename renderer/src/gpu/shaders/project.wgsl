// Per splat: cull and project (splat.wgsl), colour from SH, tile rectangle, depth key.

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
    let q = project_splat(s0, s1, s2);
    if (!q.ok) {
        return;
    }
    let m = s0.xyz;
    let ortho = (frame.info.w & FLAG_ORTHO) != 0u;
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
    proj_f[3u * i] = vec4f(q.centre, q.conic.x, q.conic.y);
    proj_f[3u * i + 1u] = vec4f(q.conic.z, opacity, q.depth, max_sigma);
    proj_f[3u * i + 2u] = vec4f(rgb, 0.0);
    let ux0 = u32(q.lo.x);
    let uy0 = u32(q.lo.y);
    let ux1 = u32(q.hi.x);
    let uy1 = u32(q.hi.y);
    let tx0 = ux0 / TILE;
    let ty0 = uy0 / TILE;
    let tx1 = (ux1 - 1u) / TILE + 1u;
    let ty1 = (uy1 - 1u) / TILE + 1u;
    proj_u[i] = vec4u(ux0 | (uy0 << 16u), ux1 | (uy1 << 16u), tx0 | (ty0 << 16u), tx1 | (ty1 << 16u));
    keys[i] = bitcast<u32>(q.depth);
    counts[i] = (tx1 - tx0) * (ty1 - ty0);
}
