// A stable least-significant-digit radix sort of (key, value) pairs of u32, eight bits a pass, and
// the exclusive prefix sum it is built on: the first stages of a BVH build on the device (Morton
// codes sorted with the ball indices). One pass is three dispatches:
//   count   — one workgroup per block of BLOCK keys: the block's histogram of the pass's digit,
//             stored digit-major (histogram[digit * blocks + block]);
//   scan    — one workgroup: the exclusive prefix sum of that array, in place, so that each
//             (digit, block) entry becomes where the block's keys of that digit go;
//   scatter — one workgroup per block: each key to its place, in input order among equal digits
//             (stable), 256 keys at a time.
// wgpu has no sort of its own. Host side: crates/metaray-gpu/src/sort.rs.

struct SortParams {
    // Keys to sort.
    count: u32,
    // The digit of this pass: bits shift .. shift + 8.
    shift: u32,
    // Blocks of BLOCK keys (the count and scatter dispatches).
    blocks: u32,
    // Entries of `histogram` the scan sums (256 × blocks, or a plain scan's length).
    scan_length: u32,
}

const RADIX: u32 = 256u;
const WORKGROUP: u32 = 256u;
const ITEMS: u32 = 4u;
const BLOCK: u32 = 1024u;

@group(0) @binding(0) var<storage, read> params: SortParams;
@group(0) @binding(1) var<storage, read> keys_in: array<u32>;
@group(0) @binding(2) var<storage, read> values_in: array<u32>;
@group(0) @binding(3) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(4) var<storage, read_write> values_out: array<u32>;
@group(0) @binding(5) var<storage, read_write> histogram: array<u32>;

var<workgroup> local_counts: array<atomic<u32>, 256>;
var<workgroup> partial: array<u32, 256>;
var<workgroup> digits: array<u32, 256>;
var<workgroup> next_place: array<u32, 256>;

fn digit_of(key: u32) -> u32 {
    return (key >> params.shift) & 0xffu;
}

@compute @workgroup_size(256)
fn count(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    atomicStore(&local_counts[lane], 0u);
    workgroupBarrier();
    let block = group.x;
    let start = block * BLOCK;
    for (var i = 0u; i < ITEMS; i++) {
        let index = start + i * WORKGROUP + lane;
        if (index < params.count) {
            atomicAdd(&local_counts[digit_of(keys_in[index])], 1u);
        }
    }
    workgroupBarrier();
    histogram[lane * params.blocks + block] = atomicLoad(&local_counts[lane]);
}

@compute @workgroup_size(256)
fn scan(@builtin(local_invocation_index) lane: u32) {
    // Each lane sums a contiguous chunk, the lanes' sums are scanned in workgroup memory, then
    // each lane writes its chunk's exclusive prefix.
    let n = params.scan_length;
    let chunk = (n + WORKGROUP - 1u) / WORKGROUP;
    let begin = min(lane * chunk, n);
    let end = min(begin + chunk, n);
    var sum = 0u;
    for (var i = begin; i < end; i++) {
        sum += histogram[i];
    }
    partial[lane] = sum;
    workgroupBarrier();
    for (var offset = 1u; offset < WORKGROUP; offset = offset * 2u) {
        var add = 0u;
        if (lane >= offset) {
            add = partial[lane - offset];
        }
        workgroupBarrier();
        partial[lane] += add;
        workgroupBarrier();
    }
    var running = 0u;
    if (lane > 0u) {
        running = partial[lane - 1u];
    }
    for (var i = begin; i < end; i++) {
        let value = histogram[i];
        histogram[i] = running;
        running += value;
    }
}

@compute @workgroup_size(256)
fn scatter(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    let block = group.x;
    // Where this block's next key of each digit goes.
    next_place[lane] = histogram[lane * params.blocks + block];
    workgroupBarrier();
    let start = block * BLOCK;
    for (var i = 0u; i < ITEMS; i++) {
        let index = start + i * WORKGROUP + lane;
        let valid = index < params.count;
        var key = 0u;
        // RADIX marks a lane past the end: it matches no digit.
        var digit = RADIX;
        if (valid) {
            key = keys_in[index];
            digit = digit_of(key);
        }
        digits[lane] = digit;
        workgroupBarrier();
        // The key's rank among the earlier lanes' keys of its digit, and whether it is the last
        // of its digit in these 256 (that lane moves the digit's place on).
        var rank = 0u;
        var last = true;
        for (var j = 0u; j < WORKGROUP; j++) {
            if (digits[j] == digit) {
                if (j < lane) {
                    rank += 1u;
                } else if (j > lane) {
                    last = false;
                }
            }
        }
        if (valid) {
            let place = next_place[digit] + rank;
            keys_out[place] = key;
            values_out[place] = values_in[index];
        }
        workgroupBarrier();
        if (valid && last) {
            next_place[digit] += rank + 1u;
        }
        workgroupBarrier();
    }
}
