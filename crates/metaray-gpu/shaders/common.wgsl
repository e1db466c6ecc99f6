// Shared declarations of the trace shader: the flat BVH arrays exactly as the CPU builder lays
// them out, the per-frame parameters, and the kernels.
//
// Keep in sync with crates/metaray/src/bvh/mod.rs (BvhNode), crates/metaray/src/model.rs (Ball),
// crates/metaray-gpu/src/layout.rs (FrameParams, GpuLight) and crates/metaray/src/kernel.rs.
// The test `layouts_match_wgsl` checks sizes and offsets through naga.

// Interior node: count == 0, left child at index + 1, right child at `first`.
// Leaf: `count` balls, balls[first .. first + count] (the CPU stores them leaf after leaf).
struct BvhNode {
    bounds_min: vec3<f32>,
    first: u32,
    bounds_max: vec3<f32>,
    count: u32,
}

struct Ball {
    center: vec3<f32>,
    support_radius: f32,
    color: vec3<f32>,
    strength: f32,
}

struct GpuLight {
    position: vec3<f32>,
    _pad0: f32,
    intensity: vec3<f32>,
    // A sphere light's probability of being drawn for a light sample (0 for a point light).
    pick: f32,
}

struct FrameParams {
    camera_origin: vec3<f32>,
    width: u32,
    camera_forward: vec3<f32>,
    height: u32,
    camera_right: vec3<f32>,
    half_width: f32,
    camera_up: vec3<f32>,
    half_height: f32,
    sky_horizon: vec3<f32>,
    // 0: sky gradient from horizon to zenith, 1: constant `sky_horizon`, 2: the path
    // integrator's environment map (path.wgsl).
    background_kind: u32,
    sky_zenith: vec3<f32>,
    spp: u32,
    ground_color0: vec3<f32>,
    ground_height: f32,
    ground_color1: vec3<f32>,
    ground_check_size: f32,
    ground_mirror: f32,
    has_ground: u32,
    light_count: u32,
    // |look_at - camera|, for `frame_state`'s shading epsilon.
    view_distance: f32,
    threshold: f32,
    kernel: u32,
    // integrator/mod.rs's EPSILON_FRACTION and trace.rs's RELATIVE_TOLERANCE, for `frame_state`.
    epsilon_fraction: f32,
    relative_tolerance: f32,
    max_depth: u32,
    // 0: shaded radiance, 1: first hit only (mask, depth and normal AOVs).
    output_mode: u32,
    // 1 when every ball carries an ellipsoid map in `shapes`, 0 when all are spheres.
    ellipsoids: u32,
    band_first_row: u32,
    specular: f32,
    shininess: f32,
    mirror: f32,
    transparency: f32,
    ior: f32,
    ambient: f32,
    band_rows: u32,
    // The path integrator's thin lens: its radius (0: a pinhole).
    aperture: f32,
    // The dispatch adds samples [sample_first, sample_first + sample_count) to the pixel's sum.
    sample_first: u32,
    sample_count: u32,
    // Loop iterations an invocation may run before its result is flagged as untrustworthy
    // (llvmpipe stops loops after 65535 iterations per invocation; unlimited on hardware).
    loop_budget: u32,
    // The path integrator's plane of focus, along the view direction.
    focus_distance: f32,
    // The path integrator (path.wgsl): glass's Beer–Lambert absorption, the seed, the
    // material (`MaterialKind as u32`: diffuse, glass, plastic, metal), its GGX α, the clamp
    // (≤ 0: none) and the ground mirror's α. Then the whitted integrator's least weight of a
    // traced secondary ray. (272 bytes in all, within the dynamic-offset stride.)
    absorption: vec3<f32>,
    path_seed: u32,
    path_material: u32,
    path_alpha: f32,
    path_clamp: f32,
    ground_alpha: f32,
    min_ray_weight: f32,
    // The first sphere light in the lights buffer (the point lights come first).
    sphere_light_first: u32,
    // 1 when the balls move over the shutter (`motion` below, bvh/motion.rs).
    moving: u32,
    // 1 when the camera moves over the shutter: a sample's camera blends the two below
    // (CameraFrame::lerp).
    camera_moving: u32,
    camera_open: GpuCamera,
    camera_close: GpuCamera,
}

// A camera frame (layout.rs GpuCamera).
struct GpuCamera {
    origin: vec3<f32>,
    _pad0: f32,
    forward: vec3<f32>,
    _pad1: f32,
    right: vec3<f32>,
    half_width: f32,
    up: vec3<f32>,
    half_height: f32,
}

@group(0) @binding(0) var<storage, read> params: FrameParams;
@group(0) @binding(1) var<storage, read> nodes: array<BvhNode>;
@group(0) @binding(4) var<storage, read> balls: array<Ball>;
@group(0) @binding(5) var<storage, read> lights: array<GpuLight>;
// Shaded: (sum of the samples' rgb, rays traced for the pixel); the host divides by spp. First hit: (normal, t) with t < 0 for a miss.
@group(0) @binding(6) var<storage, read_write> output: array<vec4<f32>>;
// status[0]: bit flags of overflowed fixed-size stacks and budgets (STATUS_*), never silently
// ignored; status[1]: the most loop iterations any invocation ran.
@group(0) @binding(7) var<storage, read_write> status: array<atomic<u32>>;

// What the trace takes from the frame's tree besides its arrays. The host writes it for a tree
// the CPU built; for one built on the device, shaders/lbvh.wgsl writes the first three words
// (its summary) and `frame_state` the rest, so that the tree never returns to the host.
struct TreeState {
    // Deepest node's depth (the tracers' stacks hold MAX_DEPTH).
    depth: u32,
    // Nodes in use (0: empty scene).
    node_count: u32,
    // Device builds: the radix tree's depth (the fitting runs must be as many).
    radix_depth: u32,
    _pad0: u32,
    // Offset of secondary ray origins (shade::shading_epsilon).
    epsilon: f32,
    // Root tolerance (RELATIVE_TOLERANCE of the scene diagonal).
    tolerance: f32,
    // 1 when the camera is inside the surface.
    camera_inside: u32,
    _pad1: u32,
}
@group(0) @binding(8) var<storage, read_write> tree: TreeState;
// The balls' ellipsoid maps M (model/ellipsoid.rs) as the CPU stores them: ELLIPSOID_FLOATS
// floats per ball, the rows of M, in the order of `balls`. With `params.ellipsoids` 0 it holds
// one unused entry (a binding cannot be empty) and every ball is a sphere.
@group(0) @binding(9) var<storage, read> shapes: array<f32>;

const ELLIPSOID_FLOATS: u32 = 9u;

// A moving frame's motion (bvh::Motion), with `params.moving` 1: for each node its box at the
// shutter's opening (lower, upper) and closing (lower, upper), four vectors (NodeEnds), then
// for each ball of the leaf order its displacement over the shutter. A still frame binds one
// unused vector.
@group(0) @binding(11) var<storage, read> motion: array<vec4<f32>>;

// The shutter time of the sample being traced, in [-0.5, 0.5] (Ray::time): every ray of the
// sample sees the balls there. 0 in a still frame.
var<private> ray_time: f32 = 0.0;

// The camera of the sample being traced: the frame's, or under a moving camera the blend at
// the sample's time (begin_sample).
var<private> camera: GpuCamera;

// The frame's own camera, at the shutter's centre.
fn frame_camera() -> GpuCamera {
    return GpuCamera(params.camera_origin, 0.0, params.camera_forward, 0.0, params.camera_right, params.half_width, params.camera_up, params.half_height);
}

// CameraFrame::lerp of the shutter's cameras, at the fraction s of the shutter.
fn camera_at(s: f32) -> GpuCamera {
    let a = params.camera_open;
    let b = params.camera_close;
    return GpuCamera(
        mix(a.origin, b.origin, s), 0.0,
        mix(a.forward, b.forward, s), 0.0,
        mix(a.right, b.right, s), a.half_width + (b.half_width - a.half_width) * s,
        mix(a.up, b.up, s), a.half_height + (b.half_height - a.half_height) * s,
    );
}

// Ball `index`'s center at the sample's time (Bvh::center_at).
fn ball_center(index: u32, ball: Ball) -> vec3<f32> {
    if params.moving != 0u {
        return ball.center + motion[4u * node_count + index].xyz * ray_time;
    }
    return ball.center;
}

// Node `index`'s box at the sample's time (NodeEnds::at), or its own box in a still frame.
struct NodeBox {
    lower: vec3<f32>,
    upper: vec3<f32>,
}

fn node_box(index: u32, node: BvhNode) -> NodeBox {
    if params.moving != 0u {
        let s = ray_time + 0.5;
        let open_lower = motion[4u * index].xyz;
        let open_upper = motion[4u * index + 1u].xyz;
        let close_lower = motion[4u * index + 2u].xyz;
        let close_upper = motion[4u * index + 3u].xyz;
        return NodeBox(open_lower + (close_lower - open_lower) * s, open_upper + (close_upper - open_upper) * s);
    }
    return NodeBox(node.bounds_min, node.bounds_max);
}

// Ellipsoid::local: M·offset for ball `index`.
fn to_unit(index: u32, offset: vec3<f32>) -> vec3<f32> {
    let at = index * ELLIPSOID_FLOATS;
    let r0 = vec3<f32>(shapes[at], shapes[at + 1u], shapes[at + 2u]);
    let r1 = vec3<f32>(shapes[at + 3u], shapes[at + 4u], shapes[at + 5u]);
    let r2 = vec3<f32>(shapes[at + 6u], shapes[at + 7u], shapes[at + 8u]);
    return vec3<f32>(dot(r0, offset), dot(r1, offset), dot(r2, offset));
}

// Ellipsoid::q_and_gradient's gradient, 2·Mᵀ·u for u = M·offset.
fn from_unit_gradient(index: u32, u: vec3<f32>) -> vec3<f32> {
    let at = index * ELLIPSOID_FLOATS;
    let r0 = vec3<f32>(shapes[at], shapes[at + 1u], shapes[at + 2u]);
    let r1 = vec3<f32>(shapes[at + 3u], shapes[at + 4u], shapes[at + 5u]);
    let r2 = vec3<f32>(shapes[at + 6u], shapes[at + 7u], shapes[at + 8u]);
    return 2.0 * (r0 * u.x + r1 * u.y + r2 * u.z);
}

// The tree state's words the hot loops read, copied once per invocation.
var<private> node_count: u32;
var<private> epsilon: f32;
var<private> tolerance: f32;

fn load_tree_state() {
    node_count = tree.node_count;
    epsilon = tree.epsilon;
    tolerance = tree.tolerance;
}

const STATUS_TRAVERSAL_OVERFLOW: u32 = 1u;
const STATUS_PENDING_OVERFLOW: u32 = 2u;
const STATUS_GAP_OVERFLOW: u32 = 4u;
const STATUS_LOOP_BUDGET: u32 = 8u;
const STATUS_SWEEP_OVERFLOW: u32 = 16u;
const STATUS_ACTIVE_OVERFLOW: u32 = 32u;

var<private> loop_iterations: u32;

fn report_loop_iterations() {
    atomicMax(&status[1], loop_iterations);
    if loop_iterations > params.loop_budget {
        report_overflow(STATUS_LOOP_BUDGET);
    }
}

// Stands in for f32::INFINITY: WGSL has no infinity literal.
// `FrameParams::background_kind` (layout.rs: BACKGROUND_*).
const BACKGROUND_SKY: u32 = 0u;
const BACKGROUND_CONSTANT: u32 = 1u;
const BACKGROUND_MAP: u32 = 2u;

const T_INFINITY: f32 = 3.0e38;

fn report_overflow(flag: u32) {
    atomicOr(&status[0], flag);
}

// ---- kernel.rs ------------------------------------------------------------------------------

// Value and slope dK/dq of the kernel at q = x² (x in support radii); zero outside.
// Kernel codes: the discriminants of `Kernel` in kernel.rs.
const KERNEL_POVRAY: u32 = 0u;
const KERNEL_WYVILL: u32 = 1u;
const KERNEL_WENDLAND: u32 = 2u;
const KERNEL_CUBIC: u32 = 3u;

fn value_and_slope(kernel: u32, q: f32) -> vec2<f32> {
    var result = vec2<f32>(0.0, 0.0);
    if q < 1.0 {
        if kernel == KERNEL_POVRAY {
            let u = 1.0 - q;
            result = vec2<f32>(u * u, -2.0 * u);
        } else if kernel == KERNEL_WYVILL {
            let value = 1.0 + q * (-22.0 / 9.0 + q * (17.0 / 9.0 - q * (4.0 / 9.0)));
            let slope = -22.0 / 9.0 + q * (34.0 / 9.0 - q * (4.0 / 3.0));
            result = vec2<f32>(value, slope);
        } else if kernel == KERNEL_WENDLAND {
            let x = sqrt(q);
            let u = 1.0 - x;
            let u3 = u * u * u;
            result = vec2<f32>(u3 * u * (4.0 * x + 1.0), -10.0 * u3);
        } else { // KERNEL_CUBIC
            let x = sqrt(q);
            if x < 0.5 {
                result = vec2<f32>(1.0 - 6.0 * q + 6.0 * q * x, -6.0 + 9.0 * x);
            } else {
                let u = 1.0 - x;
                result = vec2<f32>(2.0 * u * u * u, -3.0 * u * u / x);
            }
        }
    }
    return result;
}

fn kernel_value(kernel: u32, q: f32) -> f32 {
    return value_and_slope(kernel, q).x;
}

// ---- geometry.rs ----------------------------------------------------------------------------

struct Ray {
    origin: vec3<f32>,
    direction: vec3<f32>,
    inv_direction: vec3<f32>,
}

fn make_ray(origin: vec3<f32>, direction: vec3<f32>) -> Ray {
    let d = normalize(direction);
    // The CPU divides by zero into ±inf; WGSL leaves that undefined, so zero components become
    // ±1e-30 (their inverse, ±1e30, orders the slab distances the same way).
    let tiny = vec3<f32>(1e-30);
    let away_from_zero = select(-tiny, tiny, d >= vec3<f32>(0.0));
    let safe = select(d, away_from_zero, abs(d) < tiny);
    return Ray(origin, d, 1.0 / safe);
}

fn ray_at(ray: Ray, t: f32) -> vec3<f32> {
    return ray.origin + ray.direction * t;
}

// (enter, exit) of the ray in the box, clipped to [t_min, t_max]; empty when enter > exit.
fn ray_interval(bounds_min: vec3<f32>, bounds_max: vec3<f32>, ray: Ray, t_min: f32, t_max: f32) -> vec2<f32> {
    let t0 = (bounds_min - ray.origin) * ray.inv_direction;
    let t1 = (bounds_max - ray.origin) * ray.inv_direction;
    let lo = min(t0, t1);
    let hi = max(t0, t1);
    let enter = max(max(max(lo.x, lo.y), lo.z), t_min);
    let exit = min(min(min(hi.x, hi.y), hi.z), t_max);
    return vec2<f32>(enter, exit);
}
