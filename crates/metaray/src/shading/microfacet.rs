//! The GGX (Trowbridge–Reitz) microfacet distribution with Smith's height-correlated masking,
//! as one value of its roughness α, after pbrt-v4's `TrowbridgeReitzDistribution`: D, Λ, G₁,
//! G₂, the reflection lobe without Fresnel, and visible-normal sampling (Dupuy & Benyoub's
//! spherical caps). Cosines are to the shading normal. Twin in shaders/microfacet.wgsl (a
//! method `Ggx::d` is `ggx_d(g, …)` there).

use glam::Vec3;
use std::f32::consts::{PI, TAU};

/// GGX microfacets of roughness `alpha` (α = roughness²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ggx {
    /// GGX's α.
    pub alpha: f32,
}

impl Ggx {
    /// GGX's normal distribution D(h) for cos θ_h = `cos_h`.
    pub fn d(self, cos_h: f32) -> f32 {
        let alpha = self.alpha;
        if cos_h <= 0.0 {
            return 0.0;
        }
        let a2 = alpha * alpha;
        let t = cos_h * cos_h * (a2 - 1.0) + 1.0;
        a2 / (PI * t * t)
    }

    /// Smith's Λ for GGX at a direction of cosine `cos` to the normal.
    pub fn lambda(self, cos: f32) -> f32 {
        let alpha = self.alpha;
        let cos2 = (cos * cos).max(1e-12);
        let tan2 = ((1.0 - cos2) / cos2).max(0.0);
        0.5 * ((1.0 + alpha * alpha * tan2).sqrt() - 1.0)
    }

    /// Smith's masking G₁ for GGX at a direction of cosine `cos` to the normal.
    pub fn g1(self, cos: f32) -> f32 {
        1.0 / (1.0 + self.lambda(cos))
    }

    /// Height-correlated masking–shadowing.
    pub fn g2(self, cos_o: f32, cos_i: f32) -> f32 {
        1.0 / (1.0 + self.lambda(cos_o) + self.lambda(cos_i))
    }

    /// A GGX reflection lobe without Fresnel: f·cos θᵢ = D·G₂/(4 cos θₒ), and the density of
    /// drawing `wi` through a visible normal: G₁(wo)·D/(4 cos θₒ).
    pub fn reflection(self, n: Vec3, wo: Vec3, wi: Vec3, h: Vec3) -> (f32, f32) {
        let (cos_o, cos_i) = (n.dot(wo), n.dot(wi));
        if cos_o <= 0.0 || cos_i <= 0.0 || wo.dot(h) <= 0.0 {
            return (0.0, 0.0);
        }
        let d = self.d(n.dot(h));
        let value = d * self.g2(cos_o, cos_i) / (4.0 * cos_o);
        let pdf = self.g1(cos_o) * d / (4.0 * cos_o);
        (value, pdf)
    }

    /// A microfacet normal drawn from those visible from `wo` (Dupuy & Benyoub 2023).
    pub fn visible_normal(self, n: Vec3, wo: Vec3, u: (f32, f32)) -> Vec3 {
        let alpha = self.alpha;
        let (t, b) = n.any_orthonormal_pair();
        let local = Vec3::new(wo.dot(t), wo.dot(b), wo.dot(n));
        // Stretch to the unit-roughness configuration, sample a spherical cap, unstretch.
        let stretched = Vec3::new(local.x * alpha, local.y * alpha, local.z).normalize();
        let phi = TAU * u.0;
        let z = (1.0 - u.1) * (1.0 + stretched.z) - stretched.z;
        let sin_theta = (1.0 - z * z).clamp(0.0, 1.0).sqrt();
        let cap = Vec3::new(sin_theta * phi.cos(), sin_theta * phi.sin(), z);
        let h = cap + stretched;
        let h = Vec3::new(h.x * alpha, h.y * alpha, h.z.max(0.0)).normalize();
        (t * h.x + b * h.y + n * h.z).normalize()
    }
}
