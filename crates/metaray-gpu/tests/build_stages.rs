//! The first stages of a BVH build on the device against their CPU twins: the radix sort
//! against a stable CPU sort (random keys, many equal keys, odd sizes), the prefix sum against a
//! running sum, and the centers' bounds and Morton codes against `morton::reference_codes`.
//! Runs on whatever adapter there is (llvmpipe in CI), as the parity tests do.

use metaray::check::random_balls;
use metaray::scene::SplitMix64;
use metaray_gpu::morton::{reference_codes, MortonCodes};
use metaray_gpu::sort::RadixSort;
use metaray_gpu::{AdapterChoice, GpuContext};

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
