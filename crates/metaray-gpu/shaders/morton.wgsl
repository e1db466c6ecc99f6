// The bounds of the balls' centers and their 30-bit Morton codes (ten bits per axis, x highest),
// with the balls' indices as the values to sort: the stage of a BVH build on the device before
// the radix sort. Host side and CPU twin: crates/metaray-gpu/src/morton.rs.

struct MortonParams {
    count: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<storage, read> params: MortonParams;
// The balls as pairs of vec4: (center, support radius), (color, strength).
@group(0) @binding(1) var<storage, read> balls: array<vec4<f32>>;
// Order keys of the lower corner (0..3) and the upper corner (3..6).
@group(0) @binding(2) var<storage, read_write> bounds: array<atomic<u32>, 6>;
@group(0) @binding(3) var<storage, read_write> codes: array<u32>;
@group(0) @binding(4) var<storage, read_write> indices: array<u32>;

var<workgroup> group_bounds: array<atomic<u32>, 6>;

// A u32 that orders as the float does (negative floats have their bits flipped), so that
// atomicMin and atomicMax find float extremes.
fn order_key(x: f32) -> u32 {
    let bits = bitcast<u32>(x);
    if ((bits & 0x80000000u) != 0u) {
        return ~bits;
    }
    return bits | 0x80000000u;
}

fn from_order_key(key: u32) -> f32 {
    if ((key & 0x80000000u) != 0u) {
        return bitcast<f32>(key & 0x7fffffffu);
    }
    return bitcast<f32>(~key);
}

@compute @workgroup_size(256)
fn center_bounds(@builtin(global_invocation_id) id: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    if (lane < 3u) {
        atomicStore(&group_bounds[lane], 0xffffffffu);
        atomicStore(&group_bounds[lane + 3u], 0u);
    }
    workgroupBarrier();
    let i = id.x;
    if (i < params.count) {
        let c = balls[2u * i].xyz;
        atomicMin(&group_bounds[0], order_key(c.x));
        atomicMin(&group_bounds[1], order_key(c.y));
        atomicMin(&group_bounds[2], order_key(c.z));
        atomicMax(&group_bounds[3], order_key(c.x));
        atomicMax(&group_bounds[4], order_key(c.y));
        atomicMax(&group_bounds[5], order_key(c.z));
    }
    workgroupBarrier();
    // One global update per workgroup and corner component.
    if (lane < 3u) {
        atomicMin(&bounds[lane], atomicLoad(&group_bounds[lane]));
        atomicMax(&bounds[lane + 3u], atomicLoad(&group_bounds[lane + 3u]));
    }
}

// Spreads the ten low bits of v so that two zero bits follow each.
fn spread_bits(v: u32) -> u32 {
    var x = v & 0x3ffu;
    x = (x | (x << 16u)) & 0x030000ffu;
    x = (x | (x << 8u)) & 0x0300f00fu;
    x = (x | (x << 4u)) & 0x030c30c3u;
    x = (x | (x << 2u)) & 0x09249249u;
    return x;
}

fn cell(value: f32, low: f32, extent: f32) -> u32 {
    let unit = clamp((value - low) / extent, 0.0, 1.0);
    return min(u32(unit * 1024.0), 1023u);
}

@compute @workgroup_size(256)
fn morton_codes(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if (i >= params.count) {
        return;
    }
    let low = vec3<f32>(
        from_order_key(atomicLoad(&bounds[0])),
        from_order_key(atomicLoad(&bounds[1])),
        from_order_key(atomicLoad(&bounds[2])),
    );
    let high = vec3<f32>(
        from_order_key(atomicLoad(&bounds[3])),
        from_order_key(atomicLoad(&bounds[4])),
        from_order_key(atomicLoad(&bounds[5])),
    );
    // A flat axis (all centers in one plane) maps to cell 0.
    let extent = max(high - low, vec3<f32>(1e-30));
    let c = balls[2u * i].xyz;
    let code = (spread_bits(cell(c.x, low.x, extent.x)) << 2u)
        | (spread_bits(cell(c.y, low.y, extent.y)) << 1u)
        | spread_bits(cell(c.z, low.z, extent.z));
    codes[i] = code;
    indices[i] = i;
}
