// Fresnel reflectance and the mirror and refraction directions about a normal: the twin of
// crates/metaray/src/shading/fresnel.rs.

fn fresnel_dielectric(cos_i_in: f32, eta: f32) -> f32 {
    let cos_i = clamp(cos_i_in, 0.0, 1.0);
    let sin2_t = eta * eta * (1.0 - cos_i * cos_i);
    if sin2_t >= 1.0 {
        return 1.0;
    }
    let cos_t = sqrt(1.0 - sin2_t);
    let s = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    let p = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    return 0.5 * (s * s + p * p);
}

fn mirror_about(wo: vec3<f32>, h: vec3<f32>) -> vec3<f32> {
    return 2.0 * dot(wo, h) * h - wo;
}

// `wo` refracted through normal `h` into a medium `eta` times denser; w = 0 under total
// internal reflection.
fn refract_about(wo: vec3<f32>, h: vec3<f32>, eta: f32) -> vec4<f32> {
    let cos_o = dot(wo, h);
    let sin2_t = max(1.0 - cos_o * cos_o, 0.0) / (eta * eta);
    if sin2_t >= 1.0 {
        return vec4<f32>(0.0);
    }
    let cos_t = sqrt(1.0 - sin2_t);
    return vec4<f32>(normalize(-wo / eta + h * (cos_o / eta - cos_t)), 1.0);
}

fn schlick_conductor(f0: vec3<f32>, cos_in: f32) -> vec3<f32> {
    let m = pow(1.0 - clamp(cos_in, 0.0, 1.0), 5.0);
    return f0 + (vec3<f32>(1.0) - f0) * m;
}
