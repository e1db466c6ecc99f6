//! The path tracer's materials, environment map and sphere lights in WGSL against their Rust
//! twins, one function at a time: every evaluation and sampling function of `shaders/bsdf.wgsl`
//! (twin of `metaray::bsdf`), `shaders/environment.wgsl` (twin of `metaray::light::environment`) and
//! `shaders/light.wgsl` (twin of `metaray::light`) run at seeded normals, directions,
//! roughnesses, points and uniform numbers, in every material, through the entry points of
//! `shaders/bsdf_twins.wgsl` and `shaders/light_twins.wgsl`. Runs on whatever adapter there is (llvmpipe in
//! CI); skipped only when there is none, unless METARAY_REQUIRE_GPU is set.

use bytemuck::{Pod, Zeroable};
use glam::Vec3;
use metaray::light::environment::{direction_to_uv, uv_to_direction, EnvironmentMap};
use metaray::random::SplitMix64;
use metaray::shading::bsdf::{self, Bsdf};
use metaray::shading::fresnel;
use metaray::shading::microfacet::Ggx;
use metaray_gpu::{AdapterChoice, GpuContext};

mod common;
use common::storage;

const SHADER: &str = concat!(
    include_str!("../shaders/fresnel.wgsl"),
    include_str!("../shaders/microfacet.wgsl"),
    include_str!("../shaders/bsdf.wgsl"),
    include_str!("../shaders/environment.wgsl"),
    include_str!("../shaders/bsdf_twins.wgsl"),
);

/// The harness of the sphere lights: light.wgsl reads the lights buffer and rays of common.wgsl.
const LIGHT_SHADER: &str = concat!(
    include_str!("../shaders/common.wgsl"),
    include_str!("../shaders/fresnel.wgsl"),
    include_str!("../shaders/microfacet.wgsl"),
    include_str!("../shaders/bsdf.wgsl"),
    include_str!("../shaders/light.wgsl"),
    include_str!("../shaders/light_twins.wgsl"),
);

/// `LightCase` of `shaders/light_twins.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct LightCase {
    p: [f32; 3],
    light: u32,
    origin: [f32; 3],
    u0: f32,
    direction: [f32; 3],
    u1: f32,
}

/// `BsdfCase` of `shaders/bsdf_twins.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct BsdfCase {
    n: [f32; 3],
    kind: u32,
    wo: [f32; 3],
    eta: f32,
    wi: [f32; 3],
    alpha: f32,
    color: [f32; 3],
    u_lobe: f32,
    u0: f32,
    u1: f32,
    pad: [f32; 2],
}

/// `EnvironmentCase` of `shaders/bsdf_twins.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct EnvironmentCase {
    direction: [f32; 3],
    u: f32,
    v: f32,
    pad: [f32; 3],
}

const BSDF_OUTPUTS: usize = 10;
const ENVIRONMENT_OUTPUTS: usize = 4;
const LIGHT_OUTPUTS: usize = 3;

/// The WGSL material codes (`BSDF_*` in bsdf.wgsl) and the Rust variant they stand for.
fn rust_bsdf(case: &BsdfCase) -> Bsdf {
    let color = Vec3::from(case.color);
    match case.kind {
        0 => Bsdf::Diffuse { albedo: color },
        1 => Bsdf::Plastic {
            albedo: color,
            ior: case.eta,
            alpha: case.alpha,
        },
        2 => Bsdf::Metal {
            f0: color,
            alpha: case.alpha,
        },
        _ => Bsdf::Dielectric {
            eta: case.eta,
            alpha: case.alpha,
        },
    }
}

fn unit(rng: &mut SplitMix64) -> Vec3 {
    let z = rng.range(-1.0, 1.0);
    let phi = rng.range(0.0, std::f32::consts::TAU);
    let r = (1.0 - z * z).max(0.0).sqrt();
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// Seeded cases: every material, smooth, sharp (roughness 0.05), medium and broad lobes, glass
/// seen from outside and from inside.
fn bsdf_cases(seed: u64, count: usize) -> Vec<BsdfCase> {
    let mut rng = SplitMix64(seed);
    (0..count)
        .map(|k| {
            let n = unit(&mut rng);
            let mut wo = unit(&mut rng);
            if wo.dot(n) < 0.0 {
                wo = -wo;
            }
            let roughness = [0.0, 0.05, 0.3, 0.5, 0.7][k % 5];
            let kind = ((k / 5) % 4) as u32;
            let eta = match kind {
                3 if k % 2 == 0 => 1.0 / 1.33,
                _ => 1.5,
            };
            BsdfCase {
                n: n.to_array(),
                kind,
                wo: wo.to_array(),
                eta,
                wi: unit(&mut rng).to_array(),
                alpha: bsdf::alpha_of(roughness),
                color: [rng.next_f32(), rng.next_f32(), rng.next_f32()],
                u_lobe: rng.next_f32(),
                u0: rng.next_f32(),
                u1: rng.next_f32(),
                pad: [0.0; 2],
            }
        })
        .collect()
}

/// Runs `entry_point` of `shader` with `group0` (the environment or lights buffer at its
/// binding, or nothing) and the cases at `case_binding` of group 1 (the output at binding 1);
/// returns `outputs` vec4s a case.
#[expect(
    clippy::too_many_arguments,
    reason = "the harness, its entry point, its bindings and the shape of its output"
)]
fn run_on_device(
    ctx: &GpuContext,
    shader: &str,
    entry_point: &str,
    group0: &[(u32, &wgpu::Buffer)],
    cases: &wgpu::Buffer,
    case_binding: u32,
    count: usize,
    outputs: usize,
) -> Vec<[f32; 4]> {
    common::run_entry_point(
        ctx,
        shader,
        entry_point,
        group0,
        &[(case_binding, cases)],
        (1, count * outputs),
        count,
    )
}

/// The device, or `None` (skipped) when this machine has no adapter at all.
fn context() -> Option<GpuContext> {
    match GpuContext::new(AdapterChoice::Any) {
        Ok(ctx) => Some(ctx),
        Err(e) if std::env::var_os("METARAY_REQUIRE_GPU").is_none() => {
            eprintln!("skipped: {e}");
            None
        }
        Err(e) => panic!("METARAY_REQUIRE_GPU is set but {e}"),
    }
}

/// Whether `a` and `b` agree to `relative` of their size (or `absolute` near zero).
fn close(a: f32, b: f32, relative: f32, absolute: f32) -> bool {
    (a - b).abs() <= absolute + relative * a.abs().max(b.abs())
}

/// Compares named values of one case, collecting the misfits.
struct Misfits(Vec<String>);

impl Misfits {
    fn check(&mut self, case: usize, what: &str, cpu: &[f32], gpu: &[f32], relative: f32) {
        let agree = cpu
            .iter()
            .zip(gpu)
            .all(|(&a, &b)| close(a, b, relative, 2e-5) || (a.is_nan() && b.is_nan()));
        if !agree {
            self.0
                .push(format!("case {case}: {what}: cpu {cpu:?}, gpu {gpu:?}"));
        }
    }
}

#[test]
fn bsdf_functions_match_their_rust_twins() {
    let Some(ctx) = context() else { return };
    let cases = bsdf_cases(11, 4000);
    let buffer = storage(&ctx, "bsdf cases", bytemuck::cast_slice(&cases));
    let out = run_on_device(
        &ctx,
        SHADER,
        "twin_bsdf",
        &[],
        &buffer,
        0,
        cases.len(),
        BSDF_OUTPUTS,
    );
    let mut misfits = Misfits(Vec::new());
    let mut sampled = [0usize; 4];
    for (k, case) in cases.iter().enumerate() {
        let gpu = &out[k * BSDF_OUTPUTS..(k + 1) * BSDF_OUTPUTS];
        let b = rust_bsdf(case);
        let (n, wo, wi) = (Vec3::from(case.n), Vec3::from(case.wo), Vec3::from(case.wi));
        let (cos_o, cos_i) = (n.dot(wo), n.dot(wi).abs());
        let h = (wo + wi).normalize();
        let ggx = Ggx { alpha: case.alpha };
        // A sharp lobe's density at its peak turns the last bit of a direction into percents
        // (D ∝ 1/(α² + tan²θ)² at α = 0.0025): a sampled direction's pdf and weight there
        // agree to 10 %, its other values as closely as the broad lobes'.
        let sharp = case.alpha > 0.0 && case.alpha < 0.01;
        let rel = 1e-4;
        let sampled_rel = if sharp { 0.1 } else { rel };
        let (f, pdf) = b.eval(n, wo, wi);
        misfits.check(k, "eval", &[f.x, f.y, f.z, pdf], &gpu[0], rel);
        match b.sample(n, wo, case.u_lobe, (case.u0, case.u1)) {
            Some(s) => {
                sampled[case.kind as usize] += 1;
                let flags = 1.0
                    + 2.0 * f32::from(u8::from(s.delta))
                    + 4.0 * f32::from(u8::from(s.transmitted));
                misfits.check(k, "sample wi", &s.wi.to_array(), &gpu[1][..3], rel);
                misfits.check(k, "sample pdf", &[s.pdf], &gpu[1][3..], sampled_rel);
                misfits.check(
                    k,
                    "sample weight",
                    &s.weight.to_array(),
                    &gpu[2][..3],
                    sampled_rel,
                );
                misfits.check(k, "sample flags", &[flags], &gpu[2][3..], 0.0);
            }
            None => misfits.check(k, "sample (none)", &[0.0], &gpu[2][3..], 0.0),
        }
        misfits.check(
            k,
            "fresnel_dielectric, ggx_d, ggx_g1, ggx_g2",
            &[
                fresnel::fresnel_dielectric(cos_o, case.eta),
                ggx.d(n.dot(h)),
                ggx.g1(cos_o),
                ggx.g2(cos_o, cos_i),
            ],
            &gpu[3],
            rel,
        );
        let color = Vec3::from(case.color);
        let m = ggx.visible_normal(n, wo, (case.u0, case.u1));
        misfits.check(
            k,
            "ggx_visible_normal, plastic_coat_probability",
            &[
                m.x,
                m.y,
                m.z,
                bsdf::plastic_coat_probability(color, case.eta, cos_o),
            ],
            &gpu[4],
            rel,
        );
        let c = bsdf::cosine_direction(n, case.u0, case.u1);
        misfits.check(
            k,
            "cosine_direction, ggx_lambda",
            &[c.x, c.y, c.z, ggx.lambda(cos_o)],
            &gpu[5],
            rel,
        );
        let s = fresnel::schlick_conductor(color, cos_o);
        misfits.check(
            k,
            "schlick_conductor, is_delta",
            &[s.x, s.y, s.z, f32::from(u8::from(b.is_delta()))],
            &gpu[6],
            rel,
        );
        let base = bsdf::plastic_base(color, case.eta, cos_o, cos_i);
        let (value, reflection_pdf) = ggx.reflection(n, wo, wi, h);
        misfits.check(
            k,
            "plastic_base, ggx_reflection pdf",
            &[base.x, base.y, base.z, reflection_pdf],
            &gpu[7],
            rel,
        );
        let refracted =
            fresnel::refract_about(wo, n, case.eta).map_or([0.0; 4], |r| [r.x, r.y, r.z, 1.0]);
        misfits.check(k, "refract_about", &refracted, &gpu[8], rel);
        let r = fresnel::mirror_about(wo, n);
        misfits.check(
            k,
            "mirror_about, ggx_reflection value",
            &[r.x, r.y, r.z, value],
            &gpu[9],
            rel,
        );
    }
    println!(
        "bsdf twins: {} cases ({sampled:?} sampled per material), {} misfits",
        cases.len(),
        misfits.0.len()
    );
    for m in &misfits.0 {
        println!("{m}");
    }
    assert!(
        sampled.iter().all(|&s| s > 300),
        "too few samples: {sampled:?}"
    );
    assert!(
        misfits.0.is_empty(),
        "{} misfits, the first: {:#?}",
        misfits.0.len(),
        &misfits.0[..misfits.0.len().min(8)]
    );
}

/// A map with a bright sun and a gradient, odd sizes so that rows and columns differ.
fn test_map() -> EnvironmentMap {
    let (width, height) = (37, 19);
    let texels = (0..width * height)
        .map(|k| {
            let (i, j) = (k % width, k / width);
            if (22..24).contains(&i) && (5..7).contains(&j) {
                Vec3::new(300.0, 280.0, 250.0)
            } else {
                Vec3::new(0.3 + 0.01 * i as f32, 0.4, 0.6) * (1.0 - j as f32 / height as f32)
            }
        })
        .collect();
    EnvironmentMap::new(width, height, texels, "twin.exr".as_ref()).unwrap()
}

#[test]
fn environment_functions_match_their_rust_twins() {
    let Some(ctx) = context() else { return };
    let map = test_map();
    let mut rng = SplitMix64(12);
    let cases: Vec<EnvironmentCase> = (0..4000)
        .map(|_| EnvironmentCase {
            direction: unit(&mut rng).to_array(),
            u: rng.next_f32(),
            v: rng.next_f32(),
            pad: [0.0; 3],
        })
        .collect();
    let packed = map.packed();
    let environment = storage(&ctx, "environment", bytemuck::cast_slice(&packed));
    let buffer = storage(&ctx, "environment cases", bytemuck::cast_slice(&cases));
    // The environment is binding 10 of group 0, as in the path shader.
    let out = run_on_device(
        &ctx,
        SHADER,
        "twin_environment",
        &[(10, &environment)],
        &buffer,
        2,
        cases.len(),
        ENVIRONMENT_OUTPUTS,
    );
    let mut misfits = Misfits(Vec::new());
    for (k, case) in cases.iter().enumerate() {
        let gpu = &out[k * ENVIRONMENT_OUTPUTS..(k + 1) * ENVIRONMENT_OUTPUTS];
        let d = Vec3::from(case.direction);
        let radiance = map.radiance(d);
        misfits.check(
            k,
            "radiance, pdf",
            &[radiance.x, radiance.y, radiance.z, map.pdf(d)],
            &gpu[0],
            5e-3,
        );
        match map.sample(case.u, case.v) {
            Some(s) => misfits.check(
                k,
                "sample",
                &[s.direction.x, s.direction.y, s.direction.z, s.pdf],
                &gpu[1],
                1e-3,
            ),
            None => misfits.check(k, "sample (none)", &[0.0], &gpu[1][3..], 0.0),
        }
        let (u, v) = direction_to_uv(d);
        let back = uv_to_direction(case.u, case.v);
        misfits.check(
            k,
            "direction_to_uv, uv_to_direction",
            &[u, v, back.x, back.y, back.z],
            &[gpu[2][0], gpu[2][1], gpu[2][2], gpu[2][3], gpu[3][0]],
            1e-4,
        );
    }
    // A direction on a texel's edge may round into the neighbour on one side only: a few such
    // cases are allowed, not more.
    println!(
        "environment twins: {} cases, {} misfits",
        cases.len(),
        misfits.0.len()
    );
    for m in &misfits.0 {
        println!("{m}");
    }
    assert!(
        misfits.0.len() <= cases.len() / 500,
        "{} misfits, the first: {:#?}",
        misfits.0.len(),
        &misfits.0[..misfits.0.len().min(8)]
    );
}

#[test]
fn sphere_light_functions_match_their_rust_twins() {
    use metaray::light::sphere::{
        light_cone, pick_probabilities, pick_sphere_light, sample_sphere_light, sphere_entry,
        sphere_light_pdf,
    };
    use metaray::scene::SphereLight;
    use metaray_gpu::layout::GpuLight;
    let Some(ctx) = context() else { return };
    let mut rng = SplitMix64(13);
    // Near and far, small and large lights (a point may lie inside one).
    let lights: Vec<SphereLight> = (0..8)
        .map(|k| SphereLight {
            center: unit(&mut rng) * rng.range(0.0, 20.0),
            radius: [0.01, 0.3, 1.0, 4.0][k % 4],
            // One black light, never drawn.
            radiance: [Vec3::ONE, Vec3::new(5.0, 0.1, 0.0), Vec3::ZERO][k % 3],
        })
        .collect();
    let picks = pick_probabilities(&lights);
    let gpu_lights: Vec<GpuLight> = lights
        .iter()
        .zip(&picks)
        .map(|(l, &pick)| GpuLight {
            position: l.center.to_array(),
            pad0: l.radius,
            intensity: l.radiance.to_array(),
            pick,
        })
        .collect();
    let cases: Vec<LightCase> = (0..4000)
        .map(|k| {
            let light = (k % lights.len()) as u32;
            let center = lights[light as usize].center;
            let origin = unit(&mut rng) * rng.range(0.0, 25.0);
            // Rays aimed near the light, so that most meet it.
            let direction = center + unit(&mut rng) * rng.range(0.0, 5.0) - origin;
            LightCase {
                p: (unit(&mut rng) * rng.range(0.0, 25.0)).to_array(),
                light,
                origin: origin.to_array(),
                u0: rng.next_f32(),
                direction: direction.to_array(),
                u1: rng.next_f32(),
            }
        })
        .collect();
    let lights_buffer = storage(&ctx, "lights", bytemuck::cast_slice(&gpu_lights));
    let buffer = storage(&ctx, "light cases", bytemuck::cast_slice(&cases));
    // The lights are binding 5 of group 0, as in the path shader.
    let out = run_on_device(
        &ctx,
        LIGHT_SHADER,
        "twin_light",
        &[(5, &lights_buffer)],
        &buffer,
        0,
        cases.len(),
        LIGHT_OUTPUTS,
    );
    let mut misfits = Misfits(Vec::new());
    let mut sampled = 0;
    for (k, case) in cases.iter().enumerate() {
        let gpu = &out[k * LIGHT_OUTPUTS..(k + 1) * LIGHT_OUTPUTS];
        let light = &lights[case.light as usize];
        let p = Vec3::from(case.p);
        let ray = metaray::geometry::Ray::new(Vec3::from(case.origin), Vec3::from(case.direction));
        // (WGSL's "none" is T_INFINITY for a distance, 0 for a cone.)
        let entry = sphere_entry(light, &ray).unwrap_or(3.0e38);
        let cone = light_cone(light, p).map_or(0.0, |(_, _, one_minus_cos)| one_minus_cos);
        misfits.check(
            k,
            "sphere_entry, light_cone, sphere_light_pdf",
            &[entry, cone, sphere_light_pdf(light, p)],
            &gpu[0][..3],
            1e-4,
        );
        match sample_sphere_light(light, p, (case.u0, case.u1)) {
            Some((direction, distance, pdf)) => {
                sampled += 1;
                misfits.check(
                    k,
                    "sample_sphere_light",
                    &[direction.x, direction.y, direction.z, pdf, distance, 1.0],
                    &[
                        gpu[1][0], gpu[1][1], gpu[1][2], gpu[1][3], gpu[2][0], gpu[2][1],
                    ],
                    1e-3,
                );
            }
            None => misfits.check(k, "sample_sphere_light (none)", &[0.0], &gpu[2][1..2], 0.0),
        }
        // The same light, by the same sums.
        let (index, probability) = pick_sphere_light(&picks, case.u0).unwrap();
        misfits.check(
            k,
            "pick_sphere_light",
            &[index as f32, probability],
            &gpu[2][2..4],
            0.0,
        );
    }
    println!(
        "light twins: {} cases ({sampled} sampled), {} misfits",
        cases.len(),
        misfits.0.len()
    );
    for m in &misfits.0 {
        println!("{m}");
    }
    assert!(sampled > 2000, "too few samples: {sampled}");
    assert!(
        misfits.0.is_empty(),
        "{} misfits, the first: {:#?}",
        misfits.0.len(),
        &misfits.0[..misfits.0.len().min(8)]
    );
}

/// The harnesses are WGSL the validator accepts (checked without a device).
#[test]
fn the_bsdf_and_light_twins_harnesses_validate() {
    for source in [SHADER, LIGHT_SHADER] {
        let module = naga::front::wgsl::parse_str(source)
            .unwrap_or_else(|e| panic!("{}", e.emit_to_string(source)));
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::default(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{e:?}"));
    }
}
