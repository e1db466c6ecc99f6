//! The fast intersector against its slow twin (dense stepping on the brute-force field).

use glam::Vec3;
use metaray::bvh::{self, BuildParams};
use metaray::geometry::Ray;
use metaray::kernel::Kernel;
use metaray::model::{brute_force_field, Ball};
use metaray::random::SplitMix64;
use metaray::testing::check::{compare_with_reference, random_balls, random_rays, Agreement};
use metaray::trace::{any_hit, closest_hit, is_inside};

#[test]
fn fast_intersector_agrees_with_reference_on_random_scenes() {
    let mut total = Agreement::default();
    for seed in 0..24u64 {
        let mut rng = SplitMix64(seed * 7919 + 1);
        let kernel = Kernel::ALL[seed as usize % 4];
        let count = 10 + (seed as usize * 7) % 60;
        let balls = random_balls(&mut rng, count, 8.0, 0.8, 2.0, 0.1);
        let params = BuildParams {
            max_leaf_size: 1 + seed as usize % 8,
            ..BuildParams::fast()
        };
        let bvh = bvh::build(balls, kernel, 0.5, &params).unwrap();
        let rays = random_rays(&mut rng, &bvh.bounds, 400);
        let tally = compare_with_reference(&bvh, &rays, 0.004, 2e-3 * bvh.scene_scale());
        total.add(tally);
    }
    assert_agrees("intersector", &total);
}

/// Reports the tally of `what` and fails where more than 0.5 % of its rays disagree with the
/// reference, or where too few hit anything for the comparison to mean much.
fn assert_agrees(what: &str, total: &Agreement) {
    println!(
        "{what} disagreement: {} of {} rays ({:.3} %): {} hit/miss, {} distance; reference hits {}",
        total.hit_mismatches + total.distance_mismatches,
        total.rays,
        100.0 * total.disagreement_rate(),
        total.hit_mismatches,
        total.distance_mismatches,
        total.reference_hits
    );
    assert!(
        total.reference_hits > total.rays / 5,
        "{what}: scenes too sparse to test anything"
    );
    assert!(
        total.disagreement_rate() <= 0.005,
        "{what}: disagreement {:.3} % > 0.5 %",
        100.0 * total.disagreement_rate()
    );
}

/// Scenes where a ray crosses hundreds of supports at once, so that the CPU sweep's galloping
/// steps (one bound over many events) span long stretches, against the same dense stepping.
#[test]
fn galloping_sweep_agrees_with_reference_where_many_supports_overlap() {
    let mut total = Agreement::default();
    for seed in 0..8u64 {
        let mut rng = SplitMix64(seed * 104_729 + 3);
        let kernel = Kernel::ALL[seed as usize % 4];
        let count = 192 + (seed as usize * 37) % 200;
        let balls = random_balls(&mut rng, count, 3.0, 2.0, 4.0, 0.1);
        // A threshold the overlap reaches only well inside the cluster.
        let threshold = 0.05 * count as f32;
        let bvh = bvh::build(balls, kernel, threshold, &BuildParams::fast()).unwrap();
        let rays = random_rays(&mut rng, &bvh.bounds, 150);
        total.add(compare_with_reference(
            &bvh,
            &rays,
            0.004,
            2e-3 * bvh.scene_scale(),
        ));
    }
    assert_agrees("galloping", &total);
}

#[test]
fn rays_starting_inside_find_the_exit() {
    let balls = vec![Ball::new(Vec3::ZERO, 2.0, 1.0)];
    let bvh = bvh::build(balls, Kernel::Povray, 0.5, &BuildParams::fast()).unwrap();
    // (1 − x²)² = 0.5 at x² = 1 − √0.5: the surface radius of a lone ball.
    let surface = 2.0 * (1.0 - 0.5f32.sqrt()).sqrt();
    assert!(is_inside(&bvh, Vec3::ZERO));
    for direction in [Vec3::X, Vec3::NEG_Y, Vec3::new(1.0, 2.0, -3.0)] {
        let ray = Ray::new(Vec3::ZERO, direction);
        let hit = closest_hit(&bvh, &ray, 0.0, f32::INFINITY, true).expect("exit");
        assert!(
            (hit.t - surface).abs() < 1e-4,
            "exit at {} vs {surface}",
            hit.t
        );
        // Searching for an entry from inside finds nothing in front.
        assert!(closest_hit(&bvh, &ray, 0.0, f32::INFINITY, false).is_none());
    }
    let outside = Ray::new(Vec3::new(0.0, 0.0, 10.0), Vec3::NEG_Z);
    let hit = closest_hit(&bvh, &outside, 0.0, f32::INFINITY, false).unwrap();
    assert!((hit.t - (10.0 - surface)).abs() < 1e-4);
}

#[test]
fn any_hit_agrees_with_closest_hit() {
    let mut rng = SplitMix64(99);
    let balls = random_balls(&mut rng, 80, 10.0, 0.7, 1.8, 0.1);
    let bvh = bvh::build(balls, Kernel::Wyvill, 0.5, &BuildParams::fast()).unwrap();
    let rays = random_rays(&mut rng, &bvh.bounds, 2000);
    for ray in &rays {
        if brute_force_field(&bvh.balls, &bvh.shapes, bvh.kernel, ray.origin) > bvh.threshold {
            continue;
        }
        let closest = closest_hit(&bvh, ray, 0.0, f32::INFINITY, false);
        let limit = closest.map_or(50.0, |h| h.t + 1e-3);
        assert_eq!(any_hit(&bvh, ray, 0.0, limit), closest.is_some());
        if let Some(h) = closest {
            assert!(
                !any_hit(&bvh, ray, 0.0, h.t * 0.999 - 1e-4) || h.t < 1e-3,
                "any-hit before the closest hit"
            );
        }
    }
}

#[test]
fn edge_case_scenes_trace() {
    let ray = Ray::new(Vec3::new(0.1, 0.2, 20.0), Vec3::NEG_Z);
    // No balls: nothing to hit.
    let empty = bvh::build(vec![], Kernel::Povray, 0.5, &BuildParams::fast()).unwrap();
    assert!(closest_hit(&empty, &ray, 0.0, f32::INFINITY, false).is_none());
    // Coincident centers add up: 40 balls at one point behave like one of strength 40.
    let stacked: Vec<Ball> = (0..40).map(|_| Ball::new(Vec3::ZERO, 1.0, 1.0)).collect();
    let bvh = bvh::build(stacked, Kernel::Povray, 20.0, &BuildParams::fast()).unwrap();
    bvh::validate(&bvh).unwrap();
    let hit = closest_hit(&bvh, &ray, 0.0, f32::INFINITY, false).unwrap();
    let p = ray.at(hit.t);
    assert!((brute_force_field(&bvh.balls, &bvh.shapes, bvh.kernel, p) - 20.0).abs() < 1e-2);
    // A negative ball carves a hole through the middle of a positive one.
    let carved = vec![
        Ball::new(Vec3::ZERO, 3.0, 1.0),
        Ball::new(Vec3::ZERO, 1.5, -1.0),
    ];
    let bvh = bvh::build(carved, Kernel::Wendland, 0.3, &BuildParams::fast()).unwrap();
    let hit = closest_hit(
        &bvh,
        &Ray::new(Vec3::new(0.0, 0.0, 10.0), Vec3::NEG_Z),
        0.0,
        f32::INFINITY,
        false,
    )
    .unwrap();
    let after = closest_hit(
        &bvh,
        &Ray::new(Vec3::new(0.0, 0.0, 10.0 - hit.t - 1e-3), Vec3::NEG_Z),
        0.0,
        f32::INFINITY,
        true,
    )
    .expect("the ray leaves the shell into the carved hole");
    assert!(after.t < 3.0);
    // Tiny and huge radii: every hit is at the closed form's distance (the radius where the
    // kernel equals the threshold) to within the tracer's tolerance, RELATIVE_TOLERANCE of the
    // scene's size. In one scene of both, that tolerance is larger than the tiny ball (f32
    // itself resolves 5e-4 at x = 5000), so the tiny balls are also traced in a scene of their
    // own, where it is far below their size.
    let (tiny, huge) = (1e-3f32, 1e3f32);
    let (mut lo, mut hi) = (0.0f32, 1.0f32);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if Kernel::Cubic.value(mid * mid) > 0.5 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let surface = 0.5 * (lo + hi);
    let mixed = vec![
        Ball::new(Vec3::new(-5000.0, 0.0, 0.0), tiny, 1.0),
        Ball::new(Vec3::new(500.0, 0.0, 0.0), huge, 1.0),
    ];
    let only_tiny = vec![
        Ball::new(Vec3::new(-5e-3, 0.0, 0.0), tiny, 1.0),
        Ball::new(Vec3::new(5e-3, 0.0, 0.0), tiny, 1.0),
    ];
    let cases = [
        (mixed.clone(), mixed[0].center(), tiny, 0.01f32),
        (mixed.clone(), mixed[1].center(), huge, 2000.0),
        (only_tiny.clone(), only_tiny[1].center(), tiny, 0.01),
    ];
    for (balls, center, radius, start) in cases {
        let bvh = bvh::build(balls, Kernel::Cubic, 0.5, &BuildParams::fast()).unwrap();
        bvh::validate(&bvh).unwrap();
        let tolerance = 2.0 * bvh.scene_scale() * metaray::trace::RELATIVE_TOLERANCE;
        let ray = Ray::new(center + Vec3::new(0.0, 0.0, start), Vec3::NEG_Z);
        let hit = closest_hit(&bvh, &ray, 0.0, f32::INFINITY, false)
            .unwrap_or_else(|| panic!("the ball of radius {radius} is missed"));
        let expected = start - surface * radius;
        assert!(
            (hit.t - expected).abs() <= 1e-4 * radius + tolerance,
            "radius {radius}: hit at {}, the surface at {expected} (tolerance {tolerance})",
            hit.t
        );
        // A ray beside the support misses it.
        let beside = Ray::new(ray.origin + Vec3::new(0.0, 1.01 * radius, 0.0), Vec3::NEG_Z);
        assert!(closest_hit(&bvh, &beside, 0.0, f32::INFINITY, false).is_none());
    }
}

/// Dense data as users bring it (SPH fluid, ≥ 30 neighbours in each support) and molecules, over
/// thresholds
/// 1–5: the fast intersector against dense stepping on the brute-force field.
#[test]
fn fast_intersector_agrees_with_reference_on_dense_scenes() {
    use metaray::testing::workload::{dense_fluid, molecule};
    let mut total = Agreement::default();
    for (seed, threshold) in [(1u64, 1.0f32), (2, 3.0), (3, 5.0)] {
        let fluid = dense_fluid(4000, seed);
        let neighbours = metaray::model::mean_neighbours(&fluid);
        assert!(neighbours >= 30.0, "fluid: {neighbours} neighbours");
        let bvh = bvh::build(fluid, Kernel::Povray, threshold, &BuildParams::fast()).unwrap();
        let mut rng = SplitMix64(seed);
        let rays = random_rays(&mut rng, &bvh.bounds, 150);
        total.add(compare_with_reference(&bvh, &rays, 0.002, 2e-3));
    }
    let bvh = bvh::build(molecule(800, 9), Kernel::Povray, 0.5, &BuildParams::fast()).unwrap();
    let mut rng = SplitMix64(9);
    let rays = random_rays(&mut rng, &bvh.bounds, 150);
    total.add(compare_with_reference(&bvh, &rays, 0.02, 2e-2));
    println!(
        "dense intersector disagreement: {} of {} rays ({:.3} %), reference hits {}",
        total.hit_mismatches + total.distance_mismatches,
        total.rays,
        100.0 * total.disagreement_rate(),
        total.reference_hits
    );
    assert!(
        total.reference_hits > total.rays / 5,
        "rays miss the scenes"
    );
    assert!(
        total.disagreement_rate() <= 0.005,
        "disagreement {:.3} % > 0.5 %",
        100.0 * total.disagreement_rate()
    );
}

#[test]
fn ray_ball_pairs_match_a_brute_force_count() {
    use metaray::trace::{ray_ball_pairs, reference_ray_ball_pairs};
    for seed in 0..6u64 {
        let mut rng = SplitMix64(seed + 100);
        let balls = random_balls(&mut rng, 80, 6.0, 0.5, 1.5, 0.1);
        let bvh = bvh::build(balls.clone(), Kernel::Povray, 0.5, &BuildParams::fast()).unwrap();
        let mut nonzero = 0;
        for ray in random_rays(&mut rng, &bvh.bounds, 300) {
            let t_end = rng.range(0.0, 2.0 * bvh.scene_scale());
            let fast = ray_ball_pairs(&bvh, &ray, 0.0, t_end);
            assert_eq!(
                fast,
                reference_ray_ball_pairs(&balls, &[], &ray, 0.0, t_end)
            );
            nonzero += usize::from(fast > 0);
        }
        assert!(nonzero > 30, "rays cross too few balls to test anything");
    }
}

/// Thousands of coincident balls (a crafted file, or particles stacked by a bad export): the
/// build stays linear, the sweep's lists grow past their capacities where every node and ball
/// meets the ray at one point, and the surface is that of one ball with the summed strength.
#[test]
fn coincident_balls_trace_like_one_ball_of_their_summed_strength() {
    let center = Vec3::new(0.5, -0.25, 1.0);
    let stacked: Vec<Ball> = (0..20_000)
        .map(|_| Ball::new(center, 2.0, 1.0 / 20_000.0))
        .collect();
    let many = bvh::build(stacked, Kernel::Wyvill, 0.5, &BuildParams::fast()).unwrap();
    bvh::validate(&many).unwrap();
    let one = bvh::build(
        vec![Ball::new(center, 2.0, 1.0)],
        Kernel::Wyvill,
        0.5,
        &BuildParams::fast(),
    )
    .unwrap();
    let mut rng = SplitMix64(77);
    let rays = random_rays(&mut rng, &one.bounds, 40);
    let mut hits = 0;
    for ray in &rays {
        let a = closest_hit(&many, ray, 0.0, f32::INFINITY, false).map(|h| h.t);
        let b = closest_hit(&one, ray, 0.0, f32::INFINITY, false).map(|h| h.t);
        match (a, b) {
            (Some(a), Some(b)) => {
                assert!((a - b).abs() < 1e-3, "{a} vs {b}");
                hits += 1;
            }
            (None, None) => {}
            other => panic!("hit/miss differ: {other:?}"),
        }
        assert_eq!(
            any_hit(&many, ray, 0.0, f32::INFINITY),
            b.is_some(),
            "shadow query"
        );
    }
    assert!(hits > 5, "too few rays hit the ball");
}

/// Rays that start inside dense fluid (refracted rays in water), where dozens of supports
/// overlap and the sweep gallops from inside: their exits against dense stepping.
#[test]
fn rays_from_inside_dense_fluid_agree_with_reference() {
    use metaray::testing::workload::dense_fluid;
    let mut total = Agreement::default();
    for (seed, threshold) in [(4u64, 1.0f32), (5, 3.0)] {
        let fluid = dense_fluid(4000, seed);
        let bvh = bvh::build(fluid, Kernel::Povray, threshold, &BuildParams::fast()).unwrap();
        let mut rng = SplitMix64(seed);
        let mut rays = Vec::new();
        while rays.len() < 150 {
            let ball = &bvh.balls[(rng.next_u64() % bvh.balls.len() as u64) as usize];
            let origin = ball.center()
                + Vec3::new(
                    rng.range(-0.1, 0.1),
                    rng.range(-0.1, 0.1),
                    rng.range(-0.1, 0.1),
                ) * ball.support_radius;
            if !is_inside(&bvh, origin) {
                continue;
            }
            let direction = Vec3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            );
            if direction.length() > 0.1 {
                rays.push(metaray::geometry::Ray::new(origin, direction));
            }
        }
        total.add(compare_with_reference(&bvh, &rays, 0.002, 2e-3));
    }
    println!(
        "from inside dense fluid: {} of {} rays disagree ({:.3} %), reference exits {}",
        total.hit_mismatches + total.distance_mismatches,
        total.rays,
        100.0 * total.disagreement_rate(),
        total.reference_hits
    );
    assert!(
        total.reference_hits > total.rays / 2,
        "rays do not leave the fluid"
    );
    assert!(
        total.disagreement_rate() <= 0.005,
        "disagreement {:.3} % > 0.5 %",
        100.0 * total.disagreement_rate()
    );
}
