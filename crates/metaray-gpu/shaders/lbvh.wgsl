// A BVH built on the device from the balls sorted by Morton code (shaders/morton.wgsl, then
// shaders/radix_sort.wgsl), written in exactly the flat format the CPU builds
// (metaray::bvh::BvhNode: depth first, a left child next to its parent, a right child at `first`,
// a leaf's balls `balls[first .. first + count]`, the balls leaf after leaf). Four steps:
//   hierarchy — one invocation per internal node: Karras's binary radix tree ("Maximizing
//               parallelism in the construction of BVHs, octrees, and k-d trees", 2012), equal
//               codes told apart by their positions;
//   leaf_boxes — one per ball: its support box, and the ball stored in sorted order;
//   fit       — one per internal node, run as many times as the tree may be deep: each run
//               makes a node's box the union of its children's and counts the output nodes of
//               its subtree (a subtree of at most `leaf_size` balls is one leaf); after the
//               height of the tree runs every node is final, later runs rewrite the same values;
//   emit      — one per node: a node the output keeps (the root, or a child of a node of more
//               than `leaf_size` balls) finds its depth-first place by walking up to the root.
// Host side: crates/metaray-gpu/src/build.rs.

struct BuildParams {
    // Balls.
    count: u32,
    // Most balls in one leaf.
    leaf_size: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<storage, read> params: BuildParams;
@group(0) @binding(1) var<storage, read> codes: array<u32>;
@group(0) @binding(2) var<storage, read> order: array<u32>;
// Input balls as (center, support radius), (color, strength).
@group(0) @binding(3) var<storage, read> balls_in: array<vec4<f32>>;
// Per internal node: left, right, first ball, last ball.
@group(0) @binding(4) var<storage, read_write> internal: array<vec4<u32>>;
// Per node (internal nodes first, then one leaf per ball): its parent.
@group(0) @binding(5) var<storage, read_write> parent: array<u32>;
// Per node: box lower corner and upper corner.
@group(0) @binding(6) var<storage, read_write> boxes: array<vec4<f32>>;
// Per node: output nodes of its subtree.
@group(0) @binding(7) var<storage, read_write> out_size: array<u32>;
// Output: the nodes as metaray::bvh::BvhNode (the u32 fields bit-cast into `.w`).
@group(0) @binding(8) var<storage, read_write> nodes_out: array<vec4<f32>>;
@group(0) @binding(9) var<storage, read_write> balls_out: array<vec4<f32>>;
// [deepest output node's depth, output nodes, deepest ball's depth in the radix tree (the fit
// runs must be at least as many)]: the first words of the trace's TreeState
// (shaders/common.wgsl), cleared by the host before each build.
@group(0) @binding(10) var<storage, read_write> summary: array<atomic<u32>, 3>;

// Length of the common prefix of the codes at sorted positions i and j (with the positions
// breaking ties), or -1 when j is outside.
fn prefix(i: i32, j: i32) -> i32 {
    if (j < 0 || j >= i32(params.count)) {
        return -1;
    }
    let a = codes[u32(i)];
    let b = codes[u32(j)];
    if (a == b) {
        return 32 + i32(countLeadingZeros(u32(i) ^ u32(j)));
    }
    return i32(countLeadingZeros(a ^ b));
}

fn internal_count() -> u32 {
    return params.count - 1u;
}

@compute @workgroup_size(256)
fn hierarchy(@builtin(global_invocation_id) id: vec3<u32>) {
    let m = internal_count();
    if (id.x >= m) {
        return;
    }
    let i = i32(id.x);
    // The direction of the node's range and its other end.
    var d = 1;
    if (prefix(i, i + 1) < prefix(i, i - 1)) {
        d = -1;
    }
    let below = prefix(i, i - d);
    var reach = 2;
    while (prefix(i, i + reach * d) > below) {
        reach = reach * 2;
    }
    var length = 0;
    var step = reach / 2;
    while (step >= 1) {
        if (prefix(i, i + (length + step) * d) > below) {
            length += step;
        }
        step = step / 2;
    }
    let j = i + length * d;
    // The split: the last position sharing more than the range's common prefix with i.
    let range_prefix = prefix(i, j);
    var split = 0;
    var t = length;
    loop {
        t = (t + 1) / 2;
        if (prefix(i, i + (split + t) * d) > range_prefix) {
            split += t;
        }
        if (t <= 1) {
            break;
        }
    }
    let gamma = i + split * d + min(d, 0);
    let first = min(i, j);
    let last = max(i, j);
    var left = u32(gamma);
    if (first == gamma) {
        left = m + u32(gamma);
    }
    var right = u32(gamma + 1);
    if (last == gamma + 1) {
        right = m + u32(gamma + 1);
    }
    internal[id.x] = vec4<u32>(left, right, u32(first), u32(last));
    parent[left] = id.x;
    parent[right] = id.x;
}

@compute @workgroup_size(256)
fn leaf_boxes(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if (i >= params.count) {
        return;
    }
    let ball = order[i];
    let center = balls_in[2u * ball];
    balls_out[2u * i] = center;
    balls_out[2u * i + 1u] = balls_in[2u * ball + 1u];
    let node = internal_count() + i;
    let r = center.w;
    boxes[2u * node] = vec4<f32>(center.xyz - vec3<f32>(r), 0.0);
    boxes[2u * node + 1u] = vec4<f32>(center.xyz + vec3<f32>(r), 0.0);
    out_size[node] = 1u;
}

fn balls_below(node: u32) -> u32 {
    let m = internal_count();
    if (node >= m) {
        return 1u;
    }
    let range = internal[node];
    return range.w - range.z + 1u;
}

@compute @workgroup_size(256)
fn fit(@builtin(global_invocation_id) id: vec3<u32>) {
    let x = id.x;
    if (x >= internal_count()) {
        return;
    }
    let children = internal[x];
    let l = children.x;
    let r = children.y;
    boxes[2u * x] = min(boxes[2u * l], boxes[2u * r]);
    boxes[2u * x + 1u] = max(boxes[2u * l + 1u], boxes[2u * r + 1u]);
    if (balls_below(x) <= params.leaf_size) {
        out_size[x] = 1u;
    } else {
        out_size[x] = 1u + out_size[l] + out_size[r];
    }
}

@compute @workgroup_size(256)
fn emit(@builtin(global_invocation_id) id: vec3<u32>) {
    let x = id.x;
    let m = internal_count();
    if (x >= m + params.count) {
        return;
    }
    // Node 0 is the root (Karras's internal node 0, or the only ball's leaf); no other node
    // has parent 0 unwritten, so `parent` needs no initial value.
    let kept = x == 0u || balls_below(parent[x]) > params.leaf_size;
    if (!kept && x < m) {
        return;
    }
    // Depth-first place: each step up adds the parent and, from a right child, the left
    // sibling's subtree.
    var place = 0u;
    var depth = 0u;
    var y = x;
    loop {
        if (y == 0u) {
            break;
        }
        let p = parent[y];
        let siblings = internal[p];
        place += 1u;
        if (siblings.y == y) {
            place += out_size[siblings.x];
        }
        depth += 1u;
        y = p;
    }
    if (x >= m) {
        atomicMax(&summary[2], depth);
    }
    if (!kept) {
        return;
    }
    let below = balls_below(x);
    var first = 0u;
    var count = below;
    if (x >= m) {
        first = x - m;
    } else if (below <= params.leaf_size) {
        first = internal[x].z;
    } else {
        first = place + 1u + out_size[internal[x].x];
        count = 0u;
    }
    let low = boxes[2u * x];
    let high = boxes[2u * x + 1u];
    nodes_out[2u * place] = vec4<f32>(low.xyz, bitcast<f32>(first));
    nodes_out[2u * place + 1u] = vec4<f32>(high.xyz, bitcast<f32>(count));
    atomicMax(&summary[0], depth);
    atomicAdd(&summary[1], 1u);
}
