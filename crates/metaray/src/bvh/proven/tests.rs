//! Tests of the proven cells: their bound, their walk and when a frame gets none.

use super::*;
use crate::bvh::BuildParams;
use crate::geometry::Ray;
use crate::random::SplitMix64;

/// A jittered lattice of equal balls, as SPH's bulk: every support holds about 40 centres.
fn bulk(kernel: Kernel, seed: u64) -> Bvh {
    let mut rng = SplitMix64(seed);
    let spacing = 0.05;
    let support = 0.2;
    let mut balls = Vec::new();
    for x in 0..14 {
        for y in 0..10 {
            for z in 0..12 {
                let jitter = Vec3::new(
                    rng.range(-0.2, 0.2),
                    rng.range(-0.2, 0.2),
                    rng.range(-0.2, 0.2),
                ) * spacing;
                let p = Vec3::new(x as f32, y as f32, z as f32) * spacing + jitter;
                balls.push(Ball::new(p, support, 1.0));
            }
        }
    }
    // The bulk's field: a ball's sum at the lattice's middle.
    let middle = Vec3::new(7.0, 5.0, 6.0) * spacing;
    let field: f32 = balls.iter().map(|b| b.field_at(kernel, middle)).sum();
    crate::bvh::build(balls, kernel, 0.6 * field, &BuildParams::default()).unwrap()
}

#[test]
fn marked_cells_hold_the_field_above_the_threshold() {
    for kernel in Kernel::ALL {
        let bvh = bulk(kernel, 7);
        let grid = ProvenGrid::build(&bvh);
        assert!(
            grid.proven_cells > 1000,
            "{kernel:?}: only {} cells proven",
            grid.proven_cells
        );
        let mut rng = SplitMix64(11);
        let (lower, extent) = (bvh.bounds.lower(), bvh.bounds.extent());
        let mut checked = 0;
        for _ in 0..200_000 {
            let p = lower + extent * Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
            if grid.proves_inside(p) {
                checked += 1;
                let field = crate::model::brute_force_field(&bvh.balls, &[], kernel, p);
                assert!(
                    field > bvh.threshold,
                    "{kernel:?}: {field} at {p} in a proven cell, threshold {}",
                    bvh.threshold
                );
            }
        }
        assert!(checked > 1000, "{kernel:?}: {checked} points checked");
    }
}

#[test]
fn runs_are_marked_cells_along_the_ray() {
    let bvh = bulk(Kernel::Cubic, 3);
    let grid = ProvenGrid::build(&bvh);
    let mut rng = SplitMix64(5);
    let center = bvh.bounds.center();
    let mut runs = 0;
    for _ in 0..500 {
        let direction = crate::testing::check::random_direction(&mut rng);
        let ray = Ray::new(center - direction * 2.0, direction);
        let mut from = 0.0;
        while let Some((enter, leave)) = grid.next_run(&ray, from, 10.0) {
            runs += 1;
            assert!(enter >= from && leave > enter && leave - enter >= grid.min_run);
            // Every point of the run lies in a marked cell (away from the cells' faces,
            // where rounding decides between two cells).
            for s in 1..32 {
                let t = enter + (leave - enter) * s as f32 / 32.0;
                let p = ray.at(t);
                let local = (p - grid.origin) / grid.cell;
                let fraction = local - local.floor();
                if fraction.min_element() > 1e-3 && fraction.max_element() < 1.0 - 1e-3 {
                    assert!(grid.proves_inside(p), "unmarked {p} in a run");
                }
            }
            from = leave;
        }
    }
    assert!(runs > 100, "{runs} runs");
}

#[test]
fn walks_cover_the_ray_in_order_with_each_cells_mark() {
    let bvh = bulk(Kernel::Cubic, 4);
    let grid = ProvenGrid::build(&bvh);
    assert!(grid.bricks.contains(&Brick::All) && grid.bricks.contains(&Brick::Some));
    let mut rng = SplitMix64(6);
    let center = bvh.bounds.center();
    let (mut checked, mut uniform) = (0, 0);
    for _ in 0..300 {
        let direction = crate::testing::check::random_direction(&mut rng);
        let ray = Ray::new(center - direction * 2.0, direction);
        let Some(walk) = grid.walk(&ray, 0.0, 10.0) else {
            continue;
        };
        let mut previous: Option<f32> = None;
        for (enter, leave, marked) in walk {
            assert!(leave >= enter);
            if let Some(p) = previous {
                assert!((enter - p).abs() <= 1e-5, "a gap from {p} to {enter}");
            }
            previous = Some(leave);
            uniform += usize::from(leave - enter > 1.5 * grid.cell);
            // Points well inside the stretch lie in cells of its mark.
            for s in 1..8 {
                let p = ray.at(enter + (leave - enter) * s as f32 / 8.0);
                let local = (p - grid.origin) / grid.cell;
                let fraction = local - local.floor();
                if fraction.min_element() > 1e-3 && fraction.max_element() < 1.0 - 1e-3 {
                    assert_eq!(grid.proves_inside(p), marked, "at {p}");
                    checked += 1;
                }
            }
        }
    }
    assert!(
        checked > 1000 && uniform > 100,
        "{checked} points, {uniform} whole bricks"
    );
}

#[test]
fn sparse_or_wide_frames_get_no_grid() {
    let balls = vec![Ball::new(Vec3::ZERO, 1.0, 1.0)];
    let bvh = crate::bvh::build(balls, Kernel::Cubic, 0.5, &BuildParams::default()).unwrap();
    assert!(ProvenGrid::build(&bvh).is_empty());
    let far: Vec<Ball> = (0..100)
        .map(|i| Ball::new(Vec3::splat(i as f32 * 1000.0), 0.01, 1.0))
        .collect();
    let bvh = crate::bvh::build(far, Kernel::Cubic, 0.5, &BuildParams::default()).unwrap();
    assert!(ProvenGrid::build(&bvh).is_empty());
}

#[test]
fn envelopes_bound_the_curvature_beyond_each_step() {
    for kernel in Kernel::ALL {
        let envelope = curvature_envelope(kernel);
        for i in 0..10_000 {
            let x = i as f64 / 10_000.0;
            for later in [x, (x + 0.01).min(1.0), (x + 0.3).min(1.0)] {
                assert!(
                    f64::from(envelope.at((x * x) as f32)) >= kernel.curvature(later),
                    "{kernel:?}: envelope at {x} under the curvature at {later}"
                );
            }
        }
    }
}
