//! Ellipsoidal balls: the sweep against dense stepping on the brute-force field over random
//! rotated ellipsoids in every kernel, the tree's exact boxes, the isotropic map against the
//! sphere, and the anisotropy pass (Yu & Turk) on a fluid at rest.

use glam::{Mat3, Quat, Vec3};
use metaray::bvh::{self, BuildParams};
use metaray::geometry::Ray;
use metaray::kernel::Kernel;
use metaray::model::brute_force_field;
use metaray::model::{Ball, BallSet, Ellipsoid};
use metaray::random::SplitMix64;
use metaray::testing::check::{random_ellipsoids, random_rays};
use metaray::trace::{closest_hit, reference_closest_hit};

/// Each ray traced by the sweep and by dense stepping (step 2e-3) on the brute-force field over
/// every ball. Where they differ, the first crossing of the two is looked at finely: the sweep
/// may pass a graze (the field rising above the threshold by less than 1 % of it over a stretch
/// shorter than an eighth of the segment between two events, [`metaray::trace::GAP_DEPTH`]), as it
/// does over spheres; any other difference fails.
#[test]
fn the_sweep_agrees_with_dense_stepping_over_rotated_ellipsoids_in_every_kernel() {
    let threshold = 0.5;
    for (seed, kernel) in Kernel::ALL.into_iter().enumerate() {
        let mut rng = SplitMix64(40 + seed as u64);
        let set = random_ellipsoids(&mut rng, 60, 6.0, 0.6, 1.4, 0.15);
        let bvh = bvh::build_shaped(
            set.balls,
            set.shapes,
            kernel,
            threshold,
            &BuildParams::fast(),
        )
        .unwrap();
        bvh::validate(&bvh).unwrap();
        let rays = random_rays(&mut rng, &bvh.bounds, 1500);
        let excess = |ray: &Ray, t: f32| {
            brute_force_field(&bvh.balls, &bvh.shapes, kernel, ray.at(t)) - threshold
        };
        let (mut hits, mut grazes) = (0, 0);
        for ray in &rays {
            let inside = excess(ray, 0.0) > 0.0;
            let Some((enter, exit)) = bvh.bounds.ray_interval(ray, 0.0, 1e4) else {
                continue;
            };
            let reference = reference_closest_hit(
                &bvh.balls,
                &bvh.shapes,
                kernel,
                threshold,
                ray,
                enter,
                exit,
                2e-3,
            );
            let fast = closest_hit(&bvh, ray, 0.0, f32::INFINITY, inside).map(|h| h.t);
            hits += usize::from(reference.is_some());
            let first = match (fast, reference) {
                (Some(a), Some(b)) if (a - b).abs() <= 2e-3 => continue,
                (None, None) => continue,
                (a, b) => a.unwrap_or(f32::INFINITY).min(b.unwrap_or(f32::INFINITY)),
            };
            // The field beyond the first crossing, until it comes back.
            let side = |g: f32| (g > 0.0) != inside;
            let mut peak = 0.0f32;
            let mut t = first + 1e-4;
            while t < exit && side(excess(ray, t)) {
                peak = peak.max(excess(ray, t).abs());
                t += 1e-4;
            }
            assert!(
                peak < 0.01 * threshold,
                "{kernel:?}: the sweep says {fast:?}, dense stepping {reference:?}; the field passes the threshold by {peak} after {first}"
            );
            grazes += 1;
        }
        println!("{kernel:?}: {hits} hits, {grazes} grazes passed");
        assert!(hits > 200, "{kernel:?}: {hits} hits");
        assert!(grazes <= 3, "{kernel:?}: {grazes} grazes");
    }
}

#[test]
fn the_trees_boxes_are_the_ellipsoids_exact_boxes() {
    let mut rng = SplitMix64(5);
    let set = random_ellipsoids(&mut rng, 200, 10.0, 0.5, 1.5, 0.0);
    let bvh = bvh::build_shaped(
        set.balls,
        set.shapes,
        Kernel::Wyvill,
        0.5,
        &BuildParams::fast(),
    )
    .unwrap();
    bvh::validate(&bvh).unwrap();
    for node in bvh.nodes.iter().filter(|n| n.is_leaf()) {
        let first = node.first as usize;
        let mut min = Vec3::INFINITY;
        let mut max = Vec3::NEG_INFINITY;
        for k in first..first + node.ball_count() {
            let half = bvh.shapes[k].half_extents();
            let c = bvh.balls[k].center();
            min = min.min(c - half);
            max = max.max(c + half);
        }
        assert!(
            (Vec3::from_array(node.bounds_min) - min)
                .abs()
                .max_element()
                < 1e-4
        );
        assert!(
            (Vec3::from_array(node.bounds_max) - max)
                .abs()
                .max_element()
                < 1e-4
        );
    }
}

/// The tree's point query (four of a leaf's ellipsoids at a time, from their lanes) finds at
/// points in and around every support exactly the balls whose maps put the point inside, as a
/// loop over every ball finds them; leaves of every size, partial chunks of four included.
#[test]
fn the_point_query_finds_the_ellipsoids_holding_a_point() {
    let mut rng = SplitMix64(12);
    for max_leaf in [1, 3, 5, 12] {
        let set = random_ellipsoids(&mut rng, 300, 6.0, 0.4, 1.2, 0.0);
        let params = BuildParams {
            max_leaf_size: max_leaf,
            ..BuildParams::fast()
        };
        let bvh = bvh::build_shaped(set.balls, set.shapes, Kernel::Wyvill, 0.5, &params).unwrap();
        let mut held = 0;
        for ball in &bvh.balls {
            for _ in 0..8 {
                let direction = metaray::testing::check::random_direction(&mut rng);
                let reach = ball.support_radius * rng.next_f32().cbrt() * 1.1;
                let p = ball.center() + direction * reach;
                let mut found = Vec::new();
                bvh.for_each_ball_at(p, |i| found.push(i));
                found.sort_unstable();
                let expected: Vec<u32> = (0..bvh.balls.len() as u32)
                    .filter(|&i| {
                        let b = &bvh.balls[i as usize];
                        bvh.shapes[i as usize].q(p - b.center()) < 1.0
                    })
                    .collect();
                assert_eq!(found, expected, "leaves of up to {max_leaf}: at {p}");
                held += found.len();
            }
        }
        assert!(
            held > 1000,
            "leaves of up to {max_leaf}: {held} balls held points"
        );
    }
}

#[test]
fn a_unit_map_traces_as_the_sphere_it_is() {
    let mut rng = SplitMix64(9);
    let balls = metaray::testing::check::random_balls(&mut rng, 80, 6.0, 0.6, 1.4, 0.1);
    let shapes: Vec<Ellipsoid> = balls
        .iter()
        .map(|b| Ellipsoid::from_axes(b.support_radius, Vec3::ONE, Mat3::IDENTITY))
        .collect();
    let spheres = bvh::build(balls.clone(), Kernel::Povray, 0.5, &BuildParams::fast()).unwrap();
    let mapped =
        bvh::build_shaped(balls, shapes, Kernel::Povray, 0.5, &BuildParams::fast()).unwrap();
    let rays = random_rays(&mut rng, &spheres.bounds, 800);
    let mut hits = 0;
    for ray in &rays {
        let a = closest_hit(&spheres, ray, 0.0, f32::INFINITY, false).map(|h| h.t);
        let b = closest_hit(&mapped, ray, 0.0, f32::INFINITY, false).map(|h| h.t);
        match (a, b) {
            (Some(a), Some(b)) => {
                hits += 1;
                assert!((a - b).abs() < 1e-3, "{a} against {b}");
            }
            (None, None) => {}
            other => panic!("{other:?}"),
        }
    }
    assert!(hits > 200);
}

#[test]
fn an_ellipsoid_is_hit_where_its_closed_form_says() {
    // One ball: strength 1, threshold 0.5 with the povray kernel (1 − q)²: the surface is at
    // q = 1 − √0.5 on the ellipsoid with semi-axes R·s.
    let rotation = Quat::from_rotation_z(0.4) * Quat::from_rotation_x(0.9);
    let (radius, scales) = (2.0, Vec3::new(1.5, 0.5, 1.0));
    let shape = Ellipsoid::new(radius, scales, rotation);
    let ball = Ball::new(Vec3::ZERO, shape.largest_semi_axis(), 1.0);
    let bvh = bvh::build_shaped(
        vec![ball],
        vec![shape],
        Kernel::Povray,
        0.5,
        &BuildParams::fast(),
    )
    .unwrap();
    let q_surface = 1.0 - 0.5f32.sqrt();
    let axes = Mat3::from_quat(rotation);
    for k in 0..3 {
        // Along the ball's own axis k, from outside towards the centre.
        let axis = axes.col(k);
        let ray = Ray::new(axis * 10.0, -axis);
        let hit = closest_hit(&bvh, &ray, 0.0, f32::INFINITY, false).unwrap();
        let expected = 10.0 - radius * scales[k] * q_surface.sqrt();
        assert!(
            (hit.t - expected).abs() < 1e-4,
            "axis {k}: {} against {expected}",
            hit.t
        );
    }
}

#[test]
fn ball_sets_reject_bad_maps() {
    let ball = Ball::new(Vec3::ZERO, 1.0, 1.0);
    let set = BallSet {
        balls: vec![ball, ball],
        shapes: vec![Ellipsoid::new(1.0, Vec3::ONE, Quat::IDENTITY)],
        velocities: Vec::new(),
    };
    let e = set.validate().unwrap_err().to_string();
    assert!(e.contains("2 balls") && e.contains("not 1"), "{e}");
    let mut bad = Ellipsoid::new(1.0, Vec3::ONE, Quat::IDENTITY);
    bad.to_unit[1][1] = f32::NAN;
    let set = BallSet {
        balls: vec![ball],
        shapes: vec![bad],
        velocities: Vec::new(),
    };
    assert!(set.validate().unwrap_err().to_string().contains("ball 0"));
}

/// A fluid at rest: a jittered lattice at spacing 2r in a box, in splashsurf's units (support
/// 4r, the cubic kernel, threshold 0.6 of the rest field). Vertical rays over the middle of its
/// top face hit the surface; the RMS angle of the surface normals there from vertical is at
/// least 3× smaller with Yu & Turk's kernels than with isotropic ones.
#[test]
fn anisotropic_kernels_flatten_the_top_of_a_fluid_at_rest() {
    use metaray::model::anisotropy::{anisotropic_kernels, AnisotropyParams, Watch};
    let r = 0.05f32;
    let spacing = 2.0 * r;
    let support = 4.0 * r;
    let (nx, ny, nz) = (16, 6, 16);
    let mut rng = SplitMix64(77);
    let mut balls = Vec::new();
    for i in 0..nx {
        for j in 0..ny {
            for k in 0..nz {
                let jitter = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) - 0.5;
                let p = Vec3::new(i as f32, j as f32, k as f32) * spacing + jitter * (0.4 * r);
                balls.push(Ball::new(p, support, 1.0));
            }
        }
    }
    let threshold = 0.6 * metaray::job::rest_field(Kernel::Cubic, support, spacing);
    let iso = bvh::build(
        balls.clone(),
        Kernel::Cubic,
        threshold,
        &BuildParams::fast(),
    )
    .unwrap();
    let (stretched, shapes) =
        anisotropic_kernels(&balls, &AnisotropyParams::default(), Watch::none()).unwrap();
    let aniso = bvh::build_shaped(
        stretched,
        shapes,
        Kernel::Cubic,
        threshold,
        &BuildParams::fast(),
    )
    .unwrap();
    let top = (ny - 1) as f32 * spacing + 2.0;
    let rms_angle = |tree: &metaray::bvh::Bvh| {
        let (mut sum, mut count) = (0.0f64, 0usize);
        let (lo, hi) = (0.3 * nx as f32 * spacing, 0.6 * nx as f32 * spacing);
        for a in 0..40 {
            for b in 0..40 {
                let x = lo + (hi - lo) * (a as f32 + 0.5) / 40.0;
                let z = lo + (hi - lo) * (b as f32 + 0.5) / 40.0;
                let ray = Ray::new(Vec3::new(x, top, z), Vec3::NEG_Y);
                let hit = closest_hit(tree, &ray, 0.0, f32::INFINITY, false).expect("the top face");
                let normal = -metaray::trace::surface_sample(tree, ray.at(hit.t))
                    .gradient
                    .normalize();
                let angle = normal.dot(Vec3::Y).clamp(-1.0, 1.0).acos() as f64;
                sum += angle * angle;
                count += 1;
            }
        }
        (sum / count as f64).sqrt()
    };
    let (iso_angle, aniso_angle) = (rms_angle(&iso), rms_angle(&aniso));
    println!(
        "RMS normal angle from vertical: isotropic {:.2}°, anisotropic {:.2}° ({:.1}× flatter)",
        iso_angle.to_degrees(),
        aniso_angle.to_degrees(),
        iso_angle / aniso_angle
    );
    assert!(
        iso_angle > 3.0 * aniso_angle,
        "{iso_angle} against {aniso_angle}"
    );
}
