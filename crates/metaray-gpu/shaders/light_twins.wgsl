// Test entry point: the sphere-light functions of light.wgsl run on given inputs, so that
// crates/metaray-gpu/tests/bsdf_twins.rs compares each with its Rust twin in
// crates/metaray/src/light/sphere.rs. Appended to common.wgsl, bsdf.wgsl and light.wgsl in tests only.

// One case: a light, a point to see it from, a ray, and two uniform numbers. Keep in sync with
// `LightCase` in tests/bsdf_twins.rs.
struct LightCase {
    p: vec3<f32>,
    light: u32,
    origin: vec3<f32>,
    u0: f32,
    direction: vec3<f32>,
    u1: f32,
}

const LIGHT_TWIN_OUTPUTS: u32 = 3u;

@group(1) @binding(0) var<storage, read> light_cases: array<LightCase>;
@group(1) @binding(1) var<storage, read_write> twin_out: array<vec4<f32>>;

// Per case, LIGHT_TWIN_OUTPUTS vec4s: 0 sphere_entry along the ray, light_cone and
// sphere_light_pdf from p; 1 sample_sphere_light's direction and pdf; 2 its distance and whether
// it found one, and the light pick_sphere_light draws among all lights with u0 and its
// probability.
@compute @workgroup_size(64)
fn twin_light(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&light_cases) {
        return;
    }
    let c = light_cases[i];
    let at = i * LIGHT_TWIN_OUTPUTS;
    twin_out[at] = vec4<f32>(
        sphere_entry(c.light, make_ray(c.origin, c.direction)),
        light_cone(c.light, c.p),
        sphere_light_pdf(c.light, c.p),
        0.0,
    );
    let s = sample_sphere_light(c.light, c.p, c.u0, c.u1);
    twin_out[at + 1u] = vec4<f32>(s.direction, s.pdf);
    let pick = pick_sphere_light(0u, arrayLength(&lights), c.u0);
    twin_out[at + 2u] = vec4<f32>(s.distance, select(0.0, 1.0, s.found), f32(pick.index), pick.probability);
}
