//! Ray–metaball intersection: a sweep over the balls along the ray, in the order it enters them.
//!
//! Along one ray every ball is a 1-D function of `t` ([`RayBall`]): its support is crossed on a
//! chord `[enter, exit]` and its contribution peaks where its center projects. The sweep keeps
//! the *active* balls (those whose chord holds the current position) and moves from event to
//! event — a ball entered, a center passed, a ball left. Between two events the active set is
//! fixed, so the field there is exactly the sum over it. A conservative bound over the segment
//! first decides whether the field can reach the threshold there; only where it can is the field
//! sampled at the segment's ends: two samples on opposite sides bracket a root, which a
//! bracketing secant (Illinois) refines; two samples on the starting side may still hide a dip
//! across the surface (grazing rays, balls carved by negative ones), which a short bisection
//! finds or rules out (see [`GAP_DEPTH`]). Outside every support the field is zero, below any
//! threshold.
//!
//! The balls come from the BVH in entry order: a best-first traversal opens the nodes by the
//! distance at which the ray enters their boxes, and before each sample it opens every node
//! entered before that sample, so every ball holding the sample is known (a ball's chord starts
//! no earlier than its leaf's box). The search stops at the first crossing, so a ray reads the
//! balls before its hit and the nodes around them, not whole leaves' neighbourhoods as the paper's
//! per-leaf duplicates make it do. The WGSL twin in `metaray-gpu` follows the same steps in fixed
//! arrays ([`SWEEP_NODES`], [`SWEEP_PENDING`]), where the CPU keeps heaps. The CPU also
//! gallops: one bound over a stretch of many events, whose length doubles while it proves the
//! field stays on the start side, so that a ray through N overlapping supports costs
//! O(N log N) rather than a bound per event. It walks a 4-wide tree derived from the flat one
//! ([`crate::bvh::wide`]) and keeps its active balls in blocks of four SIMD lanes.

use crate::bvh::wide::{shift_lanes, RayLanes, Slot, WideNode};
use crate::bvh::{Bvh, Motion};
use crate::geometry::Ray;
use crate::kernel::Kernel;
use crate::model::{field_sample, field_sample_with, Ball, Ellipsoid, FieldSample};
use glam::Vec3;

mod active;
mod counts;
mod events;
mod lanes;
mod proven_runs;
mod queue;
mod reference;

use crate::counts::{add_counts, counting_pairs, TraceCounts};
use active::{ActiveSet, Cubic, KernelLanes, Povray, Wendland, Wyvill};
pub use counts::{ray_ball_pairs, reference_ray_ball_pairs};
pub use events::sweep_events;
use lanes::Lanes4;
use proven_runs::exit_between_proven_runs;
use queue::Queue;
pub use reference::{ray_field, reference_closest_hit};

/// Most secant steps per root; Illinois converges well before on smooth kernels.
pub const MAX_SECANT_STEPS: usize = 24;

/// Root tolerance as a fraction of the scene's diagonal.
pub const RELATIVE_TOLERANCE: f32 = 1e-6;

/// A ray's crossing of the surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray direction.
    pub t: f32,
}

/// Value, gradient and blended color at `p`, from the balls whose supports hold it (found in the
/// tree: every leaf whose box holds `p`).
pub fn surface_sample(bvh: &Bvh, p: Vec3) -> FieldSample {
    surface_sample_at(bvh, p, 0.0)
}

/// [`surface_sample`] with the balls where they are at shutter time `time` (a hit's ray's
/// [`Ray::time`]).
pub fn surface_sample_at(bvh: &Bvh, p: Vec3, time: f32) -> FieldSample {
    POINT_BALLS.with_borrow_mut(|found| {
        found.clear();
        bvh.for_each_ball_at_time(p, time, |i| found.push(i));
        match &bvh.motion {
            None => field_sample(&bvh.balls, &bvh.shapes, found.iter(), bvh.kernel, p),
            Some(_) => {
                field_sample_with(&bvh.balls, &bvh.shapes, found.iter(), bvh.kernel, p, |i| {
                    bvh.center_at(i, time)
                })
            }
        }
    })
}

thread_local! {
    static POINT_BALLS: std::cell::RefCell<Vec<u32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// True when `p` is inside the surface (field above the threshold).
pub fn is_inside(bvh: &Bvh, p: Vec3) -> bool {
    surface_sample(bvh, p).value > bvh.threshold
}

/// [`is_inside`] at shutter time `time`.
pub fn is_inside_at(bvh: &Bvh, p: Vec3, time: f32) -> bool {
    surface_sample_at(bvh, p, time).value > bvh.threshold
}

/// The nearest crossing of the surface along `ray` in `(t_min, t_max)`.
///
/// `starts_inside` says on which side the ray starts (a refracted ray, or a camera inside a
/// blob): the crossing searched for is then the exit. Where the frame has a grid of cells proven
/// inside ([`Bvh::prepare_proven_grid`]), such a ray crosses their runs without sweeping them.
pub fn closest_hit(
    bvh: &Bvh,
    ray: &Ray,
    t_min: f32,
    t_max: f32,
    starts_inside: bool,
) -> Option<Hit> {
    let found = match bvh.proven_grid() {
        Some(grid) if starts_inside => exit_between_proven_runs(bvh, grid, ray, t_min, t_max),
        _ => sweep_hit(bvh, ray, t_min, t_max, starts_inside, Refine::Yes),
    };
    found.map(|t| Hit { t })
}

/// True when the ray (starting outside) enters the surface anywhere in `(t_min, t_max)`: the
/// shadow-ray query, which stops at the first proven crossing.
pub fn any_hit(bvh: &Bvh, ray: &Ray, t_min: f32, t_max: f32) -> bool {
    // A ray from outside that reaches a cell proven inside has crossed the surface on its way.
    if let Some(grid) = bvh.proven_grid() {
        if grid.first_marked(ray, t_min, t_max).is_some() {
            return true;
        }
    }
    sweep_hit(bvh, ray, t_min, t_max, false, Refine::No).is_some()
}

/// A ball as seen along one ray: its contribution at `t` is
/// `strength · K(((t − center_t)² + miss_sq) · inv_r2)`, a 1-D function, so the field samples
/// of the sweep cost a few flops per ball instead of a 3-D distance.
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

/// The ray's passage through an ellipsoidal ball's support: the ball along the ray and the half
/// chord length, or `None` when it passes outside.
#[inline]
fn ellipsoid_chord(ball: &Ball, shape: &Ellipsoid, ray: &Ray) -> Option<(RayBall, f32)> {
    let along = shape.along(ball.center(), ray.origin, ray.direction);
    (along.half_chord > 0.0).then_some((
        RayBall {
            center_t: along.center_t,
            miss_sq: along.miss_sq,
            inv_r2: along.inv_r2,
            strength: ball.strength,
        },
        along.half_chord,
    ))
}

/// Where `ray` runs inside the support of `ball` (through its map `shape` when it has one),
/// clipped to `[t_min, t_max]`: `(enter, center projection, exit)`.
#[inline]
fn support_chord(
    ball: &Ball,
    shape: Option<&Ellipsoid>,
    ray: &Ray,
    t_min: f32,
    t_max: f32,
) -> Option<(f32, f32, f32)> {
    let (center_t, half_chord) = match shape {
        Some(shape) => ellipsoid_chord(ball, shape, ray).map(|(b, half)| (b.center_t, half))?,
        None => chord(ball, ray).map(|(center_t, _, half)| (center_t, half))?,
    };
    let enter = (center_t - half_chord).max(t_min);
    let exit = (center_t + half_chord).min(t_max);
    (enter < exit).then_some((enter, center_t, exit))
}

/// The field's bound over the segment `[a, b]` of a ray from ray-local balls: from outside
/// (`starts_inside` false) the most it can be, each ball at the segment's point nearest its
/// center (a negative ball at the farthest); from inside the least, the other way round. The
/// sweep skips a segment whose bound stays on its start side of the threshold. Twin of
/// `segment_bound` in shaders/trace.wgsl (compared in crates/metaray-gpu/tests/twins.rs).
#[inline]
pub fn segment_bound<'b>(
    kernel: Kernel,
    balls: impl Iterator<Item = &'b RayBall>,
    a: f32,
    b: f32,
    starts_inside: bool,
) -> f32 {
    let mut bound = 0.0;
    for ball in balls {
        let towards_max = (ball.strength > 0.0) != starts_inside;
        let dt = if towards_max {
            ball.center_t.clamp(a, b) - ball.center_t
        } else {
            (a - ball.center_t).abs().max((b - ball.center_t).abs())
        };
        let q = (dt * dt + ball.miss_sq) * ball.inv_r2;
        bound += ball.strength * kernel.value(q);
    }
    bound
}

/// Whether the sweep refines the root it brackets (closest hit) or stops at the bracket (any hit,
/// where the position does not matter).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Refine {
    /// Run the secant to the tolerance and return the root.
    Yes,
    /// Return the far end of the first bracket.
    No,
}

/// Bisection levels spent looking for a crossing between two samples on the same side.
pub const GAP_DEPTH: u32 = 3;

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

// ---------------------------------------------------------------------------------------------
// The sweep: every ball the ray crosses, in the order the ray enters them.

/// A ball's passage along one ray, as the sweep keeps it.
#[derive(Clone, Copy)]
struct Chord {
    enter: f32,
    exit: f32,
    ball: RayBall,
}

/// The next event of a ball entered at `position`, whose chord ends at `exit`: where its
/// center projects while that sample is still ahead (it lies inside the chord), then its exit.
#[inline]
fn first_event(ball: &RayBall, position: f32, exit: f32) -> f32 {
    if ball.center_t > position {
        ball.center_t.min(exit)
    } else {
        exit
    }
}

/// Nodes entered but not yet opened, and balls seen but not yet entered, that the GPU's sweep
/// keeps in fixed arrays. Past them it drops the farthest and its window ends where it began; the
/// next window starts from the root there. The CPU's sweep keeps both in heaps without a bound,
/// in one window, so that its queues cost O(log n) an entry however many supports overlap.
pub const SWEEP_NODES: usize = 32;
/// See [`SWEEP_NODES`].
pub const SWEEP_PENDING: usize = 32;

/// Reused per thread: no allocation per ray.
#[derive(Default)]
struct SweepScratch {
    nodes: Queue<Slot>,
    pending: Queue<Chord>,
    active: ActiveSet,
}

thread_local! {
    static SWEEP: std::cell::RefCell<SweepScratch> = std::cell::RefCell::new(SweepScratch::default());
}

/// The tree's side of the sweep: the nodes the ray has entered but not opened, by entry, and the
/// tests that open them and file their balls into the [`Events`].
struct Traversal<'a> {
    bvh: &'a Bvh,
    /// The tree the sweep walks: the CPU's wide layout of `bvh`.
    wide: &'a [WideNode],
    /// The ray in four lanes, for the wide nodes' and the leaves' tests.
    lanes: RayLanes,
    /// Where the sweep starts.
    start: f32,
    /// Where the sweep ends.
    end: f32,
    /// The balls' motion and the ray's time in the shutter, in a moving frame: the boxes and
    /// the balls are taken there.
    moving: Option<(&'a Motion, f32)>,
    nodes: &'a mut Queue<Slot>,
    /// Its work: node queue steps and leaf visits.
    counts: TraceCounts,
}

/// The balls the sweep has seen, by where the ray meets them: those not yet entered (pending,
/// by entry) and those whose supports hold the position (active).
struct Events<'a> {
    /// The sweep's position: every event before it has been applied.
    position: f32,
    /// Where the sweep ends.
    end: f32,
    pending: &'a mut Queue<Chord>,
    active: &'a mut ActiveSet,
    /// Its work: pending queue steps, balls filed, active reads.
    counts: TraceCounts,
}

impl Events<'_> {
    /// The next event: the nearest pending entry, center or exit.
    #[inline]
    fn next_event(&self) -> f32 {
        let t = self.pending.nearest().map_or(f32::INFINITY, |p| p.0);
        t.min(self.active.next_event())
    }

    /// Whether a chord reaches past the position and into the sweep.
    #[inline]
    fn holds_chord(&self, enter: f32, exit: f32) -> bool {
        exit > self.position && enter < self.end
    }

    /// Files a ball whose chord the sweep holds: active when the position is inside it, else
    /// pending until its entry; `event_t` is lowered to its next event.
    #[inline]
    fn file_chord(&mut self, enter: f32, exit: f32, ball: RayBall, event_t: &mut f32) {
        self.counts.balls_filed += 1;
        if enter <= self.position {
            let next = first_event(&ball, self.position, exit);
            *event_t = event_t.min(next);
            self.active.push(ball, exit, next);
        } else {
            self.counts.queue_steps += self.pending.push(enter, Chord { enter, exit, ball });
            *event_t = event_t.min(enter);
        }
    }

    /// Files the balls that `lanes` says the ray crosses, with their strengths from
    /// `strength`: nothing when a chord lies outside the sweep or behind the position.
    #[inline]
    fn file_crossed(&mut self, strength: impl Fn(usize) -> f32, lanes: &Lanes4, event_t: &mut f32) {
        let mut crossed = lanes.crossed;
        while crossed != 0 {
            let j = crossed.trailing_zeros() as usize;
            crossed &= crossed - 1;
            let (center_t, miss_sq, inv_r2, half_chord) = lanes.along(j);
            let (enter, exit) = (center_t - half_chord, center_t + half_chord);
            if self.holds_chord(enter, exit) {
                let ball = RayBall {
                    center_t,
                    miss_sq,
                    inv_r2,
                    strength: strength(j),
                };
                self.file_chord(enter, exit, ball, event_t);
            }
        }
    }

    /// Makes active, from the position on, the pending balls entered before `b`.
    fn activate_pending_until(&mut self, b: f32) {
        while self.pending.nearest().is_some_and(|p| p.0 <= b) {
            let ((_, c), levels) = self.pending.pop().expect("checked");
            self.counts.queue_steps += levels;
            let next = first_event(&c.ball, self.position, c.exit);
            self.active.push(c.ball, c.exit, next);
        }
    }

    /// Applies the events at `t`: balls entered, centers passed, balls left.
    fn advance_to(&mut self, t: f32) {
        while self.pending.nearest().is_some_and(|p| p.0 <= t) {
            let ((_, c), levels) = self.pending.pop().expect("checked");
            self.counts.queue_steps += levels;
            let next = first_event(&c.ball, c.enter, c.exit);
            self.active.push(c.ball, c.exit, next);
        }
        self.counts.active_reads += self.active.len() as u64;
        self.active.advance(t);
        self.position = t;
    }
}

impl Traversal<'_> {
    /// Opens every node the ray enters before the next event and returns that event: then every
    /// ball whose support holds it is known.
    fn open_until_next_event(&mut self, events: &mut Events) -> f32 {
        let event_t = events.next_event();
        self.open_nodes(events, event_t, None)
    }

    /// Makes active, from the position on, every ball whose support the ray enters before `b`:
    /// then the active balls are all that can contribute over `[position, b]` (those whose
    /// chords end or start inside it add zero outside them).
    fn activate_until(&mut self, events: &mut Events, b: f32) {
        self.open_nodes(events, f32::INFINITY, Some(b));
        events.activate_pending_until(b);
    }

    /// Opens the nodes the ray enters before `event_t` (lowered as balls are filed), or before
    /// `until` when given; returns `event_t` as lowered.
    fn open_nodes(&mut self, events: &mut Events, mut event_t: f32, until: Option<f32>) -> f32 {
        let limit = |event_t: f32| until.unwrap_or(event_t);
        while let Some((entry, slot)) = self.nodes.nearest() {
            if entry > limit(event_t) || entry >= self.end {
                break;
            }
            self.counts.queue_steps += self.nodes.pop().map_or(0, |(_, levels)| levels);
            // Descend into the nearest child directly while it is due, as a depth-first
            // traversal would, instead of queueing it.
            let mut slot = slot;
            loop {
                if slot.is_leaf() {
                    self.open_leaf(events, slot, &mut event_t);
                    break;
                }
                match self.queue_children(events, slot.first, &mut event_t, until) {
                    Some((entry, near)) if entry <= limit(event_t) && entry < self.end => {
                        slot = near
                    }
                    Some((entry, near)) => {
                        self.queue(entry, near);
                        break;
                    }
                    None => break,
                }
            }
        }
        event_t
    }

    /// Tests the ray against the wide node's children at once, opens the leaves among them
    /// that are due (entered before `event_t`, or `until`), queues the others it enters but the
    /// nearest, and returns that one.
    #[inline]
    fn queue_children(
        &mut self,
        events: &mut Events,
        index: u32,
        event_t: &mut f32,
        until: Option<f32>,
    ) -> Option<(f32, Slot)> {
        let wide = self.wide;
        let node = &wide[index as usize];
        let (mut entered, enter) = match self.moving {
            Some((motion, time)) => motion.wide[index as usize].entries(
                node.valid,
                &self.lanes,
                time,
                self.start,
                self.end,
            ),
            None => node.entries(&self.lanes, self.start, self.end),
        };
        let enter = enter.to_array();
        // A due leaf is opened at once rather than queued and popped: filing its balls early
        // is harmless (the pending queue orders them), and it lowers `event_t` for the rest.
        let mut leaves = entered & node.leaves;
        while leaves != 0 {
            let k = leaves.trailing_zeros() as usize;
            leaves &= leaves - 1;
            if enter[k] <= until.unwrap_or(*event_t) && enter[k] < self.end {
                self.open_leaf(events, node.slot(k), event_t);
                entered &= !(1 << k);
            }
        }
        if entered == 0 {
            return None;
        }
        let mut nearest = entered.trailing_zeros() as usize;
        let mut rest = entered & (entered - 1);
        while rest != 0 {
            let k = rest.trailing_zeros() as usize;
            rest &= rest - 1;
            let (near, far) = if enter[k] < enter[nearest] {
                (k, nearest)
            } else {
                (nearest, k)
            };
            self.queue(enter[far], node.slot(far));
            nearest = near;
        }
        Some((enter[nearest], node.slot(nearest)))
    }

    #[inline]
    fn queue(&mut self, entry: f32, slot: Slot) {
        self.counts.queue_steps += self.nodes.push(entry, slot);
    }

    /// Files the leaf's balls that the ray crosses in the sweep: active when the sweep is
    /// already inside their support, pending otherwise. Spheres are tested four at a time.
    fn open_leaf(&mut self, events: &mut Events, leaf: Slot, event_t: &mut f32) {
        self.counts.leaf_visits += 1;
        let first = leaf.first as usize;
        let balls = &self.bvh.balls[first..first + leaf.count as usize];
        let shift = |motion: &Motion, at: usize, n: usize, time: f32| {
            shift_lanes(&motion.displacement[first + at..first + at + n], time)
        };
        if self.bvh.shapes.is_empty() {
            for (c, four) in balls.chunks(4).enumerate() {
                let lanes = match self.moving {
                    Some((motion, time)) => Lanes4::chords_shifted(
                        four,
                        shift(motion, 4 * c, four.len(), time),
                        &self.lanes,
                    ),
                    None => Lanes4::chords(four, &self.lanes),
                };
                events.file_crossed(|j| four[j].strength, &lanes, event_t);
            }
        } else {
            // The chunks alone: the balls' own memory is not read.
            for (at, n, chunk) in self.bvh.ellipsoid_lanes().leaf(first, balls.len()) {
                let lanes = match self.moving {
                    Some((motion, time)) => Lanes4::ellipsoid_chords_shifted(
                        chunk,
                        shift(motion, at, n, time),
                        n,
                        &self.lanes,
                    ),
                    None => Lanes4::ellipsoid_chords(chunk, n, &self.lanes),
                };
                events.file_crossed(|j| chunk.strength(j), &lanes, event_t);
            }
        }
    }
}

struct Sweep<'a, L: KernelLanes> {
    kernel: std::marker::PhantomData<L>,
    threshold: f32,
    starts_inside: bool,
    tolerance: f32,
    t_min: f32,
    t_max: f32,
    refine: Refine,
    /// The balls whose supports hold the segment at hand.
    active: &'a ActiveSet,
}

impl<L: KernelLanes> Sweep<'_, L> {
    #[inline]
    fn excess(&self, t: f32) -> f32 {
        self.active.field::<L>(t) - self.threshold
    }

    #[inline]
    fn on_start_side(&self, g: f32) -> bool {
        (g > 0.0) == self.starts_inside
    }

    fn segment_may_cross(&self, a: f32, b: f32) -> bool {
        let bound = self.active.bound::<L>(a, b, self.starts_inside);
        if self.starts_inside {
            bound <= self.threshold
        } else {
            bound > self.threshold
        }
    }

    /// A bracket of a crossing hidden between two samples on the start side: bisects while the
    /// segment's bound says the field may reach the threshold (`bounded`: the caller has just
    /// found so for this segment).
    fn hidden_bracket(
        &self,
        (a, ga): (f32, f32),
        (b, gb): (f32, f32),
        depth: u32,
        bounded: bool,
    ) -> Option<(f32, f32, f32, f32)> {
        if depth == 0 || b - a <= self.tolerance || !(bounded || self.segment_may_cross(a, b)) {
            return None;
        }
        let m = 0.5 * (a + b);
        let gm = self.excess(m);
        if !self.on_start_side(gm) {
            return Some((a, ga, m, gm));
        }
        self.hidden_bracket((a, ga), (m, gm), depth - 1, false)
            .or_else(|| self.hidden_bracket((m, gm), (b, gb), depth - 1, false))
    }

    /// The crossing between two consecutive events `a` and `b`, over which the active balls are
    /// fixed, and the excess at `b` where it was sampled. After a segment that needed no samples
    /// (`ga` unknown), the segment's bound (the field's most over it, each ball at its nearest
    /// point) decides first, and where it proves the field stays on the start side, neither end
    /// is sampled: shadow rays and rays that pass the surface by leave most segments so.
    fn segment(&self, a: f32, ga: Option<f32>, b: f32) -> (Option<f32>, Option<f32>) {
        // Bound first only where the last segment needed no samples: near the surface, where
        // bounds fail, sampling the ends first is cheaper.
        let bounded = ga.is_none() && b - a > self.tolerance;
        if bounded && !self.segment_may_cross(a, b) {
            return (None, None);
        }
        let ga = ga.unwrap_or_else(|| self.excess(a));
        let gb = self.excess(b);
        (self.between((a, ga), (b, gb), bounded), Some(gb))
    }

    /// The crossing between two consecutive samples, over which the active balls are fixed
    /// (`bounded`: the segment's bound has been found to allow one).
    fn between(&self, (a, ga): (f32, f32), (b, gb): (f32, f32), bounded: bool) -> Option<f32> {
        let bracket = if self.on_start_side(ga) && !self.on_start_side(gb) {
            Some((a, ga, b, gb))
        } else if self.on_start_side(ga) && self.on_start_side(gb) {
            self.hidden_bracket((a, ga), (b, gb), GAP_DEPTH, bounded)
        } else {
            None
        };
        let (a, ga, b, gb) = bracket?;
        if self.refine == Refine::No {
            return Some(b);
        }
        let t = refine_root(|t| self.excess(t), a, ga, b, gb, self.tolerance);
        (t > self.t_min && t < self.t_max).then_some(t)
    }
}

/// The last event while the sweep is inside some support: where, and the field − threshold
/// there when it was sampled.
#[derive(Clone, Copy)]
struct LastEvent {
    t: f32,
    excess: Option<f32>,
}

impl LastEvent {
    /// An event at `t` whose field was not sampled.
    fn unsampled(t: f32) -> LastEvent {
        LastEvent { t, excess: None }
    }
}

/// The first crossing along `ray` in `(t_min, t_max)`, found by sweeping every ball the ray
/// crosses in the order it enters them.
fn sweep_hit(
    bvh: &Bvh,
    ray: &Ray,
    t_min: f32,
    t_max: f32,
    starts_inside: bool,
    refine: Refine,
) -> Option<f32> {
    let sweep = match bvh.kernel {
        Kernel::Povray => sweep_hit_with::<Povray>,
        Kernel::Wyvill => sweep_hit_with::<Wyvill>,
        Kernel::Wendland => sweep_hit_with::<Wendland>,
        Kernel::Cubic => sweep_hit_with::<Cubic>,
    };
    sweep(bvh, ray, t_min, t_max, starts_inside, refine)
}

/// [`sweep_hit`] for the kernel `L`.
fn sweep_hit_with<L: KernelLanes>(
    bvh: &Bvh,
    ray: &Ray,
    t_min: f32,
    t_max: f32,
    starts_inside: bool,
    refine: Refine,
) -> Option<f32> {
    debug_assert_eq!(L::KERNEL, bvh.kernel, "the sweep's kernel is the tree's");
    let root = bvh.nodes.first()?;
    // A ray that misses the box of every support needs no sweep (most shadow rays of a sparse
    // scene's ground).
    let root_entry = root.ray_entry(ray, t_min, t_max)?;
    let threshold = bvh.threshold;
    let tolerance = bvh.scene_scale() * RELATIVE_TOLERANCE;
    SWEEP.with_borrow_mut(|scratch| {
        scratch.nodes.clear();
        scratch.pending.clear();
        scratch.active.clear();
        let mut traversal = Traversal {
            bvh,
            wide: bvh.wide.get(&bvh.nodes),
            lanes: RayLanes::new(ray),
            start: t_min,
            end: t_max,
            moving: bvh.motion.as_ref().map(|motion| (motion, ray.time)),
            nodes: &mut scratch.nodes,
            counts: TraceCounts {
                sweeps: 1,
                ..TraceCounts::default()
            },
        };
        let mut events = Events {
            position: t_min,
            end: t_max,
            pending: &mut scratch.pending,
            active: &mut scratch.active,
            counts: TraceCounts::default(),
        };
        traversal.queue(root_entry, Slot::ROOT);
        // The balls whose supports hold t_min are known once the nodes before the first event
        // are open.
        let mut event_t = traversal.open_until_next_event(&mut events);
        let mut previous = (!events.active.is_empty()).then_some(LastEvent::unsampled(t_min));
        // The length a galloping step tries next, and whether the last try failed.
        let mut gallop: Option<f32> = None;
        let mut gallop_failed = false;
        // The sweep's settings; each segment takes the active balls of its moment.
        let settings = Sweep::<L> {
            kernel: std::marker::PhantomData,
            threshold,
            starts_inside,
            tolerance,
            t_min,
            t_max,
            refine,
            active: &ActiveSet::EMPTY,
        };
        let found = loop {
            let at_end = event_t >= t_max;
            if at_end {
                event_t = t_max;
            }
            if event_t == f32::INFINITY {
                break None;
            }
            // A step spans as many events as one bound can clear: the reach doubles while the
            // bound proves the field stays on the start side, so N overlapping supports cost
            // O(N log N) samples of the bound rather than one per event.
            // After a failed try the next step goes event by event, so that the sweep advances
            // even where events lie closer together than the shortest reach.
            if !events.active.is_empty() && !at_end && !gallop_failed {
                if let Some(LastEvent { t: a, .. }) = previous {
                    let reach = *gallop.get_or_insert((event_t - a).max(tolerance));
                    let b = (a + reach).min(t_max);
                    if b > event_t {
                        traversal.activate_until(&mut events, b);
                        let sweep = Sweep {
                            active: events.active,
                            ..settings
                        };
                        events.counts.active_reads += events.active.len() as u64;
                        if !sweep.segment_may_cross(a, b) {
                            events.advance_to(b);
                            previous =
                                (!events.active.is_empty()).then_some(LastEvent::unsampled(b));
                            gallop = Some(2.0 * reach);
                            event_t = traversal.open_until_next_event(&mut events);
                            continue;
                        }
                        gallop = Some((0.25 * reach).max(tolerance));
                        gallop_failed = true;
                        event_t = traversal.open_until_next_event(&mut events);
                        continue;
                    }
                }
            }
            gallop_failed = false;
            if !events.active.is_empty() {
                let sweep = Sweep {
                    active: events.active,
                    ..settings
                };
                let mut sampled = None;
                if let Some(LastEvent { t: a, excess: ga }) = previous {
                    let (crossing, gb) = sweep.segment(a, ga, event_t);
                    if crossing.is_some() {
                        break crossing;
                    }
                    sampled = gb;
                }
                previous = Some(LastEvent {
                    t: event_t,
                    excess: sampled,
                });
            }
            if at_end {
                break None;
            }
            events.advance_to(event_t);
            if events.active.is_empty() {
                previous = None;
            } else if previous.is_none() {
                previous = Some(LastEvent::unsampled(event_t));
            }
            event_t = traversal.open_until_next_event(&mut events);
        };
        let mut counts = traversal.counts;
        counts += events.counts;
        if counting_pairs() {
            counts.ray_ball_pairs = ray_ball_pairs(bvh, ray, t_min, found.unwrap_or(t_max));
        }
        add_counts(counts);
        found
    })
}

#[cfg(test)]
mod tests;
