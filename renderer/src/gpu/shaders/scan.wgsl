// Exclusive prefix sums in blocks of 512 (Blelloch, in workgroup memory): each level scans
// its blocks and writes their totals to the next level's array; `add_sums` adds them back.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> data: array<u32>;
@group(0) @binding(2) var<storage, read_write> sums: array<u32>;
@group(0) @binding(3) var<storage, read> count: array<u32>;

const SCAN_BLOCK: u32 = 512u;

// Sums saturate at u32::MAX (still associative over counts): a total past 2^32 tile
// intersections reads as "too many", never as a small wrapped number.
fn sat_add(a: u32, b: u32) -> u32 {
    let s = a + b;
    return select(s, 0xffffffffu, s < a);
}

var<workgroup> temp: array<u32, 512>;
var<workgroup> wg_len: u32;

fn level_len() -> u32 {
    let n = count[params.slot];
    var len = n;
    if (params.mode == 1u) {
        len = 256u * ceil_div(n, 1024u);
    }
    for (var l = 0u; l < params.level; l++) {
        len = ceil_div(len, SCAN_BLOCK);
    }
    return len;
}

@compute @workgroup_size(256)
fn scan_blocks(@builtin(workgroup_id) wid: vec3u, @builtin(num_workgroups) nwg: vec3u, @builtin(local_invocation_index) lid: u32) {
    if (lid == 0u) {
        wg_len = level_len();
    }
    let len = workgroupUniformLoad(&wg_len);
    let block = wid.x + wid.y * nwg.x;
    if (block * SCAN_BLOCK >= len) {
        return;
    }
    let i0 = block * SCAN_BLOCK + 2u * lid;
    let i1 = i0 + 1u;
    var a = 0u;
    var b = 0u;
    if (i0 < len) {
        a = data[i0];
    }
    if (i1 < len) {
        b = data[i1];
    }
    temp[2u * lid] = a;
    temp[2u * lid + 1u] = b;
    var offset = 1u;
    for (var d = 256u; d > 0u; d >>= 1u) {
        workgroupBarrier();
        if (lid < d) {
            let ai = offset * (2u * lid + 1u) - 1u;
            let bi = offset * (2u * lid + 2u) - 1u;
            temp[bi] = sat_add(temp[bi], temp[ai]);
        }
        offset <<= 1u;
    }
    workgroupBarrier();
    if (lid == 0u) {
        sums[block] = temp[SCAN_BLOCK - 1u];
        temp[SCAN_BLOCK - 1u] = 0u;
    }
    for (var d = 1u; d < SCAN_BLOCK; d <<= 1u) {
        offset >>= 1u;
        workgroupBarrier();
        if (lid < d) {
            let ai = offset * (2u * lid + 1u) - 1u;
            let bi = offset * (2u * lid + 2u) - 1u;
            let t = temp[ai];
            temp[ai] = temp[bi];
            temp[bi] = sat_add(temp[bi], t);
        }
    }
    workgroupBarrier();
    if (i0 < len) {
        data[i0] = temp[2u * lid];
    }
    if (i1 < len) {
        data[i1] = temp[2u * lid + 1u];
    }
}

@compute @workgroup_size(256)
fn add_sums(@builtin(workgroup_id) wid: vec3u, @builtin(num_workgroups) nwg: vec3u, @builtin(local_invocation_index) lid: u32) {
    let i = (wid.x + wid.y * nwg.x) * 256u + lid;
    if (i < level_len()) {
        data[i] = sat_add(data[i], sums[i / SCAN_BLOCK]);
    }
}
