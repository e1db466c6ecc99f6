//! What the tracer did, counted on request (`metaray render --stats`): the leaves it visited
//! and the (ray, ball) pairs any exact method must read, with the slow twin of the latter.

use super::support_chord;
use crate::bvh::Bvh;
use crate::geometry::Ray;
use crate::model::{Ball, Ellipsoid};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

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
pub(super) fn count_ray(bvh: &Bvh, ray: &Ray, t_min: f32, t_end: f32, leaf_visits: u64) {
    if COUNTING.load(Ordering::Relaxed) {
        LEAF_VISITS.fetch_add(leaf_visits, Ordering::Relaxed);
        RAY_BALL_PAIRS.fetch_add(ray_ball_pairs(bvh, ray, t_min, t_end), Ordering::Relaxed);
    }
}

/// The balls whose support `ray` crosses inside `(t_min, t_end)`, each counted once (through
/// the leaf that holds it).
pub fn ray_ball_pairs(bvh: &Bvh, ray: &Ray, t_min: f32, t_end: f32) -> u64 {
    let mut pairs = 0;
    let enters = |bounds: &crate::geometry::Aabb| bounds.ray_interval(ray, t_min, t_end).is_some();
    bvh.for_each_leaf_where(enters, |leaf| {
        let first = leaf.first as usize;
        pairs += bvh
            .leaf_balls(leaf)
            .iter()
            .enumerate()
            .filter(|(k, ball)| {
                let shape = bvh.shapes.get(first + k);
                support_chord(ball, shape, ray, t_min, t_end).is_some()
            })
            .count() as u64;
    });
    pairs
}

/// Slow twin of [`ray_ball_pairs`] for tests: every ball (with its map, when `shapes` holds
/// them), no tree.
pub fn reference_ray_ball_pairs(
    balls: &[Ball],
    shapes: &[Ellipsoid],
    ray: &Ray,
    t_min: f32,
    t_end: f32,
) -> u64 {
    balls
        .iter()
        .enumerate()
        .filter(|(i, b)| support_chord(b, shapes.get(*i), ray, t_min, t_end).is_some())
        .count() as u64
}
