//! Ray–metaball intersection on the BVH: the paper's candidate search, made robust.
//!
//! Per leaf, the field computed from the leaf's list is exact only inside the union of its own
//! balls' supports, so the search runs only there: the ray's intervals inside each own support
//! are merged into *trusted runs*, and in each run the field is sampled at the run's ends and at
//! the projections of the own balls' centers (where each ball's contribution peaks along the ray).
//! The first pair of consecutive samples that goes from outside to inside (or, for a ray that
//! starts inside, from inside to outside) brackets a root, which a bracketing secant refines.
//! Leaves overlap, so traversal keeps the nearest root found and visits only nodes entered
//! before it.

use crate::bvh::{Bvh, BvhNode, MAX_DEPTH, MAX_LEAF_SIZE};
use crate::geometry::Ray;
use crate::kernel::Kernel;
use crate::model::{brute_force_field, field_sample, Ball, FieldSample};
use glam::Vec3;

/// Most secant steps per root; Illinois converges well before on smooth kernels.
pub const MAX_SECANT_STEPS: usize = 24;

/// Root tolerance as a fraction of the scene's diagonal.
pub const RELATIVE_TOLERANCE: f32 = 1e-6;

/// A ray's crossing of the surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray direction.
    pub t: f32,
    /// Index of the leaf that found it; its list gives the exact field around the hit.
    pub leaf: u32,
}

/// The field at `p` from one leaf's own balls and duplicates (exact inside its own supports).
#[inline]
pub fn leaf_field(bvh: &Bvh, leaf: &BvhNode, p: Vec3) -> f32 {
    let kernel = bvh.kernel;
    let mut sum = 0.0;
    for &i in bvh.all_refs(leaf) {
        let ball = &bvh.balls[i as usize];
        let q = (p - ball.center()).length_squared() / (ball.support_radius * ball.support_radius);
        if q < 1.0 {
            sum += ball.strength * kernel.value(q);
        }
    }
    sum
}

/// Value, gradient and blended color at a hit, from the leaf that found it.
pub fn surface_sample(bvh: &Bvh, hit: &Hit, p: Vec3) -> FieldSample {
    let leaf = &bvh.nodes[hit.leaf as usize];
    field_sample(&bvh.balls, bvh.all_refs(leaf), bvh.kernel, p)
}

/// True when `p` is inside the surface (field above the threshold), using the leaf that owns it.
pub fn is_inside(bvh: &Bvh, p: Vec3) -> bool {
    bvh.leaves_owning_point(p)
        .first()
        .is_some_and(|&leaf| leaf_field(bvh, &bvh.nodes[leaf as usize], p) > bvh.threshold)
}

/// The nearest crossing of the surface along `ray` in `(t_min, t_max)`.
///
/// `starts_inside` says on which side the ray starts (a refracted ray, or a camera inside a
/// blob): the crossing searched for is then the exit.
pub fn closest_hit(bvh: &Bvh, ray: &Ray, t_min: f32, t_max: f32, starts_inside: bool) -> Option<Hit> {
    let mut best: Option<Hit> = None;
    let mut best_t = t_max;
    traverse(bvh, ray, t_min, &mut best_t, |node_index, node, t_limit| {
        if let Some(t) = intersect_leaf(bvh, node, ray, t_min, t_limit, starts_inside) {
            best = Some(Hit { t, leaf: node_index });
            return Visit::Shrink(t);
        }
        Visit::Continue
    });
    best
}

/// True when the ray (starting outside) enters the surface anywhere in `(t_min, t_max)`: the
/// shadow-ray query, which stops at the first hit in any leaf.
pub fn any_hit(bvh: &Bvh, ray: &Ray, t_min: f32, t_max: f32) -> bool {
    let mut hit = false;
    let mut limit = t_max;
    traverse(bvh, ray, t_min, &mut limit, |_, node, t_limit| {
        if intersect_leaf(bvh, node, ray, t_min, t_limit, false).is_some() {
            hit = true;
            return Visit::Stop;
        }
        Visit::Continue
    });
    hit
}

/// What a leaf visit tells the traversal.
enum Visit {
    Continue,
    /// A hit at this distance: skip everything entered beyond it.
    Shrink(f32),
    Stop,
}

/// Front-to-back stack traversal over the nodes whose boxes the ray enters before `*t_max`.
#[inline]
fn traverse(
    bvh: &Bvh,
    ray: &Ray,
    t_min: f32,
    t_max: &mut f32,
    mut visit_leaf: impl FnMut(u32, &BvhNode, f32) -> Visit,
) {
    let Some(root) = bvh.nodes.first() else { return };
    let Some((root_entry, _)) = root.bounds().ray_interval(ray, t_min, *t_max) else { return };
    // Depth-first with the far child pushed first: at most one entry per level, and the builder
    // bounds the depth by MAX_DEPTH, so this stack cannot overflow.
    let mut stack = [(0u32, 0.0f32); MAX_DEPTH + 1];
    stack[0] = (0, root_entry);
    let mut size = 1;
    while size > 0 {
        size -= 1;
        let (index, entry) = stack[size];
        if entry >= *t_max {
            continue;
        }
        let node = &bvh.nodes[index as usize];
        if node.is_leaf() {
            match visit_leaf(index, node, *t_max) {
                Visit::Continue => {}
                Visit::Shrink(t) => *t_max = t.min(*t_max),
                Visit::Stop => return,
            }
            continue;
        }
        let (left, right) = (index + 1, node.first);
        let left_hit = bvh.nodes[left as usize].bounds().ray_interval(ray, t_min, *t_max);
        let right_hit = bvh.nodes[right as usize].bounds().ray_interval(ray, t_min, *t_max);
        match (left_hit, right_hit) {
            (Some((l, _)), Some((r, _))) => {
                let (near, far) = if l <= r { ((left, l), (right, r)) } else { ((right, r), (left, l)) };
                stack[size] = far;
                stack[size + 1] = near;
                size += 2;
            }
            (Some((l, _)), None) => {
                stack[size] = (left, l);
                size += 1;
            }
            (None, Some((r, _))) => {
                stack[size] = (right, r);
                size += 1;
            }
            (None, None) => {}
        }
    }
}

/// One sample position of a leaf's search: where an own support starts or ends, or where an own
/// center projects onto the ray.
#[derive(Clone, Copy)]
struct Event {
    t: f32,
    /// +1 entering an own support, −1 leaving one, 0 a center projection.
    coverage_change: i32,
}

/// The leaf candidate search and bracketed secant: the nearest crossing in `(t_min, t_max)`
/// inside this leaf's own supports, in the direction given by `starts_inside`.
pub fn intersect_leaf(
    bvh: &Bvh,
    leaf: &BvhNode,
    ray: &Ray,
    t_min: f32,
    t_max: f32,
    starts_inside: bool,
) -> Option<f32> {
    let mut events = [Event { t: 0.0, coverage_change: 0 }; 3 * MAX_LEAF_SIZE];
    let mut count = 0;
    for &i in bvh.own_refs(leaf) {
        let ball = &bvh.balls[i as usize];
        let to_center = ball.center() - ray.origin;
        let projection = to_center.dot(ray.direction);
        let miss_sq = to_center.length_squared() - projection * projection;
        let r_sq = ball.support_radius * ball.support_radius;
        if miss_sq >= r_sq {
            continue;
        }
        let half_chord = (r_sq - miss_sq).sqrt();
        let enter = (projection - half_chord).max(t_min);
        let exit = (projection + half_chord).min(t_max);
        if enter >= exit {
            continue;
        }
        events[count] = Event { t: enter, coverage_change: 1 };
        events[count + 1] = Event { t: projection.clamp(enter, exit), coverage_change: 0 };
        events[count + 2] = Event { t: exit, coverage_change: -1 };
        count += 3;
    }
    if count == 0 {
        return None;
    }
    let events = &mut events[..count];
    // Insertion sort: at most 48 nearly sorted entries. At equal t, entries come before exits so
    // that touching supports form one run.
    for i in 1..events.len() {
        let mut j = i;
        while j > 0 && {
            let (a, b) = (events[j - 1], events[j]);
            a.t > b.t || (a.t == b.t && a.coverage_change < b.coverage_change)
        } {
            events.swap(j - 1, j);
            j -= 1;
        }
    }

    let threshold = bvh.threshold;
    let excess = |t: f32| leaf_field(bvh, leaf, ray.at(t)) - threshold;
    let tolerance = bvh.scene_scale() * RELATIVE_TOLERANCE;
    // `previous` is the last sample of the current trusted run: (t, field − T).
    let mut previous: Option<(f32, f32)> = None;
    let mut coverage = 0;
    for event in events.iter() {
        if event.t > t_max {
            break;
        }
        if coverage == 0 {
            previous = None;
        }
        let g = match previous {
            Some((t, g)) if t == event.t => g,
            _ => excess(event.t),
        };
        if let Some((t_prev, g_prev)) = previous {
            let crosses = if starts_inside { g_prev > 0.0 && g <= 0.0 } else { g_prev <= 0.0 && g > 0.0 };
            if crosses {
                let t = refine_root(excess, t_prev, g_prev, event.t, g, tolerance);
                return (t > t_min && t < t_max).then_some(t);
            }
        }
        previous = Some((event.t, g));
        coverage += event.coverage_change;
    }
    None
}

/// Illinois regula falsi on `g` over a bracket with `g(a)` and `g(b)` of opposite signs: a secant
/// that keeps the root bracketed and halves the stale end's value so it converges superlinearly.
pub fn refine_root(g: impl Fn(f32) -> f32, a: f32, ga: f32, b: f32, gb: f32, tolerance: f32) -> f32 {
    let (mut a, mut ga, mut b, mut gb) = (a, ga, b, gb);
    for _ in 0..MAX_SECANT_STEPS {
        if (b - a).abs() <= tolerance {
            break;
        }
        let denominator = gb - ga;
        let mut c = if denominator != 0.0 { (a * gb - b * ga) / denominator } else { 0.5 * (a + b) };
        let (lo, hi) = if a < b { (a, b) } else { (b, a) };
        if !(c > lo && c < hi) {
            c = 0.5 * (a + b);
        }
        let gc = g(c);
        if gc == 0.0 {
            return c;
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
    0.5 * (a + b)
}

/// Slow, obvious twin of [`closest_hit`] for tests: the brute-force field over all balls sampled
/// at uniform steps of `step`, then bisection. Returns the first crossing in either direction.
pub fn reference_closest_hit(
    balls: &[Ball],
    kernel: Kernel,
    threshold: f32,
    ray: &Ray,
    t_min: f32,
    t_max: f32,
    step: f32,
) -> Option<f32> {
    let g = |t: f32| brute_force_field(balls, kernel, ray.at(t)) - threshold;
    let mut t0 = t_min;
    let mut g0 = g(t0);
    while t0 < t_max {
        let t1 = (t0 + step).min(t_max);
        let g1 = g(t1);
        if (g0 > 0.0) != (g1 > 0.0) {
            let (mut lo, mut hi) = (t0, t1);
            for _ in 0..48 {
                let mid = 0.5 * (lo + hi);
                if (g(mid) > 0.0) == (g0 > 0.0) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            return Some(0.5 * (lo + hi));
        }
        t0 = t1;
        g0 = g1;
    }
    None
}
