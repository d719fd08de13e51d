// The path for where compute is unavailable (WebGL2): one instanced quad per splat, drawn
// back to front with premultiplied "over" blending. The vertex stage projects the splat
// (splat.wgsl, as the compute path does) and spans its pixel footprint; the fragment stage evaluates the Gaussian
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
    let q = project_splat(s0, s1, s2);
    if (!q.ok) {
        return culled();
    }
    // The footprint's pixel edges: exactly its pixels' centres are covered.
    var px = f32(q.lo.x);
    var py = f32(q.lo.y);
    if ((corner & 1u) != 0u) {
        px = f32(q.hi.x);
    }
    if ((corner & 2u) != 0u) {
        py = f32(q.hi.y);
    }
    var o: VertexOut;
    o.position = vec4f(2.0 * px / f32(frame.size.x) - 1.0, 1.0 - 2.0 * py / f32(frame.size.y), 0.5, 1.0);
    o.centre = q.centre;
    o.conic = q.conic;
    let opacity = s0.w;
    o.opacity_sigma_depth = vec3f(opacity, log(opacity / frame.cut.x), q.depth);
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
