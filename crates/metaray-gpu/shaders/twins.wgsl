// Test entry points: single functions of the sweep (trace.wgsl) run on given inputs, so that the
// tests compare each with its Rust twin in crates/metaray/src/trace.rs one by one
// (crates/metaray-gpu/tests/twins.rs). Appended to common.wgsl and trace.wgsl in tests only.

// One case: the balls `first .. first + count` of `twin_balls` made active, and the bracket
// [a, b] whose ends the sweep's field is evaluated at and refined between.
struct TwinCase {
    a: f32,
    b: f32,
    first: u32,
    count: u32,
    tolerance: f32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(1) @binding(0) var<storage, read> twin_cases: array<TwinCase>;
@group(1) @binding(1) var<storage, read> twin_balls: array<RayBall>;
// Per case: excess(a), excess(b), refine_root over [a, b], the loop iterations spent.
@group(1) @binding(2) var<storage, read_write> twin_out: array<vec4<f32>>;

// An empty sweep: no active or pending balls, no loop iterations counted.
fn clear_sweep() {
    active_len = 0u;
    active_overflow = false;
    pending_len = 0u;
    loop_iterations = 0u;
}

@compute @workgroup_size(64)
fn twin_excess_and_refine_root(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&twin_cases) {
        return;
    }
    let c = twin_cases[i];
    clear_sweep();
    tolerance = c.tolerance;
    for (var k = c.first; k < c.first + c.count; k += 1u) {
        activate(twin_balls[k], c.a, T_INFINITY);
    }
    let ga = excess(c.a);
    let gb = excess(c.b);
    let root = refine_root(c.a, ga, c.b, gb);
    twin_out[i] = vec4<f32>(ga, gb, root, f32(loop_iterations));
}

// Per case: the segment's bound from outside and from inside over [a, b], and whether the sweep
// may find a crossing there from each side (1 or 0).
@compute @workgroup_size(64)
fn twin_segment_bound(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&twin_cases) {
        return;
    }
    let c = twin_cases[i];
    clear_sweep();
    for (var k = c.first; k < c.first + c.count; k += 1u) {
        activate(twin_balls[k], c.a, T_INFINITY);
    }
    let outside = Sweep(false, c.a, c.b, true);
    let inside = Sweep(true, c.a, c.b, true);
    twin_out[i] = vec4<f32>(
        segment_bound(false, c.a, c.b),
        segment_bound(true, c.a, c.b),
        select(0.0, 1.0, segment_may_cross(outside, c.a, c.b)),
        select(0.0, 1.0, segment_may_cross(inside, c.a, c.b)),
    );
}

// Per case: the first eight events the sweep steps through from `a` over the balls `first ..
// first + count`, filed with their chords (holds_chord, file_chord, then next_event and
// advance_to: Window in trace.rs); infinity past the last. Two vec4s a case.
@compute @workgroup_size(64)
fn twin_sweep_events(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&twin_cases) {
        return;
    }
    let c = twin_cases[i];
    clear_sweep();
    window = Window(c.a, T_INFINITY, c.a);
    var event_t = T_INFINITY;
    for (var k = c.first; k < c.first + c.count; k += 1u) {
        let ball = twin_balls[k];
        let half_chord = sqrt(max(1.0 / ball.inv_r2 - ball.miss_sq, 0.0));
        let enter = ball.center_t - half_chord;
        let exit = ball.center_t + half_chord;
        if holds_chord(enter, exit) {
            event_t = file_chord(enter, exit, ball, event_t);
        }
    }
    var events = array<f32, 8>(T_INFINITY, T_INFINITY, T_INFINITY, T_INFINITY,
                               T_INFINITY, T_INFINITY, T_INFINITY, T_INFINITY);
    for (var e = 0u; e < 8u; e += 1u) {
        let t = next_event();
        if t >= T_INFINITY {
            break;
        }
        events[e] = t;
        advance_to(t);
    }
    twin_out[2u * i] = vec4<f32>(events[0], events[1], events[2], events[3]);
    twin_out[2u * i + 1u] = vec4<f32>(events[4], events[5], events[6], events[7]);
}
