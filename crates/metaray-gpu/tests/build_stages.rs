//! The first stages of a BVH build on the device against their CPU twins: the radix sort
//! against a stable CPU sort (random keys, many equal keys, odd sizes), the prefix sum against a
//! running sum, and the centers' bounds and Morton codes against `morton::reference_codes`.
//! Runs on whatever adapter there is (llvmpipe in CI), as the parity tests do.

use metaray::random::SplitMix64;
use metaray::testing::check::random_balls;
use metaray_gpu::morton::{reference_codes, MortonCodes};
use metaray_gpu::sort::RadixSort;
use metaray_gpu::{AdapterChoice, GpuContext};

/// The tests share one device; they take turns, so that one test's device error or mapping
/// cannot land in another's.
fn turn() -> std::sync::MutexGuard<'static, ()> {
    static TURN: std::sync::Mutex<()> = std::sync::Mutex::new(());
    TURN.lock().unwrap_or_else(|e| e.into_inner())
}

fn context() -> Option<&'static GpuContext> {
    static CONTEXT: std::sync::OnceLock<Option<GpuContext>> = std::sync::OnceLock::new();
    CONTEXT
        .get_or_init(|| match GpuContext::new(AdapterChoice::Any) {
            Ok(ctx) => Some(ctx),
            Err(e) if std::env::var_os("METARAY_REQUIRE_GPU").is_none() => {
                eprintln!("skipped: {e}");
                None
            }
            Err(e) => panic!("METARAY_REQUIRE_GPU is set but {e}"),
        })
        .as_ref()
}

/// The `i`-th key of a test's keys.
type KeyOf = dyn Fn(&mut SplitMix64, usize) -> u32;

#[test]
fn the_radix_sort_is_a_stable_sort_by_key() {
    let _turn = turn();
    let Some(ctx) = context() else { return };
    let sort = RadixSort::new(ctx).unwrap();
    let mut rng = SplitMix64(7);
    for size in [0usize, 1, 2, 255, 256, 1023, 1024, 1025, 4097, 70_001] {
        let keyings: [(&str, Box<KeyOf>); 4] = [
            ("random", Box::new(|r, _| r.next_u64() as u32)),
            (
                "few distinct",
                Box::new(|r, _| (r.next_u64() % 5) as u32 * 0x0101_0101),
            ),
            ("equal", Box::new(|_, _| 0xdead_beef)),
            ("descending", Box::new(|_, i| u32::MAX - i as u32 * 3)),
        ];
        for (name, key) in keyings {
            let keys: Vec<u32> = (0..size).map(|i| key(&mut rng, i)).collect();
            let values: Vec<u32> = (0..size as u32).collect();
            let (sorted_keys, sorted_values) = sort.sort_pairs(ctx, &keys, &values).unwrap();
            let mut expected: Vec<(u32, u32)> = keys.iter().copied().zip(values).collect();
            expected.sort_by_key(|&(k, _)| k);
            let (expected_keys, expected_values): (Vec<u32>, Vec<u32>) =
                expected.into_iter().unzip();
            assert_eq!(sorted_keys, expected_keys, "{name}, {size} keys");
            // Equal keys keep their input order: the values (input positions) match too.
            assert_eq!(
                sorted_values, expected_values,
                "{name}, {size} keys: not stable"
            );
        }
    }
}

#[test]
fn the_prefix_sum_is_exclusive() {
    let _turn = turn();
    let Some(ctx) = context() else { return };
    let sort = RadixSort::new(ctx).unwrap();
    let mut rng = SplitMix64(11);
    for size in [0usize, 1, 255, 256, 257, 1000, 70_000] {
        let values: Vec<u32> = (0..size).map(|_| (rng.next_u64() % 100) as u32).collect();
        let expected: Vec<u32> = values
            .iter()
            .scan(0u32, |running, &v| {
                let before = *running;
                *running += v;
                Some(before)
            })
            .collect();
        assert_eq!(
            sort.exclusive_scan(ctx, &values).unwrap(),
            expected,
            "{size} values"
        );
    }
}

#[test]
fn morton_codes_match_the_cpu_code_for_code() {
    let _turn = turn();
    let Some(ctx) = context() else { return };
    let morton = MortonCodes::new(ctx).unwrap();
    let mut rng = SplitMix64(5);
    for (count, spread) in [(1usize, 1.0f32), (3, 0.0), (1000, 10.0), (20_000, 0.5)] {
        let mut balls = random_balls(&mut rng, count, spread, 0.1, 0.5, 0.1);
        if spread == 0.0 {
            // All centers in one plane: a flat axis maps to cell 0.
            for ball in &mut balls {
                ball.center[1] = 2.5;
            }
        }
        let coded = morton.compute(ctx, &balls).unwrap();
        let (low, high, codes) = reference_codes(&balls);
        assert_eq!((coded.low, coded.high), (low, high), "{count} balls");
        assert_eq!(coded.codes, codes, "{count} balls");
        assert_eq!(coded.indices, (0..count as u32).collect::<Vec<_>>());
        assert!(codes.iter().all(|&c| c < 1 << 30));
    }
    assert!(morton.compute(ctx, &[]).unwrap().codes.is_empty());
    // Sorted by code, the balls come in Z order: codes never decrease.
    let balls = random_balls(&mut rng, 5000, 4.0, 0.1, 0.5, 0.1);
    let coded = morton.compute(ctx, &balls).unwrap();
    let sort = RadixSort::new(ctx).unwrap();
    let (keys, order) = sort.sort_pairs(ctx, &coded.codes, &coded.indices).unwrap();
    assert!(keys.windows(2).all(|w| w[0] <= w[1]));
    let mut seen = order.clone();
    seen.sort_unstable();
    assert_eq!(
        seen,
        (0..5000).collect::<Vec<u32>>(),
        "a permutation of the balls"
    );
}

/// The device's tree in the CPU's format: `validate` accepts it, the field at random points from
/// its leaves equals the brute-force field, and the CPU tracer draws the same mask on it as on
/// the CPU's tree.
#[test]
fn the_device_builds_the_cpus_format() {
    use glam::Vec3;
    use metaray::backend::Backend;
    use metaray::bvh::{validate, BuildParams};
    use metaray::frame::{Aov, FrameImage, RenderSettings};
    use metaray::kernel::Kernel;
    use metaray::model::{brute_force_field, Ball};
    use metaray::render::CpuBackend;
    use metaray::scene::Scene;
    use metaray::trace::surface_sample;
    use metaray_gpu::build::GpuBuilder;
    let _turn = turn();
    let Some(ctx) = context() else { return };
    let builder = GpuBuilder::new(ctx).unwrap();
    let mut rng = SplitMix64(17);
    let coincident = vec![Ball::new(Vec3::new(1.0, 2.0, 3.0), 0.5, 1.0); 40];
    let scenes: Vec<(&str, Vec<Ball>, usize)> = vec![
        (
            "one ball",
            random_balls(&mut rng, 1, 1.0, 0.2, 0.5, 0.0),
            12,
        ),
        (
            "two balls",
            random_balls(&mut rng, 2, 1.0, 0.2, 0.5, 0.0),
            1,
        ),
        ("coincident", coincident, 12),
        (
            "sparse",
            random_balls(&mut rng, 3000, 20.0, 0.2, 0.8, 0.1),
            12,
        ),
        (
            "sparse, leaves of 1",
            random_balls(&mut rng, 500, 5.0, 0.2, 0.8, 0.1),
            1,
        ),
        (
            "dense fluid",
            metaray::testing::workload::dense_fluid(4000, 3),
            16,
        ),
        ("molecule", metaray::testing::workload::molecule(3000, 4), 4),
    ];
    for (name, balls, leaf_size) in scenes {
        let kernel = Kernel::Povray;
        let bvh = builder
            .build(ctx, balls.clone(), kernel, 0.5, leaf_size)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        validate(&bvh).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(bvh.balls.len(), balls.len(), "{name}");
        assert!(
            bvh.nodes
                .iter()
                .all(|n| !n.is_leaf() || n.ball_count() <= leaf_size),
            "{name}: a leaf holds more than {leaf_size}"
        );
        for _ in 0..200 {
            let b = &balls[(rng.next_u64() % balls.len() as u64) as usize];
            let p = b.center()
                + Vec3::new(
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                ) * b.support_radius;
            let fast = surface_sample(&bvh, p).value;
            let slow = brute_force_field(&balls, &[], kernel, p);
            assert!(
                (fast - slow).abs() <= 1e-4 * slow.abs().max(1.0),
                "{name}: {fast} vs {slow}"
            );
        }
        let cpu_tree =
            metaray::bvh::build(balls.clone(), kernel, 0.5, &BuildParams::fast()).unwrap();
        let scene = Scene::around(balls, kernel, 0.5, 4.0 / 3.0);
        let mut settings = RenderSettings::new(48, 36);
        settings.aov = Some(Aov::Mask);
        let mask = |tree| match CpuBackend
            .render_frame(&scene, tree, &settings, &|_| {})
            .unwrap()
            .image
        {
            FrameImage::Mask(mask) => mask,
            _ => unreachable!(),
        };
        let (on_gpu_tree, on_cpu_tree) = (mask(&bvh), mask(&cpu_tree));
        let differing = on_gpu_tree
            .iter()
            .zip(&on_cpu_tree)
            .filter(|(a, b)| a != b)
            .count();
        assert!(differing <= 1, "{name}: {differing} mask pixels differ");
        eprintln!(
            "{name}: {} nodes, depth {}, SAH {:.1} (CPU build: {:.1})",
            bvh.stats.nodes, bvh.stats.depth, bvh.stats.sah_cost, cpu_tree.stats.sah_cost
        );
    }
}

/// A build past what the device dispatches, sorts or binds is refused before anything is
/// dispatched, with the limit named (checked by count: such a scene would need gigabytes here).
#[test]
fn builds_past_the_devices_limits_are_refused_with_the_limit_named() {
    use metaray_gpu::build::GpuBuilder;
    let _turn = turn();
    let Some(ctx) = context() else { return };
    let builder = GpuBuilder::new(ctx).unwrap();
    assert!(builder.check(ctx, 1_000_000, 12).is_ok());
    // The most balls each limit allows: the nodes' buffer (32 × (2n − 1) bytes) in one
    // binding, the per-ball passes in one dispatch, the keys in one sort.
    let by_binding = (ctx.max_binding_bytes() / 32).div_ceil(2) as usize;
    let by_dispatch = ctx.limits().max_compute_workgroups_per_dimension as usize * 256;
    let by_sort = RadixSort::max_keys(ctx) as usize;
    for count in [by_binding + 1, by_dispatch + 1, by_sort + 1] {
        let err = builder
            .check(ctx, count, 12)
            .expect_err("a build past the device's limits must be refused");
        assert!(matches!(err, metaray::Error::Device { .. }), "{err}");
        // Checked in this order: the first limit the count passes is the one named.
        let named = if count > by_binding {
            "bytes the device binds"
        } else if count > by_dispatch {
            "more than one dispatch"
        } else {
            "more than one device sort takes"
        };
        let message = err.to_string();
        println!("{count} balls: {message}");
        assert!(message.contains(named), "{count} balls: {message}");
    }
    let err = builder.check(ctx, 100, 17).expect_err("leaves of 17");
    assert!(err.to_string().contains("max_leaf_size"), "{err}");
}
