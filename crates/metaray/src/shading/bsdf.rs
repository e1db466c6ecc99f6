//! How a surface scatters under the path integrator: Lambert, plastic (a diffuse base under a
//! dielectric coat), a conductor and a dielectric, the last three smooth or rough. Rough lobes
//! are GGX microfacets with Smith's height-correlated masking, sampled by their visible
//! normals (Dupuy & Benyoub's spherical caps), as pbrt-v4 and Mitsuba 3 do. `roughness` r
//! maps to GGX's α = r², and α below [`SMOOTH_ALPHA`] is a smooth (delta) interface. The lobes
//! scatter once: light the microfacets send below the horizon is lost, as in pbrt-v4's and
//! Mitsuba's rough conductors (at roughness 0.8 a white metal returns 56 % at normal
//! incidence, 83 % at grazing).
//!
//! Every function takes the shading normal `n` on the side of `wo` (n·wo > 0) and unit
//! directions pointing away from the surface. [`Bsdf::eval`] returns f·|cos θᵢ| and the density
//! [`Bsdf::sample`] would draw `wi` with, so that the integrator can weight light samples and
//! BSDF samples against each other (multiple importance sampling).

use super::fresnel::{fresnel_dielectric, mirror_about, refract_about, schlick_conductor};
use super::microfacet::Ggx;
use glam::Vec3;
use std::f32::consts::{FRAC_1_PI, TAU};

/// Below this α a microfacet lobe is a perfect mirror or refraction.
pub const SMOOTH_ALPHA: f32 = 1e-3;

/// A surface's scattering at one point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Bsdf {
    /// Lambertian reflection of `albedo`.
    Diffuse {
        /// Reflectance.
        albedo: Vec3,
    },
    /// `albedo` under a dielectric coat of index `ior`: the coat reflects by Fresnel (a GGX
    /// lobe of `alpha`), the base takes what the coat lets through on the way in and out,
    /// (1 − F(θₒ))(1 − F(θᵢ))·albedo/π. Light trapped between base and coat is dropped, so the
    /// lobes never return more than arrives.
    Plastic {
        /// The base's reflectance.
        albedo: Vec3,
        /// The coat's index of refraction.
        ior: f32,
        /// GGX α of the coat.
        alpha: f32,
    },
    /// A conductor of normal-incidence reflectance `f0` (Schlick's Fresnel).
    Metal {
        /// Reflectance at normal incidence (the colour).
        f0: Vec3,
        /// GGX α.
        alpha: f32,
    },
    /// A dielectric interface; `eta` is the index on the far side of the surface over the
    /// index on the side of `wo` (the glass's `ior` from outside, 1/`ior` from inside).
    Dielectric {
        /// Relative index of refraction across the surface, seen from `wo`.
        eta: f32,
        /// GGX α.
        alpha: f32,
    },
}

/// A direction drawn from a BSDF.
#[derive(Clone, Copy, Debug)]
pub struct BsdfSample {
    /// The new direction, away from the surface.
    pub wi: Vec3,
    /// f·|cos θᵢ| / pdf: what the throughput is multiplied by.
    pub weight: Vec3,
    /// The density in solid angle (for a delta lobe, its probability of being chosen).
    pub pdf: f32,
    /// True when drawn from a delta lobe (a light sample cannot find this direction).
    pub delta: bool,
    /// True when the direction crosses the surface (into or out of a dielectric).
    pub transmitted: bool,
}

/// A microfacet roughness of `roughness` (GGX α = r²).
pub fn alpha_of(roughness: f32) -> f32 {
    roughness * roughness
}

impl Bsdf {
    /// True when every lobe is a delta: light samples cannot contribute.
    pub fn is_delta(&self) -> bool {
        match *self {
            Bsdf::Diffuse { .. } | Bsdf::Plastic { .. } => false,
            Bsdf::Metal { alpha, .. } | Bsdf::Dielectric { alpha, .. } => alpha < SMOOTH_ALPHA,
        }
    }

    /// The colour a denoiser's albedo guide takes here (OIDN's manual): the base's
    /// reflectance, a conductor's colour, white for a dielectric (which tints by absorption
    /// inside, taken on the way).
    pub fn guide_albedo(&self) -> Vec3 {
        match *self {
            Bsdf::Diffuse { albedo } | Bsdf::Plastic { albedo, .. } => albedo,
            Bsdf::Metal { f0, .. } => f0,
            Bsdf::Dielectric { .. } => Vec3::ONE,
        }
    }

    /// f(wo, wi)·|n·wi| and the density with which [`Bsdf::sample`] draws `wi` (delta lobes
    /// excluded from both).
    pub fn eval(&self, n: Vec3, wo: Vec3, wi: Vec3) -> (Vec3, f32) {
        let (cos_o, cos_i) = (n.dot(wo), n.dot(wi));
        if cos_o <= 0.0 {
            return (Vec3::ZERO, 0.0);
        }
        match *self {
            Bsdf::Diffuse { albedo } => {
                if cos_i <= 0.0 {
                    return (Vec3::ZERO, 0.0);
                }
                (albedo * (cos_i * FRAC_1_PI), cos_i * FRAC_1_PI)
            }
            Bsdf::Plastic { albedo, ior, alpha } => {
                if cos_i <= 0.0 {
                    return (Vec3::ZERO, 0.0);
                }
                let p_coat = plastic_coat_probability(albedo, ior, cos_o);
                let diffuse = plastic_base(albedo, ior, cos_o, cos_i) * cos_i;
                let mut value = diffuse;
                let mut pdf = (1.0 - p_coat) * cos_i * FRAC_1_PI;
                if alpha >= SMOOTH_ALPHA {
                    let h = (wo + wi).normalize();
                    let fresnel = fresnel_dielectric(wo.dot(h), 1.0 / ior);
                    let (spec, spec_pdf) = Ggx { alpha }.reflection(n, wo, wi, h);
                    value += Vec3::splat(spec * fresnel);
                    pdf += p_coat * spec_pdf;
                }
                (value, pdf)
            }
            Bsdf::Metal { f0, alpha } => {
                if alpha < SMOOTH_ALPHA || cos_i <= 0.0 {
                    return (Vec3::ZERO, 0.0);
                }
                let h = (wo + wi).normalize();
                let (spec, pdf) = Ggx { alpha }.reflection(n, wo, wi, h);
                (schlick_conductor(f0, wo.dot(h)) * spec, pdf)
            }
            Bsdf::Dielectric { eta, alpha } => {
                if alpha < SMOOTH_ALPHA || cos_i == 0.0 {
                    return (Vec3::ZERO, 0.0);
                }
                rough_dielectric_eval(n, wo, wi, eta, alpha)
            }
        }
    }

    /// Draws a direction from `u_lobe` (which lobe) and `u` (where in it).
    pub fn sample(&self, n: Vec3, wo: Vec3, u_lobe: f32, u: (f32, f32)) -> Option<BsdfSample> {
        let cos_o = n.dot(wo);
        if cos_o <= 0.0 {
            return None;
        }
        let reflected = |weight: Vec3, pdf: f32, wi: Vec3, delta: bool| BsdfSample {
            wi,
            weight,
            pdf,
            delta,
            transmitted: false,
        };
        match *self {
            Bsdf::Diffuse { albedo } => {
                let wi = cosine_direction(n, u.0, u.1);
                let pdf = n.dot(wi).max(0.0) * FRAC_1_PI;
                (pdf > 0.0).then(|| reflected(albedo, pdf, wi, false))
            }
            Bsdf::Plastic { albedo, ior, alpha } => {
                let p_coat = plastic_coat_probability(albedo, ior, cos_o);
                let smooth = alpha < SMOOTH_ALPHA;
                if u_lobe < p_coat {
                    if smooth {
                        let f = fresnel_dielectric(cos_o, 1.0 / ior);
                        let wi = mirror_about(wo, n);
                        return Some(reflected(Vec3::splat(f / p_coat), p_coat, wi, true));
                    }
                    let h = Ggx { alpha }.visible_normal(n, wo, u);
                    let wi = mirror_about(wo, h);
                    if n.dot(wi) <= 0.0 {
                        return None;
                    }
                    let (value, pdf) = self.eval(n, wo, wi);
                    return (pdf > 0.0).then(|| reflected(value / pdf, pdf, wi, false));
                }
                let wi = cosine_direction(n, u.0, u.1);
                let (value, pdf) = self.eval(n, wo, wi);
                (pdf > 0.0).then(|| reflected(value / pdf, pdf, wi, false))
            }
            Bsdf::Metal { f0, alpha } => {
                if alpha < SMOOTH_ALPHA {
                    return Some(reflected(
                        schlick_conductor(f0, cos_o),
                        1.0,
                        mirror_about(wo, n),
                        true,
                    ));
                }
                let h = Ggx { alpha }.visible_normal(n, wo, u);
                let wi = mirror_about(wo, h);
                let cos_i = n.dot(wi);
                if cos_i <= 0.0 {
                    return None;
                }
                // f·cos/pdf of visible-normal sampling: F·G₂/G₁(wo).
                let ggx = Ggx { alpha };
                let g1 = ggx.g1(cos_o);
                let g2 = ggx.g2(cos_o, cos_i);
                let (_, pdf) = ggx.reflection(n, wo, wi, h);
                Some(reflected(
                    schlick_conductor(f0, wo.dot(h)) * (g2 / g1),
                    pdf,
                    wi,
                    false,
                ))
            }
            Bsdf::Dielectric { eta, alpha } => {
                let smooth = alpha < SMOOTH_ALPHA;
                let h = if smooth {
                    n
                } else {
                    Ggx { alpha }.visible_normal(n, wo, u)
                };
                let cos_oh = wo.dot(h);
                if cos_oh <= 0.0 {
                    return None;
                }
                let reflectance = fresnel_dielectric(cos_oh, 1.0 / eta);
                let refracted = refract_about(wo, h, eta).filter(|_| u_lobe >= reflectance);
                let (wi, transmitted) = match refracted {
                    Some(wi) => (wi, true),
                    None => (mirror_about(wo, h), false),
                };
                // Reflection stays on wo's side, refraction crosses to the other.
                if (n.dot(wi) > 0.0) == transmitted {
                    return None;
                }
                if smooth {
                    // Weight one, but for the radiance's 1/η² on crossing.
                    let (weight, pdf) = if transmitted {
                        (1.0 / (eta * eta), 1.0 - reflectance)
                    } else {
                        (1.0, reflectance)
                    };
                    return Some(BsdfSample {
                        wi,
                        weight: Vec3::splat(weight),
                        pdf,
                        delta: true,
                        transmitted,
                    });
                }
                let (value, pdf) = rough_dielectric_eval(n, wo, wi, eta, alpha);
                (pdf > 0.0).then_some(BsdfSample {
                    wi,
                    weight: value / pdf,
                    pdf,
                    delta: false,
                    transmitted,
                })
            }
        }
    }
}

/// The chance of drawing the coat's lobe: its Fresnel share against the base's albedo, kept
/// away from 0 and 1 so that neither lobe starves.
pub fn plastic_coat_probability(albedo: Vec3, ior: f32, cos_o: f32) -> f32 {
    let f = fresnel_dielectric(cos_o, 1.0 / ior);
    let base = (1.0 - f) * albedo.max_element();
    (f / (f + base).max(1e-6)).clamp(0.1, 0.9)
}

/// The plastic's base term f (without the cosine).
pub fn plastic_base(albedo: Vec3, ior: f32, cos_o: f32, cos_i: f32) -> Vec3 {
    let through =
        (1.0 - fresnel_dielectric(cos_o, 1.0 / ior)) * (1.0 - fresnel_dielectric(cos_i, 1.0 / ior));
    albedo * (through * FRAC_1_PI)
}

/// A direction about `n`, cosine-weighted from two uniform numbers.
pub fn cosine_direction(n: Vec3, u: f32, v: f32) -> Vec3 {
    let r = u.sqrt();
    let phi = TAU * v;
    let (tangent, bitangent) = n.any_orthonormal_pair();
    let z = (1.0 - u).max(0.0).sqrt();
    (tangent * (r * phi.cos()) + bitangent * (r * phi.sin()) + n * z).normalize()
}

/// A rough dielectric (Walter et al. 2007, as pbrt-v4 writes it): f·|cos θᵢ| and the density
/// of [`Bsdf::sample`], for reflection (`wi` on wo's side) and transmission.
pub fn rough_dielectric_eval(n: Vec3, wo: Vec3, wi: Vec3, eta: f32, alpha: f32) -> (Vec3, f32) {
    let (cos_o, cos_i) = (n.dot(wo), n.dot(wi));
    let reflection = cos_i > 0.0;
    let etap = if reflection { 1.0 } else { eta };
    // The generalised half vector, turned to the side of n.
    let mut h = wi * etap + wo;
    if h.length_squared() == 0.0 {
        return (Vec3::ZERO, 0.0);
    }
    h = h.normalize();
    if h.dot(n) < 0.0 {
        h = -h;
    }
    // Microfacets seen from behind scatter nothing.
    if h.dot(wi) * cos_i < 0.0 || h.dot(wo) * cos_o < 0.0 {
        return (Vec3::ZERO, 0.0);
    }
    let cos_oh = wo.dot(h);
    let cos_ih = wi.dot(h);
    let fresnel = fresnel_dielectric(cos_oh, 1.0 / eta);
    let ggx = Ggx { alpha };
    let d = ggx.d(h.dot(n));
    let g2 = ggx.g2(cos_o, cos_i.abs());
    let g1 = ggx.g1(cos_o);
    let visible = g1 * cos_oh.max(0.0) * d / cos_o;
    if reflection {
        let value = d * fresnel * g2 / (4.0 * cos_o);
        let pdf = visible / (4.0 * cos_oh) * fresnel;
        return (Vec3::splat(value), pdf);
    }
    let denom = cos_ih + cos_oh / eta;
    if denom == 0.0 {
        return (Vec3::ZERO, 0.0);
    }
    let denom2 = denom * denom;
    let dwh_dwi = cos_ih.abs() / denom2;
    // Radiance is compressed by 1/η² on entering a denser medium.
    let value = d * (1.0 - fresnel) * g2 * (cos_ih * cos_oh).abs() / (cos_o * denom2) / (eta * eta);
    let pdf = visible * dwh_dwi * (1.0 - fresnel);
    (Vec3::splat(value), pdf)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::SplitMix64;
    use std::f32::consts::PI;

    fn random_direction(rng: &mut SplitMix64, n: Vec3) -> Vec3 {
        loop {
            let v = Vec3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            );
            let l = v.length();
            if l > 1e-3 && l <= 1.0 && v.dot(n) > 0.05 * l {
                return v / l;
            }
        }
    }

    fn materials() -> Vec<Bsdf> {
        let albedo = Vec3::new(0.9, 0.5, 0.2);
        let mut out = vec![Bsdf::Diffuse { albedo }];
        for alpha in [0.0, 0.05, 0.3, 0.8] {
            out.push(Bsdf::Plastic {
                albedo,
                ior: 1.5,
                alpha,
            });
            out.push(Bsdf::Metal { f0: albedo, alpha });
            out.push(Bsdf::Dielectric { eta: 1.5, alpha });
            out.push(Bsdf::Dielectric {
                eta: 1.0 / 1.33,
                alpha,
            });
        }
        out
    }

    /// The mean sample weight is the directional albedo; it never exceeds one (energy), and
    /// for the non-delta lobes it agrees with a uniform-sphere integral of `eval`.
    #[test]
    fn samples_agree_with_eval_and_return_no_more_than_arrives() {
        let mut rng = SplitMix64(5);
        let n = Vec3::new(0.3, 0.9, -0.2).normalize();
        for bsdf in materials() {
            for _ in 0..4 {
                let wo = random_direction(&mut rng, n);
                let samples = 100_000;
                let (mut sampled, mut uniform) = (Vec3::ZERO, Vec3::ZERO);
                for _ in 0..samples {
                    let u = (rng.next_f32(), rng.next_f32());
                    if let Some(s) = bsdf.sample(n, wo, rng.next_f32(), u) {
                        // (Transmission carries 1/η² radiance; undo it for energy.)
                        let eta2 = match bsdf {
                            Bsdf::Dielectric { eta, .. } if s.transmitted => eta * eta,
                            _ => 1.0,
                        };
                        sampled += s.weight * eta2;
                        assert!(s.weight.is_finite() && s.pdf > 0.0, "{bsdf:?} {s:?}");
                        if !s.delta {
                            let (value, pdf) = bsdf.eval(n, wo, s.wi);
                            assert!(
                                (pdf / s.pdf - 1.0).abs() < 1e-2,
                                "{bsdf:?}: pdf {pdf} vs {}",
                                s.pdf
                            );
                            assert!((value / pdf - s.weight).abs().max_element() < 1e-2);
                        }
                    }
                    // Uniform over the sphere: ∫ f·|cos| dω ≈ 4π · mean.
                    let z = rng.range(-1.0, 1.0);
                    let phi = rng.range(0.0, TAU);
                    let r = (1.0 - z * z).sqrt();
                    let w = Vec3::new(r * phi.cos(), r * phi.sin(), z);
                    let (value, _) = bsdf.eval(n, wo, w);
                    let eta2 = match bsdf {
                        Bsdf::Dielectric { eta, .. } if w.dot(n) < 0.0 => eta * eta,
                        _ => 1.0,
                    };
                    uniform += value * eta2 * (4.0 * PI);
                }
                let sampled = sampled / samples as f32;
                let uniform = uniform / samples as f32;
                assert!(
                    sampled.max_element() <= 1.01,
                    "{bsdf:?} returns {sampled} at {wo}"
                );
                let delta_part = bsdf.is_delta()
                    || matches!(bsdf, Bsdf::Plastic { alpha, .. } if alpha < SMOOTH_ALPHA);
                // Sharp lobes make the uniform estimate noisy; compare the broad ones.
                let broad = !matches!(bsdf,
                    Bsdf::Metal { alpha, .. } | Bsdf::Dielectric { alpha, .. }
                        | Bsdf::Plastic { alpha, .. } if alpha < 0.25);
                if !delta_part && broad {
                    assert!(
                        (sampled - uniform).abs().max_element() < 0.03,
                        "{bsdf:?} at {wo}: sampled {sampled}, uniform {uniform}"
                    );
                }
            }
        }
    }

    /// A dielectric that absorbs nothing loses nothing, rough or smooth, whichever side: its
    /// sampled weights (without the 1/η² of radiance) average to one but for the energy GGX's
    /// single scattering leaves out at high roughness.
    #[test]
    fn a_dielectric_keeps_its_energy() {
        let mut rng = SplitMix64(9);
        let n = Vec3::Z;
        for (eta, alpha, least) in [(1.5, 0.0, 0.999), (1.0 / 1.5, 0.0, 0.999), (1.5, 0.1, 0.97)] {
            let bsdf = Bsdf::Dielectric { eta, alpha };
            let wo = Vec3::new(0.4, 0.0, 0.9).normalize();
            let samples = 50_000;
            let mut sum = 0.0;
            for _ in 0..samples {
                let u = (rng.next_f32(), rng.next_f32());
                if let Some(s) = bsdf.sample(n, wo, rng.next_f32(), u) {
                    sum += s.weight.x * if s.transmitted { eta * eta } else { 1.0 };
                }
            }
            let mean = sum / samples as f32;
            assert!(
                mean > least && mean < 1.005,
                "eta {eta} alpha {alpha}: {mean}"
            );
        }
    }
}
