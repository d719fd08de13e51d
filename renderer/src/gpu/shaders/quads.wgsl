// The path for where compute is unavailable (WebGL2): one instanced quad per splat, drawn
// back to front with premultiplied "over" blending. The vertex stage projects the splat as
// project.wgsl does and spans its pixel footprint; the fragment stage evaluates the Gaussian
// with the same cutoffs. Splat data comes from a float texture (WebGL2 has no storage buffers
// in vertex shaders): 3 texels per splat, as the compute path's geometry buffer.

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var data: texture_2d<f32>;
@group(0) @binding(2) var colours: texture_2d<f32>;

struct VertexOut {
    @builtin(position) position: vec4f,
    @location(0) @interpolate(flat) centre: vec2f,
    @location(1) @interpolate(flat) conic: vec3f,
    @location(2) @interpolate(flat) opacity_sigma_depth: vec3f,
    @location(3) @interpolate(flat) colour: vec3f,
}

fn texel(index: u32) -> vec4f {
    let w = textureDimensions(data).x;
    return textureLoad(data, vec2i(i32(index % w), i32(index / w)), 0);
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

fn culled() -> VertexOut {
    var o: VertexOut;
    o.position = vec4f(2.0, 2.0, 2.0, 1.0);
    return o;
}

@vertex
fn vs(@builtin(vertex_index) corner: u32, @location(0) splat: u32) -> VertexOut {
    let s0 = texel(3u * splat);
    let s1 = texel(3u * splat + 1u);
    let s2 = texel(3u * splat + 2u);
    let radius = s2.z;
    if (!(radius >= 0.0)) {
        return culled();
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
    if (!(p.z >= frame.band.x && p.z <= frame.band.y && (ortho || p.z > 0.0))) {
        return culled();
    }
    if (ortho) {
        let s = 1.0 / frame.intr.x;
        j0 = vec3f(s, 0.0, 0.0);
        j1 = vec3f(0.0, s, 0.0);
        u = p.x / frame.intr.x + frame.intr.z;
        v = p.y / frame.intr.y + frame.intr.w;
    } else {
        let z = p.z;
        let zr = z + radius;
        let f0 = frame.frustum0;
        if (p.x - radius > f0.x * zr || p.x + radius < -f0.y * zr || p.y - radius > f0.z * zr || p.y + radius < -f0.w * zr) {
            return culled();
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
    let t0 = j0.x * r0 + j0.z * r2;
    let t1 = j1.y * r1 + j1.z * r2;
    let st0 = vec3f(s1.x * t0.x + s1.y * t0.y + s1.z * t0.z, s1.y * t0.x + s1.w * t0.y + s2.x * t0.z, s1.z * t0.x + s2.x * t0.y + s2.y * t0.z);
    let st1 = vec3f(s1.x * t1.x + s1.y * t1.y + s1.z * t1.z, s1.y * t1.x + s1.w * t1.y + s2.x * t1.z, s1.z * t1.x + s2.x * t1.y + s2.y * t1.z);
    let eps = frame.band.z;
    let s00 = dot(t0, st0) + eps;
    let s01 = dot(t1, st0);
    let s11 = dot(t1, st1) + eps;
    let det = s00 * s11 - s01 * s01;
    if (!(det > 0.0)) {
        return culled();
    }
    let inv = 1.0 / det;
    let rx = s2.w * sqrt(s00);
    let ry = s2.w * sqrt(s11);
    if (!(abs(u) <= 3.4e38 && abs(v) <= 3.4e38 && abs(rx) <= 3.4e38 && abs(ry) <= 3.4e38)) {
        return culled();
    }
    let x0 = lo_px(u - rx - 0.5, w);
    let x1 = hi_px(u + rx - 0.5, w);
    let y0 = lo_px(v - ry - 0.5, h);
    let y1 = hi_px(v + ry - 0.5, h);
    if (!(x0 < x1 && y0 < y1)) {
        return culled();
    }
    // The footprint's pixel edges: exactly its pixels' centres are covered.
    var px = f32(x0);
    var py = f32(y0);
    if ((corner & 1u) != 0u) {
        px = f32(x1);
    }
    if ((corner & 2u) != 0u) {
        py = f32(y1);
    }
    var o: VertexOut;
    o.position = vec4f(2.0 * px / f32(w) - 1.0, 1.0 - 2.0 * py / f32(h), 0.5, 1.0);
    o.centre = vec2f(u, v);
    o.conic = vec3f(s11 * inv, -s01 * inv, s00 * inv);
    let opacity = s0.w;
    o.opacity_sigma_depth = vec3f(opacity, log(opacity / frame.cut.x), p.z);
    let cw = textureDimensions(colours).x;
    o.colour = textureLoad(colours, vec2i(i32(splat % cw), i32(splat / cw)), 0).xyz;
    return o;
}

struct FragmentOut {
    @location(0) colour: vec4f,
    @location(1) depth: vec4f,
}

@fragment
fn fs(in: VertexOut) -> FragmentOut {
    // The pixel centre within the view (the viewport may sit at an offset in the target).
    let pixel = in.position.xy - vec2f(f32(frame.target_.x), 0.0);
    let dx = pixel.x - in.centre.x;
    let dy = pixel.y - in.centre.y;
    let sigma = (0.5 * in.conic.x * dx + in.conic.y * dy) * dx + 0.5 * in.conic.z * dy * dy;
    if (sigma < 0.0 || sigma > in.opacity_sigma_depth.y) {
        discard;
    }
    let alpha = min(frame.band.w, in.opacity_sigma_depth.x * exp(-sigma));
    if (alpha < frame.cut.x) {
        discard;
    }
    var out: FragmentOut;
    out.colour = vec4f(in.colour * alpha, alpha);
    out.depth = vec4f(in.opacity_sigma_depth.z * alpha, 0.0, 0.0, alpha);
    return out;
}
