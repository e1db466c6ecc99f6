//! `--stats` counting (process-wide counters, so alone in this test binary): each traced ray
//! adds the pairs before its accepted hit, as the brute-force count gives them.

use metaray::bvh::{self, BuildParams};
use metaray::kernel::Kernel;
use metaray::random::SplitMix64;
use metaray::testing::check::{random_balls, random_rays};
use metaray::trace::{
    any_hit, closest_hit, reference_ray_ball_pairs, start_counting, stop_counting,
};

#[test]
fn counting_adds_the_pairs_before_each_accepted_hit() {
    let mut rng = SplitMix64(77);
    let balls = random_balls(&mut rng, 120, 6.0, 0.5, 1.5, 0.1);
    let bvh = bvh::build(balls.clone(), Kernel::Wyvill, 0.5, &BuildParams::fast()).unwrap();
    let rays = random_rays(&mut rng, &bvh.bounds, 400);
    let mut expected = 0;
    start_counting();
    for ray in &rays {
        let hit = closest_hit(&bvh, ray, 0.0, f32::INFINITY, false);
        expected +=
            reference_ray_ball_pairs(&balls, &[], ray, 0.0, hit.map_or(f32::INFINITY, |h| h.t));
    }
    let counts = stop_counting();
    assert_eq!(counts.ray_ball_pairs, expected);
    assert!(counts.leaf_visits >= rays.len() as u64 / 2);
    // Not counting: nothing is added.
    for ray in &rays {
        any_hit(&bvh, ray, 0.0, f32::INFINITY);
    }
    assert_eq!(stop_counting().ray_ball_pairs, expected);
}
