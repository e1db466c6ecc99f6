// Frames: the pixel sampler and the entry point, twins of crates/metaray/src/render.rs and
// camera.rs. One invocation per pixel, 8×8 tiles, rows [band_first_row, + band_rows); each
// dispatch adds a range of samples (one per dispatch for spp ≤ 256 / bands), so that no
// invocation carries one radiance evaluation into the next: on llvmpipe (Mesa 22.3) a pixel's
// later samples came out wrong when one invocation looped over several (measured, not
// explained; each sample alone matched the CPU).

fn hash3(x: u32, y: u32, z: u32) -> u32 {
    var v = (x * 0x8da6b343u) ^ (y * 0xd8163841u) ^ (z * 0xcb1ab31fu);
    v = v * 747796405u + 2891336453u;
    let word = ((v >> ((v >> 28u) + 4u)) ^ v) * 277803737u;
    return (word >> 22u) ^ word;
}

fn sample_columns(spp: u32) -> u32 {
    var columns = 1u;
    while columns * columns < spp {
        columns += 1u;
    }
    return columns;
}

fn pixel_sample(x: u32, y: u32, index: u32, spp: u32) -> vec2<f32> {
    if spp == 1u {
        return vec2<f32>(0.5, 0.5);
    }
    let columns = sample_columns(spp);
    let rows = (spp + columns - 1u) / columns;
    let cx = index % columns;
    let cy = index / columns;
    let h = hash3(x, y, index);
    let jx = f32(h & 0xFFFFu) / 65536.0;
    let jy = f32(h >> 16u) / 65536.0;
    return vec2<f32>((f32(cx) + jx) / f32(columns), (f32(cy) + jy) / f32(rows));
}

// Element i of a permutation of 0..n chosen by key (integrator::permuted, Kensler's hashed
// permutation): the same steps, and the same bound on the cycle walk.
fn permuted(index: u32, n_in: u32, key: u32) -> u32 {
    let n = max(n_in, 1u);
    var w = n - 1u;
    w |= w >> 1u;
    w |= w >> 2u;
    w |= w >> 4u;
    w |= w >> 8u;
    w |= w >> 16u;
    var i = index;
    for (var walk = 0u; walk < PERMUTE_MAX_WALK; walk += 1u) {
        i ^= key;
        i *= 0xe170893du;
        i ^= key >> 16u;
        i ^= (i & w) >> 4u;
        i ^= key >> 8u;
        i *= 0x0929eb3fu;
        i ^= key >> 23u;
        i ^= (i & w) >> 1u;
        i *= 1u | (key >> 27u);
        i *= 0x6935fa69u;
        i ^= (i & w) >> 11u;
        i *= 0x74dcb303u;
        i ^= (i & w) >> 2u;
        i *= 0x9e501cc3u;
        i ^= (i & w) >> 2u;
        i *= 0xc860a3dfu;
        i &= w;
        i ^= i >> 5u;
        if i < n {
            break;
        }
    }
    return (i + key) % n;
}

const PERMUTE_MAX_WALK: u32 = 64u;

// The shutter time of sample `index` of pixel (x, y) (integrator::sample_time).
fn sample_time(x: u32, y: u32, index: u32, spp_in: u32, seed: u32) -> f32 {
    let spp = max(spp_in, 1u);
    let key = hash3(x, y, seed ^ 0x5bd1e995u);
    let stratum = permuted(index % spp, spp, key);
    let jitter = f32(hash3(x ^ 0x68e31da4u, y ^ seed, index) >> 8u) / 16777216.0;
    return (f32(stratum) + jitter) / f32(spp) - 0.5;
}

// Takes sample s's shutter time (CameraRays::at_sample_time) and returns whether the camera
// is inside the surface then.
fn begin_sample(x: u32, y: u32, s: u32, camera_inside: bool) -> bool {
    camera = frame_camera();
    if params.moving == 0u {
        return camera_inside;
    }
    ray_time = sample_time(x, y, s, params.spp, params.path_seed);
    if params.camera_moving != 0u {
        camera = camera_at(ray_time + 0.5);
    }
    return surface_sample(camera.origin).value > params.threshold;
}

fn camera_ray(x: f32, y: f32) -> Ray {
    let u = (2.0 * x / f32(params.width) - 1.0) * camera.half_width;
    let v = (1.0 - 2.0 * y / f32(params.height)) * camera.half_height;
    return make_ray(camera.origin, camera.forward + camera.right * u + camera.up * v);
}

@compute @workgroup_size(8, 8, 1)
fn render_pixels(@builtin(global_invocation_id) id: vec3<u32>) {
    let x = id.x;
    let y = params.band_first_row + id.y;
    if x >= params.width || id.y >= params.band_rows || y >= params.height {
        return;
    }
    let pixel = y * params.width + x;
    load_tree_state();
    let camera_inside = tree.camera_inside != 0u;
    if params.output_mode == 1u {
        camera = frame_camera();
        output[pixel] = trace_sample(camera_ray(f32(x) + 0.5, f32(y) + 0.5), camera_inside, true);
        report_loop_iterations();
        return;
    }
    rays_traced = 0u;
    var sum = vec3<f32>(0.0);
    let last = min(params.sample_first + params.sample_count, params.spp);
    for (var s = params.sample_first; s < last; s += 1u) {
        loop_iterations += 1u;
        let inside = begin_sample(x, y, s, camera_inside);
        let offset = pixel_sample(x, y, s, params.spp);
        sum += trace_sample(camera_ray(f32(x) + offset.x, f32(y) + offset.y), inside, false).xyz;
    }
    var prior = vec4<f32>(0.0);
    if params.sample_first > 0u {
        prior = output[pixel];
    }
    output[pixel] = prior + vec4<f32>(sum, f32(rays_traced));
    report_loop_iterations();
}

// The tree state of a tree built on the device (one invocation, before the frame's bands): the
// scene's scale from the root's box, as Bvh::scene_scale and shade::shading_epsilon compute it,
// and whether the camera is inside the surface, as trace::is_inside answers it.
@compute @workgroup_size(1, 1, 1)
fn frame_state() {
    load_tree_state();
    if node_count == 0u {
        tree.epsilon = 1e-3 * params.epsilon_fraction;
        tree.tolerance = 1e-3 * params.relative_tolerance;
        tree.camera_inside = 0u;
        return;
    }
    let root = nodes[0];
    let scale = max(length(root.bounds_max - root.bounds_min), 1e-3);
    var epsilon_scale = max(scale, params.view_distance);
    if !(epsilon_scale < T_INFINITY) {
        epsilon_scale = scale;
    }
    tree.epsilon = epsilon_scale * params.epsilon_fraction;
    tree.tolerance = scale * params.relative_tolerance;
    tree.camera_inside = u32(surface_sample(params.camera_origin).value > params.threshold);
}
