//! Motion blur against its slow twins: a moving tree's ray at time t hits what the still frame
//! at t gives (dense stepping on the brute-force field), its boxes at any time hold their balls,
//! and a blurred image is, tile by tile, the mean of still frames over the shutter.

use glam::Vec3;
use metaray::bvh::{build_moving, BuildParams, Bvh};
use metaray::frame::{FrameImage, RenderSettings};
use metaray::geometry::Aabb;
use metaray::kernel::Kernel;
use metaray::model::{brute_force_field, Ball, BallSet};
use metaray::random::SplitMix64;
use metaray::render::render_on_cpu;
use metaray::scene::Scene;
use metaray::testing::check::{random_balls, random_ellipsoids, random_rays};
use metaray::trace::{closest_hit, reference_closest_hit};
use std::sync::atomic::AtomicBool;

/// Each ball's displacement over the shutter: up to `most` in a random direction.
fn random_displacements(rng: &mut SplitMix64, count: usize, most: f32) -> Vec<Vec3> {
    (0..count)
        .map(|_| {
            let d = Vec3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            );
            d * most
        })
        .collect()
}

/// The balls where they are at shutter time `time`, in the input's order: the still frame.
fn still_at(balls: &[Ball], displacement: &[Vec3], time: f32) -> Vec<Ball> {
    balls
        .iter()
        .zip(displacement)
        .map(|(b, d)| Ball {
            center: (b.center() + *d * time).to_array(),
            ..*b
        })
        .collect()
}

/// Moving scenes of spheres and of ellipsoids, each with its displacements.
fn moving_scenes(seed: u64) -> Vec<(BallSet, Vec<Vec3>, Kernel)> {
    let mut rng = SplitMix64(seed);
    let mut scenes = Vec::new();
    for round in 0..6 {
        let kernel = [Kernel::Wyvill, Kernel::Povray, Kernel::Wendland][round % 3];
        let set = if round % 2 == 0 {
            BallSet::spheres(random_balls(&mut rng, 60, 6.0, 0.6, 1.4, 0.1))
        } else {
            random_ellipsoids(&mut rng, 60, 6.0, 0.6, 1.4, 0.1)
        };
        let displacement = random_displacements(&mut rng, set.balls.len(), 2.5);
        scenes.push((set, displacement, kernel));
    }
    scenes
}

fn moving_tree(set: &BallSet, displacement: &[Vec3], kernel: Kernel) -> Bvh {
    build_moving(
        set.balls.clone(),
        set.shapes.clone(),
        displacement.to_vec(),
        kernel,
        0.5,
        &BuildParams::fast(),
    )
    .unwrap()
}

#[test]
fn a_ray_at_time_t_hits_what_the_still_frame_at_t_gives() {
    let (mut rays_compared, mut hits, mut mismatches, mut any_mismatches) = (0, 0, 0, 0);
    for (k, (set, displacement, kernel)) in moving_scenes(71).into_iter().enumerate() {
        let bvh = moving_tree(&set, &displacement, kernel);
        let mut rng = SplitMix64(900 + k as u64);
        for ray in random_rays(&mut rng, &bvh.bounds, 150) {
            let time = rng.range(-0.5, 0.5);
            let still = still_at(&set.balls, &displacement, time);
            let inside = brute_force_field(&still, &set.shapes, kernel, ray.origin) > 0.5;
            let reference = bvh.bounds.ray_interval(&ray, 0.0, 1e4).and_then(|(a, b)| {
                reference_closest_hit(&still, &set.shapes, kernel, 0.5, &ray, a, b, 2e-3)
            });
            let moving = closest_hit(&bvh, &ray.at_time(time), 0.0, f32::INFINITY, inside);
            if !inside {
                let shadow = metaray::trace::any_hit(&bvh, &ray.at_time(time), 0.0, 1e4);
                if shadow != reference.is_some() {
                    any_mismatches += 1;
                }
            }
            rays_compared += 1;
            hits += usize::from(reference.is_some());
            match (moving.map(|h| h.t), reference) {
                (Some(a), Some(b)) if (a - b).abs() <= 5e-3 => {}
                (None, None) => {}
                other => {
                    mismatches += 1;
                    eprintln!("scene {k}, time {time}: moving {:?}", other);
                }
            }
        }
    }
    assert!(hits > rays_compared / 4, "{hits} hits of {rays_compared}");
    // Dense stepping may miss the odd grazing crossing thinner than its step.
    assert!(
        mismatches * 200 <= rays_compared && any_mismatches * 200 <= rays_compared,
        "{mismatches} closest and {any_mismatches} any hits of {rays_compared} rays disagree"
    );
}

/// The support's box of ball `i` of `set` around `center`.
fn support_box(set: &BallSet, i: usize, center: Vec3) -> Aabb {
    match set.shapes.get(i) {
        Some(shape) => {
            let half = shape.half_extents();
            Aabb::new(center - half, center + half)
        }
        None => Aabb::around_sphere(center, set.balls[i].support_radius),
    }
}

#[test]
fn the_boxes_at_any_time_hold_every_ball_at_that_time() {
    for (set, displacement, kernel) in moving_scenes(72) {
        let bvh = moving_tree(&set, &displacement, kernel);
        let motion = bvh.motion.as_ref().expect("a moving tree");
        let mut rng = SplitMix64(5);
        for _ in 0..40 {
            let time = rng.range(-0.5, 0.5);
            // Each node's interpolated box holds the boxes of the supports below it.
            let mut below = vec![Aabb::EMPTY; bvh.nodes.len()];
            for index in (0..bvh.nodes.len()).rev() {
                let node = bvh.nodes[index];
                below[index] = if node.is_leaf() {
                    (node.first as usize..node.first as usize + node.ball_count())
                        .map(|k| {
                            let input = bvh.input_index[k] as usize;
                            let center = set.balls[input].center() + displacement[input] * time;
                            support_box(&set, input, center)
                        })
                        .fold(Aabb::EMPTY, |a, b| a.union(&b))
                } else {
                    below[index + 1].union(&below[node.first as usize])
                };
                let at = motion.ends[index].at(time);
                assert!(
                    at.contains_box(&below[index]),
                    "node {index} at {time}: {at:?} misses {:?}",
                    below[index]
                );
                assert!(node.bounds().contains_box(&at), "the swept box holds it");
            }
        }
    }
}

#[test]
fn a_point_query_at_a_time_finds_the_balls_there() {
    for (set, displacement, kernel) in moving_scenes(73) {
        let bvh = moving_tree(&set, &displacement, kernel);
        let mut rng = SplitMix64(6);
        for _ in 0..400 {
            let time = rng.range(-0.5, 0.5);
            let p = bvh.bounds.lower()
                + bvh.bounds.extent() * Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
            let mut found: Vec<u32> = Vec::new();
            bvh.for_each_ball_at_time(p, time, |k| found.push(bvh.input_index[k as usize]));
            found.sort_unstable();
            let still = still_at(&set.balls, &displacement, time);
            let expected: Vec<u32> = (0..still.len() as u32)
                .filter(|&i| {
                    let offset = p - still[i as usize].center();
                    let q = match set.shapes.get(i as usize) {
                        Some(shape) => shape.q_and_gradient(offset).0,
                        None => offset.length_squared() / still[i as usize].support_radius.powi(2),
                    };
                    q < 1.0
                })
                .collect();
            assert_eq!(found, expected, "at {p} and time {time}");
        }
    }
}

/// A fast-moving, opaque scene under Whitted shading (deterministic samples).
fn moving_scene(time_shift: f32) -> (Scene, Vec<Vec3>) {
    let mut rng = SplitMix64(17);
    let balls = random_balls(&mut rng, 40, 4.0, 0.5, 0.9, 0.0);
    let displacement = random_displacements(&mut rng, balls.len(), 1.5);
    let mut scene = Scene::around(balls, Kernel::Wyvill, 0.5, 4.0 / 3.0);
    scene.balls = still_at(&scene.balls, &displacement, time_shift);
    (scene, displacement)
}

fn shaded(scene: &Scene, spp: u32) -> Vec<Vec3> {
    let bvh = scene.build_bvh(&BuildParams::fast()).unwrap();
    let settings = RenderSettings {
        spp,
        ..RenderSettings::new(64, 48)
    };
    let frame = render_on_cpu(scene, &bvh, &settings, &|_| {}, &AtomicBool::new(false)).unwrap();
    match frame.image {
        FrameImage::Shaded(pixels) => pixels,
        _ => unreachable!("a shaded frame"),
    }
}

/// Each 8×8 tile's mean.
fn tile_means(image: &[Vec3]) -> Vec<Vec3> {
    let mut tiles = vec![Vec3::ZERO; 8 * 6];
    for (i, p) in image.iter().enumerate() {
        let (x, y) = (i % 64, i / 64);
        tiles[(y / 8) * 8 + x / 8] += *p / 64.0;
    }
    tiles
}

/// The mean, per 8×8 tile, of a blurred frame and of still frames at the stratified times
/// agree within noise, and the still frame at the shutter's centre does not. (All at one pixel
/// sampling: the distant checks alias at a few samples a pixel, the same way in every still.)
#[test]
fn a_blurred_frame_is_the_mean_of_still_frames_over_the_shutter() {
    const SPP: u32 = 64;
    const STILLS: usize = 32;
    let (mut scene, displacement) = moving_scene(0.0);
    let still = tile_means(&shaded(&scene, SPP));
    let stills: Vec<Vec<Vec3>> = (0..STILLS)
        .map(|k| {
            let time = (k as f32 + 0.5) / STILLS as f32 - 0.5;
            tile_means(&shaded(&moving_scene(time).0, SPP))
        })
        .collect();
    let mean: Vec<Vec3> = (0..still.len())
        .map(|t| stills.iter().map(|s| s[t]).sum::<Vec3>() / STILLS as f32)
        .collect();
    scene.motion = displacement;
    let blurred = tile_means(&shaded(&scene, SPP));
    let worst = |a: &[Vec3], b: &[Vec3]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (*x - *y).abs().max_element())
            .fold(0.0f32, f32::max)
    };
    let (blur_error, still_error) = (worst(&blurred, &mean), worst(&still, &mean));
    eprintln!("worst tile: blurred {blur_error}, still {still_error}");
    assert!(blur_error < 0.008, "blurred tiles differ by {blur_error}");
    // The test can tell: the instant at the shutter's centre is far from the mean.
    assert!(still_error > 4.0 * blur_error, "still {still_error}");
}

#[test]
fn zero_motion_through_the_moving_tree_renders_the_still_frame() {
    let (scene, _) = moving_scene(0.0);
    let mut moving = scene.clone();
    moving.motion = vec![Vec3::ZERO; scene.balls.len()];
    let (a, b) = (shaded(&scene, 4), shaded(&moving, 4));
    // Zero displacements through the moving tree (its boxes, its shifted lanes, its times):
    // the same picture, bit for bit.
    assert_eq!(a, b);
}

/// The still scene's camera moved by `by` (a translation: the same view direction).
fn camera_moved(scene: &Scene, by: Vec3) -> metaray::camera::Camera {
    metaray::camera::Camera {
        position: scene.camera.position + by,
        look_at: scene.camera.look_at + by,
        ..scene.camera
    }
}

/// A camera that moves over the shutter blurs as the mean of still frames from where it is at
/// the stratified times, as moving balls do (here over still balls).
#[test]
fn a_moving_camera_blurs_as_the_mean_of_its_still_views() {
    const SPP: u32 = 64;
    const STILLS: usize = 32;
    let (scene, _) = moving_scene(0.0);
    let travel = Vec3::new(1.5, 0.5, 0.0);
    let stills: Vec<Vec<Vec3>> = (0..STILLS)
        .map(|k| {
            let time = (k as f32 + 0.5) / STILLS as f32 - 0.5;
            let mut still = scene.clone();
            still.camera = camera_moved(&scene, travel * time);
            tile_means(&shaded(&still, SPP))
        })
        .collect();
    let mean: Vec<Vec3> = (0..stills[0].len())
        .map(|t| stills.iter().map(|s| s[t]).sum::<Vec3>() / STILLS as f32)
        .collect();
    let mut blurred = scene.clone();
    blurred.camera_shutter = Some([
        camera_moved(&scene, -0.5 * travel),
        camera_moved(&scene, 0.5 * travel),
    ]);
    let worst = |a: &[Vec3], b: &[Vec3]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (*x - *y).abs().max_element())
            .fold(0.0f32, f32::max)
    };
    let blur_error = worst(&tile_means(&shaded(&blurred, SPP)), &mean);
    let still_error = worst(&tile_means(&shaded(&scene, SPP)), &mean);
    eprintln!("worst tile: blurred {blur_error}, still {still_error}");
    assert!(blur_error < 0.008, "blurred tiles differ by {blur_error}");
    assert!(still_error > 4.0 * blur_error, "still {still_error}");
}

/// The swept-box baseline (`Motion::swept`) finds the same hits: only its boxes are looser.
#[test]
fn swept_boxes_find_the_same_hits() {
    for (k, (set, displacement, kernel)) in moving_scenes(74).into_iter().enumerate() {
        let bvh = moving_tree(&set, &displacement, kernel);
        let mut swept = bvh.clone();
        swept.motion = bvh.motion.as_ref().map(metaray::bvh::Motion::swept);
        let mut rng = SplitMix64(950 + k as u64);
        for ray in random_rays(&mut rng, &bvh.bounds, 100) {
            let ray = ray.at_time(rng.range(-0.5, 0.5));
            let a = closest_hit(&bvh, &ray, 0.0, f32::INFINITY, false).map(|h| h.t);
            let b = closest_hit(&swept, &ray, 0.0, f32::INFINITY, false).map(|h| h.t);
            match (a, b) {
                (Some(a), Some(b)) => assert!((a - b).abs() <= 1e-4, "{a} vs {b}"),
                (a, b) => assert_eq!(a.is_some(), b.is_some(), "scene {k}"),
            }
        }
    }
}
