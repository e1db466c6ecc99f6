//! Host-side twins of the WGSL structs that are not already the CPU's own arrays.
//!
//! Keep in sync with `shaders/common.wgsl` (`FrameParams`, `GpuLight`, `TreeState`) and `shaders/animate.wgsl`
//! (`AnimateParams`); `tests/layout.rs` checks every size and offset through naga.

use bytemuck::{Pod, Zeroable};
use metaray::bvh::Bvh;
use metaray::frame::RenderSettings;
use metaray::kernel::Kernel;
use metaray::scene::{Background, Scene};

/// A point light as the shader reads it (two vec4s).
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C, align(16))]
pub struct GpuLight {
    /// World position.
    pub position: [f32; 3],
    /// Padding.
    pub pad0: f32,
    /// Linear RGB intensity.
    pub intensity: [f32; 3],
    /// A sphere light's probability of being drawn for a light sample
    /// (`metaray::light::sphere::pick_probabilities`); 0 for a point light.
    pub pick: f32,
}

/// Everything a frame's trace needs besides the arrays: camera, shading, ground, sky, and the band
/// of rows a dispatch covers.
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C, align(16))]
pub struct FrameParams {
    /// Camera position.
    pub camera_origin: [f32; 3],
    /// Image width in pixels.
    pub width: u32,
    /// Unit view direction.
    pub camera_forward: [f32; 3],
    /// Image height in pixels.
    pub height: u32,
    /// Unit right vector.
    pub camera_right: [f32; 3],
    /// tan(fov_x / 2).
    pub half_width: f32,
    /// Unit up vector of the image plane.
    pub camera_up: [f32; 3],
    /// tan(fov_y / 2).
    pub half_height: f32,
    /// Sky color at the horizon, or the constant background.
    pub sky_horizon: [f32; 3],
    /// 0: sky gradient, 1: constant, 2: the path integrator's environment map.
    pub background_kind: u32,
    /// Sky color at the zenith.
    pub sky_zenith: [f32; 3],
    /// Samples per pixel.
    pub spp: u32,
    /// First checker color.
    pub ground_color0: [f32; 3],
    /// Height of the ground plane.
    pub ground_height: f32,
    /// Second checker color.
    pub ground_color1: [f32; 3],
    /// Checker cell size.
    pub ground_check_size: f32,
    /// Ground reflectivity.
    pub ground_mirror: f32,
    /// 1 when there is a ground plane.
    pub has_ground: u32,
    /// Entries of the light buffer in use.
    pub light_count: u32,
    /// |look_at − camera|, for the shading epsilon of a tree built on the device.
    pub view_distance: f32,
    /// Iso-surface threshold.
    pub threshold: f32,
    /// `Kernel as u32`.
    pub kernel: u32,
    /// `metaray::integrator::EPSILON_FRACTION`, for a tree built on the device.
    pub epsilon_fraction: f32,
    /// `metaray::trace::RELATIVE_TOLERANCE`, for a tree built on the device.
    pub relative_tolerance: f32,
    /// Bounces.
    pub max_depth: u32,
    /// 0: shaded, 1: first hit (AOVs), 2 ([`OUTPUT_SHADED_AND_GUIDES`]): shaded, followed
    /// in the output by the sums of the denoiser's guides (albedo, then normal: an image each).
    pub output_mode: u32,
    /// 1 when every ball carries an ellipsoid map in the shapes buffer, 0 for spheres (set by
    /// the upload, from the tree it binds).
    pub ellipsoids: u32,
    /// First row of the band a dispatch covers.
    pub band_first_row: u32,
    /// Material: Blinn–Phong specular weight.
    pub specular: f32,
    /// Material: Blinn–Phong exponent.
    pub shininess: f32,
    /// Material: mirror reflectivity.
    pub mirror: f32,
    /// Material: transparency.
    pub transparency: f32,
    /// Material: index of refraction.
    pub ior: f32,
    /// Material: ambient term.
    pub ambient: f32,
    /// Rows the dispatch covers.
    pub band_rows: u32,
    /// Path integrator: the thin lens's radius (0: a pinhole).
    pub aperture: f32,
    /// First sample the dispatch adds to each pixel's sum.
    pub sample_first: u32,
    /// Samples the dispatch adds.
    pub sample_count: u32,
    /// Loop iterations an invocation may run before its pixel is flagged (see
    /// [`SOFTWARE_LOOP_BUDGET`]).
    pub loop_budget: u32,
    /// Path integrator: the distance to the plane in focus.
    pub focus_distance: f32,
    /// Path integrator: Beer–Lambert absorption inside glass.
    pub absorption: [f32; 3],
    /// Path integrator: the seed of the samples.
    pub path_seed: u32,
    /// Path integrator: `MaterialKind as u32` (diffuse, glass, plastic, metal).
    pub path_material: u32,
    /// Path integrator: the material's GGX α.
    pub path_alpha: f32,
    /// Path integrator: the clamp of indirect light (≤ 0: none).
    pub path_clamp: f32,
    /// Path integrator: the ground mirror's GGX α.
    pub ground_alpha: f32,
    /// Whitted: the least weight of a traced secondary ray.
    pub min_ray_weight: f32,
    /// Path integrator: the first sphere light in the lights buffer (the point lights first).
    pub sphere_light_first: u32,
    /// 1 when the balls move over the shutter: the motion buffer holds each node's boxes at
    /// the shutter's opening and closing, then each ball's displacement, and every sample
    /// takes a time ([`metaray::bvh::Motion`], [`metaray::integrator::sample_time`]).
    pub moving: u32,
    /// 1 when the camera moves over the shutter: each sample's camera blends `camera_open`
    /// and `camera_close` ([`metaray::scene::Scene::camera_shutter`]).
    pub camera_moving: u32,
    /// The camera's frame when the shutter opens.
    pub camera_open: GpuCamera,
    /// The camera's frame when the shutter closes.
    pub camera_close: GpuCamera,
}

/// A camera frame as the shaders blend it (`GpuCamera` in `shaders/common.wgsl`).
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C, align(16))]
pub struct GpuCamera {
    /// The eye.
    pub origin: [f32; 3],
    /// Padding.
    pub pad0: f32,
    /// The view direction.
    pub forward: [f32; 3],
    /// Padding.
    pub pad1: f32,
    /// The image plane's right.
    pub right: [f32; 3],
    /// Its half width at unit distance.
    pub half_width: f32,
    /// Its up.
    pub up: [f32; 3],
    /// Its half height at unit distance.
    pub half_height: f32,
}

impl GpuCamera {
    /// The frame as the shaders read it.
    pub fn of(frame: &metaray::camera::CameraFrame) -> GpuCamera {
        GpuCamera {
            origin: frame.origin().to_array(),
            pad0: 0.0,
            forward: frame.forward().to_array(),
            pad1: 0.0,
            right: frame.right().to_array(),
            half_width: frame.half_width(),
            up: frame.up().to_array(),
            half_height: frame.half_height(),
        }
    }
}

/// Loop iterations one invocation may run on llvmpipe. Mesa's gallivm ends a shader's loops,
/// silently, once a SIMD vector of invocations has run 65 535 iterations in all
/// (`LP_MAX_TGSI_LOOP_ITERATIONS`), and a vector runs the union of its lanes' iterations: the
/// shader counts each invocation's own iterations, and a frame where one exceeds a quarter of the
/// limit is reported instead of returned (measured: a lane at 40 861 came back wrong, lanes below
/// 28 128 right).
pub const SOFTWARE_LOOP_BUDGET: u32 = 16_384;

/// Status bit: the traversal stack overflowed. Keep in sync with `shaders/common.wgsl` (the
/// layout test compares every shared constant through naga).
pub const STATUS_TRAVERSAL_OVERFLOW: u32 = 1;
/// Status bit: the shading loop's pending-ray stack overflowed.
pub const STATUS_PENDING_OVERFLOW: u32 = 2;
/// Status bit: the gap bisection stack overflowed.
pub const STATUS_GAP_OVERFLOW: u32 = 4;
/// Status bit: an invocation ran past the software adapter's loop budget.
pub const STATUS_LOOP_BUDGET: u32 = 8;
/// Status bit: more nodes or balls met at one point of a ray than the sweep's lists hold.
pub const STATUS_SWEEP_OVERFLOW: u32 = 16;
/// Status bit: more supports held one point of a ray than the sweep's active list holds.
pub const STATUS_ACTIVE_OVERFLOW: u32 = 32;
/// Balls the GPU sweep keeps active at once (the CPU's list grows).
pub const SWEEP_ACTIVE: u32 = 96;
/// Rays the shader's shading loop keeps pending (a transparent surface adds two per bounce).
pub const MAX_PENDING: u32 = 16;

/// Parameters of the animation shader.
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C, align(16))]
pub struct AnimateParams {
    /// Seconds.
    pub time: f32,
    /// Balls to animate.
    pub count: u32,
    /// Invocations per row of the dispatch grid.
    pub row_length: u32,
    /// Padding.
    pub pad: u32,
}

/// Parameters of the Morton-code stage (`MortonParams` in `shaders/morton.wgsl`; keep in sync).
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C, align(16))]
pub struct MortonParams {
    /// Balls.
    pub count: u32,
    /// Padding.
    pub pad: [u32; 3],
}

/// Parameters of one radix-sort pass (`SortParams` in `shaders/radix_sort.wgsl`; keep in sync).
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C, align(16))]
pub struct SortParams {
    /// Keys to sort.
    pub count: u32,
    /// The digit of this pass: bits `shift .. shift + 8`.
    pub shift: u32,
    /// Blocks of [`crate::sort::BLOCK`] keys (the count and scatter dispatches).
    pub blocks: u32,
    /// Entries of the histogram the scan sums (`RADIX × blocks`, or a plain scan's length).
    pub scan_length: u32,
}

/// Parameters of the LBVH stages (`BuildParams` in `shaders/lbvh.wgsl`; keep in sync).
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C, align(16))]
pub struct LbvhParams {
    /// Balls.
    pub count: u32,
    /// Most balls in one leaf.
    pub leaf_size: u32,
    /// Padding.
    pub pad: [u32; 2],
}

/// What the trace takes from the frame's tree besides its arrays (`TreeState` in
/// `shaders/common.wgsl`): written by the host for a tree the CPU built, and on the device for
/// one built there (the build's summary, then the trace shader's `frame_state`).
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C, align(16))]
pub struct TreeState {
    /// Deepest node's depth.
    pub depth: u32,
    /// Nodes in use (0: empty scene).
    pub node_count: u32,
    /// Device builds: the radix tree's depth.
    pub radix_depth: u32,
    /// Padding.
    pub pad0: u32,
    /// Offset of secondary ray origins ([`metaray::integrator::shading_epsilon`]).
    pub epsilon: f32,
    /// Root tolerance (`RELATIVE_TOLERANCE` of the scene diagonal).
    pub tolerance: f32,
    /// 1 when the camera is inside the surface.
    pub camera_inside: u32,
    /// Padding.
    pub pad1: u32,
}

impl TreeState {
    /// The state of a tree the CPU built, as the CPU tracer computes it.
    pub fn of(scene: &Scene, bvh: &Bvh) -> TreeState {
        TreeState {
            depth: bvh.stats.depth as u32,
            node_count: bvh.nodes.len() as u32,
            radix_depth: 0,
            pad0: 0,
            epsilon: metaray::integrator::shading_epsilon(scene, bvh),
            tolerance: bvh.scene_scale() * metaray::trace::RELATIVE_TOLERANCE,
            camera_inside: metaray::trace::is_inside(bvh, scene.camera.position) as u32,
            pad1: 0,
        }
    }
}

/// `FrameParams::background_kind` of a sky gradient (`BACKGROUND_SKY` in common.wgsl).
pub const BACKGROUND_SKY: u32 = 0;
/// `FrameParams::background_kind` of a constant background.
pub const BACKGROUND_CONSTANT: u32 = 1;
/// `FrameParams::background_kind` of an environment map (the path integrator's).
pub const BACKGROUND_MAP: u32 = 2;

impl FrameParams {
    /// The parameters of one frame whose field is `kernel` at `threshold`.
    pub fn new(scene: &Scene, kernel: Kernel, threshold: f32, settings: &RenderSettings) -> Self {
        let frame = scene.camera.frame(settings.width, settings.height);
        let [open, close] = scene.camera_shutter.map_or([frame, frame], |cameras| {
            cameras.map(|camera| camera.frame(settings.width, settings.height))
        });
        let (sky_horizon, sky_zenith, background_kind) = match &scene.background {
            Background::Sky { horizon, zenith } => (*horizon, *zenith, BACKGROUND_SKY),
            Background::Constant(c) => (*c, *c, BACKGROUND_CONSTANT),
            // The path integrator's map, in the environment buffer (Whitted's are refused).
            Background::Map(_) => (glam::Vec3::ZERO, glam::Vec3::ZERO, BACKGROUND_MAP),
        };
        let ground = scene.ground.unwrap_or(metaray::scene::Ground::at(0.0, 1.0));
        let material = scene.material;
        FrameParams {
            camera_origin: frame.origin().to_array(),
            width: settings.width,
            camera_forward: frame.forward().to_array(),
            height: settings.height,
            camera_right: frame.right().to_array(),
            half_width: frame.half_width(),
            camera_up: frame.up().to_array(),
            half_height: frame.half_height(),
            sky_horizon: sky_horizon.to_array(),
            background_kind,
            sky_zenith: sky_zenith.to_array(),
            spp: settings.spp,
            ground_color0: ground.colors[0].to_array(),
            ground_height: ground.height,
            ground_color1: ground.colors[1].to_array(),
            ground_check_size: ground.check_size,
            ground_mirror: ground.mirror,
            has_ground: scene.ground.is_some() as u32,
            light_count: (scene.lights.len() + scene.sphere_lights.len()) as u32,
            view_distance: (scene.camera.look_at - scene.camera.position).length(),
            threshold,
            kernel: kernel as u32,
            epsilon_fraction: metaray::integrator::EPSILON_FRACTION,
            relative_tolerance: metaray::trace::RELATIVE_TOLERANCE,
            max_depth: settings.max_depth,
            output_mode: output_mode(settings),
            ellipsoids: 0,
            band_first_row: 0,
            specular: material.specular,
            shininess: material.shininess,
            mirror: material.mirror,
            transparency: material.transparency,
            ior: material.ior,
            ambient: material.ambient,
            band_rows: settings.height,
            aperture: scene.lens.aperture,
            sample_first: 0,
            sample_count: settings.spp,
            loop_budget: u32::MAX,
            focus_distance: scene.focus_distance(),
            absorption: material.absorption.to_array(),
            path_seed: scene.integrator.seed,
            path_material: material.kind as u32,
            path_alpha: material.alpha(),
            path_clamp: scene.indirect_clamp.unwrap_or(0.0),
            ground_alpha: ground.mirror_alpha(),
            min_ray_weight: scene.min_ray_weight,
            sphere_light_first: scene.lights.len() as u32,
            moving: 0,
            camera_moving: scene.camera_shutter.is_some() as u32,
            camera_open: GpuCamera::of(&open),
            camera_close: GpuCamera::of(&close),
        }
    }
}

/// The scene's lights in the shader's layout (at least one entry: bindings cannot be empty):
/// point lights, then sphere lights with their radius in `pad0` and their radiance as the
/// intensity (path.wgsl tells them apart by the radius).
pub fn gpu_lights(scene: &Scene) -> Vec<GpuLight> {
    let points = scene.lights.iter().map(|l| GpuLight {
        position: l.position.to_array(),
        pad0: 0.0,
        intensity: l.intensity.to_array(),
        pick: 0.0,
    });
    let picks = metaray::light::sphere::pick_probabilities(&scene.sphere_lights);
    let spheres = scene
        .sphere_lights
        .iter()
        .zip(picks)
        .map(|(l, pick)| GpuLight {
            position: l.center.to_array(),
            pad0: l.radius,
            intensity: l.radiance.to_array(),
            pick,
        });
    let mut lights: Vec<GpuLight> = points.chain(spheres).collect();
    if lights.is_empty() {
        lights.push(GpuLight::zeroed());
    }
    lights
}

/// [`FrameParams::output_mode`] of a shaded frame followed by its denoising guides (the path
/// shader's `OUTPUT_SHADED_AND_GUIDES`).
pub const OUTPUT_SHADED_AND_GUIDES: u32 = 2;

/// What a frame's dispatches write: shaded pixels, first hits (an AOV), or shaded pixels and
/// the denoiser's guides.
pub fn output_mode(settings: &RenderSettings) -> u32 {
    match (settings.aov, settings.denoise || settings.guides) {
        (Some(_), _) => 1,
        (None, true) => OUTPUT_SHADED_AND_GUIDES,
        (None, false) => 0,
    }
}
