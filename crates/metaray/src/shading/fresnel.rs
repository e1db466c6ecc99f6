//! Fresnel reflectance and the mirror and refraction directions about a normal: what the
//! smooth lobes and the microfacets of [`super::bsdf`] share. Twins in shaders/fresnel.wgsl.

use glam::Vec3;

/// `wo` mirrored about `h`.
pub fn mirror_about(wo: Vec3, h: Vec3) -> Vec3 {
    2.0 * wo.dot(h) * h - wo
}

/// `wo` refracted through a surface of normal `h` (on wo's side) into a medium `eta` times
/// denser; `None` under total internal reflection.
pub fn refract_about(wo: Vec3, h: Vec3, eta: f32) -> Option<Vec3> {
    let cos_o = wo.dot(h);
    let sin2_t = (1.0 - cos_o * cos_o).max(0.0) / (eta * eta);
    if sin2_t >= 1.0 {
        return None;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    Some((-wo / eta + h * (cos_o / eta - cos_t)).normalize())
}

/// The unpolarised Fresnel reflectance of a dielectric interface for the cosine `cos_i` on the
/// incoming side and `eta` = n_incoming / n_transmitted (1 under total internal reflection).
pub fn fresnel_dielectric(cos_i: f32, eta: f32) -> f32 {
    let cos_i = cos_i.clamp(0.0, 1.0);
    let sin2_t = eta * eta * (1.0 - cos_i * cos_i);
    if sin2_t >= 1.0 {
        return 1.0;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    let s = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    let p = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    0.5 * (s * s + p * p)
}

/// Schlick's Fresnel for a conductor of normal-incidence reflectance `f0`.
pub fn schlick_conductor(f0: Vec3, cos: f32) -> Vec3 {
    let m = (1.0 - cos.clamp(0.0, 1.0)).powi(5);
    f0 + (Vec3::ONE - f0) * m
}
