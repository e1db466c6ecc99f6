//! The tracer's slow, obvious twins for the tests: the field along a ray ball by ball, and the
//! closest hit by uniform steps on the brute-force field.

use super::RayBall;
use crate::geometry::Ray;
use crate::kernel::Kernel;
use crate::model::{brute_force_field, Ball, Ellipsoid};

/// The field along the ray at `t` from ray-local balls, one ball after another, with no shortcut:
/// the slow twin of the sweep's sums (compared in the trace tests).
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

/// Slow, obvious twin of [`super::closest_hit`] for tests: the brute-force field over all balls (with
/// their maps, when `shapes` holds them) sampled at uniform steps of `step`, then bisection.
/// Returns the first crossing in either direction.
#[expect(
    clippy::too_many_arguments,
    reason = "the reference takes what closest_hit takes, spelled out so that it shares no state with it"
)]
pub fn reference_closest_hit(
    balls: &[Ball],
    shapes: &[Ellipsoid],
    kernel: Kernel,
    threshold: f32,
    ray: &Ray,
    t_min: f32,
    t_max: f32,
    step: f32,
) -> Option<f32> {
    let g = |t: f32| brute_force_field(balls, shapes, kernel, ray.at(t)) - threshold;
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
