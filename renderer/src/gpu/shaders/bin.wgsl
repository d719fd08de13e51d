// Binning: the splats' tile counts in depth order, their total (and from it the indirect
// dispatch sizes of every pass over the intersections), the (tile, splat) intersections in
// depth order, and after their stable sort by tile, each tile's range.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> count: array<u32>;
@group(0) @binding(2) var<storage, read> counts: array<u32>;
@group(0) @binding(3) var<storage, read> vals_sorted: array<u32>;
@group(0) @binding(4) var<storage, read_write> offsets: array<u32>;
@group(0) @binding(5) var<storage, read> proj_u: array<vec4u>;
@group(0) @binding(6) var<storage, read_write> ikeys: array<u32>;
@group(0) @binding(7) var<storage, read_write> ivals: array<u32>;
@group(0) @binding(8) var<storage, read_write> ranges: array<vec2u>;
@group(0) @binding(9) var<storage, read_write> args: array<u32>;
@group(0) @binding(10) var<storage, read_write> stats: array<u32>;
@group(0) @binding(11) var<storage, read> keys_sorted: array<u32>;

fn index(wid: vec3u, nwg: vec3u, lid: u32) -> u32 {
    return (wid.x + wid.y * nwg.x) * 256u + lid;
}

@compute @workgroup_size(256)
fn gather_counts(@builtin(workgroup_id) wid: vec3u, @builtin(num_workgroups) nwg: vec3u, @builtin(local_invocation_index) lid: u32) {
    let j = index(wid, nwg, lid);
    if (j < count[0]) {
        offsets[j] = counts[vals_sorted[j]];
    }
}

fn put_grid(at: u32, groups: u32) {
    let g = grid(groups);
    args[at] = g.x;
    args[at + 1u] = g.y;
    args[at + 2u] = g.z;
}

// One invocation: after the scan of the depth-ordered counts.
@compute @workgroup_size(1)
fn make_args() {
    let n = count[0];
    var total = 0u;
    var visible = 0u;
    if (n > 0u) {
        let last = counts[vals_sorted[n - 1u]];
        total = offsets[n - 1u] + last;
        if (total < last) {
            total = 0xffffffffu;
        }
        // Culled splats carry the largest key and sort last: the first of them is the count.
        var lo = 0u;
        var hi = n;
        while (lo < hi) {
            let mid = (lo + hi) / 2u;
            if (keys_sorted[mid] == 0xffffffffu) {
                hi = mid;
            } else {
                lo = mid + 1u;
            }
        }
        visible = lo;
    }
    // The last view's total and visible splats, the largest total, the sum of the totals.
    stats[0] = total;
    stats[1] = visible;
    stats[2] = max(stats[2], total);
    stats[3] = max(stats[3], stats[3] + total);
    let m = min(total, params.cap);
    count[1] = m;
    let l0 = 256u * ceil_div(m, 1024u);
    let l1 = ceil_div(l0, 512u);
    let l2 = ceil_div(l1, 512u);
    put_grid(0u, ceil_div(m, 256u));
    put_grid(3u, ceil_div(m, 1024u));
    put_grid(6u, ceil_div(l0, 512u));
    put_grid(9u, ceil_div(l1, 512u));
    put_grid(12u, ceil_div(l2, 512u));
    put_grid(15u, ceil_div(l1, 256u));
    put_grid(18u, ceil_div(l0, 256u));
}

@compute @workgroup_size(256)
fn emit(@builtin(workgroup_id) wid: vec3u, @builtin(num_workgroups) nwg: vec3u, @builtin(local_invocation_index) lid: u32) {
    let j = index(wid, nwg, lid);
    if (j >= count[0]) {
        return;
    }
    let i = vals_sorted[j];
    if (counts[i] == 0u) {
        return;
    }
    let r = proj_u[i];
    let tx0 = r.z & 0xffffu;
    let ty0 = r.z >> 16u;
    let tx1 = r.w & 0xffffu;
    let ty1 = r.w >> 16u;
    var k = offsets[j];
    for (var ty = ty0; ty < ty1; ty++) {
        for (var tx = tx0; tx < tx1; tx++) {
            if (k < params.cap) {
                ikeys[k] = ty * params.tiles_x + tx;
                ivals[k] = i;
            }
            k++;
        }
    }
}

@compute @workgroup_size(256)
fn tile_ranges(@builtin(workgroup_id) wid: vec3u, @builtin(num_workgroups) nwg: vec3u, @builtin(local_invocation_index) lid: u32) {
    let k = index(wid, nwg, lid);
    let m = count[1];
    if (k >= m) {
        return;
    }
    let t = ikeys[k];
    if (k == 0u || ikeys[k - 1u] != t) {
        ranges[t].x = k;
    }
    if (k + 1u == m || ikeys[k + 1u] != t) {
        ranges[t].y = k + 1u;
    }
}
