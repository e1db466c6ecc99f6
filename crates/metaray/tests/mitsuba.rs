//! The path tracer against Mitsuba 3: one ball far from any other is an exact sphere, so
//! Mitsuba can render the same picture with an analytic sphere. Each scene is a metaray scene
//! file in `tests/mitsuba/`; `scripts/mitsuba_reference.py` rendered its reference EXR from the
//! same file (Mitsuba 3.9.1, `scalar_rgb`, 4 096 spp). metaray renders it at 1 024 spp, and the
//! two agree over 8×8 tiles: within 4 % in every tile whose mean is above 1 % of the image's, and
//! within 0.6 % on average.

use glam::Vec3;
use metaray::backend::{Backend, FnSink};
use metaray::frame::FrameImage;
use metaray::job::{Overrides, RenderJob};
use metaray::render::CpuBackend;
use metaray::scene_file::SceneFile;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

const TILE: usize = 8;

fn folder() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/mitsuba")
}

/// metaray's image of a reference scene: width, height and linear RGB pixels.
fn render(name: &str) -> (usize, usize, Vec<Vec3>) {
    let file = SceneFile::read(&folder().join(format!("{name}.toml"))).unwrap();
    let job = RenderJob::resolve(Some(&file), &Overrides::default()).unwrap();
    let frames = Mutex::new(Vec::new());
    CpuBackend
        .render_frames(
            &job,
            &mut FnSink(|_, f| {
                frames.lock().unwrap().push(f);
                Ok(())
            }),
        )
        .unwrap();
    let frame = frames.into_inner().unwrap().pop().expect("one frame");
    let FrameImage::Shaded(pixels) = frame.image else {
        panic!("a shaded frame")
    };
    (frame.width as usize, frame.height as usize, pixels)
}

/// Mitsuba's reference: linear RGB pixels.
fn reference(name: &str) -> Vec<Vec3> {
    let channels =
        metaray::image::read_exr_channels(&folder().join(format!("{name}.exr"))).unwrap();
    let channel = |wanted: &str| {
        channels
            .iter()
            .find(|(n, _)| n == wanted)
            .map(|(_, v)| v.clone())
            .unwrap_or_else(|| panic!("{name}.exr has no {wanted} channel"))
    };
    let (r, g, b) = (channel("R"), channel("G"), channel("B"));
    (0..r.len()).map(|k| Vec3::new(r[k], g[k], b[k])).collect()
}

/// Relative differences of the tiles' means whose reference mean is above 1 % of the image's
/// (per channel, as luminance hides a tint), and the image means.
fn tile_differences(width: usize, height: usize, ours: &[Vec3], theirs: &[Vec3]) -> Vec<f32> {
    let image_mean = theirs.iter().copied().sum::<Vec3>() / theirs.len() as f32;
    let mut out = Vec::new();
    for ty in (0..height).step_by(TILE) {
        for tx in (0..width).step_by(TILE) {
            let (mut a, mut b) = (Vec3::ZERO, Vec3::ZERO);
            for y in ty..(ty + TILE).min(height) {
                for x in tx..(tx + TILE).min(width) {
                    a += ours[y * width + x];
                    b += theirs[y * width + x];
                }
            }
            for c in 0..3 {
                if b[c] / (TILE * TILE) as f32 > 0.01 * image_mean[c] {
                    out.push((a[c] - b[c]).abs() / b[c]);
                }
            }
        }
    }
    out
}

fn compare(name: &str) {
    let (width, height, ours) = render(name);
    let theirs = reference(name);
    assert_eq!(ours.len(), theirs.len(), "{name}: the image sizes differ");
    let differences = tile_differences(width, height, &ours, &theirs);
    let worst = differences.iter().copied().fold(0.0f32, f32::max);
    let mean = differences.iter().sum::<f32>() / differences.len() as f32;
    let ours_mean = ours.iter().copied().sum::<Vec3>() / ours.len() as f32;
    let theirs_mean = theirs.iter().copied().sum::<Vec3>() / theirs.len() as f32;
    println!(
        "mitsuba {name}: {} tile channels, worst {:.2} %, mean {:.3} %; image means {ours_mean} (metaray) and {theirs_mean} (Mitsuba)",
        differences.len(),
        worst * 100.0,
        mean * 100.0
    );
    assert!(
        differences.len() >= 3 * 40,
        "{name}: too few tiles to compare"
    );
    assert!(
        worst <= 0.04,
        "{name}: a tile differs by {:.2} %",
        worst * 100.0
    );
    assert!(
        mean <= 0.006,
        "{name}: the tiles differ by {:.3} % on average",
        mean * 100.0
    );
}

/// The comparison's premise, in every kernel: a lone ball of support R and strength s is a
/// sphere of radius R·x at threshold T, where K(x²) = T/s ([`Kernel::level_radius`]). Rays
/// from random points outside meet it at |o − c| − R·x along the direction to the centre,
/// and at the closed-form chord along any other.
#[test]
fn a_lone_ball_is_an_exact_sphere_in_every_kernel() {
    use metaray::bvh::BuildParams;
    use metaray::geometry::Ray;
    use metaray::kernel::Kernel;
    use metaray::model::Ball;
    use metaray::random::SplitMix64;
    let mut rng = SplitMix64(8);
    for kernel in Kernel::ALL {
        for (support, strength, threshold) in [(1.6, 1.0, 0.5), (0.3, 2.5, 0.4), (4.0, 0.8, 0.1)] {
            let center = Vec3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), 0.3);
            let ball = Ball::new(center, support, strength);
            let bvh =
                metaray::bvh::build(vec![ball], kernel, threshold, &BuildParams::fast()).unwrap();
            let radius = support * kernel.level_radius(threshold / strength).unwrap();
            for _ in 0..200 {
                let towards = Vec3::new(
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                )
                .normalize();
                let origin = center - towards * (support * rng.range(1.1, 3.0));
                // Aim within the sphere's disc, off centre.
                let aim = center
                    + Vec3::new(
                        rng.range(-0.7, 0.7),
                        rng.range(-0.7, 0.7),
                        rng.range(-0.7, 0.7),
                    ) * (radius / 1.8);
                let ray = Ray::new(origin, aim - origin);
                let oc = ray.origin - center;
                let b = oc.dot(ray.direction);
                let expected = -b - (b * b - (oc.length_squared() - radius * radius)).sqrt();
                let hit = metaray::trace::closest_hit(&bvh, &ray, 0.0, f32::INFINITY, false)
                    .unwrap_or_else(|| panic!("{kernel:?}: the ray misses the sphere"));
                assert!(
                    (hit.t - expected).abs() <= 2e-4 * support.max(1.0),
                    "{kernel:?} R {support} s {strength} T {threshold}: hit at {}, the sphere at {expected}",
                    hit.t
                );
            }
        }
    }
}

#[test]
fn a_diffuse_ball_agrees_with_mitsuba() {
    compare("diffuse");
}

#[test]
fn a_glass_ball_agrees_with_mitsuba() {
    compare("glass");
}

#[test]
fn an_absorbing_glass_ball_agrees_with_mitsuba() {
    compare("absorbing");
}
