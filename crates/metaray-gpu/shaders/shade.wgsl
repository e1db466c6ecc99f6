// Whitted shading: the twin of crates/metaray/src/shade.rs. The CPU recursion becomes a loop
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

fn nearest_hit(ray: Ray, starts_inside: bool) -> SurfaceHit {
    let ground = ground_hit(ray, 0.0);
    let blob_limit = select(T_INFINITY, ground.y, ground.x != 0.0);
    let blob = closest_hit(ray, 0.0, blob_limit, starts_inside);
    if blob.found {
        return SurfaceHit(SURFACE_BLOB, blob.t, blob);
    }
    if ground.x != 0.0 && !starts_inside {
        return SurfaceHit(SURFACE_GROUND, ground.y, blob);
    }
    return SurfaceHit(SURFACE_NONE, 0.0, blob);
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
    if params.background_kind == 1u {
        return params.sky_horizon;
    }
    return mix(params.sky_horizon, params.sky_zenith, clamp(direction.y, 0.0, 1.0));
}

fn direct_light(p: vec3<f32>, n: vec3<f32>, view: vec3<f32>, albedo: vec3<f32>, highlight: bool) -> vec3<f32> {
    var color = albedo * params.ambient;
    let origin = p + n * epsilon;
    for (var i = 0u; i < params.light_count; i += 1u) {
        loop_iterations += 1u;
        let light = lights[i];
        let to_light = light.position - origin;
        let distance = length(to_light);
        let l = to_light / distance;
        let cos_light = dot(n, l);
        // The ground only occludes lights on its other side.
        let behind_ground = params.has_ground != 0u
            && (light.position.y - params.ground_height) * (origin.y - params.ground_height) < 0.0;
        if cos_light > 0.0 && !behind_ground {
            rays_traced += 1u;
            if !any_hit(make_ray(origin, l), 0.0, distance) {
                color += albedo * light.intensity * cos_light;
                if highlight {
                    let half_vector = normalize(l + view);
                    color += light.intensity * params.specular * pow(max(dot(n, half_vector), 0.0), params.shininess);
                }
            }
        }
    }
    return color;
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

// One pending ray: its contribution to the pixel, with the rays it spawns pushed on `pending`.
// (A function with early returns: the caller's loop has no `continue`; see trace.wgsl.)
fn shade_pending(next: PendingRay, pending: ptr<function, PendingStack>) -> vec3<f32> {
    let ray = make_ray(next.origin, next.direction);
    let weight = next.weight;
    let depth = next.state >> 1u;
    let starts_inside = (next.state & 1u) != 0u;
    rays_traced += 1u;
    let hit = nearest_hit(ray, starts_inside);
    if hit.kind == SURFACE_NONE {
        return weight * background_radiance(ray.direction);
    }
    let p = ray_at(ray, hit.t);
    let view = -ray.direction;
    let can_bounce = depth < params.max_depth;
    if hit.kind == SURFACE_GROUND {
        var n = vec3<f32>(0.0, -1.0, 0.0);
        if ray.origin.y >= params.ground_height {
            n = vec3<f32>(0.0, 1.0, 0.0);
        }
        // rem_euclid(floor(x) + floor(z), 2) as the parity of the two cells.
        let cell = (i32(floor(p.x / params.ground_check_size)) & 1) ^ (i32(floor(p.z / params.ground_check_size)) & 1);
        let albedo = select(params.ground_color0, params.ground_color1, cell == 1);
        let local = direct_light(p, n, view, albedo, false);
        if can_bounce && params.ground_mirror > 0.0 {
            push_ray(pending, p + n * epsilon, reflect_direction(ray.direction, n), weight * params.ground_mirror, depth + 1u, false);
            return weight * local * (1.0 - params.ground_mirror);
        }
        return weight * local;
    }
    let sample = surface_sample(p);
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
        return weight * sample.color * (params.ambient + lit);
    }
    if !from_outside {
        if !can_bounce {
            return vec3<f32>(0.0);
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
        return vec3<f32>(0.0);
    }
    let local = direct_light(p, n, view, sample.color, true);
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
        return weight * local * local_weight;
    }
    // opaque·(1 − T) + (reflected·f + transmitted·(1 − f))·T, expanded per ray.
    let transparency = params.transparency;
    let f = schlick(dot(n, view), params.ior);
    let transmitted = refract_direction(ray.direction, n, 1.0 / params.ior);
    if transmitted.w != 0.0 {
        push_ray(pending, p - n * epsilon, transmitted.xyz, weight * ((1.0 - f) * transparency), depth + 1u, true);
    }
    push_ray(pending, reflected_origin, reflected_direction, weight * (reflect_weight * (1.0 - transparency) + f * transparency), depth + 1u, false);
    return weight * local * (local_weight * (1.0 - transparency));
}

fn radiance(primary: Ray, primary_inside: bool) -> vec3<f32> {
    var color = vec3<f32>(0.0);
    var pending: PendingStack;
    push_ray(&pending, primary.origin, primary.direction, vec3<f32>(1.0), 0u, primary_inside);
    loop {
        loop_iterations += 1u;
        if pending.count == 0u {
            break;
        }
        pending.count -= 1u;
        color += shade_pending(pending.rays[pending.count], &pending);
    }
    return color;
}
