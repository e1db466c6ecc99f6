//! BVH structure and the point query on seeded random scenes.

use glam::Vec3;
use metaray::bvh::{self, BuildParams, Bvh};
use metaray::kernel::Kernel;
use metaray::model::{brute_force_field, Ball};
use metaray::random::SplitMix64;
use metaray::testing::check::random_balls;
use metaray::trace::surface_sample;
use proptest::prelude::*;

/// At random points in and around every support, the field from the balls the tree finds at the
/// point equals the brute-force field over all balls (to 1e-5 of the summed magnitudes, plus
/// 1e-6 for the rounding of `1/R²` against `/R²` where a kernel cancels near its edge).
fn check_point_query(bvh: &Bvh, rng: &mut SplitMix64, points_per_ball: usize) {
    for ball in &bvh.balls {
        for _ in 0..points_per_ball {
            let direction = metaray::testing::check::random_direction(rng);
            let p = ball.center() + direction * ball.support_radius * rng.next_f32().cbrt() * 1.1;
            let found = surface_sample(bvh, p).value;
            let full = brute_force_field(&bvh.balls, &bvh.shapes, bvh.kernel, p);
            let magnitude: f32 = bvh
                .balls
                .iter()
                .map(|b| b.field_at(bvh.kernel, p).abs())
                .sum();
            assert!(
                (found - full).abs() <= 1e-5 * magnitude + 1e-6,
                "field from the tree {found} vs brute force {full} at {p}"
            );
        }
    }
}

fn scene(seed: u64, count: usize, extent: f32, negative: f32) -> Vec<Ball> {
    random_balls(&mut SplitMix64(seed), count, extent, 0.5, 2.0, negative)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn random_scenes_are_valid_and_exact(
        seed in any::<u64>(),
        count in 0usize..300,
        extent in 2.0f32..30.0,
        leaf in 1usize..=16,
        kernel_index in 0usize..4,
        threshold in 0.1f32..1.5,
        negative in 0.0f32..0.3,
        cutoff in prop_oneof![Just(8usize), Just(2048usize)],
    ) {
        let balls = scene(seed, count, extent, negative);
        let kernel = Kernel::ALL[kernel_index];
        let params = BuildParams { max_leaf_size: leaf, parallel_cutoff: cutoff, ..BuildParams::fast() };
        let bvh = bvh::build(balls, kernel, threshold, &params).unwrap();
        bvh::validate(&bvh).map_err(TestCaseError::fail)?;
        prop_assert_eq!(bvh.input_index.len(), count);
        check_point_query(&bvh, &mut SplitMix64(seed ^ 1), 6);
    }
}

#[test]
fn degenerate_inputs_build() {
    let params = BuildParams::fast();
    // No balls.
    let empty = bvh::build(vec![], Kernel::Povray, 0.5, &params).unwrap();
    assert!(empty.nodes.is_empty());
    bvh::validate(&empty).unwrap();
    // One ball.
    let one = bvh::build(
        vec![Ball::new(Vec3::ONE, 1.0, 1.0)],
        Kernel::Povray,
        0.5,
        &params,
    )
    .unwrap();
    bvh::validate(&one).unwrap();
    assert_eq!(one.stats.leaves, 1);
    // Many coincident centers: split by count, leaves stay within the size limit.
    let same: Vec<Ball> = (0..1000)
        .map(|_| Ball::new(Vec3::splat(3.0), 1.0, 1.0))
        .collect();
    let bvh = bvh::build(same, Kernel::Wendland, 0.5, &params).unwrap();
    bvh::validate(&bvh).unwrap();
    check_point_query(&bvh, &mut SplitMix64(1), 2);
    // Tiny and huge radii together.
    let mixed = vec![
        Ball::new(Vec3::ZERO, 1e-4, 1.0),
        Ball::new(Vec3::new(1e-4, 0.0, 0.0), 1e-4, 1.0),
        Ball::new(Vec3::new(100.0, 0.0, 0.0), 1e4, 1.0),
    ];
    let bvh = bvh::build(mixed, Kernel::Cubic, 0.5, &params).unwrap();
    bvh::validate(&bvh).unwrap();
    check_point_query(&bvh, &mut SplitMix64(2), 50);
}

#[test]
fn bad_balls_and_budget_are_reported() {
    let params = BuildParams::fast();
    let nan = vec![Ball::new(Vec3::new(f32::NAN, 0.0, 0.0), 1.0, 1.0)];
    assert!(bvh::build(nan, Kernel::Povray, 0.5, &params)
        .unwrap_err()
        .to_string()
        .starts_with("ball 0: center"));
    let negative = vec![
        Ball::new(Vec3::ZERO, 1.0, 1.0),
        Ball::new(Vec3::ZERO, -2.0, 1.0),
    ];
    assert!(bvh::build(negative, Kernel::Povray, 0.5, &params)
        .unwrap_err()
        .to_string()
        .starts_with("ball 1: radius"));
    // More balls than a tiny budget holds: a clean error before anything is built.
    let dense = scene(3, 2000, 3.0, 0.0);
    let tight = BuildParams {
        memory_budget_bytes: 64 * 1024,
        ..params
    };
    let err = bvh::build(dense, Kernel::Povray, 0.5, &tight).unwrap_err();
    assert!(matches!(err, metaray::Error::MemoryBudget { .. }), "{err}");
    assert!(
        err.to_string().starts_with("2000 balls need about"),
        "{err}"
    );
}

#[test]
fn parallel_and_serial_builds_agree() {
    let balls = scene(11, 20_000, 60.0, 0.05);
    let serial = bvh::build(
        balls.clone(),
        Kernel::Povray,
        0.5,
        &BuildParams {
            parallel_cutoff: usize::MAX,
            ..BuildParams::fast()
        },
    )
    .unwrap();
    let parallel = bvh::build(
        balls,
        Kernel::Povray,
        0.5,
        &BuildParams {
            parallel_cutoff: 256,
            ..BuildParams::fast()
        },
    )
    .unwrap();
    bvh::validate(&parallel).unwrap();
    assert_eq!(serial.nodes, parallel.nodes);
    assert_eq!(serial.input_index, parallel.input_index);
    assert_eq!(serial.balls, parallel.balls);
}
