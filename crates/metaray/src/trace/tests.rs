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

/// Inside rays that cross runs of proven cells find the exit the plain sweep finds, and the
/// dense-stepping reference: in a dense SPH-like pool (POV-Ray's kernel, and the cubic spline at
/// SPH's threshold of 0.6 of the bulk), spheres and ellipsoids.
#[test]
fn inside_rays_across_proven_runs_find_the_sweeps_exit() {
    use crate::testing::workload::{dense_fluid, FLUID_THRESHOLD};
    for (kernel, ellipsoids) in [
        (Kernel::Povray, false),
        (Kernel::Cubic, false),
        (Kernel::Cubic, true),
    ] {
        let mut rng = SplitMix64(41);
        let mut balls = dense_fluid(4000, 9);
        let shapes: Vec<Ellipsoid> = if ellipsoids {
            balls
                .iter()
                .map(|b| {
                    let scales = Vec3::new(
                        rng.range(0.8, 1.25),
                        rng.range(0.8, 1.25),
                        rng.range(0.8, 1.25),
                    );
                    let scales = scales / (scales.x * scales.y * scales.z).cbrt();
                    Ellipsoid::new(
                        b.support_radius,
                        scales,
                        crate::testing::check::random_rotation(&mut rng),
                    )
                })
                .collect()
        } else {
            Vec::new()
        };
        // An ellipsoidal ball's support radius is its largest semi-axis.
        for (ball, shape) in balls.iter_mut().zip(&shapes) {
            ball.support_radius = shape.largest_semi_axis();
        }
        let threshold = match kernel {
            Kernel::Povray => FLUID_THRESHOLD,
            _ => {
                // 0.6 of the field at the pool's middle, as SPH's surface threshold.
                let bulk = crate::model::brute_force_field(
                    &balls,
                    &shapes,
                    kernel,
                    balls[balls.len() * 3 / 8].center(),
                );
                0.6 * bulk
            }
        };
        let bvh = crate::bvh::build_shaped(
            balls.clone(),
            shapes.clone(),
            kernel,
            threshold,
            &crate::bvh::BuildParams::default(),
        )
        .unwrap();
        let grid = bvh.prepare_proven_grid().expect("a still frame");
        assert!(
            grid.proven_cells > 1000,
            "{kernel:?}: {} cells",
            grid.proven_cells
        );
        let tolerance = bvh.scene_scale() * 1e-4;
        let (lower, extent) = (bvh.bounds.lower(), bvh.bounds.extent());
        crate::counts::take_counts();
        let (mut rays, mut hits) = (0, 0);
        while rays < 400 {
            let p = lower + extent * Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
            if !is_inside(&bvh, p) {
                continue;
            }
            rays += 1;
            let ray = Ray::new(p, crate::testing::check::random_direction(&mut rng));
            let fast = closest_hit(&bvh, &ray, 0.0, f32::INFINITY, true).map(|h| h.t);
            let plain = sweep_hit(&bvh, &ray, 0.0, f32::INFINITY, true, Refine::Yes);
            let far = bvh.scene_scale() * 2.0;
            let step = balls[0].support_radius * 0.02;
            let reference = reference_closest_hit(
                &bvh.balls,
                &bvh.shapes,
                kernel,
                threshold,
                &ray,
                0.0,
                far,
                step,
            );
            match (fast, plain, reference) {
                (Some(a), Some(b), Some(c)) => {
                    hits += 1;
                    assert!(
                        (a - b).abs() <= tolerance && (a - c).abs() <= tolerance,
                        "{kernel:?} {ellipsoids}: exits {a} (proven runs), {b} (sweep), {c} (reference)"
                    );
                }
                (a, b, c) => panic!("{kernel:?} {ellipsoids}: exits {a:?}, {b:?}, {c:?}"),
            }
        }
        let skipped = crate::counts::take_counts().proven_runs;
        assert!(
            hits == rays && skipped > 50,
            "{kernel:?}: {skipped} runs skipped"
        );
        // Shadow rays from outside: those that reach a proven cell are occluded at once; every
        // answer is the sweep's.
        let (mut shadows, mut occluded) = (0, 0);
        while shadows < 400 {
            let p = lower + extent * Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
            if is_inside(&bvh, p) {
                continue;
            }
            shadows += 1;
            let ray = Ray::new(p, crate::testing::check::random_direction(&mut rng));
            let far = rng.range(0.0, 2.0 * bvh.scene_scale());
            let fast = any_hit(&bvh, &ray, 0.0, far);
            let plain = sweep_hit(&bvh, &ray, 0.0, far, false, Refine::No).is_some();
            assert_eq!(
                fast, plain,
                "{kernel:?} {ellipsoids}: any_hit from {p} to {far}"
            );
            occluded += usize::from(grid.first_marked(&ray, 0.0, far).is_some());
        }
        assert!(
            occluded > 20,
            "{kernel:?}: {occluded} shadow rays met a proven cell"
        );
    }
}
