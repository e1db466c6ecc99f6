//! Four of a leaf's balls tested against one ray at once, lane j for ball j: the SIMD form of
//! the sweep's scalar chord ([`super::chord`]) and of [`Ellipsoid::along`], in the same order of
//! operations, so that each lane holds the scalar code's bits. The balls come as the wide tree
//! lays them out: spheres straight from the leaf, ellipsoids in [`EllipsoidChunk`]s.

use crate::bvh::wide::{center_lanes, EllipsoidChunk, RayLanes};
use crate::geometry::sqrt4;
use crate::model::Ball;
#[cfg(doc)]
use crate::model::Ellipsoid;
use glam::Vec4;

/// Four balls' passages along one ray, lane j for ball j, spheres or ellipsoids alike: what
/// the scalar chord ([`super::chord`]), or [`Ellipsoid::along`], computes for one ball, in the same
/// order of operations, so the results are the same bits.
pub struct Lanes4 {
    /// Bit j set when the ray passes inside ball j's support.
    pub crossed: u32,
    /// The parameter of each center's projection (for an ellipsoid: where its squared local
    /// distance is least).
    pub center_t: [f32; 4],
    /// The squared distance from each center to the ray (for an ellipsoid: the least squared
    /// local distance over `inv_r2`).
    pub miss_sq: [f32; 4],
    /// One over each support radius squared (for an ellipsoid: `|M·d|²`).
    pub inv_r2: [f32; 4],
    /// Half of each chord (of a lane not crossed: 0).
    pub half_chord: [f32; 4],
}

impl Lanes4 {
    /// No ball crossed: every lane zero. Ellipsoids that all miss return it before their last
    /// products and the root; spheres compute every lane, since the branch costs them more than
    /// it saves (docs/performance.md, the ellipsoid lanes).
    const MISSED: Lanes4 = Lanes4 {
        crossed: 0,
        center_t: [0.0; 4],
        miss_sq: [0.0; 4],
        inv_r2: [0.0; 4],
        half_chord: [0.0; 4],
    };

    /// The passages of the spheres `balls` (1 to 4) along `ray`.
    #[inline]
    pub fn chords(balls: &[Ball], ray: &RayLanes) -> Lanes4 {
        debug_assert!((1..=4).contains(&balls.len()));
        Lanes4::chords_of(center_lanes(balls), balls.len(), ray)
    }

    /// [`Lanes4::chords`] of the spheres moved by `shift` ([`crate::bvh::wide::shift_lanes`]).
    #[inline]
    pub fn chords_shifted(balls: &[Ball], shift: [Vec4; 3], ray: &RayLanes) -> Lanes4 {
        debug_assert!((1..=4).contains(&balls.len()));
        let mut rows = center_lanes(balls);
        rows.x_axis += shift[0];
        rows.y_axis += shift[1];
        rows.z_axis += shift[2];
        Lanes4::chords_of(rows, balls.len(), ray)
    }

    /// The passages of the `n` spheres whose centers and radii are the rows of `rows`.
    #[inline]
    fn chords_of(rows: glam::Mat4, n: usize, ray: &RayLanes) -> Lanes4 {
        let to_x = rows.x_axis - ray.origin[0];
        let to_y = rows.y_axis - ray.origin[1];
        let to_z = rows.z_axis - ray.origin[2];
        let [dx, dy, dz] = ray.direction;
        let center_t = to_x * dx + to_y * dy + to_z * dz;
        let px = to_x - dx * center_t;
        let py = to_y - dy * center_t;
        let pz = to_z - dz * center_t;
        let miss_sq = px * px + py * py + pz * pz;
        let r_sq = rows.w_axis * rows.w_axis;
        let lanes = (1u32 << n) - 1;
        let crossed = miss_sq.cmplt(r_sq).bitmask() & lanes;
        // Arrays, not vectors, for the per-lane reads: glam's lane index is a jump table. The
        // division and the root run in lanes, correctly rounded, so each lane holds the scalar
        // code's bits.
        Lanes4 {
            crossed,
            center_t: center_t.to_array(),
            miss_sq: miss_sq.to_array(),
            inv_r2: (Vec4::ONE / r_sq).to_array(),
            half_chord: sqrt4((r_sq - miss_sq).max(Vec4::ZERO)).to_array(),
        }
    }

    /// The supports of the `n` (1 to 4) ellipsoids of `chunk` along `ray`.
    #[inline]
    pub fn ellipsoid_chords(chunk: &EllipsoidChunk, n: usize, ray: &RayLanes) -> Lanes4 {
        Lanes4::ellipsoid_chords_around(chunk, &chunk.center, n, ray)
    }

    /// [`Lanes4::ellipsoid_chords`] of the ellipsoids moved by `shift`.
    #[inline]
    pub fn ellipsoid_chords_shifted(
        chunk: &EllipsoidChunk,
        shift: [Vec4; 3],
        n: usize,
        ray: &RayLanes,
    ) -> Lanes4 {
        Lanes4::ellipsoid_chords_around(chunk, &chunk.centers_shifted(shift), n, ray)
    }

    /// The ellipsoids' passages with their centers at `center` (per axis).
    #[inline]
    fn ellipsoid_chords_around(
        chunk: &EllipsoidChunk,
        center: &[Vec4; 3],
        n: usize,
        ray: &RayLanes,
    ) -> Lanes4 {
        debug_assert!((1..=4).contains(&n));
        let [cx, cy, cz] = *center;
        let ox = ray.origin[0] - cx;
        let oy = ray.origin[1] - cy;
        let oz = ray.origin[2] - cz;
        let m = &chunk.to_unit;
        let rows = [[m[0], m[1], m[2]], [m[3], m[4], m[5]], [m[6], m[7], m[8]]];
        let [dx, dy, dz] = ray.direction;
        let u = rows.map(|[m0, m1, m2]| m0 * ox + m1 * oy + m2 * oz);
        let v = rows.map(|[m0, m1, m2]| m0 * dx + m1 * dy + m2 * dz);
        let inv_r2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
        let r = Vec4::ONE / inv_r2;
        let center_t = -(u[0] * v[0] + u[1] * v[1] + u[2] * v[2]) * r;
        let w = [0, 1, 2].map(|row| u[row] + v[row] * center_t);
        let least = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
        let crossed = least.cmplt(Vec4::ONE).bitmask() & ((1u32 << n) - 1);
        if crossed == 0 {
            return Lanes4::MISSED;
        }
        Lanes4 {
            crossed,
            center_t: center_t.to_array(),
            miss_sq: (least * r).to_array(),
            inv_r2: inv_r2.to_array(),
            half_chord: sqrt4((Vec4::ONE - least).max(Vec4::ZERO) * r).to_array(),
        }
    }

    /// Ball `j`, which the ray crosses, as the sweep files it: `(center_t, miss_sq, inv_r2,
    /// half its chord)`.
    #[inline]
    pub fn along(&self, j: usize) -> (f32, f32, f32, f32) {
        (
            self.center_t[j],
            self.miss_sq[j],
            self.inv_r2[j],
            self.half_chord[j],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::wide::tests::random_balls;
    use crate::geometry::Ray;
    use crate::model::Ellipsoid;
    use crate::random::SplitMix64;
    use glam::Vec3;

    /// Four ellipsoids' lanes give `Ellipsoid::along`'s numbers to the bit.
    #[test]
    fn the_ellipsoid_lanes_equal_the_scalar_supports() {
        let mut rng = SplitMix64(12);
        let mut crossed = 0;
        for round in 0..2000 {
            let balls = random_balls(&mut rng, 1 + round % 4);
            let shapes: Vec<Ellipsoid> = balls
                .iter()
                .map(|ball| {
                    let axis = Vec3::new(
                        rng.range(-1.0, 1.0),
                        rng.range(-1.0, 1.0),
                        rng.range(-1.0, 1.0),
                    );
                    let rotation = glam::Quat::from_axis_angle(
                        axis.try_normalize().unwrap_or(Vec3::X),
                        rng.range(0.0, 6.0),
                    );
                    let scales = Vec3::new(
                        rng.range(0.3, 2.0),
                        rng.range(0.3, 2.0),
                        rng.range(0.3, 2.0),
                    );
                    Ellipsoid::new(ball.support_radius, scales, rotation)
                })
                .collect();
            let origin = Vec3::new(
                rng.range(-5.0, 5.0),
                rng.range(-5.0, 5.0),
                rng.range(-5.0, 5.0),
            );
            let towards = balls[0].center() + Vec3::splat(rng.range(-0.5, 0.5)) - origin;
            let ray = Ray::new(origin, towards);
            let chunk = EllipsoidChunk::new(&balls, &shapes);
            let lanes = Lanes4::ellipsoid_chords(&chunk, balls.len(), &RayLanes::new(&ray));
            for (j, (ball, shape)) in balls.iter().zip(&shapes).enumerate() {
                let along = shape.along(ball.center(), ray.origin, ray.direction);
                let hit = along.half_chord > 0.0;
                assert_eq!(lanes.crossed & (1 << j) != 0, hit, "round {round} ball {j}");
                if hit {
                    crossed += 1;
                    let (center_t, miss_sq, inv_r2, half) = lanes.along(j);
                    assert_eq!(center_t.to_bits(), along.center_t.to_bits());
                    assert_eq!(miss_sq.to_bits(), along.miss_sq.to_bits());
                    assert_eq!(inv_r2.to_bits(), along.inv_r2.to_bits());
                    assert_eq!(half.to_bits(), along.half_chord.to_bits());
                }
            }
        }
        assert!(crossed > 1000, "{crossed} crossings");
    }

    /// Four balls' lanes give the scalar chord's numbers to the bit.
    #[test]
    fn the_ball_lanes_equal_the_scalar_chords() {
        let mut rng = SplitMix64(8);
        for round in 0..500 {
            let balls = random_balls(&mut rng, 1 + round % 4);
            let origin = Vec3::new(
                rng.range(-5.0, 5.0),
                rng.range(-5.0, 5.0),
                rng.range(-5.0, 5.0),
            );
            let ray = Ray::new(origin, -origin + Vec3::splat(rng.range(-1.0, 1.0)));
            let lanes = Lanes4::chords(&balls, &RayLanes::new(&ray));
            for (j, ball) in balls.iter().enumerate() {
                let scalar = super::super::chord(ball, &ray);
                assert_eq!(lanes.crossed & (1 << j) != 0, scalar.is_some());
                if let Some((center_t, miss_sq, half)) = scalar {
                    let (lane_center_t, lane_miss_sq, inv_r2, half_chord) = lanes.along(j);
                    let r_sq = ball.support_radius * ball.support_radius;
                    assert_eq!(lane_center_t.to_bits(), center_t.to_bits());
                    assert_eq!(lane_miss_sq.to_bits(), miss_sq.to_bits());
                    assert_eq!(half_chord.to_bits(), half.to_bits());
                    assert_eq!(inv_r2.to_bits(), (1.0 / r_sq).to_bits());
                }
            }
            assert_eq!(lanes.crossed >> balls.len(), 0);
        }
    }
}
