//! Ray–metaball intersection on the BVH: the paper's candidate search, made robust.
//!
//! Per leaf, the field computed from the leaf's list is exact only inside the union of its own
//! balls' supports, so the search runs only there: the ray's intervals inside each own support
//! are merged into *trusted runs*, and in each run the field is sampled at the run's ends and at
//! the projections of the own balls' centers (where each ball's contribution peaks along the ray).
//! The first pair of consecutive samples that goes from outside to inside (or, for a ray that
//! starts inside, from inside to outside) brackets a root, which a bracketing secant (Illinois)
//! refines. Where two consecutive samples lie on the starting side, the paper's method would
//! move on and miss a surface that dips in between (grazing rays, balls carved by negative ones);
//! here a conservative bound on the field over the segment decides whether a short bisection
//! must look (see [`GAP_DEPTH`]). Leaves overlap, so traversal keeps the nearest root found and
//! visits only nodes entered before it.
//!
//! Along one ray every ball is a 1-D function of `t` ([`RayBall`]), computed once per leaf for
//! the balls whose support the ray crosses in the leaf's trusted span. The duplicates are read
//! by blocks of eight: a block whose mask union misses the own balls the ray meets, or whose box
//! the ray misses in the span, is skipped unread, and the others are tested four lanes at a
//! time. Before any sample, one bound over the whole span rules most leaves out; samples and
//! bounds then sum the ray balls four lanes at a time (structure of arrays), in the order the WGSL
//! twin uses.

use crate::bvh::{Bvh, BvhNode, BLOCK_SIZE, MAX_DEPTH, MAX_LEAF_SIZE};
use crate::geometry::Ray;
use crate::kernel::Kernel;
use crate::model::{brute_force_field, field_sample, Ball, FieldSample};
use glam::Vec3;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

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

/// What the tracer did, counted while [`start_counting`] is in effect (process-wide: one frame
/// at a time).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TraceCounts {
    /// Leaves whose box a ray entered and that the traversal visited.
    pub leaf_visits: u64,
    /// (ray, ball) pairs where the ray crosses the ball's support before its accepted hit (or
    /// its end): the input any exact method must read at least once.
    pub ray_ball_pairs: u64,
}

static COUNTING: AtomicBool = AtomicBool::new(false);
static LEAF_VISITS: AtomicU64 = AtomicU64::new(0);
static RAY_BALL_PAIRS: AtomicU64 = AtomicU64::new(0);

/// Starts counting [`TraceCounts`] from zero. Counting costs an extra traversal per ray.
pub fn start_counting() {
    LEAF_VISITS.store(0, Ordering::Relaxed);
    RAY_BALL_PAIRS.store(0, Ordering::Relaxed);
    COUNTING.store(true, Ordering::Relaxed);
}

/// Stops counting and returns the counts since [`start_counting`].
pub fn stop_counting() -> TraceCounts {
    COUNTING.store(false, Ordering::Relaxed);
    TraceCounts {
        leaf_visits: LEAF_VISITS.load(Ordering::Relaxed),
        ray_ball_pairs: RAY_BALL_PAIRS.load(Ordering::Relaxed),
    }
}

/// Adds one ray's counts when counting is on.
#[inline]
fn count_ray(bvh: &Bvh, ray: &Ray, t_min: f32, t_end: f32, leaf_visits: u64) {
    if COUNTING.load(Ordering::Relaxed) {
        LEAF_VISITS.fetch_add(leaf_visits, Ordering::Relaxed);
        RAY_BALL_PAIRS.fetch_add(ray_ball_pairs(bvh, ray, t_min, t_end), Ordering::Relaxed);
    }
}

/// The balls whose support `ray` crosses inside `(t_min, t_end)`, each counted once (through
/// the leaf that owns it).
pub fn ray_ball_pairs(bvh: &Bvh, ray: &Ray, t_min: f32, t_end: f32) -> u64 {
    let mut pairs = 0;
    let mut limit = t_end;
    traverse(bvh, ray, t_min, &mut limit, |_, leaf, _| {
        pairs += bvh
            .own_refs(leaf)
            .iter()
            .filter(|&&i| support_chord(&bvh.balls[i as usize], ray, t_min, t_end).is_some())
            .count() as u64;
        Visit::Continue
    });
    pairs
}

/// Slow twin of [`ray_ball_pairs`] for tests: every ball, no tree.
pub fn reference_ray_ball_pairs(balls: &[Ball], ray: &Ray, t_min: f32, t_end: f32) -> u64 {
    balls
        .iter()
        .filter(|b| support_chord(b, ray, t_min, t_end).is_some())
        .count() as u64
}

/// The nearest crossing of the surface along `ray` in `(t_min, t_max)`.
///
/// `starts_inside` says on which side the ray starts (a refracted ray, or a camera inside a
/// blob): the crossing searched for is then the exit.
pub fn closest_hit(
    bvh: &Bvh,
    ray: &Ray,
    t_min: f32,
    t_max: f32,
    starts_inside: bool,
) -> Option<Hit> {
    let mut best: Option<Hit> = None;
    let mut best_t = t_max;
    let mut visits = 0;
    traverse(bvh, ray, t_min, &mut best_t, |node_index, node, t_limit| {
        visits += 1;
        if let Some(t) = intersect_leaf(bvh, node, ray, t_min, t_limit, starts_inside, Refine::Yes)
        {
            best = Some(Hit {
                t,
                leaf: node_index,
            });
            return Visit::Shrink(t);
        }
        Visit::Continue
    });
    count_ray(bvh, ray, t_min, best_t, visits);
    best
}

/// True when the ray (starting outside) enters the surface anywhere in `(t_min, t_max)`: the
/// shadow-ray query, which stops at the first hit in any leaf.
pub fn any_hit(bvh: &Bvh, ray: &Ray, t_min: f32, t_max: f32) -> bool {
    let mut hit = false;
    let mut limit = t_max;
    let mut visits = 0;
    let mut proven_at = t_max;
    traverse(bvh, ray, t_min, &mut limit, |_, node, t_limit| {
        visits += 1;
        if let Some(t) = intersect_leaf(bvh, node, ray, t_min, t_limit, false, Refine::No) {
            hit = true;
            proven_at = t;
            return Visit::Stop;
        }
        Visit::Continue
    });
    count_ray(bvh, ray, t_min, proven_at, visits);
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
    let Some(root) = bvh.nodes.first() else {
        return;
    };
    let Some((root_entry, _)) = root.bounds().ray_interval(ray, t_min, *t_max) else {
        return;
    };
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
        let left_hit = bvh.nodes[left as usize]
            .bounds()
            .ray_interval(ray, t_min, *t_max);
        let right_hit = bvh.nodes[right as usize]
            .bounds()
            .ray_interval(ray, t_min, *t_max);
        match (left_hit, right_hit) {
            (Some((l, _)), Some((r, _))) => {
                let (near, far) = if l <= r {
                    ((left, l), (right, r))
                } else {
                    ((right, r), (left, l))
                };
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

/// A ball as seen along one ray: its contribution at `t` is
/// `strength · K(((t − center_t)² + miss_sq) · inv_r2)`, a 1-D function, so the many field
/// evaluations of a leaf search cost a few flops per ball instead of a 3-D distance.
#[derive(Clone, Copy, Default)]
pub struct RayBall {
    /// Parameter of the center's projection onto the ray.
    pub center_t: f32,
    /// Squared distance from the center to the ray.
    pub miss_sq: f32,
    /// 1 / R².
    pub inv_r2: f32,
    /// Signed strength.
    pub strength: f32,
}

impl RayBall {
    /// The ball along `ray`, if its support meets the ray within `[t_min, t_max]`.
    #[inline]
    pub fn along(ball: &Ball, ray: &Ray, t_min: f32, t_max: f32) -> Option<RayBall> {
        let (center_t, miss_sq, half_chord) = chord(ball, ray)?;
        if center_t + half_chord < t_min || center_t - half_chord > t_max {
            return None;
        }
        let inv_r2 = 1.0 / (ball.support_radius * ball.support_radius);
        Some(RayBall {
            center_t,
            miss_sq,
            inv_r2,
            strength: ball.strength,
        })
    }
}

/// The ray's passage through a ball's support: `(center projection, squared miss distance,
/// half chord length)`, or `None` when it passes outside.
#[inline]
fn chord(ball: &Ball, ray: &Ray) -> Option<(f32, f32, f32)> {
    let to_center = glam::Vec3A::from_array(ball.center) - ray.origin_simd;
    let center_t = to_center.dot(ray.direction_simd);
    // The perpendicular vector, not |oc|² − t², keeps precision far from the origin.
    let miss_sq = (to_center - ray.direction_simd * center_t).length_squared();
    let r_sq = ball.support_radius * ball.support_radius;
    (miss_sq < r_sq).then(|| (center_t, miss_sq, (r_sq - miss_sq).sqrt()))
}

/// Where `ray` runs inside the support of `ball`, clipped to `[t_min, t_max]`:
/// `(enter, center projection, exit)`.
#[inline]
fn support_chord(ball: &Ball, ray: &Ray, t_min: f32, t_max: f32) -> Option<(f32, f32, f32)> {
    let (center_t, _, half_chord) = chord(ball, ray)?;
    let enter = (center_t - half_chord).max(t_min);
    let exit = (center_t + half_chord).min(t_max);
    (enter < exit).then_some((enter, center_t, exit))
}

/// The balls of one block as lanes (unused lanes have `radius_sq = 0`, which no ray crosses).
#[derive(Default)]
struct BlockLanes {
    x: [f32; BLOCK_SIZE],
    y: [f32; BLOCK_SIZE],
    z: [f32; BLOCK_SIZE],
    radius_sq: [f32; BLOCK_SIZE],
    strength: [f32; BLOCK_SIZE],
}

impl BlockLanes {
    /// The `count` balls referenced from `leaf_refs[start ..]`.
    #[inline]
    fn gather(bvh: &Bvh, start: usize, count: usize) -> BlockLanes {
        let mut lanes = BlockLanes::default();
        for (lane, &i) in bvh.leaf_refs[start..start + count].iter().enumerate() {
            let ball = &bvh.balls[i as usize];
            lanes.x[lane] = ball.center[0];
            lanes.y[lane] = ball.center[1];
            lanes.z[lane] = ball.center[2];
            lanes.radius_sq[lane] = ball.support_radius * ball.support_radius;
            lanes.strength[lane] = ball.strength;
        }
        lanes
    }
}

/// The ray's chords through the eight supports of one block, computed four lanes at a time.
struct BlockChords {
    /// Bit per lane: the ray crosses that support within the span.
    hits: u32,
    center_t: [f32; BLOCK_SIZE],
    miss_sq: [f32; BLOCK_SIZE],
}

/// [`RayBall::along`] for the eight balls of a block at once, on the block's lanes.
#[inline]
fn block_chords(lanes: &BlockLanes, ray: &Ray, t_min: f32, t_max: f32) -> BlockChords {
    use glam::Vec4;
    let mut out = BlockChords {
        hits: 0,
        center_t: [0.0; BLOCK_SIZE],
        miss_sq: [0.0; BLOCK_SIZE],
    };
    let (o, d) = (ray.origin, ray.direction);
    for half in 0..BLOCK_SIZE / 4 {
        let at = |a: &[f32; BLOCK_SIZE]| Vec4::from_slice(&a[4 * half..4 * half + 4]);
        let tx = at(&lanes.x) - Vec4::splat(o.x);
        let ty = at(&lanes.y) - Vec4::splat(o.y);
        let tz = at(&lanes.z) - Vec4::splat(o.z);
        let center_t = tx * d.x + ty * d.y + tz * d.z;
        // The perpendicular vector, as in `chord`, keeps precision far from the origin.
        let (px, py, pz) = (
            tx - center_t * d.x,
            ty - center_t * d.y,
            tz - center_t * d.z,
        );
        let miss_sq = px * px + py * py + pz * pz;
        let radius_sq = at(&lanes.radius_sq);
        let half_chord = Vec4::from_array(
            (radius_sq - miss_sq)
                .max(Vec4::ZERO)
                .to_array()
                .map(f32::sqrt),
        );
        let crossed = miss_sq.cmplt(radius_sq)
            & (center_t + half_chord).cmpge(Vec4::splat(t_min))
            & (center_t - half_chord).cmple(Vec4::splat(t_max));
        out.hits |= crossed.bitmask() << (4 * half);
        center_t.write_to_slice(&mut out.center_t[4 * half..4 * half + 4]);
        miss_sq.write_to_slice(&mut out.miss_sq[4 * half..4 * half + 4]);
    }
    out
}

/// Most balls of a leaf kept per ray on the stack; longer lists (very dense scenes) spill to the
/// heap.
pub const RAY_BALLS_INLINE: usize = 96;

/// One sample position of a leaf's search: where an own support starts or ends, or where an own
/// center projects onto the ray.
#[derive(Clone, Copy)]
struct Event {
    t: f32,
    /// +1 entering an own support, −1 leaving one, 0 a center projection.
    coverage_change: i32,
}

/// The leaf's field along the ray at `t` from its ray-local balls, one ball after another: the
/// slow twin of the four-lane sums the leaf search uses (compared in the tests below).
pub fn ray_field(kernel: Kernel, balls: &[RayBall], t: f32) -> f32 {
    let mut sum = 0.0;
    for b in balls {
        let dt = t - b.center_t;
        let q = (dt * dt + b.miss_sq) * b.inv_r2;
        if q < 1.0 {
            sum += b.strength * kernel.value(q);
        }
    }
    sum
}

/// Whether a leaf search refines the root it brackets (closest hit) or stops at the bracket (any
/// hit, where the position does not matter).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Refine {
    /// Run the secant to the tolerance and return the root.
    Yes,
    /// Return the far end of the first bracket.
    No,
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
    refine: Refine,
) -> Option<f32> {
    let own_count = leaf.own_count();
    let refs = bvh.all_refs(leaf);
    // Own balls first: most leaves a ray's box test lets through are missed by every own
    // support, and then the (many more) duplicates need not be looked at.
    let mut events = [Event {
        t: 0.0,
        coverage_change: 0,
    }; 3 * MAX_LEAF_SIZE];
    let mut count = 0;
    let mut hit_own = 0u16;
    for (k, &i) in refs[..own_count].iter().enumerate() {
        if let Some((enter, center_t, exit)) =
            support_chord(&bvh.balls[i as usize], ray, t_min, t_max)
        {
            hit_own |= 1 << k;
            events[count] = Event {
                t: enter,
                coverage_change: 1,
            };
            events[count + 1] = Event {
                t: center_t.clamp(enter, exit),
                coverage_change: 0,
            };
            events[count + 2] = Event {
                t: exit,
                coverage_change: -1,
            };
            count += 3;
        }
    }
    if count == 0 {
        return None;
    }
    // Only balls whose support the ray crosses inside the leaf's trusted span contribute there,
    // and those overlap an own ball the ray meets: the masks and the blocks' boxes skip the rest
    // unread.
    let (span_min, span_max) = events[..count]
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), e| {
            (lo.min(e.t), hi.max(e.t))
        });
    let mut inline = [RayBall::default(); RAY_BALLS_INLINE];
    let mut spilled: Vec<RayBall> = Vec::new();
    let mut kept = 0;
    let mut keep = |ray_ball: RayBall| {
        if kept < RAY_BALLS_INLINE {
            inline[kept] = ray_ball;
        } else {
            if spilled.is_empty() {
                spilled.extend_from_slice(&inline);
            }
            spilled.push(ray_ball);
        }
        kept += 1;
    };
    for (k, &i) in refs[..own_count].iter().enumerate() {
        if hit_own & (1 << k) != 0 {
            if let Some(ray_ball) = RayBall::along(&bvh.balls[i as usize], ray, span_min, span_max)
            {
                keep(ray_ball);
            }
        }
    }
    // Duplicates by block: a block none of whose balls overlaps an own ball the ray meets, or
    // whose box the ray misses in the span, is skipped without reading its balls.
    let dup_start = leaf.first as usize + own_count;
    let dup_end = dup_start + leaf.duplicate_count();
    let first_block = dup_start / BLOCK_SIZE;
    for (b, block) in bvh.duplicate_blocks(leaf).iter().enumerate() {
        if block.own_mask & u32::from(hit_own) == 0
            || block
                .bounds()
                .ray_interval(ray, span_min, span_max)
                .is_none()
        {
            continue;
        }
        let start = (first_block + b) * BLOCK_SIZE;
        let count = BLOCK_SIZE.min(dup_end - start);
        let lanes = BlockLanes::gather(bvh, start, count);
        let crossed = block_chords(&lanes, ray, span_min, span_max);
        for lane in 0..count {
            if crossed.hits & (1 << lane) == 0 || bvh.leaf_masks[start + lane] & hit_own == 0 {
                continue;
            }
            keep(RayBall {
                center_t: crossed.center_t[lane],
                miss_sq: crossed.miss_sq[lane],
                inv_r2: 1.0 / lanes.radius_sq[lane],
                strength: lanes.strength[lane],
            });
        }
    }
    let ray_balls: &[RayBall] = if spilled.is_empty() {
        &inline[..kept]
    } else {
        &spilled
    };
    LANES.with_borrow_mut(|lanes| {
        lanes.fill(ray_balls);
        let search = LeafSearch {
            kernel: bvh.kernel,
            threshold: bvh.threshold,
            lanes,
            starts_inside,
            tolerance: bvh.scene_scale() * RELATIVE_TOLERANCE,
        };
        search_leaf(
            &search,
            &mut events[..count],
            span_min,
            span_max,
            t_min,
            t_max,
            refine,
        )
    })
}

/// The search of [`intersect_leaf`] once its ray balls are in lanes: the whole-span bound, then
/// the events in ray order.
fn search_leaf(
    search: &LeafSearch,
    events: &mut [Event],
    span_min: f32,
    span_max: f32,
    t_min: f32,
    t_max: f32,
    refine: Refine,
) -> Option<f32> {
    // Most leaves a ray reaches hold no crossing for it (rays leaving the surface, leaves behind
    // the hit): one bound over the whole trusted span proves that for a third of them in dense
    // data, before any sample is taken.
    if !search.segment_may_cross(span_min, span_max.min(t_max)) {
        return None;
    }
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
            _ => search.excess(event.t),
        };
        if let Some((t_prev, g_prev)) = previous {
            let bracket = if search.crosses(g_prev, g) {
                Some((t_prev, g_prev, event.t, g))
            } else if search.on_start_side(g_prev) && search.on_start_side(g) {
                // Both samples on the starting side: the surface may still dip in between
                // (grazing rays, negative balls). Bisect wherever a bound says it can.
                search.hidden_bracket((t_prev, g_prev), (event.t, g), GAP_DEPTH)
            } else {
                None
            };
            if let Some((a, ga, b, gb)) = bracket {
                if refine == Refine::No {
                    // A bracket inside [t_min, t_max] proves a crossing: enough for a shadow ray.
                    return Some(b);
                }
                let t = refine_root(|t| search.excess(t), a, ga, b, gb, search.tolerance);
                return (t > t_min && t < t_max).then_some(t);
            }
        }
        previous = Some((event.t, g));
        coverage += event.coverage_change;
    }
    None
}

/// Bisection levels spent looking for a crossing between two samples on the same side.
pub const GAP_DEPTH: u32 = 3;

thread_local! {
    /// Per-thread lanes of the current leaf search (reused: no allocation per leaf).
    static LANES: std::cell::RefCell<RayBallLanes> = std::cell::RefCell::new(RayBallLanes::default());
}

/// A leaf search's ray balls as four-wide lanes (structure of arrays, padded with zero-strength
/// balls), so that each sample and each bound sums four balls per step. Lane k sums the balls
/// at positions k, k + 4, …; the four partial sums are added at the end.
#[derive(Default)]
struct RayBallLanes {
    center_t: Vec<glam::Vec4>,
    miss_sq: Vec<glam::Vec4>,
    inv_r2: Vec<glam::Vec4>,
    strength: Vec<glam::Vec4>,
}

impl RayBallLanes {
    fn fill(&mut self, balls: &[RayBall]) {
        use glam::Vec4;
        self.center_t.clear();
        self.miss_sq.clear();
        self.inv_r2.clear();
        self.strength.clear();
        for group in balls.chunks(4) {
            let lane = |f: fn(&RayBall) -> f32| {
                let mut v = [0.0; 4];
                for (slot, b) in v.iter_mut().zip(group) {
                    *slot = f(b);
                }
                Vec4::from_array(v)
            };
            self.center_t.push(lane(|b| b.center_t));
            self.miss_sq.push(lane(|b| b.miss_sq));
            self.inv_r2.push(lane(|b| b.inv_r2));
            self.strength.push(lane(|b| b.strength));
        }
    }

    /// The field at `t` ([`ray_field`], four balls at a time).
    #[inline]
    fn field(&self, kernel: Kernel, t: f32) -> f32 {
        match kernel {
            Kernel::Povray => self.field_with(t, kernel_lanes::povray),
            Kernel::Wyvill => self.field_with(t, kernel_lanes::wyvill),
            Kernel::Wendland => self.field_with(t, kernel_lanes::wendland),
            Kernel::Cubic => self.field_with(t, kernel_lanes::cubic),
        }
    }

    #[inline(always)]
    fn field_with(&self, t: f32, k: impl Fn(glam::Vec4) -> glam::Vec4) -> f32 {
        use glam::Vec4;
        let t = Vec4::splat(t);
        let mut sum = Vec4::ZERO;
        for i in 0..self.center_t.len() {
            let dt = t - self.center_t[i];
            let q = (dt * dt + self.miss_sq[i]) * self.inv_r2[i];
            sum += self.strength[i] * kernel_lanes::inside(q, k(q));
        }
        sum.element_sum()
    }

    /// The bound of [`LeafSearch::segment_may_cross`] on `[a, b]`: each ball at its nearest
    /// point of the segment when it pushes the field towards the crossing searched for, at its
    /// farthest otherwise.
    #[inline]
    fn bound(&self, kernel: Kernel, a: f32, b: f32, starts_inside: bool) -> f32 {
        match kernel {
            Kernel::Povray => self.bound_with(a, b, starts_inside, kernel_lanes::povray),
            Kernel::Wyvill => self.bound_with(a, b, starts_inside, kernel_lanes::wyvill),
            Kernel::Wendland => self.bound_with(a, b, starts_inside, kernel_lanes::wendland),
            Kernel::Cubic => self.bound_with(a, b, starts_inside, kernel_lanes::cubic),
        }
    }

    #[inline(always)]
    fn bound_with(
        &self,
        a: f32,
        b: f32,
        starts_inside: bool,
        k: impl Fn(glam::Vec4) -> glam::Vec4,
    ) -> f32 {
        use glam::{BVec4A, Vec4};
        let (va, vb) = (Vec4::splat(a), Vec4::splat(b));
        let inside = BVec4A::splat(starts_inside);
        let mut bound = Vec4::ZERO;
        for i in 0..self.center_t.len() {
            let c = self.center_t[i];
            let towards_max = self.strength[i].cmpgt(Vec4::ZERO) ^ inside;
            let nearest = c.max(va).min(vb) - c;
            let farthest = (va - c).abs().max((vb - c).abs());
            let dt = Vec4::select(towards_max, nearest, farthest);
            let q = (dt * dt + self.miss_sq[i]) * self.inv_r2[i];
            bound += self.strength[i] * kernel_lanes::inside(q, k(q));
        }
        bound.element_sum()
    }
}

/// The kernels of [`Kernel::value_and_slope`] on four lanes, written with the same operations in
/// the same order.
mod kernel_lanes {
    use glam::Vec4;

    /// `value` where `q < 1`, else 0.
    #[inline(always)]
    pub fn inside(q: Vec4, value: Vec4) -> Vec4 {
        Vec4::select(q.cmplt(Vec4::ONE), value, Vec4::ZERO)
    }

    fn sqrt(v: Vec4) -> Vec4 {
        Vec4::from_array(v.max(Vec4::ZERO).to_array().map(f32::sqrt))
    }

    #[inline(always)]
    pub fn povray(q: Vec4) -> Vec4 {
        let u = Vec4::ONE - q;
        u * u
    }

    #[inline(always)]
    pub fn wyvill(q: Vec4) -> Vec4 {
        Vec4::ONE
            + q * (Vec4::splat(-22.0 / 9.0)
                + q * (Vec4::splat(17.0 / 9.0) - q * Vec4::splat(4.0 / 9.0)))
    }

    #[inline(always)]
    pub fn wendland(q: Vec4) -> Vec4 {
        let x = sqrt(q);
        let u = Vec4::ONE - x;
        let u3 = u * u * u;
        u3 * u * (Vec4::splat(4.0) * x + Vec4::ONE)
    }

    #[inline(always)]
    pub fn cubic(q: Vec4) -> Vec4 {
        let x = sqrt(q);
        let near = Vec4::ONE - Vec4::splat(6.0) * q + Vec4::splat(6.0) * q * x;
        let u = Vec4::ONE - x;
        let far = Vec4::splat(2.0) * u * u * u;
        Vec4::select(x.cmplt(Vec4::splat(0.5)), near, far)
    }
}

/// One leaf's search along one ray.
struct LeafSearch<'a> {
    kernel: Kernel,
    threshold: f32,
    lanes: &'a RayBallLanes,
    starts_inside: bool,
    tolerance: f32,
}

impl LeafSearch<'_> {
    /// Field minus threshold at `t`: positive inside.
    #[inline]
    fn excess(&self, t: f32) -> f32 {
        self.lanes.field(self.kernel, t) - self.threshold
    }

    #[inline]
    fn on_start_side(&self, g: f32) -> bool {
        (g > 0.0) == self.starts_inside
    }

    /// A crossing from the starting side to the other between two samples.
    #[inline]
    fn crosses(&self, ga: f32, gb: f32) -> bool {
        self.on_start_side(ga) && !self.on_start_side(gb)
    }

    /// Conservative test: can the field cross the threshold, in the direction searched for,
    /// anywhere on `[a, b]`? For an entry it bounds the field from above (each positive ball at
    /// its nearest point of the segment, each negative one at its farthest, since every kernel
    /// decreases with distance); for an exit, from below.
    fn segment_may_cross(&self, a: f32, b: f32) -> bool {
        let bound = self.lanes.bound(self.kernel, a, b, self.starts_inside);
        if self.starts_inside {
            bound <= self.threshold
        } else {
            bound > self.threshold
        }
    }

    /// Bisects `[a, b]`, whose ends are both on the starting side, where [`Self::segment_may_cross`]
    /// allows a crossing; returns the first bracket found, in ray order.
    fn hidden_bracket(
        &self,
        (a, ga): (f32, f32),
        (b, gb): (f32, f32),
        depth: u32,
    ) -> Option<(f32, f32, f32, f32)> {
        if depth == 0 || b - a <= self.tolerance || !self.segment_may_cross(a, b) {
            return None;
        }
        let m = 0.5 * (a + b);
        let gm = self.excess(m);
        if !self.on_start_side(gm) {
            return Some((a, ga, m, gm));
        }
        self.hidden_bracket((a, ga), (m, gm), depth - 1)
            .or_else(|| self.hidden_bracket((m, gm), (b, gb), depth - 1))
    }
}

/// Illinois regula falsi on `g` over a bracket with `g(a)` and `g(b)` of opposite signs: a secant
/// that keeps the root bracketed and halves the stale end's value so it converges superlinearly.
pub fn refine_root(
    g: impl Fn(f32) -> f32,
    a: f32,
    ga: f32,
    b: f32,
    gb: f32,
    tolerance: f32,
) -> f32 {
    let (mut a, mut ga, mut b, mut gb) = (a, ga, b, gb);
    for _ in 0..MAX_SECANT_STEPS {
        if (b - a).abs() <= tolerance {
            break;
        }
        let denominator = gb - ga;
        let mut c = if denominator != 0.0 {
            (a * gb - b * ga) / denominator
        } else {
            0.5 * (a + b)
        };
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::SplitMix64;

    /// The four-lane field and bound equal the one-ball-at-a-time sums, up to the order of the
    /// additions.
    #[test]
    fn lanes_match_the_scalar_sums() {
        let mut rng = SplitMix64(3);
        for kernel in Kernel::ALL {
            for count in [0usize, 1, 3, 4, 7, 33] {
                let balls: Vec<RayBall> = (0..count)
                    .map(|_| RayBall {
                        center_t: rng.range(0.0, 4.0),
                        miss_sq: rng.range(0.0, 0.8),
                        inv_r2: 1.0 / rng.range(0.5, 1.5).powi(2),
                        strength: rng.range(-0.3, 1.0),
                    })
                    .collect();
                let mut lanes = RayBallLanes::default();
                lanes.fill(&balls);
                for _ in 0..50 {
                    let t = rng.range(-0.5, 4.5);
                    let scalar = ray_field(kernel, &balls, t);
                    let four = lanes.field(kernel, t);
                    assert!(
                        (scalar - four).abs() <= 1e-5,
                        "{kernel:?} {count}: {scalar} vs {four}"
                    );
                    let (a, b) = (t, t + rng.range(0.0, 1.0));
                    for starts_inside in [false, true] {
                        let scalar: f32 = balls
                            .iter()
                            .map(|ball| {
                                let towards_max = (ball.strength > 0.0) != starts_inside;
                                let dt = if towards_max {
                                    ball.center_t.clamp(a, b) - ball.center_t
                                } else {
                                    (a - ball.center_t).abs().max((b - ball.center_t).abs())
                                };
                                ball.strength * kernel.value((dt * dt + ball.miss_sq) * ball.inv_r2)
                            })
                            .sum();
                        let four = lanes.bound(kernel, a, b, starts_inside);
                        assert!(
                            (scalar - four).abs() <= 1e-5,
                            "{kernel:?} bound: {scalar} vs {four}"
                        );
                    }
                }
            }
        }
    }
}
