// Whitted shading: the twin of crates/metaray/src/integrator/whitted.rs. The CPU recursion becomes a loop
// over a small stack of pending rays, each carrying the weight it contributes to the pixel.

// With transparency a bounce can spawn two rays; a depth-first stack then holds at most
// max_depth + 1 of them (the host refuses deeper settings with transparency).
const MAX_PENDING: u32 = 16u;

var<private> rays_traced: u32;

const SURFACE_NONE: u32 = 0u;
const SURFACE_BLOB: u32 = 1u;
const SURFACE_GROUND: u32 = 2u;

struct SurfaceHit {
    kind: u32,
    t: f32,
    blob: Hit,
}

fn ground_hit(ray: Ray, t_min: f32) -> vec2<f32> {
    if params.has_ground == 0u || ray.direction.y == 0.0 {
        return vec2<f32>(0.0, 0.0);
    }
    let t = (params.ground_height - ray.origin.y) / ray.direction.y;
    if t > t_min && t < T_INFINITY {
        return vec2<f32>(1.0, t);
    }
    return vec2<f32>(0.0, 0.0);
}

// The ground's checker colour at `p` (`Ground::color_at`): rem_euclid(floor(x) + floor(z), 2)
// as the parity of the two cells.
fn ground_color_at(p: vec3<f32>) -> vec3<f32> {
    let cell = (i32(floor(p.x / params.ground_check_size)) & 1) ^ (i32(floor(p.z / params.ground_check_size)) & 1);
    return select(params.ground_color0, params.ground_color1, cell == 1);
}

// The ground's normal on the side of `origin` (`Ground::normal_towards`).
fn ground_normal_towards(origin: vec3<f32>) -> vec3<f32> {
    if origin.y >= params.ground_height {
        return vec3<f32>(0.0, 1.0, 0.0);
    }
    return vec3<f32>(0.0, -1.0, 0.0);
}

fn schlick(cos_incident: f32, ior: f32) -> f32 {
    let r = (1.0 - ior) / (1.0 + ior);
    let r0 = r * r;
    return r0 + (1.0 - r0) * pow(1.0 - clamp(cos_incident, 0.0, 1.0), 5.0);
}

fn reflect_direction(d: vec3<f32>, n: vec3<f32>) -> vec3<f32> {
    return d - n * (2.0 * dot(d, n));
}

// The refracted direction in xyz, w = 1 when it exists (no total internal reflection).
fn refract_direction(d: vec3<f32>, n: vec3<f32>, eta: f32) -> vec4<f32> {
    let cos_i = -dot(d, n);
    let k = 1.0 - eta * eta * (1.0 - cos_i * cos_i);
    if k < 0.0 {
        return vec4<f32>(0.0);
    }
    return vec4<f32>(d * eta + n * (eta * cos_i - sqrt(k)), 1.0);
}

fn background_radiance(direction: vec3<f32>) -> vec3<f32> {
    if params.background_kind == BACKGROUND_CONSTANT {
        return params.sky_horizon;
    }
    return mix(params.sky_horizon, params.sky_zenith, clamp(direction.y, 0.0, 1.0));
}

// A surface point whose lights are tested one shadow ray at a time (the loop of
// shade::direct_light): `color` starts at the ambient term and gathers each unshadowed light;
// the pixel gets weight · color · factor once the last light is done.
struct LitPoint {
    p: vec3<f32>,
    n: vec3<f32>,
    view: vec3<f32>,
    albedo: vec3<f32>,
    highlight: bool,
    weight: vec3<f32>,
    factor: f32,
    color: vec3<f32>,
}

fn lit_point(p: vec3<f32>, n: vec3<f32>, view: vec3<f32>, albedo: vec3<f32>, highlight: bool, weight: vec3<f32>, factor: f32) -> LitPoint {
    return LitPoint(p, n, view, albedo, highlight, weight, factor, albedo * params.ambient);
}

// The first light from `first` on that needs a shadow ray from `point` (facing it, and not
// behind the ground), or light_count when none does.
fn next_shadowed_light(point: LitPoint, first: u32) -> u32 {
    let origin = point.p + point.n * epsilon;
    var i = first;
    loop {
        loop_iterations += 1u;
        if i >= params.light_count {
            break;
        }
        let light = lights[i];
        let to_light = light.position - origin;
        let l = to_light / length(to_light);
        let behind_ground = params.has_ground != 0u
            && (light.position.y - params.ground_height) * (origin.y - params.ground_height) < 0.0;
        if dot(point.n, l) > 0.0 && !behind_ground {
            break;
        }
        i += 1u;
    }
    return i;
}

// Light `i` of `point` reaches it (its shadow ray found nothing): its diffuse and highlight.
fn add_light(point: ptr<function, LitPoint>, i: u32) {
    let light = lights[i];
    let origin = (*point).p + (*point).n * epsilon;
    let to_light = light.position - origin;
    let l = to_light / length(to_light);
    let cos_light = dot((*point).n, l);
    (*point).color += (*point).albedo * light.intensity * cos_light;
    if (*point).highlight {
        let half_vector = normalize(l + (*point).view);
        (*point).color += light.intensity * params.specular * pow(max(dot((*point).n, half_vector), 0.0), params.shininess);
    }
}

struct PendingRay {
    origin: vec3<f32>,
    direction: vec3<f32>,
    weight: vec3<f32>,
    // depth << 1 | starts_inside
    state: u32,
}

struct PendingStack {
    rays: array<PendingRay, MAX_PENDING>,
    count: u32,
}

fn push_ray(stack: ptr<function, PendingStack>, origin: vec3<f32>, direction: vec3<f32>, weight: vec3<f32>, depth: u32, starts_inside: bool) {
    // A ray that adds too little to its pixel is not traced (POV-Ray's adc_bailout), as the
    // CPU's radiance decides it.
    if max(weight.x, max(weight.y, weight.z)) < params.min_ray_weight {
        return;
    }
    if (*stack).count == MAX_PENDING {
        report_overflow(STATUS_PENDING_OVERFLOW);
        return;
    }
    (*stack).rays[(*stack).count] = PendingRay(origin, direction, weight, (depth << 1u) | select(0u, 1u, starts_inside));
    (*stack).count += 1u;
}

// try_normalize: None (here `fallback`) when the length is zero or not finite.
fn normalize_or(v: vec3<f32>, fallback: vec3<f32>) -> vec3<f32> {
    let length_sq = dot(v, v);
    if !(length_sq > 0.0) || !(length_sq < T_INFINITY) {
        return fallback;
    }
    return v * inverseSqrt(length_sq);
}

// What a pending ray's hit gives the pixel: `color` now, and a surface point to light when
// `lighting` (its shadow rays are traced next, one per loop of `radiance`).
struct Shaded {
    color: vec3<f32>,
    lighting: bool,
    point: LitPoint,
}

fn shaded_now(color: vec3<f32>) -> Shaded {
    let none = LitPoint(vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0), false, vec3<f32>(0.0), 0.0, vec3<f32>(0.0));
    return Shaded(color, false, none);
}

fn shaded_later(point: LitPoint) -> Shaded {
    return Shaded(vec3<f32>(0.0), true, point);
}

// The nearest surface of a pending ray, from its blob hit and the ground (shade::nearest_hit).
fn surface_of(blob: Hit, ground: vec2<f32>, starts_inside: bool) -> SurfaceHit {
    if blob.found {
        return SurfaceHit(SURFACE_BLOB, blob.t, blob);
    }
    if ground.x != 0.0 && !starts_inside {
        return SurfaceHit(SURFACE_GROUND, ground.y, blob);
    }
    return SurfaceHit(SURFACE_NONE, 0.0, blob);
}

// One pending ray's hit: its contribution to the pixel, with the rays it spawns pushed on
// `pending`. (A function with early returns: the caller's loop has no `continue`; see
// trace.wgsl.)
fn shade_pending(next: PendingRay, hit: SurfaceHit, sample: FieldSample, pending: ptr<function, PendingStack>) -> Shaded {
    let ray = make_ray(next.origin, next.direction);
    let weight = next.weight;
    let depth = next.state >> 1u;
    let starts_inside = (next.state & 1u) != 0u;
    if hit.kind == SURFACE_NONE {
        return shaded_now(weight * background_radiance(ray.direction));
    }
    let p = ray_at(ray, hit.t);
    let view = -ray.direction;
    let can_bounce = depth < params.max_depth;
    if hit.kind == SURFACE_GROUND {
        let n = ground_normal_towards(ray.origin);
        let albedo = ground_color_at(p);
        if can_bounce && params.ground_mirror > 0.0 {
            push_ray(pending, p + n * epsilon, reflect_direction(ray.direction, n), weight * params.ground_mirror, depth + 1u, false);
            return shaded_later(lit_point(p, n, view, albedo, false, weight, 1.0 - params.ground_mirror));
        }
        return shaded_later(lit_point(p, n, view, albedo, false, weight, 1.0));
    }
    let outward = normalize_or(-sample.gradient, view);
    let from_outside = dot(outward, view) >= 0.0;
    let n = select(-outward, outward, from_outside);
    if !from_outside && params.transparency <= 0.0 {
        // Inside an opaque blob: the inner wall lit by the lights' cosine alone.
        var lit = vec3<f32>(0.0);
        for (var i = 0u; i < params.light_count; i += 1u) {
            loop_iterations += 1u;
            lit += lights[i].intensity * max(dot(n, normalize(lights[i].position - p)), 0.0);
        }
        return shaded_now(weight * sample.color * (params.ambient + lit));
    }
    if !from_outside {
        if !can_bounce {
            return shaded_now(vec3<f32>(0.0));
        }
        let inner_direction = reflect_direction(ray.direction, n);
        let exit = refract_direction(ray.direction, n, params.ior);
        if exit.w != 0.0 {
            let f = schlick(dot(exit.xyz, -n), params.ior);
            push_ray(pending, p - n * epsilon, exit.xyz, weight * (1.0 - f), depth + 1u, false);
            push_ray(pending, p + n * epsilon, inner_direction, weight * f, depth + 1u, true);
        } else {
            push_ray(pending, p + n * epsilon, inner_direction, weight, depth + 1u, true);
        }
        return shaded_now(vec3<f32>(0.0));
    }
    var local_weight: f32;
    var reflect_weight: f32;
    local_weight = 1.0;
    reflect_weight = 0.0;
    if can_bounce && params.mirror > 0.0 {
        local_weight = 1.0 - params.mirror;
        reflect_weight = params.mirror;
    }
    let reflected_origin = p + n * epsilon;
    let reflected_direction = reflect_direction(ray.direction, n);
    if params.transparency <= 0.0 || !can_bounce {
        if reflect_weight > 0.0 {
            push_ray(pending, reflected_origin, reflected_direction, weight * reflect_weight, depth + 1u, false);
        }
        return shaded_later(lit_point(p, n, view, sample.color, true, weight, local_weight));
    }
    // opaque·(1 − T) + (reflected·f + transmitted·(1 − f))·T, expanded per ray.
    let transparency = params.transparency;
    let f = schlick(dot(n, view), params.ior);
    let transmitted = refract_direction(ray.direction, n, 1.0 / params.ior);
    if transmitted.w != 0.0 {
        push_ray(pending, p - n * epsilon, transmitted.xyz, weight * ((1.0 - f) * transparency), depth + 1u, true);
    }
    push_ray(pending, reflected_origin, reflected_direction, weight * (reflect_weight * (1.0 - transparency) + f * transparency), depth + 1u, false);
    return shaded_later(lit_point(p, n, view, sample.color, true, weight, local_weight * (1.0 - transparency)));
}

// A pixel sample: the Whitted recursion of shade::radiance as one loop whose every turn traces
// one ray through the single sweep_hit call of the pipeline: a pending ray's nearest surface,
// or one shadow ray of the point being lit. (llvmpipe inlines every call: each call site of the
// sweep is a copy of it to compile, and the copies made the cold compile take minutes.)
// With `normals_only`, the primary ray's hit alone: (outward normal, t), or t = −1 for a miss.
fn trace_sample(primary: Ray, primary_inside: bool, normals_only: bool) -> vec4<f32> {
    var color = vec3<f32>(0.0);
    var pending: PendingStack;
    push_ray(&pending, primary.origin, primary.direction, vec3<f32>(1.0), 0u, primary_inside);
    var lighting = false;
    var point: LitPoint;
    var light = 0u;
    var next: PendingRay;
    var ground = vec2<f32>(0.0);
    loop {
        loop_iterations += 1u;
        if lighting {
            light = next_shadowed_light(point, light);
            if light >= params.light_count {
                color += point.weight * point.color * point.factor;
                lighting = false;
            }
        }
        if !lighting && pending.count == 0u {
            break;
        }
        var ray: Ray;
        var t_max = T_INFINITY;
        var starts_inside = false;
        if lighting {
            let origin = point.p + point.n * epsilon;
            let to_light = lights[light].position - origin;
            t_max = length(to_light);
            ray = make_ray(origin, to_light / t_max);
        } else {
            pending.count -= 1u;
            next = pending.rays[pending.count];
            ray = make_ray(next.origin, next.direction);
            starts_inside = (next.state & 1u) != 0u;
            if !normals_only {
                ground = ground_hit(ray, 0.0);
                t_max = select(T_INFINITY, ground.y, ground.x != 0.0);
            }
        }
        rays_traced += 1u;
        let hit = sweep_hit(ray, 0.0, t_max, starts_inside, !lighting);
        // The field at a blob hit, for its normal and color (one query site as well).
        var sample = FieldSample(0.0, vec3<f32>(0.0), vec3<f32>(0.0));
        if hit.found && !lighting {
            sample = surface_sample(ray_at(ray, hit.t));
        }
        if lighting {
            if !hit.found {
                add_light(&point, light);
            }
            light += 1u;
        } else if normals_only {
            if hit.found {
                return vec4<f32>(normalize_or(-sample.gradient, vec3<f32>(0.0)), hit.t);
            }
            return vec4<f32>(0.0, 0.0, 0.0, -1.0);
        } else {
            let shaded = shade_pending(next, surface_of(hit, ground, starts_inside), sample, &pending);
            color += shaded.color;
            if shaded.lighting {
                lighting = true;
                point = shaded.point;
                light = 0u;
            }
        }
    }
    return vec4<f32>(color, 0.0);
}
