// The path integrator's environment map: the twin of crates/metaray/src/light/environment.rs
// (`EnvironmentMap::radiance`, `pdf` and `sample`, `direction_to_uv`, `uv_to_direction`, and
// the distributions' `sample`). Directions are unit vectors, y up.

// The environment map (`EnvironmentMap::packed`): width, height, 1 when it can be sampled;
// then the texels' RGB, the rows' CDF, each row's CDF and each texel's density in (u, v).
// With no map it holds one unused entry.
@group(0) @binding(10) var<storage, read> environment: array<f32>;

fn environment_size() -> vec2<u32> {
    return vec2<u32>(u32(environment[0]), u32(environment[1]));
}

fn environment_texel(i: u32, j: u32) -> vec3<f32> {
    let k = 4u + 3u * (j * environment_size().x + i);
    return vec3<f32>(environment[k], environment[k + 1u], environment[k + 2u]);
}

fn direction_to_uv(d: vec3<f32>) -> vec2<f32> {
    return vec2<f32>(0.5 + atan2(d.x, -d.z) / 6.2831855, acos(clamp(d.y, -1.0, 1.0)) / 3.14159265);
}

fn uv_to_direction(uv: vec2<f32>) -> vec3<f32> {
    let phi = (uv.x - 0.5) * 6.2831855;
    let theta = uv.y * 3.14159265;
    return vec3<f32>(sin(theta) * sin(phi), cos(theta), -sin(theta) * cos(phi));
}

// The map's radiance along `d`, bilinear between texel centres, wrapping in u.
fn environment_radiance(d: vec3<f32>) -> vec3<f32> {
    let size = environment_size();
    let uv = direction_to_uv(d);
    let x = uv.x * f32(size.x) - 0.5;
    let y = clamp(uv.y * f32(size.y) - 0.5, 0.0, f32(size.y - 1u));
    let x0 = floor(x);
    let y0 = floor(y);
    let fx = x - x0;
    let fy = y - y0;
    let w = i32(size.x);
    let i0 = u32(((i32(x0) % w) + w) % w);
    let i1 = u32(((i32(x0) + 1) % w + w) % w);
    let j0 = u32(y0);
    let j1 = min(j0 + 1u, size.y - 1u);
    let top = mix(environment_texel(i0, j0), environment_texel(i1, j0), fx);
    let bottom = mix(environment_texel(i0, j1), environment_texel(i1, j1), fx);
    return mix(top, bottom, fy);
}

fn environment_cdf_start() -> u32 {
    let size = environment_size();
    return 4u + 3u * size.x * size.y;
}

// The density in solid angle of drawing `d` by luminance.
fn environment_pdf(d: vec3<f32>) -> f32 {
    if environment[2] == 0.0 {
        return 0.0;
    }
    let size = environment_size();
    let uv = direction_to_uv(d);
    let sin_theta = sin(uv.y * 3.14159265);
    if sin_theta <= 0.0 {
        return 0.0;
    }
    let i = min(u32(uv.x * f32(size.x)), size.x - 1u);
    let j = min(u32(uv.y * f32(size.y)), size.y - 1u);
    let densities = environment_cdf_start() + (size.y + 1u) + size.y * (size.x + 1u);
    return environment[densities + j * size.x + i] / (2.0 * 3.14159265 * 3.14159265 * sin_theta);
}

// The last k in [0, n) with cdf[k] ≤ u, the CDF at `start`, and where u falls within it.
fn distribution_sample(start: u32, n: u32, u: f32) -> f32 {
    var lo = 0u;
    var hi = n;
    loop {
        loop_iterations += 1u;
        if hi - lo <= 1u {
            break;
        }
        let mid = (lo + hi) / 2u;
        if environment[start + mid] <= u {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let a = environment[start + lo];
    let b = environment[start + lo + 1u];
    var within = 0.5;
    if b > a {
        within = clamp((u - a) / (b - a), 0.0, 1.0);
    }
    return min((f32(lo) + within) / f32(n), 0.99999994);
}

// A direction drawn by luminance and its density (w = 0: none).
fn environment_sample(u: f32, v: f32) -> vec4<f32> {
    if environment[2] == 0.0 {
        return vec4<f32>(0.0);
    }
    let size = environment_size();
    let rows = environment_cdf_start();
    let y = distribution_sample(rows, size.y, v);
    let j = min(u32(y * f32(size.y)), size.y - 1u);
    let x = distribution_sample(rows + (size.y + 1u) + j * (size.x + 1u), size.x, u);
    let d = uv_to_direction(vec2<f32>(x, y));
    return vec4<f32>(d, environment_pdf(d));
}
