//! Sphere lights as the path integrator meets and samples them: where a ray enters one, the cone
//! of directions it fills seen from a point, and directions drawn uniformly in that cone. The
//! twin of `shaders/light.wgsl` (compared function by function in
//! `crates/metaray-gpu/tests/bsdf_twins.rs`), where a light is its index in the lights buffer.

use super::SphereLight;
use crate::geometry::Ray;
use glam::Vec3;
use std::f32::consts::TAU;

/// The probability of drawing each light for a light sample: its power (Φ = 4π²r²·L, by the
/// luminance of its radiance L) over their sum, in f64 so that no sum overflows; equal shares
/// when no light gives any. The path tracer draws one light per vertex (pbrt-v4's
/// `PowerLightSampler`), as the GPU does from the same numbers in the lights buffer.
pub fn pick_probabilities(lights: &[SphereLight]) -> Vec<f32> {
    let power = |l: &SphereLight| {
        let r = f64::from(l.radius);
        f64::from(super::luminance(l.radiance)).max(0.0) * r * r
    };
    let total: f64 = lights.iter().map(power).sum();
    if !(total > 0.0 && total.is_finite()) {
        return vec![1.0 / lights.len() as f32; lights.len()];
    }
    lights.iter().map(|l| (power(l) / total) as f32).collect()
}

/// The light that `u` in [0, 1) draws from `picks` ([`pick_probabilities`]), and its
/// probability: the first whose running sum passes `u` (by rounding, the last with a share).
pub fn pick_sphere_light(picks: &[f32], u: f32) -> Option<(usize, f32)> {
    let mut sum = 0.0f32;
    let mut last = None;
    for (k, &p) in picks.iter().enumerate() {
        if p > 0.0 {
            sum += p;
            last = Some((k, p));
            if u < sum {
                break;
            }
        }
    }
    last
}

/// The nearest sphere light `ray` meets before `t_max`, and its index.
pub fn nearest_sphere_light(lights: &[SphereLight], ray: &Ray, t_max: f32) -> Option<(f32, usize)> {
    let mut best: Option<(f32, usize)> = None;
    for (k, light) in lights.iter().enumerate() {
        if let Some(t) = sphere_entry(light, ray) {
            if t < t_max && best.is_none_or(|(b, _)| t < b) {
                best = Some((t, k));
            }
        }
    }
    best
}

/// The first distance > 0 at which `ray` (unit direction) meets the light's sphere.
pub fn sphere_entry(light: &SphereLight, ray: &Ray) -> Option<f32> {
    let oc = ray.origin - light.center;
    let b = oc.dot(ray.direction);
    let c = oc.length_squared() - light.radius * light.radius;
    let discriminant = b * b - c;
    if discriminant < 0.0 {
        return None;
    }
    let root = discriminant.sqrt();
    // The more precise of the two roots first (no cancellation), then the other.
    let (near, far) = (-b - root, -b + root);
    if near > 0.0 {
        Some(near)
    } else if far > 0.0 {
        Some(far)
    } else {
        None
    }
}

/// The solid angle a sphere light fills seen from `p`: the cone's axis, its distance and
/// 1 − cos θ_max (`None` from inside the sphere).
pub fn light_cone(light: &SphereLight, p: Vec3) -> Option<(Vec3, f32, f32)> {
    let to_center = light.center - p;
    let distance_sq = to_center.length_squared();
    let r2 = light.radius * light.radius;
    if distance_sq <= r2 {
        return None;
    }
    let distance = distance_sq.sqrt();
    let sin2_max = r2 / distance_sq;
    let cos_max = (1.0 - sin2_max).max(0.0).sqrt();
    // 1 − cos θ_max without cancellation for small, far lights.
    let one_minus_cos = sin2_max / (1.0 + cos_max);
    Some((to_center / distance, distance, one_minus_cos))
}

/// The density in solid angle with which [`sample_sphere_light`] draws a direction from `p`
/// that meets the light.
pub fn sphere_light_pdf(light: &SphereLight, p: Vec3) -> f32 {
    light_cone(light, p).map_or(0.0, |(_, _, one_minus_cos)| 1.0 / (TAU * one_minus_cos))
}

/// A direction from `p` inside the light's cone, uniform in solid angle, its distance to the
/// light's surface and its density.
pub fn sample_sphere_light(
    light: &SphereLight,
    p: Vec3,
    u: (f32, f32),
) -> Option<(Vec3, f32, f32)> {
    let (axis, distance, one_minus_cos) = light_cone(light, p)?;
    let cos_theta = 1.0 - u.0 * one_minus_cos;
    let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
    let phi = TAU * u.1;
    let (t, b) = axis.any_orthonormal_pair();
    let direction =
        (axis * cos_theta + t * (sin_theta * phi.cos()) + b * (sin_theta * phi.sin())).normalize();
    // Where it meets the sphere; a direction that grazes it by rounding takes the tangent.
    let ray = Ray::new(p, direction);
    let t_hit = sphere_entry(light, &ray).unwrap_or_else(|| {
        (distance * distance - light.radius * light.radius)
            .max(0.0)
            .sqrt()
    });
    Some((direction, t_hit, 1.0 / (TAU * one_minus_cos)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::SplitMix64;
    use std::f32::consts::PI;

    /// Cone samples land on the light, and their density integrates to one over the cone: the
    /// solid angle of the sphere seen from a point, 2π(1 − cos θ_max).
    #[test]
    fn sphere_light_samples_meet_the_light() {
        let light = SphereLight {
            center: Vec3::new(1.0, 4.0, -2.0),
            radius: 0.7,
            radiance: Vec3::ONE,
        };
        let p = Vec3::new(0.2, 0.1, 0.3);
        let mut rng = SplitMix64(4);
        let mut hits = 0;
        for _ in 0..10_000 {
            let (wi, t, pdf) =
                sample_sphere_light(&light, p, (rng.next_f32(), rng.next_f32())).unwrap();
            let at = p + wi * t;
            assert!(((at - light.center).length() - light.radius).abs() < 1e-3);
            assert!((pdf - sphere_light_pdf(&light, p)).abs() < 1e-6 * pdf);
            hits += 1;
        }
        assert_eq!(hits, 10_000);
        // Directions drawn uniformly over the sphere meet the light with probability
        // (solid angle)/4π = 1/(4π·pdf).
        let expected = 1.0 / (4.0 * PI * sphere_light_pdf(&light, p));
        let trials = 200_000;
        let mut met = 0;
        for _ in 0..trials {
            let z = rng.range(-1.0, 1.0);
            let phi = rng.range(0.0, TAU);
            let r = (1.0 - z * z).sqrt();
            let ray = Ray::new(p, Vec3::new(r * phi.cos(), r * phi.sin(), z));
            met += usize::from(sphere_entry(&light, &ray).is_some());
        }
        let fraction = met as f32 / trials as f32;
        assert!(
            (fraction / expected - 1.0).abs() < 0.03,
            "{fraction} {expected}"
        );
    }
}
