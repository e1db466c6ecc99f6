// The path integrator's materials: the twin of crates/metaray/src/shading/bsdf.rs (Lambert, plastic, a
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
    let g = Ggx(alpha);
    let d = ggx_d(g, dot(h, n));
    let g2 = ggx_g2(g, cos_o, abs(cos_i));
    let visible = ggx_g1(g, cos_o) * max(cos_oh, 0.0) * d / cos_o;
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
            let spec = ggx_reflection(Ggx(b.alpha), n, wo, wi, h);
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
        let spec = ggx_reflection(Ggx(b.alpha), n, wo, wi, h);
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
            wi = mirror_about(wo, ggx_visible_normal(Ggx(b.alpha), n, wo, u0, u1));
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
        let h = ggx_visible_normal(Ggx(b.alpha), n, wo, u0, u1);
        let wi = mirror_about(wo, h);
        let cos_i = dot(n, wi);
        if cos_i <= 0.0 {
            return no_sample();
        }
        let g = ggx_g2(Ggx(b.alpha), cos_o, cos_i) / ggx_g1(Ggx(b.alpha), cos_o);
        let spec = ggx_reflection(Ggx(b.alpha), n, wo, wi, h);
        return BsdfSample(true, wi, schlick_conductor(b.color, dot(wo, h)) * g, spec.y, false, false);
    }
    let is_smooth = b.alpha < SMOOTH_ALPHA;
    var h = n;
    if !is_smooth {
        h = ggx_visible_normal(Ggx(b.alpha), n, wo, u0, u1);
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
