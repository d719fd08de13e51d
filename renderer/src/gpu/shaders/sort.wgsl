// A stable LSD radix sort, 8 bits a pass, reduce-then-scan (no subgroup operations, no
// forward-progress assumption): `histogram` counts each block's digits into a digit-major
// table, the scan (scan.wgsl) turns it into every (digit, block)'s first output slot, and
// `scatter` ranks each key among the equal digits before it in its block with bit masks.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> keys_in: array<u32>;
@group(0) @binding(2) var<storage, read> vals_in: array<u32>;
@group(0) @binding(3) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(4) var<storage, read_write> vals_out: array<u32>;
@group(0) @binding(5) var<storage, read_write> hist: array<u32>;
@group(0) @binding(6) var<storage, read> count: array<u32>;

const BLOCK: u32 = 1024u;
const ROUNDS: u32 = 4u;

var<workgroup> local_hist: array<atomic<u32>, 256>;
var<workgroup> masks: array<atomic<u32>, 2048>;
var<workgroup> digit_base: array<u32, 256>;
var<workgroup> wg_n: u32;

@compute @workgroup_size(256)
fn histogram(@builtin(workgroup_id) wid: vec3u, @builtin(num_workgroups) nwg: vec3u, @builtin(local_invocation_index) lid: u32) {
    if (lid == 0u) {
        wg_n = count[params.slot];
    }
    let n = workgroupUniformLoad(&wg_n);
    let blocks = ceil_div(n, BLOCK);
    let block = wid.x + wid.y * nwg.x;
    if (block >= blocks) {
        return;
    }
    atomicStore(&local_hist[lid], 0u);
    workgroupBarrier();
    for (var r = 0u; r < ROUNDS; r++) {
        let idx = block * BLOCK + r * 256u + lid;
        if (idx < n) {
            atomicAdd(&local_hist[(keys_in[idx] >> params.shift) & 255u], 1u);
        }
    }
    workgroupBarrier();
    hist[lid * blocks + block] = atomicLoad(&local_hist[lid]);
}

@compute @workgroup_size(256)
fn scatter(@builtin(workgroup_id) wid: vec3u, @builtin(num_workgroups) nwg: vec3u, @builtin(local_invocation_index) lid: u32) {
    if (lid == 0u) {
        wg_n = count[params.slot];
    }
    let n = workgroupUniformLoad(&wg_n);
    let blocks = ceil_div(n, BLOCK);
    let block = wid.x + wid.y * nwg.x;
    if (block >= blocks) {
        return;
    }
    digit_base[lid] = hist[lid * blocks + block];
    let word = lid / 32u;
    let bit = 1u << (lid % 32u);
    for (var r = 0u; r < ROUNDS; r++) {
        for (var w = 0u; w < 8u; w++) {
            atomicStore(&masks[lid * 8u + w], 0u);
        }
        workgroupBarrier();
        let idx = block * BLOCK + r * 256u + lid;
        let valid = idx < n;
        var key = 0u;
        var val = 0u;
        var d = 0u;
        if (valid) {
            key = keys_in[idx];
            val = vals_in[idx];
            d = (key >> params.shift) & 255u;
            atomicOr(&masks[d * 8u + word], bit);
        }
        workgroupBarrier();
        if (valid) {
            var rank = countOneBits(atomicLoad(&masks[d * 8u + word]) & (bit - 1u));
            for (var w = 0u; w < word; w++) {
                rank += countOneBits(atomicLoad(&masks[d * 8u + w]));
            }
            let dst = digit_base[d] + rank;
            keys_out[dst] = key;
            vals_out[dst] = val;
        }
        workgroupBarrier();
        var total = 0u;
        for (var w = 0u; w < 8u; w++) {
            total += countOneBits(atomicLoad(&masks[lid * 8u + w]));
        }
        digit_base[lid] += total;
        workgroupBarrier();
    }
}
