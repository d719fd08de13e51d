// One 16 x 16 tile per workgroup: its splats in depth order, in batches through workgroup
// memory, composited front to back per pixel with the CPU rasteriser's cutoffs (1/255 alpha,
// max_alpha, the transmittance stop, the splat's pixel footprint).

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var<storage, read> proj_f: array<vec4f>;
@group(0) @binding(2) var<storage, read> proj_u: array<vec4u>;
@group(0) @binding(3) var<storage, read> ivals: array<u32>;
@group(0) @binding(4) var<storage, read> ranges: array<vec2u>;
// Per pixel: colour + background, opacity | accumulated depth, expected depth.
@group(0) @binding(5) var<storage, read_write> out_colour: array<vec4f>;
@group(0) @binding(6) var<storage, read_write> out_depth: array<vec2f>;

const BATCH: u32 = 256u;

var<workgroup> batch_f: array<vec4f, 768>;
var<workgroup> batch_rect: array<vec2u, 256>;
var<workgroup> done_count: atomic<u32>;
var<workgroup> wg_done: u32;
var<workgroup> wg_range: vec2u;

@compute @workgroup_size(16, 16)
fn rasterise(@builtin(workgroup_id) wid: vec3u, @builtin(local_invocation_id) lid3: vec3u, @builtin(local_invocation_index) lid: u32) {
    let tile = wid.x + wid.y * frame.size.z;
    let px = wid.x * TILE + lid3.x;
    let py = wid.y * TILE + lid3.y;
    let inside = px < frame.size.x && py < frame.size.y;
    if (lid == 0u) {
        wg_range = ranges[tile];
        atomicStore(&done_count, 0u);
    }
    let range = workgroupUniformLoad(&wg_range);
    var done = !inside;
    if (done) {
        atomicAdd(&done_count, 1u);
    }
    let fx = f32(px) + 0.5;
    let fy = f32(py) + 0.5;
    let max_alpha = frame.band.w;
    let threshold = frame.cut.x;
    let stop = frame.cut.y;
    var t = 1.0;
    var c = vec3f(0.0);
    var dsum = 0.0;
    var start = range.x;
    let end = max(range.x, range.y);
    loop {
        if (start >= end) {
            break;
        }
        workgroupBarrier();
        if (lid == 0u) {
            wg_done = atomicLoad(&done_count);
        }
        if (workgroupUniformLoad(&wg_done) >= 256u) {
            break;
        }
        let k = start + lid;
        if (k < end) {
            let i = ivals[k];
            batch_f[3u * lid] = proj_f[3u * i];
            batch_f[3u * lid + 1u] = proj_f[3u * i + 1u];
            batch_f[3u * lid + 2u] = proj_f[3u * i + 2u];
            batch_rect[lid] = proj_u[i].xy;
        }
        workgroupBarrier();
        let n = min(BATCH, end - start);
        if (!done) {
            for (var j = 0u; j < n; j++) {
                let r = batch_rect[j];
                if (px < (r.x & 0xffffu) || py < (r.x >> 16u) || px >= (r.y & 0xffffu) || py >= (r.y >> 16u)) {
                    continue;
                }
                let p0 = batch_f[3u * j];
                let p1 = batch_f[3u * j + 1u];
                let dx = fx - p0.x;
                let dy = fy - p0.y;
                let sigma = (0.5 * p0.z * dx + p0.w * dy) * dx + 0.5 * p1.x * dy * dy;
                if (sigma > p1.w || sigma < 0.0) {
                    continue;
                }
                let alpha = min(max_alpha, p1.y * exp(-sigma));
                if (alpha < threshold) {
                    continue;
                }
                let next_t = t * (1.0 - alpha);
                if (next_t <= stop) {
                    done = true;
                    atomicAdd(&done_count, 1u);
                    break;
                }
                let w = alpha * t;
                c += w * batch_f[3u * j + 2u].xyz;
                dsum += w * p1.z;
                t = next_t;
            }
        }
        start += BATCH;
    }
    if (inside) {
        let o = py * frame.target_.y + frame.target_.x + px;
        let alpha = 1.0 - t;
        out_colour[o] = vec4f(c + t * frame.background.xyz, alpha);
        var expected = 0.0;
        if (alpha > 0.0) {
            expected = dsum / alpha;
        }
        out_depth[o] = vec2f(dsum, expected);
    }
}
