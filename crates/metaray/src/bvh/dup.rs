//! Which balls a leaf must duplicate, and the conservative tests that drop the others.
//!
//! A leaf's list must make the field exact wherever its own balls can produce surface, that is
//! inside the union `U` of its own supports. Two tests cut the candidates handed down the tree:
//!
//! 1. **Sphere–sphere**: a ball whose support does not overlap the support of any own ball is
//!    zero everywhere in `U`, so it changes nothing there. (Interior nodes apply the cheaper
//!    sphere–box version of this test against the child's box, which contains `U`.)
//! 2. **Maximum combined spheres** (the paper's MCS test): a candidate `d` only changes the field
//!    inside its own support `S_d`. If even the largest value the *combined* field could take
//!    anywhere in `S_d` stays below the threshold `T`, no point of `S_d` is inside the surface,
//!    with or without `d` — so dropping `d` cannot move the surface. The bound sums, over every
//!    positive ball `k` of the leaf (own and candidates, before culling), the largest value `k`
//!    alone takes in `S_d`: `s_k·K((|c_k − c_d| − R_d)₊² / R_k²)`, since all kernels decrease with
//!    distance. Every ball that is non-zero at a point of `S_d ∩ U` overlaps an own support and
//!    so is among those candidates; a sum of per-ball maxima bounds the maximum of the sum.
//!
//! Consequently, inside `U` the leaf field equals the full field exactly, except at points where
//! both are below `T` (where only a dropped candidate's contribution is missing): inside/outside is
//! never changed, which is what the tests check.

use super::BallRef;
use crate::kernel::Kernel;
use crate::model::Ball;

/// Upper bound on the combined field of `neighbours` anywhere inside the support of `ball`.
///
/// The sum only grows, so it stops as soon as it reaches `stop_at` (pass infinity for the full
/// bound): the culling test only asks whether the bound reaches the threshold, and in dense
/// scenes the first terms already do.
pub fn max_field_in_support(
    kernel: Kernel,
    ball: &BallRef,
    neighbours: &[BallRef],
    stop_at: f32,
) -> f32 {
    let mut bound = 0.0;
    for other in neighbours {
        if bound >= stop_at {
            break;
        }
        bound += max_term_in_support(kernel, ball, other);
    }
    bound
}

/// The largest value `other` alone takes inside the support of `ball` (0 for negative balls,
/// which can only lower the field).
#[inline]
fn max_term_in_support(kernel: Kernel, ball: &BallRef, other: &BallRef) -> f32 {
    if other.strength <= 0.0 {
        return 0.0;
    }
    let gap = ((other.center - ball.center).length() - ball.radius).max(0.0);
    other.strength * kernel.value(gap * gap / (other.radius * other.radius))
}

/// [`max_field_in_support`] of `candidates[i]` over `own` and all `candidates`, summed nearest
/// first: the own balls, then the candidates outward from `i` in their (Morton) order, where the
/// largest terms are. Most candidates of dense data are kept, and this order proves it after a
/// few terms instead of hundreds; a candidate that is dropped still sums every term.
fn max_field_nearest_first(
    kernel: Kernel,
    own: &[BallRef],
    candidates: &[BallRef],
    i: usize,
    stop_at: f32,
) -> f32 {
    let ball = &candidates[i];
    let mut bound = max_term_in_support(kernel, ball, ball);
    for other in own {
        if bound >= stop_at {
            return bound;
        }
        bound += max_term_in_support(kernel, ball, other);
    }
    for step in 1..candidates.len() {
        if bound >= stop_at {
            break;
        }
        let (below, above) = (i.checked_sub(step), i + step);
        if below.is_none() && above >= candidates.len() {
            break;
        }
        if let Some(k) = below {
            bound += max_term_in_support(kernel, ball, &candidates[k]);
        }
        if above < candidates.len() {
            bound += max_term_in_support(kernel, ball, &candidates[above]);
        }
    }
    bound
}

/// Sorts balls (with their masks) along the Morton curve of their centers (10 bits per axis over
/// the box of those centers): neighbours in the list are neighbours in space. The first field
/// of each entry receives its key, computed once.
fn sort_morton(balls: &mut [(u32, BallRef, u16)]) {
    if balls.len() <= 2 {
        return;
    }
    let mut centers = crate::geometry::Aabb::EMPTY;
    for (_, b, _) in balls.iter() {
        centers.grow(b.center);
    }
    let origin = centers.min;
    let extent = glam::Vec3A::from(centers.extent());
    let scale = glam::Vec3A::select(
        extent.cmpgt(glam::Vec3A::ZERO),
        glam::Vec3A::splat(1023.0) / extent,
        glam::Vec3A::ZERO,
    );
    for (key, b, _) in balls.iter_mut() {
        let cell = ((b.center - origin) * scale)
            .as_uvec3()
            .min(glam::UVec3::splat(1023));
        *key = spread_bits(cell.x) | spread_bits(cell.y) << 1 | spread_bits(cell.z) << 2;
    }
    balls.sort_unstable_by_key(|&(key, _, _)| key);
}

/// Spreads the low 10 bits of `v` to every third bit (the Morton code's interleaving).
#[inline]
fn spread_bits(v: u32) -> u32 {
    let mut x = v & 0x3FF;
    x = (x | x << 16) & 0x030000FF;
    x = (x | x << 8) & 0x0300F00F;
    x = (x | x << 4) & 0x030C30C3;
    x = (x | x << 2) & 0x09249249;
    x
}

/// Working memory of [`leaf_duplicates`], reused between leaves.
#[derive(Default)]
pub struct DuplicateScratch {
    touching: Vec<(u32, BallRef, u16)>,
    balls: Vec<BallRef>,
}

/// Appends to `out` the duplicates of a leaf with the given own balls, chosen among
/// `candidates` (balls that are not own and whose support may overlap the leaf's box), in Morton
/// order, each with the set of own balls (bit k: `own[k]`) whose support it overlaps. A ray that misses every own ball of a duplicate's mask cannot meet it inside the
/// leaf's trusted region, so the tracer skips it without reading the ball.
pub fn leaf_duplicates(
    kernel: Kernel,
    threshold: f32,
    own: &[BallRef],
    candidates: &[BallRef],
    cull_mcs: bool,
    scratch: &mut DuplicateScratch,
    out: &mut Vec<(BallRef, u16)>,
) {
    // The own balls as fixed-width lanes (unused lanes at infinity never overlap), so that the
    // sphere–sphere tests of one candidate against all own balls compile to SIMD.
    const LANES: usize = super::MAX_LEAF_SIZE;
    let mut own_x = [f32::INFINITY; LANES];
    let mut own_y = [f32::INFINITY; LANES];
    let mut own_z = [f32::INFINITY; LANES];
    let mut own_r = [0.0f32; LANES];
    for (k, a) in own.iter().enumerate() {
        (own_x[k], own_y[k], own_z[k], own_r[k]) = (a.center.x, a.center.y, a.center.z, a.radius);
    }
    let overlap_mask = |b: &BallRef| {
        let mut mask = 0u32;
        for k in 0..LANES {
            let (dx, dy, dz) = (
                own_x[k] - b.center.x,
                own_y[k] - b.center.y,
                own_z[k] - b.center.z,
            );
            let reach = own_r[k] + b.radius;
            mask |= u32::from(dx * dx + dy * dy + dz * dz < reach * reach) << k;
        }
        mask as u16
    };
    // The MCS bound must see every ball that can be non-zero in the leaf's region: own and
    // touching. The touching ones go in Morton order, the order the leaf stores them in.
    let DuplicateScratch { touching, balls } = scratch;
    touching.clear();
    for candidate in candidates {
        let mask = overlap_mask(candidate);
        if mask != 0 {
            touching.push((0, *candidate, mask));
        }
    }
    sort_morton(touching);
    balls.clear();
    balls.extend(touching.iter().map(|&(_, b, _)| b));
    for (i, &(_, b, mask)) in touching.iter().enumerate() {
        // A ball at least as strong as the threshold reaches it alone, at its center (its own
        // term of the bound); only weaker ones need the sum over the neighbourhood.
        let keep = !cull_mcs
            || b.strength >= threshold
            || max_field_nearest_first(kernel, own, balls, i, threshold) >= threshold;
        if keep {
            out.push((b, mask));
        }
    }
}

/// [`leaf_duplicates`] on ball indices, returning a new list (for tests and tools).
pub fn leaf_duplicate_list(
    balls: &[Ball],
    kernel: Kernel,
    threshold: f32,
    own: &[u32],
    candidates: &[u32],
    cull_mcs: bool,
) -> Vec<u32> {
    let refs = |indices: &[u32]| -> Vec<BallRef> {
        indices
            .iter()
            .map(|&i| BallRef::new(&balls[i as usize], i))
            .collect()
    };
    let mut out = Vec::new();
    let mut scratch = DuplicateScratch::default();
    leaf_duplicates(
        kernel,
        threshold,
        &refs(own),
        &refs(candidates),
        cull_mcs,
        &mut scratch,
        &mut out,
    );
    out.iter().map(|(b, _)| b.index).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::brute_force_field;
    use glam::Vec3;

    /// The MCS bound really bounds: sample the support of a ball densely and compare.
    #[test]
    fn mcs_bound_is_conservative() {
        let mut seed = 12345u64;
        let mut next = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 33) as f32) / (1u64 << 31) as f32
        };
        for kernel in Kernel::ALL {
            for _ in 0..20 {
                let balls: Vec<Ball> = (0..12)
                    .map(|_| {
                        Ball::new(
                            Vec3::new(next() * 4.0, next() * 4.0, next() * 4.0),
                            0.5 + next() * 1.5,
                            next() * 1.5 - 0.3,
                        )
                    })
                    .collect();
                let all: Vec<BallRef> = balls
                    .iter()
                    .zip(0..)
                    .map(|(b, i)| BallRef::new(b, i))
                    .collect();
                for (ball, reference) in balls.iter().zip(&all) {
                    let bound = max_field_in_support(kernel, reference, &all, f32::INFINITY);
                    for _ in 0..400 {
                        let dir =
                            Vec3::new(next() - 0.5, next() - 0.5, next() - 0.5).normalize_or_zero();
                        let p = ball.center() + dir * ball.support_radius * next();
                        let f = brute_force_field(&balls, kernel, p);
                        assert!(
                            f <= bound + 1e-5,
                            "{kernel:?}: field {f} above bound {bound}"
                        );
                    }
                }
            }
        }
    }

    /// The nearest-first early exit keeps exactly the candidates whose full bound (summed in
    /// list order, no early exit) reaches the threshold.
    #[test]
    fn nearest_first_culling_matches_the_full_bound() {
        let mut rng = crate::scene::SplitMix64(99);
        let (mut culled, mut kept_total) = (0, 0);
        for _ in 0..40 {
            let balls: Vec<Ball> = (0..150)
                .map(|_| {
                    Ball::new(
                        Vec3::new(
                            rng.range(0.0, 6.0),
                            rng.range(0.0, 6.0),
                            rng.range(0.0, 6.0),
                        ),
                        rng.range(0.4, 1.2),
                        rng.range(-0.3, 0.9),
                    )
                })
                .collect();
            let refs: Vec<BallRef> = balls
                .iter()
                .zip(0..)
                .map(|(b, i)| BallRef::new(b, i))
                .collect();
            let (own, candidates) = refs.split_at(8);
            let threshold = rng.range(0.3, 2.0);
            let own_indices: Vec<u32> = (0..8).collect();
            let candidate_indices: Vec<u32> = (8..150).collect();
            let mut kept = leaf_duplicate_list(
                &balls,
                Kernel::Wyvill,
                threshold,
                &own_indices,
                &candidate_indices,
                true,
            );
            kept.sort_unstable();
            let touches = |c: &BallRef| {
                own.iter()
                    .any(|o| (o.center - c.center).length() < o.radius + c.radius)
            };
            let neighbourhood: Vec<BallRef> = own
                .iter()
                .chain(candidates.iter().filter(|c| touches(c)))
                .copied()
                .collect();
            let expected: Vec<u32> = candidates
                .iter()
                .filter(|c| touches(c))
                .filter(|c| {
                    c.strength >= threshold
                        || max_field_in_support(Kernel::Wyvill, c, &neighbourhood, f32::INFINITY)
                            >= threshold
                })
                .map(|c| c.index)
                .collect();
            culled += candidates.iter().filter(|c| touches(c)).count() - expected.len();
            kept_total += expected.len();
            assert_eq!(kept, expected);
        }
        assert!(
            culled > 20 && kept_total > 20,
            "culled {culled}, kept {kept_total}"
        );
    }

    #[test]
    fn far_and_weak_candidates_are_dropped() {
        let kernel = Kernel::Povray;
        let balls = vec![
            Ball::new(Vec3::ZERO, 1.0, 1.0),
            // Overlaps own support, strong: kept.
            Ball::new(Vec3::new(1.2, 0.0, 0.0), 1.0, 1.0),
            // Does not reach the own support: dropped by sphere–sphere.
            Ball::new(Vec3::new(5.0, 0.0, 0.0), 1.0, 1.0),
            // Reaches the own support but is so weak, and so far from the others, that no point
            // of its support can reach T = 0.5: dropped by MCS.
            Ball::new(Vec3::new(0.0, 1.9, 0.0), 1.0, 0.1),
        ];
        let dups = leaf_duplicate_list(&balls, kernel, 0.5, &[0], &[1, 2, 3], true);
        assert_eq!(dups, vec![1]);
        let no_mcs = leaf_duplicate_list(&balls, kernel, 0.5, &[0], &[1, 2, 3], false);
        assert_eq!(no_mcs, vec![1, 3]);
    }
}
