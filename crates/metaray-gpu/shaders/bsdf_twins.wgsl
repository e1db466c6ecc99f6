// Test entry points: each function of fresnel.wgsl, microfacet.wgsl, bsdf.wgsl and
// environment.wgsl run on given inputs, so that crates/metaray-gpu/tests/bsdf_twins.rs compares
// each with its Rust twin in crates/metaray/src/shading/ and light/environment.rs one by one. Appended
// to those shaders in tests only.

// The trace shader's loop counter, which environment.wgsl's searches count into.
var<private> loop_iterations: u32;

// One case: a material, a shading normal, two directions and three uniform numbers.
// Keep in sync with `BsdfCase` in tests/bsdf_twins.rs.
struct BsdfCase {
    n: vec3<f32>,
    kind: u32,
    wo: vec3<f32>,
    eta: f32,
    wi: vec3<f32>,
    alpha: f32,
    color: vec3<f32>,
    u_lobe: f32,
    u0: f32,
    u1: f32,
    _pad0: f32,
    _pad1: f32,
}

// The vec4s each case writes (see twin_bsdf).
const BSDF_TWIN_OUTPUTS: u32 = 10u;

@group(1) @binding(0) var<storage, read> bsdf_cases: array<BsdfCase>;
@group(1) @binding(1) var<storage, read_write> twin_out: array<vec4<f32>>;

fn flag(b: bool) -> f32 {
    return select(0.0, 1.0, b);
}

// Per case, BSDF_TWIN_OUTPUTS vec4s:
// 0 bsdf_eval; 1 bsdf_sample's wi and pdf; 2 its weight and flags (found + 2 delta +
// 4 transmitted); 3 fresnel_dielectric(cos_o, eta), ggx_d(n·h), ggx_g1(cos_o),
// ggx_g2(cos_o, |cos_i|); 4 ggx_visible_normal and plastic_coat_probability;
// 5 cosine_direction and ggx_lambda(cos_o); 6 schlick_conductor(color, cos_o) and
// bsdf_is_delta; 7 plastic_base(color, eta, cos_o, |cos_i|) and ggx_reflection's pdf;
// 8 refract_about(wo, n, eta); 9 mirror_about(wo, n), ggx_reflection's value;
// rough_dielectric_eval is compared through bsdf_eval.
@compute @workgroup_size(64)
fn twin_bsdf(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&bsdf_cases) {
        return;
    }
    let c = bsdf_cases[i];
    let b = Bsdf(c.kind, c.color, c.eta, c.alpha);
    let cos_o = dot(c.n, c.wo);
    let cos_i = abs(dot(c.n, c.wi));
    let h = normalize(c.wo + c.wi);
    let g = Ggx(c.alpha);
    let at = i * BSDF_TWIN_OUTPUTS;
    twin_out[at] = bsdf_eval(b, c.n, c.wo, c.wi);
    let s = bsdf_sample(b, c.n, c.wo, c.u_lobe, c.u0, c.u1);
    twin_out[at + 1u] = vec4<f32>(s.wi, s.pdf);
    twin_out[at + 2u] = vec4<f32>(s.weight, flag(s.found) + 2.0 * flag(s.delta) + 4.0 * flag(s.transmitted));
    twin_out[at + 3u] = vec4<f32>(
        fresnel_dielectric(cos_o, c.eta),
        ggx_d(g, dot(c.n, h)),
        ggx_g1(g, cos_o),
        ggx_g2(g, cos_o, cos_i),
    );
    twin_out[at + 4u] = vec4<f32>(ggx_visible_normal(g, c.n, c.wo, c.u0, c.u1), plastic_coat_probability(c.color, c.eta, cos_o));
    twin_out[at + 5u] = vec4<f32>(cosine_direction(c.n, c.u0, c.u1), ggx_lambda(g, cos_o));
    twin_out[at + 6u] = vec4<f32>(schlick_conductor(c.color, cos_o), flag(bsdf_is_delta(b)));
    let reflection = ggx_reflection(g, c.n, c.wo, c.wi, h);
    twin_out[at + 7u] = vec4<f32>(plastic_base(c.color, c.eta, cos_o, cos_i), reflection.y);
    twin_out[at + 8u] = refract_about(c.wo, c.n, c.eta);
    twin_out[at + 9u] = vec4<f32>(mirror_about(c.wo, c.n), reflection.x);
}

// One environment case: a direction and two uniform numbers. Keep in sync with
// `EnvironmentCase` in tests/bsdf_twins.rs.
struct EnvironmentCase {
    direction: vec3<f32>,
    u: f32,
    v: f32,
    _pad0: f32,
    _pad1: f32,
    _pad2: f32,
}

const ENVIRONMENT_TWIN_OUTPUTS: u32 = 4u;

@group(1) @binding(2) var<storage, read> environment_cases: array<EnvironmentCase>;

// Per case, ENVIRONMENT_TWIN_OUTPUTS vec4s: 0 environment_radiance and environment_pdf of the
// direction; 1 environment_sample(u, v); 2 direction_to_uv of the direction and the
// uv_to_direction of (u, v)'s x; 3 the rest of that direction.
@compute @workgroup_size(64)
fn twin_environment(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&environment_cases) {
        return;
    }
    let c = environment_cases[i];
    let at = i * ENVIRONMENT_TWIN_OUTPUTS;
    twin_out[at] = vec4<f32>(environment_radiance(c.direction), environment_pdf(c.direction));
    twin_out[at + 1u] = environment_sample(c.u, c.v);
    let d = uv_to_direction(vec2<f32>(c.u, c.v));
    twin_out[at + 2u] = vec4<f32>(direction_to_uv(c.direction), d.x, d.y);
    twin_out[at + 3u] = vec4<f32>(d.z, 0.0, 0.0, 0.0);
}
