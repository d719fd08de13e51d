// Draws the compute rasteriser's colour buffer into egui's render pass (its paint callback):
// one triangle over the callback's viewport, each fragment reading its pixel from the buffer.

struct Blit {
    // Image width and height in pixels, and whether the target encodes sRGB (then the colours,
    // display-referred like the CPU renderer's PNGs, are linearised first).
    width: u32,
    height: u32,
    srgb_target: u32,
    pad: u32,
}

@group(0) @binding(0) var<uniform> blit: Blit;
@group(0) @binding(1) var<storage, read> colour: array<vec4f>;

struct VertexOut {
    @builtin(position) position: vec4f,
    @location(0) uv: vec2f,
}

@vertex
fn vs(@builtin(vertex_index) i: u32) -> VertexOut {
    // A triangle that covers the viewport: (-1, -1), (3, -1), (-1, 3).
    let x = f32((i << 1u) & 2u);
    let y = f32(i & 2u);
    var o: VertexOut;
    o.position = vec4f(2.0 * x - 1.0, 1.0 - 2.0 * y, 0.0, 1.0);
    o.uv = vec2f(x, y);
    return o;
}

fn to_linear(c: vec3f) -> vec3f {
    let lo = c / 12.92;
    let hi = pow((c + 0.055) / 1.055, vec3f(2.4));
    return select(hi, lo, c <= vec3f(0.04045));
}

@fragment
fn fs(in: VertexOut) -> @location(0) vec4f {
    let x = min(u32(in.uv.x * f32(blit.width)), blit.width - 1u);
    let y = min(u32(in.uv.y * f32(blit.height)), blit.height - 1u);
    var c = clamp(colour[y * blit.width + x].xyz, vec3f(0.0), vec3f(1.0));
    if (blit.srgb_target != 0u) {
        c = to_linear(c);
    }
    return vec4f(c, 1.0);
}
