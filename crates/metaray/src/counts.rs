//! What rendering did, counted per thread: the integrators' rays and the tracer's work. Each
//! thread adds to its own counters (no shared atomics on the hot path); the CPU's frame takes
//! every row's counts when the row is done and merges them into the frame's
//! ([`crate::frame::Frame::counts`]), and a test or a bench on one thread takes its own with
//! [`take_counts`]. So counting needs no process-wide state, and counting tests run beside any
//! other.

use std::cell::Cell;
use std::ops::AddAssign;

/// What was traced, and what tracing it cost.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TraceCounts {
    /// Rays the integrators traced (primary, secondary and shadow), as the GPU's shaders count
    /// them (`rays_traced`).
    pub rays: u64,
    /// Sweeps run: rays that reached the tree's root box.
    pub sweeps: u64,
    /// Leaves whose box a ray entered and that the traversal visited.
    pub leaf_visits: u64,
    /// (ray, ball) pairs where the ray crosses the ball's support before its accepted hit (or
    /// its end): the input any exact method must read at least once. Counted only under
    /// [`counting_pairs`] (it costs a second traversal per ray).
    pub ray_ball_pairs: u64,
    /// Steps of the sweep's node and pending queues: each push or pop of a heap of n entries
    /// counts its ⌈log2(n + 1)⌉ levels, an insertion into the short sorted list the entries it
    /// moves.
    pub queue_steps: u64,
    /// Balls filed by the sweep: each a (ray, ball) pair read.
    pub balls_filed: u64,
    /// Active balls read to apply an event (one each per event) and by galloping bounds (the
    /// nearest event of the active set is kept, not searched).
    pub active_reads: u64,
    /// Runs of cells proven inside that inside rays crossed without sweeping
    /// ([`crate::bvh::proven`]).
    pub proven_runs: u64,
}

impl AddAssign for TraceCounts {
    fn add_assign(&mut self, other: TraceCounts) {
        self.rays += other.rays;
        self.sweeps += other.sweeps;
        self.leaf_visits += other.leaf_visits;
        self.ray_ball_pairs += other.ray_ball_pairs;
        self.queue_steps += other.queue_steps;
        self.balls_filed += other.balls_filed;
        self.active_reads += other.active_reads;
        self.proven_runs += other.proven_runs;
    }
}

const ZERO: TraceCounts = TraceCounts {
    rays: 0,
    sweeps: 0,
    leaf_visits: 0,
    ray_ball_pairs: 0,
    queue_steps: 0,
    balls_filed: 0,
    active_reads: 0,
    proven_runs: 0,
};

thread_local! {
    static COUNTS: Cell<TraceCounts> = const { Cell::new(ZERO) };
    static COUNTING_PAIRS: Cell<bool> = const { Cell::new(false) };
}

/// This thread's counts since the last call, which starts them again from zero.
pub fn take_counts() -> TraceCounts {
    COUNTS.replace(ZERO)
}

/// Adds `counts` to this thread's.
#[inline]
pub fn add_counts(counts: TraceCounts) {
    let mut total = COUNTS.get();
    total += counts;
    COUNTS.set(total);
}

/// Counts one ray traced by an integrator on this thread.
#[inline]
pub fn count_ray() {
    let mut total = COUNTS.get();
    total.rays += 1;
    COUNTS.set(total);
}

/// Whether this thread counts [`TraceCounts::ray_ball_pairs`].
#[inline]
pub fn counting_pairs() -> bool {
    COUNTING_PAIRS.get()
}

/// Runs `f` with this thread counting [`TraceCounts::ray_ball_pairs`] when `on`, then restores
/// what it counted before.
pub fn with_pair_counting<R>(on: bool, f: impl FnOnce() -> R) -> R {
    let before = COUNTING_PAIRS.replace(on);
    let result = f();
    COUNTING_PAIRS.set(before);
    result
}
