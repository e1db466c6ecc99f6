// Ray–metaball intersection on the BVH: the twin of crates/metaray/src/trace.rs, function for
// function and with the same names. See that file for why each step is there.
//
// The sweep's lists live in private arrays at module scope (one set per invocation): a ray's
// closest_hit or any_hit runs to its end before the next query starts, so they are never shared.

const MAX_DEPTH: u32 = 64u;
const STACK_SIZE: u32 = 65u; // MAX_DEPTH + 1 entries: one per level.
const MAX_SECANT_STEPS: u32 = 24u;
const GAP_DEPTH: u32 = 3u;
const GAP_STACK: u32 = 8u; // GAP_DEPTH + 1 suffice; the rest is margin, overflow is reported.
// SWEEP_NODES and SWEEP_PENDING of trace.rs: past them the farthest entry is dropped and the
// window ends there (the CPU does the same, so both sweep the same windows).
const SWEEP_NODES: u32 = 32u;
const SWEEP_PENDING: u32 = 32u;
// Balls whose supports hold one point of a ray. The CPU's list grows; here a longer one is
// reported (STATUS_ACTIVE_OVERFLOW) and the frame refused, never traced wrong.
const SWEEP_ACTIVE: u32 = 96u;

struct Hit {
    found: bool,
    t: f32,
}

struct RayBall {
    center_t: f32,
    miss_sq: f32,
    inv_r2: f32,
    strength: f32,
}

// A ball along a ray (chord and ellipsoid_chord in trace.rs): its ray-local form and half the
// chord inside its support; `crosses` false when the ray misses the support.
struct Chord {
    ball: RayBall,
    half: f32,
    crosses: bool,
}

// Ball `index` of the leaf order along the ray: a sphere's chord, or through its map M
// (Ellipsoid::along) the same quadratic in t with inv_r2 = |M·d|².
fn ball_chord(index: u32, ray: Ray) -> Chord {
    let ball = balls[index];
    let center = ball_center(index, ball);
    var result = Chord(RayBall(0.0, 0.0, 0.0, ball.strength), 0.0, false);
    if params.ellipsoids != 0u {
        let u = to_unit(index, ray.origin - center);
        let v = to_unit(index, ray.direction);
        let inv_r2 = dot(v, v);
        // One reciprocal for the three quotients, as Ellipsoid::along takes them.
        let r = 1.0 / inv_r2;
        let center_t = -dot(u, v) * r;
        // The least squared local distance, from the offset at center_t (no cancellation).
        let at_center = u + v * center_t;
        let least = dot(at_center, at_center);
        if least < 1.0 {
            let half = sqrt((1.0 - least) * r);
            result = Chord(RayBall(center_t, least * r, inv_r2, ball.strength), half, half > 0.0);
        }
        return result;
    }
    let to_center = center - ray.origin;
    let center_t = dot(to_center, ray.direction);
    let perpendicular = to_center - ray.direction * center_t;
    let miss_sq = dot(perpendicular, perpendicular);
    let r_sq = ball.support_radius * ball.support_radius;
    if miss_sq < r_sq {
        let inv_r2 = 1.0 / r_sq;
        result = Chord(RayBall(center_t, miss_sq, inv_r2, ball.strength), sqrt(r_sq - miss_sq), true);
    }
    return result;
}

// Ball b's contribution at t.
fn field_term(b: RayBall, t: f32) -> f32 {
    let dt = t - b.center_t;
    let q = (dt * dt + b.miss_sq) * b.inv_r2;
    return b.strength * kernel_value(params.kernel, q);
}

// ---- the sweep's lists (Window in trace.rs) ---------------------------------------------------

// Nodes entered but not opened, sorted by decreasing entry (the nearest last).
var<private> node_entry: array<f32, SWEEP_NODES>;
var<private> node_index: array<u32, SWEEP_NODES>;
var<private> node_len: u32;
// Balls seen but not entered, sorted by decreasing entry.
var<private> pending_enter: array<f32, SWEEP_PENDING>;
var<private> pending_exit: array<f32, SWEEP_PENDING>;
var<private> pending_ball: array<RayBall, SWEEP_PENDING>;
var<private> pending_len: u32;
// Balls whose supports hold the sweep's position, in the order they were entered; `next` is the
// center projection while it is ahead, then the exit.
var<private> active_ball: array<RayBall, SWEEP_ACTIVE>;
var<private> active_exit: array<f32, SWEEP_ACTIVE>;
var<private> active_next: array<f32, SWEEP_ACTIVE>;
var<private> active_len: u32;
var<private> active_overflow: bool;

struct Window {
    w0: f32,
    w1: f32,
    position: f32,
}

var<private> window: Window;

// insert_nearest_last for the node list; a dropped entry ends the window at its distance. One
// loop does both cases: with room, the entries as near as the new one or nearer move up one;
// full, the farthest (index 0) leaves and the entries farther than the new one move down one.
// At equal keys the new entry goes before the others.
fn queue(entry: f32, index: u32) {
    let full = node_len == SWEEP_NODES;
    if full && entry >= node_entry[0] {
        // Full, and the new entry is the farthest: it is the one dropped.
        window.w1 = min(window.w1, entry);
        return;
    }
    let dropped_key = node_entry[0];
    var at = select(node_len, 0u, full);
    loop {
        loop_iterations += 1u;
        var source = at + 1u;
        var moves = source < node_len && node_entry[source] > entry;
        if !full {
            source = at - 1u;
            moves = at > 0u && node_entry[source] <= entry;
        }
        if !moves {
            break;
        }
        node_entry[at] = node_entry[source];
        node_index[at] = node_index[source];
        at = source;
    }
    node_entry[at] = entry;
    node_index[at] = index;
    if full {
        window.w1 = min(window.w1, dropped_key);
    } else {
        node_len += 1u;
    }
}

// The same for the pending balls, by their entry.
fn queue_pending(enter: f32, exit: f32, ball: RayBall) {
    let full = pending_len == SWEEP_PENDING;
    if full && enter >= pending_enter[0] {
        window.w1 = min(window.w1, enter);
        return;
    }
    let dropped_key = pending_enter[0];
    var at = select(pending_len, 0u, full);
    loop {
        loop_iterations += 1u;
        var source = at + 1u;
        var moves = source < pending_len && pending_enter[source] > enter;
        if !full {
            source = at - 1u;
            moves = at > 0u && pending_enter[source] <= enter;
        }
        if !moves {
            break;
        }
        pending_enter[at] = pending_enter[source];
        pending_exit[at] = pending_exit[source];
        pending_ball[at] = pending_ball[source];
        at = source;
    }
    pending_enter[at] = enter;
    pending_exit[at] = exit;
    pending_ball[at] = ball;
    if full {
        window.w1 = min(window.w1, dropped_key);
    } else {
        pending_len += 1u;
    }
}

// Active::entered: the ball entered at `position`.
fn activate(ball: RayBall, position: f32, exit: f32) -> f32 {
    var next = exit;
    if ball.center_t > position {
        next = min(ball.center_t, exit);
    }
    if active_len == SWEEP_ACTIVE {
        active_overflow = true;
        return next;
    }
    active_ball[active_len] = ball;
    active_exit[active_len] = exit;
    active_next[active_len] = next;
    active_len += 1u;
    return next;
}

fn next_event() -> f32 {
    var t = T_INFINITY;
    if pending_len > 0u {
        t = pending_enter[pending_len - 1u];
    }
    for (var k = 0u; k < active_len; k += 1u) {
        loop_iterations += 1u;
        if active_next[k] < t {
            t = active_next[k];
        }
    }
    return t;
}

// Window::open_leaf: files the leaf's balls the ray crosses in the window.
fn open_leaf(node: BvhNode, te_in: f32) -> f32 {
    var event_t = te_in;
    for (var k = 0u; k < node.count; k += 1u) {
        loop_iterations += 1u;
        let c = ball_chord(node.first + k, ray_of_sweep);
        if !c.crosses {
            continue;
        }
        let enter = c.ball.center_t - c.half;
        let exit = c.ball.center_t + c.half;
        if !holds_chord(enter, exit) {
            continue;
        }
        event_t = file_chord(enter, exit, c.ball, event_t);
    }
    return event_t;
}

// Window::holds_chord: the chord reaches past the position and into the window.
fn holds_chord(enter: f32, exit: f32) -> bool {
    return exit > window.position && enter < window.w1;
}

// Window::file_chord: active when the position is inside the chord, else pending until its
// entry; returns `event_t` lowered to the ball's next event.
fn file_chord(enter: f32, exit: f32, rb: RayBall, event_t: f32) -> f32 {
    if enter <= window.position {
        return min(event_t, activate(rb, window.position, exit));
    }
    queue_pending(enter, exit, rb);
    return min(event_t, enter);
}

var<private> ray_of_sweep: Ray;

// Window::open_until_next_event.
fn open_until_next_event() -> f32 {
    var event_t = next_event();
    loop {
        loop_iterations += 1u;
        if node_len == 0u {
            break;
        }
        let entry = node_entry[node_len - 1u];
        if entry > event_t || entry >= window.w1 {
            break;
        }
        node_len -= 1u;
        var index = node_index[node_len];
        loop {
            loop_iterations += 1u;
            let node = nodes[index];
            if node.count != 0u {
                event_t = open_leaf(node, event_t);
                break;
            }
            // queue_children: the farther child the ray enters is queued, the nearer returned.
            let left = index + 1u;
            let right = node.first;
            let left_node = nodes[left];
            let right_node = nodes[right];
            let left_box = node_box(left, left_node);
            let right_box = node_box(right, right_node);
            let l = ray_interval(left_box.lower, left_box.upper, ray_of_sweep, window.w0, window.w1);
            let r = ray_interval(right_box.lower, right_box.upper, ray_of_sweep, window.w0, window.w1);
            let left_hit = l.x <= l.y;
            let right_hit = r.x <= r.y;
            var near_entry = 0.0;
            var near = 0u;
            var far_entry = 0.0;
            var far = 0u;
            var has_far = false;
            if left_hit && right_hit {
                has_far = true;
                if l.x <= r.x {
                    far_entry = r.x;
                    far = right;
                    near_entry = l.x;
                    near = left;
                } else {
                    far_entry = l.x;
                    far = left;
                    near_entry = r.x;
                    near = right;
                }
            } else if left_hit {
                near_entry = l.x;
                near = left;
            } else if right_hit {
                near_entry = r.x;
                near = right;
            } else {
                break;
            }
            // The farther child is queued, then the nearer one unless it is due: through one
            // call of `queue` (llvmpipe inlines each call site).
            let descend = near_entry <= event_t && near_entry < window.w1;
            var queued_entry = array<f32, 2>(far_entry, near_entry);
            var queued_index = array<u32, 2>(far, near);
            let first = select(1u, 0u, has_far);
            let last = select(2u, 1u, descend);
            for (var k = first; k < last; k += 1u) {
                loop_iterations += 1u;
                queue(queued_entry[k], queued_index[k]);
            }
            if descend {
                index = near;
            } else {
                break;
            }
        }
    }
    return event_t;
}

// Window::advance_to: the events at t.
fn advance_to(t: f32) {
    loop {
        loop_iterations += 1u;
        if pending_len == 0u || pending_enter[pending_len - 1u] > t {
            break;
        }
        pending_len -= 1u;
        activate(pending_ball[pending_len], pending_enter[pending_len], pending_exit[pending_len]);
    }
    var kept = 0u;
    for (var k = 0u; k < active_len; k += 1u) {
        loop_iterations += 1u;
        var next = active_next[k];
        if next <= t {
            next = active_exit[k];
        }
        if active_exit[k] > t {
            active_ball[kept] = active_ball[k];
            active_exit[kept] = active_exit[k];
            active_next[kept] = next;
            kept += 1u;
        }
    }
    active_len = kept;
    window.position = t;
}

// ---- the field along the ray (Sweep in trace.rs) ----------------------------------------------

struct Sweep {
    starts_inside: bool,
    t_min: f32,
    t_max: f32,
    refine: bool,
}

fn excess(t: f32) -> f32 {
    var sum = 0.0;
    for (var k = 0u; k < active_len; k += 1u) {
        loop_iterations += 1u;
        sum += field_term(active_ball[k], t);
    }
    return sum - params.threshold;
}

fn on_start_side(s: Sweep, g: f32) -> bool {
    return (g > 0.0) == s.starts_inside;
}

// The field's bound over [a, b] (trace::segment_bound): the most from outside, the least from
// inside.
fn segment_bound(starts_inside: bool, a: f32, b: f32) -> f32 {
    var bound = 0.0;
    for (var k = 0u; k < active_len; k += 1u) {
        loop_iterations += 1u;
        let ball = active_ball[k];
        let towards_max = (ball.strength > 0.0) != starts_inside;
        var dt = max(abs(a - ball.center_t), abs(b - ball.center_t));
        if towards_max {
            dt = clamp(ball.center_t, a, b) - ball.center_t;
        }
        let q = (dt * dt + ball.miss_sq) * ball.inv_r2;
        bound += ball.strength * kernel_value(params.kernel, q);
    }
    return bound;
}

fn segment_may_cross(s: Sweep, a: f32, b: f32) -> bool {
    let bound = segment_bound(s.starts_inside, a, b);
    if s.starts_inside {
        return bound <= params.threshold;
    }
    return bound > params.threshold;
}

struct Bracket {
    found: bool,
    a: f32,
    ga: f32,
    b: f32,
    gb: f32,
}

// The recursive bisection of trace.rs as an explicit depth-first stack, left half first
// (`bounded`: the whole segment's bound has just been found to allow a crossing).
fn hidden_bracket(s: Sweep, a0: f32, ga0: f32, b0: f32, gb0: f32, bounded: bool) -> Bracket {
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
    var known = bounded;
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
        let first = known;
        known = false;
        if depth > 0u && b - a > tolerance && (first || segment_may_cross(s, a, b)) {
            let m = 0.5 * (a + b);
            let gm = excess(m);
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

fn refine_root(a_in: f32, ga_in: f32, b_in: f32, gb_in: f32) -> f32 {
    var a = a_in;
    var ga = ga_in;
    var b = b_in;
    var gb = gb_in;
    for (var step = 0u; step < MAX_SECANT_STEPS; step += 1u) {
        loop_iterations += 1u;
        if abs(b - a) <= tolerance {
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
        let gc = excess(c);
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

// Sweep::between: the crossing between two consecutive samples (the active balls are fixed
// between them).
fn between(s: Sweep, a: f32, ga: f32, b: f32, gb: f32, bounded: bool) -> Hit {
    var bracket = Bracket(false, 0.0, 0.0, 0.0, 0.0);
    if on_start_side(s, ga) && !on_start_side(s, gb) {
        bracket = Bracket(true, a, ga, b, gb);
    } else if on_start_side(s, ga) && on_start_side(s, gb) {
        bracket = hidden_bracket(s, a, ga, b, gb, bounded);
    }
    if !bracket.found {
        return Hit(false, 0.0);
    }
    if !s.refine {
        return Hit(true, bracket.b);
    }
    let t = refine_root(bracket.a, bracket.ga, bracket.b, bracket.gb);
    return Hit(t > s.t_min && t < s.t_max, t);
}

// Sweep::segment: the crossing between consecutive events a and b, and the excess at b where
// it was sampled. After a segment that needed no samples (`ga_known` false) the bound decides
// first, and where it proves the field stays on the start side neither end is sampled.
struct Segment {
    hit: Hit,
    sampled: bool,
    gb: f32,
}

fn segment(s: Sweep, a: f32, ga_known: bool, ga_in: f32, b: f32) -> Segment {
    // Bound first only where the last segment needed no samples.
    let bounded = !ga_known && b - a > tolerance;
    if bounded && !segment_may_cross(s, a, b) {
        return Segment(Hit(false, 0.0), false, 0.0);
    }
    // excess at a (when unknown), then at b, through one call site.
    var ga = ga_in;
    var gb = 0.0;
    var k = select(1u, 0u, !ga_known);
    loop {
        loop_iterations += 1u;
        if k >= 2u {
            break;
        }
        let g = excess(select(b, a, k == 0u));
        if k == 0u {
            ga = g;
        } else {
            gb = g;
        }
        k += 1u;
    }
    return Segment(between(s, a, ga, b, gb, bounded), true, gb);
}

// sweep_hit: the first crossing in (t_min, t_max), sweeping the balls in entry order.
fn sweep_hit(ray: Ray, t_min: f32, t_max: f32, starts_inside: bool, refine: bool) -> Hit {
    if node_count == 0u {
        return Hit(false, 0.0);
    }
    ray_of_sweep = ray;
    active_overflow = false;
    let s = Sweep(starts_inside, t_min, t_max, refine);
    var w0 = t_min;
    // The last event while the sweep is inside some support, and the excess there when sampled.
    var has_previous = false;
    var previous_t = 0.0;
    var previous_sampled = false;
    var previous_g = 0.0;
    loop {
        loop_iterations += 1u;
        node_len = 0u;
        pending_len = 0u;
        active_len = 0u;
        window = Window(w0, t_max, w0);
        let root = nodes[0];
        let root_span = ray_interval(root.bounds_min, root.bounds_max, ray, w0, t_max);
        if root_span.x <= root_span.y {
            node_entry[0] = root_span.x;
            node_index[0] = 0u;
            node_len = 1u;
        }
        // One call of open_until_next_event, at the top of the loop (llvmpipe inlines each
        // call site): the first turn opens the window's start, each later one first applies
        // the events at the last stop.
        var event_t = w0;
        var started = false;
        var found = Hit(false, 0.0);
        loop {
            loop_iterations += 1u;
            if started {
                advance_to(event_t);
                if active_len == 0u {
                    has_previous = false;
                } else if !has_previous {
                    has_previous = true;
                    previous_t = event_t;
                    previous_sampled = false;
                }
            }
            event_t = open_until_next_event();
            if !started {
                started = true;
                if window.w1 <= w0 {
                    // The CPU's heaps have no bound; these lists are fixed.
                    report_overflow(STATUS_SWEEP_OVERFLOW);
                    return Hit(false, 0.0);
                }
                if active_len == 0u {
                    has_previous = false;
                } else if !has_previous {
                    has_previous = true;
                    previous_t = w0;
                    previous_sampled = false;
                }
            }
            if active_overflow {
                report_overflow(STATUS_ACTIVE_OVERFLOW);
                return Hit(false, 0.0);
            }
            let at_end = event_t >= window.w1;
            if at_end {
                event_t = window.w1;
            }
            if event_t >= T_INFINITY {
                break;
            }
            if active_len > 0u {
                var sampled = false;
                var g = 0.0;
                if has_previous {
                    let part = segment(s, previous_t, previous_sampled, previous_g, event_t);
                    if part.hit.found {
                        found = part.hit;
                        break;
                    }
                    sampled = part.sampled;
                    g = part.gb;
                }
                has_previous = true;
                previous_t = event_t;
                previous_sampled = sampled;
                previous_g = g;
            }
            if at_end {
                break;
            }
        }
        if found.found || window.w1 >= t_max || event_t >= T_INFINITY {
            return found;
        }
        w0 = window.w1;
    }
    return Hit(false, 0.0);
}

fn closest_hit(ray: Ray, t_min: f32, t_max: f32, starts_inside: bool) -> Hit {
    return sweep_hit(ray, t_min, t_max, starts_inside, true);
}

fn any_hit(ray: Ray, t_min: f32, t_max: f32) -> bool {
    return sweep_hit(ray, t_min, t_max, false, false).found;
}

struct FieldSample {
    value: f32,
    gradient: vec3<f32>,
    color: vec3<f32>,
}

// field_sample at p over the balls whose supports hold it (surface_sample in trace.rs: every
// leaf whose box holds p, Bvh::for_each_ball_at).
fn surface_sample(p: vec3<f32>) -> FieldSample {
    var acc = FieldSample(0.0, vec3<f32>(0.0), vec3<f32>(0.0));
    var weight = 0.0;
    var stack: array<u32, STACK_SIZE>;
    var size = 0u;
    if node_count > 0u {
        stack[0] = 0u;
        size = 1u;
    }
    loop {
        loop_iterations += 1u;
        if size == 0u {
            break;
        }
        size -= 1u;
        let index = stack[size];
        let node = nodes[index];
        let bounds = node_box(index, node);
        if any(p < bounds.lower) || any(p > bounds.upper) {
            continue;
        }
        if node.count != 0u {
            for (var k = 0u; k < node.count; k += 1u) {
                loop_iterations += 1u;
                let index = node.first + k;
                let ball = balls[index];
                let offset = p - ball_center(index, ball);
                // q and ∇q: 2·offset/R² for a sphere, 2·MᵀM·offset through a map.
                var q = 0.0;
                var q_gradient = offset;
                var factor = 1.0;
                if params.ellipsoids != 0u {
                    let u = to_unit(index, offset);
                    q = dot(u, u);
                    q_gradient = from_unit_gradient(index, u);
                } else {
                    let inv_r2 = 1.0 / (ball.support_radius * ball.support_radius);
                    q = dot(offset, offset) * inv_r2;
                    factor = 2.0 * inv_r2;
                }
                if q < 1.0 {
                    let ks = value_and_slope(params.kernel, q);
                    let contribution = ball.strength * ks.x;
                    acc.value += contribution;
                    acc.gradient += q_gradient * (ball.strength * ks.y * factor);
                    if contribution > 0.0 {
                        acc.color += ball.color * contribution;
                        weight += contribution;
                    }
                }
            }
        } else {
            if size + 2u > STACK_SIZE {
                report_overflow(STATUS_TRAVERSAL_OVERFLOW);
                break;
            }
            stack[size] = index + 1u;
            stack[size + 1u] = node.first;
            size += 2u;
        }
    }
    if weight > 0.0 {
        acc.color = acc.color / weight;
    } else {
        acc.color = vec3<f32>(1.0);
    }
    return acc;
}
