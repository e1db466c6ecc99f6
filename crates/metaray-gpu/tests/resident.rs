//! Frames whose BVH is built on the device and traced where it lies: the tree never returns to
//! the host, so these check the device's own tree state (`frame_state`) against the CPU's
//! reading of the same tree, and the pictures against the CPU backend on the CPU's tree. A demo
//! animation runs motion, build and trace on the device and must render the CPU's frames.
//! Runs on llvmpipe in CI; skipped without an adapter unless METARAY_REQUIRE_GPU is set.

use glam::Vec3;
use metaray::backend::Backend;
use metaray::backend::FnSink;
use metaray::bvh::BuildParams;
use metaray::frame::{Aov, Frame, FrameImage, RenderSettings};
use metaray::image::linear_to_srgb8;
use metaray::job::RenderJob;
use metaray::kernel::Kernel;
use metaray::model::Ball;
use metaray::random::SplitMix64;
use metaray::render::CpuBackend;
use metaray::scene::{Demo, Scene};
use metaray::testing::check::random_balls;
use metaray_gpu::layout::TreeState;
use metaray_gpu::{AdapterChoice, GpuBackend};
use std::sync::atomic::AtomicBool;
use std::sync::{Mutex, MutexGuard};

/// One backend building on its device for every test here (opening one compiles the shaders),
/// used by one test at a time.
fn device() -> Option<MutexGuard<'static, GpuBackend>> {
    static GPU: std::sync::OnceLock<Option<Mutex<GpuBackend>>> = std::sync::OnceLock::new();
    GPU.get_or_init(|| match GpuBackend::new(AdapterChoice::Any) {
        Ok(backend) => Some(Mutex::new(backend.building_on_device(true))),
        Err(e) if std::env::var_os("METARAY_REQUIRE_GPU").is_none() => {
            eprintln!("skipped: {e}");
            None
        }
        Err(e) => panic!("METARAY_REQUIRE_GPU is set but {e}"),
    })
    .as_ref()
    .map(|m| m.lock().unwrap_or_else(|p| p.into_inner()))
}

const W: u32 = 96;
const H: u32 = 72;

fn settings(aov: Option<Aov>, max_depth: u32) -> RenderSettings {
    RenderSettings {
        width: W,
        height: H,
        spp: 1,
        max_depth,
        aov,
        denoise: false,
        guides: false,
    }
}

fn mask(frame: &Frame) -> Vec<u8> {
    match &frame.image {
        FrameImage::Mask(m) => m.clone(),
        FrameImage::Depth(d) => d.iter().map(|t| t.is_finite() as u8 * 255).collect(),
        _ => panic!("a mask or depth frame"),
    }
}

/// Mean absolute difference of two shaded frames in 8-bit sRGB.
fn shaded_difference(a: &Frame, b: &Frame) -> f64 {
    let (FrameImage::Shaded(a), FrameImage::Shaded(b)) = (&a.image, &b.image) else {
        panic!("shaded frames")
    };
    let to8 = |c: &Vec3| [c.x, c.y, c.z].map(linear_to_srgb8);
    let total: u64 = a
        .iter()
        .zip(b)
        .map(|(a, b)| {
            let (a, b) = (to8(a), to8(b));
            (0..3)
                .map(|i| (a[i] as i32 - b[i] as i32).unsigned_abs() as u64)
                .sum::<u64>()
        })
        .sum();
    total as f64 / (3 * a.len()) as f64
}

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() <= 1e-5 * a.abs().max(b.abs())
}

/// The device-resident frame of `scene` against the CPU's, and the device's tree state against
/// the host's reading of the same (downloaded) device tree; the shaded frame too, with
/// `shaded_depth` bounces, where llvmpipe's loop budget allows it.
fn check_resident(gpu: &GpuBackend, name: &str, scene: &Scene, shaded_depth: Option<u32>) {
    let started = std::time::Instant::now();
    let params = BuildParams::fast();
    let cancel = AtomicBool::new(false);
    let resident = |settings: RenderSettings| {
        gpu.build_and_render(scene, &params, &settings, &|_| {}, &cancel)
            .unwrap_or_else(|e| panic!("{name}: {e}"))
    };
    let cpu_bvh = scene.build_bvh(&params).unwrap();
    let on_cpu = |settings: RenderSettings| {
        CpuBackend
            .render_frame(scene, &cpu_bvh, &settings, &|_| {})
            .unwrap()
    };

    let (frame, stats) = resident(settings(Some(Aov::Mask), 0));
    let state = gpu.last_tree_state();
    let downloaded = gpu.build_bvh(scene, &params).unwrap();
    let expected = TreeState::of(scene, &downloaded);
    assert!(stats.on_device, "{name}: built on the device");
    assert_eq!(stats.balls, scene.balls.len(), "{name}");
    assert_eq!(
        (state.node_count, state.depth),
        (expected.node_count, expected.depth),
        "{name}: the device's tree size and depth"
    );
    assert_eq!(
        (stats.nodes, stats.depth),
        (downloaded.stats.nodes, downloaded.stats.depth)
    );
    assert!(
        close(state.epsilon, expected.epsilon) && close(state.tolerance, expected.tolerance),
        "{name}: device state {state:?}, host {expected:?}"
    );
    assert_eq!(
        state.camera_inside, expected.camera_inside,
        "{name}: camera inside"
    );

    let (device_mask, cpu_mask) = (mask(&frame), mask(&on_cpu(settings(Some(Aov::Mask), 0))));
    let differ = device_mask
        .iter()
        .zip(&cpu_mask)
        .filter(|(a, b)| a != b)
        .count();
    assert!(
        differ as f64 <= 0.001 * cpu_mask.len() as f64,
        "{name}: masks differ on {differ} pixels"
    );
    let mean = match shaded_depth {
        Some(depth) => {
            let (shaded, _) = resident(settings(None, depth));
            shaded_difference(&shaded, &on_cpu(settings(None, depth)))
        }
        None => 0.0,
    };
    println!(
        "{name}: masks differ on {differ} px, shaded mean |Δ| {mean:.4}/255, state {state:?}, {:.1} s",
        started.elapsed().as_secs_f64()
    );
    assert!(mean <= 1.0, "{name}: shaded images differ by {mean:.3}/255");
}

/// `count` random balls, as dense as 400 in a cube of 10 (llvmpipe's loop budget bounds how
/// much overlap a software adapter traces).
fn random_scene(seed: u64, kernel: Kernel, count: usize, negative: f32) -> Scene {
    let mut rng = SplitMix64(seed);
    let extent = 10.0 * (count as f32 / 400.0).cbrt().max(1.0);
    let balls = random_balls(&mut rng, count, extent, 1.0, 2.5, negative);
    let mut scene = Scene::around(balls, kernel, 0.5, W as f32 / H as f32);
    scene.camera.fov_y_degrees = 40.0;
    scene
}

#[test]
fn trees_built_on_the_device_are_traced_where_they_lie() {
    use metaray::testing::workload::{dense_fluid, molecule, FLUID_THRESHOLD, MOLECULE_THRESHOLD};
    let Some(gpu) = device() else { return };
    // Growing scenes reallocate the resident buffers; smaller ones reuse them.
    for (i, kernel) in Kernel::ALL.into_iter().enumerate() {
        let count = [40, 400, 250, 120][i];
        let scene = random_scene(70 + i as u64, kernel, count, 0.15);
        check_resident(
            &gpu,
            &format!("{} ({count} balls)", kernel.name()),
            &scene,
            Some(3),
        );
    }
    let large = random_scene(75, Kernel::Wendland, 2000, 0.15);
    check_resident(&gpu, "wendland (2000 balls)", &large, None);
    // Dense data (tests/parity.rs traces larger dense scenes on the CPU's tree).
    let fluid = Scene::around(
        dense_fluid(800, 5),
        Kernel::Povray,
        FLUID_THRESHOLD,
        4.0 / 3.0,
    );
    check_resident(&gpu, "dense fluid", &fluid, Some(3));
    let protein = Scene::around(
        molecule(600, 5),
        Kernel::Povray,
        MOLECULE_THRESHOLD,
        4.0 / 3.0,
    );
    check_resident(&gpu, "molecule", &protein, Some(3));

    // The device decides, as the CPU does, that this camera is inside the surface.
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
    check_resident(&gpu, "camera inside", &inside, Some(3));
    assert_eq!(gpu.last_tree_state().camera_inside, 1);

    let single = Scene::around(
        vec![Ball::new(Vec3::new(1.0, 2.0, 3.0), 2.0, 1.0)],
        Kernel::Wyvill,
        0.5,
        W as f32 / H as f32,
    );
    check_resident(&gpu, "one ball", &single, Some(3));
}

/// A demo animation's frames as `backend` renders them (depth or shaded).
fn animation(backend: &dyn Backend, job: &RenderJob) -> (Vec<(u32, Frame)>, String, bool) {
    let mut frames = Vec::new();
    let report = backend
        .render_frames(
            job,
            &mut FnSink(|n, f| {
                frames.push((n, f));
                Ok(())
            }),
        )
        .unwrap_or_else(|e| panic!("{}: {e}", backend.name()));
    assert_eq!(
        report.rendered,
        job.frames.iter().map(|f| f.number).collect::<Vec<_>>()
    );
    let on_device = report.last_bvh.as_ref().is_some_and(|b| b.on_device);
    (
        frames,
        report.summary(),
        report.device_resident && on_device,
    )
}

#[test]
fn demo_animations_run_motion_build_and_trace_on_the_device() {
    let Some(gpu) = device() else { return };
    let mut job = RenderJob::of_demo(
        Demo::Paper1k,
        vec![0, 5, 10, 11],
        24.0,
        settings(Some(Aov::Depth), 0),
        BuildParams::fast(),
    );
    job.pipeline = true;
    let (pipelined, summary, resident) = animation(&*gpu, &job);
    println!("{summary}");
    assert!(resident, "{summary}");
    job.pipeline = false;
    let (sequential, summary, resident) = animation(&*gpu, &job);
    println!("{summary}");
    assert!(resident, "{summary}");
    let (on_cpu, _, resident) = animation(&CpuBackend, &job);
    assert!(!resident);
    for ((a, b), c) in pipelined.iter().zip(&sequential).zip(&on_cpu) {
        assert_eq!((a.0, b.0), (c.0, c.0));
        assert_eq!(
            mask(&a.1),
            mask(&b.1),
            "frame {}: pipelining changed it",
            a.0
        );
        let differ = mask(&a.1)
            .iter()
            .zip(&mask(&c.1))
            .filter(|(x, y)| x != y)
            .count();
        assert!(
            differ as f64 <= 0.001 * (W * H) as f64,
            "frame {}: {differ} mask pixels differ from the CPU",
            a.0
        );
    }
    assert_ne!(mask(&pipelined[0].1), mask(&pipelined[1].1), "frames move");

    // Shaded, with the look's ball color, which the device applies to the motion's input.
    job.settings = settings(None, 3);
    job.pipeline = true;
    job.look.ball_color = Some([0.9, 0.2, 0.1]);
    job.frames.truncate(2);
    let (device_frames, _, _) = animation(&*gpu, &job);
    let (cpu_frames, _, _) = animation(&CpuBackend, &job);
    for (a, b) in device_frames.iter().zip(&cpu_frames) {
        let mean = shaded_difference(&a.1, &b.1);
        println!("frame {}: shaded mean |Δ| {mean:.4}/255", a.0);
        assert!(mean <= 1.0, "frame {}: {mean:.3}/255 from the CPU", a.0);
    }
}
