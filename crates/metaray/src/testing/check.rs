//! Seeded random scenes and rays, and the comparison of the fast intersector with the reference
//! (dense stepping on the brute-force field). Used by the tests and by `metaray bench`.

use crate::bvh::Bvh;
use crate::geometry::{Aabb, Ray};
use crate::model::{brute_force_field, Ball, BallSet, Ellipsoid};
use crate::random::SplitMix64;
use crate::trace::{closest_hit, reference_closest_hit};
use glam::{Quat, Vec3, Vec4};

/// Random balls in a cube of edge `extent`, radii in `[r_min, r_max)`, a fraction of them
/// negative (strength −0.5), the rest with strengths in [0.6, 1.4).
pub fn random_balls(
    rng: &mut SplitMix64,
    count: usize,
    extent: f32,
    r_min: f32,
    r_max: f32,
    negative_fraction: f32,
) -> Vec<Ball> {
    (0..count)
        .map(|_| {
            let center = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * extent;
            let radius = rng.range(r_min, r_max);
            let strength = if rng.next_f32() < negative_fraction {
                -0.5
            } else {
                rng.range(0.6, 1.4)
            };
            Ball::new(center, radius, strength).with_color([
                rng.next_f32(),
                rng.next_f32(),
                rng.next_f32(),
            ])
        })
        .collect()
}

/// Random rotated ellipsoids: [`random_balls`] whose supports are stretched by scales in
/// `[0.3, 2.0)` along random axes; each ball's support radius becomes its largest semi-axis.
pub fn random_ellipsoids(
    rng: &mut SplitMix64,
    count: usize,
    extent: f32,
    r_min: f32,
    r_max: f32,
    negative_fraction: f32,
) -> BallSet {
    let mut balls = random_balls(rng, count, extent, r_min, r_max, negative_fraction);
    let shapes = balls
        .iter_mut()
        .map(|ball| {
            let scales = Vec3::new(
                rng.range(0.3, 2.0),
                rng.range(0.3, 2.0),
                rng.range(0.3, 2.0),
            );
            let rotation = random_rotation(rng);
            let shape = Ellipsoid::new(ball.support_radius, scales, rotation);
            ball.support_radius *= scales.max_element();
            shape
        })
        .collect();
    BallSet {
        balls,
        shapes,
        velocities: Vec::new(),
    }
}

/// A uniformly random rotation.
pub fn random_rotation(rng: &mut SplitMix64) -> Quat {
    // Normalised Gaussian-free: a random point in the 4-ball, rejected outside it.
    loop {
        let q = Vec4::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        );
        let length = q.length();
        if (0.1..1.0).contains(&length) {
            return Quat::from_vec4(q / length);
        }
    }
}

/// A uniformly random unit vector.
pub fn random_direction(rng: &mut SplitMix64) -> Vec3 {
    let z = rng.range(-1.0, 1.0);
    let phi = rng.range(0.0, std::f32::consts::TAU);
    let s = (1.0 - z * z).max(0.0).sqrt();
    Vec3::new(s * phi.cos(), s * phi.sin(), z)
}

/// Rays from a sphere around `bounds` towards random points inside it, plus (a quarter of
/// them) rays from random points inside the box in random directions.
pub fn random_rays(rng: &mut SplitMix64, bounds: &Aabb, count: usize) -> Vec<Ray> {
    let center = bounds.center();
    let radius = bounds.diagonal() * 0.75 + 1.0;
    let inside_point = |rng: &mut SplitMix64| {
        bounds.lower() + bounds.extent() * Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32())
    };
    (0..count)
        .map(|i| {
            if i % 4 == 3 {
                Ray::new(inside_point(rng), random_direction(rng))
            } else {
                let origin = center + random_direction(rng) * radius;
                let target = inside_point(rng);
                Ray::new(origin, target - origin)
            }
        })
        .collect()
}

/// How often the fast intersector and the reference disagree.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Agreement {
    /// Rays compared.
    pub rays: usize,
    /// One found a hit, the other did not.
    pub hit_mismatches: usize,
    /// Both hit, at distances further apart than the tolerance.
    pub distance_mismatches: usize,
    /// Rays on which the reference found a hit.
    pub reference_hits: usize,
}

impl Agreement {
    /// Fraction of rays with any disagreement.
    pub fn disagreement_rate(&self) -> f64 {
        (self.hit_mismatches + self.distance_mismatches) as f64 / self.rays.max(1) as f64
    }

    /// Sums two tallies.
    pub fn add(&mut self, other: Agreement) {
        self.rays += other.rays;
        self.hit_mismatches += other.hit_mismatches;
        self.distance_mismatches += other.distance_mismatches;
        self.reference_hits += other.reference_hits;
    }
}

/// Traces every ray with both intersectors (the reference steps by `step`) and tallies the
/// disagreements; distances agree when within `tolerance`.
pub fn compare_with_reference(bvh: &Bvh, rays: &[Ray], step: f32, tolerance: f32) -> Agreement {
    let t_far = bvh.scene_scale() * 4.0;
    let mut tally = Agreement {
        rays: rays.len(),
        ..Agreement::default()
    };
    for ray in rays {
        let inside =
            brute_force_field(&bvh.balls, &bvh.shapes, bvh.kernel, ray.origin) > bvh.threshold;
        // Clip the reference's march to the scene box so it costs what the scene needs.
        let span = bvh.bounds.ray_interval(ray, 0.0, t_far);
        let reference = span.and_then(|(enter, exit)| {
            reference_closest_hit(
                &bvh.balls,
                &bvh.shapes,
                bvh.kernel,
                bvh.threshold,
                ray,
                enter,
                exit,
                step,
            )
        });
        let fast = closest_hit(bvh, ray, 0.0, f32::INFINITY, inside).map(|h| h.t);
        if reference.is_some() {
            tally.reference_hits += 1;
        }
        match (fast, reference) {
            (Some(a), Some(b)) if (a - b).abs() > tolerance => tally.distance_mismatches += 1,
            (Some(_), None) | (None, Some(_)) => tally.hit_mismatches += 1,
            _ => {}
        }
    }
    tally
}
