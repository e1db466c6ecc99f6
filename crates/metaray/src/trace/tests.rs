//! The sweep's unit tests.

use super::*;
use crate::random::SplitMix64;

/// `count` random balls along a ray over [0, 4], all active from −1 to 10 (about a quarter
/// negative).
fn random_active(rng: &mut SplitMix64, count: usize) -> (Vec<RayBall>, ActiveSet) {
    let balls: Vec<RayBall> = (0..count)
        .map(|_| RayBall {
            center_t: rng.range(0.0, 4.0),
            miss_sq: rng.range(0.0, 0.8),
            inv_r2: 1.0 / rng.range(0.5, 1.5).powi(2),
            strength: rng.range(-0.3, 1.0),
        })
        .collect();
    let mut active = ActiveSet::default();
    for ball in &balls {
        active.push(*ball, 10.0, first_event(ball, -1.0, 10.0));
    }
    (balls, active)
}

/// The sweep's sums over its active balls equal the ball-by-ball field and bound of the
/// same balls, in every kernel.
#[test]
fn active_sums_match_the_ball_by_ball_field() {
    fn check<L: KernelLanes>(rng: &mut SplitMix64) {
        let kernel = L::KERNEL;
        for count in [0usize, 1, 3, 7, 33] {
            let (balls, active) = random_active(rng, count);
            for _ in 0..50 {
                let t = rng.range(-0.5, 4.5);
                let slow = ray_field(kernel, &balls, t);
                let fast = active.field::<L>(t);
                assert!((slow - fast).abs() <= 1e-5, "{kernel:?}: {slow} vs {fast}");
                let (a, b) = (t, t + rng.range(0.0, 1.0));
                for starts_inside in [false, true] {
                    let bound: f32 = balls
                        .iter()
                        .map(|ball| {
                            let towards_max = (ball.strength > 0.0) != starts_inside;
                            let dt = if towards_max {
                                ball.center_t.clamp(a, b) - ball.center_t
                            } else {
                                (a - ball.center_t).abs().max((b - ball.center_t).abs())
                            };
                            ball.strength * kernel.value((dt * dt + ball.miss_sq) * ball.inv_r2)
                        })
                        .sum();
                    let cpu = segment_bound(kernel, balls.iter(), a, b, starts_inside);
                    assert!((bound - cpu).abs() <= 1e-6, "{kernel:?}: {bound} vs {cpu}");
                    let lanes = active.bound::<L>(a, b, starts_inside);
                    assert!(
                        (bound - lanes).abs() <= 1e-5,
                        "{kernel:?}: {bound} vs {lanes}"
                    );
                    // Just past the bound on either side, the test answers each way.
                    let margin = 1e-4 * (1.0 + bound.abs());
                    for (threshold, crosses) in [
                        (bound - margin, !starts_inside),
                        (bound + margin, starts_inside),
                    ] {
                        let sweep = Sweep::<L> {
                            kernel: std::marker::PhantomData,
                            threshold,
                            starts_inside,
                            tolerance: 1e-6,
                            t_min: 0.0,
                            t_max: 10.0,
                            refine: Refine::Yes,
                            active: &active,
                        };
                        assert_eq!(sweep.segment_may_cross(a, b), crosses, "{kernel:?}");
                    }
                }
            }
        }
    }
    let mut rng = SplitMix64(3);
    check::<Povray>(&mut rng);
    check::<Wyvill>(&mut rng);
    check::<Wendland>(&mut rng);
    check::<Cubic>(&mut rng);
}

/// `Sweep::segment` against its slow twin, the field sampled densely over the segment: where
/// it answers "no crossing" without sampling, no dense sample may lie past the threshold, and
/// where the dense samples cross, it must find a crossing; in every kernel, from both sides.
#[test]
fn segments_skipped_by_their_bound_hold_no_crossing() {
    fn check<L: KernelLanes>(rng: &mut SplitMix64) -> (usize, usize) {
        let kernel = L::KERNEL;
        let (mut skipped, mut crossed) = (0, 0);
        for _ in 0..400 {
            let count = 1 + (rng.next_u64() % 12) as usize;
            let (balls, active) = random_active(rng, count);
            let (a, b) = {
                let t = rng.range(0.0, 4.0);
                (t, t + rng.range(0.01, 1.5))
            };
            let threshold = rng.range(0.05, 1.5);
            for starts_inside in [false, true] {
                let sweep = Sweep::<L> {
                    kernel: std::marker::PhantomData,
                    threshold,
                    starts_inside,
                    tolerance: 1e-6,
                    t_min: -1.0,
                    t_max: 10.0,
                    refine: Refine::No,
                    active: &active,
                };
                let outside = |t: f32| ray_field(kernel, &balls, t) - threshold <= 0.0;
                // Only segments that start on the sweep's side, as the sweep makes them.
                if outside(a) == starts_inside {
                    continue;
                }
                let dense_crosses = (0..=2000)
                    .map(|i| a + (b - a) * i as f32 / 2000.0)
                    .any(|t| outside(t) == starts_inside);
                let (found, sampled) = sweep.segment(a, None, b);
                if sampled.is_none() {
                    skipped += 1;
                    assert!(
                        !dense_crosses,
                        "{kernel:?}: skipped a crossing in [{a}, {b}]"
                    );
                }
                if dense_crosses {
                    crossed += 1;
                    // A crossing dense sampling sees may still escape the bisection only when
                    // it is a sliver; these are not.
                    let width = (0..=2000)
                        .map(|i| a + (b - a) * i as f32 / 2000.0)
                        .filter(|&t| outside(t) == starts_inside)
                        .count();
                    if width > 200 {
                        assert!(found.is_some(), "{kernel:?}: missed [{a}, {b}]");
                    }
                }
            }
        }
        (skipped, crossed)
    }
    let mut rng = SplitMix64(11);
    for (k, counts) in [
        check::<Povray>(&mut rng),
        check::<Wyvill>(&mut rng),
        check::<Wendland>(&mut rng),
        check::<Cubic>(&mut rng),
    ]
    .into_iter()
    .enumerate()
    {
        // Both cases occur, so the test tests something.
        assert!(
            counts.0 > 20 && counts.1 > 20,
            "{:?}: {counts:?}",
            Kernel::ALL[k]
        );
    }
}
