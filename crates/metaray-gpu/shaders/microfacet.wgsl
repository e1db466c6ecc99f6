// GGX microfacets with Smith's height-correlated masking: the twin of
// crates/metaray/src/shading/microfacet.rs, whose method `Ggx::d` is `ggx_d(g, …)` here.

struct Ggx {
    alpha: f32,
}

fn ggx_d(g: Ggx, cos_h: f32) -> f32 {
    let alpha = g.alpha;
    if cos_h <= 0.0 {
        return 0.0;
    }
    let a2 = alpha * alpha;
    let t = cos_h * cos_h * (a2 - 1.0) + 1.0;
    return a2 / (3.14159265 * t * t);
}

fn ggx_lambda(g: Ggx, cos_in: f32) -> f32 {
    let alpha = g.alpha;
    let cos2 = max(cos_in * cos_in, 1e-12);
    let tan2 = max((1.0 - cos2) / cos2, 0.0);
    return 0.5 * (sqrt(1.0 + alpha * alpha * tan2) - 1.0);
}

fn ggx_g1(g: Ggx, cos_in: f32) -> f32 {
    return 1.0 / (1.0 + ggx_lambda(g, cos_in));
}

fn ggx_g2(g: Ggx, cos_o: f32, cos_i: f32) -> f32 {
    return 1.0 / (1.0 + ggx_lambda(g, cos_o) + ggx_lambda(g, cos_i));
}

// (f·cos without Fresnel, pdf) of a GGX reflection lobe.
fn ggx_reflection(g: Ggx, n: vec3<f32>, wo: vec3<f32>, wi: vec3<f32>, h: vec3<f32>) -> vec2<f32> {
    let cos_o = dot(n, wo);
    let cos_i = dot(n, wi);
    if cos_o <= 0.0 || cos_i <= 0.0 || dot(wo, h) <= 0.0 {
        return vec2<f32>(0.0);
    }
    let d = ggx_d(g, dot(n, h));
    return vec2<f32>(d * ggx_g2(g, cos_o, cos_i) / (4.0 * cos_o), ggx_g1(g, cos_o) * d / (4.0 * cos_o));
}

fn ggx_visible_normal(g: Ggx, n: vec3<f32>, wo: vec3<f32>, u0: f32, u1: f32) -> vec3<f32> {
    let alpha = g.alpha;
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
