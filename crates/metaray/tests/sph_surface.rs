//! The SPH surface is splashsurf's: under `particle_radius` each particle weighs by its volume
//! m/ρ, so the traced surface is splashsurf's level set, thin sheets and droplets included.
//! The reference is the mask of splashsurf's own mesh (`scripts/splashsurf_reference.py`, whose
//! camera and reconstruction parameters these tests repeat).

use glam::Vec3;
use metaray::frame::{Frame, FrameImage};
use metaray::job::{Overrides, RenderJob};
use metaray::kernel::Kernel;
use metaray::testing::first_frame;
use std::path::Path;

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/data");

/// The job of `file` under splashsurf's units (r 0.025, smoothing length 2, threshold 0.6),
/// through the reference script's camera, as a 320×240 mask sampled at pixel centres.
fn mask_job(file: &Path, weights: &str) -> RenderJob {
    let given = Overrides {
        particles: Some(file.to_path_buf()),
        particle_radius: Some(0.025),
        smoothing_length: Some(2.0),
        surface_threshold: Some(0.6),
        sph_weights: Some(weights.into()),
        camera_pos: Some([0.0, 2.6, 3.4]),
        look_at: Some([0.0, 0.0, 0.0]),
        fov: Some(45.0),
        width: Some(320),
        height: Some(240),
        aov: Some("mask".into()),
        ..Overrides::default()
    };
    RenderJob::resolve(None, &given).unwrap()
}

fn mask_of(frame: &Frame) -> Vec<bool> {
    match &frame.image {
        FrameImage::Mask(m) => m.iter().map(|&v| v > 127).collect(),
        _ => panic!("a mask frame"),
    }
}

fn iou(a: &[bool], b: &[bool]) -> f64 {
    let both = a.iter().zip(b).filter(|(a, b)| **a && **b).count();
    let either = a.iter().zip(b).filter(|(a, b)| **a || **b).count();
    both as f64 / either.max(1) as f64
}

/// On SPlisHSPlasH's thin puddle the traced mask is splashsurf's mesh's, its scattered sheet
/// and holes included; with equal weights the thin half of the fluid is gone.
#[test]
fn the_traced_puddle_is_splashsurfs_surface() {
    let reference = image::open(format!("{DATA}/ParticleData_Fluid_50.splashsurf-mask.png"))
        .unwrap()
        .to_luma8();
    assert_eq!(reference.dimensions(), (320, 240));
    let reference: Vec<bool> = reference.pixels().map(|p| p.0[0] > 127).collect();
    let file = Path::new(DATA).join("ParticleData_Fluid_50.bgeo");
    let volume = iou(
        &mask_of(&first_frame(&mask_job(&file, "volume"))),
        &reference,
    );
    let equal = iou(
        &mask_of(&first_frame(&mask_job(&file, "equal"))),
        &reference,
    );
    println!("IoU against splashsurf's mesh: volume weights {volume:.4}, equal weights {equal:.4}");
    assert!(volume >= 0.99, "volume weights: IoU {volume}");
    assert!(
        equal < 0.8,
        "equal weights: IoU {equal}, the test would not see the sheet lost"
    );
}

/// A lone particle is splashsurf's sphere, where W(x)/W(0) falls to the threshold, and a pair
/// is a pair of such spheres or more; with equal weights both vanish.
#[test]
fn a_lone_particle_and_a_pair_survive() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("few.csv");
    // A lone particle at the origin, and two at one rest spacing (2r) from each other.
    std::fs::write(&file, "x,y,z\n0,0,0\n1,0,0\n1.05,0,0\n").unwrap();
    let job = |weights: &str| {
        RenderJob::resolve(
            None,
            &Overrides {
                particles: Some(file.clone()),
                particle_radius: Some(0.025),
                sph_weights: Some(weights.into()),
                ..Overrides::default()
            },
        )
        .unwrap()
    };
    let support = 2.0 * 2.0 * 0.025;
    let lone_radius = support * Kernel::Cubic.level_radius(0.6).unwrap();
    for (weights, survives) in [("volume", true), ("equal", false)] {
        let job = job(weights);
        // (`frame_scene` shapes the frame's balls: weighs them by volume.)
        let balls = job.balls_of(&job.frames[0], &[]).unwrap();
        let template = job.template_scene(&balls.balls).unwrap();
        let scene = job.frame_scene(&template, 0, balls).unwrap();
        let bvh = scene.build_bvh(&metaray::bvh::BuildParams::fast()).unwrap();
        let hit = |origin: Vec3, target: Vec3| {
            let ray = metaray::geometry::Ray::new(origin, target - origin);
            metaray::trace::closest_hit(&bvh, &ray, 0.0, f32::INFINITY, false)
                .map(|h| (target - ray.at(h.t)).length())
        };
        let lone = hit(Vec3::new(0.0, 0.0, 1.0), Vec3::ZERO);
        let pair = hit(Vec3::new(1.025, 1.0, 0.0), Vec3::new(1.025, 0.0, 0.0));
        if survives {
            let lone = lone.expect("the lone particle survives");
            assert!(
                (lone - lone_radius).abs() < 1e-4,
                "{weights}: the lone particle's radius is {lone}, splashsurf's {lone_radius}"
            );
            assert!(pair.is_some(), "{weights}: the pair survives");
        } else {
            assert!(
                lone.is_none() && pair.is_none(),
                "{weights}: {lone:?} {pair:?}"
            );
        }
    }
}
