//! The sweep's cost against the number of supports a ray crosses, counted (not timed): an exact
//! method reads each (ray, ball) pair once, and the CPU sweep's queues cost O(log n) an entry,
//! so N coincident balls cost O(N log N) per ray, not O(N²).

use glam::Vec3;
use metaray::bvh::{self, BuildParams};
use metaray::geometry::Ray;
use metaray::kernel::Kernel;
use metaray::model::Ball;
use metaray::trace::{any_hit, closest_hit, take_sweep_work, SweepWork};

/// The work of rays through `count` coincident balls: primary rays that hit, rays that start
/// inside and leave, and shadow rays.
fn work_through_coincident(count: usize) -> SweepWork {
    let balls = vec![Ball::new(Vec3::ZERO, 1.0, 1.0); count];
    let threshold = 0.5 * count as f32;
    let bvh = bvh::build(balls, Kernel::Wyvill, threshold, &BuildParams::fast()).unwrap();
    take_sweep_work();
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
    take_sweep_work()
}

#[test]
fn rays_through_coincident_supports_cost_n_log_n() {
    let small = work_through_coincident(1000);
    let large = work_through_coincident(16_000);
    println!("sweep work, 1000 coincident balls: {small:?}");
    println!("sweep work, 16000 coincident balls: {large:?}");
    assert_eq!(small.rays, large.rays);
    let per_ball = |work: u64, n: f64| work as f64 / (small.rays as f64 * n);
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
fn work_through_huge_supports(count: usize) -> SweepWork {
    let mut rng = metaray::random::SplitMix64(7);
    let balls: Vec<Ball> = (0..count)
        .map(|_| {
            let jitter = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) - 0.5;
            Ball::new(jitter, 1000.0, 1.0)
        })
        .collect();
    let bvh = bvh::build(balls, Kernel::Cubic, 0.5, &BuildParams::fast()).unwrap();
    take_sweep_work();
    for k in 0..16 {
        let origin = Vec3::new(-3000.0, 10.0 * k as f32, 5.0);
        let primary = Ray::new(origin, Vec3::X);
        assert!(closest_hit(&bvh, &primary, 0.0, f32::INFINITY, false).is_some());
        let shadow = Ray::new(origin, Vec3::new(1.0, 0.01, 0.0));
        assert!(any_hit(&bvh, &shadow, 0.0, 5000.0));
    }
    take_sweep_work()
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
