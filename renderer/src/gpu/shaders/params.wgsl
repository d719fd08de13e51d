// One pass's parameters (the Rust side is `gpu::compute::PassParams`).
struct Params {
    // Radix pass: the digit's shift.
    shift: u32,
    // Which entry of `count` holds the length (0: splats, 1: tile intersections).
    slot: u32,
    // Scan: 0 scans `count[slot]` entries, 1 a radix histogram (256 digits x blocks of 1024).
    mode: u32,
    // Scan: the level (0: the data, 1: its block sums, 2: theirs).
    level: u32,
    // Capacity of the intersection buffers.
    cap: u32,
    tiles_x: u32,
    tiles: u32,
    pad: u32,
}

fn ceil_div(a: u32, b: u32) -> u32 {
    return (a + b - 1u) / b;
}

// Workgroups for `groups` as a 2-D grid within the 65,535-per-dimension limit.
fn grid(groups: u32) -> vec3u {
    if (groups <= 65535u) {
        return vec3u(groups, 1u, 1u);
    }
    return vec3u(65535u, ceil_div(groups, 65535u), 1u);
}
