// One view's constants, shared by the projection and the rasteriser (the Rust side is
// `gpu::frame::FrameUniform`).
struct Frame {
    // camera_from_world rotation rows (xyz) and translation.
    rot0: vec4f,
    rot1: vec4f,
    rot2: vec4f,
    trans: vec4f,
    // The camera centre and its forward axis in the world (SH view directions).
    cam_pos: vec4f,
    cam_fwd: vec4f,
    // Pinhole: fx fy cx cy. Orthographic: metres per pixel (twice), W / 2, H / 2.
    intr: vec4f,
    // Bounding-sphere cull slopes (2 px margin): x+, x-, y+, y-.
    frustum0: vec4f,
    // The Jacobian's clamp (1.3 x the half field of view): x+, x-, y+, y-.
    frustum1: vec4f,
    // near, far (orthographic: the depth band), eps2d, max_alpha.
    band: vec4f,
    // alpha threshold, transmittance stop.
    cut: vec4f,
    background: vec4f,
    // width, height, tiles_x, tiles_y.
    size: vec4u,
    // splats, SH degree, SH coefficients per splat, flags (1 orthographic, 2 clamp colours, 4 colour).
    info: vec4u,
    // x offset of this view in the output, output row stride in pixels.
    target_: vec4u,
}

const TILE: u32 = 16u;
const FLAG_ORTHO: u32 = 1u;
const FLAG_CLAMP: u32 = 2u;
const FLAG_COLOUR: u32 = 4u;
