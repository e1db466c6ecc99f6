//! BVH structure and the duplicates invariant on seeded random scenes.

use glam::Vec3;
use metaray::bvh::{self, BuildParams, Bvh};
use metaray::check::random_balls;
use metaray::kernel::Kernel;
use metaray::model::{brute_force_field, Ball};
use metaray::scene::SplitMix64;
use metaray::trace::leaf_field;
use proptest::prelude::*;

/// At random points inside each leaf's own supports, the leaf's own + duplicates field equals the
/// brute-force field over all balls (relative 1e-5 of the summed magnitudes). With the MCS test on,
/// a dropped ball may be missing only where both fields are below the threshold.
fn check_field_invariant(bvh: &Bvh, rng: &mut SplitMix64, points_per_ball: usize, exact: bool) {
    for node in bvh.nodes.iter().filter(|n| n.is_leaf()) {
        for &own in bvh.own_refs(node) {
            let ball = bvh.balls[own as usize];
            for _ in 0..points_per_ball {
                let direction = metaray::check::random_direction(rng);
                let p =
                    ball.center() + direction * ball.support_radius * rng.next_f32().cbrt() * 0.999;
                let leaf = leaf_field(bvh, node, p);
                let full = brute_force_field(&bvh.balls, bvh.kernel, p);
                let magnitude: f32 = bvh
                    .balls
                    .iter()
                    .map(|b| b.field_at(bvh.kernel, p).abs())
                    .sum();
                let equal = (leaf - full).abs() <= 1e-5 * magnitude.max(1e-6);
                let both_below = leaf < bvh.threshold && full < bvh.threshold;
                assert!(
                    equal || (!exact && both_below),
                    "leaf field {leaf} vs brute force {full} at {p} (threshold {})",
                    bvh.threshold
                );
            }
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
        for cull_mcs in [false, true] {
            let params = BuildParams { max_leaf_size: leaf, parallel_cutoff: cutoff, cull_mcs, ..BuildParams::fast() };
            let bvh = bvh::build(balls.clone(), kernel, threshold, &params).unwrap();
            bvh::validate(&bvh).map_err(TestCaseError::fail)?;
            prop_assert_eq!(bvh.stats.own_refs, count);
            check_field_invariant(&bvh, &mut SplitMix64(seed ^ 1), 6, !cull_mcs);
        }
    }
}

#[test]
fn mcs_drops_some_balls_but_never_changes_inside() {
    // Sparse, weak balls: the MCS test has room to work.
    let mut rng = SplitMix64(5);
    let mut balls = random_balls(&mut rng, 400, 20.0, 0.8, 1.6, 0.0);
    for b in balls.iter_mut().step_by(2) {
        b.strength = 0.3;
    }
    let plain = bvh::build(
        balls.clone(),
        Kernel::Povray,
        0.8,
        &BuildParams {
            cull_mcs: false,
            ..BuildParams::fast()
        },
    )
    .unwrap();
    let culled = bvh::build(balls, Kernel::Povray, 0.8, &BuildParams::fast()).unwrap();
    assert!(
        culled.stats.duplicate_refs < plain.stats.duplicate_refs,
        "MCS culled nothing"
    );
    check_field_invariant(&culled, &mut rng, 20, false);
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
    check_field_invariant(&bvh, &mut SplitMix64(1), 2, false);
    // Tiny and huge radii together.
    let mixed = vec![
        Ball::new(Vec3::ZERO, 1e-4, 1.0),
        Ball::new(Vec3::new(1e-4, 0.0, 0.0), 1e-4, 1.0),
        Ball::new(Vec3::new(100.0, 0.0, 0.0), 1e4, 1.0),
    ];
    let bvh = bvh::build(mixed, Kernel::Cubic, 0.5, &params).unwrap();
    bvh::validate(&bvh).unwrap();
    check_field_invariant(&bvh, &mut SplitMix64(2), 50, false);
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
    // Densely overlapping balls with a tiny budget: a clean error, not an abort.
    let dense = scene(3, 2000, 3.0, 0.0);
    let tight = BuildParams {
        memory_budget_bytes: 64 * 1024,
        ..params
    };
    let err = bvh::build(dense, Kernel::Povray, 0.5, &tight).unwrap_err();
    assert!(matches!(err, metaray::Error::MemoryBudget { .. }), "{err}");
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
    // The same duplicates per leaf; their order may differ (the serial build partitions a
    // sibling's balls before listing them).
    let sorted_refs = |bvh: &Bvh| -> Vec<Vec<u32>> {
        bvh.nodes
            .iter()
            .filter(|n| n.is_leaf())
            .map(|n| {
                let mut refs = bvh.all_refs(n).to_vec();
                refs[n.own_count()..].sort_unstable();
                refs
            })
            .collect()
    };
    assert!(
        sorted_refs(&serial) == sorted_refs(&parallel),
        "leaf lists differ"
    );
}
