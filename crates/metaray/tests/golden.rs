//! Golden images of the CPU shading: small committed PNGs (tests/golden/), compared with a
//! tolerance, independent of the CPU–GPU comparison. A change to shading that moves pixels fails
//! here until the images are refreshed on purpose: `METARAY_REFRESH_GOLDEN=1 cargo test -p
//! metaray --test golden`, then look at the new images before committing them.

use glam::Vec3;
use metaray::backend::Backend;
use metaray::bvh::BuildParams;
use metaray::frame::{FrameImage, RenderSettings};
use metaray::image::{linear_to_srgb8, write_srgb_png};
use metaray::kernel::Kernel;
use metaray::model::Ball;
use metaray::render::CpuBackend;
use metaray::scene::{Background, Demo, Scene};
use metaray::testing::workload::Workload;
use std::path::PathBuf;

const W: u32 = 96;
const H: u32 = 72;

fn scenes() -> Vec<(&'static str, Scene, RenderSettings)> {
    let settings = |spp, max_depth| RenderSettings {
        spp,
        max_depth,
        ..RenderSettings::new(W, H)
    };
    let aspect = W as f32 / H as f32;
    let mut glass = Scene::around(
        vec![
            Ball::new(Vec3::ZERO, 2.0, 1.0).with_color([0.9, 0.9, 1.0]),
            Ball::new(Vec3::new(1.4, 0.3, 0.0), 1.6, 1.0).with_color([0.6, 0.8, 1.0]),
            Ball::new(Vec3::new(-0.8, 1.2, 0.5), 1.2, -0.4),
        ],
        Kernel::Wyvill,
        0.5,
        aspect,
    );
    glass.material.transparency = 0.7;
    glass.material.ior = 1.33;
    let mut mirror = Demo::Paper1k.scene(1.0, aspect);
    mirror.material.mirror = 0.6;
    mirror.background = Background::Constant(Vec3::new(0.2, 0.3, 0.5));
    vec![
        ("paper-1k", Demo::Paper1k.scene(0.0, aspect), settings(1, 3)),
        ("paper-1k-mirror-4spp", mirror, settings(4, 3)),
        ("glass-wyvill", glass, settings(1, 5)),
        (
            "fluid-4k",
            Workload::DenseFluid(4000).scene(aspect),
            settings(1, 3),
        ),
        (
            "molecule-3k",
            Workload::Molecule(3000).scene(aspect),
            settings(1, 2),
        ),
    ]
}

fn srgb(pixels: &[Vec3]) -> Vec<u8> {
    pixels
        .iter()
        .flat_map(|p| [p.x, p.y, p.z].map(linear_to_srgb8))
        .collect()
}

#[test]
fn shading_matches_the_golden_images() {
    let folder = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
    let refresh = std::env::var_os("METARAY_REFRESH_GOLDEN").is_some();
    for (name, scene, settings) in scenes() {
        let bvh = scene.build_bvh(&BuildParams::fast()).unwrap();
        let frame = CpuBackend
            .render_frame(&scene, &bvh, &settings, &|_| {})
            .unwrap();
        let FrameImage::Shaded(pixels) = &frame.image else {
            panic!("{name}: not a shaded frame");
        };
        let path = folder.join(format!("{name}.png"));
        if refresh {
            std::fs::create_dir_all(&folder).unwrap();
            write_srgb_png(&path, W, H, pixels).unwrap();
            println!("refreshed {}", path.display());
            continue;
        }
        let golden = image::open(&path)
            .unwrap_or_else(|e| {
                panic!(
                    "{}: {e}; create it with METARAY_REFRESH_GOLDEN=1",
                    path.display()
                )
            })
            .to_rgb8();
        assert_eq!(golden.dimensions(), (W, H), "{name}");
        let ours = srgb(pixels);
        let diffs: Vec<u32> = ours
            .iter()
            .zip(golden.as_raw())
            .map(|(&a, &b)| (a as i32 - b as i32).unsigned_abs())
            .collect();
        let mean = diffs.iter().sum::<u32>() as f64 / diffs.len() as f64;
        let off = diffs.iter().filter(|&&d| d > 8).count();
        println!("golden {name}: mean |Δ| {mean:.4}/255, {off} channels off by more than 8");
        // A grazing pixel may flip between surface and background after a harmless change of
        // summation order; a shading change moves many.
        assert!(
            mean <= 0.5 && off <= diffs.len() / 200,
            "{name}: mean |Δ| {mean:.3}/255, {off} channels off by more than 8 (see the file comment to refresh)"
        );
    }
}

/// The whitted integrator's bailout (`min_ray_weight`, POV-Ray's `adc_bailout`): on water it
/// skips many rays, and the image moves by no more than the weights it drops allow.
#[test]
fn the_ray_bailout_skips_rays_that_add_little() {
    let mut water = Workload::DenseFluid(4000).scene(W as f32 / H as f32);
    water.material.transparency = 0.85;
    water.material.ior = 1.33;
    let settings = RenderSettings {
        max_depth: 6,
        ..RenderSettings::new(W, H)
    };
    let bvh = water.build_bvh(&BuildParams::fast()).unwrap();
    let render = |min_ray_weight: f32| {
        let scene = Scene {
            min_ray_weight,
            ..water.clone()
        };
        let frame = CpuBackend
            .render_frame(&scene, &bvh, &settings, &|_| {})
            .unwrap();
        let FrameImage::Shaded(pixels) = &frame.image else {
            panic!("not a shaded frame");
        };
        (srgb(pixels), frame.rays)
    };
    let (every, every_rays) = render(0.0);
    let (pruned, pruned_rays) = render(metaray::scene::MIN_RAY_WEIGHT);
    assert!(
        (pruned_rays as f64) < 0.9 * every_rays as f64,
        "{pruned_rays} rays against {every_rays}"
    );
    let diffs: Vec<u32> = pruned
        .iter()
        .zip(&every)
        .map(|(&a, &b)| (a as i32 - b as i32).unsigned_abs())
        .collect();
    let mean = diffs.iter().sum::<u32>() as f64 / diffs.len() as f64;
    let most = diffs.iter().max().copied().unwrap_or(0);
    println!(
        "bailout: {pruned_rays} rays against {every_rays}, mean |Δ| {mean:.4}/255, most {most}"
    );
    assert!(
        mean <= 0.25 && most <= 8,
        "mean |Δ| {mean:.3}/255, most {most}"
    );
    // A bailout of one keeps little more than the camera rays and their shadow rays.
    let (_, camera_only) = render(1.0);
    assert!(
        camera_only < pruned_rays,
        "{camera_only} against {pruned_rays}"
    );
}
