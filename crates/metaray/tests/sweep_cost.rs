//! The sweep's cost against the number of supports a ray crosses, counted (not timed): an exact
//! method reads each (ray, ball) pair once, and the CPU sweep's queues cost O(log n) an entry,
//! so N coincident balls cost O(N log N) per ray, not O(N²).

use glam::Vec3;
use metaray::bvh::{self, BuildParams};
use metaray::counts::{take_counts, TraceCounts};
use metaray::geometry::Ray;
use metaray::kernel::Kernel;
use metaray::model::Ball;
use metaray::trace::{any_hit, closest_hit};

/// The work of rays through `count` coincident balls: primary rays that hit, rays that start
/// inside and leave, and shadow rays.
fn work_through_coincident(count: usize) -> TraceCounts {
    let balls = vec![Ball::new(Vec3::ZERO, 1.0, 1.0); count];
    let threshold = 0.5 * count as f32;
    let bvh = bvh::build(balls, Kernel::Wyvill, threshold, &BuildParams::fast()).unwrap();
    take_counts();
    for k in 0..16 {
        let offset = Vec3::new(0.0, 0.02 * k as f32, 0.0);
        let primary = Ray::new(Vec3::new(-5.0, 0.0, 0.0) + offset, Vec3::X);
        assert!(closest_hit(&bvh, &primary, 0.0, f32::INFINITY, false).is_some());
        let leaving = Ray::new(offset, Vec3::new(0.3, 1.0, 0.2));
        assert!(closest_hit(&bvh, &leaving, 0.0, f32::INFINITY, true).is_some());
        let shadow = Ray::new(
            Vec3::new(0.0, -5.0, 0.0) + Vec3::new(offset.y, 0.0, 0.0),
            Vec3::Y,
        );
        assert!(any_hit(&bvh, &shadow, 0.0, 10.0));
    }
    take_counts()
}

#[test]
fn rays_through_coincident_supports_cost_n_log_n() {
    let small = work_through_coincident(1000);
    let large = work_through_coincident(16_000);
    println!("sweep work, 1000 coincident balls: {small:?}");
    println!("sweep work, 16000 coincident balls: {large:?}");
    assert_eq!(small.sweeps, large.sweeps);
    let per_ball = |work: u64, n: f64| work as f64 / (small.sweeps as f64 * n);
    // Each ray reads each ball once: filed once, not once per window.
    assert!(per_ball(large.balls_filed, 16_000.0) <= 1.0, "{large:?}");
    // 16× the balls: about 16 × log2(16 000)/log2(1000) ≈ 22× the queue steps, below 32× (a
    // quadratic sweep does 256×), and active reads in proportion.
    let ratio = |a: u64, b: u64| a as f64 / b.max(1) as f64;
    let queue_growth = ratio(large.queue_steps, small.queue_steps);
    assert!(queue_growth < 32.0, "queue steps grew {queue_growth:.1}×");
    let active_growth = ratio(large.active_reads, small.active_reads);
    assert!(
        active_growth < 32.0,
        "active reads grew {active_growth:.1}×"
    );
}

/// The work of rays through `count` huge supports around a small cluster of distinct centers
/// (a real frame under `--radius 1000`): every entry is its own event.
fn work_through_huge_supports(count: usize) -> TraceCounts {
    let mut rng = metaray::random::SplitMix64(7);
    let balls: Vec<Ball> = (0..count)
        .map(|_| {
            let jitter = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) - 0.5;
            Ball::new(jitter, 1000.0, 1.0)
        })
        .collect();
    let bvh = bvh::build(balls, Kernel::Cubic, 0.5, &BuildParams::fast()).unwrap();
    take_counts();
    for k in 0..16 {
        let origin = Vec3::new(-3000.0, 10.0 * k as f32, 5.0);
        let primary = Ray::new(origin, Vec3::X);
        assert!(closest_hit(&bvh, &primary, 0.0, f32::INFINITY, false).is_some());
        let shadow = Ray::new(origin, Vec3::new(1.0, 0.01, 0.0));
        assert!(any_hit(&bvh, &shadow, 0.0, 5000.0));
    }
    take_counts()
}

#[test]
fn rays_through_many_distinct_overlapping_supports_cost_n_log_n() {
    let small = work_through_huge_supports(1000);
    let large = work_through_huge_supports(16_000);
    println!("sweep work, 1000 huge supports: {small:?}");
    println!("sweep work, 16000 huge supports: {large:?}");
    let ratio = |a: u64, b: u64| a as f64 / b.max(1) as f64;
    // A sweep that samples or bounds at every event reads the active balls N times: 256×.
    let active_growth = ratio(large.active_reads, small.active_reads);
    assert!(
        active_growth < 32.0,
        "active reads grew {active_growth:.1}×"
    );
    let queue_growth = ratio(large.queue_steps, small.queue_steps);
    assert!(queue_growth < 32.0, "queue steps grew {queue_growth:.1}×");
}

/// `--stats` counting: each traced ray adds the pairs before its accepted hit, as the
/// brute-force count gives them, on this thread's counters and only while pair counting is on.
#[test]
fn counting_adds_the_pairs_before_each_accepted_hit() {
    use metaray::counts::with_pair_counting;
    use metaray::random::SplitMix64;
    use metaray::testing::check::{random_balls, random_rays};
    use metaray::trace::reference_ray_ball_pairs;
    let mut rng = SplitMix64(77);
    let balls = random_balls(&mut rng, 120, 6.0, 0.5, 1.5, 0.1);
    let bvh = bvh::build(balls.clone(), Kernel::Wyvill, 0.5, &BuildParams::fast()).unwrap();
    let rays = random_rays(&mut rng, &bvh.bounds, 400);
    let mut expected = 0;
    take_counts();
    with_pair_counting(true, || {
        for ray in &rays {
            let hit = closest_hit(&bvh, ray, 0.0, f32::INFINITY, false);
            let end = hit.map_or(f32::INFINITY, |h| h.t);
            expected += reference_ray_ball_pairs(&balls, &[], ray, 0.0, end);
        }
    });
    let counts = take_counts();
    assert_eq!(counts.ray_ball_pairs, expected);
    assert!(counts.leaf_visits >= rays.len() as u64 / 2);
    // Not counting pairs: the sweep's own work is counted, the pairs are not.
    for ray in &rays {
        any_hit(&bvh, ray, 0.0, f32::INFINITY);
    }
    let later = take_counts();
    assert_eq!(later.ray_ball_pairs, 0);
    assert!(later.sweeps > 0 && later.leaf_visits > 0);
}

/// A CPU frame's counts are its rows', merged from every thread that rendered them: the mask's
/// pixel-centre rays, one per pixel, with the pairs before each hit.
#[test]
fn a_frame_merges_the_counts_of_its_rows_threads() {
    use metaray::backend::Backend;
    use metaray::counts::with_pair_counting;
    use metaray::frame::{Aov, RenderSettings};
    use metaray::random::SplitMix64;
    use metaray::render::CpuBackend;
    use metaray::scene::Scene;
    use metaray::testing::check::random_balls;
    use metaray::trace::reference_ray_ball_pairs;
    let mut rng = SplitMix64(5);
    let balls = random_balls(&mut rng, 60, 4.0, 0.5, 1.5, 0.1);
    let (w, h) = (24, 18);
    let scene = Scene::around(balls.clone(), Kernel::Wyvill, 0.5, w as f32 / h as f32);
    let bvh = bvh::build(balls.clone(), Kernel::Wyvill, 0.5, &BuildParams::fast()).unwrap();
    let settings = RenderSettings {
        aov: Some(Aov::Mask),
        ..RenderSettings::new(w, h)
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap();
    let frame = pool.install(|| {
        with_pair_counting(true, || {
            CpuBackend.render_frame(&scene, &bvh, &settings, &|_| {})
        })
    });
    let frame = frame.unwrap();
    let camera = scene.camera.frame(w, h);
    let mut expected = 0;
    for y in 0..h {
        for x in 0..w {
            let ray = camera.ray(x as f32 + 0.5, y as f32 + 0.5);
            let hit = closest_hit(&bvh, &ray, 0.0, f32::INFINITY, false);
            let end = hit.map_or(f32::INFINITY, |h| h.t);
            expected += reference_ray_ball_pairs(&balls, &[], &ray, 0.0, end);
        }
    }
    assert_eq!(frame.rays, u64::from(w * h));
    assert_eq!(frame.counts.rays, frame.rays);
    assert_eq!(frame.counts.ray_ball_pairs, expected);
    assert!(expected > 0);
}
