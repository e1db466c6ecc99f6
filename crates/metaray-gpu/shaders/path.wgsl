// The path integrator: the twin of crates/metaray/src/integrator/path.rs (every material of bsdf.wgsl,
// point and sphere lights and environment maps with MIS, the sky or a constant environment,
// the ground with its mirror lobe, the thin lens and the clamp). The samples are PCG hashes,
// not the CPU's Sobol points: the two agree in mean, within the noise, not pixel by pixel.
//
// One loop, one sweep_hit call site (llvmpipe inlines every call: see trace_sample). Each turn
// traces either the path's next ray or one light's shadow ray from the vertex being lit; sphere
// lights share the lights buffer with point lights, their radius in `_pad0` (0: a point).

var<private> rng_state: u32;

// The denoiser's guides of the sample being traced (`output_mode` 2): the twin of `GuideTrace`
// in integrator/path.rs. The tint of the perfect-specular vertices so far, until the first other
// vertex (or the background, or a light) sets the albedo and the normal.
var<private> guide_tint: vec3<f32>;
var<private> guide_found: bool;
var<private> guide_albedo: vec3<f32>;
var<private> guide_normal: vec3<f32>;

fn guide_tint_by(factor: vec3<f32>) {
    if !guide_found {
        guide_tint *= factor;
    }
}

fn guide_find(albedo: vec3<f32>, normal: vec3<f32>) {
    if !guide_found {
        guide_found = true;
        guide_albedo = guide_tint * clamp(albedo, vec3<f32>(0.0), vec3<f32>(1.0));
        guide_normal = normal;
    }
}

fn rng_next() -> f32 {
    rng_state = rng_state * 747796405u + 2891336453u;
    let word = ((rng_state >> ((rng_state >> 28u) + 4u)) ^ rng_state) * 277803737u;
    return f32((word >> 22u) ^ word) * (1.0 / 4294967296.0);
}

// `MaterialKind` as `FrameParams::path_material` carries it (checked against the Rust enum).
const MATERIAL_DIFFUSE: u32 = 0u;
const MATERIAL_GLASS: u32 = 1u;
const MATERIAL_PLASTIC: u32 = 2u;
const MATERIAL_METAL: u32 = 3u;

// `FrameParams::output_mode` of a shaded frame followed by its denoising guides.
const OUTPUT_SHADED_AND_GUIDES: u32 = 2u;

// Russian roulette (integrator/path.rs): after ROULETTE_AFTER bounces, kept with a probability of at least
// ROULETTE_FLOOR.
const ROULETTE_AFTER: u32 = 3u;
const ROULETTE_FLOOR: f32 = 0.05;

// Russian roulette after ROULETTE_AFTER bounces, by the throughput without its η² factors:
// false when the path ends, else the survivor's throughput is divided by its probability of
// surviving.
fn roulette_survives(throughput: ptr<function, vec3<f32>>, eta_scale: f32, bounces: u32) -> bool {
    if bounces <= ROULETTE_AFTER {
        return true;
    }
    let t = *throughput;
    let keep = clamp(max(max(t.x, t.y), t.z) * eta_scale, ROULETTE_FLOOR, 1.0);
    if rng_next() >= keep {
        return false;
    }
    *throughput = t / keep;
    return true;
}

const POWER_HEURISTIC_RATIO_FROM: f32 = 1e18;

fn power_heuristic(pdf: f32, other: f32) -> f32 {
    // Past 1e18 the squares overflow: the same weight from the densities' ratio.
    if max(pdf, other) >= POWER_HEURISTIC_RATIO_FROM {
        if pdf >= other {
            let r = other / pdf;
            return 1.0 / (1.0 + r * r);
        }
        let r = pdf / other;
        return r * r / (1.0 + r * r);
    }
    let a = pdf * pdf;
    let b = other * other;
    if a + b > 0.0 {
        return a / (a + b);
    }
    return 0.0;
}

// The nearest sphere light along `ray` before `t_max`: (t, index) or (T_INFINITY, count).
fn nearest_sphere_light(ray: Ray, t_max: f32) -> vec2<f32> {
    var best = vec2<f32>(T_INFINITY, f32(params.light_count));
    for (var i = 0u; i < params.light_count; i += 1u) {
        loop_iterations += 1u;
        if lights[i]._pad0 > 0.0 {
            let t = sphere_entry(i, ray);
            if t < t_max && t < best.x {
                best = vec2<f32>(t, f32(i));
            }
        }
    }
    return best;
}

// What a path found after `bounces` scattering events, clamped from the second on
// (`[render] clamp`; path_clamp ≤ 0: no clamp).
fn clamped(found: vec3<f32>, bounces: u32) -> vec3<f32> {
    if params.path_clamp > 0.0 && bounces >= 2u {
        return min(found, vec3<f32>(params.path_clamp));
    }
    return found;
}

// The vertex being lit: where, its normal (on wo's side), which side of the blobs that is, the
// throughput that reached it, its scattering and the bounces its light will have taken.
struct Vertex {
    p: vec3<f32>,
    n: vec3<f32>,
    wo: vec3<f32>,
    inside: bool,
    weight: vec3<f32>,
    bsdf: Bsdf,
    bounces: u32,
}

// A shadow ray towards light `i` from `vertex`: origin, direction, distance, the side it
// starts on, and in `value` what it adds when it arrives (zero: nothing to trace).
struct LightSample {
    origin: vec3<f32>,
    direction: vec3<f32>,
    distance: f32,
    inside: bool,
    value: vec3<f32>,
}

// The ray leaving `vertex` along `wi` from the side `wi` leaves by (rough glass transmits).
fn leaving(vertex: Vertex, wi: vec3<f32>, distance: f32, value: vec3<f32>) -> LightSample {
    if dot(vertex.n, wi) >= 0.0 {
        return LightSample(vertex.p + vertex.n * epsilon, wi, distance, vertex.inside, value);
    }
    return LightSample(vertex.p - vertex.n * epsilon, wi, distance, !vertex.inside, value);
}

// The sample of light slot `slot`: a point light (slots below params.sphere_light_first), or
// one sphere light drawn by power for all of them (slot sphere_light_first).
fn sample_light(vertex: Vertex, slot: u32) -> LightSample {
    let none = LightSample(vertex.p, vertex.n, 0.0, vertex.inside, vec3<f32>(0.0));
    if slot < params.sphere_light_first {
        let light = lights[slot];
        let to_light = light.position - (vertex.p + vertex.n * epsilon);
        let distance_sq = dot(to_light, to_light);
        let distance = sqrt(distance_sq);
        if !(distance > 0.0) {
            return none;
        }
        let wi = to_light / distance;
        let f = bsdf_eval(vertex.bsdf, vertex.n, vertex.wo, wi).xyz;
        if all(f == vec3<f32>(0.0)) {
            return none;
        }
        return leaving(vertex, wi, distance, vertex.weight * f * light.intensity / distance_sq);
    }
    // (Three numbers whether or not it is visible; with one light nothing is drawn, and its
    // two numbers are those it always had.)
    var u_pick = 0.0;
    if params.light_count - params.sphere_light_first > 1u {
        u_pick = rng_next();
    }
    let u0 = rng_next();
    let u1 = rng_next();
    let pick = pick_sphere_light(params.sphere_light_first, params.light_count, u_pick);
    if !pick.found {
        return none;
    }
    let i = pick.index;
    let light = lights[i];
    let sample = sample_sphere_light(i, vertex.p, u0, u1);
    if !sample.found {
        return none;
    }
    let wi = sample.direction;
    let e = bsdf_eval(vertex.bsdf, vertex.n, vertex.wo, wi);
    if all(e.xyz == vec3<f32>(0.0)) {
        return none;
    }
    let pdf = sample.pdf * pick.probability;
    var shadow = leaving(vertex, wi, 0.0, vertex.weight * e.xyz * light.intensity * (power_heuristic(pdf, e.w) / pdf));
    // The distance to the light from where the shadow ray starts, so that the light does not
    // shadow itself.
    shadow.distance = sphere_entry(i, make_ray(shadow.origin, wi));
    if shadow.distance >= T_INFINITY {
        shadow.distance = sample.tangent_distance;
    }
    return shadow;
}

fn path_radiance(camera: Ray, camera_inside: bool) -> vec3<f32> {
    var radiance = vec3<f32>(0.0);
    var throughput = vec3<f32>(1.0);
    var eta_scale = 1.0;
    var ray = camera;
    var starts_inside = camera_inside;
    var last_point = camera.origin;
    var last_pdf = 0.0; // 0: a camera ray, a delta lobe or a crossing
    var bounces = 0u;
    // Lighting: the vertex, the light being tested and its sample.
    var lighting = false;
    var vertex: Vertex;
    var light = 0u;
    var shadow: LightSample;
    // The path's next ray, taken up once the vertex's lights are done.
    var next_ray = camera;
    var next_inside = camera_inside;
    var alive = true;
    guide_tint = vec3<f32>(1.0);
    guide_found = false;
    guide_albedo = vec3<f32>(0.0);
    guide_normal = vec3<f32>(0.0);
    loop {
        loop_iterations += 1u;
        if lighting {
            // The next light with something to add, its sample drawn: the point lights, one
            // sphere light for all, then the map.
            let sphere_slot = u32(params.light_count > params.sphere_light_first);
            let light_slots = params.sphere_light_first + sphere_slot;
            let light_total = light_slots + u32(params.background_kind == BACKGROUND_MAP);
            loop {
                loop_iterations += 1u;
                if light >= light_total {
                    break;
                }
                if light < light_slots {
                    shadow = sample_light(vertex, light);
                } else {
                    shadow = sample_map(vertex);
                }
                if any(shadow.value != vec3<f32>(0.0)) {
                    break;
                }
                light += 1u;
            }
            if light >= light_total {
                lighting = false;
                ray = next_ray;
                starts_inside = next_inside;
                if !alive {
                    break;
                }
            }
        }
        var trace_ray = ray;
        var t_max = T_INFINITY;
        var inside = starts_inside;
        var ground = vec2<f32>(0.0);
        var sphere = vec2<f32>(T_INFINITY, 0.0);
        if lighting {
            trace_ray = make_ray(shadow.origin, shadow.direction);
            t_max = shadow.distance;
            inside = shadow.inside;
            if params.has_ground != 0u {
                let g = ground_hit(trace_ray, 0.0);
                if g.x != 0.0 && g.y < t_max {
                    t_max = -1.0; // blocked by the ground: nothing to trace
                }
            }
            if t_max > 0.0 && nearest_sphere_light(trace_ray, t_max * (1.0 - 1e-4)).x < T_INFINITY {
                t_max = -1.0;
            }
        } else {
            ground = ground_hit(ray, 0.0);
            if ground.x != 0.0 {
                t_max = ground.y;
            }
            sphere = nearest_sphere_light(ray, t_max);
            t_max = min(t_max, sphere.x);
        }
        rays_traced += 1u;
        var hit = Hit(false, 0.0);
        if t_max > 0.0 {
            // From inside a shadow ray is blocked by any exit, found as its first crossing.
            hit = sweep_hit(trace_ray, 0.0, t_max, inside, !lighting);
        }
        var sample = FieldSample(0.0, vec3<f32>(0.0), vec3<f32>(0.0));
        if hit.found && !lighting {
            sample = surface_sample(ray_at(trace_ray, hit.t));
        }
        if lighting {
            if t_max > 0.0 && !hit.found {
                radiance += clamped(shadow.value, vertex.bounces);
            }
            light += 1u;
        } else {
            // What the path ray met: a blob, the ground, a sphere light or nothing.
            var t = T_INFINITY;
            var kind = 0u; // 0 nothing, 1 blob, 2 ground, 3 light
            if hit.found {
                t = hit.t;
                kind = 1u;
            } else if sphere.x < T_INFINITY && (ground.x == 0.0 || sphere.x < ground.y) {
                t = sphere.x;
                kind = 3u;
            } else if ground.x != 0.0 {
                t = ground.y;
                kind = 2u;
            }
            if starts_inside && params.path_material == MATERIAL_GLASS && t < T_INFINITY {
                let absorbed = exp(-params.absorption * t);
                throughput *= absorbed;
                guide_tint_by(absorbed);
            }
            if kind == 0u {
                if params.background_kind == BACKGROUND_MAP {
                    guide_find(environment_radiance(ray.direction), vec3<f32>(0.0));
                } else {
                    guide_find(background_radiance(ray.direction), vec3<f32>(0.0));
                }
                radiance += clamped(throughput * escape_radiance(ray.direction, last_pdf), bounces);
                break;
            }
            if kind == 3u {
                let i = u32(sphere.y);
                guide_find(lights[i].intensity, vec3<f32>(0.0));
                var weight = 1.0;
                if last_pdf > 0.0 {
                    weight = power_heuristic(last_pdf, sphere_light_pdf(i, last_point) * lights[i].pick);
                }
                radiance += clamped(throughput * lights[i].intensity * weight, bounces);
                break;
            }
            if bounces >= params.max_depth {
                break;
            }
            let p = ray_at(ray, t);
            let wo = -ray.direction;
            var n: vec3<f32>;
            var vertex_inside = starts_inside;
            var bsdf: Bsdf;
            if kind == 2u {
                n = ground_normal_towards(ray.origin);
                bsdf = Bsdf(BSDF_DIFFUSE, ground_color_at(p), 1.0, 0.0);
                if params.ground_mirror > 0.0 && rng_next() < params.ground_mirror {
                    // The mirror lobe: a white conductor, smooth or rough; no light samples.
                    bsdf = Bsdf(BSDF_METAL, vec3<f32>(1.0), 1.0, max(params.ground_alpha, 0.0));
                    let u_lobe = rng_next();
                    let u0 = rng_next();
                    let u1 = rng_next();
                    let s = bsdf_sample(bsdf, n, wo, u_lobe, u0, u1);
                    if !s.found {
                        break;
                    }
                    if bsdf_is_delta(bsdf) {
                        guide_tint_by(s.weight);
                    } else {
                        guide_find(bsdf.color, n);
                    }
                    throughput *= s.weight;
                    ray = make_ray(p + n * epsilon, s.wi);
                    last_point = p;
                    last_pdf = 0.0;
                    bounces += 1u;
                    if !roulette_survives(&throughput, eta_scale, bounces) {
                        break;
                    }
                    continue;
                }
            } else {
                let outward = normalize_or(-sample.gradient, wo);
                vertex_inside = dot(outward, wo) < 0.0;
                n = select(outward, -outward, vertex_inside);
                let material = params.path_material;
                if material == MATERIAL_GLASS {
                    bsdf = Bsdf(BSDF_DIELECTRIC, vec3<f32>(1.0), select(params.ior, 1.0 / params.ior, vertex_inside), params.path_alpha);
                } else if material == MATERIAL_PLASTIC {
                    bsdf = Bsdf(BSDF_PLASTIC, sample.color, params.ior, params.path_alpha);
                } else if material == MATERIAL_METAL {
                    bsdf = Bsdf(BSDF_METAL, sample.color, 1.0, params.path_alpha);
                } else {
                    bsdf = Bsdf(BSDF_DIFFUSE, sample.color, 1.0, 0.0);
                }
            }
            if dot(n, wo) <= 0.0 {
                break;
            }
            if !bsdf_is_delta(bsdf) {
                // (The albedo of every material is its `color`: white for a dielectric.)
                guide_find(bsdf.color, n);
                vertex = Vertex(p, n, wo, vertex_inside, throughput, bsdf, bounces + 1u);
                lighting = params.light_count > 0u || params.background_kind == BACKGROUND_MAP;
                light = 0u;
            }
            let u_lobe = rng_next();
            let u0 = rng_next();
            let u1 = rng_next();
            let s = bsdf_sample(bsdf, n, wo, u_lobe, u0, u1);
            if !s.found {
                alive = false;
            } else {
                throughput *= s.weight;
                if s.transmitted {
                    // (The guides follow a delta lobe by its weight without radiance's 1/η².)
                    guide_tint_by(s.weight * (bsdf.eta * bsdf.eta));
                    eta_scale *= bsdf.eta * bsdf.eta;
                    next_ray = make_ray(p - n * epsilon, s.wi);
                    next_inside = !vertex_inside;
                } else {
                    guide_tint_by(s.weight);
                    next_ray = make_ray(p + n * epsilon, s.wi);
                    next_inside = vertex_inside;
                }
                last_point = p;
                last_pdf = select(s.pdf, 0.0, s.delta);
                bounces += 1u;
            }
            if alive && all(throughput == vec3<f32>(0.0)) {
                alive = false;
            }
            if alive && !roulette_survives(&throughput, eta_scale, bounces) {
                alive = false;
            }
            if !lighting {
                if !alive {
                    break;
                }
                ray = next_ray;
                starts_inside = next_inside;
            }
        }
    }
    return radiance;
}

@compute @workgroup_size(8, 8, 1)
fn path_pixels(@builtin(global_invocation_id) id: vec3<u32>) {
    let x = id.x;
    let y = params.band_first_row + id.y;
    if x >= params.width || id.y >= params.band_rows || y >= params.height {
        return;
    }
    let pixel = y * params.width + x;
    load_tree_state();
    let camera_inside = tree.camera_inside != 0u;
    rays_traced = 0u;
    var sum = vec3<f32>(0.0);
    var albedo_sum = vec3<f32>(0.0);
    var normal_sum = vec3<f32>(0.0);
    let last = min(params.sample_first + params.sample_count, params.spp);
    for (var s = params.sample_first; s < last; s += 1u) {
        loop_iterations += 1u;
        let inside = begin_sample(x, y, s, camera_inside);
        rng_state = hash3(pixel, s, params.path_seed);
        let dx = rng_next();
        let dy = rng_next();
        var ray = camera_ray(f32(x) + dx, f32(y) + dy);
        if params.aperture > 0.0 {
            // A thin lens: concentric disc samples, meeting on the plane of focus.
            let focus = ray_at(ray, params.focus_distance / dot(ray.direction, camera.forward));
            let a = 2.0 * rng_next() - 1.0;
            let b = 2.0 * rng_next() - 1.0;
            var r = 0.0;
            var phi = 0.0;
            if abs(a) > abs(b) {
                r = a;
                phi = 0.7853982 * (b / a);
            } else if b != 0.0 {
                r = b;
                phi = 1.5707964 - 0.7853982 * (a / b);
            }
            let origin = camera.origin + (camera.right * cos(phi) + camera.up * sin(phi)) * (r * params.aperture);
            ray = make_ray(origin, focus - origin);
        }
        sum += path_radiance(ray, inside);
        albedo_sum += guide_albedo;
        normal_sum += guide_normal;
    }
    var prior = vec4<f32>(0.0);
    if params.sample_first > 0u {
        prior = output[pixel];
    }
    output[pixel] = prior + vec4<f32>(sum, f32(rays_traced));
    if params.output_mode == OUTPUT_SHADED_AND_GUIDES {
        // The guides' sums follow the image: albedo, then normal, one image each.
        let pixels = params.width * params.height;
        var prior_albedo = vec4<f32>(0.0);
        var prior_normal = vec4<f32>(0.0);
        if params.sample_first > 0u {
            prior_albedo = output[pixels + pixel];
            prior_normal = output[2u * pixels + pixel];
        }
        output[pixels + pixel] = prior_albedo + vec4<f32>(albedo_sum, 0.0);
        output[2u * pixels + pixel] = prior_normal + vec4<f32>(normal_sum, 0.0);
    }
    report_loop_iterations();
}

// The map's light sample for `vertex`, weighed against the BSDF's.
fn sample_map(vertex: Vertex) -> LightSample {
    let u = rng_next();
    let v = rng_next();
    let none = LightSample(vertex.p, vertex.n, 0.0, vertex.inside, vec3<f32>(0.0));
    let s = environment_sample(u, v);
    if s.w <= 0.0 {
        return none;
    }
    let e = bsdf_eval(vertex.bsdf, vertex.n, vertex.wo, s.xyz);
    if all(e.xyz == vec3<f32>(0.0)) {
        return none;
    }
    let value = vertex.weight * e.xyz * environment_radiance(s.xyz) * (power_heuristic(s.w, e.w) / s.w);
    return leaving(vertex, s.xyz, T_INFINITY, value);
}

// What a path that leaves the scene sees: the map (weighed against its light sample) or the
// sky.
fn escape_radiance(direction: vec3<f32>, last_pdf: f32) -> vec3<f32> {
    if params.background_kind != BACKGROUND_MAP {
        return background_radiance(direction);
    }
    var weight = 1.0;
    if last_pdf > 0.0 {
        weight = power_heuristic(last_pdf, environment_pdf(direction));
    }
    return environment_radiance(direction) * weight;
}
