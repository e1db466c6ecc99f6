// The path integrator's materials: the twin of crates/metaray/src/bsdf.rs (Lambert, plastic, a
// Schlick conductor and a dielectric, the last three smooth or GGX-rough with visible-normal
// sampling). Directions point away from the surface; `n` is on the side of `wo`.

const BSDF_DIFFUSE: u32 = 0u;
const BSDF_PLASTIC: u32 = 1u;
const BSDF_METAL: u32 = 2u;
const BSDF_DIELECTRIC: u32 = 3u;
const SMOOTH_ALPHA: f32 = 1e-3;
const INV_PI: f32 = 0.31830988;

fn any_orthonormal(n: vec3<f32>) -> mat2x3<f32> {
    // glam's any_orthonormal_pair (Duff et al.).
    let sign = select(-1.0, 1.0, n.z >= 0.0);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    return mat2x3<f32>(
        vec3<f32>(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        vec3<f32>(b, sign + n.y * n.y * a, -n.y),
    );
}

fn cosine_direction(n: vec3<f32>, u: f32, v: f32) -> vec3<f32> {
    let r = sqrt(u);
    let phi = 6.2831855 * v;
    let frame = any_orthonormal(n);
    let z = sqrt(max(1.0 - u, 0.0));
    return normalize(frame[0] * (r * cos(phi)) + frame[1] * (r * sin(phi)) + n * z);
}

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

struct Bsdf {
    kind: u32,
    // The albedo (diffuse, plastic) or the normal-incidence reflectance (metal).
    color: vec3<f32>,
    // Plastic: the coat's index. Dielectric: the far side's index over wo's side's.
    eta: f32,
    alpha: f32,
}

struct BsdfSample {
    found: bool,
    wi: vec3<f32>,
    weight: vec3<f32>,
    pdf: f32,
    delta: bool,
    transmitted: bool,
}

fn no_sample() -> BsdfSample {
    return BsdfSample(false, vec3<f32>(0.0), vec3<f32>(0.0), 0.0, false, false);
}

fn bsdf_is_delta(b: Bsdf) -> bool {
    return (b.kind == BSDF_METAL || b.kind == BSDF_DIELECTRIC) && b.alpha < SMOOTH_ALPHA;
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

fn ggx_d(cos_h: f32, alpha: f32) -> f32 {
    if cos_h <= 0.0 {
        return 0.0;
    }
    let a2 = alpha * alpha;
    let t = cos_h * cos_h * (a2 - 1.0) + 1.0;
    return a2 / (3.14159265 * t * t);
}

fn smith_lambda(cos_in: f32, alpha: f32) -> f32 {
    let cos2 = max(cos_in * cos_in, 1e-12);
    let tan2 = max((1.0 - cos2) / cos2, 0.0);
    return 0.5 * (sqrt(1.0 + alpha * alpha * tan2) - 1.0);
}

fn smith_g1(cos_in: f32, alpha: f32) -> f32 {
    return 1.0 / (1.0 + smith_lambda(cos_in, alpha));
}

fn smith_g2(cos_o: f32, cos_i: f32, alpha: f32) -> f32 {
    return 1.0 / (1.0 + smith_lambda(cos_o, alpha) + smith_lambda(cos_i, alpha));
}

// (f·cos without Fresnel, pdf) of a GGX reflection lobe.
fn ggx_reflection(n: vec3<f32>, wo: vec3<f32>, wi: vec3<f32>, h: vec3<f32>, alpha: f32) -> vec2<f32> {
    let cos_o = dot(n, wo);
    let cos_i = dot(n, wi);
    if cos_o <= 0.0 || cos_i <= 0.0 || dot(wo, h) <= 0.0 {
        return vec2<f32>(0.0);
    }
    let d = ggx_d(dot(n, h), alpha);
    return vec2<f32>(d * smith_g2(cos_o, cos_i, alpha) / (4.0 * cos_o), smith_g1(cos_o, alpha) * d / (4.0 * cos_o));
}

fn ggx_visible_normal(n: vec3<f32>, wo: vec3<f32>, alpha: f32, u0: f32, u1: f32) -> vec3<f32> {
    let frame = any_orthonormal(n);
    let local = vec3<f32>(dot(wo, frame[0]), dot(wo, frame[1]), dot(wo, n));
    let stretched = normalize(vec3<f32>(local.x * alpha, local.y * alpha, local.z));
    let phi = 6.2831855 * u0;
    let z = (1.0 - u1) * (1.0 + stretched.z) - stretched.z;
    let sin_theta = sqrt(clamp(1.0 - z * z, 0.0, 1.0));
    let cap = vec3<f32>(sin_theta * cos(phi), sin_theta * sin(phi), z);
    let h0 = cap + stretched;
    let h = normalize(vec3<f32>(h0.x * alpha, h0.y * alpha, max(h0.z, 0.0)));
    return normalize(frame[0] * h.x + frame[1] * h.y + n * h.z);
}

// The chance of drawing the plastic's coat lobe: its Fresnel share against the base's albedo,
// kept away from 0 and 1 so that neither lobe starves.
fn plastic_coat_probability(albedo: vec3<f32>, ior: f32, cos_o: f32) -> f32 {
    let f = fresnel_dielectric(cos_o, 1.0 / ior);
    let base = (1.0 - f) * max(max(albedo.x, albedo.y), albedo.z);
    return clamp(f / max(f + base, 1e-6), 0.1, 0.9);
}

// The plastic's base term f (without the cosine).
fn plastic_base(albedo: vec3<f32>, ior: f32, cos_o: f32, cos_i: f32) -> vec3<f32> {
    let through = (1.0 - fresnel_dielectric(cos_o, 1.0 / ior)) * (1.0 - fresnel_dielectric(cos_i, 1.0 / ior));
    return albedo * (through * INV_PI);
}

// A rough dielectric's (f·|cos|, pdf), reflection or transmission.
fn rough_dielectric_eval(n: vec3<f32>, wo: vec3<f32>, wi: vec3<f32>, eta: f32, alpha: f32) -> vec4<f32> {
    let cos_o = dot(n, wo);
    let cos_i = dot(n, wi);
    let reflection = cos_i > 0.0;
    let etap = select(eta, 1.0, reflection);
    var h = wi * etap + wo;
    if dot(h, h) == 0.0 {
        return vec4<f32>(0.0);
    }
    h = normalize(h);
    if dot(h, n) < 0.0 {
        h = -h;
    }
    if dot(h, wi) * cos_i < 0.0 || dot(h, wo) * cos_o < 0.0 {
        return vec4<f32>(0.0);
    }
    let cos_oh = dot(wo, h);
    let cos_ih = dot(wi, h);
    let fresnel = fresnel_dielectric(cos_oh, 1.0 / eta);
    let d = ggx_d(dot(h, n), alpha);
    let g2 = smith_g2(cos_o, abs(cos_i), alpha);
    let visible = smith_g1(cos_o, alpha) * max(cos_oh, 0.0) * d / cos_o;
    if reflection {
        return vec4<f32>(vec3<f32>(d * fresnel * g2 / (4.0 * cos_o)), visible / (4.0 * cos_oh) * fresnel);
    }
    let denom = cos_ih + cos_oh / eta;
    if denom == 0.0 {
        return vec4<f32>(0.0);
    }
    let denom2 = denom * denom;
    let value = d * (1.0 - fresnel) * g2 * abs(cos_ih * cos_oh) / (cos_o * denom2) / (eta * eta);
    return vec4<f32>(vec3<f32>(value), visible * (abs(cos_ih) / denom2) * (1.0 - fresnel));
}

// (f(wo, wi)·|n·wi|, pdf), delta lobes excluded.
fn bsdf_eval(b: Bsdf, n: vec3<f32>, wo: vec3<f32>, wi: vec3<f32>) -> vec4<f32> {
    let cos_o = dot(n, wo);
    let cos_i = dot(n, wi);
    if cos_o <= 0.0 {
        return vec4<f32>(0.0);
    }
    if b.kind == BSDF_DIFFUSE {
        if cos_i <= 0.0 {
            return vec4<f32>(0.0);
        }
        return vec4<f32>(b.color * (cos_i * INV_PI), cos_i * INV_PI);
    }
    if b.kind == BSDF_PLASTIC {
        if cos_i <= 0.0 {
            return vec4<f32>(0.0);
        }
        let p_coat = plastic_coat_probability(b.color, b.eta, cos_o);
        var value = plastic_base(b.color, b.eta, cos_o, cos_i) * cos_i;
        var pdf = (1.0 - p_coat) * cos_i * INV_PI;
        if b.alpha >= SMOOTH_ALPHA {
            let h = normalize(wo + wi);
            let fresnel = fresnel_dielectric(dot(wo, h), 1.0 / b.eta);
            let spec = ggx_reflection(n, wo, wi, h, b.alpha);
            value += vec3<f32>(spec.x * fresnel);
            pdf += p_coat * spec.y;
        }
        return vec4<f32>(value, pdf);
    }
    if b.kind == BSDF_METAL {
        if b.alpha < SMOOTH_ALPHA || cos_i <= 0.0 {
            return vec4<f32>(0.0);
        }
        let h = normalize(wo + wi);
        let spec = ggx_reflection(n, wo, wi, h, b.alpha);
        return vec4<f32>(schlick_conductor(b.color, dot(wo, h)) * spec.x, spec.y);
    }
    if b.alpha < SMOOTH_ALPHA || cos_i == 0.0 {
        return vec4<f32>(0.0);
    }
    return rough_dielectric_eval(n, wo, wi, b.eta, b.alpha);
}

fn bsdf_sample(b: Bsdf, n: vec3<f32>, wo: vec3<f32>, u_lobe: f32, u0: f32, u1: f32) -> BsdfSample {
    let cos_o = dot(n, wo);
    if cos_o <= 0.0 {
        return no_sample();
    }
    if b.kind == BSDF_DIFFUSE {
        let wi = cosine_direction(n, u0, u1);
        let pdf = max(dot(n, wi), 0.0) * INV_PI;
        if pdf <= 0.0 {
            return no_sample();
        }
        return BsdfSample(true, wi, b.color, pdf, false, false);
    }
    if b.kind == BSDF_PLASTIC {
        let p_coat = plastic_coat_probability(b.color, b.eta, cos_o);
        var wi: vec3<f32>;
        if u_lobe < p_coat {
            if b.alpha < SMOOTH_ALPHA {
                let f = fresnel_dielectric(cos_o, 1.0 / b.eta);
                return BsdfSample(true, mirror_about(wo, n), vec3<f32>(f / p_coat), p_coat, true, false);
            }
            wi = mirror_about(wo, ggx_visible_normal(n, wo, b.alpha, u0, u1));
            if dot(n, wi) <= 0.0 {
                return no_sample();
            }
        } else {
            wi = cosine_direction(n, u0, u1);
        }
        let e = bsdf_eval(b, n, wo, wi);
        if e.w <= 0.0 {
            return no_sample();
        }
        return BsdfSample(true, wi, e.xyz / e.w, e.w, false, false);
    }
    if b.kind == BSDF_METAL {
        if b.alpha < SMOOTH_ALPHA {
            return BsdfSample(true, mirror_about(wo, n), schlick_conductor(b.color, cos_o), 1.0, true, false);
        }
        let h = ggx_visible_normal(n, wo, b.alpha, u0, u1);
        let wi = mirror_about(wo, h);
        let cos_i = dot(n, wi);
        if cos_i <= 0.0 {
            return no_sample();
        }
        let g = smith_g2(cos_o, cos_i, b.alpha) / smith_g1(cos_o, b.alpha);
        let spec = ggx_reflection(n, wo, wi, h, b.alpha);
        return BsdfSample(true, wi, schlick_conductor(b.color, dot(wo, h)) * g, spec.y, false, false);
    }
    let is_smooth = b.alpha < SMOOTH_ALPHA;
    var h = n;
    if !is_smooth {
        h = ggx_visible_normal(n, wo, b.alpha, u0, u1);
    }
    let cos_oh = dot(wo, h);
    if cos_oh <= 0.0 {
        return no_sample();
    }
    let reflectance = fresnel_dielectric(cos_oh, 1.0 / b.eta);
    let refracted = refract_about(wo, h, b.eta);
    let transmitted = refracted.w != 0.0 && u_lobe >= reflectance;
    var wi = mirror_about(wo, h);
    if transmitted {
        wi = refracted.xyz;
    }
    if (dot(n, wi) > 0.0) == transmitted {
        return no_sample();
    }
    if is_smooth {
        if transmitted {
            return BsdfSample(true, wi, vec3<f32>(1.0 / (b.eta * b.eta)), 1.0 - reflectance, true, true);
        }
        return BsdfSample(true, wi, vec3<f32>(1.0), reflectance, true, false);
    }
    let e = rough_dielectric_eval(n, wo, wi, b.eta, b.alpha);
    if e.w <= 0.0 {
        return no_sample();
    }
    return BsdfSample(true, wi, e.xyz / e.w, e.w, false, transmitted);
}
