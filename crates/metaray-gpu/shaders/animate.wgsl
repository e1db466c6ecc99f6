// The demos' motion on the GPU: the twin of `swirl_ball_at` in crates/metaray/src/scene/demo.rs.
// Writes balls in the layout of crates/metaray/src/model.rs (Ball).

// Keep in sync with crates/metaray/src/scene/demo.rs (SwirlBall).
struct SwirlBall {
    base: vec3<f32>,
    support_radius: f32,
    frequency: vec3<f32>,
    orbit_radius: f32,
    phase: vec3<f32>,
    inclination: f32,
    color: vec3<f32>,
    angular_speed: f32,
    azimuth: f32,
    strength: f32,
    padding: vec2<f32>,
}

struct Ball {
    center: vec3<f32>,
    support_radius: f32,
    color: vec3<f32>,
    strength: f32,
}

// Keep in sync with crates/metaray-gpu/src/layout.rs (AnimateParams).
struct AnimateParams {
    time: f32,
    count: u32,
    // Invocations per row of the dispatch grid (workgroups in x times 64).
    row_length: u32,
    _pad: u32,
}

const DRIFT_AMPLITUDE: f32 = 1.5;
const F32_MIN: f32 = -3.4028235e38;

@group(0) @binding(0) var<storage, read> animate_params: AnimateParams;
@group(0) @binding(1) var<storage, read> swirl: array<SwirlBall>;
@group(0) @binding(2) var<storage, read_write> animated: array<Ball>;

@compute @workgroup_size(64, 1, 1)
fn animate(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.y * animate_params.row_length + id.x;
    if i >= animate_params.count {
        return;
    }
    let s = swirl[i];
    let time = animate_params.time;
    let drift = vec3<f32>(
        sin(s.frequency.x * time + s.phase.x),
        sin(s.frequency.y * time + s.phase.y) * 0.5,
        sin(s.frequency.z * time + s.phase.z),
    ) * DRIFT_AMPLITUDE;
    let azimuth = s.azimuth + s.angular_speed * time;
    let offset = vec3<f32>(
        sin(s.inclination) * cos(azimuth),
        cos(s.inclination),
        sin(s.inclination) * sin(azimuth),
    ) * s.orbit_radius;
    let center = max(s.base + drift + offset, vec3<f32>(F32_MIN, 0.0, F32_MIN));
    animated[i] = Ball(center, s.support_radius, s.color, s.strength);
}
