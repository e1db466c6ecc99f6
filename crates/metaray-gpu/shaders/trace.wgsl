// Ray–metaball intersection on the BVH: the twin of crates/metaray/src/trace.rs, function for
// function and with the same names. See that file for why each step is there.

const MAX_DEPTH: u32 = 64u;
const STACK_SIZE: u32 = 65u; // MAX_DEPTH + 1 entries: far child pushed first, one per level.
const MAX_LEAF_SIZE: u32 = 16u;
const MAX_EVENTS: u32 = 48u; // 3 * MAX_LEAF_SIZE
const BLOCK_SIZE: u32 = 8u;
// Ray-local balls kept per leaf; a longer list switches the leaf to recomputing them from its
// references on every evaluation (same balls, same order, same sums).
const RAY_BALLS_INLINE: u32 = 32u;
const MAX_SECANT_STEPS: u32 = 24u;
const GAP_DEPTH: u32 = 3u;
const GAP_STACK: u32 = 8u; // GAP_DEPTH + 1 suffice; the rest is margin, overflow is reported.

struct Hit {
    found: bool,
    t: f32,
    leaf: u32,
}

struct RayBall {
    center_t: f32,
    miss_sq: f32,
    inv_r2: f32,
    strength: f32,
}

// One leaf's search along one ray (LeafSearch in trace.rs). The ray balls live in the private
// array below; `spilled` says they did not fit and are recomputed from the references.
struct LeafSearch {
    first: u32,
    own: u32,
    total: u32,
    hit_own: u32,
    kept: u32,
    spilled: bool,
    starts_inside: bool,
    span_min: f32,
    span_max: f32,
}

alias RayBalls = array<RayBall, RAY_BALLS_INLINE>;

fn own_count(node: BvhNode) -> u32 {
    return node.counts & 0xFFu;
}

fn all_count(node: BvhNode) -> u32 {
    return (node.counts & 0xFFu) + (node.counts >> 8u);
}

fn leaf_mask(reference: u32) -> u32 {
    return (leaf_masks[reference >> 1u] >> ((reference & 1u) * 16u)) & 0xFFFFu;
}

// (center projection, squared miss distance, half chord, 1 if the ray crosses the support).
fn chord(ball: Ball, ray: Ray) -> vec4<f32> {
    let to_center = ball.center - ray.origin;
    let center_t = dot(to_center, ray.direction);
    let perpendicular = to_center - ray.direction * center_t;
    let miss_sq = dot(perpendicular, perpendicular);
    let r_sq = ball.support_radius * ball.support_radius;
    var result = vec4<f32>(0.0);
    if miss_sq < r_sq {
        result = vec4<f32>(center_t, miss_sq, sqrt(r_sq - miss_sq), 1.0);
    }
    return result;
}

// RayBall::along: the ball as a 1-D function along the ray, or a zero-strength ball (which adds
// nothing to any sum) when its support misses [t_min, t_max].
fn ray_ball_along(ball: Ball, ray: Ray, t_min: f32, t_max: f32) -> RayBall {
    let c = chord(ball, ray);
    var result = RayBall(0.0, 0.0, 0.0, 0.0);
    if c.w != 0.0 && c.x + c.z >= t_min && c.x - c.z <= t_max {
        result = RayBall(c.x, c.y, 1.0 / (ball.support_radius * ball.support_radius), ball.strength);
    }
    return result;
}

// Whether any ball of a block can contribute in the span: the block holds a duplicate of an own
// ball the ray meets and the ray crosses its box there (exact: no contributing ball is skipped).
fn block_may_contribute(block: RefBlock, ray: Ray, hit_own: u32, span_min: f32, span_max: f32) -> bool {
    let span = ray_interval(block.bounds_min, block.bounds_max, ray, span_min, span_max);
    return (block.own_mask & hit_own) != 0u && span.x <= span.y;
}

// The blocks of the leaf's duplicates: [first_block, end_block).
fn first_block(s: LeafSearch) -> u32 {
    return (s.first + s.own) / BLOCK_SIZE;
}

fn end_block(s: LeafSearch) -> u32 {
    return (s.first + s.total + BLOCK_SIZE - 1u) / BLOCK_SIZE;
}

fn ray_ball_at(kept: ptr<function, RayBalls>, s: LeafSearch, ray: Ray, i: u32) -> RayBall {
    var result = RayBall(0.0, 0.0, 0.0, 0.0);
    if !s.spilled {
        result = (*kept)[i];
    } else {
        let reference = s.first + i;
        if (leaf_mask(reference) & s.hit_own) != 0u {
            result = ray_ball_along(balls[leaf_refs[reference]], ray, s.span_min, s.span_max);
        }
    }
    return result;
}

// Ball b's contribution at t.
fn field_term(b: RayBall, t: f32) -> f32 {
    var term = 0.0;
    let dt = t - b.center_t;
    let q = (dt * dt + b.miss_sq) * b.inv_r2;
    if q < 1.0 {
        term = b.strength * kernel_value(params.kernel, q);
    }
    return term;
}

// Ball i's contribution at t (0 past the end of the list).
fn ray_ball_term(kept: ptr<function, RayBalls>, s: LeafSearch, ray: Ray, i: u32, count: u32, t: f32) -> f32 {
    var term = 0.0;
    if i < count {
        term = field_term(ray_ball_at(kept, s, ray, i), t);
    }
    return term;
}

// Sums over the ray balls go in four lanes, as the CPU's RayBallLanes: the ball at position k of
// the kept list adds to lane k % 4, and the lanes are added as (0 + 1) + (2 + 3).
alias Lanes = array<f32, 4>;

fn lanes_total(l: Lanes) -> f32 {
    return (l[0] + l[1]) + (l[2] + l[3]);
}

// In the spilled path, reference i adds its term to the lane of its position among the kept
// balls, when it is one (`n` counts them).
fn add_spilled_field(lanes: ptr<function, Lanes>, n: ptr<function, u32>, kept: ptr<function, RayBalls>, s: LeafSearch, ray: Ray, i: u32, count: u32, t: f32) {
    if i < count {
        let b = ray_ball_at(kept, s, ray, i);
        if b.inv_r2 != 0.0 {
            (*lanes)[*n & 3u] += field_term(b, t);
            *n += 1u;
        }
    }
}

// Loops over balls take four per iteration, or a whole block of eight (added in list order, as
// on the CPU): llvmpipe bounds the iterations an invocation may run (see SOFTWARE_LOOP_BUDGET
// in layout.rs).
fn ray_field(kept: ptr<function, RayBalls>, s: LeafSearch, ray: Ray, t: f32) -> f32 {
    var lanes = Lanes(0.0, 0.0, 0.0, 0.0);
    if !s.spilled {
        for (var i = 0u; i < s.kept; i += 4u) {
            loop_iterations += 1u;
            lanes[0] += ray_ball_term(kept, s, ray, i, s.kept, t);
            lanes[1] += ray_ball_term(kept, s, ray, i + 1u, s.kept, t);
            lanes[2] += ray_ball_term(kept, s, ray, i + 2u, s.kept, t);
            lanes[3] += ray_ball_term(kept, s, ray, i + 3u, s.kept, t);
        }
    } else {
        // Recomputed from the references: own balls, then the blocks worth reading, in the
        // order the kept list would have had.
        var n = 0u;
        for (var i = 0u; i < s.own; i += 4u) {
            loop_iterations += 1u;
            add_spilled_field(&lanes, &n, kept, s, ray, i, s.own, t);
            add_spilled_field(&lanes, &n, kept, s, ray, i + 1u, s.own, t);
            add_spilled_field(&lanes, &n, kept, s, ray, i + 2u, s.own, t);
            add_spilled_field(&lanes, &n, kept, s, ray, i + 3u, s.own, t);
        }
        for (var b = first_block(s); b < end_block(s); b += 1u) {
            loop_iterations += 1u;
            if block_may_contribute(leaf_blocks[b], ray, s.hit_own, s.span_min, s.span_max) {
                let i = b * BLOCK_SIZE - s.first;
                add_spilled_field(&lanes, &n, kept, s, ray, i, s.total, t);
                add_spilled_field(&lanes, &n, kept, s, ray, i + 1u, s.total, t);
                add_spilled_field(&lanes, &n, kept, s, ray, i + 2u, s.total, t);
                add_spilled_field(&lanes, &n, kept, s, ray, i + 3u, s.total, t);
                add_spilled_field(&lanes, &n, kept, s, ray, i + 4u, s.total, t);
                add_spilled_field(&lanes, &n, kept, s, ray, i + 5u, s.total, t);
                add_spilled_field(&lanes, &n, kept, s, ray, i + 6u, s.total, t);
                add_spilled_field(&lanes, &n, kept, s, ray, i + 7u, s.total, t);
            }
        }
    }
    return lanes_total(lanes);
}

fn excess(kept: ptr<function, RayBalls>, s: LeafSearch, ray: Ray, t: f32) -> f32 {
    return ray_field(kept, s, ray, t) - params.threshold;
}

fn on_start_side(s: LeafSearch, g: f32) -> bool {
    return (g > 0.0) == s.starts_inside;
}

fn crosses(s: LeafSearch, ga: f32, gb: f32) -> bool {
    return on_start_side(s, ga) && !on_start_side(s, gb);
}

// Ball `ball`'s term of the bound of segment_may_cross on [a, b].
fn bound_term_of(ball: RayBall, s: LeafSearch, a: f32, b: f32) -> f32 {
    let towards_max = (ball.strength > 0.0) != s.starts_inside;
    var dt: f32;
    if towards_max {
        dt = clamp(ball.center_t, a, b) - ball.center_t;
    } else {
        dt = max(abs(a - ball.center_t), abs(b - ball.center_t));
    }
    return ball.strength * kernel_value(params.kernel, (dt * dt + ball.miss_sq) * ball.inv_r2);
}

// Ball i's term of the bound (0 past the end of the list).
fn bound_term(kept: ptr<function, RayBalls>, s: LeafSearch, ray: Ray, i: u32, count: u32, a: f32, b: f32) -> f32 {
    var term = 0.0;
    if i < count {
        term = bound_term_of(ray_ball_at(kept, s, ray, i), s, a, b);
    }
    return term;
}

fn add_spilled_bound(lanes: ptr<function, Lanes>, n: ptr<function, u32>, kept: ptr<function, RayBalls>, s: LeafSearch, ray: Ray, i: u32, count: u32, a: f32, b: f32) {
    if i < count {
        let ball = ray_ball_at(kept, s, ray, i);
        if ball.inv_r2 != 0.0 {
            (*lanes)[*n & 3u] += bound_term_of(ball, s, a, b);
            *n += 1u;
        }
    }
}

fn segment_may_cross(kept: ptr<function, RayBalls>, s: LeafSearch, ray: Ray, a: f32, b: f32) -> bool {
    var lanes = Lanes(0.0, 0.0, 0.0, 0.0);
    if !s.spilled {
        for (var i = 0u; i < s.kept; i += 4u) {
            loop_iterations += 1u;
            lanes[0] += bound_term(kept, s, ray, i, s.kept, a, b);
            lanes[1] += bound_term(kept, s, ray, i + 1u, s.kept, a, b);
            lanes[2] += bound_term(kept, s, ray, i + 2u, s.kept, a, b);
            lanes[3] += bound_term(kept, s, ray, i + 3u, s.kept, a, b);
        }
    } else {
        var n = 0u;
        for (var i = 0u; i < s.own; i += 4u) {
            loop_iterations += 1u;
            add_spilled_bound(&lanes, &n, kept, s, ray, i, s.own, a, b);
            add_spilled_bound(&lanes, &n, kept, s, ray, i + 1u, s.own, a, b);
            add_spilled_bound(&lanes, &n, kept, s, ray, i + 2u, s.own, a, b);
            add_spilled_bound(&lanes, &n, kept, s, ray, i + 3u, s.own, a, b);
        }
        for (var block = first_block(s); block < end_block(s); block += 1u) {
            loop_iterations += 1u;
            if block_may_contribute(leaf_blocks[block], ray, s.hit_own, s.span_min, s.span_max) {
                let i = block * BLOCK_SIZE - s.first;
                add_spilled_bound(&lanes, &n, kept, s, ray, i, s.total, a, b);
                add_spilled_bound(&lanes, &n, kept, s, ray, i + 1u, s.total, a, b);
                add_spilled_bound(&lanes, &n, kept, s, ray, i + 2u, s.total, a, b);
                add_spilled_bound(&lanes, &n, kept, s, ray, i + 3u, s.total, a, b);
                add_spilled_bound(&lanes, &n, kept, s, ray, i + 4u, s.total, a, b);
                add_spilled_bound(&lanes, &n, kept, s, ray, i + 5u, s.total, a, b);
                add_spilled_bound(&lanes, &n, kept, s, ray, i + 6u, s.total, a, b);
                add_spilled_bound(&lanes, &n, kept, s, ray, i + 7u, s.total, a, b);
            }
        }
    }
    let bound = lanes_total(lanes);
    return select(bound > params.threshold, bound <= params.threshold, s.starts_inside);
}

// A bracket (a, ga, b, gb); `found` false when none.
struct Bracket {
    found: bool,
    a: f32,
    ga: f32,
    b: f32,
    gb: f32,
}

// The recursive bisection of trace.rs as an explicit depth-first stack, left half first.
fn hidden_bracket(kept: ptr<function, RayBalls>, s: LeafSearch, ray: Ray, a0: f32, ga0: f32, b0: f32, gb0: f32) -> Bracket {
    var seg_a: array<f32, GAP_STACK>;
    var seg_ga: array<f32, GAP_STACK>;
    var seg_b: array<f32, GAP_STACK>;
    var seg_depth: array<u32, GAP_STACK>;
    seg_a[0] = a0;
    seg_ga[0] = ga0;
    seg_b[0] = b0;
    seg_depth[0] = GAP_DEPTH;
    var size = 1u;
    var found = Bracket(false, 0.0, 0.0, 0.0, 0.0);
    loop {
        loop_iterations += 1u;
        if size == 0u {
            break;
        }
        size -= 1u;
        let a = seg_a[size];
        let ga = seg_ga[size];
        let b = seg_b[size];
        let depth = seg_depth[size];
        if depth > 0u && b - a > params.tolerance && segment_may_cross(kept, s, ray, a, b) {
            let m = 0.5 * (a + b);
            let gm = excess(kept, s, ray, m);
            if !on_start_side(s, gm) {
                found = Bracket(true, a, ga, m, gm);
                break;
            }
            if size + 2u > GAP_STACK {
                report_overflow(STATUS_GAP_OVERFLOW);
                break;
            }
            seg_a[size] = m;
            seg_ga[size] = gm;
            seg_b[size] = b;
            seg_depth[size] = depth - 1u;
            seg_a[size + 1u] = a;
            seg_ga[size + 1u] = ga;
            seg_b[size + 1u] = m;
            seg_depth[size + 1u] = depth - 1u;
            size += 2u;
        }
    }
    return found;
}

fn refine_root(kept: ptr<function, RayBalls>, s: LeafSearch, ray: Ray, a_in: f32, ga_in: f32, b_in: f32, gb_in: f32) -> f32 {
    var a = a_in;
    var ga = ga_in;
    var b = b_in;
    var gb = gb_in;
    for (var step = 0u; step < MAX_SECANT_STEPS; step += 1u) {
        loop_iterations += 1u;
        if abs(b - a) <= params.tolerance {
            break;
        }
        let denominator = gb - ga;
        var c = 0.5 * (a + b);
        if denominator != 0.0 {
            c = (a * gb - b * ga) / denominator;
        }
        let lo = min(a, b);
        let hi = max(a, b);
        if !(c > lo && c < hi) {
            c = 0.5 * (a + b);
        }
        let gc = excess(kept, s, ray, c);
        if gc == 0.0 {
            a = c;
            b = c;
            break;
        }
        if (gc > 0.0) != (gb > 0.0) {
            a = b;
            ga = gb;
        } else {
            ga *= 0.5;
        }
        b = c;
        gb = gc;
    }
    return 0.5 * (a + b);
}

// Appends reference i's ball to the leaf's ray balls when the ray crosses its support in the
// trusted span; past the inline capacity the search switches to recomputing (`spilled`).
fn keep_ray_ball(kept: ptr<function, RayBalls>, s: ptr<function, LeafSearch>, ray: Ray, i: u32) {
    if i < (*s).total && !(*s).spilled {
        let reference = (*s).first + i;
        if (leaf_mask(reference) & (*s).hit_own) != 0u {
            let b = ray_ball_along(balls[leaf_refs[reference]], ray, (*s).span_min, (*s).span_max);
            if b.inv_r2 != 0.0 {
                if (*s).kept == RAY_BALLS_INLINE {
                    (*s).spilled = true;
                } else {
                    (*kept)[(*s).kept] = b;
                    (*s).kept += 1u;
                }
            }
        }
    }
}

struct LeafHit {
    found: bool,
    t: f32,
}

fn intersect_leaf(leaf: BvhNode, ray: Ray, t_min: f32, t_max: f32, starts_inside: bool, refine: bool) -> LeafHit {
    let own = own_count(leaf);
    var event_t: array<f32, MAX_EVENTS>;
    var event_change: array<i32, MAX_EVENTS>;
    var ray_balls: RayBalls;
    let kept = &ray_balls;
    var count = 0u;
    var hit_own = 0u;
    var span_min = T_INFINITY;
    var span_max = -T_INFINITY;
    for (var k = 0u; k < own; k += 1u) {
        loop_iterations += 1u;
        let c = chord(balls[leaf_refs[leaf.first + k]], ray);
        let enter = max(c.x - c.z, t_min);
        let exit = min(c.x + c.z, t_max);
        if c.w != 0.0 && enter < exit {
            hit_own |= 1u << k;
            event_t[count] = enter;
            event_change[count] = 1;
            event_t[count + 1u] = clamp(c.x, enter, exit);
            event_change[count + 1u] = 0;
            event_t[count + 2u] = exit;
            event_change[count + 2u] = -1;
            count += 3u;
            span_min = min(span_min, enter);
            span_max = max(span_max, exit);
        }
    }
    var result = LeafHit(false, 0.0);
    if count > 0u {
        var s = LeafSearch(leaf.first, own, all_count(leaf), hit_own, 0u, false, starts_inside, span_min, span_max);
        for (var k = 0u; k < own && !s.spilled; k += 1u) {
            loop_iterations += 1u;
            if ((hit_own >> k) & 1u) != 0u {
                keep_ray_ball(kept, &s, ray, k);
            }
        }
        // Duplicates by block, as on the CPU: a block whose box the ray misses in the span, or
        // that overlaps no own ball the ray meets, is skipped unread.
        for (var b = first_block(s); b < end_block(s) && !s.spilled; b += 1u) {
            loop_iterations += 1u;
            if block_may_contribute(leaf_blocks[b], ray, hit_own, span_min, span_max) {
                let i = b * BLOCK_SIZE - leaf.first;
                keep_ray_ball(kept, &s, ray, i);
                keep_ray_ball(kept, &s, ray, i + 1u);
                keep_ray_ball(kept, &s, ray, i + 2u);
                keep_ray_ball(kept, &s, ray, i + 3u);
                keep_ray_ball(kept, &s, ray, i + 4u);
                keep_ray_ball(kept, &s, ray, i + 5u);
                keep_ray_ball(kept, &s, ray, i + 6u);
                keep_ray_ball(kept, &s, ray, i + 7u);
            }
        }
        // Insertion sort; at equal t, entries before exits so that touching supports form one run.
        for (var i = 1u; i < count; i += 1u) {
            loop_iterations += 1u;
            var j = i;
            loop {
                loop_iterations += 1u;
                if j == 0u {
                    break;
                }
                let at = event_t[j - 1u];
                let bt = event_t[j];
                let ac = event_change[j - 1u];
                let bc = event_change[j];
                if !(at > bt || (at == bt && ac < bc)) {
                    break;
                }
                event_t[j - 1u] = bt;
                event_t[j] = at;
                event_change[j - 1u] = bc;
                event_change[j] = ac;
                j -= 1u;
            }
        }
        // One bound over the whole trusted span first (intersect_leaf in trace.rs): most
        // leaves hold no crossing for the ray.
        let may_cross = segment_may_cross(kept, s, ray, span_min, min(span_max, t_max));
        var has_previous = false;
        var t_prev = 0.0;
        var g_prev = 0.0;
        var coverage = 0;
        for (var e = 0u; e < count && may_cross; e += 1u) {
            loop_iterations += 1u;
            let t = event_t[e];
            if t > t_max {
                break;
            }
            if coverage == 0 {
                has_previous = false;
            }
            var g: f32;
            if has_previous && t_prev == t {
                g = g_prev;
            } else {
                g = excess(kept, s, ray, t);
            }
            if has_previous {
                var bracket = Bracket(false, 0.0, 0.0, 0.0, 0.0);
                if crosses(s, g_prev, g) {
                    bracket = Bracket(true, t_prev, g_prev, t, g);
                } else if on_start_side(s, g_prev) && on_start_side(s, g) {
                    bracket = hidden_bracket(kept, s, ray, t_prev, g_prev, t, g);
                }
                if bracket.found {
                    if refine {
                        let root = refine_root(kept, s, ray, bracket.a, bracket.ga, bracket.b, bracket.gb);
                        result = LeafHit(root > t_min && root < t_max, root);
                    } else {
                        result = LeafHit(true, bracket.b);
                    }
                    break;
                }
            }
            has_previous = true;
            t_prev = t;
            g_prev = g;
            coverage += event_change[e];
        }
    }
    return result;
}

// No loop in these shaders uses `continue`: with it, llvmpipe (Mesa 22.3) mis-tracked SIMD lanes
// (measured: after earlier samples of a pixel, whole rows of 8 pixels summed wrong fields).
// Loops leave by `break` with a result variable.

// Front-to-back stack traversal; `any` stops at the first leaf with a bracket (shadow rays),
// otherwise the nearest root found shrinks the interval (closest hit).
fn traverse(ray: Ray, t_min: f32, t_max_in: f32, starts_inside: bool, any: bool) -> Hit {
    var best = Hit(false, t_max_in, 0u);
    var t_max = t_max_in;
    let root = nodes[0];
    let root_span = ray_interval(root.bounds_min, root.bounds_max, ray, t_min, t_max);
    var size = 1u;
    if params.node_count == 0u || root_span.x > root_span.y {
        size = 0u;
    }
    var stack_node: array<u32, STACK_SIZE>;
    var stack_entry: array<f32, STACK_SIZE>;
    stack_node[0] = 0u;
    stack_entry[0] = root_span.x;
    loop {
        loop_iterations += 1u;
        if size == 0u {
            break;
        }
        size -= 1u;
        let index = stack_node[size];
        let entry = stack_entry[size];
        if entry < t_max {
            let node = nodes[index];
            if node.counts != 0u {
                let leaf_hit = intersect_leaf(node, ray, t_min, t_max, starts_inside, !any);
                if leaf_hit.found {
                    best = Hit(true, leaf_hit.t, index);
                    if any {
                        break;
                    }
                    t_max = min(leaf_hit.t, t_max);
                }
            } else {
                let left = index + 1u;
                let right = node.first;
                let left_node = nodes[left];
                let right_node = nodes[right];
                let l = ray_interval(left_node.bounds_min, left_node.bounds_max, ray, t_min, t_max);
                let r = ray_interval(right_node.bounds_min, right_node.bounds_max, ray, t_min, t_max);
                let left_hit = l.x <= l.y;
                let right_hit = r.x <= r.y;
                if size + 2u > STACK_SIZE {
                    report_overflow(STATUS_TRAVERSAL_OVERFLOW);
                    break;
                }
                if left_hit && right_hit {
                    if l.x <= r.x {
                        stack_node[size] = right;
                        stack_entry[size] = r.x;
                        stack_node[size + 1u] = left;
                        stack_entry[size + 1u] = l.x;
                    } else {
                        stack_node[size] = left;
                        stack_entry[size] = l.x;
                        stack_node[size + 1u] = right;
                        stack_entry[size + 1u] = r.x;
                    }
                    size += 2u;
                } else if left_hit {
                    stack_node[size] = left;
                    stack_entry[size] = l.x;
                    size += 1u;
                } else if right_hit {
                    stack_node[size] = right;
                    stack_entry[size] = r.x;
                    size += 1u;
                }
            }
        }
    }
    return best;
}

fn closest_hit(ray: Ray, t_min: f32, t_max: f32, starts_inside: bool) -> Hit {
    return traverse(ray, t_min, t_max, starts_inside, false);
}

fn any_hit(ray: Ray, t_min: f32, t_max: f32) -> bool {
    return traverse(ray, t_min, t_max, false, true).found;
}

struct FieldSample {
    value: f32,
    gradient: vec3<f32>,
    color: vec3<f32>,
}

// One ball's part of field_sample, added to `acc` (nothing past the end of the list).
fn add_to_sample(acc: ptr<function, FieldSample>, weight: ptr<function, f32>, leaf: BvhNode, i: u32, total: u32, p: vec3<f32>) {
    if i < total {
        let ball = balls[leaf_refs[leaf.first + i]];
        let offset = p - ball.center;
        let inv_r2 = 1.0 / (ball.support_radius * ball.support_radius);
        let q = dot(offset, offset) * inv_r2;
        if q < 1.0 {
            let ks = value_and_slope(params.kernel, q);
            let contribution = ball.strength * ks.x;
            (*acc).value += contribution;
            (*acc).gradient += offset * (ball.strength * ks.y * 2.0 * inv_r2);
            if contribution > 0.0 {
                (*acc).color += ball.color * contribution;
                *weight += contribution;
            }
        }
    }
}

// field_sample over the leaf that found the hit (exact there).
fn surface_sample(hit: Hit, p: vec3<f32>) -> FieldSample {
    let leaf = nodes[hit.leaf];
    let total = all_count(leaf);
    var acc = FieldSample(0.0, vec3<f32>(0.0), vec3<f32>(0.0));
    var weight = 0.0;
    for (var i = 0u; i < total; i += 4u) {
        loop_iterations += 1u;
        add_to_sample(&acc, &weight, leaf, i, total, p);
        add_to_sample(&acc, &weight, leaf, i + 1u, total, p);
        add_to_sample(&acc, &weight, leaf, i + 2u, total, p);
        add_to_sample(&acc, &weight, leaf, i + 3u, total, p);
    }
    if weight > 0.0 {
        acc.color = acc.color / weight;
    } else {
        acc.color = vec3<f32>(1.0);
    }
    return acc;
}
