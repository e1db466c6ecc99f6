//! Cross-check against POV-Ray 3.7, which traces the same `povray`-kernel blobs with an exact
//! quartic solver: masks and depths of seeded random scenes must agree.

use glam::Vec3;
use metaray::backend::Backend;
use metaray::bvh::BuildParams;
use metaray::camera::Camera;
use metaray::frame::{Aov, FrameImage, RenderSettings};
use metaray::kernel::Kernel;
use metaray::random::SplitMix64;
use metaray::render::CpuBackend;
use metaray::scene::{support_bounds, Scene};
use metaray::testing::check::random_balls;
use metaray::testing::povray::{povray_available, run_povray, scene_to_pov, PovMode};

const WIDTH: u32 = 200;
const HEIGHT: u32 = 150;

fn pov_gray(dir: &std::path::Path, name: &str) -> Vec<u16> {
    image::open(dir.join(name))
        .expect("POV-Ray output")
        .to_luma16()
        .into_raw()
}

#[test]
fn masks_and_depths_match_povray() {
    assert!(
        povray_available(),
        "POV-Ray is not installed: run scripts/test.sh (it installs the Debian package povray)"
    );
    let dir = tempfile::tempdir().unwrap();
    for seed in 0..4u64 {
        let mut rng = SplitMix64(1000 + seed);
        // Scale ≥ 1: POV-Ray's blob ignores hits within 0.01 of a ray's origin.
        let mut balls = random_balls(&mut rng, 40 + 20 * seed as usize, 10.0, 1.5, 3.0, 0.08);
        if seed == 3 {
            // A lone ball: the exact sphere of radius R·√(1 − √T′) with T′ = T/s.
            balls = vec![metaray::model::Ball::new(Vec3::splat(5.0), 6.0, 1.0)];
        }
        let mut scene = Scene::around(
            balls,
            Kernel::Povray,
            0.5 + 0.1 * seed as f32,
            WIDTH as f32 / HEIGHT as f32,
        );
        // An oblique camera with a tilted up vector checks handedness and orientation too.
        let bounds = support_bounds(&scene.balls);
        scene.camera = Camera {
            position: bounds.center() + Vec3::new(14.0, 9.0 - 6.0 * seed as f32, 22.0),
            look_at: bounds.center(),
            up: Vec3::new(0.2 * seed as f32, 1.0, 0.0),
            fov_y_degrees: 45.0,
        };
        let bvh = scene.build_bvh(&BuildParams::fast()).unwrap();
        let settings = |aov| RenderSettings {
            width: WIDTH,
            height: HEIGHT,
            spp: 1,
            max_depth: 0,
            aov: Some(aov),
            denoise: false,
            guides: false,
        };
        let ours_mask = match CpuBackend
            .render_frame(&scene, &bvh, &settings(Aov::Mask), &|_| {})
            .unwrap()
            .image
        {
            FrameImage::Mask(m) => m,
            _ => unreachable!(),
        };
        let ours_depth = match CpuBackend
            .render_frame(&scene, &bvh, &settings(Aov::Depth), &|_| {})
            .unwrap()
            .image
        {
            FrameImage::Depth(d) => d,
            _ => unreachable!(),
        };
        let pov = scene_to_pov(&scene, &settings(Aov::Mask), PovMode::Mask).unwrap();
        run_povray(dir.path(), &pov, "mask.png", &settings(Aov::Mask), true, 2).unwrap();
        let max_distance = (scene.camera.position - bounds.center()).length() + bounds.diagonal();
        let pov = scene_to_pov(
            &scene,
            &settings(Aov::Depth),
            PovMode::Depth { max_distance },
        )
        .unwrap();
        run_povray(
            dir.path(),
            &pov,
            "depth.png",
            &settings(Aov::Depth),
            true,
            2,
        )
        .unwrap();
        let their_mask: Vec<bool> = pov_gray(dir.path(), "mask.png")
            .iter()
            .map(|&v| v > 32768)
            .collect();
        let their_depth: Vec<f32> = pov_gray(dir.path(), "depth.png")
            .iter()
            .map(|&v| v as f32 / 65535.0 * max_distance)
            .collect();

        let (mut both, mut either) = (0usize, 0usize);
        let (mut compared, mut close) = (0usize, 0usize);
        let tolerance = 0.002 * bounds.diagonal();
        for i in 0..ours_mask.len() {
            let (a, b) = (ours_mask[i] == 255, their_mask[i]);
            both += (a && b) as usize;
            either += (a || b) as usize;
            if a && b {
                compared += 1;
                close += ((ours_depth[i] - their_depth[i]).abs() <= tolerance) as usize;
            }
        }
        let iou = both as f64 / either.max(1) as f64;
        let close_fraction = close as f64 / compared.max(1) as f64;
        println!(
            "seed {seed}: {either} pixels covered, IoU {iou:.5}, depth within 0.2 % on {:.3} %",
            100.0 * close_fraction
        );
        assert!(
            either > 500,
            "seed {seed}: the blobs cover only {either} pixels; the test would prove little"
        );
        assert!(iou >= 0.995, "seed {seed}: mask IoU {iou:.5} < 0.995");
        assert!(
            close_fraction >= 0.99,
            "seed {seed}: depth agrees on only {:.3} % of pixels",
            100.0 * close_fraction
        );
    }
}

/// Random rotated ellipsoids (rotations that are not symmetric, scales 0.3 to 2): POV-Ray's blob
/// components with the same `matrix` give the same mask.
#[test]
fn rotated_ellipsoids_match_povray() {
    assert!(povray_available(), "POV-Ray is not installed");
    let dir = tempfile::tempdir().unwrap();
    for seed in 0..3u64 {
        let mut rng = SplitMix64(2000 + seed);
        let set = metaray::testing::check::random_ellipsoids(
            &mut rng,
            30 + 15 * seed as usize,
            10.0,
            1.5,
            3.0,
            0.08,
        );
        let mut scene = Scene::around(
            set.balls,
            Kernel::Povray,
            0.5 + 0.1 * seed as f32,
            WIDTH as f32 / HEIGHT as f32,
        );
        scene.shapes = set.shapes;
        let bounds = support_bounds(&scene.balls);
        scene.camera = Camera {
            position: bounds.center() + Vec3::new(16.0, 10.0 - 5.0 * seed as f32, 24.0),
            look_at: bounds.center(),
            up: Vec3::new(0.15 * seed as f32, 1.0, 0.0),
            fov_y_degrees: 45.0,
        };
        let bvh = scene.build_bvh(&BuildParams::fast()).unwrap();
        let settings = RenderSettings {
            width: WIDTH,
            height: HEIGHT,
            spp: 1,
            max_depth: 0,
            aov: Some(Aov::Mask),
            denoise: false,
            guides: false,
        };
        let ours = match CpuBackend
            .render_frame(&scene, &bvh, &settings, &|_| {})
            .unwrap()
            .image
        {
            FrameImage::Mask(m) => m,
            _ => unreachable!(),
        };
        let pov = scene_to_pov(&scene, &settings, PovMode::Mask).unwrap();
        assert!(pov.contains("matrix <"), "the export carries the maps");
        run_povray(dir.path(), &pov, "mask.png", &settings, true, 2).unwrap();
        let theirs: Vec<bool> = pov_gray(dir.path(), "mask.png")
            .iter()
            .map(|&v| v > 32768)
            .collect();
        let (mut both, mut either) = (0usize, 0usize);
        for (a, &b) in ours.iter().map(|&m| m == 255).zip(&theirs) {
            both += (a && b) as usize;
            either += (a || b) as usize;
        }
        let iou = both as f64 / either.max(1) as f64;
        println!("ellipsoids, seed {seed}: {either} pixels covered, IoU {iou:.5}");
        assert!(either > 500, "seed {seed}: only {either} pixels covered");
        assert!(iou >= 0.999, "seed {seed}: mask IoU {iou:.5} < 0.999");
    }
}
