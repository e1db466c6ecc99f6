//! The GPU against its specification, the CPU tracer: the same scenes on both backends must give
//! the same masks (all but 0.1 % of pixels), depths and normals within tolerance, and shaded
//! images within a mean absolute difference of 1/255. Runs on whatever adapter there is
//! (llvmpipe in CI); skipped only when there is none, unless METARAY_REQUIRE_GPU is set (as
//! scripts/test.sh does), in which case a missing adapter fails.

use glam::Vec3;
use metaray::backend::Backend;
use metaray::backend::FnSink;
use metaray::bvh::{BuildParams, Bvh, BvhNode};
use metaray::camera::Camera;
use metaray::frame::{Aov, Frame, FrameImage, RenderSettings};
use metaray::image::linear_to_srgb8;
use metaray::job::RenderJob;
use metaray::kernel::Kernel;
use metaray::model::Ball;
use metaray::random::SplitMix64;
use metaray::render::CpuBackend;
use metaray::scene::{animate_swirl, support_bounds, Demo, Scene};
use metaray::testing::check::{random_balls, random_ellipsoids};
use metaray_gpu::{AdapterChoice, GpuAnimator, GpuBackend};

/// One backend for every test of this file: opening one compiles the shaders, which takes
/// llvmpipe several seconds.
fn gpu() -> Option<&'static GpuBackend> {
    static GPU: std::sync::OnceLock<Option<GpuBackend>> = std::sync::OnceLock::new();
    GPU.get_or_init(|| match GpuBackend::new(AdapterChoice::Any) {
        Ok(backend) => {
            eprintln!("GPU parity on {}", backend.context().adapter_description());
            Some(backend)
        }
        Err(e) if std::env::var_os("METARAY_REQUIRE_GPU").is_none() => {
            eprintln!("skipped: {e}");
            None
        }
        Err(e) => panic!("METARAY_REQUIRE_GPU is set but {e}"),
    })
    .as_ref()
}

const W: u32 = 96;
const H: u32 = 72;

fn settings(aov: Option<Aov>, spp: u32, max_depth: u32) -> RenderSettings {
    RenderSettings {
        width: W,
        height: H,
        spp,
        max_depth,
        aov,
        denoise: false,
        guides: false,
    }
}

fn render(backend: &dyn Backend, scene: &Scene, bvh: &Bvh, settings: RenderSettings) -> Frame {
    backend
        .render_frame(scene, bvh, &settings, &|_| {})
        .unwrap_or_else(|e| panic!("{}: {e}", backend.name()))
}

/// [`render`] on the GPU; a refused frame names its output and the loop iterations it ran.
fn render_gpu(gpu: &GpuBackend, scene: &Scene, bvh: &Bvh, settings: RenderSettings) -> Frame {
    gpu.render_frame(scene, bvh, &settings, &|_| {})
        .unwrap_or_else(|e| {
            panic!(
                "{:?}, {} spp: {e} (at most {} loop iterations per invocation)",
                settings.aov,
                settings.spp,
                gpu.max_loop_iterations()
            )
        })
}

/// Masks (all but 0.1 % of pixels), depths and normals of both backends on one scene: the
/// misfit pixel counts of each.
fn compare_first_hits(
    gpu: &GpuBackend,
    name: &str,
    scene: &Scene,
    bvh: &Bvh,
) -> (usize, usize, usize) {
    let cpu = CpuBackend;
    let (FrameImage::Mask(cm), FrameImage::Mask(gm)) = (
        render(&cpu, scene, bvh, settings(Some(Aov::Mask), 1, 0)).image,
        render_gpu(gpu, scene, bvh, settings(Some(Aov::Mask), 1, 0)).image,
    ) else {
        panic!("mask frames")
    };
    let mask_mismatch = cm.iter().zip(&gm).filter(|(a, b)| a != b).count();
    assert!(
        mask_mismatch as f64 <= 0.001 * cm.len() as f64,
        "{name}: masks differ on {mask_mismatch} of {} pixels",
        cm.len()
    );
    let (FrameImage::Depth(cd), FrameImage::Depth(gd)) = (
        render(&cpu, scene, bvh, settings(Some(Aov::Depth), 1, 0)).image,
        render_gpu(gpu, scene, bvh, settings(Some(Aov::Depth), 1, 0)).image,
    ) else {
        panic!("depth frames")
    };
    let tolerance = 1e-3 * bvh.scene_scale();
    let depth_off = cd
        .iter()
        .zip(&gd)
        .filter(|(a, b)| a.is_finite() && b.is_finite() && (*a - *b).abs() > tolerance)
        .count();
    assert!(
        depth_off as f64 <= 0.001 * cd.len() as f64,
        "{name}: depths differ by more than {tolerance} on {depth_off} pixels"
    );
    let (FrameImage::Normal(cn), FrameImage::Normal(gn)) = (
        render(&cpu, scene, bvh, settings(Some(Aov::Normal), 1, 0)).image,
        render_gpu(gpu, scene, bvh, settings(Some(Aov::Normal), 1, 0)).image,
    ) else {
        panic!("normal frames")
    };
    let normals_off = cn
        .iter()
        .zip(&gn)
        .filter(|(a, b)| (**a - **b).length() > 1e-2)
        .count();
    assert!(
        normals_off as f64 <= 0.002 * cn.len() as f64,
        "{name}: normals differ on {normals_off} pixels"
    );
    (mask_mismatch, depth_off, normals_off)
}

/// Compares both backends on one scene in every output; returns the shaded mean difference.
fn compare(gpu: &GpuBackend, name: &str, scene: &Scene, spp: u32, max_depth: u32) -> f64 {
    let bvh = scene.build_bvh(&BuildParams::fast()).unwrap();
    let cpu = CpuBackend;
    let (mask_mismatch, depth_off, normals_off) = compare_first_hits(gpu, name, scene, &bvh);
    let aov_loops = gpu.max_loop_iterations();
    let cpu_frame = render(&cpu, scene, &bvh, settings(None, spp, max_depth));
    let gpu_frame = render_gpu(gpu, scene, &bvh, settings(None, spp, max_depth));
    println!(
        "{name}: at most {aov_loops} loop iterations per invocation (normals), {} (shaded)",
        gpu.max_loop_iterations()
    );
    let (FrameImage::Shaded(cs), FrameImage::Shaded(gs)) = (cpu_frame.image, gpu_frame.image)
    else {
        panic!("shaded frames")
    };
    let to8 = |c: &Vec3| {
        [
            linear_to_srgb8(c.x),
            linear_to_srgb8(c.y),
            linear_to_srgb8(c.z),
        ]
    };
    let total: u64 = cs
        .iter()
        .zip(&gs)
        .map(|(a, b)| {
            let (a, b) = (to8(a), to8(b));
            (0..3)
                .map(|i| (a[i] as i32 - b[i] as i32).unsigned_abs() as u64)
                .sum::<u64>()
        })
        .sum();
    let mean = total as f64 / (3 * cs.len()) as f64;
    println!(
        "{name}: masks differ on {mask_mismatch}/{} px, depths on {depth_off}, normals on {normals_off}, \
         shaded mean |Δ| = {mean:.4}/255; rays cpu {} gpu {}",
        W * H,
        cpu_frame.rays,
        gpu_frame.rays
    );
    assert!(
        mean <= 1.0,
        "{name}: shaded images differ by {mean:.3}/255 on average"
    );
    // The same ray trees (pixels whose hits differ change a few counts).
    let (cr, gr) = (cpu_frame.rays as f64, gpu_frame.rays as f64);
    assert!(
        (gr - cr).abs() <= 0.01 * cr,
        "{name}: ray counts {cr} vs {gr}"
    );
    mean
}

fn random_scene(seed: u64, kernel: Kernel, count: usize, negative: f32) -> Scene {
    let mut rng = SplitMix64(seed);
    let balls = random_balls(&mut rng, count, 10.0, 1.0, 2.5, negative);
    scene_of(balls, kernel)
}

/// The balls at threshold 0.5, seen from above one corner.
fn scene_of(balls: Vec<Ball>, kernel: Kernel) -> Scene {
    let mut scene = Scene::around(balls, kernel, 0.5, W as f32 / H as f32);
    let bounds = support_bounds(&scene.balls);
    scene.camera = Camera {
        position: bounds.center() + Vec3::new(12.0, 8.0, 20.0),
        look_at: bounds.center(),
        up: Vec3::Y,
        fov_y_degrees: 45.0,
    };
    scene
}

#[test]
fn backends_agree_on_random_scenes_in_every_kernel() {
    let Some(gpu) = gpu() else { return };
    for (i, kernel) in Kernel::ALL.into_iter().enumerate() {
        let scene = random_scene(40 + i as u64, kernel, 60, 0.15);
        compare(gpu, kernel.name(), &scene, 1, 3);
    }
}

/// Rotated ellipsoids of every kernel (maps in a shapes buffer beside the balls): the WGSL
/// chords, bounds and normals through each ball's map, against the CPU's.
#[test]
fn backends_agree_on_rotated_ellipsoids_in_every_kernel() {
    let Some(gpu) = gpu() else { return };
    for (i, kernel) in Kernel::ALL.into_iter().enumerate() {
        let mut rng = SplitMix64(70 + i as u64);
        let set = random_ellipsoids(&mut rng, 60, 10.0, 1.0, 2.0, 0.15);
        let mut scene = scene_of(set.balls, kernel);
        scene.shapes = set.shapes;
        compare(gpu, &format!("ellipsoids, {}", kernel.name()), &scene, 1, 3);
    }
}

/// A pool of SPH fluid at rest (a jittered lattice at spacing 2r, support 4r) with Yu & Turk's
/// anisotropic kernels, as `--anisotropic` makes them: stretched and turned, with smoothed
/// centres. Masks, depths and normals only, on a shallow pool: a shaded ray along its top runs
/// through dozens of flat supports at once, past llvmpipe's loop budget (hardware has none; the
/// rotated ellipsoids above are compared shaded).
#[test]
fn backends_agree_on_an_anisotropic_fluid() {
    use metaray::model::anisotropy::{anisotropic_kernels, AnisotropyParams, Watch};
    let Some(gpu) = gpu() else { return };
    let (r, n) = (0.05f32, [6, 2, 6]);
    let mut rng = SplitMix64(77);
    let mut balls = Vec::new();
    for i in 0..n[0] {
        for j in 0..n[1] {
            for k in 0..n[2] {
                let jitter = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) - 0.5;
                let p = Vec3::new(i as f32, j as f32, k as f32) * 2.0 * r + jitter * (0.4 * r);
                balls.push(Ball::new(p, 4.0 * r, 1.0));
            }
        }
    }
    let threshold = 0.6 * metaray::job::rest_field(Kernel::Cubic, 4.0 * r, 2.0 * r);
    let (balls, shapes) =
        anisotropic_kernels(&balls, &AnisotropyParams::default(), Watch::none()).unwrap();
    let mut scene = Scene::around(balls, Kernel::Cubic, threshold, W as f32 / H as f32);
    scene.shapes = shapes;
    let bvh = scene.build_bvh(&BuildParams::fast()).unwrap();
    let (masks, depths, normals) = compare_first_hits(gpu, "anisotropic fluid", &scene, &bvh);
    println!(
        "anisotropic fluid: masks differ on {masks} px, depths on {depths}, normals on {normals}"
    );
}

fn dense_scene(count: usize) -> Scene {
    // Overlapping balls in a small cube: every support overlaps all the others.
    let mut rng = SplitMix64(99);
    let balls = random_balls(&mut rng, count, 4.0, 2.0, 3.0, 0.2);
    let mut scene = Scene::around(balls, Kernel::Wendland, 0.9, W as f32 / H as f32);
    scene.camera.fov_y_degrees = 30.0;
    scene
}

/// Dense data as users bring it: an SPH fluid (≈ 45 neighbours per support), shaded with
/// shadows and mirrors; and a molecule.
#[test]
fn backends_agree_on_a_dense_fluid_and_a_molecule() {
    use metaray::testing::workload::{dense_fluid, molecule, FLUID_THRESHOLD, MOLECULE_THRESHOLD};
    let Some(gpu) = gpu() else { return };
    let scenes = [
        ("dense fluid", dense_fluid(3000, 5), FLUID_THRESHOLD),
        ("molecule", molecule(2000, 5), MOLECULE_THRESHOLD),
    ];
    for (name, balls, threshold) in scenes {
        let scene = Scene::around(balls, Kernel::Povray, threshold, W as f32 / H as f32);
        compare(gpu, name, &scene, 1, 3);
    }
}

/// A frame whose rays pass llvmpipe's loop limit: a software adapter refuses it with the
/// limit's name (never a wrong picture); a hardware GPU, which has no such limit, renders it as
/// the CPU does.
#[test]
fn the_software_adapters_loop_limit_is_reported_not_rendered() {
    let Some(gpu) = gpu() else { return };
    let scene = dense_scene(400);
    if gpu.context().is_software() {
        let bvh = scene.build_bvh(&BuildParams::fast()).unwrap();
        let err = gpu
            .render_frame(&scene, &bvh, &settings(None, 1, 3), &|_| {})
            .map(|f| f.rays)
            .expect_err("a frame past llvmpipe's loop limit must be refused");
        assert!(err.to_string().contains("loop budget"), "{err}");
    } else {
        // `compare` asserts that masks, depths, normals and the shaded image agree.
        compare(gpu, "dense-400 on hardware", &scene, 1, 3);
    }
}

#[test]
fn backends_agree_on_the_demos_with_supersampling() {
    let Some(gpu) = gpu() else { return };
    let scene = Demo::Paper1k.scene(1.0, W as f32 / H as f32);
    compare(gpu, "paper-1k", &scene, 4, 3);
}

#[test]
fn backends_agree_with_refraction_and_inside_cameras() {
    let Some(gpu) = gpu() else { return };
    let mut glass = random_scene(7, Kernel::Wyvill, 40, 0.0);
    glass.material.transparency = 0.7;
    glass.material.ior = 1.45;
    compare(gpu, "refraction", &glass, 1, 5);

    // A camera inside one big ball sees its inner wall.
    let mut inside = Scene::around(
        vec![
            Ball::new(Vec3::ZERO, 10.0, 1.0),
            Ball::new(Vec3::new(3.0, 1.0, 0.0), 4.0, 1.0),
        ],
        Kernel::Povray,
        0.5,
        W as f32 / H as f32,
    );
    inside.camera.position = Vec3::new(0.5, 0.3, 0.2);
    inside.camera.look_at = Vec3::new(3.0, 0.0, -4.0);
    compare(gpu, "camera inside", &inside, 1, 3);

    let empty = Scene::around(Vec::new(), Kernel::Povray, 0.5, W as f32 / H as f32);
    compare(gpu, "empty", &empty, 1, 3);
}

#[test]
fn gpu_motion_matches_the_cpu_closed_form() {
    let Some(gpu) = gpu() else { return };
    let swirl = Demo::Paper3k.swirl();
    let animator = GpuAnimator::new(gpu.context(), &swirl).unwrap();
    for time in [0.0f32, 1.25, 7.5] {
        let on_gpu = animator.animate(gpu.context(), time).unwrap();
        let on_cpu = animate_swirl(&swirl, time);
        assert_eq!(on_gpu.len(), on_cpu.len());
        let worst = on_gpu
            .iter()
            .zip(&on_cpu)
            .map(|(g, c)| {
                assert_eq!(
                    (g.support_radius, g.strength, g.color),
                    (c.support_radius, c.strength, c.color)
                );
                (g.center() - c.center()).length()
            })
            .fold(0.0f32, f32::max);
        println!("motion at t = {time}: largest center difference {worst:e}");
        assert!(worst < 2e-3, "GPU motion differs by {worst} at t = {time}");
    }
}

#[test]
fn pipelined_animation_renders_the_same_frames_as_sequential_and_cpu() {
    let Some(gpu) = gpu() else { return };
    let mut job = RenderJob::of_demo(
        Demo::Paper1k,
        vec![0, 5, 10, 11],
        24.0,
        settings(Some(Aov::Depth), 1, 0),
        BuildParams::fast(),
    );
    let mut collect = |backend: &dyn Backend, pipelined: bool| {
        job.pipeline = pipelined;
        let mut frames = Vec::new();
        let report = backend
            .render_frames(
                &job,
                &mut FnSink(|n, f| {
                    frames.push((n, f));
                    Ok(())
                }),
            )
            .unwrap();
        println!("{}", report.summary());
        assert_eq!(report.rendered, vec![0, 5, 10, 11]);
        assert_eq!(report.pipelined, pipelined);
        frames
    };
    let pipelined = collect(gpu, true);
    let sequential = collect(gpu, false);
    let on_cpu = collect(&CpuBackend, false);
    let depth = |f: &Frame| match &f.image {
        FrameImage::Depth(d) => d.clone(),
        _ => panic!("depth"),
    };
    for ((a, b), c) in pipelined.iter().zip(&sequential).zip(&on_cpu) {
        assert_eq!(a.0, b.0);
        assert_eq!(a.0, c.0);
        assert_eq!(
            depth(&a.1),
            depth(&b.1),
            "frame {}: pipelining changed the image",
            a.0
        );
        let (da, dc) = (depth(&a.1), depth(&c.1));
        let misses = da
            .iter()
            .zip(&dc)
            .filter(|(x, y)| x.is_finite() != y.is_finite())
            .count();
        assert!(
            misses as f64 <= 0.001 * da.len() as f64,
            "frame {}: {misses} mask pixels differ from the CPU",
            a.0
        );
    }
    // Consecutive frames move.
    assert_ne!(depth(&pipelined[0].1), depth(&pipelined[1].1));
}

#[test]
fn a_sweep_list_overflow_is_reported() {
    let Some(gpu) = gpu() else { return };
    // A hand-made caterpillar tree 80 levels deep (the builder never makes one deeper than 64):
    // interior node i has the next interior node as its left (near) child and a leaf as its
    // right one, and every box holds the ray at the same distance, so each level queues one
    // leaf there: more than the sweep's node list holds at one point.
    let balls = vec![Ball::new(Vec3::ZERO, 1.0, 1.0)];
    let mut scene = Scene::around(balls.clone(), Kernel::Povray, 0.5, 1.0);
    scene.camera = Camera {
        position: Vec3::new(0.0, 0.0, 10.0),
        look_at: Vec3::ZERO,
        up: Vec3::Y,
        fov_y_degrees: 10.0,
    };
    let mut bvh = scene.build_bvh(&BuildParams::fast()).unwrap();
    let node = |first: u32, count: u32| BvhNode {
        bounds_min: [-1.0; 3],
        first,
        bounds_max: [1.0; 3],
        count,
    };
    let levels = 80u32;
    let mut nodes: Vec<BvhNode> = (0..levels).map(|i| node(levels + 1 + i, 0)).collect();
    nodes.extend((0..=levels).map(|_| node(0, 1)));
    bvh.nodes = nodes;
    let err = gpu
        .render_frame(&scene, &bvh, &RenderSettings::new(8, 8), &|_| {})
        .map(|f| f.rays)
        .expect_err("an overflow must not pass silently");
    assert!(err.to_string().contains("sweep lists"), "{err}");
}

#[test]
fn buffers_over_the_devices_limits_are_refused_with_the_limit() {
    let Some(gpu) = gpu() else { return };
    let scene = Demo::Paper1k.scene(0.0, 1.0);
    let bvh = scene.build_bvh(&BuildParams::fast()).unwrap();
    // A 32768² image needs 16 GiB of output words: more than any device binds.
    let err = gpu
        .render_frame(&scene, &bvh, &RenderSettings::new(32768, 32768), &|_| {})
        .map(|f| f.rays)
        .expect_err("an image beyond the binding limit must be refused");
    assert!(matches!(err, metaray::Error::DeviceLimit { .. }), "{err}");
    let message = err.to_string();
    assert!(
        message.contains("image") && message.contains("binds at most"),
        "{message}"
    );
    // The backend stays usable after the refusal.
    render(gpu, &scene, &bvh, settings(Some(Aov::Mask), 1, 0));
}

/// What lights a path-traced parity scene besides its point light.
#[derive(Clone, Copy, Debug, PartialEq)]
enum PathLighting {
    /// A sky gradient and a sphere light.
    SphereLight,
    /// An environment map with a small, bright sun, and no sphere light.
    MapWithSun,
    /// A sphere light alone under a dim constant sky: most of what reaches the camera came
    /// from the sphere light.
    SphereLightAlone,
    /// Five sphere lights of different powers (one black) and a point light under the sky: one
    /// is drawn per vertex by its power, by the same numbers on both backends.
    ManySphereLights,
}

/// One path-traced parity scene: twelve balls of one material over a floor with a mirror lobe.
#[derive(Clone, Copy, Debug)]
struct PathCase {
    kind: metaray::scene::MaterialKind,
    roughness: f32,
    /// A thin lens, the clamp and a glossy floor.
    extras: bool,
    lighting: PathLighting,
    spp: u32,
}

/// The mean of a path-traced image on both backends, and the worst 12×12 tile, against the
/// tiles' own sampling noise: returns the means' relative difference and the worst tile in
/// noise units.
fn path_parity(gpu: &GpuBackend, case: PathCase) -> (f32, f32) {
    path_parity_of(gpu, &path_scene(case), case)
}

/// [`path_parity`] of `scene` (a case's scene, changed) at the case's samples.
fn path_parity_of(gpu: &GpuBackend, scene: &Scene, case: PathCase) -> (f32, f32) {
    let scene = scene.clone();
    let bvh = scene.build_bvh(&BuildParams::fast()).unwrap();
    let pixels = |frame: Frame| match frame.image {
        FrameImage::Shaded(p) => p,
        _ => panic!("a shaded frame"),
    };
    let cpu = pixels(render(
        &CpuBackend,
        &scene,
        &bvh,
        settings(None, case.spp, 8),
    ));
    let device = pixels(render_gpu(gpu, &scene, &bvh, settings(None, case.spp, 8)));
    let (a, b, off, worst) = compare_in_noise(&cpu, &device);
    println!(
        "path {case:?}: image means {a} (CPU) and {b} (GPU), {:.2} % apart; worst tile {worst:.2} noise units; {} loop iterations per invocation at most",
        off * 100.0,
        gpu.max_loop_iterations()
    );
    (off, worst)
}

/// The scene of a path-traced parity case.
fn path_scene(case: PathCase) -> Scene {
    use metaray::scene::{Background, SphereLight};
    let mut rng = SplitMix64(21);
    let balls = random_balls(&mut rng, 12, 6.0, 1.5, 2.5, 0.0);
    let mut scene = scene_of(balls, Kernel::Povray);
    scene.integrator = metaray::integrator::path::INTEGRATOR.seeded(3);
    scene.material.kind = case.kind;
    scene.material.roughness = case.roughness;
    scene.material.ior = case.kind.default_ior();
    if case.extras {
        scene.lens = metaray::camera::Lens {
            aperture: 0.4,
            focus_distance: None,
        };
        scene.indirect_clamp = Some(3.0);
    }
    scene.material.absorption = Vec3::new(0.3, 0.1, 0.05);
    scene.background = Background::Sky {
        horizon: Vec3::new(0.6, 0.65, 0.7),
        zenith: Vec3::new(0.2, 0.3, 0.6),
    };
    if case.lighting == PathLighting::SphereLightAlone {
        scene.background = Background::Constant(Vec3::splat(0.05));
    }
    let map = case.lighting == PathLighting::MapWithSun;
    if map {
        let (width, height) = (48, 24);
        let texels = (0..width * height)
            .map(|k| {
                let (i, j) = (k % width, k / width);
                if (30..32).contains(&i) && (7..9).contains(&j) {
                    Vec3::new(300.0, 280.0, 250.0)
                } else {
                    Vec3::new(0.3, 0.4, 0.6) * (1.0 - j as f32 / height as f32)
                }
            })
            .collect();
        let sky = metaray::light::environment::EnvironmentMap::new(
            width,
            height,
            texels,
            "sky.exr".as_ref(),
        );
        scene.background = Background::Map(std::sync::Arc::new(sky.unwrap()));
    }
    let bounds = support_bounds(&scene.balls);
    // Close enough that the balls fill most of the picture.
    scene.camera.position = bounds.center() + Vec3::new(5.0, 3.5, 8.0);
    scene.lights.truncate(match case.lighting {
        PathLighting::SphereLightAlone => 0,
        _ => 1,
    });
    scene.sphere_lights = if map {
        Vec::new()
    } else if matches!(case.lighting, PathLighting::ManySphereLights) {
        (0..5)
            .map(|k| SphereLight {
                center: bounds.center() + Vec3::new(-8.0 + 4.0 * k as f32, 10.0, 3.0 - k as f32),
                radius: [1.0, 0.5, 1.5, 0.8, 1.2][k],
                radiance: [
                    Vec3::new(6.0, 5.5, 5.0),
                    Vec3::new(30.0, 8.0, 2.0),
                    Vec3::ZERO,
                    Vec3::new(2.0, 6.0, 12.0),
                    Vec3::splat(3.0),
                ][k],
            })
            .collect()
    } else {
        vec![SphereLight {
            center: bounds.center() + Vec3::new(-6.0, 12.0, 4.0),
            radius: 2.0,
            radiance: Vec3::new(6.0, 5.5, 5.0),
        }]
    };
    if let Some(ground) = scene.ground.as_mut() {
        ground.mirror = 0.2;
        ground.mirror_roughness = if case.extras { 0.4 } else { 0.0 };
    }
    scene
}

/// Two images of one estimator from different samples: their means, the means' relative
/// difference, and the worst 12×12 tile's difference in units of the tiles' own sampling noise.
fn compare_in_noise(cpu: &[Vec3], device: &[Vec3]) -> (Vec3, Vec3, f32, f32) {
    let mean = |p: &[Vec3]| p.iter().copied().sum::<Vec3>() / p.len() as f32;
    let (a, b) = (mean(cpu), mean(device));
    let off = ((a - b) / a).abs().max_element();
    // Tiles: their difference against the spread of the pixels inside them (the noise of a
    // tile's mean is the pixels' standard deviation over √n, twice over for two images).
    let tile = 12usize;
    let mut worst = 0.0f32;
    for ty in (0..H as usize).step_by(tile) {
        for tx in (0..W as usize).step_by(tile) {
            let at = |y: usize, x: usize| y * W as usize + x;
            let members: Vec<usize> = (ty..ty + tile)
                .flat_map(|y| (tx..tx + tile).map(move |x| at(y, x)))
                .collect();
            let luminance = |p: Vec3| p.dot(Vec3::new(0.2126, 0.7152, 0.0722));
            let tile_mean = |image: &[Vec3]| {
                members.iter().map(|&k| luminance(image[k])).sum::<f32>() / members.len() as f32
            };
            let spread = {
                let m = tile_mean(cpu);
                let var = members
                    .iter()
                    .map(|&k| (luminance(cpu[k]) - m).powi(2))
                    .sum::<f32>()
                    / members.len() as f32;
                var.sqrt()
            };
            let noise = (2.0f32).sqrt() * spread / (members.len() as f32).sqrt()
                + 0.01 * tile_mean(cpu)
                + 1e-4;
            worst = worst.max((tile_mean(cpu) - tile_mean(device)).abs() / noise);
        }
    }
    (a, b, off, worst)
}

/// The bars every path-traced parity scene must pass: the means within 2 %, no tile more than
/// four noise units apart. `None` when it passes, else what failed.
fn path_parity_failure(gpu: &GpuBackend, case: PathCase) -> Option<String> {
    let (off, worst) = path_parity(gpu, case);
    if off >= 0.02 {
        return Some(format!(
            "{case:?}: the means differ by {:.2} %",
            off * 100.0
        ));
    }
    if worst >= 4.0 {
        return Some(format!(
            "{case:?}: a tile differs by {worst:.2} noise units"
        ));
    }
    None
}

/// Runs every case and fails with all that failed.
fn assert_path_parity(gpu: &GpuBackend, cases: &[PathCase]) {
    let failures: Vec<String> = cases
        .iter()
        .filter_map(|&case| path_parity_failure(gpu, case))
        .collect();
    assert!(failures.is_empty(), "{failures:#?}");
}

/// The path integrator on both backends: different samples (Sobol points on the CPU, PCG
/// hashes on the device), the same estimator, so the same picture within the noise: a few
/// balls over a floor with a mirror lobe, under a sky, a point light and a sphere light, in
/// each material (diffuse, smooth and rough glass absorbing inside, rough plastic and metal),
/// one with a thin lens, the clamp and a glossy floor, and two under a map with a sun.
#[test]
fn backends_agree_in_mean_on_path_traced_scenes() {
    use metaray::scene::MaterialKind;
    let Some(gpu) = gpu() else { return };
    let cases = [
        (MaterialKind::Diffuse, 0.0, false, PathLighting::SphereLight),
        (MaterialKind::Glass, 0.0, false, PathLighting::SphereLight),
        (MaterialKind::Plastic, 0.3, false, PathLighting::SphereLight),
        (MaterialKind::Metal, 0.25, false, PathLighting::SphereLight),
        (MaterialKind::Glass, 0.2, true, PathLighting::SphereLight),
        (MaterialKind::Diffuse, 0.0, false, PathLighting::MapWithSun),
        (MaterialKind::Plastic, 0.2, false, PathLighting::MapWithSun),
        (
            MaterialKind::Diffuse,
            0.0,
            false,
            PathLighting::ManySphereLights,
        ),
        (
            MaterialKind::Plastic,
            0.3,
            false,
            PathLighting::ManySphereLights,
        ),
    ]
    .map(|(kind, roughness, extras, lighting)| PathCase {
        kind,
        roughness,
        extras,
        lighting,
        spp: 64,
    });
    assert_path_parity(gpu, &cases);
}

/// Rough glass, whose light samples leave through the far side of the surface: a BSDF sample
/// that then meets the same light must be weighed against them (multiple importance sampling),
/// or light through the glass is counted twice. Under a sphere light alone and under a map with
/// a small sun, at two roughnesses.
#[test]
fn backends_agree_in_mean_through_rough_glass() {
    use metaray::scene::MaterialKind;
    let Some(gpu) = gpu() else { return };
    let mut cases = Vec::new();
    for lighting in [PathLighting::SphereLightAlone, PathLighting::MapWithSun] {
        for roughness in [0.5, 0.7] {
            cases.push(PathCase {
                kind: MaterialKind::Glass,
                roughness,
                extras: false,
                lighting,
                spp: 64,
            });
        }
    }
    assert_path_parity(gpu, &cases);
}

/// The denoiser's guides on both backends, through smooth and rough glass under a map with a
/// sun and under a sphere light: the albedo and normal a denoised frame keeps agree in mean and
/// per tile within their noise (the GPU then denoises on OIDN's CPU device, as the CPU does).
#[test]
fn backends_agree_on_the_denoisers_guides() {
    use metaray::scene::MaterialKind;
    let Some(gpu) = gpu() else { return };
    if let Err(e) = metaray::denoise::check_available() {
        assert!(
            std::env::var_os("METARAY_REQUIRE_OIDN").is_none(),
            "METARAY_REQUIRE_OIDN is set, but: {e}"
        );
        eprintln!("skipped: {e}");
        return;
    }
    let mut failures = Vec::new();
    for (roughness, lighting) in [
        (0.0, PathLighting::MapWithSun),
        (0.3, PathLighting::SphereLight),
    ] {
        let case = PathCase {
            kind: MaterialKind::Glass,
            roughness,
            extras: false,
            lighting,
            spp: 32,
        };
        let scene = path_scene(case);
        let bvh = scene.build_bvh(&BuildParams::fast()).unwrap();
        let denoised = RenderSettings {
            denoise: true,
            guides: false,
            ..settings(None, case.spp, 8)
        };
        let cpu = render(&CpuBackend, &scene, &bvh, denoised);
        let device = render_gpu(gpu, &scene, &bvh, denoised);
        let (cpu, device) = (cpu.noisy.unwrap(), device.noisy.unwrap());
        // Normals shifted into [0, 2], so that the means' relative difference has no zero below.
        let shifted = |n: &[Vec3]| n.iter().map(|v| *v + Vec3::ONE).collect::<Vec<_>>();
        for (name, a, b) in [
            ("albedo", cpu.albedo.clone(), device.albedo.clone()),
            ("normal", shifted(&cpu.normal), shifted(&device.normal)),
        ] {
            let (ma, mb, off, worst) = compare_in_noise(&a, &b);
            println!(
                "guides {name}, glass of roughness {roughness} under {lighting:?}: means {ma} (CPU) \
                 and {mb} (GPU), {:.2} % apart; worst tile {worst:.2} noise units",
                off * 100.0
            );
            if off >= 0.02 || worst >= 4.0 {
                failures.push(format!("{name} {roughness} {lighting:?}: {off} {worst}"));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// A sphere light too small or too far for its density's square in f32 gives the GPU no NaN
/// pixels either, and the mean of the CPU's picture (the twin's MIS weights from the densities'
/// ratio).
#[test]
fn tiny_and_far_sphere_lights_give_no_nan_on_the_gpu() {
    use metaray::scene::{Background, SphereLight};
    let Some(gpu) = gpu() else { return };
    let mut rng = SplitMix64(21);
    let mut scene = scene_of(
        random_balls(&mut rng, 12, 6.0, 1.5, 2.5, 0.0),
        Kernel::Povray,
    );
    scene.integrator = metaray::integrator::path::INTEGRATOR.seeded(3);
    scene.background = Background::Constant(Vec3::splat(0.05));
    let bvh = scene.build_bvh(&BuildParams::fast()).unwrap();
    let top = scene.camera.look_at + Vec3::new(0.0, 12.0, 0.0);
    for (center, radius, radiance) in [(top, 1e-9f32, 1e16f32), (top * 1e9, 1e9, 1.0)] {
        scene.sphere_lights = vec![SphereLight {
            center,
            radius,
            radiance: Vec3::splat(radiance),
        }];
        let mean = |frame: &Frame| match &frame.image {
            FrameImage::Shaded(p) => {
                let bad = p.iter().filter(|c| !c.is_finite()).count();
                assert_eq!(bad, 0, "radius {radius}: {bad} pixels not finite");
                p.iter().map(|c| c.x).sum::<f32>() / p.len() as f32
            }
            _ => panic!("a shaded frame"),
        };
        let cpu = mean(&render(&CpuBackend, &scene, &bvh, settings(None, 4, 3)));
        let on_gpu = mean(&render_gpu(gpu, &scene, &bvh, settings(None, 4, 3)));
        assert!(
            (cpu - on_gpu).abs() <= 0.05 * cpu,
            "radius {radius}: GPU mean {on_gpu}, CPU {cpu}"
        );
    }
}

/// Each ball's displacement over the shutter: up to `most` along a random direction.
fn displacements(seed: u64, count: usize, most: f32) -> Vec<Vec3> {
    let mut rng = SplitMix64(seed);
    (0..count)
        .map(|_| {
            Vec3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            ) * most
        })
        .collect()
}

/// Motion blur on both backends: the moving tree's boxes at each sample's time, the balls
/// moved there, the same stratified times (the WGSL `sample_time` and `permuted` twins), and
/// shadow and mirror rays at their sample's time. Whitted's samples are the same numbers on
/// both, so the blurred pictures match as the still ones do, spheres and ellipsoids; the first
/// hits (at the shutter's centre) too.
#[test]
fn backends_agree_on_motion_blur() {
    let Some(gpu) = gpu() else { return };
    let mut spheres = random_scene(61, Kernel::Wyvill, 60, 0.15);
    spheres.motion = displacements(62, spheres.balls.len(), 3.0);
    compare(gpu, "moving spheres", &spheres, 4, 3);
    let mut rng = SplitMix64(63);
    let set = random_ellipsoids(&mut rng, 50, 10.0, 1.0, 2.5, 0.1);
    let mut ellipsoids = scene_of(set.balls, Kernel::Povray);
    ellipsoids.shapes = set.shapes;
    ellipsoids.motion = displacements(64, ellipsoids.balls.len(), 3.0);
    compare(gpu, "moving ellipsoids", &ellipsoids, 4, 3);
    // A camera turning and travelling over the shutter, around moving balls.
    let mut camera = spheres.clone();
    let (c, shift) = (spheres.camera, Vec3::new(2.0, -1.0, 1.5));
    camera.camera_shutter = Some([
        Camera {
            position: c.position - shift,
            fov_y_degrees: c.fov_y_degrees - 3.0,
            ..c
        },
        Camera {
            position: c.position + shift,
            look_at: c.look_at + 0.3 * shift,
            fov_y_degrees: c.fov_y_degrees + 3.0,
            ..c
        },
    ]);
    compare(gpu, "moving camera", &camera, 4, 3);
}

/// The path integrator's blurred glass on both backends, within its noise.
#[test]
fn backends_agree_in_mean_on_blurred_path_traced_glass() {
    use metaray::scene::MaterialKind;
    let Some(gpu) = gpu() else { return };
    let case = PathCase {
        kind: MaterialKind::Glass,
        roughness: 0.0,
        extras: false,
        lighting: PathLighting::SphereLight,
        spp: 64,
    };
    let mut scene = path_scene(case);
    scene.motion = displacements(65, scene.balls.len(), 2.0);
    let (off, worst) = path_parity_of(gpu, &scene, case);
    assert!(off < 0.02 && worst < 4.0, "means {off}, worst tile {worst}");
}
