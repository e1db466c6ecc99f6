// Sphere lights as the path integrator meets and samples them: the twin of
// crates/metaray/src/light/sphere.rs (compared function by function in tests/bsdf_twins.rs). A light is
// its index in the lights buffer; a sphere light keeps its radius in `_pad0`.

// The first distance > 0 at which `ray` meets sphere light `i`, or T_INFINITY.
fn sphere_entry(i: u32, ray: Ray) -> f32 {
    let light = lights[i];
    let oc = ray.origin - light.position;
    let b = dot(oc, ray.direction);
    let c = dot(oc, oc) - light._pad0 * light._pad0;
    let discriminant = b * b - c;
    if discriminant < 0.0 {
        return T_INFINITY;
    }
    let root = sqrt(discriminant);
    if -b - root > 0.0 {
        return -b - root;
    }
    if -b + root > 0.0 {
        return -b + root;
    }
    return T_INFINITY;
}

// 1 − cos θ_max of sphere light `i` seen from `p` (0 from inside it).
fn light_cone(i: u32, p: vec3<f32>) -> f32 {
    let light = lights[i];
    let to_center = light.position - p;
    let distance_sq = dot(to_center, to_center);
    let r2 = light._pad0 * light._pad0;
    if distance_sq <= r2 {
        return 0.0;
    }
    let sin2_max = r2 / distance_sq;
    let cos_max = sqrt(max(1.0 - sin2_max, 0.0));
    return sin2_max / (1.0 + cos_max);
}

fn sphere_light_pdf(i: u32, p: vec3<f32>) -> f32 {
    let one_minus_cos = light_cone(i, p);
    if one_minus_cos <= 0.0 {
        return 0.0;
    }
    return 1.0 / (6.2831855 * one_minus_cos);
}

// A direction drawn uniformly in the cone sphere light `i` fills seen from `p`.
struct SphereLightSample {
    found: bool,
    direction: vec3<f32>,
    // The distance to the light's surface along `direction` from `p`.
    distance: f32,
    // Where a direction that grazes the sphere by rounding meets it: at the tangent.
    tangent_distance: f32,
    pdf: f32,
}

// A direction from `p` inside the light's cone, uniform in solid angle, its distance to the
// light's surface and its density (`sample_sphere_light` in light/sphere.rs).
fn sample_sphere_light(i: u32, p: vec3<f32>, u0: f32, u1: f32) -> SphereLightSample {
    let light = lights[i];
    let one_minus_cos = light_cone(i, p);
    if one_minus_cos <= 0.0 {
        return SphereLightSample(false, vec3<f32>(0.0), 0.0, 0.0, 0.0);
    }
    let to_center = light.position - p;
    let distance = length(to_center);
    let axis = to_center / distance;
    let cos_theta = 1.0 - u0 * one_minus_cos;
    let sin_theta = sqrt(max(1.0 - cos_theta * cos_theta, 0.0));
    let phi = 6.2831855 * u1;
    let frame = any_orthonormal(axis);
    let wi = normalize(axis * cos_theta + frame[0] * (sin_theta * cos(phi)) + frame[1] * (sin_theta * sin(phi)));
    let tangent = sqrt(max(distance * distance - light._pad0 * light._pad0, 0.0));
    var t_hit = sphere_entry(i, make_ray(p, wi));
    if t_hit >= T_INFINITY {
        t_hit = tangent;
    }
    return SphereLightSample(true, wi, t_hit, tangent, 1.0 / (6.2831855 * one_minus_cos));
}

// The sphere light among lights[first..end] that `u` in [0, 1) draws by their `pick`
// probabilities: the first whose running sum passes `u` (by rounding, the last with a share),
// and its probability; found = false when none has a share (`pick_sphere_light` in
// light/sphere.rs).
struct LightPick {
    found: bool,
    index: u32,
    probability: f32,
}

fn pick_sphere_light(first: u32, end: u32, u: f32) -> LightPick {
    var sum = 0.0;
    var pick = LightPick(false, 0u, 0.0);
    for (var i = first; i < end; i += 1u) {
        loop_iterations += 1u;
        let p = lights[i].pick;
        if p > 0.0 {
            sum += p;
            pick = LightPick(true, i, p);
            if u < sum {
                break;
            }
        }
    }
    return pick;
}
