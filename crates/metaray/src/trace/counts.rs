//! The (ray, ball) pairs any exact method must read, counted on request (`metaray render
//! --stats`, [`crate::counts::with_pair_counting`]), with the slow twin of the count.

use super::support_chord;
use crate::bvh::Bvh;
use crate::geometry::Ray;
use crate::model::{Ball, Ellipsoid};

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
